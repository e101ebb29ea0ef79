// ns per controller step (basis + law + adaptation), with the implementation before issue 13
// (kernel=reference), a naive dense-Eigen implementation of the whole law (dense_law.hpp) and
// the same rule base evaluated with Debian's fuzzylite as peers; and the machine's peak
// multiply-add rate (scalar, the build's SSE2, AVX2+FMA) to set them against. Compare medians
// from one run (docs/performance.md):
//   bench_control --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <fl/Headers.h>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "dense_law.hpp"
#include "rigdrive/control/aligned_vector.hpp"
#include "rigdrive/control/controller.hpp"
#include "rigdrive/control/fuzzy.hpp"
#include "rigdrive/control/kernels.hpp"

namespace rc = rigdrive::control;

namespace {

rc::StateVec moving_state(long k) {
  const double t = static_cast<double>(k) * 1e-3;
  rc::StateVec x;
  x << 0.019 + 0.0004 * std::sin(6.0 * t), 0.52 * t, 0.1 * std::sin(2.0 * t), 0.52 * t + 0.01,
      0.002 * std::cos(6.0 * t), 0.52 + 0.05 * std::sin(30.0 * t), 0.2 * std::cos(2.0 * t),
      0.52 + 0.05 * std::cos(30.0 * t);
  return x;
}

void step_controller(benchmark::State& state, const char* name,
                     rc::Kernel kernel = rc::Kernel::fast) {
  rc::ControllerSettings settings;
  settings.kernel = kernel;
  settings.loop_check = false;  // afhinf (paper's Theta_g(0)) fails the loop check; timed anyway
  auto c = rc::make_controller(name, settings);
  long k = 0;
  for (auto _ : state) {
    const auto o = c->step({static_cast<double>(k) * 1e-3, moving_state(k)});
    benchmark::DoNotOptimize(o.torque_nm);
    if (++k == 20000) {  // stay in a realistic 20 s window of states and parameter growth
      k = 0;
      c->reset();
    }
  }
}
void BM_StepAfhinf(benchmark::State& s) {
  step_controller(s, "afhinf");
}
void BM_StepAfhinfNominal(benchmark::State& s) {
  step_controller(s, "afhinf-nominal");
}
void BM_StepPid(benchmark::State& s) {
  step_controller(s, "pid");
}
void BM_StepAfhinfReference(benchmark::State& s) {
  step_controller(s, "afhinf", rc::Kernel::reference);
}
void BM_StepAfhinfNominalReference(benchmark::State& s) {
  step_controller(s, "afhinf-nominal", rc::Kernel::reference);
}
BENCHMARK(BM_StepAfhinf);
BENCHMARK(BM_StepAfhinfReference);
BENCHMARK(BM_StepAfhinfNominal);
BENCHMARK(BM_StepAfhinfNominalReference);
BENCHMARK(BM_StepPid);

// The whole afhinf-nominal step, naive dense Eigen (MatrixXd, no structure). Its torque is
// compared with the library's over the same states (counter max_abs_diff_torque_nm).
void BM_StepAfhinfNominalDenseEigen(benchmark::State& state) {
  rc::ControllerSettings settings;
  auto c = rc::make_controller("afhinf-nominal", settings);
  rigdrive::bench::DenseLaw dense(settings);
  double max_diff = 0.0;
  for (long k = 0; k < 2000; ++k) {
    const double t = static_cast<double>(k) * 1e-3;
    const double u = c->step({t, moving_state(k)}).torque_nm;
    max_diff = std::max(max_diff, std::abs(u - dense.step(t, moving_state(k))));
  }
  rigdrive::bench::DenseLaw timed(settings);
  long k = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(timed.step(static_cast<double>(k) * 1e-3, moving_state(k)));
    if (++k == 20000) {
      k = 0;
      timed = rigdrive::bench::DenseLaw(settings);
    }
  }
  state.counters["max_abs_diff_torque_nm"] = max_diff;
}
BENCHMARK(BM_StepAfhinfNominalDenseEigen);

// Non-periodic ranges for the comparison: fuzzylite has no circular membership distance.
rc::ControllerSettings plain_ranges() {
  rc::ControllerSettings s;
  for (auto& r : s.ranges) r.periodic = false;
  return s;
}

// The rule base only (basis + 8 outputs F^, G^), our implementation.
template <bool kReference>
void rule_base_rigdrive(benchmark::State& state) {
  const auto s = plain_ranges();
  const rc::FuzzyBasis b(s.ranges, s.fuzzy_sets, s.fuzzy_width);
  // On cache lines, as the controller keeps them.
  rc::detail::AlignedDoubles xi(static_cast<std::size_t>(b.size()));
  rc::detail::AlignedDoubles theta(static_cast<std::size_t>(b.size()) * 8);
  for (std::size_t i = 0; i < theta.size(); ++i) theta[i] = 0.01 * static_cast<double>(i % 37);
  long k = 0;
  for (auto _ : state) {
    rc::StateVec x = moving_state(k++ % 20000);
    x(1) = std::fmod(x(1), 6.283185307179586);
    x(3) = std::fmod(x(3), 6.283185307179586);
    std::array<double, 4> f{}, g{};
    if (kReference) {
      b.evaluate_reference(x, xi);
      for (std::size_t j = 0; j < 4; ++j) {
        for (std::size_t r = 0; r < xi.size(); ++r) {
          f[j] += xi[r] * theta[j * xi.size() + r];
          g[j] += xi[r] * theta[(4 + j) * xi.size() + r];
        }
      }
    } else {
      b.evaluate(x, xi);
      rc::dot_columns(xi, theta.data(), theta.data() + 4 * xi.size(), f, g);
    }
    benchmark::DoNotOptimize(f);
    benchmark::DoNotOptimize(g);
  }
}
void BM_RuleBaseRigdrive(benchmark::State& s) {
  rule_base_rigdrive<false>(s);
}
void BM_RuleBaseRigdriveReference(benchmark::State& s) {
  rule_base_rigdrive<true>(s);
}
BENCHMARK(BM_RuleBaseRigdrive);
BENCHMARK(BM_RuleBaseRigdriveReference);

// The same 100 rules, Gaussian memberships, product inference and centre-average
// (Takagi-Sugeno constant consequents, weighted average) for the same 8 outputs, in fuzzylite.
struct FlEngine {
  std::unique_ptr<fl::Engine> engine = std::make_unique<fl::Engine>();
  std::vector<fl::InputVariable*> in;
  std::vector<fl::OutputVariable*> out;
};

FlEngine build_fuzzylite(const rc::FuzzyBasis& b, const std::vector<double>& theta) {
  FlEngine e;
  const auto s = plain_ranges();
  for (int i = 0; i < 8; ++i) {
    auto* v = new fl::InputVariable("x" + std::to_string(i + 1), s.ranges[i].min, s.ranges[i].max);
    v->setLockValueInRange(false);
    for (int a = 0; a < b.sets(); ++a) {
      v->addTerm(new fl::Gaussian("s" + std::to_string(a), b.centre(i, a), b.sigma(i)));
    }
    e.engine->addInputVariable(v);
    e.in.push_back(v);
  }
  const std::size_t nr = static_cast<std::size_t>(b.size());
  for (int j = 0; j < 8; ++j) {
    auto* v = new fl::OutputVariable("y" + std::to_string(j + 1), -1e9, 1e9);
    v->setDefuzzifier(new fl::WeightedAverage("TakagiSugeno"));
    v->setAggregation(fl::null);
    v->setDefaultValue(fl::nan);
    v->setLockValueInRange(false);
    for (std::size_t r = 0; r < nr; ++r) {
      v->addTerm(
          new fl::Constant("c" + std::to_string(r), theta[static_cast<std::size_t>(j) * nr + r]));
    }
    e.engine->addOutputVariable(v);
    e.out.push_back(v);
  }
  auto* rb = new fl::RuleBlock("rules");
  rb->setConjunction(new fl::AlgebraicProduct);
  rb->setImplication(new fl::AlgebraicProduct);
  rb->setActivation(new fl::General);
  int k = 0;
  for (const auto& pr : rc::FuzzyBasis::kPairs) {
    for (int a = 0; a < b.sets(); ++a) {
      for (int c = 0; c < b.sets(); ++c, ++k) {
        std::string r = "if x" + std::to_string(pr[0] + 1) + " is s" + std::to_string(a) +
                        " and x" + std::to_string(pr[1] + 1) + " is s" + std::to_string(c) +
                        " then ";
        for (int j = 0; j < 8; ++j) {
          r += std::string(j ? " and " : "") + "y" + std::to_string(j + 1) + " is c" +
               std::to_string(k);
        }
        rb->addRule(fl::Rule::parse(r, e.engine.get()));
      }
    }
  }
  e.engine->addRuleBlock(rb);
  return e;
}

void BM_RuleBaseFuzzylite(benchmark::State& state) {
  const auto s = plain_ranges();
  const rc::FuzzyBasis b(s.ranges, s.fuzzy_sets, s.fuzzy_width);
  std::vector<double> theta(static_cast<std::size_t>(b.size()) * 8);
  for (std::size_t i = 0; i < theta.size(); ++i) theta[i] = 0.01 * static_cast<double>(i % 37);
  FlEngine e = build_fuzzylite(b, theta);

  // Both implementations must compute the same thing: report the largest difference.
  std::vector<double> xi(static_cast<std::size_t>(b.size()));
  double max_diff = 0.0;
  for (long k = 0; k < 200; k += 7) {
    rc::StateVec x = moving_state(k * 97);
    x(1) = std::fmod(x(1), 6.283185307179586);
    x(3) = std::fmod(x(3), 6.283185307179586);
    for (int i = 0; i < 8; ++i) e.in[static_cast<std::size_t>(i)]->setValue(x(i));
    e.engine->process();
    b.evaluate(x, xi);
    for (std::size_t j = 0; j < 8; ++j) {
      double ours = 0.0;
      for (std::size_t r = 0; r < xi.size(); ++r) ours += xi[r] * theta[j * xi.size() + r];
      max_diff = std::max(max_diff, std::abs(ours - e.out[j]->getValue()));
    }
  }
  long k = 0;
  for (auto _ : state) {
    rc::StateVec x = moving_state(k++ % 20000);
    x(1) = std::fmod(x(1), 6.283185307179586);
    x(3) = std::fmod(x(3), 6.283185307179586);
    for (int i = 0; i < 8; ++i) e.in[static_cast<std::size_t>(i)]->setValue(x(i));
    e.engine->process();
    benchmark::DoNotOptimize(e.out[0]->getValue());
  }
  state.counters["max_abs_diff_vs_rigdrive"] = max_diff;
}
BENCHMARK(BM_RuleBaseFuzzylite);

// Peak multiply-add rate of one core: eight independent chains x = x * b + a (no chain waits
// on another), items = flops. Scalar, two lanes (the build's SSE2 baseline), and four lanes with
// FMA (what this CPU could do with -mavx2 -mfma; the build does not assume it).
using V2d = double __attribute__((vector_size(16)));
template <typename V>
V madd_chains(long n, V a, V b) {
  V x0 = a, x1 = a + b, x2 = a - b, x3 = a * b, x4 = a + a, x5 = b, x6 = b + b, x7 = a * a;
  for (long i = 0; i < n; ++i) {
    x0 = x0 * b + a;
    x1 = x1 * b + a;
    x2 = x2 * b + a;
    x3 = x3 * b + a;
    x4 = x4 * b + a;
    x5 = x5 * b + a;
    x6 = x6 * b + a;
    x7 = x7 * b + a;
  }
  return x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7;
}
constexpr long kPeakIters = 1 << 16;
void BM_PeakScalar(benchmark::State& state) {
  double a = 0.5, b = 0.999999;
  for (auto _ : state) {
    benchmark::DoNotOptimize(a);
    benchmark::DoNotOptimize(b);
    benchmark::DoNotOptimize(madd_chains(kPeakIters, a, b));
  }
  state.SetItemsProcessed(state.iterations() * kPeakIters * 16);
}
void BM_PeakSse2(benchmark::State& state) {
  double a = 0.5, b = 0.999999;
  for (auto _ : state) {
    benchmark::DoNotOptimize(a);
    benchmark::DoNotOptimize(b);
    benchmark::DoNotOptimize(madd_chains(kPeakIters, V2d{a, a}, V2d{b, b})[0]);
  }
  state.SetItemsProcessed(state.iterations() * kPeakIters * 16 * 2);
}
[[gnu::target("avx2,fma")]] double peak_avx2_fma(long n, double sa, double sb) {
  using V4d = double __attribute__((vector_size(32)));
  const V4d a{sa, sa, sa, sa}, b{sb, sb, sb, sb};
  V4d x0 = a, x1 = a + b, x2 = a - b, x3 = a * b, x4 = a + a, x5 = b, x6 = b + b, x7 = a * a;
  for (long i = 0; i < n; ++i) {
    x0 = x0 * b + a;
    x1 = x1 * b + a;
    x2 = x2 * b + a;
    x3 = x3 * b + a;
    x4 = x4 * b + a;
    x5 = x5 * b + a;
    x6 = x6 * b + a;
    x7 = x7 * b + a;
  }
  return (x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7)[0];
}
void BM_PeakAvx2Fma(benchmark::State& state) {
  if (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("fma")) {
    state.SkipWithError("no AVX2+FMA on this CPU");
    return;
  }
  double a = 0.5, b = 0.999999;
  for (auto _ : state) {
    benchmark::DoNotOptimize(a);
    benchmark::DoNotOptimize(b);
    benchmark::DoNotOptimize(peak_avx2_fma(kPeakIters, a, b));
  }
  state.SetItemsProcessed(state.iterations() * kPeakIters * 16 * 4);
}
BENCHMARK(BM_PeakScalar);
BENCHMARK(BM_PeakSse2);
BENCHMARK(BM_PeakAvx2Fma);

}  // namespace

BENCHMARK_MAIN();
