// Names, dtypes, header rules and expected shapes of the pack format (pack.h).
#include <cmath>

#include "formats/pack.h"

namespace loom {
namespace {

constexpr std::array<std::string_view, kBlobKindCount> kKindNames = {
    "brdf_front",         "brdf_back",         "btdf_front",         "btdf_back",
    "transparency_front", "transparency_back", "shadow_maps",        "interreflection",
    "vertices",           "triangles",         "triangle_materials", "materials",
};

constexpr std::array<std::string_view, kDTypeCount> kDTypeNames = {"f32", "u32", "u16", "u8",
                                                                   "u64"};
constexpr std::array<uint64_t, kDTypeCount> kDTypeSizes = {4, 4, 2, 1, 8};

bool valid_kind(BlobKind kind) { return static_cast<int>(kind) < kBlobKindCount; }

}  // namespace

std::string_view blob_kind_name(BlobKind kind) {
  if (!valid_kind(kind)) return "unknown";
  return kKindNames[static_cast<size_t>(kind)];
}

std::optional<BlobKind> blob_kind_from_name(std::string_view name) {
  for (int k = 0; k < kBlobKindCount; ++k)
    if (kKindNames[k] == name) return static_cast<BlobKind>(k);
  return std::nullopt;
}

std::string_view dtype_name(DType dtype) {
  const auto i = static_cast<size_t>(dtype);
  if (i >= kDTypeNames.size()) return "unknown";
  return kDTypeNames[i];
}

uint64_t dtype_size(DType dtype) {
  const auto i = static_cast<size_t>(dtype);
  return i < kDTypeSizes.size() ? kDTypeSizes[i] : 0;
}

DType blob_dtype(BlobKind kind) {
  switch (kind) {
    case BlobKind::kShadowMaps: return DType::kU64;
    case BlobKind::kTriangles:
    case BlobKind::kTriangleMaterials: return DType::kU32;
    default: return DType::kF32;
  }
}

bool is_per_level(BlobKind kind) {
  switch (kind) {
    case BlobKind::kBrdfFront:
    case BlobKind::kBrdfBack:
    case BlobKind::kBtdfFront:
    case BlobKind::kBtdfBack:
    case BlobKind::kTransparencyFront:
    case BlobKind::kTransparencyBack: return true;
    default: return false;
  }
}

std::string blob_name(BlobKind kind, int level) {
  if (is_per_level(kind)) return fmt::format("{}/{}", blob_kind_name(kind), level);
  return std::string(blob_kind_name(kind));
}

BlobKind brdf_kind(Side incident_side) {
  return incident_side == Side::kFront ? BlobKind::kBrdfFront : BlobKind::kBrdfBack;
}
BlobKind btdf_kind(Side incident_side) {
  return incident_side == Side::kFront ? BlobKind::kBtdfFront : BlobKind::kBtdfBack;
}
BlobKind transparency_kind(Side incident_side) {
  return incident_side == Side::kFront ? BlobKind::kTransparencyFront : BlobKind::kTransparencyBack;
}

Status validate_header(const PackHeader& h) {
  if (h.bins_per_axis < kMinBinsPerAxis || h.bins_per_axis > kMaxBinsPerAxis)
    return error("bins_per_axis {} is outside [{}, {}]", h.bins_per_axis, kMinBinsPerAxis,
                 kMaxBinsPerAxis);
  if (h.levels < 1 || h.levels > kPackMaxLevels)
    return error("levels {} is outside [1, {}]", h.levels, kPackMaxLevels);
  if (!std::isfinite(h.z_min) || !std::isfinite(h.z_max) || h.z_min > h.z_max)
    return error("tile z range [{}, {}] is not a finite interval", h.z_min, h.z_max);
  const bool any = h.micro_patch_count || h.vertex_count || h.triangle_count || h.material_count;
  const bool all = h.micro_patch_count && h.vertex_count && h.triangle_count && h.material_count;
  if (any && !all)
    return error(
        "micro-geometry counts must be all zero or all non-zero (micro-patches {}, vertices "
        "{}, triangles {}, materials {})",
        h.micro_patch_count, h.vertex_count, h.triangle_count, h.material_count);
  return Status::ok();
}

uint64_t shadow_words_per_patch(int bins_per_axis) {
  LOOM_CHECK(bins_per_axis >= kMinBinsPerAxis && bins_per_axis <= kMaxBinsPerAxis);
  const uint64_t sphere_bins = 2 * static_cast<uint64_t>(bins_per_axis) * bins_per_axis;
  return (sphere_bins + 63) / 64;
}

std::vector<uint64_t> expected_blob_shape(const PackHeader& h, BlobKind kind, int level) {
  LOOM_CHECK(h.bins_per_axis >= kMinBinsPerAxis && h.bins_per_axis <= kMaxBinsPerAxis);
  LOOM_CHECK(h.levels >= 1 && h.levels <= kPackMaxLevels);
  LOOM_CHECK(valid_kind(kind));
  if (is_per_level(kind)) {
    LOOM_CHECK(level >= 0 && level < h.levels);
  } else {
    LOOM_CHECK_EQ(level, 0);
  }
  const uint64_t bins = static_cast<uint64_t>(h.bins_per_axis) * h.bins_per_axis;
  const uint64_t cells = uint64_t{1} << level;
  switch (kind) {
    case BlobKind::kBrdfFront:
    case BlobKind::kBrdfBack:
    case BlobKind::kBtdfFront:
    case BlobKind::kBtdfBack: return {cells, cells, bins, bins, kPackChannels};
    case BlobKind::kTransparencyFront:
    case BlobKind::kTransparencyBack: return {cells, cells, bins};
    case BlobKind::kShadowMaps:
      return {h.micro_patch_count, shadow_words_per_patch(h.bins_per_axis)};
    case BlobKind::kInterreflection: return {h.micro_patch_count, 2 * bins, kPackChannels};
    case BlobKind::kVertices: return {h.vertex_count, 3};
    case BlobKind::kTriangles: return {h.triangle_count, 3};
    case BlobKind::kTriangleMaterials: return {h.triangle_count};
    case BlobKind::kMaterials: return {h.material_count, kPackMaterialFloats};
  }
  LOOM_CHECK(false);
  return {};
}

}  // namespace loom
