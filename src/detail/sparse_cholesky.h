#pragma once
// Sparse Cholesky factorization of a symmetric positive definite matrix, factored
// once and solved many times with three right-hand-side columns at once.
// Backend: CHOLMOD simplicial LL' with a METIS ordering when built with CHOLMOD
// (fastest on this kind of system for 3 columns, see docs/performance.md), else Eigen's
// SimplicialLDLT with AMD. solve() allocates nothing after its first call.
// With METIS at hand the ordering is ours (sparse_cholesky.cpp): METIS's top vertex
// separator, then METIS nested dissection of each side, so that the elimination tree
// always has the two-way split the fused solve runs on two threads. When
// factor_lower() orders the matrix itself, the ordering and the factorization overlap
// on two threads (side 0 is factored while side 1 is ordered; each side's separator
// rows on its own thread), which takes about a quarter off a first set-up at 70k
// vertices; the order, hence the factor's pattern, is the same as
// fill_reducing_order's.
//
// With CHOLMOD, solve() does not call cholmod_solve2: factor() copies CHOLMOD's
// simplicial L (of P A Pᵀ = L Lᵀ) into plain CSC arrays, and solve() runs one fused
// forward + backward substitution over the 3 columns interleaved, the permutation
// applied in the same pass, on 2 threads along the elimination tree (see
// sparse_cholesky.cpp). cholmod_solve2 is kept as solve_reference().

#include <skelarap/errors.h>

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <array>
#include <memory>
#include <string>
#include <vector>

namespace skelarap::detail {

/// The factorization met a pivot that is not positive: the matrix is singular or
/// indefinite, in exact arithmetic or to round-off (the caller knows which, and says).
class NotPositiveDefinite : public SolverError {
 public:
  using SolverError::SolverError;
};

class SparseCholesky {
 public:
  SparseCholesky();
  ~SparseCholesky();
  SparseCholesky(const SparseCholesky&) = delete;
  SparseCholesky& operator=(const SparseCholesky&) = delete;

  /// Analyzes and factors A (n x n, symmetric; only the lower triangle is read by
  /// CHOLMOD). Throws NotPositiveDefinite when A is not positive definite.
  void factor(const Eigen::SparseMatrix<double>& A);
  /// The same from raw compressed columns of the lower triangle (column j: rows
  /// rows[start[j] .. start[j + 1]), sorted, the diagonal included); nothing is copied.
  /// `order` (optional, n entries): the fill-reducing order to use, e.g. an order of a
  /// larger graph restricted to this matrix's rows (fill_reducing_order); without it
  /// the order is computed here, overlapped with the factorization (see above).
  void factor_lower(int n, const int* start, const int* rows, const double* values, const int* order = nullptr);
  /// The order of the last factorization (row k of P A Pᵀ is row order[k] of A), to
  /// pass to later factor_lower calls with the same pattern or, restricted, a subset
  /// of it. Empty when the backend orders on its own.
  std::vector<int> factor_order() const;
  /// The order factor_lower computes for a matrix with this pattern (lower triangle
  /// as above), e.g. once for a mesh's whole graph so that later constraint sets,
  /// whose free rows are a subset, skip the ordering (the most expensive part of a
  /// factorization at 70k vertices). Empty when the backend orders on its own.
  static std::vector<int> fill_reducing_order(int n, const int* start, const int* rows);
  /// X = A⁻¹ B for B n x 3. X may not alias B.
  void solve(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X);
  /// For solve_mapped, after factor(): unknown i is row rows[i] of the larger B and X.
  void map_rows(const std::vector<int>& rows);
  /// For solve_mapped: C (n x 3) is added to the gathered right-hand side.
  void set_constant(const Eigen::MatrixX3d& C);
  /// For solve_mapped's `packed` rows: stored as ((x, y, z) − origin) · scale. Kept
  /// across factorizations; origin 0, scale 1 until set.
  void set_packed_frame(const double origin[3], double scale);
  /// X(rows, :) = A⁻¹ (B(rows, :) + C), the gather and scatter done inside the solve;
  /// other rows of X are untouched. Allocates nothing. X may not alias B. With
  /// `packed`, each solved row r is also stored, in the packed frame, as (x', y', z', 0)
  /// at packed + 4r (32-byte aligned; FusedCholeskySolve::solve_mapped says why).
  /// add_constant = false leaves C out.
  void solve_mapped(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X, double* packed = nullptr, bool add_constant = true);
  /// The backend's own solve (cholmod_solve2, or Eigen's), for tests and benchmarks.
  void solve_reference(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X);
  /// Independent parts solve() runs in parallel (1: serial), after factor().
  int parallel_parts() const;
  /// Entries of L in the two parts solve() runs side by side and in the top (the
  /// separator, solved after them), after factor(); a serial solve has all in the top.
  std::array<long, 3> part_entries() const;
  /// Threads the last numeric factorization ran on (1 or 2), after factor().
  int factor_parts() const;
  /// Name of the backend, for reports.
  static std::string backend();
  /// Nonzeros of the factor (after factor()).
  long factor_nonzeros() const;
  /// Wall-clock seconds of the last factor()'s parts, for benchmarks. When the ordering
  /// and the factorization overlap, `ordering` ends when the order is complete and
  /// `factorize` is the rest (analyze is 0).
  struct Timings {
    double ordering = 0, analyze = 0, factorize = 0, copy = 0;
    bool overlapped = false;  // ordered and factored at once (no order given, large enough)
  };
  const Timings& last_timings() const { return timings_; }
  /// Below this many factor entries the numeric factorization runs on one thread
  /// (with CHOLMOD); above, the two subtrees below the top separator are factored on
  /// two threads (the same factor, bit for bit). Takes effect at the next factor().
  long min_parallel_factor_nonzeros = 200000;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  Timings timings_;
};

}  // namespace skelarap::detail
