// Self-shadow maps and texture-scale inter-reflection F_i on samples built by
// hand: a flat tile (nothing to shadow, nothing to inter-reflect), a V-groove
// (shadow bits predicted from the plane equations; F_i against an independent
// Monte Carlo that intersects the groove's planes analytically) and two
// parallel thin sheets (F_i exact: every ray hits the other sheet).
#include <gtest/gtest.h>

#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "baker/interreflection.h"
#include "baker/periodic_tracer.h"
#include "baker/sample.h"
#include "baker/shadow_maps.h"
#include "common/bins.h"
#include "common/progress.h"
#include "formats/pack.h"

namespace loom::bake {
namespace {

constexpr int kBins = 4;  // N: 16 bins a hemisphere, 32 a sphere

bool bit(const ShadowMaps& maps, size_t patch, int sphere_bin, size_t words_per_patch) {
  return (maps.words[patch * words_per_patch + size_t(sphere_bin) / 64] >> (size_t(sphere_bin) % 64)) & 1u;
}

float value(const Interreflection& f, size_t patch, int sphere_bin, int channel, int sphere_bins) {
  return f.values[(patch * size_t(sphere_bins) + size_t(sphere_bin)) * 3 + size_t(channel)];
}
float std_error(const Interreflection& f, size_t patch, int sphere_bin, int channel, int sphere_bins) {
  return f.std_error[(patch * size_t(sphere_bins) + size_t(sphere_bin)) * 3 + size_t(channel)];
}

// Appends triangle (a, b, c), wound so that its normal (b-a)x(c-a) points along `front`.
void add_triangle(Mesh& mesh, Vec3 a, Vec3 b, Vec3 c, Vec3 front, uint32_t material = 0) {
  if (dot(cross(b - a, c - a), front) < 0) std::swap(b, c);
  const auto base = static_cast<uint32_t>(mesh.positions.size());
  mesh.positions.insert(mesh.positions.end(), {a, b, c});
  mesh.indices.insert(mesh.indices.end(), {base, base + 1, base + 2});
  mesh.face_materials.push_back(material);
}

// A horizontal sheet z = height over the tile, cells x cells quads of two triangles.
void add_sheet(Mesh& mesh, int cells, float height, Vec3 front, uint32_t material) {
  for (int iy = 0; iy < cells; ++iy) {
    for (int ix = 0; ix < cells; ++ix) {
      const float x0 = float(ix) / float(cells), x1 = float(ix + 1) / float(cells);
      const float y0 = float(iy) / float(cells), y1 = float(iy + 1) / float(cells);
      add_triangle(mesh, {x0, y0, height}, {x1, y0, height}, {x1, y1, height}, front, material);
      add_triangle(mesh, {x0, y0, height}, {x1, y1, height}, {x0, y1, height}, front, material);
    }
  }
}

// ---------------------------------------------------------------------------
// The V-groove: two planes meeting at x = 0.5, z = 0, rising to ridges z = h at
// x = 0 and x = 1; extruded along y. Face 0 (x < 0.5) is z = h (1 - 2x), face 1
// (x > 0.5) z = h (2x - 1); both front sides face the open groove. A face point
// has parameters (s, y): s in [0, 1] from the crease (s = 0) to the ridge
// (s = 1), i.e. x = 0.5 -+ 0.5 s, z = h s. Each face is cut into `strips` along s
// and `cells` along y; each (strip, cell) quad into triangle type 0 with corners
// (s0,y0) (s1,y0) (s1,y1) and type 1 with (s0,y0) (s1,y1) (s0,y1).

struct GroovePatch {
  int face, strip, cell, type;
};

struct Groove {
  double h = 0.5;
  int strips = 6, cells = 3;
  Rgb rho{0.8f, 0.5f, 0.2f};
  Sample sample;
  std::vector<GroovePatch> patches;  // per triangle of sample.mesh

  Vec3 point(int face, double s, double y) const {
    const double x = face == 0 ? 0.5 - 0.5 * s : 0.5 + 0.5 * s;
    return {float(x), float(y), float(h * s)};
  }
  // Unit front normal, in double.
  void normal(int face, double n[3]) const {
    const double len = std::sqrt(4 * h * h + 1);
    n[0] = (face == 0 ? 2 * h : -2 * h) / len;
    n[1] = 0;
    n[2] = 1 / len;
  }
  // Patch-class index of (face, strip, type); the `cells` translates along y are
  // copies of each other, so they share one.
  int class_of(int face, int strip, int type) const { return (face * strips + strip) * 2 + type; }
  int class_count() const { return 2 * strips * 2; }
};

Groove make_groove(double h = 0.5) {
  Groove g;
  g.h = h;
  g.sample.mesh.materials.push_back(MeshMaterial{"groove", g.rho, Rgb(0.0f), Rgb(0.0f)});
  for (int face = 0; face < 2; ++face) {
    double n[3];
    g.normal(face, n);
    const Vec3 front{float(n[0]), float(n[1]), float(n[2])};
    for (int strip = 0; strip < g.strips; ++strip) {
      const double s0 = double(strip) / g.strips, s1 = double(strip + 1) / g.strips;
      for (int cell = 0; cell < g.cells; ++cell) {
        const double y0 = double(cell) / g.cells, y1 = double(cell + 1) / g.cells;
        add_triangle(g.sample.mesh, g.point(face, s0, y0), g.point(face, s1, y0), g.point(face, s1, y1), front);
        g.patches.push_back({face, strip, cell, 0});
        add_triangle(g.sample.mesh, g.point(face, s0, y0), g.point(face, s1, y1), g.point(face, s0, y1), front);
        g.patches.push_back({face, strip, cell, 1});
      }
    }
  }
  g.sample.z_min = -1e-3f;
  g.sample.z_max = float(g.h) + 1e-3f;
  return g;
}

// Whether light from unit direction w reaches the point at parameter s of a
// face's front side, derived from the plane equations: with a = the component
// of w toward the opposite face, a <= 0 climbs faster than the own face and
// escapes; otherwise the ray reaches the opposite ridge (horizontal distance
// 0.5 + 0.5 s) at height h s + (0.5 + 0.5 s) w_z / a and escapes iff that is
// above h. Returns that height minus h (> 0: lit), or +inf when a <= 0.
double ridge_clearance(const Groove& g, int face, double s, const double w[3]) {
  const double a = face == 0 ? w[0] : -w[0];
  if (a <= 0) return std::numeric_limits<double>::infinity();
  return g.h * s + (0.5 + 0.5 * s) * w[2] / a - g.h;
}

// Fraction of patch class (face, strip, type)'s area whose front side light from
// w reaches. Lit points are s > s* = (h - m/2) / (h + m/2), m = w_z / a (from
// ridge_clearance = 0; h + m/2 > 0 on the front side); s is linear over the
// triangle with density growing from s0 (type 0) or shrinking to s1 (type 1).
double lit_fraction(const Groove& g, int face, int strip, int type, const double w[3]) {
  double n[3];
  g.normal(face, n);
  if (n[0] * w[0] + n[1] * w[1] + n[2] * w[2] <= 0) return 0;  // w is behind the front side
  const double a = face == 0 ? w[0] : -w[0];
  if (a <= 0) return 1;
  const double m = w[2] / a;
  const double s_star = (g.h - m / 2) / (g.h + m / 2);
  const double s0 = double(strip) / g.strips;
  const double t = std::clamp((s_star - s0) * g.strips, 0.0, 1.0);
  return type == 0 ? 1 - t * t : (1 - t) * (1 - t);
}

// The nearest crossing of the ray (p, d) (d unit, 3D) with the groove's faces in
// periods -1..1, found in the x-z cross-section (the groove is invariant along y).
struct GrooveHit {
  bool hit = false;
  int face = 0;
  double s = 0, t = 0;
};

GrooveHit intersect_groove(const Groove& g, const double p[3], const double d[3]) {
  GrooveHit best;
  best.t = std::numeric_limits<double>::infinity();
  for (int period = -1; period <= 1; ++period) {
    for (int face = 0; face < 2; ++face) {
      // Segment from the crease A = (0.5 + period, 0) to the ridge B.
      const double ax = 0.5 + period, az = 0;
      const double bx = face == 0 ? period : 1.0 + period, bz = g.h;
      const double ex = bx - ax, ez = bz - az;
      // p + t d = A + u (B - A) in (x, z).
      const double det = ex * d[2] - d[0] * ez;
      if (std::fabs(det) < 1e-15) continue;
      const double rx = ax - p[0], rz = az - p[2];
      const double t = (ex * rz - ez * rx) / det;
      const double u = (d[0] * rz - d[2] * rx) / det;
      if (t > 1e-9 && u >= 0 && u <= 1 && t < best.t) best = {true, face, u, t};
    }
  }
  return best;
}

// Brute-force F for every patch class and sphere bin, channel-free: F_c =
// rho_c^2 / pi * mean(g) where g = (n_hit . w)^+ * lit_fraction(hit patch) for a
// cosine-weighted ray from a uniform point of the class's triangle (cell 0).
struct BruteForce {
  std::vector<double> mean, std_error;  // [class][sphere bin] of g
  int back_hits = 0;
};

BruteForce brute_force(const Groove& g, const HemisphereBins& bins, int samples, uint64_t seed) {
  const int sphere_bins = bins.sphere_count();
  std::vector<std::array<double, 3>> w(static_cast<size_t>(sphere_bins));
  for (int k = 0; k < sphere_bins; ++k) {
    const Vec3 v = bins.sphere_direction(k);
    w[size_t(k)] = {double(v.x), double(v.y), double(v.z)};
  }
  // Per hit class and bin, the radiosity factor (n_j . w)^+ V_j.
  std::vector<double> g_of(size_t(g.class_count()) * size_t(sphere_bins));
  for (int face = 0; face < 2; ++face) {
    double n[3];
    g.normal(face, n);
    for (int strip = 0; strip < g.strips; ++strip)
      for (int type = 0; type < 2; ++type)
        for (int k = 0; k < sphere_bins; ++k) {
          const double* wk = w[size_t(k)].data();
          const double cos_nw = n[0] * wk[0] + n[1] * wk[1] + n[2] * wk[2];
          g_of[size_t(g.class_of(face, strip, type)) * size_t(sphere_bins) + size_t(k)] =
              std::max(0.0, cos_nw) * lit_fraction(g, face, strip, type, wk);
        }
  }

  BruteForce out;
  out.mean.assign(g_of.size(), 0);
  out.std_error.assign(g_of.size(), 0);
  std::mt19937_64 engine(seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::vector<double> sum(static_cast<size_t>(sphere_bins)), sum_sq(static_cast<size_t>(sphere_bins));
  for (int face = 0; face < 2; ++face) {
    double n[3];
    g.normal(face, n);
    const double t2[3] = {-n[2], 0, n[0]};  // with (0, 1, 0) and n, an orthonormal frame
    for (int strip = 0; strip < g.strips; ++strip) {
      const double s0 = double(strip) / g.strips, s1 = double(strip + 1) / g.strips, y1 = 1.0 / g.cells;
      for (int type = 0; type < 2; ++type) {
        const double corner[3][2] = {{s0, 0}, {s1, type == 0 ? 0 : y1}, {type == 0 ? s1 : s0, y1}};
        std::fill(sum.begin(), sum.end(), 0);
        std::fill(sum_sq.begin(), sum_sq.end(), 0);
        for (int i = 0; i < samples; ++i) {
          double u1 = uniform(engine), u2 = uniform(engine);
          if (u1 + u2 > 1) u1 = 1 - u1, u2 = 1 - u2;
          const double s = corner[0][0] + u1 * (corner[1][0] - corner[0][0]) + u2 * (corner[2][0] - corner[0][0]);
          const double y = corner[0][1] + u1 * (corner[1][1] - corner[0][1]) + u2 * (corner[2][1] - corner[0][1]);
          const double p[3] = {face == 0 ? 0.5 - 0.5 * s : 0.5 + 0.5 * s, y, g.h * s};
          // Cosine-weighted (Malley): uniform on the disk, lifted.
          const double r = std::sqrt(uniform(engine)), phi = 2 * kPiD * uniform(engine);
          const double lx = r * std::cos(phi), ly = r * std::sin(phi), lz = std::sqrt(std::max(0.0, 1 - r * r));
          const double d[3] = {t2[0] * lx + n[0] * lz, ly, t2[2] * lx + n[2] * lz};
          const GrooveHit hit = intersect_groove(g, p, d);
          if (!hit.hit) continue;  // escaped: g = 0 for every bin
          double nh[3];
          g.normal(hit.face, nh);
          if (nh[0] * d[0] + nh[2] * d[2] > 0) {  // the opaque underside: never lit from the front
            ++out.back_hits;
            continue;
          }
          double y_hit = y + hit.t * d[1];
          y_hit -= std::floor(y_hit);
          const double su = std::clamp(hit.s * g.strips, 0.0, g.strips - 1e-12);
          const int hit_strip = int(su);
          const double yu = std::clamp(y_hit * g.cells, 0.0, g.cells - 1e-12);
          const double fu = su - hit_strip, fv = yu - std::floor(yu);
          const int hit_type = fu >= fv ? 0 : 1;
          const double* row = &g_of[size_t(g.class_of(hit.face, hit_strip, hit_type)) * size_t(sphere_bins)];
          for (int k = 0; k < sphere_bins; ++k) {
            sum[size_t(k)] += row[k];
            sum_sq[size_t(k)] += row[k] * row[k];
          }
        }
        const size_t cls = size_t(g.class_of(face, strip, type));
        for (int k = 0; k < sphere_bins; ++k) {
          const double mean = sum[size_t(k)] / samples;
          const double var = std::max(0.0, sum_sq[size_t(k)] / samples - mean * mean) / (samples - 1);
          out.mean[cls * size_t(sphere_bins) + size_t(k)] = mean;
          out.std_error[cls * size_t(sphere_bins) + size_t(k)] = std::sqrt(var);
        }
      }
    }
  }
  return out;
}

// ---------------------------------------------------------------------------

TEST(ShadowMaps, FlatTileIsUnoccludedEverywhere) {
  Sample sample;
  sample.mesh.materials.push_back(MeshMaterial{"white", Rgb(0.5f), Rgb(0.0f), Rgb(0.0f)});
  add_sheet(sample.mesh, 4, 0.0f, {0, 0, 1}, 0);
  sample.z_min = -1e-3f;
  sample.z_max = 1e-3f;
  auto scene = PeriodicScene::build(sample);
  ASSERT_TRUE(scene) << scene.message();

  const size_t patches = sample.mesh.triangle_count();
  Progress progress("shadow", patches, false);
  ShadowOptions options;
  options.bins_per_axis = kBins;
  options.rays_per_bin = 4;
  options.progress = &progress;
  auto maps = bake_shadow_maps(*scene, options);
  ASSERT_TRUE(maps) << maps.message();
  const size_t words = size_t(shadow_words_per_patch(kBins));
  ASSERT_EQ(maps->words.size(), patches * words);
  ASSERT_EQ(maps->sample_points.size(), patches);
  EXPECT_EQ(progress.done(), patches);
  EXPECT_EQ(maps->rays, uint64_t(patches) * 2 * kBins * kBins * 4);
  const int sphere_bins = 2 * kBins * kBins;
  for (size_t p = 0; p < patches; ++p) {
    // A sheet with no holes: the front (upward) bits see the sky from above it,
    // the back bits the ground below it, both through the periodic tiling.
    for (int s = 0; s < sphere_bins; ++s) EXPECT_TRUE(bit(*maps, p, s, words)) << "patch " << p << " bin " << s;
    for (int s = sphere_bins; s < int(64 * words); ++s) EXPECT_FALSE(bit(*maps, p, s, words)) << "padding bit " << s;
    EXPECT_EQ(maps->sample_points[p].z, 0.0f);
  }
}

TEST(Interreflection, FlatTileHasNoInterreflection) {
  Sample sample;
  sample.mesh.materials.push_back(MeshMaterial{"white", Rgb(0.9f), Rgb(0.0f), Rgb(0.0f)});
  add_sheet(sample.mesh, 4, 0.0f, {0, 0, 1}, 0);
  sample.z_min = -1e-3f;
  sample.z_max = 1e-3f;
  auto scene = PeriodicScene::build(sample);
  ASSERT_TRUE(scene) << scene.message();

  const size_t patches = sample.mesh.triangle_count();
  Progress progress("F_i", patches, false);
  InterreflectionOptions options;
  options.bins_per_axis = kBins;
  options.form_factor_rays = 256;
  options.visibility_rays = 4;
  options.progress = &progress;
  auto f = bake_interreflection(*scene, options);
  ASSERT_TRUE(f) << f.message();
  ASSERT_EQ(f->values.size(), patches * 2 * kBins * kBins * 3);
  ASSERT_EQ(f->std_error.size(), f->values.size());
  EXPECT_EQ(progress.done(), patches);
  // Form-factor rays count one Embree query per tile cell crossed; visibility rays count once.
  EXPECT_GE(f->rays, uint64_t(patches) * (256 + 2 * kBins * kBins * 4));
  for (const float v : f->values) ASSERT_EQ(v, 0.0f);
  for (const float e : f->std_error) ASSERT_EQ(e, 0.0f);
  EXPECT_EQ(f->mean_std_error, 0.0);
}

// Shadow bits of the V-groove against ridge_clearance. With one ray per bin (its
// centre) every bin whose centre is clearly on the front side and clear of the
// shadow boundary is checked; with four jittered rays, only bins that lie wholly
// on one side (a 9 x 9 grid over the bin, edges included, agrees), where every
// ray agrees. N = 8 and a steep groove (h = 1) make such bins common.
struct GrooveShadowCase {
  int rays_per_bin;
  bool whole_bin;
};

class ShadowMapsVGroove : public testing::TestWithParam<GrooveShadowCase> {};

TEST_P(ShadowMapsVGroove, BlocksDirectionsTowardTheOppositeFace) {
  const GrooveShadowCase param = GetParam();
  constexpr int kShadowBins = 8;
  const Groove g = make_groove(1.0);
  auto scene = PeriodicScene::build(g.sample);
  ASSERT_TRUE(scene) << scene.message();
  ShadowOptions options;
  options.bins_per_axis = kShadowBins;
  options.rays_per_bin = param.rays_per_bin;
  options.seed = 7;
  auto maps = bake_shadow_maps(*scene, options);
  ASSERT_TRUE(maps) << maps.message();

  const HemisphereBins bins(kShadowBins);
  const size_t words = size_t(shadow_words_per_patch(kShadowBins));
  const int grid = param.whole_bin ? 8 : 0;
  int checked_lit = 0, checked_shadowed = 0, shadowed_at_bottom = 0;
  for (size_t p = 0; p < g.patches.size(); ++p) {
    const GroovePatch& gp = g.patches[p];
    const Vec3 c = maps->sample_points[p];
    const Mesh& mesh = g.sample.mesh;
    const Vec3 centroid = (mesh.positions[3 * p] + mesh.positions[3 * p + 1] + mesh.positions[3 * p + 2]) / 3.0f;
    EXPECT_NEAR(c.x, centroid.x, 1e-6f);
    EXPECT_NEAR(c.y, centroid.y, 1e-6f);
    EXPECT_NEAR(c.z, centroid.z, 1e-6f);
    const double s = double(c.z) / g.h;
    double n[3];
    g.normal(gp.face, n);
    for (int k = 0; k < bins.sphere_count(); ++k) {
      int verdict = -1;
      bool clear = true;
      for (int a = 0; a <= grid && clear; ++a) {
        for (int b = 0; b <= grid && clear; ++b) {
          const float u = grid == 0 ? 0.5f : float(a) / float(grid), v = grid == 0 ? 0.5f : float(b) / float(grid);
          const Vec3 d = bins.sphere_direction(k, u, v);
          const double dd[3] = {double(d.x), double(d.y), double(d.z)};
          if (n[0] * dd[0] + n[2] * dd[2] < 0.05) {  // back side or grazing: not predicted here
            clear = false;
            break;
          }
          const double clearance = ridge_clearance(g, gp.face, s, dd);
          if (std::fabs(clearance) < 0.02) clear = false;
          const int lit = clearance > 0 ? 1 : 0;
          if (verdict == -1) verdict = lit;
          if (lit != verdict) clear = false;
        }
      }
      if (!clear) continue;
      EXPECT_EQ(bit(*maps, p, k, words), verdict == 1)
          << "patch " << p << " (face " << gp.face << ", s " << s << ") bin " << k;
      (verdict == 1 ? checked_lit : checked_shadowed)++;
      if (verdict == 0 && gp.strip == 0) ++shadowed_at_bottom;
    }
  }
  // The test must have teeth: both verdicts occur often, and the bottom of the
  // groove (strip 0: 2 faces x 3 cells x 2 triangles) has blocked bins.
  EXPECT_GT(checked_lit, 500);
  EXPECT_GT(checked_shadowed, 500);
  EXPECT_GT(shadowed_at_bottom, 12 * 8);
  RecordProperty("checked_lit", checked_lit);
  RecordProperty("checked_shadowed", checked_shadowed);
  RecordProperty("shadowed_at_bottom", shadowed_at_bottom);
}

INSTANTIATE_TEST_SUITE_P(ShadowMaps, ShadowMapsVGroove,
                         testing::Values(GrooveShadowCase{1, false}, GrooveShadowCase{4, true}),
                         [](const testing::TestParamInfo<GrooveShadowCase>& param_info) {
                           return param_info.param.whole_bin ? std::string("JitteredWholeBins")
                                                             : std::string("BinCentres");
                         });

TEST(Interreflection, VGrooveMatchesAnalyticGeometryMonteCarlo) {
  const Groove g = make_groove();
  auto scene = PeriodicScene::build(g.sample);
  ASSERT_TRUE(scene) << scene.message();
  InterreflectionOptions options;
  options.bins_per_axis = kBins;
  options.form_factor_rays = 4096;
  options.visibility_rays = 64;
  options.seed = 11;
  auto f = bake_interreflection(*scene, options);
  ASSERT_TRUE(f) << f.message();

  const HemisphereBins bins(kBins);
  const int sphere_bins = bins.sphere_count();
  const BruteForce brute = brute_force(g, bins, 200000, 12345);
  EXPECT_EQ(brute.back_hits, 0);

  // Every patch and bin within 5 combined standard errors; F_i is exactly 0 for
  // light from below (nothing lights a front side through the closed sheet).
  double z2_sum = 0;
  int z_count = 0, nonzero = 0;
  double max_value = 0;
  for (size_t p = 0; p < g.patches.size(); ++p) {
    const GroovePatch& gp = g.patches[p];
    const size_t cls = size_t(g.class_of(gp.face, gp.strip, gp.type));
    for (int k = 0; k < sphere_bins; ++k) {
      const double gm = brute.mean[cls * size_t(sphere_bins) + size_t(k)];
      const double gs = brute.std_error[cls * size_t(sphere_bins) + size_t(k)];
      for (int c = 0; c < 3; ++c) {
        const double scale = double(g.rho[c]) * double(g.rho[c]) / kPiD;
        const double expected = scale * gm, expected_se = scale * gs;
        const double got = double(value(*f, p, k, c, sphere_bins));
        const double got_se = double(std_error(*f, p, k, c, sphere_bins));
        if (k >= bins.count()) {
          EXPECT_EQ(got, 0.0) << "patch " << p << " back bin " << k;
          EXPECT_EQ(expected, 0.0) << "class " << cls << " back bin " << k;
          continue;
        }
        const double sigma = std::sqrt(got_se * got_se + expected_se * expected_se);
        EXPECT_LE(std::fabs(got - expected), 5 * sigma + 1e-6)
            << "patch " << p << " (face " << gp.face << ", strip " << gp.strip << ", type " << gp.type << ") bin "
            << k << " channel " << c << ": F " << got << " +- " << got_se << ", brute force " << expected << " +- "
            << expected_se;
        max_value = std::max(max_value, got);
        if (c == 0 && sigma > 0) {
          const double z = (got - expected) / sigma;
          z2_sum += z * z;
          ++z_count;
        }
        if (got > 0) ++nonzero;
      }
    }
  }
  EXPECT_GT(nonzero, 0);
  EXPECT_GT(max_value, 0.05);  // the groove inter-reflects strongly: the test has teeth
  EXPECT_GT(f->mean_std_error, 0.0);
  // The standard errors are honest: mean z^2 ~ 1. Bins share each patch's rays,
  // so count one degree of freedom per patch: 4 sigma of chi^2_P / P.
  ASSERT_GT(z_count, 0);
  const double mean_z2 = z2_sum / z_count;
  const double dof = double(g.patches.size());
  const double band = 4 * std::sqrt(2 / dof);
  EXPECT_GT(mean_z2, 1 - band);
  EXPECT_LT(mean_z2, 1 + band);
  RecordProperty("mean_z2", std::to_string(mean_z2));
  RecordProperty("mean_std_error", std::to_string(f->mean_std_error));
}

// Sheet A at z = 0 (front up, opaque-ish thin sheet) and sheet B at z = 0.5
// (thin, transmissive), its front up or down. Light from above lights B's top;
// A sees only B's underside, which leaves tau_B E_B: F_A = rho_A/pi tau_B w_z.
// Light from below lights A's underside (B is in A's shadow); B's underside sees
// A's top, which leaves tau_A E_A: F_B(front down) = rho_B/pi tau_A |w_z|, and
// with its front up B transmits what its underside gathers to its front:
// F_B(front up) = tau_B/pi tau_A |w_z|. Every form-factor ray hits the other
// sheet or escapes, so there is no noise.
class InterreflectionThinSheets : public testing::TestWithParam<bool> {};

TEST_P(InterreflectionThinSheets, TransmitTheLightOfTheLitSide) {
  const bool b_faces_down = GetParam();
  const Rgb rho_a(0.6f, 0.5f, 0.4f), tau_a(0.2f, 0.1f, 0.3f);
  const Rgb rho_b(0.3f, 0.35f, 0.25f), tau_b(0.5f, 0.25f, 0.1f);
  Sample sample;
  sample.mesh.materials.push_back(MeshMaterial{"a", rho_a, tau_a, Rgb(0.0f)});
  sample.mesh.materials.push_back(MeshMaterial{"b", rho_b, tau_b, Rgb(0.0f)});
  add_sheet(sample.mesh, 1, 0.0f, {0, 0, 1}, 0);
  add_sheet(sample.mesh, 1, 0.5f, {0, 0, b_faces_down ? -1.0f : 1.0f}, 1);
  sample.z_min = -0.01f;
  sample.z_max = 0.51f;
  auto scene = PeriodicScene::build(sample);
  ASSERT_TRUE(scene) << scene.message();
  InterreflectionOptions options;
  options.bins_per_axis = kBins;
  options.form_factor_rays = 512;
  options.visibility_rays = 8;
  auto f = bake_interreflection(*scene, options);
  ASSERT_TRUE(f) << f.message();

  const HemisphereBins bins(kBins);
  const int sphere_bins = bins.sphere_count();
  for (size_t p = 0; p < 4; ++p) {
    const bool is_a = p < 2;
    for (int k = 0; k < sphere_bins; ++k) {
      const float wz = bins.sphere_direction(k).z;
      for (int c = 0; c < 3; ++c) {
        float expected = 0;
        if (is_a && wz > 0) expected = rho_a[c] * kInvPi * tau_b[c] * wz;
        if (!is_a && wz < 0) expected = (b_faces_down ? rho_b[c] : tau_b[c]) * kInvPi * tau_a[c] * -wz;
        EXPECT_NEAR(value(*f, p, k, c, sphere_bins), expected, 1e-6f * std::max(1.0f, expected))
            << "patch " << p << " bin " << k << " channel " << c;
        EXPECT_NEAR(std_error(*f, p, k, c, sphere_bins), 0.0f, 1e-6f);
      }
    }
  }
}

// More bounces: two parallel opaque sheets facing each other (A up at z = 0, B
// down at z = 0.5), every form-factor ray of a facing side hits the other.
// Light from above cannot reach either facing side (A is under B), so use the
// sheets translucent only in B: light from above lights B's top, B's underside
// leaves tau_B E; then the light bounces between the facing sides: A's front
// gets rho_A/pi tau_B w_z (rho_A rho_B)^m at inter-reflection 2m + 1, so the sum
// runs over m <= (bounces - 1) / 2 (and 2 bounces give what 1 gives).
TEST(ShadowInterreflection, MoreBouncesSumTheGeometricSeries) {
  const Rgb rho_a(0.6f, 0.5f, 0.4f), rho_b(0.3f, 0.35f, 0.25f), tau_b(0.5f, 0.25f, 0.1f);
  Sample sample;
  sample.mesh.materials.push_back(MeshMaterial{"a", rho_a, Rgb(0.0f), Rgb(0.0f)});
  sample.mesh.materials.push_back(MeshMaterial{"b", rho_b, tau_b, Rgb(0.0f)});
  add_sheet(sample.mesh, 1, 0.0f, {0, 0, 1}, 0);
  add_sheet(sample.mesh, 1, 0.5f, {0, 0, -1.0f}, 1);
  sample.z_min = -0.01f;
  sample.z_max = 0.51f;
  auto scene = PeriodicScene::build(sample);
  ASSERT_TRUE(scene) << scene.message();
  const HemisphereBins bins(kBins);
  const int sphere_bins = bins.sphere_count();
  for (int bounces : {1, 2, 5}) {
    InterreflectionOptions options;
    options.bins_per_axis = kBins;
    options.form_factor_rays = 64;
    options.visibility_rays = 4;
    options.bounces = bounces;
    auto f = bake_interreflection(*scene, options);
    ASSERT_TRUE(f) << f.message();
    for (int k = 0; k < sphere_bins; ++k) {
      const float wz = bins.sphere_direction(k).z;
      if (wz <= 0) continue;
      for (int c = 0; c < 3; ++c) {
        double series = 0, term = 1;
        for (int m = 0; m <= (bounces - 1) / 2; ++m, term *= double(rho_a[c] * rho_b[c])) series += term;
        const double expected = double(rho_a[c] * kInvPi * tau_b[c] * wz) * series;
        EXPECT_NEAR(value(*f, 0, k, c, sphere_bins), expected, 1e-5 * std::max(1.0, expected))
            << bounces << " bounces, bin " << k << " channel " << c;
      }
    }
  }
}

// The prefix keeps the instances under --gtest_filter='Interreflection*'.
INSTANTIATE_TEST_SUITE_P(Interreflection, InterreflectionThinSheets, testing::Bool(),
                         [](const testing::TestParamInfo<bool>& param_info) {
                           return param_info.param ? std::string("UpperFacesDown") : std::string("UpperFacesUp");
                         });

TEST(ShadowInterreflection, DeterministicAcrossThreadCounts) {
  const Groove g = make_groove();
  auto scene = PeriodicScene::build(g.sample);
  ASSERT_TRUE(scene) << scene.message();
  ShadowOptions shadow_options;
  shadow_options.bins_per_axis = kBins;
  shadow_options.seed = 3;
  InterreflectionOptions f_options;
  f_options.bins_per_axis = kBins;
  f_options.form_factor_rays = 256;
  f_options.visibility_rays = 8;
  f_options.seed = 3;

  auto run = [&](int threads) {
    tbb::task_arena arena(threads);
    std::pair<Result<ShadowMaps>, Result<Interreflection>> out{Status::error("not run"), Status::error("not run")};
    arena.execute([&] {
      out.first = bake_shadow_maps(*scene, shadow_options);
      out.second = bake_interreflection(*scene, f_options);
    });
    return out;
  };
  auto one = run(1);
  auto two = run(2);
  ASSERT_TRUE(one.first && two.first && one.second && two.second);
  EXPECT_EQ(one.first->words, two.first->words);
  EXPECT_EQ(one.first->rays, two.first->rays);
  EXPECT_EQ(one.second->values, two.second->values);
  EXPECT_EQ(one.second->std_error, two.second->std_error);
  EXPECT_EQ(one.second->rays, two.second->rays);
  EXPECT_EQ(one.second->mean_std_error, two.second->mean_std_error);

  // Another seed gives other noise (the seed is used).
  f_options.seed = 4;
  auto other = run(2);
  ASSERT_TRUE(other.second);
  EXPECT_NE(one.second->values, other.second->values);
}

TEST(ShadowInterreflection, RefusesAbsurdOptionsAndBadMaterials) {
  Groove g = make_groove();
  auto scene = PeriodicScene::build(g.sample);
  ASSERT_TRUE(scene) << scene.message();
  for (const int n : {0, kMaxBinsPerAxis + 1}) {
    ShadowOptions s;
    s.bins_per_axis = n;
    EXPECT_FALSE(bake_shadow_maps(*scene, s));
    InterreflectionOptions f;
    f.bins_per_axis = n;
    EXPECT_FALSE(bake_interreflection(*scene, f));
  }
  ShadowOptions s;
  s.rays_per_bin = 0;
  auto bad_shadow = bake_shadow_maps(*scene, s);
  ASSERT_FALSE(bad_shadow);
  EXPECT_NE(bad_shadow.message().find("rays_per_bin"), std::string::npos) << bad_shadow.message();
  InterreflectionOptions f;
  f.form_factor_rays = 0;
  EXPECT_FALSE(bake_interreflection(*scene, f));
  f.form_factor_rays = 16;
  f.visibility_rays = kMaxVisibilityRays + 1;
  EXPECT_FALSE(bake_interreflection(*scene, f));

  Sample broken = g.sample;
  broken.mesh.face_materials[5] = 3;
  auto broken_scene = PeriodicScene::build(broken);
  ASSERT_TRUE(broken_scene) << broken_scene.message();
  auto bad = bake_interreflection(*broken_scene, InterreflectionOptions{});
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.message().find("triangle 5"), std::string::npos) << bad.message();
}

}  // namespace
}  // namespace loom::bake
