#include "detail/ray_caster.h"

#include <skelarap/errors.h>

#include <embree3/rtcore.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <tuple>
#include <utility>

namespace skelarap::detail {
namespace {

void check_device(RTCDevice device, const char* step) {
  const RTCError code = rtcGetDeviceError(device);
  if (code != RTC_ERROR_NONE)
    throw Error(std::string("Embree failed to ") + step + " (error code " + std::to_string(code) + ")");
}

/// A reference to the process's one Embree device (created on first use, never released:
/// it lives until exit). Creating a device costs about a millisecond, which every change
/// of the handle set paid when a free part needed a point query. Devices are thread safe,
/// and Embree keeps each thread's error code apart.
RTCDevice shared_device() {
  static const RTCDevice device = [] {
    const RTCDevice created = rtcNewDevice(nullptr);
    if (!created) check_device(nullptr, "create a device");  // throws; the next call tries again
    return created;
  }();
  rtcRetainDevice(device);
  return device;
}

/// A reference to the shared device and a scene holding one geometry, filled by
/// `fill(geometry)`; on failure releases both and throws.
template <class Fill>
std::pair<RTCDevice, RTCScene> build_scene(RTCGeometryType type, RTCBuildQuality quality, RTCSceneFlags flags,
                                           const char* what, Fill fill) {
  RTCDevice device = shared_device();
  RTCGeometry geometry = nullptr;
  RTCScene scene = nullptr;
  try {
    geometry = rtcNewGeometry(device, type);
    fill(device, geometry);
    rtcCommitGeometry(geometry);
    scene = rtcNewScene(device);
    rtcSetSceneFlags(scene, flags);
    rtcSetSceneBuildQuality(scene, quality);
    rtcAttachGeometry(scene, geometry);  // geometry id 0; the scene holds it now
    rtcReleaseGeometry(geometry);
    geometry = nullptr;
    rtcCommitScene(scene);
    check_device(device, what);
  } catch (...) {
    if (geometry) rtcReleaseGeometry(geometry);
    if (scene) rtcReleaseScene(scene);
    rtcReleaseDevice(device);
    throw;
  }
  return {device, scene};
}

Eigen::Vector3d box_centre(const Eigen::MatrixX3d& points) {
  if (points.rows() == 0) return Eigen::Vector3d::Zero();
  return (0.5 * points.colwise().minCoeff() + 0.5 * points.colwise().maxCoeff()).transpose();
}

/// The middle of a column (the upper median: no rounding), reordering `values`.
double median_of(std::vector<double>& values) {
  const auto middle = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
  std::nth_element(values.begin(), middle, values.end());
  return *middle;
}

/// Rays must stay inside Embree's float range (|x| < 1.8e18, else an assertion aborts
/// the process): a scene coordinate beyond this is clamped, a ray from beyond it misses.
constexpr float kSceneLimit = 1e17f;

}  // namespace

RayCaster::RayCaster(const Mesh& mesh) {
  // The scene's frame: the vertices' median, and a power of two that takes their median
  // distance from it (in the max norm) into [1, 2). Robust to a stray vertex: about the
  // box's centre, one vertex 1e8 away from a capsule of size 10 rounded the capsule's
  // floats to units of 4, and a bounding-box step skipped 1,000 units past each hit, so
  // every skeleton joint read as outside. The scale keeps Embree's floats at unit size
  // whatever the mesh's: a capsule scaled by 1e18 made rays Embree aborts on, one at
  // 1e-19 underflowed in its edge tests.
  std::vector<double> column(static_cast<size_t>(mesh.V.rows()));
  for (int k = 0; k < 3; ++k) {
    for (Eigen::Index v = 0; v < mesh.V.rows(); ++v) column[static_cast<size_t>(v)] = mesh.V(v, k);
    centre_[k] = column.empty() ? 0 : median_of(column);
  }
  for (Eigen::Index v = 0; v < mesh.V.rows(); ++v)
    column[static_cast<size_t>(v)] = (mesh.V.row(v).transpose() - centre_).cwiseAbs().maxCoeff();
  const double radius = column.empty() ? 0 : median_of(column);
  const double size = radius > 0 ? radius : (mesh.V.rows() ? (mesh.V.rowwise() - centre_.transpose()).cwiseAbs().maxCoeff() : 0);
  if (size > 0 && std::isfinite(size)) scale_ = std::ldexp(1.0, std::clamp(-std::ilogb(size), -1000, 1000));
  std::tie(device_, scene_) = build_scene(
      RTC_GEOMETRY_TYPE_TRIANGLE, RTC_BUILD_QUALITY_HIGH, RTC_SCENE_FLAG_ROBUST, "build the ray-casting scene",
      [&](RTCDevice device, RTCGeometry geometry) {
        // Embree owns these buffers (and pads them as its SIMD loads require).
        auto* vertices = static_cast<float*>(rtcSetNewGeometryBuffer(
            geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), mesh.V.rows()));
        auto* indices = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
            geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), mesh.F.rows()));
        check_device(device, "allocate the mesh buffers");
        for (Eigen::Index v = 0; v < mesh.V.rows(); ++v)
          for (int k = 0; k < 3; ++k)
            vertices[3 * v + k] = std::clamp(static_cast<float>((mesh.V(v, k) - centre_[k]) * scale_), -kSceneLimit, kSceneLimit);
        for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
          for (int k = 0; k < 3; ++k) indices[3 * f + k] = static_cast<unsigned>(mesh.F(f, k));
      });
  // Large enough to step over float round-off at a hit, small against any feature (in
  // the scene's units, where the mesh's typical radius is 1 to 2).
  step_ = 3e-5;
  face_count_ = mesh.face_count();
}

RayCaster::~RayCaster() {
  rtcReleaseScene(scene_);
  rtcReleaseDevice(device_);
}

RayHit RayCaster::first_hit(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                            double near) const {
  RayHit hit;
  const Eigen::Vector3d relative = (origin - centre_) * scale_;  // as the scene's vertices
  const float tnear = static_cast<float>(near * scale_);
  if (!(relative.cwiseAbs().maxCoeff() < kSceneLimit) || !direction.allFinite() || !(tnear >= 0 && tnear < kSceneLimit))
    return hit;  // from beyond the scene (or NaN): no ray Embree takes
  RTCRayHit q{};
  q.ray.org_x = static_cast<float>(relative.x());
  q.ray.org_y = static_cast<float>(relative.y());
  q.ray.org_z = static_cast<float>(relative.z());
  q.ray.dir_x = static_cast<float>(direction.x());
  q.ray.dir_y = static_cast<float>(direction.y());
  q.ray.dir_z = static_cast<float>(direction.z());
  q.ray.tnear = tnear;
  q.ray.tfar = std::numeric_limits<float>::infinity();
  q.ray.mask = ~0u;
  q.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  q.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  rtcIntersect1(scene_, &context, &q);

  if (q.hit.geomID == RTC_INVALID_GEOMETRY_ID) return hit;
  hit.hit = true;
  hit.face = static_cast<int>(q.hit.primID);
  hit.distance = q.ray.tfar / scale_;  // exact: a power of two
  hit.point = origin + hit.distance * direction;
  return hit;
}

// Three skew directions, for the inside test's vote and the on-surface probe.
const std::array<Eigen::Vector3d, 3>& RayCaster::probe_directions() {
  static const std::array<Eigen::Vector3d, 3> directions = {Eigen::Vector3d(0.5773, 0.6123, 0.5402).normalized(),
                                                            Eigen::Vector3d(-0.7071, 0.3162, -0.6325).normalized(),
                                                            Eigen::Vector3d(0.2673, -0.8018, 0.5345).normalized()};
  return directions;
}

bool RayCaster::contains(const Eigen::Vector3d& p) const {
  int odd = 0;
  for (const auto& d : probe_directions()) odd += crossings(p, d) % 2;
  return odd >= 2;
}

bool RayCaster::touches(const Eigen::Vector3d& p) const {
  // Rays from just behind p, both ways along three skew directions: a surface through p
  // is hit at about the step back, whichever way it faces.
  // 1e-6 of the mesh's size, and at least 8 float steps of p's scene coordinates (which
  // Embree rounds to floats: ~1e-6 at |x| ≈ 8 in the scene's unit size).
  const double largest = ((p - centre_) * scale_).cwiseAbs().maxCoeff();
  const double tolerance = 1e-6 * std::max(1.0, largest) / scale_;  // scene units are the mesh's size over scale_
  for (const Eigen::Vector3d& d : probe_directions())
    for (const double sign : {1.0, -1.0}) {
      const RayHit h = first_hit(p - sign * tolerance * d, sign * d);
      if (h.hit && h.distance <= 2 * tolerance) return true;
    }
  return false;
}

int RayCaster::crossings(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction) const {
  int count = 0;
  for_each_crossing(origin, direction, [&](int) { ++count; });
  return count;
}

void RayCaster::crossed_faces(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, std::vector<int>& faces) const {
  faces.clear();
  for_each_crossing(origin, direction, [&](int face) { faces.push_back(face); });
}

template <class OnCrossing>
void RayCaster::for_each_crossing(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, OnCrossing&& on_crossing) const {
  int count = 0;
  double near = 0;
  // Step past each hit; the step also skips the twin hit on a neighbouring triangle
  // when the ray passes through a shared edge. Stepping at least one float ulp (in the
  // scene's units, which first_hit gives Embree exactly), and at most once per
  // triangle, guarantees the loop ends far from the origin too.
  for (RayHit h = first_hit(origin, direction, near); h.hit && count < face_count_;
       h = first_hit(origin, direction, near)) {
    ++count;
    on_crossing(h.face);
    near = std::nextafter(static_cast<float>(h.distance * scale_ + step_), std::numeric_limits<float>::infinity()) / scale_;
  }
}

namespace {

struct NearestSearch {
  const Eigen::MatrixX3d* points;
  const std::vector<int>* subset;
  Eigen::Vector3d q;
  std::size_t k;
  double slack;
  std::vector<std::pair<double, int>> heap;  // (squared distance, row), farthest on top
};

bool visit_candidate(RTCPointQueryFunctionArguments* args) {
  auto& s = *static_cast<NearestSearch*>(args->userPtr);
  const int row = (*s.subset)[args->primID];
  const std::pair<double, int> candidate((s.points->row(row).transpose() - s.q).squaredNorm(), row);
  if (s.heap.size() == s.k && !(candidate < s.heap.front())) return false;
  s.heap.push_back(candidate);
  std::push_heap(s.heap.begin(), s.heap.end());
  if (s.heap.size() > s.k) std::pop_heap(s.heap.begin(), s.heap.end()), s.heap.pop_back();
  if (s.heap.size() < s.k) return false;
  // Only farther boxes can be skipped now: widened so that float boxes never cull a tie.
  const float radius = static_cast<float>(std::sqrt(s.heap.front().first) + s.slack);
  if (!(radius < args->query->radius)) return false;
  args->query->radius = radius;
  return true;
}

}  // namespace

NearestPoints::NearestPoints(const Eigen::MatrixX3d& points, std::vector<int> subset)
    : points_(points), subset_(std::move(subset)) {
  Eigen::MatrixX3d chosen(static_cast<Eigen::Index>(subset_.size()), 3);
  for (std::size_t i = 0; i < subset_.size(); ++i) chosen.row(static_cast<Eigen::Index>(i)) = points.row(subset_[i]);
  centre_ = box_centre(chosen);
  // Float keeps ~1e-7 of the extent: a slack of 1e-5 of it covers the boxes' rounding.
  slack_ = 1e-5 * bounding_box_diagonal(chosen);
  // A user geometry of one box per point: Embree 3's point queries skip its point
  // geometries (the callback is never called for them).
  std::vector<float> relative(3 * subset_.size());
  for (Eigen::Index i = 0; i < chosen.rows(); ++i)
    for (int c = 0; c < 3; ++c) relative[3 * i + c] = static_cast<float>(chosen(i, c) - centre_[c]);
  std::tie(device_, scene_) = build_scene(
      RTC_GEOMETRY_TYPE_USER, RTC_BUILD_QUALITY_MEDIUM, RTC_SCENE_FLAG_NONE, "build the point scene",
      [&](RTCDevice, RTCGeometry geometry) {
        rtcSetGeometryUserPrimitiveCount(geometry, static_cast<unsigned>(subset_.size()));
        rtcSetGeometryUserData(geometry, relative.data());
        rtcSetGeometryBoundsFunction(
            geometry,
            [](const RTCBoundsFunctionArguments* args) {
              const float* p = static_cast<const float*>(args->geometryUserPtr) + 3 * args->primID;
              *args->bounds_o = RTCBounds{p[0], p[1], p[2], 0, p[0], p[1], p[2], 0};
            },
            nullptr);
      });
}

NearestPoints::~NearestPoints() {
  rtcReleaseScene(scene_);
  rtcReleaseDevice(device_);
}

std::vector<int> NearestPoints::nearest(const Eigen::Vector3d& q, std::size_t k) const {
  if (k == 0 || subset_.empty()) return {};
  NearestSearch search{&points_, &subset_, q, k, slack_, {}};
  search.heap.reserve(k + 1);
  RTCPointQuery query{};
  const Eigen::Vector3d relative = q - centre_;
  query.x = static_cast<float>(relative.x());
  query.y = static_cast<float>(relative.y());
  query.z = static_cast<float>(relative.z());
  query.radius = std::numeric_limits<float>::infinity();
  query.time = 0;
  RTCPointQueryContext context;
  rtcInitPointQueryContext(&context);
  rtcPointQuery(scene_, &query, &context, visit_candidate, &search);
  std::sort_heap(search.heap.begin(), search.heap.end());  // nearest first, ties by row
  std::vector<int> rows;
  rows.reserve(search.heap.size());
  for (const auto& [distance, row] : search.heap) rows.push_back(row);
  return rows;
}

}  // namespace skelarap::detail
