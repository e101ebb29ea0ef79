"""scripts/plot on real rigdrive-sim output: every figure is a PNG of the expected size, the orbit
is the rotor centre in the shell frame, and bad input exits 2 naming the file, line or column.
Also scripts/progress.py's text."""
import importlib.machinery
import importlib.util
import json
import math
import os
import struct
import subprocess
import sys
import tempfile
import unittest

SRC = os.environ.get("RIGDRIVE_SOURCE_DIR", os.path.join(os.path.dirname(__file__), "..", ".."))
SIM = os.environ.get("RIGDRIVE_SIM_BIN", os.path.join(SRC, "build", "plant_sim", "rigdrive-sim"))
PLOT = os.path.join(SRC, "scripts", "plot")
PY = "/usr/bin/python3"


def load_plot_module():
    loader = importlib.machinery.SourceFileLoader("rigdrive_plot", PLOT)
    spec = importlib.util.spec_from_loader("rigdrive_plot", loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    return mod


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    if head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return None
    return struct.unpack(">II", head[16:24])


def plot(*args):
    return subprocess.run([PY, PLOT, *args], capture_output=True, text=True, timeout=240)


class PlotTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.open_csv = os.path.join(cls.tmp.name, "open.csv")
        cls.pid_csv = os.path.join(cls.tmp.name, "pid.csv")
        for path, extra in ((cls.open_csv, []), (cls.pid_csv, ["--controller", "pid"])):
            r = subprocess.run([SIM, "offline", "--duration", "1", "--csv", path, *extra],
                               capture_output=True, text=True, timeout=120)
            assert r.returncode == 0, r.stderr

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def out_dir(self, name):
        return os.path.join(self.tmp.name, name)

    def test_runs_side_by_side(self):
        out = self.out_dir("two")
        r = plot(self.open_csv, self.pid_csv, "--label", "open loop", "--label", "pid",
                 "--out", out)
        self.assertEqual(r.returncode, 0, r.stderr)
        for name in ("states.png", "velocities.png", "torque.png", "orbit.png"):
            size = png_size(os.path.join(out, name))
            self.assertIsNotNone(size, name + " is not a PNG")
            self.assertGreater(size[0], 400, name)
            self.assertGreater(size[1], 200, name)
        # Two runs: twice as wide as one (one column per run).
        one = self.out_dir("one")
        self.assertEqual(plot(self.pid_csv, "--out", one).returncode, 0)
        w1 = png_size(os.path.join(one, "orbit.png"))[0]
        w2 = png_size(os.path.join(out, "orbit.png"))[0]
        self.assertGreater(w2, 1.7 * w1)

    def test_orbit_is_the_rotor_centre_in_the_shell_frame(self):
        mod = load_plot_module()
        run = {"rho": [0.01, 0.02, 0.005], "theta": [0.0, math.pi / 2, 1.0],
               "phi": [0.0, 0.0, math.pi - 1.0]}
        xs, ys = mod.orbit_mm(run)
        for (x, y), (ex, ey) in zip(zip(xs, ys), [(10.0, 0.0), (0.0, 20.0), (-5.0, 0.0)]):
            self.assertAlmostEqual(x, ex, places=9)
            self.assertAlmostEqual(y, ey, places=9)
        # Against the simulator's own CSV: the radius of every point is rho, inside the shell.
        cols = mod.load_run(self.pid_csv)
        xs, ys = mod.orbit_mm(cols)
        for x, y, rho in zip(xs, ys, cols["rho"]):
            self.assertAlmostEqual(math.hypot(x, y), rho * 1e3, places=9)
        self.assertLess(max(cols["rho"]), mod.PAPER_CLEARANCE_M + 1e-3)

    def test_periods_and_latency(self):
        out = self.out_dir("charts")
        periods = os.path.join(SRC, "docs", "figures", "period-study.json")
        lat = os.path.join(self.tmp.name, "latency.json")
        with open(lat, "w") as f:
            json.dump({"rigdrived": {"wakeup_latency_ns": [50000 + 10 * i for i in range(500)]},
                       "cyclictest": {"histogram_us": {"40": 100, "41": 300, "60": 2}}}, f)
        r = plot("--periods", periods, "--latency", lat, "--out", out)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIsNotNone(png_size(os.path.join(out, "periods.png")))
        self.assertIsNotNone(png_size(os.path.join(out, "latency.png")))

    def test_bad_input_exits_2_naming_the_problem(self):
        bad_col = os.path.join(self.tmp.name, "badcol.csv")
        with open(bad_col, "w") as f:
            f.write("t,rho,theta\n0,0.01,0\n0.001,0.01,0\n")
        bad_num = os.path.join(self.tmp.name, "badnum.csv")
        with open(self.pid_csv) as f:
            lines = f.read().splitlines()
        fields = lines[3].split(",")
        fields[4] = "1.5x"  # alpha
        lines[3] = ",".join(fields)
        with open(bad_num, "w") as f:
            f.write("\n".join(lines) + "\n")
        empty = os.path.join(self.tmp.name, "empty.csv")
        open(empty, "w").close()
        bad_json = os.path.join(self.tmp.name, "bad.json")
        with open(bad_json, "w") as f:
            f.write("{\"results\": ")
        cases = [
            ((os.path.join(self.tmp.name, "nope.csv"), "--out", self.out_dir("x")), "nope.csv"),
            ((bad_col, "--out", self.out_dir("x")), "alpha"),
            ((bad_num, "--out", self.out_dir("x")), "line 4: column 'alpha'"),
            ((empty, "--out", self.out_dir("x")), "empty file"),
            ((self.pid_csv, "--label", "a", "--label", "b", "--out", self.out_dir("x")), "--label"),
            ((self.pid_csv, "--delta", "-1", "--out", self.out_dir("x")), "--delta"),
            (("--periods", bad_json, "--out", self.out_dir("x")), "not JSON"),
            (("--latency", bad_json, "--out", self.out_dir("x")), "not JSON"),
            (("--out", self.out_dir("x")), "nothing to draw"),
        ]
        for args, needle in cases:
            r = plot(*args)
            self.assertEqual(r.returncode, 2, f"{args}: {r.stderr}")
            self.assertIn(needle, r.stderr, args)
            self.assertNotIn("Traceback", r.stderr, args)


class ProgressTest(unittest.TestCase):
    def test_text(self):
        sys.path.insert(0, os.path.join(SRC, "scripts"))
        from progress import Progress, progress_text
        self.assertEqual(progress_text("mc", 0.5, 2.0, 10), "mc [#####-----]  50%  2.0 s, ~2.0 s left")
        self.assertEqual(progress_text("mc", 2.0, 1.0, 4), "mc [####] 100%  1.0 s")
        self.assertEqual(progress_text("mc", float("nan"), 0.0, 4), "mc [----]   0%  0.0 s")

        class Pipe:  # not a terminal: nothing is written
            def __init__(self):
                self.text = ""

            def isatty(self):
                return False

            def write(self, s):
                self.text += s

            def flush(self):
                pass

        pipe = Pipe()
        p = Progress("mc", 3, stream=pipe)
        for _ in range(3):
            p.step()
        p.finish()
        self.assertEqual(pipe.text, "")
        tty = Pipe()
        tty.isatty = lambda: True
        p = Progress("mc", 2, stream=tty)
        p.step()
        self.assertIn("mc [", tty.text)
        self.assertIn("50%", tty.text)


if __name__ == "__main__":
    unittest.main(verbosity=2)
