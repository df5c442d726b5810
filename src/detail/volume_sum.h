#pragma once
// The unchecked pieces of mesh.h's volume functions, for callers that checked the faces
// once and call every frame (DeformationMeter). The same operations in the same order as
// volume_frame and signed_volume, so the same bits.

#include <skelarap/mesh.h>

#include <Eigen/Core>

namespace skelarap::detail {

/// volume_frame's rule: the scale from the bounding box [lo, hi] of the corners, about
/// `origin` (median_corner).
VolumeFrame frame_of_box(const Eigen::RowVector3d& lo, const Eigen::RowVector3d& hi, const Eigen::RowVector3d& origin);

/// The origin of volume_frame: the per-coordinate median of the first corners of up to
/// 1,023 faces spread evenly over F (unchecked: F's indices must be rows of V).
Eigen::RowVector3d median_corner(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F);

/// The per-coordinate median of every vertex that is a corner of F, each once (the
/// upper median: one of the values, no rounding): a point inside the surface that a far
/// corner cannot move, and that does not depend on the order of the vertices or the
/// faces (unchecked). O(#V + #F), for set-up and measurement, not for every frame.
Eigen::RowVector3d median_of_corners(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F);

/// The frame about median_of_corners, with volume_frame's scale. The per-bone regions
/// are summed in it (VolumeRegions::frame), so that their round-off depends on neither
/// the numbering (as volume_frame's sample of the faces' first corners does) nor a
/// spike (as the bounding box's centre, the rule until session 46, did).
VolumeFrame corner_median_frame(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F);

/// Σ over the faces, in order, of a·(b × c), the corners in `frame` (six times the
/// signed volume there). F's indices must be rows of V.
double volume_sum(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F, const VolumeFrame& frame);

/// The signed volume in V's units, summed in `frame`: volume_sum / 6, then divided by
/// the frame's scale three times (each division exact: a power of two), as
/// signed_volume(V, F) returns it.
double volume_in_units(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F, const VolumeFrame& frame);

}  // namespace skelarap::detail
