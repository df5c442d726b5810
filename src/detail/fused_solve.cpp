#include "detail/fused_solve.h"

#include "detail/cpu_features.h"
#include "detail/etree_split.h"

#include <skelarap/errors.h>

#include "detail/parallel.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <new>
#include <numeric>
#include <string>

namespace skelarap::detail {

void FusedCholeskySolve::set(int n, const int* start, const int* count, const int* rows_in, const double* values_in, const int* perm) {
  // The columns are read in place when they come as CHOLMOD's simplicial columns do
  // (the diagonal, then rows ascending): no copy of the whole factor (fresh pages are
  // slow on VMs). Anything else is checked and sorted into that form first.
  bool plain = true;
  for (int j = 0; j < n && plain; ++j) {
    const int c0 = start[j], m = count[j];
    plain = m >= 1 && rows_in[c0] == j && rows_in[c0 + m - 1] < n;
    for (int k = c0 + 1; plain && k < c0 + m; ++k) plain = rows_in[k] > rows_in[k - 1];
  }
  if (!plain) {
    std::vector<int> s_start(static_cast<size_t>(n) + 1, 0), s_count(n), s_rows;
    std::vector<double> s_values;
    std::vector<std::pair<int, double>> column;
    for (int j = 0; j < n; ++j) {
      column.clear();
      double diagonal = 0;
      bool have_diagonal = false;
      for (int k = start[j]; k < start[j] + count[j]; ++k) {
        if (rows_in[k] == j) {
          have_diagonal = true;
          diagonal = values_in[k];
        } else {
          if (rows_in[k] < j || rows_in[k] >= n) throw SolverError("fused solve: the factor is not lower triangular");
          column.emplace_back(rows_in[k], values_in[k]);
        }
      }
      if (!have_diagonal || static_cast<int>(column.size()) != count[j] - 1)
        throw SolverError("fused solve: column " + std::to_string(j) + " of the factor has no positive diagonal");
      std::sort(column.begin(), column.end());
      for (size_t k = 1; k < column.size(); ++k)
        if (column[k].first == column[k - 1].first) throw SolverError("fused solve: the factor has duplicate entries");
      s_rows.push_back(j), s_values.push_back(diagonal);
      for (const auto& [r, v] : column) s_rows.push_back(r), s_values.push_back(v);
      s_start[j + 1] = static_cast<int>(s_rows.size());
      s_count[j] = count[j];
    }
    set(n, s_start.data(), s_count.data(), s_rows.data(), s_values.data(), perm);
    return;
  }
  n_ = n;
  mapped_.clear();  // solve_mapped's map and constant were in the old permutation
  constant_.clear();
  inv_diag_.resize(n);
  long nonzeros = 0;
  for (int j = 0; j < n; ++j) {
    inv_diag_[j] = 1 / values_in[start[j]];
    if (!(inv_diag_[j] > 0) || !std::isfinite(inv_diag_[j]))
      throw SolverError("fused solve: column " + std::to_string(j) + " of the factor has no positive diagonal");
    nonzeros += count[j];
  }
  perm_.resize(n);
  if (perm) std::copy(perm, perm + n, perm_.begin());
  else std::iota(perm_.begin(), perm_.end(), 0);
  nonzeros_ = nonzeros;
  plan_split(start, count, rows_in);

  // Column j's off-diagonal rows and values: below(j), len(j).
  const auto below = [&](int j) { return rows_in + start[j] + 1; };
  const auto len = [&](int j) { return count[j] - 1; };
  // Supernodes: column j joins j - 1's run when j is j - 1's parent in the elimination
  // tree and pattern(j - 1) = {j} ∪ pattern(j) (a fundamental supernode), or, relaxed,
  // pattern(j - 1) \ {j} ⊂ pattern(j) and the run stays narrow and mostly nonzero (the
  // missing entries are stored as zeros). Runs never cross the part boundaries mid_ and
  // top_.
  first_.clear();
  long run_entries = 0;  // below-diagonal entries of L in the current run
  for (int j = 0; j < n; ++j) {
    bool joins = j > 0 && j != mid_ && j != top_ && len(j - 1) > 0 && below(j - 1)[0] == j;
    if (joins && !(len(j - 1) == len(j) + 1 && std::equal(below(j - 1) + 1, below(j - 1) + len(j - 1), below(j)))) {
      const long w = j - first_.back() + 1, m = len(j);
      const long stored = w * (w - 1) / 2 + w * m;
      joins = w <= relaxed_max_width &&
              static_cast<double>(stored - run_entries - m) <= relaxed_zero_fraction * static_cast<double>(stored) &&
              std::includes(below(j), below(j) + m, below(j - 1) + 1, below(j - 1) + len(j - 1));
    }
    if (!joins) first_.push_back(j), run_entries = 0;
    run_entries += len(j);
  }
  first_.push_back(n);
  const int ns = supernodes();
  row_ptr_.resize(static_cast<size_t>(ns) + 1);
  value_ptr_.resize(static_cast<size_t>(ns) + 1);
  row_ptr_[0] = 0, value_ptr_[0] = 0;
  sep_.resize(ns);
  max_width_ = 0;
  for (int s = 0; s < ns; ++s) {
    const int w = first_[s + 1] - first_[s], m = len(first_[s + 1] - 1);  // the rows below the run: the last column's
    row_ptr_[s + 1] = row_ptr_[s] + m;
    value_ptr_[s + 1] = value_ptr_[s] + static_cast<long>(w) * (w - 1) / 2 + static_cast<long>(m) * w;
    max_width_ = std::max(max_width_, w);
    if (first_[s] == mid_) sn_mid_ = s;
    if (first_[s] == top_) sn_top_ = s;
  }
  if (top_ == n) sn_top_ = ns;
  // Every entry of rows_ and values_ is written below: resize, no clearing pass.
  rows_.resize(row_ptr_[ns]);
  values_.resize(value_ptr_[ns]);
  // Each supernode writes its own ranges of rows_, values_ and sep_: the copy runs in
  // parallel (at 70,802 vertices it was 8 ms of the set-up on one thread, most of it
  // the first writes to 17 MB of fresh pages).
  IsolatedContext isolated;
  tbb::parallel_for(tbb::blocked_range<int>(0, ns, 512), [&](const tbb::blocked_range<int>& range) {
    for (int s = range.begin(); s < range.end(); ++s) {
      const int c0 = first_[s], w = first_[s + 1] - c0, m = row_ptr_[s + 1] - row_ptr_[s];
      const int* r = below(first_[s + 1] - 1);
      std::copy(r, r + m, rows_.begin() + row_ptr_[s]);
      sep_[s] = row_ptr_[s] + static_cast<int>(std::lower_bound(r, r + m, top_) - r);
      double* triangle = values_.data() + value_ptr_[s];
      if (w == 1) {
        std::copy(values_in + start[c0] + 1, values_in + start[c0] + 1 + m, triangle);
        continue;
      }
      double* block = triangle + static_cast<long>(w) * (w - 1) / 2;
      long entries = 0;
      for (int k = 0; k < w; ++k) entries += len(c0 + k);
      if (entries != value_ptr_[s + 1] - value_ptr_[s]) {
        // A relaxed run: columns whose patterns are subsets of the run's, the missing
        // entries stored as zeros.
        std::fill(triangle, values_.data() + value_ptr_[s + 1], 0.0);
        const int* run_rows = rows_.data() + row_ptr_[s];
        for (int k = 0; k < w; ++k) {
          const int* r_k = below(c0 + k);
          const double* v = values_in + start[c0 + k] + 1;
          double* column = triangle + static_cast<long>(k) * (w - 1) - static_cast<long>(k) * (k - 1) / 2;
          int t = 0;
          for (int e = 0; e < len(c0 + k); ++e) {
            if (r_k[e] < c0 + w) {
              column[r_k[e] - (c0 + k + 1)] = v[e];
            } else {
              while (run_rows[t] < r_k[e]) ++t;
              block[static_cast<long>(t) * w + k] = v[e];
            }
          }
        }
        continue;
      }
      for (int k = 0; k < w; ++k) {
        const int inside = w - 1 - k;  // column c0 + k: rows inside the run, then the m rows below
        const double* v = values_in + start[c0 + k] + 1;
        triangle = std::copy(v, v + inside, triangle);
        for (int t = 0; t < m; ++t) block[static_cast<long>(t) * w + k] = v[inside + t];
      }
    }
  }, isolated.context);
  z_.assign(n, Row{});
  for (auto& b : buffer_) b.assign(mid_ > 0 ? n - top_ : 0, Row{});
  for (auto& b : scratch_) b.assign(max_width_, Row{});
}

void FusedCholeskySolve::plan_split(const int* start, const int* count, const int* rows) {
  const int n = n_;
  mid_ = 0;
  top_ = 0;  // serial: all columns are "separator", solved by forward_top
  part_entries_ = {0, 0, nonzeros()};
  if (nonzeros() < min_parallel_nonzeros || n < 4) return;
  // Elimination tree: the parent of j is the first off-diagonal row of column j. Work:
  // entries of L per column, a proxy for the flops of both passes.
  std::vector<int> parent(n, -1);
  std::vector<double> work(n);
  for (int j = 0; j < n; ++j) {
    if (count[j] > 1) parent[j] = rows[start[j] + 1];
    work[j] = count[j];
  }
  split_elimination_tree(n, parent.data(), work.data(), mid_, top_);  // no split: both 0, serial
  part_entries_ = {0, 0, 0};
  for (int j = 0; j < n; ++j) part_entries_[j < mid_ ? 0 : j < top_ ? 1 : 2] += count[j];
}

namespace {
// What the kernels read of the factor (see the members in fused_solve.h).
struct FactorView {
  int n, top;
  const int *first, *row_ptr, *sep, *rows;
  const long* value_ptr;
  const double *values, *inv_diag;
  // Permuted row k of the solve reads row row_map[k] of B (leading dimension ldb), plus
  // constant[k] (4 doubles per row, may be null), and writes row row_map[k] of X.
  const int* row_map;
  long ldb, ldx;
  const double* constant;
  double* packed;  // null, or 4 doubles per row of X: each solved row also stored there,
  const double* packed_origin;  // as ((x, y, z) − origin) · scale, 0 (origin: 4 doubles, pad 0)
  double packed_scale;
};

namespace base {
typedef double v4d __attribute__((vector_size(32), may_alias));
#define FNMADD(a, b, c) ((c) - (a) * (b))
#include "detail/fused_solve_kernels.inc"
#undef FNMADD
}  // namespace base

#ifdef SKELARAP_X86_KERNELS
SKELARAP_TARGET_BEGIN("avx2,fma")
namespace avx2 {
typedef double v4d __attribute__((vector_size(32), may_alias));
static inline v4d fnmadd(double a, v4d b, v4d c) { return (v4d)_mm256_fnmadd_pd(_mm256_set1_pd(a), (__m256d)b, (__m256d)c); }
#define FNMADD(a, b, c) fnmadd((a), (b), (c))
#include "detail/fused_solve_kernels.inc"
#undef FNMADD
}  // namespace avx2
SKELARAP_TARGET_END
#endif

}  // namespace

void FusedCholeskySolve::solve(const Eigen::MatrixX3d& Bm, Eigen::MatrixX3d& Xm) {
  if (Bm.rows() != n_) throw SolverError("fused solve: right-hand side of the wrong size");
  if (Xm.rows() != n_) Xm.resize(n_, 3);
  run(Bm.data(), n_, perm_.data(), nullptr, Xm.data(), n_, nullptr);
}

void FusedCholeskySolve::map_rows(const int* rows) {
  mapped_.resize(n_);
  max_mapped_row_ = -1;
  for (int k = 0; k < n_; ++k) {
    mapped_[k] = rows[perm_[k]];
    max_mapped_row_ = std::max(max_mapped_row_, mapped_[k]);
  }
}

void FusedCholeskySolve::set_constant(const Eigen::MatrixX3d& C) {
  if (C.rows() != n_) throw SolverError("fused solve: constant of the wrong size");
  constant_.resize(n_);
  for (int k = 0; k < n_; ++k) {
    const int r = perm_[k];
    constant_[k] = Row{{C(r, 0), C(r, 1), C(r, 2), 0}};
  }
}

void FusedCholeskySolve::set_packed_frame(const double origin[3], double scale) {
  packed_origin_ = Row{{origin[0], origin[1], origin[2], 0}};
  packed_scale_ = scale;
}

void FusedCholeskySolve::solve_mapped(const Eigen::MatrixX3d& Bm, Eigen::MatrixX3d& Xm, double* packed, bool add_constant) {
  if (static_cast<int>(mapped_.size()) != n_) throw SolverError("fused solve: solve_mapped before map_rows");
  if (Bm.rows() <= max_mapped_row_ || Xm.rows() <= max_mapped_row_ || Xm.cols() != 3)
    throw SolverError("fused solve: mapped rows outside the right-hand side or the solution");
  const bool constant = add_constant && constant_.size() == static_cast<size_t>(n_);
  run(Bm.data(), Bm.rows(), mapped_.data(), constant ? constant_.data()->v : nullptr,
      Xm.data(), Xm.rows(), packed);
}

void FusedCholeskySolve::run(const double* B, long ldb, const int* rows, const double* constant, double* X, long ldx,
                             double* packed) {
  const FactorView f{n_, top_, first_.data(), row_ptr_.data(), sep_.data(), rows_.data(), value_ptr_.data(),
                     values_.data(), inv_diag_.data(), rows, ldb, ldx, constant, packed,
                     packed_origin_.v, packed_scale_};
  const int ns = supernodes(), a = sn_mid_, t = sn_top_;
  auto run = [&](auto* z, auto* buffer0, auto* buffer1, auto* scratch0, auto* scratch1, auto forward_part, auto forward_top,
                 auto backward) {
    if (mid_ > 0) {
      IsolatedContext forward_isolated, backward_isolated;
      tbb::parallel_invoke([&] { forward_part(f, B, 0, a, z, buffer0); }, [&] { forward_part(f, B, a, t, z, buffer1); },
                           forward_isolated.context);
      forward_top(f, B, t, ns, z, buffer0, buffer1);
      backward(f, X, t, ns, z, scratch0);
      tbb::parallel_invoke([&] { backward(f, X, 0, a, z, scratch0); }, [&] { backward(f, X, a, t, z, scratch1); },
                           backward_isolated.context);
    } else {
      forward_top(f, B, 0, ns, z, nullptr, nullptr);  // top_ = 0: the whole factor
      backward(f, X, 0, ns, z, scratch0);
    }
  };
#ifdef SKELARAP_X86_KERNELS
  if (cpu_has_avx2_fma()) {
    using V = avx2::v4d;
    run(reinterpret_cast<V*>(z_.data()), reinterpret_cast<V*>(buffer_[0].data()), reinterpret_cast<V*>(buffer_[1].data()),
        reinterpret_cast<V*>(scratch_[0].data()), reinterpret_cast<V*>(scratch_[1].data()), avx2::forward_part, avx2::forward_top, avx2::backward);
    return;
  }
#endif
  using V = base::v4d;
  run(reinterpret_cast<V*>(z_.data()), reinterpret_cast<V*>(buffer_[0].data()), reinterpret_cast<V*>(buffer_[1].data()),
      reinterpret_cast<V*>(scratch_[0].data()), reinterpret_cast<V*>(scratch_[1].data()), base::forward_part, base::forward_top, base::backward);
}

}  // namespace skelarap::detail
