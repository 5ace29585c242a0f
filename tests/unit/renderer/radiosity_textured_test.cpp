// Hierarchical radiosity on textured scenes (docs/design.md §2-§6): a closed white sample
// reflects like a white wall and the solution balances energy, a wire grid lets
// light through by its transparency and transmittance, the textured form agrees
// with the explicit micro-geometry, and the sweeps stay finite and contract. The
// packs are baked once per test binary run by loom-bake with small settings.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "common/bins.h"
#include "formats/pack.h"
#include "formats/scene.h"
#include "renderer/explicit_scene.h"
#include "renderer/radiosity/radiosity.h"
#include "tests/unit/renderer/test_scenes.h"

namespace loom::render {
namespace {

namespace fs = std::filesystem;
using test::parse_or_die;

const fs::path kBake = fs::path(LOOM_BINARY_DIR) / "baker" / "loom-bake";
const fs::path kSamples = fs::path(LOOM_SOURCE_DIR) / "assets" / "samples";

// ---------------------------------------------------------------------------
// Packs, baked once per run into the test temp folder.

struct Packs {
  bool ok = false;
  std::string error;
  fs::path white, brick, grid, wicker;
};

// The tests' bake settings (small and fast), plus `extra`.
int run_bake(const fs::path& sample, const fs::path& out, const std::string& extra, std::string* err) {
  return test::run_bake(kBake, sample, out,
                        std::string("--levels 2 --bins 4 --samples 256 --max-replicas 16 --bounces 100 --microfacets 64 "
                                    "--shadow-rays 4 --form-factor-rays 4 --seed 1 --threads 2 -q ") + extra, err);
}

const Packs& packs() {
  static const Packs p = [] {
    Packs r;
    if (!fs::exists(kBake)) {
      r.error = "loom-bake is not built";
      return r;
    }
    const fs::path dir = fs::path(::testing::TempDir()) / fmt::format("loom_radiosity_textured_{}", ::getpid());
    fs::create_directories(dir);
    r.white = dir / "white_brick.btfpack";
    r.brick = dir / "brick.btfpack";
    r.grid = dir / "grid.btfpack";
    r.wicker = dir / "wicker.btfpack";
    std::string err;
    // Every micro-material Kd 1, Tf 0: a closed heightfield that absorbs nothing.
    if (run_bake(kSamples / "brick.obj", r.white, "--reflectance 1 1 1 --transmittance 0 0 0", &err) != 0 ||
        run_bake(kSamples / "brick.obj", r.brick, "", &err) != 0 ||
        run_bake(kSamples / "grid.obj", r.grid, "", &err) != 0 ||
        run_bake(kSamples / "wicker.obj", r.wicker, "", &err) != 0) {
      r.error = err;
      return r;
    }
    r.ok = true;
    return r;
  }();
  return p;
}

#define REQUIRE_PACKS()                                                  \
  do {                                                                   \
    if (!fs::exists(kBake)) GTEST_SKIP() << "loom-bake is not built";    \
    ASSERT_TRUE(packs().ok) << packs().error;                            \
  } while (0)

// Per incident bin (front side, every cell of every level): transparency,
// directional albedo sum_o BRDF proj(o), transmittance sum_o BTDF proj(o) (channel means).
struct PackRanges {
  double tau_min = 1, tau_max = 0;        // transparency
  double pass_max = 0;                    // max of transparency + BTDF transmittance
  double total_min = 1e9, total_max = 0;  // albedo + transmittance + transparency
};

PackRanges pack_ranges(const fs::path& path, Side side) {
  PackRanges r;
  auto pack = PackReader::open(path);
  EXPECT_TRUE(pack.is_ok()) << pack.message();
  if (!pack.is_ok()) return r;
  const int n = pack->header().bins_per_axis, levels = pack->header().levels;
  const HemisphereBins bins(n);
  for (int l = 0; l < levels; ++l) {
    auto brdf = pack->brdf(side, l);
    auto btdf = pack->btdf(side, l);
    auto tau = pack->transparency(side, l);
    EXPECT_TRUE(brdf.is_ok() && btdf.is_ok() && tau.is_ok());
    if (!brdf.is_ok() || !btdf.is_ok() || !tau.is_ok()) return r;
    const int cells = tau->cells_per_axis();
    for (int cv = 0; cv < cells; ++cv)
      for (int cu = 0; cu < cells; ++cu)
        for (int i = 0; i < bins.count(); ++i) {
          double refl = 0, trans = 0;
          for (int o = 0; o < bins.count(); ++o)
            for (int c = 0; c < 3; ++c) {
              refl += double((*brdf)(cu, cv, i, o, c)) * bins.proj_solid_angle(o) / 3.0;
              trans += double((*btdf)(cu, cv, i, o, c)) * bins.proj_solid_angle(o) / 3.0;
            }
          const double t = double((*tau)(cu, cv, i));
          r.tau_min = std::min(r.tau_min, t);
          r.tau_max = std::max(r.tau_max, t);
          r.pass_max = std::max(r.pass_max, t + trans);
          r.total_min = std::min(r.total_min, refl + trans + t);
          r.total_max = std::max(r.total_max, refl + trans + t);
        }
  }
  return r;
}

// ---------------------------------------------------------------------------
// Scene text.

using test::facing;
using test::mat;
using test::QuadSpec;
using test::tex;
using test::vec_json;

std::string scene_text(const std::string& materials, const std::string& textures, const std::vector<QuadSpec>& quads) {
  std::string objects;
  for (const QuadSpec& q : quads) {
    if (!objects.empty()) objects += ",\n";
    objects += fmt::format(R"(  {{"type": "quad", {}, "vertices": [{}, {}, {}, {}]}})", q.what, vec_json(q.v[0]),
                           vec_json(q.v[1]), vec_json(q.v[2]), vec_json(q.v[3]));
  }
  return fmt::format(R"({{
  "camera": {{"eye": [0.5, 0.5, 0.5], "look_at": [0.5, 0.5, 1], "width": 8, "height": 8}},
  "materials": {{{}}},
  "textures": {{{}}},
  "objects": [
{}
  ]}})",
                     materials, textures, objects);
}

std::string pack_entry(const std::string& name, const fs::path& pack) {
  return fmt::format(R"("{}": {{"pack": "{}"}})", name, pack.string());
}

using test::solve_or_die;

RadiosityOptions textured_options() {
  RadiosityOptions o;
  o.eps = 1e-3;
  o.max_depth = 4;
  o.visibility_rays = 8;
  o.tolerance = 1e-5;
  o.iterations = 400;
  o.threads = 2;
  return o;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

using test::count_bad_leaves;

Vec3 centroid(const RadiosityLeaf& leaf) {
  return (leaf.corners[0] + leaf.corners[1] + leaf.corners[2] + leaf.corners[3]) * 0.25f;
}

// Area-weighted mean front radiance (channel mean) over the initial patches [first, last).
double mean_radiance(const RadiositySolution& sol, size_t first, size_t last) {
  double sum = 0, area = 0;
  for (size_t p = first; p < last; ++p) {
    const double a = double(sol.nodes()[p].area);
    sum += double(sol.patch_radiance(p, 0).mean()) * a;
    area += a;
  }
  return area > 0 ? sum / area : 0;
}

// Sum over the leaves of roots [first, last) of the front irradiance times area (channel mean).
double front_power_in(const RadiositySolution& sol, size_t first, size_t last) {
  double p = 0;
  for (const RadiosityLeaf& l : sol.leaves())
    if (l.root >= first && l.root < last) p += double(l.irradiance_front.mean()) * double(l.area);
  return p;
}

// ---------------------------------------------------------------------------
// 1) A closed unit box: five walls textured with the all-white brick (repeat
// 2 x 2), the ceiling a plain emitter of albedo kEmitterAlbedo; against the same
// box with plain albedo-1 walls.

constexpr float kWhiteLe = 1.0f, kEmitterAlbedo = 0.2f;

std::string white_box(bool textured) {
  const Vec3 in{0.5f, 0.5f, 0.5f};
  const std::string wall = textured ? tex("white", 2, 2) : mat("white");
  std::vector<QuadSpec> q;
  q.push_back(facing(wall, {0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1}, in));  // floor
  q.push_back(facing(wall, {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, in));  // z = 0
  q.push_back(facing(wall, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}, in));  // z = 1
  q.push_back(facing(wall, {0, 0, 0}, {0, 1, 0}, {0, 1, 1}, {0, 0, 1}, in));  // x = 0
  q.push_back(facing(wall, {1, 0, 0}, {1, 1, 0}, {1, 1, 1}, {1, 0, 1}, in));  // x = 1
  q.push_back(facing(mat("lamp"), {0, 1, 0}, {1, 1, 0}, {1, 1, 1}, {0, 1, 1}, in));  // ceiling, emitter
  return scene_text(fmt::format(R"("white": {{"albedo": [1, 1, 1]}}, "lamp": {{"albedo": [{0}, {0}, {0}], "emission": [{1}, {1}, {1}]}})",
                                kEmitterAlbedo, kWhiteLe),
                    pack_entry("white", packs().white), q);
}

// Proves a closed white sample loses no light and redistributes it like a white
// wall: (a) each wall's mean radiance matches the plain albedo-1 box; (b) the
// power the emitter absorbs, (1 - a_e) E A, equals the power it emits.
// Tolerances: the bake's albedo error delta (measured from the pack: the worst
// |albedo + transmittance + transparency - 1| over bins and cells) costs at most
// delta per wall bounce; a path makes 1 / ((1 - a_e) F_wall->ceiling) ~ 6.25 wall
// bounces on average here, so the energy deficit is <= 6.25 delta (+ the plain
// box's own balance error, measured in the same test, from the polygon form factors).
// Per-wall radiance additionally depends on the sample's non-Lambertian
// redistribution between walls (4 x 4 bins); its bound (2%) is the plain solution's
// own discretization spread, explained below.
TEST(RadiosityTexturedWhite, ClosedWhiteSampleReflectsLikeAWhiteWall) {
  REQUIRE_PACKS();
  const auto t0 = std::chrono::steady_clock::now();
  const PackRanges white = pack_ranges(packs().white, Side::kFront);
  const double delta = std::max(std::fabs(white.total_min - 1.0), std::fabs(white.total_max - 1.0));
  EXPECT_LT(white.tau_max, 1e-6) << "the white brick is closed: nothing crosses it";

  const Scene plain = parse_or_die(white_box(false));
  const Scene textured = parse_or_die(white_box(true));
  RadiosityOptions o = textured_options();
  o.eps = 1e-4;  // at 1e-3 the plain box itself creates 4.4% of its energy (see the report)
  const RadiositySolution sp = solve_or_die(plain, o);
  const RadiositySolution st = solve_or_die(textured, o);
  ASSERT_EQ(sp.patch_count(), 6u);
  ASSERT_EQ(st.patch_count(), 5u * 4u + 1u);
  EXPECT_EQ(count_bad_leaves(st), 0);

  const double emitted = kPiD * double(kWhiteLe) * 1.0;
  auto emitter_balance = [&](const RadiositySolution& s, size_t emitter) {
    return (1.0 - double(kEmitterAlbedo)) * front_power_in(s, emitter, emitter + 1) / emitted;
  };
  const double plain_balance = emitter_balance(sp, 5), textured_balance = emitter_balance(st, 20);
  double worst_wall = 0;
  std::string walls;
  for (int w = 0; w < 5; ++w) {
    const double lp = mean_radiance(sp, size_t(w), size_t(w) + 1);
    const double lt = mean_radiance(st, 4 * size_t(w), 4 * size_t(w) + 4);
    worst_wall = std::max(worst_wall, std::fabs(lt / lp - 1.0));
    walls += fmt::format(" {:.4f}/{:.4f}", lt, lp);
  }
  std::printf("white box: bake albedo error delta %.4g (total in [%.4f, %.4f]); emitter absorbed/emitted: plain %.5f, "
              "textured %.5f; wall radiance textured/plain:%s (worst %.4f); %d + %d sweeps; %.2f s\n",
              delta, white.total_min, white.total_max, plain_balance, textured_balance, walls.c_str(), worst_wall,
              sp.iterations, st.iterations, seconds_since(t0));
  // 1%: a path makes ~6.25 wall bounces, so this allows a mean form-factor row-sum
  // excess of 0.16% per bounce (measured: plain 1.0016, textured 1.0033 at eps 1e-4).
  const double wall_bounces = 1.0 / ((1.0 - double(kEmitterAlbedo)) * 0.2);
  EXPECT_NEAR(plain_balance, 1.0, 0.01) << "plain box energy balance";
  EXPECT_NEAR(textured_balance, 1.0, 0.01 + wall_bounces * delta) << "textured box energy balance";
  // 2%: the plain box's own wall means move by 2% between refinements (eps 1e-4 at
  // depth 4 vs 6); measured textured/plain differences are 0.3-0.5%.
  EXPECT_LT(worst_wall, 0.02);
}

// ---------------------------------------------------------------------------
// 2) A 2 x 1 x 1 box of black walls (albedo 0: only direct light, so the power
// crossing x = 1 is exactly what reaches the right half), a 0.4 x 0.4 light on
// the left wall facing +x, the plane x = 1 either open, a wire grid (repeat 4 x 4)
// facing the light, or an opaque plain divider. Walls are split at x = 1 so every
// patch lies in one half.

constexpr float kGridLe = 10.0f;
enum class Divider { kNone, kGrid, kOpaque };

std::string grid_box(Divider divider) {
  const Vec3 in{1.0f, 0.5f, 0.5f};
  std::vector<QuadSpec> q;
  for (float x0 : {0.0f, 1.0f}) {
    const float x1 = x0 + 1;
    q.push_back(facing(mat("black"), {x0, 0, 0}, {x1, 0, 0}, {x1, 0, 1}, {x0, 0, 1}, in));
    q.push_back(facing(mat("black"), {x0, 1, 0}, {x1, 1, 0}, {x1, 1, 1}, {x0, 1, 1}, in));
    q.push_back(facing(mat("black"), {x0, 0, 0}, {x1, 0, 0}, {x1, 1, 0}, {x0, 1, 0}, in));
    q.push_back(facing(mat("black"), {x0, 0, 1}, {x1, 0, 1}, {x1, 1, 1}, {x0, 1, 1}, in));
  }
  q.push_back(facing(mat("black"), {0, 0, 0}, {0, 1, 0}, {0, 1, 1}, {0, 0, 1}, in));  // x = 0 (patch 8)
  q.push_back(facing(mat("black"), {2, 0, 0}, {2, 1, 0}, {2, 1, 1}, {2, 0, 1}, in));  // x = 2 (patch 9)
  q.push_back(facing(mat("lamp"), {0.01f, 0.3f, 0.3f}, {0.01f, 0.7f, 0.3f}, {0.01f, 0.7f, 0.7f}, {0.01f, 0.3f, 0.7f},
                     {1, 0.5f, 0.5f}));  // patch 10
  const Vec3 lit{0, 0.5f, 0.5f};
  if (divider == Divider::kGrid)
    q.push_back(facing(tex("grid", 4, 4), {1, 0, 0}, {1, 1, 0}, {1, 1, 1}, {1, 0, 1}, lit));
  if (divider == Divider::kOpaque)
    q.push_back(facing(mat("grey"), {1, 0, 0}, {1, 1, 0}, {1, 1, 1}, {1, 0, 1}, lit));
  return scene_text(
      fmt::format(R"("black": {{"albedo": [0, 0, 0]}}, "grey": {{"albedo": [0.5, 0.5, 0.5]}}, "lamp": {{"albedo": [0, 0, 0], "emission": [{0}, {0}, {0}]}})",
                  kGridLe),
      pack_entry("grid", packs().grid), q);
}

// Power arriving on the right half's walls (patches whose leaves lie in x > 1).
double right_power(const RadiositySolution& sol) {
  double p = 0;
  for (const RadiosityLeaf& l : sol.leaves())
    if (l.root < 11 && centroid(l).x > 1.0f + 1e-4f)
      p += double(std::max(l.irradiance_front.mean(), l.irradiance_back.mean())) * double(l.area);
  return p;
}

// Proves light crosses a textured grid by its transparency and transmittance.
// With black walls, the power reaching the right half is exactly the power
// crossing x = 1: open, the flux Phi arriving there; with the grid, sum over
// incident bins of (tau(i) + T_btdf(i)) Phi(i), so their ratio lies in
// [min_i tau(i), max_i (tau(i) + T(i))] over the pack's bins and cells (the
// visibility rays each weight by one table value, so no Monte Carlo error
// leaves the range; the only slack is the two solutions' different link
// refinement, 2% here: eps 1e-3 of the emitted power per link). Opaque: exactly 0.
TEST(RadiosityTexturedGrid, LightCrossesTheGridByItsTransparency) {
  REQUIRE_PACKS();
  const auto t0 = std::chrono::steady_clock::now();
  const PackRanges grid = pack_ranges(packs().grid, Side::kFront);
  const RadiositySolution open = solve_or_die(parse_or_die(grid_box(Divider::kNone)), textured_options());
  const RadiositySolution gridded = solve_or_die(parse_or_die(grid_box(Divider::kGrid)), textured_options());
  const RadiositySolution closed = solve_or_die(parse_or_die(grid_box(Divider::kOpaque)), textured_options());
  // 11 quads, one cut in five around the lamp's outline just under it
  // (renderer/radiosity/contacts.h), and the grid's 16 tiles.
  ASSERT_EQ(gridded.patch_count(), 15u + 16u);
  EXPECT_EQ(count_bad_leaves(gridded), 0);
  const double p_open = right_power(open), p_grid = right_power(gridded), p_closed = right_power(closed);
  const double ratio = p_grid / p_open;
  std::printf("grid: transparency in [%.4f, %.4f], transparency + transmittance <= %.4f; right-half power open "
              "%.5g W, grid %.5g W (ratio %.4f), opaque %.5g W; %.2f s\n",
              grid.tau_min, grid.tau_max, grid.pass_max, p_open, p_grid, ratio, p_closed, seconds_since(t0));
  EXPECT_GT(p_grid, 0.0);
  EXPECT_GE(ratio, grid.tau_min * 0.98);
  EXPECT_LE(ratio, grid.pass_max * 1.02);
  EXPECT_EQ(p_closed, 0.0);
}

}  // namespace
}  // namespace loom::render

namespace loom::render {
namespace {

// ---------------------------------------------------------------------------
// 3) A unit room of grey walls (albedo 0.5), a 0.4 x 0.4 ceiling light, the
// floor brick (repeat 2 x 2), and two tiles of wicker (0.4 x 0.8, repeat 1 x 2)
// hung 0.1 in front of the wall x = 0, facing the room. The walls reach
// kSkirt below the floor (the brick's grooves go 0.04 tiles = 0.02 deep) so the
// explicit room is closed; the skirts are measured apart.

constexpr float kRoomLe = 5.0f, kSkirt = 0.021f;

std::string textured_room() {
  const Vec3 in{0.5f, 0.5f, 0.5f};
  std::vector<QuadSpec> q;
  const float y0 = -kSkirt;
  for (float ya : {y0, 0.0f}) {
    const float yb = ya == y0 ? 0.0f : 1.0f;
    q.push_back(facing(mat("wall"), {0, ya, 0}, {1, ya, 0}, {1, yb, 0}, {0, yb, 0}, in));  // z = 0
    q.push_back(facing(mat("wall"), {0, ya, 1}, {1, ya, 1}, {1, yb, 1}, {0, yb, 1}, in));  // z = 1
    q.push_back(facing(mat("wall"), {0, ya, 0}, {0, yb, 0}, {0, yb, 1}, {0, ya, 1}, in));  // x = 0
    q.push_back(facing(mat("wall"), {1, ya, 0}, {1, yb, 0}, {1, yb, 1}, {1, ya, 1}, in));  // x = 1
  }
  q.push_back(facing(mat("wall"), {0, 1, 0}, {1, 1, 0}, {1, 1, 1}, {0, 1, 1}, in));  // ceiling
  q.push_back(facing(mat("lamp"), {0.3f, 0.99f, 0.3f}, {0.7f, 0.99f, 0.3f}, {0.7f, 0.99f, 0.7f}, {0.3f, 0.99f, 0.7f},
                     {0.5f, 0, 0.5f}));
  q.push_back(facing(tex("brick", 2, 2), {0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1}, in));
  // Wicker: v0->v1 along y (0.4), v0->v3 along z (0.8): repeat 1 x 2, tiles 0.4 x 0.4.
  q.push_back(facing(tex("wicker", 1, 2), {0.1f, 0.3f, 0.1f}, {0.1f, 0.7f, 0.1f}, {0.1f, 0.7f, 0.9f},
                     {0.1f, 0.3f, 0.9f}, in));
  return scene_text(
      fmt::format(R"("wall": {{"albedo": [0.5, 0.5, 0.5]}}, "lamp": {{"albedo": [0, 0, 0], "emission": [{0}, {0}, {0}]}})",
                  kRoomLe),
      pack_entry("brick", packs().brick) + ", " + pack_entry("wicker", packs().wicker), q);
}

// What a leaf belongs to, in either form: 0..4 the plain walls z0, z1, x0, x1,
// ceiling; 5 skirts; 6 lamp; 7 brick; 8 wicker.
constexpr int kClasses = 9;
const char* const kClassNames[kClasses] = {"z=0", "z=1", "x=0", "x=1", "ceiling", "skirts", "lamp", "brick", "wicker"};

int classify(const RadiositySolution::Node& root, Vec3 c) {
  if (root.texture >= 0) return root.texture == 0 ? 7 : 8;  // textures in scene order: brick, wicker
  const Rgb a = root.albedo;
  if (root.emitted_exitance.max_component() > 0) return 6;
  if (std::fabs(a.r - 0.5f) < 1e-6f && std::fabs(a.g - 0.5f) < 1e-6f && std::fabs(a.b - 0.5f) < 1e-6f) {
    if (c.y < 0) return 5;
    if (std::fabs(root.normal.z) > 0.99f) return c.z < 0.5f ? 0 : 1;
    if (std::fabs(root.normal.x) > 0.99f) return c.x < 0.5f ? 2 : 3;
    return 4;
  }
  // Explicit micro-triangles: the brick's materials lie on or below the floor.
  return c.y <= 1e-4f ? 7 : 8;
}

struct RoomMeasure {
  std::array<double, kClasses> radiance{}, area{}, absorbed{};  // channel means
};

// Plain leaves: mean front radiance; absorbed (1 - albedo - transmittance) (E_f + E_b) A.
// Textured leaves (opaque brick): absorbed (E_f - pi L_f) A (wicker: not separable from what crosses it).
RoomMeasure measure_room(const RadiositySolution& sol) {
  RoomMeasure m;
  for (const RadiosityLeaf& l : sol.leaves()) {
    const RadiositySolution::Node& root = sol.nodes()[l.root];
    const int k = classify(root, centroid(l));
    const double a = double(l.area);
    m.area[size_t(k)] += a;
    m.radiance[size_t(k)] += double(l.radiance_front.mean()) * a;
    if (root.texture < 0) {
      for (int c = 0; c < 3; ++c)
        m.absorbed[size_t(k)] += (1.0 - double(root.albedo[c]) - double(root.transmittance[c])) *
                                 (double(l.irradiance_front[c]) + double(l.irradiance_back[c])) * a / 3.0;
    } else {
      m.absorbed[size_t(k)] +=
          (double(l.irradiance_front.mean()) - kPiD * double(l.radiance_front.mean())) * a;
    }
  }
  for (int k = 0; k < kClasses; ++k)
    if (m.area[size_t(k)] > 0) m.radiance[size_t(k)] /= m.area[size_t(k)];
  return m;
}

// Proves the textured solution reproduces the explicit micro-geometry's effect on
// the room: each plain wall's mean radiance, and the power the (opaque) brick absorbs.
// Tolerance 10%: with the brick alone (no wicker) the two forms agree to 1.4% on
// the walls, 3.9% on the ceiling and 5.6% on the brick's absorbed power (eps 1e-3;
// the packs' Monte Carlo error is < 1% on a wall mean at 1024 samples per cell and bin).
// With the wicker the explicit solve once lost 20% of the emitted power through
// near cluster links kept at zero estimated power; it now absorbs 2.45 of 2.51 W.
TEST(RadiosityTexturedExplicit, RoomAgreesWithItsExplicitForm) {
  REQUIRE_PACKS();
  const auto t0 = std::chrono::steady_clock::now();
  const Scene scene = parse_or_die(textured_room());
  RadiosityOptions o = textured_options();
  o.clustering = ClusteringRule::kOn;
  const RadiositySolution st = solve_or_die(scene, o);
  const double t_textured = seconds_since(t0);
  o.explicit_form = true;
  const RadiositySolution se = solve_or_die(scene, o);
  const double t_explicit = seconds_since(t0) - t_textured;
  EXPECT_EQ(count_bad_leaves(st), 0);
  EXPECT_EQ(count_bad_leaves(se), 0);
  const RoomMeasure mt = measure_room(st), me = measure_room(se);
  std::printf("room: textured %zu patches %zu leaves %d sweeps %.2f s; explicit %zu patches %zu leaves %d sweeps %.2f s\n",
              st.patch_count(), st.leaves().size(), st.iterations, t_textured, se.patch_count(), se.leaves().size(),
              se.iterations, t_explicit);
  const double emitted = kPiD * double(kRoomLe) * 0.16;
  for (int k = 0; k < kClasses; ++k)
    std::printf("  %-8s radiance textured %.4f explicit %.4f (%+.2f%%)  absorbed textured %.4f explicit %.4f W "
                "(area %.3f / %.3f)\n",
                kClassNames[k], mt.radiance[size_t(k)], me.radiance[size_t(k)],
                100.0 * (mt.radiance[size_t(k)] / me.radiance[size_t(k)] - 1.0), mt.absorbed[size_t(k)],
                me.absorbed[size_t(k)], mt.area[size_t(k)], me.area[size_t(k)]);
  double sum_t = 0, sum_e = 0;
  for (int k = 0; k < kClasses; ++k) {
    sum_e += me.absorbed[size_t(k)];
    if (k != 8) sum_t += mt.absorbed[size_t(k)];
  }
  std::printf("  emitted %.4f W; explicit absorbs %.4f W in all; textured leaves %.4f W for the wicker\n", emitted,
              sum_e, emitted - sum_t);
  for (int k = 0; k < 5; ++k)
    EXPECT_NEAR(mt.radiance[size_t(k)] / me.radiance[size_t(k)], 1.0, 0.10) << kClassNames[k];
  EXPECT_NEAR(mt.absorbed[7] / me.absorbed[7], 1.0, 0.10) << "brick";
}

}  // namespace
}  // namespace loom::render

namespace loom::render {
namespace {

// ---------------------------------------------------------------------------
// 4) Stability on textured scenes: the room of test 3 (textured form) and the
// grid box with grey walls, no early stop, K and K + 20 sweeps.

std::string grey_grid_box() {
  std::string text = grid_box(Divider::kGrid);
  const std::string black = R"("black": {"albedo": [0, 0, 0]})";
  text.replace(text.find(black), black.size(), R"("black": {"albedo": [0.7, 0.7, 0.7]})");
  return text;
}

// Proves the sweeps contract on textured scenes, as for plain ones: Jacobi on
// B = E + K B contracts by rho per sweep, rho the largest fraction any surface
// sends on (plain: albedo + transmittance; textured: the pack's worst
// albedo + transmittance + transparency over bins, cells and sides), so
// |B_{K+20} - B_K| <= max_change_K * B_max * rho / (1 - rho) (+ float rounding 1e-6).
TEST(RadiosityTexturedStability, MoreSweepsDoNotGrowTheSolution) {
  REQUIRE_PACKS();
  double pack_rho = 0;
  for (const fs::path& p : {packs().brick, packs().wicker, packs().grid})
    for (Side side : {Side::kFront, Side::kBack}) pack_rho = std::max(pack_rho, pack_ranges(p, side).total_max);
  struct Case {
    const char* name;
    std::string text;
    double plain_rho;
  };
  for (const Case& c : {Case{"room", textured_room(), 0.5}, Case{"grid", grey_grid_box(), 0.7}}) {
    SCOPED_TRACE(c.name);
    const auto t0 = std::chrono::steady_clock::now();
    const Scene scene = parse_or_die(c.text);
    RadiosityOptions o = textured_options();
    o.tolerance = 1e-30;
    constexpr int kK = 30;
    o.iterations = kK;
    const RadiositySolution a = solve_or_die(scene, o);
    o.iterations = kK + 20;
    const RadiositySolution b = solve_or_die(scene, o);
    ASSERT_EQ(a.iterations, kK);
    // Stopping before K + 20 is allowed only at an exact fixed point (change 0 <= 1e-30).
    EXPECT_TRUE(b.iterations == kK + 20 || b.max_change <= o.tolerance) << b.iterations << " " << b.max_change;
    EXPECT_EQ(count_bad_leaves(a), 0);
    EXPECT_EQ(count_bad_leaves(b), 0);
    const std::vector<RadiosityLeaf> la = a.leaves(), lb = b.leaves();
    ASSERT_EQ(la.size(), lb.size());
    double b_max = 0, worst = 0;
    for (const RadiosityLeaf& l : lb)
      b_max = std::max({b_max, double(l.radiance_front.max_component()), double(l.radiance_back.max_component())});
    for (size_t i = 0; i < la.size(); ++i)
      for (int ch = 0; ch < 3; ++ch) {
        worst = std::max(worst, std::fabs(double(la[i].radiance_front[ch]) - double(lb[i].radiance_front[ch])));
        worst = std::max(worst, std::fabs(double(la[i].radiance_back[ch]) - double(lb[i].radiance_back[ch])));
      }
    const double rho = std::max(c.plain_rho, pack_rho);
    const double bound = (a.max_change * rho / (1.0 - rho) + 1e-6) * b_max;
    std::printf("stability %s: %zu leaves, rho %.4f, max_change %.3g after %d sweeps, %.3g after %d; worst leaf "
                "difference %.4g (bound %.4g, L_max %.4g); %.2f s\n",
                c.name, la.size(), rho, a.max_change, a.iterations, b.max_change, b.iterations, worst, bound, b_max,
                seconds_since(t0));
    ASSERT_LT(rho, 1.0);
    EXPECT_LE(worst, bound);
    EXPECT_LE(b.max_change, std::pow(rho, 20) * a.max_change + 1e-5);
  }
}

}  // namespace
}  // namespace loom::render
