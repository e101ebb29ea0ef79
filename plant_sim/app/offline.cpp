// rigdrive-sim offline: the model with no bus. Options are a table (common::CliOption: name,
// metavar, help, handler), so other options (e.g. a controller as torque source) are one entry
// each.

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <functional>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "commands.hpp"
#include "offline_control.hpp"
#include "rigdrive/common/cli_options.hpp"
#include "rigdrive/common/progress.hpp"
#include "rigdrive/common/rig_file.hpp"
#include "rigdrive/common/strict_json.hpp"
#include "rigdrive/plant/params.hpp"
#include "rigdrive/plant/plant.hpp"
#include "rigdrive/plant/runner.hpp"
#include "scenario.hpp"

namespace rigdrive::plant::app {
namespace {

struct OfflineConfig {
  rig::Rig rig;             // --rig (or the scenario's): the truth, before --set and params
  Params params;            // the simulated truth
  std::optional<State> x0;  // default: the rig's initial state (rest at ref rho)
  std::optional<rig::Rig> controller_rig;  // --controller-rig: what the controller believes
  RunOptions run;
  std::vector<TimedParam> param_changes;  // --set-at
  std::optional<double> torque_nm;        // default: Table I's 1.02e-2 scaled to the rig
  std::string csv_path;
  std::string metrics_json_path;
  OfflineControl control;  // --controller, --controller-set
  // Applied after the scenario's per-controller settings, so the command line wins.
  std::vector<std::string> controller_sets;
  // --scenario: settings per controller name ("controllers": {"pid": {"pid_kp": 1}}).
  std::vector<std::pair<std::string, std::vector<std::string>>> scenario_controllers;
};

using Error = std::optional<std::string>;

using common::parse_finite;

Error parse_x0(std::string_view text, State& x0) {
  State x;
  int n = 0;
  while (true) {
    const auto comma = text.find(',');
    const auto item = text.substr(0, comma);
    if (n == 8) return std::string("--x0: expected 8 comma-separated values, got more");
    double v = 0.0;
    if (auto err = parse_finite(item, "--x0 value " + std::to_string(n + 1), v)) return err;
    x[n++] = v;
    if (comma == std::string_view::npos) break;
    text.remove_prefix(comma + 1);
  }
  if (n != 8) return "--x0: expected 8 comma-separated values, got " + std::to_string(n);
  if (!(x[kRho] >= 0.0)) return std::string("--x0: rho (first value) must be >= 0");
  x0 = x;
  return std::nullopt;
}

using Option = common::CliOption<OfflineConfig>;

const std::vector<Option>& options() {
  static const std::vector<Option> kOptions{
      {"--duration", "S", "simulated time [s] (default 20)",
       [](OfflineConfig& c, std::string_view v) -> Error {
         if (auto e = parse_finite(v, "--duration", c.run.duration_s)) return e;
         if (!(c.run.duration_s > 0.0)) return std::string("--duration: must be > 0");
         return std::nullopt;
       }},
      {"--rig", "FILE",
       "the rig file (config/rigs/, docs/rigs.md): the simulated rig and, unless "
       "--controller-rig, the one the controller designs from (default: the paper's); read "
       "first, --set and a scenario's params change the simulated rig on top of it",
       [](OfflineConfig&, std::string_view) -> Error { return std::nullopt; }},
      {"--controller-rig", "FILE",
       "the rig the controller believes in, when it differs from the simulated one on purpose",
       [](OfflineConfig& c, std::string_view v) -> Error {
         rig::Rig r;
         if (auto e = rig::load_rig_file(std::string(v), r)) return "--controller-rig: " + *e;
         c.controller_rig = r;
         return std::nullopt;
       }},
      {"--torque", "NM", "constant motor torque [N*m] (default 0.102 x the rig's torque limit)",
       [](OfflineConfig& c, std::string_view v) -> Error {
         double t = 0.0;
         if (auto e = parse_finite(v, "--torque", t)) return e;
         c.torque_nm = t;
         return std::nullopt;
       }},
      {"--set", "NAME=VALUE", "set a model parameter (repeatable; names: see below)",
       [](OfflineConfig& c, std::string_view v) -> Error {
         if (auto e = set_param_assignment(c.params, v)) return "--set: " + *e;
         return std::nullopt;
       }},
      {"--set-at", "T:NAME=VALUE",
       "change a model parameter at simulated time T s, e.g. a weight-on-bit step "
       "(repeatable; checked against the parameters set so far)",
       [](OfflineConfig& c, std::string_view v) -> Error {
         TimedParam tp;
         if (auto e = parse_timed_param(v, c.params, tp)) return "--set-at: " + *e;
         c.param_changes.push_back(tp);
         return std::nullopt;
       }},
      {"--x0", "v1,...,v8",
       "initial state rho,theta,phi,alpha,rho_dot,theta_dot,phi_dot,alpha_dot (default: at "
       "rest, rho at the rig's reference, 0.019 on the paper's rig, 0 without lateral motion)",
       [](OfflineConfig& c, std::string_view v) -> Error {
         State x;
         if (auto e = parse_x0(v, x)) return e;
         c.x0 = x;
         return std::nullopt;
       }},
      {"--dt-control", "S", "control period [s], torque held over it (default 0.001)",
       [](OfflineConfig& c, std::string_view v) -> Error {
         if (auto e = parse_finite(v, "--dt-control", c.run.dt_control_s)) return e;
         if (!(c.run.dt_control_s > 0.0)) return std::string("--dt-control: must be > 0");
         return std::nullopt;
       }},
      {"--csv", "FILE", "write one CSV row per control period",
       [](OfflineConfig& c, std::string_view v) -> Error {
         c.csv_path = v;
         return std::nullopt;
       }},
      {"--metrics-json", "FILE", "write the metrics as JSON",
       [](OfflineConfig& c, std::string_view v) -> Error {
         c.metrics_json_path = v;
         return std::nullopt;
       }},
      {"--controller", "NAME",
       "closed loop: none|pid|afhinf|afhinf-literal|... (docs/control.md); default: --torque",
       [](OfflineConfig& c, std::string_view v) { return c.control.select(v); }},
      {"--controller-set", "NAME=VALUE", "controller setting (repeatable; docs/control.md)",
       [](OfflineConfig& c, std::string_view v) -> Error {
         c.controller_sets.emplace_back(v);
         return std::nullopt;
       }},
      {"--scenario", "FILE",
       "JSON scenario (config/scenarios/): params, x0, duration_s, dt_control_s, torque_nm, "
       "set_at, per-controller settings; read first, the other options override it",
       [](OfflineConfig&, std::string_view) -> Error { return std::nullopt; }},
      {"--skip-probability", "P",
       "skip each control period with probability P, torque held (a loop that misses "
       "deadlines; default 0)",
       [](OfflineConfig& c, std::string_view v) -> Error {
         double p = 0.0;
         if (auto e = parse_finite(v, "--skip-probability", p)) return e;
         return c.control.set_skip_probability(p);
       }},
      {"--skip-seed", "N", "seed of the skipped periods' pseudo-random sequence (default 1)",
       [](OfflineConfig& c, std::string_view v) -> Error {
         uint64_t seed = 0;
         const auto* end = v.data() + v.size();
         auto [ptr, ec] = std::from_chars(v.data(), end, seed);
         if (v.empty() || ec != std::errc() || ptr != end) {
           return "--skip-seed: not a non-negative integer: '" + std::string(v) + "'";
         }
         c.control.set_skip_seed(seed);
         return std::nullopt;
       }},
  };
  return kOptions;
}

// Accepts "--name value" and "--name=value".
Error parse(Args args, OfflineConfig& cfg) {
  // Pass 0: the rig file; pass 1: the scenario file, so that the command line overrides it.
  const auto rig_path = option_value_of(args, "--rig");
  if (!rig_path) return std::string("option --rig needs a value (FILE)");
  if (!rig_path->empty()) {
    if (auto e = rig::load_rig_file(*rig_path, cfg.rig)) return "--rig: " + *e;
  }
  cfg.params = rig::plant_params(cfg.rig);
  const auto scenario_path = scenario_path_of(args);
  if (!scenario_path) return std::string("option --scenario needs a value (FILE)");
  if (!scenario_path->empty()) {
    Scenario sc;
    if (auto e = read_scenario(*scenario_path, !rig_path->empty(), cfg.params, sc)) return e;
    if (sc.rig && rig_path->empty()) cfg.rig = *sc.rig;
    if (sc.duration_s) cfg.run.duration_s = *sc.duration_s;
    if (sc.dt_control_s) cfg.run.dt_control_s = *sc.dt_control_s;
    if (sc.torque_nm) cfg.torque_nm = *sc.torque_nm;
    if (sc.x0) cfg.x0 = *sc.x0;
    cfg.param_changes.insert(cfg.param_changes.end(), sc.set_at.begin(), sc.set_at.end());
    cfg.scenario_controllers = std::move(sc.controllers);
  }
  if (auto e = common::parse_options(args, options(), cfg)) return e;
  for (const auto& [name, sets] : cfg.scenario_controllers) {
    if (name != cfg.control.name()) continue;
    for (const auto& s : sets) {
      if (auto e = cfg.control.set(s)) return "--scenario: " + *e;
    }
  }
  for (const auto& s : cfg.controller_sets) {
    if (auto e = cfg.control.set(s)) return e;
  }
  if (cfg.run.dt_control_s > cfg.run.duration_s) {
    return std::string("--dt-control must not exceed --duration");
  }
  if (!cfg.x0) cfg.x0 = initial_state(cfg.rig);
  if (!cfg.rig.lateral && (*cfg.x0)[kRho] != 0.0) {
    return std::string("--x0: the rig has lateral: false, so rho (first value) must be 0");
  }
  if (cfg.rig.lateral && !((*cfg.x0)[kRho] > 0.0)) {
    return std::string("--x0: rho (first value) must be > 0 on a rig with lateral motion");
  }
  if (cfg.params.polar() && !((*cfg.x0)[kRho] > 0.0)) {
    return std::string("--x0: rho (first value) must be > 0 in the polar model");
  }
  if (!cfg.torque_nm) cfg.torque_nm = 0.102 * cfg.rig.torque_limit_nm;
  return cfg.control.build(cfg.controller_rig.value_or(cfg.rig), *cfg.torque_nm,
                           cfg.run.dt_control_s);
}

}  // namespace

void offline_usage(std::ostream& os) {
  os << "usage: rigdrive-sim offline [options]\n"
        "Runs the 4-DOF drill-string model with no bus and prints the run metrics.\n";
  common::print_options(os, options());
  os << "  --help                      this text\n  parameters for --set:";
  for (auto n : param_names()) os << ' ' << n;
  os << '\n';
}

int offline_command(Args args, std::ostream& out, std::ostream& err) {
  if (asks_for_help(args)) {
    offline_usage(out);
    return 0;
  }
  OfflineConfig cfg;
  if (auto e = parse(args, cfg)) return usage_error("offline", *e, &offline_usage, err);
  std::ofstream csv;
  if (!cfg.csv_path.empty() && !open_csv(csv, cfg.csv_path, 12, "offline", err)) return 2;
  Plant plant(cfg.params, *cfg.x0);
  // A progress bar on a terminal (long runs); nothing in pipes and CI logs.
  common::ProgressBar progress("rigdrive-sim offline");
  uint64_t n_samples = 0;
  SampleSink sink = [&](const Sample& s) {
    if (csv.is_open()) write_csv_row(csv, s);
    if ((++n_samples & 255U) == 0) progress.update(s.t_s / cfg.run.duration_s);
  };
  cfg.run.ref_rho_m = rig::reference_rho_m(cfg.rig);
  const RunResult r = run_offline(
      plant, cfg.run,
      cfg.control.active() ? cfg.control.torque_source() : constant_torque(*cfg.torque_nm), sink,
      cfg.param_changes);
  progress.finish();

  auto summary = r.metrics.summary();
  for (auto& m : cfg.control.metrics()) summary.push_back(std::move(m));
  if (cfg.control.skip_probability() > 0.0) {
    summary.push_back(
        {"skipped_periods", static_cast<double>(cfg.control.skipped_periods()), true});
  }
  out << std::setprecision(6);
  for (const auto& m : summary) out << m.name << ' ' << m.value << '\n';
  if (!cfg.metrics_json_path.empty()) {
    nlohmann::json j;
    for (const auto& m : summary) {
      if (m.is_count) {
        j[m.name] = static_cast<long long>(m.value);
      } else {
        j[m.name] = m.value;
      }
    }
    j["ok"] = r.status.ok;
    if (!r.status.ok) j["error"] = r.status.message;
    j["substeps"] = plant.stats().substeps;
    j["min_rho_m"] = plant.stats().min_rho_m;
    std::ofstream jf(cfg.metrics_json_path);
    if (!jf) {
      err << "rigdrive-sim offline: cannot open --metrics-json file '" << cfg.metrics_json_path
          << "'\n";
      return 2;
    }
    jf << j.dump(2) << '\n';
  }
  if (csv.is_open() && !csv.good()) {
    err << "rigdrive-sim offline: error writing '" << cfg.csv_path << "'\n";
    return 1;
  }
  if (!r.status.ok) {
    err << "rigdrive-sim offline: simulation stopped: " << r.status.message << '\n';
    return 1;
  }
  return 0;
}

}  // namespace rigdrive::plant::app
