// The scene description: JSON in, a validated Scene out.
//
// Format (docs/scene-format.md has the whole reference):
//   { "camera":    {"eye":[x,y,z], "look_at":[x,y,z], "up":[0,1,0], "fov_y_deg":40,
//                   "width":500, "height":400},
//     "materials": {"white": {"albedo":[0.8,0.8,0.8]},
//                   "lamp":  {"albedo":[0,0,0], "emission":[10,10,10]}},
//     "textures":  {"wicker": {"pack":"wicker.btfpack"}},
//     "objects":   [ {"type":"quad", "vertices":[[..],[..],[..],[..]], "material":"white"},
//                    {"type":"quad", "vertices":[..], "texture":"wicker", "repeat":[8,4]},
//                    {"type":"mesh", "file":"thing.obj", "material":"white"} ] }
// A quad's vertices run counter-clockwise seen from its front; its normal is
// (v1-v0)x(v3-v0) normalized. Plain surfaces are two-sided Lambertian; emission is
// radiance, one-sided, on the front. Paths are relative to the scene file.
// Every error names the file, the JSON location (a JSON pointer such as
// /objects/3/vertices) and what was expected.
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "common/math.h"
#include "common/status.h"

namespace loom {

// Limits on what a scene may ask for (absurd values are refused, not attempted).
inline constexpr int kMaxImageSide = 16384;
inline constexpr int kMaxRepeat = 4096;
inline constexpr size_t kMaxSceneObjects = 1u << 20;
// Largest |coordinate| of a quad corner, the camera's eye and look_at, and the
// up vector's components (scene units). Products of a few coordinates (areas,
// cross products of cross products) then stay far inside float's range.
inline constexpr float kMaxSceneCoordinate = 1e9f;
// A textured quad's tile (the quad divided by its repeat) must have edges at
// least this fraction of the quad's largest coordinate (tiles smaller than a
// few float steps have no distinct corners) and at most this aspect ratio.
inline constexpr float kMinTileEdgeFraction = 1e-6f;
inline constexpr float kMaxTileAspect = 1000.0f;

struct SceneCamera {
  Vec3 eye;
  Vec3 look_at;
  Vec3 up{0, 1, 0};
  float fov_y_deg = 40.0f;
  int width = 500;
  int height = 400;
};

struct SceneMaterial {
  std::string name;
  Rgb albedo;    // in [0,1]
  Rgb emission;  // radiance, >= 0, front side only
  bool is_emissive() const { return emission.max_component() > 0; }
};

struct SceneTexture {
  std::string name;
  std::filesystem::path pack;  // absolute or relative to the working folder
};

enum class ObjectType { kQuad, kMesh };

struct SceneObject {
  ObjectType type = ObjectType::kQuad;
  std::string location;              // JSON pointer of the object, for messages
  std::array<Vec3, 4> vertices{};    // quad only
  int material = -1;                 // index into Scene::materials, or -1
  int texture = -1;                  // index into Scene::textures, or -1
  int repeat_m = 1, repeat_n = 1;    // textured quad: tiles along v0->v1 and v0->v3; textured mesh: the UVs' scale
  std::filesystem::path file;        // mesh only; resolved against the scene's folder
  // Textured objects: whether final gathering's virtual ray tracing draws
  // self-shadowing and texture-scale inter-reflection (F_i) on it (default
  // both; the command line's --no-self-shadow and --no-interreflection turn
  // them off everywhere).
  bool self_shadow = true, interreflection = true;
};

struct Scene {
  std::filesystem::path path;  // the file it came from ("" when parsed from text)
  SceneCamera camera;
  std::vector<SceneMaterial> materials;
  std::vector<SceneTexture> textures;
  std::vector<SceneObject> objects;

  bool has_textures() const;
};

// Reads and validates a scene file. Referenced files (meshes, packs) must exist.
Result<Scene> load_scene(const std::filesystem::path& path);
// Parses scene JSON text; `source_name` is used in messages and `base_dir` resolves
// relative paths.
Result<Scene> parse_scene(std::string_view json_text, const std::string& source_name,
                          const std::filesystem::path& base_dir);

}  // namespace loom
