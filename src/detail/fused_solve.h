#pragma once
// X = A⁻¹ B for 3 right-hand-side columns from a sparse Cholesky factor P A Pᵀ = L Lᵀ:
// one forward and one backward substitution over the 3 columns at once (interleaved,
// so each entry of L is loaded once per pass, not once per column), with the
// permutation applied while gathering B and scattering X.
//
// Why hand-written: cholmod_solve2 with 3 columns permutes into a workspace, goes
// through the simplicial L column by column on one thread. Here L is regrouped into
// supernodes (runs of columns j, j+1, ... whose patterns below the run are the same,
// found from the simplicial pattern; relaxed: nearly the same, padded with zeros): a
// row below a run is then read and written once per run instead of once per column
// (the solution rows are the traffic that misses the caches at 70k vertices), and only
// one row index is stored per row per run.
//
// Parallel split (when L has at least `min_parallel_nonzeros` entries): the
// elimination tree of a nested-dissection (METIS) ordering has the top separator as
// a chain of columns at its root and below it independent subtrees. A postordered
// tree stores every subtree as a contiguous range of columns, so the columns split
// into [0, mid) | [mid, top) | [top, n): two parts whose forward solves touch
// disjoint rows except for the separator rows [top, n), which each part accumulates
// into its own buffer; the separator is then solved serially. The backward solve
// runs the other way: separator first, then both parts. Without a usable split
// (no branching, unbalanced, not postordered) the solve is serial.

#include <Eigen/Core>

#include "detail/large_pages.h"

#include <array>
#include <cstddef>
#include <vector>

namespace skelarap::detail {

class FusedCholeskySolve {
 public:
  /// L is n x n lower triangular in compressed columns: column j has count[j]
  /// entries from start[j] in rows/values (any order; the diagonal must be present
  /// and positive). perm[k] is the row of A that is row k of P A Pᵀ (nullptr: identity).
  void set(int n, const int* start, const int* count, const int* rows, const double* values, const int* perm);
  /// X = A⁻¹ B (B n x 3; X is resized if needed, may not alias B).
  void solve(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X);
  /// For solve_mapped, after set(): unknown i (row i of A) is row rows[i] of the
  /// larger matrices B and X that solve_mapped reads and writes. A new set() drops it.
  void map_rows(const int* rows);
  /// For solve_mapped: a constant C (n x 3, in A's row order) added to the gathered
  /// right-hand side. Kept until the next call or set().
  void set_constant(const Eigen::MatrixX3d& C);
  /// For solve_mapped's `packed` rows: they are stored as ((x, y, z) − origin) · scale
  /// (the volume constraint's frame, mesh.h's VolumeFrame). Kept until the next call;
  /// origin 0, scale 1 until the first.
  void set_packed_frame(const double origin[3], double scale);
  /// X(rows, :) = A⁻¹ (B(rows, :) + C) with rows and C as set above: the gather from B
  /// and the scatter into X happen inside the substitutions (no reduced copies); the
  /// other rows of X are not touched. X may not alias B. With `packed` (4 doubles per
  /// row of X, 32-byte aligned), each solved row r is also stored there, in the packed
  /// frame, as (x', y', z', 0) at packed + 4r: the volume constraint's face pass reads
  /// positions in that layout, and writing them here saves a pass over X that, right
  /// after the two threads' scatter, cost as much as the face pass itself. add_constant
  /// = false solves without C (the volume constraint's direction A⁻¹ ∇vol).
  void solve_mapped(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X, double* packed = nullptr, bool add_constant = true);
  /// 2 when solve() splits the work over two threads, else 1.
  int parts() const { return mid_ > 0 ? 2 : 1; }
  /// Entries of L in the two parts that run side by side and in the top (the
  /// separator, solved alone after them), after set(); a serial solve is all top.
  std::array<long, 3> part_entries() const { return part_entries_; }
  int size() const { return n_; }
  long nonzeros() const { return nonzeros_; }
  /// Entries stored: the factor's and the relaxed runs' zeros.
  long stored_entries() const { return static_cast<long>(values_.size()) + n_; }
  /// Supernodes (runs of columns solved together), after set().
  int supernodes() const { return static_cast<int>(first_.size()) - 1; }
  /// Below this many entries of L the solve stays serial (forking costs more). Takes
  /// effect at the next set(). Inside the deformer's iteration (the local step just ran
  /// on both threads) the split paid from about 1,100 vertices (~15k entries), in some
  /// phases of the VM and not in others: on the 1,794-vertex protocol capsule (28,610
  /// entries, serial under the former 30,000) the solve took 25 µs instead of 42, or the
  /// same (docs/performance.md); at ~1,000 vertices and below it was no faster.
  long min_parallel_nonzeros = 15000;
  /// Relaxed supernodes: a column joins its parent's run (the next column) when its
  /// pattern is a subset of the run's, the run is at most `relaxed_max_width` columns
  /// wide and at most this fraction of the run's stored entries are zeros (0: fundamental
  /// supernodes only). Fewer, wider runs: fewer scattered updates of solution rows for a
  /// few percent more entries (70,802-vertex capsule: 29,308 → 18,496 runs, +2.6% entries,
  /// the solve 3-6% faster; 4,034 and 16,226: 5-9%). Takes effect at the next set().
  double relaxed_zero_fraction = 0.2;
  int relaxed_max_width = 16;

 private:
  int n_ = 0;
  long nonzeros_ = 0;
  std::array<long, 3> part_entries_{};
  // Supernode s: columns [first_[s], first_[s + 1]) (width w), the rows below them
  // rows_[row_ptr_[s] .. row_ptr_[s + 1]) (sorted; those >= top_ from sep_[s]), and
  // values from value_ptr_[s]: the strictly lower triangle inside the run (column by
  // column) then the block below it, row by row (w values per row).
  std::vector<int> first_, row_ptr_, sep_, perm_;
  std::vector<int, LargePageAllocator<int>> rows_;
  std::vector<long> value_ptr_;
  std::vector<double, LargePageAllocator<double>> values_;
  std::vector<double> inv_diag_;
  int mid_ = 0, top_ = 0;             // columns; mid_ = 0: serial
  int sn_mid_ = 0, sn_top_ = 0;       // the same as supernode indices
  int max_width_ = 0;
  // One row of the permuted solution: 3 columns and a pad, one 32-byte vector.
  struct alignas(32) Row {
    double v[4] = {0, 0, 0, 0};
  };
  std::vector<Row> z_;          // n rows
  std::vector<Row> buffer_[2];  // n - top rows: each part's separator updates
  std::vector<Row> scratch_[2];  // max width rows: each part's backward accumulators

  // Sets mid_, top_ from the elimination tree of the columns (as set() reads them).
  void plan_split(const int* start, const int* count, const int* rows);
  // solve_mapped's permuted row map and constant (see map_rows, set_constant).
  std::vector<int> mapped_;
  int max_mapped_row_ = -1;
  std::vector<Row> constant_;
  Row packed_origin_;  // set_packed_frame's
  double packed_scale_ = 1;
  void run(const double* B, long ldb, const int* rows, const double* constant, double* X, long ldx, double* packed);
};

}  // namespace skelarap::detail
