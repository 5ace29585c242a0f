// Analytic test scenes shared by the renderer's tests.
#pragma once

#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "common/math.h"
#include "common/stats.h"
#include "formats/pack.h"
#include "formats/scene.h"
#include "renderer/radiosity/radiosity.h"

namespace loom::render::test {

// Parses scene text that a test expects to be valid (a failure is reported, and
// the test's later checks fail on the empty scene).
inline Scene parse_or_die(const std::string& text) {
  auto scene = parse_scene(text, "test.json", ".");
  EXPECT_TRUE(scene.is_ok()) << scene.message();
  return scene.is_ok() ? std::move(scene).value() : Scene{};
}

// A closed unit cube, inward-facing, every wall with albedo a emitting Le; the
// camera (size x size pixels) sits inside. Every method must give Le / (1 - a).
inline std::string furnace_scene(float albedo, float emission, int size) {
  return fmt::format(R"({{
    "camera": {{"eye": [0.5, 0.5, 0.5], "look_at": [0.9, 0.6, 0.7], "fov_y_deg": 120, "width": {2}, "height": {2}}},
    "materials": {{"wall": {{"albedo": [{0}, {0}, {0}], "emission": [{1}, {1}, {1}]}}}},
    "objects": [
      {{"type": "quad", "material": "wall", "vertices": [[0,0,0],[0,0,1],[1,0,1],[1,0,0]]}},
      {{"type": "quad", "material": "wall", "vertices": [[0,1,0],[1,1,0],[1,1,1],[0,1,1]]}},
      {{"type": "quad", "material": "wall", "vertices": [[0,0,1],[0,1,1],[1,1,1],[1,0,1]]}},
      {{"type": "quad", "material": "wall", "vertices": [[0,0,0],[1,0,0],[1,1,0],[0,1,0]]}},
      {{"type": "quad", "material": "wall", "vertices": [[0,0,0],[0,1,0],[0,1,1],[0,0,1]]}},
      {{"type": "quad", "material": "wall", "vertices": [[1,0,0],[1,0,1],[1,1,1],[1,1,0]]}}
    ]}})", albedo, emission, size);
}

// Scene-text building blocks for quads.
inline std::string vec_json(Vec3 p) { return fmt::format("[{:.9g}, {:.9g}, {:.9g}]", p.x, p.y, p.z); }
inline std::string mat(const std::string& name) { return fmt::format(R"("material": "{}")", name); }
inline std::string tex(const std::string& name, int m, int n) {
  return fmt::format(R"("texture": "{}", "repeat": [{}, {}])", name, m, n);
}

// One quad: `what` is mat(name) or tex(name, m, n).
struct QuadSpec {
  std::string what;
  std::array<Vec3, 4> v;
};

// The quad (a, b, c, d) wound so that its front faces `toward` (a point on the
// front side); the scene format's normal is (v1 - v0) x (v3 - v0).
inline QuadSpec facing(const std::string& what, Vec3 a, Vec3 b, Vec3 c, Vec3 d, Vec3 toward) {
  const Vec3 n = cross(b - a, d - a);
  const Vec3 centre = (a + b + c + d) * 0.25f;
  if (dot(n, toward - centre) >= 0) return {what, {a, b, c, d}};
  return {what, {a, d, c, b}};
}

// Solves a scene a test expects to solve (a failure is reported, and the
// test's later checks fail on the empty solution).
inline RadiositySolution solve_or_die(const Scene& scene, const RadiosityOptions& options) {
  Stats stats;
  auto sol = solve_radiosity(scene, options, stats);
  EXPECT_TRUE(sol.is_ok()) << sol.message();
  return sol.is_ok() ? std::move(sol).value() : RadiositySolution{};
}

// The number of a solution's leaves with a non-finite or negative radiance or
// irradiance on either side, or no area.
inline int count_bad_leaves(const RadiositySolution& sol) {
  const auto ok = [](Rgb c) { return is_finite(c) && c.r >= 0 && c.g >= 0 && c.b >= 0; };
  int bad = 0;
  for (const RadiosityLeaf& l : sol.leaves())
    if (!ok(l.radiance_front) || !ok(l.radiance_back) || !ok(l.irradiance_front) || !ok(l.irradiance_back) ||
        !(l.area > 0))
      ++bad;
  return bad;
}

// The small test packs' bake options (3 levels, a few samples, quick), with
// `bins` per axis and `form_factor_rays`.
inline std::string test_bake_options(int bins, int form_factor_rays) {
  return fmt::format("--levels 3 --bins {} --samples 64 --max-replicas 16 --bounces 100 --microfacets 64 "
                     "--shadow-rays 16 --form-factor-rays {} --seed 1 --threads 2 -q ",
                     bins, form_factor_rays);
}

// Runs the loom-bake binary `bake` on `sample` into `out` with `options`
// (its output kept in OUT.log, returned in *log); the exit status, -1 when it
// did not exit normally.
inline int run_bake(const std::filesystem::path& bake, const std::filesystem::path& sample,
                    const std::filesystem::path& out, const std::string& options, std::string* log) {
  const std::filesystem::path log_path = out.string() + ".log";
  const std::string command = fmt::format("'{}' '{}' -o '{}' {} >'{}' 2>&1", bake.string(), sample.string(),
                                          out.string(), options, log_path.string());
  const int status = std::system(command.c_str());
  std::ifstream in(log_path);
  std::ostringstream text;
  text << in.rdbuf();
  *log = text.str();
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// A flat Lambertian tile, written into the test's temporary folder:
// micro-geometry one square at z = 0 of reflectance `albedo` and diffuse
// transmittance `transmittance`, every level's BRDF albedo / pi and BTDF
// transmittance / pi in every cell and bin pair, no holes, every self-shadow
// bit set, F_i 0. Its explicit form is a plain floor (or thin sheet), and every
// level and virtual ray tracing must shade it alike.
inline std::string write_flat_pack(const std::string& name, float albedo, int bins, int levels,
                                   float transmittance = 0.0f) {
  // One file per process: ctest may run this binary's tests side by side.
  std::string path = fmt::format("{}/{}_{}.btfpack", ::testing::TempDir(), name, ::getpid());
  PackHeader header;
  header.bins_per_axis = bins;
  header.levels = levels;
  header.micro_patch_count = header.triangle_count = 2;
  header.vertex_count = 4;
  header.material_count = 1;
  header.z_min = -1e-4f;
  header.z_max = 1e-4f;
  const size_t b = size_t(bins) * size_t(bins);
  std::vector<std::vector<float>> brdf(static_cast<size_t>(levels)), btdf(static_cast<size_t>(levels)),
      tau(static_cast<size_t>(levels));
  for (int l = 0; l < levels; ++l) {
    const size_t cells = size_t(1) << (2 * l);
    brdf[size_t(l)].assign(cells * b * b * 3, albedo / kPi);
    btdf[size_t(l)].assign(cells * b * b * 3, transmittance / kPi);
    tau[size_t(l)].assign(cells * b, 0.0f);
  }
  const std::vector<uint64_t> shadow(2 * ((2 * b + 63) / 64), ~uint64_t(0));
  const std::vector<float> fi(2 * 2 * b * 3, 0.0f);
  const std::vector<float> vertices{0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
  const std::vector<uint32_t> triangles{0, 1, 2, 0, 2, 3}, face_materials{0, 0};
  const std::vector<float> materials{albedo, albedo, albedo, transmittance, transmittance, transmittance};
  PackWriter writer(header);
  for (int l = 0; l < levels; ++l)
    for (Side side : {Side::kFront, Side::kBack}) {
      EXPECT_TRUE(writer.add(brdf_kind(side), l, std::span<const float>(brdf[size_t(l)])).is_ok());
      EXPECT_TRUE(writer.add(btdf_kind(side), l, std::span<const float>(btdf[size_t(l)])).is_ok());
      EXPECT_TRUE(writer.add(transparency_kind(side), l, std::span<const float>(tau[size_t(l)])).is_ok());
    }
  EXPECT_TRUE(writer.add(BlobKind::kShadowMaps, 0, std::span<const uint64_t>(shadow)).is_ok());
  EXPECT_TRUE(writer.add(BlobKind::kInterreflection, 0, std::span<const float>(fi)).is_ok());
  EXPECT_TRUE(writer.add(BlobKind::kVertices, 0, std::span<const float>(vertices)).is_ok());
  EXPECT_TRUE(writer.add(BlobKind::kTriangles, 0, std::span<const uint32_t>(triangles)).is_ok());
  EXPECT_TRUE(writer.add(BlobKind::kTriangleMaterials, 0, std::span<const uint32_t>(face_materials)).is_ok());
  EXPECT_TRUE(writer.add(BlobKind::kMaterials, 0, std::span<const float>(materials)).is_ok());
  const Status written = writer.write(path);
  EXPECT_TRUE(written.is_ok()) << written.message();
  return path;
}

// An OBJ of a (u, v) grid of `nu` x `nv` quads of two triangles, vertex
// (i, j) at point(i, j) with texture coordinates (i / nu, j / nv),
// each quad (i, j) (i+1, j) (i+1, j+1) (i, j+1) wound counter-clockwise in
// texture space (fronts along du x dv), as tools/samples/make_uv_mesh.py
// writes its shapes.
template <typename Point>
std::string grid_obj(int nu, int nv, Point&& point) {
  std::string obj;
  for (int j = 0; j <= nv; ++j)
    for (int i = 0; i <= nu; ++i) {
      const float u = float(i) / float(nu), v = float(j) / float(nv);
      const Vec3 p = point(i, j);
      obj += fmt::format("v {:.9g} {:.9g} {:.9g}\nvt {:.9g} {:.9g}\n", p.x, p.y, p.z, u, v);
    }
  const int row = nu + 1;
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      const int a = j * row + i + 1, b = a + 1, c = a + row + 1, d = a + row;
      obj += fmt::format("f {0}/{0} {1}/{1} {2}/{2}\nf {0}/{0} {2}/{2} {3}/{3}\n", a, b, c, d);
    }
  return obj;
}

// A cylinder of `around` x `up` quads (radius r, height h, about the y axis
// from y = 0), v up and u around from its seam at angle `seam` (radians in
// the x-z plane from +x toward +z), turning the way that makes the fronts
// face outward.
inline std::string cylinder_obj(int around, int up, float r, float h, float seam) {
  return grid_obj(around, up, [&](int i, int j) {
    const float a = seam - 2 * kPi * float(i) / float(around);
    return Vec3(r * std::cos(a), h * float(j) / float(up), r * std::sin(a));
  });
}

// A torus (centre radius `big`, tube radius `small`, about the y axis, its
// centre at height y0), u along the big circle, v around the tube, fronts outward.
inline std::string torus_obj(int around, int tube, float big, float small, float y0) {
  return grid_obj(around, tube, [&](int i, int j) {
    const float a = -2 * kPi * float(i) / float(around), b = 2 * kPi * float(j) / float(tube);
    const float ring = big + small * std::cos(b);
    return Vec3(ring * std::cos(a), y0 + small * std::sin(b), ring * std::sin(a));
  });
}

}  // namespace loom::render::test
