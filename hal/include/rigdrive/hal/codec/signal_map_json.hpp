// The signal map as a config section (`bus.signals` of rigdrived's config; rigdrive-sim reads the
// same): a preset per node role, then per-signal entries on top (docs/can-protocol.md "The
// signal map"):
//
//   "signals": {"drive": "rigdrive", "encoder": "cia406", "displacement": "cia404",
//               "map": {"rotor_x": {"scale": 2e-9}, "stator_rate": null}}
//
// An entry changes only the keys it names: node, object ("0x6004" or an integer), sub, type
// (INTEGER8/16/32, UNSIGNED8/16/32), scale (SI per count: the config's number, the device unit
// dropped), unit (a device unit: the scale read at boot), offset, sign, max_abs. null unmaps the
// signal. Separate library (rigdrive_hal_json): hal itself has no JSON.
#pragma once

#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "rigdrive/hal/codec/signal_map.hpp"

namespace rigdrive::hal {

struct SignalMapError : std::runtime_error {
  SignalMapError(std::string key_, const std::string& problem)
      : std::runtime_error(key_ + ": " + problem), key(std::move(key_)), what_is_wrong(problem) {}
  std::string key;
  std::string what_is_wrong;
};

// The section at path (e.g. "bus.signals"); an absent section is {} (every role "rigdrive").
// The displacement preset defaults to "none" when !lateral. Throws SignalMapError naming the
// key. Only the shape is checked here: validate() and plan_pdos() check the map as a whole.
SignalMap parse_signal_map(const nlohmann::json* section, const std::string& path, bool lateral);

// The map as that section, every signal written out (status, `rigdrive dbc`'s comments).
nlohmann::json signal_map_json(const SignalMap& map);

}  // namespace rigdrive::hal
