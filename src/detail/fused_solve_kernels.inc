// The substitution kernels of fused_solve.cpp, included once per instruction set
// (baseline and AVX2+FMA, inside `#pragma GCC target`) with v4d (4 doubles) and
// FNMADD(a, b, c) = c − a·b defined. One row of the permuted solution is a v4d: the 3
// right-hand-side columns and a pad lane, so that an update of a row by an entry of L
// is one vector load, multiply-subtract and store. Raw pointers only: no Eigen or std
// function is instantiated inside the target region.

// Forward substitution over columns [lo, hi): updates of rows >= top go to `buffer`
// (this part's own), the others stay inside [lo, hi) (the subtree's rows).
static void forward_part(const FactorView& f, const double* B, int lo, int hi, v4d* z, v4d* buffer) {
  const int n = f.n, top = f.top;
  for (int j = lo; j < hi; ++j) {
    const int r = f.perm[j];
    z[j] = v4d{B[r], B[r + n], B[r + 2 * n], 0};
  }
  for (int j = lo; j < hi; ++j) {
    const v4d zj = z[j] * f.inv_diag[j];
    z[j] = zj;
    const int s = f.sep[j], e = f.ptr[j + 1];
    for (int k = f.ptr[j]; k < s; ++k) z[f.rows[k]] = FNMADD(f.values[k], zj, z[f.rows[k]]);
    for (int k = s; k < e; ++k) buffer[f.rows[k] - top] -= f.values[k] * zj;  // (negated updates)
  }
}

// The separator columns [top, n): gather, add both parts' (negated) updates and reset
// the buffers for the next solve, then substitute. With top = 0 and no buffers this
// is the whole serial forward solve.
static void forward_top(const FactorView& f, const double* B, v4d* z, v4d* buffer0, v4d* buffer1) {
  const int n = f.n, top = f.top;
  for (int j = top; j < n; ++j) {
    const int r = f.perm[j];
    v4d v = {B[r], B[r + n], B[r + 2 * n], 0};
    if (buffer0) {
      v += buffer0[j - top] + buffer1[j - top];
      buffer0[j - top] = buffer1[j - top] = v4d{0, 0, 0, 0};
    }
    z[j] = v;
  }
  for (int j = top; j < n; ++j) {
    const v4d zj = z[j] * f.inv_diag[j];
    z[j] = zj;
    for (int k = f.ptr[j]; k < f.ptr[j + 1]; ++k) z[f.rows[k]] = FNMADD(f.values[k], zj, z[f.rows[k]]);
  }
}

// Backward substitution over columns [lo, hi), last first: every row read is in
// [lo, hi) or an ancestor, already final. Two accumulators halve the dependency chain
// of the dot product. Scatters X = Pᵀ w as it goes.
static void backward(const FactorView& f, double* X, int lo, int hi, v4d* z) {
  const int n = f.n;
  for (int j = hi - 1; j >= lo; --j) {
    v4d s0 = z[j], s1 = {0, 0, 0, 0};
    int k = f.ptr[j];
    const int e = f.ptr[j + 1];
    for (; k + 1 < e; k += 2) {
      s0 = FNMADD(f.values[k], z[f.rows[k]], s0);
      s1 = FNMADD(f.values[k + 1], z[f.rows[k + 1]], s1);
    }
    if (k < e) s0 = FNMADD(f.values[k], z[f.rows[k]], s0);
    const v4d w = (s0 + s1) * f.inv_diag[j];
    z[j] = w;
    const int r = f.perm[j];
    X[r] = w[0], X[r + n] = w[1], X[r + 2 * n] = w[2];
  }
}
