"""LUMP_VISIBILITY (leafcube.bsp.visibility): the PVS, against the builder and a plain reference decoder.

The reference here is a straight port of the engine's ``CM_DecompressVis`` (byte by byte, an
overrunning zero run clamped to the row) with bounds checks added; the reader must agree with it
on designed maps, every real map, hand-made odd lumps and random garbage, and refuse what the
reference cannot decode with one BspFormatError naming the file and the lump.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import SHARED_MAPS, real_map_params, require_real_maps
from designed_maps import build_rooms, write_map
from leafcube.bsp import structs as s
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.visibility import Visibility, read_visibility
from leafcube.errors import BspFormatError
from leafcube.testing.builder import Lump, compress_vis_row, visibility_lump, write_bsp
from leafcube.testing.testmap import Leaf, Split, build_map

# --------------------------------------------------------------------------------------------
# The reference decoder


def reference_rows(data: bytes, big: bool = False) -> tuple[np.ndarray, int]:
    """(bool PVS [C, C], rows with an overrunning zero run); ValueError where decoding cannot go on."""
    order = ">" if big else "<"
    if len(data) < 4:
        raise ValueError("no numclusters")
    (clusters,) = struct.unpack_from(order + "i", data, 0)
    if clusters < 0 or 4 + 8 * clusters > len(data):
        raise ValueError("bad numclusters")
    row_bytes = (clusters + 7) >> 3
    header = 4 + 8 * clusters
    rows, overruns = [], 0
    for cluster in range(clusters):
        pos = struct.unpack_from(order + "ii", data, 4 + 8 * cluster)[0]
        pas = struct.unpack_from(order + "ii", data, 4 + 8 * cluster)[1]
        if not (header <= pos < len(data) and header <= pas < len(data)):
            raise ValueError("offset out of range")
        out = bytearray()
        overran = False
        while len(out) < row_bytes:
            if pos >= len(data):
                raise ValueError("row runs past the end")
            if data[pos]:
                out.append(data[pos])
                pos += 1
                continue
            if pos + 1 >= len(data):
                raise ValueError("zero without a count at the end")
            count = data[pos + 1]
            pos += 2
            if len(out) + count > row_bytes:
                overran = True
                count = row_bytes - len(out)
            out += bytes(count)
        overruns += overran
        rows.append(bytes(out))
    packed = np.frombuffer(b"".join(rows), dtype=np.uint8).reshape(clusters, row_bytes)
    pvs = np.unpackbits(packed, axis=1, bitorder="little")[:, :clusters].astype(bool)
    return pvs, overruns


def _read(tmp_path: Path, data: bytes, name: str = "vis.bsp") -> Visibility | None:
    with BspFile(write_map(tmp_path, data, name)) as bsp_file:
        return read_visibility(bsp_file)


def _map_with_vis(lump: bytes, *, big: bool = False, compress: bool = False) -> bytes:
    """A small valid map whose lump 4 is ``lump`` (nothing else is read by read_visibility)."""
    return write_bsp({s.LUMP_ENTITIES: b"{}\x00", s.LUMP_VISIBILITY: Lump(lump, 0, compress)}, big_endian=big)


def _raw_lump(clusters: int, offsets: list[tuple[int, int]], body: bytes, big: bool = False) -> bytes:
    order = ">" if big else "<"
    header = struct.pack(order + "i", clusters) + b"".join(struct.pack(order + "ii", *o) for o in offsets)
    return header + body


# --------------------------------------------------------------------------------------------
# VVIS's run-length coding


@pytest.mark.parametrize(
    ("row", "coded"),
    [
        (b"", b""),
        (b"\x01", b"\x01"),
        (b"\x00", b"\x00\x01"),
        (b"\xff\x00\x00\x10", b"\xff\x00\x02\x10"),
        (b"\x00" * 255, b"\x00\xff"),
        (b"\x00" * 256, b"\x00\xff\x00\x01"),
        (b"\x00" * 300 + b"\x07", b"\x00\xff\x00\x2d\x07"),
        (b"\x03\x00\x04\x00\x00", b"\x03\x00\x01\x04\x00\x02"),
    ],
    ids=["empty", "literal", "one-zero", "mixed", "255-zeros", "256-zeros", "300-zeros", "ends-in-zeros"],
)
def test_compress_vis_row(row: bytes, coded: bytes) -> None:
    assert compress_vis_row(row) == coded


def test_visibility_lump_layout() -> None:
    """numclusters, then (PVS, PAS) offsets, then the PVS rows back to back and the PAS rows after them."""
    pvs = np.array([[1, 1, 0], [1, 1, 1], [0, 1, 1]], dtype=bool)
    data = visibility_lump(pvs)
    assert struct.unpack_from("<i", data)[0] == 3
    offsets = np.frombuffer(data, "<i4", 6, 4).reshape(3, 2)
    assert offsets[0, 0] == 28
    row = [compress_vis_row(bytes([b])) for b in (0b011, 0b111, 0b110, 0b111, 0b111, 0b111)]
    assert offsets[:, 0].tolist() == [28, 28 + len(row[0]), 28 + len(row[0]) + len(row[1])]
    assert data[28:] == b"".join(row)  # PAS: 0 sees 1, which sees 2, so 0 hears 2; and so on
    assert offsets[:, 1].tolist() == [28 + 3, 28 + 4, 28 + 5]
    big = visibility_lump(pvs, big_endian=True)
    assert struct.unpack_from(">i", big)[0] == 3 and big[28:] == data[28:]


# --------------------------------------------------------------------------------------------
# Designed maps

ROOMS_VIS = {0: {1, 2}, 1: {0}, 2: {0, 3}, 3: {2}}  # clusters of north, upper, lower, west, alcove

ROUND_TRIPS = [
    # id, build_rooms keyword arguments
    ("bsp20", {}),
    ("bsp19", {"version": 19}),
    ("bsp21-l4d2", {"version": 21, "l4d2_order": True}),
    ("bsp20-lzma", {"compress": (4,)}),
    ("bsp20-big", {"big_endian": True}),
    ("bsp21-l4d2-big-lzma", {"version": 21, "l4d2_order": True, "big_endian": True, "compress": True}),
    ("inline-bsp19-big", {"layout": "inline", "big_endian": True}),
]


@pytest.mark.parametrize("kwargs", [c[1] for c in ROUND_TRIPS], ids=[c[0] for c in ROUND_TRIPS])
def test_round_trip(kwargs: dict[str, Any], tmp_path: Path) -> None:
    built = build_rooms(kwargs.pop("layout", "indexed"), visibility=ROOMS_VIS, **kwargs)
    vis = _read(tmp_path, built.data)
    expected = built.pvs()
    assert vis is not None and expected is not None
    assert vis.num_clusters == built.num_clusters == max(leaf.cluster for leaf in built.leaves) + 1
    assert vis.pvs.dtype == np.bool_ and vis.pvs.shape == (vis.num_clusters,) * 2
    assert np.array_equal(vis.pvs, expected)
    assert vis.pvs.diagonal().all()
    assert vis.pvs[built.leaf("north").cluster, built.leaf("upper").cluster]
    assert not vis.pvs[built.leaf("north").cluster, built.leaf("west").cluster]


def test_no_vis_lump(tmp_path: Path) -> None:
    built = build_rooms("indexed")
    assert built.pvs() is None and s.LUMP_VISIBILITY not in built.lumps
    assert _read(tmp_path, built.data) is None


def test_empty_mapping_means_each_cluster_sees_itself(tmp_path: Path) -> None:
    built = build_rooms("indexed", visibility={})
    vis = _read(tmp_path, built.data)
    assert vis is not None and np.array_equal(vis.pvs, np.eye(built.num_clusters, dtype=bool))


def test_named_clusters_beyond_the_leaves() -> None:
    tree = Split(0, 0.0, Leaf(), Leaf())
    built = build_map(tree, ((-8.0, -8.0, -8.0), (8.0, 8.0, 8.0)), visibility={0: [9]})
    assert built.num_clusters == 10
    with pytest.raises(ValueError, match=">= 0"):
        build_map(tree, ((-8.0, -8.0, -8.0), (8.0, 8.0, 8.0)), visibility={0: [-2]})


@pytest.mark.parametrize(
    ("clusters", "density", "big", "lzma"),
    [(1, 1.0, False, False), (7, 0.5, False, False), (8, 0.3, True, False), (9, 0.9, False, True),
     (300, 0.05, False, False), (300, 0.6, True, True), (2047, 0.002, False, False)],
)  # fmt: skip
def test_random_matrices(clusters: int, density: float, big: bool, lzma: bool, tmp_path: Path) -> None:
    """Long zero runs (over 255), dense rows and row lengths that are and are not multiples of 8."""
    rng = np.random.default_rng(clusters)
    pvs = rng.random((clusters, clusters)) < density
    np.fill_diagonal(pvs, True)
    vis = _read(tmp_path, _map_with_vis(visibility_lump(pvs, big_endian=big), big=big, compress=lzma))
    assert vis is not None and vis.num_clusters == clusters
    assert np.array_equal(vis.pvs, pvs)


# --------------------------------------------------------------------------------------------
# Real maps


@pytest.mark.parametrize("path", real_map_params())
def test_real_map(path: Path | None) -> None:
    require_real_maps()
    assert path is not None
    with BspFile(path) as bsp_file:
        vis = read_visibility(bsp_file)
        data = bsp_file.lump_bytes(s.LUMP_VISIBILITY)
        leaf_dtype = s.DLEAF_T if bsp_file.entry(s.LUMP_LEAFS).version == 1 else s.DLEAF_V0_T
        leafs = bsp_file.lump_array(s.LUMP_LEAFS, leaf_dtype)
    if vis is None:
        assert data == b""
        return
    expected, overruns = reference_rows(data)
    assert np.array_equal(vis.pvs, expected)
    assert overruns == 0  # VVIS never overshoots a row (the module docstring says so)
    assert vis.num_clusters == int(leafs["cluster"].max()) + 1  # VVIS: max leaf cluster + 1
    assert vis.pvs.diagonal().all(), "a cluster sees itself"
    assert np.array_equal(vis.pvs, vis.pvs.T), f"asymmetric pairs: {int((vis.pvs != vis.pvs.T).sum())}"


def test_decode_time_largest_real_map() -> None:
    """cs_crackhouse (874 clusters, 172 KB lump): well under 100 ms (about 4 ms when measured)."""
    path = SHARED_MAPS / "cs_crackhouse.bsp"
    if not path.is_file():
        require_real_maps()
        pytest.skip(f"{path.name} not in the shared maps")
    with BspFile(path) as bsp_file:
        times = []
        for _ in range(5):
            start = time.perf_counter()
            vis = read_visibility(bsp_file)
            times.append(time.perf_counter() - start)
    assert vis is not None and vis.num_clusters == 874
    assert min(times) < 0.1, times


# --------------------------------------------------------------------------------------------
# Odd but decodable lumps: the reader agrees with the reference


def _odd(name: str) -> bytes:
    if name == "overrun":  # the zero run of row 0 claims 200 zeros in a 2-byte row: clamped
        return _raw_lump(9, [(76, 76), (79, 79)] * 4 + [(76, 76)], b"\x03\x00\xc8\x05\x00\x01")
    if name == "shared-rows":  # every row is the same bytes
        return _raw_lump(16, [(132, 132)] * 16, b"\xff\xff")
    if name == "inside-a-token":  # row 1 starts on row 0's count byte: a literal there
        return _raw_lump(2, [(20, 20), (21, 21)], b"\x00\x01\x00\x01")
    if name == "inside-a-zero-run":  # rows start at both parities of a run of zero bytes
        return _raw_lump(3, [(28, 28), (29, 29), (30, 30)], b"\x00\x00\x00\x00\x01\x00\x01")
    if name == "zero-counts":  # count bytes of 0 yield nothing (VVIS never writes them)
        return _raw_lump(8, [(68, 68)] * 8, b"\x00\x00\x00\x00\x00\x00\x09")
    raise AssertionError(name)


@pytest.mark.parametrize("name", ["overrun", "shared-rows", "inside-a-token", "inside-a-zero-run", "zero-counts"])
@pytest.mark.parametrize("big", [False, True], ids=["little", "big"])
def test_odd_lumps(name: str, big: bool, tmp_path: Path) -> None:
    lump = _odd(name)
    if big:  # the same lump with its header ints big-endian
        count = struct.unpack_from("<i", lump)[0]
        ints = struct.unpack_from(f"<{1 + 2 * count}i", lump)
        lump = struct.pack(f">{1 + 2 * count}i", *ints) + lump[4 + 8 * count :]
    expected, overruns = reference_rows(lump, big)
    vis = _read(tmp_path, _map_with_vis(lump, big=big))
    assert vis is not None and np.array_equal(vis.pvs, expected)
    assert (overruns > 0) == (name == "overrun")


def test_random_garbage_agrees_with_the_reference(tmp_path: Path) -> None:
    """Random headers and bodies: the same PVS as the reference, or a BspFormatError where it fails."""
    rng = np.random.default_rng(2024)
    outcomes = {"decoded": 0, "refused": 0}
    for case in range(400):
        clusters = int(rng.integers(1, 20))
        header = 4 + 8 * clusters
        size = int(rng.integers(1, 40))
        body = np.where(rng.random(size) < rng.random(), 0, rng.integers(1, 256, size))  # zeros at a random rate
        length = header + size
        pvs_at = rng.integers(header - 2, length + 1, clusters)  # now and then in the header or past the end
        offsets = [(int(p), int(rng.integers(header, length))) for p in pvs_at]
        lump = _raw_lump(clusters, offsets, bytes(body.astype(np.uint8)))
        try:
            expected, _ = reference_rows(lump)
        except ValueError:
            expected = None
        path = write_map(tmp_path, _map_with_vis(lump), f"g{case}.bsp")
        with BspFile(path) as bsp_file:
            if expected is None:
                with pytest.raises(BspFormatError, match=r"lump 4 \(visibility\)"):
                    read_visibility(bsp_file)
                outcomes["refused"] += 1
            else:
                vis = read_visibility(bsp_file)
                assert vis is not None and np.array_equal(vis.pvs, expected), (case, lump.hex())
                outcomes["decoded"] += 1
    assert min(outcomes.values()) > 50, outcomes  # both paths well exercised


# --------------------------------------------------------------------------------------------
# Hostile lumps


def _hostile(name: str) -> bytes:
    valid = visibility_lump(np.eye(4, dtype=bool) | np.eye(4, k=1, dtype=bool))  # 36-byte header
    if name == "short":
        return b"\x01\x00"
    if name == "negative":
        return struct.pack("<i", -5) + b"\x00" * 40
    if name == "huge":
        return struct.pack("<i", 0x7FFFFFFF) + b"\x00" * 40
    if name == "header-past-end":
        return struct.pack("<i", 10) + b"\x00" * 40  # needs 84 bytes
    if name == "over-limit":  # a 5000-cluster header fits, but a 25 MB matrix from a tiny file does not
        return struct.pack("<i", 5000) + struct.pack("<ii", 40004, 40004) * 5000 + b"\x00\xff"
    if name == "pvs-offset-past-end":
        return valve_offset(valve=valid, cluster=2, column=0, value=len(valid) + 100)
    if name == "pas-offset-negative":
        return valve_offset(valve=valid, cluster=3, column=1, value=-1)
    if name == "offset-in-header":
        return valve_offset(valve=valid, cluster=0, column=0, value=8)
    if name == "row-past-end":  # the last row's bytes cut off
        return _raw_lump(16, [(132, 132)] * 15 + [(134, 132)], b"\xff\xff\xff")
    if name == "zero-without-count":
        return _raw_lump(16, [(132, 132)] * 16, b"\x01\x00")
    raise AssertionError(name)


def valve_offset(*, valve: bytes, cluster: int, column: int, value: int) -> bytes:
    out = bytearray(valve)
    struct.pack_into("<i", out, 4 + 8 * cluster + 4 * column, value)
    return bytes(out)


HOSTILE = [
    ("short", ("at least 4 bytes", "found 2")),
    ("negative", ("numclusters >= 0", "found -5")),
    ("huge", ("numclusters 2147483647", "header", "44 bytes")),
    ("header-past-end", ("numclusters 10", "84-byte header", "44 bytes")),
    ("over-limit", ("numclusters 5000", "limit")),
    ("pvs-offset-past-end", ("PVS row offsets", "cluster 2")),
    ("pas-offset-negative", ("PAS row offsets", "found -1", "cluster 3")),
    ("offset-in-header", ("PVS row offsets", "found 8", "cluster 0")),
    ("row-past-end", ("cluster 15", "runs past the end", "expected 2 decoded bytes, found 1")),
    ("zero-without-count", ("runs past the end",)),
]


@pytest.mark.parametrize("big", [False, True], ids=["little", "big"])
@pytest.mark.parametrize(("name", "words"), HOSTILE, ids=[c[0] for c in HOSTILE])
def test_hostile_lump(name: str, words: tuple[str, ...], big: bool, tmp_path: Path) -> None:
    lump = _hostile(name)
    if big and len(lump) >= 4:  # only numclusters swapped: enough for the header checks
        count = struct.unpack_from("<i", lump)[0]
        pairs = max(0, min(count, (len(lump) - 4) // 8))
        ints = struct.unpack_from(f"<{1 + 2 * pairs}i", lump)
        lump = struct.pack(f">{1 + 2 * pairs}i", *ints) + lump[4 + 8 * pairs :]
    with pytest.raises(BspFormatError) as info:
        _read(tmp_path, _map_with_vis(lump, big=big), "broken.bsp")
    message = str(info.value)
    assert message.startswith("broken.bsp: lump 4 (visibility): "), message
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"
    assert "\n" not in message


def test_lump_over_max_map_visibility(tmp_path: Path) -> None:
    """An LZMA lump inflating past VVIS's 16 MiB limit (the file is big enough for the LZMA allowance)."""
    lump = Lump(struct.pack("<i", 1) + struct.pack("<ii", 12, 12) + b"\x01" * (16 << 20), 0, True)
    data = write_bsp({s.LUMP_ENTITIES: b"{}\x00", s.LUMP_VISIBILITY: lump, 40: b"\x00" * (600 << 10)})
    with pytest.raises(BspFormatError, match=r"^big\.bsp: lump 4 \(visibility\): .*MAX_MAP_VISIBILITY.*found 16777228"):
        _read(tmp_path, data, "big.bsp")


def test_decompression_bomb_is_cheap(tmp_path: Path) -> None:
    """4096 clusters sharing one 512-byte row of count-1 zero runs: a 16 MiB matrix from 34 KB, in well under
    a few seconds (a per-byte Python decoder takes several)."""
    clusters = 4096
    header = 4 + 8 * clusters
    row = b"\x00\x01\x01" * 256  # 512 decoded bytes: "0, 1" pairs
    lump = _raw_lump(clusters, [(header, header)] * clusters, row)
    start = time.perf_counter()
    vis = _read(tmp_path, _map_with_vis(lump))
    elapsed = time.perf_counter() - start
    assert vis is not None and vis.pvs.shape == (clusters, clusters)
    assert vis.pvs[:, 8::16].all() and not vis.pvs[:, 0::16].any()
    assert elapsed < 3.0, elapsed
