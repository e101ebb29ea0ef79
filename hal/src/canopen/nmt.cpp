#include "rigdrive/hal/canopen/nmt.hpp"

namespace rigdrive::hal {

std::optional<NmtCommand> nmt_command_from_byte(uint8_t b) noexcept {
  switch (b) {
    case 0x01:
      return NmtCommand::start;
    case 0x02:
      return NmtCommand::stop;
    case 0x80:
      return NmtCommand::enter_pre_operational;
    case 0x81:
      return NmtCommand::reset_node;
    case 0x82:
      return NmtCommand::reset_communication;
    default:
      return std::nullopt;
  }
}

std::optional<NmtState> nmt_state_from_byte(uint8_t b) noexcept {
  switch (b) {
    case 0x00:
      return NmtState::boot_up;
    case 0x04:
      return NmtState::stopped;
    case 0x05:
      return NmtState::operational;
    case 0x7F:
      return NmtState::pre_operational;
    default:
      return std::nullopt;
  }
}

std::string_view to_string(NmtState s) noexcept {
  switch (s) {
    case NmtState::boot_up:
      return "boot-up";
    case NmtState::stopped:
      return "stopped";
    case NmtState::operational:
      return "operational";
    case NmtState::pre_operational:
      return "pre-operational";
  }
  return "unknown";
}

std::string_view to_string(NmtCommand c) noexcept {
  switch (c) {
    case NmtCommand::start:
      return "start";
    case NmtCommand::stop:
      return "stop";
    case NmtCommand::enter_pre_operational:
      return "enter-pre-operational";
    case NmtCommand::reset_node:
      return "reset-node";
    case NmtCommand::reset_communication:
      return "reset-communication";
  }
  return "unknown";
}

bool NmtNode::boot() noexcept {
  booted_ = true;
  state_ = NmtState::pre_operational;
  return true;
}

NmtNode::Effect NmtNode::on_command(NmtCommand cmd, uint8_t target_id) noexcept {
  Effect e;
  if (!booted_ || (target_id != kNmtAllNodes && target_id != id_)) return e;
  e.applies = true;
  switch (cmd) {
    case NmtCommand::start:
      state_ = NmtState::operational;
      break;
    case NmtCommand::stop:
      state_ = NmtState::stopped;
      break;
    case NmtCommand::enter_pre_operational:
      state_ = NmtState::pre_operational;
      break;
    case NmtCommand::reset_node:
    case NmtCommand::reset_communication:
      // Both resets end in pre-operational after a fresh boot-up message.
      ++resets_;
      state_ = NmtState::pre_operational;
      e.send_boot_up = true;
      break;
  }
  return e;
}

}  // namespace rigdrive::hal
