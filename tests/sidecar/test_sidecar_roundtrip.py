"""Sidecars built to disk and read back: they hold what the BSP holds, validate, are aligned,
deterministic and atomic, and a reader refuses anything malformed."""

from __future__ import annotations

import functools
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import leafcube.sidecar.write as sidecar_write
from conftest import SCHEMAS
from designed_maps import (
    build_rooms,
    expected_lookup,
    leaf_bounds,
    rooms_points,
    world_leaves,
    world_nodes,
    write_map,
)
from leafcube.bsp import structs as s
from leafcube.bsp.world import World, read_world
from leafcube.build import build
from leafcube.cli import main
from leafcube.errors import SidecarError
from leafcube.reference.lookup import lookup
from leafcube.sidecar import ALIGNMENT, BUFFER_NAME, BUFFER_NAME_ZSTD, MANIFEST_NAME
from leafcube.sidecar.format import FORMAT
from leafcube.sidecar.manifest import Manifest
from leafcube.sidecar.read import Sidecar, read_sidecar
from leafcube.testing.builder import Lump, pack, write_bsp
from leafcube.testing.testmap import BuiltMap

_COUNTER = iter(range(10**6))


def roundtrip(built_map: BuiltMap, tmp: Path | None = None, **build_options: Any) -> tuple[World, Sidecar]:
    """Write ``built_map`` to a temporary folder, build its sidecar there and read it back.

    Every manifest made this way is also validated against schemas/manifest.schema.json.
    """
    folder = tmp if tmp is not None else Path(tempfile.mkdtemp(prefix="leafcube-roundtrip-"))
    n = next(_COUNTER)
    bsp = write_map(folder, built_map, f"map{n}.bsp")
    result = build(bsp, folder / f"sidecar{n}", **build_options)
    _schema_validator().validate(json.loads((folder / f"sidecar{n}" / MANIFEST_NAME).read_text()))
    return result.world, read_sidecar(folder / f"sidecar{n}")


@functools.cache
def _schema_validator() -> Any:
    jsonschema = pytest.importorskip("jsonschema")
    return jsonschema.Draft202012Validator(json.loads((SCHEMAS / "manifest.schema.json").read_text()))


@pytest.fixture
def rt(tmp_path: Path):  # type: ignore[no-untyped-def]
    return lambda built, **kw: roundtrip(built, tmp_path, **kw)


LAYOUTS = ["indexed", "per_leaf", "inline"]


def _ambient_truth(built: BuiltMap, flavour: str) -> list[tuple[int, list[Any]]]:
    """(source leaf or -1, samples as (pos, cube rows)) per leaf, from the builder; a leaf the world's
    tree does not reach is unlit (format 1.3)."""
    out = []
    reached = world_leaves(built)
    for leaf in built.leaves:
        amb = getattr(leaf, flavour)
        if leaf.index not in reached or amb is None or amb.source is None or not amb.samples:
            out.append((-1, []))
        else:
            out.append((amb.source, list(amb.samples)))
    return out


@pytest.mark.parametrize(
    ("layout", "flavour"),
    [("indexed", "ldr"), ("indexed", "hdr"), ("per_leaf", "ldr"), ("per_leaf", "hdr"), ("inline", "ldr")],
)
def test_sidecar_holds_what_the_bsp_holds(layout: str, flavour: str, rt) -> None:  # type: ignore[no-untyped-def]
    built = build_rooms(layout)
    _, sidecar = rt(built, flavour=flavour)
    a = sidecar.arrays
    np.testing.assert_array_equal(a.leafBounds, leaf_bounds(built))
    assert len(a.leafAmbient) == len(built.leaves)
    for leaf, (source, samples) in zip(built.leaves, _ambient_truth(built, flavour), strict=True):
        src, first, count = a.leafAmbient[leaf.index].tolist()
        assert src == source, leaf
        assert count == len(samples), leaf
        for k, smp in enumerate(samples):
            cube = np.asarray(smp.cube)
            np.testing.assert_array_equal(a.sampleColors[first + k], cube[:, :3])
            np.testing.assert_array_equal(a.sampleExponents[first + k], cube[:, 3])
            if layout == "indexed":  # old layouts: one sample per leaf, position irrelevant
                assert tuple(a.samplePositions[first + k]) == smp.pos
    # Planes: only those the world's nodes use, and exactly their values.
    used = sorted({int(built.nodes[n]["planenum"]) for n in world_nodes(built)})
    assert len(a.planes) == len(used) < len(built.planes)
    got_planes = {tuple(p) for p in a.planes.tolist()}
    want_planes = {(*built.planes[i]["normal"].tolist(), float(built.planes[i]["dist"])) for i in used}
    assert got_planes == want_planes
    # Nodes: only the world's (the door's subtree is left out); same tree.
    assert len(a.nodes) == len(world_nodes(built)) < len(built.nodes)
    _assert_same_tree(built, a)


def _assert_same_tree(built: BuiltMap, arrays: Any) -> None:
    """The sidecar tree is the builder's world tree, node for node (walked in parallel), in
    depth-first pre-order, front child first; planes numbered in order of first use."""
    preorder = world_nodes(built)
    stack = [(int(built.models[0]["headnode"]), 0)]
    seen = 0
    while stack:
        bsp_node, node = stack.pop()
        assert preorder[node] == bsp_node, "sidecar nodes are the world's in pre-order, front first"
        seen += 1
        plane = built.planes[built.nodes[bsp_node]["planenum"]]
        p = arrays.planes[arrays.nodes[node, 0]]
        assert p.tolist() == [*plane["normal"].tolist(), float(plane["dist"])]
        for side in (0, 1):
            c_bsp = int(built.nodes[bsp_node]["children"][side])
            c = int(arrays.nodes[node, 1 + side])
            assert (c_bsp < 0) == (c < 0)
            if c_bsp < 0:
                assert c == c_bsp  # leaf numbering unchanged
            else:
                assert c > node
                stack.append((c_bsp, c))
    assert seen == len(arrays.nodes)
    first_use: list[int] = []
    for n in preorder:
        plane = int(built.nodes[n]["planenum"])
        if plane not in first_use:
            first_use.append(plane)
    want = [[*built.planes[i]["normal"].tolist(), float(built.planes[i]["dist"])] for i in first_use]
    assert arrays.planes.tolist() == want


def test_without_brush_model_or_unused_planes(rt) -> None:  # type: ignore[no-untyped-def]
    built = build_rooms("indexed", brush_model=False, extra_planes=False)
    _, sidecar = rt(built)
    assert len(sidecar.arrays.nodes) == len(built.nodes)  # every node is the world's
    # Every other plane is a flipped twin no node uses.
    assert len(sidecar.arrays.planes) == len(built.planes) // 2
    _assert_same_tree(built, sidecar.arrays)


def test_head_node_not_zero_renumbers_in_preorder(rt, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """The door's node stored first: the world's head node is 1, and the sidecar still starts at 0."""
    built = build_rooms("indexed")
    door = len(built.nodes) - 1
    order = [door, *range(door)]  # new index i holds old node order[i]
    new_index = {old: new for new, old in enumerate(order)}
    nodes = built.nodes[order].copy()
    for node in nodes:
        node["children"] = [new_index[int(c)] if c >= 0 else int(c) for c in node["children"]]
    models = built.models.copy()
    models["headnode"] = [new_index[int(h)] for h in built.models["headnode"]]
    assert models[0]["headnode"] == 1
    lumps = dict(built.lumps)
    lumps[s.LUMP_NODES] = Lump(pack(nodes))
    lumps[s.LUMP_MODELS] = Lump(pack(models))
    path = write_map(tmp_path, write_bsp(lumps), "moved.bsp")
    assert read_world(path).head_node == 1
    moved = build(path, tmp_path / "moved").arrays
    original = rt(built)[1].arrays
    for (name, x), (_, y) in zip(moved.items(), original.items(), strict=True):
        np.testing.assert_array_equal(x, y, err_msg=name)


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("compress", ["none", "zstd"])
def test_manifest_validates_and_arrays_are_aligned_views(layout: str, compress: str, rt, manifest_validator) -> None:  # type: ignore[no-untyped-def]
    built = build_rooms(layout)
    _, sidecar = rt(built, compression=compress)
    manifest = json.loads((sidecar.path / MANIFEST_NAME).read_text())
    manifest_validator.validate(manifest)
    assert sorted(p.name for p in sidecar.path.iterdir()) == sorted(
        [MANIFEST_NAME, BUFFER_NAME_ZSTD if compress == "zstd" else BUFFER_NAME]
    )
    assert manifest["buffer"]["compression"] == compress
    arrays = manifest["arrays"]
    assert list(arrays) == [a.name for a in FORMAT.arrays]  # the declared buffer order
    for name, info in arrays.items():
        assert info["byteOffset"] % ALIGNMENT == 0, name
        view = getattr(sidecar.arrays, name)
        assert isinstance(view, np.ndarray) and view.base is not None and not view.flags.owndata, name
        assert view.dtype == np.dtype(info["dtype"]) and list(view.shape) == info["shape"]
        assert view.dtype.byteorder in ("<", "|", "=")
    # An independent view of the raw (decoded) buffer at the documented offsets.
    raw = (sidecar.path / BUFFER_NAME).read_bytes() if compress == "none" else _zstd_decode(sidecar.path)
    assert len(raw) == manifest["buffer"]["byteLength"]
    assert hashlib.sha256(raw).hexdigest() == manifest["buffer"]["sha256"]
    previous_end = 0
    for name, info in arrays.items():
        assert info["byteOffset"] >= previous_end
        assert raw[previous_end : info["byteOffset"]] == bytes(info["byteOffset"] - previous_end)  # zero gaps
        view = np.frombuffer(
            raw, dtype=np.dtype(info["dtype"]).newbyteorder("<"), count=info["count"], offset=info["byteOffset"]
        )
        np.testing.assert_array_equal(view.reshape(info["shape"]), getattr(sidecar.arrays, name))
        block = raw[info["byteOffset"] : info["byteOffset"] + info["byteLength"]]
        assert hashlib.sha256(block).hexdigest() == info["sha256"]
        previous_end = info["byteOffset"] + info["byteLength"]
    counts = manifest["counts"]
    assert counts == {
        "planes": len(sidecar.arrays.planes),
        "nodes": len(sidecar.arrays.nodes),
        "leafs": len(built.leaves),
        "samples": len(sidecar.arrays.samplePositions),
        "lights": 0,
        "clusters": 0,
        "visibleLights": 0,
        "staticProps": 0,
        "bakedMeshes": 0,
        "bakedVertices": 0,
    }


def _zstd_decode(folder: Path) -> bytes:
    import zstandard

    return zstandard.ZstdDecompressor().decompress((folder / BUFFER_NAME_ZSTD).read_bytes())


def test_lookups_after_roundtrip_match_ground_truth(rt) -> None:  # type: ignore[no-untyped-def]
    built = build_rooms("indexed")
    for flavour in ("ldr", "hdr"):
        _, sidecar = rt(built, flavour=flavour)
        points = rooms_points(built, flavour)
        leaf, lit, cube = expected_lookup(built, points, flavour)
        got = lookup(sidecar.arrays, points)
        np.testing.assert_array_equal(got.leaf, leaf)
        np.testing.assert_array_equal(got.lit, lit)
        np.testing.assert_array_equal(got.cube, cube)


@pytest.mark.parametrize("compress", ["none", "zstd"])
def test_builds_are_deterministic(compress: str, tmp_path: Path) -> None:
    built = build_rooms("indexed")
    bsp = write_map(tmp_path, built)
    a, b = tmp_path / "a", tmp_path / "b"
    build(bsp, a, compression=compress)
    build(bsp, b, compression=compress)
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    # And through the CLI, from a copy of the map made afresh.
    (tmp_path / "again").mkdir()
    again = write_map(tmp_path / "again", build_rooms("indexed"))
    c = tmp_path / "c"
    assert main(["build", str(again), "-o", str(c), "--compress", compress, "-q"]) == 0
    for name in names:
        assert (c / name).read_bytes() == (a / name).read_bytes(), name


def test_zstd_sidecar_equals_uncompressed(rt) -> None:  # type: ignore[no-untyped-def]
    built = build_rooms("indexed")
    _, plain = rt(built)
    _, packed = rt(built, compression="zstd")
    assert packed.manifest.buffer.compression == "zstd"
    assert packed.manifest.buffer.stored_byte_length < packed.manifest.buffer.byte_length
    assert packed.manifest.buffer.sha256 == plain.manifest.buffer.sha256
    for (name, x), (_, y) in zip(plain.arrays.items(), packed.arrays.items(), strict=True):
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(x, y, err_msg=name)
    assert packed.manifest.arrays == plain.manifest.arrays


def test_manifest_dict_roundtrip(rt) -> None:  # type: ignore[no-untyped-def]
    for layout in LAYOUTS:
        _, sidecar = rt(build_rooms(layout))
        m = sidecar.manifest
        assert Manifest.from_dict(m.to_dict()) == m
        assert Manifest.from_dict(json.loads(m.to_json_bytes())) == m
        assert (sidecar.path / MANIFEST_NAME).read_bytes() == m.to_json_bytes()
    _, unlit = rt(build_rooms("indexed", ldr="none", hdr="none"))
    assert Manifest.from_dict(unlit.manifest.to_dict()) == unlit.manifest


# --------------------------------------------------------------------------------------------
# The reader refuses what is malformed


@pytest.fixture
def sidecar_dir(tmp_path: Path) -> Path:
    bsp = write_map(tmp_path, build_rooms("indexed"))
    out = tmp_path / "sidecar"
    build(bsp, out)
    return out


def _edit_manifest(folder: Path, edit: Any) -> None:
    path = folder / MANIFEST_NAME
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data, indent=2))


def _rewrite_array(folder: Path, name: str, change: Any) -> None:
    """Change one array in the buffer and fix every hash, so only the content check can object."""
    manifest = json.loads((folder / MANIFEST_NAME).read_text())
    info = manifest["arrays"][name]
    raw = bytearray((folder / BUFFER_NAME).read_bytes())
    dtype = np.dtype(info["dtype"]).newbyteorder("<")
    view = np.frombuffer(raw, dtype=dtype, count=info["count"], offset=info["byteOffset"]).reshape(info["shape"]).copy()
    change(view)
    raw[info["byteOffset"] : info["byteOffset"] + info["byteLength"]] = view.tobytes()
    info["sha256"] = hashlib.sha256(view.tobytes()).hexdigest()
    manifest["buffer"]["sha256"] = manifest["buffer"]["storedSha256"] = hashlib.sha256(raw).hexdigest()
    (folder / BUFFER_NAME).write_bytes(bytes(raw))
    (folder / MANIFEST_NAME).write_text(json.dumps(manifest, indent=2))


@pytest.mark.invalid_manifest  # leaves a manifest of version 1.7 with garbage counts
def test_reader_checks_the_format_version_first(sidecar_dir: Path) -> None:
    def set_version(v: str) -> Any:
        def edit(d: dict[str, Any]) -> None:
            d["formatVersion"] = v
            d["counts"] = "garbage"  # would fail later: the version must be checked first

        return edit

    _edit_manifest(sidecar_dir, set_version("2.0"))
    with pytest.raises(SidecarError, match=r"formatVersion.*2\.0"):
        read_sidecar(sidecar_dir)
    _edit_manifest(sidecar_dir, set_version("1.7"))
    with pytest.raises(SidecarError, match="counts"):  # 1.7 passes the version check
        read_sidecar(sidecar_dir)


@pytest.mark.invalid_manifest  # ends with a "10.0" manifest
def test_reader_accepts_a_newer_minor_version(sidecar_dir: Path) -> None:
    _edit_manifest(sidecar_dir, lambda d: d.__setitem__("formatVersion", "1.7"))
    sidecar = read_sidecar(sidecar_dir)
    assert sidecar.manifest.format_version == "1.7"
    for bad in ("2.0", "0.9", "1", "one.zero", "10.0"):
        _edit_manifest(sidecar_dir, lambda d, v=bad: d.__setitem__("formatVersion", v))
        with pytest.raises(SidecarError, match="formatVersion"):
            read_sidecar(sidecar_dir)


def _set(path: str, value: Any) -> Any:
    keys = path.split(".")

    def edit(d: dict[str, Any]) -> None:
        for key in keys[:-1]:
            d = d[key]
        if value is _DELETE:
            del d[keys[-1]]
        else:
            d[keys[-1]] = value

    return edit


_DELETE = object()


@pytest.mark.invalid_manifest
@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        ("arrays.nodes.byteOffset", 3, "arrays.nodes.byteOffset"),
        ("arrays.nodes.byteOffset", "16", "arrays.nodes.byteOffset"),
        ("arrays.nodes.byteOffset", -16, "arrays.nodes.byteOffset"),
        ("arrays.nodes.byteOffset", 1 << 30, "arrays.nodes.byteOffset"),
        ("arrays.planes.dtype", "float64", "arrays.planes.dtype"),
        ("arrays.leafAmbient.shape", [3, 3], "arrays.leafAmbient.shape"),
        ("arrays.sampleColors.count", 1, "arrays.sampleColors"),
        ("arrays.samplePositions", _DELETE, "arrays.samplePositions"),
        ("counts.leafs", True, "counts.leafs"),
        ("buffer.uri", "../arrays.bin", "buffer.uri"),
        ("buffer.compression", "gzip", "buffer.compression"),
        ("buffer.sha256", "ABC", "buffer.sha256"),
        ("lighting.flavour", "both", "lighting.flavour"),
        ("source.lumpOrder", "xbox", "source.lumpOrder"),
        ("byteOrder", "big", "byteOrder"),
        ("format", "leafcube.other", "format"),
        ("coordinates.cubeFaceOrder", ["+x", "+y", "+z", "-x", "-y", "-z"], "cubeFaceOrder"),
        ("generator", _DELETE, "generator"),
    ],
)
def test_field_errors_name_the_field(sidecar_dir: Path, path: str, value: Any, field: str) -> None:
    _edit_manifest(sidecar_dir, _set(path, value))
    with pytest.raises(SidecarError) as info:
        read_sidecar(sidecar_dir)
    assert field in str(info.value)


def test_wrong_buffer_size(sidecar_dir: Path) -> None:
    buffer = sidecar_dir / BUFFER_NAME
    buffer.write_bytes(buffer.read_bytes() + bytes(16))
    with pytest.raises(SidecarError, match="bytes"):
        read_sidecar(sidecar_dir)
    buffer.write_bytes(buffer.read_bytes()[:-32])
    with pytest.raises(SidecarError, match="bytes"):
        read_sidecar(sidecar_dir)


def test_wrong_decoded_length_with_consistent_hashes(sidecar_dir: Path) -> None:
    raw = (sidecar_dir / BUFFER_NAME).read_bytes() + bytes(16)
    digest = hashlib.sha256(raw).hexdigest()
    (sidecar_dir / BUFFER_NAME).write_bytes(raw)

    def edit(d: dict[str, Any]) -> None:
        d["buffer"].update(storedByteLength=len(raw), sha256=digest, storedSha256=digest)

    _edit_manifest(sidecar_dir, edit)
    with pytest.raises(SidecarError, match="byte"):
        read_sidecar(sidecar_dir)


def test_bad_sha256(sidecar_dir: Path) -> None:
    buffer = sidecar_dir / BUFFER_NAME
    raw = bytearray(buffer.read_bytes())
    raw[len(raw) // 2] ^= 0x01
    buffer.write_bytes(bytes(raw))
    with pytest.raises(SidecarError, match="sha256"):
        read_sidecar(sidecar_dir)


@pytest.mark.parametrize("field", ["sha256", "storedSha256"])
def test_manifest_hash_disagrees(sidecar_dir: Path, field: str) -> None:
    _edit_manifest(sidecar_dir, _set(f"buffer.{field}", "0" * 64))
    with pytest.raises(SidecarError, match=f"buffer.{field}"):
        read_sidecar(sidecar_dir)
    read_sidecar(sidecar_dir, verify_sha256=False)  # only the hash is wrong


def test_bad_zstd_sha256(tmp_path: Path) -> None:
    bsp = write_map(tmp_path, build_rooms("indexed"))
    build(bsp, tmp_path / "z", compression="zstd")
    buffer = tmp_path / "z" / BUFFER_NAME_ZSTD
    raw = bytearray(buffer.read_bytes())
    raw[-6] ^= 0x40
    buffer.write_bytes(bytes(raw))
    with pytest.raises(SidecarError, match="sha256"):
        read_sidecar(tmp_path / "z")


@pytest.mark.parametrize(
    ("row", "value"),
    [
        (3, [3, 0, 999]),  # sample range past the end
        (3, [99, 0, 1]),  # source leaf out of range
        (3, [3, -1, 1]),  # negative first
        (4, [-1, 0, 1]),  # unlit with a count
        (4, [-2, 0, 0]),
    ],
)
def test_out_of_range_leaf_ambient_row(sidecar_dir: Path, row: int, value: list[int]) -> None:
    def change(view: np.ndarray) -> None:
        view[row] = value

    _rewrite_array(sidecar_dir, "leafAmbient", change)
    with pytest.raises(SidecarError, match=f"leafAmbient: leaf {row}"):
        read_sidecar(sidecar_dir)


@pytest.mark.parametrize(
    ("node", "column", "value", "words"),
    [
        (1, 1, 0, "child node"),  # points back to the root
        (2, 2, 2, "child node"),  # points to itself
        (0, 1, 10**6, "child node"),  # past the end
        (0, 2, -1000, "child leaf"),
        (1, 0, 99, "plane index"),
    ],
)
def test_bad_node_rows(sidecar_dir: Path, node: int, column: int, value: int, words: str) -> None:
    def change(view: np.ndarray) -> None:
        view[node, column] = value

    _rewrite_array(sidecar_dir, "nodes", change)
    with pytest.raises(SidecarError, match=words):
        read_sidecar(sidecar_dir)


def test_non_finite_plane(sidecar_dir: Path) -> None:
    _rewrite_array(sidecar_dir, "planes", lambda v: v.__setitem__((0, 3), np.nan))
    with pytest.raises(SidecarError, match="planes"):
        read_sidecar(sidecar_dir)


def test_missing_or_bad_files(tmp_path: Path, sidecar_dir: Path) -> None:
    with pytest.raises(SidecarError, match=r"manifest\.json"):
        read_sidecar(tmp_path / "nothing")
    (sidecar_dir / MANIFEST_NAME).write_bytes(b"\xff{not json")
    with pytest.raises(SidecarError, match="JSON"):
        read_sidecar(sidecar_dir)


def test_unmodified_rewrite_still_reads(sidecar_dir: Path) -> None:
    """The editing helper alone does not break a sidecar (so the refusals above are real)."""
    _rewrite_array(sidecar_dir, "leafAmbient", lambda v: None)
    _rewrite_array(sidecar_dir, "nodes", lambda v: None)
    _edit_manifest(sidecar_dir, lambda d: None)
    read_sidecar(sidecar_dir)


# --------------------------------------------------------------------------------------------
# Atomic writes and --check


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _leftovers(parent: Path, name: str) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith(f".{name}."))


@pytest.fixture
def two_maps(tmp_path: Path) -> tuple[Path, Path, Path]:
    """(first map, a different map, the folder the first was built into)."""
    first = write_map(tmp_path, build_rooms("indexed"), "first.bsp")
    second = write_map(tmp_path, build_rooms("per_leaf"), "second.bsp")
    out = tmp_path / "site" / "rooms"
    build(first, out)
    return first, second, out


def test_failed_write_midway_leaves_the_old_sidecar(
    two_maps: tuple[Path, Path, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    _, second, out = two_maps
    before = _snapshot(out)
    real_fsync = os.fsync
    calls = []

    def failing_fsync(fd: int) -> None:
        calls.append(fd)
        if len(calls) == 2:  # the first file is written, the second fails
            raise OSError(28, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(sidecar_write.os, "fsync", failing_fsync)
    with pytest.raises(SidecarError, match="No space left"):
        build(second, out)
    assert len(calls) == 2
    assert _snapshot(out) == before
    assert _leftovers(out.parent, out.name) == []


def test_failed_encode_leaves_the_old_sidecar(
    two_maps: tuple[Path, Path, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    _, second, out = two_maps
    before = _snapshot(out)
    import leafcube.build as build_module

    def boom(*args: Any, **kwargs: Any) -> Any:
        raise RuntimeError("encoder crashed")

    monkeypatch.setattr(build_module, "encode_sidecar", boom)
    with pytest.raises(RuntimeError):
        build(second, out)
    assert _snapshot(out) == before
    assert _leftovers(out.parent, out.name) == []


def test_unexpected_exception_while_writing(two_maps: tuple[Path, Path, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    _, second, out = two_maps
    before = _snapshot(out)

    def interrupted(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(sidecar_write.os, "chmod", interrupted)
    with pytest.raises(KeyboardInterrupt):
        build(second, out)
    assert _snapshot(out) == before
    assert _leftovers(out.parent, out.name) == []


@pytest.mark.parametrize("step", ["move-old-aside", "move-new-in"])
def test_failed_rename_keeps_the_old_sidecar(
    step: str, two_maps: tuple[Path, Path, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    _, second, out = two_maps
    before = _snapshot(out)
    real_rename = os.rename

    def rename(src: Any, dst: Any) -> None:
        moving_aside = Path(src) == out and ".old-" in Path(dst).parent.name
        moving_in = Path(dst) == out and ".tmp-" in Path(src).name
        if (step == "move-old-aside" and moving_aside) or (step == "move-new-in" and moving_in):
            raise OSError(18, "Invalid cross-device link")
        real_rename(src, dst)

    monkeypatch.setattr(sidecar_write.os, "rename", rename)
    with pytest.raises(SidecarError, match="cross-device"):
        build(second, out)
    assert _snapshot(out) == before
    assert _leftovers(out.parent, out.name) == []


def test_bad_bsp_leaves_the_old_sidecar(two_maps: tuple[Path, Path, Path], tmp_path: Path) -> None:
    _, _, out = two_maps
    before = _snapshot(out)
    broken = write_map(tmp_path, b"VBSP" + bytes(100), "broken.bsp")
    assert main(["build", str(broken), "-o", str(out), "-q"]) == 2
    assert _snapshot(out) == before
    assert _leftovers(out.parent, out.name) == []


def test_successful_rebuild_replaces_and_cleans_up(two_maps: tuple[Path, Path, Path]) -> None:
    _, second, out = two_maps
    build(second, out)
    assert read_sidecar(out).manifest.lighting.layout == "per-leaf"
    assert _leftovers(out.parent, out.name) == []
    assert sorted(p.name for p in out.parent.iterdir()) == ["rooms"]


def test_output_is_a_file(tmp_path: Path) -> None:
    bsp = write_map(tmp_path, build_rooms("indexed"))
    (tmp_path / "taken").write_text("x")
    with pytest.raises(SidecarError, match="found a file"):
        build(bsp, tmp_path / "taken")
    assert (tmp_path / "taken").read_text() == "x"


def test_check_mode(two_maps: tuple[Path, Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    first, _, out = two_maps
    before = _snapshot(out)
    mtimes = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert main(["build", str(first), "-o", str(out), "--check"]) == 0
    assert "up to date" in capsys.readouterr().err
    # One byte differs: exit 1, and nothing is written.
    buffer = out / BUFFER_NAME
    raw = bytearray(buffer.read_bytes())
    raw[5] ^= 0xFF
    buffer.write_bytes(bytes(raw))
    edited = _snapshot(out)
    assert main(["build", str(first), "-o", str(out), "--check"]) == 1
    err = capsys.readouterr().err
    assert BUFFER_NAME in err and "differs" in err
    assert _snapshot(out) == edited
    # A stray file, or a missing one, is a difference too.
    buffer.write_bytes(before[BUFFER_NAME])
    (out / "extra.txt").write_text("x")
    assert main(["build", str(first), "-o", str(out), "--check", "-q"]) == 1
    (out / "extra.txt").unlink()
    assert main(["build", str(first), "-o", str(out), "--check", "-q"]) == 0
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir() if p.name != BUFFER_NAME} == {
        k: v for k, v in mtimes.items() if k != BUFFER_NAME
    }
    # A different flavour or compression is a difference; no sidecar at all is one too.
    assert main(["build", str(first), "-o", str(out), "--check", "--flavour", "ldr", "-q"]) == 1
    assert main(["build", str(first), "-o", str(out), "--check", "--compress", "zstd", "-q"]) == 1
    missing = out.parent / "never-built"
    assert main(["build", str(first), "-o", str(missing), "--check", "-q"]) == 1
    assert not missing.exists()
    assert _snapshot(out) == before
    assert _leftovers(out.parent, out.name) == []


def test_sweep_keeps_folders_of_live_builds(tmp_path: Path) -> None:
    """Only folders whose writing process is gone are swept; a parallel live build's are kept."""
    from leafcube.sidecar.write import sweep_stale_folders

    target = tmp_path / "map"
    live = tmp_path / f".map.tmp-{os.getpid()}-abc"
    dead_pid = 2**22 + 12345  # above the default pid_max of 4194304: never a live process
    dead = tmp_path / f".map.old-{dead_pid}-xyz"
    other = tmp_path / f".other.tmp-{dead_pid}-xyz"
    for folder in (live, dead, other):
        folder.mkdir()
    assert sweep_stale_folders(target) == [dead]
    assert live.is_dir() and other.is_dir() and not dead.exists()
