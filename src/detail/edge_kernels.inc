// The loops of edge_kernels.cpp, included once per instruction set (see edge_kernels.h).

static void edge_covariances_loop(const EdgeGraph& g, const double* x0, const double* x1, const double* x2, int first,
                                  int count, double* S, double* stretch) {
  for (int b = 0; b < count; ++b) {
    const int i = first + b;
    const double xi0 = x0[i], xi1 = x1[i], xi2 = x2[i];
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0, s4 = 0, s5 = 0, s6 = 0, s7 = 0, s8 = 0, u2 = 0;
    for (int k = g.offset[i]; k < g.offset[i + 1]; ++k) {
      const int j = g.neighbour[k];
      const double u0 = xi0 - x0[j], u1 = xi1 - x1[j], u2k = xi2 - x2[j];
      const double* we = g.weighted_rest_edge + 3 * static_cast<long>(k);
      s0 += we[0] * u0, s1 += we[1] * u0, s2 += we[2] * u0;
      s3 += we[0] * u1, s4 += we[1] * u1, s5 += we[2] * u1;
      s6 += we[0] * u2k, s7 += we[1] * u2k, s8 += we[2] * u2k;
      u2 += g.weight[k] * (u0 * u0 + u1 * u1 + u2k * u2k);
    }
    double* out = S + 9 * static_cast<long>(b);
    out[0] = s0, out[1] = s1, out[2] = s2, out[3] = s3, out[4] = s4, out[5] = s5, out[6] = s6, out[7] = s7, out[8] = s8;
    stretch[b] = u2;
  }
}
