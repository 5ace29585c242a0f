// Images: linear float RGB in memory, OpenEXR on disk, PNG previews.
//
// Row 0 is the top of the image. Pixels hold linear radiance (or whatever the
// producer says); nothing is gamma-encoded except the PNG preview.
#pragma once

#include <cstddef>
#include <filesystem>
#include <vector>

#include "common/math.h"
#include "common/status.h"

namespace loom {

class Image {
 public:
  Image() = default;
  Image(int width, int height) : width_(width), height_(height), pixels_(size_t(width) * height) {}

  int width() const { return width_; }
  int height() const { return height_; }
  bool empty() const { return pixels_.empty(); }
  Rgb& at(int x, int y) { return pixels_[size_t(y) * width_ + x]; }
  const Rgb& at(int x, int y) const { return pixels_[size_t(y) * width_ + x]; }
  std::vector<Rgb>& pixels() { return pixels_; }
  const std::vector<Rgb>& pixels() const { return pixels_; }

 private:
  int width_ = 0, height_ = 0;
  std::vector<Rgb> pixels_;
};

enum class ExrPixelType { kFloat, kHalf };

// Writes R,G,B channels atomically (temporary file + rename).
Status write_exr(const std::filesystem::path& path, const Image& image,
                 ExrPixelType type = ExrPixelType::kFloat);
// Reads an EXR's R,G,B channels (missing channels read as 0; a Y-only file is grey).
Result<Image> read_exr(const std::filesystem::path& path);

// An 8-bit sRGB preview: value * 2^exposure_stops, clamped, sRGB-encoded. Atomic.
Status write_png(const std::filesystem::path& path, const Image& image, float exposure_stops = 0.0f);
// Already 8-bit RGB rows (for false-colour error maps and charts), row 0 at top. Atomic.
Status write_png_rgb8(const std::filesystem::path& path, int width, int height,
                      const std::vector<unsigned char>& rgb);

// The sRGB transfer function of a linear value in [0,1].
float linear_to_srgb(float linear);

}  // namespace loom
