// hal/rig.dbc from the signal map: the CANopen services of the nodes (NMT, SYNC, EMCY, heartbeat,
// the SDO channels, multiplexed by their command specifier) and every PDO of the map's plan with
// its signals, factors, units, ranges and the objects they are. `rigdrive dbc --config FILE`
// prints it for a rig's config; a test checks the shipped hal/rig.dbc is this text for the
// rigdrive layout. Non-RT (builds a string).
#pragma once

#include <string>

#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/codec/signal_map.hpp"

namespace rigdrive::hal {

// The cycle times the DBC states (GenMsgCycleTime): the loop period (SYNC) and the heartbeats.
struct DbcTiming {
  int sync_period_ms = 1;
  int node_heartbeat_ms = 100;
  int master_heartbeat_ms = 100;
};
std::string dbc_text(const SignalMap& map, const PdoPlan& plan, const NodeIds& ids, NodeSet nodes,
                     const DbcTiming& timing = {});

}  // namespace rigdrive::hal
