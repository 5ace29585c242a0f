// The exact bytes of a pack's preamble and header (internal to formats/ and its
// tests; the public API is formats/pack.h).
//
// The writer describes a pack as a PackLayout and encodes it here; the reader
// decodes the preamble here. Tests use the same encoder to forge packs that are
// corrupt in one precise way yet correctly sealed (e.g. overlapping blobs with a
// valid header checksum): take layout_of(reader), change one field, encode it
// and splice the bytes over the file's prefix. Nothing here validates anything.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <utility>
#include <vector>

#include "formats/pack.h"

namespace loom::pack_detail {

inline constexpr std::array<char, 8> kMagic = {'L', 'O', 'O', 'M', 'P', 'A', 'C', 'K'};

// Byte offsets of the preamble's fields.
inline constexpr size_t kMagicAt = 0;
inline constexpr size_t kVersionAt = 8;
inline constexpr size_t kReserved0At = 12;  // u32, zero
inline constexpr size_t kHeaderOffsetAt = 16;
inline constexpr size_t kHeaderSizeAt = 24;
inline constexpr size_t kFileSizeAt = 32;
inline constexpr size_t kHeaderChecksumAt = 40;
inline constexpr size_t kReservedTailAt = 48;  // 16 bytes, zero

// Largest header the reader accepts (FlatBuffers' own limit is 2 GiB).
inline constexpr uint64_t kMaxHeaderSize = uint64_t{64} << 20;

struct Preamble {
  std::array<char, 8> magic = kMagic;
  uint32_t format_version = kPackFormatVersion;
  uint32_t reserved0 = 0;
  uint64_t header_offset = kPackPreambleSize;
  uint64_t header_size = 0;
  uint64_t file_size = 0;
  uint64_t header_checksum = 0;
  std::array<uint8_t, 16> reserved_tail{};
};

void encode_preamble(const Preamble& preamble, std::span<std::byte, kPackPreambleSize> out);
Preamble decode_preamble(std::span<const std::byte, kPackPreambleSize> bytes);

// XXH3_64bits of the preamble with its checksum field zeroed, then the header.
uint64_t header_checksum(std::span<const std::byte, kPackPreambleSize> preamble,
                         std::span<const std::byte> header);

// Everything the preamble and header record, unvalidated.
struct PackLayout {
  Preamble preamble;                                    // header_size and checksum are recomputed
  uint32_t header_format_version = kPackFormatVersion;  // the Pack table's own copy
  std::array<char, 4> identifier = {'L', 'M', 'P', 'K'};
  PackHeader header;
  std::vector<PackBlobInfo> blobs;  // in file order
};

// The FlatBuffers header for `layout` (identifier included). Every field is
// written even when it has its default value, so the size depends only on the
// strings, the number of blobs and their shapes' lengths, never on numbers.
std::vector<std::byte> encode_header(const PackLayout& layout);

// Bytes [0, preamble.header_offset + header size): the preamble (with the header
// size and checksum filled in), zeros up to the header offset, the header.
std::vector<std::byte> encode_prefix(const PackLayout& layout);

// The layout of an opened pack, ready to be changed and re-encoded.
PackLayout layout_of(const PackReader& reader);

// Recomputes the header checksum in `file`'s preamble for the header bytes the
// preamble points at (tests: seal a hand-edited header). Does nothing when the
// preamble or header is out of bounds.
void reseal(std::span<std::byte> file);

// ---- Helpers shared by the writer and the reader.

// a * b and a + b, or nullopt when they overflow 64 bits.
std::optional<uint64_t> checked_mul(uint64_t a, uint64_t b);
std::optional<uint64_t> checked_add(uint64_t a, uint64_t b);
// product(shape) * dtype_size(dtype), or nullopt on overflow / unknown dtype.
std::optional<uint64_t> byte_size(std::span<const uint64_t> shape, DType dtype);
// `offset` rounded up to kPackAlignment (offset must be < 2^64 - 64).
inline uint64_t align_up(uint64_t offset) {
  return (offset + kPackAlignment - 1) / kPackAlignment * kPackAlignment;
}

// Every (kind, level) a complete pack for `header` holds, in file order
// (kind by kind, levels ascending). Precondition: validate_header passed.
std::vector<std::pair<BlobKind, int>> expected_blobs(const PackHeader& header);
// Bytes of all blobs `header` calls for, or nullopt on overflow.
std::optional<uint64_t> expected_blob_bytes(const PackHeader& header);

// XXH3_64bits.
uint64_t checksum(std::span<const std::byte> bytes);

// Index-range rules of a blob's contents: triangles' vertex indices below
// vertex_count, triangle materials below material_count (other kinds: none).
// `bytes` must hold the blob's expected shape; the message names no file.
Status check_contents(const PackHeader& header, BlobKind kind, std::span<const std::byte> bytes);

}  // namespace loom::pack_detail
