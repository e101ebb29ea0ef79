#!/usr/bin/env python3
"""Plots a rigdrive-sim offline CSV: rho(t), speeds, and the orbit of the rotor centre.

usage: plot_open_loop.py RUN.csv OUT.png [clearance_m]
"""
import csv
import math
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    if len(sys.argv) not in (3, 4):
        print(__doc__, file=sys.stderr)
        return 2
    delta = float(sys.argv[3]) if len(sys.argv) == 4 else 0.0195
    rows = list(csv.DictReader(open(sys.argv[1])))
    t = [float(r["t"]) for r in rows]
    rho = [float(r["rho"]) for r in rows]
    psi = [float(r["theta"]) + float(r["phi"]) for r in rows]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    ax[0].plot(t, [1e3 * r for r in rho], lw=0.6)
    ax[0].axhline(1e3 * delta, color="r", ls="--", lw=0.8, label="clearance delta")
    ax[0].set_xlabel("t [s]")
    ax[0].set_ylabel("rho [mm]")
    ax[0].legend()
    ax[1].plot(t, [float(r["theta_dot"]) for r in rows], lw=0.6, label="theta_dot (stator)")
    ax[1].plot(t, [float(r["alpha_dot"]) for r in rows], lw=0.6, label="alpha_dot (rotor)")
    ax[1].set_xlabel("t [s]")
    ax[1].set_ylabel("rad/s")
    ax[1].legend()
    ax[2].plot([1e3 * r * math.cos(p) for r, p in zip(rho, psi)],
               [1e3 * r * math.sin(p) for r, p in zip(rho, psi)], lw=0.3)
    c = [2 * math.pi * k / 200 for k in range(201)]
    ax[2].plot([1e3 * delta * math.cos(a) for a in c], [1e3 * delta * math.sin(a) for a in c],
               "r--", lw=0.8)
    ax[2].set_aspect("equal")
    ax[2].set_xlabel("x [mm]")
    ax[2].set_ylabel("y [mm]")
    ax[2].set_title("rotor centre orbit")
    fig.tight_layout()
    fig.savefig(sys.argv[2], dpi=90)
    return 0


if __name__ == "__main__":
    sys.exit(main())
