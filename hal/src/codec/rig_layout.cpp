#include "rigdrive/hal/codec/rig_layout.hpp"

namespace rigdrive::hal {

std::string_view to_string(NodeRole r) noexcept {
  switch (r) {
    case NodeRole::drive:
      return "drive";
    case NodeRole::encoder:
      return "encoder";
    case NodeRole::displacement:
      return "displacement";
    case NodeRole::displacement_y:
      return "displacement_y";
  }
  return "unknown";
}

std::optional<NodeRole> node_role_from_string(std::string_view s) noexcept {
  for (NodeRole r : kNodeRoles) {
    if (to_string(r) == s) return r;
  }
  return std::nullopt;
}

}  // namespace rigdrive::hal
