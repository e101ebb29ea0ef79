#include "run_config.hpp"

#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>

#include "rigdrive/common/cli_options.hpp"
#include "rigdrive/common/strict_json.hpp"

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

// --- JSON helpers: every key is checked for type and range, unknown keys are errors. ---
using json = nlohmann::json;

Error get_number(const json& j, const std::string& key, double lo, double hi, double& out) {
  if (!j.is_number()) return key + ": expected a number";
  const double v = j.get<double>();
  if (!std::isfinite(v) || v < lo || v > hi) {
    std::ostringstream s;
    s << key << ": " << v << " is outside " << lo << ".." << hi;
    return s.str();
  }
  out = v;
  return std::nullopt;
}

Error get_int(const json& j, const std::string& key, int64_t lo, int64_t hi, int64_t& out) {
  if (!j.is_number_integer()) return key + ": expected an integer";
  if (j.is_number_unsigned() && j.get<uint64_t>() > static_cast<uint64_t>(hi))
    return key + ": " + j.dump() + " is outside " + std::to_string(lo) + ".." + std::to_string(hi);
  const auto v = j.get<int64_t>();
  if (v < lo || v > hi) {
    return key + ": " + std::to_string(v) + " is outside " + std::to_string(lo) + ".." +
           std::to_string(hi);
  }
  out = v;
  return std::nullopt;
}

Error node_id(const json& j, const std::string& key, uint8_t& out) {
  int64_t v = 0;
  if (auto e = get_int(j, key, 1, 127, v)) return e;
  out = static_cast<uint8_t>(v);
  return std::nullopt;
}

Error apply_bus(const json& b, RunConfig& c) {
  if (!b.is_object()) return std::string("bus: expected an object");
  for (const auto& [k, v] : b.items()) {
    const std::string key = "bus." + k;
    if (k == "interface") {
      if (!v.is_string()) return key + ": expected a string";
      c.interface = v.get<std::string>();
    } else if (k == "master_node") {
      if (auto e = node_id(v, key, c.nodes.ids.master)) return e;
    } else if (k == "drive_node") {
      if (auto e = node_id(v, key, c.nodes.ids.drive)) return e;
    } else if (k == "encoder_node") {
      if (auto e = node_id(v, key, c.nodes.ids.encoder)) return e;
    } else if (k == "displacement_node") {
      if (auto e = node_id(v, key, c.nodes.ids.displacement)) return e;
    } else {
      return "unknown key '" + key +
             "' (known: interface, master_node, drive_node, encoder_node, displacement_node)";
    }
  }
  return std::nullopt;
}

Error apply_sensors(const json& s, RunConfig& c) {
  if (!s.is_object()) return std::string("sensors: expected an object");
  auto& sc = c.nodes.sensors;
  for (const auto& [k, v] : s.items()) {
    const std::string key = "sensors." + k;
    int64_t i = 0;
    if (k == "encoder_counts_per_rev") {
      if (auto e = get_int(v, key, 1, 1 << 20, i)) return e;
      sc.encoder_counts_per_rev = i;
    } else if (k == "displacement_resolution_m") {
      if (auto e = get_number(v, key, 1e-9, 1e-3, sc.displacement_resolution_m)) return e;
    } else if (k == "angle_noise_rad") {
      if (auto e = get_number(v, key, 0, 1, sc.angle_noise_rad)) return e;
    } else if (k == "rate_noise_rad_s") {
      if (auto e = get_number(v, key, 0, 10, sc.rate_noise_rad_s)) return e;
    } else if (k == "displacement_noise_m") {
      if (auto e = get_number(v, key, 0, 1e-2, sc.displacement_noise_m)) return e;
    } else if (k == "delay_periods") {
      if (auto e = get_int(v, key, 0, nodes::kMaxDelayPeriods, i)) return e;
      sc.delay_periods = static_cast<int>(i);
    } else {
      return "unknown key '" + key +
             "' (known: encoder_counts_per_rev, displacement_resolution_m, angle_noise_rad, "
             "rate_noise_rad_s, displacement_noise_m, delay_periods)";
    }
  }
  return std::nullopt;
}

Error apply_plant(const json& p, RunConfig& c) {
  if (!p.is_object()) return std::string("plant: expected an object");
  for (const auto& [k, v] : p.items()) {
    if (k == "params") {
      if (!v.is_object()) return std::string("plant.params: expected an object");
      for (const auto& [name, value] : v.items()) {
        if (!value.is_number()) return "plant.params." + name + ": expected a number";
        if (auto e = set_param(c.params, name, value.get<double>())) return "plant.params: " + *e;
      }
    } else if (k == "x0") {
      if (!v.is_array() || v.size() != 8) return std::string("plant.x0: expected 8 numbers");
      for (int i = 0; i < 8; ++i) {
        if (!v[i].is_number()) return "plant.x0[" + std::to_string(i) + "]: expected a number";
        c.x0[i] = v[i].get<double>();
      }
      if (!(c.x0[0] > 0)) return std::string("plant.x0[0] (rho) must be > 0");
    } else if (k == "disturbance_nm") {
      if (auto e = get_number(v, "plant.disturbance_nm", -1, 1, c.initial_disturbance_nm)) return e;
    } else {
      return "unknown key 'plant." + k + "' (known: params, x0, disturbance_nm)";
    }
  }
  return std::nullopt;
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
      {"--set", "NAME=VALUE", "set a model parameter (as offline --set)",
       [](RunConfig& c, std::string_view v) -> Error {
         if (auto e = set_param_assignment(c.params, v)) return "--set: " + *e;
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

Error apply_config_json(const std::string& text, RunConfig& c) {
  json j;
  if (auto err = common::parse_json_strict(text, j)) return err->text();
  if (!j.is_object()) return std::string("top level must be an object");
  for (const auto& [k, v] : j.items()) {
    int64_t i = 0;
    if (k == "bus") {
      if (auto e = apply_bus(v, c)) return e;
    } else if (k == "sensors") {
      if (auto e = apply_sensors(v, c)) return e;
    } else if (k == "plant") {
      if (auto e = apply_plant(v, c)) return e;
    } else if (k == "period_us") {
      if (auto e = get_int(v, k, 50, 1'000'000, i)) return e;
      c.period_ns = i * 1000;
    } else if (k == "realtime_step_us") {
      if (auto e = get_int(v, k, 100, 100'000, i)) return e;
      c.realtime_step_ns = i * 1000;
    } else if (k == "heartbeat_ms") {
      if (auto e = get_int(v, k, 0, 65535, i)) return e;
      c.nodes.heartbeat_period_ns = i * 1'000'000;
    } else if (k == "rpdo_timeout_ms") {
      if (auto e = get_int(v, k, 0, 60'000, i)) return e;
      c.nodes.rpdo_timeout_ns = i * 1'000'000;
    } else if (k == "master_heartbeat_timeout_ms") {
      if (auto e = get_int(v, k, 0, 60'000, i)) return e;
      c.nodes.master_heartbeat_timeout_ns = i * 1'000'000;
    } else if (k == "seed") {
      if (auto e = get_int(v, k, 0, INT64_MAX, i)) return e;
      c.nodes.seed = static_cast<uint64_t>(i);
    } else if (k == "hold_until_enabled") {
      if (!v.is_boolean()) return k + ": expected true or false";
      c.hold_until_enabled = v.get<bool>();
    } else if (k == "faults") {
      if (!v.is_array()) return std::string("faults: expected an array of \"T:COMMAND\" strings");
      for (const auto& f : v) {
        if (!f.is_string()) return std::string("faults: expected strings");
        nodes::TimedFault tf;
        if (auto e = nodes::parse_timed_fault(f.get<std::string>(), tf)) return "faults: " + *e;
        c.faults.push_back(tf);
      }
    } else {
      return "unknown key '" + k +
             "' (known: bus, sensors, plant, period_us, realtime_step_us, heartbeat_ms, "
             "rpdo_timeout_ms, master_heartbeat_timeout_ms, seed, hold_until_enabled, faults)";
    }
  }
  return std::nullopt;
}

Error parse_run_args(Args args, RunConfig& cfg) {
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
  if (auto e = common::parse_options(args, options(), cfg)) return e;
  if (cfg.interface.empty()) return std::string("no CAN interface: give --bus IFACE");
  if (cfg.interface.size() > 15)  // IFNAMSIZ - 1: the bus would refuse it at open
    return "bus interface '" + cfg.interface + "': longer than 15 characters";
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
        "  disturbance sine AMP_NM FREQ_HZ, disturbance off, drive-fault, status (socket only)\n"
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
