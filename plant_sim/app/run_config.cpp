#include "run_config.hpp"

#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>
#include <variant>

#include "builtin_eds.hpp"
#include "rigdrive/common/cli_options.hpp"
#include "rigdrive/common/json_section.hpp"
#include "rigdrive/common/rig_file.hpp"
#include "rigdrive/common/strict_json.hpp"
#include "rigdrive/hal/codec/signal_map_json.hpp"
#include "scenario.hpp"

namespace rigdrive::plant::app {

using Error = std::optional<std::string>;

namespace {

constexpr std::size_t kMaxConfigBytes = 1 << 20;

Error parse_int(std::string_view text, std::string_view what, int64_t lo, int64_t hi,
                int64_t& out) {
  const auto* end = text.data() + text.size();
  auto [p, ec] = std::from_chars(text.data(), end, out);
  if (text.empty() || ec != std::errc() || p != end) {
    return std::string(what) + ": not an integer: '" + std::string(text) + "'";
  }
  if (out < lo || out > hi) {
    return std::string(what) + ": " + std::to_string(out) + " is outside " + std::to_string(lo) +
           ".." + std::to_string(hi);
  }
  return std::nullopt;
}

// --- JSON config: rigdrived's strict section reader (every key checked for type and range,
// unknown keys refused), with the simulator's own error type. ---
using json = nlohmann::json;

struct SimConfigError : std::runtime_error {
  SimConfigError(const std::string& key, const std::string& problem)
      : std::runtime_error(key.empty() ? problem : key + ": " + problem) {}
};
using Section = common::JsonSection<SimConfigError>;

void read_bus(const json& b, RunConfig& c) {
  Section s(b, "bus");
  s.string("interface", c.interface, true);
  s.integer("master_node", c.nodes.ids.master, 1, 127);
  s.integer("drive_node", c.nodes.ids.drive, 1, 127);
  s.integer("encoder_node", c.nodes.ids.encoder, 1, 127);
  s.integer("displacement_node", c.nodes.ids.displacement, 1, 127);
  s.integer("displacement_y_node", c.nodes.ids.displacement_y, 1, 127);
  s.finish();
}

void read_sensors(const json& j, RunConfig& c) {
  Section s(j, "sensors");
  auto& sc = c.nodes.sensors;
  s.integer("encoder_counts_per_rev", sc.encoder_counts_per_rev, 1, 1 << 20);
  s.number("displacement_resolution_m", sc.displacement_resolution_m, 1e-9, 1e-3);
  s.number("angle_noise_rad", sc.angle_noise_rad, 0, 1);
  s.number("rate_noise_rad_s", sc.rate_noise_rad_s, 0, 10);
  s.number("displacement_noise_m", sc.displacement_noise_m, 0, 1e-2);
  s.integer("delay_periods", sc.delay_periods, 0, nodes::kMaxDelayPeriods);
  s.finish();
}

void read_plant(const json& j, RunConfig& c) {
  Section s(j, "plant");
  if (const json* params = s.object("params")) {
    for (const auto& [name, value] : params->items()) {
      if (!value.is_number()) {
        throw SimConfigError("plant.params." + name,
                             "must be a number, got " + common::json_type_name(value));
      }
      if (auto e = set_param(c.params, name, value.get<double>())) {
        throw SimConfigError("plant.params", *e);
      }
    }
  }
  if (const json* x0 = s.find_value("x0")) {
    if (!x0->is_array() || x0->size() != 8) throw SimConfigError("plant.x0", "expected 8 numbers");
    for (int i = 0; i < 8; ++i) {
      const json& v = (*x0)[static_cast<std::size_t>(i)];
      if (!v.is_number()) {
        throw SimConfigError("plant.x0[" + std::to_string(i) + "]",
                             "must be a number, got " + common::json_type_name(v));
      }
      c.x0[i] = v.get<double>();
    }
    if (!(c.x0[0] >= 0)) throw SimConfigError("plant.x0[0] (rho)", "must be >= 0");
  }
  s.number("disturbance_nm", c.initial_disturbance_nm, -1, 1);
  s.finish();
}

// A whole number of `unit` ns read from an integer key in [lo, hi] (left alone when absent).
void scaled_integer(Section& s, const char* key, int64_t lo, int64_t hi, int64_t unit_ns,
                    int64_t& out_ns) {
  int64_t v = 0;
  if (s.integer(key, v, lo, hi)) out_ns = v * unit_ns;
}

using Option = common::CliOption<RunConfig>;  // empty metavar: a flag

const std::vector<Option>& options() {
  static const std::vector<Option> kOptions = {
      {"--bus", "IFACE", "CAN interface (e.g. vcan0); overrides bus.interface",
       [](RunConfig& c, std::string_view v) -> Error {
         c.interface = v;
         return std::nullopt;
       }},
      {"--config", "FILE", "JSON config (docs/can-protocol.md); read before the other options",
       [](RunConfig&, std::string_view) -> Error { return std::nullopt; }},
      {"--lockstep", "", "advance exactly one period per SYNC (deterministic) instead of real time",
       [](RunConfig& c, std::string_view) -> Error {
         c.lockstep = true;
         return std::nullopt;
       }},
      {"--hold-until-enabled", "",
       "hold the rig at x0 (rig time 0) until the drive is first enabled: control starts at x0",
       [](RunConfig& c, std::string_view) -> Error {
         c.hold_until_enabled = true;
         return std::nullopt;
       }},
      {"--period-us", "US", "lock-step: simulated time per SYNC (default 1000)",
       [](RunConfig& c, std::string_view v) -> Error {
         int64_t us = 0;
         if (auto e = parse_int(v, "--period-us", 50, 1'000'000, us)) return e;
         c.period_ns = us * 1000;
         return std::nullopt;
       }},
      {"--duration", "S", "stop after S of simulated time (default: run until SIGINT/SIGTERM)",
       [](RunConfig& c, std::string_view v) -> Error {
         if (auto e = common::parse_finite(v, "--duration", c.duration_s)) return e;
         if (c.duration_s <= 0) return std::string("--duration: must be > 0");
         return std::nullopt;
       }},
      {"--csv", "FILE", "record the true plant state at every SYNC (offline's columns)",
       [](RunConfig& c, std::string_view v) -> Error {
         c.csv_path = v;
         return std::nullopt;
       }},
      {"--control", "PATH", "Unix socket for run-time fault commands (one per line)",
       [](RunConfig& c, std::string_view v) -> Error {
         if (v.size() > common::max_unix_socket_path()) {
           return std::string("--control: socket path too long");
         }
         c.control_path = v;
         return std::nullopt;
       }},
      {"--fault", "T:COMMAND", "inject COMMAND at simulated time T s (repeatable; see below)",
       [](RunConfig& c, std::string_view v) -> Error {
         nodes::TimedFault f;
         if (auto e = nodes::parse_timed_fault(v, f)) return e;
         c.faults.push_back(f);
         return std::nullopt;
       }},
      {"--heartbeat-ms", "MS", "node heartbeat producer time (default 100, 0 = off)",
       [](RunConfig& c, std::string_view v) -> Error {
         int64_t ms = 0;
         if (auto e = parse_int(v, "--heartbeat-ms", 0, 65535, ms)) return e;
         c.nodes.heartbeat_period_ns = ms * 1'000'000;
         return std::nullopt;
       }},
      {"--rpdo-timeout-ms", "MS", "drive faults when RPDOs stop this long (default 50, 0 = off)",
       [](RunConfig& c, std::string_view v) -> Error {
         int64_t ms = 0;
         if (auto e = parse_int(v, "--rpdo-timeout-ms", 0, 60'000, ms)) return e;
         c.nodes.rpdo_timeout_ns = ms * 1'000'000;
         return std::nullopt;
       }},
      {"--rig", "FILE",
       "the rig file (config/rigs/, docs/rigs.md): the simulated rig (default: the paper's); "
       "read first, --config, --scenario and --set change it on top",
       [](RunConfig&, std::string_view) -> Error { return std::nullopt; }},
      {"--set", "NAME=VALUE", "set a model parameter (as offline --set)",
       [](RunConfig& c, std::string_view v) -> Error {
         if (auto e = set_param_assignment(c.params, v)) return "--set: " + *e;
         return std::nullopt;
       }},
      {"--set-at", "T:NAME=VALUE",
       "change a model parameter at rig time T s (repeatable; e.g. 10:bit_wob_n=6.5)",
       [](RunConfig& c, std::string_view v) -> Error {
         TimedParam tp;
         if (auto e = parse_timed_param(v, c.params, tp)) return "--set-at: " + *e;
         c.param_changes.push_back(tp);
         return std::nullopt;
       }},
      {"--scenario", "FILE",
       "scenario (config/scenarios/): its params, x0, set_at, duration_s and dt_control_s (the "
       "lock-step period); torque_nm and controllers are the master's side, not used here. Read "
       "after --config, before the other options",
       [](RunConfig&, std::string_view) -> Error { return std::nullopt; }},
      {"--fixed-layout", "",
       "the nodes send the fixed PDO layout from power-on, no SDO (a master with "
       "bus.canopen.boot off); default: CANopen slaves from the shipped nodes' EDS (built in), "
       "which a master must boot",
       [](RunConfig& c, std::string_view) -> Error {
         c.fixed_layout = true;
         return std::nullopt;
       }},
      {"--canopen-eds", "DIR",
       "nodes as CANopen slaves from DIR/rig_{drive,encoder,displacement}.eds (SDO, remappable "
       "PDOs, vendor defaults: a master must boot them)",
       [](RunConfig& c, std::string_view v) -> Error {
         c.canopen_eds_dir = v;
         return std::nullopt;
       }},
      {"--devices", "FILE",
       "the nodes a rigdrived config FILE describes: its bus.signals map (a CiA 406 encoder, CiA "
       "404 probes, ...) and the EDS files of its bus.canopen.nodes, as CANopen slaves (instead "
       "of --canopen-eds)",
       [](RunConfig& c, std::string_view v) -> Error {
         if (v.empty()) return std::string("--devices: empty file name");
         c.devices_config = v;
         return std::nullopt;
       }},
      {"--drive-rated-torque-nm", "NM",
       "with --canopen-eds: the emulated drive rated for NM (its 0x6076), for a rig whose torque "
       "limit is beyond the EDS's drive (0x6076 x 0x6072)",
       [](RunConfig& c, std::string_view v) -> Error {
         double nm = 0.0;
         if (auto e = common::parse_finite(v, "--drive-rated-torque-nm", nm)) return e;
         if (!(nm >= 1e-3 && nm <= 4.29e6))
           return "--drive-rated-torque-nm: " + std::string(v) + " is outside 0.001..4.29e6 N m";
         c.drive_rated_torque_nm = nm;
         return std::nullopt;
       }},
      {"--external-drive", "IFACE",
       "the drive node is another device (not emulated); the motor shaft: its torque in (0x100), "
       "the rotor angle and rate out (0x101) on IFACE, a bus other than --bus",
       [](RunConfig& c, std::string_view v) -> Error {
         if (v.empty()) return std::string("--external-drive: empty interface name");
         if (!c.shaft_interface.empty() && c.shaft_interface != v)
           return "--external-drive " + std::string(v) + ": the shaft bus is already " +
                  c.shaft_interface + " (--external-encoder): one bus carries both";
         c.shaft_interface = v;
         c.nodes.external_drive = true;
         return std::nullopt;
       }},
      {"--external-encoder", "IFACE",
       "the stator encoder node is another device (not emulated); the stator angle and rate it "
       "measures go out on IFACE (0x102), the same bus as --external-drive's",
       [](RunConfig& c, std::string_view v) -> Error {
         if (v.empty()) return std::string("--external-encoder: empty interface name");
         if (!c.shaft_interface.empty() && c.shaft_interface != v)
           return "--external-encoder " + std::string(v) + ": the shaft bus is already " +
                  c.shaft_interface + " (--external-drive): one bus carries both";
         c.shaft_interface = v;
         c.nodes.external_encoder = true;
         return std::nullopt;
       }},
      {"--seed", "N", "noise / frame-drop random seed (default 1)",
       [](RunConfig& c, std::string_view v) -> Error {
         int64_t s = 0;
         if (auto e = parse_int(v, "--seed", 0, INT64_MAX, s)) return e;
         c.nodes.seed = static_cast<uint64_t>(s);
         return std::nullopt;
       }},
  };
  return kOptions;
}

}  // namespace

namespace {
// --devices FILE: the signal map and the EDS paths of a rigdrived config (relative to its folder).
Error load_devices(RunConfig& cfg, std::array<std::string, hal::kNodeRoleCount>& eds_paths) {
  std::string text;
  if (auto e = common::read_text_file(cfg.devices_config, kMaxConfigBytes, text))
    return "--devices: " + *e;
  json j;
  if (auto err = common::parse_json_strict(text, j, /*allow_comments=*/true))
    return "--devices " + cfg.devices_config + ": " + err->text();
  const json* bus = j.is_object() && j.contains("bus") ? &j["bus"] : nullptr;
  const bool lateral = cfg.nodes.nodes.has(hal::NodeRole::displacement);
  // The node ids the config gives its nodes (rigdrived's defaults otherwise, which are ours).
  for (const auto& [key, id] : {std::pair{"drive_node", &cfg.nodes.ids.drive},
                                std::pair{"encoder_node", &cfg.nodes.ids.encoder},
                                std::pair{"displacement_node", &cfg.nodes.ids.displacement},
                                std::pair{"displacement_y_node", &cfg.nodes.ids.displacement_y}}) {
    if (!bus || !bus->is_object() || !bus->contains(key)) continue;
    const json& v = (*bus)[key];
    if (!v.is_number_integer() || v.get<int64_t>() < 1 || v.get<int64_t>() > 127)
      return "--devices " + cfg.devices_config + ": bus." + key + ": must be an integer 1..127";
    *id = static_cast<uint8_t>(v.get<int>());
  }
  try {
    const json* signals =
        bus && bus->is_object() && bus->contains("signals") ? &(*bus)["signals"] : nullptr;
    cfg.nodes.signals = hal::parse_signal_map(signals, "bus.signals", lateral);
  } catch (const hal::SignalMapError& e) {
    return "--devices " + cfg.devices_config + ": " + e.what();
  }
  if (auto e = hal::validate(cfg.nodes.signals, hal::NodeSet::allowed(lateral)))
    return "--devices " + cfg.devices_config + ": bus.signals: " + *e;
  // The nodes the map uses (no encoder on a rig without a stator encoder, a second probe node for
  // the "-pair" presets), as rigdrived expects.
  cfg.nodes.nodes = hal::rig_nodes(cfg.nodes.signals, lateral);
  if (auto e = nodes::validate(cfg.nodes); !e.empty())
    return "--devices " + cfg.devices_config + ": " + std::string(e);
  const std::filesystem::path dir = std::filesystem::path(cfg.devices_config).parent_path();
  for (const hal::NodeRole r : hal::kNodeRoles) {
    if (!cfg.nodes.nodes.has(r)) continue;
    const std::string role(hal::to_string(r));
    const json* node = nullptr;
    if (bus && bus->is_object() && bus->contains("canopen") && (*bus)["canopen"].is_object() &&
        (*bus)["canopen"].contains("nodes") && (*bus)["canopen"]["nodes"].is_object() &&
        (*bus)["canopen"]["nodes"].contains(role))
      node = &(*bus)["canopen"]["nodes"][role];
    if (!node || !node->is_object() || !node->contains("eds") || !(*node)["eds"].is_string())
      return "--devices " + cfg.devices_config + ": bus.canopen.nodes." + role +
             ".eds: missing (the simulator plays each node from its EDS)";
    const std::string p = (*node)["eds"].get<std::string>();
    eds_paths[hal::index(r)] = p.empty() || p.front() == '/' ? p : (dir / p).string();
  }
  return std::nullopt;
}
}  // namespace

Error load_canopen_eds(RunConfig& cfg) {
  const bool from_dir = !cfg.canopen_eds_dir.empty();
  const bool from_devices = !cfg.devices_config.empty();
  if (cfg.fixed_layout) {
    if (from_dir || from_devices)
      return std::string(from_dir ? "--canopen-eds" : "--devices") +
             " and --fixed-layout: give one (fixed-layout nodes have no EDS)";
    if (cfg.drive_rated_torque_nm > 0.0)
      return std::string(
          "--drive-rated-torque-nm and --fixed-layout: the fixed layout's drive has no 0x6076 "
          "(its rating is the layout's)");
    return std::nullopt;
  }
  std::array<std::string, hal::kNodeRoleCount> eds_paths;
  if (from_devices) {
    if (from_dir)
      return std::string("--devices and --canopen-eds: give one (both name the nodes' EDS)");
    if (auto e = load_devices(cfg, eds_paths)) return e;
  } else if (from_dir) {
    for (const hal::NodeRole r : hal::kNodeRoles)
      eds_paths[hal::index(r)] =
          cfg.canopen_eds_dir + "/rig_" + std::string(hal::to_string(r)) + ".eds";
  }
  std::array<hal::Eds, hal::kNodeRoleCount> eds;
  for (const hal::NodeRole r : hal::kNodeRoles) {
    if (!cfg.nodes.nodes.has(r)) continue;  // the rig has no such node
    const std::string& path = eds_paths[hal::index(r)];
    const uint8_t id = hal::node_id(cfg.nodes.ids, r);
    hal::EdsResult res =
        from_dir || from_devices
            ? hal::load_eds(path, id)
            : hal::parse_eds(builtin_eds_text(r),
                             "built-in rig_" + std::string(hal::to_string(r)) + ".eds", id);
    if (const auto* e = std::get_if<hal::EdsError>(&res))
      return std::string(from_devices ? "--devices: "
                         : from_dir   ? "--canopen-eds: "
                                      : "") +
             e->describe();
    eds[hal::index(r)] = std::move(std::get<hal::Eds>(res));
  }
  if (cfg.drive_rated_torque_nm > 0.0) {
    if (auto e =
            nodes::rate_drive(eds[hal::index(hal::NodeRole::drive)], cfg.drive_rated_torque_nm))
      return "--drive-rated-torque-nm: " + *e;
  }
  cfg.nodes.eds = std::move(eds);
  return std::nullopt;
}

Error apply_config_json(const std::string& text, RunConfig& c) {
  json j;
  if (auto err = common::parse_json_strict(text, j)) return err->text();
  if (!j.is_object()) return std::string("top level must be an object");
  try {
    Section top(j, "");
    if (const json* v = top.object("bus")) read_bus(*v, c);
    if (const json* v = top.object("sensors")) read_sensors(*v, c);
    if (const json* v = top.object("plant")) read_plant(*v, c);
    scaled_integer(top, "period_us", 50, 1'000'000, 1000, c.period_ns);
    scaled_integer(top, "realtime_step_us", 100, 100'000, 1000, c.realtime_step_ns);
    scaled_integer(top, "heartbeat_ms", 0, 65535, 1'000'000, c.nodes.heartbeat_period_ns);
    scaled_integer(top, "rpdo_timeout_ms", 0, 60'000, 1'000'000, c.nodes.rpdo_timeout_ns);
    scaled_integer(top, "master_heartbeat_timeout_ms", 0, 60'000, 1'000'000,
                   c.nodes.master_heartbeat_timeout_ns);
    top.integer("seed", c.nodes.seed, 0, INT64_MAX);
    top.boolean("hold_until_enabled", c.hold_until_enabled);
    if (const json* v = top.find_value("faults")) {
      if (!v->is_array())
        throw SimConfigError("faults", "expected an array of \"T:COMMAND\" strings");
      for (const auto& f : *v) {
        if (!f.is_string()) throw SimConfigError("faults", "expected strings");
        nodes::TimedFault tf;
        if (auto e = nodes::parse_timed_fault(f.get<std::string>(), tf)) {
          throw SimConfigError("faults", *e);
        }
        c.faults.push_back(tf);
      }
    }
    top.finish();
  } catch (const SimConfigError& e) {
    return std::string(e.what());
  }
  return std::nullopt;
}

namespace {

// --scenario FILE: the plant side of the scenario (the torque side is rigdrived's).
Error apply_scenario_args(Args args, RunConfig& cfg) {
  const auto path = scenario_path_of(args);
  if (!path) return std::string("option --scenario needs a value (FILE)");
  if (path->empty()) return std::nullopt;
  Scenario sc;
  if (auto e = read_scenario(*path, cfg.rig_given, cfg.params, sc)) return e;
  if (sc.rig && !cfg.rig_given) {
    cfg.x0 = initial_state(*sc.rig);
    cfg.nodes.nodes = hal::NodeSet::for_rig(sc.rig->lateral);
  }
  if (sc.x0) cfg.x0 = *sc.x0;
  if (sc.duration_s) cfg.duration_s = *sc.duration_s;
  if (sc.dt_control_s) {
    const double us = std::round(*sc.dt_control_s * 1e6);
    if (us < 50 || us > 1e6) {
      return "--scenario " + *path + ": dt_control_s: the lock-step period must be 50 us .. 1 s";
    }
    cfg.period_ns = static_cast<int64_t>(us) * 1000;
  }
  cfg.param_changes.insert(cfg.param_changes.end(), sc.set_at.begin(), sc.set_at.end());
  return std::nullopt;
}

}  // namespace

Error parse_run_args(Args args, RunConfig& cfg) {
  // Pass 0: the rig file, the truth that everything else changes on top of.
  const auto rig_path = option_value_of(args, "--rig");
  if (!rig_path) return std::string("option --rig needs a value (FILE)");
  if (!rig_path->empty()) {
    rig::Rig r;
    if (auto e = rig::load_rig_file(*rig_path, r)) return "--rig: " + *e;
    cfg.params = rig::plant_params(r);
    cfg.x0 = initial_state(r);
    cfg.rig_given = true;
    cfg.nodes.nodes = hal::NodeSet::for_rig(r.lateral);  // no probes without lateral motion
    cfg.nodes.gear = hal::Gear{r.gear_ratio, r.gear_efficiency};
    if (!r.lateral) cfg.nodes.signals = hal::rigdrive_signal_map(false);
  }
  // Pass 1: the config file, so that command-line options override it.
  for (std::size_t i = 0; i < args.size(); ++i) {
    std::string_view a = args[i];
    std::string path;
    if (a == "--config") {
      if (i + 1 >= args.size()) return std::string("option --config needs a value (FILE)");
      path = args[i + 1];
    } else if (a.starts_with("--config=")) {
      path = a.substr(9);
    } else {
      continue;
    }
    std::string text;
    if (auto e = common::read_text_file(path, kMaxConfigBytes, text)) return "--config: " + *e;
    if (auto e = apply_config_json(text, cfg)) return "--config " + path + ": " + *e;
  }
  if (auto e = apply_scenario_args(args, cfg)) return e;
  if (auto e = common::parse_options(args, options(), cfg)) return e;
  if (cfg.interface.empty()) return std::string("no CAN interface: give --bus IFACE");
  if (cfg.interface.size() > 15)  // IFNAMSIZ - 1: the bus would refuse it at open
    return "bus interface '" + cfg.interface + "': longer than 15 characters";
  if (!cfg.shaft_interface.empty()) {
    const std::string opt = cfg.nodes.external_drive ? "--external-drive" : "--external-encoder";
    if (cfg.shaft_interface == cfg.interface) {
      return opt + " " + cfg.shaft_interface +
             ": the motor shaft needs a bus of its own, not the rig bus (--bus)";
    }
    if (cfg.shaft_interface.size() > 15)
      return opt + " '" + cfg.shaft_interface + "': longer than 15 characters";
  }
  if (auto e = validate(cfg.params)) return "plant parameters: " + *e;
  if (auto e = nodes::validate(cfg.nodes); !e.empty())
    return std::string("nodes: ") + std::string(e);
  return std::nullopt;
}

void run_usage(std::ostream& os) {
  os << "usage: rigdrive-sim run --bus IFACE [options]\n"
        "Emulates the rig's CAN nodes (drive 0x10, stator encoder 0x20, displacement 0x30) over\n"
        "the 4-DOF model, in real time or lock-step on SYNC. Stops on SIGINT/SIGTERM or after\n"
        "--duration. Exit: 0 ok, 1 run failed (bus error, model error), 2 bad usage/config/bus.\n";
  common::print_options(os, options());
  os << "  --help                      this text\n"
        "fault COMMANDs (--fault T:COMMAND, or one per line on the --control socket):\n"
        "  heartbeat NODE off|on, freeze NODE, unfreeze NODE, noise NODE STD SECONDS,\n"
        "  drop FRACTION, error-frame passive|busoff|restarted|active, disturbance NM,\n"
        "  disturbance sine AMP_NM FREQ_HZ, disturbance off, drive-fault, reboot NODE,\n"
        "  sdo NODE normal|silent|late MS, sdo-abort NODE INDEX [CODE]|off,\n"
        "  identity NODE PRODUCT_CODE|off (these three: CANopen slaves, --canopen-eds),\n"
        "  set NAME=VALUE (socket only: a model parameter now, e.g. set bit_wob_n=6.5),\n"
        "  status (socket only)\n"
        "  NODE = drive|encoder|displacement|all\n";
}

ControlSocket::~ControlSocket() {
  for (auto& c : clients_) ::close(c.fd);
}

std::optional<std::string> ControlSocket::open(const std::string& path) {
  // A stale socket from an earlier run is replaced; a running simulator's is not taken over.
  if (auto err = listener_.listen(path, 4)) return "--control " + path + ": " + *err;
  return std::nullopt;
}

void ControlSocket::service(const std::function<std::string(const std::string&)>& handle) {
  if (!listener_.listening()) return;
  for (;;) {
    const int c = listener_.accept();
    if (c < 0) break;
    if (clients_.size() >= 8) {
      ::close(c);  // bounded: a flood of clients cannot grow us
      continue;
    }
    clients_.push_back({c, {}});
  }
  for (std::size_t i = 0; i < clients_.size();) {
    Client& c = clients_[i];
    bool open = true;
    char buf[512];
    for (;;) {
      const ssize_t n = ::read(c.fd, buf, sizeof buf);
      if (n > 0) {
        c.in.append(buf, static_cast<std::size_t>(n));
        if (c.in.size() > 4096) break;
        continue;
      }
      if (n == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) open = false;
      break;
    }
    std::size_t nl;
    while ((nl = c.in.find('\n')) != std::string::npos) {
      std::string reply = handle(c.in.substr(0, nl)) + "\n";
      c.in.erase(0, nl + 1);
      // Replies are short; a client that does not read them is dropped.
      if (::send(c.fd, reply.data(), reply.size(), MSG_DONTWAIT | MSG_NOSIGNAL) < 0) open = false;
    }
    if (c.in.size() > 4096) {
      const char msg[] = "error: line too long\n";
      ::send(c.fd, msg, sizeof msg - 1, MSG_DONTWAIT | MSG_NOSIGNAL);
      open = false;
    }
    if (!open) {
      ::close(c.fd);
      clients_.erase(clients_.begin() + static_cast<std::ptrdiff_t>(i));
    } else {
      ++i;
    }
  }
}

}  // namespace rigdrive::plant::app
