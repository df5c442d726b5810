#pragma once
/// \file mesh.h
/// The triangle mesh type of the core and the topology and geometry queries the
/// solvers and `skelarap info` need. Matrices follow libigl: V is #V x 3, F is #F x 3.

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products, used with every mesh
#include <skelarap/errors.h>  // what every function here and in the headers that include this one throws
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace skelarap {

/// A triangle mesh: positions and triangles (indices into V, counter-clockwise seen from outside).
struct Mesh {
  Eigen::MatrixX3d V;  ///< #V x 3 vertex positions
  Eigen::MatrixX3i F;  ///< #F x 3 triangle corner indices

  int vertex_count() const { return static_cast<int>(V.rows()); }
  int face_count() const { return static_cast<int>(F.rows()); }
};

/// An undirected edge (a < b).
using Edge = std::array<int, 2>;

/// Unique undirected edges of the triangles, sorted lexicographically.
std::vector<Edge> unique_edges(const Eigen::MatrixX3i& F);

/// Connected components of the graph of triangle edges. Unreferenced vertices
/// form components of their own.
struct Components {
  std::vector<int> of_vertex;  ///< #V component id per vertex, 0..count-1
  int count = 0;
};
Components connected_components(int vertex_count, const Eigen::MatrixX3i& F);
/// The faces of each connected component that has any, in component order (a face by the
/// component of its corners); vertices no face uses have none.
std::vector<Eigen::MatrixX3i> faces_by_component(const Mesh& mesh);
/// Connected components of an explicit edge list over `node_count` nodes.
Components connected_components(int node_count, const std::vector<Edge>& edges);

/// Where volumes are summed: on the positions (x − origin) · scale, about an origin near
/// the mesh and in units of about its size. The triple products a·(b × c) of the volume
/// sum, taken about the coordinates' origin, cancel down to the volume from terms of
/// |x|³ (a capsule of volume 28.4 at 5e6 from the origin came out 0.05% off, at 1e7 3.8%),
/// and they overflow long before the volume does; in the frame they are of the size of
/// the volume itself. The scale is a power of two, so that scaling rounds nothing.
struct VolumeFrame {
  Eigen::RowVector3d origin = Eigen::RowVector3d::Zero();
  double scale = 1;
};
/// The frame of the corners of F: about the per-coordinate median of the first corners
/// of up to 1,023 faces spread evenly over F (a corner itself: no rounding), and the power
/// of two that takes the corners' largest extent into [1, 2) (1 when they coincide). The
/// median keeps the origin inside the surface when one corner is far out: about the
/// bounding box's centre (the rule until session 43) a spike 1e7 times the capsule's size
/// left the rest of it 5e6 from the origin, rounded there, and its volume 40% off; now
/// 3e-15 (test Volume.OneCornerFarOutDoesNotCostTheVolumeItsDigits). A fixed sample, so
/// that the editor's per-frame meter pays the same small selection at any size.
/// The volume functions below and volume_frame throw InvalidInput naming the face when
/// a corner of F is not a row of V (V of another mesh).
VolumeFrame volume_frame(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F);

/// Signed volume enclosed by the triangles (divergence theorem); positive for
/// outward-facing triangles of a closed surface. Summed in volume_frame(V, F), so that
/// it does not depend on where the mesh is or how large. (For an open surface, the
/// signed volume of the cones from the frame's origin.)
double signed_volume(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F);
/// The signed volume of the positions taken in `frame`, (V − origin) · scale: scale³
/// times the volume.
double signed_volume(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F, const VolumeFrame& frame);

/// Gradient of signed_volume with respect to every vertex position (#V x 3), summed in
/// volume_frame(V, F) as signed_volume is.
Eigen::MatrixX3d signed_volume_gradient(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F);
/// The same into `G`, which must already be #V x 3 (no allocation).
void signed_volume_gradient(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F, Eigen::Ref<Eigen::MatrixX3d> G);

/// One step of midpoint subdivision: every edge gets a vertex at its midpoint and
/// every triangle (a, b, c) becomes the four (a, ab, ca), (ab, b, bc), (ca, bc, c),
/// (ab, bc, ca), with the orientation of the original. The new triangles lie in the
/// old ones (planar, no smoothing), so the surface, its enclosed volume and its
/// closedness are unchanged; the edges are half as long. The original vertices keep
/// their indices; the edge midpoints follow in unique_edges(F) order.
/// #V + #E vertices, 4 #F faces.
Mesh subdivide_midpoint(const Mesh& mesh);

/// Diagonal of the axis-aligned bounding box (0 for an empty mesh).
double bounding_box_diagonal(const Eigen::MatrixX3d& V);

/// A 64-bit hash of the mesh's positions and faces (their bytes; never 0): what a
/// result made for one mesh records of it, so that its use with another is caught
/// (SkeletonEdges::mesh_fingerprint).
std::uint64_t mesh_fingerprint(const Mesh& mesh);

/// The faces of a mesh wound one way and facing out, as `skelarap convert --orient` writes
/// them. First, across every edge of exactly two faces, the faces of each patch so joined
/// take one winding: that of most of them (a patch that cannot, a one-sided surface as a
/// Möbius strip, is left as it was, with a note). Then every closed patch faces out as its
/// solid does (the rule of detail/nested_parts.h, the patches taken as parts: solids that
/// touch at a vertex are two), so that a part exported inside-out turns, with the parts
/// inside it, and a cavity stays one. An open part has no outside: it keeps the winding of most of its
/// faces. A face is reversed as (a, b, c) → (a, c, b).
struct OrientedFaces {
  Eigen::MatrixX3i F;                ///< the mesh's faces, those in `reversed` reversed
  std::vector<char> reversed;        ///< #F, whether each face was reversed
  int reversed_count = 0;            ///< faces reversed
  int turned_parts = 0;              ///< closed parts turned whole (inside-out ones)
  std::vector<std::string> notes;    ///< what was left as it was, and why
};
OrientedFaces orient_faces(const Mesh& mesh);

/// Topology and quality report of a mesh, as printed by `skelarap info`.
struct MeshDiagnostics {
  int vertices = 0, faces = 0, edges = 0;
  Eigen::Vector3d bbox_min = Eigen::Vector3d::Zero(), bbox_max = Eigen::Vector3d::Zero();
  int components = 0;
  int boundary_edges = 0;
  int boundary_loops = 0;
  int non_manifold_edges = 0;      ///< edges with more than two incident triangles
  int non_manifold_vertices = 0;   ///< vertices whose one-ring is not a single fan
  int degenerate_faces = 0;        ///< zero-area triangles (area ≤ 1e-12 × the square of their own size)
  int duplicate_faces = 0;         ///< triangles with the same three corners as an earlier one
  int unreferenced_vertices = 0;
  int coincident_vertices = 0;     ///< used vertices at exactly the position of another (unwelded)
  int inconsistently_oriented_edges = 0;  ///< interior edges traversed twice in the same direction
  bool closed = false;             ///< no boundary and no non-manifold edges
  bool manifold = false;           ///< no non-manifold edges or vertices
  double volume = 0;               ///< signed enclosed volume, meaningful only when closed
  /// Lengths of the edges with finite ends (0 when there is none): the mean, the unit of
  /// the default skeleton spacing (SkeletonOptions), the median, and the longest with its
  /// vertices. A mean far above the median says that a few long edges (a spike) inflate it.
  double mean_edge_length = 0, median_edge_length = 0, longest_edge_length = 0;
  Edge longest_edge{0, 0};
  std::vector<std::string> problems;  ///< one line per problem, naming the elements
};
MeshDiagnostics diagnose_mesh(const Mesh& mesh);

/// Whether every edge has exactly two incident triangles that traverse it in opposite
/// directions (a closed, consistently oriented surface that encloses a volume); if not,
/// what it would take (`requirement`, "a closed mesh") and what is wrong (`problem`: the
/// number of boundary and non-manifold, or inconsistently oriented, edges and one of them).
struct ClosedSurfaceCheck {
  std::string requirement, problem;  ///< both empty when closed
  bool closed() const { return problem.empty(); }
};
ClosedSurfaceCheck check_closed(const Mesh& mesh);

/// Throws MeshError unless check_closed() finds the mesh closed; the message names
/// `purpose` and the problem.
void require_closed(const Mesh& mesh, const std::string& purpose);

/// A closed surface's signed volume that says it encloses none: at most 1e-12 of its
/// bounding box diagonal cubed (flat or collapsed: a relative volume change means
/// nothing), or beyond the double range.
bool encloses_no_volume(double volume, double bounding_box_diagonal);

/// Why a closed surface that encloses no volume (encloses_no_volume) does not: "it is flat
/// or collapsed", or, when its connected parts enclose volumes of opposite signs that
/// cancel, which parts do (one is inside out), naming a vertex of each, or, when a part
/// encloses a volume for its own size but not for the whole mesh's box, that the parts
/// lie too far apart for their size (a small body and a prop 1e5 of its sizes away).
std::string why_no_volume(const Mesh& mesh);

/// Checks that every coordinate is finite, every index in range, every face has
/// three distinct corners. Throws InvalidInput naming the element at fault.
/// `what` names the source (a file name) in the message.
void validate_mesh(const Mesh& mesh, const std::string& what = "mesh");
/// validate_mesh, and every vertex within ±kMaxCoordinate (below): what the deformation,
/// the skeleton's correlation and the skeleton extraction take. Throws InvalidInput
/// naming the vertex, so that a stray vertex at 1e200 is named as the fault rather than
/// the skeleton that the rays then missed.
void validate_deformable_mesh(const Mesh& mesh, const std::string& what = "mesh");

/// The largest coordinate magnitude the deformation accepts (rest positions and
/// targets): its energies sum squared lengths, which overflow double precision near
/// 1e154, and a motion of 1e300 gave a finite mesh with an infinite energy.
constexpr double kMaxCoordinate = 1e100;

}  // namespace skelarap
