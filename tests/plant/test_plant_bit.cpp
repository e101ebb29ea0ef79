// The bit-rock torque (rigdrive/plant/bit_rock.hpp) checked by its definition and by physics:
// the Karnopp stick band holds below the static torque and breaks away above it, the law is
// continuous where it should be, it never adds energy, and an analytic case (constant drive
// torque against Coulomb friction) gives the expected angular momentum ramp.

#include <gtest/gtest.h>

#include <cmath>

#include "rigdrive/plant/bit_rock.hpp"
#include "rigdrive/plant/plant.hpp"
#include "rigdrive/plant/runner.hpp"

namespace rp = rigdrive::plant;

namespace {

rp::Params bit_params() {
  rp::Params p;
  p.bit_wob_n = 5.0;  // W R_b mu_s = 0.04 N*m: 40 % of the drive's 0.1 N*m limit
  p.bit_radius_m = 0.01;
  return p;
}

// Lateral motion switched off exactly: rotor centre at rest on the spring's ring rho0, no
// unbalance and no bending stiffness, so only theta and alpha move.
rp::Params torsion_only(rp::Params p) {
  p.e_m = 0.0;
  p.K_t_n_per_m = 0.0;
  p.mu = 0.0;
  return p;
}

rp::State at_ring(const rp::Params& p, double theta_dot, double alpha_dot) {
  rp::State x = rp::State::Zero();
  x[rp::kRho] = p.rho0_m;
  x[rp::kThetaDot] = theta_dot;
  x[rp::kAlphaDot] = alpha_dot;
  return x;
}

}  // namespace

TEST(PlantBit, KarnoppRuleHoldsBelowStaticTorqueAndBreaksAwayAbove) {
  const rp::Params p = bit_params();
  const double ts = 5.0 * 0.01 * 0.8;
  ASSERT_NEAR(rp::bit_static_torque_nm(p), ts, 1e-15);
  for (double net : {0.0, 0.01, -0.03, 0.9 * ts}) {
    const auto b = rp::bit_torque(p, 0.5 * p.bit_stick_band_rad_s, net);
    EXPECT_TRUE(b.stuck);
    EXPECT_DOUBLE_EQ(b.torque_nm, net);  // cancels the net torque: theta_ddot = 0
  }
  for (double net : {1.01 * ts, -2.0 * ts}) {
    const auto b = rp::bit_torque(p, 0.0, net);
    EXPECT_FALSE(b.stuck);
    EXPECT_DOUBLE_EQ(b.torque_nm, std::copysign(ts, net));
  }
  // Sliding: opposes the motion, with the paper's velocity weakening (independent evaluation).
  for (double w : {0.01, 0.5, 2.0, -3.0}) {
    const auto b = rp::bit_torque(p, w, 123.0);  // the net torque does not matter when sliding
    const double mu = 0.5 + 0.3 * std::exp(-0.9 * std::abs(w));
    EXPECT_NEAR(b.torque_nm, std::copysign(5.0 * 0.01 * mu, w), 1e-15);
    EXPECT_FALSE(b.stuck);
  }
  // Off when W = 0.
  EXPECT_EQ(rp::bit_torque(rp::Params{}, 1.0, 1.0).torque_nm, 0.0);
}

TEST(PlantBit, TorqueIsContinuousWhereItShouldBe) {
  const rp::Params p = bit_params();
  const double lipschitz =
      p.bit_wob_n * p.bit_radius_m * (p.bit_mu_static - p.bit_mu_coulomb) * p.bit_gamma_s_per_rad;
  // Sliding branch: Lipschitz in theta_dot with |dT/dw| <= W R (mu_s - mu_c) gamma.
  const double eps = 1e-6;
  for (double w = 2 * p.bit_stick_band_rad_s; w < 10.0; w *= 1.3) {
    const double d =
        std::abs(rp::bit_torque(p, w + eps, 0).torque_nm - rp::bit_torque(p, w, 0).torque_nm);
    ASSERT_LE(d, 1.0001 * lipschitz * eps) << w;
  }
  // At the band edge while breaking away: stuck side gives the static torque, sliding side
  // W R mu(band), equal to first order in gamma * band.
  const double band = p.bit_stick_band_rad_s;
  const double inside = rp::bit_torque(p, band, 1.0).torque_nm;
  const double outside = rp::bit_torque(p, band * (1 + 1e-9), 1.0).torque_nm;
  EXPECT_LE(std::abs(inside - outside), 1.0001 * lipschitz * band);
  // Inside the band and inside the static torque: continuous in the net torque (it is the net).
  EXPECT_NEAR(rp::bit_torque(p, 0, 0.02).torque_nm, rp::bit_torque(p, 0, 0.02 + eps).torque_nm,
              1.0001 * eps);
}

TEST(PlantBit, StuckBelowStaticTorqueSlipsAbove) {
  const rp::Params p = torsion_only(bit_params());
  const double ts = rp::bit_static_torque_nm(p);
  // A drive torque stepped on at rest; without damping the spring torque overshoots to twice the
  // drive torque, so 0.3 T_s stays below the static torque everywhere.
  {
    rp::Plant plant(p, at_ring(p, 0, 0));
    double max_w = 0.0;
    for (int k = 0; k < 2000; ++k) {
      ASSERT_TRUE(plant.advance(1e-3, 0.3 * ts).ok);
      max_w = std::max(max_w, std::abs(plant.state()[rp::kThetaDot]));
    }
    EXPECT_LE(max_w, p.bit_stick_band_rad_s);
    EXPECT_LT(std::abs(plant.state()[rp::kTheta]), 2.0 * p.bit_stick_band_rad_s);
    EXPECT_GT(std::abs(plant.state()[rp::kAlpha]), 1e-3) << "the rotor must wind the spring";
  }
  {
    rp::Plant plant(p, at_ring(p, 0, 0));
    for (int k = 0; k < 2000; ++k) ASSERT_TRUE(plant.advance(1e-3, 1.5 * ts).ok);
    EXPECT_GT(plant.state()[rp::kTheta], 0.1) << "above the static torque the bit must turn";
  }
}

TEST(PlantBit, ConstantDriveAgainstCoulombFrictionRampsMomentumAnalytically) {
  // mu_s = mu_c: Coulomb. With the lateral motion off, I1 theta_dd + J2 alpha_dd = u - T_c while
  // theta_dot > 0, so the angular momentum grows as L(t) = L0 + (u - T_c) t.
  rp::Params p = torsion_only(bit_params());
  p.bit_mu_static = 0.5;
  p.bit_mu_coulomb = 0.5;
  const double tc = p.bit_wob_n * p.bit_radius_m * 0.5;
  const double u = 0.06;
  rp::Plant plant(p, at_ring(p, 1.0, 1.0));
  const double j2 = p.I2_kgm2;  // e = 0
  const auto momentum = [&] {
    return p.I1_kgm2 * plant.state()[rp::kThetaDot] + j2 * plant.state()[rp::kAlphaDot];
  };
  const double l0 = momentum();
  for (int k = 1; k <= 3000; ++k) {
    ASSERT_TRUE(plant.advance(1e-3, u).ok);
    ASSERT_GT(plant.state()[rp::kThetaDot], 0.0);
    ASSERT_NEAR(momentum(), l0 + (u - tc) * 1e-3 * k, 1e-10) << k;
  }
  // Work of the bit = -T_c * (theta(t) - theta(0)).
  EXPECT_NEAR(plant.work().bit_j, -tc * plant.state()[rp::kTheta], 1e-9);
}

TEST(PlantBit, NeverAddsEnergyAndTheLedgerBalances) {
  // The paper's scenario with a bit: stick-slip of the bit end. The bit's work never increases
  // and the energy balance E - E0 - W holds with it included.
  for (double polar : {0.0, 1.0}) {
    rp::Params p = bit_params();
    p.lateral_polar = polar;
    rp::State x = rp::State::Zero();
    x[rp::kRho] = 0.019;
    x[rp::kThetaDot] = 0.1;  // some orbit angular momentum, so the polar model can run too
    x[rp::kAlphaDot] = 0.1;
    rp::Plant plant(p, x);
    double prev = 0.0;
    double max_res = 0.0;
    double max_e = 0.0;
    for (int k = 0; k < 4000; ++k) {
      const auto st = plant.advance(1e-3, 0.045);
      ASSERT_TRUE(st.ok) << st.message;
      ASSERT_LE(plant.work().bit_j, prev + 1e-15);
      prev = plant.work().bit_j;
      max_e = std::max(max_e, std::abs(plant.energy_j()));
      max_res = std::max(
          max_res, std::abs(plant.energy_j() - plant.initial_energy_j() - plant.work().total_j()));
    }
    EXPECT_LT(prev, -1e-3) << "the bit must dissipate in this run";
    EXPECT_LT(max_res, 1e-5 * max_e) << "polar " << polar;
  }
}

TEST(PlantBit, WeightOnBitStepAtAGivenTime) {
  // --set-at 1:bit_wob_n=5: no bit work before t = 1 s, dissipation after, balance kept.
  rp::Params p;
  rp::State x = rp::State::Zero();
  x[rp::kRho] = 0.019;
  rp::Plant plant(p, x);
  rp::TimedParam step;
  ASSERT_FALSE(rp::parse_timed_param("1:bit_wob_n=5", p, step).has_value());
  EXPECT_EQ(step.t_s, 1.0);
  EXPECT_EQ(step.name, "bit_wob_n");
  EXPECT_EQ(step.value, 5.0);
  double bit_work_at_1s = 1.0;
  const auto sink = [&](const rp::Sample& s) {
    if (std::abs(s.t_s - 1.0) < 1e-9) bit_work_at_1s = plant.work().bit_j;
  };
  const auto r = rp::run_offline(plant, {3.0, 1e-3}, rp::constant_torque(0.045), sink, {step});
  ASSERT_TRUE(r.status.ok) << r.status.message;
  EXPECT_EQ(bit_work_at_1s, 0.0);
  EXPECT_LT(plant.work().bit_j, -1e-3);
  EXPECT_EQ(plant.params().bit_wob_n, 5.0);
  EXPECT_LT(r.metrics.energy_balance_rel(), 1e-6);
}

TEST(PlantBit, TimedParameterErrorsNameTheProblem) {
  const rp::Params p;
  rp::TimedParam t;
  for (const char* bad :
       {"bit_wob_n=5", "x:bit_wob_n=5", "-1:bit_wob_n=5", "1:nope=5", "1:bit_wob_n=abc",
        "1:bit_wob_n=-5", "1:lateral_polar=1", "1:bit_mu_coulomb=0.9"}) {
    const auto err = rp::parse_timed_param(bad, p, t);
    ASSERT_TRUE(err.has_value()) << bad;
    EXPECT_FALSE(err->empty());
  }
  EXPECT_NE(rp::parse_timed_param("1:nope=5", p, t)->find("nope"), std::string::npos);
}
