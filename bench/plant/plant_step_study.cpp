// Convergence study behind the default sub-step bounds (docs/model.md): error vs step against
// a much finer reference, for each bound in the regime where it is the active one.
//   plant_step_study            prints the tables (takes ~1 min on one core)

#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>

#include "rigdrive/plant/plant.hpp"
#include "rigdrive/plant/runner.hpp"

namespace rp = rigdrive::plant;

namespace {

struct Outcome {
  rp::State x;
  double energy_err_rel;  // max |E - E0 - W| / max E over the run
  long substeps;
  double wall_s;
  bool ok;
};

Outcome simulate(const rp::Params& p, const rp::State& x0, const rp::IntegratorOptions& o,
                 double t_end, double u) {
  rp::Plant plant(p, x0, o);
  rp::RunOptions ro;
  ro.duration_s = t_end;
  const auto r = rp::run_offline(plant, ro, rp::constant_torque(u));
  return {plant.state(), r.metrics.energy_balance_rel(), plant.stats().substeps,
          r.metrics.wall_seconds(), r.status.ok};
}

// Position error in metres-equivalent: rho error and angles times the clearance scale.
double state_err(const rp::State& a, const rp::State& b) {
  double e = std::abs(a[0] - b[0]);
  for (int i = 1; i < 4; ++i) e = std::max(e, 0.0195 * std::abs(a[i] - b[i]));
  return e;
}

rp::IntegratorOptions fine() {
  rp::IntegratorOptions o;  // the defaults, 64 times finer
  o.max_substep_s /= 64;
  o.max_angle_rad /= 64;
  o.max_rho_fraction /= 64;
  o.contact_steps_per_rad *= 64;
  return o;
}

void table(const char* title, const rp::Params& p, const rp::State& x0, double t_end, double u,
           const std::function<void(rp::IntegratorOptions&, double)>& set,
           std::initializer_list<double> values) {
  std::printf("\n## %s (t_end=%.2f s)\n", title, t_end);
  const Outcome ref = simulate(p, x0, fine(), t_end, u);
  std::printf("reference: substeps=%ld energy_err=%.2e ok=%d\n", ref.substeps, ref.energy_err_rel,
              ref.ok);
  std::printf("%12s %12s %12s %10s %10s\n", "value", "state_err_m", "energy_err", "substeps",
              "wall_ms");
  for (double v : values) {
    rp::IntegratorOptions o;
    set(o, v);
    const Outcome r = simulate(p, x0, o, t_end, u);
    std::printf("%12.4g %12.3e %12.3e %10ld %10.2f%s\n", v, state_err(r.x, ref.x), r.energy_err_rel,
                r.substeps, 1e3 * r.wall_s, r.ok ? "" : "  (failed)");
  }
}

}  // namespace

int main() {
  const rp::Params paper;
  rp::State x_paper = rp::State::Zero();
  x_paper[0] = 0.019;
  const double u = 1.02e-2;
  rp::Params elastic = paper;
  elastic.mu = 0.0;
  rp::State x_whirl;
  x_whirl << 0.010, 0.0, 0.0, 0.0, 0.01, 5.5, 0.3, 6.0;
  rp::State x_impact;
  x_impact << 0.015, 0.0, 0.0, 0.0, 0.25, 2.0, 0.0, 3.0;

  const auto big = [](rp::IntegratorOptions& o) {
    o.max_angle_rad = 1e9;
    o.max_rho_fraction = 1e9;
  };
  table("smooth whirl, no contact: max_substep_s only", elastic, x_whirl, 2.0, 0.0,
        [&](rp::IntegratorOptions& o, double v) {
          big(o);
          o.max_substep_s = v;
        },
        {4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4});
  table("paper scenario, first axis pass: max_angle_rad", paper, x_paper, 0.6, u,
        [](rp::IntegratorOptions& o, double v) {
          o.max_angle_rad = v;
          o.max_rho_fraction = 1e9;  // (fine radial bound off: isolates the angle bound)
        },
        {0.12, 0.06, 0.03, 0.015, 0.0075});
  table("paper scenario, first axis pass: max_rho_fraction", paper, x_paper, 0.6, u,
        [](rp::IntegratorOptions& o, double v) {
          o.max_angle_rad = 1e9;
          o.max_rho_fraction = v;
        },
        {0.12, 0.06, 0.03, 0.015, 0.0075});
  table("elastic impacts (mu=0): contact_steps_per_rad", elastic, x_impact, 1.0, 0.0,
        [](rp::IntegratorOptions& o, double v) { o.contact_steps_per_rad = v; },
        {2.5, 5, 10, 20, 40});
  table("elastic impacts (mu=0): contact switch NOT located", elastic, x_impact, 1.0, 0.0,
        [](rp::IntegratorOptions& o, double v) {
          o.contact_steps_per_rad = v;
          o.locate_contact = false;
        },
        {5, 10, 20, 40});
  table("stress: impacts + long orbit near the axis (mu=0, 3 s): angle and radial bounds together",
        elastic, x_impact, 3.0, 0.0,
        [](rp::IntegratorOptions& o, double v) {
          o.max_angle_rad = v;
          o.max_rho_fraction = v;
        },
        {0.06, 0.03, 0.02, 0.015, 0.01, 0.0075});
  table("paper scenario with friction: all defaults scaled (value = step scale)", paper, x_paper,
        2.0, u,
        [](rp::IntegratorOptions& o, double v) {
          o.max_substep_s *= v;
          o.max_angle_rad *= v;
          o.max_rho_fraction *= v;
          o.contact_steps_per_rad /= v;
        },
        {4, 2, 1, 0.5, 0.25});
  // Whole 20 s run: the trajectory is sensitive (impacts, axis passes), so compare metrics.
  std::printf("\n## paper scenario 20 s: metrics vs step scale\n");
  std::printf("%8s %12s %12s %10s %8s %12s %10s %9s\n", "scale", "rms_rho_m", "max_rho_m",
              "contact_fr", "impacts", "energy_err", "substeps", "wall_ms");
  for (double s : {2.0, 1.0, 0.5, 0.25}) {
    rp::IntegratorOptions o;
    o.max_substep_s *= s;
    o.max_angle_rad *= s;
    o.max_rho_fraction *= s;
    o.contact_steps_per_rad /= s;
    rp::Plant plant(paper, x_paper, o);
    rp::RunOptions ro;
    const auto r = rp::run_offline(plant, ro, rp::constant_torque(u));
    std::printf("%8.3g %12.5e %12.5e %10.4f %8ld %12.3e %10ld %9.1f%s\n", s, r.metrics.rms_rho_m(),
                r.metrics.max_rho_m(), r.metrics.contact_fraction(), r.metrics.impacts(),
                r.metrics.energy_balance_rel(), plant.stats().substeps,
                1e3 * r.metrics.wall_seconds(), r.status.ok ? "" : " (failed)");
  }
  return 0;
}
