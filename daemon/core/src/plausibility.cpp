#include "rigdrive/daemon/plausibility.hpp"

#include <cmath>

namespace rigdrive::daemon {

void StuckSensorMonitor::feed(int i, const std::array<double, 2>& v, bool turning) noexcept {
  Channel& c = ch_[static_cast<std::size_t>(i)];
  // Bit-identical: the decoded values come from the same integer counts.
  if (c.have && v[0] == c.last[0] && v[1] == c.last[1]) {
    ++c.unchanged;
    c.moving = turning ? c.moving + 1 : 0;
  } else {
    c.unchanged = 0;
    c.moving = 0;
  }
  c.have = true;
  c.last = v;
}

uint8_t StuckSensorMonitor::update(const std::array<double, 2>* drive,
                                   const std::array<double, 2>* encoder,
                                   const std::array<double, 2>* displacement) noexcept {
  if (s_.stuck_cycles <= 0) return mask_ = 0;
  const auto turning = [&](double v) { return std::abs(v) >= s_.min_speed_rad_s; };
  if (drive != nullptr) {
    feed(kDrive, *drive, turning((*drive)[1]));
    drive_speed_ = (*drive)[1];
    have_drive_speed_ = true;
  }
  if (encoder != nullptr) feed(kEncoder, *encoder, turning((*encoder)[1]));
  if (displacement != nullptr)
    feed(kDisplacement, *displacement, have_drive_speed_ && turning(drive_speed_));
  uint8_t m = 0;
  for (int i = 0; i < kCount; ++i) {
    if (ch_[static_cast<std::size_t>(i)].moving >= static_cast<uint32_t>(s_.stuck_cycles))
      m |= static_cast<uint8_t>(1u << i);
  }
  return mask_ = m;
}

void StuckSensorMonitor::reset() noexcept {
  ch_ = {};
  drive_speed_ = 0.0;
  have_drive_speed_ = false;
  mask_ = 0;
}

}  // namespace rigdrive::daemon
