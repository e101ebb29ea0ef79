#pragma once
// Physical parameters of the 4-DOF drill-string model (the model keys of a rig file,
// rigdrive/common/rig.hpp) (paper Table I, SI units, with the
// table's unit typos fixed: D, d, rho0 are metres, K_tor is N*m/rad). See docs/model.md.

#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace rigdrive::rig {

struct Params {
  double m_kg = 0.708;              // rotor mass m
  double m_b_kg = 7e-3;             // unbalanced mass m_b on the rotor
  double I1_kgm2 = 5.9e-3;          // stator moment of inertia I1
  double I2_kgm2 = 1.9e-3;          // rotor moment of inertia I2
  double K_r_n_per_m = 27.2;        // radial bending stiffness K_r
  double K_t_n_per_m = 27.2;        // tangential bending stiffness K_t (V = K_t (rho*phi)^2 / 2)
  double K_tor_nm_per_rad = 4.69;   // torsion stiffness K_tor between stator and rotor
  double K_p_n_per_m = 2.7e5;       // outer-shell contact stiffness K_p
  double D_m = 0.191;               // outer shell inner diameter D
  double d_m = 0.152;               // rotor diameter d
  double rho0_m = 1e-3;             // unstressed radial position rho0
  double e_m = 0.02;                // eccentricity of m_b (not in the paper: see docs/model.md)
  double mu = 0.3;                  // Coulomb friction coefficient rotor/shell (not in the paper)
  double damping_r_ns_per_m = 0.0;  // viscous damping on rho_dot (paper: none)
  double damping_t_ns_per_m = 0.0;  // viscous damping on the whirl speed rho*(theta_dot+phi_dot)
  double damping_tor_nms_per_rad = 0.0;  // viscous damping on alpha_dot - theta_dot
  // Model choices (flags, 0 or 1; docs/model.md section 2a):
  // lateral_polar: 0 = rotor centre integrated in Cartesian coordinates (regular on the axis,
  // default), 1 = the paper's polar coordinates (singular at rho = 0).
  double lateral_polar = 0.0;
  // bending_chord: 0 = the paper's small-angle bending K_t (rho phi)^2 / 2 (default),
  // 1 = the chord form K_t rho^2 (1 - cos phi), 2*pi-periodic in phi, equal to it to 2nd order.
  double bending_chord = 0.0;
  // Bit-rock torque on the stator theta (docs/stick-slip.md); off while bit_wob_n = 0.
  double bit_wob_n = 0.0;              // weight on bit W [N]
  double bit_radius_m = 0.01;          // bit radius R_b [m]
  double bit_mu_static = 0.8;          // mu_s (Navarro-Lopez & Cortes 2007)
  double bit_mu_coulomb = 0.5;         // mu_c
  double bit_gamma_s_per_rad = 0.9;    // gamma_b: velocity-weakening rate [s/rad]
  double bit_stick_band_rad_s = 1e-3;  // Karnopp band: |theta_dot| below it counts as stuck

  // Radial clearance delta = (D - d) / 2: contact when rho > delta (eq. 10-11).
  [[nodiscard]] double clearance_m() const { return 0.5 * (D_m - d_m); }
  // Rotor radius R = d / 2 (lever arm of the tangential contact force).
  [[nodiscard]] double rotor_radius_m() const { return 0.5 * d_m; }
  [[nodiscard]] double total_mass_kg() const { return m_kg + m_b_kg; }
  [[nodiscard]] bool polar() const { return lateral_polar != 0.0; }
  [[nodiscard]] bool chord_bending() const { return bending_chord != 0.0; }
  [[nodiscard]] bool bit_active() const { return bit_wob_n > 0.0; }
};

// Names accepted by set_param/get_param (the paper's symbols): m, m_b, I1, I2, K_r, K_t, K_tor,
// K_p, D, d, rho0, e, mu, damping_r, damping_t, damping_tor, "damping" (sets all three),
// lateral_polar, bending_chord (flags 0/1) and the bit_* parameters.
[[nodiscard]] std::span<const std::string_view> param_names();

// Sets one parameter by name. Returns an error message (naming the parameter and listing the
// valid names, or saying why the value is invalid) instead of changing anything on failure.
[[nodiscard]] std::optional<std::string> set_param(Params& p, std::string_view name, double value);

// Parses "NAME=VALUE" (as given to --set) and applies it.
[[nodiscard]] std::optional<std::string> set_param_assignment(Params& p, std::string_view text);

// Value of a parameter by name (nullopt for an unknown name; "damping" is not readable).
[[nodiscard]] std::optional<double> get_param(const Params& p, std::string_view name);

// Checks the whole set for consistency (positive masses/inertias/stiffnesses, D > d, mu >= 0,
// damping >= 0, all finite). Returns the first problem found.
[[nodiscard]] std::optional<std::string> validate(const Params& p);

}  // namespace rigdrive::rig
