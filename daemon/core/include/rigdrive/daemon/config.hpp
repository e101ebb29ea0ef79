// rigdrived configuration: one JSON file, validated completely before anything touches the bus.
// Every problem is reported as one ConfigError naming the key (dotted path) and what is wrong.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "rigdrive/common/rig.hpp"
#include "rigdrive/daemon/rt_settings.hpp"
#include "rigdrive/hal/codec/bus_budget.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"
#include "rigdrive/hal/codec/signal_map.hpp"

namespace rigdrive::daemon {

// bus.sim: the embedded simulator bus (bus.interface = "sim"; rigdrived links the plant for it,
// this library only carries the settings). Plant parameter and sensor names are checked by
// rigdrived against the plant library (SimValidator).
struct SimConfig {
  bool lockstep = true;  // "mode": "lockstep" (one period of rig time per SYNC) or "realtime"
  // The simulated rig ("rig": a rig file's path or an inline rig, as the top-level "rig"); none:
  // the controller's rig. "params" change it on top.
  std::optional<rig::Rig> rig;
  // Initial state; none: the simulated rig's (at rest, rho at its reference).
  std::optional<std::array<double, 8>> x0;
  bool hold_until_enabled = true;  // rig held at x0 until the drive is first enabled
  int64_t seed = 1;                // sensor noise / frame drop seed
  int realtime_step_us = 1000;     // realtime: plant integration tick
  // With bus.canopen.boot: the simulated drive rated for this torque (its 0x6076, so that the
  // boot reads a drive big enough for the rig); 0: the drive EDS's own.
  double drive_rated_torque_nm = 0.0;
  std::vector<std::pair<std::string, double>> params;   // plant parameter NAME -> value
  std::vector<std::pair<std::string, double>> sensors;  // sensor setting NAME -> value
};

// bus.canopen: the nodes as CANopen devices booted by SDO from their EDS
// (hal/master/node_boot.hpp). boot = false keeps the fixed-PDO-layout start (the nodes must already
// send the rig layout).
struct CanopenNodeConfig {
  std::string eds;  // path, relative to the config file's directory ("" = none)
  // Expected identity (0x1000, 0x1018 sub 1..3); nullopt = not checked.
  std::optional<int64_t> device_type, vendor_id, product_code, revision;
  // bus.canopen.nodes.ROLE.sdo: objects written at every boot of the node, after the remap and
  // before the checks that read them (a drive's 0x6072 max torque, ...), in the order given.
  // The size is the object's type in the node's EDS (check_canopen_eds checks it is writable
  // and the value fits).
  struct SdoWrite {
    uint16_t index = 0;
    uint8_t sub = 0;
    int64_t value = 0;
  };
  std::vector<SdoWrite> sdo;
};
struct CanopenConfig {
  bool boot = false;
  int sdo_timeout_ms = 100;
  int boot_timeout_ms = 2000;
  // A node whose boot failed is booted again this long after the failure (CiA 302: the master
  // keeps trying a missing or wrong slave), also when it sends no boot-up. 0 = only on boot-up.
  int boot_retry_ms = 5000;
  int heartbeat_producer_ms = 100;  // written to each node's 0x1017
  int heartbeat_consumer_ms = 0;    // each node's 0x1016 entry for our heartbeat (0 = none)
  std::array<CanopenNodeConfig, hal::kNodeRoleCount> nodes;  // by hal::NodeRole index
  std::string base_dir;  // the config file's directory (not in the JSON)
};

struct BusConfig {
  std::string interface = "can0";
  int drive_node = 0x10;
  int encoder_node = 0x20;
  int displacement_node = 0x30;
  // The y probe's node where the probes are two devices (bus.signals displacement "*-pair").
  int displacement_y_node = 0x31;
  int master_heartbeat_ms = 100;  // our own heartbeat producer time (0 = off)
  int bitrate_bit_s = 1'000'000;  // the bus's bit rate: the worst-case bus time of a cycle
  // bus.signals: each quantity the loop reads or writes as a node's object (signal_map.hpp).
  hal::SignalMap signals = hal::rigdrive_signal_map();
  SimConfig sim;
  CanopenConfig canopen;
};

inline constexpr const char* kSimInterface = "sim";

struct LoopConfig {
  int64_t period_ns = 1'000'000;  // loop.period_us, converted once here
  [[nodiscard]] double period_s() const noexcept { return static_cast<double>(period_ns) * 1e-9; }
  // Sensor PDOs are collected until this fraction of the period after the SYNC; what has not
  // arrived by then counts as missing for this cycle.
  double collect_fraction = 0.5;
  // An overrun that passes the next deadline by less than this fraction of the period runs that
  // cycle at once, late; by more, the passed deadlines are skipped. 0 = always skip.
  double late_start_fraction = 0.5;
  // Only against a simulator in lock-step (its rig time is the SYNC count): no period is ever
  // skipped and the sensor PDOs are waited for, so a run is the same whatever the scheduling.
  bool lockstep = false;
  bool start_armed = false;
};

struct ControllerConfig {
  std::string name = "afhinf-nominal";  // the recommended law (docs/control.md)
  // NAME=VALUE pairs in key order (JSON objects are unordered), handed to control::apply_setting
  // (values as text).
  std::vector<std::pair<std::string, std::string>> settings;
};

struct LimitsConfig {
  // Last clamp before the RPDO, independent of the controller: the rig's torque_limit_nm (one
  // name for one limit; the key limits.torque_max_nm is refused and says so).
  double torque_max_nm = 0.1;
  // SIGTERM/SIGINT: torque ramps to 0 at this rate. Default from the rig (NaN until parsed):
  // the whole torque limit in 0.1 s (1.0 N m/s on the paper's rig).
  double stop_ramp_nm_per_s = std::numeric_limits<double>::quiet_NaN();
  // A displacement beyond this is a sensor fault. Default from the rig: the paper's 50 mm scaled
  // with the rig's clearance (D - d) / 2 (2.56 clearances).
  double rho_max_m = std::numeric_limits<double>::quiet_NaN();
};

struct FaultConfig {
  int pdo_missing_cycles = 5;        // consecutive cycles without a sensor PDO -> fault
  int heartbeat_timeout_ms = 500;    // no heartbeat from a node for this long -> fault
  int overrun_limit = 50;            // more missed periods than this ...
  int overrun_window_cycles = 1000;  // ... within this many cycles -> fault
  int enable_timeout_ms = 2000;      // CiA 402 enable sequence must finish in this time
  int wait_nodes_timeout_ms = 0;     // 0 = wait for the nodes forever (no fault)
  // A sensor reading bit-identical for this many fresh samples while the rig turns is stuck
  // (plausibility.hpp); 0 = off.
  int stuck_sensor_cycles = 100;
  double stuck_min_speed_rad_s = 0.05;  // |velocity| that counts as turning for that check
};

struct EstimatorConfig {
  std::string velocity_method = "observer";  // observer (Kalman) | derivative (filtered)
  double velocity_cutoff_hz = 30.0;  // derivative: first-order filter on the differenced rho, phi
  double accel_noise_density = 0.1;  // observer: unmodelled acceleration [m/s^2/sqrt(Hz)]
  double position_noise_m = 1e-6;    // observer: probe noise
};

struct PersistenceConfig {
  std::string state_dir = "/var/lib/rigdrive";
  double save_interval_s = 60.0;  // 0 = only at shutdown and on `save`
};

struct StatusConfig {
  std::string socket_path = "/run/rigdrive/rigdrive.sock";
  std::string control_group = "rigdrive";
  double publish_hz = 50.0;  // snapshot rate from the RT thread to the status thread
  int max_clients = 32;      // status socket clients at once; more are refused
};

// Run metrics (the offline closed loop's names), measured from the moment control starts.
struct MetricsConfig {
  double settle_s = 2.0;  // speed errors count from this time after control started
  double window_s = 0.0;  // metrics cover this long a stretch of control, then freeze; 0 = all
};

struct Config {
  // "rig": the rig file (a path relative to the config file's folder) or an inline rig object
  // (docs/rigs.md); the controller designs from it and the limits are its. Default: the paper's.
  rig::Rig rig;
  std::string rig_file;  // the path as given ("" = inline or default)
  BusConfig bus;
  LoopConfig loop;
  RtConfig rt;
  ControllerConfig controller;
  LimitsConfig limits;
  FaultConfig faults;
  EstimatorConfig estimator;
  PersistenceConfig persistence;
  StatusConfig status;
  MetricsConfig metrics;
  std::string log_level = "info";
};

// Control characters (and so NUL, which would cut what() short) from a file's keys and values
// are shown as \xNN in messages (found by fuzzing: a key with \u0000 hid the problem).
inline std::string printable(std::string_view text) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  out.reserve(text.size());
  for (const char ch : text) {
    const auto u = static_cast<unsigned char>(ch);
    if (u < 0x20 || u == 0x7f) {
      out += "\\x";
      out += kHex[u >> 4];
      out += kHex[u & 0xf];
    } else {
      out += ch;
    }
  }
  return out;
}

// One configuration problem. key is the dotted path ("loop.period_us"), or "" for the file;
// what() is "key: problem" with control characters escaped.
class ConfigError : public std::runtime_error {
 public:
  ConfigError(std::string key, const std::string& problem)
      : std::runtime_error(printable(key.empty() ? problem : key + ": " + problem)),
        key_(std::move(key)) {}
  [[nodiscard]] const std::string& key() const noexcept { return key_; }

 private:
  std::string key_;
};

// Checks the controller part (name + settings) in the context of the whole config; returns an
// error text (e.g. "P fails the Riccati inequality (38)") or nullopt. Supplied by rigdrived
// (control library); tests can pass their own.
using ControllerValidator = std::function<std::optional<std::string>(const Config&)>;

// Parses and validates a JSON document. Missing keys keep their defaults; unknown keys, wrong
// types and out-of-range values throw ConfigError.
// base_dir: the folder a relative "rig" path is read from ("" = the working directory).
Config parse_config(const nlohmann::json& doc, const ControllerValidator& validate_controller = {},
                    const std::string& base_dir = {});
// Parses the text of a config file (origin names it in messages): strict JSON (comments allowed,
// duplicate keys rejected naming the key, numbers beyond a double rejected naming the key), then
// parse_config. Throws only ConfigError (and std::bad_alloc).
Config parse_config_text(std::string_view text, const std::string& origin,
                         const ControllerValidator& validate_controller = {},
                         const std::string& base_dir = {});
// A config file larger than this is refused (it cannot be a config file).
inline constexpr std::size_t kMaxConfigBytes = 1 << 20;
// Reads FILE (ConfigError with key "" naming the file on I/O or JSON syntax errors).
Config load_config_file(const std::string& path,
                        const ControllerValidator& validate_controller = {});
// Structural checks across sections (called by parse_config, and again after CLI overrides).
void check_config(const Config& cfg, const ControllerValidator& validate_controller = {});

// The limits left to the rig (NaN): limits.stop_ramp_nm_per_s and rho_max_m from the rig's
// torque limit and clearance. parse_config calls it.
void resolve_rig_limits(Config& cfg);

// The rig's node roles: all three, or no displacement node on a rig with lateral: false.
hal::NodeSet node_roles(const Config& cfg);
// The signal map's PDO plan with the default number of PDOs per node (check_config refuses a map
// without one; check_canopen_eds plans again with each EDS's own count).
hal::PdoPlan signal_plan(const Config& cfg);
// The rig's gearbox (rig file gear_ratio, gear_efficiency).
hal::Gear gear(const Config& cfg);

// The worst-case bus time of one loop cycle at bus.bitrate (hal/codec/bus_budget.hpp): SYNC,
// the PDOs of the rig's nodes, the heartbeats' share. check_config refuses a load above
// hal::kMaxBusLoad on a CAN interface (not the embedded simulator bus, which has no bit rate).
hal::BusLoad worst_case_bus_load(const Config& cfg);
std::string describe_bus_load(const Config& cfg);  // "66.3 % of the 1000 us period at ..."

// The EDS path of a node, resolved against the config file's directory.
std::string eds_path(const CanopenConfig& c, std::size_t role);
// Loads and checks the EDS files named in bus.canopen.nodes (every object the boot and the loop
// need present, of the right type and access, PDO-mappable where mapped). Throws ConfigError
// with key bus.canopen.nodes.ROLE.eds and a message naming the file, the line and the object.
// load_config_file calls it when any EDS is named.
void check_canopen_eds(const Config& cfg);

// The effective configuration as JSON, in the file's own schema (parse_config(to_json(c)) == c).
nlohmann::json to_json(const Config& cfg);

}  // namespace rigdrive::daemon
