// Analytic test scenes shared by the renderer's tests.
#pragma once

#include <array>
#include <string>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "common/math.h"
#include "formats/scene.h"
#include "renderer/radiosity.h"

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

}  // namespace loom::render::test
