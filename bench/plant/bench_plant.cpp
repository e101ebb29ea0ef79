// Speed of the plant model. Claims are medians/ratios from one run (see docs/model.md):
//   bench_plant --benchmark_repetitions=5 --benchmark_report_aggregates_only=true

#include <benchmark/benchmark.h>

#include "rigdrive/plant/plant.hpp"
#include "rigdrive/plant/runner.hpp"

namespace rp = rigdrive::plant;

namespace {

rp::State paper_x0() {
  rp::State x = rp::State::Zero();
  x[rp::kRho] = 0.019;
  return x;
}

// One stage evaluation (the right-hand side, one sin/cos, closed-form M^-1).
void BM_StageTerms(benchmark::State& st) {
  const rp::Params p;
  rp::Vec4 q(0.012, 0.3, 0.1, 2.0);
  const rp::Vec4 qd(0.05, 6.0, 0.5, 7.0);
  const rp::Vec4 d = rp::Vec4::Zero();
  for (auto _ : st) {
    benchmark::DoNotOptimize(q);
    auto t = rp::stage_terms(p, q, qd, 1e-2, d, false);
    benchmark::DoNotOptimize(t);
  }
}
BENCHMARK(BM_StageTerms);

// ns per accepted RK4 sub-step on a smooth free whirl (one sub-step per call).
void BM_Rk4Substep(benchmark::State& st) {
  rp::State x;
  x << 0.010, 0.0, 0.0, 0.0, 0.01, 5.5, 0.3, 6.0;
  rp::Params p;
  rp::Plant plant(p, x);
  long before = plant.stats().substeps;
  for (auto _ : st) {
    auto s = plant.advance(1e-4, 0.0);
    benchmark::DoNotOptimize(s);
  }
  // 1.0 means the reported time per iteration is the time per RK4 sub-step
  st.counters["substeps_per_iter"] = benchmark::Counter(
      static_cast<double>(plant.stats().substeps - before), benchmark::Counter::kAvgIterations);
}
BENCHMARK(BM_Rk4Substep);

// The paper's open-loop scenario: 20 s, constant torque 1.02e-2 N*m, 1 ms control period.
void BM_OpenLoop20s(benchmark::State& st) {
  long substeps = 0;
  double sim_s = 0.0;
  for (auto _ : st) {
    rp::Plant plant(rp::Params{}, paper_x0());
    const auto r = rp::run_offline(plant, rp::RunOptions{}, rp::constant_torque(1.02e-2));
    benchmark::DoNotOptimize(r.metrics.rms_rho_m());
    substeps = plant.stats().substeps;
    sim_s += r.metrics.sim_seconds();
  }
  st.counters["substeps"] = static_cast<double>(substeps);
  // simulated seconds per (CPU) second; compare with real_time in the report for wall
  st.counters["sim_s_per_s"] = benchmark::Counter(sim_s, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_OpenLoop20s)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
