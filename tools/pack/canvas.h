// A small software rasterizer for loom-pack's pictures (tools/pack/show.h).
//
// An 8-bit sRGB canvas, row 0 at the top, with antialiased lines and circles, a
// built-in 5x7 bitmap font (digits, capitals and a few signs; lower case is
// drawn as capitals), a false-colour map, and z-buffered triangles with
// per-vertex linear colours for 3D plots. Coordinates are in pixels with pixel
// (x, y) covering [x, x+1) x [y, y+1); anything outside the canvas is clipped.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string_view>
#include <vector>

#include "common/math.h"
#include "common/status.h"

namespace loom::pack_tool {

struct Rgb8 {
  uint8_t r = 0, g = 0, b = 0;
  constexpr bool operator==(const Rgb8&) const = default;
};

// A linear colour (components clamped to [0, 1]) encoded as sRGB.
Rgb8 to_srgb8(const Rgb& linear);
// The false-colour map of t in [0, 1] (clamped; NaN reads as 0): dark violet,
// purple, red, orange, pale yellow; brightness rises monotonically with t.
Rgb8 false_colour(float t);

// A vertex of a z-buffered triangle: screen position, depth (smaller is
// nearer) and a linear colour.
struct ScreenVertex {
  float x = 0, y = 0, depth = 0;
  Rgb colour;
};

class Canvas {
 public:
  Canvas(int width, int height, Rgb8 background);

  int width() const { return width_; }
  int height() const { return height_; }
  Rgb8 get(int x, int y) const;
  void set(int x, int y, Rgb8 c);
  void blend(int x, int y, Rgb8 c, float alpha);
  void fill_rect(int x0, int y0, int x1, int y1, Rgb8 c);  // [x0, x1) x [y0, y1)

  // Antialiased segment of the given width between pixel-space points.
  void line(float x0, float y0, float x1, float y1, Rgb8 c, float width = 1.0f);
  void circle(float cx, float cy, float radius, Rgb8 c, float width = 1.0f);
  void fill_circle(float cx, float cy, float radius, Rgb8 c);

  // Text with its top-left corner at (x, y); glyphs are 5x7 cells of `scale`
  // pixels, advancing 6 * scale.
  void text(int x, int y, std::string_view s, Rgb8 c, int scale = 1);
  static int text_width(std::string_view s, int scale = 1);
  static int text_height(int scale = 1) { return 7 * scale; }

  // z-buffered (the buffer starts at +infinity): a pixel whose centre lies
  // inside the triangle and nearer than what is there takes the interpolated
  // colour.
  void triangle(const ScreenVertex& a, const ScreenVertex& b, const ScreenVertex& c);
  // A depth-tested segment: drawn fully where it is in front of the z-buffer,
  // with `hidden_alpha` where it is behind. Does not write depth.
  void line_3d(const ScreenVertex& a, const ScreenVertex& b, Rgb8 c, float width, float hidden_alpha);

  const std::vector<unsigned char>& rgb() const { return rgb_; }
  // Atomic PNG (common/image.h); errors name the file.
  Status write_png(const std::filesystem::path& path) const;

 private:
  template <typename Coverage>
  void stroke(float x0, float y0, float x1, float y1, float width, Coverage&& coverage);

  int width_, height_;
  std::vector<unsigned char> rgb_;
  std::vector<float> depth_;
};

}  // namespace loom::pack_tool
