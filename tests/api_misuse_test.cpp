// The library API under misuse: arrays of another mesh or correlation, positions that
// are not finite or beyond the coordinate range. Each is refused with InvalidInput
// naming the element, never read out of bounds or turned into a plausible number, and
// a Deformer that refused a call is as it was.

#include "test_util.h"

#include <skelarap/deform.h>
#include <skelarap/deformer.h>
#include <skelarap/errors.h>
#include <skelarap/metrics.h>

#include <limits>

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
