#!/usr/bin/env bash
# The long fuzzing run of docs/reliability.md: every harness until RUNS executions (default
# 10 M), then the whole working corpus replayed under ASan + UBSan.
#   scripts/fuzz_long.sh [--runs N] [--max-seconds S] [HARNESS...]
# 1. Builds the harnesses with libFuzzer + UBSan only, -O3 (build-fuzz-fast/,
#    RIGDRIVE_FUZZ_SANITIZERS=undefined): 2-5x the executions per second of the ASan build, whose
#    malloc bookkeeping dominates the JSON harnesses (nlohmann allocates per value).
# 2. Runs each harness for RUNS executions (or S seconds, default 7200) over the same working
#    corpus as scripts/fuzz.sh (build-fuzz/corpus/<harness>/) plus the committed seeds.
# 3. Replays every input of that corpus once (-runs=0) with the ASan + UBSan harnesses of
#    scripts/fuzz.sh (build-fuzz/), so memory errors on any input the long run kept are caught.
# A crash or violated property in either step fails (exit 1); the input goes to
# tests/fuzz/<harness>/regressions/ as in scripts/fuzz.sh.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd -P)
runs=10000000
max_seconds=7200
harnesses=()
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) runs=${2:?--runs needs a number}; shift 2 ;;
    --max-seconds) max_seconds=${2:?--max-seconds needs a number}; shift 2 ;;
    -h|--help) sed -n '2,16p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) echo "fuzz_long.sh: unknown option '$1' (--runs N, --max-seconds S)" >&2; exit 2 ;;
    *) harnesses+=("$1"); shift ;;
  esac
done
for v in "$runs" "$max_seconds"; do
  case "$v" in ''|*[!0-9]*|0) echo "fuzz_long.sh: --runs and --max-seconds must be positive integers, got '$v'" >&2; exit 2 ;; esac
done
# shellcheck source=scripts/fuzz_common.sh
. "$here/scripts/fuzz_common.sh"
[ ${#harnesses[@]} -gt 0 ] || harnesses=("${FUZZ_ALL[@]}")
fuzz_check_names fuzz_long.sh "${harnesses[@]}"
export CC=${CC:-clang} CXX=${CXX:-clang++}
fast="$here/build-fuzz-fast"
asan="${RIGDRIVE_FUZZ_BUILD_DIR:-$here/build-fuzz}"
targets=()
for h in "${harnesses[@]}"; do targets+=("fuzz_$h"); done
cmake -S "$here" -B "$fast" -G Ninja -DCMAKE_BUILD_TYPE=Release -DRIGDRIVE_FUZZ=ON \
  -DRIGDRIVE_FUZZ_SANITIZERS=undefined -DRIGDRIVE_BUILD_TESTS=OFF -DRIGDRIVE_BUILD_BENCH=OFF >/dev/null
cmake --build "$fast" -j "${RIGDRIVE_FUZZ_JOBS:-$(nproc)}" --target "${targets[@]}"
# The ASan build exactly as scripts/fuzz.sh configures it.
cmake -S "$here" -B "$asan" -G Ninja -DCMAKE_BUILD_TYPE=Debug "-DCMAKE_CXX_FLAGS_DEBUG=-O1 -g" \
  -DRIGDRIVE_FUZZ=ON -DRIGDRIVE_BUILD_TESTS=OFF -DRIGDRIVE_BUILD_BENCH=OFF >/dev/null
cmake --build "$asan" -j "${RIGDRIVE_FUZZ_JOBS:-$(nproc)}" --target "${targets[@]}"

export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
summary="$fast/fuzz-long-summary-$(IFS=-; echo "${harnesses[*]}").txt"
: >"$summary"
failed=()
for h in "${harnesses[@]}"; do
  corpus="$asan/corpus/$h"
  crashes="$fast/crashes/$h"
  fuzz_prepare_dirs "$corpus" "$crashes"
  log="$fast/fuzz-long-$h.log"
  t0=$(date +%s)
  rc=0
  "$fast/tests/fuzz/fuzz_$h" -runs="$runs" -max_total_time="$max_seconds" -timeout=10 \
    -rss_limit_mb=2048 -max_len=8192 -print_final_stats=1 -artifact_prefix="$crashes/" \
    "$corpus" "$here/tests/fuzz/$h/corpus" >"$log" 2>&1 || rc=$?
  secs=$(($(date +%s) - t0))
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  last=$(grep -E '^#[0-9]+' "$log" | tail -1 || true)
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
  ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
  ncrash=$(find "$crashes" -type f | wc -l)
  # Replay: every input of the working corpus once under ASan + UBSan.
  rlog="$fast/fuzz-replay-$h.log"
  rrc=0
  units=$(find "$corpus" -type f | wc -l)
  ASAN_OPTIONS=${ASAN_OPTIONS:-abort_on_error=1:detect_leaks=1} \
    "$asan/tests/fuzz/fuzz_$h" -runs=0 -timeout=10 -rss_limit_mb=2048 \
    -artifact_prefix="$crashes/replay-" "$corpus" "$here/tests/fuzz/$h/corpus" >"$rlog" 2>&1 || rrc=$?
  line=$(printf '%-15s execs %-10s %5s s  exec/s %-7s cov %-6s ft %-6s corpus %-6s rc %s crashes %s  asan-replay %s' \
    "$h" "${execs:-?}" "$secs" "$(( ${execs:-0} / (secs > 0 ? secs : 1) ))" "${cov:-?}" "${ft:-?}" \
    "$units" "$rc" "$ncrash" "$([ "$rrc" = 0 ] && echo "ok ($units inputs)" || echo "FAILED rc $rrc")")
  echo "fuzz_long.sh: $line"
  echo "$line" >>"$summary"
  if [ "$rc" != 0 ] || [ "$ncrash" != 0 ] || [ "$rrc" != 0 ]; then
    failed+=("$h")
    fuzz_keep_crashes "$here" "$h" "$crashes"
    echo "fuzz_long.sh: FAILED: see $log and $rlog; inputs copied to tests/fuzz/$h/regressions/" >&2
  fi
done
echo "fuzz_long.sh: ===== summary (runs $runs, at most $max_seconds s per harness) ====="
cat "$summary"
[ ${#failed[@]} -eq 0 ] || { echo "fuzz_long.sh: FAIL: ${failed[*]}" >&2; exit 1; }
echo "fuzz_long.sh: PASS (0 crashes, corpus clean under ASan + UBSan)"
