// A std::vector whose storage starts on a cache line: the step's 4-lane loads of Θ and ξ never
// straddle one (an 8- or 16-byte offset made dot_columns ~40 % slower, docs/performance.md §1).
#pragma once

#include <cstddef>
#include <new>
#include <vector>

namespace rigdrive::control::detail {

template <class T, std::size_t Alignment = 64>
struct CacheLineAllocator {
  using value_type = T;
  CacheLineAllocator() noexcept = default;
  template <class U>
  explicit CacheLineAllocator(const CacheLineAllocator<U, Alignment>& /*other*/) noexcept {}
  template <class U>
  struct rebind {
    using other = CacheLineAllocator<U, Alignment>;
  };
  T* allocate(std::size_t n) {
    return static_cast<T*>(::operator new (n * sizeof(T), std::align_val_t{Alignment}));
  }
  void deallocate(T* p, std::size_t /*n*/) noexcept {
    ::operator delete (p, std::align_val_t{Alignment});
  }
  friend bool operator==(const CacheLineAllocator&, const CacheLineAllocator&) noexcept {
    return true;
  }
};

using AlignedDoubles = std::vector<double, CacheLineAllocator<double>>;

}  // namespace rigdrive::control::detail
