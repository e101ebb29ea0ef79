// Public interface of the rigdrive control library.
//
// The library is pure computation: no CAN, no files, no clocks, no logging. A Controller is built
// (may allocate) from a ControllerSettings, then step() is called once per control period from the
// real-time thread; step() never allocates, never throws and never returns a non-finite torque.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "rigdrive/common/rig.hpp"
#include "rigdrive/common/state_index.hpp"

namespace rigdrive::control {

// [rho theta phi alpha rho_dot theta_dot phi_dot alpha_dot], SI units (m, rad, m/s, rad/s); indexed
// by state::Coord and state::Rate (rigdrive/common/state_index.hpp).
// Angles are continuous (not wrapped): theta and alpha grow with the rotation.
using StateVec = Eigen::Matrix<double, 8, 1>;
using Vec4 = Eigen::Matrix<double, 4, 1>;
using Mat8 = Eigen::Matrix<double, 8, 8>;

inline constexpr int kStateDim = 8;
inline constexpr int kDof = 4;

enum class Fault : std::uint8_t {
  none = 0,
  non_finite_input = 1,  // x or t contained NaN/Inf: torque forced to 0
  non_finite_internal =
      2,  // an intermediate (F^, G^, u, Theta) became NaN/Inf: torque 0, Theta restored
};
[[nodiscard]] const char* fault_name(Fault f) noexcept;

struct ControlInput {
  double t_s = 0.0;  // time since the controller was started/reset (monotonic, seconds)
  StateVec x = StateVec::Zero();
};

struct ControlOutput {
  double torque_nm = 0.0;           // command after saturation and slew limit; 0 on fault
  double torque_raw_nm = 0.0;       // the law's command before saturation (0 on fault)
  StateVec x_r = StateVec::Zero();  // reference state at t_s
  StateVec e = StateVec::Zero();    // tracking error x - x_r
  Fault fault = Fault::none;
  bool saturated = false;  // torque or slew limit active this step
};

enum class LawVariant : std::uint8_t {
  proof,    // signs required by the Lyapunov proof (41)-(49): u_h = -R^-1 B^T P e / (2(1-kappa_g))
  literal,  // signs as printed in (33)/(36): u_h = +R^-1 B^T P e / (2(1-kappa_g))
};

enum class ThetaBound : std::uint8_t {
  none,        // no parameter bound (the paper)
  projection,  // project Theta back onto the ball ||Theta|| <= bound after every update
  sigma,       // sigma-modification: Theta_dot -= sigma_mod * gamma * Theta
};

// Where the law's linear gains come from (docs/control.md, "Design for the period").
enum class Design : std::uint8_t {
  sampled,  // the torsion channel designed for period_s and delay_s (discrete Riccati)
  paper,    // the paper's continuous-time K, P and u_h, held over the period
};

// How the fuzzy H-infinity step is computed; both give the same result (within 1e-12 relative,
// tested). `reference` is the implementation before issue 13, kept for the test and the benchmark.
enum class Kernel : std::uint8_t {
  fast,       // vectorised memberships, pair outer products, column-wise adaptation
  reference,  // scalar exp per membership, rules one by one, every column every step
};

struct InputRange {
  double min = 0.0;
  double max = 1.0;
  bool periodic = false;  // angles: circular distance, centres spread over [min, max)
};

struct SpeedSetpoint {
  double t_s = 0.0;          // time from which the new target applies
  double speed_rad_s = 0.0;  // target rotation speed of stator and rotor
};

// A setting left at kFromRig is derived from the rig (with_rig_defaults, docs/control.md
// "Defaults from the rig"): the designs scale with the rig they are given.
inline constexpr double kFromRig = std::numeric_limits<double>::quiet_NaN();

// Every parameter of the controllers. Plain data; validate() says whether it is usable.
struct ControllerSettings {
  // What the controller believes the rig is (the rig file): every design and every default
  // marked kFromRig derive from it, and its torque and slew limits are the actuator's.
  rig::Rig rig;
  // --- adaptive fuzzy H-infinity law (paper section III/IV) ---
  LawVariant law = LawVariant::proof;
  Design design = Design::sampled;
  // sampled design: LQ weights of the torsion channel, per second of the sampled cost
  // (Bryson's rule on the rig's scales unless set; docs/control.md)
  double lq_q_angle = kFromRig;   // on e_theta^2 and e_alpha^2 [1/rad^2]
  double lq_q_speed = kFromRig;   // on e_theta_dot^2 and e_alpha_dot^2 [1/(rad/s)^2]
  double lq_r_torque = kFromRig;  // on u^2 [1/(N m)^2]; doubled (or halved) until margins hold
  bool loop_check = true;         // make_controller refuses a design whose sampled loop fails
  Kernel kernel = Kernel::fast;
  std::array<double, 4> k1{50.5, 45.3, 40.7, 65.3};  // K = [diag(k1) diag(k2)]
  std::array<double, 4> k2{10.1, 9.0, 8.1, 13.1};
  bool solve_p = false;  // false: use p1..p4 below (paper); true: solve the Riccati equation
  std::array<double, 4> p1{4.1447, 3.7940, 3.4977, 5.2817};
  std::array<double, 4> p2{1.2026, 1.0846, 0.9781, 1.5049};  // off-diagonal block (= p3)
  std::array<double, 4> p4{2.2219, 2.1914, 2.1610, 1.2659};
  double rho_att = 0.1;       // H-infinity attenuation level rho (0 < rho < 1)
  double r_scale = 0.1;       // R = r_scale * rho^2 * I
  double q_weight = 0.01;     // Q = q_weight * I
  double gamma_f = kFromRig;  // [1/s]; the paper's 9 on its rig
  double gamma_g = kFromRig;  // the paper's 0.1 on its rig
  double kappa_f = kFromRig;  // [rad/s^2]; the paper's 0.04 on its rig
  double kappa_g = 0.03;
  double boundary_layer = 0.0;  // 0: sgn() as printed; > 0: sat(s / boundary_layer)
  double g_reg = kFromRig;      // damped pseudo-inverse: G^T / (G^T G + g_reg^2)
  // fuzzy basis
  int fuzzy_sets = 5;        // membership functions per input
  double fuzzy_width = 0.5;  // Gaussian sigma as a fraction of the centre spacing
  // (rho around ref_rho, the speeds relative to the reference speed unless set)
  std::array<InputRange, 8> ranges{{{kFromRig, kFromRig, false},
                                    {0.0, 6.283185307179586, true},
                                    {-1.0, 1.0, false},
                                    {0.0, 6.283185307179586, true},
                                    {kFromRig, kFromRig, false},
                                    {kFromRig, kFromRig, false},
                                    {kFromRig, kFromRig, false},
                                    {kFromRig, kFromRig, false}}};
  // adaptive parameters
  std::array<double, 4> theta_f_init{kFromRig, kFromRig, kFromRig, kFromRig};  // per output
  std::array<double, 4> theta_g_init{kFromRig, kFromRig, kFromRig, kFromRig};
  ThetaBound theta_bound = ThetaBound::projection;
  double theta_f_max = kFromRig;  // ||Theta_f|| bound (projection) / reference for sigma
  double theta_g_max = kFromRig;  // ||Theta_g|| bound
  double sigma_mod = 1e-3;
  // --- actuator (applies to every controller; the limits are the rig's) ---
  double period_s = 0.001;  // nominal control period (first step, dt clamp, design)
  double delay_s = 0.0;     // sample at SYNC -> torque applied, in [0, period_s] (design and check)
  // The same delay as a fraction of period_s, added to delay_s: a design that follows the period
  // (0.5 = the middle of the 0..T a real loop has; docs/control.md, "Delay").
  double delay_periods = 0.0;
  // --- PID rotor-speed baseline (paper ref. [9] class) ---
  // (kp, ki from the drive inertia and a bandwidth relative to the torsion mode unless set)
  double pid_kp = kFromRig;                 // N m per rad/s of rotor speed error
  double pid_ki = kFromRig;                 // N m per rad
  double pid_kd = 0.0;                      // N m per rad/s^2 (derivative of the measurement)
  double pid_integral_limit_nm = kFromRig;  // anti-windup clamp (the torque limit)
  double pid_inertia_ff = 0.0;              // kg m^2, reference-acceleration feed-forward
  // --- whirl damping (afhinf-whirl, pid-whirl; docs/whirl-damping.md) ---
  double whirl_gain_ns = kFromRig;        // u_w = gain * s_w [N*m per m/s]
  double whirl_torque_max_nm = kFromRig;  // bound of the damping share alone
  double whirl_filter_s = 0.0;            // low-pass on s_w; 0 = none
  double whirl_decouple_s = kFromRig;     // inner law shown x minus the damping's effect; 0 = off
  double whirl_inertia_kgm2 = kFromRig;   // drive inertia of that prediction (I1 + J)
  // --- torsional (stick-slip) damping (pid-softspeed, *-torsion; docs/stick-slip.md) ---
  double softspeed_impedance_scale = 1.0;   // pid-softspeed kp = scale * sqrt(K_tor I1)
  double softspeed_freq_rad_s = 0.0;        // tuned frequency; 0 = sqrt(K_tor / I1) (bit mode)
  double torsion_gain_nms = kFromRig;       // u_t = -gain (alpha_dot - theta_dot) [N*m per rad/s]
  double torsion_torque_max_nm = kFromRig;  // bound of the twist damping share alone
  // --- open loop ---
  double open_loop_torque_nm = kFromRig;  // Table I's 1.02e-2 on its rig
  // --- reference generator (the speed is the rig's ref_speed_rad_s) ---
  double ref_rho_m = kFromRig;           // the paper's 19 mm on its rig; 0 without lateral motion
  double ref_accel_rad_s2 = 0.0;         // ramp rate between set-points; 0 = step (the paper)
  std::vector<SpeedSetpoint> setpoints;  // optional later set-points (sorted by time)
};

// The settings with every kFromRig value derived from s.rig (others as they are). Idempotent;
// make_controller, validate and check_loop apply it themselves.
[[nodiscard]] ControllerSettings with_rig_defaults(const ControllerSettings& s);

// Parse and apply one NAME=VALUE pair (names as in docs/control.md, e.g. "gamma_f", "k1",
// "k1.2", "law", "theta_bound", "setpoints"). Returns an error text on an unknown name or a bad
// value; leaves settings unchanged in that case.
[[nodiscard]] std::optional<std::string> apply_setting(ControllerSettings& s, std::string_view name,
                                                       std::string_view value);
// Convenience: "NAME=VALUE".
[[nodiscard]] std::optional<std::string> apply_setting(ControllerSettings& s,
                                                       std::string_view assignment);
// For a setting that moved into the rig file (nominal_*, torque_limit_nm, slew_limit_nm_per_s,
// ref_speed_rad_s): the error that says which rig key replaces it; nullopt for any other name.
[[nodiscard]] std::optional<std::string> moved_to_rig(std::string_view name);
// Names accepted by apply_setting (for usage text).
[[nodiscard]] std::vector<std::string> setting_names();

// Checks ranges and the design conditions: A = A0 - BK Hurwitz, P symmetric positive definite
// and satisfying the Riccati inequality (38) (or solvable when solve_p). Error names the
// failed condition.
[[nodiscard]] std::optional<std::string> validate(const ControllerSettings& s);
// validate(s), then the sampled closed loop of the named controller at period_s and delay_s
// (control/sampled.hpp: check_loop): unstable, gain margin < 6 dB or phase margin < 30 deg is an
// error naming T, the spectral radius, the margins and the longest period that would hold.
[[nodiscard]] std::optional<std::string> validate(std::string_view name,
                                                  const ControllerSettings& s);

struct ThetaShape {
  int rules = 0;    // basis functions per output
  int outputs = 0;  // approximated functions (4)
  [[nodiscard]] int size() const noexcept { return rules * outputs; }
};

class Controller {
 public:
  virtual ~Controller() = default;
  Controller() = default;
  Controller(const Controller&) = delete;
  Controller& operator=(const Controller&) = delete;

  // One control period. Real-time safe: no allocation, no exceptions, no I/O.
  virtual ControlOutput step(const ControlInput& in) noexcept = 0;
  // Back to the initial state (Theta to its initial value, integrators and slew memory cleared).
  virtual void reset() noexcept = 0;
  [[nodiscard]] virtual std::string_view name() const noexcept = 0;

  // Adaptive parameters for persistence. Layout: column-major rules x outputs, i.e.
  // [theta_1; theta_2; theta_3; theta_4] as in the paper. Empty for non-adaptive controllers.
  [[nodiscard]] virtual ThetaShape theta_shape() const noexcept { return {}; }
  [[nodiscard]] virtual std::span<const double> theta_f() const noexcept { return {}; }
  [[nodiscard]] virtual std::span<const double> theta_g() const noexcept { return {}; }
  // False (and nothing changed) if the size does not match theta_shape() or a value is not finite.
  virtual bool set_theta_f(std::span<const double> v) noexcept { return v.empty(); }
  virtual bool set_theta_g(std::span<const double> v) noexcept { return v.empty(); }
  [[nodiscard]] virtual double theta_f_norm() const noexcept { return 0.0; }
  [[nodiscard]] virtual double theta_g_norm() const noexcept { return 0.0; }
  // True when both parameter vectors are inside their configured bound (always for none/pid).
  [[nodiscard]] virtual bool theta_in_bound() const noexcept { return true; }
};

// Names the factory knows: "none", "pid", "afhinf", "afhinf-literal" (+ any registered later).
[[nodiscard]] std::vector<std::string> controller_names();

// Builds a controller. Returns nullptr and fills *error (if given) on an unknown name or on
// settings that fail validate(). "afhinf-literal" forces law = literal and no Theta bound.
[[nodiscard]] std::unique_ptr<Controller> make_controller(std::string_view name,
                                                          const ControllerSettings& s,
                                                          std::string* error = nullptr);

}  // namespace rigdrive::control
