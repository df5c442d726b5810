#include "detail/volume_terms.h"

#include "detail/cpu_features.h"

#include <utility>

// The kernel's helpers pass 4-double vectors by value; they are internal (inlined), so
// GCC's note that the baseline build passes them differently from an AVX one is moot.
#pragma GCC diagnostic ignored "-Wpsabi"

// SHUFFLE4(a, b, i, j, k, l): the 4-lane vector of lanes i, j, k, l of a and b (0–3 a's,
// 4–7 b's), constant indices. GCC's builtin takes them as a mask vector (v4di); clang
// has no __builtin_shuffle, only __builtin_shufflevector with the indices as arguments.
#if defined(__clang__)
#define SHUFFLE4(a, b, i, j, k, l) __builtin_shufflevector(a, b, i, j, k, l)
#else
#define SHUFFLE4(a, b, i, j, k, l) __builtin_shuffle(a, b, (v4di){i, j, k, l})
#endif

namespace skelarap::detail {

namespace {
namespace base {
typedef double v4d __attribute__((vector_size(32), may_alias));
typedef long long v4di __attribute__((vector_size(32)));
typedef float v4f __attribute__((vector_size(16), may_alias));
#include "detail/volume_terms_kernel.inc"
}  // namespace base

#ifdef SKELARAP_X86_KERNELS
SKELARAP_TARGET_BEGIN("avx2,fma")
namespace avx2 {
typedef double v4d __attribute__((vector_size(32), may_alias));
typedef long long v4di __attribute__((vector_size(32)));
typedef float v4f __attribute__((vector_size(16), may_alias));
#include "detail/volume_terms_kernel.inc"
}  // namespace avx2
SKELARAP_TARGET_END
#endif
}  // namespace
#undef SHUFFLE4

namespace {
void pack_columns(const double* x0, const double* x1, const double* x2, int lo, int hi, const double* origin, double scale,
                  Row4* rows) {
#ifdef SKELARAP_X86_KERNELS
  if (cpu_has_avx2_fma()) return avx2::pack(x0, x1, x2, lo, hi, origin, scale, rows);
#endif
  base::pack(x0, x1, x2, lo, hi, origin, scale, rows);
}
}  // namespace

void pack_rows(const Eigen::MatrixX3d& X, int lo, int hi, bool rotated, Row4* rows) {
  const double *x0 = X.col(0).data(), *x1 = X.col(1).data(), *x2 = X.col(2).data();
  if (rotated) std::swap(x0, x2), std::swap(x1, x2);  // (z, x, y)
  const double zero[3] = {0, 0, 0};
  pack_columns(x0, x1, x2, lo, hi, zero, 1, rows);
}

void pack_rows(const Eigen::MatrixX3d& X, int lo, int hi, const VolumeFrame& frame, Row4* rows) {
  pack_columns(X.col(0).data(), X.col(1).data(), X.col(2).data(), lo, hi, frame.origin.data(), frame.scale, rows);
}

std::array<double, 2> face_volume_terms(const int* f0, const int* f1, const int* f2, int lo, int hi, const Row4* x,
                                        const Row4* d) {
#ifdef SKELARAP_X86_KERNELS
  if (cpu_has_avx2_fma()) return avx2::face_terms(f0, f1, f2, lo, hi, x, d);
#endif
  return base::face_terms(f0, f1, f2, lo, hi, x, d);
}

double row_dot_sum(const Row4* x, const Row4* g, int lo, int hi) {
#ifdef SKELARAP_X86_KERNELS
  if (cpu_has_avx2_fma()) return avx2::dot_rows(x, g, lo, hi);
#endif
  return base::dot_rows(x, g, lo, hi);
}

void face_volume_terms_multi(const int* f0, const int* f1, const int* f2, int lo, int hi, const Row4* x,
                             const Row4* const* d, int count, double* sums) {
#ifdef SKELARAP_X86_KERNELS
  if (cpu_has_avx2_fma()) return avx2::face_terms_multi(f0, f1, f2, lo, hi, x, d, count, sums);
#endif
  base::face_terms_multi(f0, f1, f2, lo, hi, x, d, count, sums);
}

void gathered_row_dots(const Row4* x, const int* index, const Row4* q, int stride, int count, int lo, int hi,
                       double* sums) {
#ifdef SKELARAP_X86_KERNELS
  if (cpu_has_avx2_fma()) return avx2::gathered_dots(x, index, q, stride, count, lo, hi, sums);
#endif
  base::gathered_dots(x, index, q, stride, count, lo, hi, sums);
}

void pair_cross_sums(const int* corner_begin, const int* corner_rows, int lo, int hi, const Row4* const* d,
                     const int* pk, const int* pl, int count, Row4* out, int stride) {
#ifdef SKELARAP_X86_KERNELS
  if (cpu_has_avx2_fma()) return avx2::pair_crosses(corner_begin, corner_rows, lo, hi, d, pk, pl, count, out, stride);
#endif
  base::pair_crosses(corner_begin, corner_rows, lo, hi, d, pk, pl, count, out, stride);
}

void region_gradient_dots(const int* corner_begin, const int* corner_rows, const int* support, int lo, int hi,
                          const Row4* y, const Row4f* d, int stride, int count, double* sums) {
#ifdef SKELARAP_X86_KERNELS
  if (cpu_has_avx2_fma()) return avx2::gradient_dots(corner_begin, corner_rows, support, lo, hi, y, d, stride, count, sums);
#endif
  base::gradient_dots(corner_begin, corner_rows, support, lo, hi, y, d, stride, count, sums);
}

void combine_rows(const Row4* x, const Row4f* d, const double* mu, int count, int lo, int hi, Row4* out) {
#ifdef SKELARAP_X86_KERNELS
  if (cpu_has_avx2_fma()) return avx2::combine(x, d, mu, count, lo, hi, out);
#endif
  base::combine(x, d, mu, count, lo, hi, out);
}

}  // namespace skelarap::detail
