#include "rigdrive/hal/master/node_drivers.hpp"

namespace rigdrive::hal {

void Cia402DriveDriver::on_pdo(const PdoSlot& slot, const std::array<int64_t, kSignalCount>& counts,
                               uint32_t fresh_slots, int64_t t_ns) noexcept {
  for (uint8_t i = 0; i < slot.count; ++i) {
    const Signal sig = slot.fields[i].signal;
    const int64_t c = counts[index(sig)];
    switch (sig) {
      case Signal::statusword:
        s_.statusword = static_cast<uint16_t>(c);
        s_.statusword_seen = true;
        break;
      case Signal::drive_position:
        s_.position_rad = table_.to_si(sig, c);
        break;
      case Signal::drive_velocity:
        s_.velocity_rad_s = table_.to_si(sig, c);
        break;
      case Signal::torque_actual:
        s_.torque_actual_nm =
            static_cast<double>(table_.sign(sig)) *
                scaling::permille_to_torque_nm(static_cast<int32_t>(c), torque_scale_) +
            table_.offset(sig);
        break;
      default:
        break;
    }
  }
  const auto in = [&](Signal sig) {
    const int n = table_.slot_of(sig);
    return n == kNoSlot || ((fresh_slots >> n) & 1u) != 0;
  };
  const bool status = in(Signal::statusword) && in(Signal::drive_position);
  const bool motion = in(Signal::drive_velocity) && in(Signal::torque_actual);
  if (status && !s_.status_fresh) s_.status_sample_ns = t_ns;
  if (motion && !s_.motion_fresh) s_.motion_sample_ns = t_ns;
  s_.status_fresh = status;
  s_.motion_fresh = motion;
}

CanFrame Cia402DriveDriver::write(cia402::Goal goal, double torque_nm) noexcept {
  controlword_ = cia402::next_controlword(s_.statusword, goal, controlword_);
  std::array<int64_t, kSignalCount> counts{};
  counts[index(Signal::controlword)] = controlword_;
  const double signed_nm = static_cast<double>(table_.sign(Signal::target_torque)) *
                           (torque_nm - table_.offset(Signal::target_torque));
  counts[index(Signal::target_torque)] = scaling::torque_nm_to_permille(signed_nm, torque_scale_);
  return table_.pack_tx(counts);
}

}  // namespace rigdrive::hal
