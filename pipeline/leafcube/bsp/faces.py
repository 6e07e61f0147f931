"""The world's faces, their lightmaps and displacements, as stored (``source-faces-lightmaps.md``).

:func:`read_faces` reads the lumps a geometry preview needs (faces, planes, texinfo, texdata with its
material names, vertexes, edges, surfedges, primitives, dispinfo, disp verts, one lighting lump) and
checks every index between them, so that code building meshes from a :class:`FaceLumps` can index
without checks. Nothing here triangulates or samples: that is :mod:`leafcube.preview`.

Which lumps pair up: the geometry comes from LUMP_FACES (7), or FACES_HDR (58) when 7 is empty (the
Xbox 360 file); the lighting side's ``lightofs`` and ``styles`` come from FACES_HDR (58, else 7) with
LIGHTING_HDR (53), or from FACES (7) with LIGHTING (8). A lighting lump that is empty makes every
``lightofs`` untrusted (a one-sided compile leaves vbsp's defaults there): the faces read as unlit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final

import numpy as np

from leafcube.bsp.ambient import Flavour
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.structs import (
    COLOR_RGB_EXP32,
    DDISPINFO_T,
    DDISPVERT_T,
    DEDGE_T,
    DFACE_T,
    DMODEL_T,
    DPLANE_T,
    DPRIMITIVE_T,
    DTEXDATA_T,
    DVERTEX_T,
    LUMP_DISP_VERTS,
    LUMP_DISPINFO,
    LUMP_EDGES,
    LUMP_FACES,
    LUMP_FACES_HDR,
    LUMP_LIGHTING,
    LUMP_LIGHTING_HDR,
    LUMP_MODELS,
    LUMP_PLANES,
    LUMP_PRIMINDICES,
    LUMP_PRIMITIVES,
    LUMP_SURFEDGES,
    LUMP_TEXDATA,
    LUMP_TEXDATA_STRING_DATA,
    LUMP_TEXDATA_STRING_TABLE,
    LUMP_TEXINFO,
    LUMP_VERTEXES,
    PRIMINDEX_T,
    STRING_TABLE_T,
    SURF_BUMPLIGHT,
    SURFEDGE_T,
    TEXINFO_T,
    lump_name,
)
from leafcube.errors import BspFormatError

NO_STYLE: Final = 255  # an unused styles[] slot
LIGHTING_LUMP: Final[dict[Flavour, int]] = {"hdr": LUMP_LIGHTING_HDR, "ldr": LUMP_LIGHTING}


@dataclass(frozen=True)
class FaceLumps:
    """The face-related lumps of one map, every cross-reference checked.

    ``faces`` are DFACE_T records of the geometry lump (``geometry_lump``), with ``lightofs`` and
    ``styles`` replaced by those of the lighting side read (``lighting_flavour``); ``lightofs`` is -1
    wherever the lighting is not to be trusted. ``lighting`` is that side's lighting lump as bytes
    (uint8; empty when the map has none). ``names[t]`` is texdata t's material name.
    """

    file_name: str
    faces: np.ndarray  # DFACE_T [F]
    geometry_lump: int
    planes: np.ndarray  # DPLANE_T [P]
    texinfo: np.ndarray  # TEXINFO_T [T]
    texdata: np.ndarray  # DTEXDATA_T [D]
    names: tuple[str, ...]  # [D]
    vertexes: np.ndarray  # float32 [V, 3], Source units
    edges: np.ndarray  # uint16 [E, 2]
    surfedges: np.ndarray  # int32 [S]
    models: np.ndarray  # DMODEL_T [M]
    primitives: np.ndarray  # DPRIMITIVE_T
    primindices: np.ndarray  # uint16
    dispinfo: np.ndarray  # DDISPINFO_T
    dispverts: np.ndarray  # DDISPVERT_T
    lighting: np.ndarray  # uint8 [B]
    lighting_flavour: Flavour | None
    warnings: tuple[str, ...] = field(default=())

    def face_vertices(self, face_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The vertex indices of faces ``face_ids``, concatenated in face order, and each face's start
        in that list (int64 [len + 1]). Vertex k of a face: surfedge e = surfedges[firstedge + k];
        edges[e].v[0] when e >= 0, else edges[-e].v[1] (``source-faces-lightmaps.md`` section 1)."""
        f = self.faces[face_ids]
        counts = f["numedges"].astype(np.int64)
        starts = np.zeros(len(f) + 1, dtype=np.int64)
        np.cumsum(counts, out=starts[1:])
        within = np.arange(starts[-1], dtype=np.int64) - np.repeat(starts[:-1], counts)
        edge = self.surfedges[np.repeat(f["firstedge"].astype(np.int64), counts) + within].astype(np.int64)
        verts = np.where(edge >= 0, self.edges[np.abs(edge), 0], self.edges[np.abs(edge), 1]).astype(np.int64)
        return verts, starts

    def luxels_per_map(self, face_ids: np.ndarray) -> np.ndarray:
        """int64 [n]: (size[0] + 1) * (size[1] + 1), the luxels of one lightmap of each face."""
        size = self.faces["LightmapTextureSizeInLuxels"][face_ids].astype(np.int64)
        luxels: np.ndarray = (size[:, 0] + 1) * (size[:, 1] + 1)
        return luxels

    def bump_maps(self, face_ids: np.ndarray) -> np.ndarray:
        """int64 [n]: lightmaps per style, 4 for BUMPLIGHT faces (flat + 3 bump-basis maps), else 1."""
        flags = self.texinfo["flags"][self.faces["texinfo"][face_ids].astype(np.int64)]
        maps: np.ndarray = np.where(flags & SURF_BUMPLIGHT, 4, 1).astype(np.int64)
        return maps


def decode_luxels(raw: np.ndarray) -> np.ndarray:
    """float64 [..., 3] linear light from ColorRGBExp32 bytes ``raw`` (uint8 [..., 4]: r, g, b and a
    signed exponent): ``c * 2^e / 255`` (TexLightToLinear), about 1.0 for full light."""
    records = np.ascontiguousarray(raw, dtype=np.uint8).view(COLOR_RGB_EXP32)[..., 0]
    exponent = records["exponent"].astype(np.int32)[..., None]
    linear: np.ndarray = np.ldexp(records["rgb"].astype(np.float64), exponent) / 255.0
    return linear


def read_faces(bsp: BspFile, lighting: Flavour | None) -> FaceLumps:
    """The face lumps of ``bsp`` with the ``lighting`` side's lightmaps (None: none, every face unlit).

    Raises BspFormatError naming the lump and record when an index points outside its lump.
    """
    warnings: list[str] = []
    geometry_lump = LUMP_FACES if bsp.stored_length(LUMP_FACES) > 0 else LUMP_FACES_HDR
    faces = bsp.lump_array(geometry_lump, DFACE_T).copy()
    light_bytes = np.zeros(0, dtype=np.uint8)
    if lighting is not None:
        light_lump = LIGHTING_LUMP[lighting]
        light_bytes = np.frombuffer(bsp.lump_bytes(light_lump), dtype=np.uint8)
        face_lump = LUMP_FACES if lighting == "ldr" else geometry_lump
        if lighting == "hdr" and bsp.stored_length(LUMP_FACES_HDR) > 0:
            face_lump = LUMP_FACES_HDR
        if face_lump != geometry_lump:
            lit = bsp.lump_array(face_lump, DFACE_T)
            if len(lit) != len(faces):
                raise BspFormatError(
                    f"{bsp.where(face_lump)}: expected one face per face of {lump_name(geometry_lump)} "
                    f"({len(faces)}), found {len(lit)}"
                )
            faces["lightofs"] = lit["lightofs"]
            faces["styles"] = lit["styles"]
        if len(light_bytes) == 0:
            warnings.append(f"{bsp.name}: {lump_name(light_lump)} is empty: no lightmaps")
    if len(light_bytes) == 0:
        faces["lightofs"] = -1  # vbsp's defaults (0) are not offsets into anything
    planes = bsp.lump_array(LUMP_PLANES, DPLANE_T)
    texinfo = bsp.lump_array(LUMP_TEXINFO, TEXINFO_T)
    texdata = bsp.lump_array(LUMP_TEXDATA, DTEXDATA_T)
    vertexes = np.ascontiguousarray(bsp.lump_array(LUMP_VERTEXES, DVERTEX_T)["point"])
    edges = np.ascontiguousarray(bsp.lump_array(LUMP_EDGES, DEDGE_T)["v"])
    surfedges = np.ascontiguousarray(bsp.lump_array(LUMP_SURFEDGES, SURFEDGE_T)["edge"])
    models = bsp.lump_array(LUMP_MODELS, DMODEL_T)
    primitives = bsp.lump_array(LUMP_PRIMITIVES, DPRIMITIVE_T)
    primindices = np.ascontiguousarray(bsp.lump_array(LUMP_PRIMINDICES, PRIMINDEX_T)["index"])
    dispinfo = bsp.lump_array(LUMP_DISPINFO, DDISPINFO_T)
    dispverts = bsp.lump_array(LUMP_DISP_VERTS, DDISPVERT_T)
    names = _material_names(bsp, texdata)
    result = FaceLumps(
        file_name=bsp.name,
        faces=faces,
        geometry_lump=geometry_lump,
        planes=planes,
        texinfo=texinfo,
        texdata=texdata,
        names=names,
        vertexes=vertexes,
        edges=edges,
        surfedges=surfedges,
        models=models,
        primitives=primitives,
        primindices=primindices,
        dispinfo=dispinfo,
        dispverts=dispverts,
        lighting=light_bytes,
        lighting_flavour=lighting if len(light_bytes) else None,
        warnings=tuple(warnings),
    )
    _check(bsp, result)
    return result


def _material_names(bsp: BspFile, texdata: np.ndarray) -> tuple[str, ...]:
    table = bsp.lump_array(LUMP_TEXDATA_STRING_TABLE, STRING_TABLE_T)["offset"]
    data = bsp.lump_bytes(LUMP_TEXDATA_STRING_DATA)
    names: list[str] = []
    for sid in texdata["nameStringTableID"].tolist():
        if not 0 <= sid < len(table) or not 0 <= int(table[sid]) < len(data):
            names.append("")  # a name is for display only: a bad one is not worth refusing the map
            continue
        start = int(table[sid])
        end = data.find(b"\0", start)
        names.append(data[start : end if end >= 0 else len(data)].decode("utf-8", "replace"))
    return tuple(names)


def _first_bad(mask: np.ndarray) -> int | None:
    bad = np.flatnonzero(mask)
    return int(bad[0]) if bad.size else None


def _check(bsp: BspFile, m: FaceLumps) -> None:
    """Every index between the face lumps in range (the first bad record named)."""
    faces = m.faces
    where = bsp.where(m.geometry_lump)
    first = faces["firstedge"].astype(np.int64)
    count = faces["numedges"].astype(np.int64)
    checks: list[tuple[np.ndarray, str]] = [
        (faces["planenum"] >= len(m.planes), f"planenum outside the {len(m.planes)} planes"),
        ((faces["texinfo"] < -1) | (faces["texinfo"] >= len(m.texinfo)), f"texinfo outside -1..{len(m.texinfo) - 1}"),
        ((first < 0) | (count < 0) | (first + count > len(m.surfedges)), f"edges past {len(m.surfedges)} surfedges"),
        ((faces["dispinfo"] < -1) | (faces["dispinfo"] >= len(m.dispinfo)), f"dispinfo outside -1..{len(m.dispinfo)}"),
        (np.any(faces["LightmapTextureSizeInLuxels"] < 0, axis=1), "a negative lightmap size"),
    ]
    for mask, what in checks:
        i = _first_bad(mask)
        if i is not None:
            raise BspFormatError(f"{where}: face {i}: {what}")
    i = _first_bad((m.texinfo["texdata"] < 0) | (m.texinfo["texdata"] >= len(m.texdata)))
    if i is not None:
        raise BspFormatError(f"{bsp.where(LUMP_TEXINFO)}: texinfo {i}: texdata outside the {len(m.texdata)} texdata")
    e = np.abs(m.surfedges.astype(np.int64))
    i = _first_bad(e >= len(m.edges))
    if i is not None:
        raise BspFormatError(f"{bsp.where(LUMP_SURFEDGES)}: surfedge {i}: edge {e[i]} outside the {len(m.edges)} edges")
    i = _first_bad(np.any(m.edges >= len(m.vertexes), axis=1))
    if i is not None:
        raise BspFormatError(f"{bsp.where(LUMP_EDGES)}: edge {i}: a vertex outside the {len(m.vertexes)} vertexes")
    i = _first_bad(~np.all(np.isfinite(m.vertexes), axis=1))
    if i is not None:
        raise BspFormatError(
            f"{bsp.where(LUMP_VERTEXES)}: vertex {i}: expected finite coordinates, got {m.vertexes[i]}"
        )
    _check_lightmaps(bsp, m)
    _check_displacements(bsp, m)


def _check_lightmaps(bsp: BspFile, m: FaceLumps) -> None:
    """Every trusted lightmap run inside its lighting lump (the averages before it and the blocks)."""
    lit = np.flatnonzero((m.faces["lightofs"] >= 0) & (m.faces["texinfo"] >= 0))
    if not lit.size or m.lighting_flavour is None:
        return
    styles = m.faces["styles"][lit]
    nstyles = np.argmax(np.concatenate([styles, np.full((len(lit), 1), NO_STYLE)], axis=1) == NO_STYLE, axis=1)
    ofs = m.faces["lightofs"][lit].astype(np.int64)
    end = ofs + nstyles * m.bump_maps(lit) * m.luxels_per_map(lit) * 4
    i = _first_bad((ofs - 4 * nstyles < 0) | (end > len(m.lighting)))
    if i is not None:
        raise BspFormatError(
            f"{bsp.where(LIGHTING_LUMP[m.lighting_flavour])}: face {lit[i]}: expected its lightmaps at bytes "
            f"{ofs[i]}..{end[i]}, the lump holds {len(m.lighting)}"
        )


def _check_displacements(bsp: BspFile, m: FaceLumps) -> None:
    """Every displacement: power 2..4, its verts inside lump 33, and a base face of 4 edges."""
    if not len(m.dispinfo):
        return
    info = m.dispinfo
    power = info["power"].astype(np.int64)
    where = bsp.where(LUMP_DISPINFO)
    i = _first_bad((power < 2) | (power > 4))
    if i is not None:
        raise BspFormatError(f"{where}: displacement {i}: expected power 2..4, found {power[i]}")
    start = info["DispVertStart"].astype(np.int64)
    i = _first_bad((start < 0) | (start + ((1 << power) + 1) ** 2 > len(m.dispverts)))
    if i is not None:
        raise BspFormatError(
            f"{where}: displacement {i}: its {((1 << power[i]) + 1) ** 2} verts from {start[i]} run past "
            f"the {len(m.dispverts)} of {lump_name(LUMP_DISP_VERTS)}"
        )
    finite = np.isfinite(m.dispverts["vector"]).all(axis=1) & np.isfinite(m.dispverts["dist"])
    i = _first_bad(~finite)
    if i is not None:
        raise BspFormatError(f"{bsp.where(LUMP_DISP_VERTS)}: disp vert {i}: expected a finite offset")
    i = _first_bad(~np.isfinite(info["startPosition"]).all(axis=1))
    if i is not None:
        raise BspFormatError(f"{where}: displacement {i}: expected a finite startPosition")
    disp_faces = np.flatnonzero(m.faces["dispinfo"] >= 0)
    i = _first_bad(m.faces["numedges"][disp_faces] != 4)
    if i is not None:
        face = int(disp_faces[i])
        raise BspFormatError(
            f"{bsp.where(m.geometry_lump)}: face {face}: a displacement's base face has 4 edges, "
            f"found {m.faces['numedges'][face]}"
        )
