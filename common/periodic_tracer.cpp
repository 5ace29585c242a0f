#include "common/periodic_tracer.h"

#include <algorithm>

#include <cmath>
#include <limits>

namespace loom {

namespace {

float wrap01(float v) {
  float w = v - std::floor(v);
  if (w >= 1.0f) w = 0.0f;  // floor rounding can give exactly 1 for tiny negatives
  return w;
}

}  // namespace

Result<PeriodicTracer> PeriodicTracer::build(std::span<const Vec3> positions, std::span<const uint32_t> indices,
                                            float z_min, float z_max) {
  if (indices.size() < 3) return error("the sample has no triangles");
  if (!(z_max > z_min)) return error("the sample's slab is empty (z_min {} >= z_max {})", z_min, z_max);
  PeriodicTracer tracer;
  tracer.z_min_ = z_min;
  tracer.z_max_ = z_max;
  const float extent = std::max({1.0f, std::fabs(z_min), std::fabs(z_max)});
  tracer.epsilon_ = 2e-5f * extent;
  auto device = RayDevice::create();
  if (!device) return device.status();
  tracer.device_ = *device;
  tracer.rays_ = std::make_shared<RayScene>(tracer.device_);
  auto id = tracer.rays_->add_triangles(positions, indices);
  if (!id) return id.status();
  LOOM_RETURN_IF_ERROR(tracer.rays_->commit());
  return tracer;
}

PeriodicHit PeriodicTracer::trace(Vec3 origin, Vec3 dir, float max_distance) const {
  constexpr float kInf = std::numeric_limits<float>::infinity();
  PeriodicHit result;
  Vec3 o(wrap01(origin.x), wrap01(origin.y), origin.z);
  float travelled = 0;
  for (int crossing = 0; crossing < kMaxCellCrossings; ++crossing) {
    // Distance to the current cell's sides and to the slab's faces.
    const float tx = dir.x > 0 ? (1.0f - o.x) / dir.x : (dir.x < 0 ? -o.x / dir.x : kInf);
    const float ty = dir.y > 0 ? (1.0f - o.y) / dir.y : (dir.y < 0 ? -o.y / dir.y : kInf);
    const float tz = dir.z > 0 ? (z_max_ - o.z) / dir.z : (dir.z < 0 ? (z_min_ - o.z) / dir.z : kInf);
    const float t_cell = std::max(0.0f, std::min({tx, ty, tz}));
    const bool last = travelled + t_cell >= max_distance;
    // A hair past the cell boundary so faces lying on it are never missed.
    const float reach = last ? std::max(max_distance - travelled, 0.0f) : t_cell * (1.0f + 1e-6f) + 1e-7f;
    const Hit hit = rays_->intersect(Ray{o, dir, 0.0f, reach});
    ++result.queries;
    if (hit.valid()) {
      result.end = TraceEnd::kHit;
      result.triangle = hit.prim_id;
      const Vec3 p = o + dir * hit.t;
      result.point = Vec3(wrap01(p.x), wrap01(p.y), p.z);
      result.normal = normalize(hit.ng);
      result.distance = travelled + hit.t;
      return result;
    }
    if (last && !(tz <= tx && tz <= ty && travelled + tz <= max_distance)) {
      result.end = TraceEnd::kExitSide;
      result.distance = max_distance;
      return result;
    }
    if (tz <= tx && tz <= ty) {
      result.end = dir.z > 0 ? TraceEnd::kExitFront : TraceEnd::kExitBack;
      result.distance = travelled + tz;
      return result;
    }
    // Step into the neighbouring cell: the crossed coordinate re-enters on the other side.
    o = o + dir * t_cell;
    travelled += t_cell;
    if (tx <= ty) o.x = dir.x > 0 ? 0.0f : 1.0f;
    if (ty <= tx) o.y = dir.y > 0 ? 0.0f : 1.0f;
    o.x = std::clamp(o.x, 0.0f, 1.0f);
    o.y = std::clamp(o.y, 0.0f, 1.0f);
  }
  result.end = TraceEnd::kLost;
  result.distance = travelled;
  return result;
}

PeriodicTracer::Visibility PeriodicTracer::visibility(Vec3 origin, Vec3 dir, float max_distance) const {
  constexpr float kInf = std::numeric_limits<float>::infinity();
  Visibility result;
  Vec3 o(wrap01(origin.x), wrap01(origin.y), origin.z);
  float travelled = 0;
  for (int crossing = 0; crossing < kMaxCellCrossings; ++crossing) {
    // As trace(): the cell's sides and the slab's faces, a hair past the boundary.
    const float tx = dir.x > 0 ? (1.0f - o.x) / dir.x : (dir.x < 0 ? -o.x / dir.x : kInf);
    const float ty = dir.y > 0 ? (1.0f - o.y) / dir.y : (dir.y < 0 ? -o.y / dir.y : kInf);
    const float tz = dir.z > 0 ? (z_max_ - o.z) / dir.z : (dir.z < 0 ? (z_min_ - o.z) / dir.z : kInf);
    const float t_cell = std::max(0.0f, std::min({tx, ty, tz}));
    const bool last = travelled + t_cell >= max_distance;
    const float reach = last ? std::max(max_distance - travelled, 0.0f) : t_cell * (1.0f + 1e-6f) + 1e-7f;
    ++result.queries;
    if (rays_->occluded(Ray{o, dir, 0.0f, reach})) {
      result.end = TraceEnd::kHit;
      return result;
    }
    if (last && !(tz <= tx && tz <= ty && travelled + tz <= max_distance)) {
      result.end = TraceEnd::kExitSide;
      return result;
    }
    if (tz <= tx && tz <= ty) {
      result.end = dir.z > 0 ? TraceEnd::kExitFront : TraceEnd::kExitBack;
      return result;
    }
    o = o + dir * t_cell;
    travelled += t_cell;
    if (tx <= ty) o.x = dir.x > 0 ? 0.0f : 1.0f;
    if (ty <= tx) o.y = dir.y > 0 ? 0.0f : 1.0f;
    o.x = std::clamp(o.x, 0.0f, 1.0f);
    o.y = std::clamp(o.y, 0.0f, 1.0f);
  }
  result.end = TraceEnd::kLost;
  return result;
}

bool PeriodicTracer::escapes(Vec3 origin, Vec3 dir) const {
  const TraceEnd end = visibility(origin, dir).end;
  return end == TraceEnd::kExitFront || end == TraceEnd::kExitBack || end == TraceEnd::kExitSide;
}

}  // namespace loom
