// Scene parsing: a valid scene reads back; each kind of malformed scene gives one
// message naming the file, the JSON location and what was expected.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "formats/scene.h"

namespace loom {
namespace {

const std::string kAssets = std::string(LOOM_SOURCE_DIR) + "/assets/scenes";

constexpr const char* kCamera = R"("camera": {"eye": [0, 1, 5], "look_at": [0, 1, 0]})";
constexpr const char* kQuad = R"([[0,0,0],[1,0,0],[1,1,0],[0,1,0]])";

TEST(Scene, BundledScenesLoad) {
  for (const char* name : {"cornell_box.json", "simple_room.json"}) {
    auto scene = load_scene(kAssets + "/" + name);
    ASSERT_TRUE(scene.is_ok()) << scene.message();
    EXPECT_FALSE(scene->objects.empty());
    EXPECT_FALSE(scene->has_textures());
  }
}

TEST(Scene, ValidSceneReadsBack) {
  const std::string text = std::string("{") + kCamera + R"(,
    "materials": {"white": {"albedo": [0.8, 0.7, 0.6]}, "lamp": {"albedo": [0,0,0], "emission": [10, 9, 8]}},
    "objects": [{"type": "quad", "material": "lamp", "vertices": )" + kQuad + R"(},
                {"type": "mesh", "file": "cube.obj", "material": "white"}]})";
  auto scene = parse_scene(text, "ok.json", kAssets);
  ASSERT_TRUE(scene.is_ok()) << scene.message();
  EXPECT_EQ(scene->camera.width, 500);
  EXPECT_EQ(scene->camera.height, 400);
  EXPECT_FLOAT_EQ(scene->camera.fov_y_deg, 40.0f);
  ASSERT_EQ(scene->materials.size(), 2u);
  ASSERT_EQ(scene->objects.size(), 2u);
  const SceneMaterial& lamp = scene->materials[size_t(scene->objects[0].material)];
  EXPECT_EQ(lamp.name, "lamp");
  EXPECT_EQ(lamp.emission, Rgb(10, 9, 8));
  EXPECT_EQ(scene->objects[1].type, ObjectType::kMesh);
  EXPECT_TRUE(std::filesystem::exists(scene->objects[1].file));
  EXPECT_EQ(scene->objects[0].vertices[2], Vec3(1, 1, 0));
}

struct BadScene {
  const char* name;
  std::string body;                     // the whole JSON text
  std::vector<std::string> must_contain;  // besides the file name
};

std::string with_objects(const std::string& materials, const std::string& objects) {
  return std::string("{") + kCamera + ", \"materials\": {" + materials + "}, \"objects\": [" + objects + "]}";
}
const std::string kWhite = R"("white": {"albedo": [0.5, 0.5, 0.5]})";

class MalformedScene : public ::testing::TestWithParam<BadScene> {};

TEST_P(MalformedScene, GivesOneClearMessage) {
  const BadScene& bad = GetParam();
  auto scene = parse_scene(bad.body, "bad_scene.json", kAssets);
  ASSERT_FALSE(scene.is_ok()) << bad.name << " was accepted";
  const std::string& msg = scene.message();
  EXPECT_EQ(msg.rfind("bad_scene.json: ", 0), 0u) << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos) << "one line: " << msg;
  for (const std::string& part : bad.must_contain) EXPECT_NE(msg.find(part), std::string::npos) << msg;
}

const std::string q = kQuad;
INSTANTIATE_TEST_SUITE_P(
    Kinds, MalformedScene,
    ::testing::Values(
        BadScene{"not json", "{\"camera\": [1, 2,", {"not valid JSON", "line 1"}},
        // Found by tools/fuzz scene_parser: nlohmann throws out_of_range, not parse_error.
        BadScene{"number overflow", "{\"camera\": {\"eye\": [1e400, 0, 0]}}", {"not valid JSON", "number overflow"}},
        BadScene{"not an object", "[1, 2, 3]", {"expected a JSON object", "array"}},
        BadScene{"no camera", R"({"objects": []})", {"missing \"camera\""}},
        BadScene{"unknown top key", std::string("{") + kCamera + R"(, "objects": [], "lights": []})",
                 {"unknown key \"lights\"", "expected one of"}},
        BadScene{"eye is look_at", R"({"camera": {"eye": [1,1,1], "look_at": [1,1,1]}, "objects": []})",
                 {"/camera", "same point"}},
        BadScene{"up along view", R"({"camera": {"eye": [0,0,0], "look_at": [0,5,0]}, "objects": []})",
                 {"/camera/up", "parallel"}},
        BadScene{"fov out of range", R"({"camera": {"eye": [0,0,0], "look_at": [0,0,1], "fov_y_deg": 190}, "objects": []})",
                 {"/camera/fov_y_deg", "out of range"}},
        BadScene{"width not integer", R"({"camera": {"eye": [0,0,0], "look_at": [0,0,1], "width": 10.5}, "objects": []})",
                 {"/camera/width", "integer"}},
        BadScene{"huge image", R"({"camera": {"eye": [0,0,0], "look_at": [0,0,1], "width": 1000000}, "objects": []})",
                 {"/camera/width", "16384"}},
        BadScene{"eye not a triple", R"({"camera": {"eye": [0,0], "look_at": [0,0,1]}, "objects": []})",
                 {"/camera/eye", "3 numbers"}},
        BadScene{"eye not numbers", R"({"camera": {"eye": [0,"a",0], "look_at": [0,0,1]}, "objects": []})",
                 {"/camera/eye/1", "number"}},
        BadScene{"albedo above one", with_objects(R"("hot": {"albedo": [1.5, 0, 0]})", ""),
                 {"/materials/hot/albedo", "out of range", "[0, 1]"}},
        BadScene{"negative emission", with_objects(R"("lamp": {"albedo": [0,0,0], "emission": [1, -1, 1]})", ""),
                 {"/materials/lamp/emission", "out of range"}},
        BadScene{"material without albedo", with_objects(R"("x": {"emission": [1,1,1]})", ""),
                 {"/materials/x", "missing \"albedo\""}},
        BadScene{"misspelt material key", with_objects(R"("x": {"albedo": [1,1,1], "emision": [1,1,1]})", ""),
                 {"/materials/x", "unknown key \"emision\"", "emission"}},
        BadScene{"objects not array", std::string("{") + kCamera + R"(, "objects": {}})",
                 {"/objects", "expected an array"}},
        BadScene{"no type", with_objects(kWhite, R"({"material": "white"})"), {"/objects/0", "missing \"type\""}},
        BadScene{"unknown type", with_objects(kWhite, R"({"type": "sphere"})"),
                 {"/objects/0/type", "unknown object type \"sphere\""}},
        BadScene{"three vertices", with_objects(kWhite, R"({"type": "quad", "material": "white", "vertices": [[0,0,0],[1,0,0],[1,1,0]]})"),
                 {"/objects/0/vertices", "4 points"}},
        BadScene{"degenerate quad", with_objects(kWhite, R"({"type": "quad", "material": "white", "vertices": [[0,0,0],[1,0,0],[2,0,0],[3,0,0]]})"),
                 {"/objects/0/vertices", "degenerate"}},
        BadScene{"non-planar quad", with_objects(kWhite, R"({"type": "quad", "material": "white", "vertices": [[0,0,0],[1,0,0],[1,1,0.5],[0,1,0]]})"),
                 {"/objects/0/vertices", "not planar"}},
        BadScene{"NaN-like vertex", with_objects(kWhite, R"({"type": "quad", "material": "white", "vertices": [[0,0,0],[1e39,0,0],[1,1,0],[0,1,0]]})"),
                 {"/objects/0/vertices/1/0", "finite"}},
        BadScene{"unknown material", with_objects(kWhite, R"({"type": "quad", "material": "gold", "vertices": )" + q + "}"),
                 {"/objects/0/material", "unknown material \"gold\"", "white"}},
        BadScene{"material and texture", with_objects(kWhite, R"({"type": "quad", "material": "white", "texture": "t", "vertices": )" + q + "}"),
                 {"/objects/0", "exactly one of"}},
        BadScene{"repeat on plain quad", with_objects(kWhite, R"({"type": "quad", "material": "white", "repeat": [2,2], "vertices": )" + q + "}"),
                 {"/objects/0/repeat", "textured quads only"}},
        BadScene{"unknown texture", with_objects(kWhite, R"({"type": "quad", "texture": "wicker", "vertices": )" + q + "}"),
                 {"/objects/0/texture", "unknown texture \"wicker\"", "none defined"}},
        BadScene{"missing pack", std::string("{") + kCamera + R"(, "textures": {"wicker": {"pack": "nope.btfpack"}}, "objects": []})",
                 {"/textures/wicker/pack", "no such file \"nope.btfpack\""}},
        BadScene{"bad repeat", std::string("{") + kCamera + R"(, "textures": {"w": {"pack": "cube.obj"}}, "objects": [{"type": "quad", "texture": "w", "repeat": [0, 2], "vertices": )" + q + "}]}",
                 {"/objects/0/repeat/0", "integer in [1, 4096]"}},
        BadScene{"material and texture on a mesh", std::string("{") + kCamera + R"(, "materials": {"white": {"albedo": [1,1,1]}}, "textures": {"w": {"pack": "cube.obj"}}, "objects": [{"type": "mesh", "file": "cube.obj", "material": "white", "texture": "w"}]})",
                 {"/objects/0", "at most one of"}},
        BadScene{"repeat on an untextured mesh", with_objects(kWhite, R"({"type": "mesh", "file": "cube.obj", "repeat": [2, 2]})"),
                 {"/objects/0/repeat", "textured meshes only"}},
        BadScene{"bad repeat on a mesh", std::string("{") + kCamera + R"(, "textures": {"w": {"pack": "cube.obj"}}, "objects": [{"type": "mesh", "file": "cube.obj", "texture": "w", "repeat": [2]}]})",
                 {"/objects/0/repeat", "expected [m, n]"}},
        BadScene{"self_shadow on plain quad", with_objects(kWhite, R"({"type": "quad", "material": "white", "self_shadow": false, "vertices": )" + q + "}"),
                 {"/objects/0/self_shadow", "textured quads only"}},
        BadScene{"interreflection on an untextured mesh", with_objects(kWhite, R"({"type": "mesh", "file": "cube.obj", "interreflection": false})"),
                 {"/objects/0/interreflection", "textured meshes only"}},
        BadScene{"self_shadow not a boolean", std::string("{") + kCamera + R"(, "textures": {"w": {"pack": "cube.obj"}}, "objects": [{"type": "mesh", "file": "cube.obj", "texture": "w", "self_shadow": 0}]})",
                 {"/objects/0/self_shadow", "expected true or false"}},
        BadScene{"missing mesh file", with_objects(kWhite, R"({"type": "mesh", "file": "missing.obj"})"),
                 {"/objects/0/file", "no such file \"missing.obj\""}},
        BadScene{"mesh wrong format", with_objects(kWhite, R"({"type": "mesh", "file": "cube.mtl"})"),
                 {"/objects/0/file", "unsupported mesh format"}}),
    [](const ::testing::TestParamInfo<BadScene>& param_info) {
      std::string n = param_info.param.name;
      for (char& ch : n)
        if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
      return n;
    });

// Proves a textured object's effect switches read back (default on).
TEST(Scene, EffectSwitchesReadBack) {
  const std::string text = std::string("{") + kCamera + R"(, "textures": {"w": {"pack": "cube.obj"}}, "objects": [
      {"type": "mesh", "file": "cube.obj", "texture": "w", "self_shadow": false},
      {"type": "mesh", "file": "cube.obj", "texture": "w", "interreflection": false},
      {"type": "quad", "texture": "w", "vertices": )" + std::string(kQuad) + "}]}";
  auto scene = parse_scene(text, "switches.json", kAssets);
  ASSERT_TRUE(scene.is_ok()) << scene.message();
  ASSERT_EQ(scene->objects.size(), 3u);
  EXPECT_FALSE(scene->objects[0].self_shadow);
  EXPECT_TRUE(scene->objects[0].interreflection);
  EXPECT_TRUE(scene->objects[1].self_shadow);
  EXPECT_FALSE(scene->objects[1].interreflection);
  EXPECT_TRUE(scene->objects[2].self_shadow);
  EXPECT_TRUE(scene->objects[2].interreflection);
}

TEST(Scene, MissingFileIsNamed) {
  auto scene = load_scene("/nonexistent/scene.json");
  ASSERT_FALSE(scene.is_ok());
  EXPECT_NE(scene.message().find("/nonexistent/scene.json"), std::string::npos);
}

}  // namespace
}  // namespace loom
