// What the radiosity solver and the final gathering share but nobody else
// needs: the packs as the solver reads them (raw table pointers, checked once at
// open) and small helpers on the solution's nodes.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <optional>
#include <vector>

#include "common/bins.h"
#include "formats/pack.h"
#include "renderer/quad_map.h"
#include "renderer/radiosity.h"

namespace loom::render {

// One scene texture as the solver reads it: the mapped pack and raw pointers to
// its per-level tables (checked once, at open).
struct RadiosityTexture {
  RadiosityTexture(PackReader p, int n) : pack(std::move(p)), bins(n) {}
  PackReader pack;
  HemisphereBins bins;
  int levels = 0;
  int count = 0;                                   // bins per hemisphere
  std::array<std::vector<const float*>, 2> brdf;   // [incident side][level]
  std::array<std::vector<const float*>, 2> btdf;
  std::array<std::vector<const float*>, 2> transparency;
  std::vector<float> proj;                         // projected solid angle per bin
  uint64_t table_bytes = 0;                        // BRDF + BTDF + transparency bytes of every level

  // Cell of level `level` holding (u, v) of the tile.
  size_t cell(int level, float u, float v) const {
    const int cells = 1 << level;
    const int cu = std::clamp(int(u * float(cells)), 0, cells - 1);
    const int cv = std::clamp(int(v * float(cells)), 0, cells - 1);
    return size_t(cv) * size_t(cells) + size_t(cu);
  }
  // Fraction of light arriving from `toward_light_local` (tile frame; its z sign
  // picks the side) that crosses the finest cell at (u, v) untouched.
  float transparency_at(float u, float v, Vec3 toward_light_local) const {
    Side side;
    const int bin = bins.bin_of(toward_light_local, &side);
    const int level = levels - 1;
    return transparency[size_t(side)][size_t(level)][cell(level, u, v) * size_t(count) + size_t(bin)];
  }
};

struct RadiosityTextures {
  // Per scene texture; empty where unused. Textures naming the same pack file
  // share one mapping.
  std::vector<std::shared_ptr<const RadiosityTexture>> list;
  size_t pack_files = 0;  // distinct packs mapped
  uint64_t mapped_bytes = 0;
  uint64_t table_bytes = 0;
};

using RadiosityNode = RadiositySolution::Node;

// A mesh triangle (p0, p1, p2) is the degenerate bilinear patch (p0, p1, p2, p2):
// P(u, v) = p0 + u (1 - v) e1 + v e2, which covers the triangle once, with area
// density |e1 x e2| (1 - v). Its quadtree cells are trapezoids (triangles in the
// row at v = 1), planar and convex, so quad_area of their corners is exact.
// Fraction of a triangle patch's area in the band [va, vb] (of the whole v range).
inline float triangle_band_fraction(float va, float vb) {
  const float a = 1 - va, b = 1 - vb;
  return a * a - b * b;
}

// Where, and with what share of the node's area, a node's quadrant q ((u, v)
// order as the children) sits: quadrant centres and 1/4 each on a quad root; on a
// triangle root the area centroid of the trapezoid in v, and its true area share.
struct Quadrant {
  float u, v, weight;
};
inline Quadrant quadrant_of(const RadiosityNode& n, int q) {
  const float h = 0.5f * n.size;
  const float u = n.u0 + (float(q & 1) + 0.5f) * h;
  if (!n.triangle) return {u, n.v0 + (float(q >> 1) + 0.5f) * h, 0.25f};
  const float va = n.v0 + float(q >> 1) * h, vb = va + h;
  const float a = 1 - va, b = 1 - vb;
  const float band = a * a - b * b;  // > 0 for h > 0
  const float v = 1 - (2.0f / 3.0f) * (a * a * a - b * b * b) / band;
  const float whole = triangle_band_fraction(n.v0, n.v0 + n.size);
  return {u, std::clamp(v, va, vb), 0.5f * band / whole};
}

// The area centroid of node `n` (its quadrants' centres weighted by their area
// shares), `nodes` the solution's nodes (for its root's corners).
inline Vec3 node_centroid(const std::vector<RadiosityNode>& nodes, const RadiosityNode& n) {
  Vec3 c;
  for (int q = 0; q < 4; ++q) {
    const Quadrant qd = quadrant_of(n, q);
    c += bilerp(nodes[n.root].corners, qd.u, qd.v) * qd.weight;
  }
  return c;
}

// A uniform point (by area) of node `n` in its root's (u, v), from two uniforms.
inline Vec2 uniform_uv(const RadiosityNode& n, float r1, float r2) {
  const float u = n.u0 + r1 * n.size;
  if (!n.triangle) return {u, n.v0 + r2 * n.size};
  const float a = 1 - n.v0, b = 1 - (n.v0 + n.size);
  const float w = std::sqrt(b * b + r2 * (a * a - b * b));
  return {u, std::clamp(1 - w, n.v0, n.v0 + n.size)};
}


// A direction in a node's tile frame (x along the tangent, z along the normal).
inline Vec3 to_local(const RadiosityNode& n, Vec3 d) {
  const Vec3 bitangent = cross(n.normal, n.tangent);
  return {dot(d, n.tangent), dot(d, bitangent), dot(d, n.normal)};
}

// Surfaces a visibility ray may meet (textured patches, skipped patches) before
// it stops looking further (RadiositySolution::transmission).
inline constexpr int kMaxPassThrough = 64;

template <typename Skip>
float RadiositySolution::transmission(Vec3 from, Vec3 to, const Skip& skip, bool any_skip, bool& crossed,
                                      uint64_t& queries) const {
  Ray ray;
  ray.origin = from;
  ray.dir = to - from;
  ray.tmin = 0;
  ray.tmax = 1.0f;
  const bool textured = textures_ && !textures_->list.empty();
  if (!textured && !any_skip) {
    ++queries;
    return patch_rays_->occluded(ray) ? 0.0f : 1.0f;
  }
  const float step = 1e-5f * scale_ / std::max(length(ray.dir), 1e-30f);
  float t = 1.0f;
  for (int k = 0; k < kMaxPassThrough; ++k) {
    ++queries;
    const Hit hit = patch_rays_->intersect(ray);
    if (!hit.valid()) return t;
    const uint32_t root = prim_patch_[hit.prim_id];
    if (!skip(root)) {
      if (nodes_[root].texture < 0) return 0.0f;
      crossed = true;
      t *= transparency_at(root, hit_uv(hit, ray), ray.dir);
      if (!(t > 1e-6f)) return 0.0f;
    }
    ray.tmin = hit.t + step + 1e-6f * hit.t;
    if (ray.tmin >= ray.tmax) return t;
  }
  return t;
}

}  // namespace loom::render
