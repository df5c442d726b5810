#pragma once
/// \file metrics.h
/// Error measures of a deformation, as reported by `deform --report` and the bench.

#include <skelarap/mesh.h>

#include <string>
#include <vector>

namespace skelarap {

/// |V' − V| / |V| with V the signed enclosed volume (0 when the rest volume is 0).
double volume_error(double rest_volume, double volume);

/// Why the rest mesh has no volume to measure a change of: not closed (check_closed's
/// problem) or closed but flat, collapsed or beyond the double range
/// (encloses_no_volume); empty when it encloses one.
std::string volume_problem(const Mesh& rest);

/// Rest edges of at most this fraction of the mean rest edge length are left out of the
/// edge error: their relative change says nothing of the shape (metrics.cpp).
inline constexpr double kShortEdgeFactor = 1e-4;

/// sqrt(mean over edges of ((l' − l) / l)²). Rest edges of zero length, or of at most
/// kShortEdgeFactor of the edges' mean rest length (two vertices a tiny distance
/// apart), are skipped. InvalidInput naming the vertex when a deformed position is not finite.
double edge_length_error(const Eigen::MatrixX3d& rest, const Eigen::MatrixX3d& deformed, const std::vector<Edge>& edges);

/// Max distance of a constrained vertex from its target. InvalidInput naming the row when a
/// target is not finite or beyond ±kMaxCoordinate, or the vertex when its deformed position
/// is not finite (a NaN would drop out of the maximum).
double max_target_error(const Eigen::MatrixX3d& deformed, const std::vector<int>& vertices, const Eigen::MatrixX3d& targets);

/// Surface edges where the deformed surface folds: edges shared by exactly two triangles
/// whose normals turned more than 90° further apart than at rest (a crease or a fold over
/// that the rest shape does not have: a pinched LSE bend, an arm turned through itself,
/// one part pulled two ways). Triangles of zero area, at rest or deformed, are skipped.
/// InvalidInput when deformed is not one row per rest row, a corner of F is not a row, or a
/// deformed position is not finite (naming the vertex).
struct FoldedEdges {
  int count = 0;
  Edge first = {-1, -1};  ///< the one with the smallest vertex indices, {-1, -1} when none
};
FoldedEdges folded_edges(const Eigen::MatrixX3d& rest, const Eigen::MatrixX3d& deformed, const Eigen::MatrixX3i& F);

/// The usual figures of one deformation of a mesh. These functions throw InvalidInput,
/// naming the function and the element, when the deformed positions are not one row per
/// rest position or one of them is not finite, the targets not one per constrained vertex,
/// or an index is not a row.
struct DeformationErrors {
  /// False when the rest mesh encloses no volume (volume_problem()): then volume_rest and
  /// volume are the signed sums over the faces, which measure nothing, and volume_error is 0.
  bool volume_defined = true;
  double volume_rest = 0, volume = 0, volume_error = 0;
  double edge_error = 0;
  double handle_error = 0;
  FoldedEdges folded;  ///< folded_edges(): the report's folded_edges
};
DeformationErrors measure_deformation(const Mesh& rest, const Eigen::MatrixX3d& deformed,
                                      const std::vector<int>& constrained, const Eigen::MatrixX3d& targets);

/// measure_deformation() for many deformations of one rest mesh, with what depends on the
/// rest alone (its volume, edges and their lengths, the hinges of two triangles and their
/// rest angles) found once: the editor measures every frame, and finding the edges and
/// hinges again (two sorts of the faces' sides) took longer than the iteration itself.
/// The figures are the same to the bit.
class DeformationMeter {
 public:
  explicit DeformationMeter(const Mesh& rest);
  /// InvalidInput, naming the function and the element, when deformed is not one row per
  /// rest vertex or a row is not finite, the targets not one per constrained vertex or a
  /// constrained index not a vertex.
  DeformationErrors measure(const Eigen::MatrixX3d& deformed, const std::vector<int>& constrained,
                            const Eigen::MatrixX3d& targets) const;

 private:
  struct Hinge {
    int f, g;            ///< the two faces
    Edge edge;           ///< the edge they share
    double fold_cosine;  ///< −sin(rest angle): folded when the normals' cosine is below it
  };
  Eigen::MatrixX3i F_;  ///< the rest mesh's faces (its positions are needed at set-up only)
  Eigen::Index vertex_count_ = 0;
  double volume_rest_ = 0;
  bool volume_defined_ = true;  ///< volume_problem() of the rest mesh is empty
  std::vector<Edge> edges_;     ///< of positive rest length
  std::vector<double> length_;  ///< their rest lengths
  std::vector<Hinge> hinges_;   ///< by edge; those that can fold (rest angle below 90°, no face of zero area)
  std::vector<int> corners_;    ///< the vertices that are corners of faces, ascending (the volume frame's box)
  static constexpr int kHingeBlock = 4096;  ///< hinges per block of the parallel fold test
  FoldedEdges folded(const Eigen::MatrixX3d& deformed) const;
  double volume(const Eigen::MatrixX3d& deformed) const;
};

}  // namespace skelarap
