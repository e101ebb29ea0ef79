// Receive stamps across steps of CLOCK_REALTIME (RxStampConverter): the kernel stamps frames in
// CLOCK_REALTIME, the loop needs CLOCK_MONOTONIC. A step of the realtime clock between a frame's
// arrival and its read must not move that frame's stamp by the step (issue 10: `date -s` by an
// hour during a run must not make fresh PDOs look stale, or stale ones fresh).
#include <gtest/gtest.h>

#include "rigdrive/hal/transport/socketcan_bus.hpp"

namespace rigdrive::hal {
namespace {

constexpr int64_t kMs = 1'000'000;
constexpr int64_t kHour = 3600LL * 1'000'000'000;
constexpr int64_t kOffset0 = 1'765'000'000LL * 1'000'000'000;  // REALTIME - MONOTONIC at start

// A frame that arrived at monotonic time `arrived` while the offset was `offset_then` and is
// read at `read_at` with the offset `offset_now`.
int64_t convert(RxStampConverter& c, int64_t arrived, int64_t offset_then, int64_t read_at,
                int64_t offset_now) {
  return c.to_monotonic(arrived + offset_then, offset_now, read_at);
}

TEST(RxStamps, WithoutStepsTheStampIsTheArrivalTime) {
  RxStampConverter c;
  EXPECT_EQ(convert(c, 100 * kMs, kOffset0, 101 * kMs, kOffset0), 100 * kMs);
  // A frame that sat in the queue for 50 ms keeps its old stamp (the loop drops it as stale).
  EXPECT_EQ(convert(c, 110 * kMs, kOffset0, 160 * kMs, kOffset0), 110 * kMs);
  // A slew (NTP adjusting by microseconds) is followed, not taken for a step.
  EXPECT_EQ(convert(c, 170 * kMs, kOffset0 + 20'000, 171 * kMs, kOffset0 + 20'000), 170 * kMs);
  // Jitter of the offset measurement (milliseconds under emulation) is not a step either: the
  // stamp moves by the jitter, never by a remembered older offset.
  EXPECT_EQ(convert(c, 180 * kMs, kOffset0, 180 * kMs, kOffset0 + 5 * kMs), 175 * kMs);
  EXPECT_EQ(c.steps(), 0u);
}

TEST(RxStamps, AnHourForwardAndBackDoesNotMoveAnyStamp) {
  RxStampConverter c;
  EXPECT_EQ(convert(c, 100 * kMs, kOffset0, 100 * kMs + 200'000, kOffset0), 100 * kMs);
  // date -s '+1 hour' at 102 ms: a frame queued at 101.8 ms is read after the step.
  const int64_t offset1 = kOffset0 + kHour;
  EXPECT_EQ(convert(c, 101'800'000, kOffset0, 102'500'000, offset1), 101'800'000);
  // Frames that arrive after the step carry the new clock.
  EXPECT_EQ(convert(c, 103 * kMs, offset1, 103'200'000, offset1), 103 * kMs);
  // date -s '-1 hour' at 104 ms: a frame queued at 103.9 ms, read after the step.
  EXPECT_EQ(convert(c, 103'900'000, offset1, 104'200'000, kOffset0), 103'900'000);
  EXPECT_EQ(convert(c, 105 * kMs, kOffset0, 105'100'000, kOffset0), 105 * kMs);
  EXPECT_EQ(c.steps(), 2u);
}

TEST(RxStamps, NeverInTheFuture) {
  RxStampConverter c;
  // A stamp beyond now (no history to repair it from) is clamped to now.
  EXPECT_EQ(convert(c, 200 * kMs, kOffset0, 150 * kMs, kOffset0), 150 * kMs);
}

}  // namespace
}  // namespace rigdrive::hal
