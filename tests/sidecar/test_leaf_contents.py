"""Format 1.2: every leaf's contents (leafContents) and the lookup's ``solid`` flag.

``solid`` is ``leafContents[leaf] & CONTENTS_SOLID`` (0x1) for the leaf the walk ends in (the spec's "Leaf
contents"). The raw contents round-trip from every leaf lump layout (v19 inline cubes, per-leaf cubes, indexed
samples; big-endian and LZMA too); solid changes nothing else a lookup gives; a 1.1 sidecar reads with the zero
fill (no leaf solid) and an older reader reads a 1.2 sidecar unchanged; on the shared maps a point far outside
is solid and entity origins are in open leafs (all but a handful).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import real_map_params, require_real_maps
from designed_maps import build_rooms, write_map
from leafcube.bsp.world import read_entity_origins, read_world
from leafcube.build import build, build_in_memory
from leafcube.inspect import format_summary, inspect_path
from leafcube.reference.lighting import compute_lighting
from leafcube.reference.lookup import CONTENTS_SOLID, LookupResult, lookup, solid_leaves
from leafcube.sidecar import BUFFER_NAME, MANIFEST_NAME
from leafcube.sidecar.format import FORMAT
from leafcube.sidecar.manifest import Manifest
from leafcube.sidecar.read import read_sidecar
from leafcube.sidecar.write import layout_buffer, sidecar_counts, write_sidecar
from leafcube.testing.testmap import Borrow, BuiltMap, Leaf, Sample, Split, build_map, uniform_cube

SOLID, WINDOW, GRATE, WATER, DETAIL, PLAYERCLIP, TRANSLUCENT, LADDER = (
    0x1, 0x2, 0x8, 0x20, 0x8000000, 0x10000, 0x10000000, 0x20000000,
)  # fmt: skip
BOX = ((-1024.0, -1024.0, -256.0), (1024.0, 1024.0, 1024.0))
CUBE = uniform_cube(120, 110, 100)


def shell_map(layout: str = "indexed", **kwargs: Any) -> BuiltMap:
    """A room (x, y in -512..512, z in 0..512) inside a solid shell, as vbsp fills a sealed map's outside,
    split into leafs of several contents: open, glass, a grate ladder, water, a solid | detail block."""

    def lit(name: str, contents: int = 0) -> Leaf:
        return Leaf(contents=contents, samples=[Sample((128, 128, 128), CUBE)], name=name)

    room = Split(
        0,
        0.0,
        Split(1, 0.0, lit("open"), lit("glass", TRANSLUCENT | WINDOW)),
        Split(
            1,
            0.0,
            Split(2, 256.0, lit("ladder", LADDER | TRANSLUCENT | GRATE), lit("water", WATER)),
            Leaf(contents=SOLID | DETAIL, samples=Borrow("open"), name="block"),
        ),
    )
    shell = Split(
        0,
        -512.0,
        Split(
            0,
            512.0,
            Leaf(contents=SOLID, samples=Borrow("open"), name="east"),
            Split(
                1,
                -512.0,
                Split(
                    1,
                    512.0,
                    Leaf(contents=SOLID, samples=Borrow("open"), name="north"),
                    Split(
                        2,
                        0.0,
                        Split(2, 512.0, Leaf(contents=SOLID, samples=Borrow("open"), name="above"), room),
                        Leaf(contents=SOLID, samples=Borrow("open"), name="below"),
                    ),
                ),
                Leaf(contents=SOLID | PLAYERCLIP, samples=Borrow("open"), name="south"),
            ),
        ),
        Leaf(contents=SOLID, samples=Borrow("open"), name="west"),
    )
    if layout == "inline":
        kwargs.setdefault("hdr", "none")
        kwargs.setdefault("version", 19)
    return build_map(shell, BOX, layout=layout, **kwargs)  # type: ignore[arg-type]


SOLID_NAMES = {"east", "north", "above", "below", "south", "west", "block"}
POINTS = {  # a point in each leaf, and far outside
    "open": (256, 256, 128),
    "glass": (256, -256, 128),
    "ladder": (-256, 256, 384),
    "water": (-256, 256, 128),
    "block": (-256, -256, 128),
    "east": (800, 0, 128),
    "west": (-800, 0, 128),
    "north": (0, 800, 128),
    "south": (0, -800, 128),
    "above": (0, 0, 800),
    "below": (0, 0, -100),
}
FAR = np.array([[1e6, 0, 0], [-1e6, -1e6, -1e6], [0, 0, 1e5], [0, 0, -1e5], [3e4, -3e4, 500]])


@pytest.mark.parametrize(
    "variant",
    ["indexed", "per_leaf", "inline", "big-endian", "lzma", "l4d2"],
)
def test_leaf_contents_round_trip_from_every_leaf_layout(variant: str, tmp_path: Path) -> None:
    kwargs: dict[str, Any] = {
        "big-endian": {"big_endian": True},
        "lzma": {"compress": True, "version": 21},
        "l4d2": {"version": 21, "l4d2_order": True},
    }.get(variant, {})
    layout = variant if variant in ("indexed", "per_leaf", "inline") else "indexed"
    built = shell_map(layout, **kwargs)
    bsp = write_map(tmp_path, built, "shell.bsp")
    world = read_world(bsp)
    assert world.leaf_lump_version == (0 if layout == "inline" else 1)
    truth = [leaf.contents for leaf in built.leaves]
    assert world.leaf_contents.dtype == np.int32 and world.leaf_contents.tolist() == truth
    build(bsp, tmp_path / "sidecar", compression="zstd")
    back = read_sidecar(tmp_path / "sidecar")
    assert back.manifest.format_version == FORMAT.version and back.manifest.counts["leafs"] == len(truth)
    assert back.arrays.leafContents.dtype == np.int32 and back.arrays.leafContents.tolist() == truth
    ahead = len(FORMAT.arrays_of("1.2")) - len(FORMAT.arrays_of("1.1"))
    assert list(back.manifest.arrays)[ahead - 1] == "leafContents"  # the last 1.2 array, before 1.1's
    assert solid_leaves(back.arrays).tolist() == [bool(c & CONTENTS_SOLID) for c in truth]


def test_solid_is_the_leafs_contents_and_solid_bit(tmp_path: Path) -> None:
    built = shell_map()
    arrays = build_in_memory(write_map(tmp_path, built, "shell.bsp")).arrays
    points = np.array(list(POINTS.values()), dtype=np.float64)
    got = lookup(arrays, points)
    assert [built.leaves[leaf].name for leaf in got.leaf] == list(POINTS)
    assert got.solid.dtype == np.bool_ and got.solid.shape == (len(POINTS),)
    assert dict(zip(POINTS, got.solid.tolist(), strict=True)) == {name: name in SOLID_NAMES for name in POINTS}
    # Glass, a grate ladder and water are inside the map: only the solid bit counts.
    assert arrays.leafContents[built.names["glass"]] == TRANSLUCENT | WINDOW
    # Far outside the world box every point is in the shell.
    far = lookup(arrays, FAR)
    assert far.solid.all()
    # Leaf 0, vbsp's error leaf, is solid too (no node points to it).
    assert arrays.leafContents[0] == SOLID and solid_leaves(arrays)[0]


def test_solid_changes_nothing_else(tmp_path: Path) -> None:
    built = shell_map()
    arrays = build_in_memory(write_map(tmp_path, built, "shell.bsp")).arrays
    rng = np.random.default_rng(4)
    points = rng.uniform(-1500, 1500, (20000, 3))
    emptied = arrays.replace(leafContents=np.zeros_like(arrays.leafContents))
    got, empty = lookup(arrays, points), lookup(emptied, points)
    assert got.solid.any() and not got.solid.all() and not empty.solid.any()
    for name in ("leaf", "lit", "cube"):
        np.testing.assert_array_equal(getattr(got, name), getattr(empty, name), err_msg=name)
    # Solid leafs borrow: a point in the shell is lit, with the borrowed cube.
    assert got.lit[got.solid].all()
    np.testing.assert_array_equal(got.solid, arrays.leafContents[got.leaf] & 1 == 1)
    # Lighting is the same whatever the contents.
    a, b = compute_lighting(arrays, points[:2000]), compute_lighting(emptied, points[:2000])
    np.testing.assert_array_equal(a.cube, b.cube)
    np.testing.assert_array_equal(a.lights, b.lights)


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_nan_and_infinite_positions_take_their_leafs_solid_flag(tmp_path: Path) -> None:
    built = build_rooms("indexed")
    arrays = build_in_memory(write_map(tmp_path, built)).arrays
    points = np.array([[np.nan, 0, 0], [0, np.inf, 0], [-np.inf, -np.inf, -np.inf], [np.nan] * 3])
    got = lookup(arrays, points)
    assert not got.lit.any()
    np.testing.assert_array_equal(got.solid, [built.leaves[leaf].contents & 1 == 1 for leaf in got.leaf])


def test_a_result_made_without_solid_reports_none() -> None:
    r = LookupResult(np.zeros(3, np.int32), np.ones(3, bool), np.zeros((3, 6, 3), np.float32))
    assert r.solid.dtype == np.bool_ and r.solid.tolist() == [False] * 3
    given = LookupResult(r.leaf, r.lit, r.cube, np.array([True, False, True]))
    assert given.solid.tolist() == [True, False, True]


def _as_version(result: Any, folder: Path, version: str) -> None:
    """Write what an older writer wrote: the arrays of ``version``, its counts and formatVersion."""
    arrays = result.arrays
    buffer, infos = layout_buffer(arrays, version)
    m = result.files.manifest
    digest = hashlib.sha256(buffer).hexdigest()
    old = dataclasses.replace(
        m,
        format_version=version,
        counts=sidecar_counts(arrays, version),
        buffer=dataclasses.replace(
            m.buffer,
            uri=BUFFER_NAME,
            compression="none",
            byte_length=len(buffer),
            stored_byte_length=len(buffer),
            sha256=digest,
            stored_sha256=digest,
        ),
        arrays=infos,
    )
    assert isinstance(old, Manifest)
    files = dataclasses.replace(result.files, files={MANIFEST_NAME: old.to_json_bytes(), BUFFER_NAME: buffer})
    write_sidecar(files, folder)


def test_a_1_1_sidecar_reads_with_no_leaf_solid(tmp_path: Path, manifest_validator: Any) -> None:
    built = shell_map()
    result = build_in_memory(write_map(tmp_path, built, "shell.bsp"))
    _as_version(result, tmp_path / "old", "1.1")
    manifest = json.loads((tmp_path / "old" / MANIFEST_NAME).read_text())
    manifest_validator.validate(manifest)
    assert manifest["formatVersion"] == "1.1" and "leafContents" not in manifest["arrays"]
    assert next(iter(manifest["arrays"])) == "leafVis"
    old = read_sidecar(tmp_path / "old")
    # The zero fill: contents 0 (CONTENTS_EMPTY) in every leaf, so nothing is solid.
    assert old.arrays.leafContents.shape == (len(built.leaves),) and not old.arrays.leafContents.any()
    assert not solid_leaves(old.arrays).any()
    for a in FORMAT.arrays_of("1.1"):
        np.testing.assert_array_equal(old.arrays[a.name], result.arrays[a.name], err_msg=a.name)
    points = np.concatenate([np.array(list(POINTS.values()), dtype=np.float64), FAR])
    then, now = lookup(old.arrays, points), lookup(result.arrays, points)
    assert not then.solid.any() and now.solid.any()
    for name in ("leaf", "lit", "cube"):
        np.testing.assert_array_equal(getattr(then, name), getattr(now, name), err_msg=name)
    # inspect says so.
    info = inspect_path(tmp_path / "old")
    assert info["solidLeafs"] == 0 and "contents not stored" in format_summary(info)


def test_an_older_reader_reads_a_newer_sidecar_unchanged(tmp_path: Path) -> None:
    built = shell_map()
    bsp = write_map(tmp_path, built, "shell.bsp")
    result = build(bsp, tmp_path / "sidecar", compression="zstd")
    older = dataclasses.replace(
        FORMAT,
        version="1.1",
        arrays=tuple(a for a in FORMAT.arrays if a.since != "1.2"),
        counts=tuple(c for c in FORMAT.counts if c.since != "1.2"),
        keys=tuple(k for k in FORMAT.keys if k.since != "1.2"),
    )
    back = read_sidecar(tmp_path / "sidecar", spec=older)
    assert back.manifest.format_version == FORMAT.version and not hasattr(back.arrays, "leafContents")
    for a in older.arrays:
        np.testing.assert_array_equal(back.arrays[a.name], result.arrays[a.name], err_msg=a.name)


def test_inspect_counts_the_solid_leafs(tmp_path: Path) -> None:
    built = shell_map()
    bsp = write_map(tmp_path, built, "shell.bsp")
    solid = sum(1 for leaf in built.leaves if leaf.contents & 1)
    assert solid == len(SOLID_NAMES) + 1  # and leaf 0
    info = inspect_path(bsp)
    assert info["solidLeafs"] == solid
    assert f"{len(built.leaves)} leafs ({solid} solid;" in format_summary(info)
    build(bsp, tmp_path / "sidecar")
    info = inspect_path(tmp_path / "sidecar")
    assert info["solidLeafs"] == solid
    assert f"{len(built.leaves)} leafs ({solid} solid)" in format_summary(info)


# Entity origins in a solid leaf on the shared maps, at this commit: an infodecal on a wall (2000_csgo), an oil
# drum sunk in the floor (cs_crackhouse), a light_spot in a wall (generic_test_gmod), a door model in its frame
# (ph_hotel_hall_day). Every other entity origin of every map is in an open leaf.
SOLID_ORIGINS = {"2000_csgo": 1, "cs_crackhouse": 1, "generic_test_gmod": 1, "ph_hotel_hall_day": 1}
# generic_test_gmod has no vis data (a map vbsp did not seal): its outside is not filled, so not solid.
UNSEALED = {"generic_test_gmod"}


@pytest.mark.parametrize("bsp", real_map_params())
def test_real_maps_solid_outside_and_open_at_entity_origins(bsp: Path | None) -> None:
    require_real_maps()
    assert bsp is not None
    result = build_in_memory(bsp)
    arrays = result.arrays
    assert arrays.leafContents[0] == SOLID, "vbsp's leaf 0 is CONTENTS_SOLID"
    solid = solid_leaves(arrays)
    assert 0 < solid.sum() < len(solid)
    world = result.world
    corners = [world.world_maxs.astype(np.float64) + 64, world.world_mins.astype(np.float64) - 64]
    outside = np.concatenate([FAR, corners])
    far = lookup(arrays, outside)
    if bsp.stem in UNSEALED:
        assert result.world.visibility is None and not far.solid.any()
    else:
        assert far.solid.all(), f"{bsp.name}: a point outside the map is not in a solid leaf"
    origins = read_entity_origins(bsp)
    at = lookup(arrays, origins)
    assert int(at.solid.sum()) == SOLID_ORIGINS.get(bsp.stem, 0), f"{bsp.name}: {at.solid.sum()} of {len(origins)}"
