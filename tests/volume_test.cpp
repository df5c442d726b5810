#include "test_util.h"

#include <skelarap/deform.h>
#include <skelarap/errors.h>

#include <random>

using namespace skelarap;
using ::testing::HasSubstr;

namespace {
DeformOptions volume_options(Method m, double scale = 1.0) {
  DeformOptions o;
  o.method = m;
  o.volume = VolumeConstraint::Global;
  o.volume_scale = scale;
  return o;
}
}  // namespace

TEST(Volume, HeldAfterEveryIterationOnSeveralShapes) {
  const Mesh capsule = make_capsule(1, 8, 16, 24);
  for (const Mesh& m : {capsule, make_icosphere(1, 2), make_box({0, 0, 0}, {3, 1, 1}, 4)}) {
    const double rest = signed_volume(m.V, m.F);
    // Pull one end: the anchors are the lowest 10% along the longest axis.
    Eigen::Index axis;
    (m.V.colwise().maxCoeff() - m.V.colwise().minCoeff()).maxCoeff(&axis);
    const double lo = m.V.col(axis).minCoeff(), hi = m.V.col(axis).maxCoeff();
    std::vector<int> c;
    Eigen::MatrixX3d targets(0, 3);
    for (int i = 0; i < m.vertex_count(); ++i) {
      const double t = (m.V(i, axis) - lo) / (hi - lo);
      if (t > 0.1 && t < 0.9) continue;
      c.push_back(i);
      targets.conservativeResize(targets.rows() + 1, 3);
      const Eigen::RowVector3d pull = t > 0.5 ? Eigen::RowVector3d(0.5 * (hi - lo), 0.4 * (hi - lo), 0.3 * (hi - lo)) : Eigen::RowVector3d(0, 0, 0);
      targets.row(targets.rows() - 1) = m.V.row(i) + pull;
    }
    Deformer d(m, volume_options(Method::Arap));
    d.set_constraints(c);
    Eigen::MatrixX3d U;
    SolveOptions so;
    so.iterations = 1;
    for (int it = 0; it < 15; ++it) {
      d.solve(targets, U, so);
      so.warm_start = true;
      EXPECT_NEAR(signed_volume(U, m.F) / rest, 1.0, 1e-10) << "iteration " << it;
    }
  }
}

TEST(Volume, ScaleGivesThatMultipleOfTheVolume) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  for (double scale : {1.1, 0.9}) {
    const DeformResult r = deform(m, c, volume_options(Method::Arap, scale));
    EXPECT_NEAR(r.errors.volume / r.errors.volume_rest, scale, 1e-10);
    EXPECT_LT(r.errors.handle_error, 1e-9);
  }
}

TEST(Volume, KeepsMoreVolumeThanPlainArapOnTheBend) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  DeformOptions plain;
  const DeformResult a = deform(m, c, plain), v = deform(m, c, volume_options(Method::Arap));
  EXPECT_GT(a.errors.volume_error, 0.05);
  EXPECT_LT(v.errors.volume_error, 1e-10);
  EXPECT_TRUE(v.U.allFinite());
}

TEST(Volume, RigidMotionStaysRigid) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::rigid_motion_of_capsule_ends(m, 3, Eigen::RowVector3d(1, 2, 3));
  Deformer d(m, volume_options(Method::Arap));
  EXPECT_LT(test::max_distance(test::solve_to_convergence(d, c), c.expected), 1e-6 * bounding_box_diagonal(m.V));
}

TEST(Volume, OpenMeshIsRefusedWithAClearMessage) {
  const Mesh grid = make_grid(6);
  try {
    Deformer d(grid, volume_options(Method::Arap));
    FAIL() << "expected MeshError";
  } catch (const MeshError& e) {
    EXPECT_THAT(e.what(), HasSubstr("needs a closed mesh"));
    EXPECT_THAT(e.what(), HasSubstr("boundary edges"));
  }
  EXPECT_THROW(Deformer(make_icosphere(1, 1), volume_options(Method::Lse)), InvalidInput);
}

TEST(Volume, RandomDragsStayFiniteAndAtTheTarget) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  const double rest = signed_volume(m.V, m.F), diag = bounding_box_diagonal(m.V);
  Deformer d(m, volume_options(Method::Arap));
  d.set_constraints(c.vertices);
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::MatrixX3d U;
  SolveOptions so;
  so.iterations = 10;
  for (int drag = 0; drag < 50; ++drag) {
    Eigen::RowVector3d t(u(rng), u(rng), u(rng));
    t *= 0.5 * diag * std::abs(u(rng)) / std::max(1e-12, t.norm());
    Eigen::MatrixX3d targets = c.targets;
    for (size_t k = 0; k < c.vertices.size(); ++k)
      if (m.V(c.vertices[k], 2) > 4) targets.row(static_cast<Eigen::Index>(k)) = m.V.row(c.vertices[k]) + t;
    d.solve(targets, U, so);
    so.warm_start = true;
    ASSERT_TRUE(U.allFinite()) << "drag " << drag;
    EXPECT_NEAR(signed_volume(U, m.F) / rest, 1.0, 1e-10) << "drag " << drag;
  }
}
