// Microbenchmark of the ARAP local step's closest rotation: JacobiSVD
// (detail::closest_rotation_svd) against Horn's quaternion method
// (detail::closest_rotation), single threaded, on sets of covariances S. Prints one
// JSON line per set: nanoseconds per call of each method (median of several runs,
// the two methods alternating within the same process; *_ns_per_call in thread CPU
// time, *_wall_ns_per_call in wall time), their ratios, the fast path's fallback rate
// and mean Halley iterations, and the largest difference of the two results; then the
// batched detail::closest_rotations with each SIMD kernel this CPU runs
// (batch_<kernel>_ns_per_call, its speedup over the scalar fast path and its largest
// difference from JacobiSVD's result).
//
// Usage: rotation_bench [covariances per set (default 20000)] [runs (default 15)]

#include "detail/rotation.h"

#include <nlohmann/json.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <random>
#include <string>
#include <time.h>
#include <vector>

using nlohmann::json;
using skelarap::detail::closest_rotation;
using skelarap::detail::closest_rotation_svd;
using Clock = std::chrono::steady_clock;
using Covariances = std::vector<Eigen::Matrix3d>;

namespace {

Eigen::Matrix3d random_rotation(std::mt19937& rng, double angle_scale) {
  std::normal_distribution<double> g;
  const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  return Eigen::AngleAxisd(angle_scale * g(rng), axis).toRotationMatrix();
}

// S = Σ w e e'ᵀ of a vertex with 6 neighbours roughly evenly spaced in its tangent
// plane (a little out of plane), cotangent-like positive weights, deformed by a light
// rotation and stretch plus noise: what the local step sees mid-solve. `planar`
// keeps the rest one-ring exactly flat (rank-2 S, e.g. a grid vertex).
Covariances one_rings(int count, unsigned seed, bool planar) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> weight(0.2, 1.5);
  Covariances out;
  out.reserve(count);
  for (int i = 0; i < count; ++i) {
    const Eigen::Matrix3d frame = random_rotation(rng, 3.0);  // orientation of the tangent plane
    const Eigen::Matrix3d stretch = Eigen::Matrix3d::Identity() + 0.05 * Eigen::Matrix3d::NullaryExpr([&] { return g(rng); });
    const Eigen::Matrix3d A = random_rotation(rng, 0.3) * stretch;
    Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
    for (int k = 0; k < 6; ++k) {
      const double angle = k * M_PI / 3 + 0.15 * g(rng);
      const double length = 1 + 0.2 * g(rng);
      const Eigen::Vector3d e = frame * Eigen::Vector3d(length * std::cos(angle), length * std::sin(angle),
                                                        planar ? 0.0 : 0.1 * g(rng));
      const Eigen::Vector3d deformed = A * e + 0.01 * Eigen::Vector3d(g(rng), g(rng), g(rng));
      S += weight(rng) * e * deformed.transpose();
    }
    out.push_back(S);
  }
  return out;
}

// Gaussian random 3x3 matrices: no structure, half of them with det < 0.
Covariances gaussian(int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  Covariances out(count);
  for (Eigen::Matrix3d& S : out) S = Eigen::Matrix3d::NullaryExpr([&] { return g(rng); });
  return out;
}

// Nanoseconds per call of one pass of f over the set, in wall time and in this
// thread's CPU time (which leaves out the time spent descheduled, and so is steadier
// on a busy machine); `sink` defeats dead-code removal.
struct Timing {
  double wall_ns, cpu_ns;
};

double thread_cpu_ns() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return 1e9 * static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_nsec);
}

template <class F>
Timing time_pass(const Covariances& set, F f, double& sink) {
  const double cpu_start = thread_cpu_ns();
  const auto start = Clock::now();
  double acc = 0;
  for (const Eigen::Matrix3d& S : set) acc += f(S).trace();
  const double wall = std::chrono::duration<double, std::nano>(Clock::now() - start).count();
  const double cpu = thread_cpu_ns() - cpu_start;
  sink += acc;
  const double n = static_cast<double>(set.size());
  return {wall / n, cpu / n};
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

json bench(const std::string& name, const Covariances& set, int runs) {
  const auto svd = [](const Eigen::Matrix3d& S) { return closest_rotation_svd(S); };
  const auto fast = [](const Eigen::Matrix3d& S) { return closest_rotation(S); };
  double sink = 0;
  time_pass(set, svd, sink);  // warm-up
  time_pass(set, fast, sink);
  std::vector<double> svd_wall, svd_cpu, fast_wall, fast_cpu;
  for (int r = 0; r < runs; ++r) {  // alternating, so that both see the same machine load
    const Timing a = time_pass(set, svd, sink), b = time_pass(set, fast, sink);
    svd_wall.push_back(a.wall_ns), svd_cpu.push_back(a.cpu_ns);
    fast_wall.push_back(b.wall_ns), fast_cpu.push_back(b.cpu_ns);
  }
  skelarap::detail::RotationStats stats;
  double max_difference = 0;
  for (const Eigen::Matrix3d& S : set)
    max_difference = std::max(max_difference, (closest_rotation(S, stats) - closest_rotation_svd(S)).cwiseAbs().maxCoeff());
  const double calls = static_cast<double>(stats.calls);
  // The batched version, per kernel: one pass over the set into `out`.
  json batch = json::object();
  std::vector<Eigen::Matrix3d> out(set.size());
  using skelarap::detail::RotationKernel;
  for (RotationKernel k : {RotationKernel::Scalar, RotationKernel::Avx2, RotationKernel::Avx512}) {
    if (!skelarap::detail::rotation_kernel_supported(k)) continue;
    auto pass = [&] {
      const double cpu_start = thread_cpu_ns();
      skelarap::detail::closest_rotations(set.data(), out.data(), static_cast<int>(set.size()), k);
      const double cpu = thread_cpu_ns() - cpu_start;
      for (const Eigen::Matrix3d& R : out) sink += R(0, 0);
      return cpu / static_cast<double>(set.size());
    };
    pass();  // warm-up
    std::vector<double> cpu;
    for (int r = 0; r < runs; ++r) cpu.push_back(pass());
    double difference = 0;
    for (size_t i = 0; i < set.size(); ++i) difference = std::max(difference, (out[i] - closest_rotation_svd(set[i])).cwiseAbs().maxCoeff());
    const std::string name = std::string("batch_") + skelarap::detail::to_string(k);
    batch[name + "_ns_per_call"] = median(cpu);
    batch[name + "_speedup_vs_fast"] = median(fast_cpu) / median(cpu);
    batch[name + "_max_abs_difference"] = difference;
  }
  json line = {{"bench", "closest_rotation"},
          {"set", name},
          {"calls", set.size()},
          {"runs", runs},
          {"svd_ns_per_call", median(svd_cpu)},
          {"fast_ns_per_call", median(fast_cpu)},
          {"speedup", median(svd_cpu) / median(fast_cpu)},
          {"svd_wall_ns_per_call", median(svd_wall)},
          {"fast_wall_ns_per_call", median(fast_wall)},
          {"wall_speedup", median(svd_wall) / median(fast_wall)},
          {"fallback_rate", static_cast<double>(stats.fallbacks) / calls},
          {"mean_halley_iterations", static_cast<double>(stats.root_iterations) / calls},
          {"max_abs_difference", max_difference}};
  line.update(batch);
  line["checksum"] = sink;
  return line;
}

}  // namespace

int main(int argc, char** argv) {
  const int count = argc > 1 ? std::atoi(argv[1]) : 20000;
  const int runs = argc > 2 ? std::atoi(argv[2]) : 15;
  if (count <= 0 || runs <= 0) {
    std::cerr << "usage: rotation_bench [covariances per set > 0] [runs > 0]\n";
    return 2;
  }
  std::cout << bench("one_ring", one_rings(count, 1, false), runs).dump() << '\n';
  std::cout << bench("one_ring_planar", one_rings(count, 2, true), runs).dump() << '\n';
  std::cout << bench("gaussian", gaussian(count, 3), runs).dump() << '\n';
}
