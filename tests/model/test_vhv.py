"""Baked per-vertex lighting files (.vhv): designed files, the decode rule, hostile headers (counts
past the end, offsets outside) refused without a large allocation, and every shared map's files."""

from __future__ import annotations

import struct
import tracemalloc
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED_MAPS, require_real_maps
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.pakfile import open_pakfile
from leafcube.errors import BspFormatError
from leafcube.model.vhv import decode_linear, parse_vhv
from leafcube.testing.models import patched, vhv_bytes

PROPS = SHARED_MAPS.parent / "props"


def _colors(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=(n, 4), dtype=np.uint8)


def test_designed() -> None:
    a, b, c = _colors(5, 1), _colors(700, 2), _colors(3, 3)
    data = vhv_bytes([(0, a), (0, b), (1, c)], checksum=0xDEADBEEF)
    assert len(data) % 512 == 0
    vhv = parse_vhv(data, where="x.vhv")
    assert (vhv.version, vhv.checksum, vhv.vertex_flags, vhv.vertex_size) == (2, 0xDEADBEEF, 4, 4)
    assert vhv.lods.tolist() == [0, 0, 1] and vhv.vertex_counts.tolist() == [5, 700, 3]
    assert vhv.first.tolist() == [0, 5, 705] and vhv.meshes["offset"].tolist() == [512, 532, 3332]
    np.testing.assert_array_equal(vhv.colors, np.concatenate([a, b, c]))  # RGBA again
    assert not vhv.colors.flags.writeable and not vhv.meshes.flags.writeable


def test_empty_file_of_no_meshes() -> None:
    vhv = parse_vhv(vhv_bytes([]), where="x.vhv")
    assert vhv.colors.shape == (0, 4) and len(vhv.meshes) == 0 and vhv.first.shape == (0,)


def test_bgra_is_reordered() -> None:
    data = bytearray(vhv_bytes([(0, np.zeros((1, 4), np.uint8))]))
    data[512:516] = bytes([10, 20, 30, 40])  # B, G, R, A as stored
    assert parse_vhv(bytes(data), where="x.vhv").colors.tolist() == [[30, 20, 10, 40]]


@pytest.mark.parametrize(
    ("c", "linear"), [(0, 0.0), (127.5, 1.0), (255, 2.0**2.2), (64, (128 / 255) ** 2.2), (1, (2 / 255) ** 2.2)]
)
def test_decode_linear(c: float, linear: float) -> None:
    assert decode_linear(np.array([c]))[0] == pytest.approx(linear, rel=1e-12)


def test_decode_inverts_vrads_encoding() -> None:
    """VRAD stores round(255 * min(1, 0.5 * linear^(1/2.2))): decoding gives linear back within one
    step of the 8-bit code, and the clamp at 255 is 2^2.2."""
    linear = np.linspace(0.0, 2.0**2.2, 2001)
    code = np.round(255 * np.minimum(1.0, 0.5 * linear ** (1 / 2.2)))
    back = decode_linear(code)
    step = decode_linear(np.minimum(code + 1, 255)) - decode_linear(np.maximum(code - 1, 0))
    assert np.all(np.abs(back - linear) <= step)


# --------------------------------------------------------------------------------------------
# Hostile files: (id, how to damage a good two-mesh file, the words the message must hold)

GOOD = vhv_bytes([(0, _colors(10, 4)), (0, _colors(6, 5))])


HOSTILE: list[tuple[str, Callable[[bytes], bytes], str]] = [
    ("empty", lambda d: b"", "40-byte .vhv header, found 0"),
    ("short-header", lambda d: d[:39], "found 39 bytes"),
    ("version-3", patched(0, "<i", 3), "version 2, found 3"),
    ("vertex-size-3", patched(12, "<I", 3), "vertexSize 3"),
    ("no-colour-flag", patched(8, "<I", 0x1), "vertexFlags 0x1"),
    ("meshes-negative", patched(20, "<i", -1), "numMeshes -1"),
    ("meshes-huge", patched(20, "<i", 2**31 - 1), "numMeshes 2147483647"),
    ("meshes-past-end", patched(20, "<i", 1000), "numMeshes 1000"),
    ("vertexes-huge", patched(16, "<I", 2**32 - 1), "numVertexes 4294967295"),
    ("vertexes-past-end", patched(16, "<I", 10_000), "numVertexes 10000"),
    ("vertexes-disagree", patched(16, "<I", 15), "hold 16 vertexes, the header's numVertexes says 15"),
    ("mesh-count-negative", patched(40 + 4, "<i", -5), "mesh 0: numVertexes -5"),
    ("mesh-count-past-end", patched(40 + 28 + 4, "<i", 2**31 - 1), "mesh 1: numVertexes 2147483647"),
    ("offset-in-headers", patched(40 + 8, "<i", 40), "mesh 0: numVertexes 10 at offset 40"),
    ("offset-negative", patched(40 + 8, "<i", -512), "offset -512"),
    ("offset-past-end", patched(40 + 28 + 8, "<i", len(GOOD)), f"offset {len(GOOD)}"),
    ("truncated-data", lambda d: d[:530], "lies outside the vertex data"),
]


@pytest.mark.parametrize(("damage", "words"), [h[1:] for h in HOSTILE], ids=[h[0] for h in HOSTILE])
def test_hostile(damage: Callable[[bytes], bytes], words: str) -> None:
    data = damage(GOOD)
    tracemalloc.start()
    try:
        with pytest.raises(BspFormatError, match=None) as info:
            parse_vhv(data, where="m.bsp: lump 40 (pakfile): entry 'sp_hdr_0.vhv'")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert words in str(info.value) and str(info.value).startswith("m.bsp: lump 40 (pakfile): entry 'sp_hdr_0.vhv': ")
    assert peak < 1 << 20, f"{peak} bytes allocated"


def test_overlapping_meshes_are_read_as_stored() -> None:
    """Two meshes at the same offset: each reads its own range (nothing requires them to be disjoint),
    and the copy stays bounded by numVertexes, which the file's size bounds."""
    data = bytearray(vhv_bytes([(0, _colors(4, 6)), (0, _colors(4, 7))]))
    struct.pack_into("<i", data, 40 + 28 + 8, 512)
    vhv = parse_vhv(bytes(data), where="x.vhv")
    np.testing.assert_array_equal(vhv.colors[:4], vhv.colors[4:])


# --------------------------------------------------------------------------------------------
# Real maps: every baked-lighting file parses; counts and checksums as the reference states them

REAL_FILES: list[tuple[str, str, int, int]] = [
    # map under ../shared, name prefix, files, total vertexes over all files
    ("maps/itemtest.bsp", "sp_", 138, 115772),
    ("maps/itemtest.bsp", "sp_hdr_", 138, 115772),
    ("maps/map_cannals_escape01.bsp", "sp_hdr_", 27, 40934),
    ("maps/multiplayertest01.bsp", "sp_hdr_", 10, 2640),
    ("props/maps/elc_servers.bsp", "sp_hdr_", 27, 47826),
]


def _files(path: Path, prefix: str) -> dict[int, bytes]:
    require_real_maps()
    if not path.is_file():
        pytest.fail(f"{path} is missing from the shared test data", pytrace=False)
    out = {}
    with BspFile(path) as bsp:
        pak = open_pakfile(bsp)
        for name in pak.names:
            low = name.lower()
            rest = low[len(prefix) :] if low.startswith(prefix) else ""
            if rest.endswith(".vhv") and rest[:-4].isdigit():
                out[int(rest[:-4])] = pak.read(name, limit=16 << 20)
    return out


@pytest.mark.parametrize(
    ("name", "prefix", "files", "vertexes"), REAL_FILES, ids=[f"{r[0]}-{r[1]}" for r in REAL_FILES]
)
def test_real_files(name: str, prefix: str, files: int, vertexes: int) -> None:
    found = _files(SHARED_MAPS.parent / name, prefix)
    assert len(found) == files
    parsed = {i: parse_vhv(data, where=f"{name}: sp {i}") for i, data in found.items()}
    assert sum(len(v.colors) for v in parsed.values()) == vertexes
    for v in parsed.values():
        assert (v.version, v.vertex_flags, v.vertex_size) == (2, 4, 4)
        assert np.all(v.colors[:, 3] == 255)  # VRAD writes alpha 255
        assert np.all(v.meshes["offset"][:1] == 512)  # the data starts at the first 512-byte boundary


def test_itemtest_ldr_and_hdr_share_layout() -> None:
    """The LDR and HDR compiles of itemtest: same files, checksums and meshes; the colours differ in 6 files."""
    ldr = _files(SHARED_MAPS / "itemtest.bsp", "sp_")
    hdr = _files(SHARED_MAPS / "itemtest.bsp", "sp_hdr_")
    assert sorted(ldr) == sorted(hdr) and len(ldr) == 138
    differ = 0
    for i in ldr:
        a, b = parse_vhv(ldr[i], where="ldr"), parse_vhv(hdr[i], where="hdr")
        assert a.checksum == b.checksum and a.vertex_counts.tolist() == b.vertex_counts.tolist()
        differ += not np.array_equal(a.colors, b.colors)
    assert differ == 6  # measured: the two compiles agree byte for byte elsewhere


# elc_servers: (prop indices, checksum, vertex counts per mesh). The 24 cabinet files carry other
# checksums than the shipped cabinet MDLs (93a77499, 8497b3a8, 04cd2240); the 3 cables match theirs.
ELC_A = [0, 3, 6, 9, 14, 17, 20, 23]
ELC_B = [1, 5, 7, 11, 12, 16, 18, 22]
ELC_C = [2, 4, 8, 10, 13, 15, 19, 21]
ELC: list[tuple[list[int], int, list[int]]] = [
    (ELC_A, 0x92E5B499, [836, 440]),
    (ELC_B, 0x834A0BA8, [459, 1938]),
    (ELC_C, 0x02EA6240, [440, 1740]),
    ([24], 0x354C223F, [475]),
    ([25], 0x6078B952, [133]),
    ([26], 0xC670E3E0, [394]),
]


def test_elc_servers_checksums_and_counts() -> None:
    found = _files(PROPS / "maps" / "elc_servers.bsp", "sp_hdr_")
    assert sorted(found) == list(range(27))
    for props, checksum, counts in ELC:
        for i in props:
            vhv = parse_vhv(found[i], where=f"sp_hdr_{i}.vhv")
            assert (
                vhv.checksum == checksum
                and vhv.vertex_counts.tolist() == counts
                and vhv.lods.tolist() == [0] * len(counts)
            )
    mdl = {p.stem: struct.unpack_from("<I", p.read_bytes(), 8)[0] for p in (PROPS / "models").rglob("*.mdl")}
    checksums = Counter(parse_vhv(d, where="x").checksum for d in found.values())
    matching = sum(n for c, n in checksums.items() if c in mdl.values())
    assert matching == 3 and sum(checksums.values()) - matching == 24


CONSISTENCY: list[tuple[str, str, int]] = [
    # map under ../shared, prefix, distinct models baked (= distinct checksums)
    ("maps/itemtest.bsp", "sp_", 52),
    ("maps/itemtest.bsp", "sp_hdr_", 52),
    ("maps/map_cannals_escape01.bsp", "sp_hdr_", 15),
    ("maps/multiplayertest01.bsp", "sp_hdr_", 1),
    ("props/maps/elc_servers.bsp", "sp_hdr_", 6),
]


@pytest.mark.parametrize(("name", "prefix", "models"), CONSISTENCY, ids=[f"{c[0]}-{c[1]}" for c in CONSISTENCY])
def test_one_checksum_and_layout_per_model(name: str, prefix: str, models: int) -> None:
    """Every file of props of one model carries one checksum and one mesh layout, and different
    models different checksums: the checksum identifies the model build the file was baked for."""
    from leafcube.bsp.staticprops import read_static_props_file

    path = SHARED_MAPS.parent / name
    found = _files(path, prefix)
    prop_models = read_static_props_file(path).props["propType"]
    by_model: dict[int, set[tuple[int, tuple[int, ...]]]] = {}
    for i, data in found.items():
        vhv = parse_vhv(data, where=f"{prefix}{i}.vhv")
        by_model.setdefault(int(prop_models[i]), set()).add((vhv.checksum, tuple(vhv.vertex_counts.tolist())))
    assert len(by_model) == models and all(len(v) == 1 for v in by_model.values())
    assert len({next(iter(v))[0] for v in by_model.values()}) == models
    if name.endswith("multiplayertest01.bsp"):
        assert by_model == {0: {(0x4A574900, (264,))}}
