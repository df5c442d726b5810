#include "test_util.h"

#include <skelarap/deform.h>
#include <skelarap/errors.h>

#include <cmath>
#include <complex>
#include <set>

using namespace skelarap;
using ::testing::HasSubstr;

namespace {
DeformOptions skeleton_options(Coupling c = Coupling::TwoWay) {
  DeformOptions o;
  o.method = Method::SkeletonArap;
  o.coupling = c;
  return o;
}
SolveOptions iterations(int n) {
  SolveOptions so;
  so.iterations = n;
  return so;
}
}  // namespace

TEST(SkeletonArap, OneWayCouplingLeavesTheSurfaceAsPlainArap) {
  // The paper's literal form: skeleton rows appended, surface rows unchanged. Every
  // skeleton point is the only new unknown of its row, so the surface cannot feel it.
  SKELARAP_SHARED_MESH(m, "bench/meshes/capsule_1794.off");
  const auto c = test::capsule_bend(m);
  const Skeleton s = capsule_skeleton(8);
  const DeformResult plain = deform(m, c, DeformOptions{}, iterations(30));
  const DeformResult one_way = deform(m, c, skeleton_options(Coupling::OneWay), iterations(30), &s);
  const DeformResult two_way = deform(m, c, skeleton_options(Coupling::TwoWay), iterations(30), &s);
  ASSERT_GT(one_way.skeleton.points.rows(), 10);
  EXPECT_LT(test::max_distance(one_way.U, plain.U), 1e-9);
  EXPECT_GT(test::max_distance(two_way.U, plain.U), 1e-2);
  // The one-way skeleton points still follow the surface (inside the bent capsule).
  EXPECT_TRUE(one_way.skeleton_positions.allFinite());
  EXPECT_LT(one_way.skeleton_edge_error, 0.5);
}

TEST(SkeletonArap, TwoWayKeepsMoreVolumeThanPlainArapOnTheBend) {
  SKELARAP_SHARED_MESH(m, "bench/meshes/capsule_1794.off");
  const auto c = test::capsule_bend(m);
  const Skeleton s = capsule_skeleton(8);
  const DeformResult plain = deform(m, c, DeformOptions{}, iterations(100));
  const DeformResult skel = deform(m, c, skeleton_options(), iterations(100), &s);
  EXPECT_LT(skel.errors.volume_error, 0.6 * plain.errors.volume_error)
      << "skeleton " << skel.errors.volume_error << " plain " << plain.errors.volume_error;
  EXPECT_LT(skel.errors.handle_error, 1e-9);
  EXPECT_TRUE(skel.U.allFinite());
}

TEST(SkeletonArap, AStiffSkeletonIsWarnedAboutForItsSlowStart) {
  // From the initial guess (rotations I) a skeleton much stiffer than the default holds
  // the cross sections unturned, and the iterations turn them about λ times more slowly:
  // after 10 iterations the capsule bend loses more volume at λ = 100 than plain ARAP,
  // though the converged result keeps it. The set-up says so.
  const Mesh m = make_capsule(1, 8, 16, 32);
  const auto c = test::capsule_bend(m);
  const Skeleton s = capsule_skeleton(8);
  auto solved = [&](double lambda, double normalization) {
    DeformOptions o = skeleton_options();
    o.skeleton_weight = lambda;
    o.fan_normalization = normalization;
    return deform(m, c, o, iterations(10), &s);
  };
  auto stiffness_warnings = [](const DeformResult& r) {
    std::vector<std::string> found;
    for (const std::string& w : r.warnings)
      if (w.find("times the default stiffness") != std::string::npos) found.push_back(w);
    return found;
  };
  const DeformResult plain = deform(m, c, DeformOptions{}, iterations(10));
  const DeformResult soft = solved(1, 8), stiff = solved(100, 8);
  EXPECT_GT(stiff.errors.volume_error, plain.errors.volume_error);
  EXPECT_LT(soft.errors.volume_error, plain.errors.volume_error);
  EXPECT_TRUE(stiffness_warnings(soft).empty());
  EXPECT_TRUE(stiffness_warnings(solved(3, 8)).empty());
  ASSERT_EQ(stiffness_warnings(stiff).size(), 1u);
  EXPECT_THAT(stiffness_warnings(stiff)[0], HasSubstr("a skeleton 100 times the default stiffness (--skeleton-weight 100)"));
  // The fan normalization scales the stiffness as λ does.
  const std::vector<std::string> normalized = stiffness_warnings(solved(1, 80));
  ASSERT_EQ(normalized.size(), 1u);
  EXPECT_THAT(normalized[0], HasSubstr("a skeleton 10 times the default stiffness (--skeleton-weight 1, --fan-normalization 80)"));
}

TEST(SkeletonArap, TwoWayCostIsFillThatGrowsWithThePointCount) {
  // Why two-way skeleton-ARAP costs more than the paper's ~3% per iteration (docs/performance.md,
  // the skeleton's cost): a fan circles its tube, so every nested-dissection separator
  // that cuts a piece of tube lengthwise holds that piece's skeleton points, and the
  // factor grows with their number. The one-way form adds no coupling to the surface,
  // so it adds no fill, and it has no effect (OneWayCouplingLeavesTheSurfaceAsPlainArap).
  // (Every point its own unknown here; the knots of AxisKnotsCutTheFillAndKeepTheVolume
  // cut this fill.)
  SKELARAP_SHARED_MESH(m, "bench/meshes/capsule_4034.off");
  const auto c = test::capsule_bend(m);
  const Skeleton s = capsule_skeleton(8);
  auto fill = [&](const DeformOptions& o, const SkeletonEdges* edges) {
    Deformer d(m, o, edges);
    d.set_constraints(c.vertices);
    return static_cast<double>(d.factor_nonzeros());
  };
  const double arap = fill(DeformOptions{}, nullptr);
  std::vector<double> ratios;
  DeformOptions every_point = skeleton_options();
  every_point.knot_spacing = 0;
  for (double factor : {1.0, 3.0, 6.0}) {
    SkeletonOptions so;
    so.spacing_factor = factor;
    const SkeletonEdges edges = correlate_skeleton(m, s, so);
    ratios.push_back(fill(every_point, &edges) / arap);
    if (factor == 1.0) EXPECT_LT(fill(skeleton_options(Coupling::OneWay), &edges) / arap, 1.01);
  }
  EXPECT_GT(ratios[0], 1.15);  // 56 points: 1.25x
  EXPECT_LT(ratios[1], ratios[0]);
  EXPECT_LT(ratios[2], ratios[1]);
  EXPECT_LT(ratios[2], 1.05);  // 9 points: 1.03x
}

TEST(SkeletonArap, AxisKnotsCutTheFillAndKeepTheVolume) {
  // The default knots (half a bone radius apart) solve for 20 of the 56 skeleton
  // points of the 4,034-vertex capsule: a quarter of the fill that every point as an
  // unknown adds to ARAP's factor (measured 1.106x against 1.250x), and the same volume
  // after 100 iterations (3.72% against 3.94%; plain ARAP 16.6%).
  SKELARAP_SHARED_MESH(m, "bench/meshes/capsule_4034.off");
  const auto c = test::capsule_bend(m);
  const Skeleton s = capsule_skeleton(8);
  const SkeletonEdges edges = correlate_skeleton(m, s);
  DeformOptions every_point = skeleton_options();
  every_point.knot_spacing = 0;
  auto fill = [&](const DeformOptions& o, const SkeletonEdges* e, int* unknowns = nullptr) {
    Deformer d(m, o, e);
    d.set_constraints(c.vertices);
    if (unknowns) *unknowns = d.skeleton_unknown_count();
    return static_cast<double>(d.factor_nonzeros());
  };
  const double arap = fill(DeformOptions{}, nullptr);
  int knots = 0, points = 0;
  const double with_knots = fill(skeleton_options(), &edges, &knots) / arap;
  const double without = fill(every_point, &edges, &points) / arap;
  EXPECT_EQ(points, edges.points.rows());
  EXPECT_LT(knots, points / 2);
  EXPECT_GT(without, 1.2);
  EXPECT_LT(with_knots - 1, 0.5 * (without - 1));
  const DeformResult plain = deform(m, c, DeformOptions{}, iterations(100));
  const DeformResult k = deform(m, c, skeleton_options(), iterations(100), &s);
  const DeformResult all = deform(m, c, every_point, iterations(100), &s);
  EXPECT_EQ(k.skeleton_unknowns, knots);
  EXPECT_LT(k.errors.volume_error, 1.05 * all.errors.volume_error) << k.errors.volume_error << " vs " << all.errors.volume_error;
  EXPECT_LT(k.errors.volume_error, 0.3 * plain.errors.volume_error);
  EXPECT_LT(k.errors.edge_error, 1.05 * all.errors.edge_error);
  EXPECT_LT(k.errors.handle_error, 1e-9);
}

TEST(SkeletonArap, PointsBetweenKnotsLieOnTheLineBetweenThem) {
  // Evenly spaced points of a straight bone: between two knots their second differences
  // vanish, so after a bend at most (knots - 2) interior points are kinks; with every
  // point its own unknown nearly all are.
  const Mesh m = make_capsule(1, 8, 24, 48);
  const auto c = test::capsule_bend(m);
  const Skeleton s = capsule_skeleton(8);
  auto kinks = [&](double knot_spacing, int* unknowns) {
    DeformOptions o = skeleton_options();
    o.knot_spacing = knot_spacing;
    const DeformResult r = deform(m, c, o, iterations(10), &s);
    *unknowns = r.skeleton_unknowns;
    const Eigen::MatrixX3d& y = r.skeleton_positions;  // in the bone's order (one bone)
    int count = 0;
    for (Eigen::Index i = 1; i + 1 < y.rows(); ++i)
      if ((y.row(i - 1) - 2 * y.row(i) + y.row(i + 1)).norm() > 1e-9 * r.skeleton.spacing) ++count;
    return count;
  };
  int knots = 0, points = 0;
  const int with_knots = kinks(1.0, &knots), without = kinks(0, &points);  // knots a radius apart
  ASSERT_GT(points, 20);
  ASSERT_LT(knots, points / 2);
  EXPECT_LE(with_knots, knots - 2);
  EXPECT_GT(without, points / 2);
}

TEST(SkeletonArap, ANewConstraintSetWithKnotsSolvesAsAFreshDeformer) {
  // The knots' matrix is not the graph of the nodes, so a constraint set that frees
  // vertices outside the first set's order is ordered afresh (deformer.cpp, factor()).
  const Mesh m = make_capsule(1, 8, 24, 48);
  const SkeletonEdges edges = correlate_skeleton(m, capsule_skeleton(8));
  const ResolvedConstraints bend = test::capsule_bend(m);
  ResolvedConstraints more;  // the bend plus a ring at z = 4 held at rest
  for (size_t k = 0; k < bend.vertices.size(); ++k) more.vertices.push_back(bend.vertices[k]);
  for (int v = 0; v < m.vertex_count(); ++v)
    if (std::abs(m.V(v, 2) - 4) < 0.05) more.vertices.push_back(v);
  more.targets.resize(static_cast<Eigen::Index>(more.vertices.size()), 3);
  more.targets.topRows(bend.targets.rows()) = bend.targets;
  for (size_t k = bend.vertices.size(); k < more.vertices.size(); ++k)
    more.targets.row(static_cast<Eigen::Index>(k)) = m.V.row(more.vertices[k]);
  ASSERT_GT(more.vertices.size(), bend.vertices.size());
  const SolveOptions so = iterations(10);
  Eigen::MatrixX3d reused, fresh_U;
  Deformer d(m, skeleton_options(), &edges);
  ASSERT_LT(d.skeleton_unknown_count(), edges.points.rows());
  // more, then bend: the second frees the ring, which the first set's order lacks.
  for (const ResolvedConstraints* set : std::vector<const ResolvedConstraints*>{&more, &bend}) {
    d.set_constraints(set->vertices);
    d.solve(set->targets, reused, so);
    Deformer fresh(m, skeleton_options(), &edges);
    fresh.set_constraints(set->vertices);
    fresh.solve(set->targets, fresh_U, so);
    EXPECT_LT(test::max_distance(reused, fresh_U), 1e-9);
  }
  DeformOptions wrong = skeleton_options();
  wrong.knot_spacing = -1;
  EXPECT_THAT([&] { Deformer(m, wrong, &edges); }, ::testing::ThrowsMessage<InvalidInput>(HasSubstr("knot spacing")));
}

TEST(SkeletonArap, TwoWayKeepsMoreVolumeOnTheProceduralCapsule) {
  const Mesh m = make_capsule(1, 8, 24, 48);
  const auto c = test::capsule_bend(m);
  const Skeleton s = capsule_skeleton(8);
  const DeformResult plain = deform(m, c, DeformOptions{}, iterations(100));
  const DeformResult skel = deform(m, c, skeleton_options(), iterations(100), &s);
  EXPECT_LT(skel.errors.volume_error, plain.errors.volume_error);
}

TEST(SkeletonArap, UnmovedHandlesGiveTheRestMesh) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const Skeleton s = capsule_skeleton(8);
  auto c = test::capsule_bend(m);
  for (size_t k = 0; k < c.vertices.size(); ++k) c.targets.row(static_cast<Eigen::Index>(k)) = m.V.row(c.vertices[k]);
  for (Coupling coupling : {Coupling::OneWay, Coupling::TwoWay}) {
    const DeformResult r = deform(m, c, skeleton_options(coupling), iterations(10), &s);
    EXPECT_LT(test::max_distance(r.U, m.V), 1e-9 * bounding_box_diagonal(m.V));
    EXPECT_LT(test::max_distance(r.skeleton_positions, r.skeleton.points), 1e-9 * bounding_box_diagonal(m.V));
  }
}

TEST(SkeletonArap, RigidMotionOfAllHandlesGivesARigidResult) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const Skeleton s = capsule_skeleton(8);
  const Eigen::Matrix3d Q = test::random_rotation(11);
  const Eigen::RowVector3d t(-2, 0.5, 1);
  const Eigen::MatrixX3d expected = (m.V * Q.transpose()).rowwise() + t;
  ResolvedConstraints c = test::capsule_bend(m);
  for (size_t k = 0; k < c.vertices.size(); ++k) c.targets.row(static_cast<Eigen::Index>(k)) = expected.row(c.vertices[k]);
  SolveOptions so = iterations(3000);
  so.tolerance = 1e-15;
  const DeformResult r = deform(m, c, skeleton_options(), so, &s);
  EXPECT_LT(test::max_distance(r.U, expected), 1e-6 * bounding_box_diagonal(m.V)) << r.solve.iterations << " iterations";
  const Eigen::MatrixX3d expected_points = (r.skeleton.points * Q.transpose()).rowwise() + t;
  EXPECT_LT(test::max_distance(r.skeleton_positions, expected_points), 1e-6 * bounding_box_diagonal(m.V));
}

TEST(SkeletonArap, EnergyNeverIncreasesWithTwoWayCoupling) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const Skeleton s = capsule_skeleton(8);
  DeformOptions o = skeleton_options();
  o.poisson_ratio = 0;  // fixed fans: one energy throughout
  const DeformResult r = deform(m, test::capsule_bend(m), o, iterations(50), &s);
  for (size_t k = 1; k < r.solve.energy.size(); ++k)
    EXPECT_LE(r.solve.energy[k], r.solve.energy[k - 1] * (1 + 1e-12)) << "iteration " << k;
}

TEST(SkeletonArap, PoissonRatioThickensTheShortenedCapsuleAndKeepsItsVolume) {
  // The bend shortens the capsule's axis; with ν = 0.5 its cross sections grow to make
  // up for it, with ν = 0 (the paper's fans) they keep their rest size.
  const Mesh m = make_capsule(1, 8, 24, 48);
  const auto c = test::capsule_bend(m);
  const Skeleton s = capsule_skeleton(8);
  DeformOptions fixed = skeleton_options(), incompressible = skeleton_options();
  fixed.poisson_ratio = 0;
  incompressible.poisson_ratio = 0.5;
  const DeformResult plain = deform(m, c, DeformOptions{}, iterations(100));
  const DeformResult a = deform(m, c, fixed, iterations(100), &s);
  const DeformResult b = deform(m, c, incompressible, iterations(100), &s);
  std::printf("volume error: arap %.4f, nu 0 %.4f, nu 0.5 %.4f\n", plain.errors.volume_error, a.errors.volume_error,
              b.errors.volume_error);
  EXPECT_LT(b.errors.volume_error, 0.7 * a.errors.volume_error);
  EXPECT_LT(b.errors.volume_error, 0.4 * plain.errors.volume_error);
  EXPECT_LT(b.errors.edge_error, 1.05 * a.errors.edge_error);  // the surface pays nothing for it
  auto mean_area_ratio = [&](const DeformResult& r) {
    const Eigen::VectorXd rest = cross_section_areas(r.skeleton, m.V, r.skeleton.points);
    const Eigen::VectorXd now = cross_section_areas(r.skeleton, r.U, r.skeleton_positions);
    return (now.array() / rest.array()).mean();
  };
  EXPECT_LT(mean_area_ratio(a), 1.0);
  EXPECT_GT(mean_area_ratio(b), 1.01);
  EXPECT_LT(b.errors.handle_error, 1e-9);
}

TEST(SkeletonArap, PoissonRatioEnergyFallsBetweenRefreshesAndTheOptionsAreChecked) {
  // Between two refreshes of the fan scales the plain iteration minimizes one energy, so
  // it cannot rise; the energy recorded at a refresh is the iterate's under the new
  // scales, and the step after it cannot rise above that either (the refresh updates
  // the safeguard's reference correctly). Refreshes come at iterations 0, R, 2R, ...
  // A stretch (the top pulled up by a quarter of the length) makes the cross sections
  // shrink, and with a refresh every 25 iterations the iterate has settled for the old
  // scales by the time they change: the refresh then raises the energy by far more than
  // the step after it lowers it, so a refresh that left its change out of the recorded
  // energy (or got its sign wrong) would show as a rise after it.
  const Mesh m = make_capsule(1, 8, 16, 24);
  const Skeleton s = capsule_skeleton(8);
  const ResolvedConstraints stretch = resolve_constraints(parse_constraints(R"({"groups":[
      {"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},
      {"name":"top","select":{"box":{"min":[-2,-2,8],"max":[2,2,10]}},"translate":[0,0,2]}]})"),
                                                          m.V);
  DeformOptions o = skeleton_options();
  o.fan_refresh = 25;
  SolveOptions so = iterations(60);
  so.anderson_window = 0;
  const DeformResult stretched = deform(m, stretch, o, so, &s);
  const std::vector<double>& e = stretched.solve.energy;
  ASSERT_GE(e.size(), 60u);
  for (size_t k = 1; k < 60; ++k) {
    if (k % 25 == 0) continue;  // a refresh
    EXPECT_LE(e[k], e[k - 1] * (1 + 1e-12)) << "iteration " << k;
  }
  // The test's premise: settled before the refresh at 25, which raises the energy.
  EXPECT_LT(std::abs(e[24] - e[23]), 1e-9 * e[24]);
  EXPECT_GT(e[25], e[24] * (1 + 1e-4));
  // The bend, refreshed every 4 iterations: its refreshes lower the energy.
  o.fan_refresh = 4;
  so = iterations(40);
  so.anderson_window = 0;
  const DeformResult r = deform(m, test::capsule_bend(m), o, so, &s);
  int refreshes = 0;
  for (size_t k = 1; k < r.solve.energy.size(); ++k) {
    if (k < static_cast<size_t>(so.iterations) && k % o.fan_refresh == 0) {
      ++refreshes;
      EXPECT_NE(r.solve.energy[k], r.solve.energy[k - 1]);
    }
    EXPECT_LE(r.solve.energy[k], r.solve.energy[k - 1] * (1 + 1e-12)) << "iteration " << k;
  }
  EXPECT_EQ(refreshes, 9);
  // The accelerated default gets there too.
  const DeformResult accelerated = deform(m, test::capsule_bend(m), o, iterations(200), &s);
  EXPECT_NEAR(accelerated.errors.volume_error, r.errors.volume_error, 0.02);
  for (double bad : {-0.1, 0.6}) {
    DeformOptions wrong = skeleton_options();
    wrong.poisson_ratio = bad;
    EXPECT_THAT([&] { deform(m, test::capsule_bend(m), wrong, iterations(3), &s); },
                ::testing::ThrowsMessage<InvalidInput>(HasSubstr("Poisson ratio")));
  }
  DeformOptions wrong = skeleton_options();
  wrong.fan_refresh = 0;
  EXPECT_THAT([&] { deform(m, test::capsule_bend(m), wrong, iterations(3), &s); },
              ::testing::ThrowsMessage<InvalidInput>(HasSubstr("fan refresh")));
}

TEST(SkeletonArap, SolvesFromTheInitialGuessRepeatBitForBit) {
  // The fan scales change the rows' constants incrementally; a cold solve puts them back
  // exactly as set up, so that it does not depend on the solves before it (they drifted
  // by 1e-15 and the results with them).
  const Mesh m = make_capsule(1, 8, 16, 24);
  const SkeletonEdges edges = correlate_skeleton(m, capsule_skeleton(8));
  Deformer d(m, skeleton_options(), &edges);
  const ResolvedConstraints c = test::capsule_bend(m);
  d.set_constraints(c.vertices);
  SolveOptions so = iterations(10);
  so.anderson_window = 0;
  Eigen::MatrixX3d first, again;
  d.solve(c.targets, first, so);
  for (int k = 0; k < 3; ++k) d.solve(c.targets, again, so);
  EXPECT_EQ(first, again);
  Deformer fresh(m, skeleton_options(), &edges);
  fresh.set_constraints(c.vertices);
  fresh.solve(c.targets, again, so);
  EXPECT_EQ(first, again);
}

TEST(SkeletonArap, OneWaySkeletonPointsOfAFreePartFollowIt) {
  // Two capsules, the second (x = 5) without a constrained vertex: it follows the first
  // rigidly, and so must the skeleton points inside it (one-way, they are not in the
  // system: they stayed where the part was at rest, 3.8 off their fans).
  const Mesh one = make_capsule(1, 8, 16, 24);
  Mesh two;
  two.V.resize(2 * one.V.rows(), 3);
  two.V << one.V, (one.V.rowwise() + Eigen::RowVector3d(5, 0, 0));
  two.F.resize(2 * one.F.rows(), 3);
  two.F << one.F, (one.F.array() + one.vertex_count()).matrix();
  const Skeleton skeleton = parse_skeleton(R"({"joints":[[0,0,0],[0,0,8],[5,0,0],[5,0,8]],"bones":[[0,1],[2,3]]})");
  const ResolvedConstraints bend = test::capsule_bend(one);  // the first capsule's vertices
  const DeformResult r = deform(two, bend, skeleton_options(Coupling::OneWay), iterations(10), &skeleton);
  const DeformResult alone = deform(one, bend, skeleton_options(Coupling::OneWay), iterations(10), &skeleton);
  // The second capsule's skeleton edges keep their lengths exactly, so the error is the
  // first capsule's alone, spread over twice the edges.
  EXPECT_NEAR(r.skeleton_edge_error, alone.skeleton_edge_error / std::sqrt(2.0), 1e-3);
  for (Eigen::Index s = 0; s < r.skeleton_positions.rows(); ++s)
    if (r.skeleton.point_bone[static_cast<size_t>(s)] == 1)
      EXPECT_GT((r.skeleton_positions.row(s) - r.skeleton.points.row(s)).norm(), 1.0) << "point " << s << " stayed at rest";
}

TEST(SkeletonArap, SkeletonOutsideTheMeshIsAClearError) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  Skeleton outside;
  outside.joints.resize(2, 3);
  outside.joints << 5, 5, 0, 5, 5, 8;
  outside.bones = {{0, 1}};
  try {
    deform(m, test::capsule_bend(m), skeleton_options(), iterations(3), &outside);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("outside"));
  }
  EXPECT_THROW(deform(m, test::capsule_bend(m), skeleton_options(), iterations(3), nullptr), InvalidInput);
}

TEST(SkeletonArap, SkeletonEdgesOfAnotherMeshAreRefused) {
  // Edges correlated with one mesh and given with another set up and solved, the points
  // joined to unrelated vertices (or, from a larger mesh, "skeleton edge (point 10,
  // vertex 621) is out of range or has a weight ..."). Now refused, saying so.
  const Mesh m = make_capsule(1, 8, 16, 24), other = make_capsule(1, 8, 16, 30);
  const SkeletonEdges edges = correlate_skeleton(m, capsule_skeleton(8));
  EXPECT_NO_THROW(Deformer(m, skeleton_options(), &edges));
  const auto message = [&](const Mesh& mesh, const SkeletonEdges& e) {
    try {
      Deformer d(mesh, skeleton_options(), &e);
    } catch (const InvalidInput& error) {
      return std::string(error.what());
    }
    return std::string("no error");
  };
  EXPECT_THAT(message(other, edges), HasSubstr("the skeleton edges were correlated with another mesh (of " +
                                               std::to_string(m.vertex_count()) + " vertices; this one has " +
                                               std::to_string(other.vertex_count()) + ")"));
  Mesh moved = m;
  moved.V(3, 0) += 1e-3;  // the same count, another shape
  EXPECT_THAT(message(moved, edges), HasSubstr("but other positions or faces"));
  // Edges made by hand carry no fingerprint: only their indices are checked.
  SkeletonEdges by_hand = correlate_skeleton(other, capsule_skeleton(8));
  by_hand.mesh_fingerprint = 0;
  EXPECT_THAT(message(m, by_hand), HasSubstr("the mesh has no vertex"));
  EXPECT_THAT(message(m, by_hand), HasSubstr("were the edges made for another mesh?"));
}

TEST(SkeletonArap, VolumeConstraintHoldsWithTheSkeleton) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const Skeleton s = capsule_skeleton(8);
  DeformOptions o = skeleton_options();
  o.volume = VolumeConstraint::Global;
  const DeformResult r = deform(m, test::capsule_bend(m), o, iterations(10), &s);
  EXPECT_LT(r.errors.volume_error, 1e-10);
  EXPECT_LT(r.errors.handle_error, 1e-9);
}

TEST(SkeletonArap, ASkeletonWithALoopWorks) {
  // A ring of 8 bones inside a torus (a skeleton graph with a cycle, which no chain or
  // tree rule covers): one side anchored, the other lifted. The skeleton keeps more
  // volume than plain ARAP, and per bone every region is held.
  constexpr int around = 96, across = 24;
  constexpr double R = 3, r = 1;
  Mesh torus;
  torus.V.resize(around * across, 3);
  torus.F.resize(2 * around * across, 3);
  const auto index = [](int i, int j) { return (i % around) * across + j % across; };
  for (int i = 0; i < around; ++i)
    for (int j = 0; j < across; ++j) {
      const double a = 2 * M_PI * i / around, b = 2 * M_PI * j / across;
      torus.V.row(index(i, j)) << (R + r * std::cos(b)) * std::cos(a), (R + r * std::cos(b)) * std::sin(a), r * std::sin(b);
      torus.F.row(2 * index(i, j)) << index(i, j), index(i + 1, j), index(i + 1, j + 1);
      torus.F.row(2 * index(i, j) + 1) << index(i, j), index(i + 1, j + 1), index(i, j + 1);
    }
  Skeleton ring;
  ring.joints.resize(8, 3);
  for (int k = 0; k < 8; ++k) {
    ring.joints.row(k) << R * std::cos(M_PI * k / 4), R * std::sin(M_PI * k / 4), 0;
    ring.bones.push_back({k, (k + 1) % 8});
  }
  ResolvedConstraints c;
  for (int v = 0; v < torus.V.rows(); ++v)
    if (std::abs(torus.V(v, 1)) < 0.6 && std::abs(torus.V(v, 0)) > 2.5) c.vertices.push_back(v);
  c.targets.resize(static_cast<Eigen::Index>(c.vertices.size()), 3);
  for (size_t k = 0; k < c.vertices.size(); ++k) c.targets.row(static_cast<Eigen::Index>(k)) = torus.V.row(c.vertices[k]);
  for (size_t k = 0; k < c.vertices.size(); ++k)
    if (torus.V(c.vertices[k], 0) > 0) c.targets.row(static_cast<Eigen::Index>(k)) += Eigen::RowVector3d(2, 0, 2);
  const DeformResult plain = deform(torus, c, DeformOptions{}, iterations(30));
  const DeformResult skeletal = deform(torus, c, skeleton_options(), iterations(30), &ring);
  EXPECT_EQ(skeletal.skeleton.point_bone.size(), static_cast<size_t>(skeletal.skeleton.points.rows()));
  std::set<int> bones(skeletal.skeleton.point_bone.begin(), skeletal.skeleton.point_bone.end());
  EXPECT_EQ(bones.size(), 8u) << "every bone of the ring keeps skeleton points";
  EXPECT_LT(skeletal.errors.volume_error, 0.5 * plain.errors.volume_error);  // 0.8% against 5.5%
  DeformOptions per_bone = skeleton_options();
  per_bone.volume = VolumeConstraint::PerBone;
  const DeformResult held = deform(torus, c, per_bone, iterations(10), &ring);
  ASSERT_EQ(held.region_volume_errors.size(), 8);
  EXPECT_LT(held.region_volume_errors.maxCoeff(), 1e-10);
  EXPECT_LT(held.errors.volume_error, 1e-10);
}

TEST(SkeletonArap, CrossSectionAreasOfTheCapsule) {
  // The fans of a capsule of radius 1 are regular 16-gons of area 8 sin(2π/16) ≈ 3.06;
  // a uniform scale by 2 quadruples them, and a rigid motion keeps them.
  const Mesh m = make_capsule(1, 8, 32, 48);
  const SkeletonEdges s = correlate_skeleton(m, capsule_skeleton(8));
  const Eigen::VectorXd rest = cross_section_areas(s, m.V, s.points);
  ASSERT_GT(rest.size(), 10);
  for (Eigen::Index k = 0; k < rest.size(); ++k) EXPECT_NEAR(rest[k], 8 * std::sin(2 * M_PI / 16), 0.1) << k;
  EXPECT_NEAR(cross_section_area_error(s, m.V, m.V * 2, s.points * 2), 3.0, 1e-9);
  const Eigen::Matrix3d Q = test::random_rotation(2);
  EXPECT_LT(cross_section_area_error(s, m.V, m.V * Q.transpose(), s.points * Q.transpose()), 1e-12);
  // The bend with skeleton-ARAP reports a finite, moderate change of the cross sections.
  const Skeleton sk = capsule_skeleton(8);
  const DeformResult r = deform(m, test::capsule_bend(m), skeleton_options(), iterations(30), &sk);
  std::printf("cross-section area error after 30 iterations: %.4f\n", r.cross_section_area_error);
  EXPECT_GT(r.cross_section_area_error, 0.0);
  EXPECT_LT(r.cross_section_area_error, 0.3);
}

TEST(SkeletonArap, AxisEdgesKeepTheSkeletonLengthAcrossItsJoints) {
  // The capsule bend shortens the skeleton (the anchors and handles come closer); axis
  // edges resist that, across the joint between the two bones too.
  const Mesh m = make_capsule(1, 8, 24, 48);
  const Skeleton s = test::z_axis_chain({0, 4, 8});
  auto axis_length = [](const DeformResult& r, const Eigen::MatrixX3d& P) {
    double length = 0;
    for (const Edge& e : r.skeleton.axis_edges) length += (P.row(e[1]) - P.row(e[0])).norm();
    return length;
  };
  // With the paper's fixed fans: the Poisson ratio (default) already thickens the
  // shortened skeleton, and axis edges that hold its length then cost volume instead.
  DeformOptions without = skeleton_options(), with = skeleton_options();
  without.poisson_ratio = with.poisson_ratio = 0;
  without.axis_weight = 0;
  with.axis_weight = 10;
  const DeformResult a = deform(m, test::capsule_bend(m), without, iterations(100), &s);
  const DeformResult b = deform(m, test::capsule_bend(m), with, iterations(100), &s);
  ASSERT_EQ(a.skeleton.axis_edges.size(), static_cast<size_t>(a.skeleton.points.rows() - 1));  // one chain
  const double rest = axis_length(a, a.skeleton.points);
  const double shortening_without = 1 - axis_length(a, a.skeleton_positions) / rest;
  const double shortening_with = 1 - axis_length(b, b.skeleton_positions) / rest;
  std::printf("skeleton shortening: %.4f without axis edges, %.4f with\n", shortening_without, shortening_with);
  EXPECT_GT(shortening_without, 0.01);
  EXPECT_LT(shortening_with, 0.75 * shortening_without);  // measured: 0.048 -> 0.029
  EXPECT_LT(b.errors.volume_error, a.errors.volume_error);
}

TEST(SkeletonArap, PoissonWindowsContinueThroughAStraightJoint) {
  // The stretch windows follow a limb across a joint where one bone continues another:
  // the capsule's axis as two collinear bones samples the same points as one bone, and
  // deforms the same.
  // (The window reach, 2 radii, is not a whole number of point spacings, nor does a
  // point sit on a ring or halfway between two: there the windows' ends and the fans'
  // nearest vertices would hang on round-off. With 50 rings along the axis every third
  // point, (k + ½) · 8/30, sat halfway between two; 49 leave every point off them.)
  const Mesh m = make_capsule(1, 8, 24, 49);
  const auto c = test::capsule_bend(m);
  const Skeleton whole = capsule_skeleton(8), halves = test::z_axis_chain({0, 4, 8});
  SkeletonOptions sampling;
  sampling.spacing = 8.0 / 30;  // 30 points, 15 per half; the reach is 7.5 spacings
  const DeformResult a = deform(m, c, skeleton_options(), iterations(30), &whole, sampling);
  const DeformResult b = deform(m, c, skeleton_options(), iterations(30), &halves, sampling);
  ASSERT_EQ(a.skeleton.points.rows(), b.skeleton.points.rows());
  ASSERT_LT(test::max_distance(a.skeleton.points, b.skeleton.points), 1e-9);
  EXPECT_LT(test::max_distance(a.U, b.U), 1e-9);
}

TEST(SkeletonArap, PoissonWindowsStopWhereTheSkeletonTurns) {
  // The horse with a skeleton through its legs (data/horse_legs.skeleton.json), front
  // legs anchored and rear legs moved (data/horse.constraints.json). With stretch
  // windows that ran from the body into the legs, a bent leg's stretch thickened or
  // thinned the body and the Poisson ratio lost more volume than fixed fans (0.52%
  // against 0.40% after 100 iterations); stopping where a leg leaves the body, 0.18%.
  SKELARAP_SHARED_MESH(m, "meshes/horse_tri.off");
  const std::filesystem::path data = std::filesystem::path(SKELARAP_SOURCE_DIR) / "data";
  const auto c = resolve_constraints(read_constraints(data / "horse.constraints.json"), m.V);
  const Skeleton s = read_skeleton(data / "horse_legs.skeleton.json");
  DeformOptions fixed = skeleton_options();
  fixed.poisson_ratio = 0;
  const DeformResult a = deform(m, c, fixed, iterations(100), &s);
  const DeformResult b = deform(m, c, skeleton_options(), iterations(100), &s);
  std::printf("horse with legs, volume error after 100 iterations: fixed fans %.4f, nu 0.5 %.4f\n", a.errors.volume_error,
              b.errors.volume_error);
  EXPECT_LT(b.errors.volume_error, 0.7 * a.errors.volume_error);
  EXPECT_LT(b.errors.edge_error, 1.05 * a.errors.edge_error);
}

TEST(SkeletonArap, ARepeatedSkeletonEdgeActsAsOneOfTheSummedWeight) {
  // Hand-made skeleton edges may repeat a (point, vertex) pair: the two copies are two
  // edges of the energy, each scaled by the point's fan scale (Poisson's ratio), so
  // halves of every weight, each given twice, give the same deformation.
  const Mesh m = make_capsule(1, 8, 16, 32);
  const auto c = test::capsule_bend(m);
  const SkeletonEdges edges = correlate_skeleton(m, capsule_skeleton(8));
  SkeletonEdges halves = edges;
  halves.edges.clear();
  halves.edge_begin.assign(1, 0);
  for (int s = 0; s + 1 < static_cast<int>(edges.edge_begin.size()); ++s) {
    for (int k = edges.edge_begin[s]; k < edges.edge_begin[s + 1]; ++k) {
      SkeletonEdge half = edges.edges[k];
      half.weight /= 2;
      half.raw_weight /= 2;
      halves.edges.push_back(half);
      halves.edges.push_back(half);
    }
    halves.edge_begin.push_back(static_cast<int>(halves.edges.size()));
  }
  DeformOptions o = skeleton_options();
  ASSERT_GT(o.poisson_ratio, 0);
  Deformer a(m, o, &edges), b(m, o, &halves);
  Eigen::MatrixX3d Ua, Ub;
  for (Deformer* d : {&a, &b}) d->set_constraints(c.vertices);
  a.solve(c.targets, Ua, iterations(20));
  b.solve(c.targets, Ub, iterations(20));
  EXPECT_LT(test::max_distance(Ua, Ub), 1e-9);
  EXPECT_LT(test::max_distance(a.skeleton_positions(), b.skeleton_positions()), 1e-9);
}

TEST(SkeletonArap, FanNormalizationScalesEachFanByCTimesSpacingOverRadius) {
  // DeformOptions::fan_normalization c multiplies point s's skeleton edge weights by
  // c·t/r_s (t the spacing, r_s the mean length of its skeleton edges): the same as
  // giving the unnormalized method those weights.
  const Mesh m = make_capsule(1, 8, 16, 32);
  const auto c = test::capsule_bend(m);
  const SkeletonEdges edges = correlate_skeleton(m, capsule_skeleton(8));
  SkeletonEdges scaled = edges;
  const int points = static_cast<int>(edges.points.rows());
  for (int s = 0; s < points; ++s) {
    double length = 0;
    for (int k = edges.edge_begin[s]; k < edges.edge_begin[s + 1]; ++k)
      length += (m.V.row(edges.edges[k].vertex) - edges.points.row(s)).norm();
    const double factor = 3.0 * edges.spacing * (edges.edge_begin[s + 1] - edges.edge_begin[s]) / length;
    EXPECT_GT(factor, 0.5);  // t/r of this coarse capsule is about 0.4: not a trivial factor
    EXPECT_LT(factor, 2.0);
    for (int k = edges.edge_begin[s]; k < edges.edge_begin[s + 1]; ++k) scaled.edges[k].weight *= factor;
  }
  DeformOptions normalized = skeleton_options(), by_hand = skeleton_options();
  normalized.fan_normalization = 3;
  by_hand.fan_normalization = 0;
  Deformer a(m, normalized, &edges), b(m, by_hand, &scaled), off(m, by_hand, &edges);
  Eigen::MatrixX3d Ua, Ub, Uoff;
  for (Deformer* d : {&a, &b, &off}) d->set_constraints(c.vertices);
  a.solve(c.targets, Ua, iterations(10));
  b.solve(c.targets, Ub, iterations(10));
  off.solve(c.targets, Uoff, iterations(10));
  EXPECT_LT(test::max_distance(Ua, Ub), 1e-9);
  EXPECT_GT(test::max_distance(Ua, Uoff), 1e-3);  // and it does change the result

  DeformOptions negative = skeleton_options();
  negative.fan_normalization = -1;
  EXPECT_THROW(Deformer(m, negative, &edges), InvalidInput);
  // Hand-made skeleton edges without a spacing: a clear error, unless it is off.
  SkeletonEdges no_spacing = edges;
  no_spacing.spacing = 0;
  try {
    Deformer d(m, normalized, &no_spacing);
    ADD_FAILURE() << "no error without a spacing";
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("spacing"));
  }
  EXPECT_NO_THROW(Deformer(m, by_hand, &no_spacing));
}

TEST(SkeletonArap, FanNormalizationKeepsTheFineCapsuleFromStiffening) {
  // Points every mean edge length are 4x denser on the 70,802-vertex capsule than on
  // the 4,034 one; without the normalization the skeleton is 4x stiffer there and
  // after 10 iterations loses more volume than plain ARAP (19% vs 11.5%). With the
  // paper's fixed fans: the Poisson ratio (default) thickens the shortened capsule from
  // the first iteration on and so hides the stiffness (9.1% unnormalized).
  SKELARAP_SHARED_MESH(m, "bench/meshes/capsule_70802.off");
  const auto c = test::capsule_bend(m);
  const Skeleton s = capsule_skeleton(8);
  DeformOptions normalized = skeleton_options();
  normalized.poisson_ratio = 0;
  DeformOptions unnormalized = normalized;
  unnormalized.fan_normalization = 0;
  const DeformResult plain = deform(m, c, DeformOptions{}, iterations(10));
  const DeformResult stiff = deform(m, c, unnormalized, iterations(10), &s);
  const DeformResult skel = deform(m, c, normalized, iterations(10), &s);
  EXPECT_GT(stiff.errors.volume_error, plain.errors.volume_error);
  EXPECT_LT(skel.errors.volume_error, plain.errors.volume_error)
      << "skeleton " << skel.errors.volume_error << " plain " << plain.errors.volume_error;
  EXPECT_LT(skel.errors.edge_error, stiff.errors.edge_error);
}

TEST(SkeletonArap, ABoneThroughAFreePartLeavesATranslationRigid) {
  // Two capsules end to end, one bone through both, the lower one's base translated and
  // the upper one free: the rest shape translated is the answer (the free part follows
  // the held one). The upper part is held at rest until the other has moved; the fan
  // scales measured the bone's stretch across the two, and the result was 0.15 and 0.27
  // off (of a size of 10; with --volume global 0.42), the energy 6.65 from the first
  // iteration. The knots keep to a part too: 4 radii apart, a line between a knot in each
  // part tied the free part's points to the other's, and the result was 5.4-7.0 off.
  const Mesh lower = make_capsule(1, 8, 12, 16);
  for (const double gap : {0.0, 1.0}) {
    const Mesh m = test::concatenate(lower, test::translated(lower, Eigen::RowVector3d(0, 0, 10 + gap)));
    Skeleton bone;
    bone.joints.resize(2, 3);
    bone.joints << 0, 0, 0, 0, 0, 18 + gap;
    bone.bones = {{0, 1}};
    ResolvedConstraints c;
    const Eigen::RowVector3d motion(3, 0, 0);
    for (int v = 0; v < lower.vertex_count(); ++v)
      if (lower.V(v, 2) < 3) c.vertices.push_back(v);
    c.targets.resize(static_cast<Eigen::Index>(c.vertices.size()), 3);
    for (size_t k = 0; k < c.vertices.size(); ++k) c.targets.row(static_cast<Eigen::Index>(k)) = m.V.row(c.vertices[k]) + motion;
    const Eigen::MatrixX3d moved = m.V.rowwise() + motion;
    for (const VolumeConstraint volume : {VolumeConstraint::Off, VolumeConstraint::Global}) {
      for (const double knot_spacing : {0.5, 4.0}) {
        SCOPED_TRACE(testing::Message() << "gap " << gap << ", volume " << static_cast<int>(volume) << ", knot spacing " << knot_spacing);
        DeformOptions o = skeleton_options();
        o.volume = volume, o.knot_spacing = knot_spacing;
        const DeformResult r = deform(m, c, o, iterations(10), &bone);
        EXPECT_LT(test::max_distance(r.U, moved), 1e-9);
      }
    }
  }
}

TEST(SkeletonArap, StepsFollowATwistThatOneSolveCannotSee) {
  // The top turned 360 degrees about the axis: its targets are its rest positions, so one
  // solve gives the rest shape back. In 36 warm-started steps of 10 degrees (deform's
  // DeformSteps, `skelarap deform --steps 36`) skeleton-ARAP's fans turn with the
  // skeleton and the middle of the capsule keeps a full twist, half of it there.
  const Mesh m = make_capsule(1, 8, 16, 24);
  const ResolvedConstraints c = resolve_constraints(parse_constraints(R"({ "groups": [
    { "name": "base", "select": { "box": { "min": [-2,-2,-2], "max": [2,2,0] } } },
    { "name": "top",  "select": { "box": { "min": [-2,-2,8], "max": [2,2,10] } },
      "rotate": { "axis": [0,0,1], "degrees": 360, "center": [0,0,8] } } ] })"), m.V);
  const Skeleton skeleton = capsule_skeleton(8);
  const auto middle_turn_degrees = [&](const Eigen::MatrixX3d& U) {
    std::complex<double> sum = 0;
    for (Eigen::Index v = 0; v < m.V.rows(); ++v)
      if (std::abs(m.V(v, 2) - 4) < 0.3) sum += std::complex<double>(U(v, 0), U(v, 1)) / std::complex<double>(m.V(v, 0), m.V(v, 1));
    return std::abs(std::arg(sum)) * 180 / M_PI;
  };
  const double diagonal = bounding_box_diagonal(m.V);
  const DeformResult once = deform(m, c, skeleton_options(), iterations(10), &skeleton);
  EXPECT_LT(test::max_distance(once.U, m.V), 1e-6 * diagonal);
  EXPECT_EQ(once.steps, 1);

  DeformSteps steps;
  steps.count = 36;
  std::vector<int> seen;
  Eigen::MatrixX3d last;
  steps.on_step = [&](int k, const Eigen::MatrixX3d& U) { seen.push_back(k), last = U; };
  const DeformResult stepped = deform(m, c, skeleton_options(), iterations(10), &skeleton, {}, steps);
  EXPECT_GT(middle_turn_degrees(stepped.U), 90);  // (measured: about 170)
  EXPECT_GT(test::max_distance(stepped.U, m.V), 0.1 * diagonal);
  EXPECT_LT(stepped.errors.handle_error, 1e-9 * diagonal);  // on the final targets
  ASSERT_EQ(seen.size(), 36u);
  for (int k = 1; k <= 36; ++k) EXPECT_EQ(seen[static_cast<size_t>(k - 1)], k);
  EXPECT_EQ(last, stepped.U);
  EXPECT_EQ(stepped.steps, 36);
  EXPECT_EQ(stepped.solve.iterations, 360);  // the steps' iterations summed
  EXPECT_THAT(deform_report_json(m, skeleton_options(), iterations(10), stepped), HasSubstr("\"steps\": 36"));

  // What on_step throws reaches the caller; a count out of range is refused.
  steps.on_step = [](int k, const Eigen::MatrixX3d&) {
    if (k == 3) throw IoError("frame 3 cannot be written");
  };
  EXPECT_THROW(deform(m, c, skeleton_options(), iterations(2), &skeleton, {}, steps), IoError);
  for (int bad : {0, -1, 100001}) {
    steps.count = bad;
    EXPECT_THROW(deform(m, c, skeleton_options(), iterations(2), &skeleton, {}, steps), InvalidInput) << bad;
  }
}

TEST(SkeletonArap, TheSolveRunsOnTwoThreadsOnThePapersModels) {
  // The elimination tree of skeleton-ARAP's system must split for the solve's two
  // threads like plain ARAP's. On the 5k cactus its first branch below the top
  // separator was lopsided (an arm's 611 nodes beside 4,284) and the solve ran serially
  // at 1.8x ARAP's time; the split is now found one branch lower (etree_split.cpp).
  const std::filesystem::path data = std::filesystem::path(SKELARAP_SOURCE_DIR) / "data";
  struct Model {
    const char *mesh, *constraints, *skeleton;
  };
  for (const Model& model : {Model{"meshes/cactus_5k.obj", "cactus_5k.constraints.json", "cactus_5k.skeleton.json"},
                             Model{"meshes/horse_tri.off", "horse.constraints.json", "horse.skeleton.json"},
                             Model{"bench/meshes/capsule_4034.off", nullptr, nullptr}}) {
    SCOPED_TRACE(model.mesh);
    SKELARAP_SHARED_MESH(m, model.mesh);
    const ResolvedConstraints c = model.constraints ? resolve_constraints(read_constraints(data / model.constraints), m.V)
                                                    : test::capsule_bend(m);
    const Skeleton s = model.skeleton ? read_skeleton(data / model.skeleton) : capsule_skeleton(8);
    const SkeletonEdges edges = correlate_skeleton(m, s);
    Deformer arap(m, DeformOptions{}), skeleton(m, skeleton_options(), &edges);
    arap.set_constraints(c.vertices);
    skeleton.set_constraints(c.vertices);
    EXPECT_EQ(arap.solve_parts(), 2);
    EXPECT_EQ(skeleton.solve_parts(), 2);
  }
}

TEST(SkeletonArap, TheSolvesTwoPartsAreEvenOnTheLargestProtocolCapsule) {
  // The parallel solve waits for its larger part. METIS lets a separator's larger side
  // be 1.2x the mean: on the 70,802-vertex capsule skeleton-ARAP's sides came out
  // 23,608 : 27,009 nodes, its larger part with 1,149,338 factor entries against
  // 990,779 and ARAP's 1,041,473. A lopsided separator is now computed again with a
  // tighter bound (sparse_cholesky.cpp, top_separator).
  SKELARAP_SHARED_MESH(m, "bench/meshes/capsule_70802.off");
  const ResolvedConstraints c = test::capsule_bend(m);
  const SkeletonEdges edges = correlate_skeleton(m, read_skeleton(test::shared_dir() / "bench/capsule.skeleton.json"));
  Deformer arap(m, DeformOptions{}), skeleton(m, skeleton_options(), &edges);
  for (Deformer* d : {&arap, &skeleton}) {
    d->set_constraints(c.vertices);
    const std::array<long, 3> parts = d->solve_part_entries();
    SCOPED_TRACE(d == &arap ? "arap" : "skeleton-arap");
    EXPECT_EQ(parts[0] + parts[1] + parts[2], d->factor_nonzeros());
    ASSERT_GT(std::min(parts[0], parts[1]), 0);
    EXPECT_LE(static_cast<double>(std::max(parts[0], parts[1])) / std::min(parts[0], parts[1]), 1.03)
        << parts[0] << " : " << parts[1] << " (top " << parts[2] << ")";
  }
}

TEST(SkeletonArap, TheSolveRunsOnTwoThreadsOnTheArmadilloWithJointPoints) {
  // data/armadillo.skeleton.json is what `skelarap extract-skeleton` gives for the
  // armadillo. Its free graph with the knots and joint points is disconnected, and the
  // components other than the largest joined the smaller side, which METIS had numbered
  // 1: they sat between the two
  // sides' trees, the factor was no longer postordered, and the solve ran on one thread
  // (1.42-1.49x ARAP's iteration instead of 1.09-1.11x). The other components now join side 0.
  // The solve waits for its larger part: METIS's first separator left 20,146 : 14,101
  // nodes, and the tighter second one (0.4% off) was refused for being 1.54x larger (142
  // nodes against 92), which left the parts 0.73 : 1. A second separator up to twice the
  // first is now taken: parts 0.89 : 1.
  SKELARAP_SHARED_MESH(m, "meshes/armadillo.obj");
  const std::filesystem::path data = std::filesystem::path(SKELARAP_SOURCE_DIR) / "data";
  const ResolvedConstraints c = resolve_constraints(read_constraints(data / "armadillo_hands.constraints.json"), m.V);
  SkeletonOptions with_joints;
  with_joints.joint_points = true;
  const SkeletonEdges edges = correlate_skeleton(m, read_skeleton(data / "armadillo.skeleton.json"), with_joints);
  ASSERT_GT(edges.joint_point_count, 0);
  Deformer skeleton(m, skeleton_options(), &edges);
  skeleton.set_constraints(c.vertices);
  EXPECT_EQ(skeleton.solve_parts(), 2);
  const std::array<long, 3> parts = skeleton.solve_part_entries();
  EXPECT_GT(std::min(parts[0], parts[1]), 0.85 * std::max(parts[0], parts[1]));
}

TEST(SkeletonArap, ASpacingTooFineForTheStretchWindowsIsRefusedBeforeItTakesTheMemory) {
  // A point's stretch window (Poisson's ratio) holds about 4 radii / spacing pairs, so
  // the windows grow with the square of the point count: a spacing of 1e-4 on the
  // capsule (80,000 points) was killed for memory with no message.
  const Mesh m = make_capsule(1, 8, 16, 32);
  SkeletonOptions fine;
  fine.spacing = 1e-3;  // 8,000 points
  const SkeletonEdges edges = correlate_skeleton(m, capsule_skeleton(8), fine);
  try {
    Deformer d(m, skeleton_options(), &edges);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("the skeleton spacing is too fine for them; give a larger spacing, or poisson_ratio 0"));
  }
  DeformOptions no_fan_scales = skeleton_options();
  no_fan_scales.poisson_ratio = 0;
  EXPECT_NO_THROW(Deformer(m, no_fan_scales, &edges));
}
