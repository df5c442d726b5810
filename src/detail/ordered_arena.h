#pragma once
// Memory whose addresses follow the order of the calls, for CGAL's skeletonization.
//
// CGAL's mean curvature flow copies the mesh into a Polyhedron_3, whose handles are
// pointers, and keeps the edges to collapse and split in std::sets ordered by those
// pointers. With the global heap the order of the collapses, and so the skeleton,
// followed whatever earlier work had left in the heap: the same mesh gave another curve
// skeleton on every call, and another one in every process once parallel loops had run.
// Given this allocator (CGAL_ALLOCATOR, defined before CGAL's headers in
// curve_skeleton.cpp), the polyhedron's elements come from one reserved, contiguous
// address range, handed out by a bump pointer and recycled through per-size LIFO free
// lists, and the range starts over empty for every extraction. Every address, and so
// every pointer comparison, is then a function of the calls the extraction itself
// made. (There is no Debian library for this: it is ~100 lines, and it is the only
// way to make CGAL's order reproducible without patching CGAL.)

#include <cstddef>
#include <mutex>

namespace skelarap::detail {

/// A scope in which ordered_allocate serves from the arena. One at a time in the
/// process (the constructor waits for any other scope to end); it starts from an empty
/// arena when no block from an earlier scope is still alive.
class OrderedArenaScope {
 public:
  OrderedArenaScope();
  ~OrderedArenaScope();
  OrderedArenaScope(const OrderedArenaScope&) = delete;
  OrderedArenaScope& operator=(const OrderedArenaScope&) = delete;

 private:
  std::unique_lock<std::mutex> lock_;
};

/// From the arena inside a scope (on the scope's thread); from ::operator new outside
/// one, or when the arena cannot be reserved (not Linux / mmap refused), so it never
/// fails where operator new would not.
void* ordered_allocate(std::size_t bytes);
/// Either kind of block: the address tells which.
void ordered_deallocate(void* p, std::size_t bytes) noexcept;

template <class T>
struct OrderedAllocator {
  using value_type = T;
  OrderedAllocator() = default;
  template <class U>
  OrderedAllocator(const OrderedAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) { return static_cast<T*>(ordered_allocate(n * sizeof(T))); }
  void deallocate(T* p, std::size_t n) noexcept { ordered_deallocate(p, n * sizeof(T)); }
  template <class U>
  bool operator==(const OrderedAllocator<U>&) const noexcept { return true; }
  template <class U>
  bool operator!=(const OrderedAllocator<U>&) const noexcept { return false; }
};

}  // namespace skelarap::detail
