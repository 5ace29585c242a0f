// Hierarchical radiosity on plain scenes: the white furnace (analytic, of quads and
// of mesh triangles), the Cornell box and the simple room (quads, an OBJ cube and a
// PLY column) against the reference path tracer.
#include <gtest/gtest.h>

#include <csignal>
#include <cmath>
#include <fstream>
#include <string>

#include <fmt/format.h>

#include "common/interrupt.h"
#include "formats/scene.h"
#include "renderer/path_tracer.h"
#include "tests/unit/renderer/test_scenes.h"
#include "renderer/radiosity/radiosity.h"
#include "renderer/render_scene.h"

namespace loom::render {
namespace {

using test::parse_or_die;

using test::furnace_scene;

using test::solve_or_die;

// Every patch of a converged furnace: front radiance `expected` within 1% per
// channel, nothing on the back (the outside sees no light).
void expect_furnace(const RadiositySolution& sol, double expected, const char* label) {
  double worst = 0;
  for (size_t p = 0; p < sol.patch_count(); ++p) {
    const Rgb l = sol.patch_radiance(p, 0);
    worst = std::max(worst, std::fabs(double(l.mean()) / expected - 1.0));
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(double(l[c]), expected, 0.01 * expected) << "patch " << p << " channel " << c;
    EXPECT_EQ(sol.patch_radiance(p, 1).max_component(), 0.0f) << "patch " << p;
  }
  std::printf("%s: worst patch relative error %.4g after %d sweeps\n", label, worst, sol.iterations);
  EXPECT_LT(sol.max_change, 1e-6);
  EXPECT_LT(sol.iterations, 200);
}

RadiosityOptions furnace_options() {
  RadiosityOptions o;
  o.eps = 2e-5;
  o.max_depth = 6;
  o.visibility_rays = 4;
  o.tolerance = 1e-6;
  o.iterations = 200;
  return o;
}

// Form factors from a leaf to the whole closed box sum to 1. With albedo 0 a leaf's
// irradiance is pi * Le * sum_k F_jk, so irradiance / (pi Le) - 1 measures the disk
// approximation's error delta_j in that sum directly.
TEST(RadiosityFurnace, FormFactorsOfAClosedBoxSumToOne) {
  const float le = 1.0f;
  const Scene scene = parse_or_die(furnace_scene(0.0f, le, 8));
  const RadiositySolution sol = solve_or_die(scene, furnace_options());
  double worst = 0, weighted = 0, area = 0;
  for (const RadiosityLeaf& leaf : sol.leaves()) {
    const double delta = double(leaf.irradiance_front.mean()) / (kPiD * double(le)) - 1.0;
    worst = std::max(worst, std::fabs(delta));
    weighted += delta * double(leaf.area);
    area += double(leaf.area);
    EXPECT_EQ(leaf.irradiance_back.max_component(), 0.0f) << "light reached the outside of the box";
  }
  const double mean_delta = weighted / area;
  RecordProperty("form_factor_sum_worst_error", fmt::format("{:.4g}", worst));
  RecordProperty("form_factor_sum_mean_error", fmt::format("{:.4g}", mean_delta));
  std::printf("form-factor sum: worst leaf error %.4g, area-weighted mean %.4g, %zu leaves, %zu links\n", worst,
              mean_delta, sol.leaves().size(), sol.link_count);
  // The patch means need |mean delta| * a / (1-a) < 1% for the furnace below (a = 0.5).
  EXPECT_LT(std::fabs(mean_delta), 0.005);
}

// B = E + a * sum_k F_jk B_k with sum_k F_jk = 1 has the uniform solution
// B = E / (1 - a): every patch's radiance is Le / (1 - a). A per-leaf sum error
// delta perturbs that by about a * delta / (1 - a) (relative), so with
// |delta| < 0.5% on average (test above) and a = 0.5 the patch means are within 1%.
// (Here B = 2E >= E everywhere, so the oracle refines at least the links it refined
// with albedo 0: the form-factor sums are at least as accurate as measured there.)
TEST(RadiosityFurnace, EveryPatchReachesLeOverOneMinusAlbedo) {
  const float albedo = 0.5f, le = 1.0f;
  const Scene scene = parse_or_die(furnace_scene(albedo, le, 8));
  const RadiositySolution sol = solve_or_die(scene, furnace_options());
  ASSERT_EQ(sol.patch_count(), 6u);
  expect_furnace(sol, double(le) / (1.0 - double(albedo)), "furnace");
}

// The furnace again, walls made of mesh triangles: an inward-facing OBJ cube (each
// face a quad, fan-triangulated by the loader into two triangles, 12 patches) with
// its MTL giving albedo a (Kd) and emission Le (Ke). Each triangle is a degenerate
// bilinear patch, so this checks its exact cell areas, the area-weighted quadrants
// of its transfers and its winding (front inward, emission front only).
Scene mesh_furnace_scene(const std::string& stem, float albedo, float emission, float transmittance = 0) {
  const std::string dir = ::testing::TempDir();
  {
    std::ofstream obj(dir + "/" + stem + ".obj");
    obj << "mtllib " << stem << ".mtl\n"
        << "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
        << "usemtl wall\n"
        // The quad furnace's faces, same corner order: (v1-v0)x(v3-v0) points inward.
        << "f 1 5 6 2\nf 4 3 7 8\nf 5 8 7 6\nf 1 2 3 4\nf 1 4 8 5\nf 2 6 7 3\n";
    std::ofstream mtl(dir + "/" + stem + ".mtl");
    mtl << "newmtl wall\nKd " << albedo << "\nKe " << emission << "\n";
    if (transmittance > 0) mtl << "Tf " << transmittance << "\n";
  }
  const std::string text = R"({
    "camera": {"eye": [0.5, 0.5, 0.5], "look_at": [0.9, 0.6, 0.7], "fov_y_deg": 120, "width": 8, "height": 8},
    "objects": [{"type": "mesh", "file": ")" + stem + R"(.obj"}]})";
  auto scene = parse_scene(text, "mesh_furnace.json", dir);
  EXPECT_TRUE(scene.is_ok()) << scene.message();
  return std::move(scene).value();
}

// A triangle's quadtree cells are sheared parallelograms and trapezoids (slivers
// in the row at its collapsed corner), less compact than a square's, and the disk
// approximation converges more slowly on them: at the quad furnace's eps = 2e-5 the
// area-weighted sum error is -1.2% (against -0.25% on squares), at 5e-6 -0.74%.
// The triangle furnace therefore runs at eps = 5e-6.
RadiosityOptions mesh_furnace_options() {
  RadiosityOptions o = furnace_options();
  o.eps = 5e-6;
  return o;
}

// As FormFactorsOfAClosedBoxSumToOne, on the triangle walls. The bound is what the
// furnace below needs: |mean delta| * a / (1 - a) < 1% at a = 0.5, so |delta| < 1%.
TEST(RadiosityMeshFurnace, FormFactorsOfATriangleBoxSumToOne) {
  const float le = 1.0f;
  const Scene scene = mesh_furnace_scene("furnace_a0", 0.0f, le);
  const RadiositySolution sol = solve_or_die(scene, mesh_furnace_options());
  ASSERT_EQ(sol.patch_count(), 12u);
  double worst = 0, weighted = 0, area = 0;
  for (const RadiosityLeaf& leaf : sol.leaves()) {
    const double delta = double(leaf.irradiance_front.mean()) / (kPiD * double(le)) - 1.0;
    worst = std::max(worst, std::fabs(delta));
    weighted += delta * double(leaf.area);
    area += double(leaf.area);
    EXPECT_EQ(leaf.irradiance_back.max_component(), 0.0f) << "light reached the outside of the box";
  }
  // The leaves tile the six unit faces exactly.
  EXPECT_NEAR(area, 6.0, 1e-4);
  const double mean_delta = weighted / area;
  std::printf("triangle form-factor sum: worst leaf error %.4g, area-weighted mean %.4g, %zu leaves, %zu links\n",
              worst, mean_delta, sol.leaves().size(), sol.link_count);
  EXPECT_LT(std::fabs(mean_delta), 0.01);
}

// As EveryPatchReachesLeOverOneMinusAlbedo: Le / (1 - a) within 1% on every
// triangle (the test above bounds the sum error that this needs).
TEST(RadiosityMeshFurnace, EveryTriangleReachesLeOverOneMinusAlbedo) {
  const float albedo = 0.5f, le = 1.0f;
  const Scene scene = mesh_furnace_scene("furnace_a05", albedo, le);
  const RadiositySolution sol = solve_or_die(scene, mesh_furnace_options());
  ASSERT_EQ(sol.patch_count(), 12u);
  for (size_t p = 0; p < sol.patch_count(); ++p) EXPECT_NEAR(double(sol.nodes()[p].area), 0.5, 1e-6) << "patch " << p;
  expect_furnace(sol, double(le) / (1.0 - double(albedo)), "triangle furnace");
}

// Radiosity has no transmission yet: a mesh material with Tf is refused, by name.
// Thin sheets transmit diffusely: the furnace's walls with albedo a and
// transmittance t. Inside, nothing changes (Le / (1 - a)); the outside of a convex
// box sees no other wall, so a wall's back leaves t E_in / pi = t Le / (1 - a).
// The back carries the form-factor sum's error delta undamped (E_in = pi L_in
// (1 + delta)); the triangle walls' per-patch delta reaches ~1.3% at this eps
// (FormFactorsOfATriangleBoxSumToOne), so 2%; inside it is damped by a, so 1%.
TEST(RadiosityMeshFurnace, TransmittingWallsLeakTheirTransmittanceOutside) {
  const float albedo = 0.5f, le = 1.0f, transmittance = 0.3f;
  const Scene scene = mesh_furnace_scene("furnace_t03", albedo, le, transmittance);
  const RadiositySolution sol = solve_or_die(scene, mesh_furnace_options());
  ASSERT_EQ(sol.patch_count(), 12u);
  const double inside = double(le) / (1.0 - double(albedo));
  for (size_t p = 0; p < sol.patch_count(); ++p) {
    EXPECT_NEAR(double(sol.patch_radiance(p, 0).mean()), inside, 0.01 * inside) << "patch " << p;
    EXPECT_NEAR(double(sol.patch_radiance(p, 1).mean()), double(transmittance) * inside, 0.02 * double(transmittance) * inside)
        << "patch " << p;
  }
}

TEST(RadiosityScene, RefusesAbsurdOptions) {
  const Scene scene = parse_or_die(furnace_scene(0.5f, 1.0f, 8));
  auto rs = RenderScene::build(scene);
  ASSERT_TRUE(rs.is_ok()) << rs.message();
  Stats stats;
  RadiosityOptions o;
  o.eps = -1;
  EXPECT_FALSE(solve_radiosity(scene, o, stats).is_ok());
  o = RadiosityOptions{};
  o.max_depth = 100;
  EXPECT_FALSE(solve_radiosity(scene, o, stats).is_ok());
  o = RadiosityOptions{};
  o.visibility_rays = -3;
  EXPECT_FALSE(solve_radiosity(scene, o, stats).is_ok());
}

// Mean absolute error of `img` against `ref`, relative to the reference's mean.
double relative_mean_abs_error(const Image& img, const Image& ref) {
  double err = 0, sum = 0;
  for (size_t i = 0; i < ref.pixels().size(); ++i) {
    err += std::fabs(double(img.pixels()[i].mean()) - double(ref.pixels()[i].mean()));
    sum += double(ref.pixels()[i].mean());
  }
  return err / sum;
}

// A path-traced reference and its own noise in the measure of
// relative_mean_abs_error: E|noise| ~ sqrt(2/pi) * sigma per pixel, over the image mean.
struct PathReference {
  Image image;
  double noise = 0;
};

Result<PathReference> path_reference(const RenderScene& rs, const SceneCamera& camera, int spp, int width,
                                     int height) {
  PathTracerOptions po;
  po.spp = spp;
  po.width = width;
  po.height = height;
  po.progress = false;
  Image variance;
  po.variance_out = &variance;
  Stats stats;
  auto image = render_path(rs, camera, po, stats);
  if (!image) return image.status();
  PathReference ref{std::move(image).value(), 0.0};
  double ref_sum = 0;
  for (size_t i = 0; i < ref.image.pixels().size(); ++i) {
    ref.noise += std::sqrt(2.0 / kPiD * double(variance.pixels()[i].mean()));
    ref_sum += double(ref.image.pixels()[i].mean());
  }
  ref.noise /= ref_sum;
  return ref;
}

// The preview (32x32 sub-pixel rays per pixel, so that pixels on the light's edge
// get the reference's coverage) against the path tracer at 1024 spp.
TEST(RadiosityCornell, PreviewApproachesThePathTracerAsEpsFalls) {
  auto scene = load_scene(std::string(LOOM_SOURCE_DIR) + "/assets/scenes/cornell_box.json");
  ASSERT_TRUE(scene.is_ok()) << scene.message();
  auto rs = RenderScene::build(*scene);
  ASSERT_TRUE(rs.is_ok()) << rs.message();
  constexpr int kSize = 32;
  auto ref = path_reference(*rs, scene->camera, 1024, kSize, kSize);
  ASSERT_TRUE(ref.is_ok()) << ref.message();
  const double noise = ref->noise;

  double previous = 1e30;
  for (const double eps : {4e-3, 5e-4, 3e-5}) {
    RadiosityOptions o;
    o.eps = eps;
    o.visibility_rays = 8;
    Stats rstats;
    auto sol = solve_radiosity(*scene, o, rstats);
    ASSERT_TRUE(sol.is_ok()) << sol.message();
    const Image preview = render_radiosity_preview(*sol, scene->camera, kSize, kSize, 32).value();
    const double err = relative_mean_abs_error(preview, ref->image);
    std::printf("eps %.1e: %zu links, %zu leaves, %d sweeps, %.2f s, relative mean abs error %.4f (reference noise %.4f)\n",
                eps, sol->link_count, sol->leaves().size(), sol->iterations, sol->solve_seconds, err, noise);
    // The solver is deterministic for a seed and the reference is fixed, so the
    // ordering is not a matter of chance; each eps step cuts the gap by >= 5%.
    EXPECT_LT(err, 0.95 * previous) << "eps " << eps;
    previous = err;
  }
  // An exact solution would still differ from the reference by its noise, E|n| =
  // `noise` (Gaussian per pixel). Allow 1.5% of the image mean beyond that for the
  // flat shading and the disk approximation at the finest eps.
  EXPECT_LT(previous, noise + 0.015);
}


// The simple room: seven quads, the OBJ cube (12 triangles, its MTL's "oak") and
// the PLY column (12 triangles, the scene's "plaster") solve, every patch's
// radiance is finite and non-negative, every lit face of the cube and the column
// is lit, and the preview approaches the path tracer (32x24, 512 spp) as eps falls.
TEST(RadiosityRoom, SimpleRoomWithMeshesSolvesAndMatchesThePathTracer) {
  auto scene = load_scene(std::string(LOOM_SOURCE_DIR) + "/assets/scenes/simple_room.json");
  ASSERT_TRUE(scene.is_ok()) << scene.message();
  auto rs = RenderScene::build(*scene);
  ASSERT_TRUE(rs.is_ok()) << rs.message();
  RadiosityOptions o;
  o.eps = 1e-5;
  o.visibility_rays = 8;
  Stats rstats;
  auto sol = solve_radiosity(*scene, o, rstats);
  ASSERT_TRUE(sol.is_ok()) << sol.message();
  // 7 quads, the ceiling cut in five around the lamp's outline 0.01 under it
  // (renderer/radiosity/contacts.h), and the meshes' 12 + 12 triangles.
  ASSERT_EQ(sol->patch_count(), 11u + 12u + 12u);
  for (size_t p = 0; p < sol->patch_count(); ++p) {
    const RadiositySolution::Node& n = sol->nodes()[p];
    EXPECT_EQ(n.triangle, p >= 11) << "patch " << p;
    for (int side = 0; side < 2; ++side) {
      const Rgb l = sol->patch_radiance(p, side);
      for (int c = 0; c < 3; ++c) EXPECT_TRUE(std::isfinite(l[c]) && l[c] >= 0) << "patch " << p << " side " << side;
    }
    // Mesh faces are outward (their winding); all but the bottoms (on the floor,
    // front facing down) see the panel or the lit room.
    if (p >= 11) {
      EXPECT_EQ(n.emitted_exitance.max_component(), 0.0f) << "patch " << p;
      if (n.normal.y > -0.5f) {
        const Rgb l = sol->patch_radiance(p, 0);
        EXPECT_GT(std::min({l.r, l.g, l.b}), 0.0f) << "patch " << p;
      }
    }
  }
  // The cube's faces take the MTL's oak, the column's the scene's plaster.
  EXPECT_NEAR(sol->nodes()[11].albedo.r, 0.60f, 1e-6f);
  EXPECT_NEAR(sol->nodes()[23].albedo.r, 0.75f, 1e-6f);

  constexpr int kWidth = 32, kHeight = 24;
  auto ref = path_reference(*rs, scene->camera, 512, kWidth, kHeight);
  ASSERT_TRUE(ref.is_ok()) << ref.message();
  const double noise = ref->noise;
  // A coarse solution first: the finer one must be closer (deterministic, as above).
  RadiosityOptions coarse = o;
  coarse.eps = 2e-4;
  auto coarse_sol = solve_radiosity(*scene, coarse, rstats);
  ASSERT_TRUE(coarse_sol.is_ok()) << coarse_sol.message();
  const double coarse_err =
      relative_mean_abs_error(render_radiosity_preview(*coarse_sol, scene->camera, kWidth, kHeight, 8).value(), ref->image);
  const Image preview = render_radiosity_preview(*sol, scene->camera, kWidth, kHeight, 8).value();
  const double err = relative_mean_abs_error(preview, ref->image);
  std::printf("simple room: %zu patches, %zu links, %zu leaves, %d sweeps, %.2f s, relative mean abs error %.4f "
              "(eps 2e-4: %.4f; reference noise %.4f)\n",
              sol->patch_count(), sol->link_count, sol->leaves().size(), sol->iterations, sol->solve_seconds, err,
              coarse_err, noise);
  EXPECT_LT(err, 0.95 * coarse_err);
  // Measured: 0.078 at eps 2e-4, 0.043 at 1e-5, noise 0.020. Allow 3% of the image
  // mean beyond the noise for flat shading of large leaves at 32x24 and the disk
  // approximation (the Cornell box above needs 1.5% at eps 3e-5 and 32x32).
  EXPECT_LT(err, noise + 0.03);
}

}  // namespace
}  // namespace loom::render

namespace loom::render {
namespace {

// The furnace once more, each wall tessellated into 12 x 12 squares (1728 mesh
// triangles, albedo 0.5, Le 1), solved with clustering: links start from the
// root cluster's self-link instead of all 3 million patch pairs. Energy is
// conserved and the mean reaches Le / (1 - a) = 2 (measured: 2.0137, power in
// / out 1.007 at eps 1e-4; bound 1%, the visibility rays' noise); single leaves
// along the box's edges, which receive point transfers from clusters on the
// adjacent face, err by up to 18% (measured; the near field of a point
// transfer, docs: README "Radiosity"), so each leaf within 25%.
TEST(RadiosityClusters, TessellatedFurnaceConservesEnergy) {
  const std::string dir = ::testing::TempDir();
  const int k = 12;
  {
    std::ofstream obj(dir + "/tessellated.obj");
    obj << "mtllib tessellated.mtl\nusemtl wall\n";
    // Each face: origin and two edges whose cross product points into the box.
    const std::array<std::array<Vec3, 3>, 6> faces = {{{Vec3(0, 0, 0), Vec3(0, 0, 1), Vec3(1, 0, 0)},
                                                        {Vec3(0, 1, 0), Vec3(1, 0, 0), Vec3(0, 0, 1)},
                                                        {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0)},
                                                        {Vec3(0, 0, 1), Vec3(0, 1, 0), Vec3(1, 0, 0)},
                                                        {Vec3(0, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1)},
                                                        {Vec3(1, 0, 0), Vec3(0, 0, 1), Vec3(0, 1, 0)}}};
    int v = 1;
    for (const auto& f : faces)
      for (int i = 0; i < k; ++i)
        for (int j = 0; j < k; ++j) {
          const Vec3 p0 = f[0] + f[1] * (float(i) / k) + f[2] * (float(j) / k);
          const Vec3 p1 = p0 + f[1] * (1.0f / k), p2 = p1 + f[2] * (1.0f / k), p3 = p0 + f[2] * (1.0f / k);
          for (const Vec3& p : {p0, p1, p2, p3}) obj << "v " << p.x << " " << p.y << " " << p.z << "\n";
          obj << "f " << v << " " << v + 1 << " " << v + 2 << "\nf " << v << " " << v + 2 << " " << v + 3 << "\n";
          v += 4;
        }
    std::ofstream mtl(dir + "/tessellated.mtl");
    mtl << "newmtl wall\nKd 0.5\nKe 1\n";
  }
  auto scene = parse_scene(R"({"camera": {"eye": [0.5, 0.5, 0.5], "look_at": [0.9, 0.6, 0.7]},
                               "objects": [{"type": "mesh", "file": "tessellated.obj"}]})",
                           "tessellated.json", dir);
  ASSERT_TRUE(scene.is_ok()) << scene.message();
  RadiosityOptions o;
  o.eps = 1e-4;
  o.clustering = ClusteringRule::kOn;
  Stats stats;
  auto sol = solve_radiosity(*scene, o, stats);
  ASSERT_TRUE(sol.is_ok()) << sol.message();
  ASSERT_EQ(sol->patch_count(), size_t(12 * k * k));
  double mean = 0, area = 0, worst = 0;
  for (const RadiosityLeaf& l : sol->leaves()) {
    const double r = double(l.radiance_front.mean());
    ASSERT_TRUE(std::isfinite(r));
    worst = std::max(worst, std::fabs(r / 2.0 - 1.0));
    mean += r * double(l.area);
    area += double(l.area);
  }
  mean /= area;
  const double in = stats.json()["radiosity"]["power"]["incoming_w"].get<double>();
  const double out = stats.json()["radiosity"]["power"]["outgoing_w"].get<double>();
  std::printf("clustered furnace: %zu clusters, %zu patch links + %zu cluster links (all pairs: %zu), mean %.4f, "
              "worst leaf %.3f, power in/out %.4f\n",
              sol->cluster_count, sol->link_count, sol->cluster_link_count, sol->patch_count() * sol->patch_count(),
              mean, worst, in / out);
  EXPECT_NEAR(mean, 2.0, 0.02);
  EXPECT_NEAR(in / out, 1.0, 0.01);
  EXPECT_LT(worst, 0.25);
  EXPECT_GT(sol->cluster_link_count, 0u);
  EXPECT_LT(sol->link_count + sol->cluster_link_count, sol->patch_count() * sol->patch_count() / 4);
}

// The preview renders through the film like the other methods: the same bytes
// on one thread and on four, and a stop before it starts is a stop (the
// preview used to ignore --threads and Ctrl-C).
TEST(RadiosityPreview, SameImageOnAnyThreadCountAndStopsOnInterrupt) {
  auto scene = load_scene(std::string(LOOM_SOURCE_DIR) + "/assets/scenes/cornell_box.json");
  ASSERT_TRUE(scene.is_ok()) << scene.message();
  RadiosityOptions o;
  o.eps = 1e-2;
  Stats stats;
  auto sol = solve_radiosity(*scene, o, stats);
  ASSERT_TRUE(sol.is_ok()) << sol.message();
  auto one = render_radiosity_preview(*sol, scene->camera, 48, 40, 2, 1);
  auto four = render_radiosity_preview(*sol, scene->camera, 48, 40, 2, 4);
  ASSERT_TRUE(one.is_ok()) << one.message();
  ASSERT_TRUE(four.is_ok()) << four.message();
  double sum = 0;
  for (size_t i = 0; i < one->pixels().size(); ++i) {
    ASSERT_EQ(one->pixels()[i].r, four->pixels()[i].r) << "pixel " << i;
    ASSERT_EQ(one->pixels()[i].g, four->pixels()[i].g) << "pixel " << i;
    ASSERT_EQ(one->pixels()[i].b, four->pixels()[i].b) << "pixel " << i;
    sum += double(one->pixels()[i].mean());
  }
  EXPECT_GT(sum, 0.0);
  EXPECT_FALSE(render_radiosity_preview(*sol, scene->camera, 48, 40, 2, kMaxThreads + 1).is_ok());
  request_interrupt(SIGINT);
  auto stopped = render_radiosity_preview(*sol, scene->camera, 48, 40, 2, 1);
  clear_interrupt();
  ASSERT_FALSE(stopped.is_ok());
  EXPECT_EQ(stopped.message(), interrupted_status().message());
}

}  // namespace
}  // namespace loom::render
