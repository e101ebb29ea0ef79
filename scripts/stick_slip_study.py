#!/usr/bin/env python3
"""Stick-slip comparison of docs/stick-slip.md (issue 14, item 5).

Runs `rigdrive-sim offline --scenario config/scenarios/stick-slip.json --controller NAME` at 1 ms
and 20 ms for the compared controllers, then a Monte Carlo of the bit parameters (mu_s, mu_c,
gamma_b, WOB and its step each times an independent U(0.8, 1.2), fixed seed; mu_c is capped at
mu_s, which the model requires). Prints Markdown tables; raw results as JSON with --json.

  /usr/bin/python3 scripts/stick_slip_study.py --sim build/plant_sim/rigdrive-sim --runs 20
"""
import argparse
import json
import os
import random
import statistics
import subprocess
import tempfile

SCENARIO = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "config", "scenarios",
                        "stick-slip.json")
# (label, controller, extra arguments)
CONTROLLERS = [
    ("pid stiff (scenario's)", "pid", []),
    ("pid soft (defaults)", "pid", ["--controller-set", "pid_kp=0.05",
                                    "--controller-set", "pid_ki=0.2"]),
    ("pid-softspeed", "pid-softspeed", []),
    ("afhinf-nominal (as it stands)", "afhinf-nominal", []),
    ("afhinf-nominal-whirl", "afhinf-nominal-whirl", []),
    ("afhinf-nominal-torsion", "afhinf-nominal-torsion", []),
]
PERIODS = [0.001, 0.02]
KEYS = ["stick_slip_severity", "stuck_fraction", "bit_speed_peak_ratio", "rms_speed_err_theta",
        "rms_speed_err_alpha", "rms_torque_nm", "max_abs_u", "rms_du_dt"]


def run(sim, controller, dt, extra, params=None):
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
        path = f.name
    cmd = [sim, "offline", "--scenario", SCENARIO, "--controller", controller, "--dt-control",
           str(dt), "--metrics-json", path] + extra
    for k, v in (params or {}).items():
        cmd += ["--set", f"{k}={v:.9g}"] if not k.startswith("@") else ["--set-at", v]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode == 2:
        os.unlink(path)
        return {"refused": p.stderr.strip().splitlines()[0]}
    with open(path) as f:
        m = json.load(f)
    os.unlink(path)
    return {k: m.get(k) for k in KEYS + ["fault_periods", "impacts"]}


def fmt(v):
    return "–" if v is None else f"{v:.3g}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sim", required=True)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=14)
    ap.add_argument("--json")
    a = ap.parse_args()
    out = {"nominal": {}, "mc": {}}
    print("| controller | T | severity | stuck | peak ratio | rms θ̇ err | rms α̇ err | rms u | max |u| | rms du/dt |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, name, extra in CONTROLLERS:
        for dt in PERIODS:
            m = run(a.sim, name, dt, extra)
            out["nominal"][f"{label}@{dt}"] = m
            if "refused" in m:
                print(f"| {label} | {dt*1e3:g} ms | refused by the loop check | | | | | | | |")
                continue
            print(f"| {label} | {dt*1e3:g} ms | " + " | ".join(fmt(m.get(k)) for k in KEYS) + " |")
    rng = random.Random(a.seed)
    draws = []
    for _ in range(a.runs):
        f = {k: rng.uniform(0.8, 1.2) for k in ("mu_s", "mu_c", "gamma", "wob")}
        mu_s = 0.8 * f["mu_s"]
        mu_c = min(0.5 * f["mu_c"], mu_s)
        draws.append({"bit_mu_static": mu_s, "bit_mu_coulomb": mu_c,
                      "bit_gamma_s_per_rad": 0.9 * f["gamma"], "bit_wob_n": 5.0 * f["wob"],
                      "@step": f"10:bit_wob_n={6.5 * f['wob']:.9g}"})
    print()
    print(f"Monte Carlo, {a.runs} draws (seed {a.seed}): median / worst")
    print()
    print("| controller | T | severity | stuck fraction | rms θ̇ err | rms α̇ err | runs stuck |")
    print("|---|---|---|---|---|---|---|")
    for label, name, extra in CONTROLLERS:
        for dt in PERIODS:
            rs = [run(a.sim, name, dt, extra, d) for d in draws]
            out["mc"][f"{label}@{dt}"] = [dict(r, params=d) for r, d in zip(rs, draws)]
            if any("refused" in r for r in rs):
                print(f"| {label} | {dt*1e3:g} ms | refused by the loop check | | | | |")
                continue

            def col(k, rs=rs):
                v = [r[k] if r.get(k) is not None else float("inf") for r in rs]
                return f"{statistics.median(v):.3g} / {max(v):.3g}"
            stuck = sum(1 for r in rs if r["stuck_fraction"] > 0)
            print(f"| {label} | {dt*1e3:g} ms | {col('stick_slip_severity')} | "
                  f"{col('stuck_fraction')} | {col('rms_speed_err_theta')} | "
                  f"{col('rms_speed_err_alpha')} | {stuck} of {len(rs)} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, separators=(",", ":"))


if __name__ == "__main__":
    main()
