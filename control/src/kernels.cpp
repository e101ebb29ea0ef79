#include "rigdrive/control/kernels.hpp"

#include <cstdint>
#include <cstring>

namespace rigdrive::control {

namespace {
using V2d = double __attribute__((vector_size(16)));

V2d load(const double* p) noexcept {
  V2d v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
void store(double* p, V2d v) noexcept {
  std::memcpy(p, &v, sizeof v);
}
double hsum(V2d v) noexcept {
  return v[0] + v[1];
}
}  // namespace

void dot_columns(std::span<const double> xi, const double* tf, const double* tg,
                 std::array<double, 4>& f, std::array<double, 4>& g) noexcept {
  const std::size_t n = xi.size();
  const double* x = xi.data();
  // Eight independent accumulators, named so that they live in registers.
  const double *f0 = tf, *f1 = tf + n, *f2 = tf + 2 * n, *f3 = tf + 3 * n;
  const double *g0 = tg, *g1 = tg + n, *g2 = tg + 2 * n, *g3 = tg + 3 * n;
  V2d af0 = {}, af1 = {}, af2 = {}, af3 = {}, ag0 = {}, ag1 = {}, ag2 = {}, ag3 = {};
  std::size_t k = 0;
  for (; k + 2 <= n; k += 2) {
    const V2d xv = load(x + k);
    af0 += xv * load(f0 + k);
    af1 += xv * load(f1 + k);
    af2 += xv * load(f2 + k);
    af3 += xv * load(f3 + k);
    ag0 += xv * load(g0 + k);
    ag1 += xv * load(g1 + k);
    ag2 += xv * load(g2 + k);
    ag3 += xv * load(g3 + k);
  }
  f = {hsum(af0), hsum(af1), hsum(af2), hsum(af3)};
  g = {hsum(ag0), hsum(ag1), hsum(ag2), hsum(ag3)};
  if (k < n) {
    for (std::size_t j = 0; j < 4; ++j) {
      f[j] += x[k] * tf[j * n + k];
      g[j] += x[k] * tg[j * n + k];
    }
  }
}

double update_column(std::span<double> col, std::span<const double> xi, double keep,
                     double c) noexcept {
  const std::size_t n = col.size();
  double* t = col.data();
  const double* x = xi.data();
  const V2d cv{c, c};
  const V2d kv{keep, keep};
  V2d sq = {};
  std::size_t k = 0;
  if (keep == 1.0) {
    for (; k + 2 <= n; k += 2) {
      const V2d v = load(t + k) + cv * load(x + k);
      store(t + k, v);
      sq += v * v;
    }
  } else {
    for (; k + 2 <= n; k += 2) {
      const V2d v = kv * load(t + k) + cv * load(x + k);
      store(t + k, v);
      sq += v * v;
    }
  }
  double s = hsum(sq);
  for (; k < n; ++k) {
    t[k] = keep * t[k] + c * x[k];
    s += t[k] * t[k];
  }
  return s;
}

}  // namespace rigdrive::control
