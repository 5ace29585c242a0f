// Textured meshes (renderer/textured_mesh.h): the per-triangle map, its
// refusals, and the explicit form it lays out, against the textured quad a
// flat mesh equals and against areas known exactly.
#include "renderer/textured_mesh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "common/embree.h"
#include "common/rng.h"
#include "formats/mesh_io.h"
#include "formats/micro_geometry.h"
#include "formats/pack_cache.h"
#include "renderer/explicit_scene.h"
#include "renderer/gather/virtual_tracing.h"
#include "renderer/radiosity/patch_scene.h"
#include "renderer/radiosity/radiosity.h"
#include "common/periodic_tracer.h"
#include "tests/unit/cli_support.h"
#include "tests/unit/renderer/test_scenes.h"

namespace loom::render {
namespace {

namespace fs = std::filesystem;

// Two triangles over the square [-1, 1]^2 of the plane z = 0, texture
// coordinates [0, 1]^2 (the quad (-1,-1) (1,-1) (1,1) (-1,1)'s own).
constexpr const char* kFlatObj =
    "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n";

Mesh flat_mesh(std::vector<Vec2> uvs) {
  Mesh m;
  m.positions = {Vec3(-1, -1, 0), Vec3(1, -1, 0), Vec3(1, 1, 0), Vec3(-1, 1, 0)};
  m.indices = {0, 1, 2, 0, 2, 3};
  m.face_materials = {0, 0};
  m.materials.resize(1);
  m.corner_uvs = std::move(uvs);
  return m;
}

// Proves every malformed textured mesh is refused with one sentence naming
// the file and the triangle, and a good one maps its corners exactly.
TEST(TexturedMesh, RefusesMalformedTextureCoordinates) {
  const std::vector<Vec2> good = {{0, 0}, {1, 0}, {1, 1}, {0, 0}, {1, 1}, {0, 1}};
  auto ok = map_textured_mesh(flat_mesh(good), 4, 4, "flat.obj");
  ASSERT_TRUE(ok) << ok.message();
  ASSERT_EQ(ok->size(), 2u);
  const TexturedTriangle& t = (*ok)[0];
  EXPECT_NEAR(t.tile_size, 0.5f, 1e-6f);
  const Vec3 corner = t.world_from_texture(Vec3(4, 4, 0.5f));
  EXPECT_NEAR(corner.x, 1.0f, 1e-5f);
  EXPECT_NEAR(corner.y, 1.0f, 1e-5f);
  EXPECT_NEAR(corner.z, 0.25f, 1e-5f);  // half a tile of height, a tile being 0.5 wide

  struct Case {
    std::vector<Vec2> uvs;
    const char* words;
  };
  const float nan = std::nanf("");
  const std::vector<Case> cases = {
      {{}, "triangle 0 has no texture coordinates"},
      {{{0, 0}, {1, 0}, {1, 1}, {0, 0}, {nan, 1}, {0, 1}}, "triangle 1 has a non-finite texture coordinate"},
      {{{0, 0}, {1, 0}, {2, 0}, {0, 0}, {1, 1}, {0, 1}}, "triangle 0's texture coordinates have no area"},
      {{{0, 0}, {0, 1}, {1, 1}, {0, 0}, {1, 1}, {0, 1}}, "triangle 0's texture coordinates are mirrored"},
      {{{0, 0}, {1, 0}, {1, 1}, {0, 0}, {1, 1}, {0, 10}}, "triangle 1's texture map is stretched"},
  };
  for (const Case& c : cases) {
    auto bad = map_textured_mesh(flat_mesh(c.uvs), 1, 1, "flat.obj");
    ASSERT_FALSE(bad) << c.words;
    EXPECT_NE(bad.message().find("flat.obj: "), std::string::npos) << bad.message();
    EXPECT_NE(bad.message().find(c.words), std::string::npos) << bad.message();
  }
}

class TexturedMeshScene : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::path(::testing::TempDir()) / fmt::format("loom_textured_mesh_{}", ::getpid()));
    fs::create_directories(*dir_);
    std::string log;
    for (const char* name : {"brick", "wicker"}) {
      pack_ok_ = test::run_bake(loom::test::kBakeProgram,
                                fs::path(LOOM_SOURCE_DIR) / "assets" / "samples" / (std::string(name) + ".obj"),
                                *dir_ / (std::string(name) + ".btfpack"),
                                "--levels 1 --bins 2 --samples 8 --max-replicas 2 --min-replicas 2 --microfacets 64 "
                                "--shadow-rays 1 --form-factor-rays 1 --seed 1 --threads 2 -q",
                                &log) == 0;
      if (!pack_ok_) break;
    }
    if (!pack_ok_) std::fprintf(stderr, "%s\n", log.c_str());
    loom::test::write_text(*dir_ / "flat.obj", kFlatObj);
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }
  // The wall of the lit-wall tests, as a quad or as the mesh `file` textured
  // with the brick at `repeat`.
  static std::string scene(const std::string& object, const std::string& pack = "brick") {
    return fmt::format(R"({{
      "camera": {{"eye": [0, -0.2, 1.2], "look_at": [0, 0, 0], "up": [0, 1, 0], "fov_y_deg": 50, "width": 48, "height": 36}},
      "materials": {{"lamp": {{"albedo": [0, 0, 0], "emission": [20, 20, 20]}}}},
      "textures": {{"t": {{"pack": "{}"}}}},
      "objects": [{}, {{"type": "quad", "material": "lamp", "vertices": [[-0.15, 1.5, 1.3], [-0.15, 1.2, 1.6], [0.15, 1.2, 1.6], [0.15, 1.5, 1.3]]}}]
    }})",
                       (*dir_ / (pack + ".btfpack")).string(), object);
  }
  static Scene load(const std::string& object, const std::string& pack = "brick") {
    auto s = parse_scene(scene(object, pack), (*dir_ / "scene.json").string(), *dir_);
    EXPECT_TRUE(s) << s.message();
    return s ? std::move(s).value() : Scene{};
  }
  static inline fs::path* dir_ = nullptr;
  static inline bool pack_ok_ = false;
};

double area(const Mesh& m) {
  double a = 0;
  for (size_t f = 0; f < m.triangle_count(); ++f) {
    const Vec3 p = m.positions[m.indices[3 * f]], q = m.positions[m.indices[3 * f + 1]],
               r = m.positions[m.indices[3 * f + 2]];
    a += 0.5 * double(length(cross(q - p, r - p)));
  }
  return a;
}

// Proves a flat mesh of two triangles lays out the very surface of the
// textured quad it equals: the same area, and every ray meets it at the same
// distance (the diagonal only cuts micro-triangles in two).
TEST_F(TexturedMeshScene, FlatMeshIsTheTexturedQuadsExplicitForm) {
  ASSERT_TRUE(pack_ok_);
  const Scene quad = load(R"({"type": "quad", "texture": "t", "repeat": [4, 4], "vertices": [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]})");
  const Scene mesh = load(R"({"type": "mesh", "file": "flat.obj", "texture": "t", "repeat": [4, 4]})");
  auto a = build_explicit_mesh(quad);
  auto b = build_explicit_mesh(mesh);
  ASSERT_TRUE(a) << a.message();
  ASSERT_TRUE(b) << b.message();
  EXPECT_NEAR(area(*b), area(*a), 1e-5 * area(*a));
  auto device = RayDevice::create();
  ASSERT_TRUE(device) << device.message();
  RayScene ra(*device), rb(*device);
  ASSERT_TRUE(ra.add_triangles(a->positions, a->indices));
  ASSERT_TRUE(rb.add_triangles(b->positions, b->indices));
  ASSERT_TRUE(ra.commit());
  ASSERT_TRUE(rb.commit());
  Rng rng(3);
  int hits = 0, same = 0;
  for (int k = 0; k < 4000; ++k) {
    Ray ray;
    ray.origin = Vec3(2 * rng.uniform() - 1, 2 * rng.uniform() - 1, 1);
    ray.dir = normalize(Vec3(0.4f * (rng.uniform() - 0.5f), 0.4f * (rng.uniform() - 0.5f), -1));
    const Hit ha = ra.intersect(ray), hb = rb.intersect(ray);
    if (!ha.valid()) continue;
    ++hits;
    if (hb.valid() && std::fabs(ha.t - hb.t) <= 1e-5f) ++same;
  }
  std::printf("flat textured mesh against the quad: %zu / %zu triangles, %d of %d rays at the same distance\n",
              b->triangle_count(), a->triangle_count(), same, hits);
  EXPECT_GT(hits, 3000);
  EXPECT_EQ(same, hits);
}

// Proves the map is the triangle's own wherever its texture coordinates lie:
// the same square with its texture coordinates turned by atan(1/3) and offset,
// spanned by the lattice vectors (3, 1) and (-1, 3), a conformal map (the
// micro-geometry scaled by the tile size s = 2 / sqrt(10) in every direction)
// over a fundamental domain of 10 whole periods, cut through tiles
// everywhere: its explicit area is the sample's area per tile times 10 s^2,
// as the periodic pieces cut off on one side are the ones laid on the other.
TEST_F(TexturedMeshScene, TurnedTextureCoordinatesLayTheSampleByArea) {
  ASSERT_TRUE(pack_ok_);
  auto uv = [&](float x, float y) { return fmt::format("vt {} {}\n", 0.3f + x, 0.2f + y); };
  loom::test::write_text(*dir_ / "turned.obj", "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n" + uv(0, 0) + uv(3, 1) +
                                                   uv(2, 4) + uv(-1, 3) + "f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n");
  const Scene mesh = load(R"({"type": "mesh", "file": "turned.obj", "texture": "t"})");
  auto b = build_explicit_mesh(mesh);
  ASSERT_TRUE(b) << b.message();
  // The sample's own area per tile, from the pack.
  PackCache cache;
  auto pack = cache.open(*dir_ / "brick.btfpack");
  ASSERT_TRUE(pack) << pack.message();
  auto micro = read_micro_geometry(**pack);
  ASSERT_TRUE(micro) << micro.message();
  const double expected = area(*micro) * 10 * (4.0 / 10);
  const double lamp = 0.3 * std::hypot(0.3, 0.3);  // the lamp quad, 0.3 by 0.3 sqrt(2)
  std::printf("turned texture coordinates: explicit area %.6f, expected %.6f\n", area(*b) - lamp, expected);
  EXPECT_NEAR(area(*b) - lamp, expected, 1e-5 * expected);
}

// Proves texture coordinates finite but absurdly far apart (1e15 tiles a side)
// are refused by the explicit form's size, before anything is laid out.
TEST_F(TexturedMeshScene, HugeTextureCoordinatesAreRefusedBySize) {
  ASSERT_TRUE(pack_ok_);
  loom::test::write_text(*dir_ / "huge.obj", "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1e15 0\n"
                                                 "vt 1e15 1e15\nvt 0 1e15\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n");
  auto b = build_explicit_mesh(load(R"({"type": "mesh", "file": "huge.obj", "texture": "t"})"));
  ASSERT_FALSE(b);
  EXPECT_NE(b.message().find("/objects/0: the explicit form could have up to"), std::string::npos) << b.message();
}

// Ray parameter where a ray from inside the annulus r_in <= |xz| <= r_out
// leaves it (infinite if it never does).
float leave_annulus(const Ray& ray, float r_in, float r_out) {
  const float ox = ray.origin.x, oz = ray.origin.z, dx = ray.dir.x, dz = ray.dir.z;
  const float a = dx * dx + dz * dz, b = 2 * (ox * dx + oz * dz);
  if (!(a > 0)) return std::numeric_limits<float>::infinity();
  float best = std::numeric_limits<float>::infinity();
  for (const float r : {r_in, r_out}) {
    const float c = ox * ox + oz * oz - r * r, disc = b * b - 4 * a * c;
    if (disc < 0) continue;
    for (const float t : {(-b - std::sqrt(disc)) / (2 * a), (-b + std::sqrt(disc)) / (2 * a)})
      if (t > 1e-6f) best = std::min(best, t);
  }
  return best;
}

// Proves virtual ray tracing over a curved mesh meets the micro-geometry its
// explicit form lays, walking across triangles: a 16-sided cylinder (22.5
// degrees between neighbouring triangles, the map's frame jumping by as much,
// its UV seam's two copies of each vertex apart by rounding), rays from all
// around it at random against the explicit form's first hit, then occlusion
// rays from the hits at grazing angles on the side they were seen from,
// against the explicit form out to where they leave the cylinder's shell;
// and a ray through a hole must go on past the near wall (not meet its base
// triangles again). Measured: brick 100% / 100%, wicker 98.8% of the hits and
// 99.2% of the occlusion rays agree (the rest in the wedges where
// neighbouring triangles' prisms open apart, docs/design.md §2.6). Before the
// continuation past every crossed slab, 173 of 239 wicker rays through holes
// met the near wall again and traced it twice (its cylinder gathered 9% dark).
TEST_F(TexturedMeshScene, VirtualRaysOverACurvedMeshMeetItsExplicitForm) {
  ASSERT_TRUE(pack_ok_);
  constexpr int kSegments = 16;
  constexpr float kR = 0.5f, kH = 1.5f;
  loom::test::write_text(*dir_ / "cylinder.obj", test::cylinder_obj(kSegments, 1, kR, kH, 0));
  for (const char* sample : {"brick", "wicker"}) {
  SCOPED_TRACE(sample);
  const Scene scene = load(R"({"type": "mesh", "file": "cylinder.obj", "texture": "t", "repeat": [16, 8]})", sample);
  auto textures = open_radiosity_textures(scene, false);
  ASSERT_TRUE(textures) << textures.message();
  RadiosityOptions options;
  auto patches = make_initial_patches(scene, options, **textures, "cylinder");
  ASSERT_TRUE(patches) << patches.message();
  auto patch_scene = PatchScene::build(*patches, *textures);
  ASSERT_TRUE(patch_scene) << patch_scene.message();
  const PatchScene& ps = **patch_scene;
  const PackReader& pack = *(*textures)->list[0]->pack;
  auto micro_mesh = read_micro_geometry(pack);
  ASSERT_TRUE(micro_mesh) << micro_mesh.message();
  auto micro = PeriodicTracer::build(micro_mesh->positions, micro_mesh->indices, pack.header().z_min,
                                     pack.header().z_max);
  ASSERT_TRUE(micro) << micro.message();
  auto explicit_mesh = build_explicit_mesh(scene);
  ASSERT_TRUE(explicit_mesh) << explicit_mesh.message();
  auto device = RayDevice::create();
  ASSERT_TRUE(device) << device.message();
  RayScene explicit_rays(*device);
  ASSERT_TRUE(explicit_rays.add_triangles(explicit_mesh->positions, explicit_mesh->indices));
  ASSERT_TRUE(explicit_rays.commit());
  // The shell the micro-geometry fills: from the facets' inner radius plus
  // z_min tiles to the corners' radius plus z_max tiles (a tile 2 pi r / 16 wide).
  const float tile = 2 * kPi * kR / 16;
  const float r_in = kR * std::cos(kPi / kSegments) + std::min(pack.header().z_min, 0.0f) * tile - 1e-3f;
  const float r_out = kR + pack.header().z_max * tile + 1e-3f;
  Rng rng(11);
  int hits = 0, hits_agree = 0, shadow = 0, shadow_agree = 0, through = 0, twice = 0;
  for (int k = 0; k < 3000; ++k) {
    const float az = 2 * kPi * rng.uniform(), y = 0.3f + 0.9f * rng.uniform();
    const float target_az = az + (rng.uniform() - 0.5f) * 2.0f, target_y = 0.3f + 0.9f * rng.uniform();
    Ray ray;
    ray.origin = Vec3(3 * std::cos(az), y, 3 * std::sin(az));
    ray.dir = normalize(Vec3(kR * std::cos(target_az), target_y, kR * std::sin(target_az)) - ray.origin);
    const Hit base = ps.rays().intersect(ray);
    if (!base.valid()) continue;
    const uint32_t patch = ps.patch_of(base);
    ASSERT_NE(ps.textured_triangle(patch), nullptr);
    const Hit truth = explicit_rays.intersect(ray);
    if (!truth.valid()) continue;
    const Vec3 p = ray.origin + ray.dir * truth.t;
    // Hits through a hole, beyond the shell (on the cylinder's far side, say), are not compared.
    const VirtualHit v = trace_virtual(TriangleSlab{ps, patch}, *micro, ray);
    if (v.end == TraceEnd::kExitBack) {
      // Through a hole: the ray goes on from v.t and must not meet the near
      // wall's base triangles again (their micro-geometry traced twice).
      ++through;
      Ray next = ray;
      next.tmin = v.t + 1e-5f;
      const Hit again = ps.rays().intersect(next);
      if (again.valid() && again.t < base.t + 0.1f) ++twice;
    }
    if (std::hypot(p.x, p.z) > r_out || std::hypot(p.x, p.z) < r_in || truth.t > base.t + 0.1f) continue;
    ++hits;
    if (v.end != TraceEnd::kHit || std::fabs(v.t - truth.t) > 1e-3f) continue;
    ++hits_agree;
    // An occlusion ray from the hit, on the side it was seen from.
    Vec3 n = normalize(truth.ng);
    if (dot(n, ray.dir) > 0) n = -n;
    // Grazing, where the walk matters: 0 to 30 degrees above the micro-surface.
    const Frame frame = Frame::from_normal(n);
    const float phi = 2 * kPi * rng.uniform(), elevation = kPi / 6 * rng.uniform();
    const Vec3 w = frame.s * (std::cos(elevation) * std::cos(phi)) + frame.t * (std::cos(elevation) * std::sin(phi)) +
                   n * std::sin(elevation);
    Ray occ{p + n * 1e-4f, w, 0, 0};
    occ.tmax = leave_annulus(occ, r_in, r_out);
    if (!std::isfinite(occ.tmax)) continue;
    ++shadow;
    const bool blocked = explicit_rays.occluded(occ);
    // As the gatherer starts it: off the virtual hit's micro-surface, in
    // its triangle's local coordinates.
    const TriangleSlab at{ps, v.patch};
    const Vec3 d = normalize(at.to_texture(v.point + w) - at.to_texture(v.point));
    const Vec3 start = v.tile_point + v.tile_normal * ((dot(v.tile_normal, d) >= 0 ? 1.0f : -1.0f) * micro->epsilon());
    const MeshWalk walk = walk_mesh(ps, v.patch, *micro, at.to_world(start), w, true, &start);
    const bool walk_blocked = walk.end == TraceEnd::kHit || walk.end == TraceEnd::kLost;
    if (blocked == walk_blocked) ++shadow_agree;
  }
  std::printf("curved %s mesh: %d of %d hits at the explicit form's distance, %d of %d occlusion rays agree; %d of "
              "%d rays through holes met the near wall again\n",
              sample, hits_agree, hits, shadow_agree, shadow, twice, through);
  EXPECT_EQ(twice, 0);
  EXPECT_GT(hits, 1000);
  EXPECT_GT(double(hits_agree), 0.98 * hits);
  EXPECT_GT(double(shadow_agree), 0.98 * shadow);
  }
}

// Proves every method refuses every malformed textured mesh with one
// sentence naming the scene, the object, the mesh file and the triangle, a
// non-zero exit, and no image written.
TEST_F(TexturedMeshScene, EveryMethodRefusesAMalformedTexturedMesh) {
  ASSERT_TRUE(pack_ok_);
  struct Case {
    const char* name;
    std::string obj;
    const char* words;
  };
  const std::string square = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n";
  const std::vector<Case> cases = {
      {"no_uvs", square + "f 1 2 3\nf 1 3 4\n", "triangle 0 has no texture coordinates"},
      {"nan_uv", square + "vt 0 0\nvt 1 0\nvt 1 1\nvt nan 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n",
       "line 8: texture coordinate 4 has a value 'nan' that is not a finite number"},
      {"flat_uv", square + "vt 0 0\nvt 1 0\nvt 2 0\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n",
       "triangle 0's texture coordinates have no area"},
      {"mirrored", square + "vt 0 0\nvt 0 1\nvt 1 1\nvt 1 0\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n",
       "triangle 0's texture coordinates are mirrored"},
      {"stretched", square + "vt 0 0\nvt 1 0\nvt 1 0.05\nvt 0 0.05\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n",
       "texture map is stretched"},
  };
  for (const Case& c : cases) {
    const fs::path obj = *dir_ / fmt::format("{}.obj", c.name);
    loom::test::write_text(obj, c.obj);
    const fs::path json = *dir_ / fmt::format("{}.json", c.name);
    loom::test::write_text(json, scene(fmt::format(R"({{"type": "mesh", "file": "{}", "texture": "t", "repeat": [4, 4]}})",
                                                   obj.filename().string())));
    for (const char* method : {"gather", "radiosity", "path"}) {
      SCOPED_TRACE(fmt::format("{} by {}", c.name, method));
      const fs::path out = *dir_ / fmt::format("{}_{}.exr", c.name, method);
      const std::string command =
          fmt::format("'{}' '{}' --method {} -o '{}' -q >'{}.log' 2>&1", loom::test::kRenderProgram.string(),
                      json.string(), method, out.string(), out.string());
      EXPECT_NE(std::system(command.c_str()), 0);
      const std::string log = loom::test::read_text(out.string() + ".log");
      EXPECT_NE(log.find(obj.filename().string() + ": "), std::string::npos) << log;
      EXPECT_NE(log.find(c.words), std::string::npos) << log;
      EXPECT_NE(log.find("/objects/0"), std::string::npos) << log;
      EXPECT_FALSE(fs::exists(out));
    }
  }
}

}  // namespace
}  // namespace loom::render
