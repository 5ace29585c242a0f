// Hierarchical radiosity for plain scenes (DESIGN §6, paper §3), first slice:
// untextured two-sided Lambertian quads and mesh triangles, no clustering, no
// hemispheres.
//
// Every plain quad is one initial patch (its bilinear map P(u, v) over the four
// corners), and so is every mesh triangle (p0, p1, p2), as the degenerate quad
// (p0, p1, p2, p2): P(u, v) = p0 + u (1 - v) (p1 - p0) + v (p2 - p0), front
// (p1 - p0) x (p2 - p0) as its winding, material from the scene's override or the
// mesh file's own (transmitting mesh materials are refused). Sub-patches split a
// patch by a quadtree at the bilinear midpoints; a triangle's cells are trapezoids
// with their exact areas, and its transfers weight its quadrants by area. Each
// (sub)patch holds two radiosities (exitance, W/m^2, radiance = B / pi), one per
// side, as the path tracer's two-sided surfaces need: light arriving on a side is
// reflected (albedo) back to that side only; emission leaves the front only.
// Transfers use the disk approximation of DESIGN §6 between up to four sub-disks
// of the emitter and four points of the receiver, times a visibility fraction from
// jittered Embree shadow rays. Links are refined by a BFA oracle, the solution is
// Jacobi gathering with push-pull after each sweep.
//
// Not yet: textured quads (refused), clustering, final gathering.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "common/embree.h"
#include "common/image.h"
#include "common/math.h"
#include "common/stats.h"
#include "common/status.h"
#include "formats/scene.h"
#include "renderer/render_scene.h"

namespace loom::render {

struct RadiosityOptions {
  // BFA oracle: a link is refined while B_emitter * F * A_receiver exceeds
  // eps times the scene's total emitted power (so eps has no unit).
  double eps = 1e-3;
  int max_depth = 6;            // quadtree depth below an initial patch
  double min_area_fraction = 0; // sub-patches no smaller than this fraction of their root's area
  int iterations = 100;         // safety limit on gather sweeps
  double tolerance = 1e-4;      // stop when no leaf's radiosity changes by more than this (relative)
  int visibility_rays = 8;      // shadow rays per link between jittered points (0: assume visible)
  uint64_t seed = 1;
  int threads = 0;              // 0: all cores
};

inline constexpr int kMaxRadiosityDepth = 12;
inline constexpr int kMaxVisibilityRays = 256;

// One leaf of a patch's quadtree: the (u, v) square it covers on its root, its
// corners, and its outgoing radiance on either side (emission included).
struct RadiosityLeaf {
  uint32_t root = 0;                 // index of the initial patch
  float u0 = 0, v0 = 0, size = 1;    // covers [u0, u0+size] x [v0, v0+size] of the root
  std::array<Vec3, 4> corners{};
  float area = 0;
  Rgb radiance_front, radiance_back;        // W/(m^2 sr)
  Rgb irradiance_front, irradiance_back;    // W/m^2 arriving on each side (all levels pushed down)
};

// The solved hierarchy. Node 0..patch_count()-1 are the initial patches, in scene
// order: each plain quad, each mesh's triangles in file order (those without area
// are left out).
class RadiositySolution {
 public:
  struct Node {
    std::array<Vec3, 4> corners{};
    Vec3 normal;   // unit front normal at the centre
    float area = 0;
    bool triangle = false;  // root is a mesh triangle (corners p0, p1, p2, p2)
    uint32_t root = 0;
    int depth = 0;
    float u0 = 0, v0 = 0, size = 1;
    int32_t first_child = -1;  // four consecutive nodes, (u, v) order: (0,0) (1,0) (0,1) (1,1)
    Rgb albedo;
    Rgb emitted_exitance;        // pi * Le, front side only
    std::array<Rgb, 2> exitance; // B, front [0] and back [1]
    std::array<Rgb, 2> gathered; // irradiance gathered by this node's own links
    std::array<Rgb, 2> irradiance;  // total (gathered + pushed from ancestors)
  };

  size_t patch_count() const { return patch_count_; }
  const std::vector<Node>& nodes() const { return nodes_; }
  // Area-weighted mean radiance over a patch's leaves, side 0 front, 1 back.
  Rgb patch_radiance(size_t patch, int side) const;
  std::vector<RadiosityLeaf> leaves() const;
  // The leaf of `patch` containing (u, v) in [0,1]^2.
  uint32_t leaf_at(size_t patch, float u, float v) const;

  size_t link_count = 0;
  int iterations = 0;
  double max_change = 0;   // relative change of the last sweep
  double solve_seconds = 0;

 private:
  friend Result<RadiositySolution> solve_radiosity(const Scene&, const RadiosityOptions&, Stats&);
  friend Image render_radiosity_preview(const RadiositySolution&, const SceneCamera&, int, int, int);
  std::vector<Node> nodes_;
  size_t patch_count_ = 0;
  std::shared_ptr<RayScene> patch_rays_;   // the initial patches' triangles, for the preview
  std::vector<uint32_t> prim_patch_;        // patch_rays_ primitive -> initial patch
};

// Solves the scene. Refuses textured quads and transmitting mesh materials with
// a Status; meshes are loaded here (errors name the file). Visibility rays run
// against the patches themselves. Fills `stats` with
// radiosity/{patches,nodes,leaves,links,iterations,max_change,shadow_rays} and time/radiosity_s.
Result<RadiositySolution> solve_radiosity(const Scene& scene, const RadiosityOptions& options, Stats& stats);

// Flat-shaded picture of a solution: per pixel, the mean over a grid x grid of
// sub-pixel rays (the path tracer's box filter) of the radiance of the leaf each ray
// hits, on the side facing the camera (emission included); 0 on a miss. Pixels on
// the edge of a bright emitter need a fine grid to match a reference's coverage.
Image render_radiosity_preview(const RadiositySolution& solution, const SceneCamera& camera, int width, int height,
                               int grid = 4);

}  // namespace loom::render
