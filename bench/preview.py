"""`make bench` row: `leafcube preview` of the largest shared map (most triangles drawn), in-process and as a
command (bench/run.py registers it; its table is appended to bench/results.md under its own heading).

In-process: leafcube.preview.build.preview (read the world for the flavour, read the face lumps, triangulate,
sample the lightmaps, encode the GLB), median of REPS runs after one warm-up; the command: `leafcube preview MAP -o
OUT -q` as a subprocess (interpreter start and imports included).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HEADING = "## Preview: `leafcube preview` of the largest shared map"


def measure(shared_maps: list[dict[str, Any]], reps: int) -> dict[str, Any]:
    """Timings for the shared map whose preview draws the most triangles (``maps`` as bench/run.py lists them)."""
    from leafcube.preview.build import preview

    if not shared_maps:
        return {"error": "no shared maps"}
    sizes = {m["name"]: len(preview(m["path"]).mesh.triangles) for m in shared_maps}
    largest = max(shared_maps, key=lambda m: sizes[m["name"]])
    path = Path(largest["path"])
    result = preview(path)  # warm-up (page cache, imports)
    inproc = []
    for _ in range(reps):
        t0 = time.perf_counter()
        result = preview(path)
        inproc.append(time.perf_counter() - t0)
    command = []
    leafcube = Path(sys.executable).with_name("leafcube")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "world.glb"
        for _ in range(max(3, reps // 2)):
            t0 = time.perf_counter()
            subprocess.run([str(leafcube), "preview", str(path), "-o", str(out), "-q"], check=True, timeout=300)
            command.append(time.perf_counter() - t0)
    m = result.mesh
    return {
        "map": largest["name"],
        "triangles": len(m.triangles),
        "vertices": len(m.positions),
        "brush_faces": m.brush_faces,
        "displacements": m.displacements,
        "glb_bytes": len(result.glb),
        "bsp_bytes": path.stat().st_size,
        "inprocess_s": {"median": statistics.median(inproc), "min": min(inproc), "max": max(inproc), "n": len(inproc)},
        "command_s": {
            "median": statistics.median(command),
            "min": min(command),
            "max": max(command),
            "n": len(command),
        },
        "triangles_by_map": sizes,
    }


def markdown(r: dict[str, Any] | None) -> str:
    """The section for bench/results.md ('' when the row did not run)."""
    if not r:
        return ""
    if "error" in r:
        return f"{HEADING}\n\nnot measured: {r['error']}\n"
    ip, cmd = r["inprocess_s"], r["command_s"]
    return (
        f"{HEADING}\n\n"
        "| map | faces + displacements | triangles | GLB bytes | in-process median (min..max) | command median |\n"
        "|---|---|---|---|---|---|\n"
        f"| {r['map']} | {r['brush_faces']} + {r['displacements']} | {r['triangles']:,} | {r['glb_bytes']:,} | "
        f"{1000 * ip['median']:.1f} ms ({1000 * ip['min']:.1f}..{1000 * ip['max']:.1f}, n={ip['n']}) | "
        f"{1000 * cmd['median']:.0f} ms (n={cmd['n']}) |\n"
    )


def append_markdown(results_md: Path, r: dict[str, Any] | None) -> None:
    """Append (or replace) the section in ``results_md``, leaving the rest of the file as it is."""
    section = markdown(r)
    if not section or not results_md.exists():
        return
    text = results_md.read_text()
    start = text.find(HEADING + "\n")
    if start >= 0:
        end = text.find("\n## ", start + len(HEADING))
        text = text[:start] + section + (text[end + 1 :] if end >= 0 else "")
    else:
        text = text.rstrip("\n") + "\n\n" + section
    results_md.write_text(text)
