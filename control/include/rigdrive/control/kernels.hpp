// The inner loops of the fuzzy H-infinity step, two lanes at a time (GCC/Clang vector
// extensions: SSE2 on the x86-64 baseline). Pure functions over plain arrays; no allocation.
// They sum in a different order than a plain loop (pairwise lanes), so results agree with one
// to rounding (~1e-16 relative), not bit for bit.
#pragma once

#include <array>
#include <span>

namespace rigdrive::control {

// f[j] = sum_k xi[k] tf[j n + k], g[j] = sum_k xi[k] tg[j n + k] for the four columns of two
// n x 4 column-major matrices (n = xi.size(); tf and tg hold 4 n values).
void dot_columns(std::span<const double> xi, const double* tf, const double* tg,
                 std::array<double, 4>& f, std::array<double, 4>& g) noexcept;

// col = keep * col + c * xi (keep == 1: col += c * xi, exactly as written); returns the squared
// norm of the new col.
double update_column(std::span<double> col, std::span<const double> xi, double keep,
                     double c) noexcept;

}  // namespace rigdrive::control
