"""Vectorised lookups on sidecar arrays: which leaf holds each point, and its ambient cube.

The arithmetic is the one the sidecar format specifies (:mod:`pipeline.sidecar`), in float64 and
in the same operation order as the JavaScript client, so both give identical bits. Positions are
Source units; cubes are linear RGB, faces +X, -X, +Y, -Y, +Z, -Z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.sidecar.flatten import SidecarArrays


@dataclass(frozen=True)
class LookupResult:
    """``leaf`` int32 [N]; ``lit`` bool [N]; ``cube`` float32 [N, 6, 3] (zeros where unlit)."""

    leaf: np.ndarray
    lit: np.ndarray
    cube: np.ndarray


def find_leaves(arrays: SidecarArrays, points: np.ndarray) -> np.ndarray:
    """The leaf containing each point (float64 [N, 3]): walk from node 0, ``d >= 0`` goes front.

    A point whose plane test is NaN goes to the back child, as ``d >= 0`` is false; the walk is
    bounded by the node count, so it ends for any input.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    planes = arrays.planes.astype(np.float64)
    nodes = arrays.nodes.astype(np.int64)
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    current = np.zeros(len(points), dtype=np.int64)  # >= 0: node; < 0: finished at leaf -1 - value
    active = np.arange(len(points))
    for _ in range(len(nodes)):
        if active.size == 0:
            break
        node = current[active]
        plane = planes[nodes[node, 0]]
        # The order n.x*p.x + n.y*p.y + n.z*p.z - dist is part of the format's contract.
        d = plane[:, 0] * x[active] + plane[:, 1] * y[active] + plane[:, 2] * z[active] - plane[:, 3]
        nxt = np.where(d >= 0, nodes[node, 1], nodes[node, 2])
        current[active] = nxt
        active = active[nxt >= 0]
    if active.size:  # only a malformed tree gets here; readers validate trees before lookups
        current[active] = -1
    return (-1 - current).astype(np.int32)


def sample_cubes(
    arrays: SidecarArrays, points: np.ndarray, leaves: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(lit bool [N], cube float32 [N, 6, 3]) for points already placed in ``leaves``.

    The inverse-squared-distance weighted average over every sample of the leaf's source leaf:
    ``w = 1 / (|p - pos|^2 + 1)``, accumulated in sample order.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    count = len(points)
    ambient = arrays.leafAmbient.astype(np.int64)[leaves]
    source, first, sample_count = ambient[:, 0], ambient[:, 1], ambient[:, 2]
    finite = np.all(np.isfinite(points), axis=1)
    lit = (source >= 0) & (sample_count > 0) & finite
    acc = np.zeros((count, 18), dtype=np.float64)
    sum_w = np.zeros(count, dtype=np.float64)
    bounds = arrays.leafBounds.astype(np.float64)
    colors = np.ldexp(
        arrays.sampleColors.reshape(-1, 18).astype(np.float64),
        np.repeat(arrays.sampleExponents.astype(np.int32), 3, axis=1),
    )  # channel * 2^exponent, exact in float64
    positions = arrays.samplePositions.astype(np.float64)
    rows = np.flatnonzero(lit)
    mins = bounds[source[rows], :3]
    span = bounds[source[rows], 3:] - mins
    k = 0
    while rows.size:
        s = first[rows] + k
        pos = mins + (positions[s] / 255) * span
        delta = points[rows] - pos
        d2 = delta[:, 0] * delta[:, 0] + delta[:, 1] * delta[:, 1] + delta[:, 2] * delta[:, 2]
        w = 1 / (d2 + 1)
        sum_w[rows] += w
        acc[rows] += w[:, None] * colors[s]
        k += 1
        more = sample_count[rows] > k
        rows, mins, span = rows[more], mins[more], span[more]
    cube = np.zeros((count, 18), dtype=np.float32)
    cube[lit] = (acc[lit] / sum_w[lit, None]).astype(np.float32)
    return lit, cube.reshape(count, 6, 3)


def lookup(arrays: SidecarArrays, points: np.ndarray) -> LookupResult:
    """Leaf, lit flag and ambient cube for each point (float64 [N, 3] Source units)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    with np.errstate(invalid="ignore", over="ignore"):  # NaN/inf positions are valid input: unlit
        leaves = find_leaves(arrays, points)
        lit, cube = sample_cubes(arrays, points, leaves)
    return LookupResult(leaves, lit, cube)
