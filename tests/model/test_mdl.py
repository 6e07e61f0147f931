"""leafcube.model.mdl: the studiohdr_t fields a prop's lighting needs, from real and designed MDLs,
and every refusal naming the file."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED_PROPS, require_shared_props
from leafcube.errors import BspFormatError
from leafcube.model.mdl import parse_mdl_header
from leafcube.testing.models import mdl_bytes

PROPS = SHARED_PROPS

# PROVENANCE.md's "Model header check" table: version, checksum, illumposition (3 decimals as printed there).
REAL = {
    "models/platform.mdl": (44, 0x5ACEEB52, (0.000, 0.000, -47.869)),
    "models/arrow.mdl": (44, 0x6BD79DA1, (0.000, 79.858, 10.759)),
    "models/props_ricochet/pyramid.mdl": (44, 0xA7E20486, (26.305, 0.000, 0.000)),
    "models/props_ricochet/arrow.mdl": (44, 0xDBEDA813, (-81.768, 0.000, 11.043)),
    "models/props_ricochet/deflector2.mdl": (44, 0xA573625E, (-0.147, -19.393, 8.628)),
    "models/props/computer_cabinet01/computer_cabinet01c.mdl": (48, 0x04CD2240, (-0.266, 0.225, 55.790)),
    "models/prop_cables/cable_floor_07.mdl": (48, 0x354C223F, (-19.515, 3.253, 1.220)),
}


@pytest.mark.parametrize("path", sorted(REAL))
def test_real_models(path: str) -> None:
    require_shared_props()
    data = (PROPS / path).read_bytes()
    h = parse_mdl_header(data, where=path)
    version, checksum, illum = REAL[path]
    assert (h.version, h.checksum, h.length) == (version, checksum, len(data))
    np.testing.assert_allclose(h.illum_position, illum, atol=5e-4)
    # The same bytes read here with struct at the reference's offsets, exactly.
    assert h.illum_position.tolist() == [float(np.float32(v)) for v in struct.unpack_from("<3f", data, 92)]
    assert h.hull_min.tolist() == [float(np.float32(v)) for v in struct.unpack_from("<3f", data, 104)]
    assert h.illum_attachment == 0 and h.studiohdr2_index == (0 if version == 44 else 408)
    assert not h.illum_position.flags.writeable


def test_designed_header_fields() -> None:
    data = mdl_bytes(illum=(1.5, -2.25, 3.0), hull_min=(-1, -2, -3), hull_max=(4, 5, 6), checksum=0xFEEDBEEF)
    h = parse_mdl_header(data, where="box.mdl")
    assert (h.version, h.checksum, h.name, h.length, h.flags) == (48, 0xFEEDBEEF, "designed/box.mdl", 408, 0x11)
    assert h.illum_position.tolist() == [1.5, -2.25, 3.0] and h.illum_position.dtype == np.float64
    assert h.hull_min.tolist() == [-1, -2, -3] and h.hull_max.tolist() == [4, 5, 6]
    assert (h.studiohdr2_index, h.illum_attachment) == (0, 0)


def test_attachment_index_is_read_from_studiohdr2() -> None:
    h = parse_mdl_header(mdl_bytes(attachment=3), where="att.mdl")
    assert (h.studiohdr2_index, h.illum_attachment) == (408, 3)


def _hdr2_outside() -> bytes:
    data = bytearray(mdl_bytes())
    struct.pack_into("<i", data, 400, 10_000)
    return bytes(data)


def _nan_illum() -> bytes:
    return mdl_bytes(illum=(float("nan"), 0.0, 0.0))


@pytest.mark.parametrize(
    ("data", "words"),
    [
        (b"", "expected a studiohdr_t of 408 bytes, the file has 0 bytes"),
        (mdl_bytes(truncate=200), "the file has 200 bytes"),
        (mdl_bytes(magic=b"IDSQ"), "expected the magic b'IDST', found b'IDSQ'"),
        (mdl_bytes(magic=b"TSDI"), "big-endian"),
        (mdl_bytes(version=37), "expected MDL version 44..49, found 37"),
        (mdl_bytes(version=53), "found 53"),
        (mdl_bytes(length=100_000), "studiohdr_t.length says 100000 bytes, the file has 408"),
        (mdl_bytes() + b"\0" * 16, "studiohdr_t.length says 408 bytes, the file has 424"),
        (_hdr2_outside(), "studiohdr2index 10000 puts studiohdr2_t outside the 408-byte file"),
        (_nan_illum(), "illumposition"),
    ],
    ids=["empty", "short", "magic", "big-endian", "old", "new", "length-long", "length-short", "hdr2", "nan"],
)
def test_refusals_name_the_file(data: bytes, words: str) -> None:
    with pytest.raises(BspFormatError) as info:
        parse_mdl_header(data, where="models/x.mdl (gameDir)")
    assert str(info.value).startswith("models/x.mdl (gameDir): ") and words in str(info.value)


def test_props_folder_is_the_one_documented() -> None:
    require_shared_props()
    assert (PROPS / "PROVENANCE.md").is_file()
    assert sum(1 for _ in Path(PROPS / "models").rglob("*.mdl")) == 15
