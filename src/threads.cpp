#include <skelarap/errors.h>
#include <skelarap/threads.h>

#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <string>

namespace skelarap {

int max_threads() {
  // A cap above the cores the process may use adds no thread: the default arena has one
  // per core (or per CPU of the affinity mask).
  const size_t cap = tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism);
  return static_cast<int>(std::min<size_t>(cap, static_cast<size_t>(tbb::this_task_arena::max_concurrency())));
}

struct ThreadLimit::Impl {
  tbb::global_control control;
  explicit Impl(int count) : control(tbb::global_control::max_allowed_parallelism, static_cast<size_t>(count)) {}
};

ThreadLimit::ThreadLimit(int count) {
  if (count < 1) throw InvalidInput("thread limit: must be an integer >= 1, got " + std::to_string(count));
  impl_ = std::make_unique<Impl>(count);
}

ThreadLimit::~ThreadLimit() = default;

std::unique_ptr<ThreadLimit> thread_limit_unless_zero(int count) {
  if (count < 0) throw InvalidInput("thread limit: must be an integer >= 0 (0: every core), got " + std::to_string(count));
  return count > 0 ? std::make_unique<ThreadLimit>(count) : nullptr;
}

}  // namespace skelarap
