"""Strip-group vertex counts of a ``.vtx`` file (SDK 2013 ``public/optimize.h``, version 7), in the
order VRAD lays out a ``.vhv``: body part, model, LOD, mesh, strip group (``vradstaticprops.cpp``,
``ApplyLightingToStaticProp``), so that a ``.vhv`` can be checked against its model.

The tree (every offset relative to the struct that holds it; little-endian):

- FileHeader_t, 36 bytes: version (7), vertCacheSize, maxBonesPerStrip u16, maxBonesPerTri u16,
  maxBonesPerVert, checkSum (the MDL's), numLODs, materialReplacementListOffset, numBodyParts,
  bodyPartOffset;
- BodyPartHeader_t, 8: numModels, modelOffset; ModelHeader_t, 8: numLODs, lodOffset;
- ModelLODHeader_t, 12: numMeshes, meshOffset, switchPoint f32; MeshHeader_t, 9: numStripGroups,
  stripGroupHeaderOffset, flags u8;
- StripGroupHeader_t: numVerts, vertOffset, numIndices, indexOffset, numStrips, stripOffset, flags u8:
  25 bytes in SDK 2013, 33 in later branches (Left 4 Dead 2, Portal 2, CS:GO append numTopologyIndices
  and topologyOffset) with the same version 7. The size only matters where a mesh has more than one
  strip group; it is decided per file: the size under which every strip group's vertex, index and
  strip ranges lie inside the file, and where both do, the one under which more strip groups' vertices
  follow the previous group's (studiomdl writes every group's vertices back to back, in walk order,
  after all the headers and strips); 25 on a tie (SDK 2013's VRAD).

VRAD walks ``numLODs`` of the *file header* for every model (and a model's own ``numLODs`` should
agree; a difference is a warning), and the MDL's ``nummeshes`` per LOD (the VTX LOD's ``numMeshes``
is used here: the two agree in a consistent model). VRAD reads the ``.dx80.vtx`` (SDK 2013
``LoadVTXFile``; a model without one is not baked at all): :data:`VRAD_VTX_SUFFIX`.

Every count and offset is checked against the file before it is followed, and the walk visits at
most :data:`MAX_STRIP_GROUPS` strip groups and as many headers as the file could hold unshared (its
size / 8, at most :data:`MAX_RECORDS`): a lying file is a BspFormatError naming it and the field.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np

from leafcube.errors import BspFormatError
from leafcube.model.vhv import VertexLighting

VTX_VERSION: Final = 7
VRAD_VTX_SUFFIX: Final = ".dx80.vtx"  # what VRAD lays the .vhv out by
FALLBACK_VTX_SUFFIX: Final = ".dx90.vtx"  # identical to dx80 for most models, not all
MAX_NUM_LODS: Final = 8
MAX_STRIP_GROUPS: Final = 1 << 18
MAX_RECORDS: Final = 1 << 17  # headers of every kind visited in one walk (offsets may share arrays)
STRIP_GROUP_SIZES: Final = (25, 33)  # SDK 2013; later branches (topology indices)
STRIP_SIZES: Final = {25: 27, 33: 35}  # StripHeader_t, which grows alongside
VERTEX_SIZE: Final = 9  # Vertex_t: boneWeightIndex[3], numBones, origMeshVertID u16, boneID[3]

_FILE_HEADER: Final = struct.Struct("<iiHHiiiiii")  # 36 bytes
_PAIR: Final = struct.Struct("<ii")  # BodyPartHeader_t, ModelHeader_t; the first 8 bytes of the others
_STRIP_GROUP: Final = struct.Struct("<iiiiii")  # the 6 ints of StripGroupHeader_t
BODY_PART_SIZE: Final = 8
MODEL_SIZE: Final = 8
LOD_SIZE: Final = 12
MESH_SIZE: Final = 9

STRIP_GROUP_T: Final = np.dtype(
    [
        ("bodyPart", "<i4"),
        ("model", "<i4"),
        ("lod", "<i4"),
        ("mesh", "<i4"),
        ("stripGroup", "<i4"),
        ("numVerts", "<i4"),
    ]
)


@dataclass(frozen=True)
class VtxStripGroups:
    """Every strip group of a ``.vtx`` in VRAD's order (one row per ``.vhv`` mesh VRAD writes).

    ``groups`` is a read-only :data:`STRIP_GROUP_T` array: the indices of the group's body part,
    model, LOD, mesh and strip group, and its vertex count.
    """

    version: int
    checksum: int  # uint32, as stored: must match the MDL's
    num_lods: int  # the file header's numLODs, walked for every model (as VRAD does)
    strip_group_size: int  # 25 or 33 bytes (see the module docstring)
    groups: np.ndarray[Any, np.dtype[np.void]]
    warnings: tuple[str, ...] = field(default=())

    @property
    def vertex_counts(self) -> np.ndarray[Any, np.dtype[np.int64]]:
        return self.groups["numVerts"].astype(np.int64)

    @property
    def lods(self) -> np.ndarray[Any, np.dtype[np.int64]]:
        return self.groups["lod"].astype(np.int64)


class _Walk:
    """One pass over the tree with a given strip-group header size; ``error`` is the first problem."""

    def __init__(self, data: bytes, where: str, sg_size: int) -> None:
        self.data, self.where, self.sg_size, self.size = data, where, sg_size, len(data)
        self.rows: list[tuple[int, int, int, int, int, int]] = []
        self.contiguous = 0  # strip groups whose vertices start where the previous group's end
        self.visited = 0  # headers visited: shared arrays could otherwise multiply the work
        # Each header is at least 8 bytes and a real file shares none, so it holds at most size / 8.
        self.max_records = min(MAX_RECORDS, self.size // BODY_PART_SIZE)
        self.previous_end = -1  # where the previous strip group's vertices end
        self.lod_mismatches = 0  # models whose numLODs is not the file header's
        self.first_lod_mismatch = ""

    def array(self, what: str, base: int, offset: int, count: int, item: int, *, headers: bool = True) -> int:
        """The file position of ``count`` ``item``-byte records at ``base + offset``, checked; headers
        (walked further) count towards the visit limit, vertex, index and strip ranges do not."""
        start = base + offset
        if count < 0 or start < 0 or start + count * item > self.size:
            raise BspFormatError(
                f"{self.where}: {what}: {count} x {item}-byte records at byte {start} "
                f"(offset {offset} from {base}) lie outside the {self.size}-byte file"
            )
        self.visited += count if headers else 0
        if self.visited > self.max_records:
            raise BspFormatError(
                f"{self.where}: more than {self.max_records} headers to visit, more than the {self.size}-byte "
                "file holds unless its arrays are shared by lying offsets; not read"
            )
        return start

    def run(self, num_lods: int, body_parts: int, body_part_offset: int) -> None:
        bp0 = self.array("numBodyParts/bodyPartOffset", 0, body_part_offset, body_parts, BODY_PART_SIZE)
        for b in range(body_parts):
            bp = bp0 + BODY_PART_SIZE * b
            num_models, model_offset = _PAIR.unpack_from(self.data, bp)
            m0 = self.array(f"body part {b}: numModels/modelOffset", bp, model_offset, num_models, MODEL_SIZE)
            for m in range(num_models):
                mp = m0 + MODEL_SIZE * m
                model_lods, lod_offset = _PAIR.unpack_from(self.data, mp)
                if model_lods != num_lods:
                    if not self.lod_mismatches:
                        self.first_lod_mismatch = f"body part {b} model {m}: numLODs {model_lods}"
                    self.lod_mismatches += 1
                l0 = self.array(f"body part {b} model {m}: LODs", mp, lod_offset, num_lods, LOD_SIZE)
                for lod in range(num_lods):
                    self.lod(b, m, lod, l0 + LOD_SIZE * lod)

    def lod(self, b: int, m: int, lod: int, lp: int) -> None:
        name = f"body part {b} model {m} LOD {lod}"
        num_meshes, mesh_offset = _PAIR.unpack_from(self.data, lp)
        me0 = self.array(f"{name}: numMeshes/meshOffset", lp, mesh_offset, num_meshes, MESH_SIZE)
        for k in range(num_meshes):
            mep = me0 + MESH_SIZE * k
            num_groups, group_offset = _PAIR.unpack_from(self.data, mep)
            g0 = self.array(f"{name} mesh {k}: strip groups", mep, group_offset, num_groups, self.sg_size)
            for g in range(num_groups):
                if len(self.rows) >= MAX_STRIP_GROUPS:
                    raise BspFormatError(f"{self.where}: more than {MAX_STRIP_GROUPS} strip groups; not read")
                gp = g0 + self.sg_size * g
                verts, vert_off, indices, index_off, strips, strip_off = _STRIP_GROUP.unpack_from(self.data, gp)
                what = f"{name} mesh {k} strip group {g}"
                start = self.array(f"{what}: vertices", gp, vert_off, verts, VERTEX_SIZE, headers=False)
                self.array(f"{what}: indices", gp, index_off, indices, 2, headers=False)
                self.array(f"{what}: strips", gp, strip_off, strips, STRIP_SIZES[self.sg_size], headers=False)
                if start == self.previous_end:
                    self.contiguous += 1
                self.previous_end = start + VERTEX_SIZE * verts
                self.rows.append((b, m, lod, k, g, verts))


def parse_vtx(data: bytes, *, where: str) -> VtxStripGroups:
    """The strip groups of one ``.vtx`` file in VRAD's order; ``where`` names the file in messages.

    Raises BspFormatError for a file shorter than its header, a version other than 7, numLODs outside
    0..8, and any count or offset that points outside the file under both strip-group sizes.
    """
    if len(data) < _FILE_HEADER.size:
        raise BspFormatError(f"{where}: expected a {_FILE_HEADER.size}-byte VTX header, found {len(data)} bytes")
    version, _cache, _bps, _bpt, _bpv, checksum, num_lods, _mrl, body_parts, body_part_offset = (
        _FILE_HEADER.unpack_from(data, 0)
    )
    if version != VTX_VERSION:
        raise BspFormatError(f"{where}: expected VTX version {VTX_VERSION}, found {version}")
    if not 0 <= num_lods <= MAX_NUM_LODS:
        raise BspFormatError(f"{where}: numLODs {num_lods} outside 0..{MAX_NUM_LODS}")
    walks: list[_Walk] = []
    errors: list[BspFormatError] = []
    for sg_size in STRIP_GROUP_SIZES:
        walk = _Walk(data, where, sg_size)
        try:
            walk.run(num_lods, body_parts, body_part_offset)
        except BspFormatError as exc:
            errors.append(exc)
            continue
        walks.append(walk)
    if not walks:
        raise errors[0]
    best = max(walks, key=lambda w: w.contiguous)  # max keeps the first (25) on a tie
    warnings = []
    if best.lod_mismatches:
        warnings.append(
            f"{where}: {best.lod_mismatches} models' numLODs differ from the file header's {num_lods} "
            f"(first: {best.first_lod_mismatch}); VRAD walks the header's"
        )
    if len(walks) == 2 and walks[0].rows != walks[1].rows:
        warnings.append(
            f"{where}: the strip-group header size is ambiguous (25 and 33 bytes both fit); "
            f"{best.sg_size} taken ({best.contiguous} vs {min(w.contiguous for w in walks)} strip groups "
            "laid back to back)"
        )
    groups = np.array(best.rows, dtype=STRIP_GROUP_T) if best.rows else np.zeros(0, STRIP_GROUP_T)
    groups.flags.writeable = False
    return VtxStripGroups(version, checksum & 0xFFFFFFFF, num_lods, best.sg_size, groups, tuple(warnings))


def compare_with_vhv(vhv: VertexLighting, vtx: VtxStripGroups) -> list[str]:
    """How a ``.vhv`` disagrees with the strip groups it should have been baked from: the mesh count,
    then each mesh's LOD and vertex count (empty when they agree). Phrases, for per-prop reasons."""
    out: list[str] = []
    n_vhv, n_vtx = len(vhv.meshes), len(vtx.groups)
    if n_vhv != n_vtx:
        out.append(f"{n_vhv} meshes, the VTX has {n_vtx} strip groups")
    n = min(n_vhv, n_vtx)
    counts, lods = vhv.vertex_counts[:n], vhv.lods[:n]
    bad = np.flatnonzero((counts != vtx.vertex_counts[:n]) | (lods != vtx.lods[:n]))
    for i in bad[:3]:
        g = vtx.groups[i]
        out.append(
            f"mesh {int(i)} has {int(counts[i])} vertices (LOD {int(lods[i])}), the VTX strip group "
            f"(body part {int(g['bodyPart'])}, model {int(g['model'])}, LOD {int(g['lod'])}, mesh {int(g['mesh'])}, "
            f"strip group {int(g['stripGroup'])}) has {int(g['numVerts'])}"
        )
    if len(bad) > 3:
        out.append(f"{len(bad) - 3} more meshes differ")
    return out


__all__ = [
    "FALLBACK_VTX_SUFFIX",
    "MAX_RECORDS",
    "MAX_STRIP_GROUPS",
    "STRIP_GROUP_T",
    "VRAD_VTX_SUFFIX",
    "VTX_VERSION",
    "VtxStripGroups",
    "compare_with_vhv",
    "parse_vtx",
]
