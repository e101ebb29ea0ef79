// The daemon's safety state machine: pure (no I/O, no clock of its own), one step per cycle.
//
//   INIT → WAIT_NODES ─(heartbeats of all nodes)→ ENABLING ─(drive switched on, PDOs flowing)→
//   DISARMED ⇄(arm / disarm) ENABLING → RUNNING;  RUNNING ─(disarm)→ DISARMED;
//   any active state ─(fault)→ FAULT ─(reset, cause gone)→ WAIT_NODES;  any ─(stop)→ STOPPING
//   ─(torque ramped to 0, drive disabled)→ STOPPED.
//
// Transitions are rows of a table (transition_table()); step() derives at most one event per
// cycle by priority (stop > fault > reset > arm/disarm > progress) and looks it up.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "rigdrive/hal/canopen/cia402.hpp"

namespace rigdrive::daemon {

enum class State : uint8_t {
  init,
  wait_nodes,
  enabling,
  disarmed,
  running,
  fault,
  stopping,
  stopped
};
std::string_view state_name(State s) noexcept;

// Fault causes, as bits (several may be active at once).
enum FaultBit : uint32_t {
  kFaultPdoMissing = 1u << 0,         // a sensor PDO missing for faults.pdo_missing_cycles
  kFaultHeartbeat = 1u << 1,          // a node's heartbeat older than faults.heartbeat_timeout_ms
  kFaultDriveStatus = 1u << 2,        // drive statusword reports fault / fault reaction
  kFaultEmcy = 1u << 3,               // an EMCY with a non-zero error code from any node
  kFaultBusOff = 1u << 4,             // CAN controller bus-off
  kFaultNonFinite = 1u << 5,          // NaN/Inf in the estimate or the controller
  kFaultThetaBound = 1u << 6,         // Θ_f or Θ_g left the configured bound
  kFaultOverruns = 1u << 7,           // too many missed periods in the overrun window
  kFaultEnableTimeout = 1u << 8,      // CiA 402 enable sequence did not finish in time
  kFaultSensorRange = 1u << 9,        // displacement beyond limits.rho_max_m
  kFaultNodeState = 1u << 10,         // a node left operational (boot-up / stopped) while in use
  kFaultWaitNodesTimeout = 1u << 11,  // nodes did not appear within faults.wait_nodes_timeout_ms
  kFaultSensorStuck = 1u << 12,       // a sensor's reading frozen while the rig turns
};
using FaultMask = uint32_t;
inline constexpr int kFaultBitCount = 13;
// Name of one bit ("pdo_missing", "heartbeat_timeout", ...).
std::string_view fault_bit_name(FaultBit bit) noexcept;
// "pdo_missing,heartbeat_timeout" (empty for 0). Not RT-safe (allocates): status thread only.
std::string fault_names(FaultMask mask);

// Causes that a reset cannot clear by re-running the start-up sequence: while one of them is
// still active, reset is refused (the rest are re-checked by WAIT_NODES/ENABLING).
inline constexpr FaultMask kFaultsBlockingReset = kFaultBusOff | kFaultHeartbeat | kFaultOverruns;

enum class Event : uint8_t {
  none,
  started,
  nodes_up,
  ready_disarmed,
  ready_armed,
  arm,
  disarm,
  fault,
  reset,
  stop,
  stopped,
};
std::string_view event_name(Event e) noexcept;

struct Transition {
  State from;
  Event event;
  State to;
};
std::span<const Transition> transition_table() noexcept;
std::optional<State> find_transition(State from, Event e) noexcept;

struct SafetyInputs {
  int64_t now_ns = 0;
  bool all_heartbeats = false;              // every node's heartbeat seen within the timeout
  bool all_pdos = false;                    // every sensor PDO arrived this cycle
  std::optional<hal::cia402::State> drive;  // from the last statusword (nullopt: none yet)
  FaultMask faults = 0;           // conditions true now (relevant ones are picked per state)
  bool torque_ramp_done = false;  // STOPPING: the commanded torque reached 0
  // Operator commands (edge: true for one cycle).
  bool cmd_arm = false;
  bool cmd_disarm = false;
  bool cmd_reset = false;
  bool cmd_stop = false;
};

// The answer to an operator command: the state machine's to a reset, and the RT loop's
// acknowledgement of every command (RtLoop::ack_result, the command event).
enum class CommandReply : uint8_t { none, accepted, rejected_cause_active, rejected_not_in_fault };
[[nodiscard]] const char* reply_text(CommandReply r) noexcept;

struct SafetyOutputs {
  State state = State::init;
  bool entered = false;        // state changed this cycle
  bool nmt_start_all = false;  // send NMT start (all nodes) this cycle
  bool send_rpdo = false;      // drive RPDO (controlword + torque) this cycle
  hal::cia402::Goal drive_goal = hal::cia402::Goal::disabled;
  bool apply_control = false;  // RUNNING: the controller's torque goes out
  bool ramp_torque = false;    // STOPPING: ramp the last torque to 0
  FaultMask latched = 0;       // causes of the current FAULT (0 outside FAULT)
  FaultMask first_cause = 0;   // the bit(s) that caused the FAULT
  CommandReply reset_reply = CommandReply::none;
};

class SafetyMachine {
 public:
  struct Params {
    bool start_armed = false;
    int64_t enable_timeout_ns = 2'000'000'000;
    int64_t wait_nodes_timeout_ns = 0;         // 0 = forever
    int64_t disable_timeout_ns = 200'000'000;  // STOPPING: wait this long for switch-on disabled
  };
  explicit SafetyMachine(Params p) : p_(p), armed_(p.start_armed) {}

  SafetyOutputs step(const SafetyInputs& in) noexcept;

  [[nodiscard]] State state() const noexcept { return state_; }
  [[nodiscard]] bool armed() const noexcept { return armed_; }
  [[nodiscard]] FaultMask latched() const noexcept { return latched_; }
  [[nodiscard]] FaultMask first_cause() const noexcept { return first_cause_; }
  // Faults that are watched in a state (e.g. PDO timeouts only once the nodes run).
  static FaultMask relevant_faults(State s) noexcept;

 private:
  void enter(State s, int64_t now_ns) noexcept;
  Params p_;
  State state_ = State::init;
  bool armed_;
  int64_t entered_ns_ = 0;
  bool entered_valid_ = false;
  FaultMask latched_ = 0;
  FaultMask first_cause_ = 0;
  bool disable_sent_ = false;
  bool stop_ramp_ = false;  // STOPPING entered from RUNNING: ramp the torque first
};

}  // namespace rigdrive::daemon
