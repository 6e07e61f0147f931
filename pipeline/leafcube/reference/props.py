"""Static props from sidecar arrays (format 1.2): their placement, and their lighting at their lighting origin.

The engine lights a static prop that VRAD did not bake like any model: the leaf ambient cube plus the
world lights at the prop's **lighting origin**, computed once (``source-static-props.md``). The lighting
origin is the sidecar's ``propLightingOrigins`` (the stored ``lightingOrigin`` of a prop with flag 0x2, the
MDL's ``illumposition`` through the prop's transform, or the fallback: ``propInfo[:, 3]`` says which), so
this module never decides it: it looks the stored float32 point up, widened to float64, with
:func:`leafcube.reference.lookup.lookup` and :func:`leafcube.reference.lighting.compute_lighting`. The
answers are therefore exactly what ``leafcube lookup`` gives at the same points, bit for bit, and what the
JavaScript client's ``StaticPropLighting`` computes.

A baked prop (``propBaked`` rows > 0) takes its light from its per-vertex colours instead
(:func:`decode_baked_colors`); its cube and lights are still given here, as ``lookup`` gives them at its
lighting origin, for renderers without the model's vertex order. Which of a baked prop's lights still
apply at run time (styled lights, [inferred]) is :func:`baked_prop_lighting`.

Positions are Source units; colours linear RGB; cube faces +X, -X, +Y, -Y, +Z, -Z.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np

from leafcube.errors import SidecarError
from leafcube.reference.lighting import STYLE_COUNT, LightingResult, compute_lighting
from leafcube.reference.lookup import LookupResult, PreparedArrays, lookup
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.manifest import LIGHTING_ORIGIN_SOURCES

# propInfo[:, 3]: where each prop's lighting origin came from, by its position in the manifest's names.
LIGHTING_ORIGIN_NAMES: Final = LIGHTING_ORIGIN_SOURCES
LIGHTING_ORIGIN_STORED: Final = LIGHTING_ORIGIN_SOURCES.index("stored")  # 0: the sprp lightingOrigin (flag 0x2)
LIGHTING_ORIGIN_ILLUMPOSITION: Final = LIGHTING_ORIGIN_SOURCES.index("illumposition")  # 1: the MDL's, transformed
LIGHTING_ORIGIN_FALLBACK: Final = LIGHTING_ORIGIN_SOURCES.index("fallback")  # 2: no MDL found (README, Static props)
BAKED_GAMMA: Final = 2.2  # VRAD stores round(255 * min(1, 0.5 * linear ** (1 / 2.2)))


@dataclass(frozen=True)
class StaticProps:
    """The static props of a sidecar, one row each in lump order (R rows; zero before format 1.2 or for a
    map whose props were not decoded). Views or exact widenings of the sidecar arrays:

    ``origin`` float32 [R, 3] Source units; ``angles`` float32 [R, 3] pitch, yaw, roll in degrees;
    ``scale`` float32 [R]; ``fades`` float32 [R, 2] fadeMinDist, fadeMaxDist; ``model`` int32 [R] (index
    into the manifest's ``staticProps.models``); ``skin`` int32 [R]; ``flags`` uint32 [R] (STATIC_PROP_*
    as stored); ``lighting_origin`` float64 [R, 3] (the stored float32 point); ``lighting_origin_source``
    int8 [R] (:data:`LIGHTING_ORIGIN_STORED`, ``_ILLUMPOSITION``, ``_FALLBACK``); ``baked`` bool [R];
    ``baked_meshes`` int32 [R, 2] (first row in ``bakedMeshes``, row count).
    """

    origin: np.ndarray
    angles: np.ndarray
    scale: np.ndarray
    fades: np.ndarray
    model: np.ndarray
    skin: np.ndarray
    flags: np.ndarray
    lighting_origin: np.ndarray
    lighting_origin_source: np.ndarray
    baked: np.ndarray
    baked_meshes: np.ndarray

    def __len__(self) -> int:
        return len(self.origin)


def static_props(arrays: SidecarArrays) -> StaticProps:
    """The props of ``arrays`` (:class:`StaticProps`); zero rows for a sidecar before 1.2. A lighting-origin
    source other than 0, 1 or 2 is a SidecarError naming the prop."""
    info = arrays.propInfo
    odd = np.flatnonzero((info[:, 3] < 0) | (info[:, 3] >= len(LIGHTING_ORIGIN_SOURCES)))
    if odd.size:
        i = int(odd[0])
        raise SidecarError(
            f"propInfo[{i}, 3] (lighting origin source): expected 0 (stored), 1 (illumposition) or 2 (fallback), "
            f"found {int(info[i, 3])}"
        )
    return StaticProps(
        origin=arrays.propOrigins,
        angles=arrays.propAngles,
        scale=arrays.propScales,
        fades=arrays.propFades,
        model=info[:, 0],
        skin=info[:, 1],
        flags=info[:, 2].view(np.uint32),  # stored as int32; the STATIC_PROP_* bits are unsigned
        lighting_origin=arrays.propLightingOrigins.astype(np.float64),
        lighting_origin_source=info[:, 3].astype(np.int8),
        baked=arrays.propBaked[:, 1] > 0,
        baked_meshes=arrays.propBaked,
    )


@dataclass(frozen=True)
class PropLighting:
    """Each prop's lighting at its lighting origin: ``props``, the 1.0 ``lookup`` there (leaf, lit, cube,
    solid) and ``lighting`` (local lights, scores, the folded cube, the style mask), row for row."""

    props: StaticProps
    lookup: LookupResult
    lighting: LightingResult


def light_props(
    arrays: SidecarArrays, values: np.ndarray | None = None, *, prepared: PreparedArrays | None = None
) -> PropLighting:
    """Every prop lit at its lighting origin under style values ``values`` (float64 [64]; default all 1.0),
    exactly as :func:`~leafcube.reference.lookup.lookup` and
    :func:`~leafcube.reference.lighting.compute_lighting` give them at the same points."""
    props = static_props(arrays)
    points = props.lighting_origin
    base = lookup(prepared if prepared is not None else arrays, points)
    lighting = compute_lighting(arrays, points, values, prepared=prepared, base=base)
    return PropLighting(props, base, lighting)


def baked_style_values(values: np.ndarray) -> np.ndarray:
    """The style values a baked prop is lit with at run time: ``values`` with style 0 at 0.

    [inferred] VRAD bakes every light of style 0 into the ``.vhv`` colours and no styled light; the engine
    then adds the styled (switchable, animated) lights alone and no ambient cube. A style at 0 removes its
    lights in the spec's step 2 (``score > 0``), so these values select exactly the styled lights."""
    out = np.array(values, dtype=np.float64)
    if out.shape != (STYLE_COUNT,):
        raise ValueError(f"style values: expected {STYLE_COUNT} values, found shape {out.shape}")
    out[0] = 0.0
    return out


def baked_prop_lighting(
    arrays: SidecarArrays, values: np.ndarray | None = None, *, prepared: PreparedArrays | None = None
) -> LightingResult:
    """[inferred] The run-time lighting of every prop as if baked, at its lighting origin: no ambient cube
    (the fold starts from zeros) and only the styled lights (:func:`baked_style_values`), ranked and folded
    as the spec says. Rows of props that are not baked are computed the same way; use ``props.baked``."""
    props = static_props(arrays)
    points = props.lighting_origin
    base = lookup(prepared if prepared is not None else arrays, points)
    dark = LookupResult(base.leaf, base.lit, np.zeros_like(base.cube), base.solid)
    full = np.ones(STYLE_COUNT) if values is None else values
    return compute_lighting(arrays, points, baked_style_values(full), prepared=prepared, base=dark)


def decode_baked_colors(colors: np.ndarray) -> np.ndarray:
    """``bakedColors`` uint8 [V, 4] (r, g, b, a as stored) to linear RGB float32 [V, 3]:
    ``float32((2 * c / 255) ** 2.2)`` per channel, in float64 (through a 256-entry table, the same one the
    JavaScript client builds). Alpha is not light and is dropped."""
    table = baked_color_table()
    rgb = np.asarray(colors)[:, :3]
    out: np.ndarray = table[rgb]
    return out


def baked_color_table() -> np.ndarray:
    """float32 [256]: the linear value of each stored byte, ``float32((2 * c / 255) ** 2.2)``."""
    c = np.arange(256, dtype=np.float64)
    table: np.ndarray = np.power(2 * c / 255, BAKED_GAMMA).astype(np.float32)
    return table


def baked_meshes_of(arrays: SidecarArrays, prop: int) -> list[tuple[int, int, int]]:
    """The ``bakedMeshes`` rows of one prop: (lod, first row in ``bakedColors``, vertex count), in the
    ``.vhv``'s order; empty when the prop is not baked. A SidecarError names a row outside the arrays."""
    count = len(arrays.propBaked)
    if not 0 <= prop < count:
        raise SidecarError(f"propBaked: prop {prop} is not in [0, {count})")
    first, rows = (int(v) for v in arrays.propBaked[prop])
    meshes = arrays.bakedMeshes
    if rows and not (first >= 0 and first + rows <= len(meshes)):
        raise SidecarError(
            f"propBaked[{prop}]: rows {first}..{first + rows} are outside bakedMeshes [0, {len(meshes)})"
        )
    out = [(int(lod), int(start), int(n)) for lod, start, n in meshes[first : first + rows]]
    for lod, start, n in out:
        if not (start >= 0 and n >= 0 and start + n <= len(arrays.bakedColors)):
            raise SidecarError(
                f"bakedMeshes (prop {prop}, lod {lod}): colours {start}..{start + n} are outside "
                f"bakedColors [0, {len(arrays.bakedColors)})"
            )
    return out
