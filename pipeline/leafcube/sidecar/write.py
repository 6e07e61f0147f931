"""Encode sidecar arrays into ``manifest.json`` + one buffer, and write them atomically.

Output is deterministic: the same arrays, source and options give byte-identical files (no
timestamps; zstd single-threaded at a fixed level, with content size and checksum).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import json
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Final

import numpy as np

from leafcube import __version__
from leafcube.errors import LeafcubeError, SidecarError
from leafcube.sidecar import BUFFER_NAME, BUFFER_NAME_ZSTD, FORMAT_NAME, MANIFEST_NAME
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.flatten import SidecarMetadata
from leafcube.sidecar.manifest import ArrayInfo, BufferInfo, Manifest

# zstandard (and the reader, which imports it) are imported where a zstd buffer is made or read: an
# uncompressed build, the default, starts ~15 ms sooner without them.

DEFAULT_ZSTD_LEVEL: Final = 19
ZSTD_MIN_LEVEL: Final = -(1 << 17)  # zstd's ZSTD_minCLevel()


@dataclass(frozen=True)
class SidecarFiles:
    """The encoded sidecar: file name to bytes, plus the parsed manifest."""

    manifest: Manifest
    files: dict[str, bytes]

    @property
    def manifest_bytes(self) -> bytes:
        return self.files[MANIFEST_NAME]


@functools.cache
def _dtype_name(dtype: np.dtype) -> str:
    """``dtype.name``, which numpy computes in Python at every access (~10 us): a build asks it of ~25 arrays."""
    return dtype.name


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
            dtype=_dtype_name(array.dtype),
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
        import zstandard

        if not ZSTD_MIN_LEVEL <= zstd_level <= zstandard.MAX_COMPRESSION_LEVEL:
            raise LeafcubeError(
                f"zstd level: expected {ZSTD_MIN_LEVEL}..{zstandard.MAX_COMPRESSION_LEVEL} "
                f"(default {DEFAULT_ZSTD_LEVEL}; negative levels are faster), found {zstd_level}"
            )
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
        static_props=metadata.static_props,
        lighting_origins=metadata.lighting_origins,
    )
    files = {MANIFEST_NAME: manifest.to_json_bytes(arrays.spec), uri: stored}
    return SidecarFiles(manifest, files)


# What a sidecar folder may hold; a folder holding anything else is never replaced.
SIDECAR_FILE_NAMES: Final = frozenset({MANIFEST_NAME, BUFFER_NAME, BUFFER_NAME_ZSTD})
# tempfile.mkdtemp's random part is 8 characters of this alphabet (its _RandomNameSequence).
_TEMP_SUFFIX = r"[a-z0-9_]+"
_MAX_LISTED = 4


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, owned by someone else
        return True
    except (OverflowError, ValueError):  # not a pid this system can have
        return False
    return True


def _listing(names: list[str]) -> str:
    shown = ", ".join(sorted(names)[:_MAX_LISTED])
    return shown + (f" and {len(names) - _MAX_LISTED} more" if len(names) > _MAX_LISTED else "")


def _manifest_format(path: Path) -> object:
    """The ``format`` a manifest file declares (None when it is not a readable JSON object)."""
    try:
        with open(path, "rb") as stream:
            data = stream.read(1 << 20)
        value = json.loads(data)
    except (OSError, ValueError):
        return None
    return value.get("format") if isinstance(value, dict) else None


def _only_sidecar_files(folder: Path) -> tuple[list[str], list[str]]:
    """(sidecar files, anything else) in ``folder``; a sidecar file must be a regular file."""
    ours, others = [], []
    with os.scandir(folder) as entries:
        for entry in entries:
            if entry.name in SIDECAR_FILE_NAMES and entry.is_file(follow_symlinks=False):
                ours.append(entry.name)
            else:
                others.append(entry.name + ("/" if entry.is_dir(follow_symlinks=False) else ""))
    return ours, others


def is_sidecar_folder(folder: str | os.PathLike[str]) -> bool:
    """Whether ``folder`` is a real folder (not a symlink) holding a leafcube sidecar and nothing
    else: a ``manifest.json`` whose ``format`` is ``leafcube.sidecar``, and at most the buffer files."""
    path = Path(folder)
    if path.is_symlink() or not path.is_dir():
        return False
    try:
        ours, others = _only_sidecar_files(path)
    except OSError:
        return False
    return not others and MANIFEST_NAME in ours and _manifest_format(path / MANIFEST_NAME) == FORMAT_NAME


def check_output_file(path: str | os.PathLike[str], *, command: str, kind: str, ours: Callable[[Path], bool]) -> Path:
    """Where ``command`` writes one file (``-o``): ``path`` as a Path; touches nothing.

    Refused with a :class:`LeafcubeError` naming the file: a folder, and an existing file that ``ours``
    does not take for one of the ``kind`` files the command writes (an earlier run's): a command
    replaces only what it wrote, never a file of the user's that happens to have the name."""
    target = Path(path)
    if target.is_dir():
        raise LeafcubeError(f"{command}: {target} is a folder; expected the name of the file to write ({kind})")
    if target.exists():
        try:
            recognised = ours(target)
        except (OSError, ValueError):
            recognised = False
        if not recognised:
            raise LeafcubeError(f"{command}: {target} exists and is not {kind}; left as it is")
    return target


def npz_holding(keys: tuple[str, ...]) -> Callable[[Path], bool]:
    """For :func:`check_output_file`: whether a file is an ``.npz`` (a zip) holding every one of ``keys``."""

    def check(path: Path) -> bool:
        import zipfile

        if not zipfile.is_zipfile(path):
            return False
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
        return all(f"{key}.npy" in names for key in keys)

    return check


def check_output_folder(out_dir: str | os.PathLike[str]) -> Path:
    """Raise :class:`SidecarError` unless a sidecar may be written to ``out_dir``; touches nothing.

    leafcube replaces only what it may: a folder that does not exist yet (its parent an existing or
    creatable folder that can be written), an empty folder, or a leafcube sidecar (see
    :func:`is_sidecar_folder`). It refuses a file, a symlink, a mount point, the current folder or
    one of its parents, and a folder holding anything else, naming what is there.
    """
    target = Path(out_dir)
    if target.name in ("", ".", ".."):
        raise SidecarError(
            f"{target}: the output must name a sidecar folder of its own (e.g. {target / 'sidecar'}), "
            "not the current folder or a parent of it"
        )
    try:
        st: os.stat_result | None = os.lstat(target)
    except FileNotFoundError:
        st = None
    except OSError as exc:  # e.g. a parent that is a file (ENOTDIR)
        raise SidecarError(f"{target}: cannot be the output folder: {exc.strerror}") from None
    if st is not None and stat.S_ISLNK(st.st_mode):
        raise SidecarError(
            f"{target}: is a symbolic link (to {os.readlink(target)}); leafcube writes a sidecar folder "
            "only to a real path: name the folder itself"
        )
    where = Path(os.path.realpath(target))
    cwd = Path(os.path.realpath(os.getcwd()))
    if cwd == where or where in cwd.parents:
        raise SidecarError(
            f"{target}: is the current folder or a parent of it; leafcube replaces the output folder "
            "as a whole: name a folder of its own"
        )
    if st is None:
        _check_parent(target)
        return target
    if not stat.S_ISDIR(st.st_mode):
        kind = "a file" if stat.S_ISREG(st.st_mode) else "something else (a device, pipe or socket)"
        raise SidecarError(f"{target}: expected a sidecar folder, found {kind}; leafcube leaves it as it is")
    if os.path.ismount(target):
        raise SidecarError(f"{target}: is a mount point; leafcube cannot replace it: name a folder inside it")
    try:
        ours, others = _only_sidecar_files(target)
    except OSError as exc:
        raise SidecarError(f"{target}: cannot list the output folder: {exc.strerror}") from None
    if others or (ours and MANIFEST_NAME not in ours):
        raise SidecarError(
            f"{target}: holds {_listing(ours + others)}, not only a leafcube sidecar; leafcube replaces only "
            "an empty folder or a sidecar: choose another output folder or empty this one"
        )
    if ours and _manifest_format(target / MANIFEST_NAME) != FORMAT_NAME:
        raise SidecarError(
            f"{target}: holds {_listing(ours)}, but its {MANIFEST_NAME} is not a leafcube sidecar's "
            f'(format "{FORMAT_NAME}"); leafcube replaces only an empty folder or a sidecar'
        )
    _check_parent(target)
    return target


def _check_parent(target: Path) -> None:
    """The nearest existing ancestor of ``target`` must be a folder this process may write to."""
    ancestor = target.parent
    while not os.path.lexists(ancestor) and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise SidecarError(f"{target}: cannot create it: {ancestor} is not a folder")
    mode = os.W_OK | os.X_OK
    effective = os.access in os.supports_effective_ids
    if not os.access(ancestor, mode, effective_ids=effective):
        raise SidecarError(f"{target}: cannot create it: {ancestor} is not writable")


def _is_leftover(entry: Path, target_name: str, kind: str) -> bool:
    """Whether ``entry`` (named like one of our temporary folders) holds only what leafcube puts there:
    a ``tmp`` folder sidecar files, an ``old`` folder nothing or the earlier sidecar under its name."""
    try:
        ours, others = _only_sidecar_files(entry)
        if kind == "tmp":
            return not others
        if ours or len(others) > 1:
            return False
        if not others:
            return True
        inner = entry / target_name
        if others != [target_name + "/"] or inner.is_symlink():
            return False
        return not _only_sidecar_files(inner)[1]
    except OSError:
        return False


def sweep_stale_folders(target: Path) -> list[Path]:
    """Remove the temporary folders that killed builds of ``target`` left beside it.

    Only folders leafcube made are removed: named as :func:`write_sidecar` names them
    (``.NAME.tmp-PID-XXXXXXXX``, ``.NAME.old-PID-XXXXXXXX``, the suffix tempfile's), real folders
    (not symlinks) whose process is gone, holding nothing but what leafcube puts there (sidecar
    files; or the earlier sidecar in a folder named NAME). A build running in parallel is never
    disturbed, and a user's folder of another shape is never touched. Returns what was removed.
    """
    removed = []
    pattern = re.compile(rf"\.{re.escape(target.name)}\.(tmp|old)-(\d+)-{_TEMP_SUFFIX}")
    with contextlib.suppress(OSError):
        for entry in target.parent.iterdir():
            match = pattern.fullmatch(entry.name)
            if (
                match
                and not entry.is_symlink()
                and entry.is_dir()
                and not _pid_alive(int(match.group(2)))
                and _is_leftover(entry, target.name, match.group(1))
            ):
                shutil.rmtree(entry, ignore_errors=True)
                removed.append(entry)
    return removed


def _make_parents(parent: Path, made: list[Path]) -> None:
    """Create ``parent`` and its missing ancestors, adding each this call created to ``made``,
    deepest first (one a parallel build made first is not ours)."""
    missing = []
    folder = parent
    while not os.path.lexists(folder) and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    for folder in reversed(missing):
        try:
            os.mkdir(folder)
        except FileExistsError:
            if not folder.is_dir():
                raise
            continue
        made.insert(0, folder)


def _remove_made(folders: list[Path]) -> None:
    for folder in folders:  # deepest first; each empty unless someone else wrote there
        with contextlib.suppress(OSError):
            os.rmdir(folder)


def write_sidecar(files: SidecarFiles, out_dir: str | os.PathLike[str]) -> Path:
    """Write the sidecar to ``out_dir`` atomically, replacing only what :func:`check_output_folder` allows.

    The files go to a fresh temporary folder beside ``out_dir``, which then replaces it by rename:
    a reader sees the earlier sidecar or the new one, never a mix, and a failure leaves the earlier
    one as it was and no folder of its own behind (nor the parent folders it created). Parallel
    builds of different maps never share a temporary folder, and folders left by killed builds of
    this target are swept first (:func:`sweep_stale_folders`).
    """
    target = check_output_folder(out_dir)
    parent = target.parent
    made: list[Path] = []
    try:
        _make_parents(parent, made)
        sweep_stale_folders(target)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-{os.getpid()}-", dir=parent))
    except OSError as exc:
        _remove_made(made)
        raise SidecarError(f"{target}: cannot create the output folder: {exc.strerror or exc}") from None
    old: Path | None = None
    try:
        for name, data in files.files.items():
            with open(tmp / name, "wb") as stream:
                stream.write(data)
                stream.flush()
                os.fsync(stream.fileno())
        os.chmod(tmp, 0o755)
        if os.path.lexists(target):
            check_output_folder(target)  # again, just before the swap: it may have changed meanwhile
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-{os.getpid()}-", dir=parent))
            aside = old / target.name
            os.rename(target, aside)
            try:
                os.rename(tmp, target)
            except BaseException:
                os.rename(aside, target)  # put the earlier sidecar back
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, target)
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        kept = ""
        if old is not None:
            if os.path.lexists(old / target.name):  # the earlier sidecar could not be put back: keep it
                kept = f"; the earlier sidecar is in {old / target.name}"
            else:
                with contextlib.suppress(OSError):
                    os.rmdir(old)
        if not os.path.lexists(target):
            _remove_made(made)
        if isinstance(exc, OSError):
            raise SidecarError(f"{target}: writing the sidecar failed: {exc.strerror or exc}{kept}") from None
        raise
    return target


def recorded_options(out_dir: str | os.PathLike[str]) -> tuple[str | None, str | None]:
    """(flavour, compression) the sidecar in ``out_dir`` records, each None when it cannot be read.

    Read leniently (no checks beyond the two fields): a sidecar too broken to say is compared with
    a build of the defaults, and found stale.
    """
    try:
        with open(Path(out_dir) / MANIFEST_NAME, "rb") as stream:
            data = json.loads(stream.read(1 << 20))
    except (OSError, ValueError):
        return None, None
    if not isinstance(data, dict):
        return None, None
    lighting, buffer = data.get("lighting"), data.get("buffer")
    flavour = lighting.get("flavour") if isinstance(lighting, dict) else None
    compression = buffer.get("compression") if isinstance(buffer, dict) else None
    return (
        flavour if flavour in ("hdr", "ldr") else None,
        compression if compression in ("none", "zstd") else None,
    )


def compare_sidecar(files: SidecarFiles, out_dir: str | os.PathLike[str], *, any_zstd_level: bool = False) -> list[str]:
    """What differs between ``files`` and the sidecar on disk (empty: the same). Writes nothing.

    The same means byte-identical, except with ``any_zstd_level`` (the level the sidecar was
    compressed at is not recorded): a zstd buffer then matches when it decodes to the fresh
    build's buffer and the manifest is the fresh one with the stored size and sha256 of the file on
    disk (those of a fresh build at the level that made it).
    """
    target = Path(out_dir)
    if target.is_symlink() or not target.is_dir():
        return [f"{target}: no sidecar there"]
    problems = []
    on_disk = sorted(p.name for p in target.iterdir())
    for extra in sorted(set(on_disk) - set(files.files)):
        problems.append(f"{target / extra}: not part of a fresh build")
    buffer = files.manifest.buffer
    stored_path = target / buffer.uri
    # With any level allowed, the manifest a build at the stored file's own level would write.
    leveled_manifest = None
    if any_zstd_level and buffer.compression == "zstd" and stored_path.is_file() and not stored_path.is_symlink():
        leveled_manifest = _manifest_at_stored_level(files, stored_path)
    for name, data in files.files.items():
        path = target / name
        if path.is_symlink() or not path.is_file():
            problems.append(f"{path}: missing")
            continue
        if leveled_manifest is not None:
            if name == buffer.uri:
                continue  # decodes to the fresh buffer
            if name == MANIFEST_NAME:
                data = leveled_manifest
        if path.read_bytes() != data:
            problems.append(f"{path}: differs from a fresh build")
    return problems


def _manifest_at_stored_level(files: SidecarFiles, stored_path: Path) -> bytes | None:
    """When the zstd file at ``stored_path`` decodes to the buffer of ``files``: the manifest a build
    at its level writes (the fresh one with that file's stored size and sha256). Else None."""
    import zstandard

    from leafcube.sidecar.read import inflate_zstd, zstd_bound

    fresh = files.manifest.buffer
    try:
        if stored_path.stat().st_size > zstd_bound(fresh.byte_length):
            return None
        stored = stored_path.read_bytes()
        if not zstandard.get_frame_parameters(stored).has_checksum:  # leafcube writes one
            return None
        decoded = inflate_zstd(stored, fresh.byte_length, stored_path)  # the content size checked first
    except (OSError, zstandard.ZstdError, SidecarError):
        return None
    if hashlib.sha256(decoded).hexdigest() != fresh.sha256:
        return None
    manifest = dataclasses.replace(
        files.manifest,
        buffer=dataclasses.replace(
            fresh, stored_byte_length=len(stored), stored_sha256=hashlib.sha256(stored).hexdigest()
        ),
    )
    return manifest.to_json_bytes()


def write_file_atomic(path: str | os.PathLike[str], write: Callable[[BinaryIO], object]) -> Path:
    """Write one file at exactly ``path`` by ``write(stream)``, atomically: a temporary file beside it,
    then a rename over it. A reader sees the earlier file or the whole new one; a failure leaves the
    earlier file as it was and nothing of its own (nor the parent folders it created). A symlink is
    written through (the file it names is replaced); a folder is refused. Returns the path written.
    """
    target = Path(path)
    if target.is_symlink():
        target = Path(os.path.realpath(target))
    if target.is_dir():
        raise LeafcubeError(f"{path}: is a folder; expected the name of the file to write")
    parent = target.parent
    made: list[Path] = []
    try:
        _make_parents(parent, made)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.tmp-{os.getpid()}-", dir=parent)
    except OSError as exc:
        _remove_made(made)
        raise LeafcubeError(f"{path}: cannot write it: {exc.strerror or exc}") from None
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as stream:
            write(stream)
            stream.flush()
            os.fsync(stream.fileno())
        try:
            mode = stat.S_IMODE(os.stat(target).st_mode)
        except FileNotFoundError:
            umask = os.umask(0o022)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if not os.path.lexists(target):
            _remove_made(made)
        if isinstance(exc, OSError):
            raise LeafcubeError(f"{path}: writing it failed: {exc.strerror or exc}") from None
        raise
    return Path(path)
