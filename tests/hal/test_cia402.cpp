// CiA 402 power state machine: command decoding against the standard's bit patterns, every
// transition of the table on the drive, faults, fault reset edges, RPDO watchdog, master helper.
#include <gtest/gtest.h>

#include <map>
#include <set>
#include <vector>

#include "rigdrive/hal/canopen/cia402.hpp"

namespace rigdrive::hal::cia402 {
namespace {

// The standard's statusword patterns (mask, value), written out independently of the code.
struct Pattern {
  uint16_t mask, value;
};
const std::map<State, Pattern> kStatus = {
    {State::not_ready_to_switch_on, {0x4F, 0x00}}, {State::switch_on_disabled, {0x4F, 0x40}},
    {State::ready_to_switch_on, {0x6F, 0x21}},     {State::switched_on, {0x6F, 0x23}},
    {State::operation_enabled, {0x6F, 0x27}},      {State::quick_stop_active, {0x6F, 0x07}},
    {State::fault_reaction_active, {0x4F, 0x0F}},  {State::fault, {0x4F, 0x08}},
};
// The standard's controlword command patterns (bit 7 = 0).
const std::vector<std::pair<Command, Pattern>> kCommands = {
    {Command::shutdown, {0x87, 0x06}},         {Command::switch_on, {0x8F, 0x07}},
    {Command::switch_on_enable, {0x8F, 0x0F}}, {Command::disable_voltage, {0x82, 0x00}},
    {Command::quick_stop, {0x86, 0x02}},
};

bool matches(uint16_t word, Pattern p) {
  return (word & p.mask) == p.value;
}

const std::vector<State> kAllStates = {State::not_ready_to_switch_on, State::switch_on_disabled,
                                       State::ready_to_switch_on,     State::switched_on,
                                       State::operation_enabled,      State::quick_stop_active,
                                       State::fault_reaction_active,  State::fault};
const std::vector<Command> kAllCommands = {Command::shutdown,         Command::switch_on,
                                           Command::switch_on_enable, Command::disable_voltage,
                                           Command::quick_stop,       Command::fault_reset};

uint16_t controlword_for(Command c) {
  switch (c) {
    case Command::shutdown:
      return kCwShutdown;
    case Command::switch_on:
      return kCwSwitchOn;
    case Command::switch_on_enable:
      return kCwEnableOperation;
    case Command::disable_voltage:
      return kCwDisableVoltage;
    case Command::quick_stop:
      return kCwQuickStop;
    case Command::fault_reset:
      return kCwFaultReset;
    case Command::none:
      break;
  }
  return 0;
}

// Drives a fresh drive into `target` through documented transitions only.
Drive drive_in(State target) {
  Drive d(Drive::Config{.rpdo_timeout_ns = 0, .max_torque_permille = 10000});
  if (target == State::not_ready_to_switch_on) return d;
  d.power_on();
  int64_t t = 0;
  auto cmd = [&](uint16_t cw) { d.on_rpdo(cw, 500, t += 1000); };
  switch (target) {
    case State::switch_on_disabled:
      break;
    case State::ready_to_switch_on:
      cmd(kCwShutdown);
      break;
    case State::switched_on:
      cmd(kCwShutdown), cmd(kCwSwitchOn);
      break;
    case State::operation_enabled:
      cmd(kCwShutdown), cmd(kCwSwitchOn), cmd(kCwEnableOperation);
      break;
    case State::quick_stop_active:
      cmd(kCwShutdown), cmd(kCwSwitchOn), cmd(kCwEnableOperation), cmd(kCwQuickStop);
      break;
    case State::fault_reaction_active:
      d.raise_fault(kEmcyGeneric);
      break;
    case State::fault:
      d.raise_fault(kEmcyGeneric), d.tick(t);
      break;
    case State::not_ready_to_switch_on:
      break;
  }
  d.take_emcy();
  EXPECT_EQ(d.state(), target);
  return d;
}

TEST(Cia402, EveryControlwordDecodesToExactlyTheStandardsCommand) {
  for (uint16_t cw = 0; cw < 0x80; ++cw) {
    for (uint16_t high : {uint16_t{0x0000}, uint16_t{0x7F00}}) {  // bits 8..15 don't matter
      const uint16_t word = static_cast<uint16_t>(cw | high);
      int n = 0;
      Command expected = Command::none;
      for (const auto& [c, p] : kCommands) {
        if (matches(word, p)) {
          ++n;
          expected = c;
        }
      }
      ASSERT_EQ(n, 1) << std::hex << word;
      EXPECT_EQ(decode_command(word, 0), expected) << std::hex << word;
    }
  }
}

TEST(Cia402, FaultResetIsTheRisingEdgeOfBit7) {
  EXPECT_EQ(decode_command(0x80, 0x00), Command::fault_reset);
  EXPECT_EQ(decode_command(0x8F, 0x0F), Command::fault_reset);
  EXPECT_EQ(decode_command(0x80, 0x80), Command::none);  // held high: nothing
  EXPECT_EQ(decode_command(0x86, 0x80), Command::none);
}

TEST(Cia402, StatuswordsFollowTheStandardsPatterns) {
  for (State s : kAllStates) {
    const uint16_t sw = statusword_for(s);
    for (const auto& [other, p] : kStatus) {
      EXPECT_EQ(matches(sw, p), other == s) << to_string(s) << " vs " << to_string(other);
    }
    EXPECT_EQ(state_from_statusword(sw), s);
  }
  EXPECT_FALSE(state_from_statusword(0x0001).has_value());
}

TEST(Cia402, EveryTableTransitionOnTheDrive) {
  ASSERT_FALSE(transition_table().empty());
  for (const Transition& t : transition_table()) {
    Drive d = drive_in(t.from);
    if (t.command == Command::fault_reset) d.on_rpdo(0x0000, 0, 1);  // bit 7 low before the edge
    d.on_rpdo(controlword_for(t.command), 0, 2'000'000);
    EXPECT_EQ(d.state(), t.to) << to_string(t.from) << " + " << to_string(t.command);
    EXPECT_EQ(d.last_transition(), t.number);
    EXPECT_TRUE(matches(d.statusword(), kStatus.at(t.to)));
  }
}

TEST(Cia402, TableCoversTheStandardsTransitions) {
  std::set<int> numbers;
  for (const Transition& t : transition_table()) numbers.insert(t.number);
  // 0, 1 (power on), 13, 14 (fault) are event-driven, tested below; the rest are commands.
  for (int n : {2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 15, 16}) EXPECT_TRUE(numbers.count(n)) << n;
}

TEST(Cia402, CommandsOutsideTheTableLeaveTheStateUnchanged) {
  for (State s : kAllStates) {
    for (Command c : kAllCommands) {
      if (find_transition(s, c)) continue;
      Drive d = drive_in(s);
      if (s == State::fault_reaction_active) continue;  // only a tick leaves it (14)
      d.on_rpdo(controlword_for(c), 0, 5'000'000);
      EXPECT_EQ(d.state(), s) << to_string(s) << " + " << to_string(c);
    }
  }
}

TEST(Cia402, PowerOnIsTransitions0And1) {
  Drive d;
  EXPECT_EQ(d.state(), State::not_ready_to_switch_on);
  d.on_rpdo(kCwShutdown, 0, 1);  // ignored while not ready
  EXPECT_EQ(d.state(), State::not_ready_to_switch_on);
  d.power_on();
  EXPECT_EQ(d.state(), State::switch_on_disabled);
}

TEST(Cia402, TorqueOnlyInOperationEnabledAndClamped) {
  for (State s : kAllStates) {
    Drive d = drive_in(s);
    if (s == State::operation_enabled) {
      EXPECT_EQ(d.torque_permille(), 500);
    } else {
      EXPECT_EQ(d.torque_permille(), 0) << to_string(s);
    }
  }
  Drive d(Drive::Config{.rpdo_timeout_ns = 0, .max_torque_permille = 1000});
  d.power_on();
  d.on_rpdo(kCwShutdown, 0, 1);
  d.on_rpdo(kCwEnableOperation, 30000, 2);  // transitions 3+4 at once
  EXPECT_EQ(d.state(), State::operation_enabled);
  EXPECT_EQ(d.torque_permille(), 1000);
  d.on_rpdo(kCwEnableOperation, -30000, 3);
  EXPECT_EQ(d.torque_permille(), -1000);
}

TEST(Cia402, FaultFromEveryStateThenResetToSwitchOnDisabled) {
  for (State s : kAllStates) {
    if (s == State::fault || s == State::fault_reaction_active) continue;
    Drive d = drive_in(s);
    d.raise_fault(kEmcySensor);
    EXPECT_EQ(d.state(), State::fault_reaction_active);  // 13
    EXPECT_EQ(d.torque_permille(), 0);
    EXPECT_EQ(d.take_emcy(), kEmcySensor);
    EXPECT_FALSE(d.take_emcy().has_value());  // reported once
    d.tick(10);
    EXPECT_EQ(d.state(), State::fault);  // 14
    EXPECT_EQ(d.last_transition(), 14);
    // Enable commands do nothing in fault.
    d.on_rpdo(kCwEnableOperation, 100, 20);
    EXPECT_EQ(d.state(), State::fault);
    d.on_rpdo(kCwFaultReset, 0, 30);
    EXPECT_EQ(d.state(), State::switch_on_disabled);  // 15
    EXPECT_EQ(d.take_emcy(), kEmcyErrorReset);
  }
}

TEST(Cia402, FaultResetNeedsAFreshEdge) {
  Drive d = drive_in(State::fault);
  d.on_rpdo(kCwFaultReset, 0, 1);
  EXPECT_EQ(d.state(), State::switch_on_disabled);
  d.raise_fault(kEmcyGeneric);
  d.tick(2);
  d.on_rpdo(kCwFaultReset, 0, 3);  // bit 7 still high from last time: no edge
  EXPECT_EQ(d.state(), State::fault);
  d.on_rpdo(0x0000, 0, 4);
  d.on_rpdo(kCwFaultReset, 0, 5);
  EXPECT_EQ(d.state(), State::switch_on_disabled);
}

TEST(Cia402, RpdoTimeoutFaultsTheDriveAndZeroesTorque) {
  const int64_t timeout = 10'000'000;
  Drive d(Drive::Config{.rpdo_timeout_ns = timeout, .max_torque_permille = 10000});
  d.power_on();
  d.on_rpdo(kCwShutdown, 0, 0);
  d.on_rpdo(kCwEnableOperation, 800, 1'000'000);
  ASSERT_EQ(d.torque_permille(), 800);
  d.tick(1'000'000 + timeout);  // exactly at the timeout: still fine
  EXPECT_EQ(d.state(), State::operation_enabled);
  d.on_rpdo(kCwEnableOperation, 800, 2'000'000);  // a fresh RPDO re-arms it
  d.tick(2'000'000 + timeout);
  EXPECT_EQ(d.state(), State::operation_enabled);
  d.tick(2'000'000 + timeout + 1);
  EXPECT_EQ(d.state(), State::fault_reaction_active);
  EXPECT_EQ(d.torque_permille(), 0);
  EXPECT_EQ(d.take_emcy(), kEmcyRpdoTimeout);
  EXPECT_EQ(d.rpdo_timeouts(), 1u);
  // The watchdog does not run outside operation enabled.
  Drive idle(Drive::Config{.rpdo_timeout_ns = timeout, .max_torque_permille = 10000});
  idle.power_on();
  idle.on_rpdo(kCwShutdown, 0, 0);
  idle.tick(100 * timeout);
  EXPECT_EQ(idle.state(), State::ready_to_switch_on);
}

// Master helper: feeding back the drive's statusword reaches the goal from any state.
State run_master(Drive& d, Goal goal, int steps) {
  uint16_t last = 0;
  for (int i = 0; i < steps; ++i) {
    last = next_controlword(d.statusword(), goal, last);
    d.on_rpdo(last, 0, i + 100);
    d.tick(i + 100);
  }
  return d.state();
}

TEST(Cia402, MasterHelperReachesEachGoalFromEveryHealthyState) {
  const std::pair<Goal, State> goals[] = {{Goal::operation_enabled, State::operation_enabled},
                                          {Goal::switched_on, State::switched_on},
                                          {Goal::ready, State::ready_to_switch_on},
                                          {Goal::disabled, State::switch_on_disabled},
                                          // Nothing to reset: on to ready (from quick stop
                                          // active too; found by fuzzing, it stayed there).
                                          {Goal::fault_reset, State::ready_to_switch_on}};
  for (State s : kAllStates) {
    if (s == State::fault || s == State::fault_reaction_active ||
        s == State::not_ready_to_switch_on) {
      continue;
    }
    for (const auto& [goal, want] : goals) {
      Drive d = drive_in(s);
      EXPECT_EQ(run_master(d, goal, 5), want) << "from " << to_string(s);
    }
  }
}

TEST(Cia402, MasterHelperNeverClearsFaultsUnlessAsked) {
  Drive d = drive_in(State::fault);
  EXPECT_EQ(run_master(d, Goal::operation_enabled, 10), State::fault);
  EXPECT_EQ(run_master(d, Goal::fault_reset, 2), State::ready_to_switch_on);
  EXPECT_EQ(run_master(d, Goal::operation_enabled, 3), State::operation_enabled);
}

TEST(Cia402, MasterQuickStopRemovesTorque) {
  Drive d = drive_in(State::operation_enabled);
  EXPECT_EQ(run_master(d, Goal::quick_stop, 3), State::quick_stop_active);
  EXPECT_EQ(d.torque_permille(), 0);
  EXPECT_EQ(run_master(d, Goal::operation_enabled, 1), State::operation_enabled);  // 16
  EXPECT_EQ(next_controlword(0x0001, Goal::operation_enabled, 0), kCwDisableVoltage);
}

}  // namespace
}  // namespace rigdrive::hal::cia402
