"""Hostile sidecars for the Python reader (leafcube.sidecar.read): each refused at load with a
SidecarError naming the file and the field, before any large allocation, without reading outside
the sidecar folder and without blocking on odd files.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zstandard
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from designed_maps import build_rooms, write_map
from leafcube.build import build, build_in_memory
from leafcube.errors import SidecarError
from leafcube.reference.lookup import lookup
from leafcube.sidecar import BUFFER_NAME, BUFFER_NAME_ZSTD, MANIFEST_NAME
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.flatten import SidecarMetadata
from leafcube.sidecar.format import FORMAT
from leafcube.sidecar.manifest import BakedInfo, ModelFile, StaticPropsInfo
from leafcube.sidecar.read import MAX_BUFFER_BYTES, ZSTD_MAX_RATIO, read_sidecar
from leafcube.sidecar.write import encode_sidecar, write_sidecar
from props_maps import MODELS, designed_map, standard_props

pytestmark = pytest.mark.invalid_manifest  # these manifests break the schema on purpose


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("hostile-sidecars")
    bsp = write_map(root, build_rooms("indexed"))
    out = {"none": root / "plain", "zstd": root / "zstd"}
    build(bsp, out["none"])
    build(bsp, out["zstd"], compression="zstd")
    return out


@pytest.fixture(params=["none", "zstd"])
def sidecar(request: pytest.FixtureRequest, built: dict[str, Path], tmp_path: Path) -> Path:
    """A fresh copy of a good sidecar (uncompressed or zstd) to break."""
    folder = tmp_path / "sidecar"
    shutil.copytree(built[request.param], folder)
    return folder


def _manifest(folder: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((folder / MANIFEST_NAME).read_text())
    return data


def _write_manifest(folder: Path, data: dict[str, Any]) -> None:
    (folder / MANIFEST_NAME).write_text(json.dumps(data, indent=2))


def _edit(folder: Path, edit: Callable[[dict[str, Any]], None]) -> None:
    data = _manifest(folder)
    edit(data)
    _write_manifest(folder, data)


def _refused(folder: Path, *words: str, peak_limit: int = 4 << 20) -> str:
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(SidecarError) as info:
            read_sidecar(folder)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    message = str(info.value)
    assert str(folder) in message and "\n" not in message, message
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"
    assert peak < peak_limit, f"refusing allocated {peak} bytes: {message}"
    assert time.perf_counter() - start < 5
    return message


def test_the_fixture_reads(sidecar: Path) -> None:
    read_sidecar(sidecar)


@pytest.mark.parametrize(
    "uri",
    [
        "../arrays.bin",
        "sub/arrays.bin",
        "/etc/passwd",
        "..\\arrays.bin",
        "arrays\x00.bin",
        ".arrays.bin",
        "C:arrays.bin",
        "%2e%2e%2farrays.bin",
        "arrays.bin?x=1",
        " arrays.bin",
        "",
        "..",
        ".",
    ],
)
def test_buffer_uri_outside_the_folder_is_refused(sidecar: Path, uri: str) -> None:
    # A perfectly good buffer sits next to the folder: it must not be what gets read.
    real = _manifest(sidecar)["buffer"]["uri"]
    shutil.copy(sidecar / real, sidecar.parent / real)
    (sidecar / "sub").mkdir()
    shutil.copy(sidecar / real, sidecar / "sub" / real)
    _edit(sidecar, lambda d: d["buffer"].__setitem__("uri", uri))
    _refused(sidecar, "buffer.uri")


def _claim_counts(data: dict[str, Any], key: str, rows: int) -> None:
    """Set counts[key] to ``rows`` and make every array that depends on it agree, laid out in order
    (shapes from the declaration, as a writer that believes the counts would lay them out)."""
    data["counts"][key] = rows
    counts = FORMAT.symbols(data["counts"])
    offset = 0
    for name, info in data["arrays"].items():
        info["shape"] = list(FORMAT.array(name).dims(counts))
        info["count"] = int(np.prod(info["shape"], dtype=object))
        info["byteLength"] = info["count"] * np.dtype(info["dtype"]).itemsize
        offset += -offset % FORMAT.alignment
        info["byteOffset"] = offset
        offset += info["byteLength"]
    data["buffer"]["byteLength"] = offset
    if data["buffer"]["compression"] == "none":
        data["buffer"]["storedByteLength"] = offset


@pytest.mark.parametrize(
    ("key", "rows"),
    [("nodes", 2**31), ("planes", 2**40), ("samples", 10**7), ("leafs", 2**62), ("lights", 2**40),
     ("clusters", 2**33), ("visibleLights", 2**34), ("staticProps", 2**35), ("bakedMeshes", 2**33),
     ("bakedVertices", 2**34)],
)  # fmt: skip
def test_absurd_counts_are_refused_before_anything_is_read(sidecar: Path, key: str, rows: int) -> None:
    _edit(sidecar, lambda d: _claim_counts(d, key, rows))
    if key == "lights":  # over the declared maximum: refused with the counts, before the layout
        _refused(sidecar, "counts.lights", f"at most {next(c.maximum for c in FORMAT.counts if c.key == key)}")
    else:
        _refused(sidecar, "buffer.byteLength", f"over the {MAX_BUFFER_BYTES}-byte limit")


def test_every_count_is_tried() -> None:
    tried = {"nodes", "planes", "samples", "leafs", "lights", "clusters", "visibleLights"}
    tried |= {"staticProps", "bakedMeshes", "bakedVertices"}
    assert tried == {c.key for c in FORMAT.counts}


def test_absurd_counts_with_a_small_declared_buffer(sidecar: Path) -> None:
    def edit(d: dict[str, Any]) -> None:
        length = d["buffer"]["byteLength"]
        _claim_counts(d, "nodes", 2**31)
        d["buffer"]["byteLength"] = length
        if d["buffer"]["compression"] == "none":
            d["buffer"]["storedByteLength"] = length

    _edit(sidecar, edit)
    _refused(sidecar, "arrays.nodes")


def test_a_larger_limit_can_be_asked_for(sidecar: Path) -> None:
    with pytest.raises(SidecarError, match="over the 100-byte limit"):
        read_sidecar(sidecar, max_byte_length=100)
    read_sidecar(sidecar, max_byte_length=MAX_BUFFER_BYTES * 4)


def _replace_buffer(folder: Path, stored: bytes, **buffer: Any) -> None:
    """Put ``stored`` in as the buffer file, with consistent stored length and hash."""
    data = _manifest(folder)
    (folder / data["buffer"]["uri"]).write_bytes(stored)
    data["buffer"].update(storedByteLength=len(stored), storedSha256=hashlib.sha256(stored).hexdigest(), **buffer)
    _write_manifest(folder, data)


def _raw_frame(content: bytes, declared: int) -> bytes:
    """A zstd frame of raw blocks whose header claims ``declared`` content bytes (it may lie)."""
    out = bytearray(b"\x28\xb5\x2f\xfd\xe0") + declared.to_bytes(8, "little")  # single segment, 8-byte size
    block = 1 << 17
    for start in range(0, max(1, len(content)), block):
        piece = content[start : start + block]
        last = start + block >= len(content)
        out += ((len(piece) << 3) | last).to_bytes(3, "little") + piece
    return bytes(out)


@pytest.fixture
def plain_sidecar(built: dict[str, Path], tmp_path: Path) -> Path:
    folder = tmp_path / "plain"
    shutil.copytree(built["none"], folder)
    return folder


@pytest.fixture
def zstd_sidecar(built: dict[str, Path], tmp_path: Path) -> Path:
    folder = tmp_path / "zstd"
    shutil.copytree(built["zstd"], folder)
    return folder


def _decoded(folder: Path) -> bytes:
    return zstandard.ZstdDecompressor().decompress((folder / BUFFER_NAME_ZSTD).read_bytes())


def test_zstd_frame_claiming_a_terabyte(zstd_sidecar: Path) -> None:
    """python-zstandard sizes its output from the frame header, whatever max_output_size says."""
    _replace_buffer(zstd_sidecar, _raw_frame(b"", 2**40))
    _refused(zstd_sidecar, "zstd", "content size 1099511627776")


def test_zstd_bombs_for_a_small_buffer(zstd_sidecar: Path) -> None:
    """A real frame of zeros: refused by its lengths when large, by its header's content size when small."""
    large = zstandard.ZstdCompressor(write_content_size=True).compress(bytes(64 << 20))
    _replace_buffer(zstd_sidecar, large)
    _refused(zstd_sidecar, f"a {len(large)}-byte zstd frame cannot hold")
    small = zstandard.ZstdCompressor(write_content_size=True).compress(bytes(8 << 20))
    _replace_buffer(zstd_sidecar, small)
    _refused(zstd_sidecar, "zstd", f"content size {8 << 20}")


def test_zstd_frame_that_inflates_beyond_its_declared_size(zstd_sidecar: Path) -> None:
    raw = _decoded(zstd_sidecar)
    _replace_buffer(zstd_sidecar, _raw_frame(raw + bytes(100), len(raw)))
    _refused(zstd_sidecar, "bad zstd frame")


def test_zstd_frame_that_falls_short(zstd_sidecar: Path) -> None:
    raw = _decoded(zstd_sidecar)
    _replace_buffer(zstd_sidecar, _raw_frame(raw[:-16], len(raw)))
    _refused(zstd_sidecar, "bad zstd frame")


def test_zstd_frame_without_a_content_size(zstd_sidecar: Path) -> None:
    stored = zstandard.ZstdCompressor(write_content_size=False).compress(_decoded(zstd_sidecar))
    _replace_buffer(zstd_sidecar, stored)
    _refused(zstd_sidecar, "zstd", "no content size")


def test_not_a_zstd_frame(zstd_sidecar: Path) -> None:
    _replace_buffer(zstd_sidecar, b"PK\x03\x04" + bytes(200))
    _refused(zstd_sidecar, "bad zstd frame")


def test_zstd_lengths_no_frame_can_have(zstd_sidecar: Path) -> None:
    """No zstd frame inflates more than ZSTD_MAX_RATIO-fold, or stores much more than it holds."""
    _replace_buffer(zstd_sidecar, b"")
    _refused(zstd_sidecar, "a 0-byte zstd frame cannot hold")
    _replace_buffer(zstd_sidecar, bytes(4096))
    _refused(zstd_sidecar, "a 4096-byte zstd frame cannot hold")

    def huge(d: dict[str, Any]) -> None:
        _claim_counts(d, "samples", 10**6)  # 27 MB decoded: fine under the limit, not from 6 stored bytes
        d["buffer"]["storedByteLength"] = 6

    _replace_buffer(zstd_sidecar, _raw_frame(b"", 0)[:6])
    _edit(zstd_sidecar, huge)
    assert _manifest(zstd_sidecar)["buffer"]["byteLength"] > 6 * ZSTD_MAX_RATIO
    _refused(zstd_sidecar, "a 6-byte zstd frame cannot hold")


def test_uncompressed_lengths_that_disagree(plain_sidecar: Path) -> None:
    _edit(plain_sidecar, lambda d: d["buffer"].__setitem__("storedByteLength", d["buffer"]["byteLength"] - 16))
    _refused(plain_sidecar, "storedByteLength", "uncompressed")


def test_bytes_after_the_last_array(plain_sidecar: Path) -> None:
    """A declared buffer longer than the arrays need (plus padding) is not a sidecar of these counts."""
    raw = (plain_sidecar / BUFFER_NAME).read_bytes() + bytes(64)
    _replace_buffer(plain_sidecar, raw, byteLength=len(raw), sha256=hashlib.sha256(raw).hexdigest())
    _refused(plain_sidecar, "buffer.byteLength", "the arrays end at byte")


def test_overlapping_arrays(sidecar: Path) -> None:
    def edit(d: dict[str, Any]) -> None:
        d["arrays"]["leafAmbient"]["byteOffset"] = d["arrays"]["leafBounds"]["byteOffset"]

    _edit(sidecar, edit)
    message = _refused(sidecar, "overlaps arrays.")
    assert "leafAmbient" in message and "leafBounds" in message


@pytest.mark.parametrize("key", ["planes", "nodes", "leafs"])
def test_zero_counts(sidecar: Path, key: str) -> None:
    _edit(sidecar, lambda d: _claim_counts(d, key, 0))
    _refused(sidecar, f"counts.{key}")


def _retarget(folder: Path, make: Callable[[Path], None]) -> None:
    uri = _manifest(folder)["buffer"]["uri"]
    (folder / uri).unlink()
    make(folder / uri)


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda p: p.symlink_to("/dev/zero"), ("expected a regular file",)),
        (lambda p: os.mkfifo(p), ("expected a regular file",)),
        (lambda p: p.mkdir(), ("expected a regular file",)),
        (lambda p: p.symlink_to(p.parent / "nowhere"), ("cannot read",)),
    ],
    ids=["dev-zero", "fifo", "directory", "dangling-symlink"],
)
def test_odd_buffer_files_neither_block_nor_run_forever(
    sidecar: Path, make: Callable[[Path], None], words: tuple[str, ...]
) -> None:
    _retarget(sidecar, make)
    _refused(sidecar, *words)


# These two use tmp_path_factory: the suite's autouse schema check reads every manifest.json under tmp_path.
def test_a_fifo_manifest_does_not_block(tmp_path_factory: pytest.TempPathFactory) -> None:
    folder = tmp_path_factory.mktemp("fifo")
    os.mkfifo(folder / MANIFEST_NAME)
    _refused(folder, "manifest.json", "expected a regular file")
    (folder / MANIFEST_NAME).unlink()


def test_a_huge_manifest_is_not_read_whole(tmp_path_factory: pytest.TempPathFactory) -> None:
    folder = tmp_path_factory.mktemp("huge")
    with open(folder / MANIFEST_NAME, "wb") as stream:
        stream.truncate(1 << 32)  # a sparse 4 GiB file
    _refused(folder, "manifest.json", "not a leafcube manifest")
    (folder / MANIFEST_NAME).unlink()


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda d: d.__setitem__("formatVersion", "2.0"), ("formatVersion", "2.0")),
        (lambda d: d["counts"].__setitem__("nodes", 2**70), ("arrays.nodes.shape",)),
        (lambda d: d["counts"].__setitem__("nodes", -1), ("counts.nodes",)),
        (lambda d: d["arrays"]["nodes"].__setitem__("byteOffset", 2**64), ("arrays.nodes.byteOffset",)),
        (lambda d: d["arrays"]["nodes"].__setitem__("shape", [2**63, 3]), ("arrays.nodes.shape",)),
        (lambda d: d["buffer"].__setitem__("byteLength", 2**64), ("buffer.byteLength",)),
        (lambda d: d["buffer"].__setitem__("storedByteLength", 2**64), ("18446744073709551616",)),
    ],
    ids=["major-2", "counts-2**70", "negative-count", "offset-2**64", "shape-2**63", "length-2**64", "stored-2**64"],
)
def test_manifest_numbers_out_of_every_range(
    sidecar: Path, edit: Callable[[dict[str, Any]], None], words: tuple[str, ...]
) -> None:
    _edit(sidecar, edit)
    _refused(sidecar, *words)


# --------------------------------------------------------------------------------------------
# Mutation fuzz: any manifest field set to any odd value, any buffer bytes changed


def _leaf_paths(value: Any, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    if isinstance(value, dict):
        return [p for k, v in value.items() for p in _leaf_paths(v, (*prefix, k))]
    return [prefix]


ODD: list[Any] = [None, True, 0, -1, 1, 15, 16, 17, 2**31, 2**53, 2**64, 1.5, float("nan"), "", "x", [], {}, [1, 2]]
FUZZED = {"read": 0, "refused": 0}


@pytest.fixture(scope="module")
def fuzz_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("sidecar-fuzz")


@settings(max_examples=1200, derandomize=True, database=None, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_mutated_sidecars_read_or_raise_sidecar_error(
    data: st.DataObject, built: dict[str, Path], fuzz_root: Path
) -> None:
    source = built[data.draw(st.sampled_from(["none", "zstd"]))]
    folder = fuzz_root / "case"
    shutil.rmtree(folder, ignore_errors=True)
    shutil.copytree(source, folder)
    manifest = _manifest(folder)
    uri = manifest["buffer"]["uri"]
    for _ in range(data.draw(st.integers(0, 3))):
        path = data.draw(st.sampled_from(_leaf_paths(manifest)))
        target = manifest
        for key in path[:-1]:
            target = target[key]
        old = target[path[-1]]
        if isinstance(old, int) and not isinstance(old, bool) and data.draw(st.booleans()):
            target[path[-1]] = old + data.draw(st.integers(-40, 40))
        else:
            target[path[-1]] = data.draw(st.sampled_from(ODD))
    _write_manifest(folder, manifest)
    stored = bytearray((folder / uri).read_bytes())
    for at, value in data.draw(st.lists(st.tuples(st.integers(0, len(stored) - 1), st.integers(0, 255)), max_size=4)):
        stored[at] = value
    (folder / uri).write_bytes(bytes(stored[: data.draw(st.none() | st.integers(0, len(stored)))]))
    try:
        sidecar = read_sidecar(folder, verify_sha256=data.draw(st.booleans()))
    except SidecarError as exc:
        assert str(folder) in str(exc) and "\n" not in str(exc)
        FUZZED["refused"] += 1
        return
    FUZZED["read"] += 1
    points = np.array([[0.0, 0.0, 0.0], [np.nan, 1.0, 2.0], [np.inf, 0.0, 0.0], [100.0, -50.0, 20.0]])
    got = lookup(sidecar.arrays, points)
    assert not got.lit[1:3].any() and (got.leaf >= 0).all()


def test_mutated_sidecars_ran() -> None:
    if not any(FUZZED.values()):
        pytest.skip("run with the fuzz test")
    assert sum(FUZZED.values()) >= 1200 and FUZZED["read"] > 10 and FUZZED["refused"] > 500, FUZZED
    print(f"sidecar fuzz: {FUZZED}")


# --------------------------------------------------------------------------------------------
# Lying prop arrays (format 1.2): consistent lengths and hashes, indices that point elsewhere


@pytest.fixture(scope="module")
def props_base(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SidecarArrays]:
    """A designed map and its build with :func:`props_maps.standard_props`: six props (models 0 and 1,
    each lighting-origin source), props 1 and 4 baked with bakedMeshes rows 0..2 and 3, 4 meshes over 11
    colours."""
    root = tmp_path_factory.mktemp("hostile-props")
    bsp = designed_map(root)
    return bsp, standard_props(build_in_memory(bsp).arrays)


def _set(name: str, index: tuple[int, ...], value: int) -> Callable[[SidecarArrays], SidecarArrays]:
    def edit(arrays: SidecarArrays) -> SidecarArrays:
        changed = arrays[name].copy()
        changed[index] = value
        return arrays.replace(**{name: changed})

    return edit


def _rows(name: str, rows: dict[int, tuple[int, ...]]) -> Callable[[SidecarArrays], SidecarArrays]:
    def edit(arrays: SidecarArrays) -> SidecarArrays:
        changed = arrays[name].copy()
        for row, value in rows.items():
            changed[row, -len(value) :] = value
        return arrays.replace(**{name: changed})

    return edit


# (id, edit of standard_props' arrays, words the refusal must hold). propBaked of props 1 and 4 is (0, 3), (3, 1);
# bakedMeshes' colour ranges are (0, 3), (3, 2), (5, 2), (7, 4) of 11 colours.
LYING_PROPS: list[tuple[str, Callable[[SidecarArrays], SidecarArrays], tuple[str, ...]]] = [
    ("model-past-dictionary", _set("propInfo", (4, 0), 2),
     ("arrays.propInfo[4, 0]", "2-entry staticProps.models", "found 2")),
    ("model-negative", _set("propInfo", (0, 0), -1), ("arrays.propInfo[0, 0]", "found -1")),
    ("source-3", _set("propInfo", (2, 3), 3), ("arrays.propInfo[2, 3]", "lighting origin source", "found 3")),
    ("source-negative", _set("propInfo", (5, 3), -1), ("arrays.propInfo[5, 3]", "found -1")),
    ("baked-past-meshes", _rows("propBaked", {4: (3, 2)}),
     ("arrays.propBaked[4, 0:2]", "4 rows of bakedMeshes", "(3, 2)")),
    ("baked-negative-first", _rows("propBaked", {1: (-1, 2)}), ("arrays.propBaked[1, 0:2]", "(-1, 2)")),
    ("baked-negative-count", _rows("propBaked", {1: (0, -3)}), ("arrays.propBaked[1, 0:2]", "(0, -3)")),
    ("unbaked-with-a-first", _rows("propBaked", {0: (2, 0)}),
     ("arrays.propBaked[0, 0:2]", "expected (0, 0)", "(2, 0)")),
    ("baked-overlap", _rows("propBaked", {4: (2, 2)}), ("arrays.propBaked[4, 0:2]", "overlaps", "row 1's (0, 3)")),
    ("baked-out-of-order", _rows("propBaked", {1: (1, 3), 4: (0, 1)}),
     ("arrays.propBaked[4, 0:2]", "overlaps or comes before")),
    ("mesh-past-colors", _rows("bakedMeshes", {3: (7, 5)}),
     ("arrays.bakedMeshes[3, 1:3]", "11 rows of bakedColors", "(7, 5)")),
    ("mesh-negative-first", _rows("bakedMeshes", {0: (-3, 3)}), ("arrays.bakedMeshes[0, 1:3]", "(-3, 3)")),
    ("mesh-negative-count", _rows("bakedMeshes", {2: (5, -2)}), ("arrays.bakedMeshes[2, 1:3]", "(5, -2)")),
    ("mesh-overlap", _rows("bakedMeshes", {1: (2, 2)}), ("arrays.bakedMeshes[1, 1:3]", "overlaps", "row 0's (0, 3)")),
    ("mesh-out-of-order", _rows("bakedMeshes", {2: (0, 2), 3: (2, 4)}), ("arrays.bakedMeshes[2, 1:3]", "comes before")),
]  # fmt: skip


def _write_props(bsp: Path, arrays: SidecarArrays, folder: Path, compression: str = "none") -> None:
    """Write ``arrays`` as :func:`props_maps.props_sidecar` does, whatever they hold: its manifest counts
    each lighting-origin source (clipped to 0..2: a lying source must reach the reader) and baked prop."""
    m = build_in_memory(bsp).files.manifest
    sources = np.bincount(np.clip(arrays.propInfo[:, 3], 0, 2), minlength=3)
    info = StaticPropsInfo(
        lump_version=10,
        record_size=72,
        reason=None,
        models=MODELS,
        model_files=tuple(ModelFile(None, None, "not looked up") for _ in MODELS),
        origin_sources=(int(sources[0]), int(sources[1]), int(sources[2])),
        fallback="designed test sidecar",
        baked=BakedInfo(flavour=m.lighting.flavour, props=int(np.count_nonzero(arrays.propBaked[:, 1]))),
    )
    meta = SidecarMetadata(m.source, m.lighting, m.world_lights, m.light_styles, static_props=info)
    write_sidecar(encode_sidecar(arrays, meta, compression=compression), folder)


@pytest.mark.parametrize(("edit", "words"), [pytest.param(e, w, id=i) for i, e, w in LYING_PROPS])
def test_lying_prop_arrays_are_refused(
    props_base: tuple[Path, SidecarArrays],
    tmp_path: Path,
    edit: Callable[[SidecarArrays], SidecarArrays],
    words: tuple[str, ...],
) -> None:
    bsp, arrays = props_base
    for compression in ("none", "zstd"):
        folder = tmp_path / compression
        _write_props(bsp, edit(arrays), folder, compression)
        _refused(folder, *words)


def test_the_props_fixture_and_its_edge_cases_read(props_base: tuple[Path, SidecarArrays], tmp_path: Path) -> None:
    """What the checks must let through: the fixture itself, a baked mesh of no vertices, ranges with gaps
    between them, NaN origins (a lighting origin that is not a point is defined by the lookup spec)."""
    bsp, arrays = props_base
    fine = {
        "fixture": arrays,
        "empty-mesh": _rows("bakedMeshes", {2: (7, 0), 3: (7, 4)})(arrays),
        "gaps": _rows("propBaked", {1: (0, 2), 4: (3, 1)})(arrays),
        "nan-origins": arrays.replace(
            propOrigins=np.full_like(arrays.propOrigins, np.nan),
            propLightingOrigins=np.full_like(arrays.propLightingOrigins, np.inf),
        ),
    }
    for name, changed in fine.items():
        _write_props(bsp, changed, tmp_path / name)
        back = read_sidecar(tmp_path / name)
        assert back.arrays.propBaked.tobytes() == changed.propBaked.tobytes(), name


def _one_model_short(d: dict[str, Any]) -> None:
    d["staticProps"]["models"].pop()
    d["staticProps"]["modelFiles"].pop()


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda d: d["staticProps"].update(models=[], modelFiles=[]), ("arrays.propInfo[0, 0]", "0-entry", "found 0")),
        (_one_model_short,
         ("arrays.propInfo[1, 0]", "1-entry staticProps.models (0..0)", "found 1")),
        (lambda d: d["staticProps"]["lightingOriginSources"].update(stored=3, illumposition=1),
         ("staticProps.lightingOriginSources", "propInfo[:, 3] holds")),
        (lambda d: d["staticProps"]["baked"].update(props=5), ("staticProps.baked.props", "2 baked props", "says 5")),
    ],
    ids=["no-models", "one-model-short", "source-counts", "baked-count"],
)  # fmt: skip
def test_a_manifest_that_disagrees_with_the_prop_arrays(
    props_base: tuple[Path, SidecarArrays],
    tmp_path: Path,
    edit: Callable[[dict[str, Any]], None],
    words: tuple[str, ...],
) -> None:
    bsp, arrays = props_base
    _write_props(bsp, arrays, tmp_path / "sidecar")
    _edit(tmp_path / "sidecar", edit)
    _refused(tmp_path / "sidecar", *words)
