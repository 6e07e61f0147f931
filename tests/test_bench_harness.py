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
