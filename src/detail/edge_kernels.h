#pragma once
// The two passes over the edge graph of an ARAP iteration, as raw loops over the CSR
// adjacency: the local step's edge covariances and the rotated right-hand side.
//
// Why here and not inline in the deformer: the loops are compiled twice, for the
// baseline ISA and for AVX2+FMA (`#pragma GCC target`, chosen at run time like the
// rotation and solve kernels), and FMA contraction alone takes 7–10% off the
// covariance pass and ~5% off the right-hand side at 70k vertices (same run, Release).
// Raw pointers only, so that no Eigen or std function is instantiated inside the
// target region.
//
// Layouts: the CSR rows offset[i] .. offset[i + 1] of node i hold its neighbours;
// weighted_rest_edge has 3 doubles per CSR entry (w_ij (p_i − p_j)); positions are
// three columns x0, x1, x2; rotations are 3x3 column-major, 9 doubles per node.

namespace skelarap::detail {

struct EdgeGraph {
  const int* offset;
  const int* neighbour;
  const double* weight;
  const double* weighted_rest_edge;  // 3 per entry
};

/// For nodes first .. first + count − 1: S_b = Σ_j (w e_ij) u_ijᵀ, u = x_i − x_j
/// (column-major, 9 doubles per node from `S`) and stretch_b = Σ_j w |u_ij|².
void edge_covariances(const EdgeGraph& g, const double* x0, const double* x1, const double* x2, int first, int count,
                      double* S, double* stretch);

}  // namespace skelarap::detail
