#pragma once
// Closest rotation to a 3x3 covariance (the ARAP local step).
//
// Both functions return the proper rotation R (det R = +1, never a reflection)
// maximizing tr(R S) for S = Σ w e e'ᵀ, the rest edges e times the deformed edges e'
// transposed, i.e. the R that best maps the rest edges onto the deformed ones.

#include <Eigen/Core>

namespace skelarap::detail {

/// Fast version: Horn's closed-form quaternion solution (Horn 1987, "Closed-form
/// solution of absolute orientation using unit quaternions", JOSA A 4(4)). The
/// largest eigenvalue of Horn's symmetric traceless 4x4 matrix N(S) is found by
/// Halley's method (a Newton-type iteration) on its characteristic polynomial, whose
/// coefficients are closed forms in S, and its eigenvector (the rotation's unit
/// quaternion) by two steps of inverse iteration done with the adjugate of N − λI.
/// No SVD, no reflection case. S = 0 (or denormal) gives the identity; near-degenerate
/// S, whose optimal rotation is (nearly) not unique, falls back to
/// closest_rotation_svd. Scale invariant.
Eigen::Matrix3d closest_rotation(const Eigen::Matrix3d& S);

/// Reference version: S = U Σ Vᵀ by Eigen's JacobiSVD, R = V Uᵀ, with the column of
/// U of the smallest singular value negated when det(V Uᵀ) < 0.
Eigen::Matrix3d closest_rotation_svd(const Eigen::Matrix3d& S);

/// Counters of closest_rotation's paths, for tests and benchmarks.
struct RotationStats {
  long calls = 0;
  long fallbacks = 0;
  long root_iterations = 0;  // Halley steps on the characteristic polynomial
};
/// closest_rotation with its path recorded into `stats` (same result).
Eigen::Matrix3d closest_rotation(const Eigen::Matrix3d& S, RotationStats& stats);

}  // namespace skelarap::detail
