// The kernel of volume_terms.cpp, included once per instruction set (baseline and
// AVX2+FMA, inside SKELARAP_TARGET_BEGIN) with v4d (4 doubles) and SHUFFLE4 defined.
// Lanes are (x, y, z, pad); yzx(u) rotates them to (y, z, x, pad).
//
// For rows u, v: u·yzx(v) − yzx(u)·v = zxy(u × v), the cross product with its lanes
// rotated; dotting it with zxy(w) gives w·(u × v). The directions come packed rotated
// (zxy), so only the positions need a rotation: yzx(a), yzx(b), yzx(c) for the three
// cross products, zxy(a) for the volume term. The pad lanes stay 0.

static inline v4d yzx(v4d u) { return SHUFFLE4(u, u, 1, 2, 0, 3); }
static inline v4d zxy(v4d u) { return SHUFFLE4(u, u, 2, 0, 1, 3); }

// rows[i] = ((x0[i], x1[i], x2[i], 0) − origin) · scale for i in [lo, hi) (origin's
// pad 0). Four rows at a time, as a transpose of three 4-double loads: a row built from
// three scalars went through the stack (a store-forwarding stall per row, 2.6 ns a row
// at 4,034 vertices, as long as the face pass itself).
static inline v4d load4(const double* p) {
  v4d v;
  __builtin_memcpy(&v, p, sizeof v);
  return v;
}
static void pack(const double* x0, const double* x1, const double* x2, int lo, int hi, const double* origin,
                 double scale, Row4* rows) {
  v4d* out = reinterpret_cast<v4d*>(rows);
  const v4d zero = {0, 0, 0, 0}, o = {origin[0], origin[1], origin[2], 0}, s = {scale, scale, scale, scale};
  int i = lo;
  for (; i + 4 <= hi; i += 4) {
    const v4d a = load4(x0 + i), b = load4(x1 + i), c = load4(x2 + i);
    const v4d ab_low = SHUFFLE4(a, b, 0, 4, 1, 5), ab_high = SHUFFLE4(a, b, 2, 6, 3, 7);
    const v4d c0_low = SHUFFLE4(c, zero, 0, 4, 1, 5), c0_high = SHUFFLE4(c, zero, 2, 6, 3, 7);
    out[i] = (SHUFFLE4(ab_low, c0_low, 0, 1, 4, 5) - o) * s;
    out[i + 1] = (SHUFFLE4(ab_low, c0_low, 2, 3, 6, 7) - o) * s;
    out[i + 2] = (SHUFFLE4(ab_high, c0_high, 0, 1, 4, 5) - o) * s;
    out[i + 3] = (SHUFFLE4(ab_high, c0_high, 2, 3, 6, 7) - o) * s;
  }
  for (; i < hi; ++i) out[i] = ((v4d){x0[i], x1[i], x2[i], 0} - o) * s;
}

static double dot_rows(const Row4* x, const Row4* g, int lo, int hi) {
  const v4d* a = reinterpret_cast<const v4d*>(x);
  const v4d* b = reinterpret_cast<const v4d*>(g);
  v4d sum0 = {0, 0, 0, 0}, sum1 = sum0;
  int i = lo;
  for (; i + 1 < hi; i += 2) sum0 += a[i] * b[i], sum1 += a[i + 1] * b[i + 1];
  if (i < hi) sum0 += a[i] * b[i];
  const v4d sum = sum0 + sum1;
  return sum[0] + sum[1] + sum[2];
}

static std::array<double, 2> face_terms(const int* f0, const int* f1, const int* f2, int lo, int hi, const Row4* x,
                                        const Row4* d) {
  const v4d* X = reinterpret_cast<const v4d*>(x);
  const v4d* D = reinterpret_cast<const v4d*>(d);
  v4d volume0 = {0, 0, 0, 0}, volume1 = volume0, slope0 = volume0, slope1 = volume0;
  // Two faces per round into separate accumulators: the sums are chains of adds.
  auto face = [&](int f, v4d& volume, v4d& slope) {
    const int i = f0[f], j = f1[f], k = f2[f];
    const v4d a = X[i], b = X[j], c = X[k];
    const v4d ra = yzx(a), rb = yzx(b), rc = yzx(c);
    const v4d bc = b * rc - rb * c, ca = c * ra - rc * a, ab = a * rb - ra * b;  // zxy of the crosses
    volume += zxy(a) * bc;
    slope += D[i] * bc + D[j] * ca + D[k] * ab;
  };
  int f = lo;
  for (; f + 1 < hi; f += 2) face(f, volume0, slope0), face(f + 1, volume1, slope1);
  if (f < hi) face(f, volume0, slope0);
  const v4d volume = volume0 + volume1, slope = slope0 + slope1;
  return {volume[0] + volume[1] + volume[2], slope[0] + slope[1] + slope[2]};
}

// face_terms for `count` ≤ kMaxFaceDirections directions at once: the cross products of
// each face are computed once and dotted with every direction (the per-bone constraint).
// The count is a template parameter so that the accumulators stay in registers (a loop
// over a run-time count kept them in memory, a store-to-load chain per face).
template <int Count>
static void face_terms_n(const int* f0, const int* f1, const int* f2, int lo, int hi, const v4d* X,
                         const Row4* const* d, double* sums) {
  const v4d* D[Count];
  v4d volume = {0, 0, 0, 0}, slope[Count];
  for (int q = 0; q < Count; ++q) D[q] = reinterpret_cast<const v4d*>(d[q]), slope[q] = volume;
  for (int f = lo; f < hi; ++f) {
    const int i = f0[f], j = f1[f], k = f2[f];
    const v4d a = X[i], b = X[j], c = X[k];
    const v4d ra = yzx(a), rb = yzx(b), rc = yzx(c);
    const v4d bc = b * rc - rb * c, ca = c * ra - rc * a, ab = a * rb - ra * b;  // zxy of the crosses
    volume += zxy(a) * bc;
    for (int q = 0; q < Count; ++q) slope[q] += D[q][i] * bc + D[q][j] * ca + D[q][k] * ab;
  }
  sums[0] = volume[0] + volume[1] + volume[2];
  for (int q = 0; q < Count; ++q) sums[1 + q] = slope[q][0] + slope[q][1] + slope[q][2];
}

static void face_terms_multi(const int* f0, const int* f1, const int* f2, int lo, int hi, const Row4* x,
                             const Row4* const* d, int count, double* sums) {
  const v4d* X = reinterpret_cast<const v4d*>(x);
  switch (count) {
    case 1: return face_terms_n<1>(f0, f1, f2, lo, hi, X, d, sums);
    case 2: return face_terms_n<2>(f0, f1, f2, lo, hi, X, d, sums);
    case 3: return face_terms_n<3>(f0, f1, f2, lo, hi, X, d, sums);
    case 4: return face_terms_n<4>(f0, f1, f2, lo, hi, X, d, sums);
    case 5: return face_terms_n<5>(f0, f1, f2, lo, hi, X, d, sums);
    case 6: return face_terms_n<6>(f0, f1, f2, lo, hi, X, d, sums);
    case 7: return face_terms_n<7>(f0, f1, f2, lo, hi, X, d, sums);
    default: return face_terms_n<8>(f0, f1, f2, lo, hi, X, d, sums);  // count ≤ kMaxFaceDirections = 8
  }
}

// Σ over [lo, hi) of x[index[s]] · q[s · stride + p] for p in [0, count): `count` dot
// products sharing one gather of x per s (a template count for the few-bone case, as
// above).
template <int Count>
static void gathered_dots_n(const v4d* X, const int* index, const v4d* Q, int stride, int count, int lo, int hi,
                            double* sums) {
  const int n = Count > 0 ? Count : count;
  v4d acc[Count > 0 ? Count : kMaxGatheredDots];
  for (int p = 0; p < n; ++p) acc[p] = (v4d){0, 0, 0, 0};
  for (int s = lo; s < hi; ++s) {
    const v4d xs = X[index[s]];
    const v4d* qs = Q + static_cast<long>(s) * stride;
    for (int p = 0; p < n; ++p) acc[p] += xs * qs[p];
  }
  for (int p = 0; p < n; ++p) sums[p] = acc[p][0] + acc[p][1] + acc[p][2];
}

static void gathered_dots(const Row4* x, const int* index, const Row4* q, int stride, int count, int lo, int hi,
                          double* sums) {
  const v4d* X = reinterpret_cast<const v4d*>(x);
  const v4d* Q = reinterpret_cast<const v4d*>(q);
  switch (count) {
    case 1: return gathered_dots_n<1>(X, index, Q, stride, count, lo, hi, sums);
    case 3: return gathered_dots_n<3>(X, index, Q, stride, count, lo, hi, sums);
    case 6: return gathered_dots_n<6>(X, index, Q, stride, count, lo, hi, sums);
    case 10: return gathered_dots_n<10>(X, index, Q, stride, count, lo, hi, sums);
    default: return gathered_dots_n<0>(X, index, Q, stride, count, lo, hi, sums);
  }
}

// Σ over row s's corners (a, b) of u_a × u_b, its lanes rotated (zxy): yzx() of it is
// the sum itself.
static inline v4d corner_cross_sum(const int* corner_begin, const int* corner_rows, int s, const v4d* U) {
  v4d acc = {0, 0, 0, 0};
  for (int c = corner_begin[s]; c < corner_begin[s + 1]; ++c) {
    const v4d ua = U[corner_rows[2 * c]], ub = U[corner_rows[2 * c + 1]];
    acc += ua * yzx(ub) - yzx(ua) * ub;
  }
  return acc;
}

// out[s · stride + p] = Σ over row s's corners (a, b) of (u_a × v_b + v_a × u_b) / 12
// with u = d[pk[p]], v = d[pl[p]], for s in [lo, hi) and p < count ≤ kMaxGatheredDots
// (corner_rows: a, b per corner). With u = v this is Σ u_a × u_b / 6.
static void pair_crosses(const int* corner_begin, const int* corner_rows, int lo, int hi, const Row4* const* d,
                         const int* pk, const int* pl, int count, Row4* out, int stride) {
  // Pair by pair, so that the sum stays in a register (an array of sums indexed by the
  // pair went through memory: a store-to-load chain per corner).
  for (int s = lo; s < hi; ++s) {
    v4d* o = reinterpret_cast<v4d*>(out + static_cast<long>(s) * stride);
    for (int p = 0; p < count; ++p) {
      const v4d* U = reinterpret_cast<const v4d*>(d[pk[p]]);
      const v4d* V = reinterpret_cast<const v4d*>(d[pl[p]]);
      if (U == V) {  // (u_a × u_b + u_a × u_b) / 12: one cross product
        o[p] = yzx(corner_cross_sum(corner_begin, corner_rows, s, U)) * (1.0 / 6);
        continue;
      }
      v4d acc = {0, 0, 0, 0};
      for (int c = corner_begin[s]; c < corner_begin[s + 1]; ++c) {
        const int a = corner_rows[2 * c], b = corner_rows[2 * c + 1];
        const v4d ua = U[a], ub = U[b], va = V[a], vb = V[b];
        acc += ua * yzx(vb) - yzx(ua) * vb + va * yzx(ub) - yzx(va) * ub;  // zxy of the crosses
      }
      o[p] = yzx(acc) * (1.0 / 12);
    }
  }
}

// Loads a single-precision packed row as doubles.
static inline v4d widen(const Row4f& r) {
  v4f f;
  __builtin_memcpy(&f, r.v, sizeof f);
  return __builtin_convertvector(f, v4d);
}

// The per-bone constraint's direct mode (detail/region_cubics.h): over support rows s
// in [lo, hi) with g_s = Σ over row s's corners (a, b) of y_a × y_b (6 ∇vol at that row),
// sums[0] = Σ_s y[support[s]]·g_s and sums[1 + k] = Σ_s d_k[support[s]]·g_s for k < count,
// direction k of row i at d[i · stride + k] (single precision, interleaved). The g of 64
// rows at a time stay in L1 while the dot products run over them, kChunk directions at a
// time with their accumulators in registers (a row's kChunk directions are adjacent).
static void gradient_dots(const int* corner_begin, const int* corner_rows, const int* support, int lo, int hi,
                          const Row4* y, const Row4f* d, int stride, int count, double* sums) {
  const v4d* Y = reinterpret_cast<const v4d*>(y);
  constexpr int kBlock = 64, kChunk = 8;  // rows per block; directions per pass over a block (in registers)
  const v4d zero = {0, 0, 0, 0};
  v4d g[kBlock];
  v4d volume = zero;
  for (int k = 0; k < count; ++k) sums[1 + k] = 0;
  for (int s0 = lo; s0 < hi; s0 += kBlock) {
    const int len = hi - s0 < kBlock ? hi - s0 : kBlock;
    for (int b = 0; b < len; ++b) {
      g[b] = yzx(corner_cross_sum(corner_begin, corner_rows, s0 + b, Y));
      volume += Y[support[s0 + b]] * g[b];
    }
    const int* rows = support + s0;
    for (int k0 = 0; k0 < count; k0 += kChunk) {
      const int chunk = count - k0 < kChunk ? count - k0 : kChunk;
      v4d acc[kChunk];
      for (int j = 0; j < kChunk; ++j) acc[j] = zero;
      for (int b = 0; b < len; ++b) {
        const Row4f* D = d + static_cast<size_t>(rows[b]) * stride + k0;
        for (int j = 0; j < chunk; ++j) acc[j] += widen(D[j]) * g[b];
      }
      for (int j = 0; j < chunk; ++j) sums[1 + k0 + j] += acc[j][0] + acc[j][1] + acc[j][2];
    }
  }
  sums[0] = volume[0] + volume[1] + volume[2];
}

// out[i] = x[i] + Σ_k mu[k] d[i · count + k] for i in [lo, hi), four partial sums per row
// (one chain of additions per row would wait on each add).
static void combine(const Row4* x, const Row4f* d, const double* mu, int count, int lo, int hi, Row4* out) {
  const v4d* X = reinterpret_cast<const v4d*>(x);
  v4d* O = reinterpret_cast<v4d*>(out);
  const v4d zero = {0, 0, 0, 0};
  for (int i = lo; i < hi; ++i) {
    const Row4f* D = d + static_cast<size_t>(i) * count;
    v4d a0 = X[i], a1 = zero, a2 = zero, a3 = zero;
    int k = 0;
    for (; k + 4 <= count; k += 4) {
      a0 += mu[k] * widen(D[k]);
      a1 += mu[k + 1] * widen(D[k + 1]);
      a2 += mu[k + 2] * widen(D[k + 2]);
      a3 += mu[k + 3] * widen(D[k + 3]);
    }
    for (; k < count; ++k) a0 += mu[k] * widen(D[k]);
    O[i] = (a0 + a1) + (a2 + a3);
  }
}
