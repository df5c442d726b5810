// Closest rotation to a 3x3 covariance: Horn's quaternion method with a JacobiSVD
// fallback. See rotation.h.
//
// The math (Horn 1987, "Closed-form solution of absolute orientation using unit
// quaternions", JOSA A 4(4):629-642). For a unit quaternion q,
//   tr(R(q) S) = Σ e'ᵀ R(q) e = qᵀ N q
// with N the symmetric, traceless 4x4 matrix built below from the entries of S
// (Horn's M is our S: rows index the rest edge, columns the deformed edge). So the
// optimal rotation is the eigenvector of N of its largest eigenvalue λ₁, and
// tr(R S) = λ₁. With the singular values σ₁ ≥ σ₂ ≥ σ₃ of S and s = sign det S,
//   eig(N) = { σ₁+σ₂+sσ₃,  σ₁−σ₂−sσ₃,  −σ₁+σ₂−sσ₃,  −σ₁−σ₂+sσ₃ },
// so λ₁ = σ₁+σ₂+sσ₃ is the SVD method's optimum, reflection case included, and the
// gap to the next eigenvalue is 2(σ₂+sσ₃): zero exactly when the optimal rotation is
// not unique (rank ≤ 1, or det S < 0 with σ₂ = σ₃).
//
// The characteristic polynomial is p(λ) = det(λI − N) = λ⁴ + c₂λ² + c₁λ + c₀ with
//   c₂ = −2‖S‖²_F,  c₁ = −8 det S,  c₀ = det N = 2‖SᵀS‖²_F − ‖S‖⁴_F
// (c₀ from the eigenvalues above).
//
// A start above λ₁: Σλᵢ = 0 and Σλᵢ² = 4‖S‖²_F give λ₁ ≤ √3 ‖S‖_F. Sharper, with
// σ₃' = sσ₃, λ₁ = σ₁+σ₂+σ₃' satisfies λ₁² = ‖S‖²_F + 2t, t = σ₁σ₂ + (σ₁+σ₂)σ₃', and
// t² = e₂ + 2 det(S) λ₁ with e₂ = Σᵢ<ⱼ σᵢ²σⱼ² = (‖S‖⁴_F − ‖SᵀS‖²_F)/2, so
//   λ₁ ≤ √(‖S‖²_F + 2 √(e₂ + 2 max(det S, 0) √3 ‖S‖_F)),
// exact when det S = 0 (a flat one-ring) and close for nearly flat ones.
//
// From there, Halley's iteration (cubically convergent: Newton's method on p/√p')
// decreases monotonically to λ₁ and never overshoots it: with dᵢ = λ − λᵢ > 0 and
// uᵢ = 1/dᵢ, A = Σuᵢ = p'/p and B = Σuᵢ² = A² − p''/p, its step is 2A/(A² + B) ≤ d₁
// because A² + B − 2A u₁ = (A − u₁)² + Σᵢ>₁ uᵢ² ≥ 0. (It takes 1-2 steps on typical
// one-rings; Newton's method, also monotone from above, about twice as many for the
// same cost per step: one division.)
//
// The eigenvector: adj(N − λI) = Σₖ Πⱼ≠ₖ(λⱼ − λ) vₖvₖᵀ, which for λ ≈ λ₁ is, up to a
// factor, v₁v₁ᵀ plus terms of relative size |λ − λ₁| / gap. Its column of largest
// diagonal entry is one step of inverse iteration; multiplying it once more by the
// adjugate is a second step and squares the relative error left by λ.

#include "detail/rotation.h"

#include "detail/cpu_features.h"

#include <Eigen/LU>  // determinant
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>

namespace skelarap::detail {

namespace {

// With S scaled to ‖S‖_F = 1, the slope p'(λ₁) = Πⱼ>₁(λ₁ − λⱼ) measures how well
// separated λ₁ is. Rounding in the coefficients moves λ₁ by ~ ε / p'(λ₁), and the
// eigenvector by ~ (that / gap)² after two inverse iterations; below this slope (a
// relative gap 2(σ₂ + sσ₃)/‖S‖ below 1e-5 to 1e-4) the answer is nearly not unique
// and the SVD fallback takes over. Such covariances (nearly rank 1, or det < 0 with σ₂ ≈ σ₃)
// are rare in a mesh's one-rings.
constexpr double kMinSlope = 1e-4;
// Halley's iteration stops once a step is below kStepTolerance · p'(λ). Near λ₁ it
// converges cubically, e ← ~e³/gap², and p'(λ₁) ≤ 12 gap (with ‖S‖_F = 1), so the
// error left is below (12 · 1e-4)³ gap ≈ 2e-9 gap: the two inverse iterations turn
// that into ~1e-17 in the eigenvector. A step this small also means the iteration is
// past its slow start, where steps are not small against the gap.
constexpr double kStepTolerance = 1e-4;
constexpr int kMaxIterations = 40;

Eigen::Matrix3d horn(const Eigen::Matrix3d& S_in, RotationStats* stats) {
  if (stats) ++stats->calls;
  // Scale to ‖S‖_F = 1: the answer is scale invariant, and all tolerances become
  // absolute. When squaring could overflow or underflow (or S is zero or not finite),
  // first scale by the largest entry.
  double scale = 1, norm2 = S_in.squaredNorm();
  if (!(norm2 >= 1e-280 && norm2 <= 1e280)) {
    const double m = S_in.cwiseAbs().maxCoeff();
    // NaN/Inf: no rotation fits; NaN out (the SVD's answer here depended on how the
    // compiler had inlined it), so that the caller's finiteness check catches it.
    if (!std::isfinite(m)) return Eigen::Matrix3d::Constant(std::numeric_limits<double>::quiet_NaN());
    if (m <= std::numeric_limits<double>::min()) return Eigen::Matrix3d::Identity();  // S = 0: no preference
    scale = 1 / m;
    norm2 = (scale * S_in).squaredNorm();
  }
  const Eigen::Matrix3d S = (scale / std::sqrt(norm2)) * S_in;

  // Characteristic polynomial of N and the upper bound of λ₁ (see the top of the file).
  const double f2 = S.squaredNorm();                   // Σσᵢ², 1 up to rounding
  const double g4 = (S.transpose() * S).squaredNorm();  // Σσᵢ⁴
  const double det = S.determinant();
  const double c2 = -2 * f2, c1 = -8 * det, c0 = 2 * g4 - f2 * f2;
  const double e2 = 0.5 * (f2 * f2 - g4);
  const double sqrt3 = 1.7320508075688772;  // λ₁ ≤ √3 ‖S‖_F = √3
  double lambda = std::sqrt(f2 + 2 * std::sqrt(std::max(0.0, e2 + 2 * sqrt3 * std::max(det, 0.0))));

  // Halley's iteration, monotonically down to λ₁ (a start a rounding error below λ₁
  // stops at once: p < 0 there).
  int iterations = 0;
  bool converged = false;
  while (iterations < kMaxIterations) {
    ++iterations;
    const double l2 = lambda * lambda;
    const double p = (l2 + c2) * l2 + c1 * lambda + c0;
    const double slope = (4 * l2 + 2 * c2) * lambda + c1;
    const double curvature = 12 * l2 + 2 * c2;
    const double denominator = slope * slope - 0.5 * p * curvature;
    // p' only decreases on the way down to λ₁ (p'' > 0 there), so a slope already
    // below the limit means a degenerate S: give up early.
    if (!(slope >= kMinSlope && denominator > 0)) break;
    const double step = p * slope / denominator;
    if (!(step > 0)) {  // at the root up to rounding
      converged = true;
      break;
    }
    lambda -= step;
    if (step <= kStepTolerance * slope) {  // cubic convergence: what is left is negligible
      converged = true;
      break;
    }
  }
  if (stats) stats->root_iterations += iterations;
  if (!converged) {
    if (stats) ++stats->fallbacks;
    return closest_rotation_svd(S_in);
  }

  // A = N − λ₁I, Horn's N from S (x, y, z index rest and deformed axes).
  const double xx = S(0, 0), xy = S(0, 1), xz = S(0, 2);
  const double yx = S(1, 0), yy = S(1, 1), yz = S(1, 2);
  const double zx = S(2, 0), zy = S(2, 1), zz = S(2, 2);
  const double a00 = xx + yy + zz - lambda, a01 = yz - zy, a02 = zx - xz, a03 = xy - yx;
  const double a11 = xx - yy - zz - lambda, a12 = xy + yx, a13 = zx + xz;
  const double a22 = -xx + yy - zz - lambda, a23 = yz + zy;
  const double a33 = -xx - yy + zz - lambda;

  // adj(A) (symmetric) by Laplace expansion along the 2x2 minors of rows 0-1 (s*) and
  // rows 2-3 (k*).
  const double s0 = a00 * a11 - a01 * a01, s1 = a00 * a12 - a01 * a02, s2 = a00 * a13 - a01 * a03;
  const double s3 = a01 * a12 - a11 * a02, s4 = a01 * a13 - a11 * a03, s5 = a02 * a13 - a12 * a03;
  const double k1 = a02 * a23 - a03 * a22, k2 = a02 * a33 - a03 * a23;
  const double k3 = a12 * a23 - a13 * a22, k4 = a12 * a33 - a13 * a23, k5 = a22 * a33 - a23 * a23;
  Eigen::Matrix4d adj;
  adj(0, 0) = a11 * k5 - a12 * k4 + a13 * k3;
  adj(1, 1) = a00 * k5 - a02 * k2 + a03 * k1;
  adj(2, 2) = a03 * s4 - a13 * s2 + a33 * s0;
  adj(3, 3) = a02 * s3 - a12 * s1 + a22 * s0;
  adj(0, 1) = adj(1, 0) = -a01 * k5 + a02 * k4 - a03 * k3;
  adj(0, 2) = adj(2, 0) = a13 * s5 - a23 * s4 + a33 * s3;
  adj(0, 3) = adj(3, 0) = -a12 * s5 + a22 * s4 - a23 * s3;
  adj(1, 2) = adj(2, 1) = -a03 * s5 + a23 * s2 - a33 * s1;
  adj(1, 3) = adj(3, 1) = a02 * s5 - a22 * s2 + a23 * s1;
  adj(2, 3) = adj(3, 2) = -a02 * s4 + a12 * s2 - a23 * s0;

  // Two steps of inverse iteration: the column of largest |diagonal| (≥ p'(λ₁)/4 in
  // exact arithmetic, since Σₖ v₁ₖ² = 1), then once more through the adjugate.
  Eigen::Index k;
  adj.diagonal().cwiseAbs().maxCoeff(&k);
  const Eigen::Vector4d q = adj * adj.col(k);

  // Rotation of the unnormalized quaternion q = (w, v), v = (x, y, z), q and −q alike:
  // R = I + (2/|q|²) (w [v]ₓ + [v]ₓ²), which maps r to q r q* / |q|².
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  const double s = 2 / q.squaredNorm();
  Eigen::Matrix3d R;
  R << 1 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y),  //
      s * (x * y + w * z), 1 - s * (x * x + z * z), s * (y * z - w * x),   //
      s * (x * z - w * y), s * (y * z + w * x), 1 - s * (x * x + y * y);
  return R;
}

}  // namespace

Eigen::Matrix3d closest_rotation(const Eigen::Matrix3d& S) { return horn(S, nullptr); }

Eigen::Matrix3d closest_rotation(const Eigen::Matrix3d& S, RotationStats& stats) { return horn(S, &stats); }

Eigen::Matrix3d closest_rotation_svd(const Eigen::Matrix3d& S) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(S, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d U = svd.matrixU();
  const Eigen::Matrix3d& V = svd.matrixV();
  Eigen::Matrix3d R = V * U.transpose();
  if (R.determinant() < 0) {
    U.col(2) = -U.col(2);  // singular values are sorted: column 2 is the smallest
    R = V * U.transpose();
  }
  return R;
}

// ---- Batched: the same method in SIMD lanes -------------------------------------
//
// Why hand-written: at 70k vertices the local step is ~70k closest rotations per
// iteration, and the scalar horn() (~100 ns) is latency bound: a chain of dependent
// multiplies, divisions and square roots with little instruction-level parallelism.
// Running 4 or 8 covariances side by side in vector registers fills that latency.
// The kernel is compiled for AVX2+FMA and for AVX-512F in SKELARAP_TARGET_BEGIN regions
// (detail/cpu_features.h; the rest of the library stays at the baseline ISA) and chosen
// at run time with __builtin_cpu_supports, so one binary runs on any x86-64.

#ifdef SKELARAP_X86_KERNELS
SKELARAP_TARGET_BEGIN("avx2,fma")
namespace avx2 {
#define LANES 4
typedef double vd __attribute__((vector_size(32)));
typedef long long vm __attribute__((vector_size(32)));
static inline vd vsqrt(vd v) { return (vd)_mm256_sqrt_pd((__m256d)v); }
#include "detail/rotation_batch.inc"
#undef LANES
}  // namespace avx2
SKELARAP_TARGET_END

SKELARAP_TARGET_BEGIN("avx512f")
namespace avx512 {
#define LANES 8
typedef double vd __attribute__((vector_size(64)));
typedef long long vm __attribute__((vector_size(64)));
// (maskz: the unmasked _mm512_sqrt_pd trips GCC 12's -Wuninitialized in its header.)
static inline vd vsqrt(vd v) { return (vd)_mm512_maskz_sqrt_pd((__mmask8)0xFF, (__m512d)v); }
#include "detail/rotation_batch.inc"
#undef LANES
}  // namespace avx512
SKELARAP_TARGET_END
#endif

const char* to_string(RotationKernel k) {
  switch (k) {
    case RotationKernel::Scalar: return "scalar";
    case RotationKernel::Avx2: return "avx2";
    case RotationKernel::Avx512: return "avx512";
  }
  return "?";
}

bool rotation_kernel_supported(RotationKernel k) {
  switch (k) {
    case RotationKernel::Scalar: return true;
#ifdef SKELARAP_X86_KERNELS
    case RotationKernel::Avx2: return cpu_has_avx2_fma();
    case RotationKernel::Avx512: return __builtin_cpu_supports("avx512f");
#endif
    default: return false;
  }
}

RotationKernel rotation_kernel() {
  static const RotationKernel chosen = [] {
    const char* env = std::getenv("SKELARAP_ROTATION_KERNEL");
    const bool any = !env || !*env;
    for (RotationKernel k : {RotationKernel::Avx512, RotationKernel::Avx2})
      if ((any || std::strcmp(env, to_string(k)) == 0) && rotation_kernel_supported(k)) return k;
    return RotationKernel::Scalar;
  }();
  return chosen;
}

void closest_rotations(const Eigen::Matrix3d* S, Eigen::Matrix3d* R, int count) { closest_rotations(S, R, count, rotation_kernel()); }

void closest_rotations(const Eigen::Matrix3d* S, Eigen::Matrix3d* R, int count, RotationKernel kernel) {
  int lanes = 1;
  unsigned (*lanes_fn)(const double* const*, double* const*) = nullptr;
#ifdef SKELARAP_X86_KERNELS
  if (kernel == RotationKernel::Avx512) lanes = 8, lanes_fn = avx512::rotation_lanes;
  if (kernel == RotationKernel::Avx2) lanes = 4, lanes_fn = avx2::rotation_lanes;
#endif
  if (!lanes_fn) {
    for (int i = 0; i < count; ++i) R[i] = closest_rotation(S[i]);
    return;
  }
  double dummy[9];
  // When R overlaps S the batch's covariances are copied first: the kernel overwrites
  // them, and the lanes it hands back to the scalar path still need them. (The local
  // step's R and S are apart, and skips the copy.)
  const auto address = [](const Eigen::Matrix3d* p) { return reinterpret_cast<std::uintptr_t>(p); };
  const bool overlap = address(R) < address(S + count) && address(S) < address(R + count);
  Eigen::Matrix3d batch[8];
  const Eigen::Matrix3d* source[8];
  const double* in[8];
  double* out[8];
  for (int i = 0; i < count; i += lanes) {
    // A short last batch repeats its first covariance in the spare lanes, into `dummy`.
    for (int l = 0; l < lanes; ++l) {
      const bool real = i + l < count;
      source[l] = &S[real ? i + l : i];
      if (overlap) batch[l] = *source[l], source[l] = &batch[l];
      in[l] = source[l]->data();
      out[l] = real ? R[i + l].data() : dummy;
    }
    unsigned scalar = lanes_fn(in, out);
    for (int l = 0; scalar; ++l, scalar >>= 1)
      if ((scalar & 1) && i + l < count) R[i + l] = closest_rotation(*source[l]);
  }
}

}  // namespace skelarap::detail
