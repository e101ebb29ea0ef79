// The Cartesian form of the model (rigdrive/plant/cartesian.hpp) checked by physics: its mass
// matrix, its accelerations against the polar model's (itself checked against an autodiff
// Euler-Lagrange derivation in test_plant_dynamics) mapped by the chain rule, energy conservation
// through the axis, trajectories equal to the polar model's away from the axis, and the chord
// form of the bending term.

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>

#include "rigdrive/plant/cartesian.hpp"
#include "rigdrive/plant/plant.hpp"

namespace rp = rigdrive::plant;
namespace rc = rigdrive::plant::cart;

namespace {

struct Sampler {
  std::mt19937_64 gen{777};
  double uni(double a, double b) { return std::uniform_real_distribution<double>(a, b)(gen); }
  rp::State state(const rp::Params& p) {
    rp::State x;
    x << uni(1e-4, 1.6 * p.clearance_m()), uni(-7, 7), uni(-2, 2), uni(-7, 7), uni(-0.5, 0.5),
        uni(-8, 8), uni(-8, 8), uni(-30, 30);
    return x;
  }
};

rp::Params random_params(Sampler& s, bool chord) {
  rp::Params p;
  p.e_m = s.uni(0.005, 0.07);
  p.m_b_kg = s.uni(1e-3, 0.05);
  p.damping_r_ns_per_m = s.uni(0, 2);
  p.damping_t_ns_per_m = s.uni(0, 2);
  p.damping_tor_nms_per_rad = s.uni(0, 0.1);
  p.bending_chord = chord ? 1.0 : 0.0;
  return p;
}

rp::Params conservative(bool chord = false) {
  rp::Params p;
  p.mu = 0.0;
  p.bending_chord = chord ? 1.0 : 0.0;
  return p;
}

rp::State paper_x0() {
  rp::State x = rp::State::Zero();
  x[rp::kRho] = 0.019;
  return x;
}

}  // namespace

TEST(PlantCartesian, MassMatrixSymmetricPositiveDefiniteEverywhereIncludingTheAxis) {
  Sampler s;
  for (int i = 0; i < 2000; ++i) {
    const rp::Params p = random_params(s, false);
    rp::Vec4 c(s.uni(-0.03, 0.03), s.uni(-0.03, 0.03), s.uni(-7, 7), s.uni(-7, 7));
    if (i % 10 == 0) c[0] = c[1] = 0.0;  // on the axis
    const rp::Mat4 m = rc::mass_matrix(p, c);
    ASSERT_LT((m - m.transpose()).cwiseAbs().maxCoeff(), 1e-15);
    const Eigen::SelfAdjointEigenSolver<rp::Mat4> es(m);
    ASSERT_GT(es.eigenvalues().minCoeff(), 0.0) << "state " << i;
    // The closed-form solve inverts M.
    const rp::Vec4 f(s.uni(-1, 1), s.uni(-1, 1), s.uni(-1, 1), s.uni(-1, 1));
    EXPECT_LT((m * rc::solve_mass(p, c, f) - f).cwiseAbs().maxCoeff(), 1e-9);
  }
}

TEST(PlantCartesian, KineticAndPotentialEnergyEqualThePolarOnes) {
  Sampler s;
  for (bool chord : {false, true}) {
    for (int i = 0; i < 500; ++i) {
      const rp::Params p = random_params(s, chord);
      const rp::State x = s.state(p);
      const rc::CState y = rc::from_polar(x);
      const double psi = x[rp::kTheta] + x[rp::kPhi];
      const double t_polar = rp::kinetic_energy_j(p, x.head<4>(), x.tail<4>());
      const double v_polar = rp::potential_energy_j(p, x.head<4>());
      EXPECT_NEAR(rc::kinetic_energy_j(p, y.head<4>(), y.tail<4>()), t_polar,
                  1e-12 * (1 + t_polar));
      EXPECT_NEAR(rc::potential_energy_j(p, y.head<4>(), psi), v_polar, 1e-12 * (1 + v_polar));
      // And back: to_polar(from_polar(x)) = x.
      EXPECT_LT((rc::to_polar(y, psi) - x).cwiseAbs().maxCoeff(), 1e-9);
    }
  }
}

TEST(PlantCartesian, AccelerationsMapToThePolarModelsByTheChainRule) {
  // Cartesian q_ddot from cart::stage_terms vs the polar model's accelerations, mapped:
  // a_c = (rho_dd - rho psi_d^2) e_rho + (rho psi_dd + 2 rho_d psi_d) e_psi.
  Sampler s;
  for (bool chord : {false, true}) {
    for (int i = 0; i < 1000; ++i) {
      const rp::Params p = random_params(s, chord);
      const rp::State x = s.state(p);
      const bool contact = x[rp::kRho] > p.clearance_m();
      const double u = s.uni(-0.1, 0.1);
      const rp::Vec4 dist(s.uni(-0.1, 0.1), s.uni(-0.01, 0.01), s.uni(-0.01, 0.01),
                          s.uni(-0.01, 0.01));
      const double f_t = contact ? s.uni(-5, 5) : 0.0;
      const rp::StageTerms sp = rp::stage_terms(p, x.head<4>(), x.tail<4>(), u, dist, contact);
      const rp::Vec4 ap = sp.minv_f - f_t * sp.minv_j;
      const rc::CState y = rc::from_polar(x);
      const double psi = x[rp::kTheta] + x[rp::kPhi];
      const rp::StageTerms sc = rc::stage_terms(p, y.head<4>(), y.tail<4>(), u, dist, contact, psi);
      const rp::Vec4 ac = sc.minv_f - f_t * sc.minv_j;
      const double rho = x[rp::kRho];
      const double rhod = x[rp::kRhoDot];
      const double psid = x[rp::kThetaDot] + x[rp::kPhiDot];
      const double psidd = ap[rp::kTheta] + ap[rp::kPhi];
      const double ar = ap[rp::kRho] - rho * psid * psid;
      const double at = rho * psidd + 2.0 * rhod * psid;
      const double cp = std::cos(psi);
      const double sn = std::sin(psi);
      const double scale = 1.0 + ap.cwiseAbs().maxCoeff();
      EXPECT_NEAR(ac[rc::kX], ar * cp - at * sn, 1e-9 * scale) << i;
      EXPECT_NEAR(ac[rc::kY], ar * sn + at * cp, 1e-9 * scale) << i;
      EXPECT_NEAR(ac[rc::kTh], ap[rp::kTheta], 1e-9 * scale) << i;
      EXPECT_NEAR(ac[rc::kAl], ap[rp::kAlpha], 1e-9 * scale) << i;
      // Same slip velocity, same friction power, same damping and disturbance power.
      EXPECT_NEAR(sc.j.dot(y.tail<4>()), sp.j.dot(x.tail<4>()), 1e-12);
      EXPECT_NEAR(sc.q_damp.dot(y.tail<4>()), sp.q_damp.dot(x.tail<4>()), 1e-10);
      EXPECT_NEAR(sc.q_dist.dot(y.tail<4>()), sp.q_dist.dot(x.tail<4>()), 1e-10);
    }
  }
}

TEST(PlantCartesian, PotentialGradientIsTheGradientOfThePotential) {
  Sampler s;
  for (bool chord : {false, true}) {
    for (int i = 0; i < 300; ++i) {
      const rp::Params p = random_params(s, chord);
      rp::Vec4 c(s.uni(-0.015, 0.015), s.uni(-0.015, 0.015), s.uni(-3, 3), s.uni(-3, 3));
      const double psi = rc::nearest_branch(s.uni(-20, 20), c[0], c[1]);
      const bool contact = std::hypot(c[0], c[1]) > p.clearance_m();
      const rp::Vec4 g = rc::potential_gradient(p, c, psi, contact);
      for (int k = 0; k < 4; ++k) {
        const double h = k < 2 ? 1e-8 : 1e-6;
        rp::Vec4 cp = c;
        rp::Vec4 cm = c;
        cp[k] += h;
        cm[k] -= h;
        const double vp = rc::potential_energy_j(p, cp, rc::nearest_branch(psi, cp[0], cp[1]));
        const double vm = rc::potential_energy_j(p, cm, rc::nearest_branch(psi, cm[0], cm[1]));
        EXPECT_NEAR(g[k], (vp - vm) / (2 * h), 1e-5 * (1 + std::abs(g[k]))) << k;
      }
    }
  }
}

TEST(PlantCartesian, TheIssueCaseRunsThroughTheAxis) {
  // Issue 14: released from rest at 19 mm with no torque the rotor falls radially through the
  // axis (zero angular momentum). The polar model stops at t ~ 0.26 s; the Cartesian one goes on
  // and, with no friction work possible and no damping, conserves energy.
  for (bool chord : {false, true}) {
    rp::Params p;  // defaults: Cartesian
    p.bending_chord = chord ? 1.0 : 0.0;
    rp::Plant plant(p, paper_x0());
    const double e0 = plant.energy_j();
    double max_drift = 0.0;
    for (int k = 0; k < 3000; ++k) {
      const auto st = plant.advance(1e-3, 0.0);
      ASSERT_TRUE(st.ok) << st.message;
      ASSERT_TRUE(plant.state().allFinite());
      max_drift = std::max(max_drift, std::abs(plant.energy_j() - e0));
    }
    EXPECT_LT(plant.stats().min_rho_m, 1e-6) << "the orbit must pass through the axis";
    EXPECT_LT(max_drift, 1e-6 * e0);
    // Radial oscillation through the axis: the rotor comes back out to its release radius on
    // the other side at half the radial period pi sqrt(M_t / K_r) (ring spring, rho0 = 1 mm:
    // the period is that of K_r only to within the ring's small effect).
    EXPECT_GT(plant.state()[rp::kRho], 0.0);
  }
  // The polar model still reports the singularity (kept selectable, unchanged).
  rp::Params pp;
  pp.lateral_polar = 1.0;
  rp::Plant polar(pp, paper_x0());
  rp::Status st;
  for (int k = 0; k < 3000 && st.ok; ++k) st = polar.advance(1e-3, 0.0);
  EXPECT_FALSE(st.ok);
}

TEST(PlantCartesian, EnergyConservedUnforcedUndamped) {
  // Whirl out of contact, and the paper's release with torque off, both bending forms.
  for (bool chord : {false, true}) {
    rp::State x;
    x << 0.010, 0.0, 0.0, 0.0, 0.01, 5.5, 0.3, 6.0;
    rp::Plant plant(conservative(chord), x);
    const double e0 = plant.energy_j();
    double max_drift = 0.0;
    for (int k = 0; k < 10000; ++k) {
      ASSERT_TRUE(plant.advance(1e-3, 0.0).ok);
      max_drift = std::max(max_drift, std::abs(plant.energy_j() - e0) / e0);
    }
    ASSERT_EQ(plant.stats().contact_time_s, 0.0);
    EXPECT_LT(max_drift, 1e-6) << "chord " << chord;
  }
}

TEST(PlantCartesian, ElasticImpactsConserveEnergy) {
  rp::State x;
  x << 0.018, 0.0, 0.0, 0.0, 0.08, 3.0, 0.0, 3.0;
  rp::Plant plant(conservative(), x);
  const double e0 = plant.energy_j();
  double max_drift = 0.0;
  for (int k = 0; k < 3000; ++k) {
    ASSERT_TRUE(plant.advance(1e-3, 0.0).ok);
    max_drift = std::max(max_drift, std::abs(plant.energy_j() - e0) / e0);
  }
  ASSERT_GE(plant.stats().impacts, 3);
  EXPECT_LT(max_drift, 1e-6);
}

namespace {

// Max over the periods of |delta rho| and delta * |delta angle| between the two models, over
// [0, duration] from x0 with torque u.
double model_difference_m(const rp::Params& base, const rp::State& x0, double u, double duration,
                          double* min_rho = nullptr) {
  rp::Params pc = base;
  pc.lateral_polar = 0.0;
  rp::Params pp = base;
  pp.lateral_polar = 1.0;
  rp::Plant c(pc, x0);
  rp::Plant p(pp, x0);
  double diff = 0.0;
  const int n = static_cast<int>(std::lround(duration / 1e-3));
  for (int k = 0; k < n; ++k) {
    EXPECT_TRUE(c.advance(1e-3, u).ok);
    EXPECT_TRUE(p.advance(1e-3, u).ok);
    const rp::State& a = c.state();
    const rp::State& b = p.state();
    diff = std::max(diff, std::abs(a[rp::kRho] - b[rp::kRho]));
    for (int i : {1, 2, 3}) diff = std::max(diff, 0.0195 * std::abs(a[i] - b[i]));
  }
  if (min_rho != nullptr) *min_rho = std::min(c.stats().min_rho_m, p.stats().min_rho_m);
  return diff;
}

}  // namespace

TEST(PlantCartesian, AgreesWithThePolarModelAwayFromTheAxis) {
  // Smooth whirl (2 s): both integrators at their default bounds; the convergence study
  // (docs/model.md section 6) gives ~2e-10 m for either at these bounds, so the two may differ
  // by about twice that.
  rp::State whirl;
  whirl << 0.010, 0.0, 0.0, 0.0, 0.01, 5.5, 0.3, 6.0;
  double min_rho = 0.0;
  const double d_whirl = model_difference_m(rp::Params{}, whirl, 4e-3, 2.0, &min_rho);
  ASSERT_GT(min_rho, 1e-3);
  EXPECT_LT(d_whirl, 1e-9) << d_whirl;
  // With impacts, friction and stick-slip at the shell (2 s of a whirl driven into contact).
  rp::State hit;
  hit << 0.018, 0.0, 0.0, 0.0, 0.05, 4.0, 0.0, 4.0;
  const double d_hit = model_difference_m(rp::Params{}, hit, 1.02e-2, 2.0, &min_rho);
  ASSERT_GT(min_rho, 5e-4);
  EXPECT_LT(d_hit, 2e-8) << d_hit;
  std::printf("cartesian vs polar over 2 s: whirl %.3g m, impacts %.3g m\n", d_whirl, d_hit);
  // Chord bending in both.
  rp::Params chord;
  chord.bending_chord = 1.0;
  EXPECT_LT(model_difference_m(chord, whirl, 4e-3, 2.0), 2e-9);
}

TEST(PlantCartesian, ChordBendingIsPeriodicAndEqualsThePapersToSecondOrder) {
  rp::Params chord;
  chord.bending_chord = 1.0;
  rp::Params paper;
  const double rho = 0.01;
  for (double phi : {0.3, 1.0, 2.5, -4.0}) {
    EXPECT_NEAR(rp::bending_terms(chord, rho, phi + 2 * std::numbers::pi).v_j,
                rp::bending_terms(chord, rho, phi).v_j, 1e-15);
  }
  // V_chord / V_paper = 1 - phi^2/12 + O(phi^4) (2nd-order agreement, 4th-order difference).
  for (double phi : {1e-1, 5e-2, 2.5e-2}) {
    const double r =
        rp::bending_terms(chord, rho, phi).v_j / rp::bending_terms(paper, rho, phi).v_j;
    EXPECT_NEAR((1.0 - r) / (phi * phi), 1.0 / 12.0, 1e-3);
  }
  // And one minimum per turn: V_chord > 0 for 0 < |phi| < 2 pi.
  for (double phi = 0.01; phi < 2 * std::numbers::pi - 0.01; phi += 0.01) {
    ASSERT_GT(rp::bending_terms(chord, rho, phi).v_j, 0.0);
  }
}
