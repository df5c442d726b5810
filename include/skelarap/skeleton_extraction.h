#pragma once
/// \file skeleton_extraction.h
/// Skeletons extracted from the mesh, for users without a hand-made skeleton:
/// CGAL's mean curvature flow skeletonization (Tagliasacchi et al. 2012) gives a
/// curve skeleton (a dense graph of medially centered points), which is then reduced
/// to a few bones that skeleton-ARAP can sample: the chains between branch and end
/// nodes are simplified (Douglas–Peucker, tolerance relative to the local radius) and
/// short terminal spurs (bumps, not limbs) are pruned.
///
/// Why CGAL: it is the well-kept implementation of a standard curve-skeleton method
/// for closed triangle meshes, in Debian (libcgal-dev). The extraction is built when
/// CGAL is found; skeleton_extraction_available() says whether it was.

#include <skelarap/mesh.h>
#include <skelarap/io.h>
#include <skelarap/skeleton.h>

#include <functional>
#include <string>
#include <vector>

namespace skelarap {

/// Called after each contraction step of the mean curvature flow with the steps done
/// (from 1; CGAL stops when the surface's area settles, or at 500), and with 0 while the
/// surface is prepared for the flow (between its parts, and every 2,000 edge collapses
/// of a fine mesh's coarsening: 8.3 s of a 319,602-vertex capsule's 8.9). An exception it
/// throws stops the extraction and reaches the caller, nothing kept: a cancel button,
/// Python's Ctrl-C (the whole takes 4.5-7 s on the 43k-vertex armadillo, whose first
/// step, 1.8 s inside CGAL, is not interrupted).
using FlowProgress = std::function<void(int steps)>;

/// A curve skeleton before simplification: points, the edges between them, and a
/// local radius per point (the mean distance to the surface vertices it stands for;
/// > 0, used to scale the simplification).
struct CurveSkeleton {
  Eigen::MatrixX3d points;     ///< #P x 3
  std::vector<Edge> edges;
  std::vector<double> radius;  ///< #P
  /// #P x 3: the centroid of the surface vertices each point stands for (the point
  /// itself where it stands for none).
  Eigen::MatrixX3d centroid;
  /// Vertices of the surface the flow ran on: the mesh's, or fewer when a surface finer
  /// than the flow's scale was coarsened first (see curve_skeleton).
  int flow_vertices = 0;
  /// Vertices of the surface before that: the mesh's vertices that a face uses (the
  /// others are left out of the flow).
  int surface_vertices = 0;
};

struct SkeletonExtractionOptions {
  /// Douglas–Peucker tolerance of each chain between branch and end nodes, as a
  /// multiple of the chain's median radius: a joint is kept where the curve leaves
  /// the straight bone by more than this. Smaller: more, shorter bones.
  double simplify = 0.5;
  /// A terminal branch (from an end node to a branch node) shorter than this multiple
  /// of the branch node's radius is removed: it is a bump of the surface, not a limb.
  double prune = 1.0;
  /// See FlowProgress; none by default.
  FlowProgress progress;
};

/// Reduces a curve skeleton to joints and bones (see the file comment): nodes of
/// degree 1 (ends) and ≥ 3 (branches) are always joints, chains between them keep the
/// Douglas–Peucker points, closed loops are cut at two points. The result passes
/// validate_skeleton. \throw InvalidInput for an empty, malformed or edgeless curve.
Skeleton simplify_curve_skeleton(const CurveSkeleton& curve, const SkeletonExtractionOptions& options = {});

/// Whether extract_skeleton is available (skelarap built with CGAL).
bool skeleton_extraction_available();

/// The curve skeleton of a closed triangle mesh by mean curvature flow (CGAL's
/// defaults; a surface with more than 10% of its edges shorter than the flow's
/// min_edge_length, 0.002 × the bounding-box diagonal, is coarsened first, or the flow
/// collapses it), not simplified, but kept inside: a point outside the surface moves to
/// its centroid when that is inside, else to the middle of the inward chord through
/// its nearest surface vertex (near the concave junction of a thin arm the flow's
/// curve can cut the corner through the outside; see docs/methods.md, skeleton extraction, for the figures);
/// then three rounds of smoothing along the chains, each move kept only inside.
/// Reproducible bit for bit: the same mesh gives the same curve on every call and in
/// every run (CGAL's flow orders its collapses by address; its memory comes from an
/// arena whose addresses follow the calls). Calls from several threads take turns.
/// \throw MeshError naming the problem when the mesh is not closed and manifold;
/// Error when built without CGAL.
CurveSkeleton curve_skeleton(const Mesh& mesh, const FlowProgress& progress = {});

/// curve_skeleton (with options.progress) then simplify_curve_skeleton.
Skeleton extract_skeleton(const Mesh& mesh, const SkeletonExtractionOptions& options = {});

/// The rig of a skinned scene (glTF skins, FBX and COLLADA bones) as a skeleton, in the
/// coordinates of `file.mesh`: a joint at each bone's origin in the bind pose, a bone
/// from each joint to the joint of its nearest ancestor bone in the node hierarchy. A
/// joint at its parent's place (twist and helper bones) is merged into the parent, and
/// joints on no bone are left out. Joints outside the surface (a root between the feet)
/// are kept: the correlation drops the points whose rays miss and warns. Throws
/// InvalidInput naming the file when it has no rig (not a scene, or no mesh with bones)
/// or the rig has no bone of non-zero length.
Skeleton rig_skeleton(const MeshFile& file);

/// "auto": extract_skeleton(mesh); anything else: read_skeleton(spec) (a file named
/// auto can be given as ./auto). "rig" needs the MeshFile overload.
Skeleton load_or_extract_skeleton(const std::string& spec, const Mesh& mesh,
                                  const SkeletonExtractionOptions& options = {});
/// Also "rig": rig_skeleton(file) (a file named rig can be given as ./rig). A MeshError of
/// the extraction (an open or flat mesh) starts with the file's name.
Skeleton load_or_extract_skeleton(const std::string& spec, const MeshFile& file,
                                  const SkeletonExtractionOptions& options = {});

/// The file that load_or_extract_skeleton(spec, ...) reads: `spec`, or "" for "auto" and
/// "rig", which are not files (a front end's outputs must not replace it).
std::string skeleton_spec_file(const std::string& spec);

/// The skeleton as JSON text in the format parse_skeleton reads. \throw InvalidInput
/// ("cannot write <source>: ...", as validate_skeleton) for a skeleton it would refuse.
std::string skeleton_json(const Skeleton& skeleton);

}  // namespace skelarap
