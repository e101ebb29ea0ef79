// The rig file (config/rigs/NAME.json, docs/rigs.md): the one description of a rig. Its keys are
// the model's parameter names (rig_params.hpp, SI units) plus the drive's limits, the operating
// speed and whether the rig has lateral motion at all. A key left out keeps the paper's value;
// an unknown key is an error. The simulator is built from it (plant_params), every controller
// designs from it (rigdrive::control), and the daemon takes its limits from it.
//
// Pure data (the file is read by rig_file.hpp): no JSON, no I/O, no globals.
#pragma once

#include <numbers>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "rigdrive/common/rig_params.hpp"

namespace rigdrive::rig {

struct Rig {
  Params model;                       // the model's parameters (paper Table I by default)
  double torque_limit_nm = 0.1;       // |torque| the drive may apply to the string [N*m]
  double slew_limit_nm_per_s = 20.0;  // |d torque / dt| [N*m/s]; 0 = unlimited
  double ref_speed_rad_s = std::numbers::pi / 6.0;  // operating speed (5 rpm on the paper's rig)
  // The gearbox between motor and string (a top drive's): motor turns per string turn, and the
  // share of the motor's torque that reaches the string (string torque = motor torque x ratio x
  // efficiency). Every other number here is on the string's side: torque_limit_nm is the
  // string's, I2 the inertia the string sees (the motor's reflected, ratio^2 x J_motor, in it).
  // The drive's own units (its position, velocity and torque objects) are the motor's; the signal
  // map's table (hal/codec/signal_map.hpp, Gear) is the one place they are converted.
  double gear_ratio = 1.0;
  double gear_efficiency = 1.0;
  // false: no lateral motion to model or measure (a field string: no displacement probes). The
  // plant is then the torsional pair (theta, alpha) alone: plant_params() removes the rotor's
  // lateral terms, and no lateral key may be given.
  bool lateral = true;
  // (A rig file's "description", free text on where the numbers come from, is read and checked
  // but not kept: a rig is its numbers.)
};

// Whole-rig consistency beyond each parameter's own range: positive inertias and stiffness,
// a torque limit > 0, a speed > 0. Returns the first problem, naming the key and the value.
[[nodiscard]] std::optional<std::string> validate(const Rig& r);

// The simulator's parameters: the model's, with the lateral terms removed when !lateral (no
// unbalance, no bending springs, the rotor centre at rest on the axis), so the 4-DOF model
// reduces exactly to the torsional pair I1 -- K_tor, damping_tor -- I2.
[[nodiscard]] Params plant_params(const Rig& r);

// --- the rig's own scales (what the designs are normalised by; docs/rigs.md) ---
// Inertia the motor torque accelerates on alpha: 1/g4 = I2 + e^2 m m_b / (m + m_b) (with
// lateral motion), I2 without.
[[nodiscard]] double rotor_inertia_kgm2(const Rig& r);
// Both ends together, I1 + J: what a rigid rotation accelerates.
[[nodiscard]] double drive_inertia_kgm2(const Rig& r);
// The free-free torsion mode sqrt(K_tor (1/I1 + 1/J)) [rad/s].
[[nodiscard]] double torsion_mode_rad_s(const Rig& r);
// The bit mode with the drive end held, sqrt(K_tor / I1) [rad/s] (the stick-slip frequency).
[[nodiscard]] double bit_mode_rad_s(const Rig& r);
// Radial clearance (D - d) / 2 [m].
[[nodiscard]] double clearance_m(const Rig& r);
// The rotor centre's radius at rest and in the reference: that fraction of the clearance, 0
// without lateral motion.
[[nodiscard]] double reference_rho_m(const Rig& r);

}  // namespace rigdrive::rig
