#include "detail/region_cubics.h"
#include "test_util.h"

#include <skelarap/deform.h>
#include <skelarap/errors.h>
#include <skelarap/volume_regions.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <numbers>
#include <map>
#include <numeric>
#include <random>
#include <set>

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

// Edges of the faces F that are not once in each direction (0: a closed surface).
int open_edges(const Eigen::MatrixX3i& F) {
  std::map<std::pair<int, int>, int> balance;  // (a, b) less (b, a), a < b
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      balance[{std::min(a, b), std::max(a, b)}] += a < b ? 1 : -1;
    }
  return static_cast<int>(std::count_if(balance.begin(), balance.end(), [](const auto& e) { return e.second != 0; }));
}

// The faces of F in `rows`.
Eigen::MatrixX3i face_rows(const Eigen::MatrixX3i& F, const std::vector<int>& rows) {
  Eigen::MatrixX3i out(static_cast<Eigen::Index>(rows.size()), 3);
  for (size_t k = 0; k < rows.size(); ++k) out.row(static_cast<Eigen::Index>(k)) = F.row(rows[k]);
  return out;
}

// A chain of `bones` equal bones along the capsule's axis (z from 0 to 8).
Skeleton capsule_chain(int bones) {
  std::vector<double> heights;
  for (int j = 0; j <= bones; ++j) heights.push_back(8.0 * j / bones);
  return test::z_axis_chain(heights);
}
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
  // Two bones (the regions' cubics) and eight (above detail::kMaxCubicRegions: Newton
  // evaluates the volumes directly).
  const Mesh m = make_capsule(1, 8, 16, 32);
  const auto c = test::capsule_bend(m);
  for (const Skeleton& skeleton : {two_bone_capsule_skeleton(), capsule_chain(8)}) {
    const SkeletonEdges s = correlate_skeleton(m, skeleton);
    DeformOptions o = skeleton_volume_options(VolumeConstraint::PerBone);
    o.volume_scale = 1.05;
    Deformer d(m, o, &s);
    d.set_constraints(c.vertices);
    const int regions = d.volume_regions().count;
    ASSERT_EQ(regions, static_cast<int>(skeleton.bones.size()));
    Eigen::MatrixX3d U;
    SolveOptions so;
    so.iterations = 1;
    for (int it = 0; it < 12; ++it) {
      d.solve(c.targets, U, so);
      so.warm_start = true;
      ASSERT_TRUE(U.allFinite());
      EXPECT_LT(max_abs(region_volume_errors(d.volume_regions(), m.V, U, m.F, 1.05)), 1e-10)
          << regions << " regions, iteration " << it;
    }
  }
}

TEST(VolumeRegions, PerBoneKeepsTheConstrainedVerticesExactlyOnTheirTargets) {
  // Hard constraints put the constrained vertices on their targets exactly, with the
  // per-bone constraint too. In the direct mode (8 regions) the result's rows came from
  // the combination in the volume frame, (x − c)·s + Σ μ D taken back out of it, which
  // moved an anchor whose coordinate the frame's centre rounds (the base, z ≈ −1 about
  // c_z = 4) by an ulp: `skelarap_bench --drags` reported a handle error of 1.1e-16 of
  // the diagonal on the cactus's 9 regions.
  const Mesh m = make_capsule(1, 8, 16, 32);
  const auto c = test::capsule_bend(m);
  for (const Skeleton& skeleton : {two_bone_capsule_skeleton(), capsule_chain(8)}) {
    const SkeletonEdges s = correlate_skeleton(m, skeleton);
    Deformer d(m, skeleton_volume_options(VolumeConstraint::PerBone), &s);
    d.set_constraints(c.vertices);
    Eigen::MatrixX3d U;
    SolveOptions so;
    so.iterations = 3;
    for (int frame = 0; frame < 3; ++frame) {
      const SolveReport r = d.solve(c.targets, U, so);
      so.warm_start = true;
      int off = 0;
      for (size_t k = 0; k < c.vertices.size(); ++k)
        off += U.row(c.vertices[k]) != c.targets.row(static_cast<Eigen::Index>(k));
      EXPECT_EQ(off, 0) << d.volume_regions().count << " regions, frame " << frame;
      EXPECT_EQ(r.handle_error, 0) << d.volume_regions().count << " regions, frame " << frame;
    }
  }
}

// A region whose every vertex is held cannot change its volume, so a volume scale of
// 1.05 leaves it 5% off for good: the multipliers' Newton iteration then ends each
// projection on steps that cannot cut the residual (the Jacobian's row of that region
// is zero). It halved such a step 30 times, each halving an evaluation of the region
// volumes (on the armadillo's 32 regions, 35 evaluations per projection instead of 7,
// and 2.4x the time per iteration); now it stops at the first, which the Jacobian
// predicted to gain nothing. The regions in reach are held all the same.
TEST(VolumeRegions, ARegionOutOfReachCostsNoMoreEvaluationsThanAFewPerGlobalStep) {
  const Mesh m = make_capsule(1, 8, 16, 32);
  // Bone 5's region (z 5..6) and a margin held in place.
  const ResolvedConstraints c = test::holding_in_place(m, test::capsule_bend(m), 4.8, 6.2);
  DeformOptions o = skeleton_volume_options(VolumeConstraint::PerBone);
  o.volume_scale = 1.05;
  SolveOptions so;
  so.iterations = 10;
  so.anderson_window = 0;  // one projection per global step
  const Skeleton sk = capsule_chain(8);
  const DeformResult r = deform(m, c, o, so, &sk);
  ASSERT_EQ(r.region_volume_target_errors.size(), 8);
  ASSERT_EQ(r.region_volume_errors.size(), 8);
  ASSERT_TRUE(r.U.allFinite());
  int held = 0;  // at its rest volume: 0.05 / 1.05 off its target
  for (int k = 0; k < 8; ++k)
    if (std::abs(r.region_volume_target_errors[k] - 0.05 / 1.05) < 1e-12) {
      ++held;
      EXPECT_LT(r.region_volume_errors[k], 1e-10) << "region " << k;  // no change from rest
    } else {
      EXPECT_LT(r.region_volume_target_errors[k], 1e-10) << "region " << k;
      EXPECT_NEAR(r.region_volume_errors[k], 0.05, 1e-10) << "region " << k;  // 1.05x its rest volume
    }
  EXPECT_EQ(held, 1);
  // The report gives both per region, as it gives both of the whole.
  const auto report = nlohmann::json::parse(deform_report_json(m, o, so, r));
  ASSERT_EQ(report["volume_regions"].size(), 8u);
  for (int k = 0; k < 8; ++k) {
    EXPECT_EQ(report["volume_regions"][k]["volume_error"].get<double>(), r.region_volume_errors[k]);
    EXPECT_EQ(report["volume_regions"][k]["volume_target_error"].get<double>(), r.region_volume_target_errors[k]);
  }
  const std::string warnings = ::testing::PrintToString(r.all_warnings());
  EXPECT_THAT(warnings, HasSubstr("1 of 8 regions more than 1e-8 off their target: bone 5's 4.7619%"));
  EXPECT_THAT(warnings, HasSubstr("the sum of the bone regions' volumes"));  // the total's, under per-bone
  // 11 global steps (the initial guess and 10 iterations): 96 evaluations, where each
  // step used to end on 30 failed halvings (502).
  EXPECT_GT(r.solve.volume_evaluations, 11);
  EXPECT_LE(r.solve.volume_evaluations, 11 * 12);
}

// Far from its targets Newton's first steps overshoot by orders of magnitude and need
// many halvings (a volume scale of 1e6 on one bone: 13): the test of the predicted gain
// must leave them be (held to 8 halvings, the protocol's 1,794-vertex capsule ended at
// 0.96x its rest volume). (Two bones at 1e6 end 32% off on this capsule, before that
// test as after it.)
TEST(VolumeRegions, PerBoneReachesAFarTargetThroughManyHalvings) {
  const Mesh m = make_capsule(1, 8, 16, 32);
  const auto c = test::capsule_bend(m);
  const Skeleton one = test::z_axis_chain({0, 8}), two = two_bone_capsule_skeleton();
  for (const Skeleton* sk : {&one, &two})
    for (const double scale : {100.0, sk == &one ? 1e6 : 1e4}) {
      DeformOptions o = skeleton_volume_options(VolumeConstraint::PerBone);
      o.volume_scale = scale;
      const DeformResult r = deform(m, c, o, SolveOptions{}, sk);
      ASSERT_TRUE(r.U.allFinite());
      EXPECT_LT(max_abs(r.region_volume_target_errors), 1e-10) << sk->bones.size() << " bones, scale " << scale;
      EXPECT_LT(r.volume_target_error, 1e-10) << sk->bones.size() << " bones, scale " << scale;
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
                             test::quote(dir / "report.json") + " -o " + test::quote(dir / "out.off") +
                             " --volume-regions " + test::quote(dir / "regions.obj"));
  ASSERT_EQ(run.status, 0) << run.output;
  std::ifstream in(dir / "report.json");
  const auto report = nlohmann::json::parse(in);
  ASSERT_EQ(report["volume_regions"].size(), 2u);
  for (const auto& region : report["volume_regions"]) EXPECT_LT(region["volume_error"].get<double>(), 1e-10);
  EXPECT_EQ(report["volume_constraint"], "per-bone");
  // --volume-regions: each region of the result as the closed surface it holds, one OBJ
  // group per region, their volumes adding up to the result's.
  const MeshFile regions = read_mesh(dir / "regions.obj"), result = read_mesh(dir / "out.off");
  ASSERT_EQ(regions.obj_statements.size(), 2u);
  EXPECT_EQ(regions.obj_statements[0].text, "g region_0_bone_0");
  EXPECT_EQ(regions.obj_statements[1].text, "g region_1_bone_1");
  EXPECT_EQ(regions.mesh.V.rows(), result.mesh.V.rows() + 1);  // and the cut loop's apex
  double sum = 0;
  for (int g = 0; g < 2; ++g) {
    std::vector<int> rows;
    const int end = g == 0 ? regions.obj_statements[1].before_polygon : static_cast<int>(regions.mesh.F.rows());
    for (int f = regions.obj_statements[static_cast<size_t>(g)].before_polygon; f < end; ++f) rows.push_back(f);
    const Eigen::MatrixX3i F = face_rows(regions.mesh.F, rows);
    EXPECT_EQ(open_edges(F), 0) << "region " << g;
    sum += signed_volume(regions.mesh.V, F);
  }
  EXPECT_NEAR(sum, signed_volume(result.mesh.V, result.mesh.F), 1e-9 * sum);
  // Without per-bone there are no regions to write; and the file is OBJ.
  for (const std::string& wrong : {std::string(" --volume global --volume-regions ") + test::quote(dir / "r.obj"),
                                   std::string(" --volume per-bone --volume-regions ") + test::quote(dir / "r.off")}) {
    const auto refused = test::cli("deform " + test::quote(dir / "capsule.off") + " -c " + test::quote(dir / "bend.json") +
                                   " -m skeleton-arap -s " + test::quote(dir / "two.json") + wrong);
    EXPECT_EQ(refused.status, 1) << refused.output;
    EXPECT_THAT(refused.output, ::testing::AnyOf(HasSubstr("--volume-regions needs --volume per-bone"),
                                                 HasSubstr("so its name must end in .obj")));
  }
  EXPECT_FALSE(std::filesystem::exists(dir / "r.obj"));
  EXPECT_FALSE(std::filesystem::exists(dir / "r.off"));
}

// The region volumes and their constraint are summed about the mesh (VolumeFrame), as the
// global volume is: the two-bone bend 1e7 from the origin (skeleton included) gives the
// regions of the same geometry at the origin, with the same volumes, each held to its
// target, and the same deformation (the deformer works relative to a point of the mesh:
// up to the rounding of the result's coordinates, ulp(1e7) = 1.9e-9; Volume.FarFromTheOrigin…),
// skeleton points included.
TEST(VolumeRegions, FarFromTheOriginTheRegionsAndTheirConstraintAreTheSame) {
  SKELARAP_SHARED_MESH(capsule, "bench/meshes/capsule_434.off");
  const ResolvedConstraints bend = test::capsule_bend(capsule);
  const Skeleton skeleton = two_bone_capsule_skeleton();
  const Eigen::RowVector3d t(1e7, 1e7, 0);
  const Mesh far = test::translated(capsule, t);
  const Mesh back = test::translated(far, -t);  // the same geometry at the origin (x − t is exact here)
  const DeformOptions o = skeleton_volume_options(VolumeConstraint::PerBone);
  const DeformResult near = deform(back, bend, o, {}, &skeleton);
  const Skeleton far_skeleton = test::translated(skeleton, t);
  const DeformResult r = deform(far, test::translated(bend, t), o, {}, &far_skeleton);
  ASSERT_EQ(r.volume_regions.face_region, near.volume_regions.face_region);
  const Eigen::VectorXd rest = region_volumes(near.volume_regions, back.V, back.F);
  const Eigen::VectorXd far_rest = region_volumes(r.volume_regions, far.V, far.F);
  ASSERT_EQ(rest.size(), 2);
  for (Eigen::Index k = 0; k < rest.size(); ++k) {
    EXPECT_NEAR(far_rest[k] / rest[k], 1.0, 1e-14) << "region " << k;
    EXPECT_LT(r.region_volume_errors[k], 1e-10) << "region " << k;
  }
  EXPECT_NEAR(r.errors.volume_error, near.errors.volume_error, 1e-10);
  EXPECT_LT(test::max_distance(r.U.rowwise() - t, near.U), 4e-9);
  EXPECT_LT(test::max_distance(r.skeleton_positions.rowwise() - t, near.skeleton_positions), 4e-9);
  EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
}

// Where three regions meet (the cactus's branches) the fans of two cut paths ended on
// different apexes until session 45 and left a region's surface open, so its "volume"
// depended on the point it is summed about. About the rest box's centre, fixed in
// space, a rigid motion of the whole shape changed the regions' volumes, and per bone
// then bent a shape that should only have moved: the paper's cactus turned 90° with its
// handles came out with an edge error of 0.07 after 1,000 iterations (without the
// option: 7e-13). Session 44 summed them about the vertices' mean, which moves with the
// shape; session 45 closed the regions (RegionsAreClosedAtEveryBranch).
TEST(VolumeRegions, ARigidMotionKeepsTheVolumesOfRegionsOpenAtABranch) {
  const Mesh cactus = make_cactus(6);
  const SkeletonEdges edges = correlate_skeleton(cactus, cactus_skeleton());
  const VolumeRegions regions = bone_volume_regions(cactus, edges);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(1.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::MatrixX3d moved = (cactus.V * R.transpose()).rowwise() + Eigen::RowVector3d(3, -1, 2);
  const Eigen::VectorXd rest = region_volumes(regions, cactus.V, cactus.F), after = region_volumes(regions, moved, cactus.F);
  ASSERT_EQ(rest.size(), after.size());
  EXPECT_LT((after - rest).cwiseAbs().maxCoeff(), 1e-12 * rest.cwiseAbs().maxCoeff());
  EXPECT_NEAR(rest.sum(), signed_volume(cactus.V, cactus.F), 1e-12 * rest.sum());  // the regions still add up
  // And the deformation: every constrained vertex moved by that motion gives the moved shape.
  std::vector<int> ends;
  const double lo = cactus.V.col(2).minCoeff(), hi = cactus.V.col(2).maxCoeff();
  for (int v = 0; v < cactus.vertex_count(); ++v)
    if (cactus.V(v, 2) < lo + 0.1 * (hi - lo) || cactus.V(v, 2) > hi - 0.1 * (hi - lo)) ends.push_back(v);
  test::RigidMotionCase c{ends, Eigen::MatrixX3d(static_cast<Eigen::Index>(ends.size()), 3), moved};
  for (size_t k = 0; k < ends.size(); ++k) c.targets.row(static_cast<Eigen::Index>(k)) = moved.row(ends[k]);
  Deformer d(cactus, skeleton_volume_options(VolumeConstraint::PerBone), &edges);
  EXPECT_LT(test::max_distance(test::solve_to_convergence(d, c), moved), 1e-6 * bounding_box_diagonal(cactus.V));
}

// Where three regions meet (the branches of a cactus) the cut edges of the three pairs
// of regions join: they are one loop, fanned to one apex, so that every region is closed
// (until session 45 the loops were per pair, and a region's boundary through two of them
// was fanned to two apexes and left open). A closed region's volume is the same about
// any point: each region's surface (region_surfaces) summed about points up to three
// diagonals away gives its volume. With the loops per pair, a second component far away,
// which moved the vertices' mean the sums were then taken about, moved the 5k cactus's
// regions by up to 0.0014, 12% of the whole volume (and about the origin an arm's base
// had closed to −1.2% of the whole, about the mean to a positive volume).
TEST(VolumeRegions, RegionsAreClosedAtEveryBranch) {
  SKELARAP_SHARED_MESH(cactus, "meshes/cactus_5k.obj");
  const Skeleton skeleton = read_skeleton(std::filesystem::path(SKELARAP_SOURCE_DIR) / "data" / "cactus_5k.skeleton.json");
  const SkeletonEdges edges = correlate_skeleton(cactus, skeleton);
  const VolumeRegions regions = bone_volume_regions(cactus, edges);
  ASSERT_GE(regions.count, 4);
  const Eigen::VectorXd alone = region_volumes(regions, cactus.V, cactus.F);
  EXPECT_NEAR(alone.sum(), signed_volume(cactus.V, cactus.F), 1e-12 * alone.sum());  // they add up
  EXPECT_GT(alone.minCoeff(), 0);
  std::vector<int> face_region;
  const Mesh surfaces = region_surfaces(regions, cactus.V, cactus.F, face_region);
  for (const double far : {-1.0, 1.0, 3.0}) {
    VolumeFrame about;
    about.origin = cactus.V.colwise().mean() + far * bounding_box_diagonal(cactus.V) * Eigen::RowVector3d(1, 0.5, 0.2);
    for (int r = 0; r < regions.count; ++r) {
      std::vector<int> rows;
      for (Eigen::Index f = 0; f < surfaces.F.rows(); ++f)
        if (face_region[static_cast<size_t>(f)] == r) rows.push_back(static_cast<int>(f));
      EXPECT_NEAR(signed_volume(surfaces.V, face_rows(surfaces.F, rows), about), alone[r], 1e-10 * alone.sum())
          << "far " << far << ", region " << r;  // round-off
    }
  }
}

// One corner pulled far out (a spike 1e4 and 1e6 times the capsule's size along
// (1, 1, 1)): the global constraint's frame is about a median corner, inside the
// surface, and holds the volume to 1e-14 there. Until session 46 the per-bone regions
// were summed in a frame about the bounding box's centre (for an origin the numbering
// does not move) and about the vertices' mean, both pulled far out by the spike: the
// two-bone capsule's volume then ended 2.2e-7 and 2.1e-3 off its target, and the
// reported region errors were 6.2e-6 and 1.89. Now the
// frame's origin is the median of every corner vertex, each once, and the regions' sums
// are about the positions' own such median.
TEST(VolumeRegions, OneCornerFarOutDoesNotCostTheRegionsTheirDigits) {
  SKELARAP_SHARED_MESH(capsule, "bench/meshes/capsule_1794.off");
  Eigen::Index top = 0;
  capsule.V.col(2).maxCoeff(&top);
  const ResolvedConstraints bend = test::capsule_bend(capsule);
  SkeletonOptions given_spacing;  // (the spike inflates the default, the mean edge length)
  given_spacing.spacing = 0.2;
  SolveOptions so;
  so.iterations = 10;
  const Skeleton two = two_bone_capsule_skeleton();
  for (const double out : {1e4, 1e6}) {
    SCOPED_TRACE(out);
    Mesh spiked = capsule;
    spiked.V.row(top).array() += out;
    const VolumeRegions regions = bone_volume_regions(spiked, correlate_skeleton(spiked, two, given_spacing));
    ASSERT_EQ(regions.count, 2);
    // Each region's surface (faces and fans) summed in long double about a vertex of the
    // capsule, against region_volumes.
    std::vector<int> face_region;
    const Mesh surfaces = region_surfaces(regions, spiked.V, spiked.F, face_region);
    std::vector<long double> expected(2, 0.0L);
    const Eigen::RowVector3d o = spiked.V.row(0);
    for (Eigen::Index f = 0; f < surfaces.F.rows(); ++f)
      expected[static_cast<size_t>(face_region[static_cast<size_t>(f)])] += test::long_double_triple(surfaces.V, surfaces.F, f, o) / 6;
    const Eigen::VectorXd volumes = region_volumes(regions, spiked.V, spiked.F);
    for (int r = 0; r < 2; ++r) EXPECT_NEAR(volumes[r] / static_cast<double>(expected[static_cast<size_t>(r)]), 1.0, 1e-12) << "region " << r;
    const DeformResult held = deform(spiked, bend, skeleton_volume_options(VolumeConstraint::PerBone), so,
                                     &two, given_spacing);
    ASSERT_TRUE(held.U.allFinite());
    EXPECT_LT(held.region_volume_errors.maxCoeff(), 1e-10);
    EXPECT_LT(held.volume_target_error, 1e-10);
  }
}

// The surfaces region_volumes() sums, as region_surfaces() gives them: each region's
// faces and closing fans are a closed surface (every edge once in each direction; with
// the loops per pair, as until session 45, the regions through the cactus's branches
// were not), and its signed volume is the region's volume.
TEST(VolumeRegions, EveryRegionIsAClosedSurface) {
  const Mesh cactus = make_cactus(6);
  const VolumeRegions regions = bone_volume_regions(cactus, correlate_skeleton(cactus, cactus_skeleton()));
  ASSERT_GE(regions.count, 5);
  std::vector<int> face_region;
  const Mesh surfaces = region_surfaces(regions, cactus.V, cactus.F, face_region);
  ASSERT_EQ(surfaces.V.rows(), cactus.V.rows() + regions.loop_count());
  ASSERT_EQ(face_region.size(), static_cast<size_t>(surfaces.F.rows()));
  const Eigen::VectorXd volumes = region_volumes(regions, cactus.V, cactus.F);
  int regions_with_two_loops = 0;  // (a trunk's, between two branches)
  for (int r = 0; r < regions.count; ++r) {
    std::vector<int> rows;
    std::set<int> apexes;
    for (Eigen::Index f = 0; f < surfaces.F.rows(); ++f)
      if (face_region[static_cast<size_t>(f)] == r) {
        rows.push_back(static_cast<int>(f));
        for (int k = 0; k < 3; ++k)
          if (surfaces.F(f, k) >= cactus.V.rows()) apexes.insert(surfaces.F(f, k));
      }
    const Eigen::MatrixX3i F = face_rows(surfaces.F, rows);
    EXPECT_EQ(open_edges(F), 0) << "region " << r;
    EXPECT_NEAR(signed_volume(surfaces.V, F), volumes[r], 1e-12 * volumes.sum()) << "region " << r;
    regions_with_two_loops += apexes.size() >= 2;
  }
  EXPECT_GT(regions_with_two_loops, 0);
}

// Every region of a solid bounded by one outward surface is a piece of it, and encloses
// a positive volume. A cavity can take more than its piece: the capsule's top region
// (its faces nearest the bone above z = 6) also owns an inward-facing sphere beyond the
// top, larger than the rest of it. That region is held as computed, and the result says
// so.
TEST(VolumeRegions, ARegionWithoutPositiveRestVolumeFromAnInsideOutPartIsRefused) {
  // An inverted sphere beside the capsule made a region of negative rest volume, warned
  // about and held; since session 52 the volume constraint refuses parts of both windings.
  const Mesh capsule = make_capsule(1, 8, 24, 48), cavity = make_icosphere(1.4, 3);
  Mesh mesh = capsule;
  mesh.V.conservativeResize(capsule.V.rows() + cavity.V.rows(), 3);
  mesh.V.bottomRows(cavity.V.rows()) = cavity.V.rowwise() + Eigen::RowVector3d(0, 0, 11);
  mesh.F.conservativeResize(capsule.F.rows() + cavity.F.rows(), 3);
  mesh.F.bottomRows(cavity.F.rows()) = cavity.F.rowwise().reverse().array() + capsule.vertex_count();  // inward
  ASSERT_GT(signed_volume(mesh.V, mesh.F), 0);
  const Skeleton two = parse_skeleton(R"({"joints":[[0,0,0],[0,0,6],[0,0,8]],"bones":[[0,1],[1,2]]})");
  SolveOptions so;
  so.iterations = 3;
  EXPECT_THAT([&] { deform(mesh, test::capsule_bend(capsule), skeleton_volume_options(VolumeConstraint::PerBone), so, &two); },
              ::testing::ThrowsMessage<MeshError>(HasSubstr("1 part of the mesh is inside-out (the part of vertex " +
                                                            std::to_string(capsule.vertex_count()))));
  // The regions themselves still say it: the sphere's region encloses a negative volume.
  const VolumeRegions regions = bone_volume_regions(mesh, correlate_skeleton(mesh, two));
  const Eigen::VectorXd rest = region_volumes(regions, mesh.V, mesh.F);
  ASSERT_EQ(rest.size(), 2);
  EXPECT_GT(rest[0], 0);
  EXPECT_LT(rest[1], 0);
  // Without the sphere both regions are positive: no warning.
  EXPECT_TRUE(deform(capsule, test::capsule_bend(capsule), skeleton_volume_options(VolumeConstraint::PerBone), so, &two)
                  .warnings.empty());
}

TEST(RegionCubics, DirectModeHoldsDirectionsBeyondTheRangeOfAFloat) {
  // The direct mode stores the directions as floats, each over its own power-of-two
  // scale: directions of 1e±45 (a float's range ends at 3.4e38 and 1.2e-38 at full
  // precision; a direction grows as the mesh's size squared) keep their relative precision.
  const Mesh m = make_capsule(1, 8, 16, 48);
  const int n = m.vertex_count();
  const VolumeRegions regions = bone_volume_regions(m, correlate_skeleton(m, capsule_chain(9)));
  const int B = regions.count;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (const double size : {1e45, 1e-45}) {
    detail::RegionCubics cubics;
    cubics.set_up(regions, m.F, n, n, {}, 0);
    ASSERT_TRUE(cubics.direct());
    std::vector<Eigen::MatrixX3d> D(B, Eigen::MatrixX3d::Zero(n, 3));
    Eigen::VectorXd mu(B);
    Eigen::MatrixX3d exact_positions = m.V;
    for (int k = 0; k < B; ++k) {
      for (int i = 0; i < n; ++i)
        for (int c = 0; c < 3; ++c) D[k](i, c) = size * u(rng);
      mu[k] = 0.05 * u(rng) / size;
      exact_positions += mu[k] * D[k];
    }
    cubics.set_directions(D);
    cubics.set_positions(m.V, false);
    Eigen::VectorXd residual(B);
    Eigen::MatrixXd jacobian(B, B);
    cubics.evaluate(mu, Eigen::VectorXd::Zero(B), residual, &jacobian);
    Eigen::MatrixX3d Y = m.V;
    cubics.combined_positions(mu, Y);
    ASSERT_TRUE(Y.allFinite() && residual.allFinite() && jacobian.allFinite()) << size;
    EXPECT_LT((Y - exact_positions).cwiseAbs().maxCoeff(), 6e-8 * (mu.cwiseAbs() * size).sum()) << size;
    const Eigen::VectorXd volumes = region_volumes(regions, Y, m.F);
    for (int r = 0; r < B; ++r) EXPECT_NEAR(residual[r], volumes[r], 1e-12 * volumes.cwiseAbs().sum()) << size << ", region " << r;
    // The slopes along D_0, against finite differences of the exact positions.
    const double h = 1e-6 / size;
    const Eigen::VectorXd slope = (region_volumes(regions, exact_positions + h * D[0], m.F) -
                                   region_volumes(regions, exact_positions - h * D[0], m.F)) / (2 * h);
    for (int r = 0; r < B; ++r)
      EXPECT_NEAR(jacobian(r, 0) / size, slope[r] / size, 1e-6 * (1 + std::abs(slope[r] / size))) << size << ", region " << r;
  }
}

TEST(RegionCubics, PolynomialsAreTheRegionVolumesAlongTheDirections) {
  // hold_region_volumes solves vol_r(x + Σ μ_k D_k) = target_r on these polynomials
  // alone, so they must be the region volumes exactly (fans included), with the right
  // Jacobian. 9 bones exercise the chunking of the directions (8 per face pass) and of
  // the pairs (36 per dot pass). Both modes: the cubics' coefficients (few regions) and
  // the direct evaluation (many regions), each forced on every bone count.
  const Mesh m = make_capsule(1, 8, 16, 48);
  const int n = m.vertex_count();
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  for (const bool direct : {false, true})
  for (int bones : {2, 3, 9, 17}) {
    SCOPED_TRACE(direct ? "direct" : "cubics");
    const SkeletonEdges skeleton = correlate_skeleton(m, capsule_chain(bones));
    const VolumeRegions regions = bone_volume_regions(m, skeleton);
    ASSERT_EQ(regions.count, bones);
    const int B = regions.count, N = n + 7;  // 7 rows past the vertices, as the skeleton's
    detail::RegionCubics cubics;
    cubics.set_up(regions, m.F, n, N, {}, direct ? 0 : 1000);
    ASSERT_EQ(cubics.direct(), direct);
    Eigen::MatrixX3d X = Eigen::MatrixX3d::Zero(N, 3);
    X.topRows(n) = m.V;
    for (int i = 0; i < n; ++i)
      for (int c = 0; c < 3; ++c) X(i, c) += 0.05 * u(rng);
    std::vector<Eigen::MatrixX3d> D(B, Eigen::MatrixX3d::Zero(N, 3));
    for (auto& d : D)
      for (int i = 0; i < n; ++i)
        for (int c = 0; c < 3; ++c) d(i, c) = u(rng);
    cubics.set_directions(D);
    cubics.set_positions(X, false);
    const Eigen::VectorXd zero = Eigen::VectorXd::Zero(B);
    Eigen::VectorXd residual(B), moved(B);
    Eigen::MatrixXd jacobian(B, B);
    for (int trial = 0; trial < 4; ++trial) {
      Eigen::VectorXd mu(B);
      for (int k = 0; k < B; ++k) mu[k] = 0.3 * u(rng);
      auto at = [&](const Eigen::VectorXd& m_) {
        Eigen::MatrixX3d Y = X.topRows(n);
        for (int k = 0; k < B; ++k) Y += m_[k] * D[k].topRows(n);
        return region_volumes(regions, Y, m.F);
      };
      cubics.evaluate(mu, zero, residual, &jacobian);
      Eigen::VectorXd exact = at(mu);
      if (direct) {
        // The direct mode holds the directions in single precision: its residual is the
        // volumes of the positions it forms and hands out, which are x + Σ μ_k D_k to
        // within the directions' rounding (2⁻²⁴ of |D| ≤ 1).
        Eigen::MatrixX3d Y = X;
        cubics.combined_positions(mu, Y);
        Eigen::MatrixX3d exact_positions = X.topRows(n);
        for (int k = 0; k < B; ++k) exact_positions += mu[k] * D[k].topRows(n);
        const double rounding = 6e-8 * mu.cwiseAbs().sum();
        EXPECT_LT((Y.topRows(n) - exact_positions).cwiseAbs().maxCoeff(), rounding) << bones << " bones";
        EXPECT_GT((Y.topRows(n) - exact_positions).cwiseAbs().maxCoeff(), 0.0) << "single precision, as the docs say";
        EXPECT_EQ(Y.bottomRows(N - n), X.bottomRows(N - n)) << "rows past the vertices are the caller's";
        exact = region_volumes(regions, Y.topRows(n), m.F);
      }
      for (int r = 0; r < B; ++r) EXPECT_NEAR(residual[r], exact[r], 1e-12 * exact.cwiseAbs().sum()) << bones << " bones, region " << r;
      const double h = 1e-6;
      for (int k = 0; k < B; ++k) {
        Eigen::VectorXd plus = mu, minus = mu;
        plus[k] += h, minus[k] -= h;
        const Eigen::VectorXd slope = (at(plus) - at(minus)) / (2 * h);
        for (int r = 0; r < B; ++r)
          EXPECT_NEAR(jacobian(r, k), slope[r], 1e-6 * (1 + std::abs(slope[r]))) << bones << " bones, region " << r << ", direction " << k;
      }
    }
    // Positions packed by the caller give the same cubics.
    Eigen::VectorXd mu = Eigen::VectorXd::Constant(B, 0.1);
    cubics.evaluate(mu, zero, residual, &jacobian);
    detail::pack_rows(X, 0, n, false, cubics.packed_positions());
    cubics.set_positions(X, true);
    cubics.evaluate(mu, zero, moved, nullptr);
    EXPECT_LT((moved - residual).cwiseAbs().maxCoeff(), 1e-13 * residual.cwiseAbs().sum());
    // gradients(): ∇vol_r on the vertex rows, zero on the others.
    std::vector<Eigen::MatrixX3d> G(B, Eigen::MatrixX3d::Constant(N, 3, 7.0));
    cubics.gradients(X);
    for (int r = 0; r < B; ++r) cubics.gradient(r, G[r]);
    const double h = 1e-6;
    const Eigen::MatrixX3d Xn = X.topRows(n);
    const Eigen::VectorXd slope = (region_volumes(regions, Xn + h * D[0].topRows(n), m.F) -
                                   region_volumes(regions, Xn - h * D[0].topRows(n), m.F)) / (2 * h);
    for (int r = 0; r < B; ++r) {
      EXPECT_NEAR((G[r].topRows(n).cwiseProduct(D[0].topRows(n))).sum(), slope[r], 1e-6 * (1 + std::abs(slope[r]))) << bones << " bones, region " << r;
      EXPECT_EQ(G[r].bottomRows(N - n).cwiseAbs().maxCoeff(), 0.0);
    }
  }
}

// The armadillo with its extracted skeleton (44 bones, 32 regions), the feet anchored and
// everything above y = 0.3 (the head and both hands, cut at the wrists) moved: the
// handles' boxes cut through regions. With the regions open at the branches (until
// session 45) 7 of the 32 ended 0.1–18.9% off their volumes after 10 iterations, their
// volumes moved by the handles' motion of the reference point; closed, every region is
// within round-off.
TEST(VolumeRegions, HandlesThatCutThroughRegionsStillHoldEveryRegion) {
  SKELARAP_SHARED_MESH(m, "meshes/armadillo.obj");
  const std::filesystem::path data = std::filesystem::path(SKELARAP_SOURCE_DIR) / "data";
  const ResolvedConstraints c = resolve_constraints(read_constraints(data / "armadillo_hands.constraints.json"), m.V);
  const Skeleton skeleton = read_skeleton(data / "armadillo.skeleton.json");
  const DeformResult r = deform(m, c, skeleton_volume_options(VolumeConstraint::PerBone), SolveOptions{}, &skeleton);
  ASSERT_EQ(r.region_volume_errors.size(), 32);
  EXPECT_LT(max_abs(r.region_volume_errors), 1e-10);
  EXPECT_LT(r.volume_target_error, 1e-10);
  for (const std::string& w : r.all_warnings()) EXPECT_THAT(w, ::testing::Not(HasSubstr("off their target")));
}

// Faces that all point inward make every region negative, as the whole: each region
// was warned of as a cavity "enclosing 50% of the volume", and the orientation went
// unnamed.
TEST(VolumeRegions, AnInsideOutMeshIsNamedOnceNotEachRegionAsACavity) {
  Mesh m = make_capsule(1, 8, 24, 48);
  m.F.col(1).swap(m.F.col(2));
  const auto c = test::capsule_bend(m);
  const Skeleton sk = two_bone_capsule_skeleton();
  SolveOptions so;
  so.iterations = 3;
  const DeformResult r = deform(m, c, skeleton_volume_options(VolumeConstraint::PerBone), so, &sk);
  const std::string all = ::testing::PrintToString(r.warnings);
  EXPECT_THAT(all, ::testing::HasSubstr("per-bone volume: the mesh's faces point inward"));
  EXPECT_THAT(all, ::testing::Not(::testing::HasSubstr("cavity")));
  EXPECT_LT(max_abs(r.region_volume_errors), 1e-10);
}

TEST(VolumeRegions, BetweenRefreshesTheLaggedMultipliersConvergeAsARefreshAtEveryStepDoes) {
  // volume_lag per bone: between the directions' refreshes the global step puts the last
  // multipliers' term Σ_k μ′_k ∇vol_k(x) into the right-hand side and corrects only the
  // rest along the kept directions, so every step's fixed point is the KKT point. Without
  // it the whole step goes along the stale directions and each refresh changes the
  // fixed-point map. Two bones (the regions' cubics) and eight (the direct mode).
  const Mesh m = make_capsule(1, 8, 24, 40);
  const auto c = test::capsule_bend(m);
  for (const Skeleton& skeleton : {two_bone_capsule_skeleton(), capsule_chain(8)}) {
    const SkeletonEdges s = correlate_skeleton(m, skeleton);
    auto solve = [&](int refresh, int window, bool lag) {
      DeformOptions o = skeleton_volume_options(VolumeConstraint::PerBone);
      o.volume_scale = 1.2;
      o.volume_refresh = refresh;
      o.volume_lag = lag;
      Eigen::MatrixX3d U;
      const SolveReport r = test::solve_until_converged(m, o, c, window, U, &s);
      EXPECT_LT(max_abs(region_volume_errors(bone_volume_regions(m, s), m.V, U, m.F, 1.2)), 1e-10);
      return r;
    };
    for (int window : {0, 4}) {
      SCOPED_TRACE(testing::Message() << skeleton.bones.size() << " bones, window " << window);
      const SolveReport every = solve(1, window, false), lagged = solve(10, window, true);
      std::printf("[ refresh  ] %zu bones, window %d: iterations to a 1e-10 change %d (refresh every step), %d (every 10th, "
                  "lagged)\n", skeleton.bones.size(), window, every.iterations, lagged.iterations);
      ASSERT_TRUE(every.converged);
      ASSERT_TRUE(lagged.converged);
      // (Measured: 2,300 and 2,624 plain, 180 and 219 with Anderson for two bones; 2,039
      // and 2,194, 231 and 181 for eight.)
      EXPECT_LE(lagged.iterations, 1.3 * every.iterations);
      EXPECT_NEAR(lagged.energy.back(), every.energy.back(), 1e-6 * every.energy.back());
      if (window > 0) {
        // Not lagged, Anderson takes many times the iterations (1,845 and 1,665).
        const SolveReport stale = solve(10, window, false);
        EXPECT_GT(stale.iterations, 3 * every.iterations);
      }
    }
  }
}

TEST(VolumeRegions, ARegionNeverReachesFromOneSolidIntoAnother) {
  // Two separate capsules side by side, a bone in each; the thick one bent, the thin one
  // held at both ends. Each face used to go to the nearest skeleton point of either: 17%
  // of the thick capsule's faces went to the thin one's bone, and per bone the thin one,
  // which does not move, gained 0.43% of volume from the thick one.
  const Mesh thick = make_capsule(1.5, 8, 48, 64);
  Mesh thin = make_capsule(0.5, 8, 24, 64);
  thin.V.col(0).array() += 2.3;
  const Mesh m = test::concatenate(thick, thin);
  const Skeleton skeleton = parse_skeleton(R"({"joints":[[0,0,0],[0,0,8],[2.3,0,0],[2.3,0,8]],"bones":[[0,1],[2,3]]})");
  const SkeletonEdges s = correlate_skeleton(m, skeleton);
  const VolumeRegions r = bone_volume_regions(m, s);
  const int thick_faces = static_cast<int>(thick.F.rows());
  ASSERT_EQ(r.count, 2);
  for (int f = 0; f < static_cast<int>(m.F.rows()); ++f)
    ASSERT_EQ(r.region_bone[r.face_region[f]], f < thick_faces ? 0 : 1) << "face " << f;
  EXPECT_EQ(r.loop_count(), 0);  // nothing to cut

  const ResolvedConstraints c = resolve_constraints(parse_constraints(R"({"groups":[
      {"name":"bases","select":{"box":{"min":[-2,-2,-2],"max":[3,2,0]}}},
      {"name":"thin top","select":{"box":{"min":[1.6,-1,8],"max":[3,1,9]}}},
      {"name":"thick top","select":{"box":{"min":[-2,-2,8],"max":[1.5,2,10]}},"translate":[-5,0,-3]}]})"),
                                                 m.V);
  DeformOptions o = skeleton_volume_options(VolumeConstraint::PerBone);
  Deformer d(m, o, &s);
  d.set_constraints(c.vertices);
  Eigen::MatrixX3d U;
  SolveOptions so;
  so.iterations = 10;
  d.solve(c.targets, U, so);
  const Eigen::Index n = m.vertex_count();
  const Eigen::MatrixX3d thin_rest = m.V.bottomRows(thin.V.rows()), thin_now = U.middleRows(thick.V.rows(), thin.V.rows());
  const double rest = signed_volume(thin_rest, thin.F), now = signed_volume(thin_now, thin.F);
  EXPECT_LT(std::abs(now - rest) / rest, 1e-9);
  EXPECT_LT((thin_now - thin_rest).cwiseAbs().maxCoeff(), 1e-9);  // the thin capsule stays put
  EXPECT_LT(max_abs(region_volume_errors(d.volume_regions(), m.V, U.topRows(n), m.F)), 1e-10);
}

TEST(VolumeRegions, ABoneWithRegionsInTwoPartsIsNamedWithEachRegionsNumber) {
  // One bone through two stacked boxes (two parts that touch): a region in each, both of
  // bone 0, so warnings name each by its number too.
  const Mesh lower = make_box(Eigen::Vector3d(-1, -1, 0), Eigen::Vector3d(1, 1, 2), 4),
             upper = make_box(Eigen::Vector3d(-1, -1, 2), Eigen::Vector3d(1, 1, 4), 4);
  const Mesh m = test::concatenate(lower, upper);
  const Skeleton skeleton = test::z_axis_chain({0.2, 3.8});
  const SkeletonEdges s = correlate_skeleton(m, skeleton);
  const VolumeRegions r = bone_volume_regions(m, s);
  ASSERT_EQ(r.count, 2);
  EXPECT_EQ(r.region_bone, (std::vector<int>{0, 0}));
  EXPECT_EQ(r.region_part_vertex, (std::vector<int>{0, lower.vertex_count()}));  // which part is which
  for (int f = 0; f < static_cast<int>(m.F.rows()); ++f) EXPECT_EQ(r.face_region[f], f < lower.F.rows() ? 0 : 1);
  // Every vertex held: neither region can reach a volume scale of 1.05.
  std::vector<int> all(static_cast<size_t>(m.vertex_count()));
  std::iota(all.begin(), all.end(), 0);
  DeformOptions o = skeleton_volume_options(VolumeConstraint::PerBone);
  o.volume_scale = 1.05;
  SolveOptions so;
  so.iterations = 2;
  const DeformResult held = deform(m, ResolvedConstraints{all, m.V}, o, so, &skeleton);
  bool named = false;
  for (const std::string& w : held.warnings)
    named = named || w.find("region 0 (bone 0)'s") != std::string::npos && w.find("region 1 (bone 0)'s") != std::string::npos;
  EXPECT_TRUE(named) << ::testing::PrintToString(held.warnings);
  const nlohmann::json report = nlohmann::json::parse(deform_report_json(m, o, so, held));
  ASSERT_EQ(report["volume_regions"].size(), 2u);
  EXPECT_EQ(report["volume_regions"][1]["part_vertex"], lower.vertex_count());
}

TEST(VolumeRegions, AConstrainedPartWithoutASkeletonPointIsWarnedAbout) {
  // A prop beside the capsule's top with a handle of its own: per bone its faces share the
  // nearest bone's region, and the constraint moved volume into it (9% at the protocol's
  // bend, with region errors of 1e-16), unsaid.
  const Mesh capsule = make_capsule(1, 8, 16, 32);
  Mesh prop = make_icosphere(0.5, 2);
  prop.V.rowwise() += Eigen::RowVector3d(2, 0, 8);
  const Mesh m = test::concatenate(capsule, prop);
  const ResolvedConstraints c = resolve_constraints(parse_constraints(R"({"groups":[
      {"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},
      {"name":"top","select":{"box":{"min":[-2,-2,8],"max":[1.2,2,10]}},"translate":[5,0,-3]},
      {"name":"prop","select":{"box":{"min":[1.9,-1,7.4],"max":[3,1,8.6]}},"translate":[5,0,-3]}]})"),
                                                 m.V);
  const Skeleton skeleton = two_bone_capsule_skeleton();
  SolveOptions so;
  so.iterations = 3;
  auto warned = [](const DeformResult& r) {
    return std::any_of(r.warnings.begin(), r.warnings.end(), [](const std::string& w) {
      return w.find("has constraints but no skeleton point of its own") != std::string::npos;
    });
  };
  EXPECT_TRUE(warned(deform(m, c, skeleton_volume_options(VolumeConstraint::PerBone), so, &skeleton)));
  EXPECT_FALSE(warned(deform(m, c, skeleton_volume_options(VolumeConstraint::Global), so, &skeleton)));
  EXPECT_FALSE(warned(deform(capsule, test::capsule_bend(capsule), skeleton_volume_options(VolumeConstraint::PerBone), so, &skeleton)));
}
