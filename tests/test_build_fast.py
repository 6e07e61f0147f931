"""The build's fast paths against the code they replaced (kept here as the reference), on every shared map
and the designed maps: the same values, the same bytes. And what a build process imports: start-up is most
of a small batch's time, so the modules a default build does not use must stay unimported.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import real_map_paths, require_real_maps
from designed_maps import ROOMS_BOX, build_rooms, rooms_tree
from leafcube.bsp import structs as s
from leafcube.bsp.entities import parse_entities
from leafcube.bsp.header import LumpEntry, parse_header
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.pakfile import open_pakfile
from leafcube.bsp.world import file_sha256, read_world, read_world_from
from leafcube.build import build_in_memory
from leafcube.model.vhv import VHV_HEADER_T, parse_vhv
from leafcube.sidecar.flatten import describe, flatten, light_lists, preorder_nodes, runtime_lights
from leafcube.sidecar.props import SolidTree, entity_lighting_origins, flatten_props
from leafcube.sidecar.write import encode_sidecar
from leafcube.testing.testmap import build_map

ROOT = Path(__file__).resolve().parent.parent

# lightingorigin keyvalues (no shared map has one): keys in several cases, a missing target, two entities of
# one name, a target that is no info_lighting, an empty value; a styled light so read_world parses the lump too.
LIGHTING_ORIGIN_ENTITIES = (
    {"classname": "worldspawn"},
    {"classname": "info_lighting", "targetname": "Lit1", "origin": "1 2 3"},
    {"classname": "prop_dynamic", "LightingOrigin": "lit1", "targetname": "p1", "origin": "5 5 5"},
    {"classname": "prop_dynamic", "lightingorigin": "nowhere"},
    {"classname": "info_target", "TargetName": "dup", "origin": "7 8 9"},
    {"classname": "info_lighting", "targetname": "dup", "origin": "1 1 1"},
    {"classname": "prop_dynamic", "lightingOrigin": "dup"},
    {"classname": "prop_dynamic", "lightingorigin": ""},
    {"classname": "light", "targetname": "lamp", "style": "32", "pattern": "az", "origin": "0 0 64"},
)


@pytest.fixture(scope="module")
def maps(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Every shared map, and designed maps of each layout (one with lightingorigin keyvalues)."""
    folder = tmp_path_factory.mktemp("maps")
    designed = {
        "rooms_indexed": build_rooms("indexed").data,
        "rooms_inline": build_rooms("inline").data,
        "rooms_lzma_l4d2": build_rooms("indexed", compress=True, version=21, l4d2_order=True).data,
        "rooms_lightingorigin": build_map(
            rooms_tree(multi=True), ROOMS_BOX, layout="indexed", entities=LIGHTING_ORIGIN_ENTITIES
        ).data,
    }
    for name, data in designed.items():
        (folder / f"{name}.bsp").write_bytes(data)
    return [*real_map_paths(), *sorted(folder.glob("*.bsp"))]


# --- the references: the code the fast paths replaced, as it was ------------------------------------

_BLOCK = re.compile(rb"\{([^{}]*)\}")
_PAIR = re.compile(rb'"([^"]*)"\s*"([^"]*)"')


def reference_parse_entities(text: bytes) -> list[dict[str, str]]:
    entities = []
    for block in _BLOCK.finditer(text):
        pairs = _PAIR.findall(block.group(1))
        entities.append({k.decode("latin-1"): v.decode("latin-1") for k, v in pairs})
    return entities


def reference_lump_entries(data: bytes) -> tuple[LumpEntry, ...]:
    table = np.frombuffer(data, dtype=s.LUMP_T, count=s.HEADER_LUMPS, offset=8)
    return tuple(
        LumpEntry(i, int(row["fileofs"]), int(row["filelen"]), int(row["version"]), int(row["fourCC"]))
        for i, row in enumerate(table)
    )


def reference_preorder(children: np.ndarray, head: int) -> np.ndarray:
    order, stack = [], [head]
    while stack:
        node = stack.pop()
        order.append(node)
        front, back = int(children[node, 0]), int(children[node, 1])
        stack.extend(child for child in (back, front) if child >= 0)
    return np.array(order, dtype=np.int64)


def reference_light_lists(seen: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    rows = np.zeros((len(seen) + 1, 2), dtype=np.int32)
    parts, offsets, total = [], {}, 0
    for row, mask in enumerate([np.ones(count, dtype=bool), *seen]):
        key = np.packbits(mask).tobytes()
        if key not in offsets:
            members = np.flatnonzero(mask).astype(np.uint16)
            offsets[key] = (total, len(members))
            parts.append(members)
            total += len(members)
        rows[row] = offsets[key]
    return rows, (np.concatenate(parts) if parts else np.zeros(0, dtype=np.uint16)).astype(np.uint16)


def reference_build_files(path: Path) -> dict[str, bytes]:
    """build_in_memory as it was: read_world (the hash after the parse), flatten, the BSP opened again for
    the props, an eager solid tree, encode."""
    world = read_world(path)
    arrays, _ = flatten(world)
    with BspFile(path) as bsp:
        props = flatten_props(bsp, flavour=world.flavour, tree=SolidTree.of(arrays))
    arrays = arrays.replace(**props.arrays)
    return encode_sidecar(arrays, describe(world, props)).files


# --- the fast paths against them --------------------------------------------------------------------


def test_build_in_memory_is_the_reference_build(maps: list[Path]) -> None:
    require_real_maps()
    for path in maps:
        assert build_in_memory(path).files.files == reference_build_files(path), path.name


def test_parse_entities_is_the_bytes_parse(maps: list[Path]) -> None:
    require_real_maps()
    for path in maps:
        with BspFile(path) as bsp:
            text = bsp.lump_bytes(s.LUMP_ENTITIES)
        fast, ref = parse_entities(text), reference_parse_entities(text)
        assert fast == ref and [list(e) for e in fast] == [list(e) for e in ref], path.name


@pytest.mark.parametrize(
    "text",
    [
        b'{ "a"\x85"b" "c"\xa0 "d" }',  # latin-1 bytes that are Unicode whitespace but not bytes whitespace
        b'{"k" \x1c "v" "x"\t\n"y"}{"dup" "1" "DUP" "2" "dup" "3"}',
        b'{ "\xe9\xff" "\x00\x7f" } junk { unclosed "a" "b"',
        b"",
        b"{}{}",
        b'{ "a" "b" { "c" "d" } }',
    ],
)
def test_parse_entities_hostile_bytes(text: bytes) -> None:
    fast, ref = parse_entities(text), reference_parse_entities(text)
    assert fast == ref and [list(e) for e in fast] == [list(e) for e in ref]


def test_lump_directory_is_the_per_row_parse(maps: list[Path]) -> None:
    require_real_maps()
    for path in maps:
        data = path.read_bytes()[: s.HEADER_SIZE]
        header = parse_header(data, path.name, len(data))
        if header.lump_order == "standard" and header.byte_order == "little":
            assert header.lumps == reference_lump_entries(data), path.name
        assert all(type(getattr(e, f)) is int for e in header.lumps for f in ("offset", "length", "version"))


def test_tree_walk_and_light_lists_are_the_references(maps: list[Path]) -> None:
    require_real_maps()
    for path in maps:
        world = read_world(path)
        children = world.nodes["children"].astype(np.int64)
        order = preorder_nodes(children, world.head_node, len(world.leaf_bounds), path.name)
        assert np.array_equal(order, reference_preorder(children, world.head_node)), path.name
        lights = runtime_lights(world)
        rows, visible = light_lists(world, lights)
        vis = world.visibility
        seen = np.ones((vis.num_clusters if vis else 0, len(lights)), dtype=bool)
        if vis is not None and len(lights):
            cluster = lights["cluster"].astype(np.int64)
            inside = (cluster >= 0) & (cluster < vis.num_clusters) & (lights["type"] != s.EMIT_SKYLIGHT)
            seen[:, inside] = vis.pvs[:, cluster[inside]]
        ref_rows, ref_visible = reference_light_lists(seen, len(lights))
        assert rows.dtype == ref_rows.dtype and np.array_equal(rows, ref_rows), path.name
        assert visible.dtype == ref_visible.dtype and np.array_equal(visible, ref_visible), path.name


def test_entity_lighting_origins_skip_only_lumps_without_the_key(maps: list[Path]) -> None:
    require_real_maps()
    listed = 0
    for path in maps:
        world = read_world(path)
        with BspFile(path) as bsp:
            full = entity_lighting_origins(parse_entities(bsp.lump_bytes(s.LUMP_ENTITIES)))
            flat = flatten_props(bsp, flavour=world.flavour, tree=SolidTree.of(flatten(world)[0]))
        assert flat.lighting_origins == full, path.name
        listed += len(full)
    assert listed == 4  # the designed map's four (every shared map has none)


def test_vhv_header_is_the_record_parse() -> None:
    require_real_maps()
    files = 0
    for path in real_map_paths():
        with BspFile(path) as bsp:
            pak = open_pakfile(bsp)
            for name in pak.names:
                if not name.lower().endswith(".vhv"):
                    continue
                data = pak.read(name, limit=1 << 30)
                head = np.frombuffer(data, dtype=VHV_HEADER_T, count=1)[0]
                vhv = parse_vhv(data, where=name)
                assert (vhv.version, vhv.checksum, vhv.vertex_flags, vhv.vertex_size) == tuple(
                    int(head[f]) for f in ("version", "checksum", "vertexFlags", "vertexSize")
                )
                assert len(vhv.meshes) == int(head["numMeshes"]) and len(vhv.colors) == int(head["numVertexes"])
                files += 1
    assert files > 100  # itemtest alone has 138


# --- the map opened once ------------------------------------------------------------------------------


def test_read_world_from_an_open_map_is_read_world(maps: list[Path]) -> None:
    require_real_maps()
    for path in maps:
        with BspFile(path) as bsp:
            world = read_world_from(bsp)
            assert not bsp._stream.closed  # left open for the props
        alone = read_world(path)
        assert world.sha256 == alone.sha256 == file_sha256(path) == hashlib.sha256(path.read_bytes()).hexdigest()
        for name in ("bytes_read", "lumps_used", "warnings", "flavour", "head_node"):
            assert getattr(world, name) == getattr(alone, name), (path.name, name)


# --- start-up ---------------------------------------------------------------------------------------

_PROBE = """
import json, sys
from leafcube.cli import main
code = main(sys.argv[1:])
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""
# What a default build (uncompressed, one job) must not import: numpy.ma (np.unique and np.setdiff1d
# import it), zstandard and the sidecar reader, the process pool, the reference's props and lighting.
NOT_IMPORTED = (
    "numpy.ma",
    "zstandard",
    "leafcube.sidecar.read",
    "concurrent.futures.process",
    "multiprocessing",
    "leafcube.reference.props",
    "leafcube.reference.lighting",
)


def _probe(args: list[str]) -> tuple[int, set[str], dict[str, str]]:
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    env["PYTHONPATH"] = str(ROOT / "pipeline")
    out = subprocess.run(
        [sys.executable, "-c", _PROBE + "import os; print(os.environ.get('OPENBLAS_NUM_THREADS'))", *args],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    ).stdout.splitlines()
    doc = json.loads(out[0])
    return doc["code"], set(doc["modules"]), {"OPENBLAS_NUM_THREADS": out[1]}


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_default_build_imports_only_what_it_uses(maps: list[Path], tmp_path: Path, jobs: str) -> None:
    require_real_maps()
    code, modules, env = _probe(["build", *map(str, maps), "--out-root", str(tmp_path / "site"), "-q", "--jobs", jobs])
    assert code == 0
    assert env["OPENBLAS_NUM_THREADS"] == "1"  # set before numpy's import: no BLAS thread pool
    assert sorted(m for m in NOT_IMPORTED if m in modules) == []


def test_a_zstd_build_imports_zstandard(maps: list[Path], tmp_path: Path) -> None:
    code, modules, _ = _probe(["build", str(maps[-1]), "-o", str(tmp_path / "one"), "--compress", "zstd"])
    assert code == 0 and "zstandard" in modules  # the probe sees imports (the test above can fail)


def test_visibility_decoded_whole_is_the_gather(maps: list[Path], monkeypatch: pytest.MonkeyPatch) -> None:
    """A PVS decoded whole (every real map) is the one gathered token by token (hostile streams' way)."""
    require_real_maps()
    from leafcube.bsp import visibility

    decoded = 0
    for path in maps:
        with BspFile(path) as bsp:
            whole = visibility.read_visibility(bsp)
            with monkeypatch.context() as patch:
                patch.setattr(visibility, "_DECODE_WHOLE_SLACK", -(1 << 62))  # never whole: the gather
                gathered = visibility.read_visibility(bsp)
        assert (whole is None) == (gathered is None), path.name
        if whole is not None and gathered is not None:
            assert whole.num_clusters == gathered.num_clusters and np.array_equal(whole.pvs, gathered.pvs), path.name
            decoded += whole.num_clusters > 0
    assert decoded >= 10  # most shared maps have vis data
