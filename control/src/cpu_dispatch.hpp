// Run-time choice between a kernel's baseline version (the build's -march=x86-64: SSE2) and its
// AVX2 + FMA version, made once per process by the dynamic loader (a GNU indirect function,
// "ifunc"): the public symbol is bound to the version this CPU can run while the program is
// relocated, before main and before any constructor; every call after that is an ordinary call
// through the PLT, with no test and no mutable state. GCC's target_clones is not used: GCC 12
// makes its "avx2,fma" a clone for AVX2 and another for FMA (never both), and clang 14 leaves a
// call from another translation unit to a target_clones function unresolved at link time.
//
//   RIGDRIVE_KERNEL_DISPATCH    1 where the AVX2 versions are built (x86-64 ELF, GCC or clang)
//   RIGDRIVE_TARGET_AVX2_FMA    the attribute of an AVX2 + FMA version
//   RIGDRIVE_IFUNC_RESOLVER     the attributes of a resolver (extern "C", hidden)
//
// The kernels' sources are compiled with -ffp-contract=off (control/CMakeLists.txt): inside an
// AVX2 + FMA version a multiply-add is fused only where it is written as _mm256_fmadd_pd, so
// element-wise results that are specified as exact (update_column) stay exact.
#pragma once

#if defined(__x86_64__) && defined(__ELF__) && defined(__GNUC__)
#define RIGDRIVE_KERNEL_DISPATCH 1
#define RIGDRIVE_TARGET_AVX2_FMA __attribute__((target("avx2,fma")))
// A resolver runs while the loader relocates the program: before the sanitizers' runtimes are
// initialised, so it must not be instrumented.
#define RIGDRIVE_IFUNC_RESOLVER \
  __attribute__((no_sanitize("address", "undefined"), visibility("hidden"), used))
#else
#define RIGDRIVE_KERNEL_DISPATCH 0
#endif

namespace rigdrive::control::detail {

#if RIGDRIVE_KERNEL_DISPATCH
// Whether this CPU (and the OS: the AVX state saved on a switch) runs AVX2 and FMA. Safe in a
// resolver: __builtin_cpu_init fills libgcc's CPU model from cpuid; nothing else is touched.
__attribute__((no_sanitize("address", "undefined"), always_inline)) inline bool
cpu_has_avx2_fma() noexcept {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}
#endif

}  // namespace rigdrive::control::detail
