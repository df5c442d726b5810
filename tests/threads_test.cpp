// The thread cap (skelarap/threads.h): what it reports, and that the results do not
// depend on the number of threads.

#include "test_util.h"

#include <skelarap/deform.h>
#include <skelarap/deformer.h>
#include <skelarap/errors.h>
#include <skelarap/shapes.h>
#include <skelarap/threads.h>

using namespace skelarap;

namespace {

// A bend of the procedural capsule: the bottom held, the top moved sideways.
struct CapsuleBend {
  Mesh mesh = make_capsule(1, 8, 48, 96);  // 4,610 vertices: every loop and the solve run in parallel
  std::vector<int> vertices;
  Eigen::MatrixX3d targets;
  CapsuleBend() {
    std::vector<int> top;
    for (int i = 0; i < mesh.vertex_count(); ++i) {
      if (mesh.V(i, 2) <= 0) vertices.push_back(i);
      if (mesh.V(i, 2) >= 8) top.push_back(i);
    }
    const size_t anchors = vertices.size();
    vertices.insert(vertices.end(), top.begin(), top.end());
    targets.resize(static_cast<Eigen::Index>(vertices.size()), 3);
    for (size_t k = 0; k < vertices.size(); ++k)
      targets.row(static_cast<Eigen::Index>(k)) = mesh.V.row(vertices[k]) + (k < anchors ? Eigen::RowVector3d(0, 0, 0)
                                                                                            : Eigen::RowVector3d(4, 0, -2));
  }
};

// The result of `options` (with the capsule's skeleton for skeleton-ARAP) after a cold
// solve of 12 iterations and a warm one of 5, and the number of solve parts.
std::pair<Eigen::MatrixX3d, int> bent(const CapsuleBend& c, const DeformOptions& options) {
  SkeletonEdges edges;
  if (options.method == Method::SkeletonArap) edges = correlate_skeleton(c.mesh, capsule_skeleton(8));
  Deformer d(c.mesh, options, options.method == Method::SkeletonArap ? &edges : nullptr);
  d.set_constraints(c.vertices);
  Eigen::MatrixX3d U;
  SolveOptions so;
  so.iterations = 12;
  d.solve(c.targets, U, so);
  so.iterations = 5;
  so.warm_start = true;
  d.solve(c.targets, U, so);
  return {U, d.solve_parts()};
}

}  // namespace

TEST(Threads, ALimitCapsTheLoopsWhileItLivesAndTheSmallestHolds) {
  const int all = max_threads();
  ASSERT_GE(all, 1);
  {
    const ThreadLimit one(1);
    EXPECT_EQ(max_threads(), 1);
    {
      const ThreadLimit more(3);  // a larger cap inside a smaller one changes nothing
      EXPECT_EQ(max_threads(), 1);
    }
    EXPECT_EQ(max_threads(), 1);
  }
  EXPECT_EQ(max_threads(), all);
  {
    const ThreadLimit many(all + 8);  // above the cores: no more threads than cores
    EXPECT_EQ(max_threads(), all);
  }
  EXPECT_THROW(ThreadLimit(0), InvalidInput);
  EXPECT_THROW(ThreadLimit(-1), InvalidInput);
  // The `--threads N` rule: 0 is no cap, N a cap while it lives.
  EXPECT_EQ(thread_limit_unless_zero(0), nullptr);
  {
    const auto one = thread_limit_unless_zero(1);
    ASSERT_NE(one, nullptr);
    EXPECT_EQ(max_threads(), 1);
  }
  EXPECT_EQ(max_threads(), all);
  EXPECT_THROW(thread_limit_unless_zero(-1), InvalidInput);
}

TEST(Threads, OneThreadGivesTheResultsOfAllToTheBit) {
  if (max_threads() < 2) GTEST_SKIP() << "one core: nothing to compare";
  const CapsuleBend c;
  DeformOptions arap, skeleton_volume, plain_per_bone;
  skeleton_volume.method = Method::SkeletonArap;
  skeleton_volume.volume = VolumeConstraint::Global;
  plain_per_bone.method = Method::SkeletonArap;
  plain_per_bone.volume = VolumeConstraint::PerBone;
  for (const DeformOptions& o : {arap, skeleton_volume, plain_per_bone}) {
    const auto [all, parts] = bent(c, o);
    EXPECT_EQ(parts, 2) << "the two-part solve is what the threads would change";
    const ThreadLimit one(1);
    const auto [serial, serial_parts] = bent(c, o);
    EXPECT_EQ(serial_parts, 2);
    ASSERT_TRUE(all.allFinite());
    EXPECT_EQ(test::max_distance(all, serial), 0.0) << to_string(o.method) << " " << to_string(o.volume);
    EXPECT_GT(test::max_distance(all, c.mesh.V), 1.0);  // it did bend
  }
}
