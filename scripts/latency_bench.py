#!/usr/bin/python3
"""The RT loop's wake-up latency against cyclictest, natively (issue 13, docs/performance.md).

Rounds of, interleaved in time:
  1. rigdrived --bus sim --armed --latency-test N   (quiet: no status client)
  2. cyclictest -l N -i PERIOD -p PRIO -a CPU -m     (same period, priority, affinity)
  3. rigdrived as 1, with 50 clients subscribed at 50 Hz and 10 polling `status` back to back
The histograms of each kind are summed over the rounds; p50/p99/p99.9 are upper bin edges (1 us
bins, as the daemon's own quantiles), max the largest sample. Writes JSON and the histogram PNG.

  /usr/bin/python3 scripts/latency_bench.py --build build --cycles 20000 --rounds 3
Needs root (SCHED_FIFO, mlockall) and cyclictest (Debian rt-tests).
"""
import argparse
import json
import os
import platform
import socket
import subprocess
import sys
import tempfile
import threading
import time


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--build", default="build", help="build directory (default build)")
    p.add_argument("--cycles", type=int, default=20000, help="cycles per run (default 20000)")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    p.add_argument("--period-us", type=int, default=1000)
    p.add_argument("--priority", type=int, default=80)
    p.add_argument("--cpu", type=int, default=1)
    p.add_argument("--subscribers", type=int, default=50)
    p.add_argument("--pollers", type=int, default=10)
    p.add_argument("--json", default="docs/figures/latency.json")
    p.add_argument("--png", default="docs/figures/latency.png")
    a = p.parse_args(argv)
    for name in ("cycles", "rounds", "period_us", "priority"):
        if getattr(a, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    return a


def quantiles(bins, maximum):
    """bins: {low_us: count}. Upper bin edge of p50, p99, p99.9 (1 us bins below 1 ms)."""
    total = sum(bins.values())
    out = {"count": total, "max_us": maximum}
    for name, q in (("p50_us", 0.5), ("p99_us", 0.99), ("p999_us", 0.999)):
        acc, val = 0, None
        for low in sorted(bins):
            acc += bins[low]
            if acc >= q * total:
                val = low + 1 if low < 1000 else low + 100
                break
        out[name] = val
    return out


def merge(dst, src):
    for k, v in src.items():
        dst[k] = dst.get(k, 0) + v


def daemon_config(tmp, a):
    cfg = {
        "bus": {"interface": "sim"},
        "loop": {"period_us": a.period_us},
        "rt": {"fifo_priority": a.priority, "cpu": a.cpu, "lock_memory": True},
        "controller": {"name": "afhinf-nominal",
                       "settings": {"design": "sampled", "delay_periods": 0.5}},
        "persistence": {"state_dir": os.path.join(tmp, "state"), "save_interval_s": 0},
        "status": {"socket": os.path.join(tmp, "rigdrive.sock"),
                   "max_clients": a.subscribers + a.pollers + 4},
        "log_level": "warn",
    }
    path = os.path.join(tmp, "rigdrive.json")
    with open(path, "w") as f:
        json.dump(cfg, f)
    return path, cfg["status"]["socket"]


class Load:
    """Subscribers at 50 Hz and pollers as fast as they can, on threads of this process."""

    def __init__(self, sock_path, subscribers, pollers):
        self.stop = threading.Event()
        self.pushes = 0
        self.polls = 0
        self.errors = 0
        self.error_texts = set()
        self.lock = threading.Lock()
        self.threads = [threading.Thread(target=self.subscriber, args=(sock_path,), daemon=True)
                        for _ in range(subscribers)]
        self.threads += [threading.Thread(target=self.poller, args=(sock_path,), daemon=True)
                         for _ in range(pollers)]

    def connect(self, path):
        deadline = time.monotonic() + 10
        while True:  # the daemon binds its socket a little after start
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                s.connect(path)
                return s, s.makefile("rb")
            except OSError:
                s.close()
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    def subscriber(self, path):
        self.session(path, b'{"id":1,"method":"subscribe","params":{"rate_hz":50}}\n', None)

    def poller(self, path):
        self.session(path, None, b'{"id":2,"method":"status"}\n')

    def session(self, path, first, each):
        """Sends `first` once, then `each` before every line read; counts the lines read. The
        daemon's exit at the end of the run resets the connection: not an error once it ran."""
        n = 0
        try:
            s, f = self.connect(path)
            if first:
                s.sendall(first)
            while not self.stop.is_set():
                if each:
                    s.sendall(each)
                if not f.readline():
                    break
                n += 1
        except OSError as e:
            if n == 0:
                with self.lock:
                    self.errors += 1
                    self.error_texts.add(str(e))
        with self.lock:
            if first:
                self.pushes += n
            else:
                self.polls += n

    def start(self):
        for t in self.threads:
            t.start()

    def finish(self):
        self.stop.set()
        for t in self.threads:
            t.join(timeout=2)


def run_daemon(a, cfg_path, sock_path, load):
    exe = os.path.join(a.build, "daemon/core/rigdrived")
    cmd = [exe, "--config", cfg_path, "--foreground", "--armed", "--latency-test", str(a.cycles)]
    if os.path.exists(sock_path):
        os.unlink(sock_path)  # left by the previous run: clients must not race to it
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    clients = None
    if load:
        for _ in range(500):
            if os.path.exists(sock_path):
                break
            time.sleep(0.01)
        clients = Load(sock_path, a.subscribers, a.pollers)
        clients.start()
    out, err = p.communicate(timeout=a.cycles * a.period_us / 1e6 * 5 + 60)
    if clients:
        clients.finish()
    if p.returncode != 0:
        sys.exit(f"latency_bench: rigdrived exited {p.returncode}: {err[-2000:]}")
    j = json.loads(out.strip().splitlines()[-1])
    if clients:
        j["load"] = {"pushes": clients.pushes, "polls": clients.polls, "errors": clients.errors,
                     "error_texts": sorted(clients.error_texts)}
    return j


def run_cyclictest(a):
    cmd = ["cyclictest", "-q", "-m", "-t", "1", "-l", str(a.cycles), "-i", str(a.period_us),
           "-p", str(a.priority), "-a", str(a.cpu), "-h", "20000"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"latency_bench: {' '.join(cmd)} exited {r.returncode}: {r.stderr[-2000:]}")
    bins, maximum = {}, None
    for line in r.stdout.splitlines():
        if line.startswith("# Max Latencies:"):
            maximum = float(line.split()[3])
        elif line and line[0].isdigit():
            us, count = line.split()[:2]
            if int(count):
                bins[int(us)] = int(count)
    return bins, maximum


def bins_of(h):
    return {int(low): int(c) for low, c in h["bins"]}


def machine():
    model = cores = ""
    for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
        if line.startswith("Model name:"):
            model = line.split(":", 1)[1].strip()
        if line.startswith("CPU(s):"):
            cores = line.split(":", 1)[1].strip()
    return {"cpu": model, "cpus": cores, "kernel": platform.release(),
            "loadavg_start": os.getloadavg()}


def plot(result, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for key, label in (("cyclictest", "cyclictest"), ("loop_quiet", "rigdrived loop"),
                       ("loop_loaded", "rigdrived loop, 60 status clients")):
        bins = {int(k): v for k, v in result[key]["bins"].items()}
        xs = sorted(bins)
        q = result[key]["wakeup"]
        ax.step(xs, [bins[x] for x in xs], where="post",
                label=f"{label} (p99 {q['p99_us']} us, max {q['max_us']:.0f} us)")
    ax.set_yscale("log")
    ax.set_xscale("symlog", linthresh=100)
    ax.set_xlim(left=0)
    ax.set_xlabel("wake-up latency [us] (linear to 100 us, then log; the loop's bins are 100 us "
                  "wide from 1 ms, its last bin is >= 20 ms)", fontsize=8)
    ax.set_ylabel("cycles")
    m = result["machine"]
    ax.set_title(f"1 ms, SCHED_FIFO {result['priority']}, CPU {result['cpu']}: {m['cpu']}, "
                 f"kernel {m['kernel']}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(png) or ".", exist_ok=True)
    fig.savefig(png, dpi=120)


def main(argv):
    a = parse_args(argv)
    if os.geteuid() != 0:
        sys.exit("latency_bench: needs root (SCHED_FIFO priority and mlockall)")
    result = {"machine": machine(), "period_us": a.period_us, "priority": a.priority,
              "cpu": a.cpu, "cycles_per_run": a.cycles, "rounds": a.rounds}
    acc = {k: {"bins": {}, "max": 0.0} for k in ("cyclictest", "loop_quiet", "loop_loaded")}
    comp = {k: {"bins": {}, "max": 0.0} for k in ("loop_quiet", "loop_loaded")}
    own = {k: {"bins": {}, "max": 0.0} for k in ("loop_quiet", "loop_loaded")}
    loads = []
    with tempfile.TemporaryDirectory() as tmp:
        cfg_path, sock_path = daemon_config(tmp, a)
        for r in range(a.rounds):
            for kind in ("loop_quiet", "cyclictest", "loop_loaded"):
                print(f"latency_bench: round {r + 1}/{a.rounds}: {kind}", file=sys.stderr)
                if kind == "cyclictest":
                    bins, mx = run_cyclictest(a)
                else:
                    j = run_daemon(a, cfg_path, sock_path, kind == "loop_loaded")
                    if not j["rt"]["all_applied"]:
                        sys.exit(f"latency_bench: RT settings not applied: {j['rt']}")
                    bins, mx = bins_of(j["wakeup_latency"]), j["wakeup_latency"]["max_us"]
                    merge(comp[kind]["bins"], bins_of(j["sync_to_rpdo"]))
                    comp[kind]["max"] = max(comp[kind]["max"], j["sync_to_rpdo"]["max_us"])
                    merge(own[kind]["bins"], bins_of(j["samples_to_rpdo"]))
                    own[kind]["max"] = max(own[kind]["max"], j["samples_to_rpdo"]["max_us"])
                    if "load" in j:
                        loads.append(j["load"])
                merge(acc[kind]["bins"], bins)
                acc[kind]["max"] = max(acc[kind]["max"], mx or 0.0)
    result["machine"]["loadavg_end"] = os.getloadavg()
    for k, v in acc.items():
        result[k] = {"wakeup": quantiles(v["bins"], v["max"]),
                     "bins": {str(b): c for b, c in sorted(v["bins"].items())}}
    for k, v in comp.items():
        result[k]["sync_to_rpdo"] = quantiles(v["bins"], v["max"])
    for k, v in own.items():
        result[k]["samples_to_rpdo"] = quantiles(v["bins"], v["max"])
    result["loop_loaded"]["load"] = loads
    c, q, l = (result[k]["wakeup"] for k in ("cyclictest", "loop_quiet", "loop_loaded"))
    result["ratios"] = {
        "loop_p99_over_cyclictest": q["p99_us"] / c["p99_us"],
        "loop_max_over_cyclictest": q["max_us"] / c["max_us"],
        "loaded_p99_over_quiet": l["p99_us"] / q["p99_us"],
    }
    os.makedirs(os.path.dirname(a.json) or ".", exist_ok=True)
    with open(a.json, "w") as f:
        json.dump(result, f, indent=1)
    plot(result, a.png)
    for k in ("cyclictest", "loop_quiet", "loop_loaded"):
        w = result[k]["wakeup"]
        extra = ""
        if "sync_to_rpdo" in result[k]:
            s = result[k]["sync_to_rpdo"]
            o = result[k]["samples_to_rpdo"]
            extra = (f"  SYNC->RPDO p50 {s['p50_us']} p99 {s['p99_us']} max {s['max_us']:.0f}"
                     f"  samples->RPDO p50 {o['p50_us']} p99 {o['p99_us']} max {o['max_us']:.0f}")
        print(f"{k:12s} wake-up p50 {w['p50_us']} p99 {w['p99_us']} p99.9 {w['p999_us']} "
              f"max {w['max_us']:.0f} us{extra}")
    print(json.dumps(result["ratios"]))


if __name__ == "__main__":
    main(sys.argv[1:])
