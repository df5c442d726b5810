#include <skelarap/deform.h>
#include <skelarap/errors.h>

#include <chrono>
#include <sstream>
#include <cmath>

namespace skelarap {

double skeleton_edge_length_error(const SkeletonEdges& skeleton, const Eigen::MatrixX3d& rest_vertices,
                                  const Eigen::MatrixX3d& vertices, const Eigen::MatrixX3d& skeleton_positions) {
  double sum = 0;
  long count = 0;
  for (const SkeletonEdge& e : skeleton.edges) {
    const double l = (skeleton.points.row(e.point) - rest_vertices.row(e.vertex)).norm();
    if (l <= 0) continue;
    const double ld = (skeleton_positions.row(e.point) - vertices.row(e.vertex)).norm();
    sum += (ld - l) * (ld - l) / (l * l);
    ++count;
  }
  return count ? std::sqrt(sum / count) : 0;
}

Eigen::VectorXd cross_section_areas(const SkeletonEdges& skeleton, const Eigen::MatrixX3d& vertices,
                                    const Eigen::MatrixX3d& skeleton_positions) {
  const Eigen::Index S = skeleton.points.rows();
  Eigen::VectorXd area = Eigen::VectorXd::Zero(S);
  // Edges are grouped by point in fan order; edge_begin (when given) delimits the groups.
  size_t k = 0;
  for (Eigen::Index s = 0; s < S; ++s) {
    const size_t begin = k;
    while (k < skeleton.edges.size() && skeleton.edges[k].point == s) ++k;
    const size_t count = k - begin;
    const Eigen::Vector3d centre = skeleton_positions.row(s);
    for (size_t j = 0; j < count; ++j) {
      const Eigen::Vector3d a = vertices.row(skeleton.edges[begin + j].vertex).transpose() - centre;
      const Eigen::Vector3d b = vertices.row(skeleton.edges[begin + (j + 1) % count].vertex).transpose() - centre;
      area[s] += 0.5 * a.cross(b).norm();
    }
  }
  return area;
}

double cross_section_area_error(const SkeletonEdges& skeleton, const Eigen::MatrixX3d& rest_vertices,
                                const Eigen::MatrixX3d& vertices, const Eigen::MatrixX3d& skeleton_positions) {
  const Eigen::VectorXd rest = cross_section_areas(skeleton, rest_vertices, skeleton.points);
  const Eigen::VectorXd now = cross_section_areas(skeleton, vertices, skeleton_positions);
  double sum = 0;
  long count = 0;
  for (Eigen::Index s = 0; s < rest.size(); ++s) {
    if (rest[s] <= 0) continue;
    sum += (now[s] - rest[s]) * (now[s] - rest[s]) / (rest[s] * rest[s]);
    ++count;
  }
  return count ? std::sqrt(sum / count) : 0;
}

DeformResult deform(const Mesh& mesh, const ResolvedConstraints& constraints, const DeformOptions& options,
                    const SolveOptions& solve_options, const Skeleton* skeleton, const SkeletonOptions& skeleton_options) {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  DeformResult result;
  const bool with_skeleton = options.method == Method::SkeletonArap;
  if (with_skeleton) {
    if (!skeleton) throw InvalidInput("the skeleton-arap method needs a skeleton (-s SKELETON.json)");
    result.skeleton = correlate_skeleton(mesh, *skeleton, skeleton_options);
  }
  Deformer deformer(mesh, options, with_skeleton ? &result.skeleton : nullptr);
  deformer.set_constraints(constraints.vertices);
  result.setup_seconds = std::chrono::duration<double>(Clock::now() - start).count();
  result.solve = deformer.solve(constraints.targets, result.U, solve_options);
  result.errors = measure_deformation(mesh, result.U, constraints.vertices, constraints.targets);
  if (with_skeleton) {
    result.skeleton_positions = deformer.skeleton_positions();
    result.skeleton_edge_error =
        skeleton_edge_length_error(result.skeleton, mesh.V, result.U, result.skeleton_positions);
    result.cross_section_area_error =
        cross_section_area_error(result.skeleton, mesh.V, result.U, result.skeleton_positions);
  }
  if (options.volume == VolumeConstraint::PerBone) {
    result.volume_regions = deformer.volume_regions();
    result.region_volume_errors =
        region_volume_errors(result.volume_regions, mesh.V, result.U, mesh.F, options.volume_scale);
    // Near a branch, faces can go to a far bone and the cut loops become irregular:
    // a region's closed "volume" can then be zero or negative at rest. It is still held
    // exactly, but it no longer measures a part of the shape.
    const Eigen::VectorXd rest = region_volumes(result.volume_regions, mesh.V, mesh.F);
    const double total = rest.sum();
    for (Eigen::Index r = 0; r < rest.size(); ++r)
      if (!(rest[r] > 0)) {
        std::ostringstream w;
        w << "per-bone volume: region " << r << " (bone " << result.volume_regions.region_bone[static_cast<size_t>(r)]
          << ") encloses " << 100 * rest[r] / total
          << "% of the volume at rest (irregular cut loops near a joint); it is held as computed, but it does not "
             "measure a part of the shape";
        result.warnings.push_back(w.str());
      }
  }
  return result;
}

}  // namespace skelarap
