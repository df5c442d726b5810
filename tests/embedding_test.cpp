// The library inside a host program's own parallelism.

#include "test_util.h"

#include <skelarap/deformer.h>

#include <tbb/parallel_for.h>
#include <tbb/task_group.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <thread>

#include <sys/wait.h>
#include <unistd.h>

using namespace skelarap;

// The caller's tbb::parallel_for: one item sets up and solves a Deformer while another
// cancels the loop (as an exception in it does). Bound to the caller's context, the
// library's own loops were cancelled with it: set-ups and solves returned without a
// word with parts undone (U 6 off the right shape in 6 of 10 trials on the 16,226-vertex
// capsule; a crash in the ordering's factor of one side).
TEST(Embedding, ACancelledCallersLoopDoesNotCutTheLibrarysWorkShort) {
  SKELARAP_SHARED_MESH(m, "bench/meshes/capsule_4034.off");
  const auto c = test::capsule_bend(m);
  SolveOptions so;
  so.iterations = 30;
  Eigen::MatrixX3d reference;
  {
    Deformer d(m, DeformOptions{});
    d.set_constraints(c.vertices);
    d.solve(c.targets, reference, so);
  }
  for (int trial = 0; trial < 5; ++trial) {
    SCOPED_TRACE(trial);
    Deformer d(m, DeformOptions{});
    Eigen::MatrixX3d U;
    std::atomic<bool> started{false}, finished{false};
    tbb::task_group_context callers;
    tbb::parallel_for(0, 2, 1, [&](int item) {
      if (item == 0) {
        started = true;
        d.set_constraints(c.vertices);
        d.solve(c.targets, U, so);
        finished = true;
      } else {
        while (!started) std::this_thread::yield();
        while (!finished) callers.cancel_group_execution(), std::this_thread::yield();
      }
    }, tbb::simple_partitioner(), callers);
    if (!finished) GTEST_SKIP() << "the caller's loop ran its items one after the other";
    EXPECT_EQ(test::max_distance(U, reference), 0);
    Eigen::MatrixX3d again;
    d.solve(c.targets, again, so);  // the factor it made there is whole
    EXPECT_EQ(test::max_distance(again, reference), 0);
  }
}

// A fork while another thread held the library's METIS lock left the child with the
// lock held: its first set-up waited for ever (5 of 8 forks during set-ups).
TEST(Embedding, AChildForkedDuringASetUpCanSetUpItself) {
#if defined(__SANITIZE_ADDRESS__)
  // (The sanitizer's runtime holds locks of its own across a fork: a child hung there in
  // 1 of 6 forks with the library's lock taken care of.)
  GTEST_SKIP() << "fork with threads under AddressSanitizer";
#endif
  const Mesh big = make_capsule(1, 8, 48, 96), small = make_capsule(1, 8, 8, 12);
  const auto c_big = test::capsule_bend(big);
  const auto c_small = test::capsule_bend(small);
  std::atomic<bool> stop{false};
  std::thread setups([&] {
    while (!stop) {
      Deformer d(big);
      d.set_constraints(c_big.vertices);
    }
  });
  int hung = 0, failed = 0;
  for (int k = 0; k < 6; ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(3 + 7 * k));
    const pid_t child = fork();
    if (child == 0) {
      alarm(20);  // a hang ends the child by SIGALRM, not the test run
      Deformer d(small);  // (small enough to set up on this thread alone, without TBB's workers)
      d.set_constraints(c_small.vertices);
      _exit(0);
    }
    ASSERT_GT(child, 0);
    int status = 0;
    waitpid(child, &status, 0);
    hung += WIFSIGNALED(status) && WTERMSIG(status) == SIGALRM;
    failed += !(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  }
  stop = true;
  setups.join();
  EXPECT_EQ(hung, 0);
  EXPECT_EQ(failed, 0);
}
