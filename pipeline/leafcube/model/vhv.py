"""VRAD's baked per-vertex static prop lighting (``sp_<n>.vhv`` / ``sp_hdr_<n>.vhv``, SDK 2013
``public/materialsystem/hardwareverts.h``, written by ``vrad/vradstaticprops.cpp``).

Layout (little-endian):

- a 40-byte file header (:data:`VHV_HEADER_T`): version (2), checksum (the MDL's ``checksum`` when
  VRAD ran), vertexFlags (0x4: colour), vertexSize (4), numVertexes (all meshes), numMeshes, 4 unused;
- ``numMeshes`` 28-byte mesh headers (:data:`VHV_MESH_T`): lod, numVertexes, offset (bytes from the
  start of the file), 4 unused;
- the vertex data, starting 512-byte aligned (VRAD aligns the start and the end of the file; the
  meshes follow each other without padding): one B, G, R, A byte quadruple per vertex.

VRAD writes one "mesh" per *strip group* of the model's ``.dx80.vtx``, for every LOD, in body part,
model, LOD, mesh, strip group order (:mod:`leafcube.model.vtx`), so a mesh's vertices follow that
strip group's vertex order.

Colour: VRAD stores ``round(255 * min(1, 0.5 * linear ** (1/2.2)))`` per channel, so the light is
``linear = (2 * c / 255) ** 2.2`` (:func:`decode_linear`), in the units of the world lights' and the
cube's linear values. Alpha is stored as VRAD wrote it (255 for every file seen here).

Every count and offset is checked against the file's size before anything is allocated: a lying
file costs a :class:`~leafcube.errors.BspFormatError` naming it and the field, never a large
allocation. The alignment is not checked (nothing reads by it).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from leafcube.errors import BspFormatError

VHV_VERSION: Final = 2
VERTEX_COLOR: Final = 0x4  # VertexFormatFlags_t VERTEX_COLOR
VHV_VERTEX_SIZE: Final = 4  # one BGRA8 colour
VHV_ALIGNMENT: Final = 512  # vertex data start and file end (not checked)
DECODE_GAMMA: Final = 2.2

VHV_HEADER_T: Final = np.dtype(
    [
        ("version", "<i4"),
        ("checksum", "<u4"),
        ("vertexFlags", "<u4"),
        ("vertexSize", "<u4"),
        ("numVertexes", "<u4"),
        ("numMeshes", "<i4"),
        ("unused", "<u4", (4,)),
    ]
)  # 40 bytes
VHV_MESH_T: Final = np.dtype(
    [("lod", "<i4"), ("numVertexes", "<i4"), ("offset", "<i4"), ("unused", "<i4", (4,))]
)  # 28 bytes
assert VHV_HEADER_T.itemsize == 40 and VHV_MESH_T.itemsize == 28
# VHV_HEADER_T's fields before "unused", read without a numpy record (a structured scalar's fields cost
# microseconds each, and a map's props can have hundreds of these files).
_HEADER_FIELDS: Final = struct.Struct("<iIIIIi")


@dataclass(frozen=True)
class VertexLighting:
    """One parsed ``.vhv`` file.

    ``meshes`` is a read-only :data:`VHV_MESH_T` array of the mesh headers in file order;
    ``colors`` a read-only uint8 (numVertexes, 4) array of every mesh's vertex colours, meshes
    concatenated in file order, reordered from the file's B, G, R, A to R, G, B, A;
    ``first`` int64 (numMeshes,): each mesh's first row in ``colors``.
    """

    version: int
    checksum: int  # uint32, as stored: the MDL's checksum when VRAD baked the file
    vertex_flags: int
    vertex_size: int
    meshes: np.ndarray[Any, np.dtype[np.void]]
    colors: np.ndarray[Any, np.dtype[np.uint8]]
    first: np.ndarray[Any, np.dtype[np.int64]]

    @property
    def vertex_counts(self) -> np.ndarray[Any, np.dtype[np.int64]]:
        """int64 (numMeshes,): each mesh's vertex count."""
        return self.meshes["numVertexes"].astype(np.int64)

    @property
    def lods(self) -> np.ndarray[Any, np.dtype[np.int64]]:
        """int64 (numMeshes,): each mesh's LOD."""
        return self.meshes["lod"].astype(np.int64)


def decode_linear(colors: np.ndarray[Any, Any]) -> np.ndarray[Any, np.dtype[np.float64]]:
    """Linear light of stored colour bytes: ``(2 * c / 255) ** 2.2`` (0..4.59; 1 at c = 127.5).

    The inverse of VRAD's ``round(255 * min(1, 0.5 * linear ** (1/2.2)))``; alpha is not light, so
    pass only the r, g, b columns.
    """
    c = np.asarray(colors, dtype=np.float64)
    out: np.ndarray[Any, np.dtype[np.float64]] = (2.0 * c / 255.0) ** DECODE_GAMMA
    return out


def parse_vhv(data: bytes, *, where: str) -> VertexLighting:
    """Parse one ``.vhv`` file; ``where`` names it in messages (``map.bsp: lump 40 (pakfile): entry 'sp_hdr_3.vhv'``).

    Raises BspFormatError for: fewer than 40 bytes, a version other than 2, a vertex size other than
    4 or vertex flags without colour (0x4), a negative mesh count or one whose headers run past the
    end, a mesh with a negative vertex count, an offset inside the headers or data running past the
    end, and mesh vertex counts that do not add up to the header's numVertexes.
    """
    size = len(data)
    if size < VHV_HEADER_T.itemsize:
        raise BspFormatError(f"{where}: expected a {VHV_HEADER_T.itemsize}-byte .vhv header, found {size} bytes")
    version, checksum, flags, vsize, total, count = _HEADER_FIELDS.unpack_from(data)
    if version != VHV_VERSION:
        raise BspFormatError(f"{where}: expected .vhv version {VHV_VERSION}, found {version}")
    if vsize != VHV_VERTEX_SIZE or not flags & VERTEX_COLOR:
        raise BspFormatError(
            f"{where}: expected vertexSize {VHV_VERTEX_SIZE} with vertexFlags 0x{VERTEX_COLOR:x} (BGRA8 colour), "
            f"found vertexSize {vsize}, vertexFlags 0x{flags:x}"
        )
    headers_end = VHV_HEADER_T.itemsize + VHV_MESH_T.itemsize * max(count, 0)
    if count < 0 or headers_end > size:
        raise BspFormatError(f"{where}: numMeshes {count} needs {headers_end} bytes of headers, the file holds {size}")
    if total * VHV_VERTEX_SIZE > size - headers_end:
        raise BspFormatError(
            f"{where}: numVertexes {total} needs {total * VHV_VERTEX_SIZE} bytes of colours, "
            f"the file holds {size - headers_end} after its {count} mesh headers"
        )
    meshes = np.frombuffer(data, dtype=VHV_MESH_T, count=count, offset=VHV_HEADER_T.itemsize).copy()
    meshes.flags.writeable = False
    counts = meshes["numVertexes"].astype(np.int64)
    offsets = meshes["offset"].astype(np.int64)
    for i in np.flatnonzero((counts < 0) | (offsets < headers_end) | (offsets + VHV_VERTEX_SIZE * counts > size)):
        raise BspFormatError(
            f"{where}: mesh {int(i)}: numVertexes {int(counts[i])} at offset {int(offsets[i])} lies outside "
            f"the vertex data (bytes {headers_end}..{size})"
        )
    if int(counts.sum()) != total:
        raise BspFormatError(
            f"{where}: the {count} meshes hold {int(counts.sum())} vertexes, the header's numVertexes says {total}"
        )
    first = np.zeros(count, dtype=np.int64)
    if count:
        first[1:] = np.cumsum(counts)[:-1]
    colors = np.empty((total, 4), dtype=np.uint8)
    raw = np.frombuffer(data, dtype=np.uint8)
    for k in range(count):  # one slice per mesh; meshes are few (one per strip group and LOD)
        start, n, row = int(offsets[k]), int(counts[k]), int(first[k])
        bgra = raw[start : start + VHV_VERTEX_SIZE * n].reshape(-1, 4)
        colors[row : row + n] = bgra[:, [2, 1, 0, 3]]
    colors.flags.writeable = False
    first.flags.writeable = False
    return VertexLighting(version, checksum, flags, vsize, meshes, colors, first)


__all__ = [
    "DECODE_GAMMA",
    "VERTEX_COLOR",
    "VHV_HEADER_T",
    "VHV_MESH_T",
    "VHV_VERSION",
    "VertexLighting",
    "decode_linear",
    "parse_vhv",
]
