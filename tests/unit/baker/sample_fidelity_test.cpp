// Preparation that preserves the sample (baker/sample_fidelity.h,
// docs/design.md §5.1): every bundled sample keeps its geometry, area and
// transparency at the default preparation; thin holed slabs and slats keep
// their exact, analytic transparency; a sample the remesher cannot preserve
// falls back to split-only refinement and says so.
//
// Independence: the checks do not trust the report's own figures. They measure
// again, against the sample prepared with remesh = false (the clipped, repaired
// reference), with another ray set (other seed, finer strata, azimuths turned
// by 22.5 degrees) and a finer Hausdorff sampling than preparation uses.
//
// Tolerance of the analytic checks (its origin): the transparency is measured
// with N x N jittered-stratified entry points along one azimuth. That estimate
// is unbiased; only strata cut by the border of the see-through region have a
// variance, at most 1/4 each for a 0/1 outcome. A border of total length P (tile
// units, straight and axis-aligned here) cuts at most P * N + 4 strata, so the
// standard deviation is at most sqrt((P * N + 4) / 4) / N^2; the tolerance is 5
// of those (for N = 256 and P = 2: 8.8e-4), far below the errors the old
// remesher made (8% and 25% of the see-through fraction).
#include "baker/sample_fidelity.h"

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "baker/sample.h"
#include "baker/sample_seams.h"
#include "common/mesh.h"

namespace loom::bake {
namespace {

void add_triangle(Mesh& m, Vec3 a, Vec3 b, Vec3 c) {
  const auto base = static_cast<uint32_t>(m.positions.size());
  m.positions.insert(m.positions.end(), {a, b, c});
  m.indices.insert(m.indices.end(), {base, base + 1, base + 2});
  m.face_materials.push_back(0);
}

// The quad a b c d (counter-clockwise seen from its front) as two triangles.
void add_quad(Mesh& m, Vec3 a, Vec3 b, Vec3 c, Vec3 d) {
  add_triangle(m, a, b, c);
  add_triangle(m, a, c, d);
}

Mesh with_material(Mesh m) {
  MeshMaterial material;
  material.name = "grey";
  material.reflectance = Rgb(0.5f);
  m.materials.push_back(material);
  return m;
}

// A plate [0,1]^2 x [0, t] with the square hole [lo, hi]^2 through it: top and
// bottom faces (open at the tile's sides, where the tiling continues them) and
// the hole's four walls.
Mesh holed_slab(float t, float lo, float hi) {
  Mesh m;
  const float xs[4] = {0, lo, hi, 1};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      if (i == 1 && j == 1) continue;  // the hole
      const float x0 = xs[i], x1 = xs[i + 1], y0 = xs[j], y1 = xs[j + 1];
      add_quad(m, {x0, y0, t}, {x1, y0, t}, {x1, y1, t}, {x0, y1, t});  // top, facing +z
      add_quad(m, {x0, y0, 0}, {x0, y1, 0}, {x1, y1, 0}, {x1, y0, 0});  // bottom, facing -z
    }
  // The walls, facing into the hole.
  add_quad(m, {lo, lo, 0}, {hi, lo, 0}, {hi, lo, t}, {lo, lo, t});
  add_quad(m, {hi, lo, 0}, {hi, hi, 0}, {hi, hi, t}, {hi, lo, t});
  add_quad(m, {hi, hi, 0}, {lo, hi, 0}, {lo, hi, t}, {hi, hi, t});
  add_quad(m, {lo, hi, 0}, {lo, lo, 0}, {lo, lo, t}, {lo, hi, t});
  return with_material(m);
}

// Slats: `count` boxes along y (open at y = 0 and 1), each `width` wide in x
// and `depth` deep in z, evenly spaced.
Mesh slats(int count, float width, float depth) {
  Mesh m;
  for (int k = 0; k < count; ++k) {
    const float c = (float(k) + 0.5f) / float(count), x0 = c - 0.5f * width, x1 = c + 0.5f * width;
    add_quad(m, {x0, 0, depth}, {x1, 0, depth}, {x1, 1, depth}, {x0, 1, depth});  // top
    add_quad(m, {x0, 0, 0}, {x0, 1, 0}, {x1, 1, 0}, {x1, 0, 0});                  // bottom
    add_quad(m, {x1, 0, 0}, {x1, 1, 0}, {x1, 1, depth}, {x1, 0, depth});          // +x side
    add_quad(m, {x0, 0, 0}, {x0, 0, depth}, {x0, 1, depth}, {x0, 1, 0});          // -x side
  }
  return with_material(m);
}

// A thin tube along y: a regular `sides`-gon of circumradius r around (0.5, z = r).
Mesh tube(int sides, float r) {
  Mesh m;
  for (int k = 0; k < sides; ++k) {
    const double a0 = 2 * std::numbers::pi * k / sides, a1 = 2 * std::numbers::pi * (k + 1) / sides;
    const auto x = [&](double a) { return float(0.5 + double(r) * std::cos(a)); };
    const auto z = [&](double a) { return float(double(r) + double(r) * std::sin(a)); };
    add_quad(m, {x(a0), 0, z(a0)}, {x(a1), 0, z(a1)}, {x(a1), 1, z(a1)}, {x(a0), 1, z(a0)});
  }
  return with_material(m);
}

// The stratum bound of the file's comment.
double tolerance(int strata, double border_length) {
  return 5 * std::sqrt((border_length * strata + 4) / 4) / (double(strata) * strata);
}

TransparencyOptions along(double azimuth_deg, int strata = 256) {
  TransparencyOptions o;
  o.strata = strata;
  o.azimuths = 1;
  o.first_azimuth_deg = azimuth_deg;
  o.seed = 0x1234'5678'9abc'def0ULL;
  return o;
}

// The independent check of the file's comment: prepared against the sample
// prepared without remeshing.
void expect_faithful(const Mesh& raw, const PrepareOptions& options, const std::string& name) {
  PrepareReport report;
  auto prepared = prepare_sample(raw, options, name, &report);
  ASSERT_TRUE(prepared.is_ok()) << prepared.message();
  PrepareOptions plain = options;
  plain.remesh = false;
  auto reference = prepare_sample(raw, plain, name);
  ASSERT_TRUE(reference.is_ok()) << reference.message();
  TransparencyOptions rays;
  rays.strata = 96;
  rays.first_azimuth_deg = 22.5;
  rays.seed = 0xfeed'beef'0000'0001ULL;
  auto f = measure_fidelity(*reference, *prepared, nullptr, 1e-3, rays);
  ASSERT_TRUE(f.is_ok()) << f.message();
  EXPECT_LE(f->hausdorff, kMaxPrepareHausdorff) << name;
  EXPECT_LE(std::abs(f->area_change), kMaxPrepareAreaChange) << name;
  for (size_t i = 0; i < kFidelityAnglesDeg.size(); ++i)
    EXPECT_LE(std::abs(f->transparency_after[i] - f->transparency_before[i]), kMaxPrepareTransparencyChange)
        << name << " at " << kFidelityAnglesDeg[i] << " deg: " << f->transparency_before[i] << " -> "
        << f->transparency_after[i];
  // The report agrees with itself and names a method.
  EXPECT_TRUE(report.method == "remesh" || report.method == "split" || report.method == "input") << report.method;
  EXPECT_TRUE(report.fidelity.within_bounds()) << report.fidelity.violations();
  EXPECT_EQ(report.micro_patches, prepared->mesh.triangle_count());
}

class BundledSample : public ::testing::TestWithParam<const char*> {};

TEST_P(BundledSample, PreparationKeepsGeometryAreaAndTransparency) {
  const std::string name = GetParam();
  auto raw = load_raw_sample(std::string(LOOM_SOURCE_DIR) + "/assets/samples/" + name + ".obj");
  ASSERT_TRUE(raw.is_ok()) << raw.message();
  expect_faithful(*raw, PrepareOptions{}, name);
  // And it is refined, not left as it was: every bundled sample keeps its
  // micro-patches at least at the default target.
  PrepareReport report;
  auto prepared = prepare_sample(*raw, PrepareOptions{}, name, &report);
  ASSERT_TRUE(prepared.is_ok());
  EXPECT_NE(report.method, "input") << report.fallback_reason;
  EXPECT_GE(double(report.micro_patches), 0.85 * PrepareOptions{}.target_micro_patches);
}

INSTANTIATE_TEST_SUITE_P(Assets, BundledSample, ::testing::Values("brick", "grid", "textile", "wicker"));

// (t, theta): the see-through fraction along x of a hole h wide in a plate t
// thick is (h - t tan theta) * h.
TEST(SampleFidelity, HoledSlabsKeepTheirExactTransparency) {
  const float lo = 0.3f, hi = 0.7f;
  const double h = double(hi) - double(lo);
  for (const float t : {0.01f, 0.04f, 0.1f}) {
    const Mesh raw = holed_slab(t, lo, hi);
    auto prepared = prepare_sample(raw, PrepareOptions{}, "holed slab");
    ASSERT_TRUE(prepared.is_ok()) << prepared.message();
    for (const double theta : {0.0, 30.0, 45.0, 60.0, 70.0, 75.0}) {
      const double shift = double(t) * std::tan(theta * std::numbers::pi / 180);
      const double exact = std::max(h - shift, 0.0) * h;
      auto measured = measure_transparency(*prepared, theta, along(180.0));
      ASSERT_TRUE(measured.is_ok()) << measured.message();
      EXPECT_NEAR(*measured, exact, tolerance(256, 2 * (h + std::max(h - shift, 0.0))))
          << "t = " << t << ", theta = " << theta;
    }
  }
}

// Slats w wide, d deep, n per tile: across them (azimuth 0) each casts
// w + d tan theta, so the see-through fraction is 1 - n (w + d tan theta);
// along them (azimuth 90) it is 1 - n w.
TEST(SampleFidelity, SlatsKeepTheirExactTransparency) {
  struct Case {
    int count;
    float width, depth;
  };
  for (const Case c : {Case{2, 0.01f, 0.05f}, Case{4, 0.03f, 0.02f}, Case{1, 0.1f, 0.2f}, Case{3, 0.005f, 0.005f}}) {
    const Mesh raw = slats(c.count, c.width, c.depth);
    auto prepared = prepare_sample(raw, PrepareOptions{}, "slats");
    ASSERT_TRUE(prepared.is_ok()) << prepared.message();
    for (const double theta : {0.0, 45.0, 70.0}) {
      const double across =
          1 - c.count * (double(c.width) + double(c.depth) * std::tan(theta * std::numbers::pi / 180));
      auto measured = measure_transparency(*prepared, theta, along(0.0));
      ASSERT_TRUE(measured.is_ok()) << measured.message();
      EXPECT_NEAR(*measured, std::max(across, 0.0), tolerance(256, 2.0 * c.count))
          << c.count << " slats " << c.width << " x " << c.depth << ", theta = " << theta << " across";
      auto lengthwise = measure_transparency(*prepared, theta, along(90.0));
      ASSERT_TRUE(lengthwise.is_ok());
      EXPECT_NEAR(*lengthwise, 1 - c.count * double(c.width), tolerance(256, 2.0 * c.count))
          << c.count << " slats " << c.width << " x " << c.depth << ", theta = " << theta << " along";
    }
  }
}

// A 16-sided tube of radius 0.004 at a target of 256 micro-patches: the target
// edge (~0.017) is four times the tube's diameter, so isotropic remeshing
// cannot keep it (it would flatten the tube); preparation splits instead, and says so.
TEST(SampleFidelity, UnpreservableSampleFallsBackToSplitting) {
  const Mesh raw = tube(16, 0.004f);
  PrepareOptions options;
  options.target_micro_patches = 256;
  PrepareReport report;
  auto prepared = prepare_sample(raw, options, "tube", &report);
  ASSERT_TRUE(prepared.is_ok()) << prepared.message();
  EXPECT_EQ(report.method, "split");
  EXPECT_NE(report.fallback_reason.find("remeshing:"), std::string::npos) << report.fallback_reason;
  // Too narrow to remesh is decided before trying: the method and its reason
  // say so (pack metadata, --stats, loom-pack info); it is not a warning.
  EXPECT_NE(report.fallback_reason.find("strip"), std::string::npos) << report.fallback_reason;
  EXPECT_TRUE(report.warnings.empty()) << report.warnings[0];
  // Split-only is the input surface: exact to float rounding, and refined.
  EXPECT_LE(report.fidelity.hausdorff, 1e-6);
  EXPECT_LE(std::abs(report.fidelity.area_change), 1e-6);
  EXPECT_EQ(report.fidelity.max_transparency_change(), 0.0);
  EXPECT_GE(report.micro_patches, 200u);
  expect_faithful(raw, options, "tube");
}

// The split-only refinement alone: the same surface, every interior edge at
// most the length asked for (or the count reached), seams untouched.
TEST(SampleFidelity, SplitOnlyRefinementKeepsTheSurface) {
  PrepareOptions options;
  options.remesh = false;
  auto reference = prepare_sample(holed_slab(0.05f, 0.3f, 0.7f), options, "holed slab");
  ASSERT_TRUE(reference.is_ok());
  Sample split = *reference;
  split.mesh = detail::split_long_edges(reference->mesh, 0.05, 1 << 20);
  EXPECT_GT(split.mesh.triangle_count(), 4 * reference->mesh.triangle_count());
  EXPECT_LE(hausdorff_distance(reference->mesh, split.mesh, 1e-3), 1e-6);
  EXPECT_NEAR(mesh_area(split.mesh), mesh_area(reference->mesh), 1e-5);
  auto a = measure_transparencies(*reference), b = measure_transparencies(split);
  ASSERT_TRUE(a.is_ok() && b.is_ok());
  for (size_t i = 0; i < a->size(); ++i) EXPECT_EQ((*a)[i], (*b)[i]) << kFidelityAnglesDeg[i];
}

}  // namespace
}  // namespace loom::bake
