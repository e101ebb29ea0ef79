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
