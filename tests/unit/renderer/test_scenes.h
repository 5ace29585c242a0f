// Analytic test scenes shared by the renderer's tests.
#pragma once

#include <string>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "formats/scene.h"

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

}  // namespace loom::render::test
