// Fuzzy basis functions (paper (23)-(25), section IV rule base).
#pragma once

#include <array>
#include <span>
#include <vector>

#include "rigdrive/control/controller.hpp"

namespace rigdrive::control {

// Gaussian memberships, n per input, product inference over the four input pairs
// (x1,x3), (x2,x4), (x5,x7), (x6,x8): 4 * n^2 rules, normalised over all rules together so that
// the basis is a partition of unity everywhere (also far outside the ranges: evaluated in the log
// domain, so nothing underflows to 0/0).
class FuzzyBasis {
 public:
  static constexpr std::array<std::array<int, 2>, 4> kPairs{{{0, 2}, {1, 3}, {4, 6}, {5, 7}}};

  // sets_per_input >= 2; width_fraction: sigma as a fraction of the centre spacing.
  FuzzyBasis(const std::array<InputRange, 8>& ranges, int sets_per_input, double width_fraction);

  [[nodiscard]] int size() const noexcept { return 4 * n_ * n_; }
  [[nodiscard]] int sets() const noexcept { return n_; }
  [[nodiscard]] double centre(int input, int set) const noexcept {
    return centres_[static_cast<std::size_t>(input * n_ + set)];
  }
  [[nodiscard]] double sigma(int input) const noexcept {
    return sigma_[static_cast<std::size_t>(input)];
  }

  // Writes size() values into out (out.size() must be >= size()). Non-allocating. Returns false
  // if x is not finite (out then holds a uniform basis).
  // Each input's memberships follow from its nearest centre by a ladder of ratios (20 values
  // through one vectorised exp, Q and 1/Q from one reduction: vexp.hpp, AVX2 where the CPU has
  // it; the sets read in place from the ladder's run, not copied into set order), the normaliser is
  // the sum over the pairs of products of per-input sums, and each pair's n x n rules are one outer
  // product (docs/performance.md). No divisions; the 3- and 5-set bases are compiled for their
  // size.
  bool evaluate(const StateVec& x, std::span<double> out) const noexcept;
  // The implementation before the above (scalar exp per membership, the rules one by one, the
  // normaliser summed over all rules): kept as the reference the fast path is tested against
  // (equal within 1e-12 relative) and benchmarked beside.
  bool evaluate_reference(const StateVec& x, std::span<double> out) const noexcept;

 private:
  template <int kN>
  bool evaluate_sets(const StateVec& x, std::span<double> out) const noexcept;

  int n_;
  std::array<InputRange, 8> ranges_;
  std::vector<double> centres_;  // 8 x n
  std::array<double, 8> sigma_{};
  std::array<double, 8> spacing_{};
  // 1 / sigma, 1 / spacing, 1 / span and spacing / sigma^2 per input, for the fast path.
  std::array<double, 8> inv_sigma_{};
  std::array<double, 8> inv_spacing_{};
  std::array<double, 8> inv_span_{};
  std::array<double, 8> up_scale_{};
  // ladder_[i n + k] = exp(-(2k - 1) h^2 / (2 sigma^2)), k = 1..n-1: with Q = exp(d h / sigma^2)
  // (d the distance to the nearest centre), the membership of the set k steps up is the one of
  // the set k-1 steps up times Q ladder_[k] (down: 1/Q ladder_[k]).
  std::vector<double> ladder_;
  // centre_eps_[i n + a]: (stored centre - (min + a spacing)) / sigma^2, exactly; 0 for periodic
  // inputs (fuzzy.cpp).
  std::vector<double> centre_eps_;
  // centre_eps_pad_[i (3n - 2) + n - 1 + a] = centre_eps_[i n + a], 0 for a outside [0, n): read
  // at the offsets -(n-1)..n-1 from any nearest centre without a test.
  std::vector<double> centre_eps_pad_;
  std::array<bool, 8> exact_centres_{};  // every centre_eps_ of the input is 0
};

}  // namespace rigdrive::control
