# Shared by scripts/fuzz.sh and scripts/fuzz_long.sh (sourced): the harnesses, the check of the
# names asked for, and where a crashing input is kept.
# shellcheck shell=bash
FUZZ_ALL=(can_frame cia402 status_request daemon_config sim_config theta fault_command eds sdo)

# fuzz_check_names TOOL NAME...: exit 2 naming the first unknown harness.
fuzz_check_names() {
  local tool=$1 h
  shift
  for h in "$@"; do
    [[ " ${FUZZ_ALL[*]} " == *" $h "* ]] ||
      { echo "$tool: unknown harness '$h' (known: ${FUZZ_ALL[*]})" >&2; exit 2; }
  done
}

# fuzz_prepare_dirs CORPUS CRASHES: both exist; the crashes of earlier runs (already copied to
# the regressions then) are cleared, so that only this run's count.
fuzz_prepare_dirs() {
  mkdir -p "$1" "$2"
  find "$2" -type f -delete
}

# fuzz_keep_crashes SOURCE_DIR HARNESS CRASHES: every crashing input becomes a regression input
# (tests/fuzz/HARNESS/regressions/, replayed by ctest's fuzz_regress.HARNESS).
fuzz_keep_crashes() {
  mkdir -p "$1/tests/fuzz/$2/regressions"
  find "$3" -type f \( -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' -o -name 'oom-*' \) \
    -exec cp -n {} "$1/tests/fuzz/$2/regressions/" \;
}

# fuzz_count_crashes CRASHES: how many crashing inputs are there.
fuzz_count_crashes() {
  find "$1" -type f \( -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' -o -name 'oom-*' \) | wc -l
}
