#include "common/embree.h"

#include <embree3/rtcore.h>
#include <pmmintrin.h>
#include <xmmintrin.h>

#include <mutex>

namespace loom {

struct RayDevice::ErrorState {
  mutable std::mutex mutex;
  std::string first;
};

namespace {
const char* error_name(RTCError code) {
  switch (code) {
    case RTC_ERROR_NONE: return "no error";
    case RTC_ERROR_UNKNOWN: return "unknown error";
    case RTC_ERROR_INVALID_ARGUMENT: return "invalid argument";
    case RTC_ERROR_INVALID_OPERATION: return "invalid operation";
    case RTC_ERROR_OUT_OF_MEMORY: return "out of memory";
    case RTC_ERROR_UNSUPPORTED_CPU: return "unsupported CPU";
    case RTC_ERROR_CANCELLED: return "cancelled";
  }
  return "unknown error";
}

RTCScene scene_of(void* p) { return static_cast<RTCScene>(p); }
RTCDevice device_of(void* p) { return static_cast<RTCDevice>(p); }
}  // namespace

void RayDevice::on_error(void* user, int code, const char* message) {
  auto* self = static_cast<RayDevice*>(user);
  std::lock_guard lock(self->errors_->mutex);
  if (self->errors_->first.empty())
    self->errors_->first = fmt::format("Embree: {}: {}", error_name(static_cast<RTCError>(code)),
                                       message ? message : "");
}

Result<std::shared_ptr<RayDevice>> RayDevice::create() {
  std::shared_ptr<RayDevice> device(new RayDevice());
  device->errors_ = std::make_unique<ErrorState>();
  RTCDevice d = rtcNewDevice(nullptr);
  if (!d) return error("Embree: cannot create a device: {}", error_name(rtcGetDeviceError(nullptr)));
  device->device_ = d;
  rtcSetDeviceErrorFunction(
      d, [](void* user, RTCError code, const char* str) { on_error(user, code, str); }, device.get());
  return device;
}

RayDevice::~RayDevice() {
  if (device_) rtcReleaseDevice(device_of(device_));
}

std::string RayDevice::first_error() const {
  std::lock_guard lock(errors_->mutex);
  return errors_->first;
}

RayScene::RayScene(std::shared_ptr<RayDevice> device) : device_(std::move(device)) {
  scene_ = rtcNewScene(device_of(device_->native()));
  if (scene_) {
    rtcSetSceneBuildQuality(scene_of(scene_), RTC_BUILD_QUALITY_HIGH);
    // Watertight traversal: no ray slips through an edge two triangles share
    // (matters for closed samples and light leaks at junctions).
    rtcSetSceneFlags(scene_of(scene_), RTC_SCENE_FLAG_ROBUST);
  }
}

RayScene::~RayScene() {
  if (scene_) rtcReleaseScene(scene_of(scene_));
}

RayScene::RayScene(RayScene&& other) noexcept
    : device_(std::move(other.device_)), scene_(other.scene_), committed_(other.committed_) {
  other.scene_ = nullptr;
}

RayScene& RayScene::operator=(RayScene&& other) noexcept {
  if (this != &other) {
    if (scene_) rtcReleaseScene(scene_of(scene_));
    device_ = std::move(other.device_);
    scene_ = other.scene_;
    committed_ = other.committed_;
    other.scene_ = nullptr;
  }
  return *this;
}

Result<uint32_t> RayScene::add_triangles(std::span<const Vec3> positions,
                                         std::span<const uint32_t> indices) {
  if (!scene_) return error("Embree: no scene ({})", device_->first_error());
  if (committed_) return error("internal error: geometry added to a committed ray scene");
  if (indices.size() % 3 != 0) return error("internal error: triangle index count not a multiple of 3");
  for (uint32_t i : indices)
    if (i >= positions.size()) return error("internal error: triangle index {} out of range", i);
  RTCGeometry geom = rtcNewGeometry(device_of(device_->native()), RTC_GEOMETRY_TYPE_TRIANGLE);
  if (!geom) return error("Embree: cannot create a triangle geometry: {}", device_->first_error());
  auto* vertices = static_cast<float*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), positions.size()));
  auto* tris = static_cast<uint32_t*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), indices.size() / 3));
  if (!vertices || !tris) {
    rtcReleaseGeometry(geom);
    return error("Embree: cannot allocate geometry buffers: {}", device_->first_error());
  }
  for (size_t i = 0; i < positions.size(); ++i) {
    vertices[3 * i + 0] = positions[i].x;
    vertices[3 * i + 1] = positions[i].y;
    vertices[3 * i + 2] = positions[i].z;
  }
  std::copy(indices.begin(), indices.end(), tris);
  rtcCommitGeometry(geom);
  const uint32_t id = rtcAttachGeometry(scene_of(scene_), geom);
  rtcReleaseGeometry(geom);
  return id;
}

Result<uint32_t> RayScene::add_instance(const RayScene& child, const float world_from_child[12]) {
  if (!scene_ || !child.scene_) return error("Embree: no scene ({})", device_->first_error());
  if (committed_) return error("internal error: instance added to a committed ray scene");
  if (!child.committed_) return error("internal error: instancing an uncommitted ray scene");
  RTCGeometry geom = rtcNewGeometry(device_of(device_->native()), RTC_GEOMETRY_TYPE_INSTANCE);
  if (!geom) return error("Embree: cannot create an instance: {}", device_->first_error());
  rtcSetGeometryInstancedScene(geom, scene_of(child.scene_));
  // Embree's FLOAT3X4_ROW_MAJOR layout is exactly the 3x4 row-major matrix we take.
  rtcSetGeometryTransform(geom, 0, RTC_FORMAT_FLOAT3X4_ROW_MAJOR, world_from_child);
  rtcCommitGeometry(geom);
  const uint32_t id = rtcAttachGeometry(scene_of(scene_), geom);
  rtcReleaseGeometry(geom);
  return id;
}

Status RayScene::commit() {
  if (!scene_) return error("Embree: no scene ({})", device_->first_error());
  rtcCommitScene(scene_of(scene_));
  committed_ = true;
  if (const std::string e = device_->first_error(); !e.empty()) return Status::error(e);
  return Status::ok();
}

Hit RayScene::intersect(const Ray& ray) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh;
  rh.ray.org_x = ray.origin.x;
  rh.ray.org_y = ray.origin.y;
  rh.ray.org_z = ray.origin.z;
  rh.ray.dir_x = ray.dir.x;
  rh.ray.dir_y = ray.dir.y;
  rh.ray.dir_z = ray.dir.z;
  rh.ray.tnear = ray.tmin;
  rh.ray.tfar = ray.tmax;
  rh.ray.time = 0.0f;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scene_of(scene_), &context, &rh);
  Hit hit;
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return hit;
  hit.t = rh.ray.tfar;
  hit.geom_id = rh.hit.geomID;
  if (rh.hit.instID[0] != RTC_INVALID_GEOMETRY_ID) hit.inst_id = rh.hit.instID[0];
  hit.prim_id = rh.hit.primID;
  hit.u = rh.hit.u;
  hit.v = rh.hit.v;
  hit.ng = {rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z};
  return hit;
}

bool RayScene::occluded(const Ray& ray) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay r;
  r.org_x = ray.origin.x;
  r.org_y = ray.origin.y;
  r.org_z = ray.origin.z;
  r.dir_x = ray.dir.x;
  r.dir_y = ray.dir.y;
  r.dir_z = ray.dir.z;
  r.tnear = ray.tmin;
  r.tfar = ray.tmax;
  r.time = 0.0f;
  r.mask = 0xFFFFFFFFu;
  r.id = 0;
  r.flags = 0;
  rtcOccluded1(scene_of(scene_), &context, &r);
  return r.tfar < 0.0f;  // Embree sets tfar to -inf on a hit
}

void enable_flush_denormals() {
  _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
  _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
}

}  // namespace loom
