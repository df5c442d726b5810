#include "detail/locality_order.h"

#include <algorithm>

namespace skelarap::detail {

std::vector<int> locality_order(int n, const Eigen::MatrixX3i& F) {
  // Vertex adjacency through the faces (CSR; an edge of two faces is listed twice,
  // which the searches do not mind).
  std::vector<int> start(static_cast<size_t>(n) + 1, 0);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int c = 0; c < 3; ++c) start[F(f, c) + 1] += 2;
  for (int v = 0; v < n; ++v) start[v + 1] += start[v];
  std::vector<int> adjacent(static_cast<size_t>(start[n]));
  {
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (Eigen::Index f = 0; f < F.rows(); ++f)
      for (int c = 0; c < 3; ++c) {
        const int v = F(f, c);
        adjacent[fill[v]++] = F(f, (c + 1) % 3);
        adjacent[fill[v]++] = F(f, (c + 2) % 3);
      }
  }
  // Breadth-first search from root, appending to `out`; `mark` holds the pass number
  // of each vertex's last visit, so the two searches of a component share it.
  std::vector<int> mark(n, 0);
  const auto search = [&](int root, int pass, std::vector<int>& out) {
    const size_t first = out.size();
    mark[root] = pass;
    out.push_back(root);
    for (size_t q = first; q < out.size(); ++q) {
      const int v = out[q];
      for (int k = start[v]; k < start[v + 1]; ++k)
        if (mark[adjacent[k]] != pass) mark[adjacent[k]] = pass, out.push_back(adjacent[k]);
    }
  };
  std::vector<int> order, component;
  order.reserve(n);
  for (int v = 0; v < n; ++v) {
    if (mark[v] != 0) continue;
    component.clear();
    search(v, 1, component);               // the component, and its farthest vertex from v
    search(component.back(), 2, order);   // its vertices in order, from there
  }
  return order;
}

std::vector<int> faces_by_first_vertex(int n, const Eigen::MatrixX3i& F, const std::vector<int>& position) {
  const auto first = [&](Eigen::Index f) { return std::min({position[F(f, 0)], position[F(f, 1)], position[F(f, 2)]}); };
  std::vector<int> start(static_cast<size_t>(n) + 1, 0), order(static_cast<size_t>(F.rows()));
  for (Eigen::Index f = 0; f < F.rows(); ++f) ++start[first(f) + 1];
  for (int v = 0; v < n; ++v) start[v + 1] += start[v];
  for (Eigen::Index f = 0; f < F.rows(); ++f) order[start[first(f)]++] = static_cast<int>(f);
  return order;
}

std::vector<int> inverse_permutation(const std::vector<int>& order) {
  std::vector<int> inverse(order.size());
  for (size_t k = 0; k < order.size(); ++k) inverse[order[k]] = static_cast<int>(k);
  return inverse;
}

}  // namespace skelarap::detail
