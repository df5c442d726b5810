#pragma once
/// \file skeleton_fan.h
/// Geometry of one cross-section fan: a skeleton point s and the surface vertices
/// j_0 .. j_{m-1} joined to it, in cyclic angular order.

#include <Eigen/Core>

#include <vector>

namespace skelarap::detail {

/// Vertices hit by successive rays, reduced to a fan: keeps the first occurrence of
/// every vertex in ray order (which removes consecutive, wrap-around and any other
/// repeats).
std::vector<int> distinct_fan(const std::vector<int>& ray_vertices);

/// Indices into `fan` of the vertices kept when every vertex at the angle about the unit
/// `axis` of the one kept before it (cyclically, within 1e-9 rad) is dropped. Such a pair
/// is two corners stacked along the axis: a ray whose hit lies midway between two rings
/// has both at the same distance, and the face it hit names one or the other, so the
/// more rays, the more such pairs (64 rays on the 1,794-vertex capsule: a zero turn in
/// the middle fan, which the star test refused). A vertex on the axis is kept (the star
/// test refuses it).
std::vector<int> unstacked_fan(const Eigen::Vector3d& center, const Eigen::Vector3d& axis,
                               const std::vector<Eigen::Vector3d>& fan);

/// True when the fan, projected on the plane through `center` perpendicular to the
/// unit `axis`, turns strictly counter-clockwise about `axis`: every step between
/// consecutive vertices (cyclically) turns by an angle in (0, π) and the steps add up
/// to exactly one turn. A vertex on the axis fails.
bool fan_is_star_shaped(const Eigen::Vector3d& center, const Eigen::Vector3d& axis,
                        const std::vector<Eigen::Vector3d>& fan);

/// Raw cotangent weights W_i = ½(cot α_i + cot β_i) of the spokes (center, fan[i]):
/// α_i is the angle at fan[i-1] in triangle (center, fan[i-1], fan[i]), β_i the angle
/// at fan[i+1] in triangle (center, fan[i], fan[i+1]), indices cyclic. A regular
/// n-gon around its center gives tan(π/n) for every spoke.
std::vector<double> fan_cotangent_weights(const Eigen::Vector3d& center,
                                          const std::vector<Eigen::Vector3d>& fan);

}  // namespace skelarap::detail
