#include "rigdrive/daemon/timing.hpp"

#include <nlohmann/json.hpp>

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

nlohmann::json histogram_to_json(const DurationHistogram& h, bool with_bins) {
  nlohmann::json j{{"count", h.count()},
                   {"min_us", static_cast<double>(h.min_ns()) / 1000.0},
                   {"mean_us", h.mean_ns() / 1000.0},
                   {"max_us", static_cast<double>(h.max_ns()) / 1000.0},
                   {"p50_us", h.quantile_us(0.5)},
                   {"p99_us", h.quantile_us(0.99)},
                   {"p999_us", h.quantile_us(0.999)},
                   {"bucket_counts", coarse_buckets(h)}};
  if (with_bins) {
    // Sparse: [[low_us, count], ...] for the non-empty bins.
    nlohmann::json bins = nlohmann::json::array();
    for (int i = 0; i < DurationHistogram::kBins; ++i) {
      if (const uint64_t c = h.bin(i)) bins.push_back({DurationHistogram::bin_low_us(i), c});
    }
    j["bins"] = std::move(bins);
  }
  return j;
}

nlohmann::json timing_to_json(const LoopTiming& t) {
  return {{"cycles", t.cycles.load(std::memory_order_relaxed)},
          {"bucket_upper_us", kTimingBucketUpperUs},
          {"overruns", t.overruns.load(std::memory_order_relaxed)},
          {"missed_periods", t.missed_periods.load(std::memory_order_relaxed)},
          {"late_starts", t.late_starts.load(std::memory_order_relaxed)},
          {"wakeup_latency", histogram_to_json(t.wakeup_latency, false)},
          {"compute", histogram_to_json(t.compute, false)},
          {"cycle_to_rpdo", histogram_to_json(t.cycle_to_rpdo, false)}};
}

}  // namespace rigdrive::daemon
