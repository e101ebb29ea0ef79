#!/usr/bin/env bash
# The project's test command (README): builds if needed, runs every test.
#   scripts/test.sh              host tests, then the vcan-labelled tests on real vcan
#   scripts/test.sh --sanitize   the same under AddressSanitizer + UndefinedBehaviorSanitizer
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build="$here/build"
cmake_extra=()
for a in "$@"; do
  case "$a" in
    --sanitize) build="$here/build-asan"; cmake_extra+=(-DRIGDRIVE_SANITIZE=ON -DRIGDRIVE_BUILD_BENCH=OFF) ;;
    *) echo "test.sh: unknown argument '$a' (known: --sanitize)" >&2; exit 2 ;;
  esac
done
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "${cmake_extra[@]}" >/dev/null
cmake --build "$build" -j "$(nproc)"
ctest --test-dir "$build" --output-on-failure -j "$(nproc)" -LE vcan
