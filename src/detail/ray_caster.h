#pragma once
/// \file ray_caster.h
/// Spatial queries backed by Embree BVHs: first-hit rays against a triangle mesh
/// (RayCaster) and the k nearest of a fixed set of points (NearestPoints).

#include <skelarap/mesh.h>

#include <Eigen/Core>

#include <cstddef>
#include <array>
#include <vector>

// Opaque Embree handles, so that users of this header need not include rtcore.h.
struct RTCDeviceTy;
struct RTCSceneTy;

namespace skelarap::detail {

/// The first intersection of a ray with the surface.
struct RayHit {
  bool hit = false;
  int face = -1;                                  ///< hit triangle (row of F)
  double distance = 0;                            ///< along the (unit) ray direction
  Eigen::Vector3d point = Eigen::Vector3d::Zero(); ///< origin + distance * direction
};

/// An Embree scene over one mesh. Building it is the expensive part; queries are
/// const and thread safe (Embree allows concurrent rtcIntersect1 on a committed scene).
/// Embree works in single precision, so the scene and the rays are given to it relative
/// to the vertices' median and scaled to unit size by a power of two: hits are accurate
/// to ~1e-7 of the mesh size wherever the mesh is and whatever its size (in absolute
/// coordinates a capsule 1e7 from the origin lost a quarter of its skeleton edges to
/// float rounding, at 2e7 all of them).
class RayCaster {
 public:
  /// Builds the scene (high build quality: on a 70k-vertex capsule it builds as fast
  /// as medium; robust mode, so that rays through shared edges and vertices cannot
  /// slip between triangles). Throws Error when Embree fails.
  explicit RayCaster(const Mesh& mesh);
  ~RayCaster();
  RayCaster(const RayCaster&) = delete;
  RayCaster& operator=(const RayCaster&) = delete;

  /// First hit at distance > `near` along the ray origin + s * direction (direction unit).
  RayHit first_hit(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                   double near = 0) const;

  /// Number of surface crossings along the whole ray (for inside/outside parity tests).
  int crossings(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction) const;
  /// The faces of those crossings, in order along the ray (`faces` is overwritten).
  void crossed_faces(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, std::vector<int>& faces) const;
  /// The three skew directions of contains()' vote.
  static const std::array<Eigen::Vector3d, 3>& probe_directions();

  /// Whether p is inside the (closed) surface: ray parity along three skew
  /// directions, majority vote (a ray through an edge or tangent to the surface can
  /// miscount; two such rays at once are unlikely).
  bool contains(const Eigen::Vector3d& p) const;

  /// Whether p lies on the surface, within 1e-6 of the mesh's size (the parity of
  /// contains() is a toss-up there: a joint placed on a vertex read as inside).
  bool touches(const Eigen::Vector3d& p) const;

 private:
  template <class OnCrossing>
  void for_each_crossing(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, OnCrossing&& on_crossing) const;
  RTCDeviceTy* device_ = nullptr;
  RTCSceneTy* scene_ = nullptr;
  Eigen::Vector3d centre_ = Eigen::Vector3d::Zero();  ///< subtracted from what Embree gets,
  double scale_ = 1;                                  ///< then scaled by this (a power of two)
  double step_ = 0;     ///< distance skipped past a hit when counting crossings (scene units)
  int face_count_ = 0;
};

/// The k nearest of a fixed set of points to a query point, through an Embree BVH over
/// the points (a point query that shrinks its radius as it finds closer ones). The
/// result is exactly the brute-force one: distances are computed in double, and the
/// BVH (in float, relative to the points' centre) culls only with a radius widened
/// past float round-off. Queries are const and thread safe.
class NearestPoints {
 public:
  /// The candidates are the rows `subset` of `points`. Throws Error when Embree fails.
  NearestPoints(const Eigen::MatrixX3d& points, std::vector<int> subset);
  ~NearestPoints();
  NearestPoints(const NearestPoints&) = delete;
  NearestPoints& operator=(const NearestPoints&) = delete;

  /// The (up to) k candidates nearest to q, nearest first, ties by row index.
  std::vector<int> nearest(const Eigen::Vector3d& q, std::size_t k) const;

 private:
  const Eigen::MatrixX3d& points_;
  std::vector<int> subset_;
  RTCDeviceTy* device_ = nullptr;
  RTCSceneTy* scene_ = nullptr;
  Eigen::Vector3d centre_ = Eigen::Vector3d::Zero();
  double slack_ = 0;  ///< added to the culling radius: covers the float boxes' round-off
};

}  // namespace skelarap::detail
