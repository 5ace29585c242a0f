// Image comparison metrics: the yardstick of every accuracy claim in Loom.
//
// A test image (a Loom render) is measured against a reference (usually the path
// tracer at high sample counts) over all pixels and all three channels:
//
//   rel_mse             mean of (t - r)^2 / (r^2 + eps)
//   mean_abs_rel_error  mean of |t - r| / (|r| + eps)
//   rmse                sqrt(mean of (t - r)^2), in the images' own units
//   psnr_db             10 log10(peak^2 / mean of (t - r)^2), peak = the reference's
//                       largest channel value
//
// eps = kRelErrorEpsilon = 1e-2. Relative errors need a floor in the denominator
// or a single near-black reference pixel, where a relative error means nothing,
// dominates the mean. 1e-2 is about the radiance of a dark shadow in a scene lit
// to ~1, so errors in lit regions are truly relative and errors in the dark are
// measured against 1e-2 instead.
// Because the metrics depend on eps, compare numbers only when they were computed
// with the same value.
//
// Test pixels with a NaN or infinite channel are counted in nonfinite_pixels and
// left out of every mean (the means are over the remaining pixels); a claim from
// a comparison is valid only when nonfinite_pixels == 0. A non-finite value in
// the reference is an error: a reference must be clean.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"

namespace loom {

inline constexpr double kRelErrorEpsilon = 1e-2;

struct ImageComparison {
  int width = 0, height = 0;
  double rel_mse = 0;
  double mean_abs_rel_error = 0;
  double rmse = 0;
  // +infinity when the images are identical (MSE == 0); NaN when the reference's
  // peak is not positive (PSNR is undefined) or no test pixel is finite.
  double psnr_db = 0;
  double peak = 0;  // the reference's largest channel value, PSNR's peak
  int64_t nonfinite_pixels = 0;
};

// Compares `test` against `reference`. Errors (a Status): the sizes differ, the
// images are empty, or the reference holds a NaN or infinite value (the message
// names the first such pixel). Every mean is NaN when no test pixel is finite.
Result<ImageComparison> compare_images(const Image& reference, const Image& test);

// One JSON object on one line with keys width, height, rel_mse,
// mean_abs_rel_error, rmse, psnr, peak, rel_error_epsilon, nonfinite_pixels.
// JSON has no infinity: psnr is the string "inf" for identical images (Python's
// float("inf") reads it) and null where it is undefined; a NaN mean is null.
std::string to_json(const ImageComparison& comparison);

// A few lines for a person: each metric with its definition, and a warning line
// when test pixels were non-finite.
std::string format_summary(const ImageComparison& comparison);

// The range of the false-colour error map: per-pixel relative errors at or below
// `min_rel_error` are black, at or above `max_rel_error` white, log-spaced between.
struct ErrorMapRange {
  double min_rel_error = 1e-3;
  double max_rel_error = 1.0;
};

// The 8-bit colour of one pixel's relative error: on a log10 scale from
// range.min_rel_error to range.max_rel_error it runs black -> blue -> yellow ->
// white (stops at 0, 1/3, 2/3, 1). NaN (a non-finite test pixel) is magenta.
// Requires 0 < min_rel_error < max_rel_error (checked).
std::array<unsigned char, 3> error_false_colour(double rel_error, const ErrorMapRange& range = {});

// The per-pixel relative error, the mean over the pixel's channels of
// |t - r| / (|r| + kRelErrorEpsilon), as false-colour RGB rows (row 0 at top,
// width * height * 3 bytes). Errors as compare_images.
Result<std::vector<unsigned char>> error_map_rgb8(const Image& reference, const Image& test,
                                                  const ErrorMapRange& range = {});

// error_map_rgb8 written as a PNG, atomically. Errors as compare_images, or the
// write failed (the message names `path`).
Status write_error_map(const std::filesystem::path& path, const Image& reference,
                       const Image& test, const ErrorMapRange& range = {});


// Per-region means: `ids` labels each pixel by its R channel, a whole number k
// in [1, 999] for region k, with k^2 in its G channel (0, a value that is not
// whole, or a G that is not R^2, such as an edge pixel averaging two ids: no
// region). For every region with pixels, the mean over its
// pixels (and channels) of the reference and of the test, and their relative
// difference test/reference - 1 (NaN for a black reference region).
struct RegionComparison {
  int id = 0;
  int64_t pixels = 0;
  double reference_mean = 0, test_mean = 0, relative_difference = 0;
};
// The error of block means: the images cut into `block` x `block` pixel
// blocks (partial blocks at the right and bottom left out), |test mean /
// reference mean - 1| per block whose reference mean is at least 1% of the
// image's, summarized by its median and 90th percentile.
struct BlockErrors {
  int block = 8;
  int64_t blocks = 0;
  double median = 0, p90 = 0, max = 0;
};
// Errors: sizes differ or the reference is not finite (as compare_images).
Result<std::vector<RegionComparison>> compare_regions(const Image& reference, const Image& test, const Image& ids);
Result<BlockErrors> compare_blocks(const Image& reference, const Image& test, int block = 8);

}  // namespace loom
