// exp() over an array, two lanes at a time (GCC/Clang vector extensions: SSE2 on the x86-64
// baseline, NEON on aarch64, scalar code elsewhere) or, on an x86-64 CPU with AVX2 and FMA, four
// (bound once by the dynamic loader, like the kernels in kernels.hpp). Cephes' rational
// approximation after reduction by ln 2 (Cody-Waite, two-part ln 2): within 2 ulp of std::exp on
// [-708.39, 709.43] (tested). Below -708.39 the result is 0 (std::exp gives a subnormal there,
// < 2.3e-308), above 709.43 +inf (std::exp overflows at 709.78).
#pragma once

#include <span>

namespace rigdrive::control {

// v[i] = exp(v[i]) for every element; no allocation, no errno, NaN stays NaN.
void exp_inplace(std::span<double> v) noexcept;

// neg[i] = exp(-v[i]) for i < neg.size() (<= v.size()), then v[i] = exp(v[i]) for every i: bit for
// bit what exp_inplace gives on -v and v, with one range reduction and one pair of polynomials
// for both values of a pair (the fuzzy basis' ladder ratios Q and 1/Q). No allocation.
void exp_inplace_pm(std::span<double> v, std::span<double> neg) noexcept;

// Each version by name, for the tests; isa::avx2_fma() (kernels.hpp) says which one runs.
namespace isa {
void exp_inplace_baseline(std::span<double> v) noexcept;
void exp_inplace_avx2(std::span<double> v) noexcept;  // only where isa::avx2_fma()
void exp_inplace_pm_baseline(std::span<double> v, std::span<double> neg) noexcept;
void exp_inplace_pm_avx2(std::span<double> v, std::span<double> neg) noexcept;  // the same
}  // namespace isa

}  // namespace rigdrive::control
