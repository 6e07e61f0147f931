"""The benchmark harness keeps up with the package it measures: its map description and the
functions whose call shapes changed with the package run on the sample map (``make bench`` itself is
never run by tests)."""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import json
import sys
from pathlib import Path
from typing import Any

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


def _bench_module(name: str) -> Any:
    sys.path.insert(0, str(ROOT))
    try:
        return importlib.import_module(f"bench.{name}")
    finally:
        sys.path.remove(str(ROOT))


def _consistency_script() -> Any:
    spec = importlib.util.spec_from_file_location("consistency_script", ROOT / "scripts" / "consistency.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# The least results.json report.render takes (a run whose every section failed or was not run).
MINIMAL_RESULTS: dict[str, Any] = {
    "machine": {
        "versions": {},
        "date": "2026-12-22",
        "leafcube_commit": "0000000",
        "cpu": "cpu",
        "nproc": 2,
        "memory": "1 GiB",
        "kernel": "6",
        "python": "3.11",
        "node": "22",
    },
    "maps": [],
    "elapsed_s": {},
    "zstd_level": 19,
    "errors": {},
}


def _entities_run(material: str, count: int, mode: str, frame: float, heap: int) -> dict[str, Any]:
    """One run of bench/browser_entities.mjs, as it writes it."""
    return {
        "material": material,
        "count": count,
        "mode": mode,
        "rounds": 3,
        "frames": 2,
        "setupMs": 5.0,
        "firstFrameMs": 100.0 if mode == "shared" else 250.0,
        "programs": 1,
        "calls": count,
        "materials": 1 if mode == "shared" else count + 1,
        "uniformBlocks": count + 1,
        "uniformBlockBytes": 432 * (count + 1),
        "geometries": 1,
        "textures": 0,
        "heapBytes": heap,
        "centre": [0, 0, 0, 255],
        "frameMs": frame,
        "frameMsMin": frame - 1,
        "renderCpuMs": frame / 4,
        "renderCpuMsMin": frame / 5,
        "glError": 0,
    }


def test_report_keeps_the_browser_entities_and_consistency_sections(tmp_path: Path) -> None:
    """results.md is rewritten whole by every bench run: the browser entities numbers (results.json) are rendered
    into it, and the consistency diagnostic lives in its own file (written by `make consistency`), which the
    report links to and neither tool's run erases."""
    report = _bench_module("report")
    consistency = _consistency_script()
    maps = tmp_path / "maps"
    maps.mkdir()
    (maps / "leafcube_sample.bsp").write_bytes(sample_map_bytes())
    out = tmp_path / "bench"
    out.mkdir()
    heading = "## Consistency: ambient cubes against the lightmaps"

    results = {**MINIMAL_RESULTS, "browser_entities": {"error": "browser_entities.mjs exit 1: no chromium"}}
    report.render(results, out)
    text = (out / "results.md").read_text()
    assert "### Entities in headless Chromium" in text and "Not measured: browser_entities.mjs exit 1" in text
    assert f"{heading}\n\nNot part of `make bench`, and not run in this checkout" in text

    # make consistency writes its own file, whole, and leaves results.md as it is
    before = (out / "results.md").read_bytes()
    written = out / report.CONSISTENCY_FILE
    argv = [str(maps), "--output", str(written), "--samples", "20", "--rays", "8"]
    assert consistency.main(argv) == 0
    assert (out / "results.md").read_bytes() == before
    table = written.read_text()
    assert table.startswith(consistency.HEADING + "\n") and "| leafcube_sample.bsp |" in table
    assert consistency.main(argv) == 0 and written.read_text() == table  # replaced whole, not appended to

    runs = [
        _entities_run("lambert", 1000, "shared", 40.0, 10_000_000),
        _entities_run("lambert", 1000, "clone", 44.0, 20_000_000),
        _entities_run("shader", 1000, "shared", 30.0, 5_000_000),
        _entities_run("shader", 1000, "clone", 30.0, -1_000_000),  # a collection ran: no heap ratio
    ]
    results = {**MINIMAL_RESULTS, "browser_entities": {"three": "187", "rounds": 3, "frames": 2, "runs": runs}}
    report.render(results, out)
    assert written.read_text() == table  # the bench run leaves the consistency file alone
    text = (out / "results.md").read_text()
    assert f"{heading}\n\nNot part of `make bench`: `make consistency`" in text
    assert f"[{report.CONSISTENCY_FILE}]({report.CONSISTENCY_FILE})" in text
    rows = [line for line in text.splitlines() if line.startswith(("| lambert |", "| shader |"))]
    blocks = "1,001 (422.3 KiB)"
    assert rows == [
        f"| lambert | 1,000 | shared | 40.0 (39.0) | 10.0 (8.0) | 100 | 1 | 1 | 1,000 | {blocks} | 10.0 MB | 0 |",
        f"| lambert | 1,000 | clone | 44.0 (43.0) | 11.0 (8.8) | 250 | 1 | 1,001 | 1,000 | {blocks} | 20.0 MB | 0 |",
        f"| shader | 1,000 | shared | 30.0 (29.0) | 7.5 (6.0) | 100 | 1 | 1 | 1,000 | {blocks} | 5.0 MB | 0 |",
        f"| shader | 1,000 | clone | 30.0 (29.0) | 7.5 (6.0) | 250 | 1 | 1,001 | 1,000 | {blocks} | -1.0 MB | 0 |",
    ]
    assert (
        "Clone per entity / shared material: lambert 1,000: frame 1.10x, first frame 2.50x, JS heap 2.00x; "
        "shader 1,000: frame 1.00x, first frame 2.50x, JS heap \u2013." in text
    )
    # the section sits in the client part, before the verifier's, and the consistency link before the closing notes
    assert text.index("### Entities in headless Chromium") < text.index(heading) < text.index("## What was not")


def test_make_consistency_writes_the_file_the_report_links_to() -> None:
    report = _bench_module("report")
    recipe = (ROOT / "Makefile").read_text().split("\nconsistency:", 1)[1].split("\n\n", 1)[0]
    assert f"--output bench/{report.CONSISTENCY_FILE}" in recipe
    assert "results.md" not in recipe


def test_side_by_side_unpacks_a_revision_and_renders_its_committed_figures(tmp_path: Path) -> None:
    """bench/side_by_side.py: the old tree it times is the revision's pipeline and client, and the README's
    old-against-new figures (bench/side_by_side.json, and the code against itself in side_by_side_null.json)
    render as the ratios of the numbers stored."""
    sbs = _bench_module("side_by_side")
    tree = sbs.unpack("HEAD", tmp_path / "old")
    assert (tree / "pipeline" / "leafcube" / "build.py").is_file()
    assert (tree / "client" / "src" / "core.js").is_file()
    assert (tree / "client" / "node_modules").resolve() == (ROOT / "client" / "node_modules").resolve()
    for stored in ("side_by_side.json", "side_by_side_null.json"):  # against the round's base, and itself
        figures = json.loads((ROOT / "bench" / stored).read_text())
        text = sbs.render(figures)
        for name, t in figures["build_s"].items():
            old, new = t["old"], t["new"]
            assert f"| {name} | {old * 1e3:.0f} ms | {new * 1e3:.0f} ms | {old / new:.2f}x |" in text
        for name, calls in figures["node_per_s"].items():
            for call, v in calls.items():
                assert f"| {name} | {call} | {v['old'] / 1e6:.2f}M/s | {v['new'] / 1e6:.2f}M/s |" in text
        for name, by in figures["python_lighting_s"].items():
            o, n = by["old"]["lighting"], by["new"]["lighting"]
            assert f"| {name} | compute_lighting | {o * 1e3:.0f} ms | {n * 1e3:.0f} ms | {o / n:.2f}x |" in text
        assert f"{figures['replay']['points']:,} points" in text


def test_side_by_side_replaces_only_its_own_output(tmp_path: Path) -> None:
    sbs = _bench_module("side_by_side")
    assert sbs.own_output(tmp_path / "new.json")
    assert sbs.own_output(ROOT / "bench" / "side_by_side.json")
    for name, text in (("notes.txt", "my notes"), ("other.json", '{"base": 1}'), ("list.json", "[1, 2]")):
        (tmp_path / name).write_text(text)
        assert not sbs.own_output(tmp_path / name), name
    assert not sbs.own_output(tmp_path)  # a folder
