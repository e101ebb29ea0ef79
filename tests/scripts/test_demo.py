"""scripts/demo.sh, the product's main job, on rigdrived's embedded simulator bus (no CAN needed):
both runs boot the simulator's CANopen slaves by SDO, reach RUNNING, stop with exit 0 after
SIGTERM and write their metrics; --fixed-layout runs without the boot; bad arguments exit 2
naming the argument. (The vcan/VM form of the demo is the same script with another bus.)"""
import json
import os
import re
import subprocess
import tempfile
import unittest

SRC = os.environ.get("RIGDRIVE_SOURCE_DIR", os.path.join(os.path.dirname(__file__), "..", ".."))
BUILD = os.environ.get("RIGDRIVE_BUILD_DIR", os.path.join(SRC, "build"))
DEMO = os.path.join(SRC, "scripts", "demo.sh")


def demo(*args, timeout=240):
    env = dict(os.environ, RIGDRIVE_BUILD_DIR=BUILD)
    return subprocess.run(["bash", DEMO, *args], capture_output=True, text=True, timeout=timeout,
                          env=env)


class Demo(unittest.TestCase):
    def test_embedded_demo_boots_the_nodes_and_runs_both_controllers(self):
        with tempfile.TemporaryDirectory() as d:
            out = os.path.join(d, "metrics.json")
            r = demo("--embedded", "--seconds", "3", "--metrics-json", out)
            self.assertEqual(r.returncode, 0, r.stdout[-3000:] + r.stderr[-2000:])
            # Each run: the three nodes booted by SDO, their transfer counts, the drive's unit.
            booted = re.findall(r"CANopen (drive|encoder|displacement) \(node 0x[0-9A-F]{2}\): "
                                r"booted \((\d+) SDO transfers", r.stdout)
            self.assertEqual(sorted(n for n, _ in booted),
                             sorted(["drive", "encoder", "displacement"] * 2), r.stdout[-3000:])
            self.assertTrue(all(int(k) >= 10 for _, k in booted), booted)  # remapped, not just read
            self.assertEqual(r.stdout.count("drive torque unit: 0x6076 = 10 mN m"), 2)
            self.assertEqual(r.stdout.count("rigdrived exited with 0 after SIGTERM"), 2, r.stdout)
            with open(out) as f:
                m = json.load(f)
            self.assertEqual(len(m), 2, m.keys())
            self.assertIn("pid", m)
            for name, run in m.items():
                self.assertGreater(run["running_s"], 3.0, name)
                self.assertEqual(run["fault_periods"], 0, name)
                # Tracking the 5 rpm reference, not merely running: an α̇ error well below it.
                self.assertLess(run["rms_speed_err_alpha"], 0.2, name)

    def test_fixed_layout_runs_without_a_boot(self):
        r = demo("--embedded", "--seconds", "2.5", "--controller", "pid", "--fixed-layout")
        self.assertEqual(r.returncode, 0, r.stdout[-3000:] + r.stderr[-2000:])
        self.assertNotIn("SDO transfers", r.stdout)
        self.assertEqual(r.stdout.count("rigdrived exited with 0 after SIGTERM"), 1, r.stdout)

    def test_bad_arguments_exit_2_naming_them(self):
        for args, named in [(["--seconds", "x"], "--seconds"), (["--period-us", "0"], "--period-us"),
                            (["--bogus"], "'--bogus'"), (["--seconds", "1"], "settle")]:
            r = demo(*args, timeout=30)
            self.assertEqual(r.returncode, 2, (args, r.stdout, r.stderr))
            self.assertIn(named, r.stderr, args)


if __name__ == "__main__":
    unittest.main()
