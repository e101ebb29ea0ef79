// Pure functions of the model checked against laws and an independent derivation:
// M symmetric positive definite, Euler-Lagrange by automatic differentiation of a Lagrangian
// written in Cartesian coordinates, contact and stick-slip rules.

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>
#include <unsupported/Eigen/AutoDiff>

#include "rigdrive/plant/dynamics.hpp"

namespace rp = rigdrive::plant;

namespace {

// Random state; rho in (0, 1.6 delta) so both free and contact regions are covered.
struct Sampler {
  std::mt19937_64 gen{12345};
  double uni(double a, double b) { return std::uniform_real_distribution<double>(a, b)(gen); }
  rp::State state(const rp::Params& p) {
    rp::State x;
    x << uni(1e-4, 1.6 * p.clearance_m()), uni(-7, 7), uni(-2, 2), uni(-7, 7), uni(-0.5, 0.5),
        uni(-8, 8), uni(-8, 8), uni(-30, 30);
    return x;
  }
};

rp::Params random_params(Sampler& s) {
  rp::Params p;
  p.e_m = s.uni(0.005, 0.07);
  p.m_b_kg = s.uni(1e-3, 0.05);
  p.damping_r_ns_per_m = s.uni(0, 2);
  p.damping_t_ns_per_m = s.uni(0, 2);
  p.damping_tor_nms_per_rad = s.uni(0, 0.1);
  return p;
}

// ---- Independent derivation: Lagrangian from the velocities of the bodies in the plane ----
using Inner = Eigen::AutoDiffScalar<Eigen::Matrix<double, 8, 1>>;
using Outer = Eigen::AutoDiffScalar<Eigen::Matrix<Inner, 8, 1>>;

template <typename S>
S kinetic_cartesian(const rp::Params& p, const Eigen::Matrix<S, 8, 1>& z) {
  using std::cos;
  using std::sin;
  const S& rho = z[0];
  const S psi = z[1] + z[2];
  const S& alpha = z[3];
  const S& rhod = z[4];
  const S psid = z[5] + z[6];
  // rotor centre at rho (cos psi, sin psi); unbalanced mass at + e (cos alpha, sin alpha)
  const S vcx = rhod * cos(psi) - rho * psid * sin(psi);
  const S vcy = rhod * sin(psi) + rho * psid * cos(psi);
  const S vbx = vcx - p.e_m * z[7] * sin(alpha);
  const S vby = vcy + p.e_m * z[7] * cos(alpha);
  return 0.5 * p.I1_kgm2 * z[5] * z[5] + 0.5 * p.m_kg * (vcx * vcx + vcy * vcy) +
         0.5 * p.m_b_kg * (vbx * vbx + vby * vby) + 0.5 * p.I2_kgm2 * z[7] * z[7];
}

template <typename S>
S potential_paper(const rp::Params& p, const Eigen::Matrix<S, 8, 1>& z) {
  const S dr = z[0] - p.rho0_m;
  const S rp_ = z[0] * z[2];
  const S tw = z[3] - z[1];
  S v = 0.5 * p.K_r_n_per_m * dr * dr + 0.5 * p.K_t_n_per_m * rp_ * rp_ +
        0.5 * p.K_tor_nm_per_rad * tw * tw;
  const S pen = z[0] - p.clearance_m();
  if (pen > 0.0) v += 0.5 * p.K_p_n_per_m * pen * pen;  // lambda = 1 (eq. 11)
  return v;
}

// Generalised forces from the virtual power (eq. 4 plus Rayleigh damping): Q = dP/dq_dot.
template <typename S>
S virtual_power(const rp::Params& p, const Eigen::Matrix<S, 8, 1>& z, double u, double f_t,
                const rp::Vec4& d) {
  const S v_rel = p.rotor_radius_m() * z[7] + z[0] * (z[5] + z[6]);
  const S whirl = z[0] * (z[5] + z[6]);
  const S twd = z[7] - z[5];
  // P = u alpha_dot - F_t V_rel + d.q_dot - (Rayleigh D, which is quadratic: dD/dq_dot)
  return u * z[7] - f_t * v_rel + d[0] * z[4] + d[1] * z[5] + d[2] * z[6] + d[3] * z[7] -
         0.5 * (p.damping_r_ns_per_m * z[4] * z[4] + p.damping_t_ns_per_m * whirl * whirl +
                p.damping_tor_nms_per_rad * twd * twd);
}

struct AdModel {
  rp::Mat4 m;
  rp::Vec4 h;
  rp::Vec4 grad_v;
  rp::Vec4 q_forces;  // at the given u, F_t, d
};

AdModel derive(const rp::Params& p, const rp::State& x, double u, double f_t, const rp::Vec4& d) {
  Eigen::Matrix<Outer, 8, 1> z;
  for (int i = 0; i < 8; ++i) {
    Inner in(x[i], 8, i);
    z[i] = Outer(in);
    z[i].derivatives() = Eigen::Matrix<Inner, 8, 1>::Zero();
    z[i].derivatives()[i] = Inner(1.0, Eigen::Matrix<double, 8, 1>::Zero());
  }
  const Outer t = kinetic_cartesian(p, z);
  AdModel r;
  // Hessian blocks of T: H(i,j) = d2T / dz_i dz_j
  Eigen::Matrix<double, 8, 8> hess;
  Eigen::Matrix<double, 8, 1> grad;
  for (int i = 0; i < 8; ++i) {
    grad[i] = t.derivatives()[i].value();
    hess.row(i) = t.derivatives()[i].derivatives().transpose();
  }
  r.m = hess.block<4, 4>(4, 4);
  const rp::Vec4 qd = x.tail<4>();
  // Euler-Lagrange: d/dt dT/dq_dot - dT/dq = M q_ddot + (d2T/dq_dot dq) q_dot - dT/dq
  r.h = hess.block<4, 4>(4, 0) * qd - grad.head<4>();
  const Outer v = potential_paper(p, z);
  for (int i = 0; i < 4; ++i) r.grad_v[i] = v.derivatives()[i].value();
  const Outer pw = virtual_power(p, z, u, f_t, d);
  for (int i = 0; i < 4; ++i) r.q_forces[i] = pw.derivatives()[4 + i].value();
  return r;
}

}  // namespace

TEST(PlantDynamics, MassMatrixSymmetricPositiveDefinite) {
  Sampler s;
  for (int k = 0; k < 2000; ++k) {
    const rp::Params p = random_params(s);
    const rp::State x = s.state(p);
    const rp::Mat4 m = rp::mass_matrix(p, rp::positions(x));
    EXPECT_EQ((m - m.transpose()).norm(), 0.0);
    Eigen::SelfAdjointEigenSolver<rp::Mat4> es(m);
    EXPECT_GT(es.eigenvalues().minCoeff(), 0.0) << "rho=" << x[0];
    // det M ~ rho^2: the only singularity is the axis
    EXPECT_GT(m.determinant() / (x[0] * x[0]), 0.0);
  }
}

TEST(PlantDynamics, MassMatrixSingularOnAxis) {
  rp::Params p;
  rp::Vec4 q(0.0, 0.3, -0.2, 1.0);
  EXPECT_NEAR(rp::mass_matrix(p, q).determinant(), 0.0, 1e-18);
}

TEST(PlantDynamics, KineticEnergyMatchesCartesianBodies) {
  Sampler s;
  for (int k = 0; k < 200; ++k) {
    const rp::Params p = random_params(s);
    const rp::State x = s.state(p);
    const double t_ref = kinetic_cartesian<double>(p, x);
    EXPECT_NEAR(rp::kinetic_energy_j(p, rp::positions(x), rp::velocities(x)), t_ref,
                1e-12 * (1.0 + t_ref));
  }
}

TEST(PlantDynamics, AgreesWithAutodiffEulerLagrange) {
  Sampler s;
  for (int k = 0; k < 300; ++k) {
    const rp::Params p = random_params(s);
    const rp::State x = s.state(p);
    const double u = s.uni(-0.1, 0.1);
    const double f_t = s.uni(-2, 2);
    const rp::Vec4 d(s.uni(-1, 1), s.uni(-0.1, 0.1), s.uni(-0.1, 0.1), s.uni(-0.1, 0.1));
    const AdModel ad = derive(p, x, u, f_t, d);
    const rp::Vec4 q = rp::positions(x);
    const rp::Vec4 qd = rp::velocities(x);
    const double scale_m = ad.m.norm();
    EXPECT_LT((rp::mass_matrix(p, q) - ad.m).norm(), 1e-12 * scale_m);
    const rp::Vec4 h = rp::velocity_terms(p, q, qd);
    EXPECT_LT((h - ad.h).norm(), 1e-10 * (1.0 + ad.h.norm()))
        << "h=" << h.transpose() << " ad=" << ad.h.transpose();
    EXPECT_LT((rp::potential_gradient(p, q) - ad.grad_v).norm(), 1e-10 * (1.0 + ad.grad_v.norm()));
    const rp::Vec4 q_hand = rp::applied_forces(p, q, qd, u, d) + rp::friction_forces(p, q, f_t);
    EXPECT_LT((q_hand - ad.q_forces).norm(), 1e-12 * (1.0 + ad.q_forces.norm()));
    // Accelerations from both derivations.
    const rp::Vec4 qdd_ad = ad.m.ldlt().solve(ad.q_forces - ad.h - ad.grad_v);
    const rp::Vec4 qdd = rp::accelerations(p, q, qd, u, d, f_t);
    EXPECT_LT((qdd - qdd_ad).norm(), 1e-8 * (1.0 + qdd_ad.norm()));
  }
}

TEST(PlantDynamics, ContactForceRule) {
  rp::Params p;
  const double delta = p.clearance_m();
  EXPECT_DOUBLE_EQ(delta, 0.5 * (p.D_m - p.d_m));
  for (double rho : {0.0, 0.001, 0.01, delta - 1e-9, delta}) {
    EXPECT_EQ(rp::normal_force_n(p, rho), 0.0) << rho;
  }
  for (double pen : {1e-9, 1e-6, 1e-4, 1e-3}) {
    EXPECT_NEAR(rp::normal_force_n(p, delta + pen), p.K_p_n_per_m * pen,
                1e-9 * p.K_p_n_per_m * pen);
  }
  // The contact spring is the gradient of its potential (conservative).
  const double rho = delta + 2e-4;
  const rp::Vec4 q(rho, 0.1, 0.2, 0.3);
  const double eps = 1e-9;
  const double fd = (rp::potential_energy_j(p, rp::Vec4(rho + eps, 0.1, 0.2, 0.3)) -
                     rp::potential_energy_j(p, rp::Vec4(rho - eps, 0.1, 0.2, 0.3))) /
                    (2 * eps);
  EXPECT_NEAR(rp::potential_gradient(p, q)[0], fd, 1e-5 * std::abs(fd));
}

TEST(PlantDynamics, StickHoldsOnlyInsideFrictionCone) {
  const double mu = 0.3;
  const double fn = 10.0;  // cone: |F_t| <= 3
  auto d = rp::friction_rule(true, 0.0, 2.9, fn, mu, 1e-7);
  EXPECT_EQ(d.mode, rp::ContactMode::kStick);
  EXPECT_DOUBLE_EQ(d.tangential_force_n, 2.9);
  d = rp::friction_rule(true, 0.0, -3.0, fn, mu, 1e-7);
  EXPECT_EQ(d.mode, rp::ContactMode::kStick);
  d = rp::friction_rule(true, 0.0, 3.1, fn, mu, 1e-7);  // breaks away in the pushed direction
  EXPECT_EQ(d.mode, rp::ContactMode::kSlip);
  EXPECT_DOUBLE_EQ(d.tangential_force_n, 3.0);
  d = rp::friction_rule(true, 0.0, -5.0, fn, mu, 1e-7);
  EXPECT_DOUBLE_EQ(d.tangential_force_n, -3.0);
  // Sliding: magnitude mu F_n, opposing V_rel whatever the stick force would be.
  for (double v : {-1.0, -1e-3, 1e-3, 2.0}) {
    for (double ftequ : {-10.0, 0.0, 1.0}) {
      d = rp::friction_rule(true, v, ftequ, fn, mu, 1e-7);
      EXPECT_EQ(d.mode, rp::ContactMode::kSlip);
      EXPECT_DOUBLE_EQ(std::abs(d.tangential_force_n), mu * fn);
      EXPECT_GT(d.tangential_force_n * v, 0.0) << "friction power -F_t V_rel must be < 0";
    }
  }
  d = rp::friction_rule(false, 1.0, 1.0, 0.0, mu, 1e-7);
  EXPECT_EQ(d.mode, rp::ContactMode::kFree);
  EXPECT_EQ(d.tangential_force_n, 0.0);
}

TEST(PlantDynamics, StickForceStopsSlipAcceleration) {
  // With F_t = F_tequ the slip velocity does not change: d/dt (J q_dot) = 0.
  Sampler s;
  for (int k = 0; k < 200; ++k) {
    const rp::Params p = random_params(s);
    const rp::State x = s.state(p);
    const rp::Vec4 q = rp::positions(x);
    const rp::Vec4 qd = rp::velocities(x);
    const rp::Vec4 zero = rp::Vec4::Zero();
    const rp::Vec4 f = rp::free_forces(p, q, qd, 0.01, zero);
    const double ft = rp::stick_force_n(p, q, qd, f);
    const rp::Vec4 qdd = rp::accelerations(p, q, qd, 0.01, zero, ft);
    // d/dt V_rel by finite differences of V_rel along the motion
    const double eps = 1e-7;
    const rp::Vec4 q2 = q + eps * qd;
    const rp::Vec4 qd2 = qd + eps * qdd;
    const rp::Vec4 q1 = q - eps * qd;
    const rp::Vec4 qd1 = qd - eps * qdd;
    const double dv =
        (rp::relative_velocity_m_s(p, q2, qd2) - rp::relative_velocity_m_s(p, q1, qd1)) / (2 * eps);
    const double scale = rp::slip_jacobian(p, q).norm() * (qdd.norm() + qd.norm()) + 1.0;
    EXPECT_NEAR(dv, 0.0, 1e-6 * scale);
  }
}

TEST(PlantDynamics, ClosedFormSolveInvertsMassMatrix) {
  Sampler s;
  for (int k = 0; k < 1000; ++k) {
    const rp::Params p = random_params(s);
    const rp::State x = s.state(p);
    const rp::Vec4 q = rp::positions(x);
    const rp::Vec4 f(s.uni(-1, 1), s.uni(-1, 1), s.uni(-1, 1), s.uni(-1, 1));
    const rp::Vec4 a = rp::solve_mass(p, q, f);
    // M a must give back f (residual relative to the size of the terms)
    const rp::Mat4 m = rp::mass_matrix(p, q);
    EXPECT_LT((m * a - f).norm(), 1e-9 * (f.norm() + (m.cwiseAbs() * a.cwiseAbs()).norm()));
  }
}

TEST(PlantDynamics, StageTermsMatchThePureFunctions) {
  Sampler s;
  for (int k = 0; k < 500; ++k) {
    const rp::Params p = random_params(s);
    const rp::State x = s.state(p);
    const rp::Vec4 q = rp::positions(x);
    const rp::Vec4 qd = rp::velocities(x);
    const rp::Vec4 d(s.uni(-1, 1), s.uni(-0.1, 0.1), s.uni(-0.1, 0.1), s.uni(-0.1, 0.1));
    const double u = s.uni(-0.1, 0.1);
    const bool in_contact = q[0] > p.clearance_m();
    const rp::StageTerms t = rp::stage_terms(p, q, qd, u, d, in_contact);
    const rp::Vec4 f = rp::free_forces(p, q, qd, u, d);
    EXPECT_LT((t.f - f).norm(), 1e-12 * (1.0 + f.norm()));
    const rp::Vec4 a = rp::solve_mass(p, q, f);
    EXPECT_LT((t.minv_f - a).norm(), 1e-10 * (1.0 + a.norm()));
    const rp::Vec4 aj = rp::solve_mass(p, q, rp::slip_jacobian(p, q));
    EXPECT_LT((t.minv_j - aj).norm(), 1e-10 * (1.0 + aj.norm()));
    EXPECT_LT((t.q_damp - rp::damping_forces(p, q, qd)).norm(), 1e-14);
  }
}
