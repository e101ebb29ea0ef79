// Deadline arithmetic (skip missed periods) and the constant-memory histogram.
#include <gtest/gtest.h>

#include <algorithm>
#include <nlohmann/json.hpp>

#include "rigdrive/daemon/status_json.hpp"
#include "rigdrive/daemon/timing.hpp"

namespace rd = rigdrive::daemon;

TEST(NextDeadline, OnTimeAdvancesOnePeriod) {
  const auto n = rd::next_deadline(1000, 1500, 1000);
  EXPECT_EQ(n.deadline_ns, 2000);
  EXPECT_EQ(n.missed, 0);
}

TEST(NextDeadline, OverrunSkipsMissedPeriodsAndStaysOnTheGrid) {
  // Cycle started at 1000, ended at 4300: deadlines 2000, 3000, 4000 are gone.
  const auto n = rd::next_deadline(1000, 4300, 1000);
  EXPECT_EQ(n.deadline_ns, 5000);
  EXPECT_EQ(n.missed, 3);
  // Ending exactly on a deadline counts it as missed (it cannot be slept to any more).
  const auto m = rd::next_deadline(1000, 2000, 1000);
  EXPECT_EQ(m.deadline_ns, 3000);
  EXPECT_EQ(m.missed, 1);
  for (int64_t now = 1000; now < 20000; now += 137) {
    const auto k = rd::next_deadline(1000, now, 1000);
    EXPECT_GT(k.deadline_ns, now);
    EXPECT_EQ((k.deadline_ns - 1000) % 1000, 0);
    EXPECT_LE(k.deadline_ns - now, 1000);
  }
}

// Lock-step: however late the cycle ended, the next grid point runs (late once passed); a loop
// far behind walks the grid one period at a time, so the SYNC counter never jumps.
TEST(NextDeadline, LockStepNeverSkipsAPeriod) {
  const auto on_time = rd::next_deadline_lockstep(1000, 1500, 1000);
  EXPECT_EQ(on_time.deadline_ns, 2000);
  EXPECT_EQ(on_time.missed, 0);
  EXPECT_FALSE(on_time.late);
  int64_t deadline = 1000;
  for (int i = 0; i < 5; ++i) {
    const auto n = rd::next_deadline_lockstep(deadline, 9700, 1000);  // 7.7 periods behind
    EXPECT_EQ(n.deadline_ns, deadline + 1000);
    EXPECT_EQ(n.missed, 0);
    EXPECT_TRUE(n.late);
    deadline = n.deadline_ns;
  }
}

TEST(NextDeadline, AnOverrunWithinTheLateStartToleranceRunsTheNextDeadlineLate) {
  // Period 1000, tolerance 500: ended at 2300, deadline 2000 passed by 300 -> run it, late.
  const auto n = rd::next_deadline(1000, 2300, 1000, 500);
  EXPECT_EQ(n.deadline_ns, 2000);
  EXPECT_EQ(n.missed, 0);
  EXPECT_TRUE(n.late);
  // Passed by exactly the tolerance or more: skipped as without one.
  const auto m = rd::next_deadline(1000, 2500, 1000, 500);
  EXPECT_EQ(m.deadline_ns, 3000);
  EXPECT_EQ(m.missed, 1);
  EXPECT_FALSE(m.late);
  // Several periods behind: only the grid point after now, never a burst of catch-up cycles.
  const auto k = rd::next_deadline(1000, 4300, 1000, 500);
  EXPECT_EQ(k.deadline_ns, 5000);
  EXPECT_EQ(k.missed, 3);
  EXPECT_FALSE(k.late);
  // On time: not late, whatever the tolerance.
  EXPECT_FALSE(rd::next_deadline(1000, 1999, 1000, 500).late);
  // A loop that stays slow (every cycle 1.2 periods long) runs late, falls behind until the
  // tolerance is used up, then skips: the deadline never trails now by the tolerance or more.
  int64_t deadline = 1000;
  int64_t prev_end = 0;
  int64_t skipped = 0;
  int late = 0;
  for (int i = 0; i < 100; ++i) {
    const int64_t end = std::max(deadline, prev_end) + 1200;
    const auto nd = rd::next_deadline(deadline, end, 1000, 500);
    EXPECT_LT(end - nd.deadline_ns, 500);
    EXPECT_EQ((nd.deadline_ns - 1000) % 1000, 0);
    skipped += nd.missed;
    late += nd.late ? 1 : 0;
    prev_end = end;
    deadline = nd.deadline_ns;
  }
  EXPECT_GT(late, 0);
  EXPECT_GT(skipped, 0);
}

TEST(Histogram, BinsCountsAndExtremes) {
  rd::DurationHistogram h;
  EXPECT_EQ(h.count(), 0u);
  EXPECT_EQ(h.quantile_us(0.5), 0);
  h.record(500);         // 0 µs bin
  h.record(12'300);      // 12 µs
  h.record(1'550'000);   // 1.55 ms: coarse bin [1500, 1600)
  h.record(50'000'000);  // 50 ms: overflow
  EXPECT_EQ(h.count(), 4u);
  EXPECT_EQ(h.bin(0), 1u);
  EXPECT_EQ(h.bin(12), 1u);
  EXPECT_EQ(h.bin(rd::DurationHistogram::bin_of(1'550'000)), 1u);
  EXPECT_EQ(rd::DurationHistogram::bin_low_us(rd::DurationHistogram::bin_of(1'550'000)), 1500);
  EXPECT_EQ(h.bin(rd::DurationHistogram::kBins - 1), 1u);
  EXPECT_EQ(h.min_ns(), 500);
  EXPECT_EQ(h.max_ns(), 50'000'000);
  EXPECT_EQ(h.quantile_us(1.0), 50'000);  // overflow: reported as the max
  EXPECT_EQ(h.quantile_us(0.5), 13);      // upper edge of the 12 µs bin
  h.clear();
  EXPECT_EQ(h.count(), 0u);
}

TEST(Histogram, QuantilesOfAUniformSpread) {
  rd::DurationHistogram h;
  for (int us = 0; us < 1000; ++us) h.record(int64_t{us} * 1000 + 1);
  EXPECT_EQ(h.quantile_us(0.5), 500);
  EXPECT_EQ(h.quantile_us(0.99), 990);
  EXPECT_NEAR(h.mean_ns(), 499'501.0, 1.0);
  const auto j = rd::histogram_to_json(h, true);
  EXPECT_EQ(j["count"], 1000);
  EXPECT_EQ(j["bins"].size(), 1000u);
}

TEST(Histogram, CoarseBucketsSplitAtTheirEdges) {
  // Edges 50, 100, 200, 500 us, 1, 2, 5, 10, 20 ms; a value on an edge belongs to the bucket
  // above it (buckets are [lower, upper)).
  rd::DurationHistogram h;
  for (const int64_t us :
       {0, 49, 50, 99, 100, 499, 500, 999, 1000, 1999, 4999, 5000, 19'999, 20'000, 1'000'000})
    h.record(us * 1000);
  const auto b = rd::coarse_buckets(h);
  const std::array<uint64_t, rd::kTimingBucketCount> want{2, 2, 1, 1, 2, 2, 1, 1, 1, 2};
  EXPECT_EQ(b, want);
  const auto j = rd::histogram_to_json(h, false);
  EXPECT_EQ(j["bucket_counts"].size(), rd::kTimingBucketCount);
  EXPECT_EQ(j["bucket_counts"][9], 2);
}
