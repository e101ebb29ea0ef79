// The real-time loop: per cycle SYNC → collect the sensor PDOs until a deadline inside the
// cycle → estimate → faults + safety state machine → control step → drive RPDO. The loop keeps
// the cycle (timing, estimate, control, safety, publish); every frame goes through the CANopen
// master and its per-node drivers (hal/master/master.hpp, hal/node_drivers.hpp).
//
// Everything it needs is allocated in the constructor. After that, run_cycle()/run() allocate
// nothing, take no locks, log nothing, throw nothing; the only blocking calls are the bus
// receive with a deadline and clock_nanosleep(TIMER_ABSTIME). It talks to the non-RT thread only
// through lock-free structures: a command ring (in), an event ring (out), a seqlock snapshot
// (out), atomics for command acknowledgements and the Θ hand-off, and the master's SDO relay
// (hal/sdo_relay.hpp: two frame rings, requests in, answers out) through which the non-RT side
// boots and commissions nodes by SDO while the loop keeps the bus; the loop sends a relayed
// request only outside RUNNING and STOPPING.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

#include "rigdrive/common/run_stats.hpp"
#include "rigdrive/control/controller.hpp"
#include "rigdrive/daemon/plausibility.hpp"
#include "rigdrive/daemon/record.hpp"
#include "rigdrive/daemon/rt_settings.hpp"
#include "rigdrive/daemon/safety.hpp"
#include "rigdrive/daemon/seqlock.hpp"
#include "rigdrive/daemon/spsc_ring.hpp"
#include "rigdrive/daemon/timing.hpp"
#include "rigdrive/estimator/estimator.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/codec/rig_layout.hpp"
#include "rigdrive/hal/master/master.hpp"
#include "rigdrive/hal/transport/can_bus.hpp"

namespace rigdrive::daemon {

// Node tables are indexed by the project's one node-role type, hal::NodeRole (rig_layout.hpp).
inline constexpr int kNodeCount = static_cast<int>(hal::kNodeRoleCount);

// The loop's supervision of one node's samples (the loop owns it; the master owns the rest).
struct SampleSupervision {
  uint32_t missing_run = 0;      // consecutive cycles without this node's TPDO (sensors)
  uint32_t missing_run_max = 0;  // longest such run since the last start of RUNNING / reset
  uint64_t missing_total = 0;
  uint32_t unchanged_run = 0;  // fresh samples in a row with a bit-identical reading
  bool stuck = false;          // that reading is stuck (StuckSensorMonitor)
};

// A node as the status shows it, composed when a snapshot is published: the master's view
// (heartbeat within faults.heartbeat_timeout_ms, NMT state, boot-ups, EMCY: hal::NodeStatus,
// owned by hal::Master) and the loop's supervision of its samples.
struct NodeHealth : hal::NodeStatus, SampleSupervision {};

// What the status thread sees. Plain data, published through a seqlock.
struct Snapshot {
  uint64_t cycle = 0;
  int64_t t_ns = 0;      // deadline of the cycle (CLOCK_MONOTONIC)
  int64_t start_ns = 0;  // first cycle
  State state = State::init;
  bool armed = false;
  FaultMask latched = 0;
  FaultMask first_cause = 0;
  int64_t fault_t_ns = 0;
  // Cycles between the last complete set of sensor PDOs and the FAULT (for PDO/heartbeat loss).
  int64_t fault_after_cycles = 0;
  std::array<NodeHealth, kNodeCount> fault_nodes{};  // node health in the cycle of the FAULT
  std::array<double, 8> x{};
  std::array<double, 8> x_r{};
  std::array<double, 8> e{};
  double torque_nm = 0.0;      // what went out in the last RPDO
  double torque_raw_nm = 0.0;  // the law's command before limits
  bool saturated = false;
  uint8_t controller_fault = 0;
  double theta_f_norm = 0.0;
  double theta_g_norm = 0.0;
  bool theta_in_bound = true;
  uint16_t statusword = 0;
  uint16_t controlword = 0;
  uint8_t drive_state = 0xFF;  // hal::cia402::State, 0xFF = unknown
  double drive_torque_actual_nm = 0.0;
  std::array<NodeHealth, kNodeCount> nodes{};
  estimator::EstimatorCounters estimator{};
  hal::BusCounters bus{};
  hal::BusState bus_state = hal::BusState::error_active;
  hal::DecodeCounters decode{};
  uint64_t send_failures = 0;
  uint64_t receive_errors = 0;
  uint64_t events_dropped = 0;
  uint64_t stale_pdos = 0;  // sensor PDOs received before the SYNC of their cycle (dropped)
  // Since the previous snapshot: frames per second the master sent and received, and the bus
  // time they took at worst (wire bits / bit rate / elapsed); NaN before the second snapshot,
  // the load NaN without a bit rate (the embedded simulator bus).
  double bus_frames_per_s = std::numeric_limits<double>::quiet_NaN();
  double bus_load = std::numeric_limits<double>::quiet_NaN();
  uint64_t overrun_window_missed = 0;
  // Run metrics of the current control run, from its first control step (the cycle that
  // enters RUNNING, controller time 0) over metrics.window_s (0 = the whole run); the offline
  // closed loop's definitions (plant_sim/closed_loop, plant RunMetrics) on the estimate.
  uint64_t running_cycles = 0;    // control steps in this run
  bool metrics_complete = false;  // the window is over (metrics frozen)
  // The metrics (common/run_stats.hpp, one definition with the offline runner): the controller's
  // over every step of the window, ρ over every step plus the state after the window's last,
  // the bit speed over the steps from metrics.settle_s.
  common::ControlStats control{};
  common::RadialStats radial{};
  common::BitSpeedStats bit_speed{};
  double metrics_theta_f_norm = 0.0;  // at the end of the window (or now)
  double metrics_theta_g_norm = 0.0;
};

enum class CommandKind : uint8_t { arm, disarm, reset, stop };
[[nodiscard]] const char* command_name(CommandKind k) noexcept;
struct Command {
  CommandKind kind;
  uint64_t seq;
};

enum class LoopEventKind : uint8_t {
  state_changed,  // a = from, b = to, c = latched faults (when to == FAULT)
  command,        // a = CommandKind (the cycle's last), b = CommandReply
  emcy,           // a = node index, b = error code
  boot_up,        // a = node index
  send_failed,    // a = SendResult, b = cob id
  receive_error,  // a = errno
};
struct LoopEvent {
  LoopEventKind kind;
  int64_t t_ns;
  uint32_t a = 0, b = 0, c = 0;
};

// What the loop runs with: plain values in the loop's own units (ns, cycles), copied by the
// constructor. rt_loop_params() (rt_loop_config.hpp) builds them from rigdrived's Config.
struct RtLoopParams {
  hal::NodeIds ids;
  hal::NodeSet nodes{};  // the rig's roles (no displacement node on a rig without lateral motion)
  int64_t period_ns = 1'000'000;
  int64_t collect_ns = 500'000;     // sensor PDOs count for this cycle until SYNC + collect_ns
  int64_t late_start_ns = 500'000;  // an overrun past the next deadline by less than this: late
  // Lock-step (a simulator whose rig time is the SYNC count, never a rig): no period is ever
  // skipped, a late one runs late however late, and while the drive is controlled the sensor
  // PDOs of a SYNC are waited for up to lockstep_collect_ns. The run is then the same whatever
  // the scheduling; the lateness is counted (timing.late_starts), not missed.
  bool lockstep = false;
  int64_t lockstep_collect_ns = 1'000'000'000;
  int64_t heartbeat_timeout_ns = 500'000'000;  // a node silent this long is a fault
  int bus_bitrate_bit_s = 0;                   // the measured load's divisor (0: no bit rate)
  int64_t master_heartbeat_ns = 100'000'000;   // our own heartbeat (0 = off)
  uint32_t pdo_missing_cycles = 5;             // consecutive cycles without a sensor PDO
  uint64_t overrun_limit = 50;                 // more missed periods than this ...
  std::size_t overrun_window_cycles = 1000;    // ... within this many cycles is a fault
  double torque_max_nm = 0.1;                  // last clamp before the RPDO
  hal::scaling::TorqueScale torque_scale{};    // the drive's torque unit (CANopen boot: its own)
  std::optional<hal::SignalTable> signals;     // the signal map's table (nullopt: rigdrive layout)
  double stop_ramp_nm_per_cycle = 1e-3;        // STOPPING: torque ramp to 0
  double rho_max_m = 0.05;                     // a displacement beyond this is a sensor fault
  double ref_rho_m = 0.019;                    // the rig's reference radius (rms_radial_dev_m)
  uint64_t publish_every = 20;                 // snapshot every this many cycles
  RtConfig rt;
  double settle_s = 2.0;       // speed errors count from this controller time on
  double limit_from_s = 1.0;   // torque_limit_fraction counts from 1 s, as offline
  uint64_t window_cycles = 0;  // metrics window in steps (0 = unbounded)
  estimator::EstimatorSettings estimator;
  PlausibilitySettings plausibility;  // stuck-sensor check
  SafetyMachine::Params safety;
};

// Injectable clock (tests drive time by hand). Default: CLOCK_MONOTONIC.
struct LoopClock {
  int64_t (*now_ns)(void* ctx) = nullptr;
  void* ctx = nullptr;
  // Sleeps until t_ns (absolute). nullptr: clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME).
  void (*sleep_until)(void* ctx, int64_t t_ns) = nullptr;
};

class RtLoop {
 public:
  // The controller must outlive the loop; its Θ may be set before run() (restore).
  RtLoop(const RtLoopParams& params, hal::CanBus& bus, control::Controller& controller,
         LoopClock clock = {});
  RtLoop(const RtLoop&) = delete;
  RtLoop& operator=(const RtLoop&) = delete;

  // ---- RT thread ----
  // One cycle whose SYNC deadline is deadline_ns. Returns the time its work ended.
  int64_t run_cycle(int64_t deadline_ns) noexcept;
  // Thread body: applies the thread RT settings, then cycles on absolute deadlines until the
  // state machine reaches STOPPED.
  void run() noexcept;
  // Overrun bookkeeping after a cycle (called by run(); public for tests).
  void account_missed(int64_t missed) noexcept;
  void account_late_start() noexcept;

  // ---- any thread ----
  // Non-RT → RT. False when the ring is full.
  bool post(CommandKind kind, uint64_t seq) noexcept { return commands_.try_push({kind, seq}); }
  // Sequence number and result of the last command the RT thread handled.
  [[nodiscard]] uint64_t acked_seq() const noexcept {
    return ack_seq_.load(std::memory_order_acquire);
  }
  // accepted, or why a reset was refused (never none once a command was acknowledged).
  [[nodiscard]] CommandReply ack_result() const noexcept {
    return static_cast<CommandReply>(ack_result_.load(std::memory_order_acquire));
  }
  std::optional<LoopEvent> pop_event() noexcept { return events_.try_pop(); }
  [[nodiscard]] Snapshot snapshot() const noexcept { return snapshot_.load(); }
  [[nodiscard]] const LoopTiming& timing() const noexcept { return timing_; }
  [[nodiscard]] int64_t period_ns() const noexcept { return period_ns_; }
  [[nodiscard]] bool finished() const noexcept { return finished_.load(std::memory_order_acquire); }
  [[nodiscard]] const RtReport& rt_report() const noexcept { return rt_report_; }
  RtReport& rt_report_mut() noexcept { return rt_report_; }
  // --record: every cycle's estimate and torque go into ring (set before run(); nullptr: off).
  // A full ring drops the sample and counts it.
  void set_record_ring(RecordRing* ring) noexcept { record_ring_ = ring; }
  [[nodiscard]] uint64_t record_dropped() const noexcept {
    return record_dropped_.load(std::memory_order_relaxed);
  }

  // ---- SDO relay (the master's, hal/sdo_relay.hpp; non-RT clients hold its lease) ----
  // The loop sends a queued request at the end of its next cycle unless it is RUNNING or
  // STOPPING (then it drops it and counts it refused).
  [[nodiscard]] hal::SdoRelay& sdo_relay() noexcept { return master_.sdo_relay(); }
  // CANopen boot state of a node (bus.canopen.boot): while any node is not booted the loop stays
  // in WAIT_NODES, sends no NMT start and, in DISARMED/RUNNING, faults (node_not_operational).
  void set_node_booted(hal::NodeRole role, bool booted) noexcept {
    master_.set_node_booted(role, booted);
  }
  // The drive's torque unit from its boot (hal::Master::post_torque_unit): from the next cycle
  // on, torque is converted with it. Post before set_node_booted(drive, true).
  void post_drive_torque_unit(uint32_t rated_mnm, uint16_t max_permille) noexcept {
    master_.post_torque_unit(rated_mnm, max_permille);
  }
  // A scale a node's boot read from the device (hal::Master::post_device_scale).
  void post_device_scale(hal::Signal s, double motor_side_scale) noexcept {
    master_.post_device_scale(s, motor_side_scale);
  }
  // The signal table the RT thread decodes with (non-RT readers: its scales may be one cycle old).
  [[nodiscard]] const hal::SignalTable& signal_table() const noexcept {
    return master_.signal_table();
  }
  [[nodiscard]] uint64_t sdo_sent() const noexcept { return master_.sdo_relay().sent(); }
  [[nodiscard]] uint64_t sdo_refused() const noexcept { return master_.sdo_relay().refused(); }

  // Θ hand-off (non-RT side): asks the RT thread for a copy and waits for it (up to
  // timeout_ns of CLOCK_MONOTONIC). When the loop is not running (before run() or after it
  // finished) the controller is read directly. False on timeout.
  bool copy_theta(std::vector<double>& theta_f, std::vector<double>& theta_g,
                  int64_t timeout_ns) noexcept;

 private:
  // One cycle's phases, in the order run_cycle() calls them (Cycle: rt_loop.cpp).
  struct Cycle;
  void take_commands(Cycle& c) noexcept;
  void send_sync(int64_t deadline_ns) noexcept;
  void collect(Cycle& c) noexcept;
  void estimate(Cycle& c) noexcept;
  void supervise(Cycle& c) noexcept;
  void start_nodes(const Cycle& c) noexcept;
  void choose_torque(Cycle& c) noexcept;
  void send_drive_rpdo(const Cycle& c) noexcept;
  void hand_off(const Cycle& c) noexcept;
  void relay_sdo(const Cycle& c) noexcept;

  int64_t now() const noexcept;
  // The master's hooks: its clock, its events into the event ring.
  static int64_t master_now(void* self) noexcept;
  static void on_master_event(void* self, const hal::MasterEvent& e) noexcept;
  [[nodiscard]] bool sensors_fresh() const noexcept;
  // The master's status and the loop's supervision of every node, as one (for the snapshot).
  [[nodiscard]] std::array<NodeHealth, kNodeCount> node_health() const noexcept;
  FaultMask detect_faults(int64_t t_ns) noexcept;
  void push_event(const LoopEvent& e) noexcept;
  void on_enter(State from, State to, int64_t t_ns) noexcept;
  void prepare_controller(int64_t t_ns) noexcept;
  control::ControlOutput step_controller(const std::array<double, 8>& x, int64_t deadline_ns,
                                         FaultMask& faults) noexcept;
  void accumulate_metrics(const control::ControlOutput& out, double torque_nm,
                          const std::array<double, 8>& x) noexcept;
  void serve_theta_request() noexcept;
  void publish(int64_t t_ns) noexcept;

  // configuration (copied from RtLoopParams)
  int64_t period_ns_;
  int64_t collect_ns_;
  int64_t late_start_ns_;  // an overrun past the next deadline by less than this runs it late
  bool lockstep_;
  int64_t lockstep_collect_ns_;
  int bus_bitrate_bit_s_;
  uint32_t pdo_missing_cycles_;
  uint64_t overrun_limit_;
  double torque_max_nm_;
  double ref_rho_m_;
  double stop_ramp_nm_per_cycle_;
  double rho_max_m_;
  uint64_t publish_every_;
  RtConfig rt_cfg_;
  double period_s_;
  double settle_s_;
  double limit_from_s_;     // torque_limit_fraction counts from 1 s, as offline
  uint64_t window_cycles_;  // 0 = unbounded

  control::Controller& ctl_;
  LoopClock clock_;
  hal::Master master_;  // the bus, NMT, SYNC, heartbeats, EMCY and the node drivers
  estimator::Estimator est_;
  StuckSensorMonitor plausibility_;
  SafetyMachine safety_;

  // nodes: the master's status plus the loop's sample supervision
  std::array<SampleSupervision, kNodeCount> supervision_{};
  int64_t last_complete_cycle_ = 0;  // cycle number of the last complete PDO set

  // control
  std::vector<double> keep_f_, keep_g_;  // Θ kept across controller resets (preallocated)
  int64_t run_t0_ns_ = 0;
  double angle_offset_ = 0.0;
  control::ControlOutput last_out_{};
  double torque_nm_ = 0.0;
  double torque_raw_nm_ = 0.0;
  bool saturated_ = false;
  uint8_t controller_fault_ = 0;
  bool cmd_arm_ = false, cmd_disarm_ = false, cmd_reset_ = false, cmd_stop_ = false;
  FaultMask carried_faults_ = 0;  // faults of a control step taken after this cycle's checks

  // overruns: per-cycle missed periods over the last N cycles
  std::vector<uint16_t> overrun_window_;
  std::size_t overrun_pos_ = 0;
  uint64_t overrun_sum_ = 0;

  // the bus's traffic at the previous snapshot (the measured rate and load)
  int64_t traffic_t_ns_ = 0;
  uint64_t traffic_frames_ = 0;
  uint64_t traffic_bits_ = 0;

  // cross-thread
  SpscRing<Command, 16> commands_;
  SpscRing<LoopEvent, 256> events_;
  Seqlock<Snapshot> snapshot_;
  Snapshot snap_{};  // RT-side working copy
  std::atomic<uint64_t> ack_seq_{0};
  std::atomic<uint8_t> ack_result_{0};
  std::atomic<uint64_t> theta_req_{0};
  std::atomic<uint64_t> theta_done_{0};
  std::vector<double> theta_f_out_, theta_g_out_;
  std::atomic<bool> running_{false};
  std::atomic<bool> finished_{false};
  LoopTiming timing_;
  RtReport rt_report_{};
  uint64_t cycle_ = 0;
  uint64_t events_dropped_ = 0;
  RecordRing* record_ring_ = nullptr;
  std::atomic<uint64_t> record_dropped_{0};
};

}  // namespace rigdrive::daemon
