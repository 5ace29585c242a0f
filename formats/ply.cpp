// The PLY reader (mesh_io.h), hand-written. It bounds every count by the limits
// and by the bytes that remain before it allocates, and checks every read.
#include <algorithm>
#include <bit>
#include <cmath>
#include <optional>
#include <string_view>
#include <utility>

#include <fmt/format.h>

#include "common/atomic_file.h"
#include "formats/mesh_io.h"
#include "formats/mesh_parse.h"

namespace loom {
namespace {

namespace fs = std::filesystem;
using namespace mesh_detail;

float max_abs(Vec3 p) { return std::max({std::fabs(p.x), std::fabs(p.y), std::fabs(p.z)}); }

bool is_integral(double v) { return std::isfinite(v) && std::floor(v) == v; }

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
  // Texture coordinates per vertex: u v, s t or texture_u texture_v (scalars).
  const PlyProperty* uv[2] = {nullptr, nullptr};
  for (const auto& [a, b] : {std::pair{"u", "v"}, std::pair{"s", "t"}, std::pair{"texture_u", "texture_v"}}) {
    const PlyProperty* pu = find_property(*vertex, a);
    const PlyProperty* pv = find_property(*vertex, b);
    if (pu && pv && !pu->is_list && !pv->is_list) {
      uv[0] = pu;
      uv[1] = pv;
      break;
    }
  }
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
  std::vector<Vec2> vertex_uvs;
  if (uv[0]) vertex_uvs.reserve(vertex->count);
  std::vector<uint32_t> polygon;
  polygon.reserve(kMaxPolygonVertices);
  PlyValues values(path, *bytes, header.data_offset, header.format);

  for (const PlyElement& e : header.elements) {
    if (e.properties.empty()) continue;
    for (uint64_t i = 0; i < e.count; ++i) {
      double xyz_value[3] = {0, 0, 0}, uv_value[2] = {0, 0};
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
          for (int c = 0; c < 2; ++c)
            if (&p == uv[c]) uv_value[c] = value;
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
        // Checked where a texture uses them (a non-finite one stays NaN here).
        if (uv[0]) vertex_uvs.push_back(Vec2{float(uv_value[0]), float(uv_value[1])});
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

  if (uv[0] && vertex_uvs.size() == mesh.positions.size()) {
    mesh.corner_uvs.reserve(mesh.indices.size());
    for (uint32_t index : mesh.indices) mesh.corner_uvs.push_back(vertex_uvs[index]);
  }
  if (material) {
    mesh.materials.resize(size_t(max_material) + 1);
    for (size_t m = 0; m < mesh.materials.size(); ++m) mesh.materials[m].name = fmt::format("material_{}", m);
  } else {
    mesh.materials.push_back(MeshMaterial{.name = "default"});
  }
  return mesh;
}

}  // namespace

Result<Mesh> load_ply(const std::filesystem::path& path) { return guarded(path, load_ply_unguarded); }

}  // namespace loom
