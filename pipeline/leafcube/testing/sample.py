"""The built-in sample map for the README's demo (a designed map, not a compiled one).

Three rooms joined by a corridor, as an axis-aligned kd-tree (plus one diagonal wall), BSP version
20, standard lump order, HDR and LDR ambient sides both compiled (HDR brighter, different values),
indexed ambient layout. Coordinates are Source units (Z up); walls are 64 units thick.

- ``room_a_west`` / ``room_a_east``: warm room, x 0..512, y 0..512, z 0..256 (split at x = 256).
- ``corridor_west`` / ``corridor_east``: dim corridor, x 512..1088, y 192..320, z 0..128.
- ``room_b``: cool room, x 1088..1536, y 0..512, z 0..256, its north-east corner cut off by a
  diagonal wall (plane x + y = 1792), leaf ``room_b_corner``.
- ``room_c``: greenish room north of the corridor, x 672..928, y 320..960, z 0..192; beyond it a
  raised open alcove ``room_c_alcove`` (y 960..1088, z 128..192) with no samples: it borrows room C's.
- Solid leaves borrow the samples of the nearest room; the floor slab ``floor`` points to itself
  (no ambient light). Leaf 0 is vbsp's solid error leaf and borrows from ``room_a_west``.

World lights (format 1.1), the same in lumps 15 and 54, with a visibility lump: the rooms are
clusters 0..6 (room A west/east, corridor west/east, room C, its alcove, room B); room A sees the
corridor's west half, the corridor sees room C and its east half room B, so room B's spot is not a
candidate in room A. ``room_a_west`` has a skylight window (LEAF_FLAGS_SKY): only there does the
sun count. Lights: a ceiling lamp, two wall sconces and a switchable desk lamp (style 32,
targetname ``desk_lamp``) in room A (with the sun, five candidates there: one is folded), a
flickering fluorescent tube (style 10) in the corridor, a ceiling panel (surface light) in room C
with a dim in-ambient-cube panel beside it, a spot in room B, and the sun.
"""

from __future__ import annotations

import math
from typing import Final

from leafcube.bsp.structs import (
    DWL_FLAGS_INAMBIENTCUBE,
    EMIT_POINT,
    EMIT_SKYLIGHT,
    EMIT_SPOTLIGHT,
    EMIT_SURFACE,
    LEAF_FLAGS_SKY,
)
from leafcube.testing.testmap import (
    UNLIT,
    Borrow,
    BuiltMap,
    Cube,
    Leaf,
    Sample,
    Split,
    WorldLight,
    build_map,
    format_origin,
)

SAMPLE_MAP_NAME: Final = "leafcube_sample.bsp"

WORLD_MINS: Final = (-64.0, -64.0, -64.0)
WORLD_MAXS: Final = (1600.0, 1152.0, 320.0)
X, Y, Z = 0, 1, 2
SOLID: Final = 1

# Per room: base colour (r, g, b bytes at exponent -8, i.e. byte/256 linear) for LDR and for HDR.
_TINTS: Final = {
    "warm": ((230, 170, 110), (250, 200, 140)),
    "cool": ((110, 150, 230), (140, 180, 250)),
    "green": ((130, 200, 140), (160, 230, 170)),
    "dim": ((60, 55, 50), (90, 85, 80)),
}
# Face weights +X -X +Y -Y +Z -Z: light comes mostly from above and bounces off the floor.
_FACE_SHADE: Final = (0.8, 0.7, 0.75, 0.65, 0.45, 1.0)


def _cube(tint: str, hdr: bool, step: int) -> Cube:
    """A directional cube: the room's tint shaded per face, varied a little by ``step``."""
    base = _TINTS[tint][1 if hdr else 0]
    exponent = -7 if hdr else -8  # HDR twice as bright as the byte values suggest
    vary = 1.0 - 0.06 * (step % 4)
    faces = []
    for shade in _FACE_SHADE:
        r, g, b = (min(255, round(c * shade * vary)) for c in base)
        faces.append((r, g, b, exponent))
    return tuple(faces)  # type: ignore[return-value]


def _samples(tint: str, positions: list[tuple[int, int, int]], hdr: bool) -> list[Sample]:
    return [Sample(pos, _cube(tint, hdr, i)) for i, pos in enumerate(positions)]


_CLUSTERS: Final = {
    "room_a_west": 0,
    "room_a_east": 1,
    "corridor_west": 2,
    "corridor_east": 3,
    "room_c": 4,
    "room_c_alcove": 5,
    "room_b": 6,
}
_SEES: Final = {0: {0, 1}, 1: {0, 1, 2}, 2: {1, 2, 3, 4}, 3: {2, 3, 4, 6}, 4: {2, 3, 4, 5}, 5: {4, 5}, 6: {3, 6}}


def _room(name: str, tint: str, positions: list[tuple[int, int, int]], flags: int = 0) -> Leaf:
    return Leaf(
        samples=_samples(tint, positions, hdr=False),
        hdr_samples=_samples(tint, positions, hdr=True),
        name=name,
        cluster=_CLUSTERS[name],
        flags=flags,
    )


def _wall(name: str, lender: str) -> Leaf:
    return Leaf(contents=SOLID, samples=Borrow(lender), name=name)


_GRID4: Final = [(64, 64, 96), (192, 64, 96), (64, 192, 160), (192, 192, 160)]
_DIAGONAL: Final = (math.sqrt(0.5), math.sqrt(0.5), 0.0)


def _tree() -> Split:
    room_a = Split(
        X,
        256,
        _room("room_a_east", "warm", _GRID4),
        _room("room_a_west", "warm", [*_GRID4, (128, 128, 32), (128, 128, 224)], flags=LEAF_FLAGS_SKY),
    )
    corridor = Split(
        Z,
        128,
        _wall("corridor_ceiling", "corridor_west"),
        Split(
            X,
            800,
            _room("corridor_east", "dim", [(64, 128, 128), (192, 128, 128)]),
            _room("corridor_west", "dim", [(40, 128, 128), (128, 128, 128), (216, 128, 128)]),
        ),
    )
    room_c = Split(
        Y,
        1088,
        _wall("room_c_north_wall", "room_c"),
        Split(
            Z,
            192,
            _wall("room_c_ceiling", "room_c"),
            Split(
                Y,
                960,
                Split(
                    Z,
                    128,
                    Leaf(samples=Borrow("room_c"), name="room_c_alcove", cluster=_CLUSTERS["room_c_alcove"]),
                    _wall("alcove_base", "room_c"),
                ),
                _room(
                    "room_c",
                    "green",
                    [
                        (64, 32, 64),
                        (192, 32, 64),
                        (128, 128, 128),
                        (64, 224, 192),
                        (192, 224, 192),
                        (128, 250, 32),
                        (20, 128, 200),
                    ],
                ),
            ),
        ),
    )
    middle = Split(
        Y,
        192,
        Split(
            Y,
            320,
            Split(
                X,
                672,
                Split(X, 928, _wall("room_c_east_wall", "room_c"), room_c),
                _wall("room_c_west_wall", "room_c"),
            ),
            corridor,
        ),
        _wall("corridor_south_wall", "corridor_west"),
    )
    room_b = Split(
        _DIAGONAL,
        1792 * math.sqrt(0.5),
        _wall("room_b_corner", "room_b"),
        _room("room_b", "cool", [(32, 32, 128), (224, 32, 128), (32, 224, 128), (128, 128, 240), (128, 128, 16)]),
    )
    east = Split(X, 1088, Split(Y, 512, _wall("room_b_north_wall", "room_b"), room_b), middle)
    west = Split(Y, 512, _wall("room_a_north_wall", "room_a_west"), room_a)
    inside = Split(
        X,
        0,
        Split(
            X,
            1536,
            _wall("east_wall", "room_b"),
            Split(Y, 0, Split(X, 512, east, west), _wall("south_wall", "room_a_west")),
        ),
        _wall("west_wall", "room_a_west"),
    )
    return Split(
        Z,
        0,
        Split(Z, 256, _wall("ceiling", "room_a_west"), inside),
        Leaf(contents=SOLID, samples=UNLIT, name="floor"),
    )


def _entities() -> list[dict[str, str]]:
    crate = "models/props_junk/wood_crate001a.mdl"
    return [
        {"classname": "worldspawn", "mapversion": "1", "skyname": "sky_day01_01"},
        {"classname": "info_player_start", "origin": format_origin(128, 256, 8), "angles": "0 0 0"},
        {"classname": "prop_physics", "origin": format_origin(384, 128, 20), "model": crate},
        {"classname": "prop_physics", "origin": format_origin(1280, 256, 20), "model": crate},
        {"classname": "prop_physics", "origin": format_origin(800, 720, 20), "model": crate},
        {"classname": "light", "targetname": "desk_lamp", "style": "32", "origin": format_origin(440, 96, 48),
         "_light": "255 220 160 60"},
    ]  # fmt: skip


def _lights() -> list[WorldLight]:
    """Intensities are linear, the cube's scale: VRAD stores ``_light`` brightness / 255 times the
    attenuation normalisation, so a point light of 0.3 * 100^2 gives 0.3 at 100 units."""
    cos = math.cos
    return [
        WorldLight(EMIT_POINT, (128.0, 384.0, 224.0), (20000.0, 16000.0, 11000.0)),  # room A ceiling lamp
        WorldLight(EMIT_POINT, (440.0, 96.0, 48.0), (4500.0, 3900.0, 2800.0), style=32),  # desk lamp
        WorldLight(EMIT_POINT, (24.0, 128.0, 160.0), (3000.0, 2600.0, 2000.0)),  # room A west wall sconce
        WorldLight(EMIT_POINT, (488.0, 400.0, 160.0), (2400.0, 2200.0, 1800.0)),  # room A east wall sconce
        WorldLight(EMIT_POINT, (800.0, 256.0, 120.0), (3000.0, 3500.0, 3750.0), style=10),  # corridor tube
        WorldLight(
            EMIT_SPOTLIGHT, (1312.0, 256.0, 250.0), (45000.0, 47500.0, 55000.0), normal=(0.0, 0.0, -1.0),
            stopdot=cos(math.radians(25)), stopdot2=cos(math.radians(40)), exponent=1.5,
        ),  # room B spot, pointing down
        WorldLight(EMIT_SURFACE, (800.0, 640.0, 190.0), (12000.0, 13000.0, 12000.0), normal=(0.0, 0.0, -1.0)),
        WorldLight(
            EMIT_SURFACE, (720.0, 800.0, 190.0), (40.0, 40.0, 40.0), normal=(0.0, 0.0, -1.0),
            flags=DWL_FLAGS_INAMBIENTCUBE,
        ),  # dim panel VRAD already baked into room C's samples
        WorldLight(EMIT_SKYLIGHT, (0.0, 0.0, 0.0), (1.6, 1.5, 1.3), normal=(0.36, 0.24, -0.9), cluster=-1),
    ]  # fmt: skip


def sample_map() -> BuiltMap:
    """The sample map with its ground truth (leaf bounds, samples, reference lookups)."""
    return build_map(
        _tree(),
        (WORLD_MINS, WORLD_MAXS),
        layout="indexed",
        ldr="compiled",
        hdr="compiled",
        version=20,
        entities=_entities(),
        lights=_lights(),
        visibility=_SEES,
        error_leaf=Leaf(contents=SOLID, cluster=0, area=0, samples=Borrow("room_a_west")),
    )


def sample_map_bytes() -> bytes:
    """The sample map as a BSP file (deterministic: always the same bytes)."""
    return sample_map().data
