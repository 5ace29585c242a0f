// The reference path tracer against analytic answers and its own statistics.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include <fmt/format.h>

#include "formats/pack.h"
#include "formats/scene.h"
#include "renderer/explicit_scene.h"
#include "renderer/path_tracer.h"
#include "tests/unit/renderer/test_scenes.h"
#include "renderer/render_scene.h"

namespace loom::render {
namespace {

using test::parse_or_die;

struct Rendered {
  Image image;
  Image variance;
};

Rendered render(const Scene& scene, int spp, uint64_t seed, int threads = 0, bool stratify = true) {
  auto rs = RenderScene::build(scene);
  EXPECT_TRUE(rs.is_ok()) << rs.message();
  PathTracerOptions options;
  options.spp = spp;
  options.seed = seed;
  options.threads = threads;
  options.stratify = stratify;
  options.progress = false;
  Rendered out;
  options.variance_out = &out.variance;
  Stats stats;
  auto image = render_path(*rs, scene.camera, options, stats);
  EXPECT_TRUE(image.is_ok()) << image.message();
  out.image = std::move(image).value();
  return out;
}

using test::furnace_scene;

// White furnace: every path's expected radiance is Le / (1 - a), in every pixel.
// The tolerance is 4.5 standard errors of the image mean (pixels are independent),
// plus a per-pixel check at 6 standard errors.
class WhiteFurnace : public ::testing::TestWithParam<float> {};

TEST_P(WhiteFurnace, RadianceIsEmissionOverOneMinusAlbedo) {
  const float albedo = GetParam();
  const float emission = 0.7f;
  const double expected = double(emission) / (1.0 - double(albedo));
  const Scene scene = parse_or_die(furnace_scene(albedo, emission, 24));
  const Rendered r = render(scene, 32, 7);
  for (int c = 0; c < 3; ++c) {
    double sum = 0, var_sum = 0;
    int outliers = 0;
    const size_t n = r.image.pixels().size();
    for (size_t i = 0; i < n; ++i) {
      const double v = double(r.image.pixels()[i][c]);
      const double var = double(r.variance.pixels()[i][c]);
      sum += v;
      var_sum += var;
      if (std::fabs(v - expected) > 6 * std::sqrt(var) + 1e-6) ++outliers;
    }
    const double mean = sum / double(n);
    const double std_error = std::sqrt(var_sum) / double(n);
    EXPECT_NEAR(mean, expected, 4.5 * std_error + 1e-6 * expected) << "channel " << c << ", albedo " << albedo;
    if (albedo > 0) {
      EXPECT_GT(std_error, 0.0);
    }  // with albedo 0 every path is exactly Le
    EXPECT_LE(outliers, 1) << "pixels beyond 6 sigma";
  }
}

INSTANTIATE_TEST_SUITE_P(Albedos, WhiteFurnace, ::testing::Values(0.0f, 0.3f, 0.8f));

// A one-sided square lamp of radiance L at height h above the centre of a large
// black-backed Lambertian floor of albedo a: the floor's radiance below the lamp's
// centre is a * L * F, with F the point-to-parallel-rectangle form factor.
double parallel_rectangle_form_factor(double half_w, double half_d, double h) {
  // Sum of four corner rectangles, each F = 1/(2 pi) [X/sqrt(1+X^2) atan(Y/sqrt(1+X^2)) + (X<->Y)].
  const double x = half_w / h, y = half_d / h;
  const double corner = (x / std::sqrt(1 + x * x) * std::atan(y / std::sqrt(1 + x * x)) +
                         y / std::sqrt(1 + y * y) * std::atan(x / std::sqrt(1 + y * y))) /
                        (2 * kPiD);
  return 4 * corner;
}

TEST(PathTracer, FloorUnderSquareLampMatchesFormFactor) {
  const double albedo = 0.6, radiance = 5.0, half = 0.5, height = 1.0;
  // The camera looks at the floor point (0,0,0) from the side with a tiny field of view.
  const std::string text = fmt::format(R"({{
    "camera": {{"eye": [3, 0.8, 0], "look_at": [0, 0, 0], "fov_y_deg": 0.05, "width": 1, "height": 1}},
    "materials": {{"floor": {{"albedo": [{0}, {0}, {0}]}},
                   "lamp": {{"albedo": [0, 0, 0], "emission": [{1}, {1}, {1}]}}}},
    "objects": [
      {{"type": "quad", "material": "floor", "vertices": [[-50,0,-50],[-50,0,50],[50,0,50],[50,0,-50]]}},
      {{"type": "quad", "material": "lamp", "vertices": [[-{2},{3},-{2}],[{2},{3},-{2}],[{2},{3},{2}],[-{2},{3},{2}]]}}
    ]}})", albedo, radiance, half, height);
  const Scene scene = parse_or_die(text);
  const Rendered r = render(scene, 40000, 3);
  const double expected = albedo * radiance * parallel_rectangle_form_factor(half, half, height);
  const double sigma = std::sqrt(double(r.variance.at(0, 0)[0]));
  EXPECT_NEAR(r.image.at(0, 0)[0], expected, 4.5 * sigma + 1e-3 * expected)
      << "sigma " << sigma << " (1e-3 relative allowance for the pixel's finite footprint)";
  EXPECT_LT(sigma, 0.01 * expected);
}

TEST(PathTracer, SameSeedSameImageOnAnyThreadCount) {
  const Scene scene = parse_or_die(furnace_scene(0.5f, 1.0f, 20));
  const Rendered a = render(scene, 4, 11, 1);
  const Rendered b = render(scene, 4, 11, 2);
  const Rendered c = render(scene, 4, 11, 0);
  const Rendered d = render(scene, 4, 12, 0);
  EXPECT_EQ(a.image.pixels(), b.image.pixels());
  EXPECT_EQ(a.image.pixels(), c.image.pixels());
  EXPECT_NE(a.image.pixels(), d.image.pixels());
}

// The log-log slope of the small Cornell box's error over `spps`. At each spp,
// pairs of renders of independent seeds are compared: their mean squared
// difference over every pixel-channel has expectation exactly 2 sigma^2(spp),
// twice the mean variance of one render, with no reference render and so no
// floor of its own noise. Low spp counts average more pairs (512 / spp), so that
// each point costs about the same and none dominates the fit's scatter.
double error_slope(bool stratify, std::initializer_list<int> spps, int side, uint64_t seed) {
  auto scene = load_scene(std::string(LOOM_SOURCE_DIR) + "/assets/scenes/cornell_box.json");
  EXPECT_TRUE(scene.is_ok()) << scene.message();
  scene->camera.width = side;
  scene->camera.height = side;
  std::vector<double> xs, ys;
  for (int spp : spps) {
    const int pairs = std::max(1, 512 / spp);
    double msd = 0;
    for (int k = 0; k < pairs; ++k, seed += 2) {
      const Rendered a = render(*scene, spp, seed, 0, stratify);
      const Rendered b = render(*scene, spp, seed + 1, 0, stratify);
      for (size_t i = 0; i < a.image.pixels().size(); ++i)
        for (int c = 0; c < 3; ++c) {
          const double d = double(a.image.pixels()[i][c]) - double(b.image.pixels()[i][c]);
          msd += d * d;
        }
    }
    msd /= double(size_t(pairs) * size_t(side) * size_t(side) * 3);
    xs.push_back(std::log(double(spp)));
    ys.push_back(std::log(msd));
  }
  double mx = 0, my = 0;
  for (size_t i = 0; i < xs.size(); ++i) {
    mx += xs[i] / double(xs.size());
    my += ys[i] / double(xs.size());
  }
  double sxy = 0, sxx = 0;
  for (size_t i = 0; i < xs.size(); ++i) {
    sxy += (xs[i] - mx) * (ys[i] - my);
    sxx += (xs[i] - mx) * (xs[i] - mx);
  }
  std::printf("error log-log slope (%s): %.3f\n", stratify ? "stratified" : "independent", sxy / sxx);
  return sxy / sxx;
}

// The box's per-sample radiance is heavy-tailed (rare bright paths), so the
// error at one spp is dominated by a few pixel-channels and its scatter barely
// falls with more pixels: over 16 seed pairs the slope with independent samples
// was -1.04 +- 0.08 (sd) at 32 x 32 pixels and -1.05 +- 0.09 at 48 x 48. (The
// earlier form, 4..256 spp against one 16384-spp reference, gave -1.00 +- 0.22
// over 16 seeds: its +-0.1 held for the one seed it ran.) The bounds are 3.2 sd
// or more from those means: slope -1 +- 0.3 with independent samples, and with
// stratified pixel positions, which converge faster at edges (-1.21 +- 0.10 at
// 32 x 32), below -0.9.
TEST(PathTracer, ErrorFallsLikeOneOverSpp) {
  EXPECT_NEAR(error_slope(false, {16, 64, 256, 1024}, 32, 77), -1.0, 0.3);
}

TEST(PathTracer, StratifiedErrorFallsAtLeastAsFast) {
  EXPECT_LT(error_slope(true, {16, 64, 256, 1024}, 32, 77), -0.9);
}

// A flat tile pack: the path tracer reads only its micro-geometry.
std::string write_flat_tile_pack(const std::string& name, float albedo, float transmittance = 0.0f) {
  return test::write_flat_pack(name, albedo, 1, 1, transmittance);
}

std::string lamp_over_floor(const std::string& floor_object, const std::string& textures) {
  return fmt::format(R"({{
    "camera": {{"eye": [3, 0.8, 0], "look_at": [0, 0, 0], "fov_y_deg": 0.05, "width": 1, "height": 1}},
    "materials": {{"floor": {{"albedo": [0.6, 0.6, 0.6]}}, "lamp": {{"albedo": [0, 0, 0], "emission": [5, 5, 5]}}}},
    "textures": {{{}}},
    "objects": [ {},
      {{"type": "quad", "material": "lamp", "vertices": [[-0.5,1,-0.5],[0.5,1,-0.5],[0.5,1,0.5],[-0.5,1,0.5]]}} ]}})",
                     textures, floor_object);
}

// The explicit form of a textured quad is its tiled micro-geometry: a flat tile
// of albedo a, tiled 4 x 4 over the floor, renders the analytic a L F.
TEST(ExplicitScene, FlatTileTextureRendersLikeThePlainFloor) {
  const std::string pack = write_flat_tile_pack("flat_tile_06", 0.6f);
  const std::string text = lamp_over_floor(
      R"({"type": "quad", "texture": "paint", "repeat": [4, 4], "vertices": [[-50,0,-50],[-50,0,50],[50,0,50],[50,0,-50]]})",
      "\"paint\": {\"pack\": \"" + pack + "\"}");
  const Scene scene = parse_or_die(text);
  auto mesh = build_explicit_mesh(scene);
  ASSERT_TRUE(mesh.is_ok()) << mesh.message();
  EXPECT_EQ(mesh->triangle_count(), 4u * 4u * 2u + 2u);
  const Rendered r = render(scene, 40000, 3);
  const double expected = 0.6 * 5.0 * parallel_rectangle_form_factor(0.5, 0.5, 1.0);
  const double sigma = std::sqrt(double(r.variance.at(0, 0)[0]));
  EXPECT_NEAR(r.image.at(0, 0)[0], expected, 4.5 * sigma + 1e-3 * expected);
}

// Thin sheets transmit diffusely: a large sheet (reflectance 0, transmittance t)
// at height 0.5 under a square lamp at height 1, seen from below at the point
// under the lamp's centre, has radiance t * L * F (F: point-to-rectangle form
// factor at distance 0.5), and nothing else reaches it.
TEST(ExplicitScene, ThinSheetTransmitsDiffusely) {
  const float t = 0.7f;
  const std::string pack = write_flat_tile_pack("sheet_tau07", 0.0f, t);
  const std::string text = fmt::format(R"({{
    "camera": {{"eye": [3, 0.2, 0], "look_at": [0, 0.5, 0], "fov_y_deg": 0.05, "width": 1, "height": 1}},
    "materials": {{"lamp": {{"albedo": [0, 0, 0], "emission": [5, 5, 5]}}}},
    "textures": {{"sheet": {{"pack": "{}"}}}},
    "objects": [
      {{"type": "quad", "texture": "sheet", "repeat": [8, 8], "vertices": [[-50,0.5,-50],[-50,0.5,50],[50,0.5,50],[50,0.5,-50]]}},
      {{"type": "quad", "material": "lamp", "vertices": [[-0.5,1,-0.5],[0.5,1,-0.5],[0.5,1,0.5],[-0.5,1,0.5]]}} ]}})",
                                       pack);
  const Scene scene = parse_or_die(text);
  const Rendered r = render(scene, 40000, 5);
  const double expected = double(t) * 5.0 * parallel_rectangle_form_factor(0.5, 0.5, 0.5);
  const double sigma = std::sqrt(double(r.variance.at(0, 0)[0]));
  EXPECT_NEAR(r.image.at(0, 0)[0], expected, 4.5 * sigma + 1e-3 * expected) << "sigma " << sigma;
  EXPECT_LT(sigma, 0.01 * expected);
}

TEST(ExplicitScene, TexturedQuadWithBadPackNamesIt) {
  const std::string not_a_pack = std::string(LOOM_SOURCE_DIR) + "/assets/scenes/cube.obj";
  const std::string text = fmt::format(R"({{
    "camera": {{"eye": [0, 0, 5], "look_at": [0, 0, 0]}},
    "textures": {{"wicker": {{"pack": "{}"}}}},
    "objects": [{{"type": "quad", "texture": "wicker", "repeat": [2, 2], "vertices": [[0,0,0],[1,0,0],[1,1,0],[0,1,0]]}}]
  }})", not_a_pack);
  auto scene = parse_scene(text, "textured.json", ".");
  ASSERT_TRUE(scene.is_ok()) << scene.message();
  scene->path = "textured.json";
  auto rs = RenderScene::build(*scene);
  ASSERT_FALSE(rs.is_ok());
  EXPECT_NE(rs.message().find("textured.json"), std::string::npos) << rs.message();
  EXPECT_NE(rs.message().find("/objects/0"), std::string::npos) << rs.message();
  EXPECT_NE(rs.message().find("cube.obj"), std::string::npos) << rs.message();
}

}  // namespace
}  // namespace loom::render
