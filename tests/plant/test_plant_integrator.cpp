// Plant time integration checked by laws of physics: energy conservation, work-energy theorem,
// dissipativity of friction and damping, rolling without slip, RK4 order, and the axis
// singularity reported instead of NaN.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "rigdrive/plant/plant.hpp"

namespace rp = rigdrive::plant;

namespace {

rp::Params conservative_params() {
  rp::Params p;
  p.mu = 0.0;
  return p;  // damping defaults are 0
}

// A whirling orbit well inside the clearance and away from the axis.
rp::State whirl_state() {
  rp::State x;
  x << 0.010, 0.0, 0.0, 0.0, 0.01, 5.5, 0.3, 6.0;
  return x;
}

double max_abs_state_diff(const rp::State& a, const rp::State& b) {
  return (a - b).cwiseAbs().maxCoeff();
}

}  // namespace

TEST(PlantIntegrator, EnergyConservedWithoutTorqueContactFrictionDamping) {
  rp::Plant plant(conservative_params(), whirl_state());
  const double e0 = plant.energy_j();
  ASSERT_GT(e0, 0.0);
  double max_drift = 0.0;
  for (int k = 0; k < 10000; ++k) {  // 10 s
    ASSERT_TRUE(plant.advance(1e-3, 0.0).ok);
    max_drift = std::max(max_drift, std::abs(plant.energy_j() - e0) / e0);
  }
  ASSERT_EQ(plant.stats().contact_time_s, 0.0) << "scenario must stay out of contact";
  ASSERT_GT(plant.stats().min_rho_m, 1e-3);
  EXPECT_LT(max_drift, 1e-6);
}

TEST(PlantIntegrator, EnergyChangeEqualsWorkOfConstantTorque) {
  // dE/dt = u alpha_dot, so for constant u: E(t) - E(0) = u (alpha(t) - alpha(0)), with the
  // work computed from the angle, not from the plant's own ledger.
  rp::Plant plant(conservative_params(), whirl_state());
  const double u = 4e-3;
  const double e0 = plant.energy_j();
  const double a0 = plant.state()[rp::kAlpha];
  double max_err = 0.0;
  double max_work = 0.0;
  for (int k = 0; k < 3000; ++k) {
    ASSERT_TRUE(plant.advance(1e-3, u).ok);
    const double work = u * (plant.state()[rp::kAlpha] - a0);
    max_work = std::max(max_work, std::abs(work));
    max_err = std::max(max_err, std::abs(plant.energy_j() - e0 - work));
  }
  // (mu = 0: contact with the shell, if any, is conservative and does no work)
  ASSERT_GT(max_work, 0.5 * e0) << "torque must do significant work in this test";
  EXPECT_LT(max_err, 1e-6 * (e0 + max_work));
  EXPECT_NEAR(plant.work().motor_j, u * (plant.state()[rp::kAlpha] - a0), 1e-9 * max_work);
}

TEST(PlantIntegrator, EnergyRateEqualsInputPowerOverOnePeriod) {
  // Instantaneous form: (E(t+dt) - E(t)) / dt vs u * mean(alpha_dot) with a disturbance.
  rp::Plant plant(conservative_params(), whirl_state());
  plant.set_disturbance_torque(-1e-3);
  const double u = 6e-3;
  for (int k = 0; k < 200; ++k) {
    const double e_before = plant.energy_j();
    const double a_before = plant.state()[rp::kAlpha];
    ASSERT_TRUE(plant.advance(1e-3, u).ok);
    const double power_avg = (u - 1e-3) * (plant.state()[rp::kAlpha] - a_before) / 1e-3;
    const double de_dt = (plant.energy_j() - e_before) / 1e-3;
    EXPECT_NEAR(de_dt, power_avg, 1e-7 * (std::abs(power_avg) + 1e-3));
  }
}

TEST(PlantIntegrator, ElasticImpactsConserveEnergy) {
  // mu = 0: the shell is a conservative spring; located contact switches keep E constant.
  rp::State x;
  x << 0.015, 0.0, 0.0, 0.0, 0.25, 2.0, 0.0, 3.0;
  rp::Plant plant(conservative_params(), x);
  const double e0 = plant.energy_j();
  double max_drift = 0.0;
  for (int k = 0; k < 3000; ++k) {
    ASSERT_TRUE(plant.advance(1e-3, 0.0).ok) << plant.time_s();
    max_drift = std::max(max_drift, std::abs(plant.energy_j() - e0) / e0);
  }
  ASSERT_GE(plant.stats().impacts, 3);
  EXPECT_LT(max_drift, 1e-6);
}

namespace {
// Rotor pushed against the shell by its own spring (rho0 beyond the clearance), spinning.
rp::Params pressed_params(double mu) {
  rp::Params p;
  p.rho0_m = 0.03;
  p.mu = mu;
  return p;
}
rp::State pressed_state(const rp::Params& p, double spin_rad_s, double v_rel_m_s) {
  const double delta = p.clearance_m();
  const double rho = delta + p.K_r_n_per_m * (p.rho0_m - delta) / (p.K_r_n_per_m + p.K_p_n_per_m);
  // psi_dot chosen so that V_rel = R alpha_dot + rho psi_dot = v_rel
  const double psid = (v_rel_m_s - p.rotor_radius_m() * spin_rad_s) / rho;
  // Stator and rotor turn together (no twist rate); the whirl psi_dot is carried by phi.
  rp::State x;
  x << rho, 0.0, 0.0, 0.0, 0.0, spin_rad_s, psid - spin_rad_s, spin_rad_s;
  return x;
}
}  // namespace

TEST(PlantIntegrator, FrictionNeverAddsEnergy) {
  for (double mu : {0.05, 0.3, 1.0}) {
    const rp::Params p = pressed_params(mu);
    rp::Plant plant(p, pressed_state(p, 5.0, 0.1));
    const double u = 1.02e-2;
    const double e0 = plant.energy_j();
    const double a0 = plant.state()[rp::kAlpha];
    double prev_friction = 0.0;
    for (int k = 0; k < 2000; ++k) {
      ASSERT_TRUE(plant.advance(1e-3, u).ok);
      // Independent of the ledger: all energy beyond the motor's work went into friction.
      const double excess = plant.energy_j() - e0 - u * (plant.state()[rp::kAlpha] - a0);
      EXPECT_LE(excess, 1e-9) << "mu=" << mu << " t=" << plant.time_s();
      EXPECT_LE(plant.work().friction_j, prev_friction + 1e-12 * (1.0 - prev_friction));
      prev_friction = plant.work().friction_j;
    }
    ASSERT_GT(plant.stats().contact_time_s, 0.1) << "scenario must slide in contact";
    EXPECT_LT(plant.work().friction_j, 0.0) << "sliding at 0.3 m/s must dissipate";
  }
}

TEST(PlantIntegrator, DampingNeverAddsEnergy) {
  rp::Params p = conservative_params();
  p.damping_r_ns_per_m = 0.5;
  p.damping_t_ns_per_m = 0.5;
  p.damping_tor_nms_per_rad = 0.01;
  rp::Plant plant(p, whirl_state());
  double e_prev = plant.energy_j();
  for (int k = 0; k < 2000; ++k) {
    ASSERT_TRUE(plant.advance(1e-3, 0.0).ok);
    EXPECT_LE(plant.energy_j(), e_prev + 1e-12);
    e_prev = plant.energy_j();
  }
  EXPECT_LT(plant.work().damping_j, 0.0);
  EXPECT_NEAR(plant.energy_j() - plant.initial_energy_j(), plant.work().damping_j,
              1e-7 * plant.initial_energy_j());
}

TEST(PlantIntegrator, RollsWithoutSlipWhenFrictionSuffices) {
  // Start rolling (V_rel = 0, stator and rotor turning together) pressed against the shell:
  // with ample friction the contact sticks and V_rel stays 0; without friction the torque
  // makes it slide.
  const double u = 1.02e-2;
  const double spin = 0.5;
  const auto rolling = [&](const rp::Params& p) { return pressed_state(p, spin, 0.0); };
  {
    const rp::Params p = pressed_params(5.0);
    rp::Plant plant(p, rolling(p));
    double max_vrel = 0.0;
    for (int k = 0; k < 200; ++k) {
      ASSERT_TRUE(plant.advance(1e-3, u).ok);
      const auto c = plant.contact();
      ASSERT_TRUE(c.in_contact) << plant.time_s();
      EXPECT_EQ(c.mode, rp::ContactMode::kStick) << plant.time_s();
      EXPECT_LE(std::abs(c.f_tangential_n), p.mu * c.f_normal_n);
      max_vrel = std::max(max_vrel, std::abs(c.v_rel_m_s));
    }
    EXPECT_LT(max_vrel, 1e-9);
    // Rolling without slip dissipates nothing.
    EXPECT_NEAR(plant.work().friction_j, 0.0, 1e-9);
    EXPECT_NEAR(plant.energy_j() - plant.initial_energy_j(), plant.work().motor_j,
                1e-7 * std::abs(plant.work().motor_j) + 1e-12);
  }
  {
    const rp::Params p = pressed_params(0.0);
    rp::Plant plant(p, rolling(p));
    for (int k = 0; k < 200; ++k) ASSERT_TRUE(plant.advance(1e-3, u).ok);
    EXPECT_GT(std::abs(plant.contact().v_rel_m_s), 1e-3);
  }
}

TEST(PlantIntegrator, SlidingComesToRollingUnderFriction) {
  // Pressed on the shell and sliding with no torque: Coulomb friction brings V_rel to 0 in a
  // finite time (slip -> stick) and, with ample friction, the contact then rolls.
  const rp::Params p = pressed_params(2.0);
  rp::Plant plant(p, pressed_state(p, 0.5, 0.02));
  ASSERT_EQ(plant.contact().mode, rp::ContactMode::kSlip);
  bool stuck = false;
  double t_stick = 0.0;
  for (int k = 0; k < 300; ++k) {
    ASSERT_TRUE(plant.advance(1e-3, 0.0).ok);
    const auto c = plant.contact();
    ASSERT_TRUE(c.in_contact);
    if (!stuck && c.mode == rp::ContactMode::kStick) {
      stuck = true;
      t_stick = plant.time_s();
    }
    if (stuck) {
      EXPECT_EQ(c.mode, rp::ContactMode::kStick) << plant.time_s();
      EXPECT_LT(std::abs(c.v_rel_m_s), 1e-9);
    }
  }
  ASSERT_TRUE(stuck);
  EXPECT_GT(t_stick, 0.0);
  EXPECT_GE(plant.stats().stick_events, 1);
  EXPECT_LT(plant.work().friction_j, 0.0);
  // All the energy lost went into friction (no torque, no damping).
  EXPECT_NEAR(plant.energy_j() - plant.initial_energy_j(), plant.work().friction_j,
              1e-7 * plant.initial_energy_j());
}

TEST(PlantIntegrator, Rk4ConvergesWithOrderFour) {
  // Smooth segment (no contact, no friction switch): fixed sub-step h, error vs a fine
  // reference must fall like h^4.
  rp::Params p = conservative_params();
  p.damping_tor_nms_per_rad = 0.005;  // also smooth
  const double t_end = 0.48;
  auto run = [&](double h) {
    rp::IntegratorOptions o;
    o.max_substep_s = h;
    o.max_angle_rad = 1e9;
    o.max_rho_fraction = 1e9;
    rp::Plant plant(p, whirl_state(), o);
    const int periods = static_cast<int>(std::lround(t_end / 0.024));
    for (int k = 0; k < periods; ++k) EXPECT_TRUE(plant.advance(0.024, 5e-3).ok);
    return plant.state();
  };
  const rp::State ref = run(0.024 / 512);
  const double e1 = max_abs_state_diff(run(0.024 / 4), ref);
  const double e2 = max_abs_state_diff(run(0.024 / 8), ref);
  const double e3 = max_abs_state_diff(run(0.024 / 16), ref);
  const double order1 = std::log2(e1 / e2);
  const double order2 = std::log2(e2 / e3);
  EXPECT_NEAR(order1, 4.0, 0.4) << e1 << " " << e2;
  EXPECT_NEAR(order2, 4.0, 0.4) << e2 << " " << e3;
}

TEST(PlantIntegrator, AxisCrossingIsAnErrorNotNaN) {
  // At rest with no torque the rotor falls radially through the axis (zero angular momentum):
  // the polar model is singular there and must say so.
  rp::Params p = conservative_params();
  p.lateral_polar = 1.0;
  rp::State x = rp::State::Zero();
  x[rp::kRho] = 0.019;
  rp::Plant plant(p, x);
  rp::Status st;
  for (int k = 0; k < 2000 && st.ok; ++k) st = plant.advance(1e-3, 0.0);
  ASSERT_FALSE(st.ok);
  EXPECT_NE(st.message.find("singular"), std::string::npos) << st.message;
  EXPECT_TRUE(plant.state().allFinite());
  EXPECT_GT(plant.state()[rp::kRho], 0.0);
  EXPECT_TRUE(std::isfinite(plant.energy_j()));
  // Quarter of the radial period sqrt(m_t / K_r) * pi / 2 to reach the axis from rest.
  const double t_axis = 0.5 * M_PI * std::sqrt(p.total_mass_kg() / p.K_r_n_per_m);
  EXPECT_LT(plant.time_s(), 1.2 * t_axis);
  EXPECT_GT(plant.time_s(), 0.9 * t_axis);
}

TEST(PlantIntegrator, RejectsBadInputs) {
  rp::Plant plant(rp::Params{}, whirl_state());
  EXPECT_FALSE(plant.advance(0.0, 0.0).ok);
  EXPECT_FALSE(plant.advance(-1e-3, 0.0).ok);
  EXPECT_FALSE(plant.advance(1e-3, std::nan("")).ok);
  EXPECT_FALSE(plant.advance(std::numeric_limits<double>::infinity(), 0.0).ok);
  EXPECT_EQ(plant.time_s(), 0.0);
}
