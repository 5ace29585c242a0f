// Split-only refinement (baker/sample_seams.h): longest-edge bisection of the
// edges inside the surface. Every new vertex is the midpoint of an edge of the
// input, and every new triangle lies in the plane of the one it came from, so
// the refined surface is the input surface (up to the float rounding of the
// midpoints, ~1e-7 tile).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <queue>
#include <unordered_map>
#include <utility>
#include <vector>

#include "baker/sample_seams.h"

namespace loom::bake::detail {
namespace {

uint64_t edge_key(uint32_t a, uint32_t b) {
  if (a > b) std::swap(a, b);
  return uint64_t(a) << 32 | b;
}

struct EdgeFaces {
  std::array<uint32_t, 2> face{};
  int count = 0;  // 3: more than two faces (not a manifold edge: never split)
  void add(uint32_t f) {
    if (count < 2) face[size_t(count)] = f;
    count = std::min(count + 1, 3);
  }
  void replace(uint32_t from, uint32_t to) {
    for (int i = 0; i < std::min(count, 2); ++i)
      if (face[size_t(i)] == from) face[size_t(i)] = to;
  }
};

double length2(const Vec3& a, const Vec3& b) {
  const double x = double(a.x) - double(b.x), y = double(a.y) - double(b.y), z = double(a.z) - double(b.z);
  return x * x + y * y + z * z;
}

// An edge lying in one of the tile's sides: splitting it on one side only
// would break the seams' shared vertices, so it stays.
bool on_a_side(const Vec3& a, const Vec3& b) {
  return (a.x == 0 && b.x == 0) || (a.x == 1 && b.x == 1) || (a.y == 0 && b.y == 0) || (a.y == 1 && b.y == 1);
}

}  // namespace

Mesh split_long_edges(const Mesh& mesh, double max_edge_length, size_t max_triangles, double sharp_only_deg) {
  Mesh out = mesh;
  std::vector<Vec3>& pos = out.positions;
  std::vector<uint32_t>& idx = out.indices;
  const auto corner = [&](uint32_t f, int k) -> uint32_t& { return idx[3 * size_t(f) + size_t(k)]; };
  const auto normal = [&](uint32_t f) {
    const Vec3 a = pos[corner(f, 0)], b = pos[corner(f, 1)], c = pos[corner(f, 2)];
    const double ux = double(b.x) - double(a.x), uy = double(b.y) - double(a.y), uz = double(b.z) - double(a.z);
    const double vx = double(c.x) - double(a.x), vy = double(c.y) - double(a.y), vz = double(c.z) - double(a.z);
    return std::array<double, 3>{uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx};
  };
  const bool sharp_only = sharp_only_deg > 0;
  const double cos_sharp = std::cos(sharp_only_deg * 3.14159265358979323846 / 180.0);
  // True when the faces' normals differ by more than sharp_only_deg (the
  // orientation of each face taken as it is along the edge: consistent
  // neighbours traverse a shared edge in opposite directions).
  const auto sharp = [&](const EdgeFaces& e) {
    const auto n0 = normal(e.face[0]), n1 = normal(e.face[1]);
    const double l0 = std::sqrt(n0[0] * n0[0] + n0[1] * n0[1] + n0[2] * n0[2]);
    const double l1 = std::sqrt(n1[0] * n1[0] + n1[1] * n1[1] + n1[2] * n1[2]);
    if (!(l0 > 0 && l1 > 0)) return false;
    return (n0[0] * n1[0] + n0[1] * n1[1] + n0[2] * n1[2]) / (l0 * l1) < cos_sharp;
  };

  std::unordered_map<uint64_t, EdgeFaces> edges;
  edges.reserve(idx.size() * 2);
  for (uint32_t f = 0; f < out.triangle_count(); ++f)
    for (int k = 0; k < 3; ++k) edges[edge_key(corner(f, k), corner(f, (k + 1) % 3))].add(f);

  const double max2 = max_edge_length * max_edge_length;
  using Entry = std::pair<double, uint64_t>;  // squared length, edge; longest first, then by key
  std::priority_queue<Entry> queue;
  const auto consider = [&](uint64_t key, bool is_sharp) {
    const auto a = uint32_t(key >> 32), b = uint32_t(key & 0xffffffffu);
    const double l2 = length2(pos[a], pos[b]);
    if (l2 > max2 && (!sharp_only || is_sharp) && !on_a_side(pos[a], pos[b])) queue.emplace(l2, key);
  };
  for (const auto& [key, e] : edges)
    if (e.count == 2) consider(key, sharp_only && sharp(e));

  while (!queue.empty() && out.triangle_count() + 2 <= max_triangles) {
    const uint64_t key = queue.top().second;
    queue.pop();
    const auto it = edges.find(key);
    if (it == edges.end() || it->second.count != 2) continue;
    const EdgeFaces faces = it->second;
    edges.erase(it);
    const auto a = uint32_t(key >> 32), b = uint32_t(key & 0xffffffffu);
    // The midpoint from the endpoints in lexicographic order: bitwise the
    // same whichever face asks.
    Vec3 p = pos[a], q = pos[b];
    if (std::tie(q.x, q.y, q.z) < std::tie(p.x, p.y, p.z)) std::swap(p, q);
    const auto m = uint32_t(pos.size());
    pos.push_back(Vec3(float(0.5 * (double(p.x) + double(q.x))), float(0.5 * (double(p.y) + double(q.y))),
                       float(0.5 * (double(p.z) + double(q.z)))));
    std::array<uint32_t, 2> apex{};
    for (int s = 0; s < 2; ++s) {
      const uint32_t f = faces.face[size_t(s)];
      // Rotate f to (u, v, r) with {u, v} = {a, b}.
      int k = 0;
      while (!((corner(f, k) == a || corner(f, k) == b) && (corner(f, (k + 1) % 3) == a || corner(f, (k + 1) % 3) == b)))
        ++k;
      const uint32_t u = corner(f, k), v = corner(f, (k + 1) % 3), r = corner(f, (k + 2) % 3);
      const auto g = uint32_t(out.triangle_count());
      corner(f, 0) = u;
      corner(f, 1) = m;
      corner(f, 2) = r;
      idx.insert(idx.end(), {m, v, r});
      out.face_materials.push_back(out.face_materials[f]);
      edges[edge_key(v, r)].replace(f, g);
      edges[edge_key(u, m)].add(f);
      edges[edge_key(m, v)].add(g);
      EdgeFaces& middle = edges[edge_key(m, r)];
      middle.add(f);
      middle.add(g);
      apex[size_t(s)] = r;
    }
    consider(edge_key(a, m), true);
    consider(edge_key(m, b), true);
    for (const uint32_t r : apex) consider(edge_key(m, r), false);
  }
  return out;
}

double narrowest_protected_triangle(const Mesh& mesh, double feature_angle_deg) {
  const auto& pos = mesh.positions;
  const auto& idx = mesh.indices;
  std::unordered_map<uint64_t, EdgeFaces> edges;
  edges.reserve(idx.size() * 2);
  for (uint32_t f = 0; f < mesh.triangle_count(); ++f)
    for (size_t k = 0; k < 3; ++k) edges[edge_key(idx[3 * f + k], idx[3 * f + (k + 1) % 3])].add(f);
  const auto normal = [&](uint32_t f) {
    const Vec3 a = pos[idx[3 * size_t(f)]], b = pos[idx[3 * size_t(f) + 1]], c = pos[idx[3 * size_t(f) + 2]];
    const double ux = double(b.x) - double(a.x), uy = double(b.y) - double(a.y), uz = double(b.z) - double(a.z);
    const double vx = double(c.x) - double(a.x), vy = double(c.y) - double(a.y), vz = double(c.z) - double(a.z);
    return std::array<double, 3>{uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx};
  };
  const double cos_sharp = std::cos(feature_angle_deg * 3.14159265358979323846 / 180.0);
  std::vector<uint8_t> fixed(pos.size(), 0);
  for (const auto& [key, e] : edges) {
    bool protect = e.count != 2 || mesh.face_materials[e.face[0]] != mesh.face_materials[e.face[1]];
    if (!protect) {
      const auto n0 = normal(e.face[0]), n1 = normal(e.face[1]);
      const double l = std::sqrt((n0[0] * n0[0] + n0[1] * n0[1] + n0[2] * n0[2]) *
                                 (n1[0] * n1[0] + n1[1] * n1[1] + n1[2] * n1[2]));
      protect = l > 0 && (n0[0] * n1[0] + n0[1] * n1[1] + n0[2] * n1[2]) / l < cos_sharp;
    }
    if (protect) fixed[key >> 32] = fixed[key & 0xffffffffu] = 1;
  }
  double narrowest = std::numeric_limits<double>::infinity();
  for (size_t f = 0; f < mesh.triangle_count(); ++f) {
    const uint32_t a = idx[3 * f], b = idx[3 * f + 1], c = idx[3 * f + 2];
    if (!(fixed[a] && fixed[b] && fixed[c])) continue;
    const auto n = normal(uint32_t(f));
    const double twice_area = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    const double longest = std::sqrt(std::max({length2(pos[a], pos[b]), length2(pos[b], pos[c]), length2(pos[c], pos[a])}));
    if (longest > 0) narrowest = std::min(narrowest, twice_area / longest);
  }
  return narrowest;
}

}  // namespace loom::bake::detail
