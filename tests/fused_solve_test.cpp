// The fused 3-column triangular solve (detail/fused_solve.h) against a dense solve and
// the backend's own solve (cholmod_solve2), on SPD Laplacian-like systems: tiny ones,
// ones whose elimination tree splits (two subtrees + separator, a forest, isolated
// nodes before a separated tree) and ones
// where it does not (a path).
#include "detail/fused_solve.h"
#include "detail/sparse_cholesky.h"
#include "detail/volume_terms.h"  // Row4
#include "protocol_system.h"  // bench/
#include "test_util.h"

#include <skelarap/errors.h>
#include <skelarap/laplacian.h>

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/SparseCholesky>

#include <numeric>
#include <random>

using skelarap::detail::FusedCholeskySolve;
using skelarap::detail::SparseCholesky;

namespace {

using Edges = std::vector<std::pair<int, int>>;

// Weighted graph Laplacian + a positive shift on a few rows (the constrained ones):
// symmetric positive definite, like the deformer's systems.
Eigen::SparseMatrix<double> laplacian(int n, const Edges& edges, std::mt19937& rng) {
  std::uniform_real_distribution<double> w(0.1, 2.0);
  std::vector<Eigen::Triplet<double>> t;
  for (auto [a, b] : edges) {
    const double x = w(rng);
    t.emplace_back(a, b, -x), t.emplace_back(b, a, -x), t.emplace_back(a, a, x), t.emplace_back(b, b, x);
  }
  for (int i = 0; i < n; ++i) t.emplace_back(i, i, i % 7 == 0 ? 1.0 : 1e-3);
  Eigen::SparseMatrix<double> A(n, n);
  A.setFromTriplets(t.begin(), t.end());
  return A;
}

Edges grid(int nx, int ny) {
  Edges e;
  for (int y = 0; y < ny; ++y)
    for (int x = 0; x < nx; ++x) {
      const int i = y * nx + x;
      if (x + 1 < nx) e.emplace_back(i, i + 1);
      if (y + 1 < ny) e.emplace_back(i, i + nx);
      if (x + 1 < nx && y + 1 < ny) e.emplace_back(i, i + nx + 1);  // triangles
    }
  return e;
}

Eigen::MatrixX3d random_rhs(int n, std::mt19937& rng) {
  std::normal_distribution<double> g;
  return Eigen::MatrixX3d::NullaryExpr(n, 3, [&] { return g(rng); });
}

double relative_error(const Eigen::MatrixX3d& x, const Eigen::MatrixX3d& reference) {
  return (x - reference).norm() / std::max(reference.norm(), 1e-300);
}

// L of A' = A(perm, perm) (natural ordering, so the elimination tree is the one of
// the labels given).
Eigen::SparseMatrix<double> permuted_factor(const Eigen::SparseMatrix<double>& A, const std::vector<int>& perm) {
  const int n = static_cast<int>(A.rows());
  std::vector<int> inverse(n);
  for (int k = 0; k < n; ++k) inverse[perm[k]] = k;
  std::vector<Eigen::Triplet<double>> t;
  for (int c = 0; c < n; ++c)
    for (Eigen::SparseMatrix<double>::InnerIterator it(A, c); it; ++it)
      t.emplace_back(inverse[it.row()], inverse[c], it.value());
  Eigen::SparseMatrix<double> Ap(n, n);
  Ap.setFromTriplets(t.begin(), t.end());
  Eigen::SimplicialLLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::NaturalOrdering<int>> llt(Ap);
  EXPECT_EQ(llt.info(), Eigen::Success);
  Eigen::SparseMatrix<double> L = llt.matrixL();
  L.makeCompressed();
  return L;
}

// Hand the factor of A(perm, perm) and perm to the fused solve.
void set_from_eigen(FusedCholeskySolve& f, const Eigen::SparseMatrix<double>& A, const std::vector<int>& perm) {
  const int n = static_cast<int>(A.rows());
  const Eigen::SparseMatrix<double> L = permuted_factor(A, perm);
  std::vector<int> count(n);
  for (int j = 0; j < n; ++j) count[j] = L.outerIndexPtr()[j + 1] - L.outerIndexPtr()[j];
  f.set(n, L.outerIndexPtr(), count.data(), L.innerIndexPtr(), L.valuePtr(), perm.data());
}

// The same factor with each column's entries in a shuffled order (set() sorts them).
void set_from_eigen_shuffled(FusedCholeskySolve& f, const Eigen::SparseMatrix<double>& A, const std::vector<int>& perm,
                             std::mt19937& rng) {
  const Eigen::SparseMatrix<double> L = permuted_factor(A, perm);
  const int n = static_cast<int>(L.outerSize());
  std::vector<int> start(L.outerIndexPtr(), L.outerIndexPtr() + n + 1), count(start.size() - 1), rows(L.innerIndexPtr(), L.innerIndexPtr() + L.nonZeros());
  std::vector<double> values(L.valuePtr(), L.valuePtr() + L.nonZeros());
  for (int j = 0; j < n; ++j) {
    count[j] = start[j + 1] - start[j];
    std::vector<int> order(count[j]);
    std::iota(order.begin(), order.end(), start[j]);
    std::shuffle(order.begin(), order.end(), rng);
    std::vector<int> r;
    std::vector<double> v;
    for (int k : order) r.push_back(rows[k]), v.push_back(values[k]);
    std::copy(r.begin(), r.end(), rows.begin() + start[j]);
    std::copy(v.begin(), v.end(), values.begin() + start[j]);
  }
  f.set(n, start.data(), count.data(), rows.data(), values.data(), perm.data());
}

void expect_solves(FusedCholeskySolve& f, const Eigen::SparseMatrix<double>& A, std::mt19937& rng, const char* what) {
  const Eigen::MatrixX3d B = random_rhs(static_cast<int>(A.rows()), rng);
  const Eigen::MatrixX3d reference = Eigen::MatrixXd(A).llt().solve(B);
  Eigen::MatrixX3d X;
  for (int repeat = 0; repeat < 2; ++repeat) {  // the buffers are reset between solves
    f.solve(B, X);
    EXPECT_LT(relative_error(X, reference), 1e-12) << what << " solve " << repeat;
  }
}

std::vector<int> shuffled(int n, std::mt19937& rng) {
  std::vector<int> p(n);
  std::iota(p.begin(), p.end(), 0);
  std::shuffle(p.begin(), p.end(), rng);
  return p;
}

// The system of these edges in natural order (no permutation), solved in `parts` parts.
void expect_natural_order_solves(int n, const Edges& e, std::mt19937& rng, int parts, const char* what) {
  const auto A = laplacian(n, e, rng);
  std::vector<int> identity(n);
  std::iota(identity.begin(), identity.end(), 0);
  FusedCholeskySolve f;
  f.min_parallel_nonzeros = 0;
  set_from_eigen(f, A, identity);
  EXPECT_EQ(f.parts(), parts) << what;
  expect_solves(f, A, rng, what);
}

}  // namespace

TEST(FusedSolve, TinySystems) {
  std::mt19937 rng(1);
  for (int n : {1, 2, 3}) {
    Edges e;
    for (int i = 0; i + 1 < n; ++i) e.emplace_back(i, i + 1);
    const auto A = laplacian(n, e, rng);
    FusedCholeskySolve f;
    f.min_parallel_nonzeros = 0;
    set_from_eigen(f, A, shuffled(n, rng));
    EXPECT_EQ(f.parts(), 1) << n;
    expect_solves(f, A, rng, "tiny");
  }
}

TEST(FusedSolve, SplitsAtTheSeparator) {
  // Two paths of 40 nodes each joined through a 3-node separator, labelled so that
  // the natural ordering is postordered with the separator last: the tree branches
  // below the separator chain into two subtrees.
  std::mt19937 rng(2);
  const int k = 40, n = 2 * k + 3;
  Edges e;
  for (int i = 0; i + 1 < k; ++i) e.emplace_back(i, i + 1), e.emplace_back(k + i, k + i + 1);
  for (int s = 2 * k; s < n; ++s) e.emplace_back(k - 1, s), e.emplace_back(2 * k - 1, s), e.emplace_back(k / 2, s);
  e.emplace_back(2 * k, 2 * k + 1);
  const auto A_struct = laplacian(n, e, rng);
  // Relabel: A(perm[a], perm[b]) = A_struct(a, b), so that the fused solve also
  // applies a non-trivial permutation.
  const std::vector<int> perm = shuffled(n, rng);
  std::vector<Eigen::Triplet<double>> t;
  for (int c = 0; c < n; ++c)
    for (Eigen::SparseMatrix<double>::InnerIterator it(A_struct, c); it; ++it) t.emplace_back(perm[it.row()], perm[c], it.value());
  Eigen::SparseMatrix<double> A(n, n);
  A.setFromTriplets(t.begin(), t.end());
  FusedCholeskySolve f;
  f.min_parallel_nonzeros = 0;
  set_from_eigen(f, A, perm);
  EXPECT_EQ(f.parts(), 2);
  expect_solves(f, A, rng, "separator");
  // The same serially.
  f.min_parallel_nonzeros = 1L << 40;
  set_from_eigen(f, A, perm);
  EXPECT_EQ(f.parts(), 1);
  expect_solves(f, A, rng, "separator, serial");
}

TEST(FusedSolve, ForestAndPath) {
  std::mt19937 rng(3);
  // Two disconnected paths: a forest, split at a virtual root (no separator).
  {
    const int k = 30;
    Edges e;
    for (int i = 0; i + 1 < k; ++i) e.emplace_back(i, i + 1), e.emplace_back(k + i, k + i + 1);
    expect_natural_order_solves(2 * k, e, rng, 2, "forest");
  }
  // A few isolated nodes first, then a tree that branches below its separator (as in
  // SplitsAtTheSeparator): the deformer's case of skeleton points whose fan vertices
  // are all constrained. The split is inside the large tree, not between it and the
  // isolated nodes (which would leave one part almost empty and the solve serial).
  {
    const int isolated = 3, k = 40, n = isolated + 2 * k + 3, sep = isolated + 2 * k;
    Edges e;
    for (int i = 0; i + 1 < k; ++i) e.emplace_back(isolated + i, isolated + i + 1), e.emplace_back(isolated + k + i, isolated + k + i + 1);
    for (int s = sep; s < n; ++s) e.emplace_back(isolated + k - 1, s), e.emplace_back(isolated + 2 * k - 1, s), e.emplace_back(isolated + k / 2, s);
    e.emplace_back(sep, sep + 1);
    expect_natural_order_solves(n, e, rng, 2, "isolated nodes + separated tree");
  }
  // A small tree hung off the top separator beside the large one that holds both halves
  // (skeleton-ARAP on the 5k cactus: an arm's knots): the first branch below the top is
  // lopsided, the split one branch lower, between the two halves; the small tree is
  // solved with the separator.
  {
    const int k = 40, small = 8, s1 = 2 * k, c0 = s1 + 3, s0 = c0 + small, n = s0 + 2;
    Edges e;
    for (int i = 0; i + 1 < k; ++i) e.emplace_back(i, i + 1), e.emplace_back(k + i, k + i + 1);
    for (int s = s1; s < s1 + 3; ++s) e.emplace_back(k - 1, s), e.emplace_back(2 * k - 1, s), e.emplace_back(k / 2, s);
    e.emplace_back(s1, s1 + 1), e.emplace_back(s1 + 1, s1 + 2);
    for (int i = c0; i + 1 < c0 + small; ++i) e.emplace_back(i, i + 1);
    e.emplace_back(s1 + 2, s0), e.emplace_back(c0 + small - 1, s0), e.emplace_back(s0, s0 + 1);
    expect_natural_order_solves(n, e, rng, 2, "lopsided branch below the top");
  }
  // One path in natural order: the tree is a chain, nothing to split.
  {
    const int n = 50;
    Edges e;
    for (int i = 0; i + 1 < n; ++i) e.emplace_back(i, i + 1);
    expect_natural_order_solves(n, e, rng, 1, "path");
  }
}

TEST(FusedSolve, MatchesBackendOnGrids) {
  // Through SparseCholesky (CHOLMOD with METIS when available): small grids solved
  // serially, a large one split over two threads.
  std::mt19937 rng(4);
  for (auto [nx, ny] : {std::pair{1, 1}, {2, 1}, {5, 4}, {20, 20}, {120, 90}}) {
    const int n = nx * ny;
    const auto A = laplacian(n, grid(nx, ny), rng);
    SparseCholesky c;
    c.factor(A);
    const Eigen::MatrixX3d B = random_rhs(n, rng);
    Eigen::MatrixX3d X, R;
    c.solve(B, X);
    c.solve_reference(B, R);
    EXPECT_LT(relative_error(X, R), 1e-12) << nx << "x" << ny;
    if (n <= 400) EXPECT_LT(relative_error(X, Eigen::MatrixXd(A).llt().solve(B)), 1e-12) << nx << "x" << ny;
    if (SparseCholesky::backend().starts_with("cholmod") && n > 10000) EXPECT_EQ(c.parallel_parts(), 2);
    const Eigen::MatrixX3d residual = A * X - B;
    EXPECT_LT(residual.norm() / B.norm(), 1e-10) << nx << "x" << ny;
  }
}

TEST(FusedSolve, SplitsAGridWithIsolatedNodes) {
  // A large grid and a few nodes joined to nothing (skeleton-ARAP's skeleton points
  // whose fan vertices are all constrained): the ordering separates the grid and the
  // solve still runs on two threads.
  if (!SparseCholesky::backend().starts_with("cholmod")) GTEST_SKIP() << "the split ordering needs CHOLMOD with METIS";
  std::mt19937 rng(8);
  for (int isolated : {1, 5}) {
    const int nx = 120, ny = 90, n = nx * ny + isolated;
    Edges e = grid(nx, ny);
    for (auto& [a, b] : e) a += isolated, b += isolated;  // the isolated nodes first
    const auto A = laplacian(n, e, rng);
    SparseCholesky c;
    c.factor(A);
    EXPECT_EQ(c.parallel_parts(), 2) << isolated;
    const Eigen::MatrixX3d B = random_rhs(n, rng);
    Eigen::MatrixX3d X, R;
    c.solve(B, X);
    c.solve_reference(B, R);
    EXPECT_LT(relative_error(X, R), 1e-12) << isolated;
  }
}

TEST(FusedSolve, SplitsDisconnectedGraphsInAnyNumbering) {
  // A large grid with small grids and isolated nodes beside it (skeleton-ARAP's graph
  // with joint points is like this), the nodes numbered at random: the largest component
  // is separated, the others join side 0, and the solve still runs on two even threads.
  // (With the others on side 1 the separator's subtree was not contiguous and the solve
  // fell back to one thread: the armadillo in session 40. Random numberings make METIS
  // number the smaller side 1 on some seeds, which the plain grids never did.)
  if (!SparseCholesky::backend().starts_with("cholmod")) GTEST_SKIP() << "the split ordering needs CHOLMOD with METIS";
  for (unsigned seed = 0; seed < 12; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> side(90, 130), small(1, 8), count(1, 4);
    const int nx = side(rng), ny = side(rng);
    Edges e = grid(nx, ny);
    int n = nx * ny;
    for (int c = count(rng); c > 0; --c) {  // small grids, single nodes among them
      const int sx = small(rng), sy = small(rng);
      for (auto [a, b] : grid(sx, sy)) e.emplace_back(n + a, n + b);
      n += sx * sy;
    }
    std::vector<int> label(n);
    std::iota(label.begin(), label.end(), 0);
    std::shuffle(label.begin(), label.end(), rng);
    for (auto& [a, b] : e) a = label[a], b = label[b];
    const auto A = laplacian(n, e, rng);
    SparseCholesky c;
    c.factor(A);
    ASSERT_EQ(c.parallel_parts(), 2) << "seed " << seed;
    const auto parts = c.part_entries();
    EXPECT_GT(static_cast<double>(std::min(parts[0], parts[1])), 0.8 * static_cast<double>(std::max(parts[0], parts[1])))
        << "seed " << seed << ": parts " << parts[0] << " : " << parts[1];
    const Eigen::MatrixX3d B = random_rhs(n, rng);
    Eigen::MatrixX3d X, R;
    c.solve(B, X);
    c.solve_reference(B, R);
    EXPECT_LT(relative_error(X, R), 1e-12) << "seed " << seed;
  }
}

TEST(FusedSolve, BalancesALargeComponentAgainstTheOthers) {
  // A mesh of several sizeable parts (a body and its clothes, two capsules): the other
  // components' nodes count on their side, so the largest is split unevenly to even out
  // the parts. With it split in halves and the others added to one, a 120 x 90 grid
  // beside grids of 4,000 nodes gave parts 0.6-0.7 : 1 (0.83-0.86 now, with METIS
  // 5.1.0 from Debian 12: METIS is deterministic, but another version may split otherwise).
  if (!SparseCholesky::backend().starts_with("cholmod")) GTEST_SKIP() << "the split ordering needs CHOLMOD with METIS";
  std::mt19937 rng(9);
  for (auto [sx, sy] : {std::pair{80, 50}, {40, 25}, {63, 63}}) {
    Edges e = grid(120, 90);
    int n = 120 * 90;
    const int others = sx * sy;
    for (int copy = 0; copy < (sx == 40 ? 4 : 1); ++copy) {  // 40 x 25: four of them
      for (auto [a, b] : grid(sx, sy)) e.emplace_back(n + a, n + b);
      n += others;
    }
    const auto A = laplacian(n, e, rng);
    SparseCholesky c;
    c.factor(A);
    ASSERT_EQ(c.parallel_parts(), 2) << sx << "x" << sy;
    const auto parts = c.part_entries();
    EXPECT_GT(static_cast<double>(std::min(parts[0], parts[1])), 0.8 * static_cast<double>(std::max(parts[0], parts[1])))
        << sx << "x" << sy << ": parts " << parts[0] << " : " << parts[1];
    const Eigen::MatrixX3d B = random_rhs(n, rng);
    Eigen::MatrixX3d X, R;
    c.solve(B, X);
    c.solve_reference(B, R);
    EXPECT_LT(relative_error(X, R), 1e-12) << sx << "x" << sy;
  }
}

TEST(FusedSolve, EqualComponentsAreTheParts) {
  // Others that outweigh the largest component: it goes whole to one side, the others
  // to the other, with no separator between them. Two equal grids are the two parts;
  // three stay 1 : 2 (all the others on one side: the limit of top_separator).
  if (!SparseCholesky::backend().starts_with("cholmod")) GTEST_SKIP() << "the split ordering needs CHOLMOD with METIS";
  std::mt19937 rng(10);
  for (int copies : {2, 3}) {
    Edges e;
    int n = 0;
    for (int copy = 0; copy < copies; ++copy) {
      for (auto [a, b] : grid(100, 80)) e.emplace_back(n + a, n + b);
      n += 100 * 80;
    }
    const auto A = laplacian(n, e, rng);
    SparseCholesky c;
    c.factor(A);
    ASSERT_EQ(c.parallel_parts(), 2) << copies;
    const auto parts = c.part_entries();
    EXPECT_EQ(parts[2], 0) << copies;
    const double ratio = static_cast<double>(std::min(parts[0], parts[1])) / std::max(parts[0], parts[1]);
    if (copies == 2) EXPECT_GT(ratio, 0.95) << parts[0] << " : " << parts[1];
    const Eigen::MatrixX3d B = random_rhs(n, rng);
    Eigen::MatrixX3d X, R;
    c.solve(B, X);
    c.solve_reference(B, R);
    EXPECT_LT(relative_error(X, R), 1e-12) << copies;
  }
}

TEST(FusedSolve, MappedSolveGathersAddsScattersAndPacks) {
  // solve_mapped reads rows `map` of a larger B, adds the constant, solves, and writes
  // rows `map` of a larger X, leaving its other rows alone: the same as gathering,
  // solving and scattering by hand, serial (20x20) and split (120x90).
  std::mt19937 rng(5);
  for (auto [nx, ny] : {std::pair{20, 20}, {120, 90}}) {
    const int n = nx * ny, m = n + 37;
    const auto A = laplacian(n, grid(nx, ny), rng);
    std::vector<int> map = shuffled(m, rng);
    map.resize(n);  // n distinct rows of the m-row matrices
    SparseCholesky c;
    c.factor(A);
    c.map_rows(map);
    const Eigen::MatrixX3d big_B = random_rhs(m, rng), C = random_rhs(n, rng);
    c.set_constant(C);
    Eigen::MatrixX3d gathered(n, 3), expected;
    for (int i = 0; i < n; ++i) gathered.row(i) = big_B.row(map[i]) + C.row(i);
    c.solve(gathered, expected);
    Eigen::MatrixX3d big_X = Eigen::MatrixX3d::Constant(m, 3, 42.0);
    for (int repeat = 0; repeat < 2; ++repeat) {
      c.solve_mapped(big_B, big_X);
      double worst = 0;
      for (int i = 0; i < n; ++i) worst = std::max(worst, (big_X.row(map[i]) - expected.row(i)).norm());
      EXPECT_LT(worst, 1e-12 * expected.norm()) << nx << "x" << ny << " solve " << repeat;
    }
    std::vector<char> mapped(m, 0);
    for (int r : map) mapped[r] = 1;
    for (int r = 0; r < m; ++r)
      if (!mapped[r]) EXPECT_EQ(big_X.row(r), Eigen::RowVector3d::Constant(42.0)) << "row " << r << " not mapped but written";
    // With a packed buffer each solved row r is also stored as (x, y, z, 0) at 4r, the
    // rows not mapped left alone; add_constant = false solves A⁻¹ B(rows) alone (the
    // volume constraint's direction).
    for (int i = 0; i < n; ++i) gathered.row(i) = big_B.row(map[i]);
    c.solve(gathered, expected);
    std::vector<skelarap::detail::Row4> packed(m, skelarap::detail::Row4{{-1, -1, -1, -1}});
    c.solve_mapped(big_B, big_X, packed.front().v, /*add_constant=*/false);
    double worst = 0;
    for (int i = 0; i < n; ++i) worst = std::max(worst, (big_X.row(map[i]) - expected.row(i)).norm());
    EXPECT_LT(worst, 1e-12 * expected.norm()) << nx << "x" << ny << " without the constant";
    for (int r = 0; r < m; ++r) {
      const double* row = packed[r].v;
      if (!mapped[r]) {
        EXPECT_EQ(row[0], -1) << "row " << r << " not mapped but packed";
        continue;
      }
      for (int k = 0; k < 3; ++k) ASSERT_EQ(row[k], big_X(r, k)) << "row " << r;
      ASSERT_EQ(row[3], 0) << "row " << r;
    }
    // A new factorization drops the map: solving mapped again without one is refused.
    c.factor(A);
    EXPECT_THROW(c.solve_mapped(big_B, big_X), std::exception);
  }
}

TEST(FusedSolve, UnsortedColumnsGiveTheSameSolve) {
  // set() reads sorted columns (diagonal first) in place and sorts any others first:
  // both must give the same factor, hence bit-identical solutions.
  std::mt19937 rng(5);
  const int nx = 30, ny = 25, n = nx * ny;
  const auto A = laplacian(n, grid(nx, ny), rng);
  const std::vector<int> perm = shuffled(n, rng);
  FusedCholeskySolve sorted, unsorted;
  sorted.min_parallel_nonzeros = unsorted.min_parallel_nonzeros = 0;
  set_from_eigen(sorted, A, perm);
  set_from_eigen_shuffled(unsorted, A, perm, rng);
  EXPECT_EQ(sorted.supernodes(), unsorted.supernodes());
  EXPECT_EQ(sorted.nonzeros(), unsorted.nonzeros());
  const Eigen::MatrixX3d B = random_rhs(n, rng);
  Eigen::MatrixX3d X, Y;
  sorted.solve(B, X);
  unsorted.solve(B, Y);
  EXPECT_EQ((X - Y).cwiseAbs().maxCoeff(), 0);
  expect_solves(unsorted, A, rng, "unsorted columns");
}

TEST(FusedSolve, RejectsBadFactors) {
  const int start[] = {0, 2, 3}, count[] = {2, 1};
  const double values[] = {1, 0.5, 1};
  FusedCholeskySolve f;
  const int duplicate[] = {0, 0, 1};  // column 0 has its diagonal twice
  EXPECT_THROW(f.set(2, start, count, duplicate, values, nullptr), skelarap::SolverError);
  const int upper[] = {0, 1, 0};  // column 1: a row above the diagonal, no diagonal
  EXPECT_THROW(f.set(2, start, count, upper, values, nullptr), skelarap::SolverError);
  const double negative[] = {-1, 0.5, 1};
  const int fine[] = {0, 1, 1};
  EXPECT_THROW(f.set(2, start, count, fine, negative, nullptr), skelarap::SolverError);
  f.set(2, start, count, fine, values, nullptr);
  EXPECT_EQ(f.nonzeros(), 3);
}

using skelarap::bench::capsule_free_system;
using FreeSystem = skelarap::bench::LowerCsc;

class FusedSolveCapsule : public ::testing::TestWithParam<int> {};

TEST_P(FusedSolveCapsule, MatchesBackend) {
  SKELARAP_SHARED_MESH(mesh, std::filesystem::path("bench/meshes/capsule_" + std::to_string(GetParam()) + ".off"));
  const FreeSystem a = capsule_free_system(mesh);
  const std::vector<int> order = SparseCholesky::fill_reducing_order(a.n, a.start.data(), a.rows.data());
  SparseCholesky c;
  c.factor_lower(a.n, a.start.data(), a.rows.data(), a.values.data(), order.empty() ? nullptr : order.data());
  std::mt19937 rng(6);
  const Eigen::MatrixX3d B = random_rhs(a.n, rng);
  Eigen::MatrixX3d X, R;
  c.solve(B, X);
  c.solve_reference(B, R);
  EXPECT_LT(relative_error(X, R), 1e-12);
  if (SparseCholesky::backend().starts_with("cholmod")) {
    EXPECT_EQ(c.parallel_parts(), 2);
    EXPECT_EQ(c.factor_parts(), 2);
  }
  // Factored again in the same object (the deformer's constraint change): the same.
  c.factor_lower(a.n, a.start.data(), a.rows.data(), a.values.data(), order.empty() ? nullptr : order.data());
  Eigen::MatrixX3d X2;
  c.solve(B, X2);
  EXPECT_EQ((X - X2).cwiseAbs().maxCoeff(), 0);
  // The numeric factorization on one thread (cholmod_factorize) gives the same factor,
  // bit for bit, as the two-thread one.
  SparseCholesky serial;
  serial.min_parallel_factor_nonzeros = 1L << 40;
  serial.factor_lower(a.n, a.start.data(), a.rows.data(), a.values.data(), order.empty() ? nullptr : order.data());
  EXPECT_EQ(serial.factor_parts(), 1);
  EXPECT_EQ(serial.factor_nonzeros(), c.factor_nonzeros());
  Eigen::MatrixX3d Xs, Rs;
  serial.solve(B, Xs);
  serial.solve_reference(B, Rs);
  EXPECT_EQ((X - Xs).cwiseAbs().maxCoeff(), 0);
  EXPECT_EQ((R - Rs).cwiseAbs().maxCoeff(), 0);
  // A first set-up orders and factors in one call, the two overlapped: the same fill,
  // the same solution to round-off, from the fused solve and from the plain
  // substitutions on the assembled factor.
  SparseCholesky overlapped;
  overlapped.factor_lower(a.n, a.start.data(), a.rows.data(), a.values.data());
  if (SparseCholesky::backend().starts_with("cholmod")) {
    EXPECT_TRUE(overlapped.last_timings().overlapped);
    EXPECT_EQ(overlapped.factor_parts(), 2);
    EXPECT_EQ(overlapped.parallel_parts(), 2);
    EXPECT_EQ(overlapped.factor_nonzeros(), c.factor_nonzeros());
  }
  Eigen::MatrixX3d Xo, Ro;
  overlapped.solve(B, Xo);
  overlapped.solve_reference(B, Ro);
  EXPECT_LT(relative_error(Xo, X), 1e-12);
  EXPECT_LT(relative_error(Ro, X), 1e-12);
  // Its order, given back (as the deformer does for later constraint sets), gives the
  // same fill through the sequential path.
  std::vector<int> reused = overlapped.factor_order();
  if (!reused.empty()) {
    ASSERT_EQ(static_cast<int>(reused.size()), a.n);
    SparseCholesky again;
    again.factor_lower(a.n, a.start.data(), a.rows.data(), a.values.data(), reused.data());
    EXPECT_FALSE(again.last_timings().overlapped);
    EXPECT_EQ(again.factor_nonzeros(), c.factor_nonzeros());
    std::sort(reused.begin(), reused.end());
    for (int k = 0; k < a.n; ++k) ASSERT_EQ(reused[k], k) << "not a permutation";
  }
}

TEST(FusedSolve, ParallelFactorizationRejectsIndefinite) {
  // A grid large enough for the two-thread factorization, with negative diagonal
  // entries scattered over it (so in both subtrees): not positive definite.
  std::mt19937 rng(7);
  const int nx = 120, ny = 90, n = nx * ny;
  Eigen::SparseMatrix<double> A = laplacian(n, grid(nx, ny), rng);
  for (int i = 0; i < n; i += 97) A.coeffRef(i, i) = -1;
  A.makeCompressed();
  SparseCholesky c;
  c.min_parallel_factor_nonzeros = 0;
  EXPECT_THROW(c.factor(A), skelarap::SolverError);
  // And a positive definite one factors fine in the same object afterwards.
  const auto good = laplacian(n, grid(nx, ny), rng);
  c.factor(good);
  if (SparseCholesky::backend().starts_with("cholmod")) EXPECT_EQ(c.factor_parts(), 2);
  const Eigen::MatrixX3d B = random_rhs(n, rng);
  Eigen::MatrixX3d X, R;
  c.solve(B, X);
  c.solve_reference(B, R);
  EXPECT_LT(relative_error(X, R), 1e-12);
  EXPECT_LT((good * X - B).norm() / B.norm(), 1e-10);
}

INSTANTIATE_TEST_SUITE_P(Protocol, FusedSolveCapsule, ::testing::Values(16226, 70802));

TEST(FusedSolve, RelaxedSupernodesSolveAsFundamentalOnes) {
  // A triangulated grid in its natural (banded) order: each column's pattern is its
  // parent's (the next column's) shifted by one row, so the fundamental runs are narrow
  // and relaxed runs pad them with zeros: fewer runs, more stored entries, the same
  // solution. Then in a shuffled order (other trees, other runs).
  std::mt19937 rng(9);
  const int nx = 20, ny = 15, n = nx * ny;
  const auto A = laplacian(n, grid(nx, ny), rng);
  std::vector<int> natural(n);
  std::iota(natural.begin(), natural.end(), 0);
  const std::vector<int> orders[2] = {natural, shuffled(n, rng)};
  for (const std::vector<int>& order : orders) {
    const bool banded = &order == &orders[0];
    FusedCholeskySolve fundamental, relaxed;
    fundamental.relaxed_zero_fraction = 0;
    for (FusedCholeskySolve* f : {&fundamental, &relaxed}) {
      f->min_parallel_nonzeros = 0;
      set_from_eigen(*f, A, order);
      expect_solves(*f, A, rng, f == &relaxed ? "relaxed" : "fundamental");
    }
    EXPECT_EQ(fundamental.stored_entries(), fundamental.nonzeros());
    EXPECT_EQ(relaxed.nonzeros(), fundamental.nonzeros());
    if (banded) {
      EXPECT_GT(relaxed.stored_entries(), relaxed.nonzeros());
      EXPECT_LT(relaxed.supernodes(), fundamental.supernodes() / 2);
    }
    const Eigen::MatrixX3d B = random_rhs(n, rng);
    Eigen::MatrixX3d X, Y;
    fundamental.solve(B, X);
    relaxed.solve(B, Y);
    EXPECT_LT(relative_error(Y, X), 1e-13);
  }
}
