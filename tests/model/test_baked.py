"""Which props are baked and with which rows (collect_baked): designed pakfiles and model files for
every rule (map flags, flag 0x40, missing files, checksums, vertex counts, damaged files, the VTX
fallback), and the shared maps: itemtest's 138 + 138 files and its 2 props with 0x40, elc_servers
with and without its models, map_cannals_escape01 and multiplayertest01."""

from __future__ import annotations

import io
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED_MAPS, require_real_maps
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.mapflags import MapFlags, read_map_flags
from leafcube.bsp.pakfile import Pakfile, open_pakfile
from leafcube.bsp.staticprops import read_static_props
from leafcube.errors import BspFormatError
from leafcube.model.baked import BakedLighting, Flavour, collect_baked, vhv_name, vtx_paths
from leafcube.model.files import ModelFiles
from leafcube.testing.models import mdl_bytes, vhv_bytes, vtx_bytes

PROPS = SHARED_MAPS.parent / "props"
MODEL = "models/props/crate.mdl"
CHECKSUM = 0x11223344
COUNTS = [(0, 5), (0, 3), (1, 2)]  # (lod, vertices) of the model's strip groups
TREE = [[[[[5], [3]], [[2]]]]]  # the same as a VTX tree: one body part, one model, two LODs


def _vhv(prop: int, checksum: int = CHECKSUM, counts: list[tuple[int, int]] = COUNTS) -> bytes:
    colors = [np.full((n, 4), (prop, k, lod, 255), np.uint8) for k, (lod, n) in enumerate(counts)]
    return vhv_bytes([(lod, c) for (lod, _), c in zip(counts, colors, strict=True)], checksum=checksum)


def _pak(entries: dict[str, bytes]) -> Pakfile:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    return Pakfile.from_bytes(out.getvalue(), where="m.bsp: lump 40 (pakfile)")


def _files(files: dict[str, bytes]) -> Callable[[str], bytes | None]:
    return lambda path: files.get(path)


DX80, DX90 = vtx_paths(MODEL)
MODEL_FILES = {MODEL: mdl_bytes(checksum=CHECKSUM), DX80: vtx_bytes(TREE, checksum=CHECKSUM)}


def _collect(
    entries: dict[str, bytes],
    *,
    flags: list[int] | None = None,
    models: list[int] | None = None,
    map_flags: int = 3,
    flavour: Flavour = "hdr",
    files: dict[str, bytes] | None = MODEL_FILES,
    limit: int = 1 << 20,
) -> BakedLighting:
    flags = flags if flags is not None else [0, 0, 0]
    return collect_baked(
        flags=np.array(flags, np.uint32),
        prop_models=np.array(models if models is not None else [0] * len(flags)),
        models=[MODEL],
        pakfile=_pak(entries),
        map_flags=MapFlags(map_flags, True),
        flavour=flavour,
        read_model_file=None if files is None else _files(files),
        where="m.bsp",
        limit=limit,
    )


def test_all_baked_rows() -> None:
    baked = _collect({vhv_name(i, "hdr"): _vhv(i) for i in range(3)})
    assert baked.props_baked == 3 and baked.baked.tolist() == [True] * 3 and baked.reason is None
    assert baked.prop_baked.tolist() == [[0, 3], [3, 3], [6, 3]] and baked.files == 3
    assert baked.meshes.tolist() == [[0, 0, 5], [0, 5, 3], [1, 8, 2]] * 1 + [[0, 10, 5], [0, 15, 3], [1, 18, 2]] + [
        [0, 20, 5],
        [0, 25, 3],
        [1, 28, 2],
    ]
    assert baked.colors.shape == (30, 4) and baked.colors.dtype == np.uint8
    assert baked.colors[20].tolist() == [2, 0, 0, 255] and baked.colors[28].tolist() == [2, 2, 1, 255]
    assert baked.refused == () and baked.missing == () and baked.warnings == ()
    assert baked.prop_baked.dtype == np.int32 and baked.meshes.dtype == np.int32


def test_deterministic() -> None:
    entries = {vhv_name(i, "hdr"): _vhv(i) for i in (2, 0, 1)}  # zip order differs from prop order
    a, b = _collect(entries), _collect(dict(reversed(list(entries.items()))))
    assert all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("prop_baked", "meshes", "colors"))


# (id, entries, keyword overrides, baked per prop, refused props with reason words, missing, warning words)
Case = tuple[str, dict[str, bytes], dict[str, object], list[bool], dict[int, str], list[int], list[str]]
HDR = {vhv_name(i, "hdr"): _vhv(i) for i in range(3)}
CASES: list[Case] = [
    ("ldr-uses-sp_N", {**HDR, "sp_1.vhv": _vhv(1)}, {"flavour": "ldr"}, [False, True, False], {}, [0, 2], []),
    ("flags-lack-hdr", HDR, {"map_flags": 1}, [False] * 3, {}, [], []),
    ("flag-0x40", HDR, {"flags": [0, 0x40, 0xC0]}, [True, False, False], {}, [], ["2 props with flag 0x40"]),
    ("missing-file", {"sp_hdr_0.vhv": _vhv(0)}, {}, [True, False, False], {}, [1, 2], []),
    ("case-insensitive", {"SP_HDR_0.VHV": _vhv(0)}, {"flags": [0]}, [True], {}, [], []),
    (
        "checksum",
        {**HDR, "sp_hdr_1.vhv": _vhv(1, checksum=0x55555555)},
        {},
        [True, False, True],
        {1: "checksum 55555555, the MDL's is 11223344 (baked for another build of the model)"},
        [],
        [],
    ),
    (
        "vertex-count",
        {**HDR, "sp_hdr_2.vhv": _vhv(2, counts=[(0, 5), (0, 4), (1, 2)])},
        {},
        [True, True, False],
        {2: "vertex counts differ from models/props/crate.dx80.vtx: mesh 1 has 4 vertices"},
        [],
        [],
    ),
    (
        "mesh-count",
        {**HDR, "sp_hdr_0.vhv": _vhv(0, counts=[(0, 5), (0, 3)])},
        {},
        [False, True, True],
        {0: "2 meshes, the VTX has 3 strip groups"},
        [],
        [],
    ),
    (
        "damaged-vhv",
        {**HDR, "sp_hdr_1.vhv": _vhv(1)[:100]},
        {},
        [True, False, True],
        {1: "entry 'sp_hdr_1.vhv': numMeshes 3 needs 124 bytes of headers, the file holds 100"},
        [],
        [],
    ),
    ("over-limit", HDR, {"limit": 1000}, [False] * 3, {0: "over the 1000-byte limit", 1: "", 2: ""}, [], []),
    (
        "no-mdl",
        HDR,
        {"files": {DX80: vtx_bytes(TREE, checksum=CHECKSUM)}},
        [True] * 3,
        {},
        [],
        ["checksums of 3 sp_hdr_N.vhv files not checked: no readable MDL for 1 model (first: models/props/crate.mdl"],
    ),
    (
        "no-files-given",
        HDR,
        {"files": None},
        [True] * 3,
        {},
        [],
        ["(no model files given)", "vertex counts of 3 sp_hdr_N.vhv files not checked"],
    ),
    (
        "dx90-fallback",
        {**HDR, "sp_hdr_2.vhv": _vhv(2, counts=[(0, 5), (0, 4), (1, 2)])},
        {"files": {MODEL: mdl_bytes(checksum=CHECKSUM), DX90: vtx_bytes(TREE, checksum=CHECKSUM)}},
        [True, True, False],
        {2: "vertex counts differ from models/props/crate.dx90.vtx"},
        [],
        ["no readable models/props/crate.dx80.vtx (what VRAD lays the colours out by): vertex counts checked against"],
    ),
    (
        "vtx-of-another-build",
        {**HDR, "sp_hdr_2.vhv": _vhv(2, counts=[(0, 1)])},
        {"files": {MODEL: mdl_bytes(checksum=CHECKSUM), DX80: vtx_bytes(TREE, checksum=0x99)}},
        [True] * 3,
        {},
        [],
        ["crate.dx80.vtx has checksum 00000099, not 11223344: vertex counts not checked (props 0-2)"],
    ),
    (
        "damaged-mdl",
        HDR,
        {"files": {**MODEL_FILES, MODEL: b"IDSTjunk"}},
        [True] * 3,
        {},
        [],
        ["models/props/crate.mdl: MDL unreadable, checksums not checked", "checksums of 3"],
    ),
    (
        "damaged-vtx",
        HDR,
        {"files": {**MODEL_FILES, DX80: b"\x07\0\0\0"}},
        [True] * 3,
        {},
        [],
        ["VTX unreadable: models/props/crate.dx80.vtx: expected a 36-byte VTX header"],
    ),
    (
        "model-index-out-of-range",
        HDR,
        {"models": [0, 5, 0]},
        [True] * 3,
        {},
        [],
        ["model index 5 outside the 1-entry dictionary: nothing checked (props 1)"],
    ),
    (
        "orphan-file",
        {**HDR, "sp_hdr_7.vhv": _vhv(7)},
        {},
        [True] * 3,
        {},
        [],
        ["1 sp_hdr_N.vhv files name props past the 3 of the sprp lump (first: sp_hdr_7.vhv); ignored"],
    ),
    (
        "no-meshes",
        {**HDR, "sp_hdr_0.vhv": _vhv(0, counts=[])},
        {"files": None},
        [False, True, True],
        {0: "the file holds no meshes"},
        [],
        ["(no model files given)"],
    ),
    ("leading-zero-is-not-vrads", {"sp_hdr_01.vhv": _vhv(1)}, {}, [False] * 3, {}, [0, 1, 2], []),
]


@pytest.mark.parametrize(
    ("entries", "overrides", "baked", "refused", "missing", "warnings"),
    [c[1:] for c in CASES],
    ids=[c[0] for c in CASES],
)
def test_rules(
    entries: dict[str, bytes],
    overrides: dict[str, object],
    baked: list[bool],
    refused: dict[int, str],
    missing: list[int],
    warnings: list[str],
) -> None:
    result = _collect(entries, **overrides)  # type: ignore[arg-type]
    assert result.baked.tolist() == baked
    assert {r.prop: r.file for r in result.refused} == {p: vhv_name(p, result.flavour) for p in refused}
    for r in result.refused:
        assert refused[r.prop] in r.reason
    assert list(result.missing) == missing
    for words in warnings:
        assert any(words in w for w in result.warnings), (words, result.warnings)
    if not warnings:
        assert result.warnings == ()
    # rows are consistent: each baked prop's meshes and colours, back to back in prop order
    rows = result.prop_baked[result.baked]
    assert rows[:, 0].tolist() == np.concatenate([[0], np.cumsum(rows[:, 1])[:-1]]).tolist() if len(rows) else True
    assert result.meshes[:, 2].sum() == len(result.colors)
    assert (result.reason is None) == any(baked)


def test_reasons_when_none_is_baked() -> None:
    assert _collect(HDR, map_flags=1).reason == (
        "map flags 0x1 (lump 59) lack 0x2: VRAD did not bake HDR static prop lighting; "
        "the 3 sp_hdr_N.vhv files in the pakfile are ignored"
    )
    assert _collect({}, flags=[]).reason == "the map has no static props"
    assert (
        _collect({}).reason
        == "none of the 3 props without flag 0x40 has a usable sp_hdr_N.vhv file (3 missing, 0 refused)"
    )


def test_read_error_is_a_warning() -> None:
    def failing(path: str) -> bytes | None:
        raise BspFormatError(f"{path}: 99 bytes, over the 1-byte limit; not read")

    result = collect_baked(
        flags=[0],
        prop_models=[0],
        models=[MODEL],
        pakfile=_pak({"sp_hdr_0.vhv": _vhv(0)}),
        map_flags=MapFlags(2, True),
        flavour="hdr",
        read_model_file=failing,
    )
    assert result.baked.tolist() == [True]
    assert any("models/props/crate.mdl not read: models/props/crate.mdl: 99 bytes" in w for w in result.warnings)


def test_model_files_are_read_once_per_model() -> None:
    reads: list[str] = []

    def counting(path: str) -> bytes | None:
        reads.append(path)
        return MODEL_FILES.get(path)

    collect_baked(
        flags=[0] * 3,
        prop_models=[0] * 3,
        models=[MODEL],
        pakfile=_pak(HDR),
        map_flags=MapFlags(2, True),
        flavour="hdr",
        read_model_file=counting,
    )
    assert reads == [MODEL, DX80]


@pytest.mark.parametrize(
    ("model", "dx80", "dx90"),
    [
        ("models/a/b.mdl", "models/a/b.dx80.vtx", "models/a/b.dx90.vtx"),
        ("models/a.b/c", "models/a.b/c.dx80.vtx", "models/a.b/c.dx90.vtx"),
        ("Models\\X.MDL", "Models\\X.dx80.vtx", "Models\\X.dx90.vtx"),
    ],
)
def test_vtx_paths(model: str, dx80: str, dx90: str) -> None:
    assert vtx_paths(model) == (dx80, dx90)


# --------------------------------------------------------------------------------------------
# Real maps


def _real(path: Path, flavour: Flavour, game_dir: Path | None = None) -> tuple[BakedLighting, np.ndarray]:
    require_real_maps()
    if not path.is_file():
        pytest.fail(f"{path} is missing from the shared test data", pytrace=False)
    with BspFile(path) as bsp:
        props = read_static_props(bsp)
        pak = open_pakfile(bsp)
        files = ModelFiles(pak, game_dir)
        baked = collect_baked(
            flags=props.flags,
            prop_models=props.props["propType"],
            models=props.models,
            pakfile=pak,
            map_flags=read_map_flags(bsp),
            flavour=flavour,
            read_model_file=files.read,
            where=bsp.name,
        )
    return baked, props.flags


REAL: list[tuple[str, Flavour, bool, int, int, int, int, int]] = [
    # map under ../shared, flavour, with ../shared/props as the game folder, props, baked, refused, Q, V
    ("maps/itemtest.bsp", "hdr", False, 140, 138, 0, 194, 115772),
    ("maps/itemtest.bsp", "ldr", False, 140, 138, 0, 194, 115772),
    ("maps/map_cannals_escape01.bsp", "hdr", False, 31, 27, 0, 38, 40934),
    ("maps/map_cannals_escape01.bsp", "ldr", False, 31, 0, 0, 0, 0),
    ("maps/multiplayertest01.bsp", "hdr", False, 10, 10, 0, 10, 2640),
    ("props/maps/elc_servers.bsp", "hdr", False, 27, 27, 0, 51, 47826),
    ("props/maps/elc_servers.bsp", "hdr", True, 27, 3, 24, 3, 1002),
    ("props/maps/elc_servers.bsp", "ldr", True, 27, 0, 0, 0, 0),
    ("maps/rc_deathmatch1.bsp", "ldr", True, 33, 0, 0, 0, 0),
]


@pytest.mark.parametrize(
    ("name", "flavour", "game", "props", "baked", "refused", "q", "v"),
    REAL,
    ids=[f"{Path(r[0]).stem}-{r[1]}{'-game' if r[2] else ''}" for r in REAL],
)
def test_real_maps(
    name: str, flavour: Flavour, game: bool, props: int, baked: int, refused: int, q: int, v: int
) -> None:
    result, flags = _real(SHARED_MAPS.parent / name, flavour, PROPS if game else None)
    assert len(result.prop_baked) == props and result.props_baked == baked and len(result.refused) == refused
    assert (len(result.meshes), len(result.colors)) == (q, v) and result.missing == ()
    # every prop without 0x40 is baked or refused, when the map flags say this flavour was baked
    if baked or refused:
        without = (flags & 0x40) == 0
        assert np.count_nonzero(without) == baked + refused
        assert not np.any(result.baked & ~without)
    else:
        assert result.reason is not None and "lack" in result.reason


def test_itemtest_props_with_0x40() -> None:
    result, flags = _real(SHARED_MAPS / "itemtest.bsp", "hdr")
    no_vertex = np.flatnonzero(flags & 0x40).tolist()
    assert len(no_vertex) == 2 and flags[no_vertex].tolist() == [0xC0, 0xC0]
    assert not result.baked[no_vertex].any() and result.baked.sum() == 138


def test_elc_servers_with_its_models() -> None:
    """The 24 cabinet files were baked for another build of the cabinets (other checksums, and in each
    one mesh of another vertex count than the shipped .dx80.vtx); the 3 cable files match."""
    result, _ = _real(PROPS / "maps" / "elc_servers.bsp", "hdr", PROPS)
    assert np.flatnonzero(result.baked).tolist() == [24, 25, 26]
    assert sorted(r.prop for r in result.refused) == list(range(24))
    for r in result.refused:
        assert "(baked for another build of the model)" in r.reason and "vertex counts differ from" in r.reason
        assert r.reason.count("vertices (LOD 0)") == 1  # one mesh of the two differs
    assert result.meshes.tolist() == [[0, 0, 475], [0, 475, 133], [0, 608, 394]]
    assert result.warnings == ()


def test_unlit_sidecar_and_no_pakfile() -> None:
    unlit = collect_baked(
        flags=[0, 0], prop_models=[0, 0], models=[MODEL], pakfile=_pak(HDR), map_flags=MapFlags(3, True), flavour=None
    )
    assert unlit.flavour is None and unlit.props_baked == 0 and unlit.prop_baked.shape == (2, 2)
    assert unlit.reason == "the sidecar has no lighting flavour (an unlit map): nothing is baked"
    none = collect_baked(
        flags=[0], prop_models=[0], models=[MODEL], pakfile=None, map_flags=MapFlags(3, True), flavour="hdr"
    )
    assert none.missing == (0,) and none.files == 0 and none.props_baked == 0
