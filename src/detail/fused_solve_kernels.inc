// The substitution kernels of fused_solve.cpp, included once per instruction set
// (baseline and AVX2+FMA, inside SKELARAP_TARGET_BEGIN) with v4d (4 doubles) and
// FNMADD(a, b, c) = c − a·b defined. One row of the permuted solution is a v4d: the 3
// right-hand-side columns and a pad lane, so that an update of a row by an entry of L
// is one vector load, multiply-subtract and store. Raw pointers only: no Eigen or std
// function is instantiated inside the target region.

static inline void gather(const FactorView& f, const double* B, int c_lo, int c_hi, v4d* z) {
  const long ld = f.ldb;
  const v4d* constant = reinterpret_cast<const v4d*>(f.constant);
  for (int j = c_lo; j < c_hi; ++j) {
    const long r = f.row_map[j];
    z[j] = v4d{B[r], B[r + ld], B[r + 2 * ld], 0};
    if (constant) z[j] += constant[j];
  }
}

// Forward substitution of supernode s: the triangle inside the run, then the rows
// below it, each updated once by the whole run: rows < top in z, rows >= top
// (another part's separator) as negated sums into `buffer`.
static inline void forward_supernode(const FactorView& f, int s, v4d* z, v4d* buffer) {
  const int c0 = f.first[s], w = f.first[s + 1] - c0;
  const double* v = f.values + f.value_ptr[s];
  v4d* zc = z + c0;
  for (int k = 0; k < w; ++k) {
    const v4d zk = zc[k] * f.inv_diag[c0 + k];
    zc[k] = zk;
    for (int k2 = k + 1; k2 < w; ++k2) zc[k2] = FNMADD(*v++, zk, zc[k2]);
  }
  const int* rows = f.rows;
  const int r0 = f.row_ptr[s], r1 = f.row_ptr[s + 1];
  const int sep = buffer ? f.sep[s] : r1;  // no buffer: the separator itself, all rows in z
  if (w == 1) {  // the common narrow case, without the inner loop
    const v4d z0 = zc[0];
    for (int t = r0; t < sep; ++t) z[rows[t]] = FNMADD(*v++, z0, z[rows[t]]);
    for (int t = sep; t < r1; ++t) buffer[rows[t] - f.top] = FNMADD(*v++, z0, buffer[rows[t] - f.top]);
    return;
  }
  // Each row's sum over the run in two chains (alternate columns); four rows at a time,
  // so that eight chains hide the multiply-add latency and each zc[k] is loaded once for
  // the four. The same sums, in the same order, as one row at a time.
  auto target = [&](int t) -> v4d& { return t < sep ? z[rows[t]] : buffer[rows[t] - f.top]; };
  int t = r0;
  for (; t + 4 <= r1; t += 4, v += 4 * w) {
    const double *v0 = v, *v1 = v + w, *v2 = v + 2 * w, *v3 = v + 3 * w;
    v4d a0 = {0, 0, 0, 0}, a1 = a0, b0 = a0, b1 = a0, c0 = a0, c1 = a0, d0 = a0, d1 = a0;
    int k = 0;
    for (; k + 1 < w; k += 2) {
      const v4d x0 = zc[k], x1 = zc[k + 1];
      a0 = FNMADD(-v0[k], x0, a0), a1 = FNMADD(-v0[k + 1], x1, a1);
      b0 = FNMADD(-v1[k], x0, b0), b1 = FNMADD(-v1[k + 1], x1, b1);
      c0 = FNMADD(-v2[k], x0, c0), c1 = FNMADD(-v2[k + 1], x1, c1);
      d0 = FNMADD(-v3[k], x0, d0), d1 = FNMADD(-v3[k + 1], x1, d1);
    }
    if (k < w) {
      const v4d x0 = zc[k];
      a0 = FNMADD(-v0[k], x0, a0), b0 = FNMADD(-v1[k], x0, b0);
      c0 = FNMADD(-v2[k], x0, c0), d0 = FNMADD(-v3[k], x0, d0);
    }
    target(t) -= a0 + a1;
    target(t + 1) -= b0 + b1;
    target(t + 2) -= c0 + c1;
    target(t + 3) -= d0 + d1;
  }
  for (; t < r1; ++t, v += w) {
    v4d a0 = {0, 0, 0, 0}, a1 = {0, 0, 0, 0};
    int k = 0;
    for (; k + 1 < w; k += 2) {
      a0 = FNMADD(-v[k], zc[k], a0);
      a1 = FNMADD(-v[k + 1], zc[k + 1], a1);
    }
    if (k < w) a0 = FNMADD(-v[k], zc[k], a0);
    target(t) -= a0 + a1;
  }
}

// The supernodes [s_lo, s_hi) of one part.
static void forward_part(const FactorView& f, const double* B, int s_lo, int s_hi, v4d* z, v4d* buffer) {
  gather(f, B, f.first[s_lo], f.first[s_hi], z);
  for (int s = s_lo; s < s_hi; ++s) forward_supernode(f, s, z, buffer);
}

// The separator supernodes [s_lo, s_hi): gather, add both parts' (negated) updates
// and reset the buffers for the next solve, then substitute. With s_lo = 0 and no
// buffers this is the whole serial forward solve.
static void forward_top(const FactorView& f, const double* B, int s_lo, int s_hi, v4d* z, v4d* buffer0, v4d* buffer1) {
  const int c_lo = f.first[s_lo], c_hi = f.first[s_hi];
  gather(f, B, c_lo, c_hi, z);
  if (buffer0)
    for (int j = c_lo; j < c_hi; ++j) {
      z[j] += buffer0[j - f.top] + buffer1[j - f.top];
      buffer0[j - f.top] = buffer1[j - f.top] = v4d{0, 0, 0, 0};
    }
  for (int s = s_lo; s < s_hi; ++s) forward_supernode(f, s, z, nullptr);  // all rows >= top: no buffer needed
}

// The last R < 4 columns of a run's rows below (backward): each column in two chains
// over alternate rows, all R in one pass over the rows.
template <int R>
static inline void backward_rest(const double* v, int w, const int* rows, int m, const v4d* z, const v4d* zc, v4d* acc) {
  v4d a[R], b[R];
  for (int c = 0; c < R; ++c) a[c] = zc[c], b[c] = v4d{0, 0, 0, 0};
  int t = 0;
  for (; t + 1 < m; t += 2, v += 2 * w) {
    const v4d z0 = z[rows[t]], z1 = z[rows[t + 1]];
    for (int c = 0; c < R; ++c) a[c] = FNMADD(v[c], z0, a[c]), b[c] = FNMADD(v[w + c], z1, b[c]);
  }
  if (t < m) {
    const v4d z0 = z[rows[t]];
    for (int c = 0; c < R; ++c) a[c] = FNMADD(v[c], z0, a[c]);
  }
  for (int c = 0; c < R; ++c) acc[c] = a[c] + b[c];
}

// Backward substitution over supernodes [s_lo, s_hi), last first: every row read is
// in the part or an ancestor, already final. Each row below a run is read once for
// the whole run (into `acc`, one accumulator per column of the run), then the
// triangle is solved upwards. Scatters X = Pᵀ w (into rows f.row_map) as it goes.
static void backward(const FactorView& f, double* X, int s_lo, int s_hi, v4d* z, v4d* acc) {
  const long ld = f.ldx;
  const int* rows = f.rows;
  for (int s = s_hi - 1; s >= s_lo; --s) {
    const int c0 = f.first[s], w = f.first[s + 1] - c0;
    const double* triangle = f.values + f.value_ptr[s];
    const double* v = triangle + static_cast<long>(w) * (w - 1) / 2;
    const int r0 = f.row_ptr[s], r1 = f.row_ptr[s + 1];
    v4d* zc = z + c0;
    if (w == 1) {
      v4d s0 = zc[0], s1 = {0, 0, 0, 0};
      int t = r0;
      for (; t + 1 < r1; t += 2, v += 2) {
        s0 = FNMADD(v[0], z[rows[t]], s0);
        s1 = FNMADD(v[1], z[rows[t + 1]], s1);
      }
      if (t < r1) s0 = FNMADD(v[0], z[rows[t]], s0);
      acc[0] = s0 + s1;
    } else {
      // Eight, then four columns at a time in registers (accumulators kept in memory
      // would chain every row through a store and a reload; eight chains hide the
      // multiply-add latency that four leave exposed), then the last 1-3 together, each
      // with two accumulators over alternate rows. The rows below are re-read per group
      // of columns, from L1.
      const int m = r1 - r0;
      int k = 0;
      for (; k + 8 <= w; k += 8) {  // eight chains where the run is wide enough
        v4d a0 = zc[k], a1 = zc[k + 1], a2 = zc[k + 2], a3 = zc[k + 3];
        v4d a4 = zc[k + 4], a5 = zc[k + 5], a6 = zc[k + 6], a7 = zc[k + 7];
        const double* vk = v + k;
        for (int t = 0; t < m; ++t, vk += w) {
          const v4d zr = z[rows[r0 + t]];
          a0 = FNMADD(vk[0], zr, a0), a1 = FNMADD(vk[1], zr, a1);
          a2 = FNMADD(vk[2], zr, a2), a3 = FNMADD(vk[3], zr, a3);
          a4 = FNMADD(vk[4], zr, a4), a5 = FNMADD(vk[5], zr, a5);
          a6 = FNMADD(vk[6], zr, a6), a7 = FNMADD(vk[7], zr, a7);
        }
        acc[k] = a0, acc[k + 1] = a1, acc[k + 2] = a2, acc[k + 3] = a3;
        acc[k + 4] = a4, acc[k + 5] = a5, acc[k + 6] = a6, acc[k + 7] = a7;
      }
      for (; k + 4 <= w; k += 4) {
        v4d a0 = zc[k], a1 = zc[k + 1], a2 = zc[k + 2], a3 = zc[k + 3];
        const double* vk = v + k;
        for (int t = 0; t < m; ++t, vk += w) {
          const v4d zr = z[rows[r0 + t]];
          a0 = FNMADD(vk[0], zr, a0), a1 = FNMADD(vk[1], zr, a1);
          a2 = FNMADD(vk[2], zr, a2), a3 = FNMADD(vk[3], zr, a3);
        }
        acc[k] = a0, acc[k + 1] = a1, acc[k + 2] = a2, acc[k + 3] = a3;
      }
      switch (w - k) {  // the last 1-3 columns in one pass over the rows
        case 3: backward_rest<3>(v + k, w, rows + r0, m, z, zc + k, acc + k); break;
        case 2: backward_rest<2>(v + k, w, rows + r0, m, z, zc + k, acc + k); break;
        case 1: backward_rest<1>(v + k, w, rows + r0, m, z, zc + k, acc + k); break;
        default: break;
      }
    }
    // Triangle, upwards: column k's entries (rows k+1..w-1) start at offset(k).
    for (int k = w - 1; k >= 0; --k) {
      const double* col = triangle + static_cast<long>(k) * (w - 1) - static_cast<long>(k) * (k - 1) / 2;
      v4d a = acc[k];
      int k2 = k + 1;
      if (w - k2 >= 8) {  // a long column of a wide run: four chains, not one
        v4d a1 = {0, 0, 0, 0}, a2 = a1, a3 = a1;
        const double* c = col - k - 1;
        for (; k2 + 4 <= w; k2 += 4) {
          a = FNMADD(c[k2], zc[k2], a), a1 = FNMADD(c[k2 + 1], zc[k2 + 1], a1);
          a2 = FNMADD(c[k2 + 2], zc[k2 + 2], a2), a3 = FNMADD(c[k2 + 3], zc[k2 + 3], a3);
        }
        a += (a1 + a2) + a3;
      }
      for (; k2 < w; ++k2) a = FNMADD(col[k2 - k - 1], zc[k2], a);
      const v4d x = a * f.inv_diag[c0 + k];
      zc[k] = x;
      const long r = f.row_map[c0 + k];
      X[r] = x[0], X[r + ld] = x[1], X[r + 2 * ld] = x[2];
      if (f.packed) {
        v4d row = (x - *reinterpret_cast<const v4d*>(f.packed_origin)) * f.packed_scale;
        row[3] = 0;
        *reinterpret_cast<v4d*>(f.packed + 4 * r) = row;
      }
    }
  }
}
