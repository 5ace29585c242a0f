// Tests of the image comparison metrics (common/compare.h).
#include "common/compare.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "common/rng.h"

namespace loom {
namespace {

Image constant_image(int width, int height, Rgb value) {
  Image image(width, height);
  for (Rgb& p : image.pixels()) p = value;
  return image;
}

Image random_image(int width, int height, uint64_t seed) {
  Image image(width, height);
  Rng rng(seed);
  for (Rgb& p : image.pixels()) p = Rgb(rng.uniform() * 4, rng.uniform(), rng.uniform() * 0.1f);
  return image;
}

TEST(CompareImages, IdenticalImagesHaveNoError) {
  const Image ref = random_image(17, 11, 1);
  auto c = compare_images(ref, ref);
  ASSERT_TRUE(c) << c.message();
  EXPECT_EQ(c->width, 17);
  EXPECT_EQ(c->height, 11);
  EXPECT_EQ(c->rel_mse, 0);
  EXPECT_EQ(c->mean_abs_rel_error, 0);
  EXPECT_EQ(c->rmse, 0);
  EXPECT_TRUE(std::isinf(c->psnr_db) && c->psnr_db > 0);
  EXPECT_EQ(c->nonfinite_pixels, 0);
  const auto j = nlohmann::json::parse(to_json(*c));
  EXPECT_EQ(j["psnr"], "inf");
  EXPECT_EQ(j["rel_mse"], 0.0);
}

// test = 1.1 * ref on a constant reference r = 1. With d = float(1.1) - 1 (the
// float nearest 1.1 is not 1.1): rel MSE = d^2 / (1 + eps), mean |rel| =
// d / (1 + eps), RMSE = d, PSNR = 10 log10(1 / d^2) (= 20 dB for d = 0.1).
TEST(CompareImages, ScaledImageMatchesAnalyticErrors) {
  const Image ref = constant_image(8, 4, Rgb(1.0f));
  Image test = ref;
  for (Rgb& p : test.pixels()) p *= 1.1f;
  auto c = compare_images(ref, test);
  ASSERT_TRUE(c) << c.message();
  const double d = double(1.1f) - 1;
  EXPECT_NEAR(c->rel_mse, d * d / (1 + kRelErrorEpsilon), 1e-15);
  EXPECT_NEAR(c->mean_abs_rel_error, d / (1 + kRelErrorEpsilon), 1e-15);
  EXPECT_NEAR(c->rmse, d, 1e-15);
  EXPECT_NEAR(c->psnr_db, -20 * std::log10(d), 1e-12);
  EXPECT_NEAR(c->psnr_db, 20, 1e-5);
  EXPECT_EQ(c->peak, 1);
}

// Half the pixels r = 2 (test 2.5), half r = 0 (test 0.01): the means average
// the two kinds, and a black reference is measured against eps.
TEST(CompareImages, MixedPixelsAverageOverAllValues) {
  Image ref(2, 3), test(2, 3);
  for (int y = 0; y < 3; ++y) {
    ref.at(0, y) = Rgb(2.0f);
    test.at(0, y) = Rgb(2.5f);
    ref.at(1, y) = Rgb(0.0f);
    test.at(1, y) = Rgb(0.01f);
  }
  auto c = compare_images(ref, test);
  ASSERT_TRUE(c) << c.message();
  const double e = kRelErrorEpsilon, small = double(0.01f);
  EXPECT_NEAR(c->rel_mse, (0.25 / (4 + e) + small * small / e) / 2, 1e-15);
  EXPECT_NEAR(c->mean_abs_rel_error, (0.5 / (2 + e) + small / e) / 2, 1e-15);
  const double mse = (0.25 + small * small) / 2;
  EXPECT_NEAR(c->rmse, std::sqrt(mse), 1e-15);
  EXPECT_NEAR(c->psnr_db, 10 * std::log10(4 / mse), 1e-12);
  EXPECT_EQ(c->peak, 2);
}

// Per channel, not per pixel: one channel off by x counts a third as much.
TEST(CompareImages, ErrorsArePerChannel) {
  const Image ref = constant_image(1, 1, Rgb(1.0f));
  const Image test = constant_image(1, 1, Rgb(1.5f, 1.0f, 1.0f));
  auto c = compare_images(ref, test);
  ASSERT_TRUE(c);
  EXPECT_NEAR(c->rmse, std::sqrt(0.25 / 3), 1e-15);
  EXPECT_NEAR(c->mean_abs_rel_error, 0.5 / (1 + kRelErrorEpsilon) / 3, 1e-15);
}

TEST(CompareImages, SizeMismatchIsRejected) {
  auto c = compare_images(Image(4, 3), Image(3, 4));
  ASSERT_FALSE(c);
  EXPECT_NE(c.message().find("4 x 3"), std::string::npos) << c.message();
  EXPECT_NE(c.message().find("3 x 4"), std::string::npos) << c.message();
  EXPECT_FALSE(compare_images(Image(), Image()));
  EXPECT_FALSE(error_map_rgb8(Image(4, 3), Image(3, 4)));
}

TEST(CompareImages, NonFiniteReferenceIsRejected) {
  Image ref = constant_image(3, 3, Rgb(1.0f));
  ref.at(2, 1).g = std::numeric_limits<float>::infinity();
  auto c = compare_images(ref, constant_image(3, 3, Rgb(1.0f)));
  ASSERT_FALSE(c);
  EXPECT_NE(c.message().find("(2, 1)"), std::string::npos) << c.message();
}

TEST(CompareImages, NonFiniteTestPixelsAreCountedAndLeftOut) {
  const Image ref = constant_image(2, 2, Rgb(1.0f));
  Image test = constant_image(2, 2, Rgb(1.0f));
  test.at(0, 0).r = std::nanf("");
  test.at(1, 1).b = -std::numeric_limits<float>::infinity();
  test.at(1, 0) = Rgb(2.0f);
  auto c = compare_images(ref, test);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->nonfinite_pixels, 2);
  // Two finite pixels, one exact and one off by 1 in all channels.
  EXPECT_NEAR(c->rmse, std::sqrt(0.5), 1e-15);
  EXPECT_NE(format_summary(*c).find("warning"), std::string::npos);
  EXPECT_EQ(nlohmann::json::parse(to_json(*c))["nonfinite_pixels"], 2);

  // All non-finite: the means are undefined, and null in JSON.
  Image nan = constant_image(2, 2, Rgb(std::nanf("")));
  auto all = compare_images(ref, nan);
  ASSERT_TRUE(all);
  EXPECT_EQ(all->nonfinite_pixels, 4);
  EXPECT_TRUE(std::isnan(all->rel_mse));
  const auto j = nlohmann::json::parse(to_json(*all));
  EXPECT_TRUE(j["rel_mse"].is_null());
  EXPECT_TRUE(j["psnr"].is_null());
}

TEST(CompareImages, BlackReferenceHasUndefinedPsnr) {
  auto c = compare_images(Image(2, 2), constant_image(2, 2, Rgb(0.5f)));
  ASSERT_TRUE(c);
  EXPECT_TRUE(std::isnan(c->psnr_db));
  EXPECT_NEAR(c->rel_mse, 0.25 / kRelErrorEpsilon, 1e-12);
  EXPECT_TRUE(nlohmann::json::parse(to_json(*c))["psnr"].is_null());
}

TEST(CompareImages, JsonHasEveryKey) {
  auto c = compare_images(random_image(5, 5, 2), random_image(5, 5, 3));
  ASSERT_TRUE(c);
  const std::string text = to_json(*c);
  EXPECT_EQ(text.find('\n'), std::string::npos);
  const auto j = nlohmann::json::parse(text);
  for (const char* key : {"rel_mse", "mean_abs_rel_error", "rmse", "psnr", "width", "height",
                          "nonfinite_pixels", "peak", "rel_error_epsilon"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_DOUBLE_EQ(j["rel_mse"].get<double>(), c->rel_mse);
  EXPECT_DOUBLE_EQ(j["psnr"].get<double>(), c->psnr_db);
  EXPECT_EQ(j["width"], 5);
}

TEST(ErrorMap, FalseColourStops) {
  using C = std::array<unsigned char, 3>;
  const ErrorMapRange range{1e-3, 1.0};
  EXPECT_EQ(error_false_colour(0, range), (C{0, 0, 0}));
  EXPECT_EQ(error_false_colour(1e-3, range), (C{0, 0, 0}));
  EXPECT_EQ(error_false_colour(1e-2, range), (C{0, 0, 255}));    // 1/3 of the log range
  EXPECT_EQ(error_false_colour(1e-1, range), (C{255, 255, 0}));  // 2/3
  EXPECT_EQ(error_false_colour(1.0, range), (C{255, 255, 255}));
  EXPECT_EQ(error_false_colour(50.0, range), (C{255, 255, 255}));
  EXPECT_EQ(error_false_colour(std::nan(""), range), (C{255, 0, 255}));
  // Half-way between blue and yellow in log space: (1e-2 * 1e-1)^(1/2).
  for (unsigned char v : error_false_colour(std::sqrt(1e-3), range)) EXPECT_NEAR(v, 127.5, 0.5);
}

TEST(ErrorMap, PixelsCarryTheirRelativeError) {
  Image ref = constant_image(3, 1, Rgb(1.0f));
  Image test = ref;
  test.at(1, 0) = Rgb(1.0f + 0.1f * 1.01f);  // relative error 0.1: yellow
  test.at(2, 0).g = std::nanf("");
  auto rgb = error_map_rgb8(ref, test);
  ASSERT_TRUE(rgb) << rgb.message();
  const std::vector<unsigned char> expected = {0, 0, 0, 255, 255, 0, 255, 0, 255};
  EXPECT_EQ(*rgb, expected);

  const auto dir = std::filesystem::temp_directory_path() / ("loom_compare_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  ASSERT_TRUE(write_error_map(dir / "err.png", ref, test));
  std::ifstream in(dir / "err.png", std::ios::binary);
  char signature[8] = {};
  in.read(signature, 8);
  EXPECT_EQ(std::string(signature, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  const Status bad = write_error_map(dir / "bad.png", ref, Image(2, 2));
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.message().find("bad.png"), std::string::npos) << bad.message();
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace loom

namespace loom {
namespace {

// Region means: two regions and an edge pixel that averages ids 1 and 3 (R = 2,
// G = 5, not 4: no region), against hand-computed means.
TEST(CompareRegions, MeansPerRegionAndEdgePixelsLeftOut) {
  Image ref(4, 1), test(4, 1), ids(4, 1);
  ref.at(0, 0) = Rgb(1.0f);
  test.at(0, 0) = Rgb(1.1f);  // region 1
  ref.at(1, 0) = Rgb(3.0f);
  test.at(1, 0) = Rgb(2.9f);  // region 1
  ref.at(2, 0) = Rgb(2.0f);
  test.at(2, 0) = Rgb(1.0f);  // region 2
  ref.at(3, 0) = Rgb(5.0f);
  test.at(3, 0) = Rgb(0.0f);  // an edge pixel
  ids.at(0, 0) = Rgb(1, 1, 0);
  ids.at(1, 0) = Rgb(1, 1, 0);
  ids.at(2, 0) = Rgb(2, 4, 0);
  ids.at(3, 0) = Rgb(2, 5, 0);
  auto rows = compare_regions(ref, test, ids);
  ASSERT_TRUE(rows) << rows.message();
  ASSERT_EQ(rows->size(), 2u);
  EXPECT_EQ((*rows)[0].id, 1);
  EXPECT_EQ((*rows)[0].pixels, 2);
  EXPECT_NEAR((*rows)[0].reference_mean, 2.0, 1e-6);
  EXPECT_NEAR((*rows)[0].test_mean, 2.0, 1e-6);
  EXPECT_NEAR((*rows)[0].relative_difference, 0.0, 1e-6);
  EXPECT_EQ((*rows)[1].id, 2);
  EXPECT_EQ((*rows)[1].pixels, 1);
  EXPECT_NEAR((*rows)[1].relative_difference, -0.5, 1e-6);
  Image small(3, 1);
  EXPECT_FALSE(compare_regions(ref, test, small));
}

// Block errors: a 16 x 8 image, two 8 x 8 blocks, one 10% high, one exact.
TEST(CompareRegions, BlockErrors) {
  Image ref(16, 8), test(16, 8);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 16; ++x) {
      ref.at(x, y) = Rgb(1.0f);
      test.at(x, y) = Rgb(x < 8 ? 1.1f : 1.0f);
    }
  auto b = compare_blocks(ref, test);
  ASSERT_TRUE(b) << b.message();
  EXPECT_EQ(b->blocks, 2);
  EXPECT_NEAR(b->max, 0.1, 1e-5);
  EXPECT_NEAR(b->p90, 0.1, 1e-5);
}

}  // namespace
}  // namespace loom
