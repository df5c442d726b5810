#include "detail/sparse_cholesky.h"

#include "detail/abort_trap.h"
#include "detail/etree_split.h"
#include "detail/fused_solve.h"
#include "detail/large_pages.h"
#include "detail/parallel.h"

#include <skelarap/errors.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <mutex>

#include <pthread.h>

#ifdef SKELARAP_HAVE_CHOLMOD
#include <cholmod.h>

#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>
#include <tbb/task_group.h>

#include <Eigen/Cholesky>
#ifdef SKELARAP_HAVE_METIS
#include <metis.h>
#endif
#include <vector>
#else
#include <Eigen/SparseCholesky>
#endif

namespace skelarap::detail {

#ifdef SKELARAP_HAVE_CHOLMOD

namespace {
// METIS keeps its random number generator in global state without a lock: two
// orderings at once (deformers set up on two threads) race on it, and each gets an
// order, a factor size and a result (to 1e-13) that depend on the other's timing. A
// probe setting up a 20k-vertex capsule on two threads at once got another factor size
// in every one of 16 set-ups. Every METIS call, ours and CHOLMOD's, holds this lock.
std::mutex& metis_mutex() {
  static std::mutex m;
  return m;
}
// A fork while another thread held the lock left it held in the child, whose next set-up
// waited for ever (5 of 8 forks during set-ups on other threads). The fork now waits for
// the METIS call under way (the abort trap's lock is only taken under this one).
[[maybe_unused]] const bool fork_handlers = [] {
  pthread_atfork([] { metis_mutex().lock(); }, [] { metis_mutex().unlock(); }, [] { metis_mutex().unlock(); });
  return true;
}();
}  // namespace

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
// From this many nodes the ordering and the factorization overlap (order_and_factorize).
// Below, the fresh memory of the two side factors costs more than the overlap saves: a
// deformer's first set-up on the 4,034-vertex capsule (2,880 free nodes) took 13.5 ms
// overlapped against 8.5-15 ms in sequence; 16,226 (11,616): 72 against 80-82 ms.
constexpr int kOverlapNodes = 10000;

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
  const std::lock_guard<std::mutex> lock(metis_mutex());
  return METIS_NodeND(&nv, xadj.data(), adjncy.data(), nullptr, options, perm.data(), iperm.data()) == METIS_OK;
}

// The symmetric adjacency (no diagonal) of a lower-triangle pattern, as METIS reads it.
struct Adjacency {
  std::vector<idx_t> xadj, adjncy;
};

Adjacency adjacency_of_lower(int n, const int* start, const int* rows) {
  Adjacency g;
  g.xadj.assign(static_cast<size_t>(n) + 1, 0);
  for (int j = 0; j < n; ++j)
    for (int k = start[j]; k < start[j + 1]; ++k)
      if (rows[k] > j) ++g.xadj[j + 1], ++g.xadj[rows[k] + 1];
  for (int j = 0; j < n; ++j) g.xadj[j + 1] += g.xadj[j];
  g.adjncy.resize(g.xadj[n]);
  std::vector<idx_t> fill(g.xadj.begin(), g.xadj.end() - 1);
  for (int j = 0; j < n; ++j)
    for (int k = start[j]; k < start[j + 1]; ++k)
      if (rows[k] > j) g.adjncy[fill[j]++] = rows[k], g.adjncy[fill[rows[k]]++] = j;
  return g;
}

// The subgraph induced by the nodes with label[v] == which: its adjacency and, per
// node, its index in g.
struct Subgraph {
  Adjacency g;
  std::vector<int> global;
};
Subgraph induced_subgraph(const Adjacency& g, const std::vector<idx_t>& label, idx_t which) {
  const int n = static_cast<int>(label.size());
  Subgraph sub;
  std::vector<idx_t> local(n, -1);
  for (int v = 0; v < n; ++v)
    if (label[v] == which) local[v] = static_cast<idx_t>(sub.global.size()), sub.global.push_back(v);
  sub.g.xadj.assign(1, 0);
  for (int v : sub.global) {
    for (idx_t k = g.xadj[v]; k < g.xadj[v + 1]; ++k)
      if (label[g.adjncy[k]] == which) sub.g.adjncy.push_back(local[g.adjncy[k]]);
    sub.g.xadj.push_back(static_cast<idx_t>(sub.g.adjncy.size()));
  }
  return sub;
}

// component[v] = 1 for the nodes of the largest connected component, 0 for the others;
// false when the graph is connected (component untouched). `sizes`: every component's
// node count, the largest's first.
bool largest_component(const Adjacency& g, std::vector<idx_t>& component, std::vector<int>* sizes = nullptr) {
  const int n = static_cast<int>(g.xadj.size()) - 1;
  std::vector<int> label(n, -1), queue, size;
  queue.reserve(n);
  int best = -1, best_size = 0, count = 0;
  for (int root = 0; root < n; ++root) {
    if (label[root] >= 0) continue;
    queue.assign(1, root);
    label[root] = count;
    for (size_t q = 0; q < queue.size(); ++q)
      for (idx_t k = g.xadj[queue[q]]; k < g.xadj[queue[q] + 1]; ++k)
        if (label[g.adjncy[k]] < 0) label[g.adjncy[k]] = count, queue.push_back(g.adjncy[k]);
    if (static_cast<int>(queue.size()) > best_size) best_size = static_cast<int>(queue.size()), best = count;
    size.push_back(static_cast<int>(queue.size()));
    ++count;
  }
  if (count <= 1) return false;
  if (sizes) {  // the components' sizes, the largest's first
    std::swap(size[0], size[best]);
    *sizes = std::move(size);
  }
  component.resize(n);
  for (int v = 0; v < n; ++v) component[v] = label[v] == best ? 1 : 0;
  return true;
}

// METIS_ComputeVertexSeparator of h: part[v] = 0 or 1 (the sides), 2 (the separator);
// ufactor > 0 bounds the larger side at (1 + ufactor/1000)x the mean, 0 leaves
// METIS's default. False when METIS fails.
bool metis_vertex_separator(Adjacency& h, idx_t ufactor, std::vector<idx_t>& part, idx_t* node_weights = nullptr) {
  idx_t nv = static_cast<idx_t>(h.xadj.size()) - 1, separator = 0;
  part.assign(nv, 0);
  idx_t options[METIS_NOPTIONS];
  metis_options(options);
  if (ufactor > 0) options[METIS_OPTION_UFACTOR] = ufactor;
  const std::lock_guard<std::mutex> lock(metis_mutex());
  // METIS 5.1 aborts the process when an allocation fails in this call (no GKlib trap,
  // unlike METIS_NodeND): trapped, it fails like any METIS error (abort_trap.h).
  struct Call {
    idx_t *nv, *xadj, *adjncy, *weights, *options, *separator, *part;
  } call{&nv, h.xadj.data(), h.adjncy.data(), node_weights, options, &separator, part.data()};
  const auto separate = [](void* p) -> int {
    const Call& c = *static_cast<const Call*>(p);
    return METIS_ComputeVertexSeparator(c.nv, c.xadj, c.adjncy, c.weights, c.options, c.separator, c.part);
  };
  return run_trapping_abort(separate, &call, METIS_ERROR_MEMORY) == METIS_OK;
}

// The two sides' node counts of a separation, the nodes counted with their weights
// (none: 1 each).
std::array<double, 2> side_weights(const std::vector<idx_t>& part, const std::vector<idx_t>& weights) {
  std::array<double, 2> side{0, 0};
  for (size_t v = 0; v < part.size(); ++v)
    if (part[v] < 2) side[part[v]] += weights.empty() ? 1 : weights[v];
  return side;
}

// How much larger the larger side of a separation is than the mean of the two (0:
// equal; infinite when a side is empty).
double side_imbalance(const std::vector<idx_t>& part, const std::vector<idx_t>& weights) {
  const auto [side0, side1] = side_weights(part, weights);
  if (side0 == 0 || side1 == 0) return std::numeric_limits<double>::infinity();
  return 2.0 * std::max(side0, side1) / (side0 + side1) - 1;
}
long separator_size(const std::vector<idx_t>& part) { return std::count(part.begin(), part.end(), 2); }

// The two-part solve's critical path in factor entries, estimated: the larger side's
// (a nested-dissection factor of m mesh nodes has about 3 m log2 m entries: 2.5-2.9 on
// the capsules) and then the separator's k nodes, a dense block of k²/2. Infinite when
// a side is empty.
double split_cost(const std::vector<idx_t>& part, const std::vector<idx_t>& weights) {
  const auto [side0, side1] = side_weights(part, weights);
  if (side0 == 0 || side1 == 0) return std::numeric_limits<double>::infinity();
  const double larger = std::max(side0, side1), k = static_cast<double>(separator_size(part));
  return 3 * larger * std::log2(std::max(2.0, larger)) + 0.5 * k * k;
}

// METIS's top vertex separator: part[v] = 0 or 1 (the sides), 2 (the separator).
// False when METIS fails or leaves a side empty. A disconnected graph is separated in
// its largest component, the other components on side 0: METIS's separator of the
// whole graph can be far from balanced then (skeleton-ARAP on the 5k cactus, whose
// graph has a few skeleton points joined only to constrained vertices, got a top split
// of 10% : 90%, too uneven for the parallel solve).
// METIS lets a separator's larger side be up to 1.2x the mean. The parallel solve
// waits for its larger part, so a split more than 2% off is tried again with a bound
// of 1.03x, and the new one kept when its estimated critical path (split_cost) is
// shorter: the 70,802-vertex capsule's skeleton-ARAP graph got sides of
// 23,608 : 27,009 nodes, whose larger part of the solve had 10% more factor entries
// than ARAP's; the second try gave 25,408 : 25,208 (docs/performance.md). The
// separator is solved serially after both parts, but it is a few hundred nodes. Until
// session 41 the second try was kept only when its separator was at most twice the
// first's (a quarter larger until session 40): that refused the even split of two
// capsules of 70,802 and 40,834 vertices, whose first separator, 42 nodes, cut off a
// cap's tip (20% off) where the even one took 235 (parts 0.60 : 1 -> 0.83 : 1).
bool top_separator(Adjacency& g, std::vector<idx_t>& part) {
  const int n = static_cast<int>(g.xadj.size()) - 1;
  std::vector<idx_t> component;
  std::vector<int> sizes;
  const bool split_component = largest_component(g, component, &sizes);
  Subgraph sub;
  std::vector<idx_t> weights;
  if (split_component) {
    sub = induced_subgraph(g, component, 1);
    // Other components that weigh more than 1% of the nodes (more than the retry below
    // lets pass) are one isolated node weighing what they will cost: METIS then balances
    // the sides with them on one, the largest component split unevenly. Two capsules of
    // 16,226 and 6,082 vertices: parts 0.63 : 1 -> 0.88 : 1, ARAP 9% faster
    // (docs/performance.md). Lighter ones (a skeleton's few points joined only to
    // constrained vertices) are left out: the weight changed METIS's separators of those
    // graphs, for the worse as often. The cost: a nested-dissection factor of a mesh of m
    // nodes has about m log m entries, so a component of m nodes weighs m log m / log(s)
    // nodes of the largest component's sides of s nodes (four grids of 1,000 nodes
    // beside one of 10,800: parts 0.72 : 1 with the nodes counted as nodes, 0.84 : 1 so
    // weighed). Others that outweigh the largest component get it whole on side 1 and an
    // empty separator; all of them stay on side 0, so three equal components split
    // 1 : 2 (as before the weights).
    const double side_log = std::log2(std::max(2.0, 0.5 * sizes[0]));
    double weight = 0;
    for (size_t c = 1; c < sizes.size(); ++c) weight += sizes[c] * std::log2(std::max(2, sizes[c])) / side_log;
    if (weight > 0.01 * n) {
      const double most = std::numeric_limits<idx_t>::max() / 2 - static_cast<double>(n);  // METIS sums the weights
      weights.assign(sub.global.size(), 1);
      weights.push_back(static_cast<idx_t>(std::lround(std::min(weight, most))));
      sub.g.xadj.push_back(sub.g.xadj.back());
    }
  }
  Adjacency& h = split_component ? sub.g : g;
  if (static_cast<idx_t>(h.xadj.size()) - 1 < 3) return false;
  std::vector<idx_t> sub_part, tighter;
  idx_t* w = weights.empty() ? nullptr : weights.data();
  // The heavy node in the separator (not seen, but METIS may match it while coarsening)
  // joins the lighter side, so that the sides' weights count it.
  const auto separate = [&](idx_t ufactor, std::vector<idx_t>& p) {
    if (!metis_vertex_separator(h, ufactor, p, w)) return false;
    if (w && p.back() == 2) {
      p.back() = 0;
      const double with_0 = side_imbalance(p, weights);
      p.back() = 1;
      if (with_0 < side_imbalance(p, weights)) p.back() = 0;
    }
    return true;
  };
  if (!separate(0, sub_part)) return false;
  constexpr double kRetryImbalance = 0.02;
  constexpr idx_t kTighterUfactor = 30;
  const double imbalance = side_imbalance(sub_part, weights);
  if (imbalance > kRetryImbalance && separate(kTighterUfactor, tighter) &&
      split_cost(tighter, weights) < split_cost(sub_part, weights))
    sub_part = std::move(tighter);
  if (split_component) {
    // The other components go to side 0 (the heavy node's side, or the smaller one):
    // ordered first, their trees then come before the largest component's in the
    // elimination tree, which keeps the separator's subtree contiguous (postordered) for
    // the parallel solve's split. In side 1 they sat between the two sides' trees, and
    // the solve ran serial (skeleton-ARAP with joint points on the armadillo: 1.42-1.49x
    // ARAP's iteration).
    const bool swap_sides = weights.empty() ? std::count(sub_part.begin(), sub_part.end(), 0) > std::count(sub_part.begin(), sub_part.end(), 1)
                                            : sub_part.back() == 1;
    if (!weights.empty()) sub_part.pop_back();
    if (swap_sides)
      for (idx_t& p : sub_part)
        if (p < 2) p = 1 - p;
    part.assign(n, 0);
    for (size_t k = 0; k < sub.global.size(); ++k) part[sub.global[k]] = sub_part[k];
  } else {
    part = std::move(sub_part);
  }
  const auto on = [&](idx_t side) { return std::count(part.begin(), part.end(), side); };
  return on(0) > 0 && on(1) > 0;
}

// The nodes of one side of the top separator in METIS's nested-dissection order of
// that side's subgraph. False when METIS fails.
bool order_side(const Adjacency& g, const std::vector<idx_t>& part, int side, std::vector<int>& nodes) {
  Subgraph sub = induced_subgraph(g, part, side);
  std::vector<idx_t> perm;
  if (!nodend(sub.g.xadj, sub.g.adjncy, perm)) return false;
  nodes.resize(sub.global.size());
  for (size_t k = 0; k < perm.size(); ++k) nodes[k] = sub.global[perm[k]];
  return true;
}

bool split_ordering(int n, const int* start, const int* rows, std::vector<int>& order) {
  Adjacency g = adjacency_of_lower(n, start, rows);
  order.resize(n);
  std::vector<idx_t> perm, part;
  if (n < kSplitNodes || !top_separator(g, part)) {
    if (!nodend(g.xadj, g.adjncy, perm)) return false;
    std::copy(perm.begin(), perm.end(), order.begin());
    return true;
  }
  std::vector<int> side0, side1;
  if (!order_side(g, part, 0, side0) || !order_side(g, part, 1, side1)) return false;
  std::copy(side0.begin(), side0.end(), order.begin());
  std::copy(side1.begin(), side1.end(), order.begin() + side0.size());
  int at = static_cast<int>(side0.size() + side1.size());
  for (int v = 0; v < n; ++v)
    if (part[v] == 2) order[at++] = v;
  return true;
}
}  // namespace
#endif

namespace {
using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// Simplicial LL', postordered, quiet (errors are reported by status, not printed).
void start_common(cholmod_common& c) {
  cholmod_start(&c);
  c.supernodal = CHOLMOD_SIMPLICIAL;
  c.final_ll = 1;
  c.nmethods = 1;
  c.method[0].ordering = CHOLMOD_METIS;
  c.postorder = 1;
  c.print = 0;
  c.error_handler = nullptr;
}

// A lower-triangle CSC matrix (sorted columns, diagonal included) as CHOLMOD reads it, not copied.
cholmod_sparse lower_view(int n, const int* start, const int* rows, const double* values) {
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
  return view;
}

[[noreturn]] void throw_not_positive_definite(const std::string& where) {
  throw NotPositiveDefinite("sparse Cholesky: the system matrix is not positive definite (" + where + ")");
}
[[noreturn]] void throw_out_of_memory(const cholmod_common& c) {
  throw SolverError("sparse Cholesky: out of memory (CHOLMOD status " + std::to_string(c.status) + ")");
}

// cholmod_factorize(A, L) for our case (simplicial LL', A lower, L->Perm from the
// analysis) with rows [0, mid) and [mid, top) on two threads (see split_elimination_tree):
// the steps of cholmod_factorize_p, with its one cholmod_rowfac(S, 0, n) call split
// into three. Each row is computed as in the serial call, so L is bit-identical.
// `second` is the second thread's workspace (started here on first use). False: not
// positive definite (L->minor is set). `parts`: the threads it ran on.
bool factorize_numeric(cholmod_sparse* A, cholmod_factor* L, cholmod_common& c, cholmod_common& second,
                       bool& second_started, long min_parallel_nonzeros, int& factor_parts) {
  const int n = static_cast<int>(L->n);
  const int* colcount = static_cast<const int*>(L->ColCount);
  factor_parts = 1;
  long nonzeros = 0;
  for (int j = 0; j < n; ++j) nonzeros += colcount[j];
  const auto serial = [&] { return cholmod_factorize(A, L, &c) && c.status != CHOLMOD_NOT_POSDEF; };
  if (nonzeros < min_parallel_nonzeros || L->is_super || L->xtype != CHOLMOD_PATTERN) return serial();
  // S = triu(A(p, p)), as cholmod_factorize_p builds it for a lower A.
  cholmod_sparse* S = cholmod_ptranspose(A, 2, static_cast<int*>(L->Perm), nullptr, 0, &c);
  if (!S) throw_out_of_memory(c);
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
    throw_out_of_memory(c);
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
  if (!second_started) {
    start_common(second);
    second_started = true;
  }
  // The second thread gets its own copy of the factor's header (same arrays): each
  // call writes L->minor when a pivot fails.
  cholmod_factor L2 = *L;
  factor_parts = 2;
  bool ok0 = true, ok1 = true;
  IsolatedContext isolated;
  tbb::parallel_invoke([&] { ok0 = cholmod_rowfac(S, nullptr, beta, 0, mid, L, &c); },
                       [&] { ok1 = cholmod_rowfac(S, nullptr, beta, mid, top, &L2, &second); }, isolated.context);
  L->minor = std::min(L->minor, L2.minor);
  if (ok0 && ok1 && L->minor == L->n) ok = cholmod_rowfac(S, nullptr, beta, top, n, L, &c);
  else ok = false;
  cholmod_free_sparse(&S, &c);
  if (!ok || L->minor < L->n) return false;
  // cholmod_factorize_p's final conversion.
  if (!c.final_asis && !cholmod_change_factor(L->xtype, L->is_ll, 0, c.final_pack, c.final_monotonic, L, &c))
    throw_out_of_memory(c);
  return true;
}
}  // namespace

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
    start_common(common);
  }
  ~Impl() {
    release();
    cholmod_finish(&common);
    if (have_common2) cholmod_finish(&common2);
  }
  // factorize_numeric on `factor` with this object's workspaces.
  bool factorize(cholmod_sparse* A, long min_parallel_nonzeros) {
    return factorize_numeric(A, factor, common, common2, have_common2, min_parallel_nonzeros, factor_parts);
  }
#ifdef SKELARAP_HAVE_METIS
  // Our ordering and the factorization in one, overlapped (see order_and_factorize
  // below): fills the own_* factor and returns Done, or returns UseOrder with `order`
  // set (a valid order; factor with it), or NotSplit (no two-way split: order the usual way).
  enum class Ordered { Done, UseOrder, NotSplit };
  Ordered order_and_factorize(int n, const int* start, const int* rows, const double* values, std::vector<int>& order,
                              Timings& timings, long min_parallel_nonzeros);
#endif
  // The factor order_and_factorize assembles (P A Pᵀ = L Lᵀ in compressed columns,
  // diagonal first; perm as CHOLMOD's L->Perm), used when `factor` is null. Kept
  // across factorizations so that a new one reuses the memory.
  template <class T>
  using LargeVector = std::vector<T, LargePageAllocator<T>>;  // fresh 25 MB at 70k: see large_pages.h
  std::vector<int> own_start, own_perm;
  LargeVector<int> own_rows;
  LargeVector<double> own_values;
  void release_own() {
    std::vector<int>().swap(own_start), std::vector<int>().swap(own_perm);
    LargeVector<int>().swap(own_rows), LargeVector<double>().swap(own_values);
  }
  void release() {
    if (factor) cholmod_free_factor(&factor, &common);
    if (X) cholmod_free_dense(&X, &common);
    if (Y) cholmod_free_dense(&Y, &common);
    if (E) cholmod_free_dense(&E, &common);
  }
};


#ifdef SKELARAP_HAVE_METIS
namespace {
// One side of the top separator factored on its own: the principal submatrix of A on
// the side's nodes and the separator's (positive definite whenever A is), numbered
// side first, in the side's nested-dissection order, then separator. A side's nodes
// meet the rest of the graph only through the separator, so the factor's columns of
// side nodes are those of A's factor, separator rows included; its separator block is
// chol(A_ss − U), U this side's Schur update of the separator.
struct SideFactor {
  cholmod_common common{}, second{};
  bool second_started = false;
  cholmod_factor* L = nullptr;
  int side_nodes = 0;  // local columns [0, side_nodes): side nodes; the rest: separator
  SideFactor() { start_common(common); }
  ~SideFactor() {
    if (L) cholmod_free_factor(&L, &common);
    cholmod_finish(&common);
    if (second_started) cholmod_finish(&second);
  }
  SideFactor(const SideFactor&) = delete;
  SideFactor& operator=(const SideFactor&) = delete;

  // False: not positive definite (L->minor is the local column). On two threads
  // (factorize_numeric) from min_parallel_nonzeros factor entries.
  bool factor(int n, const int* start, const int* rows, const double* values, const std::vector<int>& nodes,
              const std::vector<int>& separator, long min_parallel_nonzeros) {
    const int m = static_cast<int>(nodes.size()), ms = m + static_cast<int>(separator.size());
    side_nodes = m;
    std::vector<int> local(n, -1);
    for (int k = 0; k < m; ++k) local[nodes[k]] = k;
    for (size_t k = 0; k < separator.size(); ++k) local[separator[k]] = m + static_cast<int>(k);
    // The submatrix's lower triangle by a counting sort on the (local) column.
    std::vector<int> sp(static_cast<size_t>(ms) + 1, 0);
    const auto for_each_entry = [&](auto&& visit) {
      for (int j = 0; j < n; ++j) {
        const int lj = local[j];
        if (lj < 0) continue;
        for (int k = start[j]; k < start[j + 1]; ++k) {
          if (rows[k] < j) continue;  // the lower triangle only, as CHOLMOD reads A
          const int lr = local[rows[k]];
          if (lr >= 0) visit(std::min(lr, lj), std::max(lr, lj), values[k]);
        }
      }
    };
    for_each_entry([&](int column, int, double) { ++sp[column + 1]; });
    for (int c = 0; c < ms; ++c) sp[c + 1] += sp[c];
    std::vector<int> sr(sp[ms]), fill(sp.begin(), sp.end() - 1);
    std::vector<double> sx(sp[ms]);
    for_each_entry([&](int column, int row, double value) {
      sr[fill[column]] = row;
      sx[fill[column]++] = value;
    });
    for (int c = 0; c < ms; ++c)  // insertion sort: columns are short
      for (int a = sp[c] + 1; a < sp[c + 1]; ++a)
        for (int b = a; b > sp[c] && sr[b - 1] > sr[b]; --b) std::swap(sr[b - 1], sr[b]), std::swap(sx[b - 1], sx[b]);
    cholmod_sparse view = lower_view(ms, sp.data(), sr.data(), sx.data());
    std::vector<int> identity(ms);
    for (int k = 0; k < ms; ++k) identity[k] = k;
    common.method[0].ordering = CHOLMOD_GIVEN;
    L = cholmod_analyze_p(&view, identity.data(), nullptr, 0, &common);
    if (!L) throw_out_of_memory(common);
    int parts = 1;
    return factorize_numeric(&view, L, common, second, second_started, min_parallel_nonzeros, parts);
  }
};
}  // namespace

// The ordering and the numeric factorization overlapped on two threads. METIS draws
// from libc's global rand(), so two METIS calls cannot run at once without making the
// order depend on thread timing; instead, once the top separator and side 0's order
// are known, side 0 is factored on the second thread while side 1 is ordered. Then
// side 1 is factored, and the separator block is the dense Cholesky factor of
// A_ss − U_0 − U_1 = L22_0 L22_0ᵀ + L22_1 L22_1ᵀ − A_ss (each side's L22_i L22_iᵀ =
// A_ss − U_i). The global factor is assembled from the three pieces in the order
// side 0, side 1, separator, each side postordered as CHOLMOD does: the fill of
// split_ordering's order, with the separator rows of both sides computed in parallel
// (in one factorization they are the serial top of the row-by-row elimination, about
// a third of its time at 70k vertices).
SparseCholesky::Impl::Ordered SparseCholesky::Impl::order_and_factorize(int n, const int* start, const int* rows,
                                                                        const double* values, std::vector<int>& order,
                                                                        Timings& timings, long min_parallel_nonzeros) {
  if (n < kOverlapNodes) return Ordered::NotSplit;
  const auto t0 = Clock::now();
  Adjacency g = adjacency_of_lower(n, start, rows);
  std::vector<idx_t> part;
  if (!top_separator(g, part)) return Ordered::NotSplit;
  std::vector<int> separator, nodes[2];
  for (int v = 0; v < n; ++v)
    if (part[v] == 2) separator.push_back(v);
  const int s = static_cast<int>(separator.size());
  if (!order_side(g, part, 0, nodes[0])) return Ordered::NotSplit;
  SideFactor sides[2];
  bool positive[2] = {true, true}, ordered1 = false;
  {
    IsolatedContext isolated;
    tbb::task_group tasks(isolated.context);
    // Side 0 on one thread: the other one runs METIS meanwhile.
    tasks.run([&] {
      positive[0] = sides[0].factor(n, start, rows, values, nodes[0], separator, std::numeric_limits<long>::max());
    });
    try {
      ordered1 = order_side(g, part, 1, nodes[1]);
      timings.ordering = seconds_since(t0);
      if (ordered1) positive[1] = sides[1].factor(n, start, rows, values, nodes[1], separator, min_parallel_nonzeros);
    } catch (...) {
      tasks.wait();
      throw;
    }
    tasks.wait();
  }
  if (!ordered1) return Ordered::NotSplit;
  const int offset[2] = {0, static_cast<int>(nodes[0].size())};
  const int top = offset[1] + static_cast<int>(nodes[1].size());
  for (int i = 0; i < 2; ++i)
    if (!positive[i]) {
      const long minor = static_cast<long>(sides[i].L->minor);
      throw_not_positive_definite(minor < sides[i].side_nodes ? "column " + std::to_string(offset[i] + minor)
                                                              : "in the top separator");
    }
  // Each side's postorder must keep its separator last (it does when the separator
  // block of the elimination tree is a chain); else factor with the order as it is.
  for (int i = 0; i < 2; ++i) {
    const int* perm = static_cast<const int*>(sides[i].L->Perm);
    for (int k = 0; k < sides[i].side_nodes; ++k)
      if (perm[k] >= sides[i].side_nodes) {
        order = nodes[0];
        order.insert(order.end(), nodes[1].begin(), nodes[1].end());
        order.insert(order.end(), separator.begin(), separator.end());
        return Ordered::UseOrder;
      }
  }
  // The separator block, in the separator's own order: T = Σ L22_i L22_iᵀ − A_ss.
  Eigen::MatrixXd T = Eigen::MatrixXd::Zero(s, s);
  {
    std::vector<int> at(n, -1);
    for (int k = 0; k < s; ++k) at[separator[k]] = k;
    for (int v : separator)
      for (int k = start[v]; k < start[v + 1]; ++k)
        if (rows[k] >= v && at[rows[k]] >= 0) T(std::max(at[rows[k]], at[v]), std::min(at[rows[k]], at[v])) -= values[k];
  }
  for (SideFactor& side : sides) {
    const cholmod_factor* F = side.L;
    const int m = side.side_nodes;
    const int *Fp = static_cast<const int*>(F->p), *Fi = static_cast<const int*>(F->i), *Fnz = static_cast<const int*>(F->nz);
    const int* perm = static_cast<const int*>(F->Perm);
    const double* Fx = static_cast<const double*>(F->x);
    Eigen::MatrixXd L22 = Eigen::MatrixXd::Zero(s, s);
    for (int j = m; j < m + s; ++j)
      for (int q = Fp[j]; q < Fp[j] + Fnz[j]; ++q) L22(perm[Fi[q]] - m, perm[j] - m) = Fx[q];
    T.selfadjointView<Eigen::Lower>().rankUpdate(L22);
  }
  const Eigen::LLT<Eigen::MatrixXd, Eigen::Lower> separator_factor(T);
  if (separator_factor.info() != Eigen::Success) throw_not_positive_definite("in the top separator");
  const Eigen::MatrixXd& L33 = separator_factor.matrixLLT();
  // The global factor, in own_*: its permutation and column counts, then the columns.
  own_perm.resize(n);
  own_start.assign(static_cast<size_t>(n) + 1, 0);  // column counts at j + 1, then their prefix sums
  for (int i = 0; i < 2; ++i) {
    const int* side_perm = static_cast<const int*>(sides[i].L->Perm);
    const int* side_count = static_cast<const int*>(sides[i].L->nz);
    for (int k = 0; k < sides[i].side_nodes; ++k) {
      own_perm[offset[i] + k] = nodes[i][side_perm[k]];
      own_start[offset[i] + k + 1] = side_count[k];
    }
  }
  for (int k = 0; k < s; ++k) own_perm[top + k] = separator[k], own_start[top + k + 1] = s - k;
  for (int j = 0; j < n; ++j) own_start[j + 1] += own_start[j];
  own_rows.resize(own_start[n]);
  own_values.resize(own_start[n]);
  IsolatedContext copy_isolated;
  tbb::parallel_for(0, 2, [&](int i) {
    const cholmod_factor* F = sides[i].L;
    const int m = sides[i].side_nodes;
    const int *Fp = static_cast<const int*>(F->p), *Fi = static_cast<const int*>(F->i), *Fnz = static_cast<const int*>(F->nz);
    const int* side_perm = static_cast<const int*>(F->Perm);
    const double* Fx = static_cast<const double*>(F->x);
    int* Li = own_rows.data();
    double* Lx = own_values.data();
    for (int k = 0; k < m; ++k) {
      const int first = own_start[offset[i] + k];
      int q = first;
      for (int f = Fp[k]; f < Fp[k] + Fnz[k]; ++f, ++q) {
        Li[q] = Fi[f] < m ? offset[i] + Fi[f] : top + (side_perm[Fi[f]] - m);
        Lx[q] = Fx[f];
      }
      // The separator rows come in the side's separator order: sort them (few, mostly sorted).
      for (int a = first + 1; a < q; ++a)
        for (int b = a; b > first + 1 && Li[b - 1] > Li[b]; --b) std::swap(Li[b - 1], Li[b]), std::swap(Lx[b - 1], Lx[b]);
    }
  }, copy_isolated.context);
  for (int k = 0; k < s; ++k)
    for (int r = k; r < s; ++r) own_rows[own_start[top + k] + r - k] = top + r, own_values[own_start[top + k] + r - k] = L33(r, k);
  factor_parts = 2;
  timings.overlapped = true;
  timings.factorize = seconds_since(t0) - timings.ordering;  // what did not overlap the ordering
  return Ordered::Done;
}
#endif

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
  cholmod_sparse view = lower_view(n, start, rows, values);
  cholmod_common& c = impl_->common;
  timings_ = {};
  auto t0 = Clock::now();
  std::vector<int> order;
  bool factored = false;
  if (!given) {
#ifdef SKELARAP_HAVE_METIS
    switch (impl_->order_and_factorize(n, start, rows, values, order, timings_, min_parallel_factor_nonzeros)) {
      case Impl::Ordered::Done: factored = true; break;
      case Impl::Ordered::UseOrder: break;
      case Impl::Ordered::NotSplit: order = fill_reducing_order(n, start, rows); break;
    }
#else
    order = fill_reducing_order(n, start, rows);
#endif
    if (!factored) timings_.ordering = seconds_since(t0);
  }
  if (!factored) {
    t0 = Clock::now();
    c.nmethods = 1;
    if (given || !order.empty()) {
      c.method[0].ordering = CHOLMOD_GIVEN;
      impl_->factor = cholmod_analyze_p(&view, const_cast<int*>(given ? given : order.data()), nullptr, 0, &c);
    } else {
      c.method[0].ordering = CHOLMOD_METIS;
      const std::lock_guard<std::mutex> lock(metis_mutex());
      impl_->factor = cholmod_analyze(&view, &c);
    }
    if (!impl_->factor) throw SolverError("sparse Cholesky: symbolic analysis failed (CHOLMOD status " + std::to_string(c.status) + ")");
    timings_.analyze = seconds_since(t0);
    t0 = Clock::now();
    if (!impl_->factorize(&view, min_parallel_factor_nonzeros))
      throw_not_positive_definite("column " + std::to_string(impl_->factor->minor));
    timings_.factorize = seconds_since(t0);
  }
  t0 = Clock::now();
  impl_->n = n;
  if (factored) {
    std::vector<int> count(n);  // the columns are packed
    for (int j = 0; j < n; ++j) count[j] = impl_->own_start[j + 1] - impl_->own_start[j];
    impl_->fused.set(n, impl_->own_start.data(), count.data(), impl_->own_rows.data(), impl_->own_values.data(),
                     impl_->own_perm.data());
  } else {
    impl_->release_own();
    // final_ll = 1 makes the simplicial factor LL' (not LDL'); check rather than trust.
    const cholmod_factor* L = impl_->factor;
    if (L->is_super || !L->is_ll || L->itype != CHOLMOD_INT || L->xtype != CHOLMOD_REAL)
      throw SolverError("sparse Cholesky: expected a simplicial LL' factor from CHOLMOD");
    impl_->fused.set(static_cast<int>(L->n), static_cast<const int*>(L->p), static_cast<const int*>(L->nz),
                     static_cast<const int*>(L->i), static_cast<const double*>(L->x), static_cast<const int*>(L->Perm));
  }
  timings_.copy = seconds_since(t0);
}

std::vector<int> SparseCholesky::factor_order() const {
  if (!impl_->factor) return impl_->own_perm;
  const int* perm = static_cast<const int*>(impl_->factor->Perm);
  return std::vector<int>(perm, perm + impl_->factor->n);
}

void SparseCholesky::solve(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X) { impl_->fused.solve(B, X); }
void SparseCholesky::map_rows(const std::vector<int>& rows) {
  if (static_cast<long>(rows.size()) != impl_->n) throw SolverError("sparse Cholesky: row map of the wrong size");
  impl_->fused.map_rows(rows.data());
}
void SparseCholesky::set_constant(const Eigen::MatrixX3d& C) { impl_->fused.set_constant(C); }
void SparseCholesky::set_packed_frame(const double origin[3], double scale) { impl_->fused.set_packed_frame(origin, scale); }
void SparseCholesky::solve_mapped(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X, double* packed, bool add_constant) {
  impl_->fused.solve_mapped(B, X, packed, add_constant);
}

int SparseCholesky::parallel_parts() const { return impl_->fused.parts(); }
std::array<long, 3> SparseCholesky::part_entries() const { return impl_->fused.part_entries(); }
int SparseCholesky::factor_parts() const { return impl_->factor_parts; }

void SparseCholesky::solve_reference(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X) {
  if (!impl_->factor) {
    // The assembled factor: plain column-by-column substitutions, one column of B at a time.
    const Impl& f = *impl_;
    const int n = static_cast<int>(f.n);
    Eigen::MatrixX3d Y(n, 3);
    for (int k = 0; k < n; ++k) Y.row(k) = B.row(f.own_perm[k]);
    for (int c = 0; c < 3; ++c) {
      for (int j = 0; j < n; ++j) {
        const int first = f.own_start[j];
        Y(j, c) /= f.own_values[first];
        for (int q = first + 1; q < f.own_start[j + 1]; ++q) Y(f.own_rows[q], c) -= f.own_values[q] * Y(j, c);
      }
      for (int j = n - 1; j >= 0; --j) {
        const int first = f.own_start[j];
        for (int q = first + 1; q < f.own_start[j + 1]; ++q) Y(j, c) -= f.own_values[q] * Y(f.own_rows[q], c);
        Y(j, c) /= f.own_values[first];
      }
    }
    if (X.rows() != n) X.resize(n, 3);
    for (int k = 0; k < n; ++k) X.row(f.own_perm[k]) = Y.row(k);
    return;
  }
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
  if (!impl_->factor) return impl_->own_start.empty() ? 0 : impl_->own_start.back();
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
  Eigen::RowVector3d packed_origin = Eigen::RowVector3d::Zero();  // set_packed_frame's
  double packed_scale = 1;
};

SparseCholesky::SparseCholesky() : impl_(std::make_unique<Impl>()) {}
SparseCholesky::~SparseCholesky() = default;

std::string SparseCholesky::backend() { return "eigen-simplicial-ldlt-amd"; }

std::vector<int> SparseCholesky::fill_reducing_order(int, const int*, const int*) { return {}; }
std::vector<int> SparseCholesky::factor_order() const { return {}; }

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
    throw NotPositiveDefinite("sparse Cholesky: the system matrix is not positive definite");
}

void SparseCholesky::solve(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X) { X = impl_->ldlt.solve(B); }
void SparseCholesky::map_rows(const std::vector<int>& rows) { impl_->rows = rows; }
void SparseCholesky::set_constant(const Eigen::MatrixX3d& C) { impl_->constant = C; }
void SparseCholesky::set_packed_frame(const double origin[3], double scale) {
  impl_->packed_origin = Eigen::RowVector3d(origin[0], origin[1], origin[2]);
  impl_->packed_scale = scale;
}
void SparseCholesky::solve_mapped(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X, double* packed, bool add_constant) {
  const int n = static_cast<int>(impl_->rows.size());
  if (n == 0 || n != impl_->ldlt.rows()) throw SolverError("sparse Cholesky: solve_mapped before map_rows");
  impl_->b.resize(n, 3);
  for (int i = 0; i < n; ++i) impl_->b.row(i) = B.row(impl_->rows[i]);
  if (add_constant && impl_->constant.rows() == n) impl_->b += impl_->constant;
  impl_->x = impl_->ldlt.solve(impl_->b);
  for (int i = 0; i < n; ++i) X.row(impl_->rows[i]) = impl_->x.row(i);
  if (packed)
    for (int i = 0; i < n; ++i) {
      double* row = packed + 4 * static_cast<long>(impl_->rows[i]);
      for (int c = 0; c < 3; ++c) row[c] = (impl_->x(i, c) - impl_->packed_origin[c]) * impl_->packed_scale;
      row[3] = 0;
    }
}
void SparseCholesky::solve_reference(const Eigen::MatrixX3d& B, Eigen::MatrixX3d& X) { solve(B, X); }
int SparseCholesky::parallel_parts() const { return 1; }
std::array<long, 3> SparseCholesky::part_entries() const { return {0, 0, factor_nonzeros()}; }
int SparseCholesky::factor_parts() const { return 1; }

long SparseCholesky::factor_nonzeros() const { return impl_->ldlt.matrixL().nestedExpression().nonZeros(); }

#endif

}  // namespace skelarap::detail
