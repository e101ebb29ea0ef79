// Counts heap allocations made while counting is on: every global operator new variant and the
// C allocator entry points (malloc/calloc/realloc/aligned_alloc/posix_memalign, interposed and
// forwarded to glibc's __libc_* functions). Under AddressSanitizer malloc cannot be interposed;
// then only operator new is counted. Include in exactly one source of a test binary (target
// rigdrive_test_support); it replaces the global operator new/delete of that binary.
#pragma once

// clang's mm_malloc.h (pulled in by Eigen's SSE code) redeclares posix_memalign without noexcept,
// which clang accepts only as a redeclaration of glibc's own: it must come before the definition
// below, not after it (clang 14: "'posix_memalign' is missing exception specification").
#if __has_include(<mm_malloc.h>)
#include <mm_malloc.h>
#endif
#include <stdlib.h>

#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>

extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);
}

namespace rigdrive::test {
inline std::atomic<bool> g_counting{false};
inline std::atomic<long> g_allocations{0};
// Per-thread mode: only threads that set t_counted count (the RT thread, not a simulator thread
// beside it).
inline std::atomic<bool> g_marked_threads_only{false};
inline thread_local bool t_counted = false;
inline void note_allocation() noexcept {
  if (g_counting.load(std::memory_order_relaxed) &&
      (!g_marked_threads_only.load(std::memory_order_relaxed) || t_counted))
    g_allocations.fetch_add(1, std::memory_order_relaxed);
}
struct CountAllocations {
  CountAllocations() noexcept {
    g_allocations = 0;
    g_counting = true;
  }
  ~CountAllocations() noexcept { g_counting = false; }
  long stop() noexcept {
    g_counting = false;
    return g_allocations.load();
  }
};
}  // namespace rigdrive::test

#if !defined(__SANITIZE_ADDRESS__)
// The C allocator is interposed only without AddressSanitizer (ASan owns malloc itself); the
// operator new family below is counted in both builds.
extern "C" {
void* malloc(std::size_t n) noexcept {
  rigdrive::test::note_allocation();
  return __libc_malloc(n);
}
void* calloc(std::size_t a, std::size_t b) noexcept {
  rigdrive::test::note_allocation();
  return __libc_calloc(a, b);
}
void* realloc(void* p, std::size_t n) noexcept {
  rigdrive::test::note_allocation();
  return __libc_realloc(p, n);
}
void* aligned_alloc(std::size_t al, std::size_t n) noexcept {
  rigdrive::test::note_allocation();
  return __libc_memalign(al, n);
}
int posix_memalign(void** out, std::size_t al, std::size_t n) noexcept {
  rigdrive::test::note_allocation();
  *out = __libc_memalign(al, n);
  return *out ? 0 : 12;  // ENOMEM
}
void free(void* p) noexcept {
  __libc_free(p);
}
}
#endif

// operator new/delete replaced as a pair (malloc/free): GCC cannot see that they match (it warns
// at -O1, the sanitizer build).
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  rigdrive::test::note_allocation();
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  return operator new(n);
}
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  rigdrive::test::note_allocation();
  return std::malloc(n ? n : 1);
}
void* operator new[](std::size_t n, const std::nothrow_t& t) noexcept {
  return operator new(n, t);
}
void* operator new(std::size_t n, std::align_val_t al) {
  rigdrive::test::note_allocation();
  if (void* p = std::aligned_alloc(static_cast<std::size_t>(al),
                                   ((n ? n : 1) + static_cast<std::size_t>(al) - 1) /
                                       static_cast<std::size_t>(al) * static_cast<std::size_t>(al)))
    return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t al) {
  return operator new(n, al);
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete(void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete[](void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete(void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
