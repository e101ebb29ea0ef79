#!/usr/bin/env python3
"""hal's layers depend one way (docs/can-protocol.md, "hal's layers"):

  transport  <-  canopen  <-  codec  <-  master, slave

Each header and source of a layer includes hal headers of its own layer and of layers below it
only. Prints every include that goes the wrong way and exits 1; exits 2 when the layout itself is
not what it expects (a file of hal outside the layer folders).

  scripts/check_hal_layers.py [HAL_DIR]      (default: hal/ next to this script's folder)
"""
import os
import re
import sys

RANK = {"transport": 0, "canopen": 1, "codec": 2, "master": 3, "slave": 3}
INCLUDE = re.compile(r'#include\s+"rigdrive/hal/([a-z_]+)/[a-z_0-9]+\.hpp"')


def layer_of(path, root):
    rel = os.path.relpath(path, root).split(os.sep)
    # include/rigdrive/hal/LAYER/x.hpp or src/LAYER/x.cpp
    layer = rel[3] if rel[0] == "include" else rel[1]
    return layer if len(rel) > (4 if rel[0] == "include" else 2) else None


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(
        os.path.dirname(os.path.abspath(__file__)), "..", "hal")
    bad = []
    seen = 0
    for top in ("include", "src"):
        for d, _, files in os.walk(os.path.join(root, top)):
            for f in files:
                if not f.endswith((".hpp", ".cpp")):
                    continue
                path = os.path.join(d, f)
                layer = layer_of(path, root)
                if layer not in RANK:
                    print(f"{path}: not in a layer folder ({', '.join(RANK)})")
                    return 2
                seen += 1
                with open(path, encoding="utf-8") as fh:
                    for n, line in enumerate(fh, 1):
                        m = INCLUDE.search(line)
                        if not m:
                            continue
                        to = m.group(1)
                        if to not in RANK:
                            bad.append(f"{path}:{n}: includes an unknown layer '{to}'")
                        elif RANK[to] > RANK[layer] or (RANK[to] == RANK[layer] and to != layer):
                            bad.append(f"{path}:{n}: {layer} includes {to} ({line.strip()})")
    for b in bad:
        print(b)
    print(f"hal layers: {seen} files, {len(bad)} includes the wrong way")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
