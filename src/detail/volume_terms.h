#pragma once
// The two per-face sums of the volume constraint's cubic (deformer_volume.cpp, hold_volume):
// for triangles (a, b, c) of positions X with directions (α, β, γ) from D,
//   6·vol(X)      = Σ a·(b × c)
//   6·∇vol(X)·D   = Σ α·(b × c) + β·(c × a) + γ·(a × b).
// Hand-vectorized (why: the scalar loop was bound by its 27 multiplies per face and
// took a sixth of a volume-constrained iteration at 434 vertices): positions and
// directions are packed as 4-double rows, each cross product is two multiplies and a
// lane rotation, AVX2+FMA when the CPU has it (chosen at run time).

#include <skelarap/mesh.h>

#include <Eigen/Core>

#include <array>

namespace skelarap::detail {

/// One packed row: 3 coordinates and a zero pad lane (one 32-byte vector).
struct alignas(32) Row4 {
  double v[4];
};

/// rows[i] = (X(i,0), X(i,1), X(i,2), 0) for i in [lo, hi); `rotated` stores
/// (X(i,2), X(i,0), X(i,1), 0) instead, the layout face_volume_terms wants for D.
void pack_rows(const Eigen::MatrixX3d& X, int lo, int hi, bool rotated, Row4* rows);
/// Positions in a volume frame: rows[i] = ((X(i,0), X(i,1), X(i,2)) − origin) · scale, 0
/// (not rotated). The volume sums of the constraint take positions so (mesh.h, VolumeFrame).
void pack_rows(const Eigen::MatrixX3d& X, int lo, int hi, const VolumeFrame& frame, Row4* rows);

/// {Σ a·(b × c), Σ α·(b × c) + β·(c × a) + γ·(a × b)} over faces [lo, hi) (corners
/// f0[f], f1[f], f2[f]), with x packed by pack_rows(X, …, false) and d by
/// pack_rows(D, …, true).
std::array<double, 2> face_volume_terms(const int* f0, const int* f1, const int* f2, int lo, int hi,
                                        const Row4* x, const Row4* d);

/// Σ over rows [lo, hi) of x[i]·g[i] (both packed by pack_rows(…, false)).
double row_dot_sum(const Row4* x, const Row4* g, int lo, int hi);

/// Directions per call of face_volume_terms_multi, dot products per gathered_row_dots.
constexpr int kMaxFaceDirections = 8;
constexpr int kMaxGatheredDots = 36;

/// face_volume_terms for `count` ≤ kMaxFaceDirections directions d[0 .. count) at once
/// (each face's cross products once): sums[0] = Σ a·(b × c), sums[1 + q] = the slope
/// along d[q].
void face_volume_terms_multi(const int* f0, const int* f1, const int* f2, int lo, int hi, const Row4* x,
                             const Row4* const* d, int count, double* sums);

/// sums[p] = Σ over s in [lo, hi) of x[index[s]]·q[s·stride + p], p < count ≤
/// kMaxGatheredDots: several dot products of gathered rows with one pass over q.
void gathered_row_dots(const Row4* x, const int* index, const Row4* q, int stride, int count, int lo, int hi,
                       double* sums);

/// The polarized volume gradients of pairs of packed fields (detail/region_cubics.h):
/// out[s·stride + p] = Σ (u_a × v_b + v_a × u_b) / 12 over the corners (a, b) of row s,
/// corner_rows[2c], corner_rows[2c + 1] for c in [corner_begin[s], corner_begin[s + 1]),
/// with u = d[pk[p]] and v = d[pl[p]], for s in [lo, hi) and p < count ≤ kMaxGatheredDots.
void pair_cross_sums(const int* corner_begin, const int* corner_rows, int lo, int hi, const Row4* const* d,
                     const int* pk, const int* pl, int count, Row4* out, int stride);

/// One packed row in single precision: the direct mode's directions (detail/region_cubics.h).
struct alignas(16) Row4f {
  float v[4];
};
/// The volume of a region and its slopes along `count` directions, from its support
/// rows s in [lo, hi) (rows support[s], corners as in pair_cross_sums): with
/// g_s = Σ y_a × y_b over the corners of s (6 ∇vol at that row), sums[0] = Σ y·g_s
/// (18 vol, by Euler's identity for the cubic vol) and sums[1 + k] = Σ d_k·g_s (6 ∇vol·d_k),
/// direction k of row i at d[i · stride + k] (interleaved: one row's directions together).
void region_gradient_dots(const int* corner_begin, const int* corner_rows, const int* support, int lo, int hi,
                          const Row4* y, const Row4f* d, int stride, int count, double* sums);
/// out[i] = x[i] + Σ_k mu[k] d[i · count + k] for i in [lo, hi) (directions interleaved
/// as in region_gradient_dots), in the same order of operations for every caller.
void combine_rows(const Row4* x, const Row4f* d, const double* mu, int count, int lo, int hi, Row4* out);
}  // namespace skelarap::detail
