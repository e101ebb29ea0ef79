#!/bin/bash
# Memory, CPU and heap allocations of a 60 s run (issue 13, docs/performance.md):
#   rigdrived --bus sim at 1 kHz, armed, afhinf-nominal, SCHED_FIFO, for SECONDS s: peak RSS,
#   CPU share of one core (user + sys over wall time; the process includes the embedded
#   simulator thread; per thread too: rd-rt the loop, rd-sim the simulator, rigdrived the
#   non-RT main thread), heap allocations in the whole process (LD_PRELOAD counter
#   build/bench/tools/librigdrive_malloc_count.so) in total, after the first second, and in the
#   steady run from 1 s to SECONDS - 1 s (no status client; start-up and shut-down left out) by
#   thread;
#   the same with rt.lock_memory off; cyclictest at the same period, priority and CPU (the CPU
#   floor of a 1 kHz RT thread here); rigdrive-sim offline over SECONDS s of rig time: peak RSS.
# usage: bash scripts/resource_bench.sh [--build DIR] [--seconds S] [--json FILE]
set -euo pipefail
build=build
seconds=60
json=docs/figures/resources.json
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build="$2"; shift 2 ;;
    --seconds) seconds="$2"; shift 2 ;;
    --json) json="$2"; shift 2 ;;
    *) echo "resource_bench.sh: unknown argument '$1' (expected --build DIR, --seconds S, --json FILE)" >&2; exit 2 ;;
  esac
done
case "$seconds" in ''|*[!0-9]*) echo "resource_bench.sh: --seconds '$seconds' is not a whole number" >&2; exit 2 ;; esac
shim="$build/bench/tools/librigdrive_malloc_count.so"
for f in "$build/daemon/core/rigdrived" "$build/plant_sim/rigdrive-sim" "$shim"; do
  [ -e "$f" ] || { echo "resource_bench.sh: $f missing (build it first)" >&2; exit 1; }
done
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
shim=$(realpath "$shim")

# thread_cpu PID OUT: "comm utime+stime(ticks)" per thread of PID (names: rd-rt the RT loop,
# rd-sim the embedded simulator, rigdrived the main thread: status socket, logging, saves).
thread_cpu() {
  for t in /proc/"$1"/task/*; do
    printf '%s %s\n' "$(cat "$t/comm" 2>/dev/null)" "$(awk '{print $14 + $15}' "$t/stat" 2>/dev/null)"
  done > "$2"
}

daemon_run() {  # $1 = lock_memory true|false; prints "rss_kb user_s sys_s wall_s", the count,
  # and the per-thread CPU share over the window 2 s .. end - 1 s as "comm=share,..."
  cat > "$tmp/cfg.json" <<CFG
{"bus": {"interface": "sim"}, "loop": {"period_us": 1000},
 "rt": {"fifo_priority": 80, "cpu": 1, "lock_memory": $1},
 "controller": {"name": "afhinf-nominal", "settings": {"design": "sampled", "delay_periods": 0.5}},
 "persistence": {"state_dir": "$tmp/state", "save_interval_s": 0},
 "status": {"socket": "$tmp/rigdrive.sock"}, "log_level": "warn"}
CFG
  rm -f "$tmp/count"
  /usr/bin/time -f "%M %U %S %e" -o "$tmp/time" env LD_PRELOAD="$shim" \
    RIGDRIVE_MALLOC_COUNT_FILE="$tmp/count" RIGDRIVE_MALLOC_COUNT_UNTIL_S=$((seconds > 2 ? seconds - 1 : seconds)) \
    "$build/daemon/core/rigdrived" --config "$tmp/cfg.json" \
    --foreground --armed --latency-test $((seconds * 1000)) > /dev/null 2> "$tmp/log" &
  local timer=$! pid=""
  for _ in $(seq 50); do pid=$(pgrep -P "$timer" -x rigdrived || true); [ -n "$pid" ] && break; sleep 0.1; done
  local window=$((seconds > 4 ? seconds - 3 : 1)) shares=""
  if [ -n "$pid" ]; then
    sleep 2
    thread_cpu "$pid" "$tmp/t0"
    sleep "$window"
    thread_cpu "$pid" "$tmp/t1"
    shares=$(awk -v hz="$(getconf CLK_TCK)" -v w="$window" \
      'NR==FNR {a[$1]+=$2; next} {b[$1]+=$2} END {for (k in b) printf "%s%s=%.4f", (n++ ? "," : ""), k, (b[k]-a[k])/hz/w}' \
      "$tmp/t0" "$tmp/t1")
  fi
  wait "$timer"
  local by_thread
  by_thread=$(sed -n 's/^malloc_count_by_thread: *//p' "$tmp/count" | tr ' ' ',')
  echo "$(cat "$tmp/time") $(sed -n 's/malloc_count: total \([0-9]*\), after 1 s \([0-9]*\), steady \([0-9]*\)/\1 \2 \3/p' "$tmp/count") ${shares:-none} ${by_thread:-none}"
}

read -r rss user sys wall total late steady threads late_by_thread <<< "$(daemon_run true)"
read -r rss_nolock user_nl sys_nl wall_nl total_nl late_nl steady_nl threads_nl late_by_thread_nl <<< "$(daemon_run false)"
# The floor for any 1 kHz SCHED_FIFO thread on this kernel: cyclictest at the loop's period,
# priority and CPU does nothing but sleep to an absolute deadline and read the clock.
command -v cyclictest > /dev/null || { echo "resource_bench.sh: cyclictest missing (Debian rt-tests; scripts/setup.sh --tests installs it)" >&2; exit 1; }
/usr/bin/time -f "%U %S %e" -o "$tmp/time_ct" cyclictest -q -m -t 1 -l $((seconds * 1000)) \
  -i 1000 -p 80 -a 1 > /dev/null
read -r ct_user ct_sys ct_wall < "$tmp/time_ct"
/usr/bin/time -f "%M %U %S %e" -o "$tmp/time_sim" "$build/plant_sim/rigdrive-sim" offline \
  --duration "$seconds" --controller afhinf-nominal > /dev/null
read -r sim_rss sim_user sim_sys sim_wall < "$tmp/time_sim"

mkdir -p "$(dirname "$json")"
/usr/bin/python3 - "$json" <<PY
import json, sys
def shares(s):
    return {} if s == "none" else {k: float(v) for k, v in (kv.split("=") for kv in s.split(","))}
def counts(s):
    # Threads that allocated nothing after 1 s are not in the shim's list: the RT loop's is 0.
    c = {} if s == "none" else {k: int(v) for k, v in (kv.split("=") for kv in s.split(","))}
    c.setdefault("rd-rt", 0)
    return c
cpu = ($user + $sys) / $wall
cpu_nl = ($user_nl + $sys_nl) / $wall_nl
r = {
  "seconds": $seconds,
  "rigdrived": {"lock_memory": True, "peak_rss_kb": $rss, "user_s": $user, "sys_s": $sys,
                "wall_s": $wall, "cpu_share_of_one_core": cpu,
                "allocations_total": $total, "allocations_after_1s": $late,
                "allocations_steady": $steady, "allocations_steady_window_s": [1, $seconds - 1],
                "allocations_steady_by_thread": counts("$late_by_thread"),
                "thread_cpu_share_of_one_core": shares("$threads")},
  "rigdrived_no_mlock": {"lock_memory": False, "peak_rss_kb": $rss_nolock, "user_s": $user_nl,
                         "sys_s": $sys_nl, "wall_s": $wall_nl, "cpu_share_of_one_core": cpu_nl,
                         "allocations_total": $total_nl, "allocations_after_1s": $late_nl,
                         "allocations_steady": $steady_nl,
                         "allocations_steady_by_thread": counts("$late_by_thread_nl"),
                         "thread_cpu_share_of_one_core": shares("$threads_nl")},
  "cyclictest": {"period_us": 1000, "fifo_priority": 80, "cpu": 1, "user_s": $ct_user,
                 "sys_s": $ct_sys, "wall_s": $ct_wall,
                 "cpu_share_of_one_core": ($ct_user + $ct_sys) / $ct_wall},
  "rigdrive_sim_offline": {"rig_s": $seconds, "peak_rss_kb": $sim_rss, "user_s": $sim_user,
                           "wall_s": $sim_wall},
}
# The daemon's own threads: everything but the embedded simulator (rd-sim), which stands in for
# the rig and is not there on one.
for k in ("rigdrived", "rigdrived_no_mlock"):
    t = r[k]["thread_cpu_share_of_one_core"]
    if t:
        r[k]["daemon_threads_share_of_one_core"] = sum(v for n, v in t.items() if n != "rd-sim")
json.dump(r, open(sys.argv[1], "w"), indent=1)
print(json.dumps(r, indent=1))
PY
