// The naive baseline of the benchmark: the whole afhinf-nominal step (sampled design) written
// straight from docs/control.md with dynamic Eigen matrices and no structure: the 100 rule log
// weights as a dense (rules x 8n) selection matrix times the 8n log memberships, F^ and G^ as
// dense products, the adaptation as rank-one updates of the full Theta matrices. It allocates
// (temporaries) and is not used anywhere but here.
#pragma once

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "rigdrive/control/controller.hpp"
#include "rigdrive/control/design.hpp"
#include "rigdrive/control/fuzzy.hpp"
#include "rigdrive/control/sampled.hpp"

namespace rigdrive::bench {

class DenseLaw {
 public:
  explicit DenseLaw(const control::ControllerSettings& settings)
      : s_(settings), ref_(s_), sampled_(control::design_sampled(s_)) {
    const control::FuzzyBasis b(s_.ranges, s_.fuzzy_sets, s_.fuzzy_width);
    n_ = b.sets();
    const int rules = b.size();
    centres_.resize(8, n_);
    sigma_.resize(8);
    for (int i = 0; i < 8; ++i) {
      sigma_(i) = b.sigma(i);
      for (int a = 0; a < n_; ++a) centres_(i, a) = b.centre(i, a);
    }
    select_ = Eigen::MatrixXd::Zero(rules, 8 * n_);
    int k = 0;
    for (const auto& pr : control::FuzzyBasis::kPairs)
      for (int a = 0; a < n_; ++a)
        for (int c = 0; c < n_; ++c, ++k) {
          select_(k, pr[0] * n_ + a) = 1.0;
          select_(k, pr[1] * n_ + c) = 1.0;
        }
    g4_ = control::nominal_g4(s_);
    theta_f_ = Eigen::MatrixXd::Constant(rules, 4, s_.theta_f_init[0]);
    theta_g_ = Eigen::MatrixXd::Zero(rules, 4);
    theta_g_.col(3).setConstant(g4_);
  }

  double step(double t_s, const control::StateVec& x) {
    const control::Reference r = ref_.at(t_s);
    const Eigen::VectorXd e = x - r.x_r;
    // memberships (log domain), rules, normalised basis
    Eigen::VectorXd l(8 * n_);
    for (int i = 0; i < 8; ++i) {
      const auto& rg = s_.ranges[static_cast<std::size_t>(i)];
      for (int a = 0; a < n_; ++a) {
        double d = x(i) - centres_(i, a);
        if (rg.periodic) d = std::remainder(d, rg.max - rg.min);
        l(i * n_ + a) = -0.5 * (d / sigma_(i)) * (d / sigma_(i));
      }
    }
    Eigen::VectorXd lw = select_ * l;
    Eigen::VectorXd w = (lw.array() - lw.maxCoeff()).exp().matrix();
    const Eigen::VectorXd xi = w / w.sum();
    const Eigen::VectorXd f = theta_f_.transpose() * xi;
    const Eigen::VectorXd g = theta_g_.transpose() * xi;
    const Eigen::VectorXd g_star = g / (g.squaredNorm() + s_.g_reg * s_.g_reg);
    // the sampled law on the torsion channel
    Eigen::VectorXd z(4);
    z << e(1), e(3), e(5), e(7);
    const double u_fb = -sampled_.k_state.dot(z.transpose()) - sampled_.k_prev * prev_fb_;
    Eigen::VectorXd sl = Eigen::VectorXd::Zero(4);
    sl(3) = sampled_.s_row.dot(z.transpose());
    Eigen::VectorXd v = -f + r.xdd_r;
    v(3) += g4_ * (u_fb + s_.rig.model.I1_kgm2 * r.xdd_r(3));
    const double m_e = s_.kappa_f + s_.kappa_g * std::abs(v(3));
    const double layer = sampled_.boundary_layer;
    const double sw = layer > 0 ? std::clamp(sl(3) / layer, -1.0, 1.0)
                                : (sl(3) > 0 ? 1.0 : (sl(3) < 0 ? -1.0 : 0.0));
    v(3) -= m_e / (1.0 - s_.kappa_g) * sw;
    const double u_raw = g_star.dot(v);
    // actuator
    const double dt = has_last_ ? std::clamp(t_s - last_t_, 0.0, 10 * s_.period_s) : s_.period_s;
    double u = std::clamp(u_raw, -s_.rig.torque_limit_nm, s_.rig.torque_limit_nm);
    if (s_.rig.slew_limit_nm_per_s > 0)
      u = std::clamp(u, last_u_ - s_.rig.slew_limit_nm_per_s * dt,
                     last_u_ + s_.rig.slew_limit_nm_per_s * dt);
    has_last_ = true;
    last_t_ = t_s;
    last_u_ = u;
    prev_fb_ = u - (s_.rig.model.I1_kgm2 + 1.0 / g4_) * r.xdd_r(3);
    // adaptation (one sample of the nominal period), projection
    theta_f_ += (s_.period_s * s_.gamma_f) * xi * sl.transpose();
    theta_g_ += (s_.period_s * s_.gamma_g * u) * xi * sl.transpose();
    if (theta_f_.norm() > s_.theta_f_max) theta_f_ *= s_.theta_f_max / theta_f_.norm();
    if (theta_g_.norm() > s_.theta_g_max) theta_g_ *= s_.theta_g_max / theta_g_.norm();
    return u;
  }

 private:
  control::ControllerSettings s_;
  control::ReferenceGenerator ref_;
  control::SampledDesign sampled_;
  int n_ = 0;
  Eigen::MatrixXd centres_, select_, theta_f_, theta_g_;
  Eigen::VectorXd sigma_;
  double g4_ = 0.0, prev_fb_ = 0.0, last_t_ = 0.0, last_u_ = 0.0;
  bool has_last_ = false;
};

}  // namespace rigdrive::bench
