// Rendering and image checks shared by the renderer's tests of final
// gathering against the path tracer: render helpers that report failures,
// the reference's own noise, relative MSE and region means.
#pragma once

#include <array>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "common/compare.h"
#include "common/image.h"
#include "common/stats.h"
#include "formats/scene.h"
#include "renderer/gather/gather.h"
#include "renderer/path_tracer.h"
#include "renderer/radiosity/radiosity.h"
#include "renderer/render_scene.h"

namespace loom::render::test::checks {

inline GatherOptions gather_options(int spp) {
  GatherOptions o;
  o.spp = spp;
  o.progress = false;
  return o;
}

struct Gathered {
  Image image;
  Stats stats;
};

inline Gathered gather(const Scene& scene, const RadiositySolution& sol, const GatherOptions& o) {
  Gathered g;
  auto image = render_gather(scene, sol, o, g.stats);
  EXPECT_TRUE(image.is_ok()) << image.message();
  if (image.is_ok()) g.image = std::move(image).value();
  return g;
}

// Pixels with a non-finite or negative channel.
inline int bad_pixels(const Image& image);

// Two gatherings of `scene` with seeds `first_seed` and `first_seed + 1`
// (their difference measures the gathering's noise), neither with a bad pixel.
inline std::array<Gathered, 2> gather_two_seeds(const Scene& scene, const RadiositySolution& sol, GatherOptions o,
                                                uint64_t first_seed) {
  std::array<Gathered, 2> out;
  for (int k = 0; k < 2; ++k) {
    o.seed = first_seed + uint64_t(k);
    out[size_t(k)] = gather(scene, sol, o);
    EXPECT_EQ(bad_pixels(out[size_t(k)].image), 0);
  }
  return out;
}

// A number in the stats, or -1 when the key is missing.
inline double stat(const Stats& stats, const std::string& key) {
  const nlohmann::json::json_pointer ptr("/" + key);
  if (!stats.json().contains(ptr)) return -1;
  return stats.json().at(ptr).get<double>();
}

struct Traced {
  Image image, variance;
};

inline Traced path_trace(const Scene& scene, int spp, uint64_t seed) {
  Traced t;
  auto rs = RenderScene::build(scene);
  EXPECT_TRUE(rs.is_ok()) << rs.message();
  if (!rs.is_ok()) return t;
  PathTracerOptions o;
  o.spp = spp;
  o.seed = seed;
  o.progress = false;
  o.variance_out = &t.variance;
  Stats stats;
  auto image = render_path(*rs, scene.camera, o, stats);
  EXPECT_TRUE(image.is_ok()) << image.message();
  if (image.is_ok()) t.image = std::move(image).value();
  return t;
}

// Pixels with a non-finite or negative channel.
inline int bad_pixels(const Image& image) {
  int bad = 0;
  for (const Rgb& c : image.pixels())
    if (!is_finite(c) || c.r < 0 || c.g < 0 || c.b < 0) ++bad;
  return bad;
}

// The mean over pixel-channels of var_r / (r^2 + eps): what the reference's own
// noise adds to the expected relative MSE of an image against it.
inline double reference_noise(const Traced& ref) {
  double sum = 0;
  const size_t n = ref.image.pixels().size();
  for (size_t i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) {
      const double r = double(ref.image.pixels()[i][c]);
      sum += double(ref.variance.pixels()[i][c]) / (r * r + kRelErrorEpsilon);
    }
  return sum / double(3 * n);
}

inline double rel_mse(const Image& ref, const Image& test) {
  auto c = compare_images(ref, test);
  EXPECT_TRUE(c.is_ok()) << c.message();
  return c.is_ok() ? c->rel_mse : 1e30;
}

inline double luminance(const Rgb& c) { return (double(c.r) + double(c.g) + double(c.b)) / 3.0; }

inline double mean_luminance(const Image& image, int x0, int y0, int x1, int y1) {
  double s = 0;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) s += luminance(image.at(x, y));
  return s / double((x1 - x0) * (y1 - y0));
}

inline double image_mean(const Image& image) { return mean_luminance(image, 0, 0, image.width(), image.height()); }

}  // namespace loom::render::test::checks
