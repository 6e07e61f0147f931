"""The static prop game lump (``sprp``): model dictionary, leaf list and prop records.

Body (every count an int32 in the file's byte order):

1. ``dictCount`` x 128-byte NUL-padded model paths, kept as the map stores them (the bytes before
   the first NUL, UTF-8; no case or slash changes);
2. ``leafCount`` leaf indices, uint16 (uint32 from version 12): the leafs each prop's hull touches,
   for visibility, not lighting;
3. ``propCount`` records of one fixed size: the bytes left / ``propCount``, which must divide
   exactly. The layout is chosen by **(version, record size)** from
   :data:`~leafcube.bsp.structs.STATIC_PROP_LAYOUTS`, then by the BSP version where a pair is
   ambiguous.

Not guessed (the map still reads; :attr:`StaticProps.reason` says why there are no props): an
unknown version or (version, size) pair, a body whose bytes do not divide into ``propCount``
records, 7/68 (early Left 4 Dead and Zeno Clash share it with different layouts) and 11/80 outside
BSP 21 (CS:GO's; Black Mesa's BSP 20 v11 is told differently by different sources). Refused with a
:class:`~leafcube.errors.BspFormatError` naming the lump and field: a directory or count that lies
(offsets or lengths outside the file, negative counts, counts past the end of the body) and an
absurd version (0 or above :data:`MAX_PLAUSIBLE_VERSION`).

Reading props never happens as a side effect: :func:`~leafcube.bsp.world.read_world` does not read
lump 35; call :func:`read_static_props` (or :func:`read_static_props_file`) when props are wanted.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Final

import numpy as np

from leafcube.bsp.gamelump import fourcc_text, game_lump_bytes, read_game_lump_directory
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.structs import (
    GAMELUMP_FLAG_COMPRESSED,
    GAMELUMP_STATIC_PROPS,
    LUMP_GAME_LUMP,
    STATIC_PROP_LAYOUTS,
    STATIC_PROP_NAME_LENGTH,
    STATIC_PROP_V4_T,
    swapped,
)
from leafcube.errors import BspFormatError

KNOWN_VERSIONS: Final = range(4, 14)  # 4..13: the versions of the reference's table
MAX_PLAUSIBLE_VERSION: Final = 32  # above (or 0): absurd, refused; 1..3 and 14..32: unknown, not read
U32_LEAVES_FROM: Final = 12  # the leaf list is uint16 before version 12, uint32 from it

# Pairs of the table that are not decoded, and why.
AMBIGUOUS: Final[dict[tuple[int, int], str]] = {
    (7, 68): "early Left 4 Dead (diffuse modulation at byte 64) and Zeno Clash store different records "
    "under it, and nothing in the file tells them apart",
}
BSP_VERSION_ONLY: Final[dict[tuple[int, int], tuple[int, str]]] = {
    (11, 80): (21, "CS:GO's layout is BSP 21; sources disagree on Black Mesa's 80-byte v11 in BSP 20"),
}


@dataclass(frozen=True)
class StaticProps:
    """The static props of one map, as stored.

    ``props`` is a read-only structured array of the layout's dtype from
    :data:`~leafcube.bsp.structs.STATIC_PROP_LAYOUTS` (native little-endian values); when nothing
    was decoded it is empty with the common 56-byte head (:data:`STATIC_PROP_V4_T`) and ``reason``
    says why. The ``lightingOrigin`` field is garbage unless the prop's flags have 0x2
    (``STATIC_PROP_USE_LIGHTING_ORIGIN``): vbsp writes it only then, so never read it otherwise.
    :attr:`flags` gives the real flags whatever the layout (the byte at 31, or the uint32 at 64 of
    the 10/72 layout). ``leaves`` is the sprp leaf list (uint16, uint32 from version 12).
    """

    version: int | None  # the sprp game lump's version; None: the map has no sprp lump
    record_size: int | None  # bytes per prop record; None when there are no records to size
    models: tuple[str, ...]  # the model dictionary, paths as stored
    leaves: np.ndarray
    props: np.ndarray
    reason: str | None = None  # why there are no props although the lump exists (or that it does not)
    warnings: tuple[str, ...] = field(default=())
    compressed: bool = False  # the sprp game lump was LZMA-compressed
    prop_count: int = 0  # propCount as stored (also when the records were not decoded)

    @property
    def decoded(self) -> bool:
        """Whether ``props`` holds the records (possibly none)."""
        return self.reason is None

    @property
    def flags(self) -> np.ndarray:
        """uint32 [N]: each prop's STATIC_PROP_* flags, from wherever its layout keeps them."""
        return self.props["flags"].astype(np.uint32)


def _empty(
    version: int | None,
    models: tuple[str, ...],
    leaves: np.ndarray,
    reason: str | None,
    *,
    record_size: int | None = None,
    warnings: tuple[str, ...] = (),
    compressed: bool = False,
    prop_count: int = 0,
) -> StaticProps:
    props = np.zeros(0, STATIC_PROP_V4_T)
    props.flags.writeable = False
    return StaticProps(version, record_size, models, leaves, props, reason, warnings, compressed, prop_count)


def _no_leaves() -> np.ndarray:
    leaves = np.zeros(0, np.uint16)
    leaves.flags.writeable = False
    return leaves


def _array(data: bytes, offset: int, dtype: np.dtype, count: int, big_endian: bool) -> np.ndarray:
    if big_endian:
        out = np.frombuffer(data, dtype=swapped(dtype), count=count, offset=offset).astype(dtype)
    else:
        out = np.frombuffer(data, dtype=dtype, count=count, offset=offset).copy()
    out.flags.writeable = False
    return out


def read_static_props(bsp: BspFile) -> StaticProps:
    """The map's static props (see the module docstring for what is refused and what is not read)."""
    directory = read_game_lump_directory(bsp)
    found = directory.find(GAMELUMP_STATIC_PROPS)
    if not found:
        return _empty(None, (), _no_leaves(), "the map has no sprp game lump")
    warnings: list[str] = []
    index = found[0]
    if len(found) > 1:
        warnings.append(f"{bsp.where(LUMP_GAME_LUMP)}: {len(found)} sprp game lumps; reading the first (entry {index})")
    entry = directory.entries[index]
    version = int(entry["version"])
    compressed = bool(int(entry["flags"]) & GAMELUMP_FLAG_COMPRESSED)
    where = f"{bsp.where(LUMP_GAME_LUMP)}: game lump {index} '{fourcc_text(GAMELUMP_STATIC_PROPS)}'"
    if version == 0 or version > MAX_PLAUSIBLE_VERSION:
        raise BspFormatError(
            f"{where}: version {version} is absurd (static prop lumps have versions "
            f"{KNOWN_VERSIONS.start}..{KNOWN_VERSIONS.stop - 1}; at most {MAX_PLAUSIBLE_VERSION} is taken as unknown)"
        )
    if version not in KNOWN_VERSIONS:
        return _empty(
            version,
            (),
            _no_leaves(),
            f"sprp version {version} is unknown (known: {KNOWN_VERSIONS.start}..{KNOWN_VERSIONS.stop - 1}): "
            "its layout is not guessed",
            warnings=tuple(warnings),
            compressed=compressed,
        )
    body = game_lump_bytes(bsp, directory, index)
    return parse_static_props(
        body,
        version,
        big_endian=bsp.big_endian,
        bsp_version=bsp.header.version,
        where=where,
        warnings=warnings,
        compressed=compressed,
    )


def parse_static_props(
    body: bytes,
    version: int,
    *,
    big_endian: bool,
    bsp_version: int,
    where: str,
    warnings: list[str] | None = None,
    compressed: bool = False,
) -> StaticProps:
    """Decode an sprp body of a known ``version`` (4..13)."""
    warnings = list(warnings or [])
    int32 = np.dtype(">i4" if big_endian else "<i4")
    pos = 0

    def count(field_name: str, item_size: int) -> int:
        nonlocal pos
        if pos + 4 > len(body):
            raise BspFormatError(f"{where}: {field_name} at byte {pos} lies past the end of the {len(body)}-byte lump")
        n = int(np.frombuffer(body, dtype=int32, count=1, offset=pos)[0])
        pos += 4
        if n < 0:
            raise BspFormatError(f"{where}: {field_name} {n} is negative")
        if item_size and n * item_size > len(body) - pos:
            raise BspFormatError(
                f"{where}: {field_name} {n} needs {n * item_size} bytes at byte {pos}, "
                f"the {len(body)}-byte lump has {len(body) - pos} left"
            )
        return n

    dict_count = count("dictCount", STATIC_PROP_NAME_LENGTH)
    models: list[str] = []
    for i in range(dict_count):
        raw = body[pos : pos + STATIC_PROP_NAME_LENGTH].split(b"\0", 1)[0]
        pos += STATIC_PROP_NAME_LENGTH
        try:
            models.append(raw.decode("utf-8"))
        except UnicodeDecodeError:
            models.append(raw.decode("utf-8", errors="replace"))
            warnings.append(f"{where}: model {i} {raw!r} is not UTF-8; undecodable bytes replaced")
    leaf_dtype = np.dtype("<u4" if version >= U32_LEAVES_FROM else "<u2")
    leaf_count = count("leafCount", leaf_dtype.itemsize)
    leaves = _array(body, pos, leaf_dtype, leaf_count, big_endian)
    pos += leaf_count * leaf_dtype.itemsize
    prop_count = count("propCount", 0)
    rest = len(body) - pos
    if prop_count == 0:
        if rest:
            warnings.append(f"{where}: {rest} bytes after propCount 0 ignored")
        return _empty(version, tuple(models), leaves, None, warnings=tuple(warnings), compressed=compressed)
    if rest < prop_count * STATIC_PROP_V4_T.itemsize:
        raise BspFormatError(
            f"{where}: propCount {prop_count} at byte {pos - 4} lies past the end: {prop_count} records of at "
            f"least {STATIC_PROP_V4_T.itemsize} bytes, {rest} bytes left in the {len(body)}-byte lump"
        )
    common = {"warnings": tuple(warnings), "compressed": compressed, "prop_count": prop_count}
    if rest % prop_count:
        why = (
            f"sprp v{version}: the {rest} bytes after propCount {prop_count} do not divide into records "
            f"({rest / prop_count:.2f} bytes each); the layout is not guessed"
        )
        return _empty(version, tuple(models), leaves, why, **common)  # type: ignore[arg-type]
    size = rest // prop_count
    pair = (version, size)
    reason: str | None = None
    if pair in AMBIGUOUS:
        reason = f"sprp v{version} with {size}-byte records is ambiguous: {AMBIGUOUS[pair]}"
    elif pair in BSP_VERSION_ONLY and bsp_version != BSP_VERSION_ONLY[pair][0]:
        reason = (
            f"sprp v{version} with {size}-byte records in a BSP {bsp_version} map is ambiguous: "
            f"{BSP_VERSION_ONLY[pair][1]}"
        )
    elif pair not in STATIC_PROP_LAYOUTS:
        known = ", ".join(f"{v}/{s}" for v, s in STATIC_PROP_LAYOUTS if v == version)
        reason = (
            f"sprp v{version} with {size}-byte records is an unknown layout "
            f"(v{version} is known as {known or 'nothing'}); not guessed"
        )
    if reason is not None:
        return _empty(version, tuple(models), leaves, reason, record_size=size, **common)  # type: ignore[arg-type]
    props = _array(body, pos, STATIC_PROP_LAYOUTS[pair], prop_count, big_endian)
    warnings.extend(_reference_warnings(props, len(models), len(leaves), where))
    return StaticProps(version, size, tuple(models), leaves, props, None, tuple(warnings), compressed, prop_count)


def _reference_warnings(props: np.ndarray, models: int, leaves: int, where: str) -> list[str]:
    """Warnings for props whose model index or leaf range points outside the dictionary or leaf list."""
    out = []
    bad_model = np.flatnonzero(props["propType"] >= models)
    if len(bad_model):
        out.append(
            f"{where}: {len(bad_model)} props name a model outside the {models}-entry dictionary "
            f"(first: prop {int(bad_model[0])}, propType {int(props['propType'][bad_model[0]])})"
        )
    ends = props["firstLeaf"].astype(np.int64) + props["leafCount"]
    bad_leaf = np.flatnonzero(ends > leaves)
    if len(bad_leaf):
        out.append(
            f"{where}: {len(bad_leaf)} props' leaf ranges run past the {leaves}-entry leaf list "
            f"(first: prop {int(bad_leaf[0])})"
        )
    return out


def read_static_props_file(path: str | os.PathLike[str]) -> StaticProps:
    """:func:`read_static_props` of the BSP at ``path`` (only the header and lump 35's parts are read)."""
    with BspFile(path) as bsp:
        return read_static_props(bsp)


__all__ = [
    "AMBIGUOUS",
    "KNOWN_VERSIONS",
    "MAX_PLAUSIBLE_VERSION",
    "StaticProps",
    "parse_static_props",
    "read_static_props",
    "read_static_props_file",
]
