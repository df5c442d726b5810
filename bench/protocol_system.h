#pragma once
// The ARAP system of the protocol's capsule bend (../shared/bench/PROTOCOL.md) as the
// global step factors it: the cotangent Laplacian restricted to the free vertices
// (anchors z <= 0 and handles z >= 8 removed), lower triangle with the diagonal, in
// compressed columns. Shared by bench/solver_bench and tests/fused_solve_test.

#include <skelarap/laplacian.h>
#include <skelarap/mesh.h>

#include <algorithm>
#include <utility>
#include <vector>

namespace skelarap::bench {

struct LowerCsc {
  int n = 0;
  std::vector<int> start, rows;
  std::vector<double> values;
};

inline LowerCsc capsule_free_system(const Mesh& mesh) {
  const int N = mesh.vertex_count();
  std::vector<int> slot(N, -1);
  LowerCsc a;
  for (int v = 0; v < N; ++v)
    if (mesh.V(v, 2) > 0 && mesh.V(v, 2) < 8) slot[v] = a.n++;
  std::vector<std::vector<std::pair<int, double>>> column(a.n);
  std::vector<double> diagonal(a.n, 0);
  for (const auto& e : edge_weights(mesh, Weighting::Cotangent)) {
    const int sa = slot[e.a], sb = slot[e.b];
    if (sa >= 0) diagonal[sa] += e.weight;
    if (sb >= 0) diagonal[sb] += e.weight;
    if (sa >= 0 && sb >= 0) column[std::min(sa, sb)].emplace_back(std::max(sa, sb), -e.weight);
  }
  a.start.assign(static_cast<size_t>(a.n) + 1, 0);
  for (int c = 0; c < a.n; ++c) {
    std::sort(column[c].begin(), column[c].end());
    a.rows.push_back(c), a.values.push_back(diagonal[c]);
    for (const auto& [r, w] : column[c]) a.rows.push_back(r), a.values.push_back(w);
    a.start[c + 1] = static_cast<int>(a.rows.size());
  }
  return a;
}

}  // namespace skelarap::bench
