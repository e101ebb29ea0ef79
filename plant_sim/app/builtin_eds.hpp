// The shipped nodes' EDS files (config/eds/rig_*.eds) built into the simulator: what
// `rigdrive-sim run` plays without --canopen-eds, --devices or --fixed-layout, the same devices
// the shipped config (config/rigdrive.json) boots.
#pragma once

#include <string_view>

#include "rigdrive/hal/codec/rig_layout.hpp"

namespace rigdrive::plant::app {

// The text of config/eds/rig_<role>.eds as it was when the simulator was built.
[[nodiscard]] std::string_view builtin_eds_text(hal::NodeRole role) noexcept;

}  // namespace rigdrive::plant::app
