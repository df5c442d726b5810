#pragma once
/// \file laplacian.h
/// Edge weights of the discrete Laplace–Beltrami operator.
///
/// Cotangent weights w_ij = ½(cot α_ij + cot β_ij) [Pinkall & Polthier 1993], α and β
/// the angles opposite edge (i, j). Each cotangent is computed as dot/|cross| with the
/// cross product floored at 1e-12 of the product of the edge lengths, so zero-area
/// triangles give large but finite values; the edge weight is then clamped to
/// [kMinCotangentWeight, kMaxCotangentWeight]. Clamping keeps every weight positive,
/// which keeps the ARAP system positive definite and its energy monotone (obtuse
/// triangles give negative cotangent sums; CGAL clamps those too). The bounds are
/// dimensionless, and the sides are scaled by a power of two to about 1 first (the cross
/// product's norm squared would overflow beyond lengths of 1e77), so the weights are the
/// same at every scale.

#include <skelarap/mesh.h>

#include <Eigen/SparseCore>
#include <vector>

namespace skelarap {

enum class Weighting { Cotangent, Uniform };

inline constexpr double kMinCotangentWeight = 1e-4;
inline constexpr double kMaxCotangentWeight = 1e4;

/// An undirected weighted edge (a < b).
struct WeightedEdge {
  int a = 0, b = 0;
  double weight = 0;
};

/// Cotangent of the angle at `apex` in the triangle (apex, p, q).
double cotangent(const Eigen::Vector3d& apex, const Eigen::Vector3d& p, const Eigen::Vector3d& q);

/// Weighted unique edges of the mesh. `clamped` (if given) counts edges whose weight
/// was clamped. Non-manifold edges sum the cotangents of all incident triangles.
std::vector<WeightedEdge> edge_weights(const Mesh& mesh, Weighting weighting, int* clamped = nullptr);

/// Graph Laplacian of weighted edges over `node_count` nodes: L_ii = Σ_j w_ij,
/// L_ij = −w_ij (symmetric positive semidefinite; L·1 = 0).
Eigen::SparseMatrix<double> graph_laplacian(int node_count, const std::vector<WeightedEdge>& edges);

}  // namespace skelarap
