// RunMetrics on motions whose metrics are known exactly: a steady circular whirl (an exact
// solution of the model without unbalance) and a rotor resting pressed on the shell.

#include <gtest/gtest.h>

#include <cmath>

#include "rigdrive/plant/runner.hpp"

namespace rp = rigdrive::plant;

namespace {
double metric(const std::vector<rp::Metric>& ms, const std::string& name) {
  for (const auto& m : ms) {
    if (m.name == name) return m.value;
  }
  ADD_FAILURE() << "missing metric " << name;
  return std::nan("");
}
}  // namespace

TEST(PlantMetrics, SteadyCircularWhirl) {
  // No unbalance, phi = 0, stator and rotor together: the centrifugal force balances the
  // radial spring, M_t rho psi_dot^2 = K_r (rho - rho0), and rho stays constant.
  rp::Params p;
  p.e_m = 0.0;
  const double rho = 0.012;
  const double psid = std::sqrt(p.K_r_n_per_m * (rho - p.rho0_m) / (p.total_mass_kg() * rho));
  rp::State x;
  x << rho, 0.0, 0.0, 0.0, 0.0, psid, 0.0, psid;
  rp::Plant plant(p, x);
  rp::RunOptions o;
  o.duration_s = 2.0;
  const auto r = rp::run_offline(plant, o, rp::constant_torque(0.0));
  ASSERT_TRUE(r.status.ok) << r.status.message;
  EXPECT_NEAR(plant.state()[rp::kRho], rho, 1e-9);
  EXPECT_NEAR(plant.state()[rp::kTheta], psid * 2.0, 1e-6);  // uniform rotation
  const auto s = r.metrics.summary();
  EXPECT_NEAR(metric(s, "rms_rho_m"), rho, 1e-9);
  EXPECT_NEAR(metric(s, "rms_radial_dev_m"), 0.019 - rho, 1e-9);
  EXPECT_NEAR(metric(s, "max_rho_m"), rho, 1e-9);
  EXPECT_EQ(metric(s, "contact_fraction"), 0.0);
  EXPECT_EQ(metric(s, "impacts"), 0.0);
  EXPECT_LT(metric(s, "energy_balance_rel"), 1e-9);
  EXPECT_DOUBLE_EQ(metric(s, "sim_seconds"), 2.0);
  EXPECT_EQ(r.periods, 2000);
}

TEST(PlantMetrics, RestingOnTheShell) {
  // rho0 beyond the clearance: at rest the rotor sits in static equilibrium on the shell,
  // K_r (rho0 - rho) = K_p (rho - delta): always in contact, never an impact.
  rp::Params p;
  p.rho0_m = 0.025;
  const double delta = p.clearance_m();
  const double rho =
      (p.K_r_n_per_m * p.rho0_m + p.K_p_n_per_m * delta) / (p.K_r_n_per_m + p.K_p_n_per_m);
  rp::State x = rp::State::Zero();
  x[rp::kRho] = rho;
  rp::Plant plant(p, x);
  rp::RunOptions o;
  o.duration_s = 0.5;
  const auto r = rp::run_offline(plant, o, rp::constant_torque(0.0));
  ASSERT_TRUE(r.status.ok) << r.status.message;
  EXPECT_NEAR(plant.state()[rp::kRho], rho, 1e-12);
  EXPECT_NEAR(plant.contact().f_normal_n, p.K_r_n_per_m * (p.rho0_m - rho), 1e-9);
  EXPECT_NEAR(r.metrics.contact_fraction(), 1.0, 1e-12);
  EXPECT_LE(r.metrics.contact_fraction(), 1.0);
  EXPECT_EQ(r.metrics.impacts(), 0);
  EXPECT_NEAR(r.metrics.max_rho_m(), rho, 1e-12);
}

// Stick-slip metrics on synthetic bit speeds whose values are known in closed form.
TEST(StickSlipMetrics, SinusoidalSpeedHasSeverityAmplitudeOverMean) {
  // theta_dot = m + A sin(w t): severity A/m, peak ratio (m + A)/m, never stuck; torque
  // U sin(w t): rms U/sqrt(2). The transient (t < 2 s) carries garbage that must be ignored.
  const double m = 0.52;
  const double a = 0.2;
  const double w = 2 * M_PI * 0.5;
  rp::StickSlipMetrics s(2.0, 0.01);
  for (int k = 0; k <= 12000; ++k) {  // 12 s at 1 ms: 5 whole periods after 2 s
    const double t = k * 1e-3;
    if (t < 2.0) {
      s.add(t, 50.0, 10.0);
      continue;
    }
    s.add(t, m + a * std::sin(w * t), 0.03 * std::sin(w * t));
  }
  EXPECT_NEAR(s.severity(), a / m, 1e-4);
  EXPECT_NEAR(s.peak_ratio(), (m + a) / m, 1e-4);
  EXPECT_EQ(s.stuck_fraction(), 0.0);
  EXPECT_NEAR(s.rms_torque_nm(), 0.03 / std::sqrt(2.0), 1e-5);
}

TEST(StickSlipMetrics, RectifiedSpeedHasTheAnalyticStuckFractionAndSeverity) {
  // theta_dot = max(0, m + A sin x) with A > m: stuck where sin x < -r (r = m/A), a fraction
  // 1/2 - asin(r)/pi of the time; mean [m (pi + 2 asin r) + 2 A sqrt(1 - r^2)] / (2 pi);
  // severity (m + A) / (2 mean).
  const double m = 0.3;
  const double a = 0.6;
  const double r = m / a;
  rp::StickSlipMetrics s(0.0, 1e-12);
  const int n = 200000;  // one period, finely sampled
  for (int k = 0; k < n; ++k) {
    const double x = 2 * M_PI * (k + 0.5) / n;
    s.add(k * 1e-3, std::max(0.0, m + a * std::sin(x)), 0.0);
  }
  const double mean = (m * (M_PI + 2 * std::asin(r)) + 2 * a * std::sqrt(1 - r * r)) / (2 * M_PI);
  EXPECT_NEAR(s.stuck_fraction(), 0.5 - std::asin(r) / M_PI, 1e-4);
  EXPECT_NEAR(s.mean_speed_rad_s(), mean, 1e-6);
  EXPECT_NEAR(s.severity(), (m + a) / (2 * mean), 1e-5);
  EXPECT_NEAR(s.peak_ratio(), (m + a) / mean, 1e-5);
}

TEST(StickSlipMetrics, EmptyWindowAndZeroMeanAreNotANumber) {
  rp::StickSlipMetrics s(5.0);
  s.add(1.0, 1.0, 1.0);
  EXPECT_EQ(s.samples(), 0);
  EXPECT_TRUE(std::isnan(s.severity()));
  rp::StickSlipMetrics z(0.0);
  for (int k = 0; k < 10; ++k) z.add(k, 0.0, 0.0);
  EXPECT_TRUE(std::isnan(z.severity()));
  EXPECT_EQ(z.stuck_fraction(), 1.0);
}

TEST(StickSlipMetrics, InTheRunSummary) {
  // A steady whirl with stator and rotor together at psi_dot: severity 0, peak ratio 1.
  rp::Params p;
  p.e_m = 0.0;
  const double rho = 0.012;
  const double psid = std::sqrt(p.K_r_n_per_m * (rho - p.rho0_m) / (p.total_mass_kg() * rho));
  rp::State x;
  x << rho, 0.0, 0.0, 0.0, 0.0, psid, 0.0, psid;
  rp::Plant plant(p, x);
  const auto r = rp::run_offline(plant, {3.0, 1e-3}, rp::constant_torque(0.0));
  ASSERT_TRUE(r.status.ok);
  const auto ms = r.metrics.summary();
  EXPECT_NEAR(metric(ms, "stick_slip_severity"), 0.0, 1e-6);
  EXPECT_NEAR(metric(ms, "bit_speed_peak_ratio"), 1.0, 1e-6);
  EXPECT_EQ(metric(ms, "stuck_fraction"), 0.0);
  EXPECT_NEAR(metric(ms, "bit_speed_mean_rad_s"), psid, 1e-6);
}
