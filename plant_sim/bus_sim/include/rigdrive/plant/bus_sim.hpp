// The simulated rig on a CAN bus: the 4-DOF plant behind the emulated CANopen nodes (drive,
// stator encoder, displacement probes), over any hal::CanBus. One loop serves both
// `rigdrive-sim run` (SocketCAN, its own process) and rigdrived's embedded bus (`--bus sim`:
// an in-process bus, the simulator on its own thread, EmbeddedRig below).
//
// Lock-step: the plant advances by exactly one period per SYNC (deterministic); when the SYNC
// carries a counter (rigdrived's does) and it jumps because the master skipped periods it was
// too late for, by that many periods (the torque held), so rig time stays the master's time.
// Real time: the
// plant follows CLOCK_MONOTONIC from the first SYNC. At each SYNC the nodes answer with sensor
// TPDOs sampled from the true state; the torque the drive holds is applied over the following
// interval (zero-order hold).
//
// hold_until_enabled: the rig is held at x0 (no integration, rig time 0) until the first SYNC at
// which the drive is in "operation enabled". That SYNC's sample is x0 exactly, and rigdrived runs
// its first control step on it (the cycle that enters RUNNING), so the state at the moment control
// starts is x0 -- the initial state of `rigdrive-sim offline --x0`. Rig time (and --duration,
// --fault T:..., the CSV's t) then counts from the moment control starts.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <iosfwd>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "rigdrive/hal/transport/can_bus.hpp"
#include "rigdrive/plant/dynamics.hpp"
#include "rigdrive/plant/nodes/faults.hpp"
#include "rigdrive/plant/nodes/rig_nodes.hpp"
#include "rigdrive/plant/params.hpp"
#include "rigdrive/plant/plant.hpp"
#include "rigdrive/plant/runner.hpp"

namespace rigdrive::hal {
class InProcessBus;
}

namespace rigdrive::plant {

struct BusSimConfig {
  bool lockstep = false;
  int64_t period_ns = 1'000'000;         // lock-step: simulated time per SYNC
  int64_t realtime_step_ns = 1'000'000;  // real time: plant integration tick
  double duration_s = 0.0;               // 0 = until stopped
  bool hold_until_enabled = false;       // rig held at x0 until the drive is first enabled
  Params params;
  State x0 = (State() << 0.019, 0, 0, 0, 0, 0, 0, 0).finished();  // the paper's initial state
  nodes::RigNodesConfig nodes;
  std::vector<nodes::TimedFault> faults;
  // Model parameter changes in rig time (--set-at, a scenario's set_at), e.g. a WOB step.
  std::vector<TimedParam> param_changes;
  double initial_disturbance_nm = 0.0;
};

// Checks what the bus simulator needs beyond the parsers' ranges: plant parameters, node config.
std::optional<std::string> validate(const BusSimConfig& c);
// Sets one sensor setting by name (the keys of rigdrive-sim's "sensors" config section:
// encoder_counts_per_rev, displacement_resolution_m, angle_noise_rad, rate_noise_rad_s,
// displacement_noise_m, delay_periods). Error says why (unknown name, allowed range).
std::optional<std::string> set_sensor(nodes::SensorConfig& s, std::string_view name, double value);

class BusSimulator {
 public:
  // csv (optional): one row per SYNC with the truth the sensors saw and the torque held after it.
  // shaft (with cfg.nodes.external_drive): the motor shaft bus of the external drive; its torque
  // frames (0x100) are read before every rig-bus frame is handled, and each SYNC's rotor sample
  // goes out on it (0x101) after the sensors' TPDOs (rig_nodes.hpp, docs/can-protocol.md).
  BusSimulator(const BusSimConfig& cfg, hal::CanBus& bus, std::ostream* csv = nullptr,
               hal::CanBus* shaft = nullptr);

  // Called once per loop iteration (at least every 20 ms) with CLOCK_MONOTONIC now; returning
  // false stops the run.
  using Hook = std::function<bool(int64_t now_ns)>;
  // Runs until the hook says stop, request_stop(), or duration_s of rig time. Error status if
  // the bus failed or the model stopped (message says why).
  Status run(const Hook& hook = {});
  // Any thread.
  void request_stop() noexcept { stop_.store(true, std::memory_order_release); }

  // A run-time command: a fault (nodes::parse_fault_command grammar) or "set NAME=VALUE", a model
  // parameter change now (e.g. "set bit_wob_n=6.5"). Returns the reply line.
  std::string control_command(const std::string& line, int64_t now_ns);
  // "t_s ...\nsyncs ...\n..." summary of the run (rigdrive-sim run prints it at exit).
  void print_summary(std::ostream& out) const;

  [[nodiscard]] const Plant& plant() const noexcept { return plant_; }
  [[nodiscard]] const nodes::RigNodes& nodes() const noexcept { return nodes_; }
  [[nodiscard]] bool holding() const noexcept { return holding_; }
  [[nodiscard]] uint64_t late_steps() const noexcept { return late_steps_; }
  [[nodiscard]] uint64_t skipped_periods() const noexcept { return skipped_periods_; }
  // External drive: shaft torque frames applied / shaft frames rejected.
  [[nodiscard]] uint64_t shaft_frames() const noexcept { return shaft_frames_; }
  [[nodiscard]] uint64_t shaft_rejected() const noexcept { return shaft_rejected_; }

 private:
  bool drain_shaft();
  bool advance_to(double t_s);
  bool advance(double dt_s);
  bool on_sync(int64_t now);
  void flush_row();
  void apply_due_changes(int64_t now);

  BusSimConfig cfg_;
  hal::CanBus& bus_;
  std::ostream* csv_;
  Plant plant_;
  nodes::RigNodes nodes_;
  nodes::Disturbance disturbance_;
  std::vector<nodes::TimedFault> faults_;
  std::size_t next_fault_ = 0;
  std::vector<TimedParam> param_changes_;
  std::size_t next_param_change_ = 0;
  bool synced_ = false;
  bool holding_ = false;
  int64_t sync0_ns_ = 0;
  std::atomic<bool> stop_{false};
  bool has_pending_ = false;
  Sample pending_;
  uint64_t late_steps_ = 0;
  uint8_t last_counter_ = 0;
  uint64_t skipped_periods_ = 0;  // lock-step: periods the master's SYNC counter skipped
  hal::CanBus* shaft_ = nullptr;
  uint64_t shaft_frames_ = 0;
  uint64_t shaft_rejected_ = 0;
  uint64_t shaft_send_failures_ = 0;
  Status status_;
};

// rigdrived's embedded bus: an in-process hal bus with the simulator on its own (non-RT) thread.
// master_bus() is the daemon's end. Lock-step when cfg.lockstep (the master's receive waits for
// the simulator, see hal/inproc_bus.hpp), real time otherwise. stop() (or the destructor) ends
// the thread; it never blocks the master: a simulator that stopped by itself closes its end.
class EmbeddedRig {
 public:
  explicit EmbeddedRig(const BusSimConfig& cfg);
  ~EmbeddedRig();
  EmbeddedRig(const EmbeddedRig&) = delete;
  EmbeddedRig& operator=(const EmbeddedRig&) = delete;

  hal::CanBus& master_bus() noexcept;
  // Where the simulator thread runs. fifo_priority > 0 asks SCHED_FIFO for it, cpu >= 0 pins it
  // to that CPU (both best effort: refused, the thread runs as it is). In lock-step the master's
  // cycle waits for this thread, so a starved simulator makes the loop skip periods; on the
  // loop's own CPU a SYNC is answered without a wake-up across CPUs (docs/performance.md §2).
  struct Placement {
    int fifo_priority = 0;
    int cpu = -1;
  };
  // What start() obtained: false where it was asked and refused (or not asked).
  struct PlacementResult {
    bool fifo_applied = false;
    bool cpu_applied = false;
  };
  // Starts the simulator thread (the nodes power on and send their boot-up) and places it.
  PlacementResult start(const Placement& placement);
  PlacementResult start() { return start(Placement{}); }
  // Stops and joins the simulator thread. Idempotent.
  void stop() noexcept;
  // The thread ended by itself (model or bus error); error() says why. Any thread.
  [[nodiscard]] bool failed() const noexcept { return failed_.load(std::memory_order_acquire); }
  [[nodiscard]] std::string error() const;  // valid once failed()
  [[nodiscard]] const BusSimConfig& config() const noexcept { return cfg_; }

 private:
  BusSimConfig cfg_;
  std::unique_ptr<hal::InProcessBus> bus_;
  std::unique_ptr<BusSimulator> sim_;
  std::thread thread_;
  std::atomic<bool> failed_{false};
  std::string error_;
};

}  // namespace rigdrive::plant
