// The inner loops of the fuzzy H-infinity step. Pure functions over plain arrays; no allocation.
// Two versions of each: the build's baseline (GCC/Clang vector extensions, two lanes: SSE2 on
// x86-64) and, on x86-64, an AVX2 + FMA one (four lanes, fused multiply-adds in the sums); the
// public functions are bound to the one this CPU runs once, by the dynamic loader (an ifunc:
// control/src/cpu_dispatch.hpp, docs/performance.md). They sum in a different order than a plain
// loop (lanes, several accumulators, fused rounding), so sums agree with one to rounding
// (~1e-16 relative), not bit for bit; update_column's elements are exact in both.
#pragma once

#include <array>
#include <span>

namespace rigdrive::control {

// f[j] = sum_k xi[k] tf[j n + k], g[j] = sum_k xi[k] tg[j n + k] for the four columns of two
// n x 4 column-major matrices (n = xi.size(); tf and tg hold 4 n values).
void dot_columns(std::span<const double> xi, const double* tf, const double* tg,
                 std::array<double, 4>& f, std::array<double, 4>& g) noexcept;

// col = keep * col + c * xi (keep == 1: col += c * xi, exactly as written: a product and a sum,
// never fused); returns the squared norm of the new col.
double update_column(std::span<double> col, std::span<const double> xi, double keep,
                     double c) noexcept;

// Each version by name, for the tests (both are checked on a CPU that runs both).
namespace isa {
// Whether the public kernels (these and exp_inplace, vexp.hpp) run their AVX2 + FMA versions here.
bool avx2_fma() noexcept;
void dot_columns_baseline(std::span<const double> xi, const double* tf, const double* tg,
                          std::array<double, 4>& f, std::array<double, 4>& g) noexcept;
double update_column_baseline(std::span<double> col, std::span<const double> xi, double keep,
                              double c) noexcept;
// Only where avx2_fma() is true (elsewhere they run the baseline versions).
void dot_columns_avx2(std::span<const double> xi, const double* tf, const double* tg,
                      std::array<double, 4>& f, std::array<double, 4>& g) noexcept;
double update_column_avx2(std::span<double> col, std::span<const double> xi, double keep,
                          double c) noexcept;
}  // namespace isa

}  // namespace rigdrive::control
