#include "rigdrive/control/sampled.hpp"

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <numbers>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "rigdrive/control/design.hpp"

namespace rigdrive::control {
namespace {

using Mat = Eigen::MatrixXd;
using CMat = Eigen::MatrixXcd;
using Mat5 = Eigen::Matrix<double, 5, 5>;

// Zero-order hold of (a, b) over h: e^{a h} and the integral of e^{a s} b over [0, h].
std::pair<Eigen::Matrix4d, Eigen::Vector4d> zoh(const Eigen::Matrix4d& a, const Eigen::Vector4d& b,
                                                double h) {
  Mat5 m = Mat5::Zero();
  m.topLeftCorner<4, 4>() = a * h;
  m.topRightCorner<4, 1>() = b * h;
  const Mat5 e = m.exp();
  return {e.topLeftCorner<4, 4>(), e.topRightCorner<4, 1>()};
}

// Design targets: the check's minimum plus a reserve for a +-20 % plant.
constexpr double kDesignGainMarginDb = kMinGainMarginDb + 2.0;
constexpr double kDesignPhaseMarginDeg = kMinPhaseMarginDeg + 10.0;
constexpr int kMaxDoublings = 24;
// Inside its boundary layer the switching term may add at most this fraction of the LQ gain.
constexpr double kLayerGainFraction = 0.2;
// Worst case of sum(xi^2) for a partition of unity: the adaptation's integrator gain bound.
constexpr double kXiSquaredMax = 1.0;

double mag_db(double k) {
  return 20.0 * std::log10(k);
}

// Damped pseudo-inverse of the initial G^ = Xi Theta_g(0) (a partition of unity: G^_j = init_j).
Eigen::Vector4d initial_g_star(const ControllerSettings& s) {
  Eigen::Vector4d g(s.theta_g_init[0], s.theta_g_init[1], s.theta_g_init[2], s.theta_g_init[3]);
  return g / (g.squaredNorm() + s.g_reg * s.g_reg);
}

double max_switching_gain(const ControllerSettings& s) {
  // M_e = kappa_f + kappa_g |v0| with |v0| at most what the torque limit can accelerate.
  return s.kappa_f + s.kappa_g * nominal_g4(s) * s.rig.torque_limit_nm;
}

// Sampled afhinf with its switching layer and Theta_f adaptation, linearised for the check.
// g_star4: the pseudo-inverse's alpha entry the loop really runs with.
LinearController sampled_linear(const ControllerSettings& s, const SampledDesign& d,
                                double g_star4) {
  const double g4 = nominal_g4(s);
  const double layer_gain =
      d.boundary_layer > 0.0 ? max_switching_gain(s) / ((1.0 - s.kappa_g) * d.boundary_layer) : 0.0;
  const bool adapt = s.gamma_f > 0.0;
  const int nc = adapt ? 2 : 1;
  LinearController c;
  c.a = Mat::Zero(nc, nc);
  c.b = Mat::Zero(nc, 4);
  c.c_out = Mat::Zero(1, nc);
  c.d = g_star4 * (-g4 * d.k_state - layer_gain * d.s_row);
  c.c_out(0, 0) = -g_star4 * g4 * d.k_prev;  // state 0: the previous feedback torque
  if (adapt) c.c_out(0, 1) = -g_star4;       // state 1: F^_alpha
  c.a.row(0) = c.c_out;
  c.b.row(0) = c.d;
  if (adapt) {
    c.a(1, 1) = 1.0;
    c.b.row(1) = s.period_s * s.gamma_f * kXiSquaredMax * d.s_row;
  }
  return c;
}

// The paper's continuous-time law held over the period: channels theta and alpha of
// u = G^* (-F^ + x_r'' - K e + u_h + u_s) (rho, phi are outside the torsion model).
LinearController paper_linear(const ControllerSettings& s) {
  const PResult p = design_p(s);
  const Eigen::Vector4d g_star = initial_g_star(s);
  const double sign = s.law == LawVariant::proof ? -1.0 : 1.0;
  const double uh_gain = sign / (s.r_scale * s.rho_att * s.rho_att) / (2.0 * (1.0 - s.kappa_g));
  const double layer_gain =
      s.boundary_layer > 0.0 ? s.kappa_f / ((1.0 - s.kappa_g) * s.boundary_layer) : 0.0;
  // z = the x components theta, alpha, theta', alpha'
  constexpr int kIdx[4] = {state::kTheta, state::kAlpha, state::kThetaDot, state::kAlphaDot};
  const bool adapt = s.gamma_f > 0.0;
  const int nc = adapt ? 2 : 0;
  LinearController c;
  c.a = Mat::Identity(nc, nc);
  c.b = Mat::Zero(nc, 4);
  c.c_out = Mat::Zero(1, nc);
  c.d = Mat::Zero(1, 4);
  for (int ch = 0; ch < 2; ++ch) {  // ch 0: theta (dof 1), ch 1: alpha (dof 3)
    const int dof = ch == 0 ? 1 : 3;
    Vec4Row s_row;
    for (int i = 0; i < 4; ++i) s_row(i) = p.p(4 + dof, kIdx[i]);
    Vec4Row k_row = Vec4Row::Zero();
    k_row(ch) = s.k1[static_cast<std::size_t>(dof)];
    k_row(2 + ch) = s.k2[static_cast<std::size_t>(dof)];
    const double gs = g_star(dof);
    c.d += gs * (-k_row + (uh_gain - layer_gain) * s_row);
    if (adapt) {
      c.c_out(0, ch) = -gs;
      c.b.row(ch) = s.period_s * s.gamma_f * kXiSquaredMax * s_row;
    }
  }
  return c;
}

// PI on the rotor speed error, D on the measured rotor speed.
LinearController pid_linear_impl(const ControllerSettings& s) {
  const double t = s.period_s;
  LinearController c;
  c.a = Mat::Zero(2, 2);
  c.a(0, 0) = 1.0;  // state 0: integral torque, state 1: previous alpha_dot error
  c.b = Mat::Zero(2, 4);
  c.b(0, 3) = -s.pid_ki * t;
  c.b(1, 3) = 1.0;
  c.c_out = Mat::Zero(1, 2);
  c.c_out(0, 0) = 1.0;
  c.c_out(0, 1) = s.pid_kd / t;
  c.d = Mat::Zero(1, 4);
  c.d(0, 3) = -s.pid_kp - s.pid_kd / t;
  return c;
}

// Closed loop with the actuator gain k: plant [x_p], controller [c].
struct LoopMatrices {
  Mat ap, bp, c_a, c_b, c_c, c_d;  // c_d acts on the first ny plant states
  int ny = 0;
};

Mat closed_loop(const LoopMatrices& l, double k) {
  const Eigen::Index np = l.ap.rows();
  const Eigen::Index nc = l.c_a.rows();
  Mat d_full = Mat::Zero(1, np);
  d_full.leftCols(l.ny) = l.c_d;
  Mat b_full = Mat::Zero(nc, np);
  b_full.leftCols(l.ny) = l.c_b;
  Mat m = Mat::Zero(np + nc, np + nc);
  m.topLeftCorner(np, np) = l.ap + k * l.bp * d_full;
  m.topRightCorner(np, nc) = k * l.bp * l.c_c;
  m.bottomLeftCorner(nc, np) = b_full;
  m.bottomRightCorner(nc, nc) = l.c_a;
  return m;
}

double spectral_radius(const Mat& m) {
  if (m.rows() == 0) return 0.0;
  Eigen::EigenSolver<Mat> es(m, false);
  if (es.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
  return es.eigenvalues().cwiseAbs().maxCoeff();
}

// The least damping ratio of the eigenvalues z of m as continuous poles s = ln(z) / T: a pole
// at z = 0 or z = 1 counts as fully damped (1).
double min_damping_ratio(const Mat& m, double period_s) {
  if (m.rows() == 0) return 1.0;
  Eigen::EigenSolver<Mat> es(m, false);
  if (es.info() != Eigen::Success) return 0.0;
  double zeta = 1.0;
  for (const std::complex<double> z : es.eigenvalues()) {
    if (std::abs(z) < 1e-12) continue;
    const std::complex<double> sp = std::log(z) / period_s;
    if (std::abs(sp) < 1e-12) continue;
    zeta = std::min(zeta, -sp.real() / std::abs(sp));
  }
  return zeta;
}

// L(e^{jw}) = -C(z) P(z) at the actuator.
std::complex<double> loop_gain(const LoopMatrices& l, double w) {
  const std::complex<double> z = std::polar(1.0, w);
  const Eigen::Index np = l.ap.rows();
  const Eigen::Index nc = l.c_a.rows();
  const CMat zp = z * CMat::Identity(np, np) - l.ap.cast<std::complex<double>>();
  const CMat px = zp.partialPivLu().solve(l.bp.cast<std::complex<double>>()).topRows(l.ny);
  CMat cz = l.c_d.cast<std::complex<double>>();
  if (nc > 0) {
    const CMat zc = z * CMat::Identity(nc, nc) - l.c_a.cast<std::complex<double>>();
    cz += l.c_c.cast<std::complex<double>>() *
          zc.partialPivLu().solve(l.c_b.cast<std::complex<double>>());
  }
  return -(cz * px)(0, 0);
}

double phase_margin_deg(const LoopMatrices& l) {
  constexpr int kGrid = 800;
  const double w_lo = 1e-5;
  const double w_hi = std::numbers::pi * (1.0 - 1e-9);
  const double ratio = std::pow(w_hi / w_lo, 1.0 / (kGrid - 1));
  double pm = 180.0;
  double w_prev = w_lo;
  double f_prev = std::abs(loop_gain(l, w_prev)) - 1.0;
  for (int i = 1; i < kGrid; ++i) {
    const double w = i == kGrid - 1 ? w_hi : w_prev * ratio;
    const double f = std::abs(loop_gain(l, w)) - 1.0;
    if ((f_prev > 0.0) != (f > 0.0) && std::isfinite(f) && std::isfinite(f_prev)) {
      double a = w_prev, b = w, fa = f_prev;
      for (int it = 0; it < 40; ++it) {
        const double mid = 0.5 * (a + b);
        const double fm = std::abs(loop_gain(l, mid)) - 1.0;
        if ((fm > 0.0) == (fa > 0.0)) {
          a = mid;
          fa = fm;
        } else {
          b = mid;
        }
      }
      const std::complex<double> lc = loop_gain(l, 0.5 * (a + b));
      pm = std::min(pm, std::abs(std::arg(-lc)) * 180.0 / std::numbers::pi);
    }
    w_prev = w;
    f_prev = f;
  }
  return pm;
}

// Largest (or smallest) actuator gain factor that keeps the loop stable, from 1 outwards:
// doubling (halving) to bracket, then bisection on log k.
double gain_limit(const LoopMatrices& l, bool up) {
  constexpr double kCap = 100.0;  // 40 dB: "more than enough" is reported as 40 dB
  auto stable = [&](double k) { return spectral_radius(closed_loop(l, k)) < 1.0; };
  double good = 1.0;
  double bad = 0.0;
  for (double k = up ? 2.0 : 0.5;; k = up ? k * 2.0 : k * 0.5) {
    if (up ? k > kCap : k < 1.0 / kCap) return up ? kCap : 1.0 / kCap;
    if (!stable(k)) {
      bad = k;
      break;
    }
    good = k;
  }
  for (int it = 0; it < 30; ++it) {
    const double mid = std::sqrt(good * bad);
    if (stable(mid)) {
      good = mid;
    } else {
      bad = mid;
    }
  }
  return good;
}

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

// x rounded down to three significant digits (a period printed so must still hold).
double floor_3_digits(double x) {
  if (!(x > 0.0)) return x;
  const double scale = std::pow(10.0, std::floor(std::log10(x)) - 2.0);
  return std::floor(x / scale * (1.0 + 1e-12)) * scale;
}

std::string describe(const LoopMargins& m) {
  return "spectral radius " + fmt("%.4f", m.spectral_radius) + ", gain margin +" +
         fmt("%.1f", m.gain_margin_up_db) + "/-" + fmt("%.1f", m.gain_margin_down_db) +
         " dB, phase margin " + fmt("%.1f", m.phase_margin_deg) + " deg";
}

}  // namespace

TorsionModel nominal_torsion(const ControllerSettings& s) {
  return {s.rig.model.I1_kgm2, rig::rotor_inertia_kgm2(s.rig), s.rig.model.K_tor_nm_per_rad};
}

SampledPlant sample_torsion(const TorsionModel& m, double period_s, double delay_s) {
  Eigen::Matrix4d a = Eigen::Matrix4d::Zero();
  a(0, 2) = 1.0;
  a(1, 3) = 1.0;
  const double w1 = m.k_tor_nm_per_rad / m.i1_kgm2;
  const double w2 = m.k_tor_nm_per_rad / m.j_kgm2;
  a(2, 0) = -w1;
  a(2, 1) = w1;
  a(3, 0) = w2;
  a(3, 1) = -w2;
  const Eigen::Vector4d b(0.0, 0.0, 0.0, 1.0 / m.j_kgm2);
  const double tau = std::clamp(delay_s, 0.0, period_s);
  SampledPlant p;
  p.phi = zoh(a, b, period_s).first;
  const auto [phi_late, g_late] = zoh(a, b, period_s - tau);
  const auto [phi_tau, g_tau] = zoh(a, b, tau);
  (void)phi_tau;
  p.g_now = g_late;
  p.g_prev = phi_late * g_tau;
  return p;
}

std::optional<Eigen::MatrixXd> solve_dare(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                                          const Eigen::MatrixXd& q, const Eigen::MatrixXd& r) {
  const Eigen::Index n = a.rows();
  const Mat eye = Mat::Identity(n, n);
  Mat ak = a;
  Mat gk = b * r.ldlt().solve(b.transpose());
  Mat hk = q;
  bool converged = false;
  for (int it = 0; it < 200 && !converged; ++it) {
    Eigen::PartialPivLU<Mat> w(eye + gk * hk);
    const Mat wa = w.solve(ak);
    const Mat wg = w.solve(gk);
    const Mat h_next = hk + ak.transpose() * hk * wa;
    gk = gk + ak * wg * ak.transpose();
    ak = ak * wa;
    if (!h_next.allFinite()) return std::nullopt;
    converged = (h_next - hk).norm() <= 1e-14 * std::max(1.0, h_next.norm());
    hk = h_next;
  }
  const Mat x = 0.5 * (hk + hk.transpose());
  const Mat btx = b.transpose() * x;
  const Mat res =
      a.transpose() * x * a - (btx * a).transpose() * (r + btx * b).ldlt().solve(btx * a) + q - x;
  if (!converged || !(res.norm() <= 1e-8 * std::max(1.0, x.norm()))) return std::nullopt;
  return x;
}

LoopMargins loop_margins(const TorsionModel& m, double period_s, double delay_s,
                         const LinearController& c, double skip_phase_below_gm_db) {
  const SampledPlant p = sample_torsion(m, period_s, delay_s);
  // Coordinates w = [common angle, twist, theta', alpha'] (z = tw w): the common angle feeds
  // nothing back in the plant; when the controller ignores it too (a speed loop), it is a pure
  // integrator outside the loop and is left out (else it sits at z = 1 for ever).
  const double jsum = m.i1_kgm2 + m.j_kgm2;
  Eigen::Matrix4d tw = Eigen::Matrix4d::Identity();
  tw(0, 0) = 1.0;
  tw(0, 1) = -m.j_kgm2 / jsum;
  tw(1, 0) = 1.0;
  tw(1, 1) = m.i1_kgm2 / jsum;
  const Eigen::Matrix4d tw_inv = tw.inverse();
  const Eigen::Matrix4d phi_w = tw_inv * p.phi * tw;
  const Eigen::Vector4d g_now_w = tw_inv * p.g_now;
  const Eigen::Vector4d g_prev_w = tw_inv * p.g_prev;
  const Mat d_w = c.d * tw;
  const Mat b_w = c.b * tw;
  const double scale = std::max(1e-300, d_w.cwiseAbs().maxCoeff() + b_w.cwiseAbs().maxCoeff());
  const bool drop_common =
      d_w.col(0).cwiseAbs().maxCoeff() + b_w.col(0).cwiseAbs().maxCoeff() <= 1e-9 * scale;
  const int first = drop_common ? 1 : 0;
  const int ny = 4 - first;

  LoopMatrices l;
  l.ny = ny;
  l.ap = Mat::Zero(ny + 1, ny + 1);  // [w (ny), previous applied torque]
  l.ap.topLeftCorner(ny, ny) = phi_w.bottomRightCorner(ny, ny);
  l.ap.topRightCorner(ny, 1) = g_prev_w.tail(ny);
  l.bp = Mat::Zero(ny + 1, 1);
  l.bp.topRows(ny) = g_now_w.tail(ny);
  l.bp(ny, 0) = 1.0;
  l.c_a = c.a;
  l.c_b = b_w.rightCols(ny);
  l.c_c = c.c_out;
  l.c_d = d_w.rightCols(ny);

  LoopMargins out;
  const Mat cl = closed_loop(l, 1.0);
  out.spectral_radius = spectral_radius(cl);
  out.min_damping_ratio = min_damping_ratio(cl, period_s);
  if (!out.stable()) return out;
  out.gain_margin_up_db = mag_db(gain_limit(l, true));
  out.gain_margin_down_db = -mag_db(gain_limit(l, false));
  if (out.gain_margin_db() < skip_phase_below_gm_db) return out;
  out.phase_margin_deg = phase_margin_deg(l);
  return out;
}

double design_delay_s(const ControllerSettings& s) noexcept {
  return std::clamp(s.delay_s + s.delay_periods * s.period_s, 0.0, s.period_s);
}

SampledDesign design_sampled(const ControllerSettings& in) {
  const ControllerSettings s = with_rig_defaults(in);
  SampledDesign d;
  const TorsionModel m = nominal_torsion(s);
  const double t = s.period_s;
  const double tau = design_delay_s(s);
  const SampledPlant p = sample_torsion(m, t, tau);
  Mat aa = Mat::Zero(5, 5);  // [z; previous torque]
  aa.topLeftCorner(4, 4) = p.phi;
  aa.topRightCorner(4, 1) = p.g_prev;
  Mat ba = Mat::Zero(5, 1);
  ba.topRows(4) = p.g_now;
  ba(4, 0) = 1.0;
  Mat qa = Mat::Zero(5, 5);
  qa.diagonal() << s.lq_q_angle * t, s.lq_q_angle * t, s.lq_q_speed * t, s.lq_q_speed * t, 0.0;
  const double g_star4_nominal = 1.0 / nominal_g4(s);
  // The margin search goes both ways: up from lq_r_torque first (less gain, as before), then
  // down from it (a weight too large for the rig leaves too little gain to hold the margins).
  for (int step = 0; step <= 2 * kMaxDoublings; ++step) {
    const int dbl = step <= kMaxDoublings ? step : kMaxDoublings - step;
    const double r = std::ldexp(s.lq_r_torque, dbl);
    const Mat rr = Mat::Constant(1, 1, r * t);
    const auto x = solve_dare(aa, ba, qa, rr);
    if (!x) {
      d.error =
          "sampled design: the discrete Riccati equation did not converge at T = " + fmt("%g", t) +
          " s";
      return d;
    }
    const Mat k = (rr + ba.transpose() * (*x) * ba).ldlt().solve(ba.transpose() * (*x) * aa);
    d.k_state = k.leftCols(4);
    d.k_prev = k(0, 4);
    // B^T P z of the sampled design, scaled so that its alpha_dot weight is the paper's p4 of the
    // alpha channel: gamma_f and gamma_g keep the adaptation speed they have in the paper.
    const double p44 = (*x)(3, 3);
    d.s_row = x->row(3).leftCols(4) * (p44 > 0.0 ? s.p4[3] / p44 : 1.0);
    d.r_torque = r;
    d.r_doublings = dbl;
    auto holds = [&](const SampledDesign& cand) {
      const LoopMargins lm =
          loop_margins(m, t, tau, sampled_linear(s, cand, g_star4_nominal), kDesignGainMarginDb);
      return lm.stable() && lm.gain_margin_db() >= kDesignGainMarginDb &&
             lm.phase_margin_deg >= kDesignPhaseMarginDeg;
    };
    if (s.boundary_layer > 0.0) {
      d.boundary_layer = s.boundary_layer;
      if (holds(d)) return d;
      continue;
    }
    // Inside the layer, M_e/((1-kappa_g) phi) s acts as a linear gain: start where it adds
    // kLayerGainFraction of the LQ gain and widen the layer until the margins hold with it.
    const double kn = d.k_state.norm();
    const double layer0 = kn > 0.0
                              ? max_switching_gain(s) * d.s_row.norm() /
                                    ((1.0 - s.kappa_g) * nominal_g4(s) * kLayerGainFraction * kn)
                              : 1.0;
    for (double widen = 1.0; widen <= 1e6; widen *= 4.0) {
      d.boundary_layer = layer0 * widen;
      if (holds(d)) return d;
    }
  }
  d.error = "sampled design: no torque weight from lq_r_torque * 2^-" +
            std::to_string(kMaxDoublings) + " to * 2^" + std::to_string(kMaxDoublings) +
            " keeps the margins at T = " + fmt("%g", t) + " s";
  return d;
}

LinearController pid_linear(const ControllerSettings& s) {
  return pid_linear_impl(s);
}

std::optional<LinearController> afhinf_linear(const ControllerSettings& s) {
  if (s.design == Design::paper) return paper_linear(s);
  const SampledDesign d = design_sampled(s);
  if (d.error) return std::nullopt;
  return sampled_linear(s, d, initial_g_star(s)(3));
}

LoopCheck check_loop(std::string_view name, const ControllerSettings& s, bool find_longest) {
  LoopCheck out;
  out.period_s = s.period_s;
  out.delay_s = design_delay_s(s);
  const auto traits = controller_traits(name);
  if (!traits) {
    out.ok = false;
    out.message = "unknown controller '" + std::string(name) + "'";
    return out;
  }
  if (!traits->feedback) {
    out.message = "open loop: no feedback to check";
    return out;
  }
  out.applicable = true;
  const ControllerSettings prepared = prepared_settings(name, s);
  const TorsionModel m = nominal_torsion(prepared);
  std::optional<std::string> design_error;
  if (traits->sampled_design && prepared.design == Design::sampled) {
    design_error = design_sampled(prepared).error;
  }
  const auto lin = design_error ? std::nullopt : linearise(name, s);
  if (lin) {
    out.margins = loop_margins(m, s.period_s, out.delay_s, *lin);
    // A real loop's delay is anywhere from 0 (the torque applied at once: offline, lock-step, a
    // drive that acts on receipt) to about the design delay; at w_t T >> 1 a design that holds
    // at its delay can be unstable at 0, so stability there is required too (margins are not).
    out.margins_no_delay = loop_margins(m, s.period_s, 0.0, *lin, find_longest ? -1e300 : 1e300);
    if (find_longest) out.margins_period_delay = loop_margins(m, s.period_s, s.period_s, *lin);
  }
  // The sampling rule (kMaxTorsionRadPerPeriod): where the torsion mode is sampled more
  // coarsely, designs the linear check accepts run away or ring offline (docs/rigs.md).
  const double w_t = std::sqrt(m.k_tor_nm_per_rad * (1.0 / m.i1_kgm2 + 1.0 / m.j_kgm2));
  const bool sampled_enough = w_t * s.period_s <= kMaxTorsionRadPerPeriod;
  out.ok =
      sampled_enough && lin.has_value() && out.margins.holds() && out.margins_no_delay.stable();

  if (find_longest) {
    // Grid 0.1 ms * 1.25^i up to 1 s and the sampling rule, searched from the bottom: the
    // longest period up to which every grid point (and T itself, if it fails) holds; margins
    // need not be monotonic in T, and a period that holds above one that fails is no promise.
    const double delay_fraction = s.period_s > 0.0 ? out.delay_s / s.period_s : 0.0;
    // Each point rounded down to three significant digits of ms, so that the period the
    // message names is the very one checked.
    for (double t = 1e-4; t <= 1.0 + 1e-12; t *= 1.25) {
      const double p = floor_3_digits(t * 1e3) * 1e-3;
      if (w_t * p > kMaxTorsionRadPerPeriod) break;
      // A period that does not hold bounds the answer: "every period up to" stays below it.
      if (!out.ok && p >= s.period_s) break;
      ControllerSettings c = s;
      c.period_s = p;
      c.delay_s = delay_fraction * p;
      c.delay_periods = 0.0;
      const auto l = linearise(name, c);
      const bool holds = l && loop_margins(m, p, c.delay_s, *l, kMinGainMarginDb).holds() &&
                         loop_margins(m, p, 0.0, *l, 1e300).stable();
      if (holds) {
        out.longest_period_s = p;
      } else if (out.longest_period_s > 0.0) {
        break;
      }
    }
  }
  const std::string where = std::string(name) + " at T = " + fmt("%g", s.period_s * 1e3) +
                            " ms, delay " + fmt("%g", out.delay_s * 1e3) + " ms";
  std::string verdict;
  if (!sampled_enough) {
    verdict = "the torsion mode is sampled too coarsely (w_t T = " + fmt("%.3g", w_t * s.period_s) +
              " > " + fmt("%g", kMaxTorsionRadPerPeriod) + ": fewer than " +
              fmt("%.2g", 2.0 * std::numbers::pi / kMaxTorsionRadPerPeriod) +
              " samples per torsion cycle)";
  } else if (design_error) {
    verdict = *design_error;
  } else if (!out.margins.stable()) {
    verdict = "the sampled loop is unstable (spectral radius " +
              fmt("%.4f", out.margins.spectral_radius) + " >= 1)";
  } else if (out.margins.holds() && !out.margins_no_delay.stable()) {
    verdict = "holds at the design delay (" + describe(out.margins) +
              ") but is unstable if the real delay is 0 (spectral radius " +
              fmt("%.4f", out.margins_no_delay.spectral_radius) +
              " >= 1: the torque applied at once, as offline and in lock-step)";
  } else if (!out.ok) {
    verdict = "too little margin (need gain margin >= " + fmt("%g", kMinGainMarginDb) +
              " dB and phase margin >= " + fmt("%g", kMinPhaseMarginDeg) +
              " deg): " + describe(out.margins);
  } else {
    verdict = "holds: " + describe(out.margins);
  }
  out.message = where + ": " + verdict;
  if (!out.ok) {
    // What limits the period: the string's torsion mode against the sample rate.
    out.message +=
        "; limited by the rig's torsion mode w_t = sqrt(K_tor (1/I1 + 1/J)) = " + fmt("%.4g", w_t) +
        " rad/s (w_t T = " + fmt("%.3g", w_t * s.period_s) + ")";
  }
  if (find_longest && lin) {
    auto brief = [](const LoopMargins& lm) {
      return lm.stable() ? describe(lm)
                         : "unstable (spectral radius " + fmt("%.4f", lm.spectral_radius) + ")";
    };
    out.message += "; if the real delay is 0: " + brief(out.margins_no_delay) +
                   "; if it is a whole period: " + brief(out.margins_period_delay);
  }
  if (find_longest) {
    out.message += out.longest_period_s > 0.0
                       // rounded down, so that the period named is one that holds
                       ? "; this design holds at every period up to T = " +
                             fmt("%.3g", floor_3_digits(out.longest_period_s * 1e3)) + " ms"
                       : "; this design holds at no period from 0.1 ms to 1 s";
  }
  return out;
}

}  // namespace rigdrive::control
