// A scripted rig for loop tests: a hal::CanBus whose "other side" is three emulated CANopen
// nodes (CiA 402 drive, stator encoder, displacement probes) that answer each SYNC inside
// send(). Fixed-size queues only, so it allocates nothing while the loop runs (hal::FakeBus
// keeps a std::deque, which does). Time is the test's: a manual clock advanced by receive()
// to its deadline, or the real CLOCK_MONOTONIC.
#pragma once

#include <time.h>

#include <array>
#include <cmath>
#include <cstdint>

#include "rigdrive/hal/canopen/cia402.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/transport/can_bus.hpp"

namespace rigdrive::test {

class ScriptedRig final : public hal::CanBus {
 public:
  explicit ScriptedRig(bool real_clock = false) : real_clock_(real_clock) { boot(); }

  // ---- test controls ----
  void kill() noexcept { alive_ = false; }  // like kill -9 of the simulator: silence
  void boot() noexcept {                    // power-on: boot-up messages, pre-operational
    alive_ = true;
    operational_ = false;
    drive_ = hal::cia402::Drive(hal::cia402::Drive::Config{0, 10000});
    drive_.power_on();
    for (uint8_t id : {ids_.drive, ids_.encoder, ids_.displacement})
      push(hal::encode(hal::HeartbeatMessage{id, hal::NmtState::boot_up}));
    since_hb_ = 1'000'000;  // send heartbeats on the first SYNC
  }
  void set_bus_off(bool off) noexcept {
    bus_state_ = off ? hal::BusState::bus_off : hal::BusState::error_active;
  }
  void set_nan_probe(bool nan) noexcept { nan_probe_ = nan; }
  // The probes read this radius (at the rig's angle) instead of the rig's; < 0: the rig's.
  void set_probe_rho(double rho_m) noexcept { probe_rho_m_ = rho_m; }
  // The probes' TPDO is not sent (a gap the estimator has to bridge by prediction).
  void set_probe_silent(bool silent) noexcept { probe_silent_ = silent; }
  // A stuck sensor: node 0 drive (α, α̇; the statusword stays live), 1 encoder, 2 probes keep
  // sending the values of the last SYNC before the freeze.
  void set_frozen(int node, bool frozen) noexcept {
    frozen_[static_cast<std::size_t>(node)] = frozen;
  }
  // SDO requests (0x600 + id) get a minimal answer on 0x580 + id (command byte 0x60, the
  // request's index and sub) when on; off, they are counted and never answered.
  void set_sdo_answers(bool on) noexcept { sdo_answers_ = on; }
  [[nodiscard]] uint64_t sdo_requests() const noexcept { return sdo_requests_; }
  [[nodiscard]] const hal::cia402::Drive& drive() const noexcept { return drive_; }
  [[nodiscard]] double last_target_nm() const noexcept { return last_target_nm_; }
  [[nodiscard]] uint64_t syncs() const noexcept { return syncs_; }
  [[nodiscard]] uint64_t rpdos() const noexcept { return rpdos_; }
  // NMT "enter pre-operational" commands seen, and whether the nodes are operational now.
  [[nodiscard]] int pre_operational_commands() const noexcept { return pre_operational_commands_; }
  [[nodiscard]] bool operational() const noexcept { return operational_; }

  // Clock for the loop (hands the rig's manual time to RtLoop).
  int64_t now_ns() const noexcept { return real_clock_ ? hal::monotonic_now_ns() : t_ns_; }
  void set_now(int64_t t) noexcept { t_ns_ = t; }

  // ---- hal::CanBus ----
  hal::SendResult send(const hal::CanFrame& f) noexcept override {
    ++counters_.frames_out;
    if (f.id > 0x600 && f.id < 0x680 && f.dlc == 8) {  // SDO: the codec does not know it
      ++sdo_requests_;
      if (alive_ && sdo_answers_) {
        hal::CanFrame r = f;
        r.id = f.id - 0x80;
        r.data[0] = 0x60;
        push(r);
      }
      return hal::SendResult::ok;
    }
    hal::Message m;
    if (hal::decode(f, ids_, m) != hal::DecodeError::ok) return hal::SendResult::ok;
    if (const auto* r = std::get_if<hal::DriveRpdo>(&m))  // what the master sent, alive or not
      last_target_nm_ = hal::scaling::permille_to_torque_nm(r->target_torque_permille);
    if (!alive_) return hal::SendResult::ok;
    if (std::holds_alternative<hal::SyncMessage>(m)) {
      on_sync();
    } else if (const auto* n = std::get_if<hal::NmtMessage>(&m)) {
      if (n->command == hal::NmtCommand::start) operational_ = true;
      if (n->command == hal::NmtCommand::enter_pre_operational) {
        operational_ = false;
        ++pre_operational_commands_;
      }
    } else if (const auto* r = std::get_if<hal::DriveRpdo>(&m)) {
      ++rpdos_;
      if (operational_) drive_.on_rpdo(r->controlword, r->target_torque_permille, now_ns());
    }
    return hal::SendResult::ok;
  }

  hal::ReceiveResult receive(hal::CanFrame& out, int64_t deadline_ns) noexcept override {
    if (head_ != tail_) {
      out = q_[tail_ % q_.size()];
      ++tail_;
      ++counters_.frames_in;
      return hal::ReceiveResult::frame;
    }
    if (real_clock_) {
      timespec ts{static_cast<time_t>(deadline_ns / 1'000'000'000),
                  static_cast<long>(deadline_ns % 1'000'000'000)};
      while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) != 0) {
      }
    } else if (deadline_ns > t_ns_) {
      t_ns_ = deadline_ns;
    }
    return hal::ReceiveResult::timeout;
  }
  hal::BusState bus_state() const noexcept override { return bus_state_; }
  hal::BusCounters counters() const noexcept override { return counters_; }
  int last_error() const noexcept override { return 0; }

 private:
  void push(const hal::CanFrame& f) noexcept {
    if (head_ - tail_ >= q_.size()) return;  // full: dropped, like a kernel queue
    q_[head_ % q_.size()] = f;
    ++head_;
  }

  void on_sync() noexcept {
    ++syncs_;
    const double dt = 1e-3;
    t_s_ += dt;
    drive_.tick(now_ns());
    // Plant: both sections turn at a steady speed plus what the torque adds; the rotor centre
    // whirls on a small circle around 19 mm. Enough for the estimator and the controller to
    // see plausible, finite values.
    const double u = hal::scaling::permille_to_torque_nm(drive_.torque_permille());
    speed_ += 5.0 * u * dt;
    theta_ += 0.5 * dt;
    alpha_ += (0.5 + speed_) * dt;
    const double psi = theta_ + 0.05 * std::sin(3.0 * t_s_);
    const double rho = probe_rho_m_ >= 0.0 ? probe_rho_m_ : 0.019 + 2e-5 * std::sin(7.0 * t_s_);
    since_hb_ += 1;
    if (since_hb_ >= 50) {  // heartbeat every 50 SYNCs
      since_hb_ = 0;
      const auto st = operational_ ? hal::NmtState::operational : hal::NmtState::pre_operational;
      for (uint8_t id : {ids_.drive, ids_.encoder, ids_.displacement})
        push(hal::encode(hal::HeartbeatMessage{id, st}));
    }
    if (!operational_) return;
    if (!frozen_[0]) {
      alpha_counts_ = hal::scaling::rad_to_counts(alpha_);
      alpha_vel_counts_ = hal::scaling::radps_to_counts_per_s(0.5 + speed_);
    }
    if (!frozen_[1]) {
      en_ = hal::EncoderTpdo{hal::scaling::rad_to_counts(theta_),
                             hal::scaling::radps_to_counts_per_s(0.5)};
    }
    if (!frozen_[2]) {
      ds_ = hal::DisplacementTpdo{hal::scaling::metres_to_nm(rho * std::cos(psi)),
                                  hal::scaling::metres_to_nm(rho * std::sin(psi))};
    }
    hal::DriveTpdo1 d1{drive_.statusword(), alpha_counts_};
    hal::DriveTpdo2 d2{alpha_vel_counts_, drive_.torque_permille()};
    hal::EncoderTpdo en = en_;
    hal::DisplacementTpdo ds = ds_;
    if (nan_probe_) ds.x_nm = hal::scaling::kMaxDisplacementNm;  // 50 mm: beyond rho_max
    push(hal::encode(d1, ids_));
    push(hal::encode(d2, ids_));
    push(hal::encode(en, ids_));
    if (!probe_silent_) push(hal::encode(ds, ids_));
    if (const auto code = drive_.take_emcy()) {
      hal::EmcyMessage em;
      em.node = ids_.drive;
      em.error_code = *code;
      push(hal::encode(em));
    }
  }

  bool real_clock_;
  hal::NodeIds ids_{};
  hal::cia402::Drive drive_{};
  bool alive_ = true;
  bool operational_ = false;
  int pre_operational_commands_ = 0;
  bool nan_probe_ = false;
  bool sdo_answers_ = false;
  uint64_t sdo_requests_ = 0;
  double probe_rho_m_ = -1.0;
  bool probe_silent_ = false;
  std::array<bool, 3> frozen_{};
  int32_t alpha_counts_ = 0, alpha_vel_counts_ = 0;
  hal::EncoderTpdo en_{};
  hal::DisplacementTpdo ds_{};
  std::array<hal::CanFrame, 64> q_{};
  std::size_t head_ = 0, tail_ = 0;
  int64_t t_ns_ = 1'000'000'000;
  double t_s_ = 0.0, theta_ = 0.0, alpha_ = 0.0, speed_ = 0.0;
  int since_hb_ = 0;
  double last_target_nm_ = 0.0;
  uint64_t syncs_ = 0, rpdos_ = 0;
  hal::BusState bus_state_ = hal::BusState::error_active;
  hal::BusCounters counters_{};
};

}  // namespace rigdrive::test
