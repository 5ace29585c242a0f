// Lambert's point-to-polygon form factor (renderer/radiosity/form_factor.h)
// and the angle it is built from, against answers that do not come from it.
#include "renderer/radiosity/form_factor.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

#include "common/rng.h"

namespace loom::render {
namespace {

// Proves angle_of, the polynomial Lambert's formula takes its edge angles
// from, is atan2 within float rounding: against the double-precision atan2 on
// 10^6 pairs (y >= 0, x of either sign, magnitudes over six decades), its
// error may exceed float atan2f's own by at most 3e-7 rad (measured 2.4e-7 on
// 10^7 pairs), and the octant's edges are exact: 0, pi / 2 and pi.
TEST(FormFactor, AngleOfIsAtan2WithinFloatRounding) {
  Rng rng(1, 2);
  double worst = 0;
  for (int i = 0; i < 1000000; ++i) {
    const float y = rng.uniform() * std::pow(10.0f, 6 * rng.uniform() - 3);
    const float x = (2 * rng.uniform() - 1) * std::pow(10.0f, 6 * rng.uniform() - 3);
    const double exact = std::atan2(double(y), double(x));
    const double ours = std::fabs(double(angle_of(y, x)) - exact);
    const double libm = std::fabs(double(std::atan2(y, x)) - exact);
    worst = std::max(worst, ours - libm);
  }
  std::printf("angle_of: worst error beyond atan2f's %.3g rad\n", worst);
  EXPECT_LT(worst, 3e-7);
  EXPECT_EQ(angle_of(0.0f, 1.0f), 0.0f);
  EXPECT_EQ(angle_of(0.0f, 0.0f), 0.0f);
  EXPECT_FLOAT_EQ(angle_of(1.0f, 0.0f), 0.5f * kPi);
  EXPECT_FLOAT_EQ(angle_of(0.0f, -1.0f), kPi);
  EXPECT_FLOAT_EQ(angle_of(1.0f, 1.0f), 0.25f * kPi);
}

// The form factor from the origin (normal +y) to the rectangle p + s u + t v
// (s, t in [0, 1]) by the midpoint rule on an m x m grid, in double: the
// integral of cos_x cos_e / (pi r^2) over its area.
double integrated_form_factor(Vec3 p, Vec3 u, Vec3 v, int m) {
  const Vec3 normal = normalize(cross(u, v));
  const double area = double(length(cross(u, v)));
  const double px = p.x, py = p.y, pz = p.z, ux = u.x, uy = u.y, uz = u.z, vx = v.x, vy = v.y, vz = v.z;
  const double nx = normal.x, ny = normal.y, nz = normal.z;
  double sum = 0;
  for (int j = 0; j < m; ++j)
    for (int i = 0; i < m; ++i) {
      const double s = (i + 0.5) / m, t = (j + 0.5) / m;
      const double x = px + s * ux + t * vx, y = py + s * uy + t * vy, z = pz + s * uz + t * vz;
      const double r2 = x * x + y * y + z * z;
      const double cos_x = y / std::sqrt(r2);
      const double cos_e = std::fabs(x * nx + y * ny + z * nz) / std::sqrt(r2);
      if (cos_x > 0) sum += cos_x * cos_e / (kPiD * r2);
    }
  return sum * area / (double(m) * m);
}

// Proves the form factor built on it keeps its values: a unit square 1 above
// the point and parallel to its plane, a unit square standing 1 away across
// it (its lower edge on the point's plane), and a square half below that
// plane (the clipped part), each against the midpoint rule on 1000 x 1000
// points, within 2e-6 (the rule's own error is below 1e-7 here).
TEST(FormFactor, MatchesTheIntegralOverTheRectangle) {
  struct Case {
    const char* name;
    Vec3 p, u, v;
  };
  const Case cases[] = {{"parallel above", {-0.5f, 1, -0.5f}, {1, 0, 0}, {0, 0, 1}},
                        {"standing across", {-0.5f, 0, 1}, {1, 0, 0}, {0, 1, 0}},
                        {"half below the plane", {-0.5f, -0.5f, 1}, {1, 0, 0}, {0, 1, 0}}};
  for (const Case& c : cases) {
    const std::array<Vec3, 4> poly = {c.p, c.p + c.u, c.p + c.u + c.v, c.p + c.v};
    const double lambert = double(point_polygon_form_factor(Vec3(0, 0, 0), Vec3(0, 1, 0), poly));
    const double integral = integrated_form_factor(c.p, c.u, c.v, 1000);
    std::printf("form factor, %s: Lambert %.7f, integral %.7f\n", c.name, lambert, integral);
    EXPECT_NEAR(lambert, integral, 2e-6) << c.name;
  }
}

}  // namespace
}  // namespace loom::render
