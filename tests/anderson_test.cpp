// Anderson acceleration of the local-global iteration (SolveOptions::anderson_window).
#include "detail/anderson_kernels.h"
#include "test_util.h"

#include <skelarap/deform.h>

#include <algorithm>
#include <random>

using namespace skelarap;

namespace {
// Energies before each iteration (and the final one) of a solve from the initial guess.
std::vector<double> energies(Deformer& d, const ResolvedConstraints& c, int iterations, int window,
                             SolveReport* report = nullptr, bool extrapolate = true) {
  SolveOptions so;
  so.iterations = iterations;
  so.anderson_window = window;
  so.extrapolate = extrapolate;
  Eigen::MatrixX3d U;
  const SolveReport r = d.solve(c.targets, U, so);
  if (report) *report = r;
  return r.energy;
}

// First iteration from which the energy stays within `relative` of `best` (or -1).
// (With skeleton-ARAP's fan scales the energy is refreshed as they move, and may dip
// below the converged one before a refresh lifts it: as skelarap_bench --convergence.)
int iterations_to_reach(const std::vector<double>& e, double best, double relative) {
  size_t k = e.size();
  while (k > 0 && std::abs(e[k - 1] - best) <= relative * best) --k;
  return k == e.size() ? -1 : static_cast<int>(k);
}
}  // namespace

TEST(Anderson, ReachesTheConvergedEnergyInAtMostHalfTheIterations) {
  const Mesh m = make_capsule(1, 8, 16, 32);
  const auto c = test::capsule_bend(m);
  const SkeletonEdges s = correlate_skeleton(m, capsule_skeleton(8));
  for (Method method : {Method::Arap, Method::SkeletonArap}) {
    DeformOptions o;
    o.method = method;
    Deformer d(m, o, method == Method::SkeletonArap ? &s : nullptr);
    d.set_constraints(c.vertices);
    const std::vector<double> plain = energies(d, c, 4000, 0), accelerated = energies(d, c, 4000, 5);
    const double best = std::min(plain.back(), accelerated.back());  // the lower converged energy
    const int n_plain = iterations_to_reach(plain, best, 1e-6), n_fast = iterations_to_reach(accelerated, best, 1e-6);
    ASSERT_GT(n_plain, 0) << to_string(method);
    ASSERT_GT(n_fast, 0) << to_string(method);
    EXPECT_LE(2 * n_fast, n_plain) << to_string(method) << ": " << n_fast << " vs " << n_plain;
  }
}

TEST(Anderson, AcceptedEnergiesNeverRise) {
  // The safeguard: every iterate kept has an energy no higher than the one before.
  const Mesh m = make_capsule(1, 8, 16, 32);
  const auto c = test::capsule_bend(m);
  Deformer d(m);
  d.set_constraints(c.vertices);
  SolveReport r;
  const std::vector<double> e = energies(d, c, 300, 5, &r);
  for (size_t k = 1; k < e.size(); ++k) EXPECT_LE(e[k], e[k - 1] * (1 + 1e-12)) << "iteration " << k;
  EXPECT_GT(r.rejected_steps, 0);  // this bend does trigger the safeguard
  // The trend extrapolation (on by default) takes its anchor at iteration 10, then
  // tries 3 steps at 20, 30, ..., 290 (and a 4th local step restores the chosen iterate
  // unless it was the last tried); a step is taken only where it lowers the energy.
  EXPECT_GE(r.extrapolation_trials, 3 * 28);
  EXPECT_LE(r.extrapolation_trials, 4 * 28);
  EXPECT_LE(r.extrapolations, 28);
}

TEST(Anderson, TrendExtrapolationEndsAtTheSameMinimumAndIsOffWithoutAndersonOrWithTheVolume) {
  const Mesh m = make_capsule(1, 8, 16, 32);
  const auto c = test::capsule_bend(m);
  Deformer d(m);
  d.set_constraints(c.vertices);
  SolveReport with, without, plain;
  const double e_with = energies(d, c, 300, 5, &with).back();
  const double e_without = energies(d, c, 300, 5, &without, false).back();
  EXPECT_EQ(without.extrapolation_trials, 0);
  EXPECT_NEAR(e_with / e_without, 1.0, 1e-6);
  energies(d, c, 300, 0, &plain);
  EXPECT_EQ(plain.extrapolation_trials, 0);
  DeformOptions o;
  o.volume = VolumeConstraint::Global;
  Deformer v(m, o);
  v.set_constraints(c.vertices);
  SolveReport held;
  energies(v, c, 300, 5, &held);
  EXPECT_EQ(held.extrapolation_trials, 0);
}

// A trend trial that is lower only by round-off is not taken: a jump clears Anderson's
// history, and such jumps at the minimum kept skeleton-ARAP from converging to 1e-15
// (here 1,438 iterations instead of 94, with the trials compared before the fan scales'
// refresh and without the slack).
TEST(Anderson, ATrendTrialLowerOnlyByRoundOffIsNotTaken) {
  SKELARAP_SHARED_MESH(m, "bench/meshes/capsule_1794.off");
  const auto c = test::capsule_bend(m);
  const SkeletonEdges s = correlate_skeleton(m, read_skeleton(test::shared_dir() / "bench/capsule.skeleton.json"));
  DeformOptions o;
  o.method = Method::SkeletonArap;
  Deformer d(m, o, &s);
  d.set_constraints(c.vertices);
  SolveOptions so;
  so.iterations = 3000;
  so.tolerance = 1e-15;
  Eigen::MatrixX3d U;
  const SolveReport r = d.solve(c.targets, U, so);
  ASSERT_TRUE(r.converged);
  EXPECT_GT(r.extrapolation_trials, 0);
  EXPECT_LE(r.extrapolations, 2) << r.iterations << " iterations";
  EXPECT_LT(r.iterations, 300);
}

TEST(Anderson, KeepsTheVolumeConstraintAfterEveryIteration) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  DeformOptions o;
  o.volume = VolumeConstraint::Global;
  Deformer d(m, o);
  d.set_constraints(c.vertices);
  const double rest = signed_volume(m.V, m.F);
  Eigen::MatrixX3d U;
  SolveOptions so;
  so.iterations = 1;
  so.anderson_window = 5;
  for (int it = 0; it < 20; ++it) {
    d.solve(c.targets, U, so);
    so.warm_start = true;
    so.iterations = 3;  // several iterations per solve, so that acceleration happens
    EXPECT_NEAR(signed_volume(U, m.F) / rest, 1.0, 1e-10) << "solve " << it;
  }
}

TEST(Anderson, RigidMotionStaysRigid) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::rigid_motion_of_capsule_ends(m, 11, Eigen::RowVector3d(0.5, -1, 2));
  Deformer d(m);  // the default solve options: Anderson acceleration on
  EXPECT_LT(test::max_distance(test::solve_to_convergence(d, c), c.expected), 1e-6 * bounding_box_diagonal(m.V));
}

TEST(Anderson, RejectionsInARowHoldTheAccelerationBack) {
  // With the volume constraint the accelerated steps of the capsule bend keep failing
  // late in the solve; without the hold every other step was rejected there (each
  // rejection costs a local step).
  SKELARAP_SHARED_MESH(m, "bench/meshes/capsule_4034.off");
  const auto c = test::capsule_bend(m);
  DeformOptions o;
  o.volume = VolumeConstraint::Global;
  Deformer d(m, o);
  d.set_constraints(c.vertices);
  SolveReport r;
  const std::vector<double> e = energies(d, c, 1000, 4, &r);
  // 417 of 1000 without the hold, 229 with it.
  EXPECT_LE(10 * r.rejected_steps, 3 * r.iterations) << r.rejected_steps << " rejected of " << r.iterations;
  EXPECT_LT(e.back(), e[10]);
}

TEST(Anderson, AnEnergyOfRoundOffIsNeitherARiseNorUnconverged) {
  // When nothing bends (the handles at rest, or all moved by one rigid motion once the
  // iteration has turned the mesh) every energy is round-off, ~1e-16 of the mesh's
  // scale Σ w|e|²; compared relative to each other, as the safeguard and the tolerance
  // did, they rejected steps that differ by nothing (17 of 60 at rest, each costing a
  // local step) and never converged. Energies below 1e-15 of that scale now count as
  // converged and equal.
  const Mesh m = make_capsule(1, 8, 16, 24);
  const test::RigidMotionCase moved = test::rigid_motion_of_capsule_ends(m, 11, Eigen::RowVector3d(0.5, -1, 2));
  Eigen::MatrixX3d at_rest(moved.targets.rows(), 3);
  for (Eigen::Index k = 0; k < at_rest.rows(); ++k) at_rest.row(k) = m.V.row(moved.vertices[static_cast<size_t>(k)]);
  Deformer d(m);
  d.set_constraints(moved.vertices);
  SolveOptions so;
  so.iterations = 60;
  so.anderson_window = 5;
  Eigen::MatrixX3d U;
  const SolveReport r = d.solve(at_rest, U, so);
  EXPECT_EQ(r.rejected_steps, 0);
  EXPECT_LT(test::max_distance(U, m.V), 1e-9);
  so.tolerance = 1e-8;
  const SolveReport stopped = d.solve(at_rest, U, so);
  EXPECT_TRUE(stopped.converged);
  EXPECT_LE(stopped.iterations, 3);
  // Moved rigidly: the initial guess is far from the turned mesh (energy 38 at first);
  // about 45 iterations reach round-off (2e-14), where the solve now stops.
  const SolveReport turned = d.solve(moved.targets, U, so);
  EXPECT_TRUE(turned.converged);
  EXPECT_LT(turned.iterations, 60);
  EXPECT_LT(test::max_distance(U, moved.expected), 1e-6);
}

// The step's kernels (detail/anderson_kernels.h), both builds, against plain loops, on
// lengths around the 4- and 8-lane steps and a block's 1024 rows.
TEST(Anderson, StepKernelsMatchPlainLoops) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  const auto random = [&](long len) {
    std::vector<double> v(static_cast<size_t>(len));
    for (double& x : v) x = u(rng);
    return v;
  };
  for (const bool baseline : {true, false})
    for (const long len : {1L, 3L, 4L, 7L, 8L, 13L, 1024L, 1027L}) {
      SCOPED_TRACE("baseline " + std::to_string(baseline) + ", length " + std::to_string(len));
      const std::vector<double> x = random(len), x_before = random(len), f_start = random(len), g_start = random(len);
      for (const bool with_column : {true, false}) {
        std::vector<double> f = f_start, g = g_start, df(static_cast<size_t>(len), 9), dg(static_cast<size_t>(len), 9);
        detail::anderson_record(x.data(), x_before.data(), f.data(), g.data(), with_column ? df.data() : nullptr,
                                with_column ? dg.data() : nullptr, len, baseline);
        for (long i = 0; i < len; ++i) {
          const double fi = x[i] - x_before[i];
          EXPECT_EQ(f[i], fi);
          EXPECT_EQ(g[i], x[i]);
          EXPECT_EQ(df[i], with_column ? fi - f_start[i] : 9);
          EXPECT_EQ(dg[i], with_column ? x[i] - g_start[i] : 9);
        }
      }
      const int cols = 5;
      std::vector<std::vector<double>> history;
      const double* columns[cols];
      for (int k = 0; k < cols; ++k) history.push_back(random(len)), columns[k] = history[k].data();
      const std::vector<double> new_df = random(len), f = random(len);
      double new_dots[cols], f_dots[cols];
      std::fill(new_dots, new_dots + cols, 1.0), std::fill(f_dots, f_dots + cols, 2.0);  // the kernel adds to them
      detail::anderson_dots(columns, cols, new_df.data(), f.data(), len, new_dots, f_dots, baseline);
      for (int k = 0; k < cols; ++k) {
        double expected_new = 1, expected_f = 2;
        for (long i = 0; i < len; ++i) expected_new += history[k][i] * new_df[i], expected_f += history[k][i] * f[i];
        EXPECT_NEAR(new_dots[k], expected_new, 1e-12 * len) << k;
        EXPECT_NEAR(f_dots[k], expected_f, 1e-12 * len) << k;
      }
      const double gamma[cols] = {0.5, -1.25, 2, 0, 3};
      std::vector<double> combined = x;
      detail::anderson_combine(combined.data(), columns, gamma, cols, len, baseline);
      for (long i = 0; i < len; ++i) {
        double expected = x[i];
        for (int k = 0; k < cols; ++k) expected -= gamma[k] * history[k][i];
        EXPECT_NEAR(combined[i], expected, 1e-13) << i;
      }
    }
}

// A warm start that continues the last accelerated solve (the same targets, from the U
// it returned) keeps Anderson's history: 3 and then 7 iterations are the 10 of one solve,
// to the bit, with the volume constraint and the skeleton's fan scales too, and off the
// origin (where U is the solve's positions rounded: the history was dropped there until
// session 49). A new target, another U, another window or new constraints start the
// history over.
TEST(Anderson, AWarmStartThatContinuesTheLastSolveKeepsItsHistory) {
  const Mesh at_origin = make_capsule(1, 8, 16, 32);
  const auto at_origin_bend = test::capsule_bend(at_origin);
  for (const Eigen::RowVector3d shift : {Eigen::RowVector3d(0, 0, 0), Eigen::RowVector3d(0, 0, 8), Eigen::RowVector3d(1e4, 0, 0)})
  for (Method method : {Method::Arap, Method::SkeletonArap})
    for (VolumeConstraint volume : {VolumeConstraint::Off, VolumeConstraint::Global}) {
      SCOPED_TRACE(to_string(method) + (volume == VolumeConstraint::Off ? "" : " --volume global") + " shifted by " +
                   std::to_string(shift.x()) + ", " + std::to_string(shift.z()));
      const Mesh m{at_origin.V.rowwise() + shift, at_origin.F};
      auto c = at_origin_bend;
      c.targets.rowwise() += shift;
      Skeleton bone = capsule_skeleton(8);
      bone.joints.rowwise() += shift;
      const SkeletonEdges s = correlate_skeleton(m, bone);
      DeformOptions o;
      o.method = method;
      o.volume = volume;
      const SkeletonEdges* skeleton = method == Method::SkeletonArap ? &s : nullptr;
      SolveOptions so;
      so.iterations = 10;  // (the trend extrapolation, at a solve's tenth iteration, is not reached)
      Eigen::MatrixX3d one;
      Deformer single(m, o, skeleton);
      single.set_constraints(c.vertices);
      single.solve(c.targets, one, so);
      Deformer chained(m, o, skeleton);
      chained.set_constraints(c.vertices);
      Eigen::MatrixX3d U;
      so.iterations = 3;
      EXPECT_FALSE(chained.solve(c.targets, U, so).continued_history);
      so.warm_start = true;
      so.iterations = 7;
      const SolveReport r = chained.solve(c.targets, U, so);
      EXPECT_TRUE(r.continued_history);
      EXPECT_EQ(test::max_distance(U, one), 0.0);
    }
  const Mesh& m = at_origin;
  const auto& c = at_origin_bend;
  Deformer d(m);
  d.set_constraints(c.vertices);
  SolveOptions so;
  so.iterations = 3;
  Eigen::MatrixX3d U;
  d.solve(c.targets, U, so);
  so.warm_start = true;
  EXPECT_TRUE(d.solve(c.targets, U, so).continued_history);
  Eigen::MatrixX3d moved = c.targets;
  moved.row(0).x() += 1e-9;  // another target
  EXPECT_FALSE(d.solve(moved, U, so).continued_history);
  EXPECT_TRUE(d.solve(moved, U, so).continued_history);
  Eigen::MatrixX3d other = U;
  Eigen::Index middle = 0;  // a free vertex (a constrained one would be put back on its target)
  (m.V.col(2).array() - 4).abs().minCoeff(&middle);
  other(middle, 2) += 1e-9;  // another U
  EXPECT_FALSE(d.solve(moved, other, so).continued_history);
  so.anderson_window = 3;  // another window
  EXPECT_FALSE(d.solve(moved, other, so).continued_history);
  d.set_constraints(c.vertices);  // new constraints (the same set)
  EXPECT_FALSE(d.solve(moved, other, so).continued_history);
  so.anderson_window = 0;  // the plain scheme has no history
  EXPECT_FALSE(d.solve(moved, other, so).continued_history);
}

// The same across the trend extrapolation's trials (at a solve's 20th iteration, then
// every 10th): a trial that is not taken leaves no trace, so 5 and then 20 iterations are
// the 25 of one solve to the bit, though only the single solve tries one. With the
// skeleton's fan scales (refreshed every iteration) an untaken trial used to leave
// 2e-8 here: the rotations were recomputed after that iteration's refresh.
TEST(Anderson, AnUntakenTrendTrialLeavesNoTrace) {
  const Mesh m = make_capsule(1, 8, 16, 32);
  const auto c = test::capsule_bend(m);
  const SkeletonEdges s = correlate_skeleton(m, capsule_skeleton(8));
  for (Method method : {Method::Arap, Method::SkeletonArap}) {
    SCOPED_TRACE(to_string(method));
    DeformOptions o;
    o.method = method;
    const SkeletonEdges* skeleton = method == Method::SkeletonArap ? &s : nullptr;
    SolveOptions so;
    so.iterations = 25;
    Eigen::MatrixX3d one;
    Deformer single(m, o, skeleton);
    single.set_constraints(c.vertices);
    const SolveReport whole = single.solve(c.targets, one, so);
    ASSERT_GT(whole.extrapolation_trials, 0);  // the single solve tries the trend at its 20th iteration...
    ASSERT_EQ(whole.extrapolations, 0);        // ... and does not take it
    Deformer chained(m, o, skeleton);
    chained.set_constraints(c.vertices);
    Eigen::MatrixX3d U;
    so.iterations = 5;
    chained.solve(c.targets, U, so);
    so.warm_start = true;
    so.iterations = 20;
    const SolveReport rest = chained.solve(c.targets, U, so);
    ASSERT_TRUE(rest.continued_history);
    ASSERT_EQ(rest.extrapolation_trials, 0);  // 20 iterations: its first trials would be at its 21st
    EXPECT_EQ(test::max_distance(U, one), 0.0);
    EXPECT_EQ(rest.energy.back(), whole.energy.back());
  }
}
