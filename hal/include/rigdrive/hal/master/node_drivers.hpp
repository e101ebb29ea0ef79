// One driver per node role (the shape of lely-core's master + drivers and ros2_control's
// hardware interface): a driver turns its node's PDOs, unpacked through the signal map's table
// (codec/signal_map.hpp), into typed signals in SI units with the time they were received, and
// (the drive) signals into its RPDO. The master (master/master.hpp) unpacks each frame once,
// counts what it rejects and hands a driver only its own node's PDOs; drivers know nothing of
// the bus, NMT, heartbeats or SDO.
//
// Per cycle: begin_cycle() clears the fresh flags, on_pdo() for each PDO that answers this
// cycle's SYNC, then signals() (fresh = received this cycle; the values are the last received,
// so a missing PDO leaves them as they were). Everything is noexcept and allocates nothing.
#pragma once

#include <cstdint>
#include <optional>

#include "rigdrive/hal/canopen/cia402.hpp"
#include "rigdrive/hal/codec/protocol.hpp"
#include "rigdrive/hal/codec/signal_map.hpp"

namespace rigdrive::hal {

// ---- CiA 402 drive (cyclic synchronous torque): TPDO1 + TPDO2 in, RPDO out --------------------
struct DriveSignals {
  bool status_fresh = false;     // TPDO1 (statusword, position) received this cycle
  bool motion_fresh = false;     // TPDO2 (velocity, torque actual) received this cycle
  bool statusword_seen = false;  // any TPDO1 since construction
  uint16_t statusword = 0;
  double position_rad = 0.0;  // 0x6064, wrapped as the bus carries it (2^32 counts)
  double velocity_rad_s = 0.0;
  double torque_actual_nm = 0.0;  // 0x6077 in the drive's own torque unit
  int64_t status_sample_ns = 0;   // when the last TPDO1 / TPDO2 was taken (0 = never)
  int64_t motion_sample_ns = 0;
  // The drive's CiA 402 state, nullopt before its first statusword or for an invalid pattern.
  [[nodiscard]] std::optional<cia402::State> state() const noexcept {
    if (!statusword_seen) return std::nullopt;
    return cia402::state_from_statusword(statusword);
  }
  // Fault or fault reaction active: the drive no longer applies torque.
  [[nodiscard]] bool faulted() const noexcept {
    const auto s = state();
    return s && (*s == cia402::State::fault || *s == cia402::State::fault_reaction_active);
  }
};

class Cia402DriveDriver {
 public:
  // table: the signal map's (it outlives the driver; the master owns both).
  Cia402DriveDriver(const SignalTable& table, const scaling::TorqueScale& torque_scale) noexcept
      : table_(table), torque_scale_(torque_scale) {}

  void begin_cycle() noexcept { s_.status_fresh = s_.motion_fresh = false; }
  // The drive's fields of one received PDO (rx slot of the table), counts unpacked; fresh_slots:
  // a bit per rx slot received this cycle (this one included).
  void on_pdo(const PdoSlot& slot, const std::array<int64_t, kSignalCount>& counts,
              uint32_t fresh_slots, int64_t t_ns) noexcept;
  [[nodiscard]] const DriveSignals& signals() const noexcept { return s_; }

  // The RPDO for this cycle: the controlword that moves the drive towards goal (CiA 402 table,
  // cia402::next_controlword, from the last statusword and the controlword sent last) and the
  // target torque in the drive's unit, clamped to its maximum.
  [[nodiscard]] CanFrame write(cia402::Goal goal, double torque_nm) noexcept;
  [[nodiscard]] uint16_t controlword() const noexcept { return controlword_; }
  // The torque unit on the string's side (the drive's, through the gearbox).
  [[nodiscard]] const scaling::TorqueScale& torque_scale() const noexcept { return torque_scale_; }
  // The drive's unit as its boot read it (0x6076 / 0x6072); the RT thread calls it (Master).
  void set_torque_scale(const scaling::TorqueScale& s) noexcept { torque_scale_ = s; }

 private:
  const SignalTable& table_;
  scaling::TorqueScale torque_scale_;
  DriveSignals s_{};
  uint16_t controlword_ = 0;  // the last one sent
};

// ---- Sensors: the stator encoder (angle, rate), the probes (rotor centre x, y) -----------------
struct EncoderSignals {
  bool fresh = false;
  double angle_rad = 0.0;  // wrapped as the bus carries it
  double rate_rad_s = 0.0;
  int64_t sample_ns = 0;  // 0 = never
};
struct DisplacementSignals {
  bool fresh = false;
  double x_m = 0.0;
  double y_m = 0.0;
  int64_t sample_ns = 0;  // 0 = never
};

// A sensor node's two signals, each in its slot of the table: fresh once both are in this cycle.
template <typename Signals, Signal kFirst, Signal kSecond, double Signals::*kFirstSi,
          double Signals::*kSecondSi>
class SensorDriver {
 public:
  explicit SensorDriver(const SignalTable& table) noexcept : table_(table) {}
  void begin_cycle() noexcept { s_.fresh = false; }
  void on_pdo(const PdoSlot& slot, const std::array<int64_t, kSignalCount>& counts,
              uint32_t fresh_slots, int64_t t_ns) noexcept {
    for (uint8_t i = 0; i < slot.count; ++i) {
      const Signal sig = slot.fields[i].signal;
      if (sig == kFirst) s_.*kFirstSi = table_.to_si(sig, counts[index(sig)]);
      if (sig == kSecond) s_.*kSecondSi = table_.to_si(sig, counts[index(sig)]);
    }
    s_.fresh = in(kFirst, fresh_slots) && in(kSecond, fresh_slots);
    if (s_.fresh) s_.sample_ns = t_ns;
  }
  [[nodiscard]] const Signals& signals() const noexcept { return s_; }

 private:
  [[nodiscard]] bool in(Signal sig, uint32_t fresh_slots) const noexcept {
    const int slot = table_.slot_of(sig);
    return slot == kNoSlot || ((fresh_slots >> slot) & 1u) != 0;
  }
  const SignalTable& table_;
  Signals s_{};
};
using EncoderDriver = SensorDriver<EncoderSignals, Signal::stator_angle, Signal::stator_rate,
                                   &EncoderSignals::angle_rad, &EncoderSignals::rate_rad_s>;
using DisplacementDriver = SensorDriver<DisplacementSignals, Signal::rotor_x, Signal::rotor_y,
                                        &DisplacementSignals::x_m, &DisplacementSignals::y_m>;

// How old a signal is at now_ns (sample_ns 0 = never received: -1).
[[nodiscard]] constexpr int64_t signal_age_ns(int64_t sample_ns, int64_t now_ns) noexcept {
  return sample_ns == 0 ? -1 : now_ns - sample_ns;
}

}  // namespace rigdrive::hal
