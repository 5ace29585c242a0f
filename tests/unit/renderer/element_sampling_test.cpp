// Points of an element drawn by form factor (renderer/gather/element_sampling.h).
#include "renderer/gather/element_sampling.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "common/rng.h"
#include "renderer/radiosity/hierarchy.h"

namespace loom::render {
namespace {

// A unit square emitter standing on the floor's edge (the plane x = 0, facing
// +x), as a root node.
RadiosityNode standing_square() {
  RadiosityNode n;
  const std::array<Vec3, 4> corners = {Vec3(0, 0, 0), Vec3(0, 1, 0), Vec3(0, 1, 1), Vec3(0, 0, 1)};
  n.corners = corners;
  init_node_geometry(n, corners);
  return n;
}

// Proves what the light through a visibility that differs between near and
// far parts is weighted by: seen from a floor point 5 cm from the hinge,
// with only the square's lower half (y < 1/2, nearest the floor) visible, the
// fraction of the square's light that arrives is the lower half's form factor
// over the whole's (exact, Lambert's formula), 0.962; the mean
// visibility of points drawn by form factor must be that within four standard
// errors plus 0.005 (the cells' weights by the disk formula beyond twice their
// width: measured +0.0026), where uniform points by area give 1/2.
TEST(ElementSampling, VisibilityIsWeightedByFormFactor) {
  const RadiosityNode em = standing_square();
  const Vec3 x(0.05f, 0, 0.5f), n(0, 1, 0);
  const std::array<Vec3, 4> lower = {Vec3(0, 0, 0), Vec3(0, 0.5f, 0), Vec3(0, 0.5f, 1), Vec3(0, 0, 1)};
  const double f_lower = double(point_polygon_form_factor(x, n, lower));
  const double f_all = double(point_polygon_form_factor(x, n, em.corners));
  const double exact = f_lower / f_all;
  ElementCells cells;
  element_cells(em, em.corners, Vec3(0, 0.5f, 0.5f), x, n, cells);
  EXPECT_EQ(cells.count, 16);  // 1 wide, 0.5 away: 4 x 4 cells
  EXPECT_EQ(double(cells.total), f_all);
  Rng rng(11);
  constexpr int kDraws = 200000;
  int visible = 0, uniform_visible = 0;
  for (int k = 0; k < kDraws; ++k) {
    Vec3 y;
    ASSERT_TRUE(point_by_form_factor(em, em.corners, cells, x, n, rng, y));
    ASSERT_GT(dot(y - x, n), 0.0f);
    if (y.y < 0.5f) ++visible;
    ASSERT_TRUE(point_in_front(em, em.corners, x, n, rng, y));
    if (y.y < 0.5f) ++uniform_visible;
  }
  const double mean = double(visible) / kDraws, sigma = std::sqrt(mean * (1 - mean) / kDraws);
  std::printf("visible lower half: by form factor %.4f, by area %.4f, exact %.4f (sigma %.4f)\n", mean,
              double(uniform_visible) / kDraws, exact, sigma);
  EXPECT_GT(exact, 0.8);
  EXPECT_NEAR(mean, exact, 0.005 + 4 * sigma);
  EXPECT_NEAR(double(uniform_visible) / kDraws, 0.5, 4 * 0.5 / std::sqrt(double(kDraws)));
}

// Proves a far element low over x's horizon is weighted by x's cosine: a
// 0.3 x 0.3 lamp standing 2 away from a point of a floor, 1.4 to 10 degrees
// above it, of which only the part above 0.23 is visible (as self-shadowing
// by a periodic micro-geometry hides the lowest light first). The visible
// fraction of its light is the visible part's form factor over the whole's
// (exact, Lambert's formula), 0.573; points drawn by form factor must give
// that within four standard errors plus 0.01 (what is left inside a cell:
// measured 0.564).
// As one cell (its width under half its distance), uniform points gave the
// visible area's share, 0.40: gathered lamps at a wall's side read a wicker
// wall's direct light 1.8% dark at 8 degrees and 4% at 2 to 15.
TEST(ElementSampling, ElementLowOverTheHorizonIsWeightedByTheReceiversCosine) {
  RadiosityNode em;
  const std::array<Vec3, 4> corners = {Vec3(2, -0.15f, 0.05f), Vec3(2, -0.15f, 0.35f), Vec3(2, 0.15f, 0.35f),
                                       Vec3(2, 0.15f, 0.05f)};
  em.corners = corners;
  init_node_geometry(em, corners);
  const Vec3 x(0, 0, 0), n(0, 0, 1);
  constexpr float kCut = 0.23f;
  const std::array<Vec3, 4> upper = {Vec3(2, -0.15f, kCut), Vec3(2, -0.15f, 0.35f), Vec3(2, 0.15f, 0.35f),
                                     Vec3(2, 0.15f, kCut)};
  const double exact =
      double(point_polygon_form_factor(x, n, upper)) / double(point_polygon_form_factor(x, n, em.corners));
  ElementCells cells;
  element_cells(em, em.corners, Vec3(2, 0, 0.2f), x, n, cells);
  EXPECT_EQ(cells.count, 16);
  Rng rng(12);
  constexpr int kDraws = 200000;
  int visible = 0;
  for (int k = 0; k < kDraws; ++k) {
    Vec3 y;
    ASSERT_TRUE(point_by_form_factor(em, em.corners, cells, x, n, rng, y));
    if (y.z > kCut) ++visible;
  }
  const double mean = double(visible) / kDraws, sigma = std::sqrt(mean * (1 - mean) / kDraws);
  std::printf("lamp low over the horizon, visible above %.2f: by form factor %.4f, exact %.4f (sigma %.4f), by area %.4f\n",
              double(kCut), mean, exact, sigma, (0.35 - double(kCut)) / 0.3);
  EXPECT_NEAR(mean, exact, 0.01 + 4 * sigma);
}

// Proves a far element stays one cell (its own form factor, uniform points),
// the total is the element's exact form factor however it is cut, and the
// cells' weights sum to it within the disk formula's few percent.
TEST(ElementSampling, CellsByDistanceSumToTheElementsFormFactor) {
  const RadiosityNode em = standing_square();
  const Vec3 centre(0, 0.5f, 0.5f), n = normalize(Vec3(-1, 0.2f, 0.1f));
  for (const float d : {0.1f, 0.4f, 0.9f, 1.5f, 3.0f}) {
    const Vec3 x(d, 0.5f, 0.5f);
    ElementCells cells;
    element_cells(em, em.corners, centre, x, n, cells);
    const double whole = double(point_polygon_form_factor(x, n, em.corners));
    ASSERT_GT(whole, 0.0);
    EXPECT_EQ(double(cells.total), whole) << "distance " << d;
    EXPECT_NEAR(double(cells.weights), whole, 0.05 * whole) << "distance " << d;
    EXPECT_EQ(cells.count, d >= 2.0f ? 1 : (d >= 1.0f ? 4 : 16)) << "distance " << d;
  }
}

}  // namespace
}  // namespace loom::render
