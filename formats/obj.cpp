// The OBJ+MTL reader (through tinyobjloader) and the OBJ writer (mesh_io.h).
//
// tinyobjloader trusts its input: it reads "nan" as 0, skips faces with bad
// indices and, while triangulating, reads vertices at unchecked indices. So an
// OBJ is first scanned here (numbers, counts, index ranges, mtllib files) and
// only then handed to tinyobjloader, whose output is checked once more.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <istream>
#include <iterator>
#include <map>
#include <optional>
#include <set>
#include <streambuf>
#include <string_view>
#include <system_error>
#include <utility>

#include <fmt/format.h>

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wdouble-promotion"
#pragma GCC diagnostic ignored "-Wnon-virtual-dtor"
#pragma GCC diagnostic ignored "-Wpedantic"
#include <tiny_obj_loader.h>
#pragma GCC diagnostic pop

#include "common/atomic_file.h"
#include "formats/mesh_io.h"
#include "formats/mesh_parse.h"

namespace loom {
namespace {

namespace fs = std::filesystem;
using namespace mesh_detail;

// ---------------------------------------------------------------------------
// Text helpers of the OBJ and MTL readers.

// Calls fn(line, line_number) for each line, ending lines at "\n", "\r\n" or "\r"
// as tinyobjloader does, so that line numbers agree with its messages.
template <typename Fn>
Status for_each_line(std::string_view text, Fn&& fn) {
  size_t line_number = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    size_t end = text.find_first_of("\r\n", pos);
    if (end == std::string_view::npos) end = text.size();
    ++line_number;
    LOOM_RETURN_IF_ERROR(fn(text.substr(pos, end - pos), line_number));
    pos = end;
    if (pos < text.size()) pos += (text[pos] == '\r' && pos + 1 < text.size() && text[pos + 1] == '\n') ? 2 : 1;
  }
  return Status::ok();
}

Status check_text(const fs::path& path, std::string_view text) {
  if (const size_t nul = text.find('\0'); nul != std::string_view::npos)
    return error("{}: contains a NUL byte at offset {}; it is not a text file", path.string(), nul);
  return Status::ok();
}

// A read-only std::streambuf over bytes that live elsewhere (no copy).
class ViewStreambuf : public std::streambuf {
 public:
  explicit ViewStreambuf(std::string_view text) {
    char* begin = const_cast<char*>(text.data());  // get area only: never written
    setg(begin, begin, begin + text.size());
  }
};

// ---------------------------------------------------------------------------
// OBJ + MTL.

constexpr std::string_view kMtlColorKeywords[] = {"Ka", "Kd", "Ks", "Ke", "Kt", "Tf"};

// Checks the colour lines of an MTL and rewrites one-value colours ("Kd 0.5")
// as three (tinyobjloader would read the missing ones as 0). Records which file
// defines each material.
Status normalize_mtl(const fs::path& path, std::string_view text, std::string* out,
                     std::map<std::string, fs::path>* source_of) {
  out->clear();
  out->reserve(text.size() + 64);
  return for_each_line(text, [&](std::string_view raw, size_t line_number) -> Status {
    const std::string_view line = trim(raw);
    std::string_view rest = line;
    const std::string_view keyword = next_word(rest);
    if (keyword == "newmtl" && line.size() > 6 && is_blank(line[6])) {
      // tinyobjloader's name: everything after "newmtl" and one blank.
      source_of->emplace(std::string(line.substr(7)), path);
    }
    const bool is_color = std::find(std::begin(kMtlColorKeywords), std::end(kMtlColorKeywords),
                                    keyword) != std::end(kMtlColorKeywords);
    if (!is_color) {
      out->append(raw);
      out->push_back('\n');
      return Status::ok();
    }
    std::string_view values[4];
    size_t count = 0;
    for (std::string_view word = next_word(rest); !word.empty(); word = next_word(rest)) {
      if (word == "spectral" || word == "xyz")
        return error("{}: line {}: {} {} colours are not supported; give r g b", path.string(),
                     line_number, keyword, word);
      double value = 0;
      float value_f = 0;
      if (!parse_real(word, &value) || !to_float(value, &value_f))
        return error("{}: line {}: {} value {} is not a finite number", path.string(), line_number,
                     keyword, quoted(word));
      if (count == 3)
        return error("{}: line {}: {} has more than 3 values", path.string(), line_number, keyword);
      values[count++] = word;
    }
    if (count == 0)
      return error("{}: line {}: {} has no values", path.string(), line_number, keyword);
    if (count == 2)
      return error("{}: line {}: {} has 2 values; give 1 (grey) or 3 (r g b)", path.string(),
                   line_number, keyword);
    if (count == 1) values[1] = values[2] = values[0];
    fmt::format_to(std::back_inserter(*out), "{} {} {} {}\n", keyword, values[0], values[1], values[2]);
    return Status::ok();
  });
}

// Feeds tinyobjloader the MTL files of `mtllib` lines from the OBJ's folder,
// checked and normalized; remembers the first error.
class MtlReader final : public tinyobj::MaterialReader {
 public:
  explicit MtlReader(fs::path folder) : folder_(std::move(folder)) {}

  bool operator()(const std::string& name, std::vector<tinyobj::material_t>* materials,
                  std::map<std::string, int>* name_to_index, std::string* warn,
                  std::string* err) override {
    const fs::path path = folder_ / name;
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) return false;
    Result<std::string> text = read_file(path);
    Status status = text ? check_text(path, *text) : text.status();
    std::string normalized;
    if (status) status = normalize_mtl(path, *text, &normalized, &source_of_);
    if (!status) {
      if (status_) status_ = std::move(status);
      return false;
    }
    ViewStreambuf buffer(normalized);
    std::istream stream(&buffer);
    tinyobj::LoadMtl(name_to_index, materials, &stream, warn, err);
    return true;
  }

  const Status& status() const { return status_; }
  // The MTL that defines a material, for error messages.
  fs::path source_of(const std::string& material, const fs::path& fallback) const {
    const auto it = source_of_.find(material);
    return it == source_of_.end() ? fallback : it->second;
  }

 private:
  fs::path folder_;
  Status status_;
  std::map<std::string, fs::path> source_of_;
};

struct ObjScan {
  std::vector<Vec3> positions;
  size_t triangle_count = 0;
  std::vector<std::pair<std::string, size_t>> usemtl;  // name, line
};

// The names of an mtllib line, split at spaces, a backslash escaping the next
// character (as tinyobjloader splits them).
std::vector<std::string> mtllib_names(std::string_view rest) {
  std::vector<std::string> names;
  std::string current;
  for (size_t i = 0; i < rest.size(); ++i) {
    if (rest[i] == '\\' && i + 1 < rest.size()) {
      current += rest[++i];
    } else if (rest[i] == ' ') {
      if (!current.empty()) names.push_back(std::move(current));
      current.clear();
    } else {
      current += rest[i];
    }
  }
  if (!current.empty()) names.push_back(std::move(current));
  return names;
}

// Everything tinyobjloader does not check: coordinates, counts, polygon sizes,
// index ranges, mtllib files. Uses tinyobjloader's rules for what a line is.
Status scan_obj(const fs::path& path, std::string_view text, const fs::path& folder, ObjScan* scan) {
  const std::string file = path.string();
  int64_t max_index = 0;  // largest positive (1-based) face index and its line
  size_t max_index_line = 0;
  size_t texcoords = 0;
  LOOM_RETURN_IF_ERROR(for_each_line(text, [&](std::string_view line, size_t line_number) -> Status {
    while (!line.empty() && is_blank(line.front())) line.remove_prefix(1);
    if (line.size() >= 2 && line[0] == 'v' && is_blank(line[1])) {
      const size_t vertex = scan->positions.size() + 1;
      if (vertex > kMaxMeshVertices)
        return error("{}: line {}: more than {} vertices; Loom refuses meshes this large", file,
                     line_number, kMaxMeshVertices);
      std::string_view rest = line.substr(2);
      float xyz[3];
      for (float& c : xyz) {
        const std::string_view word = next_word(rest);
        if (word.empty())
          return error("{}: line {}: vertex {} has fewer than 3 coordinates", file, line_number, vertex);
        double value = 0;
        if (!parse_real(word, &value))
          return error("{}: line {}: vertex {} coordinate {} is not a number", file, line_number,
                       vertex, quoted(word));
        if (!to_float(value, &c))
          return error("{}: line {}: vertex {} has a non-finite coordinate {} (or one beyond float range)",
                       file, line_number, vertex, quoted(word));
        if (std::fabs(c) > kMaxMeshCoordinate)
          return error("{}: line {}: vertex {} has coordinate {} beyond the limit of +-{:g}", file, line_number,
                       vertex, quoted(word), kMaxMeshCoordinate);
      }
      scan->positions.emplace_back(xyz[0], xyz[1], xyz[2]);
      return Status::ok();
    }
    if (line.size() >= 3 && line[0] == 'v' && line[1] == 't' && is_blank(line[2])) {
      // Texture coordinates: u and v finite numbers (tinyobjloader would read
      // "nan" or "1e99" as something else without a word).
      ++texcoords;
      std::string_view rest = line.substr(3);
      for (int k = 0; k < 2; ++k) {
        const std::string_view word = next_word(rest);
        if (word.empty())
          return error("{}: line {}: texture coordinate {} has fewer than 2 values", file, line_number, texcoords);
        double value = 0;
        float c = 0;
        if (!parse_real(word, &value) || !to_float(value, &c))
          return error("{}: line {}: texture coordinate {} has a value {} that is not a finite number", file,
                       line_number, texcoords, quoted(word));
      }
      return Status::ok();
    }
    if (line.size() >= 2 && line[0] == 'f' && is_blank(line[1])) {
      std::string_view rest = line.substr(2);
      size_t corners = 0;
      for (std::string_view word = next_word(rest); !word.empty(); word = next_word(rest)) {
        if (++corners > kMaxObjPolygonVertices)
          return error("{}: line {}: face has more than {} vertices", file, line_number,
                       kMaxObjPolygonVertices);
        const std::string_view index_word = word.substr(0, word.find('/'));
        int64_t index = 0;
        if (!parse_integer(index_word, &index) || index == 0)
          return error("{}: line {}: face vertex {} is not a valid index (OBJ indices start at 1)",
                       file, line_number, quoted(word));
        const auto count = static_cast<int64_t>(scan->positions.size());
        if (index < 0) {
          // Relative to the vertices so far.
          if (index < -count)
            return error("{}: line {}: face vertex index {} is out of range: only {} vertices precede it",
                         file, line_number, index, count);
        } else if (index > max_index) {
          max_index = index;
          max_index_line = line_number;
        }
      }
      if (corners < 3)
        return error("{}: line {}: face has {} vertices; a face needs at least 3", file, line_number,
                     corners);
      scan->triangle_count += corners - 2;
      if (scan->triangle_count > kMaxMeshTriangles)
        return error("{}: line {}: more than {} triangles; Loom refuses meshes this large", file,
                     line_number, kMaxMeshTriangles);
      return Status::ok();
    }
    if (line.starts_with("usemtl")) {
      std::string_view rest = line.substr(6);
      scan->usemtl.emplace_back(std::string(next_word(rest)), line_number);
      return Status::ok();
    }
    if (line.size() >= 7 && line.starts_with("mtllib") && is_blank(line[6])) {
      const std::vector<std::string> names = mtllib_names(line.substr(7));
      if (names.empty()) return Status::ok();
      std::error_code ec;
      for (const std::string& name : names)
        if (fs::is_regular_file(folder / name, ec)) return Status::ok();
      return error("{}: line {}: material library {} not found", file, line_number,
                   (folder / names.front()).string());
    }
    return Status::ok();
  }));
  if (max_index > static_cast<int64_t>(scan->positions.size()))
    return error("{}: line {}: face vertex index {} is out of range: the file has {} vertices", file,
                 max_index_line, max_index, scan->positions.size());
  if (scan->triangle_count == 0) return error("{}: contains no faces", file);
  return Status::ok();
}

bool in_unit_interval(Rgb c) {
  for (int i = 0; i < 3; ++i)
    if (!(c[i] >= 0.0f && c[i] <= 1.0f)) return false;
  return true;
}

Status check_material(const fs::path& where, const MeshMaterial& m) {
  const Rgb& kd = m.reflectance;
  const Rgb& tf = m.transmittance;
  const Rgb& ke = m.emission;
  if (!in_unit_interval(kd))
    return error("{}: material '{}' has reflectance Kd ({}, {}, {}) outside [0, 1]", where.string(),
                 m.name, kd.r, kd.g, kd.b);
  if (!in_unit_interval(tf))
    return error("{}: material '{}' has transmittance Tf ({}, {}, {}) outside [0, 1]", where.string(),
                 m.name, tf.r, tf.g, tf.b);
  if (!is_finite(ke) || ke.r < 0.0f || ke.g < 0.0f || ke.b < 0.0f)
    return error("{}: material '{}' has negative or non-finite emission Ke ({}, {}, {})",
                 where.string(), m.name, ke.r, ke.g, ke.b);
  return Status::ok();
}

// tinyobjloader's messages, one line, for embedding in a sentence.
std::string one_line(std::string_view message) {
  std::string out;
  for (char c : trim(message)) out += (c == '\n' || c == '\r') ? ' ' : c;
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

Result<Mesh> load_obj_unguarded(const fs::path& path) {
  const std::string file = path.string();
  Result<std::string> text = read_file(path);
  if (!text) return text.status();
  LOOM_RETURN_IF_ERROR(check_text(path, *text));
  fs::path folder = path.parent_path();
  if (folder.empty()) folder = ".";

  ObjScan scan;
  LOOM_RETURN_IF_ERROR(scan_obj(path, *text, folder, &scan));

  // Polygons are kept whole (triangulate = false) and fanned below: tinyobjloader's
  // own triangulation is not a fan (shortest diagonal, ear clipping).
  tinyobj::attrib_t attrib;
  std::vector<tinyobj::shape_t> shapes;
  std::vector<tinyobj::material_t> tiny_materials;
  std::string warn, err;
  MtlReader mtl_reader(folder);
  ViewStreambuf buffer(*text);
  std::istream stream(&buffer);
  const bool parsed = tinyobj::LoadObj(&attrib, &shapes, &tiny_materials, &warn, &err, &stream,
                                       &mtl_reader, /*triangulate=*/false,
                                       /*default_vcols_fallback=*/false);
  if (const Status& mtl = mtl_reader.status(); !mtl) return mtl;
  if (!parsed || !err.empty())
    return error("{}: tinyobjloader could not read it: {}", file, one_line(err.empty() ? warn : err));
  if (warn.find("Failed to load material file") != std::string::npos)
    return error("{}: a material library could not be loaded: {}", file, one_line(warn));
  if (const size_t at = warn.find("material [ '"); at != std::string::npos) {
    const size_t begin = at + 12;
    const size_t end = warn.find("' ]", begin);
    const std::string name = warn.substr(begin, end == std::string::npos ? 0 : end - begin);
    size_t line = 0;
    for (const auto& [used, used_line] : scan.usemtl)
      if (used == name) {
        line = used_line;
        break;
      }
    return error("{}: line {}: usemtl names material '{}', which no earlier mtllib defines", file,
                 line, name);
  }

  Mesh mesh;
  mesh.positions = std::move(scan.positions);
  const size_t vertex_count = mesh.positions.size();
  if (attrib.vertices.size() != 3 * vertex_count)
    return error("{}: tinyobjloader read {} vertices where Loom counted {}", file,
                 attrib.vertices.size() / 3, vertex_count);

  for (const tinyobj::material_t& t : tiny_materials) {
    MeshMaterial m;
    m.name = t.name;
    m.reflectance = Rgb(t.diffuse[0], t.diffuse[1], t.diffuse[2]);
    m.transmittance = Rgb(t.transmittance[0], t.transmittance[1], t.transmittance[2]);
    m.emission = Rgb(t.emission[0], t.emission[1], t.emission[2]);
    LOOM_RETURN_IF_ERROR(check_material(mtl_reader.source_of(m.name, path), m));
    mesh.materials.push_back(std::move(m));
  }
  std::optional<uint32_t> default_material;

  mesh.indices.reserve(3 * scan.triangle_count);
  mesh.face_materials.reserve(scan.triangle_count);
  const size_t uv_count = attrib.texcoords.size() / 2;
  bool all_uvs = uv_count > 0;
  if (all_uvs) mesh.corner_uvs.reserve(3 * scan.triangle_count);
  for (const tinyobj::shape_t& shape : shapes) {
    const tinyobj::mesh_t& m = shape.mesh;
    if (m.material_ids.size() != m.num_face_vertices.size())
      return error("{}: tinyobjloader returned inconsistent faces", file);
    size_t offset = 0;
    for (size_t f = 0; f < m.num_face_vertices.size(); ++f) {
      const size_t corners = m.num_face_vertices[f];
      if (corners < 3 || offset + corners > m.indices.size())
        return error("{}: tinyobjloader returned a face with {} vertices", file, corners);
      for (size_t k = offset; k < offset + corners; ++k) {
        const int index = m.indices[k].vertex_index;
        if (index < 0 || static_cast<size_t>(index) >= vertex_count)
          return error("{}: face vertex index {} is out of range: the file has {} vertices", file,
                       index + 1, vertex_count);
      }
      const int material_id = m.material_ids[f];
      uint32_t material = 0;
      if (material_id < 0) {
        if (!default_material) {
          default_material = static_cast<uint32_t>(mesh.materials.size());
          mesh.materials.push_back(MeshMaterial{.name = "default"});
        }
        material = *default_material;
      } else if (static_cast<size_t>(material_id) < tiny_materials.size()) {
        material = static_cast<uint32_t>(material_id);
      } else {
        return error("{}: tinyobjloader returned material {} of {}", file, material_id,
                     tiny_materials.size());
      }
      const auto corner = [&](size_t k) {
        return static_cast<uint32_t>(m.indices[offset + k].vertex_index);
      };
      // Texture coordinates: kept only if every corner of every face has one.
      bool face_uvs = all_uvs;
      for (size_t k = offset; face_uvs && k < offset + corners; ++k) {
        const int t = m.indices[k].texcoord_index;
        face_uvs = t >= 0 && static_cast<size_t>(t) < uv_count;
      }
      if (all_uvs && !face_uvs) {
        all_uvs = false;
        mesh.first_triangle_without_uvs = mesh.triangle_count();
        mesh.corner_uvs.clear();
      }
      const auto uv = [&](size_t k) {
        const auto t = static_cast<size_t>(m.indices[offset + k].texcoord_index);
        return Vec2{attrib.texcoords[2 * t], attrib.texcoords[2 * t + 1]};
      };
      for (size_t k = 1; k + 1 < corners; ++k) {
        mesh.indices.insert(mesh.indices.end(), {corner(0), corner(k), corner(k + 1)});
        mesh.face_materials.push_back(material);
        if (all_uvs) mesh.corner_uvs.insert(mesh.corner_uvs.end(), {uv(0), uv(k), uv(k + 1)});
      }
      offset += corners;
    }
  }
  if (mesh.triangle_count() != scan.triangle_count)
    return error("{}: tinyobjloader returned {} triangles where Loom counted {}", file,
                 mesh.triangle_count(), scan.triangle_count);
  return mesh;
}

// ---------------------------------------------------------------------------
// OBJ writer.

// A material name that OBJ readers keep whole: one word, no control characters.
std::string obj_name(const std::string& name, size_t index) {
  std::string out;
  for (char c : name) {
    const auto u = static_cast<unsigned char>(c);
    out += (std::isspace(u) || std::iscntrl(u) || c == '#') ? '_' : c;
  }
  if (out.empty()) out = fmt::format("material_{}", index);
  return out;
}

Status check_writable(const fs::path& path, const Mesh& mesh) {
  const std::string file = path.string();
  if (mesh.indices.size() % 3 != 0)
    return error("{}: cannot write: {} indices is not a whole number of triangles", file,
                 mesh.indices.size());
  if (mesh.face_materials.size() != mesh.triangle_count())
    return error("{}: cannot write: {} face materials for {} triangles", file,
                 mesh.face_materials.size(), mesh.triangle_count());
  for (size_t i = 0; i < mesh.positions.size(); ++i)
    if (!is_finite(mesh.positions[i]))
      return error("{}: cannot write: vertex {} is not finite", file, i);
  for (size_t i = 0; i < mesh.indices.size(); ++i)
    if (mesh.indices[i] >= mesh.positions.size())
      return error("{}: cannot write: triangle {} refers to vertex {} of {}", file, i / 3,
                   mesh.indices[i], mesh.positions.size());
  for (size_t t = 0; t < mesh.face_materials.size(); ++t)
    if (mesh.face_materials[t] >= mesh.materials.size())
      return error("{}: cannot write: triangle {} has material {} of {}", file, t,
                   mesh.face_materials[t], mesh.materials.size());
  for (const MeshMaterial& m : mesh.materials)
    if (!is_finite(m.reflectance) || !is_finite(m.transmittance) || !is_finite(m.emission))
      return error("{}: cannot write: material '{}' has a non-finite colour", file, m.name);
  return Status::ok();
}

}  // namespace

Result<Mesh> load_obj(const std::filesystem::path& path) { return guarded(path, load_obj_unguarded); }

Status write_obj(const std::filesystem::path& path, const Mesh& mesh) {
  LOOM_RETURN_IF_ERROR(check_writable(path, mesh));
  fs::path mtl_path = path;
  mtl_path.replace_extension(".mtl");
  if (mtl_path == path) return error("{}: cannot write an OBJ over its own .mtl", path.string());

  // Unique one-word names, in material order.
  std::vector<std::string> names;
  std::set<std::string> taken;
  for (size_t m = 0; m < mesh.materials.size(); ++m) {
    std::string name = obj_name(mesh.materials[m].name, m);
    for (size_t n = 2; taken.count(name); ++n) name = fmt::format("{}_{}", obj_name(mesh.materials[m].name, m), n);
    taken.insert(name);
    names.push_back(std::move(name));
  }

  fmt::memory_buffer mtl;
  fmt::format_to(std::back_inserter(mtl), "# Loom materials: Kd reflectance, Ke emission, Tf transmittance\n");
  for (size_t m = 0; m < mesh.materials.size(); ++m) {
    const MeshMaterial& mat = mesh.materials[m];
    fmt::format_to(std::back_inserter(mtl), "\nnewmtl {}\nKd {} {} {}\nKe {} {} {}\nTf {} {} {}\n",
                   names[m], mat.reflectance.r, mat.reflectance.g, mat.reflectance.b,
                   mat.emission.r, mat.emission.g, mat.emission.b, mat.transmittance.r,
                   mat.transmittance.g, mat.transmittance.b);
  }

  std::string mtl_name;
  for (char c : mtl_path.filename().string()) {
    if (c == ' ' || c == '\\') mtl_name += '\\';
    mtl_name += c;
  }
  fmt::memory_buffer obj;
  fmt::format_to(std::back_inserter(obj), "# Loom mesh: {} vertices, {} triangles\nmtllib {}\n",
                 mesh.positions.size(), mesh.triangle_count(), mtl_name);
  for (const Vec3& p : mesh.positions) fmt::format_to(std::back_inserter(obj), "v {} {} {}\n", p.x, p.y, p.z);
  for (size_t t = 0; t < mesh.triangle_count(); ++t) {
    if (t == 0 || mesh.face_materials[t] != mesh.face_materials[t - 1])
      fmt::format_to(std::back_inserter(obj), "usemtl {}\n", names[mesh.face_materials[t]]);
    fmt::format_to(std::back_inserter(obj), "f {} {} {}\n", mesh.indices[3 * t] + 1,
                   mesh.indices[3 * t + 1] + 1, mesh.indices[3 * t + 2] + 1);
  }

  // The MTL first, so that a finished OBJ never names a missing MTL.
  LOOM_RETURN_IF_ERROR(write_file_atomic(mtl_path, std::string_view(mtl.data(), mtl.size())));
  return write_file_atomic(path, std::string_view(obj.data(), obj.size()));
}

}  // namespace loom
