#!/usr/bin/env bash
# The project's test command (README): installs what the tests need (scripts/setup.sh --tests),
# builds if needed, runs every test.
#   scripts/test.sh              host tests, then the vcan-labelled tests on real vcan
#   scripts/test.sh --sanitize   the same under AddressSanitizer + UndefinedBehaviorSanitizer
#   scripts/test.sh --release    the same in a Release (-O3) build in build-release/
#   scripts/test.sh --clang      the same in a clang Release build in build-clang/ (CI's pass)
# Every build here has -Werror (RIGDRIVE_WERROR=ON); the project's default for users is off.
#
# Layer 1: every test NOT labelled vcan, on the host (ctest -LE vcan, parallel).
# Layer 2: every test labelled vcan, on real SocketCAN vcan, one at a time (they share the bus):
#   natively when $RIGDRIVE_VCAN (default vcan0) exists or can be created (modprobe vcan;
#   ip link add), otherwise inside a QEMU guest with scripts/vcan-vm. If neither works the run
#   FAILS; vcan tests are never skipped silently. docs/testing.md has the details.
# Environment:
#   RIGDRIVE_VCAN_MODE=auto|native|vm   force a vcan layer (default auto)
#   RIGDRIVE_VCAN=IFACE                 interface the vcan tests use (default vcan0)
#   RIGDRIVE_VM_TIMEOUT=S               guest timeout for the whole vcan suite (default 1800)
#   RIGDRIVE_BUILD_DIR=DIR              build directory (default build/, build-asan/ with --sanitize,
#                                       build-release/ with --release, build-clang/ with --clang)
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd -P)
build="${RIGDRIVE_BUILD_DIR:-$here/build}"
cmake_extra=()
flavour=normal
for a in "$@"; do
  case "$a" in
    --sanitize) build="${RIGDRIVE_BUILD_DIR:-$here/build-asan}"; flavour=sanitize; cmake_extra+=(-DRIGDRIVE_SANITIZE=ON -DRIGDRIVE_BUILD_BENCH=OFF) ;;
    --release) build="${RIGDRIVE_BUILD_DIR:-$here/build-release}"; flavour=release ;;
    --clang) build="${RIGDRIVE_BUILD_DIR:-$here/build-clang}"; flavour=clang ;;
    *) echo "test.sh: unknown argument '$a' (known: --sanitize, --release, --clang)" >&2; exit 2 ;;
  esac
done
mode=${RIGDRIVE_VCAN_MODE:-auto}
case "$mode" in auto|native|vm) ;; *) echo "test.sh: RIGDRIVE_VCAN_MODE must be auto, native or vm" >&2; exit 2 ;; esac
iface=${RIGDRIVE_VCAN:-vcan0}
export RIGDRIVE_VCAN="$iface"
PATH="$PATH:/usr/sbin:/sbin"

now() { date +%s; }
# What the tests need beyond the demo (clang, node + npm modules, ...; QEMU unless vcan is
# already there): nothing is installed when it all is.
setup_args=(--tests --no-build)
[ "$mode" = native ] || [ -e "/sys/class/net/$iface" ] || setup_args+=(--vm)
bash "$here/scripts/setup.sh" "${setup_args[@]}"
build_type=(-DCMAKE_BUILD_TYPE=RelWithDebInfo)
# ASan's usual setting: -O1 keeps stack traces exact and compiles far faster than -O2 on 2 cores.
[ "$flavour" = sanitize ] && build_type=(-DCMAKE_BUILD_TYPE=Debug "-DCMAKE_CXX_FLAGS_DEBUG=-O1 -g1")
[ "$flavour" = release ] && build_type=(-DCMAKE_BUILD_TYPE=Release)
[ "$flavour" = clang ] && build_type=(-DCMAKE_BUILD_TYPE=Release)
compilers=()
[ "$flavour" = clang ] && compilers=(env CC=clang CXX=clang++)
"${compilers[@]}" cmake -S "$here" -B "$build" -G Ninja "${build_type[@]}" -DRIGDRIVE_WERROR=ON "${cmake_extra[@]}" >/dev/null
cmake --build "$build" -j "$(nproc)"

# ---- layer 1: host
echo "test.sh: [host] ctest -LE vcan ($flavour build: $build)"
t=$(now)
host_rc=0
ctest --test-dir "$build" --output-on-failure -j "$(nproc)" -LE vcan || host_rc=$?
host_s=$(($(now) - t))

# ---- layer 2: vcan
sudo_cmd=()
[ "$(id -u)" = 0 ] || sudo_cmd=(sudo -n)
is_can_iface() {  # exists and is a CAN device (ARPHRD_CAN = 280)
  [ "$(cat "/sys/class/net/$1/type" 2>/dev/null)" = 280 ]
}
native_vcan() {  # vcan usable on this kernel: the interface exists (up) or can be created
  if ! is_can_iface "$iface"; then
    "${sudo_cmd[@]}" modprobe vcan 2>/dev/null || true
    "${sudo_cmd[@]}" ip link add dev "$iface" type vcan 2>/dev/null || true
  fi
  is_can_iface "$iface" || return 1
  grep -q up "/sys/class/net/$iface/operstate" 2>/dev/null ||
    "${sudo_cmd[@]}" ip link set up "$iface" 2>/dev/null || true
  # vcan's operstate is "unknown" when up; check the IFF_UP flag instead.
  [ $(($(cat "/sys/class/net/$iface/flags") & 1)) = 1 ]
}

vcan_count=$(ctest --test-dir "$build" -N -L vcan 2>/dev/null | sed -n 's/^Total Tests: *//p')
vcan_count=${vcan_count:-0}
vcan_rc=0
vcan_how=""
t=$(now)
ctest_vcan=(ctest --test-dir "$build" -L vcan --output-on-failure -j 1)
if [ "$flavour" = sanitize ]; then
  # Four fault tests assert the loop's timing in real time: a 20 % drop ridden through needs no
  # gap of 15 cycles (CI's ASan guest stalled 300 ms: compute p50 13 ms of the 20 ms period, 45
  # overruns in 108 cycles), a flood "keeps the period", clock steps "go unnoticed", and a frozen
  # sensor must be the first cause, found in 25 samples before any 15-cycle PDO gap (session 8's
  # CI: all three nodes missing 15 cycles in the ASan guest, twice in a row, so the fault was
  # pdo_missing; 3 of 3 passed alone in the same guest). That is the emulator plus ASan, not a
  # memory error: they run in the normal pass, and their code paths (drop, flood, clock, the
  # stuck detector) still run here through the other tests. The bus-vs-offline comparison runs
  # here too: its loop is in lock-step, so the ASan guest's slowness changes nothing it checks.
  # The interop test (node.js playing the drive, lock-step too) is left to the normal pass for
  # CI's time: it is the slowest vcan test, and the boot path it exercises runs under ASan in
  # CanopenVcan.
  sanitize_timing_tests='VcanFaults[.](TwentyPercentDroppedRideThrough|BusFloodIsFiltered|RealtimeClockSteps|FrozenSensorIsDetectedByPlausibility)|Interop[.]'
  echo "test.sh: [vcan] sanitize build: timing tests run by the normal pass, not here: $sanitize_timing_tests"
  ctest_vcan+=(-E "$sanitize_timing_tests")
  vcan_count=$(ctest --test-dir "$build" -N -L vcan -E "$sanitize_timing_tests" 2>/dev/null | sed -n 's/^Total Tests: *//p')
  vcan_count=${vcan_count:-0}
  # The ASan build in the emulated guest is 2-3x slower than the Release one, and the fault
  # tests' timing (cycles to FAULT, a restarted simulator's heartbeats) then fails now and then
  # (seen once in CI: 3 of 23, all passing on rerun). Here the vcan tests are about memory
  # errors, so a failed test is run once more; the normal pass runs them strictly, once. A
  # sanitizer report anywhere in the output fails the pass whatever the rerun gives (below).
  echo "test.sh: [vcan] sanitize build: a failed vcan test is rerun once (timing in the emulated guest); any sanitizer report fails"
  ctest_vcan+=(--repeat until-pass:2)
fi
vcan_log="$build/vcan-tests.log"
rm -f "$vcan_log"
if [ "$vcan_count" = 0 ]; then
  echo "test.sh: [vcan] FAIL: no test labelled vcan in $build (at least tests/vm's smoke test must be there)" >&2
  vcan_rc=1
  vcan_how="none found"
elif [ "$mode" != vm ] && native_vcan; then
  vcan_how="native $iface"
  echo "test.sh: [vcan] $vcan_count tests on native $iface"
  set +e
  "${ctest_vcan[@]}" 2>&1 | tee "$vcan_log"
  vcan_rc=${PIPESTATUS[0]}
  set -e
elif [ "$mode" = native ]; then
  echo "test.sh: [vcan] FAIL: RIGDRIVE_VCAN_MODE=native but $iface does not exist and cannot be created" >&2
  vcan_rc=1
  vcan_how="native unavailable"
elif ! command -v qemu-system-x86_64 >/dev/null 2>&1; then
  echo "test.sh: [vcan] FAIL: this kernel has no vcan and qemu-system-x86_64 is missing for scripts/vcan-vm" >&2
  echo "test.sh:        install the VM dependencies with: bash scripts/setup.sh --vm --no-build" >&2
  vcan_rc=1
  vcan_how="no vcan, no qemu"
else
  vcan_how="QEMU guest (scripts/vcan-vm)"
  echo "test.sh: [vcan] no usable $iface on this kernel: running the $vcan_count vcan tests in a QEMU guest"
  # Source tree read-only (a checkout under /tmp is hidden by the guest tmpfs), build tree rw.
  set +e
  "$here/scripts/vcan-vm" --timeout "${RIGDRIVE_VM_TIMEOUT:-1800}" --share-ro "$here" --share "$build" \
    -- "${ctest_vcan[@]}" 2>&1 | tee "$vcan_log"
  vcan_rc=${PIPESTATUS[0]}
  set -e
  case "$vcan_rc" in
    124) vcan_how="$vcan_how: TIMEOUT" ;;
    125) vcan_how="$vcan_how: VM FAILURE" ;;
  esac
fi
if [ "$flavour" = sanitize ] && [ -f "$vcan_log" ] &&
   grep -q -E 'ERROR: (Address|Leak)Sanitizer|runtime error:|UndefinedBehaviorSanitizer' "$vcan_log"; then
  echo "test.sh: [vcan] FAIL: a sanitizer report in the vcan tests' output ($vcan_log)" >&2
  vcan_rc=1
fi
vcan_s=$(($(now) - t))

verdict() { [ "$1" = 0 ] && echo PASS || echo "FAIL (exit $1)"; }
echo
echo "test.sh: ===== summary ($flavour build) ====="
echo "test.sh:   host tests (ctest -LE vcan):     $(verdict "$host_rc"), ${host_s} s"
echo "test.sh:   vcan tests ($vcan_count, $vcan_how): $(verdict "$vcan_rc"), ${vcan_s} s"
[ "$host_rc" = 0 ] && [ "$vcan_rc" = 0 ]
