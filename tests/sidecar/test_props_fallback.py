"""The fallback lighting origin (leafcube.sidecar.props.FALLBACK_RULE): the README's "Static props" numbers
recomputed (each candidate point's distance to the engine's point on the 101 props whose models are public,
how often each lies in a solid leaf on every shared map, and what the rule does with the ones in solid), and
each candidate of the rule on a designed map."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from conftest import ROOT, SHARED_MAPS, SHARED_PROPS, real_map_paths, require_real_maps, require_shared_props
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.structs import STATIC_PROP_V10_72_T
from leafcube.bsp.world import read_world
from leafcube.build import build_in_memory
from leafcube.model.mdl import parse_mdl_header
from leafcube.reference.lookup import lookup
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.flatten import flatten
from leafcube.sidecar.props import (
    FALLBACK_CANDIDATES,
    FALLBACK_HEIGHT,
    FALLBACK_WALK_STEPS,
    ORIGIN_FALLBACK,
    SolidTree,
    flatten_props,
    transform_points,
)
from leafcube.testing.builder import GameLump, static_prop_lump, with_game_lumps, write_bsp
from leafcube.testing.testmap import build_map
from props_maps import BOX, LIGHTS, designed_tree

PROPS = SHARED_PROPS
WITH_MODELS = [
    SHARED_MAPS / "rc_deathmatch1.bsp",
    PROPS / "maps" / "rc_test_triggerfall.bsp",
    PROPS / "maps" / "elc_servers.bsp",
]


def _stats(d: np.ndarray) -> str:
    return f"{np.median(d):.1f} / p90 {np.percentile(d, 90):.1f} / max {np.max(d):.1f} units"


def _readme_section() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return text[text.index("## Static props") :].split("\n## ", 1)[0]


def _candidates(a: SidecarArrays) -> dict[str, np.ndarray]:
    """The rule's first three candidate points of every prop, as the sidecar would store them (float32)."""
    o, angles = a.propOrigins.astype(np.float64), a.propAngles.astype(np.float64)
    up = np.tile([0.0, 0.0, FALLBACK_HEIGHT], (len(o), 1)) * a.propScales.astype(np.float64)[:, None]
    points = {"raised": transform_points(angles, o, up), "origin": o, "lowered": transform_points(angles, o, -up)}
    return {k: v.astype(np.float32) for k, v in points.items()}


def _all_prop_maps() -> list[Path]:
    return [*real_map_paths(), *WITH_MODELS[1:]]


def _require_props_set() -> None:
    require_real_maps()
    require_shared_props(*WITH_MODELS)


def test_the_readme_states_the_measured_fallback_error() -> None:
    _require_props_set()
    dist: dict[str, list[np.ndarray]] = {"raised": [], "origin": [], "lowered": [], "rule": [], "hull": []}
    for path in WITH_MODELS:
        result = build_in_memory(path, game_dir=PROPS)
        a = result.arrays
        assert (a.propInfo[:, 3] == 1).all()  # every lighting origin here is the MDL's illumposition
        engine = a.propLightingOrigins.astype(np.float64)
        for key, points in _candidates(a).items():
            dist[key].append(np.linalg.norm(points - engine, axis=1))
        # The rule as built: without the game folder every prop of these maps is at the fallback.
        bare = build_in_memory(path).arrays
        assert (bare.propInfo[:, 3] == ORIGIN_FALLBACK).all()
        dist["rule"].append(np.linalg.norm(bare.propLightingOrigins.astype(np.float64) - engine, axis=1))
        o, angles = a.propOrigins.astype(np.float64), a.propAngles.astype(np.float64)
        names = result.files.manifest.static_props.models
        models = [parse_mdl_header((PROPS / m.lower()).read_bytes(), where=m) for m in names]
        centre = np.array([(models[m].hull_min + models[m].hull_max) / 2 for m in a.propInfo[:, 0]])
        dist["hull"].append(np.linalg.norm(transform_points(angles, o, centre) - engine, axis=1))
    assert sum(len(d) for d in dist["raised"]) == 101
    solid = {"raised": 0, "origin": 0, "rule": 0}
    moved = {"origin": 0, "lowered": 0, "walk": 0}
    shift: list[np.ndarray] = []
    total = 0
    for path in _all_prop_maps():
        a = build_in_memory(path).arrays
        if len(a.propOrigins) == 0:
            continue
        assert (a.propInfo[:, 3] == ORIGIN_FALLBACK).all()  # no shared map has flag 0x2 or its MDLs packed
        points = _candidates(a)
        got = a.propLightingOrigins
        in_solid = lookup(a, points["raised"]).solid
        solid["raised"] += int(in_solid.sum())
        solid["origin"] += int(lookup(a, points["origin"]).solid.sum())
        solid["rule"] += int(lookup(a, got).solid.sum())
        # The rule keeps every raised point outside solid bit for bit, and moves every one inside.
        assert got[~in_solid].tobytes() == points["raised"][~in_solid].tobytes()
        assert not (got[in_solid] == points["raised"][in_solid]).all(axis=1).any()
        at_origin = (got == points["origin"]).all(axis=1) & in_solid
        at_lowered = (got == points["lowered"]).all(axis=1) & in_solid & ~at_origin
        moved["origin"] += int(at_origin.sum())
        moved["lowered"] += int(at_lowered.sum())
        moved["walk"] += int((in_solid & ~at_origin & ~at_lowered).sum())
        shift.append(np.linalg.norm(got[in_solid].astype(np.float64) - points["raised"][in_solid], axis=1))
        total += len(got)
    section = " ".join(_readme_section().split())
    expected = {
        "raised": f"raised point {_stats(np.concatenate(dist['raised']))}",
        "origin": f"bare origin {_stats(np.concatenate(dist['origin']))}",
        "lowered": f"lowered point {_stats(np.concatenate(dist['lowered']))}",
        "rule": f"the rule's point lies {_stats(np.concatenate(dist['rule']))}",
        "hull": _stats(np.concatenate(dist["hull"])),
        "solid": f"{solid['origin']} bare origins and {solid['raised']} raised points lie in a solid leaf",
        "moved": (
            f"moves those {solid['raised']} ({moved['origin']} to the bare origin, {moved['lowered']} to the "
            f"lowered point, {moved['walk']} by the leaf walk; each moves {_stats(np.concatenate(shift))} from the "
            f"raised point), and {solid['rule']} of its points lie"
        ),
        "total": f"the {total} props of every shared map",
    }
    for key, text in expected.items():
        assert text in section, f"README 'Static props' should say {text!r} ({key})"
    assert f"raised {FALLBACK_HEIGHT:g} units" in section and f"lowered {FALLBACK_HEIGHT:g} units" in section
    assert re.search(r"tests/sidecar/test_props_fallback\.py", section)


def test_the_solid_test_is_the_sidecar_lookups_on_every_shared_map() -> None:
    """The fallback's solid test (on the world's arrays, before the props are added) gives every
    candidate point the solidity the client's lookup of the built sidecar gives it."""
    _require_props_set()
    for path in _all_prop_maps():
        a = build_in_memory(path).arrays
        tree = SolidTree.of(flatten(read_world(path))[0])
        for key, points in _candidates(a).items():
            np.testing.assert_array_equal(
                tree.in_solid(points.astype(np.float64)), lookup(a, points).solid, err_msg=f"{path.name} {key}"
            )


# --- the designed map (props_maps.designed_tree): leaf 1 "high" z >= 128, leaf 2 "room" 0 <= z < 128 (box
# centre (0, 0, 64)), leaf 3 "floor" z < 0 solid; leaf 0 is the solid error leaf ---------------------------
ROLL = (0.0, 0.0, 180.0)  # upside down: the prop's up axis is world -z
# (name, origin, angles, leaf list, expected point, candidate used or None: every candidate in solid)
CASES = [
    ("raised point", (0, 0, -8), (0, 0, 0), [2], (0, 0, 8), "raised"),
    ("bare origin", (0, 0, 8), ROLL, [2], (0, 0, 8), "origin"),
    ("lowered point", (0, 0, -8), ROLL, [2], (0, 0, 8), "lowered"),
    # raised (0, 0, -24), 88 units below the room's centre: the first sample above z = 0 is k = 18.
    ("leaf walk", (0, 0, -40), (0, 0, 0), [2], (0, 0, -24 + 88 * 18 / FALLBACK_WALK_STEPS), "leaf walk"),
    ("leaf walk skips solid leaves", (0, 0, -40), (0, 0, 0), [3, 0, 2], (0, 0, 0.75), "leaf walk"),
    ("leaf walk to the nearest box", (0, 0, -40), (0, 0, 0), [1, 2], (0, 0, 0.75), "leaf walk"),
    ("a leaf past the leaf lump is skipped", (0, 0, -40), (0, 0, 0), [99, 2], (0, 0, 0.75), "leaf walk"),
    ("nothing clear", (0, 0, -40), (0, 0, 0), [3], (0, 0, -24), None),
    ("no leaf list", (0, 0, -40), (0, 0, 0), [], (0, 0, -24), None),
]


def _designed_map(tmp: Path) -> Path:
    props = np.zeros(len(CASES), STATIC_PROP_V10_72_T)
    leaves: list[int] = []
    for i, (_, origin, angles, leaf_list, _, _) in enumerate(CASES):
        props[i]["origin"], props[i]["angles"] = origin, angles
        props[i]["firstLeaf"], props[i]["leafCount"] = len(leaves), len(leaf_list)
        leaves.extend(leaf_list)
    props["fadeMinDist"], props["fadeMaxDist"] = -1, 0
    body = static_prop_lump(["models/absent.mdl"], leaves, props, version=10)
    built = build_map(designed_tree(), BOX, lights=LIGHTS)
    path = tmp / "fallback.bsp"
    path.write_bytes(write_bsp(with_game_lumps(built.lumps, [GameLump("sprp", body, 10)]), version=20))
    return path


def test_each_candidate_of_the_rule_on_a_designed_map(tmp_path: Path) -> None:
    assert FALLBACK_CANDIDATES == ("raised", "origin", "lowered", "leaf walk")
    path = _designed_map(tmp_path)
    with BspFile(path) as bsp:
        flat = flatten_props(bsp, tree=SolidTree.of(flatten(read_world(path))[0]))
    got = flat.arrays["propLightingOrigins"]
    assert (flat.arrays["propInfo"][:, 3] == ORIGIN_FALLBACK).all()
    arrays = build_in_memory(path).arrays
    assert arrays.propLightingOrigins.tobytes() == got.tobytes()
    in_solid = lookup(arrays, got).solid
    stuck = [i for i, case in enumerate(CASES) if case[5] is None]
    for i, (name, _, _, _, want, candidate) in enumerate(CASES):
        np.testing.assert_allclose(got[i], want, rtol=0, atol=1e-4, err_msg=name)
        assert in_solid[i] == (candidate is None), name
    warning = [w for w in flat.warnings if "in a solid leaf" in w]
    assert len(warning) == 1 and f"props {stuck[0]}, {stuck[1]}" in warning[0], flat.warnings
