"""Format 1.1 sidecars: the lighting arrays round-trip, a 1.0 sidecar still reads, bad light arrays are refused."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from leafcube.build import build, build_in_memory
from leafcube.errors import SidecarError
from leafcube.reference.lighting import compute_lighting, style_values
from leafcube.sidecar import BUFFER_NAME, MANIFEST_NAME
from leafcube.sidecar.format import FORMAT
from leafcube.sidecar.manifest import Manifest, parse_manifest_bytes
from leafcube.sidecar.read import read_sidecar
from leafcube.sidecar.write import layout_buffer, sidecar_counts, write_sidecar
from leafcube.testing.sample import sample_map_bytes
from sidecar.test_sidecar_roundtrip import _rewrite_array


@pytest.fixture
def sample_bsp(tmp_path: Path) -> Path:
    bsp = tmp_path / "leafcube_sample.bsp"
    bsp.write_bytes(sample_map_bytes())
    return bsp


@pytest.fixture
def lit_sidecar(sample_bsp: Path, tmp_path: Path) -> Path:
    build(sample_bsp, tmp_path / "sidecar")
    return tmp_path / "sidecar"


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_lighting_arrays_round_trip(sample_bsp: Path, tmp_path: Path, compression: str) -> None:
    result = build(sample_bsp, tmp_path / "out", compression=compression)
    back = read_sidecar(tmp_path / "out")
    assert back.manifest.format_version == FORMAT.version
    for name in (a.name for a in FORMAT.arrays if a.since == "1.1"):
        np.testing.assert_array_equal(getattr(back.arrays, name), getattr(result.arrays, name), err_msg=name)
    assert back.manifest.counts["lights"] == 9 and back.manifest.world_lights is not None
    assert [(s.style, s.starts_on, s.targetnames) for s in back.manifest.light_styles] == [
        (10, True, ()),
        (32, True, ("desk_lamp",)),
    ]
    expected = {"flavour": "hdr", "lumpVersion": 0, "visibility": True, "dropped": 0}
    assert back.manifest.world_lights.to_dict() == expected


def _as_format_1_0(result: Any, folder: Path) -> None:
    """Write what a 1.0 writer wrote: the seven 1.0 arrays, formatVersion "1.0", no light fields."""
    arrays = result.arrays
    buffer, infos = layout_buffer(arrays, "1.0")
    m = result.files.manifest
    old = Manifest(
        format_version="1.0",
        generator=m.generator,
        source=m.source,
        lighting=m.lighting,
        counts=sidecar_counts(arrays, "1.0"),
        buffer=dataclasses.replace(
            m.buffer,
            uri=BUFFER_NAME,
            compression="none",
            byte_length=len(buffer),
            stored_byte_length=len(buffer),
            sha256=hashlib.sha256(buffer).hexdigest(),
            stored_sha256=hashlib.sha256(buffer).hexdigest(),
        ),
        arrays=infos,
    )
    files = dataclasses.replace(result.files, files={MANIFEST_NAME: old.to_json_bytes(), BUFFER_NAME: buffer})
    write_sidecar(files, folder)


def test_a_format_1_0_sidecar_still_reads_and_lights_with_the_cube_alone(
    sample_bsp: Path, tmp_path: Path, manifest_validator: Any
) -> None:
    result = build_in_memory(sample_bsp)
    _as_format_1_0(result, tmp_path / "old")
    manifest = json.loads((tmp_path / "old" / MANIFEST_NAME).read_text())
    manifest_validator.validate(manifest)
    assert "worldLights" not in manifest and next(iter(manifest["arrays"])) == "planes"
    old = read_sidecar(tmp_path / "old")
    assert old.manifest.format_version == "1.0"
    assert len(old.arrays.lightParams) == 0 and old.arrays.clusterLights.tolist() == [[0, 0]]  # the zero fill
    points = np.random.default_rng(0).uniform((0, 0, 0), (1536, 1088, 256), (500, 3))
    lit = compute_lighting(old.arrays, points, style_values(()))
    assert np.all(lit.lights == -1)
    np.testing.assert_array_equal(lit.cube, lit.ambient_cube)
    new = compute_lighting(result.arrays, points, style_values(()))
    np.testing.assert_array_equal(lit.ambient_cube, new.ambient_cube)  # the same 1.0 answers
    assert (new.lights >= 0).any()


def test_a_1_1_manifest_needs_its_light_fields(lit_sidecar: Path) -> None:
    data = json.loads((lit_sidecar / MANIFEST_NAME).read_text())
    for key in ("worldLights", "lightStyles"):
        broken = {k: v for k, v in data.items() if k != key}
        with pytest.raises(SidecarError, match=rf"manifest\.{key}: missing"):
            parse_manifest_bytes(json.dumps(broken).encode(), "m")
    broken = json.loads(json.dumps(data))
    del broken["counts"]["lights"]
    with pytest.raises(SidecarError, match=r"counts\.lights: missing"):
        parse_manifest_bytes(json.dumps(broken).encode(), "m")
    broken = json.loads(json.dumps(data))
    broken["lightStyles"] = list(reversed(broken["lightStyles"]))
    with pytest.raises(SidecarError, match="ascending"):
        parse_manifest_bytes(json.dumps(broken).encode(), "m")


@pytest.mark.parametrize(
    ("name", "change", "words"),
    [
        ("lightInfo", lambda v: v.__setitem__((0, 0), 5), "light type"),
        ("lightInfo", lambda v: v.__setitem__((1, 1), 64), "light style"),
        ("lightParams", lambda v: v.__setitem__((2, 4), np.inf), "NaN or infinite"),
        ("clusterLights", lambda v: v.__setitem__((0, 1), 10**6), "range runs outside"),
        ("clusterLights", lambda v: v.__setitem__((1, 0), -1), "range runs outside"),
        ("visibleLights", lambda v: v.__setitem__(0, 60000), "light index is outside"),
        ("visibleLights", lambda v: v.__setitem__(1, v[0]), "strictly ascending"),
    ],
)
def test_bad_light_arrays_are_refused(lit_sidecar: Path, name: str, change: Any, words: str) -> None:
    _rewrite_array(lit_sidecar, name, change)
    with pytest.raises(SidecarError, match=words):
        read_sidecar(lit_sidecar)
