#!/usr/bin/python3
"""Whirl-damping study (docs/whirl-damping.md): runs tests/whirl/whirl_study (built in a build dir) and writes
docs/figures/whirl-{tradeoff,energy}.png, docs/figures/whirl-results.json and markdown tables
on stdout (pasted into docs/whirl-damping.md). About a minute of CPU in total.

usage: scripts/whirl_study.py [--bin build-whirl/tests/whirl/whirl_study] [--mc 50]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIG = os.path.join(ROOT, "docs", "figures")
CONTROLLERS = ["none", "afhinf", "afhinf-whirl", "afhinf-nominal", "afhinf-nominal-whirl", "pid",
               "pid-whirl"]


def run(binary, controller, cset=(), pset=(), extra=()):
    cmd = [binary, "--controller", controller]
    for c in cset:
        cmd += ["--cset", c]
    for p in pset:
        cmd += ["--pset", p]
    cmd += list(extra)
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return [json.loads(line) for line in out.splitlines() if line.strip()]


def row(name, j):
    return "| %s | %.2f | %d | %.3f | %.3f | %.4f | %.1f %% |" % (
        name, 1e3 * j["rms_rho_m"], j["impacts"], j["rms_speed_err_theta"],
        j["rms_speed_err_alpha"], j["max_abs_u"], 100 * j["share_at_limit"])


HDR = ("| controller | RMS ρ [mm] | impacts | θ̇ err [rad/s] | α̇ err [rad/s] | max abs u [N·m] "
       "| at limit |\n|---|---|---|---|---|---|---|")


def goal_met(j):
    return (j["ok"] and j["rms_rho_m"] <= 0.006 and j["impacts"] == 0 and
            j["max_abs_u"] <= 0.1 + 1e-12 and j["rms_speed_err_alpha"] <= 0.3)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(ROOT, "build-whirl", "tests", "whirl",
                                                  "whirl_study"))
    ap.add_argument("--mc", type=int, default=50)
    a = ap.parse_args()
    os.makedirs(FIG, exist_ok=True)
    res = {}

    # 1. The paper's scenario, 20 s, default settings.
    tmp = tempfile.mkdtemp()
    base = {}
    for c in CONTROLLERS:
        base[c] = run(a.bin, c, extra=["--csv", os.path.join(tmp, c + ".csv")])[0]
    res["scenario"] = base
    print("## Paper's scenario, 20 s\n\n" + HDR)
    for c in CONTROLLERS:
        print(row(c, base[c]) + (" goal met" if goal_met(base[c]) else ""))

    print("\n## Whirl-energy bookkeeping [mJ] over 20 s\n")
    print("| controller | E_w(0) | E_w(20 s) | mean E_w last 5 s | torque share of unbalance "
          "| rest of unbalance | bending/torsion | friction | residual | bound of torque share |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for c in CONTROLLERS:
        j = base[c]
        print("| %s | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %.1e | %.3f |" % (
            c, 1e3 * j["E_w0_j"], 1e3 * j["E_w_end_j"], 1e3 * j["E_w_mean_last5s_j"],
            1e3 * j["W_unbalance_torque_j"], 1e3 * j["W_unbalance_rest_j"],
            1e3 * j["W_bending_j"], 1e3 * j["W_friction_j"], 1e3 * j["bookkeeping_residual_j"],
            1e3 * j["W_unbalance_torque_bound_j"]))

    # 2. Trade-off: gain against RMS rho and speed error.
    gains = [0, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0, 1.5, 2.0, 3.0]
    curves = {"pid-whirl": [], "afhinf-whirl": [], "afhinf-nominal-whirl": [],
              "pid-whirl, decouple off": []}
    for g in gains:
        gs = "whirl_gain_ns=%g" % g
        curves["pid-whirl"].append(run(a.bin, "pid-whirl", [gs])[0])
        curves["afhinf-whirl"].append(run(a.bin, "afhinf-whirl", [gs])[0])
        curves["afhinf-nominal-whirl"].append(run(a.bin, "afhinf-nominal-whirl", [gs])[0])
        curves["pid-whirl, decouple off"].append(
            run(a.bin, "pid-whirl", [gs, "whirl_decouple_s=0"])[0])
    res["tradeoff"] = {"gains": gains, "curves": curves}
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    for name, runs in curves.items():
        ax[0].plot(gains, [1e3 * r["rms_rho_m"] for r in runs], "o-", label=name)
        ax[1].plot(gains, [r["rms_speed_err_alpha"] for r in runs], "o-", label=name)
        ax[2].plot([r["rms_speed_err_alpha"] for r in runs], [1e3 * r["rms_rho_m"] for r in runs],
                   "o-", label=name)
    ax[0].axhline(6, color="k", ls="--", lw=0.8)
    ax[1].axhline(0.3, color="k", ls="--", lw=0.8)
    ax[2].axhline(6, color="k", ls="--", lw=0.8)
    ax[2].axvline(0.3, color="k", ls="--", lw=0.8)
    ax[0].set(xlabel="whirl_gain_ns [N·m/(m/s)]", ylabel="RMS ρ [mm]", title="RMS ρ vs gain")
    ax[1].set(xlabel="whirl_gain_ns [N·m/(m/s)]", ylabel="RMS α̇ error after 2 s [rad/s]",
              title="speed error vs gain", yscale="log")
    ax[2].set(xlabel="RMS α̇ error after 2 s [rad/s]", ylabel="RMS ρ [mm]", xscale="log",
              title="trade-off (goal: lower left of the dashed lines)")
    for x in ax:
        x.grid(True, alpha=0.3)
    ax[0].legend()
    fig.tight_layout()
    fig.savefig(os.path.join(FIG, "whirl-tradeoff.png"), dpi=110)
    print("\n## Trade-off (20 s, paper's scenario)\n")
    print("| gain | " + " | ".join("%s: RMS ρ [mm] / α̇ err / impacts" % n for n in curves) + " |")
    print("|---|" + "---|" * len(curves))
    for i, g in enumerate(gains):
        print("| %g | " % g + " | ".join(
            "%.2f / %.3f / %d" % (1e3 * curves[n][i]["rms_rho_m"],
                                  curves[n][i]["rms_speed_err_alpha"], curves[n][i]["impacts"])
            for n in curves) + " |")

    # 3. E_w(t) and rho(t) figure from the scenario CSVs.
    fig, ax = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    for c in CONTROLLERS:
        t, rho, ew = [], [], []
        show_rho = c in ("none", "afhinf-nominal-whirl", "pid-whirl")  # the rho panel is unreadable with all five
        with open(os.path.join(tmp, c + ".csv")) as f:
            next(f)
            for line in f:
                v = line.split(",")
                t.append(float(v[0]))
                rho.append(1e3 * float(v[1]))
                ew.append(1e3 * float(v[7]))
        ax[0].plot(t, ew, label=c, lw=0.9)
        if show_rho:
            ax[1].plot(t, rho, label=c, lw=0.6)
    ax[0].set(ylabel="whirl energy E_w [mJ]", yscale="log")
    ax[1].set(xlabel="t [s]", ylabel="ρ [mm]")
    ax[1].axhline(19.5, color="k", ls="--", lw=0.8)
    ax[1].legend(ncol=3)
    ax[0].legend(ncol=5)
    for x in ax:
        x.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(FIG, "whirl-energy.png"), dpi=110)

    # 4. Robustness: eccentricity of the unbalance.
    res["eccentricity"] = {}
    print("\n## Eccentricity e (20 s, paper's scenario)\n\n" + HDR.replace("controller", "e, controller"))
    for e in [0.02, 0.05]:
        for c in CONTROLLERS[1:]:
            j = run(a.bin, c, pset=["e=%g" % e])[0]
            res["eccentricity"]["%g/%s" % (e, c)] = j
            print(row("e = %g m, %s" % (e, c), j) + (" goal met" if goal_met(j) else ""))

    # 5. Monte Carlo +-20 %.
    res["monte_carlo"] = {}
    print("\n## Monte Carlo, %d runs, physical parameters uniform +-20 %% (seed 2; defaults were chosen on seed 1)\n" % a.mc)
    print("| controller | diverged | RMS ρ mean / worst [mm] | impacts mean / worst "
          "| α̇ err mean / worst | max abs u worst | goal met |\n|---|---|---|---|---|---|---|")
    for c in CONTROLLERS:
        runs = run(a.bin, c, extra=["--mc", str(a.mc), "--seed", "2"])
        res["monte_carlo"][c] = runs
        ok = [r for r in runs if r["ok"]]
        div = len(runs) - len(ok)
        if not ok:
            print("| %s | %d | - | - | - | - | 0 |" % (c, div))
            continue
        m = lambda k: sum(r[k] for r in ok) / len(ok)  # noqa: E731
        w = lambda k: max(r[k] for r in ok)  # noqa: E731
        print("| %s | %d | %.2f / %.2f | %.1f / %d | %.3f / %.3f | %.4f | %d |" % (
            c, div, 1e3 * m("rms_rho_m"), 1e3 * w("rms_rho_m"), m("impacts"), w("impacts"),
            m("rms_speed_err_alpha"), w("rms_speed_err_alpha"), w("max_abs_u"),
            sum(goal_met(r) for r in runs)))

    # 6. Daemon-like state estimate (docs: estimator.hpp): dirty derivative of rho and the wrapped
    # phi at 30 Hz, probe noise, sample delay.
    res["estimator"] = {}
    print("\n## Daemon-like estimate of rho_dot, phi_dot (30 Hz dirty derivative, phi wrapped)\n\n" +
          HDR.replace("controller", "estimate, controller"))
    cases = [("true state", []), ("30 Hz", ["--est-hz", "30"]),
             ("30 Hz, 10 µm probe noise", ["--est-hz", "30", "--probe-noise-m", "1e-5"]),
             ("30 Hz, 2-period delay", ["--est-hz", "30", "--delay-periods", "2"])]
    for c in ["afhinf-whirl", "afhinf-nominal-whirl", "pid-whirl"]:
        for name, extra in cases:
            j = run(a.bin, c, extra=extra)[0]
            res["estimator"]["%s/%s" % (name, c)] = j
            print(row("%s, %s" % (name, c), j) + (" goal met" if goal_met(j) else ""))

    with open(os.path.join(FIG, "whirl-results.json"), "w") as f:
        json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
