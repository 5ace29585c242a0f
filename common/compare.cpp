#include "common/compare.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/check.h"

namespace loom {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

Status check_comparable(const Image& reference, const Image& test) {
  if (reference.width() != test.width() || reference.height() != test.height())
    return error("the images differ in size: the reference is {} x {} pixels, the test {} x {}",
                 reference.width(), reference.height(), test.width(), test.height());
  if (reference.empty()) return error("the images are empty");
  for (int y = 0; y < reference.height(); ++y)
    for (int x = 0; x < reference.width(); ++x)
      if (!is_finite(reference.at(x, y))) {
        const Rgb p = reference.at(x, y);
        return error("the reference has a non-finite value at pixel ({}, {}): ({}, {}, {})", x, y,
                     p.r, p.g, p.b);
      }
  return Status::ok();
}

double abs_rel_error(float test, float reference) {
  return std::fabs(double(test) - double(reference)) / (std::fabs(double(reference)) + kRelErrorEpsilon);
}

// A number for JSON, or null where it is not finite.
nlohmann::json number_or_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

}  // namespace

Result<ImageComparison> compare_images(const Image& reference, const Image& test) {
  LOOM_RETURN_IF_ERROR(check_comparable(reference, test));
  ImageComparison out;
  out.width = reference.width();
  out.height = reference.height();
  out.peak = -std::numeric_limits<double>::infinity();
  // Sums per row, then over rows: keeps the rounding of long sums small.
  double sum_rel_sq = 0, sum_abs_rel = 0, sum_sq = 0;
  int64_t values = 0;
  for (int y = 0; y < reference.height(); ++y) {
    double row_rel_sq = 0, row_abs_rel = 0, row_sq = 0;
    for (int x = 0; x < reference.width(); ++x) {
      const Rgb r = reference.at(x, y), t = test.at(x, y);
      out.peak = std::max(out.peak, double(r.max_component()));
      if (!is_finite(t)) {
        ++out.nonfinite_pixels;
        continue;
      }
      for (int c = 0; c < 3; ++c) {
        const double diff = double(t[c]) - double(r[c]);
        const double ref = double(r[c]);
        row_sq += diff * diff;
        row_rel_sq += diff * diff / (ref * ref + kRelErrorEpsilon);
        row_abs_rel += abs_rel_error(t[c], r[c]);
      }
      values += 3;
    }
    sum_rel_sq += row_rel_sq;
    sum_abs_rel += row_abs_rel;
    sum_sq += row_sq;
  }
  if (values == 0) {
    out.rel_mse = out.mean_abs_rel_error = out.rmse = out.psnr_db = kNaN;
    return out;
  }
  const auto n = static_cast<double>(values);
  const double mse = sum_sq / n;
  out.rel_mse = sum_rel_sq / n;
  out.mean_abs_rel_error = sum_abs_rel / n;
  out.rmse = std::sqrt(mse);
  if (mse == 0)
    out.psnr_db = std::numeric_limits<double>::infinity();
  else if (out.peak > 0)
    out.psnr_db = 10 * std::log10(out.peak * out.peak / mse);
  else
    out.psnr_db = kNaN;
  return out;
}

std::string to_json(const ImageComparison& c) {
  nlohmann::json j;
  j["width"] = c.width;
  j["height"] = c.height;
  j["rel_mse"] = number_or_null(c.rel_mse);
  j["mean_abs_rel_error"] = number_or_null(c.mean_abs_rel_error);
  j["rmse"] = number_or_null(c.rmse);
  j["psnr"] = std::isinf(c.psnr_db) && c.psnr_db > 0 ? nlohmann::json("inf") : number_or_null(c.psnr_db);
  j["peak"] = number_or_null(c.peak);
  j["rel_error_epsilon"] = kRelErrorEpsilon;
  j["nonfinite_pixels"] = c.nonfinite_pixels;
  return j.dump();
}

std::string format_summary(const ImageComparison& c) {
  std::string psnr;
  if (std::isinf(c.psnr_db) && c.psnr_db > 0)
    psnr = "inf (identical)";
  else if (std::isnan(c.psnr_db))
    psnr = "undefined";
  else
    psnr = fmt::format("{:.2f} dB", c.psnr_db);
  std::string s;
  s += fmt::format("size                {} x {} pixels\n", c.width, c.height);
  s += fmt::format("relative MSE        {:.6g}   mean (t-r)^2 / (r^2 + {})\n", c.rel_mse, kRelErrorEpsilon);
  s += fmt::format("mean |rel. error|   {:.6g}   mean |t-r| / (|r| + {})\n", c.mean_abs_rel_error,
                   kRelErrorEpsilon);
  s += fmt::format("RMSE                {:.6g}\n", c.rmse);
  s += fmt::format("PSNR                {}   (peak {:.6g}, the reference's largest value)\n", psnr, c.peak);
  s += fmt::format("non-finite pixels   {}\n", c.nonfinite_pixels);
  if (c.nonfinite_pixels > 0)
    s += fmt::format("warning: {} test pixel{} NaN or infinite and left out of the means\n",
                     c.nonfinite_pixels, c.nonfinite_pixels == 1 ? " is" : "s are");
  return s;
}

std::array<unsigned char, 3> error_false_colour(double rel_error, const ErrorMapRange& range) {
  LOOM_CHECK_GT(range.min_rel_error, 0.0);
  LOOM_CHECK_GT(range.max_rel_error, range.min_rel_error);
  if (std::isnan(rel_error)) return {255, 0, 255};
  if (rel_error <= range.min_rel_error) return {0, 0, 0};
  if (rel_error >= range.max_rel_error) return {255, 255, 255};
  const double t = std::log(rel_error / range.min_rel_error) /
                   std::log(range.max_rel_error / range.min_rel_error);
  static constexpr double kStops[4][3] = {{0, 0, 0}, {0, 0, 255}, {255, 255, 0}, {255, 255, 255}};
  const double scaled = std::clamp(t, 0.0, 1.0) * 3;
  const int i = std::min(2, static_cast<int>(scaled));
  const double f = scaled - i;
  std::array<unsigned char, 3> rgb;
  for (int c = 0; c < 3; ++c)
    rgb[size_t(c)] = static_cast<unsigned char>(std::lround(kStops[i][c] + f * (kStops[i + 1][c] - kStops[i][c])));
  return rgb;
}

Result<std::vector<unsigned char>> error_map_rgb8(const Image& reference, const Image& test,
                                                  const ErrorMapRange& range) {
  LOOM_RETURN_IF_ERROR(check_comparable(reference, test));
  std::vector<unsigned char> rgb(reference.pixels().size() * 3);
  for (size_t i = 0; i < reference.pixels().size(); ++i) {
    const Rgb r = reference.pixels()[i], t = test.pixels()[i];
    double rel = kNaN;
    if (is_finite(t))
      rel = (abs_rel_error(t.r, r.r) + abs_rel_error(t.g, r.g) + abs_rel_error(t.b, r.b)) / 3;
    const auto colour = error_false_colour(rel, range);
    std::copy(colour.begin(), colour.end(), rgb.begin() + std::ptrdiff_t(3 * i));
  }
  return rgb;
}

Status write_error_map(const std::filesystem::path& path, const Image& reference, const Image& test,
                       const ErrorMapRange& range) {
  auto rgb = error_map_rgb8(reference, test, range);
  if (!rgb) return error("{}: cannot make the error map: {}", path.string(), rgb.message());
  return write_png_rgb8(path, reference.width(), reference.height(), *rgb);
}


Result<std::vector<RegionComparison>> compare_regions(const Image& reference, const Image& test, const Image& ids) {
  LOOM_RETURN_IF_ERROR(check_comparable(reference, test));
  if (ids.width() != reference.width() || ids.height() != reference.height())
    return error("the region ids are {} x {} pixels, the images {} x {}", ids.width(), ids.height(),
                 reference.width(), reference.height());
  struct Sum {
    int64_t pixels = 0;
    double reference = 0, test = 0;
  };
  std::vector<Sum> sums;
  for (int y = 0; y < reference.height(); ++y)
    for (int x = 0; x < reference.width(); ++x) {
      const float label = ids.at(x, y).r, square = ids.at(x, y).g;
      if (!(label >= 1.0f) || !(label < 1e3f) || label != std::floor(label)) continue;
      // A pixel averaging ids 8 and 10 reads 9 in R but not 81 in G.
      if (!(std::fabs(square - label * label) <= 1e-4f * label * label)) continue;
      const Rgb t = test.at(x, y);
      if (!is_finite(t)) continue;
      const auto k = size_t(label);
      if (sums.size() < k) sums.resize(k);
      Sum& s = sums[k - 1];
      ++s.pixels;
      s.reference += double(reference.at(x, y).mean());
      s.test += double(t.mean());
    }
  std::vector<RegionComparison> out;
  for (size_t k = 0; k < sums.size(); ++k) {
    if (sums[k].pixels == 0) continue;
    RegionComparison r;
    r.id = int(k + 1);
    r.pixels = sums[k].pixels;
    r.reference_mean = sums[k].reference / double(r.pixels);
    r.test_mean = sums[k].test / double(r.pixels);
    r.relative_difference = r.reference_mean > 0 ? r.test_mean / r.reference_mean - 1 : kNaN;
    out.push_back(r);
  }
  return out;
}

Result<BlockErrors> compare_blocks(const Image& reference, const Image& test, int block) {
  LOOM_RETURN_IF_ERROR(check_comparable(reference, test));
  if (block < 1) return error("the block side {} is not positive", block);
  BlockErrors out;
  out.block = block;
  const int bw = reference.width() / block, bh = reference.height() / block;
  std::vector<double> ref_means, test_means;
  double image_mean = 0;
  for (int by = 0; by < bh; ++by)
    for (int bx = 0; bx < bw; ++bx) {
      double r = 0, t = 0;
      for (int y = by * block; y < (by + 1) * block; ++y)
        for (int x = bx * block; x < (bx + 1) * block; ++x) {
          r += double(reference.at(x, y).mean());
          const Rgb v = test.at(x, y);
          t += is_finite(v) ? double(v.mean()) : 0.0;
        }
      ref_means.push_back(r);
      test_means.push_back(t);
      image_mean += r;
    }
  if (ref_means.empty()) return out;
  image_mean /= double(ref_means.size());
  std::vector<double> errors;
  for (size_t i = 0; i < ref_means.size(); ++i)
    if (ref_means[i] > 0 && ref_means[i] >= 0.01 * image_mean)
      errors.push_back(std::fabs(test_means[i] / ref_means[i] - 1));
  out.blocks = int64_t(errors.size());
  if (errors.empty()) return out;
  std::sort(errors.begin(), errors.end());
  auto at = [&](double q) { return errors[std::min(errors.size() - 1, size_t(q * double(errors.size() - 1) + 0.5))]; };
  out.median = at(0.5);
  out.p90 = at(0.9);
  out.max = errors.back();
  return out;
}

}  // namespace loom
