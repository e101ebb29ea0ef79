// LD_PRELOAD shim: counts malloc/calloc/realloc/aligned allocations of a whole process and how
// many of them came after its first second (scripts/resource_bench.sh, docs/performance.md).
// At exit it appends two lines to $RIGDRIVE_MALLOC_COUNT_FILE (or stderr):
//   malloc_count: total N, after 1 s M, steady K
//   malloc_count_by_thread: NAME=K NAME=K ...   (the steady allocations by thread name)
// "Steady": after the first second and before $RIGDRIVE_MALLOC_COUNT_UNTIL_S seconds (default:
// to the end), so a bench can leave out what the process does when it shuts down.
// The real allocator is glibc's (__libc_malloc & co.), so no dlsym recursion.
#include <fcntl.h>
#include <sys/prctl.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <cstring>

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
std::atomic<long> g_steady{0};
long g_until_ns = 0;  // NOLINT: set once, in the constructor

long now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1'000'000'000L + ts.tv_nsec;
}

// The late allocations by thread name (prctl PR_GET_NAME: rd-rt, rd-sim, rigdrived, ...).
constexpr int kMaxThreads = 32;
struct ThreadCount {
  char name[17];
  long count;
};
ThreadCount g_threads[kMaxThreads];                  // NOLINT: see above
int g_thread_count = 0;                              // NOLINT
std::atomic_flag g_threads_lock = ATOMIC_FLAG_INIT;  // NOLINT

void count_late_for_this_thread() {
  char name[17] = {};
  (void)::prctl(PR_GET_NAME, name, 0, 0, 0);
  while (g_threads_lock.test_and_set(std::memory_order_acquire)) {
  }
  int i = 0;
  while (i < g_thread_count && std::strcmp(g_threads[i].name, name) != 0) ++i;
  if (i == g_thread_count && g_thread_count < kMaxThreads) {
    std::memcpy(g_threads[i].name, name, sizeof name);
    g_threads[i].count = 0;
    ++g_thread_count;
  }
  if (i < g_thread_count) ++g_threads[i].count;
  g_threads_lock.clear(std::memory_order_release);
}

void count() {
  g_total.fetch_add(1, std::memory_order_relaxed);
  const long t0 = g_t0_ns.load(std::memory_order_relaxed);
  if (t0 == 0) return;
  const long since = now_ns() - t0;
  if (since <= 1'000'000'000L) return;
  g_late.fetch_add(1, std::memory_order_relaxed);
  if (g_until_ns > 0 && since >= g_until_ns) return;
  g_steady.fetch_add(1, std::memory_order_relaxed);
  count_late_for_this_thread();
}

[[gnu::constructor]] void start() {
  if (const char* until = std::getenv("RIGDRIVE_MALLOC_COUNT_UNTIL_S"))
    g_until_ns = std::atol(until) * 1'000'000'000L;
  g_t0_ns.store(now_ns(), std::memory_order_relaxed);
}

[[gnu::destructor]] void report() {
  char line[160 + kMaxThreads * 40];
  int n = std::snprintf(
      line, sizeof line,
      "malloc_count: total %ld, after 1 s %ld, steady %ld\nmalloc_count_by_thread:", g_total.load(),
      g_late.load(), g_steady.load());
  while (g_threads_lock.test_and_set(std::memory_order_acquire)) {
  }
  for (int i = 0; i < g_thread_count && n > 0 && n < static_cast<int>(sizeof line) - 40; ++i)
    n += std::snprintf(line + n, sizeof line - static_cast<size_t>(n), " %s=%ld", g_threads[i].name,
                       g_threads[i].count);
  g_threads_lock.clear(std::memory_order_release);
  if (n > 0 && n < static_cast<int>(sizeof line) - 1) line[n++] = '\n';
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
