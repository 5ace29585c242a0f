// Hierarchical radiosity where methods fail (docs/design.md §6, "where methods fail"):
// T-junctions and light leaks, tiny and sliver patches, an emitter touching its
// receiver, a grazing emitter, an eps so large that nothing refines, and the
// stability of the sweeps. Every solution must stay finite, non-negative and
// within a bound that physics gives, and must not grow between iterations.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "formats/scene.h"
#include "renderer/radiosity/radiosity.h"
#include "renderer/radiosity/form_factor.h"
#include "tests/unit/renderer/test_scenes.h"

namespace loom::render {
namespace {

using test::parse_or_die;

using test::facing;
using test::mat;
using test::QuadSpec;
using test::vec_json;

// A scene of plain quads; `materials` is the JSON object's body.
std::string scene_text(const std::string& materials, const std::vector<QuadSpec>& quads) {
  std::string objects;
  for (const QuadSpec& q : quads) {
    if (!objects.empty()) objects += ",\n";
    objects += fmt::format(R"(  {{"type": "quad", {}, "vertices": [{}, {}, {}, {}]}})", q.what,
                           vec_json(q.v[0]), vec_json(q.v[1]), vec_json(q.v[2]), vec_json(q.v[3]));
  }
  return fmt::format(R"({{
  "camera": {{"eye": [0.5, 0.5, 0.5], "look_at": [0.5, 0.5, 1], "width": 8, "height": 8}},
  "materials": {{{}}},
  "objects": [
{}
  ]}})",
                     materials, objects);
}

using test::solve_or_die;

RadiosityOptions robust_options(double eps) {
  RadiosityOptions o;
  o.eps = eps;
  o.max_depth = 6;
  o.visibility_rays = 8;
  o.tolerance = 1e-5;
  o.iterations = 200;
  return o;
}

Vec3 centroid(const RadiosityLeaf& leaf) {
  return (leaf.corners[0] + leaf.corners[1] + leaf.corners[2] + leaf.corners[3]) * 0.25f;
}

using test::count_bad_leaves;

// ---------------------------------------------------------------------------
// a) T-junction: a 2 x 1 x 1 box split by a divider at x = 1 into a lit and a
// dark compartment. Floor, ceiling, front and back are single quads running
// under / over / past the divider; the divider itself is two quads split along
// z = 0.5, a line that ends on the floor's interior (a T-junction). The light
// hangs in the left (x < 1) compartment only, and the divider closes it off, so
// no path of light reaches any surface of the right one.

constexpr float kTLightLe = 10.0f;

std::vector<QuadSpec> t_junction_box() {
  const Vec3 in{1.0f, 0.5f, 0.5f};  // inside (on the divider's plane, but any side of the box faces it)
  std::vector<QuadSpec> q;
  q.push_back(facing(mat("wall"), {0, 0, 0}, {2, 0, 0}, {2, 0, 1}, {0, 0, 1}, in));  // floor, under both
  q.push_back(facing(mat("wall"), {0, 1, 0}, {2, 1, 0}, {2, 1, 1}, {0, 1, 1}, in));  // ceiling
  q.push_back(facing(mat("wall"), {0, 0, 0}, {2, 0, 0}, {2, 1, 0}, {0, 1, 0}, in));  // front z = 0
  q.push_back(facing(mat("wall"), {0, 0, 1}, {2, 0, 1}, {2, 1, 1}, {0, 1, 1}, in));  // back z = 1
  q.push_back(facing(mat("wall"), {0, 0, 0}, {0, 1, 0}, {0, 1, 1}, {0, 0, 1}, in));  // left x = 0
  q.push_back(facing(mat("wall"), {2, 0, 0}, {2, 1, 0}, {2, 1, 1}, {2, 0, 1}, in));  // right x = 2
  // The divider, two quads meeting at z = 0.5, front toward the lit side.
  q.push_back(facing(mat("wall"), {1, 0, 0}, {1, 1, 0}, {1, 1, 0.5f}, {1, 0, 0.5f}, {0, 0.5f, 0.25f}));
  q.push_back(facing(mat("wall"), {1, 0, 0.5f}, {1, 1, 0.5f}, {1, 1, 1}, {1, 0, 1}, {0, 0.5f, 0.75f}));
  // The light, 0.4 x 0.4 just under the ceiling of the left compartment, facing down.
  q.push_back(facing(mat("lamp"), {0.3f, 0.98f, 0.3f}, {0.7f, 0.98f, 0.3f}, {0.7f, 0.98f, 0.7f}, {0.3f, 0.98f, 0.7f},
                     {0.5f, 0, 0.5f}));
  return q;
}

std::string t_junction_scene() {
  return scene_text(fmt::format(R"("wall": {{"albedo": [0.7, 0.7, 0.7]}}, "lamp": {{"albedo": [0, 0, 0], "emission": [{0}, {0}, {0}]}})",
                                kTLightLe),
                    t_junction_box());
}

// Irradiance arriving on the dark compartment's side of a leaf (both sides for
// leaves inside x > 1, the +x side for divider leaves), and whether the leaf is dark.
struct DarkSide {
  bool dark = false;
  double irradiance = 0;
};

DarkSide dark_side(const RadiositySolution& sol, const RadiosityLeaf& leaf) {
  const Vec3 c = centroid(leaf);
  if (c.x > 1.0f + 1e-5f)
    return {true, double(std::max(leaf.irradiance_front.max_component(), leaf.irradiance_back.max_component()))};
  if (std::fabs(c.x - 1.0f) <= 1e-5f) {
    const bool front_dark = sol.nodes()[leaf.root].normal.x > 0;
    return {true, double((front_dark ? leaf.irradiance_front : leaf.irradiance_back).max_component())};
  }
  return {};
}

// Proves no light leaks past the T-junction: every leaf of the dark compartment
// gets exactly 0 (no path exists, and every link into it has all its shadow rays
// blocked or a straddling end), while the lit side gets > 0. Exact zero is the bound:
// any leak, however small, is a visibility error, not a discretization one.
TEST(RadiosityRobustness, NoLightLeaksPastATJunction) {
  const Scene scene = parse_or_die(t_junction_scene());
  const RadiositySolution sol = solve_or_die(scene, robust_options(1e-4));
  // The floor, ceiling, front and back are cut where the divider meets them
  // (renderer/radiosity/contacts.h), the ceiling's lit part again around the
  // outline of the lamp 0.02 under it: 9 quads, 17 initial patches.
  ASSERT_EQ(sol.patch_count(), 17u);
  EXPECT_EQ(count_bad_leaves(sol), 0);
  double worst_dark = 0, dark_power = 0, lit_min = 1e30;
  size_t dark = 0, leaking = 0;
  for (const RadiosityLeaf& leaf : sol.leaves()) {
    const DarkSide d = dark_side(sol, leaf);
    if (d.dark) {
      ++dark;
      if (d.irradiance > 0) ++leaking;
      worst_dark = std::max(worst_dark, d.irradiance);
      dark_power += d.irradiance * double(leaf.area);
    } else if (sol.nodes()[leaf.root].emitted_exitance.is_black() && centroid(leaf).x < 1.0f - 1e-5f) {
      // Inner sides of the lit compartment's walls all see the light or lit walls.
      lit_min = std::min(lit_min, double(std::max(leaf.irradiance_front.max_component(),
                                                   leaf.irradiance_back.max_component())));
    }
  }
  const double emitted = kPiD * double(kTLightLe) * 0.16;
  std::printf("T-junction: %zu leaves (%zu dark, %zu of them lit), worst dark irradiance %.4g W/m^2 "
              "(pi Le = %.4g), dark power %.4g W of %.4g emitted, lit minimum %.4g, %d sweeps\n",
              sol.leaves().size(), dark, leaking, worst_dark, kPiD * double(kTLightLe), dark_power, emitted, lit_min,
              sol.iterations);
  EXPECT_GT(dark, 0u);
  EXPECT_GT(lit_min, 0.0);
  EXPECT_EQ(worst_dark, 0.0) << leaking << " of " << dark << " dark leaves receive light through the divider";
}

// ---------------------------------------------------------------------------
// b) Tiny and sliver patches in a closed unit box lit by one ceiling light:
// a 1e-4 x 1e-4 square floating 1e-4 over the floor, a 1 x 1e-4 sliver standing
// on the floor, a sliver 1e-4 under the light, and a sliver spanning the box.

constexpr float kSmallLe = 5.0f, kSmallMaxAlbedo = 0.8f;

std::string small_patches_scene() {
  const Vec3 in{0.5f, 0.5f, 0.5f};
  const Vec3 up{0.5f, 1.0f, 0.5f};
  std::vector<QuadSpec> q;
  q.push_back(facing(mat("wall"), {0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1}, in));
  q.push_back(facing(mat("wall"), {0, 1, 0}, {1, 1, 0}, {1, 1, 1}, {0, 1, 1}, in));
  q.push_back(facing(mat("wall"), {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, in));
  q.push_back(facing(mat("wall"), {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}, in));
  q.push_back(facing(mat("wall"), {0, 0, 0}, {0, 1, 0}, {0, 1, 1}, {0, 0, 1}, in));
  q.push_back(facing(mat("wall"), {1, 0, 0}, {1, 1, 0}, {1, 1, 1}, {1, 0, 1}, in));
  q.push_back(facing(mat("lamp"), {0.3f, 0.99f, 0.3f}, {0.7f, 0.99f, 0.3f}, {0.7f, 0.99f, 0.7f}, {0.3f, 0.99f, 0.7f},
                     {0.5f, 0, 0.5f}));
  const float s = 1e-4f;
  // Tiny square (1e-4 of the box) floating 1e-4 over the floor, facing up.
  q.push_back(facing(mat("white"), {0.5f, s, 0.5f}, {0.5f + s, s, 0.5f}, {0.5f + s, s, 0.5f + s}, {0.5f, s, 0.5f + s}, up));
  // Tiny square right under the light (1e-4 below it), facing the light.
  q.push_back(facing(mat("white"), {0.5f, 0.99f - s, 0.5f}, {0.5f + s, 0.99f - s, 0.5f}, {0.5f + s, 0.99f - s, 0.5f + s},
                     {0.5f, 0.99f - s, 0.5f + s}, up));
  // Sliver 1 x 1e-4 standing on the floor along x at z = 0.25 (aspect 1e-4).
  q.push_back(facing(mat("white"), {0, 0, 0.25f}, {1, 0, 0.25f}, {1, s, 0.25f}, {0, s, 0.25f}, {0.5f, 0.5f, 0}));
  // Sliver 1 x 1e-4 lying flat 1e-4 over the floor along z at x = 0.75.
  q.push_back(facing(mat("white"), {0.75f, s, 0}, {0.75f + s, s, 0}, {0.75f + s, s, 1}, {0.75f, s, 1}, up));
  // Sliver hanging 1e-4 under the light's edge, vertical.
  q.push_back(facing(mat("white"), {0.3f, 0.99f - s, 0.3f}, {0.7f, 0.99f - s, 0.3f}, {0.7f, 0.99f - 2 * s, 0.3f},
                     {0.3f, 0.99f - 2 * s, 0.3f}, {0.5f, 0.5f, 0.5f}));
  return scene_text(fmt::format(R"("wall": {{"albedo": [0.5, 0.5, 0.5]}}, "white": {{"albedo": [{0}, {0}, {0}]}},
                                   "lamp": {{"albedo": [0, 0, 0], "emission": [{1}, {1}, {1}]}})",
                                kSmallMaxAlbedo, kSmallLe),
                    q);
}

// Proves tiny and sliver patches neither produce NaN / negative values nor create
// energy. Bound: in a closed scene B_i = E_i + rho_i sum_j F_ij B_j with
// sum_j F_ij <= 1, so max L <= Le_max / (1 - rho_max); and a leaf's irradiance is
// at most pi times the largest radiance anywhere (it sees a hemisphere of surfaces).
TEST(RadiosityRobustness, TinyAndSliverPatchesStayFiniteAndBounded) {
  const Scene scene = parse_or_die(small_patches_scene());
  const RadiositySolution sol = solve_or_die(scene, robust_options(1e-4));
  // 12 quads; the floor is cut where the standing sliver meets it and along
  // the flat sliver's outline 1e-4 over it, the ceiling around the lamp's
  // outline 0.01 under it (renderer/radiosity/contacts.h; cuts narrower than
  // a cut's least length are left out).
  ASSERT_EQ(sol.patch_count(), 19u);
  // The small patches: those of less than a hundredth of a square unit.
  auto small = [&](size_t p) { return sol.nodes()[p].area < 0.01f; };
  EXPECT_EQ(count_bad_leaves(sol), 0);
  const double radiance_bound = double(kSmallLe) / (1.0 - double(kSmallMaxAlbedo));
  double max_radiance = 0, max_irradiance = 0, max_small_irradiance = 0;
  for (const RadiosityLeaf& l : sol.leaves()) {
    max_radiance = std::max({max_radiance, double(l.radiance_front.max_component()), double(l.radiance_back.max_component())});
    const double e = double(std::max(l.irradiance_front.max_component(), l.irradiance_back.max_component()));
    max_irradiance = std::max(max_irradiance, e);
    if (small(l.root)) max_small_irradiance = std::max(max_small_irradiance, e);
  }
  std::printf("tiny/sliver: %zu leaves, max radiance %.4g (bound %.4g), max irradiance %.4g (bound pi Lmax = %.4g, "
              "small patches %.4g, pi Le = %.4g), %d sweeps, %.2f s\n",
              sol.leaves().size(), max_radiance, radiance_bound, max_irradiance, kPiD * max_radiance,
              max_small_irradiance, kPiD * double(kSmallLe), sol.iterations, sol.solve_seconds);
  EXPECT_LE(max_radiance, radiance_bound);
  // A tiny patch just under the light sees nothing else: its exact form factors
  // sum to 1 in float arithmetic, so allow float rounding (1e-5) over the bound.
  EXPECT_LE(max_irradiance, kPiD * max_radiance * (1 + 1e-5));
  // Every small patch faces the light or a lit wall: it is lit, and by no more
  // than a hemisphere of the brightest surface.
  for (size_t p = 0; p < sol.patch_count(); ++p) {
    if (!small(p)) continue;
    const Rgb front = sol.patch_radiance(p, 0), back = sol.patch_radiance(p, 1);
    EXPECT_GT(std::max(front.max_component(), back.max_component()), 0.0f) << "patch " << p;
  }
}

// ---------------------------------------------------------------------------
// c) An emitter touching its receiver: a 1 x 1 floor (albedo 0.5), and a 1 x 1
// emitter (albedo 0) either hinged on the floor's edge at 90 degrees (an L) or
// standing across the floor's middle (a T), in open space: the floor sees only
// the emitter, so its irradiance is direct only.

constexpr float kTouchLe = 1.0f;

std::string touching_scene(bool standing_in_middle) {
  std::vector<QuadSpec> q;
  q.push_back(facing(mat("floor"), {0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1}, {0.5f, 1, 0.5f}));
  const float x = standing_in_middle ? 0.5f : 0.0f;
  q.push_back(facing(mat("lamp"), {x, 0, 0}, {x, 1, 0}, {x, 1, 1}, {x, 0, 1}, {1, 0.5f, 0.5f}));  // front toward +x
  return scene_text(fmt::format(R"("floor": {{"albedo": [0.5, 0.5, 0.5]}}, "lamp": {{"albedo": [0, 0, 0], "emission": [{0}, {0}, {0}]}})",
                                kTouchLe),
                    q);
}

struct TouchingResult {
  double worst_ratio = 0;  // max over floor leaves of E / (pi Le)
  double mean_ratio = 0;   // area-weighted mean of E / (pi Le) over the floor
  double behind = 0;       // worst E on the floor behind the T's emitter
  size_t leaves = 0;
  int bad = 0, lit_underside = 0;
};

TouchingResult solve_touching(bool middle, int max_depth) {
  const Scene scene = parse_or_die(touching_scene(middle));
  RadiosityOptions o = robust_options(1e-4);
  o.max_depth = max_depth;
  const RadiositySolution sol = solve_or_die(scene, o);
  TouchingResult r;
  // The T's emitter stands on the floor's interior: the floor is cut there
  // (renderer/radiosity/contacts.h), two patches; the L's floor is one.
  const size_t floor_patches = middle ? 2 : 1;
  if (sol.patch_count() != floor_patches + 1) return r;
  r.bad = count_bad_leaves(sol);
  double area = 0;
  for (const RadiosityLeaf& l : sol.leaves()) {
    if (l.root >= floor_patches) continue;
    ++r.leaves;
    const double e = double(l.irradiance_front.max_component()) / (kPiD * double(kTouchLe));
    r.worst_ratio = std::max(r.worst_ratio, e);
    r.mean_ratio += e * double(l.area);
    area += double(l.area);
    if (l.irradiance_back.max_component() != 0) ++r.lit_underside;
    if (middle && centroid(l).x < 0.5f) r.behind = std::max(r.behind, e);
  }
  r.mean_ratio /= area;
  return r;
}

// Proves the near-field disk transfer stays finite, non-negative and below a full
// hemisphere where emitter and receiver meet: E <= pi Le (the floor sees nothing
// but the emitter, whose albedo is 0). Behind a front-only emitter (the T's
// x < 0.5 half) nothing arrives: exactly 0; under the floor, exactly 0. For the L,
// the floor's mean is pi Le F with the analytic F = 0.200044 of two unit squares
// at 90 degrees sharing an edge (Howell's catalogue, C-14); 3% allows the disk
// approximation's near-field error (the furnace's 0.5% is for well-separated links;
// measured here: see the report below).
TEST(RadiosityRobustness, EmitterTouchingItsReceiverStaysBelowAHemisphere) {
  for (const bool middle : {false, true}) {
    const TouchingResult r = solve_touching(middle, 6);
    std::printf("touching emitter (%s): %zu floor leaves, worst E / (pi Le) = %.4f, mean %.4f (L analytic 0.2000), "
                "behind the emitter %.4g\n",
                middle ? "T" : "L", r.leaves, r.worst_ratio, r.mean_ratio, r.behind);
    ASSERT_GT(r.leaves, 0u);
    EXPECT_EQ(r.bad, 0) << (middle ? "T" : "L");
    EXPECT_EQ(r.lit_underside, 0) << (middle ? "T" : "L");
    EXPECT_LE(r.worst_ratio, 1.0) << (middle ? "T" : "L");
    EXPECT_GT(r.worst_ratio, 0.0);
    if (middle) {
      EXPECT_EQ(r.behind, 0.0) << "light came out of the emitter's back";
    } else {
      EXPECT_NEAR(r.mean_ratio, 0.200044, 0.03 * 0.200044);
    }
  }
}

// Proves the pointwise physical bound at a 90 degree hinge: a point at distance s
// from a perpendicular half-plane of radiance Le receives
// pi Le (1 - s / sqrt(s^2 + h^2)) / 2 <= pi Le / 2 (the half-plane's form factor
// is below 1/2), so no floor leaf may exceed 0.5 pi Le. Links held by coarse
// floor nodes from lamp elements next to the hinge but beside the leaf fall to 0
// at the hinge (the emitter seen edge-on) within one quadrant, which no bilinear
// through four quadrant shares follows; each carries under a millionth of the
// emitted power, so the power oracle leaves it coarse. The solver gave 0.5001
// pi Le at max_depth 6 and 0.520 at 9 while they were pushed down that way;
// since such links move onto the children their receiver has anyway
// (RadiositySolver::varies_over_children): 0.4944 and 0.4979.
TEST(RadiosityRobustness, EmitterAtAHingeStaysBelowAHalfPlane) {
  for (const int depth : {3, 6, 9}) {
    const TouchingResult r = solve_touching(false, depth);
    std::printf("hinge, max_depth %d: %zu floor leaves, worst E / (pi Le) = %.4f (bound 0.5), mean %.4f\n", depth,
                r.leaves, r.worst_ratio, r.mean_ratio);
    EXPECT_LE(r.worst_ratio, 0.5) << "max_depth " << depth;
  }
}

// Proves that light a link brings onto a large receiver reaches each of its
// descendants where it lands, at the L's hinge, against the exact answer: every
// floor leaf's irradiance over pi Le is the area mean of the point-to-polygon
// form factor toward the emitter over the leaf (Lambert's formula, 16 x 16
// points; nothing occludes, the emitter's albedo is 0). Before the push-down
// carried each link's quadrant shares on as a bilinear field, a leaf got its
// ancestor's quadrant mean: the worst leaf read +8.8% at max_depth 6 (+20% at
// 9); +1.6% after it, and 1.1% since links that vary across a receiver with
// children move onto them (the hinge test above).
TEST(RadiosityRobustness, HingeLeavesMatchTheirExactFormFactor) {
  const Scene scene = parse_or_die(touching_scene(false));
  RadiosityOptions o = robust_options(1e-4);
  o.max_depth = 6;
  const RadiositySolution sol = solve_or_die(scene, o);
  ASSERT_EQ(sol.patch_count(), 2u);
  const std::array<Vec3, 4> lamp = {Vec3{0, 0, 0}, Vec3{0, 1, 0}, Vec3{0, 1, 1}, Vec3{0, 0, 1}};
  double worst = 0, worst_x = 0;
  size_t leaves = 0;
  for (const RadiosityLeaf& l : sol.leaves()) {
    if (l.root != 0) continue;
    ++leaves;
    double exact = 0;
    constexpr int m = 16;
    for (int j = 0; j < m; ++j)
      for (int i = 0; i < m; ++i) {
        const float s = (float(i) + 0.5f) / m, t = (float(j) + 0.5f) / m;
        const Vec3 p = l.corners[0] * ((1 - s) * (1 - t)) + l.corners[1] * (s * (1 - t)) + l.corners[2] * (s * t) +
                       l.corners[3] * ((1 - s) * t);
        exact += double(point_polygon_form_factor(p, Vec3{0, 1, 0}, lamp));
      }
    exact /= m * m;
    const double e = double(l.irradiance_front.max_component()) / (kPiD * double(kTouchLe));
    const double error = std::fabs(e - exact) / exact;
    if (error > worst) {
      worst = error;
      worst_x = double(centroid(l).x);
    }
  }
  std::printf("hinge, max_depth 6: %zu floor leaves, worst relative error against the exact form factor %.4f "
              "(leaf centre x = %.4f)\n",
              leaves, worst, worst_x);
  ASSERT_GT(leaves, 100u);
  EXPECT_LE(worst, 0.013);
}

// ---------------------------------------------------------------------------
// d) A grazing emitter: a 1 x 1 light hinged 1e-3 over the floor's x = 0 edge and
// tilted 0.5 degrees from the floor, facing down onto it (nearly edge-on seen from
// the side, nearly coplanar and in contact with the floor at its low edge), and the
// same light tilted 0.5 degrees from vertical standing on the floor's edge.

std::string grazing_scene(float tilt_from_floor_deg) {
  const float t = tilt_from_floor_deg * float(kPiD) / 180.0f;
  const float h = 1e-3f;
  std::vector<QuadSpec> q;
  q.push_back(facing(mat("floor"), {0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1}, {0.5f, 1, 0.5f}));
  // Light from (0, h) along (cos t, sin t) in the x-y plane, 1 long, 1 deep in z.
  const Vec3 a{0, h, 0}, b{std::cos(t), h + std::sin(t), 0};
  const Vec3 n{-std::sin(t), std::cos(t), 0};  // its upper normal; the front faces the floor: -n side
  const Vec3 mid = (a + b) * 0.5f + Vec3{0, 0, 0.5f};
  q.push_back(facing(mat("lamp"), a, b, b + Vec3{0, 0, 1}, a + Vec3{0, 0, 1}, mid - n));
  return scene_text(fmt::format(R"("floor": {{"albedo": [0.5, 0.5, 0.5]}}, "lamp": {{"albedo": [0, 0, 0], "emission": [{0}, {0}, {0}]}})",
                                kTouchLe),
                    q);
}

// Proves grazing geometry stays finite, non-negative and below a hemisphere of the
// light: E <= pi Le (the floor sees only the light, so the direct term is all).
TEST(RadiosityRobustness, GrazingEmitterStaysBelowAHemisphere) {
  for (const float tilt : {0.5f, 89.5f}) {
    const Scene scene = parse_or_die(grazing_scene(tilt));
    const RadiositySolution sol = solve_or_die(scene, robust_options(1e-4));
    ASSERT_EQ(sol.patch_count(), 2u);
    EXPECT_EQ(count_bad_leaves(sol), 0) << "tilt " << tilt;
    double worst_ratio = 0;
    for (const RadiosityLeaf& l : sol.leaves())
      if (l.root == 0)
        worst_ratio = std::max(worst_ratio, double(l.irradiance_front.max_component()) / (kPiD * double(kTouchLe)));
    std::printf("grazing emitter (%.1f deg from the floor): %zu leaves, worst floor irradiance / (pi Le) = %.4f, "
                "floor radiance %.4g\n",
                double(tilt), sol.leaves().size(), worst_ratio, double(sol.patch_radiance(0, 0).max_component()));
    EXPECT_LE(worst_ratio, 1.0) << "tilt " << tilt;
    EXPECT_GT(worst_ratio, 0.0) << "tilt " << tilt;
  }
}

// ---------------------------------------------------------------------------
// e) eps = 1: the oracle's threshold is the scene's whole emitted power, which no
// single link carries here, so nothing refines.

// Proves a coarse solve exists, keeps the initial patches as its leaves and creates
// no energy. Bound: the light emits P = pi Le A; each bounce reflects at most
// rho_max of what arrives and the first arrival is at most P (form-factor sums
// <= 1), so the total reflected power sum_j rho_j E_j A_j <= P rho / (1 - rho).
TEST(RadiosityRobustness, HugeEpsRefinesNothingAndCreatesNoEnergy) {
  const Scene scene = parse_or_die(t_junction_scene());
  RadiosityOptions o = robust_options(1.0);
  const RadiositySolution sol = solve_or_die(scene, o);
  ASSERT_EQ(sol.patch_count(), 17u);  // 9 quads, cut at the divider and the lamp's outline
  const std::vector<RadiosityLeaf> leaves = sol.leaves();
  EXPECT_EQ(leaves.size(), sol.patch_count());
  EXPECT_EQ(sol.nodes().size(), sol.patch_count());
  EXPECT_EQ(count_bad_leaves(sol), 0);
  const double emitted = kPiD * double(kTLightLe) * 0.16;
  const double rho = 0.7;
  double reflected = 0;
  for (const RadiosityLeaf& l : leaves) {
    const RadiositySolution::Node& n = sol.nodes()[l.root];
    reflected += double(l.area) * (double(n.albedo.max_component()) *
                                   (double(l.irradiance_front.max_component()) + double(l.irradiance_back.max_component())));
  }
  const double bound = emitted * rho / (1.0 - rho);
  std::printf("eps = 1: %zu leaves, %zu links, reflected power %.4g W, bound %.4g W (emitted %.4g W), %d sweeps\n",
              leaves.size(), sol.link_count, reflected, bound, emitted, sol.iterations);
  EXPECT_GT(reflected, 0.0);
  EXPECT_LE(reflected, bound);
}

// ---------------------------------------------------------------------------
// f) Stability: the T-junction box with no early stop (tolerance below float
// resolution), K and K + 20 sweeps.

// Proves the sweeps contract rather than grow. Jacobi on B = E + rho F B with row
// sums <= 1 contracts the sup-norm by rho per sweep, so |B_{K+20} - B_K| <=
// d_K (rho + rho^2 + ...) = d_K rho / (1 - rho), with d_K <= max_change_K * B_max
// (max_change is relative to max(|B|, floor) per leaf). Float rounding (~1e-6
// relative per sum) is added to the bound.
TEST(RadiosityRobustness, MoreSweepsDoNotGrowTheSolution) {
  const Scene scene = parse_or_die(t_junction_scene());
  RadiosityOptions o = robust_options(1e-3);
  o.tolerance = 1e-30;
  constexpr int kK = 30;
  o.iterations = kK;
  const RadiositySolution a = solve_or_die(scene, o);
  o.iterations = kK + 20;
  const RadiositySolution b = solve_or_die(scene, o);
  ASSERT_EQ(a.iterations, kK);
  // K + 20 sweeps, or fewer when a sweep changed nothing at all (a float fixed point).
  ASSERT_TRUE(b.iterations == kK + 20 || (b.iterations > kK && b.max_change == 0)) << b.iterations;
  EXPECT_TRUE(std::isfinite(a.max_change));
  EXPECT_TRUE(std::isfinite(b.max_change));
  const std::vector<RadiosityLeaf> la = a.leaves(), lb = b.leaves();
  ASSERT_EQ(la.size(), lb.size()) << "the hierarchy kept refining after " << kK << " sweeps";
  double b_max = 0, worst = 0;
  for (const RadiosityLeaf& l : lb)
    b_max = std::max({b_max, double(l.radiance_front.max_component()), double(l.radiance_back.max_component())});
  for (size_t i = 0; i < la.size(); ++i)
    for (int c = 0; c < 3; ++c) {
      worst = std::max(worst, std::fabs(double(la[i].radiance_front[c]) - double(lb[i].radiance_front[c])));
      worst = std::max(worst, std::fabs(double(la[i].radiance_back[c]) - double(lb[i].radiance_back[c])));
    }
  const double rho = 0.7;
  const double bound = (a.max_change * rho / (1.0 - rho) + 1e-6) * b_max;
  std::printf("stability: %zu leaves, max_change %.3g after %d sweeps, %.3g after %d; worst leaf radiance "
              "difference %.4g (bound %.4g, L_max %.4g)\n",
              la.size(), a.max_change, a.iterations, b.max_change, b.iterations, worst, bound, b_max);
  EXPECT_LE(worst, bound);
  // 20 more sweeps must not raise the change beyond rho^20 of it plus float noise.
  EXPECT_LE(b.max_change, std::pow(rho, 20) * a.max_change + 1e-5);
}

}  // namespace
}  // namespace loom::render
