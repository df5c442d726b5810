#pragma once
// Large buffers on transparent huge pages. On VMs a first touch of a fresh 4 KiB page
// costs ~10 µs: at 70k vertices the set-up's fresh buffers (adjacency, CHOLMOD's
// factor, the fused solve's copy) took more time in page faults than in arithmetic.
// Marking a large block for huge pages (madvise(MADV_HUGEPAGE), a hint: without THP
// or off Linux nothing changes) makes it 512x fewer faults. The layout of the data
// is the same either way.

#include <cstddef>
#include <cstdlib>
#include <memory>
#include <new>

namespace skelarap::detail {

/// Blocks below this are left alone.
inline constexpr std::size_t kLargeBlock = std::size_t{4} << 20;
/// The huge page size (x86-64 Linux).
inline constexpr std::size_t kHugePage = std::size_t{2} << 20;

/// Marks the 2 MiB-aligned part of [p, p + bytes) for huge pages when bytes ≥
/// kLargeBlock; call it before the block is first written.
void advise_huge_pages(void* p, std::size_t bytes);

/// v.reserve(n), then the new block marked for huge pages before anything is written
/// to it (a value-initializing resize would touch every 4 KiB page first).
template <class Vector>
void reserve_on_huge_pages(Vector& v, std::size_t n) {
  v.reserve(n);
  advise_huge_pages(v.data(), v.capacity() * sizeof(typename Vector::value_type));
}

/// Sets SuiteSparse's allocation hooks (CHOLMOD's factor and workspaces) to malloc,
/// calloc and realloc followed by advise_huge_pages (free stays free); once per
/// process, on the first call. Process-wide, but the same allocator underneath.
void use_huge_pages_in_cholmod();

/// std::allocator, except that blocks of kLargeBlock and more are 2 MiB-aligned and
/// marked for huge pages.
template <class T>
struct LargePageAllocator {
  using value_type = T;
  LargePageAllocator() = default;
  template <class U>
  LargePageAllocator(const LargePageAllocator<U>&) {}
  T* allocate(std::size_t n) {
    const std::size_t bytes = n * sizeof(T);
    if (bytes < kLargeBlock) return std::allocator<T>{}.allocate(n);
    const std::size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
    void* p = std::aligned_alloc(kHugePage, rounded);
    if (!p) throw std::bad_alloc();
    advise_huge_pages(p, rounded);
    return static_cast<T*>(p);
  }
  void deallocate(T* p, std::size_t n) {
    if (n * sizeof(T) < kLargeBlock) std::allocator<T>{}.deallocate(p, n);
    else std::free(p);
  }
  template <class U>
  bool operator==(const LargePageAllocator<U>&) const { return true; }
};

}  // namespace skelarap::detail
