#!/usr/bin/env python3
"""Controller comparison of docs/control.md.

Runs `rigdrive-sim offline --controller NAME` for the paper's scenario and for a Monte Carlo of
plant parameters perturbed +-20% (the controllers keep their nominal design), prints Markdown
tables and writes the figures docs/figures/control-*.png and the raw results as JSON.

  scripts/compare_controllers.py --sim build/plant_sim/rigdrive-sim --runs 50

Runtime: about one second of CPU per Monte Carlo draw (all controllers), single process.
"""
import argparse
import csv
import json
import math
import os
import random
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from progress import Progress  # noqa: E402

CONTROLLERS = ["none", "pid", "afhinf-literal", "afhinf", "afhinf-nominal"]
# The paper's Theta_g(0) fails the loop check at every period (docs/control.md); these research
# laws are run unchecked so that the comparison can show what they do.
UNCHECKED = {"afhinf", "afhinf-literal"}
# Perturbed plant parameters (names of rigdrive-sim --set) and their nominal values.
# Geometry (D, d) stays nominal: +-20% of d alone would make the rotor larger than the shell.
NOMINAL = {"m": 0.708, "m_b": 7e-3, "I1": 5.9e-3, "I2": 1.9e-3, "K_r": 27.2, "K_t": 27.2,
           "K_tor": 4.69, "K_p": 2.7e5, "rho0": 1e-3, "e": 0.02, "mu": 0.3}
METRICS = ["rms_rho_m", "rms_radial_dev_m", "contact_fraction", "impacts",
           "rms_speed_err_theta", "rms_speed_err_alpha", "max_abs_u", "rms_du_dt",
           "theta_f_norm", "theta_g_norm"]
# A run "lost the speed" when the RMS rotor speed error after 2 s is as large as the reference
# itself (5 rpm = 0.524 rad/s); it "failed" when the simulation stopped with an error.
LOST_SPEED_RAD_S = 0.5


def run_sim(sim, controller, params, csv_path=None, duration=20.0, extra=()):
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
        jpath = f.name
    cmd = [sim, "offline", "--duration", str(duration), "--controller", controller,
           "--metrics-json", jpath]
    for k, v in params.items():
        cmd += ["--set", f"{k}={v:.9g}"]
    if csv_path:
        cmd += ["--csv", csv_path]
    if controller in UNCHECKED:
        cmd += ["--controller-set", "loop_check=false"]
    cmd += list(extra)
    p = subprocess.run(cmd, capture_output=True, text=True)
    try:
        with open(jpath) as f:
            m = json.load(f)
    except (OSError, json.JSONDecodeError):
        m = {"ok": False, "error": p.stderr.strip()}
    os.unlink(jpath)
    if p.returncode not in (0, 1):
        m = {"ok": False, "error": p.stderr.strip()}
    m["ok"] = bool(m.get("ok", False)) and p.returncode == 0
    return m


def status(m):
    if not m["ok"] or any(not math.isfinite(m.get(k, float("nan"))) for k in METRICS):
        return "failed"
    if m["rms_speed_err_alpha"] > LOST_SPEED_RAD_S:
        return "lost_speed"
    return "ok"


def fmt(v):
    if v == 0:
        return "0"
    a = abs(v)
    return f"{v:.3g}" if 1e-3 <= a < 1e4 else f"{v:.2e}"


def table_single(results):
    head = "| metric | " + " | ".join(CONTROLLERS) + " |"
    lines = [head, "|" + "---|" * (len(CONTROLLERS) + 1)]
    for k in METRICS:
        lines.append(f"| {k} | " + " | ".join(fmt(results[c].get(k, float('nan')))
                                               for c in CONTROLLERS) + " |")
    lines.append("| status | " + " | ".join(status(results[c]) for c in CONTROLLERS) + " |")
    return "\n".join(lines)


def table_mc(mc):
    lines = ["| metric | " + " | ".join(f"{c} mean / worst" for c in CONTROLLERS) + " |",
             "|" + "---|" * (len(CONTROLLERS) + 1)]
    for k in METRICS:
        cells = []
        for c in CONTROLLERS:
            vals = [m[k] for m in mc[c] if m["ok"] and math.isfinite(m.get(k, float("nan")))]
            if not vals:
                cells.append("n/a")
                continue
            cells.append(f"{fmt(sum(vals) / len(vals))} / {fmt(max(vals))}")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    for label in ("failed", "lost_speed"):
        lines.append(f"| runs {label} | " + " | ".join(
            str(sum(1 for m in mc[c] if status(m) == label)) + f" of {len(mc[c])}"
            for c in CONTROLLERS) + " |")
    return "\n".join(lines)


def read_csv(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) for r in rows] for k in rows[0].keys()}


def plots(traces, mc, outdir):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    shown = ["none", "pid", "afhinf", "afhinf-nominal"]
    omega = math.pi / 6
    # Figs 6/9: positions; Figs 7/10: velocities (tangential: stator and rotor speeds).
    for fname, keys, title in [
            ("control-states.png", ["rho", "theta", "phi", "alpha"], "positions (cf. paper Figs 6, 9)"),
            ("control-velocities.png", ["rho_dot", "theta_dot", "phi_dot", "alpha_dot"],
             "velocities (cf. paper Figs 7, 10)")]:
        fig, axes = plt.subplots(len(keys), len(shown), figsize=(4 * len(shown), 2.3 * len(keys)),
                                 sharex=True, squeeze=False)
        for j, c in enumerate(shown):
            d = traces[c]
            for i, k in enumerate(keys):
                ax = axes[i][j]
                ax.plot(d["t"], d[k], lw=0.7)
                if k in ("theta_dot", "alpha_dot"):
                    ax.axhline(omega, color="k", lw=0.6, ls="--")
                if k in ("theta", "alpha"):
                    ax.plot(d["t"], [omega * t for t in d["t"]], "k--", lw=0.6)
                if k == "rho":
                    ax.axhline(0.0195, color="r", lw=0.6, ls=":")
                ax.set_ylabel(k)
                if i == 0:
                    ax.set_title(c)
                if i == len(keys) - 1:
                    ax.set_xlabel("t [s]")
                if k in ("theta_dot", "alpha_dot"):
                    lo = min(min(d[k]), -0.5)
                    ax.set_ylim(max(lo, -3), min(max(max(d[k]), 1.5), 6))
        fig.suptitle(title + "; dashed: reference, dotted: shell (rho = delta)")
        fig.tight_layout()
        fig.savefig(os.path.join(outdir, fname), dpi=90)
        plt.close(fig)
    # Figs 8/11: radial motion: rotor centre orbit and (rho, rho_dot) phase portrait.
    fig, axes = plt.subplots(2, len(shown), figsize=(4 * len(shown), 8), squeeze=False)
    for j, c in enumerate(shown):
        d = traces[c]
        ang = [th + ph for th, ph in zip(d["theta"], d["phi"])]
        xs = [r * math.cos(a) for r, a in zip(d["rho"], ang)]
        ys = [r * math.sin(a) for r, a in zip(d["rho"], ang)]
        ax = axes[0][j]
        ax.plot(xs, ys, lw=0.4)
        circ = [2 * math.pi * i / 200 for i in range(201)]
        ax.plot([0.0195 * math.cos(a) for a in circ], [0.0195 * math.sin(a) for a in circ], "r:")
        ax.set_aspect("equal")
        ax.set_title(c + ": rotor centre [m]")
        ax = axes[1][j]
        ax.plot(d["rho"], d["rho_dot"], lw=0.4)
        ax.axvline(0.0195, color="r", ls=":")
        ax.set_xlabel("rho [m]")
        ax.set_ylabel("rho_dot [m/s]")
    fig.suptitle("radial motion (cf. paper Figs 8, 11); dotted: shell contact rho = delta")
    fig.tight_layout()
    fig.savefig(os.path.join(outdir, "control-radial.png"), dpi=90)
    plt.close(fig)
    # Torque commands.
    fig, axes = plt.subplots(len(CONTROLLERS), 1, figsize=(10, 1.8 * len(CONTROLLERS)), sharex=True)
    for ax, c in zip(axes, CONTROLLERS):
        ax.plot(traces[c]["t"], traces[c]["u"], lw=0.5)
        ax.set_ylabel(c + "\nu [N m]", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(os.path.join(outdir, "control-torque.png"), dpi=90)
    plt.close(fig)
    # Monte Carlo distributions.
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for ax, k, lab in zip(axes, ["rms_speed_err_alpha", "rms_rho_m", "contact_fraction"],
                          ["rms rotor speed error after 2 s [rad/s]", "rms rho [m]",
                           "contact fraction"]):
        data = [[m[k] for m in mc[c] if m["ok"]] or [float("nan")] for c in CONTROLLERS]
        ax.boxplot(data, labels=CONTROLLERS, whis=(0, 100))
        ax.set_title(lab + f" (n = {len(mc[CONTROLLERS[0]])})", fontsize=9)
        if k == "rms_speed_err_alpha":
            ax.set_yscale("log")
        ax.tick_params(axis="x", labelsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(outdir, "control-montecarlo.png"), dpi=90)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim", default="build/plant_sim/rigdrive-sim")
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--spread", type=float, default=0.2)
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--no-plots", action="store_true")
    a = ap.parse_args()
    if not os.access(a.sim, os.X_OK):
        print(f"compare_controllers: --sim '{a.sim}' is not an executable rigdrive-sim",
              file=sys.stderr)
        return 2
    if a.runs < 0 or not (0 <= a.spread < 1):
        print("compare_controllers: --runs must be >= 0 and --spread in [0, 1)", file=sys.stderr)
        return 2
    os.makedirs(a.out, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix="rigdrive-compare-")
    single, traces = {}, {}
    for c in CONTROLLERS:
        path = os.path.join(tmp, c + ".csv")
        single[c] = run_sim(a.sim, c, {}, csv_path=path)
        traces[c] = read_csv(path)
    rng = random.Random(a.seed)
    mc = {c: [] for c in CONTROLLERS}
    draws = []
    bar = Progress("monte carlo", a.runs * len(CONTROLLERS))
    for i in range(a.runs):
        params = {k: v * rng.uniform(1 - a.spread, 1 + a.spread) for k, v in NOMINAL.items()}
        draws.append(params)
        for c in CONTROLLERS:
            mc[c].append(run_sim(a.sim, c, params))
            bar.step()
    bar.finish()
    with open(os.path.join(a.out, "control-comparison.json"), "w") as f:
        json.dump({"paper_scenario": single, "monte_carlo": mc, "draws": draws,
                   "seed": a.seed, "spread": a.spread}, f, indent=1)
    print("### Paper scenario (nominal plant, 20 s)\n")
    print(table_single(single))
    print(f"\n### Monte Carlo: {a.runs} plants, parameters x U(1 - {a.spread}, 1 + {a.spread}), "
          f"seed {a.seed}\n")
    print(table_mc(mc))
    if not a.no_plots:
        plots(traces, mc, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
