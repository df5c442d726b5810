#pragma once
// The run-time choice of the kernels compiled for AVX2+FMA (SKELARAP_TARGET_BEGIN below)
// (fused solve, edge covariances, volume terms, batched rotations): the library is
// built for the baseline ISA, so one binary runs on any x86-64.

// Where those kernels are built: x86-64 with GCC's vector extensions (GCC or clang).
#if defined(__x86_64__) && defined(__GNUC__)
#define SKELARAP_X86_KERNELS 1
#include <immintrin.h>

// SKELARAP_TARGET_BEGIN("avx2,fma") ... SKELARAP_TARGET_END: the functions defined in
// between are compiled for those instruction sets. GCC: `#pragma GCC target` between
// push_options and pop_options. Clang ignores that pragma (and then refuses the
// intrinsics, which need the target feature, or silently builds the vector code for the
// baseline), so it gets the same target as an attribute on every function of the region.
#define SKELARAP_PRAGMA(x) _Pragma(#x)
#if defined(__clang__)
#define SKELARAP_TARGET_BEGIN(features) \
  SKELARAP_PRAGMA(clang attribute push(__attribute__((target(features))), apply_to = function))
#define SKELARAP_TARGET_END SKELARAP_PRAGMA(clang attribute pop)
#else
#define SKELARAP_TARGET_BEGIN(features) SKELARAP_PRAGMA(GCC push_options) SKELARAP_PRAGMA(GCC target(features))
#define SKELARAP_TARGET_END SKELARAP_PRAGMA(GCC pop_options)
#endif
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
