"""The benchmark harness keeps up with the package it measures: its map description and the
functions whose call shapes changed with the package run on the sample map (``make bench`` itself is
never run by tests)."""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

from leafcube.build import build_in_memory
from leafcube.sidecar.write import layout_buffer
from leafcube.testing.sample import sample_map_bytes

ROOT = Path(__file__).resolve().parent.parent


def test_map_info_and_light_sizes_run_on_the_sample_map(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT))
    try:
        from bench import run
    finally:
        sys.path.remove(str(ROOT))
    bsp = tmp_path / "leafcube_sample.bsp"
    bsp.write_bytes(sample_map_bytes())
    info = run.map_info(bsp, "sample", "")
    assert info["bsp_version"] == 20 and info["leafs"] > 0 and info["lump_order"] == "standard"
    built = build_in_memory(bsp)
    assert set(run.LIGHT_ARRAYS) <= {name for name, _ in built.arrays.items()}
    full, _ = layout_buffer(built.arrays)
    bare, _ = layout_buffer(built.arrays, "1.0")
    assert len(bare) < len(full)
    assert hashlib.sha256(full).hexdigest() == built.files.manifest.buffer.sha256


def test_round2_rows_run_on_the_sample_map(tmp_path: Path) -> None:
    """bench/round2.py (issue 16's rows): --jobs 1 vs 2, the lit replay on open leafs, and its goals table."""
    sys.path.insert(0, str(ROOT))
    try:
        from bench import round2
    finally:
        sys.path.remove(str(ROOT))
    paths = []
    for name in ("one", "two", "three"):
        paths.append(tmp_path / f"{name}.bsp")
        paths[-1].write_bytes(sample_map_bytes())
    batch = round2.bench_jobs(paths, 2, "sample maps")
    assert batch["exit_codes"] == {"1": [0, 0], "2": [0, 0]} and batch["speedup_2_over_1"]["n"] == 2
    assert batch["peak_rss_kib"]["1"] > 0
    lit = round2.bench_replay_lit_open(str(paths[0]), 500, 1)
    assert lit["mismatches"] == {"cube": 0, "lit": 0} and lit["per_s"]["lit"]["median"] > 0
    rows = round2.goal_rows({"maps": [], "round2": {"batch": batch, "replay_lit_open": lit}})
    assert all(len(row) == 5 for row in rows)
    batch_row = next(row for row in rows if "--jobs 2" in row[0] and "17 shared maps" in row[0])
    assert batch_row[3] == "met" or batch_row[3].startswith("missed by")
