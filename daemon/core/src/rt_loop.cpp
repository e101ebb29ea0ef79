#include "rigdrive/daemon/rt_loop.hpp"

#include <time.h>

#include <algorithm>
#include <cerrno>
#include <cmath>

#include "rigdrive/common/state_index.hpp"

namespace rigdrive::daemon {

namespace {
int64_t monotonic_now(void*) {
  return hal::monotonic_now_ns();
}

void monotonic_sleep_until(void*, int64_t t_ns) {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(t_ns / 1'000'000'000);
  ts.tv_nsec = static_cast<long>(t_ns % 1'000'000'000);
  // Absolute deadline: a signal (EINTR) just sleeps again to the same point in time.
  while (::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

bool finite8(const std::array<double, 8>& v) noexcept {
  return std::all_of(v.begin(), v.end(), [](double d) { return std::isfinite(d); });
}

template <typename Vec>
std::array<double, 8> to_array(const Vec& v) noexcept {
  std::array<double, 8> a{};
  for (int i = 0; i < 8; ++i) a[static_cast<std::size_t>(i)] = v(i);
  return a;
}
}  // namespace

RtLoop::RtLoop(const RtLoopParams& p, hal::CanBus& bus, control::Controller& controller,
               LoopClock clock)
    : period_ns_(p.period_ns),
      collect_ns_(p.collect_ns),
      late_start_ns_(p.late_start_ns),
      lockstep_(p.lockstep),
      lockstep_collect_ns_(p.lockstep_collect_ns),
      bus_bitrate_bit_s_(p.bus_bitrate_bit_s),
      pdo_missing_cycles_(p.pdo_missing_cycles),
      overrun_limit_(p.overrun_limit),
      torque_max_nm_(p.torque_max_nm),
      ref_rho_m_(p.ref_rho_m),
      stop_ramp_nm_per_cycle_(p.stop_ramp_nm_per_cycle),
      rho_max_m_(p.rho_max_m),
      publish_every_(p.publish_every),
      rt_cfg_(p.rt),
      period_s_(static_cast<double>(p.period_ns) * 1e-9),
      settle_s_(p.settle_s),
      limit_from_s_(p.limit_from_s),
      window_cycles_(p.window_cycles),
      ctl_(controller),
      clock_(clock),
      master_({p.ids,
               p.nodes,
               p.torque_scale,
               p.signals,
               {p.heartbeat_timeout_ns, p.heartbeat_timeout_ns, p.heartbeat_timeout_ns,
                p.heartbeat_timeout_ns},
               p.master_heartbeat_ns},
              bus, {this, &RtLoop::master_now, &RtLoop::on_master_event}),
      est_(p.estimator),
      plausibility_(p.plausibility),
      safety_(p.safety),
      overrun_window_(p.overrun_window_cycles, 0) {
  timing_.lockstep = lockstep_;
  if (clock_.now_ns == nullptr) clock_.now_ns = &monotonic_now;
  if (clock_.sleep_until == nullptr) clock_.sleep_until = &monotonic_sleep_until;
  const auto n = static_cast<std::size_t>(controller.theta_shape().size());
  keep_f_.resize(n);
  keep_g_.resize(n);
  theta_f_out_.resize(n);
  theta_g_out_.resize(n);
}

const char* command_name(CommandKind k) noexcept {
  switch (k) {
    case CommandKind::arm:
      return "arm";
    case CommandKind::disarm:
      return "disarm";
    case CommandKind::reset:
      return "reset";
    case CommandKind::stop:
      return "stop";
  }
  return "?";
}

int64_t RtLoop::now() const noexcept {
  return clock_.now_ns(clock_.ctx);
}

void RtLoop::push_event(const LoopEvent& e) noexcept {
  if (!events_.try_push(e)) ++events_dropped_;
}

int64_t RtLoop::master_now(void* self) noexcept {
  return static_cast<const RtLoop*>(self)->now();
}

void RtLoop::on_master_event(void* self, const hal::MasterEvent& e) noexcept {
  // Indexed by hal::MasterEventKind; the payload (a, b) means the same in both.
  static constexpr LoopEventKind kKind[] = {LoopEventKind::boot_up, LoopEventKind::emcy,
                                            LoopEventKind::send_failed,
                                            LoopEventKind::receive_error};
  static_assert(static_cast<int>(hal::MasterEventKind::receive_error) == 3);
  static_cast<RtLoop*>(self)->push_event(
      {kKind[static_cast<std::size_t>(e.kind)], e.t_ns, e.a, e.b, 0});
}

// The drive's status, and each other sensor node of the rig, fresh this cycle.
bool RtLoop::sensors_fresh() const noexcept {
  const hal::NodeSet n = master_.present();
  return master_.drive().signals().status_fresh &&
         (!n.has(hal::NodeRole::encoder) || master_.encoder().signals().fresh) &&
         (!n.has(hal::NodeRole::displacement) || master_.displacement().signals().fresh);
}

std::array<NodeHealth, kNodeCount> RtLoop::node_health() const noexcept {
  std::array<NodeHealth, kNodeCount> out{};
  for (const hal::NodeRole r : hal::kNodeRoles) {
    static_cast<hal::NodeStatus&>(out[hal::index(r)]) = master_.node(r);
    static_cast<SampleSupervision&>(out[hal::index(r)]) = supervision_[hal::index(r)];
  }
  return out;
}

FaultMask RtLoop::detect_faults(int64_t t_ns) noexcept {
  FaultMask f = 0;
  (void)master_.update_health(t_ns);
  // The probes as two nodes share one sample: fresh once both axes are in.
  const bool present[kNodeCount] = {
      master_.drive().signals().status_fresh, master_.encoder().signals().fresh,
      master_.displacement().signals().fresh, master_.displacement().signals().fresh};
  for (int i = 0; i < kNodeCount; ++i) {
    const hal::NodeRole role = hal::kNodeRoles[static_cast<std::size_t>(i)];
    if (!master_.present().has(role)) continue;
    SampleSupervision& n = supervision_[static_cast<std::size_t>(i)];
    const hal::NodeStatus& node = master_.node(role);
    if (present[i]) {
      n.missing_run = 0;
    } else {
      ++n.missing_run;
      ++n.missing_total;
    }
    n.missing_run_max = std::max(n.missing_run_max, n.missing_run);
    if (n.missing_run >= pdo_missing_cycles_) f |= kFaultPdoMissing;
    n.unchanged_run = plausibility_.unchanged_run(i);
    n.stuck = (plausibility_.stuck_mask() >> i) & 1u;
    if (!node.alive) f |= kFaultHeartbeat;
    if (node.nmt_state != static_cast<uint8_t>(hal::NmtState::operational)) f |= kFaultNodeState;
  }
  if (master_.drive().signals().faulted()) f |= kFaultDriveStatus;
  if (master_.emcy_active()) f |= kFaultEmcy;
  if (master_.bus_state() == hal::BusState::bus_off) f |= kFaultBusOff;
  if (!finite8(est_.state())) f |= kFaultNonFinite;
  // A measured radius only: during a gap the estimator extrapolates (a stalled loop saw its
  // prediction drift past the limit), and the gap itself is pdo_missing's to bound.
  if (est_.valid() && est_.displacement_age() == 0 && est_.state()[state::kRho] > rho_max_m_)
    f |= kFaultSensorRange;
  if (overrun_sum_ > overrun_limit_) f |= kFaultOverruns;
  // A node whose (re)boot by SDO has not succeeded runs with its own defaults: not ours.
  if (!master_.all_booted()) f |= kFaultNodeState;
  if (plausibility_.stuck_mask() != 0) f |= kFaultSensorStuck;
  return f;
}

// An overrun whose next deadline is still run, late: no period is missed (the overrun window
// counts missed periods), but the cycle did end after the next deadline.
void RtLoop::account_late_start() noexcept {
  timing_.overruns.store(timing_.overruns.load(std::memory_order_relaxed) + 1,
                         std::memory_order_relaxed);
  timing_.late_starts.store(timing_.late_starts.load(std::memory_order_relaxed) + 1,
                            std::memory_order_relaxed);
}

void RtLoop::account_missed(int64_t missed) noexcept {
  if (overrun_window_.empty()) return;
  const auto m = static_cast<uint16_t>(std::min<int64_t>(missed, 0xFFFF));
  overrun_sum_ -= overrun_window_[overrun_pos_];
  overrun_window_[overrun_pos_] = m;
  overrun_sum_ += m;
  overrun_pos_ = (overrun_pos_ + 1) % overrun_window_.size();
  if (missed > 0) {
    timing_.overruns.store(timing_.overruns.load(std::memory_order_relaxed) + 1,
                           std::memory_order_relaxed);
    timing_.missed_periods.store(
        timing_.missed_periods.load(std::memory_order_relaxed) + static_cast<uint64_t>(missed),
        std::memory_order_relaxed);
  }
}

void RtLoop::prepare_controller(int64_t t_ns) noexcept {
  // A fresh run starts the controller's time and reference at 0 and from the present angle,
  // but keeps what it learned: Θ is saved, the controller reset, Θ put back.
  const auto f = ctl_.theta_f();
  const auto g = ctl_.theta_g();
  const bool keep = f.size() == keep_f_.size() && g.size() == keep_g_.size() && !f.empty() &&
                    ctl_.theta_in_bound();
  if (keep) {
    std::copy(f.begin(), f.end(), keep_f_.begin());
    std::copy(g.begin(), g.end(), keep_g_.begin());
  }
  ctl_.reset();
  if (keep) {
    (void)ctl_.set_theta_f(keep_f_);
    (void)ctl_.set_theta_g(keep_g_);
  }
  run_t0_ns_ = t_ns;
  angle_offset_ = est_.state()[state::kTheta];
  // Fresh run metrics.
  snap_.running_cycles = 0;
  snap_.metrics_complete = false;
  snap_.control = common::ControlStats{settle_s_, limit_from_s_, torque_max_nm_};
  snap_.radial = common::RadialStats{ref_rho_m_};
  snap_.bit_speed = common::BitSpeedStats{};
  snap_.metrics_theta_f_norm = ctl_.theta_f_norm();
  snap_.metrics_theta_g_norm = ctl_.theta_g_norm();
}

control::ControlOutput RtLoop::step_controller(const std::array<double, 8>& x, int64_t deadline_ns,
                                               FaultMask& faults) noexcept {
  control::ControlInput in;
  in.t_s = static_cast<double>(deadline_ns - run_t0_ns_) * 1e-9;
  for (int i = 0; i < 8; ++i) in.x(i) = x[static_cast<std::size_t>(i)];
  in.x(state::kTheta) -= angle_offset_;  // θ and α relative to where the run started
  in.x(state::kAlpha) -= angle_offset_;
  const control::ControlOutput out = ctl_.step(in);
  if (out.fault != control::Fault::none || !std::isfinite(out.torque_nm)) faults |= kFaultNonFinite;
  if (!ctl_.theta_in_bound()) faults |= kFaultThetaBound;
  return out;
}

void RtLoop::accumulate_metrics(const control::ControlOutput& out, double u,
                                const std::array<double, 8>& x) noexcept {
  // k: index of this control step in the run (0 = the step at controller time 0).
  const uint64_t k = snap_.running_cycles++;
  const bool in_window = window_cycles_ == 0 || k < window_cycles_;
  if (in_window) {
    const double t_s = static_cast<double>(k) * period_s_;
    snap_.radial.add(x[state::kRho]);
    snap_.control.add(t_s, k > 0 ? period_s_ : 0.0, u, out.e(state::kThetaDot),
                      out.e(state::kAlphaDot), out.fault != control::Fault::none);
    if (t_s >= settle_s_) snap_.bit_speed.add(x[state::kThetaDot], u);
    snap_.metrics_theta_f_norm = ctl_.theta_f_norm();
    snap_.metrics_theta_g_norm = ctl_.theta_g_norm();
  } else if (!snap_.metrics_complete) {
    // The state after the window's last period (the offline run samples it too), then freeze.
    snap_.radial.add(x[state::kRho]);
    snap_.metrics_complete = true;
  }
}

void RtLoop::on_enter(State from, State to, int64_t t_ns) noexcept {
  push_event({LoopEventKind::state_changed, t_ns, static_cast<uint32_t>(from),
              static_cast<uint32_t>(to), safety_.latched()});
  if (to == State::fault) {
    snap_.fault_t_ns = t_ns;
    snap_.fault_after_cycles = static_cast<int64_t>(cycle_) - last_complete_cycle_;
    snap_.fault_nodes = node_health();
  }
  if (to == State::enabling) master_.clear_emcy();  // stale EMCYs from before the (re)start
  if (to == State::running) {
    prepare_controller(t_ns);
    for (auto& n : supervision_) n.missing_run_max = n.missing_run;  // gaps of this run
  }
  if (from == State::fault && to == State::wait_nodes) {
    for (auto& n : supervision_) n.missing_run = n.missing_run_max = 0;
    plausibility_.reset();
    master_.clear_emcy();
    // A Θ that left its bound is not worth keeping: start from the configured values.
    if (!ctl_.theta_in_bound()) ctl_.reset();
  }
}

void RtLoop::serve_theta_request() noexcept {
  const uint64_t req = theta_req_.load(std::memory_order_acquire);
  if (req == theta_done_.load(std::memory_order_relaxed)) return;
  const auto f = ctl_.theta_f();
  const auto g = ctl_.theta_g();
  if (f.size() == theta_f_out_.size()) std::copy(f.begin(), f.end(), theta_f_out_.begin());
  if (g.size() == theta_g_out_.size()) std::copy(g.begin(), g.end(), theta_g_out_.begin());
  theta_done_.store(req, std::memory_order_release);
}

bool RtLoop::copy_theta(std::vector<double>& f_out, std::vector<double>& g_out,
                        int64_t timeout_ns) noexcept {
  if (!running_.load(std::memory_order_acquire)) {
    const auto f = ctl_.theta_f();
    const auto g = ctl_.theta_g();
    f_out.assign(f.begin(), f.end());
    g_out.assign(g.begin(), g.end());
    return true;
  }
  const uint64_t req = theta_req_.load(std::memory_order_relaxed) + 1;
  theta_req_.store(req, std::memory_order_release);
  const int64_t until = hal::monotonic_now_ns() + timeout_ns;
  while (theta_done_.load(std::memory_order_acquire) != req) {
    if (!running_.load(std::memory_order_acquire)) {
      // The loop ended meanwhile: the controller is ours now.
      const auto f = ctl_.theta_f();
      const auto g = ctl_.theta_g();
      f_out.assign(f.begin(), f.end());
      g_out.assign(g.begin(), g.end());
      return true;
    }
    if (hal::monotonic_now_ns() > until) return false;
    timespec ts{0, 200'000};
    ::nanosleep(&ts, nullptr);
  }
  f_out.assign(theta_f_out_.begin(), theta_f_out_.end());
  g_out.assign(theta_g_out_.begin(), theta_g_out_.end());
  return true;
}

void RtLoop::publish(int64_t t_ns) noexcept {
  snap_.cycle = cycle_;
  snap_.t_ns = t_ns;
  snap_.state = safety_.state();
  snap_.armed = safety_.armed();
  snap_.latched = safety_.latched();
  snap_.first_cause = safety_.first_cause();
  snap_.torque_nm = torque_nm_;
  snap_.torque_raw_nm = torque_raw_nm_;
  snap_.saturated = saturated_;
  snap_.controller_fault = controller_fault_;
  snap_.theta_f_norm = ctl_.theta_f_norm();
  snap_.theta_g_norm = ctl_.theta_g_norm();
  snap_.theta_in_bound = ctl_.theta_in_bound();
  const hal::DriveSignals& drive = master_.drive().signals();
  snap_.statusword = drive.statusword;
  snap_.controlword = master_.drive().controlword();
  const auto st = drive.state();
  snap_.drive_state = st ? static_cast<uint8_t>(*st) : 0xFF;
  snap_.drive_torque_actual_nm = drive.torque_actual_nm;
  snap_.nodes = node_health();
  snap_.estimator = est_.counters();
  snap_.bus = master_.bus_counters();
  snap_.bus_state = master_.bus_state();
  snap_.decode = master_.decode_counters();
  snap_.send_failures = master_.send_failures();
  snap_.receive_errors = master_.receive_errors();
  snap_.events_dropped = events_dropped_;
  snap_.stale_pdos = master_.stale_pdos();
  const uint64_t frames = snap_.bus.frames_in + snap_.bus.frames_out;
  const uint64_t bits = master_.wire_bits();
  if (traffic_t_ns_ != 0 && t_ns > traffic_t_ns_) {
    const double dt_s = static_cast<double>(t_ns - traffic_t_ns_) * 1e-9;
    snap_.bus_frames_per_s = static_cast<double>(frames - traffic_frames_) / dt_s;
    if (bus_bitrate_bit_s_ > 0)
      snap_.bus_load = static_cast<double>(bits - traffic_bits_) / (dt_s * bus_bitrate_bit_s_);
  }
  traffic_t_ns_ = t_ns;
  traffic_frames_ = frames;
  traffic_bits_ = bits;
  snap_.overrun_window_missed = overrun_sum_;
  snapshot_.store(snap_);
}

// What one cycle carries from phase to phase (on the RT thread's stack).
struct RtLoop::Cycle {
  int64_t deadline_ns = 0;
  bool got_cmd = false;  // commands taken this cycle, the last one's sequence number and kind
  uint64_t last_seq = 0;
  CommandKind last_kind = CommandKind::arm;
  int64_t samples_ns = 0;     // when collect() ended
  std::array<double, 8> x{};  // the estimate
  control::ControlOutput out{};
  bool stepped = false;            // the controller stepped this cycle
  bool first_step_failed = false;  // the step of the cycle entering RUNNING faulted
  SafetyOutputs so;
  CommandReply ack = CommandReply::accepted;
  double torque_nm = 0.0;  // what goes out in the RPDO
};

// 1. Operator commands (edges for this cycle).
void RtLoop::take_commands(Cycle& c) noexcept {
  cmd_arm_ = cmd_disarm_ = cmd_reset_ = cmd_stop_ = false;
  for (int i = 0; i < 4; ++i) {
    const auto cmd = commands_.try_pop();
    if (!cmd) break;
    c.got_cmd = true;
    c.last_seq = cmd->seq;
    c.last_kind = cmd->kind;
    switch (cmd->kind) {
      case CommandKind::arm:
        cmd_arm_ = true;
        break;
      case CommandKind::disarm:
        cmd_disarm_ = true;
        break;
      case CommandKind::reset:
        cmd_reset_ = true;
        break;
      case CommandKind::stop:
        cmd_stop_ = true;
        break;
    }
  }
}

// 2. SYNC, then our heartbeat when due.
void RtLoop::send_sync(int64_t deadline_ns) noexcept {
  // The counter (1..240) is the period index on the deadline grid: it jumps when periods were
  // skipped, so a lock-step simulator knows how much rig time passed.
  const int64_t grid_index = (deadline_ns - snap_.start_ns) / period_ns_;
  master_.send_sync(static_cast<uint8_t>(grid_index % hal::kSyncCounterMax + 1), deadline_ns);
}

// 3. Collect until every sensor PDO is in or the collection deadline passes.
void RtLoop::collect(Cycle& c) noexcept {
  // The window opens with the SYNC actually sent, so a cycle that starts late (see
  // next_deadline) still gives the nodes their time, but it closes by the next deadline.
  int64_t collect_until = std::min(master_.sync_t_ns() + collect_ns_, c.deadline_ns + period_ns_);
  // Lock-step: while the drive is controlled, this SYNC's samples are waited for (the simulator
  // may be starved); before, the nodes may not be sending PDOs yet and the window is the usual.
  const State s = safety_.state();
  if (lockstep_ && (s == State::running || s == State::stopping))
    collect_until = master_.sync_t_ns() + lockstep_collect_ns_;
  (void)master_.read(collect_until, c.deadline_ns);
  c.samples_ns = now();
}

// 4. Estimate.
void RtLoop::estimate(Cycle& c) noexcept {
  const hal::DriveSignals& drive = master_.drive().signals();
  const hal::EncoderSignals& enc = master_.encoder().signals();
  const hal::DisplacementSignals& disp = master_.displacement().signals();
  estimator::SensorSample s;
  if (disp.fresh) s.displacement_xy_m = std::array<double, 2>{disp.x_m, disp.y_m};
  if (enc.fresh) s.encoder_pos_vel = std::array<double, 2>{enc.angle_rad, enc.rate_rad_s};
  // The velocity is the drive's latest (TPDO2), which may be a cycle older than the position.
  if (drive.status_fresh)
    s.drive_pos_vel = std::array<double, 2>{drive.position_rad, drive.velocity_rad_s};
  c.x = est_.update(s, c.deadline_ns);
  (void)plausibility_.update(s.drive_pos_vel ? &*s.drive_pos_vel : nullptr,
                             s.encoder_pos_vel ? &*s.encoder_pos_vel : nullptr,
                             s.displacement_xy_m ? &*s.displacement_xy_m : nullptr);
  if (sensors_fresh()) last_complete_cycle_ = static_cast<int64_t>(cycle_);
}

// 5. Faults. In RUNNING the controller steps first so that its own faults (non-finite,
//    Θ out of bound) stop the drive in this same cycle.
// 6. Safety state machine.
void RtLoop::supervise(Cycle& c) noexcept {
  const int64_t deadline_ns = c.deadline_ns;
  FaultMask faults = detect_faults(deadline_ns) | carried_faults_;
  carried_faults_ = 0;
  if (safety_.state() == State::running && est_.valid()) {
    c.out = step_controller(c.x, deadline_ns, faults);
    c.stepped = true;
  }

  SafetyInputs si;
  si.now_ns = deadline_ns;
  si.all_heartbeats = std::all_of(
      hal::kNodeRoles.begin(), hal::kNodeRoles.end(),
      [this](hal::NodeRole r) { return !master_.present().has(r) || master_.node(r).alive; });
  // A node not (re)booted by SDO keeps the loop in WAIT_NODES.
  si.all_heartbeats = si.all_heartbeats && master_.all_booted();
  const hal::DriveSignals& drive = master_.drive().signals();
  si.all_pdos = sensors_fresh();
  si.drive = drive.state();
  si.faults = faults;
  si.torque_ramp_done = torque_nm_ == 0.0;
  si.cmd_arm = cmd_arm_;
  si.cmd_disarm = cmd_disarm_;
  si.cmd_reset = cmd_reset_;
  si.cmd_stop = cmd_stop_;
  const State before = safety_.state();
  c.so = safety_.step(si);
  const SafetyOutputs& so = c.so;
  if (so.entered) on_enter(before, so.state, deadline_ns);
  // The cycle that enters RUNNING takes the first control step (controller time 0) on this
  // cycle's sample: control starts from the state the sensors saw at this SYNC. Its faults are
  // checked here (torque 0 this cycle) and reach the state machine in the next cycle.
  if (so.entered && so.state == State::running && so.apply_control && est_.valid()) {
    FaultMask f = 0;
    c.out = step_controller(c.x, deadline_ns, f);
    c.stepped = true;
    if (f != 0) {
      carried_faults_ = f;
      c.first_step_failed = true;
    }
  }
  // Every command is accepted except a reset the state machine refused.
  c.ack = so.reset_reply == CommandReply::none ? CommandReply::accepted : so.reset_reply;
}

// NMT start when the state machine asks for it, repeated while ENABLING a node that is not
// operational (the master's retry, hal::Master::maintain_nmt).
void RtLoop::start_nodes(const Cycle& c) noexcept {
  master_.maintain_nmt(c.so.nmt_start_all, c.so.state == State::enabling, cycle_, c.deadline_ns);
}

// 7. Torque.
void RtLoop::choose_torque(Cycle& c) noexcept {
  const SafetyOutputs& so = c.so;
  const control::ControlOutput& out = c.out;
  double torque = 0.0;
  if (so.apply_control && c.stepped && !c.first_step_failed) {
    torque = out.torque_nm;
    torque_raw_nm_ = out.torque_raw_nm;
    saturated_ = out.saturated;
    snap_.x_r = to_array(out.x_r);
    snap_.e = to_array(out.e);
  } else if (so.ramp_torque) {
    const double step = stop_ramp_nm_per_cycle_;
    torque = torque_nm_ > 0.0 ? std::max(0.0, torque_nm_ - step) : std::min(0.0, torque_nm_ + step);
    torque_raw_nm_ = torque;
  } else {
    torque_raw_nm_ = 0.0;
    saturated_ = false;
  }
  controller_fault_ = static_cast<uint8_t>(out.fault);
  // Last line of defence, independent of the controller's own limits.
  if (!std::isfinite(torque)) torque = 0.0;
  torque = std::clamp(torque, -torque_max_nm_, torque_max_nm_);
  torque_nm_ = torque;
  c.torque_nm = torque;
  if (so.apply_control && c.stepped) accumulate_metrics(out, torque, c.x);
}

// 8. Drive RPDO.
void RtLoop::send_drive_rpdo(const Cycle& c) noexcept {
  if (!c.so.send_rpdo) return;
  master_.write(c.so.drive_goal, c.torque_nm, c.deadline_ns);
  const int64_t t_sent = now();
  timing_.cycle_to_rpdo.record(t_sent - c.deadline_ns);
  timing_.sync_to_rpdo.record(t_sent - master_.sync_t_ns());
  timing_.samples_to_rpdo.record(t_sent - c.samples_ns);
}

// 9. Hand-offs to the non-RT thread.
void RtLoop::hand_off(const Cycle& c) noexcept {
  snap_.x = c.x;
  // Cycles before the first complete sample set have no estimate: not recorded.
  if (record_ring_ != nullptr && est_.valid() &&
      !record_ring_->try_push({c.deadline_ns - snap_.start_ns, c.x, c.torque_nm, c.so.state}))
    record_dropped_.fetch_add(1, std::memory_order_relaxed);
  serve_theta_request();
  if (c.so.entered || c.got_cmd || cycle_ % publish_every_ == 0 || c.so.state == State::stopped)
    publish(c.deadline_ns);
  if (c.got_cmd) {
    // After the publish, so that whoever waits for the ack reads the resulting state.
    ack_result_.store(static_cast<uint8_t>(c.ack), std::memory_order_relaxed);
    ack_seq_.store(c.last_seq, std::memory_order_release);
    push_event({LoopEventKind::command, c.deadline_ns, static_cast<uint32_t>(c.last_kind),
                static_cast<uint32_t>(c.ack), 0});
  }
}

// 10. A relayed SDO request (commissioning), after the cycle's own frames: at most one per cycle,
//     and never once the loop controls the drive (RUNNING) or ramps it down (STOPPING).
void RtLoop::relay_sdo(const Cycle& c) noexcept {
  master_.relay_sdo(c.so.state != State::running && c.so.state != State::stopping, c.deadline_ns);
}

int64_t RtLoop::run_cycle(int64_t deadline_ns) noexcept {
  const int64_t t_wake = now();
  timing_.wakeup_latency.record(t_wake - deadline_ns);
  if (cycle_ == 0) snap_.start_ns = deadline_ns;
  ++cycle_;

  Cycle c;
  c.deadline_ns = deadline_ns;
  take_commands(c);
  send_sync(deadline_ns);
  collect(c);
  estimate(c);
  supervise(c);
  start_nodes(c);
  choose_torque(c);
  send_drive_rpdo(c);
  hand_off(c);
  relay_sdo(c);

  const int64_t t_end = now();
  timing_.compute.record(t_end - t_wake);
  timing_.cycles.store(cycle_, std::memory_order_relaxed);
  return t_end;
}

void RtLoop::run() noexcept {
  apply_thread_settings(rt_cfg_, rt_report_);
  running_.store(true, std::memory_order_release);
  // Start on a whole period boundary a little ahead, then advance on the grid.
  int64_t deadline = now() + period_ns_;
  while (true) {
    clock_.sleep_until(clock_.ctx, deadline);
    const int64_t end = run_cycle(deadline);
    if (safety_.state() == State::stopped) break;
    // Lock-step never skips: every deadline passed runs, late, one after the other.
    const NextDeadline nd = lockstep_ ? next_deadline_lockstep(deadline, end, period_ns_)
                                      : next_deadline(deadline, end, period_ns_, late_start_ns_);
    if (nd.late) account_late_start();
    account_missed(nd.missed);
    deadline = nd.deadline_ns;
  }
  // The drive is disabled and the torque 0: the nodes go back to pre-operational (no PDOs), so
  // a node consuming our heartbeat does not fault when it stops with us.
  master_.send(
      hal::encode(hal::NmtMessage{hal::NmtCommand::enter_pre_operational, hal::kNmtAllNodes}),
      deadline);
  publish(deadline);
  running_.store(false, std::memory_order_release);
  master_.sdo_relay().close();  // a boot or transfer still running ends now, not by timeouts
  finished_.store(true, std::memory_order_release);
}

}  // namespace rigdrive::daemon
