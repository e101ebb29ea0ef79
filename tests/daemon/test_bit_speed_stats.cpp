// The daemon's online stick-slip metrics against closed forms: a sinusoidal bit speed
// m + A sin(ωt) has severity A/m and peak ratio (m + A)/m; a rectified one |A sin(ωt)| stops
// (stuck fraction from the arcsine of the threshold); no sample or a non-positive mean is NaN.
// And over the RT loop: the scripted rig's steady 0.5 rad/s encoder gives severity 0.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "rigdrive/common/run_stats.hpp"
#include "rigdrive/control/controller.hpp"
#include "rigdrive/daemon/rt_loop.hpp"
#include "rigdrive/daemon/rt_loop_config.hpp"
#include "rigdrive/daemon/status_json.hpp"
#include "scripted_rig.hpp"

namespace rd = rigdrive::daemon;
namespace rc = rigdrive::control;

TEST(BitSpeedStats, SinusoidHasSeverityAOverMean) {
  constexpr double m = 0.52, a = 0.3, w = 2.0 * std::numbers::pi * 0.7;
  rigdrive::common::BitSpeedStats s;
  const int n = 100000;  // 0.7 Hz over 100 s at 1 ms: whole periods, max and min sampled closely
  for (int k = 0; k < n; ++k) s.add(m + a * std::sin(w * k * 1e-3), 0.02);
  EXPECT_NEAR(s.mean_rad_s(), m, 1e-6);
  EXPECT_NEAR(s.severity(), a / m, 1e-5);
  EXPECT_NEAR(s.peak_ratio(), (m + a) / m, 1e-5);
  EXPECT_EQ(s.stuck_fraction(), 0.0);
  EXPECT_NEAR(s.rms_torque_nm(), 0.02, 1e-12);
}

TEST(BitSpeedStats, RectifiedSinusoidStopsForTheArcsineFraction) {
  // 200 whole half-periods sampled at 0.1 ms, the grid shifted by half a step so that no sample
  // sits on a zero crossing.
  constexpr double a = 1.0, w = 2.0 * std::numbers::pi * 0.5;
  rigdrive::common::BitSpeedStats s;
  const int n = 2'000'000;
  for (int k = 0; k < n; ++k) s.add(a * std::abs(std::sin(w * (k + 0.5) * 1e-4)), 0.0);
  const double mean = 2.0 * a / std::numbers::pi;
  EXPECT_NEAR(s.mean_rad_s(), mean, 1e-5);
  // min 0: (A - 0) / (2 mean); the sampled minimum is 8e-5 above 0.
  EXPECT_NEAR(s.severity(), a / (2.0 * mean), 5e-4);
  // |sin| <= ε for a share 2 asin(ε)/π of the time.
  const double stuck =
      2.0 * std::asin(rigdrive::common::BitSpeedStats::kStuckSpeedRadS / a) / std::numbers::pi;
  EXPECT_NEAR(s.stuck_fraction(), stuck, 2e-4);
}

TEST(BitSpeedStats, NoSampleOrNonPositiveMeanIsNan) {
  rigdrive::common::BitSpeedStats s;
  EXPECT_TRUE(std::isnan(s.severity()));
  EXPECT_TRUE(std::isnan(s.stuck_fraction()));
  EXPECT_TRUE(std::isnan(s.rms_torque_nm()));
  s.add(-0.2, 0.0);
  s.add(0.1, 0.0);
  EXPECT_TRUE(std::isnan(s.severity())) << "mean -0.05 rad/s: backwards, no severity";
  EXPECT_TRUE(std::isnan(s.peak_ratio()));
  EXPECT_EQ(s.stuck_fraction(), 0.0);
}

namespace {
int64_t rig_now(void* ctx) {
  return static_cast<rigdrive::test::ScriptedRig*>(ctx)->now_ns();
}
void rig_sleep(void* ctx, int64_t t) {
  auto* rig = static_cast<rigdrive::test::ScriptedRig*>(ctx);
  if (t > rig->now_ns()) rig->set_now(t);
}
}  // namespace

TEST(BitSpeedStats, TheLoopsStatusCarriesThemOnTheEstimate) {
  rigdrive::test::ScriptedRig rig;  // encoder: a steady 0.5 rad/s
  rd::Config cfg;
  cfg.loop.period_ns = 1'000'000;
  cfg.loop.start_armed = true;
  cfg.metrics.settle_s = 0.1;
  cfg.metrics.window_s = 0.5;
  rc::ControllerSettings cs;
  cs.period_s = 1e-3;
  std::string err;
  auto ctl = rc::make_controller("pid", cs, &err);
  ASSERT_NE(ctl, nullptr) << err;
  rd::RtLoop loop(rd::rt_loop_params(cfg), rig, *ctl, rd::LoopClock{&rig_now, &rig, &rig_sleep});
  int64_t deadline = rig.now_ns();
  for (int i = 0; i < 4000 && !loop.snapshot().metrics_complete; ++i) {
    rig.set_now(deadline);
    loop.run_cycle(deadline);
    deadline += cfg.loop.period_ns;
  }
  const rd::Snapshot s = loop.snapshot();
  ASSERT_TRUE(s.metrics_complete);
  const nlohmann::json m = rd::run_metrics(s, cfg.loop.period_ns);
  EXPECT_EQ(s.bit_speed.n, s.control.n_speed);
  EXPECT_NEAR(m["bit_speed_mean_rad_s"].get<double>(), 0.5, 1e-3);
  EXPECT_NEAR(m["stick_slip_severity"].get<double>(), 0.0, 1e-3);
  EXPECT_NEAR(m["bit_speed_peak_ratio"].get<double>(), 1.0, 1e-3);
  EXPECT_EQ(m["stuck_fraction"].get<double>(), 0.0);
  EXPECT_GE(m["rms_torque_nm"].get<double>(), 0.0);
}
