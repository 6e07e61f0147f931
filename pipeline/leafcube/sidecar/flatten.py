"""Flatten a :class:`~leafcube.bsp.world.World` into the sidecar's arrays and the manifest's
description of them: the one place that turns the BSP reader's structs into the sidecar's.

The arrays are declared in :mod:`leafcube.sidecar.format` and their meaning specified in
:mod:`leafcube.sidecar`. Flattening is a pure function of the world: the same BSP gives the same
arrays, element for element.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final

import numpy as np

from leafcube.bsp.ambient import resolve_borrowing
from leafcube.bsp.structs import (
    DWL_FLAGS_INAMBIENTCUBE,
    EMIT_POINT,
    EMIT_QUAKELIGHT,
    EMIT_SKYAMBIENT,
    EMIT_SKYLIGHT,
    EMIT_SPOTLIGHT,
    EMIT_SURFACE,
    LUMP_NODES,
    LUMP_PLANES,
    lump_name,
)
from leafcube.bsp.world import WORLDLIGHT_LUMP, World
from leafcube.errors import BspFormatError
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.format import (
    LIGHT_FLAG_IN_AMBIENT_CUBE,
    LIGHT_POINT,
    LIGHT_SKY,
    LIGHT_SPOT,
    LIGHT_SURFACE,
    MAX_LIGHTS,
    MAX_STYLE,
)
from leafcube.sidecar.manifest import (
    EntityLightingOrigin,
    Lighting,
    LightStyle,
    SourceBsp,
    StaticPropsInfo,
    WorldLights,
)
from leafcube.sidecar.props import PropsFlattened

# A real tree is a few dozen levels deep; the bound stops a degenerate or hostile tree early.
MAX_TREE_DEPTH: Final = 1024
# The BSP's emittype_t of each run-time light, and the sidecar's code for it.
SIDECAR_LIGHT_TYPE: Final = {
    EMIT_SURFACE: LIGHT_SURFACE,
    EMIT_POINT: LIGHT_POINT,
    EMIT_SPOTLIGHT: LIGHT_SPOT,
    EMIT_SKYLIGHT: LIGHT_SKY,
}
RUNTIME_LIGHT_TYPES: Final = tuple(SIDECAR_LIGHT_TYPE)
DROPPED_LIGHT_TYPES: Final = (EMIT_QUAKELIGHT, EMIT_SKYAMBIENT)


def preorder_nodes(children: np.ndarray, head: int, leaf_count: int, where: str) -> np.ndarray:
    """The node indices reached from ``head``, depth-first pre-order, front child first.

    Raises BspFormatError when a child is out of range, a node is reached twice (a cycle or a
    shared subtree) or the tree is deeper than MAX_TREE_DEPTH.
    """
    node_count = len(children)
    order: list[int] = []
    # Python lists, not numpy indexing: one tolist() instead of a numpy scalar per child read.
    pairs: list[list[int]] = children.tolist()
    seen = [False] * node_count
    stack: list[tuple[int, int]] = [(head, 0)]
    while stack:
        node, depth = stack.pop()
        if seen[node]:
            raise BspFormatError(f"{where}: node {node} is reached twice from the root (a cycle or shared subtree)")
        if depth > MAX_TREE_DEPTH:
            raise BspFormatError(f"{where}: the tree is deeper than {MAX_TREE_DEPTH} nodes")
        seen[node] = True
        order.append(node)
        front, back = pairs[node]
        for child in (back, front):  # pushed back first so the front subtree comes out first
            if child >= 0:
                if child >= node_count:
                    raise BspFormatError(f"{where}: node {node} has child node {child}, of {node_count}")
                stack.append((child, depth + 1))
            elif -1 - child >= leaf_count:
                raise BspFormatError(f"{where}: node {node} has child leaf {-1 - child}, of {leaf_count}")
    return np.array(order, dtype=np.int64)


def flatten(world: World, props: PropsFlattened | None = None) -> tuple[SidecarArrays, tuple[str, ...]]:
    """The sidecar arrays for ``world`` and any warnings raised while resolving its ambient data.

    ``props`` is the map's static props (:func:`leafcube.sidecar.props.flatten_props`, which needs the
    open BSP, the model files and the solid tree of ``flatten(world)``'s arrays); None gives a sidecar
    without props (R = Q = V = 0)."""
    name = world.file_name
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

    leaf_ambient, positions, colors, exponents, warnings = ambient_arrays(world, kept_children)
    arrays = SidecarArrays(
        **(props.arrays if props is not None else {}),
        leafContents=np.ascontiguousarray(world.leaf_contents, dtype=np.int32),
        **flatten_lights(world),
        planes=planes,
        nodes=nodes,
        leafBounds=np.ascontiguousarray(world.leaf_bounds, dtype=np.int16),
        leafAmbient=np.ascontiguousarray(leaf_ambient, dtype=np.int32),
        samplePositions=positions,
        sampleColors=colors,
        sampleExponents=exponents,
    )
    return arrays, warnings


AmbientArrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]


def ambient_arrays(world: World, children: np.ndarray, *, reachable_only: bool = True) -> AmbientArrays:
    """(leafAmbient, samplePositions, sampleColors, sampleExponents, warnings) of ``world``'s chosen
    ambient lighting, borrowing resolved. ``children`` are the kept nodes' children; with
    ``reachable_only`` (format 1.3) the samples no reached leaf uses are left out
    (:func:`reachable_samples`); without it, every sample and the BSP's ranges of every leaf, as
    format 1.2 stored them (kept for tests that compare the two)."""
    side = world.ambient
    if side is None:
        leaf_ambient = np.tile(np.array([-1, 0, 0], dtype=np.int32), (len(world.leaf_bounds), 1))
        return leaf_ambient, np.zeros((0, 3), np.uint8), np.zeros((0, 6, 3), np.uint8), np.zeros((0, 6), np.int8), ()
    resolved = resolve_borrowing(side, f"{world.file_name}: lump {'/'.join(map(str, side.lumps))} ({side.flavour})")
    leaf_ambient, samples = resolved.leaf_ambient, side.samples
    if reachable_only:
        leaf_ambient, kept = reachable_samples(leaf_ambient, children, len(samples))
        samples = samples[kept]
    positions = np.stack([samples["x"], samples["y"], samples["z"]], axis=1).astype(np.uint8)
    colors = np.ascontiguousarray(samples["cube"]["color"]["rgb"], dtype=np.uint8).reshape(-1, 6, 3)
    exponents = np.ascontiguousarray(samples["cube"]["color"]["exponent"], dtype=np.int8).reshape(-1, 6)
    return np.ascontiguousarray(leaf_ambient, dtype=np.int32), positions, colors, exponents, resolved.warnings


def reachable_samples(
    leaf_ambient: np.ndarray, children: np.ndarray, sample_count: int
) -> tuple[np.ndarray, np.ndarray]:
    """Format 1.3: keep only the samples a walk from the world's root can use.

    ``leaf_ambient`` is the resolved (source, first, count) of every leaf, ``children`` the kept
    nodes' children (a negative child is leaf ``-1 - c``). Returns the new leafAmbient, in which
    every leaf no node points to (brush models' leafs, leaf 0) is unlit (-1, 0, 0), and the
    ascending indices of the samples kept: those in the range of a reached leaf, borrowed ranges
    included. Each kept range stays contiguous and in order, so a reached leaf's lookup is
    unchanged bit for bit; leaf numbers and every per-leaf array keep their rows.
    """
    reached = np.zeros(len(leaf_ambient), dtype=bool)
    leafs = -1 - children[children < 0]
    reached[leafs] = True
    out = leaf_ambient.astype(np.int64)
    out[~reached] = (-1, 0, 0)
    src, first, count = out[:, 0], out[:, 1], out[:, 2]
    live = (src >= 0) & (count > 0)
    # Mark each live range [first, first + count) with a +1/-1 difference array: O(L + S).
    edges = np.zeros(sample_count + 1, dtype=np.int64)
    np.add.at(edges, first[live], 1)
    np.add.at(edges, first[live] + count[live], -1)
    used = np.cumsum(edges[:-1]) > 0
    new_index = np.cumsum(used) - 1
    out[live, 1] = new_index[first[live]]
    out[~live] = (-1, 0, 0)
    return out.astype(np.int32), np.flatnonzero(used)


def runtime_lights(world: World) -> np.ndarray:
    """The world-light records a client adds at run time (surface, point, spot, sky), in lump order:
    quakelights (never written by VRAD) and skyambient (already in the cube) are dropped."""
    return world.lights[np.isin(world.lights["type"], RUNTIME_LIGHT_TYPES)]


def flatten_lights(world: World) -> dict[str, np.ndarray]:
    """The five format-1.1 arrays: leafVis, lightParams, lightInfo, clusterLights, visibleLights."""
    name = world.file_name
    lump = lump_name(WORLDLIGHT_LUMP[world.lights_flavour]) if world.lights_flavour else "world lights"
    lights = runtime_lights(world)
    # A set, not np.setdiff1d: that imports numpy.ma (~15 ms of every build process's start-up).
    unknown = sorted(set(world.lights["type"].tolist()) - {*RUNTIME_LIGHT_TYPES, *DROPPED_LIGHT_TYPES})
    if unknown:
        raise BspFormatError(f"{name}: {lump}: expected light types 0..5, found type {unknown[0]}")
    if len(lights) > MAX_LIGHTS:
        raise BspFormatError(f"{name}: {lump}: expected at most {MAX_LIGHTS} lights, found {len(lights)}")
    style = lights["style"]
    bad = np.flatnonzero((style < 0) | (style > MAX_STYLE))
    if bad.size:
        raise BspFormatError(f"{name}: {lump}: expected light styles 0..{MAX_STYLE}, found {int(style[bad[0]])}")
    exponent = lights["exponent"]
    params = np.column_stack(
        [
            lights["origin"],
            lights["intensity"],
            lights["normal"],
            lights["stopdot"],
            lights["stopdot2"],
            np.where(exponent == 0, np.float32(1), exponent),  # 0 and 1 both mean linear
            lights["radius"],
            lights["constant_attn"],
            lights["linear_attn"],
            lights["quadratic_attn"],
        ]
    ).astype(np.float32)
    if not np.all(np.isfinite(params)):
        raise BspFormatError(f"{name}: {lump}: light {int(np.flatnonzero(~np.isfinite(params).all(1))[0])} "
                             "has a NaN or infinite field")  # fmt: skip
    kind = np.array([SIDECAR_LIGHT_TYPE[k] for k in lights["type"].tolist()], dtype=np.int32)
    in_cube = np.where(lights["flags"] & DWL_FLAGS_INAMBIENTCUBE, LIGHT_FLAG_IN_AMBIENT_CUBE, 0)
    info = np.column_stack([kind, style, in_cube]).astype(np.int32)
    cluster_lights, visible = light_lists(world, lights)
    return {
        "leafVis": np.ascontiguousarray(world.leaf_vis, dtype=np.int16),
        "lightParams": params.reshape(-1, 16),
        "lightInfo": info.reshape(-1, 3),
        "clusterLights": cluster_lights,
        "visibleLights": visible,
    }


def light_lists(world: World, lights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(clusterLights int32 [C + 1, 2], visibleLights uint16 [M]): row 0 lists every light, row
    c + 1 the lights visible from cluster c; identical lists share one range (first occurrence)."""
    count = len(lights)
    vis = world.visibility
    clusters = vis.num_clusters if vis is not None else 0
    # seen[c, j]: light j is a candidate from cluster c. Skylights are gated by the leaf's sky flags,
    # not the PVS; a light with no cluster (or one outside the PVS) is visible from everywhere.
    seen = np.ones((clusters, count), dtype=bool)
    if vis is not None and count:
        light_cluster = lights["cluster"].astype(np.int64)
        inside = (light_cluster >= 0) & (light_cluster < clusters) & (lights["type"] != EMIT_SKYLIGHT)
        seen[:, inside] = vis.pvs[:, light_cluster[inside]]
    row_ranges: list[tuple[int, int]] = []
    parts: list[np.ndarray] = []
    offsets: dict[bytes, tuple[int, int]] = {}
    total = 0
    masks = np.concatenate([np.ones((1, count), dtype=bool), seen])
    packed = np.packbits(masks, axis=1)  # one call for every row's key (each row packed alone, as before)
    for row in range(clusters + 1):
        key = packed[row].tobytes()
        if key not in offsets:
            members = np.flatnonzero(masks[row]).astype(np.uint16)
            offsets[key] = (total, len(members))
            parts.append(members)
            total += len(members)
        row_ranges.append(offsets[key])
    rows = np.array(row_ranges, dtype=np.int32).reshape(clusters + 1, 2)
    visible = np.concatenate(parts) if parts else np.zeros(0, dtype=np.uint16)
    return rows, visible.astype(np.uint16)


@dataclass(frozen=True)
class SidecarMetadata:
    """What a manifest says besides the buffer's layout: the source BSP, the ambient lighting built,
    where the world lights came from and the light styles. With :class:`SidecarArrays` it is all a
    writer needs (:func:`leafcube.sidecar.write.encode_sidecar`)."""

    source: SourceBsp
    lighting: Lighting
    world_lights: WorldLights
    light_styles: tuple[LightStyle, ...]
    static_props: StaticPropsInfo = field(default_factory=StaticPropsInfo)  # format 1.2
    lighting_origins: tuple[EntityLightingOrigin, ...] = ()  # format 1.2


def describe(world: World, props: PropsFlattened | None = None) -> SidecarMetadata:
    """The manifest's description of a sidecar flattened from ``world`` (and ``props``, as :func:`flatten`)."""
    side = world.ambient
    header = world.header
    return SidecarMetadata(
        source=SourceBsp(
            file_name=world.file_name,
            byte_length=world.byte_length,
            sha256=world.sha256,
            bsp_version=header.version,
            map_revision=header.map_revision,
            lump_order=header.lump_order,
            byte_order=header.byte_order,
        ),
        lighting=Lighting(
            flavour=side.flavour if side else None,
            has_ambient=side is not None,
            layout=side.layout if side else None,
            placeholder=side.placeholder if side else False,
            flavours_present=tuple(sorted(world.sides)),
        ),
        world_lights=WorldLights(
            flavour=world.lights_flavour,
            lump_version=world.lights_lump_version,
            visibility=world.visibility is not None,
            dropped=len(world.lights) - len(runtime_lights(world)),
        ),
        light_styles=tuple(LightStyle(s.style, s.pattern, s.starts_on, s.targetnames) for s in world.light_styles),
        static_props=props.info if props is not None else StaticPropsInfo(reason="static props were not read"),
        lighting_origins=props.lighting_origins if props is not None else (),
    )
