"""Replay knows a sidecar by its content (trace 1.2): the uncompressed buffer's sha256, the source
BSP's sha256 and file name, and the flavour built. Compression and zstd level never matter; another
revision of the map or another leafcube's arrays are stale, another map is foreign; a legacy trace
(1.0, 1.1) is still identified by its manifest sha256 at the default build options.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import leafcube.bsp.world
import leafcube.build
from conftest import ROOT, SCHEMAS, require_node
from leafcube.build import build
from leafcube.cli import main
from leafcube.reference.lighting import compute_lighting, style_values
from leafcube.reference.lookup import lookup
from leafcube.sidecar.write import layout_buffer
from leafcube.testing.sample import sample_map_bytes
from leafcube.testing.testmap import Leaf, Sample, Split, WorldLight, build_map, uniform_cube
from leafcube.testing.trace import encode_trace, identity_of
from leafcube.verify.replay import format_report, replay
from leafcube.verify.trace import TraceLighting, parse_trace, read_trace

TRACE_JS = ROOT / "client" / "bin" / "trace.mjs"
WORLD = ((-256, -256, 0), (256, 256, 256))


def _arena(path: Path, *, revision: int = 1, red: int = 9, ldr: str = "compiled", hdr: str = "compiled") -> Path:
    """A two-room map with a lamp; ``red`` tints the first room's samples, ``revision`` is the header's."""
    tree = Split(
        0,
        0.0,
        Leaf(
            samples=[Sample((9, 9, 9), uniform_cube(red, 9, 9))],
            hdr_samples=[Sample((9, 9, 9), uniform_cube(red, 4, 4))],
        ),
        Leaf(samples=[Sample((1, 2, 3), uniform_cube(3, 2, 1))]),
    )
    lamps = [WorldLight(1, (0.0, 0.0, 200.0), (1.0, 1.0, 1.0))]
    hdr_lamps = [WorldLight(1, (0.0, 0.0, 200.0), (6.0, 6.0, 6.0))]
    data = build_map(
        tree,
        WORLD,
        ldr=ldr,
        hdr=hdr,
        lights=lamps,
        hdr_lights=hdr_lamps,
        map_revision=revision,  # type: ignore[arg-type]
    ).data
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def _points(n: int = 400, seed: int = 5) -> np.ndarray:
    return np.random.default_rng(seed).uniform((-250, -250, 1), (250, 250, 250), (n, 3))


def _trace(sidecar: Path, arrays: Any, points: np.ndarray, *, legacy: bool = False, lighting: bool = False) -> bytes:
    """A client's correct trace of ``points`` against the sidecar folder (1.2, or legacy 1.0/1.1)."""
    manifest = (sidecar / "manifest.json").read_bytes()
    sha = hashlib.sha256(manifest).hexdigest()
    version = json.loads(manifest)["formatVersion"]
    identity = None if legacy else identity_of(manifest)
    if lighting:
        values = style_values(())
        r = compute_lighting(arrays, points, values)
        light = TraceLighting(r.lights, r.cube, np.zeros(len(points), np.int32), values[None])
        return encode_trace(sha, points, r.leaf, r.lit, r.ambient_cube, version, lighting=light, identity=identity)
    r2 = lookup(arrays, points)
    return encode_trace(sha, points, r2.leaf, r2.lit, r2.cube, version, identity=identity)


class Reads:
    """Counts reads of the world (read_world_from), BspFile opens (the build's own and read_world's) and flatten
    calls while patched in."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.read_world = self.opens = self.flatten = 0
        read_world, flatten = leafcube.build.read_world_from, leafcube.build.flatten
        bsp_file = leafcube.bsp.world.BspFile

        def counted_read_world(*args: Any, **kwargs: Any) -> Any:
            self.read_world += 1
            return read_world(*args, **kwargs)

        def counted_flatten(*args: Any, **kwargs: Any) -> Any:
            self.flatten += 1
            return flatten(*args, **kwargs)

        def counted_open(*args: Any, **kwargs: Any) -> Any:
            self.opens += 1
            return bsp_file(*args, **kwargs)

        monkeypatch.setattr(leafcube.build, "read_world_from", counted_read_world)
        monkeypatch.setattr(leafcube.build, "flatten", counted_flatten)
        monkeypatch.setattr(leafcube.build, "BspFile", counted_open)
        monkeypatch.setattr(leafcube.bsp.world, "BspFile", counted_open)

    @property
    def counts(self) -> tuple[int, int, int]:
        return self.read_world, self.opens, self.flatten


@pytest.fixture
def reads(monkeypatch: pytest.MonkeyPatch) -> Iterator[Reads]:
    yield Reads(monkeypatch)


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("identity")
    bsp = root / "leafcube_sample.bsp"
    bsp.write_bytes(sample_map_bytes())
    return root, bsp


BUILDS = {
    "none": ["--compress", "none"],
    "zstd": ["--compress", "zstd"],
    "zstd level 3": ["--compress", "zstd", "--zstd-level", "3"],
}


@pytest.mark.parametrize("options", list(BUILDS.values()), ids=list(BUILDS))
def test_every_compression_and_level_replays_ok_from_the_cli(
    sample: tuple[Path, Path], tmp_path: Path, options: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    _, bsp = sample
    out = tmp_path / "sidecar"
    assert main(["build", str(bsp), "-o", str(out), "-q", *options]) == 0
    arrays = leafcube.build.build_in_memory(bsp).arrays
    for lighting in (False, True):
        trace = tmp_path / f"trace-{lighting}.msgpack"
        trace.write_bytes(_trace(out, arrays, _points(2000), lighting=lighting))
        capsys.readouterr()
        assert main(["replay", str(bsp), str(trace)]) == 0, capsys.readouterr().out
        text = capsys.readouterr().out
        assert "built from this BSP (hdr; by content: buffer" in text and text.rstrip().endswith("OK"), text
        assert main(["replay", str(bsp), str(trace), "--json"]) == 0
        report = json.loads(capsys.readouterr().out)
        assert report["ok"] and report["sidecar"]["identifiedBy"] == "content"
        assert report["sidecar"]["status"] == "this BSP" and report["sidecar"]["builtFlavour"] == "hdr"


def test_the_js_recorders_traces_replay_ok_whatever_the_compression(sample: tuple[Path, Path], tmp_path: Path) -> None:
    node = require_node()
    _, bsp = sample
    points = tmp_path / "points.f64"
    _points(3000).astype("<f8").tofile(points)
    schema = _trace_validator()
    for name, options in BUILDS.items():
        out = tmp_path / name.replace(" ", "-")
        assert main(["build", str(bsp), "-o", str(out), "-q", *options]) == 0
        for lighting in ([], ["--lighting", "--time", "1.25"]):
            trace = tmp_path / "trace.msgpack"
            run = subprocess.run(
                [node, str(TRACE_JS), str(out), str(points), "-o", str(trace), *lighting],
                capture_output=True,
                text=True,
                timeout=120,
            )
            assert run.returncode == 0, run.stderr
            parsed = read_trace(trace)
            manifest = json.loads((out / "manifest.json").read_bytes())
            assert parsed.format_version == "1.2" and parsed.identity is not None
            assert parsed.identity.buffer_sha256 == manifest["buffer"]["sha256"]
            assert parsed.identity.source_sha256 == manifest["source"]["sha256"]
            assert parsed.identity.source_file_name == "leafcube_sample.bsp"
            assert parsed.identity.flavour == manifest["lighting"]["flavour"] == "hdr"
            if schema is not None:
                import msgpack

                assert not list(schema.iter_errors(msgpack.unpackb(trace.read_bytes())))
            report = replay(bsp, parsed)
            assert report.ok, (name, lighting, report.to_dict())
            assert report.sidecar["identifiedBy"] == "content"


def test_a_content_trace_reads_the_bsp_once(sample: tuple[Path, Path], tmp_path: Path, reads: Reads) -> None:
    _, bsp = sample
    out = tmp_path / "sidecar"
    result = build(bsp, out, compression="zstd", zstd_level=3)
    data = _trace(out, result.arrays, _points(), lighting=True)
    reads.read_world = reads.opens = reads.flatten = 0
    report = replay(bsp, parse_trace(data, "t"))
    assert report.ok, report.to_dict()
    assert reads.counts == (1, 1, 1), "read_world, BspFile, flatten: once each"


def test_a_legacy_trace_still_identifies_by_manifest(sample: tuple[Path, Path], tmp_path: Path, reads: Reads) -> None:
    _, bsp = sample
    expected = {"none": 1, "zstd": 2}  # uncompressed: the first build matches; zstd: one more, compressed
    for compression, count in expected.items():
        out = tmp_path / compression
        result = build(bsp, out, compression=compression)
        for lighting in (False, True):
            trace = parse_trace(_trace(out, result.arrays, _points(), legacy=True, lighting=lighting), "t")
            assert trace.identity is None and trace.format_version == ("1.1" if lighting else "1.0")
            reads.read_world = reads.opens = reads.flatten = 0
            report = replay(bsp, trace)
            assert report.ok, report.to_dict()
            s = report.sidecar
            assert s["identifiedBy"] == "manifest" and s["compression"] == compression and s["builtFlavour"] == "hdr"
            assert reads.counts == (count, count, count), compression
            assert "legacy trace, by manifest" in format_report(report)


def test_a_legacy_trace_of_another_zstd_level_cannot_be_identified(sample: tuple[Path, Path], tmp_path: Path) -> None:
    _, bsp = sample
    out = tmp_path / "sidecar"
    result = build(bsp, out, compression="zstd", zstd_level=3)
    report = replay(bsp, parse_trace(_trace(out, result.arrays, _points(), legacy=True), "t"))
    assert not report.ok and sum(report.counts.values()) == 0  # every lookup right, the sidecar unknown
    assert report.sidecar["status"] == "stale or foreign" and "--zstd-level" in report.sidecar["reason"]


@pytest.mark.parametrize("change", ["revision", "ambient sample"])
def test_a_trace_of_another_revision_of_the_map_is_stale(tmp_path: Path, change: str) -> None:
    bsp = _arena(tmp_path / "now" / "arena.bsp")
    old = _arena(tmp_path / "then" / "arena.bsp", **({"revision": 2} if change == "revision" else {"red": 200}))
    result = build(old, tmp_path / "sidecar")
    trace = tmp_path / "trace.msgpack"
    trace.write_bytes(_trace(tmp_path / "sidecar", result.arrays, _points()))
    report = replay(bsp, read_trace(trace))
    s = report.sidecar
    assert not report.ok and not s["matches"] and s["status"] == "stale"
    assert s["reason"].startswith("stale sidecar: built from another revision of arena.bsp"), s["reason"]
    assert s["sourceSha256"] != s["rebuilt"]["sourceSha256"]
    if change == "revision":
        assert s["bufferSha256"] == s["rebuilt"]["bufferSha256"] and sum(report.counts.values()) == 0
    else:
        assert report.counts["cube"] > 0
    assert main(["replay", str(bsp), str(trace)]) == 1


def test_a_trace_of_other_arrays_from_the_same_bsp_is_stale(
    sample: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _, bsp = sample
    flatten = leafcube.build.flatten

    def another_version(world: Any) -> Any:  # a leafcube whose flatten rounds the colours otherwise
        arrays, warnings = flatten(world)
        return arrays.replace(sampleColors=arrays.sampleColors ^ 1), warnings

    with monkeypatch.context() as m:
        m.setattr(leafcube.build, "flatten", another_version)
        result = build(bsp, tmp_path / "sidecar")
    report = replay(bsp, parse_trace(_trace(tmp_path / "sidecar", result.arrays, _points(3000)), "t"))
    s = report.sidecar
    assert s["status"] == "stale" and s["sourceSha256"] == s["rebuilt"]["sourceSha256"]
    assert s["reason"].startswith("stale sidecar: built from this BSP, but its arrays"), s["reason"]
    assert "another leafcube version" in format_report(report)
    assert not report.ok


def test_another_maps_trace_is_foreign(sample: tuple[Path, Path], tmp_path: Path) -> None:
    _, bsp = sample
    other = _arena(tmp_path / "arena.bsp")
    result = build(other, tmp_path / "sidecar")
    report = replay(bsp, parse_trace(_trace(tmp_path / "sidecar", result.arrays, _points()), "t"))
    s = report.sidecar
    assert s["status"] == "foreign" and not report.ok
    assert s["reason"].startswith("foreign sidecar: built from arena.bsp"), s["reason"]
    assert "not from leafcube_sample.bsp" in s["reason"]
    # The same with a flavour this BSP lacks: an LDR-only map replays a trace of an HDR sidecar.
    ldr_only = _arena(tmp_path / "ldr" / "ldr_only.bsp", hdr="none")
    sample_build = build(bsp, tmp_path / "sample")
    report = replay(ldr_only, parse_trace(_trace(tmp_path / "sample", sample_build.arrays, _points()), "t"))
    assert report.sidecar["status"] == "foreign" and report.sidecar["flavour"] == "auto"
    assert report.sidecar["replayedFlavour"] == "ldr"


def test_a_renamed_copy_of_the_bsp_is_still_this_bsp(sample: tuple[Path, Path], tmp_path: Path) -> None:
    _, bsp = sample
    result = build(bsp, tmp_path / "sidecar")
    copy = tmp_path / "renamed.bsp"
    copy.write_bytes(bsp.read_bytes())
    report = replay(copy, parse_trace(_trace(tmp_path / "sidecar", result.arrays, _points()), "t"))
    assert report.ok and report.sidecar["sourceFileName"] == "leafcube_sample.bsp"


@pytest.mark.parametrize(
    ("ldr", "hdr", "flavour", "built"),
    [
        ("compiled", "placeholder", "hdr", "hdr"),  # a placeholder side on request, next to a real one
        ("compiled", "placeholder", "auto", "ldr"),
        ("placeholder", "placeholder", "auto", None),  # unlit: auto never picks a placeholder
        ("placeholder", "placeholder", "ldr", "ldr"),
        ("compiled", "compiled", "ldr", "ldr"),  # the flavour auto does not pick
    ],
)
def test_each_flavour_built_is_replayed_as_built(
    tmp_path: Path, reads: Reads, ldr: str, hdr: str, flavour: str, built: str | None
) -> None:
    bsp = _arena(tmp_path / "arena.bsp", ldr=ldr, hdr=hdr)
    out = tmp_path / "sidecar"
    assert main(["build", str(bsp), "-o", str(out), "-q", "--flavour", flavour, "--compress", "zstd"]) == 0
    arrays = leafcube.build.build_in_memory(bsp, flavour=flavour).arrays  # type: ignore[arg-type]
    manifest = json.loads((out / "manifest.json").read_bytes())
    assert manifest["lighting"]["flavour"] == built
    assert manifest["buffer"]["sha256"] == hashlib.sha256(layout_buffer(arrays)[0]).hexdigest()
    others = {
        json.loads(leafcube.build.build_in_memory(bsp, flavour=c).files.manifest_bytes)["buffer"]["sha256"]  # type: ignore[arg-type]
        for c in ("auto", "hdr", "ldr")
        if c == "auto" or c in manifest["lighting"]["flavoursPresent"]
    }
    assert len(others) >= 2, "the flavours give other arrays: replaying the wrong one would show"
    for legacy, count in ((False, 1), (True, None)):
        data = _trace(out, arrays, _points(), legacy=legacy, lighting=True)
        reads.read_world = reads.opens = reads.flatten = 0
        report = replay(bsp, parse_trace(data, "t"))
        assert report.ok, report.to_dict()
        assert report.sidecar["builtFlavour"] == built and report.sidecar["replayedFlavour"] == built
        if count is not None:
            assert reads.counts == (count, count, count)


def test_a_forced_flavour_still_identifies_the_sidecar(sample: tuple[Path, Path], tmp_path: Path) -> None:
    _, bsp = sample
    result = build(bsp, tmp_path / "sidecar")
    trace = parse_trace(_trace(tmp_path / "sidecar", result.arrays, _points(3000)), "t")
    report = replay(bsp, trace, flavour="ldr")
    s = report.sidecar
    assert s["matches"] and s["builtFlavour"] == "hdr" and s["replayedFlavour"] == "ldr"
    assert not report.ok and report.counts["cube"] + report.counts["borrowed leaf"] > 0
    assert replay(bsp, trace, flavour="hdr").ok


def _trace_validator() -> Any:
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((SCHEMAS / "trace.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_the_schema_describes_every_trace_version() -> None:
    import msgpack

    validator = _trace_validator()
    n = 3
    args = (np.zeros((n, 3)), np.zeros(n, np.int32), np.ones(n, bool), np.zeros((n, 6, 3), np.float32))
    manifest = {"buffer": {"sha256": "a" * 64}, "source": {"sha256": "b" * 64, "fileName": "m.bsp"}}
    ident = identity_of(json.dumps({**manifest, "lighting": {"flavour": None}}).encode())
    light = TraceLighting(np.full((n, 4), -1, np.int32), args[3], np.zeros(n, np.int32), np.ones((1, 64)))
    for data in (
        encode_trace("c" * 64, *args),
        encode_trace("c" * 64, *args, "1.1", lighting=light),
        encode_trace("c" * 64, *args, "1.1", identity=ident),
        encode_trace("c" * 64, *args, "1.1", lighting=light, identity=ident),
    ):
        obj = msgpack.unpackb(data)
        assert not list(validator.iter_errors(obj)), obj["formatVersion"]
        parse_trace(data, "t")
    obj = msgpack.unpackb(encode_trace("c" * 64, *args, identity=ident))
    assert obj["formatVersion"] == "1.2" and obj["flavour"] is None
    assert list(validator.iter_errors({k: v for k, v in obj.items() if k != "sourceSha256"}))  # all together
    bare = {k: v for k, v in obj.items() if k not in ("bufferSha256", "sourceSha256", "sourceFileName", "flavour")}
    assert list(validator.iter_errors(bare))  # required from 1.2
    assert not list(validator.iter_errors({**bare, "formatVersion": "1.1"}))
    assert list(validator.iter_errors({**obj, "flavour": "both"}))


def test_a_flavour_the_bsp_lacks_is_reported_not_raised(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bsp = _arena(tmp_path / "arena.bsp", hdr="none")
    result = build(bsp, tmp_path / "sidecar")
    manifest = (tmp_path / "sidecar" / "manifest.json").read_bytes()
    identity = identity_of(manifest)
    assert identity.flavour == "ldr"
    r = lookup(result.arrays, _points())
    sha = hashlib.sha256(manifest).hexdigest()
    forged = dataclasses.replace(identity, flavour="hdr")  # this BSP's source, a flavour it does not have
    trace = tmp_path / "t.msgpack"
    trace.write_bytes(encode_trace(sha, _points(), r.leaf, r.lit, r.cube, "1.1", identity=forged))
    report = replay(bsp, read_trace(trace))
    assert (
        report.sidecar["status"] == "stale"
        and "as hdr, a flavour this leafcube does not find" in report.sidecar["reason"]
    )
    assert main(["replay", str(bsp), str(trace)]) == 1
    assert main(["replay", str(bsp), str(trace), "--flavour", "hdr"]) == 2  # asked for: an error, as before
    assert "no HDR ambient lighting" in capsys.readouterr().err
