#include "detail/abort_trap.h"

#include <csetjmp>
#include <csignal>
#include <mutex>

namespace skelarap::detail {
namespace {
thread_local sigjmp_buf* trap = nullptr;  // set while this thread runs a trapped call

extern "C" void jump_out_of_abort(int) {
  if (trap) siglongjmp(*trap, 1);
  // Another thread's abort: default action, as without the trap.
  std::signal(SIGABRT, SIG_DFL);
  std::raise(SIGABRT);
}

std::mutex& trap_mutex() {
  static std::mutex m;
  return m;
}
}  // namespace

int run_trapping_abort(int (*call)(void*), void* context, int aborted) {
  const std::lock_guard<std::mutex> lock(trap_mutex());
  struct sigaction handler {}, previous {};
  handler.sa_handler = jump_out_of_abort;
  sigemptyset(&handler.sa_mask);
  if (sigaction(SIGABRT, &handler, &previous) != 0) return call(context);
  sigjmp_buf here;
  volatile int status = aborted;
  if (sigsetjmp(here, 1) == 0) {
    trap = &here;
    status = call(context);
  }
  trap = nullptr;
  sigaction(SIGABRT, &previous, nullptr);
  return status;
}

}  // namespace skelarap::detail
