"""Deterministic point sets (float64 (N, 3) arrays) for a PlainBsp."""

from __future__ import annotations

import numpy as np


def random_points(bsp, n: int = 20000, seed: int = 0) -> np.ndarray:
    """n points uniform within model 0's bounds."""
    mins, maxs = bsp.world_bounds()
    rng = np.random.default_rng(seed)
    return rng.uniform(np.asarray(mins, dtype=np.float64), np.asarray(maxs, dtype=np.float64), size=(n, 3))


def _plane_axis(normal, plane_type: int) -> int | None:
    if plane_type in (0, 1, 2):
        return plane_type
    for axis in range(3):
        others = [normal[a] for a in range(3) if a != axis]
        if abs(normal[axis]) == 1.0 and others == [0.0, 0.0]:
            return axis
    return None


def split_plane_points(bsp, per_node: int = 4, seed: int = 0) -> np.ndarray:
    """Points exactly on the axial splitting planes of reachable nodes, plus node bounding-box corners.

    For each reachable node with an axial plane: `per_node` points whose coordinate on that axis is
    exactly the plane's dist (float32 value as float64; negated for a -1 normal) and whose other two
    coordinates are uniform within the node's int16 bounds.  Then the 8 corners of every reachable
    node's bounds (deduplicated, sorted).
    """
    rng = np.random.default_rng(seed)
    on_plane = []
    corners = set()
    for n in bsp.reachable_nodes():
        planenum, _c0, _c1, mins, maxs = bsp.nodes[n]
        nx, ny, nz, dist, ptype = bsp.planes[planenum]
        normal = (nx, ny, nz)
        for cx in (mins[0], maxs[0]):
            for cy in (mins[1], maxs[1]):
                for cz in (mins[2], maxs[2]):
                    corners.add((float(cx), float(cy), float(cz)))
        axis = _plane_axis(normal, ptype)
        if axis is None or normal[axis] == 0.0:
            continue
        coord = dist if normal[axis] == 1.0 else (-dist if normal[axis] == -1.0 else dist / normal[axis])
        pts = rng.uniform(np.asarray(mins, dtype=np.float64), np.asarray(maxs, dtype=np.float64), size=(per_node, 3))
        pts[:, axis] = coord
        on_plane.append(pts)
    parts = on_plane
    if corners:
        parts = [*on_plane, np.array(sorted(corners), dtype=np.float64)]
    if not parts:
        return np.zeros((0, 3), dtype=np.float64)
    return np.concatenate(parts, axis=0)


def entity_points(bsp) -> np.ndarray:
    """Entity origins as an (N, 3) float64 array ((0, 3) if none)."""
    origins = bsp.entity_origins()
    if not origins:
        return np.zeros((0, 3), dtype=np.float64)
    return np.asarray(origins, dtype=np.float64).reshape(-1, 3)
