#!/usr/bin/env bash
# The hardware-in-the-loop demo: rigdrive-sim emulates the rig's CAN nodes, rigdrived controls it
# over real SocketCAN vcan, exactly as on a rig. One command:
#   scripts/demo.sh [--seconds S] [--controller NAME] [--period-us N] [--metrics-json FILE]
#                   [--embedded] [--plot DIR] [--fixed-layout] [--config FILE]
# Runs the default controller (controller.name and .settings of config/rigdrive.json, or NAME)
# and then pid on the same bus, each from the paper's initial state (the rig is held there until
# the drive is enabled): arms, shows live status for S seconds of control (default 20), prints
# both runs' metrics side by side (the daemon's names, those of rigdrive-sim offline), stops
# rigdrived with SIGTERM (torque ramped to 0, drive disabled, Θ saved). --metrics-json FILE
# writes {"NAME": {metric: value, ...}, ...} to FILE (on this machine, also when the demo runs
# in the test VM). Uses vcan0 natively when the kernel has vcan (or it can be created), else runs
# itself inside the test VM (scripts/vcan-vm, period 20 ms). --embedded: no CAN at all,
# rigdrived's embedded simulator bus (--bus sim), natively, period 1 ms. --plot DIR: both runs
# are recorded (rigdrived --record) and drawn side by side by scripts/plot into DIR (orbit.png,
# states.png, velocities.png, torque.png; the CSVs are kept there too). The simulator's nodes
# are CANopen slaves from config/eds and rigdrived boots them by SDO first (bus.canopen of the
# shipped config with boot on: identity, heartbeats, remap, CST, NMT start; the boot's figures
# are printed); --fixed-layout: the nodes send the project's fixed PDO layout, no boot.
# --config FILE: another rigdrived config (e.g. config/rigdrive-cia406.json, a CiA 406 encoder
# and CiA 404 probes): its controller, bus.canopen and bus.signals; the simulator plays the devices
# it describes (rigdrive-sim run --devices FILE). In the VM, FILE must be inside this checkout.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd -P)
build="${RIGDRIVE_BUILD_DIR:-$here/build}"
seconds=20
controller=""
period_us=""
metrics_json=""
embedded=0
plot_dir=""
record_dir=""  # where each run's CSV goes (inner use: the VM's shared build tree)
iface=${RIGDRIVE_VCAN:-vcan0}
usage() { sed -n '2,22p' "$0" | sed 's/^# \{0,1\}//'; }
canopen_boot=1
config_arg=""
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds=${2:?--seconds needs a value}; shift 2 ;;
    --controller) controller=${2:?--controller needs a value}; shift 2 ;;
    --period-us) period_us=${2:?--period-us needs a value}; shift 2 ;;
    --metrics-json) metrics_json=${2:?--metrics-json needs a file}; shift 2 ;;
    --embedded) embedded=1; shift ;;
    --plot) plot_dir=${2:?--plot needs a directory}; shift 2 ;;
    --record-dir) record_dir=${2:?--record-dir needs a directory}; shift 2 ;;
    --fixed-layout) canopen_boot=0; shift ;;
    --config) config_arg=${2:?--config needs a file}; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "demo.sh: unknown argument '$1' (known: --seconds S, --controller NAME, --period-us N, --metrics-json FILE, --embedded, --plot DIR, --fixed-layout, --config FILE)" >&2; exit 2 ;;
  esac
done
case "$seconds" in ''|*[!0-9.]*|.*|*.*.*) echo "demo.sh: --seconds must be a positive number, got '$seconds'" >&2; exit 2 ;; esac
awk "BEGIN{exit !($seconds > 2)}" || { echo "demo.sh: --seconds must be more than the 2 s settle time, got $seconds" >&2; exit 2; }
case "$period_us" in ''|[1-9]|[1-9]*[0-9]) ;; *) echo "demo.sh: --period-us must be a positive integer, got '$period_us'" >&2; exit 2 ;; esac
case "$period_us" in *[!0-9]*) echo "demo.sh: --period-us must be a positive integer, got '$period_us'" >&2; exit 2 ;; esac
if [ -n "$metrics_json" ]; then
  # Absolute, so that it means the same file inside the VM (its directory is shared read-write).
  mdir=$(cd "$(dirname "$metrics_json")" 2>/dev/null && pwd -P) ||
    { echo "demo.sh: --metrics-json: directory of '$metrics_json' does not exist" >&2; exit 2; }
  metrics_json="$mdir/$(basename "$metrics_json")"
  [ -w "$mdir" ] || { echo "demo.sh: --metrics-json: cannot write in $mdir" >&2; exit 2; }
fi
if [ -n "$plot_dir" ]; then
  mkdir -p "$plot_dir" 2>/dev/null && [ -w "$plot_dir" ] ||
    { echo "demo.sh: --plot: cannot write in '$plot_dir'" >&2; exit 2; }
  plot_dir=$(cd "$plot_dir" && pwd -P)
  [ -n "$record_dir" ] || record_dir=$plot_dir
fi
if [ -n "$record_dir" ] && [ ! -w "$record_dir" ]; then
  echo "demo.sh: --record-dir: cannot write in '$record_dir'" >&2; exit 2
fi
PATH="$PATH:/usr/sbin:/sbin"
# Debian's python3 (a pyenv shim on PATH is slow to start, and painfully so in the TCG guest).
py=/usr/bin/python3
[ -x "$py" ] || py=python3

# plot_runs DIR: draws DIR/<controller>.csv (the default controller, then pid) side by side.
plot_runs() {
  local dir=$1 csvs=() labels=()
  for n in "$controller" pid; do
    [ -s "$dir/$n.csv" ] || continue
    case " ${labels[*]} " in *" --label $n "*) continue ;; esac
    csvs+=("$dir/$n.csv")
    labels+=(--label "$n")
  done
  [ ${#csvs[@]} -gt 0 ] || { echo "demo.sh: --plot: no run was recorded in $dir" >&2; return 1; }
  echo "demo.sh: figures of the runs in $dir:"
  "$py" "$here/scripts/plot" "${csvs[@]}" "${labels[@]}" --out "$dir"
}

sim="$build/plant_sim/rigdrive-sim"
daemon="$build/daemon/core/rigdrived"
cli="$build/daemon/cli/rigdrive"

# The default controller and its settings come from the shipped configuration.
config="$here/config/rigdrive.json"
if [ -n "$config_arg" ]; then
  [ -r "$config_arg" ] || { echo "demo.sh: --config: cannot read '$config_arg'" >&2; exit 2; }
  config="$(cd "$(dirname "$config_arg")" && pwd -P)/$(basename "$config_arg")"
fi
read_config() {  # read_config name|settings
  "$py" -c 'import json,sys; c=json.load(open(sys.argv[1]))["controller"]
print(c["name"] if sys.argv[2]=="name" else json.dumps(c.get("settings", {})))' "$config" "$1"
}
default_name=$(read_config name) || { echo "demo.sh: cannot read controller.name from $config" >&2; exit 2; }
if [ -z "$controller" ]; then
  controller=$default_name
  controller_settings=$(read_config settings)
elif [ "$controller" = "$default_name" ]; then
  controller_settings=$(read_config settings)
else
  controller_settings='{}'  # another controller: its own defaults
fi

if [ -z "${RIGDRIVE_DEMO_INNER:-}" ]; then
  if [ ! -x "$sim" ] || [ ! -x "$daemon" ] || [ ! -x "$cli" ]; then
    echo "demo.sh: building rigdrive-sim, rigdrived, rigdrive in $build"
    cmake -S "$here" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
    cmake --build "$build" --target rigdrive-sim rigdrived rigdrive -j "$(nproc)"
  fi
  if [ "$embedded" = 1 ]; then
    echo "demo.sh: embedded simulator bus (rigdrived --bus sim), no CAN needed"
    export RIGDRIVE_DEMO_PERIOD_US=${period_us:-1000}
  else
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
      vm_args=(--timeout $((300 + ${seconds%.*} * 40)) --share-ro "$here" --share "$build")
      inner_args=(--seconds "$seconds" --controller "$controller")
      [ "$canopen_boot" = 1 ] || inner_args+=(--fixed-layout)
      [ -z "$config_arg" ] || inner_args+=(--config "$config")
      # The guest writes the metrics into the (shared) build tree; the file is moved to FILE on
      # the host afterwards. Sharing FILE's own directory could hide the guest's tmpfs (/tmp),
      # where the demo's sockets live (a socket cannot be bound on 9p: ENXIO).
      out_dir=""
      if [ -n "$metrics_json" ] || [ -n "$plot_dir" ]; then
        out_dir=$(mktemp -d "$build/demo-out.XXXXXX")
      fi
      [ -z "$metrics_json" ] || inner_args+=(--metrics-json "$out_dir/metrics.json")
      [ -z "$plot_dir" ] || inner_args+=(--record-dir "$out_dir")
      # The guest is an emulated computer on a shared host: the host's other work (a build, say)
      # takes its CPU and the guest then misses whole periods. Where allowed, QEMU runs at a
      # higher CPU weight (nice -10; never real-time: its I/O thread must keep running).
      nice_cmd=()
      nice -n -10 true 2>/dev/null && nice_cmd=(nice -n -10)
      vm_rc=0
      "${nice_cmd[@]}" "$here/scripts/vcan-vm" "${vm_args[@]}" \
        --env RIGDRIVE_DEMO_INNER=1 --env RIGDRIVE_DEMO_PERIOD_US="${period_us:-20000}" \
        --env RIGDRIVE_VCAN="$iface" -- bash "$here/scripts/demo.sh" "${inner_args[@]}" || vm_rc=$?
      if [ -n "$out_dir" ]; then
        if [ -n "$metrics_json" ] && [ -s "$out_dir/metrics.json" ]; then
          mv "$out_dir/metrics.json" "$metrics_json" && echo "demo.sh: metrics moved to $metrics_json"
        fi
        if [ -n "$plot_dir" ] && [ "$vm_rc" = 0 ]; then
          mv "$out_dir"/*.csv "$plot_dir"/ && plot_runs "$plot_dir" || vm_rc=1
        fi
        rm -rf "$out_dir"
      fi
      exit "$vm_rc"
    fi
  fi
fi

period_us=${RIGDRIVE_DEMO_PERIOD_US:-${period_us:-1000}}
cutoff=30
[ "$period_us" -ge 10000 ] && cutoff=10  # the estimator's filter stays below Nyquist
bus_name=$iface
[ "$embedded" = 1 ] && bus_name=sim
work=$(mktemp -d "${TMPDIR:-/tmp}/rigdrive-demo-XXXXXX")
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT

status_json() { "$cli" status --socket "$sock" --json 2>/dev/null; }
field() {  # field EXPR: evaluate a Python expression on the status JSON `s`
  "$py" -c "import json,sys; s=json.load(sys.stdin); s=s.get('result', s); print($1)" 2>/dev/null
}
wait_state() {
  for _ in $(seq 1 600); do
    # grep, not python: one cheap process per poll (the status JSON is compact).
    st=$(status_json | grep -o '"state":"[A-Z_]*"' | head -n 1 | cut -d'"' -f4) || true
    [ "$st" = "$1" ] && return 0
    kill -0 "$daemon_pid" 2>/dev/null || { echo "demo.sh: rigdrived exited"; tail -20 "$run/rigdrived.log"; exit 1; }
    sleep 0.1
  done
  echo "demo.sh: timed out waiting for $1 (state: ${st:-none})"; tail -20 "$run/rigdrived.log"; exit 1
}

# The shipped bus.canopen with the boot on and the EDS paths made absolute (the demo's config
# lives in a temporary directory), or {"boot": false}.
canopen_json='{"boot": false}'
if [ "$canopen_boot" = 1 ]; then
  canopen_json=$("$py" -c '
import json, os, sys
cfg = sys.argv[1]
c = json.load(open(cfg))["bus"]["canopen"]
c["boot"] = True
for n in c.get("nodes", {}).values():
    if "eds" in n:
        n["eds"] = os.path.join(os.path.dirname(cfg), n["eds"])
print(json.dumps(c))' "$config") || { echo "demo.sh: cannot read bus.canopen from $config" >&2; exit 2; }
fi
# The config's signal map (bus.signals; {} = the rigdrive layout), which the simulator plays too.
signals_json=$("$py" -c '
import json, sys
print(json.dumps(json.load(open(sys.argv[1])).get("bus", {}).get("signals", {})))' "$config") ||
  { echo "demo.sh: cannot read bus.signals from $config" >&2; exit 2; }
if [ "$canopen_boot" != 1 ] && [ "$signals_json" != "{}" ]; then
  echo "demo.sh: --fixed-layout sends the rigdrive layout; $config maps other devices (bus.signals)" >&2
  exit 2
fi
sim_canopen_args=(--fixed-layout)
[ "$canopen_boot" = 1 ] && sim_canopen_args=(--devices "$config")

# run_one NAME SETTINGS_JSON: one controller from the paper's initial state, S seconds of control.
run_one() {
  local name=$1 settings=$2
  run="$work/$name"
  mkdir -p "$run"
  sock="$run/rigdrive.sock"
  cat >"$run/rigdrive.json" <<JSON
{
  "bus": {"interface": "$bus_name",
          "sim": {"mode": "lockstep", "x0": [0.019, 0, 0, 0, 0, 0, 0, 0], "hold_until_enabled": true},
          "canopen": $canopen_json, "signals": $signals_json},
  "loop": {"period_us": $period_us, "collect_fraction": 0.9},
  "rt": {"fifo_priority": 50, "lock_memory": false},
  "controller": {"name": "$name", "settings": $settings},
  "faults": {"pdo_missing_cycles": 8, "heartbeat_timeout_ms": 2000, "overrun_limit": 100000, "enable_timeout_ms": 10000},
  "estimator": {"velocity_cutoff_hz": $cutoff},
  "metrics": {"settle_s": 2, "window_s": $seconds},
  "persistence": {"state_dir": "$run/state", "save_interval_s": 0},
  "status": {"socket": "$sock", "control_group": "root"}
}
JSON
  local sim_pid=""
  if [ "$embedded" != 1 ]; then
    # The rig is held at the paper's initial state (rest at 19 mm) until the drive is enabled:
    # control starts from exactly that state, as `rigdrive-sim offline` does.
    echo '{"plant": {"x0": [0.019, 0, 0, 0, 0, 0, 0, 0]}, "hold_until_enabled": true}' >"$run/sim.json"
    # SCHED_FIFO just below rigdrived where allowed (chrt; best effort): in lock-step the loop
    # waits for the simulator, and the TCG guest is slow.
    chrt_cmd=()
    command -v chrt >/dev/null && chrt -f 49 true 2>/dev/null && chrt_cmd=(chrt -f 49)
    "${chrt_cmd[@]}" "$sim" run --bus "$iface" --lockstep --period-us "$period_us" --rpdo-timeout-ms 1000 \
      "${sim_canopen_args[@]}" --config "$run/sim.json" >"$run/sim.log" 2>&1 &
    sim_pid=$!
    pids+=("$sim_pid")
  fi
  record_args=()
  [ -z "$record_dir" ] || record_args=(--record "$record_dir/$name.csv")
  "$daemon" --config "$run/rigdrive.json" --foreground --metrics-json "$run/metrics.json" \
    "${record_args[@]}" >"$run/rigdrived.log" 2>&1 &
  daemon_pid=$!
  pids+=("$daemon_pid")

  echo
  echo "demo.sh: ===== $name: period ${period_us} us, bus $bus_name, ${seconds} s of control ====="
  wait_state DISARMED
  if [ "$canopen_boot" = 1 ]; then
    # The boot as rigdrived logged it (one line per node) and its status.
    grep -E "CANopen .*booted|drive torque unit" "$run/rigdrived.log" | sed 's/^.*\] /  /' || true
    status_json | field '"  canopen: " + ", ".join("%s %s (%d boot%s)" % (n, "booted" if v["booted"] else "NOT booted: " + v["message"], v["boots"], "" if v["boots"] == 1 else "s") for n, v in s["canopen"].items())' || true
  fi
  "$cli" arm --socket "$sock"
  wait_state RUNNING
  echo "   rig_s  state     rho[mm]  theta_dot  alpha_dot   u[mNm]  |Θ_f|     |Θ_g|"
  while :; do
    out=$(status_json | field '"%s\n%7.2f  %-8s %8.4f %10.4f %10.4f %8.3f  %-9.4g %-9.4g" % (s["metrics"]["complete"] or s["state"] != "RUNNING", s["metrics"]["running_s"], s["state"], s["x"][0]*1e3, s["x"][5], s["x"][7], s["u_nm"]*1e3, s["theta_f_norm"], s["theta_g_norm"])') || true
    [ -n "$out" ] && echo "${out#*$'\n'}"
    [ "${out%%$'\n'*}" = True ] && break
    kill -0 "$daemon_pid" 2>/dev/null || { echo "demo.sh: rigdrived exited"; tail -20 "$run/rigdrived.log"; exit 1; }
    sleep 1
  done
  status_json | "$py" -c '
import json, sys
s = json.load(sys.stdin)
s = s.get("result", s)
print("  state", s["state"], ("fault: " + ",".join(s["fault"]["causes"])) if s["fault"]["active"] else "")
t = s["timing"]
for h in ("wakeup_latency", "compute", "cycle_to_rpdo"):
    x = t[h]; print("  %-14s us: min %.1f mean %.1f p99 %d max %.1f (n=%d)" % (h, x["min_us"], x["mean_us"], x["p99_us"], x["max_us"], x["count"]))
print("  overruns %d (late starts %d, missed periods %d), cycles %d" % (t["overruns"], t["late_starts"], t["missed_periods"], t["cycles"]))
print("  bus: in %d out %d rejected %d dropped %d; rt: %s" % (s["bus"]["frames_in"], s["bus"]["frames_out"], s["bus"]["rejected"], s["bus"]["dropped"], "all applied" if s["rt"]["all_applied"] else "not all applied"))
if t["cycles"] and t["missed_periods"] > 0.01 * t["cycles"]:
    print("  WARNING: this computer did not keep the period: %d of %d periods skipped (%.1f %%), each a torque held"
          " over two periods; the figures below then say more about the load on the host than about the law"
          " (docs/daemon.md, \"Late cycles\")" % (t["missed_periods"], t["cycles"], 100.0 * t["missed_periods"] / t["cycles"]))
'
  kill -TERM "$daemon_pid"
  local rc=0
  wait "$daemon_pid" || rc=$?
  echo "demo.sh: $name: rigdrived exited with $rc after SIGTERM; Θ file: $(ls "$run/state" 2>/dev/null | tr '\n' ' ')"
  if [ -n "$sim_pid" ]; then kill -TERM "$sim_pid" 2>/dev/null || true; wait "$sim_pid" 2>/dev/null || true; fi
  [ "$rc" = 0 ] || { tail -5 "$run/rigdrived.log"; exit "$rc"; }
  [ -s "$run/metrics.json" ] || { echo "demo.sh: $name: no metrics written"; exit 1; }
}

names=("$controller")
[ "$controller" = pid ] || names+=(pid)
run_one "$controller" "$controller_settings"
[ "$controller" = pid ] || run_one pid '{}'

echo
echo "demo.sh: ===== metrics over ${seconds} s of control (speed errors after 2 s), period ${period_us} us, bus $bus_name ====="
"$py" - "$work" "$metrics_json" "${names[@]}" <<'PY'
import json, os, sys
work, out, names = sys.argv[1], sys.argv[2], sys.argv[3:]
runs = {n: json.load(open(os.path.join(work, n, "metrics.json"))) for n in names}
print("  %-22s" % "metric" + "".join("%18s" % n for n in names))
for k in runs[names[0]]:
    if k == "complete":
        continue
    print("  %-22s" % k + "".join("%18.6g" % runs[n][k] for n in names))
if out:
    with open(out + ".tmp", "w") as f:
        json.dump(runs, f, indent=2)
        f.write("\n")
    os.replace(out + ".tmp", out)
    print("demo.sh: metrics written to", out)
PY
if [ -n "$plot_dir" ] && [ -z "${RIGDRIVE_DEMO_INNER:-}" ]; then
  plot_runs "$plot_dir"
fi
