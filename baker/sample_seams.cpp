// Seam measurement and boundary refinement of a clipped sample (see
// sample_seams.h). Plain C++: the sides are axis planes, so everything here is
// a few lines of vector arithmetic over the mesh's edges.
#include "baker/sample_seams.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <unordered_map>
#include <utility>
#include <vector>

namespace loom::bake::detail {
namespace {

constexpr uint32_t kNone = std::numeric_limits<uint32_t>::max();

// Points closer than this (tile units, about float resolution at 1) are one.
constexpr double kSamePoint = 1e-7;

// The tile sides, as bits: x = 0, x = 1, y = 0, y = 1.
enum SideBit : unsigned { kX0 = 1, kX1 = 2, kY0 = 4, kY1 = 8 };
constexpr std::array<unsigned, 4> kSideBits{kX0, kX1, kY0, kY1};

struct D3 {
  double x = 0, y = 0, z = 0;
};
D3 to_d3(Vec3 v) { return {double(v.x), double(v.y), double(v.z)}; }
D3 operator-(D3 a, D3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
double dot(D3 a, D3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
double distance(D3 a, D3 b) { return std::sqrt(dot(a - b, a - b)); }

double point_segment_distance(D3 p, D3 a, D3 b) {
  const D3 ab = b - a;
  const double len2 = dot(ab, ab);
  double t = len2 > 0 ? dot(p - a, ab) / len2 : 0.0;
  t = std::clamp(t, 0.0, 1.0);
  return distance(p, {a.x + t * ab.x, a.y + t * ab.y, a.z + t * ab.z});
}

// An undirected edge with its (at most two recorded) triangles.
struct EdgeRecord {
  uint32_t lo = 0, hi = 0;  // vertex ids, lo < hi
  uint32_t face0 = kNone, face1 = kNone;
  uint32_t count = 0;  // triangles using it
};

uint64_t edge_key(uint32_t a, uint32_t b) {
  return (uint64_t(std::min(a, b)) << 32) | std::max(a, b);
}

struct EdgeTable {
  std::vector<EdgeRecord> edges;
  std::unordered_map<uint64_t, uint32_t> index;
};

EdgeTable build_edges(const Mesh& mesh) {
  EdgeTable table;
  table.index.reserve(3 * mesh.triangle_count());
  for (uint32_t f = 0; f < mesh.triangle_count(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const uint32_t a = mesh.indices[3 * f + k], b = mesh.indices[3 * f + (k + 1) % 3];
      auto [it, inserted] = table.index.try_emplace(edge_key(a, b), static_cast<uint32_t>(table.edges.size()));
      if (inserted) table.edges.push_back({std::min(a, b), std::max(a, b), kNone, kNone, 0});
      EdgeRecord& e = table.edges[it->second];
      if (e.count == 0) e.face0 = f;
      else if (e.count == 1) e.face1 = f;
      ++e.count;
    }
  }
  return table;
}

uint32_t third_corner(const Mesh& mesh, uint32_t face, uint32_t a, uint32_t b) {
  for (int k = 0; k < 3; ++k) {
    const uint32_t v = mesh.indices[3 * face + k];
    if (v != a && v != b) return v;
  }
  return mesh.indices[3 * face];
}

// The sides a boundary edge is a cut on: both ends on the side's plane, its
// triangle off it (a triangle lying in the plane is geometry, not a cut).
unsigned cut_sides(const Mesh& mesh, const EdgeRecord& e) {
  if (e.count != 1) return 0;
  const Vec3 a = mesh.positions[e.lo], b = mesh.positions[e.hi];
  const Vec3 c = mesh.positions[third_corner(mesh, e.face0, e.lo, e.hi)];
  const auto on = [](float v, double side) { return std::abs(double(v) - side) <= kOnSide; };
  unsigned sides = 0;
  if (on(a.x, 0) && on(b.x, 0) && !on(c.x, 0)) sides |= kX0;
  if (on(a.x, 1) && on(b.x, 1) && !on(c.x, 1)) sides |= kX1;
  if (on(a.y, 0) && on(b.y, 0) && !on(c.y, 0)) sides |= kY0;
  if (on(a.y, 1) && on(b.y, 1) && !on(c.y, 1)) sides |= kY1;
  return sides;
}

using SideEdges = std::array<std::vector<uint32_t>, 4>;  // edge indices per side

SideEdges collect_cut_edges(const Mesh& mesh, const EdgeTable& table, size_t* interior) {
  SideEdges sides;
  size_t inner = 0;
  for (uint32_t i = 0; i < table.edges.size(); ++i) {
    if (table.edges[i].count != 1) continue;
    const unsigned mask = cut_sides(mesh, table.edges[i]);
    if (mask == 0) ++inner;
    for (int s = 0; s < 4; ++s)
      if (mask & kSideBits[s]) sides[s].push_back(i);
  }
  if (interior) *interior = inner;
  return sides;
}

// Largest distance from points along the edges `from` (moved by `offset`) to
// the nearest of the edges `to`. Points are spaced at most kStep apart.
double directed_mismatch(const Mesh& mesh, const EdgeTable& table, const std::vector<uint32_t>& from,
                         const std::vector<uint32_t>& to, D3 offset) {
  constexpr double kStep = 1.0 / 256.0;
  constexpr int kMaxPointsPerEdge = 64;
  if (from.empty()) return 0.0;
  if (to.empty()) return std::numeric_limits<double>::infinity();
  double worst = 0.0;
  for (const uint32_t i : from) {
    const D3 a = to_d3(mesh.positions[table.edges[i].lo]);
    const D3 b = to_d3(mesh.positions[table.edges[i].hi]);
    const int n = std::clamp(static_cast<int>(std::ceil(distance(a, b) / kStep)), 1, kMaxPointsPerEdge);
    for (int k = 0; k <= n; ++k) {
      const double t = double(k) / n;
      const D3 p{a.x + t * (b.x - a.x) + offset.x, a.y + t * (b.y - a.y) + offset.y,
                 a.z + t * (b.z - a.z) + offset.z};
      double nearest = std::numeric_limits<double>::infinity();
      for (const uint32_t j : to) {
        nearest = std::min(nearest, point_segment_distance(p, to_d3(mesh.positions[table.edges[j].lo]),
                                                           to_d3(mesh.positions[table.edges[j].hi])));
        if (nearest == 0.0) break;
      }
      worst = std::max(worst, nearest);
    }
  }
  return worst;
}

bool lex_less(Vec3 a, Vec3 b) {
  if (a.x != b.x) return a.x < b.x;
  if (a.y != b.y) return a.y < b.y;
  return a.z < b.z;
}

// A point to insert on an edge, at parameter t from lo to hi.
struct EdgePoint {
  double t;
  Vec3 p;
};

}  // namespace

SeamReport measure_seams(const Mesh& mesh) {
  const EdgeTable table = build_edges(mesh);
  SeamReport report;
  const SideEdges sides = collect_cut_edges(mesh, table, &report.interior_boundary_edges);
  for (int s = 0; s < 4; ++s) report.cut_edges[s] = sides[s].size();
  report.mismatch_x = std::max(directed_mismatch(mesh, table, sides[0], sides[1], {1, 0, 0}),
                               directed_mismatch(mesh, table, sides[1], sides[0], {-1, 0, 0}));
  report.mismatch_y = std::max(directed_mismatch(mesh, table, sides[2], sides[3], {0, 1, 0}),
                               directed_mismatch(mesh, table, sides[3], sides[2], {0, -1, 0}));
  return report;
}

Mesh refine_boundaries(const Mesh& input, double seam_tolerance, double max_edge_length) {
  Mesh mesh = input;  // seam vertices move (step 1)
  const EdgeTable table = build_edges(mesh);
  const SideEdges sides = collect_cut_edges(mesh, table, nullptr);
  std::vector<std::vector<EdgePoint>> inserts(table.edges.size());
  const auto side_vertices = [&](int side) {
    std::vector<uint32_t> v;
    for (const uint32_t i : sides[side]) {
      v.push_back(table.edges[i].lo);
      v.push_back(table.edges[i].hi);
    }
    std::sort(v.begin(), v.end());
    v.erase(std::unique(v.begin(), v.end()), v.end());
    return v;
  };

  // 1. Snap: a vertex of the cut on x = 1 and a vertex of the cut on x = 0
  // (moved by one period) that are each other's nearest, within the tolerance,
  // become one: the x = 1 vertex takes the other's y and z exactly (y = 1 from
  // y = 0 likewise; x runs first, so corners end up consistent). Mutual nearest
  // only: where the cut has vertices closer than the tolerance (edges fanning
  // out of a vertex just beside the side), the others are matched in step 2.
  for (const int axis : {0, 1}) {
    const std::vector<uint32_t> master = side_vertices(2 * axis), slave = side_vertices(2 * axis + 1);
    const auto moved = [&](uint32_t v) {
      Vec3 q = mesh.positions[v];
      q[axis] = 0.0f;
      return to_d3(q);
    };
    const auto nearest = [&](D3 p, const std::vector<uint32_t>& among, bool among_slave) {
      double best = seam_tolerance;
      uint32_t found = kNone;
      for (const uint32_t u : among) {
        const double d = distance(p, among_slave ? moved(u) : to_d3(mesh.positions[u]));
        if (d <= best) {
          best = d;
          found = u;
        }
      }
      return found;
    };
    std::vector<std::pair<uint32_t, uint32_t>> snaps;  // (slave, master)
    for (const uint32_t v : slave) {
      const uint32_t u = nearest(moved(v), master, false);
      if (u != kNone && nearest(to_d3(mesh.positions[u]), slave, true) == v) snaps.emplace_back(v, u);
    }
    for (const auto& [v, u] : snaps) {
      Vec3 snapped = mesh.positions[u];
      snapped[axis] = mesh.positions[v][axis];
      mesh.positions[v] = snapped;
    }
  }

  // 2. Conform the seams: the opposite cut's vertices, moved by one period,
  // that fall inside a cut edge become vertices of it (copied coordinates, so
  // both sides then hold bitwise the same points but for the side coordinate).
  struct Pair {
    int a, b;      // side indices
    int axis;      // 0: x, 1: y
    float side_a;  // coordinate of side a on that axis
  };
  const std::array<Pair, 4> pairs{Pair{0, 1, 0, 0.0f}, Pair{1, 0, 0, 1.0f}, Pair{2, 3, 1, 0.0f},
                                  Pair{3, 2, 1, 1.0f}};
  for (const Pair& pair : pairs) {
    for (const uint32_t v : side_vertices(pair.b)) {
      Vec3 q = mesh.positions[v];
      q[pair.axis] = pair.side_a;
      const D3 qd = to_d3(q);
      // Only into the nearest cut edge, and only strictly inside it: a vertex
      // that is already there (an endpoint) needs nothing.
      double best = seam_tolerance;
      uint32_t edge = kNone;
      for (const uint32_t i : sides[pair.a]) {
        const double d = point_segment_distance(qd, to_d3(mesh.positions[table.edges[i].lo]),
                                                to_d3(mesh.positions[table.edges[i].hi]));
        if (d <= best) {
          best = d;
          edge = i;
        }
      }
      if (edge == kNone) continue;
      const D3 a = to_d3(mesh.positions[table.edges[edge].lo]);
      const D3 b = to_d3(mesh.positions[table.edges[edge].hi]);
      const D3 ab = b - a;
      const double len2 = dot(ab, ab);
      if (!(len2 > 0) || distance(qd, a) <= kSamePoint || distance(qd, b) <= kSamePoint) continue;
      const double t = dot(qd - a, ab) / len2;
      if (t <= 0 || t >= 1) continue;
      inserts[edge].push_back({t, q});
    }
  }
  for (auto& points : inserts) {
    std::sort(points.begin(), points.end(), [](const EdgePoint& u, const EdgePoint& w) { return u.t < w.t; });
    points.erase(std::unique(points.begin(), points.end(),
                             [&](const EdgePoint& u, const EdgePoint& w) {
                               return distance(to_d3(u.p), to_d3(w.p)) <= kSamePoint;
                             }),
                 points.end());
  }

  // 3. Split long constrained edges (boundary, material borders) into equal
  // parts, each part computed from its ends in lexicographic order.
  if (max_edge_length > 0) {
    for (uint32_t i = 0; i < table.edges.size(); ++i) {
      const EdgeRecord& e = table.edges[i];
      const bool border = e.count == 1;
      const bool material_border =
          e.count == 2 && mesh.face_materials[e.face0] != mesh.face_materials[e.face1];
      if (!border && !material_border) continue;
      std::vector<Vec3> chain{mesh.positions[e.lo]};
      for (const EdgePoint& p : inserts[i]) chain.push_back(p.p);
      chain.push_back(mesh.positions[e.hi]);
      std::vector<EdgePoint> refined;
      for (size_t k = 0; k + 1 < chain.size(); ++k) {
        const Vec3 p = chain[k], q = chain[k + 1];
        const bool swap = lex_less(q, p);
        const D3 u = to_d3(swap ? q : p), w = to_d3(swap ? p : q);
        const int parts = static_cast<int>(std::ceil(distance(u, w) / max_edge_length));
        std::vector<Vec3> mid;
        for (int j = 1; j < parts; ++j) {
          const double s = double(j) / parts;
          mid.emplace_back(static_cast<float>(u.x + (w.x - u.x) * s), static_cast<float>(u.y + (w.y - u.y) * s),
                           static_cast<float>(u.z + (w.z - u.z) * s));
        }
        if (swap) std::reverse(mid.begin(), mid.end());
        if (k > 0) refined.push_back({0, chain[k]});
        for (const Vec3& m : mid) refined.push_back({0, m});
      }
      inserts[i] = std::move(refined);
    }
  }

  // 4. New vertices, per edge in order from lo to hi.
  Mesh out;
  out.materials = mesh.materials;
  out.positions = mesh.positions;
  std::vector<std::vector<uint32_t>> ids(table.edges.size());
  for (size_t i = 0; i < inserts.size(); ++i) {
    for (const EdgePoint& p : inserts[i]) {
      ids[i].push_back(static_cast<uint32_t>(out.positions.size()));
      out.positions.push_back(p.p);
    }
  }

  // 5. Re-triangulate the triangles that gained points.
  out.indices.reserve(mesh.indices.size());
  out.face_materials.reserve(mesh.face_materials.size());
  const auto emit = [&](uint32_t a, uint32_t b, uint32_t c, uint32_t material) {
    out.indices.insert(out.indices.end(), {a, b, c});
    out.face_materials.push_back(material);
  };
  for (uint32_t f = 0; f < mesh.triangle_count(); ++f) {
    const std::array<uint32_t, 3> c{mesh.indices[3 * f], mesh.indices[3 * f + 1], mesh.indices[3 * f + 2]};
    const uint32_t material = mesh.face_materials[f];
    std::array<std::vector<uint32_t>, 3> along;  // points on edge k, from c[k] to c[k+1]
    int edges_with_points = 0, last = 0;
    for (int k = 0; k < 3; ++k) {
      const uint32_t a = c[k], b = c[(k + 1) % 3];
      const uint32_t e = table.index.at(edge_key(a, b));
      along[k] = ids[e];
      if (a != table.edges[e].lo) std::reverse(along[k].begin(), along[k].end());
      if (!along[k].empty()) {
        ++edges_with_points;
        last = k;
      }
    }
    if (edges_with_points == 0) {
      emit(c[0], c[1], c[2], material);
    } else if (edges_with_points == 1) {
      const std::vector<uint32_t>& mid = along[last];
      const uint32_t apex = c[(last + 2) % 3];
      uint32_t prev = c[last];
      for (const uint32_t v : mid) {
        emit(apex, prev, v, material);
        prev = v;
      }
      emit(apex, prev, c[(last + 1) % 3], material);
    } else {
      std::vector<uint32_t> loop;
      for (int k = 0; k < 3; ++k) {
        loop.push_back(c[k]);
        for (const uint32_t v : along[k]) loop.push_back(v);
      }
      const Vec3 centre = (mesh.positions[c[0]] + mesh.positions[c[1]] + mesh.positions[c[2]]) / 3.0f;
      const auto centre_id = static_cast<uint32_t>(out.positions.size());
      out.positions.push_back(centre);
      for (size_t k = 0; k < loop.size(); ++k) emit(centre_id, loop[k], loop[(k + 1) % loop.size()], material);
    }
  }
  return out;
}

}  // namespace loom::bake::detail
