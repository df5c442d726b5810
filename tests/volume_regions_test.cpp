#include "test_util.h"

#include <skelarap/deform.h>
#include <skelarap/errors.h>
#include <skelarap/volume_regions.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <numbers>
#include <random>

using namespace skelarap;
using ::testing::HasSubstr;

namespace {
// The capsule's axis split at z = 3 into two bones: an asymmetric split of the bend.
Skeleton two_bone_capsule_skeleton() {
  return parse_skeleton(R"({"joints":[[0,0,0],[0,0,3],[0,0,8]],"bones":[[0,1],[1,2]]})");
}

DeformOptions skeleton_volume_options(VolumeConstraint v) {
  DeformOptions o;
  o.method = Method::SkeletonArap;
  o.volume = v;
  return o;
}

double max_abs(const Eigen::VectorXd& v) { return v.cwiseAbs().maxCoeff(); }
}  // namespace

TEST(VolumeRegions, PartitionTheEnclosedVolume) {
  const Mesh m = make_capsule(1, 8, 24, 48);
  const SkeletonEdges s = correlate_skeleton(m, two_bone_capsule_skeleton());
  const VolumeRegions r = bone_volume_regions(m, s);
  ASSERT_EQ(r.count, 2);
  EXPECT_EQ(r.region_bone, (std::vector<int>{0, 1}));
  EXPECT_EQ(r.loop_count(), 1);  // one cut loop around z = 3
  // At rest: the regions are the capsule below and above z ≈ 3.
  const Eigen::VectorXd rest = region_volumes(r, m.V, m.F);
  const double pi = std::numbers::pi;
  EXPECT_NEAR(rest[0] / (pi * (3 + 2.0 / 3)), 1.0, 0.03);
  EXPECT_NEAR(rest[1] / (pi * (5 + 2.0 / 3)), 1.0, 0.03);
  EXPECT_NEAR(rest.sum(), signed_volume(m.V, m.F), 1e-12 * std::abs(rest.sum()));
  // After any displacement the regions still add up to the whole (the fans cancel).
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0, 0.2);
  Eigen::MatrixX3d V = m.V;
  for (Eigen::Index i = 0; i < V.size(); ++i) V.data()[i] += noise(rng);
  const Eigen::VectorXd moved = region_volumes(r, V, m.F);
  EXPECT_NEAR(moved.sum(), signed_volume(V, m.F), 1e-12 * std::abs(rest.sum()));
  EXPECT_GT(max_abs(moved - rest), 1e-3);  // the displacement did change them
}

TEST(VolumeRegions, PerBoneHoldsEveryRegionWhereGlobalLetsVolumeMove) {
  const Mesh m = make_capsule(1, 8, 24, 48);
  const auto c = test::capsule_bend(m);
  const Skeleton sk = two_bone_capsule_skeleton();
  for (int iterations : {3, 10}) {
    SolveOptions so;
    so.iterations = iterations;
    const DeformResult per_bone = deform(m, c, skeleton_volume_options(VolumeConstraint::PerBone), so, &sk);
    ASSERT_EQ(per_bone.region_volume_errors.size(), 2);
    EXPECT_LT(max_abs(per_bone.region_volume_errors), 1e-10) << iterations << " iterations";
    EXPECT_LT(per_bone.errors.volume_error, 1e-10);
    EXPECT_LT(per_bone.errors.handle_error, 1e-9);

    // With the global constraint alone the total holds but volume moves between the
    // two regions (the issue measured about 4% on the protocol capsule; here 1.1% after
    // 3 iterations and 0.9% after 10), eight orders of magnitude above per-bone.
    const DeformResult global = deform(m, c, skeleton_volume_options(VolumeConstraint::Global), so, &sk);
    const Eigen::VectorXd moved = region_volume_errors(per_bone.volume_regions, m.V, global.U, m.F);
    EXPECT_LT(global.errors.volume_error, 1e-10);
    EXPECT_GT(max_abs(moved), 0.005) << iterations << " iterations";
  }
}

TEST(VolumeRegions, PerBoneHeldAfterEveryWarmStartedIteration) {
  const Mesh m = make_capsule(1, 8, 16, 32);
  const auto c = test::capsule_bend(m);
  const SkeletonEdges s = correlate_skeleton(m, two_bone_capsule_skeleton());
  DeformOptions o = skeleton_volume_options(VolumeConstraint::PerBone);
  o.volume_scale = 1.05;
  Deformer d(m, o, &s);
  d.set_constraints(c.vertices);
  Eigen::MatrixX3d U;
  SolveOptions so;
  so.iterations = 1;
  for (int it = 0; it < 12; ++it) {
    d.solve(c.targets, U, so);
    so.warm_start = true;
    ASSERT_TRUE(U.allFinite());
    EXPECT_LT(max_abs(region_volume_errors(d.volume_regions(), m.V, U, m.F, 1.05)), 1e-10) << "iteration " << it;
  }
}

TEST(VolumeRegions, PerBoneRigidMotionStaysRigid) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const SkeletonEdges s = correlate_skeleton(m, two_bone_capsule_skeleton());
  const auto c = test::rigid_motion_of_capsule_ends(m, 5, Eigen::RowVector3d(-1, 2, 0.5));
  Deformer d(m, skeleton_volume_options(VolumeConstraint::PerBone), &s);
  EXPECT_LT(test::max_distance(test::solve_to_convergence(d, c), c.expected), 1e-6 * bounding_box_diagonal(m.V));
}

TEST(VolumeRegions, PerBoneNeedsTheSkeletonMethodAndAClosedMesh) {
  const Mesh capsule = make_capsule(1, 8, 16, 24);
  DeformOptions arap;
  arap.volume = VolumeConstraint::PerBone;
  try {
    Deformer d(capsule, arap);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("skeleton-arap"));
  }
  const Mesh grid = make_grid(6);
  const SkeletonEdges s = correlate_skeleton(capsule, two_bone_capsule_skeleton());
  EXPECT_THROW(bone_volume_regions(grid, s), MeshError);
  EXPECT_EQ(parse_volume_constraint("per-bone"), VolumeConstraint::PerBone);
  EXPECT_EQ(to_string(VolumeConstraint::PerBone), "per-bone");
}

TEST(VolumeRegions, CliReportsTheErrorOfEachRegion) {
  test::TempDir dir;
  write_mesh(dir / "capsule.off", make_capsule(1, 8, 16, 24));
  write_text_file_atomically(dir / "two.json", R"({"joints":[[0,0,0],[0,0,3],[0,0,8]],"bones":[[0,1],[1,2]]})");
  write_text_file_atomically(dir / "bend.json", R"({"groups":[
      {"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},
      {"name":"top","select":{"box":{"min":[-2,-2,8],"max":[2,2,10]}},"translate":[5,0,-3]}]})");
  const auto run = test::cli("deform " + test::quote(dir / "capsule.off") + " -c " + test::quote(dir / "bend.json") +
                             " -m skeleton-arap -s " + test::quote(dir / "two.json") + " --volume per-bone -n 3 --report " +
                             test::quote(dir / "report.json") + " -o " + test::quote(dir / "out.off"));
  ASSERT_EQ(run.status, 0) << run.output;
  std::ifstream in(dir / "report.json");
  const auto report = nlohmann::json::parse(in);
  ASSERT_EQ(report["volume_regions"].size(), 2u);
  for (const auto& region : report["volume_regions"]) EXPECT_LT(region["volume_error"].get<double>(), 1e-10);
  EXPECT_EQ(report["volume_constraint"], "per-bone");
}

TEST(VolumeRegions, RegionWithoutPositiveRestVolumeIsWarnedAbout) {
  // On the 5k cactus, the branched skeleton's region at the right arm's base closes to
  // a negative volume at rest (irregular cut loops near the joint): the result says so.
  SKELARAP_SHARED_MESH(mesh, "meshes/cactus_5k.obj");
  const std::filesystem::path data = std::filesystem::path(SKELARAP_SOURCE_DIR) / "data";
  const Skeleton skeleton = read_skeleton(data / "cactus_5k.skeleton.json");
  const ResolvedConstraints c = resolve_constraints(read_constraints(data / "cactus_5k.constraints.json"), mesh.V);
  SolveOptions so;
  so.iterations = 1;
  const DeformResult r = deform(mesh, c, skeleton_volume_options(VolumeConstraint::PerBone), so, &skeleton);
  const Eigen::VectorXd rest = region_volumes(r.volume_regions, mesh.V, mesh.F);
  int non_positive = 0;
  for (Eigen::Index k = 0; k < rest.size(); ++k) non_positive += !(rest[k] > 0);
  ASSERT_GT(non_positive, 0) << "the case this test is about is gone";
  ASSERT_EQ(static_cast<int>(r.warnings.size()), non_positive);
  EXPECT_THAT(r.warnings[0], HasSubstr("per-bone volume: region"));
  EXPECT_THAT(r.warnings[0], HasSubstr("of the volume at rest"));
  // The capsule's two regions are both positive: no warning.
  const Mesh m = make_capsule(1, 8, 24, 48);
  const Skeleton two = two_bone_capsule_skeleton();
  EXPECT_TRUE(deform(m, test::capsule_bend(m), skeleton_volume_options(VolumeConstraint::PerBone), so, &two).warnings.empty());
}
