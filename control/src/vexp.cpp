#include "rigdrive/control/vexp.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "cpu_dispatch.hpp"

#if RIGDRIVE_KERNEL_DISPATCH
#include <immintrin.h>
#endif

namespace rigdrive::control {

namespace {

using V2d = double __attribute__((vector_size(16)));
using V2l = int64_t __attribute__((vector_size(16)));

constexpr double kLog2e = 1.4426950408889634073599;
constexpr double kLn2Hi = 6.93145751953125e-1;  // few mantissa bits: k * kLn2Hi is exact
constexpr double kLn2Lo = 1.42860682030941723212e-6;
constexpr double kRound = 6755399441055744.0;  // 1.5 * 2^52: x + kRound rounds x to an integer
constexpr double kMin = -708.3964185322641;    // exp(kMin) = 2^-1022, the smallest normal
constexpr double kMax = 709.43;                // beyond, k = 1024 would overflow the exponent field

// Cephes exp: exp(r) = 1 + 2 r P(r^2) / (Q(r^2) - r P(r^2)) for |r| <= ln(2) / 2.
constexpr double kP0 = 1.26177193074810590878e-4;
constexpr double kP1 = 3.02994407707441961300e-2;
constexpr double kP2 = 9.99999999999999999910e-1;
constexpr double kQ0 = 3.00198505138664455042e-6;
constexpr double kQ1 = 2.52448340349684104192e-3;
constexpr double kQ2 = 2.27265548208155028766e-1;
constexpr double kQ3 = 2.00000000000000000009e0;

V2d splat(double d) noexcept {
  return V2d{d, d};
}

int64_t bits_of(double d) noexcept {
  int64_t b = 0;
  std::memcpy(&b, &d, sizeof d);
  return b;
}

[[gnu::always_inline]] inline V2d exp2(V2d x) noexcept {
  const V2l below = x < splat(kMin);  // exp(x) flushed to 0
  const V2l above = x > splat(kMax);  // exp(x) taken as +inf
  x = below ? splat(kMin) : x;
  x = above ? splat(0.0) : x;
  const V2d t = x * splat(kLog2e) + splat(kRound);
  const V2d k = t - splat(kRound);  // round(x / ln 2)
  const V2d r = (x - k * splat(kLn2Hi)) - k * splat(kLn2Lo);
  const V2d rr = r * r;
  const V2d px = r * ((splat(kP0) * rr + splat(kP1)) * rr + splat(kP2));
  const V2d qx = ((splat(kQ0) * rr + splat(kQ1)) * rr + splat(kQ2)) * rr + splat(kQ3);
  const V2d e = splat(1.0) + splat(2.0) * px / (qx - px);
  // 2^k: the integer k sits in the low mantissa bits of t; shift it into the exponent field.
  V2l t_bits;
  std::memcpy(&t_bits, &t, sizeof t);
  const int64_t round_bits = bits_of(kRound);
  const V2l scale_bits = ((t_bits - V2l{round_bits, round_bits}) + 1023) << 52;
  V2d scale;
  std::memcpy(&scale, &scale_bits, sizeof scale);
  const V2d out = e * scale;
  const V2d zero_or_inf = above ? splat(HUGE_VAL) : splat(0.0);
  return (below | above) ? zero_or_inf : out;
}

// |x| <= kSym: neither x nor -x reaches exp2's edges, and every step of exp2 on -x is the negation
// of the same step on x (round half to even, the reduction and the odd numerator are symmetric):
// exp(-x) follows from x's reduction and polynomials, bit for bit what exp2(-x) gives.
constexpr double kSym = -kMin;

// exp2(x) and, in neg, exp2(-x), bit for bit; one reduction and one pair of polynomials for
// both where every lane has |x| <= kSym, else two calls of exp2.
[[gnu::always_inline]] inline V2d exp2_pm(V2d x, V2d& neg) noexcept {
  const V2l inside = (x <= splat(kSym)) & (x >= splat(-kSym));  // false for NaN
  if (!(inside[0] & inside[1])) {
    neg = exp2(-x);
    return exp2(x);
  }
  const V2d t = x * splat(kLog2e) + splat(kRound);
  const V2d k = t - splat(kRound);
  const V2d r = (x - k * splat(kLn2Hi)) - k * splat(kLn2Lo);
  const V2d rr = r * r;
  const V2d px = r * ((splat(kP0) * rr + splat(kP1)) * rr + splat(kP2));
  const V2d qx = ((splat(kQ0) * rr + splat(kQ1)) * rr + splat(kQ2)) * rr + splat(kQ3);
  const V2d pxn = -px;
  const V2d e = splat(1.0) + splat(2.0) * px / (qx - px);
  const V2d en = splat(1.0) + splat(2.0) * pxn / (qx - pxn);
  V2l t_bits;
  std::memcpy(&t_bits, &t, sizeof t);
  const int64_t round_bits = bits_of(kRound);
  const V2l kk = t_bits - V2l{round_bits, round_bits};
  const V2l scale_bits = (kk + 1023) << 52;
  const V2l scale_bits_n = (1023 - kk) << 52;
  V2d scale, scale_n;
  std::memcpy(&scale, &scale_bits, sizeof scale);
  std::memcpy(&scale_n, &scale_bits_n, sizeof scale_n);
  neg = en * scale_n;
  return e * scale;
}

#if RIGDRIVE_KERNEL_DISPATCH
RIGDRIVE_TARGET_AVX2_FMA inline __m256d set4(double d) noexcept {
  return _mm256_set1_pd(d);
}

// exp2 above, four lanes; the polynomials and the reduction by ln 2 in fused multiply-adds.
RIGDRIVE_TARGET_AVX2_FMA inline __m256d exp4(__m256d x) noexcept {
  const __m256d below = _mm256_cmp_pd(x, set4(kMin), _CMP_LT_OQ);
  const __m256d above = _mm256_cmp_pd(x, set4(kMax), _CMP_GT_OQ);
  x = _mm256_blendv_pd(x, set4(kMin), below);
  x = _mm256_blendv_pd(x, set4(0.0), above);
  const __m256d t = _mm256_fmadd_pd(x, set4(kLog2e), set4(kRound));
  const __m256d k = _mm256_sub_pd(t, set4(kRound));
  const __m256d r = _mm256_fnmadd_pd(k, set4(kLn2Lo), _mm256_fnmadd_pd(k, set4(kLn2Hi), x));
  const __m256d rr = _mm256_mul_pd(r, r);
  const __m256d px =
      _mm256_mul_pd(r, _mm256_fmadd_pd(_mm256_fmadd_pd(set4(kP0), rr, set4(kP1)), rr, set4(kP2)));
  const __m256d qx = _mm256_fmadd_pd(
      _mm256_fmadd_pd(_mm256_fmadd_pd(set4(kQ0), rr, set4(kQ1)), rr, set4(kQ2)), rr, set4(kQ3));
  const __m256d e =
      _mm256_add_pd(set4(1.0), _mm256_div_pd(_mm256_mul_pd(set4(2.0), px), _mm256_sub_pd(qx, px)));
  const __m256i k_bits =
      _mm256_sub_epi64(_mm256_castpd_si256(t), _mm256_set1_epi64x(bits_of(kRound)));
  const __m256i scale_bits =
      _mm256_slli_epi64(_mm256_add_epi64(k_bits, _mm256_set1_epi64x(1023)), 52);
  const __m256d out = _mm256_mul_pd(e, _mm256_castsi256_pd(scale_bits));
  const __m256d zero_or_inf = _mm256_blendv_pd(set4(0.0), set4(HUGE_VAL), above);
  return _mm256_blendv_pd(out, zero_or_inf, _mm256_or_pd(below, above));
}

// exp4(x) and, in neg, exp4(-x), bit for bit (as exp2_pm).
RIGDRIVE_TARGET_AVX2_FMA inline __m256d exp4_pm(__m256d x, __m256d& neg) noexcept {
  const __m256d ax = _mm256_andnot_pd(set4(-0.0), x);
  if (_mm256_movemask_pd(_mm256_cmp_pd(ax, set4(kSym), _CMP_LE_OQ)) != 0xF) {  // NaN: not LE
    neg = exp4(_mm256_xor_pd(x, set4(-0.0)));
    return exp4(x);
  }
  const __m256d t = _mm256_fmadd_pd(x, set4(kLog2e), set4(kRound));
  const __m256d k = _mm256_sub_pd(t, set4(kRound));
  const __m256d r = _mm256_fnmadd_pd(k, set4(kLn2Lo), _mm256_fnmadd_pd(k, set4(kLn2Hi), x));
  const __m256d rr = _mm256_mul_pd(r, r);
  const __m256d px =
      _mm256_mul_pd(r, _mm256_fmadd_pd(_mm256_fmadd_pd(set4(kP0), rr, set4(kP1)), rr, set4(kP2)));
  const __m256d qx = _mm256_fmadd_pd(
      _mm256_fmadd_pd(_mm256_fmadd_pd(set4(kQ0), rr, set4(kQ1)), rr, set4(kQ2)), rr, set4(kQ3));
  const __m256d pxn = _mm256_xor_pd(px, set4(-0.0));
  const __m256d e =
      _mm256_add_pd(set4(1.0), _mm256_div_pd(_mm256_mul_pd(set4(2.0), px), _mm256_sub_pd(qx, px)));
  const __m256d en = _mm256_add_pd(
      set4(1.0), _mm256_div_pd(_mm256_mul_pd(set4(2.0), pxn), _mm256_sub_pd(qx, pxn)));
  const __m256i k_bits =
      _mm256_sub_epi64(_mm256_castpd_si256(t), _mm256_set1_epi64x(bits_of(kRound)));
  const __m256i scale_bits =
      _mm256_slli_epi64(_mm256_add_epi64(k_bits, _mm256_set1_epi64x(1023)), 52);
  const __m256i scale_bits_n =
      _mm256_slli_epi64(_mm256_sub_epi64(_mm256_set1_epi64x(1023), k_bits), 52);
  neg = _mm256_mul_pd(en, _mm256_castsi256_pd(scale_bits_n));
  return _mm256_mul_pd(e, _mm256_castsi256_pd(scale_bits));
}
#endif

}  // namespace

namespace isa {

void exp_inplace_baseline(std::span<double> v) noexcept {
  std::size_t i = 0;
  // Four independent pairs per iteration: the approximation is a chain of dependent operations
  // (and a division), so interleaving them keeps the vector units busy.
  for (; i + 8 <= v.size(); i += 8) {
    V2d x[4];
    std::memcpy(x, &v[i], sizeof x);
    for (V2d& xx : x) xx = exp2(xx);
    std::memcpy(&v[i], x, sizeof x);
  }
  for (; i + 2 <= v.size(); i += 2) {
    V2d x;
    std::memcpy(&x, &v[i], sizeof x);
    x = exp2(x);
    std::memcpy(&v[i], &x, sizeof x);
  }
  if (i < v.size()) {
    V2d x{v[i], 0.0};
    x = exp2(x);
    v[i] = x[0];
  }
}

void exp_inplace_pm_baseline(std::span<double> v, std::span<double> neg) noexcept {
  const std::size_t m = std::min(neg.size(), v.size());
  std::size_t i = 0;
  for (; i + 2 <= m; i += 2) {
    V2d x, xn;
    std::memcpy(&x, &v[i], sizeof x);
    x = exp2_pm(x, xn);
    std::memcpy(&v[i], &x, sizeof x);
    std::memcpy(&neg[i], &xn, sizeof xn);
  }
  if (i < m) {
    V2d x{v[i], 0.0}, xn;
    x = exp2_pm(x, xn);
    v[i] = x[0];
    neg[i] = xn[0];
    ++i;
  }
  exp_inplace_baseline(v.subspan(i));
}

#if RIGDRIVE_KERNEL_DISPATCH

// Four independent vectors of four per iteration, then one vector at a time; the last 1-3
// values through a zero-padded vector.
// Four values loaded one by one: they were usually just stored one by one (the basis writes
// them so), and a vector load of them would wait for those stores to retire.
RIGDRIVE_TARGET_AVX2_FMA inline __m256d load4(const double* p) noexcept {
  return _mm256_setr_pd(p[0], p[1], p[2], p[3]);
}

RIGDRIVE_TARGET_AVX2_FMA void exp_inplace_avx2(std::span<double> v) noexcept {
  double* p = v.data();
  const std::size_t n = v.size();
  std::size_t i = 0;
  for (; i + 16 <= n; i += 16) {
    const __m256d e0 = exp4(load4(p + i));
    const __m256d e1 = exp4(load4(p + i + 4));
    const __m256d e2 = exp4(load4(p + i + 8));
    const __m256d e3 = exp4(load4(p + i + 12));
    _mm256_storeu_pd(p + i, e0);
    _mm256_storeu_pd(p + i + 4, e1);
    _mm256_storeu_pd(p + i + 8, e2);
    _mm256_storeu_pd(p + i + 12, e3);
  }
  for (; i + 4 <= n; i += 4) _mm256_storeu_pd(p + i, exp4(load4(p + i)));
  if (i < n) {
    double tail[4] = {0.0, 0.0, 0.0, 0.0};
    std::memcpy(tail, p + i, (n - i) * sizeof(double));
    _mm256_storeu_pd(tail, exp4(_mm256_loadu_pd(tail)));
    std::memcpy(p + i, tail, (n - i) * sizeof(double));
  }
}

RIGDRIVE_TARGET_AVX2_FMA void exp_inplace_pm_avx2(std::span<double> v,
                                                  std::span<double> neg) noexcept {
  double* p = v.data();
  double* q = neg.data();
  const std::size_t m = std::min(neg.size(), v.size());
  std::size_t i = 0;
  for (; i + 4 <= m; i += 4) {
    __m256d xn;
    _mm256_storeu_pd(p + i, exp4_pm(load4(p + i), xn));
    _mm256_storeu_pd(q + i, xn);
  }
  if (i < m) {
    double tail[4] = {0.0, 0.0, 0.0, 0.0}, tail_n[4];
    std::memcpy(tail, p + i, (m - i) * sizeof(double));
    __m256d xn;
    _mm256_storeu_pd(tail, exp4_pm(_mm256_loadu_pd(tail), xn));
    _mm256_storeu_pd(tail_n, xn);
    std::memcpy(p + i, tail, (m - i) * sizeof(double));
    std::memcpy(q + i, tail_n, (m - i) * sizeof(double));
    i = m;
  }
  exp_inplace_avx2(v.subspan(i));
}

#else

void exp_inplace_avx2(std::span<double> v) noexcept {
  exp_inplace_baseline(v);
}

void exp_inplace_pm_avx2(std::span<double> v, std::span<double> neg) noexcept {
  exp_inplace_pm_baseline(v, neg);
}

#endif

}  // namespace isa

#if RIGDRIVE_KERNEL_DISPATCH

using ExpInplaceFn = decltype(&isa::exp_inplace_baseline);

extern "C" {
RIGDRIVE_IFUNC_RESOLVER ExpInplaceFn rigdrive_resolve_exp_inplace() noexcept {
  return detail::cpu_has_avx2_fma() ? &isa::exp_inplace_avx2 : &isa::exp_inplace_baseline;
}
}

__attribute__((ifunc("rigdrive_resolve_exp_inplace"))) void exp_inplace(
    std::span<double> v) noexcept;

using ExpInplacePmFn = decltype(&isa::exp_inplace_pm_baseline);

extern "C" {
RIGDRIVE_IFUNC_RESOLVER ExpInplacePmFn rigdrive_resolve_exp_inplace_pm() noexcept {
  return detail::cpu_has_avx2_fma() ? &isa::exp_inplace_pm_avx2 : &isa::exp_inplace_pm_baseline;
}
}

__attribute__((ifunc("rigdrive_resolve_exp_inplace_pm"))) void exp_inplace_pm(
    std::span<double> v, std::span<double> neg) noexcept;

#else

void exp_inplace(std::span<double> v) noexcept {
  isa::exp_inplace_baseline(v);
}

void exp_inplace_pm(std::span<double> v, std::span<double> neg) noexcept {
  isa::exp_inplace_pm_baseline(v, neg);
}

#endif

}  // namespace rigdrive::control
