"""Replay of recorded static-prop lighting: the JS client lights the props (StaticPropLighting), records them
(LookupRecorder.recordProps: a lookup at each prop's lighting origin tagged with the prop), and ``leafcube replay``
rebuilds the props from the BSP and checks each record: at that prop's lighting origin ("prop" stage), then leaf,
lit, cube, lights and the folded cube as for any lookup. A tampered trace is rejected."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest

from conftest import ROOT, SHARED_PROPS, require_node, require_shared_props
from leafcube.build import build
from leafcube.cli import main
from leafcube.errors import TraceError
from leafcube.sidecar.read import read_sidecar
from leafcube.verify.props import PROP_STAGE, check_props
from leafcube.verify.replay import compare, format_report, replay
from leafcube.verify.trace import parse_trace, read_trace
from props_maps import designed_map, designed_map_with_sprp, props_sidecar

SCRIPT = ROOT / "tests" / "client" / "props_trace.mjs"


def _record(sidecar: Path, tmp: Path, *options: str) -> Path:
    node = require_node()
    trace = tmp / "props.msgpack"
    run = subprocess.run(
        [node, str(SCRIPT), str(sidecar), str(trace), str(tmp / "extra.bin"), *options],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    return trace


def _tampered(trace: Path, change: Any) -> bytes:
    obj = msgpack.unpackb(trace.read_bytes())
    change(obj)
    data: bytes = msgpack.packb(obj, use_bin_type=True)
    return data


def _set(obj: dict[str, Any], key: str, dtype: str, row: int, value: Any, width: int = 1) -> None:
    arr = np.frombuffer(obj[key], dtype).copy().reshape(-1, width)
    arr[row] = value
    obj[key] = arr.tobytes()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A designed map with an sprp lump, its sidecar, and the client's trace of every prop's lighting."""
    tmp = tmp_path_factory.mktemp("replay")
    bsp, _ = designed_map_with_sprp(tmp)
    build(bsp, tmp / "sc")
    return bsp, _record(tmp / "sc", tmp, "--value", "32=0.5", "--time", "0.3")


def test_replay_accepts_the_clients_prop_lighting(recorded: tuple[Path, Path], tmp_path: Path) -> None:
    bsp, trace_file = recorded
    trace = read_trace(trace_file)
    assert trace.prop is not None and trace.prop.tolist() == [0, 1, 2, 3]
    report = replay(bsp, trace)
    assert report.ok, report.to_dict()
    assert report.counts[PROP_STAGE] == 0 and next(iter(report.counts)) == PROP_STAGE
    assert main(["replay", str(bsp), str(trace_file)]) == 0


@pytest.mark.parametrize(
    ("name", "change", "stage"),
    [
        ("lit at its origin", lambda o: _set(o, "positions", "<f8", 1, (30, -40, -2), 3), PROP_STAGE),
        ("one unit off", lambda o: _set(o, "positions", "<f8", 0, (10, 20, 151), 3), PROP_STAGE),
        ("another prop's", lambda o: _set(o, "prop", "<i4", 2, 0), PROP_STAGE),
        ("a prop the map lacks", lambda o: _set(o, "prop", "<i4", 3, 9), PROP_STAGE),
        ("a darker cube", lambda o: _set(o, "cube", "<f4", 2, 0.0, 18), "cube"),
        ("a light dropped", lambda o: _set(o, "lights", "<i4", 0, -1, 4), "lights"),
    ],
    ids=lambda v: v if isinstance(v, str) else "",
)
def test_replay_rejects_a_tampered_prop_trace(
    recorded: tuple[Path, Path], tmp_path: Path, name: str, change: Any, stage: str, capsys: pytest.CaptureFixture[str]
) -> None:
    bsp, trace_file = recorded
    data = _tampered(trace_file, change)
    report = replay(bsp, parse_trace(data, name))
    assert not report.ok and report.counts[stage] == 1, (name, report.counts)
    assert sum(report.counts.values()) == 1
    shown = report.mismatches[0].to_dict()
    assert shown["stage"] == stage
    if stage == PROP_STAGE:
        assert "prop" in shown["expected"] and shown["expected"]["prop"] == shown["recorded"]["prop"]
        assert "static prop" in format_report(report)
    (tmp_path / "t.msgpack").write_bytes(data)
    assert main(["replay", str(bsp), str(tmp_path / "t.msgpack")]) == 1
    capsys.readouterr()


def test_a_prop_record_with_garbage_indices_is_refused(recorded: tuple[Path, Path]) -> None:
    _, trace_file = recorded
    with pytest.raises(TraceError, match="prop: expected prop indices >= 0 or -1"):
        parse_trace(_tampered(trace_file, lambda o: _set(o, "prop", "<i4", 0, -2)), "t")
    with pytest.raises(TraceError, match="prop: expected 16 bytes for 4 lookups"):
        parse_trace(_tampered(trace_file, lambda o: o.update(prop=o["prop"][:-4])), "t")
    with pytest.raises(TraceError, match="prop: expected a bin field, found str"):
        parse_trace(_tampered(trace_file, lambda o: o.update(prop="0 1 2 3")), "t")


def test_a_trace_without_prop_records_reports_no_prop_stage(recorded: tuple[Path, Path]) -> None:
    bsp, trace_file = recorded
    trace = parse_trace(_tampered(trace_file, lambda o: o.pop("prop")), "t")
    assert trace.prop is None
    report = replay(bsp, trace)
    assert report.ok and PROP_STAGE not in report.counts  # every lookup still checked, as plain lookups


def test_designed_props_round_trip_through_compare(tmp_path: Path) -> None:
    # Props given directly (every lighting-origin source, baked rows), compared against the same arrays.
    props_sidecar(designed_map(tmp_path), None, tmp_path / "sc")
    arrays = read_sidecar(tmp_path / "sc").arrays
    trace = read_trace(_record(tmp_path / "sc", tmp_path, "--cube-only"))
    assert trace.lighting is None and trace.count == 6
    counts, shown = compare(arrays, trace)
    assert not any(counts.values()) and not shown
    check = check_props(arrays, trace)
    assert check is not None and check.props == 6 and not check.bad.any()
    moved = arrays.replace(propLightingOrigins=arrays.propLightingOrigins + np.float32(1))  # a stale sidecar's props
    counts, shown = compare(moved, trace)
    assert counts[PROP_STAGE] == 6 and shown[0].expected_position == [11.0, 21.0, 151.0]


def test_replay_needs_the_game_folder_the_props_were_built_with(tmp_path: Path) -> None:
    bsp = SHARED_PROPS / "maps" / "elc_servers.bsp"
    require_shared_props(bsp)
    result = build(bsp, tmp_path / "sc", game_dir=SHARED_PROPS)
    assert result.files.manifest.static_props.origin_sources[1] > 0  # lit at MDL illumpositions
    trace = read_trace(_record(tmp_path / "sc", tmp_path))
    report = replay(bsp, trace, game_dir=SHARED_PROPS)
    assert report.ok and report.counts[PROP_STAGE] == 0, report.to_dict()
    without = replay(bsp, trace)  # the rebuilt props fall back elsewhere: another sidecar than the trace's
    assert not without.ok and without.sidecar["status"] == "stale" and without.counts[PROP_STAGE] > 0
    assert main(["replay", str(bsp), str(tmp_path / "props.msgpack"), "--game-dir", str(SHARED_PROPS)]) == 0
