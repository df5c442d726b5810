#pragma once
// Sparse Cholesky factorization of a symmetric positive definite matrix, factored
// once and solved many times with three right-hand-side columns at once.
// Backend: CHOLMOD simplicial LL' with a METIS ordering when built with CHOLMOD
// (fastest on this kind of system for 3 columns, see the README), else Eigen's
// SimplicialLDLT with AMD. solve() allocates nothing after its first call.

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <memory>
#include <string>

namespace skelarap::detail {

class SparseCholesky {
 public:
  SparseCholesky();
  ~SparseCholesky();
  SparseCholesky(const SparseCholesky&) = delete;
  SparseCholesky& operator=(const SparseCholesky&) = delete;

  /// Analyzes and factors A (n x n, symmetric; only the lower triangle is read by
  /// CHOLMOD). Throws SolverError when A is not positive definite.
  void factor(const Eigen::SparseMatrix<double>& A);
  /// X = A⁻¹ B for B n x 3. X may not alias B.
  void solve(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X);
  /// Name of the backend, for reports.
  static std::string backend();
  /// Nonzeros of the factor (after factor()).
  long factor_nonzeros() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace skelarap::detail
