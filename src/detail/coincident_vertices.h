#pragma once
// Vertices at exactly one position, for the mesh diagnostics' "at the position of another"
// and the deformer's warning of unwelded seams.
#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <vector>

namespace skelarap::detail {

/// Calls visit(v, first) for every vertex v of `vertices` at the position of an earlier
/// one, `first` the first of `vertices` there (stable: in the order given).
template <class Visit>
void for_each_coincident_vertex(const Eigen::MatrixX3d& V, std::vector<int> vertices, Visit visit) {
  const auto position = [&](int v) { return std::array<double, 3>{V(v, 0), V(v, 1), V(v, 2)}; };
  std::stable_sort(vertices.begin(), vertices.end(), [&](int a, int b) { return position(a) < position(b); });
  for (std::size_t i = 1, first = 0; i < vertices.size(); ++i) {
    if (position(vertices[i]) != position(vertices[first])) {
      first = i;
      continue;
    }
    visit(vertices[i], vertices[first]);
  }
}

}  // namespace skelarap::detail
