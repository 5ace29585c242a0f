// Final gathering's state, shared by the files of its steps (nobody outside
// renderer/gather/ includes this):
//   leaf_light.cpp        per-leaf incoming light: built on first use, cached
//   virtual_tracing.cpp   virtual ray tracing into the periodic micro-geometry
//   shading.cpp           shading a hit: plain, pyramid levels, the blend
//   gather.cpp            setup, the pixel loop and the stats
#pragma once

#include <array>
#include <atomic>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "common/bins.h"
#include "common/periodic_tracer.h"
#include "common/rng.h"
#include "formats/pack.h"
#include "renderer/gather/element_sampling.h"
#include "renderer/gather/gather.h"
#include "renderer/gather/virtual_tracing.h"
#include "renderer/radiosity/form_factor.h"
#include "renderer/radiosity/patch_scene.h"
#include "renderer/radiosity/radiosity.h"
#include "renderer/ray_offset.h"

namespace loom::render {

// Corners are sampled this far inside the leaf (fraction of its side), so that a
// corner on a hinge does not sit on the neighbouring wall.
inline constexpr float kCornerInset = 1e-3f;

struct GatherCounters {
  uint64_t camera = 0, behind = 0, virtual_queries = 0, gathering = 0, vertex = 0;
  uint64_t self_shadow = 0;  // Embree queries of virtual ray tracing's occlusion rays
  uint64_t emission = 0;     // camera rays that only look for directly seen emitters
};

// Which levels a texture was shaded at, weighted by sub-pixel.
struct GatherTextureUse {
  std::vector<double> level_weight;
  double virtual_weight = 0;
  double samples = 0;
  float finest = std::numeric_limits<float>::infinity();  // footprint, tile units
};

// Per thread: scratch for the incoming hemispheres, counters, texture use.
struct GatherScratch {
  std::vector<Rgb> incoming;  // 2 B, B the largest bin count of any texture
  std::vector<float> bin_weight;  // 2 B: virtual ray tracing's choice of bins for occlusion rays
  GatherCounters counters;
  std::vector<GatherTextureUse> use;
};

// Gathering cells split a leaf by a quadtree on a grid of 2^kMaxCellDepth
// finest cells a side; a cell is interpolated bilinearly between its corners.
// A plain leaf (two values a point) splits down to the grid: beside a contact
// (a lamp hanging 1 cm under the ceiling) its light recovers from the half
// hidden at the contact line within a few centimetres, which 1/8 of a leaf
// interpolated linearly (GatherPlain.LightBesideAContactEdgeFollowsTheExactProfile).
// A directional leaf's cells, a value per bin, stop at kTexturedCellDepth.
inline constexpr int kMaxCellDepth = 5;
inline constexpr int kTexturedCellDepth = 3;
// An element is refined when what it brings times its children's spread of
// radiance exceeds this fraction of the leaf's eps-gather bound.
inline constexpr float kSpreadFraction = 0.05f;
// An emitter (initial patch) is put on a textured leaf's gathering list when it
// brings more than this fraction of the leaf's eps-gather bound.
inline constexpr float kListEmitterFraction = 0.01f;
struct GatherCell {
  int i = 0, j = 0, size = 0;         // grid position and side, in finest cells
  int32_t first_child = -1;           // four consecutive cells, (u, v) order
  std::array<size_t, 4> point{};      // its corners (0,0) (1,0) (1,1) (0,1), indices into values
  // Its centre's point (index into values) when the centre was evaluated and
  // the cell kept whole: interpolation adds the centre's departure from the
  // corners' mean times the bubble 16 s(1-s) t(1-t) (0 on the cell's sides,
  // so neighbouring cells still agree there), or -1.
  int64_t centre = -1;
};

// A leaf's gathered incoming light: at the corners of its gathering cells, the
// irradiance per incident bin (side-major, one value per side for a plain
// leaf), W/m^2; and the elements traced stochastically (its gathering list).
struct LeafGather {
  size_t per = 2;                 // values per point
  std::vector<GatherCell> cells;  // cells[0] is the whole leaf
  std::vector<Rgb> values;        // per point, `per` values
  std::vector<uint32_t> list;
  uint32_t elements = 0;
  size_t bytes() const {
    return sizeof(LeafGather) + cells.size() * sizeof(GatherCell) + values.size() * sizeof(Rgb) +
           list.size() * sizeof(uint32_t);
  }
};

// One texture as the gathering reads it: the solver's tables plus, for virtual
// ray tracing, the periodic micro-geometry, its materials and F_i (the pack's
// self-shadow bits are not read: occlusion rays are traced instead).
struct GatherTexture {
  const RadiosityTexture* tables = nullptr;
  std::string name;
  int levels = 1;  // levels used (from the top)
  std::shared_ptr<const PeriodicTracer> micro;  // shared by the textures of one pack
  InterreflectionView interreflection;
  std::vector<Rgb> reflectance, transmittance;  // per micro-triangle
  // Per sphere bin, tile frame: the integral of the direction over the bin, so
  // that a surface of unit normal m facing all of the bin receives
  // L dot(m, bin_vector) from radiance L there (its z is the projected solid angle).
  std::vector<Vec3> bin_vector;
  std::vector<float> inv_proj;                  // per sphere bin: 1 / projected solid angle
  float bin_solid_angle = 0;
};

class Gatherer {
 public:
  Gatherer(const Scene& scene, const RadiositySolution& solution, const GatherOptions& options)
      : scene_(scene), sol_(solution), patches_(solution.patch_scene()), nodes_(solution.nodes()), options_(options) {}
  ~Gatherer() {
    if (cache_)  // made by open(), which may have failed before
      for (size_t i = 0; i < nodes_.size(); ++i) delete cache_[i].load();
  }
  Gatherer(const Gatherer&) = delete;
  Gatherer& operator=(const Gatherer&) = delete;

  Status open();
  size_t tracer_count() const { return tracer_count_; }
  size_t max_bins() const { return max_bins_; }
  size_t texture_count() const { return textures_.size(); }
  const GatherTexture& texture(size_t i) const { return textures_[i]; }

  // Radiance arriving at the camera along `ray` (unit direction, from the
  // camera: rays going on behind a surface keep their origin and move tmin, so
  // a hit's t is its distance from the camera); `spread` is the sub-pixel's
  // footprint per unit distance; `depth` counts the surfaces crossed so far.
  // Without `emission`, a plain emitter met first (depth 0) adds only what it
  // reflects: the caller estimates its emission apart (emitter_seen).
  Rgb radiance(Ray ray, float spread, int depth, Rng& rng, GatherScratch& scratch, bool emission = true) const;
  // The emission radiance() at depth 0 would add along `ray` (from the front of
  // the plain patch it meets first), and that patch (-1: none).
  Rgb emission_seen(const Ray& ray, float spread, int64_t& emitter) const;

  uint64_t leaves_built() const { return leaves_built_.load(); }
  uint64_t cache_bytes() const { return cache_bytes_.load(); }
  uint64_t list_total() const { return list_total_.load(); }
  uint64_t list_max() const { return list_max_.load(); }
  uint64_t elements_total() const { return elements_total_.load(); }
  uint64_t cells_total() const { return cells_total_.load(); }
  double build_seconds() const { return double(build_ns_.load()) * 1e-9; }

 private:
  const LeafGather& gathered(uint32_t id, GatherCounters& counters) const;
  LeafGather build_leaf(uint32_t id, GatherCounters& counters) const;
  // Irradiance on either side of leaf `n` at p (ray origins off either side)
  // from element j, with its visibility; raises ff_most to the largest form factor.
  void element_irradiance(const RadiosityNode& n, uint32_t j, Vec3 p, const Vec3 origin[2], Rng& rng,
                          GatherCounters& counters, std::array<Rgb, 2>& e, float& ff_most) const;
  // Adds e into `out` (per bin of n's frame toward j's centre, or per side).
  void deposit(const RadiosityNode& n, uint32_t j, Vec3 p, const std::array<Rgb, 2>& e, Rgb* out) const;
  // Fraction of light from `to` reaching `from` (RadiositySolution::transmission),
  // passing through patches `skip_a` and `skip_b` (the ends' own).
  float transmission(Vec3 from, Vec3 to, uint32_t skip_a, uint32_t skip_b, uint64_t& rays) const;
  // Element `em` (centroid `centre`) as x (unit normal n) sees it, cut for
  // sampling, and a point of it drawn by form factor (element_sampling.h).
  void element_cells(const RadiosityNode& em, Vec3 centre, Vec3 x, Vec3 n, ElementCells& out) const {
    render::element_cells(em, nodes_[em.root].corners, centre, x, n, out);
  }
  bool point_by_form_factor(const RadiosityNode& em, const ElementCells& cells, Vec3 x, Vec3 n, Rng& rng,
                            Vec3& y) const {
    return render::point_by_form_factor(em, nodes_[em.root].corners, cells, x, n, rng, y);
  }
  // Bilinear interpolation of a leaf's corner hemispheres at (u, v) of its root.
  void interpolate(const RadiosityNode& leaf, const LeafGather& g, Vec2 uv, Rgb* out) const;
  // Adds the gathering list's stochastic estimate of the irradiance at point x
  // (unit normal n) into `incoming`: by direction bin of `node`'s frame when
  // `bins` is given (side-major), else one value per side of n.
  // `visible(normal, wd, y, root)` is the fraction of the light leaving y (a
  // point of an element of initial patch `root`) that reaches x along the unit
  // direction wd, arriving on x's side `normal`.
  template <typename Visible>
  void add_gathering(const RadiosityNode& node, const HemisphereBins* bins, const LeafGather& g, Vec3 x, Vec3 n,
                     Rgb* incoming, Rng& rng, Visible&& visible) const;
  // Draws `--gather-rays` points of every listed element a side of the plane
  // through x (normal n) that sees it, by the element's form factor toward
  // that side, and calls visit(side, side's normal, direction, point, the
  // element's root, its radiance toward x, that form factor).
  template <typename Visit>
  void sample_list(const LeafGather& g, Vec3 x, Vec3 n, Rng& rng, Visit&& visit) const;
  // What arrives at x (on its side `normal`) from y through the scene, passing
  // through initial patches `skip` and `root` (the ends' own).
  float scene_visibility(Vec3 x, Vec3 normal, Vec3 y, uint32_t skip, uint32_t root, GatherCounters& counters) const {
    return transmission(offset_ray_origin(x, normal, patches_.scale()), y, skip, root, counters.gathering);
  }
  // Outgoing radiance of a textured patch at level `level` toward -d, with the
  // transparency along d returned in `transparency`.
  Rgb shade_level(const RadiosityNode& node, const GatherTexture& tx, int level, Vec2 uv, Vec3 d,
                  const Rgb* incoming, float& transparency) const;
  // A sub-pixel's footprint on textured patch `patch` at `distance` along
  // `ray`, in tiles (grown by the slant, floored above 0).
  float footprint_tiles(uint32_t patch, float distance, const Ray& ray, float spread) const;
  Rgb shade_textured(uint32_t patch, const Hit& hit, const Ray& ray, float spread, int depth,
                     Rng& rng, GatherScratch& scratch) const;
  Rgb shade_virtual(uint32_t patch, const Ray& ray, float spread, int depth, Rng& rng,
                    GatherScratch& scratch) const;
  // The same through the slab of a tile of a quad or of a mesh triangle (virtual_tracing.h).
  template <typename Slab>
  Rgb shade_virtual(const Slab& slab, uint32_t patch, const Ray& ray, float spread, int depth, Rng& rng,
                    GatherScratch& scratch) const;
  // The initial patch a texture point of `slab` (over `patch`) lies over, and
  // (u, v) there, for its leaf.
  uint32_t patch_under(const QuadSlab& slab, uint32_t patch, Vec3 unwrapped, Vec2& uv) const;
  uint32_t patch_under(const TriangleSlab& slab, uint32_t patch, Vec3 unwrapped, Vec2& uv) const;
  Rgb shade_plain(uint32_t patch, const Hit& hit, const Ray& ray, Rng& rng, GatherScratch& scratch,
                  bool emission) const;
  // The slab top of a textured mesh triangle `ray` enters the micro-geometry
  // at before `hit` (the patch, or -1: none), at footprint `footprint`.
  int64_t entered_top(const Ray& ray, float spread, const Hit& hit, float& footprint) const;

  const Scene& scene_;
  const RadiositySolution& sol_;
  const PatchScene& patches_;
  const std::vector<RadiosityNode>& nodes_;
  const GatherOptions& options_;
  std::vector<GatherTexture> textures_;  // per scene texture (tables null where unused)
  std::vector<uint8_t> lit_;             // per initial patch: any outgoing radiance
  std::vector<float> spread_;            // per node: its children's spread of radiance
  float floor_irradiance_ = 0;           // the smallest reference irradiance of a leaf
  size_t max_bins_ = 1;
  size_t tracer_count_ = 0;  // distinct micro-geometry tracers (one per pack file)
  std::unique_ptr<std::atomic<LeafGather*>[]> cache_;
  // The slab tops of the textured mesh triangles that virtual ray tracing
  // reaches (each triangle raised by its texture's z_max plus the pad along
  // its normal), and per triangle its patch: a ray meeting one before any
  // patch enters the micro-geometry there, so a curved mesh's outline shows
  // the micro-geometry standing out of it. Null without such triangles.
  std::unique_ptr<RayScene> tops_;
  std::vector<uint32_t> top_patch_;
  mutable std::atomic<uint64_t> leaves_built_{0}, cache_bytes_{0}, list_total_{0}, list_max_{0},
      elements_total_{0}, build_ns_{0}, cells_total_{0};
};

template <typename Visit>
void Gatherer::sample_list(const LeafGather& g, Vec3 x, Vec3 n, Rng& rng, Visit&& visit) const {
  const int rays = std::max(options_.gather_rays, 1);
  for (uint32_t j : g.list) {
    const RadiosityNode& em = nodes_[j];
    const Vec3 centre = node_centroid(nodes_, em);
    const Vec3 away = x - centre;
    const Rgb l = sol_.radiance_toward(j, dot(away, em.normal) >= 0 ? 0 : 1, normalize(away));
    if (!(l.max_component() > 0)) continue;
    for (int side = 0; side < 2; ++side) {
      // The unoccluded part exactly (the form factor to the element, bounded
      // however near it is), rays to points of it drawn by their share of
      // that form factor.
      const Vec3 normal = side == 0 ? n : -n;
      ElementCells cells;
      element_cells(em, centre, x, normal, cells);
      const float ff = cells.total;
      if (!(ff > 0)) continue;
      for (int r = 0; r < rays; ++r) {
        Vec3 y;
        if (!point_by_form_factor(em, cells, x, normal, rng, y)) continue;
        visit(side, normal, normalize(y - x), y, em.root, l, ff);
      }
    }
  }
}

template <typename Visible>
void Gatherer::add_gathering(const RadiosityNode& node, const HemisphereBins* hb, const LeafGather& g, Vec3 x, Vec3 n,
                             Rgb* incoming, Rng& rng, Visible&& visible) const {
  const int rays = std::max(options_.gather_rays, 1);
  sample_list(g, x, n, rng, [&](int side, Vec3 normal, Vec3 wd, Vec3 y, uint32_t root, const Rgb& l, float ff) {
    const float v = visible(normal, wd, y, root);
    if (!(v > 0)) return;
    size_t slot = size_t(side);
    if (hb) {
      Vec3 local = to_local(node, wd);
      local.z = side == 0 ? std::fabs(local.z) : -std::fabs(local.z);
      slot = size_t(side) * size_t(node.bins) + size_t(hb->bin_of(local));
    }
    incoming[slot] += l * (kPi * ff * v / float(rays));
  });
}

}  // namespace loom::render
