"""The verifier checks world lighting (trace 1.1): the local lights, their order, the folded cube.

Each wrong client is simulated by running the reference on deliberately altered arrays or by
altering its answers; the replay must name the "lights" or "folded cube" stage.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from leafcube.bsp.structs import LEAF_FLAGS_SKY
from leafcube.build import build
from leafcube.cli import main
from leafcube.errors import TraceError
from leafcube.reference.lighting import compute_lighting, style_values
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.read import read_sidecar
from leafcube.testing.sample import sample_map_bytes
from leafcube.testing.trace import encode_trace, identity_of
from leafcube.verify.replay import replay
from leafcube.verify.trace import TraceLighting, parse_trace


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SidecarArrays, str, np.ndarray]:
    root = tmp_path_factory.mktemp("replay-lights")
    bsp = root / "leafcube_sample.bsp"
    bsp.write_bytes(sample_map_bytes())
    build(bsp, root / "sidecar")
    sidecar = read_sidecar(root / "sidecar")
    manifest = (root / "sidecar" / "manifest.json").read_bytes()
    return bsp, sidecar.arrays, manifest, style_values(sidecar.manifest.light_styles)


def _points(n: int = 3000) -> np.ndarray:
    rng = np.random.default_rng(11)
    return rng.uniform((-64, -64, -64), (1600, 1152, 320), (n, 3))


def _encode(
    manifest: bytes, points: np.ndarray, arrays: SidecarArrays, values: np.ndarray, **changes: np.ndarray
) -> bytes:
    """A trace 1.2 of the reference's answers on ``arrays`` against the sidecar with this manifest.json,
    with fields replaced by ``changes``."""
    r = compute_lighting(arrays, points, values)
    fields = dict(
        lights=r.lights, lit_cube=r.cube, style_set=np.zeros(len(points), np.int32), style_values=values[None]
    )
    fields.update(changes)
    lighting = TraceLighting(**fields)
    sha, identity = hashlib.sha256(manifest).hexdigest(), identity_of(manifest)
    return encode_trace(sha, points, r.leaf, r.lit, r.ambient_cube, "1.1", lighting=lighting, identity=identity)


def test_a_correct_lighting_trace_replays_clean(sample, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    bsp, arrays, manifest, values = sample
    points = _points()
    data = _encode(manifest, points, arrays, values)
    trace = parse_trace(data, "t")
    assert trace.format_version == "1.2" and trace.lighting is not None and trace.identity is not None
    report = replay(bsp, trace)
    assert report.ok, report.counts
    lit = compute_lighting(arrays, points, values)
    assert (lit.lights >= 0).sum() > 1000 and (lit.candidates > 4).any()  # the sample exercises lights and folding
    path = tmp_path / "t.msgpack"
    path.write_bytes(data)
    assert main(["replay", str(bsp), str(path)]) == 0


def _without_pvs(arrays: SidecarArrays) -> SidecarArrays:
    assert arrays.clusterLights is not None
    everything = np.tile(arrays.clusterLights[0], (len(arrays.clusterLights), 1))
    return arrays.replace(clusterLights=everything)


def _sky_everywhere(arrays: SidecarArrays) -> SidecarArrays:
    assert arrays.leafVis is not None
    vis = arrays.leafVis.copy()
    vis[:, 1] |= LEAF_FLAGS_SKY
    return arrays.replace(leafVis=vis)


def _in_ambient_cube_ignored(arrays: SidecarArrays) -> SidecarArrays:
    assert arrays.lightInfo is not None
    info = arrays.lightInfo.copy()
    info[:, 2] = 0
    return arrays.replace(lightInfo=info)


@pytest.mark.parametrize(
    ("wrong", "stage"),
    [
        ("no PVS", "lights"),
        ("sun everywhere", "lights"),
        ("in-ambient-cube lights added again", "lights"),
        ("styles ignored", "lights"),
        ("lowest first", "lights"),
        ("nothing folded", "folded cube"),
        ("folded twice", "folded cube"),
    ],
)
def test_wrong_lighting_clients_are_caught(sample, wrong: str, stage: str) -> None:  # type: ignore[no-untyped-def]
    bsp, arrays, manifest, values = sample
    points = _points()
    right = compute_lighting(arrays, points, values)
    if wrong in ("no PVS", "sun everywhere", "in-ambient-cube lights added again"):
        alter = {"no PVS": _without_pvs, "sun everywhere": _sky_everywhere}.get(wrong, _in_ambient_cube_ignored)
        answer = compute_lighting(alter(arrays), points, values)  # the wrong client's answers...
        data = _encode(manifest, points, arrays, values, lights=answer.lights, lit_cube=answer.cube)  # ...recorded
    elif wrong == "styles ignored":
        off = values.copy()
        off[32] = 0.0  # the desk lamp switched off: the trace says so, the client lit it anyway
        r = compute_lighting(arrays, points, values)
        data = _encode(manifest, points, arrays, off, lights=r.lights, lit_cube=r.cube)
    elif wrong == "lowest first":
        reversed_lights = right.lights.copy()
        full = (right.lights >= 0).all(axis=1)
        reversed_lights[full] = right.lights[full][:, ::-1]
        data = _encode(manifest, points, arrays, values, lights=reversed_lights)
    elif wrong == "nothing folded":
        data = _encode(manifest, points, arrays, values, lit_cube=right.ambient_cube)
    else:
        twice = right.ambient_cube + 2 * (right.cube - right.ambient_cube)
        data = _encode(manifest, points, arrays, values, lit_cube=twice.astype(np.float32))
    report = replay(bsp, parse_trace(data, "wrong"))
    assert not report.ok and report.sidecar["matches"]
    caught = {name for name, n in report.counts.items() if n}
    # A wrong candidate set changes the local lights where it reaches the top four, else only the fold.
    assert stage in caught and caught <= {"lights", "folded cube"}, report.counts
    if stage == "folded cube":
        assert caught == {stage}
    first = report.mismatches[0]
    assert first.stage in caught and first.recorded_lights is not None


def test_equal_scores_may_trade_places(tmp_path: Path) -> None:
    # Two identical lamps at the same distance: equal scores, so either order is a client's rounding.
    from leafcube.testing.testmap import Leaf, Sample, Split, WorldLight, build_map, uniform_cube

    tree = Split(
        0,
        0.0,
        Leaf(samples=[Sample((9, 9, 9), uniform_cube(9, 9, 9))]),
        Leaf(samples=[Sample((1, 2, 3), uniform_cube(3, 2, 1))]),
    )
    lamps = [WorldLight(1, (0.0, 0.0, 200.0), (1.0, 1.0, 1.0)), WorldLight(1, (0.0, 0.0, 200.0), (1.0, 1.0, 1.0))]
    bsp = tmp_path / "twins.bsp"
    bsp.write_bytes(build_map(tree, ((-256, -256, 0), (256, 256, 256)), hdr="none", lights=lamps).data)
    build(bsp, tmp_path / "sidecar")
    sidecar = read_sidecar(tmp_path / "sidecar")
    manifest = (tmp_path / "sidecar" / "manifest.json").read_bytes()
    points = np.random.default_rng(3).uniform((-250, -250, 1), (250, 250, 190), (200, 3))
    values = style_values(())
    right = compute_lighting(sidecar.arrays, points, values)
    assert np.all(right.lights[:, :2] == [0, 1]) and np.all(right.scores[:, 0] == right.scores[:, 1])
    swapped = right.lights.copy()
    swapped[:, :2] = [1, 0]
    assert replay(bsp, parse_trace(_encode(manifest, points, sidecar.arrays, values, lights=swapped), "t")).ok
    duplicated = right.lights.copy()
    duplicated[:, :2] = [0, 0]  # the same light twice is never another client's rounding
    report = replay(bsp, parse_trace(_encode(manifest, points, sidecar.arrays, values, lights=duplicated), "t"))
    assert report.counts["lights"] == len(points)


def test_swapped_lights_with_different_scores_are_not_accepted(sample) -> None:  # type: ignore[no-untyped-def]
    bsp, arrays, manifest, values = sample
    points = _points(500)
    right = compute_lighting(arrays, points, values)
    rows = np.flatnonzero((right.lights[:, 1] >= 0) & (right.scores[:, 0] > right.scores[:, 1] * (1 + 1e-6)))
    assert rows.size
    swapped = right.lights.copy()
    swapped[rows, 0], swapped[rows, 1] = right.lights[rows, 1], right.lights[rows, 0]
    report = replay(bsp, parse_trace(_encode(manifest, points, arrays, values, lights=swapped), "t"))
    assert report.counts["lights"] == rows.size


def test_style_snapshots_are_replayed_per_lookup(sample) -> None:  # type: ignore[no-untyped-def]
    bsp, arrays, manifest, values = sample
    points = _points(1000)
    off = values.copy()
    off[32] = 0.0
    half = len(points) // 2
    a = compute_lighting(arrays, points[:half], values)
    b = compute_lighting(arrays, points[half:], off)
    lighting = TraceLighting(
        lights=np.concatenate([a.lights, b.lights]),
        lit_cube=np.concatenate([a.cube, b.cube]),
        style_set=np.repeat(np.array([0, 1], np.int32), [half, len(points) - half]),
        style_values=np.stack([values, off]),
    )
    r = compute_lighting(arrays, points, values)
    sha, identity = hashlib.sha256(manifest).hexdigest(), identity_of(manifest)
    trace = parse_trace(encode_trace(sha, points, r.leaf, r.lit, r.ambient_cube, "1.1", lighting, identity), "t")
    assert replay(bsp, trace).ok
    assert not np.array_equal(b.lights, compute_lighting(arrays, points[half:], values).lights)  # the snapshot mattered


@pytest.mark.parametrize("drop", ["lights", "litCube", "styleSet", "styleValues", "styleSetCount"])
def test_lighting_fields_come_together(sample, drop: str) -> None:  # type: ignore[no-untyped-def]
    import msgpack

    _, arrays, manifest, values = sample
    obj = msgpack.unpackb(_encode(manifest, _points(10), arrays, values))
    del obj[drop]
    with pytest.raises(TraceError, match=f"missing {drop}"):
        parse_trace(msgpack.packb(obj, use_bin_type=True), "t")


def test_a_style_set_out_of_range_is_refused(sample) -> None:  # type: ignore[no-untyped-def]
    _, arrays, manifest, values = sample
    data = _encode(manifest, _points(10), arrays, values, style_set=np.full(10, 3, np.int32))
    with pytest.raises(TraceError, match="styleSet"):
        parse_trace(data, "t")
