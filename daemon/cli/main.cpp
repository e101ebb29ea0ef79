// rigdrive: the operator's command for a running rigdrived, over its status socket.
// Exit codes: 0 ok, 1 cannot connect / connection or protocol failure, 2 bad arguments (also
// when the daemon finds sdo's arguments bad, e.g. a value that does not fit the object's type),
// 3 the daemon answered with an error (e.g. permission denied, arm refused, an SDO abort).
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <optional>
#include <rigdrive/common/cli_options.hpp>
#include <rigdrive/common/rig_file.hpp>
#include <rigdrive/common/strict_json.hpp>
#include <rigdrive/daemon/config.hpp>
#include <rigdrive/daemon/rt_loop_config.hpp>
#include <rigdrive/daemon/sdo_params.hpp>
#include <rigdrive/daemon/status_client.hpp>
#include <rigdrive/daemon/status_format.hpp>
#include <rigdrive/daemon/status_server.hpp>
#include <rigdrive/hal/canopen/eds.hpp>
#include <rigdrive/hal/canopen/sdo.hpp>
#include <rigdrive/hal/codec/dbc.hpp>
#include <rigdrive/hal/codec/signal_map_json.hpp>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace {

using nlohmann::json;
using rigdrive::daemon::StatusClient;
using rigdrive::daemon::StatusClientError;

constexpr int kExitOk = 0;
constexpr int kExitConnect = 1;
constexpr int kExitUsage = 2;
constexpr int kExitDaemonError = 3;

constexpr const char* kUsage =
    "usage: rigdrive <command> [options]\n"
    "commands:\n"
    "  status    print the daemon's status once\n"
    "  watch     redraw the status live (subscribe)\n"
    "  config    print the daemon's effective configuration\n"
    "  arm | disarm | reset | save\n"
    "            control commands (root or the configured control group only)\n"
    "  sdo read NODE INDEX SUB [--type T]\n"
    "  sdo write NODE INDEX SUB VALUE [--type T]\n"
    "            commissioning by SDO, not while RUNNING (control group only); NODE: drive,\n"
    "            encoder, displacement, displacement_y or a node id; INDEX, SUB: decimal or\n"
    "            0x hex; the value's\n"
    "            type comes from the node's EDS, --type T for objects it does not describe\n"
    "            (u8 u16 u24 u32 u64 i8 i16 i24 i32 i64 r32 r64 str hex)\n"
    "  dbc --config FILE\n"
    "            print the DBC of the bus a rigdrived config describes (its bus.signals map,\n"
    "            node ids and rig): hal/rig.dbc is this for config/rigdrive.json; no daemon "
    "needed\n"
    "options:\n"
    "  --socket PATH   status socket (default $RIGDRIVE_SOCKET or /run/rigdrive/rigdrive.sock)\n"
    "  --json          raw JSON (one line per reply/update) instead of readable text\n"
    "  --timeout SEC   how long to wait for a reply (default 5)\n"
    "  --rate HZ       watch: updates per second (default 2)\n"
    "  --count N       watch: stop after N updates (default 0: until interrupted)\n";

struct Args {
  std::string command;
  std::string socket;
  bool json = false;
  double timeout_s = 5.0;
  double rate_hz = 2.0;
  long long count = 0;
  bool help = false;
  std::vector<std::string> operands;  // sdo: read|write NODE INDEX SUB [VALUE]
  std::string sdo_type;               // sdo: --type
};

std::optional<double> to_double(std::string_view s) {
  double v = 0;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

std::optional<long long> to_int(std::string_view s) {
  long long v = 0;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size()) return std::nullopt;
  return v;
}

using Option = rigdrive::common::CliOption<Args>;
using rigdrive::common::CliError;

const std::vector<Option>& options() {
  static const std::vector<Option> kOptions{
      {"--json", "", "",
       [](Args& a, std::string_view) -> CliError {
         a.json = true;
         return std::nullopt;
       }},
      {"--socket", "PATH", "",
       [](Args& a, std::string_view v) -> CliError {
         if (v.empty()) return std::string("--socket needs a non-empty path");
         a.socket = std::string(v);
         return std::nullopt;
       }},
      {"--timeout", "SEC", "",
       [](Args& a, std::string_view v) -> CliError {
         auto d = to_double(v);
         if (!d || *d <= 0 || *d > 3600) {
           return "--timeout must be a number of seconds in (0, 3600], got '" + std::string(v) +
                  "'";
         }
         a.timeout_s = *d;
         return std::nullopt;
       }},
      {"--rate", "HZ", "",
       [](Args& a, std::string_view v) -> CliError {
         auto d = to_double(v);
         if (!d || *d <= 0) {
           return "--rate must be a positive number of Hz, got '" + std::string(v) + "'";
         }
         a.rate_hz = *d;  // the daemon enforces its own range and says so
         return std::nullopt;
       }},
      {"--count", "N", "",
       [](Args& a, std::string_view v) -> CliError {
         auto n = to_int(v);
         if (!n || *n < 0) {
           return "--count must be a non-negative integer, got '" + std::string(v) + "'";
         }
         a.count = *n;
         return std::nullopt;
       }},
      {"--type", "T", "",
       [](Args& a, std::string_view v) -> CliError {
         if (!rigdrive::daemon::sdo_value_type(v)) {
           return "--type must be one of " + rigdrive::daemon::sdo_value_type_names() + ", got '" +
                  std::string(v) + "'";
         }
         a.sdo_type = std::string(v);
         return std::nullopt;
       }},
      {"--help", "", "",
       [](Args& a, std::string_view) -> CliError {
         a.help = true;
         return std::nullopt;
       },
       true},
      {"-h", "", "",
       [](Args& a, std::string_view) -> CliError {
         a.help = true;
         return std::nullopt;
       },
       true},
  };
  return kOptions;
}

// The command: the first argument that is not an option.
CliError command_argument(Args& a, std::string_view s) {
  static const std::vector<std::string_view> kCommands{"status", "watch", "config", "arm",
                                                       "disarm", "reset", "save",   "sdo"};
  if (a.command == "sdo") {
    a.operands.emplace_back(s);
    return std::nullopt;
  }
  if (!a.command.empty()) return "unexpected argument '" + std::string(s) + "'";
  if (std::find(kCommands.begin(), kCommands.end(), s) == kCommands.end()) {
    return "unknown command '" + std::string(s) + "'";
  }
  a.command = std::string(s);
  return std::nullopt;
}

// sdo's operands, checked here so that a typo never reaches the daemon: the request's params
// or the problem ("sdo: INDEX must be 0..65535 ...").
std::variant<json, std::string> sdo_params(const Args& a) {
  namespace rd = rigdrive::daemon;
  const auto& op = a.operands;
  if (op.empty() || (op[0] != "read" && op[0] != "write"))
    return std::string("sdo: expected 'read' or 'write'") +
           (op.empty() ? "" : ", got '" + op[0] + "'");
  const bool write = op[0] == "write";
  const std::size_t want = write ? 5 : 4;
  if (op.size() != want) {
    return std::string("sdo ") + op[0] + ": expected " +
           (write ? "NODE INDEX SUB VALUE" : "NODE INDEX SUB") + ", got " +
           std::to_string(op.size() - 1) + " argument(s)";
  }
  json p = json::object();
  const auto node = rd::parse_sdo_node(op[1]);
  if (const auto* e = std::get_if<std::string>(&node)) return "sdo: " + *e;
  const auto& n = std::get<rd::SdoNodeRef>(node);
  p["node"] = n.role.empty() ? json(n.node_id) : json(n.role);
  const auto index = rd::parse_sdo_integer(op[2], 0, 0xFFFF);
  if (!index) return "sdo: INDEX must be 0..65535 (decimal or 0x hex), got '" + op[2] + "'";
  const auto sub = rd::parse_sdo_integer(op[3], 0, 0xFF);
  if (!sub) return "sdo: SUB must be 0..255 (decimal or 0x hex), got '" + op[3] + "'";
  p["index"] = *index;
  p["sub"] = *sub;
  if (!a.sdo_type.empty()) p["type"] = a.sdo_type;
  if (write) {
    p["value"] = op[4];  // the daemon types it from the EDS; with --type it is checked here too
    if (const auto t = rd::sdo_value_type(a.sdo_type)) {
      const auto bytes = rd::encode_sdo_value(*t, p["value"]);
      if (const auto* e = std::get_if<std::string>(&bytes)) return "sdo: " + *e;
    }
  }
  return p;
}

// Returns the parsed arguments or an error message naming what is wrong ("" for --help).
std::optional<Args> parse_args(const std::vector<std::string_view>& argv, std::string* err) {
  Args a;
  const char* env = std::getenv("RIGDRIVE_SOCKET");
  a.socket = (env && *env) ? env : rigdrive::daemon::kDefaultSocketPath;
  // Negative numbers are values (sdo write drive 0x60C2 2 -3), not options.
  constexpr rigdrive::common::CliStyle kStyle{false, false, false, "unknown option", true};
  if (auto e = rigdrive::common::parse_options(std::span<const std::string_view>(argv), options(),
                                               a, kStyle, command_argument)) {
    return *err = *e, std::nullopt;
  }
  if (a.help) return *err = "", std::nullopt;
  if (a.command.empty()) return *err = "missing command", std::nullopt;
  if (a.command != "watch" && a.count != 0) {
    return *err = "--count only applies to watch", std::nullopt;
  }
  if (a.command != "sdo" && !a.sdo_type.empty()) {
    return *err = "--type only applies to sdo", std::nullopt;
  }
  if (a.command == "sdo") {
    const auto p = sdo_params(a);
    if (const auto* e = std::get_if<std::string>(&p)) return *err = *e, std::nullopt;
  }
  return a;
}

int timeout_ms(double s) {
  return static_cast<int>(std::lround(s * 1000.0));
}

// Prints an error reply; returns true if the reply was one.
bool report_error(const std::string& command, const json& reply) {
  if (!reply.contains("error")) return false;
  const json& e = reply["error"];
  std::string msg = e.is_object() ? e.value("message", std::string("(no message)")) : e.dump();
  std::string code = e.is_object() && e.contains("code") ? e["code"].dump() : "?";
  std::cerr << "rigdrive: " << command << ": daemon error " << code << ": " << msg << "\n";
  return true;
}

void print_result(const Args& a, const json& reply) {
  if (a.json) {
    std::cout << reply.dump(-1, ' ', false, json::error_handler_t::replace) << "\n";
    return;
  }
  const json& r = reply.contains("result") ? reply["result"] : reply;
  std::string text = rigdrive::daemon::render_json(r);
  if (text.empty() || r.empty()) text = a.command + ": ok\n";
  std::cout << text;
}

int run_once(const Args& a) {
  StatusClient client(a.socket);
  json reply = client.call(a.command, nullptr, timeout_ms(a.timeout_s));
  if (report_error(a.command, reply)) return kExitDaemonError;
  print_result(a, reply);
  return kExitOk;
}

// One line: "drive (node 0x10) 0x6060sub0 (Modes of operation) = 10 [INTEGER8: 0A]".
void print_sdo(const Args& a, const json& reply) {
  if (a.json) {
    std::cout << reply.dump(-1, ' ', false, json::error_handler_t::replace) << "\n";
    return;
  }
  const json& r = reply.contains("result") ? reply["result"] : reply;
  char id[8];
  std::snprintf(id, sizeof id, "0x%02X", r.value("node_id", 0));
  const bool write = r.value("operation", "") == "write";
  std::cout << r.value("node", "?") << " (node " << id << ") " << r.value("object", "?")
            << (write ? " := " : " = ")
            << (r.contains("value")
                    ? r["value"].dump(-1, ' ', false, json::error_handler_t::replace)
                    : "null")
            << " [" << r.value("type", "?") << ": " << r.value("hex", "") << "]"
            << (write ? " written" : "") << "\n";
  if (r.contains("size_error")) std::cout << "note: " << r.value("size_error", "") << "\n";
}

int run_sdo(const Args& a) {
  const json params = std::get<json>(sdo_params(a));  // checked by parse_args
  const std::string method = "sdo_" + a.operands[0];
  StatusClient client(a.socket);
  const json reply = client.call(method, params, timeout_ms(a.timeout_s));
  if (report_error("sdo " + a.operands[0], reply)) {
    const bool bad_args =
        reply["error"].is_object() &&
        reply["error"].value("code", 0) == rigdrive::daemon::status_error::kInvalidParams;
    return bad_args ? kExitUsage : kExitDaemonError;
  }
  print_sdo(a, reply);
  return kExitOk;
}

int run_watch(const Args& a) {
  StatusClient client(a.socket);
  json reply = client.call("subscribe", json{{"rate_hz", a.rate_hz}}, timeout_ms(a.timeout_s));
  if (report_error("watch", reply)) return kExitDaemonError;
  const bool tty = !a.json && ::isatty(STDOUT_FILENO);
  // Allow a few missed periods before calling the daemon silent.
  const int wait_ms = std::max(timeout_ms(a.timeout_s), timeout_ms(3.0 / a.rate_hz));
  for (long long n = 0; a.count == 0 || n < a.count;) {
    auto line = client.read_line(wait_ms);
    if (!line) {
      std::cerr << "rigdrive: watch: no update from " << a.socket << " for " << wait_ms << " ms\n";
      return kExitConnect;
    }
    json msg = json::parse(*line, nullptr, false);
    if (msg.is_discarded() || !msg.is_object()) continue;
    if (report_error("watch", msg)) return kExitDaemonError;
    if (msg.value("method", std::string()) != "status") continue;
    ++n;
    if (a.json) {
      std::cout << *line << "\n" << std::flush;
      continue;
    }
    std::string frame = rigdrive::daemon::render_json(msg.value("params", json::object()));
    if (tty) {
      std::cout << "\x1b[H\x1b[2J"
                << "rigdrive watch  " << a.socket << "  (" << a.rate_hz
                << " Hz, Ctrl-C to quit)\n\n";
    } else if (n > 1) {
      std::cout << "\n";
    }
    std::cout << frame << std::flush;
  }
  return kExitOk;
}

// `rigdrive dbc --config FILE`: the DBC of the config's signal map (hal/codec/dbc.hpp).
int run_dbc(const std::vector<std::string_view>& args) {
  std::string path;
  for (std::size_t i = 1; i < args.size(); ++i) {
    if (args[i] == "--config" && i + 1 < args.size()) {
      path = std::string(args[++i]);
    } else {
      std::cerr << "rigdrive dbc: unknown or incomplete argument '" << args[i]
                << "' (usage: rigdrive dbc --config FILE)\n";
      return kExitUsage;
    }
  }
  if (path.empty()) {
    std::cerr << "rigdrive dbc: --config FILE is required\n";
    return kExitUsage;
  }
  const auto fail = [&](const std::string& m) {
    std::cerr << "rigdrive dbc: " << path << ": " << m << "\n";
    return kExitUsage;
  };
  namespace rh = rigdrive::hal;
  namespace rd = rigdrive::daemon;
  // The daemon's own loader and checks: the DBC describes exactly what rigdrived would put on
  // the bus with this file, and a file rigdrived refuses gives no DBC.
  rd::Config cfg;
  try {
    cfg = rd::load_config_file(path);
  } catch (const rd::ConfigError& e) {
    return fail(e.what());
  } catch (const std::exception& e) {
    return fail(e.what());
  }
  rh::SignalMap map = cfg.bus.signals;
  const rh::NodeIds ids = rd::node_ids(cfg);
  const rh::NodeSet nodes = rd::node_roles(cfg);
  const rh::PdoPlan plan = rd::signal_plan(cfg);
  // A scale the device defines is read at boot; here it is the EDS's default of its objects, where
  // the config names an EDS (the DBC then decodes what that device sends out of the box).
  for (const rh::NodeRole r : rh::kNodeRoles) {
    if (!nodes.has(r) || cfg.bus.canopen.nodes[rh::index(r)].eds.empty()) continue;
    const rh::EdsResult res =
        rh::load_eds(rd::eds_path(cfg.bus.canopen, rh::index(r)), rh::node_id(ids, r));
    if (const auto* e = std::get_if<rh::EdsError>(&res)) return fail(e->describe());
    const rh::Eds& eds = std::get<rh::Eds>(res);
    const rh::ReadObject from_eds = [&](uint16_t index, uint8_t sub) -> std::optional<uint64_t> {
      const rh::EdsEntry* entry = eds.entry(index, sub);
      if (entry == nullptr) return std::nullopt;
      return rh::le_value(entry->value);
    };
    for (const rh::Signal sig : rh::kSignals) {
      rh::SignalSpec& sp = map[sig];
      if (!sp.mapped || sp.node != r || sp.device_unit == rh::DeviceUnit::none) continue;
      const auto scale = rh::device_scale(sp, from_eds);
      if (const auto* e = std::get_if<std::string>(&scale))
        return fail(std::string(rh::to_string(r)) + " EDS " + eds.file + ": " +
                    std::string(rh::to_string(sig)) + ": " + *e);
      sp.scale = std::get<double>(scale);
    }
  }
  rh::DbcTiming timing;
  timing.sync_period_ms = std::max(1, static_cast<int>(cfg.loop.period_ns / 1'000'000));
  timing.master_heartbeat_ms = cfg.bus.master_heartbeat_ms;
  timing.node_heartbeat_ms = cfg.bus.canopen.heartbeat_producer_ms;
  std::cout << rh::dbc_text(map, plan, ids, nodes, timing);
  return kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string_view> args(argv + 1, argv + argc);
  if (!args.empty() && args[0] == "dbc") return run_dbc(args);
  std::string err;
  auto a = parse_args(args, &err);
  if (!a) {
    if (err.empty()) {
      std::cout << kUsage;
      return kExitOk;
    }
    std::cerr << "rigdrive: " << err << "\n" << kUsage;
    return kExitUsage;
  }
  try {
    if (a->command == "sdo") return run_sdo(*a);
    return a->command == "watch" ? run_watch(*a) : run_once(*a);
  } catch (const StatusClientError& e) {
    std::cerr << "rigdrive: " << e.what() << "\n";
    return kExitConnect;
  } catch (const std::exception& e) {
    std::cerr << "rigdrive: " << e.what() << "\n";
    return kExitConnect;
  }
}
