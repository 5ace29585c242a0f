// Step 1 of hierarchical radiosity (paper §3; docs/design.md §6), the patch
// hierarchy: every initial patch is the root of a quadtree of sub-patches,
// split at the bilinear midpoints of its root's (u, v), so that a textured
// tile's sub-patch at depth d is exactly cell (floor(u 2^d), floor(v 2^d)) of
// pyramid level d. A node knows its square of the root's (u, v), its corners,
// its frame (normal, and the tile frame's x as tangent) and its radiometry;
// its radiance values live beside the nodes (Node::offset).
//
// A mesh triangle (p0, p1, p2) is the degenerate bilinear patch (p0, p1, p2, p2):
// P(u, v) = p0 + u (1 - v) e1 + v e2, which covers the triangle once, with area
// density |e1 x e2| (1 - v). Its quadtree cells are trapezoids (triangles in the
// row at v = 1), planar and convex, so quad_area of their corners is exact.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "common/math.h"
#include "renderer/quad_map.h"

namespace loom::render {

// A patch or sub-patch. Nodes 0..patch_count-1 are the initial patches; a
// node's four children are consecutive, in (u, v) order (0,0) (1,0) (0,1) (1,1).
struct RadiosityNode {
  std::array<Vec3, 4> corners{};
  Vec3 normal;    // unit front normal at the centre
  Vec3 tangent;   // unit, along the root's v0->v1 at the centre: the tile frame's x
  float area = 0;
  bool triangle = false;  // root is a mesh triangle (corners p0, p1, p2, p2)
  int16_t texture = -1;   // index of the scene texture, or -1 for a plain patch
  uint16_t bins = 1;      // radiance values per side: 1 plain, N^2 textured
  uint32_t root = 0;
  int depth = 0;
  float u0 = 0, v0 = 0, size = 1;
  int32_t first_child = -1;  // four consecutive nodes, (u, v) order: (0,0) (1,0) (0,1) (1,1)
  uint64_t offset = 0;       // first of its 2 * bins radiance values (side-major)
  Rgb albedo;                // plain patches: Lambertian reflectance, both sides
  Rgb transmittance;         // plain patches: diffuse transmittance to the other side
  Rgb emitted_exitance;      // pi * Le, front side only
  std::array<Rgb, 2> exitance;    // B = sum over exit bins of L * projected solid angle, front [0], back [1]
  std::array<Rgb, 2> irradiance;  // total arriving (gathered + pushed from ancestors), per side
};

// Area of a planar quad (two triangles over the diagonal v0-v2).
float quad_area(const std::array<Vec3, 4>& q);

// Sets a node's corners, area, normal and tangent from its (u0, v0, size) on a
// root with corners `root_corners`.
void init_node_geometry(RadiosityNode& n, const std::array<Vec3, 4>& root_corners);

// Child (i, j) of `parent` (i along u, j along v), geometry set, no children.
RadiosityNode child_node(const RadiosityNode& parent, int i, int j, const std::array<Vec3, 4>& root_corners);

// The leaf of initial patch `patch` containing (u, v) in [0,1]^2.
uint32_t leaf_at(const std::vector<RadiosityNode>& nodes, size_t patch, float u, float v);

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
// The world direction of `local`, given in the node's tile frame (to_local's inverse).
inline Vec3 from_local(const RadiosityNode& n, Vec3 local) {
  return n.tangent * local.x + cross(n.normal, n.tangent) * local.y + n.normal * local.z;
}

}  // namespace loom::render
