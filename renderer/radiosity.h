// Directional hierarchical radiosity (DESIGN §6, paper §3) over plain and
// textured scenes.
//
// Initial patches: every plain quad (its bilinear map P(u, v) over the four
// corners), every mesh triangle (p0, p1, p2) as the degenerate quad
// (p0, p1, p2, p2): P(u, v) = p0 + u (1 - v) (p1 - p0) + v (p2 - p0), and every
// tile of a textured quad: a quad with repeat (m, n) gives m x n patches, tile
// (i, j) covering [i/m, (i+1)/m] x [j/n, (j+1)/n] of the quad, exactly one period
// of its sample (DESIGN §2). Sub-patches split a patch by a quadtree at the
// bilinear midpoints, so a tile's sub-patch at depth d is exactly cell
// (floor(u 2^d), floor(v 2^d)) of pyramid level d; below the pyramid's bottom it
// keeps the bottom level's cell.
//
// Each (sub)patch stores its outgoing radiance per side: one value for a plain
// Lambertian patch (two-sided, reflecting albedo and diffusely transmitting the
// mesh material's transmittance), a hemisphere per side in the pack's bin layout
// for a textured one (common/bins.h, in the tile's frame: x along the quad's
// v0->v1, z its normal). Light a textured patch receives from incident bin i on
// side s leaves by BRDF_s(cell, i, o) on side s and BTDF_s(cell, i, o) on the
// other; the fraction transparency_s(cell, i) crosses it untouched, which is how
// visibility rays see it: every textured patch a ray crosses attenuates it by
// its transparency in the crossing direction (finest level, the cell crossed).
//
// A link carries light from an emitter element to a receiver: for up to four
// disks of the emitter (its quadrants, using the quadrant sub-patches' own
// radiance once they exist) and four points of the receiver, the disk form
// factor from each emitter quadrant (exact point-to-polygon form factors by
// default, the disk approximation A cos cos / (pi r^2 + A) of DESIGN §6 on
// request: FormFactorRule), per (receiver side, emitter side) class, times a
// visibility fraction from jittered rays. The emitter's
// radiance is read in the bin toward the receiver and lands in the receiver's
// bin toward the emitter. Links are refined by a BFA oracle (the power a link
// carries against eps times the scene's emitted power); the solution is Jacobi
// gathering with push-pull after each sweep: irradiance a node gathered is
// pushed down unchanged (per incident bin), radiance pulled up as the
// area-weighted mean of the children.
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

namespace loom::render {

// How a link's unoccluded transfer is computed, from the emitter's four quadrants
// to four points of the receiver:
// - kPolygon: the exact form factor from each point to each quadrant (Lambert's
//   formula, clipped to the point's side of its plane). Exact for unoccluded
//   points, never above 1, and close pairs (patches sharing an edge) are right.
// - kDisk: the paper's disk approximation A cos cos / (pi r^2 + A) (DESIGN §6).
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
inline constexpr uint64_t kMaxRadiosityBytes = uint64_t(64) << 30;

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
inline constexpr int kMaxVisibilityRays = 256;
// Most textures a scene may define for radiosity and gathering (a node keeps its
// texture's index in 16 bits); many textures may name one pack, mapped once.
inline constexpr size_t kMaxRadiosityTextures = 32767;
// Textured patches a visibility or view ray may cross before it counts as blocked.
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

struct RadiosityTextures;  // the packs a solution reads (radiosity.cpp)

// The solved hierarchy. Node 0..patch_count()-1 are the initial patches, in scene
// order: each plain quad, each mesh's triangles in file order (those without area
// are left out), each textured quad's tiles (i fastest, then j).
class RadiositySolution {
 public:
  struct Node {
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

  RadiositySolution();
  ~RadiositySolution();
  RadiositySolution(RadiositySolution&&) noexcept;
  RadiositySolution& operator=(RadiositySolution&&) noexcept;

  size_t patch_count() const { return patch_count_; }
  const std::vector<Node>& nodes() const { return nodes_; }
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
  uint32_t leaf_at(size_t patch, float u, float v) const;

  size_t link_count = 0;           // between (sub)patches
  size_t cluster_link_count = 0;   // with a cluster at either end
  size_t cluster_count = 0;
  int iterations = 0;
  double max_change = 0;   // relative change of the last sweep
  double solve_seconds = 0;

 private:
  friend Result<RadiositySolution> solve_radiosity(const Scene&, const RadiosityOptions&, Stats&);
  friend Image render_radiosity_preview(const RadiositySolution&, const SceneCamera&, int, int, int);
  friend class RadiositySolver;
  friend class Gatherer;  // renderer/gather.cpp reads the hierarchy and the patches' rays
  // (u, v) on its initial patch of a hit in patch_rays_ along `ray`.
  Vec2 hit_uv(const Hit& hit, const Ray& ray) const;
  // Transparency of textured initial patch `patch` at (u, v) (finest cell) for
  // light arriving from `toward_light` (world; its side picks the table).
  float transparency_at(uint32_t patch, Vec2 uv, Vec3 toward_light) const;
  // How much of the light travelling from `to` to `from` (world points)
  // arrives: 0 past a plain patch, times the transparency of every textured
  // patch crossed (finest cell, in the crossing direction); the initial
  // patches `skip(root)` names are passed through (`any_skip`: whether it may
  // name any; without textures or skips one occlusion query answers). Sets
  // `crossed` when a textured patch attenuated the ray; counts Embree queries
  // in `queries`. Defined in renderer/radiosity_internal.h.
  template <typename Skip>
  float transmission(Vec3 from, Vec3 to, const Skip& skip, bool any_skip, bool& crossed, uint64_t& queries) const;
  std::vector<Node> nodes_;
  std::vector<Rgb> radiance_;   // per node, at Node::offset: side 0 bins, then side 1 bins
  size_t patch_count_ = 0;
  float scale_ = 1;             // bounding-box diagonal of the patches
  std::shared_ptr<RadiosityTextures> textures_;
  std::shared_ptr<RayScene> patch_rays_;   // the initial patches' triangles
  std::vector<uint32_t> prim_patch_;       // patch_rays_ primitive -> initial patch
  std::vector<uint8_t> prim_second_;       // 1: the primitive is its quad's triangle (v0, v2, v3)
  std::vector<std::array<int32_t, 4>> neighbours_;  // per textured tile: its -u, +u, -v, +v tiles (-1: none)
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
Image render_radiosity_preview(const RadiositySolution& solution, const SceneCamera& camera, int width, int height,
                               int grid = 4);

}  // namespace loom::render
