// Final gathering (renderer/gather/gather.h) against the path tracer, analytic answers
// and its own statistics: plain and textured agreement, no step across pyramid
// levels and the virtual-ray-tracing transition, seams with and without
// gathering lists, sharp shadows, the self-shadow and inter-reflection switches,
// determinism and option checks. Packs are baked once per run by loom-bake with
// small settings (skipped when loom-bake is not built).
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "common/compare.h"
#include "common/image.h"
#include "formats/pack.h"
#include "formats/scene.h"
#include "renderer/camera.h"
#include "renderer/gather/gather.h"
#include "renderer/path_tracer.h"
#include "renderer/radiosity/form_factor.h"
#include "renderer/radiosity/radiosity.h"
#include "renderer/render_scene.h"
#include "tests/unit/renderer/render_checks.h"
#include "tests/unit/renderer/test_scenes.h"

// The shared image checks (render_checks.h), in every block of this file.
namespace loom::render {
using namespace test::checks;  // NOLINT(google-build-using-namespace)
}  // namespace loom::render

namespace loom::render {
namespace {

namespace fs = std::filesystem;
using test::facing;
using test::mat;
using test::parse_or_die;
using test::QuadSpec;
using test::tex;
using test::vec_json;

const fs::path kBake = fs::path(LOOM_BINARY_DIR) / "baker" / "loom-bake";
const fs::path kSamples = fs::path(LOOM_SOURCE_DIR) / "assets" / "samples";

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// ---------------------------------------------------------------------------
// Packs: baked once per run (brick, 3 levels of 1, 2x2, 4x4 cells, 4x4 bins).

struct Packs {
  bool ok = false;
  std::string error;
  fs::path brick;
};

// The tests' bake settings (small and fast), plus `extra`.
int run_bake(const fs::path& sample, const fs::path& out, const std::string& extra, std::string* err) {
  return test::run_bake(kBake, sample, out, test::test_bake_options(4, 16) + extra, err);
}

const Packs& packs() {
  static const Packs p = [] {
    Packs r;
    if (!fs::exists(kBake)) {
      r.error = "loom-bake is not built";
      return r;
    }
    const fs::path dir = fs::path(::testing::TempDir()) / fmt::format("loom_gather_{}", ::getpid());
    fs::create_directories(dir);
    r.brick = dir / "brick.btfpack";
    std::string err;
    if (run_bake(kSamples / "brick.obj", r.brick, "", &err) != 0) {
      r.error = err;
      return r;
    }
    r.ok = true;
    return r;
  }();
  return p;
}

#define REQUIRE_PACKS()                                               \
  do {                                                                \
    if (!fs::exists(kBake)) GTEST_SKIP() << "loom-bake is not built"; \
    ASSERT_TRUE(packs().ok) << packs().error;                         \
  } while (0)

// ---------------------------------------------------------------------------
// Rendering helpers.

std::string scene_text(const std::string& camera, const std::string& materials, const std::string& textures,
                       const std::vector<QuadSpec>& quads) {
  std::string objects;
  for (const QuadSpec& q : quads) {
    if (!objects.empty()) objects += ",\n";
    objects += fmt::format(R"(  {{"type": "quad", {}, "vertices": [{}, {}, {}, {}]}})", q.what, vec_json(q.v[0]),
                           vec_json(q.v[1]), vec_json(q.v[2]), vec_json(q.v[3]));
  }
  return fmt::format(R"({{
  "camera": {},
  "materials": {{{}}},
  "textures": {{{}}},
  "objects": [
{}
  ]}})",
                     camera, materials, textures, objects);
}

std::string camera_json(Vec3 eye, Vec3 look_at, float fov, int size, Vec3 up = {0, 1, 0}) {
  return fmt::format(R"({{"eye": {}, "look_at": {}, "up": {}, "fov_y_deg": {}, "width": {}, "height": {}}})",
                     vec_json(eye), vec_json(look_at), vec_json(up), fov, size, size);
}

std::string pack_entry(const std::string& name, const fs::path& pack) {
  return fmt::format(R"("{}": {{"pack": "{}"}})", name, pack.string());
}

RadiositySolution solve_or_die(const Scene& scene, double eps, int max_depth = 6) {
  RadiosityOptions o;
  o.eps = eps;
  o.max_depth = max_depth;
  o.visibility_rays = 8;
  o.tolerance = 1e-5;
  o.iterations = 400;
  return test::solve_or_die(scene, o);
}


// ---------------------------------------------------------------------------
// Scenes.

// A unit room of grey walls (albedo 0.5) with a 0.4 x 0.4 light under the
// ceiling and a grey box on the floor. `floor` is mat("wall") or a texture; the
// walls reach kSkirt below the floor so a textured floor's explicit grooves
// (the brick's go 0.04 tiles = 0.02 deep at repeat 2) stay inside the room.
constexpr float kRoomLe = 5.0f, kSkirt = 0.021f;

std::vector<QuadSpec> room_quads(const std::string& floor, bool box) {
  const Vec3 in{0.5f, 0.5f, 0.5f};
  std::vector<QuadSpec> q;
  const float y0 = -kSkirt;
  for (float ya : {y0, 0.0f}) {
    const float yb = ya == y0 ? 0.0f : 1.0f;
    q.push_back(facing(mat("wall"), {0, ya, 0}, {1, ya, 0}, {1, yb, 0}, {0, yb, 0}, in));
    q.push_back(facing(mat("wall"), {0, ya, 1}, {1, ya, 1}, {1, yb, 1}, {0, yb, 1}, in));
    q.push_back(facing(mat("wall"), {0, ya, 0}, {0, yb, 0}, {0, yb, 1}, {0, ya, 1}, in));
    q.push_back(facing(mat("wall"), {1, ya, 0}, {1, yb, 0}, {1, yb, 1}, {1, ya, 1}, in));
  }
  q.push_back(facing(mat("wall"), {0, 1, 0}, {1, 1, 0}, {1, 1, 1}, {0, 1, 1}, in));
  q.push_back(facing(mat("lamp"), {0.3f, 0.99f, 0.3f}, {0.7f, 0.99f, 0.3f}, {0.7f, 0.99f, 0.7f}, {0.3f, 0.99f, 0.7f},
                     {0.5f, 0, 0.5f}));
  q.push_back(facing(floor, {0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1}, in));
  if (box) {
    // [0.55, 0.8] x [0, 0.3] x [0.45, 0.7]: top and four sides, facing out.
    const float x0 = 0.55f, x1 = 0.8f, h = 0.3f, z0 = 0.45f, z1 = 0.7f;
    const Vec3 c{0.5f * (x0 + x1), 0.5f * h, 0.5f * (z0 + z1)};
    const auto out = [&](Vec3 p) { return p + (p - c) * 4.0f; };
    q.push_back(facing(mat("wall"), {x0, h, z0}, {x1, h, z0}, {x1, h, z1}, {x0, h, z1}, out({c.x, h, c.z})));
    q.push_back(facing(mat("wall"), {x0, 0, z0}, {x1, 0, z0}, {x1, h, z0}, {x0, h, z0}, out({c.x, c.y, z0})));
    q.push_back(facing(mat("wall"), {x0, 0, z1}, {x1, 0, z1}, {x1, h, z1}, {x0, h, z1}, out({c.x, c.y, z1})));
    q.push_back(facing(mat("wall"), {x0, 0, z0}, {x0, h, z0}, {x0, h, z1}, {x0, 0, z1}, out({x0, c.y, c.z})));
    q.push_back(facing(mat("wall"), {x1, 0, z0}, {x1, h, z0}, {x1, h, z1}, {x1, 0, z1}, out({x1, c.y, c.z})));
  }
  return q;
}

std::string room_materials() {
  return fmt::format(R"("wall": {{"albedo": [0.5, 0.5, 0.5]}}, "lamp": {{"albedo": [0, 0, 0], "emission": [{0}, {0}, {0}]}})",
                     kRoomLe);
}

// The room seen from near the wall z = 0, looking down at the floor and the box.
const std::string kRoomCamera = camera_json({0.5f, 0.75f, 0.03f}, {0.5f, 0.15f, 0.75f}, 70, 40);

}  // namespace
}  // namespace loom::render

namespace loom::render {
namespace {

// ---------------------------------------------------------------------------
// 1) Plain scenes.

// The furnace: a closed cube of walls of albedo a emitting Le; every pixel is
// Le / (1 - a). The solution's own error at eps 1e-4 is a fraction of a percent
// (radiosity_test's furnace), and the corner hemispheres see the whole cube, so
// away from the cube's edges the gather is within 1% (bound on 95% of the
// pixel-channels; measured ~0.1%). Pixels next to an edge trace the
// neighbouring wall's elements from their gathering lists (they vary across the
// leaf), whose 1/d^2 makes single samples noisy: measured up to 3.9% (seed 1)
// and 7.8% (seed 2) at 4 spp. Averaged over 4 seeds of 16 spp each (64 list
// samples a pixel) the worst is bound at 3%; the image mean at 0.5%.
TEST(GatherPlain, FurnaceIsEmissionOverOneMinusAlbedo) {
  const auto t0 = std::chrono::steady_clock::now();
  const float albedo = 0.5f, le = 1.0f;
  const double expected = double(le) / (1.0 - double(albedo));
  const Scene scene = parse_or_die(test::furnace_scene(albedo, le, 16));
  const RadiositySolution sol = solve_or_die(scene, 1e-4);
  Image sum(16, 16);
  for (int seed = 1; seed <= 4; ++seed) {
    GatherOptions o = gather_options(16);
    o.seed = uint64_t(seed);
    const Gathered g = gather(scene, sol, o);
    ASSERT_EQ(g.image.width(), 16);
    EXPECT_EQ(bad_pixels(g.image), 0);
    for (size_t i = 0; i < sum.pixels().size(); ++i) sum.pixels()[i] += g.image.pixels()[i] * 0.25f;
  }
  double worst = 0;
  int within = 0;
  for (const Rgb& c : sum.pixels())
    for (int k = 0; k < 3; ++k) {
      const double d = std::fabs(double(c[k]) / expected - 1.0);
      worst = std::max(worst, d);
      if (d < 0.01) ++within;
    }
  const double fraction = double(within) / double(3 * sum.pixels().size());
  const double mean = image_mean(sum);
  std::printf("gather furnace: mean %.5f (expected %.5f), %.1f%% of pixel-channels within 1%%, worst %.4f relative; "
              "%.2f s\n",
              mean, expected, 100 * fraction, worst, seconds_since(t0));
  EXPECT_NEAR(mean / expected, 1.0, 0.005);
  EXPECT_GT(fraction, 0.95);
  EXPECT_LT(worst, 0.03);
}

// The grey room with a box, gathered from a fine solution (eps 1e-4) against
// the path tracer (1024 spp). Bounds: the relative MSE after the reference's
// own noise below 0.005 (measured 0.0003) and below the radiosity preview's of
// the same solution (measured 0.0035: the gather traces what the preview
// interpolates); the image mean within 5% (measured 1.8% low: the solution's own
// deficit is 3.0% (its preview's mean; 2.2% at eps 2e-5); before the fix that
// GatherPlain.ElementAcrossTheReceiversPlane holds, the directly lit box top was
// ~10% dark at eps_gather 0.1 and the mean 3.6% low). With the walls black
// (direct light only, the floor grey) the mean is within 1.5% (measured 0.6% low).
TEST(GatherPlain, AgreesWithThePathTracer) {
  const auto t0 = std::chrono::steady_clock::now();
  for (const bool black_walls : {false, true}) {
    SCOPED_TRACE(black_walls ? "direct light only" : "grey walls");
    std::string materials = room_materials();
    std::vector<QuadSpec> q = room_quads(mat("wall"), true);
    if (black_walls) {
      materials = fmt::format(R"("wall": {{"albedo": [0, 0, 0]}}, "floor": {{"albedo": [0.5, 0.5, 0.5]}}, "lamp": {{"albedo": [0, 0, 0], "emission": [{0}, {0}, {0}]}})",
                              kRoomLe);
      q[10].what = mat("floor");
    }
    const Scene scene = parse_or_die(scene_text(kRoomCamera, materials, "", q));
    const RadiositySolution sol = solve_or_die(scene, 1e-4);
    const Gathered g = gather(scene, sol, gather_options(16));
    const Traced ref = path_trace(scene, 1024, 1);
    const Image preview = render_radiosity_preview(sol, scene.camera, 40, 40, 4).value();
    EXPECT_EQ(bad_pixels(g.image), 0);
    const double err = rel_mse(ref.image, g.image), noise = reference_noise(ref);
    const double ratio = image_mean(g.image) / image_mean(ref.image);
    std::printf("gather plain room (%s): rel MSE %.5f, reference noise %.5f, corrected %.5f (preview %.5f); means "
                "gather %.4f preview %.4f path %.4f (gather/path %.4f); list mean %.2f; %.2f s\n",
                black_walls ? "black walls" : "grey walls", err, noise, err - noise, rel_mse(ref.image, preview) - noise,
                image_mean(g.image), image_mean(preview), image_mean(ref.image), ratio,
                stat(g.stats, "gather/list_elements/mean"), seconds_since(t0));
    EXPECT_LT(err - noise, 0.005);
    EXPECT_LT(err, rel_mse(ref.image, preview));
    EXPECT_NEAR(ratio, 1.0, black_walls ? 0.015 : 0.05);
  }
}

// A 0.1 x 0.1 grey plate (albedo 0.5) at height 0.3 facing up, lit by an upright
// 1 x 0.6 lamp (Le 1) 0.2 to its side that reaches from y = 0 to 0.6: half of
// the lamp lies behind the plate's plane. Optionally a 0.2 x 0.2 board just
// under the plate (y = 0.29), where no light from the front can be affected.
// The plate's radiance at its centre must match the path tracer (40000 spp)
// whether the lamp is interpolated from the corners (eps_gather 10) or traced
// from the gathering list (eps_gather 0.001). Bound 5%: the corner interpolation
// over the plate's one leaf (measured +0.5% with the lamp wholly above the plane).
// Regression: visibility rays aimed at random points of the whole element, so
// (corners) those behind the receiver's plane passed through the receiver and
// hit the board, counting the plane's horizon twice on top of the clipped form
// factor (measured 0.774), and (list) samples behind the plane counted as
// blocked (0.500 with half the lamp behind). Both now aim at the part in front
// of the plane; measured corners 1.032, list 1.007 with or without the board.
TEST(GatherPlain, ElementAcrossTheReceiversPlane) {
  for (const int board : {0, 1}) {
    std::vector<QuadSpec> q;
    if (board)
      q.push_back(facing(mat("plate"), {-0.1f, 0.29f, -0.1f}, {0.1f, 0.29f, -0.1f}, {0.1f, 0.29f, 0.1f},
                         {-0.1f, 0.29f, 0.1f}, {0, 0, 0}));
    q.push_back(facing(mat("plate"), {-0.05f, 0.3f, -0.05f}, {0.05f, 0.3f, -0.05f}, {0.05f, 0.3f, 0.05f},
                       {-0.05f, 0.3f, 0.05f}, {0, 1, 0}));
    q.push_back(facing(mat("lamp"), {0.2f, 0, -0.5f}, {0.2f, 0.6f, -0.5f}, {0.2f, 0.6f, 0.5f}, {0.2f, 0, 0.5f},
                       {0, 0.3f, 0}));
    const Scene scene = parse_or_die(
        scene_text(camera_json({-0.3f, 0.8f, 0.0f}, {0, 0.3f, 0}, 0.05f, 1),
                   R"("plate": {"albedo": [0.5, 0.5, 0.5]}, "lamp": {"albedo": [0, 0, 0], "emission": [1, 1, 1]})", "",
                   q));
    const Traced ref = path_trace(scene, 40000, 1);
    const double expected = luminance(ref.image.at(0, 0));
    const RadiositySolution sol = solve_or_die(scene, 1e-2);
    for (const double eg : {10.0, 0.001}) {
      GatherOptions o = gather_options(64);
      o.eps_gather = eg;
      o.gather_rays = 4;
      const Gathered g = gather(scene, sol, o);
      const double v = luminance(g.image.at(0, 0));
      std::printf("plate across the lamp's plane, board %d, eps_gather %g: gather %.5f path %.5f +- %.5f (ratio %.3f), "
                  "list mean %.2f\n",
                  board, eg, v, expected, std::sqrt(luminance(ref.variance.at(0, 0))), v / expected,
                  stat(g.stats, "gather/list_elements/mean"));
      EXPECT_NEAR(v / expected, 1.0, 0.05) << "board " << board << ", eps_gather " << eg;
    }
  }
}

}  // namespace
}  // namespace loom::render

namespace loom::render {
namespace {

// ---------------------------------------------------------------------------
// Geometry of the image: where each pixel centre's ray meets the plane y = 0.

struct FloorPoint {
  bool hit = false;
  Vec3 p;
};

std::vector<FloorPoint> floor_points(const SceneCamera& camera, int width, int height) {
  const PinholeCamera cam(camera, width, height);
  std::vector<FloorPoint> out(size_t(width) * size_t(height));
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const Ray r = cam.ray(float(x) + 0.5f, float(y) + 0.5f);
      if (r.dir.y >= 0) continue;
      const float t = -r.origin.y / r.dir.y;
      out[size_t(y) * size_t(width) + size_t(x)] = {true, r.origin + r.dir * t};
    }
  return out;
}

// (u, v) of point p on the rectangle quad q (v0 -> v1 is u, v0 -> v3 is v).
Vec2 rect_uv(const QuadSpec& q, Vec3 p) {
  const Vec3 a = q.v[1] - q.v[0], b = q.v[3] - q.v[0], d = p - q.v[0];
  return {dot(d, a) / dot(a, a), dot(d, b) / dot(b, b)};
}

// A lamp (Le 1) seen directly, tilted in the image so that its outline crosses
// pixels at a slant, on black: each pixel's exact value is the share of it the
// lamp covers, measured here by 64 x 64 points per pixel against the lamp's
// rectangle (geometry alone). Over the outline pixels the gather's RMS error
// must stay below 0.03 (the bound of 8 x 8 stratified rays: at most 16 strata
// cut, each a Bernoulli of weight 1/64, sqrt(16 / 4) / 64 = 0.031), and the
// interior and exterior exact. Regression: the 9 gathering samples estimated
// the coverage themselves, sqrt(3 / 4) / 9 = 0.096 at most (measured before
// the emission rays: 0.066; since: 0.014).
TEST(GatherPlain, DirectlySeenLampOutlineHasTheExactCoverage) {
  const float c = std::cos(0.5f), sn = std::sin(0.5f);
  auto at = [&](float a, float b) { return Vec3{a * c - b * sn, a * sn + b * c, 0}; };
  std::vector<QuadSpec> q;
  q.push_back(facing(mat("lamp"), at(-0.5f, -0.3f), at(0.5f, -0.3f), at(0.5f, 0.3f), at(-0.5f, 0.3f), {0, 0, -1}));
  constexpr int kSize = 24;
  const Scene scene = parse_or_die(scene_text(camera_json({0, 0, -3}, {0, 0, 0}, 25, kSize),
                                              R"("lamp": {"albedo": [0, 0, 0], "emission": [1, 1, 1]})", "", q));
  const RadiositySolution sol = solve_or_die(scene, 1e-3);
  const Gathered g = gather(scene, sol, gather_options(9));
  const PinholeCamera camera(scene.camera, kSize, kSize);
  double outline_sq = 0, inner_worst = 0;
  int outline = 0;
  for (int y = 0; y < kSize; ++y)
    for (int x = 0; x < kSize; ++x) {
      int covered = 0;
      constexpr int m = 64;
      for (int j = 0; j < m; ++j)
        for (int i = 0; i < m; ++i) {
          const Ray r = camera.ray(float(x) + (float(i) + 0.5f) / m, float(y) + (float(j) + 0.5f) / m);
          const Vec3 p = r.origin + r.dir * (-r.origin.z / r.dir.z);
          const float a = p.x * c + p.y * sn, b = -p.x * sn + p.y * c;
          covered += std::fabs(a) < 0.5f && std::fabs(b) < 0.3f ? 1 : 0;
        }
      const double exact = double(covered) / (m * m), v = luminance(g.image.at(x, y));
      if (covered == 0 || covered == m * m) {
        inner_worst = std::max(inner_worst, std::fabs(v - exact));
      } else {
        outline_sq += (v - exact) * (v - exact);
        ++outline;
      }
    }
  const double rms = std::sqrt(outline_sq / std::max(outline, 1));
  std::printf("lamp outline: %d pixels, RMS error of the coverage %.4f (bound 0.03); inside and outside worst %.2g\n",
              outline, rms, inner_worst);
  ASSERT_GT(outline, 40);
  EXPECT_LT(rms, 0.03);
  EXPECT_LT(inner_worst, 1e-5);
}

// A black plate hanging h = 0.01 over a grey floor (albedo 0.5) covers x < 0,
// under a 2 x 2 lamp (Le 1) at H = 0.5 facing down: a floor point at distance d
// beside the plate's edge sees the lamp where x >= d (1 - H / h) (the rays
// through the plate's edge), so its exact radiance is 0.5 Le F(lamp clipped
// there) by Lambert's formula: half the lamp at the edge, all of it 2 cm away.
// Every pixel column of a strip 0 < x < 0.1 seen from above must match that
// within half of eps_gather plus 1% of noise: a gathering cell splits wherever
// its centre departs from its corners' mean by more than eps_gather of the
// leaf's light, so a bilinear cell that stays errs by about half of that at
// most. Measured 4.7% at eps_gather 0.1, 1.5% at 0.03, both 5 mm from the edge.
// Regression: cells stopped at 1/8 of a leaf, so the leaf corner on the contact
// line (half its light hidden) was interpolated linearly across centimetres:
// 12.4% and 13.3% (the dark strip beside the Fig. 7 room's ceiling lamp).
TEST(GatherPlain, LightBesideAContactEdgeFollowsTheExactProfile) {
  constexpr float kH = 0.5f, kPlate = 0.01f;
  std::vector<QuadSpec> q;
  q.push_back(facing(mat("floor"), {-1, 0, -1}, {1, 0, -1}, {1, 0, 1}, {-1, 0, 1}, {0, 1, 0}));
  q.push_back(facing(mat("black"), {-1, kPlate, -1}, {0, kPlate, -1}, {0, kPlate, 1}, {-1, kPlate, 1}, {0, 1, 0}));
  q.push_back(facing(mat("lamp"), {-1, kH, -1}, {1, kH, -1}, {1, kH, 1}, {-1, kH, 1}, {0, 0, 0}));
  constexpr int kSize = 48;
  const Scene scene = parse_or_die(scene_text(
      camera_json({0.05f, 0.3f, 0}, {0.05f, 0, 0}, 22.6f, kSize, {0, 0, 1}),
      R"("floor": {"albedo": [0.5, 0.5, 0.5]}, "black": {"albedo": [0, 0, 0]}, "lamp": {"albedo": [0, 0, 0], "emission": [1, 1, 1]})",
      "", q));
  // The exact radiance over each pixel column (its middle half of rows), at
  // 4 x 4 points of each pixel (the profile is steep for a pixel's width next
  // to the edge); columns that reach the plate's top are left out.
  const PinholeCamera camera(scene.camera, kSize, kSize);
  std::vector<double> exact(kSize, 0.0);
  std::vector<float> nearest(kSize, 1.0f);
  for (int x = 0; x < kSize; ++x)
    for (int y = kSize / 4; y < 3 * kSize / 4; ++y)
      for (int j = 0; j < 4; ++j)
        for (int i = 0; i < 4; ++i) {
          const Ray r = camera.ray(float(x) + (float(i) + 0.5f) / 4, float(y) + (float(j) + 0.5f) / 4);
          const Vec3 p = r.origin + r.dir * (-r.origin.y / r.dir.y);
          const float cut = std::max(-1.0f, p.x * (1 - kH / kPlate));
          const std::array<Vec3, 4> lit = {Vec3{cut, kH, -1}, Vec3{1, kH, -1}, Vec3{1, kH, 1}, Vec3{cut, kH, 1}};
          exact[size_t(x)] += 0.5 * double(point_polygon_form_factor(p, Vec3{0, 1, 0}, lit)) / 16;
          nearest[size_t(x)] = std::min(nearest[size_t(x)], p.x);
        }
  const RadiositySolution sol = solve_or_die(scene, 1e-3);
  for (const double eps_gather : {0.1, 0.03}) {
    GatherOptions o = gather_options(16);
    o.eps_gather = eps_gather;
    const Gathered g = gather(scene, sol, o);
    double worst = 0, worst_d = 0;
    int columns = 0;
    for (int x = 0; x < kSize; ++x) {
      if (nearest[size_t(x)] < 0.0005f) continue;
      double sum = 0;
      for (int y = kSize / 4; y < 3 * kSize / 4; ++y) sum += luminance(g.image.at(x, y));
      ++columns;
      const double error = std::fabs(sum / exact[size_t(x)] - 1.0);
      if (error > worst) {
        worst = error;
        worst_d = double(nearest[size_t(x)]);
      }
    }
    std::printf("floor beside a plate 1 cm over it, eps_gather %g: %d columns, worst error against the exact profile "
                "%.4f at d = %.4f\n",
                eps_gather, columns, worst, worst_d);
    ASSERT_GT(columns, 30);
    EXPECT_LT(worst, 0.5 * eps_gather + 0.01);
  }
}

// ---------------------------------------------------------------------------
// 2) Textured: a room with a brick floor against the path tracer of its explicit form.

struct TexturedRoomResult {
  double err = 0, noise = 0, worst_block = 0, virtual_weight = 0, level_weight[3] = {0, 0, 0};
};

TexturedRoomResult textured_room(int repeat, int spp) {
  TexturedRoomResult r;
  const auto t0 = std::chrono::steady_clock::now();
  const Scene scene = parse_or_die(scene_text(kRoomCamera, room_materials(), pack_entry("brick", packs().brick),
                                              room_quads(tex("brick", repeat, repeat), false)));
  const RadiositySolution sol = solve_or_die(scene, 1e-4, 5);
  const double t_solve = seconds_since(t0);
  const Gathered g = gather(scene, sol, gather_options(spp));
  const double t_gather = seconds_since(t0) - t_solve;
  const Traced ref = path_trace(scene, 512, 1);
  const double t_ref = seconds_since(t0) - t_solve - t_gather;
  EXPECT_EQ(bad_pixels(g.image), 0);
  r.err = rel_mse(ref.image, g.image);
  r.noise = reference_noise(ref);
  std::string blocks;
  for (int by = 0; by < 4; ++by)
    for (int bx = 0; bx < 4; ++bx) {
      const double mg = mean_luminance(g.image, bx * 10, by * 10, bx * 10 + 10, by * 10 + 10);
      const double mr = mean_luminance(ref.image, bx * 10, by * 10, bx * 10 + 10, by * 10 + 10);
      r.worst_block = std::max(r.worst_block, std::fabs(mg / mr - 1.0));
      blocks += fmt::format(" {:+.3f}", mg / mr - 1.0);
    }
  for (int l = 0; l < 3; ++l) r.level_weight[l] = stat(g.stats, "gather/textures/brick/level_weight/" + std::to_string(l));
  r.virtual_weight = stat(g.stats, "gather/textures/brick/virtual_weight");
  std::printf("gather brick room (repeat %d, %d spp): rel MSE %.5f, reference noise %.5f, corrected %.5f; means gather "
              "%.4f path %.4f; 10x10 blocks gather/path - 1:%s (worst %.4f); level weights %.3f %.3f %.3f virtual "
              "%.3f; solve %.2f s gather %.2f s path %.2f s\n",
              repeat, spp, r.err, r.noise, r.err - r.noise, image_mean(g.image), image_mean(ref.image), blocks.c_str(),
              r.worst_block, r.level_weight[0], r.level_weight[1], r.level_weight[2], r.virtual_weight, t_solve,
              t_gather, t_ref);
  return r;
}

// The grey room with a brick floor (repeat 16: tiles 1/16, footprints of 1/5 to
// 1 tile, so the pyramid levels shade it) against the path tracer of its
// explicit form. Bounds: the radiosity solutions of this room's textured and
// explicit forms agree to 1.4-5.6% (radiosity_textured_test), the plain room's
// gather is within 4% of the path tracer (GatherPlain), so a region's mean may
// be off by their sum, ~8% (measured worst block 2.6%, all blocks 0.8-2.6% dark),
// and the relative MSE after the reference noise below 0.01 (measured 0.0015).
TEST(GatherTextured, AgreesWithTheExplicitPathTracer) {
  REQUIRE_PACKS();
  const TexturedRoomResult r = textured_room(16, 4);
  EXPECT_LT(r.virtual_weight, 0.05);
  EXPECT_LT(r.err - r.noise, 0.01);
  EXPECT_LT(r.worst_block, 0.08);
}

// The same room with repeat 2: every floor sub-pixel is virtually ray traced.
// Measured worst block 2.3%, relative MSE 0.0010 after noise (6-11% brighter,
// 0.0032, before the bin weighting fix of GatherVirtual.FlatTileShadesLikeThePlainFloor).
TEST(GatherTextured, CloseUpAgreesWithTheExplicitPathTracer) {
  REQUIRE_PACKS();
  const TexturedRoomResult r = textured_room(2, 16);
  EXPECT_GT(r.virtual_weight, 0.95);
  EXPECT_LT(r.err - r.noise, 0.01);
  EXPECT_LT(r.worst_block, 0.08);
}

}  // namespace
}  // namespace loom::render

namespace loom::render {
namespace {

using test::write_flat_pack;

// ---------------------------------------------------------------------------
// 3) A long floor seen at a grazing angle under a wide overhead light (8 x 12 at
// height 1.5, Le 1): from the bottom row (0.25 ahead, footprint 1/50 tile) to the
// top (4 ahead, 1/2 tile) the sub-pixel footprint crosses virtual ray tracing,
// the transition and every level of a 3-level pack.

constexpr int kGrazingSize = 48;

constexpr float kGrazingTile = 0.1f;

std::string grazing_scene(const std::string& texture_name, const std::string& textures) {
  std::vector<QuadSpec> q;
  q.push_back(facing(tex(texture_name, 24, 60), {-1.2f, 0, 0}, {1.2f, 0, 0}, {1.2f, 0, 6}, {-1.2f, 0, 6}, {0, 1, 0}));
  q.push_back(facing(mat("lamp"), {-4, 1.5f, -3}, {4, 1.5f, -3}, {4, 1.5f, 9}, {-4, 1.5f, 9}, {0, 0, 0}));
  const float pitch = 13.5f * kPi / 180.0f;
  return scene_text(camera_json({0, 0.12f, 0}, {0, 0.12f - std::tan(pitch), 1}, 24, kGrazingSize),
                    R"("lamp": {"albedo": [0, 0, 0], "emission": [1, 1, 1]})", textures, q);
}

// The continuous level lambda at the centre of each row (gather.h's footprint).
std::vector<float> row_lambdas(const Scene& scene, int spp, float tile) {
  const int w = kGrazingSize, h = kGrazingSize;
  const std::vector<FloorPoint> fp = floor_points(scene.camera, w, h);
  const float pixel_angle = 2.0f * std::tan(0.5f * scene.camera.fov_y_deg * kPi / 180.0f) / float(h);
  const float spread = pixel_angle / std::sqrt(float(spp));
  std::vector<float> out;
  for (int y = 0; y < h; ++y) {
    const Vec3 d = fp[size_t(y) * size_t(w) + size_t(w / 2)].p - scene.camera.eye;
    const float dist = length(d), cosine = std::max(std::fabs(d.y) / dist, 0.02f);
    out.push_back(std::log2(tile / (dist * spread / std::sqrt(cosine))));
  }
  return out;
}

// Gather / path tracer row means of the grazing flat floor, in bands of 4 rows.
struct GrazingBands {
  std::vector<double> band, lambda;  // per band: mean ratio, lambda at its middle
  double levels_mean = 0, virtual_mean = 0, worst_jump = 0, scatter = 0;
  double sigma = 0;  // rms standard error of a band's ratio: gather seeds' spread and path tracer variance
  int levels_rows = 0, virtual_rows = 0;
  double level_weight[3] = {0, 0, 0}, virtual_weight = 0;
};

GrazingBands grazing_bands(bool virtual_ray_tracing) {
  GrazingBands r;
  const std::string pack = write_flat_pack("gather_flat_grazing", 0.6f, 4, 3);
  const Scene scene = parse_or_die(grazing_scene("flat", pack_entry("flat", pack)));
  const RadiositySolution sol = solve_or_die(scene, 1e-3, 3);
  // Four gathers of 4 spp (seeds 1-4: the footprint of 4 spp, 16 samples a
  // pixel): their spread gives the noise of a band's mean.
  constexpr int kSeeds = 4;
  std::vector<Gathered> g;
  for (int seed = 1; seed <= kSeeds; ++seed) {
    GatherOptions o = gather_options(4);
    o.virtual_ray_tracing = virtual_ray_tracing;
    o.seed = uint64_t(seed);
    g.push_back(gather(scene, sol, o));
    EXPECT_EQ(bad_pixels(g.back().image), 0);
  }
  const Traced ref = path_trace(scene, 256, 1);
  const std::vector<float> lambda = row_lambdas(scene, 4, kGrazingTile);
  const std::string key = "gather/textures/flat/";
  for (int l = 0; l < 3; ++l) r.level_weight[l] = stat(g[0].stats, key + "level_weight/" + std::to_string(l));
  r.virtual_weight = stat(g[0].stats, key + "virtual_weight");
  const int w = kGrazingSize;
  // ratio[s][y]: seed s's row mean over the path tracer's.
  std::vector<std::vector<double>> ratio(kSeeds);
  for (int s = 0; s < kSeeds; ++s)
    for (int y = 0; y < kGrazingSize; ++y)
      ratio[size_t(s)].push_back(mean_luminance(g[size_t(s)].image, 0, y, w, y + 1) /
                                 mean_luminance(ref.image, 0, y, w, y + 1));
  double levels_sum = 0, virtual_sum = 0, diff2 = 0, var_sum = 0;
  for (int b = 0; b + 4 <= kGrazingSize; b += 4) {
    double per_seed[kSeeds] = {0, 0, 0, 0}, m = 0;
    for (int s = 0; s < kSeeds; ++s) {
      for (int y = b; y < b + 4; ++y) per_seed[s] += ratio[size_t(s)][size_t(y)] / 4.0;
      m += per_seed[s] / kSeeds;
    }
    double var = 0;
    for (int s = 0; s < kSeeds; ++s) var += (per_seed[s] - m) * (per_seed[s] - m) / (kSeeds - 1);
    // Variance of the band's mean: the seeds' spread over kSeeds, plus the
    // path tracer's own (its variance image), relative to the band's mean.
    double path_sum = 0, path_var = 0;
    for (int y = b; y < b + 4; ++y)
      for (int x = 0; x < w; ++x) {
        path_sum += luminance(ref.image.at(x, y));
        path_var += luminance(ref.variance.at(x, y)) / 3.0;  // channels fully correlated: var of the mean <= mean var
      }
    var_sum += var / kSeeds + m * m * path_var / (path_sum * path_sum);
    if (!r.band.empty()) {
      r.worst_jump = std::max(r.worst_jump, std::fabs(m - r.band.back()));
      diff2 += (m - r.band.back()) * (m - r.band.back());
    }
    r.band.push_back(m);
    r.lambda.push_back(double(lambda[size_t(b) + 2]));
    for (int y = b; y < b + 4; ++y) {
      double my = 0;
      for (int s = 0; s < kSeeds; ++s) my += ratio[size_t(s)][size_t(y)] / kSeeds;
      if (lambda[size_t(y)] < 2.0f) levels_sum += my, ++r.levels_rows;
      if (lambda[size_t(y)] > 3.0f) virtual_sum += my, ++r.virtual_rows;
    }
  }
  r.sigma = std::sqrt(var_sum / double(r.band.size()));
  r.scatter = std::sqrt(diff2 / double(r.band.size() - 1));
  r.levels_mean = r.levels_rows ? levels_sum / r.levels_rows : 0;
  r.virtual_mean = r.virtual_rows ? virtual_sum / r.virtual_rows : 0;
  std::string bands;
  for (size_t b = 0; b < r.band.size(); ++b) bands += fmt::format(" {:.3f}({:.1f})", r.band[b], r.lambda[b]);
  std::printf("grazing flat floor, virtual ray tracing %s: level weights %.3f %.3f %.3f, virtual %.3f\n"
              "  gather/path by band (lambda):%s\n  rows with lambda < 2: %.4f (%d rows); lambda > 3: %.4f (%d rows); "
              "worst neighbouring-band jump %.4f, rms %.4f; band noise sigma %.4f\n",
              virtual_ray_tracing ? "on" : "off", r.level_weight[0], r.level_weight[1], r.level_weight[2],
              r.virtual_weight, bands.c_str(), r.levels_mean, r.levels_rows, r.virtual_mean, r.virtual_rows,
              r.worst_jump, r.scatter, r.sigma);
  return r;
}

// Proves the level blend has no step: with virtual ray tracing off, the
// footprint sweeps levels 0 -> 1 -> 2 and the bottom level below the pyramid
// (the stats show every level used). The flat tile's tables are the same at
// every level and equal the explicit plain floor, so the ratio to the path
// tracer must be 1 in every band. Bounds: 0.5% for the bilinear interpolation of
// the floor's leaf corners (0.2% measured on a plain floor under a lamp) plus 4
// standard errors sigma of a band's ratio (the gather seeds' spread and the path
// tracer's variance image; sigma ~ 0.1%); a jump between bands, 0.5% + 4 sqrt(2)
// sigma. Measured: every band within 0.3% of 1, worst jump 0.24%.
TEST(GatherStability, NoStepAcrossLevels) {
  const auto t0 = std::chrono::steady_clock::now();
  const GrazingBands r = grazing_bands(false);
  for (int l = 0; l < 3; ++l) EXPECT_GT(r.level_weight[l], 0.01) << "level " << l;
  EXPECT_EQ(r.virtual_weight, 0.0);
  for (size_t b = 0; b < r.band.size(); ++b)
    EXPECT_NEAR(r.band[b], 1.0, 0.005 + 4 * r.sigma) << "band " << b << " lambda " << r.lambda[b];
  EXPECT_LT(r.worst_jump, 0.005 + 4 * std::sqrt(2.0) * r.sigma);
  std::printf("  %.2f s\n", seconds_since(t0));
}

// The same floor with virtual ray tracing: below the pyramid (lambda > 3) the
// micro-geometry is traced; its mean must join the levels' without a step.
// Measured: virtual rows 1.0012 of the path tracer like the levels' rows, worst
// neighbouring-band jump 0.0024 (before the bin weighting fix of
// GatherVirtual.FlatTileShadesLikeThePlainFloor: 1.051 against 1.001, a jump of
// 0.036 at the transition).
TEST(GatherStability, NoStepAtTheVirtualRayTracingTransition) {
  const GrazingBands r = grazing_bands(true);
  for (int l = 0; l < 3; ++l) EXPECT_GT(r.level_weight[l], 0.0) << "level " << l;
  EXPECT_GT(r.virtual_weight, 0.0);
  EXPECT_GT(r.virtual_weight, 0.0);
  ASSERT_GT(r.levels_rows, 0);
  ASSERT_GT(r.virtual_rows, 0);
  EXPECT_NEAR(r.levels_mean, 1.0, 0.005 + 4 * r.sigma);
  EXPECT_NEAR(r.virtual_mean / r.levels_mean, 1.0, 0.005 + 4 * r.sigma);
  EXPECT_LT(r.worst_jump, 0.005 + 4 * std::sqrt(2.0) * r.sigma);
}

// The flat Lambertian tile under a square lamp (1 x 1 at height 1, Le 5) seen
// from close by (footprint 1e-4 tile: virtual ray tracing only) must give the
// plain floor's a L F, as the level shading does (GatherStability's levels).
// Regression: each incident bin's radiance was weighted by cos(bin centre) *
// (bin solid angle) instead of the integral of the cosine over the bin; for
// equal-area bins sum_s cos_s omega_s is 2 pi (1 bin), 1.5 pi (2x2), 1.125 pi
// (4x4), 1.031 pi (8x8) instead of pi, and this measured 1.9998 x a L F with 1
// bin, 1.0713 x with 4 x 4. Now each bin's integrated direction vector (its
// normal part the exact projected solid angle): measured 0.9999 for both.
TEST(GatherVirtual, FlatTileShadesLikeThePlainFloor) {
  const double x = 0.5, y = 0.5;
  const double corner = (x / std::sqrt(1 + x * x) * std::atan(y / std::sqrt(1 + x * x)) +
                         y / std::sqrt(1 + y * y) * std::atan(x / std::sqrt(1 + y * y))) /
                        (2 * kPiD);
  const double expected = 0.6 * 5.0 * 4 * corner;
  for (int bins : {1, 4}) {
    SCOPED_TRACE(fmt::format("{} bins per axis", bins));
    const std::string pack = write_flat_pack(fmt::format("gather_flat_{}", bins), 0.6f, bins, 2);
    for (const char* eye : {"[0.3, 0.05, 0]"}) {
      const std::string text = fmt::format(R"({{
        "camera": {{"eye": {}, "look_at": [0, 0, 0], "fov_y_deg": 0.05, "width": 1, "height": 1}},
        "materials": {{"lamp": {{"albedo": [0, 0, 0], "emission": [5, 5, 5]}}}},
        "textures": {{"flat": {{"pack": "{}"}}}},
        "objects": [
          {{"type": "quad", "texture": "flat", "repeat": [20, 20], "vertices": [[-10,0,-10],[-10,0,10],[10,0,10],[10,0,-10]]}},
          {{"type": "quad", "material": "lamp", "vertices": [[-0.5,1,-0.5],[0.5,1,-0.5],[0.5,1,0.5],[-0.5,1,0.5]]}}
        ]}})", eye, pack);
      const Scene scene = parse_or_die(text);
      const RadiositySolution sol = solve_or_die(scene, 1e-3, 4);
      const Gathered g = gather(scene, sol, gather_options(16));
      const double v = luminance(g.image.at(0, 0));
      const double vw = stat(g.stats, "gather/textures/flat/virtual_weight");
      std::printf("flat tile, %d bins per axis, eye %s: virtual weight %.2f, gather %.5f, expected a L F %.5f, ratio %.4f\n",
                  bins, eye, vw, v, expected, v / expected);
      // 1%: the corner interpolation over one leaf (measured 0.2% on a plain floor).
      EXPECT_NEAR(v / expected, 1.0, 0.01) << "virtual weight " << vw;
    }
  }
}

}  // namespace
}  // namespace loom::render

namespace loom::render {
namespace {

// ---------------------------------------------------------------------------
// 4) and 5) Shadows on a plain floor (2 x 2 at y = 0, albedo 0.7), seen from
// straight above (image x runs along world -x, image y along world -z).

struct ShadowScene {
  std::string text;
  QuadSpec floor;
};

// 4) A 0.3 x 0.3 light at height 0.5 over x in [-1, -0.7], and a vertical fin
// (x = -0.3, 0.4 wide, 0.25 high) casting a broad penumbra over x > -0.3.
ShadowScene seam_scene() {
  ShadowScene s;
  s.floor = facing(mat("floor"), {-1, 0, -1}, {1, 0, -1}, {1, 0, 1}, {-1, 0, 1}, {0, 1, 0});
  std::vector<QuadSpec> q{s.floor};
  q.push_back(facing(mat("lamp"), {-1.0f, 0.5f, -0.15f}, {-0.7f, 0.5f, -0.15f}, {-0.7f, 0.5f, 0.15f},
                     {-1.0f, 0.5f, 0.15f}, {-0.85f, 0, 0}));
  q.push_back(facing(mat("fin"), {-0.3f, 0, -0.2f}, {-0.3f, 0, 0.2f}, {-0.3f, 0.25f, 0.2f}, {-0.3f, 0.25f, -0.2f},
                     {-1, 0.1f, 0}));
  s.text = scene_text(camera_json({0.1f, 2.5f, 0}, {0.1f, 0, 0}, 27, 48, {0, 0, 1}),
                      R"("floor": {"albedo": [0.7, 0.7, 0.7]}, "fin": {"albedo": [0.5, 0.5, 0.5]},
                         "lamp": {"albedo": [0, 0, 0], "emission": [10, 10, 10]})",
                      "", q);
  return s;
}

struct SeamMeasure {
  double rel_mse = 0, boundary = 0, interior = 0;  // mean |jump error| across / inside leaves
  int boundary_pairs = 0, interior_pairs = 0;
  double list_mean = 0;
};

// For every pair of neighbouring pixels whose centres lie on the floor, the
// error of the gather's jump against the reference's: |(g_a - g_b) - (r_a - r_b)|
// (luminance), averaged separately over pairs whose centres lie in different
// leaves of the floor's quadtree and pairs inside one leaf. A seam is a jump
// the reference does not have, so it raises the first mean and not the second.
SeamMeasure seams(const Scene& scene, const ShadowScene& s, const RadiositySolution& sol, const Image& g,
                  const Image& r) {
  SeamMeasure m;
  const int w = g.width(), h = g.height();
  const std::vector<FloorPoint> fp = floor_points(scene.camera, w, h);
  std::vector<int64_t> leaf(fp.size(), -1);
  for (size_t i = 0; i < fp.size(); ++i) {
    if (!fp[i].hit) continue;
    const Vec2 uv = rect_uv(s.floor, fp[i].p);
    if (uv.x < 0 || uv.x > 1 || uv.y < 0 || uv.y > 1) continue;
    // Pixels whose footprint may touch the fin's top edge are left out.
    if (std::fabs(fp[i].p.x + 0.3f) < 0.02f && std::fabs(fp[i].p.z) < 0.22f) continue;
    leaf[i] = int64_t(sol.leaf_at(0, uv.x, uv.y));
  }
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (const auto& [dx, dy] : {std::pair{1, 0}, std::pair{0, 1}}) {
        if (x + dx >= w || y + dy >= h) continue;
        const size_t a = size_t(y) * size_t(w) + size_t(x), b = size_t(y + dy) * size_t(w) + size_t(x + dx);
        if (leaf[a] < 0 || leaf[b] < 0) continue;
        const double e = std::fabs((luminance(g.at(x, y)) - luminance(g.at(x + dx, y + dy))) -
                                   (luminance(r.at(x, y)) - luminance(r.at(x + dx, y + dy))));
        if (leaf[a] != leaf[b]) {
          m.boundary += e;
          ++m.boundary_pairs;
        } else {
          m.interior += e;
          ++m.interior_pairs;
        }
      }
  if (m.boundary_pairs) m.boundary /= m.boundary_pairs;
  if (m.interior_pairs) m.interior /= m.interior_pairs;
  m.rel_mse = rel_mse(r, g);
  return m;
}

// Paper §5: with a large eps_gather nothing goes to a gathering list, every
// element is interpolated from each leaf's own corners, and neighbouring leaves
// (gathered independently, of different sizes) disagree along their common
// edges; with a small one the varying elements are traced per shading point.
// Proves: eps_gather 10 leaves seams (the ratio of the jump error across leaf
// boundaries to that inside leaves exceeds a seam-free control's by > 1.5x;
// measured 2.54 vs 1.41), eps_gather 0.01 does not (within 1.2x of the control;
// measured 1.37), and the small one is closer to the path tracer (relative MSE
// measured 0.00016 vs 0.0176).
TEST(GatherSeams, LargeEpsGatherShowsSeamsSmallRemovesThem) {
  const auto t0 = std::chrono::steady_clock::now();
  const ShadowScene s = seam_scene();
  const Scene scene = parse_or_die(s.text);
  const RadiositySolution sol = solve_or_die(scene, 1e-3, 5);
  const Traced ref = path_trace(scene, 1024, 1);
  SeamMeasure m[2];
  const double eps[2] = {10.0, 0.01};
  for (int k = 0; k < 2; ++k) {
    GatherOptions o = gather_options(16);
    o.eps_gather = eps[k];
    const Gathered g = gather(scene, sol, o);
    EXPECT_EQ(bad_pixels(g.image), 0);
    m[k] = seams(scene, s, sol, g.image, ref.image);
    m[k].list_mean = stat(g.stats, "gather/list_elements/mean");
    std::printf("seams, eps_gather %g: rel MSE %.5f (reference noise %.5f); jump error across leaves %.5f (%d pairs), "
                "inside %.5f (%d pairs), ratio %.3f; list mean %.2f\n",
                eps[k], m[k].rel_mse, reference_noise(ref), m[k].boundary, m[k].boundary_pairs, m[k].interior,
                m[k].interior_pairs, m[k].boundary / m[k].interior, m[k].list_mean);
  }
  // A seam-free control at the same pairs: the path tracer with another seed
  // (its noise and the pairs' locations, without any leaf structure).
  const Traced other = path_trace(scene, 64, 2);
  const SeamMeasure control = seams(scene, s, sol, other.image, ref.image);
  std::printf("  control (path tracer, 64 spp, seed 2): across %.5f, inside %.5f, ratio %.3f; %zu leaves; %.2f s\n",
              control.boundary, control.interior, control.boundary / control.interior, sol.leaves().size(),
              seconds_since(t0));
  ASSERT_GT(m[0].boundary_pairs, 100);
  ASSERT_GT(m[0].interior_pairs, 100);
  // eps_gather 10: next to nothing varies by 10 times a leaf's irradiance. Not
  // nothing: a leaf on the shadow's edge whose every visibility ray toward the
  // lamp was blocked in the solution (irradiance 0.0038, the scene's floor
  // 0.0041) is lit at one of its sample points (0.055); measured 0.027 a leaf.
  EXPECT_LT(m[0].list_mean, 0.05) << "eps_gather 10 put elements on the lists";
  EXPECT_GT(m[1].list_mean, 0.0);
  // Pairs across leaves lie where the quadtree is fine, where the light varies,
  // so even a seam-free image may have a ratio above 1: the control's (measured
  // 1.41 on the solution of the power oracle alone, 1.00 since the variation
  // rule refines the lamp's links). 1.2 x the control allows ~5 standard errors
  // of a mean over 562 pairs. Over 16 seeds (reference, gathers and control
  // shifted together) the ratios were 2.14 +- 0.14 (sd) x the control's with
  // eps_gather 10 (lowest 1.80) and 0.97 +- 0.05 x with 0.01 (highest 1.04).
  // Since cells interpolate with their centres (GatherCell::centre) eps_gather
  // 10 shows fewer seams: measured 1.35 x the control (relative MSE 0.0177 ->
  // 0.0054), hence 1.25 x for it.
  const double control_ratio = control.boundary / control.interior;
  EXPECT_GT(m[0].boundary / m[0].interior, 1.25 * control_ratio);
  EXPECT_LT(m[1].boundary / m[1].interior, 1.2 * control_ratio);
  EXPECT_LT(m[1].boundary, m[0].boundary);
  EXPECT_LT(m[1].rel_mse, m[0].rel_mse);
}

// 5) A 0.1 x 0.1 light at height 1 over x = -1, a 0.3 x 0.3 plate at height
// 0.15 over the origin: its shadow's far edge lies at x = 0.353 with a penumbra
// 0.1 * 0.15 / 0.85 ~ 0.018 wide (1.6 pixels).
ShadowScene sharp_scene() {
  ShadowScene s;
  s.floor = facing(mat("floor"), {-1, 0, -1}, {1, 0, -1}, {1, 0, 1}, {-1, 0, 1}, {0, 1, 0});
  std::vector<QuadSpec> q{s.floor};
  q.push_back(facing(mat("lamp"), {-1.05f, 1, -0.05f}, {-0.95f, 1, -0.05f}, {-0.95f, 1, 0.05f}, {-1.05f, 1, 0.05f},
                     {-1, 0, 0}));
  q.push_back(facing(mat("fin"), {-0.15f, 0.15f, -0.15f}, {0.15f, 0.15f, -0.15f}, {0.15f, 0.15f, 0.15f},
                     {-0.15f, 0.15f, 0.15f}, {-1, 1, 0}));
  s.text = scene_text(camera_json({0.15f, 2.5f, 0}, {0.15f, 0, 0}, 16, 64, {0, 0, 1}),
                      R"("floor": {"albedo": [0.7, 0.7, 0.7]}, "fin": {"albedo": [0.5, 0.5, 0.5]},
                         "lamp": {"albedo": [0, 0, 0], "emission": [400, 400, 400]})",
                      "", q);
  return s;
}

// The shadow's far edge along world x, rows |z| < 0.1 averaged: the shadow
// level (x in [0.2, 0.3]), the lit level (x in [0.42, 0.48]) and the 10-90%
// width in world units (pixels counted between the two thresholds).
struct Edge {
  double shadow = 0, lit = 0, width = 0;
};

Edge shadow_edge(const Scene& scene, const Image& image) {
  const int w = image.width(), h = image.height();
  const std::vector<FloorPoint> fp = floor_points(scene.camera, w, h);
  std::vector<double> profile(size_t(w), 0.0), xs(size_t(w), 0.0);
  std::vector<int> count(size_t(w), 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const FloorPoint& p = fp[size_t(y) * size_t(w) + size_t(x)];
      if (!p.hit || std::fabs(p.p.z) > 0.1f) continue;
      profile[size_t(x)] += luminance(image.at(x, y));
      xs[size_t(x)] = double(p.p.x);
      ++count[size_t(x)];
    }
  Edge e;
  int ns = 0, nl = 0;
  for (int x = 0; x < w; ++x) {
    if (!count[size_t(x)]) continue;
    profile[size_t(x)] /= count[size_t(x)];
    if (xs[size_t(x)] > 0.2 && xs[size_t(x)] < 0.3) e.shadow += profile[size_t(x)], ++ns;
    if (xs[size_t(x)] > 0.42 && xs[size_t(x)] < 0.48) e.lit += profile[size_t(x)], ++nl;
  }
  e.shadow /= std::max(ns, 1);
  e.lit /= std::max(nl, 1);
  const double lo = e.shadow + 0.1 * (e.lit - e.shadow), hi = e.shadow + 0.9 * (e.lit - e.shadow);
  int between = 0;
  for (int x = 0; x < w; ++x)
    if (count[size_t(x)] && xs[size_t(x)] > 0.3 && xs[size_t(x)] < 0.42 && profile[size_t(x)] > lo &&
        profile[size_t(x)] < hi)
      ++between;
  const double pixel = 2 * 2.5 * std::tan(0.5 * double(scene.camera.fov_y_deg) * kPiD / 180.0) / h;
  e.width = between * pixel;
  return e;
}

// Proves a sharp shadow stays sharp with the default eps_gather: the light's
// elements vary across the leaves at the shadow's edge, go to their gathering
// lists and are traced per shading point, so the edge is as wide as the path
// tracer's (within a pixel: the 10-90% count moves by one pixel with the edge's
// sub-pixel position) and its contrast lit/shadow the same within 10% (the
// shadow level is indirect-only, ~4% of the lit level, where the relative noise
// is large). Control: eps_gather 10 interpolates the light across leaves of
// 1/32 (1.8 pixels) and widens the edge.
TEST(GatherShadows, SharpShadowsStaySharp) {
  const auto t0 = std::chrono::steady_clock::now();
  const ShadowScene s = sharp_scene();
  const Scene scene = parse_or_die(s.text);
  const RadiositySolution sol = solve_or_die(scene, 1e-3, 5);
  const Traced ref = path_trace(scene, 256, 1);
  const Edge er = shadow_edge(scene, ref.image);
  const Gathered g = gather(scene, sol, gather_options(16));
  EXPECT_EQ(bad_pixels(g.image), 0);
  const Edge eg = shadow_edge(scene, g.image);
  GatherOptions o = gather_options(16);
  o.eps_gather = 10;
  const Gathered gc = gather(scene, sol, o);
  const Edge ec = shadow_edge(scene, gc.image);
  const double pixel = 2 * 2.5 * std::tan(0.5 * double(scene.camera.fov_y_deg) * kPiD / 180.0) / 64;
  std::printf("sharp shadow (pixel %.4f): path shadow %.4f lit %.4f width %.4f; gather shadow %.4f lit %.4f width %.4f "
              "(list mean %.2f); eps_gather 10: shadow %.4f lit %.4f width %.4f; rel MSE %.5f vs %.5f; %.2f s\n",
              pixel, er.shadow, er.lit, er.width, eg.shadow, eg.lit, eg.width,
              stat(g.stats, "gather/list_elements/mean"), ec.shadow, ec.lit, ec.width, rel_mse(ref.image, g.image),
              rel_mse(ref.image, gc.image), seconds_since(t0));
  EXPECT_GT(stat(g.stats, "gather/list_elements/mean"), 0.0);
  EXPECT_LE(std::fabs(eg.width - er.width), 1.01 * pixel);
  EXPECT_NEAR(eg.lit / er.lit, 1.0, 0.03);
  EXPECT_NEAR((eg.lit - eg.shadow) / (er.lit - er.shadow), 1.0, 0.10);
  EXPECT_GT(ec.width, eg.width);
}

}  // namespace
}  // namespace loom::render

namespace loom::render {
namespace {

// ---------------------------------------------------------------------------
// 6) and 7) A 1 x 1 brick floor (repeat 16: tiles 1/16) lit at low elevation
// (5-30 degrees: the grooves shadow each other) by a 0.3 x 0.6 upright light
// 0.2 beyond its edge x = 0, seen from far (footprint ~1/2 tile: levels only) or from
// close by (0.15 above the floor: ~1/40 tile, virtual ray tracing only).

std::string effects_scene(bool close) {
  std::vector<QuadSpec> q;
  q.push_back(facing(tex("brick", 16, 16), {0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1}, {0.5f, 1, 0.5f}));
  q.push_back(facing(mat("lamp"), {-0.2f, 0.05f, 0.2f}, {-0.2f, 0.35f, 0.2f}, {-0.2f, 0.35f, 0.8f},
                     {-0.2f, 0.05f, 0.8f}, {0.5f, 0, 0.5f}));
  const std::string camera = close ? camera_json({0.5f, 0.15f, 0.5f}, {0.5f, 0, 0.5f}, 40, 24, {0, 0, 1})
                                   : camera_json({0.5f, 3, 0.5f}, {0.5f, 0, 0.5f}, 19, 16, {0, 0, 1});
  return scene_text(camera, R"("lamp": {"albedo": [0, 0, 0], "emission": [5, 5, 5]})",
                    pack_entry("brick", packs().brick), q);
}

Gathered gather_effects(const Scene& scene, const RadiositySolution& sol, bool self_shadow, bool interreflection,
                        uint64_t seed = 1) {
  GatherOptions o = gather_options(4);
  o.self_shadow = self_shadow;
  o.interreflection = interreflection;
  o.seed = seed;
  Gathered g = gather(scene, sol, o);
  EXPECT_EQ(bad_pixels(g.image), 0);
  return g;
}

// Proves self-shadowing and inter-reflection act only in virtual ray tracing
// (paper Fig. 6): from afar (virtual weight exactly 0) switching them off gives
// the very same image; close by (virtual weight 1) self-shadowing off brightens
// the brick (no occlusion ray is traced toward the light) and inter-reflection
// off darkens it (F_i's one bounce inside the grooves is lost). Measured +25%
// and -5% of the image mean since self-shadowing traces occlusion rays from
// each hit (+0.7% with the old centroid bits) and F_i counts the listed lamp
// (-0.7% before): each must exceed 0.2% and 4x its own noise (the difference
// between the effects measured with two seeds), and stay below 50% (all of
// the light the grooves could gain or lose). With both on, the mean of the two
// seeds must be the explicit path tracer's within 3% (measured +1.5%; the two
// seeds differ by 1.9% at 4 spp).
TEST(GatherEffects, SelfShadowAndInterreflectionChangeOnlyVirtualRayTracedRegions) {
  REQUIRE_PACKS();
  const auto t0 = std::chrono::steady_clock::now();
  const Scene far = parse_or_die(effects_scene(false));
  const RadiositySolution sol = solve_or_die(far, 1e-3, 4);
  const Gathered base = gather_effects(far, sol, true, true);
  ASSERT_EQ(stat(base.stats, "gather/textures/brick/virtual_weight"), 0.0);
  EXPECT_NEAR(stat(base.stats, "gather/textures/brick/level_weight/0") +
                  stat(base.stats, "gather/textures/brick/level_weight/1") +
                  stat(base.stats, "gather/textures/brick/level_weight/2"),
              1.0, 1e-9);
  EXPECT_EQ(gather_effects(far, sol, false, true).image.pixels(), base.image.pixels());
  EXPECT_EQ(gather_effects(far, sol, true, false).image.pixels(), base.image.pixels());
  EXPECT_EQ(gather_effects(far, sol, false, false).image.pixels(), base.image.pixels());

  const Scene close = parse_or_die(effects_scene(true));
  // Each effect measured with seeds 1 and 2: the switches consume no random
  // numbers, so on/off images of one seed are paired, and the two seeds' effects
  // differ only by the noise of the paired difference.
  double gain[2], loss[2], mean[2];
  for (int k = 0; k < 2; ++k) {
    const Gathered on = gather_effects(close, sol, true, true, uint64_t(k) + 1);
    EXPECT_GT(stat(on.stats, "gather/textures/brick/virtual_weight"), 0.999);
    mean[k] = image_mean(on.image);
    gain[k] = image_mean(gather_effects(close, sol, false, true, uint64_t(k) + 1).image) / mean[k] - 1.0;
    loss[k] = 1.0 - image_mean(gather_effects(close, sol, true, false, uint64_t(k) + 1).image) / mean[k];
  }
  const Traced ref = path_trace(close, 256, 1);
  std::printf("effects: far mean %.4f (levels %.3f %.3f %.3f); close mean %.4f / %.4f (seeds 1 / 2), path %.4f; "
              "self-shadow off %+.4f / %+.4f, inter-reflection off %+.4f / %+.4f; %.2f s\n",
              image_mean(base.image), stat(base.stats, "gather/textures/brick/level_weight/0"),
              stat(base.stats, "gather/textures/brick/level_weight/1"),
              stat(base.stats, "gather/textures/brick/level_weight/2"), mean[0], mean[1], image_mean(ref.image),
              gain[0], gain[1], -loss[0], -loss[1], seconds_since(t0));
  EXPECT_NEAR(0.5 * (mean[0] + mean[1]) / image_mean(ref.image), 1.0, 0.03);
  for (int k = 0; k < 2; ++k) {
    EXPECT_GT(gain[k], std::max(0.002, 4 * std::fabs(gain[0] - gain[1])));
    EXPECT_LT(gain[k], 0.5);
    EXPECT_GT(loss[k], std::max(0.002, 4 * std::fabs(loss[0] - loss[1])));
    EXPECT_LT(loss[k], 0.5);
  }
}

// 7) The same image for a seed on 1 thread and on all; another seed differs.
TEST(GatherDeterminism, SameSeedSameImageOnAnyThreadCount) {
  REQUIRE_PACKS();
  const Scene close = parse_or_die(effects_scene(true));
  const RadiositySolution sol = solve_or_die(close, 1e-3, 4);
  // Plus the seam scene's plain floor with gathering lists.
  const ShadowScene s = seam_scene();
  const Scene plain = parse_or_die(s.text);
  const RadiositySolution sol_plain = solve_or_die(plain, 1e-3, 5);
  for (const auto& [scene, solution] : {std::pair{&close, &sol}, std::pair{&plain, &sol_plain}}) {
    GatherOptions o = gather_options(4);
    o.eps_gather = 0.01;
    o.threads = 1;
    const Gathered a = gather(*scene, *solution, o);
    o.threads = 0;
    const Gathered b = gather(*scene, *solution, o);
    o.threads = 2;
    const Gathered c = gather(*scene, *solution, o);
    o.seed = 2;
    const Gathered d = gather(*scene, *solution, o);
    EXPECT_EQ(bad_pixels(a.image), 0);
    EXPECT_EQ(a.image.pixels(), b.image.pixels());
    EXPECT_EQ(a.image.pixels(), c.image.pixels());
    EXPECT_NE(a.image.pixels(), d.image.pixels());
    EXPECT_EQ(stat(a.stats, "gather/leaves_built"), stat(b.stats, "gather/leaves_built"));
    EXPECT_GT(stat(a.stats, "gather/list_elements/mean"), 0.0);
  }
}

// 8) Options out of range are refused with a message naming the option.
TEST(GatherOptionsCheck, BadOptionsAreRefused) {
  const Scene scene = parse_or_die(test::furnace_scene(0.5f, 1.0f, 4));
  const RadiositySolution sol = solve_or_die(scene, 1e-2, 2);
  struct Case {
    const char* what;
    void (*set)(GatherOptions&);
  };
  const Case cases[] = {
      {"--spp", [](GatherOptions& o) { o.spp = 0; }},
      {"--spp", [](GatherOptions& o) { o.spp = kMaxSpp + 1; }},
      {"--eps-gather", [](GatherOptions& o) { o.eps_gather = 0; }},
      {"--eps-gather", [](GatherOptions& o) { o.eps_gather = -1; }},
      {"--eps-gather", [](GatherOptions& o) { o.eps_gather = std::nan(""); }},
      {"--eps-gather", [](GatherOptions& o) { o.eps_gather = 1e7; }},
      {"--gather-rays", [](GatherOptions& o) { o.gather_rays = 0; }},
      {"--gather-rays", [](GatherOptions& o) { o.gather_rays = kMaxGatherRays + 1; }},
      {"--self-shadow-rays", [](GatherOptions& o) { o.self_shadow_rays = 0; }},
      {"--self-shadow-rays", [](GatherOptions& o) { o.self_shadow_rays = kMaxSelfShadowRays + 1; }},
      {"vertex rays", [](GatherOptions& o) { o.vertex_rays = 0; }},
      {"vertex rays", [](GatherOptions& o) { o.vertex_rays = kMaxVertexRays + 1; }},
      {"variance points", [](GatherOptions& o) { o.variance_points = -1; }},
      {"variance points", [](GatherOptions& o) { o.variance_points = kMaxVariancePoints + 1; }},
      {"--levels", [](GatherOptions& o) { o.levels = 13; }},
      {"--levels", [](GatherOptions& o) { o.levels = -1; }},
      {"--threads", [](GatherOptions& o) { o.threads = -1; }},
      {"--threads", [](GatherOptions& o) { o.threads = kMaxThreads + 1; }},
      {"image size", [](GatherOptions& o) { o.width = 16385; }},
      {"image size", [](GatherOptions& o) { o.width = -1; }},
      // The furnace has 6 initial patches.
      {"initial patches", [](GatherOptions& o) { o.max_patches = 5; }},
  };
  for (const Case& c : cases) {
    GatherOptions o = gather_options(1);
    c.set(o);
    Stats stats;
    auto image = render_gather(scene, sol, o, stats);
    ASSERT_FALSE(image.is_ok()) << c.what;
    EXPECT_NE(image.message().find(c.what), std::string::npos) << image.message();
  }
  // The limits themselves are accepted.
  GatherOptions o = gather_options(1);
  o.levels = 12;
  o.eps_gather = 1e6;
  o.variance_points = 0;
  Stats stats;
  auto image = render_gather(scene, sol, o, stats);
  EXPECT_TRUE(image.is_ok()) << image.message();
}

}  // namespace
}  // namespace loom::render

namespace loom::render {
namespace {

// A 2 x 2 wall of 4 x 4 tiles of `pack` in the plane z = 0 facing +z, a 0.3 x
// 0.3 lamp (Le 20) 2 away from its centre at `elevation` degrees above the
// wall's plane and facing it, nothing else; the camera 1.2 in front (every
// sub-pixel virtually ray traced).
// The 2 x 2 wall of `pack` and the camera 1.2 in front of it, with one more
// quad at `corners` of material `name` (its JSON object `body`).
std::string wall_scene(const fs::path& pack, const std::string& name, const std::string& body,
                       const std::array<Vec3, 4>& corners) {
  return fmt::format(R"({{
    "camera": {{"eye": [0, -0.2, 1.2], "look_at": [0, 0, 0], "up": [0, 1, 0], "fov_y_deg": 50, "width": 48, "height": 36}},
    "materials": {{"{0}": {1}}},
    "textures": {{"t": {{"pack": "{2}"}}}},
    "objects": [
      {{"type": "quad", "texture": "t", "repeat": [4, 4], "vertices": [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]}},
      {{"type": "quad", "material": "{0}", "vertices": [{3}, {4}, {5}, {6}]}}
    ]}})", name, body, pack.string(), vec_json(corners[0]), vec_json(corners[1]), vec_json(corners[2]),
                     vec_json(corners[3]));
}

std::string lit_wall_scene(const fs::path& pack, float elevation) {
  const float e = elevation * kPi / 180.0f;
  const Vec3 d(0, std::cos(e), std::sin(e));
  const Vec3 c = d * 2.0f, u(0.15f, 0, 0), v = Vec3(0, d.z, -d.y) * 0.15f;
  // Corners ordered so that the lamp's front, (v1 - v0) x (v3 - v0), faces the wall.
  return wall_scene(pack, "lamp", R"({"albedo": [0, 0, 0], "emission": [20, 20, 20]})",
                    {c - u - v, c - u + v, c + u + v, c + u - v});
}

// The gathered image's mean (two seeds of 64 spp, every sub-pixel virtually
// ray traced) over the explicit path tracer's (256 spp), with the standard
// errors of either side (the path tracer's from its pixel variances, the
// gathering's from its two seeds), relative to the path tracer's mean.
struct MeanAgainstPath {
  double ratio = 0, sigma_path = 0, sigma_gather = 0;
};

MeanAgainstPath mean_against_path(const Scene& scene, const RadiositySolution& sol) {
  const auto gathered = gather_two_seeds(scene, sol, gather_options(64), 1);
  double g[2];
  for (int k = 0; k < 2; ++k) {
    EXPECT_GT(stat(gathered[size_t(k)].stats, "gather/textures/t/virtual_weight"), 0.999);
    g[k] = image_mean(gathered[size_t(k)].image);
  }
  const Traced ref = path_trace(scene, 256, 7);
  const double p = image_mean(ref.image);
  double var = 0;
  for (const Rgb& v : ref.variance.pixels()) var += double(v.r + v.g + v.b) / 9.0;
  MeanAgainstPath r;
  r.sigma_path = std::sqrt(var) / double(ref.image.pixels().size()) / p;
  r.sigma_gather = std::fabs(g[0] - g[1]) / 2.0 / p;
  r.ratio = 0.5 * (g[0] + g[1]) / p;
  return r;
}

// Proves virtual ray tracing shades a lit wall as its explicit form does, for
// every bundled sample, lit from 60 and from 25 degrees: the image mean (the
// wall, and the black behind its holes) within 1% of the explicit path
// tracer's, plus four standard errors (the path tracer's from its pixel
// variances, the gathering's from two seeds). Measured on the full packs of
// tools/demo (8 x 8 bins): -0.0% / -0.1% (wicker), -0.0 / 0.0 (grid), -0.0 /
// -0.2 (brick), +0.3 / -0.8 (textile). Before: -2.5 / -3.4, -92 / -87 (the
// grid's tops missed, see TileMap.VirtualRayTracingSeesFacesOnTheSlabTop),
// -1.6 / -4.9, -1.9 / -8.7: the centroid's majority-vote shadow bit, the
// lamp's light spread over its bin, F_i missing for listed light, and grazing
// scene rays shadowed again by the neighbouring tiles. The pebbles (inter-
// reflection a quarter of their light): F_i of the lamp read in its nearest
// bin gave -0.6 / -2.1% (full pack; -0.6 / -2.0% here), read between the
// bins' centres -1.0 / -0.5% (-0.7 / -0.9% here); with 4 x 4 bins even that
// leaves -1.6 / +2.1%, so their test pack has 8 x 8.
TEST(GatherVirtual, LitWallOfEverySampleMatchesTheExplicitPathTracer) {
  if (!fs::exists(kBake)) GTEST_SKIP() << "loom-bake is not built";
  const auto t0 = std::chrono::steady_clock::now();
  const fs::path dir = fs::path(::testing::TempDir()) / fmt::format("loom_lit_wall_{}", ::getpid());
  fs::create_directories(dir);
  // The pebbles, an OpenVDB level set, are generated (coarser) as tools/demo does.
  const fs::path make_pebbles = fs::path(LOOM_BINARY_DIR) / "tools" / "loom-make-pebbles";
  const fs::path pebbles = dir / "pebbles.vdb";
  ASSERT_EQ(std::system(fmt::format("'{}' '{}' --seed 1 --voxels-per-tile 16 >/dev/null 2>&1", make_pebbles.string(),
                                    pebbles.string())
                            .c_str()),
            0);
  for (const char* name : {"brick", "wicker", "grid", "textile", "pebbles"}) {
    const fs::path pack = dir / (std::string(name) + ".btfpack");
    const bool level_set = std::string(name) == "pebbles";
    std::string err;
    if (level_set)  // 8 x 8 bins, loom-bake's default: 4 x 4 leave F_i's bins too coarse (above)
      ASSERT_EQ(test::run_bake(kBake, pebbles, pack, test::test_bake_options(8, 16), &err), 0) << err;
    else
      ASSERT_EQ(run_bake(kSamples / (std::string(name) + ".obj"), pack, "", &err), 0) << err;
    for (const float elevation : {60.0f, 25.0f}) {
      SCOPED_TRACE(fmt::format("{} lit from {} degrees", name, elevation));
      const Scene scene = parse_or_die(lit_wall_scene(pack, elevation));
      const RadiositySolution sol = solve_or_die(scene, 1e-3, 4);
      const MeanAgainstPath m = mean_against_path(scene, sol);
      std::printf("lit wall, %s from %.0f degrees: gather / path %.4f (path sigma %.4f, gather sigma %.4f)\n", name,
                  double(elevation), m.ratio, m.sigma_path, m.sigma_gather);
      EXPECT_NEAR(m.ratio, 1.0, 0.01 + 4 * std::hypot(m.sigma_path, m.sigma_gather));
    }
  }
  std::printf("lit walls: %.2f s\n", seconds_since(t0));
  fs::remove_all(dir);
}

// Proves virtual ray tracing reads the inter-reflected light of a large, near
// emitter on the gathering list: a 2 x 2 wicker wall (4 x 4 tiles) 0.3 over an
// emitting floor (Le 1, 4 x 4, albedo 0) that reaches under it to both sides,
// nothing else, against the explicit path tracer: the image mean within 1%
// plus four standard errors. F_i is per unit irradiance on a plane facing the
// light, so the floor brings the integral of its radiance times F_i over the
// solid angle it fills; it was read as the form factor toward a plane facing
// the floor's centre times F_i of one direction, which lost the light of the
// floor's far and near parts and all of it behind that plane (through the
// holes): -2.4% here (another wall, 96 x 72 with the full pack: -2.45%, its
// inter-reflected light -56%); since -0.9% (-0.2%, -0.5%).
TEST(GatherVirtual, WallOnAnEmittingFloorGetsItsInterreflectedLight) {
  if (!fs::exists(kBake)) GTEST_SKIP() << "loom-bake is not built";
  const fs::path dir = fs::path(::testing::TempDir()) / fmt::format("loom_floor_wall_{}", ::getpid());
  fs::create_directories(dir);
  const fs::path pack = dir / "wicker.btfpack";
  std::string err;
  // 8 x 8 bins: 4 x 4 leave F_i's own bins too coarse (-1.9% with a floor
  // that stops under the wall).
  ASSERT_EQ(test::run_bake(kBake, kSamples / "wicker.obj", pack, test::test_bake_options(8, 16), &err), 0) << err;
  const Scene scene = parse_or_die(wall_scene(pack, "floor", R"({"albedo": [0, 0, 0], "emission": [1, 1, 1]})",
                                              {Vec3(-2, -1.3f, -2), Vec3(-2, -1.3f, 2), Vec3(2, -1.3f, 2),
                                               Vec3(2, -1.3f, -2)}));
  const RadiositySolution sol = solve_or_die(scene, 1e-3, 4);
  const MeanAgainstPath m = mean_against_path(scene, sol);
  std::printf("wicker wall on an emitting floor: gather / path %.4f (path sigma %.4f, gather sigma %.4f)\n", m.ratio,
              m.sigma_path, m.sigma_gather);
  EXPECT_NEAR(m.ratio, 1.0, 0.01 + 4 * std::hypot(m.sigma_path, m.sigma_gather));
  fs::remove_all(dir);
}

// Proves F_i read between the bins' centres falls to 0 at the horizon, as the
// light a periodic tiling lets into its grooves does: a brick wall (8 x 8
// bins) lit by a lamp standing at its side, 1 to 18 degrees above the wall's
// plane and across its vertical joints, against the explicit path tracer,
// column by column of the image (each column's sum over its rows; a joint
// is a column or two). With the weights clamped to the outermost centres
// (7 degrees up at 8 x 8 bins) the light below them read F_i at 7 degrees,
// and the joint columns read +12% to +31% (the full pack: +24..+35%); now
// +6..+11% at the worst joints (the nearest column 2.1% under its bound of
// 8% plus four standard errors). What remains is the joints that run along
// the light (rows of the image, not checked): F_i's peak when the light
// runs straight down a groove lies between two bins' centres.
TEST(GatherVirtual, GrazingLightAcrossGroovesMatchesTheExplicitPathTracerInEveryColumn) {
  if (!fs::exists(kBake)) GTEST_SKIP() << "loom-bake is not built";
  const fs::path dir = fs::path(::testing::TempDir()) / fmt::format("loom_grazing_{}", ::getpid());
  fs::create_directories(dir);
  const fs::path pack = dir / "brick.btfpack";
  std::string err;
  ASSERT_EQ(test::run_bake(kBake, kSamples / "brick.obj", pack, test::test_bake_options(8, 256), &err), 0) << err;
  const Scene scene = parse_or_die(fmt::format(R"({{
    "camera": {{"eye": [0, 0, 2.4], "look_at": [0, 0, 0], "up": [0, 1, 0], "fov_y_deg": 45, "width": 128, "height": 128}},
    "materials": {{"lamp": {{"albedo": [0, 0, 0], "emission": [20, 20, 20]}}}},
    "textures": {{"t": {{"pack": "{}"}}}},
    "objects": [
      {{"type": "quad", "texture": "t", "repeat": [4, 4], "vertices": [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]}},
      {{"type": "quad", "material": "lamp", "vertices": [[1.3, -0.3, 0.05], [1.3, -0.3, 0.35], [1.3, 0.3, 0.35], [1.3, 0.3, 0.05]]}}
    ]}})", pack.string()));
  const RadiositySolution sol = solve_or_die(scene, 1e-3, 4);
  const auto gathered = gather_two_seeds(scene, sol, gather_options(16), 1);
  const Traced ref = path_trace(scene, 256, 7);
  const int w = ref.image.width(), h = ref.image.height();
  double worst = 0, worst_excess = -1e30;
  int worst_x = -1;
  for (int x = 2; x < w - 2; ++x) {  // the image's outermost columns hold half joints
    double p = 0, var = 0, g[2] = {0, 0};
    for (int y = 0; y < h; ++y) {
      p += luminance(ref.image.at(x, y));
      const Rgb v = ref.variance.at(x, y);
      var += double(v.r + v.g + v.b) / 9.0;
      for (int k = 0; k < 2; ++k) g[k] += luminance(gathered[size_t(k)].image.at(x, y));
    }
    ASSERT_GT(p, 0);
    const double ratio = 0.5 * (g[0] + g[1]) / p;
    const double sigma = std::hypot(std::sqrt(var) / p, std::fabs(g[0] - g[1]) / 2.0 / p);
    const double excess = std::fabs(ratio - 1) - (0.08 + 4 * sigma);
    if (std::fabs(ratio - 1) > worst) worst = std::fabs(ratio - 1);
    if (excess > worst_excess) {
      worst_excess = excess;
      worst_x = x;
    }
    EXPECT_LE(excess, 0) << "column " << x << ": gather / path " << ratio << " (sigma " << sigma << ")";
  }
  std::printf("grazing light across brick joints: worst column %.3f off, column %d nearest its bound (%.3f under)\n",
              worst, worst_x, -worst_excess);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace loom::render

namespace loom::render {
namespace {

// A closed unit box of walls of albedo 0.7 lit by a 0.2 x 0.2 lamp (Le 10)
// hanging 1e-3 under the ceiling; the camera inside near the front wall.
std::string unit_box_scene(int size) {
  return fmt::format(R"({{
    "camera": {{"eye": [0.5, 0.5, 0.03], "look_at": [0.5, 0.5, 1], "up": [0, 1, 0], "fov_y_deg": 80, "width": {0}, "height": {0}}},
    "materials": {{"white": {{"albedo": [0.7, 0.7, 0.7]}}, "lamp": {{"albedo": [0, 0, 0], "emission": [10, 10, 10]}}}},
    "objects": [
      {{"type": "quad", "material": "white", "vertices": [[0,0,0],[0,0,1],[1,0,1],[1,0,0]]}},
      {{"type": "quad", "material": "white", "vertices": [[0,1,0],[1,1,0],[1,1,1],[0,1,1]]}},
      {{"type": "quad", "material": "white", "vertices": [[1,0,1],[0,0,1],[0,1,1],[1,1,1]]}},
      {{"type": "quad", "material": "white", "vertices": [[0,0,0],[1,0,0],[1,1,0],[0,1,0]]}},
      {{"type": "quad", "material": "white", "vertices": [[0,0,0],[0,1,0],[0,1,1],[0,0,1]]}},
      {{"type": "quad", "material": "white", "vertices": [[1,0,0],[1,0,1],[1,1,1],[1,1,0]]}},
      {{"type": "quad", "material": "lamp", "vertices": [[0.4,0.999,0.4],[0.6,0.999,0.4],[0.6,0.999,0.6],[0.4,0.999,0.6]]}}
    ]}})", size);
}

// Which wall of the unit box pixel (x, y)'s centre ray leaves through (0 floor,
// 1 ceiling, 2 back, 4 left, 5 right), -1 within 1.5% of an edge of the box.
int box_wall(const PinholeCamera& camera, int x, int y) {
  const Ray ray = camera.ray(float(x) + 0.5f, float(y) + 0.5f);
  float best = std::numeric_limits<float>::infinity();
  int wall = -1;
  const int ids[3][2] = {{4, 5}, {0, 1}, {3, 2}};  // per axis: the plane at 0, at 1
  for (int a = 0; a < 3; ++a)
    for (int k = 0; k < 2; ++k) {
      const float d = ray.dir[a];
      if (d == 0) continue;
      const float t = (float(k) - ray.origin[a]) / d;
      if (t > 0 && t < best) {
        best = t;
        wall = ids[a][k];
      }
    }
  const Vec3 p = ray.origin + ray.dir * best;
  int near_edges = 0;
  for (int a = 0; a < 3; ++a) near_edges += (p[a] < 0.015f || p[a] > 0.985f) ? 1 : 0;
  return near_edges > 1 ? -1 : wall;
}

// Proves gathering reads each wall of a closed box as the path tracer does
// within 0.5% (eps 1e-4), plus four standard errors of the path tracer's mean.
// The errors before the contacts, shares and reading elements through their
// children: ceiling -1.4%, walls -0.7..-0.8% (-1.5%, -1.1..-1.2% with the
// shares alone); then -0.7..-0.8% every wall until the lamp hanging 1e-3 under
// the ceiling cut out its footprint there; measured -0.2..+0.04%.
TEST(GatherPlain, ClosedBoxWallsMatchThePathTracer) {
  const auto t0 = std::chrono::steady_clock::now();
  constexpr int kSize = 48;
  const Scene scene = parse_or_die(unit_box_scene(kSize));
  const RadiositySolution sol = solve_or_die(scene, 1e-4, 6);
  const Gathered g = gather(scene, sol, gather_options(16));
  const Traced ref = path_trace(scene, 1024, 7);
  const PinholeCamera camera(scene.camera, kSize, kSize);
  double gs[6] = {}, ps[6] = {}, var[6] = {};
  int count[6] = {};
  for (int y = 0; y < kSize; ++y)
    for (int x = 0; x < kSize; ++x) {
      const int w = box_wall(camera, x, y);
      if (w < 0) continue;
      gs[w] += luminance(g.image.at(x, y));
      ps[w] += luminance(ref.image.at(x, y));
      const Rgb v = ref.variance.at(x, y);
      var[w] += double(v.r + v.g + v.b) / 9.0;
      ++count[w];
    }
  for (const int w : {0, 1, 2, 4, 5}) {
    ASSERT_GT(count[w], 50) << "wall " << w;
    const double ratio = gs[w] / ps[w];
    const double sigma = std::sqrt(var[w]) / ps[w];
    std::printf("closed box, wall %d (%d pixels): gather / path %.4f (path sigma %.4f)\n", w, count[w], ratio, sigma);
    EXPECT_NEAR(ratio, 1.0, 0.005 + 4 * sigma) << "wall " << w;
  }
  std::printf("closed box: %.2f s\n", seconds_since(t0));
}

}  // namespace
}  // namespace loom::render
