// The one map from a textured quad's texture space to the world
// (docs/design.md §2), world_from_tile, used by every method that places the
// sample: the explicit scene (its export and the path tracer), radiosity's
// tiles (z = 0) and final gathering's virtual ray tracing.
//
// A quad (v0, v1, v2, v3) with repeat (m, n) has tiles (i, j), 0 <= i < m,
// 0 <= j < n. The point (x, y, z) of tile (i, j)'s texture space is
//   P((i + x) / m, (j + y) / n) + z * s * N
// with P the quad's bilinear map (renderer/quad_map.h), N the unit normal
// (v1 - v0) x (v3 - v0) and s the quad's mean tile size
// sqrt(|v1 - v0| / m * |v3 - v0| / n): heights are in tile units along one
// normal. x and y may leave [0, 1): the map goes on over the neighbouring
// tiles (and beyond the quad, by the bilinear map's extension).
//
// On a parallelogram the map is affine. On any other planar quad it is not: a
// straight world ray is curved in texture space. Virtual ray tracing then maps
// the exact points where a ray enters and leaves the slab, and traces the
// straight texture-space segment between them (tile_from_world is exact for
// those points; between them the segment deviates from the curve by the
// quad's twist times the slab's depth over the tile's size, which the tests
// bound on a trapezoid).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "common/math.h"
#include "renderer/quad_map.h"

namespace loom::render {

// Inverts the bilinear map of `q` at a point on (or near) it by Gauss-Newton,
// starting from `start`; the result is clamped to [0, 1]^2.
inline Vec2 invert_bilinear(const std::array<Vec3, 4>& q, Vec3 p, Vec2 start) {
  float u = start.x, v = start.y;
  for (int it = 0; it < 8; ++it) {
    const Vec3 r = bilerp(q, u, v) - p;
    const Vec3 du = bilerp_du(q, v), dv = bilerp_dv(q, u);
    const float a = dot(du, du), b = dot(du, dv), c = dot(dv, dv);
    const float g0 = dot(du, r), g1 = dot(dv, r);
    const float det = a * c - b * b;
    if (!(std::fabs(det) > 0)) break;
    const float su = (c * g0 - b * g1) / det, sv = (a * g1 - b * g0) / det;
    u = std::clamp(u - su, 0.0f, 1.0f);
    v = std::clamp(v - sv, 0.0f, 1.0f);
    if (std::fabs(su) + std::fabs(sv) < 1e-6f) break;
  }
  return {u, v};
}

class TileMap {
 public:
  TileMap() = default;
  TileMap(const std::array<Vec3, 4>& quad, int repeat_m, int repeat_n)
      : quad_(quad),
        m_(float(repeat_m)),
        n_(float(repeat_n)),
        normal_(normalize(cross(quad[1] - quad[0], quad[3] - quad[0]))),
        tile_size_(std::sqrt(length(quad[1] - quad[0]) / float(repeat_m) * length(quad[3] - quad[0]) /
                             float(repeat_n))) {
    // A parallelogram's map is affine: its inverse is one matrix (rows of the
    // inverse of [v1 - v0, v3 - v0, N]), no iteration.
    const Vec3 du = quad[1] - quad[0], dv = quad[3] - quad[0];
    const float side = std::max(length(du), length(dv));
    if (length(quad[0] - quad[1] + quad[2] - quad[3]) <= 1e-6f * side) {
      const Vec3 yz = cross(dv, normal_), zx = cross(normal_, du);
      const float det = dot(du, yz);
      if (std::fabs(det) > 0) {
        affine_ = true;
        inv_u_ = yz / det;
        inv_v_ = zx / det;
      }
    }
  }

  const std::array<Vec3, 4>& quad() const { return quad_; }
  Vec3 normal() const { return normal_; }
  // World length of one unit of height (tile units).
  float tile_size() const { return tile_size_; }

  Vec3 world_from_tile(int i, int j, Vec3 t) const {
    return bilerp(quad_, (float(i) + t.x) / m_, (float(j) + t.y) / n_) + normal_ * (t.z * tile_size_);
  }
  // A tile's own size on the surface from its corners (tile_corners),
  // sqrt(|c1 - c0| |c3 - c0|): the scale a footprint is measured against (s on
  // uniform tiles).
  static float tile_size_of(const std::array<Vec3, 4>& corners) {
    return std::sqrt(length(corners[1] - corners[0]) * length(corners[3] - corners[0]));
  }
  // Tile (i, j)'s corners at z = 0: (0,0) (1,0) (1,1) (0,1).
  std::array<Vec3, 4> tile_corners(int i, int j) const {
    const float u0 = float(i) / m_, u1 = float(i + 1) / m_, v0 = float(j) / n_, v1 = float(j + 1) / n_;
    return {bilerp(quad_, u0, v0), bilerp(quad_, u1, v0), bilerp(quad_, u1, v1), bilerp(quad_, u0, v1)};
  }
  // The texture-space point of tile (i, j) at world point p (x and y relative to
  // the tile, clamped to the quad); exact for points of a planar quad's slab.
  Vec3 tile_from_world(int i, int j, Vec3 p) const {
    const float z = dot(p - quad_[0], normal_) / tile_size_;
    const Vec3 on_plane = p - normal_ * dot(p - quad_[0], normal_);
    Vec2 uv;
    if (affine_) {
      const Vec3 d = on_plane - quad_[0];
      uv = {std::clamp(dot(inv_u_, d), 0.0f, 1.0f), std::clamp(dot(inv_v_, d), 0.0f, 1.0f)};
    } else {
      uv = invert_bilinear(quad_, on_plane, {(float(i) + 0.5f) / m_, (float(j) + 0.5f) / n_});
    }
    return {uv.x * m_ - float(i), uv.y * n_ - float(j), z};
  }
  // The same without clamping to the quad where the map is affine (a
  // parallelogram): a point beyond the quad's edge maps beyond its tiles, so a
  // segment leaving the quad stays straight in texture space.
  Vec3 tile_from_world_unclamped(int i, int j, Vec3 p) const {
    if (!affine_) return tile_from_world(i, j, p);
    const float z = dot(p - quad_[0], normal_) / tile_size_;
    const Vec3 d = p - normal_ * dot(p - quad_[0], normal_) - quad_[0];
    return {dot(inv_u_, d) * m_ - float(i), dot(inv_v_, d) * n_ - float(j), z};
  }
  // How far (texture units) the line from texture point t of tile (i, j) runs
  // along the unit texture-space direction d before it leaves the quad's tiles
  // through a side: the explicit form's micro-geometry ends at the quad's edges.
  float distance_to_edge(int i, int j, Vec3 t, Vec3 d) const {
    float best = std::numeric_limits<float>::infinity();
    const float x = float(i) + t.x, y = float(j) + t.y;
    if (d.x > 0) best = std::min(best, (m_ - x) / d.x);
    if (d.x < 0) best = std::min(best, -x / d.x);
    if (d.y > 0) best = std::min(best, (n_ - y) / d.y);
    if (d.y < 0) best = std::min(best, -y / d.y);
    return std::max(best, 0.0f);
  }
  // A texture-space normal at (x, y) of tile (i, j) in the world (unit): normals
  // map by the cofactor matrix of the map's derivative there.
  Vec3 normal_to_world(int i, int j, Vec3 t, Vec3 n) const {
    const float u = (float(i) + t.x) / m_, v = (float(j) + t.y) / n_;
    const Vec3 dx = bilerp_du(quad_, v) / m_, dy = bilerp_dv(quad_, u) / n_, dz = normal_ * tile_size_;
    return normalize(cross(dy, dz) * n.x + cross(dz, dx) * n.y + cross(dx, dy) * n.z);
  }

 private:
  std::array<Vec3, 4> quad_{};
  float m_ = 1, n_ = 1;
  Vec3 normal_;
  float tile_size_ = 1;
  bool affine_ = false;  // a parallelogram: tile_from_world by inv_u_, inv_v_
  Vec3 inv_u_, inv_v_;
};

}  // namespace loom::render
