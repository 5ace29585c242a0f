// Tests of EXR and PNG input/output (common/image.h).
#include "common/image.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <unistd.h>
#include <vector>

#include "common/atomic_file.h"
#include "common/rng.h"

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wall"
#pragma GCC diagnostic ignored "-Wextra"
#pragma GCC diagnostic ignored "-Wpedantic"
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wdouble-promotion"
#pragma GCC diagnostic ignored "-Wcast-align"
#pragma GCC diagnostic ignored "-Wnull-dereference"
#pragma GCC diagnostic ignored "-Wimplicit-fallthrough"
#pragma GCC diagnostic ignored "-Wsign-compare"
#pragma GCC diagnostic ignored "-Wunused-function"
#define STB_IMAGE_STATIC
#define STB_IMAGE_IMPLEMENTATION
#define STBI_ONLY_PNG
#include <stb/stb_image.h>
#pragma GCC diagnostic pop

namespace loom {
namespace {

namespace fs = std::filesystem;

// A fresh, empty folder per test, removed afterwards.
class ImageTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           (std::string("loom_image_test_") + info->name() + "_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path path(const std::string& name) const { return dir_ / name; }
  // Names in the folder, to check that no temporary file was left behind.
  std::vector<std::string> entries() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir_)) names.push_back(e.path().filename().string());
    return names;
  }
  fs::path dir_;
};

Image random_image(int width, int height, uint64_t seed) {
  Image image(width, height);
  Rng rng(seed);
  for (Rgb& p : image.pixels()) {
    // Spread over many octaves and both signs; exact in float by construction.
    for (int c = 0; c < 3; ++c)
      p[c] = (rng.uniform() - 0.25f) * std::exp2(static_cast<float>(int(rng.uniform_below(40)) - 20));
  }
  return image;
}

std::string read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary | std::ios::ate);
  std::string bytes(static_cast<size_t>(in.tellg()), '\0');
  in.seekg(0);
  in.read(bytes.data(), std::streamsize(bytes.size()));
  return bytes;
}

void write_bytes(const fs::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), std::streamsize(bytes.size()));
}

// A minimal uncompressed scanline OpenEXR file written by hand (not by OpenEXR,
// so the reader is checked against the file format, not against itself).
// `channels` must be sorted by name, as the format requires; `values(c, x, y)`
// gives channel c's float at absolute pixel (x, y) of the data window.
template <typename ValueFn>
std::string handmade_exr(const std::vector<std::string>& channels, int xmin, int ymin, int xmax,
                         int ymax, ValueFn values) {
  std::string out;
  const auto put_i32 = [&](int32_t v) { out.append(reinterpret_cast<const char*>(&v), 4); };
  const auto put_f32 = [&](float v) { out.append(reinterpret_cast<const char*>(&v), 4); };
  const auto put_u64 = [&](uint64_t v) { out.append(reinterpret_cast<const char*>(&v), 8); };
  const auto put_str = [&](const std::string& s) { out.append(s).push_back('\0'); };
  const auto attribute = [&](const std::string& name, const std::string& type, int32_t size) {
    put_str(name);
    put_str(type);
    put_i32(size);
  };
  put_i32(20000630);  // magic
  put_i32(2);         // version 2, single-part scanline
  int32_t chlist_size = 1;
  for (const auto& c : channels) chlist_size += int32_t(c.size()) + 1 + 16;
  attribute("channels", "chlist", chlist_size);
  for (const auto& c : channels) {
    put_str(c);
    put_i32(2);  // FLOAT
    put_i32(0);  // pLinear + 3 reserved bytes
    put_i32(1);  // x sampling
    put_i32(1);  // y sampling
  }
  out.push_back('\0');
  attribute("compression", "compression", 1);
  out.push_back('\0');  // NO_COMPRESSION
  for (const char* window : {"dataWindow", "displayWindow"}) {
    attribute(window, "box2i", 16);
    put_i32(xmin);
    put_i32(ymin);
    put_i32(xmax);
    put_i32(ymax);
  }
  attribute("lineOrder", "lineOrder", 1);
  out.push_back('\0');  // INCREASING_Y
  attribute("pixelAspectRatio", "float", 4);
  put_f32(1);
  attribute("screenWindowCenter", "v2f", 8);
  put_f32(0);
  put_f32(0);
  attribute("screenWindowWidth", "float", 4);
  put_f32(1);
  out.push_back('\0');  // end of header

  const int width = xmax - xmin + 1, height = ymax - ymin + 1;
  const int32_t line_bytes = int32_t(channels.size()) * width * 4;
  const uint64_t first_chunk = out.size() + 8 * uint64_t(height);
  for (int i = 0; i < height; ++i) put_u64(first_chunk + uint64_t(i) * (8 + uint64_t(line_bytes)));
  for (int y = ymin; y <= ymax; ++y) {
    put_i32(y);
    put_i32(line_bytes);
    for (size_t c = 0; c < channels.size(); ++c)
      for (int x = xmin; x <= xmax; ++x) put_f32(values(c, x, y));
  }
  return out;
}

TEST_F(ImageTest, ExrFloatRoundTripIsExact) {
  const Image image = random_image(37, 23, 1);
  ASSERT_TRUE(write_exr(path("a.exr"), image, ExrPixelType::kFloat));
  auto back = read_exr(path("a.exr"));
  ASSERT_TRUE(back) << back.message();
  ASSERT_EQ(back->width(), 37);
  ASSERT_EQ(back->height(), 23);
  for (size_t i = 0; i < image.pixels().size(); ++i) ASSERT_EQ(back->pixels()[i], image.pixels()[i]) << i;
  EXPECT_EQ(entries(), std::vector<std::string>{"a.exr"});
}

// Half keeps 11 significant bits: round-to-nearest is off by at most 2^-11 of
// the value for normal halves (magnitudes 2^-14 .. 65504, the range used here).
TEST_F(ImageTest, ExrHalfRoundTripWithinHalfPrecision) {
  Image image(16, 9);
  Rng rng(2);
  for (Rgb& p : image.pixels())
    for (int c = 0; c < 3; ++c)
      p[c] = (rng.uniform() < 0.5f ? -1.0f : 1.0f) * std::exp2(rng.uniform() * 24.0f - 12.0f);
  const Status written = write_exr(path("h.exr"), image, ExrPixelType::kHalf);
  ASSERT_TRUE(written) << written.message();
  auto back = read_exr(path("h.exr"));
  ASSERT_TRUE(back) << back.message();
  for (size_t i = 0; i < image.pixels().size(); ++i)
    for (int c = 0; c < 3; ++c) {
      const float v = image.pixels()[i][c];
      EXPECT_NEAR(back->pixels()[i][c], v, std::fabs(v) * 0x1p-11f) << i;
    }
}

TEST_F(ImageTest, ReadsDataWindowsThatDoNotStartAtZero) {
  const auto value = [](size_t c, int x, int y) { return float(100 * int(c) + 10 * y + x); };
  write_bytes(path("w.exr"), handmade_exr({"B", "G", "R"}, 10, -3, 13, -2, value));
  auto image = read_exr(path("w.exr"));
  ASSERT_TRUE(image) << image.message();
  ASSERT_EQ(image->width(), 4);
  ASSERT_EQ(image->height(), 2);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 4; ++x) {
      // Channel order in the file is B, G, R (sorted).
      EXPECT_EQ(image->at(x, y).b, value(0, x + 10, y - 3));
      EXPECT_EQ(image->at(x, y).g, value(1, x + 10, y - 3));
      EXPECT_EQ(image->at(x, y).r, value(2, x + 10, y - 3));
    }
}

TEST_F(ImageTest, LuminanceOnlyReadsAsGrey) {
  const auto value = [](size_t, int x, int y) { return 0.25f * float(x + 3 * y); };
  write_bytes(path("y.exr"), handmade_exr({"Y"}, 0, 0, 2, 1, value));
  auto image = read_exr(path("y.exr"));
  ASSERT_TRUE(image) << image.message();
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 3; ++x) EXPECT_EQ(image->at(x, y), Rgb(value(0, x, y)));
}

TEST_F(ImageTest, MissingChannelsReadAsZero) {
  write_bytes(path("r.exr"), handmade_exr({"A", "R"}, 0, 0, 1, 1, [](size_t, int, int) { return 2.0f; }));
  auto image = read_exr(path("r.exr"));
  ASSERT_TRUE(image) << image.message();
  for (const Rgb& p : image->pixels()) EXPECT_EQ(p, Rgb(2, 0, 0));
}

TEST_F(ImageTest, NoColourChannelIsAnError) {
  write_bytes(path("z.exr"), handmade_exr({"Z"}, 0, 0, 1, 1, [](size_t, int, int) { return 1.0f; }));
  auto image = read_exr(path("z.exr"));
  ASSERT_FALSE(image);
  EXPECT_NE(image.message().find("z.exr"), std::string::npos) << image.message();
  EXPECT_NE(image.message().find('Z'), std::string::npos) << image.message();
}

TEST_F(ImageTest, MissingFileIsAStatusNamingIt) {
  auto image = read_exr(path("nope.exr"));
  ASSERT_FALSE(image);
  EXPECT_NE(image.message().find("nope.exr"), std::string::npos) << image.message();
  auto folder = read_exr(dir_);
  ASSERT_FALSE(folder);
}

TEST_F(ImageTest, NonExrFileIsAStatusNamingIt) {
  write_bytes(path("text.exr"), "this is not an image\n");
  auto image = read_exr(path("text.exr"));
  ASSERT_FALSE(image);
  EXPECT_NE(image.message().find("text.exr"), std::string::npos) << image.message();
  write_bytes(path("empty.exr"), "");
  EXPECT_FALSE(read_exr(path("empty.exr")));
}

// Every truncation of a valid file is an error naming the file, never a crash.
TEST_F(ImageTest, TruncatedExrIsAStatusAtEveryLength) {
  for (ExrPixelType type : {ExrPixelType::kFloat, ExrPixelType::kHalf}) {
    ASSERT_TRUE(write_exr(path("full.exr"), random_image(9, 7, 3), type));
    const std::string bytes = read_bytes(path("full.exr"));
    ASSERT_GT(bytes.size(), 100u);
    for (size_t length = 0; length < bytes.size(); ++length) {
      write_bytes(path("cut.exr"), bytes.substr(0, length));
      auto image = read_exr(path("cut.exr"));
      ASSERT_FALSE(image) << "truncated at " << length << " of " << bytes.size();
      ASSERT_NE(image.message().find("cut.exr"), std::string::npos) << image.message();
    }
  }
}

// Flipping any byte must give an error or some image, never a crash; an error
// still names the file.
TEST_F(ImageTest, CorruptedExrNeverCrashes) {
  ASSERT_TRUE(write_exr(path("full.exr"), random_image(6, 5, 4)));
  const std::string bytes = read_bytes(path("full.exr"));
  for (size_t at = 0; at < bytes.size(); ++at)
    for (unsigned char flip : {0x01, 0x80, 0xff}) {
      std::string bad = bytes;
      bad[at] = char(static_cast<unsigned char>(bad[at]) ^ flip);
      write_bytes(path("bad.exr"), bad);
      auto image = read_exr(path("bad.exr"));
      if (!image) {
        ASSERT_NE(image.message().find("bad.exr"), std::string::npos) << image.message();
      }
    }
}

TEST_F(ImageTest, RefusesEmptyAndAbsurdSizes) {
  EXPECT_FALSE(write_exr(path("e.exr"), Image()));
  EXPECT_FALSE(write_png(path("e.png"), Image()));
  const Status wide = write_exr(path("w.exr"), Image(65537, 1));
  ASSERT_FALSE(wide);
  EXPECT_NE(wide.message().find("w.exr"), std::string::npos) << wide.message();
  EXPECT_FALSE(write_png_rgb8(path("w.png"), 0, 4, {}));
  EXPECT_FALSE(write_png_rgb8(path("s.png"), 2, 2, std::vector<unsigned char>(11)));  // needs 12
  EXPECT_TRUE(entries().empty());
}

TEST_F(ImageTest, PngHasSignatureAndEncodedValues) {
  Image image(3, 2);
  image.at(0, 0) = Rgb(0.0f);
  image.at(1, 0) = Rgb(0.5f);
  image.at(2, 0) = Rgb(1.0f);
  image.at(0, 1) = Rgb(-1.0f, 7.0f, std::nanf(""));  // clamped; NaN -> 0
  image.at(1, 1) = Rgb(0.0031308f);
  image.at(2, 1) = Rgb(0.25f);
  ASSERT_TRUE(write_png(path("p.png"), image));
  const std::string bytes = read_bytes(path("p.png"));
  ASSERT_GE(bytes.size(), 8u);
  EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_EQ(entries(), std::vector<std::string>{"p.png"});

  int w = 0, h = 0, comp = 0;
  // Owned, so that a failed ASSERT (an early return) does not leak the pixels.
  using Pixels = std::unique_ptr<unsigned char, decltype(&stbi_image_free)>;
  Pixels px(stbi_load_from_memory(reinterpret_cast<const unsigned char*>(bytes.data()), int(bytes.size()), &w, &h,
                                  &comp, 3),
            &stbi_image_free);
  ASSERT_NE(px, nullptr);
  ASSERT_EQ(w, 3);
  ASSERT_EQ(h, 2);
  // round(255 * srgb): 0 -> 0, 0.5 -> 0.7353570 -> 188 (187.52), 1 -> 255,
  // 0.0031308 -> 0.0404499 -> 10 (10.31), 0.25 -> 0.5370987 -> 137 (136.96).
  const unsigned char expected[] = {0, 0, 0, 188, 188, 188, 255, 255, 255, 0, 255, 0, 10, 10, 10, 137, 137, 137};
  for (int i = 0; i < 18; ++i) EXPECT_EQ(px.get()[i], expected[i]) << i;

  // One stop of exposure doubles the value: 0.25 reads as 0.5.
  ASSERT_TRUE(write_png(path("q.png"), image, 1.0f));
  const std::string q = read_bytes(path("q.png"));
  px.reset(stbi_load_from_memory(reinterpret_cast<const unsigned char*>(q.data()), int(q.size()), &w, &h, &comp, 3));
  ASSERT_NE(px, nullptr);
  EXPECT_EQ(px.get()[3 * 5], 188);
}

TEST(LinearToSrgb, KnownValues) {
  // Reference values from the exact piecewise definition in double precision.
  EXPECT_EQ(linear_to_srgb(0.0f), 0.0f);
  EXPECT_NEAR(linear_to_srgb(1.0f), 1.0f, 1e-7f);
  EXPECT_NEAR(linear_to_srgb(0.0031308f), 0.040449936f, 1e-7f);  // 12.92 * 0.0031308
  EXPECT_NEAR(linear_to_srgb(0.5f), 0.7353569830f, 1e-7f);
  EXPECT_NEAR(linear_to_srgb(0.25f), 0.5370987304f, 1e-7f);
  // Clamped outside [0,1]; NaN is black.
  EXPECT_EQ(linear_to_srgb(-2.0f), 0.0f);
  EXPECT_NEAR(linear_to_srgb(3.0f), 1.0f, 1e-7f);
  EXPECT_EQ(linear_to_srgb(std::nanf("")), 0.0f);
  // The two pieces meet at the threshold (to the 3e-8 of the standard's constants).
  EXPECT_NEAR(linear_to_srgb(0.0031308f), linear_to_srgb(std::nextafter(0.0031308f, 1.0f)), 1e-7f);
  // Monotone.
  float previous = -1;
  for (int i = 0; i <= 1000; ++i) {
    const float v = linear_to_srgb(float(i) / 1000);
    EXPECT_GT(v, previous);
    previous = v;
  }
}

// A write that fails after the temporary file exists (the final name is a
// folder, so the rename fails) reports it and leaves no temporary file.
TEST_F(ImageTest, FailedWritesLeaveNoTemporaryFile) {
  fs::create_directory(path("taken.exr"));
  fs::create_directory(path("taken.png"));
  const Image image = random_image(4, 4, 5);
  const Status exr = write_exr(path("taken.exr"), image);
  ASSERT_FALSE(exr);
  EXPECT_NE(exr.message().find("taken.exr"), std::string::npos) << exr.message();
  const Status png = write_png(path("taken.png"), image);
  ASSERT_FALSE(png);
  EXPECT_NE(png.message().find("taken.png"), std::string::npos) << png.message();
  std::vector<std::string> names = entries();
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"taken.exr", "taken.png"}));
  // A folder that does not exist: no file anywhere.
  EXPECT_FALSE(write_exr(path("missing/a.exr"), image));
  EXPECT_FALSE(write_png(path("missing/a.png"), image));
}

TEST_F(ImageTest, OverwritesAnExistingFile) {
  ASSERT_TRUE(write_exr(path("a.exr"), random_image(2, 2, 6)));
  const Image second = random_image(3, 1, 7);
  ASSERT_TRUE(write_exr(path("a.exr"), second));
  auto back = read_exr(path("a.exr"));
  ASSERT_TRUE(back);
  EXPECT_EQ(back->width(), 3);
  EXPECT_EQ(back->pixels(), second.pixels());
}

}  // namespace
}  // namespace loom
