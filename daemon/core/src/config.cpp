#include "rigdrive/daemon/config.hpp"

#include <net/if.h>
#include <sys/un.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <set>
#include <sstream>

#include "rigdrive/common/json_section.hpp"
#include "rigdrive/common/rig_file.hpp"
#include "rigdrive/common/strict_json.hpp"
#include "rigdrive/daemon/rt_loop_config.hpp"
#include "rigdrive/hal/canopen/eds.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"
#include "rigdrive/hal/codec/signal_map_json.hpp"
#include "rigdrive/hal/master/node_boot.hpp"

namespace rigdrive::daemon {
namespace {

using nlohmann::json;

using common::json_type_name;
// Reads one JSON object section; unknown keys are refused (typos must not be silently ignored).
using Section = common::JsonSection<ConfigError>;

// Controller settings values become apply_setting text: numbers and booleans as JSON prints
// them, strings verbatim, arrays of numbers comma-separated ("50.5,45.3,40.7,65.3").
std::string setting_text(const json& v, const std::string& key) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_boolean()) return v.get<bool>() ? "true" : "false";
  if (v.is_number()) return v.dump();
  if (v.is_array()) {
    std::string out;
    for (const auto& e : v) {
      if (!e.is_number()) throw ConfigError(key, "array elements must be numbers");
      if (!out.empty()) out += ',';
      out += e.dump();
    }
    return out;
  }
  throw ConfigError(
      key, "must be a number, boolean, string or array of numbers, got " + json_type_name(v));
}

json setting_json(const std::string& text) {
  // Print back as a number when it is one, else as the text (round-trips through setting_text).
  try {
    std::size_t used = 0;
    const double d = std::stod(text, &used);
    if (used == text.size()) {
      json j = json::parse(text, nullptr, false);
      if (!j.is_discarded() && j.is_number()) return j;
      return d;
    }
  } catch (const std::exception&) {
  }
  if (text == "true") return true;
  if (text == "false") return false;
  return text;
}

constexpr int64_t kMaxInt = std::numeric_limits<int32_t>::max();

// What the kernel accepts as a network interface name (net/core/dev.c dev_valid_name): 1..15
// bytes, not "." or "..", no '/', ':' or whitespace. SocketCanBus::open would refuse it later.
std::optional<std::string> interface_name_problem(const std::string& name) {
  if (name.empty() || name.size() > IFNAMSIZ - 1)
    return "'" + name + "' is not a valid interface name (1.." + std::to_string(IFNAMSIZ - 1) +
           " characters, got " + std::to_string(name.size()) + ")";
  if (name == "." || name == "..") return "'" + name + "' is not a valid interface name";
  for (const char ch : name) {
    const auto u = static_cast<unsigned char>(ch);
    if (ch == '/' || ch == ':' || u <= 0x20 || u == 0x7f)
      return "'" + name +
             "' is not a valid interface name (no '/', ':', spaces or control characters)";
  }
  return std::nullopt;
}

// NAME -> number pairs of an object (names are checked later by whoever knows them).
std::vector<std::pair<std::string, double>> number_map(const json& obj, const std::string& path) {
  std::vector<std::pair<std::string, double>> out;
  for (const auto& [k, v] : obj.items()) {
    if (!v.is_number())
      throw ConfigError(path + "." + k, "must be a number, got " + json_type_name(v));
    const double x = v.get<double>();
    if (!std::isfinite(x)) throw ConfigError(path + "." + k, "must be finite");
    out.emplace_back(k, x);
  }
  return out;
}

// "rig": a path (relative to base_dir) or an inline rig object; the error names `key`.
rig::Rig read_rig(const json& v, const std::string& key, const std::string& base_dir,
                  std::string* file) {
  rig::Rig r;
  if (v.is_string()) {
    const std::string rel = v.get<std::string>();
    if (rel.empty()) throw ConfigError(key, "must not be empty");
    const std::string path = rel.front() == '/' || base_dir.empty()
                                 ? rel
                                 : (std::filesystem::path(base_dir) / rel).string();
    if (auto e = rig::load_rig_file(path, r)) throw ConfigError(key, *e);
    if (file != nullptr) *file = rel;
  } else if (v.is_object()) {
    if (auto e = rig::apply_rig_json(v, key, r)) throw ConfigError(key, *e);
  } else {
    throw ConfigError(key, "must be a rig file's path or a rig object, got " + json_type_name(v));
  }
  return r;
}

void parse_sim(const json& j, SimConfig& sim, const std::string& base_dir) {
  Section s(j, "bus.sim");
  if (const json* r = s.find_value("rig")) sim.rig = read_rig(*r, "bus.sim.rig", base_dir, nullptr);
  std::string mode = sim.lockstep ? "lockstep" : "realtime";
  s.string("mode", mode);
  if (mode != "lockstep" && mode != "realtime")
    throw ConfigError("bus.sim.mode", "must be \"lockstep\" or \"realtime\", got '" + mode + "'");
  sim.lockstep = mode == "lockstep";
  if (const json* x = s.find_value("x0")) {
    std::array<double, 8> x0{};
    if (!x->is_array() || x->size() != 8)
      throw ConfigError("bus.sim.x0",
                        "must be an array of 8 numbers (rho, theta, phi, alpha and their rates)");
    for (std::size_t i = 0; i < 8; ++i) {
      const json& e = (*x)[i];
      if (!e.is_number() || !std::isfinite(e.get<double>()))
        throw ConfigError("bus.sim.x0",
                          "element " + std::to_string(i) + " must be a finite number");
      x0[i] = e.get<double>();
    }
    if (!(x0[0] >= 0.0)) throw ConfigError("bus.sim.x0", "rho (element 0) must be >= 0");
    sim.x0 = x0;
  }
  s.boolean("hold_until_enabled", sim.hold_until_enabled);
  s.integer("seed", sim.seed, 0, std::numeric_limits<int64_t>::max());
  s.integer("realtime_step_us", sim.realtime_step_us, 100, 100'000);
  s.number("drive_rated_torque_nm", sim.drive_rated_torque_nm, 1e-3, 4.29e6);
  if (const json* p = s.object("params")) sim.params = number_map(*p, "bus.sim.params");
  if (const json* p = s.object("sensors")) sim.sensors = number_map(*p, "bus.sim.sensors");
  s.finish();
}

}  // namespace

namespace {
// bus.signals as a whole: the map itself (validate, plan), what the loop needs of it, and device
// units only where a boot reads them.
void check_signal_map(const Config& cfg) {
  const hal::SignalMap& m = cfg.bus.signals;
  if (auto e = hal::validate(m, hal::NodeSet::allowed(cfg.rig.lateral)))
    throw ConfigError("bus.signals", *e);
  (void)signal_plan(cfg);
  using S = hal::Signal;
  for (const S s : {S::drive_position, S::drive_velocity, S::torque_actual}) {
    if (!m.has(s))
      throw ConfigError("bus.signals", std::string(hal::to_string(s)) +
                                           " is not mapped: the loop reads the drive's own "
                                           "feedback every period");
  }
  // A stator encoder gives both; a rig without one (encoder "none") has neither, and only the
  // laws that need no theta run on it (validate_controller_config in rigdrived says which).
  if (m.has(S::stator_angle) != m.has(S::stator_rate))
    throw ConfigError("bus.signals",
                      std::string(m.has(S::stator_angle) ? "stator_rate" : "stator_angle") +
                          " is not mapped but " +
                          (m.has(S::stator_angle) ? "stator_angle" : "stator_rate") +
                          " is: a stator encoder gives both (encoder \"none\": neither)");
  if (cfg.rig.lateral) {
    for (const S s : {S::rotor_x, S::rotor_y}) {
      if (!m.has(s))
        throw ConfigError("bus.signals", std::string(hal::to_string(s)) +
                                             " is not mapped: a rig with lateral motion is "
                                             "measured by its displacement probes");
    }
  }
  for (const S s : hal::kSignals) {
    const hal::SignalSpec& sp = m[s];
    const bool torque = sp.device_unit == hal::DeviceUnit::cia402_torque;
    if (sp.mapped && sp.device_unit != hal::DeviceUnit::none && !torque && !cfg.bus.canopen.boot)
      throw ConfigError("bus.signals.map." + std::string(hal::to_string(s)) + ".unit",
                        std::string(hal::to_string(sp.device_unit)) +
                            " is read from the device at boot: it needs bus.canopen.boot");
  }
}
}  // namespace

void check_config(const Config& cfg, const ControllerValidator& validate_controller) {
  const auto& b = cfg.bus;
  if (auto err = interface_name_problem(b.interface)) throw ConfigError("bus.interface", *err);
  if (b.drive_node == b.encoder_node || b.drive_node == b.displacement_node ||
      b.encoder_node == b.displacement_node)
    throw ConfigError("bus", "drive_node, encoder_node and displacement_node must differ");
  // The second probe node's id matters only on a rig that has it.
  if (node_roles(cfg).has(hal::NodeRole::displacement_y)) {
    for (const int other : {b.drive_node, b.encoder_node, b.displacement_node, 1})
      if (b.displacement_y_node == other)
        throw ConfigError("bus.displacement_y_node",
                          "node id " + std::to_string(b.displacement_y_node) +
                              " is already the master's or another node's");
  }
  const hal::NodeIds protocol_defaults;
  const int master = protocol_defaults.master;
  for (const auto& [key, id] :
       {std::pair{"bus.drive_node", b.drive_node}, std::pair{"bus.encoder_node", b.encoder_node},
        std::pair{"bus.displacement_node", b.displacement_node}}) {
    if (id == master)
      throw ConfigError(key, "node id " + std::to_string(id) +
                                 " is the master's own id (its heartbeat is 0x701)");
  }
  // The status socket is bound at start; a path that does not fit sockaddr_un would fail there.
  constexpr std::size_t kMaxSocketPath = sizeof(sockaddr_un::sun_path) - 1;
  if (cfg.status.socket_path.empty() || cfg.status.socket_path.size() > kMaxSocketPath)
    throw ConfigError("status.socket", "path must be 1.." + std::to_string(kMaxSocketPath) +
                                           " bytes (a Unix socket address), got " +
                                           std::to_string(cfg.status.socket_path.size()));
  if (cfg.status.socket_path.find('\0') != std::string::npos)
    throw ConfigError("status.socket", "path must not contain a NUL byte");
  if (cfg.persistence.state_dir.empty() ||
      cfg.persistence.state_dir.find('\0') != std::string::npos)
    throw ConfigError("persistence.state_dir", "must be a non-empty path without NUL bytes");
  if (cfg.loop.period_ns < 100'000 || cfg.loop.period_ns > 1'000'000'000)
    throw ConfigError(
        "loop.period_us",
        "out of range: " + std::to_string(cfg.loop.period_ns / 1000) + " (allowed 100..1000000)");
  // A lock-step loop against a simulator running in real time would run late periods in bursts
  // while the rig moved on: neither a real-time nor a repeatable run.
  if (cfg.loop.lockstep && b.interface == kSimInterface && !b.sim.lockstep)
    throw ConfigError("loop.lockstep",
                      "needs bus.sim.mode \"lockstep\" (the embedded simulator runs in real time)");
  check_signal_map(cfg);
  // The bus's bit rate bounds the period: the cycle's frames must fit with room to spare.
  if (b.interface != kSimInterface && worst_case_bus_load(cfg).load > hal::kMaxBusLoad)
    throw ConfigError("loop.period_us",
                      "the cycle does not fit on the bus: " + describe_bus_load(cfg) +
                          " (a longer period, or a higher bus.bitrate)");
  if (cfg.faults.heartbeat_timeout_ms * 1'000'000LL < 2 * cfg.loop.period_ns)
    throw ConfigError("faults.heartbeat_timeout_ms", "must be at least two loop periods");
  if (cfg.estimator.velocity_method == "derivative" &&
      cfg.estimator.velocity_cutoff_hz * 2.0 * cfg.loop.period_s() >= 1.0)
    throw ConfigError("estimator.velocity_cutoff_hz", "must be below the Nyquist rate of the loop");
  // Without the CANopen boot the drive's torque unit is the fixed layout's; with it the unit is
  // read from the drive (0x6076, 0x6072) and the boot refuses a limit beyond it.
  const double bus_max_nm = hal::scaling::kMaxTorquePermille * hal::scaling::kRatedTorqueNm /
                            1000.0 * gear(cfg).string_per_motor_torque();
  if (!cfg.bus.canopen.boot && cfg.rig.torque_limit_nm > bus_max_nm)
    throw ConfigError("rig.torque_limit_nm",
                      std::to_string(cfg.rig.torque_limit_nm) +
                          " N m exceeds the largest torque the drive RPDO can carry (" +
                          std::to_string(bus_max_nm) +
                          " N m in the fixed layout; bus.canopen.boot reads the drive's own)");
  if (cfg.bus.sim.drive_rated_torque_nm > 0.0 && !cfg.bus.canopen.boot)
    throw ConfigError("bus.sim.drive_rated_torque_nm",
                      "needs bus.canopen.boot (the fixed layout's drive has no 0x6076)");
  // The rig's node roles: every one needs its EDS to be booted; one the rig does not have is a
  // mistake in the config.
  const hal::NodeSet roles = node_roles(cfg);
  for (const hal::NodeRole r : hal::kNodeRoles) {
    const std::string key = "bus.canopen.nodes." + std::string(hal::to_string(r)) + ".eds";
    const bool named = !cfg.bus.canopen.nodes[hal::index(r)].eds.empty();
    if (roles.has(r) && cfg.bus.canopen.boot && !named)
      throw ConfigError(key, "required when bus.canopen.boot is true");
    if (!roles.has(r) && named)
      throw ConfigError(key, "the rig has no " + std::string(hal::to_string(r)) + " node (" +
                                 (r == hal::NodeRole::displacement && !cfg.rig.lateral
                                      ? "lateral: false: no lateral motion, no probes"
                                      : "bus.signals maps nothing on it") +
                                 ")");
  }
  if (cfg.metrics.window_s > 0.0 && cfg.metrics.settle_s >= cfg.metrics.window_s)
    throw ConfigError("metrics.settle_s", "must be shorter than metrics.window_s");
  if (validate_controller) {
    if (auto err = validate_controller(cfg)) throw ConfigError("controller", *err);
  }
}

namespace {
void parse_canopen(const json& j, CanopenConfig& c) {
  Section s(j, "bus.canopen");
  s.boolean("boot", c.boot);
  s.integer("sdo_timeout_ms", c.sdo_timeout_ms, 1, 60000);
  s.integer("boot_timeout_ms", c.boot_timeout_ms, 1, 600000);
  s.integer("boot_retry_ms", c.boot_retry_ms, 0, 3600000);
  s.integer("heartbeat_producer_ms", c.heartbeat_producer_ms, 0, 65535);
  s.integer("heartbeat_consumer_ms", c.heartbeat_consumer_ms, 0, 65535);
  if (const json* nj = s.object("nodes")) {
    Section ns(*nj, "bus.canopen.nodes");
    for (const hal::NodeRole r : hal::kNodeRoles) {
      const std::string role(hal::to_string(r));
      const json* one = ns.object(role.c_str());
      if (!one) continue;
      Section n(*one, "bus.canopen.nodes." + role);
      CanopenNodeConfig& nc = c.nodes[hal::index(r)];
      n.string("eds", nc.eds);
      for (auto [key, field] :
           {std::pair{"device_type", &nc.device_type}, std::pair{"vendor_id", &nc.vendor_id},
            std::pair{"product_code", &nc.product_code}, std::pair{"revision", &nc.revision}}) {
        int64_t v = 0;
        if (n.integer(key, v, 0, 0xFFFFFFFFLL)) *field = v;
      }
      if (const json* w = n.find_value("sdo")) {
        const std::string key = "bus.canopen.nodes." + role + ".sdo";
        if (!w->is_array())
          throw ConfigError(key, "must be an array of {\"index\", \"sub\", \"value\"}, got " +
                                     common::json_type_name(*w));
        for (std::size_t i = 0; i < w->size(); ++i) {
          Section e((*w)[i], key + "[" + std::to_string(i) + "]");
          CanopenNodeConfig::SdoWrite sw;
          std::string index_text;
          int64_t index = 0;
          if (e.string("index", index_text)) {
            const bool hex = index_text.rfind("0x", 0) == 0 || index_text.rfind("0X", 0) == 0;
            char* end = nullptr;
            const long long v =
                std::strtoll(index_text.c_str() + (hex ? 2 : 0), &end, hex ? 16 : 10);
            if (end == nullptr || *end != '\0' || v < 1 || v > 0xFFFF)
              throw ConfigError(e.name("index"),
                                "\"" + index_text + "\" is not an object index (0x0001..0xFFFF)");
            index = v;
          } else if (!e.integer("index", index, 1, 0xFFFF)) {
            throw ConfigError(e.name("index"), "required (the object to write)");
          }
          sw.index = static_cast<uint16_t>(index);
          if (!e.integer("sub", sw.sub, 0, 255)) throw ConfigError(e.name("sub"), "required");
          if (!e.integer("value", sw.value, INT32_MIN, 0xFFFFFFFFLL))
            throw ConfigError(e.name("value"), "required (an integer of up to 32 bits)");
          e.finish();
          nc.sdo.push_back(sw);
        }
      }
      n.finish();
    }
    ns.finish();
  }
  s.finish();
}
}  // namespace

hal::NodeSet node_roles(const Config& cfg) {
  return hal::rig_nodes(cfg.bus.signals, cfg.rig.lateral);
}

hal::PdoPlan signal_plan(const Config& cfg) {
  auto plan = hal::plan_pdos(cfg.bus.signals, node_roles(cfg));
  if (const auto* e = std::get_if<std::string>(&plan)) throw ConfigError("bus.signals", *e);
  return std::get<hal::PdoPlan>(plan);
}

hal::Gear gear(const Config& cfg) {
  return hal::Gear{cfg.rig.gear_ratio, cfg.rig.gear_efficiency};
}

hal::BusLoad worst_case_bus_load(const Config& cfg) {
  const hal::CycleTraffic t =
      hal::cycle_traffic(signal_plan(cfg), node_roles(cfg), cfg.bus.canopen.heartbeat_producer_ms,
                         cfg.bus.master_heartbeat_ms);
  return hal::bus_load(t, cfg.loop.period_ns, cfg.bus.bitrate_bit_s);
}

std::string describe_bus_load(const Config& cfg) {
  const hal::CycleTraffic t =
      hal::cycle_traffic(signal_plan(cfg), node_roles(cfg), cfg.bus.canopen.heartbeat_producer_ms,
                         cfg.bus.master_heartbeat_ms);
  const hal::BusLoad b = worst_case_bus_load(cfg);
  char text[256];
  std::snprintf(
      text, sizeof text,
      "%.1f %% of the %lld us period at %d bit/s (%d frames, %d bits a cycle at worst; "
      "with the heartbeats' share %.0f us of bus time); shortest period at %.0f %%: %lld us",
      100.0 * b.load, static_cast<long long>(cfg.loop.period_ns / 1000), cfg.bus.bitrate_bit_s,
      t.frames_per_cycle, t.bits_per_cycle, b.bus_time_ns / 1000.0, 100.0 * hal::kMaxBusLoad,
      static_cast<long long>((b.shortest_period_ns + 999) / 1000));
  return text;
}

std::string eds_path(const CanopenConfig& c, std::size_t role) {
  const std::string& p = c.nodes.at(role).eds;
  if (p.empty() || p.front() == '/' || c.base_dir.empty()) return p;
  return (std::filesystem::path(c.base_dir) / p).string();
}

void check_canopen_eds(const Config& cfg) {
  const hal::NodeIds ids = node_ids(cfg);
  for (const hal::NodeRole r : hal::kNodeRoles) {
    const std::string key = "bus.canopen.nodes." + std::string(hal::to_string(r)) + ".eds";
    const std::string path = eds_path(cfg.bus.canopen, hal::index(r));
    if (path.empty()) continue;
    const hal::EdsResult res = hal::load_eds(path, hal::node_id(ids, r));
    if (const auto* e = std::get_if<hal::EdsError>(&res)) throw ConfigError(key, e->describe());
    const hal::Eds& eds = std::get<hal::Eds>(res);
    // The node's PDOs as the map needs them, within the PDOs its EDS has.
    hal::PdoCounts counts = hal::kDefaultPdoCounts;
    counts.tpdos[hal::index(r)] = hal::eds_tpdo_count(eds);
    counts.rpdos[hal::index(r)] = hal::eds_rpdo_count(eds);
    auto plan = hal::plan_pdos(cfg.bus.signals, node_roles(cfg), counts);
    if (const auto* e = std::get_if<std::string>(&plan))
      throw ConfigError("bus.signals", *e + " (" + eds.file + ")");
    if (auto e = hal::check_eds_for_role(eds, r, hal::pdos_of(std::get<hal::PdoPlan>(plan), r),
                                         hal::device_units_of(cfg.bus.signals, r))) {
      throw ConfigError(key, e->describe());
    }
    const auto& writes = cfg.bus.canopen.nodes[hal::index(r)].sdo;
    for (std::size_t i = 0; i < writes.size(); ++i) {
      const auto& w = writes[i];
      const std::string wkey =
          "bus.canopen.nodes." + std::string(hal::to_string(r)) + ".sdo[" + std::to_string(i) + "]";
      const hal::EdsEntry* entry = eds.entry(w.index, w.sub);
      if (entry == nullptr)
        throw ConfigError(wkey, hal::object_text(w.index, w.sub) + " is not in " + eds.file);
      if (!hal::writable(entry->access))
        throw ConfigError(wkey, hal::object_text(w.index, w.sub) + " is not writable (AccessType " +
                                    std::string(hal::to_string(entry->access)) + " in " + eds.file +
                                    ")");
      const auto size = hal::size_of(entry->data_type);
      if (!size || *size > 4)
        throw ConfigError(wkey, hal::object_text(w.index, w.sub) + " is " +
                                    std::string(hal::to_string(entry->data_type)) +
                                    ": only integers of up to 32 bits are written");
      const int bits = static_cast<int>(*size) * 8;
      const bool sgn = hal::is_signed(entry->data_type);
      const int64_t lo = sgn ? -(int64_t{1} << (bits - 1)) : 0;
      const int64_t hi = sgn ? (int64_t{1} << (bits - 1)) - 1 : (int64_t{1} << bits) - 1;
      if (w.value < lo || w.value > hi)
        throw ConfigError(wkey + ".value", std::to_string(w.value) + " does not fit " +
                                               hal::object_text(w.index, w.sub) + " (" +
                                               std::string(hal::to_string(entry->data_type)) +
                                               ": " + std::to_string(lo) + ".." +
                                               std::to_string(hi) + ")");
    }
  }
}

Config parse_config(const json& doc, const ControllerValidator& validate_controller,
                    const std::string& base_dir) {
  Config c;
  Section top(doc, "");
  if (const json* r = top.find_value("rig")) c.rig = read_rig(*r, "rig", base_dir, &c.rig_file);
  const json* signals = nullptr;
  if (const json* j = top.object("bus")) {
    Section s(*j, "bus");
    s.string("interface", c.bus.interface);
    s.integer("drive_node", c.bus.drive_node, 1, 127);
    s.integer("encoder_node", c.bus.encoder_node, 1, 127);
    s.integer("displacement_node", c.bus.displacement_node, 1, 127);
    s.integer("displacement_y_node", c.bus.displacement_y_node, 1, 127);
    s.integer("master_heartbeat_ms", c.bus.master_heartbeat_ms, 0, 65535);
    s.integer("bitrate", c.bus.bitrate_bit_s, 10'000, 1'000'000);
    if (const json* sj = s.object("sim")) parse_sim(*sj, c.bus.sim, base_dir);
    if (const json* cj = s.object("canopen")) parse_canopen(*cj, c.bus.canopen);
    signals = s.find_value("signals");
    s.finish();
  }
  // After the rig: a rig without lateral motion maps no probes by default.
  try {
    c.bus.signals = hal::parse_signal_map(signals, "bus.signals", c.rig.lateral);
  } catch (const hal::SignalMapError& e) {
    throw ConfigError(e.key, e.what_is_wrong);
  }
  if (const json* j = top.object("loop")) {
    Section s(*j, "loop");
    int64_t period_us = c.loop.period_ns / 1000;
    s.integer("period_us", period_us, 100, 1'000'000);
    c.loop.period_ns = period_us * 1000;
    s.number("collect_fraction", c.loop.collect_fraction, 0.05, 0.9);
    s.number("late_start_fraction", c.loop.late_start_fraction, 0.0, 0.9);
    s.boolean("lockstep", c.loop.lockstep);
    s.boolean("start_armed", c.loop.start_armed);
    s.finish();
  }
  if (const json* j = top.object("rt")) {
    Section s(*j, "rt");
    s.integer("fifo_priority", c.rt.fifo_priority, 0, 99);
    s.integer("cpu", c.rt.cpu, -1, 1023);
    s.boolean("lock_memory", c.rt.lock_memory);
    s.finish();
  }
  if (const json* j = top.object("controller")) {
    Section s(*j, "controller");
    s.string("name", c.controller.name);
    if (const json* st = s.object("settings")) {
      for (const auto& [k, v] : st->items()) {
        c.controller.settings.emplace_back(k, setting_text(v, "controller.settings." + k));
      }
    }
    s.finish();
  }
  if (const json* j = top.object("limits")) {
    Section s(*j, "limits");
    if (s.find_value("torque_max_nm") != nullptr)
      throw ConfigError("limits.torque_max_nm",
                        "the torque limit is the rig's: set torque_limit_nm in the rig file "
                        "(\"rig\", docs/rigs.md) instead");
    s.number("stop_ramp_nm_per_s", c.limits.stop_ramp_nm_per_s, 1e-6, 1e9);
    s.number("rho_max_m", c.limits.rho_max_m, 1e-6, 10.0);
    s.finish();
  }
  if (const json* j = top.object("faults")) {
    Section s(*j, "faults");
    s.integer("pdo_missing_cycles", c.faults.pdo_missing_cycles, 1, 100000);
    s.integer("heartbeat_timeout_ms", c.faults.heartbeat_timeout_ms, 1, 600000);
    s.integer("overrun_limit", c.faults.overrun_limit, 1, kMaxInt);
    s.integer("overrun_window_cycles", c.faults.overrun_window_cycles, 1, 4096);
    s.integer("enable_timeout_ms", c.faults.enable_timeout_ms, 1, 600000);
    s.integer("wait_nodes_timeout_ms", c.faults.wait_nodes_timeout_ms, 0, 86'400'000);
    s.integer("stuck_sensor_cycles", c.faults.stuck_sensor_cycles, 0, 100000);
    s.number("stuck_min_speed_rad_s", c.faults.stuck_min_speed_rad_s, 1e-6, 1e3);
    s.finish();
  }
  if (const json* j = top.object("estimator")) {
    Section s(*j, "estimator");
    s.string("velocity_method", c.estimator.velocity_method);
    if (c.estimator.velocity_method != "observer" && c.estimator.velocity_method != "derivative") {
      throw ConfigError(
          "estimator.velocity_method",
          "must be \"observer\" or \"derivative\", got \"" + c.estimator.velocity_method + "\"");
    }
    s.number("velocity_cutoff_hz", c.estimator.velocity_cutoff_hz, 0.01, 1e5);
    s.number("accel_noise_density", c.estimator.accel_noise_density, 1e-9, 1e6);
    s.number("position_noise_m", c.estimator.position_noise_m, 1e-12, 1.0);
    s.finish();
  }
  if (const json* j = top.object("metrics")) {
    Section s(*j, "metrics");
    s.number("settle_s", c.metrics.settle_s, 0.0, 1e6);
    s.number("window_s", c.metrics.window_s, 0.0, 1e7);
    s.finish();
  }
  if (const json* j = top.object("persistence")) {
    Section s(*j, "persistence");
    s.string("state_dir", c.persistence.state_dir);
    s.number("save_interval_s", c.persistence.save_interval_s, 0.0, 1e7);
    s.finish();
  }
  if (const json* j = top.object("status")) {
    Section s(*j, "status");
    s.string("socket", c.status.socket_path);
    s.string("control_group", c.status.control_group);
    s.number("publish_hz", c.status.publish_hz, 0.1, 1000.0);
    s.integer("max_clients", c.status.max_clients, 1, 1024);
    s.finish();
  }
  {
    std::string level = c.log_level;
    top.string("log_level", level);
    static const std::set<std::string> kLevels{"trace", "debug", "info", "warn", "error"};
    if (kLevels.count(level) == 0)
      throw ConfigError("log_level",
                        "must be one of trace, debug, info, warn, error; got '" + level + "'");
    c.log_level = level;
  }
  top.finish();
  c.limits.torque_max_nm = c.rig.torque_limit_nm;
  resolve_rig_limits(c);
  check_config(c, validate_controller);
  return c;
}

void resolve_rig_limits(Config& c) {
  // Paper: 0.1 N m to 0 in 0.1 s; 50 mm against the paper's clearance of 19.5 mm.
  constexpr double kStopRampPerS = 10.0;
  if (std::isnan(c.limits.stop_ramp_nm_per_s))
    c.limits.stop_ramp_nm_per_s = kStopRampPerS * c.rig.torque_limit_nm;
  if (std::isnan(c.limits.rho_max_m)) {
    const rig::Rig paper;
    c.limits.rho_max_m = 0.05 * rig::clearance_m(c.rig) / rig::clearance_m(paper);
  }
}

Config parse_config_text(std::string_view text, const std::string& origin,
                         const ControllerValidator& validate_controller,
                         const std::string& base_dir) {
  json doc;
  if (auto err = common::parse_json_strict(text, doc, /*allow_comments=*/true)) {
    if (err->message == "duplicate key")
      throw ConfigError(err->path, "duplicate key in '" + origin + "' (each key at most once)");
    if (!err->path.empty()) throw ConfigError(err->path, err->message);
    throw ConfigError("", "'" + origin + "' is " + err->message);
  }
  return parse_config(doc, validate_controller, base_dir);
}

Config load_config_file(const std::string& path, const ControllerValidator& validate_controller) {
  std::string text;
  if (auto err = common::read_text_file(path, kMaxConfigBytes, text))
    throw ConfigError("", "config file: " + *err);
  std::string dir = std::filesystem::path(path).parent_path().string();
  if (dir.empty()) dir = ".";
  Config c = parse_config_text(text, path, validate_controller, dir);
  // EDS paths are relative to the config file's directory.
  c.bus.canopen.base_dir = std::filesystem::path(path).parent_path().string();
  if (c.bus.canopen.base_dir.empty()) c.bus.canopen.base_dir = ".";
  check_canopen_eds(c);
  return c;
}

namespace {
json sim_json(const SimConfig& sim) {
  json params = json::object();
  for (const auto& [k, v] : sim.params) params[k] = v;
  json sensors = json::object();
  for (const auto& [k, v] : sim.sensors) sensors[k] = v;
  json out = {{"mode", sim.lockstep ? "lockstep" : "realtime"},
              {"hold_until_enabled", sim.hold_until_enabled},
              {"seed", sim.seed},
              {"realtime_step_us", sim.realtime_step_us},
              {"params", params},
              {"sensors", sensors}};
  if (sim.rig) out["rig"] = rig::to_json(*sim.rig);
  if (sim.x0) out["x0"] = *sim.x0;
  if (sim.drive_rated_torque_nm > 0.0) out["drive_rated_torque_nm"] = sim.drive_rated_torque_nm;
  return out;
}
json canopen_json(const CanopenConfig& c) {
  json nodes = json::object();
  for (const hal::NodeRole r : hal::kNodeRoles) {
    const CanopenNodeConfig& n = c.nodes[hal::index(r)];
    json one = json::object();
    if (!n.eds.empty()) one["eds"] = n.eds;
    if (n.device_type) one["device_type"] = *n.device_type;
    if (n.vendor_id) one["vendor_id"] = *n.vendor_id;
    if (n.product_code) one["product_code"] = *n.product_code;
    if (n.revision) one["revision"] = *n.revision;
    if (!n.sdo.empty()) {
      json w = json::array();
      for (const auto& x : n.sdo)
        w.push_back({{"index", hal::hex_text(x.index, 4)}, {"sub", x.sub}, {"value", x.value}});
      one["sdo"] = w;
    }
    if (!one.empty()) nodes[std::string(hal::to_string(r))] = one;
  }
  return {{"boot", c.boot},
          {"sdo_timeout_ms", c.sdo_timeout_ms},
          {"boot_timeout_ms", c.boot_timeout_ms},
          {"boot_retry_ms", c.boot_retry_ms},
          {"heartbeat_producer_ms", c.heartbeat_producer_ms},
          {"heartbeat_consumer_ms", c.heartbeat_consumer_ms},
          {"nodes", nodes}};
}
}  // namespace

json to_json(const Config& in) {
  Config c = in;  // the limits the rig decides, as numbers (a Config built in code has them open)
  resolve_rig_limits(c);
  json settings = json::object();
  for (const auto& [k, v] : c.controller.settings) settings[k] = setting_json(v);
  json out = json{
      {"rig", rig::to_json(c.rig)},
      {"bus",
       {{"interface", c.bus.interface},
        {"drive_node", c.bus.drive_node},
        {"encoder_node", c.bus.encoder_node},
        {"displacement_node", c.bus.displacement_node},
        {"displacement_y_node", c.bus.displacement_y_node},
        {"master_heartbeat_ms", c.bus.master_heartbeat_ms},
        {"bitrate", c.bus.bitrate_bit_s},
        {"sim", sim_json(c.bus.sim)},
        {"canopen", canopen_json(c.bus.canopen)}}},
      {"loop",
       {{"period_us", c.loop.period_ns / 1000},
        {"collect_fraction", c.loop.collect_fraction},
        {"late_start_fraction", c.loop.late_start_fraction},
        {"lockstep", c.loop.lockstep},
        {"start_armed", c.loop.start_armed}}},
      {"rt",
       {{"fifo_priority", c.rt.fifo_priority},
        {"cpu", c.rt.cpu},
        {"lock_memory", c.rt.lock_memory}}},
      {"controller", {{"name", c.controller.name}, {"settings", settings}}},
      {"limits",
       {{"stop_ramp_nm_per_s", c.limits.stop_ramp_nm_per_s}, {"rho_max_m", c.limits.rho_max_m}}},
      {"faults",
       {{"pdo_missing_cycles", c.faults.pdo_missing_cycles},
        {"heartbeat_timeout_ms", c.faults.heartbeat_timeout_ms},
        {"overrun_limit", c.faults.overrun_limit},
        {"overrun_window_cycles", c.faults.overrun_window_cycles},
        {"enable_timeout_ms", c.faults.enable_timeout_ms},
        {"wait_nodes_timeout_ms", c.faults.wait_nodes_timeout_ms},
        {"stuck_sensor_cycles", c.faults.stuck_sensor_cycles},
        {"stuck_min_speed_rad_s", c.faults.stuck_min_speed_rad_s}}},
      {"estimator",
       {{"velocity_method", c.estimator.velocity_method},
        {"velocity_cutoff_hz", c.estimator.velocity_cutoff_hz},
        {"accel_noise_density", c.estimator.accel_noise_density},
        {"position_noise_m", c.estimator.position_noise_m}}},
      {"persistence",
       {{"state_dir", c.persistence.state_dir},
        {"save_interval_s", c.persistence.save_interval_s}}},
      {"status",
       {{"socket", c.status.socket_path},
        {"control_group", c.status.control_group},
        {"publish_hz", c.status.publish_hz},
        {"max_clients", c.status.max_clients}}},
      {"metrics", {{"settle_s", c.metrics.settle_s}, {"window_s", c.metrics.window_s}}},
      {"log_level", c.log_level},
  };
  return out;
}

}  // namespace rigdrive::daemon
