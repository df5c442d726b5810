#pragma once
/// \file region_cubics.h
/// The polynomials of the per-bone volume constraint (deformer_volume.cpp, hold_region_volumes).
///
/// Region r's volume along x + Σ_k μ_k D_k is a cubic polynomial in μ, exactly:
///
///     vol_r = c_r + Σ_k g_rk μ_k + Σ_kl H_rkl μ_k μ_l + Σ_klm T_rklm μ_k μ_l μ_m,
///     c_r = vol_r(x),  g_rk = ∇vol_r(x)·D_k,  H_rkl = x·Q_r(D_k, D_l),  T_rklm = ⅓ D_m·Q_r(D_k, D_l),
///
/// with Q_r the polarized volume gradient: Q_r(U, V)_a = Σ (u_b × v_c + v_b × u_c) / 12
/// over the region's faces (a, b, c), so that Q_r(Y, Y) = ∇vol_r(Y). The fields
/// Q_r(D_k, D_l) and T depend on the directions alone, which change only when they are
/// refreshed; for new positions the cubics need one pass over the faces (c and g, all
/// directions at once) and dot products with the fields (H), and Newton on μ then runs
/// on the B polynomials without touching the mesh. (Newton on the region volumes
/// themselves took one pass over the mesh per step and per direction: the constraint
/// cost 1.6–2.1× the time of the same skeleton without it.)
///
/// With many regions the B² fields and B³ cubic terms cost more than they save (the 32
/// regions of an extracted skeleton on the 43,243-vertex armadillo: 730 MB of fields,
/// 328 ms per iteration; direct, 42–54 ms and a fifth of the memory), so above
/// kMaxCubicRegions regions evaluate() forms y = x + Σ μ_k D_k at each μ Newton tries and
/// takes each region's volume and slopes from its gradient at y ("direct" mode: a pass
/// over the support rows per evaluation, O(rows · B), instead of O(rows · B²) per
/// position and O(rows · B³) per refresh). Reading the B directions is most of such a
/// pass, so the direct mode keeps them in single precision, a row's B directions
/// together: y is still formed in double precision, and the caller takes the surface
/// from combined_positions(), so the volumes held are those of the result (to the
/// rounding of its coordinates as it leaves the frame, as with any result); the
/// directions' rounding (about 1e-7 relative) only perturbs the step, which the next
/// iterations correct as they do any step that is not yet the converged one.
///
/// A region's closing fans are faces too: each cut loop's centroid is one extra row,
/// its "apex" (the mean of the loop's rows), so every sum treats the fans and the mesh
/// faces alike.
///
/// Every region is closed (volume_regions.h: the cuts that meet at a branch are one
/// loop), so its volume is the same about any point, and the sums are taken about the
/// frame's origin (the rest's median corner, detail::corner_median_frame), which follows
/// the handles (Deformer::Impl::follow_volume_frame).
/// (Until session 45 a region through a branch was open, its volume depended on that
/// point, and session 44 summed the positions about their vertex mean, corrected for the
/// mean's motion along the directions: two more passes over the rows per projection,
/// which the closed regions do not need.)

#include <skelarap/volume_regions.h>

#include "detail/large_pages.h"
#include "detail/volume_terms.h"

#include <Eigen/Core>

#include <array>
#include <vector>

namespace skelarap::detail {

/// Above this many regions, RegionCubics evaluates the volumes directly (see above). On
/// the 4,034-vertex capsule bend with a chain of B bones, one core, ms per iteration
/// cubic / direct (single-precision directions): B = 2 0.32 / 0.35, 3 0.33 / 0.36,
/// 4 0.34 / 0.36, 6 0.38 / 0.37, 8 0.42 / 0.39; the cactus's 9 bones 0.081 / 0.071, the
/// horse's 16 0.37 / 0.26.
constexpr int kMaxCubicRegions = 5;

class RegionCubics {
 public:
  /// The regions of a closed mesh with `vertices` vertices and faces F. Rows are packed
  /// with the vertices first and the apexes from row `apex_row` ≥ `vertices` on (the
  /// rows between are free for the caller: packed_positions()). Positions are taken in
  /// `frame` (packed by pack_rows with it): the volumes, their gradients and the
  /// directions (of those gradients) are the frame's, the positions handed out
  /// (combined_positions) the caller's.
  void set_up(const VolumeRegions& regions, const Eigen::MatrixX3i& F, int vertices, int apex_row,
              const VolumeFrame& frame = {}, int max_cubic_regions = kMaxCubicRegions);
  int count() const { return regions_; }
  /// Whether evaluate() passes over the regions' rows (many regions) instead of using the cubics.
  bool direct() const { return direct_; }
  /// Moves the frame's origin (the caller's, between solves: the sums depend on no
  /// position kept from before; directions are not in the frame).
  void set_frame_origin(const Eigen::RowVector3d& origin) { frame_.origin = origin; }

  /// Every region's volume gradient at Y (its first n rows), for gradient().
  void gradients(const Eigen::MatrixX3d& Y);
  /// G = ∇vol_r at the last gradients() call on the first n rows (the apexes' parts
  /// spread over their loops' vertices); G's other rows are set to 0.
  void gradient(int r, Eigen::MatrixX3d& G) const;
  /// G = Σ_r w[r] ∇vol_r at the last gradients() call, as gradient() lays each out.
  void weighted_gradient(const Eigen::VectorXd& w, Eigen::MatrixX3d& G) const;
  /// The directions D[k] (their first n rows) changed: the fields and T.
  void set_directions(const std::vector<Eigen::MatrixX3d>& D);
  /// The positions X (their first n rows) changed: c, g and H, for the current
  /// directions. `packed`: packed_positions() already holds X's first n rows.
  void set_positions(const Eigen::MatrixX3d& X, bool packed);
  /// Where set_positions packs X (rows [0, n), in the frame; a caller may write them
  /// there first).
  Row4* packed_positions() { return positions_.data(); }
  /// residual[r] = vol_r(x + Σ μ_k D_k) − target[r] and, unless jacobian is null,
  /// (*jacobian)(r, k) = ∂residual[r]/∂μ_k (the residual alone skips, in the direct
  /// mode, the dot products with every direction).
  void evaluate(const Eigen::VectorXd& mu, const Eigen::VectorXd& target, Eigen::VectorXd& residual,
                Eigen::MatrixXd* jacobian);
  /// evaluate() calls so far (Deformer::solve reports its own: SolveReport::volume_evaluations).
  long evaluations() const { return evaluations_; }
  /// Direct mode: the first n rows of X set to x + Σ μ_k D_k as evaluate() forms them
  /// (taken out of the frame), so that the volumes it found are those of X (the
  /// directions are held in single precision there, see below). The cubic mode leaves
  /// the update to the caller.
  void combined_positions(const Eigen::VectorXd& mu, Eigen::MatrixX3d& X);

 private:
  // Packed rows [0, n): the first n rows of the positions X (in the frame) or of a
  // direction D (rotated or not); [apex_row_, rows_): the apexes.
  void pack_positions(const Eigen::MatrixX3d& X, Row4* rows) const;
  void pack_direction(const Eigen::MatrixX3d& D, bool rotated, Row4* rows) const;
  void set_apexes(Row4* rows) const;  // the apex rows from rows [0, n)
  void add_gradient(int r, double weight, Eigen::MatrixX3d& G) const;  // G += weight ∇vol_r
  int pair_index(int k, int l) const { return k * regions_ - k * (k - 1) / 2 + (l - k); }  // k ≤ l

  int regions_ = 0, n_ = 0, apex_row_ = 0, rows_ = 0, pairs_ = 0, triples_ = 0;
  long evaluations_ = 0;
  VolumeFrame frame_;
  bool direct_ = false;
  std::vector<Row4> trial_;  // direct mode: x + Σ μ_k D_k
  std::vector<int> loop_begin_, loop_vertex_;
  // The faces and fans grouped by region: region r's are [face_begin_[r], face_begin_[r+1]).
  std::vector<int> f0_, f1_, f2_, face_begin_;
  // Each region's rows (its support), with their corners: support_[s] is a row of region
  // r for s in [support_begin_[r], support_begin_[r+1]), and ∇vol_r at that row is
  // Σ y_a × y_b / 6 over its corners c in [corner_begin_[s], corner_begin_[s+1]), with
  // (a, b) = corner_rows_[2c], corner_rows_[2c + 1].
  std::vector<int> support_, support_begin_, corner_begin_;
  std::vector<int> corner_rows_;
  std::vector<Row4> fields_;  // Q_r(D_k, D_l) at support row s: fields_[s · pairs_ + pair_index(k, l)]
  std::vector<Row4> positions_, gradient_rows_, support_gradient_;
  // The cubic mode: direction k's extended rows at k · rows_ (rotated: the face pass's).
  std::vector<Row4, LargePageAllocator<Row4>> direction_block_, rotated_block_;
  std::vector<const Row4*> direction_pointers_, rotated_pointers_;
  // Direct mode: direction k of row i at interleaved_[i · B + k], single precision, as
  // D_k / direction_scale_[k] (a power of two above max |D_k|: any D_k a double holds
  // fits a float so, at full precision); scaled_mu_[k] = μ_k · direction_scale_[k]; the μ
  // of trial_.
  std::vector<Row4f, LargePageAllocator<Row4f>> interleaved_;
  Eigen::VectorXd direction_scale_, scaled_mu_, trial_mu_;
  void combine(const Eigen::VectorXd& mu);  // trial_ = x + Σ μ_k D_k
  // The coefficients, per region r: c_r; g(r, k); H over the pairs k ≤ l (pair_k_, pair_l_),
  // times the number of their orderings, at p·B + r; T over the triples k ≤ l ≤ m
  // (triple_*), times the number of their orderings, at t·B + r.
  Eigen::VectorXd constant_;
  Eigen::MatrixXd slope_;
  std::vector<int> pair_k_, pair_l_, triple_k_, triple_l_, triple_m_;
  std::vector<double> quadratic_, cubic_;
  // Work items of the parallel passes, summed in item order (independent of threads).
  struct Item {
    int region, first, count, lo, hi;  // directions or pairs [first, first + count), faces or support rows [lo, hi)
  };
  std::vector<Item> face_items_, dot_items_;  // one parallel pass runs both lists
  std::vector<Item> direct_items_;             // direct mode: blocks of each region's support rows
  std::vector<double> face_sums_, dot_sums_, direct_sums_;
  std::vector<double> cubic_terms_;  // D_m·Q_r(pair p) at (r·B + m)·pairs + p
};

}  // namespace skelarap::detail
