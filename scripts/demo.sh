#!/usr/bin/env bash
# The hardware-in-the-loop demo: rigdrive-sim emulates the rig's CAN nodes, rigdrived controls it
# over real SocketCAN vcan, exactly as on a rig. One command:
#   scripts/demo.sh [--seconds S] [--controller NAME] [--period-us N]
# Builds if needed; uses vcan0 natively when the kernel has vcan (or it can be created), else runs
# itself inside the test VM (scripts/vcan-vm). Starts the simulator (lock-step: one period of rig
# time per SYNC) and rigdrived, arms, shows live status until S seconds of rig time (default 20)
# were spent in RUNNING, then prints the run's metrics and stops rigdrived with SIGTERM
# (torque ramped to 0, drive disabled, Θ saved).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd -P)
build="${RIGDRIVE_BUILD_DIR:-$here/build}"
seconds=20
# afhinf-nominal: the paper's law with Θ_g(0) at the nominal input gain, the smallest change that
# makes it track (docs/control.md); `--controller afhinf` runs the law exactly as specified.
controller=afhinf-nominal
period_us=""
iface=${RIGDRIVE_VCAN:-vcan0}
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds=${2:?--seconds needs a value}; shift 2 ;;
    --controller) controller=${2:?--controller needs a value}; shift 2 ;;
    --period-us) period_us=${2:?--period-us needs a value}; shift 2 ;;
    -h|--help) sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "demo.sh: unknown argument '$1' (known: --seconds S, --controller NAME, --period-us N)" >&2; exit 2 ;;
  esac
done
case "$seconds" in ''|*[!0-9.]*) echo "demo.sh: --seconds must be a number" >&2; exit 2 ;; esac
PATH="$PATH:/usr/sbin:/sbin"

sim="$build/plant_sim/rigdrive-sim"
daemon="$build/daemon/core/rigdrived"
cli="$build/daemon/cli/rigdrive"

if [ -z "${RIGDRIVE_DEMO_INNER:-}" ]; then
  if [ ! -x "$sim" ] || [ ! -x "$daemon" ] || [ ! -x "$cli" ]; then
    echo "demo.sh: building rigdrive-sim, rigdrived, rigdrive in $build"
    cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
    cmake --build "$build" --target rigdrive-sim rigdrived rigdrive -j "$(nproc)"
  fi
  sudo_cmd=()
  [ "$(id -u)" = 0 ] || sudo_cmd=(sudo -n)
  if [ ! -e "/sys/class/net/$iface" ]; then
    "${sudo_cmd[@]}" modprobe vcan 2>/dev/null || true
    "${sudo_cmd[@]}" ip link add dev "$iface" type vcan 2>/dev/null || true
  fi
  if [ "$(cat "/sys/class/net/$iface/type" 2>/dev/null)" = 280 ]; then
    "${sudo_cmd[@]}" ip link set up "$iface" 2>/dev/null || true
    echo "demo.sh: native $iface"
    export RIGDRIVE_DEMO_PERIOD_US=${period_us:-1000}
  else
    echo "demo.sh: this kernel has no vcan; running the demo inside the test VM (scripts/vcan-vm)"
    # TCG emulation is ~15x slower and wakes timers late now and then: a longer period.
    exec "$here/scripts/vcan-vm" --timeout $((300 + ${seconds%.*} * 20)) --share-ro "$here" --share "$build" \
      --env RIGDRIVE_DEMO_INNER=1 --env RIGDRIVE_DEMO_PERIOD_US="${period_us:-20000}" \
      --env RIGDRIVE_VCAN="$iface" -- \
      bash "$here/scripts/demo.sh" --seconds "$seconds" --controller "$controller"
  fi
fi

period_us=${RIGDRIVE_DEMO_PERIOD_US:-${period_us:-1000}}
work=$(mktemp -d "${TMPDIR:-/tmp}/rigdrive-demo-XXXXXX")
sock="$work/rigdrive.sock"
cat >"$work/rigdrive.json" <<JSON
{
  "bus": {"interface": "$iface"},
  "loop": {"period_us": $period_us, "collect_fraction": 0.9},
  "rt": {"fifo_priority": 0, "lock_memory": false},
  "controller": {"name": "$controller"},
  "faults": {"pdo_missing_cycles": 8, "heartbeat_timeout_ms": 2000, "overrun_limit": 100000, "enable_timeout_ms": 10000},
  "estimator": {"velocity_cutoff_hz": 10},
  "persistence": {"state_dir": "$work/state", "save_interval_s": 0},
  "status": {"socket": "$sock", "control_group": "root"}
}
JSON
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT

# The rig starts whirling slowly (phi_dot = 0.5 rad/s, otherwise the paper's state): from rest,
# the drive-off stretch before `arm` (zero torque) would take the orbit through rho = 0 within
# 0.26 s of rig time, where the polar model is singular and the simulator stops.
echo '{"plant": {"x0": [0.019, 0, 0, 0, 0, 0, 0.5, 0]}}' >"$work/sim.json"
"$sim" run --bus "$iface" --lockstep --period-us "$period_us" --rpdo-timeout-ms 1000 \
  --config "$work/sim.json" >"$work/sim.log" 2>&1 &
pids+=($!)
"$daemon" --config "$work/rigdrive.json" --foreground >"$work/rigdrived.log" 2>&1 &
daemon_pid=$!
pids+=($daemon_pid)

status_json() { "$cli" status --socket "$sock" --json 2>/dev/null; }
# Debian's python3 (a pyenv shim on PATH is slow to start, and painfully so in the TCG guest).
py=/usr/bin/python3
[ -x "$py" ] || py=python3
field() {  # field EXPR: evaluate a Python expression on the status JSON `s`
  "$py" -c "import json,sys; s=json.load(sys.stdin); s=s.get('result', s); print($1)" 2>/dev/null
}
wait_state() {
  for _ in $(seq 1 600); do
    # grep, not python: one cheap process per poll (the status JSON is compact).
    st=$(status_json | grep -o '"state":"[A-Z_]*"' | head -n 1 | cut -d'"' -f4) || true
    [ "$st" = "$1" ] && return 0
    kill -0 "$daemon_pid" 2>/dev/null || { echo "demo.sh: rigdrived exited"; tail -20 "$work/rigdrived.log"; exit 1; }
    sleep 0.1
  done
  echo "demo.sh: timed out waiting for $1 (state: ${st:-none})"; tail -20 "$work/rigdrived.log"; exit 1
}

echo "demo.sh: period ${period_us} us, controller $controller, ${seconds} s of rig time"
wait_state DISARMED
"$cli" arm --socket "$sock"
wait_state RUNNING
echo "   rig_s  state     rho[mm]  theta_dot  alpha_dot   u[mNm]  |Θ_f|     |Θ_g|"
while :; do
  out=$(status_json | field '"%s\n%7.2f  %-8s %8.4f %10.4f %10.4f %8.3f  %-9.4g %-9.4g" % (s["metrics"]["running_s"] >= '"$seconds"' or s["state"] != "RUNNING", s["metrics"]["running_s"], s["state"], s["x"][0]*1e3, s["x"][5], s["x"][7], s["u_nm"]*1e3, s["theta_f_norm"], s["theta_g_norm"])') || true
  [ -n "$out" ] && echo "${out#*$'\n'}"
  [ "${out%%$'\n'*}" = True ] && break
  kill -0 "$daemon_pid" 2>/dev/null || { echo "demo.sh: rigdrived exited"; exit 1; }
  sleep 1
done

echo "demo.sh: metrics of the run"
status_json | "$py" -c '
import json, sys
s = json.load(sys.stdin)
s = s.get("result", s)
print("  state            ", s["state"], ("fault: " + ",".join(s["fault"]["causes"])) if s["fault"]["active"] else "")
for k, v in s["metrics"].items(): print("  %-26s %.6g" % (k, v))
t = s["timing"]
for h in ("wakeup_latency", "compute", "cycle_to_rpdo"):
    x = t[h]; print("  %-14s us: min %.1f mean %.1f p99 %d max %.1f (n=%d)" % (h, x["min_us"], x["mean_us"], x["p99_us"], x["max_us"], x["count"]))
print("  overruns %d, missed periods %d, cycles %d" % (t["overruns"], t["missed_periods"], t["cycles"]))
print("  bus: in %d out %d rejected %d dropped %d; rt: %s" % (s["bus"]["frames_in"], s["bus"]["frames_out"], s["bus"]["rejected"], s["bus"]["dropped"], "all applied" if s["rt"]["all_applied"] else "not all applied"))
'
kill -TERM "$daemon_pid"
rc=0
wait "$daemon_pid" || rc=$?
echo "demo.sh: rigdrived exited with $rc after SIGTERM; Θ file: $(ls "$work/state" 2>/dev/null | tr '\n' ' ')"
tail -3 "$work/rigdrived.log"
exit "$rc"
