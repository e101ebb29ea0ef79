// The signal map: each quantity the loop reads or writes, by name, as a CANopen object of a
// node with its type and scale (issue 23). It is the one description of the rig's frames: the
// boot derives the PDO layouts from it (plan_pdos) and writes them, the master decodes through
// the table built from it before the loop starts (SignalTable: no allocation, no lookup by name
// on the RT path), the simulator plays the same devices from it, and hal/rig.dbc is generated
// from it (`rigdrive dbc`). Presets name the layouts of common devices; the preset "rigdrive"
// of every role is the fixed layout of protocol.hpp and rig_layout.hpp (docs/can-protocol.md).
//
// A signal's SI value is sign * count * scale + offset. Its scale is either a number in the
// config or read from the device at boot (DeviceUnit, e.g. a CiA 406 encoder's 0x6001); until
// the boot reads it the preset's nominal scale stands. The drive's position, velocity and
// torque are on the motor's side of the gearbox; Gear turns them into the string's.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <variant>

#include "rigdrive/hal/canopen/eds.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"

namespace rigdrive::hal {

// The order is the packing order of plan_pdos: the drive's TPDO1 is statusword + position, its
// TPDO2 velocity + torque actual, as the rigdrive layout has them.
enum class Signal : uint8_t {
  statusword,      // drive 0x6041, raw
  drive_position,  // rad (the rotor: the drive's shaft)
  drive_velocity,  // rad/s
  torque_actual,   // N m
  controlword,     // drive 0x6040, raw (master -> drive)
  target_torque,   // N m (master -> drive)
  stator_angle,    // rad (the bit end)
  stator_rate,     // rad/s
  rotor_x,         // m (rotor centre)
  rotor_y,         // m
};
inline constexpr std::size_t kSignalCount = 10;
inline constexpr std::array<Signal, kSignalCount> kSignals{
    Signal::statusword,  Signal::drive_position, Signal::drive_velocity, Signal::torque_actual,
    Signal::controlword, Signal::target_torque,  Signal::stator_angle,   Signal::stator_rate,
    Signal::rotor_x,     Signal::rotor_y};
[[nodiscard]] constexpr std::size_t index(Signal s) noexcept {
  return static_cast<std::size_t>(s);
}
std::string_view to_string(Signal s) noexcept;
std::optional<Signal> signal_from_string(std::string_view s) noexcept;
// The signals the master sends (an RPDO of their node); the others it receives (a TPDO).
[[nodiscard]] constexpr bool master_sends(Signal s) noexcept {
  return s == Signal::controlword || s == Signal::target_torque;
}
std::string_view si_unit(Signal s) noexcept;  // "", "N m", "rad", "rad/s", "m"

// Where a scale comes from when the device defines it (read at boot over SDO, or from the
// simulated node's dictionary). Each names the objects it reads.
enum class DeviceUnit : uint8_t {
  none,             // the config's number
  cia402_torque,    // per mille of the rated torque 0x6076 (mN m): N m per count
  cia402_position,  // 0x608F sub 1 encoder increments per sub 2 motor revolutions: rad per count
  cia402_velocity,  // the same increments per second: rad/s per count
  cia406_position,  // 0x6001 measuring units per revolution: rad per count
  cia406_speed,     // 0x6001 measuring units per second: rad/s per count
  cia404_value,     // 0x6131 sub n physical unit (CiA 303-2: metre), 0x6132 sub n decimals: m
};
std::string_view to_string(DeviceUnit u) noexcept;
std::optional<DeviceUnit> device_unit_from_string(std::string_view s) noexcept;

struct SignalSpec {
  bool mapped = false;
  NodeRole node = NodeRole::drive;
  uint16_t index = 0;
  uint8_t sub = 0;
  DataType type = DataType::integer32;  // integer8/16/32 or unsigned8/16/32
  DeviceUnit device_unit = DeviceUnit::none;
  double scale = 1.0;   // SI per count; with a device unit, the nominal one until the boot reads it
  double offset = 0.0;  // SI
  int8_t sign = 1;
  int64_t max_abs = 0;  // |count| beyond this is out of range (0: the type's own range)
  bool operator==(const SignalSpec&) const = default;
};

struct SignalMap {
  std::array<SignalSpec, kSignalCount> signals{};
  [[nodiscard]] const SignalSpec& operator[](Signal s) const noexcept { return signals[index(s)]; }
  [[nodiscard]] SignalSpec& operator[](Signal s) noexcept { return signals[index(s)]; }
  [[nodiscard]] bool has(Signal s) const noexcept { return signals[index(s)].mapped; }
  bool operator==(const SignalMap&) const = default;
  // The roles any mapped signal is on.
  [[nodiscard]] NodeSet nodes() const noexcept;
};

// ---- Presets ---------------------------------------------------------------------------------
// drive: "rigdrive" (0x6064/0x606C at 2^20 counts per revolution), "cia402" (the same objects in
//        the drive's own increments, 0x608F); both CST with 0x6071/0x6077 in 0x6076 per mille.
// encoder: "rigdrive" (0x2000/0x2001), "cia406" (0x6004 position, 0x6030 sub 1 speed, both in
//          0x6001 units), "none" (no stator encoder).
// displacement: "rigdrive" (0x2100/0x2101 nm), "cia404" (0x9130 sub 1/2 INTEGER32, unit and
//               decimals from 0x6131/0x6132), "cia401" (0x6401 sub 1/2 INTEGER16, the scale from
//               the config: 1e-7 m per count until set), "cia404-pair" / "cia401-pair" (the
//               probes as two one-channel nodes: x on displacement, y on displacement_y, each
//               its channel 1), "none".
// The error lists the names there are.
std::optional<std::string> apply_preset(SignalMap& map, NodeRole role, std::string_view preset);
std::string_view preset_names(NodeRole role) noexcept;  // "rigdrive, cia402"
// Every role's "rigdrive" preset: the fixed layout (the shipped config, the demo, the fixed
// simulator); the displacement node's signals only when lateral.
SignalMap rigdrive_signal_map(bool lateral = true);

// The roles a rig has: the drive always; the encoder and the displacement node where the map puts
// a signal on them (encoder "none": a rig without a stator encoder), the displacement node only
// with lateral motion. An absent role is never booted, started, awaited or supervised.
[[nodiscard]] NodeSet rig_nodes(const SignalMap& map, bool lateral) noexcept;

// The checks that need no device: a mapped signal's node is one of present, its type fits it
// (statusword/controlword UNSIGNED16; an integer of 8..32 bits), the scale is finite and not 0,
// the offset finite, sign +-1, the device unit fits the signal, no object mapped twice, and the
// drive's statusword, controlword and target torque are mapped. The error names the signal, the
// node and the object.
std::optional<std::string> validate(const SignalMap& map, NodeSet present);

// ---- PDO layouts derived from the map ----------------------------------------------------------
// Per node and direction, the mapped signals in kSignals order packed into PDOs of <= 64 bits,
// numbered from 1, COB-IDs from the predefined connection set (TPDOn 0x180 + 0x100 (n-1) + id,
// RPDOn 0x200 + 0x100 (n-1) + id), transmission type 1. A node needing more PDOs than it has
// (max_pdos per role: 4 by default, the EDS's count where one is given) is an error naming it.
inline constexpr std::size_t kMaxPlanPdos = 12;
struct PdoPlan {
  std::array<PdoLayout, kMaxPlanPdos> pdos{};
  std::size_t count = 0;
  [[nodiscard]] const PdoLayout* begin() const noexcept { return pdos.data(); }
  [[nodiscard]] const PdoLayout* end() const noexcept { return pdos.data() + count; }
};
// The PDOs each node has, by role: TPDOs (it sends) and RPDOs (it receives).
struct PdoCounts {
  std::array<uint8_t, kNodeRoleCount> tpdos{4, 4, 4, 4};
  std::array<uint8_t, kNodeRoleCount> rpdos{4, 4, 4, 4};
};
inline constexpr PdoCounts kDefaultPdoCounts{};
std::variant<PdoPlan, std::string> plan_pdos(const SignalMap& map, NodeSet present,
                                             const PdoCounts& max_pdos = kDefaultPdoCounts);
// The number of TPDOs / RPDOs an EDS describes (0x1800.. / 0x1400.. present), at most 4... 512.
uint8_t eds_tpdo_count(const Eds& eds) noexcept;
uint8_t eds_rpdo_count(const Eds& eds) noexcept;

// ---- The gearbox ------------------------------------------------------------------------------
// rig.gear_ratio: motor turns per string turn; the string's torque is the motor's x ratio x
// efficiency. The one place where the drive's (motor side) units become the model's.
struct Gear {
  double ratio = 1.0;
  double efficiency = 1.0;
  [[nodiscard]] constexpr double string_per_motor_angle() const noexcept { return 1.0 / ratio; }
  [[nodiscard]] constexpr double string_per_motor_torque() const noexcept {
    return ratio * efficiency;
  }
};
// The SI-per-count scale of a signal on the string's side: positions and rates / ratio, torques
// x ratio x efficiency, everything else unchanged.
[[nodiscard]] double string_side_scale(Signal s, double motor_side_scale,
                                       const Gear& gear) noexcept;

// ---- Units read from the device ----------------------------------------------------------------
// The objects a device unit reads (at most two), so the boot and the EDS check know them.
struct UnitObject {
  uint16_t index = 0;
  uint8_t sub = 0;
  DataType type = DataType::unsigned32;
  const char* what = "";
};
struct UnitObjects {
  std::array<UnitObject, 2> objects{};
  std::size_t count = 0;
};
UnitObjects unit_objects(const SignalSpec& spec) noexcept;
// The one place a device unit becomes a scale: the SI-per-count scale (motor side) from the
// values of unit_objects (in that order). Pure and allocation-free, so the simulated devices use
// it too. A problem leaves scale at 0 and says which value is wrong.
enum class UnitProblem : uint8_t {
  none,
  first_is_zero,   // a resolution or rating of 0
  second_is_zero,  // the second object (0x608F sub 2 ...) is 0
  not_metre,       // CiA 404 0x6131: a physical unit other than metre
  too_many_digits  // CiA 404 0x6132: more than 9 decimal digits
};
struct UnitScale {
  double scale = 0.0;
  UnitProblem problem = UnitProblem::none;
};
[[nodiscard]] UnitScale scale_from_unit_values(DeviceUnit unit,
                                               const std::array<uint64_t, 2>& values) noexcept;
// The same read through `read`, with an error that names the object and why (a resolution of 0,
// a unit that is not metre); DeviceUnit::none gives spec.scale.
using ReadObject = std::function<std::optional<uint64_t>(uint16_t index, uint8_t sub)>;
std::variant<double, std::string> device_scale(const SignalSpec& spec, const ReadObject& read);

// ---- The RT table ------------------------------------------------------------------------------
struct PdoField {
  Signal signal = Signal::statusword;
  uint8_t byte = 0;  // offset in the frame
  uint8_t bytes = 0;
  bool is_signed = false;
};
struct PdoSlot {
  uint32_t cob_id = 0;
  NodeRole node = NodeRole::drive;
  uint8_t dlc = 0;
  uint8_t count = 0;
  std::array<PdoField, kMaxPdoEntries> fields{};
};
inline constexpr int kNoSlot = -1;

class SignalTable {
 public:
  SignalTable() = default;
  // From a validated map and its plan (non-RT: builds everything the RT path needs).
  SignalTable(const SignalMap& map, const PdoPlan& plan, const NodeIds& ids, const Gear& gear = {});

  // The slot of a received PDO (a TPDO of a node), or kNoSlot.
  [[nodiscard]] int rx_slot(uint32_t cob_id) const noexcept {
    for (std::size_t i = 0; i < rx_count_; ++i) {
      if (rx_[i].cob_id == cob_id) return static_cast<int>(i);
    }
    return kNoSlot;
  }
  [[nodiscard]] const PdoSlot& rx(std::size_t i) const noexcept { return rx_[i]; }
  [[nodiscard]] std::size_t rx_count() const noexcept { return rx_count_; }
  [[nodiscard]] const PdoSlot& tx() const noexcept { return tx_; }  // the drive's RPDO
  // The rx slot holding a received signal (kNoSlot: not mapped).
  [[nodiscard]] int slot_of(Signal s) const noexcept { return slot_of_[index(s)]; }
  [[nodiscard]] bool mapped(Signal s) const noexcept { return mapped_[index(s)]; }
  // SI per count on the string's side, and its offset and sign.
  [[nodiscard]] double scale(Signal s) const noexcept { return scale_[index(s)]; }
  [[nodiscard]] double offset(Signal s) const noexcept { return offset_[index(s)]; }
  [[nodiscard]] int sign(Signal s) const noexcept { return sign_[index(s)]; }
  [[nodiscard]] int64_t max_abs(Signal s) const noexcept { return max_abs_[index(s)]; }
  [[nodiscard]] const Gear& gear() const noexcept { return gear_; }
  // A scale read from the device (motor side); the RT thread applies it (Master).
  void set_device_scale(Signal s, double motor_side_scale) noexcept {
    scale_[index(s)] = string_side_scale(s, motor_side_scale, gear_);
  }

  // One received frame of rx slot i: each field's count into counts[signal] (sign-extended).
  // False when the length is not the slot's (nothing written).
  bool unpack(std::size_t i, const CanFrame& f,
              std::array<int64_t, kSignalCount>& counts) const noexcept;
  [[nodiscard]] double to_si(Signal s, int64_t count) const noexcept {
    return static_cast<double>(sign_[index(s)]) * static_cast<double>(count) * scale_[index(s)] +
           offset_[index(s)];
  }
  // The drive's RPDO with these counts (only its mapped signals are read).
  [[nodiscard]] CanFrame pack_tx(const std::array<int64_t, kSignalCount>& counts) const noexcept;

 private:
  std::array<PdoSlot, kMaxPlanPdos> rx_{};
  std::size_t rx_count_ = 0;
  PdoSlot tx_{};
  std::array<int, kSignalCount> slot_of_{};
  std::array<bool, kSignalCount> mapped_{};
  std::array<double, kSignalCount> scale_{};
  std::array<double, kSignalCount> offset_{};
  std::array<int8_t, kSignalCount> sign_{};
  std::array<int64_t, kSignalCount> max_abs_{};
  Gear gear_{};
};

// The default: the rigdrive layout, the shipped ids, no gear.
SignalTable rigdrive_signal_table(const NodeIds& ids = {}, bool lateral = true);

}  // namespace rigdrive::hal
