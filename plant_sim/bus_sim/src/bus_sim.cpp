#include "rigdrive/plant/bus_sim.hpp"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <cmath>
#include <ostream>
#include <sstream>

#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/transport/inproc_bus.hpp"
#include "rigdrive/hal/transport/socketcan_bus.hpp"

namespace rigdrive::plant {

namespace {
nodes::PlantSample sample_of(const State& x) {
  return nodes::sample_from_state(x[kRho], x[kTheta], x[kPhi], x[kAlpha], x[kThetaDot],
                                  x[kAlphaDot]);
}
}  // namespace

std::optional<std::string> validate(const BusSimConfig& c) {
  if (auto e = validate(c.params)) return "plant parameters: " + *e;
  if (auto e = nodes::validate(c.nodes); !e.empty()) return std::string("nodes: ") + std::string(e);
  if (!(c.x0[kRho] >= 0.0)) return std::string("x0: rho (first value) must be >= 0");
  if (c.params.polar() && !(c.x0[kRho] > 0.0))
    return std::string("x0: rho (first value) must be > 0 in the polar model");
  for (int i = 0; i < 8; ++i) {
    if (!std::isfinite(c.x0[i])) return std::string("x0: values must be finite");
  }
  if (c.period_ns <= 0 || c.realtime_step_ns <= 0) return std::string("periods must be > 0");
  return std::nullopt;
}

std::optional<std::string> set_sensor(nodes::SensorConfig& s, std::string_view name, double value) {
  auto range = [&](double lo, double hi, bool integer) -> std::optional<std::string> {
    if (!std::isfinite(value) || value < lo || value > hi ||
        (integer && value != std::floor(value))) {
      std::ostringstream m;
      m << value << " is not " << (integer ? "an integer " : "a number ") << "in " << lo << ".."
        << hi;
      return m.str();
    }
    return std::nullopt;
  };
  std::optional<std::string> e;
  if (name == "encoder_counts_per_rev") {
    if (!(e = range(1, 1 << 20, true))) s.encoder_counts_per_rev = static_cast<int64_t>(value);
  } else if (name == "displacement_resolution_m") {
    if (!(e = range(1e-9, 1e-3, false))) s.displacement_resolution_m = value;
  } else if (name == "angle_noise_rad") {
    if (!(e = range(0, 1, false))) s.angle_noise_rad = value;
  } else if (name == "rate_noise_rad_s") {
    if (!(e = range(0, 10, false))) s.rate_noise_rad_s = value;
  } else if (name == "displacement_noise_m") {
    if (!(e = range(0, 1e-2, false))) s.displacement_noise_m = value;
  } else if (name == "delay_periods") {
    if (!(e = range(0, nodes::kMaxDelayPeriods, true))) s.delay_periods = static_cast<int>(value);
  } else {
    return std::string(
        "unknown sensor setting (known: encoder_counts_per_rev, displacement_resolution_m, "
        "angle_noise_rad, "
        "rate_noise_rad_s, displacement_noise_m, delay_periods)");
  }
  return e;
}

BusSimulator::BusSimulator(const BusSimConfig& cfg, hal::CanBus& bus, std::ostream* csv,
                           hal::CanBus* shaft)
    : cfg_(cfg),
      bus_(bus),
      csv_(csv),
      plant_(cfg.params, cfg.x0),
      nodes_(cfg.nodes, bus),
      holding_(cfg.hold_until_enabled),
      shaft_(shaft) {
  disturbance_.constant_nm = cfg.initial_disturbance_nm;
  faults_ = cfg.faults;
  std::stable_sort(faults_.begin(), faults_.end(),
                   [](const auto& a, const auto& b) { return a.at_s < b.at_s; });
  param_changes_ = cfg.param_changes;
  std::stable_sort(param_changes_.begin(), param_changes_.end(),
                   [](const auto& a, const auto& b) { return a.t_s < b.t_s; });
}

Status BusSimulator::run(const Hook& hook) {
  const int64_t start = hal::monotonic_now_ns();
  nodes_.power_on(start);
  int64_t next_step = start + cfg_.realtime_step_ns;
  status_ = Status{};
  while (!stop_.load(std::memory_order_acquire)) {
    const int64_t now0 = hal::monotonic_now_ns();
    int64_t deadline = std::min(nodes_.next_poll_ns(), now0 + 20'000'000);
    if (!cfg_.lockstep) deadline = std::min(deadline, next_step);
    hal::CanFrame frame;
    const hal::ReceiveResult r = bus_.receive(frame, deadline);
    const int64_t now = hal::monotonic_now_ns();
    if (r == hal::ReceiveResult::error) {
      status_ = Status::error("bus receive failed: " + hal::describe_can_errno(bus_.last_error()));
      break;
    }
    // The external drive's torque frames queued so far act before this rig frame (in lock-step
    // the torque it applied after SYNC k is queued before SYNC k+1 arrives).
    if (!drain_shaft()) break;
    // Real time: the plant clock starts at the first SYNC (the rig waits for its master), or
    // with hold_until_enabled at the first SYNC that finds the drive enabled.
    if (!cfg_.lockstep && synced_ && !holding_ &&
        !advance_to(static_cast<double>(now - sync0_ns_) * 1e-9)) {
      break;
    }
    if (r == hal::ReceiveResult::frame) {
      const auto ev = nodes_.on_frame(frame, now);
      if (ev == nodes::RigNodes::Event::sync && !on_sync(now)) break;
    }
    if (!cfg_.lockstep && now >= next_step) {
      next_step += cfg_.realtime_step_ns;
      if (next_step <= now) {
        ++late_steps_;  // fell behind real time: count, resynchronise
        next_step = now + cfg_.realtime_step_ns;
      }
    }
    nodes_.poll(now);
    if (hook && !hook(now)) break;
    if (cfg_.duration_s > 0 && plant_.time_s() >= cfg_.duration_s - 1e-12) break;
  }
  flush_row();
  return status_;
}

bool BusSimulator::drain_shaft() {
  if (shaft_ == nullptr) return true;
  hal::CanFrame f;
  while (true) {
    const hal::ReceiveResult r = shaft_->receive(f, 0);  // a deadline in the past polls once
    if (r == hal::ReceiveResult::timeout) return true;
    if (r == hal::ReceiveResult::error) {
      status_ = Status::error("shaft bus receive failed: " +
                              hal::describe_can_errno(shaft_->last_error()));
      return false;
    }
    if (const auto t = nodes::decode_shaft_torque(f)) {
      nodes_.set_external_torque(*t);
      ++shaft_frames_;
    } else {
      ++shaft_rejected_;
    }
  }
}

bool BusSimulator::advance_to(double t_s) {
  const double dt = t_s - plant_.time_s();
  if (dt <= 0) return true;
  return advance(dt);
}

bool BusSimulator::advance(double dt_s) {
  plant_.set_disturbance_torque(disturbance_.torque_at(plant_.time_s()));
  const Status st = plant_.advance(dt_s, nodes_.applied_torque_nm());
  if (!st.ok) {
    status_ = Status::error("simulation stopped at t=" + std::to_string(plant_.time_s()) +
                            " s: " + st.message);
    return false;
  }
  return true;
}

bool BusSimulator::on_sync(int64_t now) {
  const bool was_holding = holding_;
  if (holding_ && nodes_.drive_enabled()) {
    // Control starts on this SYNC's sample: the rig is still exactly at x0.
    holding_ = false;
  }
  if (cfg_.lockstep) {
    // One period per SYNC; a SYNC counter that jumps (the master skipped periods it was too late
    // for) advances as many periods, with the torque held, as a real rig would have moved.
    const uint8_t counter = nodes_.last_sync_counter();
    int64_t periods = 1;
    if (counter != 0 && last_counter_ != 0) {
      periods = (counter - last_counter_ + hal::kSyncCounterMax) % hal::kSyncCounterMax;
      if (periods == 0) periods = 1;
    }
    last_counter_ = counter;
    if (synced_) {
      flush_row();
      skipped_periods_ += static_cast<uint64_t>(periods - 1);
      if (!was_holding && !advance(static_cast<double>(periods * cfg_.period_ns) * 1e-9))
        return false;
    }
    synced_ = true;
  } else {
    if (!synced_ || was_holding) sync0_ns_ = now;
    synced_ = true;
    flush_row();
  }
  apply_due_changes(now);
  nodes_.answer_sync(sample_of(plant_.state()), now);
  if (shaft_ != nullptr) {
    const int64_t cpr = cfg_.nodes.sensors.encoder_counts_per_rev;
    const State& x = plant_.state();
    // Not sent: the external device reports its last sample again.
    if (cfg_.nodes.external_drive &&
        shaft_->send(nodes::encode_shaft_state(nodes::quantise_angle_counts(x[kAlpha], cpr),
                                               nodes::quantise_rate_counts(x[kAlphaDot], cpr))) !=
            hal::SendResult::ok)
      ++shaft_send_failures_;
    if (cfg_.nodes.external_encoder &&
        shaft_->send(nodes::encode_shaft_state(nodes::quantise_angle_counts(x[kTheta], cpr),
                                               nodes::quantise_rate_counts(x[kThetaDot], cpr),
                                               nodes::kStatorStateId)) != hal::SendResult::ok)
      ++shaft_send_failures_;
  }
  pending_ = Sample{plant_.time_s(), plant_.state(), 0.0, plant_.contact(), plant_.bit_torque_nm()};
  has_pending_ = true;
  return true;
}

void BusSimulator::flush_row() {
  if (!has_pending_ || csv_ == nullptr) return;
  pending_.u_nm = nodes_.applied_torque_nm();
  write_csv_row(*csv_, pending_);
  has_pending_ = false;
}

void BusSimulator::apply_due_changes(int64_t now) {
  while (next_fault_ < faults_.size() && faults_[next_fault_].at_s <= plant_.time_s() + 1e-12) {
    nodes::apply_fault(faults_[next_fault_].command, nodes_, disturbance_, bus_, now,
                       plant_.time_s());
    ++next_fault_;
  }
  // As offline: at the start of the first period that begins at or after t (half a period of
  // slack for a t on a period boundary), so a scenario steps at the same sample on the bus.
  const double slack_s = 0.5 * static_cast<double>(cfg_.period_ns) * 1e-9;
  while (next_param_change_ < param_changes_.size() &&
         param_changes_[next_param_change_].t_s <= plant_.time_s() + slack_s) {
    const TimedParam& p = param_changes_[next_param_change_++];
    // Checked when parsed (parse_timed_param), so a failure here is a model invariant.
    if (auto e = plant_.set_param_now(p.name, p.value)) {
      status_ = Status::error("set-at " + p.name + ": " + *e);
      request_stop();
    }
  }
}

std::string BusSimulator::control_command(const std::string& line, int64_t now_ns) {
  if (line.starts_with("set ")) {
    const std::string_view assignment = std::string_view(line).substr(4);
    TimedParam p;
    const std::string timed = "0:" + std::string(assignment);
    if (auto e = parse_timed_param(timed, plant_.params(), p)) return "error: set: " + *e;
    if (auto e = plant_.set_param_now(p.name, p.value)) return "error: set: " + *e;
    return "ok set " + p.name + "=" + std::to_string(p.value) +
           " at t=" + std::to_string(plant_.time_s());
  }
  nodes::FaultCommand c;
  if (auto e = nodes::parse_fault_command(line, c)) return "error: " + *e;
  return nodes::apply_fault(c, nodes_, disturbance_, bus_, now_ns, plant_.time_s());
}

void BusSimulator::print_summary(std::ostream& out) const {
  const auto& s = nodes_.stats();
  out << "t_s " << plant_.time_s() << "\nsyncs " << s.syncs << "\ntpdos_sent " << s.tpdos_sent
      << "\nrpdos " << s.rpdos << "\nnmt_commands " << s.nmt_commands << "\nrejected_frames "
      << s.rejected_frames << "\nframes_dropped_by_fault " << s.frames_dropped_by_fault
      << "\nsend_failures " << s.send_failures << "\nlate_steps " << late_steps_
      << "\nskipped_periods " << skipped_periods_;
  if (cfg_.nodes.external_drive || cfg_.nodes.external_encoder)
    out << "\nshaft_send_failures " << shaft_send_failures_;
  if (cfg_.nodes.external_encoder) out << "\nencoder external";
  if (cfg_.nodes.external_drive) {
    out << "\nshaft_torque_frames " << shaft_frames_ << "\nshaft_rejected " << shaft_rejected_
        << "\ndrive external";
  } else {
    out << "\ndrive_state " << hal::cia402::to_string(nodes_.drive().state());
  }
  out << '\n';
}

// ---- EmbeddedRig ----

EmbeddedRig::EmbeddedRig(const BusSimConfig& cfg) : cfg_(cfg) {
  hal::InProcessBus::Options o;
  o.lockstep = cfg.lockstep;
  bus_ = std::make_unique<hal::InProcessBus>(o);
  // In lock-step the drive's torque RPDO and the master's heartbeat need no answer before the
  // next SYNC, which the simulator takes after them anyway (the same rig time, the same torque):
  // they wait for that SYNC instead of waking the simulator, two context switches fewer per
  // period (docs/performance.md §2).
  if (cfg.lockstep) {
    bus_->nodes().set_lazy_ids(
        {hal::cob_rpdo1(cfg.nodes.ids.drive), hal::cob_heartbeat(cfg.nodes.ids.master)});
  }
  sim_ = std::make_unique<BusSimulator>(cfg_, bus_->nodes());
}

EmbeddedRig::~EmbeddedRig() {
  stop();
}

hal::CanBus& EmbeddedRig::master_bus() noexcept {
  return bus_->master();
}

EmbeddedRig::PlacementResult EmbeddedRig::start(const Placement& placement) {
  PlacementResult applied;
  if (thread_.joinable()) return applied;
  thread_ = std::thread([this] {
    Status st;
    try {
      st = sim_->run();
    } catch (const std::exception& e) {
      st = Status::error(std::string("simulator thread: ") + e.what());
    }
    // From here on nobody answers: the master's lock-step waits must end at once.
    bus_->nodes().close();
    if (!st.ok) {
      error_ = st.message;
      failed_.store(true, std::memory_order_release);
    }
  });
  // Placed from here so the caller knows the outcome; the thread's first moments (the nodes'
  // boot-up) may still run unplaced, which only the start-up sees.
  const pthread_t handle = thread_.native_handle();
  (void)pthread_setname_np(handle, "rd-sim");  // top -H, /proc/PID/task/*/comm
  if (placement.cpu >= 0 && placement.cpu < CPU_SETSIZE) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<std::size_t>(placement.cpu), &set);
    applied.cpu_applied = pthread_setaffinity_np(handle, sizeof set, &set) == 0;
  }
  if (placement.fifo_priority > 0) {
    sched_param sp{};
    sp.sched_priority = placement.fifo_priority;
    applied.fifo_applied = pthread_setschedparam(handle, SCHED_FIFO, &sp) == 0;
  }
  return applied;
}

void EmbeddedRig::stop() noexcept {
  if (!thread_.joinable()) return;
  sim_->request_stop();
  bus_->nodes().close();  // also wakes the simulator from its receive()
  thread_.join();
}

std::string EmbeddedRig::error() const {
  return failed() ? error_ : std::string();
}

}  // namespace rigdrive::plant
