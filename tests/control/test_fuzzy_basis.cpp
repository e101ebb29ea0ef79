// The fuzzy basis (23)-(25): a partition of unity everywhere, smooth, continuous across 2*pi.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "rigdrive/control/fuzzy.hpp"

namespace rc = rigdrive::control;

namespace {
rc::FuzzyBasis paper_basis() {
  const rc::ControllerSettings s = rc::with_rig_defaults({});
  return rc::FuzzyBasis(s.ranges, s.fuzzy_sets, s.fuzzy_width);
}

rc::StateVec random_state(std::mt19937& gen, double spread) {
  const rc::ControllerSettings s = rc::with_rig_defaults({});
  rc::StateVec x;
  for (int i = 0; i < 8; ++i) {
    const auto& r = s.ranges[static_cast<std::size_t>(i)];
    const double mid = 0.5 * (r.min + r.max);
    const double half = 0.5 * (r.max - r.min);
    std::uniform_real_distribution<double> d(mid - spread * half, mid + spread * half);
    x(i) = d(gen);
  }
  return x;
}

double sum(const std::vector<double>& v) {
  double s = 0.0;
  for (double d : v) s += d;
  return s;
}
}  // namespace

TEST(FuzzyBasis, PaperRuleBaseHas100Rules) {
  const auto b = paper_basis();
  EXPECT_EQ(b.size(), 100);
  EXPECT_EQ(b.sets(), 5);
}

TEST(FuzzyBasis, PartitionOfUnityInsideAndFarBeyondTheRanges) {
  const auto b = paper_basis();
  std::vector<double> xi(static_cast<std::size_t>(b.size()));
  std::mt19937 gen(42);
  // spread 1 = on the ranges; 10 and 1e6 = far outside, where plain Gaussians underflow to 0/0.
  for (double spread : {1.0, 3.0, 10.0, 1e6}) {
    for (int n = 0; n < 2000; ++n) {
      const rc::StateVec x = random_state(gen, spread);
      ASSERT_TRUE(b.evaluate(x, xi));
      for (double v : xi) {
        ASSERT_TRUE(std::isfinite(v));
        ASSERT_GE(v, 0.0);
        ASSERT_LE(v, 1.0);
      }
      ASSERT_NEAR(sum(xi), 1.0, 1e-12) << "spread " << spread;
    }
  }
}

TEST(FuzzyBasis, NonFiniteStateIsReportedAndOutputStaysAPartition) {
  const auto b = paper_basis();
  std::vector<double> xi(static_cast<std::size_t>(b.size()));
  rc::StateVec x = rc::StateVec::Zero();
  x(5) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(b.evaluate(x, xi));
  EXPECT_NEAR(sum(xi), 1.0, 1e-12);
}

TEST(FuzzyBasis, GradientsAreFiniteAndBounded) {
  // Central differences of every basis function w.r.t. every input, in units of the input's
  // Gaussian width: a smooth Gaussian partition cannot change by more than O(1) per sigma.
  const auto b = paper_basis();
  const auto n = static_cast<std::size_t>(b.size());
  std::vector<double> lo(n), hi(n);
  std::mt19937 gen(7);
  for (int trial = 0; trial < 300; ++trial) {
    const rc::StateVec x = random_state(gen, 2.0);
    for (int i = 0; i < 8; ++i) {
      const double h = 1e-4 * b.sigma(i);
      rc::StateVec xl = x, xh = x;
      xl(i) -= h;
      xh(i) += h;
      b.evaluate(xl, lo);
      b.evaluate(xh, hi);
      for (std::size_t k = 0; k < n; ++k) {
        const double g = (hi[k] - lo[k]) / (2 * h) * b.sigma(i);  // d xi / d(x/sigma)
        ASSERT_TRUE(std::isfinite(g));
        ASSERT_LT(std::abs(g), 10.0) << "input " << i << " rule " << k;
      }
    }
  }
}

TEST(FuzzyBasis, AnglesAreWrappedContinuously) {
  const auto b = paper_basis();
  const auto n = static_cast<std::size_t>(b.size());
  std::vector<double> a(n), c(n), d(n);
  rc::StateVec x = rc::StateVec::Zero();
  x(0) = 0.019;
  x(1) = 1.0;
  x(3) = 2.0 * std::numbers::pi - 1e-9;  // just below 2 pi
  b.evaluate(x, a);
  x(3) = 1e-9;  // just above 0: the same physical angle
  b.evaluate(x, c);
  x(3) = 1e-9 + 14.0 * std::numbers::pi;  // seven turns later
  b.evaluate(x, d);
  for (std::size_t k = 0; k < n; ++k) {
    EXPECT_NEAR(a[k], c[k], 1e-6);
    EXPECT_NEAR(c[k], d[k], 1e-9);
  }
}

TEST(FuzzyBasis, CentresAreEvenlySpreadOverTheRanges) {
  const auto b = paper_basis();
  const rc::ControllerSettings s = rc::with_rig_defaults({});
  EXPECT_DOUBLE_EQ(b.centre(0, 0), s.ranges[0].min);
  EXPECT_NEAR(b.centre(0, 4), s.ranges[0].max, 1e-15);
  // periodic: spacing 2 pi / 5, the last centre below 2 pi
  EXPECT_NEAR(b.centre(1, 1) - b.centre(1, 0), 2.0 * std::numbers::pi / 5.0, 1e-12);
  EXPECT_LT(b.centre(1, 4), 2.0 * std::numbers::pi);
}
