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

namespace {

// ---- Events: what each state watches for, one row per state (a fault of the state's relevant
// set, a stop and a reset in FAULT are handled for every state before its row) ----

struct EventContext {
  const SafetyInputs& in;
  const SafetyMachine::Params& p;
  int64_t in_state_ns;
  bool armed;
  bool disable_sent;
};
struct Detected {
  Event event = Event::none;
  FaultMask fault = 0;  // the cause, with Event::fault
};
using EventRow = Detected (*)(const EventContext&) noexcept;

Detected init_events(const EventContext&) noexcept {
  return {Event::started};
}
Detected wait_nodes_events(const EventContext& c) noexcept {
  if (c.in.all_heartbeats) return {Event::nodes_up};
  if (c.p.wait_nodes_timeout_ns > 0 && c.in_state_ns > c.p.wait_nodes_timeout_ns)
    return {Event::fault, kFaultWaitNodesTimeout};
  return {};
}
Detected enabling_events(const EventContext& c) noexcept {
  const auto& d = c.in.drive;
  if (c.in.all_pdos && d && c.armed && *d == cia::State::operation_enabled)
    return {Event::ready_armed};
  if (c.in.all_pdos && d && !c.armed && *d == cia::State::switched_on)
    return {Event::ready_disarmed};
  if (c.in_state_ns > c.p.enable_timeout_ns)
    return {Event::fault, kFaultEnableTimeout | (drive_faulted(d) ? kFaultDriveStatus : 0u)};
  return {};
}
Detected disarmed_events(const EventContext& c) noexcept {
  return {c.armed ? Event::arm : Event::none};
}
Detected running_events(const EventContext& c) noexcept {
  return {c.armed ? Event::none : Event::disarm};
}
Detected stopping_events(const EventContext& c) noexcept {
  const auto& d = c.in.drive;
  const bool disabled =
      !d || *d == cia::State::switch_on_disabled || *d == cia::State::not_ready_to_switch_on;
  return {c.disable_sent && (disabled || c.in_state_ns > c.p.disable_timeout_ns) ? Event::stopped
                                                                                 : Event::none};
}
Detected no_events(const EventContext&) noexcept {
  return {};
}

// ---- Outputs: what each state sends, one row per state; the drive goal of ENABLING and
// STOPPING depends on more than the state (resolved in step) ----

struct OutputRow {
  bool send_rpdo;
  bool rpdo_needs_drive;  // only once the drive's status is known
  cia::Goal goal;
  bool apply_control;
};

struct StateRow {
  State state;
  EventRow events;
  OutputRow outputs;
};
constexpr std::array<StateRow, 8> kStates{{
    {State::init, init_events, {false, false, cia::Goal::disabled, false}},
    {State::wait_nodes, wait_nodes_events, {false, false, cia::Goal::disabled, false}},
    {State::enabling, enabling_events, {true, false, cia::Goal::switched_on, false}},
    {State::disarmed, disarmed_events, {true, false, cia::Goal::switched_on, false}},
    {State::running, running_events, {true, false, cia::Goal::operation_enabled, true}},
    {State::fault, no_events, {true, false, cia::Goal::quick_stop, false}},
    {State::stopping, stopping_events, {true, true, cia::Goal::disabled, false}},
    {State::stopped, no_events, {true, true, cia::Goal::disabled, false}},
}};
constexpr bool rows_in_state_order() {
  for (std::size_t i = 0; i < kStates.size(); ++i) {
    if (static_cast<std::size_t>(kStates[i].state) != i) return false;
  }
  return true;
}
static_assert(rows_in_state_order(), "kStates is indexed by State");

const StateRow& row(State s) noexcept {
  return kStates[static_cast<std::size_t>(s)];
}

}  // namespace

SafetyOutputs SafetyMachine::step(const SafetyInputs& in) noexcept {
  if (!entered_valid_) {
    entered_ns_ = in.now_ns;
    entered_valid_ = true;
  }
  SafetyOutputs out;
  if (in.cmd_arm) armed_ = true;
  if (in.cmd_disarm) armed_ = false;

  const FaultMask active = in.faults & relevant_faults(state_);
  const State before = state_;
  const bool was_running = state_ == State::running;
  Detected d;
  if (in.cmd_stop && state_ != State::stopping && state_ != State::stopped) {
    d.event = Event::stop;
  } else if (state_ == State::fault) {
    latched_ |= active;  // later causes are shown too; first_cause_ keeps the original
    if (in.cmd_reset) {
      const bool blocked = (in.faults & kFaultsBlockingReset) != 0;
      out.reset_reply = blocked ? CommandReply::rejected_cause_active : CommandReply::accepted;
      if (!blocked) d.event = Event::reset;
    }
  } else if (active != 0) {
    d = {Event::fault, active};
  } else {
    d = row(state_).events({in, p_, in.now_ns - entered_ns_, armed_, disable_sent_});
  }
  if (in.cmd_reset && before != State::fault) out.reset_reply = CommandReply::rejected_not_in_fault;

  if (d.event != Event::none) {
    if (const auto to = find_transition(state_, d.event)) {
      enter(*to, in.now_ns);
      if (*to == State::fault) {
        latched_ = d.fault;
        first_cause_ = d.fault;
      }
      if (*to == State::stopping) stop_ramp_ = was_running;
    }
  }

  out.state = state_;
  out.entered = state_ != before;
  out.latched = latched_;
  out.first_cause = first_cause_;
  const OutputRow& o = row(state_).outputs;
  out.send_rpdo = o.send_rpdo && (!o.rpdo_needs_drive || in.drive.has_value());
  out.drive_goal = o.goal;
  out.apply_control = o.apply_control;
  if (state_ == State::enabling) {
    out.nmt_start_all = out.entered;
    out.drive_goal = drive_faulted(in.drive) ? cia::Goal::fault_reset
                     : armed_                ? cia::Goal::operation_enabled
                                             : cia::Goal::switched_on;
  } else if (state_ == State::stopping) {
    if (stop_ramp_ && !in.torque_ramp_done) {
      out.drive_goal = cia::Goal::operation_enabled;
      out.ramp_torque = true;
    } else {
      if (!disable_sent_) entered_ns_ = in.now_ns;  // disable timeout counts from here
      disable_sent_ = true;
    }
  }
  return out;
}

}  // namespace rigdrive::daemon
