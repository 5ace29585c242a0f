#include "baker/bake.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <memory>
#include <system_error>
#include <utility>

#include <nlohmann/json.hpp>
#include <tbb/global_control.h>

#include "baker/checkpoint.h"
#include "baker/goniophotometer.h"
#include "baker/interreflection.h"
#include "baker/option_range.h"
#include "baker/periodic_tracer.h"
#include "baker/shadow_maps.h"
#include "common/bins.h"
#include "common/interrupt.h"
#include "common/progress.h"
#include "formats/pack.h"

namespace loom::bake {

namespace {

std::unique_ptr<Progress> make_progress(const BakeOptions& options, const char* label, uint64_t total) {
  return std::make_unique<Progress>(label, total, options.progress && Progress::stderr_is_terminal());
}

// A stop: saves what is done (when checkpointing) and says so in the stats.
Status stopped(CheckpointWriter& checkpoint, Stats& stats) {
  if (checkpoint.enabled()) {
    if (Status s = checkpoint.save_now(); s) {
      stats.set("resume/checkpoint_saved", checkpoint.path().string());
    } else {
      stats.set("resume/checkpoint_error", s.message());
    }
  }
  return interrupted_status();
}

}  // namespace


namespace {

// F_i's per-entry errors, reported as the tables' are (docs/design.md §5.3):
// the median and 95th percentile of the relative standard errors of the
// entries at least a tenth of their row's mean (row: patch and channel, over
// the sphere bins). F_i is not converged adaptively: its error is reported.
nlohmann::json interreflection_errors(const Interreflection& fi, int sphere_bins) {
  std::vector<double> rel;
  const size_t bins = size_t(sphere_bins), per_patch = bins * 3;
  for (size_t patch = 0; patch * per_patch < fi.values.size(); ++patch) {
    for (size_t c = 0; c < 3; ++c) {
      double mean = 0;
      for (size_t k = 0; k < bins; ++k) mean += double(fi.values[patch * per_patch + k * 3 + c]) / double(bins);
      for (size_t k = 0; k < bins; ++k) {
        const size_t e = patch * per_patch + k * 3 + c;
        const double v = double(fi.values[e]);
        if (v > 0 && v >= 0.1 * mean && e < fi.std_error.size()) rel.push_back(double(fi.std_error[e]) / v);
      }
    }
  }
  const auto quantile = [&](double q) {
    if (rel.empty()) return 0.0;
    const size_t k = std::min(rel.size() - 1, static_cast<size_t>(q * double(rel.size() - 1) + 0.5));
    std::nth_element(rel.begin(), rel.begin() + std::ptrdiff_t(k), rel.end());
    return rel[k];
  };
  const double median = quantile(0.5), p95 = quantile(0.95);
  return {{"median_rel", median}, {"p95_rel", p95}, {"entries", rel.size()}};
}

GonioOptions gonio_options(const BakeOptions& options) {
  GonioOptions gonio;
  gonio.levels = options.levels;
  gonio.bins_per_axis = options.bins_per_axis;
  gonio.samples = options.samples;
  gonio.walks = options.walks;
  gonio.bounces = options.bounces;
  gonio.min_replicas = options.min_replicas;
  gonio.max_replicas = options.max_replicas;
  gonio.target_error = options.target_error;
  gonio.max_seconds = options.max_seconds;
  gonio.seed = options.seed;
  return gonio;
}

ShadowOptions shadow_options(const BakeOptions& options) {
  ShadowOptions shadow;
  shadow.bins_per_axis = options.bins_per_axis;
  shadow.rays_per_bin = options.shadow_rays_per_bin;
  shadow.seed = options.seed;
  return shadow;
}

InterreflectionOptions interreflection_options(const BakeOptions& options) {
  InterreflectionOptions fi;
  fi.bins_per_axis = options.bins_per_axis;
  fi.form_factor_rays = options.form_factor_rays;
  // Every inter-reflection a path of at most `bounces` interactions can make
  // after its first (direct) one, like the tables' paths.
  fi.bounces = std::max(options.bounces - 1, 1);
  fi.seed = options.seed;
  return fi;
}

double gib(uint64_t bytes) { return double(bytes) / double(uint64_t(1) << 30); }

}  // namespace

Status validate(const BakeOptions& o) {
  LOOM_RETURN_IF_ERROR(check_range("bake", "--threads", "threads", o.threads, 0, kMaxThreads));
  LOOM_RETURN_IF_ERROR(check_options(gonio_options(o)));
  LOOM_RETURN_IF_ERROR(check_options(shadow_options(o)));
  LOOM_RETURN_IF_ERROR(check_options(interreflection_options(o)));
  if (!(o.checkpoint_interval_s >= 0 && o.checkpoint_interval_s <= kMaxCheckpointIntervalS))
    return error("--checkpoint-interval {} is out of range; expected 0 (no checkpoints) to {} seconds",
                 o.checkpoint_interval_s, kMaxCheckpointIntervalS);
  const std::pair<const char*, const std::optional<Rgb>*> overrides[] = {
      {"--reflectance", &o.reflectance_override}, {"--transmittance", &o.transmittance_override}};
  for (const auto& [option, c] : overrides)
    if (*c && !((*c)->r >= 0 && (*c)->g >= 0 && (*c)->b >= 0 && (*c)->r <= 1 && (*c)->g <= 1 && (*c)->b <= 1))
      return error("{} {} {} {} is out of range; expected three values in [0, 1]", option, (*c)->r, (*c)->g,
                   (*c)->b);
  if (o.reflectance_override && o.transmittance_override)
    for (int ch = 0; ch < 3; ++ch)
      if ((*o.reflectance_override)[ch] + (*o.transmittance_override)[ch] > 1.0f)
        return error("--reflectance + --transmittance exceeds 1 (the material would create energy)");
  if (!(std::isfinite(o.prepare.seam_tolerance) && o.prepare.seam_tolerance >= 0))
    return error("--seam-tolerance {} is out of range; expected a finite length >= 0", o.prepare.seam_tolerance);
  if (o.prepare.z_min && !(std::isfinite(*o.prepare.z_min) && std::isfinite(*o.prepare.z_max)))
    return error("--z-range {} {} is not finite", *o.prepare.z_min, *o.prepare.z_max);
  if (o.prepare.z_min.has_value() != o.prepare.z_max.has_value())
    return error("--z-range needs both z_min and z_max");
  if (o.prepare.z_min && !(*o.prepare.z_min < *o.prepare.z_max))
    return error("--z-range {},{} is empty; expected z_min < z_max", *o.prepare.z_min, *o.prepare.z_max);
  LOOM_RETURN_IF_ERROR(check_options(o.prepare));
  return Status::ok();
}

BakeMemory estimate_bake_memory(const BakeOptions& options, uint64_t micro_patches) {
  BakeMemory m;
  m.bsdf_bytes = bsdf_memory_bytes(gonio_options(options), options.threads);
  m.shadow_bytes = shadow_maps_memory_bytes(shadow_options(options), micro_patches);
  m.interreflection_bytes = interreflection_memory_bytes(interreflection_options(options), micro_patches);
  if (options.checkpoint_interval_s > 0) m.checkpoint_bytes = std::max(m.bsdf_bytes, m.interreflection_bytes);
  return m;
}

Status check_bake_memory(const std::string& source, const BakeOptions& options, uint64_t micro_patches,
                         uint64_t budget_bytes) {
  const uint64_t budget = budget_bytes > 0 ? budget_bytes : memory_budget_bytes(kMaxMemoryBytes);
  const BakeMemory m = estimate_bake_memory(options, micro_patches);
  if (m.total() <= budget) return Status::ok();
  return error("{}: --levels {} --bins {} with {} micro-patches would need an estimated {:.1f} GiB (BSDF tables "
               "{:.1f}, shadow maps {:.1f}, F_i {:.1f}, checkpoint saves {:.1f}), more than the {:.1f} GiB limit "
               "(this machine's memory, at most {} GiB); lower --levels, --bins, --microfacets or "
               "--form-factor-rays",
               source, options.levels, options.bins_per_axis, micro_patches, gib(m.total()), gib(m.bsdf_bytes),
               gib(m.shadow_bytes), gib(m.interreflection_bytes), gib(m.checkpoint_bytes), gib(budget),
               kMaxMemoryBytes >> 30);
}

Status bake(const std::filesystem::path& sample_path, const std::filesystem::path& pack_path,
            const BakeOptions& options, Stats& stats) {
  const std::string source = sample_path.string();
  if (Status s = validate(options); !s) return error("{}: {}", source, s.message());
  // Up front with the micro-patch target (remeshing gives at least that many),
  // again below with the count the preparation made.
  LOOM_RETURN_IF_ERROR(
      check_bake_memory(source, options, options.prepare.remesh ? uint64_t(options.prepare.target_micro_patches) : 0));
  std::optional<tbb::global_control> threads;
  if (options.threads > 0) threads.emplace(tbb::global_control::max_allowed_parallelism, size_t(options.threads));
  const Timer total;

  // 0. The checkpoint to resume from: checked whole now, its key once the sample is prepared.
  const std::filesystem::path checkpoint_file = checkpoint_path(pack_path);
  std::optional<CheckpointFile> resumed;
  if (options.resume) {
    std::error_code ec;
    if (std::filesystem::exists(checkpoint_file, ec)) {
      auto file = read_checkpoint(checkpoint_file);
      if (!file) return file.status();
      resumed = std::move(*file);
    } else {
      stats.set("resume/note", fmt::format("no checkpoint {} to resume from; baked from the start",
                                           checkpoint_file.string()));
    }
  }

  // 1. The sample.
  Timer phase;
  auto raw = load_raw_sample(sample_path, options.vdb_grid);
  if (!raw) return raw.status();
  for (MeshMaterial& m : raw->materials) {
    if (options.reflectance_override) m.reflectance = *options.reflectance_override;
    if (options.transmittance_override) m.transmittance = *options.transmittance_override;
    for (int ch = 0; ch < 3; ++ch)
      if (m.reflectance[ch] + m.transmittance[ch] > 1.0f + 1e-6f)
        return error("{}: material \"{}\" reflects and transmits more than it receives (Kd + Tf > 1)", source, m.name);
  }
  PrepareReport prep;
  auto prepared = prepare_sample(*raw, options.prepare, source, &prep);
  if (!prepared) return prepared.status();
  const Sample& sample = *prepared;
  LOOM_RETURN_IF_ERROR(check_bake_memory(source, options, sample.mesh.triangle_count()));
  stats.set("time/prepare_s", phase.seconds());
  stats.set("prepare/input_triangles", prep.input_triangles);
  stats.set("prepare/removed_degenerate", prep.removed_degenerate);
  stats.set("prepare/clipped_triangles", prep.clipped_triangles);
  stats.set("prepare/micro_patches", prep.micro_patches);
  stats.set("prepare/max_seam_mismatch", prep.max_seam_mismatch);
  stats.set("prepare/mean_patch_area", prep.mean_patch_area);
  stats.set("prepare/warnings", prep.warnings);
  const nlohmann::json prep_stats = preparation_stats(prep);
  for (const auto& [key, value] : prep_stats.items()) stats.set(key, value);
  stats.set("sample/z_min", sample.z_min);
  stats.set("sample/z_max", sample.z_max);

  auto scene = PeriodicScene::build(sample);
  if (!scene) return error("{}: {}", source, scene.message());
  if (interrupted()) return interrupted_status();

  auto key = make_checkpoint_key(sample_path, sample, options);
  if (!key) return key.status();
  Checkpoint restored;
  if (resumed) {
    const std::string difference = describe_key_difference(CheckpointKey{resumed->key()}, *key);
    if (!difference.empty())
      return error("{}: the checkpoint was made for another bake ({}); bake without --resume to start over",
                   checkpoint_file.string(), difference);
    CheckpointPhases phases;
    phases.bsdf = gonio_options(options);
    phases.shadow = shadow_options(options);
    phases.interreflection = interreflection_options(options);
    phases.patches = sample.mesh.triangle_count();
    auto decoded = load_checkpoint(*resumed, phases);
    if (!decoded) return decoded.status();
    restored = std::move(*decoded);
    resumed->release();  // decoded: free the copy
  }
  CheckpointWriter checkpoint(checkpoint_file, options.checkpoint_interval_s);
  CheckpointContents contents;
  contents.key = &*key;

  // 2. BRDF / BTDF / transparency pyramids.
  phase.reset();
  GonioOptions gonio = gonio_options(options);
  auto gonio_progress = make_progress(options, "bsdf", uint64_t(options.max_replicas));
  gonio.progress = gonio_progress.get();
  GonioWork gonio_work = restored.bsdf ? std::move(*restored.bsdf) : GonioWork::empty_for(gonio);
  const uint64_t bsdf_reused = gonio_work.replicas_done;
  std::atomic<uint64_t> bsdf_finished{0};
  gonio_work.after_item = [&] {
    checkpoint.save_if_due();
    const uint64_t n = bsdf_finished.fetch_add(1, std::memory_order_relaxed) + 1;
    if (options.after_unit) options.after_unit("bsdf", n);
  };
  gonio.work = &gonio_work;
  contents.bsdf = &gonio_work;
  checkpoint.set_contents(contents);
  auto tables = bake_bsdf(*scene, gonio);
  gonio_progress->finish();
  if (!tables && interrupted()) return stopped(checkpoint, stats);
  if (!tables) return error("{}: {}", source, tables.message());
  (void)checkpoint.save_at_phase_end();  // a failed save is reported at the end (stats checkpoint/error)
  const double gonio_s = phase.seconds();
  stats.set("time/bsdf_s", gonio_s);
  stats.set("rays/bsdf", tables->rays);
  stats.set("bsdf/replicas", tables->replicas);
  stats.set("bsdf/points", tables->paths);
  stats.set("bsdf/target_met", tables->target_met);
  stats.set("bsdf/stopped_by_time", tables->stopped_by_time);
  for (const char* table : {"brdf_front", "btdf_front", "brdf_back", "btdf_back", "transparency_front",
                            "transparency_back"}) {
    stats.set(fmt::format("bsdf/{}_median_rel", table), tables->error_summary[table]["median_rel"].get<double>());
    stats.set(fmt::format("bsdf/{}_p95_rel", table), tables->error_summary[table]["p95_rel"].get<double>());
  }

  // 3. Self-shadow maps.
  phase.reset();
  ShadowOptions shadow = shadow_options(options);
  auto shadow_progress = make_progress(options, "shadow maps", sample.mesh.triangle_count());
  shadow.progress = shadow_progress.get();
  ShadowWork shadow_work = restored.shadow ? std::move(*restored.shadow)
                                           : ShadowWork::empty_for(sample.mesh.triangle_count(), shadow);
  const uint64_t shadow_reused = shadow_work.done.count();
  std::atomic<uint64_t> shadow_finished{0};
  shadow_work.after_patch = [&] {
    checkpoint.save_if_due();
    const uint64_t n = shadow_finished.fetch_add(1, std::memory_order_relaxed) + 1;
    if (options.after_unit) options.after_unit("shadow", n);
  };
  shadow.work = &shadow_work;
  contents.shadow = &shadow_work;
  contents.shadow_words = &shadow_work.words;
  checkpoint.set_contents(contents);
  auto shadows = bake_shadow_maps(*scene, shadow);
  shadow_progress->finish();
  if (!shadows && interrupted()) return stopped(checkpoint, stats);
  if (!shadows) return error("{}: {}", source, shadows.message());
  contents.shadow_words = &shadows->words;
  checkpoint.set_contents(contents);
  (void)checkpoint.save_at_phase_end();
  stats.set("time/shadow_maps_s", phase.seconds());
  stats.set("rays/shadow_maps", shadows->rays);

  // 4. F_i.
  phase.reset();
  InterreflectionOptions fi = interreflection_options(options);
  auto fi_progress = make_progress(options, "interreflection", sample.mesh.triangle_count());
  fi.progress = fi_progress.get();
  const bool interreflection_reused = restored.interreflection.has_value();
  InterreflectionWork fi_work = restored.interreflection_work
                                    ? std::move(*restored.interreflection_work)
                                    : InterreflectionWork::empty_for(sample.mesh.triangle_count(), fi);
  const uint64_t fi_reused = interreflection_reused ? sample.mesh.triangle_count() : fi_work.done.count();
  std::atomic<uint64_t> fi_finished{0};
  fi_work.after_patch = [&] {
    checkpoint.save_if_due();
    const uint64_t n = fi_finished.fetch_add(1, std::memory_order_relaxed) + 1;
    if (options.after_unit) options.after_unit("interreflection", n);
  };
  std::atomic<uint64_t> bounces_finished{0};
  fi_work.after_bounce = [&] {
    checkpoint.save_if_due();
    if (options.after_unit) options.after_unit("interreflection_bounce", ++bounces_finished);
  };
  const int bounces_reused = std::max(fi_work.bounces_done, 0);
  fi.work = &fi_work;
  contents.interreflection_work = &fi_work;
  checkpoint.set_contents(contents);
  Result<Interreflection> inter =
      interreflection_reused ? Result<Interreflection>(std::move(*restored.interreflection))
                             : bake_interreflection(*scene, fi);
  if (interreflection_reused) fi_progress->advance(sample.mesh.triangle_count());
  fi_progress->finish();
  if (!inter && interrupted()) return stopped(checkpoint, stats);
  if (!inter) return error("{}: {}", source, inter.message());
  contents.interreflection = &*inter;
  contents.interreflection_work = nullptr;  // the result supersedes it
  checkpoint.set_contents(contents);
  fi_work = InterreflectionWork();
  if (interrupted()) return stopped(checkpoint, stats);  // everything is done: the checkpoint keeps it all
  stats.set("time/interreflection_s", phase.seconds());
  stats.set("rays/interreflection", inter->rays);
  const nlohmann::json fi_errors = interreflection_errors(*inter, 2 * options.bins_per_axis * options.bins_per_axis);
  stats.set("interreflection/median_rel", fi_errors["median_rel"]);
  stats.set("interreflection/p95_rel", fi_errors["p95_rel"]);

  // 5. The pack.
  phase.reset();
  const Mesh& mesh = sample.mesh;
  std::vector<float> vertices, materials;
  vertices.reserve(mesh.positions.size() * 3);
  for (const Vec3& p : mesh.positions) vertices.insert(vertices.end(), {p.x, p.y, p.z});
  for (const MeshMaterial& m : mesh.materials)
    materials.insert(materials.end(), {m.reflectance.r, m.reflectance.g, m.reflectance.b, m.transmittance.r,
                                       m.transmittance.g, m.transmittance.b});
  nlohmann::json error_summary = tables->error_summary;
  error_summary["interreflection_mean_std_error"] = inter->mean_std_error;
  error_summary["interreflection"] = fi_errors;
  nlohmann::json metadata = {
      {"bake",
       {{"sample", sample_path.filename().string()},
        {"levels", options.levels},
        {"bins_per_axis", options.bins_per_axis},
        {"samples", options.samples},
        {"walks", options.walks},
        {"replicas", tables->replicas},
        {"target_error", options.target_error},
        {"bounces", options.bounces},
        {"interreflection_bounces", std::max(options.bounces - 1, 1)},
        {"seed", options.seed},
        {"shadow_rays_per_bin", options.shadow_rays_per_bin},
        {"form_factor_rays", options.form_factor_rays},
        {"micro_patches", prep.micro_patches},
        {"max_seam_mismatch", prep.max_seam_mismatch}}},
      {"error_summary", error_summary}};
  metadata["preparation"] = preparation_json(prep);

  PackHeader header;
  header.bins_per_axis = options.bins_per_axis;
  header.levels = options.levels;
  header.micro_patch_count = mesh.triangle_count();
  header.vertex_count = mesh.positions.size();
  header.triangle_count = mesh.triangle_count();
  header.material_count = mesh.materials.size();
  header.z_min = sample.z_min;
  header.z_max = sample.z_max;
  header.metadata_json = metadata.dump();
  PackWriter writer(header);
  for (int side = 0; side < 2; ++side) {
    const Side s = side == 0 ? Side::kFront : Side::kBack;
    for (int l = 0; l < options.levels; ++l) {
      LOOM_RETURN_IF_ERROR(writer.add(brdf_kind(s), l, std::span<const float>(tables->brdf[size_t(side)][size_t(l)])));
      LOOM_RETURN_IF_ERROR(writer.add(btdf_kind(s), l, std::span<const float>(tables->btdf[size_t(side)][size_t(l)])));
      LOOM_RETURN_IF_ERROR(
          writer.add(transparency_kind(s), l, std::span<const float>(tables->transparency[size_t(side)][size_t(l)])));
    }
  }
  LOOM_RETURN_IF_ERROR(writer.add(BlobKind::kShadowMaps, 0, std::span<const uint64_t>(shadows->words)));
  LOOM_RETURN_IF_ERROR(writer.add(BlobKind::kInterreflection, 0, std::span<const float>(inter->values)));
  LOOM_RETURN_IF_ERROR(writer.add(BlobKind::kVertices, 0, std::span<const float>(vertices)));
  LOOM_RETURN_IF_ERROR(writer.add(BlobKind::kTriangles, 0, std::span<const uint32_t>(mesh.indices)));
  LOOM_RETURN_IF_ERROR(writer.add(BlobKind::kTriangleMaterials, 0, std::span<const uint32_t>(mesh.face_materials)));
  LOOM_RETURN_IF_ERROR(writer.add(BlobKind::kMaterials, 0, std::span<const float>(materials)));
  LOOM_RETURN_IF_ERROR(writer.write(pack_path));
  stats.set("time/write_s", phase.seconds());
  std::error_code ec;
  std::filesystem::remove(checkpoint_file, ec);  // the pack supersedes it (a stale one from another bake too)

  const uint64_t patches = sample.mesh.triangle_count();
  const uint64_t bsdf_items = gonio_work.items();
  stats.set("resume/resumed", resumed.has_value());
  stats.set("resume/bsdf_items_reused", bsdf_reused);
  stats.set("resume/bsdf_items", bsdf_items);
  stats.set("resume/shadow_patches_reused", shadow_reused);
  stats.set("resume/shadow_patches", patches);
  stats.set("resume/interreflection_reused", interreflection_reused);
  stats.set("resume/interreflection_patches_reused", fi_reused);
  stats.set("resume/interreflection_patches", patches);
  stats.set("resume/interreflection_bounces_reused", interreflection_reused ? fi.bounces : bounces_reused);
  stats.set("resume/units_reused", bsdf_reused + shadow_reused + fi_reused);
  stats.set("resume/units_total", bsdf_items + 2 * patches);
  if (resumed)
    stats.set("resume/summary",
              fmt::format("resumed from {}: reused {} of {} bsdf replicas, {} of {} shadow-map patches, {} of {} "
                          "inter-reflection patches and {} bounces{}",
                          checkpoint_file.string(), bsdf_reused, bsdf_items, shadow_reused, patches, fi_reused,
                          patches, interreflection_reused ? fi.bounces : bounces_reused,
                          interreflection_reused ? " (the phase was complete)" : ""));
  stats.set("checkpoint/saves", checkpoint.saves());
  stats.set("checkpoint/save_s", checkpoint.seconds());
  stats.set("checkpoint/last_bytes", checkpoint.last_bytes());
  stats.set("checkpoint/interval_s", options.checkpoint_interval_s);
  if (Status s = checkpoint.first_error(); !s) stats.set("checkpoint/error", s.message());

  const uint64_t rays = tables->rays + shadows->rays + inter->rays;
  const double seconds = total.seconds();
  stats.set("rays/total", rays);
  stats.set("rays_per_second", seconds > 0 ? double(rays) / seconds : 0.0);
  stats.set("rays_per_second_bsdf", gonio_s > 0 ? double(tables->rays) / gonio_s : 0.0);
  stats.set("time/total_s", seconds);
  stats.set("memory/peak_rss_bytes", peak_resident_bytes());
  stats.set("error_summary", error_summary);
  stats.set("pack", pack_path.string());
  return Status::ok();
}

}  // namespace loom::bake
