"""World lights on maps designed with known lights: each case's expectation comes from the
formulas of source-world-lights.md worked by hand, never from leafcube.reference.lighting.

The "quad" map (Source units, world box x/y -512..512, z 0..512)::

    x >= 0, y >= 0  "yard"    cluster 0, LEAF_FLAGS_SKY, one dim sample
    x >= 0, y < 0   "hall"    cluster 1, no sky, one dim sample
    x < 0,  y >= 0  "cellar"  cluster 2, no sky, no ambient samples (unlit)
    x < 0,  y < 0   "vault"   cluster 3, LEAF_FLAGS_SKY2D, one dim sample

Visibility: yard sees yard and hall; hall sees yard, hall and cellar; cellar sees hall and
cellar; vault sees only itself.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from leafcube.bsp.structs import DWL_FLAGS_INAMBIENTCUBE, LEAF_FLAGS_SKY, LEAF_FLAGS_SKY2D
from leafcube.build import build_in_memory
from leafcube.reference.lighting import LightingResult, compute_lighting, style_values
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.testing.testmap import UNLIT, Leaf, Sample, Split, WorldLight, build_map, uniform_cube

POINT, SPOT, SURFACE, SUN = 1, 2, 0, 3
BOX = ((-512.0, -512.0, 0.0), (512.0, 512.0, 512.0))
DIM = uniform_cube(32, 32, 32)  # 0.125 on every face
VIS = {0: {0, 1}, 1: {0, 1, 2}, 2: {1, 2}, 3: {3}}
YARD, HALL = (100.0, 100.0, 100.0), (100.0, -100.0, 100.0)
CELLAR, VAULT = (-100.0, 100.0, 100.0), (-100.0, -100.0, 100.0)


def quad_tree() -> Split:
    sample = [Sample((128, 128, 128), DIM)]
    return Split(
        0,
        0.0,
        Split(
            1,
            0.0,
            Leaf(samples=sample, cluster=0, flags=LEAF_FLAGS_SKY, name="yard"),
            Leaf(samples=sample, cluster=1, name="hall"),
        ),
        Split(
            1,
            0.0,
            Leaf(samples=UNLIT, cluster=2, name="cellar"),
            Leaf(samples=sample, cluster=3, flags=LEAF_FLAGS_SKY2D, name="vault"),
        ),
    )


def quad_arrays(
    tmp_path: Path,
    lights: Sequence[WorldLight],
    *,
    version: int = 0,
    visibility: dict[int, set[int]] | None = None,
    entities: Sequence[dict[str, str]] | None = None,
) -> tuple[SidecarArrays, np.ndarray]:
    """The sidecar arrays of the quad map with ``lights`` and its default style values."""
    built = build_map(
        quad_tree(),
        BOX,
        hdr="none",
        lights=lights,
        light_lump_version=version,
        visibility=VIS if visibility is None else visibility,
        entities=entities,
    )
    path = tmp_path / "quad.bsp"
    path.write_bytes(built.data)
    result = build_in_memory(path)
    return result.arrays, style_values(result.files.manifest.light_styles)


def at(arrays: SidecarArrays, point: Sequence[float], values: np.ndarray | None = None) -> LightingResult:
    return compute_lighting(arrays, np.array([point], dtype=np.float64), values)


def luminance(rgb: Sequence[float]) -> float:
    return 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]


def point_light(origin: Sequence[float], intensity: Sequence[float] = (1.0, 0.5, 0.25), **kw: float) -> WorldLight:
    return WorldLight(type=POINT, origin=tuple(origin), intensity=tuple(intensity), **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("version", [0, 1])
@pytest.mark.parametrize(
    ("attenuation", "distance"),
    [((0.0, 0.0, 1.0), 50.0), ((0.0, 0.0, 1.0), 200.0), ((1.0, 0.0, 0.0), 80.0), ((0.0, 0.5, 0.0), 40.0),
     ((2.0, 0.1, 0.001), 120.0)],
)  # fmt: skip
def test_point_light_at_known_distances(
    tmp_path: Path, version: int, attenuation: tuple[float, float, float], distance: float
) -> None:
    c, lin, q = attenuation
    light = point_light((100.0, 100.0, 300.0), constant_attn=c, linear_attn=lin, quadratic_attn=q)
    arrays, values = quad_arrays(tmp_path, [light], version=version)
    result = at(arrays, (100.0, 100.0, 300.0 - distance), values)
    assert result.lights[0].tolist() == [0, -1, -1, -1]
    expected = luminance((1.0, 0.5, 0.25)) / (c + lin * distance + q * distance**2)
    assert result.scores[0, 0] == pytest.approx(expected, rel=1e-6)  # float32 intensities
    np.testing.assert_array_equal(result.cube, result.ambient_cube)  # a local light is not folded


def test_radius_cuts_a_point_light(tmp_path: Path) -> None:
    arrays, values = quad_arrays(tmp_path, [point_light((100.0, 100.0, 300.0), radius=150.0)])
    assert at(arrays, (100.0, 100.0, 160.0), values).lights[0, 0] == 0  # 140 units away
    assert at(arrays, (100.0, 100.0, 140.0), values).lights[0, 0] == -1  # 160 units away


SPOT_AXIS_DOWN = dict(stopdot=math.cos(math.radians(20)), stopdot2=math.cos(math.radians(40)))


@pytest.mark.parametrize(
    ("angle", "exponent", "expected_cone"),
    [(0.0, 1.0, 1.0), (10.0, 1.0, 1.0), (30.0, 1.0, None), (30.0, 2.0, None), (39.0, 1.0, None), (45.0, 1.0, 0.0),
     (90.0, 1.0, 0.0)],
)  # fmt: skip
def test_spot_inside_and_outside_its_cone(
    tmp_path: Path, angle: float, exponent: float, expected_cone: float | None
) -> None:
    origin = np.array([200.0, 200.0, 400.0])
    light = WorldLight(
        type=SPOT, origin=tuple(origin), intensity=(2.0, 2.0, 2.0), normal=(0.0, 0.0, -1.0), exponent=exponent,
        quadratic_attn=1.0, **SPOT_AXIS_DOWN,
    )  # fmt: skip
    arrays, values = quad_arrays(tmp_path, [light])
    d = 150.0
    rad = math.radians(angle)
    point = origin + d * np.array([math.sin(rad), 0.0, -math.cos(rad)])
    result = at(arrays, point, values)
    if expected_cone is None:  # in the penumbra: ((cos - cos outer) / (cos inner - cos outer)) ** exponent
        inner, outer = SPOT_AXIS_DOWN["stopdot"], SPOT_AXIS_DOWN["stopdot2"]
        expected_cone = ((math.cos(rad) - outer) / (inner - outer)) ** exponent
        assert 0 < expected_cone < 1
    if expected_cone == 0:
        assert result.lights[0, 0] == -1 and result.candidates[0] == 0
    else:
        assert result.lights[0, 0] == 0
        assert result.scores[0, 0] == pytest.approx(2.0 * expected_cone / d**2, rel=1e-5)


@pytest.mark.parametrize(("z", "facing"), [(150.0, True), (250.0, True), (50.0, False), (100.0, False)])
def test_surface_light_behind_its_face_contributes_nothing(tmp_path: Path, z: float, facing: bool) -> None:
    # An emitting face at z = 100 facing +z: points above see it, points on or below its plane do not.
    light = WorldLight(type=SURFACE, origin=(100.0, 100.0, 100.0), intensity=(0.5, 0.5, 0.5), normal=(0.0, 0.0, 1.0))
    arrays, values = quad_arrays(tmp_path, [light])
    point = (130.0, 100.0, z)
    result = at(arrays, point, values)
    if not facing:
        assert result.candidates[0] == 0 and result.lights[0, 0] == -1
        return
    dx, dz = 100.0 - 130.0, 100.0 - z
    d2 = dx * dx + dz * dz
    emitter = -dz / math.sqrt(d2)  # -(D . normal), D from the point towards the light
    assert result.lights[0, 0] == 0
    assert result.scores[0, 0] == pytest.approx(0.5 * emitter / max(1.0, d2), rel=1e-6)


# A surface light seen edge-on: Engine_WorldLightAngle (Source SDK 2013 leaf_ambient_lighting.cpp) gives 0 where
# the emitter cosine -D . normal is <= ON_EPSILON / 10 (0.1 / 10 = 0.01 as a double). The face at (100, 100, 100)
# faces +z; every point is 1 unit above its plane, so e = 1 / d and (with att = 1 / d^2) k = e^3. The x of each point
# is chosen so that the spec's float64 arithmetic gives e exactly as written: 100 - sqrt(9999) is exact, so dx is
# sqrt(9999) and d2 = 9999 + 1 rounds to 10000 exactly (d = 100, e = 1 / 100 = 0.01); one ulp nearer the light, d2
# is just below 10000 and e is the float64 just above 0.01 (0.010000000000000002: float32(0.01) would keep both).
EDGE_FACE = (100.0, 100.0, 100.0)
EDGE_ON = {
    "0.009": ((211.10661101998244, 100.0, 101.0), 0.009),
    "0.01": ((100.0 - math.sqrt(9999.0), 100.0, 101.0), 0.01),
    "just above 0.01": ((100.0 - (math.sqrt(9999.0) - math.ulp(99.99)), 100.0, 101.0), 0.010000000000000002),
    "0.011": ((190.90359074270586, 100.0, 101.0), 0.011),
}


def spec_emitter_cosine(point: Sequence[float]) -> float:
    """The spec's e for the edge-on face, in its float64 operation order (normal (0, 0, 1))."""
    dx, dy, dz = EDGE_FACE[0] - point[0], EDGE_FACE[1] - point[1], EDGE_FACE[2] - point[2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    return -((dx / d) * 0.0 + (dy / d) * 0.0 + (dz / d) * 1.0)


@pytest.mark.parametrize("case", list(EDGE_ON))
def test_surface_light_seen_edge_on_is_cut_at_an_emitter_cosine_of_0_01(tmp_path: Path, case: str) -> None:
    point, e = EDGE_ON[case]
    assert spec_emitter_cosine(point) == e  # the premise: the float64 cosine is exactly this
    light = WorldLight(type=SURFACE, origin=EDGE_FACE, intensity=(0.5, 0.5, 0.5), normal=(0.0, 0.0, 1.0))
    arrays, values = quad_arrays(tmp_path, [light])
    result = at(arrays, point, values)
    if e <= 0.01:  # cut: no candidate (before issue 12 every e > 0 was one)
        assert result.candidates[0] == 0 and result.lights[0, 0] == -1
        return
    assert result.lights[0, 0] == 0
    assert result.scores[0, 0] == pytest.approx(0.5 * e**3, rel=1e-12)  # luminance 0.5 * att e^2 * e


@pytest.mark.parametrize("case", ["0.01", "just above 0.01"])
def test_an_edge_on_surface_light_is_folded_only_above_the_cut(tmp_path: Path, case: str) -> None:
    # Four point lights 10 units above outrank it: above the cut it is folded into the cube (faces +X and -Z,
    # where D points: the face is 99.995 units along +x and 1 below), at the cut it is not a candidate and the
    # cube is the ambient cube.
    point, e = EDGE_ON[case]
    lamps = [point_light((point[0], point[1], point[2] + 10.0), (1.0, 1.0, 1.0)) for _ in range(4)]
    face = WorldLight(type=SURFACE, origin=EDGE_FACE, intensity=(0.5, 0.5, 0.5), normal=(0.0, 0.0, 1.0))
    arrays, values = quad_arrays(tmp_path, [face, *lamps])
    result = at(arrays, point, values)
    assert result.lights[0].tolist() == [1, 2, 3, 4]
    expected = result.ambient_cube[0].astype(np.float64)
    if e > 0.01:
        assert result.candidates[0] == 5
        colour = 0.5 * e**3  # intensity * att * e, every channel
        expected[0] += colour * (EDGE_FACE[0] - point[0]) * e  # +X: t = ux = dx / d, d = 1 / e
        expected[5] += colour * e  # -Z: t = -uz = 1 / d = e
    else:
        assert result.candidates[0] == 4
    np.testing.assert_allclose(result.cube[0], expected.astype(np.float32), rtol=1e-7)
    assert (result.cube[0] != result.ambient_cube[0]).any() == (e > 0.01)


@pytest.mark.parametrize(("where", "sees_sun"), [(YARD, True), (VAULT, True), (HALL, False), (CELLAR, False)])
def test_the_sun_only_in_sky_leafs(tmp_path: Path, where: tuple[float, float, float], sees_sun: bool) -> None:
    down = (0.0, 0.6, -0.8)  # the direction the sunlight travels
    sun = WorldLight(type=SUN, origin=(0.0, 0.0, 0.0), intensity=(3.0, 2.0, 1.0), normal=down, cluster=-1)
    arrays, values = quad_arrays(tmp_path, [sun])
    result = at(arrays, where, values)
    if sees_sun:
        assert result.lights[0, 0] == 0
        assert result.scores[0, 0] == pytest.approx(luminance((3.0, 2.0, 1.0)), rel=1e-6)  # no falloff
    else:
        assert result.lights[0, 0] == -1


@pytest.mark.parametrize(
    ("where", "visible"),
    [(YARD, True), (HALL, True), (CELLAR, False), (VAULT, False)],
)
def test_a_light_in_a_cluster_the_entity_cannot_see_is_skipped(
    tmp_path: Path, where: tuple[float, float, float], visible: bool
) -> None:
    light = point_light((300.0, 300.0, 200.0))  # in the yard, cluster 0 (seen from the yard and the hall)
    arrays, values = quad_arrays(tmp_path, [light])
    assert (at(arrays, where, values).lights[0, 0] == 0) == visible


def test_without_vis_data_every_light_is_visible(tmp_path: Path) -> None:
    built = build_map(quad_tree(), BOX, hdr="none", lights=[point_light((300.0, 300.0, 200.0))])
    path = tmp_path / "novis.bsp"
    path.write_bytes(built.data)
    arrays = build_in_memory(path).arrays
    assert arrays.clusterLights is not None and len(arrays.clusterLights) == 1  # C = 0: row 0 only
    for where in (YARD, HALL, CELLAR, VAULT):
        assert at(arrays, where).lights[0, 0] == 0


@pytest.mark.parametrize(("where", "counted"), [(YARD, False), (HALL, False), (CELLAR, True)])
def test_an_in_ambient_cube_light_is_not_counted_twice(
    tmp_path: Path, where: tuple[float, float, float], counted: bool
) -> None:
    # VRAD already put it into every sample's cube: only the unlit cellar may add it at run time.
    light = point_light((50.0, 0.0, 200.0), flags=DWL_FLAGS_INAMBIENTCUBE, cluster=-1)
    arrays, values = quad_arrays(tmp_path, [light])
    assert (at(arrays, where, values).lights[0, 0] == 0) == counted


LAMP_ENTITIES = [
    {"classname": "worldspawn"},
    {"classname": "light", "targetname": "lamp", "style": "32", "spawnflags": "1", "origin": "300 300 200"},
    {"classname": "light", "targetname": "strobe", "style": "33", "pattern": "az", "origin": "300 200 200"},
]


def test_a_switched_off_style_removes_a_light(tmp_path: Path) -> None:
    lamp = point_light((300.0, 300.0, 200.0), style=32)
    strobe = point_light((300.0, 200.0, 200.0), style=33)
    arrays, values = quad_arrays(tmp_path, [lamp, strobe], entities=LAMP_ENTITIES)
    assert values[32] == 0.0 and values[33] == 0.0  # the lamp starts off; the strobe starts at 'a'
    result = at(arrays, YARD, values)
    assert result.lights[0].tolist() == [-1, -1, -1, -1]
    assert int(result.style_mask[0]) == (1 << 32) | (1 << 33)  # touched even while off: re-light on change
    values = values.copy()
    values[32] = 1.0  # switched on
    on = at(arrays, YARD, values)
    assert on.lights[0].tolist() == [0, -1, -1, -1]
    built = build_in_memory(tmp_path / "quad.bsp")
    assert at(arrays, YARD, style_values(built.files.manifest.light_styles, 0.1)).lights[0, 0] == 1  # 'z'


def test_five_lights_give_four_local_lights_and_one_folded(tmp_path: Path) -> None:
    # Five point lights straight above, below and around the point, all with 1/d^2 falloff; the
    # dimmest (index 2, +X side) is folded into the cube: +X gets colour * 1, nothing else changes.
    p = np.array(YARD)
    offsets = [(0, 0, 100), (0, 100, 0), (100, 0, 0), (0, -100, 0), (-100, 0, 0)]
    strengths = [5.0, 4.0, 1.0, 3.0, 2.0]
    lights = [point_light(p + o, (s, s, s)) for o, s in zip(offsets, strengths, strict=True)]
    arrays, values = quad_arrays(tmp_path, lights)
    result = at(arrays, p, values)
    assert result.lights[0].tolist() == [0, 1, 3, 4]  # by score: 5, 4, 3, 2
    assert result.candidates[0] == 5
    folded_colour = 1.0 / 100.0**2
    expected = result.ambient_cube[0].astype(np.float64)
    expected[0] += folded_colour  # +X face, t = 1
    np.testing.assert_array_equal(result.cube[0], expected.astype(np.float32))


def test_ties_rank_by_lower_index_and_fold_on_every_facing_face(tmp_path: Path) -> None:
    p = np.array(YARD)
    diagonal = np.array([60.0, -80.0, 0.0])  # unit direction (0.6, -0.8, 0)
    above = p + np.array([0.0, 0.0, 100.0])
    lights = [point_light(above, (1, 1, 1)) for _ in range(4)] + [point_light(p + diagonal, (0.5, 0.5, 0.5))]
    arrays, values = quad_arrays(tmp_path, lights)
    result = at(arrays, p, values)
    assert result.lights[0].tolist() == [0, 1, 2, 3]  # four equal scores: by index
    colour = 0.5 / 100.0**2
    expected = result.ambient_cube[0].astype(np.float64)
    expected[0] += colour * 0.6  # +X
    expected[3] += colour * 0.8  # -Y
    np.testing.assert_allclose(result.cube[0], expected, rtol=1e-6)
    assert result.cube[0][1].tolist() == result.ambient_cube[0][1].tolist()  # -X untouched


def test_nan_points_get_no_lights(tmp_path: Path) -> None:
    arrays, values = quad_arrays(tmp_path, [WorldLight(type=SUN, origin=(0, 0, 0), intensity=(1, 1, 1), cluster=-1)])
    result = compute_lighting(arrays, np.array([[np.nan, 0.0, 0.0], [np.inf, 1.0, 1.0]]), values)
    assert np.all(result.lights == -1) and np.all(result.cube == 0)


@pytest.mark.parametrize(
    ("hdr_side", "ldr_lights", "hdr_lights", "flavour", "warned"),
    [
        ("compiled", 1, 2, "hdr", False),  # the cube's flavour: HDR lights with the HDR cube
        ("compiled", 1, 0, "ldr", True),  # lump 54 empty: the LDR lights, with a warning
        ("none", 1, 2, "ldr", False),  # an LDR map reads lump 15
        ("none", 0, 0, None, False),  # no lights at all
    ],
)
def test_the_lights_come_from_the_cubes_flavour(
    tmp_path: Path, hdr_side: str, ldr_lights: int, hdr_lights: int, flavour: str | None, warned: bool
) -> None:
    lamp = point_light((300.0, 300.0, 200.0))
    built = build_map(
        quad_tree(),
        BOX,
        hdr=hdr_side,
        lights=[lamp] * ldr_lights,
        hdr_lights=[lamp] * hdr_lights,  # type: ignore[arg-type]
    )
    path = tmp_path / "flavours.bsp"
    path.write_bytes(built.data)
    result = build_in_memory(path)
    info = result.files.manifest.world_lights
    assert info is not None and info.flavour == flavour
    assert result.files.manifest.counts["lights"] == {"hdr": hdr_lights, "ldr": ldr_lights, None: 0}[flavour]
    assert any("is empty; using the LDR lights" in w for w in result.warnings) == warned
