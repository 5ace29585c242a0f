// The goniophotometer's part of a bake checkpoint: its finished replicas' sums
// and tallies (the section's layout is in goniophotometer.h).
#include "baker/goniophotometer.h"

#include <span>

#include "formats/checkpoint_file.h"

namespace loom::bake {

void save_bsdf_checkpoint(CheckpointBuilder& file, const GonioWork& w) {
  file.add_section(kGonioCheckpointTag, [&](CheckpointSectionWriter& out) {
    out.put(uint32_t(w.bins));
    out.put(w.cells);
    out.put(w.replicas_done);
    if (w.replicas_done == 0) return;
    out.put_span(std::span<const double>(w.sum));
    out.put_span(std::span<const double>(w.sum_sq));
    out.put_span(std::span<const double>(w.transparency_sum));
    out.put_span(std::span<const double>(w.transparency_sum_sq));
    out.put_span(std::span<const double>(w.albedo_sum));
    out.put_span(std::span<const double>(w.albedo_sum_sq));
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
    for (std::vector<double>* v : {&work.sum, &work.sum_sq, &work.transparency_sum, &work.transparency_sum_sq,
                                   &work.albedo_sum, &work.albedo_sum_sq})
      s.get_into(v->data(), v->size());
    s.get_into(work.tallies.data(), work.tallies.size());
  }
  if (s.failed() || !s.at_end()) return file.corrupt("its bsdf section has the wrong size");
  work.replicas_done = done;
  return std::optional<GonioWork>(std::move(work));
}

}  // namespace loom::bake
