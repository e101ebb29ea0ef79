// The RT loop's parameters from rigdrived's configuration (the loop itself never sees Config).
#pragma once

#include "rigdrive/daemon/config.hpp"
#include "rigdrive/daemon/rt_loop.hpp"

namespace rigdrive::daemon {

[[nodiscard]] RtLoopParams rt_loop_params(const Config& cfg);

}  // namespace rigdrive::daemon
