// Mesh loaders and the OBJ writer: known small meshes load with the right
// counts and materials, written meshes come back bit for bit, and corrupt files
// (missing, NaN, bad indices, truncated or flipped at every byte) give an error
// that names the file, never a crash.
#include "formats/mesh_io.h"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <fstream>
#include <limits>
#include <string>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "common/atomic_file.h"

namespace loom {
namespace {

namespace fs = std::filesystem;

// A fresh folder for the running test.
fs::path test_folder() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  fs::path dir = fs::path(::testing::TempDir()) /
                 fmt::format("loom_mesh_{}_{}_{}", info->test_suite_name(), info->name(), ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// Replaces a file. It is removed first: ext4 flushes a file truncated in place
// to disk on close, which would make the byte sweeps below take a minute.
void write_bytes(const fs::path& path, std::string_view bytes) {
  std::error_code ec;
  fs::remove(path, ec);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(out.good()) << path;
}

// A mesh a loader returned is usable: every index and material in range, all finite.
void expect_consistent(const Mesh& mesh) {
  ASSERT_EQ(mesh.indices.size() % 3, 0u);
  ASSERT_EQ(mesh.face_materials.size(), mesh.triangle_count());
  EXPECT_GT(mesh.triangle_count(), 0u);
  for (uint32_t i : mesh.indices) ASSERT_LT(i, mesh.positions.size());
  for (uint32_t m : mesh.face_materials) ASSERT_LT(m, mesh.materials.size());
  for (const Vec3& p : mesh.positions) ASSERT_TRUE(is_finite(p));
}

// Expects an error whose sentence names the file and contains `words`.
template <typename R>
void expect_error(const R& result, const fs::path& path, std::string_view words) {
  ASSERT_FALSE(result.is_ok()) << "loaded " << path;
  EXPECT_NE(result.message().find(path.filename().string()), std::string::npos) << result.message();
  EXPECT_NE(result.message().find(words), std::string::npos)
      << "expected '" << words << "' in: " << result.message();
}

// ---------------------------------------------------------------------------
// OBJ

constexpr std::string_view kCubeMtl =
    "# two materials\n"
    "newmtl red\n"
    "Kd 0.8 0.1 0.1\n"
    "\n"
    "newmtl light\n"
    "Kd 0.5\n"
    "Ke 10 10 12.5\n"
    "Tf 0.1 0.2 0.3\n";

// A unit cube of quads (3 red, 3 light), one triangle before any usemtl and one
// pentagon.
constexpr std::string_view kCubeObj =
    "# cube\n"
    "mtllib cube.mtl\n"
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n"
    "v 0 0 1\nv 1 0 1\nv 0 1 1\nv 1 1 1\n"
    "v 2 0 0\n"
    "f 1 2 9\n"
    "usemtl red\n"
    "f 1 3 4 2\n"
    "f 5/1 6/1 8/1 7/1\n"
    "f 1//1 2//1 6//1 5//1\n"
    "usemtl light\n"
    "f 3 7 8 4\n"
    "f -9 -5 -3 -7\n"  // 1 5 7 3
    "f 2 4 8 6\n"
    "f 1 2 9 4 3\n";

TEST(MeshObj, LoadsQuadsAndMaterials) {
  const fs::path dir = test_folder();
  write_bytes(dir / "cube.mtl", kCubeMtl);
  write_bytes(dir / "cube.obj", kCubeObj);
  const Result<Mesh> mesh = load_mesh(dir / "cube.obj");
  ASSERT_TRUE(mesh.is_ok()) << mesh.message();
  expect_consistent(*mesh);
  EXPECT_EQ(mesh->positions.size(), 9u);
  EXPECT_EQ(mesh->triangle_count(), 1u + 6 * 2 + 3);
  EXPECT_EQ(mesh->positions[7], Vec3(1, 1, 1));

  // tinyobjloader's materials, then the default one for the first triangle.
  ASSERT_EQ(mesh->materials.size(), 3u);
  EXPECT_EQ(mesh->materials[0].name, "red");
  EXPECT_EQ(mesh->materials[1].name, "light");
  EXPECT_EQ(mesh->materials[2].name, "default");
  // Values parsed by tinyobjloader (double arithmetic, then float): within 4 ulp.
  EXPECT_FLOAT_EQ(mesh->materials[0].reflectance.r, 0.8f);
  EXPECT_FLOAT_EQ(mesh->materials[0].reflectance.g, 0.1f);
  EXPECT_TRUE(mesh->materials[0].emission.is_black());
  EXPECT_FLOAT_EQ(mesh->materials[1].reflectance.b, 0.5f);  // "Kd 0.5" is grey
  EXPECT_FLOAT_EQ(mesh->materials[1].emission.b, 12.5f);
  EXPECT_FLOAT_EQ(mesh->materials[1].transmittance.g, 0.2f);
  EXPECT_FLOAT_EQ(mesh->materials[2].reflectance.g, 0.8f);

  const std::vector<uint32_t> expected_materials = {2, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1};
  EXPECT_EQ(mesh->face_materials, expected_materials);
  // Fans: quad 1 3 4 2 -> (0 2 3) (0 3 1); relative indices resolve; pentagon 1 2 9 4 3.
  const std::vector<uint32_t> first = {0, 1, 8, 0, 2, 3, 0, 3, 1};
  EXPECT_TRUE(std::equal(first.begin(), first.end(), mesh->indices.begin()));
  const std::vector<uint32_t> relative = {0, 4, 6, 0, 6, 2};
  EXPECT_TRUE(std::equal(relative.begin(), relative.end(), mesh->indices.begin() + 3 * 9));
  const std::vector<uint32_t> pentagon = {0, 1, 8, 0, 8, 3, 0, 3, 2};
  EXPECT_TRUE(std::equal(pentagon.begin(), pentagon.end(), mesh->indices.end() - 9));
}

// Proves texture coordinates are read per triangle corner: OBJ vt (a quad's
// fan keeps its corners' coordinates, a seam gives one position two), PLY u v
// and s t per vertex; a file where one face lacks them has none, and says
// which triangle.
TEST(MeshUvs, ObjAndPlyTextureCoordinatesPerCorner) {
  const fs::path dir = test_folder();
  write_bytes(dir / "uv.obj",
              "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 2 0\nvt 2 3\nvt 0 3\nvt 5 5\n"
              "f 1/1 2/2 3/3 4/4\nf 2/5 3/3 1/1\n");
  const Result<Mesh> obj = load_mesh(dir / "uv.obj");
  ASSERT_TRUE(obj.is_ok()) << obj.message();
  ASSERT_TRUE(obj->has_uvs());
  ASSERT_EQ(obj->corner_uvs.size(), 9u);
  const float expected[9][2] = {{0, 0}, {2, 0}, {2, 3}, {0, 0}, {2, 3}, {0, 3}, {5, 5}, {2, 3}, {0, 0}};
  for (size_t k = 0; k < 9; ++k) {
    EXPECT_FLOAT_EQ(obj->corner_uvs[k].x, expected[k][0]) << k;
    EXPECT_FLOAT_EQ(obj->corner_uvs[k].y, expected[k][1]) << k;
  }
  write_bytes(dir / "partial.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\n"
                                   "f 1/1 2/2 3/3\nf 1 3 4\n");
  const Result<Mesh> partial = load_mesh(dir / "partial.obj");
  ASSERT_TRUE(partial.is_ok()) << partial.message();
  EXPECT_FALSE(partial->has_uvs());
  EXPECT_EQ(partial->first_triangle_without_uvs, 1u);
  for (const char* names : {"u v", "s t"}) {
    const std::string a(1, names[0]), b(1, names[2]);
    write_bytes(dir / "uv.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                "property float z\nproperty float " + a + "\nproperty float " + b +
                                    "\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                                    "0 0 0 0.5 0.25\n1 0 0 1.5 0.25\n0 1 0 0.5 1.25\n3 0 1 2\n");
    const Result<Mesh> ply = load_mesh(dir / "uv.ply");
    ASSERT_TRUE(ply.is_ok()) << ply.message();
    ASSERT_TRUE(ply->has_uvs()) << names;
    EXPECT_FLOAT_EQ(ply->corner_uvs[1].x, 1.5f);
    EXPECT_FLOAT_EQ(ply->corner_uvs[2].y, 1.25f);
  }
  write_bytes(dir / "none.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                                "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  const Result<Mesh> none = load_mesh(dir / "none.ply");
  ASSERT_TRUE(none.is_ok()) << none.message();
  EXPECT_FALSE(none->has_uvs());
}

TEST(MeshObj, WriteThenLoadRoundTrips) {
  const fs::path dir = test_folder();
  Mesh mesh;
  mesh.positions = {{0.1f, -3.25e5f, 1e-7f}, {1, 0, 0}, {0, 1, 0},
                    {std::numeric_limits<float>::denorm_min(), 0.3333333f, -0.0f}};
  mesh.indices = {0, 1, 2, 2, 1, 3, 0, 3, 1};
  mesh.face_materials = {1, 1, 0};
  mesh.materials = {MeshMaterial{"white paint", Rgb(0.75f), Rgb(0.25f, 0, 0.125f), Rgb(0)},
                    MeshMaterial{"white paint", Rgb(0.1f, 0.2f, 0.3f), Rgb(0), Rgb(4, 5, 6)},
                    MeshMaterial{"", Rgb(0), Rgb(0), Rgb(0)}};
  const fs::path path = dir / "round trip.obj";
  ASSERT_TRUE(write_obj(path, mesh).is_ok());
  EXPECT_TRUE(fs::exists(dir / "round trip.mtl"));
  size_t files = 0;
  for (const auto& entry : fs::directory_iterator(dir)) files += entry.is_regular_file();
  EXPECT_EQ(files, 2u) << "temporary files left behind";

  const Result<Mesh> back = load_obj(path);
  ASSERT_TRUE(back.is_ok()) << back.message();
  ASSERT_EQ(back->positions.size(), mesh.positions.size());
  for (size_t i = 0; i < mesh.positions.size(); ++i) {
    // Written as the shortest decimal that round-trips, read with from_chars: exact.
    for (int c = 0; c < 3; ++c)
      EXPECT_EQ(std::bit_cast<uint32_t>(back->positions[i][c]), std::bit_cast<uint32_t>(mesh.positions[i][c]))
          << "vertex " << i << " axis " << c;
  }
  EXPECT_EQ(back->indices, mesh.indices);
  EXPECT_EQ(back->face_materials, mesh.face_materials);
  ASSERT_EQ(back->materials.size(), mesh.materials.size());
  EXPECT_EQ(back->materials[0].name, "white_paint");
  EXPECT_EQ(back->materials[1].name, "white_paint_2");
  EXPECT_EQ(back->materials[2].name, "material_2");
  for (size_t m = 0; m < mesh.materials.size(); ++m)
    for (int c = 0; c < 3; ++c) {
      EXPECT_FLOAT_EQ(back->materials[m].reflectance[c], mesh.materials[m].reflectance[c]);
      EXPECT_FLOAT_EQ(back->materials[m].transmittance[c], mesh.materials[m].transmittance[c]);
      EXPECT_FLOAT_EQ(back->materials[m].emission[c], mesh.materials[m].emission[c]);
    }
}

TEST(MeshObj, WriteRefusesInconsistentMesh) {
  const fs::path dir = test_folder();
  Mesh mesh;
  mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  mesh.indices = {0, 1, 3};
  mesh.face_materials = {0};
  mesh.materials.resize(1);
  expect_error(write_obj(dir / "bad.obj", mesh), dir / "bad.obj", "vertex 3");
  mesh.indices = {0, 1, 2};
  mesh.face_materials = {1};
  expect_error(write_obj(dir / "bad.obj", mesh), dir / "bad.obj", "material 1");
  EXPECT_FALSE(fs::exists(dir / "bad.obj"));
  EXPECT_FALSE(fs::exists(dir / "bad.mtl"));
}

// One corrupt OBJ (with the cube's MTL beside it) and the words its error must contain.
void expect_obj_error(std::string_view obj, std::string_view words, std::string_view mtl = kCubeMtl) {
  const fs::path dir = test_folder();
  write_bytes(dir / "cube.mtl", mtl);
  write_bytes(dir / "bad.obj", obj);
  expect_error(load_obj(dir / "bad.obj"), dir / "bad.obj", words);
}

TEST(MeshObj, RefusesNonFiniteVertices) {
  expect_obj_error("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "vertex 2 has a non-finite coordinate");
  expect_obj_error("v 0 0 0\nv 0 0 0\nv 0 1e999 0\nf 1 2 3\n", "vertex 3 has a non-finite");
  expect_obj_error("v 0 0 0\nv 0 0 0\nv 0 1 -inf\nf 1 2 3\n", "vertex 3 has a non-finite");
  expect_obj_error("v 0 0 0\nv 0 0 1e39\nv 0 1 0\nf 1 2 3\n", "vertex 2 has a non-finite");
  expect_obj_error("v 0 0 0\nv 0 zero 0\nv 0 1 0\nf 1 2 3\n", "not a number");
  expect_obj_error("v 0 0 0\nv 0 0\nv 0 1 0\nf 1 2 3\n", "fewer than 3 coordinates");
}

TEST(MeshObj, RefusesBadIndices) {
  const std::string v3 = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
  expect_obj_error(v3 + "f 1 2 4\n", "line 4: face vertex index 4 is out of range");
  expect_obj_error(v3 + "f 1 2 -4\n", "out of range");
  expect_obj_error(v3 + "f 1 2 0\n", "not a valid index");
  expect_obj_error(v3 + "f 1 2 3000000000\n", "out of range");
  expect_obj_error(v3 + "f 1 2 x\n", "not a valid index");
  expect_obj_error(v3 + "f 1 2\n", "face has 2 vertices");
  std::string big = v3 + "f";
  for (int i = 0; i < 300; ++i) big += " 1";
  expect_obj_error(big + "\n", "more than 255 vertices");
}

TEST(MeshObj, RefusesBadMaterials) {
  const std::string tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
  expect_obj_error("mtllib missing.mtl\n" + tri + "f 1 2 3\n", "missing.mtl not found");
  expect_obj_error("mtllib cube.mtl\n" + tri + "usemtl blue\nf 1 2 3\n",
                   "line 5: usemtl names material 'blue'");
  // An MTL whose only material `name` is used; the error names the MTL.
  const auto expect_mtl_error = [&tri](std::string_view name, std::string_view mtl, std::string_view words) {
    const fs::path dir = test_folder();
    write_bytes(dir / "paint.mtl", fmt::format("newmtl {}\n{}", name, mtl));
    write_bytes(dir / "bad.obj", fmt::format("mtllib paint.mtl\n{}usemtl {}\nf 1 2 3\n", tri, name));
    expect_error(load_obj(dir / "bad.obj"), dir / "paint.mtl", words);
  };
  expect_mtl_error("too_bright", "Kd 1.5 0.5 0.5\n", "material 'too_bright' has reflectance Kd");
  expect_mtl_error("see_through", "Tf 0 -0.5 0\n", "material 'see_through' has transmittance Tf");
  expect_mtl_error("dark_light", "Ke -1 0 0\n", "material 'dark_light' has negative");
  expect_mtl_error("nan_paint", "Kd nan 0 0\n", "line 2: Kd value 'nan'");
  expect_mtl_error("half", "Kd 0.5 0.5\n", "2 values");
  expect_mtl_error("spectral", "Kd spectral paint.spd\n", "not supported");
}

TEST(MeshObj, RefusesMissingAndEmptyFiles) {
  const fs::path dir = test_folder();
  expect_error(load_mesh(dir / "nothing.obj"), dir / "nothing.obj", "no such file");
  expect_error(load_mesh(dir / "nothing.ply"), dir / "nothing.ply", "no such file");
  expect_error(load_mesh(dir / "mesh.stl"), dir / "mesh.stl", "unknown mesh format");
  expect_obj_error("", "contains no faces");
  expect_obj_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2\n", "contains no faces");
  expect_obj_error(std::string_view("v 0 0 0\nv 1 0 0\nv 0 1 0\0\nf 1 2 3\n", 33), "NUL byte");
}

// Every byte of the cube OBJ and MTL flipped, one at a time: an error or a usable mesh.
TEST(MeshObj, FlippedBytesNeverCrash) {
  const fs::path dir = test_folder();
  const fs::path obj = dir / "cube.obj";
  const fs::path mtl = dir / "cube.mtl";
  for (const auto& [target, text] : {std::pair{obj, kCubeObj}, std::pair{mtl, kCubeMtl}}) {
    for (size_t at = 0; at < text.size(); ++at) {
      for (const unsigned char mask : {0x01, 0x20, 0x80, 0xFF}) {
        std::string flipped(text);
        flipped[at] = static_cast<char>(static_cast<unsigned char>(flipped[at]) ^ mask);
        write_bytes(obj, target == obj ? std::string_view(flipped) : kCubeObj);
        write_bytes(mtl, target == mtl ? std::string_view(flipped) : kCubeMtl);
        const Result<Mesh> mesh = load_obj(obj);
        if (mesh.is_ok()) {
          expect_consistent(*mesh);
        } else {
          EXPECT_NE(mesh.message().find("cube."), std::string::npos) << mesh.message();
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------
// PLY

// The unit cube: vertex i at (i & 1, i >> 1 & 1, i >> 2 & 1), six quads, material = face % 2.
constexpr std::array<std::array<int, 4>, 6> kCubeQuads = {{
    {0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}}};

std::string ply_header(std::string_view format) {
  return fmt::format(
      "ply\n"
      "format {} 1.0\n"
      "comment Loom test cube: mixed coordinate types and skipped properties\n"
      "element vertex 8\n"
      "property float x\n"
      "property double y\n"
      "property short z\n"
      "property uchar red\n"
      "property uchar green\n"
      "property uchar blue\n"
      "element face 6\n"
      "property list uchar int vertex_indices\n"
      "property int material\n"
      "element edge 1\n"
      "property list uchar float weights\n"
      "property int vertex1\n"
      "end_header\n",
      format);
}

std::string ascii_cube_ply() {
  std::string out = ply_header("ascii");
  for (int i = 0; i < 8; ++i)
    out += fmt::format("{} {} {} 255 128 0\n", i & 1, (i >> 1) & 1, (i >> 2) & 1);
  for (int f = 0; f < 6; ++f) {
    const auto& q = kCubeQuads[size_t(f)];
    out += fmt::format("4 {} {} {} {} {}\n", q[0], q[1], q[2], q[3], f % 2);
  }
  out += "2 0.5 0.25 7\n";
  return out;
}

// Appends values in the chosen byte order.
struct BinaryWriter {
  std::string bytes;
  bool big_endian = false;
  template <typename T>
  void put(T value) {
    auto raw = std::bit_cast<std::array<char, sizeof(T)>>(value);
    if (big_endian != (std::endian::native == std::endian::big)) std::reverse(raw.begin(), raw.end());
    bytes.append(raw.data(), raw.size());
  }
};

std::string binary_cube_ply(bool big_endian) {
  BinaryWriter w{ply_header(big_endian ? "binary_big_endian" : "binary_little_endian"), big_endian};
  for (int i = 0; i < 8; ++i) {
    w.put(float(i & 1));
    w.put(double((i >> 1) & 1));
    w.put(int16_t((i >> 2) & 1));
    w.put(uint8_t(255));
    w.put(uint8_t(128));
    w.put(uint8_t(0));
  }
  for (int f = 0; f < 6; ++f) {
    w.put(uint8_t(4));
    for (int k : kCubeQuads[size_t(f)]) w.put(int32_t(k));
    w.put(int32_t(f % 2));
  }
  w.put(uint8_t(2));
  w.put(0.5f);
  w.put(0.25f);
  w.put(int32_t(7));
  return w.bytes;
}

void expect_cube(const Mesh& mesh) {
  expect_consistent(mesh);
  ASSERT_EQ(mesh.positions.size(), 8u);
  for (int i = 0; i < 8; ++i)
    EXPECT_EQ(mesh.positions[size_t(i)], Vec3(float(i & 1), float((i >> 1) & 1), float((i >> 2) & 1)));
  ASSERT_EQ(mesh.triangle_count(), 12u);
  for (size_t f = 0; f < 6; ++f) {
    const auto& q = kCubeQuads[f];
    const std::vector<uint32_t> fan = {uint32_t(q[0]), uint32_t(q[1]), uint32_t(q[2]),
                                       uint32_t(q[0]), uint32_t(q[2]), uint32_t(q[3])};
    EXPECT_TRUE(std::equal(fan.begin(), fan.end(), mesh.indices.begin() + long(6 * f))) << "face " << f;
    EXPECT_EQ(mesh.face_materials[2 * f], f % 2);
    EXPECT_EQ(mesh.face_materials[2 * f + 1], f % 2);
  }
  ASSERT_EQ(mesh.materials.size(), 2u);
  EXPECT_EQ(mesh.materials[1].name, "material_1");
}

TEST(MeshPly, LoadsAsciiCube) {
  const fs::path path = test_folder() / "cube.ply";
  write_bytes(path, ascii_cube_ply());
  const Result<Mesh> mesh = load_mesh(path);
  ASSERT_TRUE(mesh.is_ok()) << mesh.message();
  expect_cube(*mesh);
}

TEST(MeshPly, LoadsBinaryCubes) {
  for (const bool big_endian : {false, true}) {
    const fs::path path = test_folder() / "cube.PLY";
    write_bytes(path, binary_cube_ply(big_endian));
    const Result<Mesh> mesh = load_mesh(path);
    ASSERT_TRUE(mesh.is_ok()) << mesh.message();
    expect_cube(*mesh);
  }
}

TEST(MeshPly, WithoutMaterialPropertyUsesMaterialZero) {
  const fs::path path = test_folder() / "tri.ply";
  write_bytes(path,
              "ply\r\nformat ascii 1.0\r\nelement vertex 3\r\nproperty float x\r\nproperty float y\r\n"
              "property float z\r\nelement face 1\r\nproperty list uchar uint vertex_index\r\n"
              "end_header\r\n0 0 0\r\n1 0 0\r\n0 1 0\r\n3 0 1 2\r\n");
  const Result<Mesh> mesh = load_ply(path);
  ASSERT_TRUE(mesh.is_ok()) << mesh.message();
  expect_consistent(*mesh);
  ASSERT_EQ(mesh->materials.size(), 1u);
  EXPECT_FLOAT_EQ(mesh->materials[0].reflectance.g, 0.8f);
  EXPECT_EQ(mesh->face_materials, std::vector<uint32_t>{0});
}

void expect_ply_error(std::string_view bytes, std::string_view words) {
  const fs::path path = test_folder() / "bad.ply";
  write_bytes(path, bytes);
  expect_error(load_ply(path), path, words);
}

// The ascii cube with one header or data line replaced.
std::string edited(std::string text, std::string_view from, std::string_view to) {
  const size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return text.replace(at, from.size(), to);
}

TEST(MeshPly, RefusesBadHeaders) {
  const std::string cube = ascii_cube_ply();
  expect_ply_error("", "not a PLY file");
  expect_ply_error("PLY\nformat ascii 1.0\nend_header\n", "not a PLY file");
  expect_ply_error("ply\nformat ascii 1.0\nelement vertex 3\n", "truncated header");
  expect_ply_error(edited(cube, "format ascii 1.0", "format binary_middle_endian 1.0"), "unknown format");
  expect_ply_error(edited(cube, "format ascii 1.0\n", ""), "no format line");
  expect_ply_error(edited(cube, "property double y", "property double"), "header line 6");
  expect_ply_error(edited(cube, "property double y", "property quad y"), "unknown property type 'quad'");
  expect_ply_error(edited(cube, "property double y", "property double x"), "a second property 'x'");
  expect_ply_error(edited(cube, "property double y", "property double w"), "needs scalar properties x, y and z");
  expect_ply_error(edited(cube, "list uchar int", "list float int"), "not an integer type");
  expect_ply_error(edited(cube, "list uchar int", "list uchar float"), "vertex_indices");
  expect_ply_error(edited(cube, "element vertex 8", "element vertex -8"), "not a non-negative integer");
  expect_ply_error(edited(cube, "comment", "kommentar"), "unknown keyword 'kommentar'");
  expect_ply_error(edited(cube, "element face 6", "element face 0"), "contains no faces");
}

TEST(MeshPly, RefusesAbsurdCounts) {
  const std::string cube = ascii_cube_ply();
  expect_ply_error(edited(cube, "element vertex 8", "element vertex 4000000000"), "4000000000");
  expect_ply_error(edited(cube, "element vertex 8", "element vertex 67108865"), "more than the 67108864");
  expect_ply_error(edited(cube, "element face 6", "element face 67108865"), "more than the 67108864");
  expect_ply_error(edited(cube, "element vertex 8", "element vertex 1000000"), "truncated");
  expect_ply_error(edited(cube, "element edge 1", "element edge 99999999999999"), "more than Loom accepts");
  std::string binary = binary_cube_ply(false);
  expect_ply_error(edited(binary, "element face 6", "element face 9999999"), "truncated");
}

TEST(MeshPly, RefusesBadFacesAndVertices) {
  const std::string cube = ascii_cube_ply();
  expect_ply_error(edited(cube, "4 0 2 3 1 0\n", "2 0 2 0\n"), "face 0 has 2 vertices");
  expect_ply_error(edited(cube, "4 0 2 3 1 0\n", "4 0 2 3 8 0\n"), "face 0 refers to vertex 8");
  expect_ply_error(edited(cube, "4 0 2 3 1 0\n", "4 0 2 3 -1 0\n"), "face 0 refers to vertex -1");
  expect_ply_error(edited(cube, "4 0 2 3 1 0\n", "4 0 2 3 1 -1\n"), "face 0 has material -1");
  expect_ply_error(edited(cube, "4 0 2 3 1 0\n", "4 0 2 3 1 70000\n"), "face 0 has material 70000");
  expect_ply_error(edited(cube, "4 0 2 3 1 0\n", "4 0 2 3 1.5 0\n"), "'1.5' is not a valid int");
  expect_ply_error(edited(cube, "4 0 2 3 1 0\n", "256 0 2 3 1 0\n"), "'256' is not a valid uchar");
  expect_ply_error(edited(cube, "1 0 0 255", "nan 0 0 255"), "vertex 1 has a non-finite coordinate");
  expect_ply_error(edited(cube, "1 0 0 255", "1e39 0 0 255"), "vertex 1 has a non-finite coordinate");
  expect_ply_error(edited(cube, "1 0 0 255", "1 0 0 red"), "'red' is not a valid uchar");

  std::string face_list = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                          "property float z\nelement face 1\nproperty list ushort int vertex_indices\n"
                          "end_header\n0 0 0\n1 0 0\n0 1 0\n1025";
  for (int i = 0; i < 1025; ++i) face_list += " 0";
  expect_ply_error(face_list + "\n", "face 0 has 1025 vertices, more than the 1024");

  BinaryWriter w{ply_header("binary_little_endian")};
  for (int i = 0; i < 8; ++i) {
    w.put(i == 3 ? std::numeric_limits<float>::quiet_NaN() : 0.0f);
    w.put(0.0);
    w.put(int16_t(0));
    w.put(std::array<uint8_t, 3>{});
  }
  expect_ply_error(w.bytes + std::string(200, '\0'), "vertex 3 has a non-finite coordinate");
}

// Every strict prefix of a binary cube is an error naming the file, and one that
// ends after the header says "truncated".
TEST(MeshPly, TruncatedBinaryAtEveryByte) {
  for (const bool big_endian : {false, true}) {
    const std::string full = binary_cube_ply(big_endian);
    const size_t header_size = full.find("end_header\n") + 11;
    const fs::path path = test_folder() / "cut.ply";
    for (size_t size = 0; size < full.size(); ++size) {
      write_bytes(path, std::string_view(full).substr(0, size));
      const Result<Mesh> mesh = load_ply(path);
      ASSERT_FALSE(mesh.is_ok()) << "a prefix of " << size << " bytes loaded";
      ASSERT_NE(mesh.message().find("cut.ply"), std::string::npos) << mesh.message();
      if (size >= header_size - 1) {
        ASSERT_NE(mesh.message().find("truncated"), std::string::npos) << size << ": " << mesh.message();
      }
    }
  }
}

TEST(MeshPly, TruncatedAsciiAtEveryByte) {
  const std::string full = ascii_cube_ply();
  const fs::path path = test_folder() / "cut.ply";
  for (size_t size = 0; size < full.size(); ++size) {
    write_bytes(path, std::string_view(full).substr(0, size));
    const Result<Mesh> mesh = load_ply(path);
    if (mesh.is_ok()) {
      // Only a cut of the final newline leaves a whole file.
      EXPECT_EQ(size, full.size() - 1);
      expect_cube(*mesh);
    } else {
      ASSERT_NE(mesh.message().find("cut.ply"), std::string::npos) << mesh.message();
    }
  }
}

// Every byte of the cubes flipped, one at a time: an error or a usable mesh.
TEST(MeshPly, FlippedBytesNeverCrash) {
  const fs::path path = test_folder() / "flip.ply";
  for (const std::string& full : {binary_cube_ply(false), binary_cube_ply(true), ascii_cube_ply()}) {
    for (size_t at = 0; at < full.size(); ++at) {
      for (const unsigned char mask : {0x01, 0x10, 0x80, 0xFF}) {
        std::string flipped = full;
        flipped[at] = static_cast<char>(static_cast<unsigned char>(flipped[at]) ^ mask);
        write_bytes(path, flipped);
        const Result<Mesh> mesh = load_ply(path);
        if (mesh.is_ok()) {
          expect_consistent(*mesh);
        } else {
          ASSERT_NE(mesh.message().find("flip.ply"), std::string::npos) << mesh.message();
        }
      }
    }
  }
}

}  // namespace
}  // namespace loom
