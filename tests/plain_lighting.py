"""A plain, per-point reading of the spec's "Lighting at a point" (pipeline/leafcube/sidecar/__init__.py).

Written from the docstring with Python floats and loops, sharing nothing with leafcube.reference.lighting
but the 1.0 lookup it starts from, so that the vectorised code has something independent to
agree with. Slow; for tests only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from leafcube.reference.lookup import lookup
from leafcube.sidecar.arrays import SidecarArrays


@dataclass(frozen=True)
class PlainLighting:
    leaf: int
    lit: bool
    lights: list[int]  # local lights by rank
    scores: list[float]
    cube: list[float]  # 18 folded values, float32-rounded
    candidates: int


def plain_lighting(arrays: SidecarArrays, point: tuple[float, float, float], sv: list[float]) -> PlainLighting:
    x, y, z = (float(v) for v in point)
    base = lookup(arrays, np.array([[x, y, z]]))
    leaf, lit = int(base.leaf[0]), bool(base.lit[0])
    cube0 = [float(v) for v in base.cube[0].ravel()]
    if not all(math.isfinite(v) for v in (x, y, z)) or arrays.lightParams is None or len(arrays.lightParams) == 0:
        return PlainLighting(leaf, lit, [], [], cube0, 0)
    assert arrays.leafVis is not None and arrays.clusterLights is not None and arrays.visibleLights is not None
    assert arrays.lightInfo is not None
    cluster, flags = int(arrays.leafVis[leaf][0]), int(arrays.leafVis[leaf][1])
    clusters = len(arrays.clusterLights) - 1
    row = cluster + 1 if 0 <= cluster < clusters else 0
    first, count = (int(v) for v in arrays.clusterLights[row])
    found: list[tuple[float, int, tuple[float, float, float], tuple[float, float, float]]] = []
    for j in (int(v) for v in arrays.visibleLights[first : first + count]):
        kind, style, lflags = (int(v) for v in arrays.lightInfo[j])
        p = [float(v) for v in arrays.lightParams[j]]
        ox, oy, oz, r, g, b, nx, ny, nz = p[:9]
        stopdot, stopdot2, exponent, radius, constant, linear, quadratic = p[9:]
        if kind == 3 and flags & 5 == 0:
            continue
        if lflags & 1 and lit:
            continue
        s = sv[style]
        if kind == 3:
            ux, uy, uz = -nx, -ny, -nz
            k = s
        else:
            dx, dy, dz = ox - x, oy - y, oz - z
            d2 = dx * dx + dy * dy + dz * dz
            if d2 == 0:
                continue
            d = math.sqrt(d2)
            ux, uy, uz = dx / d, dy / d, dz / d
            if radius > 0 and d > radius:
                continue
            if kind in (1, 2):
                den = constant + linear * d + quadratic * d2
                if not den > 0:
                    continue
                att = 1 / den
            else:
                att = 1 / max(1.0, d2)
            if kind == 1:
                k = s * att
            elif kind == 2:
                dot = -(ux * nx + uy * ny + uz * nz)
                if dot <= stopdot2:
                    continue
                if dot >= stopdot:
                    cone = 1.0
                else:
                    t = (dot - stopdot2) / (stopdot - stopdot2)
                    cone = t if exponent == 1 else t**exponent
                k = s * att * cone
            else:
                e = -(ux * nx + uy * ny + uz * nz)
                if e <= 0.01:  # the spec's surface cut (ON_EPSILON / 10)
                    continue
                k = s * att * e
        colour = (r * k, g * k, b * k)
        score = 0.299 * colour[0] + 0.587 * colour[1] + 0.114 * colour[2]
        if not score > 0:
            continue
        found.append((score, j, (ux, uy, uz), colour))
    ranked = sorted(found, key=lambda c: (-c[0], c[1]))
    local = ranked[:4]
    chosen = {c[1] for c in local}
    acc = list(cube0)
    for _score, j, (ux, uy, uz), colour in found:  # list order
        if j in chosen:
            continue
        for f, t in enumerate((ux, -ux, uy, -uy, uz, -uz)):
            if t > 0:
                for ch in range(3):
                    acc[3 * f + ch] += colour[ch] * t
    folded = [float(np.float32(v)) for v in acc]
    return PlainLighting(leaf, lit, [c[1] for c in local], [c[0] for c in local], folded, len(found))
