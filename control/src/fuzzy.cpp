#include "rigdrive/control/fuzzy.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace rigdrive::control {

FuzzyBasis::FuzzyBasis(const std::array<InputRange, 8>& ranges, int sets_per_input,
                       double width_fraction)
    : n_(std::max(2, sets_per_input)), ranges_(ranges), centres_(static_cast<std::size_t>(8 * n_)) {
  for (int i = 0; i < 8; ++i) {
    const InputRange& r = ranges_[static_cast<std::size_t>(i)];
    const double span = r.max - r.min;
    // Periodic inputs: n centres over [min, max) so that min and max (the same angle) are not
    // counted twice; otherwise n centres from min to max inclusive.
    const double spacing = r.periodic ? span / n_ : span / (n_ - 1);
    for (int a = 0; a < n_; ++a) {
      centres_[static_cast<std::size_t>(i * n_ + a)] = r.min + spacing * a;
    }
    sigma_[static_cast<std::size_t>(i)] = std::max(width_fraction * spacing, 1e-12);
  }
}

bool FuzzyBasis::evaluate(const StateVec& x, std::span<double> out) const noexcept {
  const int n = n_;
  const int nrules = size();
  if (!x.allFinite() || static_cast<int>(out.size()) < nrules) {
    const int m = std::min(nrules, static_cast<int>(out.size()));
    for (int k = 0; k < m; ++k) out[static_cast<std::size_t>(k)] = 1.0 / nrules;
    return false;
  }
  constexpr int kMaxSets = 64;
  // Per-input memberships scaled so that the largest is 1 (log domain: no underflow to 0/0);
  // the scale factors are carried per pair as log offsets and applied once per group.
  std::array<double, 8 * kMaxSets> mu{};
  std::array<double, 8> log_max{};
  const int nn = std::min(n, kMaxSets);
  for (int i = 0; i < 8; ++i) {
    const InputRange& r = ranges_[static_cast<std::size_t>(i)];
    const double inv_s = 1.0 / sigma_[static_cast<std::size_t>(i)];
    const double span = r.max - r.min;
    double lmax = -std::numeric_limits<double>::infinity();
    for (int a = 0; a < nn; ++a) {
      double d = x(i) - centres_[static_cast<std::size_t>(i * n + a)];
      if (r.periodic) d = std::remainder(d, span);  // circular distance in [-span/2, span/2]
      const double l = -0.5 * (d * inv_s) * (d * inv_s);
      mu[static_cast<std::size_t>(i * kMaxSets + a)] = l;
      lmax = std::max(lmax, l);
    }
    log_max[static_cast<std::size_t>(i)] = lmax;
    for (int a = 0; a < nn; ++a) {
      double& v = mu[static_cast<std::size_t>(i * kMaxSets + a)];
      v = std::exp(v - lmax);
    }
  }
  std::array<double, 4> group_log{};
  double glmax = -std::numeric_limits<double>::infinity();
  for (int g = 0; g < 4; ++g) {
    group_log[static_cast<std::size_t>(g)] =
        log_max[static_cast<std::size_t>(kPairs[static_cast<std::size_t>(g)][0])] +
        log_max[static_cast<std::size_t>(kPairs[static_cast<std::size_t>(g)][1])];
    glmax = std::max(glmax, group_log[static_cast<std::size_t>(g)]);
  }
  double sum = 0.0;
  int k = 0;
  for (int g = 0; g < 4; ++g) {
    const auto& pr = kPairs[static_cast<std::size_t>(g)];
    const double scale = std::exp(group_log[static_cast<std::size_t>(g)] - glmax);
    const double* mi = &mu[static_cast<std::size_t>(pr[0] * kMaxSets)];
    const double* mj = &mu[static_cast<std::size_t>(pr[1] * kMaxSets)];
    for (int a = 0; a < nn; ++a) {
      const double wa = scale * mi[a];
      for (int b = 0; b < nn; ++b) {
        const double w = wa * mj[b];
        out[static_cast<std::size_t>(k++)] = w;
        sum += w;
      }
    }
  }
  // sum >= 1: the best rule of the best group has weight exactly 1.
  const double inv = 1.0 / sum;
  for (int j = 0; j < nrules; ++j) out[static_cast<std::size_t>(j)] *= inv;
  return true;
}

}  // namespace rigdrive::control
