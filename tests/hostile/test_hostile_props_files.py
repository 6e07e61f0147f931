"""A designed map with static props and baked lighting, whose pakfile (lump 40), map flags (lump 59)
or baked-lighting files are damaged or lie: the map still builds (never a crash or a large
allocation), nothing damaged is baked, and a warning or the manifest's refusal says why, naming the
lump or the file."""

from __future__ import annotations

import io
import struct
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from designed_maps import build_rooms, write_map
from leafcube.bsp import structs as s
from leafcube.build import build_in_memory
from leafcube.testing.builder import GameLump, Lump, static_prop_lump, with_game_lumps, write_bsp
from leafcube.testing.models import vhv_bytes

PAKFILE, MAP_FLAGS = 40, 59
PROPS = 3
RECORDS = np.zeros(PROPS, s.STATIC_PROP_V6_T)
RECORDS["origin"] = [[0, 0, 16], [32, 0, 16], [64, 0, 16]]


def _vhv(prop: int) -> bytes:
    return vhv_bytes([(0, np.full((4 + prop, 4), 100, np.uint8))])


def _zip(entries: dict[str, bytes]) -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    return out.getvalue()


GOOD_FILES = {f"sp_hdr_{i}.vhv": _vhv(i) for i in range(PROPS)} | {f"sp_{i}.vhv": _vhv(i) for i in range(PROPS)}
GOOD_PAK = _zip(GOOD_FILES)


def _map(tmp: Path, pak: bytes, flags: bytes = struct.pack("<I", 3)) -> Path:
    lumps = dict(build_rooms("indexed").lumps)
    lumps[PAKFILE] = Lump(pak)
    lumps[MAP_FLAGS] = Lump(flags)
    sprp = static_prop_lump(["models/props/crate.mdl"], [1], RECORDS, version=6)
    return write_map(tmp, write_bsp(with_game_lumps(lumps, [GameLump("sprp", sprp, 6)])))


def _lying_size() -> bytes:
    """GOOD_PAK with the central-directory uncompressed size of sp_hdr_0.vhv and sp_0.vhv 0xFFFFFFF0."""
    raw = bytearray(GOOD_PAK)
    for name in (b"sp_hdr_0.vhv", b"sp_0.vhv"):
        at = raw.index(b"PK\x01\x02")  # the first central header ...
        while raw[at + 46 : at + 46 + len(name)] != name or raw[at : at + 4] != b"PK\x01\x02":
            at = raw.index(b"PK\x01\x02", at + 1)  # ... then the one naming this entry
        struct.pack_into("<I", raw, at + 24, 0xFFFFFFF0)
    return bytes(raw)


def _lying_vhv() -> bytes:
    bad = bytearray(_vhv(1))
    struct.pack_into("<i", bad, 40 + 4, 10**6)  # mesh 0's numVertexes
    return _zip({**GOOD_FILES, "sp_hdr_1.vhv": bytes(bad), "sp_1.vhv": bytes(bad)})


# (id, pakfile bytes, map flags bytes, baked props, words in a warning or a refusal)
CASES: list[tuple[str, Callable[[], bytes], bytes, int, str]] = [
    ("good", lambda: GOOD_PAK, struct.pack("<I", 3), PROPS, ""),
    ("not-a-zip", lambda: b"\x13" * 300, struct.pack("<I", 3), 0, "lump 40 (pakfile): expected a zip archive"),
    ("truncated-zip", lambda: GOOD_PAK[: len(GOOD_PAK) - 30], struct.pack("<I", 3), 0, "lump 40 (pakfile)"),
    (
        "entry-size-lies",
        _lying_size,
        struct.pack("<I", 3),
        PROPS - 1,
        ".vhv': declares 4294967280 bytes, over the",
    ),
    ("vhv-counts-past-end", _lying_vhv, struct.pack("<I", 3), PROPS - 1, "mesh 0: numVertexes 1000000"),
    ("map-flags-short", lambda: GOOD_PAK, b"\x03", 0, "lump 59 (map_flags): expected the 4-byte m_LevelFlags"),
    ("map-flags-unbaked", lambda: GOOD_PAK, struct.pack("<I", 0), 0, "lack 0x"),
]


@pytest.mark.parametrize(("pak", "flags", "baked", "words"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
@pytest.mark.parametrize("flavour", ["hdr", "ldr"])
def test_damaged_props_files(
    pak: Callable[[], bytes], flags: bytes, baked: int, words: str, flavour: str, tmp_path: Path
) -> None:
    path = _map(tmp_path, pak(), flags)
    result = build_in_memory(path, flavour=flavour)  # type: ignore[arg-type]
    info = result.files.manifest.static_props.baked
    assert result.arrays.propBaked is not None and len(result.arrays.propBaked) == PROPS
    assert info.props == baked and int(np.count_nonzero(result.arrays.propBaked[:, 1])) == baked
    said = [*result.warnings, *(r.reason for r in info.refused), info.reason or ""]
    if words:
        assert any(words in w for w in said), said
    else:
        assert info.refused == () and info.reason is None
