"""The world-light lumps (15 LDR, 54 HDR): VRAD's direct lights, and dleaf_t's flag bits.

Both record layouts come out as :data:`~leafcube.bsp.structs.DWORLDLIGHT_V1_T`, so callers see one
dtype whatever the map's game.
"""

from __future__ import annotations

from typing import Any, Final

import numpy as np

from leafcube.bsp.lumps import BspFile
from leafcube.bsp.structs import DWORLDLIGHT_V0_T, DWORLDLIGHT_V1_T
from leafcube.errors import BspFormatError

__all__ = ["WORLDLIGHT_DTYPES", "leaf_flags", "read_world_lights"]

# Record layout by the lump_t's version field.
WORLDLIGHT_DTYPES: Final[dict[int, np.dtype[Any]]] = {0: DWORLDLIGHT_V0_T, 1: DWORLDLIGHT_V1_T}


def read_world_lights(bsp: BspFile, lump: int) -> np.ndarray[Any, np.dtype[np.void]]:
    """Every record of world-light ``lump`` (15 or 54) as little-endian DWORLDLIGHT_V1_T.

    Version-0 records are widened with ``shadow_cast_offset`` = 0; version-1 records of a
    little-endian file come back as a read-only view of the lump. An empty lump gives an empty
    array (whatever its version field says: there are no records to misread). Raises
    :class:`BspFormatError` for a version other than 0 or 1 and for a length that is not a whole
    number of records.
    """
    version = bsp.entry(lump).version
    dtype = WORLDLIGHT_DTYPES.get(version)
    if dtype is None:
        if bsp.stored_length(lump) == 0:
            return np.zeros(0, dtype=DWORLDLIGHT_V1_T)
        raise BspFormatError(
            f"{bsp.where(lump)}: expected lump version 0 (88-byte records) or 1 (100-byte records), "
            f"found version {version}"
        )
    records = bsp.lump_array(lump, dtype)
    if dtype == DWORLDLIGHT_V1_T:
        return records
    out = np.zeros(len(records), dtype=DWORLDLIGHT_V1_T)
    for name in DWORLDLIGHT_V0_T.names or ():
        out[name] = records[name]
    return out


def leaf_flags(area_flags: np.ndarray[Any, Any]) -> np.ndarray[Any, np.dtype[np.uint8]]:
    """dleaf_t's 7 flag bits (LEAF_FLAGS_*) from its int16 ``area_flags`` word (area: low 9 bits).

    Viewed as uint16 first: the word is signed on disk, and an arithmetic shift of a negative value
    would smear the sign bit into the flags.
    """
    word = np.asarray(area_flags, dtype=np.int16).view(np.uint16)
    flags: np.ndarray[Any, np.dtype[np.uint8]] = (word >> 9).astype(np.uint8)
    return flags
