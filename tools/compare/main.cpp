// loom-compare: measures a test EXR against a reference EXR (common/compare.h).
#include <cstdio>
#include <filesystem>
#include <string>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "common/compare.h"
#include "common/image.h"

namespace {

struct Options {
  std::filesystem::path reference;
  std::filesystem::path test;
  bool json = false;
  std::filesystem::path error_map;  // empty: none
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

  if (options.json) {
    fmt::print("{}\n", loom::to_json(*comparison));
  } else {
    fmt::print("reference           {}\ntest                {}\n", options.reference.string(),
               options.test.string());
    fmt::print("{}", loom::format_summary(*comparison));
    if (!options.error_map.empty()) fmt::print("error map           {}\n", options.error_map.string());
  }
  return 0;
}
