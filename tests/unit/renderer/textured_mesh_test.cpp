// Textured meshes (renderer/textured_mesh.h): the per-triangle map, its
// refusals, and the explicit form it lays out, against the textured quad a
// flat mesh equals and against areas known exactly.
#include "renderer/textured_mesh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "common/embree.h"
#include "common/rng.h"
#include "formats/mesh_io.h"
#include "formats/micro_geometry.h"
#include "formats/pack_cache.h"
#include "renderer/explicit_scene.h"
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
    pack_ok_ = test::run_bake(loom::test::kBakeProgram, fs::path(LOOM_SOURCE_DIR) / "assets" / "samples" / "brick.obj",
                              *dir_ / "brick.btfpack",
                              "--levels 1 --bins 2 --samples 8 --max-replicas 2 --min-replicas 2 --microfacets 64 "
                              "--shadow-rays 1 --form-factor-rays 1 --seed 1 --threads 2 -q",
                              &log) == 0;
    if (!pack_ok_) std::fprintf(stderr, "%s\n", log.c_str());
    loom::test::write_text(*dir_ / "flat.obj", kFlatObj);
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }
  // The wall of the lit-wall tests, as a quad or as the mesh `file` textured
  // with the brick at `repeat`.
  static std::string scene(const std::string& object) {
    return fmt::format(R"({{
      "camera": {{"eye": [0, -0.2, 1.2], "look_at": [0, 0, 0], "up": [0, 1, 0], "fov_y_deg": 50, "width": 48, "height": 36}},
      "materials": {{"lamp": {{"albedo": [0, 0, 0], "emission": [20, 20, 20]}}}},
      "textures": {{"t": {{"pack": "{}"}}}},
      "objects": [{}, {{"type": "quad", "material": "lamp", "vertices": [[-0.15, 1.5, 1.3], [-0.15, 1.2, 1.6], [0.15, 1.2, 1.6], [0.15, 1.5, 1.3]]}}]
    }})",
                       (*dir_ / "brick.btfpack").string(), object);
  }
  static Scene load(const std::string& object) {
    auto s = parse_scene(scene(object), (*dir_ / "scene.json").string(), *dir_);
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

// Proves the methods that cannot take a textured mesh yet say so and write nothing.
TEST_F(TexturedMeshScene, RadiosityAndGatheringRefuseATexturedMesh) {
  ASSERT_TRUE(pack_ok_);
  loom::test::write_text(*dir_ / "mesh.json", scene(R"({"type": "mesh", "file": "flat.obj", "texture": "t", "repeat": [4, 4]})"));
  for (const char* method : {"gather", "radiosity"}) {
    const fs::path out = *dir_ / fmt::format("{}.exr", method);
    const std::string command = fmt::format("'{}' '{}' --method {} -o '{}' -q >'{}.log' 2>&1", loom::test::kRenderProgram.string(),
                                            (*dir_ / "mesh.json").string(), method, out.string(), out.string());
    const int status = std::system(command.c_str());
    EXPECT_NE(status, 0) << method;
    const std::string log = loom::test::read_text(out.string() + ".log");
    EXPECT_NE(log.find("a textured mesh is rendered by --method path"), std::string::npos) << log;
    EXPECT_FALSE(fs::exists(out)) << method;
  }
}

}  // namespace
}  // namespace loom::render
