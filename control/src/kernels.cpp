#include "rigdrive/control/kernels.hpp"

#include <cstdint>
#include <cstring>

#include "cpu_dispatch.hpp"

#if RIGDRIVE_KERNEL_DISPATCH
#include <immintrin.h>
#endif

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

namespace isa {

void dot_columns_baseline(std::span<const double> xi, const double* tf, const double* tg,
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

double update_column_baseline(std::span<double> col, std::span<const double> xi, double keep,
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

#if RIGDRIVE_KERNEL_DISPATCH

namespace {
RIGDRIVE_TARGET_AVX2_FMA inline double hsum4(__m256d v) noexcept {
  const __m128d s = _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd(v, 1));
  return _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)));
}
// t[0..3] = keep t + c x (keep = 1: t + c x), as a product and a sum; s += t t, fused.
template <bool kScaled>
RIGDRIVE_TARGET_AVX2_FMA inline void update4(double* t, const double* x, __m256d kv, __m256d cv,
                                             __m256d& s) noexcept {
  const __m256d tv = _mm256_loadu_pd(t);
  const __m256d v =
      _mm256_add_pd(kScaled ? _mm256_mul_pd(kv, tv) : tv, _mm256_mul_pd(cv, _mm256_loadu_pd(x)));
  _mm256_storeu_pd(t, v);
  s = _mm256_fmadd_pd(v, v, s);
}
}  // namespace

// Four lanes, eight fused multiply-add chains (one per output).
RIGDRIVE_TARGET_AVX2_FMA void dot_columns_avx2(std::span<const double> xi, const double* tf,
                                               const double* tg, std::array<double, 4>& f,
                                               std::array<double, 4>& g) noexcept {
  const std::size_t n = xi.size();
  const double* x = xi.data();
  const double *f0 = tf, *f1 = tf + n, *f2 = tf + 2 * n, *f3 = tf + 3 * n;
  const double *g0 = tg, *g1 = tg + n, *g2 = tg + 2 * n, *g3 = tg + 3 * n;
  __m256d af0 = _mm256_setzero_pd(), af1 = af0, af2 = af0, af3 = af0;
  __m256d ag0 = af0, ag1 = af0, ag2 = af0, ag3 = af0;
  std::size_t k = 0;
  for (; k + 4 <= n; k += 4) {
    const __m256d xv = _mm256_loadu_pd(x + k);
    af0 = _mm256_fmadd_pd(xv, _mm256_loadu_pd(f0 + k), af0);
    af1 = _mm256_fmadd_pd(xv, _mm256_loadu_pd(f1 + k), af1);
    af2 = _mm256_fmadd_pd(xv, _mm256_loadu_pd(f2 + k), af2);
    af3 = _mm256_fmadd_pd(xv, _mm256_loadu_pd(f3 + k), af3);
    ag0 = _mm256_fmadd_pd(xv, _mm256_loadu_pd(g0 + k), ag0);
    ag1 = _mm256_fmadd_pd(xv, _mm256_loadu_pd(g1 + k), ag1);
    ag2 = _mm256_fmadd_pd(xv, _mm256_loadu_pd(g2 + k), ag2);
    ag3 = _mm256_fmadd_pd(xv, _mm256_loadu_pd(g3 + k), ag3);
  }
  f = {hsum4(af0), hsum4(af1), hsum4(af2), hsum4(af3)};
  g = {hsum4(ag0), hsum4(ag1), hsum4(ag2), hsum4(ag3)};
  for (; k < n; ++k) {
    for (std::size_t j = 0; j < 4; ++j) {
      f[j] += x[k] * tf[j * n + k];
      g[j] += x[k] * tg[j * n + k];
    }
  }
}

// Four lanes; the element update is a product and a sum as written (-ffp-contract=off), the
// squared norm four fused multiply-add chains.
RIGDRIVE_TARGET_AVX2_FMA double update_column_avx2(std::span<double> col,
                                                   std::span<const double> xi, double keep,
                                                   double c) noexcept {
  const std::size_t n = col.size();
  double* t = col.data();
  const double* x = xi.data();
  const __m256d cv = _mm256_set1_pd(c);
  const __m256d kv = _mm256_set1_pd(keep);
  __m256d s0 = _mm256_setzero_pd(), s1 = s0, s2 = s0, s3 = s0;
  std::size_t k = 0;
  if (keep == 1.0) {
    for (; k + 16 <= n; k += 16) {
      update4<false>(t + k, x + k, kv, cv, s0);
      update4<false>(t + k + 4, x + k + 4, kv, cv, s1);
      update4<false>(t + k + 8, x + k + 8, kv, cv, s2);
      update4<false>(t + k + 12, x + k + 12, kv, cv, s3);
    }
    for (; k + 4 <= n; k += 4) update4<false>(t + k, x + k, kv, cv, s0);
  } else {
    for (; k + 16 <= n; k += 16) {
      update4<true>(t + k, x + k, kv, cv, s0);
      update4<true>(t + k + 4, x + k + 4, kv, cv, s1);
      update4<true>(t + k + 8, x + k + 8, kv, cv, s2);
      update4<true>(t + k + 12, x + k + 12, kv, cv, s3);
    }
    for (; k + 4 <= n; k += 4) update4<true>(t + k, x + k, kv, cv, s0);
  }
  double s = hsum4(_mm256_add_pd(_mm256_add_pd(s0, s1), _mm256_add_pd(s2, s3)));
  for (; k < n; ++k) {
    t[k] = keep * t[k] + c * x[k];
    s += t[k] * t[k];
  }
  return s;
}

bool avx2_fma() noexcept {
  return detail::cpu_has_avx2_fma();
}

#else  // no AVX2 versions on this target: the baseline ones under both names

void dot_columns_avx2(std::span<const double> xi, const double* tf, const double* tg,
                      std::array<double, 4>& f, std::array<double, 4>& g) noexcept {
  dot_columns_baseline(xi, tf, tg, f, g);
}
double update_column_avx2(std::span<double> col, std::span<const double> xi, double keep,
                          double c) noexcept {
  return update_column_baseline(col, xi, keep, c);
}
bool avx2_fma() noexcept {
  return false;
}

#endif

}  // namespace isa

#if RIGDRIVE_KERNEL_DISPATCH

using DotColumnsFn = decltype(&isa::dot_columns_baseline);
using UpdateColumnFn = decltype(&isa::update_column_baseline);

extern "C" {
RIGDRIVE_IFUNC_RESOLVER DotColumnsFn rigdrive_resolve_dot_columns() noexcept {
  return detail::cpu_has_avx2_fma() ? &isa::dot_columns_avx2 : &isa::dot_columns_baseline;
}
RIGDRIVE_IFUNC_RESOLVER UpdateColumnFn rigdrive_resolve_update_column() noexcept {
  return detail::cpu_has_avx2_fma() ? &isa::update_column_avx2 : &isa::update_column_baseline;
}
}

__attribute__((ifunc("rigdrive_resolve_dot_columns"))) void dot_columns(
    std::span<const double> xi, const double* tf, const double* tg, std::array<double, 4>& f,
    std::array<double, 4>& g) noexcept;
__attribute__((ifunc("rigdrive_resolve_update_column"))) double update_column(
    std::span<double> col, std::span<const double> xi, double keep, double c) noexcept;

#else

void dot_columns(std::span<const double> xi, const double* tf, const double* tg,
                 std::array<double, 4>& f, std::array<double, 4>& g) noexcept {
  isa::dot_columns_baseline(xi, tf, tg, f, g);
}
double update_column(std::span<double> col, std::span<const double> xi, double keep,
                     double c) noexcept {
  return isa::update_column_baseline(col, xi, keep, c);
}

#endif

}  // namespace rigdrive::control
