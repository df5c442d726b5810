// The loops of a run-time dispatched kernel file, compiled twice: include this with
// SKELARAP_KERNELS_INC naming the loops' file ("detail/....inc"), inside the kernel
// file's anonymous namespace. The loops land in namespace base (the baseline ISA) and,
// where SKELARAP_X86_KERNELS, in namespace avx2 (compiled for AVX2+FMA); the caller
// picks one at run time (detail/cpu_features.h).
namespace base {
#include SKELARAP_KERNELS_INC
}  // namespace base

#ifdef SKELARAP_X86_KERNELS
SKELARAP_TARGET_BEGIN("avx2,fma")
namespace avx2 {
#include SKELARAP_KERNELS_INC
}  // namespace avx2
SKELARAP_TARGET_END
#endif
#undef SKELARAP_KERNELS_INC
