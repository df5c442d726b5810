#include "detail/anderson_kernels.h"

#include "detail/cpu_features.h"

// The 4-lane helpers of the baseline build are static inline functions of this file:
// GCC's warning that their vector returns have another ABI without AVX is moot (it is
// given at the end of the file, so it is turned off for all of it). Their vector
// arguments go by reference: for those GCC gives a note that the pragma does not silence.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wpsabi"
#endif

namespace skelarap::detail {

namespace {
#define SKELARAP_KERNELS_INC "detail/anderson_kernels.inc"
#include "detail/per_isa.inc"
}  // namespace

void anderson_record(const double* x, const double* x_before, double* f_last, double* g_last, double* new_df,
                     double* new_dg, long len, bool baseline) {
#ifdef SKELARAP_X86_KERNELS
  if (!baseline && cpu_has_avx2_fma()) return avx2::record_loop(x, x_before, f_last, g_last, new_df, new_dg, len);
#endif
  (void)baseline;
  base::record_loop(x, x_before, f_last, g_last, new_df, new_dg, len);
}

void anderson_dots(const double* const* dF, int cols, const double* new_df, const double* f, long len,
                   double* new_dots, double* f_dots, bool baseline) {
#ifdef SKELARAP_X86_KERNELS
  if (!baseline && cpu_has_avx2_fma()) return avx2::dots_loop(dF, cols, new_df, f, len, new_dots, f_dots);
#endif
  (void)baseline;
  base::dots_loop(dF, cols, new_df, f, len, new_dots, f_dots);
}

void anderson_combine(double* x, const double* const* dG, const double* gamma, int cols, long len,
                      bool baseline) {
#ifdef SKELARAP_X86_KERNELS
  if (!baseline && cpu_has_avx2_fma()) return avx2::combine_loop(x, dG, gamma, cols, len);
#endif
  (void)baseline;
  base::combine_loop(x, dG, gamma, cols, len);
}

}  // namespace skelarap::detail
