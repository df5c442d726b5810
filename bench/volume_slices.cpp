// Where a deformation loses volume, slice by slice: the mesh is split into one region per
// skeleton point of the default correlation (faces to their nearest point, the rule of
// volume_regions.h with points in place of bones), and for ARAP and for two-way
// skeleton-ARAP after N iterations it prints, per point, the region's rest volume and
// its signed change, as fractions of the whole rest volume (they add up to the total
// change), together with the skeleton-ARAP fan's area change and the change of the
// distance to the next point of the same bone (the axis length).
//
//   volume_slices MESH CONSTRAINTS SKELETON [--subdivide N] [--iterations N] [--lambda L] [--axis A]
//
// One JSON line per point, then one per method with the totals.

#include "bench_main.h"

#include <skelarap/deform.h>
#include <skelarap/io.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <iostream>

using namespace skelarap;
using nlohmann::json;

static int run_bench(int argc, char** argv) {
  CLI::App app{"per-slice volume change of ARAP and skeleton-ARAP"};
  std::string mesh_path, constraints_path, skeleton_path;
  int subdivide = 0, iterations = 100;
  double lambda = 1, axis = 0;
  app.add_option("mesh", mesh_path)->required();
  app.add_option("constraints", constraints_path)->required();
  app.add_option("skeleton", skeleton_path)->required();
  app.add_option("--subdivide", subdivide, "midpoint subdivisions of the mesh first");
  app.add_option("--iterations", iterations)->capture_default_str();
  app.add_option("--lambda", lambda, "skeleton weight")->capture_default_str();
  app.add_option("--axis", axis, "axis edge weight")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  Mesh mesh = read_mesh(mesh_path).mesh;
  for (int k = 0; k < subdivide; ++k) mesh = subdivide_midpoint(mesh);
  const ResolvedConstraints c = resolve_constraints(read_constraints(constraints_path), mesh.V);
  const Skeleton skeleton = read_skeleton(skeleton_path);
  const SkeletonEdges edges = correlate_skeleton(mesh, skeleton);
  SkeletonEdges per_point = edges;  // one region per point
  for (size_t s = 0; s < per_point.point_bone.size(); ++s) per_point.point_bone[s] = static_cast<int>(s);
  const VolumeRegions regions = bone_volume_regions(mesh, per_point);
  const double total = signed_volume(mesh.V, mesh.F);
  const Eigen::VectorXd rest = region_volumes(regions, mesh.V, mesh.F);

  SolveOptions so;
  so.iterations = iterations;
  so.final_energy = false;
  DeformOptions arap;
  arap.method = Method::Arap;
  DeformOptions skel;
  skel.method = Method::SkeletonArap;
  skel.skeleton_weight = lambda;
  skel.axis_weight = axis;
  const DeformResult ra = deform(mesh, c, arap, so);
  const DeformResult rs = deform(mesh, c, skel, so, &skeleton);
  const Eigen::VectorXd va = region_volumes(regions, ra.U, mesh.F), vs = region_volumes(regions, rs.U, mesh.F);
  const Eigen::VectorXd area0 = cross_section_areas(edges, mesh.V, edges.points);
  const Eigen::VectorXd area1 = cross_section_areas(rs.skeleton, rs.U, rs.skeleton_positions);

  // The centre line of every bone, as the polyline through its points' fan centroids
  // (the mean of the fan vertices, so that ARAP, which has no skeleton points, gets one too).
  auto centroids = [&](const Eigen::MatrixX3d& V) {
    Eigen::MatrixX3d C(edges.points.rows(), 3);
    for (Eigen::Index s = 0; s < C.rows(); ++s) {
      C.row(s).setZero();
      for (int k = edges.edge_begin[s]; k < edges.edge_begin[s + 1]; ++k) C.row(s) += V.row(edges.edges[k].vertex);
      C.row(s) /= edges.edge_begin[s + 1] - edges.edge_begin[s];
    }
    return C;
  };
  auto bone_lengths = [&](const Eigen::MatrixX3d& C) {
    std::vector<double> length(skeleton.bones.size(), 0.0);
    for (Eigen::Index s = 0; s + 1 < C.rows(); ++s)
      if (edges.point_bone[s + 1] == edges.point_bone[s]) length[edges.point_bone[s]] += (C.row(s + 1) - C.row(s)).norm();
    return length;
  };
  const Eigen::MatrixX3d rest_centroids = centroids(mesh.V);
  std::vector<int> region_of_point(edges.points.rows(), -1);
  for (int r = 0; r < regions.count; ++r) region_of_point[regions.region_bone[r]] = r;
  for (Eigen::Index s = 0; s < edges.points.rows(); ++s) {
    const int r = region_of_point[s];
    json line = {{"point", s}, {"bone", edges.point_bone[s]},
                 {"position", {edges.points(s, 0), edges.points(s, 1), edges.points(s, 2)}},
                 {"fan_vertices", edges.edge_begin[s + 1] - edges.edge_begin[s]},
                 {"area_change", area1[s] / area0[s] - 1}};
    double spoke = 0;  // mean spoke length at rest
    for (int k = edges.edge_begin[s]; k < edges.edge_begin[s + 1]; ++k)
      spoke += (mesh.V.row(edges.edges[k].vertex) - edges.points.row(s)).norm();
    spoke /= edges.edge_begin[s + 1] - edges.edge_begin[s];
    line["mean_spoke"] = spoke;
    line["centroid_offset"] = (rest_centroids.row(s) - edges.points.row(s)).norm() / spoke;
    if (s + 1 < edges.points.rows() && edges.point_bone[s + 1] == edges.point_bone[s]) {
      const double d0 = (edges.points.row(s + 1) - edges.points.row(s)).norm();
      const double d1 = (rs.skeleton_positions.row(s + 1) - rs.skeleton_positions.row(s)).norm();
      line["axis_change"] = d1 / d0 - 1;
    }
    if (r >= 0) {
      line["rest_fraction"] = rest[r] / total;
      line["arap_change"] = (va[r] - rest[r]) / total;
      line["skeleton_arap_change"] = (vs[r] - rest[r]) / total;
    }
    std::cout << line.dump() << "\n";
  }
  const std::vector<double> rest_length = bone_lengths(rest_centroids);
  for (const auto& [name, r] : {std::pair<std::string, const DeformResult*>{"arap", &ra}, {"skeleton-arap", &rs}}) {
    const std::vector<double> length = bone_lengths(centroids(r->U));
    std::vector<double> change;
    for (size_t b = 0; b < length.size(); ++b) change.push_back(rest_length[b] > 0 ? length[b] / rest_length[b] - 1 : 0.0);
    std::cout << json{{"method", name}, {"vertices", mesh.vertex_count()}, {"iterations", iterations},
                      {"volume_change", (r->errors.volume - r->errors.volume_rest) / r->errors.volume_rest},
                      {"edge_error", r->errors.edge_error}, {"bone_centre_line_change", change}, {"bone_centre_line_rest", rest_length}}
                     .dump()
              << "\n";
  }
  return 0;
}

int main(int argc, char** argv) { return skelarap::bench::main_reporting_errors(run_bench, argc, argv); }
