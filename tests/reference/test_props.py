"""leafcube.reference.props: each prop lit at its lighting origin, exactly as lookup and compute_lighting
give it there (a designed map with known cubes: the prop's origin in the floor, its lighting origin above).

The prop arrays are mostly given directly (SidecarArrays.replace): what the reference does with the sidecar's
lighting origins is tested apart from how the pipeline finds them; one test goes through the pipeline (an sprp
lump with flag 0x2 and garbage lighting origins).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from leafcube.build import build_in_memory
from leafcube.errors import SidecarError
from leafcube.reference.lighting import compute_lighting, style_values
from leafcube.reference.lookup import lookup
from leafcube.reference.props import (
    LIGHTING_ORIGIN_FALLBACK,
    LIGHTING_ORIGIN_ILLUMPOSITION,
    LIGHTING_ORIGIN_STORED,
    baked_color_table,
    baked_meshes_of,
    baked_prop_lighting,
    baked_style_values,
    decode_baked_colors,
    light_props,
    static_props,
)
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.testing.testmap import decode_cube
from props_maps import HIGH, ROOM, designed_map, designed_map_with_sprp, with_props


@pytest.fixture(scope="module")
def arrays(tmp_path_factory: pytest.TempPathFactory) -> SidecarArrays:
    return build_in_memory(designed_map(tmp_path_factory.mktemp("props"))).arrays


def test_a_prop_is_lit_at_its_lighting_origin_not_its_origin(arrays: SidecarArrays) -> None:
    # Prop 0 stands on the floor with its lighting origin up in the high leaf; prop 1 the other way round.
    props = with_props(
        arrays,
        origins=[(10, 20, -8), (30, -40, 200)],
        lighting=[(10, 20, 150), (30, -40, 64)],
        sources=[LIGHTING_ORIGIN_STORED, LIGHTING_ORIGIN_ILLUMPOSITION],
    )
    result = light_props(props)
    high, room = (decode_cube(c).astype(np.float32) for c in (HIGH, ROOM))
    assert result.lookup.lit.all()
    np.testing.assert_array_equal(result.lookup.cube[0], high)  # not the floor's (the room's) cube
    np.testing.assert_array_equal(result.lookup.cube[1], room)
    assert not result.lookup.solid.any()  # the origin of prop 0 is in solid; its lighting origin is not
    at_origin = lookup(props, static_props(props).origin.astype(np.float64))
    assert at_origin.solid[0] and not np.array_equal(at_origin.cube[0], high)


def test_prop_lighting_is_lookup_and_compute_lighting_at_the_lighting_origins(arrays: SidecarArrays) -> None:
    rng = np.random.default_rng(4)
    r = 200
    points = rng.uniform((-250, -250, -60), (250, 250, 250), (r, 3)).astype(np.float32)
    props = with_props(arrays, origins=list(map(tuple, points - 5)), lighting=list(map(tuple, points)),
                       sources=[i % 3 for i in range(r)])  # fmt: skip
    values = style_values([], 0.0)
    values[32] = 0.25
    result = light_props(props, values)
    expected = lookup(props, points.astype(np.float64))
    lit = compute_lighting(props, points.astype(np.float64), values)
    for name in ("leaf", "lit", "cube", "solid"):
        np.testing.assert_array_equal(getattr(result.lookup, name), getattr(expected, name), err_msg=name)
    for name in ("lights", "scores", "cube", "style_mask", "candidates"):
        np.testing.assert_array_equal(getattr(result.lighting, name), getattr(lit, name), err_msg=name)
    assert (result.lighting.lights >= 0).any()  # the lights reach some props
    assert (result.lighting.style_mask == np.uint64(1 << 32)).any()  # and the styled one is recorded as touched


def test_the_static_props_view_reads_every_column(arrays: SidecarArrays) -> None:
    props = with_props(
        arrays,
        origins=[(1, 2, 3), (4, 5, 6), (7, 8, 9)],
        lighting=[(1, 2, 30), (4, 5, 60), (7, 8, 90)],
        sources=[LIGHTING_ORIGIN_STORED, LIGHTING_ORIGIN_ILLUMPOSITION, LIGHTING_ORIGIN_FALLBACK],
    )
    p = static_props(props.replace(propInfo=np.where(np.arange(4) == 2, np.int32(-2147483648), props.propInfo)))
    assert len(p) == 3
    assert p.model.tolist() == [0, 1, 0] and p.skin.tolist() == [3, 3, 3]
    assert p.flags.dtype == np.uint32 and p.flags.tolist() == [0x80000000] * 3  # the sign bit is a flag bit
    assert p.lighting_origin.dtype == np.float64 and p.lighting_origin[2].tolist() == [7, 8, 90]
    assert p.lighting_origin_source.dtype == np.int8 and p.lighting_origin_source.tolist() == [0, 1, 2]
    assert not p.baked.any()


def test_an_older_sidecar_has_no_props(arrays: SidecarArrays) -> None:
    p = light_props(arrays)
    assert len(p.props) == 0 and p.lookup.cube.shape == (0, 6, 3) and p.lighting.lights.shape == (0, 4)


def test_baked_colours_decode_by_the_vrad_rule() -> None:
    table = baked_color_table()
    assert table[0] == 0 and table[255] == np.float32(2.0**2.2)
    assert table[128] == np.float32((256 / 255) ** 2.2)  # 128 is about linear 1.0: VRAD halves before encoding
    colors = np.array([[0, 128, 255, 7], [64, 32, 16, 255]], np.uint8)
    np.testing.assert_array_equal(decode_baked_colors(colors), table[colors[:, :3]])


def test_baked_rows_of_a_prop(arrays: SidecarArrays) -> None:
    meshes = np.array([[0, 0, 3], [1, 3, 2], [0, 5, 1]], np.int32)
    colors = np.arange(24, dtype=np.uint8).reshape(6, 4)
    props = with_props(arrays, origins=[(0, 0, 10), (0, 0, 20)], lighting=[(0, 0, 10), (0, 0, 20)],
                       sources=[1, 1], baked=[(0, 2), (2, 1)], meshes=meshes, colors=colors)  # fmt: skip
    p = static_props(props)
    assert p.baked.tolist() == [True, True]
    assert baked_meshes_of(props, 0) == [(0, 0, 3), (1, 3, 2)] and baked_meshes_of(props, 1) == [(0, 5, 1)]
    broken = props.replace(bakedMeshes=np.array([[0, 0, 3], [1, 3, 2], [0, 5, 9]], np.int32))
    with pytest.raises(SidecarError, match="outside bakedColors"):
        baked_meshes_of(broken, 1)
    with pytest.raises(SidecarError, match="not in"):
        baked_meshes_of(props, 2)


def test_a_baked_prop_keeps_only_its_styled_lights(arrays: SidecarArrays) -> None:
    props = with_props(arrays, origins=[(60, 0, 150)], lighting=[(60, 0, 150)], sources=[1])
    values = style_values([], 0.0)
    full = light_props(props, values).lighting
    baked = baked_prop_lighting(props, values)
    assert sorted(full.lights[0][full.lights[0] >= 0].tolist()) == [0, 1]
    assert baked.lights[0].tolist() == [1, -1, -1, -1]  # the style-32 light alone
    np.testing.assert_array_equal(baked.ambient_cube, np.zeros((1, 6, 3), np.float32))
    np.testing.assert_array_equal(baked.cube, np.zeros((1, 6, 3), np.float32))  # nothing folded, no cube
    assert baked.style_mask[0] == np.uint64(1 << 32)
    off = values.copy()
    off[32] = 0.0
    assert (baked_prop_lighting(props, off).lights == -1).all()  # switched off: a baked prop has no run-time light
    assert baked_style_values(values)[0] == 0 and values[0] == 1  # a copy
    with pytest.raises(ValueError, match="64 values"):
        baked_style_values(values[:10])


def test_through_the_pipeline_a_stored_lighting_origin_gives_its_leafs_cube(tmp_path: Path) -> None:
    # The sprp lump of the designed map: props 0 and 2 have flag 0x2 and a lightingOrigin in the high leaf and the
    # room; props 1 and 3 have garbage there (1.9e34, NaN), which must not be read: they get the fallback point.
    bsp, records = designed_map_with_sprp(tmp_path)
    arrays = build_in_memory(bsp).arrays
    result = light_props(arrays)
    p = result.props
    assert p.lighting_origin_source.tolist() == [
        LIGHTING_ORIGIN_STORED, LIGHTING_ORIGIN_FALLBACK, LIGHTING_ORIGIN_STORED, LIGHTING_ORIGIN_FALLBACK
    ]  # fmt: skip
    np.testing.assert_array_equal(p.lighting_origin[[0, 2]], records["lightingOrigin"][[0, 2]].astype(np.float64))
    assert np.all(np.isfinite(p.lighting_origin)) and np.all(np.abs(p.lighting_origin) < 1e4)
    high, room = (decode_cube(c).astype(np.float32) for c in (HIGH, ROOM))
    np.testing.assert_array_equal(result.lookup.cube[0], high)
    np.testing.assert_array_equal(result.lookup.cube[2], room)
    assert result.lookup.lit.all() and not result.lookup.solid.any()  # the fallback points are above the floor
    assert p.flags.tolist() == [0x2, 0x40, 0x12, 0] and p.model.tolist() == [0, 1, 1, 0]


def test_a_lighting_origin_source_outside_the_codes_is_refused(arrays: SidecarArrays) -> None:
    props = with_props(arrays, origins=[(0, 0, 10), (0, 0, 20)], lighting=[(0, 0, 10), (0, 0, 20)], sources=[1, 1])
    info = props.propInfo.copy()
    info[1, 3] = 300  # would wrap to 44 as int8
    with pytest.raises(SidecarError, match=r"propInfo\[1, 3\] \(lighting origin source\): expected 0 .* found 300"):
        static_props(props.replace(propInfo=info))
