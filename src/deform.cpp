#include <skelarap/deform.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/threads.h>

#include "detail/argument_checks.h"
#include "detail/nested_parts.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <iomanip>
#include <limits>
#include <sstream>
#include <cmath>

using nlohmann::json;

namespace skelarap {

namespace {
// The volume constraint meets its target to round-off (≤ 1e-12 in every measurement of
// docs/results.md); a result further off than this gets a warning.
constexpr double kVolumeTargetTolerance = 1e-8;

// An edge error (RMS relative change of the edge lengths) above this gets a warning:
// the handles pull the shape further than it reaches, and what comes out is stretched,
// not bent. (The demo's bends give 0.03-0.15 with every method; the capsule's top
// moved 10 bounding-box diagonals gave 7.2 with ARAP, and no warning.)
constexpr double kStretchWarning = 0.5;

// DeformSteps::count's bound: beyond it a typo (1e9 steps) would run for days.
constexpr int kMaxSteps = 100000;

// The skeleton figures read the points' positions and the vertices' by the skeleton
// edges: positions of another correlation or mesh are refused, naming `what`.
void require_skeleton_positions(const SkeletonEdges& skeleton, const Eigen::MatrixX3d& vertices,
                                const Eigen::MatrixX3d& skeleton_positions, const std::string& what) {
  detail::require_rows(skeleton_positions.rows(), skeleton.points.rows(), what, "the skeleton positions",
                       "one per skeleton point");
  for (const SkeletonEdge& e : skeleton.edges) {
    detail::require_index(e.point, skeleton.points.rows(), what, "a skeleton edge has the point");
    detail::require_index(e.vertex, vertices.rows(), what, "a skeleton edge has the vertex");
  }
}
}  // namespace

double skeleton_edge_length_error(const SkeletonEdges& skeleton, const Eigen::MatrixX3d& rest_vertices,
                                  const Eigen::MatrixX3d& vertices, const Eigen::MatrixX3d& skeleton_positions) {
  require_skeleton_positions(skeleton, rest_vertices, skeleton.points, "skeleton_edge_length_error");
  require_skeleton_positions(skeleton, vertices, skeleton_positions, "skeleton_edge_length_error");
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
  require_skeleton_positions(skeleton, vertices, skeleton_positions, "cross_section_areas");
  const Eigen::Index S = skeleton.points.rows();
  Eigen::VectorXd area = Eigen::VectorXd::Zero(S);
  // Edges are grouped by point in fan order; edge_begin (when given) delimits the groups.
  size_t k = 0;
  for (Eigen::Index s = 0; s < S; ++s) {
    const size_t begin = k;
    while (k < skeleton.edges.size() && skeleton.edges[k].point == s) ++k;
    const size_t count = k - begin;
    // A joint point's edges go out over the sphere, not round a cross section: no area.
    const auto at = static_cast<size_t>(s);
    if (at < skeleton.point_joint.size() && skeleton.point_joint[at] >= 0) continue;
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
                    const SolveOptions& solve_options, const Skeleton* skeleton, const SkeletonOptions& skeleton_options,
                    const DeformSteps& steps) {
  if (steps.count < 1 || steps.count > kMaxSteps)
    throw InvalidInput("steps: expected 1 to " + std::to_string(kMaxSteps) + " steps, got " + std::to_string(steps.count));
  detail::require_consistent(constraints, "deform");  // before the set-up, naming the call made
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
  result.warnings = deformer.warnings();
  // A part exported inside-out counts negative in every volume figure (with a skeleton,
  // the correlation's warnings say so; the volume constraint refused it in the Deformer).
  if (!with_skeleton && options.volume == VolumeConstraint::Off)
    if (const std::string text = detail::inside_out_parts_text(mesh); !text.empty())
      result.warnings.push_back(text + " (the report's volume figures take the sum)");
  result.setup_seconds = std::chrono::duration<double>(Clock::now() - start).count();
  result.least_squares_refinements = deformer.least_squares_refinements();
  result.steps = steps.count;
  // Step k solves for k / count of the motions (the whole: the targets themselves),
  // warm-started from step k − 1. Without iterations a warm start returns the shape it
  // is given, so each step is then the initial guess of its own targets: warm-started,
  // the shape stayed at the first step's while the hard-constrained vertices went on to
  // the targets (-n 0 --steps 4 tore the capsule bend: edge error 1.98, 64 folded edges;
  // test RobustCli.StepsWithoutIterationsGiveTheInitialGuessOfTheTargets).
  SolveReport summed;
  double iteration_seconds = 0;  // the steps' iterations alone, as seconds_per_iteration counts them
  SolveOptions step_options = solve_options;
  for (int k = 1; k <= steps.count; ++k) {
    step_options.warm_start = solve_options.warm_start || (k > 1 && solve_options.iterations > 0);
    result.solve = deformer.solve(targets_part_way(constraints, mesh.V, double(k) / steps.count), result.U, step_options);
    summed.iterations += result.solve.iterations;
    summed.rejected_steps += result.solve.rejected_steps;
    summed.extrapolation_trials += result.solve.extrapolation_trials;
    summed.extrapolations += result.solve.extrapolations;
    summed.volume_evaluations += result.solve.volume_evaluations;
    summed.seconds += result.solve.seconds;
    iteration_seconds += result.solve.seconds_per_iteration * result.solve.iterations;
    if (steps.on_step) steps.on_step(k, result.U);
  }
  if (steps.count > 1) {  // the report of the last step, with the work of them all
    result.solve.iterations = summed.iterations;
    result.solve.rejected_steps = summed.rejected_steps;
    result.solve.extrapolation_trials = summed.extrapolation_trials;
    result.solve.extrapolations = summed.extrapolations;
    result.solve.volume_evaluations = summed.volume_evaluations;
    result.solve.seconds = summed.seconds;
    result.solve.seconds_per_iteration = summed.iterations > 0 ? iteration_seconds / summed.iterations : 0;
  }
  result.errors = measure_deformation(mesh, result.U, constraints.vertices, constraints.targets);
  if (!result.errors.volume_defined)
    result.warnings.push_back("the report's volume_rest, volume and volume_error are null: " + volume_problem(mesh));
  if (const FoldedEdges& folded = result.errors.folded; folded.count > 0)
    result.warnings.push_back(std::to_string(folded.count) + " surface edge" + (folded.count == 1 ? "" : "s") +
                              " folded (the two triangles of edge " + std::to_string(folded.first[0]) + "-" +
                              std::to_string(folded.first[1]) + (folded.count == 1 ? "" : ", the first,") +
                              " turned more than 90 degrees further apart than at rest): the surface creases or "
                              "folds over there (a handle moved or turned further than the method follows, a "
                              "handle moved but not turned with its bend, which creases at its edge, or one part "
                              "held by groups that move it apart)");
  // A volume of the other sign: much of the surface is turned inside out, which the fold
  // test cannot see where a whole region turned together (ARAP on a tube of radius 0.01
  // and length 10 bent into a U: its Laplace start mirrored 1,803 of 2,007 rings, the
  // iterations kept them, and 5 folded edges were the only word).
  if (result.errors.volume_defined && result.errors.volume_rest * result.errors.volume < 0) {
    std::ostringstream w;
    w << "the result encloses a volume of the other sign (" << result.errors.volume << ", at rest "
      << result.errors.volume_rest << "): much of the surface is turned inside out, mirrored in the initial guess "
      << "and kept by the iterations; reach the targets in steps (--steps N, as a drag does)"
      << (options.method == Method::Arap ? ", or use -m skeleton-arap, whose skeleton keeps the cross sections" : "");
    result.warnings.push_back(w.str());
  }
  if (result.errors.edge_error > kStretchWarning) {
    std::ostringstream w;
    // (Not lround: beyond 9e16, a handle moved 1e20 away, it overflowed into a negative figure.)
    w << "the surface is stretched: its edges change length by " << std::setprecision(3)
      << 100 * result.errors.edge_error << "% (RMS, the report's edge_error " << result.errors.edge_error << "; more than "
      << std::lround(100 * kStretchWarning)
      << "% gets this warning): the handles are further from the anchors than the shape reaches, or groups "
         "pull one part apart, and the result is stretched, not bent";
    // The constraint puts back what the method lost, along its direction only: where the
    // weights make the method lose much, it distorts (docs/methods.md, Volume constraint).
    if (options.volume != VolumeConstraint::Off)
      w << "; or the volume constraint puts back more volume than the method's weights let it move evenly (a "
           "stiff skeleton, --skeleton-weight, or the least-squares global step: run without --volume to see what "
           "the method alone loses)";
    result.warnings.push_back(w.str());
  }
  if (with_skeleton) {
    result.skeleton_positions = deformer.skeleton_positions();
    result.skeleton_unknowns = deformer.skeleton_unknown_count();
    result.skeleton_edge_error =
        skeleton_edge_length_error(result.skeleton, mesh.V, result.U, result.skeleton_positions);
    result.cross_section_area_error =
        cross_section_area_error(result.skeleton, mesh.V, result.U, result.skeleton_positions);
  }
  if (options.volume != VolumeConstraint::Off) {
    // The constraint holds the volume to round-off; say so when it could not (every
    // vertex constrained, or a target the shape cannot reach along its direction).
    const double target = options.volume_scale * result.errors.volume_rest;
    result.volume_target_error = target != 0 ? std::abs(result.errors.volume - target) / std::abs(target) : 0;
    if (!(result.volume_target_error <= kVolumeTargetTolerance)) {
      std::vector<char> constrained(static_cast<size_t>(mesh.vertex_count()), 0);
      for (int v : constraints.vertices) constrained[static_cast<size_t>(v)] = 1;
      const bool every_vertex_constrained = std::find(constrained.begin(), constrained.end(), 0) == constrained.end();
      std::ostringstream w;
      w << "volume constraint: the volume is " << result.errors.volume << ", " << 100 * result.volume_target_error
        << "% off its target " << target << " (" << options.volume_scale << " x the rest volume)"
        << (every_vertex_constrained ? ": every vertex is constrained, so none can move to hold it"
            : options.volume == VolumeConstraint::PerBone
                ? ": the sum of the bone regions' volumes, of which some are off theirs (per-bone warning)"
                : ": the shape cannot reach it along the constraint's direction");
      result.warnings.push_back(w.str());
    }
  }
  if (options.volume == VolumeConstraint::PerBone) {
    result.volume_regions = deformer.volume_regions();
    result.region_volume_errors = region_volume_errors(result.volume_regions, mesh.V, result.U, mesh.F);
    result.region_volume_target_errors =
        options.volume_scale == 1 ? result.region_volume_errors
                                  : region_volume_errors(result.volume_regions, mesh.V, result.U, mesh.F, options.volume_scale);
    const Eigen::VectorXd rest = region_volumes(result.volume_regions, mesh.V, mesh.F);
    const double total = rest.sum();
    // A region by its bone, and by its number too where the bone has regions in two
    // separate parts of the mesh (volume_regions.h).
    const std::vector<int>& region_bone = result.volume_regions.region_bone;
    const auto region_name = [&](Eigen::Index r) {
      const int bone = region_bone[static_cast<size_t>(r)];
      return std::count(region_bone.begin(), region_bone.end(), bone) > 1
                 ? "region " + std::to_string(r) + " (bone " + std::to_string(bone) + ")"
                 : "bone " + std::to_string(bone);
    };
    // The regions with a volume at rest that end off their target (the others: below),
    // named with their bones, the farthest off first (at most kNamed of them).
    std::vector<Eigen::Index> off_target;
    for (Eigen::Index r = 0; r < rest.size(); ++r)
      if (rest[r] > 0 && !(result.region_volume_target_errors[r] <= kVolumeTargetTolerance)) off_target.push_back(r);
    if (!off_target.empty()) {
      const auto error_of = [&](Eigen::Index r) {  // NaN first
        const double e = result.region_volume_target_errors[r];
        return std::isnan(e) ? std::numeric_limits<double>::infinity() : e;
      };
      std::stable_sort(off_target.begin(), off_target.end(),
                       [&](Eigen::Index a, Eigen::Index b) { return error_of(a) > error_of(b); });
      constexpr size_t kNamed = 5;
      std::ostringstream w;
      w << "per-bone volume: " << off_target.size() << " of " << rest.size()
        << " regions more than 1e-8 off their target:";
      for (size_t k = 0; k < std::min(kNamed, off_target.size()); ++k) {
        const Eigen::Index r = off_target[k];
        w << (k ? "," : "") << " " << region_name(r) << "'s " << 100 * result.region_volume_target_errors[r] << "%";
      }
      if (off_target.size() > kNamed) w << ", ...";
      w << " (their free vertices cannot bring them back along the constraint's directions, as where most of a "
           "region is held, or the handles pull it beyond its reach: hold fewer of its vertices, or use --volume "
           "global; the report's volume_regions)";
      result.warnings.push_back(w.str());
    }
    // Every region is closed (volume_regions.h), and a piece of a solid bounded by one
    // outward surface encloses a positive volume; a region that also owns inward-facing
    // faces (a cavity, an inverted part) can enclose zero or less. It is still held
    // exactly, but it no longer measures a part of the shape.
    // Faces that all point inward make every region negative, as the whole: that is the
    // orientation, said once (each region was called a cavity, at "50%" of the volume).
    const double outward = total < 0 ? -1 : 1;
    if (total < 0)
      result.warnings.push_back("per-bone volume: the mesh's faces point inward (it encloses " + detail::number_text(total) +
                                "), so every region's volume is negative as the whole's; each is held as computed "
                                "(orient the faces outward for volumes that read positive; `skelarap info` tells)");
    for (Eigen::Index r = 0; r < rest.size(); ++r)
      if (!(outward * rest[r] > 0)) {
        std::ostringstream w;
        w << "per-bone volume: region " << r << " (bone " << result.volume_regions.region_bone[static_cast<size_t>(r)]
          << ") encloses " << 100 * rest[r] / total
          << "% of the volume at rest (its faces include inward-facing ones, as of a cavity or an inverted part); it is held as computed, but it does not "
             "measure a part of the shape";
        result.warnings.push_back(w.str());
      }
  }
  return result;
}

std::string deform_report_json(const Mesh& mesh, const DeformOptions& o, const SolveOptions& so, const DeformResult& r) {
  // (null where the rest mesh encloses no volume: the figures would measure nothing)
  const auto volume_figure = [&](double x) { return r.errors.volume_defined ? json(x) : json(nullptr); };
  json j = {{"method", to_string(o.method)},
            {"free_components", to_string(o.free_components)},
            {"vertices", mesh.vertex_count()},
            {"faces", mesh.face_count()},
            {"iterations", r.solve.iterations},
            {"steps", r.steps},
            {"rejected_steps", r.solve.rejected_steps},
            {"converged", r.solve.converged},
            {"setup_seconds", r.setup_seconds},
            {"seconds_per_iteration", r.solve.seconds_per_iteration},
            {"solve_seconds", r.solve.seconds},
            {"volume_rest", volume_figure(r.errors.volume_rest)},
            {"volume", volume_figure(r.errors.volume)},
            {"volume_error", volume_figure(r.errors.volume_error)},
            {"edge_error", r.errors.edge_error},
            {"handle_error", r.errors.handle_error},
            {"folded_edges", r.errors.folded.count},
            {"energy", r.solve.energy},
            {"weights", to_string(o.weighting)},
            {"global_step", to_string(o.global_step)},
            {"least_squares_refinements", r.least_squares_refinements},
            {"constraint_weight", o.constraint_weight},
            {"volume_constraint", to_string(o.volume)},
            {"initial_guess", to_string(o.initial_guess)},
            {"anderson_window", so.anderson_window},
            {"tolerance", so.tolerance},
            {"solver", Deformer::solver_backend()},
            {"threads", max_threads()}};
  if (o.method == Method::SkeletonArap) {
    j["coupling"] = to_string(o.coupling);
    j["skeleton_weight"] = o.skeleton_weight;
    j["fan_normalization"] = o.fan_normalization;
    j["axis_weight"] = o.axis_weight;
    j["poisson_ratio"] = o.coupling == Coupling::TwoWay ? o.poisson_ratio : 0.0;
    j["fan_refresh"] = o.fan_refresh;
    j["spacing"] = r.skeleton.spacing;  // the spacing used (pass it as --spacing to repeat the run)
    j["rays"] = r.skeleton.rays;
    // Axis edges in the energy: none without a weight, and none with one-way coupling.
    j["axis_edges"] = o.axis_weight > 0 && o.coupling == Coupling::TwoWay ? r.skeleton.axis_edges.size() : 0;
    j["skeleton_points"] = r.skeleton.points.rows();
    j["knot_spacing"] = o.knot_spacing;
    j["skeleton_unknowns"] = r.skeleton_unknowns;  // the knots, or every point (DeformOptions::knot_spacing)
    j["joint_points"] = r.skeleton.joint_point_count;
    j["skeleton_edges"] = r.skeleton.edges.size();
    j["skeleton_points_dropped"] = r.skeleton.dropped_points;
    j["skeleton_edge_error"] = r.skeleton_edge_error;
    j["cross_section_area_error"] = r.cross_section_area_error;
  }
  if (o.volume != VolumeConstraint::Off) {
    j["volume_target_error"] = r.volume_target_error;
    j["volume_scale"] = o.volume_scale;
    j["volume_refresh"] = o.volume_refresh;
    j["volume_lag"] = o.volume_lag;
  }
  if (o.volume == VolumeConstraint::PerBone) {
    json regions = json::array();
    for (int k = 0; k < r.volume_regions.count; ++k)
      regions.push_back({{"bone", r.volume_regions.region_bone[k]},
                         {"part_vertex", r.volume_regions.region_part_vertex[k]},
                         {"volume_error", r.region_volume_errors[k]},
                         {"volume_target_error", r.region_volume_target_errors[k]}});
    j["volume_regions"] = regions;
    j["volume_evaluations"] = r.solve.volume_evaluations;  // Newton's, over all steps
  }
  // Warnings name files, whose names need not be UTF-8 (JSON's only encoding).
  if (const auto warnings = r.all_warnings(); !warnings.empty()) j["warnings"] = valid_utf8(warnings);
  return j.dump(2);
}

}  // namespace skelarap
