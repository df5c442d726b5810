// The kernel of volume_terms.cpp, included once per instruction set (baseline and
// AVX2+FMA, inside `#pragma GCC target`) with v4d (4 doubles) defined. Lanes are
// (x, y, z, pad); yzx(u) rotates them to (y, z, x, pad).
//
// For rows u, v: u·yzx(v) − yzx(u)·v = zxy(u × v), the cross product with its lanes
// rotated; dotting it with zxy(w) gives w·(u × v). The directions come packed rotated
// (zxy), so only the positions need a rotation: yzx(a), yzx(b), yzx(c) for the three
// cross products, zxy(a) for the volume term. The pad lanes stay 0.

static inline v4d yzx(v4d u) { return __builtin_shuffle(u, (v4di){1, 2, 0, 3}); }
static inline v4d zxy(v4d u) { return __builtin_shuffle(u, (v4di){2, 0, 1, 3}); }

// rows[i] = (x0[i], x1[i], x2[i], 0) for i in [lo, hi). Four rows at a time, as a
// transpose of three 4-double loads: a row built from three scalars went through the
// stack (a store-forwarding stall per row, 2.6 ns a row at 4,034 vertices, as long as
// the face pass itself).
static inline v4d load4(const double* p) {
  v4d v;
  __builtin_memcpy(&v, p, sizeof v);
  return v;
}
static void pack(const double* x0, const double* x1, const double* x2, int lo, int hi, Row4* rows) {
  v4d* out = reinterpret_cast<v4d*>(rows);
  const v4d zero = {0, 0, 0, 0};
  int i = lo;
  for (; i + 4 <= hi; i += 4) {
    const v4d a = load4(x0 + i), b = load4(x1 + i), c = load4(x2 + i);
    const v4d ab_low = __builtin_shuffle(a, b, (v4di){0, 4, 1, 5}), ab_high = __builtin_shuffle(a, b, (v4di){2, 6, 3, 7});
    const v4d c0_low = __builtin_shuffle(c, zero, (v4di){0, 4, 1, 5}), c0_high = __builtin_shuffle(c, zero, (v4di){2, 6, 3, 7});
    out[i] = __builtin_shuffle(ab_low, c0_low, (v4di){0, 1, 4, 5});
    out[i + 1] = __builtin_shuffle(ab_low, c0_low, (v4di){2, 3, 6, 7});
    out[i + 2] = __builtin_shuffle(ab_high, c0_high, (v4di){0, 1, 4, 5});
    out[i + 3] = __builtin_shuffle(ab_high, c0_high, (v4di){2, 3, 6, 7});
  }
  for (; i < hi; ++i) out[i] = (v4d){x0[i], x1[i], x2[i], 0};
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
