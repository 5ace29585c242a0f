// Tests of the equal-area hemisphere bins (common/bins.h, docs/design.md §3).
#include "common/bins.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "common/rng.h"

namespace loom {
namespace {

const int kSizes[] = {1, 2, 3, 4, 8, 16, 32};

// Regularized upper incomplete gamma Q(a, x) = Gamma(a, x) / Gamma(a): the series
// for P = 1 - Q below x = a + 1, a continued fraction (modified Lentz) above.
double upper_incomplete_gamma_q(double a, double x) {
  if (x <= 0) return 1;
  const double log_prefactor = a * std::log(x) - x - std::lgamma(a);
  if (x < a + 1) {
    double term = 1 / a, sum = term;
    for (int n = 1; n < 10000 && std::fabs(term) > 1e-17 * std::fabs(sum); ++n) {
      term *= x / (a + n);
      sum += term;
    }
    return 1 - std::exp(log_prefactor) * sum;
  }
  // Q = prefactor / (x + 1 - a - 1*(1-a)/(x + 3 - a - 2*(2-a)/(x + 5 - a - ...)))
  constexpr double kTiny = 1e-300;
  double b = x + 1 - a, c = 1 / kTiny, d = 1 / b, h = d;
  for (int i = 1; i < 10000; ++i) {
    const double an = -i * (i - a);
    b += 2;
    d = an * d + b;
    if (std::fabs(d) < kTiny) d = kTiny;
    c = b + an / c;
    if (std::fabs(c) < kTiny) c = kTiny;
    d = 1 / d;
    const double delta = d * c;
    h *= delta;
    if (std::fabs(delta - 1) < 1e-16) break;
  }
  return std::exp(log_prefactor) * h;
}

// Upper tail probability of a chi-square variable with `dof` degrees of freedom.
double chi_square_p_value(double chi2, int dof) { return upper_incomplete_gamma_q(dof / 2.0, chi2 / 2); }

// A uniformly distributed direction on the unit sphere.
Vec3 uniform_sphere(Rng& rng) {
  const double z = 1 - 2 * rng.uniform_double();
  const double phi = 2 * kPiD * rng.uniform_double();
  const double rho = std::sqrt(std::max(0.0, 1 - z * z));
  return {static_cast<float>(rho * std::cos(phi)), static_cast<float>(rho * std::sin(phi)),
          static_cast<float>(z)};
}

TEST(ChiSquareHelper, KnownQuantiles) {
  // Tabulated: P(chi2_1 > 3.841459) = 0.05, P(chi2_10 > 23.20925) = 0.01,
  // P(chi2_2 > x) = exp(-x/2) exactly.
  EXPECT_NEAR(chi_square_p_value(3.841459, 1), 0.05, 1e-6);
  EXPECT_NEAR(chi_square_p_value(23.20925, 10), 0.01, 1e-6);
  EXPECT_NEAR(chi_square_p_value(7.0, 2), std::exp(-3.5), 1e-12);
  EXPECT_NEAR(chi_square_p_value(150.0, 100), 9.03932042e-4, 1e-9);  // mpmath
}

TEST(HemisphereBins, SolidAngleIsEqualForEveryBin) {
  for (int n : kSizes) {
    const HemisphereBins bins(n);
    EXPECT_EQ(bins.count(), n * n);
    EXPECT_EQ(bins.sphere_count(), 2 * n * n);
    EXPECT_DOUBLE_EQ(bins.solid_angle(), 2 * kPiD / (n * n)) << "N = " << n;
  }
}

TEST(HemisphereBins, ProjectedSolidAnglesSumToPi) {
  for (int n : kSizes) {
    const HemisphereBins bins(n);
    double sum = 0;
    for (double p : bins.proj_solid_angles()) {
      EXPECT_GT(p, 0);
      EXPECT_LT(p, bins.solid_angle());  // |cos theta| <= 1, < 1 almost everywhere
      sum += p;
    }
    EXPECT_NEAR(sum, kPiD, 1e-9) << "N = " << n;
  }
}

TEST(HemisphereBins, ProjectedSolidAngleOfSymmetricLayouts) {
  // N = 1: the whole hemisphere, pi. N = 2: four quadrants, pi / 4 each.
  EXPECT_NEAR(HemisphereBins(1).proj_solid_angle(0), kPiD, 1e-14);
  const HemisphereBins two(2);
  for (int b = 0; b < 4; ++b) EXPECT_NEAR(two.proj_solid_angle(b), kPiD / 4, 1e-14);
}

// cos theta of the square point (a,b) in [-1,1]^2 is 1 - max(a^2, b^2), a
// concave function. On a sub-cell, concavity puts the exact integral between
// the corner rule (mean of the four corners, a lower bound) and the midpoint
// rule (an upper bound), so the closed form must lie in that bracket; the
// bracket's width shrinks as the sub-cells do, so the check is also tight.
TEST(HemisphereBins, ProjectedSolidAngleIsBracketedByConcavityBounds) {
  const auto cos_theta = [](double a, double b) { return 1 - std::max(a * a, b * b); };
  for (int n : kSizes) {
    const HemisphereBins bins(n);
    const int m = 1024 / n;  // sub-cells per bin side
    const double h = 2.0 / (n * m);
    for (int row = 0; row < n; ++row)
      for (int col = 0; col < n; ++col) {
        double lower = 0, upper = 0;
        for (int j = 0; j < m; ++j)
          for (int i = 0; i < m; ++i) {
            const double a0 = -1 + (col * m + i) * h, b0 = -1 + (row * m + j) * h;
            upper += cos_theta(a0 + h / 2, b0 + h / 2);
            lower += (cos_theta(a0, b0) + cos_theta(a0 + h, b0) + cos_theta(a0, b0 + h) +
                      cos_theta(a0 + h, b0 + h)) / 4;
          }
        // (pi/4) disk area per unit square area, times 2 for disk -> hemisphere.
        const double scale = kPiD / 2 * h * h;
        lower *= scale;
        upper *= scale;
        const double exact = bins.proj_solid_angle(row * n + col);
        const double slack = 1e-13;  // rounding of the sums
        EXPECT_GE(exact, lower - slack) << "N = " << n << " bin " << row * n + col;
        EXPECT_LE(exact, upper + slack) << "N = " << n << " bin " << row * n + col;
        // The bracket is narrow, so the check is not vacuous: where f is smooth a
        // sub-cell's midpoint and corner rules differ by h^2/4 (f_aa or f_bb = -2),
        // i.e. a relative width of h^2/4 over the bin; a sub-cell centred on the
        // kink |a| = |b| at distance c <= 1 adds c*h/2, and there are m of them in
        // a bin, adding at most n * h^2/4. Hence width <= (n + 2) h^2/4 * bin.
        EXPECT_LE(upper - lower, (n + 2) * h * h / 4 * bins.solid_angle());
      }
  }
}

// Monte Carlo with uniform sphere directions: E[4 pi |z| 1(bin)] is the bin's
// projected solid angle. The bound is 5 standard errors (estimated from the
// samples), plus 1e-12 for the case of zero variance.
TEST(HemisphereBins, ProjectedSolidAngleMatchesMonteCarlo) {
  for (int n : kSizes) {
    const HemisphereBins bins(n);
    const int samples = 1000 * bins.sphere_count();
    std::vector<double> sum(size_t(bins.sphere_count())), sum_sq(size_t(bins.sphere_count()));
    Rng rng(7, uint64_t(n));
    for (int i = 0; i < samples; ++i) {
      const Vec3 d = uniform_sphere(rng);
      const double x = 4 * kPiD * std::fabs(double(d.z));
      const auto b = size_t(bins.sphere_bin_of(d));
      sum[b] += x;
      sum_sq[b] += x * x;
    }
    for (int b = 0; b < bins.sphere_count(); ++b) {
      const double mean = sum[size_t(b)] / samples;
      const double var = sum_sq[size_t(b)] / samples - mean * mean;
      const double std_error = std::sqrt(std::max(0.0, var) / samples);
      EXPECT_NEAR(mean, bins.proj_solid_angle(b % bins.count()), 5 * std_error + 1e-12)
          << "N = " << n << " sphere bin " << b;
    }
  }
}

// Equal area: uniform sphere directions fall into the 2 N^2 bins uniformly.
// Pearson's chi-square with 2 N^2 - 1 degrees of freedom; the test fails when
// the p-value is below 1e-4 / 7 (significance 1e-4 overall, Bonferroni over the
// 7 grid sizes), i.e. a correct map fails with probability < 1e-4.
TEST(HemisphereBins, EqualAreaChiSquare) {
  const double significance = 1e-4 / std::size(kSizes);
  for (int n : kSizes) {
    const HemisphereBins bins(n);
    const int expected_per_bin = 500;
    const int samples = expected_per_bin * bins.sphere_count();
    std::vector<int> counts(size_t(bins.sphere_count()));
    Rng rng(11, uint64_t(n));
    for (int i = 0; i < samples; ++i) ++counts[size_t(bins.sphere_bin_of(uniform_sphere(rng)))];
    double chi2 = 0;
    for (int c : counts) chi2 += double(c - expected_per_bin) * (c - expected_per_bin) / expected_per_bin;
    const double p = chi_square_p_value(chi2, bins.sphere_count() - 1);
    EXPECT_GT(p, significance) << "N = " << n << " chi2 = " << chi2;
  }
}

// The map really is the one proj_solid_angle integrates: z = 1 - max(a,b)^2.
TEST(HemisphereBins, MapMatchesTheIntegratedCosine) {
  Rng rng(3);
  for (int i = 0; i < 100000; ++i) {
    const float s = rng.uniform(), t = rng.uniform();
    const Vec3 d = HemisphereBins::square_to_hemisphere(s, t);
    const double a = 2 * double(s) - 1, b = 2 * double(t) - 1;
    EXPECT_NEAR(double(d.z), 1 - std::max(a * a, b * b), 1e-6);
    EXPECT_NEAR(double(length(d)), 1, 1e-6);
  }
}

TEST(HemisphereBins, SquareRoundTrip) {
  Rng rng(5);
  std::vector<Vec2> points = {{0, 0}, {0.5f, 0.5f}, {1, 1}, {0, 1}, {1, 0}, {0.5f, 0}, {0.25f, 0.75f},
                              {0.5f, 0.5000001f}, {0.4999999f, 0.5f}};
  for (int i = 0; i < 100000; ++i) points.push_back({rng.uniform(), rng.uniform()});
  for (const Vec2 p : points) {
    const Vec3 d = HemisphereBins::square_to_hemisphere(p.x, p.y);
    EXPECT_GE(d.z, 0);
    for (const Vec3 dir : {d, Vec3(d.x, d.y, -d.z)}) {
      const Vec2 q = HemisphereBins::hemisphere_to_square(dir);
      EXPECT_NEAR(q.x, p.x, 1e-5) << p.x << ", " << p.y;
      EXPECT_NEAR(q.y, p.y, 1e-5) << p.x << ", " << p.y;
    }
  }
}

TEST(HemisphereBins, IndexLayoutIsRowTimesNPlusColumn) {
  const HemisphereBins bins(4);
  // Column along the square's first coordinate s, row along t.
  EXPECT_EQ(bins.bin_of(HemisphereBins::square_to_hemisphere(0.1f, 0.9f)), 3 * 4 + 0);
  EXPECT_EQ(bins.bin_of(HemisphereBins::square_to_hemisphere(0.9f, 0.1f)), 0 * 4 + 3);
  EXPECT_EQ(bins.bin_of(HemisphereBins::square_to_hemisphere(0.6f, 0.3f)), 1 * 4 + 2);
  // The pole lies on the corner of the four central bins; it falls in the upper one.
  EXPECT_EQ(bins.bin_of(Vec3(0, 0, 1)), 2 * 4 + 2);
}

// Proves the bilinear read between bin centres reproduces what it must: at a
// bin's centre that bin alone; any function linear in the square's
// coordinates exactly between the outermost centres (clamped beyond them);
// weights that sum to 1 on the direction's own side.
TEST(HemisphereBins, BilinearReadBetweenCentresIsExactForLinearTablesAndVanishesAtTheHorizon) {
  for (int n : kSizes) {
    const HemisphereBins bins(n);
    std::vector<double> table(size_t(bins.sphere_count()));
    const auto linear = [](double s, double t, int side) { return 1.0 + 2.0 * s - 3.0 * t + 5.0 * side; };
    for (int side = 0; side < 2; ++side)
      for (int b = 0; b < bins.count(); ++b)
        table[size_t(side * bins.count() + b)] =
            linear((b % n + 0.5) / n, (b / n + 0.5) / n, side);
    for (Side side : {Side::kFront, Side::kBack}) {
      for (int b = 0; b < bins.count(); ++b) {
        const HemisphereBins::Bilinear w = bins.sphere_bilinear(bins.direction(b, side));
        double at_centre = 0, sum = 0;
        for (int c = 0; c < 4; ++c) {
          at_centre += double(w.weights[c]) * table[size_t(w.bins[c])];
          sum += double(w.weights[c]);
        }
        EXPECT_NEAR(sum, 1.0, 1e-6);
        EXPECT_NEAR(at_centre, table[size_t(int(side) * bins.count() + b)], 1e-4) << "N = " << n;
      }
      Rng rng(uint64_t(n), 5);
      for (int k = 0; k < 200; ++k) {
        const double s = double(rng.uniform()), t = double(rng.uniform());
        Vec3 d = HemisphereBins::square_to_hemisphere(float(s), float(t));
        if (side == Side::kBack) d.z = -d.z;
        const HemisphereBins::Bilinear w = bins.sphere_bilinear(d);
        double got = 0;
        for (int c = 0; c < 4; ++c) {
          EXPECT_GE(w.weights[c], 0.0f);
          EXPECT_EQ(w.bins[c] / bins.count(), int(side));
          got += double(w.weights[c]) * table[size_t(w.bins[c])];
        }
        // Inside the outermost centres the table itself; beyond them its value
        // at the nearest centre, falling linearly to 0 at the square's edge.
        const double lo = 0.5 / n, hi = 1 - 0.5 / n;
        const auto edge = [n](double x) { return std::min(1.0, 2.0 * n * std::min(x, 1 - x)); };
        EXPECT_NEAR(got, linear(std::clamp(s, lo, hi), std::clamp(t, lo, hi), int(side)) * edge(s) * edge(t), 1e-3)
            << "N = " << n << " at " << s << ", " << t;
      }
      for (const float azimuth : {0.0f, 0.7f, 2.0f, 4.5f}) {  // on the horizon itself nothing is read
        const Vec3 d(std::cos(azimuth), std::sin(azimuth), side == Side::kBack ? -1e-7f : 0.0f);
        const HemisphereBins::Bilinear w = bins.sphere_bilinear(d);
        for (int c = 0; c < 4; ++c) EXPECT_NEAR(w.weights[c], 0.0f, 1e-5f) << "N = " << n << " azimuth " << azimuth;
      }
    }
  }
}

TEST(HemisphereBins, BinCentreRoundTrip) {
  for (int n : kSizes) {
    const HemisphereBins bins(n);
    for (int b = 0; b < bins.count(); ++b)
      for (Side side : {Side::kFront, Side::kBack}) {
        const Vec3 d = bins.direction(b, side);
        EXPECT_NEAR(double(length(d)), 1, 1e-6);
        EXPECT_EQ(d.z >= 0, side == Side::kFront);
        Side got = side == Side::kFront ? Side::kBack : Side::kFront;
        EXPECT_EQ(bins.bin_of(d, &got), b) << "N = " << n;
        EXPECT_EQ(got, side);
      }
    for (int sb = 0; sb < bins.sphere_count(); ++sb)
      EXPECT_EQ(bins.sphere_bin_of(bins.sphere_direction(sb)), sb) << "N = " << n;
  }
}

TEST(HemisphereBins, SamplesStayInsideTheirBin) {
  const float kBelowOne = 1.0f - 0x1p-24f;
  for (int n : kSizes) {
    const HemisphereBins bins(n);
    Rng rng(13, uint64_t(n));
    for (int b = 0; b < bins.count(); ++b)
      for (Side side : {Side::kFront, Side::kBack}) {
        std::vector<Vec2> uv = {{0, 0}, {0, kBelowOne}, {kBelowOne, 0}, {kBelowOne, kBelowOne},
                                {0.5f, 0}, {0, 0.5f}, {1e-7f, 0.5f}, {0.5f, 1 - 1e-7f}};
        for (int i = 0; i < 200; ++i) uv.push_back({rng.uniform(), rng.uniform()});
        for (const Vec2 p : uv) {
          const Vec3 d = bins.direction(b, side, p.x, p.y);
          Side got;
          ASSERT_EQ(bins.bin_of(d, &got), b) << "N = " << n << " u,v = " << p.x << ", " << p.y;
          ASSERT_EQ(got, side) << "N = " << n << " u,v = " << p.x << ", " << p.y;
        }
      }
  }
}

TEST(HemisphereBins, BackSideIsMirrored) {
  const HemisphereBins bins(8);
  Rng rng(17);
  for (int b = 0; b < bins.count(); ++b) {
    const float u = rng.uniform(), v = rng.uniform();
    const Vec3 front = bins.direction(b, Side::kFront, u, v);
    const Vec3 back = bins.direction(b, Side::kBack, u, v);
    EXPECT_EQ(back, Vec3(front.x, front.y, -front.z));
    Side side;
    EXPECT_EQ(bins.bin_of(Vec3(front.x, front.y, -front.z), &side), b);
    EXPECT_EQ(side, Side::kBack);
    EXPECT_EQ(bins.sphere_bin_of(back), bins.count() + b);
  }
}

TEST(HemisphereBins, AcceptsNonUnitDirections) {
  const HemisphereBins bins(8);
  for (int b = 0; b < bins.count(); ++b) EXPECT_EQ(bins.bin_of(bins.direction(b, Side::kFront) * 3.5f), b);
}

TEST(HemisphereBinsDeathTest, RejectsBadSizes) {
  EXPECT_DEATH(HemisphereBins(0), "internal check failed");
  EXPECT_DEATH(HemisphereBins(kMaxBinsPerAxis + 1), "internal check failed");
}

}  // namespace
}  // namespace loom
