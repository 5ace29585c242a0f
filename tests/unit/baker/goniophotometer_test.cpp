// Tests of the virtual goniophotometer (baker/goniophotometer.h, docs/design.md §4-5)
// and of the periodic tracer's seams (baker/periodic_tracer.h, docs/design.md §2).
//
// Samples are built by hand (no preparation, no CGAL). Every statistical
// tolerance comes from a standard error: derived in closed form where the
// scene allows (flat tiles), else the estimator's own reported one; the bound
// is 5 sigma per entry, and aggregates use a chi-square bound at z = 4
// (Wilson–Hilferty), i.e. a false alarm probability of about 3e-5.
#include "baker/goniophotometer.h"

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <functional>
#include <vector>

#include "common/bins.h"
#include "common/rng.h"

namespace loom::bake {
namespace {

constexpr double kSigmas = 5;

// --- Samples ----------------------------------------------------------------

MeshMaterial material(Rgb reflectance, Rgb transmittance = Rgb(0.0f)) {
  MeshMaterial m;
  m.name = "test";
  m.reflectance = reflectance;
  m.transmittance = transmittance;
  return m;
}

void add_quad(Mesh& mesh, Vec3 a, Vec3 b, Vec3 c, Vec3 d, uint32_t material_id) {
  const auto base = static_cast<uint32_t>(mesh.positions.size());
  for (Vec3 p : {a, b, c, d}) mesh.positions.push_back(p);
  for (uint32_t i : {0u, 1u, 2u, 0u, 2u, 3u}) mesh.indices.push_back(base + i);
  mesh.face_materials.push_back(material_id);
  mesh.face_materials.push_back(material_id);
}

// The plane z = 0 over the whole tile, slab z in [-1e-3, 1e-3].
Sample flat_tile(Rgb reflectance, Rgb transmittance = Rgb(0.0f)) {
  Sample s;
  s.mesh.materials.push_back(material(reflectance, transmittance));
  add_quad(s.mesh, {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, 0);
  s.z_min = -1e-3f;
  s.z_max = 1e-3f;
  return s;
}

// A thin sheet at z = 0 made of the 0.25 x 0.25 squares (i, j) of a 4 x 4
// grid for which `solid(i, j)`; slab z in [-1e-3, 1e-3].
Sample grid_sheet(const std::function<bool(int, int)>& solid, Rgb reflectance) {
  Sample s;
  s.mesh.materials.push_back(material(reflectance));
  for (int j = 0; j < 4; ++j) {
    for (int i = 0; i < 4; ++i) {
      if (!solid(i, j)) continue;
      const float x0 = 0.25f * float(i), x1 = 0.25f * float(i + 1);
      const float y0 = 0.25f * float(j), y1 = 0.25f * float(j + 1);
      add_quad(s.mesh, {x0, y0, 0}, {x1, y0, 0}, {x1, y1, 0}, {x0, y1, 0}, 0);
    }
  }
  s.z_min = -1e-3f;
  s.z_max = 1e-3f;
  return s;
}

bool in_center(int i) { return i == 1 || i == 2; }

// The sheet minus the hole [0.25, 0.75]^2.
Sample hole_sheet(Rgb reflectance) {
  return grid_sheet([](int i, int j) { return !(in_center(i) && in_center(j)); }, reflectance);
}

// The height field z = height(x, y) on a g x g vertex grid over the tile (a
// closed, hole-free surface when height is periodic), with the material of
// each grid cell chosen at its centre. Slab: the height range plus 1e-3.
Sample height_field(int g, const std::function<float(float, float)>& height, std::vector<MeshMaterial> materials,
                    const std::function<uint32_t(float, float)>& material_at) {
  Sample s;
  s.mesh.materials = std::move(materials);
  float lo = 1e30f, hi = -1e30f;
  for (int j = 0; j <= g; ++j) {
    for (int i = 0; i <= g; ++i) {
      const float x = float(i) / float(g), y = float(j) / float(g);
      const float z = height(x, y);
      lo = std::min(lo, z);
      hi = std::max(hi, z);
      s.mesh.positions.push_back({x, y, z});
    }
  }
  const auto vertex = [g](int i, int j) { return static_cast<uint32_t>(j * (g + 1) + i); };
  for (int j = 0; j < g; ++j) {
    for (int i = 0; i < g; ++i) {
      for (uint32_t v : {vertex(i, j), vertex(i + 1, j), vertex(i + 1, j + 1), vertex(i, j), vertex(i + 1, j + 1),
                         vertex(i, j + 1)})
        s.mesh.indices.push_back(v);
      const uint32_t m = material_at((float(i) + 0.5f) / float(g), (float(j) + 0.5f) / float(g));
      s.mesh.face_materials.push_back(m);
      s.mesh.face_materials.push_back(m);
    }
  }
  s.z_min = lo - 1e-3f;
  s.z_max = hi + 1e-3f;
  return s;
}

float bumps(float x, float y) {
  return 0.1f * std::sin(2 * kPi * x) * std::sin(2 * kPi * y);
}

Sample bumpy(Rgb reflectance) {
  return height_field(16, bumps, {material(reflectance)}, [](float, float) { return 0u; });
}

// The plane z = 0 with a closed box [0.25, 0.75]^2 x [0, 0.25] standing on it
// (no floor under the box: from below, light enters the box's cavity).
Sample box_bump(Rgb reflectance) {
  Sample s = hole_sheet(reflectance);
  const float a = 0.25f, b = 0.75f, h = 0.25f;
  add_quad(s.mesh, {a, a, 0}, {b, a, 0}, {b, a, h}, {a, a, h}, 0);
  add_quad(s.mesh, {b, a, 0}, {b, b, 0}, {b, b, h}, {b, a, h}, 0);
  add_quad(s.mesh, {b, b, 0}, {a, b, 0}, {a, b, h}, {b, b, h}, 0);
  add_quad(s.mesh, {a, b, 0}, {a, a, 0}, {a, a, h}, {a, b, h}, 0);
  add_quad(s.mesh, {a, a, h}, {b, a, h}, {b, b, h}, {a, b, h}, 0);
  s.z_max = h + 1e-3f;
  return s;
}

// --- Helpers ----------------------------------------------------------------

Result<BsdfTables> bake(const Sample& sample, const GonioOptions& options) {
  auto scene = PeriodicScene::build(sample);
  if (!scene) return scene.status();
  return bake_bsdf(*scene, options);
}

GonioOptions small_options(int levels, int bins_per_axis, int samples, int bounces = 16) {
  GonioOptions o;
  o.levels = levels;
  o.bins_per_axis = bins_per_axis;
  o.samples = samples;
  o.bounces = bounces;
  o.keep_standard_errors = true;
  // 32 replicas: an entry's error over its reported standard error is then
  // t-distributed with 31 degrees of freedom, P(|t| > kSigmas) ~ 2e-5 (with 8
  // it would be ~1.6e-3, tens of entries over 5 sigma in a table of 10^4).
  o.min_replicas = o.max_replicas = 32;
  return o;
}

size_t bsdf_index(int cells, int bins, int cu, int cv, int in, int out, int c) {
  return (((size_t(cv) * size_t(cells) + size_t(cu)) * size_t(bins) + size_t(in)) * size_t(bins) + size_t(out)) * 3 +
         size_t(c);
}

// Upper quantile of a chi-square variable with `dof` degrees of freedom at the
// standard normal quantile z (Wilson–Hilferty).
double chi_square_quantile(int dof, double z) {
  const double k = dof, v = 2 / (9 * k);
  return k * std::pow(1 - v + z * std::sqrt(v), 3);
}
constexpr double kChiSquareZ = 4;

// Checks brdf-like table `table[level]` of a flat tile against value[c] / pi at
// every level, cell, bin pair and channel, within kSigmas of the entry's
// reported standard error `se` (finest level, the replicas' spread; a level-l
// entry is the mean of 4^(L-1-l) finest cells, whose errors are independent
// or, sharing points, positively correlated: their largest se bounds it).
void expect_flat_table(const std::vector<std::vector<float>>& table, const std::vector<float>& se,
                       const HemisphereBins& bins, int levels, const Rgb& value, const char* what,
                       double sigmas = kSigmas) {
  const int b = bins.count();
  const int finest = 1 << (levels - 1);
  int failures = 0;
  for (int level = 0; level < levels; ++level) {
    const int cells = 1 << level, ratio = finest / cells;
    for (int cv = 0; cv < cells; ++cv)
      for (int cu = 0; cu < cells; ++cu)
        for (int in = 0; in < b; ++in)
          for (int out = 0; out < b; ++out)
            for (int c = 0; c < 3; ++c) {
              double sigma = 0;
              for (int fv = cv * ratio; fv < (cv + 1) * ratio; ++fv)
                for (int fu = cu * ratio; fu < (cu + 1) * ratio; ++fu)
                  sigma = std::max(sigma, double(se[bsdf_index(finest, b, fu, fv, in, out, c)]));
              const double got = double(table[size_t(level)][bsdf_index(cells, b, cu, cv, in, out, c)]);
              const double want = double(value[c]) / kPiD;
              const double tol = sigmas * sigma + 1e-6 * want;
              if (std::fabs(got - want) > tol && ++failures <= 5)
                ADD_FAILURE() << what << " level " << level << " cell (" << cu << "," << cv << ") bins " << in
                              << "->" << out << " channel " << c << ": " << got << " vs " << want << " (tol "
                              << tol << ")";
            }
  }
  EXPECT_EQ(failures, 0) << what;
}

bool all_zero(const std::vector<std::vector<float>>& levels_of_table) {
  for (const auto& t : levels_of_table)
    for (float v : t)
      if (v != 0) return false;
  return true;
}

// --- the incident directions --------------------------------------------------

TEST(GonioIncidentSampling, CosineWeightedInsideEachBin) {
  // Each bin of an N grid is 4 x 4 bins of the 4N grid: a direction sampled in
  // bin b must land in b, in sub-bin s with probability projsolid(s) / projsolid(b).
  Rng rng(11, 0);
  for (int n : {1, 2, 3, 5, 8}) {
    const HemisphereBins bins(n), fine(4 * n);
    const int per_bin = 4000;
    double chi2 = 0;
    int dof = 0, misplaced = 0;
    for (int bin = 0; bin < bins.count(); ++bin) {
      const Side side = bin % 2 ? Side::kBack : Side::kFront;
      std::vector<int> counts(16, 0);
      for (int k = 0; k < per_bin; ++k) {
        const Vec3 d = sample_bin_cosine(bins, bin, side, rng.uniform_double(), rng.uniform_double());
        Side got_side;
        if (bins.bin_of(d, &got_side) != bin || got_side != side) ++misplaced;
        const int sub = fine.bin_of(d);
        const int dc = sub % (4 * n) - 4 * (bin % n), dr = sub / (4 * n) - 4 * (bin / n);
        if (dc >= 0 && dc < 4 && dr >= 0 && dr < 4) ++counts[size_t(dr) * 4 + size_t(dc)];
      }
      for (int dr = 0; dr < 4; ++dr)
        for (int dc = 0; dc < 4; ++dc) {
          const int sub = (4 * (bin / n) + dr) * 4 * n + 4 * (bin % n) + dc;
          const double expected = per_bin * fine.proj_solid_angle(sub) / bins.proj_solid_angle(bin);
          const double d = counts[size_t(dr) * 4 + size_t(dc)] - expected;
          chi2 += d * d / expected;
        }
      dof += 15;
    }
    EXPECT_EQ(misplaced, 0) << "N " << n;
    EXPECT_LE(chi2, chi_square_quantile(dof, kChiSquareZ)) << "N " << n << ", dof " << dof;
  }
  // The extremes of the inputs stay inside the bin, off the horizon.
  const HemisphereBins bins(4);
  for (int bin = 0; bin < bins.count(); ++bin)
    for (double u : {0.0, 1.0})
      for (double v : {0.0, 1.0}) {
        const Vec3 d = sample_bin_cosine(bins, bin, Side::kFront, u, v);
        EXPECT_GT(d.z, 0.0f);
        EXPECT_EQ(bins.bin_of(d), bin);
      }
}

// --- (a) flat Lambertian tile ------------------------------------------------

TEST(GonioFlatTile, LambertianIsAlbedoOverPiEverywhere) {
  const Rgb albedo(0.2f, 0.5f, 0.8f);
  const Sample sample = flat_tile(albedo);
  // The defaults, with 64 replicas. An entry's error over its reported
  // standard error is then t-distributed with 63 degrees of freedom. The
  // entries of a cell that share an exit bin share that bin's escape noise,
  // so the table holds ~16 cells x 128 exit bins = 2048 independent groups
  // per side: 3 sigma would fail somewhere by chance in every run, 5 in ~4%
  // of runs (seed 1 of 32 replicas had one group at 5.5). 6 sigma: ~4e-4.
  GonioOptions options;
  options.keep_standard_errors = true;
  options.min_replicas = options.max_replicas = 64;
  auto tables = bake(sample, options);
  ASSERT_TRUE(tables) << tables.message();
  const HemisphereBins bins(options.bins_per_axis);
  for (int side = 0; side < 2; ++side) {
    expect_flat_table(tables->brdf[size_t(side)], tables->brdf_se[size_t(side)], bins, options.levels, albedo,
                      side == 0 ? "brdf front" : "brdf back", 6.0);
    EXPECT_TRUE(all_zero(tables->btdf[size_t(side)]));
    EXPECT_TRUE(all_zero(tables->transparency[size_t(side)]));
  }
  // Every walk leaves the plane at once: nothing truncated. An escape ray is
  // lost only when it runs kMaxCellCrossings cells inside the slab, i.e. at
  // |w.z| < 2e-3 / 4096 ~ 5e-7, which uniform directions in the outermost bins
  // reach with probability ~1e-6 each.
  EXPECT_EQ(tables->truncated_paths, 0u);
  EXPECT_LE(tables->lost_paths, tables->rays / 100000);
  const uint64_t cells = 16, sphere_bins = 128, samples = uint64_t(options.samples);
  EXPECT_EQ(tables->paths, uint64_t(tables->replicas) * cells * samples / 2);
  // At least one query per escape ray (2 per sphere bin) and transparency ray.
  EXPECT_GE(tables->rays, tables->paths * 2 * sphere_bins + uint64_t(tables->replicas) * cells * sphere_bins * samples);
  // The summary names every table, with its per-entry errors.
  for (const char* key : {"brdf_front", "btdf_front", "transparency_front", "albedo_front", "brdf_back",
                          "btdf_back", "transparency_back", "albedo_back"})
    EXPECT_TRUE(tables->error_summary.contains(key)) << key;
  EXPECT_GT(tables->error_summary["brdf_front"]["entries"].get<uint64_t>(), 0u);
  EXPECT_EQ(tables->error_summary["truncated_energy_fraction_front"].get<double>(), 0.0);
}

TEST(GonioFlatTile, DirectionalAlbedoIsTheAlbedo) {
  // Every walk leaves the plane at once: the directional albedo is the albedo,
  // up to how the points fall in the cells (the reported error).
  const Rgb albedo(0.3f, 0.6f, 0.9f);
  const Sample sample = flat_tile(albedo);
  const GonioOptions options = small_options(2, 4, 256);
  auto tables = bake(sample, options);
  ASSERT_TRUE(tables) << tables.message();
  const HemisphereBins bins(options.bins_per_axis);
  const int b = bins.count();
  for (int side = 0; side < 2; ++side)
    for (int cell = 0; cell < 4; ++cell)
      for (int in = 0; in < b; ++in)
        for (int c = 0; c < 3; ++c) {
          double a = 0;
          for (int out = 0; out < b; ++out)
            a += double(tables->brdf[size_t(side)][1][bsdf_index(2, b, cell % 2, cell / 2, in, out, c)]) *
                 bins.proj_solid_angle(out);
          const double se = double(tables->albedo_se[size_t(side)][(size_t(cell) * size_t(b) + size_t(in)) * 3 + size_t(c)]);
          EXPECT_NEAR(a, double(albedo[c]), kSigmas * se + 1e-5) << "side " << side << " cell " << cell << " bin " << in;
          // The points fall in the cells a few per cent unevenly, no more.
          EXPECT_LT(se, 0.02 * double(albedo[c]));
        }
}

TEST(GonioFlatTile, ThinSheetSplitsIntoBrdfAndBtdf) {
  const Rgb rho(0.3f, 0.2f, 0.1f), tau(0.5f, 0.6f, 0.7f);
  const Sample sample = flat_tile(rho, tau);
  const GonioOptions options = small_options(2, 4, 1024);
  auto tables = bake(sample, options);
  ASSERT_TRUE(tables) << tables.message();
  const HemisphereBins bins(options.bins_per_axis);
  for (int side = 0; side < 2; ++side) {
    expect_flat_table(tables->brdf[size_t(side)], tables->brdf_se[size_t(side)], bins, options.levels, rho, "brdf");
    expect_flat_table(tables->btdf[size_t(side)], tables->btdf_se[size_t(side)], bins, options.levels, tau, "btdf");
    EXPECT_TRUE(all_zero(tables->transparency[size_t(side)]));
  }
}

// --- (b) a sheet with a square hole ------------------------------------------

// Binomial standard error of a fraction t estimated from k rays (k/(k-1) as above).
double fraction_sigma(double t, int k) { return std::sqrt(std::max(0.0, t * (1 - t)) / std::max(1, k - 1)); }

TEST(GonioHoleSheet, TransparencyIsTheHoleFraction) {
  const Sample sample = hole_sheet(Rgb(0.5f));
  const GonioOptions options = small_options(1, 4, 256);
  auto tables = bake(sample, options);
  ASSERT_TRUE(tables) << tables.message();
  const HemisphereBins bins(options.bins_per_axis);
  // Whether a ray crosses depends on its entry point only (the sheet lies on
  // z = 0): a quarter of the light, whatever the direction.
  for (int side = 0; side < 2; ++side)
    for (int in = 0; in < bins.count(); ++in)
      EXPECT_NEAR(tables->transparency[size_t(side)][0][size_t(in)], 0.25,
                  kSigmas * fraction_sigma(0.25, options.samples))
          << "side " << side << " bin " << in;
  // Light hitting a flat opaque sheet goes straight back: no BTDF.
  EXPECT_TRUE(all_zero(tables->btdf[0]));
  EXPECT_TRUE(all_zero(tables->btdf[1]));
}

TEST(GonioHoleSheet, FinerCellsAreInsideOrOutsideTheHole) {
  const Sample sample = hole_sheet(Rgb(0.5f));
  const GonioOptions options = small_options(3, 4, 64);
  auto tables = bake(sample, options);
  ASSERT_TRUE(tables) << tables.message();
  const HemisphereBins bins(options.bins_per_axis);
  const int b = bins.count();
  const double edge = 1.0 / options.samples;
  // Each ray crosses the sheet exactly where it crosses z = 0, so a 4 x 4 cell
  // is all hole (transparency 1) or no hole (0). The only slack: an entry point
  // within float rounding (~1e-7) of the hole's edge may go either way, one ray
  // per item at most.
  for (int side = 0; side < 2; ++side) {
    const auto& level2 = tables->transparency[size_t(side)][2];
    for (int cv = 0; cv < 4; ++cv)
      for (int cu = 0; cu < 4; ++cu) {
        const bool hole = in_center(cu) && in_center(cv);
        for (int in = 0; in < b; ++in) {
          EXPECT_NEAR(level2[(size_t(cv) * 4 + size_t(cu)) * size_t(b) + size_t(in)], hole ? 1.0 : 0.0, edge)
              << "side " << side << " cell (" << cu << "," << cv << ") bin " << in;
        }
      }
    // Level 0 is the mean of 16 cells, 4 of them holes.
    for (int in = 0; in < b; ++in)
      EXPECT_NEAR(tables->transparency[size_t(side)][0][size_t(in)], 0.25, edge);
  }
}

TEST(GonioHoleSheet, LosslessSheetConservesEnergy) {
  // Reflectance + transmittance = 1 and one interaction at most: per incident
  // bin and channel sum_o (brdf + btdf) projsolid(o) + transparency = 1, within
  // the three parts' reported errors.
  const Sample sample =
      grid_sheet([](int i, int j) { return !(in_center(i) && in_center(j)); }, Rgb(0.6f, 0.3f, 0.0f));
  Sample lossless = sample;
  const Rgb tau(0.4f, 0.7f, 1.0f);
  lossless.mesh.materials[0].transmittance = tau;
  const GonioOptions options = small_options(2, 4, 256);
  auto tables = bake(lossless, options);
  ASSERT_TRUE(tables) << tables.message();
  const HemisphereBins bins(options.bins_per_axis);
  const int b = bins.count();
  for (int side = 0; side < 2; ++side)
    for (int cell = 0; cell < 4; ++cell)
      for (int in = 0; in < b; ++in)
        for (int c = 0; c < 3; ++c) {
          double total = double(tables->transparency[size_t(side)][1][size_t(cell) * size_t(b) + size_t(in)]);
          for (int out = 0; out < b; ++out) {
            const size_t e = bsdf_index(2, b, cell % 2, cell / 2, in, out, c);
            total += (double(tables->brdf[size_t(side)][1][e]) + double(tables->btdf[size_t(side)][1][e])) *
                     bins.proj_solid_angle(out);
          }
          // The three parts' reported errors, added (a bound whatever their correlation).
          const size_t a = (size_t(cell) * size_t(b) + size_t(in)) * 3 + size_t(c);
          const double se = double(tables->albedo_se[size_t(side)][a]) +
                            double(tables->transmitted_albedo_se[size_t(side)][a]) +
                            double(tables->transparency_se[size_t(side)][size_t(cell) * size_t(b) + size_t(in)]);
          EXPECT_NEAR(total, 1.0, kSigmas * se + 1e-5)
              << "side " << side << " cell " << cell << " bin " << in << " channel " << c;
        }
}

// Fins x = 0.5, z in [-h/2, h/2], one per period: a diffuse (constant radiance)
// beam over the whole hemisphere passes untouched in the fraction
// sqrt(1 + h^2) - h of its energy (Hottel's crossed strings), while the
// fraction of its directions (unweighted rays) would be about 0.449 for h = 0.5.
TEST(GonioHoleSheet, TransparencyIsAnEnergyFraction) {
  const float h = 0.5f;
  Sample fins;
  fins.mesh.materials.push_back(material(Rgb(0.5f)));
  add_quad(fins.mesh, {0.5f, 0, -h / 2}, {0.5f, 1, -h / 2}, {0.5f, 1, h / 2}, {0.5f, 0, h / 2}, 0);
  fins.z_min = -h / 2 - 1e-3f;
  fins.z_max = h / 2 + 1e-3f;
  const GonioOptions options = small_options(1, 1, 65536);
  auto tables = bake(fins, options);
  ASSERT_TRUE(tables) << tables.message();
  const double want = std::sqrt(1 + double(h) * double(h)) - double(h);
  for (int side = 0; side < 2; ++side)
    EXPECT_NEAR(tables->transparency[size_t(side)][0][0], want, kSigmas * fraction_sigma(want, options.samples))
        << "side " << side;
  // With 2 x 2 bins each bin is a quadrant of azimuths, all alike for fins.
  auto quadrants = bake(fins, small_options(1, 2, 16384));
  ASSERT_TRUE(quadrants) << quadrants.message();
  for (int side = 0; side < 2; ++side)
    for (size_t in = 0; in < 4; ++in)
      EXPECT_NEAR(quadrants->transparency[size_t(side)][0][in], want, kSigmas * fraction_sigma(want, 16384))
          << "side " << side << " bin " << in;
}

// --- layered sheets: many bounces, roulette, transmission ---------------------

// Two infinite Lambertian sheets, z = 0 (rho1, tau1) over z = -0.1 (rho2, tau2):
// after the first interaction all light is diffuse, and the adding equations
// give, per channel, R_front = rho1 + tau1^2 rho2 / (1 - rho1 rho2),
// R_back = rho2 + tau2^2 rho1 / (1 - rho1 rho2), T = tau1 tau2 / (1 - rho1 rho2),
// whatever the incident bin. The hero selection and Russian roulette (q < 1 for
// these colours) must keep every channel unbiased.
TEST(GonioLayers, TwoSheetsFollowTheAddingEquations) {
  const Rgb rho1(0.3f, 0.5f, 0.1f), tau1(0.6f, 0.2f, 0.8f), rho2(0.5f, 0.7f, 0.2f), tau2(0.3f, 0.1f, 0.6f);
  Sample layers;
  layers.mesh.materials = {material(rho1, tau1), material(rho2, tau2)};
  add_quad(layers.mesh, {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, 0);
  add_quad(layers.mesh, {0, 0, -0.1f}, {1, 0, -0.1f}, {1, 1, -0.1f}, {0, 1, -0.1f}, 1);
  layers.z_min = -0.101f;
  layers.z_max = 0.001f;
  const GonioOptions options = small_options(1, 2, 8192, 64);
  auto tables = bake(layers, options);
  ASSERT_TRUE(tables) << tables.message();
  const HemisphereBins bins(options.bins_per_axis);
  const int b = bins.count();
  for (int side = 0; side < 2; ++side) {
    const double absorbed_bound =
        (tables->lost_fraction[size_t(side)] + tables->truncated_fraction[size_t(side)]) * double(b);
    for (int c = 0; c < 3; ++c) {
      const double r1 = double(rho1[c]), t1 = double(tau1[c]), r2 = double(rho2[c]), t2 = double(tau2[c]);
      const double denominator = 1 - r1 * r2;
      const double want_r = side == 0 ? r1 + t1 * t1 * r2 / denominator : r2 + t2 * t2 * r1 / denominator;
      const double want_t = t1 * t2 / denominator;
      for (int in = 0; in < b; ++in) {
        double reflected = 0, transmitted = 0;
        for (int out = 0; out < b; ++out) {
          const size_t e = bsdf_index(1, b, 0, 0, in, out, c);
          reflected += double(tables->brdf[size_t(side)][0][e]) * bins.proj_solid_angle(out);
          transmitted += double(tables->btdf[size_t(side)][0][e]) * bins.proj_solid_angle(out);
        }
        const size_t a = size_t(in) * 3 + size_t(c);
        EXPECT_NEAR(reflected, want_r, kSigmas * double(tables->albedo_se[size_t(side)][a]) + absorbed_bound)
            << "side " << side << " bin " << in << " channel " << c;
        EXPECT_NEAR(transmitted, want_t, kSigmas * double(tables->transmitted_albedo_se[size_t(side)][a]) + absorbed_bound)
            << "side " << side << " bin " << in << " channel " << c;
      }
    }
  }
  EXPECT_TRUE(all_zero(tables->transparency[0]));
}

// --- (c) closed white samples: all the light comes back ----------------------

void expect_white_furnace(const Sample& sample, int bounces) {
  const GonioOptions options = small_options(1, 4, 1024, bounces);
  auto tables = bake(sample, options);
  ASSERT_TRUE(tables) << tables.message();
  const HemisphereBins bins(options.bins_per_axis);
  const int b = bins.count();
  for (int side = 0; side < 2; ++side) {
    // Energy that no table holds (lost, truncated): per item at most the side's
    // total fraction times the number of items.
    const double absorbed_bound =
        (tables->lost_fraction[size_t(side)] + tables->truncated_fraction[size_t(side)]) * double(b);
    // Light through cracks between triangles that share an edge: float-level,
    // ~1e-7 of the crossings; allow 1e-4.
    constexpr double kCrack = 1e-4;
    for (int in = 0; in < b; ++in) {
      double albedo = 0, transmitted = 0;
      for (int out = 0; out < b; ++out) {
        albedo += double(tables->brdf[size_t(side)][0][bsdf_index(1, b, 0, 0, in, out, 0)]) * bins.proj_solid_angle(out);
        transmitted +=
            double(tables->btdf[size_t(side)][0][bsdf_index(1, b, 0, 0, in, out, 0)]) * bins.proj_solid_angle(out);
      }
      const double se = double(tables->albedo_se[size_t(side)][size_t(in) * 3]);
      EXPECT_NEAR(albedo, 1.0, kSigmas * se + absorbed_bound + kCrack) << "side " << side << " bin " << in;
      EXPECT_LE(transmitted, kCrack);
      EXPECT_LE(tables->transparency[size_t(side)][0][size_t(in)], kCrack);
    }
  }
}

TEST(GonioClosed, WhiteBumpyFieldReflectsEverything) { expect_white_furnace(bumpy(Rgb(1.0f)), 200); }

TEST(GonioClosed, WhiteBoxBumpReflectsEverything) { expect_white_furnace(box_bump(Rgb(1.0f)), 200); }

// --- (d) reciprocity ---------------------------------------------------------

TEST(GonioReciprocity, LevelZeroFrontBrdfIsSymmetric) {
  const Sample sample = bumpy(Rgb(0.5f));
  const GonioOptions options = small_options(1, 4, 4096, 64);
  auto tables = bake(sample, options);
  ASSERT_TRUE(tables) << tables.message();
  const int b = 16;
  const auto& brdf = tables->brdf[0][0];
  const auto& se = tables->brdf_se[0];
  // The material is grey: the three channels are the same numbers, so only
  // channel 0 is independent.
  double chi2 = 0;
  int dof = 0;
  for (int i = 0; i < b; ++i)
    for (int o = i + 1; o < b; ++o) {
      const size_t io = bsdf_index(1, b, 0, 0, i, o, 0), oi = bsdf_index(1, b, 0, 0, o, i, 0);
      const double d = double(brdf[io]) - double(brdf[oi]);
      const double var = double(se[io]) * double(se[io]) + double(se[oi]) * double(se[oi]);
      ASSERT_GT(var, 0) << i << "," << o;
      EXPECT_LE(std::fabs(d), kSigmas * std::sqrt(var)) << "bins " << i << "," << o << ": " << brdf[io] << " vs "
                                                        << brdf[oi];
      chi2 += d * d / var;
      ++dof;
    }
  EXPECT_LE(chi2, chi_square_quantile(dof, kChiSquareZ)) << "dof " << dof;
  // The test has teeth: the BRDF is far from constant (no Lambertian in
  // disguise): a constant is rejected at the same significance.
  double mean = 0;
  for (size_t e = 0; e < brdf.size(); e += 3) mean += double(brdf[e]);
  mean /= double(b * b);
  double chi2_constant = 0;
  for (size_t e = 0; e < brdf.size(); e += 3) {
    const double d = double(brdf[e]) - mean;
    chi2_constant += d * d / (double(se[e]) * double(se[e]));
  }
  EXPECT_GT(chi2_constant, chi_square_quantile(b * b - 1, kChiSquareZ));
}

// --- (e) the pyramid ---------------------------------------------------------

TEST(GonioPyramid, ParentIsTheMeanOfItsChildren) {
  const Sample sample = height_field(
      8, bumps, {material(Rgb(0.9f, 0.5f, 0.1f), Rgb(0.05f)), material(Rgb(0.2f), Rgb(0.6f))},
      [](float x, float y) { return x + y < 0.8f ? 0u : 1u; });
  const GonioOptions options = small_options(4, 2, 4);
  auto tables = bake(sample, options);
  ASSERT_TRUE(tables) << tables.message();
  const size_t b = 4;
  int checked = 0;
  for (size_t side = 0; side < 2; ++side) {
    const auto check = [&](const std::vector<std::vector<float>>& t, size_t per_cell) {
      for (int level = 0; level + 1 < options.levels; ++level) {
        const size_t cells = size_t(1) << level;
        for (size_t v = 0; v < cells; ++v)
          for (size_t u = 0; u < cells; ++u)
            for (size_t e = 0; e < per_cell; ++e) {
              double mean = 0;
              for (size_t dv = 0; dv < 2; ++dv)
                for (size_t du = 0; du < 2; ++du)
                  mean += double(t[size_t(level) + 1][((2 * v + dv) * 2 * cells + 2 * u + du) * per_cell + e]);
              mean /= 4;
              const double got = double(t[size_t(level)][(v * cells + u) * per_cell + e]);
              // The mean is rounded once to float.
              ASSERT_NEAR(got, mean, 6e-8 * std::fabs(mean) + 1e-37);
              ++checked;
            }
      }
    };
    check(tables->brdf[side], b * b * 3);
    check(tables->btdf[side], b * b * 3);
    check(tables->transparency[side], b);
  }
  EXPECT_GT(checked, 0);
  // The transmissive sheet feeds the BTDF.
  EXPECT_FALSE(all_zero(tables->btdf[0]));
}

// --- (f) a half-period shift changes nothing at level 0 -----------------------

Sample patterned_field(float shift) {
  const auto height = [shift](float x, float y) {
    const float xs = x + shift;
    return 0.08f * std::sin(2 * kPi * xs) + 0.05f * std::cos(2 * kPi * (xs + 2 * y));
  };
  const auto material_at = [shift](float x, float y) {
    const float xs = x + shift - std::floor(x + shift);
    return xs < 0.5f && y < 0.75f ? 0u : 1u;
  };
  return height_field(16, height, {material(Rgb(0.8f)), material(Rgb(0.2f))}, material_at);
}

TEST(GonioShift, HalfPeriodShiftLeavesLevelZero) {
  // With 16 grid cells a shift of 0.5 is 8 cells: the shifted sample is the
  // same triangles translated by half a period and wrapped.
  const GonioOptions options = small_options(1, 4, 2048, 32);
  const Sample original = patterned_field(0.0f), shifted = patterned_field(0.5f);
  auto a = bake(original, options);
  auto b = bake(shifted, options);
  ASSERT_TRUE(a) << a.message();
  ASSERT_TRUE(b) << b.message();
  const size_t n = a->brdf[0][0].size();
  double chi2 = 0;
  int dof = 0;
  for (size_t e = 0; e < n; e += 3) {  // grey materials: channel 0 only
    const double d = double(a->brdf[0][0][e]) - double(b->brdf[0][0][e]);
    const double var = double(a->brdf_se[0][e]) * double(a->brdf_se[0][e]) + double(b->brdf_se[0][e]) * double(b->brdf_se[0][e]);
    ASSERT_GT(var, 0) << e;
    EXPECT_LE(std::fabs(d), kSigmas * std::sqrt(var)) << "entry " << e;
    chi2 += d * d / var;
    ++dof;
  }
  EXPECT_LE(chi2, chi_square_quantile(dof, kChiSquareZ)) << "dof " << dof;
}

// --- (f2) honest errors ----------------------------------------------------------

// Two bakes with different seeds differ, entry by entry, by sqrt(2) x the
// reported standard error: the root-mean-square of the differences over the
// root-mean-square of sqrt(se_a^2 + se_b^2) is 1 within 20% (a bound
// derived from the replicas' own noise: with 32 replicas a single se^2 has a
// relative spread of sqrt(2/31) = 25%, averaged here over thousands of entries).
TEST(GonioHonesty, TwoSeedsDifferByTheReportedError) {
  // An opaque height field (BRDF only) and a translucent one (BRDF and BTDF).
  for (const bool holed : {false, true}) {
  Sample sample = bumpy(Rgb(0.5f, 0.4f, 0.3f));
  if (holed) sample.mesh.materials[0].transmittance = Rgb(0.4f, 0.3f, 0.2f);
  GonioOptions options = small_options(2, 4, 32);
  options.seed = 11;
  auto a = bake(sample, options);
  options.seed = 12;
  auto b = bake(sample, options);
  ASSERT_TRUE(a) << a.message();
  ASSERT_TRUE(b) << b.message();
  for (size_t side = 0; side < 2; ++side) {
    const auto check = [&](const std::vector<float>& va, const std::vector<float>& vb, const std::vector<float>& sa,
                           const std::vector<float>& sb, const char* what) {
      double diff2 = 0, var = 0;
      size_t n = 0;
      for (size_t e = 0; e < va.size(); ++e) {
        if (!(va[e] > 0 && vb[e] > 0)) continue;
        const double d = double(va[e]) - double(vb[e]);
        diff2 += d * d;
        var += double(sa[e]) * double(sa[e]) + double(sb[e]) * double(sb[e]);
        ++n;
      }
      ASSERT_GT(n, 100u) << what;
      const double ratio = std::sqrt(diff2 / var);
      EXPECT_GT(ratio, 0.8) << what << " side " << side << ": the errors are overstated";
      EXPECT_LT(ratio, 1.2) << what << " side " << side << ": the errors are understated";
    };
    const size_t finest = size_t(options.levels - 1);
    check(a->brdf[side][finest], b->brdf[side][finest], a->brdf_se[side], b->brdf_se[side], "brdf");
    if (holed) check(a->btdf[side][finest], b->btdf[side][finest], a->btdf_se[side], b->btdf_se[side], "btdf");
  }
  }
}

// --- (g) determinism -----------------------------------------------------------

TEST(GonioDeterminism, SameSeedSameTablesForAnyThreadCount) {
  const Sample sample = bumpy(Rgb(0.7f, 0.5f, 0.3f));
  GonioOptions options = small_options(2, 2, 16);
  const auto run_with = [&](int threads, uint64_t seed) {
    options.seed = seed;
    tbb::task_arena arena(threads);
    Result<BsdfTables> result = Status::error("not run");
    arena.execute([&] { result = bake(sample, options); });
    return result;
  };
  auto one = run_with(1, 7);
  auto two = run_with(2, 7);
  auto other = run_with(2, 8);
  ASSERT_TRUE(one && two && other);
  for (size_t side = 0; side < 2; ++side) {
    EXPECT_EQ(one->brdf[side], two->brdf[side]);
    EXPECT_EQ(one->btdf[side], two->btdf[side]);
    EXPECT_EQ(one->transparency[side], two->transparency[side]);
    EXPECT_EQ(one->brdf_se[side], two->brdf_se[side]);
  }
  EXPECT_EQ(one->rays, two->rays);
  EXPECT_EQ(one->error_summary, two->error_summary);
  EXPECT_NE(one->brdf[0], other->brdf[0]);
}

TEST(GonioDeterminism, EveryItemHasItsOwnStream) {
  // On a flat tile an item's exit bins are a multinomial draw of K = 256 rays
  // into 16 bins: two items with the same counts everywhere (chance ~1e-15 per
  // pair) share a random stream.
  const Sample sample = flat_tile(Rgb(0.5f));
  auto tables = bake(sample, small_options(3, 4, 256));
  ASSERT_TRUE(tables) << tables.message();
  const size_t block = 16 * 3, items = 16 * 16;
  std::vector<std::vector<float>> rows;
  for (size_t side = 0; side < 2; ++side)
    for (size_t item = 0; item < items; ++item)
      rows.emplace_back(tables->brdf[side][2].begin() + std::ptrdiff_t(item * block),
                        tables->brdf[side][2].begin() + std::ptrdiff_t((item + 1) * block));
  int same = 0;
  for (size_t a = 0; a < rows.size(); ++a)
    for (size_t b = a + 1; b < rows.size(); ++b) same += rows[a] == rows[b];
  EXPECT_EQ(same, 0);
}

// --- options and materials -------------------------------------------------------

TEST(GonioRefusal, AbsurdOptionsAreRefused) {
  const Sample sample = flat_tile(Rgb(0.5f));
  auto scene = PeriodicScene::build(sample);
  ASSERT_TRUE(scene) << scene.message();
  const auto refused = [&](const std::function<void(GonioOptions&)>& change, const char* word) {
    GonioOptions o = small_options(1, 2, 1);
    change(o);
    auto r = bake_bsdf(*scene, o);
    EXPECT_FALSE(r) << word;
    if (!r) {
      EXPECT_NE(r.message().find(word), std::string::npos) << r.message();
    }
  };
  refused([](GonioOptions& o) { o.bins_per_axis = 0; }, "bins_per_axis");
  refused([](GonioOptions& o) { o.bins_per_axis = kGonioMaxBinsPerAxis + 1; }, "bins_per_axis");
  refused([](GonioOptions& o) { o.levels = 0; }, "levels");
  refused([](GonioOptions& o) { o.levels = kGonioMaxLevels + 1; }, "levels");
  refused([](GonioOptions& o) { o.samples = 0; }, "samples");
  refused([](GonioOptions& o) { o.samples = kGonioMaxSamples + 1; }, "samples");
  refused([](GonioOptions& o) { o.bounces = 0; }, "bounces");
  refused([](GonioOptions& o) { o.bounces = kGonioMaxBounces + 1; }, "bounces");
  refused([](GonioOptions& o) { o.levels = 8; o.bins_per_axis = 32; }, "GiB");
  // The smallest legal bake runs.
  auto ok = bake_bsdf(*scene, small_options(1, 1, 1, 1));
  ASSERT_TRUE(ok) << ok.message();
  EXPECT_EQ(ok->brdf[0][0].size(), 3u);
}

TEST(GonioRefusal, UnphysicalMaterialsAreRefused) {
  {
    const Sample sample = flat_tile(Rgb(0.7f), Rgb(0.5f));
    auto r = bake(sample, small_options(1, 2, 1));
    ASSERT_FALSE(r);
    EXPECT_NE(r.message().find("more than it receives"), std::string::npos) << r.message();
  }
  {
    Sample sample = flat_tile(Rgb(0.5f));
    sample.mesh.face_materials.pop_back();
    auto r = bake(sample, small_options(1, 2, 1));
    ASSERT_FALSE(r);
    EXPECT_NE(r.message().find("face materials"), std::string::npos) << r.message();
  }
  {
    Sample sample = flat_tile(Rgb(0.5f));
    sample.mesh.face_materials[1] = 3;
    auto r = bake(sample, small_options(1, 2, 1));
    ASSERT_FALSE(r);
    EXPECT_NE(r.message().find("material 3"), std::string::npos) << r.message();
  }
}

// --- (h) the periodic tracer's seams ------------------------------------------------

// A wall x = 0.97 (or y = 0.97 with `along_y`) across the tile, slab z in [-0.5, 0.5].
Sample wall_sample(bool along_y) {
  Sample s;
  s.mesh.materials.push_back(material(Rgb(0.5f)));
  const auto p = [along_y](float a, float b, float z) { return along_y ? Vec3(b, a, z) : Vec3(a, b, z); };
  add_quad(s.mesh, p(0.97f, 0, -0.4f), p(0.97f, 1, -0.4f), p(0.97f, 1, 0.4f), p(0.97f, 0, 0.4f), 0);
  s.z_min = -0.5f;
  s.z_max = 0.5f;
  return s;
}

TEST(PeriodicSeam, RayLeavingThroughXZeroContinuesAtXOne) {
  const Sample sample = wall_sample(false);
  auto scene = PeriodicScene::build(sample);
  ASSERT_TRUE(scene) << scene.message();
  const float tol = 1e-5f;
  // From x = 0.05 toward -x: crosses the seam, meets the wall 0.08 away.
  PeriodicHit h = scene->trace({0.05f, 0.5f, 0.1f}, {-1, 0, 0});
  ASSERT_EQ(h.end, TraceEnd::kHit);
  EXPECT_NEAR(h.distance, 0.08f, tol);
  EXPECT_NEAR(h.point.x, 0.97f, tol);
  EXPECT_NEAR(h.point.y, 0.5f, tol);
  EXPECT_NEAR(std::fabs(h.normal.x), 1.0f, tol);
  // The same ray started in another tile of the tiling.
  PeriodicHit far = scene->trace({5.05f, -3.5f, 0.1f}, {-1, 0, 0});
  ASSERT_EQ(far.end, TraceEnd::kHit);
  EXPECT_NEAR(far.distance, 0.08f, 1e-4f);
  // From x = 0.9 toward +x: the wall without a seam; from 0.99: the next tile's wall.
  h = scene->trace({0.9f, 0.5f, 0.1f}, {1, 0, 0});
  ASSERT_EQ(h.end, TraceEnd::kHit);
  EXPECT_NEAR(h.distance, 0.07f, tol);
  h = scene->trace({0.99f, 0.5f, 0.1f}, {1, 0, 0});
  ASSERT_EQ(h.end, TraceEnd::kHit);
  EXPECT_NEAR(h.distance, 0.98f, tol);
  // Diagonally through the corner: wraps in both x and y.
  const Vec3 diagonal = normalize(Vec3(-1, -1, 0));
  h = scene->trace({0.05f, 0.05f, 0.1f}, diagonal);
  ASSERT_EQ(h.end, TraceEnd::kHit);
  EXPECT_NEAR(h.distance, 0.08f * std::sqrt(2.0f), tol);
  EXPECT_NEAR(h.point.x, 0.97f, tol);
  EXPECT_NEAR(h.point.y, 0.97f, tol);
  // Above the wall's top the ray runs along the slab forever: lost.
  EXPECT_EQ(scene->trace({0.05f, 0.5f, 0.45f}, {-1, 0, 0}).end, TraceEnd::kLost);
  // Up and down it leaves the slab.
  h = scene->trace({0.5f, 0.5f, 0.0f}, {0, 0, 1});
  EXPECT_EQ(h.end, TraceEnd::kExitFront);
  EXPECT_NEAR(h.distance, 0.5f, tol);
  EXPECT_EQ(scene->trace({0.5f, 0.5f, 0.0f}, {0, 0, -1}).end, TraceEnd::kExitBack);
  EXPECT_TRUE(scene->escapes({0.5f, 0.5f, 0.0f}, normalize(Vec3(0, 1, 1))));
}

TEST(PeriodicSeam, RayLeavingThroughYZeroContinuesAtYOne) {
  const Sample sample = wall_sample(true);
  auto scene = PeriodicScene::build(sample);
  ASSERT_TRUE(scene) << scene.message();
  const float tol = 1e-5f;
  PeriodicHit h = scene->trace({0.3f, 0.05f, -0.2f}, {0, -1, 0});
  ASSERT_EQ(h.end, TraceEnd::kHit);
  EXPECT_NEAR(h.distance, 0.08f, tol);
  EXPECT_NEAR(h.point.y, 0.97f, tol);
  // Both sides of the seam see the same wall: from just below y = 1 going +y
  // the wall is the next tile's, 0.97 + 1 - 0.999 away.
  h = scene->trace({0.3f, 0.999f, -0.2f}, {0, 1, 0});
  ASSERT_EQ(h.end, TraceEnd::kHit);
  EXPECT_NEAR(h.distance, 0.971f, tol);
  // A slanted ray through the seam.
  const Vec3 slanted = normalize(Vec3(0.3f, -1, 0.05f));
  h = scene->trace({0.3f, 0.05f, -0.2f}, slanted);
  ASSERT_EQ(h.end, TraceEnd::kHit);
  EXPECT_NEAR(h.distance * -slanted.y, 0.08f, tol);
}

TEST(PeriodicSeam, GoniophotometerSeesNoSeamOnAFlatTile) {
  // The flat tile's two triangles meet on a diagonal and at the tile's edges;
  // no ray of a bake gets through (transparency stays 0 at every cell).
  const Sample sample = flat_tile(Rgb(0.5f));
  auto tables = bake(sample, small_options(3, 2, 64));
  ASSERT_TRUE(tables) << tables.message();
  EXPECT_TRUE(all_zero(tables->transparency[0]));
  EXPECT_TRUE(all_zero(tables->transparency[1]));
  EXPECT_EQ(tables->lost_paths, 0u);
}

}  // namespace
}  // namespace loom::bake
