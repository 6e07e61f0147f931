"""The map flags lump (59, ``dflagslump_t``): one uint32 ``m_LevelFlags``.

VRAD sets bit 0x1 (``LVLFLAGS_BAKED_STATIC_PROP_LIGHTING_NONHDR``) when it baked per-vertex static
prop lighting for LDR and 0x2 (``..._HDR``) for HDR (``-StaticPropLighting``; the ``sp_<n>.vhv`` and
``sp_hdr_<n>.vhv`` files in the pakfile). Other bits are kept in :attr:`MapFlags.raw` but not
interpreted (SDK 2013 defines no others; ``2000_csgo`` stores 0x4).

An absent or empty lump (BSP 19 maps, maps vrad never ran on) means no flag is set. The lump is read
in the file's byte order (LZMA-compressed like any lump). A lump shorter than 4 bytes is not a
flags lump: no flag is taken as set, with a warning (it only decides whether baked prop lighting is
used, so it does not stop a build); bytes after the first 4 are ignored with a warning.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final, Literal

import numpy as np

from leafcube.bsp.lumps import BspFile
from leafcube.bsp.structs import LUMP_MAP_FLAGS, lump_name

LVLFLAGS_BAKED_STATIC_PROP_LIGHTING_NONHDR: Final = 0x1
LVLFLAGS_BAKED_STATIC_PROP_LIGHTING_HDR: Final = 0x2
BAKED_FLAG: Final[dict[str, int]] = {
    "ldr": LVLFLAGS_BAKED_STATIC_PROP_LIGHTING_NONHDR,
    "hdr": LVLFLAGS_BAKED_STATIC_PROP_LIGHTING_HDR,
}


@dataclass(frozen=True)
class MapFlags:
    """``m_LevelFlags`` as stored (0 when the lump is absent, empty or short)."""

    raw: int
    present: bool  # the lump holds at least the 4-byte field
    warnings: tuple[str, ...] = field(default=())

    def baked(self, flavour: Literal["hdr", "ldr"] | str) -> bool:
        """Whether VRAD baked per-vertex static prop lighting for ``flavour`` (``"hdr"``/``"ldr"``)."""
        return bool(self.raw & BAKED_FLAG[flavour])

    @property
    def baked_ldr(self) -> bool:
        return self.baked("ldr")

    @property
    def baked_hdr(self) -> bool:
        return self.baked("hdr")


def mapflags_where(bsp: BspFile) -> str:
    """``file: lump 59 (map_flags)``, the prefix of every message about the lump."""
    return f"{bsp.name}: {lump_name(LUMP_MAP_FLAGS)}"


def read_map_flags(bsp: BspFile) -> MapFlags:
    """The map's level flags (see the module docstring for absent, short and long lumps).

    Raises BspFormatError only as :meth:`BspFile.lump_bytes` does (a lump outside the file, bad LZMA).
    """
    where = mapflags_where(bsp)
    if bsp.entry(LUMP_MAP_FLAGS).length == 0:
        return MapFlags(0, False)
    data = bsp.lump_bytes(LUMP_MAP_FLAGS)
    if len(data) < 4:
        return MapFlags(
            0, False, (f"{where}: expected the 4-byte m_LevelFlags, found {len(data)} bytes; taken as no flags set",)
        )
    warnings: tuple[str, ...] = ()
    if len(data) > 4:
        warnings = (f"{where}: expected 4 bytes, found {len(data)}; the bytes after the first 4 are ignored",)
    raw = int(np.frombuffer(data, dtype=">u4" if bsp.big_endian else "<u4", count=1)[0])
    return MapFlags(raw, True, warnings)


__all__ = [
    "BAKED_FLAG",
    "LUMP_MAP_FLAGS",
    "LVLFLAGS_BAKED_STATIC_PROP_LIGHTING_HDR",
    "LVLFLAGS_BAKED_STATIC_PROP_LIGHTING_NONHDR",
    "MapFlags",
    "mapflags_where",
    "read_map_flags",
]
