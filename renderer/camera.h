// The pinhole camera of a scene. Image row 0 is the top; pixel (x, y) covers
// [x, x+1) x [y, y+1) in raster space, and a pixel's value is the mean radiance
// over that square (box filter), so images compare pixel for pixel with other
// renderers using the same convention.
#pragma once

#include <cmath>

#include "common/embree.h"
#include "common/math.h"
#include "formats/scene.h"

namespace loom::render {

class PinholeCamera {
 public:
  explicit PinholeCamera(const SceneCamera& c, int width, int height)
      : eye_(c.eye), width_(width), height_(height) {
    forward_ = normalize(c.look_at - c.eye);
    // Right-handed: looking down +z with +y up, +x is on the left of the image.
    right_ = normalize(cross(forward_, c.up));
    up_ = cross(right_, forward_);
    const float tan_half = std::tan(0.5f * c.fov_y_deg * kPi / 180.0f);
    half_h_ = tan_half;
    half_w_ = tan_half * static_cast<float>(width) / static_cast<float>(height);
  }

  // Primary ray through raster position (px, py) in [0,width) x [0,height).
  Ray ray(float px, float py) const {
    const float sx = (2.0f * px / static_cast<float>(width_) - 1.0f) * half_w_;
    const float sy = (1.0f - 2.0f * py / static_cast<float>(height_)) * half_h_;
    Ray r;
    r.origin = eye_;
    r.dir = normalize(forward_ + right_ * sx + up_ * sy);
    return r;
  }

  int width() const { return width_; }
  int height() const { return height_; }

 private:
  Vec3 eye_, forward_, right_, up_;
  float half_w_ = 1, half_h_ = 1;
  int width_, height_;
};

}  // namespace loom::render
