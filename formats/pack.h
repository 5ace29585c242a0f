// Loom BTF packs (docs/design.md §4): the one contract between the baker and the renderer.
//
// A pack holds, for a periodic texture sample, the pyramid of BRDF / BTDF /
// transparency tables (front and back), the self-shadow maps and the one-bounce
// inter-reflection F_i of its micro-patches, and its micro-geometry. The baker
// fills a PackWriter; the renderer maps the file with a PackReader and reads the
// tables in place (zero copy, nothing parsed at load).
//
// File layout (all integers little-endian, all offsets 64-bit from the start):
//
//   [0, 64)      preamble: magic "LOOMPACK", format version (u32), reserved (u32),
//                header offset (u64), header size (u64), file size (u64),
//                header checksum (u64, XXH3_64bits of the preamble with this
//                field zeroed followed by the header bytes), 16 zero bytes
//   [64, ...)    the FlatBuffers header (formats/pack.fbs, identifier "LMPK"):
//                the PackHeader fields and one entry per blob (kind, level,
//                dtype, shape, offset, size, XXH3_64bits checksum)
//   then         the blobs, each at a 64-byte aligned offset, zero bytes in
//                every gap, the file ending with the last blob
//
// Every byte is covered: the preamble and header by the header checksum, gaps by
// the zero rule, blobs by their checksums; so `PackReader::verify()` detects any
// changed byte. Structural checks run at every open; a blob's checksum is
// checked on its first use (unless PackOpenOptions::trust_checksums) and by
// verify(). Errors are Status values with one sentence naming the file.
//
// Tables (N = bins_per_axis, B = N*N bins per hemisphere, level l has 2^l x 2^l
// cells, rows along the tile's y, columns along x; directions are bins of
// common/bins.h, pointing away from the surface):
//
//   brdf_front/l, brdf_back/l   f32 [2^l, 2^l, B (incident), B (exit), 3]   1/sr
//   btdf_front/l, btdf_back/l   f32 [2^l, 2^l, B (incident), B (exit, other side), 3]
//   transparency_front/l, _back f32 [2^l, 2^l, B (incident)]   fraction in [0,1]
//   shadow_maps                 u64 [micro_patch_count, ceil(2B/64)]: sphere bin
//                               s is bit s%64 of word s/64; 1 = a ray from the
//                               patch's sample point in that bin leaves the slab
//   interreflection (F_i)       f32 [micro_patch_count, 2B (incident sphere bin), 3]
//   vertices                    f32 [vertex_count, 3]   tile units
//   triangles                   u32 [triangle_count, 3]  vertex indices
//   triangle_materials          u32 [triangle_count]     material indices
//   materials                   f32 [material_count, 6]  RGB reflectance, RGB transmittance
//
// "front" tables are for light arriving from the front (+z) side. The
// micro-geometry counts are either all zero (a pack without micro-geometry,
// whose shadow_maps and interreflection have 0 rows) or all non-zero.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "common/bins.h"
#include "common/check.h"
#include "common/status.h"

namespace loom {

// The version this build writes, and the range it reads.
inline constexpr uint32_t kPackFormatVersion = 1;
inline constexpr uint32_t kPackOldestFormatVersion = 1;

inline constexpr uint64_t kPackAlignment = 64;  // every blob offset, and the header's
inline constexpr uint64_t kPackPreambleSize = 64;
inline constexpr int kPackMaxLevels = 12;      // levels in [1, kPackMaxLevels]
inline constexpr int kPackChannels = 3;        // RGB
inline constexpr int kPackMaterialFloats = 6;  // RGB reflectance, RGB transmittance
inline constexpr std::string_view kPackFileIdentifier = "LMPK";
inline constexpr std::string_view kPackFileExtension = ".btfpack";

// What a blob holds; the values are part of the file format (append only).
enum class BlobKind : uint8_t {
  kBrdfFront = 0,
  kBrdfBack = 1,
  kBtdfFront = 2,
  kBtdfBack = 3,
  kTransparencyFront = 4,
  kTransparencyBack = 5,
  kShadowMaps = 6,
  kInterreflection = 7,  // F_i
  kVertices = 8,
  kTriangles = 9,
  kTriangleMaterials = 10,
  kMaterials = 11,
};
inline constexpr int kBlobKindCount = 12;

// Element type of a blob; the values are part of the file format.
enum class DType : uint8_t { kF32 = 0, kU32 = 1, kU16 = 2, kU8 = 3, kU64 = 4 };
inline constexpr int kDTypeCount = 5;

// Lower-case names ("brdf_front", "interreflection"); "unknown" out of range.
std::string_view blob_kind_name(BlobKind kind);
std::optional<BlobKind> blob_kind_from_name(std::string_view name);
// "f32", "u32", ...; "unknown" out of range.
std::string_view dtype_name(DType dtype);
// Bytes per element; 0 for an out-of-range value.
uint64_t dtype_size(DType dtype);
// The dtype every blob of `kind` is stored in.
DType blob_dtype(BlobKind kind);
// True for the six tables stored once per pyramid level.
bool is_per_level(BlobKind kind);
// The canonical blob name: "brdf_front/2" for per-level kinds, "vertices" otherwise.
std::string blob_name(BlobKind kind, int level);

// The per-level table kinds for light arriving from `incident_side`.
BlobKind brdf_kind(Side incident_side);
BlobKind btdf_kind(Side incident_side);
BlobKind transparency_kind(Side incident_side);

// What the pack's FlatBuffers header says besides the blob entries.
struct PackHeader {
  int bins_per_axis = 8;  // N, in [kMinBinsPerAxis, kMaxBinsPerAxis]
  int levels = 3;         // L, in [1, kPackMaxLevels]
  uint64_t micro_patch_count = 0;
  uint64_t vertex_count = 0;
  uint64_t triangle_count = 0;
  uint64_t material_count = 0;
  float z_min = 0.0f;  // tile height range, tile units; z_min <= z_max
  float z_max = 0.0f;
  // Empty, or a JSON object. By convention "bake" holds the bake settings and
  // "error_summary" an object of Monte Carlo error estimates (name -> number or
  // object), which describe() prints.
  std::string metadata_json;

  bool operator==(const PackHeader&) const = default;
};

// Checks a header's own rules (ranges, finite z range, micro-geometry counts
// all zero or all non-zero). The message does not name a file.
Status validate_header(const PackHeader& header);

// ceil(2 N^2 / 64): u64 words of one micro-patch's shadow map.
uint64_t shadow_words_per_patch(int bins_per_axis);

// The shape blob (kind, level) must have for `header` (see the table above).
// Preconditions (checked): bins_per_axis and levels in range, level in
// [0, levels) for per-level kinds and 0 otherwise.
std::vector<uint64_t> expected_blob_shape(const PackHeader& header, BlobKind kind, int level = 0);

// One blob entry as the header records it.
struct PackBlobInfo {
  std::string name;
  BlobKind kind = BlobKind::kBrdfFront;
  int level = 0;
  DType dtype = DType::kF32;
  std::vector<uint64_t> shape;
  uint64_t offset = 0;    // bytes from the start of the file
  uint64_t size = 0;      // bytes
  uint64_t checksum = 0;  // XXH3_64bits of the bytes

  uint64_t element_count() const { return dtype_size(dtype) ? size / dtype_size(dtype) : 0; }
};

// ---------------------------------------------------------------------------
// Writing

// Collects a header and every blob, then writes a complete pack atomically.
// The spans are not copied: the data must stay alive and unchanged until
// write() returns.
class PackWriter {
 public:
  PackWriter() = default;
  explicit PackWriter(PackHeader header) : header_(std::move(header)) {}

  void set_header(PackHeader header) { header_ = std::move(header); }
  const PackHeader& header() const { return header_; }

  // Registers blob (kind, level). Fails when the element type is not the kind's
  // dtype, the level is outside [0, kPackMaxLevels) (or not 0 for a kind that is
  // not per level), or the blob was already added. The element count is checked
  // against the header at write().
  Status add(BlobKind kind, int level, std::span<const float> data);
  Status add(BlobKind kind, int level, std::span<const uint32_t> data);
  Status add(BlobKind kind, int level, std::span<const uint16_t> data);
  Status add(BlobKind kind, int level, std::span<const uint8_t> data);
  Status add(BlobKind kind, int level, std::span<const uint64_t> data);

  // Checks the header and that every blob the header calls for was added once
  // with its expected element count (and, for triangles and triangle materials,
  // indices in range), then writes `path` through a temporary file in the same
  // folder renamed into place. On failure `path` is left as it was and no
  // temporary file remains. Errors name `path`.
  Status write(const std::filesystem::path& path) const;

 private:
  struct Entry {
    BlobKind kind;
    int level;
    DType dtype;
    std::span<const std::byte> bytes;
  };
  Status add_bytes(BlobKind kind, int level, DType dtype, std::span<const std::byte> bytes);

  PackHeader header_;
  std::vector<Entry> entries_;
};

// ---------------------------------------------------------------------------
// Reading: zero-copy views into the mapped file. A view stays valid while the
// PackReader it came from (or the one it was moved into) is alive. Index
// arguments are bounds-checked with LOOM_CHECK (a bad index is a bug).

// One level of a BRDF or BTDF table: value(cell_u, cell_v, in_bin, out_bin, c),
// in 1/sr, for light arriving in hemisphere bin `in_bin` of the table's incident
// side and leaving in bin `out_bin` (same side for a BRDF, the other for a BTDF).
class BsdfTableView {
 public:
  BsdfTableView() = default;
  int cells_per_axis() const { return cells_; }
  int bins() const { return bins_; }  // per hemisphere
  std::span<const float> data() const { return data_; }
  float operator()(int cell_u, int cell_v, int in_bin, int out_bin, int channel) const {
    LOOM_CHECK(cell_u >= 0 && cell_u < cells_ && cell_v >= 0 && cell_v < cells_);
    LOOM_CHECK(in_bin >= 0 && in_bin < bins_ && out_bin >= 0 && out_bin < bins_);
    LOOM_CHECK(channel >= 0 && channel < kPackChannels);
    const size_t cell = static_cast<size_t>(cell_v) * cells_ + cell_u;
    const size_t pair = (cell * bins_ + in_bin) * bins_ + out_bin;
    return data_[pair * kPackChannels + channel];
  }

 private:
  friend class PackReader;
  std::span<const float> data_;
  int cells_ = 0;
  int bins_ = 0;
};

// One level of a transparency table: the fraction of light arriving in bin
// `in_bin` that crosses the slab touching nothing.
class TransparencyView {
 public:
  TransparencyView() = default;
  int cells_per_axis() const { return cells_; }
  int bins() const { return bins_; }
  std::span<const float> data() const { return data_; }
  float operator()(int cell_u, int cell_v, int in_bin) const {
    LOOM_CHECK(cell_u >= 0 && cell_u < cells_ && cell_v >= 0 && cell_v < cells_);
    LOOM_CHECK(in_bin >= 0 && in_bin < bins_);
    return data_[(static_cast<size_t>(cell_v) * cells_ + cell_u) * bins_ + in_bin];
  }

 private:
  friend class PackReader;
  std::span<const float> data_;
  int cells_ = 0;
  int bins_ = 0;
};

// Self-shadow bits: unoccluded(patch, s) says whether a ray from micro-patch
// `patch`'s sample point in sphere bin `s` leaves the slab without a hit.
class ShadowMapView {
 public:
  ShadowMapView() = default;
  uint64_t patch_count() const { return patches_; }
  int sphere_bins() const { return sphere_bins_; }
  uint64_t words_per_patch() const { return words_; }
  std::span<const uint64_t> words() const { return words_data_; }
  bool unoccluded(uint64_t patch, int sphere_bin) const {
    LOOM_CHECK_LT(patch, patches_);
    LOOM_CHECK(sphere_bin >= 0 && sphere_bin < sphere_bins_);
    const uint64_t word = words_data_[patch * words_ + static_cast<uint64_t>(sphere_bin) / 64];
    return (word >> (static_cast<uint64_t>(sphere_bin) % 64)) & 1u;
  }

 private:
  friend class PackReader;
  std::span<const uint64_t> words_data_;
  uint64_t patches_ = 0;
  uint64_t words_ = 0;
  int sphere_bins_ = 0;
};

// F_i: value(patch, s, c) is the one-bounce inter-reflected radiance leaving
// micro-patch `patch` per unit irradiance incident from sphere bin `s`.
class InterreflectionView {
 public:
  InterreflectionView() = default;
  uint64_t patch_count() const { return patches_; }
  int sphere_bins() const { return sphere_bins_; }
  std::span<const float> data() const { return data_; }
  float operator()(uint64_t patch, int sphere_bin, int channel) const {
    LOOM_CHECK_LT(patch, patches_);
    LOOM_CHECK(sphere_bin >= 0 && sphere_bin < sphere_bins_);
    LOOM_CHECK(channel >= 0 && channel < kPackChannels);
    return data_[(patch * sphere_bins_ + sphere_bin) * kPackChannels + channel];
  }

 private:
  friend class PackReader;
  std::span<const float> data_;
  uint64_t patches_ = 0;
  int sphere_bins_ = 0;
};

struct PackOpenOptions {
  // Skip the checksum (and index-range) check on a blob's first use; the
  // structural checks at open still run. For packs `loom-pack verify` passed.
  bool trust_checksums = false;
};

// A pack mapped read-only (POSIX mmap). Move-only; unmaps on destruction.
// All const member functions are safe to call from several threads at once.
// A file truncated by another process while mapped can still raise SIGBUS;
// packs are replaced by rename (AtomicFile), which never does that.
class PackReader {
 public:
  // Maps `path` and runs every structural check (preamble, header checksum,
  // version, FlatBuffers verification, header values, each blob's kind, level,
  // dtype, shape, size, alignment and bounds, no overlaps, no missing or
  // duplicate blob, zero gaps, no trailing bytes). A version outside the range
  // this build reads is reported as such only under a matching header checksum;
  // otherwise the file is reported corrupt (header checksum mismatch). Blob
  // checksums are not read (see verify()).
  static Result<PackReader> open(const std::filesystem::path& path,
                                 const PackOpenOptions& options = {});

  PackReader(PackReader&& other) noexcept;
  PackReader& operator=(PackReader&& other) noexcept;
  PackReader(const PackReader&) = delete;
  PackReader& operator=(const PackReader&) = delete;
  ~PackReader();

  const std::filesystem::path& path() const;
  const PackHeader& header() const;
  uint32_t format_version() const;
  uint64_t file_size() const;
  const PackOpenOptions& options() const;

  // Every blob entry, in the order the header lists them (file order in packs
  // that PackWriter wrote).
  const std::vector<PackBlobInfo>& blobs() const;
  // The entry of (kind, level), or nullptr when the pack has none (a level out
  // of range or a kind out of range).
  const PackBlobInfo* find_blob(BlobKind kind, int level = 0) const;
  // The shape of (kind, level); empty when there is no such blob.
  std::span<const uint64_t> shape(BlobKind kind, int level = 0) const;

  // Checks every blob's checksum and index ranges (in parallel); the first
  // failure in file order is returned. Blobs that pass need no check on use.
  Status verify() const;

  // Zero-copy views of one blob. Fails when (kind, level) does not exist, the
  // element type does not match the blob's dtype, or (first use only, unless
  // trust_checksums) its checksum or index ranges are wrong.
  Result<std::span<const std::byte>> bytes(BlobKind kind, int level = 0) const;
  Result<std::span<const float>> floats(BlobKind kind, int level = 0) const;
  Result<std::span<const uint32_t>> u32s(BlobKind kind, int level = 0) const;
  Result<std::span<const uint16_t>> u16s(BlobKind kind, int level = 0) const;
  Result<std::span<const uint8_t>> u8s(BlobKind kind, int level = 0) const;
  Result<std::span<const uint64_t>> u64s(BlobKind kind, int level = 0) const;

  // Indexed views of the tables (same failure rules).
  Result<BsdfTableView> brdf(Side incident_side, int level) const;
  Result<BsdfTableView> btdf(Side incident_side, int level) const;
  Result<TransparencyView> transparency(Side incident_side, int level) const;
  Result<ShadowMapView> shadow_maps() const;
  Result<InterreflectionView> interreflection() const;

 private:
  struct Impl;
  explicit PackReader(std::unique_ptr<Impl> impl);
  const Impl& impl() const;
  Result<std::span<const std::byte>> typed_bytes(BlobKind kind, int level, DType dtype) const;
  Result<BsdfTableView> bsdf_table(BlobKind kind, int level) const;

  std::unique_ptr<Impl> impl_;
};

// ---------------------------------------------------------------------------
// Describing, for tools and tests.

// Several lines: file, version, bins, levels and cells per level, tile z range,
// micro-geometry counts, each blob (dtype, shape, bytes), bytes per table kind,
// the metadata's error summary and, when the baker recorded it, its
// "preparation" fidelity (method, fallback, Hausdorff distance, area change,
// transparency before and after).
std::string describe(const PackReader& pack);
// The same as JSON, with "preparation": the metadata's object or null (include
// <nlohmann/json.hpp> to use the value).
nlohmann::json describe_json(const PackReader& pack);

}  // namespace loom
