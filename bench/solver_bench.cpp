// Microbenchmark of the global step's parts on the protocol capsules: the
// fill-reducing ordering, CHOLMOD's symbolic analysis + numeric factorization (with
// the order given), the copy into the fused solve, and the 3-column solve (fused on
// 2 threads against cholmod_solve2, alternating in the same process). The matrix is
// the ARAP system of the capsule bend: the cotangent Laplacian restricted to the free
// vertices (anchors z <= 0 and handles z >= 8 removed).
//
// Usage: solver_bench [--shared DIR] [--min-vertices N] [--max-vertices N] [--rounds R] [--setup-rounds S]
// Prints one JSON line per capsule.

#include "bench_main.h"
#include "detail/sparse_cholesky.h"
#include "protocol_system.h"

#include <skelarap/io.h>
#include <skelarap/laplacian.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <iostream>
#include <random>
#include <string>
#include <vector>

using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

}  // namespace

static int run_bench(int argc, char** argv) {
  CLI::App app{"skelarap solver parts benchmark (ordering, factorization, 3-column solve); prints JSON lines"};
  std::string shared = SKELARAP_SHARED_DIR;
  int max_vertices = 1 << 30, min_vertices = 0, rounds = 15, setup_rounds = 0;
  app.add_option("--shared", shared, "the shared folder with bench/")->capture_default_str();
  app.add_option("--min-vertices", min_vertices, "skip capsules smaller than this");
  app.add_option("--max-vertices", max_vertices, "skip capsules larger than this");
  app.add_option("--rounds", rounds, "timing rounds (medians are reported)")->capture_default_str();
  app.add_option("--setup-rounds", setup_rounds, "rounds of ordering + factorization (default: max(3, rounds / 5))");
  CLI11_PARSE(app, argc, argv);
  if (setup_rounds <= 0) setup_rounds = std::max(3, rounds / 5);

  for (int n : {434, 1794, 4034, 16226, 70802}) {
    if (n > max_vertices || n < min_vertices) continue;
    const std::string name = "capsule_" + std::to_string(n) + ".off";
    const skelarap::Mesh mesh = skelarap::read_mesh(shared + "/bench/meshes/" + name).mesh;
    const skelarap::bench::LowerCsc a = skelarap::bench::capsule_free_system(mesh);
    std::vector<double> t_order, t_factor, t_fused, t_reference, t_analyze, t_factorize, t_copy;
    std::vector<double> t_sequential, t_overlapped, t_overlapped_order;
    long nnz = 0;
    int parts = 0;
    skelarap::detail::SparseCholesky cholesky, overlapped;
    std::vector<int> order;
    for (int r = 0; r < setup_rounds; ++r) {
      // The order, then the factorization with it given (an order reused from an
      // earlier set-up is the second part alone) ...
      auto t0 = Clock::now();
      order = skelarap::detail::SparseCholesky::fill_reducing_order(a.n, a.start.data(), a.rows.data());
      t_order.push_back(seconds_since(t0));
      t0 = Clock::now();
      cholesky.factor_lower(a.n, a.start.data(), a.rows.data(), a.values.data(), order.empty() ? nullptr : order.data());
      t_factor.push_back(seconds_since(t0));
      t_sequential.push_back(t_order.back() + t_factor.back());
      const auto& parts_time = cholesky.last_timings();
      t_analyze.push_back(parts_time.analyze), t_factorize.push_back(parts_time.factorize), t_copy.push_back(parts_time.copy);
      // ... against both in one call, overlapped (a first set-up), alternating.
      t0 = Clock::now();
      overlapped.factor_lower(a.n, a.start.data(), a.rows.data(), a.values.data());
      t_overlapped.push_back(seconds_since(t0));
      t_overlapped_order.push_back(overlapped.last_timings().ordering);
    }
    nnz = cholesky.factor_nonzeros();
    parts = cholesky.parallel_parts();
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(-1, 1);
    Eigen::MatrixX3d B(a.n, 3), X(a.n, 3), Xr(a.n, 3);
    for (int i = 0; i < a.n; ++i)
      for (int c = 0; c < 3; ++c) B(i, c) = u(rng);
    const int reps = std::max(1, 200000 / std::max(1, a.n));
    for (int r = 0; r < rounds; ++r) {
      auto t0 = Clock::now();
      for (int k = 0; k < reps; ++k) cholesky.solve(B, X);
      t_fused.push_back(seconds_since(t0) / reps);
      t0 = Clock::now();
      for (int k = 0; k < reps; ++k) cholesky.solve_reference(B, Xr);
      t_reference.push_back(seconds_since(t0) / reps);
    }
    json line;
    line["mesh"] = name;
    line["unknowns"] = a.n;
    line["factor_nonzeros"] = nnz;
    line["parallel_parts"] = parts;
    line["factor_parts"] = cholesky.factor_parts();
    line["ordering_seconds"] = median(t_order);
    line["factorization_seconds"] = median(t_factor);  // analyze (order given) + factorize + copy
    line["analyze_seconds"] = median(t_analyze);
    line["cholmod_factorize_seconds"] = median(t_factorize);
    line["fused_set_seconds"] = median(t_copy);  // the copy into the fused solve
    // The first round alone: fresh memory (page faults), as a deformer's first set-up.
    line["first_factorization_seconds"] = t_factor.front();
    line["first_cholmod_factorize_seconds"] = t_factorize.front();
    line["first_fused_set_seconds"] = t_copy.front();
    line["fused_solve_seconds"] = median(t_fused);
    line["cholmod_solve_seconds"] = median(t_reference);
    line["cholmod_over_fused"] = median(t_reference) / median(t_fused);
    // The fastest rounds: on a shared machine the least disturbed, steadier than medians.
    line["fused_solve_fastest_seconds"] = *std::min_element(t_fused.begin(), t_fused.end());
    line["cholmod_solve_fastest_seconds"] = *std::min_element(t_reference.begin(), t_reference.end());
    line["solution_difference"] = (X - Xr).cwiseAbs().maxCoeff();
    // A first set-up: ordering then factorization, against the two overlapped.
    Eigen::MatrixX3d Xo(a.n, 3);
    overlapped.solve(B, Xo);
    line["overlapped"] = overlapped.last_timings().overlapped;  // false below kOverlapNodes free nodes: both runs sequential
    line["ordered_then_factored_seconds"] = median(t_sequential);
    line["overlapped_seconds"] = median(t_overlapped);
    line["overlapped_ordering_seconds"] = median(t_overlapped_order);
    line["overlap_speedup"] = median(t_sequential) / median(t_overlapped);
    line["overlapped_factor_nonzeros"] = overlapped.factor_nonzeros();
    line["overlapped_solution_difference"] = (Xo - X).cwiseAbs().maxCoeff() / X.cwiseAbs().maxCoeff();
    std::cout << line.dump() << std::endl;
  }
  return 0;
}

int main(int argc, char** argv) { return skelarap::bench::main_reporting_errors(run_bench, argc, argv); }
