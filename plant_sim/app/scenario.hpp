// A scenario file (config/scenarios/*.json): the rig, its parameters and their changes in time,
// and per-controller settings. One parser for both subcommands: `rigdrive-sim offline --scenario`
// uses all of it; `rigdrive-sim run --scenario` takes the plant side (params, x0, set_at,
// duration_s, dt_control_s as the lock-step period) and leaves the torque side (torque_nm,
// controllers) to the master on the bus.
#pragma once

#include <optional>
#include <string_view>
#include <string>
#include <utility>
#include <vector>

#include "commands.hpp"
#include "rigdrive/common/rig_file.hpp"
#include "rigdrive/plant/params.hpp"
#include "rigdrive/plant/runner.hpp"

namespace rigdrive::plant::app {

struct Scenario {
  std::optional<double> duration_s;
  std::optional<double> dt_control_s;
  std::optional<double> torque_nm;
  std::optional<State> x0;
  std::vector<TimedParam> set_at;  // checked against the parameters as the file sets them
  // Settings per controller name, as "NAME=VALUE" strings (checked against that controller).
  std::vector<std::pair<std::string, std::vector<std::string>>> controllers;
  // "rig": the rig file the scenario runs on (relative to the scenario's folder), when named.
  std::optional<rig::Rig> rig;
};

// Parses the file's text: strict JSON, unknown keys refused, every error names the key. A "rig"
// key is read relative to base_dir into out.rig; unless keep_rig, `params` then becomes that
// rig's (plant_params) before the file's "params" go on top of it. `params` receives the file's
// "params" (on top of what it holds).
[[nodiscard]] std::optional<std::string> parse_scenario(const std::string& text,
                                                        const std::string& base_dir, bool keep_rig,
                                                        Params& params, Scenario& out);
// Reads and parses a file; the error starts with "--scenario PATH: ".
[[nodiscard]] std::optional<std::string> read_scenario(const std::string& path, bool keep_rig,
                                                       Params& params, Scenario& out);
// Finds "--scenario FILE" / "--scenario=FILE" in args: the path, "" when absent, nullopt when the
// option has no value.
[[nodiscard]] std::optional<std::string> scenario_path_of(Args args);
// The same for any option NAME ("--rig"): its last value, "" when absent, nullopt when it has none.
[[nodiscard]] std::optional<std::string> option_value_of(Args args, std::string_view name);

}  // namespace rigdrive::plant::app
