// Microbenchmark of the figures the editor shows every frame: measure_deformation (which
// finds the rest mesh's edges and hinges each call) against DeformationMeter::measure
// (found once), alternating in the same process, on the protocol capsules bent by their
// handles' translation (the deformed positions are the rest ones sheared: the cost does
// not depend on the shape).
//
// Usage: metrics_bench [--shared DIR] [--max-vertices N] [--rounds R]
// Prints one JSON line per capsule.

#include "bench_main.h"

#include <skelarap/io.h>
#include <skelarap/metrics.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <iostream>
#include <string>
#include <vector>

using Clock = std::chrono::steady_clock;

namespace {
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

template <class F>
double seconds_of(F work, int reps) {
  const auto t0 = Clock::now();
  for (int k = 0; k < reps; ++k) work();
  return std::chrono::duration<double>(Clock::now() - t0).count() / reps;
}
}  // namespace

static int run_bench(int argc, char** argv) {
  CLI::App app{"skelarap deformation figures benchmark (measure_deformation against DeformationMeter); prints JSON lines"};
  std::string shared = SKELARAP_SHARED_DIR;
  int max_vertices = 1 << 30, rounds = 9;
  app.add_option("--shared", shared, "the shared folder with bench/")->capture_default_str();
  app.add_option("--max-vertices", max_vertices, "skip capsules larger than this");
  app.add_option("--rounds", rounds, "timing rounds (medians are reported)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  for (int n : {434, 1794, 4034, 16226, 70802}) {
    if (n > max_vertices) continue;
    const std::string name = "capsule_" + std::to_string(n) + ".off";
    const skelarap::Mesh mesh = skelarap::read_mesh(shared + "/bench/meshes/" + name).mesh;
    Eigen::MatrixX3d U = mesh.V;
    U.col(0) += 0.5 * U.col(2);
    const std::vector<int> constrained = {0};
    const Eigen::MatrixX3d targets = U.topRows(1);
    const int reps = std::max(1, 100000 / n);
    std::vector<double> t_function, t_meter, t_setup;
    double sink = 0;  // keeps the timed calls' results alive
    for (int r = 0; r < rounds; ++r) {
      t_function.push_back(seconds_of([&] { sink += skelarap::measure_deformation(mesh, U, constrained, targets).edge_error; }, reps));
      const auto t0 = Clock::now();
      const skelarap::DeformationMeter meter(mesh);
      t_setup.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
      t_meter.push_back(seconds_of([&] { sink += meter.measure(U, constrained, targets).edge_error; }, reps));
    }
    const skelarap::DeformationErrors a = skelarap::measure_deformation(mesh, U, constrained, targets);
    const skelarap::DeformationErrors b = skelarap::DeformationMeter(mesh).measure(U, constrained, targets);
    const bool same = a.volume == b.volume && a.edge_error == b.edge_error && a.handle_error == b.handle_error &&
                      a.folded.count == b.folded.count;
    nlohmann::json line = {{"mesh", name},
                           {"measure_deformation_seconds", median(t_function)},
                           {"meter_setup_seconds", median(t_setup)},
                           {"meter_measure_seconds", median(t_meter)},
                           {"function_over_meter", median(t_function) / median(t_meter)},
                           {"same_figures", same},
                           {"edge_error", sink / (2.0 * rounds * reps)}};
    std::cout << line.dump() << std::endl;
  }
  return 0;
}

int main(int argc, char** argv) { return skelarap::bench::main_reporting_errors(run_bench, argc, argv); }
