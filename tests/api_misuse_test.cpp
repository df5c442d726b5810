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
#include <skelarap/skeleton_extraction.h>
#include <skelarap/volume_regions.h>

#include <functional>
#include <limits>
#include <string>
#include <thread>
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
  // solve(), set_constraints() and energy() would change the state under the solve; a
  // move or an assignment freed it (a crash in the next pass of Anderson's history).
  const Mesh m = make_capsule(1, 8, 16, 24);
  const ResolvedConstraints c = test::capsule_bend(m);
  Deformer reference(m), d(m);
  reference.set_constraints(c.vertices), d.set_constraints(c.vertices);
  SolveOptions plain;
  plain.iterations = 6;
  Eigen::MatrixX3d expected;
  reference.solve(c.targets, expected, plain);
  const std::string inside = " called from inside this Deformer's solve() (from its progress callback)";
  const std::string moving = "a Deformer cannot be moved or assigned while it is in solve()";
  struct Call {
    std::string name;
    std::function<void()> call;
    std::string message;
  };
  const std::vector<Call> calls = {
      {"solve()", [&] { Eigen::MatrixX3d inner; d.solve(c.targets, inner, plain); }, "solve()" + inside},
      {"set_constraints()", [&] { d.set_constraints(c.vertices); }, "set_constraints()" + inside},
      {"energy()", [&] { d.energy(m.V); }, "energy()" + inside},
      {"move out", [&] { Deformer stolen = std::move(d); }, moving},
      {"assign over", [&] { d = Deformer(m); }, moving},
      {"assign from", [&] { Deformer other(m); other = std::move(d); }, moving},
  };
  for (const Call& call : calls) {
    SolveOptions calling = plain;
    int iterations = 0;
    calling.progress = [&](int, double) {
      ++iterations;
      call.call();
    };
    Eigen::MatrixX3d U;
    EXPECT_THAT([&] { d.solve(c.targets, U, calling); }, ::testing::ThrowsMessage<InvalidInput>(HasSubstr(call.message)));
    EXPECT_EQ(iterations, 1) << call.name;
    Eigen::MatrixX3d after;
    d.solve(c.targets, after, plain);  // still this deformer, working as before
    EXPECT_EQ(after, expected) << call.name;
  }
  Deformer moved = std::move(d);  // outside a call, moves go on as ever
  Eigen::MatrixX3d after;
  moved.solve(c.targets, after, plain);
  EXPECT_EQ(after, expected);
}

// Reset from its own progress callback, a Deformer freed the state that the solve went
// on to use (a crash, or heap corruption, later). A destructor cannot throw: it stops.
TEST(ApiMisuseDeathTest, ADeformerDestroyedInItsOwnCallStopsTheProcessWithAMessage) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");  // (TBB's threads: no plain fork)
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  EXPECT_DEATH(
      {
        auto d = std::make_unique<Deformer>(m);
        d->set_constraints(c.vertices);
        SolveOptions so;
        so.iterations = 3;
        so.progress = [&](int, double) { d.reset(); };
        Eigen::MatrixX3d U;
        d->solve(c.targets, U, so);
      },
      "a Deformer was destroyed while it was in solve\\(\\), set_constraints\\(\\) or energy\\(\\)");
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
                ThrowsMessage<InvalidInput>(HasSubstr("targets_part_way: the constraints' targets: 1 rows, expected 40")));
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

// A group made in code met none of parse_constraints' checks: a zero rotation axis became
// a scaling (the targets at half their distance from the centre after 60°), a negative
// sphere radius selected nothing, a negative vertex index was read before the mesh.
TEST(ApiMisuse, AConstraintGroupMadeInCodeIsHeldToTheFilesRules) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto group_of = [](const std::function<void(ConstraintGroup&)>& change) {
    ConstraintGroup g;
    g.name = "twist";
    g.select.vertices = {3};
    change(g);
    ConstraintSet set;
    set.groups.push_back(g);
    return set;
  };
  const auto rotation_about = [&](const Eigen::Vector3d& axis) {
    return group_of([&](ConstraintGroup& g) {
      Rotation r;
      r.axis = axis;
      r.degrees = 60;
      g.motion = Motion{r, Eigen::Vector3d::Zero()};
    });
  };
  EXPECT_THAT([&] { resolve_constraints(rotation_about(Eigen::Vector3d::Zero()), m.V); },
              ThrowsMessage<InvalidInput>(HasSubstr("group \"twist\": the rotation axis (0, 0, 0) must be finite and not zero")));
  EXPECT_THAT([&] { resolve_constraints(rotation_about(Eigen::Vector3d(std::nan(""), 0, 1)), m.V); },
              ThrowsMessage<InvalidInput>(HasSubstr("must be finite and not zero")));
  EXPECT_NO_THROW(resolve_constraints(rotation_about(Eigen::Vector3d(0, 0, 1e-200)), m.V));  // a direction all the same
  EXPECT_THAT([&] { resolve_constraints(group_of([](ConstraintGroup& g) { g.select.spheres.push_back({{0, 0, 0}, -1}); }), m.V); },
              ThrowsMessage<InvalidInput>(HasSubstr("group \"twist\": sphere radius must be >= 0, got -1")));
  EXPECT_THAT([&] { resolve_constraints(group_of([](ConstraintGroup& g) { g.select.vertices = {5, -2}; }), m.V); },
              ThrowsMessage<InvalidInput>(HasSubstr("group \"twist\" selects vertex -2: vertex indices count from 0")));
  EXPECT_THAT([&] { resolve_constraints(group_of([](ConstraintGroup& g) { g.select.bones.push_back({"spine", 0.0}); }), m.V); },
              ThrowsMessage<InvalidInput>(HasSubstr("the min_weight of bone \"spine\" must be in (0, 1], got 0")));
}

// NaN positions measured as met: a handle error of 0 and no folded edge, so that a
// check of handle_error < 1e-9 passed on a NaN result.
TEST(ApiMisuse, TheErrorFiguresRefuseDeformedPositionsThatAreNotFiniteNamingTheVertex) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const ResolvedConstraints c = test::capsule_bend(m);
  const DeformationMeter meter(m);
  for (const int bad_vertex : {c.vertices[0], free_middle_vertex(m, c)}) {
    for (const double bad : {std::numeric_limits<double>::quiet_NaN(), -std::numeric_limits<double>::infinity()}) {
      Eigen::MatrixX3d U = m.V;
      U(bad_vertex, 1) = bad;
      const std::string vertex = "vertex " + std::to_string(bad_vertex) + " is at (";
      EXPECT_THAT([&] { measure_deformation(m, U, c.vertices, c.targets); },
                  ThrowsMessage<InvalidInput>(HasSubstr("measure_deformation: the deformed positions: " + vertex)));
      EXPECT_THAT([&] { meter.measure(U, c.vertices, c.targets); },
                  ThrowsMessage<InvalidInput>(HasSubstr("measure_deformation: the deformed positions: " + vertex)));
      EXPECT_THAT([&] { folded_edges(m.V, U, m.F); }, ThrowsMessage<InvalidInput>(HasSubstr("folded_edges: the deformed positions: " + vertex)));
      EXPECT_THAT([&] { edge_length_error(m.V, U, unique_edges(m.F)); },
                  ThrowsMessage<InvalidInput>(HasSubstr("edge_length_error: the deformed positions: " + vertex)));
      if (bad_vertex == c.vertices[0])
        EXPECT_THAT([&] { max_target_error(U, c.vertices, c.targets); },
                    ThrowsMessage<InvalidInput>(HasSubstr("max_target_error: constrained vertex " + std::to_string(bad_vertex))));
      else
        EXPECT_GT(max_target_error(U, c.vertices, c.targets), 1);  // only the constrained rows count there
    }
  }
  EXPECT_EQ(meter.measure(m.V, c.vertices, c.targets).folded.count, 0);  // finite positions measure as before
}

// skeleton_json wrote [null, 0, 0] for a NaN joint and bones past the joints, in files that
// read_skeleton then refused.
TEST(ApiMisuse, ASkeletonThatWouldNotReadBackIsNotWritten) {
  Skeleton s = test::z_axis_chain({0, 4, 8});
  EXPECT_EQ(parse_skeleton(skeleton_json(s)).bones, s.bones);
  Skeleton nan_joint = s;
  nan_joint.joints(0, 0) = std::nan("");
  EXPECT_THAT([&] { skeleton_json(nan_joint); }, ThrowsMessage<InvalidInput>(HasSubstr("cannot write skeleton: joint 0 has a non-finite")));
  Skeleton past = s;
  past.bones.push_back({0, 7});
  EXPECT_THAT([&] { skeleton_json(past); }, ThrowsMessage<InvalidInput>(HasSubstr("cannot write skeleton: bone 2")));
}

// The guard was a plain bool: a call from another thread during a solve raced with it, and
// when refused was told it came "from its progress callback".
TEST(ApiMisuse, ACallFromAnotherThreadDuringASolveIsRefusedAsSuch) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const ResolvedConstraints c = test::capsule_bend(m);
  Deformer d(m);
  d.set_constraints(c.vertices);
  SolveOptions so;
  so.iterations = 3;
  std::vector<std::string> refused;
  so.progress = [&](int iteration, double) {
    if (iteration != 1) return;
    // The other thread calls while this one is inside solve() (held here until it is done).
    std::thread other([&] {
      for (const auto& call : std::vector<std::function<void()>>{
               [&] { Eigen::MatrixX3d U; d.solve(c.targets, U); },
               [&] { d.set_constraints(c.vertices); },
               [&] { d.energy(m.V); }}) {
        try {
          call();
          refused.push_back("(not refused)");
        } catch (const InvalidInput& e) {
          refused.push_back(e.what());
        }
      }
    });
    other.join();
  };
  Eigen::MatrixX3d U;
  const SolveReport report = d.solve(c.targets, U, so);
  EXPECT_EQ(report.iterations, 3);  // the solve went on
  ASSERT_EQ(refused.size(), 3u);
  for (const std::string& message : refused)
    EXPECT_THAT(message, HasSubstr("called while another thread is in a call of this Deformer: one Deformer is for one "
                                   "thread at a time"));
  EXPECT_THAT(refused[0], ::testing::StartsWith("solve()"));
  EXPECT_THAT(refused[1], ::testing::StartsWith("set_constraints()"));
  EXPECT_NO_THROW(d.energy(m.V));  // free again once the solve returned
}

// A negative count ran no iteration, windows above 8 ran as 8, a NaN tolerance never stopped.
TEST(ApiMisuse, SolveOptionsOutOfTheirRangesAreRefusedNamingTheField) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const ResolvedConstraints c = test::capsule_bend(m);
  Deformer d(m);
  d.set_constraints(c.vertices);
  const auto refused = [&](const std::function<void(SolveOptions&)>& change, const std::string& message) {
    SolveOptions so;
    change(so);
    Eigen::MatrixX3d U;
    EXPECT_THAT([&] { d.solve(c.targets, U, so); }, ThrowsMessage<InvalidInput>(HasSubstr(message)));
  };
  refused([](SolveOptions& so) { so.iterations = -1; }, "SolveOptions::iterations is -1: give 0 or more");
  refused([](SolveOptions& so) { so.anderson_window = 9; }, "SolveOptions::anderson_window is 9: give 0 (off) to 8");
  refused([](SolveOptions& so) { so.anderson_window = -1; }, "SolveOptions::anderson_window is -1");
  refused([](SolveOptions& so) { so.tolerance = std::nan(""); }, "SolveOptions::tolerance is nan");
  refused([](SolveOptions& so) { so.tolerance = -1e-3; }, "SolveOptions::tolerance is -0.001");
  SolveOptions edge;
  edge.iterations = 0;
  edge.anderson_window = 8;
  Eigen::MatrixX3d U;
  EXPECT_NO_THROW(d.solve(c.targets, U, edge));
}

// Edges without their points' bones (made or trimmed in code) set up with the axis knots
// and the Poisson windows silently off: 56 unknowns instead of 20 on the 4k capsule, and
// another volume.
TEST(ApiMisuse, SkeletonEdgesWithoutTheBonesOfTheirPointsAreRefused) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const SkeletonEdges edges = correlate_skeleton(m, test::z_axis_chain({0, 4, 8}));
  ASSERT_GT(edges.points.rows(), 2);
  EXPECT_NO_THROW(Deformer fine(m, skeleton_arap(), &edges));
  const auto refused = [&](const std::function<void(SkeletonEdges&)>& change, const std::string& message) {
    SkeletonEdges changed = edges;
    change(changed);
    EXPECT_THAT([&] { Deformer d(m, skeleton_arap(), &changed); }, ThrowsMessage<InvalidInput>(HasSubstr(message)));
  };
  refused([](SkeletonEdges& e) { e.point_bone.clear(); }, "SkeletonEdges::point_bone has 0 entries for");
  refused([](SkeletonEdges& e) { e.bone_radius.clear(); },
          "skeleton point 0 has the bone index 0 (SkeletonEdges::point_bone), but SkeletonEdges::bone_radius gives the radii of 0 bones");
  refused([](SkeletonEdges& e) { e.point_bone[1] = 5; }, "skeleton point 1 has the bone index 5");
  refused([](SkeletonEdges& e) { e.bone_radius[0] = std::nan(""); }, "has the radius nan (SkeletonEdges::bone_radius)");
  refused([](SkeletonEdges& e) { e.point_joint.assign(1, -1); }, "SkeletonEdges::point_joint has 1 entries");
}

// deform() named targets_part_way for targets of another count, and targets_part_way fell
// back to straight lines for group entries past the recorded motions (a twist dragged in
// steps unwound).
TEST(ApiMisuse, ConstraintsThatDoNotHangTogetherAreRefusedByTheCallMade) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  ResolvedConstraints c = test::capsule_bend(m);
  ResolvedConstraints few = c;
  few.targets.conservativeResize(4, 3);
  EXPECT_THAT([&] { deform(m, few, {}); },
              ThrowsMessage<InvalidInput>(HasSubstr("deform: the constraints' targets: 4 rows, expected " +
                                                    std::to_string(c.vertices.size()))));
  ASSERT_FALSE(c.motions.empty());
  ResolvedConstraints stray = c;
  stray.group.back() = 77;
  EXPECT_THAT([&] { targets_part_way(stray, m.V, 0.5); },
              ThrowsMessage<InvalidInput>(HasSubstr("targets_part_way: constrained vertex " + std::to_string(c.vertices.back()) +
                                                    " is in group 77, but the constraints record the motions of")));
  ResolvedConstraints short_groups = c;
  short_groups.group.pop_back();
  EXPECT_THAT([&] { deform(m, short_groups, {}, {}, nullptr, {}, DeformSteps{4, {}}); },
              ThrowsMessage<InvalidInput>(HasSubstr("deform: the constraints have")));
  ResolvedConstraints in_code{c.vertices, c.targets, {}, {}, {}};  // no motions: straight lines, as documented
  EXPECT_NO_THROW(targets_part_way(in_code, m.V, 0.5));
}

// A bad corner index read as boundary edges (check_closed) or as an edge of vertex -3.
TEST(ApiMisuse, TopologyQueriesRefuseANegativeCornerIndex) {
  Mesh m = make_capsule(1, 8, 16, 24);
  m.F(5, 1) = -3;
  EXPECT_THAT([&] { check_closed(m); }, ThrowsMessage<InvalidInput>(HasSubstr("check_closed: face 5 has vertex index -3")));
  EXPECT_THAT([&] { unique_edges(m.F); }, ThrowsMessage<InvalidInput>(HasSubstr("unique_edges: face 5 has vertex index -3")));
}
