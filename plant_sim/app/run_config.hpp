// rigdrive-sim run: configuration (command line + JSON file) and the control socket.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "commands.hpp"
#include "rigdrive/common/unix_listener.hpp"
#include "rigdrive/plant/bus_sim.hpp"
#include "rigdrive/plant/dynamics.hpp"
#include "rigdrive/plant/nodes/faults.hpp"
#include "rigdrive/plant/nodes/rig_nodes.hpp"
#include "rigdrive/plant/params.hpp"

namespace rigdrive::plant::app {

// The bus simulator's settings (rigdrive/plant/bus_sim.hpp) plus what only the process has.
struct RunConfig : BusSimConfig {
  bool rig_given = false;  // --rig: the scenario's own rig is not used
  std::string interface;   // --bus or bus.interface
  std::string csv_path;
  std::string control_path;  // run-time fault socket (empty = none)
  // --canopen-eds DIR: the nodes are CANopen slaves from DIR/rig_{drive,encoder,displacement}.eds
  // (loaded by load_canopen_eds once the node ids are known).
  std::string canopen_eds_dir;
  // --devices FILE: a rigdrived config; the nodes are the devices it describes (its bus.signals
  // map, the EDS files of its bus.canopen.nodes) as CANopen slaves (load_canopen_eds).
  std::string devices_config;
  // --fixed-layout: the nodes send the project's fixed PDO layout from power-on (no SDO, no
  // boot). Without it, and without --canopen-eds or --devices, they are CANopen slaves from the
  // built-in EDS of the shipped nodes (builtin_eds.hpp).
  bool fixed_layout = false;
  // --drive-rated-torque-nm: the emulated drive's 0x6076 (0: the EDS's own); CANopen slaves only.
  double drive_rated_torque_nm = 0.0;
  // --external-drive IFACE: the drive is another device on the rig bus; its motor shaft frames
  // (rig_nodes.hpp kShaftTorqueId/kShaftStateId) go over IFACE. Empty: the simulator's own drive.
  std::string shaft_interface;
};

// Loads the nodes' EDS into cfg.nodes.eds: the files of --canopen-eds or --devices, else the
// built-in ones; nothing with --fixed-layout. The error names the option, file, line and object.
std::optional<std::string> load_canopen_eds(RunConfig& cfg);

// Parses the arguments after "run" (the config file first, then the options over it).
// Returns an error naming the option / key and what is wrong.
std::optional<std::string> parse_run_args(Args args, RunConfig& cfg);
// Applies a JSON config file's contents (strict: unknown keys are errors).
std::optional<std::string> apply_config_json(const std::string& text, RunConfig& cfg);
void run_usage(std::ostream& os);

// Non-blocking Unix stream server: one command per line, one reply line each.
class ControlSocket {
 public:
  ControlSocket() = default;
  ~ControlSocket();
  ControlSocket(const ControlSocket&) = delete;
  ControlSocket& operator=(const ControlSocket&) = delete;
  std::optional<std::string> open(const std::string& path);
  // Accepts clients, reads complete lines, calls handle(line) and writes back its reply.
  void service(const std::function<std::string(const std::string&)>& handle);

 private:
  struct Client {
    int fd;
    std::string in;
  };
  common::UnixListener listener_;
  std::vector<Client> clients_;
};

}  // namespace rigdrive::plant::app
