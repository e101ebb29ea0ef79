#include "rigdrive/hal/codec/signal_map.hpp"

#include <cmath>
#include <numbers>

#include "rigdrive/hal/canopen/sdo.hpp"

namespace rigdrive::hal {

namespace {

constexpr double kRadPerRev = 2.0 * std::numbers::pi;
constexpr double kRigRadPerCount = kRadPerRev / static_cast<double>(scaling::kCountsPerRev);

struct SignalName {
  Signal signal;
  std::string_view name;
  std::string_view unit;
};
constexpr std::array<SignalName, kSignalCount> kSignalNames{{
    {Signal::statusword, "statusword", ""},
    {Signal::drive_position, "drive_position", "rad"},
    {Signal::drive_velocity, "drive_velocity", "rad/s"},
    {Signal::torque_actual, "torque_actual", "N m"},
    {Signal::controlword, "controlword", ""},
    {Signal::target_torque, "target_torque", "N m"},
    {Signal::stator_angle, "stator_angle", "rad"},
    {Signal::stator_rate, "stator_rate", "rad/s"},
    {Signal::rotor_x, "rotor_x", "m"},
    {Signal::rotor_y, "rotor_y", "m"},
}};

struct UnitName {
  DeviceUnit unit;
  std::string_view name;
};
constexpr std::array<UnitName, 7> kUnitNames{{
    {DeviceUnit::none, "none"},
    {DeviceUnit::cia402_torque, "cia402-torque"},
    {DeviceUnit::cia402_position, "cia402-position"},
    {DeviceUnit::cia402_velocity, "cia402-velocity"},
    {DeviceUnit::cia406_position, "cia406-position"},
    {DeviceUnit::cia406_speed, "cia406-speed"},
    {DeviceUnit::cia404_value, "cia404-value"},
}};

// The device units a signal may use.
bool unit_fits(Signal s, DeviceUnit u) noexcept {
  switch (u) {
    case DeviceUnit::none:
      return true;
    case DeviceUnit::cia402_torque:
      return s == Signal::target_torque || s == Signal::torque_actual;
    case DeviceUnit::cia402_position:
    case DeviceUnit::cia406_position:
      return s == Signal::drive_position || s == Signal::stator_angle;
    case DeviceUnit::cia402_velocity:
    case DeviceUnit::cia406_speed:
      return s == Signal::drive_velocity || s == Signal::stator_rate;
    case DeviceUnit::cia404_value:
      return s == Signal::rotor_x || s == Signal::rotor_y;
  }
  return false;
}

bool integer_type(DataType t) noexcept {
  switch (t) {
    case DataType::integer8:
    case DataType::integer16:
    case DataType::integer32:
    case DataType::unsigned8:
    case DataType::unsigned16:
    case DataType::unsigned32:
      return true;
    default:
      return false;
  }
}

unsigned type_bits(DataType t) noexcept {
  return static_cast<unsigned>(size_of(t).value_or(0) * 8);
}

SignalSpec spec(NodeRole node, uint16_t index, uint8_t sub, DataType type, double scale,
                DeviceUnit unit = DeviceUnit::none, int64_t max_abs = 0) {
  SignalSpec s;
  s.mapped = true;
  s.node = node;
  s.index = index;
  s.sub = sub;
  s.type = type;
  s.scale = scale;
  s.device_unit = unit;
  s.max_abs = max_abs;
  return s;
}

std::string where(Signal s, const SignalSpec& sp) {
  return std::string(to_string(s)) + " (" + std::string(to_string(sp.node)) + " " +
         object_text(sp.index, sp.sub) + ")";
}

}  // namespace

std::string_view to_string(Signal s) noexcept {
  return kSignalNames[index(s)].name;
}
std::string_view si_unit(Signal s) noexcept {
  return kSignalNames[index(s)].unit;
}
std::optional<Signal> signal_from_string(std::string_view s) noexcept {
  for (const auto& n : kSignalNames) {
    if (n.name == s) return n.signal;
  }
  return std::nullopt;
}
std::string_view to_string(DeviceUnit u) noexcept {
  for (const auto& n : kUnitNames) {
    if (n.unit == u) return n.name;
  }
  return "unknown";
}
std::optional<DeviceUnit> device_unit_from_string(std::string_view s) noexcept {
  for (const auto& n : kUnitNames) {
    if (n.name == s) return n.unit;
  }
  return std::nullopt;
}

NodeSet SignalMap::nodes() const noexcept {
  NodeSet set{0};
  for (const SignalSpec& s : signals) {
    if (s.mapped) set.mask = static_cast<uint8_t>(set.mask | (1u << index(s.node)));
  }
  return set;
}

NodeSet rig_nodes(const SignalMap& map, bool lateral) noexcept {
  const NodeSet mapped = map.nodes();
  return NodeSet{static_cast<uint8_t>((mapped.mask | (1u << index(NodeRole::drive))) &
                                      NodeSet::allowed(lateral).mask)};
}

std::string_view preset_names(NodeRole role) noexcept {
  switch (role) {
    case NodeRole::drive:
      return "rigdrive, cia402";
    case NodeRole::encoder:
      return "rigdrive, cia406, none";
    case NodeRole::displacement:
      return "rigdrive, cia404, cia401, cia404-pair, cia401-pair, none";
    case NodeRole::displacement_y:
      return "none of its own: the displacement presets cia404-pair and cia401-pair map it";
  }
  return "";
}

std::optional<std::string> apply_preset(SignalMap& map, NodeRole role, std::string_view preset) {
  using DT = DataType;
  constexpr int64_t kMaxRate = scaling::kMaxVelocityCountsPerS;
  const auto unknown = [&] {
    return "unknown " + std::string(to_string(role)) + " preset \"" + std::string(preset) +
           "\" (presets: " + std::string(preset_names(role)) + ")";
  };
  switch (role) {
    case NodeRole::drive: {
      const bool own_units = preset == "cia402";
      if (!own_units && preset != "rigdrive") return unknown();
      const double torque = scaling::kRatedTorqueNm / 1000.0;
      map[Signal::statusword] = spec(role, obj::kStatusword, 0, DT::unsigned16, 1.0);
      map[Signal::controlword] = spec(role, obj::kControlword, 0, DT::unsigned16, 1.0);
      map[Signal::target_torque] =
          spec(role, obj::kTargetTorque, 0, DT::integer16, torque, DeviceUnit::cia402_torque,
               own_units ? 0 : scaling::kMaxTorquePermille);
      map[Signal::torque_actual] =
          spec(role, obj::kTorqueActual, 0, DT::integer16, torque, DeviceUnit::cia402_torque,
               own_units ? 0 : scaling::kMaxTorquePermille);
      map[Signal::drive_position] =
          spec(role, obj::kPositionActual, 0, DT::integer32, kRigRadPerCount,
               own_units ? DeviceUnit::cia402_position : DeviceUnit::none);
      map[Signal::drive_velocity] = spec(
          role, obj::kVelocityActual, 0, DT::integer32, kRigRadPerCount,
          own_units ? DeviceUnit::cia402_velocity : DeviceUnit::none, own_units ? 0 : kMaxRate);
      return std::nullopt;
    }
    case NodeRole::encoder:
      if (preset == "rigdrive") {
        map[Signal::stator_angle] =
            spec(role, obj::kEncoderAngle, 0, DT::integer32, kRigRadPerCount);
        map[Signal::stator_rate] = spec(role, obj::kEncoderRate, 0, DT::integer32, kRigRadPerCount,
                                        DeviceUnit::none, kMaxRate);
      } else if (preset == "cia406") {
        map[Signal::stator_angle] = spec(role, obj::kCia406Position, 0, DT::unsigned32,
                                         kRigRadPerCount, DeviceUnit::cia406_position);
        map[Signal::stator_rate] = spec(role, obj::kCia406Speed, 1, DT::integer16, kRigRadPerCount,
                                        DeviceUnit::cia406_speed);
      } else if (preset == "none") {
        map[Signal::stator_angle] = {};
        map[Signal::stator_rate] = {};
      } else {
        return unknown();
      }
      return std::nullopt;
    case NodeRole::displacement:
      if (preset == "rigdrive") {
        map[Signal::rotor_x] = spec(role, obj::kRotorX, 0, DT::integer32, scaling::kMetresPerNm,
                                    DeviceUnit::none, scaling::kMaxDisplacementNm);
        map[Signal::rotor_y] = spec(role, obj::kRotorY, 0, DT::integer32, scaling::kMetresPerNm,
                                    DeviceUnit::none, scaling::kMaxDisplacementNm);
      } else if (preset == "cia404") {
        map[Signal::rotor_x] = spec(role, obj::kCia404ValueI32, 1, DT::integer32,
                                    scaling::kMetresPerNm, DeviceUnit::cia404_value);
        map[Signal::rotor_y] = spec(role, obj::kCia404ValueI32, 2, DT::integer32,
                                    scaling::kMetresPerNm, DeviceUnit::cia404_value);
      } else if (preset == "cia401") {
        map[Signal::rotor_x] = spec(role, obj::kCia401AnalogInput16, 1, DT::integer16, 1e-7);
        map[Signal::rotor_y] = spec(role, obj::kCia401AnalogInput16, 2, DT::integer16, 1e-7);
      } else if (preset == "cia404-pair") {
        // Two one-channel devices: x on this node, y on displacement_y, each its channel 1.
        map[Signal::rotor_x] = spec(role, obj::kCia404ValueI32, 1, DT::integer32,
                                    scaling::kMetresPerNm, DeviceUnit::cia404_value);
        map[Signal::rotor_y] = spec(NodeRole::displacement_y, obj::kCia404ValueI32, 1,
                                    DT::integer32, scaling::kMetresPerNm, DeviceUnit::cia404_value);
      } else if (preset == "cia401-pair") {
        map[Signal::rotor_x] = spec(role, obj::kCia401AnalogInput16, 1, DT::integer16, 1e-7);
        map[Signal::rotor_y] =
            spec(NodeRole::displacement_y, obj::kCia401AnalogInput16, 1, DT::integer16, 1e-7);
      } else if (preset == "none") {
        map[Signal::rotor_x] = {};
        map[Signal::rotor_y] = {};
      } else {
        return unknown();
      }
      return std::nullopt;
    case NodeRole::displacement_y:
      return unknown();
  }
  return unknown();
}

SignalMap rigdrive_signal_map(bool lateral) {
  SignalMap m;
  (void)apply_preset(m, NodeRole::drive, "rigdrive");
  (void)apply_preset(m, NodeRole::encoder, "rigdrive");
  (void)apply_preset(m, NodeRole::displacement, lateral ? "rigdrive" : "none");
  return m;
}

std::optional<std::string> validate(const SignalMap& map, NodeSet present) {
  for (const Signal s : {Signal::statusword, Signal::controlword, Signal::target_torque}) {
    const SignalSpec& sp = map[s];
    if (!sp.mapped) return std::string(to_string(s)) + ": not mapped (the drive needs it)";
    if (sp.node != NodeRole::drive)
      return where(s, sp) + ": must be on the drive node, not the " +
             std::string(to_string(sp.node));
  }
  for (const Signal s : kSignals) {
    const SignalSpec& sp = map[s];
    if (!sp.mapped) continue;
    const std::string at = where(s, sp);
    if (!present.has(sp.node))
      return at + ": the rig has no " + std::string(to_string(sp.node)) + " node";
    if (sp.index == 0) return at + ": no object index";
    if (!integer_type(sp.type))
      return at + ": type " + std::string(to_string(sp.type)) +
             " does not fit a signal (INTEGER8/16/32 or UNSIGNED8/16/32)";
    if ((s == Signal::statusword || s == Signal::controlword) && sp.type != DataType::unsigned16)
      return at + ": type " + std::string(to_string(sp.type)) + ", a CiA 402 " +
             std::string(to_string(s)) + " is UNSIGNED16";
    if (!std::isfinite(sp.scale) || sp.scale == 0.0)
      return at + ": scale " + std::to_string(sp.scale) + " is not a finite non-zero number";
    if (!std::isfinite(sp.offset)) return at + ": offset is not finite";
    if (sp.sign != 1 && sp.sign != -1) return at + ": sign must be 1 or -1";
    if (sp.max_abs < 0) return at + ": max_abs is negative";
    if (!unit_fits(s, sp.device_unit))
      return at + ": device unit " + std::string(to_string(sp.device_unit)) + " is not one of " +
             std::string(to_string(s));
    for (const Signal t : kSignals) {
      if (t == s) break;
      const SignalSpec& o = map[t];
      if (o.mapped && o.node == sp.node && o.index == sp.index && o.sub == sp.sub)
        return at + ": the same object as " + std::string(to_string(t));
    }
  }
  return std::nullopt;
}

std::variant<PdoPlan, std::string> plan_pdos(const SignalMap& map, NodeSet present,
                                             const PdoCounts& max_pdos) {
  PdoPlan plan;
  for (const NodeRole role : kNodeRoles) {
    if (!present.has(role)) continue;
    for (const bool transmit : {true, false}) {
      PdoLayout* open = nullptr;
      uint8_t number = 0;
      for (const Signal s : kSignals) {
        const SignalSpec& sp = map[s];
        if (!sp.mapped || sp.node != role || master_sends(s) == transmit) continue;
        const auto bits = static_cast<uint8_t>(type_bits(sp.type));
        if (open == nullptr || open->total_bits() + bits > 64 || open->count == kMaxPdoEntries) {
          const uint8_t have = (transmit ? max_pdos.tpdos : max_pdos.rpdos)[index(role)];
          if (number == have) {
            return std::string(to_string(role)) + ": the map needs more than its " +
                   std::to_string(have) + (transmit ? " TPDOs" : " RPDOs") + " (at " +
                   where(s, sp) + ")";
          }
          if (plan.count == kMaxPlanPdos)
            return "the map needs more than " + std::to_string(kMaxPlanPdos) + " PDOs";
          ++number;
          open = &plan.pdos[plan.count++];
          open->role = role;
          open->transmit = transmit;
          open->number = number;
          open->cob_base = (transmit ? 0x180u : 0x200u) + 0x100u * (number - 1u);
          open->transmission_type = 1;
          open->count = 0;
        }
        open->entries[open->count++] = PdoEntry{sp.index, sp.sub, bits};
      }
    }
  }
  return plan;
}

namespace {
uint8_t eds_pdo_count(const Eds& eds, uint16_t comm_base) noexcept {
  uint8_t n = 0;
  while (n < 255 && eds.object(static_cast<uint16_t>(comm_base + n)) != nullptr) ++n;
  return n;
}
}  // namespace
uint8_t eds_tpdo_count(const Eds& eds) noexcept {
  return eds_pdo_count(eds, 0x1800);
}
uint8_t eds_rpdo_count(const Eds& eds) noexcept {
  return eds_pdo_count(eds, 0x1400);
}

double string_side_scale(Signal s, double motor_side_scale, const Gear& gear) noexcept {
  switch (s) {
    case Signal::drive_position:
    case Signal::drive_velocity:
      return motor_side_scale * gear.string_per_motor_angle();
    case Signal::target_torque:
    case Signal::torque_actual:
      return motor_side_scale * gear.string_per_motor_torque();
    default:
      return motor_side_scale;
  }
}

UnitObjects unit_objects(const SignalSpec& spec) noexcept {
  UnitObjects u;
  auto add = [&u](uint16_t index, uint8_t sub, DataType type, const char* what) {
    u.objects[u.count++] = UnitObject{index, sub, type, what};
  };
  switch (spec.device_unit) {
    case DeviceUnit::none:
      break;
    case DeviceUnit::cia402_torque:
      add(obj::kRatedTorque, 0, DataType::unsigned32, "motor rated torque");
      break;
    case DeviceUnit::cia402_position:
    case DeviceUnit::cia402_velocity:
      add(obj::kPositionEncoderResolution, 1, DataType::unsigned32, "encoder increments");
      add(obj::kPositionEncoderResolution, 2, DataType::unsigned32, "motor revolutions");
      break;
    case DeviceUnit::cia406_position:
    case DeviceUnit::cia406_speed:
      add(obj::kCia406Resolution, 0, DataType::unsigned32, "measuring units per revolution");
      break;
    case DeviceUnit::cia404_value:
      add(obj::kCia404PhysicalUnit, spec.sub, DataType::unsigned32, "physical unit");
      add(obj::kCia404DecimalDigits, spec.sub, DataType::unsigned8, "decimal digits");
      break;
  }
  return u;
}

UnitScale scale_from_unit_values(DeviceUnit unit, const std::array<uint64_t, 2>& v) noexcept {
  switch (unit) {
    case DeviceUnit::none:
      return {};
    case DeviceUnit::cia402_torque:  // 0x6076 in mN m, the torque objects in per mille of it
      if (v[0] == 0) return {0.0, UnitProblem::first_is_zero};
      return {static_cast<double>(v[0]) * 1e-3 / 1000.0, UnitProblem::none};
    case DeviceUnit::cia402_position:
    case DeviceUnit::cia402_velocity:  // 0x608F: increments (sub 1) per motor revolutions (sub 2)
      if (v[0] == 0) return {0.0, UnitProblem::first_is_zero};
      if (v[1] == 0) return {0.0, UnitProblem::second_is_zero};
      return {kRadPerRev * static_cast<double>(v[1]) / static_cast<double>(v[0]),
              UnitProblem::none};
    case DeviceUnit::cia406_position:
    case DeviceUnit::cia406_speed:  // 0x6001: measuring units per revolution
      if (v[0] == 0) return {0.0, UnitProblem::first_is_zero};
      return {kRadPerRev / static_cast<double>(v[0]), UnitProblem::none};
    case DeviceUnit::cia404_value: {
      // CiA 303-2: byte 3 the prefix (a signed power of ten), byte 2 the unit (0x01 metre).
      const auto si_unit = static_cast<uint8_t>((v[0] >> 16) & 0xFF);
      const auto prefix = static_cast<int8_t>((v[0] >> 24) & 0xFF);
      if (si_unit != 0x01) return {0.0, UnitProblem::not_metre};
      if (v[1] > 9) return {0.0, UnitProblem::too_many_digits};
      return {std::pow(10.0, static_cast<double>(prefix) - static_cast<double>(v[1])),
              UnitProblem::none};
    }
  }
  return {};
}

std::variant<double, std::string> device_scale(const SignalSpec& spec, const ReadObject& read) {
  if (spec.device_unit == DeviceUnit::none) return spec.scale;
  const UnitObjects objs = unit_objects(spec);
  std::array<uint64_t, 2> v{};
  for (std::size_t i = 0; i < objs.count; ++i) {
    const UnitObject& o = objs.objects[i];
    const auto got = read(o.index, o.sub);
    if (!got) return object_text(o.index, o.sub) + " (" + o.what + "): not read";
    v[i] = *got;
  }
  const UnitScale u = scale_from_unit_values(spec.device_unit, v);
  const auto named = [&](std::size_t i) {
    return object_text(objs.objects[i].index, objs.objects[i].sub) + " (" + objs.objects[i].what +
           ")";
  };
  switch (u.problem) {
    case UnitProblem::none:
      return u.scale;
    case UnitProblem::first_is_zero:
      return named(0) + " is 0";
    case UnitProblem::second_is_zero:
      return named(1) + " is 0";
    case UnitProblem::not_metre:
      return object_text(objs.objects[0].index, objs.objects[0].sub) + " (physical unit) " +
             hex_text(v[0], 8) + " is not metre (CiA 303-2 unit 0x01 in byte 2)";
    case UnitProblem::too_many_digits:
      return object_text(objs.objects[1].index, objs.objects[1].sub) + " (decimal digits) " +
             std::to_string(v[1]) + " is beyond 9";
  }
  return spec.scale;
}

SignalTable::SignalTable(const SignalMap& map, const PdoPlan& plan, const NodeIds& ids,
                         const Gear& gear)
    : gear_(gear) {
  slot_of_.fill(kNoSlot);
  for (const Signal s : kSignals) {
    const SignalSpec& sp = map[s];
    mapped_[index(s)] = sp.mapped;
    scale_[index(s)] = string_side_scale(s, sp.scale, gear);
    offset_[index(s)] = sp.offset;
    sign_[index(s)] = sp.sign;
    const unsigned bits = type_bits(sp.type);
    const int64_t type_max = bits == 0            ? 0
                             : is_signed(sp.type) ? (int64_t{1} << (bits - 1))
                                                  : (int64_t{1} << bits) - 1;
    max_abs_[index(s)] = sp.max_abs > 0 ? sp.max_abs : type_max;
  }
  for (const PdoLayout& p : plan) {
    PdoSlot slot;
    slot.cob_id = p.cob_base + node_id(ids, p.role);
    slot.node = p.role;
    uint8_t byte = 0;
    for (uint8_t i = 0; i < p.count; ++i) {
      const PdoEntry& e = p.entries[i];
      for (const Signal s : kSignals) {
        const SignalSpec& sp = map[s];
        if (!sp.mapped || sp.node != p.role || sp.index != e.index || sp.sub != e.sub) continue;
        slot.fields[slot.count++] =
            PdoField{s, byte, static_cast<uint8_t>(e.bits / 8), is_signed(sp.type)};
        break;
      }
      byte = static_cast<uint8_t>(byte + e.bits / 8);
    }
    slot.dlc = byte;
    if (p.transmit) {
      if (rx_count_ == rx_.size()) continue;
      for (uint8_t i = 0; i < slot.count; ++i)
        slot_of_[index(slot.fields[i].signal)] = static_cast<int>(rx_count_);
      rx_[rx_count_++] = slot;
    } else if (p.role == NodeRole::drive && p.number == 1) {
      tx_ = slot;
    }
  }
}

bool SignalTable::unpack(std::size_t i, const CanFrame& f,
                         std::array<int64_t, kSignalCount>& counts) const noexcept {
  const PdoSlot& slot = rx_[i];
  if (f.dlc != slot.dlc) return false;
  // The whole payload as one little-endian word (bytes beyond the DLC are 0 in a CanFrame), then
  // each field by shift and mask: no loop over bytes (the plan keeps every field in 64 bits).
  uint64_t word = 0;
  for (std::size_t b = 0; b < 8; ++b) word |= static_cast<uint64_t>(f.data[b]) << (8 * b);
  for (uint8_t k = 0; k < slot.count; ++k) {
    const PdoField& fd = slot.fields[k];
    const unsigned bits = 8u * fd.bytes;
    if (bits == 0 || fd.byte + fd.bytes > 8) {  // not in a valid plan; never a shift by 64
      counts[index(fd.signal)] = 0;
      continue;
    }
    const unsigned unused = 64u - bits;  // 0 for an 8-byte field
    // The field up to the word's top bit, then back down: arithmetic for a signed field, so it
    // comes sign-extended.
    const uint64_t top = (word >> (8u * fd.byte)) << unused;
    counts[index(fd.signal)] =
        fd.is_signed ? static_cast<int64_t>(top) >> unused : static_cast<int64_t>(top >> unused);
  }
  return true;
}

CanFrame SignalTable::pack_tx(const std::array<int64_t, kSignalCount>& counts) const noexcept {
  CanFrame f;
  f.id = tx_.cob_id;
  f.dlc = tx_.dlc;
  for (uint8_t k = 0; k < tx_.count; ++k) {
    const PdoField& fd = tx_.fields[k];
    const auto u = static_cast<uint64_t>(counts[index(fd.signal)]);
    for (uint8_t b = 0; b < fd.bytes; ++b)
      f.data[fd.byte + b] = static_cast<uint8_t>((u >> (8 * b)) & 0xFF);
  }
  return f;
}

SignalTable rigdrive_signal_table(const NodeIds& ids, bool lateral) {
  const SignalMap map = rigdrive_signal_map(lateral);
  const auto plan = plan_pdos(map, NodeSet::for_rig(lateral));
  return SignalTable(map, std::get<PdoPlan>(plan), ids);
}

}  // namespace rigdrive::hal
