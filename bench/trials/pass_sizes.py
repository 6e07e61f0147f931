"""Python lighting's pass settings in fresh processes, the way ``leafcube replay`` runs (issue 16: why larger
passes were reverted).

    .venv/bin/python -m bench.trials.pass_sizes [ROUNDS] [PASS_ELEMENTS:MERGE_MAX_POINTS ...]

Each round starts one process per setting (default: the current 32768:256 against 65536:1024), the order
alternating round by round; each process times ``compute_lighting`` three times after a warm-up on 50,000 points
of 2000_csgo (bench/run.py's uniform_points) and of cs_crackhouse's open leafs (bench/round2.py's
open_leaf_points), with the maps' style values at t = 0. Prints every process's medians (ms), then the medians
over rounds.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
MAPS = ROOT.parent / "shared" / "maps"

_ONE = r"""
import json, sys, time
import numpy as np
import leafcube.reference.lighting as L
from leafcube.build import build_in_memory
pass_elements, merge_max, maps = int(sys.argv[1]), int(sys.argv[2]), json.loads(sys.argv[3])
L._PASS_ELEMENTS, L._MERGE_MAX_POINTS = pass_elements, merge_max
out = {}
for name, (path, points) in maps.items():
    built = build_in_memory(path)
    values = L.style_values(built.world.light_styles, 0.0)
    pts = np.load(points)
    L.compute_lighting(built.arrays, pts, values)
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        L.compute_lighting(built.arrays, pts, values)
        times.append(time.perf_counter() - t0)
    out[name] = 1e3 * float(np.median(times))
print(json.dumps(out))
"""


def main() -> int:
    sys.path.insert(0, str(ROOT))
    from bench.round2 import open_leaf_points
    from bench.run import uniform_points

    from leafcube.build import build_in_memory

    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 4
    settings = sys.argv[2:] or ["32768:256", "65536:1024"]
    with tempfile.TemporaryDirectory() as tmp:
        maps = {}
        for name in ("2000_csgo", "cs_crackhouse"):
            bsp = str(MAPS / f"{name}.bsp")
            if name == "2000_csgo":
                pts = uniform_points(bsp, 50_000)
            else:
                pts = open_leaf_points(build_in_memory(bsp).arrays, 50_000)[1]
            np.save(Path(tmp) / f"{name}.npy", pts)
            maps[name] = (bsp, str(Path(tmp) / f"{name}.npy"))
        got: dict[str, list[dict[str, float]]] = {s: [] for s in settings}
        for r in range(rounds):
            for setting in settings if r % 2 == 0 else settings[::-1]:
                pass_elements, merge_max = setting.split(":")
                run = subprocess.run([sys.executable, "-c", _ONE, pass_elements, merge_max, json.dumps(maps)],
                                     check=True, capture_output=True, text=True, env=dict(os.environ))  # fmt: skip
                got[setting].append(json.loads(run.stdout))
                print(f"round {r + 1} {setting}: {run.stdout.strip()}", flush=True)
    for setting, runs in got.items():
        medians = {m: round(statistics.median(x[m] for x in runs), 1) for m in maps}
        print(f"median over {rounds} rounds, {setting}: {medians}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
