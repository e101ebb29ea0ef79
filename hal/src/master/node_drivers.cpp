#include "rigdrive/hal/master/node_drivers.hpp"

namespace rigdrive::hal {

void Cia402DriveDriver::on_pdo(const DriveTpdo1& m, int64_t t_ns) noexcept {
  s_.status_fresh = true;
  s_.statusword_seen = true;
  s_.statusword = m.statusword;
  s_.position_rad = scaling::counts_to_rad(m.position_counts);
  s_.status_sample_ns = t_ns;
}

void Cia402DriveDriver::on_pdo(const DriveTpdo2& m, int64_t t_ns) noexcept {
  s_.motion_fresh = true;
  s_.velocity_rad_s = scaling::counts_per_s_to_radps(m.velocity_counts_per_s);
  s_.torque_actual_nm = scaling::permille_to_torque_nm(m.torque_permille, torque_scale_);
  s_.motion_sample_ns = t_ns;
}

CanFrame Cia402DriveDriver::write(cia402::Goal goal, double torque_nm) noexcept {
  controlword_ = cia402::next_controlword(s_.statusword, goal, controlword_);
  DriveRpdo rp;
  rp.controlword = controlword_;
  rp.target_torque_permille = scaling::torque_nm_to_permille(torque_nm, torque_scale_);
  return encode(rp, ids_);
}

EncoderSignals scale(const EncoderTpdo& m) noexcept {
  EncoderSignals s;
  s.angle_rad = scaling::counts_to_rad(m.position_counts);
  s.rate_rad_s = scaling::counts_per_s_to_radps(m.velocity_counts_per_s);
  return s;
}

DisplacementSignals scale(const DisplacementTpdo& m) noexcept {
  DisplacementSignals s;
  s.x_m = scaling::nm_to_metres(m.x_nm);
  s.y_m = scaling::nm_to_metres(m.y_nm);
  return s;
}

}  // namespace rigdrive::hal
