// PackReader (pack.h): maps a pack read-only, checks its structure at open and
// each blob's checksum on first use, and hands out zero-copy views.
//
// The open-time checks follow the file from the front: preamble, header bounds
// and checksum, version (believed only under a matching header checksum, so a
// flipped version byte reads as corruption, not as a newer file), FlatBuffers
// verification, header values, then every blob entry, then the blobs'
// arrangement (missing, overlapping, gaps, tail). Every size is computed in 64
// bits with overflow checks before any byte it covers is touched, so no input
// makes the reader read out of bounds.
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstring>
#include <numeric>

#include <tbb/parallel_for.h>

#include "formats/pack.h"
#include "formats/pack_generated.h"
#include "formats/pack_layout.h"

namespace loom {

namespace pd = pack_detail;

namespace {

constexpr int kSlotCount = kBlobKindCount * kPackMaxLevels;

// Untrusted text from the file, safe for a one-line message.
std::string printable(std::string_view text, size_t max_chars = 48) {
  std::string out;
  for (const char c : text.substr(0, max_chars)) out += (c >= 0x20 && c < 0x7f) ? c : '?';
  if (text.size() > max_chars) out += "...";
  return out;
}

std::string shape_string(std::span<const uint64_t> shape) {
  constexpr size_t kMaxDims = 8;
  std::string out = "[";
  for (size_t i = 0; i < shape.size() && i < kMaxDims; ++i)
    out += fmt::format("{}{}", i ? ", " : "", shape[i]);
  if (shape.size() > kMaxDims) out += fmt::format(", ... ({} dims)", shape.size());
  return out + "]";
}

bool all_zero(std::span<const std::byte> bytes, uint64_t* first_nonzero) {
  const auto it =
      std::find_if(bytes.begin(), bytes.end(), [](std::byte b) { return b != std::byte{0}; });
  if (it == bytes.end()) return true;
  *first_nonzero = static_cast<uint64_t>(it - bytes.begin());
  return false;
}

}  // namespace

struct PackReader::Impl {
  std::filesystem::path path;
  std::string where;  // path as text, the start of every message
  const std::byte* base = nullptr;
  uint64_t size = 0;
  PackOpenOptions options;
  uint32_t format_version = 0;
  PackHeader header;
  std::vector<PackBlobInfo> blobs;
  std::array<int, kSlotCount> slot{};  // (kind, level) -> index in blobs, or -1
  // Set once a blob's checksum and contents passed; never reset.
  std::unique_ptr<std::atomic<bool>[]> checked;

  Impl() { slot.fill(-1); }
  ~Impl() {
    if (base) ::munmap(const_cast<std::byte*>(base), size);
  }
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;

  Status fail(std::string_view message) const {
    return Status::error(fmt::format("{}: {}", where, message));
  }

  int index_of(BlobKind kind, int level) const {
    if (static_cast<int>(kind) >= kBlobKindCount || level < 0 || level >= kPackMaxLevels) return -1;
    return slot[static_cast<size_t>(kind) * kPackMaxLevels + level];
  }

  std::span<const std::byte> blob_bytes(size_t i) const {
    return {base + blobs[i].offset, blobs[i].size};
  }

  Status check_structure();
  Status check_blob(size_t i) const;
  Status ensure_checked(size_t i) const;
};

Status PackReader::Impl::check_structure() {
  // Preamble, header bounds and checksum, version. The preamble's layout (and
  // the header checksum's definition) is the same in every format version, so
  // the checksum tells a flipped byte in the version field from a genuinely
  // newer or older file: the version is believed only under a matching checksum.
  const std::span<const std::byte, kPackPreambleSize> preamble_bytes(base, kPackPreambleSize);
  const pd::Preamble pre = pd::decode_preamble(preamble_bytes);
  if (pre.magic != pd::kMagic) return fail("not a Loom pack (wrong magic bytes)");
  const auto header_end = pd::checked_add(pre.header_offset, pre.header_size);
  const auto header_checksum_matches = [&] {
    const std::span<const std::byte> header_bytes(base + pre.header_offset, pre.header_size);
    return pd::header_checksum(preamble_bytes, header_bytes) == pre.header_checksum;
  };
  constexpr std::string_view kChecksumMismatch =
      "header checksum mismatch: the preamble or header is corrupt";
  if (pre.format_version > kPackFormatVersion || pre.format_version < kPackOldestFormatVersion) {
    // Only the rules every version shares: the header lies in the file after
    // the preamble. Otherwise the bounds checks below say what is wrong.
    if (pre.header_offset >= kPackPreambleSize && header_end && *header_end <= size) {
      if (!header_checksum_matches()) return fail(kChecksumMismatch);
      if (pre.format_version > kPackFormatVersion)
        return fail(fmt::format(
            "format version {} is newer than this build of Loom reads (version {}); update Loom",
            pre.format_version, kPackFormatVersion));
      return fail(fmt::format(
          "format version {} is older than this build of Loom reads (versions {} to {}); rebake "
          "the pack",
          pre.format_version, kPackOldestFormatVersion, kPackFormatVersion));
    }
  }

  // Header bounds and checksum.
  const bool truncated = pre.file_size > size;
  const std::string truncated_message = fmt::format(
      "truncated: the file has {} bytes of the {} the pack declares", size, pre.file_size);
  if (pre.header_offset < kPackPreambleSize || pre.header_offset % kPackAlignment != 0)
    return fail(fmt::format("header offset {} is not a multiple of {} past the preamble",
                            pre.header_offset, kPackAlignment));
  if (pre.header_size < 8 || pre.header_size > pd::kMaxHeaderSize)
    return fail(
        fmt::format("header size {} is out of range [8, {}]", pre.header_size, pd::kMaxHeaderSize));
  if (!header_end || *header_end > size)
    return fail(truncated ? truncated_message
                          : fmt::format("header (offset {}, {} bytes) extends beyond the end of "
                                        "the file ({} bytes)",
                                        pre.header_offset, pre.header_size, size));
  // Past here the version is in range (out of range, the header lying in the
  // file, the block above returned; not lying in it, a check above failed).
  const std::span<const std::byte> header_bytes(base + pre.header_offset, pre.header_size);
  if (!header_checksum_matches()) return fail(kChecksumMismatch);
  if (pre.reserved0 != 0 ||
      std::any_of(pre.reserved_tail.begin(), pre.reserved_tail.end(), [](uint8_t b) { return b; }))
    return fail("reserved preamble bytes are not zero");
  if (truncated) return fail(truncated_message);
  if (pre.file_size < size)
    return fail(fmt::format("{} unexpected bytes after the pack's declared end at byte {}",
                            size - pre.file_size, pre.file_size));
  uint64_t at = 0;
  if (!all_zero({base + kPackPreambleSize, pre.header_offset - kPackPreambleSize}, &at))
    return fail(fmt::format("non-zero byte at offset {} between the preamble and the header",
                            kPackPreambleSize + at));

  // The FlatBuffers header.
  const auto* header_u8 = reinterpret_cast<const uint8_t*>(header_bytes.data());
  if (!flatbuffers::BufferHasIdentifier(header_u8, kPackFileIdentifier.data()))
    return fail(fmt::format(
        "wrong file identifier '{}' (expected '{}')",
        printable({reinterpret_cast<const char*>(header_u8) + sizeof(flatbuffers::uoffset_t),
                   flatbuffers::FlatBufferBuilder::kFileIdentifierLength}),
        kPackFileIdentifier));
  flatbuffers::Verifier verifier(header_u8, header_bytes.size(), /*max_depth=*/16,
                                 /*max_tables=*/4 * kSlotCount + 16);
  if (!fb::VerifyPackBuffer(verifier))
    return fail("the FlatBuffers header does not verify: the header is corrupt");
  const fb::Pack* pack = fb::GetPack(header_u8);
  if (pack->format_version() != pre.format_version)
    return fail(fmt::format("the header's format version {} disagrees with the preamble's {}",
                            pack->format_version(), pre.format_version));
  format_version = pre.format_version;

  // Header values.
  if (pack->bins_per_axis() < static_cast<uint32_t>(kMinBinsPerAxis) ||
      pack->bins_per_axis() > static_cast<uint32_t>(kMaxBinsPerAxis))
    return fail(fmt::format("bins_per_axis {} is outside [{}, {}]", pack->bins_per_axis(),
                            kMinBinsPerAxis, kMaxBinsPerAxis));
  if (pack->levels() < 1 || pack->levels() > static_cast<uint32_t>(kPackMaxLevels))
    return fail(fmt::format("levels {} is outside [1, {}]", pack->levels(), kPackMaxLevels));
  header.bins_per_axis = static_cast<int>(pack->bins_per_axis());
  header.levels = static_cast<int>(pack->levels());
  header.micro_patch_count = pack->micro_patch_count();
  header.vertex_count = pack->vertex_count();
  header.triangle_count = pack->triangle_count();
  header.material_count = pack->material_count();
  header.z_min = pack->z_min();
  header.z_max = pack->z_max();
  header.metadata_json = pack->metadata_json() ? pack->metadata_json()->str() : std::string();
  if (Status s = validate_header(header); !s) return fail(s.message());
  const uint64_t available = size - *header_end;
  if (const auto need = pd::expected_blob_bytes(header); !need || *need > available)
    return fail(fmt::format(
        "the header's counts (N {}, {} levels, {} micro-patches, {} vertices, {} triangles, {} "
        "materials) need {} bytes of tables but only {} follow the header",
        header.bins_per_axis, header.levels, header.micro_patch_count, header.vertex_count,
        header.triangle_count, header.material_count,
        need ? fmt::format("{}", *need) : std::string("more than 2^64"), available));

  // Every blob entry on its own.
  const auto* entries = pack->blobs();
  if (!entries) return fail("the header lists no blobs");
  for (flatbuffers::uoffset_t i = 0; i < entries->size(); ++i) {
    const fb::Blob* e = entries->Get(i);
    const auto kind = static_cast<BlobKind>(static_cast<uint8_t>(e->kind()));
    if (static_cast<int>(kind) >= kBlobKindCount)
      return fail(fmt::format("blob #{} has unknown kind {}", i, static_cast<int>(kind)));
    const int level = e->level();
    if (is_per_level(kind) && level >= header.levels)
      return fail(fmt::format("blob #{} ({}) has level {} but the header has {} levels", i,
                              blob_kind_name(kind), level, header.levels));
    if (!is_per_level(kind) && level != 0)
      return fail(fmt::format("blob #{} ({}) has level {}; only per-level tables have levels", i,
                              blob_kind_name(kind), level));
    PackBlobInfo b;
    b.kind = kind;
    b.level = level;
    b.name = blob_name(kind, level);
    const std::string_view stored_name = e->name() ? e->name()->string_view() : std::string_view();
    if (stored_name != b.name)
      return fail(fmt::format("blob #{} ({}) is named '{}'", i, b.name, printable(stored_name)));
    int& slot_of = slot[static_cast<size_t>(kind) * kPackMaxLevels + level];
    if (slot_of >= 0) return fail(fmt::format("blob {} appears twice", b.name));
    b.dtype = static_cast<DType>(static_cast<uint8_t>(e->dtype()));
    if (dtype_size(b.dtype) == 0)
      return fail(fmt::format("blob {} has unknown dtype {}", b.name, static_cast<int>(b.dtype)));
    if (b.dtype != blob_dtype(kind))
      return fail(fmt::format("blob {} has dtype {} but {} blobs hold {}", b.name,
                              dtype_name(b.dtype), blob_kind_name(kind),
                              dtype_name(blob_dtype(kind))));
    if (const auto* shape = e->shape()) {
      // The Verifier checks a vector's 4-byte length, not its 8-byte elements.
      if (reinterpret_cast<uintptr_t>(shape->Data()) % alignof(uint64_t) != 0)
        return fail(
            fmt::format("blob {} has a misaligned shape vector: the header is corrupt", b.name));
      b.shape.assign(shape->begin(), shape->end());
    }
    b.offset = e->offset();
    b.size = e->size();
    b.checksum = e->checksum();
    const auto shape_bytes = pd::byte_size(b.shape, b.dtype);
    if (!shape_bytes || *shape_bytes != b.size)
      return fail(fmt::format(
          "blob {} is {} bytes but its shape {} of {} needs {}", b.name, b.size,
          shape_string(b.shape), dtype_name(b.dtype),
          shape_bytes ? fmt::format("{}", *shape_bytes) : std::string("more than 2^64")));
    const std::vector<uint64_t> expected = expected_blob_shape(header, kind, level);
    if (b.shape != expected)
      return fail(fmt::format("blob {} has shape {} but the header calls for {}", b.name,
                              shape_string(b.shape), shape_string(expected)));
    if (b.offset % kPackAlignment != 0)
      return fail(fmt::format("blob {} offset {} is not {}-byte aligned", b.name, b.offset,
                              kPackAlignment));
    const auto end = pd::checked_add(b.offset, b.size);
    if (!end)
      return fail(
          fmt::format("blob {} offset {} plus size {} overflows", b.name, b.offset, b.size));
    if (b.offset < *header_end)
      return fail(fmt::format("blob {} (bytes [{}, {})) overlaps the header (bytes [{}, {}))",
                              b.name, b.offset, *end, pre.header_offset, *header_end));
    if (*end > size)
      return fail(
          fmt::format("blob {} (bytes [{}, {})) extends beyond the end of the file ({} "
                      "bytes)",
                      b.name, b.offset, *end, size));
    slot_of = static_cast<int>(blobs.size());
    blobs.push_back(std::move(b));
  }

  // The blobs together: complete, disjoint, zero gaps, nothing after the last.
  for (const auto& [kind, level] : pd::expected_blobs(header))
    if (index_of(kind, level) < 0)
      return fail(fmt::format("blob {} is missing", blob_name(kind, level)));
  std::vector<size_t> order(blobs.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return std::pair(blobs[a].offset, blobs[a].size) < std::pair(blobs[b].offset, blobs[b].size);
  });
  // Sorted by start, two intervals overlap only if some blob starts before the
  // previous one ends. (Every blob already starts after the header.)
  for (size_t k = 1; k < order.size(); ++k) {
    const PackBlobInfo& prev = blobs[order[k - 1]];
    const PackBlobInfo& b = blobs[order[k]];
    if (b.offset < prev.offset + prev.size)
      return fail(fmt::format("blob {} (bytes [{}, {})) overlaps blob {} (bytes [{}, {}))", b.name,
                              b.offset, b.offset + b.size, prev.name, prev.offset,
                              prev.offset + prev.size));
  }
  uint64_t covered_end = *header_end;
  for (const size_t i : order) {
    const PackBlobInfo& b = blobs[i];
    if (!all_zero({base + covered_end, b.offset - covered_end}, &at))
      return fail(fmt::format("non-zero byte at offset {} in the padding before blob {}",
                              covered_end + at, b.name));
    covered_end = b.offset + b.size;
  }
  if (covered_end != size)
    return fail(fmt::format("{} unexpected bytes after the end of the last blob at byte {}",
                            size - covered_end, covered_end));
  return Status::ok();
}

Status PackReader::Impl::check_blob(size_t i) const {
  const PackBlobInfo& b = blobs[i];
  const std::span<const std::byte> bytes = blob_bytes(i);
  const uint64_t actual = pd::checksum(bytes);
  if (actual != b.checksum)
    return fail(
        fmt::format("blob {} checksum mismatch (stored {:016x}, computed {:016x}): the "
                    "blob is corrupt",
                    b.name, b.checksum, actual));
  if (Status s = pd::check_contents(header, b.kind, bytes); !s)
    return fail(fmt::format("blob {}: {}", b.name, s.message()));
  return Status::ok();
}

Status PackReader::Impl::ensure_checked(size_t i) const {
  if (options.trust_checksums || checked[i].load(std::memory_order_acquire)) return Status::ok();
  // Two threads may both check a blob the first time; the result is the same.
  Status s = check_blob(i);
  if (s) checked[i].store(true, std::memory_order_release);
  return s;
}

// ---------------------------------------------------------------------------

Result<PackReader> PackReader::open(const std::filesystem::path& path,
                                    const PackOpenOptions& options) {
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->where = path.string();
  impl->options = options;
  const std::string& where = impl->where;

  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    if (errno == ENOENT) return error("{}: no such file", where);
    return error("{}: cannot open: {}", where, std::strerror(errno));
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int e = errno;
    ::close(fd);
    return error("{}: cannot stat: {}", where, std::strerror(e));
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    return error("{}: not a regular file", where);
  }
  const auto size = static_cast<uint64_t>(st.st_size);
  if (size < kPackPreambleSize) {
    ::close(fd);
    return error("{}: truncated or not a pack: {} bytes, less than the {}-byte preamble", where,
                 size, kPackPreambleSize);
  }
  void* mapping = ::mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
  const int map_errno = errno;
  ::close(fd);  // the mapping keeps the file
  if (mapping == MAP_FAILED)
    return error("{}: cannot map {} bytes: {}", where, size, std::strerror(map_errno));
  impl->base = static_cast<const std::byte*>(mapping);
  impl->size = size;

  LOOM_RETURN_IF_ERROR(impl->check_structure());
  impl->checked = std::make_unique<std::atomic<bool>[]>(impl->blobs.size());
  return PackReader(std::move(impl));
}

PackReader::PackReader(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
PackReader::PackReader(PackReader&& other) noexcept = default;
PackReader& PackReader::operator=(PackReader&& other) noexcept = default;
PackReader::~PackReader() = default;

const PackReader::Impl& PackReader::impl() const {
  LOOM_CHECK(impl_ != nullptr);  // use of a moved-from PackReader
  return *impl_;
}

const std::filesystem::path& PackReader::path() const { return impl().path; }
const PackHeader& PackReader::header() const { return impl().header; }
uint32_t PackReader::format_version() const { return impl().format_version; }
uint64_t PackReader::file_size() const { return impl().size; }
const PackOpenOptions& PackReader::options() const { return impl().options; }
const std::vector<PackBlobInfo>& PackReader::blobs() const { return impl().blobs; }

const PackBlobInfo* PackReader::find_blob(BlobKind kind, int level) const {
  const int i = impl().index_of(kind, level);
  return i < 0 ? nullptr : &impl().blobs[i];
}

std::span<const uint64_t> PackReader::shape(BlobKind kind, int level) const {
  const PackBlobInfo* b = find_blob(kind, level);
  return b ? std::span<const uint64_t>(b->shape) : std::span<const uint64_t>();
}

Status PackReader::verify() const {
  const Impl& m = impl();
  std::vector<Status> results(m.blobs.size());
  tbb::parallel_for(size_t{0}, m.blobs.size(), [&](size_t i) {
    results[i] = m.check_blob(i);
    if (results[i]) m.checked[i].store(true, std::memory_order_release);
  });
  for (Status& s : results)
    if (!s) return s;
  return Status::ok();
}

Result<std::span<const std::byte>> PackReader::typed_bytes(BlobKind kind, int level,
                                                           DType dtype) const {
  const Impl& m = impl();
  const int i = m.index_of(kind, level);
  if (i < 0) return error("{}: the pack has no blob {}", m.where, blob_name(kind, level));
  const PackBlobInfo& b = m.blobs[i];
  if (b.dtype != dtype)
    return error("{}: blob {} holds {}, not {}", m.where, b.name, dtype_name(b.dtype),
                 dtype_name(dtype));
  LOOM_RETURN_IF_ERROR(m.ensure_checked(i));
  return m.blob_bytes(i);
}

namespace {
template <typename T>
Result<std::span<const T>> as_typed(Result<std::span<const std::byte>> bytes) {
  if (!bytes) return bytes.status();
  // Blob offsets are 64-byte aligned and the mapping is page aligned.
  return std::span<const T>(reinterpret_cast<const T*>(bytes->data()), bytes->size() / sizeof(T));
}
}  // namespace

Result<std::span<const std::byte>> PackReader::bytes(BlobKind kind, int level) const {
  const PackBlobInfo* b = find_blob(kind, level);
  return typed_bytes(kind, level, b ? b->dtype : blob_dtype(kind));
}
Result<std::span<const float>> PackReader::floats(BlobKind kind, int level) const {
  return as_typed<float>(typed_bytes(kind, level, DType::kF32));
}
Result<std::span<const uint32_t>> PackReader::u32s(BlobKind kind, int level) const {
  return as_typed<uint32_t>(typed_bytes(kind, level, DType::kU32));
}
Result<std::span<const uint16_t>> PackReader::u16s(BlobKind kind, int level) const {
  return as_typed<uint16_t>(typed_bytes(kind, level, DType::kU16));
}
Result<std::span<const uint8_t>> PackReader::u8s(BlobKind kind, int level) const {
  return as_typed<uint8_t>(typed_bytes(kind, level, DType::kU8));
}
Result<std::span<const uint64_t>> PackReader::u64s(BlobKind kind, int level) const {
  return as_typed<uint64_t>(typed_bytes(kind, level, DType::kU64));
}

Result<BsdfTableView> PackReader::bsdf_table(BlobKind kind, int level) const {
  auto data = floats(kind, level);
  if (!data) return data.status();
  BsdfTableView view;
  view.data_ = *data;
  view.cells_ = 1 << level;
  view.bins_ = header().bins_per_axis * header().bins_per_axis;
  return view;
}

Result<BsdfTableView> PackReader::brdf(Side incident_side, int level) const {
  return bsdf_table(brdf_kind(incident_side), level);
}

Result<BsdfTableView> PackReader::btdf(Side incident_side, int level) const {
  return bsdf_table(btdf_kind(incident_side), level);
}

Result<TransparencyView> PackReader::transparency(Side incident_side, int level) const {
  auto data = floats(transparency_kind(incident_side), level);
  if (!data) return data.status();
  TransparencyView view;
  view.data_ = *data;
  view.cells_ = 1 << level;
  view.bins_ = header().bins_per_axis * header().bins_per_axis;
  return view;
}

Result<ShadowMapView> PackReader::shadow_maps() const {
  auto words = u64s(BlobKind::kShadowMaps);
  if (!words) return words.status();
  ShadowMapView view;
  view.words_data_ = *words;
  view.patches_ = header().micro_patch_count;
  view.words_ = shadow_words_per_patch(header().bins_per_axis);
  view.sphere_bins_ = 2 * header().bins_per_axis * header().bins_per_axis;
  return view;
}

Result<InterreflectionView> PackReader::interreflection() const {
  auto data = floats(BlobKind::kInterreflection);
  if (!data) return data.status();
  InterreflectionView view;
  view.data_ = *data;
  view.patches_ = header().micro_patch_count;
  view.sphere_bins_ = 2 * header().bins_per_axis * header().bins_per_axis;
  return view;
}

}  // namespace loom
