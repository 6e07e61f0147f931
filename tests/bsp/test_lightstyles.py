"""Light styles from the entity lump (leafcube.bsp.lightstyles), table-driven over the server's rules.

Expected values are written out here from Source SDK 2013's ``world.cpp`` (the built-in patterns)
and ``CLight::Spawn`` (``lights.cpp``), never computed by the code under test.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from conftest import SHARED_MAPS, real_map_params, require_real_maps
from designed_maps import ROOMS_BOX, rooms_tree, write_map
from leafcube.bsp import structs as s
from leafcube.bsp.entities import parse_entities
from leafcube.bsp.lightstyles import BUILTIN_PATTERNS, EntityStyle, light_styles
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.worldlights import read_world_lights
from leafcube.testing.testmap import WorldLight, build_map

WORLD = {"classname": "worldspawn"}
SDK_PATTERNS = {
    1: "mmnmmommommnonmmonqnmmo",
    2: "abcdefghijklmnopqrstuvwxyzyxwvutsrqponmlkjihgfedcba",
    3: "mmmmmaaaaammmmmaaaaaabcdefgabcdefg",
    4: "mamamamamama",
    5: "jklmnopqrstuvwxyzyxwvutsrqponmlkj",
    6: "nmonqnmomnmomomno",
    7: "mmmaaaabcdefgmmmmaaaammmaamm",
    8: "mmmaaammmaaammmabcdefaaaammmmabcdefmmmaaaa",
    9: "aaaaaaaazzzzzzzz",
    10: "mmamammmmammamamaaamammma",
    11: "abcdefghijklmnopqrrqponmlkjihgfedcba",
    12: "mmnnmmnnnmmnn",
}


def light(style: str, name: str | None = "lamp", classname: str = "light", **keys: str) -> dict[str, str]:
    entity = {"classname": classname, "style": style, **keys}
    if name is not None:
        entity["targetname"] = name
    return entity


def LS(style: int, pattern: str, on: bool = True, names: tuple[str, ...] = ()) -> EntityStyle:
    return EntityStyle(style, pattern, on, names)


CASES: list[tuple[str, list[dict[str, str]], list[int], list[EntityStyle], list[str]]] = [
    # id, entities, styles used, expected table, words expected in the warnings (one list entry each)
    ("none", [WORLD], [], [], []),
    ("zero-only", [WORLD], [0, 0], [], []),
    (
        "builtins",
        [WORLD],
        [12, 0, 1, 5, 1],
        [LS(1, SDK_PATTERNS[1]), LS(5, SDK_PATTERNS[5]), LS(12, SDK_PATTERNS[12])],
        [],
    ),
    ("named-plain", [WORLD, light("32")], [32], [LS(32, "m", True, ("lamp",))], []),
    ("pattern", [WORLD, light("32", pattern="aaaaaaa")], [32], [LS(32, "aaaaaaa", True, ("lamp",))], []),
    ("starts-off", [WORLD, light("32", spawnflags="1")], [32], [LS(32, "m", False, ("lamp",))], []),
    ("starts-off-other-bits", [WORLD, light("33", spawnflags="3")], [33], [LS(33, "m", False, ("lamp",))], []),
    ("flag-2-is-not-off", [WORLD, light("33", spawnflags="2")], [33], [LS(33, "m", True, ("lamp",))], []),
    ("defaultstyle", [WORLD, light("34", defaultstyle="10")], [34], [LS(34, SDK_PATTERNS[10], True, ("lamp",))], []),
    ("defaultstyle-0", [WORLD, light("34", defaultstyle="0")], [34], [LS(34, "m", True, ("lamp",))], []),
    ("defaultstyle-13", [WORLD, light("34", defaultstyle="13")], [34], [LS(34, "m", True, ("lamp",))], []),
    ("defaultstyle-negative", [WORLD, light("34", defaultstyle="-4")], [34], [LS(34, "m", True, ("lamp",))], []),
    (
        "pattern-beats-defaultstyle",
        [WORLD, light("35", pattern="zyx", defaultstyle="4")],
        [35],
        [LS(35, "zyx", True, ("lamp",))],
        [],
    ),
    (
        "off-keeps-its-pattern",
        [WORLD, light("35", pattern="abc", spawnflags="1")],
        [35],
        [LS(35, "abc", False, ("lamp",))],
        [],
    ),
    (
        "empty-pattern-is-unset",
        [WORLD, light("36", pattern="", defaultstyle="9")],
        [36],
        [LS(36, SDK_PATTERNS[9], True, ("lamp",))],
        [],
    ),
    (
        "shared-style-first-wins",
        [
            WORLD,
            light("40", "a", spawnflags="1", pattern="mno"),
            light("40", "b", classname="light_spot", pattern="zzz"),
            light("40", "a", classname="light_environment"),
            light("41", "c"),
            light("40", "d", classname="light_glspot"),
        ],
        [40, 41],
        [LS(40, "mno", False, ("a", "b", "d")), LS(41, "m", True, ("c",))],
        [],
    ),
    (
        "unnamed-is-inert",
        [WORLD, light("42", None, pattern="zzz", spawnflags="1"), light("42", "later", pattern="bcd")],
        [42, 43],
        [LS(42, "bcd", True, ("later",)), LS(43, "m")],
        [],
    ),
    (
        "not-light-entities",
        [
            WORLD,
            light("44", "dyn", classname="light_dynamic", pattern="aaa"),
            light("44", "door", classname="func_door", pattern="bbb"),
            light("44", "lit", classname="light_spot", pattern="ccc"),
        ],
        [44],
        [LS(44, "ccc", True, ("lit",))],
        [],
    ),
    (
        "styles-13-31-are-m",
        [WORLD, light("20", pattern="aaa"), light("5", pattern="zzz")],
        [13, 20, 31, 5],
        [LS(5, SDK_PATTERNS[5]), LS(13, "m"), LS(20, "m"), LS(31, "m")],
        [],
    ),
    ("switchable-without-entity", [WORLD], [50], [LS(50, "m")], []),
    ("style-63-testing", [WORLD], [63], [LS(63, "a")], []),
    ("style-63-with-entity", [WORLD, light("63", "last")], [63], [LS(63, "m", True, ("last",))], []),
    (
        "atoi",
        [WORLD, light(" 37xyz", spawnflags="1abc", defaultstyle="2.5")],
        [37],
        [LS(37, SDK_PATTERNS[2], False, ("lamp",))],
        [],
    ),
    (
        "upper-case",
        [WORLD, light("38", pattern="AbC")],
        [38],
        [LS(38, "abc", True, ("lamp",))],
        ["38", "'AbC'", "lower-cased"],
    ),
    (
        "bad-characters",
        [WORLD, light("39", pattern="m1m")],
        [39],
        [LS(39, "m", True, ("lamp",))],
        ["39", "'m1m'", "'m'"],
    ),
    ("out-of-range", [WORLD], [64, -3, 1], [LS(1, SDK_PATTERNS[1])], ["-3", "outside 1..63"]),
]


@pytest.mark.parametrize(("entities", "used", "table", "warned"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_rules(entities: list[dict[str, str]], used: list[int], table: list[EntityStyle], warned: list[str]) -> None:
    got, warnings = light_styles(entities, used)
    assert list(got) == table
    if warned:
        assert any(all(word in w for word in warned) for w in warnings), warnings
    else:
        assert warnings == ()
    if any(s < 0 or s > 63 for s in used):
        assert len([w for w in warnings if "outside" in w]) == len([s for s in used if s < 0 or s > 63])


def test_builtin_patterns_match_the_sdk() -> None:
    assert BUILTIN_PATTERNS[0] == "m"
    assert dict(enumerate(BUILTIN_PATTERNS)) == {0: "m", **SDK_PATTERNS}


def test_designed_map(tmp_path: Path) -> None:
    """Entities and lights through a built file: the styles the lights use, from the parsed entity lump."""
    entities = (
        WORLD,
        {"classname": "light", "targetname": "hall", "style": "32", "spawnflags": "1", "origin": "64 128 32"},
        {"classname": "light_spot", "targetname": "desk", "style": "33", "pattern": "abcba", "origin": "-100 100 64"},
    )
    lights = [
        WorldLight(s.EMIT_POINT, (64.0, 128.0, 32.0), (1.0, 1.0, 1.0), style=32),
        WorldLight(s.EMIT_SPOTLIGHT, (-100.0, 100.0, 64.0), (1.0, 1.0, 1.0), style=33),
        WorldLight(s.EMIT_POINT, (100.0, -100.0, 64.0), (1.0, 1.0, 1.0), style=10),
        WorldLight(s.EMIT_POINT, (100.0, -100.0, 64.0), (1.0, 1.0, 1.0)),
    ]
    built = build_map(rooms_tree(multi=True), ROOMS_BOX, entities=entities, lights=lights)
    with BspFile(write_map(tmp_path, built)) as bsp_file:
        parsed = parse_entities(bsp_file.lump_bytes(s.LUMP_ENTITIES))
        used = read_world_lights(bsp_file, s.LUMP_WORLDLIGHTS)["style"].tolist()
    table, warnings = light_styles(parsed, used)
    assert table == (LS(10, SDK_PATTERNS[10]), LS(32, "m", False, ("hall",)), LS(33, "abcba", True, ("desk",)))
    assert warnings == ()


REAL = {
    "ph_hotel_hall_day": (LS(32, "m", False, ("lightning",)),),
    "map_cannals_escape01": (LS(32, "aaaaaaa", True, ("light_olen01",)),),
    "rc_deathmatch1": tuple(LS(n, SDK_PATTERNS[n]) for n in (1, 3, 6, 7)),
}


@pytest.mark.parametrize("path", real_map_params())
def test_real_map(path: Path | None) -> None:
    require_real_maps()
    assert path is not None
    with BspFile(path) as bsp_file:
        entities = parse_entities(bsp_file.lump_bytes(s.LUMP_ENTITIES))
        used = set()
        for lump in (s.LUMP_WORLDLIGHTS, s.LUMP_WORLDLIGHTS_HDR):
            used |= set(read_world_lights(bsp_file, lump)["style"].tolist())
    table, warnings = light_styles(entities, used)
    assert warnings == ()
    assert [t.style for t in table] == sorted(used - {0})
    assert all(t.pattern and set(t.pattern) <= set("abcdefghijklmnopqrstuvwxyz") for t in table)
    assert table == REAL.get(path.stem, table)


def test_real_examples_present() -> None:
    require_real_maps()
    missing = [name for name in REAL if not (SHARED_MAPS / f"{name}.bsp").is_file()]
    assert not missing, f"the style examples are gone from the shared maps: {missing}"
