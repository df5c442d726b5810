#include <skelarap/metrics.h>

#include "detail/argument_checks.h"

#include <algorithm>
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
  return m;
}

}  // namespace skelarap
