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
  bool evaluate(const StateVec& x, std::span<double> out) const noexcept;

 private:
  int n_;
  std::array<InputRange, 8> ranges_;
  std::vector<double> centres_;  // 8 x n
  std::array<double, 8> sigma_{};
};

}  // namespace rigdrive::control
