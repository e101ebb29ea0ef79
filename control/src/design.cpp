#include "rigdrive/control/design.hpp"

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <string>

namespace rigdrive::control {

Mat8 a0_matrix() {
  Mat8 a = Mat8::Zero();
  a.topRightCorner<4, 4>().setIdentity();
  return a;
}

Mat8x4 b_matrix() {
  Mat8x4 b = Mat8x4::Zero();
  b.bottomRows<4>().setIdentity();
  return b;
}

Mat4x8 gain_matrix(const ControllerSettings& s) {
  Mat4x8 k = Mat4x8::Zero();
  for (int j = 0; j < 4; ++j) {
    k(j, j) = s.k1[static_cast<std::size_t>(j)];
    k(j, 4 + j) = s.k2[static_cast<std::size_t>(j)];
  }
  return k;
}

Mat8 closed_loop_a(const ControllerSettings& s) {
  return a0_matrix() - b_matrix() * gain_matrix(s);
}

bool is_hurwitz(const Mat8& a) {
  Eigen::EigenSolver<Mat8> es(a, false);
  for (int i = 0; i < 8; ++i) {
    if (!(es.eigenvalues()(i).real() < 0.0)) return false;
  }
  return true;
}

Mat8 paper_p(const ControllerSettings& s) {
  Mat8 p = Mat8::Zero();
  for (int j = 0; j < 4; ++j) {
    const auto u = static_cast<std::size_t>(j);
    p(j, j) = s.p1[u];
    p(j, 4 + j) = s.p2[u];
    p(4 + j, j) = s.p2[u];
    p(4 + j, 4 + j) = s.p4[u];
  }
  return p;
}

double nominal_g4(const ControllerSettings& s) {
  return 1.0 / rig::rotor_inertia_kgm2(s.rig);
}

Mat8 riccati_lhs(const Mat8& p, const Mat8& a, const ControllerSettings& s) {
  const Mat8x4 b = b_matrix();
  const double r = s.r_scale * s.rho_att * s.rho_att;
  const double w = 1.0 / (s.rho_att * s.rho_att) - 1.0 / r;  // rho^-2 - R^-1 (scalar * I)
  return p * a + a.transpose() * p + s.q_weight * Mat8::Identity() + w * p * b * b.transpose() * p;
}

double riccati_margin(const Mat8& p, const Mat8& a, const ControllerSettings& s) {
  const Mat8 m = riccati_lhs(p, a, s);
  const Mat8 sym = 0.5 * (m + m.transpose());
  Eigen::SelfAdjointEigenSolver<Mat8> es(sym, Eigen::EigenvaluesOnly);
  return es.eigenvalues().maxCoeff();
}

std::optional<Eigen::MatrixXd> solve_lyapunov(const Eigen::MatrixXd& a, const Eigen::MatrixXd& q) {
  // vec(A^T X + X A) = (I (x) A^T + A^T (x) I) vec(X)
  const Eigen::Index n = a.rows();
  if (a.cols() != n || q.rows() != n || q.cols() != n) return std::nullopt;
  Eigen::MatrixXd l = Eigen::MatrixXd::Zero(n * n, n * n);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j < n; ++j) {
      // block (i,j) of I (x) A^T is delta_ij A^T; of A^T (x) I is A^T(i,j) I = A(j,i) I
      if (i == j) l.block(i * n, j * n, n, n) += a.transpose();
      l.block(i * n, j * n, n, n) += a(j, i) * Eigen::MatrixXd::Identity(n, n);
    }
  }
  const Eigen::VectorXd rhs = -Eigen::Map<const Eigen::VectorXd>(q.data(), n * n);
  Eigen::FullPivLU<Eigen::MatrixXd> lu(l);
  if (!lu.isInvertible()) return std::nullopt;
  Eigen::VectorXd v = lu.solve(rhs);
  Eigen::MatrixXd x = Eigen::Map<Eigen::MatrixXd>(v.data(), n, n);
  return Eigen::MatrixXd(0.5 * (x + x.transpose()));
}

std::optional<Eigen::MatrixXd> solve_care(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                                          const Eigen::MatrixXd& q, const Eigen::MatrixXd& w,
                                          const Eigen::MatrixXd& k0, int max_iter, double tol) {
  // Newton-Kleinman: with K_i = W B^T X_i, solve (A - B K_i)^T X + X (A - B K_i) + Q + K_i^T W^-1
  // K_i = 0.
  const Eigen::Index n = a.rows();
  const Eigen::MatrixXd winv = w.inverse();
  Eigen::MatrixXd kgain = Eigen::MatrixXd::Zero(b.cols(), n);
  if (k0.rows() == b.cols() && k0.cols() == n) kgain = k0;
  Eigen::MatrixXd x_prev = Eigen::MatrixXd::Zero(n, n);
  for (int it = 0; it < max_iter; ++it) {
    const Eigen::MatrixXd ak = a - b * kgain;
    const Eigen::MatrixXd qk = q + kgain.transpose() * winv * kgain;
    auto x = solve_lyapunov(ak, qk);
    if (!x || !x->allFinite()) return std::nullopt;
    kgain = w * b.transpose() * (*x);
    const double change = (*x - x_prev).norm();
    x_prev = *x;
    if (it > 0 && change <= tol * std::max(1.0, x->norm())) {
      const Eigen::MatrixXd res =
          a.transpose() * (*x) + (*x) * a + q - (*x) * b * w * b.transpose() * (*x);
      if (res.norm() <= 1e-8 * std::max(1.0, q.norm())) return x;
      return std::nullopt;
    }
  }
  return std::nullopt;
}

PResult design_p(const ControllerSettings& s) {
  PResult out;
  const Mat8 a = closed_loop_a(s);
  if (!is_hurwitz(a)) {
    out.error = "A = A0 - B K is not Hurwitz (every k1, k2 must be > 0)";
    return out;
  }
  if (s.solve_p) {
    // (38) with equality: A^T P + P A + Q - P B (R^-1 - rho^-2) B^T P = 0.
    const double r = s.r_scale * s.rho_att * s.rho_att;
    const double w = 1.0 / r - 1.0 / (s.rho_att * s.rho_att);
    if (!(w > 0.0)) {
      out.error = "Riccati equation (38) needs R < rho^2 I (r_scale < 1) to be solvable this way";
      return out;
    }
    const Eigen::MatrixXd wm = w * Eigen::MatrixXd::Identity(4, 4);
    auto x = solve_care(a, b_matrix(), s.q_weight * Eigen::MatrixXd::Identity(8, 8), wm);
    if (!x) {
      out.error = "Riccati equation (38) did not converge (Newton-Kleinman)";
      return out;
    }
    out.p = *x;
  } else {
    out.p = paper_p(s);
  }
  Eigen::SelfAdjointEigenSolver<Mat8> es(out.p, Eigen::EigenvaluesOnly);
  if (!((out.p - out.p.transpose()).norm() < 1e-12) || !(es.eigenvalues().minCoeff() > 0.0)) {
    out.error = "P is not symmetric positive definite";
    return out;
  }
  const double margin = riccati_margin(out.p, a, s);
  const double tol = s.solve_p ? 1e-9 : 0.0;  // a solved P meets (38) with equality
  if (!(margin <= tol)) {
    out.error = "P fails the Riccati inequality (38): largest eigenvalue of its left side is " +
                std::to_string(margin) + " > 0";
  }
  return out;
}

ReferenceGenerator::ReferenceGenerator(const ControllerSettings& s) : rho_m_(s.ref_rho_m) {
  std::vector<SpeedSetpoint> targets;
  targets.push_back({0.0, s.rig.ref_speed_rad_s});
  for (const auto& sp : s.setpoints) targets.push_back(sp);
  std::stable_sort(targets.begin(), targets.end(),
                   [](const SpeedSetpoint& x, const SpeedSetpoint& y) { return x.t_s < y.t_s; });
  double w = 0.0;
  double angle = 0.0;
  for (std::size_t i = 0; i < targets.size(); ++i) {
    Segment seg{};
    seg.t0 = targets[i].t_s;
    seg.w1 = targets[i].speed_rad_s;
    seg.angle0 = angle;
    if (s.ref_accel_rad_s2 > 0.0) {
      seg.w0 = w;
      seg.accel = seg.w1 >= w ? s.ref_accel_rad_s2 : -s.ref_accel_rad_s2;
      seg.t_end_ramp = seg.t0 + std::abs(seg.w1 - w) / s.ref_accel_rad_s2;
    } else {
      seg.w0 = seg.w1;
      seg.accel = 0.0;
      seg.t_end_ramp = seg.t0;
    }
    segments_.push_back(seg);
    if (i + 1 < targets.size()) {
      // State at the start of the next segment.
      const double t1 = targets[i + 1].t_s;
      const double tau = t1 - seg.t0;
      const double tr = std::min(tau, seg.t_end_ramp - seg.t0);
      const double w_end_ramp = seg.w0 + seg.accel * tr;
      angle = seg.angle0 + seg.w0 * tr + 0.5 * seg.accel * tr * tr + w_end_ramp * (tau - tr);
      w = w_end_ramp;
    }
  }
}

Reference ReferenceGenerator::at(double t_s) const noexcept {
  Reference r;
  r.x_r(state::kRho) = rho_m_;
  const double t = std::max(0.0, t_s);
  std::size_t i = 0;
  while (i + 1 < segments_.size() && segments_[i + 1].t0 <= t) ++i;
  const Segment& seg = segments_[i];
  const double tau = std::max(0.0, t - seg.t0);
  const double tr = std::min(tau, seg.t_end_ramp - seg.t0);
  const double w_ramp = seg.w0 + seg.accel * tr;
  const double angle = seg.angle0 + seg.w0 * tr + 0.5 * seg.accel * tr * tr + w_ramp * (tau - tr);
  const double acc = tau < seg.t_end_ramp - seg.t0 ? seg.accel : 0.0;
  r.x_r(state::kTheta) = angle;
  r.x_r(state::kAlpha) = angle;
  r.x_r(state::kThetaDot) = w_ramp;
  r.x_r(state::kAlphaDot) = w_ramp;
  r.xdd_r(state::kTheta) = acc;
  r.xdd_r(state::kAlpha) = acc;
  return r;
}

}  // namespace rigdrive::control
