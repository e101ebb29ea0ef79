// SPSC ring and seqlock: order, capacity, and consistency under a concurrent writer.
#include <gtest/gtest.h>

#include <thread>

#include "rigdrive/daemon/seqlock.hpp"
#include "rigdrive/daemon/spsc_ring.hpp"

namespace rd = rigdrive::daemon;

TEST(SpscRing, FifoOrderAndCapacity) {
  rd::SpscRing<int, 4> r;
  EXPECT_FALSE(r.try_pop().has_value());
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(r.try_push(i));
  EXPECT_FALSE(r.try_push(99)) << "full ring must refuse, not overwrite";
  for (int i = 0; i < 4; ++i) EXPECT_EQ(r.try_pop().value(), i);
  EXPECT_FALSE(r.try_pop().has_value());
  EXPECT_TRUE(r.try_push(5));  // wraps
  EXPECT_EQ(r.try_pop().value(), 5);
}

TEST(SpscRing, TwoThreadsLoseNothingAndKeepOrder) {
  rd::SpscRing<uint64_t, 64> r;
  constexpr uint64_t kN = 200'000;
  std::thread producer([&] {
    for (uint64_t i = 0; i < kN;) {
      if (r.try_push(i)) ++i;
    }
  });
  uint64_t expect = 0;
  while (expect < kN) {
    if (auto v = r.try_pop()) {
      ASSERT_EQ(*v, expect);
      ++expect;
    }
  }
  producer.join();
  EXPECT_EQ(expect, kN);
}

namespace {
struct Snap {
  uint64_t a, b, c;
  double d;
};
}  // namespace

TEST(Seqlock, ReaderNeverSeesATornSnapshot) {
  rd::Seqlock<Snap> s;
  std::atomic<bool> done{false};
  std::atomic<uint64_t> reads{0};
  std::thread writer([&] {
    // Writes on until the reader has overlapped it for a while (on a loaded machine the reader
    // may start late: a fixed count alone can end before its first read).
    uint64_t i = 1;
    for (; i <= 300'000 || reads.load(std::memory_order_relaxed) < 10'000; ++i) {
      s.store({i, i * 3, i * 7, static_cast<double>(i)});
    }
    done = true;
  });
  uint64_t last = 0;
  uint64_t torn = 0, backwards = 0;
  while (!done.load()) {
    const Snap v = s.load();
    if (v.b != v.a * 3 || v.c != v.a * 7 || v.d != static_cast<double>(v.a)) ++torn;
    if (v.a < last) ++backwards;
    last = v.a;
    reads.fetch_add(1, std::memory_order_relaxed);  // also after a failure: the writer ends
  }
  writer.join();
  EXPECT_EQ(torn, 0u);
  EXPECT_EQ(backwards, 0u) << "snapshots go forward";
  EXPECT_GE(s.load().a, 300'000u);
  EXPECT_GE(reads.load(), 10'000u);
}
