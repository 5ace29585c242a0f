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
// half as wide as their distance from x (1, 4, 16 or 64), each with its exact
// form factor; a cell is drawn with probability proportional to it and a point
// uniformly inside, so the visibility's mean is weighted cell by cell the way
// the light arrives.
#pragma once

#include <array>
#include <cmath>

#include "common/math.h"
#include "common/rng.h"
#include "renderer/radiosity/form_factor.h"
#include "renderer/radiosity/hierarchy.h"

namespace loom::render {

struct ElementCells {
  struct Cell {
    float u0, v0, size, ff;
  };
  std::array<Cell, 64> cell;
  int count = 0;
  float total = 0;  // the element's form factor from x, the cells' sum
};

// Cuts element `em` (of a root with corners `root`, centroid `centre`) into
// cells as seen from x with unit normal n, each with its form factor clipped to
// x's side (point_polygon_form_factor).
inline void element_cells(const RadiosityNode& em, const std::array<Vec3, 4>& root, Vec3 centre, Vec3 x, Vec3 n,
                          ElementCells& out) {
  const float width = std::sqrt(em.area);
  const float distance = length(centre - x);
  int depth = 0;
  while (depth < 3 && width > 0.5f * distance * float(1 << depth)) ++depth;
  out.count = 0;
  out.total = 0;
  if (depth == 0) {
    out.cell[0] = {em.u0, em.v0, em.size, point_polygon_form_factor(x, n, em.corners)};
    out.total = out.cell[0].ff;
    out.count = 1;
    return;
  }
  const int per_axis = 1 << depth;
  const float size = em.size / float(per_axis);
  for (int j = 0; j < per_axis; ++j)
    for (int i = 0; i < per_axis; ++i) {
      const float u0 = em.u0 + float(i) * size, v0 = em.v0 + float(j) * size;
      const std::array<Vec3, 4> corners = {bilerp(root, u0, v0), bilerp(root, u0 + size, v0),
                                           bilerp(root, u0 + size, v0 + size), bilerp(root, u0, v0 + size)};
      const float ff = point_polygon_form_factor(x, n, corners);
      out.cell[size_t(out.count++)] = {u0, v0, size, ff};
      out.total += ff;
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
// proportional to its form factor, then a uniform point of its part in front
// of x's plane. False when none is found.
inline bool point_by_form_factor(const RadiosityNode& em, const std::array<Vec3, 4>& root, const ElementCells& cells,
                                 Vec3 x, Vec3 n, Rng& rng, Vec3& y) {
  if (!(cells.total > 0)) return false;
  if (cells.count == 1) return point_in_front(em, root, x, n, rng, y);
  float pick = rng.uniform() * cells.total;
  int c = 0;
  while (c + 1 < cells.count && (cells.cell[size_t(c)].ff <= 0 || pick >= cells.cell[size_t(c)].ff)) {
    pick -= cells.cell[size_t(c)].ff;
    ++c;
  }
  if (!(cells.cell[size_t(c)].ff > 0)) return false;  // rounding ran past the last cell with a form factor
  RadiosityNode part = em;
  part.u0 = cells.cell[size_t(c)].u0;
  part.v0 = cells.cell[size_t(c)].v0;
  part.size = cells.cell[size_t(c)].size;
  return point_in_front(part, root, x, n, rng, y);
}

}  // namespace loom::render
