#include <skelarap/laplacian.h>

#include <algorithm>
#include <cmath>

namespace skelarap {

double cotangent(const Eigen::Vector3d& apex, const Eigen::Vector3d& p, const Eigen::Vector3d& q) {
  const Eigen::Vector3d u = p - apex, v = q - apex;
  const double floor = 1e-12 * u.norm() * v.norm();
  const double sine = std::max(u.cross(v).norm(), floor);
  if (sine == 0) return 0;  // a corner with a zero-length side: no angle to speak of
  return u.dot(v) / sine;
}

std::vector<WeightedEdge> edge_weights(const Mesh& mesh, Weighting weighting, int* clamped) {
  // Accumulate per directed corner pair, then merge into unique edges.
  std::vector<WeightedEdge> half;
  half.reserve(static_cast<size_t>(mesh.F.rows()) * 3);
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int i = mesh.F(f, k), j = mesh.F(f, (k + 1) % 3), o = mesh.F(f, (k + 2) % 3);
      const double w = weighting == Weighting::Uniform
                           ? 0.0
                           : 0.5 * cotangent(mesh.V.row(o), mesh.V.row(i), mesh.V.row(j));
      half.push_back({std::min(i, j), std::max(i, j), w});
    }
  std::sort(half.begin(), half.end(),
            [](const WeightedEdge& x, const WeightedEdge& y) { return x.a != y.a ? x.a < y.a : x.b < y.b; });
  std::vector<WeightedEdge> edges;
  int clamp_count = 0;
  for (size_t k = 0; k < half.size();) {
    WeightedEdge e = half[k];
    double sum = 0;
    while (k < half.size() && half[k].a == e.a && half[k].b == e.b) sum += half[k++].weight;
    if (weighting == Weighting::Uniform) {
      e.weight = 1.0;
    } else {
      e.weight = std::clamp(sum, kMinCotangentWeight, kMaxCotangentWeight);
      if (e.weight != sum) ++clamp_count;
    }
    edges.push_back(e);
  }
  if (clamped) *clamped = clamp_count;
  return edges;
}

Eigen::SparseMatrix<double> graph_laplacian(int node_count, const std::vector<WeightedEdge>& edges) {
  std::vector<Eigen::Triplet<double>> t;
  t.reserve(edges.size() * 4);
  for (const auto& e : edges) {
    t.emplace_back(e.a, e.a, e.weight);
    t.emplace_back(e.b, e.b, e.weight);
    t.emplace_back(e.a, e.b, -e.weight);
    t.emplace_back(e.b, e.a, -e.weight);
  }
  Eigen::SparseMatrix<double> L(node_count, node_count);
  L.setFromTriplets(t.begin(), t.end());
  return L;
}

}  // namespace skelarap
