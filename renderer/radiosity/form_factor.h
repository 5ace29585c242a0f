// Point-to-polygon form factors (Lambert's formula), the radiosity solver's
// unoccluded transfer (renderer/radiosity/transfer.h, FormFactorRule::kPolygon).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>

#include "common/math.h"

namespace loom::render {

// The angle atan2(y, x) in [0, pi] for y >= 0, by an odd polynomial for atan on
// [0, 1] (least-squares minimax fit, 3.7e-8 rad in double; within float
// rounding of std::atan2 in float) after folding the octant: Lambert's formula
// takes four such angles per polygon, and std::atan2f was a sixth of a
// gathered room's time.
inline float angle_of(float y, float x) {
  const float ax = std::fabs(x);
  const bool steep = y > ax;
  const float t = steep ? ax / y : (ax > 0 ? y / ax : 0.0f);
  const float t2 = t * t;
  float p = -0.0040545293722049625f;
  p = p * t2 + 0.021862836204494f;
  p = p * t2 - 0.05591217986915657f;
  p = p * t2 + 0.09642189411793298f;
  p = p * t2 - 0.1390862803667154f;
  p = p * t2 + 0.19946565829985488f;
  p = p * t2 - 0.3332986087163008f;
  p = p * t2 + 0.9999993356382795f;
  float a = p * t;
  if (steep) a = 0.5f * kPi - a;
  return x < 0 ? kPi - a : a;
}

// Form factor from a differential area at x (unit normal n) to the part of the
// planar polygon `poly` above x's tangent plane (where n points), by Lambert's
// formula: F = |sum over edges of angle(R_i, R_i+1) n . unit(R_i x R_i+1)| / (2 pi),
// R_i = poly_i - x. Exact for an unoccluded polygon; never above 1.
inline float point_polygon_form_factor(Vec3 x, Vec3 n, const std::array<Vec3, 4>& poly) {
  // Sutherland-Hodgman against the plane: a convex quad keeps at most 5 corners.
  // Corners on the plane belong to the part kept (they shape it, at zero cosine);
  // a polygon with nothing strictly above the plane subtends nothing.
  // Heights within float noise of the plane (corners of neighbours that share
  // the plane, computed from other maps) count as on it: the noise is a few ulps
  // of the coordinates' magnitude.
  float magnitude = std::max({std::fabs(x.x), std::fabs(x.y), std::fabs(x.z)});
  std::array<float, 4> h;
  for (size_t i = 0; i < 4; ++i) {
    const Vec3& p = poly[i];
    magnitude = std::max({magnitude, std::fabs(p.x), std::fabs(p.y), std::fabs(p.z)});
    h[i] = dot(p - x, n);
  }
  for (float& v : h)
    if (std::fabs(v) <= 4e-6f * magnitude) v = 0;
  std::array<Vec3, 8> kept;
  int count = 0;
  bool above = false;
  for (int i = 0; i < 4; ++i) {
    const Vec3 a = poly[size_t(i)] - x, b = poly[size_t((i + 1) % 4)] - x;
    const float ha = h[size_t(i)], hb = h[size_t((i + 1) % 4)];
    above |= ha > 0;
    if (ha >= 0) kept[size_t(count++)] = a;
    if ((ha > 0 && hb < 0) || (ha < 0 && hb > 0)) kept[size_t(count++)] = a + (b - a) * (ha / (ha - hb));
  }
  if (!above) return 0.0f;
  if (count < 3) return 0.0f;
  float sum = 0;
  for (int i = 0; i < count; ++i) {
    const Vec3 a = kept[size_t(i)], b = kept[size_t((i + 1) % count)];
    const Vec3 c = cross(a, b);
    const float len = length(c);
    if (!(len > 0)) continue;
    sum += angle_of(len, dot(a, b)) * dot(c, n) / len;
  }
  return std::min(std::fabs(sum) * (0.5f * kInvPi), 1.0f);
}

}  // namespace loom::render
