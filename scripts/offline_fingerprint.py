#!/usr/bin/env python3
"""Bit-for-bit fingerprint of the offline closed loop, for refactorings that must not change it.

  scripts/offline_fingerprint.py record --sim build/plant_sim/rigdrive-sim --out before.json
  scripts/offline_fingerprint.py compare --sim build/plant_sim/rigdrive-sim --ref before.json

Runs `rigdrive-sim offline` (paper scenario, 20 s) with no controller and with every controller
the simulator lists, each at the control periods 1, 5 and 20 ms (--dt-control T and
--controller-set period_s=T). A controller that the loop check refuses is recorded as refused
(exit code and message) and run a second time with loop_check=false. For every run it keeps the
exit code, stdout, stderr, the metrics JSON with its numbers as written (doubles in round-trip
precision) and a SHA-256 of the per-period CSV; only wall_seconds (the run's wall-clock time) is
left out. `compare` exits 1 and names every run that differs in any of them.
"""
import argparse
import hashlib
import json
import os
import re
import subprocess
import sys
import tempfile

PERIODS = ["0.001", "0.005", "0.02"]


def controller_names(sim):
    """The names the simulator's --controller option lists (its usage text)."""
    p = subprocess.run([sim, "offline", "--help"], capture_output=True, text=True, check=True)
    m = re.search(r"--controller NAME\s+closed loop: (\S+)", p.stdout)
    listed = m.group(1).split("|") if m else []
    # The help text abbreviates the list; the error for an unknown name gives all of them.
    p = subprocess.run([sim, "offline", "--controller", "?"], capture_output=True, text=True)
    m = re.search(r"expected ([^)]*)\)", p.stderr)
    names = m.group(1).split("|") if m else [n for n in listed if n != "..."]
    return names


def run(sim, args, tmp):
    jpath = os.path.join(tmp, "m.json")
    cpath = os.path.join(tmp, "run.csv")
    for p in (jpath, cpath):
        if os.path.exists(p):
            os.unlink(p)
    cmd = [sim, "offline", "--duration", "20", "--metrics-json", jpath, "--csv", cpath] + args
    p = subprocess.run(cmd, capture_output=True, text=True)
    rec = {"cmd": cmd[1:], "rc": p.returncode, "stdout": p.stdout,
           "stderr": p.stderr.replace(tmp, "TMP")}
    # wall_seconds is the run's wall-clock time: the one value that is not the simulation's.
    rec["stdout"] = "".join(l for l in p.stdout.splitlines(True) if not l.startswith("wall_seconds"))
    if os.path.exists(jpath):
        m = json.load(open(jpath), parse_float=lambda t: t, parse_int=lambda t: t)
        m.pop("wall_seconds", None)
        rec["metrics_json"] = json.dumps(m, sort_keys=True)  # numbers kept as their exact text
    else:
        rec["metrics_json"] = None
    rec["csv_sha256"] = (hashlib.sha256(open(cpath, "rb").read()).hexdigest()
                         if os.path.exists(cpath) else None)
    for k in ("cmd",):
        rec[k] = [a.replace(tmp, "TMP") for a in rec[k]]
    return rec


def fingerprint(sim):
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        out["open-loop"] = run(sim, [], tmp)
        for name in controller_names(sim):
            for t in PERIODS:
                base = ["--controller", name, "--dt-control", t, "--controller-set",
                        f"period_s={t}"]
                key = f"{name}@{t}"
                out[key] = run(sim, base, tmp)
                if out[key]["rc"] == 2:
                    out[key + "+unchecked"] = run(
                        sim, base + ["--controller-set", "loop_check=false"], tmp)
                print(f"{key}: rc {out[key]['rc']}", file=sys.stderr)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", choices=["record", "compare"])
    ap.add_argument("--sim", required=True)
    ap.add_argument("--out")
    ap.add_argument("--ref")
    a = ap.parse_args()
    fp = fingerprint(a.sim)
    if a.mode == "record":
        with open(a.out, "w") as f:
            json.dump(fp, f, indent=1, sort_keys=True)
        print(f"recorded {len(fp)} runs to {a.out}")
        return 0
    ref = json.load(open(a.ref))
    bad = []
    for key in sorted(set(ref) | set(fp)):
        if key not in ref or key not in fp:
            bad.append(f"{key}: only in {'ref' if key in ref else 'now'}")
            continue
        for field in ("rc", "stdout", "stderr", "metrics_json", "csv_sha256"):
            if ref[key].get(field) != fp[key].get(field):
                bad.append(f"{key}: {field} differs")
    if bad:
        print("\n".join(bad))
        print(f"offline fingerprint: {len(bad)} differences in {len(fp)} runs")
        return 1
    print(f"offline fingerprint: all {len(fp)} runs identical (rc, stdout, stderr, metrics JSON, "
          f"CSV SHA-256)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
