#include "detail/ray_caster.h"

#include <skelarap/errors.h>

#include <embree3/rtcore.h>

#include <array>
#include <cmath>
#include <limits>
#include <string>

namespace skelarap::detail {
namespace {

void check_device(RTCDevice device, const char* step) {
  const RTCError code = rtcGetDeviceError(device);
  if (code != RTC_ERROR_NONE)
    throw Error(std::string("Embree failed to ") + step + " (error code " + std::to_string(code) + ")");
}

}  // namespace

RayCaster::RayCaster(const Mesh& mesh) {
  if (mesh.V.rows() > 0) centre_ = (0.5 * mesh.V.colwise().minCoeff() + 0.5 * mesh.V.colwise().maxCoeff()).transpose();
  device_ = rtcNewDevice(nullptr);
  if (!device_) check_device(nullptr, "create a device");
  RTCGeometry geometry = nullptr;
  try {
    geometry = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
    // Embree owns these buffers (and pads them as its SIMD loads require).
    auto* vertices = static_cast<float*>(rtcSetNewGeometryBuffer(
        geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), mesh.V.rows()));
    auto* indices = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
        geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), mesh.F.rows()));
    check_device(device_, "allocate the mesh buffers");
    for (Eigen::Index v = 0; v < mesh.V.rows(); ++v)
      for (int k = 0; k < 3; ++k) vertices[3 * v + k] = static_cast<float>(mesh.V(v, k) - centre_[k]);
    for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
      for (int k = 0; k < 3; ++k) indices[3 * f + k] = static_cast<unsigned>(mesh.F(f, k));
    rtcCommitGeometry(geometry);

    scene_ = rtcNewScene(device_);
    rtcSetSceneFlags(scene_, RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneBuildQuality(scene_, RTC_BUILD_QUALITY_HIGH);
    rtcAttachGeometry(scene_, geometry);  // geometry id 0; the scene holds it now
    rtcReleaseGeometry(geometry);
    geometry = nullptr;
    rtcCommitScene(scene_);
    check_device(device_, "build the ray-casting scene");
  } catch (...) {
    if (geometry) rtcReleaseGeometry(geometry);
    if (scene_) rtcReleaseScene(scene_);
    rtcReleaseDevice(device_);
    throw;
  }
  // Large enough to step over float round-off at a hit, small against any feature.
  step_ = 1e-5 * bounding_box_diagonal(mesh.V);
  face_count_ = mesh.face_count();
}

RayCaster::~RayCaster() {
  rtcReleaseScene(scene_);
  rtcReleaseDevice(device_);
}

RayHit RayCaster::first_hit(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                            double near) const {
  RTCRayHit q{};
  const Eigen::Vector3d relative = origin - centre_;  // as the scene's vertices (the distance is the same)
  q.ray.org_x = static_cast<float>(relative.x());
  q.ray.org_y = static_cast<float>(relative.y());
  q.ray.org_z = static_cast<float>(relative.z());
  q.ray.dir_x = static_cast<float>(direction.x());
  q.ray.dir_y = static_cast<float>(direction.y());
  q.ray.dir_z = static_cast<float>(direction.z());
  q.ray.tnear = static_cast<float>(near);
  q.ray.tfar = std::numeric_limits<float>::infinity();
  q.ray.mask = ~0u;
  q.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  q.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  rtcIntersect1(scene_, &context, &q);

  RayHit hit;
  if (q.hit.geomID == RTC_INVALID_GEOMETRY_ID) return hit;
  hit.hit = true;
  hit.face = static_cast<int>(q.hit.primID);
  hit.distance = q.ray.tfar;
  hit.point = origin + hit.distance * direction;
  return hit;
}

bool RayCaster::contains(const Eigen::Vector3d& p) const {
  static const std::array<Eigen::Vector3d, 3> directions = {Eigen::Vector3d(0.5773, 0.6123, 0.5402).normalized(),
                                                            Eigen::Vector3d(-0.7071, 0.3162, -0.6325).normalized(),
                                                            Eigen::Vector3d(0.2673, -0.8018, 0.5345).normalized()};
  int odd = 0;
  for (const auto& d : directions) odd += crossings(p, d) % 2;
  return odd >= 2;
}

int RayCaster::crossings(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction) const {
  int count = 0;
  double near = 0;
  // Step past each hit; the step also skips the twin hit on a neighbouring triangle
  // when the ray passes through a shared edge. Stepping at least one float ulp, and
  // at most once per triangle, guarantees the loop ends far from the origin too.
  for (RayHit h = first_hit(origin, direction, near); h.hit && count < face_count_;
       h = first_hit(origin, direction, near)) {
    ++count;
    near = std::nextafter(static_cast<float>(h.distance + step_), std::numeric_limits<float>::infinity());
  }
  return count;
}

}  // namespace skelarap::detail
