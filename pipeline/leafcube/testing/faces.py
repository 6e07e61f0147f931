"""Designed world faces with known lightmaps (and displacements) added to a designed map.

:func:`with_faces` takes a :class:`~leafcube.testing.testmap.BuiltMap` (little-endian) and a list of
:class:`DesignedFace` and returns the BSP bytes with the face lumps written as vbsp and VRAD lay them
out (``source-faces-lightmaps.md``): planes appended after the map's own, one texinfo and texdata per
face, each face's own vertices and edges (odd faces walk their edges backwards: negative surfedges),
world model faces [0, F), lightmaps packed in face order (the style-0 average, then the luxels), the
same faces in FACES_HDR with LIGHTING_HDR when the map has an HDR side. Displacements get a dispinfo,
(2^p+1)^2 disp verts and zeroed disp tris. :func:`sample_map_with_walls` is the built-in sample map
with its rooms' walls, floors and ceilings lit by their own ambient cubes.

Luxel values are ColorRGBExp32 bytes given as uint8 [h, w, 4] (rows t, columns s); a brush face's
lightmap axes are ``s_axis`` and ``t_axis`` (unit vectors in its plane) at ``luxel_size`` units a
luxel, its mins and size computed from its vertices as vbsp does (floor / ceil of the extents).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np

from leafcube.bsp import structs as s
from leafcube.testing.builder import Lump, write_bsp
from leafcube.testing.testmap import BuiltMap, Flavour, decode_cube

__all__ = [
    "DesignedDisplacement",
    "DesignedFace",
    "encode_linear",
    "face_lumps",
    "sample_map_with_walls",
    "with_faces",
]

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class DesignedDisplacement:
    """A displacement on a 4-vertex base face: ``offsets`` float [(2^p+1)^2, 3] added to the flat
    grid (stored as unit vector * dist), row i (C0 -> C1) major; ``start`` is the index of the base
    face's vertex that is the grid's C0 (its startPosition)."""

    power: int
    offsets: np.ndarray[Any, Any]
    start: int = 0


@dataclass(frozen=True)
class DesignedFace:
    """One world face: ``vertices`` clockwise seen from the front, ``normal`` the front (unit).

    ``luxels`` uint8 [h, w, 4] of style 0 (LDR; ``hdr_luxels`` for the HDR side, default the same);
    None: lightofs -1 (no light). ``flags`` are texinfo SURF_* flags.
    """

    vertices: tuple[Vec3, ...]
    normal: Vec3
    luxels: np.ndarray[Any, Any] | None
    s_axis: Vec3 = (1.0, 0.0, 0.0)
    t_axis: Vec3 = (0.0, 1.0, 0.0)
    luxel_size: float = 16.0
    flags: int = 0
    material: str = "DEV/DEV_MEASUREGENERIC01"
    reflectivity: Vec3 = (0.5, 0.5, 0.5)
    hdr_luxels: np.ndarray[Any, Any] | None = None
    displacement: DesignedDisplacement | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    def luxel_extents(self) -> tuple[tuple[int, int], tuple[int, int]]:
        """(mins, size) in luxels as vbsp's CalcFaceExtents: floor / ceil of the vertices' s and t."""
        v = np.asarray(self.vertices, dtype=np.float64)
        st = np.stack([v @ np.asarray(self.s_axis), v @ np.asarray(self.t_axis)], axis=1) / self.luxel_size
        lo, hi = np.floor(st.min(axis=0) + 1e-9), np.ceil(st.max(axis=0) - 1e-9)
        return (int(lo[0]), int(lo[1])), (int(hi[0] - lo[0]), int(hi[1] - lo[1]))


def encode_linear(linear: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """ColorRGBExp32 bytes uint8 [..., 4] of linear colours float [..., 3] (``c * 2^e / 255``): one
    exponent per colour, the largest channel stored in 128..255 (0 for black)."""
    v = np.maximum(np.asarray(linear, dtype=np.float64), 0)
    peak = v.max(axis=-1)
    e = np.where(peak > 0, np.ceil(np.log2(np.where(peak > 0, peak, 1))), 0).astype(np.int64)
    c = np.clip(np.round(v * 255 / np.exp2(e)[..., None]), 0, 255)
    out = np.zeros((*v.shape[:-1], 4), dtype=np.uint8)
    out[..., :3] = c
    out[..., 3] = e.astype(np.int8).view(np.uint8)
    return out


def _lightmap_block(luxels: np.ndarray[Any, Any]) -> bytes:
    """The style-0 average (a plain per-channel median, as VRAD stores) followed by the luxels."""
    flat = np.asarray(luxels, dtype=np.uint8).reshape(-1, 4)
    avg = flat[len(flat) // 2 : len(flat) // 2 + 1]  # any value: readers of the preview never use it
    return avg.tobytes() + flat.tobytes()


def with_faces(built: BuiltMap, faces: Sequence[DesignedFace], models: Sequence[int] | None = None) -> bytes:
    """The BSP of ``built`` with ``faces`` as its world model's faces (see the module docstring).

    Raises ValueError on a bad design (a lightmap of the wrong shape, a displacement on a face
    without 4 vertices). ``models``: how many of the faces, in order, belong to each model (world first;
    default: all to the world); the map must have that many models."""
    return write_bsp(face_lumps(built, faces, models), version=built.version)


def face_lumps(built: BuiltMap, faces: Sequence[DesignedFace], models: Sequence[int] | None = None) -> dict[int, Lump]:
    """Every lump of :func:`with_faces`'s file (``built``'s own with the face lumps added), for
    tests that change one before writing."""
    planes = list(built.planes.tolist())
    texinfo = np.zeros(len(faces), dtype=s.TEXINFO_T)
    texdata = np.zeros(len(faces), dtype=s.DTEXDATA_T)
    records = np.zeros(len(faces), dtype=s.DFACE_T)
    names = b""
    table: list[int] = []
    vertexes: list[Vec3] = []
    edges: list[tuple[int, int]] = [(0, 0)]  # edge 0 is never referenced
    surfedges: list[int] = []
    dispinfo: list[Any] = []
    dispverts: list[np.ndarray[Any, Any]] = []
    lighting = {"ldr": bytearray(), "hdr": bytearray()}
    lightofs = {"ldr": np.full(len(faces), -1), "hdr": np.full(len(faces), -1)}
    disp_vert_count = disp_tri_count = 0
    for i, face in enumerate(faces):
        n = np.asarray(face.normal, dtype=np.float64)
        dist = float(n @ np.asarray(face.vertices[0], dtype=np.float64))
        records[i]["planenum"] = len(planes)
        planes.append(
            (tuple(n), dist, 0 if abs(n[0]) > 0.99 else 1 if abs(n[1]) > 0.99 else 2 if abs(n[2]) > 0.99 else 3)
        )
        planes.append((tuple(-n), -dist, planes[-1][2]))
        table.append(len(names))
        names += face.material.encode("ascii") + b"\0"
        texdata[i] = (face.reflectivity, i, 512, 512, 512, 512)
        (mins, size) = face.luxel_extents()
        if face.displacement is not None:
            if len(face.vertices) != 4:
                raise ValueError(f"face {i}: a displacement's base face has 4 vertices, not {len(face.vertices)}")
            if face.luxels is not None:
                size = (face.luxels.shape[1] - 1, face.luxels.shape[0] - 1)
        inv = 1.0 / face.luxel_size
        texinfo[i]["lightmapVecs"] = [
            [*(np.asarray(face.s_axis) * inv), 0.0],
            [*(np.asarray(face.t_axis) * inv), 0.0],
        ]
        texinfo[i]["textureVecs"] = texinfo[i]["lightmapVecs"]
        texinfo[i]["flags"] = face.flags
        texinfo[i]["texdata"] = i
        first_vertex = len(vertexes)
        vertexes.extend(face.vertices)
        records[i]["firstedge"] = len(surfedges)
        count = len(face.vertices)
        for k in range(count):
            a, b = first_vertex + k, first_vertex + (k + 1) % count
            if i % 2:  # walked backwards: the edge is stored b -> a
                edges.append((b, a))
                surfedges.append(-(len(edges) - 1))
            else:
                edges.append((a, b))
                surfedges.append(len(edges) - 1)
        records[i]["numedges"] = count
        records[i]["texinfo"] = i
        records[i]["dispinfo"] = -1
        records[i]["side"] = 0
        records[i]["styles"] = (0, 255, 255, 255) if face.luxels is not None else (255, 255, 255, 255)
        records[i]["LightmapTextureMinsInLuxels"] = mins
        records[i]["LightmapTextureSizeInLuxels"] = size
        records[i]["origFace"] = -1
        if face.luxels is not None:
            for flavour, luxels in (
                ("ldr", face.luxels),
                ("hdr", face.hdr_luxels if face.hdr_luxels is not None else face.luxels),
            ):
                if luxels.shape != (size[1] + 1, size[0] + 1, 4):
                    raise ValueError(
                        f"face {i}: expected luxels of shape {(size[1] + 1, size[0] + 1, 4)}, got {luxels.shape}"
                    )
                lightofs[flavour][i] = len(lighting[flavour]) + 4
                lighting[flavour] += _lightmap_block(luxels)
        if face.displacement is not None:
            d = face.displacement
            w = (1 << d.power) + 1
            offsets = np.asarray(d.offsets, dtype=np.float64).reshape(w * w, 3)
            length = np.linalg.norm(offsets, axis=1)
            verts = np.zeros(w * w, dtype=s.DDISPVERT_T)
            verts["vector"] = np.where(length[:, None] > 0, offsets / np.where(length > 0, length, 1)[:, None], 0)
            verts["dist"] = length
            info = np.zeros(1, dtype=s.DDISPINFO_T)[0]
            info["startPosition"] = face.vertices[d.start]
            info["DispVertStart"] = disp_vert_count
            info["DispTriStart"] = disp_tri_count
            disp_vert_count += w * w
            disp_tri_count += 2 * 4**d.power
            info["power"] = d.power
            info["MapFace"] = i
            info["minTess"] = -(1 << 31)
            records[i]["dispinfo"] = len(dispinfo)
            dispinfo.append(info)
            dispverts.append(verts)
    plane_arr = np.zeros(len(planes), dtype=s.DPLANE_T)
    for k, p in enumerate(planes):
        plane_arr[k] = p
    model_arr = built.models.copy()
    counts = list(models) if models is not None else [len(faces)]
    if sum(counts) != len(faces) or len(counts) > len(model_arr):
        raise ValueError(f"models {counts} do not split {len(faces)} faces over {len(model_arr)} models")
    model_arr["firstface"][: len(counts)] = np.cumsum([0, *counts[:-1]])
    model_arr["numfaces"][: len(counts)] = counts
    edge_arr = np.array(edges, dtype=np.uint16).reshape(-1, 2)
    lumps: dict[int, Lump] = dict(built.lumps)
    lumps.update(
        {
            s.LUMP_PLANES: Lump(plane_arr.tobytes()),
            s.LUMP_MODELS: Lump(model_arr.tobytes()),
            s.LUMP_TEXINFO: Lump(texinfo.tobytes()),
            s.LUMP_TEXDATA: Lump(texdata.tobytes()),
            s.LUMP_TEXDATA_STRING_DATA: Lump(names),
            s.LUMP_TEXDATA_STRING_TABLE: Lump(np.array(table, dtype="<i4").tobytes()),
            s.LUMP_VERTEXES: Lump(np.array(vertexes, dtype="<f4").reshape(-1, 3).tobytes()),
            s.LUMP_EDGES: Lump(edge_arr.tobytes()),
            s.LUMP_SURFEDGES: Lump(np.array(surfedges, dtype="<i4").tobytes()),
            s.LUMP_DISPINFO: Lump(np.array(dispinfo, dtype=s.DDISPINFO_T).tobytes()),
            s.LUMP_DISP_VERTS: Lump(b"".join(v.tobytes() for v in dispverts)),
            48: Lump(np.zeros(disp_tri_count, dtype="<u2").tobytes()),  # LUMP_DISP_TRIS: tags, unused here
        }
    )
    sides: tuple[tuple[Flavour, int, int], ...] = (
        ("ldr", s.LUMP_LIGHTING, s.LUMP_FACES),
        ("hdr", s.LUMP_LIGHTING_HDR, s.LUMP_FACES_HDR),
    )
    for flavour, light_lump, face_lump in sides:
        if built.sides.get(flavour, "none") == "compiled":  # VRAD ran for this side: its lightmaps
            side = records.copy()
            side["lightofs"] = lightofs[flavour]
            lumps[light_lump] = Lump(bytes(lighting[flavour]), 1)
            lumps[face_lump] = Lump(side.tobytes(), 1)
        elif flavour == "ldr":  # vbsp's defaults for the side VRAD did not light
            side = records.copy()
            side["lightofs"] = 0
            side["styles"] = 0
            lumps[face_lump] = Lump(side.tobytes(), 1)
    if s.LUMP_FACES not in lumps or not lumps[s.LUMP_FACES].data:
        side = records.copy()
        lumps[s.LUMP_FACES] = Lump(side.tobytes(), 1)
    return lumps


_SAMPLE_TILE: Final = 32  # the sample map's walls in 32-unit tiles: every leaf bound is a multiple of 32
_NORMALS: Final = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))


def _box_walls(built: BuiltMap, leaf: int, tile: int, flavour: str) -> list[DesignedFace]:
    """The inward faces of leaf ``leaf``'s box, in ``tile``-unit squares, where the space just behind the
    square is solid; each lit by the leaf's mean ambient cube face that looks at it."""
    info = built.leaves[leaf]
    lo, hi = np.asarray(info.mins, np.float64), np.asarray(info.maxs, np.float64)
    amb = getattr(info, flavour)
    cubes = np.stack([decode_cube(smp.cube) for smp in amb.samples]) if amb is not None and amb.samples else None
    out: list[DesignedFace] = []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        for sign in (1, -1):  # the wall at lo[axis] faces +axis (into the box), the one at hi faces -axis
            plane = lo[axis] if sign > 0 else hi[axis]
            normal = np.zeros(3)
            normal[axis] = sign
            face_index = 2 * axis + (0 if sign > 0 else 1)
            seen_by = face_index ^ 1  # the cube face looking at this wall: the direction -normal
            colour = cubes[:, seen_by].mean(axis=0) if cubes is not None else np.zeros(3)
            for a in np.arange(lo[u], hi[u], tile):
                for b in np.arange(lo[v], hi[v], tile):
                    centre = np.zeros(3)
                    centre[axis], centre[u], centre[v] = plane, a + tile / 2, b + tile / 2
                    inside, behind = centre + normal * 1, centre - normal * 1
                    if built.leaf_at(inside) != leaf:
                        continue
                    if not built.leaves[built.leaf_at(behind)].contents & 1:
                        continue
                    corners = []
                    for du, dv in ((0, 0), (0, 1), (1, 1), (1, 0)):
                        p = np.zeros(3)
                        p[axis], p[u], p[v] = plane, a + du * tile, b + dv * tile
                        corners.append(p)
                    # clockwise seen from the front: reverse when (u x v) points along the normal
                    e_u, e_v = np.eye(3)[u], np.eye(3)[v]
                    if np.cross(e_u, e_v) @ normal < 0:
                        corners = corners[::-1]
                    size = int(tile // 16)
                    luxels = encode_linear(np.broadcast_to(colour, (size + 1, size + 1, 3)))
                    out.append(
                        DesignedFace(
                            vertices=tuple(tuple(float(x) for x in c) for c in corners),  # type: ignore[misc]
                            normal=(float(normal[0]), float(normal[1]), float(normal[2])),
                            luxels=luxels,
                            s_axis=tuple(float(x) for x in e_u),  # type: ignore[arg-type]
                            t_axis=tuple(float(x) for x in e_v),  # type: ignore[arg-type]
                            reflectivity=(0.5, 0.5, 0.5),
                        )
                    )
    return out


def sample_map_with_walls() -> bytes:
    """The built-in sample map with walls: every open leaf's box faces that back onto solid, in 32-unit
    tiles, each lit (LDR and HDR) by the mean of its room's ambient cube faces that look at it, so the
    walls are as bright as the cubes say (the sloped wall of room B is left open)."""
    from leafcube.testing.sample import sample_map

    built = sample_map()
    faces: list[DesignedFace] = []
    for leaf in built.leaves:
        if leaf.contents & 1 or leaf.index == 0:
            continue
        faces.extend(_box_walls(built, leaf.index, _SAMPLE_TILE, "ldr"))
    # The HDR side's own cubes for the HDR lightmaps.
    hdr_faces: list[DesignedFace] = []
    for leaf in built.leaves:
        if leaf.contents & 1 or leaf.index == 0:
            continue
        hdr_faces.extend(_box_walls(built, leaf.index, _SAMPLE_TILE, "hdr"))
    merged = [DesignedFace(**{**f.__dict__, "hdr_luxels": h.luxels}) for f, h in zip(faces, hdr_faces, strict=True)]
    return with_faces(built, merged)


if __name__ == "__main__":  # python -m leafcube.testing.faces OUT.bsp: write the walled sample map
    import sys

    from leafcube.sidecar.write import write_file_atomic

    data = sample_map_with_walls()
    target = sys.argv[1] if len(sys.argv) > 1 else "leafcube_sample_walls.bsp"
    write_file_atomic(target, lambda stream: stream.write(data))
