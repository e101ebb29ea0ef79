// Estimator: geometry (ρ, φ from the probes and θ), multi-turn angles, the derivative filter
// converging to the true rate, and missing samples held and counted.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "rigdrive/estimator/estimator.hpp"

namespace rd = rigdrive::estimator;
constexpr double kPi = std::numbers::pi;

TEST(Estimator, WrapPi) {
  EXPECT_NEAR(rd::wrap_pi(0.0), 0.0, 1e-15);
  EXPECT_NEAR(rd::wrap_pi(3 * kPi), kPi, 1e-12);
  EXPECT_NEAR(rd::wrap_pi(-kPi / 2 + 4 * kPi), -kPi / 2, 1e-12);
  EXPECT_GT(rd::wrap_pi(-kPi), 0.0);  // (−π, π]
}

TEST(Estimator, GeometryFromProbesAndEncoder) {
  rd::Estimator e(30.0);
  const double rho = 0.019, theta = 0.3, phi = -0.2;
  rd::SensorSample s;
  s.encoder_pos_vel = {{theta, 0.5}};
  s.drive_pos_vel = {{theta + 0.01, 0.52}};
  s.displacement_xy_m = {{rho * std::cos(theta + phi), rho * std::sin(theta + phi)}};
  const auto x = e.update(s, 0);
  EXPECT_TRUE(e.valid());
  EXPECT_NEAR(x[0], rho, 1e-15);
  EXPECT_NEAR(x[1], theta, 1e-15);
  EXPECT_NEAR(x[2], phi, 1e-12);
  EXPECT_NEAR(x[3], theta + 0.01, 1e-15);
  EXPECT_EQ(x[5], 0.5);
  EXPECT_EQ(x[7], 0.52);
}

TEST(Estimator, AnglesAreContinuousAcrossEncoderWrap) {
  rd::Estimator e(30.0);
  rd::SensorSample s;
  double truth = 0.0;
  for (int k = 0; k < 2000; ++k) {
    truth += 0.01;  // 20 rad: more than three turns
    s.encoder_pos_vel = {{std::fmod(truth, 2 * kPi), 10.0}};
    s.drive_pos_vel = {{rd::wrap_pi(truth), 10.0}};
    e.update(s, int64_t{k} * 1'000'000);
  }
  EXPECT_NEAR(e.state()[1], truth, 1e-9);
  EXPECT_NEAR(e.state()[3], truth, 1e-9);
}

TEST(Estimator, FilteredDerivativeConvergesToTheTrueRates) {
  rd::Estimator e(30.0);
  const double rho_dot = 1e-3, phi_dot = 0.2;  // m/s, rad/s
  rd::SensorSample s;
  const int64_t dt = 1'000'000;
  for (int k = 0; k < 500; ++k) {
    const double t = static_cast<double>(k) * 1e-3;
    const double rho = 0.018 + rho_dot * t, phi = phi_dot * t, theta = 0.5 * t;
    s.encoder_pos_vel = {{theta, 0.5}};
    s.drive_pos_vel = {{theta, 0.5}};
    // Drop every 7th displacement sample: the filter must use the real elapsed time.
    if (k % 7 == 3) {
      s.displacement_xy_m.reset();
    } else {
      s.displacement_xy_m = {{rho * std::cos(theta + phi), rho * std::sin(theta + phi)}};
    }
    e.update(s, k * dt);
  }
  EXPECT_NEAR(e.state()[4], rho_dot, 1e-3 * rho_dot);
  EXPECT_NEAR(e.state()[6], phi_dot, 1e-3 * phi_dot);
  EXPECT_EQ(e.counters().displacement_missing, 71u);
}

TEST(Estimator, MissingSamplesArePredictedFromTheLastOneAndCounted) {
  rd::Estimator e(30.0);
  rd::SensorSample s;
  s.encoder_pos_vel = {{1.0, 2.0}};
  s.drive_pos_vel = {{1.5, 2.5}};
  s.displacement_xy_m = {{0.019, 0.0}};
  e.update(s, 0);
  rd::SensorSample none;
  // 1 ms without any PDO: the angles move on at their last rates (2.0 and 2.5 rad/s), the rates
  // and (derivative method) the displacement keep their values.
  const auto x = e.update(none, 1'000'000);
  EXPECT_DOUBLE_EQ(x[1], 1.0 + 2.0e-3);
  EXPECT_DOUBLE_EQ(x[3], 1.5 + 2.5e-3);
  EXPECT_EQ(x[5], 2.0);
  EXPECT_EQ(x[7], 2.5);
  EXPECT_EQ(x[0], 0.019);
  EXPECT_EQ(e.counters().encoder_missing, 1u);
  EXPECT_EQ(e.counters().drive_missing, 1u);
  EXPECT_EQ(e.counters().displacement_missing, 1u);
  EXPECT_EQ(e.displacement_age(), 1);
  // 2 ms: still from the last fresh sample, not compounded.
  const auto x2 = e.update(none, 2'000'000);
  EXPECT_DOUBLE_EQ(x2[1], 1.0 + 4.0e-3);
  // The next fresh sample replaces the prediction with the measured continuous angle.
  rd::SensorSample back;
  back.encoder_pos_vel = {{1.0035, 1.8}};
  back.drive_pos_vel = {{1.504, 2.0}};
  const auto x3 = e.update(back, 3'000'000);
  EXPECT_DOUBLE_EQ(x3[1], 1.0035);
  EXPECT_DOUBLE_EQ(x3[3], 1.504);
  EXPECT_EQ(x3[5], 1.8);
}

TEST(Estimator, NotValidUntilEverySourceWasSeen) {
  rd::Estimator e(30.0);
  rd::SensorSample s;
  s.encoder_pos_vel = {{1.0, 2.0}};
  e.update(s, 0);
  EXPECT_FALSE(e.valid());
}

// A rig without lateral motion (EstimatorSettings::lateral = false) has no probes: the estimate is
// valid from the encoder and the drive alone, rho, phi and their rates stay 0, and the missing
// displacement is not counted as missing.
TEST(Estimator, WithoutLateralMotionNoProbesAreNeeded) {
  for (const bool lateral : {true, false}) {
    SCOPED_TRACE(lateral ? "lateral" : "torsion only");
    rigdrive::estimator::EstimatorSettings s;
    s.lateral = lateral;
    rigdrive::estimator::Estimator est(s);
    rigdrive::estimator::SensorSample in;
    in.encoder_pos_vel = std::array<double, 2>{0.1, 0.5};
    in.drive_pos_vel = std::array<double, 2>{0.2, 0.6};
    for (int k = 0; k < 5; ++k) {
      const auto x = est.update(in, int64_t{k} * 1'000'000);
      EXPECT_DOUBLE_EQ(x[5], 0.5);
      EXPECT_DOUBLE_EQ(x[7], 0.6);
      EXPECT_EQ(x[0], 0.0);
      EXPECT_EQ(x[4], 0.0);
    }
    EXPECT_EQ(est.valid(), !lateral);
    EXPECT_EQ(est.counters().displacement_missing, lateral ? 5u : 0u);
  }
}

// A rig without a stator encoder (EstimatorSettings::stator_encoder = false): valid from the drive
// and the probes alone, theta and theta-dot stand in as alpha and alpha-dot (no twist), phi is
// measured against that alpha, an encoder sample (there should be none) is ignored and nothing is
// counted missing.
TEST(Estimator, WithoutAStatorEncoderThetaIsTheDrivesAngle) {
  rigdrive::estimator::EstimatorSettings s;
  s.stator_encoder = false;
  s.method = rigdrive::estimator::VelocityMethod::derivative;
  rigdrive::estimator::Estimator est(s);
  rigdrive::estimator::SensorSample in;
  const double rho = 0.019, phi = -0.2;
  for (int k = 0; k < 5; ++k) {
    const double alpha = 0.3 + 0.01 * k;
    in.drive_pos_vel = std::array<double, 2>{alpha, 10.0};
    in.displacement_xy_m =
        std::array<double, 2>{rho * std::cos(alpha + phi), rho * std::sin(alpha + phi)};
    in.encoder_pos_vel = k == 3 ? std::optional(std::array<double, 2>{2.0, -1.0}) : std::nullopt;
    const auto x = est.update(in, int64_t{k} * 1'000'000);
    EXPECT_TRUE(est.valid());
    EXPECT_EQ(x[1], x[3]);
    EXPECT_NEAR(x[1], alpha, 1e-12);
    EXPECT_EQ(x[5], 10.0);
    EXPECT_NEAR(x[2], phi, 1e-12);
    EXPECT_NEAR(x[0], rho, 1e-15);
  }
  EXPECT_EQ(est.counters().encoder_missing, 0u);

  rigdrive::estimator::EstimatorSettings with;  // the default has the encoder: needed and counted
  rigdrive::estimator::Estimator needs(with);
  in.encoder_pos_vel.reset();
  (void)needs.update(in, 0);
  EXPECT_FALSE(needs.valid());
  EXPECT_EQ(needs.counters().encoder_missing, 1u);
}
