#pragma once
// The run-time choice of the kernels compiled with `#pragma GCC target("avx2,fma")`
// (fused solve, edge covariances, volume terms, batched rotations): the library is
// built for the baseline ISA, so one binary runs on any x86-64.

// Where those kernels are built: x86-64 with GCC's vector extensions and target pragmas.
#if defined(__x86_64__) && defined(__GNUC__)
#define SKELARAP_X86_KERNELS 1
#include <immintrin.h>
#endif

namespace skelarap::detail {

/// Whether this CPU runs AVX2 + FMA code; false where those kernels are not built
/// (other architectures or compilers).
inline bool cpu_has_avx2_fma() {
#ifdef SKELARAP_X86_KERNELS
  static const bool yes = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return yes;
#else
  return false;
#endif
}

}  // namespace skelarap::detail
