#!/usr/bin/env bash
# Fuzzing (docs/reliability.md): builds the libFuzzer harnesses with clang
# (build-fuzz/, -DRIGDRIVE_FUZZ=ON, ASan + UBSan) if needed, runs each for SECONDS (default 60),
# RIGDRIVE_FUZZ_PARALLEL (default nproc) at a time, prints execs and coverage per harness, and
# FAILS if any harness crashed or violated a property. Every crashing input is kept: copied to
# tests/fuzz/<harness>/regressions/ (commit it: ctest's fuzz_regress.<harness> then replays it in
# every normal build) and left in build-fuzz/crashes/<harness>/.
#   scripts/fuzz.sh [SECONDS] [HARNESS...]     e.g. scripts/fuzz.sh 600 can_frame theta
# Environment: RIGDRIVE_FUZZ_BUILD_DIR (default build-fuzz), RIGDRIVE_FUZZ_JOBS (build -j,
# default nproc), RIGDRIVE_FUZZ_RUNS (also stop a harness after this many execs; long runs),
# CC/CXX (default clang/clang++).
# The working corpus grows in build-fuzz/corpus/<harness>/ (seeded from tests/fuzz/<harness>/
# corpus/, which stays small and committed); a later run continues from it.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd -P)
seconds=${1:-60}
shift || true
case "$seconds" in ''|*[!0-9]*) echo "fuzz.sh: SECONDS must be a positive integer, got '$seconds'" >&2; exit 2 ;; esac
[ "$seconds" -gt 0 ] || { echo "fuzz.sh: SECONDS must be > 0" >&2; exit 2; }
# shellcheck source=scripts/fuzz_common.sh
. "$here/scripts/fuzz_common.sh"
harnesses=("$@")
[ ${#harnesses[@]} -gt 0 ] || harnesses=("${FUZZ_ALL[@]}")
fuzz_check_names fuzz.sh "${harnesses[@]}"
build="${RIGDRIVE_FUZZ_BUILD_DIR:-$here/build-fuzz}"
export CC=${CC:-clang} CXX=${CXX:-clang++}
command -v "$CXX" >/dev/null || { echo "fuzz.sh: $CXX not found (bash scripts/setup.sh --tests installs clang and its fuzzer runtime)" >&2; exit 2; }

t0=$(date +%s)
# -O1 -g: the usual sanitizer setting; compiles much faster than -O2 on 2 cores.
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Debug "-DCMAKE_CXX_FLAGS_DEBUG=-O1 -g" \
  -DRIGDRIVE_FUZZ=ON -DRIGDRIVE_BUILD_TESTS=OFF -DRIGDRIVE_BUILD_BENCH=OFF >/dev/null
targets=()
for h in "${harnesses[@]}"; do targets+=("fuzz_$h"); done
cmake --build "$build" -j "${RIGDRIVE_FUZZ_JOBS:-$(nproc)}" --target "${targets[@]}"
echo "fuzz.sh: build $(($(date +%s) - t0)) s"

# A smaller quarantine and shorter malloc stacks: 2-3x the execs/s on the JSON harnesses (the
# default 256 MB quarantine made RSS, not the code, the bottleneck). Reproduce a crash with the
# defaults: build-fuzz/tests/fuzz/fuzz_<harness> <crash file>.
export ASAN_OPTIONS=${ASAN_OPTIONS:-abort_on_error=1:detect_leaks=1:quarantine_size_mb=16:malloc_context_size=8}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
summary="$build/fuzz-summary.txt"
: >"$summary"

# fuzz_one HARNESS: one bounded run; its summary line goes to $build/fuzz-HARNESS.line, and the
# return code says whether it crashed or violated a property.
fuzz_one() {
  local h=$1 corpus="$build/corpus/$1" crashes="$build/crashes/$1" log="$build/fuzz-$1.log" rc=0
  fuzz_prepare_dirs "$corpus" "$crashes"
  # New inputs go to the first directory; the committed seeds are read only.
  local runs=()
  [ -z "${RIGDRIVE_FUZZ_RUNS:-}" ] || runs=(-runs="$RIGDRIVE_FUZZ_RUNS")
  "$build/tests/fuzz/fuzz_$h" "${runs[@]}" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
    -max_len=8192 -print_final_stats=1 -artifact_prefix="$crashes/" \
    "$corpus" "$here/tests/fuzz/$h/corpus" >"$log" 2>&1 || rc=$?
  local execs last cov ft units ncrash line
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  last=$(grep -E '^#[0-9]+' "$log" | tail -1 || true)
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
  ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
  units=$(find "$corpus" -type f | wc -l)
  ncrash=$(fuzz_count_crashes "$crashes")
  line=$(printf '%-15s execs %-10s cov %-6s ft %-6s corpus %-5s rc %s crashes %s' \
    "$h" "${execs:-?}" "${cov:-?}" "${ft:-?}" "$units" "$rc" "$ncrash")
  echo "fuzz.sh:   $line"
  echo "$line" >"$build/fuzz-$h.line"
  [ "$rc" = 0 ] && [ "$ncrash" = 0 ]
}

# Harnesses run side by side, RIGDRIVE_FUZZ_PARALLEL at a time (default nproc): each is one
# single-threaded libFuzzer process, so on CI's 2 cores the 60 s runs take half the wall time.
parallel=${RIGDRIVE_FUZZ_PARALLEL:-$(nproc)}
case "$parallel" in ''|*[!0-9]*|0) echo "fuzz.sh: RIGDRIVE_FUZZ_PARALLEL must be a positive integer, got '$parallel'" >&2; exit 2 ;; esac
declare -A pid_of
for h in "${harnesses[@]}"; do
  while [ "$(jobs -rp | wc -l)" -ge "$parallel" ]; do wait -n || true; done
  echo "fuzz.sh: [$h] ${seconds} s"
  rm -f "$build/fuzz-$h.line"
  fuzz_one "$h" &
  pid_of[$h]=$!
done
failed=()
for h in "${harnesses[@]}"; do
  rc=0
  wait "${pid_of[$h]}" || rc=$?
  cat "$build/fuzz-$h.line" >>"$summary" 2>/dev/null || echo "$h: no result (rc $rc)" >>"$summary"
  if [ "$rc" != 0 ]; then
    failed+=("$h")
    fuzz_keep_crashes "$here" "$h" "$build/crashes/$h"
    echo "fuzz.sh:   $h FAILED: see $build/fuzz-$h.log; inputs copied to tests/fuzz/$h/regressions/" >&2
    grep -E 'ERROR|property violated|SUMMARY' "$build/fuzz-$h.log" | head -5 >&2 || true
  fi
done
echo "fuzz.sh: ===== summary ($seconds s per harness, $(($(date +%s) - t0)) s in total) ====="
cat "$summary"
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz.sh: FAIL: ${failed[*]}" >&2
  exit 1
fi
echo "fuzz.sh: PASS (0 crashes)"
