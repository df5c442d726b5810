// skelarap's ARAP against CGAL's Surface_mesh_deformation (CGAL::ORIGINAL_ARAP, CGAL's
// default Eigen SparseLU solver and Eigen polar closest rotations) on the capsule bend
// of ../shared/bench/PROTOCOL.md, both in the same process run so that the ratio holds
// on a noisy, shared machine.
//
// Per capsule (smallest first):
//   1. setup, --setup-rounds times, alternating skelarap and CGAL (median reported):
//        skelarap: Deformer(mesh) + set_constraints  (weights, ordering, factorization)
//        CGAL:     Surface_mesh_deformation(mesh) + ROI + control vertices + targets
//                  + preprocess()                   (weights, Laplacian, SparseLU)
//      The conversion of the mesh to a CGAL::Surface_mesh is not counted (it is input).
//   2. errors after 3, 10 and 100 iterations of each (cumulative, from the rest mesh),
//      with skelarap's metrics (metrics.h): volume, edge and handle errors.
//   3. --timing-rounds rounds, alternating the two, of --timing-iterations warm-started
//      iterations each, or more on small meshes (--min-round-seconds) (skelarap:
//      solve(warm_start); CGAL: deform(k, 0), tolerance 0 so that no energy is evaluated). Time per iteration = round time / k; the median
//      over the rounds is seconds_per_iteration, the minimum is reported too.
//
// Output, JSON lines: one per (method, mesh) in the schema of skelarap_bench ("method":
// "arap" and "cgal-arap"), then one comparison line per mesh with "compare":
// "arap/cgal-arap", both methods' figures and speedup = CGAL time / skelarap time.
//
// Constraints in CGAL. The anchors (z <= 0) are by default left out of the region of
// interest: CGAL keeps a vertex outside the ROI at its position and treats those adjacent
// to the ROI as fixed rows (--cgal-anchors outside-roi, CGAL's documented idiom and the
// smaller system). --cgal-anchors control puts every vertex in the ROI and makes the
// anchors control vertices with their rest position as target (the same energy; a
// larger system). The handles are control vertices translated by the protocol's motion.
//
// Iteration counts. skelarap starts from its initial guess (the classical solve with
// R = I) and then runs n plain local + global iterations. CGAL starts from identity
// rotations and runs n times global + local, so its first global step is that same
// solve: after n CGAL iterations
// the surface has had n - 1 rotation updates, one fewer than skelarap's after n. The
// time per iteration is one local + one global step in both.
//
// Threads: skelarap's local step is parallel (TBB, all cores); CGAL's is sequential.
// Memory: both live in one process, so peak_rss_mb is the process's; rss_growth_mb is
// the resident memory a method's setup and solve added (malloc_trim before measuring).

#include <skelarap/constraints.h>
#include <skelarap/deformer.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/mesh.h>
#include <skelarap/metrics.h>
#include <skelarap/threads.h>

#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_deformation.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <regex>
#include <malloc.h>
#include <sys/resource.h>
#include <unistd.h>

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

using Kernel = CGAL::Simple_cartesian<double>;
using CgalMesh = CGAL::Surface_mesh<Kernel::Point_3>;
using CgalDeformation = CGAL::Surface_mesh_deformation<CgalMesh, CGAL::Default, CGAL::Default, CGAL::ORIGINAL_ARAP>;
using VertexIndex = CgalMesh::Vertex_index;

double seconds_since(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss / 1024.0;
}

double current_rss_mb() {
  malloc_trim(0);
  std::ifstream statm("/proc/self/statm");
  long pages_total = 0, pages_resident = 0;
  statm >> pages_total >> pages_resident;
  return pages_resident * (sysconf(_SC_PAGESIZE) / 1024.0) / 1024.0;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double minimum(const std::vector<double>& v) { return v.empty() ? 0 : *std::min_element(v.begin(), v.end()); }

CgalMesh to_cgal(const skelarap::Mesh& mesh) {
  CgalMesh sm;
  sm.reserve(mesh.vertex_count(), 3 * mesh.face_count() / 2, mesh.face_count());
  for (int i = 0; i < mesh.vertex_count(); ++i) sm.add_vertex(Kernel::Point_3(mesh.V(i, 0), mesh.V(i, 1), mesh.V(i, 2)));
  for (int f = 0; f < mesh.face_count(); ++f) {
    const auto face = sm.add_face(VertexIndex(mesh.F(f, 0)), VertexIndex(mesh.F(f, 1)), VertexIndex(mesh.F(f, 2)));
    if (face == CgalMesh::null_face()) throw skelarap::MeshError("CGAL::Surface_mesh rejected face " + std::to_string(f));
  }
  return sm;
}

Eigen::MatrixX3d positions(const CgalMesh& sm) {
  Eigen::MatrixX3d U(sm.number_of_vertices(), 3);
  for (VertexIndex v : sm.vertices()) {
    const auto& p = sm.point(v);
    U.row(static_cast<Eigen::Index>(v.idx())) << p.x(), p.y(), p.z();
  }
  return U;
}

enum class CgalAnchors { OutsideRoi, Control };

/// CGAL's side: its own copy of the mesh (deform() writes the positions into it).
struct CgalRun {
  CgalMesh sm;
  std::unique_ptr<CgalDeformation> deformation;
  double setup_seconds = 0;

  /// Builds the deformation object, selects ROI and control vertices, sets the
  /// targets and factors; the mesh is reset to its rest positions first.
  void setup(const skelarap::Mesh& mesh, const skelarap::ConstraintSet& set, const skelarap::ResolvedConstraints& c,
             CgalAnchors anchors) {
    deformation.reset();
    for (VertexIndex v : sm.vertices()) {
      const auto i = static_cast<Eigen::Index>(v.idx());
      sm.point(v) = Kernel::Point_3(mesh.V(i, 0), mesh.V(i, 1), mesh.V(i, 2));
    }
    const auto start = Clock::now();
    deformation = std::make_unique<CgalDeformation>(sm);
    std::vector<bool> anchor(mesh.vertex_count(), false), handle(mesh.vertex_count(), false);
    for (size_t k = 0; k < c.vertices.size(); ++k) (set.groups[c.group[k]].motion ? handle : anchor)[c.vertices[k]] = true;
    for (VertexIndex v : sm.vertices())
      if (anchors == CgalAnchors::Control || !anchor[v.idx()]) deformation->insert_roi_vertex(v);
    for (VertexIndex v : sm.vertices())
      if (handle[v.idx()] || (anchors == CgalAnchors::Control && anchor[v.idx()])) deformation->insert_control_vertex(v);
    if (!deformation->preprocess()) throw skelarap::SolverError("CGAL preprocess() failed (rank-deficient system)");
    for (size_t k = 0; k < c.vertices.size(); ++k) {
      const Eigen::Index r = static_cast<Eigen::Index>(k);
      if (deformation->is_control_vertex(VertexIndex(c.vertices[k])))
        deformation->set_target_position(VertexIndex(c.vertices[k]),
                                         Kernel::Point_3(c.targets(r, 0), c.targets(r, 1), c.targets(r, 2)));
    }
    setup_seconds = seconds_since(start);
  }

  void iterate(int iterations) { deformation->deform(static_cast<unsigned>(iterations), 0.0); }
};

/// skelarap's side.
struct SkelarapRun {
  std::unique_ptr<skelarap::Deformer> deformer;
  Eigen::MatrixX3d U;
  bool started = false;
  double setup_seconds = 0;

  void setup(const skelarap::Mesh& mesh, const skelarap::ResolvedConstraints& c) {
    deformer.reset();
    started = false;
    const auto start = Clock::now();
    skelarap::DeformOptions o;  // the bench's "arap": cotangent weights, hard constraints, classical global step
    o.method = skelarap::Method::Arap;
    deformer = std::make_unique<skelarap::Deformer>(mesh, o);
    deformer->set_constraints(c.vertices);
    setup_seconds = seconds_since(start);
  }

  void iterate(const skelarap::ResolvedConstraints& c, int iterations) {
    skelarap::SolveOptions so;
    so.iterations = iterations;
    so.warm_start = started;
    so.final_energy = false;
    so.anderson_window = 0;  // CGAL runs the plain local-global scheme: compare like with like
    deformer->solve(c.targets, U, so);
    started = true;
  }
};

json errors_json(const skelarap::Mesh& mesh, const Eigen::MatrixX3d& U, const skelarap::ResolvedConstraints& c) {
  const skelarap::DeformationErrors e = skelarap::measure_deformation(mesh, U, c.vertices, c.targets);
  return {{"volume_error", e.volume_error}, {"edge_error", e.edge_error}, {"handle_error", e.handle_error},
          {"folded_edges", e.folded.count}};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"skelarap ARAP vs CGAL Surface_mesh_deformation (ORIGINAL_ARAP) on the capsule bend of "
               "../shared/bench/PROTOCOL.md, in one run; prints JSON lines"};
  std::string shared = SKELARAP_SHARED_DIR;
  int max_vertices = 1 << 30, min_vertices = 0;
  int setup_rounds = 3, timing_rounds = 7, timing_iterations = 10;
  double min_round_seconds = 0.05;
  std::string anchors_name = "outside-roi";
  std::vector<int> checkpoints = {3, 10, 100};
  app.add_option("--shared", shared, "the shared folder with bench/")->capture_default_str();
  app.add_option("--max-vertices", max_vertices, "skip capsules larger than this");
  app.add_option("--min-vertices", min_vertices, "skip capsules smaller than this");
  app.add_option("--setup-rounds", setup_rounds, "setups per method, alternating (median reported)")->capture_default_str();
  app.add_option("--timing-rounds", timing_rounds, "timing rounds per method, alternating (median reported)")
      ->capture_default_str();
  app.add_option("--timing-iterations", timing_iterations, "warm-started iterations per timing round (at least)")
      ->capture_default_str();
  app.add_option("--min-round-seconds", min_round_seconds,
                 "more iterations per round on small meshes, so that skelarap's round lasts about this long")
      ->capture_default_str();
  app.add_option("--cgal-anchors", anchors_name,
                 "how CGAL holds the anchors: outside-roi (not in the region of interest) or control "
                 "(control vertices at their rest position)")
      ->check(CLI::IsMember({"outside-roi", "control"}))
      ->capture_default_str();
  app.add_option("--checkpoints", checkpoints, "iteration counts at which the errors are measured")->capture_default_str();
  int threads = 0;
  app.add_option("--threads", threads, "skelarap's worker threads (0: every core; CGAL's deformation is sequential)")
      ->capture_default_str()
      ->check(CLI::Range(0, 4096));
  CLI11_PARSE(app, argc, argv);
  const auto thread_limit = skelarap::thread_limit_unless_zero(threads);
  std::sort(checkpoints.begin(), checkpoints.end());
  checkpoints.erase(std::unique(checkpoints.begin(), checkpoints.end()), checkpoints.end());
  if (checkpoints.empty() || checkpoints.front() < 1) {
    std::cerr << "error: --checkpoints must be positive iteration counts" << std::endl;
    return 2;
  }
  setup_rounds = std::max(1, setup_rounds);
  timing_rounds = std::max(1, timing_rounds);
  timing_iterations = std::max(1, timing_iterations);
  const CgalAnchors anchors = anchors_name == "control" ? CgalAnchors::Control : CgalAnchors::OutsideRoi;

  try {
    const fs::path bench = fs::path(shared) / "bench";
    const skelarap::ConstraintSet set = skelarap::read_constraints(bench / "capsule_bend.constraints.json");
    std::map<int, fs::path> capsules;
    for (const auto& entry : fs::directory_iterator(bench / "meshes")) {
      std::smatch m;
      const std::string name = entry.path().filename().string();
      if (std::regex_match(name, m, std::regex(R"(capsule_(\d+)\.off)"))) capsules[std::stoi(m[1])] = entry.path();
    }
    for (const auto& [count, path] : capsules) {
      if (count > max_vertices || count < min_vertices) continue;
      const skelarap::Mesh mesh = skelarap::read_mesh(path).mesh;
      const skelarap::ResolvedConstraints c = skelarap::resolve_constraints(set, mesh.V, path.string());
      const std::string mesh_name = path.filename().string();

      // 1. setup, alternating.
      SkelarapRun ours;
      CgalRun cgal;
      cgal.sm = to_cgal(mesh);
      std::vector<double> our_setups, cgal_setups;
      double our_rss = 0, cgal_rss = 0;
      for (int round = 0; round < setup_rounds; ++round) {
        const double before_ours = current_rss_mb();
        ours.setup(mesh, c);
        our_setups.push_back(ours.setup_seconds);
        if (round == 0) our_rss = current_rss_mb() - before_ours;
        const double before_cgal = current_rss_mb();
        cgal.setup(mesh, set, c, anchors);
        cgal_setups.push_back(cgal.setup_seconds);
        if (round == 0) cgal_rss = current_rss_mb() - before_cgal;
      }

      // 2. errors at the checkpoints.
      json our_after = json::object(), cgal_after = json::object();
      std::vector<double> our_error_phase, cgal_error_phase;  // seconds per iteration, per checkpoint block
      int done = 0;
      for (int checkpoint : checkpoints) {
        const int n = checkpoint - done;
        double before = current_rss_mb();
        auto start = Clock::now();
        ours.iterate(c, n);
        our_error_phase.push_back(seconds_since(start) / n);
        if (done == 0) our_rss += current_rss_mb() - before;  // the solve's buffers
        our_after[std::to_string(checkpoint)] = errors_json(mesh, ours.U, c);
        before = current_rss_mb();
        start = Clock::now();
        cgal.iterate(n);
        cgal_error_phase.push_back(seconds_since(start) / n);
        if (done == 0) cgal_rss += current_rss_mb() - before;
        cgal_after[std::to_string(checkpoint)] = errors_json(mesh, positions(cgal.sm), c);
        done = checkpoint;
      }

      // 3. timing rounds, alternating; the same iteration count for both, raised on small
      // meshes so that a round is long against the timer and the scheduler.
      const double our_estimate = minimum(our_error_phase);
      int round_iterations = timing_iterations;
      if (our_estimate > 0 && min_round_seconds > 0)
        round_iterations = std::max(timing_iterations, static_cast<int>(std::min(1e5, std::ceil(min_round_seconds / our_estimate))));
      std::vector<double> our_times, cgal_times;
      for (int round = 0; round < timing_rounds; ++round) {
        auto start = Clock::now();
        ours.iterate(c, round_iterations);
        our_times.push_back(seconds_since(start) / round_iterations);
        start = Clock::now();
        cgal.iterate(round_iterations);
        cgal_times.push_back(seconds_since(start) / round_iterations);
      }
      const double peak = peak_rss_mb();
      const double our_t = median(our_times), cgal_t = median(cgal_times);
      const double our_setup = median(our_setups), cgal_setup = median(cgal_setups);

      auto method_line = [&](const std::string& method, const std::string& solver, double setup, double t,
                             const std::vector<double>& times, const json& after, double rss) {
        return json{{"method", method}, {"mesh", mesh_name}, {"vertices", mesh.vertex_count()},
                    {"faces", mesh.face_count()}, {"setup_seconds", setup}, {"solver", solver},
                    {"seconds_per_iteration", t}, {"min_seconds_per_iteration", minimum(times)},
                    {"timing_rounds", timing_rounds}, {"timing_iterations", round_iterations},
                    {"after", after}, {"rss_growth_mb", rss}, {"peak_rss_mb", peak}, {"run", "cgal_bench"},
                    {"threads", skelarap::max_threads()}};
      };
      json our_line = method_line("arap", skelarap::Deformer::solver_backend(), our_setup, our_t, our_times, our_after, our_rss);
      json cgal_line = method_line("cgal-arap", "CGAL " CGAL_VERSION_STR " Surface_mesh_deformation ORIGINAL_ARAP, Eigen SparseLU/COLAMD",
                                   cgal_setup, cgal_t, cgal_times, cgal_after, cgal_rss);
      cgal_line["cgal_anchors"] = anchors_name;
      cgal_line["time_per_iteration_vs_arap"] = our_t > 0 ? cgal_t / our_t : 0.0;
      std::cout << our_line.dump() << '\n' << cgal_line.dump() << '\n';

      json compare = {{"compare", "arap/cgal-arap"},
                      {"mesh", mesh_name},
                      {"vertices", mesh.vertex_count()},
                      {"skelarap_seconds_per_iteration", our_t},
                      {"cgal_seconds_per_iteration", cgal_t},
                      {"speedup", our_t > 0 ? cgal_t / our_t : 0.0},
                      {"skelarap_min_seconds_per_iteration", minimum(our_times)},
                      {"cgal_min_seconds_per_iteration", minimum(cgal_times)},
                      {"skelarap_setup_seconds", our_setup},
                      {"cgal_setup_seconds", cgal_setup},
                      {"setup_speedup", our_setup > 0 ? cgal_setup / our_setup : 0.0},
                      {"skelarap_after", our_after},
                      {"cgal_after", cgal_after},
                      {"skelarap_rss_growth_mb", our_rss},
                      {"cgal_rss_growth_mb", cgal_rss},
                      {"peak_rss_mb", peak},
                      {"cgal_anchors", anchors_name},
                      {"timing_rounds", timing_rounds},
                      {"timing_iterations", round_iterations},
                      {"setup_rounds", setup_rounds}};
      std::cout << compare.dump() << std::endl;
    }
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}
