// Sample preparation (docs/design.md §2, §5): a raw mesh becomes the periodic sample the
// baker traces, in these steps:
//
//   1. validate   options, indices, materials, finite coordinates
//   2. weld       merge vertices at equal positions, drop triangles that repeat one
//   3. orient     consistent per component; closed ones outward       (CGAL)
//   4. clip       to the tile prism [0,1]^2 x R, drop degenerate faces  (CGAL)
//   5. seams      the cut on x = 0 moved by one period must meet the cut on x = 1
//                 (y likewise): report.max_seam_mismatch
//   6. slab       [z_min, z_max] from the geometry or the options
//   7. remesh     conform the seams, split long constrained edges, remesh
//                 isotropically to ~target_micro_patches triangles with
//                 feature edges protected                           (CGAL),
//      check      against the unremeshed sample: Hausdorff distance,
//                 area, transparency at 0/45/70 deg    (sample_fidelity.cpp)
//      fall back  to split-only refinement, then to the input triangles
//   8. finish     clamp to the prism, report (each candidate is finished
//                 before it is checked: what is checked is what is baked)
//
// Decisions (what the issue left open):
// - Open samples. The baker refuses an empty sample, a non-periodic one (seams
//   that do not match within seam_tolerance, unless allow_seam_mismatch). It
//   does not refuse a flat sample (a painted plane) nor boundary edges
//   strictly inside the tile: two-sided thin sheets are a core use (a flat tile,
//   a perforated sheet, grids of ribbons, textiles) and their rims are such
//   edges. Only the cuts on the tile's sides must close, which the tiling does
//   exactly when the seams match; report.interior_boundary_edges counts the rest.
// - Orientation. Faces are two-sided, so orientation matters for F_i only (which
//   side of a micro-patch is its front). Each connected component is made
//   consistent (vertices are duplicated where the surface is not a manifold);
//   closed components then face outward, open ones face +z when they clearly do
//   (|area-weighted mean normal z| > 0.1), otherwise they keep the input's
//   orientation. Nested shells are not detected: a hollow solid's inner wall is
//   turned to face away from its own centre (into the solid), not into the cavity.
// - Welding merges bitwise-equal positions only: exporters that split vertices
//   per face get their connectivity back, nothing that is apart gets merged.
// - Zero thickness: a slab thinner than 1e-6 (after the z overrides), holed or
//   opaque, is padded by 1e-4 on each side so rays have a slab to cross (an
//   earlier version refused opaque ones unless marked has_holes).
// - Seams share vertices. Near-coincident cut vertices of opposite sides are
//   snapped together and each side gets the other's remaining cut vertices, so
//   the tiled surface is watertight, also with remesh = false.
// - Remeshing protects every boundary edge (cuts and rims) and every edge
//   between two materials: the remesher neither splits, collapses nor moves
//   them, so the seams stay straight and matching. Around that, identically on
//   both sides of a seam: long protected edges are split into equal parts and
//   runs of short ones (a fine mesh's cut) are coarsened, within 5% of an edge
//   length of the original polyline. The target edge length comes from the
//   area; up to two corrective passes bring the count within ~20% of the
//   target.
// - Preservation (docs/design.md §5.1 and §8.1). The unprotected
//   remesher moved thin features (the wicker read 30% more transparent at
//   normal incidence, the grid 4% more at 70 deg, the brick lost 4% of its
//   area). Now edges whose faces' normals differ by more than 40 deg are
//   protected like borders (split first to the target length), and the
//   result is checked against the clipped, repaired, unremeshed sample:
//   Hausdorff distance <= 1e-3 tile, |area change| <= 0.5%, |transparency
//   change| <= 0.003 at 0, 45 and 70 deg with the same rays on both. Beyond a
//   bound, preparation falls back to split-only refinement (edge midpoints
//   only: the input surface exactly), then to the input triangles, with a
//   warning; report.method and report.fallback_reason say which and why.
//   Remeshing is not tried at all when a triangle spanning protected lines is
//   narrower than kNarrowFraction target edges (thin slats took CGAL 10-100 s
//   and such strips cannot be remeshed at that edge length anyway).
//   The checks cost little: the transparency is 3 x 8 x 64 x 64 rays per
//   mesh; the Hausdorff sampling stops at the bound for a rejected remesh and
//   uses the vertices alone for a split candidate (whose triangles lie in
//   their parents' planes).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "baker/option_range.h"
#include "baker/sample.h"
#include "baker/sample_fidelity.h"
#include "baker/sample_mesh_ops.h"
#include "baker/sample_seams.h"
#include "common/interrupt.h"
#include "common/stats.h"

namespace loom::bake {
namespace {

constexpr double kMinThickness = 1e-6;   // tile units: thinner slabs are "zero thickness"
constexpr float kHolePadding = 1e-4f;    // added on each side of a zero-thickness slab with holes
constexpr double kZContainSlack = 1e-6;  // z overrides may cut this much into the geometry
constexpr int kRemeshIterations = 5;
constexpr int kRemeshPasses = 3;
// Edges whose faces' normals differ by more than this are feature edges the
// remesher keeps (docs/design.md §5.1).
constexpr double kFeatureAngleDeg = 40.0;
// Larger than any edge: the Hausdorff distance of a split-only candidate from
// its vertices alone (a split triangle lies in its parent, so its distance to
// the reference is at most its vertices' distance to the parent's plane).
constexpr double kSplitHausdorffSpacing = 1e9;
// Protected strips narrower than this many target edges are not remeshed.
constexpr double kNarrowFraction = 2.0;

// Checks indices, materials and coordinates; fills in a default material for
// meshes built in code without one.
Result<Mesh> validate_mesh(const Mesh& raw, const std::string& source) {
  if (raw.indices.empty()) return error("{}: the sample contains no triangles", source);
  if (raw.indices.size() % 3 != 0)
    return error("{}: the sample's index count {} is not a multiple of 3", source, raw.indices.size());
  for (size_t i = 0; i < raw.positions.size(); ++i) {
    const Vec3 p = raw.positions[i];
    if (!is_finite(p))
      return error("{}: vertex {} has a non-finite coordinate ({}, {}, {}); the sample cannot be prepared", source,
                   i, p.x, p.y, p.z);
  }
  for (size_t i = 0; i < raw.indices.size(); ++i)
    if (raw.indices[i] >= raw.positions.size())
      return error("{}: triangle {} uses vertex {}, but the sample has {} vertices", source, i / 3, raw.indices[i],
                   raw.positions.size());
  Mesh mesh = raw;
  if (mesh.materials.empty()) {
    MeshMaterial material;
    material.name = "default";
    mesh.materials.push_back(material);
  }
  if (mesh.face_materials.empty()) mesh.face_materials.assign(mesh.triangle_count(), 0);
  if (mesh.face_materials.size() != mesh.triangle_count())
    return error("{}: the sample has {} triangles but {} face materials", source, mesh.triangle_count(),
                 mesh.face_materials.size());
  for (size_t t = 0; t < mesh.face_materials.size(); ++t)
    if (mesh.face_materials[t] >= mesh.materials.size())
      return error("{}: triangle {} uses material {}, but the sample has {} materials", source, t,
                   mesh.face_materials[t], mesh.materials.size());
  return mesh;
}

// Merges vertices at bitwise-equal positions (with -0 as +0) and drops
// triangles that then repeat a vertex; returns how many were dropped.
size_t weld(Mesh& mesh) {
  struct Key {
    uint32_t x, y, z;
    bool operator==(const Key&) const = default;
  };
  struct KeyHash {
    size_t operator()(const Key& k) const {
      uint64_t h = k.x * 0x9e3779b97f4a7c15ULL;
      h ^= (h >> 29) ^ (uint64_t(k.y) * 0xbf58476d1ce4e5b9ULL);
      h ^= (h >> 31) ^ (uint64_t(k.z) * 0x94d049bb133111ebULL);
      return static_cast<size_t>(h ^ (h >> 32));
    }
  };
  const auto bits = [](float v) {
    v += 0.0f;  // -0 -> +0
    uint32_t b;
    std::memcpy(&b, &v, sizeof b);
    return b;
  };
  std::unordered_map<Key, uint32_t, KeyHash> seen;
  seen.reserve(mesh.positions.size());
  std::vector<uint32_t> remap(mesh.positions.size());
  std::vector<Vec3> positions;
  for (size_t i = 0; i < mesh.positions.size(); ++i) {
    const Vec3 p = mesh.positions[i];
    auto [it, inserted] = seen.try_emplace(Key{bits(p.x), bits(p.y), bits(p.z)},
                                           static_cast<uint32_t>(positions.size()));
    if (inserted) positions.push_back(p + Vec3(0, 0, 0));  // -0 -> +0 too
    remap[i] = it->second;
  }
  std::vector<uint32_t> indices;
  std::vector<uint32_t> materials;
  indices.reserve(mesh.indices.size());
  materials.reserve(mesh.face_materials.size());
  size_t dropped = 0;
  for (size_t t = 0; t < mesh.triangle_count(); ++t) {
    const uint32_t a = remap[mesh.indices[3 * t]], b = remap[mesh.indices[3 * t + 1]],
                   c = remap[mesh.indices[3 * t + 2]];
    if (a == b || b == c || a == c) {
      ++dropped;
      continue;
    }
    indices.insert(indices.end(), {a, b, c});
    materials.push_back(mesh.face_materials[t]);
  }
  mesh.positions = std::move(positions);
  mesh.indices = std::move(indices);
  mesh.face_materials = std::move(materials);
  return dropped;
}

double triangle_area(const Mesh& mesh, size_t t) {
  const Vec3 a = mesh.positions[mesh.indices[3 * t]], b = mesh.positions[mesh.indices[3 * t + 1]],
             c = mesh.positions[mesh.indices[3 * t + 2]];
  const Vec3 n = cross(b - a, c - a);
  const double x = double(n.x), y = double(n.y), z = double(n.z);
  return 0.5 * std::sqrt(x * x + y * y + z * z);
}

double total_area(const Mesh& mesh) {
  double area = 0;
  for (size_t t = 0; t < mesh.triangle_count(); ++t) area += triangle_area(mesh, t);
  return area;
}

// Drops vertices no triangle uses.
void compact(Mesh& mesh) {
  constexpr uint32_t kUnused = std::numeric_limits<uint32_t>::max();
  std::vector<uint32_t> remap(mesh.positions.size(), kUnused);
  std::vector<Vec3> positions;
  for (uint32_t& i : mesh.indices) {
    if (remap[i] == kUnused) {
      remap[i] = static_cast<uint32_t>(positions.size());
      positions.push_back(mesh.positions[i]);
    }
    i = remap[i];
  }
  mesh.positions = std::move(positions);
}

// The sentence describing a seam mismatch, for the refusal and the warning.
std::string describe_mismatch(const detail::SeamReport& s, double tolerance) {
  const bool x_worse = s.mismatch_x >= s.mismatch_y;
  const double m = x_worse ? s.mismatch_x : s.mismatch_y;
  const char* axis = x_worse ? "x" : "y";
  const size_t cut0 = s.cut_edges[x_worse ? 0 : 2];
  if (std::isinf(m))
    return fmt::format("the sample is not periodic: geometry is cut at {} = {} but nothing meets it at {} = {} "
                       "(seam tolerance {:.3g} tile units)",
                       axis, cut0 > 0 ? 0 : 1, axis, cut0 > 0 ? 1 : 0, tolerance);
  return fmt::format("the sample is not periodic: its cut at {0} = 0, moved by one period, lies up to {1:.4g} "
                     "tile units from its cut at {0} = 1 (seam mismatch {1:.4g}, tolerance {2:.3g})",
                     axis, m, tolerance);
}

// Step 8: clamps to the prism, drops zero-area triangles and unused vertices;
// returns how many triangles went.
size_t finish(Sample& sample) {
  Mesh& m = sample.mesh;
  for (Vec3& p : m.positions) {
    p.x = std::clamp(p.x, 0.0f, 1.0f);
    p.y = std::clamp(p.y, 0.0f, 1.0f);
    p.z = std::clamp(p.z, sample.z_min, sample.z_max);
  }
  size_t kept = 0, removed = 0;
  for (size_t t = 0; t < m.triangle_count(); ++t) {
    if (triangle_area(m, t) <= 0) {
      ++removed;
      continue;
    }
    std::copy_n(m.indices.begin() + 3 * t, 3, m.indices.begin() + 3 * kept);
    m.face_materials[kept++] = m.face_materials[t];
  }
  m.indices.resize(3 * kept);
  m.face_materials.resize(kept);
  compact(m);
  return removed;
}

// The target edge length of an equilateral mesh of `count` triangles over `area`.
double edge_length_for(double area, int count) { return std::sqrt(4.0 * area / (std::sqrt(3.0) * count)); }

}  // namespace

Status check_options(const PrepareOptions& o) {
  LOOM_RETURN_IF_ERROR(check_range("sample preparation", "--microfacets", "target_micro_patches",
                                   o.target_micro_patches, kMinTargetMicroPatches, kMaxTargetMicroPatches));
  if (!std::isfinite(o.seam_tolerance) || o.seam_tolerance < 0)
    return error("seam_tolerance must be a finite, non-negative length (got {})", o.seam_tolerance);
  if ((o.z_min && !std::isfinite(*o.z_min)) || (o.z_max && !std::isfinite(*o.z_max)))
    return error("the z_min/z_max overrides must be finite");
  if (o.z_min && o.z_max && *o.z_min > *o.z_max)
    return error("z_min override {} lies above z_max override {}", *o.z_min, *o.z_max);
  return Status::ok();
}

Result<Sample> prepare_sample(const Mesh& raw, const PrepareOptions& options, const std::string& source,
                              PrepareReport* report) {
  PrepareReport rep;

  // 1. Validate.
  if (Status s = check_options(options); !s) return error("{}: {}", source, s.message());
  auto validated = validate_mesh(raw, source);
  if (!validated) return validated.status();
  Mesh mesh = std::move(validated).value();
  rep.input_triangles = mesh.triangle_count();

  // 2. Weld.
  rep.removed_degenerate += weld(mesh);
  if (mesh.triangle_count() == 0)
    return error("{}: every triangle of the sample is degenerate (it contains no triangles with area)", source);

  // 3. Orient.
  detail::OrientStats orient;
  auto oriented = detail::orient_components(mesh, source, &orient);
  if (!oriented) return oriented.status();
  rep.flipped_components = orient.flipped_components;
  if (orient.duplicated_vertices > 0)
    rep.warnings.push_back(fmt::format("{}: the surface is not a manifold (or not orientable) at some places; {} "
                                       "vertices were duplicated there",
                                       source, orient.duplicated_vertices));

  // 4. Clip.
  detail::ClipStats clip;
  auto clipped_result = detail::clip_to_tile(*oriented, source, &clip);
  if (!clipped_result) return clipped_result.status();
  if (interrupted()) return interrupted_status();
  Mesh clipped = std::move(clipped_result).value();
  compact(clipped);
  rep.removed_degenerate += clip.removed_degenerate;
  rep.clipped_triangles = clipped.triangle_count();
  if (clipped.triangle_count() == 0)
    return error("{}: no geometry of the sample lies inside the tile [0,1]^2 (it contains no triangles there)",
                 source);

  // 5. Seams.
  const detail::SeamReport seams = detail::measure_seams(clipped);
  rep.max_seam_mismatch = std::max(seams.mismatch_x, seams.mismatch_y);
  rep.interior_boundary_edges = seams.interior_boundary_edges;
  if (rep.max_seam_mismatch > options.seam_tolerance) {
    const std::string why = describe_mismatch(seams, options.seam_tolerance);
    if (!options.allow_seam_mismatch)
      return error("{}: {}; fix the model, or allow the mismatch (the tiling will then show cracks or steps)",
                   source, why);
    rep.warnings.push_back(fmt::format("{}: {}; accepted (allow_seam_mismatch), the tiling will show cracks or "
                                       "steps at the seams",
                                       source, why));
  }

  // 6. Slab.
  float geo_min = std::numeric_limits<float>::max(), geo_max = std::numeric_limits<float>::lowest();
  for (const Vec3& p : clipped.positions) {
    geo_min = std::min(geo_min, p.z);
    geo_max = std::max(geo_max, p.z);
  }
  Sample sample;
  sample.z_min = geo_min;
  sample.z_max = geo_max;
  if (options.z_min) {
    if (double(*options.z_min) > double(geo_min) + kZContainSlack)
      return error("{}: z_min override {} lies above the sample's lowest point z = {}; the slab must contain the "
                   "geometry",
                   source, *options.z_min, geo_min);
    sample.z_min = std::min(*options.z_min, geo_min);
  }
  if (options.z_max) {
    if (double(*options.z_max) < double(geo_max) - kZContainSlack)
      return error("{}: z_max override {} lies below the sample's highest point z = {}; the slab must contain the "
                   "geometry",
                   source, *options.z_max, geo_max);
    sample.z_max = std::max(*options.z_max, geo_max);
  }
  if (double(sample.z_max) - double(sample.z_min) < kMinThickness) {
    sample.z_min -= kHolePadding;
    sample.z_max += kHolePadding;
  }

  // 7. Remesh, check, fall back (see the top of the file).
  const double tolerance = std::max(options.seam_tolerance, detail::kOnSide);
  double fidelity_s = 0;
  // The reference: the clipped, repaired sample as it is (what remesh = false bakes).
  Sample reference;
  reference.z_min = sample.z_min;
  reference.z_max = sample.z_max;
  reference.mesh = detail::refine_boundaries(clipped, tolerance, 0.0);
  size_t removed_reference = finish(reference), removed_remesh = 0, removed_split = 0;
  if (reference.mesh.triangle_count() == 0)
    return error("{}: preparation left no triangles (the sample contains no triangles with area)", source);
  const Timer reference_clock;
  auto reference_transparency = measure_transparencies(reference);
  if (!reference_transparency) return error("{}: {}", source, reference_transparency.message());
  fidelity_s += reference_clock.seconds();
  // spacing: the Hausdorff sampling (a split candidate needs its vertices only:
  // its triangles lie in the reference's, see the top of the file).
  const auto measure = [&](const Sample& candidate, double spacing, bool stop_at_bound) -> Result<Fidelity> {
    const Timer clock;
    auto f = measure_fidelity(reference, candidate, &*reference_transparency, spacing, {}, stop_at_bound);
    fidelity_s += clock.seconds();
    if (!f) return error("{}: {}", source, f.message());
    return f;
  };
  // The reference against itself: the figures of "input".
  Fidelity exact;
  exact.area_before = exact.area_after = mesh_area(reference.mesh);
  exact.transparency_before = exact.transparency_after = *reference_transparency;

  if (!options.remesh) {
    sample.mesh = std::move(reference.mesh);
    rep.method = "input";
    rep.fidelity = exact;
  } else {
    // Never coarser than the sample as modelled: coarsening thin strands (wicker,
    // wires) makes them ragged and changes their transparency.
    const int target = std::max(options.target_micro_patches, int(std::min<size_t>(clipped.triangle_count(), kMaxRemeshedMicroPatches)));
    const double first_edge = edge_length_for(total_area(clipped), target);
    double edge = first_edge;
    double best_error = std::numeric_limits<double>::infinity();
    Sample remeshed_sample;
    remeshed_sample.z_min = sample.z_min;
    remeshed_sample.z_max = sample.z_max;
    std::string why;
    // Strips narrower than kNarrowFraction target edges between protected
    // lines: straight to split-only refinement (see sample_seams.h).
    const double narrowest = detail::narrowest_protected_triangle(clipped, kFeatureAngleDeg);
    if (narrowest < kNarrowFraction * edge)
      why = fmt::format("remeshing: a strip between feature edges is {:.3g} tile wide, under {} of the target edge "
                        "length {:.3g}",
                        narrowest, kNarrowFraction, edge);
    for (int pass = 0; pass < kRemeshPasses && why.empty(); ++pass) {
      // A stop between passes (CGAL's remeshing itself cannot be interrupted).
      if (interrupted()) return interrupted_status();
      // Long feature edges are split first: the remesher protects them whole.
      const Mesh refined = detail::split_long_edges(detail::refine_boundaries(clipped, tolerance, edge), edge,
                                                    kMaxRemeshedMicroPatches, kFeatureAngleDeg);
      size_t features = 0;
      auto remeshed = detail::remesh_isotropic(refined, edge, kRemeshIterations, source, kFeatureAngleDeg, &features);
      if (!remeshed) return remeshed.status();
      const double ratio = double(remeshed->triangle_count()) / target;
      const double err = std::abs(std::log(std::max(ratio, 1e-9)));
      if (err < best_error) {
        best_error = err;
        remeshed_sample.mesh = std::move(remeshed).value();
        rep.feature_edges = features;
      }
      if (ratio > 0.85 && ratio < 1.18) break;
      edge *= std::sqrt(std::clamp(ratio, 0.25, 4.0));
    }
    if (interrupted()) return interrupted_status();
    removed_remesh = finish(remeshed_sample);
    const bool narrow = !why.empty();
    if (narrow) {
      // Not remeshed: narrow features.
    } else if (remeshed_sample.mesh.triangle_count() > 0) {
      auto f = measure(remeshed_sample, kHausdorffSpacing, true);
      if (!f) return f.status();
      rep.fidelity = *f;
      if (f->within_bounds()) {
        sample.mesh = std::move(remeshed_sample.mesh);
        rep.method = "remesh";
      } else {
        why = "remeshing: " + f->violations();
      }
    } else {
      why = "remeshing left no triangles";
    }
    if (rep.method.empty()) {
      // Split-only refinement toward the same count: exact but for float rounding.
      Sample split;
      split.z_min = sample.z_min;
      split.z_max = sample.z_max;
      split.mesh = detail::split_long_edges(detail::refine_boundaries(clipped, tolerance, first_edge), first_edge,
                                            size_t(target));
      removed_split = finish(split);
      auto f = split.mesh.triangle_count() > 0 ? measure(split, kSplitHausdorffSpacing, false) : Result<Fidelity>(error("no triangles"));
      if (f && f->within_bounds()) {
        sample.mesh = std::move(split.mesh);
        rep.method = "split";
        rep.fidelity = *f;
      } else {
        if (!f && split.mesh.triangle_count() > 0) return f.status();
        why += "; split-only refinement: " + (f ? f->violations() : std::string("left no triangles"));
        sample.mesh = std::move(reference.mesh);
        rep.method = "input";
        rep.fidelity = exact;
      }
    }
    // A sample too narrow to remesh (decided before trying) is prepared by
    // split-only refinement by design: reported as the method and its reason,
    // not as a warning. A remesh that was tried and missed the bounds, or a
    // fall back to the input triangles, is a warning.
    if (!why.empty()) rep.fallback_reason = why;
    if (!why.empty() && (!narrow || rep.method == "input")) {
      rep.warnings.push_back(fmt::format("{}: remeshing would change the sample beyond the preparation bounds ({}); "
                                         "prepared by {} instead",
                                         source, why,
                                         rep.method == "split" ? "split-only refinement (exact)"
                                                               : "keeping the input triangles"));
    }
  }
  rep.fidelity_seconds = fidelity_s;
  rep.removed_degenerate += rep.method == "remesh" ? removed_remesh : rep.method == "split" ? removed_split : removed_reference;

  if (sample.mesh.triangle_count() == 0)
    return error("{}: preparation left no triangles (the sample contains no triangles with area)", source);
  rep.micro_patches = sample.mesh.triangle_count();
  rep.mean_patch_area = total_area(sample.mesh) / double(rep.micro_patches);
  if (report) *report = std::move(rep);
  return sample;
}

nlohmann::json preparation_json(const PrepareReport& r) {
  const Fidelity& f = r.fidelity;
  nlohmann::json angles = nlohmann::json::array(), before = angles, after = angles, change = angles;
  for (size_t i = 0; i < kFidelityAnglesDeg.size(); ++i) {
    angles.push_back(kFidelityAnglesDeg[i]);
    before.push_back(f.transparency_before[i]);
    after.push_back(f.transparency_after[i]);
    change.push_back(f.transparency_after[i] - f.transparency_before[i]);
  }
  return {{"method", r.method},
          {"fallback_reason", r.fallback_reason.empty() ? nlohmann::json(nullptr) : nlohmann::json(r.fallback_reason)},
          {"hausdorff", f.hausdorff},
          {"area_change", f.area_change},
          {"transparency", {{"angles_deg", angles}, {"before", before}, {"after", after}, {"change", change}}},
          {"feature_edges", r.feature_edges},
          {"bounds",
           {{"hausdorff", kMaxPrepareHausdorff},
            {"area_change", kMaxPrepareAreaChange},
            {"transparency_change", kMaxPrepareTransparencyChange}}}};
}

nlohmann::json preparation_stats(const PrepareReport& r) {
  const Fidelity& f = r.fidelity;
  nlohmann::json j = {{"prepare/method", r.method},
                      {"prepare/fallback_reason", r.fallback_reason},
                      {"prepare/hausdorff", f.hausdorff},
                      {"prepare/area_change", f.area_change},
                      {"prepare/feature_edges", r.feature_edges},
                      {"time/prepare_fidelity_s", r.fidelity_seconds}};
  for (size_t i = 0; i < kFidelityAnglesDeg.size(); ++i) {
    const int deg = static_cast<int>(std::lround(kFidelityAnglesDeg[i]));
    j[fmt::format("prepare/transparency_before_{}", deg)] = f.transparency_before[i];
    j[fmt::format("prepare/transparency_after_{}", deg)] = f.transparency_after[i];
    j[fmt::format("prepare/transparency_change_{}", deg)] = f.transparency_after[i] - f.transparency_before[i];
  }
  return j;
}

}  // namespace loom::bake
