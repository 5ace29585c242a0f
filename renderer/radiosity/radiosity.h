// Directional hierarchical radiosity with clustering (paper §3; docs/design.md
// §6) over plain and textured scenes. The steps, one file each in this folder:
//
//   hierarchy     the quadtree of sub-patches below every initial patch
//   patch_scene   the initial patches (plain quads, mesh triangles, one patch
//                 per texture tile), the packs they read, their Embree scene
//                 and transmission through textured patches (holes)
//   transfer      links: form factors from four emitter quadrants to four
//                 receiver points, per side class, times visibility
//   refinement    the BFA oracle that splits links
//   solve         Jacobi gathering over the links, shading, push-pull
//   clusters      the cluster tree's alpha-links (Smits et al.)
//   preview       a direct view of the solution
//   radiosity     solve_radiosity: the steps in order, and the stats
//
// Each (sub)patch stores its outgoing radiance per side: one value for a plain
// Lambertian patch (two-sided, reflecting albedo and diffusely transmitting the
// mesh material's transmittance), a hemisphere per side in the pack's bin layout
// for a textured one (common/bins.h, in the tile's frame: x along the quad's
// v0->v1, z its normal). Light a textured patch receives from incident bin i on
// side s leaves by BRDF_s(cell, i, o) on side s and BTDF_s(cell, i, o) on the
// other; the fraction transparency_s(cell, i) crosses it untouched.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/embree.h"
#include "common/image.h"
#include "common/math.h"
#include "common/stats.h"
#include "common/status.h"
#include "formats/scene.h"
#include "renderer/radiosity/hierarchy.h"

namespace loom::render {

// How a link's unoccluded transfer is computed, from the emitter's four quadrants
// to points of the receiver (4, 16 or 64 with the polygon rule, the quadrant
// centres with the disk rule):
// - kPolygon: the exact form factor from each point to each quadrant (Lambert's
//   formula, clipped to the point's side of its plane). Exact for unoccluded
//   points, never above 1, and close pairs (patches sharing an edge) are right.
// - kDisk: the paper's disk approximation A cos cos / (pi r^2 + A) (docs/design.md §6).
//   It under-estimates close pairs: in a closed room 4% of the power leaving the
//   leaves does not arrive anywhere at eps 1e-3, 1.2% at 1e-5 (README), which
//   darkens the indirect light; over-estimates at hinges (up to 0.62 pi L).
enum class FormFactorRule { kPolygon, kDisk };

// Whether links start from a cluster hierarchy of the initial patches (Smits et
// al.: a binary tree of bounding boxes, alpha-links from and to clusters with
// internal visibility from a software z-buffer) or from every pair of patches
// (quadratic in the patch count). kAuto clusters above kClusterAutoPatches.
enum class ClusteringRule { kAuto, kOn, kOff };
inline constexpr size_t kClusterAutoPatches = 512;

// Most initial patches (plain quads + mesh triangles + texture tiles, or the
// explicit scene's triangles) a solve accepts, and the most memory its initial
// patches' nodes and radiances may take (lowered to the machine's physical
// memory where that is smaller). Both are checked before the patches are made.
inline constexpr uint64_t kMaxRadiosityPatches = uint64_t(1) << 22;

struct RadiosityOptions {
  // BFA oracle: a link is refined while the power it carries onto its receiver
  // exceeds eps times the scene's total emitted power (so eps has no unit).
  double eps = 1e-3;
  int max_depth = 6;            // quadtree depth below an initial patch
  double min_area_fraction = 0; // sub-patches no smaller than this fraction of their root's area
  int iterations = 100;         // safety limit on gather sweeps
  double tolerance = 1e-4;      // stop when no leaf's exitance changes by more than this (relative)
  int visibility_rays = 8;      // rays per link between jittered points (0: assume visible)
  FormFactorRule form_factors = FormFactorRule::kPolygon;
  ClusteringRule clustering = ClusteringRule::kAuto;
  // Solve the explicit scene instead: every textured quad replaced by its tiled
  // micro-geometry (renderer/explicit_scene.h), every triangle an initial patch.
  bool explicit_form = false;
  // Most initial patches, at most kMaxRadiosityPatches; a caller with a lower
  // limit of its own (final gathering: 4096) sets it and says why in `patch_limit_hint`,
  // so that the scene is refused before it is solved.
  uint64_t max_patches = kMaxRadiosityPatches;
  std::string patch_limit_hint = "lower the repeat or simplify the meshes";
  uint64_t seed = 1;
  int threads = 0;              // 0: all cores
};

inline constexpr int kMaxRadiosityDepth = 12;
inline constexpr double kMinRadiosityEps = 1e-9;       // --eps
inline constexpr double kMaxRadiosityEps = 1.0;
inline constexpr int kMaxRadiosityIterations = 10000;  // --iterations, at least 1
inline constexpr int kMaxLinkVisibilityRays = 256;
// Textured patches (or slabs) a view ray may cross before it is cut (the
// preview, final gathering).
inline constexpr int kMaxTextureCrossings = 32;

// One leaf of a patch's quadtree: the (u, v) square it covers on its root, its
// corners, and its hemispherical mean outgoing radiance (exitance / pi) on
// either side (emission included), and the irradiance arriving on either side.
struct RadiosityLeaf {
  uint32_t root = 0;                 // index of the initial patch
  float u0 = 0, v0 = 0, size = 1;    // covers [u0, u0+size] x [v0, v0+size] of the root
  std::array<Vec3, 4> corners{};
  float area = 0;
  Rgb radiance_front, radiance_back;        // W/(m^2 sr)
  Rgb irradiance_front, irradiance_back;    // W/m^2 arriving on each side (all levels pushed down)
};

class PatchScene;

// The solved hierarchy, read-only. Nodes 0..patch_count()-1 are the initial
// patches, in scene order: each plain quad, each mesh's triangles in file order
// (those without area are left out), each textured quad's tiles (i fastest,
// then j); every node's radiance is 2 * bins values (front side's bins, then
// the back side's) at Node::offset.
class RadiositySolution {
 public:
  using Node = RadiosityNode;

  RadiositySolution();
  RadiositySolution(std::vector<Node> nodes, std::vector<Rgb> radiance, size_t patch_count,
                    std::shared_ptr<const PatchScene> patch_scene);
  ~RadiositySolution();
  RadiositySolution(RadiositySolution&&) noexcept;
  RadiositySolution& operator=(RadiositySolution&&) noexcept;

  size_t patch_count() const { return patch_count_; }
  const std::vector<Node>& nodes() const { return nodes_; }
  // A node's outgoing radiance on `side` (0 front, 1 back): `bins` values.
  const Rgb* radiance(uint32_t node, int side) const {
    return &radiance_[nodes_[node].offset + size_t(side) * nodes_[node].bins];
  }
  // The initial patches as rays see them, and the packs they read.
  const PatchScene& patch_scene() const { return *patch_scene_; }
  // Area-weighted mean radiance (exitance / pi) over a patch's leaves, side 0 front, 1 back.
  Rgb patch_radiance(size_t patch, int side) const;
  // A node's outgoing radiance on `side` in the direction `world_dir` (unit,
  // pointing away from the surface on that side); plain patches ignore the direction.
  Rgb radiance_toward(uint32_t node, int side, Vec3 world_dir) const;
  std::vector<RadiosityLeaf> leaves() const;
  // What the preview shows at (u, v) of initial patch `patch`, seen along
  // `view_dir`: the leaves' radiance toward the viewer (on the side it faces),
  // interpolated bilinearly between the centres of the leaf there and its
  // neighbours (across tiles of the same textured quad too), so that a solution
  // reads smooth where it is smooth.
  Rgb interpolated_radiance(uint32_t patch, Vec2 uv, Vec3 view_dir) const;
  // The leaf of `patch` containing (u, v) in [0,1]^2.
  uint32_t leaf_at(size_t patch, float u, float v) const { return render::leaf_at(nodes_, patch, u, v); }

  size_t link_count = 0;           // between (sub)patches
  size_t cluster_link_count = 0;   // with a cluster at either end
  size_t cluster_count = 0;
  int iterations = 0;
  double max_change = 0;   // relative change of the last sweep
  double solve_seconds = 0;

 private:
  std::vector<Node> nodes_;
  std::vector<Rgb> radiance_;
  size_t patch_count_ = 0;
  std::shared_ptr<const PatchScene> patch_scene_;
};

// Solves the scene. Packs are opened and their tables checked here, meshes
// loaded (errors name the file). Visibility rays run against the initial
// patches themselves. Fills `stats` with radiosity/... (patches, sub-patches,
// leaves, links by kind, iterations, memory) and time/radiosity/... per phase.
Result<RadiositySolution> solve_radiosity(const Scene& scene, const RadiosityOptions& options, Stats& stats);

// Direct view of a solution: per pixel, the mean over a grid x grid of sub-pixel
// rays (the path tracer's box filter) of the radiance each ray meets: at every
// textured patch it crosses, that patch's outgoing radiance toward the camera
// (its hemisphere bin, interpolated across leaves: interpolated_radiance), then
// on through its holes by the transparency; at the first plain patch, its
// radiance on the side facing the camera. 0 on a miss.
// Renders in the film's tiles over `threads` threads (0: all cores) and stops
// on an interrupt (interrupted_status()).
Result<Image> render_radiosity_preview(const RadiositySolution& solution, const SceneCamera& camera, int width,
                                       int height, int grid = 4, int threads = 0);

}  // namespace loom::render
