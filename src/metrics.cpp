#include <skelarap/metrics.h>

#include "detail/argument_checks.h"

#include <algorithm>
#include <array>
#include <cmath>

namespace skelarap {

double volume_error(double rest_volume, double volume) {
  return rest_volume == 0 ? 0 : std::abs(volume - rest_volume) / std::abs(rest_volume);
}

double edge_length_error(const Eigen::MatrixX3d& rest, const Eigen::MatrixX3d& deformed, const std::vector<Edge>& edges) {
  detail::require_rows(deformed.rows(), rest.rows(), "edge_length_error", "the deformed positions", "one row per rest position");
  for (const Edge& e : edges)
    for (int end : e) detail::require_index(end, rest.rows(), "edge_length_error", "an edge has the vertex");
  double sum = 0;
  long count = 0;
  for (const Edge& e : edges) {
    const double l = (rest.row(e[0]) - rest.row(e[1])).norm();
    if (l <= 0) continue;
    const double ld = (deformed.row(e[0]) - deformed.row(e[1])).norm();
    sum += ((ld - l) / l) * ((ld - l) / l);
    ++count;
  }
  return count ? std::sqrt(sum / count) : 0;
}

double max_target_error(const Eigen::MatrixX3d& deformed, const std::vector<int>& vertices, const Eigen::MatrixX3d& targets) {
  detail::require_rows(targets.rows(), static_cast<Eigen::Index>(vertices.size()), "max_target_error", "the targets",
                       "one per constrained vertex");
  for (int v : vertices) detail::require_index(v, deformed.rows(), "max_target_error", "the constrained vertex has the");
  double e = 0;
  for (size_t k = 0; k < vertices.size(); ++k)
    e = std::max(e, (deformed.row(vertices[k]) - targets.row(static_cast<Eigen::Index>(k))).norm());
  return e;
}

FoldedEdges folded_edges(const Eigen::MatrixX3d& rest, const Eigen::MatrixX3d& deformed, const Eigen::MatrixX3i& F) {
  detail::require_rows(deformed.rows(), rest.rows(), "folded_edges", "the deformed positions", "one row per rest position");
  detail::require_faces_in_range(F, rest.rows(), "folded_edges");
  // Every side of every face as (smaller vertex, larger vertex, face); the edges with
  // exactly two sides are the ones with a dihedral angle.
  std::vector<std::array<int, 3>> sides;
  sides.reserve(static_cast<size_t>(3 * F.rows()));
  for (int f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      sides.push_back({std::min(a, b), std::max(a, b), f});
    }
  std::sort(sides.begin(), sides.end());
  const auto normal = [&F](const Eigen::MatrixX3d& V, int f) -> Eigen::Vector3d {
    const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    return (b - a).cross(c - a);
  };
  // The angle between two normals, accurate near 0 and pi; negative when one is zero.
  const auto angle = [](const Eigen::Vector3d& n, const Eigen::Vector3d& m) {
    const double s = n.cross(m).norm(), c = n.dot(m);
    return s == 0 && c == 0 ? -1.0 : std::atan2(s, c);
  };
  FoldedEdges folded;
  for (size_t i = 0; i < sides.size();) {
    size_t j = i + 1;
    while (j < sides.size() && sides[j][0] == sides[i][0] && sides[j][1] == sides[i][1]) ++j;
    if (j - i == 2) {
      const int f = sides[i][2], g = sides[i + 1][2];
      const double at_rest = angle(normal(rest, f), normal(rest, g));
      const double now = angle(normal(deformed, f), normal(deformed, g));
      if (at_rest >= 0 && now >= 0 && now - at_rest > std::acos(0.0)) {
        if (folded.count++ == 0) folded.first = {sides[i][0], sides[i][1]};
      }
    }
    i = j;
  }
  return folded;
}

DeformationErrors measure_deformation(const Mesh& rest, const Eigen::MatrixX3d& deformed,
                                      const std::vector<int>& constrained, const Eigen::MatrixX3d& targets) {
  detail::require_rows(deformed.rows(), rest.V.rows(), "measure_deformation", "the deformed positions",
                       "one row per vertex of the rest mesh");
  DeformationErrors m;
  m.volume_rest = signed_volume(rest.V, rest.F);
  m.volume = signed_volume(deformed, rest.F);
  m.volume_error = volume_error(m.volume_rest, m.volume);
  m.edge_error = edge_length_error(rest.V, deformed, unique_edges(rest.F));
  m.handle_error = max_target_error(deformed, constrained, targets);
  m.folded = folded_edges(rest.V, deformed, rest.F);
  return m;
}

}  // namespace skelarap
