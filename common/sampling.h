// Sampling routines: maps from the unit square to directions and points, with
// their densities. Directions are in a local frame whose +z is the normal.
#pragma once

#include <cmath>
#include <numbers>

#include "common/math.h"

namespace loom {

// A point of the plane in scalar type T (float for rendering, double for the
// exact bin tables).
template <typename T>
struct Point2 {
  T x = 0, y = 0;
};

// Shirley–Chiu concentric map from [-1,1]^2 to the unit disk (area preserving up to
// the constant pi/4).
template <typename T>
Point2<T> concentric_square_to_disk(T a, T b) {
  if (a == 0 && b == 0) return {0, 0};
  const T quarter_pi = T(std::numbers::pi) / 4;
  T r, phi;
  if (std::fabs(a) > std::fabs(b)) {
    r = a;
    phi = quarter_pi * (b / a);
  } else {
    r = b;
    phi = 2 * quarter_pi - quarter_pi * (a / b);
  }
  return {r * std::cos(phi), r * std::sin(phi)};
}
inline Vec2 concentric_square_to_disk(float a, float b) {
  const Point2<float> p = concentric_square_to_disk<float>(a, b);
  return {p.x, p.y};
}

// Inverse of concentric_square_to_disk.
template <typename T>
Point2<T> concentric_disk_to_square(T x, T y) {
  const T r = std::sqrt(x * x + y * y);
  if (r == 0) return {0, 0};
  const T four_over_pi = 4 / T(std::numbers::pi);
  if (std::fabs(x) > std::fabs(y)) {
    const T a = std::copysign(r, x);
    return {a, a * four_over_pi * std::atan(y / x)};
  }
  const T b = std::copysign(r, y);
  return {b * four_over_pi * std::atan(x / y), b};
}
inline Vec2 concentric_disk_to_square(float x, float y) {
  const Point2<float> p = concentric_disk_to_square<float>(x, y);
  return {p.x, p.y};
}

// Cosine-weighted hemisphere direction from u in [0,1)^2; pdf = cos(theta)/pi.
inline Vec3 sample_cosine_hemisphere(float u1, float u2) {
  const Vec2 d = concentric_square_to_disk(2 * u1 - 1, 2 * u2 - 1);
  const float z = std::sqrt(std::max(0.0f, 1 - d.x * d.x - d.y * d.y));
  return {d.x, d.y, z};
}
inline float cosine_hemisphere_pdf(float cos_theta) { return std::max(0.0f, cos_theta) * kInvPi; }

// Uniform point in a triangle as barycentrics (b1, b2) of v1 and v2 (Heitz 2019 low-distortion).
inline Vec2 sample_uniform_triangle(float u1, float u2) {
  float b0, b1;
  if (u1 < u2) {
    b0 = u1 / 2;
    b1 = u2 - b0;
  } else {
    b1 = u2 / 2;
    b0 = u1 - b1;
  }
  return {b1, 1 - b0 - b1};
}

// Power heuristic (beta = 2) weight for a sample of pdf `pdf_a` against `pdf_b`.
inline float power_heuristic(float pdf_a, float pdf_b) {
  const float a2 = pdf_a * pdf_a;
  const float b2 = pdf_b * pdf_b;
  return a2 + b2 > 0 ? a2 / (a2 + b2) : 0.0f;
}

}  // namespace loom
