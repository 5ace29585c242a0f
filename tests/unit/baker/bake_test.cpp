// The whole bake, end to end: a flat Lambertian tile through loom-bake's library
// path gives a/pi everywhere in a pack that verifies; every refusal gives one
// clear message and writes nothing.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "baker/bake.h"
#include "common/bins.h"
#include "formats/pack.h"

namespace loom::bake {
namespace {

namespace fs = std::filesystem;

fs::path temp_dir(const std::string& name) {
  fs::path dir = fs::path(::testing::TempDir()) / ("loom_bake_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

void write_text(const fs::path& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
}

// A flat square at z = 0 split into 2 triangles, albedo from its MTL.
fs::path write_flat_tile(const fs::path& dir, float albedo) {
  write_text(dir / "flat.mtl", "newmtl paint\nKd " + std::to_string(albedo) + " " + std::to_string(albedo) + " " +
                                   std::to_string(albedo) + "\n");
  write_text(dir / "flat.obj",
             "mtllib flat.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl paint\nf 1 2 3\nf 1 3 4\n");
  return dir / "flat.obj";
}

BakeOptions small_options() {
  BakeOptions o;
  o.levels = 2;
  o.bins_per_axis = 4;
  o.samples = 64;
  o.prepare.target_micro_patches = 32;
  o.form_factor_rays = 16;
  o.progress = false;
  return o;
}

TEST(Bake, FlatTileGivesLambertianPack) {
  const fs::path dir = temp_dir("flat");
  const float albedo = 0.6f;
  const fs::path sample = write_flat_tile(dir, albedo);
  Stats stats;
  const Status s = bake(sample, dir / "flat.btfpack", small_options(), stats);
  ASSERT_TRUE(s.is_ok()) << s.message();
  auto pack = PackReader::open(dir / "flat.btfpack");
  ASSERT_TRUE(pack.is_ok()) << pack.message();
  ASSERT_TRUE(pack->verify().is_ok()) << pack->verify().message();
  EXPECT_EQ(pack->header().levels, 2);
  EXPECT_EQ(pack->header().bins_per_axis, 4);
  const HemisphereBins bins(4);
  for (int level = 0; level < 2; ++level) {
    auto brdf = pack->brdf(Side::kFront, level);
    ASSERT_TRUE(brdf.is_ok()) << brdf.message();
    auto transparency = pack->transparency(Side::kFront, level);
    ASSERT_TRUE(transparency.is_ok());
    const int cells = brdf->cells_per_axis();
    for (int v = 0; v < cells; ++v)
      for (int u = 0; u < cells; ++u)
        for (int i = 0; i < bins.count(); ++i) {
          double directional_albedo = 0;
          for (int o = 0; o < bins.count(); ++o) directional_albedo += double((*brdf)(u, v, i, o, 0)) * bins.proj_solid_angle(o);
          // Every walk leaves the plane at once: the albedo is exact up to how
          // the surface points fall in the cells (32 per cell and replica here,
          // at least 8 replicas: about 1% for the mean; 5% is over 5 sigma).
          EXPECT_NEAR(directional_albedo, albedo, 0.05 * double(albedo)) << "level " << level << " cell " << u << "," << v << " bin " << i;
          EXPECT_EQ((*transparency)(u, v, i), 0.0f);
        }
  }
  EXPECT_GT(stats.json()["rays"]["total"].get<double>(), 0.0);
  EXPECT_TRUE(stats.json().contains("error_summary"));
  // The preparation's fidelity and the tables' per-entry errors, in the
  // stats and in the pack's metadata (what loom-pack info prints).
  const nlohmann::json& prepare = stats.json()["prepare"];
  for (const char* key : {"method", "hausdorff", "area_change", "transparency_change_0", "transparency_change_45",
                          "transparency_change_70"})
    EXPECT_TRUE(prepare.contains(key)) << key;
  EXPECT_LE(prepare["hausdorff"].get<double>(), 1e-3);
  const nlohmann::json& bsdf = stats.json()["bsdf"];
  EXPECT_GE(bsdf["replicas"].get<int>(), 16);
  EXPECT_GT(bsdf["brdf_front_median_rel"].get<double>(), 0.0);
  const nlohmann::json metadata = nlohmann::json::parse(pack->header().metadata_json);
  EXPECT_EQ(metadata["preparation"]["method"], prepare["method"]);
  EXPECT_EQ(metadata["preparation"]["transparency"]["angles_deg"], nlohmann::json::array({0, 45, 70}));
  EXPECT_EQ(metadata["error_summary"]["brdf_front"]["median_rel"].get<double>(),
            bsdf["brdf_front_median_rel"].get<double>());
  EXPECT_GT(metadata["error_summary"]["brdf_front"]["entries"].get<uint64_t>(), 0u);
}

struct Refusal {
  const char* name;
  std::string obj;  // sample text ("" = use a flat tile)
  BakeOptions options;
  std::string must_contain;
};

BakeOptions with(void (*edit)(BakeOptions&)) {
  BakeOptions o = small_options();
  edit(o);
  return o;
}

void PrintTo(const Refusal& r, std::ostream* os) { *os << r.name; }

class BakeRefuses : public ::testing::TestWithParam<Refusal> {};

TEST_P(BakeRefuses, WithOneMessageAndNoFile) {
  const Refusal& r = GetParam();
  const fs::path dir = temp_dir(std::string("refuse_") + r.name);
  fs::path sample = write_flat_tile(dir, 0.5f);
  if (!r.obj.empty()) {
    sample = dir / "bad.obj";
    write_text(sample, r.obj);
  }
  Stats stats;
  const Status s = bake(sample, dir / "out.btfpack", r.options, stats);
  ASSERT_FALSE(s.is_ok()) << r.name;
  EXPECT_NE(s.message().find(sample.string()), std::string::npos) << s.message();
  EXPECT_NE(s.message().find(r.must_contain), std::string::npos) << s.message();
  EXPECT_EQ(s.message().find('\n'), std::string::npos) << s.message();
  // Nothing written, not even a temporary file.
  size_t files = 0;
  for (const auto& entry : fs::directory_iterator(dir))
    if (entry.path().extension() != ".obj" && entry.path().extension() != ".mtl") ++files;
  EXPECT_EQ(files, 0u);
}

INSTANTIATE_TEST_SUITE_P(
    Cases, BakeRefuses,
    ::testing::Values(
        Refusal{"bins0", "", with([](BakeOptions& o) { o.bins_per_axis = 0; }), "--bins 0"},
        Refusal{"levels20", "", with([](BakeOptions& o) { o.levels = 20; }), "--levels 20"},
        Refusal{"samples0", "", with([](BakeOptions& o) { o.samples = 0; }), "--samples"},
        Refusal{"empty", "# nothing\n", small_options(), "no faces"},
        Refusal{"nan", "v 0 0 0\nv 1 0 nan\nv 1 1 0\nf 1 2 3\n", small_options(), "non-finite"},
        Refusal{"non_periodic", "v 0 0 0\nv 1 0 0.3\nv 1 1 0.3\nv 0 1 0\nf 1 2 3\nf 1 3 4\n", small_options(),
                "seam"}),
    [](const ::testing::TestParamInfo<Refusal>& param_info) { return std::string(param_info.param.name); });

}  // namespace
}  // namespace loom::bake
