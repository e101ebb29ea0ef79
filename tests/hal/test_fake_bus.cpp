// FakeBus: delivery semantics, filters, delay on the manual clock, injected loss/corruption,
// error frames and bus state, queue overflow and refused sends.
#include <gtest/gtest.h>
#include <linux/can/error.h>

#include <bit>
#include <cmath>

#include "rigdrive/hal/transport/fake_bus.hpp"

namespace rigdrive::hal {
namespace {

CanFrame frame(uint32_t id, uint8_t b0 = 0) {
  CanFrame f;
  f.id = id;
  f.dlc = 8;
  f.data = {b0, 1, 2, 3, 4, 5, 6, 7};
  return f;
}

FakeBusFaults delay(int64_t ns) {
  FakeBusFaults f;
  f.delay_ns = ns;
  return f;
}
FakeBusFaults loss(double p, uint32_t only_id = 0xFFFFFFFFu) {
  FakeBusFaults f;
  f.loss_probability = p;
  f.only_id = only_id;
  return f;
}
FakeBusFaults corrupt(double p) {
  FakeBusFaults f;
  f.corrupt_probability = p;
  return f;
}

TEST(FakeBus, DeliversToEveryOtherEndpointNotToTheSender) {
  FakeBus bus;
  auto& a = bus.add_endpoint();
  auto& b = bus.add_endpoint();
  auto& c = bus.add_endpoint();
  ASSERT_EQ(a.send(frame(0x123, 9)), SendResult::ok);
  CanFrame out;
  EXPECT_EQ(b.receive(out, 0), ReceiveResult::frame);
  EXPECT_EQ(out.id, 0x123u);
  EXPECT_EQ(out.data[0], 9);
  EXPECT_EQ(c.receive(out, 0), ReceiveResult::frame);
  EXPECT_EQ(a.receive(out, 0), ReceiveResult::timeout);
  EXPECT_EQ(a.counters().frames_out, 1u);
  EXPECT_EQ(b.counters().frames_in, 1u);
}

TEST(FakeBus, FiltersLikeCanRawFilter) {
  FakeBus bus;
  auto& tx = bus.add_endpoint();
  auto& rx = bus.add_endpoint();
  rx.set_filter({0x1A0, 0x1B0});
  for (uint32_t id : {0x1A0u, 0x1A1u, 0x1B0u, 0x700u}) tx.send(frame(id));
  CanFrame out;
  std::vector<uint32_t> got;
  while (rx.receive(out, 0) == ReceiveResult::frame) got.push_back(out.id);
  EXPECT_EQ(got, (std::vector<uint32_t>{0x1A0, 0x1B0}));
}

TEST(FakeBus, DelayOnTheManualClock) {
  FakeBus bus;
  auto& tx = bus.add_endpoint();
  auto& rx = bus.add_endpoint();
  bus.set_faults(delay(300'000));
  bus.set_now_ns(1'000'000);
  tx.send(frame(0x10));
  CanFrame out;
  EXPECT_EQ(rx.receive(out, 1'200'000), ReceiveResult::timeout);
  EXPECT_EQ(bus.now_ns(), 1'200'000);  // the wait used up the time to the deadline
  EXPECT_EQ(rx.receive(out, 2'000'000), ReceiveResult::frame);
  EXPECT_EQ(out.rx_timestamp_ns, 1'300'000);
  EXPECT_EQ(bus.now_ns(), 1'300'000);
}

TEST(FakeBus, LossFractionIsBinomial) {
  FakeBus bus(FakeBus::Clock::manual, 42);
  auto& tx = bus.add_endpoint();
  auto& rx = bus.add_endpoint();
  rx.set_queue_capacity(20000);
  const double p = 0.3;
  const int n = 10000;
  bus.set_faults(loss(p));
  for (int i = 0; i < n; ++i) tx.send(frame(0x100));
  const double received = static_cast<double>(rx.pending());
  const double sigma = std::sqrt(n * p * (1 - p));
  EXPECT_NEAR(received, n * (1 - p), 4 * sigma);
}

TEST(FakeBus, LossCanTargetOneId) {
  FakeBus bus;
  auto& tx = bus.add_endpoint();
  auto& rx = bus.add_endpoint();
  bus.set_faults(loss(1.0, 0x1A0));
  tx.send(frame(0x1A0));
  tx.send(frame(0x1B0));
  CanFrame out;
  ASSERT_EQ(rx.receive(out, 0), ReceiveResult::frame);
  EXPECT_EQ(out.id, 0x1B0u);
  EXPECT_EQ(rx.receive(out, 0), ReceiveResult::timeout);
}

TEST(FakeBus, CorruptionFlipsExactlyOneBit) {
  FakeBus bus(FakeBus::Clock::manual, 5);
  auto& tx = bus.add_endpoint();
  auto& rx = bus.add_endpoint();
  bus.set_faults(corrupt(1.0));
  for (int i = 0; i < 200; ++i) {
    const CanFrame sent = frame(0x1A0, static_cast<uint8_t>(i));
    tx.send(sent);
    CanFrame out;
    ASSERT_EQ(rx.receive(out, 0), ReceiveResult::frame);
    int flipped = 0;
    for (int b = 0; b < 8; ++b)
      flipped += std::popcount(static_cast<unsigned>(out.data[b] ^ sent.data[b]));
    EXPECT_EQ(flipped, 1);
  }
}

TEST(FakeBus, ErrorFramesDriveTheBusStateAndAreNotReturned) {
  FakeBus bus;
  auto& a = bus.add_endpoint();
  CanFrame out;
  bus.inject_error_frame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_RX_PASSIVE, 0, 0, 0, 0, 0, 0});
  EXPECT_EQ(a.receive(out, 0), ReceiveResult::timeout);
  EXPECT_EQ(a.bus_state(), BusState::error_passive);
  bus.inject_error_frame(CAN_ERR_BUSOFF, {});
  a.receive(out, 0);
  EXPECT_EQ(a.bus_state(), BusState::bus_off);
  bus.inject_error_frame(CAN_ERR_RESTARTED, {});
  a.receive(out, 0);
  EXPECT_EQ(a.bus_state(), BusState::restarted);
  bus.inject_error_frame(CAN_ERR_CRTL, {0, CAN_ERR_CRTL_ACTIVE, 0, 0, 0, 0, 0, 0});
  a.receive(out, 0);
  EXPECT_EQ(a.bus_state(), BusState::error_active);
  EXPECT_EQ(a.counters().error_frames, 4u);
  EXPECT_EQ(a.counters().frames_in, 0u);
}

TEST(FakeBus, QueueOverflowIsCountedAsDropped) {
  FakeBus bus;
  auto& tx = bus.add_endpoint();
  auto& rx = bus.add_endpoint();
  rx.set_queue_capacity(10);
  for (int i = 0; i < 25; ++i) tx.send(frame(0x100, static_cast<uint8_t>(i)));
  EXPECT_EQ(rx.counters().dropped, 15u);
  CanFrame out;
  int n = 0;
  while (rx.receive(out, 0) == ReceiveResult::frame) EXPECT_EQ(out.data[0], n++);  // FIFO
  EXPECT_EQ(n, 10);
}

TEST(FakeBus, RefusedSendsAreCountedAndNotDelivered) {
  FakeBus bus;
  auto& tx = bus.add_endpoint();
  auto& rx = bus.add_endpoint();
  tx.refuse_sends(2);
  EXPECT_EQ(tx.send(frame(0x1)), SendResult::would_block);
  EXPECT_EQ(tx.send(frame(0x1)), SendResult::would_block);
  EXPECT_EQ(tx.send(frame(0x1)), SendResult::ok);
  EXPECT_EQ(tx.counters().tx_would_block, 2u);
  EXPECT_EQ(rx.pending(), 1u);
  CanFrame bad = frame(0x1);
  bad.dlc = 9;
  EXPECT_EQ(tx.send(bad), SendResult::error);
  EXPECT_EQ(tx.counters().errors, 1u);
}

TEST(BusState, ErrorFrameMapping) {
  CanFrame e;
  e.flags = kFrameError;
  e.id = CAN_ERR_CRTL;
  e.data[1] = CAN_ERR_CRTL_TX_PASSIVE;
  EXPECT_EQ(next_bus_state(BusState::error_active, e), BusState::error_passive);
  e.data[1] = CAN_ERR_CRTL_TX_WARNING;  // warning is still error-active (also on the way down)
  EXPECT_EQ(next_bus_state(BusState::error_passive, e), BusState::error_active);
  e.id = CAN_ERR_BUSOFF | CAN_ERR_CRTL;
  EXPECT_EQ(next_bus_state(BusState::error_passive, e), BusState::bus_off);
  e.id = CAN_ERR_PROT;  // a protocol violation alone says nothing about the state
  EXPECT_EQ(next_bus_state(BusState::error_passive, e), BusState::error_passive);
  e.id = CAN_ERR_RESTARTED;
  EXPECT_EQ(next_bus_state(BusState::bus_off, e), BusState::restarted);
}

}  // namespace
}  // namespace rigdrive::hal
