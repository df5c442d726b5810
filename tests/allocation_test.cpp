// Checks the promise of Deformer::solve: after its first call, an iteration allocates
// nothing. Counts calls of the global operator new while a flag is set.
#include "detail/region_cubics.h"
#include "test_util.h"

#include <skelarap/deform.h>
#include <skelarap/volume_regions.h>

#include <atomic>
#include <cstdlib>
#include <new>

namespace {
std::atomic<bool> counting{false};
std::atomic<long> allocations{0};
}  // namespace

void* operator new(std::size_t size) {
  if (counting.load(std::memory_order_relaxed)) allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return operator new(size); }
// The nothrow forms too (std::stable_sort's buffer uses them): every form must pair
// with the free() below, or AddressSanitizer reports a mismatch.
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  if (counting.load(std::memory_order_relaxed)) allocations.fetch_add(1, std::memory_order_relaxed);
  return std::malloc(size ? size : 1);
}
void* operator new[](std::size_t size, const std::nothrow_t& tag) noexcept { return operator new(size, tag); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

using namespace skelarap;

namespace {
// Allocations of a warm-started solve of `iterations`, after a first solve.
long allocations_of_warm_solve(const DeformOptions& o, int iterations, const SkeletonEdges* skeleton = nullptr,
                               int anderson = SolveOptions{}.anderson_window, const Mesh& m = make_capsule(1, 8, 16, 24),
                               const ResolvedConstraints* constraints = nullptr) {
  const auto c = constraints ? *constraints : test::capsule_bend(m);
  Deformer d(m, o, skeleton);
  d.set_constraints(c.vertices);
  Eigen::MatrixX3d U;
  SolveOptions so;
  so.iterations = 2;
  so.final_energy = false;
  so.anderson_window = anderson;
  d.solve(c.targets, U, so);
  so.warm_start = true;
  so.iterations = iterations;
  allocations = 0;
  counting = true;
  d.solve(c.targets, U, so);
  counting = false;
  return allocations;
}
}  // namespace

TEST(Allocation, IterationsAllocateNothing) {
  // solve() itself may allocate a fixed amount (the report's energy list, reserved
  // up front); the iterations must not: 1 and 20 iterations allocate the same.
  for (GlobalStep step : {GlobalStep::Classical, GlobalStep::LeastSquares}) {
    DeformOptions o;
    o.global_step = step;
    EXPECT_EQ(allocations_of_warm_solve(o, 1), allocations_of_warm_solve(o, 1));
    const long one = allocations_of_warm_solve(o, 1), twenty = allocations_of_warm_solve(o, 20);
    EXPECT_EQ(twenty, one) << to_string(step);
  }
  DeformOptions v;
  v.volume = VolumeConstraint::Global;
  EXPECT_EQ(allocations_of_warm_solve(v, 20), allocations_of_warm_solve(v, 1));
  const Mesh m = make_capsule(1, 8, 16, 24);
  const SkeletonEdges s = correlate_skeleton(m, capsule_skeleton(8));
  DeformOptions k;
  k.method = Method::SkeletonArap;
  EXPECT_EQ(allocations_of_warm_solve(k, 20, &s), allocations_of_warm_solve(k, 1, &s));
  // The least-squares form with refinement steps (a skeleton weight of 1e5).
  DeformOptions refined = k;
  refined.global_step = GlobalStep::LeastSquares;
  refined.skeleton_weight = 1e5;
  {
    Deformer d(m, refined, &s);
    d.set_constraints(test::capsule_bend(m).vertices);
    ASSERT_GE(d.least_squares_refinements(), 1);
  }
  EXPECT_EQ(allocations_of_warm_solve(refined, 20, &s), allocations_of_warm_solve(refined, 1, &s));
  // Per-bone volume: two regions, a cut loop, Newton on the multipliers.
  const SkeletonEdges two = correlate_skeleton(m, parse_skeleton(R"({"joints":[[0,0,0],[0,0,3],[0,0,8]],"bones":[[0,1],[1,2]]})"));
  k.volume = VolumeConstraint::PerBone;
  EXPECT_EQ(allocations_of_warm_solve(k, 20, &two), allocations_of_warm_solve(k, 1, &two));
  // Eight regions: Newton evaluates the region volumes directly (detail/region_cubics.h).
  const SkeletonEdges eight = correlate_skeleton(m, test::z_axis_chain({0, 1, 2, 3, 4, 5, 6, 7, 8}));
  ASSERT_GT(bone_volume_regions(m, eight).count, detail::kMaxCubicRegions);
  EXPECT_EQ(allocations_of_warm_solve(k, 20, &eight), allocations_of_warm_solve(k, 1, &eight));
  // A region out of reach (every vertex of bone 5's held, the targets 1.05x): Newton ends
  // each projection on a failed step, and the test of its predicted gain.
  const ResolvedConstraints held = test::holding_in_place(m, test::capsule_bend(m), 4.8, 6.2);
  DeformOptions out_of_reach = k;
  out_of_reach.volume_scale = 1.05;
  EXPECT_EQ(allocations_of_warm_solve(out_of_reach, 20, &eight, 4, m, &held),
            allocations_of_warm_solve(out_of_reach, 1, &eight, 4, m, &held));
  // The lagged volume terms (volume_lag), global and per bone, at a volume scale whose
  // multipliers are far from 0, past a refresh (every 10th step).
  DeformOptions lagged = v;
  lagged.volume_lag = true;
  lagged.volume_scale = 1.2;
  EXPECT_EQ(allocations_of_warm_solve(lagged, 20), allocations_of_warm_solve(lagged, 1));
  DeformOptions lagged_per_bone = k;
  lagged_per_bone.volume_lag = true;
  lagged_per_bone.volume_scale = 1.2;
  EXPECT_EQ(allocations_of_warm_solve(lagged_per_bone, 20, &two), allocations_of_warm_solve(lagged_per_bone, 1, &two));
  EXPECT_EQ(allocations_of_warm_solve(lagged_per_bone, 20, &eight), allocations_of_warm_solve(lagged_per_bone, 1, &eight));
  // The plain scheme (the cases above run with the default Anderson acceleration,
  // whose history is sized once per solve).
  EXPECT_EQ(allocations_of_warm_solve(DeformOptions{}, 20, nullptr, 0), allocations_of_warm_solve(DeformOptions{}, 1, nullptr, 0));
  EXPECT_EQ(allocations_of_warm_solve(v, 20, nullptr, 0), allocations_of_warm_solve(v, 1, nullptr, 0));
}

TEST(Allocation, ParallelIterationsAllocateNothing) {
  // A capsule large enough for the parallel paths: the TBB local step and right-hand
  // side (from 1,024 nodes) and the fused solve split over two threads.
  const Mesh m = make_capsule(1, 8, 48, 96);
  ASSERT_GT(m.vertex_count(), 4000);
  const DeformOptions o;
  EXPECT_EQ(allocations_of_warm_solve(o, 20, nullptr, 5, m), allocations_of_warm_solve(o, 1, nullptr, 5, m));
}
