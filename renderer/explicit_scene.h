// The "explicit" form of a scene (docs/design.md §1, paper Fig. 7): every textured quad
// replaced by its sample's micro-geometry tiled over it, every textured mesh by
// the micro-geometry laid over its triangles (renderer/textured_mesh.h), every
// plain quad and mesh as it is. This is the geometry the reference path tracer renders for
// ground truth, and what `loom-render --export-explicit` writes as OBJ+MTL so
// any other renderer can load the very same triangles.
//
// Mapping (docs/design.md §2): tile (i, j) of a quad with repeat (m, n) covers texture
// coordinates [i, i+1] x [j, j+1], placed by the quad's bilinear map
// P(u, v) = bilerp(v0, v1, v2, v3; u/m, v/n); the sample's x runs along v0->v1,
// y along v0->v3, z along the quad's normal, scaled by the tile's size
// s = sqrt(|v1-v0|/m * |v3-v0|/n) (the geometric mean of its sides).
#pragma once

#include <string>

#include "common/mesh.h"
#include "common/status.h"
// The mesh files: build_explicit_mesh loads scene meshes, and its callers write
// the explicit mesh as OBJ+MTL (renderer/main.cpp) or load mesh objects
// themselves (renderer/radiosity.cpp).
#include "formats/mesh_io.h"
#include "formats/scene.h"

namespace loom::render {

// Limit on the triangles an explicit scene may have (refused beyond, not attempted).
inline constexpr size_t kMaxExplicitTriangles = size_t(1) << 27;

// Builds the explicit scene's world-space mesh. Materials: the scene's
// materials (by index, names kept), then each mesh file's own, then each
// texture's micro-materials (named texture/material). Meshes are loaded and
// packs opened (and their micro-geometry verified) here; errors name the file.
// More than `max_triangles` (at most kMaxExplicitTriangles) are refused before
// they are made, the message ending with `limit_reason` when one is given.
Result<Mesh> build_explicit_mesh(const Scene& scene, size_t max_triangles = kMaxExplicitTriangles,
                                 const std::string& limit_reason = "");

}  // namespace loom::render
