// The loops of anderson_kernels.cpp, included once per instruction set (see
// anderson_kernels.h). Four-lane vectors (GCC's vector extensions: two SSE2 halves in
// the baseline build, one AVX2 register in the other), two accumulators per dot
// product so that the additions do not wait on each other.

typedef double Lanes __attribute__((vector_size(32)));
typedef double UnalignedLanes __attribute__((vector_size(32), aligned(8)));

static inline Lanes load(const double* p) { return *reinterpret_cast<const UnalignedLanes*>(p); }
static inline void store(double* p, const Lanes& v) { *reinterpret_cast<UnalignedLanes*>(p) = v; }
static inline double lane_sum(const Lanes& v) { return (v[0] + v[1]) + (v[2] + v[3]); }

static void record_loop(const double* x, const double* x_before, double* f_last, double* g_last, double* new_df,
                        double* new_dg, long len) {
  long i = 0;
  for (; i + 4 <= len; i += 4) {
    const Lanes g = load(x + i), f = g - load(x_before + i);
    if (new_df) {
      store(new_df + i, f - load(f_last + i));
      store(new_dg + i, g - load(g_last + i));
    }
    store(f_last + i, f);
    store(g_last + i, g);
  }
  for (; i < len; ++i) {
    const double g = x[i], f = g - x_before[i];
    if (new_df) new_df[i] = f - f_last[i], new_dg[i] = g - g_last[i];
    f_last[i] = f, g_last[i] = g;
  }
}

// a·b, and with c given a·c too: each product with its own two accumulators, a read
// once for both.
static void dot_loop(const double* a, const double* b, const double* c, long len, double* ab, double* ac) {
  Lanes s0 = {0, 0, 0, 0}, s1 = {0, 0, 0, 0}, t0 = {0, 0, 0, 0}, t1 = {0, 0, 0, 0};
  long i = 0;
  for (; i + 8 <= len; i += 8) {
    const Lanes a0 = load(a + i), a1 = load(a + i + 4);
    s0 += a0 * load(b + i), s1 += a1 * load(b + i + 4);
    if (c) t0 += a0 * load(c + i), t1 += a1 * load(c + i + 4);
  }
  if (i + 4 <= len) {
    const Lanes a0 = load(a + i);
    s0 += a0 * load(b + i);
    if (c) t0 += a0 * load(c + i);
    i += 4;
  }
  double s = lane_sum(s0 + s1), t = lane_sum(t0 + t1);
  for (; i < len; ++i) {
    s += a[i] * b[i];
    if (c) t += a[i] * c[i];
  }
  *ab += s;
  if (c) *ac += t;
}

static void dots_loop(const double* const* dF, int cols, const double* new_df, const double* f, long len,
                      double* new_dots, double* f_dots) {
  for (int k = 0; k < cols; ++k) dot_loop(dF[k], f, new_df, len, &f_dots[k], &new_dots[k]);
}

static void combine_loop(double* x, const double* const* dG, const double* gamma, int cols, long len) {
  long i = 0;
  for (; i + 4 <= len; i += 4) {
    Lanes v = load(x + i);
    for (int k = 0; k < cols; ++k) v -= gamma[k] * load(dG[k] + i);
    store(x + i, v);
  }
  for (; i < len; ++i)
    for (int k = 0; k < cols; ++k) x[i] -= gamma[k] * dG[k][i];
}
