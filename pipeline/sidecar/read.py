"""Read a sidecar directory back into arrays, checking everything before any lookup runs."""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zstandard

from pipeline.errors import SidecarError
from pipeline.sidecar import ALIGNMENT, MANIFEST_NAME
from pipeline.sidecar.flatten import ARRAY_DTYPES, SidecarArrays
from pipeline.sidecar.manifest import Manifest, parse_manifest_bytes

# A manifest is a few kilobytes; anything far larger is not one.
MAX_MANIFEST_BYTES = 1 << 20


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


def _expected_shape(name: str, counts: dict[str, int]) -> tuple[int, ...]:
    rows = {
        "planes": counts["planes"],
        "nodes": counts["nodes"],
        "leafBounds": counts["leafs"],
        "leafAmbient": counts["leafs"],
        "samplePositions": counts["samples"],
        "sampleColors": counts["samples"],
        "sampleExponents": counts["samples"],
    }[name]
    tail = {"sampleColors": (6, 3)}.get(name, (ARRAY_DTYPES[name][1],))
    return (rows, *tail)


def decode_arrays(manifest: Manifest, buffer: bytes, where: str) -> SidecarArrays:
    """Views of every array in the decoded buffer, after checking each against the manifest."""
    if len(buffer) != manifest.buffer.byte_length:
        raise SidecarError(
            f"{where}: expected a {manifest.buffer.byte_length}-byte buffer, found {len(buffer)}"
        )
    views: dict[str, np.ndarray] = {}
    for name, (dtype_name, _) in ARRAY_DTYPES.items():
        info = manifest.arrays.get(name)
        path = f"{where}: arrays.{name}"
        if info is None:
            raise SidecarError(f"{path}: missing")
        dtype = np.dtype(dtype_name).newbyteorder("<")
        shape = _expected_shape(name, manifest.counts)
        if info.dtype != dtype_name:
            raise SidecarError(f"{path}.dtype: expected {dtype_name}, found {info.dtype}")
        if info.shape != shape:
            raise SidecarError(
                f"{path}.shape: expected {list(shape)} from the counts, found {list(info.shape)}"
            )
        count = int(np.prod(shape))
        if info.count != count or info.byte_length != count * dtype.itemsize:
            raise SidecarError(
                f"{path}: expected {count} elements in {count * dtype.itemsize} bytes, "
                f"found count {info.count} in {info.byte_length} bytes"
            )
        if info.byte_offset % ALIGNMENT or info.byte_offset + info.byte_length > len(buffer):
            raise SidecarError(
                f"{path}.byteOffset: expected a multiple of {ALIGNMENT} with the array inside the "
                f"{len(buffer)}-byte buffer, found {info.byte_offset} (+{info.byte_length})"
            )
        views[name] = np.frombuffer(buffer, dtype=dtype, count=count, offset=info.byte_offset).reshape(shape)
    arrays = SidecarArrays(**views)
    validate_indices(arrays, where)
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
        raise SidecarError(
            f"{where}: arrays.nodes: a child node index is not after its parent within 0..{nodes - 1}"
        )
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


def read_sidecar(path: str | os.PathLike[str], *, verify_sha256: bool = True) -> Sidecar:
    """Load and check the sidecar in directory ``path``."""
    folder = Path(path)
    manifest_path = folder / MANIFEST_NAME
    try:
        with open(manifest_path, "rb") as stream:
            manifest_bytes = stream.read(MAX_MANIFEST_BYTES + 1)
    except OSError as exc:
        raise SidecarError(f"{manifest_path}: cannot read: {exc.strerror}") from None
    if len(manifest_bytes) > MAX_MANIFEST_BYTES:
        raise SidecarError(f"{manifest_path}: over {MAX_MANIFEST_BYTES} bytes: not a leafcube manifest")
    manifest = parse_manifest_bytes(manifest_bytes, str(manifest_path))
    buffer_path = folder / manifest.buffer.uri
    try:
        size = buffer_path.stat().st_size
        if size != manifest.buffer.stored_byte_length:
            raise SidecarError(
                f"{buffer_path}: expected {manifest.buffer.stored_byte_length} bytes as stored, found {size}"
            )
        stored = buffer_path.read_bytes()
    except OSError as exc:
        raise SidecarError(f"{buffer_path}: cannot read: {exc.strerror}") from None
    if verify_sha256 and hashlib.sha256(stored).hexdigest() != manifest.buffer.stored_sha256:
        raise SidecarError(f"{buffer_path}: sha256 differs from manifest buffer.storedSha256")
    if manifest.buffer.compression == "zstd":
        try:
            buffer = zstandard.ZstdDecompressor().decompress(
                stored, max_output_size=manifest.buffer.byte_length
            )
        except zstandard.ZstdError as exc:
            raise SidecarError(f"{buffer_path}: bad zstd frame: {exc}") from None
    else:
        buffer = stored
    if verify_sha256 and hashlib.sha256(buffer).hexdigest() != manifest.buffer.sha256:
        raise SidecarError(f"{buffer_path}: decoded sha256 differs from manifest buffer.sha256")
    arrays = decode_arrays(manifest, buffer, str(buffer_path))
    return Sidecar(folder, manifest, arrays, hashlib.sha256(manifest_bytes).hexdigest())
