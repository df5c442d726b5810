#pragma once
/// \file skeleton.h
/// Skeletons (graphs of joints and bones), skeleton points sampled along bones, and
/// their correlation with the surface: rays perpendicular to the bone from each
/// skeleton point hit the surface; the nearest vertex to each hit is joined to the
/// point by a skeleton edge, weighted by the cotangent rule in the cross-section fan.
///
/// This is the initialization step of "Skeleton and volume constraints" in
/// skeleton-volume-arap (paper -> code: skeleton points = SkeletonEdges::points,
/// skeleton edges = SkeletonEdges::edges, W_ij = SkeletonEdge::weight).

#include <skelarap/mesh.h>

#include <filesystem>
#include <string>
#include <vector>

namespace skelarap {

/// A skeleton: joints and bones between them (a chain or a tree with branches).
struct Skeleton {
  Eigen::MatrixX3d joints;          ///< #J x 3
  std::vector<Edge> bones;          ///< pairs of joint indices (not necessarily a < b)
  /// What errors and warnings about it call it: the file it was read from, or how it
  /// was made ("extracted skeleton", the rig).
  std::string source = "skeleton";
};

/// Parses `{ "joints": [[x,y,z],...], "bones": [[i,j],...] }`. Throws InvalidInput
/// naming `what` (the file) and the joint or bone at fault (bad JSON, index out of
/// range, zero-length bone, non-finite coordinates, no bones, an unknown key). A
/// "comment" string beside joints and bones is ignored.
Skeleton parse_skeleton(const std::string& json_text, const std::string& what = "skeleton");
/// Reads and parses a skeleton file. \throw IoError naming the path when it cannot
/// be read or is not text (as read_text_input); InvalidInput (naming the path) as parse_skeleton.
Skeleton read_skeleton(const std::filesystem::path& path);

/// Checks a skeleton built in code the way parse_skeleton checks a file: finite
/// joints, at least one bone, bone indices in range, no bone joining a joint to
/// itself, no zero-length bone (relative to the joints' extent), no duplicate bone
/// ([i,j] and [j,i] are the same bone). \throw InvalidInput naming `what` and the
/// joint or bone at fault.
void validate_skeleton(const Skeleton& skeleton, const std::string& what = "skeleton");

/// Options of the skeleton correlation.
struct SkeletonOptions {
  /// Spacing of skeleton points along a bone; 0 means spacing_factor x the mean
  /// surface edge length (of the parts the skeleton's rays reach, on a mesh of several:
  /// a prop beside the body does not make the body's points denser). (A few very long edges, a spike, inflate the mean: when it is
  /// over 3x the median edge length, SkeletonEdges::warnings says so, naming the longest
  /// edge. Regular meshes have it within 1.7x: the shared meshes, the procedural shapes.)
  double spacing = 0;
  /// With spacing 0: the spacing as a multiple of the mean surface edge length (> 0).
  /// 1 keeps the most volume; wider spacings cost less fill in the factor and keep less
  /// (docs/performance.md, the skeleton's cost). The axis knots (DeformOptions::knot_spacing) cut the
  /// fill without thinning the fans.
  double spacing_factor = 1;
  /// Rays per skeleton point, evenly spaced in the plane perpendicular to the bone (>= 3).
  int rays = 16;
  /// Fan cotangent weights are clamped to [min_weight, max_weight] (scale-free: cotangents).
  /// The lower bound keeps every skeleton edge a (weak) spring, so the ARAP energy
  /// stays a sum of non-negative terms; the upper bound stops one nearly degenerate
  /// fan triangle from dominating the system.
  double min_weight = 1e-3;
  double max_weight = 10.0;
  /// A point is dropped when more than this fraction of its raw fan weights lie
  /// outside [min_weight, max_weight]: clamping a few weights is a local repair, but
  /// a fan that is mostly out of range does not describe a cross section.
  double max_clamped_fraction = 0.5;
  /// Joint points: at each joint shared by two or more bones where the joint rule
  /// leaves surface uncovered, one more skeleton point on the joint, joined to the
  /// junction's surface in every direction (see correlate_skeleton, "Joint points").
  bool joint_points = false;
};

/// One skeleton edge: a skeleton point joined to a surface vertex.
struct SkeletonEdge {
  int point = 0;        ///< index into SkeletonEdges::points
  int vertex = 0;       ///< surface vertex index
  double weight = 0;    ///< ½(cot α + cot β) in the cross-section fan, clamped
  double raw_weight = 0;  ///< the same before clamping
};

/// Why skeleton points were dropped (see correlate_skeleton for the rules).
struct SkeletonDrops {
  int outside = 0;          ///< a ray missed, or entered the surface from outside
  int near_joint = 0;       ///< the cross section reaches into another bone's territory
  int few_vertices = 0;     ///< fewer than 3 distinct fan vertices
  int not_star_shaped = 0;  ///< fan vertices not in angular order around the bone
  int over_clamped = 0;     ///< more than max_clamped_fraction of the weights clamped
  int total() const { return outside + near_joint + few_vertices + not_star_shaped + over_clamped; }
};

/// The result of the correlation: the extra unknowns and extra edges of skeleton-ARAP.
struct SkeletonEdges {
  Eigen::MatrixX3d points;          ///< #S x 3 rest positions of the kept skeleton points
  std::vector<int> point_bone;      ///< #S bone index of each point (a joint point: its thickest bone)
  /// #S: the joint of each joint point (SkeletonOptions::joint_points), -1 for a point on
  /// a bone. Joint points come after every bone's points.
  std::vector<int> point_joint;
  std::vector<SkeletonEdge> edges;  ///< grouped by point, in fan (angular) order per point
  /// #S + 1 offsets: the edges of point s are edges[edge_begin[s] .. edge_begin[s+1]).
  std::vector<int> edge_begin;
  /// Pairs of skeleton points that are neighbours along the skeleton (the axis edges
  /// of DeformOptions::axis_weight): consecutive kept points of a bone, and across
  /// each joint the kept points nearest to it of every two bones meeting there (bones
  /// with no kept point are bridged: their joints count as one). Where a joint point
  /// stands, the bones' nearest points are joined to it instead of to each other.
  std::vector<Edge> axis_edges;
  int joint_point_count = 0;        ///< joint points among the points
  int dropped_points = 0;           ///< points dropped (== dropped_by_reason.total())
  SkeletonDrops dropped_by_reason;
  int clamped_weights = 0;          ///< kept edges whose raw weight was clamped
  double spacing = 0;               ///< the spacing used along the bones
  int rays = 0;                     ///< the rays cast per point
  /// #bones: each bone's typical cross-section radius, the median over its inside
  /// points of their median ray length (used by the joint rule).
  std::vector<double> bone_radius;
  std::vector<std::string> warnings;
  /// The mesh correlated with: its mesh_fingerprint() and vertex count. A Deformer given
  /// another mesh refuses these edges (they would join the points to unrelated vertices);
  /// 0 (edges made by hand) is not checked. Edges remapped to a renumbered copy of the
  /// mesh take that copy's mesh_fingerprint().
  std::uint64_t mesh_fingerprint = 0;
  int mesh_vertex_count = 0;
};

/// Samples skeleton points and correlates them with the surface.
///
/// Rules (all scale-free):
/// - Spacing h = options.spacing, or options.spacing_factor x the mean surface edge
///   length (of the parts the rays reach). A bone of length L gets n = max(1, round(L / h)) candidate points at
///   t = (k + ½) / n, k = 0..n-1: mid-intervals, so no point sits on a joint and free
///   bone ends keep a margin h/2.
/// - Rays: options.rays directions cos θ_k u + sin θ_k w, θ_k = 2πk/K, where (u, w)
///   is a fixed orthonormal frame of the bone (u from the coordinate axis least
///   aligned with the bone, w = d × u), so the fans run counter-clockwise about d.
/// - Outside: a point is dropped if any ray misses, or (on a closed surface) its
///   first hit enters the surface from outside instead of leaving it (the outward
///   side is taken from the sign of the enclosed volume, so inward-oriented meshes
///   work; the winding must be consistent). Rays are not limited to the bone's
///   length: near a free end they may hit the end cap, which is fine.
/// - Joints: where bones i and o share a joint J (leaving it at angle γ), a plane
///   through J separates their cross sections, and a point of i is dropped when one
///   of its ray hits lies beyond it: its cross section would fan into o's. Modelling
///   both bones as tubes of their measured radii r_i, r_o (bone_radius), the plane
///   passes through the crease where the facing tube walls meet, at distance
///   s_C = (r_o + r_i cos γ) / sin γ from J along i; if that crease falls behind J
///   on o, through the rim of o's first cross section. With equal radii r it is the
///   bisector plane: points within r·cot(γ/2) of J are dropped (r at a right angle,
///   none for a straight continuation, γ = π). A thin arm on a thick trunk drops the
///   trunk points only within about the arm's radius of the joint.
/// - Fan: the corner of the hit triangle nearest to each hit, in ray order, without
///   repeats (consecutive, wrap-around, or any vertex already in the fan). Fewer than
///   3 distinct vertices: dropped.
/// - Star shape: the fan vertices projected on the cross-section plane must turn
///   strictly counter-clockwise about the point, by less than π per step and once in
///   total (the triangles of the fan do not fold over); else dropped.
/// - Weights: W_sj = ½(cot α + cot β), α at j_prev in (s, j_prev, j), β at j_next in
///   (s, j, j_next); cot = dot / |cross| with |cross| floored. Clamped to
///   [min_weight, max_weight]; a point with more than max_clamped_fraction of its
///   weights clamped is dropped.
/// - Joint points (options.joint_points): at each joint J shared by 2+ bones and
///   inside the surface, N rays leave J over the whole sphere (a Fibonacci spiral in
///   the coordinate frame; N = 2·K·r/h, r the mean radius of the bones at J, K the
///   rays per point, so that the hits are as dense as a fan's, clamped to [K, 4096]).
///   A hit joins the junction when it lies in no kept point's territory (the slab of
///   its bone's point spacing about its cross section, out to 1.25× its longest ray), no farther
///   from J than 1.1× the farthest rim of the bones' first kept cross sections
///   (hypot of its distance from J and its longest ray; a bone without kept points:
///   its length and 1.5× its radius), and nearer to J than to any other shared
///   joint. The nearest corners of those hits, without repeats, are joined to a new
///   point at J when there are 3 or more; each such edge weighs the mean (clamped)
///   fan weight of the kept points of the bones meeting at J (of all kept points
///   when those bones keep none). Its bone is the thickest of them.
/// The checks run in this order; a dropped point counts under the first it fails.
/// One summary warning is added per kind of drop, per bone without any kept point,
/// and per joint that lies outside a closed surface (ray parity).
/// Large jobs (>= 2^15 rays) run in parallel (oneTBB); the result does not depend on
/// the number of threads.
///
/// \throw InvalidInput for an invalid mesh, skeleton or options, and when no
/// skeleton point can be kept (e.g. the skeleton lies outside the mesh), naming the
/// bones. \throw Error when Embree fails.
SkeletonEdges correlate_skeleton(const Mesh& mesh, const Skeleton& skeleton,
                                 const SkeletonOptions& options = {});

}  // namespace skelarap
