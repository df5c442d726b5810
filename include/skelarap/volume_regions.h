#pragma once
/// \file volume_regions.h
/// The regions of the per-bone volume constraint (`--volume per-bone`).
///
/// Each face belongs to the bone of the skeleton point nearest to its centroid (the
/// "vertices whose nearest skeleton point lies on that bone" rule, applied to face
/// centroids so that every face lies in exactly one region), among the points of the
/// face's own connected part (a point's part: the one most of its fan's vertices lie
/// in), so that no region reaches from one separate solid into another. A region is a
/// (bone, part) pair: one per bone on a mesh of one part. A part without a point of its
/// own (a prop) has its faces in the region of the point nearest each. A region's surface is
/// open where it meets another region; every cut loop (a connected set of cut edges,
/// between whichever regions: where three meet, at a branch, their cuts are one loop)
/// is closed by a fan of triangles to the centroid of the loop's vertices, each cut
/// edge fanned once for each of its two regions, in opposite directions. Each region is
/// then a closed surface, whose volume is the same about any point; the region volumes
/// add up to the enclosed volume of the whole mesh, and a bent limb cannot take volume
/// from the body without changing both regions' volumes.

#include <skelarap/mesh.h>
#include <skelarap/skeleton.h>

#include <vector>

namespace skelarap {

struct VolumeRegions {
  int count = 0;                  ///< regions: (bone, part) pairs that own at least one face
  std::vector<int> region_bone;   ///< #regions, the bone of each region (in bone order, then part order)
  /// #regions, the lowest vertex of each region's connected part (the part of its points'
  /// fans): which part a region is, where one bone has points in two (-1: a point without edges).
  std::vector<int> region_part_vertex;
  std::vector<int> face_region;   ///< #F, the region of each face
  /// Cut loops, as vertex lists: loop l has vertices loop_vertex[loop_begin[l] .. loop_begin[l+1]).
  std::vector<int> loop_begin;
  std::vector<int> loop_vertex;
  /// One closing triangle (v, u, centroid of loop) of `region` per cut edge u→v of
  /// that region's faces; each cut edge appears once for each of its two regions.
  struct FanEdge {
    int region, u, v, loop;
  };
  std::vector<FanEdge> fan_edges;
  int loop_count() const { return loop_begin.empty() ? 0 : static_cast<int>(loop_begin.size()) - 1; }
  /// The frame the region volumes are summed in: about the per-coordinate median of the
  /// rest mesh's corner vertices (each once: a point inside the surface that neither the
  /// numbering nor a far corner moves; until session 46 the bounding box's centre, which a
  /// spike pulled far out), with volume_frame's scale. region_volumes sums the positions
  /// about their own such median: a closed region's volume is the same about any point.
  /// (Until session 45 the loops were per pair of regions, a region through a branch was
  /// left open, and its volume depended on that point.)
  VolumeFrame frame;
};

/// Regions of the bones of `skeleton` (a correlation of `mesh`) on the closed mesh.
/// \throw InvalidInput when the skeleton has no point, point_bone is not one bone index
/// (>= 0) per point, or a point is not finite (naming it); MeshError when the mesh is not
/// closed (a region volume needs an enclosed volume).
VolumeRegions bone_volume_regions(const Mesh& mesh, const SkeletonEdges& skeleton);

/// Mean of the rows of M (positions, or any per-vertex vectors) over cut loop l's
/// vertices: with positions, the apex of the loop's closing fans.
Eigen::Vector3d loop_mean(const VolumeRegions& regions, const Eigen::MatrixX3d& M, int loop);

/// Each region as the closed surface whose volume region_volumes() gives, to see or check
/// them: the rows of V, then one row per cut loop (row V.rows() + l: loop l's mean, the
/// apex of its fans); region by region, its faces of F, then its closing fans (v, u,
/// apex). face_region gets the region of every face of the result. InvalidInput as
/// region_volumes.
Mesh region_surfaces(const VolumeRegions& regions, const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F,
                     std::vector<int>& face_region);

/// Signed volume of every region with vertex positions V (#regions), summed in
/// regions.frame's units about V's median corner. InvalidInput when F is not the regions' faces' count or a corner or
/// loop vertex is not a row of V.
Eigen::VectorXd region_volumes(const VolumeRegions& regions, const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F);
/// The same in `frame`'s units (scale³ times the volumes; only its scale counts, the sums
/// being about V's median corner whatever its origin; the deformer's constraint, whose
/// frame is regions.frame).
Eigen::VectorXd region_volumes(const VolumeRegions& regions, const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F,
                               const VolumeFrame& frame);

/// Relative volume change of every region between rest and deformed positions,
/// |vol_r(V) − scale · vol_r(rest)| / |scale · vol_r(rest)|.
Eigen::VectorXd region_volume_errors(const VolumeRegions& regions, const Eigen::MatrixX3d& rest,
                                     const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F, double scale = 1);

}  // namespace skelarap
