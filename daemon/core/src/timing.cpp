#include "rigdrive/daemon/timing.hpp"

namespace rigdrive::daemon {

void DurationHistogram::record(int64_t ns) noexcept {
  if (ns < 0) ns = 0;
  bump(bins_[static_cast<std::size_t>(bin_of(ns))]);
  const uint64_t n = count_.load(std::memory_order_relaxed);
  if (n == 0 || ns < min_.load(std::memory_order_relaxed))
    min_.store(ns, std::memory_order_relaxed);
  if (n == 0 || ns > max_.load(std::memory_order_relaxed))
    max_.store(ns, std::memory_order_relaxed);
  sum_.store(sum_.load(std::memory_order_relaxed) + ns, std::memory_order_relaxed);
  count_.store(n + 1, std::memory_order_relaxed);
}

void DurationHistogram::clear() noexcept {
  for (auto& b : bins_) b.store(0, std::memory_order_relaxed);
  count_.store(0, std::memory_order_relaxed);
  sum_.store(0, std::memory_order_relaxed);
  min_.store(0, std::memory_order_relaxed);
  max_.store(0, std::memory_order_relaxed);
}

double DurationHistogram::mean_ns() const noexcept {
  const uint64_t n = count();
  return n == 0
             ? 0.0
             : static_cast<double>(sum_.load(std::memory_order_relaxed)) / static_cast<double>(n);
}

int64_t DurationHistogram::quantile_us(double q) const noexcept {
  uint64_t total = 0;
  for (int i = 0; i < kBins; ++i) total += bin(i);
  if (total == 0) return 0;
  const double target = q * static_cast<double>(total);
  uint64_t acc = 0;
  for (int i = 0; i < kBins; ++i) {
    acc += bin(i);
    if (static_cast<double>(acc) >= target) {
      if (i == kBins - 1) return max_ns() / 1000;  // overflow bin: the max is the best bound
      return bin_low_us(i + 1);
    }
  }
  return max_ns() / 1000;
}

void LoopTiming::clear() noexcept {
  wakeup_latency.clear();
  compute.clear();
  cycle_to_rpdo.clear();
  sync_to_rpdo.clear();
  samples_to_rpdo.clear();
  cycles.store(0, std::memory_order_relaxed);
  overruns.store(0, std::memory_order_relaxed);
  missed_periods.store(0, std::memory_order_relaxed);
  late_starts.store(0, std::memory_order_relaxed);
}

std::array<uint64_t, kTimingBucketCount> coarse_buckets(const DurationHistogram& h) noexcept {
  std::array<uint64_t, kTimingBucketCount> out{};
  std::size_t b = 0;
  for (int i = 0; i < DurationHistogram::kBins; ++i) {
    // Bin i covers [low(i), low(i + 1)); the bucket edges are bin edges.
    while (b < kTimingBucketUpperUs.size() &&
           DurationHistogram::bin_low_us(i) >= kTimingBucketUpperUs[b])
      ++b;
    out[b] += h.bin(i);
  }
  return out;
}

}  // namespace rigdrive::daemon
