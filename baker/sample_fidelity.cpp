// Preparation fidelity (baker/sample_fidelity.h). Includes CGAL (AABB trees for
// the Hausdorff distance), so it builds in loom_baker_cgal.
#include "baker/sample_fidelity.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include "baker/periodic_tracer.h"
#include "baker/sample.h"
#include "common/rng.h"

namespace loom::bake {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point3 = Kernel::Point_3;
using Triangle3 = Kernel::Triangle_3;
using TriangleIterator = std::vector<Triangle3>::const_iterator;
using Primitive = CGAL::AABB_triangle_primitive<Kernel, TriangleIterator>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;

Point3 point(const Mesh& m, uint32_t i) {
  const Vec3 p = m.positions[i];
  return Point3(p.x, p.y, p.z);
}

std::vector<Triangle3> triangles(const Mesh& m) {
  std::vector<Triangle3> out;
  out.reserve(m.triangle_count());
  for (size_t t = 0; t < m.triangle_count(); ++t) {
    const Triangle3 tri(point(m, m.indices[3 * t]), point(m, m.indices[3 * t + 1]), point(m, m.indices[3 * t + 2]));
    if (!tri.is_degenerate()) out.push_back(tri);
  }
  return out;
}

// The largest distance from `from`'s samples to the surface of `to`. Samples
// of one triangle are queried in order, each with the previous one's closest
// point as the search's hint (neighbouring samples have neighbouring closest
// points: about 3x faster on the wicker).
double one_sided(const Mesh& from, const std::vector<Triangle3>& to, double spacing, double stop_above) {
  if (to.empty() || from.triangle_count() == 0) return 0;
  const double stop2 = stop_above * stop_above;
  std::atomic<bool> stop{false};
  Tree tree(to.begin(), to.end());
  // Built here, before the parallel queries: CGAL builds the tree and its
  // search structure lazily on the first query otherwise, and threads would
  // race to build it.
  tree.build();
  tree.accelerate_distance_queries();
  return std::sqrt(tbb::parallel_reduce(
      tbb::blocked_range<size_t>(0, from.triangle_count()), 0.0,
      [&](const tbb::blocked_range<size_t>& r, double w) {
        for (size_t t = r.begin(); t != r.end() && !stop.load(std::memory_order_relaxed); ++t) {
          Point3 a = point(from, from.indices[3 * t]), b = point(from, from.indices[3 * t + 1]),
                 c = point(from, from.indices[3 * t + 2]);
          // a and b: the shortest edge, so that a sliver gets few rows.
          const double ab = CGAL::squared_distance(a, b), bc = CGAL::squared_distance(b, c),
                       ca = CGAL::squared_distance(c, a);
          if (bc < ab && bc <= ca) {
            std::swap(a, c);  // bc -> ba
          } else if (ca < ab && ca < bc) {
            std::swap(b, c);  // ca -> ba
          }
          const int n1 = std::clamp(int(std::ceil(std::sqrt(CGAL::squared_distance(a, b)) / spacing)), 1, 256);
          const int n2 = std::clamp(int(std::ceil(std::sqrt(CGAL::squared_distance(a, c)) / spacing)), 1, 256);
          Point3 hint = tree.closest_point(a);
          // p = a + (i / n1) (b - a) + (j / n2) (c - a) with i / n1 + j / n2 <= 1:
          // the corners and a grid of spacing at most `spacing` along ab and ac.
          for (int i = 0; i <= n1; ++i) {
            const double u = double(i) / n1;
            const int j_max = int(std::floor((1 - u) * n2 + 1e-9));
            for (int j = 0; j <= j_max; ++j) {
              const double v = double(j) / n2;
              const Point3 p = a + u * (b - a) + v * (c - a);
              hint = tree.closest_point(p, hint);
              w = std::max(w, CGAL::squared_distance(p, hint));
            }
            if (j_max < n2 && i < n1) {  // the point on edge bc of this row
              const Point3 p = a + u * (b - a) + (1 - u) * (c - a);
              hint = tree.closest_point(p, hint);
              w = std::max(w, CGAL::squared_distance(p, hint));
            }
          }
          w = std::max(w, CGAL::squared_distance(c, tree.closest_point(c, hint)));
          if (w > stop2) stop.store(true, std::memory_order_relaxed);
        }
        return w;
      },
      [](double x, double y) { return std::max(x, y); }));
}

}  // namespace

double mesh_area(const Mesh& m) {
  double area = 0;
  for (size_t t = 0; t < m.triangle_count(); ++t) {
    const Vec3 a = m.positions[m.indices[3 * t]], b = m.positions[m.indices[3 * t + 1]],
               c = m.positions[m.indices[3 * t + 2]];
    const double ux = double(b.x) - double(a.x), uy = double(b.y) - double(a.y), uz = double(b.z) - double(a.z);
    const double vx = double(c.x) - double(a.x), vy = double(c.y) - double(a.y), vz = double(c.z) - double(a.z);
    const double nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
    area += 0.5 * std::sqrt(nx * nx + ny * ny + nz * nz);
  }
  return area;
}

double hausdorff_distance(const Mesh& a, const Mesh& b, double spacing, double stop_above) {
  const double ab = one_sided(a, triangles(b), spacing, stop_above);
  if (ab > stop_above) return ab;
  return std::max(ab, one_sided(b, triangles(a), spacing, stop_above));
}

namespace {

double transparency(const PeriodicTracer& s, double theta_deg, const TransparencyOptions& o) {
  const double theta = theta_deg * std::numbers::pi / 180.0;
  const int n = std::max(o.strata, 1), azimuths = std::max(o.azimuths, 1);
  const float z_start = s.z_max() + s.epsilon();
  const auto rows = size_t(azimuths) * size_t(n);
  const uint64_t through = tbb::parallel_reduce(
      tbb::blocked_range<size_t>(0, rows), uint64_t(0),
      [&](const tbb::blocked_range<size_t>& r, uint64_t count) {
        for (size_t row = r.begin(); row != r.end(); ++row) {
          const int k = int(row / size_t(n)), iy = int(row % size_t(n));
          const double phi = (o.first_azimuth_deg + 360.0 * k / azimuths) * std::numbers::pi / 180.0;
          const Vec3 dir(float(std::sin(theta) * std::cos(phi)), float(std::sin(theta) * std::sin(phi)),
                         float(-std::cos(theta)));
          Rng rng(o.seed, row);  // one stream per row: the same rays whatever the threads
          for (int ix = 0; ix < n; ++ix) {
            const double x = (ix + rng.uniform_double()) / n, y = (iy + rng.uniform_double()) / n;
            const PeriodicHit hit = s.trace(Vec3(float(x), float(y), z_start), dir);
            count += hit.end == TraceEnd::kExitBack;
          }
        }
        return count;
      },
      [](uint64_t a, uint64_t b) { return a + b; });
  return double(through) / double(rows * size_t(n));
}

}  // namespace

Result<double> measure_transparency(const Sample& sample, double theta_deg, const TransparencyOptions& options) {
  auto scene = PeriodicScene::build(sample);
  if (!scene) return scene.status();
  return transparency(*scene, theta_deg, options);
}

Result<std::array<double, 3>> measure_transparencies(const Sample& sample, const TransparencyOptions& options) {
  auto scene = PeriodicScene::build(sample);
  if (!scene) return scene.status();
  std::array<double, 3> out{};
  for (size_t i = 0; i < kFidelityAnglesDeg.size(); ++i) out[i] = transparency(*scene, kFidelityAnglesDeg[i], options);
  return out;
}

double Fidelity::max_transparency_change() const {
  double worst = 0;
  for (size_t i = 0; i < transparency_before.size(); ++i)
    worst = std::max(worst, std::abs(transparency_after[i] - transparency_before[i]));
  return worst;
}

bool Fidelity::within_bounds() const { return violations().empty(); }

std::string Fidelity::violations() const {
  std::string out;
  const auto add = [&out](const std::string& s) { out += (out.empty() ? "" : "; ") + s; };
  if (!(hausdorff <= kMaxPrepareHausdorff))
    add(fmt::format("Hausdorff distance {}{:.3g} > {:.3g} tile", hausdorff_is_lower_bound ? "at least " : "",
                    hausdorff, kMaxPrepareHausdorff));
  if (!(std::abs(area_change) <= kMaxPrepareAreaChange))
    add(fmt::format("area change {:+.3g}% beyond {:.3g}%", 100 * area_change, 100 * kMaxPrepareAreaChange));
  for (size_t i = 0; i < kFidelityAnglesDeg.size(); ++i) {
    const double d = transparency_after[i] - transparency_before[i];
    if (!(std::abs(d) <= kMaxPrepareTransparencyChange))
      add(fmt::format("transparency at {} deg {:.4f} -> {:.4f} ({:+.4f}, bound {})", kFidelityAnglesDeg[i],
                      transparency_before[i], transparency_after[i], d, kMaxPrepareTransparencyChange));
  }
  return out;
}

Result<Fidelity> measure_fidelity(const Sample& reference, const Sample& prepared,
                                  const std::array<double, 3>* reference_transparency, double hausdorff_spacing,
                                  const TransparencyOptions& options, bool stop_at_bound) {
  Fidelity f;
  f.hausdorff = hausdorff_distance(reference.mesh, prepared.mesh, hausdorff_spacing,
                                   stop_at_bound ? kMaxPrepareHausdorff : std::numeric_limits<double>::infinity());
  f.hausdorff_is_lower_bound = stop_at_bound && f.hausdorff > kMaxPrepareHausdorff;
  f.area_before = mesh_area(reference.mesh);
  f.area_after = mesh_area(prepared.mesh);
  f.area_change = f.area_before > 0 ? (f.area_after - f.area_before) / f.area_before : 0;
  if (reference_transparency) {
    f.transparency_before = *reference_transparency;
  } else {
    auto t = measure_transparencies(reference, options);
    if (!t) return t.status();
    f.transparency_before = *t;
  }
  auto t = measure_transparencies(prepared, options);
  if (!t) return t.status();
  f.transparency_after = *t;
  return f;
}

}  // namespace loom::bake
