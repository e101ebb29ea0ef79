// The stick-slip controllers (docs/stick-slip.md): pid-softspeed's gains from the string, the
// twist damping's sign and bound, their settings' errors, their loop check and their limits.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "rigdrive/control/controller.hpp"
#include "rigdrive/control/design.hpp"
#include "rigdrive/control/sampled.hpp"
#include "rigdrive/control/torsion.hpp"

namespace rc = rigdrive::control;

namespace {
rc::ControllerSettings scenario_settings(double period_s) {
  rc::ControllerSettings s;
  s.rig.model.K_tor_nm_per_rad = 1.0;  // config/scenarios/stick-slip.json
  s.period_s = period_s;
  return s;
}
rc::StateVec state(double theta_dot, double alpha_dot) {
  rc::StateVec x = rc::StateVec::Zero();
  x(0) = 0.019;
  x(5) = theta_dot;
  x(7) = alpha_dot;
  return x;
}
}  // namespace

TEST(Torsion, SoftSpeedGainsMatchTheStringImpedanceAndTheBitMode) {
  rc::ControllerSettings s = scenario_settings(1e-3);
  const rc::PiGains g = rc::softspeed_gains(s);
  EXPECT_NEAR(g.kp_nms, std::sqrt(1.0 * 5.9e-3), 1e-12);
  // ki = w_s^2 J: the drive's inertia resonates with the integral at w_s = sqrt(K / I1).
  EXPECT_NEAR(g.ki_nm_per_rad, (1.0 / 5.9e-3) / rc::nominal_g4(s), 1e-12);
  s.softspeed_impedance_scale = 2.0;
  s.softspeed_freq_rad_s = 10.0;
  const rc::PiGains g2 = rc::softspeed_gains(s);
  EXPECT_NEAR(g2.kp_nms, 2.0 * std::sqrt(5.9e-3), 1e-12);
  EXPECT_NEAR(g2.ki_nm_per_rad, 100.0 / rc::nominal_g4(s), 1e-12);
}

TEST(Torsion, TwistDampingOpposesTheTwistRateAndIsBounded) {
  EXPECT_LT(rc::twist_damping_torque_nm(1.0, 0.5, 0.02, 0.05), 0.0);  // rotor ahead: brake it
  EXPECT_GT(rc::twist_damping_torque_nm(0.5, 1.0, 0.02, 0.05), 0.0);
  EXPECT_NEAR(rc::twist_damping_torque_nm(1.0, 0.5, 0.02, 0.05), -0.01, 1e-15);
  EXPECT_EQ(rc::twist_damping_torque_nm(0.7, 0.7, 0.02, 0.05), 0.0);  // rigid rotation untouched
  EXPECT_EQ(rc::twist_damping_torque_nm(100.0, 0.0, 0.02, 0.05), -0.05);
}

TEST(Torsion, SoftSpeedIsPidWithTheDerivedGains) {
  const rc::ControllerSettings s = scenario_settings(1e-3);
  auto soft = rc::make_controller("pid-softspeed", s);
  auto pid = rc::make_controller("pid", rc::softspeed_pid_settings(s));
  ASSERT_NE(soft, nullptr);
  ASSERT_NE(pid, nullptr);
  EXPECT_EQ(soft->name(), "pid-softspeed");
  for (int k = 0; k < 500; ++k) {
    const rc::StateVec x = state(0.4 + 0.1 * std::sin(k * 0.03), 0.45 + 0.1 * std::cos(k * 0.05));
    EXPECT_EQ(soft->step({k * 1e-3, x}).torque_nm, pid->step({k * 1e-3, x}).torque_nm);
  }
}

TEST(Torsion, GainZeroReproducesTheInnerLawExactly) {
  rc::ControllerSettings s = scenario_settings(1e-3);
  s.torsion_gain_nms = 0.0;
  auto t = rc::make_controller("afhinf-nominal-torsion", s);
  auto inner = rc::make_controller("afhinf-nominal", s);
  ASSERT_NE(t, nullptr);
  ASSERT_NE(inner, nullptr);
  EXPECT_EQ(t->name(), "afhinf-nominal-torsion");
  for (int k = 0; k < 500; ++k) {
    rc::StateVec x = state(0.4 + 0.1 * std::sin(k * 0.03), 0.45 + 0.1 * std::cos(k * 0.05));
    x(1) = 0.5 * k * 1e-3;
    x(3) = 0.5 * k * 1e-3 + 0.01;
    EXPECT_EQ(t->step({k * 1e-3, x}).torque_nm, inner->step({k * 1e-3, x}).torque_nm);
  }
}

TEST(Torsion, DesignsPassTheLoopCheckAtTheScenarioPeriods) {
  for (double t : {1e-3, 20e-3}) {
    for (const char* name : {"pid-softspeed", "afhinf-nominal-torsion"}) {
      const rc::LoopCheck c = rc::check_loop(name, scenario_settings(t), false);
      EXPECT_TRUE(c.ok) << name << " at " << t << ": " << c.message;
    }
  }
  // A twist gain the 20 ms loop cannot take is refused with the margins.
  rc::ControllerSettings s = scenario_settings(20e-3);
  s.torsion_gain_nms = 0.1;
  std::string err;
  EXPECT_EQ(rc::make_controller("afhinf-nominal-torsion", s, &err), nullptr);
  EXPECT_NE(err.find("margin"), std::string::npos) << err;
}

TEST(Torsion, BadSettingsAreRefusedNamingTheKey) {
  for (const char* a :
       {"softspeed_impedance_scale=0", "softspeed_impedance_scale=-1", "softspeed_freq_rad_s=-1",
        "torsion_gain_nms=-0.1", "torsion_torque_max_nm=0"}) {
    rc::ControllerSettings s = scenario_settings(1e-3);
    ASSERT_EQ(rc::apply_setting(s, a), std::nullopt) << a;
    const std::string key = std::string(a).substr(0, std::string(a).find('='));
    for (const char* name : {"pid-softspeed", "afhinf-nominal-torsion"}) {
      std::string err;
      EXPECT_EQ(rc::make_controller(name, s, &err), nullptr) << a;
      EXPECT_NE(err.find(key), std::string::npos) << a << ": " << err;
    }
  }
  rc::ControllerSettings s;
  const auto e = rc::apply_setting(s, "torsion_gain_nms=abc");
  ASSERT_TRUE(e.has_value());
  EXPECT_NE(e->find("torsion_gain_nms"), std::string::npos) << *e;
}

TEST(Torsion, RespectTheTorqueAndSlewLimitsOnTheirDesign) {
  for (const char* name : {"pid-softspeed", "afhinf-nominal-torsion"}) {
    rc::ControllerSettings s = scenario_settings(1e-3);
    auto c = rc::make_controller(name, s);
    ASSERT_NE(c, nullptr) << name;
    double prev = 0.0;
    for (int k = 0; k < 3000; ++k) {
      rc::StateVec x = state(std::sin(k * 0.2) * 20.0, std::cos(k * 0.13) * 30.0);
      x(3) = std::sin(k * 0.37) * 50.0;
      const auto o = c->step({k * 1e-3, x});
      ASSERT_LE(std::abs(o.torque_nm), s.rig.torque_limit_nm + 1e-15) << name;
      ASSERT_LE(std::abs(o.torque_nm - prev), s.rig.slew_limit_nm_per_s * 1e-3 + 1e-12) << name;
      prev = o.torque_nm;
    }
  }
}
