// Ray origins leaving a surface: moved off it along the normal of the side they
// leave from, far enough to clear float error at that position and scene size
// (scene_scale: the scene's bounding-box diagonal). Shared by every method so
// they agree on what "leaving a surface" means.
#pragma once

#include <algorithm>
#include <cmath>

#include "common/math.h"

namespace loom::render {

inline Vec3 offset_ray_origin(Vec3 p, Vec3 side_normal, float scene_scale) {
  const float magnitude = std::max({std::fabs(p.x), std::fabs(p.y), std::fabs(p.z)});
  const float eps = std::max(1e-5f * scene_scale, 3e-6f * magnitude);
  return p + side_normal * eps;
}

}  // namespace loom::render
