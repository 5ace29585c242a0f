// Equal-area hemisphere bins (docs/design.md §3): the one direction parameterization of
// every baker table, radiosity hemisphere and shadow map.
//
// An N x N grid on the unit square is mapped to the hemisphere by the Shirley–Chiu
// concentric map to the disk, then z = 1 - r^2 with x,y scaled by sqrt(2 - r^2)
// (equal area). Every bin has solid angle 2*pi/N^2. The front hemisphere (+z) and
// the back (-z) use mirrored grids: a direction (x,y,-z) falls in the back bin with
// the same index as (x,y,z) in the front. Sphere bin index = side * N^2 + bin, side
// 0 front, 1 back. Bin index within a hemisphere = row * N + column, where column
// runs along the square's first coordinate. Directions point away from the
// surface (pbrt's convention).
#pragma once

#include <cstdint>
#include <vector>

#include "common/math.h"

namespace loom {

enum class Side : uint8_t { kFront = 0, kBack = 1 };

inline constexpr int kMinBinsPerAxis = 1;
inline constexpr int kMaxBinsPerAxis = 64;

class HemisphereBins {
 public:
  // n: bins per axis of the square, in [kMinBinsPerAxis, kMaxBinsPerAxis].
  explicit HemisphereBins(int n);

  int n() const { return n_; }
  int count() const { return n_ * n_; }         // bins per hemisphere
  int sphere_count() const { return 2 * n_ * n_; }

  // Solid angle of every bin, 2*pi/N^2 steradians.
  double solid_angle() const;
  // Exact integral of |cos theta| over bin b (same for front and back).
  double proj_solid_angle(int bin) const { return proj_solid_angle_[bin]; }
  const std::vector<double>& proj_solid_angles() const { return proj_solid_angle_; }

  // Bin of a direction in its hemisphere (z >= 0 front, z < 0 back); `side` out.
  int bin_of(Vec3 dir_local, Side* side = nullptr) const;
  int sphere_bin_of(Vec3 dir_local) const;
  // The four sphere bins whose centres surround the direction's point of the
  // square, on its side, with bilinear weights in the square's coordinates: a
  // table of values at bin centres read between them, for a quantity that
  // vanishes at the horizon (F_i: light grazing a periodic tiling reaches
  // none of it below its tops). Between the outermost centres and the
  // square's edges (the horizon) the weights fall linearly to 0 there, so
  // they sum to 1 inside the outermost centres and less beyond them; never
  // negative, never extrapolated.
  struct Bilinear {
    int bins[4];
    float weights[4];
  };
  Bilinear sphere_bilinear(Vec3 dir_local) const;
  // Direction of a point (u,v) in [0,1)^2 inside bin `bin` on `side` (u,v = 0.5: its centre).
  Vec3 direction(int bin, Side side, float u = 0.5f, float v = 0.5f) const;
  Vec3 sphere_direction(int sphere_bin, float u = 0.5f, float v = 0.5f) const;

  // The equal-area map of the square [0,1)^2 to the front hemisphere and back.
  static Vec3 square_to_hemisphere(float s, float t);
  static Vec2 hemisphere_to_square(Vec3 dir);  // uses |z|

 private:
  int n_;
  std::vector<double> proj_solid_angle_;
};

}  // namespace loom
