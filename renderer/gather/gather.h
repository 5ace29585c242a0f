// Final gathering with virtual ray tracing (docs/design.md §6, paper §2 and
// §5): the radiosity solution turned into an image by ray tracing. Its steps,
// one file each in this folder: leaf_light (per-leaf incoming light, built on
// first use and cached), virtual_tracing (rays into the micro-geometry),
// shading (a hit's radiance at its pyramid level), gather (setup, the pixel
// loop over the film, stats).
//
// Sub-pixels: spp stratified rays per pixel (box filter, the path tracer's
// convention). A ray hits the initial patches of the solution; at a textured
// patch the sub-pixel's footprint on the surface (distance times the
// sub-pixel's angle, stretched by 1/sqrt|cos|), in tile units, picks the
// continuous pyramid level lambda = -log2(footprint): the BRDF/BTDF level(s)
// floor(lambda) and floor(lambda)+1 blended linearly while lambda lies inside
// the pyramid, the bottom level blended with virtual ray tracing for lambda in
// [bottom, bottom + 1), and virtual ray tracing alone below that. Virtual ray
// tracing enters the sample's slab placed by the tile map the explicit scene
// uses (renderer/tile_map.h) and traces the periodic micro-geometry; a hit is
// shaded by its micro-material from the incoming radiance per direction bin
// and the leaf's gathering list (emitters always on it for textured leaves),
// self-shadowed by occlusion rays from the hit through the micro-geometry
// (self_shadow_rays for the binned light, one per list ray), plus F_i for
// texture-scale inter-reflection; a ray that crosses the slab through a hole
// goes on behind.
// At the BRDF levels a ray goes on behind by the level's transparency.
//
// Incoming radiance: each leaf of the radiosity hierarchy, the first time a ray
// lands on it, gets a hemisphere (a sphere for two-sided patches) of incoming
// irradiance per direction bin at each of its four corners, gathered from the
// solution's elements refined from the initial patches: an element whose
// irradiance at the leaf's sample points (corners plus random points) exceeds
// eps_gather times the leaf's own irradiance is replaced by its children; one
// that cannot be refined and whose irradiance varies across the sample points by
// more than eps_gather times the leaf's irradiance goes to the leaf's gathering
// list, the others into the corner hemispheres. Shading interpolates the corner
// hemispheres bilinearly and adds stochastic rays toward the gathering list
// (gather_rays per element and shading point, visibility through textured holes
// by their transparency). The per-leaf data is built once, published with an
// atomic pointer (no lock on the hot path), and is a pure function of (leaf,
// seed): images are identical for a seed whatever the thread count.
#pragma once

#include <cstdint>

#include "common/image.h"
#include "common/stats.h"
#include "common/status.h"
#include "formats/scene.h"
#include "formats/view_plan.h"
#include "renderer/radiosity/radiosity.h"

namespace loom::render {

// Most initial patches final gathering accepts (GatherOptions::max_patches).
inline constexpr size_t kMaxGatherPatches = 4096;
inline constexpr double kMinEpsGather = 1e-4;  // --eps-gather
inline constexpr double kMaxEpsGather = 1e6;

struct GatherOptions {
  int spp = 9;                 // sub-pixel rays per pixel (the paper used 9)
  double eps_gather = 0.1;     // variation bound of the gathering lists, relative to a leaf's irradiance
  int gather_rays = 1;         // stochastic rays per gathering-list element and shading point
  int vertex_rays = 2;         // visibility rays per sample point and element when a leaf is built
  int variance_points = 2;     // random sample points per leaf besides its corners
  int levels = 0;              // pyramid levels used, from the top (0: all the pack has)
  bool self_shadow = true;     // self-shadowing in virtual ray tracing
  int self_shadow_rays = 2;    // occlusion rays per virtual ray tracing hit for the binned light
  bool interreflection = true; // F_i in virtual ray tracing
  bool virtual_ray_tracing = true;  // false: the bottom level also below the pyramid
  uint64_t seed = 1;
  int threads = 0;             // 0: all cores
  int width = 0, height = 0;   // 0: the scene camera's
  bool progress = true;
  // Gathering starts every leaf from every initial patch (not from clusters):
  // scenes with more initial patches than this are refused.
  size_t max_patches = kMaxGatherPatches;
};

inline constexpr int kMaxGatherRays = 256;
inline constexpr int kMaxSelfShadowRays = 64;
inline constexpr int kMaxVertexRays = 64;
inline constexpr int kMaxVariancePoints = 64;
// Elements a leaf may gather from (refinement stops accepting beyond).
inline constexpr int kMaxGatherElements = 1 << 16;
// Rays (a square number, stratified) per pixel across a directly seen
// emitter's outline that estimate its emission (render_gather).
inline constexpr int kEdgeEmissionRays = 64;

// Renders `solution` (solved from `scene`, textured form) as the camera sees
// it. Fills `stats` with time/gather/{render,leaf_build}_s, rays/gather/...
// (camera, behind (through transparency or holes), virtual, gathering,
// vertex), gather/{leaves_built, list_elements/{mean,max}, elements/mean,
// cache_bytes} and per texture gather/textures/NAME/{level_weight/L,
// virtual_weight, finest_footprint_tiles, levels_needed}.
// With `plan`, also records there per texture the view shaded what a bake for
// this view needs (formats/view_plan.h; the same values as the stats).
Result<Image> render_gather(const Scene& scene, const RadiositySolution& solution, const GatherOptions& options,
                            Stats& stats, ViewPlan* plan = nullptr);

}  // namespace loom::render
