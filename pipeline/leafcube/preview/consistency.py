"""A check of the whole pipeline against the walls: do the ambient cubes agree with the lightmaps around them?

The leaf ambient cubes and the lightmaps come from one VRAD run: a cube face's brightness follows the brightness
of the surfaces seen in that direction times their reflectivity (``dtexdata_t.reflectivity``). For up to
``max_samples`` ambient samples of the map's chosen flavour, rays are cast over the sphere from the sample's
position against the preview mesh (every drawn world face, displacements too); each ray's value is the
reflectivity-weighted mean lightmap brightness of the face it hits first (style 0, flat sub-map, all luxels;
luminance 0.2126 r + 0.7152 g + 0.0722 b of ``c * 2^e / 255`` times the texdata's reflectivity luminance). A cube
face's estimate is the cosine-weighted mean of the values of the rays in its hemisphere (rays that leave the world
or hit nothing drawn, such as sky, left out). The agreement is Spearman's rank correlation between the cube faces'
luminance and the estimates, over every (sample, face) pair, and per face direction.

A diagnostic, not a pass/fail test: low agreement points at what the preview does not model (sky light, static
props and brush entities that VRAD saw but the preview leaves out, bump maps, styles) or at a pipeline bug.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Final

import numpy as np

from leafcube.bsp.faces import FaceLumps, decode_luxels, read_faces
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.world import FlavourChoice, read_world
from leafcube.preview.build import lighting_flavour
from leafcube.preview.mesh import build_mesh, style0_offsets

LUMA: Final = np.array([0.2126, 0.7152, 0.0722])
FACE_AXES: Final = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64)
FACE_NAMES: Final = ("+X", "-X", "+Y", "-Y", "+Z", "-Z")


@dataclass(frozen=True)
class Consistency:
    """Agreement of one map's cubes with its walls (NaN where there was nothing to correlate)."""

    map_name: str
    flavour: str | None
    samples: int  # ambient samples used
    pairs: int  # (sample, face) pairs with an estimate
    spearman: float  # over every pair
    per_face: tuple[float, ...]  # +X -X +Y -Y +Z -Z
    escaped: float  # share of rays that hit nothing drawn (sky, leaks, brush entities left out)
    note: str = ""


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rank correlation (average ranks for ties); NaN with fewer than 3 pairs or a constant side."""
    if len(a) < 3:
        return float("nan")

    def ranks(x: np.ndarray) -> np.ndarray:
        order = np.argsort(x, kind="stable")
        r = np.empty(len(x))
        r[order] = np.arange(len(x), dtype=np.float64)
        _, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
        sums = np.bincount(inverse, weights=r)
        out: np.ndarray = (sums / counts)[inverse]
        return out

    ra, rb = ranks(a), ranks(b)
    if ra.std() == 0 or rb.std() == 0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


def sphere_directions(count: int) -> np.ndarray:
    """float64 [count, 3] unit vectors spread evenly over the sphere (a Fibonacci lattice)."""
    k = np.arange(count) + 0.5
    z = 1 - 2 * k / count
    r = np.sqrt(1 - z * z)
    phi = np.pi * (3 - np.sqrt(5)) * k
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def first_hits(origins: np.ndarray, dirs: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """int64 [R]: the triangle each ray hits first (Moller-Trumbore, both sides), -1 for none. Chunked so that
    the ray x triangle temporaries stay small."""
    e1, e2 = (b - a).astype(np.float32), (c - a).astype(np.float32)
    a32 = a.astype(np.float32)
    out = np.full(len(origins), -1, dtype=np.int64)
    chunk = max(1, 2_000_000 // max(len(a), 1))
    for lo in range(0, len(origins), chunk):
        o = origins[lo : lo + chunk, None, :].astype(np.float32)
        d = dirs[lo : lo + chunk, None, :].astype(np.float32)
        p = np.cross(d, e2[None])
        det = np.einsum("rtk,tk->rt", p, e1)
        inv = np.where(np.abs(det) > 1e-9, 1 / np.where(det == 0, 1, det), 0)
        s = o - a32[None]
        u = np.einsum("rtk,rtk->rt", s, p) * inv
        q = np.cross(s, e1[None])
        v = np.einsum("rk,rtk->rt", d[:, 0], q) * inv
        t = np.einsum("rtk,tk->rt", q, e2) * inv
        ok = (inv != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-3)
        t = np.where(ok, t, np.inf)
        best = np.argmin(t, axis=1)
        hit = np.isfinite(t[np.arange(len(t)), best])
        out[lo : lo + chunk] = np.where(hit, best, -1)
    return out


def face_values(m: FaceLumps, face_ids: np.ndarray) -> np.ndarray:
    """float64 per face: mean style-0 flat luxel luminance times the texdata's reflectivity luminance (NaN: no
    lightmap)."""
    out = np.full(len(face_ids), np.nan)
    base = style0_offsets(m, face_ids)
    luxels = m.luxels_per_map(face_ids)
    refl = m.texdata["reflectivity"][m.texinfo["texdata"][m.faces["texinfo"][face_ids]]].astype(np.float64) @ LUMA
    for k in np.flatnonzero(base >= 0).tolist():
        raw = m.lighting[base[k] : base[k] + 4 * luxels[k]].reshape(-1, 4)
        out[k] = float((decode_luxels(raw) @ LUMA).mean()) * refl[k]
    return out


def check_map(
    path: str | os.PathLike[str],
    *,
    flavour: FlavourChoice = "auto",
    max_samples: int = 200,
    rays: int = 64,
    seed: int = 0,
) -> Consistency:
    """The agreement of ``path``'s ambient cubes with its lightmaps (see the module docstring)."""
    world = read_world(path, flavour)
    name = world.file_name
    side = world.ambient
    with BspFile(path) as bsp:
        lumps = read_faces(bsp, lighting_flavour(bsp, world.flavour, []))
    nan6 = (float("nan"),) * 6
    if side is None or lumps.lighting_flavour is None:
        why = "no ambient cubes" if side is None else "no lightmaps"
        return Consistency(name, world.flavour, 0, 0, float("nan"), nan6, float("nan"), why)
    mesh = build_mesh(lumps)
    if not len(mesh.triangles):
        return Consistency(name, world.flavour, 0, 0, float("nan"), nan6, float("nan"), "no drawn faces")
    faces = np.unique(mesh.triangle_face)
    value_of_face = dict(zip(faces.tolist(), face_values(lumps, faces).tolist(), strict=True))
    tri_value = np.array([value_of_face[f] for f in mesh.triangle_face.tolist()])
    # Sample positions: the owner leaf's bounds and the quantised position; cubes c * 2^e.
    bounds = world.leaf_bounds.astype(np.float64)
    own = np.flatnonzero(side.counts > 0)
    leaf = np.repeat(own, side.counts[own])
    index = (
        np.concatenate([np.arange(f, f + c) for f, c in zip(side.firsts[own], side.counts[own], strict=True)])
        if len(own)
        else np.zeros(0, int)
    )
    samples = side.samples[index]
    quant = np.stack([samples["x"], samples["y"], samples["z"]], axis=1).astype(np.float64)
    lo, hi = bounds[leaf, :3], bounds[leaf, 3:]
    pos = lo + quant / 255 * (hi - lo)
    if side.layout != "indexed":  # one cube per leaf, its position (0, 0, 0) meaningless: the leaf's centre
        pos = (lo + hi) / 2
    cube = np.ldexp(
        samples["cube"]["color"]["rgb"].astype(np.float64),
        samples["cube"]["color"]["exponent"][..., None].astype(np.int32),
    )
    cube_luma = cube @ LUMA  # [S, 6]
    # All-black samples (unlit, placeholders) say nothing; nor do solid leaves' (the old layouts give every leaf,
    # solid ones too, a cube).
    keep = np.flatnonzero((cube_luma.sum(axis=1) > 0) & ((world.leaf_contents[leaf] & 1) == 0))
    rng = np.random.default_rng(seed)
    if len(keep) > max_samples:
        keep = np.sort(rng.choice(keep, max_samples, replace=False))
    pos, cube_luma = pos[keep], cube_luma[keep]
    if not len(pos):
        return Consistency(name, world.flavour, 0, 0, float("nan"), nan6, float("nan"), "no lit samples")
    dirs = sphere_directions(rays)
    origins = np.repeat(pos, rays, axis=0)
    ray_dirs = np.tile(dirs, (len(pos), 1))
    p = mesh.positions.astype(np.float64)
    t = mesh.triangles.astype(np.int64)
    hit = first_hits(origins, ray_dirs, p[t[:, 0]], p[t[:, 1]], p[t[:, 2]])
    value = np.where(hit >= 0, tri_value[np.maximum(hit, 0)], np.nan).reshape(len(pos), rays)
    weight = np.maximum(dirs @ FACE_AXES.T, 0)  # [rays, 6] cosine weights per cube face
    have = np.isfinite(value)
    wsum = np.einsum("sr,rf->sf", have.astype(np.float64), weight)
    estimate = np.einsum("sr,rf->sf", np.where(have, value, 0), weight) / np.where(wsum > 0, wsum, 1)
    valid = wsum > 0.25 * weight.sum(axis=0)[None, :]  # at least a quarter of the hemisphere seen
    per_face = tuple(spearman(cube_luma[valid[:, f], f], estimate[valid[:, f], f]) for f in range(6))
    overall = spearman(cube_luma[valid], estimate[valid])
    return Consistency(name, world.flavour, len(pos), int(valid.sum()), overall, per_face, float(1 - have.mean()))


def format_table(results: list[Consistency]) -> str:
    """A Markdown table of ``results``, one map a row."""
    head = "| map | flavour | samples | pairs | Spearman | " + " | ".join(FACE_NAMES) + " | rays escaping | note |"
    rule = "|" + "---|" * (head.count("|") - 1)
    rows = [head, rule]
    for r in results:
        cells = [f"{x:+.2f}" if np.isfinite(x) else "-" for x in (r.spearman, *r.per_face)]
        esc = f"{100 * r.escaped:.0f}%" if np.isfinite(r.escaped) else "-"
        rows.append(
            f"| {r.map_name} | {r.flavour or '-'} | {r.samples} | {r.pairs} | "
            + " | ".join(cells)
            + f" | {esc} | {r.note} |"
        )
    return "\n".join(rows)
