// The software rasterizer of loom-pack's pictures (canvas.h).
#include "tools/pack/canvas.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "common/check.h"
#include "common/image.h"

namespace loom::pack_tool {
namespace {

// 5x7 glyphs, one string of 35 cells per character, row by row ('#' = ink).
struct Glyph {
  char c;
  const char* rows;
};
// clang-format off
constexpr Glyph kGlyphs[] = {
    {'0', ".###.#...##..###.#.###..##...#.###."},
    {'1', "..#...##....#....#....#....#...###."},
    {'2', ".###.#...#....#...#...#...#...#####"},
    {'3', "#####...#...#.....#.....##...#.###."},
    {'4', "...#...##..#.#.#..#.#####...#....#."},
    {'5', "######....####.....#....##...#.###."},
    {'6', "..##..#...#....####.#...##...#.###."},
    {'7', "#####....#...#...#...#....#....#..."},
    {'8', ".###.#...##...#.###.#...##...#.###."},
    {'9', ".###.#...##...#.####....#...#..##.."},
    {'A', ".###.#...##...#######...##...##...#"},
    {'B', "####.#...##...#####.#...##...#####."},
    {'C', ".###.#...##....#....#....#...#.###."},
    {'D', "###..#..#.#...##...##...##..#.###.."},
    {'E', "######....#....####.#....#....#####"},
    {'F', "######....#....####.#....#....#...."},
    {'G', ".###.#...##....#.####...##...#.####"},
    {'H', "#...##...##...#######...##...##...#"},
    {'I', ".###...#....#....#....#....#...###."},
    {'J', "..###...#....#....#....#.#..#..##.."},
    {'K', "#...##..#.#.#..##...#.#..#..#.#...#"},
    {'L', "#....#....#....#....#....#....#####"},
    {'M', "#...###.###.#.##.#.##...##...##...#"},
    {'N', "#...##...###..##.#.##..###...##...#"},
    {'O', ".###.#...##...##...##...##...#.###."},
    {'P', "####.#...##...#####.#....#....#...."},
    {'Q', ".###.#...##...##...##.#.##..#..##.#"},
    {'R', "####.#...##...#####.#.#..#..#.#...#"},
    {'S', ".#####....#.....###.....#....#####."},
    {'T', "#####..#....#....#....#....#....#.."},
    {'U', "#...##...##...##...##...##...#.###."},
    {'V', "#...##...##...##...##...#.#.#...#.."},
    {'W', "#...##...##...##.#.##.#.##.#.#.#.#."},
    {'X', "#...##...#.#.#...#...#.#.#...##...#"},
    {'Y', "#...##...#.#.#...#....#....#....#.."},
    {'Z', "#####....#...#...#...#...#....#####"},
    {'.', "..........................##...##.."},
    {',', ".....................##....#...#..."},
    {'-', "...............#####..............."},
    {'+', ".......#....#..#####..#....#......."},
    {':', "......##...##........##...##......."},
    {'/', ".........#...#...#...#...#........."},
    {'=', "..........#####.....#####.........."},
    {'(', "...#...#...#....#....#.....#.....#."},
    {')', ".#.....#.....#....#....#...#...#..."},
    {'%', "##...##..#...#...#...#...#..##...##"},
    {'_', "..............................#####"},
    {'?', ".###.#...#....#...#...#.........#.."},
    {' ', "..................................."},
};
// clang-format on

constexpr bool glyphs_well_formed() {
  for (const Glyph& g : kGlyphs) {
    int n = 0;
    while (g.rows[n] != '\0') ++n;
    if (n != 35) return false;
  }
  return true;
}
static_assert(glyphs_well_formed(), "every glyph has 7 rows of 5 cells");

const char* glyph_rows(char c) {
  if (c >= 'a' && c <= 'z') c = static_cast<char>(c - 'a' + 'A');
  for (const Glyph& g : kGlyphs)
    if (g.c == c) return g.rows;
  return glyph_rows('?');
}

uint8_t to_byte(float v) { return static_cast<uint8_t>(std::lround(std::clamp(v, 0.0f, 1.0f) * 255.0f)); }

// Distance from p to the segment a-b, and the parameter of the closest point.
float segment_distance(float px, float py, float ax, float ay, float bx, float by, float* t_out) {
  const float dx = bx - ax, dy = by - ay;
  const float len2 = dx * dx + dy * dy;
  float t = len2 > 0 ? ((px - ax) * dx + (py - ay) * dy) / len2 : 0.0f;
  t = std::clamp(t, 0.0f, 1.0f);
  *t_out = t;
  const float qx = ax + t * dx - px, qy = ay + t * dy - py;
  return std::sqrt(qx * qx + qy * qy);
}

}  // namespace

Rgb8 to_srgb8(const Rgb& linear) {
  return {to_byte(linear_to_srgb(linear.r)), to_byte(linear_to_srgb(linear.g)),
          to_byte(linear_to_srgb(linear.b))};
}

Rgb8 false_colour(float t) {
  // Control points in sRGB, chosen by hand for a monotone rise in lightness.
  static constexpr std::array<std::array<float, 3>, 5> kStops = {{
      {0.06f, 0.03f, 0.18f},
      {0.36f, 0.09f, 0.50f},
      {0.78f, 0.20f, 0.36f},
      {0.98f, 0.55f, 0.13f},
      {0.99f, 0.96f, 0.62f},
  }};
  if (!(t >= 0.0f)) t = 0.0f;  // NaN too
  t = std::min(t, 1.0f) * float(kStops.size() - 1);
  const size_t i = std::min(static_cast<size_t>(t), kStops.size() - 2);
  const float f = t - float(i);
  Rgb8 out;
  uint8_t* channels[3] = {&out.r, &out.g, &out.b};
  for (int c = 0; c < 3; ++c)
    *channels[c] = to_byte(kStops[i][size_t(c)] * (1 - f) + kStops[i + 1][size_t(c)] * f);
  return out;
}

Canvas::Canvas(int width, int height, Rgb8 background)
    : width_(width), height_(height), rgb_(size_t(width) * size_t(height) * 3),
      depth_(size_t(width) * size_t(height), std::numeric_limits<float>::infinity()) {
  LOOM_CHECK_GT(width, 0);
  LOOM_CHECK_GT(height, 0);
  for (size_t i = 0; i < rgb_.size(); i += 3) {
    rgb_[i] = background.r;
    rgb_[i + 1] = background.g;
    rgb_[i + 2] = background.b;
  }
}

Rgb8 Canvas::get(int x, int y) const {
  LOOM_CHECK(x >= 0 && x < width_ && y >= 0 && y < height_);
  const size_t i = (size_t(y) * size_t(width_) + size_t(x)) * 3;
  return {rgb_[i], rgb_[i + 1], rgb_[i + 2]};
}

void Canvas::set(int x, int y, Rgb8 c) {
  if (x < 0 || x >= width_ || y < 0 || y >= height_) return;
  const size_t i = (size_t(y) * size_t(width_) + size_t(x)) * 3;
  rgb_[i] = c.r;
  rgb_[i + 1] = c.g;
  rgb_[i + 2] = c.b;
}

void Canvas::blend(int x, int y, Rgb8 c, float alpha) {
  if (x < 0 || x >= width_ || y < 0 || y >= height_ || !(alpha > 0.0f)) return;
  alpha = std::min(alpha, 1.0f);
  const size_t i = (size_t(y) * size_t(width_) + size_t(x)) * 3;
  const uint8_t src[3] = {c.r, c.g, c.b};
  for (int k = 0; k < 3; ++k) {
    const float v = float(rgb_[i + size_t(k)]) * (1 - alpha) + float(src[k]) * alpha;
    rgb_[i + size_t(k)] = static_cast<unsigned char>(std::lround(std::clamp(v, 0.0f, 255.0f)));
  }
}

void Canvas::fill_rect(int x0, int y0, int x1, int y1, Rgb8 c) {
  for (int y = std::max(y0, 0); y < std::min(y1, height_); ++y)
    for (int x = std::max(x0, 0); x < std::min(x1, width_); ++x) set(x, y, c);
}

template <typename Coverage>
void Canvas::stroke(float x0, float y0, float x1, float y1, float width, Coverage&& coverage) {
  const float half = 0.5f * width + 1.0f;
  const int xa = std::max(0, static_cast<int>(std::floor(std::min(x0, x1) - half)));
  const int xb = std::min(width_ - 1, static_cast<int>(std::ceil(std::max(x0, x1) + half)));
  const int ya = std::max(0, static_cast<int>(std::floor(std::min(y0, y1) - half)));
  const int yb = std::min(height_ - 1, static_cast<int>(std::ceil(std::max(y0, y1) + half)));
  for (int y = ya; y <= yb; ++y) {
    for (int x = xa; x <= xb; ++x) {
      float t;
      const float d = segment_distance(float(x) + 0.5f, float(y) + 0.5f, x0, y0, x1, y1, &t);
      // Coverage of a pixel by a band of the given width, linear over one pixel.
      const float alpha = std::clamp(0.5f * width + 0.5f - d, 0.0f, 1.0f);
      if (alpha > 0) coverage(x, y, alpha, t);
    }
  }
}

void Canvas::line(float x0, float y0, float x1, float y1, Rgb8 c, float width) {
  if (!std::isfinite(x0) || !std::isfinite(y0) || !std::isfinite(x1) || !std::isfinite(y1)) return;
  stroke(x0, y0, x1, y1, width, [&](int x, int y, float alpha, float) { blend(x, y, c, alpha); });
}

void Canvas::circle(float cx, float cy, float radius, Rgb8 c, float width) {
  const int segments = std::max(24, static_cast<int>(radius * 1.5f));
  for (int k = 0; k < segments; ++k) {
    const float a0 = 2 * kPi * float(k) / float(segments);
    const float a1 = 2 * kPi * float(k + 1) / float(segments);
    line(cx + radius * std::cos(a0), cy + radius * std::sin(a0), cx + radius * std::cos(a1),
         cy + radius * std::sin(a1), c, width);
  }
}

void Canvas::fill_circle(float cx, float cy, float radius, Rgb8 c) {
  const int xa = static_cast<int>(std::floor(cx - radius - 1)), xb = static_cast<int>(std::ceil(cx + radius + 1));
  const int ya = static_cast<int>(std::floor(cy - radius - 1)), yb = static_cast<int>(std::ceil(cy + radius + 1));
  for (int y = ya; y <= yb; ++y)
    for (int x = xa; x <= xb; ++x) {
      const float d = std::hypot(float(x) + 0.5f - cx, float(y) + 0.5f - cy);
      blend(x, y, c, std::clamp(radius + 0.5f - d, 0.0f, 1.0f));
    }
}

void Canvas::text(int x, int y, std::string_view s, Rgb8 c, int scale) {
  for (const char ch : s) {
    const char* rows = glyph_rows(ch);
    for (int gy = 0; gy < 7; ++gy)
      for (int gx = 0; gx < 5; ++gx)
        if (rows[gy * 5 + gx] == '#') fill_rect(x + gx * scale, y + gy * scale, x + (gx + 1) * scale, y + (gy + 1) * scale, c);
    x += 6 * scale;
  }
}

int Canvas::text_width(std::string_view s, int scale) {
  return s.empty() ? 0 : (6 * static_cast<int>(s.size()) - 1) * scale;
}

void Canvas::triangle(const ScreenVertex& a, const ScreenVertex& b, const ScreenVertex& c) {
  const float area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
  if (!(std::fabs(area) > 1e-12f)) return;  // degenerate (or NaN)
  const int xa = std::max(0, static_cast<int>(std::floor(std::min({a.x, b.x, c.x}))));
  const int xb = std::min(width_ - 1, static_cast<int>(std::ceil(std::max({a.x, b.x, c.x}))));
  const int ya = std::max(0, static_cast<int>(std::floor(std::min({a.y, b.y, c.y}))));
  const int yb = std::min(height_ - 1, static_cast<int>(std::ceil(std::max({a.y, b.y, c.y}))));
  const float inv = 1.0f / area;
  for (int y = ya; y <= yb; ++y) {
    for (int x = xa; x <= xb; ++x) {
      const float px = float(x) + 0.5f, py = float(y) + 0.5f;
      // Barycentrics from signed sub-areas; a shared edge's pixels go to both
      // triangles, which is harmless under a depth test.
      const float wa = ((b.x - px) * (c.y - py) - (b.y - py) * (c.x - px)) * inv;
      const float wb = ((c.x - px) * (a.y - py) - (c.y - py) * (a.x - px)) * inv;
      const float wc = 1.0f - wa - wb;
      if (wa < 0 || wb < 0 || wc < 0) continue;
      const float depth = wa * a.depth + wb * b.depth + wc * c.depth;
      float& stored = depth_[size_t(y) * size_t(width_) + size_t(x)];
      if (!(depth < stored)) continue;
      stored = depth;
      set(x, y, to_srgb8(a.colour * wa + b.colour * wb + c.colour * wc));
    }
  }
}

void Canvas::line_3d(const ScreenVertex& a, const ScreenVertex& b, Rgb8 c, float width,
                     float hidden_alpha) {
  // Bias: a line lying on a surface must not hide in it.
  constexpr float kDepthBias = 1e-3f;
  stroke(a.x, a.y, b.x, b.y, width, [&](int x, int y, float alpha, float t) {
    const float depth = a.depth + t * (b.depth - a.depth);
    const bool visible = depth <= depth_[size_t(y) * size_t(width_) + size_t(x)] + kDepthBias;
    blend(x, y, c, visible ? alpha : alpha * hidden_alpha);
  });
}

Status Canvas::write_png(const std::filesystem::path& path) const {
  return write_png_rgb8(path, width_, height_, rgb_);
}

}  // namespace loom::pack_tool
