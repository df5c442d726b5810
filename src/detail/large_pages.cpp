#include "detail/large_pages.h"

#ifdef SKELARAP_HAVE_CHOLMOD
#include <SuiteSparse_config.h>
#endif

#include <sys/mman.h>

#include <cstdint>
#include <cstdlib>
#include <mutex>
#include <new>

namespace skelarap::detail {

void advise_huge_pages(void* p, std::size_t bytes) {
#ifdef MADV_HUGEPAGE
  if (!p || bytes < kLargeBlock) return;
  const auto begin = reinterpret_cast<std::uintptr_t>(p);
  const std::uintptr_t first = (begin + kHugePage - 1) / kHugePage * kHugePage;
  const std::uintptr_t last = (begin + bytes) / kHugePage * kHugePage;
  if (last > first) madvise(reinterpret_cast<void*>(first), last - first, MADV_HUGEPAGE);
#else
  (void)p, (void)bytes;
#endif
}

#ifdef SKELARAP_HAVE_CHOLMOD
namespace {
void* huge_malloc(std::size_t bytes) {
  void* p = std::malloc(bytes);
  advise_huge_pages(p, bytes);
  return p;
}
void* huge_calloc(std::size_t count, std::size_t size) {
  void* p = std::calloc(count, size);  // a large calloc is fresh zero pages: not touched yet
  advise_huge_pages(p, count * size);
  return p;
}
void* huge_realloc(void* old, std::size_t bytes) {
  void* p = std::realloc(old, bytes);
  advise_huge_pages(p, bytes);
  return p;
}
}  // namespace
#endif

void use_huge_pages_in_cholmod() {
#ifdef SKELARAP_HAVE_CHOLMOD
  static std::once_flag once;
  std::call_once(once, [] {
    SuiteSparse_config.malloc_func = huge_malloc;
    SuiteSparse_config.calloc_func = huge_calloc;
    SuiteSparse_config.realloc_func = huge_realloc;
    SuiteSparse_config.free_func = std::free;
  });
#endif
}

}  // namespace skelarap::detail
