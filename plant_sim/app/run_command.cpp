// rigdrive-sim run: the plant simulator on the CAN bus. The plant advances in real time, or with
// --lockstep by exactly one period per SYNC (deterministic). At each SYNC the emulated nodes
// answer with sensor TPDOs sampled from the true state; the torque the drive holds is applied
// over the following interval (zero-order hold). --csv records the truth the sensors saw.
#include <signal.h>

#include <algorithm>
#include <fstream>
#include <iomanip>
#include <iostream>

#include "commands.hpp"
#include "rigdrive/hal/protocol.hpp"
#include "rigdrive/hal/socketcan_bus.hpp"
#include "rigdrive/plant/nodes/faults.hpp"
#include "rigdrive/plant/nodes/rig_nodes.hpp"
#include "rigdrive/plant/plant.hpp"
#include "rigdrive/plant/runner.hpp"
#include "run_config.hpp"

namespace rigdrive::plant::app {

namespace {

namespace hal = rigdrive::hal;

nodes::PlantSample sample_of(const State& x) {
  return nodes::sample_from_state(x[kRho], x[kTheta], x[kPhi], x[kAlpha], x[4 + kTheta],
                                  x[4 + kAlpha]);
}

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

class Simulator {
 public:
  Simulator(const RunConfig& cfg, hal::CanBus& bus, std::ostream* csv)
      : cfg_(cfg), bus_(bus), csv_(csv), plant_(cfg.params, cfg.x0), nodes_(cfg.nodes, bus) {
    disturbance_.constant_nm = cfg.initial_disturbance_nm;
    faults_ = cfg.faults;
    std::stable_sort(faults_.begin(), faults_.end(),
                     [](const auto& a, const auto& b) { return a.at_s < b.at_s; });
  }

  // Returns the exit code.
  int run(ControlSocket& control, const StopSignals& signals, std::ostream& out,
          std::ostream& err) {
    const int64_t start = hal::monotonic_now_ns();
    nodes_.power_on(start);
    int64_t next_step = start + cfg_.realtime_step_ns;
    while (!stop_) {
      const int64_t now0 = hal::monotonic_now_ns();
      int64_t deadline = std::min(nodes_.next_poll_ns(), now0 + 20'000'000);
      if (!cfg_.lockstep) deadline = std::min(deadline, next_step);
      hal::CanFrame frame;
      const hal::ReceiveResult r = bus_.receive(frame, deadline);
      const int64_t now = hal::monotonic_now_ns();
      if (r == hal::ReceiveResult::error) {
        err << "rigdrive-sim run: bus receive failed: "
            << hal::describe_can_errno(bus_.last_error()) << '\n';
        return 1;
      }
      // Real time: the plant clock starts at the first SYNC (the rig waits for its master).
      if (!cfg_.lockstep && synced_ &&
          !advance_to(static_cast<double>(now - sync0_ns_) * 1e-9, err)) {
        return 1;
      }
      if (r == hal::ReceiveResult::frame) {
        const auto ev = nodes_.on_frame(frame, now);
        if (ev == nodes::RigNodes::Event::sync && !on_sync(now, err)) return 1;
      }
      if (!cfg_.lockstep && now >= next_step) {
        next_step += cfg_.realtime_step_ns;
        if (next_step <= now) {
          ++late_steps_;  // fell behind real time: count, resynchronise
          next_step = now + cfg_.realtime_step_ns;
        }
      }
      nodes_.poll(now);
      control.service([&](const std::string& line) { return control_command(line, now); });
      if (signals.pending()) {
        signals.consume();
        stop_ = true;
      }
      if (cfg_.duration_s > 0 && plant_.time_s() >= cfg_.duration_s - 1e-12) stop_ = true;
    }
    flush_row();
    const auto& s = nodes_.stats();
    out << "t_s " << plant_.time_s() << "\nsyncs " << s.syncs << "\ntpdos_sent " << s.tpdos_sent
        << "\nrpdos " << s.rpdos << "\nnmt_commands " << s.nmt_commands << "\nrejected_frames "
        << s.rejected_frames << "\nframes_dropped_by_fault " << s.frames_dropped_by_fault
        << "\nsend_failures " << s.send_failures << "\nlate_steps " << late_steps_
        << "\ndrive_state " << hal::cia402::to_string(nodes_.drive().state()) << '\n';
    return 0;
  }

 private:
  // Real time: integrate up to t_s with the torque currently applied.
  bool advance_to(double t_s, std::ostream& err) {
    const double dt = t_s - plant_.time_s();
    if (dt <= 0) return true;
    return advance(dt, err);
  }

  bool advance(double dt_s, std::ostream& err) {
    plant_.set_disturbance_torque(disturbance_.torque_at(plant_.time_s()));
    const Status st = plant_.advance(dt_s, nodes_.applied_torque_nm());
    if (!st.ok) {
      err << "rigdrive-sim run: simulation stopped at t=" << plant_.time_s() << " s: " << st.message
          << '\n';
      return false;
    }
    return true;
  }

  bool on_sync(int64_t now, std::ostream& err) {
    if (cfg_.lockstep) {
      if (synced_) {
        flush_row();
        if (!advance(static_cast<double>(cfg_.period_ns) * 1e-9, err)) return false;
      }
      synced_ = true;
    } else {
      if (!synced_) sync0_ns_ = now;
      synced_ = true;
      flush_row();
    }
    while (next_fault_ < faults_.size() && faults_[next_fault_].at_s <= plant_.time_s() + 1e-12) {
      nodes::apply_fault(faults_[next_fault_].command, nodes_, disturbance_, bus_, now,
                         plant_.time_s());
      ++next_fault_;
    }
    nodes_.answer_sync(sample_of(plant_.state()), now);
    pending_ = Sample{plant_.time_s(), plant_.state(), 0.0, plant_.contact()};
    has_pending_ = true;
    return true;
  }

  // The CSV row of the last SYNC: its state and the torque held after it.
  void flush_row() {
    if (!has_pending_ || csv_ == nullptr) return;
    pending_.u_nm = nodes_.applied_torque_nm();
    write_csv_row(*csv_, pending_);
    has_pending_ = false;
  }

  std::string control_command(const std::string& line, int64_t now) {
    nodes::FaultCommand c;
    if (auto e = nodes::parse_fault_command(line, c)) return "error: " + *e;
    return nodes::apply_fault(c, nodes_, disturbance_, bus_, now, plant_.time_s());
  }

  const RunConfig& cfg_;
  hal::CanBus& bus_;
  std::ostream* csv_;
  Plant plant_;
  nodes::RigNodes nodes_;
  nodes::Disturbance disturbance_;
  std::vector<nodes::TimedFault> faults_;
  std::size_t next_fault_ = 0;
  bool synced_ = false;
  int64_t sync0_ns_ = 0;
  bool stop_ = false;
  bool has_pending_ = false;
  Sample pending_;
  uint64_t late_steps_ = 0;
};

}  // namespace

int run_command(Args args, std::ostream& out, std::ostream& err) {
  for (const auto& a : args) {
    if (a == "--help" || a == "-h") {
      run_usage(out);
      return 0;
    }
  }
  RunConfig cfg;
  if (auto e = parse_run_args(args, cfg)) {
    err << "rigdrive-sim run: " << *e << '\n';
    run_usage(err);
    return 2;
  }
  std::ofstream csv;
  if (!cfg.csv_path.empty()) {
    csv.open(cfg.csv_path);
    if (!csv) {
      err << "rigdrive-sim run: cannot open --csv file '" << cfg.csv_path << "'\n";
      return 2;
    }
    csv << std::setprecision(15) << csv_header() << '\n';
  }
  hal::SocketCanOptions o;
  o.interface = cfg.interface;
  uint32_t ids[16];
  o.accept_ids.assign(ids, ids + hal::nodes_receive_ids(cfg.nodes.ids, ids));
  std::string bus_error;
  auto bus = hal::SocketCanBus::open(o, &bus_error);
  if (!bus) {
    err << "rigdrive-sim run: cannot open the CAN bus: " << bus_error << '\n';
    return 2;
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
      << (cfg.lockstep ? "lock-step " + std::to_string(cfg.period_ns / 1000) + " us per SYNC"
                       : std::string("real time"))
      << std::endl;
  const StopSignals signals;
  Simulator sim(cfg, *bus, csv.is_open() ? &csv : nullptr);
  const int rc = sim.run(control, signals, out, err);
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
