#include "detail/edge_kernels.h"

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

bool use_avx2() {
#ifdef SKELARAP_EDGE_AVX2
  static const bool yes = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return yes;
#else
  return false;
#endif
}
}  // namespace

void edge_covariances(const EdgeGraph& g, const double* x0, const double* x1, const double* x2, int first, int count,
                      double* S, double* stretch) {
#ifdef SKELARAP_EDGE_AVX2
  if (use_avx2()) return avx2::edge_covariances_loop(g, x0, x1, x2, first, count, S, stretch);
#endif
  base::edge_covariances_loop(g, x0, x1, x2, first, count, S, stretch);
}

}  // namespace skelarap::detail
