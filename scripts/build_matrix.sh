#!/usr/bin/env bash
# Builds the project in every standard build type with the compilers Debian 12 ships, with
# -Werror (RIGDRIVE_WERROR=ON), and prints one line per build: pass/fail, steps, seconds.
#   scripts/build_matrix.sh [--tests] [--jobs N] [COMPILER:TYPE ...]
# Default builds: gcc:Debug gcc:Release gcc:RelWithDebInfo gcc:MinSizeRel clang-14:Release
# clang-15:Release (COMPILER: gcc, clang-14 or clang-15; TYPE: a CMAKE_BUILD_TYPE). Without
# --tests only what is shipped (libraries, rigdrived, rigdrive, rigdrive-sim) is built; --tests
# adds the test suites and benchmarks. Build trees: build-matrix/<compiler>-<type>/; a failed
# build's log: build-matrix/<compiler>-<type>.log. Exit 1 if any build failed.
# clang's warnings come from its front end and do not depend on -O, which is why one clang
# build type per version is the default; GCC's (-Wrestrict, -Wmaybe-uninitialized, ...) depend
# on the optimiser, so every type is built with it.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd -P)
tests=OFF
jobs=$(nproc)
builds=()
while [ $# -gt 0 ]; do
  case "$1" in
    --tests) tests=ON; shift ;;
    --jobs) jobs=${2:?--jobs needs a number}; shift 2 ;;
    -h|--help) sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *:*) builds+=("$1"); shift ;;
    *) echo "build_matrix.sh: unknown argument '$1' (COMPILER:TYPE, --tests, --jobs N)" >&2; exit 2 ;;
  esac
done
case "$jobs" in ''|*[!0-9]*|0) echo "build_matrix.sh: --jobs must be a positive integer, got '$jobs'" >&2; exit 2 ;; esac
[ ${#builds[@]} -gt 0 ] || builds=(gcc:Debug gcc:Release gcc:RelWithDebInfo gcc:MinSizeRel
                                    clang-14:Release clang-15:Release)
for b in "${builds[@]}"; do
  case "${b%%:*}" in gcc|clang-14|clang-15) ;; *) echo "build_matrix.sh: unknown compiler in '$b' (gcc, clang-14, clang-15)" >&2; exit 2 ;; esac
  case "${b#*:}" in Debug|Release|RelWithDebInfo|MinSizeRel) ;; *) echo "build_matrix.sh: unknown build type in '$b' (Debug, Release, RelWithDebInfo, MinSizeRel)" >&2; exit 2 ;; esac
done
launcher=()
command -v ccache >/dev/null && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_C_COMPILER_LAUNCHER=ccache)
mkdir -p "$here/build-matrix"
failed=0
for b in "${builds[@]}"; do
  cc=${b%%:*} type=${b#*:}
  case "$cc" in
    gcc) CC=gcc CXX=g++ ;;
    clang-*) CC=$cc CXX=clang++-${cc#clang-} ;;
  esac
  if ! command -v "$CXX" >/dev/null; then
    echo "build_matrix.sh: $b: FAIL ($CXX not installed: apt-get install ${cc/gcc/g++})"
    failed=1
    continue
  fi
  dir="$here/build-matrix/$cc-$type"
  log="$here/build-matrix/$cc-$type.log"
  t0=$(date +%s)
  targets=()
  [ "$tests" = ON ] || targets=(--target rigdrived rigdrive rigdrive-sim)
  if CC=$CC CXX=$CXX cmake -S "$here" -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE="$type" \
       -DRIGDRIVE_WERROR=ON -DRIGDRIVE_BUILD_TESTS=$tests -DRIGDRIVE_BUILD_BENCH=$tests \
       "${launcher[@]}" >"$log" 2>&1 &&
     cmake --build "$dir" -j "$jobs" "${targets[@]}" >>"$log" 2>&1; then
    steps=$(grep -c '^\[[0-9]*/[0-9]*\]' "$log" || true)
    warnings=$(grep -c 'warning:' "$log" || true)
    echo "build_matrix.sh: $b ($($CXX --version | head -1)): PASS, $steps steps, $warnings warnings, $(($(date +%s) - t0)) s"
  else
    echo "build_matrix.sh: $b: FAIL after $(($(date +%s) - t0)) s, see $log"
    grep -m5 -E 'error|warning:' "$log" || true
    failed=1
  fi
done
exit $failed
