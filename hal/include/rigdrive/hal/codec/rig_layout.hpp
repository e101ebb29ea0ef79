// The rig's node roles and the PDO layout the loop needs, as CANopen objects: which object of
// which node travels at which bit of which PDO. The fixed codec (protocol.hpp), hal/rig.dbc and
// the EDS files in config/eds/ describe the same frames; tests/hal/test_eds_dbc.cpp checks all
// four agree. A master configuring real devices writes exactly this mapping (CiA 301 §7.5.2.35).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>

#include "rigdrive/hal/codec/protocol.hpp"

namespace rigdrive::hal {

// The one node-role type of the project (daemon, simulator and master all index by it).
// displacement_y: the y probe as a node of its own (probes as two one-channel devices, the signal
// map's "-pair" presets); a rig has it only where its map puts a signal on it.
enum class NodeRole : uint8_t { drive = 0, encoder = 1, displacement = 2, displacement_y = 3 };
inline constexpr std::size_t kNodeRoleCount = 4;
inline constexpr std::array<NodeRole, kNodeRoleCount> kNodeRoles{
    NodeRole::drive, NodeRole::encoder, NodeRole::displacement, NodeRole::displacement_y};
// The fixed layout's nodes, the ones config/eds/rig_*.eds describe: all but displacement_y.
inline constexpr std::array<NodeRole, 3> kFixedLayoutRoles{NodeRole::drive, NodeRole::encoder,
                                                           NodeRole::displacement};
[[nodiscard]] constexpr std::size_t index(NodeRole r) noexcept {
  return static_cast<std::size_t>(r);
}
std::string_view to_string(NodeRole r) noexcept;
std::optional<NodeRole> node_role_from_string(std::string_view s) noexcept;
[[nodiscard]] constexpr uint8_t node_id(const NodeIds& ids, NodeRole r) noexcept {
  return r == NodeRole::drive          ? ids.drive
         : r == NodeRole::encoder      ? ids.encoder
         : r == NodeRole::displacement ? ids.displacement
                                       : ids.displacement_y;
}

// The roles a rig has, a bit per NodeRole: a rig without lateral motion (rig file
// `lateral: false`) has no displacement node. An absent role is never booted, started, awaited
// or supervised. The default is the fixed layout's three nodes (no displacement_y); the rig's
// own set comes from its signal map (signal_map.hpp rig_nodes).
struct NodeSet {
  uint8_t mask = 0b111;
  [[nodiscard]] constexpr bool has(NodeRole r) const noexcept {
    return ((mask >> index(r)) & 1u) != 0;
  }
  [[nodiscard]] static constexpr NodeSet without(NodeRole r) noexcept {
    return {static_cast<uint8_t>(0b111u & ~(1u << index(r)))};
  }
  // The rig's roles: the displacement probes only where the rig has lateral motion.
  [[nodiscard]] static constexpr NodeSet for_rig(bool lateral) noexcept {
    return lateral ? NodeSet{} : without(NodeRole::displacement);
  }
  // The roles a signal map may use on such a rig: any, but no probe node without lateral motion.
  [[nodiscard]] static constexpr NodeSet allowed(bool lateral) noexcept {
    return lateral ? NodeSet{0b1111} : without(NodeRole::displacement);
  }
};

struct PdoEntry {
  uint16_t index = 0;
  uint8_t sub = 0;
  uint8_t bits = 0;
  // The mapping object's value (CiA 301: index << 16 | sub << 8 | length in bits).
  [[nodiscard]] constexpr uint32_t mapping_value() const noexcept {
    return static_cast<uint32_t>(index) << 16 | static_cast<uint32_t>(sub) << 8 | bits;
  }
};
inline constexpr std::size_t kMaxPdoEntries = 8;

struct PdoLayout {
  NodeRole role = NodeRole::drive;
  bool transmit = true;       // a TPDO of the node (RPDO: the node receives it)
  uint8_t number = 1;         // 1-based: TPDOn = 0x1800/0x1A00 + n-1, RPDOn = 0x1400/0x1600 + n-1
  uint32_t cob_base = 0x180;  // COB-ID = cob_base + node id (predefined connection set)
  uint8_t transmission_type = 1;  // 1 = every SYNC (CiA 301 §7.5.2.35)
  uint8_t count = 0;
  std::array<PdoEntry, kMaxPdoEntries> entries{};

  [[nodiscard]] constexpr uint16_t comm_index() const noexcept {
    return static_cast<uint16_t>((transmit ? 0x1800 : 0x1400) + number - 1);
  }
  [[nodiscard]] constexpr uint16_t mapping_index() const noexcept {
    return static_cast<uint16_t>((transmit ? 0x1A00 : 0x1600) + number - 1);
  }
  [[nodiscard]] constexpr unsigned total_bits() const noexcept {
    unsigned b = 0;
    for (uint8_t i = 0; i < count; ++i) b += entries[i].bits;
    return b;
  }
};

// CiA 402 objects the loop uses (and the encoder's and probes' manufacturer-specific ones).
namespace obj {
inline constexpr uint16_t kControlword = 0x6040;
inline constexpr uint16_t kStatusword = 0x6041;
inline constexpr uint16_t kModesOfOperation = 0x6060;
inline constexpr uint16_t kModesOfOperationDisplay = 0x6061;
inline constexpr uint16_t kPositionActual = 0x6064;
inline constexpr uint16_t kVelocityActual = 0x606C;
inline constexpr uint16_t kTargetTorque = 0x6071;
inline constexpr uint16_t kMaxTorque = 0x6072;
inline constexpr uint16_t kRatedTorque = 0x6076;
inline constexpr uint16_t kTorqueActual = 0x6077;
inline constexpr uint16_t kInterpolationPeriod = 0x60C2;
inline constexpr uint16_t kSupportedDriveModes = 0x6502;
inline constexpr uint16_t kEncoderAngle = 0x2000;  // stator angle, counts (2^20/rev), i32
inline constexpr uint16_t kEncoderRate = 0x2001;   // stator rate, counts/s, i32
inline constexpr uint16_t kRotorX = 0x2100;        // rotor centre x, nm, i32
inline constexpr uint16_t kRotorY = 0x2101;        // rotor centre y, nm, i32
inline constexpr uint16_t kPositionEncoderResolution = 0x608F;  // sub 1 increments, sub 2 revs
// CiA 406 encoder, CiA 404 measuring device, CiA 401 analog input (signal_map.hpp presets).
inline constexpr uint16_t kCia406Resolution = 0x6001;     // measuring units per revolution, u32
inline constexpr uint16_t kCia406Position = 0x6004;       // position value, u32
inline constexpr uint16_t kCia406Speed = 0x6030;          // speed value sub 1, i16
inline constexpr uint16_t kCia404ValueI32 = 0x9130;       // AI input process value, i32 per channel
inline constexpr uint16_t kCia404PhysicalUnit = 0x6131;   // per channel, CiA 303-2 unit, u32
inline constexpr uint16_t kCia404DecimalDigits = 0x6132;  // per channel, u8
inline constexpr uint16_t kCia401AnalogInput16 = 0x6401;  // per channel, i16
inline constexpr uint16_t kProfile406 = 0x0196;           // 0x1000 bits 0..15
inline constexpr uint16_t kProfile404 = 0x0194;
inline constexpr uint8_t kModeCst = 10;            // 0x6060: cyclic synchronous torque
inline constexpr uint32_t kSupportsCst = 1u << 9;  // 0x6502 bit 9
inline constexpr uint16_t kProfile402 = 0x0192;    // 0x1000 bits 0..15
}  // namespace obj

inline constexpr std::array<PdoLayout, 5> kRigPdos{{
    {NodeRole::drive,
     true,
     1,
     0x180,
     1,
     2,
     {{{obj::kStatusword, 0, 16}, {obj::kPositionActual, 0, 32}}}},
    {NodeRole::drive,
     true,
     2,
     0x280,
     1,
     2,
     {{{obj::kVelocityActual, 0, 32}, {obj::kTorqueActual, 0, 16}}}},
    {NodeRole::drive,
     false,
     1,
     0x200,
     1,
     2,
     {{{obj::kControlword, 0, 16}, {obj::kTargetTorque, 0, 16}}}},
    {NodeRole::encoder,
     true,
     1,
     0x180,
     1,
     2,
     {{{obj::kEncoderAngle, 0, 32}, {obj::kEncoderRate, 0, 32}}}},
    {NodeRole::displacement,
     true,
     1,
     0x180,
     1,
     2,
     {{{obj::kRotorX, 0, 32}, {obj::kRotorY, 0, 32}}}},
}};

}  // namespace rigdrive::hal
