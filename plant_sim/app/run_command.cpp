// rigdrive-sim run: the plant simulator on the CAN bus (the loop itself is BusSimulator in
// rigdrive/plant/bus_sim.hpp, shared with rigdrived's embedded bus). The plant advances in real
// time, or with --lockstep by exactly one period per SYNC (deterministic). --csv records the
// truth the sensors saw.
#include <signal.h>

#include <algorithm>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>

#include "commands.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/transport/socketcan_bus.hpp"
#include "rigdrive/plant/nodes/faults.hpp"
#include "rigdrive/plant/nodes/rig_nodes.hpp"
#include "rigdrive/plant/plant.hpp"
#include "rigdrive/plant/runner.hpp"
#include "run_config.hpp"

namespace rigdrive::plant::app {

namespace {

namespace hal = rigdrive::hal;

// SIGINT/SIGTERM are blocked and polled (no handler, no global flag).
class StopSignals {
 public:
  StopSignals() {
    sigemptyset(&set_);
    sigaddset(&set_, SIGINT);
    sigaddset(&set_, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &set_, &old_);
  }
  ~StopSignals() { pthread_sigmask(SIG_SETMASK, &old_, nullptr); }
  bool pending() const {
    sigset_t p;
    sigpending(&p);
    return sigismember(&p, SIGINT) == 1 || sigismember(&p, SIGTERM) == 1;
  }
  void consume() const {
    const timespec zero{0, 0};
    while (sigtimedwait(&set_, nullptr, &zero) > 0) {
    }
  }

 private:
  sigset_t set_{};
  sigset_t old_{};
};

}  // namespace

int run_command(Args args, std::ostream& out, std::ostream& err) {
  if (asks_for_help(args)) {
    run_usage(out);
    return 0;
  }
  RunConfig cfg;
  if (auto e = parse_run_args(args, cfg)) return usage_error("run", *e, &run_usage, err);
  if (auto e = load_canopen_eds(cfg)) return usage_error("run", *e, &run_usage, err);
  std::ofstream csv;
  if (!cfg.csv_path.empty() && !open_csv(csv, cfg.csv_path, 15, "run", err)) return 2;
  hal::SocketCanOptions o;
  o.interface = cfg.interface;
  uint32_t ids[16];
  o.accept_ids.assign(ids, ids + hal::nodes_receive_ids(cfg.nodes.ids, ids));
  if (cfg.nodes.eds) {  // CANopen slaves: their SDO requests too
    for (const hal::NodeRole r : hal::kNodeRoles) {
      o.accept_ids.push_back(hal::cob_sdo_rx(hal::node_id(cfg.nodes.ids, r)));
    }
  }
  std::string bus_error;
  auto bus = hal::SocketCanBus::open(o, &bus_error);
  if (!bus) {
    err << "rigdrive-sim run: cannot open the CAN bus: " << bus_error << '\n';
    return 2;
  }
  std::unique_ptr<hal::SocketCanBus> shaft;
  if (!cfg.shaft_interface.empty()) {
    hal::SocketCanOptions so;
    so.interface = cfg.shaft_interface;
    so.accept_ids = {nodes::kShaftTorqueId};
    shaft = hal::SocketCanBus::open(so, &bus_error);
    if (!shaft) {
      err << "rigdrive-sim run: cannot open the shaft bus (--external-drive/--external-encoder): "
          << bus_error << '\n';
      return 2;
    }
  }
  ControlSocket control;
  if (!cfg.control_path.empty()) {
    if (auto e = control.open(cfg.control_path)) {
      err << "rigdrive-sim run: " << *e << '\n';
      return 2;
    }
  }
  out << "rigdrive-sim run: drive 0x" << std::hex << int{cfg.nodes.ids.drive} << ", encoder 0x"
      << int{cfg.nodes.ids.encoder} << ", displacement 0x" << int{cfg.nodes.ids.displacement}
      << std::dec << " on " << cfg.interface << ", "
      << (cfg.fixed_layout               ? std::string("fixed PDO layout")
          : !cfg.devices_config.empty()  ? "CANopen slaves of " + cfg.devices_config
          : !cfg.canopen_eds_dir.empty() ? "CANopen slaves from " + cfg.canopen_eds_dir
                                         : std::string("CANopen slaves (built-in EDS)"))
      << ", "
      << (cfg.lockstep ? "lock-step " + std::to_string(cfg.period_ns / 1000) + " us per SYNC"
                       : std::string("real time"))
      << (cfg.nodes.external_drive ? ", drive external" : "")
      << (cfg.nodes.external_encoder ? ", encoder external" : "")
      << (shaft ? " (shaft bus " + cfg.shaft_interface + ")" : std::string()) << std::endl;
  const StopSignals signals;
  BusSimulator sim(cfg, *bus, csv.is_open() ? &csv : nullptr, shaft.get());
  const Status st = sim.run([&](int64_t now) {
    control.service([&](const std::string& line) { return sim.control_command(line, now); });
    if (signals.pending()) {
      signals.consume();
      return false;
    }
    return true;
  });
  int rc = 0;
  if (!st.ok) {
    err << "rigdrive-sim run: " << st.message << '\n';
    rc = 1;
  } else {
    sim.print_summary(out);
  }
  if (csv.is_open()) {
    csv.flush();
    if (!csv.good()) {
      err << "rigdrive-sim run: error writing '" << cfg.csv_path << "'\n";
      return 1;
    }
  }
  return rc;
}

}  // namespace rigdrive::plant::app
