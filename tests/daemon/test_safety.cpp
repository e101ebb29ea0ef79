// Safety state machine: the start-up sequence, arm/disarm, every fault → FAULT with zero torque
// and quick stop in the same step, reset only once the cause is gone, orderly stop.
#include <gtest/gtest.h>

#include "rigdrive/daemon/safety.hpp"

namespace rd = rigdrive::daemon;
namespace cia = rigdrive::hal::cia402;

namespace {
constexpr int64_t kMs = 1'000'000;

struct Rig {
  rd::SafetyMachine m;
  int64_t t = 0;
  rd::SafetyInputs in;
  explicit Rig(bool armed = false) : m(rd::SafetyMachine::Params{armed, 100 * kMs, 0, 50 * kMs}) {}

  rd::SafetyOutputs step() {
    t += kMs;
    in.now_ns = t;
    auto out = m.step(in);
    in.cmd_arm = in.cmd_disarm = in.cmd_reset = in.cmd_stop = false;  // commands are edges
    return out;
  }
  // Healthy rig with the drive in `d`.
  void healthy(cia::State d) {
    in.all_heartbeats = true;
    in.all_pdos = true;
    in.drive = d;
    in.faults = 0;
  }
  void bring_to(rd::State target) {
    healthy(cia::State::switch_on_disabled);
    step();           // INIT → WAIT_NODES
    auto o = step();  // → ENABLING
    EXPECT_EQ(o.state, rd::State::enabling);
    EXPECT_TRUE(o.nmt_start_all);
    in.drive = m.armed() ? cia::State::operation_enabled : cia::State::switched_on;
    o = step();
    EXPECT_EQ(o.state, m.armed() ? rd::State::running : rd::State::disarmed);
    (void)target;
  }
};
}  // namespace

TEST(Safety, TableHasEveryStateAndNoDuplicateRows) {
  const auto t = rd::transition_table();
  for (std::size_t i = 0; i < t.size(); ++i)
    for (std::size_t j = i + 1; j < t.size(); ++j)
      EXPECT_FALSE(t[i].from == t[j].from && t[i].event == t[j].event) << i << "," << j;
  EXPECT_EQ(rd::find_transition(rd::State::running, rd::Event::fault), rd::State::fault);
  EXPECT_EQ(rd::find_transition(rd::State::fault, rd::Event::arm), std::nullopt);
  EXPECT_EQ(rd::find_transition(rd::State::disarmed, rd::Event::ready_armed), std::nullopt);
}

TEST(Safety, StartupWaitsForHeartbeatsThenEnablesAndStaysDisarmed) {
  Rig r;
  EXPECT_EQ(r.step().state, rd::State::wait_nodes);
  auto o = r.step();
  EXPECT_EQ(o.state, rd::State::wait_nodes) << "no heartbeats yet";
  EXPECT_FALSE(o.send_rpdo);
  r.healthy(cia::State::switch_on_disabled);
  o = r.step();
  EXPECT_EQ(o.state, rd::State::enabling);
  EXPECT_TRUE(o.nmt_start_all);
  EXPECT_EQ(o.drive_goal, cia::Goal::switched_on);
  r.in.drive = cia::State::switched_on;
  o = r.step();
  EXPECT_EQ(o.state, rd::State::disarmed);
  EXPECT_FALSE(o.apply_control);
}

TEST(Safety, ArmRunsDisarmStops) {
  Rig r;
  r.bring_to(rd::State::disarmed);
  r.in.cmd_arm = true;
  auto o = r.step();
  EXPECT_EQ(o.state, rd::State::enabling);
  EXPECT_EQ(o.drive_goal, cia::Goal::operation_enabled);
  EXPECT_FALSE(o.apply_control);
  r.in.drive = cia::State::operation_enabled;
  o = r.step();
  EXPECT_EQ(o.state, rd::State::running);
  EXPECT_TRUE(o.apply_control);
  r.in.cmd_disarm = true;
  o = r.step();
  EXPECT_EQ(o.state, rd::State::disarmed);
  EXPECT_FALSE(o.apply_control);
  EXPECT_EQ(o.drive_goal, cia::Goal::switched_on);
}

TEST(Safety, StartArmedGoesStraightToRunning) {
  Rig r(true);
  r.bring_to(rd::State::running);
  EXPECT_EQ(r.m.state(), rd::State::running);
}

TEST(Safety, EveryOperatingFaultStopsTheDriveInTheSameStep) {
  const rd::FaultMask faults[] = {rd::kFaultPdoMissing, rd::kFaultHeartbeat,  rd::kFaultDriveStatus,
                                  rd::kFaultEmcy,       rd::kFaultBusOff,     rd::kFaultNonFinite,
                                  rd::kFaultThetaBound, rd::kFaultOverruns,   rd::kFaultSensorRange,
                                  rd::kFaultNodeState,  rd::kFaultSensorStuck};
  for (const auto f : faults) {
    Rig r(true);
    r.bring_to(rd::State::running);
    r.in.faults = f;
    const auto o = r.step();
    EXPECT_EQ(o.state, rd::State::fault) << rd::fault_names(f);
    EXPECT_FALSE(o.apply_control) << rd::fault_names(f);
    EXPECT_TRUE(o.send_rpdo);
    EXPECT_EQ(o.drive_goal, cia::Goal::quick_stop);
    EXPECT_EQ(o.first_cause, f);
    EXPECT_EQ(rd::fault_names(o.latched), rd::fault_names(f));
  }
}

TEST(Safety, PdoFaultsAreNotWatchedBeforeTheNodesRun) {
  Rig r;
  r.step();
  r.in.faults = rd::kFaultPdoMissing | rd::kFaultHeartbeat;
  EXPECT_EQ(r.step().state, rd::State::wait_nodes);
  r.in.faults = rd::kFaultBusOff;
  EXPECT_EQ(r.step().state, rd::State::fault);
}

TEST(Safety, EnableTimeoutFaults) {
  Rig r;
  r.healthy(cia::State::fault);
  r.step();
  EXPECT_EQ(r.step().state, rd::State::enabling);
  auto o = r.step();
  EXPECT_EQ(o.drive_goal, cia::Goal::fault_reset) << "a faulted drive is reset first";
  for (int i = 0; i < 120 && o.state == rd::State::enabling; ++i) o = r.step();
  EXPECT_EQ(o.state, rd::State::fault);
  EXPECT_TRUE(o.first_cause & rd::kFaultEnableTimeout);
  EXPECT_TRUE(o.first_cause & rd::kFaultDriveStatus);
}

TEST(Safety, ResetIsRefusedWhileTheCauseIsActiveThenRecovers) {
  Rig r(true);
  r.bring_to(rd::State::running);
  r.in.faults = rd::kFaultHeartbeat | rd::kFaultPdoMissing;
  r.in.all_heartbeats = false;
  EXPECT_EQ(r.step().state, rd::State::fault);
  r.in.cmd_reset = true;
  auto o = r.step();
  EXPECT_EQ(o.state, rd::State::fault);
  EXPECT_EQ(o.reset_reply, rd::CommandReply::rejected_cause_active);
  // Nodes come back (pre-operational: PDOs still missing, which start-up will fix).
  r.in.faults = rd::kFaultPdoMissing;
  r.in.all_heartbeats = true;
  r.in.cmd_reset = true;
  o = r.step();
  EXPECT_EQ(o.reset_reply, rd::CommandReply::accepted);
  EXPECT_EQ(o.state, rd::State::wait_nodes);
  EXPECT_EQ(o.latched, 0u);
  r.healthy(cia::State::quick_stop_active);
  EXPECT_EQ(r.step().state, rd::State::enabling);
  r.in.drive = cia::State::operation_enabled;
  EXPECT_EQ(r.step().state, rd::State::running) << "armed intent survives a fault";
}

TEST(Safety, ResetOutsideFaultIsRejected) {
  Rig r;
  r.bring_to(rd::State::disarmed);
  r.in.cmd_reset = true;
  EXPECT_EQ(r.step().reset_reply, rd::CommandReply::rejected_not_in_fault);
}

TEST(Safety, StopFromRunningRampsThenDisables) {
  Rig r(true);
  r.bring_to(rd::State::running);
  r.in.cmd_stop = true;
  auto o = r.step();
  EXPECT_EQ(o.state, rd::State::stopping);
  EXPECT_TRUE(o.ramp_torque);
  EXPECT_EQ(o.drive_goal, cia::Goal::operation_enabled);
  o = r.step();
  EXPECT_TRUE(o.ramp_torque);
  r.in.torque_ramp_done = true;
  o = r.step();
  EXPECT_FALSE(o.ramp_torque);
  EXPECT_EQ(o.drive_goal, cia::Goal::disabled);
  EXPECT_EQ(o.state, rd::State::stopping) << "waits for the drive to report disabled";
  r.in.drive = cia::State::switch_on_disabled;
  EXPECT_EQ(r.step().state, rd::State::stopped);
}

TEST(Safety, StopWithADeadDriveStillEndsAfterTheTimeout) {
  Rig r;
  r.bring_to(rd::State::disarmed);
  r.in.cmd_stop = true;
  auto o = r.step();
  EXPECT_EQ(o.state, rd::State::stopping);
  for (int i = 0; i < 60 && o.state == rd::State::stopping; ++i) o = r.step();
  EXPECT_EQ(o.state, rd::State::stopped);
}
