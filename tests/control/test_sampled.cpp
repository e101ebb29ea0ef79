// The design for the period: sampling of the torsion channel against an independent integration,
// the discrete Riccati solver against closed forms and optimality, the loop check against
// time-domain simulation of the continuous plant, and what check_loop accepts and refuses.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <functional>
#include <limits>
#include <random>

#include "rigdrive/control/controller.hpp"
#include "rigdrive/control/design.hpp"
#include "rigdrive/control/sampled.hpp"

namespace rc = rigdrive::control;

namespace {

rc::ControllerSettings at_period(double t_s, double delay_s = 0.0) {
  rc::ControllerSettings s = rc::with_rig_defaults({});
  s.period_s = t_s;
  s.delay_s = delay_s;
  return s;
}

// Continuous torsion plant z' = A z + B u, written out independently of sample_torsion.
Eigen::Vector4d torsion_rhs(const rc::TorsionModel& m, const Eigen::Vector4d& z, double u) {
  const double twist = z(1) - z(0);
  return {z(2), z(3), m.k_tor_nm_per_rad * twist / m.i1_kgm2,
          (-m.k_tor_nm_per_rad * twist + u) / m.j_kgm2};
}

Eigen::Vector4d rk4(const rc::TorsionModel& m, Eigen::Vector4d z, double u, double h, int n) {
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector4d k1 = torsion_rhs(m, z, u);
    const Eigen::Vector4d k2 = torsion_rhs(m, z + 0.5 * h * k1, u);
    const Eigen::Vector4d k3 = torsion_rhs(m, z + 0.5 * h * k2, u);
    const Eigen::Vector4d k4 = torsion_rhs(m, z + h * k3, u);
    z += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  }
  return z;
}

// One period of the continuous plant: u_prev over [0, tau), u over [tau, T).
Eigen::Vector4d continuous_period(const rc::TorsionModel& m, const Eigen::Vector4d& z, double u,
                                  double u_prev, double t, double tau) {
  constexpr int kSub = 400;
  const Eigen::Vector4d mid = tau > 0.0 ? rk4(m, z, u_prev, tau / kSub, kSub) : z;
  return t - tau > 0.0 ? rk4(m, mid, u, (t - tau) / kSub, kSub) : mid;
}

// Runs the continuous plant against a linear controller with actuator gain k for n periods and
// returns the largest |z| over the last tenth relative to the first tenth.
double growth(const rc::TorsionModel& m, const rc::LinearController& c, double t, double tau,
              double k, int n) {
  Eigen::Vector4d z(0.01, -0.02, 0.05, -0.1);
  Eigen::VectorXd cs = Eigen::VectorXd::Zero(c.a.rows());
  double applied_prev = 0.0;
  double early = 0.0, late = 0.0;
  for (int i = 0; i < n; ++i) {
    const double u = (c.c_out * cs + c.d * z)(0, 0);
    const double applied = k * u;
    cs = (c.a * cs + c.b * z).eval();
    z = continuous_period(m, z, applied, applied_prev, t, tau);
    applied_prev = applied;
    if (!z.allFinite()) return std::numeric_limits<double>::infinity();
    if (i < n / 10) early = std::max(early, z.norm());
    if (i >= n - n / 10) late = std::max(late, z.norm());
  }
  return late / early;
}

}  // namespace

TEST(SampledPlant, ZohWithDelayMatchesIndependentIntegration) {
  const rc::TorsionModel m = rc::nominal_torsion(rc::ControllerSettings{});
  for (double t : {0.001, 0.02, 0.05}) {
    for (double frac : {0.0, 0.3, 1.0}) {
      const double tau = frac * t;
      const rc::SampledPlant p = rc::sample_torsion(m, t, tau);
      const Eigen::Vector4d z0(0.1, -0.2, 0.3, 0.4);
      const double u = 0.05, u_prev = -0.03;
      const Eigen::Vector4d expect = continuous_period(m, z0, u, u_prev, t, tau);
      const Eigen::Vector4d got = p.phi * z0 + p.g_now * u + p.g_prev * u_prev;
      EXPECT_LT((got - expect).norm(), 1e-9 * std::max(1.0, expect.norm()))
          << "T=" << t << " tau=" << tau;
    }
  }
}

TEST(Dare, ScalarClosedForm) {
  // x = a^2 x r / (r + b^2 x) + q  <=>  b^2 x^2 + (r - a^2 r - q b^2) x - q r = 0.
  const double a = 1.2, b = 0.7, q = 2.0, r = 0.5;
  const double bb = b * b;
  const double c1 = r - a * a * r - q * bb;
  const double x_expect = (-c1 + std::sqrt(c1 * c1 + 4.0 * bb * q * r)) / (2.0 * bb);
  auto x = rc::solve_dare(Eigen::MatrixXd::Constant(1, 1, a), Eigen::MatrixXd::Constant(1, 1, b),
                          Eigen::MatrixXd::Constant(1, 1, q), Eigen::MatrixXd::Constant(1, 1, r));
  ASSERT_TRUE(x.has_value());
  EXPECT_NEAR((*x)(0, 0), x_expect, 1e-10 * x_expect);
}

TEST(Dare, GainIsOptimalAgainstPerturbedGains) {
  // The LQ gain of the sampled torsion channel has the least cost sum(z'Qz + u'Ru); any
  // perturbed (still stabilising) gain costs more, and the optimal cost is z0' X z0.
  const rc::ControllerSettings s = at_period(0.005);
  const rc::TorsionModel m = rc::nominal_torsion(s);
  const rc::SampledPlant p = rc::sample_torsion(m, s.period_s, 0.0);
  Eigen::MatrixXd q = Eigen::MatrixXd::Identity(4, 4) * s.period_s;
  const Eigen::MatrixXd r = Eigen::MatrixXd::Constant(1, 1, s.lq_r_torque * s.period_s);
  auto x = rc::solve_dare(p.phi, p.g_now, q, r);
  ASSERT_TRUE(x.has_value());
  const Eigen::MatrixXd k =
      (r + p.g_now.transpose() * (*x) * p.g_now).ldlt().solve(p.g_now.transpose() * (*x) * p.phi);
  auto cost = [&](const Eigen::MatrixXd& kk) {
    Eigen::Vector4d z(0.1, 0.05, -0.2, 0.3);
    double j = 0.0;
    for (int i = 0; i < 200000; ++i) {
      const double u = -(kk * z)(0, 0);
      j += z.dot(q * z) + u * r(0, 0) * u;
      z = p.phi * z + p.g_now * u;
      if (!std::isfinite(j) || z.norm() > 1e6) return std::numeric_limits<double>::infinity();
    }
    return j;
  };
  const Eigen::Vector4d z0(0.1, 0.05, -0.2, 0.3);
  const double j_opt = cost(k);
  EXPECT_NEAR(j_opt, z0.dot(*x * z0), 1e-6 * j_opt);
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 0.05);
  for (int trial = 0; trial < 10; ++trial) {
    Eigen::MatrixXd kp = k;
    for (int i = 0; i < 4; ++i) kp(0, i) *= 1.0 + n(rng);
    EXPECT_GT(cost(kp), j_opt) << "trial " << trial;
  }
}

TEST(SampledDesign, HoldsAtEveryDrivePeriodWithAndWithoutDelay) {
  for (double t : {0.001, 0.002, 0.005, 0.01, 0.02}) {
    for (double frac : {0.0, 1.0}) {
      const rc::ControllerSettings s = at_period(t, frac * t);
      const rc::LoopCheck c = rc::check_loop("afhinf-nominal", s, false);
      EXPECT_TRUE(c.ok) << c.message;
      EXPECT_GE(c.margins.gain_margin_db(), rc::kMinGainMarginDb) << c.message;
      EXPECT_GE(c.margins.phase_margin_deg, rc::kMinPhaseMarginDeg) << c.message;
    }
  }
}

TEST(LoopCheck, GainMarginAgreesWithTimeDomainSimulationOfTheContinuousPlant) {
  // Independent of the eigenvalue/frequency machinery: the continuous plant (RK4) with the
  // delay, against the linearised controller, decays just inside the reported gain limit and
  // grows just outside it.
  for (const char* name : {"afhinf-nominal", "pid"}) {
    const bool pid = std::string(name) == "pid";
    rc::ControllerSettings s = at_period(0.02, pid ? 0.0 : 0.02);
    const rc::TorsionModel m = rc::nominal_torsion(s);
    auto lin = rc::linearise(name, s);
    ASSERT_TRUE(lin.has_value());
    const rc::LoopMargins lm = rc::loop_margins(m, s.period_s, s.delay_s, *lin);
    ASSERT_TRUE(lm.stable());
    ASSERT_LT(lm.gain_margin_up_db, 39.0) << name;  // a finite limit to test against
    const double k_up = std::pow(10.0, lm.gain_margin_up_db / 20.0);
    EXPECT_LT(growth(m, *lin, s.period_s, s.delay_s, 0.85 * k_up, 3000), 1.0) << name;
    EXPECT_GT(growth(m, *lin, s.period_s, s.delay_s, 1.15 * k_up, 3000), 1.0) << name;
  }
}

TEST(LoopCheck, PidUnstableAtTwentyMsFromKpPointTwo) {
  // The torsion mode sqrt(K_tor (1/I1 + 1/I2)) ~ 57 rad/s sits at wT ~ 1.1 at 20 ms: a speed loop
  // that ignores it goes unstable from kp = 0.2 on (seen in the offline simulator).
  rc::ControllerSettings s = at_period(0.02);
  s.pid_kp = 0.2;
  const rc::LoopCheck bad = rc::check_loop("pid", s, true);
  EXPECT_FALSE(bad.ok);
  EXPECT_FALSE(bad.margins.stable()) << bad.message;
  EXPECT_LT(bad.longest_period_s, 0.02) << bad.message;
  s.pid_kp = 0.05;  // the shipped gain holds
  EXPECT_TRUE(rc::check_loop("pid", s, false).ok);
}

TEST(LoopCheck, PaperGainsRefusedAtTwentyMsWithAMessageNamingEverything) {
  rc::ControllerSettings s = at_period(0.02);
  s.design = rc::Design::paper;
  const rc::LoopCheck c = rc::check_loop("afhinf-nominal", s, true);
  EXPECT_FALSE(c.ok);
  EXPECT_LT(c.longest_period_s, 0.02);
  for (const char* part : {"T = 20 ms", "spectral radius", "holds at every period up to T ="}) {
    EXPECT_NE(c.message.find(part), std::string::npos) << part << " in: " << c.message;
  }
  auto err = rc::validate("afhinf-nominal", s);
  ASSERT_TRUE(err.has_value());
  EXPECT_NE(err->find("T = 20 ms"), std::string::npos) << *err;
  std::string why;
  EXPECT_EQ(rc::make_controller("afhinf-nominal", s, &why), nullptr);
  EXPECT_NE(why.find("T = 20 ms"), std::string::npos) << why;
  // Even at 0.1 ms the paper's gains hold only marginally: K and P are diagonal per channel and
  // G^*(0) has no theta entry, so nothing damps the stator on its spring against a stiffly held
  // rotor (its mode sqrt(K_tor/I1) ~ 28 rad/s stays on the unit circle).
  s.period_s = 1e-4;
  const rc::LoopCheck fast = rc::check_loop("afhinf-nominal", s, false);
  EXPECT_GT(fast.margins.spectral_radius, 0.9999) << fast.message;
  const rc::TorsionModel m = rc::nominal_torsion(s);
  // The sampled design damps that mode at the same period.
  s.design = rc::Design::sampled;
  auto lin_sampled = rc::linearise("afhinf-nominal", s);
  ASSERT_TRUE(lin_sampled.has_value());
  EXPECT_LT(rc::loop_margins(m, s.period_s, 0.0, *lin_sampled).spectral_radius, 1.0);
}

TEST(LoopCheck, PaperThetaGInitRefusedAtAnyPeriodUnlessUnchecked) {
  // Theta_g(0) = 0.01 everywhere: G^* puts ~1.3e4 times the designed loop gain on the torque.
  for (double t : {0.001, 0.02}) {
    rc::ControllerSettings s = at_period(t);
    const rc::LoopCheck c = rc::check_loop("afhinf", s, false);
    EXPECT_FALSE(c.ok) << c.message;
    EXPECT_EQ(rc::make_controller("afhinf", s), nullptr);
    s.loop_check = false;  // research use offline: built, not checked
    EXPECT_NE(rc::make_controller("afhinf", s), nullptr);
  }
}

TEST(LoopCheck, OpenLoopNotApplicable) {
  const rc::LoopCheck c = rc::check_loop("none", at_period(0.02), true);
  EXPECT_FALSE(c.applicable);
  EXPECT_TRUE(c.ok);
}

TEST(LoopCheck, DelayOutOfRangeRejectedByName) {
  rc::ControllerSettings s = at_period(0.01, 0.02);
  auto err = rc::validate(s);
  ASSERT_TRUE(err.has_value());
  EXPECT_NE(err->find("delay_s"), std::string::npos);
}

TEST(LoopCheck, DelayPeriodsIsAFractionOfThePeriodAddedToDelayS) {
  rc::ControllerSettings s = at_period(0.02);
  s.delay_periods = 0.5;
  EXPECT_DOUBLE_EQ(rc::design_delay_s(s), 0.01);
  // The same design as the absolute delay it stands for.
  const rc::SampledDesign a = rc::design_sampled(s);
  const rc::SampledDesign b = rc::design_sampled(at_period(0.02, 0.01));
  ASSERT_FALSE(a.error || b.error);
  EXPECT_EQ(a.k_state, b.k_state);
  EXPECT_EQ(a.k_prev, b.k_prev);
  EXPECT_NE(a.k_prev, 0.0);
  // The check reports the same controller at both ends of the delay range 0..T.
  const rc::LoopCheck c = rc::check_loop("afhinf-nominal", s, true);
  EXPECT_DOUBLE_EQ(c.delay_s, 0.01);
  EXPECT_NE(c.message.find("delay 10 ms"), std::string::npos) << c.message;
  EXPECT_NE(c.message.find("if the real delay is 0: "), std::string::npos) << c.message;
  EXPECT_NE(c.message.find("if it is a whole period: "), std::string::npos) << c.message;
  EXPECT_GT(c.margins_no_delay.spectral_radius, 0.0);
  EXPECT_GT(c.margins_period_delay.spectral_radius, 0.0);
  // Out of range, or more than a period in total: refused by name.
  s.delay_periods = 1.5;
  auto err = rc::validate(s);
  ASSERT_TRUE(err.has_value());
  EXPECT_NE(err->find("delay_periods"), std::string::npos) << *err;
  s.delay_periods = 0.5;
  s.delay_s = 0.015;
  err = rc::validate(s);
  ASSERT_TRUE(err.has_value());
  EXPECT_NE(err->find("at most one period"), std::string::npos) << *err;
}

TEST(SampledLaw, LateCyclesAdaptOneSampleAndKeepTheTorqueBounded) {
  // Steps arriving at 3 T (a loop running late): the discrete law integrates one nominal
  // sample per step (not 3 T), and the command stays within the limits.
  rc::ControllerSettings s = at_period(0.01);
  auto on_time = rc::make_controller("afhinf-nominal", s);
  auto late = rc::make_controller("afhinf-nominal", s);
  ASSERT_TRUE(on_time && late);
  // The same tracking error at every step (x = x_r(t) + offset), so the only difference between
  // the two is the time between steps.
  const rc::ReferenceGenerator ref(s);
  rc::StateVec offset = rc::StateVec::Zero();
  offset(3) = 0.01;
  offset(7) = -0.2;
  auto x_at = [&](double t) { return rc::StateVec(ref.at(t).x_r + offset); };
  (void)on_time->step({0.0, x_at(0.0)});
  (void)late->step({0.0, x_at(0.0)});
  const auto f0 = std::vector<double>(on_time->theta_f().begin(), on_time->theta_f().end());
  const auto out_on = on_time->step({0.01, x_at(0.01)});
  const auto out_late = late->step({0.03, x_at(0.03)});
  double d_on = 0.0, d_late = 0.0;
  for (std::size_t i = 0; i < f0.size(); ++i) {
    d_on += std::abs(on_time->theta_f()[i] - f0[i]);
    d_late += std::abs(late->theta_f()[i] - f0[i]);
  }
  EXPECT_GT(d_on, 0.0);
  EXPECT_NEAR(d_late, d_on, 1e-12 + 0.05 * d_on);
  EXPECT_LE(std::abs(out_late.torque_nm), s.rig.torque_limit_nm);
  EXPECT_LE(std::abs(out_on.torque_nm), s.rig.torque_limit_nm);
}
