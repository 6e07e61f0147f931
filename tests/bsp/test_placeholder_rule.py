"""The placeholder rule (engine rule): all-zero cubes are VRAD's placeholder only when that side was
not computed, and VRAD writes a side's lightmaps with its cubes.

- one all-zero sample per leaf with an empty lightmap lump for that side (8 LDR, 53 HDR): a
  placeholder; auto never takes it, an explicit flavour builds it with a warning;
- all-zero cubes beside a non-empty lightmap lump (or several samples in a leaf): a side VRAD
  computed black; when it is the only computed side, or asked for, the map builds lit, every cube
  black, with a warning (so a light VRAD put in the cube is not added again at run time);
- non-zero cubes are real whatever the lightmap lump holds;
- where both sides exist, auto keeps preferring a side with non-zero data.

Maps come from the builder: its "placeholder" side (zero cubes, lightmap lump empty) and the same
with the lightmap lump added are the placeholder and the computed-black side of one design.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from designed_maps import build_rooms, expected_lookup, rooms_points, write_map
from leafcube.bsp import structs as s
from leafcube.bsp.structs import DWL_FLAGS_INAMBIENTCUBE
from leafcube.bsp.world import read_world
from leafcube.build import build_in_memory
from leafcube.cli import main
from leafcube.reference.lighting import compute_lighting, style_values
from leafcube.reference.lookup import lookup
from leafcube.testing.builder import Lump, write_bsp
from leafcube.testing.testmap import BuiltMap, Leaf, Sample, Split, WorldLight, build_map, uniform_cube

LIGHTMAP = {"ldr": s.LUMP_LIGHTING, "hdr": s.LUMP_LIGHTING_HDR}
ZERO = ((0, 0, 0, 0),) * 6


def with_lumps(built: BuiltMap, add: dict[int, Lump] | None = None, drop: tuple[int, ...] = ()) -> bytes:
    """The map's bytes with lumps added (a 16-luxel lightmap, say) or dropped."""
    lumps = {i: lump for i, lump in built.lumps.items() if i not in drop}
    lumps.update(add or {})
    return write_bsp(lumps, version=built.version)


def lightmap(flavour: str) -> dict[int, Lump]:
    return {LIGHTMAP[flavour]: Lump(bytes(64), 1)}


def check_lookups(built: BuiltMap, arrays: object, flavour: str | None) -> None:
    points = rooms_points(built)
    leaf, lit, cube = expected_lookup(built, points, flavour)
    got = lookup(arrays, points)  # type: ignore[arg-type]
    np.testing.assert_array_equal(got.leaf, leaf)
    np.testing.assert_array_equal(got.lit, lit)
    np.testing.assert_array_equal(got.cube, cube)


SINGLE_SIDE = [
    pytest.param("indexed", "ldr", id="indexed-ldr"),
    pytest.param("indexed", "hdr", id="indexed-hdr"),
    pytest.param("per_leaf", "ldr", id="per_leaf-ldr"),
    pytest.param("per_leaf", "hdr", id="per_leaf-hdr"),
    pytest.param("inline", "ldr", id="inline-ldr"),
]


def _one_side(layout: str, flavour: str) -> BuiltMap:
    other = "hdr" if flavour == "ldr" else "ldr"
    return build_rooms(layout, **{flavour: "placeholder", other: "none"})


@pytest.mark.parametrize(("layout", "flavour"), SINGLE_SIDE)
def test_all_zero_side_with_an_empty_lightmap_lump_is_a_placeholder(layout: str, flavour: str, tmp_path: Path) -> None:
    built = _one_side(layout, flavour)
    assert built.lumps.get(LIGHTMAP[flavour], Lump(b"")).data == b""
    path = write_map(tmp_path, built)
    side = read_world(path).sides[flavour]
    assert side.placeholder and side.all_zero
    auto = build_in_memory(path)
    assert auto.files.manifest.lighting.flavour is None and not auto.files.manifest.lighting.has_ambient
    assert not any("all zero" in w for w in auto.warnings)
    check_lookups(built, auto.arrays, None)  # unlit
    explicit = build_in_memory(path, flavour=flavour)  # type: ignore[arg-type]
    assert explicit.files.manifest.lighting.placeholder is True
    assert any("placeholder" in w and "VRAD did not compute it" in w for w in explicit.warnings)


@pytest.mark.parametrize(("layout", "flavour"), SINGLE_SIDE)
def test_all_zero_side_beside_its_lightmaps_is_computed_black(layout: str, flavour: str, tmp_path: Path) -> None:
    built = _one_side(layout, flavour)
    path = write_map(tmp_path, with_lumps(built, lightmap(flavour)))
    world = read_world(path)
    side = world.sides[flavour]
    assert side.all_zero and not side.placeholder
    assert world.flavour == flavour  # auto: the only computed side, as the engine loads it
    for choice in ("auto", flavour):
        result = build_in_memory(path, flavour=choice)  # type: ignore[arg-type]
        lighting = result.files.manifest.lighting
        assert lighting.flavour == flavour and lighting.has_ambient and lighting.placeholder is False
        (warning,) = [w for w in result.warnings if "all zero" in w]
        assert f"every {flavour.upper()} ambient cube is all zero" in warning and f"lump {LIGHTMAP[flavour]}" in warning
        assert "placeholder" not in " ".join(result.warnings) and "did not compute" not in " ".join(result.warnings)
        check_lookups(built, result.arrays, flavour)  # lit where the leaf has a sample, every cube black
        got = lookup(result.arrays, rooms_points(built))
        assert got.lit.all() and not got.cube.any()


@pytest.mark.parametrize("flavour", ["ldr", "hdr"])
def test_non_zero_cubes_are_real_without_lightmaps(flavour: str, tmp_path: Path) -> None:
    other = "hdr" if flavour == "ldr" else "ldr"
    built = build_rooms("indexed", **{flavour: "compiled", other: "none"})
    path = write_map(tmp_path, with_lumps(built, drop=(LIGHTMAP[flavour],)))
    world = read_world(path)
    assert not world.lightmaps[flavour]
    assert not world.sides[flavour].placeholder and not world.sides[flavour].all_zero
    result = build_in_memory(path)
    assert result.files.manifest.lighting.flavour == flavour
    check_lookups(built, result.arrays, flavour)


@pytest.mark.parametrize(
    ("ldr", "hdr", "add", "drop", "auto", "black"),
    [
        # Non-zero data is preferred over a computed-black side, whichever flavour it is.
        ("compiled", "placeholder", ("hdr",), (), "ldr", {"hdr"}),
        ("placeholder", "compiled", ("ldr",), (), "hdr", {"ldr"}),
        # HDR data without lump 53 still beats black LDR cubes (with the lump-53 warning).
        ("placeholder", "compiled", ("ldr",), ("hdr",), "hdr", {"ldr"}),
        # Both computed black: HDR, as with real data (lump 53 non-empty).
        ("placeholder", "placeholder", ("ldr", "hdr"), (), "hdr", {"ldr", "hdr"}),
        # One computed black, the other a placeholder: the computed one.
        ("placeholder", "placeholder", ("ldr",), (), "ldr", {"ldr"}),
        ("placeholder", "placeholder", ("hdr",), (), "hdr", {"hdr"}),
    ],
)
def test_both_sides(
    ldr: str, hdr: str, add: tuple[str, ...], drop: tuple[str, ...], auto: str, black: set[str], tmp_path: Path
) -> None:
    built = build_rooms("indexed", ldr=ldr, hdr=hdr)
    extra = {LIGHTMAP[f]: Lump(bytes(64), 1) for f in add}
    path = write_map(tmp_path, with_lumps(built, extra, tuple(LIGHTMAP[f] for f in drop)))
    world = read_world(path)
    assert {f for f, side in world.sides.items() if side.all_zero and not side.placeholder} == black
    placeholders = {f for f, side in world.sides.items() if side.placeholder}
    compiled = {f for f, side in (("ldr", ldr), ("hdr", hdr)) if side == "compiled"}
    assert placeholders == {"ldr", "hdr"} - black - compiled
    result = build_in_memory(path)
    assert result.files.manifest.lighting.flavour == auto
    assert any("all zero" in w for w in result.warnings) is (auto in black)
    if drop:
        assert any("lump 53" in w for w in result.warnings)
    check_lookups(built, result.arrays, auto)
    for flavour in black:  # asked for, a black side builds lit and black, with the warning
        explicit = build_in_memory(path, flavour=flavour)  # type: ignore[arg-type]
        assert explicit.files.manifest.lighting.flavour == flavour
        assert any("all zero" in w for w in explicit.warnings)
        check_lookups(built, explicit.arrays, flavour)


def _zero_tree() -> Split:
    """Two open rooms; the east one has two all-zero samples (only VRAD writes several)."""
    return Split(
        0,
        0.0,
        Leaf(samples=[Sample((10, 10, 10), ZERO), Sample((200, 200, 200), ZERO)], name="east"),
        Leaf(samples=[Sample((128, 128, 128), ZERO)], name="west"),
    )


BOX = ((-256.0, -256.0, 0.0), (256.0, 256.0, 256.0))


def test_several_all_zero_samples_are_computed_even_without_lightmaps(tmp_path: Path) -> None:
    built = build_map(_zero_tree(), BOX, hdr="none")
    path = write_map(tmp_path, with_lumps(built, drop=(s.LUMP_LIGHTING,)))
    world = read_world(path)
    side = world.sides["ldr"]
    assert side.all_zero and not side.placeholder and not world.lightmaps["ldr"]
    result = build_in_memory(path)
    assert result.files.manifest.lighting.flavour == "ldr"
    assert any("all zero" in w and "several samples" in w for w in result.warnings)
    got = lookup(result.arrays, np.array([[100.0, 0.0, 100.0], [-100.0, 0.0, 100.0]]))
    assert got.lit.tolist() == [True, True] and not got.cube.any()


def _lit_room(ldr: str) -> BuiltMap:
    """One open room (all-zero or dim cubes) with a light VRAD flagged as already in the cube."""
    light = WorldLight(type=1, origin=(0.0, 0.0, 200.0), intensity=(1.0, 1.0, 1.0), flags=DWL_FLAGS_INAMBIENTCUBE)
    tree = Split(0, 0.0, Leaf(samples=[Sample((128, 128, 128), uniform_cube(32, 32, 32))], name="east"),
                 Leaf(samples=[Sample((128, 128, 128), uniform_cube(32, 32, 32))], name="west"))  # fmt: skip
    return build_map(tree, BOX, ldr=ldr, hdr="none", lights=[light])  # type: ignore[arg-type]


@pytest.mark.parametrize(("lightmaps", "counted"), [(True, False), (False, True)], ids=["black", "placeholder"])
def test_in_ambient_cube_light_is_not_added_again_to_a_black_cube(
    lightmaps: bool, counted: bool, tmp_path: Path
) -> None:
    built = _lit_room("placeholder")
    path = write_map(tmp_path, with_lumps(built, lightmap("ldr") if lightmaps else None))
    result = build_in_memory(path)
    assert result.files.manifest.lighting.has_ambient is lightmaps
    values = style_values(result.files.manifest.light_styles)
    lit = compute_lighting(result.arrays, np.array([[100.0, 0.0, 100.0]]), values)
    # Lit (black): VRAD put the light in the cube, so it is not added at run time; unlit: it is.
    assert bool(lit.lights[0, 0] == 0) is counted


def test_cli_builds_a_black_side_with_one_warning(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    built = build_rooms("indexed", ldr="placeholder", hdr="none")
    path = write_map(tmp_path, with_lumps(built, lightmap("ldr")))
    out = tmp_path / "out"
    assert main(["build", str(path), "-o", str(out)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and err[0].startswith("leafcube: warning: rooms.bsp: every LDR ambient cube is all zero")
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["lighting"]["hasAmbient"] is True and manifest["lighting"]["flavour"] == "ldr"
    assert manifest["lighting"]["placeholder"] is False
    assert main(["inspect", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["flavours"]["ldr"]["allZero"] is True and info["flavours"]["ldr"]["placeholder"] is False
    assert info["autoFlavour"] == "ldr"
    assert main(["inspect", str(path)]) == 0
    assert "all zero (computed black)" in capsys.readouterr().out
