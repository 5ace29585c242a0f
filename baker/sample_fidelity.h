// How faithful a prepared sample is to the geometry it was prepared from
// (docs/design.md §5.1): the two-sided Hausdorff distance, the relative change
// of the total area and the change of the direct transparency at 0, 45 and 70
// degrees, all measured against a reference (the clipped, repaired, not
// remeshed sample).
//
// The transparency is measured with the same rays on both meshes, over the
// periodic tiling (baker/periodic_tracer.h): for each angle, kFidelityAzimuths
// azimuths (k * 45 degrees) and a jittered-stratified grid of entry points on
// the top of the slab, deterministic (a fixed hash, no state). Shared rays make
// the difference exact where the geometries agree, so its noise comes from the
// rays that cross where they differ only.
//
// The Hausdorff distance is sampled: every vertex, plus a barycentric grid no
// coarser than `spacing` on each triangle, of each mesh, to its closest point
// on the other (CGAL AABB trees). The distance function is 1-Lipschitz, so the
// true value exceeds the sampled one by at most the grid's covering radius
// (about spacing / sqrt(3)) - in practice far less, because deviations between
// two triangulations of one surface vary smoothly over a triangle.
//
// Built in loom_baker_cgal (the .cpp includes CGAL); this header does not.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <string>

#include "common/mesh.h"
#include "common/status.h"

namespace loom::bake {

struct Sample;

// The bounds preparation must meet (docs/design.md §5.1): Hausdorff distance (tile
// units), |relative area change| and |transparency change| (absolute) at each
// of kFidelityAngles.
inline constexpr double kMaxPrepareHausdorff = 1e-3;
inline constexpr double kMaxPrepareAreaChange = 0.005;
inline constexpr double kMaxPrepareTransparencyChange = 0.003;
inline constexpr std::array<double, 3> kFidelityAnglesDeg = {0.0, 45.0, 70.0};
inline constexpr int kFidelityAzimuths = 8;

struct TransparencyOptions {
  int strata = 64;                       // entry points: strata x strata per (angle, azimuth)
  int azimuths = kFidelityAzimuths;      // phi = k * 360 / azimuths degrees
  double first_azimuth_deg = 0;          // phi of k = 0
  uint64_t seed = 0x5eed'f1de'11c0ffeeULL;
};

// The fraction of rays from above (entering through z_max, travelling down at
// `theta_deg` from the normal) that leave through z_min without hitting
// anything, in the sample's infinite tiling. Fails only when the ray scene
// cannot be built.
Result<double> measure_transparency(const Sample& sample, double theta_deg, const TransparencyOptions& options = {});

// The same at each of kFidelityAnglesDeg (one ray scene).
Result<std::array<double, 3>> measure_transparencies(const Sample& sample, const TransparencyOptions& options = {});

struct Fidelity {
  double hausdorff = 0;      // two-sided, tile units (sampled, see above)
  bool hausdorff_is_lower_bound = false;  // measuring stopped once beyond kMaxPrepareHausdorff
  double area_before = 0;    // reference's total area (tile units^2)
  double area_after = 0;
  double area_change = 0;    // (after - before) / before
  std::array<double, 3> transparency_before{};  // at kFidelityAnglesDeg
  std::array<double, 3> transparency_after{};
  double max_transparency_change() const;
  // True when every figure lies within the kMaxPrepare* bounds.
  bool within_bounds() const;
  // "hausdorff 2.1e-3 > 1e-3 tile" and the like for every figure out of
  // bounds, joined by "; " (empty when within).
  std::string violations() const;
};

// The distance between two meshes (tile units; each vertex and a barycentric
// grid of spacing at most `spacing` per triangle, both ways).
// With a finite stop_above, stops once the distance found exceeds it (the
// result is then a lower bound, above stop_above).
double hausdorff_distance(const Mesh& a, const Mesh& b, double spacing,
                          double stop_above = std::numeric_limits<double>::infinity());

double mesh_area(const Mesh& mesh);

// Everything above for `prepared` against `reference` (both in one slab);
// reference_transparency, when given, is the reference's (measured once for
// several candidates). stop_at_bound: the Hausdorff distance is measured only
// until it exceeds its bound (enough to reject a candidate; much faster).
// Measured costs on the 2-core development machine: docs/design.md §8.1.
inline constexpr double kHausdorffSpacing = 2.5e-3;
Result<Fidelity> measure_fidelity(const Sample& reference, const Sample& prepared,
                                  const std::array<double, 3>* reference_transparency = nullptr,
                                  double hausdorff_spacing = kHausdorffSpacing,
                                  const TransparencyOptions& options = {}, bool stop_at_bound = false);

}  // namespace loom::bake
