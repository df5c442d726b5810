// The deformer numbers the surface vertices and orders the faces its own way, for
// memory locality (detail/locality_order.h); the caller's numbering must not show: not
// in the results, not in the regions, not in the messages.
#include "test_util.h"

#include "detail/locality_order.h"

#include <skelarap/deformer.h>
#include <skelarap/errors.h>
#include <skelarap/shapes.h>
#include <skelarap/skeleton.h>
#include <skelarap/volume_regions.h>

#include <numeric>
#include <random>

using namespace skelarap;
using ::testing::HasSubstr;

namespace {

// The mesh with its vertices renumbered (new vertex k is old vertex old_of[k]) and its
// faces reordered (new face k is old face old_face[k]).
struct Shuffled {
  Mesh mesh;
  std::vector<int> old_of, new_of, old_face;
};
Shuffled shuffle(const Mesh& m, unsigned seed) {
  Shuffled s;
  std::mt19937 rng(seed);
  s.old_of.resize(static_cast<size_t>(m.V.rows()));
  std::iota(s.old_of.begin(), s.old_of.end(), 0);
  std::shuffle(s.old_of.begin(), s.old_of.end(), rng);
  s.new_of = detail::inverse_permutation(s.old_of);
  s.old_face.resize(static_cast<size_t>(m.F.rows()));
  std::iota(s.old_face.begin(), s.old_face.end(), 0);
  std::shuffle(s.old_face.begin(), s.old_face.end(), rng);
  s.mesh.V.resize(m.V.rows(), 3);
  for (Eigen::Index k = 0; k < m.V.rows(); ++k) s.mesh.V.row(k) = m.V.row(s.old_of[k]);
  s.mesh.F.resize(m.F.rows(), 3);
  for (Eigen::Index f = 0; f < m.F.rows(); ++f)
    for (int c = 0; c < 3; ++c) s.mesh.F(f, c) = s.new_of[m.F(s.old_face[f], c)];
  return s;
}

// The largest distance in `order` between the two ends of a mesh edge.
int largest_edge_span(const Mesh& m, const std::vector<int>& order) {
  const std::vector<int> at = detail::inverse_permutation(order);
  int span = 0;
  for (Eigen::Index f = 0; f < m.F.rows(); ++f)
    for (int c = 0; c < 3; ++c) span = std::max(span, std::abs(at[m.F(f, c)] - at[m.F(f, (c + 1) % 3)]));
  return span;
}

}  // namespace

TEST(LocalityOrder, IsAPermutationWithTheComponentsInTheOrderOfTheirSmallestVertex) {
  const Mesh a = make_icosphere(1, 1), b = make_box({3, 0, 0}, {4, 1, 1}, 2);
  // b's vertices first, a's after them, one loose vertex between: components {b}, {loose}, {a}.
  Mesh both;
  both.V.resize(a.V.rows() + b.V.rows() + 1, 3);
  both.V << b.V, Eigen::RowVector3d(9, 9, 9), a.V;
  const int a0 = static_cast<int>(b.V.rows()) + 1;
  both.F.resize(a.F.rows() + b.F.rows(), 3);
  both.F << (a.F.array() + a0).matrix(), b.F;  // the faces' order does not decide
  const std::vector<int> order = detail::locality_order(static_cast<int>(both.V.rows()), both.F);
  std::vector<int> sorted = order;
  std::sort(sorted.begin(), sorted.end());
  std::vector<int> identity(sorted.size());
  std::iota(identity.begin(), identity.end(), 0);
  ASSERT_EQ(sorted, identity);
  for (int k = 0; k < static_cast<int>(order.size()); ++k) {
    const int component = order[k] < a0 - 1 ? 0 : order[k] == a0 - 1 ? 1 : 2;
    const int expected = k < a0 - 1 ? 0 : k == a0 - 1 ? 1 : 2;
    EXPECT_EQ(component, expected) << "position " << k << ": vertex " << order[k];
  }
  EXPECT_EQ(detail::inverse_permutation(order)[order[5]], 5);
}

TEST(LocalityOrder, PutsNeighboursCloseWhateverTheInputNumbering) {
  // A capsule of 32 segments around: a breadth-first front is about a ring or two.
  const Mesh capsule = make_capsule(1, 8, 32, 64);
  const Shuffled s = shuffle(capsule, 3);
  const int n = static_cast<int>(capsule.V.rows());
  std::vector<int> identity(static_cast<size_t>(n));
  std::iota(identity.begin(), identity.end(), 0);
  EXPECT_GT(largest_edge_span(s.mesh, identity), n / 2);  // the shuffled numbering scatters them
  EXPECT_LE(largest_edge_span(s.mesh, detail::locality_order(n, s.mesh.F)), 4 * 32);
}

TEST(LocalityOrder, TheCallersVertexNumberingDoesNotChangeTheDeformation) {
  // The cactus with its branched skeleton, and the same mesh renumbered (vertices and
  // faces) at random:
  // every method gives the same shape vertex for vertex (to round-off: the sums run in
  // another order, METIS sees another graph), and the regions of the per-bone volume
  // are the caller's.
  const Mesh cactus = make_cactus(8);
  const Shuffled s = shuffle(cactus, 11);
  const SkeletonEdges edges = correlate_skeleton(cactus, cactus_skeleton());
  SkeletonEdges shuffled_edges = edges;
  for (SkeletonEdge& e : shuffled_edges.edges) e.vertex = s.new_of[e.vertex];
  shuffled_edges.mesh_fingerprint = mesh_fingerprint(s.mesh);  // (remapped by hand: now the renumbered mesh's)
  // Anchors: the bottom; handles: the top, moved.
  const double lo = cactus.V.col(2).minCoeff(), hi = cactus.V.col(2).maxCoeff();
  std::vector<int> constrained;
  for (int v = 0; v < cactus.vertex_count(); ++v)
    if (cactus.V(v, 2) <= lo + 0.1 * (hi - lo) || cactus.V(v, 2) >= hi - 0.1 * (hi - lo)) constrained.push_back(v);
  std::vector<int> shuffled_constrained;
  for (int v : constrained) shuffled_constrained.push_back(s.new_of[v]);
  Eigen::MatrixX3d targets(constrained.size(), 3);
  for (size_t k = 0; k < constrained.size(); ++k) {
    targets.row(static_cast<Eigen::Index>(k)) = cactus.V.row(constrained[k]);
    if (cactus.V(constrained[k], 2) > 0.5 * (lo + hi)) targets.row(static_cast<Eigen::Index>(k)) += Eigen::RowVector3d(0.4, 0, -0.2) * (hi - lo);
  }
  struct Case {
    const char* name;
    Method method;
    VolumeConstraint volume;
  };
  for (const Case& c : {Case{"lse", Method::Lse, VolumeConstraint::Off}, Case{"arap", Method::Arap, VolumeConstraint::Off},
                        Case{"arap --volume global", Method::Arap, VolumeConstraint::Global},
                        Case{"skeleton-arap", Method::SkeletonArap, VolumeConstraint::Off},
                        Case{"skeleton-arap --volume per-bone", Method::SkeletonArap, VolumeConstraint::PerBone}}) {
    SCOPED_TRACE(c.name);
    DeformOptions o;
    o.method = c.method;
    o.volume = c.volume;
    Deformer given(cactus, o, &edges), renumbered(s.mesh, o, &shuffled_edges);
    given.set_constraints(constrained);
    renumbered.set_constraints(shuffled_constrained);
    Eigen::MatrixX3d U, W;
    SolveOptions so;
    so.iterations = 10;
    const SolveReport a = given.solve(targets, U, so), b = renumbered.solve(targets, W, so);
    ASSERT_EQ(U.rows(), W.rows());
    double largest = 0;
    for (int v = 0; v < cactus.vertex_count(); ++v) largest = std::max(largest, (U.row(v) - W.row(s.new_of[v])).norm());
    EXPECT_LT(largest, 1e-9 * (hi - lo));
    EXPECT_LT(a.handle_error, 1e-9);
    EXPECT_LT(b.handle_error, 1e-9);
    EXPECT_NEAR(given.energy(U), renumbered.energy(W), 1e-9 * given.energy(U));
    // A warm start reads the caller's rows too: continuing from U and from W agrees.
    so.warm_start = true;
    given.solve(targets, U, so);
    renumbered.solve(targets, W, so);
    largest = 0;
    for (int v = 0; v < cactus.vertex_count(); ++v) largest = std::max(largest, (U.row(v) - W.row(s.new_of[v])).norm());
    EXPECT_LT(largest, 1e-9 * (hi - lo));
    if (c.volume == VolumeConstraint::PerBone) {
      const VolumeRegions direct = bone_volume_regions(cactus, edges);
      EXPECT_EQ(given.volume_regions().loop_vertex, direct.loop_vertex);
      EXPECT_EQ(given.volume_regions().face_region, direct.face_region);
      const std::vector<int>& shuffled_faces = renumbered.volume_regions().face_region;
      ASSERT_EQ(shuffled_faces.size(), direct.face_region.size());
      for (size_t f = 0; f < shuffled_faces.size(); ++f)  // each face in the region of its original
        EXPECT_EQ(shuffled_faces[f], direct.face_region[s.old_face[f]]) << "face " << f;
      const Eigen::VectorXd volumes = region_volumes(given.volume_regions(), U, cactus.F);
      const Eigen::VectorXd shuffled_volumes = region_volumes(renumbered.volume_regions(), W, s.mesh.F);
      ASSERT_EQ(volumes.size(), shuffled_volumes.size());
      EXPECT_LT((volumes - shuffled_volumes).cwiseAbs().maxCoeff(), 1e-9 * volumes.cwiseAbs().maxCoeff());
    }
  }
}

TEST(LocalityOrder, MessagesNameTheCallersVertices) {
  const Mesh capsule = make_capsule(1, 8, 16, 24);
  const Shuffled s = shuffle(capsule, 5);
  SkeletonEdges edges = correlate_skeleton(s.mesh, capsule_skeleton(8));
  ASSERT_FALSE(edges.edges.empty());
  edges.edges[3].weight = -1;
  DeformOptions o;
  o.method = Method::SkeletonArap;
  try {
    Deformer d(s.mesh, o, &edges);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("vertex " + std::to_string(edges.edges[3].vertex) + ")"));
  }
  Deformer d(s.mesh, DeformOptions{});
  d.set_constraints({7, 100});
  Eigen::MatrixX3d targets(2, 3), U;
  targets << 0, 0, 0, std::nan(""), 0, 0;
  try {
    d.solve(targets, U);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("constrained vertex 100 (row 1)"));
  }
}
