// The library API under misuse: arrays of another mesh or correlation, positions that
// are not finite or beyond the coordinate range. Each is refused with InvalidInput
// naming the element, never read out of bounds or turned into a plausible number, and
// a Deformer that refused a call is as it was.

#include "test_util.h"

#include <skelarap/deform.h>
#include <skelarap/deformer.h>
#include <skelarap/errors.h>
#include <skelarap/laplacian.h>
#include <skelarap/metrics.h>
#include <skelarap/volume_regions.h>

#include <functional>
#include <limits>
#include <string>
#include <utility>
#include <vector>

using namespace skelarap;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

namespace {

// The free vertex of the capsule bend nearest to (1, 0, 4), mid-way along the capsule.
int free_middle_vertex(const Mesh& m, const ResolvedConstraints& c) {
  int best = -1;
  for (int v = 0; v < m.vertex_count(); ++v) {
    if (std::binary_search(c.vertices.begin(), c.vertices.end(), v)) continue;
    if (best < 0 || (m.V.row(v) - Eigen::RowVector3d(1, 0, 4)).norm() < (m.V.row(best) - Eigen::RowVector3d(1, 0, 4)).norm())
      best = v;
  }
  return best;
}

DeformOptions skeleton_arap() {
  DeformOptions o;
  o.method = Method::SkeletonArap;
  return o;
}

}  // namespace

// energy() clamps each node's term at 0 (round-off below zero); a NaN term came out 0
// there, so that a U with a NaN or infinite vertex had about the rest energy (3e-14).
TEST(ApiMisuse, EnergyRefusesAPositionThatIsNotFiniteOrTooLargeNamingTheVertex) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  Deformer d(m);
  for (double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(), 1e200}) {
    Eigen::MatrixX3d U = m.V;
    U(7, 1) = bad;
    EXPECT_THAT([&] { d.energy(U); }, ThrowsMessage<InvalidInput>(HasSubstr("energy(): vertex 7 is"))) << bad;
  }
  EXPECT_LT(d.energy(m.V), 1e-12);  // and it still measures
}

// A warm start from a vertex at 1e200 ran the solve, threw SolverError, and left the
// skeleton points non-finite: every later warm start threw too.
TEST(ApiMisuse, AWarmStartBeyondTheCoordinateRangeIsRefusedAndTheDeformerIsAsItWas) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const ResolvedConstraints c = test::capsule_bend(m);
  const SkeletonEdges edges = correlate_skeleton(m, capsule_skeleton());
  const int v = free_middle_vertex(m, c);
  SolveOptions cold;
  cold.iterations = 5;
  SolveOptions warm = cold;
  warm.warm_start = true;

  Deformer reference(m, skeleton_arap(), &edges), d(m, skeleton_arap(), &edges);
  reference.set_constraints(c.vertices), d.set_constraints(c.vertices);
  Eigen::MatrixX3d start, U;
  reference.solve(c.targets, start, cold);
  d.solve(c.targets, U, cold);
  Eigen::MatrixX3d expected = start;
  reference.solve(c.targets, expected, warm);

  for (double bad : {1e200, std::numeric_limits<double>::infinity()}) {
    Eigen::MatrixX3d far = start;
    far(v, 0) = bad;
    EXPECT_THAT([&] { d.solve(c.targets, far, warm); },
                ThrowsMessage<InvalidInput>(HasSubstr("the warm start: vertex " + std::to_string(v) + " is")));
  }
  Eigen::MatrixX3d again = start;
  d.solve(c.targets, again, warm);
  EXPECT_EQ(again, expected);
  EXPECT_EQ(d.skeleton_positions(), reference.skeleton_positions());
}

// An exception thrown by the progress callback (the Python module's Ctrl-C) ends the
// solve: U is as it was given, and the next solve, cold or warm, gives what a fresh
// deformer gives, to the bit (skeleton points, fan scales and the volume multiplier left
// part-way do not leak into it: a warm start from the caller's U fitted the part-way
// skeleton points to it).
TEST(ApiMisuse, AnExceptionFromTheProgressCallbackLeavesUAndTheNextSolveAsTheyWere) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const ResolvedConstraints c = test::capsule_bend(m);
  const SkeletonEdges edges = correlate_skeleton(m, capsule_skeleton());
  DeformOptions o = skeleton_arap();
  o.volume = VolumeConstraint::Global;
  SolveOptions cold;
  cold.iterations = 8;
  Deformer reference(m, o, &edges), d(m, o, &edges);
  reference.set_constraints(c.vertices), d.set_constraints(c.vertices);
  Eigen::MatrixX3d expected;
  reference.solve(c.targets, expected, cold);

  struct Stop {};
  SolveOptions stopped = cold;
  int calls = 0;
  stopped.progress = [&](int it, double) {
    ++calls;
    if (it == 4) throw Stop{};
  };
  Eigen::MatrixX3d U = m.V;
  EXPECT_THROW(d.solve(c.targets, U, stopped), Stop);
  EXPECT_EQ(calls, 5);
  EXPECT_EQ(U, m.V);
  SolveOptions warm = cold;
  warm.warm_start = true;
  Deformer fresh(m, o, &edges);
  fresh.set_constraints(c.vertices);
  Eigen::MatrixX3d warm_fresh = expected, warm_after_stop = expected;
  fresh.solve(c.targets, warm_fresh, warm);
  EXPECT_THROW(d.solve(c.targets, warm_after_stop, stopped), Stop);
  EXPECT_EQ(warm_after_stop, expected);
  d.solve(c.targets, warm_after_stop, warm);
  EXPECT_EQ(warm_after_stop, warm_fresh);
  Eigen::MatrixX3d again;
  d.solve(c.targets, again, cold);
  EXPECT_EQ(again, expected);
  EXPECT_EQ(d.skeleton_positions(), reference.skeleton_positions());
}

TEST(ApiMisuse, ACallBackIntoTheDeformerFromItsProgressCallbackIsRefusedAndTheSolveStops) {
  // solve(), set_constraints() and energy() would change the state under the solve.
  const Mesh m = make_capsule(1, 8, 16, 24);
  const ResolvedConstraints c = test::capsule_bend(m);
  Deformer reference(m), d(m);
  reference.set_constraints(c.vertices), d.set_constraints(c.vertices);
  SolveOptions plain;
  plain.iterations = 6;
  Eigen::MatrixX3d expected;
  reference.solve(c.targets, expected, plain);
  const std::vector<std::pair<std::string, std::function<void()>>> calls = {
      {"solve()", [&] { Eigen::MatrixX3d inner; d.solve(c.targets, inner, plain); }},
      {"set_constraints()", [&] { d.set_constraints(c.vertices); }},
      {"energy()", [&] { d.energy(m.V); }},
  };
  for (const auto& [name, call] : calls) {
    SolveOptions calling = plain;
    int iterations = 0;
    calling.progress = [&](int, double) {
      ++iterations;
      call();
    };
    Eigen::MatrixX3d U;
    EXPECT_THAT([&] { d.solve(c.targets, U, calling); },
                ::testing::ThrowsMessage<InvalidInput>(
                    HasSubstr(name + " called from inside this Deformer's solve() (from its progress callback)")));
    EXPECT_EQ(iterations, 1) << name;
    Eigen::MatrixX3d after;
    d.solve(c.targets, after, plain);  // the deformer works as before
    EXPECT_EQ(after, expected) << name;
  }
}

// A skeleton point that is not finite was taken in, and the first solve threw
// SolverError ("non-finite positions") instead of the construction naming the point.
TEST(ApiMisuse, ASkeletonPointThatIsNotFiniteIsRefusedNamingIt) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  for (double bad : {std::numeric_limits<double>::quiet_NaN(), 1e200}) {
    SkeletonEdges edges = correlate_skeleton(m, capsule_skeleton());
    edges.points(3, 1) = bad;
    EXPECT_THAT([&] { Deformer refused(m, skeleton_arap(), &edges); },
                ThrowsMessage<InvalidInput>(HasSubstr("skeleton point 3 is"))) << bad;
  }
}

// bone_volume_regions indexed point_bone by the nearest point without checking it: a
// correlation without point_bone (or a negative bone) crashed the per-bone constraint.
TEST(ApiMisuse, PerBoneRegionsRefuseAPointBoneListThatDoesNotNameEveryPointsBone) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  DeformOptions o = skeleton_arap();
  o.volume = VolumeConstraint::PerBone;
  SkeletonEdges none = correlate_skeleton(m, test::z_axis_chain({0, 4, 8}));
  none.point_bone.clear();
  EXPECT_THAT([&] { bone_volume_regions(m, none); }, ThrowsMessage<InvalidInput>(HasSubstr("0 for")));
  EXPECT_THAT([&] { Deformer refused(m, o, &none); }, ThrowsMessage<InvalidInput>(HasSubstr("SkeletonEdges::point_bone")));
  SkeletonEdges negative = correlate_skeleton(m, test::z_axis_chain({0, 4, 8}));
  negative.point_bone[2] = -1;
  EXPECT_THAT([&] { bone_volume_regions(m, negative); },
              ThrowsMessage<InvalidInput>(HasSubstr("skeleton point 2 has the bone index -1")));
  const SkeletonEdges fine = correlate_skeleton(m, test::z_axis_chain({0, 4, 8}));
  EXPECT_EQ(bone_volume_regions(m, fine).count, 2);
}

// The functions that take positions and faces (or edges, or a correlation) apart read
// them by index: positions of another mesh were read out of bounds (a crash, or a
// figure from whatever memory lay there).
TEST(ApiMisuse, VolumesAndErrorFiguresRefusePositionsOfAnotherMesh) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const Eigen::MatrixX3d few = m.V.topRows(10);
  EXPECT_THAT([&] { signed_volume(few, m.F); }, ThrowsMessage<InvalidInput>(HasSubstr("signed_volume: face")));
  EXPECT_THAT([&] { signed_volume(few, m.F, volume_frame(m.V, m.F)); },
              ThrowsMessage<InvalidInput>(HasSubstr("outside the 10 positions given")));
  EXPECT_THAT([&] { volume_frame(few, m.F); }, ThrowsMessage<InvalidInput>(HasSubstr("volume_frame: face")));
  EXPECT_THAT([&] { signed_volume_gradient(few, m.F); }, ThrowsMessage<InvalidInput>(HasSubstr("signed_volume_gradient: face")));
  Eigen::MatrixX3d G(5, 3);
  EXPECT_THAT([&] { signed_volume_gradient(m.V, m.F, G); }, ThrowsMessage<InvalidInput>(HasSubstr("G: 5 rows")));

  const ResolvedConstraints c = test::capsule_bend(m);
  EXPECT_THAT([&] { measure_deformation(m, few, c.vertices, c.targets); },
              ThrowsMessage<InvalidInput>(HasSubstr("measure_deformation: the deformed positions: 10 rows")));
  EXPECT_THAT([&] { max_target_error(m.V, c.vertices, c.targets.topRows(3)); },
              ThrowsMessage<InvalidInput>(HasSubstr("max_target_error: the targets: 3 rows")));
  EXPECT_THAT([&] { max_target_error(m.V, {m.vertex_count()}, c.targets.topRows(1)); },
              ThrowsMessage<InvalidInput>(HasSubstr("index " + std::to_string(m.vertex_count()))));
  // Through measure_deformation, its messages name it (they said "max_target_error: ...").
  EXPECT_THAT([&] { measure_deformation(m, m.V, {m.vertex_count()}, c.targets.topRows(1)); },
              ThrowsMessage<InvalidInput>(HasSubstr("measure_deformation: the constrained vertex has the index " + std::to_string(m.vertex_count()))));
  // A NaN target dropped out of the maximum (std::max keeps its first argument): a
  // handle error of 0 for a target nowhere. Refused, as an infinite one is.
  for (double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(), 1e200}) {
    Eigen::MatrixX3d targets = c.targets;
    targets(2, 1) = bad;
    EXPECT_THAT([&] { max_target_error(m.V, c.vertices, targets); },
                ThrowsMessage<InvalidInput>(HasSubstr("the target of constrained vertex " + std::to_string(c.vertices[2]) + " (row 2)")))
        << bad;
    EXPECT_THAT([&] { measure_deformation(m, m.V, c.vertices, targets); }, ThrowsMessage<InvalidInput>(HasSubstr("not finite")));
  }
  EXPECT_THAT([&] { edge_length_error(m.V, few, unique_edges(m.F)); },
              ThrowsMessage<InvalidInput>(HasSubstr("edge_length_error: the deformed positions: 10 rows")));
  EXPECT_THAT([&] { edge_length_error(few, few, unique_edges(m.F)); },
              ThrowsMessage<InvalidInput>(HasSubstr("outside the 10 positions given")));
  EXPECT_THAT([&] { folded_edges(m.V, few, m.F); },
              ThrowsMessage<InvalidInput>(HasSubstr("folded_edges: the deformed positions: 10 rows")));
  EXPECT_THAT([&] { folded_edges(few, few, m.F); },
              ThrowsMessage<InvalidInput>(HasSubstr("folded_edges: face ")));

  const SkeletonEdges edges = correlate_skeleton(m, test::z_axis_chain({0, 4, 8}));
  const Eigen::MatrixX3d two_points = edges.points.topRows(2);
  EXPECT_THAT([&] { cross_section_areas(edges, m.V, two_points); },
              ThrowsMessage<InvalidInput>(HasSubstr("cross_section_areas: the skeleton positions: 2 rows")));
  EXPECT_THAT([&] { cross_section_area_error(edges, m.V, few, edges.points); },
              ThrowsMessage<InvalidInput>(HasSubstr("outside the 10 positions given")));
  EXPECT_THAT([&] { skeleton_edge_length_error(edges, m.V, m.V, two_points); },
              ThrowsMessage<InvalidInput>(HasSubstr("skeleton_edge_length_error: the skeleton positions: 2 rows")));
  const VolumeRegions regions = bone_volume_regions(m, edges);
  EXPECT_THAT([&] { region_volumes(regions, few, m.F); }, ThrowsMessage<InvalidInput>(HasSubstr("region_volumes: face")));
  EXPECT_THAT([&] { region_volumes(regions, m.V, m.F.topRows(4)); },
              ThrowsMessage<InvalidInput>(HasSubstr("region_volumes: F: 4 rows")));

  // Regions edited in code: a face's region, a loop index (they were read out of bounds).
  VolumeRegions bad_face = regions;
  bad_face.face_region[0] = -1;
  EXPECT_THAT([&] { region_volumes(bad_face, m.V, m.F); },
              ThrowsMessage<InvalidInput>(HasSubstr("region_volumes: a face has the region index -1")));
  EXPECT_THAT([&] { loop_mean(regions, m.V, regions.loop_count()); },
              ThrowsMessage<InvalidInput>(HasSubstr("loop_mean: the loop index")));
  EXPECT_THAT([&] { loop_mean(regions, few, 0); }, ThrowsMessage<InvalidInput>(HasSubstr("outside the 10 positions given")));

  // With the arrays that belong together, the figures are as before.
  EXPECT_NEAR(signed_volume(m.V, m.F), region_volumes(regions, m.V, m.F).sum(), 1e-9);
  Eigen::MatrixX3d at_rest(c.vertices.size(), 3);
  for (size_t k = 0; k < c.vertices.size(); ++k) at_rest.row(static_cast<Eigen::Index>(k)) = m.V.row(c.vertices[k]);
  EXPECT_EQ(measure_deformation(m, m.V, c.vertices, at_rest).handle_error, 0);
}

TEST(ApiMisuse, TheMeshFunctionsRefuseIndicesPastTheirArrays) {
  // A face corner or an edge end past the vertices made the union-find, the weights'
  // buckets and the Laplacian's triplets write out of bounds (segfault, heap corruption,
  // or nothing seen at all).
  Mesh m = make_capsule(1, 8, 8, 8);
  const int n = m.vertex_count();
  for (int bad : {n, -2}) {
    Mesh broken = m;
    broken.F(10, 1) = bad;
    const std::string index = "index " + std::to_string(bad);
    EXPECT_THAT([&] { connected_components(n, broken.F); }, ThrowsMessage<InvalidInput>(HasSubstr("connected_components: face 10")));
    EXPECT_THAT([&] { edge_weights(broken, Weighting::Uniform); }, ThrowsMessage<InvalidInput>(HasSubstr("edge_weights: face 10")));
    EXPECT_THAT([&] { subdivide_midpoint(broken); }, ThrowsMessage<InvalidInput>(HasSubstr("subdivide_midpoint: face 10")));
    EXPECT_THAT([&] { connected_components(3, std::vector<Edge>{{0, bad}}); },
                ThrowsMessage<InvalidInput>(HasSubstr("an edge has the node " + index + ", outside the 3 nodes")));
    EXPECT_THAT([&] { graph_laplacian(3, {{0, bad, 1.0}}); },
                ThrowsMessage<InvalidInput>(HasSubstr("graph_laplacian: an edge has the node " + index)));
  }
  EXPECT_EQ(connected_components(n, m.F).count, 1);
}

TEST(ApiMisuse, AMovedFromDeformerIsRefusedNotDereferenced) {
  const Mesh m = make_capsule(1, 8, 8, 8);
  const ResolvedConstraints c = test::capsule_bend(m);
  Deformer d(m);
  d.set_constraints(c.vertices);
  Deformer taken = std::move(d);
  Eigen::MatrixX3d U;
  const auto moved = ThrowsMessage<InvalidInput>(HasSubstr("this Deformer was moved from"));
  EXPECT_THAT([&] { d.solve(c.targets, U); }, moved);
  EXPECT_THAT([&] { d.set_constraints(c.vertices); }, moved);
  EXPECT_THAT([&] { d.energy(m.V); }, moved);
  EXPECT_THAT([&] { d.vertex_count(); }, moved);
  EXPECT_THAT([&] { d.warnings(); }, moved);
  EXPECT_THAT([&] { d.factor_nonzeros(); }, moved);
  taken.solve(c.targets, U);  // the state went with the move
  EXPECT_LT(max_target_error(U, c.vertices, c.targets), 1e-9);
  d = std::move(taken);  // and a deformer assigned to it is one again
  EXPECT_EQ(d.vertex_count(), m.vertex_count());
}

TEST(ApiMisuse, AnOptionOutOfItsEnumIsRefusedNamingIt) {
  // An integer cast to an enum was taken for one of the choices, or (GlobalStep 7)
  // crashed the set-up.
  const Mesh m = make_capsule(1, 8, 8, 8);
  DeformOptions o;
  o.global_step = static_cast<GlobalStep>(7);
  EXPECT_THAT([&] { Deformer d(m, o); }, ThrowsMessage<InvalidInput>(HasSubstr("DeformOptions::global_step is 7")));
  o = {};
  o.method = static_cast<Method>(-1);
  EXPECT_THAT([&] { Deformer d(m, o); }, ThrowsMessage<InvalidInput>(HasSubstr("DeformOptions::method is -1")));
  o = {};
  o.weighting = static_cast<Weighting>(2);
  EXPECT_THAT([&] { Deformer d(m, o); }, ThrowsMessage<InvalidInput>(HasSubstr("DeformOptions::weighting is 2")));
}

TEST(ApiMisuse, TargetsPartWayRefusesTargetsThatDoNotMatchTheVertices) {
  // The result had one row per target and was written one row per vertex.
  const Mesh m = make_capsule(1, 8, 8, 8);
  ResolvedConstraints c;
  for (int v = 0; v < 40; ++v) c.vertices.push_back(v);
  c.targets = Eigen::MatrixX3d::Zero(1, 3);
  for (double t : {0.5, 1.0})
    EXPECT_THAT([&] { targets_part_way(c, m.V, t); },
                ThrowsMessage<InvalidInput>(HasSubstr("targets_part_way: the targets: 1 rows, expected 40")));
}

TEST(ApiMisuse, ASkeletonEdgeWeightBeyondTheSolvesRangeIsRefusedNamingTheEdge) {
  // 1e300 failed the factorization as "is every part of the mesh constrained?".
  const Mesh m = make_capsule(1, 8, 16, 24);
  SkeletonEdges edges = correlate_skeleton(m, capsule_skeleton(8));
  edges.edges[3].weight = 1e300;
  EXPECT_THAT([&] { Deformer d(m, skeleton_arap(), &edges); },
              ThrowsMessage<InvalidInput>(HasSubstr("has a weight (1e+300) outside (0, 1e6]")));
  SkeletonOptions o;
  o.max_weight = 1e9;
  EXPECT_THAT([&] { correlate_skeleton(m, capsule_skeleton(8), o); },
              ThrowsMessage<InvalidInput>(HasSubstr("max_weight must be at most 1e6, got 1e+09")));
}
