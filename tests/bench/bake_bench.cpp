// The baker's goniophotometer against raw Embree on the same geometry (the
// prepared wickerwork sample), one thread each, in the same run. Compare the
// "rays/s" medians: BM_BakeBsdf counts every ray segment it traces in the
// periodic tiling (one Embree query each).
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <memory>
#include <vector>

#include <tbb/global_control.h>

#include "baker/goniophotometer.h"
#include "baker/periodic_tracer.h"
#include "baker/sample.h"
#include "common/rng.h"
#include "common/sampling.h"
#include "common/stats.h"

namespace {

using namespace loom;

struct WickerFixture {
  bake::Sample sample;
  std::unique_ptr<bake::PeriodicScene> scene;
  std::vector<Ray> rays;
};

const WickerFixture& wicker() {
  static const WickerFixture* fixture = [] {
    auto raw = bake::load_raw_sample(std::string(LOOM_SOURCE_DIR) + "/assets/samples/wicker.obj");
    if (!raw) {
      std::fprintf(stderr, "%s\n", raw.message().c_str());
      std::exit(1);
    }
    auto sample = bake::prepare_sample(*raw, bake::PrepareOptions{}, "wicker.obj");
    if (!sample) {
      std::fprintf(stderr, "%s\n", sample.message().c_str());
      std::exit(1);
    }
    auto* f = new WickerFixture{std::move(*sample), nullptr, {}};
    auto scene = bake::PeriodicScene::build(f->sample);
    if (!scene) {
      std::fprintf(stderr, "%s\n", scene.message().c_str());
      std::exit(1);
    }
    f->scene = std::make_unique<bake::PeriodicScene>(std::move(*scene));
    // Rays like the goniophotometer's first segments: from above the slab, downward.
    Rng rng(9);
    for (int i = 0; i < (1 << 16); ++i) {
      const Vec3 d = sample_cosine_hemisphere(rng.uniform(), rng.uniform());
      f->rays.push_back(Ray{Vec3(rng.uniform(), rng.uniform(), f->sample.z_max + 1e-3f), -d, 0.0f, 10.0f});
    }
    return f;
  }();
  return *fixture;
}

void BM_EmbreeWicker(benchmark::State& state) {
  const WickerFixture& f = wicker();
  enable_flush_denormals();
  size_t i = 0;
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop variable is unused by design
    benchmark::DoNotOptimize(f.scene->rays().intersect(f.rays[i]));
    i = (i + 1) & (f.rays.size() - 1);
  }
  state.counters["rays/s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_EmbreeWicker);

// The whole goniophotometer on one thread at the default levels, bins,
// samples and walks, eight replicas per iteration.
void BM_BakeBsdf(benchmark::State& state) {
  const WickerFixture& f = wicker();
  tbb::global_control one_thread(tbb::global_control::max_allowed_parallelism, 1);
  bake::GonioOptions options;
  options.min_replicas = options.max_replicas = 8;
  options.target_error = 0;
  double rays = 0;
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop variable is unused by design
    auto tables = bake::bake_bsdf(*f.scene, options);
    benchmark::DoNotOptimize(tables);
    rays += double(tables->rays);
    ++options.seed;
  }
  state.counters["rays/s"] = benchmark::Counter(rays, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_BakeBsdf)->Unit(benchmark::kMillisecond);

}  // namespace
