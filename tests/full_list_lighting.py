"""compute_lighting as it was before exact culling and the fast paths: every point over its whole gated list
(leafcube.reference.lighting's ``_gated``), folded term by term under the spec's own conditions
(``_rank_and_fold``), 256 points of one list at a time. The reference the culled and fast paths must equal
bit for bit; for tests only.
"""

from __future__ import annotations

import numpy as np

from leafcube.reference import lighting as L
from leafcube.reference.lookup import lookup
from leafcube.sidecar.arrays import SidecarArrays


def full_list_lighting(
    arrays: SidecarArrays, points: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(cube float32 [N, 18], local lights int32 [N, 4], scores float64 [N, 4], candidates int32 [N]) of
    ``points`` (float64 [N, 3]) under style values ``values`` (float64 [64]); a sidecar with lights."""
    base = lookup(arrays, points)
    n = len(points)
    ambient = base.cube.reshape(n, 18)
    cube, local = ambient.copy(), np.full((n, 4), -1, dtype=np.int32)
    scores, candidates = np.zeros((n, 4)), np.zeros(n, dtype=np.int32)
    lights = L._Lights.from_arrays(arrays)
    assert lights is not None
    row, sky = L._list_rows(lights, base.leaf.astype(np.int64))
    key = (row * 2 + sky) * 2 + base.lit
    finite = np.all(np.isfinite(points), axis=1)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for k in np.unique(key[finite]):
            members = np.flatnonzero(finite & (key == k))
            i = members[0]
            cand = L._gated(lights, int(row[i]), bool(sky[i]), bool(base.lit[i]))
            for part in range(0, len(members), 256) if cand.size else ():
                idx = members[part : part + 256]
                L._rank_and_fold(lights, points[idx], cand, values, ambient[idx], idx, cube, local, scores, candidates)
    return cube, local, scores, candidates
