// The ring lives in hal (the master's SDO relay uses it); the daemon's events, commands and
// records use the same one.
#pragma once

#include "rigdrive/hal/transport/spsc_ring.hpp"

namespace rigdrive::daemon {
using hal::kCacheLine;
using hal::SpscRing;
}  // namespace rigdrive::daemon
