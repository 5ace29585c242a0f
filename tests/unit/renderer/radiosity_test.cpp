// Hierarchical radiosity on plain scenes: the white furnace (analytic) and the
// Cornell box against the reference path tracer.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include <fmt/format.h>

#include "formats/scene.h"
#include "renderer/path_tracer.h"
#include "renderer/radiosity.h"
#include "renderer/render_scene.h"

namespace loom::render {
namespace {

Scene parse_or_die(const std::string& text) {
  auto scene = parse_scene(text, "test.json", ".");
  EXPECT_TRUE(scene.is_ok()) << scene.message();
  return std::move(scene).value();
}

// A closed unit cube, inward-facing, every wall with albedo a emitting Le.
std::string furnace_scene(float albedo, float emission) {
  return fmt::format(R"({{
    "camera": {{"eye": [0.5, 0.5, 0.5], "look_at": [0.9, 0.6, 0.7], "fov_y_deg": 120, "width": 8, "height": 8}},
    "materials": {{"wall": {{"albedo": [{0}, {0}, {0}], "emission": [{1}, {1}, {1}]}}}},
    "objects": [
      {{"type": "quad", "material": "wall", "vertices": [[0,0,0],[0,0,1],[1,0,1],[1,0,0]]}},
      {{"type": "quad", "material": "wall", "vertices": [[0,1,0],[1,1,0],[1,1,1],[0,1,1]]}},
      {{"type": "quad", "material": "wall", "vertices": [[0,0,1],[0,1,1],[1,1,1],[1,0,1]]}},
      {{"type": "quad", "material": "wall", "vertices": [[0,0,0],[1,0,0],[1,1,0],[0,1,0]]}},
      {{"type": "quad", "material": "wall", "vertices": [[0,0,0],[0,1,0],[0,1,1],[0,0,1]]}},
      {{"type": "quad", "material": "wall", "vertices": [[1,0,0],[1,0,1],[1,1,1],[1,1,0]]}}
    ]}})", albedo, emission);
}

RadiositySolution solve_or_die(const Scene& scene, const RenderScene& rs, const RadiosityOptions& options) {
  Stats stats;
  auto sol = solve_radiosity(scene, rs, options, stats);
  EXPECT_TRUE(sol.is_ok()) << sol.message();
  return std::move(sol).value();
}

RadiosityOptions furnace_options() {
  RadiosityOptions o;
  o.eps = 2e-5;
  o.max_depth = 6;
  o.visibility_rays = 4;
  o.tolerance = 1e-6;
  o.iterations = 200;
  return o;
}

// Form factors from a leaf to the whole closed box sum to 1. With albedo 0 a leaf's
// irradiance is pi * Le * sum_k F_jk, so irradiance / (pi Le) - 1 measures the disk
// approximation's error delta_j in that sum directly.
TEST(RadiosityFurnace, FormFactorsOfAClosedBoxSumToOne) {
  const float le = 1.0f;
  const Scene scene = parse_or_die(furnace_scene(0.0f, le));
  auto rs = RenderScene::build(scene);
  ASSERT_TRUE(rs.is_ok()) << rs.message();
  const RadiositySolution sol = solve_or_die(scene, *rs, furnace_options());
  double worst = 0, weighted = 0, area = 0;
  for (const RadiosityLeaf& leaf : sol.leaves()) {
    const double delta = double(leaf.irradiance_front.mean()) / (kPiD * double(le)) - 1.0;
    worst = std::max(worst, std::fabs(delta));
    weighted += delta * double(leaf.area);
    area += double(leaf.area);
    EXPECT_EQ(leaf.irradiance_back.max_component(), 0.0f) << "light reached the outside of the box";
  }
  const double mean_delta = weighted / area;
  RecordProperty("form_factor_sum_worst_error", fmt::format("{:.4g}", worst));
  RecordProperty("form_factor_sum_mean_error", fmt::format("{:.4g}", mean_delta));
  std::printf("form-factor sum: worst leaf error %.4g, area-weighted mean %.4g, %zu leaves, %zu links\n", worst,
              mean_delta, sol.leaves().size(), sol.link_count);
  // The patch means need |mean delta| * a / (1-a) < 1% for the furnace below (a = 0.5).
  EXPECT_LT(std::fabs(mean_delta), 0.005);
}

// B = E + a * sum_k F_jk B_k with sum_k F_jk = 1 has the uniform solution
// B = E / (1 - a): every patch's radiance is Le / (1 - a). A per-leaf sum error
// delta perturbs that by about a * delta / (1 - a) (relative), so with
// |delta| < 0.5% on average (test above) and a = 0.5 the patch means are within 1%.
// (Here B = 2E >= E everywhere, so the oracle refines at least the links it refined
// with albedo 0: the form-factor sums are at least as accurate as measured there.)
TEST(RadiosityFurnace, EveryPatchReachesLeOverOneMinusAlbedo) {
  const float albedo = 0.5f, le = 1.0f;
  const Scene scene = parse_or_die(furnace_scene(albedo, le));
  auto rs = RenderScene::build(scene);
  ASSERT_TRUE(rs.is_ok()) << rs.message();
  const RadiositySolution sol = solve_or_die(scene, *rs, furnace_options());
  ASSERT_EQ(sol.patch_count(), 6u);
  const double expected = double(le) / (1.0 - double(albedo));
  double worst = 0;
  for (size_t p = 0; p < sol.patch_count(); ++p) {
    const Rgb l = sol.patch_radiance(p, 0);
    worst = std::max(worst, std::fabs(double(l.mean()) / expected - 1.0));
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(double(l[c]), expected, 0.01 * expected) << "patch " << p << " channel " << c;
    EXPECT_EQ(sol.patch_radiance(p, 1).max_component(), 0.0f) << "patch " << p;
  }
  std::printf("furnace: worst patch relative error %.4g after %d sweeps\n", worst, sol.iterations);
  EXPECT_LT(sol.max_change, 1e-6);
  EXPECT_LT(sol.iterations, 200);
}

TEST(RadiosityScene, RefusesMeshesWithAClearMessage) {
  const std::string text = R"({
    "camera": {"eye": [0, 0, 5], "look_at": [0, 0, 0]},
    "materials": {"white": {"albedo": [0.5, 0.5, 0.5]}},
    "objects": [{"type": "mesh", "file": "cube.obj", "material": "white"}]})";
  auto scene = parse_scene(text, "mesh.json", std::string(LOOM_SOURCE_DIR) + "/assets/scenes");
  ASSERT_TRUE(scene.is_ok()) << scene.message();
  auto rs = RenderScene::build(*scene);
  ASSERT_TRUE(rs.is_ok()) << rs.message();
  Stats stats;
  auto sol = solve_radiosity(*scene, *rs, RadiosityOptions{}, stats);
  ASSERT_FALSE(sol.is_ok());
  EXPECT_NE(sol.message().find("meshes are not yet supported by --method radiosity"), std::string::npos)
      << sol.message();
}

TEST(RadiosityScene, RefusesAbsurdOptions) {
  const Scene scene = parse_or_die(furnace_scene(0.5f, 1.0f));
  auto rs = RenderScene::build(scene);
  ASSERT_TRUE(rs.is_ok()) << rs.message();
  Stats stats;
  RadiosityOptions o;
  o.eps = -1;
  EXPECT_FALSE(solve_radiosity(scene, *rs, o, stats).is_ok());
  o = RadiosityOptions{};
  o.max_depth = 100;
  EXPECT_FALSE(solve_radiosity(scene, *rs, o, stats).is_ok());
  o = RadiosityOptions{};
  o.visibility_rays = -3;
  EXPECT_FALSE(solve_radiosity(scene, *rs, o, stats).is_ok());
}

// Mean absolute error of `img` against `ref`, relative to the reference's mean.
double relative_mean_abs_error(const Image& img, const Image& ref) {
  double err = 0, sum = 0;
  for (size_t i = 0; i < ref.pixels().size(); ++i) {
    err += std::fabs(double(img.pixels()[i].mean()) - double(ref.pixels()[i].mean()));
    sum += double(ref.pixels()[i].mean());
  }
  return err / sum;
}

// The preview (32x32 sub-pixel rays per pixel, so that pixels on the light's edge
// get the reference's coverage) against the path tracer at 1024 spp.
TEST(RadiosityCornell, PreviewApproachesThePathTracerAsEpsFalls) {
  auto scene = load_scene(std::string(LOOM_SOURCE_DIR) + "/assets/scenes/cornell_box.json");
  ASSERT_TRUE(scene.is_ok()) << scene.message();
  auto rs = RenderScene::build(*scene);
  ASSERT_TRUE(rs.is_ok()) << rs.message();
  constexpr int kSize = 32;
  PathTracerOptions po;
  po.spp = 1024;
  po.width = po.height = kSize;
  po.progress = false;
  Image variance;
  po.variance_out = &variance;
  Stats stats;
  auto ref = render_path(*rs, scene->camera, po, stats);
  ASSERT_TRUE(ref.is_ok()) << ref.message();
  // The reference's own noise in the same measure: E|noise| ~ sqrt(2/pi) * sigma per pixel.
  double noise = 0, ref_sum = 0;
  for (size_t i = 0; i < ref->pixels().size(); ++i) {
    noise += std::sqrt(2.0 / kPiD * double(variance.pixels()[i].mean()));
    ref_sum += double(ref->pixels()[i].mean());
  }
  noise /= ref_sum;

  double previous = 1e30;
  for (const double eps : {4e-3, 5e-4, 3e-5}) {
    RadiosityOptions o;
    o.eps = eps;
    o.visibility_rays = 8;
    Stats rstats;
    auto sol = solve_radiosity(*scene, *rs, o, rstats);
    ASSERT_TRUE(sol.is_ok()) << sol.message();
    const Image preview = render_radiosity_preview(*sol, *rs, scene->camera, kSize, kSize, 32);
    const double err = relative_mean_abs_error(preview, *ref);
    std::printf("eps %.1e: %zu links, %zu leaves, %d sweeps, %.2f s, relative mean abs error %.4f (reference noise %.4f)\n",
                eps, sol->link_count, sol->leaves().size(), sol->iterations, sol->solve_seconds, err, noise);
    // The solver is deterministic for a seed and the reference is fixed, so the
    // ordering is not a matter of chance; each eps step cuts the gap by >= 5%.
    EXPECT_LT(err, 0.95 * previous) << "eps " << eps;
    previous = err;
  }
  // An exact solution would still differ from the reference by its noise, E|n| =
  // `noise` (Gaussian per pixel). Allow 1.5% of the image mean beyond that for the
  // flat shading and the disk approximation at the finest eps.
  EXPECT_LT(previous, noise + 0.015);
}

}  // namespace
}  // namespace loom::render
