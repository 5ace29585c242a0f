// Encoding of a pack's preamble and FlatBuffers header (pack_layout.h).
#include "formats/pack_layout.h"

#include <bit>
#include <cstring>

#include <xxhash.h>

#include "formats/pack_generated.h"

namespace loom::pack_detail {

static_assert(std::endian::native == std::endian::little,
              "packs are little-endian and mapped in place");

namespace {

template <typename T>
void put(std::span<std::byte, kPackPreambleSize> out, size_t at, const T& value) {
  std::memcpy(out.data() + at, &value, sizeof(T));
}

template <typename T>
T get(std::span<const std::byte, kPackPreambleSize> in, size_t at) {
  T value;
  std::memcpy(&value, in.data() + at, sizeof(T));
  return value;
}

std::span<const std::byte> as_bytes_of(const uint8_t* data, size_t size) {
  return {reinterpret_cast<const std::byte*>(data), size};
}

}  // namespace

void encode_preamble(const Preamble& p, std::span<std::byte, kPackPreambleSize> out) {
  std::memset(out.data(), 0, out.size());
  put(out, kMagicAt, p.magic);
  put(out, kVersionAt, p.format_version);
  put(out, kReserved0At, p.reserved0);
  put(out, kHeaderOffsetAt, p.header_offset);
  put(out, kHeaderSizeAt, p.header_size);
  put(out, kFileSizeAt, p.file_size);
  put(out, kHeaderChecksumAt, p.header_checksum);
  put(out, kReservedTailAt, p.reserved_tail);
}

Preamble decode_preamble(std::span<const std::byte, kPackPreambleSize> in) {
  Preamble p;
  p.magic = get<std::array<char, 8>>(in, kMagicAt);
  p.format_version = get<uint32_t>(in, kVersionAt);
  p.reserved0 = get<uint32_t>(in, kReserved0At);
  p.header_offset = get<uint64_t>(in, kHeaderOffsetAt);
  p.header_size = get<uint64_t>(in, kHeaderSizeAt);
  p.file_size = get<uint64_t>(in, kFileSizeAt);
  p.header_checksum = get<uint64_t>(in, kHeaderChecksumAt);
  p.reserved_tail = get<std::array<uint8_t, 16>>(in, kReservedTailAt);
  return p;
}

uint64_t header_checksum(std::span<const std::byte, kPackPreambleSize> preamble,
                         std::span<const std::byte> header) {
  std::array<std::byte, kPackPreambleSize> zeroed;
  std::memcpy(zeroed.data(), preamble.data(), zeroed.size());
  std::memset(zeroed.data() + kHeaderChecksumAt, 0, sizeof(uint64_t));
  XXH3_state_t* state = XXH3_createState();
  LOOM_CHECK(state != nullptr);
  XXH3_64bits_reset(state);
  XXH3_64bits_update(state, zeroed.data(), zeroed.size());
  XXH3_64bits_update(state, header.data(), header.size());
  const uint64_t digest = XXH3_64bits_digest(state);
  XXH3_freeState(state);
  return digest;
}

std::vector<std::byte> encode_header(const PackLayout& layout) {
  flatbuffers::FlatBufferBuilder fbb(4096);
  fbb.ForceDefaults(true);  // size independent of values: see pack_layout.h
  std::vector<flatbuffers::Offset<fb::Blob>> blobs;
  blobs.reserve(layout.blobs.size());
  for (const PackBlobInfo& b : layout.blobs) {
    const auto name = fbb.CreateString(b.name);
    const auto shape = fbb.CreateVector(b.shape);
    blobs.push_back(fb::CreateBlob(fbb, name, static_cast<fb::BlobKind>(b.kind),
                                   static_cast<uint8_t>(b.level), static_cast<fb::DType>(b.dtype),
                                   shape, b.offset, b.size, b.checksum));
  }
  const auto blob_vector = fbb.CreateVector(blobs);
  const auto metadata = fbb.CreateString(layout.header.metadata_json);
  const PackHeader& h = layout.header;
  fb::PackBuilder pack(fbb);
  pack.add_format_version(layout.header_format_version);
  pack.add_bins_per_axis(static_cast<uint32_t>(h.bins_per_axis));
  pack.add_levels(static_cast<uint32_t>(h.levels));
  pack.add_micro_patch_count(h.micro_patch_count);
  pack.add_vertex_count(h.vertex_count);
  pack.add_triangle_count(h.triangle_count);
  pack.add_material_count(h.material_count);
  pack.add_z_min(h.z_min);
  pack.add_z_max(h.z_max);
  pack.add_metadata_json(metadata);
  pack.add_blobs(blob_vector);
  const auto root = pack.Finish();
  const std::string identifier(layout.identifier.begin(), layout.identifier.end());
  fbb.Finish(root, identifier.c_str());
  const auto bytes = as_bytes_of(fbb.GetBufferPointer(), fbb.GetSize());
  return {bytes.begin(), bytes.end()};
}

std::vector<std::byte> encode_prefix(const PackLayout& layout) {
  const std::vector<std::byte> header = encode_header(layout);
  Preamble p = layout.preamble;
  LOOM_CHECK_GE(p.header_offset, kPackPreambleSize);
  LOOM_CHECK_LE(p.header_offset, kMaxHeaderSize);  // a forged offset, still sane to allocate
  p.header_size = header.size();
  p.header_checksum = 0;
  std::vector<std::byte> out(p.header_offset + header.size(), std::byte{0});
  const std::span<std::byte, kPackPreambleSize> preamble(out.data(), kPackPreambleSize);
  encode_preamble(p, preamble);
  std::memcpy(out.data() + p.header_offset, header.data(), header.size());
  p.header_checksum = header_checksum(preamble, header);
  encode_preamble(p, preamble);
  return out;
}

PackLayout layout_of(const PackReader& reader) {
  PackLayout layout;
  layout.preamble.format_version = reader.format_version();
  layout.preamble.file_size = reader.file_size();
  layout.header_format_version = reader.format_version();
  layout.header = reader.header();
  layout.blobs = reader.blobs();
  return layout;
}

void reseal(std::span<std::byte> file) {
  if (file.size() < kPackPreambleSize) return;
  const std::span<std::byte, kPackPreambleSize> preamble(file.data(), kPackPreambleSize);
  Preamble p = decode_preamble(preamble);
  const auto end = checked_add(p.header_offset, p.header_size);
  if (!end || *end > file.size()) return;
  p.header_checksum = header_checksum(preamble, file.subspan(p.header_offset, p.header_size));
  encode_preamble(p, preamble);
}

// ---- Helpers shared by the writer and the reader.

std::optional<uint64_t> checked_mul(uint64_t a, uint64_t b) {
  uint64_t r;
  if (__builtin_mul_overflow(a, b, &r)) return std::nullopt;
  return r;
}

std::optional<uint64_t> checked_add(uint64_t a, uint64_t b) {
  uint64_t r;
  if (__builtin_add_overflow(a, b, &r)) return std::nullopt;
  return r;
}

std::optional<uint64_t> byte_size(std::span<const uint64_t> shape, DType dtype) {
  if (dtype_size(dtype) == 0) return std::nullopt;
  std::optional<uint64_t> bytes = dtype_size(dtype);
  for (const uint64_t d : shape) {
    bytes = checked_mul(*bytes, d);
    if (!bytes) return std::nullopt;
  }
  return bytes;
}

std::vector<std::pair<BlobKind, int>> expected_blobs(const PackHeader& header) {
  std::vector<std::pair<BlobKind, int>> out;
  for (int k = 0; k < kBlobKindCount; ++k) {
    const auto kind = static_cast<BlobKind>(k);
    const int levels = is_per_level(kind) ? header.levels : 1;
    for (int level = 0; level < levels; ++level) out.emplace_back(kind, level);
  }
  return out;
}

std::optional<uint64_t> expected_blob_bytes(const PackHeader& header) {
  uint64_t total = 0;
  for (const auto& [kind, level] : expected_blobs(header)) {
    const auto bytes = byte_size(expected_blob_shape(header, kind, level), blob_dtype(kind));
    if (!bytes) return std::nullopt;
    const auto sum = checked_add(total, *bytes);
    if (!sum) return std::nullopt;
    total = *sum;
  }
  return total;
}

uint64_t checksum(std::span<const std::byte> bytes) {
  return XXH3_64bits(bytes.data(), bytes.size());
}

Status check_contents(const PackHeader& header, BlobKind kind, std::span<const std::byte> bytes) {
  uint64_t limit = 0;
  uint64_t per_row = 1;
  std::string_view what;
  switch (kind) {
    case BlobKind::kTriangles:
      limit = header.vertex_count;
      per_row = 3;
      what = "vertex";
      break;
    case BlobKind::kTriangleMaterials:
      limit = header.material_count;
      what = "material";
      break;
    default: return Status::ok();
  }
  LOOM_CHECK_EQ(reinterpret_cast<uintptr_t>(bytes.data()) % alignof(uint32_t), 0u);
  const std::span<const uint32_t> indices(reinterpret_cast<const uint32_t*>(bytes.data()),
                                          bytes.size() / sizeof(uint32_t));
  for (size_t i = 0; i < indices.size(); ++i)
    if (indices[i] >= limit)
      return error("triangle {} refers to {} {} but there are only {}", i / per_row, what,
                   indices[i], limit);
  return Status::ok();
}

}  // namespace loom::pack_detail
