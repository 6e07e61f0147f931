"""Vectorised lookups on sidecar arrays: which leaf holds each point, whether it is in solid, and its
ambient cube.

The arithmetic is the one the sidecar format specifies (:mod:`leafcube.sidecar`), in float64 and
in the same operation order as the JavaScript client, so both give identical bits. Positions are
Source units; cubes are linear RGB, faces +X, -X, +Y, -Y, +Z, -Z.

Speed without changing a bit (the verifier replays millions of lookups):

- the walk starts each point at a node read from a grid over the points (:class:`_Grid`): a grid
  cell whose box lies wholly on one side of a node's plane sends every point in it the same way, so its
  points start below that node (or in their leaf) and walk only the planes that actually cross the cell;
- the cubes are sampled leaf by leaf in channel-major ``[18, n]`` arrays, so that every numpy step is one
  long contiguous loop over points; each point's sums still run in sample order.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, Final

import numpy as np

from leafcube.reference.threads import run_blocks
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.format import CONTENTS_SOLID  # the spec's "Leaf contents"

CHUNK = 1 << 13  # points per walk pass: keeps the per-pass temporaries in cache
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
class _NodeTable:
    """Each node's plane and children as separate contiguous columns (one gather each per walk step)."""

    nx: np.ndarray  # float64 [N]
    ny: np.ndarray
    nz: np.ndarray
    dist: np.ndarray
    front: np.ndarray  # int64 [N]: child when d >= 0 (< 0: leaf -1 - child)
    back: np.ndarray
    # The tree may start points below the root (a grid): every child index is above its parent's (so
    # no walk loops and every walk ends within N steps) and every plane is finite (so a box's corners
    # bound the plane test of every point in it).
    gridable: bool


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

    @cached_property
    def nodes(self) -> _NodeTable:
        """The walk's table, made on first use (a build that only tests a few points never pays for it)."""
        count = len(self.children)
        below = self.children > np.arange(count)[:, None]
        nx, ny, nz, dist = (np.ascontiguousarray(self.node_planes[:, i]) for i in range(4))
        return _NodeTable(
            nx=nx,
            ny=ny,
            nz=nz,
            dist=dist,
            front=np.ascontiguousarray(self.children[:, 0]),
            back=np.ascontiguousarray(self.children[:, 1]),
            gridable=bool(np.all(below | (self.children < 0)) and np.all(np.isfinite(self.node_planes))),
        )

    @cached_property
    def colors_by_channel(self) -> np.ndarray:
        """float64 [18, S]: :attr:`colors` channel-major, for the gathered sampling path."""
        return np.ascontiguousarray(self.colors.T)


def solid_leaves(arrays: SidecarArrays) -> np.ndarray:
    """bool [L]: which leafs are solid, ``(leafContents & CONTENTS_SOLID) != 0`` (the spec's "Leaf
    contents"). A sidecar before 1.2 reads with zero contents: no leaf is solid."""
    solid: np.ndarray = np.bitwise_and(arrays.leafContents, CONTENTS_SOLID) != 0
    return solid


def _prepared(arrays: SidecarArrays | PreparedArrays) -> PreparedArrays:
    return arrays if isinstance(arrays, PreparedArrays) else PreparedArrays.from_arrays(arrays)


GRID_MIN: Final = 1 << 14  # points from which a grid of start nodes pays for itself
GRID_POINTS_PER_CELL: Final = 16
GRID_MAX_CELLS: Final = 1 << 18
GRID_LEVELS: Final = 2  # the grid is classified coarse first, each level halving the cells of the last
_GRID_MAX_COORD: Final = 1e9  # beyond any map: a grid over such points would be all one cell


def find_leaves(arrays: SidecarArrays | PreparedArrays, points: np.ndarray, chunk: int = CHUNK) -> np.ndarray:
    """The leaf containing each point (float64 [N, 3]): walk from node 0, ``d >= 0`` goes front.

    A point whose plane test is NaN goes to the back child, as ``d >= 0`` is false; the walk is
    bounded by the node count, so it ends for any input (a point still walking then gets leaf 0).
    Many points start below the root where a grid cell proves the first planes' answers
    (:class:`_Grid`), which gives the same leaves.
    """
    prep = _prepared(arrays)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    table = prep.nodes
    count = len(points)
    codes = np.empty(count, dtype=np.int64)  # < 0: finished at leaf -1 - code
    with np.errstate(invalid="ignore", over="ignore"):
        grid = _Grid.over(prep, table, points) if count >= GRID_MIN and table.gridable else None
        for begin in range(0, count, chunk):
            p = points[begin : begin + chunk]
            if grid is None:
                node = np.zeros(len(p), dtype=np.int64)
                walking = np.arange(len(p))
            else:
                node = grid.start(p)
                codes[begin : begin + len(p)] = node
                walking = np.flatnonzero(node >= 0)
                node = node[walking]
            codes[begin + walking] = _descend(table, p[walking, 0], p[walking, 1], p[walking, 2], node)
    out: np.ndarray = (-1 - codes).astype(np.int32)
    return out


def _descend(table: _NodeTable, x: np.ndarray, y: np.ndarray, z: np.ndarray, node: np.ndarray) -> np.ndarray:
    """The leaf codes (< 0) where points (x, y, z) starting at ``node`` end; -1 (leaf 0) for a point still
    walking after as many steps as there are nodes (only a malformed tree, which readers refuse)."""
    out = np.full(len(node), -1, dtype=np.int64)
    where = np.arange(len(node))
    for _ in range(len(table.front)):
        if where.size == 0:
            break
        # The order n.x*p.x + n.y*p.y + n.z*p.z - dist is part of the format's contract.
        d = table.nx[node] * x + table.ny[node] * y + table.nz[node] * z - table.dist[node]
        node = np.where(d >= 0, table.front[node], table.back[node])
        done = node < 0
        if done.any():
            out[where[done]] = node[done]
            going = ~done
            where, node, x, y, z = where[going], node[going], x[going], y[going], z[going]
    return out


@dataclass(frozen=True)
class _Grid:
    """Start nodes for the walk over a grid of cells: each cell's code is the node where its box first
    straddles a plane (its points walk on from there), or the leaf code (< 0) it lies wholly in.

    The plane test ``d`` as computed is monotonic in each coordinate (IEEE rounding is monotonic;
    ``nx*x`` falls with ``x`` when ``nx < 0``), so over a box it lies between its values at two opposite
    corners: where ``d >= 0`` at the low corner every point of the box goes front, where ``d < 0`` at the
    high one every point goes back. Each box is padded by far more than the rounding of a point's cell
    index, so a point's cell's box holds it. Points outside the grid (or NaN) start at the root.
    """

    lo: np.ndarray  # float64 [3]: the grid's box
    hi: np.ndarray
    inverse: np.ndarray  # float64 [3]: 1 / cell size (0 along an axis of no extent)
    res: np.ndarray  # int64 [3]: cells along each axis
    codes: np.ndarray  # int64 [cells + 1]: C order; the last entry (0, the root) for points outside

    @classmethod
    def over(cls, prep: PreparedArrays, table: _NodeTable, points: np.ndarray) -> _Grid | None:
        """A grid over ``points`` within the leafs' bounds, about :data:`GRID_POINTS_PER_CELL` points a
        cell, classified coarse first and refined :data:`GRID_LEVELS` times where cells straddle."""
        finite_lo = np.array([np.fmin.reduce(points[:, a]) for a in range(3)])  # fmin: NaN points aside
        finite_hi = np.array([np.fmax.reduce(points[:, a]) for a in range(3)])
        lo = np.maximum(finite_lo, prep.bounds[:, :3].min(axis=0))
        hi = np.minimum(finite_hi, prep.bounds[:, 3:].max(axis=0))
        if not (np.all(lo <= hi) and np.all(np.abs(lo) < _GRID_MAX_COORD) and np.all(np.abs(hi) < _GRID_MAX_COORD)):
            return None  # NaN bounds, no finite point inside the map, or absurd coordinates: the plain walk
        extent = hi - lo
        cells = min(max(len(points) // GRID_POINTS_PER_CELL, 1), GRID_MAX_CELLS)
        thick = np.maximum(extent, max(float(extent.max()), 1.0) * 1e-3)  # a flat point set: thin cells
        scale = 1 << GRID_LEVELS
        side = float(np.cbrt(np.prod(thick) / cells)) * scale
        coarse = np.maximum(1, np.round(thick / side)).astype(np.int64)
        res = coarse * scale
        size = extent / res  # the finest cell; level l's cells are size * 2 ** (GRID_LEVELS - l), exactly
        pad = size * 2.0**-20 + (np.abs(lo) + np.abs(hi)) * 2.0**-40
        codes = np.zeros(coarse.tolist(), dtype=np.int64)
        for level in range(GRID_LEVELS + 1):
            if level:
                codes = codes.repeat(2, 0).repeat(2, 1).repeat(2, 2)
            flat = codes.reshape(-1)
            open_cells = np.flatnonzero(flat >= 0)
            cell_size = size * float(1 << (GRID_LEVELS - level))
            ijk = np.stack(np.unravel_index(open_cells, codes.shape), axis=1).astype(np.float64)
            box_lo = lo + ijk * cell_size - pad
            box_hi = lo + (ijk + 1) * cell_size + pad
            flat[open_cells] = _classify_boxes(prep, table, box_lo, box_hi, flat[open_cells])
        inverse = np.divide(1.0, size, out=np.zeros(3), where=size > 0)
        return cls(lo, hi, inverse, res, np.append(codes.reshape(-1), 0))

    def start(self, points: np.ndarray) -> np.ndarray:
        """int64 [n]: each point's start node (0: the root) or its leaf code (< 0)."""
        inside = np.ones(len(points), dtype=bool)
        cell = np.zeros(len(points), dtype=np.int64)
        for axis in range(3):
            v = points[:, axis]
            inside &= v >= self.lo[axis]
            inside &= v <= self.hi[axis]  # both False for NaN
            with np.errstate(invalid="ignore", over="ignore"):  # NaN and far points: outside anyway
                index = ((v - self.lo[axis]) * self.inverse[axis]).astype(np.int64)
            np.clip(index, 0, self.res[axis] - 1, out=index)
            cell *= self.res[axis]
            cell += index
        cell[~inside] = len(self.codes) - 1
        out: np.ndarray = self.codes[cell]
        return out


def _classify_boxes(
    prep: PreparedArrays, table: _NodeTable, box_lo: np.ndarray, box_hi: np.ndarray, node: np.ndarray
) -> np.ndarray:
    """For boxes [K, 3] starting at ``node`` [K]: the node where each box first straddles a plane, or the
    leaf code (< 0) it lies wholly in (see :class:`_Grid`)."""
    node = node.copy()
    where = np.arange(len(node))
    for _ in range(len(table.front)):
        if where.size == 0:
            break
        at = node[where]
        plane = prep.node_planes[at]
        low_side = plane[:, :3] >= 0
        lo, hi = box_lo[where], box_hi[where]
        c_min = np.where(low_side, lo, hi)
        c_max = np.where(low_side, hi, lo)
        d_min = plane[:, 0] * c_min[:, 0] + plane[:, 1] * c_min[:, 1] + plane[:, 2] * c_min[:, 2] - plane[:, 3]
        d_max = plane[:, 0] * c_max[:, 0] + plane[:, 1] * c_max[:, 1] + plane[:, 2] * c_max[:, 2] - plane[:, 3]
        front, back = d_min >= 0, d_max < 0
        decided = front | back
        nxt = np.where(front, table.front[at], table.back[at])
        node[where[decided]] = nxt[decided]
        where = where[decided & (nxt >= 0)]
    return node


DENSE_MIN: Final = 64  # points in one leaf from which sampling it on its own beats gathering its samples
DENSE_BLOCK: Final = 8192  # points of one leaf per dense pass: long loops amortise numpy's per-call cost
DENSE_ELEMENTS: Final = 1 << 17  # samples x points of one dense pass's weights
GATHER_BLOCK: Final = 1 << 14  # points per gathered pass


def sample_cubes(
    arrays: SidecarArrays | PreparedArrays, points: np.ndarray, leaves: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(lit bool [N], cube float32 [N, 6, 3]) for points already placed in ``leaves``.

    The inverse-squared-distance weighted average over every sample of the leaf's source leaf:
    ``w = 1 / (|p - pos|^2 + 1)``, accumulated in sample order.

    Two ways to the same bits, chosen by how many points share a leaf: a leaf holding at least
    :data:`DENSE_MIN` of the points is done on its own (each sample's position and colours are then
    scalars over those points), in blocks on a few threads (:mod:`leafcube.reference.threads`); the other
    points are done together, gathering each point's k-th sample at step k. Each point's sums run in
    sample order either way, with the same operations, so the result does not depend on the mix (nor on
    the block sizes or the threads).
    """
    prep = _prepared(arrays)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    count = len(points)
    leaves = np.asarray(leaves).astype(np.int64, copy=False)
    leaf_lit = (prep.ambient[:, 0] >= 0) & (prep.ambient[:, 2] > 0)
    lit = leaf_lit[leaves]
    for axis in range(3):
        lit &= np.isfinite(points[:, axis])
    cube = np.zeros((count, 18), dtype=np.float32)
    rows = np.flatnonzero(lit)
    if rows.size == 0:
        return lit, cube.reshape(count, 6, 3)
    key = leaves[rows]
    # A stable sort by leaf (a radix sort for 16-bit keys); each leaf's points are then one slice.
    rows = rows[np.argsort(key.astype(np.uint16) if len(prep.ambient) <= 1 << 16 else key, kind="stable")]
    key = leaves[rows]
    starts = np.flatnonzero(np.diff(key, prepend=-1))
    ends = np.append(starts[1:], rows.size)
    dense = (ends - starts) >= DENSE_MIN
    got = np.empty((rows.size, 18), dtype=np.float32)  # the cubes of ``rows``, in their order
    if dense.any():
        x, y, z = (points[:, axis][rows] for axis in range(3))
        tasks = []
        for begin, end in zip(starts[dense].tolist(), ends[dense].tolist(), strict=True):
            leaf = int(key[begin])
            block = max(1, min(DENSE_BLOCK, DENSE_ELEMENTS // max(1, int(prep.ambient[leaf, 2]))))
            tasks += [(leaf, b0, min(b0 + block, end)) for b0 in range(begin, end, block)]
        elements = max(DENSE_ELEMENTS, int(prep.ambient[:, 2].max()))

        def one(task: tuple[int, int, int], work: _Work) -> None:
            leaf, b0, b1 = task
            with np.errstate(over="ignore", invalid="ignore"):  # per thread: huge coordinates overflow
                got[b0:b1] = _dense_leaf(prep, x[b0:b1], y[b0:b1], z[b0:b1], leaf, work)

        run_blocks(tasks, lambda: _Work(DENSE_BLOCK, elements), one)
    few = np.flatnonzero(np.repeat(~dense, ends - starts))
    if few.size:
        ambient = prep.ambient[leaves[rows[few]]]
        for part in range(0, few.size, GATHER_BLOCK):
            at = slice(part, part + GATHER_BLOCK)
            got[few[at]] = _gathered(prep, points[rows[few[at]]], ambient[at])
    cube[rows] = got
    return lit, cube.reshape(count, 6, 3)


class _Work:
    """One thread's scratch for :func:`_dense_leaf`, reused for every block it does: fresh large
    temporaries per block cost page faults (a process's first lookups pay them in system time)."""

    def __init__(self, n: int, elements: int) -> None:
        self.acc = np.empty((18, n))
        self.term = np.empty((18, n))
        self.sum_w = np.empty(n)
        self.w = np.empty(elements)
        self.sq = np.empty(elements)
        self.out = np.empty((18, n), dtype=np.float32)


def _dense_leaf(
    prep: PreparedArrays, x: np.ndarray, y: np.ndarray, z: np.ndarray, leaf: int, work: _Work
) -> np.ndarray:
    """The cubes (float32 [n, 18], a view of ``work``) of points (x, y, z) [n], all in lit leaf ``leaf``:
    the operations of :func:`_gathered`, each sample's position and colours scalars over the points,
    every sample's weights made at once ([samples, n]) and summed sample by sample."""
    source, first, sample_count = (int(v) for v in prep.ambient[leaf])
    mins = prep.bounds[source, :3]
    span = prep.bounds[source, 3:] - mins
    n = len(x)
    acc, term, sum_w = work.acc[:, :n], work.term[:, :n], work.sum_w[:n]
    pos = mins + (prep.positions[first : first + sample_count] / 255) * span  # [samples, 3]
    w = work.w[: sample_count * n].reshape(sample_count, n)
    sq = work.sq[: sample_count * n].reshape(sample_count, n)
    np.subtract(x, pos[:, 0:1], out=w)
    w *= w
    np.subtract(y, pos[:, 1:2], out=sq)
    sq *= sq
    w += sq
    np.subtract(z, pos[:, 2:3], out=sq)
    sq *= sq
    w += sq  # (dx*dx + dy*dy) + dz*dz, as _gathered
    w += 1
    np.divide(1, w, out=w)
    colors = prep.colors[first : first + sample_count]
    acc.fill(0.0)
    sum_w.fill(0.0)
    for k in range(sample_count):  # sums in sample order
        sum_w += w[k]
        np.multiply(colors[k][:, None], w[k], out=term)
        acc += term
    acc /= sum_w
    out = work.out[:, :n]
    out[...] = acc  # float32 here, then one transposing copy of the smaller array
    return out.T


def _gathered(prep: PreparedArrays, p: np.ndarray, ambient: np.ndarray) -> np.ndarray:
    """The cubes (float64 [n, 18]) of lit points ``p`` [n, 3] with their leafs' ``ambient`` rows [n, 3]."""
    source, first, sample_count = ambient[:, 0], ambient[:, 1], ambient[:, 2]
    # Rows sorted by sample count, most first: the rows still accumulating at slot k are then a
    # prefix, so each pass works on contiguous slices instead of scattering into the whole batch.
    order = np.argsort(-sample_count, kind="stable")
    counts = sample_count[order]
    p = p[order]
    starts = first[order]
    mins = prep.bounds[source[order], :3]
    span = prep.bounds[source[order], 3:] - mins
    colors = prep.colors_by_channel
    n = len(order)
    acc = np.zeros((18, n))
    sum_w = np.zeros(n)
    # active[k]: how many rows have more than k samples (counts descend)
    active = np.searchsorted(-counts, -np.arange(int(counts[0]) if n else 0), side="left").tolist()
    for k, rows in enumerate(active):
        s = starts[:rows] + k
        pos = mins[:rows] + (prep.positions[s] / 255) * span[:rows]
        delta = p[:rows] - pos
        d2 = delta[:, 0] * delta[:, 0] + delta[:, 1] * delta[:, 1] + delta[:, 2] * delta[:, 2]
        w = 1 / (d2 + 1)
        sum_w[:rows] += w
        acc[:, :rows] += colors[:, s] * w
    acc /= sum_w
    out = np.empty((n, 18))
    out[order] = acc.T
    return out


def lookup(arrays: SidecarArrays | PreparedArrays, points: np.ndarray, chunk: int = CHUNK) -> LookupResult:
    """Leaf, lit flag, ambient cube and solid flag for each point (float64 [N, 3] Source units).

    The tree walk goes ``chunk`` points at a time so its temporaries stay in cache; the cubes are
    then sampled over all points at once, grouped by leaf (:func:`sample_cubes`). The result does not
    depend on the chunk size.
    """
    prep = _prepared(arrays)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):  # NaN/inf positions: unlit
        leaves = find_leaves(prep, points, chunk)
        lit, cube = sample_cubes(prep, points, leaves)
    return LookupResult(leaves, lit, cube, prep.solid[leaves])
