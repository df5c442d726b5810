// run_trapping_abort: a C call that aborts the process (METIS 5.1's
// METIS_ComputeVertexSeparator on a failed allocation: gk_errexit's raise(SIGABRT))
// returns instead, and the SIGABRT disposition is left as it was.

#include "detail/abort_trap.h"

#include <gtest/gtest.h>

#include <csignal>
#include <thread>

namespace {

int returns_seven(void*) { return 7; }

// As GKlib's gk_malloc does when malloc fails: gk_errexit(SIGMEM = SIGABRT, ...).
int aborts_like_gk_errexit(void* calls) {
  ++*static_cast<int*>(calls);
  std::raise(SIGABRT);
  return 0;  // not reached
}

void (*abort_disposition())(int) {
  struct sigaction now {};
  sigaction(SIGABRT, nullptr, &now);
  return now.sa_handler;
}

}  // namespace

TEST(AbortTrap, AnAbortingCallReturnsTheGivenStatusAndTheProcessLivesOn) {
  const auto before = abort_disposition();
  int calls = 0;
  EXPECT_EQ(skelarap::detail::run_trapping_abort(aborts_like_gk_errexit, &calls, -3), -3);
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(abort_disposition(), before);
  // Again, and on another thread (the set-up's ordering runs on TBB's threads).
  std::thread t([&] { EXPECT_EQ(skelarap::detail::run_trapping_abort(aborts_like_gk_errexit, &calls, -4), -4); });
  t.join();
  EXPECT_EQ(calls, 2);
  EXPECT_EQ(abort_disposition(), before);
}

TEST(AbortTrap, ACallThatReturnsGivesItsOwnStatus) {
  EXPECT_EQ(skelarap::detail::run_trapping_abort(returns_seven, nullptr, -1), 7);
}
