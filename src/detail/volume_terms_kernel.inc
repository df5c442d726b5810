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

// rows[i] = (x0[i], x1[i], x2[i], 0) for i in [lo, hi).
static void pack(const double* x0, const double* x1, const double* x2, int lo, int hi, Row4* rows) {
  v4d* out = reinterpret_cast<v4d*>(rows);
  for (int i = lo; i < hi; ++i) out[i] = (v4d){x0[i], x1[i], x2[i], 0};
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
