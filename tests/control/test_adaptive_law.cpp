// The adaptive law (33), (36)-(40) on a plant where the paper's assumptions hold: one actuated
// channel (the alpha DOF: x4'' = f(x) + g u + d), the other three DOFs held exactly on their
// reference, f a known nonlinearity, g constant, d bounded. With the proof's signs the tracking
// error must enter the bound (48) and V (41) must decrease whenever ||e|| is outside it; with the
// signs as printed the loop must not converge (u_h is positive feedback for e = x - x_r).
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "rigdrive/control/controller.hpp"
#include "rigdrive/control/design.hpp"
#include "rigdrive/control/fuzzy.hpp"

namespace rc = rigdrive::control;

namespace {

constexpr double kOmega = 0.5;     // reference speed [rad/s]
constexpr double kG = 2.0;         // true input gain of the channel
constexpr double kDistAmp = 0.02;  // |d'| bound
constexpr double kDt = 1e-4;       // control period = integration step (near continuous time)

double f_true(double x4, double x8) {
  return -1.5 * std::sin(x4) - 0.8 * x8;
}
double dist(double t) {
  return kDistAmp * std::sin(5.0 * t);
}

rc::StateVec state(double t, double x4, double x8) {
  rc::StateVec x = rc::StateVec::Zero();
  x(0) = 0.019;
  x(1) = kOmega * t;  // theta exactly on its reference
  x(5) = kOmega;
  x(3) = x4;
  x(7) = x8;
  return x;
}

struct Fit {
  std::vector<double> theta_f4;  // Theta_f* for output 4
  double max_err = 0.0;
};

// Theta_f* by least squares over the region the trajectory will visit (the assumption of a
// bounded approximation error |Delta F| <= kappa_f is then true by construction).
Fit fit_f(const rc::FuzzyBasis& b) {
  const int n = b.size();
  std::mt19937 gen(3);
  std::uniform_real_distribution<double> ang(0.0, 2.0 * std::numbers::pi), vel(-2.0, 2.0);
  const int m = 6000;
  Eigen::MatrixXd phi(m, n);
  Eigen::VectorXd y(m);
  std::vector<double> xi(static_cast<std::size_t>(n));
  for (int i = 0; i < m; ++i) {
    const double t = ang(gen) / kOmega, x4 = ang(gen), x8 = vel(gen);
    b.evaluate(state(t, x4, x8), xi);
    for (int k = 0; k < n; ++k) phi(i, k) = xi[static_cast<std::size_t>(k)];
    y(i) = f_true(x4, x8);
  }
  const Eigen::VectorXd th = phi.completeOrthogonalDecomposition().solve(y);
  Fit out;
  out.theta_f4.assign(th.data(), th.data() + n);
  out.max_err = (phi * th - y).cwiseAbs().maxCoeff();
  return out;
}

struct Trace {
  std::vector<double> t, e_norm, v;
  bool diverged = false;
  double max_abs_x8 = 0.0;
};

Trace simulate(rc::ControllerSettings s, const Fit& fit, double duration_s) {
  auto ctl = rc::make_controller(s.law == rc::LawVariant::proof ? "afhinf" : "afhinf-literal", s);
  EXPECT_NE(ctl, nullptr);
  const rc::Mat8 p = rc::paper_p(s);
  const int n = ctl->theta_shape().rules;
  Trace run;
  double x4 = -0.5, x8 = 0.0, t = 0.0;  // alpha 0.5 rad behind, at rest
  auto rhs = [](double t_s, double a, double w, double u) {
    return std::array<double, 2>{w, f_true(a, w) + kG * u + dist(t_s)};
  };
  while (t < duration_s) {
    const rc::StateVec x = state(t, x4, x8);
    const rc::ControlOutput o = ctl->step({t, x});
    // V (41) with Theta* = (fit, g on output 4; 0 elsewhere: f_j = g_j = 0 for j = 1..3).
    const auto tf = ctl->theta_f();
    const auto tg = ctl->theta_g();
    double df = 0.0, dg = 0.0;
    for (int j = 0; j < 4; ++j) {
      for (int k = 0; k < n; ++k) {
        const auto i = static_cast<std::size_t>(j * n + k);
        const double fs = j == 3 ? fit.theta_f4[static_cast<std::size_t>(k)] : 0.0;
        const double gs = j == 3 ? kG : 0.0;
        df += (fs - tf[i]) * (fs - tf[i]);
        dg += (gs - tg[i]) * (gs - tg[i]);
      }
    }
    const double v = 0.5 * o.e.dot(p * o.e) + df / (2 * s.gamma_f) + dg / (2 * s.gamma_g);
    run.t.push_back(t);
    run.e_norm.push_back(o.e.norm());
    run.v.push_back(v);
    if (!std::isfinite(x4) || !std::isfinite(x8) || o.e.norm() > 1e3 ||
        o.fault != rc::Fault::none) {
      run.diverged = true;
      break;
    }
    run.max_abs_x8 = std::max(run.max_abs_x8, std::abs(x8));
    // RK4 with the torque held over the period.
    const double u = o.torque_nm;
    const auto k1 = rhs(t, x4, x8, u);
    const auto k2 = rhs(t + kDt / 2, x4 + kDt / 2 * k1[0], x8 + kDt / 2 * k1[1], u);
    const auto k3 = rhs(t + kDt / 2, x4 + kDt / 2 * k2[0], x8 + kDt / 2 * k2[1], u);
    const auto k4 = rhs(t + kDt, x4 + kDt * k3[0], x8 + kDt * k3[1], u);
    x4 += kDt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]);
    x8 += kDt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]);
    t += kDt;
  }
  return run;
}

rc::ControllerSettings assumption_settings(const Fit& fit) {
  rc::ControllerSettings s = rc::with_rig_defaults({});  // the paper's K, P, rho, R, Q, gamma_f, gamma_g, kappa_g
  s.design = rc::Design::paper;  // the continuous-time law the proof is about
  s.loop_check = false;          // this plant is not the rig's torsion channel
  s.theta_f_init = {0.0, 0.0, 0.0, 0.03};
  s.theta_g_init = {0.0, 0.0, 0.0, 1.0};  // wrong by a factor 2, same sign as g
  s.kappa_f = 1.2 * fit.max_err;          // |Delta F| <= kappa_f holds on the fitted region
  s.theta_bound = rc::ThetaBound::none;   // the paper's law, unmodified
  s.boundary_layer = 0.0;
  s.rig.torque_limit_nm = 1e6;  // no actuator limit: the proof has none
  s.rig.slew_limit_nm_per_s = 0.0;
  s.period_s = kDt;
  s.rig.ref_speed_rad_s = kOmega;
  return s;
}

}  // namespace

TEST(AdaptiveLaw, ProofSignsDriveErrorIntoBound48WithVDecreasingOutside) {
  const rc::ControllerSettings base = rc::with_rig_defaults({});
  const rc::FuzzyBasis basis(base.ranges, base.fuzzy_sets, base.fuzzy_width);
  const Fit fit = fit_f(basis);
  const rc::ControllerSettings s = assumption_settings(fit);
  const Trace r = simulate(s, fit, 20.0);
  ASSERT_FALSE(r.diverged);
  ASSERT_LT(r.max_abs_x8, 2.0) << "left the region where |Delta F| <= kappa_f was established";

  // (48): ||e|| <= rho * sup|d'| / sqrt(lambda_min(Q)).
  const double bound = s.rho_att * kDistAmp / std::sqrt(s.q_weight);
  ASSERT_GT(r.e_norm.front(), bound);  // starts outside

  // V decreases outside the bound: V(t + 1 ms) < V(t) for every 1 ms window spent entirely at
  // ||e|| > 2 x bound. (Right at the bound the predicted slope of V is ~1e-6/s, below what the
  // discrete-time sgn() switching of u_s resolves: increases of ~1e-7 per ms, 2e-10 relative,
  // are seen there; see docs/control.md.)
  const std::size_t w = 10;
  int windows_outside = 0;
  for (std::size_t i = 0; i + w < r.v.size(); i += w) {
    bool outside = true;
    for (std::size_t j = i; j <= i + w; ++j) outside = outside && r.e_norm[j] > 2.0 * bound;
    if (!outside) continue;
    ++windows_outside;
    EXPECT_LT(r.v[i + w], r.v[i]) << "V grew outside the bound at t = " << r.t[i];
  }
  EXPECT_GT(windows_outside, 100);

  // Integral form of (47), the H-infinity dissipation inequality, at every time t:
  // V(t) - V(0) <= int_0^t (-1/2 e'Qe + 1/2 rho^2 |d'|^2) dt.
  double integral = 0.0;
  for (std::size_t i = 1; i < r.v.size(); ++i) {
    const double e2 = r.e_norm[i - 1] * r.e_norm[i - 1];
    const double d = dist(r.t[i - 1]);
    integral += kDt * (-0.5 * s.q_weight * e2 + 0.5 * s.rho_att * s.rho_att * d * d);
    ASSERT_LE(r.v[i] - r.v[0], integral) << "dissipation inequality fails at t = " << r.t[i];
  }

  // The error enters the bound and stays there for the last 10 s.
  double worst_late = 0.0;
  for (std::size_t i = 0; i < r.t.size(); ++i) {
    if (r.t[i] >= 10.0) worst_late = std::max(worst_late, r.e_norm[i]);
  }
  EXPECT_LE(worst_late, bound) << "bound (48) = " << bound;
}

TEST(AdaptiveLaw, LiteralSignsDoNotConverge) {
  const rc::ControllerSettings base = rc::with_rig_defaults({});
  const rc::FuzzyBasis basis(base.ranges, base.fuzzy_sets, base.fuzzy_width);
  const Fit fit = fit_f(basis);
  rc::ControllerSettings s = assumption_settings(fit);
  s.law = rc::LawVariant::literal;
  const Trace r = simulate(s, fit, 5.0);
  const double bound = s.rho_att * kDistAmp / std::sqrt(s.q_weight);
  double worst_late = 0.0;
  for (std::size_t i = 0; i < r.t.size(); ++i) {
    if (r.t[i] >= 2.0) worst_late = std::max(worst_late, r.e_norm[i]);
  }
  EXPECT_TRUE(r.diverged || worst_late > 10.0 * bound)
      << "the printed u_h sign should be positive feedback; worst late ||e|| = " << worst_late;
}
