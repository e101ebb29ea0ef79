#pragma once
// The model's parameters are the rig's (rigdrive/common/rig_params.hpp): one table of names, units
// and checks for the simulator, the rig file and the controllers' design.

#include "rigdrive/common/rig_params.hpp"

namespace rigdrive::plant {

using rig::get_param;
using rig::param_names;
using rig::Params;
using rig::set_param;
using rig::set_param_assignment;
using rig::validate;

}  // namespace rigdrive::plant
