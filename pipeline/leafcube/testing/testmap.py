"""Designed BSP maps with known trees and lighting (high-level builder for tests and the sample map).

Describe a world box and an axis-aligned kd-tree of :class:`Split` and :class:`Leaf` objects, each
leaf with its ambient samples, then :func:`build_map` emits the lumps (planes, nodes, leafs, models,
entities, lighting, the ambient data in one of three layouts, and optionally :class:`WorldLight`
records and a visibility lump) and returns a :class:`BuiltMap`: the file bytes plus the ground truth
(leaf bounds and flags, stored and resolved samples per leaf, a reference ambient lookup, the lights
as written and the PVS). All coordinates are Source units. Output is deterministic.

Numbering follows vbsp: leaf 0 is an extra solid "error" leaf no node points to; nodes are numbered
in pre-order and tree leaves from 1 in the same depth-first order, front child first; brush models'
nodes and leaves follow the world's. Planes come in pairs (plane 2k, its flipped twin 2k+1); nodes
use the even one.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Final, Literal

import numpy as np
from numpy.typing import ArrayLike

from leafcube.bsp import structs as s
from leafcube.testing.builder import Lump, entities_text, pack, visibility_lump, write_bsp

__all__ = [
    "UNLIT",
    "Borrow",
    "BrushModel",
    "BuiltMap",
    "Color",
    "Cube",
    "Layout",
    "Leaf",
    "LeafAmbient",
    "LeafInfo",
    "Sample",
    "Side",
    "Split",
    "WorldLight",
    "build_map",
    "decode_cube",
    "uniform_cube",
]

Vec3 = tuple[float, float, float]
Color = tuple[int, int, int, int]  # r, g, b (0..255), signed exponent (-128..127)
Cube = tuple[Color, Color, Color, Color, Color, Color]  # faces +X -X +Y -Y +Z -Z
Layout = Literal["inline", "per_leaf", "indexed"]
Side = Literal["compiled", "placeholder", "none"]
Flavour = Literal["ldr", "hdr"]

ZERO_CUBE: Final[Cube] = ((0, 0, 0, 0),) * 6
CONTENTS_EMPTY: Final = 0
CONTENTS_SOLID: Final = 1
_LIGHTMAP_DUMMY: Final = {"ldr": (128, 120, 110, 0), "hdr": (200, 190, 180, 1)}  # 16 luxels each


def uniform_cube(r: int, g: int, b: int, exponent: int = -8) -> Cube:
    """A cube with the same ColorRGBExp32 on all six faces (exponent -8: channel/256 linear)."""
    return ((r, g, b, exponent),) * 6


def decode_cube(cube: Cube) -> np.ndarray[Any, np.dtype[np.float64]]:
    """Linear (6, 3) colours of a cube: channel * 2**exponent (no /255), faces +X -X +Y -Y +Z -Z."""
    arr = np.asarray(cube, dtype=np.float64)
    return arr[:, :3] * np.exp2(arr[:, 3:4])


@dataclass(frozen=True)
class Sample:
    """One ambient sample: ``pos`` as 3 bytes (0..255) across the leaf's int16 bounds, and its cube."""

    pos: tuple[int, int, int]
    cube: Cube

    def __post_init__(self) -> None:
        if len(self.pos) != 3 or not all(0 <= v <= 255 for v in self.pos):
            raise ValueError(f"sample position {self.pos} is not 3 bytes 0..255")
        if len(self.cube) != 6 or any(len(c) != 4 for c in self.cube):
            raise ValueError("a cube is 6 faces of (r, g, b, exponent)")
        for r, g, b, e in self.cube:
            if not (all(0 <= v <= 255 for v in (r, g, b)) and -128 <= e <= 127):
                raise ValueError(f"colour {(r, g, b, e)} out of range (bytes 0..255, exponent -128..127)")


@dataclass(frozen=True)
class Borrow:
    """No samples of its own (count 0): firstAmbientSample = ``leaf`` (an index or a leaf name);
    ``None`` means the leaf itself, i.e. no ambient light."""

    leaf: int | str | None = None


UNLIT: Final = Borrow(None)
Ambient = Sequence[Sample] | Borrow


@dataclass(frozen=True)
class Leaf:
    """A tree leaf. ``samples`` serve both flavours unless ``hdr_samples`` is given. An empty
    sequence means :data:`UNLIT`. ``cluster``/``area`` default to -1/0 for solid leaves and to a
    running cluster number / area 1 for open ones. ``name`` lets :class:`Borrow` and tests refer to it."""

    contents: int = CONTENTS_EMPTY
    samples: Ambient = UNLIT
    hdr_samples: Ambient | None = None
    cluster: int | None = None
    area: int | None = None
    name: str | None = None
    flags: int = 0  # LEAF_FLAGS_* (7 bits), stored above the 9-bit area

    def __post_init__(self) -> None:
        if not 0 <= self.flags <= 0x7F:
            raise ValueError(f"leaf flags {self.flags} do not fit dleaf_t's 7 flag bits")


@dataclass(frozen=True)
class WorldLight:
    """One dworldlight_t record. ``cluster`` None: the cluster of the leaf holding ``origin`` by the
    map's own walk (-1 when that leaf is solid). ``shadow_cast_offset`` exists in version-1 lumps
    only (it must be zero in a version-0 map). Types, styles and flags are written as given."""

    type: int
    origin: Vec3
    intensity: Vec3
    normal: Vec3 = (0.0, 0.0, -1.0)
    cluster: int | None = None
    style: int = 0
    stopdot: float = 0.0
    stopdot2: float = 0.0
    exponent: float = 0.0
    radius: float = 0.0
    constant_attn: float = 0.0
    linear_attn: float = 0.0
    quadratic_attn: float = 1.0
    flags: int = 0
    texinfo: int = -1
    owner: int = 0
    shadow_cast_offset: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Split:
    """A node. ``axis`` 0/1/2 is the plane normal +X/+Y/+Z; a 3-vector is a general (unit) normal.
    ``front`` holds points with dot(normal, p) - dist >= 0, ``back`` the rest."""

    axis: int | Vec3
    dist: float
    front: Split | Leaf
    back: Split | Leaf


@dataclass(frozen=True)
class BrushModel:
    """An extra brush model (models[1..]): its own subtree over ``mins``..``maxs`` (world space)."""

    tree: Split
    mins: Vec3
    maxs: Vec3
    origin: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class LeafAmbient:
    """One leaf's ambient data on one flavour side, as stored and as it resolves.

    ``count``/``first`` are the index entry (per-leaf and inline layouts: 1 and the leaf index).
    ``source`` is the leaf whose samples and bounds apply (``None``: no ambient light); ``samples``
    are those samples (per-leaf/inline: one sample at (128, 128, 128) holding the stored cube)."""

    count: int
    first: int
    source: int | None
    samples: tuple[Sample, ...]


@dataclass(frozen=True)
class LeafInfo:
    """Ground truth for one leaf (int16 bounds as written)."""

    index: int
    name: str | None
    contents: int
    cluster: int
    area: int
    mins: tuple[int, int, int]
    maxs: tuple[int, int, int]
    ldr: LeafAmbient | None  # None: that side's ambient lumps are empty
    hdr: LeafAmbient | None
    flags: int = 0


@dataclass(frozen=True)
class BuiltMap:
    """A designed map: ``data`` is the file; the rest is ground truth (arrays little-endian)."""

    data: bytes
    lumps: Mapping[int, Lump]  # uncompressed payloads as handed to write_bsp
    version: int
    layout: Layout
    sides: Mapping[Flavour, Side]
    planes: np.ndarray[Any, Any]  # DPLANE_T
    nodes: np.ndarray[Any, Any]  # DNODE_T
    models: np.ndarray[Any, Any]  # DMODEL_T
    leaves: tuple[LeafInfo, ...]
    entities: tuple[Mapping[str, str], ...]
    names: Mapping[str, int] = field(default_factory=dict)
    lights: tuple[WorldLight, ...] = ()  # LDR lights (lump 15), clusters resolved
    hdr_lights: tuple[WorldLight, ...] = ()  # HDR lights (lump 54), clusters resolved
    light_lump_version: int = 0
    visibility: Mapping[int, frozenset[int]] | None = None  # cluster -> clusters it sees (itself too)
    num_clusters: int = 0  # numclusters of the vis lump (max leaf cluster + 1); 0 without one

    def leaf(self, name: str) -> LeafInfo:
        """The leaf called ``name``."""
        return self.leaves[self.names[name]]

    def leaf_flags(self, leaf: int | str) -> int:
        """The 7 flag bits (LEAF_FLAGS_*) written for ``leaf`` (an index or a name)."""
        return self.leaves[self.names[leaf] if isinstance(leaf, str) else leaf].flags

    def pvs(self) -> np.ndarray[Any, np.dtype[np.bool_]] | None:
        """The PVS as written, bool [C, C] (``[a, b]``: a sees b); None when the map has no vis lump."""
        return None if self.visibility is None else _pvs_matrix(self.visibility, self.num_clusters)

    def world_lights(self, flavour: Flavour = "ldr") -> np.ndarray[Any, Any]:
        """The lights of one side as DWORLDLIGHT_V1_T records (what a reader returns for lump 15 or 54)."""
        return _light_records(self.hdr_lights if flavour == "hdr" else self.lights)

    def leaf_at(self, point: ArrayLike, model: int = 0) -> int:
        """The leaf index containing ``point`` (vbsp's PointLeafnum: d >= 0 goes to children[0]).

        ``d = nx*x + ny*y + nz*z - dist`` in float64, left to right, as the sidecar format specifies
        (``np.dot`` may sum in another order or fuse, which flips points that lie on a plane).
        """
        return _walk(self.planes, self.nodes, int(self.models[model]["headnode"]), point)

    def sample_positions(self, leaf: int, flavour: Flavour) -> np.ndarray[Any, np.dtype[np.float64]]:
        """World positions (n, 3) of the samples for ``leaf``, decoded with the source leaf's bounds."""
        amb = getattr(self.leaves[leaf], flavour)
        if amb is None or amb.source is None:
            return np.zeros((0, 3))
        src = self.leaves[amb.source]
        lo, hi = np.asarray(src.mins, np.float64), np.asarray(src.maxs, np.float64)
        raw = np.asarray([smp.pos for smp in amb.samples], dtype=np.float64).reshape(-1, 3)
        return lo + raw / 255.0 * (hi - lo)

    def ambient_at(self, point: ArrayLike, flavour: Flavour) -> np.ndarray[Any, Any] | None:
        """Reference ambient cube (6, 3 linear) at ``point``: inverse-squared-distance weighted
        average, w = 1 / (d^2 + 1), over the leaf's (or its borrowed leaf's) samples; ``None`` if unlit."""
        leaf = self.leaf_at(point)
        amb = getattr(self.leaves[leaf], flavour)
        if amb is None or amb.source is None or not amb.samples:
            return None
        pos = self.sample_positions(leaf, flavour)
        w = 1.0 / (np.sum((pos - np.asarray(point, np.float64)) ** 2, axis=1) + 1.0)
        cubes = np.stack([decode_cube(smp.cube) for smp in amb.samples])
        result: np.ndarray[Any, Any] = np.tensordot(w, cubes, axes=1) / w.sum()
        return result


def _walk(planes: np.ndarray[Any, Any], nodes: np.ndarray[Any, Any], head: int, point: ArrayLike) -> int:
    x, y, z = (float(v) for v in np.asarray(point, dtype=np.float64).reshape(3))
    node = head
    while node >= 0:
        plane = planes[nodes[node]["planenum"]]
        nx, ny, nz = (float(v) for v in plane["normal"])
        d = nx * x + ny * y + nz * z - float(plane["dist"])
        node = int(nodes[node]["children"][0 if d >= 0 else 1])
    return -1 - node


# ---------------------------------------------------------------------------------------------
# World lights and visibility


def _light_records(lights: Sequence[WorldLight]) -> np.ndarray[Any, Any]:
    """DWORLDLIGHT_V1_T records for lights whose clusters are resolved."""
    out = np.zeros(len(lights), dtype=s.DWORLDLIGHT_V1_T)
    if lights:
        for name in s.DWORLDLIGHT_V1_T.names or ():
            out[name] = [getattr(light, name) for light in lights]
    return out


def _resolve_lights(
    lights: Sequence[WorldLight], version: int, cluster_at: Callable[[Vec3], int]
) -> tuple[WorldLight, ...]:
    resolved = []
    for light in lights:
        if version == 0 and any(light.shadow_cast_offset):
            raise ValueError("shadow_cast_offset needs light_lump_version=1 (version-0 records have no such field)")
        cluster = cluster_at(light.origin) if light.cluster is None else light.cluster
        resolved.append(replace(light, cluster=cluster))
    return tuple(resolved)


def _light_lump(lights: Sequence[WorldLight], version: int, big_endian: bool) -> bytes:
    records = _light_records(lights)
    if version == 0:
        narrow = np.zeros(len(records), dtype=s.DWORLDLIGHT_V0_T)
        for name in s.DWORLDLIGHT_V0_T.names or ():
            narrow[name] = records[name]
        records = narrow
    return pack(records, big_endian=big_endian)


def _visibility(
    visibility: Mapping[int, Collection[int]], leaf_clusters: Sequence[int]
) -> tuple[dict[int, frozenset[int]], int]:
    """(cluster -> the clusters it sees, itself included, for every cluster; numclusters)."""
    named = [c for c, seen in visibility.items() for c in (c, *seen)]
    if any(c < 0 for c in named):
        raise ValueError(f"cluster numbers in visibility must be >= 0, got {sorted(c for c in named if c < 0)}")
    clusters = max([c + 1 for c in leaf_clusters] + [c + 1 for c in named] + [0])
    table = {c: frozenset({c, *visibility.get(c, ())}) for c in range(clusters)}
    return table, clusters


def _pvs_matrix(table: Mapping[int, frozenset[int]], clusters: int) -> np.ndarray[Any, np.dtype[np.bool_]]:
    matrix = np.zeros((clusters, clusters), dtype=np.bool_)
    for cluster, seen in table.items():
        matrix[cluster, sorted(seen)] = True
    return matrix


# ---------------------------------------------------------------------------------------------
# Tree emission


@dataclass
class _Region:
    mins: list[float]
    maxs: list[float]
    halfspaces: list[tuple[Vec3, float]] = field(default_factory=list)  # n . p <= d

    def bounds(self) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
        if any(lo > hi for lo, hi in zip(self.mins, self.maxs, strict=True)):
            raise ValueError(f"empty region {self.mins}..{self.maxs}: a split lies outside its box")
        lo, hi = np.asarray(self.mins, np.float64), np.asarray(self.maxs, np.float64)
        if self.halfspaces:
            lo, hi = self._polytope_bounds(lo, hi)
        return _int16(np.floor(lo + 1e-4)), _int16(np.ceil(hi - 1e-4))  # 1e-4: float32 plane noise

    def _polytope_bounds(
        self, lo: np.ndarray[Any, Any], hi: np.ndarray[Any, Any]
    ) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
        eye = np.eye(3)
        rows = [(eye[a], hi[a]) for a in range(3)] + [(-eye[a], -lo[a]) for a in range(3)]
        rows += [(np.asarray(n, np.float64), d) for n, d in self.halfspaces]
        normals = np.asarray([r[0] for r in rows])
        dists = np.asarray([r[1] for r in rows])
        tol = 1e-6 * (1.0 + float(np.abs(dists).max()))
        verts = []
        for i, j, k in itertools.combinations(range(len(rows)), 3):
            m = normals[[i, j, k]]
            if abs(np.linalg.det(m)) < 1e-9:
                continue
            p = np.linalg.solve(m, dists[[i, j, k]])
            if np.all(normals @ p <= dists + tol):
                verts.append(p)
        if not verts:
            raise ValueError("empty region: the general planes cut away the whole box")
        pts = np.asarray(verts)
        return pts.min(axis=0), pts.max(axis=0)


def _int16(v: np.ndarray[Any, Any]) -> tuple[int, int, int]:
    c = np.clip(v, -32768, 32767).astype(int)
    return int(c[0]), int(c[1]), int(c[2])


class _Emitter:
    """Numbers nodes/leaves depth-first and collects planes (deduplicated pairs)."""

    def __init__(self, error_leaf: Leaf) -> None:
        self.planes: list[tuple[Vec3, float, int]] = []
        self.plane_index: dict[tuple[Vec3, float], int] = {}
        self.nodes: list[tuple[int, int, int, tuple[int, int, int], tuple[int, int, int]]] = []
        self.leaves: list[tuple[Leaf, tuple[int, int, int], tuple[int, int, int]]] = [
            (error_leaf, (0, 0, 0), (0, 0, 0))
        ]

    def add_plane(self, normal: Vec3, dist: float) -> int:
        n32 = np.asarray(normal, np.float32)
        key = (_vec3(n32), float(np.float32(dist)))
        if key not in self.plane_index:
            nz = np.flatnonzero(n32)
            ptype = int(nz[0]) if len(nz) == 1 else 3 + int(np.argmax(np.abs(n32)))
            self.plane_index[key] = len(self.planes)
            self.planes.append((key[0], key[1], ptype))
            self.planes.append((_vec3(0.0 - n32), 0.0 - key[1], ptype))  # 0.0 - x: no negative zeros
        return self.plane_index[key]

    def emit(self, node: Split | Leaf, region: _Region) -> int:
        mins, maxs = region.bounds()
        if isinstance(node, Leaf):
            self.leaves.append((node, mins, maxs))
            return -len(self.leaves)  # -1 - index
        index = len(self.nodes)
        self.nodes.append((0, 0, 0, mins, maxs))
        front = _Region(list(region.mins), list(region.maxs), list(region.halfspaces))
        back = _Region(list(region.mins), list(region.maxs), list(region.halfspaces))
        if isinstance(node.axis, int):
            if node.axis not in (0, 1, 2):
                raise ValueError(f"split axis {node.axis} is not 0, 1 or 2")
            normal: Vec3 = _vec3(np.eye(3)[node.axis])
            front.mins[node.axis] = max(front.mins[node.axis], node.dist)
            back.maxs[node.axis] = min(back.maxs[node.axis], node.dist)
        else:
            normal = node.axis
            front.halfspaces.append((_vec3(-np.asarray(normal, np.float64)), -node.dist))
            back.halfspaces.append((normal, node.dist))
        plane = self.add_plane(normal, node.dist)
        child0 = self.emit(node.front, front)
        child1 = self.emit(node.back, back)
        self.nodes[index] = (plane, child0, child1, mins, maxs)
        return index


def _vec3(v: Any) -> Vec3:
    return float(v[0]), float(v[1]), float(v[2])


# ---------------------------------------------------------------------------------------------
# Ambient data


def _own_ambient(leaf: Leaf, flavour: Flavour) -> Ambient:
    amb = leaf.hdr_samples if flavour == "hdr" and leaf.hdr_samples is not None else leaf.samples
    if not isinstance(amb, Borrow) and len(amb) == 0:
        return UNLIT
    return amb


def _resolve(target: int | str | None, own: int, names: Mapping[str, int], count: int) -> int:
    if target is None:
        return own
    index = names[target] if isinstance(target, str) else target
    if not 0 <= index < count:
        raise ValueError(f"leaf {own} borrows from leaf {target}, which does not exist")
    return index


def _ambient_side(
    leaves: Sequence[Leaf], flavour: Flavour, side: Side, layout: Layout, names: Mapping[str, int]
) -> tuple[list[LeafAmbient], list[Sample]]:
    """Per-leaf truth and the flat sample list (indexed) or one sample per leaf (per-leaf/inline)."""
    n = len(leaves)
    if side != "compiled":
        zero = Sample((0, 0, 0), ZERO_CUBE)
        return [LeafAmbient(1, i, i, (zero,)) for i in range(n)], [zero] * n
    own = [_own_ambient(leaf, flavour) for leaf in leaves]
    truth: list[LeafAmbient] = []
    flat: list[Sample] = []
    if layout == "indexed":
        for i, amb in enumerate(own):
            if isinstance(amb, Borrow):
                src = _resolve(amb.leaf, i, names, n)
                src_amb = own[src]
                got = () if src == i or isinstance(src_amb, Borrow) else tuple(src_amb)
                truth.append(LeafAmbient(0, src, None if src == i else src, got))
            else:
                truth.append(LeafAmbient(len(amb), len(flat), i, tuple(amb)))
                flat.extend(amb)
        if len(flat) > 0xFFFF + 1 or any(t.count > 0xFFFF for t in truth):
            raise ValueError(f"{len(flat)} samples do not fit the 16-bit index")
        return truth, flat
    for i, amb in enumerate(own):
        if isinstance(amb, Borrow):
            src = _resolve(amb.leaf, i, names, n)
            amb = own[src] if src != i else (Sample((128, 128, 128), ZERO_CUBE),)
            if isinstance(amb, Borrow):
                amb = (Sample((128, 128, 128), ZERO_CUBE),)
        if len(amb) != 1:
            raise ValueError(f"leaf {i} has {len(amb)} samples; the {layout} layout stores one cube per leaf")
        one = Sample((128, 128, 128), amb[0].cube)
        truth.append(LeafAmbient(1, i, i, (one,)))
        flat.append(one)
    return truth, flat


def _cubes(samples: Sequence[Sample]) -> np.ndarray[Any, Any]:
    arr = np.zeros(len(samples), dtype=s.COMPRESSED_LIGHT_CUBE)
    if samples:
        raw = np.asarray([smp.cube for smp in samples], dtype=np.int64)
        arr["color"]["rgb"] = raw[:, :, :3]
        arr["color"]["exponent"] = raw[:, :, 3]
    return arr


# ---------------------------------------------------------------------------------------------
# The map


def build_map(
    tree: Split,
    world: tuple[Vec3, Vec3],
    *,
    layout: Layout = "indexed",
    ldr: Side = "compiled",
    hdr: Side = "compiled",
    version: int = 20,
    l4d2_order: bool = False,
    big_endian: bool = False,
    compress: bool | Collection[int] = (),
    entities: Sequence[Mapping[str, str]] | None = None,
    brush_models: Sequence[BrushModel] = (),
    extra_planes: Sequence[tuple[Vec3, float]] = (),
    error_leaf: Leaf | None = None,
    map_revision: int = 1,
    lights: Sequence[WorldLight] = (),
    hdr_lights: Sequence[WorldLight] | None = None,
    light_lump_version: int = 0,
    visibility: Mapping[int, Collection[int]] | None = None,
) -> BuiltMap:
    """Emit a map for ``tree`` over the box ``world`` = (mins, maxs) in Source units.

    ``layout``: "inline" (leaf lump version 0 with a cube per leaf, LDR only, ``hdr`` must be
    "none"), "per_leaf" (lumps 56/55 hold one 24-byte cube per leaf, lump version = filelen, 52/51
    empty) or "indexed" (52/51 index + 28-byte samples in 56/55). Per side ``ldr``/``hdr``:
    "compiled" (lighting lump 8/53 non-empty, ambient from the leaves), "placeholder" (what vbsp
    writes for the side vrad skipped: lighting lump empty, one all-zero sample per leaf) or "none"
    (all that side's lumps empty). The per-leaf and inline layouts need exactly one sample per leaf
    (or a borrow, which copies the borrowed leaf's cube; unlit leaves get a zero cube).
    ``compress``: True or lump indices to store LZMA-compressed (empty lumps stay uncompressed).
    ``entities`` default to a lone worldspawn. ``extra_planes`` are appended (as pairs) unused.
    ``error_leaf`` replaces the default leaf 0 (solid, cluster 0).
    ``lights`` go to lump 15 when ``ldr`` is not "none", ``hdr_lights`` (default: the same) to
    lump 54 when ``hdr`` is not "none", as ``light_lump_version`` 0 (88-byte) or 1 (100-byte)
    records; both lumps carry that version even when empty. ``visibility`` maps a cluster to the
    clusters it sees (each sees itself anyway; unnamed clusters see only themselves); numclusters is
    the largest leaf or named cluster + 1. It is written to lump 4 as VVIS does (PVS rows, then the
    PAS, run-length coded); None leaves lump 4 empty (vvis not run). Raises ``ValueError`` on a bad design.
    """
    if layout == "inline" and hdr != "none":
        raise ValueError("the inline layout (leaf lump version 0) holds LDR only: pass hdr='none'")
    if light_lump_version not in (0, 1):
        raise ValueError(f"light_lump_version is 0 (88-byte) or 1 (100-byte records), got {light_lump_version}")
    emitter = _Emitter(error_leaf or Leaf(contents=CONTENTS_SOLID, cluster=0, area=0))
    wmins, wmaxs = world
    emitter.emit(tree, _Region(list(wmins), list(wmaxs)))
    heads = [0]
    for model in brush_models:
        heads.append(len(emitter.nodes))
        emitter.emit(model.tree, _Region(list(model.mins), list(model.maxs)))
    for normal, dist in extra_planes:
        emitter.add_plane(normal, dist)

    planes = np.zeros(len(emitter.planes), dtype=s.DPLANE_T)
    for i, (normal, dist, ptype) in enumerate(emitter.planes):
        planes[i] = (normal, dist, ptype)
    nodes = np.zeros(len(emitter.nodes), dtype=s.DNODE_T)
    for i, (plane, c0, c1, mins, maxs) in enumerate(emitter.nodes):
        nodes[i] = (plane, (c0, c1), mins, maxs, 0, 0, 0, 0)
    models = np.zeros(1 + len(brush_models), dtype=s.DMODEL_T)
    models[0] = (wmins, wmaxs, (0, 0, 0), 0, 0, 0)
    for i, model in enumerate(brush_models, start=1):
        models[i] = (model.mins, model.maxs, model.origin, heads[i], 0, 0)

    leaf_specs = [leaf for leaf, _, _ in emitter.leaves]
    names: dict[str, int] = {}
    for i, leaf in enumerate(leaf_specs):
        if leaf.name is not None:
            if leaf.name in names:
                raise ValueError(f"two leaves are called {leaf.name!r}")
            names[leaf.name] = i
    clusters = itertools.count()
    infos: list[dict[str, Any]] = []
    for i, (leaf, mins, maxs) in enumerate(emitter.leaves):
        solid = leaf.contents != CONTENTS_EMPTY
        cluster = leaf.cluster if leaf.cluster is not None else (-1 if solid else next(clusters))
        area = leaf.area if leaf.area is not None else (0 if solid else 1)
        infos.append(dict(index=i, name=leaf.name, contents=leaf.contents, cluster=cluster, area=area,
                          mins=mins, maxs=maxs, ldr=None, hdr=None, flags=leaf.flags))  # fmt: skip

    sides: dict[Flavour, Side] = {"ldr": ldr, "hdr": hdr}
    lumps: dict[int, Lump] = {}
    flat: dict[Flavour, list[Sample]] = {}
    for flavour, side in sides.items():
        if side == "none":
            continue
        truth, flat[flavour] = _ambient_side(leaf_specs, flavour, side, layout, names)
        for info, t in zip(infos, truth, strict=True):
            info[flavour] = t
        if side == "compiled":
            lighting = np.zeros(16, dtype=s.COLOR_RGB_EXP32)
            r, g, b, e = _LIGHTMAP_DUMMY[flavour]
            lighting["rgb"], lighting["exponent"] = (r, g, b), e
            lumps[s.LUMP_LIGHTING if flavour == "ldr" else s.LUMP_LIGHTING_HDR] = Lump(lighting.tobytes(), 1)

    leaf_dtype = s.DLEAF_V0_T if layout == "inline" else s.DLEAF_T
    leaf_arr = np.zeros(len(infos), dtype=leaf_dtype)
    for key in ("contents", "cluster", "mins", "maxs"):
        leaf_arr[key] = [info[key] for info in infos]
    area_flags = [(info["area"] & 0x1FF) | (info["flags"] << 9) for info in infos]
    leaf_arr["area_flags"] = np.array(area_flags, dtype=np.uint16).view(np.int16)  # flags reach the sign bit
    leaf_arr["leafWaterDataID"] = -1
    if layout == "inline" and "ldr" in flat:
        leaf_arr["ambient"] = _cubes(flat["ldr"])

    big = big_endian
    lumps[s.LUMP_PLANES] = Lump(pack(planes, big_endian=big))
    lumps[s.LUMP_NODES] = Lump(pack(nodes, big_endian=big))
    lumps[s.LUMP_LEAFS] = Lump(pack(leaf_arr, big_endian=big), 0 if layout == "inline" else 1)
    lumps[s.LUMP_MODELS] = Lump(pack(models, big_endian=big))
    ents = tuple(entities) if entities is not None else ({"classname": "worldspawn"},)
    lumps[s.LUMP_ENTITIES] = Lump(entities_text(ents))
    for flavour, samples in flat.items():
        hdr_side = flavour == "hdr"
        index_lump = s.LUMP_LEAF_AMBIENT_INDEX_HDR if hdr_side else s.LUMP_LEAF_AMBIENT_INDEX
        sample_lump = s.LUMP_LEAF_AMBIENT_LIGHTING_HDR if hdr_side else s.LUMP_LEAF_AMBIENT_LIGHTING
        if layout == "indexed":
            index = np.zeros(len(infos), dtype=s.DLEAF_AMBIENT_INDEX_T)
            index["ambientSampleCount"] = [info[flavour].count for info in infos]
            index["firstAmbientSample"] = [info[flavour].first for info in infos]
            arr = np.zeros(len(samples), dtype=s.DLEAF_AMBIENT_LIGHTING_T)
            arr["cube"] = _cubes(samples)
            for axis, key in enumerate("xyz"):
                arr[key] = [smp.pos[axis] for smp in samples]
            lumps[index_lump] = Lump(pack(index, big_endian=big))
            lumps[sample_lump] = Lump(pack(arr, big_endian=big), 1)
        elif layout == "per_leaf":
            data = pack(_cubes(samples), big_endian=big)
            lumps[sample_lump] = Lump(data, len(data))

    def cluster_at(point: Vec3) -> int:
        info = infos[_walk(planes, nodes, 0, point)]
        return -1 if info["contents"] & CONTENTS_SOLID else int(info["cluster"])

    ldr_lights = _resolve_lights(lights, light_lump_version, cluster_at)
    hdr_list = _resolve_lights(lights if hdr_lights is None else hdr_lights, light_lump_version, cluster_at)
    light_sides = ((ldr, s.LUMP_WORLDLIGHTS, ldr_lights), (hdr, s.LUMP_WORLDLIGHTS_HDR, hdr_list))
    for side, light_lump, side_lights in light_sides:
        if side != "none":
            lumps[light_lump] = Lump(_light_lump(side_lights, light_lump_version, big), light_lump_version)
    vis_table: dict[int, frozenset[int]] | None = None
    num_clusters = 0
    if visibility is not None:
        vis_table, num_clusters = _visibility(visibility, [int(info["cluster"]) for info in infos])
        lumps[s.LUMP_VISIBILITY] = Lump(visibility_lump(_pvs_matrix(vis_table, num_clusters), big_endian=big))

    if compress is True:
        wanted: Collection[int] = range(s.HEADER_LUMPS)
    else:
        wanted = () if compress is False else compress
    stored = {i: Lump(lump.data, lump.version, i in wanted) for i, lump in sorted(lumps.items())}
    data = write_bsp(stored, version=version, map_revision=map_revision, l4d2_order=l4d2_order,
                     big_endian=big_endian)  # fmt: skip
    return BuiltMap(
        data=data,
        lumps=stored,
        version=version,
        layout=layout,
        sides=sides,
        planes=planes,
        nodes=nodes,
        models=models,
        leaves=tuple(LeafInfo(**info) for info in infos),
        entities=ents,
        names=names,
        lights=ldr_lights if ldr != "none" else (),
        hdr_lights=hdr_list if hdr != "none" else (),
        light_lump_version=light_lump_version,
        visibility=vis_table,
        num_clusters=num_clusters,
    )


def format_origin(x: float, y: float, z: float) -> str:
    """An entity ``origin`` value, e.g. ``"16 32 8"`` (integers without a decimal point)."""
    return " ".join(str(int(v)) if float(v).is_integer() else repr(float(v)) for v in (x, y, z))
