// whirl_study: closed-loop runs of the whirl-damping study (docs/whirl-damping.md). One JSON
// object per run on stdout: the controller and whirl metrics and the whirl-energy bookkeeping by
// path.
//
//   whirl_study [--controller NAME] [--cset NAME=VALUE]... [--pset NAME=VALUE]...
//               [--duration S] [--csv FILE] [--mc N --seed S] [--label TEXT]
//               [--est-hz F [--probe-noise-m N] [--delay-periods D]]
//
// --mc N runs N plant-parameter draws, each physical parameter uniform in +-20% of nominal
// (the controller keeps its nominal design); --csv writes t,rho,theta_dot,alpha_dot,u,E_w.

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "rigdrive/control/controller.hpp"
#include "rigdrive/estimator/estimator.hpp"
#include "rigdrive/plant/plant.hpp"
#include "whirl_energy.hpp"

namespace {

using rigdrive::control::ControlInput;
using rigdrive::control::ControllerSettings;
using rigdrive::plant::Params;
using rigdrive::plant::Plant;
using rigdrive::plant::State;

struct RunConfig {
  std::string controller = "afhinf-nominal-whirl";
  ControllerSettings cs;
  Params params;
  double duration_s = 20.0;
  double dt_s = 1e-3;
  std::string csv;
  // The daemon's estimate instead of the true state (0 = true state): its derivative method at
  // est_hz (rho_dot, phi_dot by a filtered backward difference), probes x, y with Gaussian noise,
  // the whole sample delay_periods old.
  double est_hz = 0.0;
  double probe_noise_m = 0.0;
  int delay_periods = 0;
};

// The daemon's estimator (rigdrive::estimator, derivative method at est_hz) fed with what the
// rig's sensors would send from a state delay_periods old: the probes' x, y with Gaussian noise,
// the encoder's theta, theta_dot and the drive's alpha, alpha_dot.
class SensedEstimate {
 public:
  SensedEstimate(double hz, double noise_m, int delay, unsigned seed)
      : est_(hz), noise_(noise_m), delay_(delay), rng_(seed) {}
  State update(const State& truth, double dt) {
    hist_.push_back(truth);
    if (static_cast<int>(hist_.size()) > delay_ + 1) hist_.erase(hist_.begin());
    const State& x = hist_.front();
    std::normal_distribution<double> n(0.0, noise_);
    const double px = x[0] * std::cos(x[1] + x[2]) + (noise_ > 0 ? n(rng_) : 0.0);
    const double py = x[0] * std::sin(x[1] + x[2]) + (noise_ > 0 ? n(rng_) : 0.0);
    rigdrive::estimator::SensorSample s;
    s.displacement_xy_m = {{px, py}};
    s.encoder_pos_vel = {{x[1], x[5]}};
    s.drive_pos_vel = {{x[3], x[7]}};
    const std::array<double, 8> e = est_.update(s, t_ns_);
    t_ns_ += std::llround(dt * 1e9);
    return Eigen::Map<const State>(e.data());
  }

 private:
  rigdrive::estimator::Estimator est_;
  double noise_;
  int delay_;
  std::mt19937 rng_;
  std::vector<State> hist_;
  std::int64_t t_ns_ = 0;
};

nlohmann::json run_one(const RunConfig& c) {
  std::string err;
  auto ctl = rigdrive::control::make_controller(c.controller, c.cs, &err);
  nlohmann::json j;
  j["controller"] = c.controller;
  if (!ctl) {
    j["ok"] = false;
    j["error"] = err;
    return j;
  }
  State x0 = State::Zero();
  x0[0] = 0.019;  // the paper's initial state
  Plant plant(c.params, x0);
  std::ofstream csv;
  if (!c.csv.empty()) {
    csv.open(c.csv);
    csv << "t,rho,phi,theta_dot,alpha_dot,u,u_w_share,E_w\n";
  }
  const long periods = std::lround(c.duration_s / c.dt_s);
  const double lim = c.cs.rig.torque_limit_nm;
  double sum_rho2 = 0, max_u = 0, e_th2 = 0, e_al2 = 0, max_rho = 0;
  long n = 0, n_after = 0, n_lim = 0;
  rigdrive::whirl::WhirlPowers acc;  // integrated [J]
  const double ew0 = rigdrive::whirl::whirl_energy_j(c.params, plant.state());
  double ew_last5 = 0, ew10 = 0;
  double unb_bound_j = 0;  // -L * integral |b(x)|: the most the direct torque share could drain
  long n_last5 = 0;
  bool ok = true;
  std::string msg;
  SensedEstimate est(c.est_hz, c.probe_noise_m, c.delay_periods, 17);
  const bool use_est = c.est_hz > 0.0;
  for (long k = 0; k < periods; ++k) {
    const double t = plant.time_s();
    const State x = plant.state();
    const auto out = ctl->step(ControlInput{t, use_est ? est.update(x, c.dt_s) : x});
    const double u = out.torque_nm;
    sum_rho2 += x[0] * x[0];
    max_rho = std::max(max_rho, x[0]);
    max_u = std::max(max_u, std::abs(u));
    if (std::abs(u) >= lim * (1.0 - 1e-9)) ++n_lim;
    ++n;
    if (t >= 2.0) {
      e_th2 += std::pow(x[5] - out.x_r(5), 2);
      e_al2 += std::pow(x[7] - out.x_r(7), 2);
      ++n_after;
    }
    const double ew = rigdrive::whirl::whirl_energy_j(c.params, x);
    if (k == std::lround(10.0 / c.dt_s)) ew10 = ew;
    if (t >= c.duration_s - 5.0) {
      ew_last5 += ew;
      ++n_last5;
    }
    if (csv.is_open() && k % 10 == 0) {
      csv << t << ',' << x[0] << ',' << x[2] << ',' << x[5] << ',' << x[7] << ',' << u << ','
          << out.torque_raw_nm << ',' << ew << '\n';
    }
    // Path powers at both ends of the period (trapezoid), torque held.
    const auto p0 = rigdrive::whirl::whirl_powers(c.params, x, u, plant.contact().f_tangential_n);
    // Same period arithmetic as plant::run_offline (rigdrive-sim offline), so runs agree bit for
    // bit: the afhinf laws switch (sgn) and amplify last-bit differences of t.
    auto st = plant.advance(static_cast<double>(k + 1) * c.dt_s - plant.time_s(), u);
    if (!st.ok) {
      ok = false;
      msg = st.message;
      break;
    }
    const auto p1 =
        rigdrive::whirl::whirl_powers(c.params, plant.state(), u, plant.contact().f_tangential_n);
    const double h = 0.5 * c.dt_s;
    unb_bound_j -= h * lim *
                   (std::abs(rigdrive::whirl::torque_power_coeff(c.params, x)) +
                    std::abs(rigdrive::whirl::torque_power_coeff(c.params, plant.state())));
    acc.unbalance_torque_w += h * (p0.unbalance_torque_w + p1.unbalance_torque_w);
    acc.unbalance_rest_w += h * (p0.unbalance_rest_w + p1.unbalance_rest_w);
    acc.bending_w += h * (p0.bending_w + p1.bending_w);
    acc.friction_w += h * (p0.friction_w + p1.friction_w);
    acc.viscous_w += h * (p0.viscous_w + p1.viscous_w);
  }
  const double ew1 = rigdrive::whirl::whirl_energy_j(c.params, plant.state());
  j["ok"] = ok;
  if (!ok) j["error"] = msg;
  j["rms_rho_m"] = std::sqrt(sum_rho2 / static_cast<double>(std::max(1L, n)));
  j["max_rho_m"] = max_rho;
  j["impacts"] = plant.stats().impacts;
  j["contact_time_s"] = plant.stats().contact_time_s;
  j["rms_speed_err_theta"] = std::sqrt(e_th2 / static_cast<double>(std::max(1L, n_after)));
  j["rms_speed_err_alpha"] = std::sqrt(e_al2 / static_cast<double>(std::max(1L, n_after)));
  j["max_abs_u"] = max_u;
  j["share_at_limit"] = static_cast<double>(n_lim) / static_cast<double>(std::max(1L, n));
  j["E_w0_j"] = ew0;
  j["E_w_end_j"] = ew1;
  j["E_w_10s_j"] = ew10;
  j["E_w_mean_last5s_j"] = ew_last5 / static_cast<double>(std::max(1L, n_last5));
  j["W_unbalance_torque_j"] = acc.unbalance_torque_w;
  j["W_unbalance_rest_j"] = acc.unbalance_rest_w;
  j["W_unbalance_torque_bound_j"] = unb_bound_j;
  j["W_bending_j"] = acc.bending_w;
  j["W_friction_j"] = acc.friction_w;
  j["W_viscous_j"] = acc.viscous_w;
  j["bookkeeping_residual_j"] = (ew1 - ew0) - acc.total_w();
  j["theta_f_norm"] = ctl->theta_f_norm();
  j["theta_g_norm"] = ctl->theta_g_norm();
  return j;
}

bool set_plant(Params& p, const std::string& a) {
  if (auto e = rigdrive::plant::set_param_assignment(p, a)) {
    std::cerr << "whirl_study: " << *e << '\n';
    return false;
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  RunConfig c;
  int mc = 0;
  unsigned seed = 1;
  std::string label;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto val = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::cerr << "whirl_study: " << a << " needs a value\n";
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--controller") {
      c.controller = val();
    } else if (a == "--cset") {
      if (auto e = rigdrive::control::apply_setting(c.cs, val())) {
        std::cerr << "whirl_study: " << *e << '\n';
        return 2;
      }
    } else if (a == "--pset") {
      if (!set_plant(c.params, val())) return 2;
    } else if (a == "--duration") {
      c.duration_s = std::stod(val());
    } else if (a == "--csv") {
      c.csv = val();
    } else if (a == "--est-hz") {
      c.est_hz = std::stod(val());
    } else if (a == "--probe-noise-m") {
      c.probe_noise_m = std::stod(val());
    } else if (a == "--delay-periods") {
      c.delay_periods = std::stoi(val());
    } else if (a == "--mc") {
      mc = std::stoi(val());
    } else if (a == "--seed") {
      seed = static_cast<unsigned>(std::stoul(val()));
    } else if (a == "--label") {
      label = val();
    } else {
      std::cerr << "whirl_study: unknown argument '" << a << "'\n";
      return 2;
    }
  }
  if (mc <= 0) {
    auto j = run_one(c);
    if (!label.empty()) j["label"] = label;
    std::cout << j.dump() << std::endl;
    return 0;
  }
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> f(0.8, 1.2);
  const Params nominal = c.params;
  for (int r = 0; r < mc; ++r) {
    RunConfig rc = c;
    rc.csv.clear();
    Params& p = rc.params;
    p.m_kg = nominal.m_kg * f(rng);
    p.m_b_kg = nominal.m_b_kg * f(rng);
    p.I1_kgm2 = nominal.I1_kgm2 * f(rng);
    p.I2_kgm2 = nominal.I2_kgm2 * f(rng);
    p.K_r_n_per_m = nominal.K_r_n_per_m * f(rng);
    p.K_t_n_per_m = nominal.K_t_n_per_m * f(rng);
    p.K_tor_nm_per_rad = nominal.K_tor_nm_per_rad * f(rng);
    p.K_p_n_per_m = nominal.K_p_n_per_m * f(rng);
    p.e_m = nominal.e_m * f(rng);
    p.mu = nominal.mu * f(rng);
    auto j = run_one(rc);
    j["mc_run"] = r;
    if (!label.empty()) j["label"] = label;
    std::cout << j.dump() << std::endl;
  }
  return 0;
}
