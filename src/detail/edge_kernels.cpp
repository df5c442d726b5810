#include "detail/edge_kernels.h"

#include "detail/cpu_features.h"

namespace skelarap::detail {

namespace {
namespace base {
#include "detail/edge_kernels.inc"
}  // namespace base

#if defined(__x86_64__) && defined(__GNUC__)
#define SKELARAP_EDGE_AVX2 1
#pragma GCC push_options
#pragma GCC target("avx2,fma")
namespace avx2 {
#include "detail/edge_kernels.inc"
}  // namespace avx2
#pragma GCC pop_options
#endif

}  // namespace

void edge_covariances(const EdgeGraph& g, const double* x0, const double* x1, const double* x2, int first, int count,
                      double* S, double* stretch) {
#ifdef SKELARAP_EDGE_AVX2
  if (cpu_has_avx2_fma()) return avx2::edge_covariances_loop(g, x0, x1, x2, first, count, S, stretch);
#endif
  base::edge_covariances_loop(g, x0, x1, x2, first, count, S, stretch);
}

}  // namespace skelarap::detail
