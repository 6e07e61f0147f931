"""Candidate speed-ups for pipeline/ code, measured here and NOT applied to pipeline/.

Each candidate is a rewrite of one pipeline function that must give the same result (checked
exactly: ``np.array_equal`` on every output, floats compared bit for bit), timed against the
pipeline's current code on the same inputs, the two alternated. ``run.py`` calls :func:`measure`
and writes the table into results.md; ``python bench/speedups.py MAP.bsp ...`` prints it.

1. ``lookup.find_leaves``: one table of the node's own plane (nx, ny, nz, dist) and children,
   gathered once per map instead of ``planes[nodes[node, 0]]`` (two dependent gathers of 4
   columns) at every level, and the walk state kept compacted to the points still walking instead
   of scattered back into a full-size ``current`` every level. Measured inside ``lookup()``'s own
   chunks, and as the whole ``lookup()`` (what the verifier's replay runs).
2. ``flatten.preorder_nodes``: the same depth-first walk over Python lists (``children.tolist()``
   and a bytearray) instead of indexing numpy arrays element by element.
3. ``write.encode_sidecar`` hashes an uncompressed buffer twice (``sha256`` and ``storedSha256``
   are the same bytes when compression is none); reusing the first hash saves one sha256.
4. ``lookup.CHUNK`` halved: the first ``lookup()`` of a process (what ``leafcube replay`` runs)
   spends about a second of system time in page faults on its per-pass temporaries at 8192
   points per chunk, and hardly any at 4096; later calls in the same process are unaffected.
   Timed in fresh processes, the two chunk sizes alternated; the results do not depend on it.
"""

from __future__ import annotations

import hashlib
import inspect
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import leafcube.reference.lookup as L
from leafcube.bsp.world import read_world
from leafcube.errors import BspFormatError
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.flatten import MAX_TREE_DEPTH, flatten, preorder_nodes
from leafcube.sidecar.write import layout_buffer

CHUNK = getattr(L, "CHUNK", 1 << 13)


@dataclass(frozen=True)
class NodeTable:
    """Each node's own plane and children, gathered once: float64 nx, ny, nz, dist; int64 c0, c1."""

    nx: np.ndarray
    ny: np.ndarray
    nz: np.ndarray
    dist: np.ndarray
    c0: np.ndarray
    c1: np.ndarray

    @classmethod
    def from_arrays(cls, arrays: SidecarArrays) -> NodeTable:
        plane = arrays.planes.astype(np.float64)[arrays.nodes[:, 0]]
        return cls(
            *(np.ascontiguousarray(plane[:, i]) for i in range(4)),
            arrays.nodes[:, 1].astype(np.int64),
            arrays.nodes[:, 2].astype(np.int64),
        )


def find_leaves_table(table: NodeTable, points: np.ndarray) -> np.ndarray:
    """leafcube.reference.lookup.find_leaves with a per-node plane table and a compacted walk (same results)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    result = np.zeros(len(points), dtype=np.int64)  # an unfinished walk (malformed tree) ends at leaf 0
    idx = np.arange(len(points))
    x, y, z = points[:, 0].copy(), points[:, 1].copy(), points[:, 2].copy()
    node = np.zeros(len(points), dtype=np.int64)
    for _ in range(len(table.c0)):
        if idx.size == 0:
            break
        # the format's order: n.x*p.x + n.y*p.y + n.z*p.z - dist
        d = table.nx[node] * x + table.ny[node] * y + table.nz[node] * z - table.dist[node]
        nxt = np.where(d >= 0, table.c0[node], table.c1[node])
        leaf = nxt < 0
        if leaf.any():
            result[idx[leaf]] = -1 - nxt[leaf]
            keep = ~leaf
            idx, x, y, z, nxt = idx[keep], x[keep], y[keep], z[keep], nxt[keep]
        node = nxt
    return result.astype(np.int32)


def lookup_with_table(arrays: SidecarArrays, points: np.ndarray) -> L.LookupResult:
    """leafcube.reference.lookup.lookup with find_leaves_table; sample_cubes and the chunking are the pipeline's."""
    prepared: Any = L.PreparedArrays.from_arrays(arrays) if hasattr(L, "PreparedArrays") else arrays
    table = NodeTable.from_arrays(arrays)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    leaves = np.empty(len(points), dtype=np.int32)
    lit = np.empty(len(points), dtype=bool)
    cube = np.empty((len(points), 6, 3), dtype=np.float32)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        for start in range(0, len(points), CHUNK):
            part = slice(start, start + CHUNK)
            leaves[part] = find_leaves_table(table, points[part])
            lit[part], cube[part] = L.sample_cubes(prepared, points[part], leaves[part])
    return L.LookupResult(leaves, lit, cube)


def preorder_nodes_lists(children: np.ndarray, head: int, leaf_count: int, where: str) -> np.ndarray:
    """leafcube.sidecar.flatten.preorder_nodes over Python lists (same order, same errors)."""
    node_count = len(children)
    kids = children.tolist()
    order: list[int] = []
    seen = bytearray(node_count)
    stack: list[tuple[int, int]] = [(head, 0)]
    while stack:
        node, depth = stack.pop()
        if seen[node]:
            raise BspFormatError(f"{where}: node {node} is reached twice from the root (a cycle or shared subtree)")
        if depth > MAX_TREE_DEPTH:
            raise BspFormatError(f"{where}: the tree is deeper than {MAX_TREE_DEPTH} nodes")
        seen[node] = 1
        order.append(node)
        front, back = kids[node]
        for child in (back, front):
            if child >= 0:
                if child >= node_count:
                    raise BspFormatError(f"{where}: node {node} has child node {child}, of {node_count}")
                stack.append((child, depth + 1))
            elif -1 - child >= leaf_count:
                raise BspFormatError(f"{where}: node {node} has child leaf {-1 - child}, of {leaf_count}")
    return np.array(order, dtype=np.int64)


def _time(fn: Callable[[], Any]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


Case = tuple[str, Callable[[], Any], Callable[[], Any], Callable[[Any, Any], bool]]


def _cases(path: Path, points: int) -> list[Case]:
    """(name, original, candidate, same-result check) for one map."""
    world = read_world(path)
    arrays, _ = flatten(world)
    rng = np.random.default_rng(0)
    pts = rng.uniform(world.world_mins.astype(np.float64), world.world_maxs.astype(np.float64), size=(points, 3))
    prepared: Any = L.PreparedArrays.from_arrays(arrays) if hasattr(L, "PreparedArrays") else arrays
    table = NodeTable.from_arrays(arrays)
    children = world.nodes["children"].astype(np.int64)
    head, leaf_count = world.head_node, len(world.leaf_bounds)
    buffer, _ = layout_buffer(arrays)
    chunks = [pts[i : i + CHUNK] for i in range(0, len(pts), CHUNK)]

    def same(a: Any, b: Any) -> bool:
        return bool(np.array_equal(a, b))

    def same_lookup(a: L.LookupResult, b: L.LookupResult) -> bool:
        return bool(
            np.array_equal(a.leaf, b.leaf)
            and np.array_equal(a.lit, b.lit)
            and np.array_equal(a.cube.view(np.uint32), b.cube.view(np.uint32))
        )

    return [
        (
            f"lookup.find_leaves, in lookup()'s chunks ({points:,} points)",
            lambda: np.concatenate([L.find_leaves(prepared, c) for c in chunks]),
            lambda: np.concatenate([find_leaves_table(table, c) for c in chunks]),
            same,
        ),
        (
            f"lookup.lookup with that find_leaves ({points:,} points)",
            lambda: L.lookup(arrays, pts),
            lambda: lookup_with_table(arrays, pts),
            same_lookup,
        ),
        (
            "flatten.preorder_nodes",
            lambda: preorder_nodes(children, head, leaf_count, "x"),
            lambda: preorder_nodes_lists(children, head, leaf_count, "x"),
            same,
        ),
        (
            "encode_sidecar: the 2nd sha256 of the buffer",
            lambda: hashlib.sha256(buffer).hexdigest(),
            lambda: None,
            lambda a, b: True,
        ),
    ]


_FIRST_CALL = """
import sys, time
import numpy as np
from leafcube.bsp.world import read_world
from leafcube.sidecar.flatten import flatten
from leafcube.reference.lookup import lookup
w = read_world(sys.argv[1]); a, _ = flatten(w)
pts = np.random.default_rng(0).uniform(w.world_mins.astype(np.float64), w.world_maxs.astype(np.float64),
                                       size=(int(sys.argv[3]), 3))
t0 = time.perf_counter(); lookup(a, pts, chunk=int(sys.argv[2])); print(time.perf_counter() - t0)
"""


def first_call(path: Path, points: int, reps: int) -> dict[str, Any] | None:
    """The first lookup() of a fresh process at lookup.CHUNK and at half of it (None: no chunk parameter)."""
    if "chunk" not in inspect.signature(L.lookup).parameters:
        return None
    big, small = CHUNK, CHUNK // 2
    world = read_world(path)
    arrays, _ = flatten(world)
    pts = np.random.default_rng(1).uniform(world.world_mins, world.world_maxs, size=(50_000, 3))
    a, b = L.lookup(arrays, pts, chunk=big), L.lookup(arrays, pts, chunk=small)
    equal = bool(np.array_equal(a.leaf, b.leaf) and np.array_equal(a.cube.view(np.uint32), b.cube.view(np.uint32)))
    times: dict[int, list[float]] = {big: [], small: []}
    root = str(Path(__file__).resolve().parent.parent)
    for _ in range(reps):
        for chunk in (big, small):
            out = subprocess.run(
                [sys.executable, "-c", _FIRST_CALL, str(path), str(chunk), str(points)],
                capture_output=True,
                text=True,
                cwd=root,
                check=True,
            )
            times[chunk].append(float(out.stdout.strip()))
    return {
        "case": f"lookup.CHUNK {big} -> {small}: first lookup() in a fresh process ({points:,} points)",
        "map": path.name,
        "original_s": statistics.median(times[big]),
        "candidate_s": statistics.median(times[small]),
        "equal": equal,
    }


def measure(maps: list[Path], points: int = 1_000_000, reps: int = 5) -> list[dict[str, Any]]:
    """One row per (candidate, map): original and candidate medians, and whether the results are equal."""
    rows: list[dict[str, Any]] = []
    for path in maps:
        for name, original, candidate, same in _cases(path, points):
            equal = same(original(), candidate())
            t_orig, t_new = [], []
            for _ in range(reps):  # alternated
                t_orig.append(_time(original))
                t_new.append(_time(candidate))
            rows.append(
                {
                    "case": name,
                    "map": path.name,
                    "original_s": statistics.median(t_orig),
                    "candidate_s": statistics.median(t_new),
                    "equal": equal,
                }
            )
        row = first_call(path, points, min(reps, 3))
        if row:
            rows.append(row)
    return rows


if __name__ == "__main__":
    for r in measure([Path(p) for p in sys.argv[1:]]):
        gain = r["original_s"] / r["candidate_s"] if r["candidate_s"] > 0 else float("inf")
        print(
            f"{r['case']:58s} {r['map']:30s} {r['original_s'] * 1e3:9.2f} ms -> {r['candidate_s'] * 1e3:9.2f} ms "
            f"x{gain:5.2f} equal={r['equal']}"
        )
