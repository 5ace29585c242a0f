// The virtual goniophotometer (docs/design.md §4-5, paper §2).
//
// Steps, as in bake_bsdf below:
//   1. Check the options and the sample's materials.
//   2. Replicas, one after the other, each on all threads: surface points
//      (trace_point) and transparency rows (trace_transparency), summed in
//      fixed point; then the replica is folded into the work's sums; more
//      replicas until the per-entry errors meet the target.
//   3. The finest tables from the replicas' sums, each row normalized; a parent the mean of its four children.
//   4. Summarize the per-entry errors and the absorbed (lost, truncated) energy.
//
// Estimator. Light of constant radiance L from bin i onto the cell's part of
// z = 0 brings the energy L A_cell projsolid(i). A micro-surface point x (unit
// normal n, reflectance rho, transmittance tau) receives from direction w in
// bin i, when w is unoccluded (the ray from x toward w escapes the tiling),
// L |n.w| dw per unit area, on the side sigma that faces w, and the light
// counts for the cell where the line through x along w crosses z = 0. Being
// Lambertian, x sends what it receives on side sigma out again as a cosine
// distribution, rho of it from sigma and tau from the other side, whatever
// the direction it came from; of a unit cosine emission from one side, the
// part leaving the slab into exit bin o is
//   D(o) = 1/pi integral over bin o of V(w) max(0, n_side.w) dw   (directly)
//        + M(o)                                                  (after more bounces)
// So, with A the sample's area and x uniform over it,
//   brdf(c,i,o) = A / A_cell E_x[ integral over bin i, crossing c, of V |n.w| dw
//                 * (rho (D_sigma(o) + M_sigma(o)) + tau (D_other(o) + M_other(o))) ] / (projsolid(i) projsolid(o))
// (btdf the same for o on the other side). Each point traces two rays with
// directions uniform in every sphere bin: an escaping ray is an entry of
// weight |n.w| solid_angle / projsolid(i) for its bin and cell and, the same
// ray, a sample of D for its bin as an exit; walks from the point (cosine,
// then Lambertian bounces with Russian roulette as before) whose first segment
// does not escape give M. The pair i = o pairs each ray with the bin's other
// ray, so no ray is both the light and the exit: the estimator is unbiased
// (up to the energy of lost and truncated walks, reported). Points are
// stratified along the cumulative area. For a flat tile every ray escapes and
// |n.w| = w.z, so the entries are exact up to how the points fall in the cells.
//
// Row normalization. Everything that lands from a row is 1 - transparency of
// it: the entries' weights W summed over a row estimate exactly that. Their
// noise (how many points' rays happen to land in the row) is shared by every
// entry of the row, and 1 - T is known far better (straight rays, another
// estimate), so an entry is N (1 - T) / W with N its raw estimate, pooled
// over the replicas (normalized() below: a ratio of means, with the delta
// method's standard error). For a flat tile this leaves only the escape rays'
// cosine noise inside the bins.
//
// Honest errors. A replica is an independent estimate (its own random streams
// for every point and row); the tables come from the sums of G replicas and
// each entry's standard error from their spread (for a plain mean, the
// replicas' standard deviation / sqrt(G); for the normalized entries, the delta
// method on the same sums): what two bakes with different seeds differ by,
// with no assumption on the stratification or on how entries correlate.
//
// Determinism. Within a replica every thread adds into its own fixed-point
// accumulator; integer sums do not depend on the order, so neither the thread
// count nor the schedule changes a replica. Replicas are folded in order.

#include "baker/goniophotometer.h"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <xmmintrin.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <numeric>
#include <string_view>
#include <thread>
#include <type_traits>

#include "baker/option_range.h"
#include "common/bins.h"
#include "common/check.h"
#include "common/interrupt.h"
#include "common/rng.h"
#include "common/sampling.h"
#include "common/stats.h"

namespace loom::bake {
namespace {

// Russian roulette starts after this many interactions.
constexpr int kRouletteAfter = 3;

// How a face scatters, precomputed per triangle (hero-channel selection).
struct Scatter {
  float p_reflect = 0;     // probability of reflecting rather than transmitting
  Rgb reflect_factor;      // rho / p_reflect
  Rgb transmit_factor;     // tau / (1 - p_reflect)
  Rgb rho, tau;            // the material's reflectance and transmittance
  bool black = true;       // rho = tau = 0: the path ends here
};

uint64_t table_floats(const GonioOptions& options) {
  const uint64_t bins = uint64_t(options.bins_per_axis) * uint64_t(options.bins_per_axis);
  uint64_t floats = 0;
  for (int level = 0; level < options.levels; ++level) {
    const uint64_t cells = uint64_t(1) << (2 * level);
    floats += cells * (2 * bins * bins * 3 + bins);  // brdf + btdf + transparency
  }
  const uint64_t finest = uint64_t(1) << (2 * (options.levels - 1));
  if (options.keep_standard_errors) floats += finest * (2 * bins * bins * 3 + bins + 2 * bins * 3);
  return 2 * floats;  // both sides
}

// Options in range (check_options) whose tables together are too large.
Status check_table_size(const GonioOptions& options) {
  const uint64_t bytes = table_floats(options) * sizeof(float);
  if (bytes > kGonioMaxTableBytes)
    return error("goniophotometer: levels {} with bins_per_axis {} need {:.1f} GiB of tables, more than the "
                 "{} GiB allowed; lower one of them",
                 options.levels, options.bins_per_axis, double(bytes) / double(uint64_t(1) << 30),
                 kGonioMaxTableBytes >> 30);
  return Status::ok();
}

Result<std::vector<Scatter>> scatter_per_triangle(const Mesh& mesh) {
  const size_t triangles = mesh.triangle_count();
  if (mesh.face_materials.size() != triangles)
    return error("goniophotometer: the sample has {} triangles but {} face materials", triangles,
                 mesh.face_materials.size());
  std::vector<Scatter> per_material(mesh.materials.size());
  for (size_t m = 0; m < mesh.materials.size(); ++m) {
    const MeshMaterial& material = mesh.materials[m];
    const Rgb rho = material.reflectance, tau = material.transmittance;
    for (int c = 0; c < 3; ++c) {
      if (!(rho[c] >= 0 && rho[c] <= 1 && tau[c] >= 0 && tau[c] <= 1))
        return error("goniophotometer: material {} ('{}') has reflectance {} and transmittance {} in channel {}, "
                     "outside [0, 1]",
                     m, material.name, rho[c], tau[c], c);
      if (rho[c] + tau[c] > 1 + 1e-6f)
        return error("goniophotometer: material {} ('{}') reflects and transmits more than it receives "
                     "(reflectance {} + transmittance {} > 1 in channel {})",
                     m, material.name, rho[c], tau[c], c);
    }
    Scatter& s = per_material[m];
    s.rho = rho;
    s.tau = tau;
    const float total = rho.mean() + tau.mean();
    s.black = !(total > 0);
    if (s.black) continue;
    s.p_reflect = rho.mean() / total;
    if (s.p_reflect > 0) s.reflect_factor = rho / s.p_reflect;
    if (s.p_reflect < 1) s.transmit_factor = tau / (1 - s.p_reflect);
  }
  std::vector<Scatter> result(triangles);
  for (size_t t = 0; t < triangles; ++t) {
    const uint32_t m = mesh.face_materials[t];
    if (m >= per_material.size())
      return error("goniophotometer: triangle {} has material {}, but the sample has {} materials", t, m,
                   per_material.size());
    result[t] = per_material[m];
  }
  return result;
}


// Stop checks: every this many surface points or transparency rows.
constexpr int kPointsPerInterruptPoll = 16;

// Replica accumulators are fixed point, 2^-40 per unit: integer sums do not
// depend on the order in which threads add, so a replica is the same on any
// thread count. Every contribution is >= 0 and far below 2^23.
constexpr double kFixedScale = 0x1p40;
constexpr double kInvFixedScale = 0x1p-40;
inline int64_t to_fixed(double v) { return static_cast<int64_t>(v * kFixedScale + 0.5); }

double wrap01(double v) { return v - std::floor(v); }

// What one replica adds beyond its tables, kGonioTallyWords words.
struct ReplicaTally {
  uint64_t queries = 0, points = 0, lost = 0, truncated = 0;
  // Per incident side: energy of lost / truncated walks, over the incident energy of all rows.
  std::array<double, 2> lost_energy{}, truncated_energy{};
};
static_assert(std::is_trivially_copyable_v<ReplicaTally> && sizeof(ReplicaTally) == kGonioTallyWords * sizeof(uint64_t));

// Per-entry error statistics of one table: relative standard errors of the
// entries that are at least a tenth of their row's mean, and the absolute ones.
struct TableErrors {
  std::vector<double> rel;
  double sum_abs = 0, max_abs = 0;
  uint64_t count = 0;

  void add_abs(double se) {
    sum_abs += se;
    max_abs = std::max(max_abs, se);
    ++count;
  }
  // q in [0, 1]; 0 without entries. Reorders rel.
  double quantile(double q) {
    if (rel.empty()) return 0;
    const size_t k = std::min(rel.size() - 1, static_cast<size_t>(q * double(rel.size() - 1) + 0.5));
    std::nth_element(rel.begin(), rel.begin() + std::ptrdiff_t(k), rel.end());
    return rel[k];
  }
  nlohmann::json json() {
    const double median = quantile(0.5), p95 = quantile(0.95);
    return {{"median_rel", median},
            {"p95_rel", p95},
            {"entries", rel.size()},
            {"mean_abs", count ? sum_abs / double(count) : 0.0},
            {"max_abs", max_abs}};
  }
};

// Standard error of the mean of g replica estimates with sum s1 and sum of squares s2.
double replica_se(double s1, double s2, int g) {
  if (g < 2) return 0;
  const double gd = g;
  return std::sqrt(std::max(0.0, s2 - s1 * s1 / gd) / (gd * (gd - 1)));
}

// --- Cosine-weighted directions inside a bin --------------------------------
//
// In the square coordinates (a, b) = (2s - 1, 2t - 1) of common/bins.h the
// equal-area map has constant Jacobian and cos theta = 1 - max(a^2, b^2), so a
// direction of a bin's rectangle [a0,a1] x [b0,b1] with density proportional
// to cos theta is a point of the rectangle with density proportional to
// g(a, b) = 1 - max(a^2, b^2). It is drawn by inversion: a from its marginal,
// then b given a; both CDFs are closed forms, inverted by safeguarded Newton.

// P(a, B) = integral over y in [0, B] of max(a^2, y^2) (odd in B).
double max_sq_line(double a, double b) {
  const double aa = std::fabs(a), bb = std::fabs(b);
  const double value = bb <= aa ? aa * aa * bb : (2 * aa * aa * aa + bb * bb * bb) / 3;
  return std::copysign(value, b);
}

// M(A, B) = integral over [0, A] x [0, B] of max(x^2, y^2) (odd in A and in B):
// for 0 <= B <= A, the square [0,B]^2 gives B^4 / 2 and the strip [B,A] x [0,B]
// gives B (A^3 - B^3) / 3; the integrand is symmetric in x and y.
double max_sq_area(double a, double b) {
  double hi = std::fabs(a), lo = std::fabs(b);
  if (lo > hi) std::swap(lo, hi);
  const double value = lo * lo * lo * lo / 2 + lo * (hi * hi * hi - lo * lo * lo) / 3;
  return ((a < 0) != (b < 0)) ? -value : value;
}

// Solves cdf(x) = target on [lo, hi] for a nondecreasing cdf with derivative pdf.
// `guess` is the first iterate (the uniform answer, close: g varies little in a bin).
template <typename Cdf, typename Pdf>
double invert_cdf(const Cdf& cdf, const Pdf& pdf, double target, double lo, double hi, double guess) {
  constexpr double kTolerance = 1e-13;  // square units; floats resolve ~1e-7
  double x = std::clamp(guess, lo, hi);
  for (int iteration = 0; iteration < 100; ++iteration) {
    const double f = cdf(x) - target;
    if (f > 0) {
      hi = x;
    } else {
      lo = x;
    }
    const double d = pdf(x);
    double next = d > 0 ? x - f / d : lo + (hi - lo) * 0.5;
    if (!(next >= lo && next <= hi)) next = lo + (hi - lo) * 0.5;  // Newton left the bracket: bisect
    if (std::fabs(next - x) <= kTolerance || hi - lo <= kTolerance) return next;
    x = next;
  }
  return x;
}

}  // namespace

Vec3 sample_bin_cosine(const HemisphereBins& bins, int bin, Side side, double u1, double u2) {
  const int n = bins.n(), col = bin % n, row = bin / n;
  const double a0 = 2.0 * col / n - 1, a1 = 2.0 * (col + 1) / n - 1;
  const double b0 = 2.0 * row / n - 1, b1 = 2.0 * (row + 1) / n - 1;
  const double width_b = b1 - b0;
  // Marginal of a: F(a) = integral over [a0, a] x [b0, b1] of g.
  const auto max_sq_rect = [&](double a) {
    return max_sq_area(a, b1) - max_sq_area(a0, b1) - max_sq_area(a, b0) + max_sq_area(a0, b0);
  };
  const auto cdf_a = [&](double a) { return (a - a0) * width_b - max_sq_rect(a); };
  const auto pdf_a = [&](double a) { return width_b - (max_sq_line(a, b1) - max_sq_line(a, b0)); };
  const double s = std::clamp(u1, 0.0, 1.0), t = std::clamp(u2, 0.0, 1.0);
  const double a = invert_cdf(cdf_a, pdf_a, s * cdf_a(a1), a0, a1, a0 + s * (a1 - a0));
  // b given a: G(b) = integral over [b0, b] of g(a, .).
  const auto cdf_b = [&](double b) { return (b - b0) - (max_sq_line(a, b) - max_sq_line(a, b0)); };
  const auto pdf_b = [&](double b) { return 1 - std::max(a * a, b * b); };
  const double b = invert_cdf(cdf_b, pdf_b, t * cdf_b(b1), b0, b1, b0 + t * width_b);
  // Back to the bin's own (u, v), kept off its edges (where the outermost bins
  // reach cos theta = 0) for HemisphereBins::direction.
  const auto inside = [](double v) {
    constexpr float kLow = 0x1p-25f, kHigh = 1.0f - 0x1p-24f;
    return std::clamp(static_cast<float>(v), kLow, kHigh);
  };
  return bins.direction(bin, side, inside((a - a0) / (a1 - a0)), inside((b - b0) / width_b));
}

namespace {

// Light landing on a surface point from one sphere bin, counted for one cell
// and one side of the face: the sum of its escape rays' entry weights, and of
// weight * own (for pairing each ray with the bin's other ones).
struct Entry {
  int cell, bin, sigma;
  double w, w_own;
};

// One replica's accumulators, per worker thread (summed, in integers, at its
// end), and a point's scratch space (reused: no allocation per point).
struct Accumulator {
  std::vector<float> dsum, m, response;
  std::array<std::vector<uint32_t>, 2> nonzero;  // per side: the response's non-zero entries
  std::vector<Entry> entries;
  std::vector<int64_t> table;         // GonioWork::sum's layout, fixed point
  std::vector<int64_t> row_weight;    // [cell][incident sphere bin]: landing weight W, fixed point
  std::array<int64_t, 4> absorbed{};  // [incident side][lost, truncated], fixed point
  uint64_t queries = 0, lost = 0, truncated = 0;
};

// A square coordinate of a bin kept off its edges, where the outermost bins
// reach the horizon (z = 0).
float inside_bin(float u) { return std::clamp(u, 0x1p-25f, 1.0f - 0x1p-24f); }

// A direction uniform inside bin `bin` of an n x n grid (the equal-area map of
// common/bins.h, evaluated in float: HemisphereBins::direction's double map
// and its edge checks exist so that a direction lands back in its bin; an
// escape ray's bin is known by construction, and a float direction off the
// bin by ~1e-7 changes nothing measurable). A third of the points' time was
// the double map's sincos.
Vec3 bin_direction(int n, int bin, bool back, float u, float v) {
  const float a = 2.0f * (float(bin % n) + u) / float(n) - 1.0f;
  const float b = 2.0f * (float(bin / n) + v) / float(n) - 1.0f;
  const Vec2 d = concentric_square_to_disk(a, b);
  const float r2 = d.x * d.x + d.y * d.y;
  const float scale = std::sqrt(std::max(0.0f, 2.0f - r2));
  const float z = 1.0f - r2;
  return {d.x * scale, d.y * scale, back ? -z : z};
}

// Random streams: surface point k of replica g, and transparency row r of replica g.
uint64_t point_stream(uint32_t replica, uint64_t k) { return (uint64_t(replica) << 44) + k; }
uint64_t row_stream(uint32_t replica, size_t row) { return (uint64_t(1) << 63) + (uint64_t(replica) << 32) + row; }

class Goniophotometer {
 public:
  Goniophotometer(const PeriodicScene& scene, const GonioOptions& options, std::vector<Scatter> scatter)
      : scene_(scene),
        options_(options),
        scatter_(std::move(scatter)),
        bins_(options.bins_per_axis),
        axis_cells_(1 << (options.levels - 1)),
        cells_(axis_cells_ * axis_cells_),
        bin_count_(bins_.count()),
        sphere_bins_(2 * bin_count_) {
    const Mesh& mesh = scene.sample().mesh;
    const size_t triangles = mesh.triangle_count();
    area_cdf_.resize(triangles);
    normals_.resize(triangles);
    double area = 0;
    for (size_t t = 0; t < triangles; ++t) {
      const Vec3 a = mesh.positions[mesh.indices[3 * t]], b = mesh.positions[mesh.indices[3 * t + 1]],
                 c = mesh.positions[mesh.indices[3 * t + 2]];
      const Vec3 n = cross(b - a, c - a);
      const float twice = length(n);
      // Degenerate triangles get no points (no light lands there); black ones
      // do: light lands on them (it counts in the row's landing weight) and
      // scatters nothing.
      const bool usable = twice > 0 && std::isfinite(twice);
      area += usable ? 0.5 * double(twice) : 0.0;
      area_cdf_[t] = area;
      normals_[t] = usable ? n / twice : Vec3(0, 0, 1);
    }
    area_ = area;
    points_ = std::max<uint64_t>(1, uint64_t(options.samples) * uint64_t(cells_) / uint64_t(kGonioRaysPerBin));
    proj_.resize(size_t(sphere_bins_));
    for (int b = 0; b < sphere_bins_; ++b) proj_[size_t(b)] = bins_.proj_solid_angle(b % bin_count_);
    solid_angle_ = bins_.solid_angle();
    // Largest cos theta in each bin: 1 - max(a^2, b^2) at the square point nearest the centre.
    const int n = options.bins_per_axis;
    z_max_.resize(size_t(bin_count_));
    for (int bin = 0; bin < bin_count_; ++bin) {
      const auto nearest = [n](int k) {
        const double lo = 2.0 * k / n - 1, hi = 2.0 * (k + 1) / n - 1;
        return lo <= 0 && hi >= 0 ? 0.0 : std::min(std::fabs(lo), std::fabs(hi));
      };
      const double a = nearest(bin % n), b = nearest(bin / n);
      z_max_[size_t(bin)] = float(1 - std::max(a * a, b * b));
    }
  }

  int sphere_bins() const { return sphere_bins_; }
  uint64_t points() const { return points_; }
  size_t table_size() const { return size_t(cells_) * size_t(sphere_bins_) * size_t(sphere_bins_) * 3; }
  size_t rows() const { return size_t(cells_) * size_t(sphere_bins_); }

  // Surface point k of replica g, into `acc`.
  void trace_point(uint32_t replica, uint64_t k, Accumulator& acc) const;
  // Row (cell, incident sphere bin) of replica g: the fraction of its straight
  // rays that cross the slab touching nothing.
  double trace_transparency(uint32_t replica, size_t row, Accumulator& acc) const;

 private:
  // The cell where the line through x along toward_light crosses z = 0 (x and
  // y in double, so that a grazing line's long run keeps its precision).
  int cell_of(Vec3 x, Vec3 toward_light) const {
    const double t = -double(x.z) / double(toward_light.z);
    const double px = wrap01(double(x.x) + double(toward_light.x) * t);
    const double py = wrap01(double(x.y) + double(toward_light.y) * t);
    const int u = std::min(axis_cells_ - 1, static_cast<int>(px * axis_cells_));
    const int v = std::min(axis_cells_ - 1, static_cast<int>(py * axis_cells_));
    return v * axis_cells_ + u;
  }
  // Goes on with a walk whose ray `dir` has just made `hit` (a triangle) after
  // `interactions` interactions; adds the throughput it leaves the slab with to
  // m[sphere bin * 3 + channel] and the energy it loses to the two sums.
  void walk(Vec3 dir, PeriodicHit hit, int interactions, Rgb throughput, Rng& rng, float* m, Accumulator& acc,
            double& lost_energy, double& truncated_energy) const;

  const PeriodicScene& scene_;
  const GonioOptions& options_;
  std::vector<Scatter> scatter_;
  HemisphereBins bins_;
  int axis_cells_, cells_, bin_count_, sphere_bins_;
  std::vector<double> area_cdf_;  // cumulative area of the usable triangles
  std::vector<Vec3> normals_;     // unit geometric normals
  std::vector<double> proj_;      // projected solid angle of each sphere bin
  double area_ = 0;
  double solid_angle_ = 0;  // of every bin
  std::vector<float> z_max_;  // per bin: its largest cos theta
  uint64_t points_ = 0;     // per replica
};

void Goniophotometer::walk(Vec3 dir, PeriodicHit hit, int interactions, Rgb throughput, Rng& rng, float* m,
                           Accumulator& acc, double& lost_energy, double& truncated_energy) const {
  const float epsilon = scene_.epsilon();
  for (;;) {
    if (interactions == options_.bounces) {
      ++acc.truncated;
      truncated_energy += double(throughput.mean());
      return;
    }
    ++interactions;
    const Scatter& s = scatter_[hit.triangle];
    if (s.black) return;
    if (!(std::fabs(length(hit.normal) - 1.0f) < 1e-3f)) {
      ++acc.lost;  // a degenerate triangle has no side to leave on: absorbed
      lost_energy += double(throughput.mean());
      return;
    }
    const Vec3 facing = dot(hit.normal, dir) < 0 ? hit.normal : -hit.normal;  // toward where the ray came from
    Vec3 leave_normal;
    if (rng.uniform() < s.p_reflect) {
      throughput *= s.reflect_factor;
      leave_normal = facing;
    } else {
      throughput *= s.transmit_factor;
      leave_normal = -facing;
    }
    const float u1 = rng.uniform(), u2 = rng.uniform();
    dir = normalize(Frame::from_normal(leave_normal).to_world(sample_cosine_hemisphere(u1, u2)));
    if (interactions >= kRouletteAfter) {
      const float q = std::min(1.0f, throughput.max_component());
      if (!(q > 0)) return;
      if (q < 1) {
        if (rng.uniform() >= q) return;
        throughput *= 1.0f / q;
      }
    }
    hit = scene_.trace(hit.point + leave_normal * epsilon, dir);
    acc.queries += hit.queries;
    if (hit.end == TraceEnd::kExitFront || hit.end == TraceEnd::kExitBack) {
      const size_t o = size_t(bins_.sphere_bin_of(dir));
      for (size_t c = 0; c < 3; ++c) m[o * 3 + c] += throughput[int(c)];
      return;
    }
    if (hit.end == TraceEnd::kLost) {
      ++acc.lost;
      lost_energy += double(throughput.mean());
      return;
    }
  }
}

void Goniophotometer::trace_point(uint32_t replica, uint64_t k, Accumulator& acc) const {
  if (!(area_ > 0)) return;
  Rng rng(options_.seed, point_stream(replica, k));
  // The point: stratified along the cumulative area (systematic sampling), so
  // every triangle gets its share; inside the triangle uniform, the stratum's
  // offset as one of its two coordinates.
  const double target = (double(k) + rng.uniform_double()) / double(points_) * area_;
  const size_t t = std::min(size_t(std::upper_bound(area_cdf_.begin(), area_cdf_.end(), target) - area_cdf_.begin()),
                            area_cdf_.size() - 1);
  const double before = t == 0 ? 0.0 : area_cdf_[t - 1];
  const double r1 = std::clamp((target - before) / std::max(area_cdf_[t] - before, 1e-300), 0.0, 1.0);
  const double r2 = rng.uniform_double();
  const Mesh& mesh = scene_.sample().mesh;
  const Vec3 a = mesh.positions[mesh.indices[3 * t]], b = mesh.positions[mesh.indices[3 * t + 1]],
             c = mesh.positions[mesh.indices[3 * t + 2]];
  const double sq = std::sqrt(r1);
  const float w_a = float(1 - sq), w_b = float(r2 * sq);
  const Vec3 x = a * w_a + b * w_b + c * (1.0f - w_a - w_b);
  const Vec3 n = normals_[t];
  const Scatter& s = scatter_[t];
  const float epsilon = scene_.epsilon();
  const int sb = sphere_bins_;

  // 1. Escape rays, kGonioRaysPerBin per sphere bin, uniform and independent
  // inside it. A ray toward w that escapes: light from w reaches the point's
  // side sigma (1 where n.w < 0) and, reciprocally, light that side scatters
  // leaves along w. own = |n.w| * solid angle / projsolid(bin) is the ray's
  // weight in both (bounded: a density proportional to |w.z| would make it
  // |n.w| / |w.z|, of infinite variance at the horizon).
  constexpr int R = kGonioRaysPerBin;
  std::vector<float>& dsum = acc.dsum;  // [sigma][sphere bin]: sum of own over escaping rays
  dsum.assign(size_t(2 * sb), 0.0f);
  std::vector<Entry>& entries = acc.entries;
  entries.clear();
  // Entry weight per unit own: the point's area share over the cell's area and R.
  const double w_unit = area_ / double(points_) * double(cells_) / double(R);
  for (int bin = 0; bin < sb; ++bin) {
    const Side h = bin < bin_count_ ? Side::kFront : Side::kBack;
    for (int r = 0; r < R; ++r) {
      // Uniform inside the bin.
      const float u1 = inside_bin(rng.uniform()), u2 = inside_bin(rng.uniform());
      const Vec3 w = bin_direction(bins_.n(), bin % bin_count_, h == Side::kBack, u1, u2);
      const float cos_n = dot(n, w);
      const PeriodicTracer::Visibility hit = scene_.visibility(x + n * (cos_n >= 0 ? epsilon : -epsilon), w);
      acc.queries += hit.queries;
      if (hit.end == TraceEnd::kLost) ++acc.lost;
      if (hit.end != TraceEnd::kExitFront && hit.end != TraceEnd::kExitBack) continue;
      const int sigma = cos_n >= 0 ? 0 : 1;
      const double own = double(std::fabs(cos_n)) * solid_angle_ / proj_[size_t(bin)];
      dsum[size_t(sigma * sb + bin)] += float(own);
      const int cell = cell_of(x, w);
      if (!entries.empty() && entries.back().cell == cell && entries.back().bin == bin &&
          entries.back().sigma == sigma) {
        entries.back().w += w_unit * own;
        entries.back().w_own += w_unit * own * own;
      } else {
        entries.push_back({cell, bin, sigma, w_unit * own, w_unit * own * own});
      }
    }
  }
  if (entries.empty()) return;  // no light reaches the point

  // 2. Walks for the multiply scattered rest: the light that side sigma
  // receives leaves it (or, transmitted, the other side) with a cosine
  // distribution; a first segment that escapes is single scattering, already
  // counted in dsum.
  std::array<bool, 2> lit{}, needed{};
  for (const Entry& e : entries) lit[size_t(e.sigma)] = true;
  const bool transmits = s.p_reflect < 1;
  const bool reflects = s.p_reflect > 0;
  for (size_t sigma = 0; sigma < 2; ++sigma)
    needed[sigma] = !s.black && ((lit[sigma] && reflects) || (lit[1 - sigma] && transmits));
  std::vector<float>& m = acc.m;  // [sigma][sphere bin][channel]
  m.assign(size_t(2 * sb * 3), 0.0f);
  std::array<double, 2> lost_e{}, truncated_e{};   // per sigma, per unit emission
  const int q_walks = options_.walks;
  const int strata = static_cast<int>(std::sqrt(double(q_walks)));
  const float inv_q = 1.0f / float(q_walks);
  for (size_t sigma = 0; sigma < 2; ++sigma) {
    if (!needed[sigma]) continue;
    const Vec3 ns = sigma == 0 ? n : -n;
    const Frame frame = Frame::from_normal(ns);
    float* ms = m.data() + sigma * size_t(sb) * 3;
    for (int q = 0; q < q_walks; ++q) {
      float u1 = rng.uniform(), u2 = rng.uniform();
      if (q < strata * strata) {
        u1 = (float(q % strata) + u1) / float(strata);
        u2 = (float(q / strata) + u2) / float(strata);
        u1 = std::min(u1, 0x1.fffffep-1f);
        u2 = std::min(u2, 0x1.fffffep-1f);
      }
      const Vec3 dir = normalize(frame.to_world(sample_cosine_hemisphere(u1, u2)));
      const PeriodicHit hit = scene_.trace(x + ns * epsilon, dir);
      acc.queries += hit.queries;
      if (hit.end == TraceEnd::kExitFront || hit.end == TraceEnd::kExitBack) continue;
      if (hit.end == TraceEnd::kLost) {
        ++acc.lost;
        lost_e[sigma] += double(inv_q);
        continue;
      }
      walk(dir, hit, 1, Rgb(inv_q), rng, ms, acc, lost_e[sigma], truncated_e[sigma]);
    }
  }

  // 3. The point's response per light side: energy leaving into each exit
  // sphere bin per unit energy landing, over the bin's projected solid angle.
  const Rgb rho = s.rho, tau = s.tau;
  std::vector<float>& response = acc.response;  // [sigma][exit sphere bin][channel]
  response.assign(size_t(2 * sb * 3), 0.0f);
  const double inv_pi_r = double(kInvPi) / double(R);
  for (size_t sigma = 0; sigma < 2; ++sigma) {
    if (!lit[sigma]) continue;
    const size_t other = 1 - sigma;
    for (int o = 0; o < sb; ++o) {
      const double d_same = double(dsum[sigma * size_t(sb) + size_t(o)]) * proj_[size_t(o)] * inv_pi_r;
      const double d_other = double(dsum[other * size_t(sb) + size_t(o)]) * proj_[size_t(o)] * inv_pi_r;
      for (size_t ch = 0; ch < 3; ++ch) {
        const double v = double(rho[int(ch)]) * (d_same + double(m[(sigma * size_t(sb) + size_t(o)) * 3 + ch])) +
                         double(tau[int(ch)]) * (d_other + double(m[(other * size_t(sb) + size_t(o)) * 3 + ch]));
        response[(sigma * size_t(sb) + size_t(o)) * 3 + ch] = float(v / proj_[size_t(o)]);
      }
    }
    // The exits this side reaches at all: a point deep in a weave sees few.
    acc.nonzero[sigma].clear();
    const float* resp = response.data() + sigma * size_t(sb) * 3;
    for (uint32_t j = 0; j < uint32_t(sb) * 3; ++j)
      if (resp[j] != 0) acc.nonzero[sigma].push_back(j);
  }

  // 4. Every entry times the response, into the replica's table. The pair
  // (light from bin i, leaving into bin i) pairs each ray with the other rays
  // of bin i (so no ray is its own light and exit: unbiased).
  const double loo = double(kInvPi) / double(R - 1);
  for (const Entry& e : entries) {
    acc.row_weight[size_t(e.cell) * size_t(sb) + size_t(e.bin)] += to_fixed(e.w);
    if (s.black) continue;  // it lands, and scatters nothing
    const size_t sigma = size_t(e.sigma), other = 1 - sigma;
    const float* resp = response.data() + sigma * size_t(sb) * 3;
    int64_t* row = acc.table.data() + (size_t(e.cell) * size_t(sb) + size_t(e.bin)) * size_t(sb) * 3;
    for (const uint32_t j : acc.nonzero[sigma]) row[j] += to_fixed(e.w * double(resp[j]));
    // The diagonal, replaced.
    const size_t i = size_t(e.bin);
    const double d_same_loo = (e.w * double(dsum[sigma * size_t(sb) + i]) - e.w_own) * proj_[i] * loo;
    const double d_other = e.w * double(dsum[other * size_t(sb) + i]) * proj_[i] * inv_pi_r;
    for (size_t ch = 0; ch < 3; ++ch) {
      row[i * 3 + ch] -= to_fixed(e.w * double(resp[i * 3 + ch]));
      const double v = double(rho[int(ch)]) * (d_same_loo + e.w * double(m[(sigma * size_t(sb) + i) * 3 + ch])) +
                       double(tau[int(ch)]) * (d_other + e.w * double(m[(other * size_t(sb) + i) * 3 + ch]));
      row[i * 3 + ch] += to_fixed(std::max(0.0, v) / proj_[i]);
    }
    // Absorbed energy: the entry's share times what the point's walks lost.
    const size_t light_side = e.bin < bin_count_ ? 0 : 1;
    const double lost = double(rho.mean()) * lost_e[sigma] + double(tau.mean()) * lost_e[other];
    const double truncated = double(rho.mean()) * truncated_e[sigma] + double(tau.mean()) * truncated_e[other];
    acc.absorbed[light_side * 2] += to_fixed(e.w * lost);
    acc.absorbed[light_side * 2 + 1] += to_fixed(e.w * truncated);
  }
}

double Goniophotometer::trace_transparency(uint32_t replica, size_t row, Accumulator& acc) const {
  const int cell = static_cast<int>(row / size_t(sphere_bins_));
  const int sphere_bin = static_cast<int>(row % size_t(sphere_bins_));
  const Side side = sphere_bin < bin_count_ ? Side::kFront : Side::kBack;
  const int in_bin = sphere_bin % bin_count_;
  const int cell_u = cell % axis_cells_, cell_v = cell / axis_cells_;
  const int k_rays = options_.samples;
  Rng rng(options_.seed, row_stream(replica, row));
  // Stratification: the first m*m rays take one stratum each of the cell (in
  // order) and of the bin's square (in a random order, so the two are
  // uncorrelated); any rays beyond m*m are uniform.
  const int m = static_cast<int>(std::sqrt(double(k_rays)));
  const int strata = m * m;
  std::vector<uint32_t> direction_stratum(static_cast<size_t>(strata));
  std::iota(direction_stratum.begin(), direction_stratum.end(), 0u);
  for (int k = strata - 1; k > 0; --k)
    std::swap(direction_stratum[size_t(k)], direction_stratum[rng.uniform_below(uint32_t(k) + 1)]);
  const float epsilon = scene_.epsilon();
  const float z_start = side == Side::kFront ? scene_.z_max() + epsilon : scene_.z_min() - epsilon;
  const double inv_cells = 1.0 / axis_cells_;
  uint64_t untouched = 0;
  for (int k = 0; k < k_rays; ++k) {
    if (k % 1024 == 1023 && interrupted()) return 0;  // the replica is dropped
    double su, sv, du, dv;
    if (k < strata) {
      const int ds = static_cast<int>(direction_stratum[size_t(k)]);
      su = (k % m + rng.uniform_double()) / m;
      sv = (k / m + rng.uniform_double()) / m;
      du = (ds % m + rng.uniform_double()) / m;
      dv = (ds / m + rng.uniform_double()) / m;
    } else {
      su = rng.uniform_double();
      sv = rng.uniform_double();
      du = rng.uniform_double();
      dv = rng.uniform_double();
    }
    const double px = (cell_u + su) * inv_cells, py = (cell_v + sv) * inv_cells;
    // Cosine-weighted inside the bin by rejection (cos theta is the equal-area
    // square's 1 - max(a^2, b^2), so a uniform proposal is kept with
    // probability |z| / its largest value in the bin): the first proposal is
    // the stratified one, any further ones uniform. Each ray's stratum is a
    // random one of the m x m, so its first proposal is uniform over the bin
    // and the accepted direction has exactly the cosine density (inverting
    // the bin's map, sample_bin_cosine, costs as much as the ray).
    const bool back = side == Side::kBack;
    const int n = bins_.n();
    Vec3 toward_light = bin_direction(n, in_bin, back, inside_bin(float(du)), inside_bin(float(dv)));
    while (rng.uniform() * z_max_[size_t(in_bin)] > std::fabs(toward_light.z)) {
      const float u1 = inside_bin(rng.uniform()), u2 = inside_bin(rng.uniform());
      toward_light = bin_direction(n, in_bin, back, u1, u2);
    }
    LOOM_CHECK(toward_light.z != 0.0f);
    const double run = double(z_start) / double(toward_light.z);
    const Vec3 origin(static_cast<float>(wrap01(px + double(toward_light.x) * run)),
                      static_cast<float>(wrap01(py + double(toward_light.y) * run)), z_start);
    const PeriodicTracer::Visibility hit = scene_.visibility(origin, -toward_light);
    acc.queries += hit.queries;
    if (hit.end == TraceEnd::kExitFront || hit.end == TraceEnd::kExitBack) ++untouched;
    if (hit.end == TraceEnd::kLost) ++acc.lost;
  }
  return double(untouched) / double(k_rays);
}

// Step 3: level `level` from level + 1, each parent the mean of its four children.
void average_children(const std::vector<float>& child, std::vector<float>& parent, int parent_cells,
                      size_t per_cell) {
  const int child_cells = 2 * parent_cells;
  for (int v = 0; v < parent_cells; ++v) {
    for (int u = 0; u < parent_cells; ++u) {
      float* out = parent.data() + (size_t(v) * size_t(parent_cells) + size_t(u)) * per_cell;
      const float* c00 = child.data() + (size_t(2 * v) * size_t(child_cells) + size_t(2 * u)) * per_cell;
      const float* c10 = c00 + per_cell;
      const float* c01 = c00 + size_t(child_cells) * per_cell;
      const float* c11 = c01 + per_cell;
      for (size_t e = 0; e < per_cell; ++e)
        out[e] = static_cast<float>(
            (double(c00[e]) + double(c10[e]) + double(c01[e]) + double(c11[e])) * 0.25);
    }
  }
}

// Restores the caller's floating-point mode (flush-to-zero for Embree is set per task).
class ScopedFlushDenormals {
 public:
  ScopedFlushDenormals() : saved_(_mm_getcsr()) { enable_flush_denormals(); }
  ~ScopedFlushDenormals() { _mm_setcsr(saved_); }
  ScopedFlushDenormals(const ScopedFlushDenormals&) = delete;
  ScopedFlushDenormals& operator=(const ScopedFlushDenormals&) = delete;

 private:
  unsigned saved_;
};

}  // namespace

Status check_options(const GonioOptions& options) {
  constexpr std::string_view kPhase = "goniophotometer";
  LOOM_RETURN_IF_ERROR(
      check_range(kPhase, "--bins", "bins_per_axis", options.bins_per_axis, kMinBinsPerAxis, kGonioMaxBinsPerAxis));
  LOOM_RETURN_IF_ERROR(check_range(kPhase, "--levels", "levels", options.levels, 1, kGonioMaxLevels));
  LOOM_RETURN_IF_ERROR(check_range(kPhase, "--samples", "samples", options.samples, 1, kGonioMaxSamples));
  LOOM_RETURN_IF_ERROR(check_range(kPhase, "--walks", "walks", options.walks, 1, kGonioMaxWalks));
  LOOM_RETURN_IF_ERROR(check_range(kPhase, "--bounces", "bounces", options.bounces, 1, kGonioMaxBounces));
  LOOM_RETURN_IF_ERROR(
      check_range(kPhase, "--min-replicas", "min_replicas", options.min_replicas, 2, kGonioMaxReplicas));
  LOOM_RETURN_IF_ERROR(check_range(kPhase, "--max-replicas", "max_replicas", options.max_replicas,
                                   options.min_replicas, kGonioMaxReplicas));
  if (!(options.target_error >= 0 && options.target_error <= 1))
    return error("goniophotometer: --target-error (target_error) must be in [0, 1], got {}", options.target_error);
  if (!(options.max_seconds >= 0 && options.max_seconds <= kGonioMaxSeconds))
    return error("goniophotometer: --max-time (max_seconds) must be in [0, {}] seconds, got {}", kGonioMaxSeconds,
                 options.max_seconds);
  return Status::ok();
}

uint64_t bsdf_memory_bytes(const GonioOptions& options, int threads) {
  GonioOptions o = options;
  o.levels = std::clamp(o.levels, 1, kGonioMaxLevels);
  o.bins_per_axis = std::clamp(o.bins_per_axis, kMinBinsPerAxis, kGonioMaxBinsPerAxis);
  const uint64_t sphere_bins = 2 * uint64_t(o.bins_per_axis) * uint64_t(o.bins_per_axis);
  const uint64_t finest = uint64_t(1) << (2 * (o.levels - 1));
  const uint64_t entries = finest * sphere_bins * sphere_bins * 3;
  const uint64_t workers = uint64_t(threads > 0 ? threads : std::max(1u, std::thread::hardware_concurrency()));
  // Sums (3 doubles), one replica summed over the threads (int64), one int64 accumulator per worker.
  return table_floats(o) * sizeof(float) + entries * (4 + workers) * 8 + finest * sphere_bins * 8 * 8;
}

GonioWork GonioWork::empty_for(const GonioOptions& options) {
  GonioWork work;
  work.cells = uint64_t(1) << (2 * (std::max(options.levels, 1) - 1));
  work.bins = options.bins_per_axis * options.bins_per_axis;
  const size_t sb = 2 * size_t(work.bins);
  for (std::vector<double>* v : {&work.sum, &work.sum_sq, &work.sum_nw}) v->assign(work.cells * sb * sb * 3, 0.0);
  for (std::vector<double>* v :
       {&work.weight_sum, &work.weight_sum_sq, &work.transparency_sum, &work.transparency_sum_sq})
    v->assign(work.cells * sb, 0.0);
  for (std::vector<double>* v : {&work.albedo_sum, &work.albedo_sum_sq, &work.albedo_sum_aw})
    v->assign(work.cells * sb * 2 * 3, 0.0);
  return work;
}

namespace {

// An entry's estimate and standard error from the replicas' sums (docs/design.md
// §5.3): N (1 - T) / W, the raw estimate normalized by the row's landing
// weight W to the landing energy 1 - T, pooled over the replicas (a ratio of
// means: its bias is O(1/(G n)), far below the error), with the delta
// method's standard error. N and W come from the same points (their
// covariance counts), T from other rays (independent).
struct Estimate {
  double value = 0, se = 0;
};
Estimate normalized(double n1, double n2, double nw, double w1, double w2, double t1, double t2, int g) {
  if (g < 1 || !(w1 > 0)) return {};
  const double gd = g;
  const double n = n1 / gd, w = w1 / gd, t = t1 / gd;
  const double land = std::max(0.0, 1 - t), r = n / w;
  Estimate e;
  e.value = r * land;
  if (g < 2) return e;
  const double dof = gd * (gd - 1);
  const double var_n = std::max(0.0, n2 - n1 * n1 / gd) / dof;
  const double var_w = std::max(0.0, w2 - w1 * w1 / gd) / dof;
  const double cov = (nw - n1 * w1 / gd) / dof;
  const double var_t = std::max(0.0, t2 - t1 * t1 / gd) / dof;
  const double var = (land / w) * (land / w) * (var_n + r * r * var_w - 2 * r * cov) + r * r * var_t;
  e.se = std::sqrt(std::max(0.0, var));
  return e;
}
Estimate entry_estimate(const GonioWork& w, size_t e, size_t row) {
  return normalized(w.sum[e], w.sum_sq[e], w.sum_nw[e], w.weight_sum[row], w.weight_sum_sq[row],
                    w.transparency_sum[row], w.transparency_sum_sq[row], int(w.replicas_done));
}
Estimate albedo_estimate(const GonioWork& w, size_t a, size_t row) {
  return normalized(w.albedo_sum[a], w.albedo_sum_sq[a], w.albedo_sum_aw[a], w.weight_sum[row],
                    w.weight_sum_sq[row], w.transparency_sum[row], w.transparency_sum_sq[row],
                    int(w.replicas_done));
}

// The per-entry errors of the work's replicas, per table (docs/design.md §5);
// fills the standard errors when `tables` keeps them.
struct ErrorReport {
  std::array<TableErrors, 6> tables;  // brdf_front, btdf_front, brdf_back, btdf_back, transparency_front, _back
  // Per table, the mean energy it carries: the mean directional albedo of a
  // BRDF or BTDF table, the mean transparency (over cells, bins and channels).
  std::array<double, 6> energy{};
  std::array<TableErrors, 4> albedo;  // albedo_front, transmitted_albedo_front, albedo_back, transmitted_albedo_back
};
constexpr const char* kTableName[6] = {"brdf_front",   "btdf_front",         "brdf_back",
                                       "btdf_back",    "transparency_front", "transparency_back"};
constexpr const char* kAlbedoName[4] = {"albedo_front", "transmitted_albedo_front", "albedo_back",
                                        "transmitted_albedo_back"};

ErrorReport error_report(const GonioWork& w, const HemisphereBins& bins, BsdfTables* keep) {
  ErrorReport report;
  std::vector<Estimate> estimates;
  const int g = int(w.replicas_done);
  const size_t b = size_t(w.bins), sb = 2 * b;
  const double gd = g;
  for (size_t cell = 0; cell < w.cells; ++cell) {
    for (size_t in_side = 0; in_side < 2; ++in_side) {
      for (size_t i = 0; i < b; ++i) {
        const size_t in = in_side * b + i;
        for (size_t out_side = 0; out_side < 2; ++out_side) {
          // Table index: brdf when exiting on the incident side.
          const size_t table = in_side * 2 + (out_side == in_side ? 0 : 1);
          TableErrors& errors = report.tables[table];
          const size_t row = cell * sb + in;
          std::array<double, 3> row_mean{};
          estimates.resize(b * 3);
          for (size_t o = 0; o < b; ++o)
            for (size_t c = 0; c < 3; ++c) {
              estimates[o * 3 + c] = entry_estimate(w, (row * sb + out_side * b + o) * 3 + c, row);
              row_mean[c] += estimates[o * 3 + c].value / double(b);
            }
          for (size_t o = 0; o < b; ++o) {
            for (size_t c = 0; c < 3; ++c) {
              const auto [value, se] = estimates[o * 3 + c];
              report.energy[table] += value * bins.proj_solid_angle(int(o));
              errors.add_abs(se);
              if (value > 0 && value >= 0.1 * row_mean[c]) errors.rel.push_back(se / value);
              if (keep) {
                const size_t k = ((cell * b + i) * b + o) * 3 + c;
                (table % 2 == 0 ? keep->brdf_se : keep->btdf_se)[in_side][k] = float(se);
              }
            }
          }
        }
      }
    }
    for (size_t in_side = 0; in_side < 2; ++in_side) {
      TableErrors& errors = report.tables[4 + in_side];
      double mean = 0;
      for (size_t i = 0; i < b; ++i) mean += w.transparency_sum[cell * sb + in_side * b + i] / gd / double(b);
      for (size_t i = 0; i < b; ++i) {
        const size_t e = cell * sb + in_side * b + i;
        const double value = w.transparency_sum[e] / gd;
        report.energy[4 + in_side] += 3 * value;
        const double se = replica_se(w.transparency_sum[e], w.transparency_sum_sq[e], g);
        errors.add_abs(se);
        if (value > 0 && value >= 0.1 * mean) errors.rel.push_back(se / value);
        if (keep) keep->transparency_se[in_side][cell * b + i] = float(se);
      }
    }
  }
  for (double& e : report.energy) e /= double(w.cells * b * 3);
  return report;
}

// A table carrying less than this share of its incident side's energy (BRDF
// + BTDF + transparency) is reported but not waited for (docs/design.md §5.3):
// the wicker's BTDF, light that leaves through the holes after bouncing, is 8%.
constexpr double kMinEnergyShare = 0.1;

// Whether table t takes part in the target.
bool counts_for_target(const ErrorReport& report, size_t t) {
  const size_t side = t < 4 ? t / 2 : t - 4;
  const double total = report.energy[side * 2] + report.energy[side * 2 + 1] + report.energy[4 + side];
  return !report.tables[t].rel.empty() && report.energy[t] >= kMinEnergyShare * total;
}

// True when every table that counts meets the target (median and 95th percentile).
bool meets_target(ErrorReport& report, double target) {
  if (!(target > 0)) return false;
  for (size_t t = 0; t < report.tables.size(); ++t) {
    if (!counts_for_target(report, t)) continue;
    TableErrors& errors = report.tables[t];
    if (errors.quantile(0.5) > target || errors.quantile(0.95) > 3 * target) return false;
  }
  return true;
}

}  // namespace

Result<BsdfTables> bake_bsdf(const PeriodicScene& scene, const GonioOptions& options) {
  const Timer timer;
  // Step 1.
  LOOM_RETURN_IF_ERROR(check_options(options));
  LOOM_RETURN_IF_ERROR(check_table_size(options));
  auto scatter = scatter_per_triangle(scene.sample().mesh);
  if (!scatter) return scatter.status();
  GonioWork local_work;
  GonioWork* work = options.work;
  if (work == nullptr) {
    local_work = GonioWork::empty_for(options);
    work = &local_work;
  } else {
    const GonioWork expected = GonioWork::empty_for(options);
    const bool fits = work->cells == expected.cells && work->bins == expected.bins &&
                      work->sum.size() == expected.sum.size() && work->sum_sq.size() == expected.sum_sq.size() &&
                      work->transparency_sum.size() == expected.transparency_sum.size() &&
                      work->transparency_sum_sq.size() == expected.transparency_sum_sq.size() &&
                      work->albedo_sum.size() == expected.albedo_sum.size() &&
                      work->albedo_sum_sq.size() == expected.albedo_sum_sq.size() &&
                      work->albedo_sum_aw.size() == expected.albedo_sum_aw.size() &&
                      work->sum_nw.size() == expected.sum_nw.size() &&
                      work->weight_sum.size() == expected.weight_sum.size() &&
                      work->weight_sum_sq.size() == expected.weight_sum_sq.size() &&
                      work->tallies.size() == size_t(work->replicas_done) * kGonioTallyWords;
    if (!fits) return error("goniophotometer: the work in progress was sized for other levels or bins");
  }

  // Step 2: replicas, each on all threads, until the errors meet the target.
  const Goniophotometer gonio(scene, options, std::move(*scatter));
  const HemisphereBins bins(options.bins_per_axis);
  const size_t table_size = gonio.table_size(), rows = gonio.rows();
  const size_t b_all = size_t(bins.count()), sb_all = 2 * b_all;
  std::vector<double> transparency(rows);
  std::vector<int64_t> total(table_size), row_weight(rows);  // one replica, summed over the threads
  tbb::enumerable_thread_specific<Accumulator> accumulators([&] {
    Accumulator a;
    a.table.assign(table_size, 0);
    a.row_weight.assign(rows, 0);
    return a;
  });
  bool target_met = false, stopped_by_time = false;
  if (options.progress) options.progress->advance(work->replicas_done);
  if (work->replicas_done >= uint32_t(options.min_replicas)) {
    ErrorReport report = error_report(*work, bins, nullptr);
    target_met = meets_target(report, options.target_error);
  }
  while (!target_met && work->replicas_done < uint32_t(options.max_replicas)) {
    if (options.max_seconds > 0 && work->replicas_done >= 2 && timer.seconds() >= options.max_seconds) {
      stopped_by_time = true;
      break;
    }
    const uint32_t g = work->replicas_done;
    for (Accumulator& a : accumulators) {
      std::fill(a.table.begin(), a.table.end(), 0);
      std::fill(a.row_weight.begin(), a.row_weight.end(), 0);
      a.absorbed = {};
      a.queries = a.lost = a.truncated = 0;
    }
    std::atomic<bool> stop{false};
    // Units [0, count) on all threads, each with its thread's accumulator;
    // every kPointsPerInterruptPoll units a stop request ends the loop.
    const auto for_each_unit = [&](uint64_t count, uint64_t grain, const auto& unit) {
      tbb::parallel_for(tbb::blocked_range<uint64_t>(0, count, grain), [&](const tbb::blocked_range<uint64_t>& r) {
        const ScopedFlushDenormals flush;
        Accumulator& acc = accumulators.local();
        for (uint64_t k = r.begin(); k != r.end(); ++k) {
          if (k % kPointsPerInterruptPoll == 0 && (stop.load(std::memory_order_relaxed) || interrupted())) {
            stop = true;
            return;
          }
          unit(k, acc);
        }
      });
    };
    for_each_unit(gonio.points(), 4, [&](uint64_t k, Accumulator& acc) { gonio.trace_point(g, k, acc); });
    for_each_unit(rows, 8, [&](uint64_t row, Accumulator& acc) {
      transparency[size_t(row)] = gonio.trace_transparency(g, size_t(row), acc);
    });
    if (stop || interrupted()) return interrupted_status();

    // Fold the replica into the sums, in a fixed order.
    ReplicaTally tally;
    std::array<int64_t, 4> absorbed{};
    std::fill(total.begin(), total.end(), 0);
    std::fill(row_weight.begin(), row_weight.end(), 0);
    for (const Accumulator& a : accumulators) {
      for (size_t e = 0; e < table_size; ++e) total[e] += a.table[e];
      for (size_t r = 0; r < rows; ++r) row_weight[r] += a.row_weight[r];
      for (size_t j = 0; j < 4; ++j) absorbed[j] += a.absorbed[j];
      tally.queries += a.queries;
      tally.lost += a.lost;
      tally.truncated += a.truncated;
    }
    tbb::parallel_for(tbb::blocked_range<size_t>(0, table_size, 1 << 14), [&](const tbb::blocked_range<size_t>& r) {
      for (size_t e = r.begin(); e != r.end(); ++e) {
        const double v = double(total[e]) * kInvFixedScale;
        const double w = double(row_weight[e / (sb_all * 3)]) * kInvFixedScale;
        work->sum[e] += v;
        work->sum_sq[e] += v * v;
        work->sum_nw[e] += v * w;
      }
    });
    for (size_t row = 0; row < rows; ++row) {
      const double w = double(row_weight[row]) * kInvFixedScale;
      // The replica's directional albedo of the row, reflected (kind 0) and transmitted.
      const size_t in_side = (row % sb_all) / b_all;
      for (size_t kind = 0; kind < 2; ++kind) {
        const size_t out_side = kind == 0 ? in_side : 1 - in_side;
        for (size_t c = 0; c < 3; ++c) {
          double albedo = 0;
          for (size_t o = 0; o < b_all; ++o)
            albedo += double(total[(row * sb_all + out_side * b_all + o) * 3 + c]) * kInvFixedScale *
                      bins.proj_solid_angle(int(o));
          work->albedo_sum[(row * 2 + kind) * 3 + c] += albedo;
          work->albedo_sum_sq[(row * 2 + kind) * 3 + c] += albedo * albedo;
          work->albedo_sum_aw[(row * 2 + kind) * 3 + c] += albedo * w;
        }
      }
      work->weight_sum[row] += w;
      work->weight_sum_sq[row] += w * w;
      work->transparency_sum[row] += transparency[row];
      work->transparency_sum_sq[row] += transparency[row] * transparency[row];
    }
    tally.points = gonio.points();
    const double rows_per_side = double(rows) / 2;
    for (size_t side = 0; side < 2; ++side) {
      tally.lost_energy[side] = double(absorbed[side * 2]) * kInvFixedScale / rows_per_side;
      tally.truncated_energy[side] = double(absorbed[side * 2 + 1]) * kInvFixedScale / rows_per_side;
    }
    const size_t at = work->tallies.size();
    work->tallies.resize(at + kGonioTallyWords);
    std::memcpy(work->tallies.data() + at, &tally, sizeof(tally));
    work->replicas_done = g + 1;
    if (options.progress) options.progress->advance();
    if (work->after_item) work->after_item();
    if (work->replicas_done >= uint32_t(options.min_replicas)) {
      ErrorReport report = error_report(*work, bins, nullptr);
      target_met = meets_target(report, options.target_error);
    }
  }
  if (interrupted()) return interrupted_status();

  // Step 3: the finest level from the replicas' sums (normalized rows); parents the mean of their children.
  BsdfTables tables;
  tables.levels = options.levels;
  tables.bins_per_axis = options.bins_per_axis;
  const size_t b = size_t(options.bins_per_axis) * size_t(options.bins_per_axis), sb = 2 * b;
  const size_t finest_cells = size_t(work->cells);
  const double gd = double(std::max<uint32_t>(work->replicas_done, 1));
  for (size_t s = 0; s < 2; ++s) {
    tables.brdf[s].resize(size_t(options.levels));
    tables.btdf[s].resize(size_t(options.levels));
    tables.transparency[s].resize(size_t(options.levels));
    for (int level = 0; level < options.levels; ++level) {
      const size_t cells = size_t(1) << (2 * level);
      tables.brdf[s][size_t(level)].assign(cells * b * b * 3, 0.0f);
      tables.btdf[s][size_t(level)].assign(cells * b * b * 3, 0.0f);
      tables.transparency[s][size_t(level)].assign(cells * b, 0.0f);
    }
    std::vector<float>& brdf = tables.brdf[s][size_t(options.levels - 1)];
    std::vector<float>& btdf = tables.btdf[s][size_t(options.levels - 1)];
    std::vector<float>& trans = tables.transparency[s][size_t(options.levels - 1)];
    for (size_t cell = 0; cell < finest_cells; ++cell) {
      for (size_t i = 0; i < b; ++i) {
        const size_t in = s * b + i;
        for (size_t o = 0; o < b; ++o) {
          for (size_t c = 0; c < 3; ++c) {
            const size_t k = ((cell * b + i) * b + o) * 3 + c;
            const size_t row = cell * sb + in;
            brdf[k] = float(entry_estimate(*work, (row * sb + s * b + o) * 3 + c, row).value);
            btdf[k] = float(entry_estimate(*work, (row * sb + (1 - s) * b + o) * 3 + c, row).value);
          }
        }
        trans[cell * b + i] = float(work->transparency_sum[cell * sb + in] / gd);
      }
    }
    for (int level = options.levels - 2; level >= 0; --level) {
      const int cells = 1 << level;
      const size_t l = size_t(level);
      average_children(tables.brdf[s][l + 1], tables.brdf[s][l], cells, b * b * 3);
      average_children(tables.btdf[s][l + 1], tables.btdf[s][l], cells, b * b * 3);
      average_children(tables.transparency[s][l + 1], tables.transparency[s][l], cells, b);
    }
    if (options.keep_standard_errors) {
      tables.brdf_se[s].assign(finest_cells * b * b * 3, 0.0f);
      tables.btdf_se[s].assign(finest_cells * b * b * 3, 0.0f);
      tables.transparency_se[s].assign(finest_cells * b, 0.0f);
      tables.albedo_se[s].assign(finest_cells * b * 3, 0.0f);
      tables.transmitted_albedo_se[s].assign(finest_cells * b * 3, 0.0f);
    }
  }

  // Step 4: errors and tallies, in replica order.
  ErrorReport report = error_report(*work, bins, options.keep_standard_errors ? &tables : nullptr);
  nlohmann::json summary = nlohmann::json::object();
  for (size_t t = 0; t < 6; ++t) {
    const bool counts = counts_for_target(report, t);
    summary[kTableName[t]] = report.tables[t].json();
    summary[kTableName[t]]["energy"] = report.energy[t];
    summary[kTableName[t]]["counts_for_target"] = counts;
  }
  // The directional albedo sum_o table(i,o) projsolid(o), from each replica's own.
  for (size_t in_side = 0; in_side < 2; ++in_side) {
    for (size_t kind = 0; kind < 2; ++kind) {
      TableErrors& errors = report.albedo[in_side * 2 + kind];
      for (size_t cell = 0; cell < finest_cells; ++cell) {
        for (size_t i = 0; i < b; ++i) {
          for (size_t c = 0; c < 3; ++c) {
            const size_t e = ((cell * sb + in_side * b + i) * 2 + kind) * 3 + c;
            const auto [value, se] = albedo_estimate(*work, e, cell * sb + in_side * b + i);
            errors.add_abs(se);
            if (value > 0) errors.rel.push_back(se / value);
            if (options.keep_standard_errors)
              (kind == 0 ? tables.albedo_se : tables.transmitted_albedo_se)[in_side][(cell * b + i) * 3 + c] =
                  float(se);
          }
        }
      }
      summary[kAlbedoName[in_side * 2 + kind]] = errors.json();
    }
  }
  for (uint32_t g = 0; g < work->replicas_done; ++g) {
    ReplicaTally t;
    std::memcpy(static_cast<void*>(&t), work->tallies.data() + size_t(g) * kGonioTallyWords, sizeof(t));
    tables.rays += t.queries;
    tables.paths += t.points;
    tables.lost_paths += t.lost;
    tables.truncated_paths += t.truncated;
    for (size_t s = 0; s < 2; ++s) {
      tables.lost_fraction[s] += t.lost_energy[s] / gd;
      tables.truncated_fraction[s] += t.truncated_energy[s] / gd;
    }
  }
  tables.replicas = int(work->replicas_done);
  tables.target_met = target_met;
  tables.stopped_by_time = stopped_by_time;
  static constexpr const char* kSideName[2] = {"front", "back"};
  for (size_t s = 0; s < 2; ++s) {
    summary[std::string("lost_energy_fraction_") + kSideName[s]] = tables.lost_fraction[s];
    summary[std::string("truncated_energy_fraction_") + kSideName[s]] = tables.truncated_fraction[s];
  }
  summary["level"] = options.levels - 1;
  summary["samples"] = options.samples;
  summary["walks"] = options.walks;
  summary["replicas"] = tables.replicas;
  summary["points"] = tables.paths;
  summary["target_error"] = options.target_error;
  summary["target_met"] = target_met;
  summary["stopped_by_time"] = stopped_by_time;
  summary["lost_paths"] = tables.lost_paths;
  summary["truncated_paths"] = tables.truncated_paths;
  summary["estimate"] =
      "standard errors of the finest level from the spread of independent replicas; median_rel and p95_rel over the "
      "entries at least a tenth of their row's mean";
  tables.error_summary = std::move(summary);
  tables.seconds = timer.seconds();
  return tables;
}

}  // namespace loom::bake
