"""Maps designed for the reader/sidecar/lookup tests, and ground truth taken from the builder.

Everything expected here comes from :class:`leafcube.testing.testmap.BuiltMap` (``leaf_at``,
``ambient_at``, ``leaves``) or from the design itself, never from the code under test.

The "rooms" map (Source units, world box x -256..256, y -256..256, z 0..256)::

    x >= 0:
      y >= 64:
        0.6x + 0.8y >= 300 -> "ne_corner" (solid, borrows "lower")
        else               -> "north"      (open, samples)
      y < 64:
        z >= 128           -> "upper"      (open, samples)
        z < 128:
          x >= 192         -> "shaft"      (solid, points to itself: unlit)
          else             -> "lower"      (open, samples; HDR values differ)
    x < 0:
      x >= -192            -> "west"       (open, samples)
      else:
        y >= 0             -> "wall"       (solid, borrows "west")
        else               -> "alcove"     (open, no samples of its own, borrows "north")

Leaf numbering (vbsp: 0 = error leaf, then depth-first, front first): ne_corner 1, north 2,
upper 3, shaft 4, lower 5, west 6, wall 7, alcove 8. A brush model ("door", 2 leaves) and an unused
extra plane pair follow the world's.
"""

from __future__ import annotations

from collections.abc import Collection
from pathlib import Path
from typing import Any

import numpy as np

from leafcube.testing.testmap import (
    UNLIT,
    Borrow,
    BrushModel,
    BuiltMap,
    Leaf,
    Sample,
    Split,
    build_map,
    uniform_cube,
)

ROOMS_BOX = ((-256.0, -256.0, 0.0), (256.0, 256.0, 256.0))
DIAGONAL = (0.6, 0.8, 0.0)
DIAGONAL_DIST = 300.0
SOLID = 1

WARM = uniform_cube(220, 160, 100)
COOL = uniform_cube(100, 140, 220, -7)
GREEN = (
    (120, 200, 90, -8),
    (60, 100, 45, -8),
    (200, 255, 150, -9),
    (10, 20, 30, -5),
    (255, 255, 255, -8),
    (1, 2, 3, 0),
)
DIM = uniform_cube(40, 36, 30, -8)
BRIGHT = uniform_cube(250, 240, 230, -6)
HOT = ((255, 10, 10, -6), (10, 255, 10, -6), (10, 10, 255, -6), (128, 64, 32, -7), (32, 64, 128, -7), (99, 99, 99, -2))

LEAF_NAMES = ("ne_corner", "north", "upper", "shaft", "lower", "west", "wall", "alcove")
OPEN_WITH_SAMPLES = ("north", "upper", "lower", "west")


def rooms_tree(multi: bool) -> Split:
    """The rooms tree; ``multi``: several samples per lit leaf (indexed layout only)."""

    def samples(*items: tuple[tuple[int, int, int], Any]) -> list[Sample]:
        chosen = items if multi else items[:1]
        return [Sample(pos, cube) for pos, cube in chosen]

    north = Leaf(
        samples=samples(((30, 200, 128), WARM), ((200, 40, 20), COOL), ((128, 128, 250), GREEN)),
        hdr_samples=samples(((30, 200, 128), BRIGHT), ((250, 5, 60), HOT)),
        name="north",
    )
    upper = Leaf(samples=samples(((0, 0, 0), DIM), ((255, 255, 255), WARM)), name="upper")
    lower = Leaf(
        samples=samples(((128, 128, 128), COOL), ((10, 250, 10), GREEN)),
        hdr_samples=samples(((128, 128, 128), HOT)),
        name="lower",
    )
    west = Leaf(samples=samples(((64, 64, 64), GREEN), ((192, 192, 32), BRIGHT), ((5, 250, 128), DIM)), name="west")
    return Split(
        0,
        0.0,
        Split(
            1,
            64.0,
            Split(DIAGONAL, DIAGONAL_DIST, Leaf(contents=SOLID, samples=Borrow("lower"), name="ne_corner"), north),
            Split(
                2,
                128.0,
                upper,
                Split(0, 192.0, Leaf(contents=SOLID, samples=UNLIT, name="shaft"), lower),
            ),
        ),
        Split(
            0,
            -192.0,
            west,
            Split(
                1,
                0.0,
                Leaf(contents=SOLID, samples=Borrow("west"), name="wall"),
                Leaf(samples=Borrow("north"), name="alcove"),
            ),
        ),
    )


DOOR = BrushModel(
    Split(2, 32.0, Leaf(contents=SOLID, name="door_top"), Leaf(contents=SOLID, name="door_bottom")),
    mins=(-32.0, -8.0, 0.0),
    maxs=(32.0, 8.0, 96.0),
    origin=(0.0, 0.0, 0.0),
)

ENTITIES = (
    {"classname": "worldspawn"},
    {"classname": "info_player_start", "origin": "64 -64 16"},
    {"classname": "prop_physics", "origin": "-100 100 40", "model": "models/crate.mdl"},
)


def build_rooms(
    layout: str = "indexed",
    *,
    brush_model: bool = True,
    extra_planes: bool = True,
    compress: bool | Collection[int] = (),
    **kwargs: Any,
) -> BuiltMap:
    """The rooms map; inline layout implies LDR only (``hdr="none"``) unless told otherwise."""
    if layout == "inline":
        kwargs.setdefault("hdr", "none")
        kwargs.setdefault("version", 19)
    return build_map(
        rooms_tree(multi=layout == "indexed"),
        ROOMS_BOX,
        layout=layout,  # type: ignore[arg-type]
        brush_models=[DOOR] if brush_model else [],
        extra_planes=[((0.0, 0.0, 1.0), 999.0), ((0.0, 1.0, 0.0), -77.0)] if extra_planes else [],
        compress=compress,
        entities=ENTITIES,
        **kwargs,
    )


def write_map(directory: Path, built: BuiltMap | bytes, name: str = "rooms.bsp") -> Path:
    path = directory / name
    path.write_bytes(built.data if isinstance(built, BuiltMap) else built)
    return path


# ---------------------------------------------------------------------------------------------
# Points


def world_nodes(m: BuiltMap) -> list[int]:
    """Nodes reached from the world head node (builder's arrays), pre-order."""
    out, stack = [], [int(m.models[0]["headnode"])]
    while stack:
        n = stack.pop()
        out.append(n)
        for c in reversed(m.nodes[n]["children"].tolist()):
            if c >= 0:
                stack.append(c)
    return out


def world_leaves(m: BuiltMap) -> set[int]:
    """Leafs some node reached from the world head node points to (format 1.3 keeps their samples only)."""
    return {-1 - c for n in world_nodes(m) for c in m.nodes[n]["children"].tolist() if c < 0}


def split_plane_points(m: BuiltMap, per_node: int = 6, seed: int = 1) -> np.ndarray:
    """Points whose coordinate is exactly an axial split's dist, spread over the node's box."""
    rng = np.random.default_rng(seed)
    parts = []
    for n in world_nodes(m):
        node = m.nodes[n]
        plane = m.planes[node["planenum"]]
        normal = plane["normal"].astype(np.float64)
        axes = np.flatnonzero(normal)
        if len(axes) != 1 or normal[axes[0]] != 1.0:
            continue
        pts = rng.uniform(node["mins"].astype(np.float64), node["maxs"].astype(np.float64), size=(per_node, 3))
        pts[:, axes[0]] = float(plane["dist"])
        parts.append(pts)
    return np.concatenate(parts)


def points_in_each_leaf(m: BuiltMap, per_leaf: int = 12, seed: int = 2) -> tuple[np.ndarray, set[int]]:
    """Random points in every world leaf's box that the builder puts in that leaf; which leaves got some."""
    rng = np.random.default_rng(seed)
    parts, covered = [], set()
    for leaf in m.leaves[1:]:
        lo, hi = np.asarray(leaf.mins, np.float64), np.asarray(leaf.maxs, np.float64)
        cand = rng.uniform(lo, hi, size=(per_leaf * 8, 3))
        inside = [p for p in cand if m.leaf_at(p) == leaf.index][:per_leaf]
        if inside:
            covered.add(leaf.index)
            parts.append(np.asarray(inside))
    return np.concatenate(parts), covered


def sample_points(m: BuiltMap, flavour: str) -> np.ndarray:
    """Every sample position (decoded with its source leaf's bounds), and a point just off each."""
    parts = [np.zeros((0, 3))]
    for leaf in m.leaves:
        if getattr(leaf, flavour) is not None:
            pos = m.sample_positions(leaf.index, flavour)
            parts += [pos, pos + 0.25]
    return np.concatenate(parts)


def rooms_points(m: BuiltMap, flavour: str = "ldr") -> np.ndarray:
    inside, _ = points_in_each_leaf(m)
    return np.concatenate([inside, split_plane_points(m), sample_points(m, flavour)])


def expected_lookup(m: BuiltMap, points: np.ndarray, flavour: str | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(leaf int32, lit bool, cube float32 [N, 6, 3]) from the builder's ground truth, per point.

    ``flavour`` None: the map is unlit, every point unlit.
    """
    leaf = np.array([m.leaf_at(p) for p in points], dtype=np.int32)
    lit = np.zeros(len(points), dtype=bool)
    cube = np.zeros((len(points), 6, 3), dtype=np.float32)
    if flavour is not None:
        for i, p in enumerate(points):
            got = m.ambient_at(p, flavour)  # type: ignore[arg-type]
            if got is not None:
                lit[i] = True
                cube[i] = np.asarray(got, dtype=np.float64).astype(np.float32)
    return leaf, lit, cube


def leaf_bounds(m: BuiltMap) -> np.ndarray:
    """int16 [L, 6] leaf bounds from the builder's truth."""
    return np.array([[*leaf.mins, *leaf.maxs] for leaf in m.leaves], dtype=np.int16)


def exact_point_on_plane(normal: tuple[float, float, float], dist: float, box: tuple[Any, Any]) -> np.ndarray:
    """A point p inside ``box`` (x, y ranges used) with ``nx*x + ny*y + nz*z == dist`` exactly.

    ``normal`` and ``dist`` are float32 values with nz == 0. x and y are dyadic (a / 2^m) and found
    by solving the integer equation, so every product and sum is exact in float64 whatever the
    evaluation order: d is exactly 0.
    """
    from fractions import Fraction

    nx, ny, nz = (Fraction(float(np.float32(v))) for v in normal)
    assert nz == 0
    target = Fraction(float(np.float32(dist)))
    (lo_x, lo_y, lo_z), (hi_x, hi_y, hi_z) = box
    for m in range(8, 24):
        scale = 2**m
        # nx*a + ny*b = target * scale with integers a, b: clear the denominators.
        den = max(nx.denominator, ny.denominator, target.denominator)
        A, B, C = int(nx * den), int(ny * den), target * scale * den
        if C.denominator != 1:
            continue
        C = int(C)
        g, u, v = _egcd(A, B)
        if C % g:
            continue
        a0, b0 = u * (C // g), v * (C // g)
        step_a, step_b = B // g, A // g
        # a = a0 + step_a t within [lo_x, hi_x] * scale
        t_lo = -((a0 - int(lo_x * scale)) // step_a)
        for t in range(t_lo, t_lo + 64):
            a, b = a0 + step_a * t, b0 - step_b * t
            x, y = Fraction(a, scale), Fraction(b, scale)
            if lo_x < x < hi_x and lo_y < y < hi_y:
                assert nx * x + ny * y == target
                return np.array([float(x), float(y), (lo_z + hi_z) / 2])
            if x >= hi_x:
                break
    raise AssertionError("no dyadic point on the plane inside the box")


def _egcd(a: int, b: int) -> tuple[int, int, int]:
    if b == 0:
        return a, 1, 0
    g, u, v = _egcd(b, a % b)
    return g, v, u - (a // b) * v
