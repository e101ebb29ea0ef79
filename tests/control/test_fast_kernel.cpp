// The fast step (issue 13: vectorised exp, nearest-centre ladder, pair outer products, column
// kernels) against the implementation before it (Kernel::reference, kept for this): the same
// basis, torques and Θ within 1e-12 relative over many random states, for every variant of the
// law. The closed loop on the plant: tests/plant/test_kernel_closed_loop.cpp.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "rigdrive/control/controller.hpp"
#include "rigdrive/control/fuzzy.hpp"
#include "rigdrive/control/kernels.hpp"
#include "rigdrive/control/vexp.hpp"

namespace rc = rigdrive::control;

namespace {

constexpr double kRel = 1e-12;

// A random state: every input from 3 spans below to 3 spans above its range, angles over
// +-100 rad (16 turns), so memberships far out and across the wrap are exercised. (At 1000 rad
// the rounding of the angle itself, an ulp of 1e-13 rad, moves the memberships by ~4e-12 in
// either implementation.)
rc::StateVec random_state(std::mt19937_64& gen, const rc::ControllerSettings& s) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  rc::StateVec x;
  for (int i = 0; i < 8; ++i) {
    const auto& r = s.ranges[static_cast<std::size_t>(i)];
    const double mid = 0.5 * (r.min + r.max), span = r.max - r.min;
    x(i) = r.periodic ? 100.0 * u(gen) : mid + 3.5 * span * u(gen);
  }
  return x;
}

double ulp(double v) {
  return std::nextafter(v, std::numeric_limits<double>::infinity()) - v;
}

}  // namespace

TEST(VectorExp, WithinTwoUlpOfStdExp) {
  std::vector<double> v;
  for (double x = -708.3; x < 709.4; x += 0.0137) v.push_back(x);
  std::vector<double> e = v;
  rc::exp_inplace(e);
  double worst = 0.0;
  for (std::size_t i = 0; i < v.size(); ++i) {
    const double ref = std::exp(v[i]);
    worst = std::max(worst, std::abs(e[i] - ref) / ulp(ref));
  }
  EXPECT_LE(worst, 2.0);
}

TEST(VectorExp, EdgesZeroInfNan) {
  std::vector<double> v{-1e6,
                        -std::numeric_limits<double>::infinity(),
                        1e6,
                        std::numeric_limits<double>::infinity(),
                        std::numeric_limits<double>::quiet_NaN(),
                        0.0,
                        -0.0};
  rc::exp_inplace(v);
  EXPECT_EQ(v[0], 0.0);
  EXPECT_EQ(v[1], 0.0);
  EXPECT_TRUE(std::isinf(v[2]) && v[2] > 0);
  EXPECT_TRUE(std::isinf(v[3]) && v[3] > 0);
  EXPECT_TRUE(std::isnan(v[4]));
  EXPECT_EQ(v[5], 1.0);
  EXPECT_EQ(v[6], 1.0);
}

// exp_inplace_pm (Q and 1/Q of the fuzzy basis from one reduction): bit for bit the values of
// exp_inplace on -v and v, for each version by name, every tail length and every count of
// negated values, over the whole range, its edges (where it takes two reductions) and NaN.
TEST(VectorExp, PairEqualsTwoCallsBitForBit) {
  struct Version {
    const char* name;
    decltype(&rc::isa::exp_inplace_baseline) exp;
    decltype(&rc::isa::exp_inplace_pm_baseline) pm;
  };
  std::vector<Version> versions{
      {"baseline", rc::isa::exp_inplace_baseline, rc::isa::exp_inplace_pm_baseline}};
  if (rc::isa::avx2_fma())
    versions.push_back({"avx2_fma", rc::isa::exp_inplace_avx2, rc::isa::exp_inplace_pm_avx2});
  versions.push_back({"bound", rc::exp_inplace, rc::exp_inplace_pm});
  std::vector<double> v;
  for (double x = -712.0; x < 712.0; x += 0.0137) v.push_back(x);
  // ties of the rounding to a multiple of ln 2, the symmetric bound and beyond, the edges
  for (int k = -1030; k <= 1030; ++k) v.push_back((k + 0.5) * 0.6931471805599453);
  for (double e : {708.3964185322641, 708.39641853226421, 708.3964185322640, 709.43, 709.44, 745.2,
                   1e6, 0.0, -0.0, 1e-300, 2.0, 0.5, std::numeric_limits<double>::infinity(),
                   std::numeric_limits<double>::quiet_NaN()}) {
    v.push_back(e);
    v.push_back(-e);
  }
  std::mt19937_64 gen(11);
  std::shuffle(v.begin(), v.end(), gen);
  const auto same = [](double a, double b) {
    return (std::isnan(a) && std::isnan(b)) || std::memcmp(&a, &b, sizeof a) == 0;
  };
  for (const Version& ver : versions) {
    for (std::size_t len : {std::size_t{1}, std::size_t{2}, std::size_t{3}, std::size_t{5},
                            std::size_t{8}, std::size_t{12}, std::size_t{13}, std::size_t{20}}) {
      for (std::size_t m = 0; m <= len; ++m) {
        int bad = 0;
        for (std::size_t off = 0; off + len <= v.size(); off += len) {
          std::vector<double> a(v.begin() + static_cast<long>(off),
                                v.begin() + static_cast<long>(off + len));
          std::vector<double> pos = a, neg(m), want_pos = a, want_neg(m);
          for (std::size_t i = 0; i < m; ++i) want_neg[i] = -a[i];
          ver.pm(pos, neg);
          ver.exp(want_pos);
          ver.exp(want_neg);
          for (std::size_t i = 0; i < len; ++i) bad += !same(pos[i], want_pos[i]);
          for (std::size_t i = 0; i < m; ++i) bad += !same(neg[i], want_neg[i]);
        }
        EXPECT_EQ(bad, 0) << ver.name << " length " << len << ", " << m << " negated";
      }
    }
  }
}

TEST(Kernels, DotColumnsAndUpdateMatchPlainLoops) {
  std::mt19937_64 gen(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (std::size_t n : {1u, 2u, 7u, 100u, 101u}) {
    std::vector<double> xi(n), tf(4 * n), tg(4 * n);
    for (double& d : xi) d = u(gen);
    for (double& d : tf) d = u(gen);
    for (double& d : tg) d = u(gen);
    std::array<double, 4> f{}, g{};
    rc::dot_columns(xi, tf.data(), tg.data(), f, g);
    for (std::size_t j = 0; j < 4; ++j) {
      double pf = 0.0, pg = 0.0, scale = 0.0;
      for (std::size_t k = 0; k < n; ++k) {
        pf += xi[k] * tf[j * n + k];
        pg += xi[k] * tg[j * n + k];
        scale += std::abs(xi[k] * tf[j * n + k]) + std::abs(xi[k] * tg[j * n + k]);
      }
      EXPECT_NEAR(f[j], pf, 1e-15 * scale) << n;
      EXPECT_NEAR(g[j], pg, 1e-15 * scale) << n;
    }
    for (double keep : {1.0, 0.999}) {
      std::vector<double> col(tf.begin(), tf.begin() + static_cast<long>(n)), plain = col;
      const double sq = rc::update_column(col, xi, keep, 0.3);
      double psq = 0.0;
      for (std::size_t k = 0; k < n; ++k) {
        plain[k] = keep * plain[k] + 0.3 * xi[k];
        psq += plain[k] * plain[k];
        EXPECT_EQ(col[k], plain[k]) << "element-wise update is exact";
      }
      EXPECT_NEAR(sq, psq, 1e-14 * psq);
    }
  }
}

// The public kernels run one version, the one this CPU has (bound once at load, an ifunc); the
// same checks on each version by name: the baseline (the build's SSE2) everywhere, AVX2 + FMA
// where the CPU has them.
TEST(Kernels, EachVersionMatchesPlainLoopsAndStdExp) {
  struct Version {
    const char* name;
    decltype(&rc::isa::dot_columns_baseline) dot;
    decltype(&rc::isa::update_column_baseline) update;
    decltype(&rc::isa::exp_inplace_baseline) exp;
  };
  std::vector<Version> versions{{"baseline", rc::isa::dot_columns_baseline,
                                 rc::isa::update_column_baseline, rc::isa::exp_inplace_baseline}};
  if (rc::isa::avx2_fma())
    versions.push_back({"avx2_fma", rc::isa::dot_columns_avx2, rc::isa::update_column_avx2,
                        rc::isa::exp_inplace_avx2});
  std::printf("kernels bound to the %s versions\n", versions.back().name);
  for (const Version& ver : versions) {
    std::mt19937_64 gen(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (std::size_t n : {1u, 2u, 3u, 5u, 7u, 17u, 100u, 101u, 103u}) {
      std::vector<double> xi(n), tf(4 * n), tg(4 * n);
      for (double& d : xi) d = u(gen);
      for (double& d : tf) d = u(gen);
      for (double& d : tg) d = u(gen);
      std::array<double, 4> f{}, g{};
      ver.dot(xi, tf.data(), tg.data(), f, g);
      for (std::size_t j = 0; j < 4; ++j) {
        double pf = 0.0, pg = 0.0, scale = 0.0;
        for (std::size_t k = 0; k < n; ++k) {
          pf += xi[k] * tf[j * n + k];
          pg += xi[k] * tg[j * n + k];
          scale += std::abs(xi[k] * tf[j * n + k]) + std::abs(xi[k] * tg[j * n + k]);
        }
        EXPECT_NEAR(f[j], pf, 1e-15 * scale) << ver.name << " " << n;
        EXPECT_NEAR(g[j], pg, 1e-15 * scale) << ver.name << " " << n;
      }
      for (double keep : {1.0, 0.999}) {
        std::vector<double> col(tf.begin(), tf.begin() + static_cast<long>(n)), plain = col;
        const double sq = ver.update(col, xi, keep, 0.3);
        double psq = 0.0;
        for (std::size_t k = 0; k < n; ++k) {
          plain[k] = keep * plain[k] + 0.3 * xi[k];
          psq += plain[k] * plain[k];
          EXPECT_EQ(col[k], plain[k]) << ver.name << ": element-wise update is exact";
        }
        EXPECT_NEAR(sq, psq, 1e-14 * psq) << ver.name;
      }
    }
    // exp: every length's tail, the 2-ulp bound and the edges.
    std::vector<double> v;
    for (double x = -708.3; x < 709.4; x += 0.0137) v.push_back(x);
    for (std::size_t len : {v.size(), std::size_t{1}, std::size_t{3}, std::size_t{5},
                            std::size_t{19}, std::size_t{20}, std::size_t{21}}) {
      std::vector<double> e(v.begin(), v.begin() + static_cast<long>(len));
      ver.exp(e);
      double worst = 0.0;
      for (std::size_t i = 0; i < len; ++i) {
        const double ref = std::exp(v[i]);
        worst = std::max(worst, std::abs(e[i] - ref) / ulp(ref));
      }
      EXPECT_LE(worst, 2.0) << ver.name << " " << len;
    }
    std::vector<double> edges{-1e6,
                              -std::numeric_limits<double>::infinity(),
                              1e6,
                              std::numeric_limits<double>::infinity(),
                              std::numeric_limits<double>::quiet_NaN(),
                              0.0,
                              -0.0};
    ver.exp(edges);
    EXPECT_EQ(edges[0], 0.0) << ver.name;
    EXPECT_EQ(edges[1], 0.0) << ver.name;
    EXPECT_TRUE(std::isinf(edges[2]) && edges[2] > 0) << ver.name;
    EXPECT_TRUE(std::isinf(edges[3]) && edges[3] > 0) << ver.name;
    EXPECT_TRUE(std::isnan(edges[4])) << ver.name;
    EXPECT_EQ(edges[5], 1.0) << ver.name;
    EXPECT_EQ(edges[6], 1.0) << ver.name;
  }
}

TEST(FastBasis, EqualsReferenceOverRandomStates) {
  for (int sets : {2, 3, 4, 5, 8}) {
    rc::ControllerSettings s = rc::with_rig_defaults({});
    const rc::FuzzyBasis b(s.ranges, sets, s.fuzzy_width);
    std::vector<double> fast(static_cast<std::size_t>(b.size())), ref(fast.size());
    std::mt19937_64 gen(2026 + sets);
    double worst = 0.0;
    for (int t = 0; t < 20000; ++t) {
      const rc::StateVec x = random_state(gen, s);
      ASSERT_TRUE(b.evaluate(x, fast));
      ASSERT_TRUE(b.evaluate_reference(x, ref));
      double sum = 0.0;
      for (std::size_t k = 0; k < fast.size(); ++k) {
        // relative per rule; an absolute floor far below anything that reaches a torque
        const double err = std::abs(fast[k] - ref[k]) / (std::abs(ref[k]) + 1e-280);
        worst = std::max(worst, err);
        sum += fast[k];
      }
      ASSERT_NEAR(sum, 1.0, 1e-13);
    }
    std::printf("basis %d sets: %.3g\n", sets, worst);
    EXPECT_LE(worst, kRel) << sets << " sets";
  }
}

TEST(FastBasis, NonFiniteGivesUniformLikeReference) {
  rc::ControllerSettings s = rc::with_rig_defaults({});
  const rc::FuzzyBasis b(s.ranges, s.fuzzy_sets, s.fuzzy_width);
  std::vector<double> fast(static_cast<std::size_t>(b.size()));
  rc::StateVec x = rc::StateVec::Zero();
  x(4) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(b.evaluate(x, fast));
  for (double v : fast) EXPECT_EQ(v, 1.0 / b.size());
}

// Each variant of the law stepped with both kernels on the same random sequence of states and
// times: torque, raw torque and both Θ (element by element) agree within 1e-12 relative.
class FastStep : public ::testing::TestWithParam<std::string> {};

TEST_P(FastStep, EqualsReferenceOverRandomStates) {
  const std::string variant = GetParam();
  rc::ControllerSettings s = rc::with_rig_defaults({});
  s.loop_check = false;
  std::string name = "afhinf-nominal";
  if (variant == "paper") s.design = rc::Design::paper;
  if (variant == "sigma") s.theta_bound = rc::ThetaBound::sigma;
  if (variant == "afhinf" || variant == "afhinf-literal") name = variant;
  if (variant == "projection-active") {  // a small ball, so that the projection acts
    s.design = rc::Design::paper;
    s.theta_f_max = 0.31;
    s.theta_g_max = 5.0;
  }
  rc::ControllerSettings sr = s;
  sr.kernel = rc::Kernel::reference;
  auto fast = rc::make_controller(name, s);
  auto ref = rc::make_controller(name, sr);
  auto nudged = rc::make_controller(name, sr);  // the reference with every input one ulp up
  ASSERT_TRUE(fast && ref && nudged);
  std::mt19937_64 gen(99);
  std::uniform_real_distribution<double> near(-1.0, 1.0);
  double worst_u = 0.0, worst_theta = 0.0, max_u = 0.0, sensitivity = 0.0;
  for (int k = 0; k < 20000; ++k) {
    const double t = 1e-3 * k;
    // mostly near the reference (where the law adapts), one in eight anywhere
    rc::StateVec x = random_state(gen, s);
    if (k % 8 != 0) {
      x << 0.019 + 0.0005 * near(gen), 0.52 * t + 0.01 * near(gen), 0.1 * near(gen),
          0.52 * t + 0.01 * near(gen), 0.002 * near(gen), 0.52 + 0.05 * near(gen), 0.2 * near(gen),
          0.52 + 0.05 * near(gen);
    }
    const rc::ControlOutput a = fast->step({t, x});
    const rc::ControlOutput b = ref->step({t, x});
    rc::StateVec xn = x;
    for (int i = 0; i < 8; ++i) xn(i) = std::nextafter(x(i), 1e300);
    const rc::ControlOutput c = nudged->step({t, xn});
    if (c.fault == b.fault)
      sensitivity = std::max(sensitivity, std::abs(c.torque_raw_nm - b.torque_raw_nm));
    ASSERT_EQ(a.fault, b.fault) << k;
    ASSERT_EQ(a.saturated, b.saturated) << k;
    max_u = std::max({max_u, std::abs(b.torque_raw_nm), std::abs(b.torque_nm)});
    worst_u = std::max({worst_u, std::abs(a.torque_raw_nm - b.torque_raw_nm),
                        std::abs(a.torque_nm - b.torque_nm)});
  }
  worst_u /= max_u;
  sensitivity /= max_u;
  const auto tf = fast->theta_f(), rf = ref->theta_f(), tg = fast->theta_g(), rg = ref->theta_g();
  ASSERT_EQ(tf.size(), rf.size());
  // Θ relative to its own scale (an element that cancelled to near 0 has no relative accuracy).
  double theta_scale = 0.0;
  for (std::size_t i = 0; i < tf.size(); ++i) {
    theta_scale = std::max({theta_scale, std::abs(rf[i]), std::abs(rg[i])});
    worst_theta = std::max({worst_theta, std::abs(tf[i] - rf[i]), std::abs(tg[i] - rg[i])});
  }
  worst_theta /= theta_scale;
  std::printf("%s: torque %.3g (reference, inputs one ulp up: %.3g), theta %.3g\n", variant.c_str(),
              worst_u, sensitivity, worst_theta);
  // afhinf (the paper's Θ_g(0) = 0.01, refused by the loop check) divides by a tiny Ĝ: its
  // pseudo-inverse puts ~1.3e4 times the designed gain on the torque, and the reference itself
  // moves by more than 1e-12 of the torque when its inputs move by one ulp. There the bound is
  // that sensitivity of the reference (the fast path may not be worse than a one-ulp input).
  const double u_bound = variant == "afhinf" ? std::max(kRel, sensitivity) : kRel;
  EXPECT_LE(worst_u, u_bound) << variant;
  EXPECT_LE(worst_theta, kRel) << variant;
  // The norms follow from the elements: | ||a|| - ||b|| | <= ||a - b|| <= sqrt(n) max |a - b|.
  const double norm_bound = std::sqrt(static_cast<double>(tf.size())) * worst_theta * theta_scale;
  EXPECT_LE(std::abs(fast->theta_f_norm() - ref->theta_f_norm()),
            norm_bound + 1e-15 * ref->theta_f_norm());
  EXPECT_LE(std::abs(fast->theta_g_norm() - ref->theta_g_norm()),
            norm_bound + 1e-15 * ref->theta_g_norm());
}

INSTANTIATE_TEST_SUITE_P(Variants, FastStep,
                         ::testing::Values("sampled", "paper", "sigma", "afhinf", "afhinf-literal",
                                           "projection-active"));

TEST(FastStep, KernelSettingParsesAndNamesBadValues) {
  rc::ControllerSettings s = rc::with_rig_defaults({});
  EXPECT_FALSE(rc::apply_setting(s, "kernel", "reference"));
  EXPECT_EQ(s.kernel, rc::Kernel::reference);
  EXPECT_FALSE(rc::apply_setting(s, "kernel", "fast"));
  EXPECT_EQ(s.kernel, rc::Kernel::fast);
  const auto err = rc::apply_setting(s, "kernel", "turbo");
  ASSERT_TRUE(err);
  EXPECT_NE(err->find("turbo"), std::string::npos);
}
