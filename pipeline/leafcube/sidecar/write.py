"""Encode sidecar arrays into ``manifest.json`` + one buffer, and write them atomically.

Output is deterministic: the same arrays, source and options give byte-identical files (no
timestamps; zstd single-threaded at a fixed level, with content size and checksum).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import zstandard

from leafcube import __version__
from leafcube.errors import LeafcubeError, SidecarError
from leafcube.sidecar import BUFFER_NAME, BUFFER_NAME_ZSTD, MANIFEST_NAME
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.flatten import SidecarMetadata
from leafcube.sidecar.manifest import ArrayInfo, BufferInfo, Manifest

DEFAULT_ZSTD_LEVEL: Final = 19


@dataclass(frozen=True)
class SidecarFiles:
    """The encoded sidecar: file name to bytes, plus the parsed manifest."""

    manifest: Manifest
    files: dict[str, bytes]

    @property
    def manifest_bytes(self) -> bytes:
        return self.files[MANIFEST_NAME]


def layout_buffer(arrays: SidecarArrays, version: str | None = None) -> tuple[bytes, dict[str, ArrayInfo]]:
    """The buffer of a ``version`` sidecar (default: the declaration's): its arrays in the declared
    order, little-endian, each at a multiple of the alignment, zero-filled gaps."""
    alignment = arrays.spec.alignment
    parts: list[bytes] = []
    infos: dict[str, ArrayInfo] = {}
    offset = 0
    for name, array in arrays.items(version):
        pad = -offset % alignment
        parts.append(b"\0" * pad)
        offset += pad
        data = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<")).tobytes()
        infos[name] = ArrayInfo(
            dtype=array.dtype.name,
            shape=tuple(int(n) for n in array.shape),
            count=int(array.size),
            byte_offset=offset,
            byte_length=len(data),
            sha256=hashlib.sha256(data).hexdigest(),
        )
        parts.append(data)
        offset += len(data)
    return b"".join(parts), infos


def sidecar_counts(arrays: SidecarArrays, version: str | None = None) -> dict[str, int]:
    """The manifest's ``counts`` of a ``version`` sidecar (default: the declaration's), by key."""
    return {c.key: arrays.counts[c.symbol] for c in arrays.spec.counts_of(version or arrays.spec.version)}


def encode_sidecar(
    arrays: SidecarArrays,
    metadata: SidecarMetadata,
    *,
    compression: str = "none",
    zstd_level: int = DEFAULT_ZSTD_LEVEL,
) -> SidecarFiles:
    """Encode arrays and their description as a sidecar of the declaration's version;
    ``compression`` is ``"none"`` or ``"zstd"``."""
    buffer, infos = layout_buffer(arrays)
    if compression == "zstd":
        compressor = zstandard.ZstdCompressor(level=zstd_level, write_content_size=True, write_checksum=True)
        stored = compressor.compress(buffer)
        uri = BUFFER_NAME_ZSTD
    elif compression == "none":
        stored, uri = buffer, BUFFER_NAME
    else:
        raise LeafcubeError(f"compression: expected 'none' or 'zstd', found {compression!r}")
    manifest = Manifest(
        format_version=arrays.spec.version,
        generator=f"leafcube {__version__}",
        source=metadata.source,
        lighting=metadata.lighting,
        counts=sidecar_counts(arrays),
        buffer=BufferInfo(
            uri=uri,
            compression=compression,
            byte_length=len(buffer),
            stored_byte_length=len(stored),
            sha256=hashlib.sha256(buffer).hexdigest(),
            stored_sha256=hashlib.sha256(stored).hexdigest(),
        ),
        arrays=infos,
        world_lights=metadata.world_lights,
        light_styles=metadata.light_styles,
    )
    files = {MANIFEST_NAME: manifest.to_json_bytes(arrays.spec), uri: stored}
    return SidecarFiles(manifest, files)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, owned by someone else
        return True
    return True


def sweep_stale_folders(target: Path) -> list[Path]:
    """Remove the temporary folders that killed builds of ``target`` left beside it.

    Folder names carry the writing process's id (``.NAME.tmp-PID-*``, ``.NAME.old-PID-*``); only
    those whose process is gone are removed, so a build running in parallel is never disturbed.
    Returns what was removed.
    """
    removed = []
    pattern = re.compile(rf"^\.{re.escape(target.name)}\.(?:tmp|old)-(\d+)-")
    with contextlib.suppress(OSError):
        for entry in target.parent.iterdir():
            match = pattern.match(entry.name)
            if match and entry.is_dir() and not entry.is_symlink() and not _pid_alive(int(match.group(1))):
                shutil.rmtree(entry, ignore_errors=True)
                removed.append(entry)
    return removed


def write_sidecar(files: SidecarFiles, out_dir: str | os.PathLike[str]) -> Path:
    """Write the sidecar to ``out_dir`` atomically.

    The files go to a fresh temporary folder beside ``out_dir``, which then replaces it by rename:
    a reader sees the earlier sidecar or the new one, never a mix, and a failure leaves the earlier
    one as it was. Parallel builds of different maps never share a temporary folder, and folders
    left by killed builds of this target are swept first (:func:`sweep_stale_folders`).
    """
    target = Path(out_dir)
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        if target.exists() and not target.is_dir():
            raise SidecarError(f"{target}: expected a sidecar folder, found a file")
        sweep_stale_folders(target)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-{os.getpid()}-", dir=parent))
    except OSError as exc:
        raise SidecarError(f"{target}: cannot create the output folder: {exc.strerror}") from None
    try:
        for name, data in files.files.items():
            with open(tmp / name, "wb") as stream:
                stream.write(data)
                stream.flush()
                os.fsync(stream.fileno())
        os.chmod(tmp, 0o755)
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-{os.getpid()}-", dir=parent))
            try:
                os.rename(target, old / target.name)
                try:
                    os.rename(tmp, target)
                except OSError:
                    os.rename(old / target.name, target)  # put the earlier sidecar back
                    raise
            except OSError:
                if not (old / target.name).exists():  # the earlier sidecar is not in it: drop it
                    with contextlib.suppress(OSError):
                        os.rmdir(old)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, target)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise SidecarError(f"{target}: writing the sidecar failed: {exc.strerror or exc}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target


def compare_sidecar(files: SidecarFiles, out_dir: str | os.PathLike[str]) -> list[str]:
    """What differs between ``files`` and the sidecar on disk (empty: byte-identical). Writes nothing."""
    target = Path(out_dir)
    if not target.is_dir():
        return [f"{target}: no sidecar there"]
    problems = []
    on_disk = sorted(p.name for p in target.iterdir())
    for extra in sorted(set(on_disk) - set(files.files)):
        problems.append(f"{target / extra}: not part of a fresh build")
    for name, data in files.files.items():
        path = target / name
        if not path.is_file():
            problems.append(f"{path}: missing")
        elif path.read_bytes() != data:
            problems.append(f"{path}: differs from a fresh build")
    return problems
