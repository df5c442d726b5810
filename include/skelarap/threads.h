#pragma once
/// \file threads.h
/// How many threads the library's parallel loops use: those of a Deformer's set-up
/// (weights, ordering, factorization) and iterations (local step, right-hand side,
/// two-part solve, volume constraint), of the skeleton correlation and of
/// DeformationMeter::measure. By default they use every core the process may run on. A
/// program that runs several deformers side by side, or shares the machine, caps them
/// with a ThreadLimit.
/// The results do not depend on the number of threads: the parallel sums are added in a
/// fixed order (test `Threads.OneThreadGivesTheResultsOfAllToTheBit`).

#include <memory>

namespace skelarap {

/// The number of threads the library's parallel loops may use now: every core the
/// process may run on, or the smallest cap of the ThreadLimits alive.
int max_threads();

/// Caps the library's worker threads at `count` (>= 1; 1: every loop runs on the calling
/// thread) for as long as it lives, in the whole process. With several alive, the
/// smallest cap holds. oneTBB reads no environment variable for this (unlike OpenMP's
/// OMP_NUM_THREADS), so this is the way to set it; the CLI's `--threads N` makes one.
/// Throws InvalidInput for a count below 1.
class ThreadLimit {
 public:
  explicit ThreadLimit(int count);
  ~ThreadLimit();
  ThreadLimit(const ThreadLimit&) = delete;
  ThreadLimit& operator=(const ThreadLimit&) = delete;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// A ThreadLimit of `count`, or none for 0 (every core): the rule of the CLI's and the
/// benches' `--threads N` and of Python's set_max_threads. Throws InvalidInput for a
/// negative count.
std::unique_ptr<ThreadLimit> thread_limit_unless_zero(int count);

}  // namespace skelarap
