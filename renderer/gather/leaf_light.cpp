// Final gathering, the per-leaf incoming light (paper §5): the first time a
// ray lands on a leaf of the radiosity hierarchy, its incoming irradiance per
// direction bin is gathered at the corners of a small quadtree of gathering
// cells from the solution's elements, refined from the initial patches by the
// eps_gather bound; elements whose contribution varies too much across the
// leaf's sample points go to its gathering list, traced stochastically at
// every shading point (add_gathering, renderer/gather/gatherer.h). The result
// is a pure function of (leaf, seed), published with an atomic pointer.
#include <algorithm>
#include <chrono>

#include "renderer/gather/gatherer.h"

namespace loom::render {

const LeafGather& Gatherer::gathered(uint32_t id, GatherCounters& counters) const {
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
                                  GatherCounters& counters, std::array<Rgb, 2>& e, float& ff_most) const {
  const RadiosityNode& em = nodes_[j];
  const Vec3 centre = node_centroid(nodes_, em);
  const int rays = std::max(options_.vertex_rays, 1);
  e = {Rgb(0.0f), Rgb(0.0f)};
  for (int side = 0; side < 2; ++side) {
    const Vec3 normal = side == 0 ? n.normal : -n.normal;
    ElementCells cells;
    element_cells(em, centre, p, normal, cells);
    const float ff = cells.total;
    if (!(ff > 0)) continue;
    const Vec3 away = p - centre;
    const Rgb l = sol_.radiance_toward(j, dot(away, em.normal) >= 0 ? 0 : 1, normalize(away));
    if (!(l.max_component() > 0)) continue;
    // Visibility toward the part of the element the clipped form factor sees.
    float v = 0;
    for (int r = 0; r < rays; ++r) {
      Vec3 y;
      v += point_by_form_factor(em, cells, p, normal, rng, y)
               ? transmission(origin[side], y, n.root, em.root, counters.vertex)
               : 1.0f;
    }
    // An element with children is read through them, each its own radiance
    // times its own form factor: its mean radiance would miss that the part
    // nearest the point (the most of its form factor) may be darker or
    // brighter than the rest (a wall's corner seen from the next wall). The
    // visibility stays the element's.
    Rgb brought = l * ff;
    if (em.first_child >= 0) {
      brought = Rgb(0.0f);
      for (int c = 0; c < 4; ++c) {
        const auto child = uint32_t(em.first_child + c);
        const RadiosityNode& cn = nodes_[child];
        const float fc = point_polygon_form_factor(p, normal, cn.corners);
        if (!(fc > 0)) continue;
        const Vec3 from_child = p - node_centroid(nodes_, cn);
        brought += sol_.radiance_toward(child, dot(from_child, cn.normal) >= 0 ? 0 : 1, normalize(from_child)) * fc;
      }
    }
    e[size_t(side)] = brought * (kPi * v / float(rays));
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

LeafGather Gatherer::build_leaf(uint32_t id, GatherCounters& counters) const {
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
    origin[0] = offset_ray_origin(p, n.normal, patches_.scale());
    origin[1] = offset_ray_origin(p, -n.normal, patches_.scale());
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
    // Emitters seen by a textured leaf are traced from every shading point
    // (next-event estimation): binned, their light would reach the micro-
    // geometry from its bin's whole solid angle rather than from where they
    // are, which at grazing angles shadows it wrongly. Those that bring less
    // than kListEmitterFraction of the bound are binned as before, so that an
    // emitting mesh of many small triangles does not cost a ray per triangle.
    if (directional && j < sol_.patch_count() && !nodes_[j].emitted_exitance.is_black() &&
        most > kListEmitterFraction * threshold) {
      g.list.push_back(j);
      continue;
    }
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
  const int depth = per <= 2 ? kMaxCellDepth : per <= 512 ? kTexturedCellDepth : (per <= 2048 ? 1 : 0);
  const int smallest = grid >> depth;
  g.cells.push_back(GatherCell{0, 0, grid, -1, {0, 1, 2, 3}});
  for (size_t c = 0; c < g.cells.size(); ++c) {
    const GatherCell cell = g.cells[c];
    if (cell.size <= smallest || stored.empty()) continue;
    const int h = cell.size / 2;
    const size_t centre = evaluate(cell.i + h, cell.j + h);
    float corners = 0;
    for (size_t k : cell.point) corners += total_at(k);
    if (!(std::fabs(total_at(centre) - 0.25f * corners) > threshold)) {
      g.cells[c].centre = int64_t(centre);
      continue;
    }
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
  if (cell->centre < 0) return;
  // The centre's departure from the corners' mean, by the bubble (GatherCell::centre).
  const Rgb* cc = &g.values[size_t(cell->centre) * per];
  const float bubble = 16.0f * s * (1 - s) * t * (1 - t);
  for (size_t b = 0; b < per; ++b) {
    const Rgb v = out[b] + (cc[b] - (c0[b] + c1[b] + c2[b] + c3[b]) * 0.25f) * bubble;
    out[b] = Rgb(std::max(v.r, 0.0f), std::max(v.g, 0.0f), std::max(v.b, 0.0f));
  }
}

}  // namespace loom::render
