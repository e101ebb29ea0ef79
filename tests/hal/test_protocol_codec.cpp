// Codec round trips over full ranges and boundaries, scaling laws, malformed frames.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <random>

#include "rigdrive/hal/canopen/cia402.hpp"
#include "rigdrive/hal/codec/protocol.hpp"

namespace rigdrive::hal {
namespace {

constexpr NodeIds kIds{};

template <typename T>
T decode_as(const CanFrame& f) {
  Message m;
  EXPECT_EQ(decode(f, kIds, m), DecodeError::ok) << "id " << f.id;
  EXPECT_TRUE(std::holds_alternative<T>(m));
  return std::get<T>(m);
}

std::vector<int32_t> int32_samples(int32_t lo, int32_t hi) {
  std::vector<int32_t> v{lo, static_cast<int32_t>(lo + 1), -1, 0,
                         1,  static_cast<int32_t>(hi - 1), hi};
  std::mt19937 rng(7);
  std::uniform_int_distribution<int32_t> d(lo, hi);
  for (int i = 0; i < 200; ++i) v.push_back(d(rng));
  return v;
}

TEST(Codec, CobIdsFollowThePredefinedConnectionSet) {
  EXPECT_EQ(encode(DriveRpdo{}, kIds).id, 0x210u);
  EXPECT_EQ(encode(DriveTpdo1{0x0240, 0}, kIds).id, 0x190u);
  EXPECT_EQ(encode(DriveTpdo2{}, kIds).id, 0x290u);
  EXPECT_EQ(encode(EncoderTpdo{}, kIds).id, 0x1A0u);
  EXPECT_EQ(encode(DisplacementTpdo{}, kIds).id, 0x1B0u);
  EXPECT_EQ(encode(HeartbeatMessage{0x20, NmtState::operational}).id, 0x720u);
  EXPECT_EQ(encode(EmcyMessage{0x30, 0x8130, 0x11, {}}).id, 0x0B0u);
  EXPECT_EQ(encode(SyncMessage{5}).id, 0x080u);
  EXPECT_EQ(encode(NmtMessage{}).id, 0x000u);
}

TEST(Codec, NodeIdsAreConfigurable) {
  const NodeIds ids{0x05, 0x11, 0x22, 0x33};
  ASSERT_TRUE(valid(ids));
  const CanFrame f = encode(EncoderTpdo{123, -45}, ids);
  EXPECT_EQ(f.id, 0x1A2u);
  Message m;
  ASSERT_EQ(decode(f, ids, m), DecodeError::ok);
  EXPECT_EQ(std::get<EncoderTpdo>(m).position_counts, 123);
  // The same frame is foreign to a bus with the default ids.
  EXPECT_EQ(decode(f, kIds, m), DecodeError::unknown_cob_id);
  EXPECT_FALSE(valid(NodeIds{0x01, 0x10, 0x10, 0x30}));  // duplicate
  EXPECT_FALSE(valid(NodeIds{0x01, 0x10, 0x20, 0x80}));  // > 127
  EXPECT_FALSE(valid(NodeIds{0x00, 0x10, 0x20, 0x30}));  // 0 is "all nodes"
}

TEST(Codec, SignalsAreLittleEndian) {
  const CanFrame f = encode(EncoderTpdo{0x01020304, -2}, kIds);
  EXPECT_EQ(f.data[0], 0x04);
  EXPECT_EQ(f.data[3], 0x01);
  EXPECT_EQ(f.data[4], 0xFE);
  EXPECT_EQ(f.data[7], 0xFF);
}

TEST(Codec, EncoderRoundTripFullRange) {
  for (int32_t p :
       int32_samples(std::numeric_limits<int32_t>::min(), std::numeric_limits<int32_t>::max())) {
    for (int32_t v :
         {-scaling::kMaxVelocityCountsPerS, 0, scaling::kMaxVelocityCountsPerS, p % 1000}) {
      const auto back = decode_as<EncoderTpdo>(encode(EncoderTpdo{p, v}, kIds));
      EXPECT_EQ(back.position_counts, p);
      EXPECT_EQ(back.velocity_counts_per_s, v);
    }
  }
}

TEST(Codec, DisplacementRoundTripFullRange) {
  for (int32_t x : int32_samples(-scaling::kMaxDisplacementNm, scaling::kMaxDisplacementNm)) {
    const int32_t y = -x / 3;
    const auto back = decode_as<DisplacementTpdo>(encode(DisplacementTpdo{x, y}, kIds));
    EXPECT_EQ(back.x_nm, x);
    EXPECT_EQ(back.y_nm, y);
  }
}

TEST(Codec, DrivePdosRoundTripFullRange) {
  for (int32_t t = -scaling::kMaxTorquePermille; t <= scaling::kMaxTorquePermille; t += 37) {
    const auto t16 = static_cast<int16_t>(t);
    for (uint16_t cw : {uint16_t{0}, uint16_t{0x0F}, uint16_t{0x80}, uint16_t{0xFFFF}}) {
      const auto r = decode_as<DriveRpdo>(encode(DriveRpdo{cw, t16}, kIds));
      EXPECT_EQ(r.controlword, cw);
      EXPECT_EQ(r.target_torque_permille, t16);
    }
    const auto t2 = decode_as<DriveTpdo2>(encode(DriveTpdo2{t * 1000, t16}, kIds));
    EXPECT_EQ(t2.velocity_counts_per_s, t * 1000);
    EXPECT_EQ(t2.torque_permille, t16);
  }
  for (int32_t p :
       int32_samples(std::numeric_limits<int32_t>::min(), std::numeric_limits<int32_t>::max())) {
    const uint16_t sw = cia402::statusword_for(cia402::State::operation_enabled);
    const auto back = decode_as<DriveTpdo1>(encode(DriveTpdo1{sw, p}, kIds));
    EXPECT_EQ(back.statusword, sw);
    EXPECT_EQ(back.position_counts, p);
  }
}

TEST(Codec, NmtSyncHeartbeatEmcyRoundTrip) {
  for (auto cmd : {NmtCommand::start, NmtCommand::stop, NmtCommand::enter_pre_operational,
                   NmtCommand::reset_node, NmtCommand::reset_communication}) {
    for (uint8_t target : {uint8_t{0}, uint8_t{1}, uint8_t{0x10}, uint8_t{127}}) {
      const auto m = decode_as<NmtMessage>(encode(NmtMessage{cmd, target}));
      EXPECT_EQ(m.command, cmd);
      EXPECT_EQ(m.target, target);
    }
  }
  for (int c = 0; c <= 240; ++c) {
    const CanFrame f = encode(SyncMessage{static_cast<uint8_t>(c)});
    EXPECT_EQ(f.dlc, c == 0 ? 0 : 1);
    EXPECT_EQ(decode_as<SyncMessage>(f).counter, c);
  }
  for (uint8_t node : {kIds.master, kIds.drive, kIds.encoder, kIds.displacement}) {
    for (auto st :
         {NmtState::boot_up, NmtState::stopped, NmtState::operational, NmtState::pre_operational}) {
      const auto h = decode_as<HeartbeatMessage>(encode(HeartbeatMessage{node, st}));
      EXPECT_EQ(h.node, node);
      EXPECT_EQ(h.state, st);
    }
    const EmcyMessage e{node, 0x8250, 0x11, {1, 2, 3, 4, 5}};
    const auto back = decode_as<EmcyMessage>(encode(e));
    EXPECT_EQ(back.node, node);
    EXPECT_EQ(back.error_code, 0x8250);
    EXPECT_EQ(back.error_register, 0x11);
    EXPECT_EQ(back.vendor, e.vendor);
  }
}

TEST(Scaling, PositionQuantisationIsHalfACount) {
  const double q = 2.0 * std::numbers::pi / static_cast<double>(scaling::kCountsPerRev);
  EXPECT_DOUBLE_EQ(scaling::kRadPerCount, q);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> d(-1000.0, 1000.0);
  for (int i = 0; i < 2000; ++i) {
    const double a = d(rng);
    const double back = scaling::counts_to_rad(scaling::rad_to_counts(a));
    EXPECT_LE(std::abs(back - a), 0.5 * q * (1 + 1e-9)) << a;
  }
  // One revolution is exactly 2^20 counts.
  EXPECT_EQ(scaling::rad_to_counts(2.0 * std::numbers::pi), 1 << 20);
  EXPECT_EQ(scaling::rad_to_counts(-2.0 * std::numbers::pi), -(1 << 20));
}

TEST(Scaling, PositionWrapsAndUnwrapsContinuously) {
  // 2048 revolutions = 2^31 counts: the int32 wraps; unwrap_counts restores the count.
  const double start = 2.0 * std::numbers::pi * 2047.9;
  int64_t unwrapped = scaling::rad_to_counts(start);
  for (int k = 1; k <= 1300; ++k) {
    const double angle = start + 0.001 * k;  // crosses 2048 rev (the int32 limit) near k = 628
    unwrapped = scaling::unwrap_counts(unwrapped, scaling::rad_to_counts(angle));
    EXPECT_NEAR(static_cast<double>(unwrapped) * scaling::kRadPerCount, angle,
                scaling::kRadPerCount);
  }
  EXPECT_GT(unwrapped, int64_t{std::numeric_limits<int32_t>::max()});
  // Crossing the int32 boundary explicitly.
  const int32_t near_max = std::numeric_limits<int32_t>::max() - 5;
  const int64_t next = scaling::unwrap_counts(near_max, std::numeric_limits<int32_t>::min() + 4);
  EXPECT_EQ(next, static_cast<int64_t>(near_max) + 10);
  EXPECT_EQ(scaling::unwrap_counts(-3, 7), 7);
  EXPECT_EQ(scaling::unwrap_counts(int64_t{1} << 40, 5), (int64_t{1} << 40) + 5);
}

TEST(Scaling, TorqueResolutionAndSaturation) {
  // Rated torque 0.01 N*m: one per-mille is 10 uN*m, 0.1% of the paper's 0.0102 N*m drive torque.
  EXPECT_EQ(scaling::torque_nm_to_permille(0.0102), 1020);
  EXPECT_EQ(scaling::torque_nm_to_permille(0.1), scaling::kMaxTorquePermille);
  EXPECT_EQ(scaling::torque_nm_to_permille(0.5), scaling::kMaxTorquePermille);
  EXPECT_EQ(scaling::torque_nm_to_permille(-0.5), -scaling::kMaxTorquePermille);
  EXPECT_EQ(scaling::torque_nm_to_permille(std::nan("")), 0);
  for (double t = -0.1; t <= 0.1; t += 0.00123) {
    EXPECT_NEAR(scaling::permille_to_torque_nm(scaling::torque_nm_to_permille(t)), t,
                0.5e-5 + 1e-15);
  }
}

TEST(Scaling, DisplacementAndVelocity) {
  EXPECT_EQ(scaling::metres_to_nm(0.0195), 19'500'000);
  EXPECT_EQ(scaling::metres_to_nm(1.0), scaling::kMaxDisplacementNm);
  EXPECT_EQ(scaling::metres_to_nm(-1.0), -scaling::kMaxDisplacementNm);
  EXPECT_NEAR(scaling::nm_to_metres(scaling::metres_to_nm(0.0123456789)), 0.0123456789, 0.5e-9);
  // 5 rpm (the paper's reference speed) in counts/s.
  const double w = 5.0 * 2.0 * std::numbers::pi / 60.0;
  EXPECT_EQ(scaling::radps_to_counts_per_s(w), std::lround(5.0 / 60.0 * (1 << 20)));
  EXPECT_EQ(scaling::radps_to_counts_per_s(1e6), scaling::kMaxVelocityCountsPerS);
  EXPECT_NEAR(scaling::counts_per_s_to_radps(scaling::radps_to_counts_per_s(-3.3)), -3.3,
              0.5 * scaling::kRadPerCount);
}

struct FrameCase {
  uint32_t id;
  uint8_t good_dlc;
};

TEST(Codec, WrongDlcRejectedAndCounted) {
  const FrameCase cases[] = {{0x000, 2}, {0x190, 6}, {0x290, 6}, {0x210, 4}, {0x1A0, 8},
                             {0x1B0, 8}, {0x710, 1}, {0x090, 8}, {0x701, 1}};
  Codec codec(kIds);
  uint64_t expected = 0;
  for (const auto& c : cases) {
    for (uint8_t dlc = 0; dlc <= 8; ++dlc) {
      if (dlc == c.good_dlc) continue;
      CanFrame f;
      f.id = c.id;
      f.dlc = dlc;
      Message m;
      EXPECT_EQ(codec.decode(f, m), DecodeError::wrong_dlc)
          << std::hex << c.id << " dlc " << int{dlc};
      ++expected;
    }
  }
  CanFrame sync;
  sync.id = 0x080;
  sync.dlc = 2;
  Message m;
  EXPECT_EQ(codec.decode(sync, m), DecodeError::wrong_dlc);
  CanFrame too_long = encode(SyncMessage{});
  too_long.dlc = 9;
  EXPECT_EQ(codec.decode(too_long, m), DecodeError::wrong_dlc);
  EXPECT_EQ(codec.counters().wrong_dlc, expected + 2);
  EXPECT_EQ(codec.counters().ok, 0u);
  EXPECT_EQ(codec.counters().rejected(), expected + 2);
}

TEST(Codec, UnknownCobIdsRejectedAndCounted) {
  Codec codec(kIds);
  Message m;
  int n = 0;
  for (uint32_t id = 0; id <= 0x7FF; ++id) {
    CanFrame f;
    f.id = id;
    f.dlc = 8;
    const DecodeError e = codec.decode(f, m);
    const bool rig = id == 0x000 || id == 0x080 || id == 0x190 || id == 0x290 || id == 0x210 ||
                     id == 0x1A0 || id == 0x1B0 || id == 0x701 || id == 0x710 || id == 0x720 ||
                     id == 0x730 || id == 0x081 || id == 0x090 || id == 0x0A0 || id == 0x0B0 ||
                     // a second probe node's heartbeat and EMCY (displacement_y 0x31)
                     id == 0x731 || id == 0x0B1;
    if (!rig) {
      EXPECT_EQ(e, DecodeError::unknown_cob_id) << std::hex << id;
      ++n;
    } else {
      EXPECT_NE(e, DecodeError::unknown_cob_id) << std::hex << id;
    }
  }
  EXPECT_EQ(codec.counters().unknown_cob_id, static_cast<uint64_t>(n));
  // Extended, RTR and error frames are never rig frames, whatever their id.
  for (uint8_t flag : {kFrameExtended, kFrameRtr, kFrameError}) {
    CanFrame f = encode(SyncMessage{1});
    f.flags = flag;
    EXPECT_EQ(codec.decode(f, m), DecodeError::unknown_cob_id);
  }
  // A standard frame whose id does not fit 11 bits is not masked into a rig id (found by
  // fuzzing: 0x10701 decoded as the master's heartbeat 0x701).
  for (uint32_t id : {0x10701u, 0x800u | 0x190u, 0xFFFFFFFFu, 0x800u}) {
    CanFrame f;
    f.id = id;
    f.dlc = id == 0x10701u ? 1 : 6;
    f.data[0] = 0x05;
    EXPECT_EQ(codec.decode(f, m), DecodeError::unknown_cob_id) << std::hex << id;
  }
}

TEST(Codec, OutOfRangeValuesRejectedAndCounted) {
  Codec codec(kIds);
  Message m;
  auto check = [&](CanFrame f, const char* what) {
    EXPECT_EQ(codec.decode(f, m), DecodeError::out_of_range) << what;
  };
  check(encode(DriveRpdo{0x0F, static_cast<int16_t>(scaling::kMaxTorquePermille + 1)}, kIds),
        "target torque above max");
  check(encode(DriveRpdo{0x0F, static_cast<int16_t>(-scaling::kMaxTorquePermille - 1)}, kIds),
        "target torque below -max");
  check(encode(DriveTpdo2{scaling::kMaxVelocityCountsPerS + 1, 0}, kIds), "velocity");
  check(encode(DriveTpdo2{0, std::numeric_limits<int16_t>::min()}, kIds), "torque actual");
  check(encode(EncoderTpdo{0, -scaling::kMaxVelocityCountsPerS - 1}, kIds), "encoder velocity");
  check(encode(DisplacementTpdo{scaling::kMaxDisplacementNm + 1, 0}, kIds), "x");
  check(encode(DisplacementTpdo{0, -scaling::kMaxDisplacementNm - 1}, kIds), "y");
  check(encode(DriveTpdo1{0x0001, 0}, kIds), "statusword with no CiA 402 state");
  CanFrame nmt = encode(NmtMessage{});
  nmt.data[0] = 0x03;
  check(nmt, "NMT command 3");
  nmt = encode(NmtMessage{});
  nmt.data[1] = 128;
  check(nmt, "NMT target 128");
  CanFrame hb = encode(HeartbeatMessage{0x10, NmtState::operational});
  hb.data[0] = 0x06;
  check(hb, "heartbeat state 6");
  check(encode(SyncMessage{241}), "SYNC counter 241");
  EXPECT_EQ(codec.counters().out_of_range, 12u);
  // The boundary values themselves are accepted.
  EXPECT_EQ(codec.decode(encode(DriveRpdo{0, scaling::kMaxTorquePermille}, kIds), m),
            DecodeError::ok);
  EXPECT_EQ(
      codec.decode(
          encode(DisplacementTpdo{-scaling::kMaxDisplacementNm, scaling::kMaxDisplacementNm}, kIds),
          m),
      DecodeError::ok);
}

TEST(Codec, ReceiveIdListsCoverWhatEachSideDecodes) {
  uint32_t ids[16];
  const std::size_t n = master_receive_ids(kIds, ids);
  EXPECT_EQ(n, 10u);
  for (std::size_t i = 0; i < n; ++i) {
    CanFrame f;
    f.id = ids[i];
    Message m;
    EXPECT_NE(decode(f, kIds, m), DecodeError::unknown_cob_id) << std::hex << ids[i];
  }
  EXPECT_EQ(nodes_receive_ids(kIds, ids), 4u);
}

}  // namespace
}  // namespace rigdrive::hal

namespace rigdrive::hal {
namespace {
// The drive's own torque unit (0x6076 rated torque, 0x6072 max): per-mille of the rated torque.
TEST(TorqueScaleOfTheDrive, DefaultIsTheFixedScalingAndOthersScale) {
  const scaling::TorqueScale fixed{};
  for (double t = -0.12; t <= 0.12; t += 0.0007) {
    EXPECT_EQ(scaling::torque_nm_to_permille(t, fixed), scaling::torque_nm_to_permille(t)) << t;
  }
  const scaling::TorqueScale twice{0.02, 10000};                // rated 20 mN m
  EXPECT_EQ(scaling::torque_nm_to_permille(0.01, twice), 500);  // half of the rated torque
  EXPECT_EQ(scaling::torque_nm_to_permille(-0.005, twice), -250);
  EXPECT_DOUBLE_EQ(scaling::permille_to_torque_nm(1000, twice), 0.02);
  const scaling::TorqueScale limited{0.01, 3000};  // 0x6072 = 300 %
  EXPECT_EQ(scaling::torque_nm_to_permille(0.05, limited), 3000);
  EXPECT_EQ(scaling::torque_nm_to_permille(-0.05, limited), -3000);
}
}  // namespace
}  // namespace rigdrive::hal
