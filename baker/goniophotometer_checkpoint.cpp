// The goniophotometer's part of a bake checkpoint: its finished replicas' sums
// and tallies (the section's layout is in goniophotometer.h).
#include "baker/goniophotometer.h"

#include <array>
#include <span>

#include "formats/checkpoint_file.h"

namespace loom::bake {
namespace {

// The work's arrays in the section's order (goniophotometer.h).
template <typename Work>
auto work_arrays(Work& w) {
  return std::array{&w.sum,          &w.sum_sq,           &w.sum_nw,     &w.weight_sum,   &w.weight_sum_sq,
                    &w.transparency_sum, &w.transparency_sum_sq, &w.albedo_sum, &w.albedo_sum_sq, &w.albedo_sum_aw};
}

}  // namespace

void save_bsdf_checkpoint(CheckpointBuilder& file, const GonioWork& w) {
  file.add_section(kGonioCheckpointTag, [&](CheckpointSectionWriter& out) {
    out.put(uint32_t(w.bins));
    out.put(w.cells);
    out.put(w.replicas_done);
    if (w.replicas_done == 0) return;
    for (const std::vector<double>* v : work_arrays(w)) out.put_span(std::span<const double>(*v));
    out.put_span(std::span<const uint64_t>(w.tallies.data(), size_t(w.replicas_done) * kGonioTallyWords));
  });
}

Result<std::optional<GonioWork>> load_bsdf_checkpoint(const CheckpointFile& file, const GonioOptions& options) {
  std::optional<CheckpointSectionReader> section = file.section(kGonioCheckpointTag);
  if (!section) return std::optional<GonioWork>();
  CheckpointSectionReader& s = *section;
  GonioWork work = GonioWork::empty_for(options);
  const int saved_bins = int(s.get<uint32_t>());
  const uint64_t saved_cells = s.get<uint64_t>();
  const uint32_t done = s.get<uint32_t>();
  if (s.failed() || saved_bins != work.bins || saved_cells != work.cells || done > uint32_t(kGonioMaxReplicas))
    return file.corrupt("its bsdf section does not fit the options");
  if (done > 0) {
    work.tallies.assign(size_t(done) * kGonioTallyWords, 0);
    for (std::vector<double>* v : work_arrays(work)) s.get_into(v->data(), v->size());
    s.get_into(work.tallies.data(), work.tallies.size());
  }
  if (s.failed() || !s.at_end()) return file.corrupt("its bsdf section has the wrong size");
  work.replicas_done = done;
  return std::optional<GonioWork>(std::move(work));
}

}  // namespace loom::bake
