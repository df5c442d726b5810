#include "detail/fused_solve.h"

#include <skelarap/errors.h>

#include <tbb/parallel_invoke.h>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

namespace skelarap::detail {

void FusedCholeskySolve::set(int n, const int* start, const int* count, const int* rows, const double* values, const int* perm) {
  n_ = n;
  ptr_.assign(static_cast<size_t>(n) + 1, 0);
  inv_diag_.assign(n, 0);
  perm_.resize(n);
  if (perm) std::copy(perm, perm + n, perm_.begin());
  else std::iota(perm_.begin(), perm_.end(), 0);
  for (int j = 0; j < n; ++j) ptr_[j + 1] = ptr_[j] + count[j] - 1;
  rows_.resize(ptr_[n]);
  values_.resize(ptr_[n]);
  std::vector<std::pair<int, double>> column;
  for (int j = 0; j < n; ++j) {
    column.clear();
    bool have_diagonal = false;
    for (int k = start[j]; k < start[j] + count[j]; ++k) {
      if (rows[k] == j) {
        have_diagonal = true;
        inv_diag_[j] = 1 / values[k];
      } else {
        if (rows[k] < j || rows[k] >= n) throw SolverError("fused solve: the factor is not lower triangular");
        column.emplace_back(rows[k], values[k]);
      }
    }
    if (!have_diagonal || !(inv_diag_[j] > 0) || !std::isfinite(inv_diag_[j]) || static_cast<int>(column.size()) != count[j] - 1)
      throw SolverError("fused solve: column " + std::to_string(j) + " of the factor has no positive diagonal");
    std::sort(column.begin(), column.end());
    for (size_t k = 0; k < column.size(); ++k) {
      rows_[ptr_[j] + k] = column[k].first;
      values_[ptr_[j] + k] = column[k].second;
    }
  }
  plan_split();
  sep_.resize(n);
  for (int j = 0; j < n; ++j)
    sep_[j] = static_cast<int>(std::lower_bound(rows_.begin() + ptr_[j], rows_.begin() + ptr_[j + 1], top_) - rows_.begin());
  z_.assign(n, Row{});
  for (auto& b : buffer_) b.assign(mid_ > 0 ? n - top_ : 0, Row{});
}

void FusedCholeskySolve::plan_split() {
  const int n = n_;
  mid_ = 0;
  top_ = 0;  // serial: all columns are "separator", solved by forward_top
  if (nonzeros() < min_parallel_nonzeros || n < 4) return;
  // Elimination tree: the parent of j is the first off-diagonal row of column j.
  // lo[j] = smallest column of j's subtree; postordered iff every subtree is the
  // range [lo[j], j] (size j - lo[j] + 1).
  std::vector<int> parent(n, -1), lo(n), size(n, 1);
  std::iota(lo.begin(), lo.end(), 0);
  for (int j = 0; j < n; ++j)
    if (ptr_[j + 1] > ptr_[j]) {
      const int p = rows_[ptr_[j]];
      parent[j] = p;
      lo[p] = std::min(lo[p], lo[j]);
      size[p] += size[j];
    }
  for (int j = 0; j < n; ++j)
    if (j - lo[j] + 1 != size[j]) return;  // not postordered: no contiguous subtrees
  // Work prefix: entries of L per column, a proxy for the flops of both passes.
  std::vector<long> work(static_cast<size_t>(n) + 1, 0);
  for (int j = 0; j < n; ++j) work[j + 1] = work[j] + (ptr_[j + 1] - ptr_[j]) + 1;
  // Branch node: go down the chain of single children from the root. Several roots
  // (a forest) branch at a virtual root above them: no serial separator.
  int branch_end = n;  // the children of the branch node are the subtrees covering [0, branch_end)
  if (parent[n - 1] == -1 && lo[n - 1] == 0) {
    int b = n - 1;
    // b has a single child iff that child (b - 1) spans all of b's descendants.
    while (b > 0 && lo[b - 1] == lo[b]) --b;
    if (lo[b] == b) return;  // down to a leaf: a path, nothing independent
    branch_end = b;      // columns [b, n) are the chain (the top separator)
  }
  // Children of the branch, from the last: c = branch_end - 1, its subtree [lo[c], c],
  // then the next one ends at lo[c] - 1. Choose the child boundary that best balances
  // the two parts.
  std::vector<int> boundaries;  // child starts, descending
  for (int c = branch_end - 1; c >= 0; c = lo[c] - 1) boundaries.push_back(lo[c]);
  if (boundaries.size() < 2) return;
  const long total = work[n];
  long best = -1;
  int best_mid = 0;
  for (int m : boundaries) {
    if (m == 0) continue;
    const long left = work[m], right = work[branch_end] - work[m];
    const long smaller = std::min(left, right);
    if (smaller > best) best = smaller, best_mid = m;
  }
  // Worth it only if each part has a fair share (and the serial separator is small).
  if (best_mid == 0 || 5 * best < total) return;
  mid_ = best_mid;
  top_ = branch_end;
}

namespace {
// What the kernels read of the factor.
struct FactorView {
  int n, top;
  const int *ptr, *sep, *rows, *perm;
  const double *values, *inv_diag;
};

namespace base {
typedef double v4d __attribute__((vector_size(32), may_alias));
#define FNMADD(a, b, c) ((c) - (a) * (b))
#include "detail/fused_solve_kernels.inc"
#undef FNMADD
}  // namespace base

#if defined(__x86_64__) && defined(__GNUC__)
#define SKELARAP_FUSED_AVX2 1
#pragma GCC push_options
#pragma GCC target("avx2,fma")
namespace avx2 {
typedef double v4d __attribute__((vector_size(32), may_alias));
static inline v4d fnmadd(double a, v4d b, v4d c) { return (v4d)_mm256_fnmadd_pd(_mm256_set1_pd(a), (__m256d)b, (__m256d)c); }
#define FNMADD(a, b, c) fnmadd((a), (b), (c))
#include "detail/fused_solve_kernels.inc"
#undef FNMADD
}  // namespace avx2
#pragma GCC pop_options
#endif

bool use_avx2() {
#ifdef SKELARAP_FUSED_AVX2
  static const bool yes = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return yes;
#else
  return false;
#endif
}
}  // namespace

void FusedCholeskySolve::solve(const Eigen::MatrixX3d& Bm, Eigen::MatrixX3d& Xm) {
  if (Bm.rows() != n_) throw SolverError("fused solve: right-hand side of the wrong size");
  if (Xm.rows() != n_) Xm.resize(n_, 3);
  const double* B = Bm.data();
  double* X = Xm.data();
  const FactorView f{n_, top_, ptr_.data(), sep_.data(), rows_.data(), perm_.data(), values_.data(), inv_diag_.data()};
  auto run = [&](auto* z, auto* buffer0, auto* buffer1, auto forward_part, auto forward_top, auto backward) {
    if (mid_ > 0) {
      tbb::parallel_invoke([&] { forward_part(f, B, 0, mid_, z, buffer0); }, [&] { forward_part(f, B, mid_, top_, z, buffer1); });
      forward_top(f, B, z, buffer0, buffer1);
      backward(f, X, top_, n_, z);
      tbb::parallel_invoke([&] { backward(f, X, 0, mid_, z); }, [&] { backward(f, X, mid_, top_, z); });
    } else {
      forward_top(f, B, z, nullptr, nullptr);  // top_ = 0: the whole factor
      backward(f, X, 0, n_, z);
    }
  };
#ifdef SKELARAP_FUSED_AVX2
  if (use_avx2()) {
    using V = avx2::v4d;
    run(reinterpret_cast<V*>(z_.data()), reinterpret_cast<V*>(buffer_[0].data()), reinterpret_cast<V*>(buffer_[1].data()),
        avx2::forward_part, avx2::forward_top, avx2::backward);
    return;
  }
#endif
  using V = base::v4d;
  run(reinterpret_cast<V*>(z_.data()), reinterpret_cast<V*>(buffer_[0].data()), reinterpret_cast<V*>(buffer_[1].data()),
      base::forward_part, base::forward_top, base::backward);
}

}  // namespace skelarap::detail
