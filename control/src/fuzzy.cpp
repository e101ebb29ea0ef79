#include "rigdrive/control/fuzzy.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "rigdrive/control/vexp.hpp"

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
    const auto u = static_cast<std::size_t>(i);
    sigma_[u] = std::max(width_fraction * spacing, 1e-12);
    spacing_[u] = spacing;
    inv_sigma_[u] = 1.0 / sigma_[u];
    inv_spacing_[u] = 1.0 / spacing;
    inv_span_[u] = 1.0 / span;
    up_scale_[u] = spacing / (sigma_[u] * sigma_[u]);
  }
  ladder_.assign(static_cast<std::size_t>(8 * n_), 0.0);
  for (int i = 0; i < 8; ++i) {
    const double hs = spacing_[static_cast<std::size_t>(i)] / sigma_[static_cast<std::size_t>(i)];
    for (int k = 1; k < n_; ++k)
      ladder_[static_cast<std::size_t>(i * n_ + k)] = std::exp(-(2.0 * k - 1.0) * hs * hs / 2.0);
  }
  // The stored centres are min + a spacing rounded; the ladder steps by exactly the spacing.
  // eps = centre - (min + a spacing), exactly (two-sum and fma), divided by sigma^2: the
  // membership of set a relative to set c is then the ladder's times exp(d (eps_a - eps_c)),
  // 1 + d (eps_a - eps_c) to 1e-24. Non-periodic inputs only: far outside the range d is large
  // and this ulp of a centre moves a membership by up to ~1e-12 relative; periodic inputs have
  // |d| <= spacing / 2.
  centre_eps_.assign(static_cast<std::size_t>(8 * n_), 0.0);
  for (int i = 0; i < 8; ++i) {
    const auto u = static_cast<std::size_t>(i);
    if (ranges_[u].periodic) continue;
    for (int a = 1; a < n_; ++a) {
      const double c = centres_[u * static_cast<std::size_t>(n_) + static_cast<std::size_t>(a)];
      const double m = -ranges_[u].min;
      const double s = c + m;  // two-sum: s + t = c - min exactly
      const double bb = s - c;
      const double t = (c - (s - bb)) + (m - bb);
      const double p = a * spacing_[u];  // p + q = a spacing exactly
      const double q = std::fma(a, spacing_[u], -p);
      centre_eps_[u * static_cast<std::size_t>(n_) + static_cast<std::size_t>(a)] =
          ((s - p) + (t - q)) * inv_sigma_[u] * inv_sigma_[u];
    }
  }
  // The same, indexed by the offset from the nearest centre (zero outside the sets); and which
  // inputs' centres are all exact (e.g. [-1, 1] in 4 steps of 0.5: no correction to apply).
  const auto w = static_cast<std::size_t>(3 * n_ - 2);
  centre_eps_pad_.assign(8 * w, 0.0);
  for (std::size_t i = 0; i < 8; ++i) {
    exact_centres_[i] = true;
    for (std::size_t a = 0; a < static_cast<std::size_t>(n_); ++a) {
      const double e = centre_eps_[i * static_cast<std::size_t>(n_) + a];
      centre_eps_pad_[i * w + static_cast<std::size_t>(n_ - 1) + a] = e;
      if (e != 0.0) exact_centres_[i] = false;
    }
  }
}

bool FuzzyBasis::evaluate_reference(const StateVec& x, std::span<double> out) const noexcept {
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

namespace {
constexpr int kMaxSets = 64;

// remainder(x, span) (the IEEE remainder, in [-span/2, span/2]) without the libm call: the
// quotient rounded with the 1.5 * 2^52 trick; the product's rounding (an ulp of x) is of the
// order of the rounding of x - centre that the distance has anyway.
// x rounded to an integer (half to even) for |x| < 2^51, inline (std::round is a libm call on
// the x86-64 baseline).
double round_small(double x) noexcept {
  constexpr double kRound = 0x1.8p52;
  return (x + kRound) - kRound;
}

double circular(double x, double span, double inv_span) noexcept {
  const double q = x * inv_span;
  if (!(std::abs(q) < 0x1p51)) return std::remainder(x, span);
  return x - round_small(q) * span;
}

// The nearest centre of one input and the distance to it (x - centre, circular when periodic).
// Divisions by the spacing and the span are products with their reciprocals: the quotient only
// picks the nearest centre (either one at a tie), the distance is x - centre as before.
struct Nearest {
  int set;
  double d;
};
[[gnu::always_inline]] inline Nearest nearest(double x, const InputRange& r, const double* centres,
                                              int n, double spacing, double inv_spacing,
                                              double inv_span) noexcept {
  if (r.periodic) {
    const double span = r.max - r.min;
    const double d0 = circular(x - centres[0], span, inv_span);  // in [-span/2, span/2]
    double m = round_small(d0 * inv_spacing);                    // |d0 / spacing| <= n / 2
    const double d = d0 - m * spacing;
    if (m < 0) m += n;
    const int set = std::clamp(static_cast<int>(m), 0, n - 1) % n;
    return {set, d};
  }
  const double q = (x - centres[0]) * inv_spacing;
  const int set = q <= 0.0 ? 0 : (q >= n - 1 ? n - 1 : static_cast<int>(round_small(q)));
  return {set, x - centres[set]};
}
}  // namespace

// The fast path with the number of sets known at compile time (kN > 0: every loop over the sets
// has a constant trip count, unrolled and vectorised) or not (kN = 0).
bool FuzzyBasis::evaluate(const StateVec& x, std::span<double> out) const noexcept {
  switch (n_) {
    case 3:
      return evaluate_sets<3>(x, out);
    case 5:  // the default rule base: 100 rules
      return evaluate_sets<5>(x, out);
    default:
      return evaluate_sets<0>(x, out);
  }
}

template <int kN>
bool FuzzyBasis::evaluate_sets(const StateVec& x, std::span<double> out) const noexcept {
  const int n = kN > 0 ? kN : std::min(n_, kMaxSets);
  const int nrules = size();
  if (!x.allFinite() || static_cast<int>(out.size()) < nrules || n != n_) {
    const int m = std::min(nrules, static_cast<int>(out.size()));
    for (int k = 0; k < m; ++k) out[static_cast<std::size_t>(k)] = 1.0 / nrules;
    return false;
  }
  // Per input: the nearest centre (membership 1 after the per-input shift), its log membership,
  // and Q = exp(d h / sigma^2), 1/Q = exp(-d h / sigma^2) for the ladder; the four group log
  // scales. One vectorised exp over these 20 values (Q and 1/Q from one reduction: vexp.hpp).
  std::array<Nearest, 8> near;  // every element written below (no zero fill: it was a rep stos)
  std::array<double, 8> log_max;
  std::array<double, 12> ex;  // Q per input, then the group scales
  std::array<double, 8> exn;  // 1/Q per input
  // Unrolled: log_max stays in registers for the group scales below (stored one by one and
  // reloaded as vectors, they waited for the stores to retire).
#pragma GCC unroll 8
  for (std::size_t i = 0; i < 8; ++i) {
    const double* c = &centres_[i * static_cast<std::size_t>(n)];
    near[i] = nearest(x(static_cast<Eigen::Index>(i)), ranges_[i], c, n, spacing_[i],
                      inv_spacing_[i], inv_span_[i]);
    const double z = near[i].d * inv_sigma_[i];
    log_max[i] = -0.5 * z * z;
    const double up = near[i].d * up_scale_[i];
    ex[i] = up;
  }
  // The group log scales in registers until they are final (stored one by one and reloaded as a
  // vector, they waited for the stores to retire).
  const double gl0 = log_max[0] + log_max[2], gl1 = log_max[1] + log_max[3];
  const double gl2 = log_max[4] + log_max[6], gl3 = log_max[5] + log_max[7];
  static_assert(kPairs[0] == std::array<int, 2>{0, 2} && kPairs[1] == std::array<int, 2>{1, 3} &&
                kPairs[2] == std::array<int, 2>{4, 6} && kPairs[3] == std::array<int, 2>{5, 7});
  const double glmax = std::max(std::max(gl0, gl1), std::max(gl2, gl3));
  ex[8] = gl0 - glmax;
  ex[9] = gl1 - glmax;
  ex[10] = gl2 - glmax;
  ex[11] = gl3 - glmax;
  exp_inplace_pm(ex, exn);          // exn[i] = exp(-ex[i]) for i < 8, then ex = exp(ex)
  std::array<const double*, 8> mp;  // mp[i][a]: the membership of input i in set a
  // What mp points into (declared here: the outer products below read it).
  constexpr std::size_t kStore = kN > 0 && kN % 2 == 1 ? 8 * 2 * kN : 8 * kMaxSets;
  std::array<double, kStore> store;
  std::array<double, 8> msum;
  if constexpr (kN > 0 && kN % 2 == 1) {
    // Memberships relative to the nearest centre's, walked up and down the ladder into a
    // per-input run laid out so that the n sets are n consecutive values from a pointer: no copy
    // into set order. Non-periodic: r0[k] (k = -(n-1)..n-1) is the set k steps from the nearest,
    // with the centre's rounding correction (its eps read from a table padded with zeros, so
    // offsets beyond the sets need no test; none where every centre is exact); the sets are
    // r0[-c..n-1-c]. Periodic (eps = 0): an odd n has (n-1)/2 sets each way around the circle,
    // at slots k and n-k of a table of n written twice, so the n sets from the nearest one on
    // are the table from slot n - c on.
    constexpr int kHalf = (kN - 1) / 2;
    constexpr auto kW = static_cast<std::size_t>(3 * kN - 2);
    for (std::size_t i = 0; i < 8; ++i) {
      double* run = &store[i * 2 * kN];
      const double* lad = &ladder_[i * kN];
      const int c = near[i].set;
      const double q = ex[i], qi = exn[i];
      double vu = 1.0, vd = 1.0;
      if (ranges_[i].periodic) {
        run[0] = 1.0;
        run[kN] = 1.0;
        for (int k = 1; k <= kHalf; ++k) {
          vu *= q * lad[k];
          vd *= qi * lad[k];
          run[k] = vu;
          run[kN + k] = vu;
          run[kN - k] = vd;
          run[2 * kN - k] = vd;
        }
        mp[i] = run + kN - c;
      } else if (exact_centres_[i]) {
        // Every eps is 0: the correction below is exactly 1 (d is finite).
        double* r0 = run + kN - 1;
        r0[0] = 1.0;
        for (int k = 1; k < kN; ++k) {
          vu *= q * lad[k];
          vd *= qi * lad[k];
          r0[k] = vu;
          r0[-k] = vd;
        }
        mp[i] = r0 - c;
      } else {
        const double* eps = &centre_eps_pad_[i * kW + kN - 1 + static_cast<std::size_t>(c)];
        const double d = near[i].d, eps_c = eps[0];
        double* r0 = run + kN - 1;
        r0[0] = 1.0;
        for (int k = 1; k < kN; ++k) {
          vu *= q * lad[k];
          vd *= qi * lad[k];
          r0[k] = vu * (1.0 + d * (eps[k] - eps_c));
          r0[-k] = vd * (1.0 + d * (eps[-k] - eps_c));
        }
        mp[i] = r0 - c;
      }
      double acc = 0.0;
      for (int a = 0; a < kN; ++a) acc += mp[i][a];
      msum[i] = acc;
    }
  } else {
    // Memberships relative to the nearest centre's, walked up and down the ladder (periodic
    // inputs: around the circle, floor((n-1)/2) steps one way and the rest the other). Both walks
    // go all n - 1 steps (fixed trip counts, no branch on the state), into r[n-1+m] for the set m
    // steps from the nearest; the n sets the input has are then one contiguous run of r, copied
    // (rotated when the circle wraps) into set order.
    std::array<double, 2 * kMaxSets> r;
    double* r0 = &r[static_cast<std::size_t>(n - 1)];
    r0[0] = 1.0;
    for (std::size_t i = 0; i < 8; ++i) {
      double* m = &store[i * static_cast<std::size_t>(n)];
      const double* lad = &ladder_[i * static_cast<std::size_t>(n)];
      const int c = near[i].set;
      int downs = c;
      if (ranges_[i].periodic) downs = n - 1 - (near[i].d >= 0.0 ? n / 2 : (n - 1) / 2);
      double vu = 1.0, vd = 1.0;
      for (int k = 1; k < n; ++k) {
        vu *= ex[i] * lad[k];
        vd *= exn[i] * lad[k];
        r0[k] = vu;
        r0[-k] = vd;
      }
      // r[n-1-downs+j] is the membership of set (c - downs + j) mod n, j = 0..n-1.
      const double* run = r0 - downs;
      const int first = c - downs < 0 ? c - downs + n : c - downs;  // 0 unless periodic
      const double* eps = &centre_eps_[i * static_cast<std::size_t>(n)];
      const double d = near[i].d, eps_c = eps[c];
      double acc = 0.0;
      for (int a = 0; a < n; ++a) {
        const int j = a - first < 0 ? a - first + n : a - first;
        const double v = run[j] * (1.0 + d * (eps[a] - eps_c));
        m[a] = v;
        acc += v;
      }
      msum[i] = acc;
      mp[i] = m;
    }
  }
  const double* scale = &ex[8];
  // Normaliser: sum over the pairs of scale * (sum of the first input's memberships) * (sum of
  // the second's); >= 1 (the best rule of the best group has weight exactly 1).
  double sum = 0.0;
  for (std::size_t g = 0; g < 4; ++g)
    sum += scale[g] * msum[static_cast<std::size_t>(kPairs[g][0])] *
           msum[static_cast<std::size_t>(kPairs[g][1])];
  const double inv = 1.0 / sum;
  // Rule (a, b) of pair g at g n^2 + a n + b: the outer product of (scale mi) and mj.
  double* w = out.data();
  if constexpr (kN > 0) {
    for (std::size_t g = 0; g < 4; ++g) {
      const double* mi = mp[static_cast<std::size_t>(kPairs[g][0])];
      const double* mj = mp[static_cast<std::size_t>(kPairs[g][1])];
      const double sg = scale[g] * inv;
      std::array<double, kN> bj;
#pragma GCC unroll 8
      for (int b = 0; b < kN; ++b) {
        bj[static_cast<std::size_t>(b)] = mj[b];
      }
#pragma GCC unroll 8
      for (int a = 0; a < kN; ++a) {
        const double wa = sg * mi[a];
        for (int b = 0; b < kN; ++b) *w++ = wa * bj[static_cast<std::size_t>(b)];
      }
    }
    return true;
  }
  for (std::size_t g = 0; g < 4; ++g) {
    const double* mi = mp[static_cast<std::size_t>(kPairs[g][0])];
    const double* mj = mp[static_cast<std::size_t>(kPairs[g][1])];
    const double sg = scale[g] * inv;
    for (int a = 0; a < n; ++a) {
      const double wa = sg * mi[a];
      for (int b = 0; b < n; ++b) *w++ = wa * mj[b];
    }
  }
  return true;
}

}  // namespace rigdrive::control
