"""The header of a compiled Source model (``.mdl``, ``studiohdr_t`` of ``public/studio.h``): just
what lighting a static prop needs, read with fixed offsets from one ``np.frombuffer`` view.

``studiohdr_t`` (little-endian; byte offsets): ``id`` "IDST" @0, ``version`` @4, ``checksum`` @8
(the number the ``.vvd``, ``.vtx`` and ``.vhv`` files repeat), ``name`` char[64] @12, ``length``
@76 (the whole file), ``eyeposition`` @80, ``illumposition`` @92, ``hull_min`` @104, ``hull_max``
@116, ``view_bbmin`` @128, ``view_bbmax`` @140 (Vector = 3 float32, model space, Source units),
``flags`` @152, ``numlocalattachments`` @240, ``localattachmentindex`` @244, ``numbodyparts``
@232, ``bodypartindex`` @236, ``studiohdr2index`` @400 (0: none); the header is 408 bytes.
``studiohdr2_t`` at ``studiohdr2index``: ``numsrcbonetransform`` @0, ``srcbonetransformindex`` @4,
``illumpositionattachmentindex`` @8 (0: none; k > 0: ``illumposition`` is relative to attachment
k - 1, not to the model origin).

Refused with :class:`~leafcube.errors.BspFormatError` (the map's error family: a model file is
part of what a map build reads), naming the file: a file shorter than the header, a magic other than
"IDST" (a big-endian "TSDI" is said to be one), a version outside :data:`MDL_VERSIONS`, a
``length`` that is not the file's size, a NaN or infinite illumposition, and a ``studiohdr2index``
whose 12 bytes lie outside the file.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np

from leafcube.errors import BspFormatError

MDL_MAGIC: Final = b"IDST"
# 44 (HL2 2004) .. 49 (L4D2, Portal 2, CS:GO): the versions whose studiohdr_t has this layout.
MDL_VERSIONS: Final = range(44, 50)
STUDIOHDR_SIZE: Final = 408
STUDIOHDR2_MIN_SIZE: Final = 12  # up to and including illumpositionattachmentindex
NAME_LENGTH: Final = 64

STUDIOHDR_T: Final = np.dtype(
    {
        "names": [
            "id",
            "version",
            "checksum",
            "name",
            "length",
            "eyeposition",
            "illumposition",
            "hull_min",
            "hull_max",
            "view_bbmin",
            "view_bbmax",
            "flags",
            "numbodyparts",
            "bodypartindex",
            "numlocalattachments",
            "localattachmentindex",
            "studiohdr2index",
        ],
        "formats": ["S4", "<i4", "<u4", f"S{NAME_LENGTH}", "<i4"]
        + [("<f4", (3,))] * 6
        + ["<i4", "<i4", "<i4", "<i4", "<i4", "<i4"],
        "offsets": [0, 4, 8, 12, 76, 80, 92, 104, 116, 128, 140, 152, 232, 236, 240, 244, 400],
        "itemsize": STUDIOHDR_SIZE,
    }
)


def _vector(values: np.ndarray) -> np.ndarray:
    out = values.astype(np.float64)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class MdlHeader:
    """What a static prop's lighting needs of one MDL. Vectors are read-only float64 [3], model space,
    Source units (float32 as stored, widened exactly). ``checksum`` is the uint32 as stored.
    ``illum_attachment`` is ``studiohdr2_t.illumpositionattachmentindex`` (0 when there is no
    studiohdr2_t): > 0 means ``illum_position`` is relative to attachment ``illum_attachment - 1``."""

    version: int
    checksum: int
    name: str
    length: int
    flags: int
    eye_position: np.ndarray
    illum_position: np.ndarray
    hull_min: np.ndarray
    hull_max: np.ndarray
    view_min: np.ndarray
    view_max: np.ndarray
    num_body_parts: int
    body_part_index: int
    num_attachments: int
    attachment_index: int
    studiohdr2_index: int
    illum_attachment: int


def parse_mdl_header(data: bytes, *, where: str) -> MdlHeader:
    """The header of the MDL file ``data``; ``where`` names it in messages (``models/x.mdl (pakfile)``).

    Raises BspFormatError for a file that is not an MDL this reader knows or whose header lies
    about the file (see the module docstring).
    """
    if len(data) < STUDIOHDR_SIZE:
        raise BspFormatError(
            f"{where}: expected a studiohdr_t of {STUDIOHDR_SIZE} bytes, the file has {len(data)} bytes"
        )
    h = np.frombuffer(data, dtype=STUDIOHDR_T, count=1)[0]
    magic = bytes(h["id"]).ljust(4, b"\0")
    if magic != MDL_MAGIC:
        extra = " (a big-endian console MDL, not read)" if magic == MDL_MAGIC[::-1] else ""
        raise BspFormatError(f"{where}: expected the magic {MDL_MAGIC!r}, found {magic!r}{extra}")
    version = int(h["version"])
    if version not in MDL_VERSIONS:
        raise BspFormatError(
            f"{where}: expected MDL version {MDL_VERSIONS.start}..{MDL_VERSIONS.stop - 1}, found {version}"
        )
    length = int(h["length"])
    if length != len(data):
        raise BspFormatError(f"{where}: studiohdr_t.length says {length} bytes, the file has {len(data)}")
    illum = _vector(h["illumposition"])
    if not np.all(np.isfinite(illum)):
        raise BspFormatError(f"{where}: illumposition {illum.tolist()} is NaN or infinite")
    hdr2 = int(h["studiohdr2index"])
    attachment = 0
    if hdr2 != 0:
        if hdr2 < STUDIOHDR_SIZE or hdr2 + STUDIOHDR2_MIN_SIZE > len(data):
            raise BspFormatError(
                f"{where}: studiohdr2index {hdr2} puts studiohdr2_t outside the {len(data)}-byte file "
                f"(expected {STUDIOHDR_SIZE}..{len(data) - STUDIOHDR2_MIN_SIZE})"
            )
        attachment = int(np.frombuffer(data, dtype="<i4", count=1, offset=hdr2 + 8)[0])
    raw_name = bytes(h["name"]).split(b"\0", 1)[0]
    return MdlHeader(
        version=version,
        checksum=int(h["checksum"]),
        name=raw_name.decode("utf-8", errors="replace"),
        length=length,
        flags=int(h["flags"]),
        eye_position=_vector(h["eyeposition"]),
        illum_position=illum,
        hull_min=_vector(h["hull_min"]),
        hull_max=_vector(h["hull_max"]),
        view_min=_vector(h["view_bbmin"]),
        view_max=_vector(h["view_bbmax"]),
        num_body_parts=int(h["numbodyparts"]),
        body_part_index=int(h["bodypartindex"]),
        num_attachments=int(h["numlocalattachments"]),
        attachment_index=int(h["localattachmentindex"]),
        studiohdr2_index=hdr2,
        illum_attachment=attachment,
    )
