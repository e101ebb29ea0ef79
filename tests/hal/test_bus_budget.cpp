// The bus time of the loop's cycle (hal/codec/bus_budget.hpp): the frame lengths against a
// bit-level count of an actual frame, the rig's cycle at the bit rates a drive bus runs, and the
// shortest period as the boundary of the load limit.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <random>
#include <vector>

#include "rigdrive/hal/codec/bus_budget.hpp"

namespace rh = rigdrive::hal;

namespace {
// The bits of a CAN 2.0A data frame from start of frame to the end of the CRC field (the part
// that is stuffed), built field by field; the CRC is left at zero bits, which does not change
// the count of bits before stuffing.
std::vector<int> frame_bits_before_crc_delimiter(uint16_t id, const std::vector<uint8_t>& data) {
  std::vector<int> b;
  auto put = [&b](uint32_t v, int n) {
    for (int i = n - 1; i >= 0; --i) b.push_back(static_cast<int>((v >> i) & 1u));
  };
  put(0, 1);                                   // SOF
  put(id, 11);                                 // identifier
  put(0, 1);                                   // RTR
  put(0, 2);                                   // IDE, r0
  put(static_cast<uint32_t>(data.size()), 4);  // DLC
  for (const uint8_t d : data) put(d, 8);
  put(0, 15);  // CRC
  return b;
}
// Stuff bits a transmitter inserts: one after every run of 5 equal bits (the stuff bit starts
// the next run).
int stuff_bits(const std::vector<int>& bits) {
  int stuffed = 0, run = 0, last = -1;
  for (const int bit : bits) {
    run = bit == last ? run + 1 : 1;
    last = bit;
    if (run == 5) {
      ++stuffed;
      last = 1 - bit;
      run = 1;
    }
  }
  return stuffed;
}
}  // namespace

TEST(BusBudget, FrameLengthsAreTheFieldsCountedBitByBit) {
  std::mt19937 rng(23);
  for (int dlc = 0; dlc <= 8; ++dlc) {
    const std::vector<int> region =
        frame_bits_before_crc_delimiter(0x181, std::vector<uint8_t>(dlc, 0x5A));
    // + CRC delimiter, ACK slot, ACK delimiter, 7 EOF, 3 interframe space
    EXPECT_EQ(rh::can_frame_bits(dlc, false), static_cast<int>(region.size()) + 13) << dlc;
    const int bound = rh::can_frame_bits(dlc) - rh::can_frame_bits(dlc, false);
    // The worst case is reached: five equal bits, then runs of four of the other value, each of
    // which the stuff bit before it makes five.
    std::vector<int> worst(region.size());
    for (std::size_t k = 0; k < worst.size(); ++k) worst[k] = k < 5 ? 0 : ((k - 5) / 4) % 2 == 0;
    EXPECT_EQ(stuff_bits(worst), bound) << dlc;
    // ... and never passed by any other content of the stuffed region.
    int most = 0;
    for (int trial = 0; trial < 20000; ++trial) {
      std::vector<int> bits(region.size());
      const int p_change = static_cast<int>(rng() % 4);  // long and short runs alike
      int bit = static_cast<int>(rng() & 1u);
      for (int& b : bits) {
        if (static_cast<int>(rng() % 8) < p_change) bit = 1 - bit;
        b = bit;
      }
      most = std::max(most, stuff_bits(bits));
    }
    EXPECT_LE(most, bound) << dlc;
  }
  EXPECT_EQ(rh::can_frame_bits(8, false), 111);  // the figures
  EXPECT_EQ(rh::can_frame_bits(8), 135);
}

TEST(BusBudget, TheRigsCycleFitsA1msLoopAt1MbitButNotAt500kbit) {
  const rh::CycleTraffic t = rh::cycle_traffic(rh::NodeSet{}, 100, 100);
  // SYNC (1 byte), drive TPDO1 and TPDO2 (6 bytes), drive RPDO (4), encoder and probes (8 each)
  EXPECT_EQ(t.frames_per_cycle, 6);
  EXPECT_EQ(t.bits_per_cycle, rh::can_frame_bits(1) + 2 * rh::can_frame_bits(6) +
                                  rh::can_frame_bits(4) + 2 * rh::can_frame_bits(8));
  EXPECT_EQ(t.bits_per_cycle, 65 + 2 * 115 + 95 + 2 * 135);
  EXPECT_DOUBLE_EQ(t.heartbeat_bits_per_s, 4 * 65 * 10.0);  // three nodes and the master, 10 Hz
  const rh::BusLoad at_1m = rh::bus_load(t, 1'000'000, 1'000'000);
  EXPECT_NEAR(at_1m.bus_time_ns, 662'600, 1);
  EXPECT_LT(at_1m.load, rh::kMaxBusLoad);
  const rh::BusLoad at_500k = rh::bus_load(t, 1'000'000, 500'000);
  EXPECT_NEAR(at_500k.bus_time_ns, 1'325'200, 1);  // more than the period itself
  EXPECT_GT(at_500k.load, 1.0);
  // A rig without lateral motion has no probe node: one TPDO and its heartbeat fewer.
  const rh::CycleTraffic no_probes = rh::cycle_traffic(rh::NodeSet::for_rig(false), 100, 100);
  EXPECT_EQ(no_probes.frames_per_cycle, 5);
  EXPECT_EQ(no_probes.bits_per_cycle, t.bits_per_cycle - 135);
  EXPECT_DOUBLE_EQ(no_probes.heartbeat_bits_per_s, 3 * 65 * 10.0);
  // Heartbeats off: nothing but the cycle.
  EXPECT_DOUBLE_EQ(rh::cycle_traffic(rh::NodeSet{}, 0, 0).heartbeat_bits_per_s, 0.0);
}

TEST(BusBudget, TheShortestPeriodIsWhereTheLoadMeetsTheLimit) {
  const rh::CycleTraffic t = rh::cycle_traffic(rh::NodeSet{}, 100, 100);
  for (const int bitrate : {10'000, 50'000, 125'000, 250'000, 500'000, 800'000, 1'000'000}) {
    const int64_t shortest = rh::bus_load(t, 1'000'000, bitrate).shortest_period_ns;
    EXPECT_LE(rh::bus_load(t, shortest, bitrate).load, rh::kMaxBusLoad) << bitrate;
    EXPECT_GT(rh::bus_load(t, shortest - 1000, bitrate).load, rh::kMaxBusLoad) << bitrate;
  }
  // 500 kbit/s: 660 bits / (0.7 x 500 kbit/s - 2600 bit/s) = 1.90 ms.
  EXPECT_NEAR(static_cast<double>(rh::bus_load(t, 1'000'000, 500'000).shortest_period_ns),
              1.89977e6, 1000.0);
}
