// The estimator against the simulator's truth: the 4-DOF plant runs the paper
// scenario under a controller; every period the probes, encoder and drive readings (quantised as
// the PDO codec carries them) go through the daemon's Estimator, and its rho_dot, phi_dot are
// compared with the plant's own. Also: what the whirl-damping variant loses when it sees the
// estimate instead of the true state. Prints the table of docs/daemon.md ("Estimator").
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "rigdrive/control/controller.hpp"
#include "rigdrive/estimator/estimator.hpp"
#include "rigdrive/plant/params.hpp"
#include "rigdrive/plant/plant.hpp"

namespace rc = rigdrive::control;
namespace rd = rigdrive::estimator;
namespace rp = rigdrive::plant;

namespace {

double quantise(double v, double step) {
  return std::round(v / step) * step;
}

// Velocity of the rotor centre from the polar state (rho, psi, rho_dot, psi_dot).
std::pair<double, double> centre_velocity(double rho, double psi, double rho_dot, double psi_dot) {
  return {rho_dot * std::cos(psi) - rho * psi_dot * std::sin(psi),
          rho_dot * std::sin(psi) + rho * psi_dot * std::cos(psi)};
}

rd::SensorSample sense(const rp::State& x) {
  // PDO resolutions (docs/can-protocol.md): displacement 1 nm, angles and rates as the codec's
  // 1e-6 rad / 1e-6 rad/s are far below anything seen here; use the displacement one only.
  const double psi = x[1] + x[2];
  rd::SensorSample s;
  s.displacement_xy_m = {
      {quantise(x[0] * std::cos(psi), 1e-9), quantise(x[0] * std::sin(psi), 1e-9)}};
  s.encoder_pos_vel = {{x[1], x[5]}};
  s.drive_pos_vel = {{x[3], x[7]}};
  return s;
}

struct Truth {
  double rms_err_rho_dot = 0.0, rms_err_phi_dot = 0.0;
  double rms_rho_dot = 0.0, rms_phi_dot = 0.0;
  double rms_err_v = 0.0, rms_v = 0.0;  // rotor-centre velocity vector [m/s]
  double lag_ms = 0.0;  // shift of the best cross-correlation of v_x, estimate vs truth
  double rms_rho_m = 0.0;
  bool ok = true;
};

// Runs the plant for duration_s under `controller`; the controller sees the estimate when
// in_loop, else the true state. Errors are measured after the first second.
Truth run(const std::string& controller, double t_s, const rd::EstimatorSettings& es, bool in_loop,
          double duration_s = 10.0) {
  rc::ControllerSettings cs;
  cs.period_s = t_s;
  auto ctl = rc::make_controller(controller, cs);
  EXPECT_NE(ctl, nullptr);
  rd::Estimator est(es);
  rp::Plant plant(rp::Params{}, (rp::State() << 0.019, 0, 0, 0, 0, 0, 0, 0).finished());
  std::vector<double> true_vx, est_vx;
  Truth r;
  double s_rho = 0.0;
  long n = 0, n_all = 0, n_off_axis = 0;
  const long steps = std::lround(duration_s / t_s);
  for (long k = 0; k < steps && ctl; ++k) {
    const rp::State x = plant.state();
    const auto xe = est.update(
        sense(x), static_cast<int64_t>(std::llround(static_cast<double>(k) * t_s * 1e9)));
    rc::StateVec seen;
    for (int i = 0; i < 8; ++i) seen(i) = in_loop ? xe[static_cast<std::size_t>(i)] : x[i];
    const double u = ctl->step({plant.time_s(), seen}).torque_nm;
    if (plant.time_s() >= 1.0) {
      // The rotor centre's velocity vector is regular everywhere; rho_dot and phi_dot are polar
      // and singular at the axis, where the orbit passes (rho ~ 0.2 mm, phi_dot ~ 600 rad/s):
      // those are compared only away from it (rho >= 2 mm).
      const auto [vx, vy] = centre_velocity(x[0], x[1] + x[2], x[4], x[5] + x[6]);
      const auto [ex, ey] = centre_velocity(xe[0], xe[1] + xe[2], xe[4], xe[5] + xe[6]);
      r.rms_err_v += (ex - vx) * (ex - vx) + (ey - vy) * (ey - vy);
      r.rms_v += vx * vx + vy * vy;
      true_vx.push_back(vx);
      est_vx.push_back(ex);
      ++n;
      if (x[0] >= 2e-3) {
        const double e_rd = xe[4] - x[4];
        const double e_pd = xe[6] - x[6];
        r.rms_err_rho_dot += e_rd * e_rd;
        r.rms_err_phi_dot += e_pd * e_pd;
        r.rms_rho_dot += x[4] * x[4];
        r.rms_phi_dot += x[6] * x[6];
        ++n_off_axis;
      }
    }
    s_rho += x[0] * x[0];
    ++n_all;
    if (!plant.advance(t_s, u).ok) {
      r.ok = false;
      break;
    }
  }
  if (n == 0 || n_off_axis == 0) return r;
  r.rms_err_v = std::sqrt(r.rms_err_v / static_cast<double>(n));
  r.rms_v = std::sqrt(r.rms_v / static_cast<double>(n));
  for (double* v : {&r.rms_err_rho_dot, &r.rms_err_phi_dot, &r.rms_rho_dot, &r.rms_phi_dot}) {
    *v = std::sqrt(*v / static_cast<double>(n_off_axis));
  }
  r.rms_rho_m = std::sqrt(s_rho / static_cast<double>(n_all));
  double best = -1e300;
  for (int shift = 0; shift <= 40; ++shift) {
    double c = 0.0;
    for (std::size_t i = static_cast<std::size_t>(shift); i < est_vx.size(); ++i) {
      c += est_vx[i] * true_vx[i - static_cast<std::size_t>(shift)];
    }
    if (c > best) {
      best = c;
      r.lag_ms = static_cast<double>(shift) * t_s * 1e3;
    }
  }
  return r;
}

rd::EstimatorSettings observer(double t_s) {
  rd::EstimatorSettings s;
  s.period_s = t_s;
  if (const char* q = std::getenv("EST_Q")) s.accel_noise_density = std::atof(q);
  return s;
}
rd::EstimatorSettings derivative(double t_s, double hz) {
  rd::EstimatorSettings s = observer(t_s);
  s.method = rd::VelocityMethod::derivative;
  s.velocity_cutoff_hz = hz;
  return s;
}

}  // namespace

TEST(EstimatorTruth, ObserverBeatsTheFilteredDerivativeAtOneAndTwentyMs) {
  std::printf(
      "| T | method | rms v err [mm/s] | rms v [mm/s] | lag [ms] | rms rho_dot err [mm/s] "
      "| rms phi_dot err [rad/s] | rms phi_dot [rad/s] |\n|---|---|---|---|---|---|---|---|\n");
  for (const auto& [t, hz] : {std::pair{0.001, 30.0}, std::pair{0.02, 10.0}}) {
    const Truth obs = run("afhinf-nominal", t, observer(t), false);
    const Truth der = run("afhinf-nominal", t, derivative(t, hz), false);
    ASSERT_TRUE(obs.ok && der.ok);
    for (const auto& [name, r] : {std::pair{"observer", obs}, std::pair{"derivative", der}}) {
      // (snprintf, not string concatenation: GCC 12 at -O3 warns falsely on the latter.)
      char label[48];
      if (std::string_view(name) == "derivative") {
        std::snprintf(label, sizeof label, "derivative %d Hz", static_cast<int>(hz));
      } else {
        std::snprintf(label, sizeof label, "%s", name);
      }
      std::printf("| %g ms | %s | %.3g | %.3g | %.3g | %.3g | %.3g | %.3g |\n", t * 1e3,
                  label, r.rms_err_v * 1e3, r.rms_v * 1e3, r.lag_ms,
                  r.rms_err_rho_dot * 1e3, r.rms_err_phi_dot, r.rms_phi_dot);
    }
    // The observer follows the motion: error well below the signal, no lag of a whole period,
    // and better than the filtered derivative.
    EXPECT_LT(obs.rms_err_v, 0.1 * obs.rms_v) << "T=" << t;
    EXPECT_LT(obs.lag_ms, t * 1e3 + 1e-9) << "T=" << t;
    EXPECT_LT(obs.rms_err_v, der.rms_err_v) << "T=" << t;
    EXPECT_LT(obs.rms_err_phi_dot, der.rms_err_phi_dot) << "T=" << t;
  }
}

TEST(EstimatorTruth, WhirlDampingLosesLittleToTheEstimate) {
  std::printf("| T | whirl variant sees | rms rho [mm] |\n|---|---|---|\n");
  for (const auto& [t, hz] : {std::pair{0.001, 30.0}, std::pair{0.02, 10.0}}) {
    const Truth perfect = run("afhinf-nominal-whirl", t, observer(t), false, 20.0);
    const Truth obs = run("afhinf-nominal-whirl", t, observer(t), true, 20.0);
    const Truth der = run("afhinf-nominal-whirl", t, derivative(t, hz), true, 20.0);
    ASSERT_TRUE(perfect.ok && obs.ok && der.ok);
    std::printf(
        "| %g ms | true state | %.3f |\n| %g ms | observer | %.3f |\n"
        "| %g ms | derivative %d Hz | %.3f |\n",
        t * 1e3, perfect.rms_rho_m * 1e3, t * 1e3, obs.rms_rho_m * 1e3, t * 1e3, int(hz),
        der.rms_rho_m * 1e3);
    // With the observer, the damping keeps (nearly) what it achieves on the true state.
    EXPECT_LT(obs.rms_rho_m, perfect.rms_rho_m * 1.1 + 2e-4) << "T=" << t;
  }
}
