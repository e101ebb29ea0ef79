#include "rigdrive/hal/canopen/cia402.hpp"

#include <algorithm>
#include <array>

namespace rigdrive::hal::cia402 {

std::string_view to_string(State s) noexcept {
  switch (s) {
    case State::not_ready_to_switch_on:
      return "not-ready-to-switch-on";
    case State::switch_on_disabled:
      return "switch-on-disabled";
    case State::ready_to_switch_on:
      return "ready-to-switch-on";
    case State::switched_on:
      return "switched-on";
    case State::operation_enabled:
      return "operation-enabled";
    case State::quick_stop_active:
      return "quick-stop-active";
    case State::fault_reaction_active:
      return "fault-reaction-active";
    case State::fault:
      return "fault";
  }
  return "unknown";
}

std::string_view to_string(Command c) noexcept {
  switch (c) {
    case Command::none:
      return "none";
    case Command::shutdown:
      return "shutdown";
    case Command::switch_on:
      return "switch-on";
    case Command::switch_on_enable:
      return "switch-on+enable-operation";
    case Command::disable_voltage:
      return "disable-voltage";
    case Command::quick_stop:
      return "quick-stop";
    case Command::fault_reset:
      return "fault-reset";
  }
  return "unknown";
}

Command decode_command(uint16_t controlword, uint16_t previous_controlword) noexcept {
  // Bit 7 set: only its rising edge means anything (fault reset); the other commands need it 0.
  if (controlword & 0x80u) {
    return (previous_controlword & 0x80u) ? Command::none : Command::fault_reset;
  }
  if (!(controlword & 0x02u)) return Command::disable_voltage;  // xxxx xx0x
  if (!(controlword & 0x04u)) return Command::quick_stop;       // xxxx x01x
  if (!(controlword & 0x01u)) return Command::shutdown;         // xxxx x110
  if (!(controlword & 0x08u)) return Command::switch_on;        // xxxx 0111
  return Command::switch_on_enable;                             // xxxx 1111
}

uint16_t statusword_for(State s) noexcept {
  const uint16_t v = kSwVoltageEnabled;
  uint16_t bits = 0;
  switch (s) {
    case State::not_ready_to_switch_on:
      bits = 0x0000;
      break;
    case State::switch_on_disabled:
      bits = 0x0040;
      break;
    case State::ready_to_switch_on:
      bits = 0x0021 | v;
      break;
    case State::switched_on:
      bits = 0x0023 | v;
      break;
    case State::operation_enabled:
      bits = 0x0027 | v;
      break;
    case State::quick_stop_active:
      bits = 0x0007 | v;
      break;
    case State::fault_reaction_active:
      bits = 0x000F;
      break;
    case State::fault:
      bits = 0x0008;
      break;
  }
  return static_cast<uint16_t>(bits | kSwRemote);
}

std::optional<State> state_from_statusword(uint16_t sw) noexcept {
  switch (sw & 0x4Fu) {
    case 0x00:
      return State::not_ready_to_switch_on;
    case 0x40:
      return State::switch_on_disabled;
    case 0x0F:
      return State::fault_reaction_active;
    case 0x08:
      return State::fault;
    default:
      break;
  }
  switch (sw & 0x6Fu) {
    case 0x21:
      return State::ready_to_switch_on;
    case 0x23:
      return State::switched_on;
    case 0x27:
      return State::operation_enabled;
    case 0x07:
      return State::quick_stop_active;
    default:
      return std::nullopt;
  }
}

namespace {
using S = State;
using C = Command;
// CiA 402 power state machine, command-driven transitions. 34 = "3 then 4" in one command.
constexpr std::array<Transition, 16> kTable{{
    {S::switch_on_disabled, C::shutdown, S::ready_to_switch_on, 2},
    {S::ready_to_switch_on, C::switch_on, S::switched_on, 3},
    {S::ready_to_switch_on, C::switch_on_enable, S::operation_enabled, 34},
    {S::switched_on, C::switch_on_enable, S::operation_enabled, 4},
    {S::operation_enabled, C::switch_on, S::switched_on, 5},
    {S::switched_on, C::shutdown, S::ready_to_switch_on, 6},
    {S::ready_to_switch_on, C::disable_voltage, S::switch_on_disabled, 7},
    {S::ready_to_switch_on, C::quick_stop, S::switch_on_disabled, 7},
    {S::operation_enabled, C::shutdown, S::ready_to_switch_on, 8},
    {S::operation_enabled, C::disable_voltage, S::switch_on_disabled, 9},
    {S::switched_on, C::disable_voltage, S::switch_on_disabled, 10},
    {S::switched_on, C::quick_stop, S::switch_on_disabled, 10},
    {S::operation_enabled, C::quick_stop, S::quick_stop_active, 11},
    {S::quick_stop_active, C::disable_voltage, S::switch_on_disabled, 12},
    {S::fault, C::fault_reset, S::switch_on_disabled, 15},
    {S::quick_stop_active, C::switch_on_enable, S::operation_enabled, 16},
}};
}  // namespace

std::span<const Transition> transition_table() noexcept {
  return kTable;
}

std::optional<Transition> find_transition(State from, Command command) noexcept {
  for (const auto& t : kTable) {
    if (t.from == from && t.command == command) return t;
  }
  return std::nullopt;
}

void Drive::power_on() noexcept {
  if (state_ == State::not_ready_to_switch_on) {
    state_ = State::switch_on_disabled;  // transitions 0 and 1: self-test done
    last_transition_ = 1;
  }
}

void Drive::on_rpdo(uint16_t controlword, int16_t target_torque_permille, int64_t now_ns) noexcept {
  last_rpdo_ns_ = now_ns;
  rpdo_seen_ = true;
  const int16_t lim = cfg_.max_torque_permille;
  target_permille_ = std::clamp<int16_t>(target_torque_permille, static_cast<int16_t>(-lim), lim);
  const Command c = decode_command(controlword, last_cw_);
  last_cw_ = controlword;
  apply(c);
}

void Drive::apply(Command c) noexcept {
  if (c == Command::none) return;
  if (auto t = find_transition(state_, c)) {
    state_ = t->to;
    last_transition_ = t->number;
    if (t->number == 15) pending_emcy_ = kEmcyErrorReset;
  }
}

void Drive::raise_fault(uint16_t error_code) noexcept {
  if (state_ == State::fault || state_ == State::fault_reaction_active) return;
  state_ = State::fault_reaction_active;  // transition 13, from any state
  last_transition_ = 13;
  fault_code_ = error_code;
  pending_emcy_ = error_code;
}

void Drive::tick(int64_t now_ns) noexcept {
  if (state_ == State::fault_reaction_active) {
    state_ = State::fault;  // transition 14: torque already removed, reaction done
    last_transition_ = 14;
    return;
  }
  if (cfg_.rpdo_timeout_ns > 0 && rpdo_seen_ && state_ == State::operation_enabled &&
      now_ns - last_rpdo_ns_ > cfg_.rpdo_timeout_ns) {
    ++rpdo_timeouts_;
    raise_fault(kEmcyRpdoTimeout);
  }
}

uint16_t Drive::statusword() const noexcept {
  return statusword_for(state_);
}

int16_t Drive::torque_permille() const noexcept {
  return state_ == State::operation_enabled ? target_permille_ : int16_t{0};
}

std::optional<uint16_t> Drive::take_emcy() noexcept {
  auto e = pending_emcy_;
  pending_emcy_.reset();
  return e;
}

uint16_t next_controlword(uint16_t statusword, Goal goal, uint16_t last_controlword) noexcept {
  const auto st = state_from_statusword(statusword);
  if (!st) return kCwDisableVoltage;  // unintelligible statusword: the safe command
  const State s = *st;
  const bool faulted = s == State::fault || s == State::fault_reaction_active;
  if (goal == Goal::fault_reset) {
    if (s == State::fault) {
      // A reset needs a fresh 0 -> 1 edge on bit 7.
      return (last_controlword & kCwFaultReset) ? kCwDisableVoltage : kCwFaultReset;
    }
    // Not (or no longer) in fault: on to ready to switch on, as Goal::ready (quick stop active
    // has no shutdown transition: disable voltage first; found by fuzzing).
    return faulted || s == State::quick_stop_active ? kCwDisableVoltage : kCwShutdown;
  }
  // Never clear a fault implicitly (bit 7 stays low); wait while the drive initialises.
  if (faulted || s == State::not_ready_to_switch_on) return kCwDisableVoltage;
  switch (goal) {
    case Goal::operation_enabled:
      switch (s) {
        case State::switch_on_disabled:
          return kCwShutdown;
        case State::ready_to_switch_on:
          return kCwSwitchOn;
        default:
          return kCwEnableOperation;  // switched on, enabled, quick stop (16)
      }
    case Goal::switched_on:
      switch (s) {
        case State::switch_on_disabled:
          return kCwShutdown;
        case State::quick_stop_active:
          return kCwDisableVoltage;
        default:
          return kCwSwitchOn;  // ready (3), switched on (hold), enabled (5)
      }
    case Goal::ready:
      return s == State::quick_stop_active ? kCwDisableVoltage : kCwShutdown;
    case Goal::disabled:
      return kCwDisableVoltage;
    case Goal::quick_stop:
      return kCwQuickStop;
    case Goal::fault_reset:
      break;
  }
  return kCwDisableVoltage;
}

}  // namespace rigdrive::hal::cia402
