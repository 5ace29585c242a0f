// A periodic texture sample in tile space (docs/design.md §2), as the baker uses it.
//
// Tile space: x, y in [0,1) with period 1 in both, z the height in
// [z_min, z_max] (tile units); the macro surface is z = 0 and +z its normal (the
// "front"). A prepared sample's triangles lie inside the tile prism
// [0,1]^2 x [z_min, z_max] (geometry crossing the sides has been cut there and
// kept), so the infinite tiling is the sample translated by every integer (i, j).
// Its triangles are the micro-patches of F_i and the shadow maps (remeshed to
// even size). Faces are two-sided; each face has a material: Lambertian
// reflectance and optional diffuse transmittance (thin sheets).
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "baker/sample_fidelity.h"
#include "common/math.h"
#include "common/mesh.h"
#include "common/status.h"

namespace loom::bake {

struct Sample {
  Mesh mesh;           // tile units, clipped to the tile prism, material per face
  float z_min = 0.0f;  // slab bottom and top, z_min < z_max
  float z_max = 0.0f;
};

// The remeshing target's range (loom-bake's --microfacets), checked with or
// without remeshing; and the most micro-patches remeshing aims at when the
// clipped sample has more triangles than the target (it never coarsens).
inline constexpr int kMinTargetMicroPatches = 8;
inline constexpr int kMaxTargetMicroPatches = 1 << 20;
inline constexpr int kMaxRemeshedMicroPatches = 1 << 24;

// How a raw mesh becomes a Sample.
struct PrepareOptions {
  // Remeshing target (triangle count, approximately), in [kMinTargetMicroPatches,
  // kMaxTargetMicroPatches]; never below the clipped sample's own triangle count
  // (up to kMaxRemeshedMicroPatches), so remeshing refines but never coarsens.
  int target_micro_patches = 2048;
  bool remesh = true;                 // false: keep the (clipped, repaired) triangles as patches
  double seam_tolerance = 1e-3;       // tile units: largest allowed seam mismatch
  bool allow_seam_mismatch = false;   // go on (with a warning) beyond the tolerance
  std::optional<float> z_min, z_max;  // override the slab (must contain the geometry)
  // Accepted for old command lines and checkpoint keys; no longer needed: every
  // zero-thickness slab, holed or opaque, is padded.
  bool has_holes = false;
};

// What preparation found and did, for the bake's stats and messages.
struct PrepareReport {
  size_t input_triangles = 0;
  size_t removed_degenerate = 0;
  size_t clipped_triangles = 0;       // triangles after clipping to the tile
  size_t micro_patches = 0;           // triangles after remeshing
  double max_seam_mismatch = 0;       // tile units; infinite when geometry is cut on one side only
  double mean_patch_area = 0;         // tile units^2
  size_t interior_boundary_edges = 0; // rims of holes and thin sheets (allowed; the seams are not among them)
  size_t flipped_components = 0;      // connected components whose orientation was reversed
  size_t feature_edges = 0;           // edges the remesher protected as sharp features (beyond boundaries)
  // How the micro-patches were made: "remesh" (isotropic, features protected),
  // "split" (split-only refinement: the input surface exactly) or "input" (the
  // clipped, repaired triangles as they are: remesh = false, or the last
  // fallback). fallback_reason says why remeshing (and splitting) were not
  // kept, empty when the first method was.
  std::string method;
  std::string fallback_reason;
  // The prepared sample against the clipped, repaired, not remeshed one
  // (baker/sample_fidelity.h); zero changes for "input".
  Fidelity fidelity;
  double fidelity_seconds = 0;        // time spent measuring it (part of preparation)
  std::vector<std::string> warnings;
};

// The target's range above, a finite seam_tolerance >= 0, finite z overrides
// with z_min <= z_max; one sentence naming the option. prepare_sample checks
// them (naming its source); BakeOptions::validate too.
Status check_options(const PrepareOptions& options);

// Reads a raw sample: .obj/.ply through common/mesh.h, .vdb through OpenVDB
// (grid `vdb_grid`, or the first level set) meshed at its zero crossing with
// outward normals and one default material (baker/vdb_input.h). A grid name
// for a mesh file is an error.
Result<Mesh> load_raw_sample(const std::filesystem::path& path, const std::string& vdb_grid = "");

// Welds, orients (closed components outward, open ones toward +z), clips to the
// tile, removes degenerate faces, checks the seams and remeshes into
// micro-patches (boundary and material-border edges kept, so opposite seams
// share their vertices). A mesh without materials gets one default material.
// Refuses, with a sentence naming `source`: no triangles (or none inside the
// tile), non-finite coordinates, bad indices or material ids, seams that do not
// match within seam_tolerance (unless allow_seam_mismatch: then a warning),
// and z overrides that cut the geometry; a zero-thickness slab (a flat sheet,
// holed or not) is padded by 1e-4 each side. Boundary edges inside the tile
// (holed sheets, ribbons) are allowed. A remeshed sample is checked against
// the unremeshed one (Hausdorff distance, area, transparency:
// baker/sample_fidelity.h); beyond the bounds preparation falls back to
// split-only refinement, then to the input triangles, with a warning, and
// report.method says which. See the top of sample_prepare.cpp.
Result<Sample> prepare_sample(const Mesh& raw, const PrepareOptions& options, const std::string& source,
                              PrepareReport* report = nullptr);

// The report's fidelity figures as the pack's metadata "preparation" object
// (docs/design.md §5.1): method, fallback_reason (null when none), hausdorff,
// area_change, transparency {angles_deg, before, after, change}, feature_edges
// and the bounds. Deterministic (no timings): it goes into the pack's bytes.
nlohmann::json preparation_json(const PrepareReport& report);

// The same as flat stats keys under "prepare/" (prepare/hausdorff,
// prepare/area_change, prepare/transparency_change_0, ...), plus the time the
// checks took (time/prepare_fidelity_s), for loom-bake --stats.
nlohmann::json preparation_stats(const PrepareReport& report);

}  // namespace loom::bake
