"""Designed maps and sidecars with static props, for the props tests (reference, CLI, client, replay).

The prop arrays are given directly (SidecarArrays.replace) onto a designed map's build, so these tests need
no sprp reader: what the consumers do with the sidecar's props is tested apart from how the pipeline finds them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from leafcube.bsp.structs import STATIC_PROP_V10_72_T
from leafcube.build import build_in_memory
from leafcube.reference.props import LIGHTING_ORIGIN_STORED, static_props
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.flatten import SidecarMetadata
from leafcube.sidecar.manifest import BakedInfo, ModelFile, StaticPropsInfo
from leafcube.sidecar.write import SidecarFiles, encode_sidecar, write_sidecar
from leafcube.testing.builder import GameLump, static_prop_lump, with_game_lumps, write_bsp
from leafcube.testing.testmap import (
    CONTENTS_SOLID,
    Borrow,
    Leaf,
    Sample,
    Split,
    WorldLight,
    build_map,
    uniform_cube,
)

MODELS = ("models/props/crate01.mdl", "models/props_c17/lamp.mdl")

ROOM = uniform_cube(100, 80, 60, -8)
HIGH = uniform_cube(200, 10, 30, -7)
BOX = ((-256.0, -256.0, -64.0), (256.0, 256.0, 256.0))
LIGHTS = (
    WorldLight(type=1, origin=(0.0, 0.0, 220.0), intensity=(5000.0, 4000.0, 3000.0)),  # style 0: baked into a .vhv
    WorldLight(type=1, origin=(100.0, 0.0, 180.0), intensity=(900.0, 900.0, 900.0), style=32),  # styled
)


def designed_tree() -> Split:
    """The designed map's tree (see :func:`designed_map`)."""
    return Split(
        2,
        0.0,
        Split(2, 128.0, Leaf(samples=[Sample((128, 128, 128), HIGH)], name="high"),
              Leaf(samples=[Sample((128, 128, 128), ROOM)], name="room")),
        Leaf(contents=CONTENTS_SOLID, samples=Borrow("room"), name="floor"),
    )  # fmt: skip


def designed_map_with_sprp(tmp: Path, name: str = "sprp.bsp") -> tuple[Path, np.ndarray]:
    """:func:`designed_map` with an sprp v10/72 game lump of four props (models :data:`MODELS`, none of them
    found: no pakfile, no game folder): props 0 and 2 with flag 0x2 and a stored lightingOrigin up in the room,
    props 1 and 3 without it and garbage there (1.9e34, as real maps hold). Returns the map and the records."""
    props = np.zeros(4, STATIC_PROP_V10_72_T)
    props["origin"] = [(10, 20, -8), (30, -40, -2), (-60, 80, -4), (90, 90, -1)]
    props["angles"] = [(0, 0, 0), (0, 90, 0), (-10, 45, 5), (0, 180, 0)]
    props["propType"] = [0, 1, 1, 0]
    props["leafCount"] = 1
    props["skin"] = [0, 1, 0, 2]
    props["fadeMinDist"], props["fadeMaxDist"] = -1, 0
    props["lightingOrigin"] = [(10, 20, 150), (1.9e34, -1.9e34, 0), (-60, 80, 40), (np.nan, 0, 0)]
    props["flags"] = [0x2, 0x40, 0x2 | 0x10, 0]
    body = static_prop_lump(MODELS, [1], props, version=10)
    built = build_map(designed_tree(), BOX, lights=LIGHTS)
    path = tmp / name
    path.write_bytes(write_bsp(with_game_lumps(built.lumps, [GameLump("sprp", body, 10)]), version=20))
    return path, props


def designed_map(tmp: Path) -> Path:
    """A floor (solid, z < 0, borrowing the room's cube), a room (0 <= z < 128) and a high leaf, one uniform
    cube each, and two point lights near the ceiling (one of style 32)."""
    path = tmp / "props.bsp"
    path.write_bytes(build_map(designed_tree(), BOX, lights=LIGHTS).data)
    return path


def with_props(arrays: SidecarArrays, origins: list[tuple[float, float, float]], lighting: list[tuple[float, ...]],
               sources: list[int], *, baked: list[tuple[int, int]] | None = None,
               meshes: np.ndarray | None = None, colors: np.ndarray | None = None) -> SidecarArrays:  # fmt: skip
    r = len(origins)
    info = np.zeros((r, 4), np.int32)
    info[:, 0] = np.arange(r) % 2
    info[:, 1] = 3
    info[:, 2] = [0x2 if s == LIGHTING_ORIGIN_STORED else 0x40 for s in sources]
    info[:, 3] = sources
    return arrays.replace(
        propOrigins=np.array(origins, np.float32).reshape(r, 3),
        propAngles=np.tile(np.array([0, 90, 0], np.float32), (r, 1)),
        propScales=np.ones(r, np.float32),
        propFades=np.tile(np.array([-1, 0], np.float32), (r, 1)),
        propInfo=info,
        propLightingOrigins=np.array(lighting, np.float32).reshape(r, 3),
        propBaked=np.array(baked if baked is not None else [(0, 0)] * r, np.int32).reshape(r, 2),
        bakedMeshes=meshes if meshes is not None else np.zeros((0, 3), np.int32),
        bakedColors=colors if colors is not None else np.zeros((0, 4), np.uint8),
    )


def props_sidecar(bsp: Path, props: SidecarArrays | None, out: Path, *, compression: str = "none") -> SidecarFiles:
    """Write ``props`` (a build of ``bsp`` with prop arrays; None: :func:`standard_props`) as a sidecar at
    ``out``, its manifest's staticProps describing them (models :data:`MODELS`)."""
    built = build_in_memory(bsp)
    arrays = standard_props(built.arrays) if props is None else props
    m = built.files.manifest
    p = static_props(arrays)
    sources = np.bincount(p.lighting_origin_source.astype(np.int64), minlength=3)
    info = StaticPropsInfo(
        lump_version=10,
        record_size=72,
        compressed=False,
        reason=None,
        models=MODELS,
        model_files=(ModelFile("gameDir", (0.0, 0.0, 12.0)), ModelFile(None, None, "not found")),
        origin_sources=(int(sources[0]), int(sources[1]), int(sources[2])),
        fallback="designed test sidecar",
        baked=BakedInfo(flavour=m.lighting.flavour, props=int(p.baked.sum())),
    )
    meta = SidecarMetadata(m.source, m.lighting, m.world_lights, m.light_styles, static_props=info)
    files = encode_sidecar(arrays, meta, compression=compression)
    write_sidecar(files, out)
    return files


def standard_props(arrays: SidecarArrays) -> SidecarArrays:
    """Six props over the designed map: floor origins with lighting origins in the room and high leafs, each
    lighting-origin source, and two baked props (LODs 0 and 1) with colours."""
    meshes = np.array([[0, 0, 3], [0, 3, 2], [1, 5, 2], [0, 7, 4]], np.int32)
    colors = (np.arange(44, dtype=np.int64) * 37 % 256).astype(np.uint8).reshape(11, 4)
    return with_props(
        arrays,
        origins=[(10, 20, -8), (30, -40, -2), (60, 0, -1), (-100, 50, -4), (0, 0, -8), (5, 5, -30)],
        lighting=[(10, 20, 150), (30, -40, 64), (60, 0, 150), (-100, 50, 10), (0, 0, 120), (5, 5, 200)],
        sources=[0, 1, 2, 1, 0, 2],
        baked=[(0, 0), (0, 3), (0, 0), (0, 0), (3, 1), (0, 0)],
        meshes=meshes,
        colors=colors,
    )
