#!/usr/bin/env python3
"""Bit speed and torques against time on the shipped stick-slip scenario (docs/stick-slip.md §7,
issue 14 item 7): one figure per control period, one row per controller; left the bit (stator)
speed theta_dot with the 5 rpm set speed, right the motor torque u and the bit-rock torque T_bit
(the CSV's columns). Needs matplotlib (Debian python3-matplotlib).

  /usr/bin/python3 scripts/stick_slip_figures.py --sim build/plant_sim/rigdrive-sim --out docs/figures
"""
import argparse
import csv
import math
import os
import subprocess
import tempfile
import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

SCENARIO = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "config", "scenarios",
                        "stick-slip.json")
SOFT = ["--controller-set", "pid_kp=0.05", "--controller-set", "pid_ki=0.2"]
CONTROLLERS = [("pid stiff (scenario's)", "pid", []),
               ("pid soft (defaults)", "pid", SOFT),
               ("pid-softspeed", "pid-softspeed", []),
               ("afhinf-nominal (as it stands)", "afhinf-nominal", []),
               ("afhinf-nominal-torsion (recommended)", "afhinf-nominal-torsion", [])]
W_REF = math.pi / 6  # 5 rpm


def run(sim, name, dt, extra):
    """The run's CSV rows as columns, or the refusal message."""
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "r.csv")
        p = subprocess.run([sim, "offline", "--scenario", SCENARIO, "--controller", name,
                            "--dt-control", str(dt), "--csv", path] + extra,
                           capture_output=True, text=True)
        if p.returncode != 0:
            return None, p.stderr.strip().splitlines()[0]
        cols = {"t": [], "theta_dot": [], "u": [], "T_bit": []}
        with open(path) as f:
            for row in csv.DictReader(f):
                for k in cols:
                    cols[k].append(float(row[k]))
        return cols, None


def figure(sim, dt, out_dir):
    fig, axes = plt.subplots(len(CONTROLLERS), 2, figsize=(12, 2.3 * len(CONTROLLERS)),
                             sharex=True, squeeze=False)
    for i, (label, name, extra) in enumerate(CONTROLLERS):
        cols, refused = run(sim, name, dt, extra)
        left, right = axes[i]
        if cols is None:
            left.text(0.02, 0.5, f"{label}: refused by the loop check\n" +
                      textwrap.fill(refused, 95), ha="left", va="center",
                      transform=left.transAxes, fontsize=8)
            left.axis("off")
            right.axis("off")
            continue
        left.plot(cols["t"], cols["theta_dot"], lw=0.7, color="tab:blue")
        left.axhline(W_REF, color="k", lw=0.6, ls="--")
        left.axhline(0.0, color="tab:red", lw=0.5)
        left.set_ylabel("bit speed dθ/dt [rad/s]", fontsize=8)
        left.set_title(label, fontsize=9, loc="left")
        right.plot(cols["t"], cols["u"], lw=0.7, color="tab:green", label="motor u")
        right.plot(cols["t"], cols["T_bit"], lw=0.7, color="tab:orange", label="bit T_b")
        right.set_ylabel("torque [N·m]")
        if i == 0:
            right.legend(loc="upper right", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]  (WOB 5 N → 6.5 N at 10 s)")
    fig.suptitle(f"Stick-slip scenario, control period {dt * 1e3:g} ms "
                 "(config/scenarios/stick-slip.json)", fontsize=10)
    fig.tight_layout()
    path = os.path.join(out_dir, f"stick-slip-{dt * 1e3:g}ms.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print("wrote", path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim", required=True, help="the rigdrive-sim binary")
    ap.add_argument("--out", default="docs/figures", help="output directory")
    a = ap.parse_args()
    if not os.access(a.sim, os.X_OK):
        ap.error(f"--sim {a.sim}: not an executable")
    os.makedirs(a.out, exist_ok=True)
    for dt in (0.001, 0.02):
        figure(a.sim, dt, a.out)


if __name__ == "__main__":
    main()
