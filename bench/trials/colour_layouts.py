"""Would another byte layout of ``sampleColors`` make the zstd sidecar smaller? (issue 16's size goal)

    .venv/bin/python -m bench.trials.colour_layouts [MAPS_DIR]

For every shared map: the sidecar buffer as built, and the same buffer with ``sampleColors`` (uint8 [S, 6, 3])
replaced in place by its 18 byte planes ([18, S]), and by those planes delta-coded along the samples (uint8
wrap-around); each compressed with zstd level 19 plus the manifest compressed the same way, over the BSP's size.
Prints the per-map percentages and their medians.
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path

import numpy as np
import zstandard

from leafcube.build import build_in_memory
from leafcube.sidecar.write import layout_buffer

ROOT = Path(__file__).resolve().parents[2]


def layouts(colours: np.ndarray) -> dict[str, bytes]:
    """The colour bytes as stored, as byte planes, and as delta-coded byte planes."""
    planes = np.ascontiguousarray(colours.reshape(len(colours), 18).T)
    deltas = np.diff(planes, axis=1, prepend=np.zeros((planes.shape[0], 1), np.uint8)).astype(np.uint8)
    return {"as built": colours.tobytes(), "byte planes": planes.tobytes(), "planes + deltas": deltas.tobytes()}


def main() -> int:
    maps_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT.parent / "shared" / "maps"
    maps = sorted(maps_dir.glob("*.bsp"))
    if not maps:
        print(f"colour_layouts: no maps in {maps_dir}", file=sys.stderr)
        return 2
    z = zstandard.ZstdCompressor(level=19)
    ratios: dict[str, list[float]] = {}
    print("| map | " + " | ".join(layouts(np.zeros((1, 6, 3), np.uint8))) + " |")
    print("|---|---|---|---|")
    for bsp in maps:
        built = build_in_memory(bsp)
        buffer, _ = layout_buffer(built.arrays)
        manifest = len(z.compress(built.files.manifest_bytes))
        colours = np.ascontiguousarray(built.arrays.sampleColors)
        stored = colours.tobytes()
        at = buffer.find(stored) if stored else -1
        row = []
        for name, data in layouts(colours).items():
            swapped = buffer if at < 0 else buffer[:at] + data + buffer[at + len(stored) :]
            share = (len(z.compress(swapped)) + manifest) / bsp.stat().st_size
            ratios.setdefault(name, []).append(share)
            row.append(f"{100 * share:.2f}%")
        print(f"| {bsp.stem} | " + " | ".join(row) + " |")
    print("| median | " + " | ".join(f"{100 * statistics.median(v):.2f}%" for v in ratios.values()) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
