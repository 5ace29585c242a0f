// Textured meshes through every method (renderer/textured_mesh.h,
// docs/design.md §2.6): a flat mesh of two triangles renders as the textured
// quad it equals; a cylinder and a torus textured with brick and wicker,
// gathered, against the path tracer of their explicit form, region by region
// and across the cylinder's UV seam. Packs are baked once per run with small
// settings (skipped when loom-bake is not built).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "common/embree.h"
#include "formats/mesh_io.h"
#include "formats/scene.h"
#include "renderer/camera.h"
#include "tests/unit/cli_support.h"
#include "tests/unit/renderer/render_checks.h"
#include "tests/unit/renderer/test_scenes.h"

namespace loom::render {
namespace {

namespace fs = std::filesystem;
using namespace test::checks;  // NOLINT(google-build-using-namespace)

const fs::path kSamples = fs::path(LOOM_SOURCE_DIR) / "assets" / "samples";

// The packs (brick, wicker: 3 levels, 8 x 8 bins, as the pebbles' lit wall
// in gather_test: with 4 x 4 the lamp's light binned that coarsely brightens
// the brick's mortar on a curved wall by up to 5%, on quads and meshes alike)
// and the meshes.
struct MeshFixture {
  bool ok = false;
  std::string error;
  fs::path dir;
};

const MeshFixture& fixture() {
  static const MeshFixture f = [] {
    MeshFixture r;
    r.dir = fs::path(::testing::TempDir()) / fmt::format("loom_gather_mesh_{}", ::getpid());
    fs::create_directories(r.dir);
    for (const char* name : {"brick", "wicker"}) {
      std::string err;
      if (test::run_bake(loom::test::kBakeProgram, kSamples / (std::string(name) + ".obj"),
                         r.dir / (std::string(name) + ".btfpack"), test::test_bake_options(8, 16), &err) != 0) {
        r.error = err;
        return r;
      }
    }
    // The seam faces the camera (at +z): u = 0 at angle pi / 2; the same
    // cylinder with its seam at the back (half a turn: the same vertices, the
    // texture 8 whole tiles on, so the same surface in the world).
    loom::test::write_text(r.dir / "cylinder.obj", test::cylinder_obj(48, 8, 0.5f, 1.5f, 0.5f * kPi));
    loom::test::write_text(r.dir / "cylinder_back.obj", test::cylinder_obj(48, 8, 0.5f, 1.5f, 1.5f * kPi));
    loom::test::write_text(r.dir / "torus.obj", test::torus_obj(32, 16, 1.0f, 0.35f, 0.0f));
    loom::test::write_text(r.dir / "flat.obj",
                           "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
                           "f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n");
    r.ok = true;
    return r;
  }();
  return f;
}

#define REQUIRE_FIXTURE()                                                                         \
  do {                                                                                            \
    if (!fs::exists(loom::test::kBakeProgram)) GTEST_SKIP() << "loom-bake is not built";          \
    ASSERT_TRUE(fixture().ok) << fixture().error;                                                 \
  } while (0)

Scene load(const std::string& text) {
  auto s = parse_scene(text, (fixture().dir / "scene.json").string(), fixture().dir);
  EXPECT_TRUE(s) << s.message();
  return s ? std::move(s).value() : Scene{};
}

RadiositySolution solve(const Scene& scene) {
  RadiosityOptions o;
  o.eps = 1e-3;
  return test::solve_or_die(scene, o);
}

// The mean over the pixels of `mask` and its standard error: of a path-traced
// image from its pixel variances, of a gathered one from two seeds.
struct RegionMean {
  double mean = 0, sigma = 0;
  int pixels = 0;
};
RegionMean path_region(const Traced& t, const std::vector<uint8_t>& mask) {
  RegionMean r;
  double var = 0;
  for (size_t i = 0; i < mask.size(); ++i)
    if (mask[i]) {
      const Rgb c = t.image.pixels()[i], v = t.variance.pixels()[i];
      r.mean += double(c.r + c.g + c.b) / 3;
      var += double(v.r + v.g + v.b) / 9;
      ++r.pixels;
    }
  if (r.pixels == 0) return r;
  r.mean /= r.pixels;
  r.sigma = std::sqrt(var) / r.pixels;
  return r;
}
// The larger of two estimates of the gathered mean's error: from the two
// means (all of it, but one degree of freedom) and from the pixels'
// differences (many, but blind to errors pixels share through a leaf).
RegionMean gather_region(const Image& a, const Image& b, const std::vector<uint8_t>& mask) {
  RegionMean r;
  double ma = 0, mb = 0, squares = 0;
  for (size_t i = 0; i < mask.size(); ++i)
    if (mask[i]) {
      const Rgb ca = a.pixels()[i], cb = b.pixels()[i];
      const double la = double(ca.r + ca.g + ca.b) / 3, lb = double(cb.r + cb.g + cb.b) / 3;
      ma += la;
      mb += lb;
      squares += (la - lb) * (la - lb);
      ++r.pixels;
    }
  if (r.pixels == 0) return r;
  ma /= r.pixels;
  mb /= r.pixels;
  r.mean = 0.5 * (ma + mb);
  // The mean of two: |a - b| / sqrt(2) / sqrt(2); per pixel the variance
  // (a - b)^2 / 2, of the mean of n means of two, sum (a - b)^2 / (4 n^2).
  r.sigma = std::max(std::fabs(ma - mb) / 2, std::sqrt(squares) / (2.0 * r.pixels));
  return r;
}

// Which pixels' centre rays meet the mesh `file` (its own triangles, in an
// Embree scene of them alone) first among `scene`'s objects, and where.
struct MeshPixels {
  std::vector<uint8_t> mask;
  std::vector<Vec3> point;
};
MeshPixels mesh_pixels(const Scene& scene, const fs::path& file, int width, int height) {
  MeshPixels out;
  out.mask.assign(size_t(width) * size_t(height), 0);
  out.point.resize(out.mask.size());
  auto mesh = load_mesh(file);
  EXPECT_TRUE(mesh) << mesh.message();
  auto device = RayDevice::create();
  if (!mesh || !device) return out;
  RayScene rays(*device);
  EXPECT_TRUE(rays.add_triangles(mesh->positions, mesh->indices));
  EXPECT_TRUE(rays.commit());
  const PinholeCamera camera(scene.camera, width, height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const Ray ray = camera.ray(float(x) + 0.5f, float(y) + 0.5f);
      const Hit h = rays.intersect(ray);
      if (!h.valid()) continue;
      out.mask[size_t(y) * size_t(width) + size_t(x)] = 1;
      out.point[size_t(y) * size_t(width) + size_t(x)] = ray.origin + ray.dir * h.t;
    }
  return out;
}

std::string room(const std::string& camera, const std::string& texture, const std::string& object, float floor_y) {
  return fmt::format(R"({{
    "camera": {0},
    "materials": {{"floor": {{"albedo": [0.5, 0.5, 0.5]}}, "wall": {{"albedo": [0.6, 0.6, 0.6]}},
                   "lamp": {{"albedo": [0, 0, 0], "emission": [12, 12, 12]}}}},
    "textures": {{"t": {{"pack": "{1}"}}}},
    "objects": [{2},
      {{"type": "quad", "material": "floor", "vertices": [[-2, {4}, -2], [-2, {4}, 2], [2, {4}, 2], [2, {4}, -2]]}},
      {{"type": "quad", "material": "wall", "vertices": [[-2, {4}, -1.5], [2, {4}, -1.5], [2, 3, -1.5], [-2, 3, -1.5]]}},
      {{"type": "quad", "material": "lamp", "vertices": [[0.6, 2.5, 0.2], [1.2, 2.5, 0.2], [1.2, 2.5, 0.8], [0.6, 2.5, 0.8]]}}
    ]}})",
                     camera, (fixture().dir / (texture + ".btfpack")).string(), object, "unused", floor_y);
}

// Proves gathering a textured cylinder and torus reads them as the path
// tracer reads their explicit form: in each quarter of the image, the mean of
// the mesh's pixels within 2% plus four standard errors (path tracer's from
// its pixel variances, gathering's from two seeds), and along the cylinder's
// UV seam (facing the camera) no step: its pixels (6 columns across it) as
// bright as the same pixels of the same cylinder with its seam at the back,
// within 1% plus four standard errors. Before virtual ray tracing went on
// past every slab it crossed, the wicker cylinder read 9% dark (its rays
// through holes traced the near wall twice). And the outline (2 pixels
// outside the base mesh's silhouette, where the micro-geometry stands out of
// it) within 2% plus four standard errors: measured -0.5% / -1.0% / +0.4% /
// +1.2% since rays enter the slab at its top (Gatherer::tops_). On a 48 x 16
// torus, when they entered it only where they met the base mesh: outlines
// -0.5% / -2.5% / +0.3% / -3.0%, the wicker torus's quarters -3.3%, -0.2%,
// -2.4%, +0.2% (with the slab tops -1.4%, -0.2%, +1.3%, +1.0%). The
// cylinders' quarters: brick +1.5%, +0.6%, -0.7%, +0.4% (+4.2% in the first
// before F_i fell to 0 at the horizon); wicker -2.1%, +2.2%, -3.5%, +1.2%
// (-3.7%, +1.1%, -3.3%, +0.3% before that and the low lamp's cells,
// docs/design.md §6.3): its left quarters, away from the lamp, are lit mostly
// by the floor and wall, whose light onto a holed texture reads about
// 5% low (docs/design.md §10; with them black the lamp's light alone reads
// -1.4%, +2.2%, -2.7%, +2.1%), so the wicker is held to 4% plus four standard
// errors, not 2%.
TEST(GatherMesh, CylinderAndTorusMatchTheExplicitPathTracer) {
  REQUIRE_FIXTURE();
  constexpr int kW = 96, kH = 72;
  const std::string cylinder_camera =
      R"({"eye": [0.3, 1.4, 2.6], "look_at": [0, 0.6, 0], "up": [0, 1, 0], "fov_y_deg": 40, "width": 96, "height": 72})";
  const std::string torus_camera =
      R"({"eye": [0, 2.2, 2.8], "look_at": [0, 0.3, 0], "up": [0, 1, 0], "fov_y_deg": 40, "width": 96, "height": 72})";
  struct Case {
    const char* texture;
    bool cylinder;
  };
  for (const Case c : {Case{"brick", true}, Case{"wicker", true}, Case{"brick", false}, Case{"wicker", false}}) {
    const std::string name = fmt::format("{} {}", c.texture, c.cylinder ? "cylinder" : "torus");
    SCOPED_TRACE(name);
    const std::string object =
        c.cylinder ? R"({"type": "mesh", "file": "cylinder.obj", "texture": "t", "repeat": [16, 8]})"
                   : R"({"type": "mesh", "file": "torus.obj", "texture": "t", "repeat": [24, 8]})";
    // The floor a little below either (a mesh standing on it would meet it at
    // a hinge, whose bias is the radiosity's, not the texture's: -5 to -7% in
    // the cylinder's lower quarters when it stood on the floor).
    const float floor_y = c.cylinder ? -0.3f : -0.5f;
    const Scene scene = load(room(c.cylinder ? cylinder_camera : torus_camera, c.texture, object, floor_y));
    const RadiositySolution sol = solve(scene);
    const auto gathered = gather_two_seeds(scene, sol, gather_options(16), 1);
    const Image g[2] = {gathered[0].image, gathered[1].image};
    const Traced ref = path_trace(scene, 512, 3);
    const MeshPixels pixels = mesh_pixels(scene, fixture().dir / (c.cylinder ? "cylinder.obj" : "torus.obj"), kW, kH);
    std::string table;
    double worst = 0;
    for (int q = 0; q < 4; ++q) {
      std::vector<uint8_t> mask(pixels.mask.size(), 0);
      for (int y = 0; y < kH; ++y)
        for (int x = 0; x < kW; ++x) {
          const size_t i = size_t(y) * kW + size_t(x);
          // Inside the silhouette by a pixel (there the explicit form's bumps
          // stand out of the base mesh that gathering's rays meet first).
          const bool inside = x > 0 && y > 0 && x + 1 < kW && y + 1 < kH && pixels.mask[i - 1] && pixels.mask[i + 1] &&
                              pixels.mask[i - kW] && pixels.mask[i + kW];
          mask[i] = inside && (x < kW / 2) == (q % 2 == 0) && (y < kH / 2) == (q < 2);
        }
      const RegionMean p = path_region(ref, mask), m = gather_region(g[0], g[1], mask);
      if (p.pixels < 100) continue;
      const double ratio = m.mean / p.mean;
      const double sigma = std::hypot(p.sigma / p.mean, m.sigma / p.mean);
      table += fmt::format(" {:+.1f}% ({} px, sigma {:.1f}%)", 100 * (ratio - 1), p.pixels, 100 * sigma);
      worst = std::max(worst, std::fabs(ratio - 1));
      EXPECT_NEAR(ratio, 1.0, (std::string(c.texture) == "brick" ? 0.02 : 0.04) + 4 * sigma) << "quarter " << q;
    }
    {
      // The outline: pixels just outside the base mesh's silhouette (its
      // neighbours within 2 pixels), where the explicit form's micro-geometry
      // stands out of it; the floor and wall behind fill the rest.
      std::vector<uint8_t> outline(pixels.mask.size(), 0);
      for (int y = 2; y + 2 < kH; ++y)
        for (int x = 2; x + 2 < kW; ++x) {
          const size_t i = size_t(y) * kW + size_t(x);
          if (pixels.mask[i]) continue;
          for (int dy = -2; dy <= 2; ++dy)
            for (int dx = -2; dx <= 2; ++dx)
              if (pixels.mask[size_t(y + dy) * kW + size_t(x + dx)]) outline[i] = 1;
        }
      const RegionMean p = path_region(ref, outline), m = gather_region(g[0], g[1], outline);
      const double ratio = m.mean / p.mean;
      const double sigma = std::hypot(p.sigma / p.mean, m.sigma / p.mean);
      table += fmt::format("; outline {:+.1f}% ({} px, sigma {:.1f}%)", 100 * (ratio - 1), p.pixels, 100 * sigma);
      EXPECT_NEAR(ratio, 1.0, 0.02 + 4 * sigma) << "outline";
    }
    if (c.cylinder) {
      // The seam, at u = 0 facing the camera (the point (0, y, 0.5)): its
      // pixels (3 columns either side of where the hits' x crosses 0) against
      // the same pixels of the cylinder whose seam is at the back.
      std::vector<uint8_t> seam_mask(pixels.mask.size(), 0);
      int rows = 0;
      for (int y = 0; y < kH; ++y)
        for (int x = 3; x + 4 < kW; ++x) {
          const size_t i = size_t(y) * kW + size_t(x);
          if (!(pixels.mask[i] && pixels.mask[i + 1] && pixels.point[i].z > 0 && pixels.point[i].x < 0 &&
                pixels.point[i + 1].x >= 0))
            continue;
          ++rows;
          for (int k = -2; k <= 3; ++k) seam_mask[i + size_t(k)] = 1;
        }
      const std::string back_object =
          R"({"type": "mesh", "file": "cylinder_back.obj", "texture": "t", "repeat": [16, 8]})";
      const Scene back = load(room(cylinder_camera, c.texture, back_object, floor_y));
      const RadiositySolution back_sol = solve(back);
      const auto back_gathered = gather_two_seeds(back, back_sol, gather_options(16), 11);
      const Image b[2] = {back_gathered[0].image, back_gathered[1].image};
      const RegionMean front_seam = gather_region(g[0], g[1], seam_mask), back_seam = gather_region(b[0], b[1], seam_mask);
      const double step = front_seam.mean / back_seam.mean - 1;
      const double sigma = std::hypot(front_seam.sigma, back_seam.sigma) / back_seam.mean;
      table += fmt::format("; seam ({} rows) against no seam {:+.1f}% (sigma {:.1f}%)", rows, 100 * step, 100 * sigma);
      EXPECT_GT(rows, 20);
      EXPECT_LT(std::fabs(step), 0.01 + 4 * sigma);
    }
    std::printf("%s, gather / path - 1 by quarter:%s\n", name.c_str(), table.c_str());
  }
}

// Proves a flat mesh of two triangles with the quad's texture coordinates
// renders as the textured quad it equals, by every method: the image means
// within four standard errors (path: the same explicit surface, so noise
// alone; gathering: also within 1%, the two solutions' patches differing;
// radiosity's direct view within 2%, its leaves differing). A lit wall of
// wicker (holes) and of brick, repeat 4 (virtual ray tracing) and 32 (the
// pyramid's levels).
TEST(GatherMesh, FlatMeshRendersAsTheTexturedQuad) {
  REQUIRE_FIXTURE();
  for (const char* texture : {"wicker", "brick"})
    for (const int repeat : {4, 32}) {
      SCOPED_TRACE(fmt::format("{}, repeat {}", texture, repeat));
      const auto wall = [&](const std::string& object) {
        return load(fmt::format(R"({{
          "camera": {{"eye": [0, -0.2, 1.2], "look_at": [0, 0, 0], "up": [0, 1, 0], "fov_y_deg": 50, "width": 48, "height": 36}},
          "materials": {{"lamp": {{"albedo": [0, 0, 0], "emission": [20, 20, 20]}}}},
          "textures": {{"t": {{"pack": "{}"}}}},
          "objects": [{}, {{"type": "quad", "material": "lamp", "vertices": [[0.15, 1.5, 1.3], [0.15, 1.2, 1.6], [-0.15, 1.2, 1.6], [-0.15, 1.5, 1.3]]}}]}})",
                                (fixture().dir / (std::string(texture) + ".btfpack")).string(), object));
      };
      const Scene quad = wall(fmt::format(
          R"({{"type": "quad", "texture": "t", "repeat": [{0}, {0}], "vertices": [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]}})",
          repeat));
      const Scene mesh =
          wall(fmt::format(R"({{"type": "mesh", "file": "flat.obj", "texture": "t", "repeat": [{0}, {0}]}})", repeat));
      // Path: the same explicit surface, two seeds' worth of noise.
      const Traced pq = path_trace(quad, 256, 5), pm = path_trace(mesh, 256, 6);
      const std::vector<uint8_t> all(pq.image.pixels().size(), 1);
      const RegionMean a = path_region(pq, all), b = path_region(pm, all);
      EXPECT_NEAR(b.mean / a.mean, 1.0, 4 * std::hypot(a.sigma, b.sigma) / a.mean);
      // Gathering and radiosity.
      const RadiositySolution sq = solve(quad), sm = solve(mesh);
      const auto gq = gather_two_seeds(quad, sq, gather_options(16), 1);
      const auto gm = gather_two_seeds(mesh, sm, gather_options(16), 1);
      const RegionMean q = gather_region(gq[0].image, gq[1].image, all);
      const RegionMean m = gather_region(gm[0].image, gm[1].image, all);
      EXPECT_NEAR(m.mean / q.mean, 1.0, 0.01 + 4 * std::hypot(q.sigma, m.sigma) / q.mean);
      auto rq = render_radiosity_preview(sq, quad.camera, 48, 36), rm = render_radiosity_preview(sm, mesh.camera, 48, 36);
      ASSERT_TRUE(rq && rm);
      const double vq = image_mean(*rq), vm = image_mean(*rm);
      EXPECT_NEAR(vm / vq, 1.0, 0.02);
      std::printf("flat %s mesh / quad at repeat %d: path %.4f (sigma %.4f), gather %.4f, radiosity view %.4f\n",
                  texture, repeat, b.mean / a.mean, std::hypot(a.sigma, b.sigma) / a.mean, m.mean / q.mean,
                  vm / vq);
    }
}

// Proves a textured object's "self_shadow": false and "interreflection": false
// act on that object alone, as the command line's switches act on all: two
// wicker panels side by side lit from 25 degrees above their plane (where
// self-shadowing shows), the left one switched off; the left panel's
// pixels are those of the render with the option off for every object, bit
// for bit, and the right panel's those of the default render (the effects
// draw their random numbers from streams of their own, so nothing else moves).
TEST(GatherMesh, AnObjectsEffectSwitchesActOnItAlone) {
  REQUIRE_FIXTURE();
  const auto scene = [&](const std::string& left_switches) {
    return load(fmt::format(R"({{
      "camera": {{"eye": [0, 0, 1.6], "look_at": [0, 0, 0], "up": [0, 1, 0], "fov_y_deg": 50, "width": 64, "height": 32}},
      "materials": {{"lamp": {{"albedo": [0, 0, 0], "emission": [20, 20, 20]}}}},
      "textures": {{"t": {{"pack": "{}"}}}},
      "objects": [
        {{"type": "quad", "texture": "t", "repeat": [2, 2], {}"vertices": [[-1.2, -0.6, 0], [-0.05, -0.6, 0], [-0.05, 0.6, 0], [-1.2, 0.6, 0]]}},
        {{"type": "quad", "texture": "t", "repeat": [2, 2], "vertices": [[0.05, -0.6, 0], [1.2, -0.6, 0], [1.2, 0.6, 0], [0.05, 0.6, 0]]}},
        {{"type": "quad", "material": "lamp", "vertices": [[-0.15, 1.747, 0.986], [-0.15, 1.873, 0.714], [0.15, 1.873, 0.714], [0.15, 1.747, 0.986]]}}]}})",
                            (fixture().dir / "wicker.btfpack").string(), left_switches));
  };
  const Scene plain = scene("");
  const RadiositySolution sol = solve(plain);
  for (const bool shadow : {true, false}) {
    SCOPED_TRACE(shadow ? "self_shadow" : "interreflection");
    const Scene switched = scene(shadow ? R"("self_shadow": false, )" : R"("interreflection": false, )");
    const RadiositySolution switched_sol = solve(switched);
    GatherOptions o = gather_options(4), off = gather_options(4);
    (shadow ? off.self_shadow : off.interreflection) = false;
    const Image mixed = gather(switched, switched_sol, o).image;
    const Image all_on = gather(plain, sol, o).image, all_off = gather(plain, sol, off).image;
    int left_same = 0, right_same = 0, left = 0, right = 0, differ = 0;
    for (int y = 4; y < 28; ++y)
      for (int x = 0; x < 64; ++x) {
        if (x > 26 && x < 37) continue;  // the gap and the panels' inner edges
        const Rgb m = mixed.at(x, y), a = all_on.at(x, y), b = all_off.at(x, y);
        const bool is_left = x <= 26;
        (is_left ? left : right) += 1;
        if (is_left && m.r == b.r && m.g == b.g && m.b == b.b) ++left_same;
        if (!is_left && m.r == a.r && m.g == a.g && m.b == a.b) ++right_same;
        if (is_left && !(a.r == b.r && a.g == b.g && a.b == b.b)) ++differ;
      }
    EXPECT_EQ(left_same, left);
    EXPECT_EQ(right_same, right);
    // The switch does change the left panel (measured: self-shadowing 54 of
    // its 648 pixels, those whose lamp rays the strands block; F_i 412).
    std::printf("%s off: %d of %d left-panel pixels change\n", shadow ? "self_shadow" : "interreflection", differ, left);
    EXPECT_GT(differ, 20);
  }
}

}  // namespace
}  // namespace loom::render
