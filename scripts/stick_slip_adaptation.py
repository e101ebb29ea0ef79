#!/usr/bin/env python3
"""Adaptation through a WOB step and a friction change (docs/stick-slip.md §8, issue 14 item 6).

The recommended controller against its frozen copy (gamma_f = gamma_g = 0) and the soft pid on
the shipped stick-slip scenario; severity and rms speed errors before (2-10 s) and after
(12-20 s) the change at 10 s, and ||Theta_f|| at the end.

  /usr/bin/python3 scripts/stick_slip_adaptation.py --sim build/plant_sim/rigdrive-sim
"""
import argparse
import csv
import json
import math
import os
import subprocess
import tempfile

SCENARIO = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "config", "scenarios",
                        "stick-slip.json")
RUNS = [("afhinf-nominal-torsion adaptive", "afhinf-nominal-torsion", []),
        ("afhinf-nominal-torsion frozen", "afhinf-nominal-torsion",
         ["--controller-set", "gamma_f=0", "--controller-set", "gamma_g=0"]),
        ("afhinf-nominal-torsion gamma_f x10", "afhinf-nominal-torsion",
         ["--controller-set", "gamma_f=90"]),
        ("pid soft (defaults)", "pid", ["--controller-set", "pid_kp=0.05",
                                        "--controller-set", "pid_ki=0.2"])]
# The scenario's own +30 % WOB step, and a friction change on top of it (mu_c 0.5 -> 0.4 at 10 s:
# a steeper velocity weakening the design did not see).
CHANGES = [("WOB +30 % at 10 s", []), ("WOB +30 % and mu_c 0.5 -> 0.4 at 10 s",
                                       ["--set-at", "10:bit_mu_coulomb=0.4"])]
W_REF = math.pi / 6


def window(rows, a, b):
    r = [x for x in rows if a <= float(x["t"]) < b]
    td = [float(x["theta_dot"]) for x in r]
    ad = [float(x["alpha_dot"]) for x in r]
    mean = sum(td) / len(td)
    sev = (max(td) - min(td)) / (2 * mean)
    rms = lambda v: math.sqrt(sum((s - W_REF) ** 2 for s in v) / len(v))  # noqa: E731
    # The rotor's angle lag behind the reference angle W_REF t (the reference starts at 0 at t = 0):
    # the offset a constant load leaves in a design with no integrator, which F-hat can learn.
    lag = sum(float(x["alpha"]) - W_REF * float(x["t"]) for x in r) / len(r)
    return sev, rms(td), rms(ad), lag


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sim", required=True)
    a = ap.parse_args()
    for dt in (0.001, 0.02):
        for change, cargs in CHANGES:
            print(f"\n{change}, T = {dt * 1e3:g} ms\n")
            print("| controller | severity before / after | rms θ̇ err before / after | "
                  "rms α̇ err before / after | mean α − α_r before / after [mrad] | "
                  "‖Θ_f‖ at 20 s |")
            print("|---|---|---|---|---|---|")
            for label, name, extra in RUNS:
                with tempfile.TemporaryDirectory() as d:
                    c, j = os.path.join(d, "r.csv"), os.path.join(d, "m.json")
                    p = subprocess.run([a.sim, "offline", "--scenario", SCENARIO, "--controller", name,
                                    "--dt-control", str(dt), "--csv", c, "--metrics-json", j] +
                                   extra + cargs, capture_output=True, text=True)
                    if p.returncode != 0:
                        print(f"| {label} | refused: {p.stderr.strip().splitlines()[0][:120]} "
                              "| | | | |")
                        continue
                    rows = list(csv.DictReader(open(c)))
                    m = json.load(open(j))
                b, f = window(rows, 2, 10), window(rows, 12, 20)
                print(f"| {label} | {b[0]:.3f} / {f[0]:.3f} | {b[1]:.4f} / {f[1]:.4f} | "
                      f"{b[2]:.4f} / {f[2]:.4f} | {b[3] * 1e3:.1f} / {f[3] * 1e3:.1f} | "
                      f"{m['theta_f_norm']:.3g} |")


if __name__ == "__main__":
    main()
