// describe() and describe_json() (pack.h): what `loom-pack info` prints.
#include <map>

#include <nlohmann/json.hpp>

#include "formats/pack.h"

namespace loom {
namespace {

std::string human_bytes(uint64_t bytes) {
  constexpr std::array<const char*, 5> kUnits = {"B", "KiB", "MiB", "GiB", "TiB"};
  double value = static_cast<double>(bytes);
  size_t unit = 0;
  while (value >= 1024.0 && unit + 1 < kUnits.size()) {
    value /= 1024.0;
    ++unit;
  }
  return unit == 0 ? fmt::format("{} B", bytes) : fmt::format("{:.1f} {}", value, kUnits[unit]);
}

// Bytes of each kind's blobs, all levels together, in kind order.
std::map<BlobKind, uint64_t> bytes_by_kind(const PackReader& pack) {
  std::map<BlobKind, uint64_t> out;
  for (const PackBlobInfo& b : pack.blobs()) out[b.kind] += b.size;
  return out;
}

// The metadata as JSON: an object, null when empty, or discarded when invalid.
nlohmann::json parsed_metadata(const PackHeader& header) {
  if (header.metadata_json.empty()) return nullptr;
  return nlohmann::json::parse(header.metadata_json, nullptr, false);
}

}  // namespace

std::string describe(const PackReader& pack) {
  const PackHeader& h = pack.header();
  const int bins = h.bins_per_axis * h.bins_per_axis;
  std::string out;
  auto line = [&out](std::string_view label, const std::string& text) {
    out += fmt::format("{:<16}{}\n", label, text);
  };
  line("pack", pack.path().string());
  line("format version", fmt::format("{} ({}, {} bytes)", pack.format_version(),
                                     human_bytes(pack.file_size()), pack.file_size()));
  line("bins",
       fmt::format("N = {}: {} per hemisphere, {} per sphere", h.bins_per_axis, bins, 2 * bins));
  std::string cells;
  for (int l = 0; l < h.levels; ++l) cells += fmt::format("{}{}x{}", l ? ", " : "", 1 << l, 1 << l);
  line("levels", fmt::format("{} (cells per level: {})", h.levels, cells));
  line("tile z", fmt::format("[{}, {}]", h.z_min, h.z_max));
  line("micro-geometry",
       h.micro_patch_count == 0
           ? std::string("none")
           : fmt::format("{} micro-patches, {} vertices, {} triangles, {} materials",
                         h.micro_patch_count, h.vertex_count, h.triangle_count, h.material_count));
  out += "tables\n";
  for (const auto& [kind, bytes] : bytes_by_kind(pack))
    out += fmt::format("  {:<20}{:>12}  ({} bytes)\n", blob_kind_name(kind), human_bytes(bytes),
                       bytes);
  out += "blobs\n";
  for (const PackBlobInfo& b : pack.blobs())
    out += fmt::format("  {:<22}{:<4} {:<22} {:>12} bytes at {}\n", b.name, dtype_name(b.dtype),
                       fmt::format("[{}]", fmt::join(b.shape, ", ")), b.size, b.offset);

  const nlohmann::json metadata = parsed_metadata(h);
  if (metadata.is_discarded()) {
    line("error summary", "unknown (the metadata is not valid JSON)");
  } else if (metadata.is_object() && metadata.contains("error_summary")) {
    const nlohmann::json& summary = metadata["error_summary"];
    if (summary.is_object() && !summary.empty()) {
      out += "error summary\n";
      for (const auto& [key, value] : summary.items()) {
        // A table's per-entry errors read as percentages; anything else as JSON.
        if (value.is_object() && value.contains("median_rel") && value.contains("p95_rel") &&
            value["median_rel"].is_number() && value["p95_rel"].is_number()) {
          std::string text = fmt::format("  {}: per-entry error median {:.2f}%, p95 {:.2f}%", key,
                                         100 * value["median_rel"].get<double>(), 100 * value["p95_rel"].get<double>());
          if (value.contains("entries") && value["entries"].is_number())
            text += fmt::format(" ({} entries)", value["entries"].dump());
          if (value.contains("counts_for_target") && value["counts_for_target"].is_boolean() &&
              !value["counts_for_target"].get<bool>())
            text += ", under a tenth of the light: not waited for";
          out += text + "\n";
        } else {
          out += fmt::format("  {}: {}\n", key, value.dump());
        }
      }
    } else {
      line("error summary", summary.dump());
    }
  } else {
    line("error summary", "none recorded");
  }
  // The baker's preparation fidelity (docs/design.md §5.1), when recorded.
  if (metadata.is_object() && metadata.contains("preparation") && metadata["preparation"].is_object()) {
    const nlohmann::json& p = metadata["preparation"];
    const auto number = [&p](const char* key) {
      return p.contains(key) && p[key].is_number() ? fmt::format("{:.3g}", p[key].get<double>()) : std::string("?");
    };
    out += "preparation\n";
    out += fmt::format("  method: {}\n", p.value("method", std::string("?")));
    if (p.contains("fallback_reason") && p["fallback_reason"].is_string())
      out += fmt::format("  fallback: {}\n", p["fallback_reason"].get<std::string>());
    out += fmt::format("  hausdorff: {} tile\n", number("hausdorff"));
    if (p.contains("area_change") && p["area_change"].is_number())
      out += fmt::format("  area change: {:+.3g}%\n", 100 * p["area_change"].get<double>());
    const nlohmann::json t = p.value("transparency", nlohmann::json::object());
    if (t.is_object() && t.contains("angles_deg") && t.contains("before") && t.contains("after") &&
        t["angles_deg"].is_array() && t["before"].is_array() && t["after"].is_array()) {
      for (size_t i = 0; i < t["angles_deg"].size() && i < t["before"].size() && i < t["after"].size(); ++i) {
        const nlohmann::json &a = t["angles_deg"][i], &b = t["before"][i], &c = t["after"][i];
        if (!a.is_number() || !b.is_number() || !c.is_number()) continue;
        out += fmt::format("  transparency at {} deg: {:.4f} -> {:.4f} ({:+.4f})\n", a.get<double>(),
                           b.get<double>(), c.get<double>(), c.get<double>() - b.get<double>());
      }
    }
  }
  return out;
}

nlohmann::json describe_json(const PackReader& pack) {
  const PackHeader& h = pack.header();
  nlohmann::json j;
  j["path"] = pack.path().string();
  j["file_size"] = pack.file_size();
  j["format_version"] = pack.format_version();
  j["bins_per_axis"] = h.bins_per_axis;
  j["bins_per_hemisphere"] = h.bins_per_axis * h.bins_per_axis;
  j["levels"] = h.levels;
  nlohmann::json cells = nlohmann::json::array();
  for (int l = 0; l < h.levels; ++l) cells.push_back(1 << l);
  j["cells_per_axis"] = cells;
  j["z_min"] = h.z_min;
  j["z_max"] = h.z_max;
  j["micro_patch_count"] = h.micro_patch_count;
  j["vertex_count"] = h.vertex_count;
  j["triangle_count"] = h.triangle_count;
  j["material_count"] = h.material_count;
  nlohmann::json tables = nlohmann::json::object();
  for (const auto& [kind, bytes] : bytes_by_kind(pack)) tables[blob_kind_name(kind)] = bytes;
  j["table_bytes"] = tables;
  nlohmann::json blobs = nlohmann::json::array();
  for (const PackBlobInfo& b : pack.blobs()) {
    blobs.push_back({{"name", b.name},
                     {"kind", blob_kind_name(b.kind)},
                     {"level", b.level},
                     {"dtype", dtype_name(b.dtype)},
                     {"shape", b.shape},
                     {"offset", b.offset},
                     {"size", b.size},
                     {"checksum", fmt::format("{:016x}", b.checksum)}});
  }
  j["blobs"] = blobs;
  const nlohmann::json metadata = parsed_metadata(h);
  if (metadata.is_discarded()) {
    j["metadata"] = nullptr;
    j["metadata_error"] = "the metadata is not valid JSON";
  } else {
    j["metadata"] = metadata;
  }
  j["error_summary"] = metadata.is_object() && metadata.contains("error_summary")
                           ? metadata["error_summary"]
                           : nlohmann::json(nullptr);
  j["preparation"] = metadata.is_object() && metadata.contains("preparation") ? metadata["preparation"]
                                                                               : nlohmann::json(nullptr);
  return j;
}

}  // namespace loom
