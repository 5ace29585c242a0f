// Points of a radiosity element for visibility rays from a receiving point,
// drawn by their share of the element's form factor (docs/design.md §6.3).
//
// A listed element's light at x is its exact form factor times the fraction of
// it that is visible. Drawn uniformly over the element's area, the points
// weigh every part alike; but the part nearest x carries most of the form
// factor, so where visibility differs between near and far parts (a large
// emitter seen through a wire grid: its near parts head-on through many holes,
// its far parts at grazing angles through few), the area mean is not the
// fraction of the light that arrives. Here the element is cut into cells about
// half as wide as their distance from x (1, 4 or 16; 16 where x's cosine
// varies across it by more than 3 : 2), each weighted by its form factor; a
// cell is drawn with probability proportional to it and a point uniformly
// inside, so the visibility's mean is weighted cell by cell the way the light
// arrives.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "common/math.h"
#include "common/rng.h"
#include "renderer/radiosity/form_factor.h"
#include "renderer/radiosity/hierarchy.h"

namespace loom::render {

struct ElementCells {
  struct Cell {
    float u0, v0, size, weight;
  };
  std::array<Cell, 16> cell;
  int count = 0;
  float total = 0;   // the element's exact form factor from x (clipped to x's side)
  float weights = 0;  // the cells' weights' sum
};

// Cuts element `em` (of a root with corners `root`, centroid `centre`) into
// cells as seen from x with unit normal n. A cell's weight is its form
// factor: by the disk formula A cos cos / (pi r^2 + A) at its centre (within
// a few percent of the exact one at twice its width and beyond), exact
// (clipped) for a cell nearer than that or where the element straddles x's
// plane. `total` is the whole element's exact form
// factor either way, so an element seen unoccluded gets exactly its light.
inline void element_cells(const RadiosityNode& em, const std::array<Vec3, 4>& root, Vec3 centre, Vec3 x, Vec3 n,
                          ElementCells& out) {
  // Wholly behind x's plane (the far side of most receivers): nothing.
  bool above = false;
  for (const Vec3& c : em.corners) above |= dot(c - x, n) > 0;
  if (!above) {
    out.total = out.weights = 0;
    out.count = 0;
    return;
  }
  const float width = std::sqrt(em.area);
  const float distance = length(centre - x);
  int depth = 0;
  // 4 x 4 at most: 8 x 8 changed no region of the rooms by 0.1%.
  while (depth < 2 && width > 0.5f * distance * float(1 << depth)) ++depth;
  // And where x's cosine toward the element varies across it by more than
  // 3 : 2 (an element low over x's horizon: a lamp at a wall's side seen
  // from the wall), 4 x 4 however far: uniform points inside one cell weigh
  // its low part, whose light x's cosine all but cancels, like its high part.
  if (depth < 2) {
    float lo = std::numeric_limits<float>::infinity(), hi = 0;
    for (const Vec3& c : em.corners) {
      const Vec3 d = c - x;
      const float len = length(d);
      const float cosine = len > 0 ? dot(n, d) / len : 0.0f;
      lo = std::min(lo, cosine);
      hi = std::max(hi, cosine);
    }
    if (hi > 0 && lo < (2.0f / 3.0f) * hi) depth = 2;
  }
  out.total = point_polygon_form_factor(x, n, em.corners);
  out.count = 0;
  out.weights = 0;
  if (depth == 0 || !(out.total > 0)) {
    out.cell[0] = {em.u0, em.v0, em.size, out.total};
    out.weights = out.total;
    out.count = 1;
    return;
  }
  // Straddling x's plane: corners behind it beyond float noise (a wall's foot
  // seen from the floor lies on it, within a few ulps of the coordinates).
  float magnitude = std::max({std::fabs(x.x), std::fabs(x.y), std::fabs(x.z)});
  for (const Vec3& c : em.corners) magnitude = std::max({magnitude, std::fabs(c.x), std::fabs(c.y), std::fabs(c.z)});
  bool straddles = false;
  for (const Vec3& c : em.corners) straddles |= dot(c - x, n) < -4e-6f * magnitude;
  const int per_axis = 1 << depth;
  const float size = em.size / float(per_axis);
  for (int j = 0; j < per_axis; ++j)
    for (int i = 0; i < per_axis; ++i) {
      const float u0 = em.u0 + float(i) * size, v0 = em.v0 + float(j) * size;
      // The cell's centre, and its area times its normal from the map's
      // derivatives there.
      const float uc = u0 + 0.5f * size, vc = v0 + 0.5f * size;
      const Vec3 d = bilerp(root, uc, vc) - x;
      const Vec3 an = cross(bilerp_du(root, vc), bilerp_dv(root, uc)) * (size * size);
      const float r2 = dot(d, d), a = length(an);
      float w = 0;
      if (straddles || r2 < 4 * a) {
        // Exact where the disk formula is not: a cell cut by x's plane, or
        // nearer x than twice its width.
        const std::array<Vec3, 4> corners = {bilerp(root, u0, v0), bilerp(root, u0 + size, v0),
                                             bilerp(root, u0 + size, v0 + size), bilerp(root, u0, v0 + size)};
        w = point_polygon_form_factor(x, n, corners);
      } else if (r2 > 0) {
        // A cos_x cos_e = (n . d) |an . d| / r^2.
        w = std::max(dot(n, d), 0.0f) * std::fabs(dot(an, d)) / (r2 * (kPi * r2 + a));
      }
      out.cell[size_t(out.count++)] = {u0, v0, size, w};
      out.weights += w;
    }
  if (!(out.weights > 0)) {  // every centre edge-on: draw by area
    for (int c = 0; c < out.count; ++c) out.cell[size_t(c)].weight = 1;
    out.weights = float(out.count);
  }
}

// A uniform point of element `part` strictly in front of the plane through x
// with normal n (the part a clipped form factor sees), by rejection; false when
// a few tries find none (a sliver).
inline bool point_in_front(const RadiosityNode& part, const std::array<Vec3, 4>& root, Vec3 x, Vec3 n, Rng& rng,
                           Vec3& y) {
  for (int attempt = 0; attempt < 16; ++attempt) {
    const float v = rng.uniform();  // second coordinate first, as in every build (see rng.h)
    const float u = rng.uniform();
    const Vec2 uv = uniform_uv(part, u, v);
    y = bilerp(root, uv.x, uv.y);
    if (dot(y - x, n) > 0) return true;
  }
  return false;
}

// A point of element `em` seen as `cells` describes: a cell with probability
// proportional to its weight, then a uniform point of its part in front of
// x's plane. False when none is found.
inline bool point_by_form_factor(const RadiosityNode& em, const std::array<Vec3, 4>& root, const ElementCells& cells,
                                 Vec3 x, Vec3 n, Rng& rng, Vec3& y) {
  if (!(cells.total > 0)) return false;
  if (cells.count == 1) return point_in_front(em, root, x, n, rng, y);
  float pick = rng.uniform() * cells.weights;
  int c = 0;
  while (c + 1 < cells.count && (cells.cell[size_t(c)].weight <= 0 || pick >= cells.cell[size_t(c)].weight)) {
    pick -= cells.cell[size_t(c)].weight;
    ++c;
  }
  if (!(cells.cell[size_t(c)].weight > 0)) return false;  // rounding ran past the last cell with a weight
  RadiosityNode part = em;
  part.u0 = cells.cell[size_t(c)].u0;
  part.v0 = cells.cell[size_t(c)].v0;
  part.size = cells.cell[size_t(c)].size;
  return point_in_front(part, root, x, n, rng, y);
}

}  // namespace loom::render
