// PackWriter (pack.h): validates a complete pack, then lays it out and writes it
// through an AtomicFile.
#include <array>

#include <nlohmann/json.hpp>

#include "common/atomic_file.h"
#include "formats/pack.h"
#include "formats/pack_layout.h"

namespace loom {
namespace {

template <typename T>
std::span<const std::byte> bytes_of(std::span<const T> data) {
  return std::as_bytes(data);
}

constexpr std::array<std::byte, kPackAlignment> kZeros{};

// Appends zeros to `file` from `*cursor` up to `offset`.
Status pad_to(AtomicFile& file, uint64_t* cursor, uint64_t offset) {
  LOOM_CHECK_LE(*cursor, offset);
  while (*cursor < offset) {
    const uint64_t n = std::min<uint64_t>(offset - *cursor, kZeros.size());
    LOOM_RETURN_IF_ERROR(file.write(std::span<const std::byte>(kZeros.data(), n)));
    *cursor += n;
  }
  return Status::ok();
}

}  // namespace

Status PackWriter::add(BlobKind kind, int level, std::span<const float> data) {
  return add_bytes(kind, level, DType::kF32, bytes_of(data));
}
Status PackWriter::add(BlobKind kind, int level, std::span<const uint32_t> data) {
  return add_bytes(kind, level, DType::kU32, bytes_of(data));
}
Status PackWriter::add(BlobKind kind, int level, std::span<const uint16_t> data) {
  return add_bytes(kind, level, DType::kU16, bytes_of(data));
}
Status PackWriter::add(BlobKind kind, int level, std::span<const uint8_t> data) {
  return add_bytes(kind, level, DType::kU8, bytes_of(data));
}
Status PackWriter::add(BlobKind kind, int level, std::span<const uint64_t> data) {
  return add_bytes(kind, level, DType::kU64, bytes_of(data));
}

Status PackWriter::add_bytes(BlobKind kind, int level, DType dtype,
                             std::span<const std::byte> bytes) {
  if (static_cast<int>(kind) >= kBlobKindCount)
    return error("cannot add a blob of unknown kind {}", static_cast<int>(kind));
  const std::string name = blob_name(kind, level);
  if (dtype != blob_dtype(kind))
    return error("blob {} must hold {} elements, not {}", name, dtype_name(blob_dtype(kind)),
                 dtype_name(dtype));
  if (is_per_level(kind) ? (level < 0 || level >= kPackMaxLevels) : level != 0)
    return error("blob {}: level {} is out of range", name, level);
  for (const Entry& e : entries_)
    if (e.kind == kind && e.level == level) return error("blob {} was already added", name);
  entries_.push_back({kind, level, dtype, bytes});
  return Status::ok();
}

Status PackWriter::write(const std::filesystem::path& path) const {
  const std::string where = path.string();
  if (Status s = validate_header(header_); !s) return error("{}: {}", where, s.message());
  if (!header_.metadata_json.empty()) {
    const auto metadata = nlohmann::json::parse(header_.metadata_json, nullptr, false);
    if (metadata.is_discarded() || !metadata.is_object())
      return error("{}: the metadata is not a JSON object", where);
  }
  for (const Entry& e : entries_)
    if (is_per_level(e.kind) && e.level >= header_.levels)
      return error("{}: blob {} was added but the header has only {} levels", where,
                   blob_name(e.kind, e.level), header_.levels);
  if (!pack_detail::expected_blob_bytes(header_))
    return error("{}: the header's counts need more than 2^64 bytes", where);

  // The layout, blob by blob in canonical order; offsets are set once the
  // header's size is known (it does not depend on them).
  pack_detail::PackLayout layout;
  layout.header = header_;
  std::vector<std::span<const std::byte>> data;
  for (const auto& [kind, level] : pack_detail::expected_blobs(header_)) {
    const Entry* entry = nullptr;
    for (const Entry& e : entries_)
      if (e.kind == kind && e.level == level) entry = &e;
    const std::string name = blob_name(kind, level);
    if (!entry) return error("{}: blob {} was not added", where, name);
    std::vector<uint64_t> shape = expected_blob_shape(header_, kind, level);
    const uint64_t expected = *pack_detail::byte_size(shape, entry->dtype);
    if (entry->bytes.size() != expected)
      return error("{}: blob {} has {} elements but the header calls for {} (shape [{}])", where,
                   name, entry->bytes.size() / dtype_size(entry->dtype),
                   expected / dtype_size(entry->dtype), fmt::join(shape, ", "));
    if (Status s = pack_detail::check_contents(header_, kind, entry->bytes); !s)
      return error("{}: blob {}: {}", where, name, s.message());
    PackBlobInfo info;
    info.name = name;
    info.kind = kind;
    info.level = level;
    info.dtype = entry->dtype;
    info.shape = std::move(shape);
    info.size = expected;
    info.checksum = pack_detail::checksum(entry->bytes);
    layout.blobs.push_back(std::move(info));
    data.push_back(entry->bytes);
  }

  const uint64_t header_size = pack_detail::encode_header(layout).size();
  if (header_size > pack_detail::kMaxHeaderSize)
    return error("{}: the header would take {} bytes, more than the {} a pack allows", where,
                 header_size, pack_detail::kMaxHeaderSize);
  uint64_t end = pack_detail::align_up(kPackPreambleSize + header_size);
  for (PackBlobInfo& b : layout.blobs) {
    b.offset = pack_detail::align_up(end);
    end = b.offset + b.size;
  }
  layout.preamble.file_size = end;
  const std::vector<std::byte> prefix = pack_detail::encode_prefix(layout);
  LOOM_CHECK_EQ(prefix.size(), kPackPreambleSize + header_size);

  auto file = AtomicFile::create(path);
  if (!file) return file.status();
  LOOM_RETURN_IF_ERROR(file->write(prefix));
  uint64_t cursor = prefix.size();
  for (size_t i = 0; i < layout.blobs.size(); ++i) {
    LOOM_RETURN_IF_ERROR(pad_to(*file, &cursor, layout.blobs[i].offset));
    LOOM_RETURN_IF_ERROR(file->write(data[i]));
    cursor += data[i].size();
  }
  LOOM_CHECK_EQ(cursor, end);
  return file->commit();
}

}  // namespace loom
