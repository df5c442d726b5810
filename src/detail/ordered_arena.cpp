#include "detail/ordered_arena.h"

#include <skelarap/errors.h>

#include <algorithm>
#include <atomic>
#include <new>
#include <unordered_map>
#include <vector>

#ifdef __linux__
#include <sys/mman.h>
#endif

namespace skelarap::detail {

namespace {

// Address space only: pages are made writable as the bump pointer reaches them. The
// 70,802-vertex capsule's extraction peaks far below 1 GiB.
constexpr std::size_t kReserve = std::size_t{64} << 30;
constexpr std::size_t kCommitStep = std::size_t{16} << 20;
constexpr std::size_t kAlignment = 16;  // alignof(std::max_align_t) on x86-64

struct Arena {
  char* base = nullptr;
  bool reserve_tried = false;
  std::size_t committed = 0, used = 0;
  std::atomic<long> live{0};
  std::unordered_map<std::size_t, std::vector<void*>> free_lists;  // by rounded size

  bool owns(const void* p) const {
    const char* c = static_cast<const char*>(p);
    return base && c >= base && c < base + kReserve;
  }
  void reserve() {
    reserve_tried = true;
#ifdef __linux__
    void* p = mmap(nullptr, kReserve, PROT_NONE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
    if (p != MAP_FAILED) base = static_cast<char*>(p);
#endif
  }
  // Back to empty, the pages returned to the system (they read as zero when reused).
  void reset() {
    if (!base || live.load() != 0) return;
#ifdef __linux__
    if (used > 0) madvise(base, used, MADV_DONTNEED);
#endif
    used = 0;
    free_lists.clear();
  }
  void* bump(std::size_t size) {
    if (used + size > committed) {
      const std::size_t wanted = (used + size + kCommitStep - 1) / kCommitStep * kCommitStep;
      if (wanted > kReserve) return nullptr;
#ifdef __linux__
      if (mprotect(base + committed, wanted - committed, PROT_READ | PROT_WRITE) != 0) return nullptr;
#endif
      committed = wanted;
    }
    void* p = base + used;
    used += size;
    return p;
  }
};

Arena& arena() {
  static Arena* a = new Arena;  // never destroyed: blocks may be freed during exit
  return *a;
}

std::mutex& scope_mutex() {
  static std::mutex m;
  return m;
}

thread_local bool in_scope = false;

std::size_t rounded(std::size_t bytes) { return (std::max<std::size_t>(bytes, 1) + kAlignment - 1) / kAlignment * kAlignment; }

}  // namespace

OrderedArenaScope::OrderedArenaScope() : lock_(scope_mutex(), std::defer_lock) {
  // (From its own progress callback an extraction waited for itself for ever.)
  if (in_scope)
    throw InvalidInput("extract_skeleton called from inside a skeleton extraction on this thread (from its progress "
                       "callback): call it after the extraction returns");
  lock_.lock();
  Arena& a = arena();
  if (!a.reserve_tried) a.reserve();
  a.reset();
  in_scope = true;
}

OrderedArenaScope::~OrderedArenaScope() {
  in_scope = false;
  arena().reset();
}

void* ordered_allocate(std::size_t bytes) {
  Arena& a = arena();
  if (in_scope && a.base) {
    const std::size_t size = rounded(bytes);
    auto& list = a.free_lists[size];
    void* p = nullptr;
    if (!list.empty()) {
      p = list.back();
      list.pop_back();
    } else {
      p = a.bump(size);
    }
    if (p) {
      ++a.live;
      return p;
    }
  }
  return ::operator new(bytes);
}

void ordered_deallocate(void* p, std::size_t bytes) noexcept {
  if (!p) return;
  Arena& a = arena();
  if (!a.owns(p)) return ::operator delete(p);
  // A block freed outside its scope is only counted: the arena's next reset takes it back.
  if (in_scope) {
    try {
      a.free_lists[rounded(bytes)].push_back(p);
    } catch (...) {  // out of memory for the list: the block waits for the reset
    }
  }
  --a.live;
}

}  // namespace skelarap::detail
