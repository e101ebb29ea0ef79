#!/usr/bin/env python3
"""Control across loop periods (docs/control.md, "Results across periods").

Runs the paper scenario (20 s, rigdrive-sim offline) at T = 1, 2, 5, 10, 20, 50 ms for pid, the
recommended adaptive controller (afhinf-nominal, sampled design) and its whirl variant, each
adaptive one with the adaptation on and frozen (gamma_f = gamma_g = 0), plus the paper's
continuous-time gains (design=paper, unchecked) for reference; then the +-20 % Monte Carlo of
compare_controllers.py at 20 ms. Prints Markdown tables, writes docs/figures/period-study.json
and docs/figures/period-study.png.

  /usr/bin/python3 scripts/period_study.py --sim build/plant_sim/rigdrive-sim [--runs 50]
"""
import argparse
import json
import math
import os
import random
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from compare_controllers import NOMINAL, LOST_SPEED_RAD_S, fmt, run_sim  # noqa: E402
from progress import Progress  # noqa: E402

PERIODS_MS = [1, 2, 5, 10, 20, 50]
FROZEN = ["--controller-set", "gamma_f=0", "--controller-set", "gamma_g=0"]
# The shipped configuration's design delay (config/rigdrive.json): half a period.
SHIPPED = ["--controller-set", "delay_periods=0.5"]
# (label, controller, extra arguments)
VARIANTS = [
    ("pid", "pid", []),
    ("afhinf-nominal (shipped: delay_periods=0.5)", "afhinf-nominal", SHIPPED),
    ("afhinf-nominal (shipped) frozen", "afhinf-nominal", SHIPPED + FROZEN),
    ("afhinf-nominal delay_periods=0", "afhinf-nominal", []),
    ("afhinf-nominal-whirl (delay_periods=0.5)", "afhinf-nominal-whirl", SHIPPED),
    ("afhinf-nominal-whirl frozen", "afhinf-nominal-whirl", SHIPPED + FROZEN),
    ("afhinf-nominal design=paper (unchecked)", "afhinf-nominal",
     ["--controller-set", "design=paper", "--controller-set", "loop_check=false"]),
]
MONTE_CARLO = [0, 1, 3, 4]  # indices into VARIANTS
METRICS = ["rms_speed_err_alpha", "rms_speed_err_theta", "rms_du_dt", "torque_limit_fraction",
           "impacts", "rms_rho_m", "theta_f_norm"]


def period_args(t_s):
    return ["--dt-control", f"{t_s:g}", "--controller-set", f"period_s={t_s:g}"]


def run(sim, controller, extra, t_s, params=None):
    m = run_sim(sim, controller, params or {}, extra=period_args(t_s) + extra)
    err = m.get("error", "")
    if not m["ok"] and " ms: " in err and ("margin" in err or "unstable" in err):
        m["refused"] = True  # the loop check of make_controller (exit 2, message names T)
    return m


def cell(m, k):
    if m.get("refused"):
        return "refused"
    if not m["ok"]:
        return "failed"
    return fmt(m.get(k, float("nan")))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sim", default="build/plant_sim/rigdrive-sim")
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--spread", type=float, default=0.2)
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--no-plots", action="store_true")
    a = ap.parse_args()

    results = {label: {} for label, _, _ in VARIANTS}
    for label, ctl, extra in VARIANTS:
        for t_ms in PERIODS_MS:
            results[label][t_ms] = run(a.sim, ctl, extra, t_ms * 1e-3)
            print(f"{label} T={t_ms} ms: " + ", ".join(
                f"{k}={cell(results[label][t_ms], k)}" for k in METRICS[:4]), file=sys.stderr)

    for k in METRICS:
        print(f"\n#### {k}\n")
        print("| controller | " + " | ".join(f"{t} ms" for t in PERIODS_MS) + " |")
        print("|---|" + "---|" * len(PERIODS_MS))
        for label, _, _ in VARIANTS:
            print(f"| {label} | " + " | ".join(cell(results[label][t], k) for t in PERIODS_MS)
                  + " |")

    # Monte Carlo at 20 ms: the plants of compare_controllers.py (same seed and spread).
    rng = random.Random(a.seed)
    plants = [{k: v * rng.uniform(1 - a.spread, 1 + a.spread) for k, v in NOMINAL.items()}
              for _ in range(a.runs)]
    mc = {}
    bar = Progress("monte carlo 20 ms", len(MONTE_CARLO) * len(plants))
    for label, ctl, extra in (VARIANTS[i] for i in MONTE_CARLO):
        runs = []
        for p in plants:
            runs.append(run(a.sim, ctl, extra, 0.02, p))
            bar.step()
        ok = [r for r in runs if r["ok"]]
        mc[label] = {
            "failed": len(runs) - len(ok),
            "lost_speed": sum(1 for r in ok if r["rms_speed_err_alpha"] > LOST_SPEED_RAD_S),
            "impacts_runs": sum(1 for r in ok if r.get("impacts", 0) > 0),
        }
        for k in METRICS:
            vals = [r[k] for r in ok if math.isfinite(r.get(k, float("nan")))]
            mc[label][k] = {"mean": sum(vals) / len(vals) if vals else float("nan"),
                            "worst": max(vals) if vals else float("nan")}
    bar.finish()
    print(f"\n#### Monte Carlo at 20 ms: {a.runs} plants x U({1 - a.spread:g}, "
          f"{1 + a.spread:g}), seed {a.seed}\n")
    print("| metric | " + " | ".join(mc) + " |")
    print("|---|" + "---|" * len(mc))
    for k in METRICS:
        print(f"| {k} (mean / worst) | " + " | ".join(
            f"{fmt(mc[l][k]['mean'])} / {fmt(mc[l][k]['worst'])}" for l in mc) + " |")
    for k in ["failed", "lost_speed", "impacts_runs"]:
        print(f"| runs {k} | " + " | ".join(f"{mc[l][k]} of {a.runs}" for l in mc) + " |")

    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "period-study.json"), "w") as f:
        json.dump({"periods_ms": PERIODS_MS,
                   "results": {l: {str(t): r for t, r in v.items()} for l, v in results.items()},
                   "monte_carlo_20ms": mc}, f, indent=1, sort_keys=True)
    if a.no_plots:
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for label, _, _ in VARIANTS:
        for ax, k in zip(axes, ["rms_speed_err_alpha", "rms_speed_err_theta", "rms_du_dt"]):
            xs = [t for t in PERIODS_MS if results[label][t]["ok"]]
            ys = [max(results[label][t][k], 1e-6) for t in xs]
            ax.plot(xs, ys, "o-" if "frozen" not in label else "x--", label=label)
    for ax, k in zip(axes, ["rms α̇ error [rad/s]", "rms θ̇ error [rad/s]", "rms du/dt [N·m/s]"]):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("control period T [ms]")
        ax.set_ylabel(k)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("Paper scenario (20 s) across loop periods; refused designs not plotted")
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "period-study.png"), dpi=110)


if __name__ == "__main__":
    main()
