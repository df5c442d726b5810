// The volume constraints of the global step (DeformOptions::volume): the whole enclosed
// volume with one multiplier (hold_volume), or every bone region's with one each
// (hold_region_volumes, on detail/region_cubics.h).
#include "deformer_impl.h"

namespace skelarap {

namespace {

// Newton's line search on the region volumes halves a failed step up to this many
// times. Far from the targets the first steps overshoot by orders of magnitude (a volume
// scale of 1e6: 13 halvings), but a failed step that the Jacobian predicts to take less
// than kLeastGain off the residual's norm is not halved at all: that is a region out of
// reach (docs/methods.md, "A region can also be out of reach"), where the residual cannot fall and
// every halving failed too, 30 wasted evaluations (each a pass over the regions' rows)
// at the end of every projection. (On the armadillo every such step had a predicted gain
// below 1e-6: the regions in reach were at their targets, the residual was the others'.)
// In the ordinary runs measured (the per-bone models of data/experiments.json, the
// protocol's two-bone capsules, 200 random drags of the bench's --drags) no full step
// ever failed.
constexpr int kMaxStepHalvings = 30;
constexpr double kLeastGain = 1e-3;

// Coefficients c0..c3 of vol(X + μ D) as a cubic in μ. Per triangle (a, b, c) with
// directions (α, β, γ), 6·vol is Σ a·(b × c); expanded, the μ² term is Σ_i X_i·∇(6 vol)(D)_i
// and the μ³ term 6·vol(D), both fixed by D (`d_gradient_rows` = ∇vol(D) per vertex,
// `direction_volume` = vol(D), computed when D is: pack_direction_terms): one parallel
// pass over the faces for c0 and c1 (detail/volume_terms.h, on X and D packed as rows)
// that also does the per-vertex dot for c2.
std::array<double, 4> volume_cubic(const std::vector<detail::Row4>& x_rows, const std::vector<detail::Row4>& d_rows,
                                   const std::vector<detail::Row4>& d_gradient_rows, int n, const Eigen::MatrixX3i& F,
                                   double direction_volume, std::vector<std::array<double, 3>>& partial) {
  const int *f0 = F.col(0).data(), *f1 = F.col(1).data(), *f2 = F.col(2).data();
  // Block b of faces also takes the b-th share of the vertices' dot for c2, so that one
  // parallel pass gives all three (a serial dot after it cost a third as much again).
  const int faces = static_cast<int>(F.rows()), blocks = (faces + face_block - 1) / face_block;
  const int vertex_share = blocks > 0 ? (n + blocks - 1) / blocks : n;
  const std::array<double, 3> c = detail::parallel_block_sum<3>(faces, face_block, partial, [&](int lo, int hi) {
    const std::array<double, 2> terms = detail::face_volume_terms(f0, f1, f2, lo, hi, x_rows.data(), d_rows.data());
    const int b = lo / face_block, v0 = std::min(n, b * vertex_share), v1 = std::min(n, v0 + vertex_share);
    return std::array<double, 3>{terms[0], terms[1], detail::row_dot_sum(x_rows.data(), d_gradient_rows.data(), v0, v1)};
  });
  return {c[0] / 6, c[1] / 6, c[2], direction_volume};
}

// The root of c0 + c1 μ + c2 μ² + c3 μ³ = target nearest μ = 0, by Newton from 0
// with step halving (the cubic is monotone near 0 whenever c1 ≠ 0).
double nearest_root(const std::array<double, 4>& c, double target) {
  auto value = [&](double m) { return ((c[3] * m + c[2]) * m + c[1]) * m + c[0] - target; };
  auto slope = [&](double m) { return (3 * c[3] * m + 2 * c[2]) * m + c[1]; };
  double mu = 0;
  for (int it = 0; it < 60; ++it) {
    const double f = value(mu), d = slope(mu);
    if (f == 0 || d == 0) break;
    double step = f / d;
    // Halve the step until |f| decreases, so Newton cannot jump to a far root.
    for (int h = 0; h < 30 && std::abs(value(mu - step)) > std::abs(f); ++h) step *= 0.5;
    mu -= step;
    if (std::abs(step) <= 1e-16 * (1 + std::abs(mu))) break;
  }
  return mu;
}

// 6 ∇vol at vertex i: Σ over its faces (i, j, k), in the face's order, of y_j × y_k.
inline void volume_gradient_row(const int* corner_offset, const std::array<int, 2>* corner_pairs, int i,
                                const double* y0, const double* y1, const double* y2, double g[3]) {
  double a = 0, b = 0, c = 0;
  for (int q = corner_offset[i]; q < corner_offset[i + 1]; ++q) {
    const int j = corner_pairs[q][0], k = corner_pairs[q][1];
    a += y1[j] * y2[k] - y2[j] * y1[k];
    b += y2[j] * y0[k] - y0[j] * y2[k];
    c += y0[j] * y1[k] - y1[j] * y0[k];
  }
  g[0] = a, g[1] = b, g[2] = c;
}
}  // namespace

void Deformer::Impl::volume_gradient(double step, Eigen::MatrixX3d& G) {
  // The positions X + step D taken into the frame first, in a pass that vectorizes
  // (taken in the gather, the subtractions doubled its arithmetic), then gathered per
  // vertex (corner_pairs), so in parallel and without races.
  detail::parallel_for_blocks(n, [&](int lo, int hi) {
    const int rows = hi - lo;
    framed_positions.middleRows(lo, rows) =
        ((X.middleRows(lo, rows) + step * direction_all.middleRows(lo, rows)).rowwise() - frame.origin) * frame.scale;
  }, kParallelNodes, 4096);
  const double *y0 = framed_positions.col(0).data(), *y1 = framed_positions.col(1).data(), *y2 = framed_positions.col(2).data();
  double *g0 = G.col(0).data(), *g1 = G.col(1).data(), *g2 = G.col(2).data();
  detail::parallel_for_blocks(n, [&](int lo, int hi) {
    for (int i = lo; i < hi; ++i) {
      double g[3];
      volume_gradient_row(corner_offset.data(), corner_pairs.data(), i, y0, y1, y2, g);
      g0[i] = g[0] / 6, g1[i] = g[1] / 6, g2[i] = g[2] / 6;
    }
  }, kParallelNodes, 1024);
}

// For the direction D (direction_all): ∇vol(D) per vertex, as if D were positions, and
// D itself, packed for the cubic (direction_gradient_rows; direction_rows rotated to
// (z, x, y)), and vol(D) = ⅓ Σ D·∇vol(D) (vol is cubic): one parallel pass over the
// vertices, summed in block order.
void Deformer::Impl::pack_direction_terms() {
  const double *d0 = direction_all.col(0).data(), *d1 = direction_all.col(1).data(), *d2 = direction_all.col(2).data();
  const std::array<double, 1> sum = detail::parallel_block_sum<1>(n, kParallelNodes, direction_partial, [&](int lo, int hi) {
    double dot = 0;
    for (int i = lo; i < hi; ++i) {
      double g[3];
      volume_gradient_row(corner_offset.data(), corner_pairs.data(), i, d0, d1, d2, g);
      for (double& c : g) c /= 6;
      direction_gradient_rows[i] = detail::Row4{{g[0], g[1], g[2], 0}};
      direction_rows[i] = detail::Row4{{d2[i], d0[i], d1[i], 0}};
      dot += d0[i] * g[0] + d1[i] * g[1] + d2[i] * g[2];
    }
    return std::array<double, 1>{dot};
  });
  direction_volume = sum[0] / 3;
}

// The surface rows the solve does not write (hard-constrained vertices, vertices
// without edges) into position_rows: they stay put during a solve, and the solve
// stores the others (global_step).
void Deformer::Impl::pack_unsolved_rows() {
  for (int v = 0; v < n; ++v)
    if (slot[v] < 0) detail::pack_rows(X, v, v + 1, frame, packed_positions());
}

void Deformer::Impl::solve_direction(const Eigen::MatrixX3d& G, Eigen::MatrixX3d& D, bool least_squares_form) {
  if (least_squares_form) {
    const int nf = static_cast<int>(free_nodes.size());
    for (int k = 0; k < nf; ++k) gradient_F.row(k) = G.row(free_nodes[k]);
    least_squares.solve(gradient_F, direction_F);
    for (int k = 0; k < nf; ++k) D.row(free_nodes[k]) = direction_F.row(k);
  } else {
    classical.solve_mapped(G, D, nullptr, /*add_constant=*/false);  // (G's skeleton rows, hence its knot rows, are 0)
    expand_knots(D);
  }
  // A free part that follows the rest rigidly keeps its rest shape: with soft constraints
  // it is in the solve (held at rest), and a direction that changed its volume was undone
  // when it was moved into place, which left the whole volume off its target (the fuzz's
  // volume scale 1.3 with one anchor: 3e-4 off). Hard constraints fix its nodes, D = 0
  // there; so here. (It is a component of its own, so nothing else depends on its rows.)
  if (!hard())
    for (const Passenger& p : passengers)
      for (int v : p.vertices) D.row(v).setZero();
  // Soft constraints: D's translations are round-off amplified as the positions' are
  // (hold_soft_centroids), and a volume gradient sums to zero over a component, so the
  // exact D has its constrained nodes' centroid at 0. Taken at x + μ D far off the frame,
  // the next gradient lost its digits: with a weight of 1e-6, per bone, the procedural
  // cactus held at rest came out 9e4 from rest after 5 iterations (with the shift before
  // the volume step, global_step; test SoftConstraints.AWeakAnchorAtRestLeavesTheShapeAtRest).
  if (!hard()) centre_soft_groups(D, nullptr, 0);
}

void Deformer::Impl::add_lagged_volume_term(Eigen::MatrixX3d& rhs) {
  lagged_multiplier = 0;
  volume_term_lagged = false;
  // Not at a refresh: its fresh D is taken where this step lands, as before. (Lagged at
  // the first 3 iterations' refreshes too, Anderson on the 1,794-vertex capsule bend
  // settled in another minimum, 3.33 against 2.94, with 6 folded edges.)
  if (!options.volume_lag || options.volume == VolumeConstraint::Off || !have_direction || refresh_volume_direction()) return;
  const bool per_bone = options.volume == VolumeConstraint::PerBone;
  if (per_bone ? (mu.array() == 0).all() : volume_multiplier == 0) return;
  volume_term_lagged = true;
  bool into_rhs = false;
  if (per_bone) {
    // Σ_k μ′_k ∇vol_k(X), from the regions' own gradient pass (the fans to the cut loops'
    // centroids spread over the loops, as for the directions).
    lagged_mu = mu;
    lagged_weights = lagged_mu / frame.scale;  // out of the frame
    region_cubics.gradients(X);
    region_cubics.weighted_gradient(lagged_weights, lagged_gradient);
  } else {
    lagged_multiplier = volume_multiplier;
    // ∇vol(X) in the frame, by the vectorized corner-pair kernel on X packed in the frame
    // (detail/volume_terms.h; as a scalar gather it cost a fifth of an iteration at 4,034
    // vertices), added to the rows as it is computed.
    const double length = lagged_multiplier / frame.scale;  // μ′ out of the frame
    into_rhs = hard() || passengers.empty();
    Eigen::MatrixX3d& out = into_rhs ? rhs : lagged_gradient;
    detail::parallel_for_blocks(n, [&](int lo, int hi) { detail::pack_rows(X, lo, hi, frame, lagged_rows.data()); },
                                kParallelNodes, 4096);
    const detail::Row4* y = lagged_rows.data();
    const int zero = 0;
    double *o0 = out.col(0).data(), *o1 = out.col(1).data(), *o2 = out.col(2).data();
    detail::parallel_for_blocks(n, [&](int lo, int hi) {
      detail::Row4* g = lagged_gradient_rows.data();
      detail::pair_cross_sums(corner_offset.data(), corner_pairs.data()->data(), lo, hi, &y, &zero, &zero, 1, g, 1);
      if (into_rhs) {
        for (int i = lo; i < hi; ++i) o0[i] += length * g[i].v[0], o1[i] += length * g[i].v[1], o2[i] += length * g[i].v[2];
      } else {
        for (int i = lo; i < hi; ++i) o0[i] = length * g[i].v[0], o1[i] = length * g[i].v[1], o2[i] = length * g[i].v[2];
      }
    }, kParallelNodes, 1024);
  }
  if (into_rhs) return;
  // A free part that follows the rest rigidly has no part in the volume step (as D = 0 there).
  if (!hard())
    for (const Passenger& p : passengers)
      for (int v : p.vertices) lagged_gradient.row(v).setZero();
  rhs.topRows(n) += lagged_gradient.topRows(n);
}

void Deformer::Impl::hold_volume(bool least_squares_form, bool positions_packed) {
  const bool refresh = refresh_volume_direction();
  count_volume_step(refresh);
  // D = A⁻¹ ∇vol(X + step D) (skeleton points have no volume gradient), with the cubic's
  // D-only terms: ∇vol(D), and vol(D) = ⅓ Σ D·∇vol(D) (vol is cubic).
  auto compute_direction = [&](double step) {
    volume_gradient(step, gradient_all);  // rows [0, n); the skeleton rows stay 0
    solve_direction(gradient_all, direction_all, least_squares_form);
    have_direction = true;
    pack_direction_terms();
  };
  // The μ that puts x₀ + μ D at the target volume: the cubic's root nearest 0.
  auto multiplier = [&] {
    if (!positions_packed) {
      pack_positions(X);
      positions_packed = true;
    }
    return nearest_root(volume_cubic(position_rows, direction_rows, direction_gradient_rows, n, F, direction_volume, cubic_partial),
                        target_volume);
  };
  if (refresh) {
    // ∇vol is taken where the result will be: at x₀ projected along the last direction
    // (the first time, at x₀ itself). The iteration's fixed point x* = x₀ + μ A⁻¹ ∇vol(·)
    // is then a KKT point of the constrained energy, A x* − b = μ ∇vol(x*), up to the
    // change of D between refreshes. Taken at x₀ (until session 15), it was not: the
    // plain iteration settled 4e-5 (relative) above the constrained minimum on the
    // 4,034-vertex capsule bend, its energy rose in 599 of 1,500 steps, and Anderson,
    // which found the lower energies, was pulled back up (229 rejected steps; now 33).
    compute_direction(have_direction ? multiplier() / frame.scale : 0);
  }
  const double correction = multiplier();
  // A re-projection of Anderson's combination leaves the multiplier of the plain step,
  // which a rejection of the combination returns to.
  if (!reuse_volume_direction) volume_multiplier = lagged_multiplier + correction;
  const double step = correction / frame.scale;  // μ out of the frame (exact: a power of two)
  // X += μ D (zero off the free nodes), in parallel; per column as Eigen segments, so
  // that it vectorizes (the element loop over three columns did not: possible aliasing).
  detail::parallel_for_blocks(N, [&, step](int lo, int hi) {
    for (int c = 0; c < 3; ++c) X.col(c).segment(lo, hi - lo) += step * direction_all.col(c).segment(lo, hi - lo);
  }, 8 * kParallelNodes, 4096);
}

void Deformer::Impl::hold_region_volumes(bool least_squares_form, bool positions_packed) {
  const int B = regions.count;
  const bool refresh = refresh_volume_direction();
  count_volume_step(refresh);
  // D_k = A⁻¹ ∇vol_k(Y), one solve per region.
  auto compute_directions = [&](const Eigen::MatrixX3d& Y) {
    region_cubics.gradients(Y);
    for (int k = 0; k < B; ++k) {
      region_cubics.gradient(k, region_gradient);
      solve_direction(region_gradient, region_direction[k], least_squares_form);
    }
    region_cubics.set_directions(region_direction);
    have_direction = true;
    jacobian_for_directions = false;
  };
  // The μ that puts every region at its target: Newton with step halving on the region
  // volumes (detail/region_cubics.h). A global step starts from the previous global
  // step's μ; re-projecting an accelerated iterate, a combination of iterates at their
  // targets, starts from 0 (on the cactus's 9 bones: 22% fewer Newton steps than from
  // the global step's μ). The Jacobian's pseudo-inverse copes with a region whose volume
  // the constraints fix (all its vertices constrained: D_k = 0).
  // The Jacobian is kept while the residual falls at least 100-fold per step (chord
  // steps: a residual alone skips the direct mode's dots with every direction), and
  // taken anew where it does not. In the direct mode, where those dots are most of an
  // evaluation, a projection starts from the last Jacobian for the same directions (the
  // positions moved little since) and keeps it in step with Broyden's rank-one update,
  // J += (Δr − J s) sᵀ / sᵀs after each step s, taking it anew only where a step cuts
  // the residual less than tenfold (pinned: the armadillo's 44 bones 0.77–0.82× the time
  // per iteration, the paper's 9–16-bone models 0.93–0.96×).
  // With the lagged term (volume_lag) this step solves for the correction to its μ′_k,
  // from 0, and μ = μ′ + the correction.
  Eigen::VectorXd& multipliers = reuse_volume_direction ? reprojection_mu : mu;
  const bool lagged = !reuse_volume_direction && volume_term_lagged;
  if (reuse_volume_direction || lagged) multipliers.setZero();
  // Y += Σ μ_k D_k (out of the frame) on rows [first, N), in parallel, per column as
  // Eigen segments (as in hold_volume).
  auto add_directions = [&](Eigen::MatrixX3d& Y, int first) {
    const double length = 1 / frame.scale;  // exact: a power of two
    detail::parallel_for_blocks(N - first, [&](int lo, int hi) {
      lo += first, hi += first;
      for (int k = 0; k < B; ++k)
        for (int c = 0; c < 3; ++c)
          Y.col(c).segment(lo, hi - lo) += (multipliers[k] * length) * region_direction[k].col(c).segment(lo, hi - lo);
    }, 8 * kParallelNodes, 4096);
  };
  auto solve_multipliers = [&] {
    if (!multipliers.allFinite()) multipliers.setZero();
    region_cubics.set_positions(X, positions_packed);
    positions_packed = true;
    bool jacobian_at_mu = !(region_cubics.direct() && jacobian_for_directions);
    region_cubics.evaluate(multipliers, region_target, residual, jacobian_at_mu ? &jacobian : nullptr);
    if (jacobian_at_mu) jacobian_solver.compute(jacobian);
    jacobian_for_directions = true;
    // Stop at round-off of a sum over the faces (a few 1e-15 relative).
    const double tolerance = 1e-13 * region_target.cwiseAbs().maxCoeff();
    for (int it = 0; it < 30 && residual.cwiseAbs().maxCoeff() > tolerance; ++it) {
      delta.noalias() = jacobian_solver.solve(residual);
      double step = 1;
      bool improved = false;
      for (int h = 0; h < kMaxStepHalvings && !improved; ++h, step *= 0.5) {
        mu_trial = multipliers - step * delta;
        region_cubics.evaluate(mu_trial, region_target, residual_trial, nullptr);
        improved = residual_trial.norm() < residual.norm();
        if (!improved && !jacobian_at_mu) break;  // a stale Jacobian: take it anew first
        // A failed step that the Jacobian itself expected to gain next to nothing: the
        // residual is at its least-squares floor (a region out of reach), and shorter
        // steps gain nothing either. (residual_change as the buffer: no allocation.)
        if (!improved && h == 0) {
          residual_change = residual;
          residual_change.noalias() -= jacobian * delta;
          if (residual_change.norm() >= (1 - kLeastGain) * residual.norm()) break;
        }
      }
      if (!improved && jacobian_at_mu) break;
      const bool broyden = region_cubics.direct();
      const bool fast = improved && residual_trial.norm() <= (broyden ? 0.1 : 0.01) * residual.norm();
      const bool take_anew = !fast && (improved ? residual_trial : residual).cwiseAbs().maxCoeff() > tolerance;
      if (improved && broyden && !take_anew) {
        // (A region the constraints fix has a zero column, and the minimum-norm step no
        // component along it: the update keeps the column zero.)
        delta = mu_trial - multipliers;
        residual_change = residual_trial - residual;
        residual_change.noalias() -= jacobian * delta;
        const double squared = delta.squaredNorm();
        if (squared > 0) {
          residual_change /= squared;
          jacobian.noalias() += residual_change * delta.transpose();
          jacobian_solver.compute(jacobian);
        }
      }
      if (improved) {
        multipliers.swap(mu_trial);
        residual.swap(residual_trial);
        jacobian_at_mu = false;
      }
      if (take_anew) {
        region_cubics.evaluate(multipliers, region_target, residual, &jacobian);
        jacobian_solver.compute(jacobian);
        jacobian_at_mu = true;
      }
    }
  };
  if (refresh) {
    // As in hold_volume: the gradients are taken at x₀ projected with the last
    // directions, so that the fixed point is a KKT point (the first time, at x₀).
    if (have_direction) {
      solve_multipliers();
      trial = X;
      add_directions(trial, 0);
      compute_directions(trial);
    } else {
      compute_directions(X);
    }
  }
  solve_multipliers();
  // In the direct mode the surface is the one whose region volumes Newton found (formed
  // from the single-precision directions); the skeleton points, which no volume sees,
  // move along the double-precision ones.
  if (region_cubics.direct()) region_cubics.combined_positions(multipliers, X);
  add_directions(X, region_cubics.direct() ? n : 0);
  if (lagged) mu += lagged_mu;
}

}  // namespace skelarap
