#pragma once
// The unchecked pieces of mesh.h's volume functions, for callers that checked the faces
// once and call every frame (DeformationMeter). The same operations in the same order as
// volume_frame and signed_volume, so the same bits.

#include <skelarap/mesh.h>

#include <Eigen/Core>

namespace skelarap::detail {

/// The frame of a bounding box [lo, hi] (volume_frame's rule).
VolumeFrame frame_of_box(const Eigen::RowVector3d& lo, const Eigen::RowVector3d& hi);

/// Σ over the faces, in order, of a·(b × c), the corners in `frame` (six times the
/// signed volume there). F's indices must be rows of V.
double volume_sum(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F, const VolumeFrame& frame);

/// The signed volume in V's units, summed in `frame`: volume_sum / 6, then divided by
/// the frame's scale three times (each division exact: a power of two), as
/// signed_volume(V, F) returns it.
double volume_in_units(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F, const VolumeFrame& frame);

}  // namespace skelarap::detail
