#include "detail/sparse_cholesky.h"

#include "detail/etree_split.h"
#include "detail/fused_solve.h"
#include "detail/large_pages.h"

#include <skelarap/errors.h>

#include <algorithm>
#include <chrono>
#include <cstring>

#ifdef SKELARAP_HAVE_CHOLMOD
#include <cholmod.h>
#include <tbb/parallel_invoke.h>
#ifdef SKELARAP_HAVE_METIS
#include <metis.h>
#endif
#include <vector>
#else
#include <Eigen/SparseCholesky>
#endif

namespace skelarap::detail {

#ifdef SKELARAP_HAVE_CHOLMOD

#ifdef SKELARAP_HAVE_METIS
namespace {
// Fill-reducing ordering with a guaranteed two-way top split (n >= kSplitNodes):
// METIS's vertex separator of the whole graph, then METIS's nested dissection of each
// side; the order is side 0, side 1, separator. The elimination tree then branches
// right below the separator into the two sides, which is what the fused solve runs
// on two threads (see fused_solve.h). Left to METIS_NodeND alone, the top of the tree
// of skeleton-ARAP's graph (skeleton points joined to rings of surface vertices)
// came out serial. Below kSplitNodes: METIS_NodeND of the whole graph.
// Returns false (use CHOLMOD's own ordering) when METIS fails.
constexpr int kSplitNodes = 2000;

// METIS's options for both calls: one refinement pass per level instead of 10. On the
// capsules this takes ~15% off the ordering for +0.3-0.5% factor nonzeros.
void metis_options(idx_t* options) {
  METIS_SetDefaultOptions(options);
  options[METIS_OPTION_NITER] = 1;
}

bool nodend(std::vector<idx_t>& xadj, std::vector<idx_t>& adjncy, std::vector<idx_t>& perm) {
  idx_t nv = static_cast<idx_t>(xadj.size()) - 1;
  perm.resize(nv);
  if (nv == 0) return true;
  if (nv == 1) return perm[0] = 0, true;
  std::vector<idx_t> iperm(nv);
  idx_t options[METIS_NOPTIONS];
  metis_options(options);
  return METIS_NodeND(&nv, xadj.data(), adjncy.data(), nullptr, options, perm.data(), iperm.data()) == METIS_OK;
}

bool split_ordering(int n, const int* start, const int* rows, std::vector<int>& order) {
  // Adjacency of the whole symmetric pattern from the lower triangle, no diagonal.
  std::vector<idx_t> xadj(static_cast<size_t>(n) + 1, 0);
  for (int j = 0; j < n; ++j)
    for (int k = start[j]; k < start[j + 1]; ++k)
      if (rows[k] > j) ++xadj[j + 1], ++xadj[rows[k] + 1];
  for (int j = 0; j < n; ++j) xadj[j + 1] += xadj[j];
  std::vector<idx_t> adjncy(xadj[n]);
  {
    std::vector<idx_t> fill(xadj.begin(), xadj.end() - 1);
    for (int j = 0; j < n; ++j)
      for (int k = start[j]; k < start[j + 1]; ++k)
        if (rows[k] > j) adjncy[fill[j]++] = rows[k], adjncy[fill[rows[k]]++] = j;
  }
  order.resize(n);
  std::vector<idx_t> perm;
  if (n < kSplitNodes) {
    if (!nodend(xadj, adjncy, perm)) return false;
    std::copy(perm.begin(), perm.end(), order.begin());
    return true;
  }
  std::vector<idx_t> part(n);
  idx_t nv = n, separator = 0;
  idx_t options[METIS_NOPTIONS];
  metis_options(options);
  if (METIS_ComputeVertexSeparator(&nv, xadj.data(), adjncy.data(), nullptr, options, &separator, part.data()) != METIS_OK)
    return false;
  std::vector<int> local(n);
  int count[3] = {0, 0, 0};
  for (int v = 0; v < n; ++v) local[v] = count[part[v]]++;
  if (count[0] == 0 || count[1] == 0) {
    if (!nodend(xadj, adjncy, perm)) return false;
    std::copy(perm.begin(), perm.end(), order.begin());
    return true;
  }
  int at = 0;
  for (int side = 0; side < 2; ++side) {
    std::vector<idx_t> sx(1, 0), sa;
    std::vector<int> global;
    global.reserve(count[side]);
    for (int v = 0; v < n; ++v) {
      if (part[v] != side) continue;
      global.push_back(v);
      for (idx_t k = xadj[v]; k < xadj[v + 1]; ++k)
        if (part[adjncy[k]] == side) sa.push_back(local[adjncy[k]]);
      sx.push_back(static_cast<idx_t>(sa.size()));
    }
    if (!nodend(sx, sa, perm)) return false;
    for (idx_t p : perm) order[at++] = global[p];
  }
  for (int v = 0; v < n; ++v)
    if (part[v] == 2) order[at++] = v;
  return true;
}
}  // namespace
#endif

struct SparseCholesky::Impl {
  cholmod_common common{};
  cholmod_common common2{};  // the second thread's workspace in factorize()
  bool have_common2 = false;
  int factor_parts = 1;  // threads of the last factorize()
  cholmod_factor* factor = nullptr;
  // Workspaces of cholmod_solve2, kept across solves so that solving allocates nothing.
  cholmod_dense* X = nullptr;
  cholmod_dense* Y = nullptr;
  cholmod_dense* E = nullptr;
  long n = 0;
  FusedCholeskySolve fused;  // solve(): our copy of L, see fused_solve.h

  Impl() {
    use_huge_pages_in_cholmod();  // the factor's ~25 MB at 70k vertices: page faults, see large_pages.h
    cholmod_start(&common);
    common.supernodal = CHOLMOD_SIMPLICIAL;
    common.final_ll = 1;
    common.nmethods = 1;
    common.method[0].ordering = CHOLMOD_METIS;
    common.postorder = 1;
    common.print = 0;
    common.error_handler = nullptr;
  }
  ~Impl() {
    release();
    cholmod_finish(&common);
    if (have_common2) cholmod_finish(&common2);
  }
  // cholmod_factorize(A, factor) for our case (simplicial LL', A lower, L->Perm from
  // the analysis) with rows [0, mid) and [mid, top) on two threads (see split_elimination_tree):
  // the steps of cholmod_factorize_p, with its one cholmod_rowfac(S, 0, n) call split
  // into three. Each row is computed as in the serial call, so L is bit-identical.
  // False: not positive definite (factor->minor is set).
  bool factorize(cholmod_sparse* A, long min_parallel_nonzeros);
  void release() {
    if (factor) cholmod_free_factor(&factor, &common);
    if (X) cholmod_free_dense(&X, &common);
    if (Y) cholmod_free_dense(&Y, &common);
    if (E) cholmod_free_dense(&E, &common);
  }
};

bool SparseCholesky::Impl::factorize(cholmod_sparse* A, long min_parallel_nonzeros) {
  cholmod_common& c = common;
  cholmod_factor* L = factor;
  const int n = static_cast<int>(L->n);
  const int* colcount = static_cast<const int*>(L->ColCount);
  factor_parts = 1;
  long nonzeros = 0;
  for (int j = 0; j < n; ++j) nonzeros += colcount[j];
  const auto serial = [&] { return cholmod_factorize(A, L, &c) && c.status != CHOLMOD_NOT_POSDEF; };
  if (nonzeros < min_parallel_nonzeros || L->is_super || L->xtype != CHOLMOD_PATTERN) return serial();
  // S = triu(A(p, p)), as cholmod_factorize_p builds it for a lower A.
  cholmod_sparse* S = cholmod_ptranspose(A, 2, static_cast<int*>(L->Perm), nullptr, 0, &c);
  if (!S) throw SolverError("sparse Cholesky: out of memory (CHOLMOD status " + std::to_string(c.status) + ")");
  // Row k of the up-looking factorization reads and writes only the columns of its
  // descendants in the elimination tree: the two subtrees under the top separator are
  // independent (split_elimination_tree), balanced on the squared column counts (flops).
  std::vector<int> parent(n);
  std::vector<double> work(n);
  for (int j = 0; j < n; ++j) work[j] = static_cast<double>(colcount[j]) * colcount[j];
  int mid = 0, top = 0;
  if (!cholmod_etree(S, parent.data(), &c) || !split_elimination_tree(n, parent.data(), work.data(), mid, top)) {
    cholmod_free_sparse(&S, &c);
    return serial();
  }
  double beta[2] = {0, 0};
  bool ok = true;
  // The numeric (identity) factor cholmod_rowfac would make from the symbolic one,
  // made here once before the threads share it.
  const int grow2 = c.grow2;
  L->is_ll = c.final_ll ? 1 : 0;
  if (c.final_pack) c.grow2 = 0;
  ok = cholmod_change_factor(CHOLMOD_REAL, L->is_ll, 0, 0, 1, L, &c);
  c.grow2 = grow2;
  if (!ok) {
    cholmod_free_sparse(&S, &c);
    throw SolverError("sparse Cholesky: out of memory (CHOLMOD status " + std::to_string(c.status) + ")");
  }
  // The threads write disjoint columns in place; a column that had to grow would make
  // CHOLMOD move L's arrays under the other thread. The analysis's counts are exact,
  // so this cannot happen; check it rather than trust it.
  const int* Lp = static_cast<const int*>(L->p);
  const int* Lnext = static_cast<const int*>(L->next);
  for (int j = 0; j < n; ++j)
    if (Lp[Lnext[j]] - Lp[j] < colcount[j]) ok = false;
  if (!ok) {
    cholmod_free_sparse(&S, &c);
    throw SolverError("sparse Cholesky: CHOLMOD's factor has less room than its column counts");
  }
  if (!have_common2) {
    cholmod_start(&common2);
    common2.print = 0;
    common2.error_handler = nullptr;
    have_common2 = true;
  }
  // The second thread gets its own copy of the factor's header (same arrays): each
  // call writes L->minor when a pivot fails.
  cholmod_factor L2 = *L;
  factor_parts = 2;
  bool ok0 = true, ok1 = true;
  tbb::parallel_invoke([&] { ok0 = cholmod_rowfac(S, nullptr, beta, 0, mid, L, &c); },
                       [&] { ok1 = cholmod_rowfac(S, nullptr, beta, mid, top, &L2, &common2); });
  L->minor = std::min(L->minor, L2.minor);
  if (ok0 && ok1 && L->minor == L->n) ok = cholmod_rowfac(S, nullptr, beta, top, n, L, &c);
  else ok = false;
  cholmod_free_sparse(&S, &c);
  if (!ok || L->minor < L->n) return false;
  // cholmod_factorize_p's final conversion.
  if (!c.final_asis && !cholmod_change_factor(L->xtype, L->is_ll, 0, c.final_pack, c.final_monotonic, L, &c))
    throw SolverError("sparse Cholesky: out of memory (CHOLMOD status " + std::to_string(c.status) + ")");
  return true;
}

SparseCholesky::SparseCholesky() : impl_(std::make_unique<Impl>()) {}
SparseCholesky::~SparseCholesky() = default;

std::string SparseCholesky::backend() { return "cholmod-simplicial-metis"; }

void SparseCholesky::factor(const Eigen::SparseMatrix<double>& A_in) {
  if (A_in.isCompressed()) {
    factor_lower(static_cast<int>(A_in.rows()), A_in.outerIndexPtr(), A_in.innerIndexPtr(), A_in.valuePtr());
  } else {
    Eigen::SparseMatrix<double> A = A_in;
    A.makeCompressed();
    factor_lower(static_cast<int>(A.rows()), A.outerIndexPtr(), A.innerIndexPtr(), A.valuePtr());
  }
}

std::vector<int> SparseCholesky::fill_reducing_order(int n, const int* start, const int* rows) {
  std::vector<int> order;
#ifdef SKELARAP_HAVE_METIS
  if (!split_ordering(n, start, rows, order)) order.clear();
#else
  (void)n, (void)start, (void)rows;
#endif
  return order;
}

void SparseCholesky::factor_lower(int n, const int* start, const int* rows, const double* values, const int* given) {
  impl_->release();
  cholmod_sparse view{};
  view.nrow = view.ncol = static_cast<size_t>(n);
  view.nzmax = static_cast<size_t>(start[n]);
  view.p = const_cast<int*>(start);
  view.i = const_cast<int*>(rows);
  view.x = const_cast<double*>(values);
  view.stype = -1;  // symmetric, lower triangle used
  view.itype = CHOLMOD_INT;
  view.xtype = CHOLMOD_REAL;
  view.dtype = CHOLMOD_DOUBLE;
  view.sorted = 1;
  view.packed = 1;
  cholmod_common& c = impl_->common;
  using Clock = std::chrono::steady_clock;
  const auto since = [](Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); };
  timings_ = {};
  auto t0 = Clock::now();
  std::vector<int> order;
  if (!given) order = fill_reducing_order(n, start, rows);
  timings_.ordering = since(t0);
  t0 = Clock::now();
  c.nmethods = 1;
  if (given || !order.empty()) {
    c.method[0].ordering = CHOLMOD_GIVEN;
    impl_->factor = cholmod_analyze_p(&view, const_cast<int*>(given ? given : order.data()), nullptr, 0, &c);
  } else {
    c.method[0].ordering = CHOLMOD_METIS;
    impl_->factor = cholmod_analyze(&view, &c);
  }
  if (!impl_->factor) throw SolverError("sparse Cholesky: symbolic analysis failed (CHOLMOD status " + std::to_string(c.status) + ")");
  timings_.analyze = since(t0);
  t0 = Clock::now();
  if (!impl_->factorize(&view, min_parallel_factor_nonzeros))
    throw SolverError("sparse Cholesky: the system matrix is not positive definite (column " +
                      std::to_string(impl_->factor->minor) + "); is every part of the mesh constrained?");
  timings_.factorize = since(t0);
  t0 = Clock::now();
  impl_->n = n;
  // final_ll = 1 makes the simplicial factor LL' (not LDL'); check rather than trust.
  const cholmod_factor* L = impl_->factor;
  if (L->is_super || !L->is_ll || L->itype != CHOLMOD_INT || L->xtype != CHOLMOD_REAL)
    throw SolverError("sparse Cholesky: expected a simplicial LL' factor from CHOLMOD");
  impl_->fused.set(static_cast<int>(L->n), static_cast<const int*>(L->p), static_cast<const int*>(L->nz),
                   static_cast<const int*>(L->i), static_cast<const double*>(L->x), static_cast<const int*>(L->Perm));
  timings_.copy = since(t0);
}

void SparseCholesky::solve(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X) { impl_->fused.solve(B, X); }
void SparseCholesky::map_rows(const std::vector<int>& rows) {
  if (static_cast<long>(rows.size()) != impl_->n) throw SolverError("sparse Cholesky: row map of the wrong size");
  impl_->fused.map_rows(rows.data());
}
void SparseCholesky::set_constant(const Eigen::MatrixX3d& C) { impl_->fused.set_constant(C); }
void SparseCholesky::solve_mapped(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X) { impl_->fused.solve_mapped(B, X); }

int SparseCholesky::parallel_parts() const { return impl_->fused.parts(); }
int SparseCholesky::factor_parts() const { return impl_->factor_parts; }

void SparseCholesky::solve_reference(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X) {
  cholmod_dense b{};
  b.nrow = static_cast<size_t>(impl_->n);
  b.ncol = 3;
  b.nzmax = b.nrow * 3;
  b.d = b.nrow;
  b.x = const_cast<double*>(B.data());
  b.xtype = CHOLMOD_REAL;
  b.dtype = CHOLMOD_DOUBLE;
  if (!cholmod_solve2(CHOLMOD_A, impl_->factor, &b, nullptr, &impl_->X, nullptr, &impl_->Y, &impl_->E, &impl_->common))
    throw SolverError("sparse Cholesky: solve failed");
  if (X.rows() != impl_->n) X.resize(impl_->n, 3);
  std::memcpy(X.data(), impl_->X->x, sizeof(double) * impl_->n * 3);
}

long SparseCholesky::factor_nonzeros() const {
  if (!impl_->factor) return 0;
  const cholmod_factor* L = impl_->factor;
  if (L->is_super) return static_cast<long>(L->xsize);
  long nnz = 0;
  const int* colcount = static_cast<const int*>(L->nz);
  for (size_t j = 0; j < L->n; ++j) nnz += colcount[j];
  return nnz;
}

#else

struct SparseCholesky::Impl {
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt;
  std::vector<int> rows;          // solve_mapped's row map
  Eigen::MatrixX3d constant, b, x;
};

SparseCholesky::SparseCholesky() : impl_(std::make_unique<Impl>()) {}
SparseCholesky::~SparseCholesky() = default;

std::string SparseCholesky::backend() { return "eigen-simplicial-ldlt-amd"; }

std::vector<int> SparseCholesky::fill_reducing_order(int, const int*, const int*) { return {}; }

void SparseCholesky::factor_lower(int n, const int* start, const int* rows, const double* values, const int*) {
  const Eigen::Map<const Eigen::SparseMatrix<double>> lower(n, n, start[n], start, rows, values);
  Eigen::SparseMatrix<double> A = lower.selfadjointView<Eigen::Lower>();
  factor(A);
}

void SparseCholesky::factor(const Eigen::SparseMatrix<double>& A) {
  impl_->rows.clear();  // as with CHOLMOD: a new factor drops solve_mapped's map
  impl_->constant.resize(0, 3);
  impl_->ldlt.compute(A);
  if (impl_->ldlt.info() != Eigen::Success || (impl_->ldlt.vectorD().array() <= 0).any())
    throw SolverError("sparse Cholesky: the system matrix is not positive definite; is every part of the mesh constrained?");
}

void SparseCholesky::solve(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X) { X = impl_->ldlt.solve(B); }
void SparseCholesky::map_rows(const std::vector<int>& rows) { impl_->rows = rows; }
void SparseCholesky::set_constant(const Eigen::MatrixX3d& C) { impl_->constant = C; }
void SparseCholesky::solve_mapped(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X) {
  const int n = static_cast<int>(impl_->rows.size());
  if (n == 0 || n != impl_->ldlt.rows()) throw SolverError("sparse Cholesky: solve_mapped before map_rows");
  impl_->b.resize(n, 3);
  for (int i = 0; i < n; ++i) impl_->b.row(i) = B.row(impl_->rows[i]);
  if (impl_->constant.rows() == n) impl_->b += impl_->constant;
  impl_->x = impl_->ldlt.solve(impl_->b);
  for (int i = 0; i < n; ++i) X.row(impl_->rows[i]) = impl_->x.row(i);
}
void SparseCholesky::solve_reference(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X) { solve(B, X); }
int SparseCholesky::parallel_parts() const { return 1; }
int SparseCholesky::factor_parts() const { return 1; }

long SparseCholesky::factor_nonzeros() const { return impl_->ldlt.matrixL().nestedExpression().nonZeros(); }

#endif

}  // namespace skelarap::detail
