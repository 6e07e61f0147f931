"""Flatten a :class:`~pipeline.bsp.world.World` into the sidecar's arrays (format 1.0).

The arrays and their meaning are specified in :mod:`pipeline.sidecar`. Flattening is a pure
function of the world: the same BSP gives the same arrays, element for element.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Final

import numpy as np

from pipeline.bsp.ambient import resolve_borrowing
from pipeline.bsp.structs import LUMP_NODES, LUMP_PLANES, lump_name
from pipeline.bsp.world import World
from pipeline.errors import BspFormatError

# A real tree is a few dozen levels deep; the bound stops a degenerate or hostile tree early.
MAX_TREE_DEPTH: Final = 1024


@dataclass(frozen=True)
class SidecarArrays:
    """The seven arrays of a sidecar, in their on-disk dtypes and shapes (P planes, N nodes, L leafs, S samples)."""

    planes: np.ndarray  # float32 [P, 4]
    nodes: np.ndarray  # int32 [N, 3]
    leafBounds: np.ndarray  # int16 [L, 6]
    leafAmbient: np.ndarray  # int32 [L, 3]
    samplePositions: np.ndarray  # uint8 [S, 3]
    sampleColors: np.ndarray  # uint8 [S, 6, 3]
    sampleExponents: np.ndarray  # int8 [S, 6]

    def items(self) -> list[tuple[str, np.ndarray]]:
        """(name, array) pairs in the order they are laid out in the buffer."""
        return [(f.name, getattr(self, f.name)) for f in fields(self)]


ARRAY_DTYPES: Final[dict[str, tuple[str, int]]] = {
    # name: (dtype, trailing shape product) -- the contract readers check
    "planes": ("float32", 4),
    "nodes": ("int32", 3),
    "leafBounds": ("int16", 6),
    "leafAmbient": ("int32", 3),
    "samplePositions": ("uint8", 3),
    "sampleColors": ("uint8", 18),
    "sampleExponents": ("int8", 6),
}


def preorder_nodes(children: np.ndarray, head: int, leaf_count: int, where: str) -> np.ndarray:
    """The node indices reached from ``head``, depth-first pre-order, front child first.

    Raises BspFormatError when a child is out of range, a node is reached twice (a cycle or a
    shared subtree) or the tree is deeper than MAX_TREE_DEPTH.
    """
    node_count = len(children)
    order: list[int] = []
    seen = np.zeros(node_count, dtype=bool)
    stack: list[tuple[int, int]] = [(head, 0)]
    while stack:
        node, depth = stack.pop()
        if seen[node]:
            raise BspFormatError(
                f"{where}: node {node} is reached twice from the root (a cycle or shared subtree)"
            )
        if depth > MAX_TREE_DEPTH:
            raise BspFormatError(f"{where}: the tree is deeper than {MAX_TREE_DEPTH} nodes")
        seen[node] = True
        order.append(node)
        front, back = int(children[node, 0]), int(children[node, 1])
        for child in (back, front):  # pushed back first so the front subtree comes out first
            if child >= 0:
                if child >= node_count:
                    raise BspFormatError(f"{where}: node {node} has child node {child}, of {node_count}")
                stack.append((child, depth + 1))
            elif -1 - child >= leaf_count:
                raise BspFormatError(f"{where}: node {node} has child leaf {-1 - child}, of {leaf_count}")
    return np.array(order, dtype=np.int64)


def flatten(world: World) -> tuple[SidecarArrays, tuple[str, ...]]:
    """The sidecar arrays for ``world`` and any warnings raised while resolving its ambient data."""
    name = world.source.file_name
    leaf_count = len(world.leaf_bounds)
    children = world.nodes["children"].astype(np.int64)
    order = preorder_nodes(children, world.head_node, leaf_count, f"{name}: {lump_name(LUMP_NODES)}")
    renumber = np.full(len(world.nodes), -1, dtype=np.int64)
    renumber[order] = np.arange(len(order))
    kept_children = children[order]
    kept_children = np.where(kept_children >= 0, renumber[np.maximum(kept_children, 0)], kept_children)

    plane_ids = world.nodes["planenum"].astype(np.int64)[order]
    bad = np.flatnonzero((plane_ids < 0) | (plane_ids >= len(world.planes)))
    if bad.size:
        raise BspFormatError(
            f"{name}: {lump_name(LUMP_NODES)}: node {order[bad[0]]} uses plane {plane_ids[bad[0]]}, "
            f"of {len(world.planes)}"
        )
    used_planes, first_use = np.unique(plane_ids, return_index=True)
    used_planes = used_planes[np.argsort(first_use)]  # planes in order of first use: deterministic and local
    plane_renumber = np.full(len(world.planes), -1, dtype=np.int64)
    plane_renumber[used_planes] = np.arange(len(used_planes))
    source_planes = world.planes[used_planes]
    planes = np.empty((len(used_planes), 4), dtype=np.float32)
    planes[:, :3] = source_planes["normal"]
    planes[:, 3] = source_planes["dist"]
    if not np.all(np.isfinite(planes)):
        raise BspFormatError(f"{name}: {lump_name(LUMP_PLANES)}: a plane used by the tree is NaN or infinite")

    nodes = np.empty((len(order), 3), dtype=np.int32)
    nodes[:, 0] = plane_renumber[plane_ids]
    nodes[:, 1:] = kept_children

    warnings: tuple[str, ...] = ()
    side = world.ambient
    if side is None:
        leaf_ambient = np.tile(np.array([-1, 0, 0], dtype=np.int32), (leaf_count, 1))
        positions = np.zeros((0, 3), dtype=np.uint8)
        colors = np.zeros((0, 6, 3), dtype=np.uint8)
        exponents = np.zeros((0, 6), dtype=np.int8)
    else:
        resolved = resolve_borrowing(side, f"{name}: lump {'/'.join(map(str, side.lumps))} ({side.flavour})")
        leaf_ambient = resolved.leaf_ambient
        warnings = resolved.warnings
        s = side.samples
        positions = np.stack([s["x"], s["y"], s["z"]], axis=1).astype(np.uint8)
        colors = np.ascontiguousarray(s["cube"]["color"]["rgb"], dtype=np.uint8)
        exponents = np.ascontiguousarray(s["cube"]["color"]["exponent"], dtype=np.int8)
    arrays = SidecarArrays(
        planes=planes,
        nodes=nodes,
        leafBounds=np.ascontiguousarray(world.leaf_bounds, dtype=np.int16),
        leafAmbient=np.ascontiguousarray(leaf_ambient, dtype=np.int32),
        samplePositions=np.ascontiguousarray(positions),
        sampleColors=colors.reshape(-1, 6, 3),
        sampleExponents=exponents.reshape(-1, 6),
    )
    return arrays, warnings
