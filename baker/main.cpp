// loom-bake: bakes a periodic texture sample (OBJ/PLY mesh or OpenVDB level set)
// into a BTF pack.
#include <bit>
#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "baker/bake.h"
#include "baker/goniophotometer.h"
#include "baker/interreflection.h"
#include "baker/sample.h"
#include "baker/shadow_maps.h"
#include "baker/vdb_input.h"
#include "common/interrupt.h"
#include "common/stats.h"
#include "formats/mesh_io.h"
#include "formats/view_plan.h"

namespace {

using loom::bake::BakeOptions;

// The outputs asked for, in the order they are written; after a stop (SIGINT,
// SIGTERM) main says which are in place.
std::vector<std::string> g_written, g_pending;

int fail(const std::string& message) {
  if (loom::interrupted()) {
    std::fprintf(stderr, "loom-bake: %s\n", loom::interrupted_message(g_written, g_pending).c_str());
    return loom::interrupted_exit_code();
  }
  std::fprintf(stderr, "loom-bake: %s\n", message.c_str());
  return 1;
}

bool parse_rgb(const std::vector<float>& v, std::optional<loom::Rgb>& out) {
  if (v.empty()) return true;
  if (v.size() != 3) return false;
  out = loom::Rgb(v[0], v[1], v[2]);
  return true;
}

// The pyramid height a scene's view needs for texture `name`, from a view plan
// (loom-render SCENE --method gather --plan PLAN; formats/view_plan.h).
loom::Result<int> levels_for_scene(const std::string& plan_path, const std::string& name) {
  auto plan = loom::read_view_plan(plan_path);
  if (!plan) return plan.status();
  auto texture = loom::find_view_plan_texture(*plan, plan_path, name);
  if (!texture) return texture.status();
  if (texture->levels_needed > loom::bake::kGonioMaxLevels)
    return loom::error("{}: texture '{}' has levels_needed {}, beyond the 1..{} levels loom-bake makes", plan_path,
                       name, texture->levels_needed, loom::bake::kGonioMaxLevels);
  return texture->levels_needed;
}

}  // namespace

int main(int argc, char** argv) {
  BakeOptions opt;
  std::string sample, output, stats_path;
  std::vector<float> reflectance, transmittance, z_range;
  CLI::App app{
      "loom-bake: turns a modeled periodic texture sample into a BTF pack (BRDF/BTDF/transparency\n"
      "pyramids, self-shadow maps, F_i inter-reflection, micro-geometry), simulated over the infinite\n"
      "periodic tiling. The sample lives in tile units: x,y in [0,1) repeating, z the height, macro\n"
      "plane z = 0, +z the front.\n"
      "Example: loom-bake assets/samples/wicker.obj -o wicker.btfpack --stats wicker.bake.json\n"
      "Limits (docs/limits.md): every option's range is given below; a bake whose estimated memory\n"
      "(BSDF tables + shadow maps + F_i, from --levels, --bins and the micro-patch count) exceeds the\n"
      "machine's memory, at most " + std::to_string(loom::kMaxMemoryBytes >> 30) +
      " GiB, is refused before it starts, with the estimate."};
  app.add_option("sample", sample,
                 fmt::format("Sample: .obj (+.mtl: Kd reflectance, Tf transmittance, in [0,1]), .ply, or .vdb level "
                             "set; at most 2^{} vertices and 2^{} triangles, coordinates finite and within +-{:g}, a "
                             "level set at most 2^{} active voxels",
                             std::countr_zero(loom::kMaxMeshVertices), std::countr_zero(loom::kMaxMeshTriangles),
                             loom::kMaxMeshCoordinate, std::countr_zero(loom::bake::kMaxVdbActiveVoxels)))
      ->required();
  app.add_option("-o,--output", output, "Output pack (.btfpack), written atomically")->required();
  app.add_option("--levels", opt.levels, fmt::format("Pyramid levels L (1..{}; level l has 2^l x 2^l cells)", loom::bake::kGonioMaxLevels));
  app.add_option("--bins", opt.bins_per_axis, fmt::format("Bins per axis N ({}..{}; N^2 bins a hemisphere)", loom::kMinBinsPerAxis, loom::bake::kGonioMaxBinsPerAxis));
  app.add_option("--samples", opt.samples,
                 fmt::format("BSDF escape rays per finest cell and incident bin, per replica (1..{})",
                             loom::bake::kGonioMaxSamples));
  app.add_option("--walks", opt.walks,
                 fmt::format("BSDF inter-reflection walks per surface point and side, per replica (1..{})",
                             loom::bake::kGonioMaxWalks));
  app.add_option("--target-error", opt.target_error,
                 "Add BSDF replicas until every table's median per-entry relative standard error is at most this "
                 "and its 95th percentile at most 3 times it (0: run --max-replicas)");
  app.add_option("--min-replicas", opt.min_replicas,
                 fmt::format("Fewest BSDF replicas (2..{})", loom::bake::kGonioMaxReplicas));
  app.add_option("--max-replicas", opt.max_replicas,
                 fmt::format("Most BSDF replicas ({}..{}, at least --min-replicas)", 2, loom::bake::kGonioMaxReplicas));
  app.add_option("--max-time", opt.max_seconds,
                 "Stop adding BSDF replicas after this many seconds of the phase (0: no limit; such a bake is not "
                 "reproducible)");
  app.add_option("--bounces", opt.bounces, fmt::format("Most interactions per path (1..{}; Russian roulette after 3)", loom::bake::kGonioMaxBounces));
  app.add_option("--seed", opt.seed, "Random seed (the same seed gives the same pack on any thread count)");
  app.add_option("--threads", opt.threads, fmt::format("Worker threads (0 = all cores, at most {})", loom::kMaxThreads));
  app.add_option("--microfacets", opt.prepare.target_micro_patches,
                 fmt::format("Target micro-patch count for shadow maps and F_i ({}..{})",
                             loom::bake::kMinTargetMicroPatches, loom::bake::kMaxTargetMicroPatches));
  app.add_option("--shadow-rays", opt.shadow_rays_per_bin, fmt::format("Rays per micro-patch and bin for shadow maps (1..{}; default 5, odd so that the majority vote has no ties)", loom::bake::kMaxShadowRaysPerBin));
  app.add_option("--form-factor-rays", opt.form_factor_rays, fmt::format("Rays per micro-patch for F_i form factors (1..{})", loom::bake::kMaxFormFactorRays));
  app.add_option("--vdb-grid", opt.vdb_grid, "Grid to read from a .vdb (default: the first level set)");
  app.add_option("--reflectance", reflectance, "Override every material's reflectance: R G B, each in [0,1]")->expected(3);
  app.add_option("--transmittance", transmittance, "Override every material's diffuse transmittance: R G B, each in [0,1] (reflectance + "
                 "transmittance at most 1 per channel)")->expected(3);
  app.add_option("--z-range", z_range, "Slab z_min z_max (tile units, finite, z_min < z_max; must contain the geometry)")->expected(2);
  app.add_option("--seam-tolerance", opt.prepare.seam_tolerance, "Largest seam mismatch accepted (tile units, finite, >= 0)");
  app.add_flag("--allow-seam-mismatch", opt.prepare.allow_seam_mismatch, "Bake even when the seams do not match");
  app.add_flag("--has-holes", opt.prepare.has_holes,
               "Accepted and no longer needed: every zero-thickness sample (a flat sheet, holed or not) is padded");
  app.add_flag("--no-remesh", [&opt](int64_t) { opt.prepare.remesh = false; },
               "Keep the sample's own triangles as micro-patches");
  app.add_option("--stats", stats_path, "Write rays, rays per second, time per table, memory, errors as JSON");
  std::string for_scene, texture_name;
  app.add_option("--for-scene", for_scene,
                 "Bake only the pyramid levels a scene's view needs: PLAN is the view plan of a gathering render "
                 "of the scene (loom-render SCENE --method gather --plan PLAN, e.g. at --spp 1; docs/view-plan.md); "
                 "takes texture NAME's levels_needed (1..8) as --levels")
      ->type_name("PLAN");
  app.add_option("--texture", texture_name, "With --for-scene: the scene's name for this sample's texture");
  bool quiet = false;
  app.add_flag("-q,--quiet", quiet, "No progress bars");
  app.add_flag("--resume", opt.resume,
               "Continue from OUTPUT.checkpoint (saved periodically and on Ctrl-C; same sample and options); "
               "without one, bake from the start (docs/resume.md)");
  app.add_option("--checkpoint-interval", opt.checkpoint_interval_s,
                 fmt::format("Seconds of work between checkpoint saves to OUTPUT.checkpoint (0 = none, at most {:g}; "
                             "default {:g})",
                             loom::bake::kMaxCheckpointIntervalS, loom::bake::kDefaultCheckpointIntervalS));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  opt.progress = !quiet;
  if (!for_scene.empty()) {
    if (texture_name.empty()) return fail("--for-scene needs --texture NAME (the scene's name for this texture)");
    auto levels = levels_for_scene(for_scene, texture_name);
    if (!levels) return fail(levels.message());
    opt.levels = *levels;
  } else if (!texture_name.empty()) {
    return fail("--texture is only meaningful with --for-scene");
  }
  if (!parse_rgb(reflectance, opt.reflectance_override) || !parse_rgb(transmittance, opt.transmittance_override))
    return fail("--reflectance and --transmittance take three numbers");
  if (z_range.size() == 2) {
    opt.prepare.z_min = z_range[0];
    opt.prepare.z_max = z_range[1];
  }

  loom::install_interrupt_handlers();
  g_pending = {output};
  if (!stats_path.empty()) g_pending.push_back(stats_path);
  loom::Stats stats;
  if (loom::Status s = loom::bake::bake(sample, output, opt, stats); !s) {
    if (!loom::interrupted()) return fail(s.message());
    // Stopped: what was and was not written, then where the work done went.
    const auto& j = stats.json();
    const auto saved = j.find("resume");
    std::string checkpoint;
    if (saved != j.end() && saved->contains("checkpoint_saved"))
      checkpoint = fmt::format("the work done is saved in {}: run the same command with --resume to continue",
                               (*saved)["checkpoint_saved"].get<std::string>());
    else if (saved != j.end() && saved->contains("checkpoint_error"))
      checkpoint = fmt::format("no checkpoint was saved ({})", (*saved)["checkpoint_error"].get<std::string>());
    else
      checkpoint = fmt::format("no checkpoint was saved{}", opt.checkpoint_interval_s > 0 ? "" : " (--checkpoint-interval 0)");
    std::fprintf(stderr, "loom-bake: %s; %s\n", loom::interrupted_message(g_written, g_pending).c_str(),
                 checkpoint.c_str());
    return loom::interrupted_exit_code();
  }
  g_written = {output};
  std::erase(g_pending, output);
  if (!stats_path.empty()) {
    if (loom::interrupted()) return fail("");
    if (loom::Status s = stats.write(stats_path); !s) return fail(s.message());
    g_written.push_back(stats_path);
    std::erase(g_pending, stats_path);
  }
  if (loom::interrupted()) return fail("");
  const auto& j = stats.json();
  for (const char* line : {"summary", "note"})
    if (j.contains("resume") && j["resume"].contains(line))
      std::printf("loom-bake: %s\n", j["resume"][line].get<std::string>().c_str());
  std::printf("loom-bake: wrote %s\n", output.c_str());
  std::printf("loom-bake: %d levels, %dx%d bins, %llu micro-patches, %.2f s, %.1f M rays (%.2f M rays/s), peak %.0f MiB\n",
              opt.levels, opt.bins_per_axis, opt.bins_per_axis,
              static_cast<unsigned long long>(j["prepare"]["micro_patches"].get<uint64_t>()),
              j["time"]["total_s"].get<double>(), j["rays"]["total"].get<double>() * 1e-6,
              j["rays_per_second"].get<double>() * 1e-6,
              double(j["memory"]["peak_rss_bytes"].get<uint64_t>()) / (1024.0 * 1024.0));
  return 0;
}
