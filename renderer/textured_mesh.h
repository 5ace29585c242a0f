// Textured meshes (docs/design.md §2.6): a triangle mesh whose texture
// coordinates times the object's repeat are texture space, tile (i, j) the
// square [i, i+1) x [j, j+1), one period of the sample.
//
// The map, one per triangle (decision: the per-triangle affine frame): the
// affine map A taking the triangle's texture-space corners to its world
// corners, plus the height along the triangle's unit normal scaled by its tile
// size s = sqrt(world area / texture area):
//   world(u, v, h) = A(u, v) + h s n.
// On a flat mesh this is the quad's map exactly; on a curved one the micro-
// geometry of two neighbouring triangles meets along their shared edge at h =
// 0 and opens or overlaps above it by h times the angle between their normals.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/math.h"
#include "common/mesh.h"
#include "common/status.h"

namespace loom::render {

// A triangle's texture map stretched more than this (the ratio of its map's
// singular values: a tile drawn that much longer one way than the other) is
// refused: the sample's period would no longer look like itself (a brick
// drawn as a plank), which in a mesh is almost always a broken UV layout. (A
// quad's repeat is chosen on purpose: its tiles may reach kMaxTileAspect.)
inline constexpr float kMaxTextureStretch = 8.0f;

struct TexturedTriangle {
  uint32_t face = 0;       // the mesh's triangle
  Vec2 uv[3];              // texture space (UVs times the repeat), counter-clockwise
  Vec3 origin;             // world point of texture point uv[0]
  Vec3 du, dv;             // world change per unit of u and of v
  Vec3 normal;             // unit, the triangle's (v1 - v0) x (v2 - v0)
  float tile_size = 1;     // world length of one unit of height

  Vec3 inv_u, inv_v;        // the rows of the in-plane inverse: u - uv[0].x = inv_u . (p - origin)
  // Across edge (e, e + 1): the one other triangle with area that has both its
  // corners' positions (its index among map_textured_mesh's triangles; the
  // patch scene makes it a patch id), or -1 on the mesh's boundary (or where
  // more than two triangles meet). Virtual ray tracing walks across them.
  int32_t neighbour[3] = {-1, -1, -1};

  Vec3 world_from_texture(Vec3 t) const {
    return origin + du * (t.x - uv[0].x) + dv * (t.y - uv[0].y) + normal * (t.z * tile_size);
  }
  // Virtual ray tracing's coordinates: texture space shifted by whole tiles,
  // by `base` = floor(uv[0]), so that they stay small near the triangle
  // however large the repeat (an occlusion ray starts a hundred-thousandth of
  // a tile off the micro-surface; at u = 1000 a float's step is six
  // hundred-thousandths). The map and its inverse over the whole plane and
  // slab (not clamped to the triangle).
  Vec2 base;
  Vec3 world_from_local(Vec3 t) const {
    return origin + du * (t.x - (uv[0].x - base.x)) + dv * (t.y - (uv[0].y - base.y)) + normal * (t.z * tile_size);
  }
  Vec3 local_from_world(Vec3 p) const {
    const Vec3 d = p - origin;
    return {uv[0].x - base.x + dot(inv_u, d), uv[0].y - base.y + dot(inv_v, d), dot(normal, d) / tile_size};
  }
  // A texture-space normal in the world (unit): by the cofactor matrix of the map.
  Vec3 normal_to_world(Vec3 n) const {
    const Vec3 dz = normal * tile_size;
    return normalize(cross(dv, dz) * n.x + cross(dz, du) * n.y + cross(du, dv) * n.z);
  }
  // How far (texture units) the line from local point p runs along the
  // texture-space direction d (any length: the distance is in units of it)
  // before it leaves the triangle's prism for good, and through which side
  // `edge` (of the sides it moves away from the first it crosses; 0 if it is
  // already beyond one; infinite, edge -1, for a direction along the normal),
  // leaving out side `skip` (-1: none).
  float distance_to_side(Vec3 p, Vec3 d, int& edge, int skip = -1) const;
  // Whether local point p lies over the triangle (its sides count).
  bool contains(Vec3 p) const;
};

// The map of every triangle of `mesh` with area (those without are left out,
// as everywhere), with texture coordinates scaled by (repeat_m, repeat_n).
// Refused, with one sentence naming `file` and the triangle: a mesh without
// texture coordinates on every corner, a non-finite one, a triangle whose
// texture coordinates have no area, mirrored ones (winding clockwise in
// texture space seen from the front), and a map stretched beyond
// kMaxTextureStretch.
Result<std::vector<TexturedTriangle>> map_textured_mesh(const Mesh& mesh, int repeat_m, int repeat_n,
                                                        const std::string& file);

// The tiles (i, j) whose square the triangle's texture-space triangle
// overlaps, by its bounding box: what laying the micro-geometry costs at most
// (a double: texture coordinates may be finite but absurdly far apart).
double tiles_overlapped(const TexturedTriangle& t);

// Appends to `out` the pack's micro-geometry (tile space, one tile:
// `vertices`, `triangles`, and per triangle its material in `out`) laid over
// the textured triangle: per tile its texture-space triangle overlaps, each
// micro-triangle clipped to it (by the vertical planes through its edges:
// exact, heights interpolated along the clipped edges) and mapped to the
// world. Pieces without area are dropped.
void lay_micro_geometry(const TexturedTriangle& t, const std::vector<Vec3>& vertices,
                        const std::vector<uint32_t>& triangles, const std::vector<uint32_t>& materials, Mesh& out);

}  // namespace loom::render
