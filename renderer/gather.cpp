#include "renderer/gather.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <numeric>
#include <optional>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/task_arena.h>

#include "common/bins.h"
#include "common/interrupt.h"
#include "common/periodic_tracer.h"
#include "common/progress.h"
#include "common/rng.h"
#include "formats/pack.h"
#include "renderer/camera.h"
#include "renderer/form_factor.h"
#include "renderer/path_tracer.h"
#include "renderer/quad_map.h"
#include "renderer/radiosity_internal.h"
#include "renderer/ray_offset.h"

namespace loom::render {

namespace {

constexpr int kTileSize = 16;
// Textured patches (or slabs) a camera ray may cross before it is cut.
constexpr int kMaxBehind = 32;
// Corners are sampled this far inside the leaf (fraction of its side), so that a
// corner on a hinge does not sit on the neighbouring wall.
constexpr float kCornerInset = 1e-3f;

struct Counters {
  uint64_t camera = 0, behind = 0, virtual_queries = 0, gathering = 0, vertex = 0;
};

// Which levels a texture was shaded at, weighted by sub-pixel.
struct TextureUse {
  std::vector<double> level_weight;
  double virtual_weight = 0;
  double samples = 0;
  float finest = std::numeric_limits<float>::infinity();  // footprint, tile units
};

// Per thread: scratch for the incoming hemispheres, counters, texture use.
struct Scratch {
  std::vector<Rgb> incoming;  // 2 B, B the largest bin count of any texture
  Counters counters;
  std::vector<TextureUse> use;
};

// Gathering cells split a leaf by a quadtree on a grid of 2^kMaxCellDepth
// finest cells a side; a cell is interpolated bilinearly between its corners.
constexpr int kMaxCellDepth = 3;
// An element is refined when what it brings times its children's spread of
// radiance exceeds this fraction of the leaf's eps-gather bound.
constexpr float kSpreadFraction = 0.05f;
struct GatherCell {
  int i = 0, j = 0, size = 0;         // grid position and side, in finest cells
  int32_t first_child = -1;           // four consecutive cells, (u, v) order
  std::array<size_t, 4> point{};      // its corners (0,0) (1,0) (1,1) (0,1), indices into values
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

// The affine map of a textured tile: world = origin + x X + y Y + z Z, with Z the
// quad's unit normal times the tile size (the explicit scene's placement).
struct TileFrame {
  Vec3 origin, x, y, z;
  Vec3 inv_x, inv_y, inv_z;  // rows of the inverse
  float size = 1;            // tile size, world units

  static TileFrame of(const RadiosityNode& root) {
    TileFrame f;
    f.origin = root.corners[0];
    f.x = root.corners[1] - root.corners[0];
    f.y = root.corners[3] - root.corners[0];
    f.size = std::sqrt(length(f.x) * length(f.y));
    f.z = root.normal * f.size;
    const Vec3 yz = cross(f.y, f.z), zx = cross(f.z, f.x), xy = cross(f.x, f.y);
    const float det = dot(f.x, yz);
    f.inv_x = yz / det;
    f.inv_y = zx / det;
    f.inv_z = xy / det;
    return f;
  }
  Vec3 to_tile_point(Vec3 p) const {
    const Vec3 d = p - origin;
    return {dot(inv_x, d), dot(inv_y, d), dot(inv_z, d)};
  }
  Vec3 to_tile_dir(Vec3 d) const { return {dot(inv_x, d), dot(inv_y, d), dot(inv_z, d)}; }
  Vec3 to_world_point(Vec3 t) const { return origin + x * t.x + y * t.y + z * t.z; }
  // Normals map by the cofactor matrix.
  Vec3 normal_to_world(Vec3 n) const {
    return normalize(cross(y, z) * n.x + cross(z, x) * n.y + cross(x, y) * n.z);
  }
};

}  // namespace

// One texture as the gathering reads it: the solver's tables plus, for virtual
// ray tracing, the periodic micro-geometry, its materials, shadow maps and F_i.
struct GatherTexture {
  const RadiosityTexture* tables = nullptr;
  std::string name;
  int levels = 1;  // levels used (from the top)
  std::shared_ptr<const PeriodicTracer> micro;  // shared by the textures of one pack
  ShadowMapView shadows;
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
      : scene_(scene), sol_(solution), nodes_(solution.nodes_), options_(options) {}
  ~Gatherer() {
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
  Rgb radiance(Ray ray, float spread, int depth, Rng& rng, Scratch& scratch) const;

  uint64_t leaves_built() const { return leaves_built_.load(); }
  uint64_t cache_bytes() const { return cache_bytes_.load(); }
  uint64_t list_total() const { return list_total_.load(); }
  uint64_t list_max() const { return list_max_.load(); }
  uint64_t elements_total() const { return elements_total_.load(); }
  uint64_t cells_total() const { return cells_total_.load(); }
  double build_seconds() const { return double(build_ns_.load()) * 1e-9; }

 private:
  const LeafGather& gathered(uint32_t id, Counters& counters) const;
  LeafGather build_leaf(uint32_t id, Counters& counters) const;
  // Irradiance on either side of leaf `n` at p (ray origins off either side)
  // from element j, with its visibility; raises ff_most to the largest form factor.
  void element_irradiance(const RadiosityNode& n, uint32_t j, Vec3 p, const Vec3 origin[2], Rng& rng,
                          Counters& counters, std::array<Rgb, 2>& e, float& ff_most) const;
  // Adds e into `out` (per bin of n's frame toward j's centre, or per side).
  void deposit(const RadiosityNode& n, uint32_t j, Vec3 p, const std::array<Rgb, 2>& e, Rgb* out) const;
  // Fraction of light from `to` reaching `from` (RadiositySolution::transmission),
  // passing through patches `skip_a` and `skip_b` (the ends' own).
  float transmission(Vec3 from, Vec3 to, uint32_t skip_a, uint32_t skip_b, uint64_t& rays) const;
  // A uniform point on node `e`.
  Vec3 point_on(const RadiosityNode& e, Rng& rng) const {
    const float v = rng.uniform();  // second coordinate first, as in every build (see rng.h)
    const float u = rng.uniform();
    const Vec2 uv = uniform_uv(e, u, v);
    return bilerp(nodes_[e.root].corners, uv.x, uv.y);
  }
  // A uniform point of the part of node `e` strictly in front of the plane
  // through x with normal n (the part a form factor clipped to that plane
  // sees), by rejection; false when a few tries find none (a sliver).
  bool point_in_front(const RadiosityNode& e, Vec3 x, Vec3 n, Rng& rng, Vec3& y) const {
    for (int attempt = 0; attempt < 16; ++attempt) {
      y = point_on(e, rng);
      if (dot(y - x, n) > 0) return true;
    }
    return false;
  }
  // Bilinear interpolation of a leaf's corner hemispheres at (u, v) of its root.
  void interpolate(const RadiosityNode& leaf, const LeafGather& g, Vec2 uv, Rgb* out) const;
  // Adds the gathering list's stochastic estimate of the irradiance at point x
  // (unit normal n) into `incoming`: by direction bin of `node`'s frame when
  // `bins` is given (side-major), else one value per side of n. `gate` may
  // zero a direction (self-shadowing).
  template <typename Gate>
  void add_gathering(const RadiosityNode& node, const HemisphereBins* bins, uint32_t skip, const LeafGather& g, Vec3 x,
                     Vec3 n, Rgb* incoming, Rng& rng, Counters& counters, Gate&& gate) const;
  // Outgoing radiance of a textured patch at level `level` toward -d, with the
  // transparency along d returned in `transparency`.
  Rgb shade_level(const RadiosityNode& node, const GatherTexture& tx, int level, Vec2 uv, Vec3 d,
                  const Rgb* incoming, float& transparency) const;
  Rgb shade_textured(uint32_t patch, const Hit& hit, const Ray& ray, float spread, int depth,
                     Rng& rng, Scratch& scratch) const;
  Rgb shade_virtual(uint32_t patch, const Ray& ray, float spread, int depth, Rng& rng,
                    Scratch& scratch) const;
  Rgb shade_plain(uint32_t patch, const Hit& hit, const Ray& ray, Rng& rng, Scratch& scratch) const;

  const Scene& scene_;
  const RadiositySolution& sol_;
  const std::vector<RadiosityNode>& nodes_;
  const GatherOptions& options_;
  std::vector<GatherTexture> textures_;  // per scene texture (tables null where unused)
  std::vector<uint8_t> lit_;             // per initial patch: any outgoing radiance
  std::vector<float> spread_;            // per node: its children's spread of radiance
  float floor_irradiance_ = 0;           // the smallest reference irradiance of a leaf
  size_t max_bins_ = 1;
  size_t tracer_count_ = 0;  // distinct micro-geometry tracers (one per pack file)
  std::unique_ptr<std::atomic<LeafGather*>[]> cache_;
  mutable std::atomic<uint64_t> leaves_built_{0}, cache_bytes_{0}, list_total_{0}, list_max_{0},
      elements_total_{0}, build_ns_{0}, cells_total_{0};
};

Status Gatherer::open() {
  const auto& list = sol_.textures_->list;
  std::map<const RadiosityTexture*, std::shared_ptr<const PeriodicTracer>> tracers;
  textures_.resize(scene_.textures.size());
  for (size_t i = 0; i < list.size() && i < textures_.size(); ++i) {
    if (!list[i]) continue;
    GatherTexture& t = textures_[i];
    t.tables = &*list[i];
    t.name = scene_.textures[i].name;
    t.levels = options_.levels > 0 ? std::min(options_.levels, t.tables->levels) : t.tables->levels;
    const int bins = t.tables->count;
    max_bins_ = std::max(max_bins_, size_t(bins));
    t.bin_solid_angle = float(t.tables->bins.solid_angle());
    // The bins are equal-area images of the unit square: a uniform grid of
    // points in a bin's square is uniform in its solid angle.
    constexpr int kGrid = 16;
    for (int s = 0; s < 2 * bins; ++s) {
      Vec3 sum(0, 0, 0);
      for (int a = 0; a < kGrid; ++a)
        for (int b = 0; b < kGrid; ++b)
          sum += t.tables->bins.sphere_direction(s, (float(a) + 0.5f) / kGrid, (float(b) + 0.5f) / kGrid);
      // Scaled so that its normal part is the bin's exact projected solid angle:
      // a flat micro-surface gets back exactly the irradiance the bin holds.
      const float proj = t.tables->proj[size_t(s % bins)];
      t.bin_vector.push_back(std::fabs(sum.z) > 0 ? sum * (proj / std::fabs(sum.z)) : sum);
      // A bin's cosine-weighted irradiance over its projected solid angle is its mean radiance.
      t.inv_proj.push_back(1.0f / t.tables->proj[size_t(s % bins)]);
    }
    const PackReader& pack = t.tables->pack;
    const PackHeader& h = pack.header();
    if (!options_.virtual_ray_tracing || h.triangle_count == 0 || !(h.z_max > h.z_min)) continue;
    auto vertices = pack.floats(BlobKind::kVertices);
    if (!vertices) return vertices.status();
    auto triangles = pack.u32s(BlobKind::kTriangles);
    if (!triangles) return triangles.status();
    auto face_materials = pack.u32s(BlobKind::kTriangleMaterials);
    if (!face_materials) return face_materials.status();
    auto materials = pack.floats(BlobKind::kMaterials);
    if (!materials) return materials.status();
    auto shadows = pack.shadow_maps();
    if (!shadows) return shadows.status();
    auto interreflection = pack.interreflection();
    if (!interreflection) return interreflection.status();
    std::vector<Vec3> positions;
    for (size_t k = 0; k + 2 < vertices->size(); k += 3)
      positions.emplace_back((*vertices)[k], (*vertices)[k + 1], (*vertices)[k + 2]);
    // Textures naming one pack share its mapping (the solver's) and its tracer.
    std::shared_ptr<const PeriodicTracer>& shared = tracers[t.tables];
    if (!shared) {
      auto tracer = PeriodicTracer::build(positions, *triangles, h.z_min, h.z_max);
      if (!tracer) return error("{}: {}", pack.path().string(), tracer.message());
      shared = std::make_shared<const PeriodicTracer>(std::move(tracer).value());
      ++tracer_count_;
    }
    t.micro = shared;
    t.shadows = *shadows;
    t.interreflection = *interreflection;
    // Index ranges were checked with the checksums (the pack was verified at open).
    for (uint32_t m : *face_materials) {
      const float* f = materials->data() + size_t(m) * kPackMaterialFloats;
      t.reflectance.emplace_back(f[0], f[1], f[2]);
      t.transmittance.emplace_back(f[3], f[4], f[5]);
    }
  }
  // Per node: the spread of its children's radiance (max - min over mean of
  // both sides' exitance), 0 for a leaf.
  spread_.assign(nodes_.size(), 0.0f);
  for (size_t i = 0; i < nodes_.size(); ++i) {
    const RadiosityNode& node = nodes_[i];
    if (node.first_child < 0) continue;
    float lo = std::numeric_limits<float>::infinity(), hi = 0, mean = 0;
    for (int c = 0; c < 4; ++c) {
      const RadiosityNode& child = nodes_[size_t(node.first_child) + size_t(c)];
      const float b = child.exitance[0].mean() + child.exitance[1].mean();
      lo = std::min(lo, b);
      hi = std::max(hi, b);
      mean += 0.25f * b;
    }
    spread_[i] = mean > 0 ? (hi - lo) / mean : 0.0f;
  }
  lit_.assign(sol_.patch_count(), 0);
  for (size_t p = 0; p < sol_.patch_count(); ++p)
    lit_[p] = (nodes_[p].exitance[0].max_component() > 0 || nodes_[p].exitance[1].max_component() > 0) ? 1 : 0;
  // A leaf in the dark compares its elements against a hundredth of the scene's
  // mean irradiance rather than against nearly nothing.
  double area = 0, sum = 0;
  for (const RadiosityNode& n : nodes_)
    if (n.first_child < 0) {
      area += double(n.area);
      sum += double(n.area) * double(n.irradiance[0].mean() + n.irradiance[1].mean());
    }
  floor_irradiance_ = area > 0 ? float(1e-2 * sum / area) : 0.0f;
  floor_irradiance_ = std::max(floor_irradiance_, 1e-20f);
  cache_ = std::make_unique<std::atomic<LeafGather*>[]>(nodes_.size());
  for (size_t i = 0; i < nodes_.size(); ++i) cache_[i].store(nullptr);
  return Status();
}

float Gatherer::transmission(Vec3 from, Vec3 to, uint32_t skip_a, uint32_t skip_b, uint64_t& rays) const {
  bool crossed = false;
  return sol_.transmission(from, to, [&](uint32_t root) { return root == skip_a || root == skip_b; }, true, crossed,
                           rays);
}

const LeafGather& Gatherer::gathered(uint32_t id, Counters& counters) const {
  LeafGather* have = cache_[id].load(std::memory_order_acquire);
  if (have) return *have;
  const auto start = std::chrono::steady_clock::now();
  auto built = std::make_unique<LeafGather>(build_leaf(id, counters));
  build_ns_ += uint64_t(std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - start)
                            .count());
  LeafGather* expected = nullptr;
  // Another thread may have built the same leaf meanwhile: the data is a pure
  // function of (leaf, seed), so either copy is the same; the first one stays.
  if (cache_[id].compare_exchange_strong(expected, built.get(), std::memory_order_acq_rel)) {
    ++leaves_built_;
    cache_bytes_ += built->bytes();
    cells_total_ += built->cells.size();
    list_total_ += built->list.size();
    elements_total_ += built->elements;
    uint64_t prev = list_max_.load();
    while (prev < built->list.size() && !list_max_.compare_exchange_weak(prev, built->list.size())) {
    }
    return *built.release();
  }
  return *expected;
}

void Gatherer::element_irradiance(const RadiosityNode& n, uint32_t j, Vec3 p, const Vec3 origin[2], Rng& rng,
                                  Counters& counters, std::array<Rgb, 2>& e, float& ff_most) const {
  const RadiosityNode& em = nodes_[j];
  const Vec3 centre = node_centroid(nodes_, em);
  const int rays = std::max(options_.vertex_rays, 1);
  e = {Rgb(0.0f), Rgb(0.0f)};
  for (int side = 0; side < 2; ++side) {
    const Vec3 normal = side == 0 ? n.normal : -n.normal;
    const float ff = point_polygon_form_factor(p, normal, em.corners);
    if (!(ff > 0)) continue;
    const Vec3 away = p - centre;
    const Rgb l = sol_.radiance_toward(j, dot(away, em.normal) >= 0 ? 0 : 1, normalize(away));
    if (!(l.max_component() > 0)) continue;
    // Visibility toward the part of the element the clipped form factor sees.
    float v = 0;
    for (int r = 0; r < rays; ++r) {
      Vec3 y;
      v += point_in_front(em, p, normal, rng, y) ? transmission(origin[side], y, n.root, em.root, counters.vertex)
                                                 : 1.0f;
    }
    e[size_t(side)] = l * (kPi * ff * v / float(rays));
    ff_most = std::max(ff_most, ff);
  }
}

void Gatherer::deposit(const RadiosityNode& n, uint32_t j, Vec3 p, const std::array<Rgb, 2>& e, Rgb* out) const {
  const RadiosityNode& em = nodes_[j];
  const Vec3 centre = node_centroid(nodes_, em);
  const HemisphereBins* hb = n.texture >= 0 ? &textures_[size_t(n.texture)].tables->bins : nullptr;
  for (int side = 0; side < 2; ++side) {
    const Rgb& value = e[size_t(side)];
    if (value.is_black()) continue;
    size_t slot = size_t(side);
    if (hb) {
      Vec3 local = to_local(n, normalize(centre - p));
      local.z = side == 0 ? std::fabs(local.z) : -std::fabs(local.z);
      slot = size_t(side) * size_t(n.bins) + size_t(hb->bin_of(local));
    }
    out[slot] += value;
  }
}

LeafGather Gatherer::build_leaf(uint32_t id, Counters& counters) const {
  const RadiosityNode& n = nodes_[id];
  const RadiosityNode& root = nodes_[n.root];
  const size_t per = 2 * size_t(n.bins);
  LeafGather g;
  g.per = per;
  Rng rng(options_.seed ^ 0x6761746865722121ULL, id);

  // (u, v) of the leaf at grid point (i, j) of its finest cells, a hair inside
  // its sides; the point there and ray origins off either side.
  const int grid = 1 << kMaxCellDepth;
  const float lo = kCornerInset, hi = 1 - kCornerInset;
  auto grid_uv = [&](int i, int j) {
    const float a = std::clamp(float(i) / float(grid), lo, hi), b = std::clamp(float(j) / float(grid), lo, hi);
    return Vec2{n.u0 + a * n.size, n.v0 + b * n.size};
  };
  auto place = [&](Vec2 uv, Vec3& p, Vec3 origin[2]) {
    p = bilerp(root.corners, uv.x, uv.y);
    origin[0] = offset_ray_origin(p, n.normal, sol_.scale_);
    origin[1] = offset_ray_origin(p, -n.normal, sol_.scale_);
  };

  // Elements: sample points are the four corners, then random points.
  const int points = 4 + options_.variance_points;
  std::vector<Vec3> p(static_cast<size_t>(points));
  std::vector<std::array<Vec3, 2>> origin(static_cast<size_t>(points));
  const int corner_grid[4][2] = {{0, 0}, {grid, 0}, {grid, grid}, {0, grid}};
  for (int k = 0; k < points; ++k) {
    Vec2 uv;
    if (k < 4) {
      uv = grid_uv(corner_grid[k][0], corner_grid[k][1]);
    } else {
      const float v = rng.uniform();  // second coordinate first, as in every build (see rng.h)
      const float u = rng.uniform();
      uv = uniform_uv(n, u, v);
    }
    place(uv, p[size_t(k)], origin[size_t(k)].data());
  }
  const float reference = std::max(n.irradiance[0].mean() + n.irradiance[1].mean(), floor_irradiance_);
  const float threshold = float(options_.eps_gather) * reference;
  const bool directional = n.texture >= 0;

  // Corner values (per bin) of the grid points evaluated so far, by grid index.
  const size_t grid_points = size_t(grid + 1) * size_t(grid + 1);
  std::vector<int32_t> point_of(grid_points, -1);
  auto grid_index = [&](int i, int j) { return size_t(j) * size_t(grid + 1) + size_t(i); };
  g.values.assign(4 * per, Rgb(0.0f));
  for (int k = 0; k < 4; ++k) point_of[grid_index(corner_grid[k][0], corner_grid[k][1])] = k;

  std::vector<uint32_t> stored;  // elements interpolated from the corners
  std::vector<uint32_t> stack;
  for (size_t j = sol_.patch_count(); j-- > 0;)
    if (j != n.root && lit_[j]) stack.push_back(uint32_t(j));
  std::vector<std::array<Rgb, 2>> e(static_cast<size_t>(points));
  while (!stack.empty()) {
    const uint32_t j = stack.back();
    stack.pop_back();
    float most = 0, least = std::numeric_limits<float>::infinity(), ff_most = 0;
    for (int k = 0; k < points; ++k) {
      element_irradiance(n, j, p[size_t(k)], origin[size_t(k)].data(), rng, counters, e[size_t(k)], ff_most);
      const float total = e[size_t(k)][0].mean() + e[size_t(k)][1].mean();
      most = std::max(most, total);
      least = std::min(least, total);
    }
    ++g.elements;
    if (!(most > 0)) continue;
    // Big contributors, and for a directional receiver elements wider than a
    // few of its bins, are replaced by their children.
    const RadiosityNode& em = nodes_[j];
    const bool wide = directional && ff_most > 4.0f / float(n.bins) && most > 0.1f * threshold;
    // An element read by its mean radiance errs by up to its children's spread
    // of radiance times what it brings (a lamp's bright spot on a big floor
    // element, seen at a better angle than the element's dark part).
    const bool uneven = most * spread_[j] > kSpreadFraction * threshold;
    if (em.first_child >= 0 && g.elements < uint32_t(kMaxGatherElements) && (most > threshold || wide || uneven)) {
      for (int c = 3; c >= 0; --c) stack.push_back(uint32_t(em.first_child + c));
      continue;
    }
    if (most - least > threshold) {
      g.list.push_back(j);
      continue;
    }
    stored.push_back(j);
    for (int k = 0; k < 4; ++k) deposit(n, j, p[size_t(k)], e[size_t(k)], &g.values[size_t(k) * per]);
  }

  // Gathering cells: a cell whose stored light at its centre departs from the
  // mean of its corners by more than the threshold (an occluder's shadow, a
  // wall's edge crossing the leaf) is split in four, down to kMaxCellDepth.
  auto evaluate = [&](int i, int j) -> size_t {
    int32_t& slot = point_of[grid_index(i, j)];
    if (slot >= 0) return size_t(slot);
    slot = int32_t(g.values.size() / per);
    g.values.resize(g.values.size() + per, Rgb(0.0f));
    Vec3 q, o[2];
    place(grid_uv(i, j), q, o);
    std::array<Rgb, 2> value;
    float unused = 0;
    for (uint32_t el : stored) {
      element_irradiance(n, el, q, o, rng, counters, value, unused);
      deposit(n, el, q, value, &g.values[size_t(slot) * per]);
    }
    return size_t(slot);
  };
  auto total_at = [&](size_t point) {
    float t = 0;
    for (size_t b = 0; b < per; ++b) t += g.values[point * per + b].mean();
    return t;
  };
  // Cells are kept to a few MiB a leaf for packs with many bins.
  const int depth = per <= 512 ? kMaxCellDepth : (per <= 2048 ? 1 : 0);
  const int smallest = grid >> depth;
  g.cells.push_back(GatherCell{0, 0, grid, -1, {0, 1, 2, 3}});
  for (size_t c = 0; c < g.cells.size(); ++c) {
    const GatherCell cell = g.cells[c];
    if (cell.size <= smallest || stored.empty()) continue;
    const int h = cell.size / 2;
    const size_t centre = evaluate(cell.i + h, cell.j + h);
    float corners = 0;
    for (size_t k : cell.point) corners += total_at(k);
    if (!(std::fabs(total_at(centre) - 0.25f * corners) > threshold)) continue;
    const size_t bottom = evaluate(cell.i + h, cell.j), top = evaluate(cell.i + h, cell.j + cell.size);
    const size_t left = evaluate(cell.i, cell.j + h), right = evaluate(cell.i + cell.size, cell.j + h);
    g.cells[c].first_child = int32_t(g.cells.size());
    const auto& q = cell.point;  // (0,0) (1,0) (1,1) (0,1)
    g.cells.push_back(GatherCell{cell.i, cell.j, h, -1, {q[0], bottom, centre, left}});
    g.cells.push_back(GatherCell{cell.i + h, cell.j, h, -1, {bottom, q[1], right, centre}});
    g.cells.push_back(GatherCell{cell.i, cell.j + h, h, -1, {left, centre, top, q[3]}});
    g.cells.push_back(GatherCell{cell.i + h, cell.j + h, h, -1, {centre, right, q[2], top}});
  }
  return g;
}

void Gatherer::interpolate(const RadiosityNode& leaf, const LeafGather& g, Vec2 uv, Rgb* out) const {
  const int grid = 1 << kMaxCellDepth;
  const float gu = std::clamp((uv.x - leaf.u0) / leaf.size, 0.0f, 1.0f) * float(grid);
  const float gv = std::clamp((uv.y - leaf.v0) / leaf.size, 0.0f, 1.0f) * float(grid);
  const GatherCell* cell = &g.cells[0];
  while (cell->first_child >= 0) {
    const int h = cell->size / 2;
    const int child = (gu >= float(cell->i + h) ? 1 : 0) + (gv >= float(cell->j + h) ? 2 : 0);
    cell = &g.cells[size_t(cell->first_child) + size_t(child)];
  }
  const float s = std::clamp((gu - float(cell->i)) / float(cell->size), 0.0f, 1.0f);
  const float t = std::clamp((gv - float(cell->j)) / float(cell->size), 0.0f, 1.0f);
  const float w[4] = {(1 - s) * (1 - t), s * (1 - t), s * t, (1 - s) * t};
  const size_t per = g.per;
  const Rgb* c0 = &g.values[cell->point[0] * per];
  const Rgb* c1 = &g.values[cell->point[1] * per];
  const Rgb* c2 = &g.values[cell->point[2] * per];
  const Rgb* c3 = &g.values[cell->point[3] * per];
  for (size_t b = 0; b < per; ++b) out[b] = c0[b] * w[0] + c1[b] * w[1] + c2[b] * w[2] + c3[b] * w[3];
}

template <typename Gate>
void Gatherer::add_gathering(const RadiosityNode& node, const HemisphereBins* hb, uint32_t skip, const LeafGather& g,
                             Vec3 x, Vec3 n, Rgb* incoming, Rng& rng, Counters& counters, Gate&& gate) const {
  const int rays = std::max(options_.gather_rays, 1);
  for (uint32_t j : g.list) {
    const RadiosityNode& em = nodes_[j];
    const Vec3 centre = node_centroid(nodes_, em);
    const Vec3 away = x - centre;
    const Rgb l = sol_.radiance_toward(j, dot(away, em.normal) >= 0 ? 0 : 1, normalize(away));
    if (!(l.max_component() > 0)) continue;
    for (int side = 0; side < 2; ++side) {
      // The unoccluded part exactly (the form factor to the element, bounded
      // however near it is), its visibility by rays to random points of it.
      const Vec3 normal = side == 0 ? n : -n;
      const float ff = point_polygon_form_factor(x, normal, em.corners);
      if (!(ff > 0)) continue;
      const Vec3 from = offset_ray_origin(x, normal, sol_.scale_);
      for (int r = 0; r < rays; ++r) {
        Vec3 y;
        if (!point_in_front(em, x, normal, rng, y)) continue;
        const Vec3 wd = normalize(y - x);
        if (!gate(wd)) continue;
        const float v = transmission(from, y, skip, em.root, counters.gathering);
        if (!(v > 0)) continue;
        size_t slot = size_t(side);
        if (hb) {
          Vec3 local = to_local(node, wd);
          local.z = side == 0 ? std::fabs(local.z) : -std::fabs(local.z);
          slot = size_t(side) * size_t(node.bins) + size_t(hb->bin_of(local));
        }
        incoming[slot] += l * (kPi * ff * v / float(rays));
      }
    }
  }
}

Rgb Gatherer::shade_level(const RadiosityNode& node, const GatherTexture& tx, int level, Vec2 uv, Vec3 d,
                          const Rgb* incoming, float& transparency) const {
  const RadiosityTexture& t = *tx.tables;
  const size_t b = size_t(t.count);
  Side view_side;
  const int out = t.bins.bin_of(to_local(node, -d), &view_side);
  const auto sv = size_t(view_side), so = 1 - sv;
  const size_t cell = t.cell(level, uv.x, uv.y);
  const float* brdf = t.brdf[sv][size_t(level)] + cell * b * b * 3;
  const float* btdf = t.btdf[so][size_t(level)] + cell * b * b * 3;
  Rgb l(0.0f);
  const Rgb* in_same = incoming + sv * b;
  const Rgb* in_other = incoming + so * b;
  for (size_t i = 0; i < b; ++i) {
    const float* f = brdf + (i * b + size_t(out)) * 3;
    const float* g = btdf + (i * b + size_t(out)) * 3;
    l += Rgb(f[0], f[1], f[2]) * in_same[i] + Rgb(g[0], g[1], g[2]) * in_other[i];
  }
  Side behind;
  const int bin = t.bins.bin_of(to_local(node, d), &behind);
  transparency = t.transparency[size_t(behind)][size_t(level)][cell * b + size_t(bin)];
  return l;
}

Rgb Gatherer::shade_textured(uint32_t patch, const Hit& hit, const Ray& ray, float spread, int depth,
                             Rng& rng, Scratch& scratch) const {
  const RadiosityNode& root = nodes_[patch];
  const GatherTexture& tx = textures_[size_t(root.texture)];
  TextureUse& use = scratch.use[size_t(root.texture)];
  const Vec2 uv = sol_.hit_uv(hit, ray);
  const float distance = hit.t;
  const float cosine = std::max(std::fabs(dot(root.normal, ray.dir)), 0.02f);
  const float tile_size = std::sqrt(length(root.corners[1] - root.corners[0]) * length(root.corners[3] - root.corners[0]));
  const float footprint = std::max(distance * spread / std::sqrt(cosine) / tile_size, 1e-12f);
  const float lambda = std::log2(1.0f / footprint);
  const int bottom = tx.levels - 1;
  use.samples += 1;
  use.finest = std::min(use.finest, footprint);

  // Below the pyramid: virtual ray tracing, entered stochastically across the
  // transition [bottom, bottom + 1) so that its mean blends into the bottom level.
  if (tx.micro && lambda > float(bottom)) {
    const float w = std::min(lambda - float(bottom), 1.0f);
    if (w >= 1.0f || rng.uniform() < w) {
      use.virtual_weight += 1;
      return shade_virtual(patch, ray, spread, depth, rng, scratch);
    }
  }
  int l0 = std::clamp(int(std::floor(lambda)), 0, bottom);
  float f = std::clamp(lambda - float(l0), 0.0f, 1.0f);
  if (l0 == bottom) f = 0;

  const uint32_t leaf_id = sol_.leaf_at(patch, uv.x, uv.y);
  const RadiosityNode& leaf = nodes_[leaf_id];
  const LeafGather& g = gathered(leaf_id, scratch.counters);
  Rgb* incoming = scratch.incoming.data();
  interpolate(leaf, g, uv, incoming);
  const Vec3 x = ray.origin + ray.dir * hit.t;
  add_gathering(leaf, &tx.tables->bins, patch, g, x, leaf.normal, incoming, rng, scratch.counters,
                [](Vec3) { return true; });

  float t0 = 0, t1 = 0;
  Rgb l = shade_level(leaf, tx, l0, uv, ray.dir, incoming, t0) * (1 - f);
  use.level_weight[size_t(l0)] += double(1 - f);
  if (f > 0) {
    l += shade_level(leaf, tx, l0 + 1, uv, ray.dir, incoming, t1) * f;
    use.level_weight[size_t(l0) + 1] += double(f);
  }
  const float transparency = t0 * (1 - f) + t1 * f;
  if (transparency > 1e-4f && depth + 1 < kMaxBehind) {
    Ray behind = ray;
    behind.tmin = hit.t + 1e-5f * sol_.scale_;
    behind.tmax = std::numeric_limits<float>::infinity();
    ++scratch.counters.behind;
    l += radiance(behind, spread, depth + 1, rng, scratch) * transparency;
  }
  return l;
}

Rgb Gatherer::shade_virtual(uint32_t patch, const Ray& ray, float spread, int depth,
                            Rng& rng, Scratch& scratch) const {
  const RadiosityNode& root = nodes_[patch];
  const GatherTexture& tx = textures_[size_t(root.texture)];
  const PeriodicTracer& micro = *tx.micro;
  const TileFrame frame = TileFrame::of(root);
  const Vec3 o = frame.to_tile_point(ray.origin);
  const Vec3 d_tile = frame.to_tile_dir(ray.dir);
  const float scale = length(d_tile);  // tile units per world unit along the ray
  if (!(scale > 0) || d_tile.z == 0) return Rgb(0.0f);
  const Vec3 d = d_tile / scale;
  // Enter the slab where the ray reaches its top (from the front) or bottom
  // (from the back), or where it starts if it starts inside.
  const float entry_z = d.z < 0 ? micro.z_max() : micro.z_min();
  const float t_entry = std::max((entry_z - o.z) / d_tile.z, std::max(ray.tmin, 0.0f));
  const Vec3 start = o + d_tile * t_entry;
  const PeriodicHit h = micro.trace(start, d);
  scratch.counters.virtual_queries += h.queries;
  const float t_world = t_entry + h.distance / scale;
  if (h.end == TraceEnd::kHit) {
    const Vec3 unwrapped = start + d * h.distance;
    const Vec3 x = frame.to_world_point(unwrapped);
    // The tile (of this quad) the hit lies over, and (u, v) there.
    uint32_t over = patch;
    float u = unwrapped.x - std::floor(unwrapped.x), v = unwrapped.y - std::floor(unwrapped.y);
    const int step_u = int(std::floor(unwrapped.x)), step_v = int(std::floor(unwrapped.y));
    if (step_u != 0 || step_v != 0) {
      const auto& nb = sol_.neighbours_;
      int32_t q = int32_t(patch);
      if (std::abs(step_u) == 1 && q >= 0 && size_t(q) < nb.size()) q = nb[size_t(q)][step_u < 0 ? 0 : 1];
      if (std::abs(step_u) > 1) q = -1;
      if (std::abs(step_v) == 1 && q >= 0 && size_t(q) < nb.size()) q = nb[size_t(q)][step_v < 0 ? 2 : 3];
      if (std::abs(step_v) > 1) q = -1;
      if (q >= 0) {
        over = uint32_t(q);
      } else {
        u = std::clamp(unwrapped.x, 0.0f, 1.0f);
        v = std::clamp(unwrapped.y, 0.0f, 1.0f);
      }
    }
    const uint32_t leaf_id = sol_.leaf_at(over, u, v);
    const RadiosityNode& leaf = nodes_[leaf_id];
    const LeafGather& g = gathered(leaf_id, scratch.counters);
    Rgb* incoming = scratch.incoming.data();
    interpolate(leaf, g, {u, v}, incoming);
    // The micro-surface's side facing the viewer, in the tile's orthonormal frame.
    const Vec3 n_world = frame.normal_to_world(h.normal);
    const bool front_seen = dot(n_world, ray.dir) < 0;
    const Vec3 facing = front_seen ? n_world : -n_world;
    const uint32_t tri = h.triangle;
    const bool shadows = options_.self_shadow && tx.shadows.patch_count() > tri;
    const HemisphereBins& hb = tx.tables->bins;
    // The gathering list at the micro-surface itself: facing side [0], far side [1].
    Rgb listed[2];
    add_gathering(leaf, nullptr, over, g, x, facing, listed, rng, scratch.counters, [&](Vec3 wd) {
      return !shadows || tx.shadows.unoccluded(tri, hb.sphere_bin_of(to_local(leaf, wd)));
    });
    const Vec3 facing_local = to_local(leaf, facing);
    const Rgb rho = tx.reflectance[tri] * kInvPi, tau = tx.transmittance[tri] * kInvPi;
    const bool fi = options_.interreflection && front_seen && tx.interreflection.patch_count() > tri;
    const auto sphere = 2 * size_t(tx.tables->count);
    const uint64_t* bits = shadows ? tx.shadows.words().data() + size_t(tri) * tx.shadows.words_per_patch() : nullptr;
    const float* f = fi ? tx.interreflection.data().data() + size_t(tri) * sphere * 3 : nullptr;
    // Sums over the incoming bins of the mean radiance times the bin's
    // cosine-weighted solid angle on the micro-surface's facing side and on its
    // far side (exact for a bin wholly on one side), and times the bin's solid
    // angle by F_i (which is per unit irradiance on a plane facing the bin).
    Rgb lit(0.0f), behind(0.0f), inter(0.0f);
    const float omega = tx.bin_solid_angle;
    for (size_t s = 0; s < sphere; ++s) {
      const Rgb& e = incoming[s];
      if (e.is_black()) continue;
      if (bits && !((bits[s / 64] >> (s % 64)) & 1u)) continue;
      const Rgb radiance = e * tx.inv_proj[s];
      const float c = dot(facing_local, tx.bin_vector[s]);
      if (c > 0)
        lit += radiance * c;
      else
        behind += radiance * -c;
      if (f) inter += radiance * Rgb(f[3 * s], f[3 * s + 1], f[3 * s + 2]) * omega;
    }
    const Rgb l = rho * (listed[0] + lit) + tau * (listed[1] + behind) + inter;
    return l;
  }
  const bool through = (d.z < 0 && h.end == TraceEnd::kExitBack) || (d.z > 0 && h.end == TraceEnd::kExitFront);
  if (!through || depth + 1 >= kMaxBehind) return Rgb(0.0f);
  Ray behind = ray;
  behind.tmin = t_world + 1e-5f * sol_.scale_;
  behind.tmax = std::numeric_limits<float>::infinity();
  ++scratch.counters.behind;
  return radiance(behind, spread, depth + 1, rng, scratch);
}

Rgb Gatherer::shade_plain(uint32_t patch, const Hit& hit, const Ray& ray, Rng& rng, Scratch& scratch) const {
  const Vec2 uv = sol_.hit_uv(hit, ray);
  const uint32_t leaf_id = sol_.leaf_at(patch, uv.x, uv.y);
  const RadiosityNode& leaf = nodes_[leaf_id];
  const LeafGather& g = gathered(leaf_id, scratch.counters);
  Rgb incoming[2];
  interpolate(leaf, g, uv, incoming);
  const Vec3 x = ray.origin + ray.dir * hit.t;
  add_gathering(leaf, nullptr, patch, g, x, leaf.normal, incoming, rng, scratch.counters, [](Vec3) { return true; });
  const int side = dot(leaf.normal, ray.dir) < 0 ? 0 : 1;
  Rgb l = (leaf.albedo * incoming[side] + leaf.transmittance * incoming[1 - side]) * kInvPi;
  if (side == 0) l += nodes_[patch].emitted_exitance * kInvPi;
  return l;
}

Rgb Gatherer::radiance(Ray ray, float spread, int depth, Rng& rng, Scratch& scratch) const {
  const Hit hit = sol_.patch_rays_->intersect(ray);
  if (!hit.valid()) return Rgb(0.0f);
  const uint32_t patch = sol_.prim_patch_[hit.prim_id];
  if (nodes_[patch].texture >= 0) return shade_textured(patch, hit, ray, spread, depth, rng, scratch);
  return shade_plain(patch, hit, ray, rng, scratch);
}

Result<Image> render_gather(const Scene& scene, const RadiositySolution& solution, const GatherOptions& options,
                            Stats& stats) {
  const int width = options.width > 0 ? options.width : scene.camera.width;
  const int height = options.height > 0 ? options.height : scene.camera.height;
  LOOM_RETURN_IF_ERROR(
      check_image_options(options.width, options.height, width, height, options.spp, options.threads));
  if (!(options.eps_gather > 0) || !(options.eps_gather <= 1e6))
    return error("--eps-gather {} is out of range; expected a positive number up to 1e6", options.eps_gather);
  if (options.gather_rays < 1 || options.gather_rays > kMaxGatherRays)
    return error("--gather-rays {} is out of range; expected 1..{}", options.gather_rays, kMaxGatherRays);
  if (options.vertex_rays < 1 || options.vertex_rays > kMaxVertexRays)
    return error("vertex rays {} out of range; expected 1..{}", options.vertex_rays, kMaxVertexRays);
  if (options.variance_points < 0 || options.variance_points > kMaxVariancePoints)
    return error("variance points {} out of range; expected 0..{}", options.variance_points, kMaxVariancePoints);
  if (options.levels < 0 || options.levels > kPackMaxLevels)
    return error("--levels {} is out of range; expected 0 (all) ..{}", options.levels, kPackMaxLevels);
  if (solution.patch_count() > options.max_patches)
    return error("the scene has {} initial patches, more than the {} final gathering handles (each leaf gathers "
                 "from every initial patch); render it with --method radiosity or --method path",
                 solution.patch_count(), options.max_patches);

  const Timer setup;
  Gatherer gatherer(scene, solution, options);
  LOOM_RETURN_IF_ERROR(gatherer.open());
  stats.set("time/gather/setup_s", setup.seconds());

  const PinholeCamera camera(scene.camera, width, height);
  // A sub-pixel's footprint per unit distance: the pixel's angle (at the image
  // centre) over the square root of the sub-pixels per pixel.
  const float pixel_angle = 2.0f * std::tan(0.5f * scene.camera.fov_y_deg * kPi / 180.0f) / float(height);
  const float spread = pixel_angle / std::sqrt(float(options.spp));
  const int grid = std::max(1, int(std::lround(std::sqrt(double(options.spp)))));
  const bool square = grid * grid == options.spp;

  Image image(width, height);
  const int tiles_x = (width + kTileSize - 1) / kTileSize, tiles_y = (height + kTileSize - 1) / kTileSize;
  const int tile_count = tiles_x * tiles_y;
  Progress progress("gathering", uint64_t(tile_count), options.progress && Progress::stderr_is_terminal());
  tbb::enumerable_thread_specific<Scratch> scratch_of([&] {
    Scratch s;
    s.incoming.assign(2 * gatherer.max_bins(), Rgb(0.0f));
    s.use.resize(gatherer.texture_count());
    for (size_t t = 0; t < gatherer.texture_count(); ++t)
      s.use[t].level_weight.assign(size_t(std::max(gatherer.texture(t).levels, 1)), 0.0);
    return s;
  });
  const Timer timer;
  tbb::task_arena arena(options.threads > 0 ? options.threads : tbb::task_arena::automatic);
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<int>(0, tile_count), [&](const tbb::blocked_range<int>& range) {
      enable_flush_denormals();
      Scratch& scratch = scratch_of.local();
      for (int tile = range.begin(); tile != range.end() && !interrupted(); ++tile) {
        const int x0 = (tile % tiles_x) * kTileSize, y0 = (tile / tiles_x) * kTileSize;
        const int x1 = std::min(x0 + kTileSize, width), y1 = std::min(y0 + kTileSize, height);
        // A stop is polled per pixel row (one relaxed load), then the rest is skipped.
        for (int y = y0; y < y1 && !interrupted(); ++y)
          for (int x = x0; x < x1; ++x) {
            Rng rng(options.seed, uint64_t(y) * uint64_t(width) + uint64_t(x));
            Rgb sum(0.0f);
            for (int s = 0; s < options.spp; ++s) {
              if ((s & 255) == 255 && interrupted()) break;  // a pixel of very many samples
              // Stratified on a grid when spp is a square, independent otherwise.
              float jx = rng.uniform(), jy = rng.uniform();
              if (square) {
                const int cell_x = s % grid, cell_y = s / grid;
                jx = (float(cell_x) + jx) / float(grid);
                jy = (float(cell_y) + jy) / float(grid);
              }
              const Ray ray = camera.ray(float(x) + std::min(jx, 0x1.fffffep-1f), float(y) + std::min(jy, 0x1.fffffep-1f));
              ++scratch.counters.camera;
              const Rgb value = gatherer.radiance(ray, spread, 0, rng, scratch);
              if (is_finite(value)) sum += Rgb(std::max(value.r, 0.0f), std::max(value.g, 0.0f), std::max(value.b, 0.0f));
            }
            image.at(x, y) = sum / float(options.spp);
          }
        progress.advance();
      }
    });
  });
  progress.finish();
  if (interrupted()) return interrupted_status();
  const double seconds = timer.seconds();

  Counters total;
  std::vector<TextureUse> use(gatherer.texture_count());
  for (size_t t = 0; t < use.size(); ++t) use[t].level_weight.assign(size_t(std::max(gatherer.texture(t).levels, 1)), 0.0);
  for (const Scratch& s : scratch_of) {
    total.camera += s.counters.camera;
    total.behind += s.counters.behind;
    total.virtual_queries += s.counters.virtual_queries;
    total.gathering += s.counters.gathering;
    total.vertex += s.counters.vertex;
    for (size_t t = 0; t < use.size(); ++t) {
      for (size_t l = 0; l < use[t].level_weight.size(); ++l) use[t].level_weight[l] += s.use[t].level_weight[l];
      use[t].virtual_weight += s.use[t].virtual_weight;
      use[t].samples += s.use[t].samples;
      use[t].finest = std::min(use[t].finest, s.use[t].finest);
    }
  }
  const uint64_t rays = total.camera + total.behind + total.virtual_queries + total.gathering + total.vertex;
  stats.set("time/gather/render_s", seconds);
  stats.set("time/gather/leaf_build_thread_s", gatherer.build_seconds());
  stats.set("rays/gather/camera", total.camera);
  stats.set("rays/gather/behind", total.behind);
  stats.set("rays/gather/virtual_queries", total.virtual_queries);
  stats.set("rays/gather/gathering", total.gathering);
  stats.set("rays/gather/vertex", total.vertex);
  stats.set("rays/total", rays);
  stats.set("rays_per_second", seconds > 0 ? double(rays) / seconds : 0.0);
  stats.set("samples/per_pixel", options.spp);
  stats.set("image/width", width);
  stats.set("image/height", height);
  const uint64_t built = gatherer.leaves_built();
  stats.set("gather/leaves_built", built);
  stats.set("gather/list_elements/mean", built ? double(gatherer.list_total()) / double(built) : 0.0);
  stats.set("gather/list_elements/max", gatherer.list_max());
  stats.set("gather/elements/mean", built ? double(gatherer.elements_total()) / double(built) : 0.0);
  stats.set("gather/cells/mean", built ? double(gatherer.cells_total()) / double(built) : 0.0);
  stats.set("memory/gather/cache_bytes", gatherer.cache_bytes());
  stats.set("memory/gather/micro_tracers", gatherer.tracer_count());
  for (size_t t = 0; t < use.size(); ++t) {
    const GatherTexture& tx = gatherer.texture(t);
    if (!tx.tables || use[t].samples == 0) continue;
    const std::string key = "gather/textures/" + tx.name + "/";
    int needed = 0;
    for (size_t l = 0; l < use[t].level_weight.size(); ++l) {
      stats.set(key + "level_weight/" + std::to_string(l), use[t].level_weight[l] / use[t].samples);
      if (use[t].level_weight[l] > 0) needed = int(l) + 1;
    }
    stats.set(key + "virtual_weight", use[t].virtual_weight / use[t].samples);
    stats.set(key + "finest_footprint_tiles", double(use[t].finest));
    // The levels a bake for this view needs: those it read, where virtual ray
    // tracing takes over below (a pack has at least one level); without
    // micro-geometry, down to the cell the finest footprint matches.
    const int finest_level = int(std::ceil(std::log2(1.0 / std::max(double(use[t].finest), 1e-12))));
    stats.set(key + "levels_used", needed);
    stats.set(key + "levels_needed", tx.micro ? std::max(needed, 1) : std::clamp(finest_level + 1, 1, kPackMaxLevels));
    stats.set(key + "virtual_ray_tracing", tx.micro != nullptr);
  }
  return image;
}

}  // namespace loom::render
