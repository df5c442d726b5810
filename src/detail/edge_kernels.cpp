#include "detail/edge_kernels.h"

#include "detail/cpu_features.h"

#include <cstdlib>
#include <cstring>

namespace skelarap::detail {

namespace {
#define SKELARAP_KERNELS_INC "detail/edge_kernels.inc"
#include "detail/per_isa.inc"

#ifdef SKELARAP_X86_KERNELS
SKELARAP_TARGET_BEGIN("avx2,fma")
namespace avx2 {  // the right-hand side's loop, with intrinsics (AVX2 only)

// M v for a column-major 3x3 M, as a 4-lane vector (lane 3 is garbage): the first two
// columns by unaligned loads of 4, the third masked to 3 (its 4th double is the next
// rotation's, or past the end of the array).
static inline __m256d times(const double* M, const double* v) {
  const __m256i first3 = _mm256_setr_epi64x(-1, -1, -1, 0);
  __m256d t = _mm256_mul_pd(_mm256_loadu_pd(M), _mm256_broadcast_sd(v));
  t = _mm256_fmadd_pd(_mm256_loadu_pd(M + 3), _mm256_broadcast_sd(v + 1), t);
  return _mm256_fmadd_pd(_mm256_maskload_pd(M + 6, first3), _mm256_broadcast_sd(v + 2), t);
}

static void rotated_rhs_loop(const EdgeGraph& g, const double* weighted_rest_sum, const double* R, int lo, int hi,
                             double* b0, double* b1, double* b2) {
  for (int i = lo; i < hi; ++i) {
    __m256d other = _mm256_setzero_pd();
    for (int k = g.offset[i]; k < g.offset[i + 1]; ++k)
      other = _mm256_add_pd(other, times(R + 9 * static_cast<long>(g.neighbour[k]), g.weighted_rest_edge + 3 * static_cast<long>(k)));
    const __m256d own = times(R + 9 * static_cast<long>(i), weighted_rest_sum + 3 * static_cast<long>(i));
    alignas(32) double out[4];
    _mm256_store_pd(out, _mm256_mul_pd(_mm256_set1_pd(0.5), _mm256_add_pd(own, other)));
    b0[i] = out[0], b1[i] = out[1], b2[i] = out[2];
  }
}
}  // namespace avx2
SKELARAP_TARGET_END
#endif

#ifdef SKELARAP_X86_KERNELS
// The AVX2+FMA kernels, unless SKELARAP_EDGE_KERNEL=scalar asks for the baseline ones
// (the plain loop for the covariances, Eigen's products for the right-hand side).
bool use_avx2() {
  static const bool yes = [] {
    const char* env = std::getenv("SKELARAP_EDGE_KERNEL");
    return cpu_has_avx2_fma() && !(env && std::strcmp(env, "scalar") == 0);
  }();
  return yes;
}
#endif
}  // namespace

void edge_covariances(const EdgeGraph& g, const double* x0, const double* x1, const double* x2, int first, int count,
                      double* S, double* stretch) {
#ifdef SKELARAP_X86_KERNELS
  if (use_avx2()) return avx2::edge_covariances_loop(g, x0, x1, x2, first, count, S, stretch);
#endif
  base::edge_covariances_loop(g, x0, x1, x2, first, count, S, stretch);
}

bool rotated_rhs(const EdgeGraph& g, const double* weighted_rest_sum, const double* R, int lo, int hi, double* b0,
                 double* b1, double* b2) {
#ifdef SKELARAP_X86_KERNELS
  if (use_avx2()) return avx2::rotated_rhs_loop(g, weighted_rest_sum, R, lo, hi, b0, b1, b2), true;
#endif
  (void)g, (void)weighted_rest_sum, (void)R, (void)lo, (void)hi, (void)b0, (void)b1, (void)b2;
  return false;
}

}  // namespace skelarap::detail
