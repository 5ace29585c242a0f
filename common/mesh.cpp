// OBJ+MTL (through tinyobjloader) and PLY (hand-written) mesh loaders, and the
// OBJ writer.
//
// tinyobjloader trusts its input: it reads "nan" as 0, skips faces with bad
// indices and, while triangulating, reads vertices at unchecked indices. So an
// OBJ is first scanned here (numbers, counts, index ranges, mtllib files) and
// only then handed to tinyobjloader, whose output is checked once more. The PLY
// reader bounds every count by the limits and by the bytes that remain before it
// allocates, and checks every read.
#include "common/mesh.h"

#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <istream>
#include <iterator>
#include <limits>
#include <map>
#include <new>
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

namespace loom {
namespace {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------
// Text helpers shared by the OBJ, MTL and PLY readers.

constexpr bool is_blank(char c) { return c == ' ' || c == '\t'; }
constexpr bool is_space(char c) {
  return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f';
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && is_blank(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_blank(s.back())) s.remove_suffix(1);
  return s;
}

// The next blank-separated word of `s`, which is advanced past it; empty at the end.
std::string_view next_word(std::string_view& s) {
  size_t begin = 0;
  while (begin < s.size() && is_blank(s[begin])) ++begin;
  size_t end = begin;
  while (end < s.size() && !is_blank(s[end])) ++end;
  const std::string_view word = s.substr(begin, end - begin);
  s.remove_prefix(end);
  return word;
}

// A word for an error message: at most 40 characters, control bytes shown as '?'.
std::string quoted(std::string_view word) {
  std::string out;
  for (char c : word.substr(0, 40)) out += std::isprint(static_cast<unsigned char>(c)) ? c : '?';
  if (word.size() > 40) out += "...";
  return "'" + out + "'";
}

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

// Parses a whole word as a real number ("nan" and "inf" parse: callers check).
bool parse_real(std::string_view word, double* value) {
  if (word.size() > 1 && word[0] == '+' && word[1] != '+' && word[1] != '-') word.remove_prefix(1);
  if (word.empty()) return false;
  const char* end = word.data() + word.size();
  const auto [ptr, ec] = std::from_chars(word.data(), end, *value);
  if (ptr != end) return false;
  if (ec == std::errc()) return true;
  if (ec == std::errc::result_out_of_range) {
    // Overflow or underflow: strtod says which (±HUGE_VAL, or a tiny value).
    const std::string copy(word);
    *value = std::strtod(copy.c_str(), nullptr);
    return true;
  }
  return false;
}

// Parses a whole word as a decimal integer.
bool parse_integer(std::string_view word, int64_t* value) {
  if (word.size() > 1 && word[0] == '+' && word[1] != '+' && word[1] != '-') word.remove_prefix(1);
  if (word.empty()) return false;
  const char* end = word.data() + word.size();
  const auto [ptr, ec] = std::from_chars(word.data(), end, *value);
  return ec == std::errc() && ptr == end;
}

// A double that is finite and within float range, as a float.
bool to_float(double value, float* out) {
  if (!(std::fabs(value) <= static_cast<double>(std::numeric_limits<float>::max()))) return false;
  *out = static_cast<float>(value);
  return true;
}

float max_abs(Vec3 p) { return std::max({std::fabs(p.x), std::fabs(p.y), std::fabs(p.z)}); }

bool is_integral(double v) { return std::isfinite(v) && std::floor(v) == v; }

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
      for (size_t k = 1; k + 1 < corners; ++k) {
        mesh.indices.insert(mesh.indices.end(), {corner(0), corner(k), corner(k + 1)});
        mesh.face_materials.push_back(material);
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
// PLY.

enum class PlyType : uint8_t { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

std::optional<PlyType> ply_type(std::string_view name) {
  static constexpr std::pair<std::string_view, PlyType> kNames[] = {
      {"char", PlyType::kInt8},     {"int8", PlyType::kInt8},       {"uchar", PlyType::kUint8},
      {"uint8", PlyType::kUint8},   {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUint16}, {"uint16", PlyType::kUint16},   {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},   {"uint", PlyType::kUint32},     {"uint32", PlyType::kUint32},
      {"float", PlyType::kFloat32}, {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64}};
  for (const auto& [n, t] : kNames)
    if (n == name) return t;
  return std::nullopt;
}

size_t ply_size(PlyType t) {
  switch (t) {
    case PlyType::kInt8: case PlyType::kUint8: return 1;
    case PlyType::kInt16: case PlyType::kUint16: return 2;
    case PlyType::kInt32: case PlyType::kUint32: case PlyType::kFloat32: return 4;
    case PlyType::kFloat64: return 8;
  }
  return 8;
}

bool ply_is_integer(PlyType t) { return t != PlyType::kFloat32 && t != PlyType::kFloat64; }

const char* ply_type_name(PlyType t) {
  switch (t) {
    case PlyType::kInt8: return "char";
    case PlyType::kUint8: return "uchar";
    case PlyType::kInt16: return "short";
    case PlyType::kUint16: return "ushort";
    case PlyType::kInt32: return "int";
    case PlyType::kUint32: return "uint";
    case PlyType::kFloat32: return "float";
    case PlyType::kFloat64: return "double";
  }
  return "?";
}

// The range of an integer type, for checking ascii values.
std::pair<int64_t, int64_t> ply_range(PlyType t) {
  switch (t) {
    case PlyType::kInt8: return {-128, 127};
    case PlyType::kUint8: return {0, 255};
    case PlyType::kInt16: return {-32768, 32767};
    case PlyType::kUint16: return {0, 65535};
    case PlyType::kInt32: return {-2147483648LL, 2147483647LL};
    case PlyType::kUint32: return {0, 4294967295LL};
    default: return {0, 0};
  }
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kUint8;  // the item type for lists
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

enum class PlyFormat { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct PlyHeader {
  PlyFormat format = PlyFormat::kAscii;
  std::vector<PlyElement> elements;
  size_t data_offset = 0;  // first byte after "end_header\n"
};

constexpr size_t kMaxPlyElements = 64;
constexpr size_t kMaxPlyProperties = 256;
constexpr uint64_t kMaxPlyElementCount = uint64_t(1) << 30;

Status parse_ply_header(const fs::path& path, std::string_view text, PlyHeader* header) {
  const std::string file = path.string();
  bool have_format = false;
  size_t pos = 0;
  for (size_t line_number = 1;; ++line_number) {
    const size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) {
      if (line_number == 1 && !text.starts_with("ply"))
        return error("{}: not a PLY file: it does not start with \"ply\"", file);
      return error("{}: truncated header: no end_header line", file);
    }
    std::string_view line = text.substr(pos, end - pos);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    pos = end + 1;
    if (line_number == 1) {
      if (trim(line) != "ply") return error("{}: not a PLY file: it does not start with \"ply\"", file);
      continue;
    }
    std::vector<std::string_view> words;
    std::string_view rest = line;
    for (std::string_view w = next_word(rest); !w.empty(); w = next_word(rest)) words.push_back(w);
    if (words.empty()) continue;
    const std::string_view keyword = words[0];
    if (keyword == "comment" || keyword == "obj_info") continue;
    if (keyword == "end_header") break;
    if (keyword == "format") {
      if (have_format) return error("{}: header line {}: a second format line", file, line_number);
      if (words.size() != 3)
        return error("{}: header line {}: expected \"format <type> 1.0\"", file, line_number);
      if (words[1] == "ascii") header->format = PlyFormat::kAscii;
      else if (words[1] == "binary_little_endian") header->format = PlyFormat::kBinaryLittleEndian;
      else if (words[1] == "binary_big_endian") header->format = PlyFormat::kBinaryBigEndian;
      else return error("{}: header line {}: unknown format {}", file, line_number, quoted(words[1]));
      have_format = true;
      continue;
    }
    if (keyword == "element") {
      int64_t count = 0;
      if (words.size() != 3)
        return error("{}: header line {}: expected \"element <name> <count>\"", file, line_number);
      if (!parse_integer(words[2], &count) || count < 0)
        return error("{}: header line {}: element count {} is not a non-negative integer", file,
                     line_number, quoted(words[2]));
      if (header->elements.size() == kMaxPlyElements)
        return error("{}: header line {}: more than {} elements", file, line_number, kMaxPlyElements);
      for (const PlyElement& e : header->elements)
        if (e.name == words[1])
          return error("{}: header line {}: a second element '{}'", file, line_number, e.name);
      header->elements.push_back(PlyElement{std::string(words[1]), static_cast<uint64_t>(count), {}});
      continue;
    }
    if (keyword == "property") {
      if (header->elements.empty())
        return error("{}: header line {}: property before any element", file, line_number);
      PlyElement& element = header->elements.back();
      if (element.properties.size() == kMaxPlyProperties)
        return error("{}: header line {}: more than {} properties in element '{}'", file, line_number,
                     kMaxPlyProperties, element.name);
      PlyProperty property;
      if (words.size() >= 2 && words[1] == "list") {
        if (words.size() != 5)
          return error("{}: header line {}: expected \"property list <count type> <type> <name>\"",
                       file, line_number);
        const auto count_type = ply_type(words[2]);
        const auto item_type = ply_type(words[3]);
        if (!count_type || !ply_is_integer(*count_type))
          return error("{}: header line {}: list count type {} is not an integer type", file,
                       line_number, quoted(words[2]));
        if (!item_type)
          return error("{}: header line {}: unknown property type {}", file, line_number,
                       quoted(words[3]));
        property = PlyProperty{std::string(words[4]), *item_type, true, *count_type};
      } else {
        if (words.size() != 3)
          return error("{}: header line {}: expected \"property <type> <name>\"", file, line_number);
        const auto type = ply_type(words[1]);
        if (!type)
          return error("{}: header line {}: unknown property type {}", file, line_number,
                       quoted(words[1]));
        property = PlyProperty{std::string(words[2]), *type, false, PlyType::kUint8};
      }
      for (const PlyProperty& p : element.properties)
        if (p.name == property.name)
          return error("{}: header line {}: a second property '{}' in element '{}'", file,
                       line_number, p.name, element.name);
      element.properties.push_back(std::move(property));
      continue;
    }
    return error("{}: header line {}: unknown keyword {}", file, line_number, quoted(keyword));
  }
  if (!have_format) return error("{}: bad header: no format line", file);
  header->data_offset = pos;
  return Status::ok();
}

// Reads the values after the header one at a time, ascii or binary, each read
// checked against the end of the file.
class PlyValues {
 public:
  PlyValues(const fs::path& path, std::string_view file_bytes, size_t data_offset, PlyFormat format)
      : path_(path), bytes_(file_bytes), pos_(data_offset), format_(format) {}

  size_t remaining() const { return bytes_.size() - pos_; }

  // One value of `type`; `element`/`index` name it in errors.
  Status read(PlyType type, const PlyElement& element, uint64_t index, double* value) {
    if (format_ == PlyFormat::kAscii) return read_ascii(type, element, index, value);
    const size_t size = ply_size(type);
    if (remaining() < size) return truncated(element, index);
    uint64_t bits = 0;
    for (size_t i = 0; i < size; ++i) {
      const auto byte = static_cast<uint64_t>(static_cast<unsigned char>(bytes_[pos_ + i]));
      if (format_ == PlyFormat::kBinaryLittleEndian) bits |= byte << (8 * i);
      else bits = (bits << 8) | byte;
    }
    pos_ += size;
    switch (type) {
      case PlyType::kInt8: *value = static_cast<int8_t>(static_cast<uint8_t>(bits)); break;
      case PlyType::kUint8: *value = static_cast<uint8_t>(bits); break;
      case PlyType::kInt16: *value = static_cast<int16_t>(static_cast<uint16_t>(bits)); break;
      case PlyType::kUint16: *value = static_cast<uint16_t>(bits); break;
      case PlyType::kInt32: *value = static_cast<int32_t>(static_cast<uint32_t>(bits)); break;
      case PlyType::kUint32: *value = static_cast<uint32_t>(bits); break;
      case PlyType::kFloat32:
        *value = static_cast<double>(std::bit_cast<float>(static_cast<uint32_t>(bits)));
        break;
      case PlyType::kFloat64: *value = std::bit_cast<double>(bits); break;
    }
    return Status::ok();
  }

  Status skip(PlyType type, uint64_t count, const PlyElement& element, uint64_t index) {
    if (format_ != PlyFormat::kAscii) {
      // count < 2^32 and size <= 8: no overflow.
      if (count * ply_size(type) > remaining()) return truncated(element, index);
      pos_ += count * ply_size(type);
      return Status::ok();
    }
    double ignored = 0;
    for (uint64_t i = 0; i < count; ++i) LOOM_RETURN_IF_ERROR(read_ascii(type, element, index, &ignored));
    return Status::ok();
  }

 private:
  Status read_ascii(PlyType type, const PlyElement& element, uint64_t index, double* value) {
    while (pos_ < bytes_.size() && is_space(bytes_[pos_])) ++pos_;
    if (pos_ == bytes_.size()) return truncated(element, index);
    size_t end = pos_;
    while (end < bytes_.size() && !is_space(bytes_[end])) ++end;
    const std::string_view word = bytes_.substr(pos_, end - pos_);
    pos_ = end;
    if (ply_is_integer(type)) {
      int64_t v = 0;
      const auto [lo, hi] = ply_range(type);
      if (!parse_integer(word, &v) || v < lo || v > hi)
        return error("{}: {} {}: {} is not a valid {}", path_.string(), element.name, index,
                     quoted(word), ply_type_name(type));
      *value = static_cast<double>(v);
      return Status::ok();
    }
    if (!parse_real(word, value))
      return error("{}: {} {}: {} is not a number", path_.string(), element.name, index, quoted(word));
    return Status::ok();
  }

  Status truncated(const PlyElement& element, uint64_t index) const {
    return error("{}: truncated: the file ends inside {} {} of {} ({} bytes in all)", path_.string(),
                 element.name, index, element.count, bytes_.size());
  }

  const fs::path& path_;
  std::string_view bytes_;
  size_t pos_;
  PlyFormat format_;
};

const PlyProperty* find_property(const PlyElement& e, std::string_view name) {
  for (const PlyProperty& p : e.properties)
    if (p.name == name) return &p;
  return nullptr;
}

Result<Mesh> load_ply_unguarded(const fs::path& path) {
  const std::string file = path.string();
  Result<std::string> bytes = read_file(path);
  if (!bytes) return bytes.status();
  PlyHeader header;
  LOOM_RETURN_IF_ERROR(parse_ply_header(path, *bytes, &header));

  // Which elements and properties hold the mesh.
  const PlyElement* vertex = nullptr;
  const PlyElement* face = nullptr;
  for (const PlyElement& e : header.elements) {
    if (e.count > kMaxPlyElementCount)
      return error("{}: element '{}' declares {} items, more than Loom accepts", file, e.name, e.count);
    if (e.name == "vertex") vertex = &e;
    if (e.name == "face") face = &e;
  }
  if (!vertex) return error("{}: bad header: no vertex element", file);
  const PlyProperty* xyz[3] = {find_property(*vertex, "x"), find_property(*vertex, "y"),
                               find_property(*vertex, "z")};
  for (const PlyProperty* p : xyz)
    if (!p || p->is_list)
      return error("{}: bad header: element vertex needs scalar properties x, y and z", file);
  if (vertex->count > kMaxMeshVertices)
    return error("{}: declares {} vertices, more than the {} Loom accepts", file, vertex->count,
                 kMaxMeshVertices);
  if (!face || face->count == 0) return error("{}: contains no faces", file);
  if (face->count > kMaxMeshTriangles)
    return error("{}: declares {} faces, more than the {} Loom accepts", file, face->count,
                 kMaxMeshTriangles);
  const PlyProperty* corners = find_property(*face, "vertex_indices");
  if (!corners) corners = find_property(*face, "vertex_index");
  if (!corners || !corners->is_list || !ply_is_integer(corners->type))
    return error("{}: bad header: element face needs an integer list property vertex_indices", file);
  const PlyProperty* material = find_property(*face, "material");
  if (material && material->is_list)
    return error("{}: bad header: face property material must be a single integer, not a list", file);

  // The least number of bytes the declared elements can take: refuses counts the
  // file cannot hold before anything is allocated for them.
  const bool ascii = header.format == PlyFormat::kAscii;
  uint64_t least_bytes = 0;
  for (const PlyElement& e : header.elements) {
    uint64_t per_item = 0;
    for (const PlyProperty& p : e.properties) {
      const uint64_t least_items = (&p == corners) ? 3 : 0;
      if (ascii) per_item += 2 * (1 + least_items);  // a number and a separator each
      else per_item += p.is_list ? ply_size(p.count_type) + least_items * ply_size(p.type)
                                 : ply_size(p.type);
    }
    least_bytes += e.count * per_item;  // < 2^30 * 256 * 32
  }
  if (ascii && least_bytes > 0) least_bytes -= 1;  // the last number needs no separator
  const size_t data_bytes = bytes->size() - header.data_offset;
  if (least_bytes > data_bytes)
    return error("{}: truncated: the header declares {} vertices and {} faces, which need at least "
                 "{} bytes, but {} bytes follow the header",
                 file, vertex->count, face->count, least_bytes, data_bytes);

  Mesh mesh;
  mesh.positions.reserve(vertex->count);
  mesh.indices.reserve(3 * face->count);
  mesh.face_materials.reserve(face->count);
  uint32_t max_material = 0;
  std::vector<uint32_t> polygon;
  polygon.reserve(kMaxPolygonVertices);
  PlyValues values(path, *bytes, header.data_offset, header.format);

  for (const PlyElement& e : header.elements) {
    if (e.properties.empty()) continue;
    for (uint64_t i = 0; i < e.count; ++i) {
      double xyz_value[3] = {0, 0, 0};
      uint32_t face_material = 0;
      polygon.clear();
      for (const PlyProperty& p : e.properties) {
        double value = 0;
        if (p.is_list) {
          LOOM_RETURN_IF_ERROR(values.read(p.count_type, e, i, &value));
          if (value < 0)
            return error("{}: {} {}: negative list length {}", file, e.name, i, value);
          const auto length = static_cast<uint64_t>(value);
          if (&e != face || &p != corners) {
            LOOM_RETURN_IF_ERROR(values.skip(p.type, length, e, i));
            continue;
          }
          if (length < 3)
            return error("{}: face {} has {} vertices; a face needs at least 3", file, i, length);
          if (length > kMaxPolygonVertices)
            return error("{}: face {} has {} vertices, more than the {} Loom accepts", file, i,
                         length, kMaxPolygonVertices);
          for (uint64_t k = 0; k < length; ++k) {
            LOOM_RETURN_IF_ERROR(values.read(p.type, e, i, &value));
            if (!(value >= 0 && value < static_cast<double>(vertex->count)))
              return error("{}: face {} refers to vertex {}, but the file has {} vertices", file, i,
                           value, vertex->count);
            polygon.push_back(static_cast<uint32_t>(value));
          }
          continue;
        }
        LOOM_RETURN_IF_ERROR(values.read(p.type, e, i, &value));
        if (&e == vertex) {
          for (int c = 0; c < 3; ++c)
            if (&p == xyz[c]) xyz_value[c] = value;
        } else if (&e == face && &p == material) {
          if (!is_integral(value) || value < 0 || value >= static_cast<double>(kMaxPlyMaterials))
            return error("{}: face {} has material {}; materials are integers from 0 to {}", file, i,
                         value, kMaxPlyMaterials - 1);
          face_material = static_cast<uint32_t>(value);
        }
      }
      if (&e == vertex) {
        Vec3 position;
        for (int c = 0; c < 3; ++c)
          if (!to_float(xyz_value[c], &position[c]))
            return error("{}: vertex {} has a non-finite coordinate ({}, {}, {}), or one beyond float range", file, i,
                         xyz_value[0], xyz_value[1], xyz_value[2]);
        if (!(max_abs(position) <= kMaxMeshCoordinate))
          return error("{}: vertex {} has a coordinate beyond the limit of +-{:g} ({}, {}, {})", file, i,
                       kMaxMeshCoordinate, xyz_value[0], xyz_value[1], xyz_value[2]);
        mesh.positions.push_back(position);
      } else if (&e == face) {
        if (mesh.triangle_count() + polygon.size() - 2 > kMaxMeshTriangles)
          return error("{}: face {}: more than {} triangles; Loom refuses meshes this large", file,
                       i, kMaxMeshTriangles);
        for (size_t k = 1; k + 1 < polygon.size(); ++k) {
          mesh.indices.insert(mesh.indices.end(), {polygon[0], polygon[k], polygon[k + 1]});
          mesh.face_materials.push_back(face_material);
        }
        max_material = std::max(max_material, face_material);
      }
    }
  }

  if (material) {
    mesh.materials.resize(size_t(max_material) + 1);
    for (size_t m = 0; m < mesh.materials.size(); ++m) mesh.materials[m].name = fmt::format("material_{}", m);
  } else {
    mesh.materials.push_back(MeshMaterial{.name = "default"});
  }
  return mesh;
}

// Library and allocation failures become a Status naming the file.
template <typename Fn>
Result<Mesh> guarded(const fs::path& path, Fn&& load) {
  try {
    return load(path);
  } catch (const std::bad_alloc&) {
    return error("{}: out of memory while loading", path.string());
  } catch (const std::exception& e) {
    return error("{}: cannot load: {}", path.string(), e.what());
  }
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

Result<Mesh> load_ply(const std::filesystem::path& path) { return guarded(path, load_ply_unguarded); }

Result<Mesh> load_mesh(const std::filesystem::path& path) {
  std::string extension = path.extension().string();
  for (char& c : extension) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (extension == ".obj") return load_obj(path);
  if (extension == ".ply") return load_ply(path);
  return error("{}: unknown mesh format '{}' (Loom reads .obj and .ply)", path.string(), extension);
}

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
