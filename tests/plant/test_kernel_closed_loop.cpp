// The fast afhinf-nominal step against the implementation before it (Kernel::reference) in a
// long closed loop on the 4-DOF plant: 60 s at 1 ms. A single step agrees to ~1e-15 of the
// torque (tests/control/test_fast_kernel.cpp); through 60 000 steps of the loop and the Θ
// integrators the rounding differences add up: measured 5e-12 of the largest torque and 1.4e-12
// of Θ's scale, bound here at 1e-11 (a difference that grew through the loop would exceed it by
// orders of magnitude). The research law afhinf (loop check refused) is not compared: its loop is
// unstable and any rounding difference grows without bound.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include "rigdrive/closed_loop/closed_loop.hpp"
#include "rigdrive/control/controller.hpp"
#include "rigdrive/plant/params.hpp"
#include "rigdrive/plant/plant.hpp"
#include "rigdrive/plant/runner.hpp"

namespace rc = rigdrive::control;
namespace rp = rigdrive::plant;

namespace {

struct Trace {
  std::vector<double> u;
  std::vector<double> theta_f, theta_g;
};

Trace run(const std::string& name, rc::Kernel kernel, double duration_s) {
  rc::ControllerSettings cs;
  cs.kernel = kernel;
  cs.period_s = 1e-3;
  auto ctl = rc::make_controller(name, cs);
  EXPECT_TRUE(ctl);
  rigdrive::closed_loop::ClosedLoop loop(std::move(ctl), cs.rig.torque_limit_nm, cs.period_s);
  rp::Plant plant(rp::Params{}, (rp::State() << 0.019, 0, 0, 0, 0, 0, 0, 0).finished());
  Trace out;
  const rp::RunResult r = rp::run_offline(plant, {duration_s, 1e-3}, loop.torque_source(),
                                          [&](const rp::Sample& s) { out.u.push_back(s.u_nm); });
  EXPECT_TRUE(r.status.ok);
  const auto tf = loop.controller().theta_f(), tg = loop.controller().theta_g();
  out.theta_f.assign(tf.begin(), tf.end());
  out.theta_g.assign(tg.begin(), tg.end());
  return out;
}

}  // namespace

class KernelClosedLoop : public ::testing::TestWithParam<std::string> {};

TEST_P(KernelClosedLoop, SixtySecondsSameTorquesAndTheta) {
  const Trace fast = run(GetParam(), rc::Kernel::fast, 60.0);
  const Trace ref = run(GetParam(), rc::Kernel::reference, 60.0);
  ASSERT_EQ(fast.u.size(), ref.u.size());
  ASSERT_GT(fast.u.size(), 59000u);
  double u_max = 0.0, du = 0.0;
  for (std::size_t i = 0; i < ref.u.size(); ++i) {
    u_max = std::max(u_max, std::abs(ref.u[i]));
    du = std::max(du, std::abs(fast.u[i] - ref.u[i]));
  }
  ASSERT_GT(u_max, 0.0);
  EXPECT_LE(du, 1e-11 * u_max) << du / u_max;
  double dth = 0.0, scale = 0.0;
  for (std::size_t i = 0; i < ref.theta_f.size(); ++i) {
    scale = std::max({scale, std::abs(ref.theta_f[i]), std::abs(ref.theta_g[i])});
    dth = std::max({dth, std::abs(fast.theta_f[i] - ref.theta_f[i]),
                    std::abs(fast.theta_g[i] - ref.theta_g[i])});
  }
  dth /= scale;
  std::printf("%s: torque %.3g of the largest, theta %.3g of its scale\n", GetParam().c_str(),
              du / u_max, dth);
  EXPECT_LE(dth, 1e-11) << dth;
}

INSTANTIATE_TEST_SUITE_P(Laws, KernelClosedLoop, ::testing::Values("afhinf-nominal"));
