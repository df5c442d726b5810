// Benchmark of ../shared/bench/PROTOCOL.md: the capsule bend on every capsule, for
// every method, in one run. Prints one JSON line per (method, mesh) with the set-up
// time, the time per iteration and the errors after 3, 10 and 100 iterations, plus
// the ratio of each method's time per iteration to plain ARAP's on the same mesh.

#include <skelarap/deform.h>
#include <skelarap/io.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <iostream>
#include <map>
#include <regex>
#include <sys/resource.h>

namespace fs = std::filesystem;
using nlohmann::json;
using namespace skelarap;
using Clock = std::chrono::steady_clock;

namespace {

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss / 1024.0;
}

struct Variant {
  std::string name;
  DeformOptions options;
};

json run(const Mesh& mesh, const ResolvedConstraints& c, const Skeleton& skeleton, const Variant& v,
         const std::vector<int>& checkpoints) {
  const auto start = Clock::now();
  SkeletonEdges skeleton_edges;
  const bool with_skeleton = v.options.method == Method::SkeletonArap;
  if (with_skeleton) skeleton_edges = correlate_skeleton(mesh, skeleton);
  Deformer d(mesh, v.options, with_skeleton ? &skeleton_edges : nullptr);
  d.set_constraints(c.vertices);
  const double setup = std::chrono::duration<double>(Clock::now() - start).count();

  json line = {{"method", v.name}, {"vertices", mesh.vertex_count()}, {"faces", mesh.face_count()},
               {"setup_seconds", setup}, {"solver", Deformer::solver_backend()}};
  if (with_skeleton) {
    line["skeleton_points"] = skeleton_edges.points.rows();
    line["skeleton_edges"] = skeleton_edges.edges.size();
  }
  Eigen::MatrixX3d U;
  SolveOptions so;
  so.final_energy = false;
  int done = 0;
  double iteration_seconds = 0;
  json after = json::object();
  for (int checkpoint : checkpoints) {
    if (v.options.method == Method::Lse && done > 0) break;
    so.iterations = checkpoint - done;
    so.warm_start = done > 0;
    const SolveReport r = d.solve(c.targets, U, so);
    iteration_seconds += r.seconds_per_iteration * r.iterations;
    done = checkpoint;
    const DeformationErrors e = measure_deformation(mesh, U, c.vertices, c.targets);
    json at = {{"volume_error", e.volume_error}, {"edge_error", e.edge_error}, {"handle_error", e.handle_error}};
    if (with_skeleton) at["skeleton_edge_error"] = skeleton_edge_length_error(skeleton_edges, mesh.V, U, d.skeleton_positions());
    after[v.options.method == Method::Lse ? "0" : std::to_string(checkpoint)] = at;
  }
  line["seconds_per_iteration"] = v.options.method == Method::Lse ? 0.0 : iteration_seconds / done;
  line["after"] = after;
  return line;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"skelarap benchmark (capsule bend of ../shared/bench/PROTOCOL.md); prints JSON lines"};
  std::string shared = SKELARAP_SHARED_DIR;
  int max_vertices = 1 << 30;
  std::vector<std::string> only;
  app.add_option("--shared", shared, "the shared folder with bench/")->capture_default_str();
  app.add_option("--max-vertices", max_vertices, "skip capsules larger than this");
  app.add_option("--methods", only, "variants to run (lse arap skeleton-arap skeleton-arap-one-way)");
  CLI11_PARSE(app, argc, argv);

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
  auto add = [&](const std::string& name, Method method, Coupling coupling = Coupling::TwoWay) {
    if (!only.empty() && std::find(only.begin(), only.end(), name) == only.end()) return;
    DeformOptions o;
    o.method = method;
    o.coupling = coupling;
    variants.push_back({name, o});
  };
  add("lse", Method::Lse);
  add("arap", Method::Arap);
  add("skeleton-arap", Method::SkeletonArap);
  add("skeleton-arap-one-way", Method::SkeletonArap, Coupling::OneWay);

  for (const auto& [count, path] : capsules) {
    if (count > max_vertices) continue;
    const Mesh mesh = read_mesh(path).mesh;
    const ResolvedConstraints c = resolve_constraints(constraints, mesh.V, path.string());
    double arap_time = 0;
    for (const Variant& v : variants) {
      json line = run(mesh, c, skeleton, v, {3, 10, 100});
      line["mesh"] = path.filename().string();
      if (v.name == "arap") arap_time = line["seconds_per_iteration"];
      if (arap_time > 0 && v.options.method == Method::SkeletonArap)
        line["time_per_iteration_vs_arap"] = line["seconds_per_iteration"].get<double>() / arap_time;
      line["peak_rss_mb"] = peak_rss_mb();
      std::cout << line.dump() << std::endl;
    }
  }
  return 0;
}
