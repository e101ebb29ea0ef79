// Loop timing: absolute-deadline arithmetic (pure) and constant-memory statistics.
//
// Statistics are written by the RT thread only (relaxed load + store, no read-modify-write) and
// read at any time by the status thread: every counter is an atomic, so a reader sees a slightly
// stale but never torn value, and the writer never waits.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>

namespace rigdrive::daemon {

// Next absolute deadline after a cycle that started at `deadline_ns` and ended at `now_ns`.
// Normally deadline + period. If that is already past (overrun) by less than `late_start_ns`, it
// is still taken, at once and late (`late`): a hold of T + lateness instead of 2 T, which a
// sampled control law designed for T tolerates far better (docs/daemon.md, "Late cycles"). A
// deadline passed by more is skipped with every other one passed: the result is the first grid
// point strictly after now and `missed` says how many were skipped. Never a burst: at most the
// one deadline just passed is run late, and a loop that stays slow falls behind until it skips.
struct NextDeadline {
  int64_t deadline_ns;
  int64_t missed;
  bool late = false;
};
constexpr NextDeadline next_deadline(int64_t deadline_ns, int64_t now_ns, int64_t period_ns,
                                     int64_t late_start_ns = 0) noexcept {
  const int64_t next = deadline_ns + period_ns;
  if (now_ns < next) return {next, 0};
  if (now_ns - next < late_start_ns) return {next, 0, true};
  const int64_t missed = (now_ns - next) / period_ns + 1;
  return {next + missed * period_ns, missed};
}

// Lock-step (rig time is the SYNC count): the next grid point always, late when it has passed.
constexpr NextDeadline next_deadline_lockstep(int64_t deadline_ns, int64_t now_ns,
                                              int64_t period_ns) noexcept {
  const int64_t next = deadline_ns + period_ns;
  return {next, 0, now_ns >= next};
}

// Histogram of durations in microseconds: 1 µs bins below 1 ms, 100 µs bins up to 20 ms, and an
// overflow bin; plus count, sum, min, max in nanoseconds. Like cyclictest's -h output.
class DurationHistogram {
 public:
  static constexpr int kFineBins = 1000;                     // [0, 1000) µs, 1 µs wide
  static constexpr int kCoarseBins = 190;                    // [1, 20) ms, 100 µs wide
  static constexpr int kBins = kFineBins + kCoarseBins + 1;  // + overflow (>= 20 ms)

  static constexpr int bin_of(int64_t ns) noexcept {
    const int64_t us = ns < 0 ? 0 : ns / 1000;
    if (us < kFineBins) return static_cast<int>(us);
    const int64_t coarse = (us - kFineBins) / 100;
    return coarse < kCoarseBins ? kFineBins + static_cast<int>(coarse) : kBins - 1;
  }
  // Lower edge of a bin in µs.
  static constexpr int64_t bin_low_us(int bin) noexcept {
    return bin < kFineBins ? bin : kFineBins + int64_t{100} * (bin - kFineBins);
  }

  // Writer (RT thread only).
  void record(int64_t ns) noexcept;
  void clear() noexcept;

  // Readers.
  [[nodiscard]] uint64_t count() const noexcept { return count_.load(std::memory_order_relaxed); }
  [[nodiscard]] int64_t min_ns() const noexcept { return min_.load(std::memory_order_relaxed); }
  [[nodiscard]] int64_t max_ns() const noexcept { return max_.load(std::memory_order_relaxed); }
  [[nodiscard]] double mean_ns() const noexcept;
  [[nodiscard]] uint64_t bin(int i) const noexcept {
    return bins_[static_cast<std::size_t>(i)].load(std::memory_order_relaxed);
  }
  // Upper edge (µs) of the bin holding the q-quantile (0 < q <= 1); 0 when empty.
  [[nodiscard]] int64_t quantile_us(double q) const noexcept;

 private:
  static void bump(std::atomic<uint64_t>& a, uint64_t by = 1) noexcept {
    a.store(a.load(std::memory_order_relaxed) + by, std::memory_order_relaxed);
  }
  std::array<std::atomic<uint64_t>, kBins> bins_{};
  std::atomic<uint64_t> count_{0};
  std::atomic<int64_t> sum_{0};
  std::atomic<int64_t> min_{0};
  std::atomic<int64_t> max_{0};
};

struct LoopTiming {
  DurationHistogram wakeup_latency;  // clock_nanosleep return - deadline
  DurationHistogram compute;         // wake-up to end of the cycle's work
  DurationHistogram cycle_to_rpdo;   // deadline (SYNC) to torque RPDO sent
  DurationHistogram sync_to_rpdo;    // SYNC sent to torque RPDO sent (collect, estimate, control)
  // Samples collected (the PDO set complete, or the window closed) to torque RPDO sent: the
  // loop's own work (estimate, safety, control step, encode), without the wait for the nodes.
  DurationHistogram samples_to_rpdo;
  std::atomic<uint64_t> cycles{0};
  std::atomic<uint64_t> overruns{0};        // cycles that ended after the next deadline
  std::atomic<uint64_t> missed_periods{0};  // periods skipped because of overruns
  std::atomic<uint64_t> late_starts{0};     // overruns whose next deadline was still run, late
  bool lockstep = false;  // set before the loop starts: late periods run late, none is skipped

  void clear() noexcept;
};

// Coarse buckets of a histogram for status: counts below each upper edge (µs) in turn, the last
// bucket >= 20 ms. Cumulative since start like the histograms, so the difference of two status
// replies is the histogram of the cycles between them (docs/daemon.md "Timing statistics").
inline constexpr std::array<int64_t, 9> kTimingBucketUpperUs{50,   100,  200,   500,  1000,
                                                             2000, 5000, 10000, 20000};
inline constexpr std::size_t kTimingBucketCount = kTimingBucketUpperUs.size() + 1;
std::array<uint64_t, kTimingBucketCount> coarse_buckets(const DurationHistogram& h) noexcept;
// Their JSON for status (timing_to_json, histogram_to_json): status_json.hpp.

}  // namespace rigdrive::daemon
