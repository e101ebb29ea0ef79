// The master's SDO relay on the in-process bus alone: one client holds the lease, the master
// takes the transfer's answers before decoding (and hands back copies of the watched heartbeat),
// sends a queued request only when allowed and counts a refused one, and a closed relay ends a
// client's wait at once.
#include <gtest/gtest.h>

#include <vector>

#include "rigdrive/hal/canopen/nmt.hpp"
#include "rigdrive/hal/canopen/sdo.hpp"
#include "rigdrive/hal/canopen/sdo_relay.hpp"
#include "rigdrive/hal/master/master.hpp"
#include "rigdrive/hal/transport/inproc_bus.hpp"

namespace rh = rigdrive::hal;

namespace {
constexpr int64_t kMs = 1'000'000;

rh::CanFrame frame(uint32_t id, uint8_t first) {
  rh::CanFrame f{};
  f.id = id;
  f.dlc = 8;
  f.data[0] = first;
  return f;
}

std::vector<rh::CanFrame> sent(rh::InProcessBus& bus) {
  std::vector<rh::CanFrame> out;
  rh::CanFrame f;
  while (bus.nodes().receive(f, 0) == rh::ReceiveResult::frame) out.push_back(f);
  return out;
}
}  // namespace

TEST(SdoRelay, OneClientHoldsTheLeaseAndReleaseDropsItsLeftovers) {
  rh::SdoRelay relay;
  ASSERT_TRUE(relay.acquire());
  EXPECT_TRUE(relay.leased());
  EXPECT_FALSE(relay.acquire()) << "a second client while the first holds it";
  ASSERT_TRUE(relay.post(frame(0x610, 0x40), 0x590));
  EXPECT_TRUE(relay.take(frame(0x590, 0x43)));
  relay.release();
  EXPECT_FALSE(relay.leased());
  EXPECT_FALSE(relay.pop_response().has_value()) << "an answer left for the next client";
  EXPECT_FALSE(relay.take(frame(0x590, 0x43))) << "no transfer: an answer is not taken";
  EXPECT_TRUE(relay.acquire());
}

TEST(SdoRelay, TheMasterTakesTheAnswersSendsWhenAllowedAndCountsARefusal) {
  rh::InProcessBus bus;
  rh::Master m(rh::MasterParams{}, bus.master());
  rh::SdoRelay& relay = m.sdo_relay();
  const rh::NodeIds ids;
  ASSERT_TRUE(relay.acquire());
  relay.copy(rh::cob_heartbeat(ids.encoder));
  const rh::CanFrame request = frame(rh::cob_sdo_rx(ids.encoder), 0x40);
  ASSERT_TRUE(relay.post(request, rh::cob_sdo_tx(ids.encoder)));

  m.relay_sdo(false, 0);  // the loop controls the drive: dropped, counted
  EXPECT_TRUE(sent(bus).empty());
  EXPECT_EQ(relay.refused(), 1u);
  EXPECT_EQ(relay.sent(), 0u);

  ASSERT_TRUE(relay.post(request, rh::cob_sdo_tx(ids.encoder)));
  m.relay_sdo(true, 0);
  const auto out = sent(bus);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].id, request.id);
  EXPECT_EQ(relay.sent(), 1u);
  m.relay_sdo(true, 0);  // nothing queued: nothing sent
  EXPECT_TRUE(sent(bus).empty());

  // The answer goes to the client, not to the codec; the copied heartbeat to both.
  m.handle(frame(rh::cob_sdo_tx(ids.encoder), 0x43), 10 * kMs);
  m.handle(rh::encode(rh::HeartbeatMessage{ids.encoder, rh::NmtState::pre_operational}), 11 * kMs);
  m.handle(frame(rh::cob_sdo_tx(ids.drive), 0x43), 12 * kMs);  // another node's: not ours
  const auto a = relay.pop_response();
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->id, rh::cob_sdo_tx(ids.encoder));
  const auto hb = relay.pop_response();
  ASSERT_TRUE(hb.has_value());
  EXPECT_EQ(hb->id, rh::cob_heartbeat(ids.encoder));
  EXPECT_FALSE(relay.pop_response().has_value());
  EXPECT_EQ(m.node(rh::NodeRole::encoder).last_heartbeat_ns, 11 * kMs)
      << "the copied heartbeat is still the master's";
  EXPECT_EQ(m.decode_counters().unknown_cob_id, 1u) << "the other node's SDO answer was decoded";
  relay.release();
}

TEST(SdoRelay, ARelayBusWithoutTheLeaseSendsNothingAndAClosedRelayEndsItsWait) {
  rh::SdoRelay relay;
  ASSERT_TRUE(relay.acquire());  // a commissioning transfer holds it
  {
    rh::SdoRelayBus bus(relay, 0x20, rh::monotonic_now_ns() + 5 * kMs);
    EXPECT_FALSE(bus.leased());
    EXPECT_EQ(bus.send(frame(0x620, 0x40)), rh::SendResult::would_block);
  }
  EXPECT_TRUE(relay.leased()) << "a bus that did not get the lease must not release it";
  relay.release();

  rh::SdoRelayBus bus(relay, 0x20, rh::monotonic_now_ns());
  ASSERT_TRUE(bus.leased());
  EXPECT_EQ(bus.send(frame(0x620, 0x40)), rh::SendResult::ok);
  relay.close();  // the loop ended
  EXPECT_EQ(bus.send(frame(0x620, 0x40)), rh::SendResult::error);
  rh::CanFrame f;
  const int64_t t0 = rh::monotonic_now_ns();
  EXPECT_EQ(bus.receive(f, t0 + 20'000 * kMs), rh::ReceiveResult::timeout);
  EXPECT_LT(rh::monotonic_now_ns() - t0, 10'000 * kMs) << "waited for the deadline";
}
