// rigdrived's configuration → parameters adapters, pure mappings in one place: the loop, the
// master, the boot and the controller never see Config.
#pragma once

#include <array>
#include <optional>
#include <string>

#include "rigdrive/control/controller.hpp"
#include "rigdrive/daemon/config.hpp"
#include "rigdrive/daemon/rt_loop.hpp"
#include "rigdrive/hal/master/node_boot.hpp"

namespace rigdrive::daemon {

// The nodes' ids (bus.drive_node, encoder_node, displacement_node).
[[nodiscard]] hal::NodeIds node_ids(const Config& cfg);
[[nodiscard]] RtLoopParams rt_loop_params(const Config& cfg);
// The boot of each node as bus.canopen configures it (hal/master/node_boot.hpp).
[[nodiscard]] std::array<hal::NodeBootConfig, kNodeCount> boot_configs(const Config& cfg);
// The drive's torque unit as a boot read it (0x6076 rated, 0x6072 max) against the rig's
// torque_limit_nm: the refusal naming both, or nullopt when the drive takes the limit.
[[nodiscard]] std::optional<std::string> drive_unit_problem(const Config& cfg,
                                                            const hal::BootResult& res);
// Controller settings from the config (the rig, apply_setting for each pair; period_s follows
// the loop period). Error text names the setting.
std::optional<std::string> controller_settings_from(const Config& cfg,
                                                    control::ControllerSettings& out);

}  // namespace rigdrive::daemon
