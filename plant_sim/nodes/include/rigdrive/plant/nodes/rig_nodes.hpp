// Emulation of the rig's three CAN nodes over any hal::CanBus: the CiA 402 drive (cyclic
// synchronous torque), the stator encoder and the radial displacement probes. The nodes know
// nothing of the model: the caller hands them the true plant quantities at each SYNC
// (PlantSample) and reads back the torque the drive applies. Sensor quantisation, noise,
// measurement delay and fault injection (heartbeat stop, frozen sensor, noise burst, frame
// drop, drive fault) live here; docs/can-protocol.md describes them.
//
// With RigNodesConfig::eds set, the nodes are CANopen slaves (CiA 301/402): each has an object
// dictionary built from its EDS, an SDO server with the standard abort codes, heartbeat from
// 0x1017, and PDOs that follow the mapping and transmission type in its dictionary (synchronous
// types 1..240 are sent; asynchronous 0xFE/0xFF ones are not, as no event drives them). The EDS
// defaults are vendor-like, so a master must remap before the loop's frames appear; NMT reset
// communication restores them. The drive applies torque only in mode 0x6060 = 10 (CST), scaled by
// its rated torque 0x6076. Without eds, the fixed layout of protocol.hpp is sent as before.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <random>
#include <string_view>

#include "rigdrive/hal/canopen/cia402.hpp"
#include "rigdrive/hal/canopen/eds.hpp"
#include "rigdrive/hal/canopen/nmt.hpp"
#include "rigdrive/hal/canopen/sdo.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"
#include "rigdrive/hal/codec/signal_map.hpp"
#include "rigdrive/hal/slave/object_dictionary.hpp"
#include "rigdrive/hal/transport/can_bus.hpp"

namespace rigdrive::plant::nodes {

// True quantities the sensors look at, at one instant.
struct PlantSample {
  double theta_rad = 0.0;  // stator angle
  double theta_dot_rad_s = 0.0;
  double alpha_rad = 0.0;  // rotor angle (the drive's shaft)
  double alpha_dot_rad_s = 0.0;
  double x_m = 0.0;  // rotor centre, rho cos(theta + phi)
  double y_m = 0.0;  // rotor centre, rho sin(theta + phi)
};
// From the model's state: rho, theta, phi, alpha and their rates.
PlantSample sample_from_state(double rho_m, double theta_rad, double phi_rad, double alpha_rad,
                              double theta_dot_rad_s, double alpha_dot_rad_s) noexcept;

// The project's one node-role type (hal/rig_layout.hpp); index() and to_string() come with it.
using NodeKind = hal::NodeRole;
using hal::index;
using hal::to_string;
inline constexpr int kNodeCount = static_cast<int>(hal::kNodeRoleCount);
inline constexpr const std::array<NodeKind, hal::kNodeRoleCount>& kNodeKinds = hal::kNodeRoles;

struct SensorConfig {
  // Physical resolution, on top of the protocol's fixed scaling (2^20 counts/rev, 1 nm).
  int64_t encoder_counts_per_rev = 1 << 20;  // must divide 2^20
  double displacement_resolution_m = 1e-9;   // a multiple of 1 nm
  // Gaussian noise (standard deviation) added before quantisation; 0 = none.
  double angle_noise_rad = 0.0;
  double rate_noise_rad_s = 0.0;
  double displacement_noise_m = 0.0;
  // Measurement age: the PDOs answering SYNC k carry the sample of SYNC k - delay_periods.
  int delay_periods = 0;
};
inline constexpr int kMaxDelayPeriods = 64;

struct RigNodesConfig {
  hal::NodeIds ids{};
  SensorConfig sensors{};
  int64_t heartbeat_period_ns = 100'000'000;  // producer heartbeat time (0 = none)
  int64_t rpdo_timeout_ns = 50'000'000;       // drive watchdog (0 = off)
  // Drive stops if the master's heartbeat (0x700 + master) is absent this long (0 = off).
  int64_t master_heartbeat_timeout_ns = 0;
  uint64_t seed = 1;
  // CANopen slaves from these EDS files (by NodeKind index); the fixed layout when empty.
  std::optional<std::array<hal::Eds, hal::kNodeRoleCount>> eds;
  // The drive is another device on the rig bus (`rigdrive-sim run --external-drive`): the
  // simulator does not emulate it (no boot-up, heartbeat, SDO, PDO, EMCY for its id) and takes
  // the torque it applies from set_external_torque() (the "motor shaft" frames below).
  bool external_drive = false;
  // The stator encoder is another device (`--external-encoder`): not emulated; the simulator
  // publishes the stator angle and rate it would measure on the shaft bus (0x102 below).
  bool external_encoder = false;
  // The rig's nodes: a rig without lateral motion has no displacement node (none is emulated).
  hal::NodeSet nodes{};
  // CANopen slaves: which object of which node holds each quantity, in what unit (the master's
  // signal map, bus.signals: the same devices on both sides). A device unit is the node's own
  // (its dictionary's 0x6001, 0x6131/0x6132, 0x608F, 0x6076), as a real device's would be.
  hal::SignalMap signals = hal::rigdrive_signal_map();
  hal::Gear gear{};  // between the drive's motor and the string (the rig's gear_ratio)
};

// The motor shaft of an external drive (docs/can-protocol.md, "The motor shaft"): two frames on
// a bus of their own, not the rig's CANopen bus. Little-endian like the rig's PDOs.
//   0x100 shaft torque, drive -> simulator, DLC 5: torque the drive applies to the rotor, i32 in
//         uN*m (0 unless it is in operation enabled), flags u8 (bit 0: operation enabled).
//   0x101 shaft state, simulator -> drive, DLC 8: rotor angle alpha i32 (2^20 counts/rev, wraps,
//         as 0x6064) and rate alpha-dot i32 (counts/s, as 0x606C), the sample of this SYNC.
//   0x102 stator state, simulator -> an external encoder, DLC 8: the stator angle theta and rate
//         theta-dot in the same encoding, the sample of this SYNC (the encoder converts them to
//         its own unit, e.g. CiA 406 0x6001).
inline constexpr uint32_t kShaftTorqueId = 0x100;
inline constexpr uint32_t kShaftStateId = 0x101;
inline constexpr uint32_t kStatorStateId = 0x102;
struct ShaftTorque {
  double torque_nm = 0.0;
  bool enabled = false;
};
hal::CanFrame encode_shaft_state(int32_t alpha_counts, int32_t alpha_dot_counts_per_s,
                                 uint32_t id = kShaftStateId) noexcept;
// nullopt for any other frame (id, DLC, flags): the caller counts it as rejected.
std::optional<ShaftTorque> decode_shaft_torque(const hal::CanFrame& f) noexcept;

// The simulated drive rated for another rig (a heavier string needs a bigger drive than the
// lab's EDS describes): its 0x6076 motor rated torque set to rated_torque_nm (in mN m, as the
// object holds it), so that a master's boot reads the unit of that drive. The error names the
// value or the missing object.
std::optional<std::string> rate_drive(hal::Eds& drive, double rated_torque_nm);

// Everything the fault injection can change at run time.
// A CANopen slave's SDO server misbehaving (fault commands `sdo`, `sdo-abort`, `identity`).
struct SdoFault {
  enum class Mode : uint8_t { normal, silent, late } mode = Mode::normal;
  int64_t late_ns = 0;       // late: every answer this long after its request
  uint16_t abort_index = 0;  // != 0: every request for this object is aborted with abort_code
  uint32_t abort_code = 0;
  uint32_t product_code = 0;  // != 0: 0x1018 sub 2 reads this (another device), also after a
                              // reset (the EDS default would come back otherwise)
};

struct FaultState {
  std::array<SdoFault, kNodeCount> sdo{};
  std::array<bool, kNodeCount> heartbeat_stopped{};
  std::array<bool, kNodeCount> frozen{};
  std::array<double, kNodeCount> noise_burst_std{};  // SI std (rad or m) while active
  std::array<int64_t, kNodeCount> noise_burst_until_ns{};
  double drop_fraction = 0.0;  // of the nodes' outgoing frames
};

struct NodeStats {
  uint64_t syncs = 0;
  uint64_t tpdos_sent = 0;
  uint64_t frames_dropped_by_fault = 0;
  uint64_t send_failures = 0;  // would-block or error from the bus
  uint64_t rpdos = 0;
  uint64_t nmt_commands = 0;
  uint64_t rejected_frames = 0;  // malformed / foreign frames (decode errors)
  uint64_t emcy_sent = 0;
  uint64_t sdo_requests = 0;  // CANopen mode: SDO frames served
};

class RigNodes {
 public:
  RigNodes(const RigNodesConfig& config, hal::CanBus& bus);
  RigNodes(const RigNodes&) = delete;  // the SDO servers point at the dictionaries
  RigNodes& operator=(const RigNodes&) = delete;

  // Power on: every node sends its boot-up message and enters pre-operational; the drive
  // finishes its self-test (switch on disabled).
  void power_on(int64_t now_ns) noexcept;

  enum class Event : uint8_t { none, sync, rpdo, nmt, rejected, sdo };
  // One received frame. A SYNC only records that one came (counter, time): the caller then
  // calls answer_sync() with the sample for that instant.
  Event on_frame(const hal::CanFrame& frame, int64_t now_ns) noexcept;
  // Sends the synchronous TPDOs of every operational node for this SYNC.
  void answer_sync(const PlantSample& truth, int64_t now_ns) noexcept;
  // Heartbeats that are due, the drive's watchdog / fault reaction, pending EMCYs.
  void poll(int64_t now_ns) noexcept;
  // Earliest time poll() has something to do (next heartbeat or watchdog check).
  int64_t next_poll_ns() const noexcept;

  // Torque the drive applies to the rotor [N*m] (0 unless operation enabled).
  double applied_torque_nm() const noexcept;
  // The drive is enabled (operation enabled; external drive: its last shaft torque frame said so).
  bool drive_enabled() const noexcept;
  // External drive: the torque and state it reported last (ignored otherwise).
  void set_external_torque(const ShaftTorque& t) noexcept { external_torque_ = t; }
  const hal::cia402::Drive& drive() const noexcept { return drive_; }
  hal::cia402::Drive& drive() noexcept { return drive_; }
  const hal::NmtNode& nmt(NodeKind k) const noexcept { return nmt_[index(k)]; }
  FaultState& faults() noexcept { return faults_; }
  const FaultState& faults() const noexcept { return faults_; }
  const NodeStats& stats() const noexcept { return stats_; }
  const RigNodesConfig& config() const noexcept { return cfg_; }
  // The raw values the sensors last sent (what a frozen sensor keeps sending).
  const hal::EncoderTpdo& last_encoder() const noexcept { return last_enc_; }
  const hal::DisplacementTpdo& last_displacement() const noexcept { return last_disp_; }
  // Counter of the last SYNC (1..240), 0 when the SYNC carried none.
  uint8_t last_sync_counter() const noexcept { return last_sync_counter_; }
  // CANopen mode: the node's object dictionary (nullptr in fixed-layout mode).
  [[nodiscard]] const hal::ObjectDictionary* dictionary(NodeKind k) const noexcept {
    return od_[index(k)] ? &*od_[index(k)] : nullptr;
  }
  [[nodiscard]] bool canopen() const noexcept { return cfg_.eds.has_value(); }
  // Injects a drive fault (EMCY generic, fault reaction, zero torque).
  void fault_drive(uint16_t emcy_code = hal::cia402::kEmcyGeneric) noexcept;
  // A power cycle of one node: what NMT reset node does to it (its dictionary back to the EDS
  // defaults, CiA 402 machine restarted, boot-up frame, pre-operational).
  void reboot(NodeKind k, int64_t now_ns) noexcept;
  // Sets node k's SDO fault (CANopen mode); applies a product-code change at once.
  void set_sdo_fault(NodeKind k, const SdoFault& f) noexcept;

 private:
  void send(const hal::CanFrame& f, NodeKind from) noexcept;
  void send_emcy(NodeKind from, uint16_t code) noexcept;
  double noise(NodeKind k, double base_std, int64_t now_ns) noexcept;
  hal::EncoderTpdo measure_encoder(const PlantSample& s, int64_t now_ns) noexcept;
  hal::DisplacementTpdo measure_displacement(const PlantSample& s, int64_t now_ns) noexcept;
  void measure_drive(const PlantSample& s, int64_t now_ns) noexcept;
  int64_t heartbeat_period_ns(NodeKind k) const noexcept;
  void answer_sync_canopen(const PlantSample& s, int64_t now_ns) noexcept;
  // An SDO request to node k under its SdoFault: answered, answered later, aborted or dropped.
  void serve_sdo(NodeKind k, const hal::CanFrame& request, int64_t now_ns) noexcept;
  // A product-code fault survives the node's resets (it is another device).
  void apply_identity_fault(NodeKind k) noexcept;
  bool drive_in_cst() const noexcept;
  // CANopen mode: each mapped signal's scale as its node's dictionary defines it now (after
  // every SDO write and reset), and the quantity written to its object at a SYNC.
  void refresh_scales() noexcept;
  void put(hal::Signal s, double si) noexcept;
  // The simulator plays this node (the rig's, except the drive when it is external).
  bool emulated(NodeKind k) const noexcept {
    return cfg_.nodes.has(k) && !(cfg_.external_drive && k == NodeKind::drive) &&
           !(cfg_.external_encoder && k == NodeKind::encoder);
  }

  RigNodesConfig cfg_;
  hal::CanBus& bus_;
  hal::Codec codec_;
  std::array<hal::NmtNode, kNodeCount> nmt_;
  hal::cia402::Drive drive_;
  FaultState faults_{};
  NodeStats stats_{};
  std::array<int64_t, kNodeCount> next_heartbeat_ns_{};
  // Answers held back by an `sdo NODE late MS` fault, oldest first (a client that retries while
  // one is held gets both answers, late, as from a real slow server; more are dropped).
  struct LateAnswers {
    static constexpr int kCapacity = 4;
    std::array<hal::CanFrame, kCapacity> frame{};
    std::array<int64_t, kCapacity> due_ns{};
    int count = 0;
  };
  std::array<LateAnswers, kNodeCount> late_{};
  int64_t last_rpdo_ns_ = 0;
  uint8_t last_sync_counter_ = 0;
  int64_t last_master_heartbeat_ns_ = -1;
  bool master_heartbeat_lost_ = false;
  std::array<PlantSample, kMaxDelayPeriods + 1> history_{};
  int history_count_ = 0;
  int history_head_ = 0;
  hal::EncoderTpdo last_enc_{};
  hal::DisplacementTpdo last_disp_{};
  hal::DriveTpdo1 last_tpdo1_{};
  hal::DriveTpdo2 last_tpdo2_{};
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
  std::array<std::optional<hal::ObjectDictionary>, hal::kNodeRoleCount> od_;
  std::array<std::optional<hal::SdoServer>, hal::kNodeRoleCount> sdo_;
  ShaftTorque external_torque_{};
  std::array<double, hal::kSignalCount> device_scale_{};  // SI per count, string side
};

// Quantises an angle to a sensor of counts_per_rev, expressed in protocol counts (2^20/rev).
int32_t quantise_angle_counts(double rad, int64_t counts_per_rev) noexcept;
// Quantises a rate the same way (protocol counts/s, in steps of 2^20/counts_per_rev).
int32_t quantise_rate_counts(double rad_per_s, int64_t counts_per_rev) noexcept;
// Quantises a displacement to resolution_m, in protocol nm.
int32_t quantise_displacement_nm(double m, double resolution_m) noexcept;

// Checks a config; returns an error text naming the field, or empty.
std::string_view validate(const RigNodesConfig& c) noexcept;

}  // namespace rigdrive::plant::nodes
