// Simulator speed: seconds of rig time per CPU second (counter rig_s_per_cpu_s) over 2 s of the
// paper scenario at a 1 ms control period, open loop and closed around each controller, at the
// default RK4 step bounds and with them halved and quartered (accuracy setting: max_substep_s,
// max_angle_rad, max_rho_fraction divided by the second argument). docs/performance.md:
//   bench_sim_speed --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <string>
#include <utility>

#include "rigdrive/closed_loop/closed_loop.hpp"
#include "rigdrive/control/controller.hpp"
#include "rigdrive/plant/plant.hpp"
#include "rigdrive/plant/runner.hpp"

namespace rc = rigdrive::control;
namespace rp = rigdrive::plant;

namespace {

constexpr double kRigSeconds = 2.0;
const char* const kControllers[] = {"none", "pid", "afhinf-nominal", "afhinf-nominal-whirl"};

void BM_SimSpeed(benchmark::State& state) {
  const std::string name = kControllers[state.range(0)];
  const double div = static_cast<double>(state.range(1));
  rp::IntegratorOptions io;
  io.max_substep_s /= div;
  io.max_angle_rad /= div;
  io.max_rho_fraction /= div;
  long substeps = 0;
  for (auto _ : state) {
    state.PauseTiming();  // the controller's design (Riccati, loop check) is not simulation
    rc::ControllerSettings cs;
    cs.period_s = 1e-3;
    auto ctl = rc::make_controller(name, cs);
    if (!ctl) {
      state.ResumeTiming();
      state.SkipWithError("controller refused");
      return;
    }
    rigdrive::closed_loop::ClosedLoop loop(std::move(ctl), cs.rig.torque_limit_nm, cs.period_s);
    rp::Plant plant(rp::Params{}, (rp::State() << 0.019, 0, 0, 0, 0, 0, 0, 0).finished(), io);
    state.ResumeTiming();
    const rp::RunResult r = rp::run_offline(plant, {kRigSeconds, 1e-3}, loop.torque_source());
    if (!r.status.ok) {
      state.SkipWithError("plant error");
      return;
    }
    substeps += plant.stats().substeps;
  }
  state.SetLabel(name + " step/" + std::to_string(state.range(1)));
  state.counters["rig_s_per_cpu_s"] = benchmark::Counter(
      kRigSeconds * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["substeps_per_rig_s"] =
      static_cast<double>(substeps) / (kRigSeconds * static_cast<double>(state.iterations()));
}
BENCHMARK(BM_SimSpeed)->ArgsProduct({{0, 1, 2, 3}, {1, 2, 4}})->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
