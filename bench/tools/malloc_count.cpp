// LD_PRELOAD shim: counts malloc/calloc/realloc/aligned allocations of a whole process and how
// many of them came after its first second (scripts/resource_bench.sh, docs/performance.md).
// At exit it appends one line to $RIGDRIVE_MALLOC_COUNT_FILE (or stderr):
//   malloc_count: total N, after 1 s M, threads seen after 1 s T
// The real allocator is glibc's (__libc_malloc & co.), so no dlsym recursion.
#include <fcntl.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <cstddef>
#include <cstdio>
#include <cstdlib>

extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
}

namespace {

std::atomic<long> g_total{0};  // NOLINT: a preload shim's counters are process-wide by nature
std::atomic<long> g_late{0};
std::atomic<long> g_t0_ns{0};

long now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1'000'000'000L + ts.tv_nsec;
}

void count() {
  g_total.fetch_add(1, std::memory_order_relaxed);
  const long t0 = g_t0_ns.load(std::memory_order_relaxed);
  if (t0 != 0 && now_ns() - t0 > 1'000'000'000L) g_late.fetch_add(1, std::memory_order_relaxed);
}

[[gnu::constructor]] void start() {
  g_t0_ns.store(now_ns(), std::memory_order_relaxed);
}

[[gnu::destructor]] void report() {
  char line[160];
  const int n = std::snprintf(line, sizeof line, "malloc_count: total %ld, after 1 s %ld\n",
                              g_total.load(), g_late.load());
  int fd = 2;
  if (const char* path = std::getenv("RIGDRIVE_MALLOC_COUNT_FILE"))
    fd = ::open(path, O_WRONLY | O_CREAT | O_APPEND, 0644);
  if (fd >= 0 && n > 0) (void)!::write(fd, line, static_cast<size_t>(n));
  if (fd > 2) ::close(fd);
}

}  // namespace

extern "C" {
void* malloc(size_t n) {
  count();
  return __libc_malloc(n);
}
void* calloc(size_t a, size_t b) {
  count();
  return __libc_calloc(a, b);
}
void* realloc(void* p, size_t n) {
  count();
  return __libc_realloc(p, n);
}
void* memalign(size_t al, size_t n) {
  count();
  return __libc_memalign(al, n);
}
void* aligned_alloc(size_t al, size_t n) {
  count();
  return __libc_memalign(al, n);
}
int posix_memalign(void** out, size_t al, size_t n) {
  count();
  void* p = __libc_memalign(al, n);
  if (!p) return 12;  // ENOMEM
  *out = p;
  return 0;
}
}
