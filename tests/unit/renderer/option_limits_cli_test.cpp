// loom-render's numeric option limits (docs/limits.md), as a user meets them:
// every numeric option at its minimum and its maximum gets past the option
// checks, one step beyond either end is refused by CLI11 naming the option,
// and the solvers' own checks accept what the command line accepts (a tiny
// scene rendered at the limits). The table takes each range from the constant
// the program's CLI11 check uses, so a range changed in one place fails here.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "formats/pack.h"
#include "formats/scene.h"
#include "renderer/gather/gather.h"
#include "renderer/path_tracer.h"
#include "renderer/radiosity/radiosity.h"
#include "renderer/render_scene.h"
#include "tests/unit/cli_support.h"

namespace loom::render {
namespace {

namespace fs = std::filesystem;

const fs::path& kRender = test::kRenderProgram;

struct NumericOption {
  const char* flag;
  double min, max;
  bool integer;
  // The values one step outside [min, max].
  double below() const { return integer ? min - 1 : std::nextafter(min, -std::numeric_limits<double>::infinity()); }
  double above() const { return integer ? max + 1 : std::nextafter(max, std::numeric_limits<double>::infinity()); }
  std::string text(double v) const { return integer ? fmt::format("{}", int64_t(v)) : fmt::format("{:.17g}", v); }
};

// Every numeric option of loom-render with a range (--seed and --exposure take any value).
const std::vector<NumericOption>& numeric_options() {
  static const std::vector<NumericOption> options = {
      {"--spp", 1, kMaxSpp, true},
      {"--width", 1, kMaxImageSide, true},
      {"--height", 1, kMaxImageSide, true},
      {"--threads", 0, kMaxThreads, true},
      {"--gather-rays", 1, kMaxGatherRays, true},
      {"--self-shadow-rays", 1, kMaxSelfShadowRays, true},
      {"--levels", 0, kPackMaxLevels, true},
      {"--iterations", 1, kMaxRadiosityIterations, true},
      {"--eps", kMinRadiosityEps, kMaxRadiosityEps, false},
      {"--eps-gather", kMinEpsGather, kMaxEpsGather, false},
  };
  return options;
}

class RenderOptionLimits : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kRender)) GTEST_SKIP() << "loom-render is not built";
    folder_ = test::fresh_test_folder("loom_render_option_limits");
  }
  void TearDown() override {
    if (!folder_.empty()) fs::remove_all(folder_);
  }
  test::ToolRun run(const std::string& args) const { return test::run_tool(folder_, kRender, args); }

  // A grey unit floor under a small lamp, seen from above: two initial patches.
  fs::path tiny_scene() const {
    fs::path scene = folder_ / "tiny.json";
    test::write_text(scene, R"({
  "camera": {"eye": [0.5, 0.5, 2], "look_at": [0.5, 0.5, 0], "up": [0, 1, 0], "fov_y_deg": 60, "width": 2, "height": 2},
  "materials": {"grey": {"albedo": [0.5, 0.5, 0.5]}, "lamp": {"albedo": [0, 0, 0], "emission": [4, 4, 4]}},
  "objects": [
    {"type": "quad", "material": "grey", "vertices": [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]},
    {"type": "quad", "material": "lamp", "vertices": [[0, 0, 1], [0, 0.2, 1], [0.2, 0.2, 1], [0.2, 0, 1]]}
  ]
})");
    return scene;
  }

  fs::path folder_;
};

TEST_F(RenderOptionLimits, EachEndIsAcceptedAndOneStepBeyondIsRefusedNamingTheOption) {
  // The scene does not exist: an option the command line accepts gets as far as reading it.
  const fs::path missing = folder_ / "missing.json";
  for (const NumericOption& option : numeric_options()) {
    for (const double value : {option.min, option.max}) {
      const test::ToolRun r = run(fmt::format("'{}' -o '{}' {}={} -q", missing.string(), (folder_ / "x.exr").string(),
                                              option.flag, option.text(value)));
      EXPECT_EQ(r.exit_code, 1) << option.flag << " " << option.text(value) << ": " << r.err;
      EXPECT_NE(r.err.find(missing.string()), std::string::npos) << option.flag << ": " << r.err;
    }
    for (const double value : {option.below(), option.above()}) {
      const test::ToolRun r = run(fmt::format("'{}' -o '{}' {}={} -q", missing.string(), (folder_ / "x.exr").string(),
                                              option.flag, option.text(value)));
      // CLI11's own refusal (docs/limits.md): exit 105, its sentence naming the option.
      EXPECT_EQ(r.exit_code, 105) << option.flag << " " << option.text(value) << ": " << r.err;
      const std::string first_line = r.err.substr(0, r.err.find('\n'));
      EXPECT_NE(first_line.find(option.flag), std::string::npos) << r.err;
      EXPECT_EQ(r.err.find(missing.string()), std::string::npos) << r.err;
    }
  }
  EXPECT_FALSE(fs::exists(folder_ / "x.exr"));
}

TEST_F(RenderOptionLimits, TheSolversAcceptWhatTheCommandLineAccepts) {
  const fs::path scene = tiny_scene(), exr = folder_ / "out.exr";
  // Gathering (and its radiosity solve) with every option it reads at its maximum, then at its minimum
  // except --eps (1e-9 refines even two quads for minutes; the test above shows the command line takes
  // it, and radiosity's own check wants only eps > 0); the path tracer at the largest spp and image sides.
  const std::string gather_max = fmt::format(
      "--method gather --width 1 --height 1 --spp 1 --gather-rays {} --self-shadow-rays {} --levels {} --threads {} "
      "--iterations {} --eps {:.17g} --eps-gather {:.17g}",
      kMaxGatherRays, kMaxSelfShadowRays, kPackMaxLevels, kMaxThreads, kMaxRadiosityIterations, kMaxRadiosityEps, kMaxEpsGather);
  const std::string gather_min =
      fmt::format("--method gather --width 1 --height 1 --spp 1 --gather-rays 1 --self-shadow-rays 1 --levels 0 --threads 0 "
                  "--iterations 1 --eps-gather {:.17g}",
                  kMinEpsGather);
  for (const std::string& args :
       {gather_max, gather_min, fmt::format("--method path --width 1 --height 1 --spp {}", kMaxSpp),
        fmt::format("--method path --width {} --height 1 --spp 1", kMaxImageSide),
        fmt::format("--method path --width 1 --height {} --spp 1", kMaxImageSide)}) {
    fs::remove(exr);
    const test::ToolRun r = run(fmt::format("'{}' -o '{}' {} -q", scene.string(), exr.string(), args));
    EXPECT_EQ(r.exit_code, 0) << args << ": " << r.err;
    EXPECT_TRUE(fs::exists(exr)) << args;
  }
}

TEST(RenderOptionLimitsCheck, ImageOptionsAtTheirLimits) {
  // Every per-option maximum is accepted where their product is within kMaxImageSamples.
  EXPECT_TRUE(check_image_options(0, 0, 1, 1, kMaxSpp, kMaxThreads).is_ok());
  const int spp_at_max_side = int(kMaxImageSamples / (uint64_t(kMaxImageSide) * uint64_t(kMaxImageSide)));
  EXPECT_TRUE(check_image_options(kMaxImageSide, kMaxImageSide, kMaxImageSide, kMaxImageSide, spp_at_max_side, 0)
                  .is_ok());
  EXPECT_TRUE(check_image_options(0, 0, 1, 1, 1, 0).is_ok());
  for (const Status& s : {check_image_options(0, 0, 1, 1, kMaxSpp + 1, 0), check_image_options(0, 0, 1, 1, 0, 0),
                          check_image_options(0, 0, 1, 1, 1, kMaxThreads + 1), check_image_options(0, 0, 1, 1, 1, -1),
                          check_image_options(0, 0, kMaxImageSide + 1, 1, 1, 0),
                          check_image_options(0, 0, 1, 0, 1, 0),
                          check_image_options(kMaxImageSide, kMaxImageSide, kMaxImageSide, kMaxImageSide,
                                              spp_at_max_side + 1, 0)}) {
    ASSERT_FALSE(s.is_ok());
    EXPECT_EQ(s.message().find('\n'), std::string::npos) << s.message();
  }
}

}  // namespace
}  // namespace loom::render
