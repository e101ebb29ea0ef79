// Whirl damping: the derivation of the power paths against the plant model, the sign
// of the damping term's power, the wrappers, and the decay of the whirl energy in closed loop.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <random>

#include "alloc_counter.hpp"
#include "rigdrive/control/controller.hpp"
#include "rigdrive/control/whirl.hpp"
#include "rigdrive/plant/plant.hpp"
#include "whirl_energy.hpp"

namespace rigdrive::whirl {
namespace {

using control::ControlInput;
using control::ControllerSettings;
using control::StateVec;

// Random state: rho in (0.5 mm, 20 mm) (in and out of contact), angles anywhere, velocities of
// the size seen in the runs (whirl ~0.1 m/s, near-axis orbit rates of tens of rad/s).
State random_state(std::mt19937& rng) {
  std::uniform_real_distribution<double> rho(5e-4, 0.0200);
  std::uniform_real_distribution<double> ang(-10.0, 10.0);
  std::uniform_real_distribution<double> v(-0.3, 0.3);
  std::uniform_real_distribution<double> w(-20.0, 20.0);
  State x;
  x << rho(rng), ang(rng), ang(rng), ang(rng), v(rng), w(rng), w(rng), w(rng);
  return x;
}

StateVec to_control(const State& x) {
  StateVec s;
  for (int i = 0; i < 8; ++i) s(i) = x[i];
  return s;
}

// dE_w/dt by the chain rule with the plant's accelerations: independent of the path split.
double rate_from_plant(const Params& p, const State& x, double u, double f_t) {
  const Vec4 qdd = plant::accelerations(p, x.head<4>(), x.tail<4>(), u, Vec4::Zero(), f_t);
  return whirl_energy_rate_w(p, x, qdd);
}

TEST(WhirlPaths, PathSplitEqualsChainRuleAtRandomStates) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.1, 0.1), ft(-50.0, 50.0);
  Params p;
  p.damping_r_ns_per_m = 0.3;  // exercise the viscous path too
  p.damping_t_ns_per_m = 0.2;
  for (int i = 0; i < 2000; ++i) {
    const State x = random_state(rng);
    const double ui = u(rng);
    const double fi = x[0] > p.clearance_m() ? ft(rng) : 0.0;
    const double chain = rate_from_plant(p, x, ui, fi);
    const WhirlPowers w = whirl_powers(p, x, ui, fi);
    const double scale = std::abs(w.unbalance_torque_w) + std::abs(w.unbalance_rest_w) +
                         std::abs(w.bending_w) + std::abs(w.friction_w) + std::abs(w.viscous_w) +
                         1e-12;
    ASSERT_NEAR(w.total_w(), chain, 1e-9 * scale) << "state " << i;
  }
}

TEST(WhirlPaths, TorqueEntersOnlyThroughTheUnbalanceCoefficient) {
  // d(dE_w/dt)/du from the plant (finite difference, exact for an affine map) equals
  // b(x) = -(M_t c / Delta) s_w, with s_w the controller's parameter-free whirl_velocity_m_s.
  std::mt19937 rng(11);
  Params p;
  const double mt = p.total_mass_kg();
  const double c = p.m_b_kg * p.e_m;
  const double delta = p.e_m * p.e_m * p.m_kg * p.m_b_kg + p.I2_kgm2 * mt;
  for (int i = 0; i < 1000; ++i) {
    const State x = random_state(rng);
    const double du = 0.05;
    const double fd = (rate_from_plant(p, x, du, 0.0) - rate_from_plant(p, x, -du, 0.0)) / (2 * du);
    const double b = -(mt * c / delta) * control::whirl_velocity_m_s(to_control(x));
    ASSERT_NEAR(fd, b, 1e-8 * (std::abs(b) + 1e-6)) << "state " << i;
    ASSERT_NEAR(torque_power_coeff(p, x), b, 1e-12 * (std::abs(b) + 1e-9));
  }
}

TEST(WhirlDamping, PowerIntoWhirlNeverPositiveAtRandomStates) {
  // The damping torque alone, and its effective share sat(u_s + u_w) - sat(u_s) next to any speed
  // command u_s inside the limit, for gains up to saturation, with perturbed plants: the change
  // of dE_w/dt it causes (plant accelerations) is <= 0.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> gain(0.0, 50.0), us(-0.1, 0.1), f(0.8, 1.2);
  const double limit = 0.1;
  int active = 0;
  for (int i = 0; i < 5000; ++i) {
    Params p;
    p.m_kg *= f(rng);
    p.m_b_kg *= f(rng);
    p.I2_kgm2 *= f(rng);
    p.e_m *= f(rng);
    const State x = random_state(rng);
    const double u_w = control::whirl_damping_torque_nm(control::whirl_velocity_m_s(to_control(x)),
                                                        gain(rng), limit);
    const double u_s = us(rng);
    const double u_eff = std::clamp(u_s + u_w, -limit, limit) - u_s;
    const double alone = rate_from_plant(p, x, u_w, 0.0) - rate_from_plant(p, x, 0.0, 0.0);
    const double shared = rate_from_plant(p, x, u_s + u_eff, 0.0) - rate_from_plant(p, x, u_s, 0.0);
    const double tol = 1e-12 * (std::abs(rate_from_plant(p, x, 0.0, 0.0)) + 1e-9);
    ASSERT_LE(alone, tol) << "state " << i;
    ASSERT_LE(shared, tol) << "state " << i;
    if (alone < -tol) ++active;
  }
  EXPECT_GT(active, 4000);  // the term is not trivially zero
}

ControllerSettings whirl_settings(double gain) {
  ControllerSettings s;
  s.whirl_gain_ns = gain;
  return s;
}

TEST(WhirlController, RegisteredAndSettable) {
  ControllerSettings s;
  ASSERT_FALSE(control::apply_setting(s, "whirl_gain_ns=2.5"));
  ASSERT_FALSE(control::apply_setting(s, "whirl_filter_s=0.002"));
  ASSERT_FALSE(control::apply_setting(s, "whirl_decouple_s=0"));
  ASSERT_FALSE(control::apply_setting(s, "whirl_torque_max_nm=0.05"));
  ASSERT_FALSE(control::apply_setting(s, "whirl_inertia_kgm2=0.01"));
  EXPECT_DOUBLE_EQ(s.whirl_gain_ns, 2.5);
  for (const char* n : {"afhinf-nominal-whirl", "pid-whirl"}) {
    std::string err;
    auto c = control::make_controller(n, s, &err);
    ASSERT_TRUE(c) << err;
    EXPECT_EQ(c->name(), n);
  }
  s.whirl_gain_ns = -1.0;
  std::string err;
  EXPECT_FALSE(control::make_controller("pid-whirl", s, &err));
  EXPECT_NE(err.find("whirl_gain_ns"), std::string::npos) << err;
}

// Runs a controller on the plant from the paper's initial state; returns E_w at the end.
struct ClosedLoopRun {
  double ew0 = 0, ew_end = 0, max_abs_u = 0, max_slew = 0;
  bool ok = true;
};
ClosedLoopRun run(const std::string& name, const ControllerSettings& s, double duration_s) {
  auto c = control::make_controller(name, s);
  EXPECT_TRUE(c);
  Params p;
  State x0 = State::Zero();
  x0[0] = 0.019;
  plant::Plant pl(p, x0);
  ClosedLoopRun r;
  r.ew0 = whirl_energy_j(p, pl.state());
  double last_u = 0.0;
  const long n = std::lround(duration_s / 1e-3);
  for (long k = 0; k < n && c; ++k) {
    const auto out = c->step(ControlInput{pl.time_s(), to_control(pl.state())});
    r.max_abs_u = std::max(r.max_abs_u, std::abs(out.torque_nm));
    r.max_slew = std::max(r.max_slew, std::abs(out.torque_nm - last_u) / 1e-3);
    last_u = out.torque_nm;
    if (!pl.advance(1e-3, out.torque_nm).ok) {
      r.ok = false;
      break;
    }
  }
  r.ew_end = whirl_energy_j(p, pl.state());
  return r;
}

TEST(WhirlController, GainZeroReproducesTheInnerLaw) {
  for (const char* inner : {"pid", "afhinf-nominal"}) {
    auto a = control::make_controller(inner, whirl_settings(0.0));
    auto b = control::make_controller(std::string(inner) + "-whirl", whirl_settings(0.0));
    ASSERT_TRUE(a && b);
    std::mt19937 rng(5);
    for (int k = 0; k < 500; ++k) {
      const StateVec x = to_control(random_state(rng));
      const double t = 1e-3 * k;
      EXPECT_DOUBLE_EQ(a->step({t, x}).torque_nm, b->step({t, x}).torque_nm) << inner << k;
    }
  }
}

TEST(WhirlController, LimitsFaultsAndNoAllocation) {
  ControllerSettings s = whirl_settings(200.0);  // far into saturation
  auto c = control::make_controller("afhinf-nominal-whirl", s);
  ASSERT_TRUE(c);
  std::mt19937 rng(9);
  double last = 0.0;
  rigdrive::test::CountAllocations count;
  for (int k = 0; k < 2000; ++k) {
    const auto out = c->step({1e-3 * k, to_control(random_state(rng))});
    ASSERT_LE(std::abs(out.torque_nm), s.rig.torque_limit_nm + 1e-15);
    if (k > 0) {
      ASSERT_LE(std::abs(out.torque_nm - last), s.rig.slew_limit_nm_per_s * 1e-3 + 1e-12);
    }
    last = out.torque_nm;
  }
  EXPECT_EQ(count.stop(), 0) << "step() allocated";
  StateVec bad = StateVec::Zero();
  bad(4) = std::nan("");
  const auto out = c->step({2.0, bad});
  EXPECT_EQ(out.torque_nm, 0.0);
  EXPECT_NE(out.fault, control::Fault::none);
}

// Physics: from the paper's initial state, reference speed held at 5 rpm, 10 s.
TEST(WhirlEnergy, DecaysWithDampingAndNotWithoutPid) {
  const ClosedLoopRun off = run("pid-whirl", whirl_settings(0.0), 10.0);
  const ClosedLoopRun on = run("pid-whirl", ControllerSettings{}, 10.0);
  ASSERT_TRUE(off.ok && on.ok);
  EXPECT_GT(off.ew_end, 0.8 * off.ew0) << "gain 0: E_w " << off.ew0 << " -> " << off.ew_end;
  EXPECT_LT(on.ew_end, 0.4 * on.ew0) << "damped: E_w " << on.ew0 << " -> " << on.ew_end;
  EXPECT_LE(on.max_abs_u, 0.1 + 1e-15);
}

}  // namespace
}  // namespace rigdrive::whirl
