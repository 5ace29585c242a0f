// loom-compare: measures a test EXR against a reference EXR (common/compare.h).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/compare.h"
#include "common/image.h"

namespace {

struct Options {
  std::filesystem::path reference;
  std::filesystem::path test;
  bool json = false;
  std::filesystem::path error_map;  // empty: none
  std::filesystem::path regions;    // empty: none
};

int fail(const std::string& sentence) {
  std::fprintf(stderr, "loom-compare: %s\n", sentence.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  Options options;
  CLI::App app(
      "Compares a test image with a reference image, both OpenEXR (R,G,B), and prints\n"
      "relative MSE, mean absolute relative error, RMSE and PSNR over all pixels and\n"
      "channels. Relative errors divide by r^2 + 0.01 (or |r| + 0.01) so that black\n"
      "reference pixels do not dominate; PSNR's peak is the reference's largest value.\n"
      "Test pixels that are NaN or infinite are counted and left out of the means.\n\n"
      "Example: loom-compare reference.exr render.exr --json --error-map diff.png",
      "loom-compare");
  app.add_option("REF", options.reference, "Reference image (.exr)")->required();
  app.add_option("TEST", options.test, "Test image (.exr), the same size as REF")->required();
  app.add_flag("--json", options.json,
               "Print one JSON object (width, height, rel_mse, mean_abs_rel_error, rmse, psnr,\n"
               "peak, rel_error_epsilon, nonfinite_pixels) instead of the summary; psnr is \"inf\"\n"
               "for identical images");
  app.add_option("--error-map", options.error_map,
                 "Also write a PNG of each pixel's relative error, log scale: black at 0.1% or\n"
                 "less, then blue, yellow, white at 100% or more; magenta: non-finite test pixel");
  app.add_option("--regions", options.regions,
                 "Also the mean of each region, reference against test: an EXR (the images' size)\n"
                 "whose R channel is a whole number k in 1..999 for region k and G is k^2 (else no\n"
                 "region: an edge pixel averaging two ids fails the square)\n"
                 "(tools/regions renders one per scene object); and the error of 8x8-pixel block\n"
                 "means (median, 90th percentile, largest)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }

  auto reference = loom::read_exr(options.reference);
  if (!reference) return fail(reference.message());
  auto test = loom::read_exr(options.test);
  if (!test) return fail(test.message());

  auto comparison = loom::compare_images(*reference, *test);
  if (!comparison)
    return fail(fmt::format("cannot compare {} with {}: {}", options.reference.string(),
                            options.test.string(), comparison.message()));
  if (!options.error_map.empty())
    if (auto status = loom::write_error_map(options.error_map, *reference, *test); !status)
      return fail(status.message());

  nlohmann::json regions = nlohmann::json::array();
  auto blocks = loom::compare_blocks(*reference, *test);
  if (!blocks) return fail(blocks.message());
  if (!options.regions.empty()) {
    auto ids = loom::read_exr(options.regions);
    if (!ids) return fail(ids.message());
    auto rows = loom::compare_regions(*reference, *test, *ids);
    if (!rows) return fail(fmt::format("{}: {}", options.regions.string(), rows.message()));
    for (const loom::RegionComparison& r : *rows)
      regions.push_back({{"id", r.id},
                         {"pixels", r.pixels},
                         {"reference_mean", r.reference_mean},
                         {"test_mean", r.test_mean},
                         {"relative_difference", std::isfinite(r.relative_difference)
                                                     ? nlohmann::json(r.relative_difference)
                                                     : nlohmann::json()}});
  }
  if (options.json) {
    nlohmann::json j = nlohmann::json::parse(loom::to_json(*comparison));
    j["blocks8"] = {{"blocks", blocks->blocks}, {"median", blocks->median}, {"p90", blocks->p90},
                    {"max", blocks->max}};
    if (!options.regions.empty()) j["regions"] = regions;
    fmt::print("{}\n", j.dump());
  } else {
    fmt::print("reference           {}\ntest                {}\n", options.reference.string(),
               options.test.string());
    fmt::print("{}", loom::format_summary(*comparison));
    if (!options.error_map.empty()) fmt::print("error map           {}\n", options.error_map.string());
    fmt::print("8x8 block means     |rel. error| median {:.3g}, p90 {:.3g}, max {:.3g} ({} blocks)\n",
               blocks->median, blocks->p90, blocks->max, blocks->blocks);
    for (const auto& r : regions)
      fmt::print("region {:<4}        {} pixels, mean {:.6g} vs {:.6g}: {:+.2f}%\n", r["id"].get<int>(),
                 r["pixels"].get<int64_t>(), r["reference_mean"].get<double>(), r["test_mean"].get<double>(),
                 r["relative_difference"].is_null() ? 0.0 : 100 * r["relative_difference"].get<double>());
  }
  return 0;
}
