#include "detail/abort_trap.h"

#include <csetjmp>
#include <csignal>
#include <mutex>

namespace skelarap::detail {
namespace {
thread_local sigjmp_buf* trap = nullptr;  // set while this thread runs a trapped call
struct sigaction host_handler {};          // the disposition the trapped call replaced

extern "C" void jump_out_of_abort(int, siginfo_t*, void*) {
  if (trap) siglongjmp(*trap, 1);
  // Another thread's abort: the disposition it would have met without the trap, put back
  // and the signal raised again, to arrive when this handler returns (it is blocked
  // here) with the host's own flags and mask. (Taking the default, a host program's
  // crash reporter ran in 3 of 10 such aborts; called from here as a function, one that
  // resets itself and raises again would have come back here.)
  sigaction(SIGABRT, &host_handler, nullptr);
  raise(SIGABRT);
}

std::mutex& trap_mutex() {
  static std::mutex m;
  return m;
}
}  // namespace

int run_trapping_abort(int (*call)(void*), void* context, int aborted) {
  const std::lock_guard<std::mutex> lock(trap_mutex());
  struct sigaction handler {}, previous {};
  handler.sa_sigaction = jump_out_of_abort;
  handler.sa_flags = SA_SIGINFO;
  sigemptyset(&handler.sa_mask);
  if (sigaction(SIGABRT, nullptr, &host_handler) != 0) return call(context);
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
