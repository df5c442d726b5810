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

/// The batched closest_rotations' instruction sets: Scalar (closest_rotation per
/// matrix), Avx2 (4 lanes, AVX2 + FMA), Avx512 (8 lanes, AVX-512F).
enum class RotationKernel { Scalar, Avx2, Avx512 };
const char* to_string(RotationKernel k);
/// Whether this CPU (and this build) can run kernel k.
bool rotation_kernel_supported(RotationKernel k);
/// The kernel closest_rotations uses: the widest supported one; the environment
/// variable SKELARAP_ROTATION_KERNEL=scalar|avx2|avx512 narrows the choice.
RotationKernel rotation_kernel();

/// R[i] = closest_rotation(S[i]) for i < count, several covariances at a time in SIMD
/// lanes (Horn's method lane by lane, same accuracy; lanes that need the scalar
/// path's special cases or SVD fallback are redone with closest_rotation). R may be S.
void closest_rotations(const Eigen::Matrix3d* S, Eigen::Matrix3d* R, int count);
/// The same with a given kernel (must be supported; Scalar always is).
void closest_rotations(const Eigen::Matrix3d* S, Eigen::Matrix3d* R, int count, RotationKernel kernel);

/// Counters of closest_rotation's paths, for tests and benchmarks.
struct RotationStats {
  long calls = 0;
  long fallbacks = 0;
  long root_iterations = 0;  // Halley steps on the characteristic polynomial
};
/// closest_rotation with its path recorded into `stats` (same result).
Eigen::Matrix3d closest_rotation(const Eigen::Matrix3d& S, RotationStats& stats);

}  // namespace skelarap::detail
