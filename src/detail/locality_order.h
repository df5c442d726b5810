#pragma once
// A vertex numbering for memory locality: the deformer's edge passes (covariances, the
// right-hand side) read every neighbour's position or rotation, and in a mesh's own
// vertex order those reads can be scattered over the whole array (scanned meshes,
// meshes written by editors). In breadth-first order from a far vertex (Cuthill–McKee
// without the degree sort) a vertex's neighbours lie within about one BFS front of it,
// so that the passes stream through memory. Measured in session 33 (docs/performance.md,
// Vertex order): the armadillo's ARAP iteration took 0.77-0.78x the time of
// its own order, a randomly renumbered 70,802-vertex capsule 0.65x.
#include <Eigen/Core>

#include <vector>

namespace skelarap::detail {

/// order[k] = the vertex placed k-th. Connected components (by the faces) come in
/// the order of their smallest vertex index, each in breadth-first order from the
/// last vertex that a breadth-first search from that smallest vertex reaches (a
/// pseudo-peripheral start). Vertices in no face come as components of their own.
/// Deterministic: it depends only on n and F. F's entries must be in [0, n).
std::vector<int> locality_order(int n, const Eigen::MatrixX3i& F);

/// The faces ordered by their first vertex in a vertex order (`position[v]`: where
/// vertex v stands in it; the smallest of a face's three), ties in the faces' order:
/// face k of the result is face result[k] of F.
std::vector<int> faces_by_first_vertex(int n, const Eigen::MatrixX3i& F, const std::vector<int>& position);

/// The inverse permutation: inverse[order[k]] = k.
std::vector<int> inverse_permutation(const std::vector<int>& order);

}  // namespace skelarap::detail
