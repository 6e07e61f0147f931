"""Everything leafcube needs from one BSP: the world tree, the leafs and one flavour's ambient data."""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from leafcube.bsp.ambient import LIGHTMAP_LUMP, AmbientSide, Flavour, read_inline_side, read_side
from leafcube.bsp.entities import entity_origins, parse_entities
from leafcube.bsp.header import BspHeader
from leafcube.bsp.lightstyles import EntityStyle, light_styles
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.structs import (
    DLEAF_T,
    DLEAF_V0_T,
    DMODEL_T,
    DNODE_T,
    DPLANE_T,
    DWORLDLIGHT_V1_T,
    LUMP_ENTITIES,
    LUMP_LEAFS,
    LUMP_MODELS,
    LUMP_NODES,
    LUMP_PLANES,
    LUMP_VISIBILITY,
    LUMP_WORLDLIGHTS,
    LUMP_WORLDLIGHTS_HDR,
    lump_name,
)
from leafcube.bsp.visibility import Visibility, read_visibility
from leafcube.bsp.worldlights import leaf_flags, read_world_lights
from leafcube.errors import BspFormatError, FlavourError

FlavourChoice = Literal["auto", "hdr", "ldr"]
FLAVOUR_CHOICES: tuple[FlavourChoice, ...] = ("auto", "hdr", "ldr")
WORLDLIGHT_LUMP: dict[Flavour, int] = {"ldr": LUMP_WORLDLIGHTS, "hdr": LUMP_WORLDLIGHTS_HDR}


@dataclass(frozen=True)
class World:
    """The world model's tree, every leaf, and the chosen flavour's ambient side (None: unlit)."""

    file_name: str
    byte_length: int
    sha256: str  # of the whole file
    header: BspHeader
    planes: np.ndarray  # DPLANE_T [P]
    nodes: np.ndarray  # DNODE_T [N]
    leaf_bounds: np.ndarray  # int16 [L, 6]: mins xyz, maxs xyz
    head_node: int
    world_mins: np.ndarray  # float32 [3]
    world_maxs: np.ndarray
    leaf_lump_version: int
    sides: dict[Flavour, AmbientSide]  # every side the map has
    lightmaps: dict[Flavour, bool]  # whether lump 8 (LDR) / 53 (HDR) is non-empty
    ambient: AmbientSide | None  # the chosen side
    lumps_used: tuple[int, ...]  # the lumps read (bytes_read is the header and these)
    bytes_read: int
    leaf_vis: np.ndarray  # int16 [L, 2]: cluster, flags
    leaf_contents: np.ndarray  # int32 [L]: dleaf_t contents (CONTENTS_* bits), as stored
    lights: np.ndarray  # DWORLDLIGHT_V1_T [K]: every record of the world-light lump read, lump order
    lights_flavour: Flavour | None  # the world-light lump read; None: both are empty
    lights_lump_version: int | None
    visibility: Visibility | None  # None: the map has no vis data
    light_styles: tuple[EntityStyle, ...]  # every non-zero style the lights use
    warnings: tuple[str, ...] = field(default=())
    lumps_sized: tuple[int, ...] = ()  # lumps whose size alone was looked at (the lightmaps, 8 and 53)

    @property
    def flavour(self) -> Flavour | None:
        return self.ambient.flavour if self.ambient is not None else None


def file_sha256(path: str | os.PathLike[str]) -> str:
    """sha256 of a file, streamed in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def choose_flavour(
    sides: dict[Flavour, AmbientSide], lightmaps: dict[Flavour, bool], choice: FlavourChoice, file_name: str
) -> tuple[AmbientSide | None, list[str]]:
    """Pick the ambient side to build.

    A placeholder side (:class:`AmbientSide`: one all-zero sample per leaf and an empty lightmap
    lump, what vbsp writes for a side VRAD did not compute) is never taken by auto. A side VRAD
    computed black (all-zero cubes beside a non-empty lightmap lump, or several samples in a leaf)
    is real: the engine lights with it, black.

    auto prefers a side with non-zero data: HDR when the HDR lightmap lump is non-empty and a real
    HDR side exists, else a real LDR side, else a real HDR side (HDR data without HDR lightmaps);
    only when no side has non-zero data, a side computed black in the same order (with a warning:
    the map builds lit, every cube black); else none: the map is unlit. An explicit choice takes
    that side if it exists (warning when it is a placeholder or all zero) and raises FlavourError
    otherwise.
    """
    warnings: list[str] = []
    if choice == "auto":
        hdr, ldr = sides.get("hdr"), sides.get("ldr")
        order = [(hdr, lightmaps["hdr"]), (ldr, True), (hdr, True)]
        for want_nonzero in (True, False):
            for side, allowed in order:
                if side is None or side.placeholder or not allowed or side.all_zero == want_nonzero:
                    continue
                if side.flavour == "hdr" and not lightmaps["hdr"]:
                    warnings.append(f"{file_name}: HDR ambient data without HDR lightmaps (lump 53); using it")
                if side.all_zero:
                    warnings.append(_all_zero_warning(file_name, side, lightmaps))
                return side, warnings
        return None, warnings
    side = sides.get(choice)
    if side is None:
        present = ", ".join(sorted(sides)) or "none"
        raise FlavourError(
            f"{file_name}: no {choice.upper()} ambient lighting in this map (flavours present: {present})"
        )
    if side.placeholder:
        warnings.append(
            f"{file_name}: the {choice.upper()} side is a placeholder (one all-zero sample per leaf and an "
            f"empty lightmap lump {LIGHTMAP_LUMP[side.flavour]}): VRAD did not compute it"
        )
    elif side.all_zero:
        warnings.append(_all_zero_warning(file_name, side, lightmaps))
    return side, warnings


def _all_zero_warning(file_name: str, side: AmbientSide, lightmaps: dict[Flavour, bool]) -> str:
    lump = LIGHTMAP_LUMP[side.flavour]
    why = f"lump {lump} holds its lightmaps" if lightmaps[side.flavour] else "its leafs hold several samples"
    return (
        f"{file_name}: every {side.flavour.upper()} ambient cube is all zero, but VRAD computed this side ({why}); "
        "building it as the engine uses it: lit, every cube black"
    )


def read_world(path: str | os.PathLike[str], flavour: FlavourChoice = "auto") -> World:
    """Read the lumps leafcube needs from the BSP at ``path`` and choose the ambient flavour."""
    with BspFile(path) as bsp:
        return read_world_from(bsp, flavour)


def read_world_from(bsp: BspFile, flavour: FlavourChoice = "auto") -> World:
    """:func:`read_world` of an open map, left open (a build reads the static props through it next)."""
    planes = bsp.lump_array(LUMP_PLANES, DPLANE_T)
    nodes = bsp.lump_array(LUMP_NODES, DNODE_T)
    leaf_entry = bsp.entry(LUMP_LEAFS)
    if leaf_entry.version not in (0, 1):
        raise BspFormatError(f"{bsp.where(LUMP_LEAFS)}: expected lump version 0 or 1, found {leaf_entry.version}")
    leafs = bsp.lump_array(LUMP_LEAFS, DLEAF_V0_T if leaf_entry.version == 0 else DLEAF_T)
    models = bsp.lump_array(LUMP_MODELS, DMODEL_T)
    if len(models) == 0:
        raise BspFormatError(f"{bsp.where(LUMP_MODELS)}: expected at least the world model, found none")
    if len(leafs) == 0:
        raise BspFormatError(f"{bsp.where(LUMP_LEAFS)}: expected at least one leaf, found none")
    if len(nodes) == 0:
        raise BspFormatError(f"{bsp.where(LUMP_NODES)}: expected at least the world's root node, found none")
    head_node = int(models[0]["headnode"])
    if not 0 <= head_node < len(nodes):
        raise BspFormatError(
            f"{bsp.where(LUMP_MODELS)}: world head node {head_node} is out of range (0..{len(nodes) - 1})"
        )
    sides: dict[Flavour, AmbientSide] = {}
    if leaf_entry.version == 0:
        sides["ldr"] = read_inline_side(bsp, leafs, LUMP_LEAFS)
    else:
        for name in ("hdr", "ldr"):
            side = read_side(bsp, name, len(leafs))
            if side is not None:
                sides[name] = side
    lightmaps: dict[Flavour, bool] = {name: bsp.stored_length(LIGHTMAP_LUMP[name]) > 0 for name in ("hdr", "ldr")}
    chosen, warnings = choose_flavour(sides, lightmaps, flavour, bsp.name)
    leaf_bounds = np.concatenate([leafs["mins"], leafs["maxs"]], axis=1).astype(np.int16)
    used = [LUMP_PLANES, LUMP_NODES, LUMP_LEAFS, LUMP_MODELS]  # read; lumps 8 and 53 only sized
    for side in sides.values():  # every side present is read (to choose), not only the chosen one
        used.extend(side.lumps)
    lights_flavour = choose_lights_flavour(bsp, chosen.flavour if chosen else None, lightmaps, warnings)
    lights = np.zeros(0, DWORLDLIGHT_V1_T)
    lights_version: int | None = None
    styles: tuple[EntityStyle, ...] = ()
    if lights_flavour is not None:
        lump = WORLDLIGHT_LUMP[lights_flavour]
        lights = read_world_lights(bsp, lump)
        lights_version = bsp.entry(lump).version
        used.append(lump)
        styles_used = set(lights["style"].tolist()) - {0}  # not np.unique: it imports numpy.ma (~15 ms)
        if styles_used:
            styles, style_warnings = light_styles(parse_entities(bsp.lump_bytes(LUMP_ENTITIES)), styles_used)
            warnings.extend(f"{bsp.name}: {w}" for w in style_warnings)
            used.append(LUMP_ENTITIES)
    visibility = read_visibility(bsp)
    if visibility is not None:
        used.append(LUMP_VISIBILITY)
    leaf_vis = np.stack([leafs["cluster"], leaf_flags(leafs["area_flags"]).astype(np.int16)], axis=1)
    # Hashed here, not in a thread beside the parse: on this shared 2-core machine that measured slower (the
    # thread waits for a core, then for the GIL), 180 vs 204 ms for the 17 shared maps' builds.
    return World(
        file_name=bsp.name,
        byte_length=bsp.size,
        sha256=file_sha256(bsp.path),
        header=bsp.header,
        planes=planes,
        nodes=nodes,
        leaf_bounds=leaf_bounds,
        head_node=head_node,
        world_mins=models[0]["mins"].copy(),
        world_maxs=models[0]["maxs"].copy(),
        leaf_lump_version=leaf_entry.version,
        sides=sides,
        lightmaps=lightmaps,
        ambient=chosen,
        lumps_used=tuple(sorted(set(used))),
        bytes_read=bsp.bytes_read,
        warnings=tuple(warnings),
        leaf_vis=np.ascontiguousarray(leaf_vis, dtype=np.int16),
        leaf_contents=np.ascontiguousarray(leafs["contents"], dtype=np.int32),
        lights=lights,
        lights_flavour=lights_flavour,
        lights_lump_version=lights_version,
        visibility=visibility,
        light_styles=styles,
        lumps_sized=tuple(sorted(set(LIGHTMAP_LUMP.values()) - set(used))),
    )


def choose_lights_flavour(
    bsp: BspFile, cube: Flavour | None, lightmaps: dict[Flavour, bool], warnings: list[str]
) -> Flavour | None:
    """The world-light lump to read: the cube's flavour; for an unlit map, HDR when it has HDR
    lightmaps, else LDR. When that lump is empty and the other is not, the other, with a warning.
    None when both are empty."""
    wanted: Flavour = cube if cube is not None else ("hdr" if lightmaps["hdr"] else "ldr")
    other: Flavour = "ldr" if wanted == "hdr" else "hdr"
    if bsp.stored_length(WORLDLIGHT_LUMP[wanted]) > 0:
        return wanted
    if bsp.stored_length(WORLDLIGHT_LUMP[other]) > 0:
        if cube is not None:
            warnings.append(
                f"{bsp.name}: {lump_name(WORLDLIGHT_LUMP[wanted])} is empty; using the {other.upper()} lights "
                f"of {lump_name(WORLDLIGHT_LUMP[other])} with the {wanted.upper()} cube"
            )
        return other
    return None


def read_entity_origins(path: str | os.PathLike[str]) -> np.ndarray:
    """Every entity origin in the map's entity lump, float64 [N, 3] Source units."""
    with BspFile(path) as bsp:
        return entity_origins(parse_entities(bsp.lump_bytes(LUMP_ENTITIES)))
