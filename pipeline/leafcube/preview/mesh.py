"""The world model's drawable faces as one triangle mesh with flat normals and lightmap vertex colours.

Rules (``source-faces-lightmaps.md``):

- Drawn: faces of the world model (models[0]) with a texinfo, at least 3 edges, and none of the texinfo
  flags in :data:`LEFT_OUT` (sky, 2-D sky, nodraw, trigger, hint, skip): sky and tool faces are left out,
  not marked. Faces of brush entities (models[1:]) only when asked for (:class:`BrushEntity`), by the same
  rule, placed by the entity's AngleMatrix(angles) and origin (their lightmaps read in model space).
- Brush faces: a fan, or the face's triangle-list primitive when it has one; positions, the plane normal
  as stored. Displacements: the (2^p+1)^2 grid on the base face (start corner nearest startPosition),
  each vertex ``flat + vector * dist``, builddisp.cpp's alternating diagonals, area-weighted normals.
- Colour: style 0's flat lightmap (sub-map 0), bilinear at the vertex's luxel position (brush faces:
  ``s = P . lightmapVecs[0] + w - mins``; displacements: ``s = U j / N, t = V i / N``), decoded
  ``c * 2^e / 255``. A face with no style-0 light (lightofs -1) is black; a NOLIGHT face VRAD skipped
  (lightofs -1 on an unlit material such as water) and every face of a map without lightmaps is
  :data:`GREY`.

Triangles keep Source's winding (clockwise seen from the front); the glTF writer reverses them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Final

import numpy as np

from leafcube.bsp.faces import NO_STYLE, FaceLumps, decode_luxels
from leafcube.bsp.structs import (
    SURF_HINT,
    SURF_NODRAW,
    SURF_NOLIGHT,
    SURF_SKIP,
    SURF_SKY,
    SURF_SKY2D,
    SURF_TRIGGER,
)

LEFT_OUT: Final = SURF_SKY | SURF_SKY2D | SURF_NODRAW | SURF_TRIGGER | SURF_HINT | SURF_SKIP
GREY: Final = 0.5  # linear colour of faces without lightmaps (a map VRAD did not light, NOLIGHT materials)


@dataclass(frozen=True)
class PreviewMesh:
    """Triangles in Source coordinates and units, clockwise seen from the front.

    ``positions``, ``normals`` and ``colors`` (linear light) are float32 [N, 3]; ``triangles`` uint32
    [T, 3] index them; ``triangle_face`` int32 [T] is the face each triangle came from.
    """

    positions: np.ndarray
    normals: np.ndarray
    colors: np.ndarray
    triangles: np.ndarray
    triangle_face: np.ndarray
    brush_faces: int
    displacements: int
    left_out: int  # world faces not drawn (sky, tools, no texinfo, under 3 edges)
    lit: bool  # whether colours come from lightmaps (False: grey, a map without them)
    warnings: tuple[str, ...] = field(default=())
    entities: int = 0  # brush entities drawn besides the world


@dataclass(frozen=True)
class BrushEntity:
    """An entity drawing brush model ``model`` (its ``"model" "*k"``) at ``origin`` (Source units) turned by
    ``angles`` (pitch, yaw, roll degrees)."""

    model: int
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angles: tuple[float, float, float] = (0.0, 0.0, 0.0)


def brush_entities(entities: Sequence[Mapping[str, str]], model_count: int) -> list[BrushEntity]:
    """The entities whose ``model`` is ``*k`` with 1 <= k < ``model_count``, in lump order; an origin or
    angles that is not three numbers reads as zeros."""

    def vec(text: str | None) -> tuple[float, float, float]:
        parts = (text or "").split()
        try:
            x, y, z = (float(p) for p in parts)
        except ValueError:
            return (0.0, 0.0, 0.0)
        return (x, y, z) if all(np.isfinite((x, y, z))) else (0.0, 0.0, 0.0)

    out = []
    for entity in entities:
        model = entity.get("model", "")
        if model.startswith("*") and model[1:].isdigit() and 1 <= int(model[1:]) < model_count:
            out.append(BrushEntity(int(model[1:]), vec(entity.get("origin")), vec(entity.get("angles"))))
    return out


def drawn_world_faces(m: FaceLumps, model: int = 0) -> np.ndarray:
    """int64 indices of model ``model``'s faces (0: the world) drawn by the rule above, in lump order."""
    if not 0 <= model < len(m.models):
        return np.zeros(0, dtype=np.int64)
    first, count = int(m.models[model]["firstface"]), int(m.models[model]["numfaces"])
    ids = np.arange(max(first, 0), min(first + count, len(m.faces)), dtype=np.int64)
    f = m.faces[ids]
    tex = f["texinfo"].astype(np.int64)
    flags = np.where(tex >= 0, m.texinfo["flags"][np.maximum(tex, 0)], LEFT_OUT) if len(m.texinfo) else LEFT_OUT
    keep = (tex >= 0) & ((flags & LEFT_OUT) == 0) & (f["numedges"] >= 3)
    return ids[keep]


def style0_offsets(m: FaceLumps, ids: np.ndarray) -> np.ndarray:
    """int64 byte offset of each face's style-0 flat lightmap in ``m.lighting``, -1 when it has none."""
    styles = m.faces["styles"][ids].astype(np.int64)
    ofs = m.faces["lightofs"][ids].astype(np.int64)
    slot = np.argmax(styles == 0, axis=1)
    # styles fill from slot 0 and the first 255 ends the list: a 0 after a 255 is not a style.
    used = np.cumprod(styles != NO_STYLE, axis=1).astype(bool)
    has = np.any((styles == 0) & used, axis=1) & (ofs >= 0)
    out = ofs + slot * m.bump_maps(ids) * m.luxels_per_map(ids) * 4
    return np.where(has, out, -1)


def sample_lightmaps(
    m: FaceLumps, base: np.ndarray, width: np.ndarray, height: np.ndarray, s: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """float64 [n, 3]: bilinear samples of flat lightmaps at luxel coordinates (s, t) (luxel (i, j) is
    centred at s = i, t = j; clamped to the edge luxels, as a texture sampled at ((s + 0.5) / w,
    (t + 0.5) / h) with clamp-to-edge). ``base`` is each sample's lightmap byte offset, ``width`` and
    ``height`` its luxel counts; rows with base -1 give 0."""
    ok = base >= 0
    w, h = width.astype(np.int64), height.astype(np.int64)
    x = np.clip(s, 0.0, np.maximum(w - 1, 0))
    y = np.clip(t, 0.0, np.maximum(h - 1, 0))
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    b = np.where(ok, base, 0)
    lut = m.lighting

    def luxel(xi: np.ndarray, yi: np.ndarray) -> np.ndarray:
        at = b + (yi * w + xi) * 4
        if not len(lut):
            return np.zeros((len(at), 3))
        return decode_luxels(lut[np.clip(at[:, None] + np.arange(4), 0, len(lut) - 1)])

    top = luxel(x0, y0) * (1 - fx) + luxel(x1, y0) * fx
    bottom = luxel(x0, y1) * (1 - fx) + luxel(x1, y1) * fx
    out: np.ndarray = top * (1 - fy) + bottom * fy
    out[~ok] = 0.0
    return out


def _brush_faces(m: FaceLumps, ids: np.ndarray, lit: bool) -> tuple[np.ndarray, ...]:
    verts, starts = m.face_vertices(ids)
    counts = np.diff(starts)
    positions = m.vertexes[verts].astype(np.float64)
    f = m.faces[ids]
    normals = np.repeat(m.planes["normal"][f["planenum"].astype(np.int64)].astype(np.float64), counts, axis=0)
    # Fans (v0, v[k], v[k+1]) for k = 1..n-2, every face at once.
    tris_per = counts - 2
    tri_face = np.repeat(np.arange(len(ids)), tris_per)
    k = np.arange(tris_per.sum()) - np.repeat(np.cumsum(tris_per) - tris_per, tris_per) + 1
    base = starts[:-1][tri_face]
    tris = np.stack([base, base + k, base + k + 1], axis=1)
    _use_primitives(m, f, starts, tri_face, tris)
    colors = np.full((len(verts), 3), GREY)
    if lit:
        tex = m.texinfo[f["texinfo"].astype(np.int64)]
        vecs = np.repeat(tex["lightmapVecs"].astype(np.float64), counts, axis=0)  # [n, 2, 4]
        mins = np.repeat(f["LightmapTextureMinsInLuxels"].astype(np.float64), counts, axis=0)
        st = np.einsum("nj,nij->ni", positions, vecs[:, :, :3]) + vecs[:, :, 3] - mins
        size = f["LightmapTextureSizeInLuxels"].astype(np.int64) + 1
        offsets = style0_offsets(m, ids)
        sampled = sample_lightmaps(
            m, np.repeat(offsets, counts), np.repeat(size[:, 0], counts), np.repeat(size[:, 1], counts),
            st[:, 0], st[:, 1],
        )  # fmt: skip
        nolight = np.repeat((tex["flags"] & SURF_NOLIGHT) != 0, counts) & (np.repeat(offsets, counts) < 0)
        colors = np.where(nolight[:, None], GREY, sampled)
    return positions, normals, colors, tris, ids[tri_face]


def _use_primitives(m: FaceLumps, f: np.ndarray, starts: np.ndarray, tri_face: np.ndarray, tris: np.ndarray) -> None:
    """Replace the fan of each face that has a valid triangle-list primitive by that list (in place)."""
    prim_faces = np.flatnonzero((f["numPrims"] & 0x7FFF) > 0)
    if not prim_faces.size or not len(m.primitives):
        return
    first_tri = np.searchsorted(tri_face, prim_faces)
    for face, t0 in zip(prim_faces.tolist(), first_tri.tolist(), strict=True):
        p = int(f["firstPrimID"][face])
        n = int(f["numedges"][face])
        if p >= len(m.primitives):
            continue
        prim = m.primitives[p]
        lo, cnt = int(prim["firstIndex"]), int(prim["indexCount"])
        if prim["type"] != 0 or cnt != 3 * (n - 2) or lo + cnt > len(m.primindices):
            continue  # only a triangle list covering the face replaces its fan
        local = m.primindices[lo : lo + cnt].astype(np.int64)
        if np.any(local >= n):
            continue
        tris[t0 : t0 + n - 2] = starts[face] + local.reshape(-1, 3)


def displacement_grid(m: FaceLumps, disp_faces: np.ndarray) -> tuple[np.ndarray, ...]:
    """Positions float64 [n, W*W, 3], each face's power, its rotated base corners [n, 4, 3] and grid
    ``(i, j)`` for displacement faces ``disp_faces`` of one power (builddisp.cpp GenerateDispSurf)."""
    info = m.dispinfo[m.faces["dispinfo"][disp_faces].astype(np.int64)]
    power = int(info["power"][0])
    n = 1 << power
    w = n + 1
    verts, _ = m.face_vertices(disp_faces)
    corners = m.vertexes[verts].astype(np.float64).reshape(-1, 4, 3)
    start = np.argmin(np.linalg.norm(corners - info["startPosition"][:, None, :], axis=2), axis=1)
    roll = (start[:, None] + np.arange(4)) % 4
    c = np.take_along_axis(corners, roll[:, :, None], axis=1)
    i, j = np.divmod(np.arange(w * w), w)
    a, b = (i / n)[None, :, None], (j / n)[None, :, None]
    left = c[:, 0:1] + (c[:, 1:2] - c[:, 0:1]) * a
    right = c[:, 3:4] + (c[:, 2:3] - c[:, 3:4]) * a
    flat = left + (right - left) * b
    dv = m.dispverts[info["DispVertStart"].astype(np.int64)[:, None] + np.arange(w * w)]
    positions = flat + dv["vector"].astype(np.float64) * dv["dist"].astype(np.float64)[..., None]
    return positions, np.full(len(disp_faces), power), c, i, j


def grid_triangles(power: int) -> np.ndarray:
    """int64 [2 * 4^p, 3]: builddisp.cpp's triangles of a (2^p+1)^2 grid, clockwise from the front."""
    n = 1 << power
    w = n + 1
    ci, cj = np.divmod(np.arange(n * n), n)
    q = ci * w + cj
    odd = (q % 2 == 1)[:, None]
    first = np.where(odd, np.stack([q, q + w, q + 1], 1), np.stack([q, q + w, q + w + 1], 1))
    second = np.where(odd, np.stack([q + 1, q + w, q + w + 1], 1), np.stack([q, q + w + 1, q + 1], 1))
    return np.stack([first, second], axis=1).reshape(-1, 3)


def _displacements(m: FaceLumps, ids: np.ndarray, lit: bool) -> tuple[np.ndarray, ...]:
    parts: list[tuple[np.ndarray, ...]] = []
    powers = m.dispinfo["power"][m.faces["dispinfo"][ids].astype(np.int64)]
    offset = 0
    for power in sorted({int(p) for p in powers.tolist()}):
        group = ids[powers == power]
        positions, _, _, gi, gj = displacement_grid(m, group)
        count, per = positions.shape[:2]
        n = 1 << power
        tris = grid_triangles(power)
        all_tris = (tris[None] + (np.arange(count) * per)[:, None, None]).reshape(-1, 3)
        flat_pos = positions.reshape(-1, 3)
        a, b, c = (flat_pos[all_tris[:, k]] for k in range(3))
        tn = -np.cross(b - a, c - a)  # clockwise from the front: the cross product points behind
        normals = np.zeros_like(flat_pos)
        for k in range(3):
            np.add.at(normals, all_tris[:, k], tn)
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        plane = m.planes["normal"][m.faces["planenum"][group].astype(np.int64)].astype(np.float64)
        normals = np.where(length > 1e-12, normals / np.maximum(length, 1e-300), np.repeat(plane, per, axis=0))
        colors = np.full((len(flat_pos), 3), GREY)
        if lit:
            size = m.faces["LightmapTextureSizeInLuxels"][group].astype(np.int64)
            s = (size[:, 0:1] * gj[None, :] / n).reshape(-1)
            t = (size[:, 1:2] * gi[None, :] / n).reshape(-1)
            offsets = np.repeat(style0_offsets(m, group), per)
            colors = sample_lightmaps(m, offsets, np.repeat(size[:, 0] + 1, per), np.repeat(size[:, 1] + 1, per), s, t)
        parts.append((flat_pos, normals, colors, all_tris + offset, np.repeat(group, len(tris))))
        offset += len(flat_pos)
    if not parts:
        empty = np.zeros((0, 3))
        return empty, empty, empty, np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(5))


def build_mesh(m: FaceLumps, entities: Sequence[BrushEntity] = ()) -> PreviewMesh:
    """The preview mesh of the world model of ``m``, and of ``entities``' brush models when given (the rules in
    the module docstring). The world comes first, then each entity in order (brush faces, then displacements)."""
    from leafcube.sidecar.props import angle_matrix  # Source's AngleMatrix, declared once

    warnings: list[str] = []
    lit = m.lighting_flavour is not None
    if not lit:
        warnings.append(f"{m.file_name}: no lightmaps (lighting lumps 8 and 53 empty or not chosen): grey geometry")
    parts: list[tuple[np.ndarray, ...]] = []
    brush_count = disp_count = 0
    offset = 0
    for placed in [BrushEntity(0), *entities]:
        drawn = drawn_world_faces(m, placed.model)
        is_disp = m.faces["dispinfo"][drawn] >= 0
        brush_count += int((~is_disp).sum())
        disp_count += int(is_disp.sum())
        for pos, nrm, col, tris, faces in (
            _brush_faces(m, drawn[~is_disp], lit),
            _displacements(m, drawn[is_disp], lit),
        ):
            if placed.model != 0:  # colours were taken in model space, where VRAD's luxels are
                rot = angle_matrix(np.array(placed.angles))[0]
                pos = pos @ rot.T + np.asarray(placed.origin)
                nrm = nrm @ rot.T
            parts.append((pos, nrm, col, tris + offset, faces))
            offset += len(pos)
    world_faces = int(m.models[0]["numfaces"]) if len(m.models) else 0
    cat = [np.concatenate([p[k] for p in parts]) for k in range(5)]
    return PreviewMesh(
        positions=cat[0].astype(np.float32),
        normals=cat[1].astype(np.float32),
        colors=cat[2].astype(np.float32),
        triangles=cat[3].astype(np.uint32),
        triangle_face=cat[4].astype(np.int32),
        brush_faces=brush_count,
        displacements=disp_count,
        left_out=world_faces - len(drawn_world_faces(m)),
        lit=lit,
        warnings=tuple(warnings),
        entities=len(entities),
    )
