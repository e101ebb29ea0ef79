// CiA 402 drive profile: the power state machine as a table (drive side) and a master-side
// helper that picks the next controlword for a goal (enable, disable, quick stop, fault reset).
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string_view>

namespace rigdrive::hal::cia402 {

enum class State : uint8_t {
  not_ready_to_switch_on,
  switch_on_disabled,
  ready_to_switch_on,
  switched_on,
  operation_enabled,
  quick_stop_active,
  fault_reaction_active,
  fault,
};
std::string_view to_string(State s) noexcept;

// Device control commands decoded from the controlword (CiA 402 table "device control commands").
enum class Command : uint8_t {
  none,              // no valid command (e.g. bit 7 held high after a fault reset)
  shutdown,          // xxxx x110
  switch_on,         // xxxx 0111 (also "disable operation" from operation enabled)
  switch_on_enable,  // xxxx 1111 (enable operation; from ready to switch on: 3 then 4)
  disable_voltage,   // xxxx xx0x
  quick_stop,        // xxxx x01x
  fault_reset,       // bit 7 rising edge
};
std::string_view to_string(Command c) noexcept;

// Controlword values the master sends (bit 7 = 0 except fault reset).
inline constexpr uint16_t kCwShutdown = 0x0006;
inline constexpr uint16_t kCwSwitchOn = 0x0007;
inline constexpr uint16_t kCwEnableOperation = 0x000F;
inline constexpr uint16_t kCwDisableVoltage = 0x0000;
inline constexpr uint16_t kCwQuickStop = 0x0002;
inline constexpr uint16_t kCwFaultReset = 0x0080;

// Statusword bits.
inline constexpr uint16_t kSwReadyToSwitchOn = 1u << 0;
inline constexpr uint16_t kSwSwitchedOn = 1u << 1;
inline constexpr uint16_t kSwOperationEnabled = 1u << 2;
inline constexpr uint16_t kSwFault = 1u << 3;
inline constexpr uint16_t kSwVoltageEnabled = 1u << 4;
inline constexpr uint16_t kSwQuickStop = 1u << 5;  // 0 = quick stop active
inline constexpr uint16_t kSwSwitchOnDisabled = 1u << 6;
inline constexpr uint16_t kSwWarning = 1u << 7;
inline constexpr uint16_t kSwRemote = 1u << 9;
inline constexpr uint16_t kSwTargetReached = 1u << 10;

// Pure decoders/encoders.
Command decode_command(uint16_t controlword, uint16_t previous_controlword) noexcept;
// Statusword bits 0..6 for a state (plus voltage enabled / remote as a real drive reports).
uint16_t statusword_for(State s) noexcept;
// State from a statusword (CiA 402 masks 0x4F / 0x6F); nullopt if the pattern is invalid.
std::optional<State> state_from_statusword(uint16_t statusword) noexcept;

// One row of the transition table. `number` is the CiA 402 transition number.
struct Transition {
  State from;
  Command command;
  State to;
  uint8_t number;
};
// The full command-driven table (transitions 2..12, 15, 16 and 3+4).
std::span<const Transition> transition_table() noexcept;
// Table lookup: the state after `command` in `from`; nullopt = command ignored in that state.
std::optional<Transition> find_transition(State from, Command command) noexcept;

// Drive-side state machine with the cyclic synchronous torque (CST) output and the RPDO
// watchdog: when operation is enabled and no RPDO arrived within rpdo_timeout_ns, the drive
// faults (fault reaction → fault, EMCY 0x8250) and its torque drops to zero.
class Drive {
 public:
  struct Config {
    int64_t rpdo_timeout_ns = 50'000'000;  // 0 disables the watchdog
    int16_t max_torque_permille = 10000;   // |target| clamp (0x6072 max torque)
  };
  explicit Drive(Config cfg) : cfg_(cfg) {}
  Drive() : Drive(Config{}) {}

  // Power-on initialisation done (transition 0 + 1): not ready → switch on disabled.
  void power_on() noexcept;
  // An RPDO with controlword and target torque arrived at now_ns.
  void on_rpdo(uint16_t controlword, int16_t target_torque_permille, int64_t now_ns) noexcept;
  // Internal fault (e.g. injected). error_code is the EMCY code to report.
  void raise_fault(uint16_t error_code) noexcept;
  // Periodic: finishes the fault reaction (transition 14) and runs the RPDO watchdog.
  void tick(int64_t now_ns) noexcept;

  State state() const noexcept { return state_; }
  uint16_t statusword() const noexcept;
  // Torque the drive actually applies (0 unless operation enabled).
  int16_t torque_permille() const noexcept;
  // EMCY waiting to be sent (error code; 0x0000 = "error reset" after a fault reset).
  std::optional<uint16_t> take_emcy() noexcept;
  uint16_t last_fault_code() const noexcept { return fault_code_; }
  uint8_t last_transition() const noexcept { return last_transition_; }
  uint64_t rpdo_timeouts() const noexcept { return rpdo_timeouts_; }

 private:
  void apply(Command c) noexcept;
  Config cfg_;
  State state_ = State::not_ready_to_switch_on;
  uint16_t last_cw_ = 0;
  int16_t target_permille_ = 0;
  int64_t last_rpdo_ns_ = 0;
  bool rpdo_seen_ = false;
  uint16_t fault_code_ = 0;
  std::optional<uint16_t> pending_emcy_;
  uint8_t last_transition_ = 0;
  uint64_t rpdo_timeouts_ = 0;
};

// Master side: what to ask of the drive.
enum class Goal : uint8_t {
  operation_enabled,  // run: shutdown → switch on → enable (does NOT clear faults)
  switched_on,        // hold power, no torque
  ready,              // ready to switch on (shutdown)
  disabled,           // disable voltage → switch on disabled
  quick_stop,         // quick stop (torque to zero) from operation enabled
  fault_reset,        // clear a fault: sends a 0 → 1 edge on bit 7, then shutdown
};
// The controlword to send next given the drive's statusword, the goal and the controlword sent
// last time (needed for the fault-reset edge).
uint16_t next_controlword(uint16_t statusword, Goal goal, uint16_t last_controlword) noexcept;

// EMCY error codes the rig nodes use.
inline constexpr uint16_t kEmcyErrorReset = 0x0000;
inline constexpr uint16_t kEmcyGeneric = 0x1000;
inline constexpr uint16_t kEmcyHeartbeat = 0x8130;    // life guard / heartbeat consumer
inline constexpr uint16_t kEmcyRpdoTimeout = 0x8250;  // RPDO timeout
inline constexpr uint16_t kEmcyPdoLength = 0x8210;    // PDO not processed: length error
inline constexpr uint16_t kEmcySensor = 0x5030;       // sensor fault (frozen / invalid reading)

}  // namespace rigdrive::hal::cia402
