// Riccati design: a known CARE solution, the paper's P against (38), rejected designs.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <numbers>

#include "rigdrive/control/design.hpp"

namespace rc = rigdrive::control;

TEST(Riccati, DoubleIntegratorKnownSolution) {
  // x'' = u, Q = I, R = 1: the stabilising CARE solution is [[sqrt3, 1], [1, sqrt3]].
  // A is not Hurwitz, so Newton-Kleinman starts from the stabilising gain K0 = [1 1].
  Eigen::MatrixXd a(2, 2), b(2, 1), q = Eigen::MatrixXd::Identity(2, 2), w(1, 1), k0(1, 2);
  a << 0, 1, 0, 0;
  b << 0, 1;
  w << 1.0;
  k0 << 1, 1;
  auto x = rc::solve_care(a, b, q, w, k0);
  ASSERT_TRUE(x.has_value());
  const double s3 = std::sqrt(3.0);
  EXPECT_NEAR((*x)(0, 0), s3, 1e-9);
  EXPECT_NEAR((*x)(0, 1), 1.0, 1e-9);
  EXPECT_NEAR((*x)(1, 0), 1.0, 1e-9);
  EXPECT_NEAR((*x)(1, 1), s3, 1e-9);
}

TEST(Riccati, ScalarKnownSolution) {
  // a x + x a + q - x^2 w = 0 with a = -1, q = 3, w = 1: x^2 + 2x - 3 = 0, x = 1 (stabilising).
  Eigen::MatrixXd a(1, 1), b(1, 1), q(1, 1), w(1, 1);
  a << -1;
  b << 1;
  q << 3;
  w << 1;
  auto x = rc::solve_care(a, b, q, w);
  ASSERT_TRUE(x.has_value());
  EXPECT_NEAR((*x)(0, 0), 1.0, 1e-10);
}

TEST(Riccati, LyapunovSolutionSatisfiesItsEquation) {
  Eigen::MatrixXd a(3, 3);
  a << -1, 2, 0, 0, -3, 1, 1, 0, -2;
  const Eigen::MatrixXd q = Eigen::MatrixXd::Identity(3, 3);
  auto x = rc::solve_lyapunov(a, q);
  ASSERT_TRUE(x.has_value());
  EXPECT_LT((a.transpose() * *x + *x * a + q).norm(), 1e-10);
}

TEST(Design, PaperGainsGiveHurwitzA) {
  const rc::ControllerSettings s = rc::with_rig_defaults({});
  EXPECT_TRUE(rc::is_hurwitz(rc::closed_loop_a(s)));
}

TEST(Design, PaperPSatisfiesRiccatiInequalityStrictly) {
  const rc::ControllerSettings s = rc::with_rig_defaults({});
  const rc::Mat8 p = rc::paper_p(s);
  Eigen::SelfAdjointEigenSolver<rc::Mat8> es(p);
  EXPECT_GT(es.eigenvalues().minCoeff(), 0.0) << "P must be positive definite";
  EXPECT_LT(rc::riccati_margin(p, rc::closed_loop_a(s), s), 0.0);
  EXPECT_FALSE(rc::validate(s).has_value());
}

TEST(Design, TooSmallPFailsRiccatiInequality) {
  // P -> 0 leaves PA + A^T P + ... ~ Q > 0: (38) must fail, and validate() must say so.
  rc::ControllerSettings s = rc::with_rig_defaults({});
  for (auto* arr : {&s.p1, &s.p2, &s.p4}) {
    for (double& v : *arr) v *= 1e-3;
  }
  EXPECT_GT(rc::riccati_margin(rc::paper_p(s), rc::closed_loop_a(s), s), 0.0);
  const auto err = rc::validate(s);
  ASSERT_TRUE(err.has_value());
  EXPECT_NE(err->find("(38)"), std::string::npos) << *err;
}

TEST(Design, PerturbedPaperPFails) {
  // Flip the sign of the cross blocks p2 = p3: P stays positive definite (|p2| < sqrt(p1 p4))
  // but P A + A^T P is no longer negative: (38) fails.
  rc::ControllerSettings s = rc::with_rig_defaults({});
  for (double& v : s.p2) v = -v;
  const rc::Mat8 p = rc::paper_p(s);
  Eigen::SelfAdjointEigenSolver<rc::Mat8> es(p);
  ASSERT_GT(es.eigenvalues().minCoeff(), 0.0);
  EXPECT_GT(rc::riccati_margin(p, rc::closed_loop_a(s), s), 0.0);
  EXPECT_TRUE(rc::validate(s).has_value());
}

TEST(Design, SolvedPSatisfiesRiccatiEquationAndInequality) {
  rc::ControllerSettings s = rc::with_rig_defaults({});
  s.solve_p = true;
  const rc::PResult r = rc::design_p(s);
  ASSERT_FALSE(r.error.has_value()) << *r.error;
  EXPECT_LT(rc::riccati_lhs(r.p, rc::closed_loop_a(s), s).norm(), 1e-9);
  Eigen::SelfAdjointEigenSolver<rc::Mat8> es(r.p);
  EXPECT_GT(es.eigenvalues().minCoeff(), 0.0);
}

TEST(Design, NonHurwitzGainIsRejectedByName) {
  rc::ControllerSettings s = rc::with_rig_defaults({});
  s.k2[2] = -1.0;
  EXPECT_FALSE(rc::is_hurwitz(rc::closed_loop_a(s)));
  const auto err = rc::validate(s);
  ASSERT_TRUE(err.has_value());
  EXPECT_NE(err->find("Hurwitz"), std::string::npos) << *err;
}

TEST(Reference, PaperReferenceIsFiveRpmFromZero) {
  const rc::ControllerSettings s = rc::with_rig_defaults({});
  const rc::ReferenceGenerator g(s);
  const auto r = g.at(3.0);
  EXPECT_DOUBLE_EQ(r.x_r(0), 0.019);
  EXPECT_NEAR(r.x_r(1), std::numbers::pi / 6.0 * 3.0, 1e-12);
  EXPECT_NEAR(r.x_r(3), std::numbers::pi / 6.0 * 3.0, 1e-12);
  EXPECT_NEAR(r.x_r(5), 2.0 * std::numbers::pi * 5.0 / 60.0, 1e-12);
  EXPECT_EQ(r.x_r(2), 0.0);
  EXPECT_EQ(r.x_r(6), 0.0);
}

TEST(Reference, RampedProfileIsConsistentAngleSpeedAcceleration) {
  // The angle must be the integral of the speed and the speed the integral of the acceleration
  // (checked by finite differences), and the speed never jumps.
  rc::ControllerSettings s = rc::with_rig_defaults({});
  s.ref_accel_rad_s2 = 0.2;
  s.setpoints = {{4.0, 1.5}, {6.0, 0.3}, {9.0, -0.5}};
  const rc::ReferenceGenerator g(s);
  const double h = 1e-5;
  double prev_w = g.at(0.0).x_r(5);
  for (double t = 0.001; t < 20.0; t += 0.0137) {
    const auto r = g.at(t), rl = g.at(t - h), rh = g.at(t + h);
    EXPECT_NEAR((rh.x_r(1) - rl.x_r(1)) / (2 * h), r.x_r(5), 1e-6) << t;
    if (std::abs(rh.xdd_r(1) - rl.xdd_r(1)) < 1e-12) {  // not at a ramp corner
      EXPECT_NEAR((rh.x_r(5) - rl.x_r(5)) / (2 * h), r.xdd_r(1), 1e-6) << t;
    }
    EXPECT_LE(std::abs(r.x_r(5) - prev_w), 0.2 * 0.0137 + 1e-12) << t;
    EXPECT_LE(std::abs(r.xdd_r(1)), 0.2 + 1e-12);
    prev_w = r.x_r(5);
  }
  EXPECT_NEAR(g.at(19.0).x_r(7), -0.5, 1e-12);  // reached the last set-point
}
