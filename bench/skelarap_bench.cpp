// Benchmark of ../shared/bench/PROTOCOL.md: the capsule bend on every capsule, for
// every method, in one run. Prints one JSON line per (method, mesh) with the set-up
// time, the time per iteration and the errors after 3, 10 and 100 iterations, plus
// the ratio of each method's time per iteration to plain ARAP's on the same mesh.
//
// With --experiments FILE.json it runs the paper's experiments instead (Table 1 of
// skeleton-volume-arap: volume and edge errors, time per iteration and the skeleton's
// time overhead against plain ARAP in the same run), one JSON line per (model, variant).
// The file lists the models and optionally the variants:
//
//   { "variants": [ { "name": "skeleton-arap", "method": "skeleton-arap", "coupling": "two-way",
//                     "skeleton_weight": 1, "axis_weight": 0, "volume": "off",
//                     "spacing_factor": 1, "rays": 16 }, ... ],          (optional: default set)
//     "models": [ { "name": "cactus", "mesh": "meshes/cactus.off",
//                   "constraints": "cactus.constraints.json",
//                   "skeleton": "cactus.skeleton.json" (or "auto": extracted from the mesh),
//                   "iterations": [3, 10, 100], "table_iterations": 100,
//                   "variants": [...] (optional, replaces the file's) }, ... ] }
//
// Relative paths are looked up beside FILE.json first, then in the shared dir (--shared).
// spacing_factor scales the mean surface edge length (the correlation's default
// spacing); "spacing" gives an absolute spacing instead. The errors are measured first
// (iterations from the LSE start up to each checkpoint); then --timing-rounds rounds of
// --timing-iterations warm-started iterations per variant, interleaved over the variants
// of the model, are timed. Every iteration is timed on its own (the progress callback
// stamps each one); seconds_per_iteration is the fastest of all, the cost of an
// iteration without interference, which is what the ratio to ARAP
// (time_per_iteration_vs_arap, overhead_vs_arap_percent) compares on a shared machine.
// The median and the mean (errors phase only) are reported too, and the ratio of the
// medians (median_time_per_iteration_vs_arap), the steadier one on small models.

#include "bench_main.h"

#include <skelarap/deform.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/skeleton_extraction.h>
#include <skelarap/threads.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <random>
#include <unistd.h>
#include <cmath>
#include <fstream>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <regex>
#include <sys/resource.h>

namespace fs = std::filesystem;
using nlohmann::json;
using namespace skelarap;
using Clock = std::chrono::steady_clock;

namespace {

// Resident memory now (not the peak), from /proc/self/statm.
double current_rss_mb() {
  std::ifstream statm("/proc/self/statm");
  long pages_total = 0, pages_resident = 0;
  statm >> pages_total >> pages_resident;
  return pages_resident * (sysconf(_SC_PAGESIZE) / 1024.0) / 1024.0;
}

double peak_rss_mb();

/// The protocol capsule's axis split at z = 3 into two bones: the issue's asymmetric
/// split for the per-bone volume constraint. Every protocol line reports the volume
/// change of its two regions, so the global constraint's shift of volume between them
/// shows.
const char* const two_bone_capsule_skeleton = R"({"joints":[[0,0,0],[0,0,3],[0,0,8]],"bones":[[0,1],[1,2]]})";

// A deformer with the volume constraint, its constraints set (the interactive modes).
Deformer volume_deformer(const Mesh& mesh, Method method, const SkeletonEdges& skeleton, const ResolvedConstraints& c,
                         VolumeConstraint volume = VolumeConstraint::Global) {
  DeformOptions o;
  o.method = method;
  o.volume = volume;
  Deformer d(mesh, o, &skeleton);
  d.set_constraints(c.vertices);
  return d;
}

// The targets with every moved group's vertices at their rest position + offset.
void drag_handles(const ConstraintSet& set, const ResolvedConstraints& c, const Eigen::MatrixX3d& rest,
                  const Eigen::RowVector3d& offset, Eigen::MatrixX3d& targets) {
  for (size_t k = 0; k < c.vertices.size(); ++k)
    if (set.groups[c.group[k]].motion) targets.row(static_cast<Eigen::Index>(k)) = rest.row(static_cast<Eigen::Index>(k)) + offset;
}

// A long interactive session: the handle follows a seeded random path, 3 warm-started
// skeleton-ARAP iterations per frame (with the volume constraint), as the editor does.
// Memory must not grow between the start and the end.
int run_soak(const std::string& shared, int frames) {
  const Mesh mesh = read_mesh(fs::path(shared) / "meshes" / "cactus.off").mesh;
  const fs::path data = fs::path(SKELARAP_SOURCE_DIR) / "data";
  const ConstraintSet set = read_constraints(data / "cactus.constraints.json");
  const ResolvedConstraints c = resolve_constraints(set, mesh.V);
  const SkeletonEdges skeleton = correlate_skeleton(mesh, read_skeleton(data / "cactus_trunk.skeleton.json"));
  Deformer d = volume_deformer(mesh, Method::SkeletonArap, skeleton, c);
  Eigen::MatrixX3d U, targets = c.targets;
  SolveOptions so;
  so.iterations = 3;
  so.final_energy = false;
  std::mt19937 rng(7);
  std::normal_distribution<double> step(0.0, 0.002);
  Eigen::RowVector3d offset = Eigen::RowVector3d::Zero();
  double rss_start = 0, peak_start = 0, worst_handle = 0;
  const auto start = Clock::now();
  for (int frame = 0; frame < frames; ++frame) {
    offset += Eigen::RowVector3d(step(rng), step(rng), step(rng));
    drag_handles(set, c, c.targets, offset, targets);  // the handles wander; the anchors stay
    const SolveReport r = d.solve(targets, U, so);
    so.warm_start = true;
    worst_handle = std::max(worst_handle, r.handle_error);
    if (!U.allFinite()) {
      std::cerr << "error: non-finite result at frame " << frame << std::endl;
      return 1;
    }
    if (frame == 99) {  // after the warm-up frames: buffers allocated, caches filled
      rss_start = current_rss_mb();
      peak_start = peak_rss_mb();
    }
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  json line = {{"soak_frames", frames}, {"mesh", "cactus.off"}, {"method", "skeleton-arap+volume"},
               {"iterations_per_frame", so.iterations}, {"seconds_per_frame", seconds / frames},
               {"rss_mb_at_frame_100", rss_start}, {"rss_mb_at_end", current_rss_mb()},
               {"peak_rss_mb_at_frame_100", peak_start}, {"peak_rss_mb_at_end", peak_rss_mb()},
               {"max_handle_error", worst_handle},
               {"volume_error_at_end", volume_error(signed_volume(mesh.V, mesh.F), signed_volume(U, mesh.F))}};
  std::cout << line.dump() << std::endl;
  return 0;
}

// Random drags under the volume constraint: each drag translates the handles by a seeded
// random vector of up to half the bounding-box diagonal, then runs 10 warm-started
// iterations. Reports how many results were finite and the worst volume and handle errors.
int run_drags(const std::string& shared, int drags) {
  const fs::path data = fs::path(SKELARAP_SOURCE_DIR) / "data";
  struct Model {
    std::string name;
    fs::path mesh, constraints, skeleton;
    Skeleton bones;  // for the per-bone constraint: a skeleton with several bones
  };
  const std::vector<Model> models = {
      {"capsule_4034", fs::path(shared) / "bench/meshes/capsule_4034.off", fs::path(shared) / "bench/capsule_bend.constraints.json",
       fs::path(shared) / "bench/capsule.skeleton.json", parse_skeleton(two_bone_capsule_skeleton)},
      {"cactus", fs::path(shared) / "meshes/cactus.off", data / "cactus.constraints.json", data / "cactus_trunk.skeleton.json",
       read_skeleton(data / "cactus.skeleton.json")}};
  for (const Model& model : models) {
    const Mesh mesh = read_mesh(model.mesh).mesh;
    const ConstraintSet set = read_constraints(model.constraints);
    const ResolvedConstraints c = resolve_constraints(set, mesh.V);
    const SkeletonEdges skeleton = correlate_skeleton(mesh, read_skeleton(model.skeleton));
    const SkeletonEdges bones = correlate_skeleton(mesh, model.bones);
    const double rest_volume = signed_volume(mesh.V, mesh.F), diagonal = bounding_box_diagonal(mesh.V);
    Eigen::MatrixX3d rest_positions(c.vertices.size(), 3);  // of the constrained vertices
    for (size_t k = 0; k < c.vertices.size(); ++k) rest_positions.row(static_cast<Eigen::Index>(k)) = mesh.V.row(c.vertices[k]);
    struct Case {
      Method method;
      VolumeConstraint volume;
    };
    for (const Case& run : {Case{Method::Arap, VolumeConstraint::Global}, Case{Method::SkeletonArap, VolumeConstraint::Global},
                            Case{Method::SkeletonArap, VolumeConstraint::PerBone}}) {
      const Method method = run.method;
      const bool per_bone = run.volume == VolumeConstraint::PerBone;
      Deformer d = volume_deformer(mesh, method, per_bone ? bones : skeleton, c, run.volume);
      double worst_region = 0;
      Eigen::MatrixX3d U, targets = c.targets;
      SolveOptions so;
      so.iterations = 10;
      so.final_energy = false;
      std::mt19937 rng(1234);
      std::normal_distribution<double> gauss;
      std::uniform_real_distribution<double> uniform(0, 1);
      int finite = 0;
      double worst_volume = 0, worst_handle = 0;
      const auto start = Clock::now();
      for (int drag = 0; drag < drags; ++drag) {
        Eigen::RowVector3d t(gauss(rng), gauss(rng), gauss(rng));
        t *= 0.5 * diagonal * uniform(rng) / std::max(1e-300, t.norm());
        drag_handles(set, c, rest_positions, t, targets);
        try {
          const SolveReport r = d.solve(targets, U, so);
          so.warm_start = true;
          if (!U.allFinite()) continue;
          ++finite;
          worst_handle = std::max(worst_handle, r.handle_error / diagonal);
          worst_volume = std::max(worst_volume, volume_error(rest_volume, signed_volume(U, mesh.F)));
          if (per_bone) worst_region = std::max(worst_region, region_volume_errors(d.volume_regions(), mesh.V, U, mesh.F).maxCoeff());
        } catch (const Error& e) {
          std::cerr << model.name << " drag " << drag << ": " << e.what() << std::endl;
          so.warm_start = false;
        }
      }
      json line = {{"drags", drags}, {"mesh", model.name}, {"method", to_string(method) + (per_bone ? "+per-bone" : "+volume")},
                         {"iterations_per_drag", so.iterations}, {"finite", finite},
                         {"max_volume_error", worst_volume}, {"max_handle_error_over_diagonal", worst_handle},
                         {"seconds", std::chrono::duration<double>(Clock::now() - start).count()}};
      if (per_bone) {
        line["regions"] = d.volume_regions().count;
        line["max_region_volume_error"] = worst_region;
      }
      std::cout << line.dump() << std::endl;
    }
  }
  return 0;
}

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss / 1024.0;
}

struct Variant {
  std::string name;
  DeformOptions options;
  bool two_bone = false;  // use the skeleton split at z = 3 (the per-bone volume variant)
  int anderson = SolveOptions{}.anderson_window;
};

/// The solves' phase times (SolveReport's), summed over their iterations.
struct PhaseSeconds {
  double local = 0, rhs = 0, global = 0, solve = 0;
  void add(const SolveReport& r) {
    local += r.local_seconds_per_iteration * r.iterations;
    rhs += r.rhs_seconds_per_iteration * r.iterations;
    global += r.global_seconds_per_iteration * r.iterations;
    solve += r.solve_seconds_per_iteration * r.iterations;
  }
  json per_iteration(int iterations) const {
    return {{"local", local / iterations}, {"rhs", rhs / iterations}, {"global", global / iterations}, {"solve", solve / iterations}};
  }
};

/// One protocol variant on one capsule: its deformer and state stay alive for the
/// timing rounds after the error checkpoints.
/// The errors of a solve of n iterations from the initial guess, for each checkpoint
/// between the first and the last: what `skelarap deform -n N` gives. The checkpoints
/// themselves are one warm-started chain (3, then 7 more, ...), which since session 34
/// continues Anderson's history (SolveOptions::warm_start): the two agree, a check of
/// that; until then the chain restarted the history at each checkpoint. Without
/// Anderson both are the same and this is skipped.
json single_solve_errors(Deformer& d, const Mesh& mesh, const ResolvedConstraints& c, int anderson,
                         const std::vector<int>& checkpoints) {
  json out = json::object();
  if (anderson <= 0) return out;
  for (size_t k = 1; k + 1 < checkpoints.size(); ++k) {
    SolveOptions so;
    so.final_energy = false;
    so.iterations = checkpoints[k];
    so.anderson_window = anderson;
    Eigen::MatrixX3d U;
    d.solve(c.targets, U, so);
    const DeformationErrors e = measure_deformation(mesh, U, c.vertices, c.targets);
    out[std::to_string(checkpoints[k])] = {{"volume_error", e.volume_error}, {"edge_error", e.edge_error}};
  }
  return out;
}

struct ProtocolRun {
  json line;
  std::unique_ptr<SkeletonEdges> skeleton_edges = std::make_unique<SkeletonEdges>();
  std::unique_ptr<Deformer> deformer;
  Eigen::MatrixX3d U;
  std::vector<double> round_seconds;  // seconds per iteration of each timing round
  std::vector<double> round_local, round_rhs, round_global, round_solve;  // their phases, per iteration
  int round_rejected_steps = 0;       // Anderson steps rejected in the timing rounds (each costs a local step)
  long round_volume_evaluations = 0;  // per-bone: Newton's evaluations of the region volumes in them
};

ProtocolRun run(const Mesh& mesh, const ResolvedConstraints& c, const Skeleton& skeleton, const Variant& v,
                const std::vector<int>& checkpoints, const VolumeRegions* split = nullptr) {
  ProtocolRun result;
  const auto start = Clock::now();
  SkeletonEdges& skeleton_edges = *result.skeleton_edges;
  const bool with_skeleton = v.options.method == Method::SkeletonArap;
  if (with_skeleton) skeleton_edges = correlate_skeleton(mesh, skeleton);
  result.deformer = std::make_unique<Deformer>(mesh, v.options, with_skeleton ? &skeleton_edges : nullptr);
  Deformer& d = *result.deformer;
  d.set_constraints(c.vertices);
  const double setup = std::chrono::duration<double>(Clock::now() - start).count();
  // A new constraint set on the same deformer (the editor's case): the fill-reducing
  // order of the first is reused, so only the symbolic and numeric factorization run.
  const auto again = Clock::now();
  d.set_constraints(c.vertices);
  const double constraint_change = std::chrono::duration<double>(Clock::now() - again).count();

  json line = {{"method", v.name}, {"vertices", mesh.vertex_count()}, {"faces", mesh.face_count()},
               {"setup_seconds", setup}, {"constraint_change_seconds", constraint_change},
               {"factor_nonzeros", d.factor_nonzeros()}, {"solve_parts", d.solve_parts()}, {"solve_part_entries", d.solve_part_entries()}, {"solver", Deformer::solver_backend()},
               {"threads", max_threads()}};
  if (with_skeleton) {
    line["skeleton_points"] = skeleton_edges.points.rows();
    line["skeleton_unknowns"] = d.skeleton_unknown_count();
    line["knot_spacing"] = v.options.knot_spacing;
    line["skeleton_edges"] = skeleton_edges.edges.size();
  }
  Eigen::MatrixX3d U;
  SolveOptions so;
  so.final_energy = false;
  so.anderson_window = v.anderson;
  line["anderson"] = v.anderson;
  if (v.options.method != Method::Lse) line["single_solve"] = single_solve_errors(d, mesh, c, v.anderson, checkpoints);
  int done = 0;
  double iteration_seconds = 0;
  PhaseSeconds phases;
  json after = json::object();
  for (int checkpoint : checkpoints) {
    if (v.options.method == Method::Lse && done > 0) break;
    so.iterations = checkpoint - done;
    so.warm_start = done > 0;
    const SolveReport r = d.solve(c.targets, U, so);
    iteration_seconds += r.seconds_per_iteration * r.iterations;
    phases.add(r);
    done = checkpoint;
    const DeformationErrors e = measure_deformation(mesh, U, c.vertices, c.targets);
    json at = {{"volume_error", e.volume_error}, {"edge_error", e.edge_error}, {"handle_error", e.handle_error},
               {"folded_edges", e.folded.count}};
    if (with_skeleton) {
      at["skeleton_edge_error"] = skeleton_edge_length_error(skeleton_edges, mesh.V, U, d.skeleton_positions());
      at["cross_section_area_error"] = cross_section_area_error(skeleton_edges, mesh.V, U, d.skeleton_positions());
    }
    if (split) {
      const Eigen::VectorXd region_errors = region_volume_errors(*split, mesh.V, U, mesh.F, v.options.volume_scale);
      at["region_volume_errors"] = std::vector<double>(region_errors.data(), region_errors.data() + region_errors.size());
    }
    after[v.options.method == Method::Lse ? "0" : std::to_string(checkpoint)] = at;
  }
  line["seconds_per_iteration"] = v.options.method == Method::Lse ? 0.0 : iteration_seconds / done;
  if (v.options.method != Method::Lse && done > 0)
    line["phase_seconds_per_iteration"] = phases.per_iteration(done);
  line["after"] = after;
  result.line = std::move(line);
  result.U = std::move(U);
  return result;
}


// ---- --experiments -------------------------------------------------------------

struct ExperimentVariant {
  std::string name;
  DeformOptions options;
  SkeletonOptions skeleton;
  int anderson = SolveOptions{}.anderson_window;  ///< Anderson window of the solves (0: plain local-global)
};

double mean_edge_length(const Mesh& mesh) {
  const std::vector<Edge> edges = unique_edges(mesh.F);
  double sum = 0;
  for (const Edge& e : edges) sum += (mesh.V.row(e[0]) - mesh.V.row(e[1])).norm();
  return edges.empty() ? 0 : sum / static_cast<double>(edges.size());
}

ExperimentVariant parse_variant(const json& j) {
  static const std::vector<std::string> keys = {"name", "method", "coupling", "skeleton_weight", "fan_normalization", "axis_weight",
                                                "poisson_ratio", "fan_refresh", "volume", "volume_scale", "volume_refresh", "volume_lag", "spacing", "spacing_factor", "rays",
                                                "joint_points", "initial_guess", "anderson", "knot_spacing"};
  for (const auto& [k, value] : j.items())
    if (std::find(keys.begin(), keys.end(), k) == keys.end()) throw InvalidInput("experiments: unknown variant key \"" + k + "\"");
  ExperimentVariant v;
  v.options.method = parse_method(j.at("method").get<std::string>());
  v.name = j.value("name", to_string(v.options.method));
  if (j.contains("coupling")) v.options.coupling = parse_coupling(j["coupling"].get<std::string>());
  v.options.skeleton_weight = j.value("skeleton_weight", v.options.skeleton_weight);
  v.options.fan_normalization = j.value("fan_normalization", v.options.fan_normalization);
  v.options.axis_weight = j.value("axis_weight", v.options.axis_weight);
  v.options.poisson_ratio = j.value("poisson_ratio", v.options.poisson_ratio);
  v.options.fan_refresh = j.value("fan_refresh", v.options.fan_refresh);
  v.options.knot_spacing = j.value("knot_spacing", v.options.knot_spacing);
  if (j.contains("volume")) v.options.volume = parse_volume_constraint(j["volume"].get<std::string>());
  v.options.volume_scale = j.value("volume_scale", v.options.volume_scale);
  v.options.volume_refresh = j.value("volume_refresh", v.options.volume_refresh);
  v.options.volume_lag = j.value("volume_lag", v.options.volume_lag);
  if (j.contains("initial_guess")) v.options.initial_guess = parse_initial_guess(j["initial_guess"].get<std::string>());
  v.skeleton.spacing = j.value("spacing", 0.0);
  v.skeleton.spacing_factor = j.value("spacing_factor", SkeletonOptions{}.spacing_factor);
  v.skeleton.rays = j.value("rays", v.skeleton.rays);
  v.skeleton.joint_points = j.value("joint_points", v.skeleton.joint_points);
  v.anderson = j.value("anderson", SolveOptions{}.anderson_window);
  return v;
}

/// The default variants: the paper's three methods, the paper's literal one-way
/// coupling, and the additions beyond the paper (exact volume, axis edges, and every
/// skeleton point its own unknown against the default knots).
json default_variants() {
  return json::parse(R"([
    {"name": "lse", "method": "lse"},
    {"name": "arap", "method": "arap"},
    {"name": "arap+volume", "method": "arap", "volume": "global"},
    {"name": "skeleton-arap-one-way", "method": "skeleton-arap", "coupling": "one-way"},
    {"name": "skeleton-arap", "method": "skeleton-arap", "coupling": "two-way"},
    {"name": "skeleton-arap-all-points", "method": "skeleton-arap", "coupling": "two-way", "knot_spacing": 0},
    {"name": "skeleton-arap-nu0", "method": "skeleton-arap", "coupling": "two-way", "poisson_ratio": 0},
    {"name": "skeleton-arap+axis10", "method": "skeleton-arap", "coupling": "two-way", "axis_weight": 10},
    {"name": "skeleton-arap+volume", "method": "skeleton-arap", "coupling": "two-way", "volume": "global"},
    {"name": "skeleton-arap+per-bone", "method": "skeleton-arap", "coupling": "two-way", "volume": "per-bone"},
    {"name": "arap-plain", "method": "arap", "anderson": 0},
    {"name": "skeleton-arap-plain", "method": "skeleton-arap", "coupling": "two-way", "anderson": 0}
  ])");
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/// One variant of one model: the errors phase runs at once; the timing rounds later,
/// interleaved with the other variants of the model.
struct ExperimentRun {
  json line;
  std::unique_ptr<SkeletonEdges> skeleton_edges;
  std::unique_ptr<Deformer> deformer;
  Eigen::MatrixX3d U;
  std::vector<double> per_iteration;  // single-iteration wall times
  bool lse = false;
  int anderson = 0;

  /// Runs `iterations` warm-started iterations (or from the LSE start when `warm` is
  /// false) and records the wall time of each.
  SolveReport iterate(const ResolvedConstraints& c, int iterations, bool warm) {
    Clock::time_point last{};
    bool have_last = false;  // a stamp interval spans one whole iteration only inside a solve
    SolveOptions so;
    so.final_energy = false;
    so.iterations = iterations;
    so.warm_start = warm;
    so.anderson_window = anderson;
    so.progress = [&](int, double) {
      const auto now = Clock::now();
      if (have_last) per_iteration.push_back(std::chrono::duration<double>(now - last).count());
      last = now;
      have_last = true;
    };
    return deformer->solve(c.targets, U, so);
  }
};

/// The bone regions of a model's skeleton (volume_regions.h, from the correlation with
/// the default options), the same for every variant, so that the volume change of
/// ARAP and of each skeleton variant can be split by region: where the volume goes.
/// None when the model has no skeleton, the mesh is not closed, or only one region.
struct ModelRegions {
  VolumeRegions regions;
  Eigen::VectorXd rest;  // each region's rest volume
};
std::optional<ModelRegions> model_regions(const Mesh& mesh, const Skeleton* skeleton) {
  if (!skeleton || skeleton->bones.size() < 2) return std::nullopt;
  try {
    VolumeRegions regions = bone_volume_regions(mesh, correlate_skeleton(mesh, *skeleton));
    if (regions.count < 2) return std::nullopt;
    Eigen::VectorXd rest = region_volumes(regions, mesh.V, mesh.F);
    return ModelRegions{std::move(regions), std::move(rest)};
  } catch (const MeshError&) {
    return std::nullopt;
  }
}

ExperimentRun run_experiment(const Mesh& mesh, const ResolvedConstraints& c, const Skeleton* skeleton,
                             const ExperimentVariant& v, const std::vector<int>& checkpoints, double edge_length,
                             const ModelRegions* regions = nullptr) {
  ExperimentRun run;
  const bool with_skeleton = v.options.method == Method::SkeletonArap;
  run.lse = v.options.method == Method::Lse;
  run.anderson = v.anderson;
  if (with_skeleton && !skeleton) throw InvalidInput("variant " + v.name + " needs a skeleton");
  const auto start = Clock::now();
  run.skeleton_edges = std::make_unique<SkeletonEdges>();
  const SkeletonEdges& skeleton_edges = *run.skeleton_edges;
  if (with_skeleton) *run.skeleton_edges = correlate_skeleton(mesh, *skeleton, v.skeleton);
  run.deformer = std::make_unique<Deformer>(mesh, v.options, with_skeleton ? run.skeleton_edges.get() : nullptr);
  Deformer& d = *run.deformer;
  d.set_constraints(c.vertices);
  const double setup = std::chrono::duration<double>(Clock::now() - start).count();

  json line = {{"variant", v.name},
               {"method", to_string(v.options.method)},
               {"vertices", mesh.vertex_count()},
               {"faces", mesh.face_count()},
               {"setup_seconds", setup},
               {"factorization_seconds", d.factorization_seconds()},
               {"factor_nonzeros", d.factor_nonzeros()}, {"solve_parts", d.solve_parts()}, {"solve_part_entries", d.solve_part_entries()},
               {"threads", max_threads()}};
  if (!run.lse) {
    line["volume"] = to_string(v.options.volume);
    line["anderson"] = v.anderson;
  }
  if (with_skeleton) {
    line["coupling"] = to_string(v.options.coupling);
    line["skeleton_weight"] = v.options.skeleton_weight;
    line["fan_normalization"] = v.options.fan_normalization;
    line["axis_weight"] = v.options.axis_weight;
    line["poisson_ratio"] = v.options.poisson_ratio;
    line["fan_refresh"] = v.options.fan_refresh;
    line["knot_spacing"] = v.options.knot_spacing;
    line["skeleton_unknowns"] = d.skeleton_unknown_count();
    line["spacing"] = skeleton_edges.spacing;
    line["spacing_vs_mean_edge"] = edge_length > 0 ? skeleton_edges.spacing / edge_length : 0.0;
    line["rays"] = v.skeleton.rays;
    line["skeleton_points"] = skeleton_edges.points.rows();
    line["skeleton_edges"] = skeleton_edges.edges.size();
    line["skeleton_points_dropped"] = skeleton_edges.dropped_points;
    if (!skeleton_edges.warnings.empty()) line["skeleton_warnings"] = skeleton_edges.warnings;
  }
  if (!run.lse) line["single_solve"] = single_solve_errors(d, mesh, c, run.anderson, checkpoints);
  int done = 0;
  double iteration_seconds = 0;
  PhaseSeconds phases;
  json after = json::object();
  for (int checkpoint : checkpoints) {
    if (run.lse && done > 0) break;
    const SolveReport r = run.iterate(c, checkpoint - done, done > 0);
    iteration_seconds += r.seconds_per_iteration * r.iterations;
    phases.add(r);
    done = checkpoint;
    const DeformationErrors e = measure_deformation(mesh, run.U, c.vertices, c.targets);
    json at = {{"volume_error", e.volume_error}, {"signed_volume_change", (e.volume - e.volume_rest) / e.volume_rest},
               {"edge_error", e.edge_error}, {"handle_error", e.handle_error}, {"folded_edges", e.folded.count}};
    if (with_skeleton) at["skeleton_edge_error"] = skeleton_edge_length_error(skeleton_edges, mesh.V, run.U, d.skeleton_positions());
    if (regions) {
      // Per bone region: the signed change as a fraction of the whole rest volume (they
      // add up to signed_volume_change), and relative to the region's own rest volume.
      const Eigen::VectorXd& rest = regions->rest;
      const Eigen::VectorXd now = region_volumes(regions->regions, run.U, mesh.F);
      const Eigen::VectorXd share = (now - rest) / rest.sum(), own = (now - rest).cwiseQuotient(rest);
      at["region_volume_change"] = std::vector<double>(share.data(), share.data() + share.size());
      at["region_volume_change_own"] = std::vector<double>(own.data(), own.data() + own.size());
    }
    if (v.options.volume == VolumeConstraint::PerBone)
      at["region_volume_error_max"] =
          region_volume_errors(d.volume_regions(), mesh.V, run.U, mesh.F, v.options.volume_scale).maxCoeff();
    after[run.lse ? "0" : std::to_string(checkpoint)] = at;
  }
  line["mean_seconds_per_iteration"] = run.lse || done == 0 ? 0.0 : iteration_seconds / done;
  if (!run.lse && done > 0)
    line["phase_seconds_per_iteration"] = phases.per_iteration(done);
  line["after"] = after;
  run.line = std::move(line);
  return run;
}

/// Adds the timing figures from all the iterations timed (errors phase + rounds).
void finish_timing(ExperimentRun& run) {
  const std::vector<double>& t = run.per_iteration;
  run.line["median_seconds_per_iteration"] = run.lse ? 0.0 : median(t);
  run.line["seconds_per_iteration"] = run.lse || t.empty() ? 0.0 : *std::min_element(t.begin(), t.end());
  run.line["timed_iterations"] = run.lse ? 0 : t.size();
}

json read_spec(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw IoError("cannot read " + file.string());
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    throw InvalidInput(file.string() + ": " + e.what());
  }
}

/// Calls visit(model, mesh, constraints, skeleton or null, skeleton file) for every
/// model of the experiments file (or those named in only_models). A relative path is
/// looked up first beside the experiments file, then in the shared dir.
template <class Visit>
void for_each_model(const fs::path& file, const json& spec, const fs::path& shared, const std::vector<std::string>& only_models,
                    const Visit& visit) {
  const fs::path base = file.parent_path();
  auto resolve = [&](const std::string& p) {
    if (fs::path(p).is_absolute()) return fs::path(p);
    if (fs::exists(base / p)) return base / p;
    return shared / p;
  };
  for (const json& model : spec.at("models")) {
    const std::string name = model.at("name");
    if (!only_models.empty() && std::find(only_models.begin(), only_models.end(), name) == only_models.end()) continue;
    const fs::path constraints_path = resolve(model.at("constraints"));
    Mesh mesh = read_mesh(resolve(model.at("mesh"))).mesh;
    // "subdivide": n refines the mesh n times by midpoint subdivision (1 -> 4 planar
    // triangles: the same surface and volume; the constraint boxes select the new
    // vertices inside them too, and the skeleton is the same).
    const int subdivisions = model.value("subdivide", 0);
    if (subdivisions < 0 || subdivisions > 4) throw InvalidInput("experiments: model " + name + ": subdivide must be in [0, 4]");
    for (int k = 0; k < subdivisions; ++k) mesh = subdivide_midpoint(mesh);
    const ResolvedConstraints c = resolve_constraints(read_constraints(constraints_path), mesh.V, constraints_path.string());
    std::optional<Skeleton> skeleton;
    const std::string skeleton_file = model.value("skeleton", "");
    // "auto": the skeleton extracted from the (subdivided) mesh, as `-s auto` does.
    if (skeleton_file == "auto") skeleton = extract_skeleton(mesh);
    else if (!skeleton_file.empty()) skeleton = read_skeleton(resolve(skeleton_file));
    visit(model, mesh, c, skeleton ? &*skeleton : nullptr, skeleton_file);
  }
}

int run_experiments(const fs::path& file, const fs::path& shared, const std::vector<std::string>& only_models,
                    const std::vector<std::string>& only_variants, int timing_rounds, int timing_iterations) {
  const json spec = read_spec(file);
  const json file_variants = spec.contains("variants") ? spec["variants"] : default_variants();
  for_each_model(file, spec, shared, only_models, [&](const json& model, const Mesh& mesh, const ResolvedConstraints& c,
                                                      const Skeleton* skeleton, const std::string& skeleton_file) {
    const std::string name = model.at("name");
    std::vector<int> checkpoints = model.value("iterations", std::vector<int>{3, 10, 100});
    const int table_iterations = model.value("table_iterations", checkpoints.back());
    if (std::find(checkpoints.begin(), checkpoints.end(), table_iterations) == checkpoints.end())
      checkpoints.push_back(table_iterations);
    std::sort(checkpoints.begin(), checkpoints.end());
    checkpoints.erase(std::unique(checkpoints.begin(), checkpoints.end()), checkpoints.end());
    const double edge_length = mean_edge_length(mesh);
    const json& variants = model.contains("variants") ? model["variants"] : file_variants;
    const std::optional<ModelRegions> regions = model_regions(mesh, skeleton);
    json region_head;
    if (regions) {
      const Eigen::VectorXd rest = regions->rest / signed_volume(mesh.V, mesh.F);
      std::vector<int> faces(static_cast<size_t>(regions->regions.count), 0);
      for (int r : regions->regions.face_region) ++faces[r];
      region_head = {{"bones", regions->regions.region_bone},
                     {"faces", faces},
                     {"rest_volume_fraction", std::vector<double>(rest.data(), rest.data() + rest.size())}};
    }
    std::vector<ExperimentRun> runs;
    for (const json& vj : variants) {
      const ExperimentVariant v = parse_variant(vj);
      if (!only_variants.empty() && std::find(only_variants.begin(), only_variants.end(), v.name) == only_variants.end())
        continue;
      if (v.options.method == Method::SkeletonArap && !skeleton) continue;
      runs.push_back(run_experiment(mesh, c, skeleton, v, checkpoints, edge_length, regions ? &*regions : nullptr));
      json& line = runs.back().line;
      json head = {{"experiment", name}, {"mesh", model.at("mesh")}, {"constraints", model.at("constraints")},
                   {"table_iterations", table_iterations}, {"mean_edge_length", edge_length}};
      if (model.contains("subdivide")) head["subdivide"] = model["subdivide"];
      if (regions) head["volume_regions"] = region_head;
      head.update(line);
      line = std::move(head);
      if (v.options.method == Method::SkeletonArap) line["skeleton"] = skeleton_file;
    }
    // Timing rounds, interleaved over the variants so that a change of the machine's
    // load hits them all alike.
    for (int round = 0; round < timing_rounds; ++round)
      for (ExperimentRun& run : runs)
        if (!run.lse) run.iterate(c, timing_iterations, true);
    double arap_time = 0, arap_median = 0;
    for (ExperimentRun& run : runs) {
      finish_timing(run);
      if (run.line["variant"] == "arap") {
        arap_time = run.line["seconds_per_iteration"];
        arap_median = run.line["median_seconds_per_iteration"];
      }
    }
    for (ExperimentRun& run : runs) {
      json& line = run.line;
      if (arap_time > 0 && !run.lse && line["variant"] != "arap") {
        const double ratio = line["seconds_per_iteration"].get<double>() / arap_time;
        line["time_per_iteration_vs_arap"] = ratio;
        line["overhead_vs_arap_percent"] = 100 * (ratio - 1);
        // The same with the medians. On a small model the fastest iteration can be an
        // outlier: on the 2,400-vertex horse (192 timed iterations each, two cores)
        // ARAP's fastest was 0.111-0.119 ms in some runs and 0.142 in others, plain
        // ARAP's 0.081-0.084 or 0.136-0.137, their medians 0.162-0.166 and 0.138-0.148
        // in all five runs; skeleton-ARAP's ratio came out 0.98-1.37 from the fastest,
        // 1.09-1.16 from the medians.
        if (arap_median > 0) line["median_time_per_iteration_vs_arap"] = line["median_seconds_per_iteration"].get<double>() / arap_median;
      }
      line["timing_rounds"] = timing_rounds;
      line["peak_rss_mb"] = peak_rss_mb();
      std::cout << line.dump() << std::endl;
    }
  });
  return 0;
}

// ---- --convergence ---------------------------------------------------------------

/// Iterations (and wall time) the plain and the Anderson-accelerated local-global
/// schemes need to come within `relative` of the converged energy E*, the lower of the
/// two final energies after up to `cap` iterations each (ARAP is not convex: the two
/// may end in different minima, so both finals are reported).
int run_convergence(const fs::path& file, const fs::path& shared, const std::vector<std::string>& only_models,
                    const std::vector<std::string>& only_variants, int window, int cap, double relative) {
  const json spec = read_spec(file);
  // The file's variants if it lists any, else the four the convergence table compares.
  const json variants = spec.contains("variants") ? spec["variants"]
                                                  : json::parse(R"([{"name": "arap", "method": "arap"},
                                        {"name": "skeleton-arap", "method": "skeleton-arap"},
                                        {"name": "arap+volume", "method": "arap", "volume": "global"},
                                        {"name": "skeleton-arap+volume", "method": "skeleton-arap", "volume": "global"}])");
  for_each_model(file, spec, shared, only_models, [&](const json& model, const Mesh& mesh, const ResolvedConstraints& c,
                                                      const Skeleton* skeleton, const std::string&) {
    for (const json& vj : variants) {
      const ExperimentVariant v = parse_variant(vj);
      if (!only_variants.empty() && std::find(only_variants.begin(), only_variants.end(), v.name) == only_variants.end())
        continue;
      if (v.options.method == Method::SkeletonArap && !skeleton) continue;
      SkeletonEdges edges;
      if (v.options.method == Method::SkeletonArap) edges = correlate_skeleton(mesh, *skeleton);
      Deformer d(mesh, v.options, v.options.method == Method::SkeletonArap ? &edges : nullptr);
      d.set_constraints(c.vertices);
      struct Trace {
        std::vector<double> energy, seconds;  // before each iteration, since the start
        int rejected = 0, trials = 0, jumps = 0;
      };
      auto trace = [&](int anderson) {
        Trace t;
        SolveOptions so;
        so.iterations = cap;
        so.tolerance = 1e-15;
        so.anderson_window = anderson;
        const auto start = Clock::now();
        so.progress = [&](int, double e) {
          t.energy.push_back(e);
          t.seconds.push_back(std::chrono::duration<double>(Clock::now() - start).count());
        };
        Eigen::MatrixX3d U;
        const SolveReport r = d.solve(c.targets, U, so);
        t.rejected = r.rejected_steps;
        t.trials = r.extrapolation_trials;
        t.jumps = r.extrapolations;
        return t;
      };
      const Trace plain = trace(0), accelerated = trace(window);
      // E* is the lower final energy. A trace reaches it where it comes within
      // `relative` of E* and stays there: with fan scales (DeformOptions::poisson_ratio)
      // the energy is refreshed every few steps and may dip below E* before a refresh
      // lifts it; without them the traces are monotone and this is the first such step.
      const double best = std::min(plain.energy.back(), accelerated.energy.back());
      auto reached = [&](const Trace& t) -> json {
        size_t k = t.energy.size();
        while (k > 0 && std::abs(t.energy[k - 1] - best) <= relative * best) --k;
        if (k == t.energy.size()) return {{"iterations", nullptr}, {"seconds", nullptr}};
        return {{"iterations", k}, {"seconds", t.seconds[k]}};
      };
      json line = {{"experiment", model.at("name")},  {"variant", v.name},
                   {"vertices", mesh.vertex_count()}, {"anderson_window", window},
                   {"relative", relative},            {"cap", cap},
                   {"converged_energy", best},        {"plain", reached(plain)},
                   {"anderson", reached(accelerated)}};
      line["plain"]["final_energy"] = plain.energy.back();
      line["plain"]["iterations_run"] = plain.energy.size();
      line["anderson"]["final_energy"] = accelerated.energy.back();
      line["anderson"]["iterations_run"] = accelerated.energy.size();
      line["anderson"]["rejected_steps"] = accelerated.rejected;
      line["anderson"]["extrapolation_trials"] = accelerated.trials;
      line["anderson"]["extrapolations"] = accelerated.jumps;
      if (!line["plain"]["iterations"].is_null() && !line["anderson"]["iterations"].is_null()) {
        line["iteration_ratio"] = line["anderson"]["iterations"].get<double>() / std::max(1.0, line["plain"]["iterations"].get<double>());
        line["time_ratio"] = line["anderson"]["seconds"].get<double>() / std::max(1e-12, line["plain"]["seconds"].get<double>());
      }
      std::cout << line.dump() << std::endl;
    }
  });
  return 0;
}

}  // namespace

static int run_bench(int argc, char** argv) {
  CLI::App app{"skelarap benchmark (capsule bend of ../shared/bench/PROTOCOL.md); prints JSON lines"};
  std::string shared = SKELARAP_SHARED_DIR;
  int max_vertices = 1 << 30;
  int volume_refresh = 10;
  std::vector<std::string> only;
  app.add_option("--shared", shared, "the shared folder with bench/")->capture_default_str();
  app.add_option("--volume-refresh", volume_refresh, "volume variants: recompute the direction every N iterations")->capture_default_str();
  app.add_option("--max-vertices", max_vertices, "skip capsules larger than this");
  app.add_option("--methods", only, "variants to run (lse arap arap-plain skeleton-arap skeleton-arap-plain skeleton-arap-one-way skeleton-arap-all-points skeleton-arap-nu0 arap-volume arap-plain-volume skeleton-arap-volume skeleton-arap-two-bone skeleton-arap-two-bone-per-bone; with --experiments: the variant names)");
  std::string experiments;
  std::vector<std::string> only_models;
  app.add_option("--experiments", experiments,
                 "run the paper's experiments listed in this JSON file (e.g. data/experiments.json) instead of the protocol");
  app.add_option("--models", only_models, "with --experiments: the models to run (default all)");
  int timing_rounds = 10, timing_iterations = 20;
  app.add_option("--timing-rounds", timing_rounds,
                 "extra timing rounds after the errors, interleaved over the variants (protocol: warm-started solves of 10 iterations, the median round is seconds_per_iteration)")
      ->capture_default_str();
  app.add_option("--timing-iterations", timing_iterations, "with --experiments: iterations per variant and timing round")
      ->capture_default_str();
  int soak_frames = 0;
  app.add_option("--soak", soak_frames,
                 "instead of the protocol: an interactive session of this many warm-started frames on the cactus "
                 "(data/cactus.*), reporting memory at its start and end");
  int drags = 0;
  app.add_option("--drags", drags,
                 "instead of the protocol: this many random drags with the volume constraint on the capsule and the cactus");
  int convergence_cap = 0, anderson_window = SolveOptions{}.anderson_window;
  app.add_option("--convergence", convergence_cap,
                 "with --experiments: iterations to reach 1e-6 of the converged energy, plain vs Anderson, up to this many each");
  app.add_option("--anderson", anderson_window, "with --convergence: the Anderson window")->capture_default_str();
  int threads = 0;
  app.add_option("--threads", threads, "worker threads (0: every core; the lines' `threads` says what ran)")
      ->capture_default_str()
      ->check(CLI::Range(0, 4096));
  CLI11_PARSE(app, argc, argv);
  const auto thread_limit = thread_limit_unless_zero(threads);
  if (soak_frames > 0) return run_soak(shared, soak_frames);
  if (drags > 0) return run_drags(shared, drags);
  if (!experiments.empty()) {
    if (convergence_cap > 0)
      return run_convergence(experiments, shared, only_models, only, anderson_window, convergence_cap, 1e-6);
    return run_experiments(experiments, shared, only_models, only, timing_rounds, timing_iterations);
  }

  const fs::path bench = fs::path(shared) / "bench";
  const auto constraints = read_constraints(bench / "capsule_bend.constraints.json");
  const Skeleton skeleton = read_skeleton(bench / "capsule.skeleton.json");
  std::map<int, fs::path> capsules;
  for (const auto& entry : fs::directory_iterator(bench / "meshes")) {
    std::smatch m;
    const std::string name = entry.path().filename().string();
    if (std::regex_match(name, m, std::regex(R"(capsule_(\d+)\.off)"))) capsules[std::stoi(m[1])] = entry.path();
  }
  std::vector<Variant> variants;
  auto add = [&](const std::string& name, Method method, Coupling coupling = Coupling::TwoWay,
                 VolumeConstraint volume = VolumeConstraint::Off, bool two_bone = false,
                 int anderson = SolveOptions{}.anderson_window) -> Variant* {
    if (!only.empty() && std::find(only.begin(), only.end(), name) == only.end()) return nullptr;
    DeformOptions o;
    o.method = method;
    o.coupling = coupling;
    o.volume = volume;
    o.volume_refresh = volume_refresh;
    variants.push_back({name, o, two_bone, anderson});
    return &variants.back();
  };
  add("lse", Method::Lse);
  add("arap", Method::Arap);
  add("arap-plain", Method::Arap, Coupling::TwoWay, VolumeConstraint::Off, false, 0);  // no Anderson acceleration
  add("skeleton-arap", Method::SkeletonArap);
  // The skeleton's own cost per iteration, without Anderson's rejections (beside arap-plain).
  add("skeleton-arap-plain", Method::SkeletonArap, Coupling::TwoWay, VolumeConstraint::Off, false, 0);
  add("skeleton-arap-one-way", Method::SkeletonArap, Coupling::OneWay);
  // Every skeleton point its own unknown (no axis knots): what the knots save, same run.
  if (Variant* v = add("skeleton-arap-all-points", Method::SkeletonArap)) v->options.knot_spacing = 0;
  // The paper's fixed fans (no Poisson's ratio): what the fan scales' refresh costs.
  if (Variant* v = add("skeleton-arap-nu0", Method::SkeletonArap)) v->options.poisson_ratio = 0;
  add("arap-volume", Method::Arap, Coupling::TwoWay, VolumeConstraint::Global);
  // The volume option's own cost per iteration, without Anderson's extra rejections.
  add("arap-plain-volume", Method::Arap, Coupling::TwoWay, VolumeConstraint::Global, false, 0);
  add("skeleton-arap-volume", Method::SkeletonArap, Coupling::TwoWay, VolumeConstraint::Global);
  add("skeleton-arap-two-bone", Method::SkeletonArap, Coupling::TwoWay, VolumeConstraint::Off, true);
  add("skeleton-arap-two-bone-per-bone", Method::SkeletonArap, Coupling::TwoWay, VolumeConstraint::PerBone, true);
  const Skeleton two_bone = parse_skeleton(two_bone_capsule_skeleton, "two-bone capsule skeleton");

  for (const auto& [count, path] : capsules) {
    if (count > max_vertices) continue;
    const Mesh mesh = read_mesh(path).mesh;
    const ResolvedConstraints c = resolve_constraints(constraints, mesh.V, path.string());
    double arap_time = 0, arap_plain_time = 0;
    std::map<std::string, json> done;  // lines by variant, for the ratios of the volume variants
    const VolumeRegions split = bone_volume_regions(mesh, correlate_skeleton(mesh, two_bone));
    std::vector<ProtocolRun> runs;
    for (const Variant& v : variants) runs.push_back(run(mesh, c, v.two_bone ? two_bone : skeleton, v, {3, 10, 100}, &split));
    // Timing rounds, interleaved over the variants so that the machine's load hits them
    // alike: warm-started solves of 10 iterations; the median round is the figure.
    for (int round = 0; round < timing_rounds; ++round)
      for (size_t k = 0; k < runs.size(); ++k) {
        if (variants[k].options.method == Method::Lse) continue;
        SolveOptions so;
        so.iterations = 10;
        so.warm_start = true;
        so.final_energy = false;
        so.anderson_window = variants[k].anderson;
        const SolveReport r = runs[k].deformer->solve(c.targets, runs[k].U, so);
        runs[k].round_seconds.push_back(r.seconds_per_iteration);
        runs[k].round_local.push_back(r.local_seconds_per_iteration);
        runs[k].round_rhs.push_back(r.rhs_seconds_per_iteration);
        runs[k].round_global.push_back(r.global_seconds_per_iteration);
        runs[k].round_solve.push_back(r.solve_seconds_per_iteration);
        runs[k].round_rejected_steps += r.rejected_steps;
        runs[k].round_volume_evaluations += r.volume_evaluations;
      }
    for (size_t k = 0; k < runs.size(); ++k) {
      const Variant& v = variants[k];
      json& line = runs[k].line;
      line["mesh"] = path.filename().string();
      if (!runs[k].round_seconds.empty()) {
        line["mean_seconds_per_iteration_of_the_100"] = line["seconds_per_iteration"];
        line["seconds_per_iteration"] = median(runs[k].round_seconds);
        line["timing_rounds"] = runs[k].round_seconds.size();
        line["timing_rejected_steps"] = runs[k].round_rejected_steps;
        if (variants[k].options.volume == VolumeConstraint::PerBone)
          line["timing_volume_evaluations"] = runs[k].round_volume_evaluations;
        // The phases of the timing rounds (medians), and what is outside them: Anderson's
        // combination, the fan refresh, the constraints' placement.
        const double local = median(runs[k].round_local), rhs = median(runs[k].round_rhs),
                     global = median(runs[k].round_global);
        line["phase_seconds_per_iteration"] = {{"local", local}, {"rhs", rhs}, {"global", global},
                                               {"solve", median(runs[k].round_solve)},
                                               {"other", line["seconds_per_iteration"].get<double>() - local - rhs - global}};
      }
      if (v.name == "arap") arap_time = line["seconds_per_iteration"];
      if (v.name == "arap-plain") arap_plain_time = line["seconds_per_iteration"];
      // Against ARAP with the same iteration: the plain scheme's against arap-plain.
      const double base_time = v.anderson == 0 ? arap_plain_time : arap_time;
      if (base_time > 0 && v.options.method == Method::SkeletonArap)
        line["time_per_iteration_vs_arap"] = line["seconds_per_iteration"].get<double>() / base_time;
      // The volume constraint against the same method without it, in the same run.
      std::string base;
      for (const std::string suffix : {"-volume", "-per-bone"})
        if (v.name.ends_with(suffix)) base = v.name.substr(0, v.name.size() - suffix.size());
      if (!base.empty() && done.count(base)) {
        const json& b = done[base];
        line["time_per_iteration_vs_base"] = line["seconds_per_iteration"].get<double>() / b["seconds_per_iteration"].get<double>();
        for (const auto& [at, errors] : line["after"].items())
          line["after"][at]["edge_error_vs_base"] = errors["edge_error"].get<double>() / b["after"][at]["edge_error"].get<double>();
      }
      done[v.name] = line;
      line["peak_rss_mb"] = peak_rss_mb();
      std::cout << line.dump() << std::endl;
    }
  }
  return 0;
}

int main(int argc, char** argv) { return skelarap::bench::main_reporting_errors(run_bench, argc, argv); }
