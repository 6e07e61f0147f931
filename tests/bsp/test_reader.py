"""The BSP reader (leafcube.bsp.*) on maps we design, against the builder's ground truth.

Table-driven over ambient layout x lump order x LZMA x byte order x BSP version. For each case
``read_world`` must give the builder's planes, nodes, leaf bounds, head node, sides, layout and
placeholder flags, and ``build_in_memory`` + ``lookup`` must give, for points in every leaf, on every
split plane and in borrowing leaves, exactly ``BuiltMap.leaf_at`` and ``BuiltMap.ambient_at``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import SHARED_MAPS, require_real_maps
from designed_maps import (
    DIAGONAL,
    DIAGONAL_DIST,
    LEAF_NAMES,
    build_rooms,
    exact_point_on_plane,
    expected_lookup,
    leaf_bounds,
    points_in_each_leaf,
    rooms_points,
    split_plane_points,
    write_map,
)
from leafcube.bsp import structs as s
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.world import read_world
from leafcube.build import build_in_memory
from leafcube.cli import main
from leafcube.errors import FlavourError
from leafcube.reference.lookup import lookup
from leafcube.testing.builder import Lump, write_bsp
from leafcube.testing.testmap import BuiltMap

FEW = (5, 10, 52, 55)  # nodes, leafs (the inline cubes), LDR index, HDR samples
LZMA = {"none": (), "all": True, "few": FEW}
LAYOUT_NAME = {"inline": "inline", "per_leaf": "per-leaf", "indexed": "indexed"}


def _cases() -> list[Any]:
    cases = []
    for layout in ("inline", "per_leaf", "indexed"):
        for order in ("standard", "l4d2"):
            for lzma in LZMA:
                if layout == "inline":
                    if order == "l4d2":
                        continue  # the inline layout is a v19 thing; the L4D2 order needs v21
                    version = 19
                else:
                    version = 21 if order == "l4d2" else 20
                cases.append(
                    pytest.param(layout, version, order, lzma, False, id=f"{layout}-v{version}-{order}-lzma_{lzma}")
                )
    # The other versions with the standard order, and big-endian (Xbox 360 style) files.
    cases += [
        pytest.param("indexed", 19, "standard", "none", False, id="indexed-v19-standard-lzma_none"),
        pytest.param("indexed", 21, "standard", "few", False, id="indexed-v21-standard-lzma_few"),
        pytest.param("per_leaf", 21, "standard", "none", False, id="per_leaf-v21-standard-lzma_none"),
        pytest.param("indexed", 20, "standard", "few", True, id="indexed-v20-standard-lzma_few-big"),
        pytest.param("per_leaf", 20, "standard", "all", True, id="per_leaf-v20-standard-lzma_all-big"),
        pytest.param("inline", 19, "standard", "none", True, id="inline-v19-standard-lzma_none-big"),
        pytest.param("indexed", 21, "l4d2", "all", True, id="indexed-v21-l4d2-lzma_all-big"),
    ]
    return cases


def _make(layout: str, version: int, order: str, lzma: str, big: bool) -> BuiltMap:
    return build_rooms(layout, version=version, l4d2_order=order == "l4d2", compress=LZMA[lzma], big_endian=big)


def assert_lookups_match(built: BuiltMap, arrays: Any, points: np.ndarray, flavour: str | None, label: str) -> None:
    leaf, lit, cube = expected_lookup(built, points, flavour)
    got = lookup(arrays, points)
    assert got.leaf.dtype == np.int32 and got.lit.dtype == bool and got.cube.dtype == np.float32
    np.testing.assert_array_equal(got.leaf, leaf, err_msg=f"{label}: leaf")
    np.testing.assert_array_equal(got.lit, lit, err_msg=f"{label}: lit")
    np.testing.assert_array_equal(got.cube, cube, err_msg=f"{label}: cube")


@pytest.mark.parametrize(("layout", "version", "order", "lzma", "big"), _cases())
def test_read_world_and_lookups(layout: str, version: int, order: str, lzma: str, big: bool, tmp_path: Path) -> None:
    built = _make(layout, version, order, lzma, big)
    path = write_map(tmp_path, built)
    world = read_world(path)

    # Header facts.
    assert world.header.version == version
    assert world.header.lump_order == order
    assert world.header.byte_order == ("big" if big else "little")
    compressed = {e.index for e in world.header.lumps if e.compressed}
    expected_compressed = {i for i, lump in built.lumps.items() if lump.compress and lump.data}
    assert compressed == expected_compressed
    if lzma != "none":
        assert compressed, "the case must really have LZMA lumps"

    # Tree and leafs, as the builder wrote them (native little-endian values).
    assert world.planes.tobytes() == built.planes.tobytes()
    assert world.nodes.tobytes() == built.nodes.tobytes()
    assert world.head_node == int(built.models[0]["headnode"]) == 0
    np.testing.assert_array_equal(world.leaf_bounds, leaf_bounds(built))
    np.testing.assert_array_equal(world.world_mins, built.models[0]["mins"])
    np.testing.assert_array_equal(world.world_maxs, built.models[0]["maxs"])
    assert world.leaf_lump_version == (0 if layout == "inline" else 1)

    # Sides: inline is LDR only; the others have both, compiled.
    expected_sides = {"ldr"} if layout == "inline" else {"hdr", "ldr"}
    assert set(world.sides) == expected_sides
    for side in world.sides.values():
        assert side.layout == LAYOUT_NAME[layout]
        assert side.placeholder is False
        assert len(side.counts) == len(built.leaves)
    assert world.flavour == ("ldr" if layout == "inline" else "hdr")

    # Lookups through the in-memory build, for every flavour the map has.
    for flavour in sorted(expected_sides):
        result = build_in_memory(path, flavour=flavour)  # type: ignore[arg-type]
        assert result.files.manifest.lighting.flavour == flavour
        assert result.files.manifest.lighting.layout == LAYOUT_NAME[layout]
        points = rooms_points(built, flavour)
        assert_lookups_match(built, result.arrays, points, flavour, f"{layout} {flavour}")


@pytest.mark.parametrize("layout", ["inline", "per_leaf", "indexed"])
def test_every_leaf_and_split_plane_is_covered(layout: str, tmp_path: Path) -> None:
    """The point sets reach every world leaf, and points on a plane go to the front child."""
    built = build_rooms(layout)
    arrays = build_in_memory(write_map(tmp_path, built)).arrays
    _, covered = points_in_each_leaf(built)
    assert covered == {built.names[n] for n in LEAF_NAMES}
    names = built.names
    on_plane: list[tuple[tuple[float, float, float], str]] = [
        ((0.0, 10.0, 10.0), "lower"),  # x = 0 exactly: front (x >= 0), not west
        ((-0.0, 10.0, 10.0), "lower"),  # negative zero is on the plane too
        ((np.nextafter(0.0, -1.0), 10.0, 10.0), "west"),
        ((100.0, 64.0, 10.0), "north"),  # y = 64: front
        ((100.0, np.nextafter(64.0, 0.0), 10.0), "lower"),
        ((100.0, 10.0, 128.0), "upper"),  # z = 128: front
        ((100.0, 10.0, np.nextafter(128.0, 0.0)), "lower"),
        ((192.0, 10.0, 10.0), "shaft"),  # x = 192: front
        ((-192.0, 100.0, 10.0), "west"),  # x = -192: front
        ((np.nextafter(-192.0, -1000.0), 100.0, 10.0), "wall"),
        ((-200.0, 0.0, 10.0), "wall"),  # y = 0 under x < -192: front
        ((-200.0, -0.0, 10.0), "wall"),
        ((-200.0, -0.5, 10.0), "alcove"),
    ]
    diag = exact_point_on_plane(DIAGONAL, DIAGONAL_DIST, ((0, 64, 0), (256, 256, 256)))
    on_plane.append(((diag[0], diag[1], diag[2]), "ne_corner"))
    behind = np.nextafter(diag, -np.inf)
    on_plane.append(((behind[0], behind[1], behind[2]), "north"))
    points = np.array([p for p, _ in on_plane], dtype=np.float64)
    assert np.signbit(points[1, 0]) and np.signbit(points[11, 1])
    expected = [names[n] for _, n in on_plane]
    assert [built.leaf_at(p) for p in points] == expected  # the design is what we think it is
    np.testing.assert_array_equal(lookup(arrays, points).leaf, expected)
    assert len(split_plane_points(built)) >= 6 * 6


def test_borrowing_and_self_pointing_leaves(tmp_path: Path) -> None:
    built = build_rooms("indexed")
    arrays = build_in_memory(write_map(tmp_path, built), flavour="ldr").arrays
    names = built.names
    # A solid wall borrows west's samples (positioned with west's bounds), an open alcove north's.
    for borrower, lender in (("wall", "west"), ("alcove", "north"), ("ne_corner", "lower")):
        leaf = built.leaf(borrower)
        assert leaf.ldr is not None and leaf.ldr.count == 0 and leaf.ldr.first == names[lender]
        src, first, count = arrays.leafAmbient[names[borrower]].tolist()
        lender_truth = built.leaf(lender).ldr
        assert lender_truth is not None
        assert (src, first, count) == (names[lender], lender_truth.first, lender_truth.count)
    # Points in the borrowers: lit, and the cube the lender's samples give at that point.
    points = np.array([[-230.0, 100.0, 30.0], [-250.0, -200.0, 200.0], [250.0, 250.0, 10.0]])
    assert [built.leaf_at(p) for p in points] == [names["wall"], names["alcove"], names["ne_corner"]]
    assert_lookups_match(built, arrays, points, "ldr", "borrowers")
    got = lookup(arrays, points)
    assert got.lit.all() and np.all(got.cube.reshape(3, -1).max(axis=1) > 0)
    # Points to itself (the shaft, and leaf 0): unlit, zero cube.
    shaft = np.array([[220.0, -100.0, 60.0], [192.0, 0.0, 0.0]])
    got = lookup(arrays, shaft)
    assert got.leaf.tolist() == [names["shaft"]] * 2
    assert not got.lit.any() and not got.cube.any()
    assert arrays.leafAmbient[names["shaft"]].tolist() == [-1, 0, 0]
    assert arrays.leafAmbient[0].tolist() == [-1, 0, 0]


def test_hdr_and_ldr_give_their_own_values(tmp_path: Path) -> None:
    built = build_rooms("indexed")
    path = write_map(tmp_path, built)
    points = rooms_points(built)
    cubes = {}
    for flavour in ("ldr", "hdr"):
        arrays = build_in_memory(path, flavour=flavour).arrays  # type: ignore[arg-type]
        assert_lookups_match(built, arrays, points, flavour, flavour)
        cubes[flavour] = lookup(arrays, points).cube
    # The design gives different values; the two builds must not return the same cubes.
    north = np.array([[100.0, 150.0, 100.0]])
    ldr, hdr = (expected_lookup(built, north, f)[2] for f in ("ldr", "hdr"))
    assert not np.array_equal(ldr, hdr)
    assert not np.array_equal(cubes["ldr"], cubes["hdr"])
    # auto takes HDR (lump 53 non-empty and real HDR samples).
    auto = build_in_memory(path)
    assert auto.files.manifest.lighting.flavour == "hdr"
    np.testing.assert_array_equal(lookup(auto.arrays, points).cube, cubes["hdr"])


# --------------------------------------------------------------------------------------------
# Flavour choice


def _without_lump(built: BuiltMap, *drop: int, add: dict[int, Lump] | None = None) -> bytes:
    lumps = {i: lump for i, lump in built.lumps.items() if i not in drop}
    lumps.update(add or {})
    return write_bsp(lumps, version=built.version)


LIGHTMAP_53 = Lump(bytes(64), 1)


@pytest.mark.parametrize(
    ("ldr", "hdr", "edit", "auto", "placeholders"),
    [
        ("compiled", "compiled", None, "hdr", set()),
        ("compiled", "placeholder", None, "ldr", {"hdr"}),
        ("placeholder", "compiled", None, "hdr", {"ldr"}),
        ("none", "compiled", None, "hdr", set()),
        ("compiled", "none", None, "ldr", set()),
        ("placeholder", "placeholder", None, None, {"hdr", "ldr"}),
        ("none", "none", None, None, set()),
        # Real HDR data but lump 53 empty: real LDR wins; without LDR the HDR data is used (warning).
        ("compiled", "compiled", "drop53", "ldr", set()),
        ("none", "compiled", "drop53", "hdr", set()),
        ("placeholder", "compiled", "drop53", "hdr", {"ldr"}),
        # All-zero HDR cubes beside a non-empty lump 53 are a side VRAD computed black, not a placeholder
        # (tests/bsp/test_placeholder_rule.py): auto prefers real LDR data, and takes the black side alone.
        ("compiled", "placeholder", "add53", "ldr", set()),
        ("none", "placeholder", "add53", "hdr", set()),
    ],
)
def test_flavour_choice(
    ldr: str, hdr: str, edit: str | None, auto: str | None, placeholders: set[str], tmp_path: Path
) -> None:
    built = build_rooms("indexed", ldr=ldr, hdr=hdr)
    data = built.data
    if edit == "drop53":
        data = _without_lump(built, s.LUMP_LIGHTING_HDR)
    elif edit == "add53":
        data = _without_lump(built, add={s.LUMP_LIGHTING_HDR: LIGHTMAP_53})
    path = write_map(tmp_path, data)
    world = read_world(path)
    present = {f for f, side in (("ldr", ldr), ("hdr", hdr)) if side != "none"}
    assert set(world.sides) == present
    assert {f for f, side in world.sides.items() if side.placeholder} == placeholders
    assert world.flavour == auto
    if edit == "drop53" and auto == "hdr":
        assert any("lump 53" in w for w in world.warnings)

    result = build_in_memory(path)
    lighting = result.files.manifest.lighting
    assert lighting.flavour == auto and lighting.has_ambient == (auto is not None)
    assert lighting.placeholder is False
    assert set(lighting.flavours_present) == present
    points = rooms_points(built)
    assert_lookups_match(built, result.arrays, points, auto, f"auto ({auto})")
    if auto is None:
        assert not lookup(result.arrays, points).lit.any()

    # Explicit flavours: present ones build (a placeholder with a warning), absent ones fail.
    for flavour in ("ldr", "hdr"):
        if flavour not in present:
            with pytest.raises(FlavourError, match=f"no {flavour.upper()} ambient"):
                build_in_memory(path, flavour=flavour)  # type: ignore[arg-type]
            continue
        explicit = build_in_memory(path, flavour=flavour)  # type: ignore[arg-type]
        is_placeholder = flavour in placeholders
        assert explicit.files.manifest.lighting.flavour == flavour
        assert explicit.files.manifest.lighting.placeholder is is_placeholder
        assert any("placeholder" in w for w in explicit.warnings) is is_placeholder
        assert_lookups_match(built, explicit.arrays, points, flavour, f"explicit {flavour}")
        if is_placeholder:  # lit (one sample per leaf) but every cube zero
            got = lookup(explicit.arrays, points)
            assert got.lit.all() and not got.cube.any()


def test_no_lighting_map(tmp_path: Path, manifest_validator) -> None:  # type: ignore[no-untyped-def]
    built = build_rooms("indexed", ldr="none", hdr="none")
    path = write_map(tmp_path, built)
    out = tmp_path / "out"
    assert main(["build", str(path), "-o", str(out), "-q"]) == 0
    import json

    manifest = json.loads((out / "manifest.json").read_text())
    manifest_validator.validate(manifest)
    assert manifest["lighting"]["hasAmbient"] is False
    assert manifest["lighting"]["flavour"] is None
    assert manifest["lighting"]["flavoursPresent"] == []
    assert manifest["counts"]["samples"] == 0
    arrays = build_in_memory(path).arrays
    points = rooms_points(built)
    got = lookup(arrays, points)
    assert not got.lit.any() and not got.cube.any()
    np.testing.assert_array_equal(got.leaf, [built.leaf_at(p) for p in points])


def test_explicit_flavour_placeholder_cli_warns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_map(tmp_path, build_rooms("indexed", hdr="placeholder"))
    assert main(["build", str(path), "-o", str(tmp_path / "a"), "--flavour", "hdr"]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "placeholder" in err
    assert main(["build", str(path), "-o", str(tmp_path / "b")]) == 0
    assert "placeholder" not in capsys.readouterr().err


def test_missing_flavour_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_map(tmp_path, build_rooms("indexed", hdr="none"))
    assert main(["build", str(path), "-o", str(tmp_path / "out"), "--flavour", "hdr"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert "rooms.bsp" in lines[0] and "HDR" in lines[0] and "Traceback" not in captured.err
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------------------------
# A real map with every lump recompressed in Valve's LZMA format


def test_real_map_recompressed_in_valve_lzma(tmp_path: Path) -> None:
    require_real_maps()
    original = SHARED_MAPS / "mp_lobby_tf2.bsp"
    if not original.is_file():
        pytest.skip(f"{original} not found")
    with BspFile(original) as bsp:
        header = bsp.header
        assert not any(e.compressed for e in header.lumps), "expected an uncompressed original"
        lumps = {}
        for entry in header.lumps:
            data = bsp.lump_bytes(entry.index)
            lumps[entry.index] = Lump(data, entry.version, compress=entry.index not in (35, 40))
    data = write_bsp(lumps, version=header.version, map_revision=header.map_revision)
    path = write_map(tmp_path, data, "mp_lobby_tf2_lzma.bsp")
    with BspFile(path) as bsp:
        compressed = {e.index for e in bsp.header.lumps if e.compressed}
    assert compressed == {i for i, lump in lumps.items() if lump.data and i not in (35, 40)}
    assert {1, 5, 10, 14, 51, 52, 55, 56} <= compressed
    for flavour in ("auto", "ldr", "hdr"):
        a = build_in_memory(original, flavour=flavour)  # type: ignore[arg-type]
        b = build_in_memory(path, flavour=flavour)  # type: ignore[arg-type]
        for (name, x), (_, y) in zip(a.arrays.items(), b.arrays.items(), strict=True):
            assert x.dtype == y.dtype and x.shape == y.shape, name
            np.testing.assert_array_equal(x, y, err_msg=f"{flavour}: {name}")
        assert a.files.manifest.lighting == b.files.manifest.lighting
        assert a.files.manifest.buffer.sha256 == b.files.manifest.buffer.sha256
