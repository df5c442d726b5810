#pragma once
// Parallel loops over nodes, on oneTBB. TBB rather than OpenMP here: OpenMP's
// spin-waiting barrier made an ARAP iteration 10x slower whenever the machine was busy
// (a descheduled thread stalls every region), while TBB's work stealing lets the
// running threads take over the rest of the range.

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <array>
#include <vector>

namespace skelarap::detail {

/// The context every parallel algorithm of the library runs in (pass `.context` as the
/// last argument): isolated from the caller's. Bound to it, as TBB binds by default, a
/// caller's cancellation (its own parallel_for ended by an exception in another item)
/// cut our loops short: solves and factors came back wrong without a word, or crashed
/// (test Embedding.ACancelledCallersLoopDoesNotCutTheLibrarysWorkShort).
struct IsolatedContext {
  tbb::task_group_context context{tbb::task_group_context::isolated};
};

/// Runs body(i) for i in [0, n): serially below `serial_below`, where starting the
/// workers costs more than it saves, else in parallel chunks of about `grain`.
template <class Body>
void parallel_for_each(int n, const Body& body, int serial_below = 4096, int grain = 256) {
  if (n < serial_below) {
    for (int i = 0; i < n; ++i) body(i);
    return;
  }
  IsolatedContext isolated;
  tbb::parallel_for(tbb::blocked_range<int>(0, n, grain), [&](const tbb::blocked_range<int>& r) {
    for (int i = r.begin(); i != r.end(); ++i) body(i);
  }, isolated.context);
}

/// Runs body(lo, hi) over a partition of [0, n) into ranges of about `grain` or more:
/// serially as body(0, n) below `serial_below`. For loops that work on blocks of nodes
/// at once (the batched rotations).
template <class Body>
void parallel_for_blocks(int n, const Body& body, int serial_below, int grain) {
  if (n < serial_below) {
    if (n > 0) body(0, n);
    return;
  }
  IsolatedContext isolated;
  tbb::parallel_for(tbb::blocked_range<int>(0, n, grain), [&](const tbb::blocked_range<int>& r) { body(r.begin(), r.end()); },
                    isolated.context);
}

}  // namespace skelarap::detail

namespace skelarap::detail {

/// Σ over [0, n) of body(lo, hi) (an array of K sums over items lo..hi-1), computed in
/// parallel over blocks of `block` items and added in block order, so the result is the
/// same for any number of threads. `partial` is scratch of ≥ ceil(n / block) entries
/// (sized by the caller once, so that nothing is allocated here).
template <size_t K, class Body>
std::array<double, K> parallel_block_sum(int n, int block, std::vector<std::array<double, K>>& partial, const Body& body) {
  const int blocks = (n + block - 1) / block;
  parallel_for_blocks(
      blocks,
      [&](int b0, int b1) {
        for (int b = b0; b < b1; ++b) partial[b] = body(b * block, std::min(n, (b + 1) * block));
      },
      2, 1);
  std::array<double, K> total{};
  for (int b = 0; b < blocks; ++b)
    for (size_t k = 0; k < K; ++k) total[k] += partial[b][k];
  return total;
}

}  // namespace skelarap::detail
