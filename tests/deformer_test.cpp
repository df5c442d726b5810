#include "test_util.h"

#include "detail/edge_kernels.h"
#include "detail/ray_caster.h"

#include <skelarap/deform.h>
#include <skelarap/deformer.h>
#include <skelarap/errors.h>
#include <skelarap/metrics.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <cstring>
#include <random>
#include <sstream>
#include <thread>
#include <utility>

using namespace skelarap;
using ::testing::HasSubstr;

namespace {

struct NamedMesh {
  std::string name;
  Mesh mesh;
};

std::vector<NamedMesh> test_meshes() {
  return {{"capsule", make_capsule(1, 8, 16, 24)},
          {"icosphere", make_icosphere(1, 2)},
          {"box", make_box({0, 0, 0}, {2, 1, 1}, 4)}};
}

// A few anchors and a few handles on opposite ends of the mesh's longest axis.
std::vector<int> end_vertices(const Mesh& m) {
  Eigen::Index axis;
  (m.V.colwise().maxCoeff() - m.V.colwise().minCoeff()).maxCoeff(&axis);
  const double lo = m.V.col(axis).minCoeff(), hi = m.V.col(axis).maxCoeff();
  std::vector<int> v;
  for (int i = 0; i < m.vertex_count(); ++i)
    if (m.V(i, axis) <= lo + 0.15 * (hi - lo) || m.V(i, axis) >= hi - 0.15 * (hi - lo)) v.push_back(i);
  return v;
}

Eigen::MatrixX3d rows(const Eigen::MatrixX3d& V, const std::vector<int>& idx) {
  Eigen::MatrixX3d out(idx.size(), 3);
  for (size_t k = 0; k < idx.size(); ++k) out.row(static_cast<Eigen::Index>(k)) = V.row(idx[k]);
  return out;
}

DeformOptions with_method(Method m) {
  DeformOptions o;
  o.method = m;
  return o;
}

// A capsule, its skeleton's correlation and vertex 5 held where it is: the rest shape is
// then the exact answer of every method and option.
struct AnchoredAtRest {
  Mesh mesh;
  SkeletonEdges edges;
  ResolvedConstraints anchor;
};
AnchoredAtRest anchored_at_rest(int segments, int rings) {
  AnchoredAtRest a;
  a.mesh = make_capsule(1, 8, segments, rings);
  a.edges = correlate_skeleton(a.mesh, capsule_skeleton(8));
  a.anchor.vertices = {5};
  a.anchor.targets = a.mesh.V.row(5);
  return a;
}
// A deformer of it with options o (skeleton-arap on its edges), solved for `iterations`.
Eigen::MatrixX3d solved_at_rest(const AnchoredAtRest& a, const DeformOptions& o, int iterations,
                                std::vector<std::string>* warnings = nullptr) {
  Deformer d(a.mesh, o, o.method == Method::SkeletonArap ? &a.edges : nullptr);
  d.set_constraints(a.anchor.vertices);
  Eigen::MatrixX3d U;
  SolveOptions so;
  so.iterations = iterations;
  d.solve(a.anchor.targets, U, so);
  if (warnings) *warnings = d.warnings();
  return U;
}

}  // namespace

TEST(Deformer, UnmovedHandlesGiveTheRestMesh) {
  for (const auto& [name, m] : test_meshes())
    for (Method method : {Method::Lse, Method::Arap})
      for (GlobalStep step : {GlobalStep::Classical, GlobalStep::LeastSquares}) {
        DeformOptions o = with_method(method);
        o.global_step = step;
        Deformer d(m, o);
        const auto c = end_vertices(m);
        d.set_constraints(c);
        Eigen::MatrixX3d U;
        d.solve(rows(m.V, c), U);
        EXPECT_LT(test::max_distance(U, m.V), 1e-9 * bounding_box_diagonal(m.V)) << name << " " << to_string(method);
      }
}

TEST(Deformer, RigidMotionOfAllConstraintsMovesTheWholeMeshRigidly) {
  for (const auto& [name, m] : test_meshes()) {
    const Eigen::Matrix3d Q = test::random_rotation(7);
    const Eigen::RowVector3d t(0.3, -1.2, 2.0);
    const Eigen::MatrixX3d expected = (m.V * Q.transpose()).rowwise() + t;
    const auto c = end_vertices(m);
    Deformer d(m, with_method(Method::Arap));
    d.set_constraints(c);
    Eigen::MatrixX3d U;
    SolveOptions so;
    so.iterations = 2000;
    so.tolerance = 1e-14;
    const SolveReport r = d.solve(rows(expected, c), U, so);
    EXPECT_LT(test::max_distance(U, expected), 1e-6 * bounding_box_diagonal(m.V)) << name << " after " << r.iterations;
    EXPECT_LT(r.energy.back(), 1e-10) << name;
  }
}

// A solve capped at the iteration the tolerance would have stopped it at has converged
// too: the final energy is judged as each iterate's is. It said it had not, while the
// same solve allowed one more iteration said it had, on the very same shape.
TEST(Deformer, ASolveCappedWhereTheToleranceWouldStopItHasConverged) {
  const Mesh m = make_capsule(1, 8, 16, 32);
  const auto c = test::capsule_bend(m);
  for (int window : {0, 4}) {
    SCOPED_TRACE("anderson " + std::to_string(window));
    Deformer d(m);
    d.set_constraints(c.vertices);
    SolveOptions so;
    so.anderson_window = window;
    so.tolerance = 1e-3;
    so.iterations = 1000;
    Eigen::MatrixX3d stopped, capped;
    const SolveReport free_run = d.solve(c.targets, stopped, so);
    ASSERT_TRUE(free_run.converged);
    ASSERT_GT(free_run.iterations, 1);
    so.iterations = free_run.iterations;
    const SolveReport at_cap = d.solve(c.targets, capped, so);
    EXPECT_TRUE(at_cap.converged);
    EXPECT_EQ(at_cap.iterations, free_run.iterations);
    EXPECT_EQ(test::max_distance(capped, stopped), 0.0);
    so.iterations = free_run.iterations - 1;  // one short: not converged
    EXPECT_FALSE(d.solve(c.targets, capped, so).converged);
  }
}

// Surfaces that deform badly without a word said so nowhere: sliver triangles (their huge
// weights make edges the shape bends around), an unwelded seam (opened by the deformation),
// and a result turned inside out (the fold test sees no fold where a region turned whole).
TEST(Deformer, SliversSeamsAndAnInsideOutResultAreWarnedAbout) {
  const Mesh capsule = make_capsule(1, 8, 16, 32);
  const auto bend = test::capsule_bend(capsule);
  const auto warnings_of = [&](const Mesh& m) {
    Deformer d(m);
    d.set_constraints(bend.vertices);
    return ::testing::PrintToString(d.warnings());
  };
  EXPECT_THAT(warnings_of(capsule), Not(HasSubstr("cotangent weight")));
  EXPECT_THAT(warnings_of(capsule), Not(HasSubstr("at the position of another")));
  // A sliver: face 100 split in three at a point 1e-6 off the middle of its first side
  // (the surface unchanged, closed), the third (a, b, p) a sliver.
  Mesh sliver = capsule;
  const Eigen::Index f = 100, n = capsule.V.rows();
  const int a = capsule.F(f, 0), b = capsule.F(f, 1), c = capsule.F(f, 2), p = static_cast<int>(n);
  const Eigen::RowVector3d middle = 0.5 * (capsule.V.row(a) + capsule.V.row(b));
  sliver.V.conservativeResize(n + 1, 3);
  sliver.V.row(n) = middle + 1e-6 * (capsule.V.row(c) - middle);
  sliver.F.conservativeResize(capsule.F.rows() + 2, 3);
  sliver.F.row(f) << a, b, p;
  sliver.F.row(capsule.F.rows()) << b, c, p;
  sliver.F.row(capsule.F.rows() + 1) << c, a, p;
  EXPECT_THAT(warnings_of(sliver), HasSubstr("have cotangent weights above 1000"));
  // An unwelded seam: the faces of one vertex on one side use a copy of it.
  Mesh seam = capsule;
  const int v = capsule.F(f, 0);
  seam.V.conservativeResize(n + 1, 3);
  seam.V.row(n) = capsule.V.row(v);
  seam.F(f, 0) = static_cast<int>(n);
  const std::string seam_warnings = warnings_of(seam);
  EXPECT_THAT(seam_warnings, HasSubstr("1 vertex is at the position of another that no edge joins it to (vertex " +
                                       std::to_string(n) + " at vertex " + std::to_string(v) + "'s)"));
  // It stays through later constraint sets (the warnings of set_constraints start from it).
  Deformer twice(seam);
  twice.set_constraints(bend.vertices);
  twice.set_constraints(bend.vertices);
  EXPECT_THAT(::testing::PrintToString(twice.warnings()), HasSubstr("at the position of another"));
  // A thin tube bent into a U: ARAP's Laplace start mirrors most of its rings.
  const Mesh tube = make_capsule(0.01, 10, 16, 1000);
  std::vector<int> held;
  Eigen::MatrixX3d targets(0, 3);
  for (int w = 0; w < tube.vertex_count(); ++w)
    if (tube.V(w, 2) <= 0.49 || tube.V(w, 2) >= 9.51) {
      held.push_back(w);
      targets.conservativeResize(targets.rows() + 1, 3);
      targets.row(targets.rows() - 1) = tube.V.row(w) + (tube.V(w, 2) >= 9.51 ? Eigen::RowVector3d(3, 0, -9.5) : Eigen::RowVector3d::Zero());
    }
  ResolvedConstraints u_bend;
  u_bend.vertices = held;
  u_bend.targets = targets;
  u_bend.group.assign(held.size(), 0);
  u_bend.group_sizes = {static_cast<int>(held.size())};
  SolveOptions so;
  so.iterations = 30;
  const DeformResult r = deform(tube, u_bend, DeformOptions{}, so);
  ASSERT_LT(r.errors.volume, 0);
  EXPECT_THAT(::testing::PrintToString(r.warnings), HasSubstr("the result encloses a volume of the other sign"));
}

TEST(Deformer, APartExportedInsideOutIsWarnedAboutByEveryMethodAndTheVolumeConstraintRefusesIt) {
  // Its volume counts negative in the report's figures, whatever the method (the
  // skeleton's correlation says so for skeleton-ARAP). The volume constraint held the
  // sum: two capsules bent, one inside-out, lost 16% and 26% of their volumes with the
  // sum held to 3e-14; a mirrored pair, whose volumes cancel, was held to round-off.
  const Mesh capsule = make_capsule(1, 8, 16, 32);
  Mesh sphere = test::translated(make_icosphere(1, 2), Eigen::RowVector3d(5, 0, 4));
  sphere.F = sphere.F.rowwise().reverse().eval();
  const Mesh m = test::concatenate(capsule, sphere);
  const std::string named = "1 part of the mesh is inside-out (the part of vertex " + std::to_string(capsule.vertex_count());
  SolveOptions so;
  so.iterations = 2;
  const Skeleton s = capsule_skeleton(8);
  for (const Method method : {Method::Lse, Method::Arap, Method::SkeletonArap}) {
    const DeformResult r = deform(m, test::capsule_bend(m), with_method(method), so, &s);
    EXPECT_THAT(::testing::PrintToString(r.all_warnings()), HasSubstr(named)) << to_string(method);
  }
  Mesh mirrored = test::translated(capsule, Eigen::RowVector3d(5, 0, 0));
  mirrored.F = mirrored.F.rowwise().reverse().eval();
  for (const Mesh& two : {m, test::concatenate(capsule, mirrored)})
    for (const VolumeConstraint volume : {VolumeConstraint::Global, VolumeConstraint::PerBone}) {
      DeformOptions o = with_method(Method::SkeletonArap);
      o.volume = volume;
      try {
        deform(two, test::capsule_bend(two), o, so, &s);
        ADD_FAILURE() << "no MeshError for " << to_string(volume);
      } catch (const MeshError& e) {
        EXPECT_THAT(e.what(), HasSubstr("the volume constraint needs the mesh's parts to wind one way: " + named));
      }
    }
  SolveOptions one;
  one.iterations = 1;
  EXPECT_THAT(::testing::PrintToString(deform(capsule, test::capsule_bend(capsule), with_method(Method::Arap), one).all_warnings()),
              ::testing::Not(HasSubstr("inside-out")));
}

TEST(Deformer, LseTranslatesUnderATranslationButDoesNotRotate) {
  for (const auto& [name, m] : test_meshes()) {
    const auto c = end_vertices(m);
    Deformer d(m, with_method(Method::Lse));
    d.set_constraints(c);
    Eigen::MatrixX3d U;
    const Eigen::RowVector3d t(1.5, -2, 0.25);
    d.solve(rows(m.V, c).rowwise() + t, U);
    EXPECT_LT(test::max_distance(U, m.V.rowwise() + t), 1e-9 * bounding_box_diagonal(m.V)) << name;
    // The limit of linear Laplacian editing: its differential coordinates do not
    // rotate, so a rigid rotation of the constraints does not rotate the mesh.
    const Eigen::Matrix3d Q = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
    const Eigen::MatrixX3d rotated = m.V * Q.transpose();
    d.solve(rows(rotated, c), U);
    EXPECT_GT(test::max_distance(U, rotated), 1e-3 * bounding_box_diagonal(m.V)) << name;
  }
}

TEST(Deformer, ClassicalEnergyNeverIncreases) {
  for (const auto& [name, m] : test_meshes()) {
    const auto c = end_vertices(m);
    Deformer d(m, with_method(Method::Arap));
    d.set_constraints(c);
    // Move one end: a bend-like drag.
    Eigen::MatrixX3d targets = rows(m.V, c);
    const double diag = bounding_box_diagonal(m.V);
    for (size_t k = 0; k < c.size(); ++k)
      if (m.V.row(c[k]).sum() > m.V.colwise().mean().sum()) targets.row(static_cast<Eigen::Index>(k)) += Eigen::RowVector3d(0.3, 0.2, -0.2) * diag;
    Eigen::MatrixX3d U;
    SolveOptions so;
    so.iterations = 60;
    const SolveReport r = d.solve(targets, U, so);
    ASSERT_EQ(r.energy.size(), 61u);
    for (size_t k = 1; k < r.energy.size(); ++k)
      EXPECT_LE(r.energy[k], r.energy[k - 1] * (1 + 1e-12) + 1e-15) << name << " iteration " << k;
    EXPECT_LT(r.energy.back(), r.energy.front()) << name;
  }
}

TEST(Deformer, SoftConstraintEnergyNeverIncreasesAndHasTheConstraintTerm) {
  // With soft constraints the classical global step minimizes E + 2w² Σ_c |x_c − c|²
  // for the current rotations, so that sum is what cannot rise. The report gave E
  // alone, which rose under the plain scheme as the handles pulled the surface (172
  // rises in 200 iterations on the 1,794-vertex capsule bend at w = 0.1), and
  // Anderson's safeguard, comparing E alone, rejected a quarter of its steps.
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  for (double w : {0.1, 1.0, 10.0}) {
    DeformOptions o = with_method(Method::Arap);
    o.constraint_weight = w;
    Deformer d(m, o);
    d.set_constraints(c.vertices);
    Eigen::MatrixX3d U;
    SolveOptions so;
    so.iterations = 60;
    so.anderson_window = 0;
    const SolveReport r = d.solve(c.targets, U, so);
    ASSERT_EQ(r.energy.size(), 61u);
    for (size_t k = 1; k < r.energy.size(); ++k)
      EXPECT_LE(r.energy[k], r.energy[k - 1] * (1 + 1e-12)) << "w " << w << ", iteration " << k;
    EXPECT_GT(r.handle_error, 0) << w;  // soft: the handles are off their targets
    const double term = 2 * w * w * (rows(U, c.vertices) - c.targets).squaredNorm();
    EXPECT_GT(term, 1e-6 * r.energy.back()) << w;
    // energy() is E alone; the report's energy has the constraint term.
    EXPECT_NEAR(r.energy.back(), d.energy(U) + term, 1e-9 * r.energy.back()) << w;
  }
}

TEST(Deformer, ScalingTheProblemScalesTheResult) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  for (double s : {1e-3, 1e3}) {
    Mesh scaled{m.V * s, m.F};
    Deformer a(m, with_method(Method::Arap)), b(scaled, with_method(Method::Arap));
    a.set_constraints(c.vertices);
    b.set_constraints(c.vertices);
    Eigen::MatrixX3d Ua, Ub;
    a.solve(c.targets, Ua);
    b.solve(c.targets * s, Ub);
    EXPECT_LT(test::max_distance(Ua * s, Ub), 1e-8 * bounding_box_diagonal(scaled.V)) << s;
  }
}

TEST(Deformer, WarmStartContinuesTheIteration) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  Deformer d(m, with_method(Method::Arap));
  d.set_constraints(c.vertices);
  Eigen::MatrixX3d U20, U10;
  SolveOptions so;
  so.anderson_window = 0;  // the plain scheme: Anderson's history starts over with every solve
  so.iterations = 20;
  d.solve(c.targets, U20, so);
  so.iterations = 10;
  d.solve(c.targets, U10, so);
  so.warm_start = true;
  d.solve(c.targets, U10, so);
  EXPECT_LT(test::max_distance(U10, U20), 1e-10);
}

TEST(Deformer, PrecomputeThenSolveMatchesOneShot) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  SolveOptions so;
  so.iterations = 7;
  const DeformResult one_shot = deform(m, c, with_method(Method::Arap), so);
  Deformer d(m, with_method(Method::Arap));
  d.set_constraints(c.vertices);
  Eigen::MatrixX3d U;
  d.solve(c.targets, U, so);
  EXPECT_EQ(test::max_distance(U, one_shot.U), 0.0);
  EXPECT_EQ(one_shot.solve.iterations, 7);
}

TEST(Deformer, SoftConstraintsApproachTheTargetsAsTheWeightGrows) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  double previous = 1e300;
  for (double w : {0.1, 1.0, 10.0, 100.0}) {
    DeformOptions o = with_method(Method::Arap);
    o.global_step = GlobalStep::LeastSquares;
    o.constraint_weight = w;
    const DeformResult r = deform(m, c, o);
    EXPECT_GT(r.errors.handle_error, 0.0);
    EXPECT_LT(r.errors.handle_error, previous);
    previous = r.errors.handle_error;
  }
  EXPECT_LT(previous, 0.05);
}

// A soft anchor at its rest position: the rest shape is the exact answer of every
// method. The system's translations sit in an eigenvalue w² k / n, which round-off
// swamped: with w = 1e-6 the 2,530-vertex capsule came out 3.5 (LSE), 1.8 (ARAP) and 2.0
// (skeleton-ARAP) from rest, with w = 1e-4 1e-3 to 1e-4; each component is now moved so
// that its constrained nodes' centroid is on their targets', as the exact solution's is.
TEST(SoftConstraints, AWeakAnchorAtRestLeavesTheShapeAtRest) {
  const AnchoredAtRest capsule = anchored_at_rest(32, 64);
  struct Case {
    Method method;
    VolumeConstraint volume;
  };
  for (const Case& c : {Case{Method::Lse, VolumeConstraint::Off}, Case{Method::Arap, VolumeConstraint::Off},
                        Case{Method::Arap, VolumeConstraint::Global}, Case{Method::SkeletonArap, VolumeConstraint::Off},
                        Case{Method::SkeletonArap, VolumeConstraint::PerBone}})
    for (double w : {1e-6, 1e-4}) {
      DeformOptions o = with_method(c.method);
      o.constraint_weight = w;
      o.volume = c.volume;
      EXPECT_LT(test::max_distance(solved_at_rest(capsule, o, 5), capsule.mesh.V), 1e-7)
          << to_string(c.method) << " volume " << static_cast<int>(c.volume) << ", w " << w;
    }
  // Per bone on the branched cactus: its volume step took its gradients where the
  // translation's round-off had put the shape, in the regions' own frame, and its
  // directions carried that round-off too; with w = 1e-6 the shape came out 9e4 from rest
  // (found by fuzz/random_configurations.py's at-rest runs). Both are centred now.
  const Mesh cactus = make_cactus(6);
  DeformOptions o = with_method(Method::SkeletonArap);
  o.constraint_weight = 1e-6;
  o.volume = VolumeConstraint::PerBone;
  const SkeletonEdges cactus_edges = correlate_skeleton(cactus, cactus_skeleton());
  Deformer d(cactus, o, &cactus_edges);
  d.set_constraints({862, 1038, 1706});
  Eigen::MatrixX3d U;
  SolveOptions so;
  so.iterations = 5;
  d.solve(rows(cactus.V, {862, 1038, 1706}), U, so);
  EXPECT_LT(test::max_distance(U, cactus.V), 1e-7);
}

// The property the correction rests on, with handles that pull: the constrained
// vertices' centroid is on their targets' (the soft constraints' only translation).
TEST(SoftConstraints, TheConstrainedCentroidIsOnTheTargetsCentroid) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  for (GlobalStep step : {GlobalStep::Classical, GlobalStep::LeastSquares})
    for (double w : {1e-3, 0.1, 10.0}) {
      DeformOptions o = with_method(Method::Arap);
      o.constraint_weight = w;
      o.global_step = step;
      const DeformResult r = deform(m, c, o);
      const Eigen::RowVector3d off = rows(r.U, c.vertices).colwise().mean() - c.targets.colwise().mean();
      EXPECT_LT(off.norm(), 1e-9) << "w " << w;
      EXPECT_GT(r.errors.handle_error, 1e-3) << "w " << w;  // soft: the handles are off their targets
    }
}

// When the spread of the weights is beyond double precision even so, the factorization
// fails; every part of the mesh is held by then, so the message says it is round-off
// and what to change (it asked "is every part of the mesh constrained?", which it was).
TEST(SoftConstraints, ASystemSingularToRoundOffIsSaidToBeSoWithWhatToChange) {
  const AnchoredAtRest capsule = anchored_at_rest(12, 20);
  int refused = 0;
  for (GlobalStep step : {GlobalStep::Classical, GlobalStep::LeastSquares})
    for (double lambda : {1e2, 1e3, 1e4, 1e5, 1e6})
      for (double w : {1e-6, 1e-4}) {
        DeformOptions o = with_method(Method::SkeletonArap);
        o.constraint_weight = w;
        o.skeleton_weight = lambda;
        o.global_step = step;
        const std::string what = "lambda " + std::to_string(lambda) + ", w " + std::to_string(w);
        try {
          const Eigen::MatrixX3d U = solved_at_rest(capsule, o, 2);
          // Solved: at rest. (The least-squares form's normal equations square the
          // spread, and from lambda 1e5 its solve is off by a bone radius and more even
          // with hard constraints: docs/methods.md, Methods and options.)
          if (step == GlobalStep::Classical || lambda <= 1e3) EXPECT_LT(test::max_distance(U, capsule.mesh.V), 1e-5) << what;
        } catch (const SolverError& e) {
          ++refused;
          EXPECT_THAT(e.what(), HasSubstr("singular to round-off (every part of the mesh is held")) << what;
          EXPECT_THAT(e.what(), HasSubstr("raise the constraint weight (or use hard constraints, weight 0), lower the "
                                          "skeleton weight, fan normalization or axis weight"))
              << what;
          EXPECT_THAT(e.what(), ::testing::Not(HasSubstr("is every part of the mesh constrained"))) << what;
          if (step == GlobalStep::LeastSquares && std::string(e.what()).find("least-squares system") != std::string::npos)
            EXPECT_THAT(e.what(), HasSubstr("or use the classical global step with the Laplace initial guess")) << what;
        }
      }
  // Session 44's build refused 9 of the 20 (the classical step at lambda 1e3 with w 1e-6
  // and at 1e6, the least-squares one from 1e3 to 1e5; round-off decides which, and the
  // classical step solved lambda 1e4 and 1e5): the message above is checked on those.
  EXPECT_GE(refused, 1);
}

// The least-squares form's normal equations square the weights' spread: with a skeleton
// weight of 1e5 the capsule anchored at rest (hard constraints) came out 0.65 from rest,
// 6.3 at 1e6, without a word. Its set-up now solves for the rest shape as a check, and
// refines each solve as many times as bring that back to round-off (session 46: before,
// 1e5 came out 0.65 off and was warned about); where refinement cannot (1e6 here: the
// first step does not halve the error) it warns. At the default weight it does neither.
TEST(LeastSquaresForm, AnInaccurateSolveIsRefinedOrWarnedAbout) {
  const AnchoredAtRest capsule = anchored_at_rest(12, 20);
  const std::string warning = "the least-squares form's solve is off by up to ";
  for (double lambda : {1.0, 1e5, 1e6}) {
    SCOPED_TRACE(lambda);
    DeformOptions o = with_method(Method::SkeletonArap);
    o.skeleton_weight = lambda;
    o.global_step = GlobalStep::LeastSquares;
    std::vector<std::string> w;
    const double off = test::max_distance(solved_at_rest(capsule, o, SolveOptions{}.iterations, &w), capsule.mesh.V);
    const bool warned = std::any_of(w.begin(), w.end(), [&](const std::string& s) { return s.find(warning) != std::string::npos; });
    Deformer d(capsule.mesh, o, &capsule.edges);
    d.set_constraints(capsule.anchor.vertices);
    if (lambda == 1.0) {
      EXPECT_LT(off, 1e-9);
      EXPECT_FALSE(warned);
      EXPECT_EQ(d.least_squares_refinements(), 0);
    } else if (lambda == 1e5) {
      EXPECT_LT(off, 1e-7);  // 4e-9: refined
      EXPECT_FALSE(warned);
      EXPECT_GE(d.least_squares_refinements(), 1);
    } else {
      EXPECT_GT(off, 0.1);  // what the warning is for
      EXPECT_TRUE(warned);
      for (const std::string& s : w)
        if (s.find(warning) != std::string::npos) {
          EXPECT_THAT(s, HasSubstr("lower the skeleton weight, fan normalization or axis weight, or use the classical global step"));
        }
    }
    // The classical step solves the same weights to within 3e-7, unrefined.
    o.global_step = GlobalStep::Classical;
    EXPECT_LT(test::max_distance(solved_at_rest(capsule, o, SolveOptions{}.iterations, &w), capsule.mesh.V), 1e-6);
    for (const std::string& s : w) EXPECT_THAT(s, ::testing::Not(HasSubstr(warning)));
    EXPECT_EQ(Deformer(capsule.mesh, o, &capsule.edges).least_squares_refinements(), 0);
  }
}

// Moved far, the least-squares form's round-off grew with the coordinates: every 7th
// vertex held at rest and all translated 1e4 sizes away, skeleton-ARAP with λ = 100 came
// out 1.6e-9 of the size off and soft LSE (W = 0.01) 1.5e-8 (the fuzz found 6e-4 at 170
// sizes with a fan normalization of 100 and an axis weight of 5 as well). It now solves
// for the positions less the targets' mean: 2e-12 of the size for both, about an ulp of
// coordinates of 1e5.
TEST(LeastSquaresForm, AShapeMovedFarIsSolvedAsWellAsAtHome) {
  const AnchoredAtRest capsule = anchored_at_rest(12, 20);
  const double size = bounding_box_diagonal(capsule.mesh.V);
  const Eigen::RowVector3d shift = Eigen::RowVector3d(0.6, -0.7, 0.4) * 1e4 * size;
  std::vector<int> held;
  for (int v = 0; v < capsule.mesh.vertex_count(); v += 7) held.push_back(v);
  DeformOptions lse = with_method(Method::Lse), skeleton = with_method(Method::SkeletonArap), soft = lse;
  skeleton.skeleton_weight = 100;
  skeleton.global_step = GlobalStep::LeastSquares;
  soft.constraint_weight = 1e-2;
  for (const DeformOptions* o : {&lse, &skeleton, &soft}) {
    Deformer d(capsule.mesh, *o, o->method == Method::SkeletonArap ? &capsule.edges : nullptr);
    d.set_constraints(held);
    Eigen::MatrixX3d U;
    SolveOptions so;
    so.iterations = 3;
    d.solve(rows(capsule.mesh.V, held).rowwise() + shift, U, so);
    EXPECT_LT(test::max_distance(U, capsule.mesh.V.rowwise() + shift), 1e-10 * size)
        << to_string(o->method) << ", soft weight " << o->constraint_weight;
  }
  // A part that follows another is held at rest inside the solve: the shift is per part
  // (one for the whole, the mean of targets far and at home, left the fuzz's capsule
  // following a held sphere 7e-4 of the size off).
  Mesh both = capsule.mesh;
  const Mesh sphere = make_icosphere(0.3, 1);
  both.V.conservativeResize(capsule.mesh.V.rows() + sphere.V.rows(), 3);
  both.V.bottomRows(sphere.V.rows()) = sphere.V.rowwise() + Eigen::RowVector3d(0, 2, 4);
  both.F.conservativeResize(capsule.mesh.F.rows() + sphere.F.rows(), 3);
  both.F.bottomRows(sphere.F.rows()) = sphere.F.array() + capsule.mesh.vertex_count();
  const std::vector<int> on_sphere = {capsule.mesh.vertex_count() + 3};
  for (const DeformOptions* o : {&lse, &soft}) {
    Deformer d(both, *o);
    d.set_constraints(on_sphere);
    Eigen::MatrixX3d U;
    d.solve(rows(both.V, on_sphere).rowwise() + shift, U);
    EXPECT_LT(test::max_distance(U, both.V.rowwise() + shift), 1e-10 * size) << "soft weight " << o->constraint_weight;
  }
}

TEST(Deformer, ComponentWithoutConstraintFollowsOrIsAnErrorNamingIt) {
  Mesh a = make_box({0, 0, 0}, {1, 1, 1}, 2), b = make_icosphere(0.5, 1);
  Mesh both;
  both.V.resize(a.V.rows() + b.V.rows(), 3);
  both.V << a.V, (b.V.rowwise() + Eigen::RowVector3d(5, 0, 0));
  both.F.resize(a.F.rows() + b.F.rows(), 3);
  both.F << a.F, (b.F.array() + static_cast<int>(a.V.rows())).matrix();
  DeformOptions refuse = with_method(Method::Arap);
  refuse.free_components = FreeComponents::Error;
  Deformer d(both, refuse);
  try {
    d.set_constraints({0, 1, 2});
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("component 1"));
    EXPECT_THAT(e.what(), HasSubstr("including vertex " + std::to_string(a.V.rows())));
    EXPECT_THAT(e.what(), HasSubstr("--free-components follow"));  // the option that lets it follow
  }
  // By default the sphere follows the box: translating every box vertex translates it.
  Deformer follow(both, with_method(Method::Arap));
  std::vector<int> box_vertices(static_cast<size_t>(a.V.rows()));
  std::iota(box_vertices.begin(), box_vertices.end(), 0);
  follow.set_constraints(box_vertices);
  ASSERT_EQ(follow.warnings().size(), 1u);
  EXPECT_THAT(follow.warnings()[0], HasSubstr("component 1"));
  const Eigen::RowVector3d shift(0.5, -2, 3);
  Eigen::MatrixX3d moved_box = a.V.rowwise() + shift, followed;
  follow.solve(moved_box, followed);
  EXPECT_LT((followed - (both.V.rowwise() + shift)).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_THROW(follow.solve(Eigen::MatrixX3d::Zero(3, 3), followed), InvalidInput);  // the targets are the box's alone
  // Constraining both components works; unreferenced vertices are left where they are.
  Mesh with_loose = both;
  with_loose.V.conservativeResize(both.V.rows() + 1, 3);
  with_loose.V.row(both.V.rows()) << 9, 9, 9;
  Deformer e(with_loose, with_method(Method::Arap));
  e.set_constraints({0, static_cast<int>(a.V.rows())});
  Eigen::MatrixX3d U;
  Eigen::MatrixX3d targets(2, 3);
  targets << 0, 0, 1, 5, 0, 1.5;
  e.solve(targets, U);
  EXPECT_TRUE(U.allFinite());
  EXPECT_EQ(U.row(both.V.rows()), Eigen::RowVector3d(9, 9, 9));
}

TEST(Deformer, ARefusedConstraintSetLeavesThePreviousOneInPlace) {
  // A box and a sphere apart; the sphere has no constrained vertex in the second set,
  // which free components = error refuses. The deformer keeps the first set and its
  // factor (it used to keep the new vertices with the old factor, and solve() read past
  // the end of its arrays).
  Mesh a = make_box({0, 0, 0}, {1, 1, 1}, 2), b = make_icosphere(0.5, 1);
  const int na = static_cast<int>(a.V.rows());
  Mesh both;
  both.V.resize(a.V.rows() + b.V.rows(), 3);
  both.V << a.V, (b.V.rowwise() + Eigen::RowVector3d(5, 0, 0));
  both.F.resize(a.F.rows() + b.F.rows(), 3);
  both.F << a.F, (b.F.array() + na).matrix();
  DeformOptions refuse = with_method(Method::Arap);
  refuse.free_components = FreeComponents::Error;
  Deformer d(both, refuse);
  const std::vector<int> first = {0, 1, na, na + 1};
  d.set_constraints(first);
  Eigen::MatrixX3d targets = rows(both.V, first), before, after;
  targets.row(2) += Eigen::RowVector3d(0, 0, 0.3);
  d.solve(targets, before);
  EXPECT_THROW(d.set_constraints({0, 5, 9}), InvalidInput);
  EXPECT_THROW(d.solve(Eigen::MatrixX3d::Zero(3, 3), after), InvalidInput);  // the refused set's targets
  d.solve(targets, after);
  EXPECT_EQ(before, after);
}

TEST(Deformer, ManyFreeComponentsAreSummedUpInTheWarnings) {
  // A triangle soup (every triangle its own component, as an unwelded OBJ): the first
  // few free components are named, the rest summed up in one warning with a hint.
  const Mesh welded = make_icosphere(1, 1);
  Mesh soup;
  soup.V.resize(3 * welded.F.rows(), 3);
  soup.F.resize(welded.F.rows(), 3);
  for (Eigen::Index f = 0; f < welded.F.rows(); ++f)
    for (int c = 0; c < 3; ++c) {
      soup.V.row(3 * f + c) = welded.V.row(welded.F(f, c));
      soup.F(f, c) = static_cast<int>(3 * f + c);
    }
  Deformer d(soup, with_method(Method::Arap));
  d.set_constraints({0, 1, 2});
  const int free = static_cast<int>(welded.F.rows()) - 1;
  ASSERT_EQ(d.warnings().size(), 10u);
  // First the surface's: its corners are cut apart everywhere (an unwelded mesh).
  EXPECT_THAT(d.warnings()[0], HasSubstr("vertices are at the position of another that no edge joins it to"));
  EXPECT_THAT(d.warnings()[1], HasSubstr("component 1 of the mesh (3 vertices, including vertex 3)"));
  EXPECT_THAT(d.warnings()[9], HasSubstr("and " + std::to_string(free - 8) + " more connected components (" +
                                         std::to_string(3 * (free - 8)) + " vertices)"));
  EXPECT_THAT(d.warnings()[9], HasSubstr("is the mesh unwelded"));
  Eigen::MatrixX3d U;
  const Eigen::RowVector3d shift(0, 0, 1);
  d.solve(rows(soup.V, {0, 1, 2}).rowwise() + shift, U);
  EXPECT_LT((U - (soup.V.rowwise() + shift)).cwiseAbs().maxCoeff(), 1e-12);  // all follow the translation
}

TEST(Deformer, TheSolvesPartsAreEvenOnAMeshOfTwoPartsOfDifferentSizes) {
  // The parallel solve waits for its larger part. With two capsules side by side (a
  // body and its clothes, say) the larger was split in halves and the smaller added to
  // one of them: parts 0.63 : 1 for 16,802 + 6,082 vertices (0.87 : 1 now). With the
  // smaller at 60% of the larger, weighed in the split, METIS's first separator cut off
  // a cap's tip and the even one was refused for being more than twice its size: 0.63
  // : 1 (0.84 : 1 now, with METIS 5.1.0 from Debian 12). top_separator in
  // sparse_cholesky.cpp.
  for (auto [segments, rings] : {std::pair{64, 64}, {64, 128}}) {
    const Mesh a = make_capsule(1, 8, 96, 128), b = make_capsule(1, 8, segments, rings);
    Mesh both{Eigen::MatrixX3d(a.V.rows() + b.V.rows(), 3), Eigen::MatrixX3i(a.F.rows() + b.F.rows(), 3)};
    both.V << a.V, b.V.rowwise() + Eigen::RowVector3d(3, 0, 0);
    both.F << a.F, b.F.array() + static_cast<int>(a.V.rows());
    std::vector<int> constrained;
    for (int v = 0; v < both.V.rows(); ++v)
      if (both.V(v, 2) < 0 || both.V(v, 2) > 8) constrained.push_back(v);
    Deformer d(both, DeformOptions{});
    d.set_constraints(constrained);
    const std::array<long, 3> parts = d.solve_part_entries();
    SCOPED_TRACE(std::to_string(a.V.rows()) + " + " + std::to_string(b.V.rows()) + " vertices");
    ASSERT_EQ(d.solve_parts(), 2);
    EXPECT_GE(static_cast<double>(std::min(parts[0], parts[1])) / std::max(parts[0], parts[1]), 0.8)
        << parts[0] << " : " << parts[1] << " (top " << parts[2] << ")";
  }
}

TEST(NearestPoints, MatchesTheBruteForceScanTiesAndFarOffsetsIncluded) {
  // The free parts' drivers come from this BVH query: it must pick exactly what a scan
  // of every candidate picks, ties by index, also where floats round (a mesh 1e7 away).
  std::mt19937 random(7);
  std::uniform_real_distribution<double> unit(-1, 1);
  for (const double offset : {0.0, 1e7}) {
    Eigen::MatrixX3d points(600, 3);
    for (Eigen::Index i = 0; i < points.rows(); ++i)
      if (i < 300)  // a lattice: many exactly equal distances
        points.row(i) = Eigen::RowVector3d(double(i % 10), double(i / 10 % 10), double(i / 100)) * 0.25;
      else
        points.row(i) = Eigen::RowVector3d(unit(random), unit(random), unit(random));
    points.array() += offset;
    std::vector<int> subset;
    for (int i = 0; i < points.rows(); i += 2) subset.push_back(i);  // every other row is a candidate
    const detail::NearestPoints nearest(points, subset);
    for (int trial = 0; trial < 200; ++trial) {
      // Lattice points and midpoints (ties), and random points near and far.
      Eigen::Vector3d q = trial % 2 ? Eigen::Vector3d(0.125 * (trial % 20), 0.25 * (trial % 7), 0.5)
                                    : Eigen::Vector3d(3 * unit(random), 3 * unit(random), 3 * unit(random));
      q.array() += offset;
      for (const std::size_t k : {std::size_t{1}, std::size_t{7}, std::size_t{32}, std::size_t{400}}) {
        std::vector<std::pair<double, int>> all;
        for (int row : subset) all.emplace_back((points.row(row).transpose() - q).squaredNorm(), row);
        std::sort(all.begin(), all.end());
        std::vector<int> expected;
        for (std::size_t j = 0; j < std::min(k, all.size()); ++j) expected.push_back(all[j].second);
        ASSERT_EQ(nearest.nearest(q, k), expected) << "offset " << offset << ", trial " << trial << ", k " << k;
      }
    }
  }
}

TEST(Deformer, BadConstraintIndicesAreRefused) {
  const Mesh m = make_icosphere(1, 1);
  Deformer d(m);
  EXPECT_THROW(d.set_constraints({}), InvalidInput);
  EXPECT_THROW(d.set_constraints({0, 1000}), InvalidInput);
  EXPECT_THROW(d.set_constraints({3, 3}), InvalidInput);
  d.set_constraints({0});
  Eigen::MatrixX3d U, wrong(2, 3);
  EXPECT_THROW(d.solve(wrong, U), InvalidInput);
  Eigen::MatrixX3d nan_target(1, 3);
  nan_target << std::nan(""), 0, 0;
  EXPECT_THROW(d.solve(nan_target, U), InvalidInput);
}

TEST(Deformer, EnergyRefusesPositionsOfAnotherMesh) {
  const Mesh m = make_icosphere(1, 2);
  Deformer d(m, with_method(Method::Arap));
  EXPECT_LT(d.energy(m.V), 1e-12);  // the rest shape
  EXPECT_THAT([&] { d.energy(Eigen::MatrixX3d::Zero(3, 3)); },
              ::testing::ThrowsMessage<InvalidInput>(HasSubstr("expected positions of 162 vertices, got 3")));
}

TEST(Deformer, BadWeightsAreRefusedNamingTheOption) {
  const Mesh m = make_icosphere(1, 1);
  auto message = [&](DeformOptions o) {
    try {
      Deformer d(m, o);
    } catch (const InvalidInput& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  DeformOptions o;
  o.skeleton_weight = 0;
  EXPECT_THAT(message(o), HasSubstr("skeleton weight"));
  o = {};
  o.axis_weight = -1;
  EXPECT_THAT(message(o), HasSubstr("axis weight"));
  o.axis_weight = std::nan("");
  EXPECT_THAT(message(o), HasSubstr("axis weight"));
  o = {};
  o.constraint_weight = std::numeric_limits<double>::infinity();
  EXPECT_THAT(message(o), HasSubstr("constraint weight"));
  // Finite but beyond what the factorization can hold: w² = 1e616 overflows, 1e-600
  // vanishes. Refused up front, not left to a pivot failure deep in the solver.
  for (double w : {1e308, 1e-300, 2e6, 5e-7}) {
    o.constraint_weight = w;
    EXPECT_THAT(message(o), HasSubstr("outside [1e-6, 1e6]")) << w;
  }
  // The skeleton's factors too (a skeleton weight of 1e16 failed in the factorization
  // with a message about constraints; an axis weight of 1e14 gave a wrong shape).
  const auto printed = [](double w) { return (std::ostringstream() << w).str(); };  // as the message prints it
  for (double w : {1e16, 2e6, 5e-7}) {
    o = {};
    o.skeleton_weight = w;
    EXPECT_THAT(message(o), HasSubstr("the skeleton weight " + printed(w) + " is outside [1e-6, 1e6]"));
    o = {};
    o.axis_weight = w;
    EXPECT_THAT(message(o), HasSubstr("the axis weight " + printed(w) + " is outside [1e-6, 1e6]"));
    o = {};
    o.fan_normalization = w;
    EXPECT_THAT(message(o), HasSubstr("the fan normalization " + printed(w) + " is outside [1e-6, 1e6]"));
  }
  o = {};
  o.volume_scale = 1e300;  // gave non-finite positions with --volume global
  EXPECT_THAT(message(o), HasSubstr("the volume scale 1e+300 is outside [1e-6, 1e6]"));
  o = {};
  o.axis_weight = 0, o.fan_normalization = 0, o.skeleton_weight = 1e6, o.volume_scale = 1e6;
  EXPECT_EQ(message(o), "no error");
}

TEST(Deformer, DegenerateTrianglesStayFinite) {
  // A capsule with a few vertices collapsed onto their neighbours: zero-area triangles.
  Mesh m = make_capsule(1, 8, 16, 24);
  for (int v : {40, 80, 120}) m.V.row(v) = m.V.row(v + 1);
  const auto c = test::capsule_bend(m);
  for (Method method : {Method::Lse, Method::Arap}) {
    const DeformResult r = deform(m, c, with_method(method));
    EXPECT_TRUE(r.U.allFinite());
    EXPECT_LT(r.errors.handle_error, 1e-9);
  }
}

TEST(Deformer, CapsuleBendOfTheProtocolBends) {
  SKELARAP_SHARED_MESH(m, "bench/meshes/capsule_1794.off");
  const auto c = resolve_constraints(read_constraints(test::shared_dir() / "bench/capsule_bend.constraints.json"), m.V);
  for (Method method : {Method::Lse, Method::Arap}) {
    SolveOptions so;
    so.iterations = 30;
    const DeformResult r = deform(m, c, with_method(method), so);
    EXPECT_TRUE(r.U.allFinite());
    EXPECT_LT(r.errors.handle_error, 1e-9);
    EXPECT_TRUE(std::isfinite(r.errors.volume_error));
    EXPECT_TRUE(std::isfinite(r.errors.edge_error));
    EXPECT_LT(r.errors.volume_error, 0.5);
    // The top moved by (5, 0, -3): its highest point is near z = 6 now.
    EXPECT_GT(r.U.col(0).maxCoeff(), 4.5);
    if (method == Method::Arap) EXPECT_LT(r.errors.edge_error, 0.15);
  }
}

TEST(Deformer, PropertiesHoldOnRealMeshes) {
  // The paper's models with their experiment constraints (data/). (The rigid-motion
  // property is checked on procedural meshes: with constraints only at the far ends
  // of these models, the LSE start needs thousands of iterations to turn.)
  for (const char* name : {"cactus", "horse"}) {
    const auto mesh_path = test::shared_dir() / (std::string("meshes/") + (name == std::string("cactus") ? "cactus.off" : "horse_tri.off"));
    if (!std::filesystem::exists(mesh_path)) GTEST_SKIP() << "missing " << mesh_path;
    const Mesh m = read_mesh(mesh_path).mesh;
    const auto c = resolve_constraints(
        read_constraints(std::filesystem::path(SKELARAP_SOURCE_DIR) / "data" / (std::string(name) + ".constraints.json")), m.V);
    const double diag = bounding_box_diagonal(m.V);
    Eigen::MatrixX3d U;
    {  // unmoved handles give the rest mesh
      Deformer d(m, with_method(Method::Arap));
      d.set_constraints(c.vertices);
      d.solve(rows(m.V, c.vertices), U);
      EXPECT_LT(test::max_distance(U, m.V), 1e-9 * diag) << name;
    }
    {  // LSE translates under a translation
      Deformer d(m, with_method(Method::Lse));
      d.set_constraints(c.vertices);
      const Eigen::RowVector3d t(0.1, 0.2, -0.3);
      d.solve(rows(m.V, c.vertices).rowwise() + t * diag, U);
      EXPECT_LT(test::max_distance(U, m.V.rowwise() + t * diag), 1e-9 * diag) << name;
    }
  }
}

TEST(InitialGuess, LaplaceStartSolvesTheFreeRowsOfLxEqualsLp) {
  // Zero iterations return the start: with the default start, the free rows of
  // L x = L p hold exactly (naive Laplacian editing under the constraints).
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  SolveOptions so;
  so.iterations = 0;
  const DeformResult r = deform(m, c, DeformOptions{}, so);
  const Eigen::SparseMatrix<double> L = graph_laplacian(m.vertex_count(), edge_weights(m, Weighting::Cotangent));
  const Eigen::MatrixX3d residual = L * r.U - L * m.V;
  std::vector<char> constrained(m.vertex_count(), 0);
  for (int v : c.vertices) constrained[v] = 1;
  double worst = 0;
  for (int i = 0; i < m.vertex_count(); ++i)
    if (!constrained[i]) worst = std::max(worst, residual.row(i).norm());
  EXPECT_LT(worst, 1e-9);
  EXPECT_GT(test::max_distance(r.U, m.V), 1.0);  // it did move the handles' side
}

TEST(InitialGuess, LseStartIsTheLseSolution) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  SolveOptions so;
  so.iterations = 0;
  DeformOptions lse_start;
  lse_start.initial_guess = InitialGuess::Lse;
  DeformOptions lse;
  lse.method = Method::Lse;
  const DeformResult a = deform(m, c, lse_start, so), b = deform(m, c, lse, so);
  EXPECT_LT(test::max_distance(a.U, b.U), 1e-9);
  const DeformResult laplace = deform(m, c, DeformOptions{}, so);
  EXPECT_GT(test::max_distance(a.U, laplace.U), 1e-3);  // the two starts differ
  EXPECT_EQ(parse_initial_guess("lse"), InitialGuess::Lse);
  EXPECT_THROW(parse_initial_guess("rest"), InvalidInput);
}

TEST(Deformer, ChangingTheConstraintsMatchesAFreshDeformer) {
  // The second constraint set reuses the fill-reducing order of the first (restricted
  // to its free nodes); the result must be that of a deformer set up for it alone.
  const Mesh m = make_capsule(1, 8, 32, 64);
  const auto bend = test::capsule_bend(m);
  std::vector<int> fewer;  // only the lower half of the anchors, and every handle
  Eigen::MatrixX3d targets(0, 3);
  for (size_t k = 0; k < bend.vertices.size(); ++k) {
    const int v = bend.vertices[k];
    if (m.V(v, 2) > 4 || m.V(v, 2) < -0.5) {
      fewer.push_back(v);
      targets.conservativeResize(targets.rows() + 1, 3);
      targets.row(targets.rows() - 1) = bend.targets.row(static_cast<Eigen::Index>(k));
    }
  }
  SolveOptions so;
  so.iterations = 20;
  Deformer reused(m);
  reused.set_constraints(bend.vertices);
  Eigen::MatrixX3d U;
  reused.solve(bend.targets, U, so);
  reused.set_constraints(fewer);
  reused.solve(targets, U, so);
  Deformer fresh(m);
  fresh.set_constraints(fewer);
  Eigen::MatrixX3d V;
  fresh.solve(targets, V, so);
  EXPECT_LT(test::max_distance(U, V), 1e-8 * bounding_box_diagonal(m.V));
  // The other way: the first set orders only its free nodes; a second set with fewer
  // free nodes restricts that order, one that frees more orders every node.
  Deformer subset(m);
  subset.set_constraints(fewer);
  subset.solve(targets, U, so);
  subset.set_constraints(bend.vertices);  // its free nodes are among the first set's
  subset.solve(bend.targets, U, so);
  Deformer fresh_bend(m);
  fresh_bend.set_constraints(bend.vertices);
  fresh_bend.solve(bend.targets, V, so);
  EXPECT_LT(test::max_distance(U, V), 1e-8 * bounding_box_diagonal(m.V));
  subset.set_constraints(fewer);
  subset.solve(targets, U, so);
  fresh.solve(targets, V, so);
  EXPECT_LT(test::max_distance(U, V), 1e-8 * bounding_box_diagonal(m.V));
}

// The local step's covariance pass (detail/edge_kernels.h; the AVX2+FMA build of the loop
// on CPUs that have it) against the sums written out with Eigen, on a random graph, for a
// range of nodes that does not start at 0.
TEST(Deformer, EdgeCovariancesAreTheSumsOverEachNodesEdges) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1), w(0.1, 2);
  const int nodes = 60;
  Eigen::MatrixX3d X = Eigen::MatrixX3d::NullaryExpr(nodes, 3, [&] { return u(rng); });
  std::vector<int> offset{0}, neighbour;
  std::vector<double> weight, rest_edge;
  for (int i = 0; i < nodes; ++i) {
    const int degree = i % 9;  // 0 (no edges) to 8
    for (int d = 0; d < degree; ++d) {
      neighbour.push_back((i + 1 + 7 * d) % nodes);
      weight.push_back(w(rng));
      for (int c = 0; c < 3; ++c) rest_edge.push_back(u(rng));
    }
    offset.push_back(static_cast<int>(neighbour.size()));
  }
  const detail::EdgeGraph g{offset.data(), neighbour.data(), weight.data(), rest_edge.data()};
  const int first = 5, count = 50;
  std::vector<Eigen::Matrix3d> S(count);
  std::vector<double> stretch(count);
  detail::edge_covariances(g, X.col(0).data(), X.col(1).data(), X.col(2).data(), first, count, S[0].data(), stretch.data());
  for (int b = 0; b < count; ++b) {
    const int i = first + b;
    Eigen::Matrix3d expected = Eigen::Matrix3d::Zero();
    double expected_stretch = 0;
    for (int k = offset[i]; k < offset[i + 1]; ++k) {
      const Eigen::Vector3d edge = X.row(i) - X.row(neighbour[k]);
      expected += Eigen::Map<const Eigen::Vector3d>(&rest_edge[3 * k]) * edge.transpose();
      expected_stretch += weight[k] * edge.squaredNorm();
    }
    EXPECT_LE((S[b] - expected).norm(), 1e-13 * (1 + expected.norm())) << "node " << i;
    EXPECT_NEAR(stretch[b], expected_stretch, 1e-13 * (1 + expected_stretch)) << "node " << i;
    if (offset[i + 1] == offset[i]) EXPECT_EQ(S[b], Eigen::Matrix3d::Zero()) << "node " << i << " has no edges";
  }
}

// The right-hand side kernel (AVX2+FMA; the deformer uses Eigen's products without it)
// against b_i = ½ (R_i c_i + Σ_j R_j we_ij) written out with Eigen, with matrices that
// are not rotations (the kernel must not assume orthogonality), over a range of nodes
// that ends at the last one (whose third column the kernel loads masked, so as not to
// read past the array).
TEST(Deformer, RightHandSideKernelMatchesTheRotatedSums) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  const int nodes = 40;
  std::vector<int> offset{0}, neighbour;
  std::vector<double> weight, rest_edge, rest_sum(3 * nodes);
  for (int i = 0; i < nodes; ++i) {
    for (int d = 0; d < i % 7; ++d) {
      neighbour.push_back((i + 3 + 5 * d) % nodes);
      weight.push_back(1);
      for (int c = 0; c < 3; ++c) rest_edge.push_back(u(rng));
    }
    offset.push_back(static_cast<int>(neighbour.size()));
    for (int c = 0; c < 3; ++c) rest_sum[3 * i + c] = u(rng);
  }
  std::vector<Eigen::Matrix3d> R(nodes);
  for (auto& r : R) r = Eigen::Matrix3d::NullaryExpr([&] { return u(rng); });
  const detail::EdgeGraph g{offset.data(), neighbour.data(), weight.data(), rest_edge.data()};
  Eigen::MatrixX3d b = Eigen::MatrixX3d::Constant(nodes, 3, -7);
  const int lo = 3;
  if (!detail::rotated_rhs(g, rest_sum.data(), R[0].data(), lo, nodes, b.col(0).data(), b.col(1).data(), b.col(2).data()))
    GTEST_SKIP() << "no AVX2+FMA on this CPU: the deformer uses Eigen's products";
  for (int i = 0; i < nodes; ++i) {
    if (i < lo) {
      EXPECT_EQ(b.row(i), Eigen::RowVector3d::Constant(-7)) << "node " << i << " is outside the range";
      continue;
    }
    Eigen::Vector3d expected = R[i] * Eigen::Map<const Eigen::Vector3d>(&rest_sum[3 * i]);
    for (int k = offset[i]; k < offset[i + 1]; ++k) expected += R[neighbour[k]] * Eigen::Map<const Eigen::Vector3d>(&rest_edge[3 * k]);
    expected *= 0.5;
    EXPECT_LE((b.row(i).transpose() - expected).norm(), 1e-14 * (1 + expected.norm())) << "node " << i;
  }
}

// Deformers set up on two threads at once give what they give one at a time, bit for
// bit: METIS's random state is global, and without the lock around its calls every
// concurrent set-up of this capsule got another order and factor size.
TEST(Deformer, SetUpsOnTwoThreadsAtOnceRepeatTheSequentialResult) {
  const Mesh m = make_capsule(1, 8, 64, 96);  // ~6k vertices: the split ordering (>= 2,000 free nodes)
  const auto c = end_vertices(m);
  Eigen::MatrixX3d targets = rows(m.V, c);
  for (Eigen::Index k = 0; k < targets.rows(); ++k)
    if (targets(k, 2) > 4) targets.row(k) += Eigen::RowVector3d(4, 0, -2);
  const auto run = [&](long& nonzeros) {
    Deformer d(m);
    d.set_constraints(c);
    nonzeros = d.factor_nonzeros();
    Eigen::MatrixX3d U;
    SolveOptions so;
    so.iterations = 2;
    d.solve(targets, U, so);
    return U;
  };
  long reference_nonzeros = 0;
  const Eigen::MatrixX3d reference = run(reference_nonzeros);
  constexpr int kRounds = 6;
  std::vector<long> nonzeros(2 * kRounds);
  std::vector<char> same(2 * kRounds, 0);
  std::vector<std::thread> threads;
  for (int t = 0; t < 2; ++t)
    threads.emplace_back([&, t] {
      for (int r = 0; r < kRounds; ++r) {
        const Eigen::MatrixX3d U = run(nonzeros[t * kRounds + r]);
        same[t * kRounds + r] = U.rows() == reference.rows() && std::memcmp(U.data(), reference.data(), sizeof(double) * U.size()) == 0;
      }
    });
  for (auto& t : threads) t.join();
  for (int k = 0; k < 2 * kRounds; ++k) {
    EXPECT_EQ(nonzeros[k], reference_nonzeros) << "set-up " << k;
    EXPECT_TRUE(same[k]) << "set-up " << k;
  }
}

TEST(Deformer, ANonFiniteTargetIsRefusedNamingItsVertex) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = end_vertices(m);
  Deformer d(m);
  d.set_constraints(c);
  Eigen::MatrixX3d targets = rows(m.V, c), U;
  targets(3, 1) = std::numeric_limits<double>::quiet_NaN();
  try {
    d.solve(targets, U);
    FAIL() << "a NaN target was accepted";
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("constrained vertex " + std::to_string(c[3]) + " (row 3)"));
  }
}

TEST(FoldedEdges, CountsHingesTurnedMoreThanNinetyDegreesBeyondTheirRestAngle) {
  // Two triangles on the diagonal 0-2 of the unit square; the second one turns about it.
  Eigen::MatrixX3d rest(4, 3);
  rest << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0;
  Eigen::MatrixX3i F(2, 3);
  F << 0, 1, 2, 0, 2, 3;
  const Eigen::Vector3d axis = Eigen::Vector3d(1, 1, 0).normalized();
  const auto hinged = [&](double degrees) {
    Eigen::MatrixX3d V = rest;
    V.row(3) = (Eigen::AngleAxisd(degrees * std::acos(-1.0) / 180, axis) * Eigen::Vector3d(rest.row(3))).transpose();
    return V;
  };
  EXPECT_EQ(folded_edges(rest, rest, F).count, 0);
  EXPECT_EQ(folded_edges(rest, hinged(80), F).count, 0);
  for (double degrees : {100.0, 150.0, 180.0, -120.0}) {
    const FoldedEdges f = folded_edges(rest, hinged(degrees), F);
    EXPECT_EQ(f.count, 1) << degrees;
    EXPECT_EQ(f.first, (Edge{0, 2})) << degrees;
  }
  // Measured from the rest angle: a hinge creased by 100 degrees at rest that closes to
  // 170 has turned by 70 (not folded); opening one back to flat is no fold either.
  EXPECT_EQ(folded_edges(hinged(100), hinged(170), F).count, 0);
  EXPECT_EQ(folded_edges(hinged(100), rest, F).count, 0);
  EXPECT_EQ(folded_edges(hinged(60), hinged(175), F).count, 1);
  // A triangle collapsed to a point has no normal: skipped, as a boundary edge is.
  Eigen::MatrixX3d collapsed = rest;
  collapsed.row(3) = collapsed.row(0);
  EXPECT_EQ(folded_edges(rest, collapsed, F).count, 0);
  EXPECT_EQ(folded_edges(rest.topRows(3), rest.topRows(3), F.topRows(1)).count, 0);
  // A needle's normal turns over when its short side moves by round-off: a hinge with a
  // needle (here 1e-7 high on a side of 1) is no fold (200 such on a capsule were 16
  // folded edges under a bend that folds nothing on the clean one).
  Eigen::MatrixX3d needle = rest;
  needle.row(3) << 0.5 + 5e-8, 0.5 - 5e-8, 0;  // a hair off the diagonal 0-2
  Eigen::MatrixX3d flipped = needle;
  flipped.row(3) << 0.5 - 5e-8, 0.5 + 5e-8, 0;  // across it: the needle's normal turned over
  EXPECT_EQ(folded_edges(needle, flipped, F).count, 0);
  EXPECT_EQ(DeformationMeter(Mesh{needle, F}).measure(flipped, {}, Eigen::MatrixX3d(0, 3)).folded.count, 0);
  // At any scale the deformer takes (1e-100 to 1e100): the product of the normals'
  // lengths underflowed to 0 below 1e-40 and overflowed above 1e40, and no fold was seen.
  for (double scale : {1e-100, 1e-45, 1e45, 1e100}) {
    const Mesh scaled_rest{rest * scale, F};
    EXPECT_EQ(folded_edges(scaled_rest.V, hinged(150) * scale, F).count, 1) << scale;
    EXPECT_EQ(folded_edges(scaled_rest.V, hinged(80) * scale, F).count, 0) << scale;
    EXPECT_EQ(DeformationMeter(scaled_rest).measure(hinged(150) * scale, {}, Eigen::MatrixX3d(0, 3)).folded.count, 1) << scale;
  }
}

TEST(FoldedEdges, TheMeterGivesTheFiguresOfTheFunctionsToTheBitFrameAfterFrame) {
  // The editor measures every frame with one DeformationMeter: the same figures as the
  // functions that find the edges and hinges each time, a zero-length edge and a face of
  // zero rest area included (both left out by both), on a bend and on a U-turn that LSE
  // pinches (folds).
  Mesh m = make_capsule(1, 8, 16, 24);
  m.V.row(m.F(0, 1)) = m.V.row(m.F(0, 0));  // face 0 collapses to an edge, edge 0-1 to a point
  const auto constraints = [&m](const std::string& top) {
    return resolve_constraints(parse_constraints(R"({"groups":[
        {"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},
        {"name":"top","select":{"box":{"min":[-2,-2,8],"max":[2,2,10]}},)" + top + "}]}"),
                               m.V);
  };
  const ResolvedConstraints bend = constraints(R"("translate":[4,0,-5])");
  const ResolvedConstraints u_turn = constraints(R"("rotate":{"axis":[0,1,0],"degrees":180,"center":[0,0,8]},"translate":[4,0,-4])");
  const DeformationMeter meter(m);
  int folded_frames = 0;
  for (const ResolvedConstraints* c : {&bend, &u_turn})
    for (Method method : {Method::Lse, Method::Arap}) {
      SolveOptions so;
      so.iterations = 5;
      const DeformResult r = deform(m, *c, with_method(method), so);
      const DeformationErrors e = meter.measure(r.U, c->vertices, c->targets);
      EXPECT_EQ(e.volume_rest, signed_volume(m.V, m.F));
      EXPECT_EQ(e.volume, signed_volume(r.U, m.F));
      EXPECT_EQ(e.edge_error, edge_length_error(m.V, r.U, unique_edges(m.F))) << to_string(method);
      EXPECT_EQ(e.handle_error, max_target_error(r.U, c->vertices, c->targets));
      const FoldedEdges f = folded_edges(m.V, r.U, m.F);
      EXPECT_EQ(e.folded.count, f.count) << to_string(method);
      EXPECT_EQ(e.folded.first, f.first) << to_string(method);
      EXPECT_EQ(r.errors.edge_error, e.edge_error);
      folded_frames += e.folded.count > 0;
    }
  EXPECT_GT(folded_frames, 0);  // the hinge comparison was tried on folds, not only on none
  EXPECT_THAT([&] { meter.measure(m.V.topRows(10), bend.vertices, bend.targets); },
              ThrowsMessage<InvalidInput>(HasSubstr("measure_deformation: the deformed positions: 10 rows")));
}

TEST(FoldedEdges, TheMetersParallelPassesGiveTheFunctionsFiguresToTheBit) {
  // From one block of hinges on, the meter tests them in parallel blocks beside the
  // volume and edge sums, and takes the volume frame's box over the corner vertices: the
  // same figures as the serial functions. A vertex on no face (far away) is in no box.
  Mesh m = make_capsule(1, 8, 64, 128);
  const Eigen::Index far = m.V.rows();
  m.V.conservativeResize(far + 1, 3);
  m.V.row(far) << 50, -70, 90;
  const DeformationMeter meter(m);
  ASSERT_GT(3 * m.F.rows() / 2, 6 * 4096);  // hinges: several blocks, the parallel path
  const ResolvedConstraints u_turn = resolve_constraints(parse_constraints(R"({"groups":[
      {"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},
      {"name":"top","select":{"box":{"min":[-2,-2,8],"max":[2,2,10]}},
       "rotate":{"axis":[0,1,0],"degrees":180,"center":[0,0,8]},"translate":[4,0,-4]}]})"), m.V);
  int folded_frames = 0;
  for (Method method : {Method::Lse, Method::Arap}) {
    SolveOptions so;
    so.iterations = 5;
    const DeformResult r = deform(m, u_turn, with_method(method), so);
    const DeformationErrors e = meter.measure(r.U, u_turn.vertices, u_turn.targets);
    EXPECT_EQ(e.volume, signed_volume(r.U, m.F)) << to_string(method);
    EXPECT_EQ(e.edge_error, edge_length_error(m.V, r.U, unique_edges(m.F))) << to_string(method);
    const FoldedEdges f = folded_edges(m.V, r.U, m.F);
    EXPECT_EQ(e.folded.count, f.count) << to_string(method);
    EXPECT_EQ(e.folded.first, f.first) << to_string(method);
    folded_frames += e.folded.count > 1;
  }
  EXPECT_GT(folded_frames, 0);  // folds to count and order, not only none
}

TEST(FoldedEdges, TheReportCountsThemAndWarnsWhenABendFoldsTheSurface) {
  // The capsule's top turned 180 degrees into a U: LSE, which does not turn the surface's
  // detail, pinches the bend and folds it; a 90-degree turn folds nothing, nor does the
  // rest pose.
  const Mesh m = make_capsule(1, 8, 32, 64);
  const auto u_turn = [&m](double degrees, const std::string& translate) {
    return resolve_constraints(parse_constraints(R"({"groups":[
        {"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},
        {"name":"top","select":{"box":{"min":[-2,-2,8],"max":[2,2,10]}},
         "rotate":{"axis":[0,1,0],"degrees":)" + std::to_string(degrees) +
                                                 R"(,"center":[0,0,8]},"translate":)" + translate + "}]}"),
                               m.V);
  };
  SolveOptions so;
  so.iterations = 30;
  const DeformResult folded = deform(m, u_turn(180, "[4,0,-4]"), with_method(Method::Lse), so);
  EXPECT_TRUE(folded.U.allFinite());
  EXPECT_GT(folded.errors.folded.count, 0);
  EXPECT_EQ(folded.errors.folded.count, folded_edges(m.V, folded.U, m.F).count);
  const std::string report = deform_report_json(m, with_method(Method::Lse), so, folded);
  EXPECT_THAT(report, HasSubstr("\"folded_edges\": " + std::to_string(folded.errors.folded.count)));
  ASSERT_FALSE(folded.warnings.empty());
  EXPECT_THAT(folded.warnings.back(), HasSubstr(std::to_string(folded.errors.folded.count) + " surface edges folded"));
  EXPECT_THAT(folded.warnings.back(), HasSubstr("edge " + std::to_string(folded.errors.folded.first[0]) + "-" +
                                                std::to_string(folded.errors.folded.first[1])));
  for (Method method : {Method::Lse, Method::Arap}) {
    const DeformResult bent = deform(m, u_turn(90, "[4,0,-4]"), with_method(method), so);
    EXPECT_EQ(bent.errors.folded.count, 0) << to_string(method);
    EXPECT_TRUE(bent.warnings.empty()) << to_string(method);
    EXPECT_THAT(deform_report_json(m, with_method(method), so, bent), HasSubstr("\"folded_edges\": 0"));
  }
}
