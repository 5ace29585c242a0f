#include "renderer/textured_mesh.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <utility>

#include <fmt/format.h>

namespace loom::render {
namespace {

float cross2(Vec2 a, Vec2 b) { return a.x * b.y - a.y * b.x; }
Vec2 minus(Vec2 a, Vec2 b) { return {a.x - b.x, a.y - b.y}; }

bool finite(Vec2 v) { return std::isfinite(v.x) && std::isfinite(v.y); }

float max_abs(Vec3 p) { return std::max({std::fabs(p.x), std::fabs(p.y), std::fabs(p.z)}); }

}  // namespace

Result<std::vector<TexturedTriangle>> map_textured_mesh(const Mesh& mesh, int repeat_m, int repeat_n,
                                                        const std::string& file) {
  if (!mesh.has_uvs())
    return error("{}: triangle {} has no texture coordinates; a textured mesh needs them on every corner (OBJ vt, "
                 "PLY u v)",
                 file, mesh.first_triangle_without_uvs);
  std::vector<TexturedTriangle> out;
  out.reserve(mesh.triangle_count());
  const Vec2 scale{float(repeat_m), float(repeat_n)};
  for (size_t f = 0; f < mesh.triangle_count(); ++f) {
    const Vec3 p0 = mesh.positions[mesh.indices[3 * f]], p1 = mesh.positions[mesh.indices[3 * f + 1]],
               p2 = mesh.positions[mesh.indices[3 * f + 2]];
    const Vec3 e1 = p1 - p0, e2 = p2 - p0, n = cross(e1, e2);
    const float world_area2 = length(n);
    const float extent = std::max({max_abs(p0), max_abs(p1), max_abs(p2), 1e-30f});
    if (!(world_area2 > 1e-12f * extent * extent)) continue;  // no area: left out, as everywhere
    TexturedTriangle t;
    t.face = uint32_t(f);
    for (int k = 0; k < 3; ++k) {
      const Vec2 uv = mesh.corner_uvs[3 * f + size_t(k)];
      if (!finite(uv)) return error("{}: triangle {} has a non-finite texture coordinate", file, f);
      t.uv[k] = Vec2{uv.x * scale.x, uv.y * scale.y};
    }
    const Vec2 a = minus(t.uv[1], t.uv[0]), b = minus(t.uv[2], t.uv[0]);
    const float uv_area2 = cross2(a, b);
    const float uv_extent =
        std::max({std::fabs(t.uv[0].x), std::fabs(t.uv[0].y), std::fabs(t.uv[1].x), std::fabs(t.uv[1].y),
                  std::fabs(t.uv[2].x), std::fabs(t.uv[2].y), 1.0f});
    if (!(std::fabs(uv_area2) > 1e-10f * uv_extent * uv_extent))
      return error("{}: triangle {}'s texture coordinates have no area (its corners map to one line or point)", file,
                   f);
    if (uv_area2 < 0)
      return error("{}: triangle {}'s texture coordinates are mirrored (they wind clockwise seen from its front); "
                   "Loom maps textures without mirroring",
                   file, f);
    // [du dv] = [e1 e2] [a b]^-1.
    t.du = (e1 * b.y - e2 * a.y) / uv_area2;
    t.dv = (e2 * a.x - e1 * b.x) / uv_area2;
    t.origin = p0;
    t.normal = n / world_area2;
    t.tile_size = std::sqrt(world_area2 / uv_area2);
    t.base = Vec2{std::floor(t.uv[0].x), std::floor(t.uv[0].y)};
    const Vec3 yz = cross(t.dv, t.normal), zx = cross(t.normal, t.du);
    t.inv_u = yz / dot(t.du, yz);
    t.inv_v = zx / dot(t.dv, zx);
    // The stretch: the ratio of the map's singular values.
    const float g11 = dot(t.du, t.du), g12 = dot(t.du, t.dv), g22 = dot(t.dv, t.dv);
    const float tr = g11 + g22, det = g11 * g22 - g12 * g12;
    const float disc = std::sqrt(std::max(tr * tr - 4 * det, 0.0f));
    const float lo = 0.5f * (tr - disc), hi = 0.5f * (tr + disc);
    const float stretch = lo > 0 ? std::sqrt(hi / lo) : std::numeric_limits<float>::infinity();
    if (!(stretch <= kMaxTextureStretch))
      return error("{}: triangle {}'s texture map is stretched {:.3g} times more one way than the other, more than "
                   "the limit of {:g}",
                   file, f, stretch, kMaxTextureStretch);
    out.push_back(t);
  }
  if (out.empty()) return error("{}: no triangle of the mesh has an area", file);
  // Neighbours: triangles sharing an edge, matched by their corners'
  // positions (not indices: a mesh may repeat a vertex along a UV seam, and
  // a seam's two copies may differ by rounding), welded within a millionth of
  // the mesh's size on a hash grid of cells that wide.
  Vec3 lo = mesh.positions.empty() ? Vec3() : mesh.positions[0], hi = lo;
  for (const Vec3& p : mesh.positions) {
    lo = min(lo, p);
    hi = max(hi, p);
  }
  const float weld = std::max(1e-6f * length(hi - lo), 1e-30f);
  using Cell = std::array<int64_t, 3>;
  std::map<Cell, std::vector<uint32_t>> grid;  // cell -> welded vertices (indices of `welded`)
  std::vector<Vec3> welded;
  std::vector<uint32_t> weld_of(mesh.positions.size());
  for (size_t v = 0; v < mesh.positions.size(); ++v) {
    const Vec3 p = mesh.positions[v];
    const Cell c = {int64_t(std::floor((p.x - lo.x) / weld)), int64_t(std::floor((p.y - lo.y) / weld)),
                    int64_t(std::floor((p.z - lo.z) / weld))};
    uint32_t found = uint32_t(welded.size());
    for (int64_t dx = -1; dx <= 1 && found == welded.size(); ++dx)
      for (int64_t dy = -1; dy <= 1 && found == welded.size(); ++dy)
        for (int64_t dz = -1; dz <= 1 && found == welded.size(); ++dz) {
          const auto it = grid.find({c[0] + dx, c[1] + dy, c[2] + dz});
          if (it == grid.end()) continue;
          for (uint32_t w : it->second)
            if (length(welded[w] - p) <= weld) {
              found = w;
              break;
            }
        }
    if (found == welded.size()) {
      welded.push_back(p);
      grid[c].push_back(found);
    }
    weld_of[v] = found;
  }
  const auto key = [&](uint32_t f, int e) {
    const uint32_t a = weld_of[mesh.indices[3 * f + uint32_t(e)]];
    const uint32_t b = weld_of[mesh.indices[3 * f + uint32_t((e + 1) % 3)]];
    return std::pair<uint32_t, uint32_t>(std::min(a, b), std::max(a, b));
  };
  std::map<std::pair<uint32_t, uint32_t>, std::vector<std::pair<int32_t, int>>> users;
  for (size_t k = 0; k < out.size(); ++k)
    for (int e = 0; e < 3; ++e) users[key(out[k].face, e)].emplace_back(int32_t(k), e);
  for (const auto& [edge, list] : users)
    if (list.size() == 2 && list[0].first != list[1].first) {
      out[size_t(list[0].first)].neighbour[list[0].second] = list[1].first;
      out[size_t(list[1].first)].neighbour[list[1].second] = list[0].first;
    }
  return out;
}

float TexturedTriangle::distance_to_side(Vec3 p, Vec3 d, int& edge, int skip) const {
  float best = std::numeric_limits<float>::infinity();
  edge = -1;
  for (int e = 0; e < 3; ++e) {
    if (e == skip) continue;
    // Inside is left of the counter-clockwise edge: f(s) = cross(b - a, p + s d - a) >= 0.
    const Vec2 a = minus(uv[e], base), along = minus(uv[(e + 1) % 3], uv[e]);
    const float f0 = cross2(along, Vec2{p.x - a.x, p.y - a.y});
    const float g = cross2(along, Vec2{d.x, d.y});
    if (!(g < 0)) continue;
    const float s = std::max(f0 / -g, 0.0f);
    if (s < best) {
      best = s;
      edge = e;
    }
  }
  return best;
}

bool TexturedTriangle::contains(Vec3 p) const {
  for (int e = 0; e < 3; ++e) {
    const Vec2 a = minus(uv[e], base), along = minus(uv[(e + 1) % 3], uv[e]);
    if (cross2(along, Vec2{p.x - a.x, p.y - a.y}) < 0) return false;
  }
  return true;
}

double tiles_overlapped(const TexturedTriangle& t) {
  const float u0 = std::min({t.uv[0].x, t.uv[1].x, t.uv[2].x}), u1 = std::max({t.uv[0].x, t.uv[1].x, t.uv[2].x});
  const float v0 = std::min({t.uv[0].y, t.uv[1].y, t.uv[2].y}), v1 = std::max({t.uv[0].y, t.uv[1].y, t.uv[2].y});
  const double nu = std::ceil(double(u1)) - std::floor(double(u0)), nv = std::ceil(double(v1)) - std::floor(double(v0));
  return std::max(nu, 1.0) * std::max(nv, 1.0);
}

void lay_micro_geometry(const TexturedTriangle& t, const std::vector<Vec3>& vertices,
                        const std::vector<uint32_t>& triangles, const std::vector<uint32_t>& materials, Mesh& out) {
  const float u0 = std::min({t.uv[0].x, t.uv[1].x, t.uv[2].x}), u1 = std::max({t.uv[0].x, t.uv[1].x, t.uv[2].x});
  const float v0 = std::min({t.uv[0].y, t.uv[1].y, t.uv[2].y}), v1 = std::max({t.uv[0].y, t.uv[1].y, t.uv[2].y});
  const int i0 = int(std::floor(u0)), i1 = int(std::ceil(u1)), j0 = int(std::floor(v0)), j1 = int(std::ceil(v1));
  // Inside the triangle: left of each counter-clockwise edge (on it counts).
  const auto side = [&](int e, Vec3 p) {
    const Vec2 a = t.uv[e], b = t.uv[(e + 1) % 3];
    return cross2(minus(b, a), Vec2{p.x - a.x, p.y - a.y});
  };
  std::array<Vec3, 9> poly{}, next{};
  for (int j = j0; j < std::max(j1, j0 + 1); ++j)
    for (int i = i0; i < std::max(i1, i0 + 1); ++i) {
      const Vec3 offset(float(i), float(j), 0);
      for (size_t f = 0; f + 2 < triangles.size(); f += 3) {
        int count = 3;
        for (int k = 0; k < 3; ++k) poly[size_t(k)] = vertices[triangles[f + size_t(k)]] + offset;
        // Sutherland-Hodgman against the three edges' vertical planes.
        for (int e = 0; e < 3 && count > 0; ++e) {
          int kept = 0;
          for (int k = 0; k < count; ++k) {
            const Vec3 p = poly[size_t(k)], q = poly[size_t((k + 1) % count)];
            const float sp = side(e, p), sq = side(e, q);
            if (sp >= 0) next[size_t(kept++)] = p;
            if ((sp > 0 && sq < 0) || (sp < 0 && sq > 0)) next[size_t(kept++)] = p + (q - p) * (sp / (sp - sq));
          }
          count = kept;
          std::copy_n(next.begin(), count, poly.begin());
        }
        if (count < 3) continue;
        const Vec3 w0 = t.world_from_texture(poly[0]);
        for (int k = 1; k + 1 < count; ++k) {
          const Vec3 w1 = t.world_from_texture(poly[size_t(k)]), w2 = t.world_from_texture(poly[size_t(k + 1)]);
          if (!(length(cross(w1 - w0, w2 - w0)) > 0)) continue;
          const auto base = static_cast<uint32_t>(out.positions.size());
          out.positions.insert(out.positions.end(), {w0, w1, w2});
          out.indices.insert(out.indices.end(), {base, base + 1, base + 2});
          out.face_materials.push_back(materials[f / 3]);
        }
      }
    }
}

}  // namespace loom::render
