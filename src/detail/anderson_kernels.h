#pragma once
// The two passes of an Anderson step over one coordinate column of one block of rows
// (Deformer::Impl::Anderson): recording the new residual and its differences, the dot
// products of the history, and the combination x = g − ΔG γ.
//
// Why here: compiled for AVX2+FMA as well as the baseline (SKELARAP_TARGET_BEGIN,
// detail/cpu_features.h), chosen at run time like the edge kernels. The library is
// built for the baseline, where Eigen's dot products and updates run two lanes wide
// without FMA: the step took 27 µs at 4,034 nodes, a tenth of an ARAP iteration.
// Raw pointers, each already offset to the block's first row. `baseline` runs the
// baseline build on any CPU (for the tests).

namespace skelarap::detail {

/// For i < len: g = x[i], f = g − x_before[i]; with new_df (and new_dg) given,
/// new_df[i] = f − f_last[i], new_dg[i] = g − g_last[i]; then f_last[i] = f, g_last[i] = g.
void anderson_record(const double* x, const double* x_before, double* f_last, double* g_last, double* new_df,
                     double* new_dg, long len, bool baseline = false);

/// For k < cols: f_dots[k] += Σ_i dF[k][i] f[i], and with new_df given,
/// new_dots[k] += Σ_i dF[k][i] new_df[i].
void anderson_dots(const double* const* dF, int cols, const double* new_df, const double* f, long len,
                   double* new_dots, double* f_dots, bool baseline = false);

/// x[i] −= Σ_k gamma[k] dG[k][i] for i < len.
void anderson_combine(double* x, const double* const* dG, const double* gamma, int cols, long len,
                      bool baseline = false);

}  // namespace skelarap::detail
