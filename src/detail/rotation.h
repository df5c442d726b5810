#pragma once
// Closest rotation to a 3x3 covariance (the ARAP local step).

#include <Eigen/Core>
#include <Eigen/LU>  // determinant
#include <Eigen/SVD>

namespace skelarap::detail {

/// The rotation R maximizing tr(R S) for S = Σ w e eᵀ' (rest edges times deformed
/// edges transposed): S = U Σ Vᵀ, R = V Uᵀ, with the column of U of the smallest
/// singular value negated when det(V Uᵀ) < 0, so that R is never a reflection.
inline Eigen::Matrix3d closest_rotation(const Eigen::Matrix3d& S) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(S, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d U = svd.matrixU();
  const Eigen::Matrix3d& V = svd.matrixV();
  Eigen::Matrix3d R = V * U.transpose();
  if (R.determinant() < 0) {
    U.col(2) = -U.col(2);  // singular values are sorted: column 2 is the smallest
    R = V * U.transpose();
  }
  return R;
}

}  // namespace skelarap::detail
