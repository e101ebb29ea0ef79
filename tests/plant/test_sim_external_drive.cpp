// The simulator with its drive node switched off (`rigdrive-sim run --external-drive`, issue 12
// interop): the drive is another device, coupled to the plant by the motor shaft frames on a bus
// of their own (rig_nodes.hpp, docs/can-protocol.md "The motor shaft"). Over FakeBus, lock-step:
// the simulator sends nothing for the drive's id, ignores its RPDO, applies the torque of the
// last shaft torque frame and publishes each SYNC's rotor sample on the shaft bus.
#include <gtest/gtest.h>

#include <vector>

#include "rigdrive/hal/canopen/nmt.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/transport/fake_bus.hpp"
#include "rigdrive/plant/bus_sim.hpp"

namespace hal = rigdrive::hal;
namespace nodes = rigdrive::plant::nodes;
using rigdrive::plant::BusSimConfig;
using rigdrive::plant::BusSimulator;

namespace {

hal::CanFrame torque_frame(int32_t unm, bool enabled) {
  hal::CanFrame f;
  f.id = nodes::kShaftTorqueId;
  f.dlc = 5;
  for (int i = 0; i < 4; ++i)
    f.data[i] = static_cast<uint8_t>(static_cast<uint32_t>(unm) >> (8 * i));
  f.data[4] = enabled ? 1 : 0;
  return f;
}

struct ShaftState {
  int32_t alpha = 0;
  int32_t alpha_dot = 0;
};
ShaftState decode_state(const hal::CanFrame& f) {
  uint32_t a = 0, r = 0;
  for (int i = 0; i < 4; ++i) {
    a |= static_cast<uint32_t>(f.data[i]) << (8 * i);
    r |= static_cast<uint32_t>(f.data[4 + i]) << (8 * i);
  }
  return {static_cast<int32_t>(a), static_cast<int32_t>(r)};
}

}  // namespace

TEST(SimExternalDrive, ShaftFramesRoundTrip) {
  const hal::CanFrame s = nodes::encode_shaft_state(-5, 1 << 20);
  EXPECT_EQ(s.id, nodes::kShaftStateId);
  EXPECT_EQ(s.dlc, 8);
  EXPECT_EQ(decode_state(s).alpha, -5);
  EXPECT_EQ(decode_state(s).alpha_dot, 1 << 20);
  const auto t = nodes::decode_shaft_torque(torque_frame(-10200, true));
  ASSERT_TRUE(t.has_value());
  EXPECT_DOUBLE_EQ(t->torque_nm, -0.0102);
  EXPECT_TRUE(t->enabled);
  hal::CanFrame bad = torque_frame(1, false);
  bad.dlc = 4;
  EXPECT_FALSE(nodes::decode_shaft_torque(bad).has_value()) << "wrong DLC";
  bad = torque_frame(1, false);
  bad.id = nodes::kShaftStateId;
  EXPECT_FALSE(nodes::decode_shaft_torque(bad).has_value()) << "wrong id";
}

TEST(SimExternalDrive, TheDriveIsSilentAndTheShaftCarriesTorqueAndRotorState) {
  hal::FakeBus rig_bus;
  hal::FakeBus shaft_bus;
  hal::FakeEndpoint& sim_rig = rig_bus.add_endpoint();
  hal::FakeEndpoint& master = rig_bus.add_endpoint();
  hal::FakeEndpoint& sim_shaft = shaft_bus.add_endpoint();
  hal::FakeEndpoint& drive = shaft_bus.add_endpoint();

  BusSimConfig cfg;
  cfg.lockstep = true;
  cfg.period_ns = 20'000'000;
  cfg.nodes.external_drive = true;
  BusSimulator sim(cfg, sim_rig, nullptr, &sim_shaft);

  std::vector<uint32_t> rig_ids;  // what the simulator sent on the rig bus
  std::vector<ShaftState> states;
  int step = 0;
  bool torque_seen_before_sync = false;
  const auto drain = [&] {
    hal::CanFrame f;
    while (master.receive(f, 0) == hal::ReceiveResult::frame) rig_ids.push_back(f.id);
    while (drive.receive(f, 0) == hal::ReceiveResult::frame) {
      EXPECT_EQ(f.id, nodes::kShaftStateId);
      states.push_back(decode_state(f));
    }
  };
  const auto st = sim.run([&](int64_t) {
    drain();
    switch (step++) {
      case 0:
        master.send(hal::encode(hal::NmtMessage{hal::NmtCommand::start, 0}));
        // The drive's RPDO is not the simulator's to take.
        master.send(hal::encode(hal::DriveRpdo{0x0F, 5000}, hal::NodeIds{}));
        break;
      case 1:
        master.send(hal::encode(hal::SyncMessage{1}));
        break;
      case 2: {
        // 0.01 N m from the drive, enabled; one malformed frame beside it.
        drive.send(torque_frame(10000, true));
        hal::CanFrame bad = torque_frame(0, false);
        bad.dlc = 3;
        drive.send(bad);
        break;
      }
      default:
        if (step <= 60) {
          if (step == 4) torque_seen_before_sync = sim.nodes().applied_torque_nm() > 0.0;
          master.send(hal::encode(hal::SyncMessage{static_cast<uint8_t>(step - 1)}));
        } else {
          return false;
        }
    }
    return true;
  });
  drain();
  ASSERT_TRUE(st.ok) << st.message;

  // Nothing from the drive's id on the rig bus: no boot-up/heartbeat 0x710, no TPDO, no EMCY.
  const hal::NodeIds ids{};
  for (const uint32_t id : rig_ids) {
    EXPECT_NE(id, hal::cob_heartbeat(ids.drive));
    EXPECT_NE(id, hal::cob_tpdo1(ids.drive));
    EXPECT_NE(id, hal::cob_tpdo1(ids.drive) + 0x100);
    EXPECT_NE(id, 0x80u + ids.drive);
  }
  EXPECT_FALSE(rig_ids.empty()) << "the encoder and the displacement sensor still answer";
  EXPECT_EQ(sim.nodes().stats().rpdos, 0u);
  EXPECT_TRUE(torque_seen_before_sync) << "the shaft torque is read before the next rig frame";
  EXPECT_DOUBLE_EQ(sim.nodes().applied_torque_nm(), 0.01);
  EXPECT_TRUE(sim.nodes().drive_enabled());
  EXPECT_EQ(sim.shaft_frames(), 1u);
  EXPECT_EQ(sim.shaft_rejected(), 1u);
  // One shaft state per SYNC; the rotor, at rest in x0, turns forward under the torque.
  ASSERT_EQ(states.size(), static_cast<std::size_t>(sim.nodes().stats().syncs));
  ASSERT_GT(states.size(), 50u);
  EXPECT_EQ(states.front().alpha_dot, 0);
  EXPECT_GT(states.back().alpha_dot, 0);
  EXPECT_GT(states.back().alpha, states.front().alpha);
}

// --external-encoder: the stator encoder (0x20) is another device. The simulator sends nothing
// for its id and publishes, after each SYNC, the stator angle and rate it would have measured on
// the shaft bus (0x102, the 0x101 encoding), the plant's theta at that SYNC quantised as the
// encoder quantises; the simulator's own drive stays (no 0x101).
TEST(SimExternalEncoder, TheEncoderIsSilentAndTheShaftCarriesTheStatorState) {
  hal::FakeBus rig_bus;
  hal::FakeBus shaft_bus;
  hal::FakeEndpoint& sim_rig = rig_bus.add_endpoint();
  hal::FakeEndpoint& master = rig_bus.add_endpoint();
  hal::FakeEndpoint& sim_shaft = shaft_bus.add_endpoint();
  hal::FakeEndpoint& encoder = shaft_bus.add_endpoint();

  BusSimConfig cfg;
  cfg.lockstep = true;
  cfg.period_ns = 20'000'000;
  cfg.x0[rigdrive::state::kThetaDot] = 0.5;  // the stator turning from the start
  cfg.nodes.external_encoder = true;
  BusSimulator sim(cfg, sim_rig, nullptr, &sim_shaft);

  std::vector<uint32_t> rig_ids;
  std::vector<ShaftState> states;
  std::vector<ShaftState> expected;  // the plant's theta at each SYNC, as the encoder counts
  int step = 0;
  const auto drain = [&] {
    hal::CanFrame f;
    while (master.receive(f, 0) == hal::ReceiveResult::frame) rig_ids.push_back(f.id);
    while (encoder.receive(f, 0) == hal::ReceiveResult::frame) {
      EXPECT_EQ(f.id, nodes::kStatorStateId);
      states.push_back(decode_state(f));
    }
  };
  const int64_t cpr = cfg.nodes.sensors.encoder_counts_per_rev;
  const auto st = sim.run([&](int64_t) {
    drain();
    if (step == 0) {
      master.send(hal::encode(hal::NmtMessage{hal::NmtCommand::start, 0}));
    } else if (step <= 40) {
      if (step > 1) {
        const auto& x = sim.plant().state();
        expected.push_back({nodes::quantise_angle_counts(x[rigdrive::state::kTheta], cpr),
                            nodes::quantise_rate_counts(x[rigdrive::state::kThetaDot], cpr)});
      }
      master.send(hal::encode(hal::SyncMessage{static_cast<uint8_t>(step)}));
    } else {
      return false;
    }
    ++step;
    return true;
  });
  drain();
  ASSERT_TRUE(st.ok) << st.message;
  const hal::NodeIds ids{};
  bool drive_tpdo = false;
  for (const uint32_t id : rig_ids) {
    EXPECT_NE(id, hal::cob_heartbeat(ids.encoder));
    EXPECT_NE(id, hal::cob_tpdo1(ids.encoder));
    EXPECT_NE(id, 0x80u + ids.encoder);
    drive_tpdo = drive_tpdo || id == hal::cob_tpdo1(ids.drive);
  }
  EXPECT_TRUE(drive_tpdo) << "the simulator's own drive still answers";
  ASSERT_EQ(states.size(), static_cast<std::size_t>(sim.nodes().stats().syncs));
  ASSERT_GT(states.size(), 30u);
  // Each 0x102 is the sample of its SYNC: the state the plant had when the next SYNC came in.
  for (std::size_t k = 0; k + 1 < states.size() && k < expected.size(); ++k) {
    EXPECT_EQ(states[k].alpha, expected[k].alpha) << k;
    EXPECT_EQ(states[k].alpha_dot, expected[k].alpha_dot) << k;
  }
  EXPECT_GT(states.back().alpha, states.front().alpha) << "theta grows at 0.5 rad/s";
}
