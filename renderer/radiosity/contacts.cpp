// Splitting plain quads along their contacts with other surfaces
// (renderer/radiosity/contacts.h).
#include "renderer/radiosity/contacts.h"

#include <algorithm>
#include <cmath>
#include <cstddef>

namespace loom::render {
namespace {

// The segment where `other` meets the plane through c with unit normal n: its
// corners on the plane and its edges' crossings, the farthest two of them.
bool meet_plane(const Quad& other, Vec3 c, Vec3 n, float tolerance, Vec3& a, Vec3& b) {
  std::array<float, 4> h{};
  bool any_off = false;
  for (size_t k = 0; k < 4; ++k) {
    h[k] = dot(other[k] - c, n);
    if (std::fabs(h[k]) <= tolerance) h[k] = 0;
    any_off |= h[k] != 0;
  }
  if (!any_off) return false;  // coplanar: no line
  std::vector<Vec3> points;
  for (size_t i = 0; i < 4; ++i) {
    const size_t j = (i + 1) % 4;
    if (h[i] == 0) points.push_back(other[i]);
    if ((h[i] < 0 && h[j] > 0) || (h[i] > 0 && h[j] < 0))
      points.push_back(other[i] + (other[j] - other[i]) * (h[i] / (h[i] - h[j])));
  }
  float best = 0;
  for (size_t i = 0; i < points.size(); ++i)
    for (size_t j = i + 1; j < points.size(); ++j) {
      const float d = length(points[j] - points[i]);
      if (d > best) {
        best = d;
        a = points[i];
        b = points[j];
      }
    }
  if (!(best > tolerance)) return false;
  a = a - n * dot(a - c, n);
  b = b - n * dot(b - c, n);
  return true;
}

// Splits `piece` by the line through a and b when the line crosses it from
// one side to the opposite one, both crossings at least `margin` from the
// corners, and the contact [a, b] runs along the chord for at least `margin`;
// true with the two parts in `first` and `second`.
bool split_piece(const Quad& piece, Vec3 n, Vec3 a, Vec3 b, float tolerance, float margin, Quad& first,
                 Quad& second) {
  const Vec3 d = b - a;
  const float d2 = dot(d, d);
  if (!(d2 > 0)) return false;
  // Signed side of each corner: n . (d x (p - a)) > 0 on one side.
  std::array<float, 4> s{};
  for (size_t k = 0; k < 4; ++k) {
    s[k] = dot(n, cross(d, piece[k] - a)) / std::sqrt(d2);  // distance from the line
    if (std::fabs(s[k]) <= tolerance) return false;         // through a corner
  }
  // The sides the line crosses.
  std::array<int, 2> crossed{};
  std::array<Vec3, 2> at{};
  int count = 0;
  for (size_t i = 0; i < 4; ++i) {
    const size_t j = (i + 1) % 4;
    if ((s[i] < 0) == (s[j] < 0)) continue;
    if (count == 2) return false;
    const Vec3 x = piece[i] + (piece[j] - piece[i]) * (s[i] / (s[i] - s[j]));
    if (length(x - piece[i]) < margin || length(x - piece[j]) < margin) return false;
    crossed[size_t(count)] = int(i);
    at[size_t(count)] = x;
    ++count;
  }
  if (count != 2 || crossed[1] - crossed[0] != 2) return false;  // adjacent sides: a triangle and a pentagon
  // The contact must run along the chord for at least `margin`: a contact
  // that ends inside the piece is carried on to the piece's sides (an extra
  // edge where the light is continuous costs links, not accuracy; a box on a
  // floor cuts out its footprint), one that only touches it does not cut it.
  const float len = std::sqrt(d2);
  const float t0 = dot(at[0] - a, d) / d2, t1 = dot(at[1] - a, d) / d2;
  const float overlap = (std::min(1.0f, std::max(t0, t1)) - std::max(0.0f, std::min(t0, t1))) * len;
  if (!(overlap >= margin)) return false;
  if (crossed[0] == 0) {  // sides q0q1 and q2q3
    first = {piece[0], at[0], at[1], piece[3]};
    second = {at[0], piece[1], piece[2], at[1]};
  } else {  // sides q1q2 and q3q0
    first = {piece[0], piece[1], at[0], at[1]};
    second = {at[1], at[0], piece[2], piece[3]};
  }
  return true;
}

// Contact segments on one line that overlap or touch (two quads that together
// span a face, such as a wall made of two halves) merged into one.
std::vector<std::array<Vec3, 2>> merge_collinear(std::vector<std::array<Vec3, 2>> segments, float tolerance) {
  bool merged = true;
  while (merged) {
    merged = false;
    for (size_t i = 0; i < segments.size() && !merged; ++i)
      for (size_t j = i + 1; j < segments.size() && !merged; ++j) {
        const Vec3 a = segments[i][0], b = segments[i][1];
        const Vec3 d = b - a;
        const float len = length(d);
        if (!(len > 0)) continue;
        const Vec3 u = d / len;
        auto off_line = [&](Vec3 p) { return length(cross(p - a, u)); };
        const Vec3 c = segments[j][0], e = segments[j][1];
        if (off_line(c) > tolerance || off_line(e) > tolerance) continue;
        float lo = 0, hi = len;
        const float tc = dot(c - a, u), te = dot(e - a, u);
        if (std::max(tc, te) < lo - tolerance || std::min(tc, te) > hi + tolerance) continue;  // a gap
        lo = std::min({lo, tc, te});
        hi = std::max({hi, tc, te});
        segments[i] = {a + u * lo, a + u * hi};
        segments.erase(segments.begin() + std::ptrdiff_t(j));
        merged = true;
      }
  }
  return segments;
}

// The outline of `other` on the plane through c with unit normal n, when
// `other` lies parallel to the plane and nearer to it than kNearFraction of
// its own width (but not in it): its four sides projected, appended to
// `segments`. Such a surface hides its footprint from the light on its far
// side as a contact would (a lamp hanging under a ceiling).
void near_outline(const Quad& other, Vec3 c, Vec3 n, float tolerance,
                  std::vector<std::array<Vec3, 2>>& segments) {
  const Vec3 raw = cross(other[1] - other[0], other[3] - other[0]);
  const float area = length(raw);
  if (!(area > 0) || !std::isfinite(area)) return;
  if (std::fabs(dot(raw / area, n)) < kNearParallel) return;
  const float reach = kNearFraction * std::sqrt(area);
  for (const Vec3& p : other) {
    const float h = std::fabs(dot(p - c, n));
    if (h <= tolerance || h > reach) return;
  }
  for (size_t i = 0; i < 4; ++i) {
    const Vec3 a = other[i], b = other[(i + 1) % 4];
    segments.push_back({a - n * dot(a - c, n), b - n * dot(b - c, n)});
  }
}

}  // namespace

std::vector<Quad> split_at_contacts(const Quad& quad, const std::vector<Quad>& others, float tolerance,
                                    float min_width) {
  std::vector<Quad> pieces{quad};
  const Vec3 raw = cross(quad[1] - quad[0], quad[3] - quad[0]);
  const float raw_length = length(raw);
  if (!(raw_length > 0) || !std::isfinite(raw_length)) return pieces;
  const Vec3 n = raw / raw_length;
  std::vector<std::array<Vec3, 2>> segments;
  for (const Quad& other : others) {
    Vec3 a, b;
    if (meet_plane(other, quad[0], n, tolerance, a, b))
      segments.push_back({a, b});
    else
      near_outline(other, quad[0], n, tolerance, segments);
  }
  for (const auto& [a, b] : merge_collinear(std::move(segments), tolerance)) {
    if (pieces.size() >= kMaxContactPieces) break;
    std::vector<Quad> next;
    for (const Quad& piece : pieces) {
      Quad first, second;
      if (split_piece(piece, n, a, b, tolerance, min_width, first, second)) {
        next.push_back(first);
        next.push_back(second);
      } else {
        next.push_back(piece);
      }
    }
    pieces = std::move(next);
  }
  return pieces;
}

}  // namespace loom::render
