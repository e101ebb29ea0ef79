"""A progress bar for long studies: drawn on stderr only when it is a terminal, so CI logs and
redirected output stay clean. Same look as rigdrive-sim's (common/progress.hpp)."""
import sys
import time


def progress_text(label, fraction, elapsed_s, width=30):
    if not (fraction == fraction):  # NaN
        fraction = 0.0
    fraction = min(max(fraction, 0.0), 1.0)
    filled = int(fraction * width + 1e-9)
    bar = "#" * filled + "-" * (width - filled)
    pct = int(fraction * 100.0)
    if 0.0 < fraction < 1.0:
        left = elapsed_s * (1.0 - fraction) / fraction
        return f"{label} [{bar}] {pct:3d}%  {elapsed_s:.1f} s, ~{left:.1f} s left"
    return f"{label} [{bar}] {pct:3d}%  {elapsed_s:.1f} s"


class Progress:
    def __init__(self, label, total, stream=None, enabled=None):
        self.label, self.total, self.done = label, max(int(total), 1), 0
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.t0 = time.monotonic()

    def step(self, n=1):
        self.done += n
        if self.enabled:
            text = progress_text(self.label, self.done / self.total, time.monotonic() - self.t0)
            self.stream.write("\r" + text + "\033[K")
            self.stream.flush()

    def finish(self):
        if self.enabled:
            self.stream.write("\r\033[K")
            self.stream.flush()
