// Fault injection commands of the simulator: one text grammar for the command line
// (--fault T:COMMAND) and the run-time control socket (one COMMAND per line). Grammar and
// effects: docs/can-protocol.md ("Simulator fault injection").
//
//   heartbeat NODE off|on        NODE = drive|encoder|displacement|all
//   freeze NODE | unfreeze NODE  the sensor keeps sending its last values
//   noise NODE STD SECONDS       noise burst: Gaussian STD (rad, or m for displacement)
//   drop FRACTION                drop this fraction (0..1) of the nodes' outgoing frames
//   error-frame passive|busoff|restarted|active   put a controller error frame on the bus
//   disturbance NM | disturbance sine AMP_NM FREQ_HZ | disturbance off   torque on the rotor
//   drive-fault                  the drive faults (EMCY 0x1000, zero torque)
//   reboot NODE                  a power cycle: boot-up, EDS defaults
//   sdo NODE normal|silent|late MS        CANopen slaves: how the SDO server answers
//   sdo-abort NODE INDEX [CODE] | sdo-abort NODE off   abort every request for INDEX
//   identity NODE PRODUCT_CODE | identity NODE off     0x1018 sub 2 reads another device's code
//   status                       (socket only) one-line summary
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include "rigdrive/hal/transport/can_bus.hpp"
#include "rigdrive/plant/nodes/rig_nodes.hpp"

namespace rigdrive::plant::nodes {

struct FaultCommand {
  enum class Kind {
    heartbeat_off,
    heartbeat_on,
    freeze,
    unfreeze,
    noise,
    drop,
    error_frame,
    disturbance_constant,
    disturbance_sine,
    disturbance_off,
    drive_fault,
    reboot,      // a power cycle of the node(s): boot-up, EDS defaults
    sdo_normal,  // CANopen slaves: the SDO server answers normally again
    sdo_silent,  // ... never answers
    sdo_late,    // ... answers a = MS milliseconds late
    sdo_abort,   // ... aborts every request for object a with code b
    sdo_abort_off,
    identity,  // ... 0x1018 sub 2 (product code) reads a: another device
    identity_off,
    status,
  };
  Kind kind = Kind::status;
  int node = -1;   // NodeKind index, -1 = all
  double a = 0.0;  // STD / FRACTION / NM / AMP
  double b = 0.0;  // SECONDS / FREQ
  hal::BusState error_state = hal::BusState::error_passive;
};

// Parses one command; on failure returns a message naming the bad word and the valid forms.
std::optional<std::string> parse_fault_command(std::string_view text, FaultCommand& out);

struct TimedFault {
  double at_s = 0.0;  // simulated time
  FaultCommand command;
};
// Parses "T:COMMAND" (T in seconds of simulated time, >= 0).
std::optional<std::string> parse_timed_fault(std::string_view text, TimedFault& out);

// The disturbance torque profile on the rotor (alpha), in N*m.
struct Disturbance {
  double constant_nm = 0.0;
  double sine_amplitude_nm = 0.0;
  double sine_frequency_hz = 0.0;
  double torque_at(double t_s) const noexcept;
};

// The error frame (CAN_ERR_* class and data) that announces `state`.
hal::CanFrame error_frame_for(hal::BusState state) noexcept;

// Applies a command. Returns the reply line ("ok ..." or the status summary).
std::string apply_fault(const FaultCommand& c, RigNodes& nodes, Disturbance& disturbance,
                        hal::CanBus& bus, int64_t now_ns, double t_s);

}  // namespace rigdrive::plant::nodes
