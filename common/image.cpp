#include "common/image.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <new>
#include <span>
#include <string>

#include <ImathBox.h>
#include <half.h>
#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <ImfPixelType.h>

#include "common/atomic_file.h"

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wall"
#pragma GCC diagnostic ignored "-Wextra"
#pragma GCC diagnostic ignored "-Wpedantic"
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wdouble-promotion"
#pragma GCC diagnostic ignored "-Wcast-align"
#pragma GCC diagnostic ignored "-Wnull-dereference"
#pragma GCC diagnostic ignored "-Wimplicit-fallthrough"
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
#pragma GCC diagnostic ignored "-Wsign-compare"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wunused-function"
#define STB_IMAGE_WRITE_IMPLEMENTATION
#include <stb_image_write.h>
#pragma GCC diagnostic pop

namespace loom {
namespace {

// Limits on what Loom reads or writes: a side over 65536 pixels, or more than
// 2^28 pixels (3 GiB of float RGB), is a corrupt header or a mistake, and
// allocating for it would take the machine down instead of reporting it.
constexpr int64_t kMaxSide = 65536;
constexpr int64_t kMaxPixels = int64_t(1) << 28;

Status check_size(const std::filesystem::path& path, int64_t width, int64_t height) {
  if (width <= 0 || height <= 0)
    return error("{}: the image is empty ({} x {} pixels)", path.string(), width, height);
  if (width > kMaxSide || height > kMaxSide || width * height > kMaxPixels)
    return error("{}: the image size {} x {} is beyond Loom's limits ({} per side, {} pixels)",
                 path.string(), width, height, kMaxSide, kMaxPixels);
  return Status::ok();
}

Status check_image(const std::filesystem::path& path, const Image& image) {
  LOOM_RETURN_IF_ERROR(check_size(path, image.width(), image.height()));
  if (image.pixels().size() != size_t(image.width()) * size_t(image.height()))
    return error("{}: the image holds {} pixels, not {} x {}", path.string(),
                 image.pixels().size(), image.width(), image.height());
  return Status::ok();
}

// stb's write callback: appends to the AtomicFile and remembers the first failure.
struct PngSink {
  AtomicFile* file;
  Status status;
};

void png_sink_write(void* context, void* data, int size) {
  auto* sink = static_cast<PngSink*>(context);
  if (!sink->status || size <= 0) return;
  sink->status = sink->file->write(std::span<const std::byte>(static_cast<const std::byte*>(data),
                                                              static_cast<size_t>(size)));
}

Status write_png_bytes(const std::filesystem::path& path, int width, int height,
                       const unsigned char* rgb) {
  auto file = AtomicFile::create(path);
  if (!file) return file.status();
  PngSink sink{&*file, Status::ok()};
  if (!stbi_write_png_to_func(png_sink_write, &sink, width, height, 3, rgb, width * 3))
    return error("{}: PNG encoding failed", path.string());
  LOOM_RETURN_IF_ERROR(sink.status);
  return file->commit();
}

}  // namespace

Status write_exr(const std::filesystem::path& path, const Image& image, ExrPixelType type) {
  LOOM_RETURN_IF_ERROR(check_image(path, image));
  auto file = AtomicFile::create(path);
  if (!file) return file.status();
  try {
    const Imf::PixelType channel_type = type == ExrPixelType::kHalf ? Imf::HALF : Imf::FLOAT;
    Imf::Header header(image.width(), image.height());
    const char* kNames[3] = {"R", "G", "B"};
    for (const char* name : kNames) header.channels().insert(name, Imf::Channel(channel_type));
    // OpenEXR converts pixel types when reading but not when writing, so a half
    // file is written from a half copy (Imath's float -> half rounds to nearest).
    Imf::FrameBuffer frame;
    std::vector<Imath::half> halves;
    const char* base = reinterpret_cast<const char*>(image.pixels().data());
    size_t x_stride = sizeof(Rgb), channel_stride = sizeof(float);
    if (type == ExrPixelType::kHalf) {
      halves.reserve(image.pixels().size() * 3);
      for (const Rgb& p : image.pixels())
        for (int c = 0; c < 3; ++c) halves.emplace_back(p[c]);
      base = reinterpret_cast<const char*>(halves.data());
      x_stride = 3 * sizeof(Imath::half);
      channel_stride = sizeof(Imath::half);
    }
    const size_t y_stride = x_stride * size_t(image.width());
    for (int c = 0; c < 3; ++c)
      frame.insert(kNames[c], Imf::Slice(channel_type, const_cast<char*>(base + size_t(c) * channel_stride),
                                         x_stride, y_stride));
    // OpenEXR opens the temporary file by name; the OutputFile is closed (end of
    // scope) before commit renames it.
    Imf::OutputFile out(file->temp_path().c_str(), header);
    out.setFrameBuffer(frame);
    out.writePixels(image.height());
  } catch (const std::exception& e) {
    return error("{}: cannot write EXR: {}", path.string(), e.what());
  } catch (...) {
    return error("{}: cannot write EXR: unknown OpenEXR failure", path.string());
  }
  return file->commit();
}

Result<Image> read_exr(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return error("{}: no such file", path.string());
  if (std::filesystem::is_directory(path, ec)) return error("{}: is a folder, not an EXR file", path.string());
  try {
    Imf::InputFile in(path.c_str());
    const Imath::Box2i window = in.header().dataWindow();
    const int64_t width = int64_t(window.max.x) - window.min.x + 1;
    const int64_t height = int64_t(window.max.y) - window.min.y + 1;
    LOOM_RETURN_IF_ERROR(check_size(path, width, height));

    const Imf::ChannelList& channels = in.header().channels();
    const auto usable = [&](const char* name) -> Result<bool> {
      const Imf::Channel* channel = channels.findChannel(name);
      if (!channel) return false;
      if (channel->xSampling != 1 || channel->ySampling != 1)
        return error("{}: channel {} is subsampled, which Loom does not read", path.string(), name);
      return true;
    };
    bool has[3] = {};
    const char* kRgb[3] = {"R", "G", "B"};
    for (int c = 0; c < 3; ++c) {
      auto found = usable(kRgb[c]);
      if (!found) return found.status();
      has[c] = *found;
    }
    auto has_y = usable("Y");
    if (!has_y) return has_y.status();
    const bool grey = !has[0] && !has[1] && !has[2];
    if (grey && !*has_y) {
      std::string names;
      for (auto it = channels.begin(); it != channels.end(); ++it)
        names += (names.empty() ? "" : ", ") + std::string(it.name());
      return error("{}: the EXR has no R, G, B or Y channel (it has: {})", path.string(),
                   names.empty() ? "none" : names);
    }

    Image image(static_cast<int>(width), static_cast<int>(height));
    // Slice::Make offsets the base pointer by the data window's origin, so
    // windows that do not start at (0,0) land at pixel (0,0) of the image.
    char* base = reinterpret_cast<char*>(image.pixels().data());
    const size_t x_stride = sizeof(Rgb), y_stride = sizeof(Rgb) * size_t(width);
    Imf::FrameBuffer frame;
    if (grey) {
      frame.insert("Y", Imf::Slice::Make(Imf::FLOAT, base + offsetof(Rgb, r), window, x_stride, y_stride));
    } else {
      // A missing channel's slice is filled with 0 by OpenEXR.
      frame.insert("R", Imf::Slice::Make(Imf::FLOAT, base + offsetof(Rgb, r), window, x_stride, y_stride));
      frame.insert("G", Imf::Slice::Make(Imf::FLOAT, base + offsetof(Rgb, g), window, x_stride, y_stride));
      frame.insert("B", Imf::Slice::Make(Imf::FLOAT, base + offsetof(Rgb, b), window, x_stride, y_stride));
    }
    in.setFrameBuffer(frame);
    in.readPixels(window.min.y, window.max.y);
    if (grey)
      for (Rgb& p : image.pixels()) p.g = p.b = p.r;
    return image;
  } catch (const std::bad_alloc&) {
    return error("{}: not enough memory to read the EXR", path.string());
  } catch (const std::exception& e) {
    return error("{}: cannot read EXR: {}", path.string(), e.what());
  } catch (...) {
    return error("{}: cannot read EXR: unknown OpenEXR failure", path.string());
  }
}

float linear_to_srgb(float linear) {
  const double v = std::isnan(linear) ? 0.0 : std::clamp(double(linear), 0.0, 1.0);
  const double encoded = v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1 / 2.4) - 0.055;
  return static_cast<float>(encoded);
}

Status write_png(const std::filesystem::path& path, const Image& image, float exposure_stops) {
  LOOM_RETURN_IF_ERROR(check_image(path, image));
  if (!std::isfinite(exposure_stops))
    return error("{}: the exposure ({} stops) is not a finite number", path.string(), exposure_stops);
  const float scale = std::exp2(exposure_stops);
  std::vector<unsigned char> rgb(image.pixels().size() * 3);
  for (size_t i = 0; i < image.pixels().size(); ++i) {
    const Rgb p = image.pixels()[i];
    for (int c = 0; c < 3; ++c) {
      const float encoded = linear_to_srgb(p[c] * scale);  // clamps, NaN -> 0
      rgb[3 * i + size_t(c)] = static_cast<unsigned char>(std::lround(encoded * 255.0f));
    }
  }
  return write_png_bytes(path, image.width(), image.height(), rgb.data());
}

Status write_png_rgb8(const std::filesystem::path& path, int width, int height,
                      const std::vector<unsigned char>& rgb) {
  LOOM_RETURN_IF_ERROR(check_size(path, width, height));
  if (rgb.size() != size_t(width) * size_t(height) * 3)
    return error("{}: {} bytes given for a {} x {} RGB image (needs {})", path.string(), rgb.size(),
                 width, height, size_t(width) * size_t(height) * 3);
  return write_png_bytes(path, width, height, rgb.data());
}

}  // namespace loom
