"""Read a sidecar directory back into arrays, checking everything before any lookup runs.

Order of checks, so that a hostile sidecar costs nothing before it is refused: the manifest (at most
``MAX_MANIFEST_BYTES``, format and version first), then the whole layout it declares
(:func:`check_layout`: its lengths against each other and against the arrays the counts imply, as
the declaration :data:`~leafcube.sidecar.format.FORMAT` gives them, at most ``MAX_BUFFER_BYTES``
decoded), then the stored file's size, and only then are bytes read, hashed, zstd-decoded (never
past the declared length) and the indices validated. The layout is checked once: the
:class:`Layout` it returns is what decoding takes.
"""

from __future__ import annotations

import hashlib
import itertools
import os
import stat
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import zstandard

from leafcube.errors import SidecarError
from leafcube.sidecar import MANIFEST_NAME
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.format import FORMAT, LIGHT_SKY, MAX_STYLE, ArraySpec, FormatSpec
from leafcube.sidecar.manifest import LIGHTING_ORIGIN_SOURCES, Manifest, StaticPropsInfo, parse_manifest_bytes

# A manifest is a few kilobytes; anything far larger is not one.
MAX_MANIFEST_BYTES: Final = 1 << 20
# The decoded buffer of a map within the engine's limits (65,536 planes, nodes and leafs, at most
# 16 ambient samples a leaf) is at most about 31 MiB; this refuses absurd counts before allocating.
MAX_BUFFER_BYTES: Final = 256 << 20
# A zstd block inflates to at most 128 KiB and an RLE block takes 4 bytes: no frame inflates further.
ZSTD_MAX_RATIO: Final = 1 << 15


@dataclass(frozen=True)
class Sidecar:
    """A loaded sidecar: the manifest, zero-copy array views, and the manifest's sha256."""

    path: Path
    manifest: Manifest
    arrays: SidecarArrays
    manifest_sha256: str

    @property
    def lit(self) -> bool:
        return self.manifest.lighting.has_ambient


@dataclass(frozen=True)
class ArrayPlace:
    """One checked array of a layout: its declaration, shape and byte offset in the decoded buffer."""

    spec: ArraySpec
    shape: tuple[int, ...]
    byte_offset: int


@dataclass(frozen=True)
class Layout:
    """A manifest whose buffer layout :func:`check_layout` has proven consistent: what
    :func:`decode_arrays` takes (the manifest is not checked again)."""

    manifest: Manifest
    spec: FormatSpec
    arrays: tuple[ArrayPlace, ...]

    @property
    def byte_length(self) -> int:
        return self.manifest.buffer.byte_length


def zstd_bound(size: int) -> int:
    """The most bytes zstd can take to store ``size`` bytes (ZSTD_COMPRESSBOUND, plus frame overhead)."""
    return size + (size >> 8) + 512


def check_layout(
    manifest: Manifest, where: str, *, max_byte_length: int = MAX_BUFFER_BYTES, spec: FormatSpec = FORMAT
) -> Layout:
    """Check everything the manifest says about the buffer against itself, before any byte is read.

    The buffer's decoded length is at most ``max_byte_length``, equals the stored length when
    uncompressed and is one a zstd frame of the stored length can hold; each array the declaration
    gives the manifest's version has the dtype, shape, element count and byte length its counts
    imply, starts at a multiple of the alignment inside the buffer and overlaps no other; and the
    buffer ends within one alignment of its last array (so the counts, not the declared length
    alone, decide how much is read and allocated). Arrays a newer minor version adds are ignored.
    """
    b = manifest.buffer
    if b.byte_length > max_byte_length:
        raise SidecarError(
            f"{where}: buffer.byteLength: {b.byte_length} bytes is over the {max_byte_length}-byte limit "
            "(no map within the engine's limits comes near it)"
        )
    if b.compression == "none" and b.stored_byte_length != b.byte_length:
        raise SidecarError(
            f"{where}: buffer.storedByteLength: the buffer is uncompressed, so expected byteLength "
            f"{b.byte_length}, found {b.stored_byte_length}"
        )
    if b.compression == "zstd" and not (
        b.byte_length <= ZSTD_MAX_RATIO * b.stored_byte_length and b.stored_byte_length <= zstd_bound(b.byte_length)
    ):
        raise SidecarError(
            f"{where}: buffer: a {b.stored_byte_length}-byte zstd frame cannot hold {b.byte_length} bytes"
        )
    counts = spec.symbols(manifest.counts)
    alignment = spec.alignment
    spans: list[tuple[int, int, str]] = []
    places: list[ArrayPlace] = []
    for array in spec.arrays_of(manifest.format_version):
        info = manifest.arrays.get(array.name)
        path = f"{where}: arrays.{array.name}"
        if info is None:
            raise SidecarError(f"{path}: missing")
        if info.dtype != array.dtype:
            raise SidecarError(f"{path}.dtype: expected {array.dtype}, found {info.dtype}")
        shape = array.dims(counts)
        if info.shape != shape:
            raise SidecarError(f"{path}.shape: expected {list(shape)} from the counts, found {list(info.shape)}")
        count = array.count(counts)
        itemsize = np.dtype(array.dtype).itemsize
        if info.count != count or info.byte_length != count * itemsize:
            raise SidecarError(
                f"{path}: expected {count} elements in {count * itemsize} bytes, "
                f"found count {info.count} in {info.byte_length} bytes"
            )
        if info.byte_offset % alignment or info.byte_offset + info.byte_length > b.byte_length:
            raise SidecarError(
                f"{path}.byteOffset: expected a multiple of {alignment} with the array inside the "
                f"{b.byte_length}-byte buffer, found {info.byte_offset} (+{info.byte_length})"
            )
        if info.byte_length:
            spans.append((info.byte_offset, info.byte_offset + info.byte_length, array.name))
        places.append(ArrayPlace(array, shape, info.byte_offset))
    spans.sort()
    for (_, end, first), (start, _, second) in itertools.pairwise(spans):
        if start < end:
            raise SidecarError(f"{where}: arrays.{second}: overlaps arrays.{first}")
    last = max((end for _, end, _ in spans), default=0)
    if b.byte_length > last + (-last % alignment):
        raise SidecarError(
            f"{where}: buffer.byteLength: the arrays end at byte {last}, so expected at most "
            f"{last + (-last % alignment)}, found {b.byte_length}"
        )
    return Layout(manifest, spec, tuple(places))


def decode_arrays(layout: Layout, buffer: bytes, where: str) -> SidecarArrays:
    """Zero-copy views of every array of a checked layout in the decoded buffer, indices validated."""
    if len(buffer) != layout.byte_length:
        raise SidecarError(f"{where}: expected a {layout.byte_length}-byte buffer, found {len(buffer)}")
    views = {
        p.spec.name: np.frombuffer(
            buffer, dtype=np.dtype(p.spec.dtype).newbyteorder("<"), count=int(np.prod(p.shape)), offset=p.byte_offset
        ).reshape(p.shape)
        for p in layout.arrays
    }
    arrays = SidecarArrays(layout.spec, **views)
    validate_indices(arrays, where)
    validate_prop_indices(arrays, layout.manifest.static_props, where)
    return arrays


def validate_indices(arrays: SidecarArrays, where: str) -> None:
    """Refuse arrays whose indices could send a lookup out of range or round in circles.

    Nodes are in pre-order, so every child node index is greater than its parent's: that alone
    proves the walk ends within the node count.
    """
    planes, nodes, leafs, samples = (
        len(arrays.planes),
        len(arrays.nodes),
        len(arrays.leafBounds),
        len(arrays.samplePositions),
    )
    if nodes == 0:
        raise SidecarError(f"{where}: arrays.nodes: expected at least the root node, found none")
    plane = arrays.nodes[:, 0].astype(np.int64)
    if np.any((plane < 0) | (plane >= planes)):
        raise SidecarError(f"{where}: arrays.nodes: a plane index is outside 0..{planes - 1}")
    children = arrays.nodes[:, 1:].astype(np.int64)
    parent = np.arange(nodes, dtype=np.int64)[:, None]
    is_node = children >= 0
    if np.any(is_node & ((children <= parent) | (children >= nodes))):
        raise SidecarError(f"{where}: arrays.nodes: a child node index is not after its parent within 0..{nodes - 1}")
    if np.any(~is_node & (-1 - children >= leafs)):
        raise SidecarError(f"{where}: arrays.nodes: a child leaf index is outside 0..{leafs - 1}")
    ambient = arrays.leafAmbient.astype(np.int64)
    src, first, count = ambient[:, 0], ambient[:, 1], ambient[:, 2]
    unlit_ok = (src == -1) & (first == 0) & (count == 0)
    lit_ok = (src >= 0) & (src < leafs) & (first >= 0) & (count > 0) & (first + count <= samples)
    if not np.all(unlit_ok | lit_ok):
        bad = int(np.flatnonzero(~(unlit_ok | lit_ok))[0])
        raise SidecarError(
            f"{where}: arrays.leafAmbient: leaf {bad} has (source {src[bad]}, first {first[bad]}, "
            f"count {count[bad]}), expected (-1, 0, 0) or a source leaf and a range within {samples} samples"
        )
    if not np.all(np.isfinite(arrays.planes)):
        raise SidecarError(f"{where}: arrays.planes: NaN or infinite values")
    validate_light_indices(arrays, where)


def validate_light_indices(arrays: SidecarArrays, where: str) -> None:
    """The 1.1 arrays: light types 0..3, styles 0..63, finite parameters, list ranges inside
    visibleLights and light indices inside the lights (empty, so trivially right, in a 1.0 sidecar)."""
    kind, style = arrays.lightInfo[:, 0], arrays.lightInfo[:, 1]
    if np.any((kind < 0) | (kind > LIGHT_SKY)):
        raise SidecarError(f"{where}: arrays.lightInfo: a light type is outside 0..{LIGHT_SKY}")
    if np.any((style < 0) | (style > MAX_STYLE)):
        raise SidecarError(f"{where}: arrays.lightInfo: a light style is outside 0..{MAX_STYLE}")
    if not np.all(np.isfinite(arrays.lightParams)):
        raise SidecarError(f"{where}: arrays.lightParams: NaN or infinite values")
    ranges = arrays.clusterLights.astype(np.int64)
    total = len(arrays.visibleLights)
    if np.any((ranges[:, 0] < 0) | (ranges[:, 1] < 0) | (ranges[:, 0] + ranges[:, 1] > total)):
        raise SidecarError(f"{where}: arrays.clusterLights: a (first, count) range runs outside 0..{total}")
    if np.any(arrays.visibleLights >= len(arrays.lightInfo)):
        raise SidecarError(f"{where}: arrays.visibleLights: a light index is outside 0..{len(arrays.lightInfo) - 1}")
    # Strictly ascending within each list (as the clients require): a list then holds each light once.
    lights = arrays.visibleLights.astype(np.int64)
    rising = np.diff(lights) > 0
    for first, count in ranges[ranges[:, 1] > 1].tolist():
        if not rising[first : first + count - 1].all():
            raise SidecarError(
                f"{where}: arrays.visibleLights: the list at {first} (+{count}) is not strictly ascending"
            )


def validate_prop_indices(arrays: SidecarArrays, info: StaticPropsInfo, where: str) -> None:
    """The 1.2 prop arrays (no rows, so trivially right, before 1.2): every index a consumer follows.

    ``propInfo`` model indices inside ``staticProps.models`` and lighting-origin sources 0..2;
    ``propBaked`` (0, 0) for a prop that is not baked, else a range inside ``bakedMeshes``, the
    baked props' ranges disjoint and ascending in prop order (as the writer lays them out);
    ``bakedMeshes`` colour ranges inside ``bakedColors``, disjoint and ascending; and the manifest's
    per-source and baked counts those of the arrays. Each refusal names the array and the first bad
    row. Origins and angles may be NaN or infinite (as the map stores them; a lighting origin that is
    not a point is defined by the lookup spec), and skins, flags and LODs are not indices: none is
    checked.
    """
    if not any(a.name == "propInfo" for a in arrays.spec.arrays):
        return  # a declaration before 1.2 (a test of the declaration itself): no prop arrays to check
    info_rows = arrays.propInfo.astype(np.int64)
    models, source = info_rows[:, 0], info_rows[:, 3]
    _first_bad(
        (models < 0) | (models >= len(info.models)),
        lambda i: (
            f"{where}: arrays.propInfo[{i}, 0]: expected a model index into the {len(info.models)}-entry "
            f"staticProps.models{f' (0..{len(info.models) - 1})' if info.models else ''}, found {models[i]}"
        ),
    )
    _first_bad(
        (source < 0) | (source >= len(LIGHTING_ORIGIN_SOURCES)),
        lambda i: (
            f"{where}: arrays.propInfo[{i}, 3]: expected a lighting origin source 0 (stored), "
            f"1 (illumposition) or 2 (fallback), found {source[i]}"
        ),
    )
    _check_ranges(arrays.propBaked.astype(np.int64), len(arrays.bakedMeshes), "propBaked", "bakedMeshes", where)
    meshes = arrays.bakedMeshes.astype(np.int64)[:, 1:]
    _check_ranges(meshes, len(arrays.bakedColors), "bakedMeshes", "bakedColors", where, column=1, empty_ok=True)
    found = tuple(int(n) for n in np.bincount(source, minlength=len(LIGHTING_ORIGIN_SOURCES)))
    if found != info.origin_sources:
        stated = dict(zip(LIGHTING_ORIGIN_SOURCES, info.origin_sources, strict=True))
        raise SidecarError(
            f"{where}: staticProps.lightingOriginSources: propInfo[:, 3] holds "
            f"{dict(zip(LIGHTING_ORIGIN_SOURCES, found, strict=True))}, the manifest says {stated}"
        )
    baked = int(np.count_nonzero(arrays.propBaked[:, 1]))
    if baked != info.baked.props:
        raise SidecarError(
            f"{where}: staticProps.baked.props: propBaked has {baked} baked props, the manifest says {info.baked.props}"
        )


def _first_bad(bad: np.ndarray, message: Callable[[int], str]) -> None:
    """Raise ``message(row)`` for the first True row of ``bad``."""
    rows = np.flatnonzero(bad)
    if rows.size:
        raise SidecarError(message(int(rows[0])))


def _check_ranges(
    ranges: np.ndarray, total: int, name: str, target: str, where: str, *, column: int = 0, empty_ok: bool = False
) -> None:
    """``ranges`` int64 [n, 2] (first, count) into ``total`` rows of ``target``: each inside, and the
    non-empty ones disjoint and ascending. An empty range must be (0, 0) unless ``empty_ok`` (a
    baked mesh may hold no vertices where it lies; a prop that is not baked is (0, 0))."""
    first, count = ranges[:, 0], ranges[:, 1]
    used = count > 0
    inside = (first >= 0) & (count >= 0) & (first + count <= total)
    empty = (count == 0) & ((first >= 0) & (first <= total) if empty_ok else (first == 0))
    _first_bad(
        ~(empty | (used & inside)),
        lambda i: (
            f"{where}: arrays.{name}[{i}, {column}:{column + 2}]: expected (0, 0) or a (first, count) range "
            f"within the {total} rows of {target}, found ({first[i]}, {count[i]})"
        ),
    )
    rows = np.flatnonzero(used)
    ends = first[rows] + count[rows]
    behind = np.flatnonzero(first[rows[1:]] < ends[:-1])
    if behind.size:
        i, before = int(rows[behind[0] + 1]), int(rows[behind[0]])
        raise SidecarError(
            f"{where}: arrays.{name}[{i}, {column}:{column + 2}]: ({first[i]}, {count[i]}) overlaps or comes "
            f"before row {before}'s ({first[before]}, {count[before]}) in {target}: expected disjoint, ascending ranges"
        )


def _regular_file(path: Path) -> os.stat_result:
    """``stat`` of ``path``, which must be a regular file (opening a FIFO would block, a device never end)."""
    try:
        info = os.stat(path)
    except OSError as exc:
        raise SidecarError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(info.st_mode):
        raise SidecarError(f"{path}: expected a regular file")
    return info


def _read_stored(path: Path, size: int) -> bytes:
    """Exactly ``size`` bytes of the regular file at ``path`` (never more, whatever the file is)."""
    found = _regular_file(path).st_size
    if found != size:
        raise SidecarError(f"{path}: expected {size} bytes as stored, found {found}")
    try:
        with open(path, "rb") as stream:
            info = os.fstat(stream.fileno())
            if not stat.S_ISREG(info.st_mode):
                raise SidecarError(f"{path}: expected a regular file")
            if info.st_size != size:
                raise SidecarError(f"{path}: expected {size} bytes as stored, found {info.st_size}")
            data = stream.read(size + 1)
    except OSError as exc:
        raise SidecarError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(data) != size:
        raise SidecarError(f"{path}: expected {size} bytes as stored, read {len(data)}")
    return data


def read_sidecar(
    path: str | os.PathLike[str],
    *,
    verify_sha256: bool = True,
    max_byte_length: int = MAX_BUFFER_BYTES,
    spec: FormatSpec = FORMAT,
) -> Sidecar:
    """Load and check the sidecar in directory ``path``.

    ``max_byte_length`` bounds the decoded buffer (and so everything the reader allocates); ``spec``
    is the declaration to read by (another one only in tests of the declaration itself).
    """
    folder = Path(path)
    manifest_path = folder / MANIFEST_NAME
    _regular_file(manifest_path)
    try:
        with open(manifest_path, "rb") as stream:
            manifest_bytes = stream.read(MAX_MANIFEST_BYTES + 1)
    except OSError as exc:
        raise SidecarError(f"{manifest_path}: cannot read: {exc.strerror}") from None
    if len(manifest_bytes) > MAX_MANIFEST_BYTES:
        raise SidecarError(f"{manifest_path}: over {MAX_MANIFEST_BYTES} bytes: not a leafcube manifest")
    manifest = parse_manifest_bytes(manifest_bytes, str(manifest_path), spec)
    layout = check_layout(manifest, str(manifest_path), max_byte_length=max_byte_length, spec=spec)
    buffer_path = folder / manifest.buffer.uri
    stored = _read_stored(buffer_path, manifest.buffer.stored_byte_length)
    if verify_sha256 and hashlib.sha256(stored).hexdigest() != manifest.buffer.stored_sha256:
        raise SidecarError(f"{buffer_path}: sha256 differs from manifest buffer.storedSha256")
    if manifest.buffer.compression == "zstd":
        buffer = inflate_zstd(stored, manifest.buffer.byte_length, buffer_path)
    else:
        buffer = stored
    if verify_sha256 and hashlib.sha256(buffer).hexdigest() != manifest.buffer.sha256:
        raise SidecarError(f"{buffer_path}: decoded sha256 differs from manifest buffer.sha256")
    arrays = decode_arrays(layout, buffer, str(buffer_path))
    return Sidecar(folder, manifest, arrays, hashlib.sha256(manifest_bytes).hexdigest())


def inflate_zstd(stored: bytes, byte_length: int, where: Path) -> bytes:
    """Decode one zstd frame that must say, in its header, that it holds exactly ``byte_length`` bytes.

    The header is checked first: python-zstandard sizes its output from the frame's content size,
    whatever ``max_output_size`` says, so a frame claiming a terabyte must be refused before decoding.
    """
    try:
        content_size = zstandard.frame_content_size(stored)
    except zstandard.ZstdError:
        raise SidecarError(f"{where}: bad zstd frame: expected a zstd frame header") from None
    if content_size != byte_length:
        found = "no content size" if content_size == -1 else f"content size {content_size}"
        raise SidecarError(f"{where}: bad zstd frame: expected content size {byte_length} in its header, found {found}")
    try:
        buffer: bytes = zstandard.ZstdDecompressor().decompress(stored, max_output_size=byte_length)
    except zstandard.ZstdError as exc:
        raise SidecarError(f"{where}: bad zstd frame: {exc}") from None
    return buffer
