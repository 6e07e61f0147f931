"""Hostile BSP files beyond tests/bsp/test_header_errors.py: every cut at a header or lump boundary,
absurd directory entries, LZMA bombs and liars, degenerate trees, non-finite planes, and ambient
indexes that borrow badly, crowd a leaf or overflow 16 bits.

Each malformed file ends in a BspFormatError whose one-line message starts with the file name and
names the lump; through the CLI it is exit code 2 and one line on stderr. Some files are odd but
readable (overlapping lumps, more than 16 samples in a leaf, more than 65,535 samples): those build,
warn where the engine would silently misbehave, and give the lookups the engine would.
"""

from __future__ import annotations

import os
import struct
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from designed_maps import build_rooms, write_map
from leafcube.bsp import structs as s
from leafcube.bsp.lzma import MAX_INFLATED_SIZE, MIN_INFLATE_LIMIT, decompress_lump, inflate_limit
from leafcube.build import BuildResult, build_in_memory
from leafcube.cli import main
from leafcube.errors import BspFormatError
from leafcube.reference.lookup import lookup
from leafcube.sidecar.flatten import ambient_arrays
from leafcube.testing.builder import Lump, pack, valve_lzma_compress, write_bsp
from leafcube.testing.testmap import BuiltMap
from plain_reference import PlainBsp

NAME = "hostile.bsp"
# The lumps a build reads, in the order it reads them (auto flavour reads both sides).
READ_ORDER = (s.LUMP_PLANES, s.LUMP_NODES, s.LUMP_LEAFS, s.LUMP_MODELS, 51, 55, 52, 56)


def _entry_offset(index: int) -> int:
    return 8 + 16 * index


def _entry(data: bytes, index: int) -> tuple[int, int, int, int]:
    return struct.unpack_from("<4i", data, _entry_offset(index))


def _set_entry(data: bytes, index: int, field: int, value: int) -> bytes:
    out = bytearray(data)
    struct.pack_into("<i", out, _entry_offset(index) + 4 * field, value)
    return bytes(out)


def _with_lumps(built: BuiltMap, **changes: Any) -> bytes:
    lumps = dict(built.lumps)
    for key, lump in changes.items():
        lumps[int(key.removeprefix("l"))] = lump
    return write_bsp(lumps, version=built.version)


def _check_message(message: str, words: tuple[str, ...]) -> None:
    assert message.startswith(f"{NAME}: "), message
    assert "\n" not in message
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"


def _refused(
    tmp_path: Path, data: bytes, words: tuple[str, ...], capsys: pytest.CaptureFixture[str], flavour: str = "auto"
) -> str:
    """The file is refused with a BspFormatError naming it and ``words``, and the CLI says so in one line."""
    path = write_map(tmp_path, data, NAME)
    with pytest.raises(BspFormatError) as info:
        build_in_memory(path, flavour=flavour)  # type: ignore[arg-type]
    message = str(info.value)
    _check_message(message, words)
    out = tmp_path / "out"
    code = main(["build", str(path), "-o", str(out), "--flavour", flavour])
    captured = capsys.readouterr()
    assert code == 2, captured.err
    assert captured.err.splitlines() == [f"leafcube: {message}"]
    assert "Traceback" not in captured.err and not out.exists()
    return message


# --------------------------------------------------------------------------------------------
# Truncation at every boundary


def _boundaries(data: bytes) -> list[int]:
    cuts = {0, 1, 3, 4, 7, 8, 9, 24, 520, 1031, 1032, 1035, 1036, len(data) - 1}
    for index in range(s.HEADER_LUMPS):
        ofs, length, _, _ = _entry(data, index)
        if length:
            cuts |= {ofs, ofs + 1, ofs + length - 1, ofs + length}
    return sorted(c for c in cuts if 0 <= c < len(data))


def _first_cut_lump(data: bytes, cut: int) -> int | None:
    """The first lump a build reads that a file cut at ``cut`` bytes no longer holds."""
    for index in READ_ORDER:
        ofs, length, _, _ = _entry(data, index)
        if length and ofs + length > cut:
            return index
    return None


@pytest.mark.parametrize("compress", [False, True], ids=["plain", "lzma"])
def test_truncation_at_every_header_and_lump_boundary(compress: bool, tmp_path: Path) -> None:
    built = build_rooms("indexed", compress=compress)
    whole = build_in_memory(write_map(tmp_path, built, "whole.bsp"))
    cuts = _boundaries(built.data)
    assert len(cuts) > 40
    for cut in cuts:
        path = write_map(tmp_path, built.data[:cut], NAME)
        lump = _first_cut_lump(built.data, cut)
        if cut < s.HEADER_SIZE:
            with pytest.raises(BspFormatError) as info:
                build_in_memory(path)
            _check_message(str(info.value), ("truncated", f"{cut} bytes"))
        elif lump is not None:
            with pytest.raises(BspFormatError) as info:
                build_in_memory(path)
            _check_message(str(info.value), (s.lump_name(lump), f"file ends at {cut}", "truncated"))
        else:  # only lumps leafcube does not read are cut: the build is the same
            got = build_in_memory(path)
            for (name, a), (_, b) in zip(got.arrays.items(), whole.arrays.items(), strict=True):
                np.testing.assert_array_equal(a, b, err_msg=f"cut {cut}: {name}")


def test_odd_files_are_refused_without_blocking(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "fifo.bsp"
    os.mkfifo(fifo)  # opening it would wait for a writer forever
    zero = tmp_path / "zero.bsp"
    zero.symlink_to("/dev/zero")
    for path, words in ((fifo, "not a regular file"), (zero, "not a regular file")):
        with pytest.raises(BspFormatError, match=words):
            build_in_memory(path)
        assert main(["build", str(path), "-o", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err
        assert err.splitlines() == [f"leafcube: {path.name}: cannot open: {words}"]


# --------------------------------------------------------------------------------------------
# The lump directory


def _rooms() -> BuiltMap:
    return build_rooms("indexed")


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        (1, 2**31 - 1, ("lump 5 (nodes)", "expected 2147483647 bytes", "file ends")),
        (0, 2**31 - 1, ("lump 5 (nodes)", "offset 2147483647", "file ends")),
        (0, -(2**31), ("lump 5 (nodes)", "negative offset")),
        (1, -(2**31), ("lump 5 (nodes)", "negative")),
        (0, 0, ("lump 5 (nodes)", "overlaps the 1036-byte header")),
        (0, 1035, ("lump 5 (nodes)", "overlaps the 1036-byte header")),
    ],
    ids=["huge-length", "huge-offset", "negative-offset", "int-min-length", "offset-0", "offset-1035"],
)
def test_absurd_directory_entries(
    field: int, value: int, words: tuple[str, ...], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = _set_entry(_rooms().data, s.LUMP_NODES, field, value)
    tracemalloc.start()
    try:
        _refused(tmp_path, data, words, capsys)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 4 << 20, f"refusing the entry allocated {peak} bytes"


def test_a_2gb_lump_in_a_small_file_allocates_nothing_big(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Both ways of claiming 2 GB: a stored length, and an LZMA lump's declared size."""
    built = build_rooms("indexed", compress={s.LUMP_NODES})
    ofs, _, _, _ = _entry(built.data, s.LUMP_NODES)
    lying = bytearray(_set_entry(built.data, s.LUMP_NODES, 3, 2**31 - 1))
    struct.pack_into("<I", lying, ofs + 4, 2**31 - 1)  # the LZMA header agrees with the directory
    tracemalloc.start()
    try:
        message = _refused(tmp_path, bytes(lying), ("lump 5 (nodes)", "2147483647", "limit"), capsys)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert str(inflate_limit(len(lying))) in message
    assert peak < 4 << 20, f"refusing a 2 GB lump allocated {peak} bytes"


def test_lumps_may_overlap_each_other(tmp_path: Path) -> None:
    """Nothing forbids two lumps sharing bytes: a lump leafcube does not read, and two that it does."""
    built = _rooms()
    plain = build_in_memory(write_map(tmp_path, built, "plain.bsp"))
    ofs, length, _, _ = _entry(built.data, s.LUMP_PLANES)
    data = _set_entry(_set_entry(built.data, 40, 0, ofs), 40, 1, length)  # pakfile lump over the planes
    # And the HDR sample lump over the LDR one (both sides then hold the same samples).
    ldr_ofs, ldr_len, _, _ = _entry(data, 56)
    data = _set_entry(_set_entry(data, 55, 0, ldr_ofs), 55, 1, ldr_len)
    data = _set_entry(_set_entry(data, 51, 0, _entry(data, 52)[0]), 51, 1, _entry(data, 52)[1])
    got = build_in_memory(write_map(tmp_path, data, NAME))
    for name in ("planes", "nodes", "leafBounds"):
        np.testing.assert_array_equal(getattr(got.arrays, name), getattr(plain.arrays, name))
    ldr = build_in_memory(write_map(tmp_path, built, "ldr.bsp"), flavour="ldr")
    assert got.world.flavour == "hdr"
    np.testing.assert_array_equal(got.arrays.sampleColors, ldr.arrays.sampleColors)


# --------------------------------------------------------------------------------------------
# LZMA


@pytest.fixture(scope="module")
def bomb() -> tuple[bytes, int]:
    """A Valve-LZMA stream of the rooms map's nodes followed by 32 MiB of zeros (about 5 KB), and len(nodes)."""
    nodes = _rooms().lumps[s.LUMP_NODES].data
    return valve_lzma_compress(nodes + bytes(32 << 20)), len(nodes)


def _with_raw_lump(built: BuiltMap, index: int, blob: bytes, four_cc: int) -> bytes:
    """The map with lump ``index`` replaced by ``blob`` as stored, fourCC set as given."""
    lumps = dict(built.lumps)
    lumps[index] = Lump(b"\0" * len(blob))  # reserve the room, then put the bytes in
    data = bytearray(write_bsp(lumps, version=built.version))
    ofs, _, _, _ = _entry(bytes(data), index)
    data[ofs : ofs + len(blob)] = blob
    return _set_entry(bytes(data), index, 3, four_cc)


def test_inflate_limit_is_relative_to_the_file_size() -> None:
    assert inflate_limit(0) == MIN_INFLATE_LIMIT == 16 << 20
    assert inflate_limit(1 << 20) == 32 << 20  # a 1 MB file: 32 MiB a lump
    assert inflate_limit(4 << 20) == 128 << 20
    assert inflate_limit(1 << 40) == MAX_INFLATED_SIZE == 256 << 20
    # Real compressed lumps inflate about 20-fold at most (shack.360: 20.6), far inside the limit.
    assert inflate_limit(215040) >= 21 * 215040


def test_lzma_bomb_is_refused_before_decoding(
    bomb: tuple[bytes, int], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blob, _ = bomb
    actual = struct.unpack_from("<I", blob, 4)[0]
    assert actual > 32 << 20 and len(blob) < 16 << 10
    data = _with_raw_lump(_rooms(), s.LUMP_NODES, blob, actual)
    tracemalloc.start()
    try:
        _refused(tmp_path, data, ("lump 5 (nodes)", f"declares {actual} uncompressed bytes", "limit"), capsys)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 4 << 20


def test_lzma_stream_longer_than_declared_stops_at_the_declared_size(bomb: tuple[bytes, int], tmp_path: Path) -> None:
    """A header that says less than the stream holds: decoding stops there, as Valve's decoder does."""
    blob, nodes_length = bomb
    short = bytearray(blob)
    struct.pack_into("<I", short, 4, nodes_length)
    built = _rooms()
    path = write_map(tmp_path, _with_raw_lump(built, s.LUMP_NODES, bytes(short), nodes_length), NAME)
    tracemalloc.start()
    try:
        got = build_in_memory(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 << 20, f"decoding {nodes_length} declared bytes allocated {peak}"
    plain = build_in_memory(write_map(tmp_path, built, "plain.bsp"))
    np.testing.assert_array_equal(got.arrays.nodes, plain.arrays.nodes)


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda b: struct.pack_into("<I", b, 4, struct.unpack_from("<I", b, 4)[0] + 64), ("inflates to", "declares")),
        (lambda b: b.__setitem__(slice(20, 40), b"\xa5" * 20), ("LZMA",)),
        (lambda b: struct.pack_into("<I", b, 8, 0xFFFFFFFF), ("compressed bytes",)),
        (lambda b: b.__setitem__(12, 225), ("corrupt LZMA", "property byte 225")),
    ],
    ids=["declares-more-than-it-holds", "garbage-payload", "lzma-size-huge", "bad-properties"],
)
def test_lying_or_corrupt_lzma_headers(
    edit: Callable[[bytearray], None], words: tuple[str, ...], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    built = _rooms()
    blob = bytearray(valve_lzma_compress(built.lumps[s.LUMP_PLANES].data))
    edit(blob)
    data = _with_raw_lump(built, s.LUMP_PLANES, bytes(blob), struct.unpack_from("<I", blob, 4)[0])
    _refused(tmp_path, data, ("lump 1 (planes)", *words), capsys)


def test_a_huge_lzma_dictionary_is_clamped(tmp_path: Path) -> None:
    """A header asking for a 4 GiB dictionary decodes like the real one, without allocating it."""
    built = _rooms()
    blob = bytearray(valve_lzma_compress(built.lumps[s.LUMP_PLANES].data))
    struct.pack_into("<I", blob, 13, 0xFFFFFFFF)
    assert decompress_lump(bytes(blob), where="x") == built.lumps[s.LUMP_PLANES].data
    data = _with_raw_lump(built, s.LUMP_PLANES, bytes(blob), len(built.lumps[s.LUMP_PLANES].data))
    got = build_in_memory(write_map(tmp_path, data, NAME))
    plain = build_in_memory(write_map(tmp_path, built, "plain.bsp"))
    np.testing.assert_array_equal(got.arrays.planes, plain.arrays.planes)


def test_lzma_lump_inflating_to_a_bad_record_size(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    built = _rooms()
    nodes = built.lumps[s.LUMP_NODES].data + b"\x01\x02\x03"
    data = _with_lumps(built, l5=Lump(nodes, compress=True))
    _refused(tmp_path, data, ("lump 5 (nodes)", "multiple of 32", f"found {len(nodes)}"), capsys)


# --------------------------------------------------------------------------------------------
# The tree


def _nodes_edit(edit: Callable[[np.ndarray], None]) -> bytes:
    built = _rooms()
    nodes = built.nodes.copy()
    edit(nodes)
    return _with_lumps(built, l5=Lump(pack(nodes)))


def _planes_edit(edit: Callable[[np.ndarray], None]) -> bytes:
    built = _rooms()
    planes = built.planes.copy()
    edit(planes)
    return _with_lumps(built, l1=Lump(pack(planes)))


def _set_field(array: np.ndarray, row: int, field: str, value: Any, column: int | None = None) -> None:
    if column is None:
        array[field][row] = value
    else:
        array[field][row, column] = value


def _chain(depth: int) -> bytes:
    """A world tree that is one long chain of nodes (each front child a leaf, each back child the next node)."""
    built = _rooms()
    nodes = np.zeros(depth, dtype=s.DNODE_T)
    nodes["children"][:, 0] = -2  # leaf 1
    nodes["children"][:, 1] = np.arange(1, depth + 1)
    nodes["children"][-1, 1] = -3  # leaf 2
    return _with_lumps(built, l5=Lump(pack(nodes)))


def _set_head(value: int) -> bytes:
    built = _rooms()
    models = built.models.copy()
    models[0]["headnode"] = value
    return _with_lumps(built, l14=Lump(pack(models)))


TREE_CASES: list[tuple[str, Callable[[], bytes], tuple[str, ...]]] = [
    ("self-loop", lambda: _nodes_edit(lambda n: n[1]["children"].__setitem__(0, 1)), ("lump 5 (nodes)", "twice")),
    ("shared-subtree", lambda: _nodes_edit(lambda n: n[6]["children"].__setitem__(1, 2)), ("node 2", "twice")),
    ("negative-child-leaf", lambda: _nodes_edit(lambda n: n[0]["children"].__setitem__(1, -(2**31))), ("child leaf",)),
    ("plane-out-of-range", lambda: _nodes_edit(lambda n: _set_field(n, 3, "planenum", 10**6)), ("uses plane",)),
    ("negative-plane", lambda: _nodes_edit(lambda n: _set_field(n, 3, "planenum", -1)), ("uses plane -1",)),
    ("too-deep", lambda: _chain(1100), ("lump 5 (nodes)", "deeper than 1024")),
    ("negative-head-node", lambda: _set_head(-1), ("lump 14 (models)", "head node -1")),
    ("no-nodes", lambda: _with_lumps(_rooms(), l5=Lump(b"")), ("lump 5 (nodes)", "root node")),
    ("no-leafs", lambda: _with_lumps(_rooms(), l10=Lump(b"", 1)), ("lump 10 (leafs)", "at least one leaf")),
    ("nan-plane", lambda: _planes_edit(lambda p: _set_field(p, 0, "dist", np.nan)), ("lump 1", "NaN or infinite")),
    ("inf-normal", lambda: _planes_edit(lambda p: _set_field(p, 2, "normal", -np.inf, 1)), ("lump 1", "NaN")),
]


@pytest.mark.parametrize(("make", "words"), [c[1:] for c in TREE_CASES], ids=[c[0] for c in TREE_CASES])
def test_bad_trees(
    make: Callable[[], bytes], words: tuple[str, ...], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _refused(tmp_path, make(), words, capsys)


def test_a_deep_but_bounded_chain_builds_and_walks(tmp_path: Path) -> None:
    got = build_in_memory(write_map(tmp_path, _chain(1000), NAME))
    assert len(got.arrays.nodes) == 1000
    leaf = lookup(got.arrays, np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]])).leaf
    assert leaf.tolist() == [1, 2]  # every plane is 0 = 0 (d >= 0: front, leaf 1); NaN runs to the end


def test_non_finite_values_in_an_unused_plane_are_ignored(tmp_path: Path) -> None:
    built = _rooms()
    planes = built.planes.copy()
    planes[-1]["dist"] = np.nan  # the unused extra plane pair
    planes[-2]["normal"] = (np.inf, 0, 0)
    got = build_in_memory(write_map(tmp_path, _with_lumps(built, l1=Lump(pack(planes))), NAME))
    assert np.all(np.isfinite(got.arrays.planes))


# --------------------------------------------------------------------------------------------
# Ambient indexes


def _ldr_index(built: BuiltMap) -> np.ndarray:
    return np.frombuffer(built.lumps[52].data, dtype=s.DLEAF_AMBIENT_INDEX_T).copy()


def _with_ldr(built: BuiltMap, index: np.ndarray, samples: np.ndarray | None = None) -> bytes:
    changes: dict[str, Lump] = {"l52": Lump(pack(index))}
    if samples is not None:
        changes["l56"] = Lump(pack(samples), 1)
    return _with_lumps(built, **changes)


def _borrow(leaf: str, lender: int) -> bytes:
    built = _rooms()
    index = _ldr_index(built)
    index[built.names[leaf]] = (0, lender)
    return _with_ldr(built, index)


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda: _borrow("alcove", 999), ("lump 52/56 (ldr)", "leaf 8 borrows ambient light from leaf 999, of 11")),
        (lambda: _borrow("alcove", 65535), ("leaf 65535, of 11",)),
        (lambda: _borrow("alcove", 4), ("leaf 8 borrows", "leaf 4, which has no samples of its own")),
        (lambda: _borrow("alcove", 7), ("leaf 7, which has no samples",)),  # wall itself borrows
    ],
    ids=["out-of-range", "u16-max", "from-unlit-leaf", "from-borrowing-leaf"],
)
def test_bad_borrowing(
    make: Callable[[], bytes], words: tuple[str, ...], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _refused(tmp_path, make(), words, capsys, flavour="ldr")


def _random_samples(count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    samples = np.zeros(count, dtype=s.DLEAF_AMBIENT_LIGHTING_T)
    samples["cube"]["color"]["rgb"] = rng.integers(0, 256, size=(count, 6, 3))
    samples["cube"]["color"]["exponent"] = rng.integers(-10, -5, size=(count, 6))
    for axis in "xyz":
        samples[axis] = rng.integers(0, 256, size=count)
    return samples


def _points_in(built: BuiltMap, names: tuple[str, ...], per_leaf: int = 40) -> np.ndarray:
    rng = np.random.default_rng(7)
    parts = []
    for name in names:
        leaf = built.leaf(name)
        parts.append(rng.uniform(np.add(leaf.mins, 1), np.subtract(leaf.maxs, 1), size=(per_leaf, 3)))
    return np.concatenate(parts)


def _same_as_reference(path: Path, points: np.ndarray) -> None:
    got = lookup(build_in_memory(path, flavour="ldr").arrays, points)
    leaf, lit, cube = PlainBsp(path).lookup_many("ldr", points)
    np.testing.assert_array_equal(got.leaf, leaf)
    np.testing.assert_array_equal(got.lit, lit)
    np.testing.assert_array_equal(got.cube.reshape(-1, 18), cube)
    assert lit.all()


def _bsp_ranges(result: BuildResult) -> np.ndarray:
    """leafAmbient with every sample kept and the BSP's sample numbering (format 1.2's rows)."""
    return ambient_arrays(result.world, result.arrays.nodes[:, 1:].astype(np.int64), reachable_only=False)[0]


def test_more_than_16_samples_in_a_leaf_warns_and_uses_them_all(tmp_path: Path) -> None:
    built = _rooms()
    index = _ldr_index(built)
    old = np.frombuffer(built.lumps[56].data, dtype=s.DLEAF_AMBIENT_LIGHTING_T)
    extra = _random_samples(40, seed=1)
    north, west = built.names["north"], built.names["west"]
    index[north] = (17, len(old))
    index[west] = (23, len(old) + 17)
    path = write_map(tmp_path, _with_ldr(built, index, np.concatenate([old, extra])), NAME)
    result = build_in_memory(path, flavour="ldr")
    assert len(result.warnings) == 1
    warning = result.warnings[0]
    assert warning.startswith(f"{NAME}: lump 52/56 (ldr): 2 leaf(s) hold more than the 16 ambient samples")
    assert f"leaf {north}: 17" in warning and "using them all" in warning
    every = _bsp_ranges(result)  # format 1.3 renumbers the kept samples; the BSP's ranges are 1.2's
    assert every[north].tolist() == [north, len(old), 17]
    assert every[built.names["alcove"]].tolist() == [north, len(old), 17]  # borrows north
    _same_as_reference(path, _points_in(built, ("north", "west", "alcove", "wall")))
    code = main(["build", str(path), "-o", str(tmp_path / "out"), "--flavour", "ldr", "-q"])
    assert code == 0


def test_more_than_65535_samples_warns_and_uses_the_16_bit_firsts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """VRAD stores firstAmbientSample in 16 bits; past 65,535 samples it wraps, and the engine reads the
    wrapped value: the leaf is lit by other samples. leafcube warns and does the same."""
    built = _rooms()
    count = 70_000
    samples = _random_samples(count, seed=2)
    index = _ldr_index(built)
    names = built.names
    index[names["north"]] = (16, 0)
    index[names["upper"]] = (10, 65_530)  # stored as is: 65,530 fits
    index[names["lower"]] = (3, 65_540 & 0xFFFF)  # VRAD meant 65,540; the file says 4
    index[names["west"]] = (2, 100)
    path = write_map(tmp_path, _with_ldr(built, index, samples), NAME)
    result = build_in_memory(path, flavour="ldr")
    assert any(
        w.startswith(f"{NAME}: lump 52/56 (ldr): 70000 ambient samples overflow the 16-bit firstAmbientSample")
        for w in result.warnings
    ), result.warnings
    every = _bsp_ranges(result)
    assert every[names["lower"]].tolist() == [names["lower"], 4, 3]
    assert every[names["upper"]].tolist() == [names["upper"], 65_530, 10]
    _same_as_reference(path, _points_in(built, ("north", "upper", "lower", "west", "ne_corner"), per_leaf=20))
    assert main(["build", str(path), "-o", str(tmp_path / "out"), "--flavour", "ldr", "-q"]) == 0
    err = capsys.readouterr().err
    assert err.count("leafcube: warning: ") == 1 and "overflow" in err and "Traceback" not in err


def test_index_ranges_that_wrap_past_the_samples(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    built = _rooms()
    index = _ldr_index(built)
    index[built.names["west"]] = (0xFFFF, 0xFFFF)  # both fields at their 16-bit maximum
    words = ("lump 52/56", "leaf 6", "65535..131069", "run past")
    _refused(tmp_path, _with_ldr(built, index), words, capsys, flavour="ldr")


def test_index_with_more_entries_than_leaves(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    built = _rooms()
    more = np.concatenate([_ldr_index(built), np.zeros(5, dtype=s.DLEAF_AMBIENT_INDEX_T)])
    _refused(
        tmp_path, _with_ldr(built, more), ("lump 52 (leaf_ambient_index)", "one entry per leaf (11)", "16"), capsys
    )
