// Skeleton extraction (skeleton_extraction.h): the simplification of a curve skeleton
// on hand-made graphs, then CGAL's mean curvature flow on procedural shapes (skipped
// when skelarap is built without CGAL), and skeleton-ARAP on an extracted skeleton.
#include "test_util.h"

#include <skelarap/deform.h>
#include <skelarap/errors.h>
#include <skelarap/skeleton_extraction.h>

#include "detail/ordered_arena.h"

#include <tbb/parallel_for.h>

#include <cstdint>
#include <cstring>
#include <memory>
#include <numbers>

using namespace skelarap;
using ::testing::HasSubstr;

namespace {

// A polyline of `count` points from a to b (inclusive) appended to the curve, joined
// to `from` (if >= 0) at its start; returns the index of its last point.
int add_polyline(CurveSkeleton& c, const Eigen::Vector3d& a, const Eigen::Vector3d& b, int count, int from = -1,
                 double radius = 0.2) {
  int previous = from;
  for (int k = 0; k < count; ++k) {
    const Eigen::Vector3d p = a + (b - a) * (count == 1 ? 0.0 : double(k) / (count - 1));
    const int i = static_cast<int>(c.points.rows());
    c.points.conservativeResize(i + 1, 3);
    c.points.row(i) = p.transpose();
    c.radius.push_back(radius);
    if (previous >= 0) c.edges.push_back({previous, i});
    previous = i;
  }
  c.centroid = c.points;
  return previous;
}

std::vector<int> degrees(const Skeleton& s) {
  std::vector<int> d(s.joints.rows(), 0);
  for (const Edge& b : s.bones) ++d[b[0]], ++d[b[1]];
  return d;
}

int count(const std::vector<int>& d, int value, bool at_least = false) {
  return static_cast<int>(std::count_if(d.begin(), d.end(), [&](int x) { return at_least ? x >= value : x == value; }));
}

}  // namespace

TEST(SkeletonSimplification, StraightChainBecomesOneBone) {
  CurveSkeleton c;
  add_polyline(c, {0, 0, 0}, {0, 0, 5}, 40);
  const Skeleton s = simplify_curve_skeleton(c);
  ASSERT_EQ(s.bones.size(), 1u);
  EXPECT_NEAR((s.joints.row(s.bones[0][0]) - s.joints.row(s.bones[0][1])).norm(), 5.0, 1e-12);
}

TEST(SkeletonSimplification, BentChainKeepsItsCorner) {
  CurveSkeleton c;
  const int corner = add_polyline(c, {0, 0, 0}, {0, 0, 3}, 20);
  add_polyline(c, {0.15, 0, 3}, {3, 0, 3}, 20, corner);
  const Skeleton s = simplify_curve_skeleton(c);
  ASSERT_EQ(s.bones.size(), 2u);
  bool has_corner = false;
  for (Eigen::Index j = 0; j < s.joints.rows(); ++j) has_corner |= (s.joints.row(j) - Eigen::RowVector3d(0, 0, 3)).norm() < 1e-12;
  EXPECT_TRUE(has_corner);
  // A tolerance larger than the corner's offset (1.5 of the chord's length, radius 0.2)
  // gives one straight bone.
  SkeletonExtractionOptions loose;
  loose.simplify = 20;
  EXPECT_EQ(simplify_curve_skeleton(c, loose).bones.size(), 1u);
}

TEST(SkeletonSimplification, BranchesStayAndShortSpursArePruned) {
  // A trunk along z with an arm at z = 2 and a spur of 0.1 (half the radius) at z = 4.
  CurveSkeleton c;
  const int branch = add_polyline(c, {0, 0, 0}, {0, 0, 2}, 21);
  const int mid = add_polyline(c, {0, 0, 2.1}, {0, 0, 4}, 20, branch);
  add_polyline(c, {0, 0, 4.1}, {0, 0, 6}, 20, mid);
  add_polyline(c, {0.1, 0, 2}, {2, 0, 2}, 20, branch);  // the arm
  add_polyline(c, {0.05, 0, 4}, {0.1, 0, 4}, 2, mid);    // the spur
  const Skeleton s = simplify_curve_skeleton(c);
  std::vector<int> d = degrees(s);
  EXPECT_EQ(count(d, 1), 3);                   // trunk ends and the arm's
  EXPECT_EQ(count(d, 3, true), 1);             // the arm's branch joint; the spur is gone
  SkeletonExtractionOptions keep;
  keep.prune = 0;
  d = degrees(simplify_curve_skeleton(c, keep));
  EXPECT_EQ(count(d, 1), 4);
  EXPECT_EQ(count(d, 3, true), 2);
}

TEST(SkeletonSimplification, LoopIsCutIntoBones) {
  CurveSkeleton c;
  const int n = 36;
  for (int k = 0; k < n; ++k) {
    const double a = 2 * std::numbers::pi * k / n;
    c.points.conservativeResize(k + 1, 3);
    c.points.row(k) << std::cos(a), std::sin(a), 0;
    c.radius.push_back(0.1);
    c.edges.push_back({k, (k + 1) % n});
  }
  c.centroid = c.points;
  const Skeleton s = simplify_curve_skeleton(c);
  EXPECT_GE(s.bones.size(), 4u);  // a circle of radius 1 with a tolerance of 0.05
  for (int d : degrees(s)) EXPECT_EQ(d, 2);
}

TEST(SkeletonSimplification, BadCurvesAreRefused) {
  CurveSkeleton c;
  add_polyline(c, {0, 0, 0}, {0, 0, 1}, 3);
  c.edges.push_back({1, 7});
  try {
    simplify_curve_skeleton(c);
    FAIL() << "no error";
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("edge [1, 7] out of range"));
  }
  CurveSkeleton single;
  add_polyline(single, {0, 0, 0}, {0, 0, 0}, 1);
  EXPECT_THROW(simplify_curve_skeleton(single), InvalidInput);
}

TEST(SkeletonSimplification, JsonRoundTrip) {
  CurveSkeleton c;
  const int corner = add_polyline(c, {0, 0, 0}, {0, 0, 3}, 10);
  add_polyline(c, {0.3, 0, 3}, {3, 0, 3}, 10, corner);
  const Skeleton s = simplify_curve_skeleton(c);
  const Skeleton back = parse_skeleton(skeleton_json(s));
  EXPECT_EQ(back.bones, s.bones);
  EXPECT_EQ(back.joints, s.joints);
}

#define REQUIRE_EXTRACTION() \
  if (!skeleton_extraction_available()) GTEST_SKIP() << "built without CGAL"

TEST(SkeletonExtraction, CapsuleGivesOneChainAlongItsAxis) {
  REQUIRE_EXTRACTION();
  const Mesh m = make_capsule(1, 8, 24, 48);
  EXPECT_EQ(curve_skeleton(m).flow_vertices, m.vertex_count());  // coarse enough for the flow as it is
  const Skeleton s = extract_skeleton(m);
  const std::vector<int> d = degrees(s);
  EXPECT_EQ(count(d, 1), 2);
  EXPECT_EQ(count(d, 3, true), 0);
  // On the axis (x = y = 0) within a tenth of the radius, and covering most of it.
  for (Eigen::Index j = 0; j < s.joints.rows(); ++j) EXPECT_LT(s.joints.row(j).head<2>().norm(), 0.1) << j;
  EXPECT_LT(s.joints.col(2).minCoeff(), 1.0);
  EXPECT_GT(s.joints.col(2).maxCoeff(), 7.0);
}

TEST(SkeletonExtraction, APartInsideAnotherOrACavityGetsNoBones) {
  // An eye in the capsule: extracted as a solid of its own it had a stub bone, whose point
  // the correlation (which leaves the eye out of its rays) fanned to the capsule's surface.
  // A cavity (a hollow capsule's inner wall, facing inward) flowed as a solid too, and
  // gave a second bone along the first.
  REQUIRE_EXTRACTION();
  const Mesh capsule = make_capsule(1, 8, 24, 48);
  const Eigen::Index joints = extract_skeleton(capsule).joints.rows();
  Mesh eye = make_icosphere(0.3, 2);
  eye.V.rowwise() += Eigen::RowVector3d(0.55, 0, 4);
  const Skeleton s = extract_skeleton(test::concatenate(capsule, eye));
  for (Eigen::Index j = 0; j < s.joints.rows(); ++j) EXPECT_LT(s.joints.row(j).head<2>().norm(), 0.1) << j;
  EXPECT_EQ(s.joints.rows(), joints);
  Mesh cavity = test::translated(make_capsule(0.6, 6, 24, 48), Eigen::RowVector3d(0, 0, 1));
  cavity.F = cavity.F.rowwise().reverse().eval();
  const Mesh shell = test::concatenate(capsule, cavity);
  const Skeleton hollow = extract_skeleton(shell);
  EXPECT_EQ(hollow.joints.rows(), joints);
  EXPECT_EQ(hollow.bones.size(), static_cast<size_t>(joints - 1));
  // In a shell of thin walls that skeleton lies in the cavity, outside the solid: the
  // correlation's refusal says so.
  Mesh thin_cavity = make_capsule(0.8, 8, 24, 48);
  thin_cavity.F = thin_cavity.F.rowwise().reverse().eval();
  const Mesh thin_shell = test::concatenate(capsule, thin_cavity);
  EXPECT_THAT([&] { correlate_skeleton(thin_shell, hollow); },
              ::testing::ThrowsMessage<InvalidInput>(::testing::HasSubstr(
                  "the mesh is hollow: inside the cavity (the part of vertex " + std::to_string(capsule.vertex_count()))));
}

// A surface finer than the flow's edge length (0.002 × the diagonal): a thin rod of
// 29,906 vertices whose edges are 0.8× that length. Run on it as it is, CGAL's flow
// collapsed it to 2 points at one end; the extraction coarsens such a surface first
// (curve_skeleton.cpp).
TEST(SkeletonExtraction, FineThinRodGivesItsWholeAxis) {
  REQUIRE_EXTRACTION();
  const Mesh m = make_capsule(0.1, 8, 48, 600);
  const CurveSkeleton curve = curve_skeleton(m);
  EXPECT_LT(curve.flow_vertices, m.vertex_count() / 2);
  const Skeleton s = simplify_curve_skeleton(curve);
  EXPECT_EQ(count(degrees(s), 1), 2);
  for (Eigen::Index j = 0; j < s.joints.rows(); ++j) EXPECT_LT(s.joints.row(j).head<2>().norm(), 0.05) << j;
  EXPECT_LT(s.joints.col(2).minCoeff(), 1.0);
  EXPECT_GT(s.joints.col(2).maxCoeff(), 7.0);
  const SkeletonEdges edges = correlate_skeleton(m, s);
  EXPECT_EQ(edges.dropped_by_reason.outside, 0);
  EXPECT_GT(edges.points.rows(), 100);
}

// The other end: a surface of a few long slivers (../shared's 42-vertex cylinder, axis
// 1.6 long along x, radius 0.42). Run on it as it is, the flow gave a bone of 0.107; the
// extraction remeshes such a surface into even triangles first (curve_skeleton.cpp).
TEST(SkeletonExtraction, CoarseCylinderGivesMostOfItsAxis) {
  REQUIRE_EXTRACTION();
  SKELARAP_SHARED_MESH(m, "meshes/xcylinder.obj");
  const CurveSkeleton curve = curve_skeleton(m);
  EXPECT_GT(curve.flow_vertices, 10 * m.vertex_count());
  const Skeleton s = simplify_curve_skeleton(curve);
  EXPECT_EQ(count(degrees(s), 1), 2);
  for (Eigen::Index j = 0; j < s.joints.rows(); ++j) EXPECT_LT(s.joints.row(j).tail<2>().norm(), 0.05) << j;
  // The medial axis of a flat-ended cylinder is 1.6 − 2 × 0.42 = 0.75 long; the flow's ends reach past it.
  EXPECT_LT(s.joints.col(0).minCoeff(), -0.35);
  EXPECT_GT(s.joints.col(0).maxCoeff(), 0.35);
}

TEST(SkeletonExtraction, CactusGetsItsArmsAsBranches) {
  REQUIRE_EXTRACTION();
  const Mesh m = make_cactus();
  const Skeleton s = extract_skeleton(m);
  const std::vector<int> d = degrees(s);
  EXPECT_EQ(count(d, 1), 4);  // the trunk's two ends and the two arms'
  EXPECT_GE(count(d, 3, true), 1);
  // Every joint inside the surface: correlating drops no point as outside.
  const SkeletonEdges edges = correlate_skeleton(m, s);
  EXPECT_EQ(edges.dropped_by_reason.outside, 0);
  EXPECT_GT(edges.points.rows(), 20);
}

// Meshes as exports come: far from the origin, at a tiny scale, with vertices no face
// uses. The flow runs on the surface alone, moved to the origin and scaled by a power of
// two to its own size (skeleton_extraction.cpp): the cactus 1e4 from the origin gave 12
// joints instead of 9 (1e9 from it the flow never ended), scaled by 2^-20 one arm
// was lost, and a stray vertex 1000 away gave one bone 2e-4 long.
TEST(SkeletonExtraction, AFarTinyOrStrayVertexMeshGivesTheSkeletonOfItsSurface) {
  REQUIRE_EXTRACTION();
  const Mesh m = make_cactus();
  const Skeleton s = extract_skeleton(m);
  ASSERT_GE(s.bones.size(), 5u);
  const double diagonal = bounding_box_diagonal(m.V);

  Mesh tiny = m;
  const double scale = std::ldexp(1.0, -20);
  tiny.V *= scale;
  const Skeleton t = extract_skeleton(tiny);  // exactly the same work: powers of two lose no bit
  EXPECT_EQ(t.bones, s.bones);
  ASSERT_EQ(t.joints.rows(), s.joints.rows());
  EXPECT_EQ(t.joints, s.joints * scale);

  Mesh stray = m;  // three unused vertices, one first, which renumbers the faces
  stray.V.resize(m.V.rows() + 3, 3);
  stray.V.row(0) << 1000, 0, 0;
  stray.V.middleRows(1, m.V.rows()) = m.V;
  stray.V.bottomRows(2) << 5, 5, 5, -3, 0, 1;
  stray.F = m.F.array() + 1;
  const CurveSkeleton stray_curve = curve_skeleton(stray);
  EXPECT_EQ(stray_curve.surface_vertices, m.vertex_count());
  const Skeleton u = simplify_curve_skeleton(stray_curve);
  EXPECT_EQ(u.bones, s.bones);
  EXPECT_EQ(u.joints, s.joints);

  Mesh far = m;
  const Eigen::RowVector3d offset(1e4, -2e4, 5e3);
  far.V.rowwise() += offset;
  const Skeleton f = extract_skeleton(far);  // the same up to the round-off of the move
  EXPECT_EQ(f.bones, s.bones);
  ASSERT_EQ(f.joints.rows(), s.joints.rows());
  EXPECT_LT((f.joints.rowwise() - offset - s.joints).cwiseAbs().maxCoeff(), 1e-3 * diagonal);
  EXPECT_EQ(correlate_skeleton(far, f).dropped_by_reason.outside, 0);
}

// The arena behind CGAL's polyhedron (ordered_arena.h): inside a scope the addresses
// follow the calls, whatever the heap holds, and a new scope gives the same ones again.
TEST(OrderedArena, AddressesRepeatFromScopeToScope) {
  auto bytes = [](int k) { return std::size_t(16 + (k * 37) % 300); };  // of block k
  auto addresses = [&] {
    const detail::OrderedArenaScope scope;
    std::vector<void*> live;
    std::vector<std::uintptr_t> seen;
    for (int k = 0; k < 2000; ++k) {
      live.push_back(detail::ordered_allocate(bytes(k)));
      seen.push_back(reinterpret_cast<std::uintptr_t>(live.back()));
      if (k % 3 == 2) {  // free one now and then: a later block of its size takes its place
        detail::ordered_deallocate(live[k / 2], bytes(k / 2));
        live[k / 2] = nullptr;
      }
    }
    for (int k = 0; k < static_cast<int>(live.size()); ++k)
      if (live[k]) detail::ordered_deallocate(live[k], bytes(k));
    for (std::uintptr_t& a : seen) a -= seen.front();  // the range's base may differ
    return seen;
  };
  const std::vector<std::uintptr_t> first = addresses();
  std::vector<std::unique_ptr<char[]>> clutter;  // a heap in another state
  for (int k = 0; k < 500; ++k) clutter.emplace_back(new char[1 + k % 97]);
  const std::vector<std::uintptr_t> second = addresses();
  EXPECT_EQ(first, second);
  // Outside a scope the allocation is the global heap's, and freeing it is safe.
  void* outside = detail::ordered_allocate(64);
  ASSERT_NE(outside, nullptr);
  detail::ordered_deallocate(outside, 64);
}

// CGAL's flow orders its collapses by address: without the arena, every extraction of
// the same mesh in one process gave a slightly different curve (the cactus: 231-251
// points), and the same call differed from run to run after parallel loops.
TEST(SkeletonExtraction, RepeatsBitForBitWhateverCameBefore) {
  REQUIRE_EXTRACTION();
  const Mesh cactus = make_cactus();
  const CurveSkeleton first = curve_skeleton(cactus);
  const Skeleton first_simplified = extract_skeleton(cactus);
  // Leave the heap in another state: blocks kept and freed on both threads, and an
  // extraction of another shape.
  std::vector<std::unique_ptr<char[]>> kept(4000);
  tbb::parallel_for(0, 4000, [&](int k) {
    std::unique_ptr<char[]> freed(new char[8 + (k * 53) % 700]);
    if (k % 2) kept[k].reset(new char[8 + (k * 29) % 400]);
  });
  (void)curve_skeleton(make_capsule(1, 8, 24, 48));
  const CurveSkeleton again = curve_skeleton(cactus);
  const Skeleton again_simplified = extract_skeleton(cactus);
  ASSERT_EQ(first.points.rows(), again.points.rows());
  EXPECT_EQ(std::memcmp(first.points.data(), again.points.data(), sizeof(double) * first.points.size()), 0);
  EXPECT_EQ(first.edges, again.edges);
  ASSERT_EQ(first_simplified.joints.rows(), again_simplified.joints.rows());
  EXPECT_EQ(std::memcmp(first_simplified.joints.data(), again_simplified.joints.data(),
                        sizeof(double) * first_simplified.joints.size()),
            0);
  EXPECT_EQ(first_simplified.bones, again_simplified.bones);
}

// From its own progress callback (a plug-in pumping its UI there), an extraction waited
// for itself for ever: the process-wide lock of the flow's arena, held by the outer one.
TEST(SkeletonExtraction, AnExtractionFromItsOwnProgressCallbackIsRefusedNotAHang) {
  REQUIRE_EXTRACTION();
  const Mesh cactus = make_cactus();
  SkeletonExtractionOptions o;
  o.progress = [&](int done) {
    if (done == 1) extract_skeleton(cactus);
  };
  EXPECT_THAT([&] { extract_skeleton(cactus, o); },
              ::testing::ThrowsMessage<InvalidInput>(::testing::HasSubstr(
                  "extract_skeleton called from inside a skeleton extraction on this thread (from its progress callback)")));
  EXPECT_GT(extract_skeleton(cactus).bones.size(), 0u);  // and the next one runs
}

TEST(SkeletonExtraction, ProgressFollowsTheFlowAndItsExceptionStopsIt) {
  // The flow (7 s at 86k faces) could not be stopped: Python's Ctrl-C waited for its
  // end. Now each contraction step calls options.progress; what it throws stops the
  // extraction and reaches the caller as it is (not turned into "CGAL failed"), and
  // the next extraction repeats the first bit for bit.
  REQUIRE_EXTRACTION();
  const Mesh cactus = make_cactus();
  SkeletonExtractionOptions o;
  std::vector<int> steps;
  int preparing = 0;  // the calls with 0: while the surface is prepared, before the first step
  o.progress = [&](int done) { done == 0 ? void(++preparing) : steps.push_back(done); };
  const Skeleton first = extract_skeleton(cactus, o);
  ASSERT_GT(steps.size(), 3u);
  for (size_t k = 0; k < steps.size(); ++k) EXPECT_EQ(steps[k], static_cast<int>(k + 1));
  EXPECT_GE(preparing, 4);  // between the preparation's parts
  EXPECT_LT(steps.size(), 500u);  // the area test ended it, not the step limit
  struct Stop {};
  o.progress = [](int done) {
    if (done == 3) throw Stop{};
  };
  EXPECT_THROW(extract_skeleton(cactus, o), Stop);
  // Thrown while the surface is prepared (from within CGAL's coarsening too), it reaches
  // the caller as it is, not as "CGAL failed".
  for (int at : {1, 2, 4}) {
    int calls = 0;
    o.progress = [&](int done) {
      if (done == 0 && ++calls == at) throw Stop{};
    };
    EXPECT_THROW(extract_skeleton(cactus, o), Stop) << at;
  }
  const Skeleton again = extract_skeleton(cactus);
  ASSERT_EQ(first.joints.rows(), again.joints.rows());
  EXPECT_EQ(std::memcmp(first.joints.data(), again.joints.data(), sizeof(double) * first.joints.size()), 0);
  EXPECT_EQ(first.bones, again.bones);
}

TEST(SkeletonExtraction, OpenMeshIsRefusedWithAClearMessage) {
  REQUIRE_EXTRACTION();
  const Mesh grid = make_grid(6);
  try {
    extract_skeleton(grid);
    FAIL() << "no error";
  } catch (const MeshError& e) {
    EXPECT_THAT(e.what(), HasSubstr("closed, manifold"));
    EXPECT_THAT(e.what(), HasSubstr("1 boundary loops"));
  }
}

// A part exported with its faces turned the other way: CGAL refused it as "face 11
// cannot be added to a manifold surface"; the refusal names the edge where the
// orientation flips. A repeated face says so too.
TEST(SkeletonExtraction, AFlippedPartOrARepeatedFaceIsNamed) {
  REQUIRE_EXTRACTION();
  Mesh m = make_cactus();
  const double x = m.V.col(0).maxCoeff() - 0.1 * (m.V.col(0).maxCoeff() - m.V.col(0).minCoeff());
  for (Eigen::Index f = 0; f < m.F.rows(); ++f)
    if (m.V(m.F(f, 0), 0) + m.V(m.F(f, 1), 0) + m.V(m.F(f, 2), 0) > 3 * x) std::swap(m.F(f, 1), m.F(f, 2));
  ASSERT_GT(diagnose_mesh(m).inconsistently_oriented_edges, 0);
  EXPECT_THAT([&] { extract_skeleton(m); },
              ::testing::ThrowsMessage<MeshError>(::testing::AllOf(
                  HasSubstr("skeleton extraction needs a consistently oriented"), HasSubstr("e.g. edge ("))));
  Mesh repeated = make_cactus();
  repeated.F.conservativeResize(repeated.F.rows() + 1, 3);
  repeated.F.row(repeated.F.rows() - 1) = repeated.F.row(7);
  EXPECT_THAT([&] { extract_skeleton(repeated); },
              ::testing::ThrowsMessage<MeshError>(HasSubstr("(1 duplicate faces: remove them)")));
}

// Turned inside out whole, the capsule's flow gave a bone a third of its axis, kept
// without a word; two copies of it on top of each other gave a skeleton that every
// reader refused (its two bones one after joining the coincident joints); two solids
// touching at a vertex were refused naming no vertex.
TEST(SkeletonExtraction, AnInsideOutOrDoubledSurfaceGivesItsSkeletonAndATouchingOneIsNamed) {
  REQUIRE_EXTRACTION();
  const Mesh m = make_capsule(1, 8, 24, 48);
  const Skeleton outward = extract_skeleton(m);
  Mesh inside_out = m;
  inside_out.F.col(1).swap(inside_out.F.col(2));
  const Skeleton turned = extract_skeleton(inside_out);
  EXPECT_EQ(turned.joints.rows(), outward.joints.rows());
  EXPECT_LT((turned.joints - outward.joints).cwiseAbs().maxCoeff(), 1e-9);
  const Eigen::Index n = m.V.rows();
  Mesh doubled{Eigen::MatrixX3d(2 * n, 3), Eigen::MatrixX3i(2 * m.F.rows(), 3)};
  doubled.V << m.V, m.V;
  doubled.F << m.F, (m.F.array() + static_cast<int>(n)).matrix();
  const Skeleton twin = extract_skeleton(doubled);
  EXPECT_NO_THROW(parse_skeleton(skeleton_json(twin), "twin")) << skeleton_json(twin);
  EXPECT_GT(twin.joints.col(2).maxCoeff() - twin.joints.col(2).minCoeff(), 6.0);
  // A speck (1e-3 across) a thousand units away set the flow's scale for both: the
  // capsule's bone was 0.025 long. Each solid flows on its own; the speck gets no bone.
  const Mesh speck = make_icosphere(5e-4, 1);
  Mesh with_speck{Eigen::MatrixX3d(n + speck.V.rows(), 3), Eigen::MatrixX3i(m.F.rows() + speck.F.rows(), 3)};
  with_speck.V << m.V, speck.V.rowwise() + Eigen::RowVector3d(1000, 0, 0);
  with_speck.F << m.F, (speck.F.array() + static_cast<int>(n)).matrix();
  const Skeleton far = extract_skeleton(with_speck);
  EXPECT_EQ(far.joints.rows(), outward.joints.rows());
  EXPECT_LT((far.joints - outward.joints).cwiseAbs().maxCoeff(), 1e-9);
  Mesh touching{Eigen::MatrixX3d(2 * n, 3), Eigen::MatrixX3i(2 * m.F.rows(), 3)};
  Eigen::Index top = 0;
  m.V.col(2).maxCoeff(&top);  // the second capsule stands on the first's pole
  touching.V << m.V, (m.V.rowwise() + Eigen::RowVector3d(0, 0, m.V(top, 2) - m.V.col(2).minCoeff()));
  Eigen::Index bottom = 0;
  m.V.col(2).minCoeff(&bottom);
  Eigen::MatrixX3i upper = (m.F.array() + static_cast<int>(n)).matrix();
  for (Eigen::Index f = 0; f < upper.rows(); ++f)
    for (int c = 0; c < 3; ++c)
      if (upper(f, c) == n + bottom) upper(f, c) = static_cast<int>(top);
  touching.F << m.F, upper;
  EXPECT_THAT([&] { extract_skeleton(touching); },
              ::testing::ThrowsMessage<MeshError>(HasSubstr("; vertex " + std::to_string(top) + " is non-manifold")));
}

TEST(SkeletonExtraction, ASurfaceWithoutInsideIsRefusedNotLoopedOn) {
  // A tetrahedron with two vertices at one place: closed and manifold, but a double-sided
  // triangle. CGAL's flow looped forever in its inside test on it.
  REQUIRE_EXTRACTION();
  Mesh flat;
  flat.V.resize(4, 3);
  flat.V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0;
  flat.F.resize(4, 3);
  flat.F << 0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3;
  EXPECT_THAT([&] { extract_skeleton(flat); },
              ::testing::ThrowsMessage<MeshError>(HasSubstr("needs a surface that encloses a volume")));
  Mesh thin = make_capsule(1, 8, 16, 24);
  thin.V.col(1) *= 1e-6;  // thin but not flat: extracted
  EXPECT_GE(extract_skeleton(thin).bones.size(), 1u);
}

TEST(SkeletonExtraction, SkeletonArapOnAnExtractedSkeletonKeepsMoreVolumeThanArap) {
  REQUIRE_EXTRACTION();
  const Mesh m = make_capsule(1, 8, 24, 48);
  const ResolvedConstraints bend = test::capsule_bend(m);
  const Skeleton skeleton = load_or_extract_skeleton("auto", m);
  SolveOptions so;
  so.iterations = 100;
  DeformOptions arap;
  DeformOptions skel;
  skel.method = Method::SkeletonArap;
  const DeformResult plain = deform(m, bend, arap, so);
  const DeformResult with = deform(m, bend, skel, so, &skeleton);
  EXPECT_LT(with.errors.volume_error, 0.75 * plain.errors.volume_error) << with.errors.volume_error << " vs " << plain.errors.volume_error;
}
