// The one place Loom talks to Embree 3.
//
// A RayDevice owns an Embree device (and records its first error); a RayScene
// owns an Embree scene of triangle meshes and instances of other RayScenes of the
// same device. Headers that include this one see only Loom's types. Scenes are
// immutable after commit() and safe to trace from many threads at once.
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <span>
#include <string>

#include "common/math.h"
#include "common/status.h"

namespace loom {

inline constexpr uint32_t kInvalidId = std::numeric_limits<uint32_t>::max();

struct Ray {
  Vec3 origin;
  Vec3 dir;  // need not be unit length; t is in units of |dir|
  float tmin = 0.0f;
  float tmax = std::numeric_limits<float>::infinity();
};

struct Hit {
  float t = std::numeric_limits<float>::infinity();
  uint32_t geom_id = kInvalidId;  // triangle geometry's id, in the scene that holds it
  uint32_t prim_id = kInvalidId;  // triangle index within that geometry
  uint32_t inst_id = kInvalidId;  // instance's id in the top scene, when the hit is inside one
  float u = 0, v = 0;             // barycentrics of vertices 1 and 2
  // Unnormalized geometric normal (v1-v0)x(v2-v0) in the space of the triangle's own
  // scene: world space for top-level geometry, the child's space inside an instance.
  Vec3 ng;
  bool valid() const { return geom_id != kInvalidId; }
};

class RayDevice {
 public:
  // Creates an Embree device; errors (unsupported CPU, out of memory) come back as a Status.
  static Result<std::shared_ptr<RayDevice>> create();
  ~RayDevice();
  RayDevice(const RayDevice&) = delete;
  RayDevice& operator=(const RayDevice&) = delete;

  // The first error Embree reported since creation ("" if none).
  std::string first_error() const;
  void* native() const { return device_; }

 private:
  RayDevice() = default;
  static void on_error(void* user, int code, const char* message);
  void* device_ = nullptr;
  struct ErrorState;
  std::unique_ptr<ErrorState> errors_;
};

class RayScene {
 public:
  explicit RayScene(std::shared_ptr<RayDevice> device);
  ~RayScene();
  RayScene(RayScene&&) noexcept;
  RayScene& operator=(RayScene&&) noexcept;
  RayScene(const RayScene&) = delete;
  RayScene& operator=(const RayScene&) = delete;

  // Adds a triangle mesh (copied); indices hold 3 per triangle. Returns its geometry id.
  Result<uint32_t> add_triangles(std::span<const Vec3> positions, std::span<const uint32_t> indices);
  // Adds an instance of a committed child scene placed by a 3x4 affine matrix
  // (row-major: world = M * [p, 1]). Returns its geometry id.
  Result<uint32_t> add_instance(const RayScene& child, const float world_from_child[12]);
  // Builds the acceleration structure; no geometry may be added afterwards.
  Status commit();

  Hit intersect(const Ray& ray) const;
  // True when something blocks the ray between tmin and tmax.
  bool occluded(const Ray& ray) const;

  void* native() const { return scene_; }
  // The device it was built on: more scenes may share it.
  const std::shared_ptr<RayDevice>& device() const { return device_; }

 private:
  std::shared_ptr<RayDevice> device_;
  void* scene_ = nullptr;
  bool committed_ = false;
};

// Sets flush-to-zero and denormals-are-zero in the calling thread (Embree's advice
// for every thread that traces).
void enable_flush_denormals();

}  // namespace loom
