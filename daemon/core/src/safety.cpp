#include "rigdrive/daemon/safety.hpp"

#include <array>

namespace rigdrive::daemon {

const char* reply_text(CommandReply r) noexcept {
  switch (r) {
    case CommandReply::none:
      return "none";
    case CommandReply::accepted:
      return "accepted";
    case CommandReply::rejected_cause_active:
      return "reset refused (cause active)";
    case CommandReply::rejected_not_in_fault:
      return "reset refused (not in FAULT)";
  }
  return "?";
}

namespace cia = hal::cia402;

std::string_view state_name(State s) noexcept {
  switch (s) {
    case State::init:
      return "INIT";
    case State::wait_nodes:
      return "WAIT_NODES";
    case State::enabling:
      return "ENABLING";
    case State::disarmed:
      return "DISARMED";
    case State::running:
      return "RUNNING";
    case State::fault:
      return "FAULT";
    case State::stopping:
      return "STOPPING";
    case State::stopped:
      return "STOPPED";
  }
  return "?";
}

std::string_view fault_bit_name(FaultBit bit) noexcept {
  switch (bit) {
    case kFaultPdoMissing:
      return "pdo_missing";
    case kFaultHeartbeat:
      return "heartbeat_timeout";
    case kFaultDriveStatus:
      return "drive_fault";
    case kFaultEmcy:
      return "emcy";
    case kFaultBusOff:
      return "bus_off";
    case kFaultNonFinite:
      return "non_finite";
    case kFaultThetaBound:
      return "theta_out_of_bound";
    case kFaultOverruns:
      return "overruns";
    case kFaultEnableTimeout:
      return "enable_timeout";
    case kFaultSensorRange:
      return "sensor_out_of_range";
    case kFaultNodeState:
      return "node_not_operational";
    case kFaultWaitNodesTimeout:
      return "wait_nodes_timeout";
    case kFaultSensorStuck:
      return "sensor_stuck";
  }
  return "unknown";
}

std::string fault_names(FaultMask mask) {
  std::string out;
  for (int i = 0; i < kFaultBitCount; ++i) {
    const auto bit = static_cast<FaultBit>(1u << i);
    if (mask & bit) {
      if (!out.empty()) out += ',';
      out += fault_bit_name(bit);
    }
  }
  return out;
}

std::string_view event_name(Event e) noexcept {
  switch (e) {
    case Event::none:
      return "none";
    case Event::started:
      return "started";
    case Event::nodes_up:
      return "nodes_up";
    case Event::ready_disarmed:
      return "ready_disarmed";
    case Event::ready_armed:
      return "ready_armed";
    case Event::arm:
      return "arm";
    case Event::disarm:
      return "disarm";
    case Event::fault:
      return "fault";
    case Event::reset:
      return "reset";
    case Event::stop:
      return "stop";
    case Event::stopped:
      return "stopped";
  }
  return "?";
}

namespace {
using S = State;
using E = Event;
constexpr std::array kTable{
    Transition{S::init, E::started, S::wait_nodes},
    Transition{S::wait_nodes, E::nodes_up, S::enabling},
    Transition{S::enabling, E::ready_disarmed, S::disarmed},
    Transition{S::enabling, E::ready_armed, S::running},
    Transition{S::disarmed, E::arm, S::enabling},
    Transition{S::running, E::disarm, S::disarmed},
    Transition{S::wait_nodes, E::fault, S::fault},
    Transition{S::enabling, E::fault, S::fault},
    Transition{S::disarmed, E::fault, S::fault},
    Transition{S::running, E::fault, S::fault},
    Transition{S::fault, E::reset, S::wait_nodes},
    Transition{S::init, E::stop, S::stopping},
    Transition{S::wait_nodes, E::stop, S::stopping},
    Transition{S::enabling, E::stop, S::stopping},
    Transition{S::disarmed, E::stop, S::stopping},
    Transition{S::running, E::stop, S::stopping},
    Transition{S::fault, E::stop, S::stopping},
    Transition{S::stopping, E::stopped, S::stopped},
};

bool drive_faulted(const std::optional<cia::State>& d) {
  return d && (*d == cia::State::fault || *d == cia::State::fault_reaction_active);
}
}  // namespace

std::span<const Transition> transition_table() noexcept {
  return kTable;
}

std::optional<State> find_transition(State from, Event e) noexcept {
  for (const auto& t : kTable) {
    if (t.from == from && t.event == e) return t.to;
  }
  return std::nullopt;
}

FaultMask SafetyMachine::relevant_faults(State s) noexcept {
  constexpr FaultMask always = kFaultBusOff | kFaultOverruns;
  constexpr FaultMask nodes_started = always | kFaultHeartbeat;
  constexpr FaultMask operating = nodes_started | kFaultPdoMissing | kFaultDriveStatus |
                                  kFaultEmcy | kFaultNonFinite | kFaultSensorRange |
                                  kFaultNodeState | kFaultSensorStuck;
  switch (s) {
    case State::wait_nodes:
      return always;
    case State::enabling:
      return nodes_started;
    case State::disarmed:
      return operating;
    case State::running:
      return operating | kFaultThetaBound;
    case State::fault:
      return operating | kFaultThetaBound;
    case State::init:
    case State::stopping:
    case State::stopped:
      return 0;
  }
  return 0;
}

void SafetyMachine::enter(State s, int64_t now_ns) noexcept {
  state_ = s;
  entered_ns_ = now_ns;
  disable_sent_ = false;
  if (s != State::fault) {
    latched_ = 0;
    first_cause_ = 0;
  }
}

SafetyOutputs SafetyMachine::step(const SafetyInputs& in) noexcept {
  if (!entered_valid_) {
    entered_ns_ = in.now_ns;
    entered_valid_ = true;
  }
  SafetyOutputs out;
  if (in.cmd_arm) armed_ = true;
  if (in.cmd_disarm) armed_ = false;

  const FaultMask active = in.faults & relevant_faults(state_);
  const int64_t in_state_ns = in.now_ns - entered_ns_;
  const State before = state_;
  const bool was_running = state_ == State::running;
  FaultMask new_fault = 0;
  Event ev = Event::none;

  if (in.cmd_stop && state_ != State::stopping && state_ != State::stopped) {
    ev = Event::stop;
  } else if (state_ == State::fault) {
    latched_ |= active;  // later causes are shown too; first_cause_ keeps the original
    if (in.cmd_reset) {
      if (in.faults & kFaultsBlockingReset) {
        out.reset_reply = CommandReply::rejected_cause_active;
      } else {
        out.reset_reply = CommandReply::accepted;
        ev = Event::reset;
      }
    }
  } else if (active != 0) {
    ev = Event::fault;
    new_fault = active;
  } else {
    switch (state_) {
      case State::init:
        ev = Event::started;
        break;
      case State::wait_nodes:
        if (in.all_heartbeats) {
          ev = Event::nodes_up;
        } else if (p_.wait_nodes_timeout_ns > 0 && in_state_ns > p_.wait_nodes_timeout_ns) {
          ev = Event::fault;
          new_fault = kFaultWaitNodesTimeout;
        }
        break;
      case State::enabling:
        if (in.all_pdos && in.drive && armed_ && *in.drive == cia::State::operation_enabled) {
          ev = Event::ready_armed;
        } else if (in.all_pdos && in.drive && !armed_ && *in.drive == cia::State::switched_on) {
          ev = Event::ready_disarmed;
        } else if (in_state_ns > p_.enable_timeout_ns) {
          ev = Event::fault;
          new_fault = kFaultEnableTimeout | (drive_faulted(in.drive) ? kFaultDriveStatus : 0u);
        }
        break;
      case State::disarmed:
        if (armed_) ev = Event::arm;
        break;
      case State::running:
        if (!armed_) ev = Event::disarm;
        break;
      case State::stopping: {
        const bool disabled = !in.drive || *in.drive == cia::State::switch_on_disabled ||
                              *in.drive == cia::State::not_ready_to_switch_on;
        if (disable_sent_ && (disabled || in_state_ns > p_.disable_timeout_ns)) ev = Event::stopped;
        break;
      }
      case State::fault:
      case State::stopped:
        break;
    }
  }
  if (in.cmd_reset && before != State::fault) out.reset_reply = CommandReply::rejected_not_in_fault;

  if (ev != Event::none) {
    if (const auto to = find_transition(state_, ev)) {
      enter(*to, in.now_ns);
      if (*to == State::fault) {
        latched_ = new_fault;
        first_cause_ = new_fault;
      }
      if (*to == State::stopping) stop_ramp_ = was_running;
    }
  }

  out.state = state_;
  out.entered = state_ != before;
  out.latched = latched_;
  out.first_cause = first_cause_;
  switch (state_) {
    case State::init:
    case State::wait_nodes:
      out.send_rpdo = false;
      out.drive_goal = cia::Goal::disabled;
      break;
    case State::enabling:
      out.nmt_start_all = out.entered;
      out.send_rpdo = true;
      out.drive_goal = drive_faulted(in.drive) ? cia::Goal::fault_reset
                       : armed_                ? cia::Goal::operation_enabled
                                               : cia::Goal::switched_on;
      break;
    case State::disarmed:
      out.send_rpdo = true;
      out.drive_goal = cia::Goal::switched_on;
      break;
    case State::running:
      out.send_rpdo = true;
      out.drive_goal = cia::Goal::operation_enabled;
      out.apply_control = true;
      break;
    case State::fault:
      out.send_rpdo = true;
      out.drive_goal = cia::Goal::quick_stop;
      break;
    case State::stopping:
      out.send_rpdo = in.drive.has_value();
      if (stop_ramp_ && !in.torque_ramp_done) {
        out.drive_goal = cia::Goal::operation_enabled;
        out.ramp_torque = true;
      } else {
        out.drive_goal = cia::Goal::disabled;
        if (!disable_sent_) entered_ns_ = in.now_ns;  // disable timeout counts from here
        disable_sent_ = true;
      }
      break;
    case State::stopped:
      out.send_rpdo = in.drive.has_value();
      out.drive_goal = cia::Goal::disabled;
      break;
  }
  return out;
}

}  // namespace rigdrive::daemon
