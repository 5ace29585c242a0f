#include "common/bins.h"

#include <algorithm>
#include <cmath>

#include "common/check.h"
#include "common/sampling.h"

namespace loom {
namespace {

// The map is evaluated in double and rounded once at the end: near the pole the
// float version loses the radius (z = 1 - r^2 has a float spacing of 6e-8 at
// z = 1, i.e. r resolved to only ~2.4e-4), and a direction sampled inside a bin
// must land back in that bin.

using Vec2d = Point2<double>;

// The concentric map in double (common/sampling.h): the bin tables are exact.
Vec2d square_to_disk(double a, double b) { return concentric_square_to_disk<double>(a, b); }
Vec2d disk_to_square(double x, double y) { return concentric_disk_to_square<double>(x, y); }

// Front-hemisphere direction of the square point (s,t) in [0,1]^2.
Vec3 square_to_hemisphere_d(double s, double t) {
  const Vec2d d = square_to_disk(2 * s - 1, 2 * t - 1);
  const double r2 = d.x * d.x + d.y * d.y;
  const double scale = std::sqrt(std::max(0.0, 2 - r2));
  return {static_cast<float>(d.x * scale), static_cast<float>(d.y * scale),
          static_cast<float>(1 - r2)};
}

struct Square {
  double s, t;
};

// Inverse of square_to_hemisphere_d for either hemisphere (uses |z|). For a unit
// vector 1 - |z| = (x^2 + y^2) / (1 + |z|), which keeps full precision near the
// pole where 1 - |z| would cancel; the direction is normalized first so that
// slightly non-unit inputs land in the right bin.
Square hemisphere_to_square_d(Vec3 dir) {
  double x = double(dir.x), y = double(dir.y), z = std::fabs(double(dir.z));
  const double len = std::sqrt(x * x + y * y + z * z);
  if (!(len > 0) || !std::isfinite(len)) return {0.5, 0.5};
  x /= len;
  y /= len;
  z /= len;
  const double rho2 = x * x + y * y;
  const double r2 = std::min(1.0, rho2 / (1 + z));  // r^2 = 1 - |z|
  const double scale = 1 / std::sqrt(2 - r2);
  const Vec2d sq = disk_to_square(x * scale, y * scale);
  return {std::clamp((sq.x + 1) / 2, 0.0, 1.0), std::clamp((sq.y + 1) / 2, 0.0, 1.0)};
}

// H(A,B) = integral over [0,A] x [0,B] of max(a^2, b^2) da db, for any signs of A
// and B: the integrand is even in both variables, so H is odd in each.
// For 0 <= B <= A: the square [0,B]^2 gives 2 * int_0^B a^2 * a da = B^4 / 2, and
// the strip [B,A] x [0,B] (where a >= b) gives B * (A^3 - B^3) / 3.
double max_sq_integral(double a, double b) {
  const double sign = (a < 0 ? -1.0 : 1.0) * (b < 0 ? -1.0 : 1.0);
  double hi = std::fabs(a), lo = std::fabs(b);
  if (lo > hi) std::swap(hi, lo);
  const double lo2 = lo * lo;
  return sign * (lo2 * lo2 / 2 + lo * (hi * hi * hi - lo2 * lo) / 3);
}

}  // namespace

HemisphereBins::HemisphereBins(int n) : n_(n) {
  LOOM_CHECK_GE(n, kMinBinsPerAxis);
  LOOM_CHECK_LE(n, kMaxBinsPerAxis);
  // With (a,b) = (2s-1, 2t-1), the concentric map has Jacobian pi/4 (disk area
  // per unit area of [-1,1]^2), the disk -> hemisphere lift doubles area, and
  // cos theta = z = 1 - r^2 with r = max(|a|,|b|). So the projected solid angle
  // of a cell is (pi/2) * integral over the cell of (1 - max(a^2, b^2)),
  // which max_sq_integral gives in closed form.
  proj_solid_angle_.resize(size_t(n) * n);
  const auto edge = [n](int i) { return 2.0 * i / n - 1.0; };
  for (int row = 0; row < n; ++row) {
    const double b0 = edge(row), b1 = edge(row + 1);
    for (int col = 0; col < n; ++col) {
      const double a0 = edge(col), a1 = edge(col + 1);
      const double area = (a1 - a0) * (b1 - b0);
      const double max_sq = max_sq_integral(a1, b1) - max_sq_integral(a0, b1) -
                            max_sq_integral(a1, b0) + max_sq_integral(a0, b0);
      proj_solid_angle_[size_t(row) * n + col] = (kPiD / 2) * (area - max_sq);
    }
  }
}

double HemisphereBins::solid_angle() const { return 2 * kPiD / (double(n_) * n_); }

int HemisphereBins::bin_of(Vec3 dir_local, Side* side) const {
  if (side) *side = dir_local.z >= 0 ? Side::kFront : Side::kBack;
  const Square sq = hemisphere_to_square_d(dir_local);
  const int col = std::clamp(static_cast<int>(sq.s * n_), 0, n_ - 1);
  const int row = std::clamp(static_cast<int>(sq.t * n_), 0, n_ - 1);
  return row * n_ + col;
}

int HemisphereBins::sphere_bin_of(Vec3 dir_local) const {
  Side side = Side::kFront;
  const int bin = bin_of(dir_local, &side);
  return static_cast<int>(side) * count() + bin;
}

HemisphereBins::Bilinear HemisphereBins::sphere_bilinear(Vec3 dir_local) const {
  const int side = dir_local.z >= 0 ? 0 : 1;
  const Square sq = hemisphere_to_square_d(dir_local);
  // Position among the bin centres: centre k sits at k + 0.5 bins. Between
  // the outermost centre and the square's edge (the horizon) the weight falls
  // linearly to 0 there.
  const auto axis = [this](double x, int& k0, float& frac, float& scale) {
    const double p = x * n_ - 0.5;
    scale = 1;
    if (p < 0) scale = float(std::max(0.0, 1 + 2 * p));
    if (p > n_ - 1) scale = float(std::max(0.0, 1 - 2 * (p - (n_ - 1))));
    const double q = std::clamp(p, 0.0, double(n_ - 1));
    k0 = std::min(int(q), n_ - 1);
    frac = float(q - k0);
    if (k0 == n_ - 1) frac = 0;
  };
  int c0 = 0, r0 = 0;
  float fc = 0, fr = 0, sc = 1, sr = 1;
  axis(sq.s, c0, fc, sc);
  axis(sq.t, r0, fr, sr);
  const int c1 = std::min(c0 + 1, n_ - 1), r1 = std::min(r0 + 1, n_ - 1);
  const int base = side * count();
  const float edge = sc * sr;
  return {{base + r0 * n_ + c0, base + r0 * n_ + c1, base + r1 * n_ + c0, base + r1 * n_ + c1},
          {(1 - fc) * (1 - fr) * edge, fc * (1 - fr) * edge, (1 - fc) * fr * edge, fc * fr * edge}};
}

Vec3 HemisphereBins::direction(int bin, Side side, float u, float v) const {
  LOOM_CHECK_GE(bin, 0);
  LOOM_CHECK_LT(bin, count());
  const int col = bin % n_, row = bin / n_;
  // u,v < 1 keeps (col + u) / N below the next column's edge in double. Rounding
  // the direction to float moves it by ~1e-7; for (u,v) within that of an edge
  // it can land in the neighbour, so such points are pulled toward the centre
  // until they do not (a set of measure ~1e-6 of the bin, moved by ~1e-6).
  double du = std::clamp(double(u), 0.0, 1.0), dv = std::clamp(double(v), 0.0, 1.0);
  Vec3 dir;
  for (int attempt = 0;; ++attempt) {
    dir = square_to_hemisphere_d((col + du) / n_, (row + dv) / n_);
    if (side == Side::kBack) dir.z = -dir.z;
    constexpr double kNearEdge = 1e-4;
    const bool near_edge = std::min(du, 1 - du) < kNearEdge || std::min(dv, 1 - dv) < kNearEdge;
    if (!near_edge || attempt == 8) break;
    Side got_side = Side::kFront;
    if (bin_of(dir, &got_side) == bin && got_side == side) break;
    du = 0.5 + (du - 0.5) * (1 - kNearEdge);
    dv = 0.5 + (dv - 0.5) * (1 - kNearEdge);
  }
  return dir;
}

Vec3 HemisphereBins::sphere_direction(int sphere_bin, float u, float v) const {
  LOOM_CHECK_GE(sphere_bin, 0);
  LOOM_CHECK_LT(sphere_bin, sphere_count());
  const Side side = sphere_bin < count() ? Side::kFront : Side::kBack;
  return direction(sphere_bin % count(), side, u, v);
}

Vec3 HemisphereBins::square_to_hemisphere(float s, float t) {
  return square_to_hemisphere_d(double(s), double(t));
}

Vec2 HemisphereBins::hemisphere_to_square(Vec3 dir) {
  const Square sq = hemisphere_to_square_d(dir);
  return {static_cast<float>(sq.s), static_cast<float>(sq.t)};
}

}  // namespace loom
