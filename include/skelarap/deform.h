#pragma once
/// \file deform.h
/// One-shot deformation: correlation (skeleton methods), set-up, solve and the error
/// figures, in one call. The CLI, the demo and the bench use it; interactive callers
/// keep a Deformer and call solve() per frame instead.

#include <skelarap/constraints.h>
#include <skelarap/deformer.h>
#include <skelarap/metrics.h>
#include <skelarap/skeleton.h>

#include <functional>

namespace skelarap {

struct DeformResult {
  Eigen::MatrixX3d U;                  ///< #V x 3 deformed positions
  SolveReport solve;
  DeformationErrors errors;
  double setup_seconds = 0;            ///< correlation + weights + factorization
  int least_squares_refinements = 0;   ///< Deformer::least_squares_refinements
  int steps = 1;                       ///< DeformSteps::count
  // Skeleton methods only:
  SkeletonEdges skeleton;              ///< the correlation used
  Eigen::MatrixX3d skeleton_positions; ///< #S x 3 deformed skeleton points
  double skeleton_edge_error = 0;      ///< RMS relative length change of skeleton edges
  double cross_section_area_error = 0; ///< RMS relative change of the fan areas
  int skeleton_unknowns = 0;           ///< Deformer::skeleton_unknown_count (the knots)
  // Volume constraint only: |volume − volume_scale × rest volume| / that target (the
  // global volume; errors.volume_error is the change from the rest volume).
  double volume_target_error = 0;
  // Per-bone volume constraint only:
  VolumeRegions volume_regions;        ///< the regions held
  /// #regions, the relative volume change of each from rest, as errors.volume_error is
  /// the whole's: |vol_r(U) − vol_r(rest)| / vol_r(rest).
  Eigen::VectorXd region_volume_errors;
  /// #regions, each one's error against its target, as volume_target_error is the
  /// whole's: |vol_r(U) − S·vol_r(rest)| / (S·vol_r(rest)), S = volume_scale (the same as
  /// region_volume_errors at S = 1).
  Eigen::VectorXd region_volume_target_errors;
  /// Non-fatal notes on the result (e.g. a per-bone region whose rest volume is not
  /// positive), for the caller to show.
  std::vector<std::string> warnings;

  /// The correlation's warnings, then these.
  std::vector<std::string> all_warnings() const {
    std::vector<std::string> all = skeleton.warnings;
    all.insert(all.end(), warnings.begin(), warnings.end());
    return all;
  }
};

/// Reaching the targets in steps, as a drag in the editor does: the handles move a
/// fraction k / count of their motions at step k (targets_part_way), and each step is a
/// solve of solve_options.iterations iterations warm-started from the step before. One
/// solve from the rest shape takes the targets as positions only, so it cannot tell a turn
/// of 360° from none (the rest shape) nor 270° from −90°; in steps the shape follows the
/// motion's way where the method keeps it (skeleton-ARAP keeps a full twist, ARAP's
/// per-vertex rotations unwind it).
struct DeformSteps {
  /// 1: one solve from the initial guess (at most 100000). Step k solves for k / count of
  /// the motions (targets_part_way), step 1 from the initial guess and each later one
  /// warm-started from the step before.
  int count = 1;
  /// Called after each step k = 1..count with its positions (e.g. to write frames). What
  /// it throws ends deform() and reaches the caller.
  std::function<void(int step, const Eigen::MatrixX3d& U)> on_step;
};

/// Deforms `mesh` under `constraints`. `skeleton` is required for
/// Method::SkeletonArap. Throws what the steps throw (InvalidInput, SolverError).
/// With steps.count > 1, result.solve is the last step's solve, except `iterations`,
/// `rejected_steps`, `extrapolation_trials`, `extrapolations`, `volume_evaluations` and `seconds`, which sum the
/// steps (seconds_per_iteration averages their iterations); `converged` is the last step's.
DeformResult deform(const Mesh& mesh, const ResolvedConstraints& constraints, const DeformOptions& options,
                    const SolveOptions& solve_options = {}, const Skeleton* skeleton = nullptr,
                    const SkeletonOptions& skeleton_options = {}, const DeformSteps& steps = {});

/// The report of a deform() call as JSON text, the object `skelarap deform` prints:
/// method, sizes, iterations, times, volume, volume_error, edge_error, handle_error,
/// the energy per iteration, the options used, for skeleton-arap its skeleton figures
/// (skeleton_points, skeleton_edges, skeleton_edge_error, cross_section_area_error,
/// ...), with a volume constraint volume_target_error, with per-bone volume each
/// region's volume_error, and any warnings.
std::string deform_report_json(const Mesh& mesh, const DeformOptions& options, const SolveOptions& solve_options,
                               const DeformResult& result);

/// Area of the cross-section fan of every skeleton point: Σ ½|(v_j − s) × (v_{j+1} − s)|
/// over consecutive fan vertices (cyclic), with s the point's position; 0 for a joint
/// point (SkeletonEdges::point_joint), whose edges are no cross section. This and the two
/// below throw InvalidInput (naming the function) when skeleton_positions is not one row
/// per skeleton point or a skeleton edge's vertex is not a row of the vertices given.
Eigen::VectorXd cross_section_areas(const SkeletonEdges& skeleton, const Eigen::MatrixX3d& vertices,
                                    const Eigen::MatrixX3d& skeleton_positions);

/// RMS over skeleton points (joint points left out) of the relative change of their fan area.
double cross_section_area_error(const SkeletonEdges& skeleton, const Eigen::MatrixX3d& rest_vertices,
                                const Eigen::MatrixX3d& vertices, const Eigen::MatrixX3d& skeleton_positions);

/// RMS over skeleton edges of the relative change of their length.
double skeleton_edge_length_error(const SkeletonEdges& skeleton, const Eigen::MatrixX3d& rest_vertices,
                                  const Eigen::MatrixX3d& vertices, const Eigen::MatrixX3d& skeleton_positions);

}  // namespace skelarap
