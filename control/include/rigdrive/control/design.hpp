// Linear design helpers: A = A0 - BK, the Riccati inequality (38), a CARE solver, and the
// reference generator. Used at construction time (they may allocate); reference() is RT-safe.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>

#include "rigdrive/control/controller.hpp"

namespace rigdrive::control {

using Mat8x4 = Eigen::Matrix<double, 8, 4>;
using Mat4x8 = Eigen::Matrix<double, 4, 8>;

[[nodiscard]] Mat8 a0_matrix();
[[nodiscard]] Mat8x4 b_matrix();
[[nodiscard]] Mat4x8 gain_matrix(const ControllerSettings& s);  // K = [diag(k1) diag(k2)]
[[nodiscard]] Mat8 closed_loop_a(const ControllerSettings& s);  // A0 - B K
[[nodiscard]] bool is_hurwitz(const Mat8& a);
// P = [diag(p1) diag(p2); diag(p2) diag(p4)] (the paper prints p2 = p3).
[[nodiscard]] Mat8 paper_p(const ControllerSettings& s);

// Input gain of the alpha channel, g4 = (m + m_b) / (e^2 m m_b + I2 (m + m_b)) (1 / I2 without
// lateral motion), of the rig the controller believes in [rad/s^2 per N m].
[[nodiscard]] double nominal_g4(const ControllerSettings& s);

// Left side of (38): P A + A^T P + Q + P B (rho^-2 I - R^-1) B^T P. (38) holds iff it is <= 0.
[[nodiscard]] Mat8 riccati_lhs(const Mat8& p, const Mat8& a, const ControllerSettings& s);
// Largest eigenvalue of the (symmetrised) left side: <= 0 means (38) holds.
[[nodiscard]] double riccati_margin(const Mat8& p, const Mat8& a, const ControllerSettings& s);

// Solves A^T X + X A + Q - X B W B^T X = 0 for the stabilising X (W symmetric positive
// definite), by Newton-Kleinman from a stabilising start gain k0 (m x n; empty = 0, then A
// itself must be Hurwitz). Returns nullopt if it does not converge. Dynamic sizes: any n, m.
[[nodiscard]] std::optional<Eigen::MatrixXd> solve_care(const Eigen::MatrixXd& a,
                                                        const Eigen::MatrixXd& b,
                                                        const Eigen::MatrixXd& q,
                                                        const Eigen::MatrixXd& w,
                                                        const Eigen::MatrixXd& k0 = {},
                                                        int max_iter = 100, double tol = 1e-12);
// Solves A^T X + X A + Q = 0 (Kronecker form; small n only).
[[nodiscard]] std::optional<Eigen::MatrixXd> solve_lyapunov(const Eigen::MatrixXd& a,
                                                            const Eigen::MatrixXd& q);

// P for the law: the given blocks or the CARE solution of (38) with equality. Error text names
// the failed condition.
struct PResult {
  Mat8 p = Mat8::Zero();
  std::optional<std::string> error;
};
[[nodiscard]] PResult design_p(const ControllerSettings& s);

// Reference trajectory: rho_r constant, theta_r = alpha_r = integral of the speed profile
// (set-points approached at ref_accel_rad_s2, or stepped when it is 0), phi_r = 0.
struct Reference {
  StateVec x_r = StateVec::Zero();
  Vec4 xdd_r = Vec4::Zero();  // second derivatives of the four positions
};
class ReferenceGenerator {
 public:
  explicit ReferenceGenerator(const ControllerSettings& s);
  // Piecewise-analytic in t (no integration state): same t, same result.
  [[nodiscard]] Reference at(double t_s) const noexcept;

 private:
  struct Segment {
    double t0, w0, t_end_ramp, w1, accel, angle0;
  };
  double rho_m_;
  std::vector<Segment> segments_;
};

}  // namespace rigdrive::control
