"""Every real map builds, validates, and answers lookups exactly as the plain reference does.

For each map in ../shared/maps (not edge/), with auto and with each flavour the map has: 20k
random points in the world model's bounds, points exactly on axial split planes and node-box
corners, and every entity origin, through ``leafcube build`` and ``leafcube lookup``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from conftest import real_map_params, require_real_maps
from leafcube.cli import main
from plain_reference import PlainBsp
from points import entity_points, random_points, split_plane_points

EXPECTED_AUTO = {  # from PROVENANCE.md: the side VRAD computed, HDR first; None: no vrad
    "2000_csgo": "ldr",
    "aim_ag_texture_city": "ldr",
    "cs_crackhouse": "ldr",
    "fy_iceworld_cssource": "ldr",
    "generic_test_gmod": "ldr",
    "itemtest": "hdr",
    "l4d2_tooltextures": None,
    "map_cannals_escape01": "hdr",
    "mp_coop_community_hub": "hdr",
    "mp_lobby_tf2": "hdr",
    "multiplayertest01": "hdr",
    "pcollab_26_iambread_test": "ldr",
    "ph_hotel_hall_day": "ldr",
    "rc_deathmatch1": "ldr",
    "sdk_vehicles": "ldr",
    "test2_tf2": "ldr",
    "triggertests": "hdr",
}


def _points(ref: PlainBsp) -> np.ndarray:
    return np.concatenate([random_points(ref, 20000, seed=0), split_plane_points(ref), entity_points(ref)])


@pytest.mark.parametrize("bsp", real_map_params())
def test_real_map_lookups_match_plain_reference(bsp: Path | None, tmp_path: Path, manifest_validator) -> None:  # type: ignore[no-untyped-def]
    require_real_maps()
    assert bsp is not None
    ref = PlainBsp(bsp)
    points = _points(ref)
    assert len(points) > 20000
    np.save(tmp_path / "points.npy", points)
    present = [name for name, info in ref.flavours().items() if info["present"]]
    for flavour in ["auto", *present]:
        out = tmp_path / flavour
        assert main(["build", str(bsp), "-o", str(out), "--flavour", flavour, "-q"]) == 0
        manifest = json.loads((out / "manifest.json").read_text())
        manifest_validator.validate(manifest)
        built = manifest["lighting"]["flavour"]
        if flavour == "auto":
            assert built == EXPECTED_AUTO[bsp.stem]
            assert not manifest["lighting"]["placeholder"]
        else:
            assert built == flavour
        assert main(["lookup", str(out), str(tmp_path / "points.npy"), "-o", str(tmp_path / "out.npz")]) == 0
        got = np.load(tmp_path / "out.npz")
        assert got["leaf"].dtype == np.int32 and got["lit"].dtype == bool and got["cube"].dtype == np.float32
        assert got["cube"].shape == (len(points), 6, 3)
        leaf, lit, cube = ref.lookup_many(built or "ldr", points)
        if built is None:
            lit = np.zeros_like(lit)
            cube = np.zeros_like(cube)
        np.testing.assert_array_equal(got["leaf"], leaf, err_msg=f"{bsp.name} {flavour}: leaf")
        np.testing.assert_array_equal(got["lit"], lit, err_msg=f"{bsp.name} {flavour}: lit")
        np.testing.assert_array_equal(got["cube"].reshape(-1, 18), cube, err_msg=f"{bsp.name} {flavour}: cube")
        if built is not None:
            assert lit.any()


@pytest.mark.parametrize("bsp", real_map_params())
def test_real_map_builds_are_deterministic(bsp: Path | None, tmp_path: Path) -> None:
    require_real_maps()
    assert bsp is not None
    for compress in ("none", "zstd"):
        a, b = tmp_path / f"a-{compress}", tmp_path / f"b-{compress}"
        for out in (a, b):
            assert main(["build", str(bsp), "-o", str(out), "--compress", compress, "-q"]) == 0
        files = sorted(p.name for p in a.iterdir())
        assert files == sorted(p.name for p in b.iterdir())
        for name in files:
            assert (a / name).read_bytes() == (b / name).read_bytes(), name
        assert main(["build", str(bsp), "-o", str(a), "--compress", compress, "--check", "-q"]) == 0
