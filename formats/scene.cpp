#include "formats/scene.h"

#include <cmath>
#include <map>
#include <set>

#include <nlohmann/json.hpp>

#include "common/atomic_file.h"

namespace loom {

namespace {

using json = nlohmann::json;

// Walks the JSON tree keeping the source name for messages.
class Parser {
 public:
  Parser(std::string source, std::filesystem::path base_dir)
      : source_(std::move(source)), base_dir_(std::move(base_dir)) {}

  Status fail(const std::string& where, const std::string& problem) const {
    return error("{}: {}: {}", source_, where.empty() ? "/" : where, problem);
  }

  static const char* type_name(const json& j) { return j.type_name(); }

  Status expect_keys(const json& j, const std::string& where,
                     std::initializer_list<const char*> allowed) const {
    for (const auto& [key, value] : j.items()) {
      bool found = false;
      for (const char* a : allowed) found = found || key == a;
      if (!found) {
        std::string list;
        for (const char* a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
        return fail(where, fmt::format("unknown key \"{}\"; expected one of {}", key, list));
      }
    }
    return Status::ok();
  }

  Result<float> number(const json& j, const std::string& where) const {
    if (!j.is_number()) return fail(where, fmt::format("expected a number, found {}", type_name(j)));
    const double v = j.get<double>();
    if (!std::isfinite(v) || std::fabs(v) > 1e30) return fail(where, "expected a finite number");
    return static_cast<float>(v);
  }

  Result<int> integer(const json& j, const std::string& where, int lo, int hi) const {
    if (!j.is_number_integer())
      return fail(where, fmt::format("expected an integer in [{}, {}], found {}", lo, hi,
                                     j.is_number() ? j.dump() : type_name(j)));
    const auto v = j.get<int64_t>();
    if (v < lo || v > hi) return fail(where, fmt::format("expected an integer in [{}, {}], found {}", lo, hi, v));
    return static_cast<int>(v);
  }

  Result<std::array<float, 3>> triple(const json& j, const std::string& where) const {
    if (!j.is_array() || j.size() != 3)
      return fail(where, fmt::format("expected an array of 3 numbers, found {}",
                                     j.is_array() ? fmt::format("an array of {}", j.size()) : type_name(j)));
    std::array<float, 3> out{};
    for (int i = 0; i < 3; ++i) {
      auto v = number(j[size_t(i)], where + "/" + std::to_string(i));
      if (!v) return v.status();
      out[size_t(i)] = *v;
    }
    return out;
  }

  // A position or direction: every component within kMaxSceneCoordinate.
  Result<Vec3> point(const json& j, const std::string& where) const {
    auto t = triple(j, where);
    if (!t) return t.status();
    for (int i = 0; i < 3; ++i)
      if (std::fabs((*t)[size_t(i)]) > kMaxSceneCoordinate)
        return fail(where + "/" + std::to_string(i),
                    fmt::format("coordinate {} is beyond the limit of +-{:g}", (*t)[size_t(i)], kMaxSceneCoordinate));
    return Vec3((*t)[0], (*t)[1], (*t)[2]);
  }

  Result<Rgb> rgb(const json& j, const std::string& where, float lo, float hi, const char* what) const {
    auto t = triple(j, where);
    if (!t) return t.status();
    for (int i = 0; i < 3; ++i) {
      const float v = (*t)[size_t(i)];
      if (v < lo || v > hi)
        return fail(where, fmt::format("{} {} is out of range; expected values in [{}, {}]", what, v, lo,
                                       std::isinf(hi) ? std::string("inf") : fmt::format("{}", hi)));
    }
    return Rgb((*t)[0], (*t)[1], (*t)[2]);
  }

  Result<std::filesystem::path> existing_file(const json& j, const std::string& where) const {
    if (!j.is_string() || j.get<std::string>().empty())
      return fail(where, fmt::format("expected a file path string, found {}", type_name(j)));
    std::filesystem::path p = j.get<std::string>();
    if (p.is_relative()) p = base_dir_ / p;
    std::error_code ec;
    if (!std::filesystem::is_regular_file(p, ec))
      return fail(where, fmt::format("no such file \"{}\" (resolved to {})", j.get<std::string>(), p.string()));
    return p;
  }

  Status camera(const json& j, SceneCamera& cam) const {
    const std::string where = "/camera";
    if (!j.is_object()) return fail(where, fmt::format("expected an object, found {}", type_name(j)));
    LOOM_RETURN_IF_ERROR(expect_keys(j, where, {"eye", "look_at", "up", "fov_y_deg", "width", "height"}));
    for (const char* key : {"eye", "look_at"})
      if (!j.contains(key)) return fail(where, fmt::format("missing \"{}\"; expected [x, y, z]", key));
    auto eye = point(j["eye"], where + "/eye");
    if (!eye) return eye.status();
    auto look_at = point(j["look_at"], where + "/look_at");
    if (!look_at) return look_at.status();
    cam.eye = *eye;
    cam.look_at = *look_at;
    if (j.contains("up")) {
      auto up = point(j["up"], where + "/up");
      if (!up) return up.status();
      cam.up = *up;
    }
    if (j.contains("fov_y_deg")) {
      auto fov = number(j["fov_y_deg"], where + "/fov_y_deg");
      if (!fov) return fov.status();
      if (!(*fov > 0.01f && *fov < 179.0f))
        return fail(where + "/fov_y_deg", fmt::format("{} degrees is out of range; expected (0.01, 179)", *fov));
      cam.fov_y_deg = *fov;
    }
    for (const char* key : {"width", "height"}) {
      if (!j.contains(key)) continue;
      auto v = integer(j[key], where + "/" + key, 1, kMaxImageSide);
      if (!v) return v.status();
      (std::string(key) == "width" ? cam.width : cam.height) = *v;
    }
    const Vec3 forward = cam.look_at - cam.eye;
    if (length(forward) < 1e-6f * std::max(1.0f, length(cam.eye)))
      return fail(where, "eye and look_at are the same point; expected distinct points");
    if (length(cam.up) == 0) return fail(where + "/up", "up is the zero vector");
    const float sin_angle = length(cross(normalize(forward), normalize(cam.up)));
    if (sin_angle < 1e-3f) return fail(where + "/up", "up is parallel to the viewing direction; expected a vector across it");
    return Status::ok();
  }

  Status materials(const json& j, Scene& scene, std::map<std::string, int>& index) const {
    const std::string where = "/materials";
    if (!j.is_object()) return fail(where, fmt::format("expected an object of named materials, found {}", type_name(j)));
    for (const auto& [name, m] : j.items()) {
      const std::string at = fmt::format("{}/{}", where, name);
      if (!m.is_object()) return fail(at, fmt::format("expected an object, found {}", type_name(m)));
      LOOM_RETURN_IF_ERROR(expect_keys(m, at, {"albedo", "emission"}));
      if (!m.contains("albedo")) return fail(at, "missing \"albedo\"; expected [r, g, b] in [0, 1]");
      SceneMaterial mat;
      mat.name = name;
      auto albedo = rgb(m["albedo"], at + "/albedo", 0.0f, 1.0f, "albedo");
      if (!albedo) return albedo.status();
      mat.albedo = *albedo;
      if (m.contains("emission")) {
        auto e = rgb(m["emission"], at + "/emission", 0.0f, std::numeric_limits<float>::infinity(), "emission");
        if (!e) return e.status();
        mat.emission = *e;
      }
      index[name] = static_cast<int>(scene.materials.size());
      scene.materials.push_back(mat);
    }
    return Status::ok();
  }

  Status textures(const json& j, Scene& scene, std::map<std::string, int>& index) const {
    const std::string where = "/textures";
    if (!j.is_object()) return fail(where, fmt::format("expected an object of named textures, found {}", type_name(j)));
    for (const auto& [name, t] : j.items()) {
      const std::string at = fmt::format("{}/{}", where, name);
      if (!t.is_object()) return fail(at, fmt::format("expected an object, found {}", type_name(t)));
      LOOM_RETURN_IF_ERROR(expect_keys(t, at, {"pack"}));
      if (!t.contains("pack")) return fail(at, "missing \"pack\"; expected the path of a .btfpack file");
      auto path = existing_file(t["pack"], at + "/pack");
      if (!path) return path.status();
      index[name] = static_cast<int>(scene.textures.size());
      scene.textures.push_back({name, *path});
    }
    return Status::ok();
  }

  Result<int> lookup(const json& j, const std::string& where, const std::map<std::string, int>& index,
                     const char* what) const {
    if (!j.is_string()) return fail(where, fmt::format("expected the name of a {}, found {}", what, type_name(j)));
    const auto it = index.find(j.get<std::string>());
    if (it == index.end()) {
      std::string names;
      for (const auto& [n, i] : index) names += (names.empty() ? "" : ", ") + n;
      return fail(where, fmt::format("unknown {} \"{}\"; expected one of: {}", what, j.get<std::string>(),
                                     names.empty() ? "(none defined)" : names));
    }
    return it->second;
  }

  // An object's "texture" and optional "repeat": [m, n] (default [1, 1]).
  Status texture_and_repeat(const json& j, const std::string& at, SceneObject& obj,
                            const std::map<std::string, int>& texs) const {
    auto t = lookup(j["texture"], at + "/texture", texs, "texture");
    if (!t) return t.status();
    obj.texture = *t;
    for (const char* key : {"self_shadow", "interreflection"}) {
      if (!j.contains(key)) continue;
      if (!j[key].is_boolean()) return fail(at + "/" + key, "expected true or false");
      (std::string(key) == "self_shadow" ? obj.self_shadow : obj.interreflection) = j[key].get<bool>();
    }
    if (!j.contains("repeat")) return Status::ok();
    const json& r = j["repeat"];
    if (!r.is_array() || r.size() != 2) return fail(at + "/repeat", "expected [m, n], two positive integers");
    auto m = integer(r[0], at + "/repeat/0", 1, kMaxRepeat);
    if (!m) return m.status();
    auto nn = integer(r[1], at + "/repeat/1", 1, kMaxRepeat);
    if (!nn) return nn.status();
    obj.repeat_m = *m;
    obj.repeat_n = *nn;
    return Status::ok();
  }

  Status quad(const json& j, const std::string& at, SceneObject& obj,
              const std::map<std::string, int>& mats, const std::map<std::string, int>& texs) const {
    LOOM_RETURN_IF_ERROR(
        expect_keys(j, at, {"type", "vertices", "material", "texture", "repeat", "self_shadow", "interreflection"}));
    if (!j.contains("vertices")) return fail(at, "missing \"vertices\"; expected 4 points [x, y, z]");
    const json& v = j["vertices"];
    if (!v.is_array() || v.size() != 4)
      return fail(at + "/vertices", fmt::format("expected an array of 4 points, found {}",
                                                v.is_array() ? fmt::format("{} points", v.size()) : type_name(v)));
    for (size_t i = 0; i < 4; ++i) {
      auto p = point(v[i], at + "/vertices/" + std::to_string(i));
      if (!p) return p.status();
      obj.vertices[i] = *p;
    }
    // Degenerate and strongly non-planar quads have no well-defined tile mapping.
    const auto& q = obj.vertices;
    const Vec3 n = cross(q[1] - q[0], q[3] - q[0]);
    const float diag = std::max(length(q[2] - q[0]), length(q[3] - q[1]));
    if (!(diag > 0) || !(length(n) > 1e-10f * diag * diag) ||
        length(cross(q[2] - q[1], q[0] - q[1])) <= 1e-10f * diag * diag ||
        length(cross(q[3] - q[2], q[1] - q[2])) <= 1e-10f * diag * diag)
      return fail(at + "/vertices", "the quad is degenerate (zero area or three collinear corners)");
    const float off_plane = std::fabs(dot(normalize(n), q[2] - q[0]));
    if (off_plane > 0.01f * diag)
      return fail(at + "/vertices", fmt::format("the quad is not planar (v2 lies {} off the plane of v0, v1, v3, "
                                                "more than 1% of its diagonal)", off_plane));
    const bool has_mat = j.contains("material"), has_tex = j.contains("texture");
    if (has_mat == has_tex)
      return fail(at, "expected exactly one of \"material\" or \"texture\"");
    if (has_mat) {
      for (const char* key : {"repeat", "self_shadow", "interreflection"})
        if (j.contains(key)) return fail(at + "/" + key, fmt::format("\"{}\" applies to textured quads only", key));
      auto m = lookup(j["material"], at + "/material", mats, "material");
      if (!m) return m.status();
      obj.material = *m;
    } else {
      LOOM_RETURN_IF_ERROR(texture_and_repeat(j, at, obj, texs));
      LOOM_RETURN_IF_ERROR(check_tile(obj, at));
    }
    return Status::ok();
  }

  // A textured quad's tile: its edges along v0->v1 and v0->v3 divided by the
  // repeat. Too small to have distinct corners in float, or stretched beyond
  // kMaxTileAspect, the tile mapping (and the sample's micro-geometry on it) is
  // degenerate: refused, with the repeat that made it so.
  Status check_tile(const SceneObject& obj, const std::string& at) const {
    const auto& q = obj.vertices;
    float scale = 0;
    for (const Vec3& p : q) scale = std::max({scale, std::fabs(p.x), std::fabs(p.y), std::fabs(p.z)});
    const float edge_u = length(q[1] - q[0]) / float(obj.repeat_m);
    const float edge_v = length(q[3] - q[0]) / float(obj.repeat_n);
    const float shortest = std::max(kMinTileEdgeFraction * scale, 1e-30f);
    if (!(edge_u >= shortest && edge_v >= shortest))
      return fail(at, fmt::format("the tile is degenerate: with repeat [{}, {}] its edges are {:g} and {:g} long, "
                                  "below {:g} of the quad's coordinates ({:g})",
                                  obj.repeat_m, obj.repeat_n, edge_u, edge_v, kMinTileEdgeFraction, shortest));
    const float aspect = std::max(edge_u / edge_v, edge_v / edge_u);
    if (!(aspect <= kMaxTileAspect))
      return fail(at, fmt::format("the tile is degenerate: with repeat [{}, {}] its edges are {:g} and {:g} long, "
                                  "an aspect ratio of {:g}, more than the limit of {:g}",
                                  obj.repeat_m, obj.repeat_n, edge_u, edge_v, aspect, kMaxTileAspect));
    return Status::ok();
  }

  Status mesh(const json& j, const std::string& at, SceneObject& obj, const std::map<std::string, int>& mats,
              const std::map<std::string, int>& texs) const {
    LOOM_RETURN_IF_ERROR(
        expect_keys(j, at, {"type", "file", "material", "texture", "repeat", "self_shadow", "interreflection"}));
    if (!j.contains("file")) return fail(at, "missing \"file\"; expected the path of an .obj or .ply mesh");
    auto file = existing_file(j["file"], at + "/file");
    if (!file) return file.status();
    const std::string ext = file->extension().string();
    if (ext != ".obj" && ext != ".OBJ" && ext != ".ply" && ext != ".PLY")
      return fail(at + "/file", fmt::format("unsupported mesh format \"{}\"; expected .obj or .ply", ext));
    obj.file = *file;
    if (j.contains("material") && j.contains("texture"))
      return fail(at, "expected at most one of \"material\" or \"texture\"");
    if (j.contains("material")) {
      auto m = lookup(j["material"], at + "/material", mats, "material");
      if (!m) return m.status();
      obj.material = *m;
    }
    for (const char* key : {"repeat", "self_shadow", "interreflection"})
      if (j.contains(key) && !j.contains("texture"))
        return fail(at + "/" + key, fmt::format("\"{}\" applies to textured meshes only", key));
    // The texture coordinates times the repeat are texture space; checked
    // against the mesh where it is loaded (renderer/textured_mesh.h).
    if (j.contains("texture")) LOOM_RETURN_IF_ERROR(texture_and_repeat(j, at, obj, texs));
    return Status::ok();
  }

  Result<Scene> parse(std::string_view text) const {
    json root;
    try {
      root = json::parse(text.begin(), text.end());
    } catch (const json::parse_error& e) {
      // nlohmann's message carries the line and column.
      std::string what = e.what();
      if (auto p = what.find("parse error"); p != std::string::npos) what = what.substr(p);
      return Status::error(fmt::format("{}: not valid JSON: {}", source_, what));
    } catch (const json::out_of_range& e) {
      // A number beyond double's range (1e400): found by fuzzing.
      std::string what = e.what();
      if (auto p = what.find("number overflow"); p != std::string::npos) what = what.substr(p);
      return Status::error(fmt::format("{}: not valid JSON: {}", source_, what));
    }
    Scene scene;
    if (!root.is_object()) return fail("", fmt::format("expected a JSON object, found {}", type_name(root)));
    LOOM_RETURN_IF_ERROR(expect_keys(root, "", {"camera", "materials", "textures", "objects", "description"}));
    if (!root.contains("camera")) return fail("", "missing \"camera\"");
    LOOM_RETURN_IF_ERROR(camera(root["camera"], scene.camera));
    std::map<std::string, int> mats, texs;
    if (root.contains("materials")) LOOM_RETURN_IF_ERROR(materials(root["materials"], scene, mats));
    if (root.contains("textures")) LOOM_RETURN_IF_ERROR(textures(root["textures"], scene, texs));
    if (!root.contains("objects")) return fail("", "missing \"objects\"; expected an array of quads and meshes");
    const json& objects = root["objects"];
    if (!objects.is_array()) return fail("/objects", fmt::format("expected an array, found {}", type_name(objects)));
    if (objects.size() > kMaxSceneObjects)
      return fail("/objects", fmt::format("{} objects is more than the limit of {}", objects.size(), kMaxSceneObjects));
    for (size_t i = 0; i < objects.size(); ++i) {
      const std::string at = "/objects/" + std::to_string(i);
      const json& o = objects[i];
      if (!o.is_object()) return fail(at, fmt::format("expected an object, found {}", type_name(o)));
      if (!o.contains("type") || !o["type"].is_string())
        return fail(at, "missing \"type\"; expected \"quad\" or \"mesh\"");
      SceneObject obj;
      obj.location = at;
      const std::string type = o["type"].get<std::string>();
      if (type == "quad") {
        obj.type = ObjectType::kQuad;
        LOOM_RETURN_IF_ERROR(quad(o, at, obj, mats, texs));
      } else if (type == "mesh") {
        obj.type = ObjectType::kMesh;
        LOOM_RETURN_IF_ERROR(mesh(o, at, obj, mats, texs));
      } else {
        return fail(at + "/type", fmt::format("unknown object type \"{}\"; expected \"quad\" or \"mesh\"", type));
      }
      scene.objects.push_back(std::move(obj));
    }
    return scene;
  }

 private:
  std::string source_;
  std::filesystem::path base_dir_;
};

}  // namespace

bool Scene::has_textures() const {
  for (const auto& o : objects)
    if (o.texture >= 0) return true;
  return false;
}

Result<Scene> parse_scene(std::string_view json_text, const std::string& source_name,
                          const std::filesystem::path& base_dir) {
  return Parser(source_name, base_dir).parse(json_text);
}

Result<Scene> load_scene(const std::filesystem::path& path) {
  auto text = read_file(path);
  if (!text) return text.status();
  auto scene = parse_scene(*text, path.string(), path.parent_path().empty() ? "." : path.parent_path());
  if (!scene) return scene.status();
  scene->path = path;
  return scene;
}

}  // namespace loom
