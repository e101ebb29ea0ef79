// CANopen (CiA 301) subset used on the rig bus: COB-IDs of the predefined connection set, NMT
// commands and states, and the node-side NMT state machine.
#pragma once

#include <cstdint>
#include <optional>
#include <string_view>

namespace rigdrive::hal {

// Predefined connection set (function code << 7 | node id).
inline constexpr uint32_t kCobNmt = 0x000;
inline constexpr uint32_t kCobSync = 0x080;
constexpr uint32_t cob_emcy(uint8_t node) {
  return 0x080u + node;
}
constexpr uint32_t cob_tpdo1(uint8_t node) {
  return 0x180u + node;
}
constexpr uint32_t cob_rpdo1(uint8_t node) {
  return 0x200u + node;
}
constexpr uint32_t cob_tpdo2(uint8_t node) {
  return 0x280u + node;
}
constexpr uint32_t cob_heartbeat(uint8_t node) {
  return 0x700u + node;
}

// Valid CANopen node ids are 1..127; 0 addresses all nodes in an NMT command.
constexpr bool valid_node_id(unsigned id) {
  return id >= 1 && id <= 127;
}
inline constexpr uint8_t kNmtAllNodes = 0;

enum class NmtCommand : uint8_t {
  start = 0x01,
  stop = 0x02,
  enter_pre_operational = 0x80,
  reset_node = 0x81,
  reset_communication = 0x82,
};
std::optional<NmtCommand> nmt_command_from_byte(uint8_t b) noexcept;

// Heartbeat state byte values (CiA 301).
enum class NmtState : uint8_t {
  boot_up = 0x00,  // only ever sent once, as the boot-up message (heartbeat COB-ID, state 0)
  stopped = 0x04,
  operational = 0x05,
  pre_operational = 0x7F,
};
std::optional<NmtState> nmt_state_from_byte(uint8_t b) noexcept;
std::string_view to_string(NmtState s) noexcept;
std::string_view to_string(NmtCommand c) noexcept;

// Node side of NMT. A node powers up in "initialising"; boot() sends the boot-up message and
// enters pre-operational. PDOs are allowed only in operational; heartbeat in every state after
// boot; EMCY in pre-operational and operational.
class NmtNode {
 public:
  explicit NmtNode(uint8_t node_id) : id_(node_id) {}

  struct Effect {
    bool applies = false;       // command addressed to this node (own id or 0)
    bool send_boot_up = false;  // reset: the node re-initialised; send boot-up now
  };
  // Boot (power-on): returns true (send boot-up). State becomes pre-operational.
  bool boot() noexcept;
  // Handles a received NMT command for target_id (0 = all nodes).
  Effect on_command(NmtCommand cmd, uint8_t target_id) noexcept;

  NmtState state() const noexcept { return state_; }
  bool booted() const noexcept { return booted_; }
  bool pdo_allowed() const noexcept { return booted_ && state_ == NmtState::operational; }
  bool emcy_allowed() const noexcept {
    return booted_ && (state_ == NmtState::operational || state_ == NmtState::pre_operational);
  }
  bool heartbeat_allowed() const noexcept { return booted_; }
  uint8_t id() const noexcept { return id_; }
  // Number of resets (node or communication) handled, for tests/diagnostics.
  uint32_t resets() const noexcept { return resets_; }

 private:
  uint8_t id_;
  bool booted_ = false;
  NmtState state_ = NmtState::pre_operational;
  uint32_t resets_ = 0;
};

}  // namespace rigdrive::hal
