// The body of the batched closest rotation (see rotation_batch.cpp), included once
// per instruction set inside a SKELARAP_TARGET_BEGIN region with LANES, vd (LANES
// doubles), vm (LANES 64-bit ints) and vsqrt(vd) defined. It is horn() of
// rotation.cpp lane by lane: the same formulas, the same Halley iteration and stopping
// rules with a per-lane active mask, so each lane computes what closest_rotation
// computes (up to the order of a few sums). Lanes that horn() would not finish on its
// fast path (S zero, denormal, huge or not finite; degenerate) are flagged, and the
// caller redoes them with closest_rotation.

static inline vd vabs(vd v) { return v < 0 ? -v : v; }

static inline bool any_lane(vm m) {
  long long acc = 0;
  for (int l = 0; l < LANES; ++l) acc |= m[l];
  return acc != 0;
}

// R[l] = closest rotation of S[l] for l < LANES; returns a bit mask of the lanes
// left to the scalar path.
// (Raw pointers only: no Eigen or std function is instantiated inside the target region.)
static unsigned rotation_lanes(const double* const* S_in, double* const* R_out) {
  vd s[9];  // column-major, like Eigen: s[3 c + r] = S(r, c)
#if LANES == 4
  // Entries 0-3 and 4-7 of the four matrices as two 4x4 transposes (the element-wise
  // loop compiled to 36 scalar loads and inserts), entry 8 gathered.
  for (int e0 = 0; e0 < 8; e0 += 4) {
    const __m256d r0 = _mm256_loadu_pd(S_in[0] + e0), r1 = _mm256_loadu_pd(S_in[1] + e0);
    const __m256d r2 = _mm256_loadu_pd(S_in[2] + e0), r3 = _mm256_loadu_pd(S_in[3] + e0);
    const __m256d t0 = _mm256_unpacklo_pd(r0, r1), t1 = _mm256_unpackhi_pd(r0, r1);
    const __m256d t2 = _mm256_unpacklo_pd(r2, r3), t3 = _mm256_unpackhi_pd(r2, r3);
    s[e0] = (vd)_mm256_permute2f128_pd(t0, t2, 0x20);
    s[e0 + 1] = (vd)_mm256_permute2f128_pd(t1, t3, 0x20);
    s[e0 + 2] = (vd)_mm256_permute2f128_pd(t0, t2, 0x31);
    s[e0 + 3] = (vd)_mm256_permute2f128_pd(t1, t3, 0x31);
  }
  s[8] = (vd)_mm256_set_pd(S_in[3][8], S_in[2][8], S_in[1][8], S_in[0][8]);
#else
  for (int e = 0; e < 9; ++e)
    for (int l = 0; l < LANES; ++l) s[e][l] = S_in[l][e];
#endif
  // Sums of squares as trees, not chains: the fit is one long chain of dependent steps
  // (the lanes share it), and these two chains were 18 of its multiply-adds.
  const auto squares = [&] {
    return ((s[0] * s[0] + s[1] * s[1]) + (s[2] * s[2] + s[3] * s[3])) +
           ((s[4] * s[4] + s[5] * s[5]) + (s[6] * s[6] + s[7] * s[7]) + s[8] * s[8]);
  };
  vd norm2 = squares();
  vm ok = (norm2 >= 1e-280) & (norm2 <= 1e280);  // false for NaN
  const vd one = norm2 * 0 + 1;
  norm2 = ok ? norm2 : one;
  const vd factor = 1 / vsqrt(norm2);
  for (int e = 0; e < 9; ++e) s[e] *= factor;
  const vd xx = s[0], yx = s[1], zx = s[2], xy = s[3], yy = s[4], zy = s[5], xz = s[6], yz = s[7], zz = s[8];

  const vd f2 = squares();
  // SᵀS (symmetric) and Σσᵢ⁴ = ‖SᵀS‖²_F.
  const vd m00 = xx * xx + yx * yx + zx * zx, m11 = xy * xy + yy * yy + zy * zy, m22 = xz * xz + yz * yz + zz * zz;
  const vd m01 = xx * xy + yx * yy + zx * zy, m02 = xx * xz + yx * yz + zx * zz, m12 = xy * xz + yy * yz + zy * zz;
  const vd g4 = m00 * m00 + m11 * m11 + m22 * m22 + 2 * (m01 * m01 + m02 * m02 + m12 * m12);
  const vd det = xx * (yy * zz - yz * zy) - xy * (yx * zz - yz * zx) + xz * (yx * zy - yy * zx);
  const vd c2 = -2 * f2, c1 = -8 * det, c0 = 2 * g4 - f2 * f2;
  const vd e2 = 0.5 * (f2 * f2 - g4);
  const vd zero = one * 0;
  const vd det_plus = det > zero ? det : zero;
  vd inner = e2 + 2 * 1.7320508075688772 * det_plus;
  inner = inner > zero ? inner : zero;
  vd lambda = vsqrt(f2 + 2 * vsqrt(inner));

  vm active = ok, converged = ok & 0;
  for (int it = 0; it < kMaxIterations && any_lane(active); ++it) {
    const vd l2 = lambda * lambda;
    const vd p = (l2 + c2) * l2 + c1 * lambda + c0;
    const vd slope = (4 * l2 + 2 * c2) * lambda + c1;
    const vd curvature = 12 * l2 + 2 * c2;
    const vd denominator = slope * slope - 0.5 * p * curvature;
    const vm usable = (slope >= kMinSlope) & (denominator > zero);
    active &= usable;  // degenerate lanes stop, not converged
    const vd step = p * slope / (usable ? denominator : one);
    const vm at_root = active & ~(step > zero);
    converged |= at_root;
    active &= ~at_root;
    lambda = active ? lambda - step : lambda;
    const vm small = active & (step <= kStepTolerance * slope);
    converged |= small;
    active &= ~small;
  }

  // A = N − λ₁I and adj(A), as in horn().
  const vd a00 = xx + yy + zz - lambda, a01 = yz - zy, a02 = zx - xz, a03 = xy - yx;
  const vd a11 = xx - yy - zz - lambda, a12 = xy + yx, a13 = zx + xz;
  const vd a22 = -xx + yy - zz - lambda, a23 = yz + zy;
  const vd a33 = -xx - yy + zz - lambda;
  const vd s0 = a00 * a11 - a01 * a01, s1 = a00 * a12 - a01 * a02, s2 = a00 * a13 - a01 * a03;
  const vd s3 = a01 * a12 - a11 * a02, s4 = a01 * a13 - a11 * a03, s5 = a02 * a13 - a12 * a03;
  const vd k1 = a02 * a23 - a03 * a22, k2 = a02 * a33 - a03 * a23;
  const vd k3 = a12 * a23 - a13 * a22, k4 = a12 * a33 - a13 * a23, k5 = a22 * a33 - a23 * a23;
  const vd d0 = a11 * k5 - a12 * k4 + a13 * k3;
  const vd d1 = a00 * k5 - a02 * k2 + a03 * k1;
  const vd d2 = a03 * s4 - a13 * s2 + a33 * s0;
  const vd d3 = a02 * s3 - a12 * s1 + a22 * s0;
  const vd o01 = -a01 * k5 + a02 * k4 - a03 * k3;
  const vd o02 = a13 * s5 - a23 * s4 + a33 * s3;
  const vd o03 = -a12 * s5 + a22 * s4 - a23 * s3;
  const vd o12 = -a03 * s5 + a23 * s2 - a33 * s1;
  const vd o13 = a02 * s5 - a22 * s2 + a23 * s1;
  const vd o23 = -a02 * s4 + a12 * s2 - a23 * s0;

  // The column of largest |diagonal| (the first on ties, like Eigen's maxCoeff).
  vd best = vabs(d0), c0v = d0, c1v = o01, c2v = o02, c3v = o03;
  vm pick = vabs(d1) > best;
  best = pick ? vabs(d1) : best;
  c0v = pick ? o01 : c0v, c1v = pick ? d1 : c1v, c2v = pick ? o12 : c2v, c3v = pick ? o13 : c3v;
  pick = vabs(d2) > best;
  best = pick ? vabs(d2) : best;
  c0v = pick ? o02 : c0v, c1v = pick ? o12 : c1v, c2v = pick ? d2 : c2v, c3v = pick ? o23 : c3v;
  pick = vabs(d3) > best;
  c0v = pick ? o03 : c0v, c1v = pick ? o13 : c1v, c2v = pick ? o23 : c2v, c3v = pick ? d3 : c3v;
  // q = adj · column: the second inverse iteration.
  const vd w = d0 * c0v + o01 * c1v + o02 * c2v + o03 * c3v;
  const vd x = o01 * c0v + d1 * c1v + o12 * c2v + o13 * c3v;
  const vd y = o02 * c0v + o12 * c1v + d2 * c2v + o23 * c3v;
  const vd z = o03 * c0v + o13 * c1v + o23 * c2v + d3 * c3v;
  const vd n2 = w * w + x * x + y * y + z * z;
  const vd sc = 2 / (converged ? n2 : one);
  vd r[9];  // column-major
  r[0] = 1 - sc * (y * y + z * z), r[3] = sc * (x * y - w * z), r[6] = sc * (x * z + w * y);
  r[1] = sc * (x * y + w * z), r[4] = 1 - sc * (x * x + z * z), r[7] = sc * (y * z - w * x);
  r[2] = sc * (x * z - w * y), r[5] = sc * (y * z + w * x), r[8] = 1 - sc * (x * x + y * y);

  unsigned scalar = 0;
#if LANES == 4
  // Every lane written by the transposes back (the caller redoes the flagged ones).
  for (int l = 0; l < LANES; ++l)
    if (!converged[l]) scalar |= 1u << l;
  for (int e0 = 0; e0 < 8; e0 += 4) {
    const __m256d c0 = (__m256d)r[e0], c1 = (__m256d)r[e0 + 1], c2 = (__m256d)r[e0 + 2], c3 = (__m256d)r[e0 + 3];
    const __m256d t0 = _mm256_unpacklo_pd(c0, c1), t1 = _mm256_unpackhi_pd(c0, c1);
    const __m256d t2 = _mm256_unpacklo_pd(c2, c3), t3 = _mm256_unpackhi_pd(c2, c3);
    _mm256_storeu_pd(R_out[0] + e0, _mm256_permute2f128_pd(t0, t2, 0x20));
    _mm256_storeu_pd(R_out[1] + e0, _mm256_permute2f128_pd(t1, t3, 0x20));
    _mm256_storeu_pd(R_out[2] + e0, _mm256_permute2f128_pd(t0, t2, 0x31));
    _mm256_storeu_pd(R_out[3] + e0, _mm256_permute2f128_pd(t1, t3, 0x31));
  }
  for (int l = 0; l < LANES; ++l) R_out[l][8] = r[8][l];
#else
  for (int l = 0; l < LANES; ++l) {
    if (!converged[l]) {
      scalar |= 1u << l;
      continue;
    }
    double* out = R_out[l];
    for (int e = 0; e < 9; ++e) out[e] = r[e][l];
  }
#endif
  return scalar;
}
