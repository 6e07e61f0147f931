"""Vectorised lookups on sidecar arrays: which leaf holds each point, whether it is in solid, and its
ambient cube.

The arithmetic is the one the sidecar format specifies (:mod:`leafcube.sidecar`), in float64 and
in the same operation order as the JavaScript client, so both give identical bits. Positions are
Source units; cubes are linear RGB, faces +X, -X, +Y, -Y, +Z, -Z.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.format import CONTENTS_SOLID  # the spec's "Leaf contents"

CHUNK = 1 << 12  # points per pass: keeps the per-pass temporaries in cache (bench/speedups.py)
_NOT_GIVEN: Final[Any] = object()  # LookupResult(leaf, lit, cube) without solid: none solid


@dataclass(frozen=True)
class LookupResult:
    """``leaf`` int32 [N]; ``lit`` bool [N]; ``cube`` float32 [N, 6, 3] (zeros where unlit); ``solid``
    bool [N]: the leaf is solid (``leafContents[leaf] & CONTENTS_SOLID``; never in a sidecar before 1.2).

    :func:`lookup` gives all four; a result made from ``leaf``, ``lit`` and ``cube`` alone reports no
    point solid.
    """

    leaf: np.ndarray
    lit: np.ndarray
    cube: np.ndarray
    solid: np.ndarray = _NOT_GIVEN

    def __post_init__(self) -> None:
        if self.solid is _NOT_GIVEN:
            object.__setattr__(self, "solid", np.zeros(len(self.leaf), dtype=bool))


@dataclass(frozen=True)
class PreparedArrays:
    """The sidecar arrays widened once for lookups: float64 values, int64 indices, decoded colours."""

    node_planes: np.ndarray  # float64 [N, 4]: each node's plane, so the walk gathers once per step
    children: np.ndarray  # int64 [N, 2]
    bounds: np.ndarray  # float64 [L, 6]
    ambient: np.ndarray  # int64 [L, 3]
    positions: np.ndarray  # float64 [S, 3], quantised 0..255
    colors: np.ndarray  # float64 [S, 18]: channel * 2^exponent, exact
    solid: np.ndarray  # bool [L]: leafContents & CONTENTS_SOLID (all False before format 1.2)

    @classmethod
    def from_arrays(cls, arrays: SidecarArrays) -> PreparedArrays:
        return cls(
            node_planes=arrays.planes.astype(np.float64)[arrays.nodes[:, 0]],
            children=arrays.nodes[:, 1:].astype(np.int64),
            bounds=arrays.leafBounds.astype(np.float64),
            ambient=arrays.leafAmbient.astype(np.int64),
            positions=arrays.samplePositions.astype(np.float64),
            colors=np.ldexp(
                arrays.sampleColors.reshape(-1, 18).astype(np.float64),
                np.repeat(arrays.sampleExponents.astype(np.int32), 3, axis=1),
            ),
            solid=solid_leaves(arrays),
        )


def solid_leaves(arrays: SidecarArrays) -> np.ndarray:
    """bool [L]: which leafs are solid, ``(leafContents & CONTENTS_SOLID) != 0`` (the spec's "Leaf
    contents"). A sidecar before 1.2 reads with zero contents: no leaf is solid."""
    solid: np.ndarray = np.bitwise_and(arrays.leafContents, CONTENTS_SOLID) != 0
    return solid


def _prepared(arrays: SidecarArrays | PreparedArrays) -> PreparedArrays:
    return arrays if isinstance(arrays, PreparedArrays) else PreparedArrays.from_arrays(arrays)


def find_leaves(arrays: SidecarArrays | PreparedArrays, points: np.ndarray) -> np.ndarray:
    """The leaf containing each point (float64 [N, 3]): walk from node 0, ``d >= 0`` goes front.

    A point whose plane test is NaN goes to the back child, as ``d >= 0`` is false; the walk is
    bounded by the node count, so it ends for any input.
    """
    prep = _prepared(arrays)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    node_planes, children = prep.node_planes, prep.children
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    current = np.zeros(len(points), dtype=np.int64)  # >= 0: node; < 0: finished at leaf -1 - value
    active = np.arange(len(points))
    for _ in range(len(children)):
        if active.size == 0:
            break
        node = current[active]
        plane = node_planes[node]
        # The order n.x*p.x + n.y*p.y + n.z*p.z - dist is part of the format's contract.
        d = plane[:, 0] * x[active] + plane[:, 1] * y[active] + plane[:, 2] * z[active] - plane[:, 3]
        nxt = np.where(d >= 0, children[node, 0], children[node, 1])
        current[active] = nxt
        active = active[nxt >= 0]
    if active.size:  # only a malformed tree gets here; readers validate trees before lookups
        current[active] = -1
    return (-1 - current).astype(np.int32)


def sample_cubes(
    arrays: SidecarArrays | PreparedArrays, points: np.ndarray, leaves: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(lit bool [N], cube float32 [N, 6, 3]) for points already placed in ``leaves``.

    The inverse-squared-distance weighted average over every sample of the leaf's source leaf:
    ``w = 1 / (|p - pos|^2 + 1)``, accumulated in sample order.

    Two ways to the same bits, chosen by how many points share a leaf: a leaf holding at least
    :data:`DENSE_MIN` of the points is done densely (each sample's position and colours broadcast over
    those points, no gathers); the other points are done :data:`CHUNK` at a time, gathering each
    point's sample per step. Each point's sums run in sample order either way, with the same
    operations, so the result does not depend on the mix (nor on the chunk size).
    """
    prep = _prepared(arrays)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    count = len(points)
    leaves = np.asarray(leaves).astype(np.int64, copy=False)
    ambient = prep.ambient[leaves]
    lit = (ambient[:, 0] >= 0) & (ambient[:, 2] > 0) & np.all(np.isfinite(points), axis=1)
    cube = np.zeros((count, 18), dtype=np.float32)
    rows = np.flatnonzero(lit)
    if rows.size == 0:
        return lit, cube.reshape(count, 6, 3)
    key = leaves[rows]
    # A stable sort by leaf (a radix sort for 16-bit keys); each leaf's points are then one slice.
    rows = rows[np.argsort(key.astype(np.uint16) if len(prep.ambient) <= 1 << 16 else key, kind="stable")]
    key = leaves[rows]
    p = points[rows]
    got = np.empty((rows.size, 18), dtype=np.float32)  # the cubes of ``rows``, in their order
    starts = np.flatnonzero(np.diff(key, prepend=-1))
    ends = np.append(starts[1:], rows.size)
    dense = (ends - starts) >= DENSE_MIN
    few = np.ones(rows.size, dtype=bool)
    for begin, end in zip(starts[dense].tolist(), ends[dense].tolist(), strict=True):
        few[begin:end] = False
        for b0 in range(begin, end, DENSE_BLOCK):
            b1 = min(b0 + DENSE_BLOCK, end)
            got[b0:b1] = _dense_leaf(prep, p[b0:b1], int(key[b0]))
    spread = np.flatnonzero(few)
    for part in range(0, spread.size, CHUNK):
        at = spread[part : part + CHUNK]
        got[at] = _gathered(prep, p[at], ambient[rows[at]])
    cube[rows] = got
    return lit, cube.reshape(count, 6, 3)


DENSE_MIN: Final = 64  # points in one leaf from which broadcasting its samples beats gathering them
DENSE_BLOCK: Final = 8192  # points of one leaf per dense pass (bench/speedups.py-style trials: 2k-16k alike)


def _dense_leaf(prep: PreparedArrays, p: np.ndarray, leaf: int) -> np.ndarray:
    """The cubes (float32 [n, 18]) of points ``p`` [n, 3], all in lit leaf ``leaf``: the operations of
    :func:`_gathered`, in place, with each sample's position and colours broadcast."""
    source, first, sample_count = (int(v) for v in prep.ambient[leaf])
    mins = prep.bounds[source, :3]
    span = prep.bounds[source, 3:] - mins
    n = len(p)
    x, y, z = p[:, 0].copy(), p[:, 1].copy(), p[:, 2].copy()
    acc = np.zeros((n, 18), dtype=np.float64)
    sum_w = np.zeros(n, dtype=np.float64)
    term = np.empty((n, 18), dtype=np.float64)
    d2, sq, w = np.empty(n), np.empty(n), np.empty(n)
    for s in range(first, first + sample_count):
        pos = mins + (prep.positions[s] / 255) * span
        np.subtract(x, pos[0], out=sq)
        np.multiply(sq, sq, out=d2)
        np.subtract(y, pos[1], out=sq)
        np.multiply(sq, sq, out=sq)
        d2 += sq
        np.subtract(z, pos[2], out=sq)
        np.multiply(sq, sq, out=sq)
        d2 += sq  # (dx*dx + dy*dy) + dz*dz, as _gathered
        np.add(d2, 1, out=w)
        np.divide(1, w, out=w)
        sum_w += w
        np.multiply(w[:, None], prep.colors[s], out=term)
        acc += term
    out: np.ndarray = (acc / sum_w[:, None]).astype(np.float32)
    return out


def _gathered(prep: PreparedArrays, p: np.ndarray, ambient: np.ndarray) -> np.ndarray:
    """The cubes (float32 [n, 18]) of lit points ``p`` [n, 3] with their leafs' ``ambient`` rows [n, 3]."""
    source, first, sample_count = ambient[:, 0], ambient[:, 1], ambient[:, 2]
    # Rows sorted by sample count, most first: the rows still accumulating at slot k are then a
    # prefix, so each pass works on contiguous slices instead of scattering into the whole batch.
    order = np.argsort(-sample_count, kind="stable")
    counts = sample_count[order]
    p = p[order]
    starts = first[order]
    mins = prep.bounds[source[order], :3]
    span = prep.bounds[source[order], 3:] - mins
    acc = np.zeros((len(order), 18), dtype=np.float64)
    sum_w = np.zeros(len(order), dtype=np.float64)
    active = len(order)
    k = 0
    while active:
        s = starts[:active] + k
        pos = mins[:active] + (prep.positions[s] / 255) * span[:active]
        delta = p[:active] - pos
        d2 = delta[:, 0] * delta[:, 0] + delta[:, 1] * delta[:, 1] + delta[:, 2] * delta[:, 2]
        w = 1 / (d2 + 1)
        sum_w[:active] += w
        acc[:active] += w[:, None] * prep.colors[s]
        k += 1
        active = int(np.count_nonzero(counts > k))
    out = np.empty((len(order), 18), dtype=np.float32)
    out[order] = (acc / sum_w[:, None]).astype(np.float32)
    return out


def lookup(arrays: SidecarArrays | PreparedArrays, points: np.ndarray, chunk: int = CHUNK) -> LookupResult:
    """Leaf, lit flag, ambient cube and solid flag for each point (float64 [N, 3] Source units).

    The tree walk goes ``chunk`` points at a time so its temporaries stay in cache; the cubes are
    then sampled over all points at once, grouped by leaf (:func:`sample_cubes`). The result does not
    depend on the chunk size.
    """
    prep = _prepared(arrays)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    leaves = np.empty(len(points), dtype=np.int32)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):  # NaN/inf positions: unlit
        for start in range(0, len(points), chunk):
            part = slice(start, start + chunk)
            leaves[part] = find_leaves(prep, points[part])
        lit, cube = sample_cubes(prep, points, leaves)
    return LookupResult(leaves, lit, cube, prep.solid[leaves])
