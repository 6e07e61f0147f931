"""What is timed: leafcube, the floor, and the BSP libraries people use, each extracting the same data.

"The same data" is what a sidecar is built from: the planes, the nodes (plane, two children), every
leaf's bounds, model 0's head node, and the chosen ambient side (index counts + first samples, and
the samples; or the inline / one-cube-per-leaf cubes of the older layouts). Every peer function
returns it as a :class:`Extracted` of numpy arrays, through that library's own API, and the worker
checks it against leafcube's reading of the same map once per map (a peer that returns other
numbers is reported as misreading the map, not timed as if it worked).

Where a library has no parser for a lump (srctools and sourcepp do not parse the ambient lumps;
sourcepp's Python binding does not parse leafs), its raw-lump accessor is used and the bytes are
decoded with numpy: the cheapest way to finish the job with that library.
"""

from __future__ import annotations

import compileall
import lzma
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from leafcube.bsp import structs as S

PIPELINE_PACKAGE = Path(__file__).resolve().parent.parent / "pipeline" / "leafcube"


def compile_package() -> None:
    """Compile the checkout's leafcube to bytecode once, before any timing. An installed leafcube is compiled at
    install time; without this every timed process would compile the package first (70-150 ms of start-up,
    which no user pays), also under PYTHONDONTWRITEBYTECODE=1, which only stops Python writing the cache."""
    compileall.compile_dir(str(PIPELINE_PACKAGE), quiet=1)


Spec = dict[str, Any]  # what run.py tells every tool about a map (from leafcube's own reading)


@dataclass
class Extracted:
    planes: np.ndarray  # float32 [P, 4]: normal xyz, dist
    nodes: np.ndarray  # int64 [N, 3]: plane, child 0, child 1
    leaf_bounds: np.ndarray  # int64 [L, 6]
    head_node: int
    amb_counts: np.ndarray | None  # int64 [L] (None: no ambient side)
    amb_firsts: np.ndarray | None
    amb_samples: np.ndarray | None  # uint8 [S, 27] (cube 24 + x, y, z) or [S, 24] for the old layouts


def _i64(rows: Any, width: int) -> np.ndarray:
    return np.asarray(rows, dtype=np.int64).reshape(-1, width)


def _f32(rows: Any, width: int) -> np.ndarray:
    return np.asarray(rows, dtype=np.float32).reshape(-1, width)


def _ambient_from_raw(
    spec: Spec, index_bytes: bytes | None, sample_bytes: bytes | None, leaf_count: int
) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """Decode the ambient lumps' raw bytes with numpy (for libraries without a parser for them)."""
    layout = spec["layout"]
    if layout is None:
        return None, None, None
    if layout == "per-leaf":
        assert sample_bytes is not None
        cubes = np.frombuffer(sample_bytes, dtype=np.uint8).reshape(-1, 24)
        return np.ones(leaf_count, np.int64), np.arange(leaf_count, dtype=np.int64), cubes
    assert index_bytes is not None and sample_bytes is not None
    index = np.frombuffer(index_bytes, dtype=S.DLEAF_AMBIENT_INDEX_T)
    samples = np.frombuffer(sample_bytes, dtype=np.uint8).reshape(-1, 28)[:, :27]
    return (index["ambientSampleCount"].astype(np.int64), index["firstAmbientSample"].astype(np.int64), samples)


def rchar() -> int:
    """Bytes this process has read through read() system calls so far (/proc/self/io), or -1."""
    try:
        with open("/proc/self/io") as f:
            for line in f:
                if line.startswith("rchar:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return -1


# --------------------------------------------------------------------------------------------------
# Reference and check


def reference(path: str, flavour: str = "auto") -> Extracted:
    """leafcube's own reading of the map, as an :class:`Extracted` (the check's ground truth)."""
    from leafcube.bsp.world import read_world

    w = read_world(path, flavour)  # type: ignore[arg-type]
    planes = np.concatenate([w.planes["normal"], w.planes["dist"][:, None]], axis=1).astype(np.float32)
    nodes = np.concatenate([w.nodes["planenum"][:, None], w.nodes["children"]], axis=1).astype(np.int64)
    side = w.ambient
    if side is None:
        counts = firsts = samples = None
    else:
        counts, firsts = side.counts.astype(np.int64), side.firsts.astype(np.int64)
        raw = np.ascontiguousarray(side.samples).view(np.uint8).reshape(-1, 28)
        samples = raw[:, :24] if side.layout in ("inline", "per-leaf") else raw[:, :27]
    return Extracted(planes, nodes, w.leaf_bounds.astype(np.int64), int(w.head_node), counts, firsts, samples)


def compare(ref: Extracted, got: Extracted) -> list[str]:
    """The fields where ``got`` differs from ``ref`` (empty: identical)."""
    bad = []
    for name in ("planes", "nodes", "leaf_bounds", "amb_counts", "amb_firsts", "amb_samples"):
        a, b = getattr(ref, name), getattr(got, name)
        if a is None and b is None:
            continue
        if a is None or b is None:
            bad.append(f"{name} missing" if b is None else f"{name} unexpected")
            continue
        b = np.asarray(b)
        if a.shape != b.shape:
            bad.append(f"{name} shape {b.shape} != {a.shape}")
        elif not np.array_equal(a.astype(np.float64), b.astype(np.float64)):
            bad.append(f"{name}: {int(np.count_nonzero(np.any((a != b).reshape(len(a), -1), axis=1)))} rows differ")
    if ref.head_node != got.head_node:
        bad.append(f"head node {got.head_node} != {ref.head_node}")
    return bad


# --------------------------------------------------------------------------------------------------
# leafcube and the floor


def run_leafcube(path: str, spec: Spec, ctx: dict[str, Any]) -> tuple[None, dict[str, float]]:
    """read_world + flatten + encode (uncompressed), each timed; then zstd encode and sha256 alone."""
    from leafcube.bsp.world import file_sha256, read_world
    from leafcube.sidecar.flatten import describe, flatten
    from leafcube.sidecar.write import encode_sidecar

    r0 = rchar()
    t0 = time.perf_counter()
    world = read_world(path, spec["flavour"])
    t1 = time.perf_counter()
    read_rchar = rchar() - r0
    arrays, _ = flatten(world)
    t2 = time.perf_counter()
    encode_sidecar(arrays, describe(world), compression="none")
    t3 = time.perf_counter()
    encode_sidecar(arrays, describe(world), compression="zstd", zstd_level=spec["zstd_level"])
    t4 = time.perf_counter()
    file_sha256(path)
    t5 = time.perf_counter()
    return None, {
        "build": t3 - t0,
        "read": t1 - t0,
        "flatten": t2 - t1,
        "encode": t3 - t2,
        "encode_zstd": t4 - t3,
        "compress": (t4 - t3) - (t3 - t2),
        "sha256": t5 - t4,
        "bytes_read": float(world.bytes_read),
        "rchar_read": float(read_rchar),
    }


def _floor_read(path: str, spec: Spec) -> list[bytes]:
    """The least a reader can do: the header, then seek+read each needed lump (LZMA lumps decoded)."""
    out = []
    with open(path, "rb") as f:
        header = f.read(S.HEADER_SIZE)
        entries = np.frombuffer(header, dtype=S.LUMP_T_L4D2 if spec["l4d2"] else S.LUMP_T, count=64, offset=8)
        for lump in spec["needed_lumps"]:
            ofs, length, four_cc = (int(entries[lump][k]) for k in ("fileofs", "filelen", "fourCC"))
            if length == 0:
                out.append(b"")
                continue
            f.seek(ofs)
            blob = f.read(length)
            if four_cc:  # Valve LZMA: 17-byte header (id, actualSize, lzmaSize, props), then raw LZMA1
                _, actual, size, props = struct.unpack_from("<4sII5s", blob)
                alone = props + struct.pack("<Q", actual) + blob[17 : 17 + size]
                blob = lzma.LZMADecompressor(lzma.FORMAT_ALONE).decompress(alone, max_length=actual)
            out.append(blob)
    return out


def run_floor(path: str, spec: Spec, ctx: dict[str, Any]) -> tuple[None, dict[str, float]]:
    t0 = time.perf_counter()
    blobs = _floor_read(path, spec)
    t1 = time.perf_counter()
    return None, {"read": t1 - t0, "bytes_read": float(S.HEADER_SIZE + sum(len(b) for b in blobs))}


def run_floor_zstd(path: str, spec: Spec, ctx: dict[str, Any]) -> tuple[None, dict[str, float]]:
    """zstd-compress the sidecar's buffer bytes at the chosen level (the bytes are made untimed)."""
    import zstandard

    key = ("buffer", path)
    if key not in ctx:
        from leafcube.build import build_in_memory

        files = build_in_memory(path, flavour=spec["flavour"]).files
        ctx[key] = files.files["arrays.bin"]
    buf = ctx[key]
    t0 = time.perf_counter()
    zstandard.ZstdCompressor(level=spec["zstd_level"], write_content_size=True, write_checksum=True).compress(buf)
    return None, {"compress": time.perf_counter() - t0}


def run_sha256(path: str, spec: Spec, ctx: dict[str, Any]) -> tuple[None, dict[str, float]]:
    import hashlib

    t0 = time.perf_counter()
    with open(path, "rb") as f:
        hashlib.file_digest(f, "sha256")
    return None, {"sha256": time.perf_counter() - t0}


# --------------------------------------------------------------------------------------------------
# Peers


def peer_srctools(path: str, spec: Spec, ctx: dict[str, Any]) -> tuple[Extracted, dict[str, float]]:
    """srctools.bsp.BSP: reads every lump of the file; nodes/visleafs/bmodels are linked objects."""
    from srctools.bsp import BSP, BSP_LUMPS

    t0 = time.perf_counter()
    bsp = BSP(path)
    planes, nodes, leafs = bsp.planes, bsp.nodes, bsp.visleafs
    world = bsp.bmodels[bsp.ents.spawn]
    raw = {i: bsp.lumps[BSP_LUMPS(i)].data for i in spec["ambient_lumps"]}
    t1 = time.perf_counter()
    plane_ix = {id(p): i for i, p in enumerate(planes)}
    node_ix = {id(n): i for i, n in enumerate(nodes)}
    leaf_ix = {id(leaf): i for i, leaf in enumerate(leafs)}

    def child(c: Any) -> int:
        i = node_ix.get(id(c))
        return i if i is not None else -1 - leaf_ix[id(c)]

    ex = Extracted(
        _f32([(p.normal.x, p.normal.y, p.normal.z, p.dist) for p in planes], 4),
        _i64([(plane_ix[id(n.plane)], child(n.child_neg), child(n.child_pos)) for n in nodes], 3),
        _i64([(lf.mins.x, lf.mins.y, lf.mins.z, lf.maxes.x, lf.maxes.y, lf.maxes.z) for lf in leafs], 6),
        node_ix[id(world.node)],
        None,
        None,
        None,
    )
    if spec["layout"] == "inline":
        ex.amb_counts, ex.amb_firsts = np.ones(len(leafs), np.int64), np.arange(len(leafs), dtype=np.int64)
        ex.amb_samples = np.frombuffer(b"".join(lf._ambient for lf in leafs), np.uint8).reshape(-1, 24)
    else:
        ex.amb_counts, ex.amb_firsts, ex.amb_samples = _ambient_from_raw(
            spec, raw.get(spec["index_lump"]), raw.get(spec["sample_lump"]), len(leafs)
        )
    return ex, {"lib": t1 - t0}


def _bt_bounds(leaf: Any) -> tuple[float, ...]:
    mins, maxs = (leaf.mins, leaf.maxs) if hasattr(leaf, "mins") else (leaf.bounds.mins, leaf.bounds.maxs)
    return (mins.x, mins.y, mins.z, maxs.x, maxs.y, maxs.z)


def _bt_cube(cube: Any) -> list[int]:
    return [
        v
        for face in "ABCDEF"
        for v in (getattr(cube, face).r, getattr(cube, face).g, getattr(cube, face).b, getattr(cube, face).exponent)
    ]


def peer_bsp_tool(path: str, spec: Spec, ctx: dict[str, Any]) -> tuple[Extracted, dict[str, float]]:
    """bsp_tool.load_bsp (branch autodetected): lumps are parsed lazily, one struct per element access."""
    import bsp_tool

    t0 = time.perf_counter()
    b = bsp_tool.load_bsp(path)
    try:
        planes = [(p.normal.x, p.normal.y, p.normal.z, p.distance) for p in b.PLANES]
        nodes = [(n.plane, n.children[0], n.children[1]) for n in b.NODES]
        leaves = list(b.LEAVES)
        bounds = [_bt_bounds(lf) for lf in leaves]
        head = int(b.MODELS[0].node)
        layout = spec["layout"]
        counts = firsts = samples = None
        if layout == "inline":
            samples = np.asarray([_bt_cube(lf.cube) for lf in leaves], np.int64).astype(np.uint8)
            counts, firsts = np.ones(len(leaves), np.int64), np.arange(len(leaves), dtype=np.int64)
        elif layout is not None:
            names = {
                51: "LEAF_AMBIENT_INDEX_HDR",
                52: "LEAF_AMBIENT_INDEX",
                55: "LEAF_AMBIENT_LIGHTING_HDR",
                56: "LEAF_AMBIENT_LIGHTING",
            }
            lump = getattr(b, names[spec["sample_lump"]])
            if type(lump).__name__ == "RawBspLump":  # the branch does not parse this lump
                raw = b.lump_as_bytes(names[spec["sample_lump"]])
                if layout == "per-leaf":
                    counts, firsts, samples = _ambient_from_raw(spec, None, raw, len(leaves))
                else:
                    samples = np.frombuffer(raw, np.uint8).reshape(-1, 28)[:, :27]
            else:
                samples = np.asarray(
                    [[*_bt_cube(s.cube), s.origin.x, s.origin.y, s.origin.z] for s in lump], np.int64
                ).astype(np.uint8)
            if layout == "indexed":
                index = getattr(b, names[spec["index_lump"]])
                pairs = [(e.num_samples, e.first_sample) for e in index]
                counts, firsts = _i64([p[0] for p in pairs], 1)[:, 0], _i64([p[1] for p in pairs], 1)[:, 0]
        t1 = time.perf_counter()
    finally:
        b.file.close()
    return Extracted(_f32(planes, 4), _i64(nodes, 3), _i64(bounds, 6), head, counts, firsts, samples), {"lib": t1 - t0}


def _vb_cube(cube: Any) -> list[int]:
    return [v for c in cube for v in (c.r, c.g, c.b, c.exponent)]


def peer_valvebsp(path: str, spec: Spec, ctx: dict[str, Any]) -> tuple[Extracted, dict[str, float]]:
    """valvebsp.Bsp (construct, compiled): each lump is read and parsed on first access."""
    import valvebsp

    t0 = time.perf_counter()
    bsp = valvebsp.Bsp(path)
    planes, nodes, leafs, models = bsp[1], bsp[5], bsp[10], bsp[14]
    layout = spec["layout"]
    index = bsp[spec["index_lump"]] if layout == "indexed" else None
    samples_lump = bsp[spec["sample_lump"]] if layout in ("indexed", "per-leaf") else None
    t1 = time.perf_counter()
    ex = Extracted(
        _f32([(p.normal.x, p.normal.y, p.normal.z, p.dist) for p in planes], 4),
        _i64([(n.planeNum, n.children[0], n.children[1]) for n in nodes], 3),
        _i64([(*lf.mins, *lf.maxs) for lf in leafs], 6),
        int(models[0].headnode),
        None,
        None,
        None,
    )
    if layout == "inline":
        ex.amb_samples = np.asarray([_vb_cube(lf.ambientLighting) for lf in leafs], np.int64).astype(np.uint8)
        ex.amb_counts, ex.amb_firsts = np.ones(len(leafs), np.int64), np.arange(len(leafs), dtype=np.int64)
    elif layout == "per-leaf":  # valvebsp reads lump 56 as 28-byte samples whatever its length
        assert samples_lump is not None
        ex.amb_samples = np.asarray([_vb_cube(s.cube) for s in samples_lump], np.int64).astype(np.uint8)
        ex.amb_counts, ex.amb_firsts = np.ones(len(leafs), np.int64), np.arange(len(leafs), dtype=np.int64)
    elif layout == "indexed":
        assert index is not None and samples_lump is not None
        ex.amb_counts = _i64([e.ambientSampleCount for e in index], 1)[:, 0]
        ex.amb_firsts = _i64([e.firstAmbientSample for e in index], 1)[:, 0]
        ex.amb_samples = (
            np.asarray([[*_vb_cube(s.cube), s.x, s.y, s.z] for s in samples_lump], np.int64)
            .reshape(-1, 27)
            .astype(np.uint8)
        )
    return ex, {"lib": t1 - t0}


def peer_sourcepp(path: str, spec: Spec, ctx: dict[str, Any]) -> tuple[Extracted, dict[str, float]]:
    """sourcepp.bsppp.BSP typed API (planes, nodes, models); leafs and ambient lumps as raw bytes."""
    from sourcepp import bsppp

    t0 = time.perf_counter()
    bsp = bsppp.BSP(path)
    if not bsp:
        raise RuntimeError("bsppp.BSP could not open the file")
    L = bsppp.BSP.Lump
    planes = bsp.get_lump_data_for_planes()
    nodes = bsp.get_lump_data_for_nodes()
    models = bsp.get_lump_data_for_models()
    leafs_raw = bsp.get_lump_data(L.LEAFS)
    leaf_version = bsp.get_lump_version(L.LEAFS)
    raw = {i: bsp.get_lump_data(L(i)) for i in spec["ambient_lumps"]}
    t1 = time.perf_counter()
    leafs = np.frombuffer(leafs_raw, dtype=S.DLEAF_V0_T if leaf_version == 0 else S.DLEAF_T)
    ex = Extracted(
        _f32([(p.normal[0], p.normal[1], p.normal[2], p.dist) for p in planes], 4),
        _i64([(n.plane_num, n.children[0], n.children[1]) for n in nodes], 3),
        np.concatenate([leafs["mins"], leafs["maxs"]], axis=1).astype(np.int64),
        int(models[0].head_node),
        None,
        None,
        None,
    )
    if spec["layout"] == "inline":
        ex.amb_samples = np.ascontiguousarray(leafs["ambient"]).view(np.uint8).reshape(-1, 24)
        ex.amb_counts, ex.amb_firsts = np.ones(len(leafs), np.int64), np.arange(len(leafs), dtype=np.int64)
    else:
        ex.amb_counts, ex.amb_firsts, ex.amb_samples = _ambient_from_raw(
            spec, raw.get(spec["index_lump"]), raw.get(spec["sample_lump"]), len(leafs)
        )
    return ex, {"lib": t1 - t0}


def peer_sourcepp_raw(path: str, spec: Spec, ctx: dict[str, Any]) -> tuple[Extracted, dict[str, float]]:
    """sourcepp.bsppp.BSP.get_lump_data for every needed lump, decoded with numpy (its fastest use)."""
    from sourcepp import bsppp

    t0 = time.perf_counter()
    bsp = bsppp.BSP(path)
    if not bsp:
        raise RuntimeError("bsppp.BSP could not open the file")
    L = bsppp.BSP.Lump
    raw = {i: bsp.get_lump_data(L(i)) for i in (1, 5, 10, 14, *spec["ambient_lumps"])}
    leaf_version = bsp.get_lump_version(L.LEAFS)
    t1 = time.perf_counter()
    planes = np.frombuffer(raw[1], S.DPLANE_T)
    nodes = np.frombuffer(raw[5], S.DNODE_T)
    leafs = np.frombuffer(raw[10], S.DLEAF_V0_T if leaf_version == 0 else S.DLEAF_T)
    models = np.frombuffer(raw[14], S.DMODEL_T)
    ex = Extracted(
        np.concatenate([planes["normal"], planes["dist"][:, None]], axis=1),
        np.concatenate([nodes["planenum"][:, None], nodes["children"]], axis=1).astype(np.int64),
        np.concatenate([leafs["mins"], leafs["maxs"]], axis=1).astype(np.int64),
        int(models[0]["headnode"]),
        None,
        None,
        None,
    )
    if spec["layout"] == "inline":
        ex.amb_samples = np.ascontiguousarray(leafs["ambient"]).view(np.uint8).reshape(-1, 24)
        ex.amb_counts, ex.amb_firsts = np.ones(len(leafs), np.int64), np.arange(len(leafs), dtype=np.int64)
    else:
        ex.amb_counts, ex.amb_firsts, ex.amb_samples = _ambient_from_raw(
            spec, raw.get(spec["index_lump"]), raw.get(spec["sample_lump"]), len(leafs)
        )
    return ex, {"lib": t1 - t0}


Tool = Callable[[str, Spec, dict[str, Any]], tuple[Any, dict[str, float]]]

TOOLS: dict[str, Tool] = {
    "leafcube": run_leafcube,
    "floor": run_floor,
    "floor_zstd": run_floor_zstd,
    "sha256": run_sha256,
    "srctools": peer_srctools,
    "bsp_tool": peer_bsp_tool,
    "valvebsp": peer_valvebsp,
    "sourcepp": peer_sourcepp,
    "sourcepp_raw": peer_sourcepp_raw,
}
PEERS = ("srctools", "bsp_tool", "valvebsp", "sourcepp", "sourcepp_raw")
# PyPI distribution and import name of each peer (the version goes into results.md)
PEER_DIST = {
    "srctools": "srctools",
    "bsp_tool": "bsp_tool",
    "valvebsp": "valvebsp",
    "sourcepp": "sourcepp",
    "sourcepp_raw": "sourcepp",
}
