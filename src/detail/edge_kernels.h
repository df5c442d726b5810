#pragma once
// The two passes over the edge graph of an ARAP iteration, as raw loops over the CSR
// adjacency: the local step's edge covariances and the rotated right-hand side.
//
// Why here and not inline in the deformer: they are compiled for AVX2+FMA (a
// SKELARAP_TARGET_BEGIN region, detail/cpu_features.h; chosen at run time like the
// rotation and solve kernels; the library itself is built for the baseline ISA). The
// covariance loop is plain C++, also compiled for the baseline, where FMA alone takes
// 6–15% off the local step; the right-hand side uses 4-lane intrinsics (each rotation
// column one vector), 7–21% faster than Eigen's 3x3 products, which the deformer keeps
// for CPUs without AVX2. SKELARAP_EDGE_KERNEL=scalar selects the baseline versions (for
// comparisons). Raw pointers only, so that no Eigen or std function is instantiated
// inside the target region.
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

/// For nodes lo .. hi − 1: b_i = ½ (R_i c_i + Σ_j R_j (w e_ij)), c_i = Σ_j w e_ij
/// (`weighted_rest_sum`, 3 per node), into the columns b0, b1, b2, with AVX2+FMA.
/// Returns false (and does nothing) where that kernel is not available.
bool rotated_rhs(const EdgeGraph& g, const double* weighted_rest_sum, const double* R, int lo, int hi, double* b0,
                 double* b1, double* b2);

}  // namespace skelarap::detail
