// Controller behaviour independent of the plant: faults, limits, settings, factory, Theta I/O.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "rigdrive/control/controller.hpp"
#include "rigdrive/control/sampled.hpp"

namespace rc = rigdrive::control;

namespace {
rc::StateVec rest() {
  rc::StateVec x = rc::StateVec::Zero();
  x(0) = 0.019;
  return x;
}
}  // namespace

// Research settings: every controller can be built, checked or not (the loop check itself is
// tested in test_sampled.cpp).
rc::ControllerSettings unchecked() {
  rc::ControllerSettings s;
  s.loop_check = false;
  return s;
}

TEST(Factory, KnowsTheFourControllersAndRejectsOthersByName) {
  for (const char* n : {"none", "pid", "afhinf", "afhinf-literal"}) {
    std::string err;
    auto c = rc::make_controller(n, unchecked(), &err);
    ASSERT_NE(c, nullptr) << n << ": " << err;
    EXPECT_EQ(c->name(), n);
  }
  std::string err;
  EXPECT_EQ(rc::make_controller("lqr", rc::ControllerSettings{}, &err), nullptr);
  EXPECT_NE(err.find("lqr"), std::string::npos);
}

TEST(Factory, InvalidSettingsAreRejectedWithTheReason) {
  rc::ControllerSettings s;
  s.rho_att = 1.5;
  std::string err;
  EXPECT_EQ(rc::make_controller("afhinf", s, &err), nullptr);
  EXPECT_NE(err.find("rho_att"), std::string::npos) << err;
}

TEST(Faults, NonFiniteInputGivesZeroTorqueAndAFlag) {
  for (const auto& name : rc::controller_names()) {
    auto c = rc::make_controller(name, unchecked());
    for (int k = 0; k < 20; ++k) c->step({k * 1e-3, rest()});
    for (double bad :
         {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
      for (int i = 0; i < 8; ++i) {
        rc::StateVec x = rest();
        x(i) = bad;
        const auto o = c->step({0.03, x});
        EXPECT_EQ(o.fault, rc::Fault::non_finite_input) << name << " input " << i;
        EXPECT_EQ(o.torque_nm, 0.0) << name;
      }
      const auto o = c->step({bad, rest()});
      EXPECT_EQ(o.fault, rc::Fault::non_finite_input);
      EXPECT_EQ(o.torque_nm, 0.0);
    }
    // Recovers on good input, starting again from zero torque within the slew limit.
    const auto o = c->step({0.031, rest()});
    EXPECT_EQ(o.fault, rc::Fault::none);
    EXPECT_LE(std::abs(o.torque_nm), 20.0 * 0.001 + 1e-12) << name;
  }
}

TEST(Limits, TorqueAndSlewAreRespectedForArbitraryStates) {
  rc::ControllerSettings s = unchecked();
  s.rig.torque_limit_nm = 0.05;
  s.rig.slew_limit_nm_per_s = 10.0;
  for (const auto& name : rc::controller_names()) {
    auto c = rc::make_controller(name, s);
    double prev = 0.0;
    for (int k = 0; k < 3000; ++k) {
      rc::StateVec x = rest();
      x(3) = std::sin(k * 0.37) * 50.0;  // wild states: the law would ask for huge torques
      x(7) = std::cos(k * 0.11) * 30.0;
      x(0) = 0.019 + 0.01 * std::sin(k * 0.05);
      const auto o = c->step({k * 1e-3, x});
      ASSERT_TRUE(std::isfinite(o.torque_nm));
      ASSERT_LE(std::abs(o.torque_nm), 0.05 + 1e-15) << name;
      ASSERT_LE(std::abs(o.torque_nm - prev), 10.0 * 1e-3 + 1e-12) << name << " k=" << k;
      prev = o.torque_nm;
    }
  }
}

TEST(Limits, ProjectionKeepsThetaInsideItsBall) {
  rc::ControllerSettings s = unchecked();
  s.theta_f_max = 5.0;
  s.theta_g_max = 0.5;
  s.gamma_f = 1e4;  // learn fast so that the bound is hit
  s.gamma_g = 1e3;
  auto c = rc::make_controller("afhinf", s);
  ASSERT_NE(c, nullptr);
  for (int k = 0; k < 2000; ++k) {
    rc::StateVec x = rest();
    x(7) = std::sin(k * 0.01);
    c->step({k * 1e-3, x});
    ASSERT_LE(c->theta_f_norm(), 5.0 * (1 + 1e-12));
    ASSERT_LE(c->theta_g_norm(), 0.5 * (1 + 1e-12));
    ASSERT_TRUE(c->theta_in_bound());
  }
}

TEST(Theta, ShapeGetSetAndMismatchRejected) {
  auto c = rc::make_controller("afhinf", unchecked());
  const auto shape = c->theta_shape();
  EXPECT_EQ(shape.rules, 100);
  EXPECT_EQ(shape.outputs, 4);
  ASSERT_EQ(c->theta_f().size(), 400u);
  EXPECT_DOUBLE_EQ(c->theta_f()[123], 0.03);
  EXPECT_DOUBLE_EQ(c->theta_g()[399], 0.01);
  EXPECT_NEAR(c->theta_f_norm(), 0.03 * 20.0, 1e-12);  // sqrt(400) = 20

  std::vector<double> v(400);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = 0.001 * static_cast<double>(i);
  EXPECT_TRUE(c->set_theta_f(v));
  EXPECT_DOUBLE_EQ(c->theta_f()[250], 0.25);
  std::vector<double> wrong(399, 1.0);
  EXPECT_FALSE(c->set_theta_g(wrong));
  EXPECT_DOUBLE_EQ(c->theta_g()[0], 0.01);  // unchanged
  v[7] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(c->set_theta_f(v));
  EXPECT_DOUBLE_EQ(c->theta_f()[7], 0.007);  // unchanged
  c->reset();
  EXPECT_DOUBLE_EQ(c->theta_f()[250], 0.03);

  auto pid = rc::make_controller("pid", rc::ControllerSettings{});
  EXPECT_EQ(pid->theta_shape().size(), 0);
  EXPECT_TRUE(pid->set_theta_f({}));
  EXPECT_FALSE(pid->set_theta_f(v));
}

TEST(Settings, ApplyParsesAndRejectsWithNames) {
  rc::ControllerSettings s;
  EXPECT_FALSE(rc::apply_setting(s, "gamma_f=4.5").has_value());
  EXPECT_DOUBLE_EQ(s.gamma_f, 4.5);
  EXPECT_FALSE(rc::apply_setting(s, "k1=1,2,3,4").has_value());
  EXPECT_DOUBLE_EQ(s.k1[2], 3.0);
  EXPECT_FALSE(rc::apply_setting(s, "k1.4=70").has_value());
  EXPECT_DOUBLE_EQ(s.k1[3], 70.0);
  EXPECT_FALSE(rc::apply_setting(s, "theta_g_init=500").has_value());
  EXPECT_DOUBLE_EQ(s.theta_g_init[1], 500.0);
  EXPECT_FALSE(rc::apply_setting(s, "law=literal").has_value());
  EXPECT_EQ(s.law, rc::LawVariant::literal);
  EXPECT_FALSE(rc::apply_setting(s, "setpoints=5:1.0,10:0.5").has_value());
  ASSERT_EQ(s.setpoints.size(), 2u);
  EXPECT_DOUBLE_EQ(s.setpoints[1].speed_rad_s, 0.5);
  EXPECT_FALSE(rc::apply_setting(s, "range.rho.max=0.02").has_value());
  EXPECT_DOUBLE_EQ(s.ranges[0].max, 0.02);

  const rc::ControllerSettings before = s;
  for (const char* bad : {"gamma_f=abc", "gamma_f=", "nosuch=1", "k1=1,2", "law=maybe",
                          "fuzzy_sets=2.5", "=3", "gamma_f", "gamma_f=nan", "setpoints=1-2"}) {
    const auto err = rc::apply_setting(s, bad);
    ASSERT_TRUE(err.has_value()) << bad;
    EXPECT_FALSE(err->empty());
  }
  EXPECT_EQ(s.gamma_f, before.gamma_f);
  EXPECT_EQ(s.k1, before.k1);
  const auto err = rc::apply_setting(s, "nosuch=1");
  EXPECT_NE(err->find("nosuch"), std::string::npos);
}

TEST(Settings, ValidateNamesTheFailedCondition) {
  struct Case {
    const char* assignment;
    const char* expect;
  };
  for (const Case& c :
       {Case{"kappa_g=1.0", "kappa_g"}, Case{"gamma_f=-1", "gamma_f"}, Case{"k1.3=-2", "Hurwitz"},
        Case{"p1=0.001", "positive definite"}, Case{"p2=-1.2026,-1.0846,-0.9781,-1.5049", "(38)"},
        Case{"range.phi.max=-2", "range.phi"}, Case{"q_weight=0", "q_weight"}}) {
    rc::ControllerSettings s;
    ASSERT_FALSE(rc::apply_setting(s, c.assignment).has_value()) << c.assignment;
    const auto err = rc::validate(s);
    ASSERT_TRUE(err.has_value()) << c.assignment;
    EXPECT_NE(err->find(c.expect), std::string::npos) << c.assignment << " -> " << *err;
  }
}

TEST(Settings, TheRigsNumbersAreNotControllerSettingsAndSayWhereTheyWent) {
  for (const char* moved :
       {"torque_limit_nm=0.2", "slew_limit_nm_per_s=10", "ref_speed_rad_s=1",
        "nominal_I1_kgm2=0.01", "nominal_K_tor_nm_per_rad=2", "nominal_I2_kgm2=0.002",
        "nominal_m_kg=1", "nominal_m_b_kg=0.01", "nominal_e_m=0.01"}) {
    rc::ControllerSettings s;
    const auto err = rc::apply_setting(s, moved);
    ASSERT_TRUE(err.has_value()) << moved;
    EXPECT_NE(err->find("rig file"), std::string::npos) << *err;
  }
}

TEST(Pid, SpeedErrorPushesTorqueTheRightWay) {
  // A rotor slower than the reference gets positive torque; faster gets negative.
  auto c = rc::make_controller("pid", rc::ControllerSettings{});
  rc::StateVec slow = rest();
  slow(7) = 0.0;
  EXPECT_GT(c->step({0.0, slow}).torque_nm, 0.0);
  c->reset();
  rc::StateVec fast = rest();
  fast(7) = 2.0;
  EXPECT_LT(c->step({0.0, fast}).torque_nm, 0.0);
}

TEST(Faults, NonFiniteAfterTheAdaptationGivesZeroTorqueByItself) {
  // Theta so large that its norm overflows in the update (no bound to rescue it): the library
  // itself must answer torque 0 with the fault, not the limited command of that step.
  for (const char* name : {"afhinf", "afhinf-nominal"}) {
    rc::ControllerSettings s = unchecked();
    s.theta_bound = rc::ThetaBound::none;
    auto c = rc::make_controller(name, s);
    ASSERT_NE(c, nullptr);
    (void)c->step({0.0, rest()});
    const std::vector<double> huge(c->theta_f().size(), 1e200);
    ASSERT_TRUE(c->set_theta_f(huge));
    const auto o = c->step({1e-3, rest()});
    EXPECT_EQ(o.fault, rc::Fault::non_finite_internal) << name;
    EXPECT_EQ(o.torque_nm, 0.0) << name;
    EXPECT_TRUE(std::isfinite(c->theta_f_norm())) << name;  // restarted from Theta(0)
    const auto next = c->step({2e-3, rest()});
    EXPECT_EQ(next.fault, rc::Fault::none) << name;
    EXPECT_LE(std::abs(next.torque_nm), s.rig.slew_limit_nm_per_s * 1e-3 + 1e-12) << name;
  }
}

// ControllerTraits::needs_stator is what the daemon refuses on a rig without a stator encoder, so
// it must be true of every law whose torque depends on theta or theta-dot and false only where it
// does not: each controller is stepped twice from the same state, once with theta and theta-dot
// changed, and the torques compared.
TEST(Factory, NeedsStatorIsTrueExactlyForTheLawsThatUseTheta) {
  for (const std::string& name : rc::controller_names()) {
    SCOPED_TRACE(name);
    const auto traits = rc::controller_traits(name);
    ASSERT_TRUE(traits.has_value());
    std::string err;
    auto a = rc::make_controller(name, unchecked(), &err);
    auto b = rc::make_controller(name, unchecked(), &err);
    ASSERT_NE(a, nullptr) << err;
    ASSERT_NE(b, nullptr) << err;
    bool differs = false;
    for (int k = 0; k < 20; ++k) {
      rc::ControlInput in;
      in.t_s = 0.02 * k;
      in.x = rest();
      in.x(3) = 0.1 * k;         // alpha
      in.x(7) = 0.4 + 0.01 * k;  // alpha-dot
      in.x(4) = 1e-4;            // rho-dot
      rc::ControlInput moved = in;
      moved.x(1) = in.x(3) - 0.05;  // theta: a twist
      moved.x(5) = in.x(7) + 0.2;   // theta-dot
      in.x(1) = in.x(3);
      in.x(5) = in.x(7);
      const double ua = a->step(in).torque_raw_nm;
      const double ub = b->step(moved).torque_raw_nm;
      differs = differs || std::abs(ua - ub) > 1e-12;
    }
    EXPECT_EQ(differs, traits->needs_stator)
        << (differs ? "the torque depends on theta but needs_stator is false"
                    : "needs_stator is true but the torque does not depend on theta");
  }
}
