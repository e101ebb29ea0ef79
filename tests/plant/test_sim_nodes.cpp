// The simulator's emulated CAN nodes over FakeBus, seen from a scripted master endpoint:
// NMT, boot-up, heartbeats, CiA 402 over RPDO, RPDO watchdog, sensor quantisation/noise/delay,
// and every fault injection.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/transport/fake_bus.hpp"
#include "rigdrive/plant/nodes/faults.hpp"
#include "rigdrive/plant/nodes/rig_nodes.hpp"

namespace rigdrive::plant::nodes {
namespace {

namespace hal = rigdrive::hal;
namespace cia402 = rigdrive::hal::cia402;
namespace scaling = rigdrive::hal::scaling;
constexpr int64_t kMs = 1'000'000;

struct Rig {
  explicit Rig(RigNodesConfig cfg = {})
      : bus(), sim_ep(bus.add_endpoint()), master(bus.add_endpoint()), nodes(cfg, sim_ep) {
    master.set_queue_capacity(100000);
  }
  // Delivers everything the master sent to the nodes.
  void pump() {
    hal::CanFrame f;
    while (sim_ep.receive(f, bus.now_ns()) == hal::ReceiveResult::frame) {
      last_event = nodes.on_frame(f, bus.now_ns());
    }
    nodes.poll(bus.now_ns());
  }
  void master_send(const hal::CanFrame& f) {
    master.send(f);
    pump();
  }
  // One SYNC answered with `truth`; returns the frames the master then receives.
  std::vector<hal::CanFrame> sync(const PlantSample& truth) {
    master.send(hal::encode(hal::SyncMessage{1}));
    hal::CanFrame f;
    while (sim_ep.receive(f, bus.now_ns()) == hal::ReceiveResult::frame) {
      if (nodes.on_frame(f, bus.now_ns()) == RigNodes::Event::sync)
        nodes.answer_sync(truth, bus.now_ns());
    }
    return drain();
  }
  std::vector<hal::CanFrame> drain() {
    std::vector<hal::CanFrame> out;
    hal::CanFrame f;
    while (master.receive(f, bus.now_ns()) == hal::ReceiveResult::frame) out.push_back(f);
    return out;
  }
  template <typename T>
  std::vector<T> decoded(const std::vector<hal::CanFrame>& frames) {
    std::vector<T> out;
    for (const auto& f : frames) {
      hal::Message m;
      if (hal::decode(f, nodes.config().ids, m) == hal::DecodeError::ok &&
          std::holds_alternative<T>(m)) {
        out.push_back(std::get<T>(m));
      }
    }
    return out;
  }
  void start_all() { master_send(hal::encode(hal::NmtMessage{hal::NmtCommand::start, 0})); }
  // Runs the master side of the CiA 402 enable sequence until operation enabled.
  void enable_drive(int16_t torque_permille = 0) {
    uint16_t cw = 0;
    for (int i = 0; i < 6; ++i) {
      cw =
          cia402::next_controlword(nodes.drive().statusword(), cia402::Goal::operation_enabled, cw);
      master_send(hal::encode(hal::DriveRpdo{cw, torque_permille}, nodes.config().ids));
    }
  }

  hal::FakeBus bus;
  hal::FakeEndpoint& sim_ep;
  hal::FakeEndpoint& master;
  RigNodes nodes;
  RigNodes::Event last_event = RigNodes::Event::none;
};

PlantSample truth_at(double k) {
  return PlantSample{
      0.3 * k + 0.1234567,       0.5 + 0.01 * k, 0.31 * k - 2.0, -0.7, 0.019 * std::cos(0.01 * k),
      0.019 * std::sin(0.01 * k)};
}

TEST(SimNodes, PowerOnSendsBootUpAndEntersPreOperational) {
  Rig rig;
  rig.nodes.power_on(0);
  const auto hb = rig.decoded<hal::HeartbeatMessage>(rig.drain());
  ASSERT_EQ(hb.size(), 3u);
  for (const auto& h : hb) EXPECT_EQ(h.state, hal::NmtState::boot_up);
  EXPECT_EQ(hb[0].node, 0x10);
  EXPECT_EQ(hb[1].node, 0x20);
  EXPECT_EQ(hb[2].node, 0x30);
  for (auto k : {NodeKind::drive, NodeKind::encoder, NodeKind::displacement}) {
    EXPECT_EQ(rig.nodes.nmt(k).state(), hal::NmtState::pre_operational);
  }
  EXPECT_EQ(rig.nodes.drive().state(), cia402::State::switch_on_disabled);
}

TEST(SimNodes, PdosOnlyInOperationalAndOnePerNodePerSync) {
  Rig rig;
  rig.nodes.power_on(0);
  rig.drain();
  EXPECT_TRUE(rig.sync(truth_at(0)).empty());  // pre-operational: silent
  rig.master_send(hal::encode(hal::NmtMessage{hal::NmtCommand::start, 0x20}));
  auto frames = rig.sync(truth_at(1));
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].id, 0x1A0u);
  rig.start_all();
  frames = rig.sync(truth_at(2));
  std::vector<uint32_t> ids;
  for (const auto& f : frames) ids.push_back(f.id);
  EXPECT_EQ(ids, (std::vector<uint32_t>{0x190, 0x290, 0x1A0, 0x1B0}));
  rig.master_send(hal::encode(hal::NmtMessage{hal::NmtCommand::stop, 0}));
  EXPECT_TRUE(rig.sync(truth_at(3)).empty());
  EXPECT_EQ(rig.nodes.stats().syncs, 4u);
}

TEST(SimNodes, ResetNodeRebootsWithBootUp) {
  Rig rig;
  rig.nodes.power_on(0);
  rig.start_all();
  rig.enable_drive();
  ASSERT_EQ(rig.nodes.drive().state(), cia402::State::operation_enabled);
  rig.drain();
  rig.master_send(hal::encode(hal::NmtMessage{hal::NmtCommand::reset_node, 0x10}));
  const auto hb = rig.decoded<hal::HeartbeatMessage>(rig.drain());
  ASSERT_EQ(hb.size(), 1u);
  EXPECT_EQ(hb[0].node, 0x10);
  EXPECT_EQ(hb[0].state, hal::NmtState::boot_up);
  EXPECT_EQ(rig.nodes.nmt(NodeKind::drive).state(), hal::NmtState::pre_operational);
  EXPECT_EQ(rig.nodes.drive().state(), cia402::State::switch_on_disabled);
  EXPECT_EQ(rig.nodes.nmt(NodeKind::encoder).state(), hal::NmtState::operational);
}

TEST(SimNodes, HeartbeatsAtTheProducerTimeAndStoppable) {
  RigNodesConfig cfg;
  cfg.heartbeat_period_ns = 100 * kMs;
  Rig rig(cfg);
  rig.nodes.power_on(0);
  rig.drain();
  rig.start_all();
  std::array<int, 3> count{};
  Disturbance d;
  for (int ms = 1; ms <= 1000; ++ms) {
    rig.bus.set_now_ns(ms * kMs);
    if (ms == 500)
      apply_fault(FaultCommand{FaultCommand::Kind::heartbeat_off, 1}, rig.nodes, d, rig.sim_ep,
                  ms * kMs, 0.5);
    rig.nodes.poll(ms * kMs);
    for (const auto& h : rig.decoded<hal::HeartbeatMessage>(rig.drain())) {
      EXPECT_EQ(h.state, hal::NmtState::operational);
      ++count[h.node == 0x10 ? 0 : h.node == 0x20 ? 1 : 2];
    }
  }
  EXPECT_EQ(count[0], 10);  // 1 s / 100 ms
  EXPECT_EQ(count[1], 4);   // stopped at 0.5 s: 100..400 ms
  EXPECT_EQ(count[2], 10);
}

TEST(SimNodes, DriveFollowsTheCiA402SequenceAndAppliesTorque) {
  Rig rig;
  rig.nodes.power_on(0);
  rig.start_all();
  EXPECT_EQ(rig.nodes.applied_torque_nm(), 0.0);
  rig.enable_drive(1020);  // 0.0102 N*m
  EXPECT_EQ(rig.nodes.drive().state(), cia402::State::operation_enabled);
  EXPECT_DOUBLE_EQ(rig.nodes.applied_torque_nm(), 0.0102);
  const auto frames = rig.sync(truth_at(0));
  const auto t1 = rig.decoded<hal::DriveTpdo1>(frames);
  const auto t2 = rig.decoded<hal::DriveTpdo2>(frames);
  ASSERT_EQ(t1.size(), 1u);
  ASSERT_EQ(t2.size(), 1u);
  EXPECT_EQ(cia402::state_from_statusword(t1[0].statusword), cia402::State::operation_enabled);
  EXPECT_EQ(t2[0].torque_permille, 1020);
  // Quick stop: zero torque at once.
  rig.master_send(hal::encode(hal::DriveRpdo{cia402::kCwQuickStop, 1020}, rig.nodes.config().ids));
  EXPECT_EQ(rig.nodes.drive().state(), cia402::State::quick_stop_active);
  EXPECT_EQ(rig.nodes.applied_torque_nm(), 0.0);
}

TEST(SimNodes, RpdoTimeoutFaultsTheDriveSendsEmcyAndZeroesTorque) {
  RigNodesConfig cfg;
  cfg.rpdo_timeout_ns = 20 * kMs;
  cfg.heartbeat_period_ns = 0;
  Rig rig(cfg);
  rig.nodes.power_on(0);
  rig.start_all();
  rig.enable_drive(500);
  rig.drain();
  ASSERT_GT(rig.nodes.applied_torque_nm(), 0.0);
  rig.bus.set_now_ns(10 * kMs);
  rig.pump();
  EXPECT_EQ(rig.nodes.drive().state(), cia402::State::operation_enabled);
  rig.bus.set_now_ns(25 * kMs);
  rig.pump();  // fault reaction
  rig.pump();  // -> fault
  EXPECT_EQ(rig.nodes.drive().state(), cia402::State::fault);
  EXPECT_EQ(rig.nodes.applied_torque_nm(), 0.0);
  const auto emcy = rig.decoded<hal::EmcyMessage>(rig.drain());
  ASSERT_EQ(emcy.size(), 1u);
  EXPECT_EQ(emcy[0].node, 0x10);
  EXPECT_EQ(emcy[0].error_code, cia402::kEmcyRpdoTimeout);
  EXPECT_GE(rig.nodes.next_poll_ns(), 0);
}

TEST(SimNodes, MasterHeartbeatLossFaultsTheDrive) {
  RigNodesConfig cfg;
  cfg.master_heartbeat_timeout_ns = 300 * kMs;
  cfg.rpdo_timeout_ns = 0;
  cfg.heartbeat_period_ns = 0;
  Rig rig(cfg);
  rig.nodes.power_on(0);
  rig.start_all();
  rig.master_send(hal::encode(hal::HeartbeatMessage{0x01, hal::NmtState::operational}));
  rig.enable_drive(100);
  rig.bus.set_now_ns(301 * kMs);
  rig.pump();
  rig.pump();
  EXPECT_EQ(rig.nodes.drive().state(), cia402::State::fault);
  const auto emcy = rig.decoded<hal::EmcyMessage>(rig.drain());
  ASSERT_EQ(emcy.size(), 1u);
  EXPECT_EQ(emcy[0].error_code, cia402::kEmcyHeartbeat);
}

TEST(SimNodes, SensorValuesMatchTheTruthWithinQuantisation) {
  RigNodesConfig cfg;
  cfg.sensors.encoder_counts_per_rev = 4096;  // a coarse 12-bit encoder
  cfg.sensors.displacement_resolution_m = 1e-6;
  Rig rig(cfg);
  rig.nodes.power_on(0);
  rig.start_all();
  const double angle_step = 2 * std::numbers::pi / 4096;
  const int32_t count_step = (1 << 20) / 4096;
  for (int k = 0; k < 300; ++k) {
    const PlantSample t = truth_at(k * 7.3);
    const auto frames = rig.sync(t);
    const auto enc = rig.decoded<hal::EncoderTpdo>(frames);
    const auto disp = rig.decoded<hal::DisplacementTpdo>(frames);
    const auto d1 = rig.decoded<hal::DriveTpdo1>(frames);
    const auto d2 = rig.decoded<hal::DriveTpdo2>(frames);
    ASSERT_EQ(enc.size(), 1u);
    ASSERT_EQ(disp.size(), 1u);
    ASSERT_EQ(d1.size(), 1u);
    ASSERT_EQ(d2.size(), 1u);
    // Values are whole sensor steps and within half a step of the truth.
    EXPECT_EQ(enc[0].position_counts % count_step, 0);
    EXPECT_LE(std::abs(scaling::counts_to_rad(enc[0].position_counts) - t.theta_rad),
              0.5 * angle_step + 1e-12);
    EXPECT_LE(
        std::abs(scaling::counts_per_s_to_radps(enc[0].velocity_counts_per_s) - t.theta_dot_rad_s),
        0.5 * angle_step + 1e-12);
    EXPECT_LE(std::abs(scaling::counts_to_rad(d1[0].position_counts) - t.alpha_rad),
              0.5 * angle_step + 1e-12);
    EXPECT_LE(
        std::abs(scaling::counts_per_s_to_radps(d2[0].velocity_counts_per_s) - t.alpha_dot_rad_s),
        0.5 * angle_step + 1e-12);
    EXPECT_LE(std::abs(scaling::nm_to_metres(disp[0].x_nm) - t.x_m), 0.5e-6 + 1e-15);
    EXPECT_LE(std::abs(scaling::nm_to_metres(disp[0].y_nm) - t.y_m), 0.5e-6 + 1e-15);
    EXPECT_EQ(disp[0].x_nm % 1000, 0);
  }
}

TEST(SimNodes, RotorCentreFromTheModelState) {
  // x^2 + y^2 = rho^2 and the direction is the whirl angle theta + phi.
  for (double phi : {-1.0, 0.0, 0.4, 3.0}) {
    const PlantSample s = sample_from_state(0.0187, 0.3, phi, 1.0, 0.5, 0.6);
    EXPECT_NEAR(std::hypot(s.x_m, s.y_m), 0.0187, 1e-15);
    EXPECT_NEAR(std::remainder(std::atan2(s.y_m, s.x_m) - (0.3 + phi), 2 * std::numbers::pi), 0,
                1e-12);
    EXPECT_EQ(s.theta_rad, 0.3);
    EXPECT_EQ(s.alpha_dot_rad_s, 0.6);
  }
}

TEST(SimNodes, MeasurementDelayInPeriods) {
  RigNodesConfig cfg;
  cfg.sensors.delay_periods = 3;
  Rig rig(cfg);
  rig.nodes.power_on(0);
  rig.start_all();
  for (int k = 0; k < 20; ++k) {
    const auto enc = rig.decoded<hal::EncoderTpdo>(rig.sync(truth_at(k)));
    ASSERT_EQ(enc.size(), 1u);
    const double expected = truth_at(std::max(0, k - 3)).theta_rad;
    EXPECT_NEAR(scaling::counts_to_rad(enc[0].position_counts), expected, scaling::kRadPerCount);
  }
}

double sample_std(const std::vector<double>& v) {
  double m = 0;
  for (double x : v) m += x;
  m /= static_cast<double>(v.size());
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / static_cast<double>(v.size() - 1));
}

TEST(SimNodes, NoiseHasTheConfiguredSpreadAndBurstsEnd) {
  RigNodesConfig cfg;
  cfg.sensors.displacement_noise_m = 2e-6;
  cfg.heartbeat_period_ns = 0;
  Rig rig(cfg);
  rig.nodes.power_on(0);
  rig.start_all();
  const PlantSample t = truth_at(0);
  std::vector<double> err;
  const int n = 2000;
  for (int k = 0; k < n; ++k) {
    err.push_back(scaling::nm_to_metres(rig.decoded<hal::DisplacementTpdo>(rig.sync(t))[0].x_nm) -
                  t.x_m);
  }
  // Sample std of n normal draws: relative standard error ~ 1/sqrt(2n) = 1.6 %; allow 5 sigma.
  EXPECT_NEAR(sample_std(err), 2e-6, 2e-6 * 5 / std::sqrt(2.0 * n));
  // A burst of 1e-4 m for 0.1 s, then back to the base noise.
  Disturbance d;
  FaultCommand burst;
  ASSERT_FALSE(parse_fault_command("noise displacement 1e-4 0.1", burst).has_value());
  apply_fault(burst, rig.nodes, d, rig.sim_ep, rig.bus.now_ns(), 0);
  err.clear();
  for (int k = 0; k < 500; ++k) {
    err.push_back(scaling::nm_to_metres(rig.decoded<hal::DisplacementTpdo>(rig.sync(t))[0].x_nm) -
                  t.x_m);
  }
  EXPECT_NEAR(sample_std(err), std::hypot(1e-4, 2e-6), 1e-4 * 5 / std::sqrt(1000.0));
  rig.bus.advance_ns(200 * kMs);
  err.clear();
  for (int k = 0; k < 500; ++k) {
    err.push_back(scaling::nm_to_metres(rig.decoded<hal::DisplacementTpdo>(rig.sync(t))[0].x_nm) -
                  t.x_m);
  }
  EXPECT_LT(sample_std(err), 3e-6);
}

TEST(SimNodes, FrozenSensorRepeatsItsLastValue) {
  Rig rig;
  rig.nodes.power_on(0);
  rig.start_all();
  Disturbance d;
  const auto before = rig.decoded<hal::EncoderTpdo>(rig.sync(truth_at(1)))[0];
  apply_fault(FaultCommand{FaultCommand::Kind::freeze, 1}, rig.nodes, d, rig.sim_ep, 0, 0);
  for (int k = 2; k < 10; ++k) {
    const auto frames = rig.sync(truth_at(k));
    const auto e = rig.decoded<hal::EncoderTpdo>(frames)[0];
    EXPECT_EQ(e.position_counts, before.position_counts);
    EXPECT_EQ(e.velocity_counts_per_s, before.velocity_counts_per_s);
    // The other sensors keep tracking.
    EXPECT_NEAR(scaling::nm_to_metres(rig.decoded<hal::DisplacementTpdo>(frames)[0].x_nm),
                truth_at(k).x_m, 1e-9);
  }
  apply_fault(FaultCommand{FaultCommand::Kind::unfreeze, 1}, rig.nodes, d, rig.sim_ep, 0, 0);
  const auto after = rig.decoded<hal::EncoderTpdo>(rig.sync(truth_at(20)))[0];
  EXPECT_NEAR(scaling::counts_to_rad(after.position_counts), truth_at(20).theta_rad,
              scaling::kRadPerCount);
}

TEST(SimNodes, DropFractionIsBinomial) {
  RigNodesConfig cfg;
  cfg.heartbeat_period_ns = 0;
  Rig rig(cfg);
  rig.nodes.power_on(0);
  rig.start_all();
  rig.drain();  // the boot-up messages
  rig.nodes.faults().drop_fraction = 0.2;
  std::size_t got = 0;
  const int syncs = 2500;
  for (int k = 0; k < syncs; ++k) got += rig.sync(truth_at(k)).size();
  const double n = 4.0 * syncs;
  EXPECT_NEAR(static_cast<double>(got), 0.8 * n, 4 * std::sqrt(n * 0.2 * 0.8));
  EXPECT_EQ(rig.nodes.stats().frames_dropped_by_fault + got, static_cast<uint64_t>(n));
}

TEST(SimNodes, MalformedFramesAreCountedAndIgnored) {
  Rig rig;
  rig.nodes.power_on(0);
  rig.start_all();
  rig.enable_drive(300);
  const auto state = rig.nodes.drive().state();
  hal::CanFrame bad = hal::encode(hal::DriveRpdo{0, 300}, rig.nodes.config().ids);
  bad.dlc = 3;
  rig.master_send(bad);
  EXPECT_EQ(rig.last_event, RigNodes::Event::rejected);
  hal::CanFrame huge = hal::encode(hal::DriveRpdo{0x0F, 0}, rig.nodes.config().ids);
  huge.data[2] = 0xFF;
  huge.data[3] = 0x7F;  // 32767 per-mille: beyond the 10000 limit
  rig.master_send(huge);
  hal::CanFrame nmt = hal::encode(hal::NmtMessage{});
  nmt.data[0] = 0x42;
  rig.master_send(nmt);
  EXPECT_EQ(rig.nodes.stats().rejected_frames, 3u);
  EXPECT_EQ(rig.nodes.drive().state(), state);
  EXPECT_DOUBLE_EQ(rig.nodes.applied_torque_nm(), 0.003);
}

TEST(SimNodes, DriveFaultCommandAndErrorFrames) {
  Rig rig;
  rig.nodes.power_on(0);
  rig.start_all();
  rig.enable_drive(300);
  rig.drain();
  Disturbance d;
  FaultCommand c;
  ASSERT_FALSE(parse_fault_command("drive-fault", c).has_value());
  EXPECT_EQ(apply_fault(c, rig.nodes, d, rig.sim_ep, 0, 0), "ok");
  rig.pump();
  EXPECT_EQ(rig.nodes.applied_torque_nm(), 0.0);
  EXPECT_EQ(rig.decoded<hal::EmcyMessage>(rig.drain())[0].error_code, cia402::kEmcyGeneric);
  ASSERT_FALSE(parse_fault_command("error-frame busoff", c).has_value());
  apply_fault(c, rig.nodes, d, rig.sim_ep, 0, 0);
  hal::CanFrame f;
  EXPECT_EQ(rig.master.receive(f, rig.bus.now_ns()), hal::ReceiveResult::timeout);
  EXPECT_EQ(rig.master.bus_state(), hal::BusState::bus_off);
  ASSERT_FALSE(parse_fault_command("status", c).has_value());
  EXPECT_NE(apply_fault(c, rig.nodes, d, rig.sim_ep, 0, 0).find("drive=fault"), std::string::npos);
}

TEST(FaultCommands, ParseAndRejectWithClearMessages) {
  FaultCommand c;
  EXPECT_FALSE(parse_fault_command("heartbeat encoder off", c).has_value());
  EXPECT_EQ(c.kind, FaultCommand::Kind::heartbeat_off);
  EXPECT_EQ(c.node, 1);
  EXPECT_FALSE(parse_fault_command("  disturbance sine 0.002 1.5 ", c).has_value());
  EXPECT_EQ(c.kind, FaultCommand::Kind::disturbance_sine);
  EXPECT_DOUBLE_EQ(c.b, 1.5);
  const std::pair<const char*, const char*> bad[] = {
      {"", "empty"},
      {"explode", "unknown fault command 'explode'"},
      {"heartbeat gearbox off", "unknown node 'gearbox'"},
      {"heartbeat drive maybe", "expected off or on"},
      {"drop 1.5", "0..1"},
      {"drop abc", "not a finite number"},
      {"noise encoder -1 2", ">= 0"},
      {"freeze", "takes 1 argument"},
      {"error-frame loud", "expected passive"},
      {"disturbance 5", "<= 1 N*m"},
  };
  for (const auto& [text, expect] : bad) {
    const auto e = parse_fault_command(text, c);
    ASSERT_TRUE(e.has_value()) << text;
    EXPECT_NE(e->find(expect), std::string::npos) << text << " -> " << *e;
  }
  TimedFault t;
  EXPECT_FALSE(parse_timed_fault("0.25:freeze displacement", t).has_value());
  EXPECT_DOUBLE_EQ(t.at_s, 0.25);
  EXPECT_TRUE(parse_timed_fault("freeze displacement", t).has_value());
  EXPECT_TRUE(parse_timed_fault("-1:freeze displacement", t).has_value());
  EXPECT_TRUE(parse_timed_fault("1:status", t).has_value());
  Disturbance d;
  d.constant_nm = 0.001;
  d.sine_amplitude_nm = 0.002;
  d.sine_frequency_hz = 1;
  EXPECT_NEAR(d.torque_at(0.25), 0.003, 1e-15);
  EXPECT_NEAR(d.torque_at(0.5), 0.001, 1e-15);
}

TEST(SimNodes, ConfigValidation) {
  RigNodesConfig c;
  EXPECT_TRUE(validate(c).empty());
  c.sensors.encoder_counts_per_rev = 1000;  // not a power of two
  EXPECT_NE(validate(c).find("encoder_counts_per_rev"), std::string_view::npos);
  c = {};
  c.ids.encoder = c.ids.drive;
  EXPECT_NE(validate(c).find("distinct"), std::string_view::npos);
  c = {};
  c.sensors.delay_periods = 65;
  EXPECT_NE(validate(c).find("delay_periods"), std::string_view::npos);
}

}  // namespace
}  // namespace rigdrive::plant::nodes
