// hal::Master and the per-node drivers on the in-process bus alone: boot-up reported, heartbeat
// timeout → node lost, EMCY decoded, PDOs → signals with the protocol's scaling and the time they
// came, a wrong DLC counted and ignored, a stale PDO dropped, SYNC and our heartbeat produced,
// NMT start and its retry, and the CiA 402 driver enabling hal's drive model and clearing a fault.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "rigdrive/hal/canopen/cia402.hpp"
#include "rigdrive/hal/master/master.hpp"
#include "rigdrive/hal/master/node_drivers.hpp"
#include "rigdrive/hal/transport/inproc_bus.hpp"

namespace rh = rigdrive::hal;
namespace cia = rigdrive::hal::cia402;

namespace {
constexpr int64_t kMs = 1'000'000;
constexpr double kPi = std::numbers::pi;

// A test clock and an event log behind the master's hooks.
struct Harness {
  int64_t t_ns = 1'000 * kMs;
  std::vector<rh::MasterEvent> events;
  static int64_t now(void* self) { return static_cast<Harness*>(self)->t_ns; }
  static void on_event(void* self, const rh::MasterEvent& e) noexcept {
    static_cast<Harness*>(self)->events.push_back(e);
  }
  rh::MasterHooks hooks() { return {this, &Harness::now, &Harness::on_event}; }
};

rh::MasterParams params() {
  rh::MasterParams p;
  p.heartbeat_timeout_ns = {500 * kMs, 500 * kMs, 500 * kMs, 500 * kMs};
  p.master_heartbeat_ns = 100 * kMs;
  return p;
}

rh::CanFrame heartbeat(uint8_t node, rh::NmtState s) {
  return rh::encode(rh::HeartbeatMessage{node, s});
}

// Takes every frame the master sent.
std::vector<rh::CanFrame> sent(rh::InProcessBus& bus) {
  std::vector<rh::CanFrame> out;
  rh::CanFrame f;
  while (bus.nodes().receive(f, 0) == rh::ReceiveResult::frame) out.push_back(f);
  return out;
}
}  // namespace

TEST(Master, BootUpIsReportedAndAHeartbeatTimeoutLosesTheNode) {
  rh::InProcessBus bus;
  Harness h;
  rh::Master m(params(), bus.master(), h.hooks());
  const rh::NodeIds ids;
  EXPECT_FALSE(m.update_health(h.t_ns));  // never heard of

  m.handle(heartbeat(ids.encoder, rh::NmtState::boot_up), h.t_ns);
  const rh::NodeStatus& enc = m.node(rh::NodeRole::encoder);
  EXPECT_EQ(enc.boot_ups, 1u);
  EXPECT_EQ(enc.nmt_state, static_cast<uint8_t>(rh::NmtState::boot_up));
  ASSERT_EQ(h.events.size(), 1u);
  EXPECT_EQ(h.events[0].kind, rh::MasterEventKind::boot_up);
  EXPECT_EQ(h.events[0].a, rh::index(rh::NodeRole::encoder));

  for (const rh::NodeRole r : rh::kNodeRoles)
    m.handle(heartbeat(rh::node_id(ids, r), rh::NmtState::operational), h.t_ns);
  EXPECT_TRUE(m.update_health(h.t_ns + 500 * kMs));  // exactly at the timeout: alive
  EXPECT_FALSE(m.any_not_operational());
  // The encoder keeps beating, the others fall silent.
  m.handle(heartbeat(ids.encoder, rh::NmtState::operational), h.t_ns + 400 * kMs);
  EXPECT_FALSE(m.update_health(h.t_ns + 500 * kMs + 1));
  EXPECT_FALSE(m.node(rh::NodeRole::drive).alive);
  EXPECT_TRUE(m.node(rh::NodeRole::encoder).alive);
  EXPECT_FALSE(m.node(rh::NodeRole::displacement).alive);
  EXPECT_EQ(h.events.size(), 1u);  // only the boot-up was an event

  // Each node has its own consumer time.
  rh::MasterParams p = params();
  p.heartbeat_timeout_ns[rh::index(rh::NodeRole::displacement)] = 50 * kMs;
  rh::Master m2(p, bus.master(), h.hooks());
  for (const rh::NodeRole r : rh::kNodeRoles)
    m2.handle(heartbeat(rh::node_id(ids, r), rh::NmtState::operational), h.t_ns);
  EXPECT_FALSE(m2.update_health(h.t_ns + 51 * kMs));
  EXPECT_TRUE(m2.node(rh::NodeRole::drive).alive);
  EXPECT_FALSE(m2.node(rh::NodeRole::displacement).alive);

  // A heartbeat of a node that is not ours changes nothing.
  m.handle(heartbeat(0x55, rh::NmtState::boot_up), h.t_ns);
  EXPECT_EQ(h.events.size(), 1u);
}

TEST(Master, EmcyIsDecodedAndAnErrorResetClearsIt) {
  rh::InProcessBus bus;
  Harness h;
  rh::Master m(params(), bus.master(), h.hooks());
  const rh::NodeIds ids;
  rh::EmcyMessage em;
  em.node = ids.displacement;
  em.error_code = cia::kEmcySensor;
  em.error_register = 0x01;
  ASSERT_EQ(bus.nodes().send(rh::encode(em)), rh::SendResult::ok);
  (void)m.read(h.t_ns, h.t_ns);  // collects nothing of the PDO set, drains the EMCY
  const rh::NodeStatus& d = m.node(rh::NodeRole::displacement);
  EXPECT_EQ(d.last_emcy_code, cia::kEmcySensor);
  EXPECT_EQ(d.emcys, 1u);
  EXPECT_TRUE(m.emcy_active());
  ASSERT_EQ(h.events.size(), 1u);
  EXPECT_EQ(h.events[0].kind, rh::MasterEventKind::emcy);
  EXPECT_EQ(h.events[0].a, rh::index(rh::NodeRole::displacement));
  EXPECT_EQ(h.events[0].b, cia::kEmcySensor);

  em.error_code = cia::kEmcyErrorReset;
  m.handle(rh::encode(em), h.t_ns);
  EXPECT_FALSE(m.emcy_active());
  EXPECT_EQ(d.emcys, 2u);
  m.handle(rh::encode(rh::EmcyMessage{ids.drive, cia::kEmcyRpdoTimeout, 0x11, {}}), h.t_ns);
  EXPECT_TRUE(m.emcy_active());
  m.clear_emcy();  // the loop restarts the nodes
  EXPECT_FALSE(m.emcy_active());
}

TEST(Master, PdosBecomeSignalsWithTheProtocolScalingAndTheirTime) {
  rh::InProcessBus bus;
  Harness h;
  rh::MasterParams p = params();
  p.torque_scale.rated_nm = 0.02;  // the drive's own unit: 1 per-mille = 20 µN m
  rh::Master m(p, bus.master(), h.hooks());
  const rh::NodeIds ids;
  const int32_t quarter_rev = 1 << 18;
  ASSERT_EQ(
      bus.nodes().send(rh::encode(
          rh::DriveTpdo1{cia::statusword_for(cia::State::operation_enabled), quarter_rev}, ids)),
      rh::SendResult::ok);
  ASSERT_EQ(bus.nodes().send(rh::encode(rh::DriveTpdo2{1 << 20, 500}, ids)), rh::SendResult::ok);
  ASSERT_EQ(bus.nodes().send(rh::encode(rh::EncoderTpdo{-quarter_rev, -(1 << 19)}, ids)),
            rh::SendResult::ok);
  ASSERT_EQ(bus.nodes().send(rh::encode(rh::DisplacementTpdo{19'000'000, -1234}, ids)),
            rh::SendResult::ok);
  // The SYNC at the harness clock (1 s): the PDOs' receive stamps (the bus's CLOCK_MONOTONIC)
  // are later, so they answer this SYNC.
  m.send_sync(1, h.t_ns);
  h.t_ns += 3 * kMs;
  EXPECT_TRUE(m.read(h.t_ns + 10 * kMs, h.t_ns));
  EXPECT_TRUE(m.samples_complete());

  const rh::DriveSignals& d = m.drive().signals();
  EXPECT_TRUE(d.status_fresh && d.motion_fresh && d.statusword_seen);
  EXPECT_EQ(d.state(), cia::State::operation_enabled);
  EXPECT_FALSE(d.faulted());
  EXPECT_DOUBLE_EQ(d.position_rad, kPi / 2);
  EXPECT_DOUBLE_EQ(d.velocity_rad_s, 2 * kPi);
  EXPECT_DOUBLE_EQ(d.torque_actual_nm, 0.01);  // 500 ‰ of 0.02 N m
  EXPECT_EQ(d.status_sample_ns, h.t_ns);
  EXPECT_EQ(rh::signal_age_ns(d.motion_sample_ns, h.t_ns + 2 * kMs), 2 * kMs);
  const rh::EncoderSignals& e = m.encoder().signals();
  EXPECT_TRUE(e.fresh);
  EXPECT_DOUBLE_EQ(e.angle_rad, -kPi / 2);
  EXPECT_DOUBLE_EQ(e.rate_rad_s, -kPi);
  const rh::DisplacementSignals& x = m.displacement().signals();
  EXPECT_TRUE(x.fresh);
  EXPECT_DOUBLE_EQ(x.x_m, 0.019);
  EXPECT_DOUBLE_EQ(x.y_m, -1.234e-6);
  EXPECT_EQ(m.decode_counters().ok, 4u);
  // A PDO proves its node operational before its heartbeat says so.
  EXPECT_FALSE(m.any_not_operational());

  // The next cycle without PDOs: not fresh, values kept, ages grow.
  EXPECT_TRUE(m.read(h.t_ns, h.t_ns));
  EXPECT_FALSE(m.samples_complete());
  EXPECT_FALSE(m.drive().signals().status_fresh);
  EXPECT_FALSE(m.encoder().signals().fresh);
  EXPECT_DOUBLE_EQ(m.displacement().signals().x_m, 0.019);
  EXPECT_EQ(rh::signal_age_ns(m.encoder().signals().sample_ns, h.t_ns + kMs), kMs);
  EXPECT_EQ(rh::signal_age_ns(0, h.t_ns), -1);
}

TEST(Master, AFrameWithAWrongDlcIsCountedAndIgnored) {
  rh::InProcessBus bus;
  Harness h;
  rh::Master m(params(), bus.master(), h.hooks());
  const rh::NodeIds ids;
  rh::CanFrame f = rh::encode(rh::EncoderTpdo{123, 456}, ids);
  f.dlc = 7;
  m.handle(f, h.t_ns);
  rh::CanFrame hb = heartbeat(ids.drive, rh::NmtState::operational);
  hb.dlc = 2;
  m.handle(hb, h.t_ns);
  EXPECT_EQ(m.decode_counters().wrong_dlc, 2u);
  EXPECT_EQ(m.decode_counters().ok, 0u);
  EXPECT_FALSE(m.encoder().signals().fresh);
  EXPECT_EQ(m.encoder().signals().sample_ns, 0);
  EXPECT_EQ(m.node(rh::NodeRole::encoder).nmt_state, 0xFF);  // not taken for operational
  EXPECT_EQ(m.node(rh::NodeRole::drive).last_heartbeat_ns, 0);
  // Not a frame of the rig: counted as unknown.
  rh::CanFrame other;
  other.id = 0x123;
  m.handle(other, h.t_ns);
  EXPECT_EQ(m.decode_counters().unknown_cob_id, 1u);
}

TEST(Master, APdoReceivedBeforeThisCyclesSyncIsStaleAndDropped) {
  rh::InProcessBus bus;
  Harness h;
  rh::Master m(params(), bus.master(), h.hooks());
  const rh::NodeIds ids;
  m.send_sync(1, h.t_ns);  // sync_t = the harness clock
  rh::CanFrame late = rh::encode(rh::DisplacementTpdo{1, 2}, ids);
  late.rx_timestamp_ns = h.t_ns - 1;  // answered the previous SYNC
  m.handle(late, h.t_ns);
  EXPECT_EQ(m.stale_pdos(), 1u);
  EXPECT_FALSE(m.displacement().signals().fresh);
  late.rx_timestamp_ns = h.t_ns;  // at the SYNC or after: this cycle's
  m.handle(late, h.t_ns);
  EXPECT_EQ(m.stale_pdos(), 1u);
  EXPECT_TRUE(m.displacement().signals().fresh);
  // Heartbeats are never stale.
  rh::CanFrame hb = heartbeat(ids.drive, rh::NmtState::operational);
  hb.rx_timestamp_ns = h.t_ns - 1;
  m.handle(hb, h.t_ns);
  EXPECT_EQ(m.node(rh::NodeRole::drive).last_heartbeat_ns, h.t_ns);
}

TEST(Master, SendsSyncWithItsCounterAndItsHeartbeatWhenDue) {
  rh::InProcessBus bus;
  Harness h;
  rh::Master m(params(), bus.master(), h.hooks());
  m.send_sync(7, h.t_ns);
  auto f = sent(bus);
  ASSERT_EQ(f.size(), 2u);
  EXPECT_EQ(f[0].id, rh::kCobSync);
  ASSERT_EQ(f[0].dlc, 1);
  EXPECT_EQ(f[0].data[0], 7);
  EXPECT_EQ(f[1].id, rh::cob_heartbeat(0x01));
  EXPECT_EQ(f[1].data[0], static_cast<uint8_t>(rh::NmtState::operational));
  m.send_sync(8, h.t_ns + 99 * kMs);  // heartbeat not due yet
  f = sent(bus);
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0].data[0], 8);
  m.send_sync(9, h.t_ns + 100 * kMs);
  EXPECT_EQ(sent(bus).size(), 2u);
}

TEST(Master, NmtStartIsRepeatedForANodeThatIsNotOperationalButNotBeforeItsBoot) {
  rh::InProcessBus bus;
  Harness h;
  rh::Master m(params(), bus.master(), h.hooks());
  const rh::NodeIds ids;
  auto nmt_starts = [&] {
    int n = 0;
    for (const rh::CanFrame& f : sent(bus))
      n += f.id == rh::kCobNmt && f.data[0] == 0x01 && f.data[1] == rh::kNmtAllNodes;
    return n;
  };
  m.set_node_booted(rh::NodeRole::encoder, false);  // its SDO boot is still running
  m.maintain_nmt(true, true, 100, h.t_ns);
  EXPECT_EQ(nmt_starts(), 0);
  m.set_node_booted(rh::NodeRole::encoder, true);
  EXPECT_TRUE(m.all_booted());
  m.maintain_nmt(true, false, 100, h.t_ns);
  EXPECT_EQ(nmt_starts(), 1);
  // Every node reports pre-operational: retried every kNmtRetryCycles cycles.
  for (const rh::NodeRole r : rh::kNodeRoles)
    m.handle(heartbeat(rh::node_id(ids, r), rh::NmtState::pre_operational), h.t_ns);
  int starts = 0;
  for (uint64_t c = 101; c <= 130; ++c) {
    m.maintain_nmt(false, true, c, h.t_ns);
    starts += nmt_starts();
  }
  EXPECT_EQ(starts, 3);  // cycles 110, 120, 130
  // All operational: no retry.
  for (const rh::NodeRole r : rh::kNodeRoles)
    m.handle(heartbeat(rh::node_id(ids, r), rh::NmtState::operational), h.t_ns);
  m.maintain_nmt(false, true, 200, h.t_ns);
  EXPECT_EQ(nmt_starts(), 0);
}

// The driver against hal's drive-side CiA 402 table: the enable sequence reaches operation
// enabled with the torque applied, a fault stops the torque and the fault reset clears it.
// A frame to a driver as the master hands it over: unpacked through the table's slot.
template <typename Driver>
void feed(Driver& driver, const rh::SignalTable& table, const rh::CanFrame& f, int64_t t) {
  const int n = table.rx_slot(f.id);
  ASSERT_NE(n, rh::kNoSlot) << "COB-ID " << f.id << " is not in the table";
  std::array<int64_t, rh::kSignalCount> counts{};
  ASSERT_TRUE(table.unpack(static_cast<std::size_t>(n), f, counts));
  driver.on_pdo(table.rx(static_cast<std::size_t>(n)), counts, 1u << n, t);
}

TEST(Cia402DriveDriver, EnablesTheDriveAndClearsAFault) {
  const rh::NodeIds ids;
  const rh::SignalTable table = rh::rigdrive_signal_table(ids);
  rh::Cia402DriveDriver driver(table, rh::scaling::TorqueScale{});
  const auto tpdo1 = [&](uint16_t statusword) {
    return rh::encode(rh::DriveTpdo1{statusword, 0}, ids);
  };
  cia::Drive drive(cia::Drive::Config{0, 10000});
  drive.power_on();
  int64_t t = 1;
  // One cycle: the drive's TPDO1 to the driver, the driver's RPDO to the drive.
  auto cycle = [&](cia::Goal goal, double torque_nm) {
    driver.begin_cycle();
    feed(driver, table, tpdo1(drive.statusword()), t);
    const rh::CanFrame f = driver.write(goal, torque_nm);
    rh::Message msg;
    EXPECT_EQ(rh::decode(f, ids, msg), rh::DecodeError::ok);
    const auto* rp = std::get_if<rh::DriveRpdo>(&msg);
    EXPECT_NE(rp, nullptr);
    if (rp != nullptr) drive.on_rpdo(rp->controlword, rp->target_torque_permille, t);
    drive.tick(++t);
  };
  int steps = 0;
  while (drive.state() != cia::State::operation_enabled && steps < 10) {
    cycle(cia::Goal::operation_enabled, 0.05);
    ++steps;
  }
  EXPECT_EQ(drive.state(), cia::State::operation_enabled);
  EXPECT_LE(steps, 4);  // shutdown, switch on, enable operation (+ one to see the state)
  cycle(cia::Goal::operation_enabled, 0.05);
  EXPECT_EQ(drive.torque_permille(), 5000);  // 0.05 N m in per-mille of 0.01 N m
  feed(driver, table, tpdo1(drive.statusword()), t);
  EXPECT_EQ(driver.signals().state(), cia::State::operation_enabled);

  // Fault reaction: the drive drops its torque, the driver reports the fault.
  drive.raise_fault(cia::kEmcyGeneric);
  drive.tick(++t);
  feed(driver, table, tpdo1(drive.statusword()), t);
  EXPECT_TRUE(driver.signals().faulted());
  EXPECT_EQ(drive.torque_permille(), 0);
  // Enabling does not clear a fault; the fault reset goal does (a 0 → 1 edge of bit 7).
  for (int i = 0; i < 5; ++i) cycle(cia::Goal::operation_enabled, 0.0);
  EXPECT_EQ(drive.state(), cia::State::fault);
  for (int i = 0; i < 5 && drive.state() == cia::State::fault; ++i)
    cycle(cia::Goal::fault_reset, 0.0);
  EXPECT_NE(drive.state(), cia::State::fault);
  steps = 0;
  while (drive.state() != cia::State::operation_enabled && steps < 10) {
    cycle(cia::Goal::operation_enabled, 0.0);
    ++steps;
  }
  EXPECT_EQ(drive.state(), cia::State::operation_enabled);
  // Quick stop from operation enabled.
  for (int i = 0; i < 3; ++i) cycle(cia::Goal::quick_stop, 0.05);
  EXPECT_EQ(drive.state(), cia::State::quick_stop_active);
  EXPECT_EQ(driver.controlword(), cia::kCwQuickStop);
}

TEST(Cia402DriveDriver, TorqueIsClampedToTheDrivesMaximum) {
  const rh::NodeIds ids;
  const rh::SignalTable table = rh::rigdrive_signal_table(ids);
  rh::Cia402DriveDriver driver(table, rh::scaling::TorqueScale{0.01, 2000});
  rh::Message msg;
  ASSERT_EQ(rh::decode(driver.write(cia::Goal::operation_enabled, 1.0), ids, msg),
            rh::DecodeError::ok);
  EXPECT_EQ(std::get<rh::DriveRpdo>(msg).target_torque_permille, 2000);
  ASSERT_EQ(rh::decode(driver.write(cia::Goal::operation_enabled, -0.0123), ids, msg),
            rh::DecodeError::ok);
  EXPECT_EQ(std::get<rh::DriveRpdo>(msg).target_torque_permille, -1230);
  EXPECT_FALSE(driver.signals().state());  // no statusword yet
}

TEST(EncoderAndDisplacementDrivers, ScaleTheirPdosAndKeepTheLastValue) {
  const rh::NodeIds ids;
  const rh::SignalTable table = rh::rigdrive_signal_table(ids);
  rh::EncoderDriver enc(table);
  // one turn (wrapped count), π/2 rad/s
  feed(enc, table, rh::encode(rh::EncoderTpdo{1 << 20, 1 << 18}, ids), 42);
  EXPECT_DOUBLE_EQ(enc.signals().angle_rad, 2 * kPi);
  EXPECT_DOUBLE_EQ(enc.signals().rate_rad_s, kPi / 2);
  EXPECT_EQ(enc.signals().sample_ns, 42);
  enc.begin_cycle();
  EXPECT_FALSE(enc.signals().fresh);
  EXPECT_DOUBLE_EQ(enc.signals().angle_rad, 2 * kPi);

  rh::DisplacementDriver disp(table);
  feed(disp, table, rh::encode(rh::DisplacementTpdo{-50'000'000, 1}, ids), 7);
  EXPECT_TRUE(disp.signals().fresh);
  EXPECT_DOUBLE_EQ(disp.signals().x_m, -0.05);
  EXPECT_DOUBLE_EQ(disp.signals().y_m, 1e-9);
  EXPECT_EQ(disp.signals().sample_ns, 7);
}

// The drive's unit as its boot read it, posted from another thread: the RPDO carries the torque
// in the old unit until the master takes the new one over at its next SYNC or RPDO.
TEST(Master, APostedTorqueUnitIsTakenOverAtTheNextRpdo) {
  rh::InProcessBus bus;
  Harness h;
  rh::Master m(params(), bus.master(), h.hooks());  // default unit: 10 mN m, 10000 per mille
  const rh::NodeIds ids;
  auto rpdo_permille = [&] {
    int16_t permille = 0;
    for (const rh::CanFrame& f : sent(bus)) {
      rh::Message msg;
      if (rh::decode(f, ids, msg) != rh::DecodeError::ok) continue;
      if (const auto* rp = std::get_if<rh::DriveRpdo>(&msg)) permille = rp->target_torque_permille;
    }
    return permille;
  };
  m.write(cia::Goal::operation_enabled, 0.005, h.t_ns);
  EXPECT_EQ(rpdo_permille(), 500);
  m.post_torque_unit(20, 1500);  // 20 mN m rated, at most 150 % of it (0.03 N m)
  EXPECT_DOUBLE_EQ(m.drive().torque_scale().rated_nm, 0.01) << "taken only by the RT side";
  m.write(cia::Goal::operation_enabled, 0.005, h.t_ns);
  EXPECT_EQ(rpdo_permille(), 250);
  EXPECT_DOUBLE_EQ(m.drive().torque_scale().rated_nm, 0.02);
  EXPECT_EQ(m.drive().torque_scale().max_permille, 1500);
  m.write(cia::Goal::operation_enabled, 1.0, h.t_ns);
  EXPECT_EQ(rpdo_permille(), 1500) << "clamped at the new maximum";
  // At SYNC as well.
  m.post_torque_unit(5, 10000);
  m.send_sync(1, h.t_ns);
  EXPECT_DOUBLE_EQ(m.drive().torque_scale().rated_nm, 0.005);
}

// A rig without lateral motion has no displacement node (NodeSet::for_rig(false)): the cycle's
// samples are complete without its PDO, the heartbeat consumer does not wait for it, nothing of
// it counts (its PDO, heartbeat and boot-up are not taken), and being told it is not booted does
// not hold the NMT start. With all three roles the same traffic is incomplete.
TEST(Master, AnAbsentRoleIsNeitherAwaitedNorSupervised) {
  const rh::NodeIds ids;
  for (const bool lateral : {false, true}) {
    SCOPED_TRACE(lateral ? "all three roles" : "no displacement node");
    rh::InProcessBus bus;
    Harness h;
    rh::MasterParams p = params();
    p.nodes = rh::NodeSet::for_rig(lateral);
    EXPECT_EQ(p.nodes.has(rh::NodeRole::displacement), lateral);
    rh::Master m(p, bus.master(), h.hooks());
    m.set_node_booted(rh::NodeRole::displacement, false);
    EXPECT_EQ(m.all_booted(), !lateral);
    m.set_node_booted(rh::NodeRole::displacement, true);

    for (const rh::NodeRole r : {rh::NodeRole::drive, rh::NodeRole::encoder})
      m.handle(heartbeat(rh::node_id(ids, r), rh::NmtState::operational), h.t_ns);
    EXPECT_EQ(m.update_health(h.t_ns), !lateral);
    EXPECT_EQ(m.any_not_operational(), lateral);

    ASSERT_EQ(bus.nodes().send(rh::encode(
                  rh::DriveTpdo1{cia::statusword_for(cia::State::operation_enabled), 0}, ids)),
              rh::SendResult::ok);
    ASSERT_EQ(bus.nodes().send(rh::encode(rh::DriveTpdo2{0, 0}, ids)), rh::SendResult::ok);
    ASSERT_EQ(bus.nodes().send(rh::encode(rh::EncoderTpdo{0, 0}, ids)), rh::SendResult::ok);
    m.send_sync(1, h.t_ns);
    h.t_ns += 3 * kMs;
    EXPECT_TRUE(m.read(h.t_ns + 2 * kMs, h.t_ns));
    EXPECT_EQ(m.samples_complete(), !lateral);

    // The absent node's own traffic is not taken: its PDO changes no signal, its boot-up is no
    // event.
    const std::size_t events = h.events.size();
    m.handle(rh::encode(rh::DisplacementTpdo{19'000'000, 0}, ids), h.t_ns);
    m.handle(heartbeat(ids.displacement, rh::NmtState::boot_up), h.t_ns);
    EXPECT_EQ(m.displacement().signals().fresh, lateral);
    EXPECT_EQ(h.events.size(), events + (lateral ? 1u : 0u));
  }
}
