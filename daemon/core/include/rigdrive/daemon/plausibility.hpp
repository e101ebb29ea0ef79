// Stuck-sensor detection by plausibility (issue 10, docs/daemon.md "Faults").
//
// A sensor that freezes keeps sending its last reading: the PDO arrives every cycle, so neither
// the PDO watchdog nor the heartbeat notices. What gives it away is a reading that stays
// bit-identical while the rig demonstrably moves:
//   - encoder (θ, θ̇) and drive (α, α̇): position *and* velocity unchanged for K fresh samples in
//     a row while that velocity says the section turns (|v| ≥ min_speed). A live encoder on a
//     turning section changes its position count every sample or every few (min_speed·T·K must
//     be well above one count); a section that really stands still (a stick phase) reports
//     v = 0, which is not evidence of motion.
//   - displacement probes (x, y): both unchanged for K fresh samples in a row while the drive
//     reports the rotor turning (|α̇| ≥ min_speed): the unbalance force (c α̇², turning with α)
//     cannot leave the rotor centre still to the probes' resolution while the rotor turns.
// Not detectable: a sensor that freezes while its section stands still (v = 0), until the section
// moves again and its own velocity or the drive says so. Missing samples neither extend nor end
// a run. Pure and allocation-free (RT path).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "rigdrive/hal/codec/rig_layout.hpp"

namespace rigdrive::daemon {

struct PlausibilitySettings {
  int stuck_cycles = 0;           // K; 0 = the check is off
  double min_speed_rad_s = 0.05;  // |v| that counts as "turning"
};

class StuckSensorMonitor {
 public:
  // Sensor indices: the node's hal::NodeRole.
  static constexpr int kDrive = static_cast<int>(hal::index(hal::NodeRole::drive));
  static constexpr int kEncoder = static_cast<int>(hal::index(hal::NodeRole::encoder));
  static constexpr int kDisplacement = static_cast<int>(hal::index(hal::NodeRole::displacement));
  static constexpr int kCount = static_cast<int>(hal::kNodeRoleCount);

  explicit StuckSensorMonitor(const PlausibilitySettings& s) noexcept : s_(s) {}

  // One cycle with this cycle's fresh readings ({position, velocity} for the drive and the
  // encoder, {x, y} for the probes; nullptr = no PDO this cycle). Returns the stuck mask
  // (bit i = sensor i).
  uint8_t update(const std::array<double, 2>* drive, const std::array<double, 2>* encoder,
                 const std::array<double, 2>* displacement) noexcept;

  [[nodiscard]] uint8_t stuck_mask() const noexcept { return mask_; }
  // Fresh samples in a row identical to the one before (whatever the motion).
  [[nodiscard]] uint32_t unchanged_run(int sensor) const noexcept {
    return ch_[static_cast<std::size_t>(sensor)].unchanged;
  }
  // The part of that run during which the rig was seen turning (stuck at K).
  [[nodiscard]] uint32_t moving_run(int sensor) const noexcept {
    return ch_[static_cast<std::size_t>(sensor)].moving;
  }
  void reset() noexcept;

 private:
  struct Channel {
    bool have = false;
    std::array<double, 2> last{};
    uint32_t unchanged = 0;
    uint32_t moving = 0;
  };
  void feed(int i, const std::array<double, 2>& v, bool turning) noexcept;

  PlausibilitySettings s_;
  std::array<Channel, kCount> ch_{};
  double drive_speed_ = 0.0;  // last fresh α̇
  bool have_drive_speed_ = false;
  uint8_t mask_ = 0;
};

}  // namespace rigdrive::daemon
