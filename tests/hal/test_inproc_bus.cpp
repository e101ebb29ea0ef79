// hal::InProcessBus, the embedded simulator's bus: frames cross in order both ways and are not
// echoed, a full queue drops and counts, the lock-step master end waits for a slow nodes thread
// (and only as long as it has to), a closed or stuck nodes end never blocks the master for good.
#include <gtest/gtest.h>

#include <atomic>
#include <thread>

#include "rigdrive/hal/transport/inproc_bus.hpp"

using rigdrive::hal::CanFrame;
using rigdrive::hal::InProcessBus;
using rigdrive::hal::monotonic_now_ns;
using rigdrive::hal::ReceiveResult;
using rigdrive::hal::SendResult;

namespace {
CanFrame frame(uint32_t id, uint8_t b0 = 0) {
  CanFrame f;
  f.id = id;
  f.dlc = 1;
  f.data[0] = b0;
  return f;
}
constexpr int64_t kMs = 1'000'000;
}  // namespace

TEST(InProcessBus, FramesCrossInOrderBothWaysWithoutEcho) {
  InProcessBus bus;
  for (uint8_t i = 0; i < 3; ++i) ASSERT_EQ(bus.master().send(frame(0x80, i)), SendResult::ok);
  ASSERT_EQ(bus.nodes().send(frame(0x190, 7)), SendResult::ok);
  CanFrame f;
  for (uint8_t i = 0; i < 3; ++i) {
    ASSERT_EQ(bus.nodes().receive(f, 0), ReceiveResult::frame);
    EXPECT_EQ(f.id, 0x80u);
    EXPECT_EQ(f.data[0], i);
    EXPECT_GT(f.rx_timestamp_ns, 0);
  }
  EXPECT_EQ(bus.nodes().receive(f, 0), ReceiveResult::timeout);  // own 0x190 not echoed
  ASSERT_EQ(bus.master().receive(f, 0), ReceiveResult::frame);
  EXPECT_EQ(f.id, 0x190u);
  EXPECT_EQ(bus.master().receive(f, 0), ReceiveResult::timeout);
  EXPECT_EQ(bus.master().counters().frames_out, 3u);
  EXPECT_EQ(bus.master().counters().frames_in, 1u);
  EXPECT_EQ(bus.nodes().counters().frames_in, 3u);
}

TEST(InProcessBus, FullQueueDropsAndCounts) {
  InProcessBus::Options o;
  o.capacity = 4;
  InProcessBus bus(o);
  for (uint8_t i = 0; i < 6; ++i) EXPECT_EQ(bus.master().send(frame(0x80, i)), SendResult::ok);
  EXPECT_EQ(bus.nodes().pending(), 4u);
  EXPECT_EQ(bus.nodes().counters().dropped, 2u);
  CanFrame f;
  ASSERT_EQ(bus.nodes().receive(f, 0), ReceiveResult::frame);
  EXPECT_EQ(f.data[0], 0);  // the oldest kept, the newest lost
  EXPECT_EQ(bus.master().send(frame(0x9, 1)), SendResult::ok);
  EXPECT_EQ(bus.nodes().pending(), 4u);
}

TEST(InProcessBus, ReceiveWaitsForAFrameFromTheOtherThread) {
  InProcessBus bus;
  std::thread t([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    (void)bus.nodes().send(frame(0x190));
  });
  CanFrame f;
  const int64_t t0 = monotonic_now_ns();
  EXPECT_EQ(bus.master().receive(f, t0 + 5000 * kMs), ReceiveResult::frame);
  EXPECT_LT(monotonic_now_ns() - t0, 4000 * kMs);  // woken by the send, not the deadline
  t.join();
  const int64_t t1 = monotonic_now_ns();
  EXPECT_EQ(bus.master().receive(f, t1 + 30 * kMs), ReceiveResult::timeout);
  EXPECT_GE(monotonic_now_ns() - t1, 30 * kMs);  // the deadline is honoured
}

// The wake is a system call only while a receiver waits: a lost wake-up would leave one of these
// round trips asleep until its 2 s deadline. 20 000 round trips, each side waiting for the other.
TEST(InProcessBus, PingPongLosesNoWakeUp) {
  InProcessBus bus;
  constexpr int kTrips = 20000;
  constexpr int64_t kDeadline = 2'000 * kMs;
  std::thread echo([&] {
    CanFrame f;
    for (int i = 0; i < kTrips; ++i) {
      if (bus.nodes().receive(f, monotonic_now_ns() + kDeadline) != ReceiveResult::frame) return;
      (void)bus.nodes().send(f);
    }
  });
  const int64_t t0 = monotonic_now_ns();
  int answered = 0;
  CanFrame f;
  for (int i = 0; i < kTrips; ++i) {
    (void)bus.master().send(frame(0x80, static_cast<uint8_t>(i)));
    if (bus.master().receive(f, monotonic_now_ns() + kDeadline) != ReceiveResult::frame) break;
    if (f.data[0] == static_cast<uint8_t>(i)) ++answered;
  }
  const int64_t took = monotonic_now_ns() - t0;
  echo.join();
  EXPECT_EQ(answered, kTrips);  // no round trip waited for its deadline
  EXPECT_LT(took, 10 * kDeadline);
}

// A nodes thread that answers each frame 40 ms late, far beyond the master's 1 ms deadline.
struct SlowNodes {
  explicit SlowNodes(InProcessBus& b) : bus(b), t([this] { run(); }) {}
  ~SlowNodes() {
    stop = true;
    t.join();
  }
  void run() {
    CanFrame f;
    while (!stop) {
      if (bus.nodes().receive(f, monotonic_now_ns() + 5 * kMs) != ReceiveResult::frame) continue;
      std::this_thread::sleep_for(std::chrono::milliseconds(40));
      (void)bus.nodes().send(frame(0x190, f.data[0]));
    }
  }
  InProcessBus& bus;
  std::atomic<bool> stop{false};
  std::thread t;
};

TEST(InProcessBus, LockStepMasterGetsTheAnswerOfASlowNodesThread) {
  InProcessBus::Options o;
  o.lockstep = true;
  InProcessBus bus(o);
  SlowNodes nodes(bus);
  for (uint8_t i = 0; i < 3; ++i) {
    ASSERT_EQ(bus.master().send(frame(0x80, i)), SendResult::ok);
    CanFrame f;
    ASSERT_EQ(bus.master().receive(f, monotonic_now_ns() + kMs), ReceiveResult::frame) << i;
    EXPECT_EQ(f.data[0], i);
    // Everything answered: past its deadline the master returns at once.
    const int64_t t0 = monotonic_now_ns();
    EXPECT_EQ(bus.master().receive(f, 0), ReceiveResult::timeout);
    EXPECT_LT(monotonic_now_ns() - t0, 20 * kMs);
  }
}

TEST(InProcessBus, WithoutLockStepTheDeadlineWins) {
  InProcessBus bus;  // real time
  SlowNodes nodes(bus);
  ASSERT_EQ(bus.master().send(frame(0x80, 1)), SendResult::ok);
  CanFrame f;
  EXPECT_EQ(bus.master().receive(f, monotonic_now_ns() + kMs), ReceiveResult::timeout);
  EXPECT_EQ(bus.master().receive(f, monotonic_now_ns() + 500 * kMs), ReceiveResult::frame);
}

TEST(InProcessBus, StuckOrClosedNodesEndNeverBlocksTheMaster) {
  InProcessBus::Options o;
  o.lockstep = true;
  o.lockstep_timeout_ns = 100 * kMs;
  InProcessBus bus(o);
  ASSERT_EQ(bus.master().send(frame(0x80)), SendResult::ok);  // nobody takes it
  CanFrame f;
  int64_t t0 = monotonic_now_ns();
  EXPECT_EQ(bus.master().receive(f, t0), ReceiveResult::timeout);
  const int64_t waited = monotonic_now_ns() - t0;
  EXPECT_GE(waited, 100 * kMs);
  EXPECT_LT(waited, 2000 * kMs);
  // Closed: no wait at all, and frames to it are lost (counted on its side).
  std::thread closer([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    bus.nodes().close();
  });
  t0 = monotonic_now_ns();
  EXPECT_EQ(bus.master().receive(f, t0), ReceiveResult::timeout);
  EXPECT_LT(monotonic_now_ns() - t0, 90 * kMs);  // woken by close(), not the 100 ms give-up
  closer.join();
  EXPECT_EQ(bus.master().send(frame(0x80)), SendResult::ok);
  EXPECT_EQ(bus.nodes().counters().dropped, 1u);
  t0 = monotonic_now_ns();
  EXPECT_EQ(bus.master().receive(f, t0), ReceiveResult::timeout);
  EXPECT_LT(monotonic_now_ns() - t0, 20 * kMs);
}

// A lazy id (the simulator's torque RPDO in lock-step) is queued without waking the receiver: it
// is taken at the receiver's next wake-up, in order with the frame that wakes it.
TEST(InProcessBus, ALazyFrameWaitsForTheNextWakeUp) {
  InProcessBus bus;
  bus.nodes().set_lazy_ids({0x210});
  std::atomic<int64_t> got_lazy_ns{0};
  std::atomic<int> order_ok{0};
  const int64_t t0 = monotonic_now_ns();
  std::thread rx([&] {
    CanFrame f;
    if (bus.nodes().receive(f, t0 + 5000 * kMs) != ReceiveResult::frame || f.id != 0x210) return;
    got_lazy_ns = monotonic_now_ns();
    if (bus.nodes().receive(f, t0 + 5000 * kMs) == ReceiveResult::frame && f.id == 0x80)
      order_ok = 1;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_EQ(bus.master().send(frame(0x210)), SendResult::ok);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(got_lazy_ns.load(), 0) << "a lazy frame woke its receiver";
  ASSERT_EQ(bus.master().send(frame(0x80)), SendResult::ok);  // not lazy: wakes it
  rx.join();
  EXPECT_GE(got_lazy_ns.load() - t0, 300 * kMs);
  EXPECT_LT(got_lazy_ns.load() - t0, 4000 * kMs);  // woken by the SYNC, not its deadline
  EXPECT_EQ(order_ok.load(), 1);
}

// A lock-step master waiting for the nodes end to catch up wakes it even if it holds only lazy
// frames, so the wait ends when the nodes thread has taken them, not at the give-up.
TEST(InProcessBus, LockStepMasterWakesANodesEndThatHoldsOnlyLazyFrames) {
  InProcessBus::Options o;
  o.lockstep = true;
  o.lockstep_timeout_ns = 3000 * kMs;
  InProcessBus bus(o);
  bus.nodes().set_lazy_ids({0x210});
  std::atomic<bool> stop{false};
  std::thread nodes([&] {
    CanFrame f;
    while (!stop) (void)bus.nodes().receive(f, monotonic_now_ns() + 5000 * kMs);
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(20));  // the nodes thread is asleep
  ASSERT_EQ(bus.master().send(frame(0x210)), SendResult::ok);
  CanFrame f;
  const int64_t t0 = monotonic_now_ns();
  EXPECT_EQ(bus.master().receive(f, t0), ReceiveResult::timeout);
  EXPECT_LT(monotonic_now_ns() - t0, 1000 * kMs);  // not the 3 s give-up
  stop = true;
  ASSERT_EQ(bus.master().send(frame(0x80)), SendResult::ok);  // wakes it to see stop
  nodes.join();
}
