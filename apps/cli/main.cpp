// skelarap command-line program: a thin front end over the core library.
// Parses arguments, loads inputs, calls skelarap::deform, prints or writes results.

#include <skelarap/deform.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/shapes.h>
#include <skelarap/skeleton_extraction.h>
#include <skelarap/volume_regions.h>

#include "cli_options.h"
#include "interrupts.h"

#include <CLI/CLI.hpp>
#ifdef SKELARAP_HAVE_VIEWER
#include "view_commands.h"  // apps/viewer: `view` and `render`
#endif
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <new>
#include <unistd.h>

namespace fs = std::filesystem;
using nlohmann::json;
using namespace skelarap;
using namespace skelarap::cli;

namespace {

std::vector<RunFile> operator+(std::vector<RunFile> a, const std::vector<RunFile>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// The run's outputs are checked before any work by check_run_files (io.h): a folder that
// is missing or read-only, an output that is a folder or one of the run's inputs or
// another of its outputs, companions included (an input .gltf's buffers and images, an
// output .gltf's .bin).

struct MethodArguments {
  NamedDeformOptions deform;  // the library's defaults
  int iterations = SolveOptions{}.iterations;
  double tolerance = SolveOptions{}.tolerance;
  int anderson = SolveOptions{}.anderson_window;
  std::string skeleton_path;
  SkeletonCorrelationFlags correlation;

  void add_to(CLI::App* app) {
    app->add_option("-m,--method", deform.method, "lse | arap | skeleton-arap")->capture_default_str();
    app->add_option("-n,--iterations", iterations, "local-global iterations (ARAP methods)")
        ->capture_default_str()
        ->check(non_negative_integer());
    app->add_option("--tolerance", tolerance, "stop when the relative energy change is below this (0: run all iterations)")
        ->capture_default_str()
        ->check(non_negative_number());
    app->add_option("--anderson", anderson, "Anderson acceleration with this window (0: the plain local-global scheme; at most 8)")
        ->capture_default_str()
        ->check(number_in(0, 8, false, true, "an integer from 0 to 8"));
    app->add_option("-s,--skeleton", skeleton_path, "skeleton JSON (skeleton-arap), auto: extract one from the mesh, or rig: the rigged scene's bones")
        ->check(non_empty_path());
    app->add_option("--weights", deform.weights, "cotangent | uniform")->capture_default_str();
    app->add_option("--global-step", deform.global_step, "classical (energy-consistent, default) | least-squares (the paper's form)")->capture_default_str();
    app->add_option("--constraint-weight", deform.constraint_weight, "0: hard constraints; W in [1e-6, 1e6]: soft constraints of weight W")
        ->capture_default_str()
        ->check(weight_factor("hard constraints"));
    app->add_option("--coupling", deform.coupling, "skeleton coupling: two-way (default) | one-way (the paper's text)")->capture_default_str();
    app->add_option("--skeleton-weight", deform.skeleton_weight, "lambda, the factor on skeleton edge weights")
        ->capture_default_str()
        ->check(weight_factor());
    app->add_option("--fan-normalization", deform.fan_normalization,
                    "c: skeleton edge weights x c*spacing/radius, so the skeleton's stiffness does not grow with the point density (0: off)")
        ->capture_default_str()
        ->check(weight_factor("off"));
    app->add_option("--axis-weight", deform.axis_weight, "weight of the axis edges: consecutive skeleton points along the skeleton, across joints too (two-way; 0: none)")
        ->capture_default_str()
        ->check(weight_factor("no axis edges"));
    app->add_option("--poisson-ratio", deform.poisson_ratio,
                    "nu: a skeleton stretched by s along its length scales its cross sections by s^-nu (two-way; 0: off, 0.5: incompressible)")
        ->capture_default_str()
        ->check(number_in(0, 0.5, false, false, "a number from 0 (off) to 0.5 (incompressible)"));
    app->add_option("--knot-spacing", deform.knot_spacing,
                    "the global step solves for skeleton points about R bone radii apart along each bone, the others on lines between them (two-way; 0: every point)")
        ->capture_default_str()
        ->check(non_negative_number());
    app->add_option("--fan-refresh", deform.fan_refresh, "recompute the cross-section scales of --poisson-ratio every N iterations")
        ->capture_default_str()
        ->check(at_least_one());
    correlation.add_to(app);
    app->add_option("--volume", deform.volume, "volume constraint: off | global | per-bone (per-bone: -m skeleton-arap; closed meshes)")->capture_default_str();
    app->add_option("--volume-scale", deform.volume_scale, "target volume = S x rest volume")->capture_default_str()->check(weight_factor());
    app->add_option("--volume-refresh", deform.volume_refresh, "recompute the volume direction every N iterations")
        ->capture_default_str()
        ->check(at_least_one());
    app->add_flag("--volume-lag", deform.volume_lag,
                  "the last multipliers' term in each step, only their correction along the kept directions "
                  "(converges as a refresh at every step does, for one more pass over the faces)");
    app->add_option("--free-components", deform.free_components,
                    "parts of the mesh without a constrained vertex: follow (move rigidly with the nearest constrained part) | error")
        ->capture_default_str();
    app->add_option("--initial-guess", deform.initial_guess,
                    "start of the ARAP methods: laplace (L x = L p, no extra factorization) | lse (least squares, the paper's)")
        ->capture_default_str();
  }
  DeformOptions options() const { return deform.parse(); }
  const CLI::App* command = nullptr;  // the subcommand run, set by main after parsing (for warn_unused_options)
  SkeletonOptions skeleton_options() const { return correlation.options(); }
};

std::vector<Edge> skeleton_segments(const SkeletonEdges& s, int first_vertex) {
  std::vector<Edge> segments;
  for (const SkeletonEdge& e : s.edges) segments.push_back({first_vertex + e.point, e.vertex});
  return segments;
}

// Skeleton points and their edges as one line set: the mesh vertices, then the points.
void write_skeleton_edges(const fs::path& path, const Eigen::MatrixX3d& V, const SkeletonEdges& s,
                          const Eigen::MatrixX3d& points) {
  Eigen::MatrixX3d all(V.rows() + points.rows(), 3);
  all << V, points;
  write_line_set(path, all, skeleton_segments(s, static_cast<int>(V.rows())));
}

void print_warnings(const std::vector<std::string>& warnings) {
  for (const auto& w : warnings) std::cerr << "warning: " << w << "\n";
}

// What a long run is doing, on stderr: the steps of `deform` and `extract-skeleton`
// (reading, skeleton extraction, the set-up, each iteration, writing) with their times.
// On when stderr is a terminal and the run is long (20 iterations or more, or a mesh of
// kLongRunVertices vertices or more, whose set-up alone takes seconds), or always with
// --progress. Silent otherwise: a script's stderr gets only warnings and errors.
constexpr long kLongRunVertices = 100000;
class Progress {
 public:
  explicit Progress(bool forced) : forced_(forced), terminal_(isatty(fileno(stderr)) != 0) {}
  // A step that throws leaves its line open: end it, so that the error starts a line.
  ~Progress() {
    if (open_ || newline_pending_) std::fputc('\n', stderr);
  }
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  // Decided once the size of the run is known.
  void decide(long vertices, long iterations) {
    on_ = forced_ || (terminal_ && (iterations >= 20 || vertices >= kLongRunVertices));
  }
  bool on() const { return on_; }
  // "reading m.off ..." now, "done (1.2 s)" when done() is called.
  void begin(const std::string& what) {
    if (!on_ && !forced_) return;  // before decide(): --progress only
    std::fprintf(stderr, "%s ...", what.c_str());
    std::fflush(stderr);
    start_ = std::chrono::steady_clock::now();
    open_ = true;
    what_ = what;
  }
  // How far the open step is ("step 37"), on a terminal: its line rewritten in place.
  void status(const std::string& how_far) {
    if (!open_ || !terminal_) return;
    std::fprintf(stderr, "\r%s ... %s", what_.c_str(), how_far.c_str());
    std::fflush(stderr);
  }
  // The skeleton extraction's hook: its flow's steps as the status.
  FlowProgress flow_steps() {
    return [this](int steps) {
      app::stop_if_interrupted("during the skeleton extraction");
      status(steps == 0 ? "preparing the surface" : "flow step " + std::to_string(steps));
    };
  }
  void done() {
    if (!open_) return;
    std::fprintf(stderr, " done (%.2f s)\n", seconds());
    open_ = false;
  }
  // `step` (of `steps`, --steps) is named when there are several.
  void iteration(int it, int iterations, double energy, int step = 1, int steps = 1) {
    if (open_) done();  // the set-up ends where the first iteration starts
    // A terminal's line is rewritten in place; a file or pipe gets one line per iteration.
    const std::string of_step = steps > 1 ? "step " + std::to_string(step) + "/" + std::to_string(steps) + "  " : "";
    std::fprintf(stderr, terminal_ ? "\r%siteration %d/%d  energy %.6g   " : "%siteration %d/%d  energy %.6g\n",
                 of_step.c_str(), it + 1, iterations, energy);
    if (terminal_) newline_pending_ = true;
  }
  void end_iterations() {
    if (newline_pending_) std::fprintf(stderr, "\n");
    newline_pending_ = false;
    done();
  }

 private:
  double seconds() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count(); }
  bool forced_, terminal_, on_ = false, open_ = false, newline_pending_ = false;
  std::chrono::steady_clock::time_point start_;
  std::string what_;
};

// The mesh's unsuitability for a step (open, non-manifold, no volume) names its file.
template <class Step>
auto naming_the_mesh(const std::string& mesh_path, Step step) {
  try {
    return step();
  } catch (const MeshError& e) {
    throw MeshError(mesh_path + ": " + e.what());
  }
}

// `deform --steps N --frames PATTERN`: the handles' motions in N steps, each step's mesh
// written to PATTERN with its run of '#' in the file name replaced by the step number,
// zero-padded to the run's length (frames/bend_###.obj: frames/bend_001.obj, ...).
struct StepArguments {
  int steps = 1;
  std::string frames;

  std::string frame_path(int step) const {
    const fs::path pattern(frames);
    const std::string name = pattern.filename().string();
    const size_t end = name.find_last_of('#');
    if (end == std::string::npos)
      throw InvalidInput("--frames " + frames + ": the file name needs a run of # for the step number (e.g. frames/bend_###.obj)" +
                         (frames.find('#') != std::string::npos ? " (a # in the folder's name is not one)" : ""));
    size_t begin = end;
    while (begin > 0 && name[begin - 1] == '#') --begin;
    // (Two runs: only the last was numbered, f_#_#.obj writing f_#_1.obj, f_#_2.obj, ...)
    if (name.find('#') < begin)
      throw InvalidInput("--frames " + frames + ": the file name has more than one run of #; give one, for the step number");
    std::string number = std::to_string(step);
    const size_t width = end + 1 - begin;
    // (A longer number would break the names' order: f_99 after f_100 in a listing.)
    if (number.size() > width)
      throw InvalidInput("--frames " + frames + ": its run of " + std::to_string(width) + " # holds step numbers up to " +
                         std::string(width, '9') + ", but --steps " + std::to_string(steps) + " needs " +
                         std::to_string(std::to_string(steps).size()) + " digits: write " +
                         std::to_string(std::to_string(steps).size()) + " # or more");
    number.insert(0, width - number.size(), '0');
    return (pattern.parent_path() / (name.substr(0, begin) + number + name.substr(end + 1))).string();
  }
};

// Each region of --volume per-bone as the closed surface it holds (region_surfaces: its
// faces and closing fans), one OBJ group per region named by its bone, so that a viewer
// shows them apart.
void write_volume_regions(const fs::path& path, const Eigen::MatrixX3d& U, const Eigen::MatrixX3i& F,
                          const VolumeRegions& regions) {
  std::vector<int> face_region;
  MeshFile out;
  out.mesh = region_surfaces(regions, U, F, face_region);
  for (size_t f = 0; f < face_region.size(); ++f)
    if (f == 0 || face_region[f] != face_region[f - 1]) {
      const int r = face_region[f];
      out.obj_statements.push_back({static_cast<int>(f), "g region_" + std::to_string(r) + "_bone_" +
                                                             std::to_string(regions.region_bone[static_cast<size_t>(r)])});
    }
  write_mesh(path, out, out.mesh.V);
}

// The files a deform run writes (each optional).
struct DeformOutputs {
  std::string mesh, report, skeleton_edges, volume_regions;
};

int run_deform(const std::string& mesh_path, const std::string& constraints_path, const MethodArguments& args,
               const StepArguments& stepping, const DeformOutputs& outputs_given, bool progress_forced) {
  const app::InterruptHandlers interrupts;  // stops at an iteration, not where the signal lands (frames half put back)
  const std::string &out_path = outputs_given.mesh, &report_path = outputs_given.report,
                    &skeleton_out = outputs_given.skeleton_edges, &regions_out = outputs_given.volume_regions;
  const DeformOptions options = args.options();
  std::vector<std::string> frame_paths;
  if (!stepping.frames.empty())
    for (int k = 1; k <= stepping.steps; ++k) frame_paths.push_back(stepping.frame_path(k));
  if (!frame_paths.empty()) check_mesh_output_name(frame_paths.front());  // (one extension for all)
  if (!frame_paths.empty() && stepping.steps == 1)
    std::cerr << "warning: --frames without --steps writes one frame, " << frame_paths.front()
              << " (--steps N writes the N steps of the handles' motions)\n";
  // A longer earlier run's frames beyond this one's last stay, and the folder then holds two runs.
  if (!frame_paths.empty()) {
    std::string next;
    try {
      next = stepping.frame_path(stepping.steps + 1);
    } catch (const InvalidInput&) {  // (its number does not fit the run of #: no such frame)
    }
    std::error_code error;
    if (!next.empty() && fs::exists(next, error))
      std::cerr << "warning: " << next << " is there, from an earlier run of more steps: this run writes "
                << stepping.steps << " frames, and the later ones stay as they are (remove them, or the sequence "
                   "mixes the two runs)\n";
  }
  if (!skeleton_out.empty() && options.method != Method::SkeletonArap)
    throw InvalidInput("--skeleton-edges needs -m skeleton-arap (the other methods have no skeleton edges)");
  check_line_set_output_name(skeleton_out, "skeleton edges output");
  if (!regions_out.empty() && options.volume != VolumeConstraint::PerBone)
    throw InvalidInput("--volume-regions needs --volume per-bone (the regions are that constraint's)");
  if (!regions_out.empty() && !is_line_set_name(regions_out))
    throw InvalidInput("volume regions output " + regions_out +
                       ": it is written as OBJ, one group per region, so its name must end in .obj");
  check_json_output_name(report_path, "report");
  if (!out_path.empty()) check_mesh_output_name(out_path);
  const std::vector<RunFile> inputs =
      mesh_input_files(mesh_path) +
      std::vector<RunFile>{{constraints_path, "constraints file"}, {skeleton_spec_file(args.skeleton_path), "skeleton file"}};
  const auto outputs = [&](const MeshFile& mesh) {
    std::vector<RunFile> files = mesh_output_files(out_path, "output mesh", mesh) +
                                 std::vector<RunFile>{{report_path, "report"},
                                                      {skeleton_out, "skeleton edges output"},
                                                      {regions_out, "volume regions output"}};
    for (const std::string& frame : frame_paths) {  // (appended in place: a copy per frame made it quadratic)
      const std::vector<RunFile> of_frame = mesh_output_files(frame, "frame", mesh);
      files.insert(files.end(), of_frame.begin(), of_frame.end());
    }
    return files;
  };
  check_run_files(inputs, outputs(MeshFile{}));  // the companions that the names decide (a .gltf's .bin)
  warn_unused_options(args.command, {{options}, stepping.steps, args.skeleton_path, false, args.iterations});
  Progress progress(progress_forced);
  progress.begin("reading " + mesh_path);  // shown with --progress only: the size is not known yet
  const MeshFile file = read_mesh(mesh_path);
  progress.done();
  progress.decide(file.mesh.vertex_count(), options.method == Method::Lse ? 0 : static_cast<long>(args.iterations) * stepping.steps);
  check_run_files(inputs, outputs(file));  // and those that its scene decides (a .dae's textures)
  print_warnings(file.warnings);
  for (const std::string& output : {out_path, frame_paths.empty() ? std::string() : frame_paths.front()})
    if (!output.empty()) {
      print_warnings(write_mesh_notes(output, file));  // (what the output's format keeps)
      // A volume held to round-off, written as floats: the file's is held to their rounding.
      const MeshFormat format = mesh_format_from_path(output);
      if (options.volume != VolumeConstraint::Off && (format == MeshFormat::Stl || format == MeshFormat::Scene))
        std::cerr << "warning: " << output << ": this format keeps single-precision positions, so the file's shape "
                  << "holds the volume to their rounding (about 1e-8 of it), not to the report's volume_target_error, "
                     "which measures the double-precision result (.obj, .off and .ply keep it)\n";
    }
  const ResolvedConstraints constraints = resolve_constraints(read_constraints(constraints_path), file, constraints_path);
  Skeleton skeleton;
  if (options.method == Method::SkeletonArap) {
    if (args.skeleton_path.empty())
      throw InvalidInput("the skeleton-arap method needs a skeleton: -s SKELETON.json, or -s auto to extract one from the mesh");
    const bool extracting = args.skeleton_path == "auto";
    if (extracting && progress.on())
      progress.begin("extracting a skeleton from " + std::to_string(file.mesh.vertex_count()) + " vertices (-s auto)");
    SkeletonExtractionOptions extraction;
    extraction.progress = progress.flow_steps();
    skeleton = load_or_extract_skeleton(args.skeleton_path, file, extraction);  // a MeshError names the file
    progress.done();
  }
  int step = 1;  // the step under way (--steps)
  SolveOptions so;
  so.iterations = args.iterations;
  so.tolerance = args.tolerance;
  so.anderson_window = args.anderson;
  if (progress.on()) {
    const bool lse = options.method == Method::Lse;  // one solve, no iterations to end the set-up
    progress.begin(std::string(lse ? "solving" : "setting up") + " " + to_string(options.method) + " on " +
                   std::to_string(file.mesh.vertex_count()) + " vertices (" +
                   (options.method == Method::SkeletonArap ? "skeleton correlation, " : "") +
                   "weights, ordering and factorization" + (lse ? ", the solve)" : ")"));
  }
  // Every iteration a safe point for SIGINT and SIGTERM: the frames written so far are then taken back.
  so.progress = [&](int it, double energy) {
    if (app::interrupt_signal() != 0)  // (the message is made only then: not a string per iteration)
      app::stop_if_interrupted(stepping.steps > 1 ? "at step " + std::to_string(step) + " of " + std::to_string(stepping.steps)
                                                  : "at iteration " + std::to_string(it + 1));
    if (progress.on()) progress.iteration(it, so.iterations, energy, step, stepping.steps);
  };
  OutputTransaction written;  // a later output that fails takes the earlier ones back (frames included)
  DeformSteps steps;
  steps.count = stepping.steps;
  steps.on_step = [&](int k, const Eigen::MatrixX3d& U) {
    step = k + 1;  // (for the progress lines)
    if (frame_paths.empty()) return;
    if (app::interrupt_signal() != 0)
      app::stop_if_interrupted("at step " + std::to_string(k) + " of " + std::to_string(stepping.steps) +
                               " (the frames written are taken back)");
    const std::string& frame = frame_paths[static_cast<size_t>(k - 1)];
    written.will_write(files_written_by_write_mesh(frame, file));
    write_mesh(frame, file, U);
  };
  const DeformResult result = naming_the_mesh(mesh_path, [&] {
    return deform(file.mesh, constraints, options, so, options.method == Method::SkeletonArap ? &skeleton : nullptr,
                  args.skeleton_options(), steps);
  });
  progress.end_iterations();
  print_warnings(result.all_warnings());
  json report = json::parse(deform_report_json(file.mesh, options, so, result));
  // Which skeleton, so that the run can be repeated: the file as given, "auto" or "rig".
  if (options.method == Method::SkeletonArap) report["skeleton"] = valid_utf8(args.skeleton_path);
  if (!out_path.empty()) {
    if (progress.on()) progress.begin("writing " + out_path);
    written.will_write(files_written_by_write_mesh(out_path, file));
    write_mesh(out_path, file, result.U);
    progress.done();
  }
  if (!skeleton_out.empty())
    write_skeleton_edges(written.will_write(skeleton_out), result.U, result.skeleton, result.skeleton_positions);
  if (!regions_out.empty()) write_volume_regions(written.will_write(regions_out), result.U, file.mesh.F, result.volume_regions);
  if (!report_path.empty()) write_text_file_atomically(written.will_write(report_path), report.dump(2) + "\n");
  app::stop_if_interrupted("before the outputs were put in place");
  written.commit();
  std::cout << report.dump(2) << "\n";
  return 0;
}

// info --json's edge lengths (diagnose_mesh in Python gives the same keys).
json edge_length_json(const MeshDiagnostics& d) {
  return {{"mean", d.mean_edge_length},
          {"median", d.median_edge_length},
          {"longest", d.longest_edge_length},
          {"longest_edge", {d.longest_edge[0], d.longest_edge[1]}}};
}

int run_info(const std::string& mesh_path, bool as_json) {
  const MeshFile file = read_mesh(mesh_path);
  const MeshDiagnostics d = diagnose_mesh(file.mesh);
  // File names and the warnings that quote them need not be UTF-8, the only encoding of JSON.
  json j = {{"file", valid_utf8(mesh_path)},
            {"vertices", d.vertices},
            {"faces", d.faces},
            {"polygons", file.polygons.size()},
            {"edges", d.edges},
            {"edge_length", edge_length_json(d)},
            {"bbox_min", {d.bbox_min.x(), d.bbox_min.y(), d.bbox_min.z()}},
            {"bbox_max", {d.bbox_max.x(), d.bbox_max.y(), d.bbox_max.z()}},
            {"components", d.components},
            {"boundary_loops", d.boundary_loops},
            {"boundary_edges", d.boundary_edges},
            {"non_manifold_edges", d.non_manifold_edges},
            {"non_manifold_vertices", d.non_manifold_vertices},
            {"degenerate_faces", d.degenerate_faces},
            {"duplicate_faces", d.duplicate_faces},
            {"unreferenced_vertices", d.unreferenced_vertices},
            {"coincident_vertices", d.coincident_vertices},
            {"closed", d.closed},
            {"manifold", d.manifold},
            {"problems", d.problems},
            {"warnings", valid_utf8(file.warnings)}};
  if (d.closed) j["volume"] = d.volume;
  // A rig's bones, by the names the constraints' bone selectors take.
  const SkinWeights skin = skin_weights(file);
  if (!skin.bones.empty()) {
    j["bones"] = json::array();
    for (const SkinWeights::Bone& b : skin.bones)
      j["bones"].push_back({{"name", valid_utf8(b.name)}, {"origin", {b.origin.x(), b.origin.y(), b.origin.z()}}, {"vertices", b.weights.size()}});
  }
  if (as_json) {
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("file:        %s\n", mesh_path.c_str());
  std::printf("vertices:    %d\nfaces:       %d triangles (%zu polygons in the file)\nedges:       %d\n", d.vertices, d.faces,
              file.polygons.size(), d.edges);
  if (d.longest_edge_length > 0)
    std::printf("edge length: mean %g, median %g, longest %g (vertices %d and %d)\n", d.mean_edge_length,
                d.median_edge_length, d.longest_edge_length, d.longest_edge[0], d.longest_edge[1]);
  std::printf("bbox:        [%g, %g, %g] .. [%g, %g, %g]\n", d.bbox_min.x(), d.bbox_min.y(), d.bbox_min.z(), d.bbox_max.x(),
              d.bbox_max.y(), d.bbox_max.z());
  std::printf("components:  %d\nboundary:    %d loop%s (%d edge%s)\n", d.components, d.boundary_loops,
              d.boundary_loops == 1 ? "" : "s", d.boundary_edges, d.boundary_edges == 1 ? "" : "s");
  std::printf("closed:      %s\nmanifold:    %s\n", d.closed ? "yes" : "no", d.manifold ? "yes" : "no");
  if (d.closed)
    std::printf("volume:      %.10g\n", d.volume);
  else
    std::printf("volume:      (open mesh: no enclosed volume)\n");
  if (!skin.bones.empty()) std::printf("rig:         %zu bone%s\n", skin.bones.size(), skin.bones.size() == 1 ? "" : "s");
  for (const SkinWeights::Bone& b : skin.bones)
    std::printf("bone:        \"%s\" at (%g, %g, %g), %zu vertices\n", b.name.c_str(), b.origin.x(), b.origin.y(), b.origin.z(),
                b.weights.size());
  for (const auto& w : file.warnings) std::printf("warning:     %s\n", w.c_str());
  if (d.problems.empty()) std::printf("problems:    none\n");
  for (const auto& p : d.problems) std::printf("problem:     %s\n", p.c_str());
  return 0;
}

int run_convert(const std::string& mesh_path, const std::string& out_path, bool orient) {
  check_mesh_output_name(out_path);
  const std::vector<RunFile> inputs = mesh_input_files(mesh_path);
  check_run_files(inputs, mesh_output_files(out_path, "output"));
  MeshFile file = read_mesh(mesh_path);
  check_run_files(inputs, mesh_output_files(out_path, "output", file));
  print_warnings(file.warnings);
  if (orient) {
    const OrientedFaces oriented = orient_mesh_file(file);
    print_warnings(oriented.notes);
    std::cout << "oriented: " << oriented.reversed_count << " of " << file.mesh.F.rows() << " triangles turned";
    if (oriented.turned_parts > 0)
      std::cout << " (" << oriented.turned_parts << (oriented.turned_parts == 1 ? " part" : " parts") << " turned whole)";
    std::cout << "\n";
  }
  print_warnings(write_mesh_notes(out_path, file));
  write_mesh(out_path, file, file.mesh.V);
  std::cout << "wrote " << out_path << ": " << file.mesh.V.rows() << " vertices, " << file.polygons.size() << " faces\n";
  return 0;
}

int run_skeleton_edges(const std::string& mesh_path, const std::string& skeleton_path, const MethodArguments& args,
                       const std::string& out_path) {
  check_line_set_output_name(out_path, "output");
  check_run_files(mesh_input_files(mesh_path) + std::vector<RunFile>{{skeleton_spec_file(skeleton_path), "skeleton file"}},
                  {{out_path, "output"}});
  const MeshFile file = read_mesh(mesh_path);
  const SkeletonEdges s = correlate_skeleton(file.mesh, load_or_extract_skeleton(skeleton_path, file), args.skeleton_options());
  print_warnings(s.warnings);
  write_skeleton_edges(out_path, file.mesh.V, s, s.points);
  std::printf("%ld skeleton points, %zu skeleton edges, %d points dropped -> %s\n", static_cast<long>(s.points.rows()),
              s.edges.size(), s.dropped_points, out_path.c_str());
  return 0;
}

int run_extract_skeleton(const std::string& mesh_path, const SkeletonExtractionOptions& options, const std::string& out_path,
                         const std::string& curve_out, bool from_rig, bool progress_forced) {
  const app::InterruptHandlers interrupts;  // the flow's steps are the safe points
  check_json_output_name(out_path, "output skeleton");
  check_line_set_output_name(curve_out, "curve skeleton output");
  check_run_files(mesh_input_files(mesh_path), {{out_path, "output skeleton"}, {curve_out, "curve skeleton output"}});
  if (from_rig && !curve_out.empty()) throw InvalidInput("--curve is a curve skeleton's: it does not go with --from-rig");
  if (from_rig && (options.simplify != SkeletonExtractionOptions{}.simplify || options.prune != SkeletonExtractionOptions{}.prune))
    std::cerr << "warning: --simplify and --prune are not used: --from-rig writes the rig's bones as they are\n";
  const MeshFile file = read_mesh(mesh_path);
  print_warnings(file.warnings);
  if (from_rig) {
    const Skeleton rig = rig_skeleton(file);
    write_text_file_atomically(out_path, skeleton_json(rig));
    std::printf("rig: %ld joints, %zu bone%s -> %s\n", static_cast<long>(rig.joints.rows()), rig.bones.size(),
                rig.bones.size() == 1 ? "" : "s", out_path.c_str());
    return 0;
  }
  Progress progress(progress_forced);
  progress.decide(file.mesh.vertex_count(), 0);
  progress.begin("extracting a skeleton from " + std::to_string(file.mesh.vertex_count()) +
                 " vertices (CGAL mean curvature flow)");
  const CurveSkeleton curve = naming_the_mesh(mesh_path, [&] {
    return curve_skeleton(file.mesh, progress.flow_steps());
  });
  progress.done();
  const Skeleton skeleton = simplify_curve_skeleton(curve, options);
  std::vector<int> degree(skeleton.joints.rows(), 0);
  for (const Edge& b : skeleton.bones) ++degree[b[0]], ++degree[b[1]];
  const long ends = std::count(degree.begin(), degree.end(), 1);
  const long branches = std::count_if(degree.begin(), degree.end(), [](int d) { return d >= 3; });
  OutputTransaction written;  // the skeleton failing takes the curve back
  if (!curve_out.empty()) write_line_set(written.will_write(curve_out), curve.points, curve.edges);
  write_text_file_atomically(written.will_write(out_path), skeleton_json(skeleton));
  app::stop_if_interrupted("before the outputs were put in place");
  written.commit();
  std::printf("curve skeleton: %ld points, %zu edges -> %ld joints, %zu bones (%ld ends, %ld branch joints) -> %s\n",
              static_cast<long>(curve.points.rows()), curve.edges.size(), static_cast<long>(skeleton.joints.rows()),
              skeleton.bones.size(), ends, branches, out_path.c_str());
  if (curve.flow_vertices > 0 && curve.flow_vertices < curve.surface_vertices)
    std::printf("(the flow ran on the surface coarsened from %d to %d vertices: its edges were finer than the flow's scale)\n",
                curve.surface_vertices, curve.flow_vertices);
  return 0;
}

// The built-in demo: two procedural shapes, each with its own skeleton, bent with
// every method; writes the meshes, the skeleton edges and one report per shape.
struct DemoScene {
  std::string name;
  Mesh mesh;
  Skeleton skeleton;
  std::string constraints;
};

int run_demo(const std::string& out_dir) {
  const app::InterruptHandlers interrupts;  // between runs, so that the files written are taken back
  // The capsule bend of the benchmark protocol, and a branched cactus whose trunk top
  // is bent the same way and turned with the bend, as an animator would pose it (the
  // arms are free): moved but not turned, the top creases the trunk at its edge (the
  // report's folded_edges: 5 with ARAP, 14 with the extracted skeleton).
  const std::vector<DemoScene> scenes = {
      {"capsule", make_capsule(1.0, 8.0, 32, 64), capsule_skeleton(8.0), R"({ "groups": [
        { "name": "base", "select": { "box": { "min": [-2, -2, -2], "max": [2, 2, 0] } } },
        { "name": "top",  "select": { "box": { "min": [-2, -2, 8], "max": [2, 2, 10] } }, "translate": [5, 0, -3] } ] })"},
      {"cactus", make_cactus(), cactus_skeleton(), R"({ "groups": [
        { "name": "base", "select": { "box": { "min": [-2, -2, -2], "max": [2, 2, 0] } } },
        { "name": "top",  "select": { "box": { "min": [-1.2, -1.2, 8], "max": [1.2, 1.2, 10] } },
          "rotate": { "axis": [0, 1, 0], "degrees": 90, "center": [0, 0, 8] }, "translate": [5, 0, -3] } ] })"}};
  OutputTransaction written;  // all the demo's files, or none (a full disk half way)
  for (const DemoScene& scene : scenes) {
    const fs::path dir = fs::path(out_dir) / scene.name;
    written.create_folders(dir);
    const ConstraintSet constraints = parse_constraints(scene.constraints, "built-in " + scene.name + " constraints");
    const ResolvedConstraints resolved = resolve_constraints(constraints, scene.mesh.V);
    write_mesh(written.will_write(dir / "rest.obj"), scene.mesh);
    write_text_file_atomically(written.will_write(dir / "constraints.json"), constraints_to_json(constraints));
    // The shape's own skeleton too, so that any run can be repeated with `skelarap deform`.
    write_text_file_atomically(written.will_write(dir / "skeleton.json"), skeleton_json(scene.skeleton));
    json reports = json::array();
    std::printf("%s (%d vertices), 100 iterations:\n", scene.name.c_str(), scene.mesh.vertex_count());
    std::printf("  %-22s %12s %12s %10s %7s %12s\n", "method", "volume_err", "edge_err", "handle_err", "folded",
                "ms/iter");
    // The three methods on the shape's own skeleton, skeleton-ARAP once more holding
    // the volume exactly (--volume global), then skeleton-ARAP on a skeleton extracted
    // from the mesh (when built with CGAL), as `-s auto` does.
    struct Run {
      std::string name, label;  // output file stem, printed label
      Method method;
      const Skeleton* skeleton;
      VolumeConstraint volume = VolumeConstraint::Off;
    };
    std::vector<Run> runs = {{"lse", "lse", Method::Lse, &scene.skeleton},
                             {"arap", "arap", Method::Arap, &scene.skeleton},
                             {"skeleton-arap", "skeleton-arap", Method::SkeletonArap, &scene.skeleton},
                             {"skeleton-arap-volume", "skeleton-arap --volume", Method::SkeletonArap, &scene.skeleton,
                              VolumeConstraint::Global}};
    Skeleton extracted;
    if (skeleton_extraction_available()) {
      extracted = extract_skeleton(scene.mesh);
      write_text_file_atomically(written.will_write(dir / "extracted.skeleton.json"), skeleton_json(extracted));
      runs.push_back({"skeleton-arap-extracted", "skeleton-arap -s auto", Method::SkeletonArap, &extracted});
    }
    for (const Run& run : runs) {
      app::stop_if_interrupted("during the demo (the files written are taken back)");
      DeformOptions o;
      o.method = run.method;
      o.volume = run.volume;
      SolveOptions so;
      so.iterations = 100;
      const DeformResult r = deform(scene.mesh, resolved, o, so, run.skeleton);
      write_mesh(written.will_write(dir / (run.name + ".obj")), Mesh{r.U, scene.mesh.F});
      if (run.name == "skeleton-arap")
        write_skeleton_edges(written.will_write(dir / "skeleton-edges.obj"), r.U, r.skeleton, r.skeleton_positions);
      json report = json::parse(deform_report_json(scene.mesh, o, so, r));
      if (run.skeleton == &extracted) report["skeleton"] = "extracted";
      reports.push_back(report);
      std::printf("  %-22s %12.4f %12.4f %10.2g %7d %12.3f\n", run.label.c_str(), r.errors.volume_error,
                  r.errors.edge_error, r.errors.handle_error, r.errors.folded.count, 1e3 * r.solve.seconds_per_iteration);
    }
    write_text_file_atomically(written.will_write(dir / "report.json"), json{{"shape", scene.name}, {"runs", reports}}.dump(2) + "\n");
  }
  app::stop_if_interrupted("before the outputs were put in place");
  written.commit();
  std::printf("wrote %s/{capsule,cactus}/: rest, lse, arap, skeleton-arap, skeleton-arap-volume%s and skeleton-edges .obj, constraints.json, skeleton.json, %sreport.json\n",
              out_dir.c_str(), skeleton_extraction_available() ? ", skeleton-arap-extracted" : "",
              skeleton_extraction_available() ? "extracted.skeleton.json, " : "");
  return 0;
}

int run(int argc, char** argv) {
  CLI::App app{"skelarap: volume-preserving shape deformation of triangle meshes (LSE, ARAP, skeleton-ARAP)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "skelarap 0.1.0");

  MethodArguments args;
  std::string mesh_path, constraints_path, out_path, report_path, skeleton_out, regions_out, demo_dir = "skelarap-demo";
  bool info_json = false;

  CLI::App* deform_cmd = app.add_subcommand("deform", "deform a mesh under anchors and handles");
  deform_cmd->add_option("mesh", mesh_path, "input mesh (OBJ, OFF, PLY, STL; glTF, FBX, COLLADA, ... with assimp)")->required()->check(non_empty_path());
  deform_cmd->add_option("-c,--constraints", constraints_path, "constraints JSON")->required()->check(non_empty_path());
  deform_cmd->add_option("-o,--output", out_path, "output mesh (format from the extension)")->check(non_empty_path());
  deform_cmd->add_option("--report", report_path, "write the report JSON here")->check(non_empty_path());
  deform_cmd->add_option("--skeleton-edges", skeleton_out, "write the skeleton points and edges as an OBJ line set")->check(non_empty_path());
  deform_cmd->add_option("--volume-regions", regions_out,
                         "with --volume per-bone: write each bone's region, closed as its volume is, as an OBJ group")
      ->check(non_empty_path());
  args.add_to(deform_cmd);
  StepArguments stepping;
  deform_cmd->add_option("--steps", stepping.steps,
                         "reach the targets in N steps of the motions, each -n iterations warm-started from the last (as a drag does)")
      ->capture_default_str()
      ->check(skelarap::cli::number_in(1, 100000, false, true, "an integer from 1 to 100000"));
  deform_cmd->add_option("--frames", stepping.frames,
                         "write each step's mesh here, the run of # in the name replaced by the step number (frames/bend_###.obj)")
      ->check(non_empty_path());
  skelarap::cli::ThreadsFlag threads;  // (one subcommand runs: they share it)
  threads.add_to(deform_cmd);
  bool progress = false;
  deform_cmd->add_flag("--progress", progress,
                       "print each step (reading, set-up, iterations, writing) and its time on stderr, also when it is not a terminal");

  CLI::App* info_cmd = app.add_subcommand("info", "print counts, topology, volume and problems of a mesh");
  info_cmd->add_option("mesh", mesh_path, "input mesh")->required()->check(non_empty_path());
  info_cmd->add_flag("--json", info_json, "print JSON");

  CLI::App* convert_cmd = app.add_subcommand("convert", "write a mesh or scene in another format (by extension), as deform writes its result");
  convert_cmd->add_option("mesh", mesh_path, "input mesh")->required()->check(non_empty_path());
  convert_cmd->add_option("-o,--output", out_path, "output mesh")->required()->check(non_empty_path());
  bool orient = false;
  convert_cmd->add_flag("--orient", orient,
                        "wind the faces one way and facing out: turn inside-out parts and faces against their neighbours "
                        "(cavities stay cavities)");

  CLI::App* skel_cmd = app.add_subcommand("skeleton-edges", "write the skeleton points and skeleton edges as a line set");
  skel_cmd->add_option("mesh", mesh_path, "input mesh")->required()->check(non_empty_path());
  skel_cmd->add_option("-o,--output", out_path, "output OBJ line set")->required()->check(non_empty_path());
  skel_cmd->add_option("-s,--skeleton", args.skeleton_path, "skeleton JSON, auto: extract one from the mesh, or rig: the rigged scene's bones")
      ->required()
      ->check(non_empty_path());
  args.correlation.add_to(skel_cmd);
  threads.add_to(skel_cmd);

  SkeletonExtractionOptions extraction;
  std::string curve_out;
  CLI::App* extract_cmd = app.add_subcommand("extract-skeleton", "extract a skeleton from a closed mesh (mean curvature flow, CGAL) and write it as skeleton JSON");
  extract_cmd->add_option("mesh", mesh_path, "input mesh (closed, manifold)")->required()->check(non_empty_path());
  extract_cmd->add_option("-o,--output", out_path, "output skeleton JSON")->required()->check(non_empty_path());
  extract_cmd->add_option("--simplify", extraction.simplify, "bone tolerance: a joint where the curve leaves the bone by more than this x the local radius")
      ->capture_default_str()
      ->check(non_negative_number());
  extract_cmd->add_option("--prune", extraction.prune, "drop end branches shorter than this x the radius at their branch joint")
      ->capture_default_str()
      ->check(non_negative_number());
  extract_cmd->add_option("--curve", curve_out, "also write the unsimplified curve skeleton as an OBJ line set")->check(non_empty_path());
  bool from_rig = false;
  extract_cmd->add_flag("--from-rig", from_rig, "write the skeleton of a rigged scene's bones (glTF, FBX, COLLADA) instead");
  extract_cmd->add_flag("--progress", progress, "print the extraction's start and time on stderr, also when it is not a terminal");
  threads.add_to(extract_cmd);

  CLI::App* demo_cmd = app.add_subcommand("demo", "bend a built-in capsule and a branched cactus with every method and write the results");
  demo_cmd->add_option("out_dir", demo_dir, "output folder")->capture_default_str()->check(non_empty_path("folder"));
  threads.add_to(demo_cmd);

#ifdef SKELARAP_HAVE_VIEWER
  add_view_commands(app);
#endif

  // A mistyped command: CLI11 would only say "A subcommand is required".
  if (argc > 1 && argv[1][0] != '-') {
    std::string names;
    bool known = false;
    for (const CLI::App* c : app.get_subcommands([](CLI::App*) { return true; })) {
      names += (names.empty() ? "" : ", ") + c->get_name();
      known = known || c->check_name(argv[1]);
    }
    if (!known) {
      std::cerr << "error: unknown command \"" << argv[1] << "\" (expected one of: " << names << ")\n";
      return 1;
    }
  }
  // Subcommands registered with callbacks (view, render) run inside parse().
  try {
    app.parse(argc, argv);
    args.command = deform_cmd;
    const auto thread_limit = threads.limit();
    if (*deform_cmd) return run_deform(mesh_path, constraints_path, args, stepping, {out_path, report_path, skeleton_out, regions_out},
                                       progress);
    if (*info_cmd) return run_info(mesh_path, info_json);
    if (*convert_cmd) return run_convert(mesh_path, out_path, orient);
    if (*skel_cmd) return run_skeleton_edges(mesh_path, args.skeleton_path, args, out_path);
    if (*extract_cmd) return run_extract_skeleton(mesh_path, extraction, out_path, curve_out, from_rig, progress);
    if (*demo_cmd) return run_demo(demo_dir);
  } catch (const CLI::ParseError& e) {
    // --help and --version (exit 0), and the errors that view and render have reported
    // themselves (CLI::RuntimeError: app.exit prints nothing for it).
    if (e.get_exit_code() == 0 || e.get_name() == "RuntimeError") return app.exit(e);
    // A usage error is an error like any other: `error: ...`, exit code 1 (the rule of docs/cli.md, Command line).
    // An option the command lacks: name the command, and the commands that have it
    // (CLI11 said "The following arguments were not expected: 0x0 --size").
    // (By type: CLI11 gives this error the app's name, not "ExtrasError".)
    if (dynamic_cast<const CLI::ExtrasError*>(&e) && app.get_subcommands().size() == 1) {
      const CLI::App* command = app.get_subcommands().front();
      for (const std::string& extra : command->remaining()) {
        if (extra.size() < 2 || extra[0] != '-' || std::isdigit(static_cast<unsigned char>(extra[1]))) continue;
        const std::string name = extra.substr(0, extra.find('='));  // (--size=640x480)
        std::string others;
        int count = 0;
        for (const CLI::App* c : app.get_subcommands([](CLI::App*) { return true; }))
          if (c != command && c->get_option_no_throw(name)) others += (count++ > 0 ? ", " : "") + c->get_name();
        std::cerr << "error: " << command->get_name() << " has no option " << name
                  << (count > 0 ? " (" + others + (count == 1 ? " has it)" : " have it)") : "") << "\nRun "
                  << command->get_name() << " --help for its options.\n";
        return 1;
      }
    }
    // An option given twice ("--iterations: At Most 1 required but received 2").
    const std::string message = e.what(), at_most = ": At Most 1 required but received ";
    if (const size_t at = message.find(at_most); dynamic_cast<const CLI::ArgumentMismatch*>(&e) && at != std::string::npos) {
      std::cerr << "error: " << message.substr(0, at) << " is given " << message.substr(at + at_most.size())
                << " times: give it once\n";
      return 1;
    }
    std::cerr << "error: " << message << "\nRun with --help for more information.\n";
    return 1;
  } catch (const app::Interrupted& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 128 + e.signal();  // as a shell reports a command that the signal ended: 130 for SIGINT
  } catch (const skelarap::Error& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  } catch (const std::bad_alloc&) {
    // "error: std::bad_alloc" said neither what ran out nor what to do about it.
    // A skeleton's points cost memory too (a chain of 20,000 short bones in a 1,794-vertex
    // capsule ran out where its mesh alone takes a few MB).
    const std::string skeleton_file = skeleton_spec_file(args.skeleton_path);
    std::cerr << "error: out of memory" << (mesh_path.empty() ? std::string() : " on " + mesh_path)
              << (skeleton_file.empty() ? std::string() : " with the skeleton " + skeleton_file)
              << ": this run needs more memory than the process may take (the machine's free memory, or a limit such "
                 "as ulimit -v); docs/robustness.md, \"Big meshes\", gives the memory of each command by mesh size\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const int status = run(argc, argv);
  // What a command prints (deform's report, info, --help) is its result for a script: when
  // it could not be written (a full disk, >/dev/full), the run must not pass for a success.
  errno = 0;
  std::cout.flush();  // (synced with stdio: fflush(stdout), which may fail first)
  const bool flushed = std::fflush(stdout) == 0;
  const int error = errno;
  if (flushed && !std::ferror(stdout) && std::cout) return status;
  std::cerr << "error: cannot write the standard output" << (error != 0 ? std::string(": ") + std::strerror(error) : "")
            << " (what the command printed is lost)\n";
  return 1;
}
