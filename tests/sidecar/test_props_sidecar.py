"""Format 1.2's static props in the sidecar (leafcube.sidecar.props): every shared map's records as a
separate np.frombuffer reading of the file gives them, lighting origins in the engine's order on real
and designed maps, the manifest's staticProps and lightingOrigins, and what a map without readable
props or models still builds."""

from __future__ import annotations

import io
import json
import lzma
import math
import struct
import subprocess
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import IN_CI, ROOT, SHARED_MAPS, SHARED_PROPS, real_map_paths, require_real_maps, require_shared_props
from designed_maps import build_rooms, write_map
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.world import read_world
from leafcube.build import build, build_in_memory
from leafcube.reference.lookup import lookup
from leafcube.sidecar.flatten import flatten
from leafcube.sidecar.format import FORMAT
from leafcube.sidecar.manifest import Manifest
from leafcube.sidecar.props import FALLBACK_HEIGHT, FALLBACK_RULE, SolidTree, flatten_props
from leafcube.sidecar.read import read_sidecar
from leafcube.testing.builder import GameLump, Lump, entities_text, static_prop_lump, with_game_lumps, write_bsp
from leafcube.testing.models import mdl_bytes

PROPS = SHARED_PROPS
GAME_DIR_MAPS = {"rc_deathmatch1", "rc_test_triggerfall", "elc_servers"}  # 100% covered by PROPS/models
LUMP_ENTITIES, LUMP_GAME_LUMP, LUMP_PAKFILE = 0, 35, 40

# --- a separate reading of the sprp lump: np.frombuffer at the reference's offsets -----------------------

# (version, record size) -> offset of the flags and their width (source-static-props.md: the byte at 31,
# except the layouts that hold the real flags in the uint32 at 64), and the uniformScale's offset.
FLAGS_U32 = {(7, 72), (10, 72)}
SCALE_AT = {(11, 80): 76, (12, 80): 76}


def _i32(data: bytes, offset: int, big: bool) -> int:
    return int(np.frombuffer(data, dtype=">i4" if big else "<i4", count=1, offset=offset)[0])


def frombuffer_props(path: Path) -> dict[str, Any] | None:
    """The static props of ``path`` read here alone (PC and Xbox 360 byte orders, LZMA game lumps)."""
    data = path.read_bytes()
    big = data[:4] == b"PSBV"
    bsp_version = _i32(data, 4, big)
    l4d2 = bsp_version == 21 and _i32(data, 8, big) == 0  # lump_t as version, fileofs, filelen, fourCC
    entry = 8 + 16 * LUMP_GAME_LUMP + (4 if l4d2 else 0)
    lump_ofs, lump_len = _i32(data, entry, big), _i32(data, entry + 4, big)
    if lump_len == 0:
        return None
    count = _i32(data, lump_ofs, big)
    rows = np.frombuffer(data, dtype=np.uint8, count=16 * count, offset=lump_ofs + 4).reshape(count, 16)
    ids = [bytes(r[:4]) for r in rows]
    sprp = b"sprp" if big else b"prps"
    if sprp not in ids:
        return None
    i = ids.index(sprp)
    u16 = ">u2" if big else "<u2"
    flags, version = (int(v) for v in np.frombuffer(rows[i, 4:8].tobytes(), dtype=u16))
    ofs, length = _i32(rows[i].tobytes(), 8, big), _i32(rows[i].tobytes(), 12, big)
    base = lump_ofs if big else 0
    if flags & 1:
        blob = data[base + ofs : base + _i32(rows[i + 1].tobytes(), 8, big)]
        actual, packed = struct.unpack_from("<II", blob, 4)
        body = lzma.LZMADecompressor(lzma.FORMAT_ALONE).decompress(
            blob[12:17] + struct.pack("<Q", actual) + blob[17 : 17 + packed], max_length=actual
        )
    else:
        body = data[base + ofs : base + ofs + length]
    pos = 0
    n_dict = _i32(body, pos, big)
    names = [body[pos + 4 + 128 * k : pos + 4 + 128 * (k + 1)].split(b"\0", 1)[0].decode() for k in range(n_dict)]
    pos += 4 + 128 * n_dict
    n_leaf = _i32(body, pos, big)
    pos += 4 + n_leaf * (4 if version >= 12 else 2)
    n_prop = _i32(body, pos, big)
    pos += 4
    if n_prop == 0:
        return {"version": version, "models": names, "count": 0}
    size = (len(body) - pos) // n_prop
    rec = np.frombuffer(body, dtype=np.uint8, count=n_prop * size, offset=pos).reshape(n_prop, size)
    e = ">" if big else "<"

    def field(offset: int, dtype: str, n: int = 1) -> np.ndarray:
        width = np.dtype(dtype).itemsize * n
        out = np.frombuffer(np.ascontiguousarray(rec[:, offset : offset + width]).tobytes(), dtype=e + dtype)
        return out.reshape(n_prop, n) if n > 1 else out

    pair = (version, size)
    return {
        "version": version,
        "size": size,
        "models": names,
        "count": n_prop,
        "origin": field(0, "f4", 3),
        "angles": field(12, "f4", 3),
        "propType": field(24, "u2"),
        "flags": field(64, "u4") if pair in FLAGS_U32 else rec[:, 31].astype(np.uint32),
        "skin": field(32, "i4"),
        "fades": np.stack([field(36, "f4"), field(40, "f4")], axis=1),
        "lightingOrigin": field(44, "f4", 3),
        "scale": field(SCALE_AT[pair], "f4") if pair in SCALE_AT else np.ones(n_prop, dtype=np.float32),
    }


def source_rotation(angles: np.ndarray) -> np.ndarray:
    """Source's AngleMatrix written another way: Rz(yaw) @ Ry(pitch) @ Rx(roll), one prop at a time."""
    out = []
    for pitch, yaw, roll in np.radians(np.asarray(angles, dtype=np.float64)):
        cz, sz = math.cos(yaw), math.sin(yaw)
        cy, sy = math.cos(pitch), math.sin(pitch)
        cx, sx = math.cos(roll), math.sin(roll)
        rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
        ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
        out.append(rz @ ry @ rx)
    return np.array(out).reshape(-1, 3, 3)


def mdl_illum(path: Path) -> np.ndarray:
    return np.frombuffer(path.read_bytes(), dtype="<f4", count=3, offset=92).astype(np.float64)


def _shared_maps() -> list[Any]:
    paths = real_map_paths() + (sorted((PROPS / "maps").glob("*.bsp")) if (PROPS / "maps").is_dir() else [])
    return [pytest.param(p, id=p.stem) for p in paths] or [pytest.param(None, id="no-real-maps")]


@pytest.mark.parametrize("path", _shared_maps())
def test_every_shared_map_equals_a_frombuffer_reading(path: Path | None) -> None:
    require_real_maps()
    assert path is not None
    game_dir = PROPS if path.stem in GAME_DIR_MAPS and PROPS.is_dir() else None
    result = build_in_memory(path, game_dir=game_dir)
    a, manifest = result.arrays, json.loads(result.files.manifest_bytes)
    sp = manifest["staticProps"]
    want = frombuffer_props(path)
    if want is None:
        assert a.counts["R"] == 0 and sp["lumpVersion"] is None and sp["reason"] == "the map has no sprp game lump"
        return
    assert sp["lumpVersion"] == want["version"] and sp["models"] == want["models"]
    assert manifest["counts"]["staticProps"] == want["count"] == len(a.propOrigins)
    if want["count"] == 0:
        assert sp["reason"] is None and sp["lightingOriginSources"] == {"stored": 0, "illumposition": 0, "fallback": 0}
        return
    assert sp["recordSize"] == want["size"] and sp["reason"] is None
    # Bit for bit (NaNs and all) where the sidecar stores the field as the BSP does.
    for name, got in (
        ("origin", a.propOrigins),
        ("angles", a.propAngles),
        ("fades", a.propFades),
        ("scale", a.propScales),
    ):
        assert got.dtype == np.float32 and got.tobytes() == want[name].astype("<f4").tobytes(), name
    np.testing.assert_array_equal(a.propInfo[:, 0], want["propType"])
    np.testing.assert_array_equal(a.propInfo[:, 1], want["skin"])
    np.testing.assert_array_equal(a.propInfo[:, 2].view(np.uint32), want["flags"])
    # Lighting origins: the stored one with 0x2 (none of the shared maps has it), else illumposition through
    # the prop's rotation where the models are at hand, else the fallback.
    flag2 = (want["flags"] & 2) != 0
    assert not flag2.any()
    rotation = source_rotation(want["angles"])
    origin = want["origin"].astype(np.float64)
    if game_dir is not None:
        illum = np.array([mdl_illum(game_dir / want["models"][m].lower()) for m in want["propType"]])
        expected = np.einsum("rij,rj->ri", rotation, illum) + origin
        np.testing.assert_array_equal(a.propInfo[:, 3], 1)
        assert sp["lightingOriginSources"] == {"stored": 0, "illumposition": want["count"], "fallback": 0}
        assert [f["foundIn"] for f in sp["modelFiles"]] == ["gameDir"] * len(want["models"])
    else:
        expected = rotation[:, :, 2] * FALLBACK_HEIGHT + origin  # the prop's up axis, FALLBACK_HEIGHT units
        # A raised point in a solid leaf is moved out of it (the rule's later candidates are checked in
        # tests/sidecar/test_props_fallback.py); here: those props moved, the others did not, and none is in solid.
        moved = lookup(a, expected.astype(np.float32)).solid
        assert not lookup(a, a.propLightingOrigins).solid.any(), "a fallback point lies in a solid leaf"
        expected[moved] = a.propLightingOrigins[moved]
        np.testing.assert_array_equal(a.propInfo[:, 3], 2)
        assert sp["lightingOriginSources"]["fallback"] == want["count"]
        assert any("lit at the fallback point" in w for w in result.warnings)
    np.testing.assert_allclose(a.propLightingOrigins, expected, rtol=0, atol=2e-3)
    assert sp["fallback"] == FALLBACK_RULE


def test_the_props_test_set_is_present() -> None:
    require_real_maps()
    require_shared_props(PROPS / "maps")
    assert {p.stem for p in (PROPS / "maps").glob("*.bsp")} == {"rc_test_triggerfall", "elc_servers"}
    assert (SHARED_MAPS / "rc_deathmatch1.bsp").is_file()


def test_a_rotated_real_prop_by_hand() -> None:
    """rc_test_triggerfall prop 39: deflector2.mdl at (687.756, -445.169, 56.25), yaw 90. With yaw 90 the
    model's +x (forward) is world +y and its +y (left) is world -x, so the illumposition
    (-0.14654541, -19.39315033, 8.62790012) lands at (687.756 + 19.39315033, -445.169 - 0.14654541, 56.25 +
    8.62790012)."""
    require_real_maps()
    path = PROPS / "maps" / "rc_test_triggerfall.bsp"
    if not path.is_file():
        pytest.fail(f"{path} missing") if IN_CI else pytest.skip(f"{path} missing")
    a = build_in_memory(path, game_dir=PROPS).arrays
    assert a.propAngles[39].tolist() == [0.0, 90.0, 0.0] and a.propInfo[39, 3] == 1
    np.testing.assert_allclose(
        a.propLightingOrigins[39], [687.756 + 19.39315033, -445.169 - 0.14654541, 56.25 + 8.62790012], atol=1e-3
    )


# --- designed maps ----------------------------------------------------------------------------------------

V10 = np.dtype(
    {
        "names": ["origin", "angles", "propType", "skin", "fadeMin", "fadeMax", "lightingOrigin", "flags"],
        "formats": [("<f4", 3), ("<f4", 3), "<u2", "<i4", "<f4", "<f4", ("<f4", 3), "<u4"],
        "offsets": [0, 12, 24, 32, 36, 40, 44, 64],
        "itemsize": 72,
    }
)  # the 10/72 layout (TF2, SDK 2013) at the reference's offsets: flags in the uint32 at 64
GARBAGE = (1.9e34, float("nan"), -3.0e38)  # what vbsp leaves in lightingOrigin without 0x2


def _records(rows: list[dict[str, Any]]) -> np.ndarray:
    out = np.zeros(len(rows), dtype=V10)
    for i, row in enumerate(rows):
        out[i]["lightingOrigin"] = GARBAGE
        out[i]["fadeMin"], out[i]["fadeMax"] = 100.0, 900.0
        for key, value in row.items():
            out[i][key] = value
    return out


def _zip(entries: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as z:
        for name, data in sorted(entries.items()):
            z.writestr(zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0)), data)
    return buffer.getvalue()


def designed_props_map(
    tmp_path: Path,
    rows: list[dict[str, Any]],
    *,
    models: list[str],
    pak: dict[str, bytes] | None = None,
    entities: list[dict[str, str]] | None = None,
    compress: bool = False,
    sprp: bytes | None = None,
    version: int = 10,
    name: str = "props.bsp",
) -> Path:
    """The rooms map with an sprp game lump of ``rows`` (10/72 records), a pakfile and entities."""
    lumps: dict[int, Lump | bytes] = dict(build_rooms("indexed").lumps)
    if entities is not None:
        lumps[LUMP_ENTITIES] = Lump(entities_text([{"classname": "worldspawn"}, *entities]))
    if pak:
        lumps[LUMP_PAKFILE] = Lump(_zip(pak))
    body = sprp if sprp is not None else static_prop_lump(models, [1, 2], _records(rows), version=version)
    games = [GameLump("sprp", body, version, compress=compress)]
    return write_map(tmp_path, write_bsp(with_game_lumps(lumps, games)), name)


BOX = "models/designed/box.mdl"
BOX_ILLUM = (10.0, 20.0, 30.0)


def test_flag_0x2_uses_the_stored_origin_and_garbage_is_never_read(tmp_path: Path) -> None:
    rows = [
        {"origin": (0, 0, 8), "flags": 0x2, "lightingOrigin": (-50.5, 60.25, 70.0)},  # info_lighting resolved
        {"origin": (0, 0, 8)},  # no 0x2: the garbage lightingOrigin is ignored
        {"origin": (0, 0, 8), "flags": 0x2 | 0x40, "lightingOrigin": (1.0, 2.0, 3.0)},  # 0x40 does not matter
        {"origin": (5, 6, 7), "flags": 0x2, "lightingOrigin": GARBAGE},  # 0x2 with a NaN: not used, warned
    ]
    path = designed_props_map(tmp_path, rows, models=[BOX], pak={BOX: mdl_bytes(illum=BOX_ILLUM)})
    result = build_in_memory(path)
    a = result.arrays
    assert a.propInfo[:, 3].tolist() == [0, 1, 0, 1]
    assert a.propLightingOrigins.tolist() == [[-50.5, 60.25, 70.0], [10, 20, 38], [1, 2, 3], [15, 26, 37]]
    assert a.propInfo[:, 2].tolist() == [0x2, 0, 0x42, 0x2]
    assert a.propFades.tolist() == [[100, 900]] * 4 and a.propScales.tolist() == [1] * 4
    assert [w for w in result.warnings if "prop 3 is flagged 0x2" in w and "NaN or infinite" in w]
    sp = json.loads(result.files.manifest_bytes)["staticProps"]
    assert sp["lightingOriginSources"] == {"stored": 2, "illumposition": 2, "fallback": 0}
    assert sp["modelFiles"] == [{"foundIn": "pakfile", "illumPosition": list(BOX_ILLUM), "problem": None}]


# Hand-computed: AngleMatrix's columns are forward, left, up. illumposition (10, 20, 30) at origin (100, 200, 300):
HAND = [
    ((0, 0, 0), (110, 220, 330)),
    ((0, 90, 0), (100 - 20, 200 + 10, 330)),  # yaw 90: forward = +y, left = -x
    ((90, 0, 0), (100 + 30, 220, 300 - 10)),  # pitch 90 (nose down): forward = -z, up = +x
    ((0, 0, 90), (110, 200 - 30, 300 + 20)),  # roll 90: left = +z, up = -y
    ((0, 180, 0), (90, 180, 330)),
    ((0, -90, 0), (100 + 20, 200 - 10, 330)),
]


def test_illumposition_through_the_props_angles_by_hand(tmp_path: Path) -> None:
    rows = [{"origin": (100, 200, 300), "angles": angles} for angles, _ in HAND]
    path = designed_props_map(tmp_path, rows, models=[BOX], pak={BOX: mdl_bytes(illum=BOX_ILLUM)})
    a = build_in_memory(path).arrays
    np.testing.assert_allclose(a.propLightingOrigins, [want for _, want in HAND], rtol=0, atol=1e-4)
    assert a.propLightingOrigins.dtype == np.float32 and a.propInfo[:, 3].tolist() == [1] * len(HAND)


def test_uniform_scale_scales_the_illumposition(tmp_path: Path) -> None:
    dtype = np.dtype(
        {"names": ["origin", "angles", "propType", "uniformScale"], "formats": [("<f4", 3), ("<f4", 3), "<u2", "<f4"],
         "offsets": [0, 12, 24, 76], "itemsize": 80}
    )  # fmt: skip
    records = np.zeros(2, dtype=dtype)
    records["origin"] = (0, 0, 0)
    records["uniformScale"] = (2.0, 0.5)
    body = static_prop_lump([BOX], [], records, version=12)  # 12/80 reads in any BSP version
    path = designed_props_map(tmp_path, [], models=[BOX], pak={BOX: mdl_bytes(illum=BOX_ILLUM)}, sprp=body, version=12)
    a = build_in_memory(path).arrays
    assert a.propScales.tolist() == [2.0, 0.5]
    assert a.propLightingOrigins.tolist() == [[20, 40, 60], [5, 10, 15]]


def test_v13_three_scales_apply_to_the_lighting_origin(tmp_path: Path) -> None:
    dtype = np.dtype(
        {"names": ["origin", "propType", "scale"], "formats": [("<f4", 3), "<u2", ("<f4", 3)],
         "offsets": [0, 24, 76], "itemsize": 88}
    )  # fmt: skip
    records = np.zeros(2, dtype=dtype)
    records["scale"] = [(2.0, 2.0, 2.0), (1.0, 2.0, 3.0)]
    body = static_prop_lump([BOX], [], records, version=13)
    pak = {BOX: mdl_bytes(illum=BOX_ILLUM)}
    result = build_in_memory(designed_props_map(tmp_path, [], models=[BOX], pak=pak, sprp=body, version=13))
    assert result.arrays.propScales.tolist() == [2.0, 1.0]
    assert result.arrays.propLightingOrigins.tolist() == [[20, 40, 60], [10, 40, 90]]
    assert [w for w in result.warnings if "prop 1 is scaled unevenly" in w]


@pytest.mark.parametrize(
    ("mdl", "words"),
    [
        (mdl_bytes(magic=b"IDSQ"), "expected the magic b'IDST', found b'IDSQ'"),
        (mdl_bytes(truncate=300), "expected a studiohdr_t of 408 bytes, the file has 300 bytes"),
        (mdl_bytes(length=4096), "studiohdr_t.length says 4096 bytes, the file has 408"),
        (mdl_bytes(version=31), "expected MDL version 44..49, found 31"),
    ],
    ids=["magic", "short", "lying-length", "version"],
)
def test_a_hostile_mdl_is_a_warning_naming_the_props_and_a_fallback(tmp_path: Path, mdl: bytes, words: str) -> None:
    good = "models/designed/good.mdl"
    rows = [{"origin": (0, 0, 8), "propType": 0}, {"origin": (1, 2, 3), "propType": 1}, {"origin": (4, 5, 6)}]
    path = designed_props_map(tmp_path, rows, models=[BOX, good], pak={BOX: mdl, good: mdl_bytes(illum=(0, 0, 1))})
    result = build_in_memory(path)
    a = result.arrays
    assert a.propInfo[:, 3].tolist() == [2, 1, 2]
    # No header: the origin raised FALLBACK_HEIGHT along the prop's up axis (angles 0 here).
    assert a.propLightingOrigins.tolist() == [[0, 0, 8 + FALLBACK_HEIGHT], [1, 2, 4], [4, 5, 6 + FALLBACK_HEIGHT]]
    warning = [w for w in result.warnings if "props 0, 2 are lit at the fallback point" in w]
    assert len(warning) == 1 and BOX in warning[0] and words in warning[0] and "lump 40" in warning[0]
    sp = json.loads(result.files.manifest_bytes)["staticProps"]
    assert sp["modelFiles"][0]["foundIn"] is None and words in sp["modelFiles"][0]["problem"]
    assert sp["lightingOriginSources"] == {"stored": 0, "illumposition": 1, "fallback": 2}


def test_an_attachment_relative_illumposition_falls_back_to_the_hull_centre(tmp_path: Path) -> None:
    mdl = mdl_bytes(illum=(99, 99, 99), hull_min=(-10, -20, 0), hull_max=(30, 20, 50), attachment=1)
    rows = [{"origin": (100, 200, 300), "angles": (0, 90, 0)}]
    result = build_in_memory(designed_props_map(tmp_path, rows, models=[BOX], pak={BOX: mdl}))
    a = result.arrays
    assert a.propInfo[0, 3] == 2
    np.testing.assert_allclose(a.propLightingOrigins[0], [100, 200 + 10, 300 + 25], atol=1e-4)  # centre (10, 0, 25)
    sp = json.loads(result.files.manifest_bytes)["staticProps"]
    assert "attachment 0" in sp["modelFiles"][0]["problem"] and sp["modelFiles"][0]["foundIn"] == "pakfile"
    assert any("prop 0 is lit at the fallback point" in w and "attachment" in w for w in result.warnings)


def test_the_pakfile_comes_before_the_game_dir(tmp_path: Path) -> None:
    game = tmp_path / "game"
    (game / "Models" / "Designed").mkdir(parents=True)
    (game / "Models" / "Designed" / "BOX.MDL").write_bytes(mdl_bytes(illum=(0, 0, 1)))
    (game / "Models" / "Designed" / "other.mdl").write_bytes(mdl_bytes(illum=(0, 0, 2)))
    rows = [{"origin": (0, 0, 0), "propType": 0}, {"origin": (0, 0, 0), "propType": 1}]
    path = designed_props_map(
        tmp_path, rows, models=[BOX, "models\\designed\\OTHER.mdl"], pak={BOX: mdl_bytes(illum=(0, 0, 3))}
    )
    result = build_in_memory(path, game_dir=game)
    assert result.arrays.propLightingOrigins[:, 2].tolist() == [3, 2]
    sp = json.loads(result.files.manifest_bytes)["staticProps"]
    assert [f["foundIn"] for f in sp["modelFiles"]] == ["pakfile", "gameDir"]
    assert sp["models"] == [BOX, "models\\designed\\OTHER.mdl"]  # as stored


def test_an_unknown_layout_builds_without_props_and_says_why(tmp_path: Path) -> None:
    records = np.zeros(3, dtype=np.dtype([("raw", "u1", 70)]))  # 70-byte records: no v10 layout
    body = static_prop_lump([BOX], [], records, version=10)
    path = designed_props_map(tmp_path, [], models=[BOX], sprp=body)
    result = build(path, tmp_path / "sidecar")
    manifest = json.loads((tmp_path / "sidecar" / "manifest.json").read_bytes())
    sp = manifest["staticProps"]
    assert manifest["counts"]["staticProps"] == 0 and result.arrays.propOrigins.shape == (0, 3)
    assert sp["reason"] is not None and "70-byte records is an unknown layout" in sp["reason"]
    assert (sp["lumpVersion"], sp["recordSize"], sp["models"]) == (10, 70, [BOX])
    assert any("built without props" in w and "unknown layout" in w for w in result.warnings)
    assert manifest["counts"]["leafs"] > 0  # the rest of the map is there


def test_a_lying_sprp_lump_builds_without_props(tmp_path: Path) -> None:
    body = struct.pack("<i", 1_000_000)  # dictCount past the end of the lump
    path = designed_props_map(tmp_path, [], models=[], sprp=body)
    result = build_in_memory(path)
    sp = json.loads(result.files.manifest_bytes)["staticProps"]
    assert result.arrays.counts["R"] == 0 and sp["reason"].startswith("the sprp game lump was refused: ")
    assert "dictCount 1000000" in sp["reason"]


def test_a_compressed_game_lump_gives_the_same_props(tmp_path: Path) -> None:
    rows = [{"origin": (i, 2 * i, 3), "angles": (0, 30 * i, 0), "skin": i} for i in range(5)]
    plain = designed_props_map(tmp_path, rows, models=[BOX], pak={BOX: mdl_bytes(illum=BOX_ILLUM)}, name="a.bsp")
    packed = designed_props_map(
        tmp_path, rows, models=[BOX], pak={BOX: mdl_bytes(illum=BOX_ILLUM)}, compress=True, name="b.bsp"
    )
    a, b = build_in_memory(plain), build_in_memory(packed)
    for name in ("propOrigins", "propAngles", "propScales", "propFades", "propInfo", "propLightingOrigins"):
        assert a.arrays[name].tobytes() == b.arrays[name].tobytes(), name
    sa, sb = (json.loads(r.files.manifest_bytes)["staticProps"] for r in (a, b))
    assert (sa["compressed"], sb["compressed"]) == (False, True)
    assert {**sa, "compressed": True} == sb
    assert b.arrays.propInfo[:, 1].tolist() == [0, 1, 2, 3, 4]


def test_no_models_anywhere_is_one_warning(tmp_path: Path) -> None:
    rows = [{"origin": (0, 0, 0), "propType": i % 3} for i in range(9)]
    models = ["models/a.mdl", "models/b.mdl", "models/c.mdl"]
    result = build_in_memory(designed_props_map(tmp_path, rows, models=models))
    warnings = [w for w in result.warnings if "lit at the fallback point" in w]
    assert warnings == [
        f"{'props.bsp'}: static props: 3 of 3 models not found in nothing (no pakfile, no --game-dir) "
        "(models/a.mdl, models/b.mdl, models/c.mdl): 9 props (0, 1, 2, 3, 4 and 4 more) are lit at the fallback point"
    ]


def test_entity_lighting_origins(tmp_path: Path) -> None:
    entities = [
        {"classname": "info_lighting", "targetname": "Lamp", "origin": "1 2 3"},
        {"classname": "prop_dynamic", "targetname": "door", "lightingorigin": "lamp", "origin": "0 0 0"},
        {"classname": "prop_physics", "lightingorigin": "nowhere"},
        {"classname": "info_lighting", "targetname": "twice", "origin": "4 5 6"},
        {"classname": "info_lighting", "targetname": "twice", "origin": "7 8 9"},
        {"classname": "prop_dynamic", "targetname": "crate", "LightingOrigin": "twice"},
        {"classname": "info_target", "targetname": "marker", "origin": "10 11 12"},
        {"classname": "prop_dynamic", "targetname": "sign", "lightingorigin": "marker"},
        {"classname": "info_lighting", "targetname": "broken", "origin": "1 2"},
        {"classname": "prop_dynamic", "lightingorigin": "broken"},
    ]
    path = designed_props_map(tmp_path, [], models=[], entities=entities)
    build(path, tmp_path / "sidecar")
    got = json.loads((tmp_path / "sidecar" / "manifest.json").read_bytes())["lightingOrigins"]
    assert got == [
        {"targetname": "door", "classname": "prop_dynamic", "infoLighting": "lamp", "origin": [1, 2, 3],
         "problem": None},
        {"targetname": None, "classname": "prop_physics", "infoLighting": "nowhere", "origin": None,
         "problem": "no entity is named 'nowhere'"},
        {"targetname": "crate", "classname": "prop_dynamic", "infoLighting": "twice", "origin": [4, 5, 6],
         "problem": "2 entities are named 'twice'; the first in the entity lump is used"},
        {"targetname": "sign", "classname": "prop_dynamic", "infoLighting": "marker", "origin": [10, 11, 12],
         "problem": "'marker' is a info_target, not an info_lighting; its origin is used"},
        {"targetname": None, "classname": "prop_dynamic", "infoLighting": "broken", "origin": None,
         "problem": "'broken' (info_lighting) has no well-formed origin"},
    ]  # fmt: skip
    back = read_sidecar(tmp_path / "sidecar").manifest
    assert back.lighting_origins[0].origin == (1.0, 2.0, 3.0) and back.lighting_origins[1].problem is not None


def test_builds_are_byte_identical_and_the_manifest_round_trips(tmp_path: Path) -> None:
    rows = [{"origin": (i, -i, 2), "angles": (5 * i, 17 * i, 3 * i), "flags": 0x2 * (i % 2)} for i in range(7)]
    path = designed_props_map(tmp_path, rows, models=[BOX], pak={BOX: mdl_bytes(illum=BOX_ILLUM)})
    one, two = build_in_memory(path, compression="zstd"), build_in_memory(path, compression="zstd")
    assert one.files.files == two.files.files
    build(path, tmp_path / "sidecar")
    back = read_sidecar(tmp_path / "sidecar")
    for name in ("propOrigins", "propInfo", "propLightingOrigins", "propBaked", "bakedMeshes", "bakedColors"):
        assert back.arrays[name].tobytes() == one.arrays[name].tobytes(), name
    data = json.loads((tmp_path / "sidecar" / "manifest.json").read_bytes())
    assert Manifest.from_dict(data).to_dict() == data
    # flatten(world, props) is the build's arrays (the build adds the props to flatten(world)'s).
    world = read_world(path)
    with BspFile(path) as bsp:
        props = flatten_props(bsp, flavour=world.flavour, tree=SolidTree.of(flatten(world)[0]))
    arrays, _ = flatten(world, props)
    assert all(arrays[a.name].tobytes() == one.arrays[a.name].tobytes() for a in FORMAT.arrays)


def test_random_prop_records_build_and_validate(tmp_path: Path) -> None:
    """Every byte of every record random but the model index (NaN, infinite and huge origins, angles and
    scales, any flags): the map builds without a RuntimeWarning, the manifest validates (the autouse schema
    check), every prop gets a source, a prop placed nowhere is lit at NaN with a warning naming it, and the
    reader takes the sidecar back."""
    rng = np.random.default_rng(14)
    records = np.frombuffer(rng.integers(0, 256, 40 * 72, dtype=np.uint8).tobytes(), dtype=V10).copy()
    records["propType"] %= 2
    records["angles"][3, 0], records["origin"][5, 1], records["flags"][[3, 5]] = np.inf, np.nan, 0  # random bytes
    body = static_prop_lump([BOX, "models/x.mdl"], [1, 2, 3], records, version=10)  # seldom hold them
    path = designed_props_map(tmp_path, [], models=[], sprp=body, pak={BOX: mdl_bytes(illum=BOX_ILLUM)})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no sin(inf), no inf - inf, no overflowing cast
        result = build(path, tmp_path / "sidecar", compression="zstd")
    a = result.arrays
    assert a.counts["R"] == 40 and set(a.propInfo[:, 3].tolist()) <= {0, 1, 2}
    stored = (a.propInfo[:, 2] & 2) != 0
    finite = np.isfinite(records["lightingOrigin"]).all(axis=1)
    assert (a.propInfo[stored & finite, 3] == 0).all() and (a.propInfo[~stored, 3] != 0).all()
    placed = np.isfinite(records["origin"]).all(axis=1) & np.isfinite(records["angles"]).all(axis=1)
    unplaced = ~placed & ~(stored & finite)
    assert unplaced.any() and np.isnan(a.propLightingOrigins[unplaced]).all()
    assert any("NaN or infinite origin, angle or scale" in w for w in result.warnings)
    assert read_sidecar(tmp_path / "sidecar").arrays.propInfo.tobytes() == a.propInfo.tobytes()


def test_a_model_outside_the_dictionary_builds_without_props(tmp_path: Path) -> None:
    """The engine indexes its dictionary with propType unchecked, and a row cannot be dropped alone (the prop
    index names its .vhv): a record naming model 2 of a 2-entry dictionary makes the lump a liar, so the map
    builds without props and says why (the reader refuses such an index: tests/hostile)."""
    rows = [{"origin": (0, 0, 8)}, {"origin": (0, 0, 8), "propType": 2}, {"origin": (0, 0, 8), "propType": 7}]
    path = designed_props_map(tmp_path, rows, models=[BOX, "models/x.mdl"], pak={BOX: mdl_bytes(illum=BOX_ILLUM)})
    result = build(path, tmp_path / "sidecar")
    assert result.arrays.counts["R"] == 0
    sp = json.loads(result.files.manifest_bytes)["staticProps"]
    assert sp["reason"] == (
        "2 of 3 props name a model outside the 2-entry dictionary (first: prop 1, propType 2): the records lie; "
        "not guessed"
    )
    assert sp["lumpVersion"] == 10 and sp["models"] == [BOX, "models/x.mdl"]
    assert [w for w in result.warnings if "built without props: 2 of 3 props name a model" in w]
    assert read_sidecar(tmp_path / "sidecar").arrays.counts["R"] == 0


INF, NAN = float("inf"), float("nan")


@pytest.mark.parametrize(
    ("row", "lit_at", "words"),
    [
        ({"angles": (INF, 0, 0)}, None, "prop 0 is stored with a NaN or infinite origin, angle or scale"),
        ({"angles": (0, NAN, 0)}, None, "prop 0 is stored with a NaN or infinite origin, angle or scale"),
        ({"origin": (-INF, 0, 8)}, None, "prop 0 is stored with a NaN or infinite origin, angle or scale"),
        ({"origin": (NAN, 0, 8), "flags": 0x2, "lightingOrigin": (1, 2, 3)}, (1, 2, 3), None),  # 0x2: as stored
        ({"angles": (3e38, 0, 0)}, "finite", None),  # huge but finite: sin and cos are defined
        ({"origin": (3.4e38, 0, 8)}, "finite", None),  # 3.4e38 + 10 rounds back into float32
    ],
    ids=["inf-pitch", "nan-yaw", "inf-origin", "nan-origin-stored", "huge-angle", "huge-origin"],
)
def test_non_finite_records_are_lit_nowhere_explicitly(
    tmp_path: Path, row: dict[str, Any], lit_at: Any, words: str | None
) -> None:
    """What 2000_csgo's records hold (NaN and 1e34 in lightingOrigin, read only with 0x2) and worse: never a
    RuntimeWarning; a prop whose placement is not finite gets a NaN lighting origin and a warning naming it."""
    path = designed_props_map(tmp_path, [{"origin": (0, 0, 8), **row}], models=[BOX], pak={BOX: mdl_bytes()})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = build_in_memory(path)
    got = result.arrays.propLightingOrigins[0]
    if lit_at is None:
        assert np.isnan(got).all()
    elif lit_at == "finite":
        assert np.isfinite(got).all()
    else:
        assert got.tolist() == list(lit_at)
    named = [w for w in result.warnings if "NaN or infinite origin, angle or scale" in w]
    assert (len(named) == 1 and words in named[0]) if words else not named


def test_a_lighting_origin_beyond_float32_is_not_a_point(tmp_path: Path) -> None:
    dtype = np.dtype(
        {"names": ["origin", "angles", "propType", "uniformScale"], "formats": [("<f4", 3), ("<f4", 3), "<u2", "<f4"],
         "offsets": [0, 12, 24, 76], "itemsize": 80}
    )  # fmt: skip
    records = np.zeros(2, dtype=dtype)
    records["uniformScale"] = (3e38, 1.0)  # times illumposition (10, 20, 30): past float32's 3.4e38
    body = static_prop_lump([BOX], [], records, version=12)
    path = designed_props_map(tmp_path, [], models=[BOX], pak={BOX: mdl_bytes(illum=BOX_ILLUM)}, sprp=body, version=12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = build_in_memory(path)
    a = result.arrays
    assert np.isnan(a.propLightingOrigins[0]).all() and a.propLightingOrigins[1].tolist() == list(BOX_ILLUM)
    assert [w for w in result.warnings if "prop 0 is transformed to a lighting origin outside the float32 range" in w]


def test_2000_csgo_builds_without_a_runtime_warning() -> None:
    """2000_csgo's 16 props hold NaN (props 8, 9) and 1.9e34 (prop 1) in lightingOrigin without flag 0x2:
    never read, so no cast of them warns, in either flavour."""
    require_real_maps()
    path = SHARED_MAPS / "2000_csgo.bsp"
    for flavour in ("hdr", "ldr"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            result = build_in_memory(path, flavour=flavour)
        assert result.arrays.counts["R"] == 16 and np.isfinite(result.arrays.propLightingOrigins).all()
        assert (result.arrays.propInfo[:, 3] == 2).all()


def test_the_js_client_reads_the_new_manifest_keys(tmp_path: Path) -> None:
    rows = [{"origin": (0, 0, 0)}]
    entities = [{"classname": "prop_dynamic", "lightingorigin": "x"}]
    path = designed_props_map(tmp_path, rows, models=[BOX], entities=entities)
    build(path, tmp_path / "sidecar")
    script = f"""
import {{ readFileSync }} from 'node:fs';
import {{ parseLayout }} from './src/manifest.js';
const layout = parseLayout(readFileSync({json.dumps(str(tmp_path / "sidecar" / "manifest.json"))}));
console.log(JSON.stringify({{ props: layout.staticProps, origins: layout.lightingOrigins, counts: layout.counts,
  frozen: Object.isFrozen(layout.staticProps.models) }}));
"""
    out = subprocess.run(
        ["node", "--input-type=module", "-e", script], cwd=ROOT / "client", capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    manifest = json.loads((tmp_path / "sidecar" / "manifest.json").read_bytes())
    assert got["props"] == manifest["staticProps"] and got["origins"] == manifest["lightingOrigins"]
    assert got["counts"]["staticProps"] == 1 and got["frozen"] is True


# --- baked per-vertex lighting ------------------------------------------------------------------------------


def frombuffer_vhv(bsp: Path, name: str) -> list[tuple[int, np.ndarray]]:
    """(lod, RGBA colours) of each mesh of the .vhv entry ``name`` of the map's pakfile, read here alone:
    lump 40 through zipfile, then the 40-byte header, the 28-byte mesh headers and BGRA8 per vertex."""
    data = bsp.read_bytes()
    ofs, length = struct.unpack_from("<ii", data, 8 + 16 * LUMP_PAKFILE)
    with zipfile.ZipFile(io.BytesIO(data[ofs : ofs + length])) as z:
        vhv = z.read(name)
    head = np.frombuffer(vhv, dtype="<i4", count=10)
    meshes = np.frombuffer(vhv, dtype="<i4", count=7 * int(head[5]), offset=40).reshape(-1, 7)
    out = []
    for lod, count, offset, *_ in meshes.tolist():
        bgra = np.frombuffer(vhv, dtype=np.uint8, count=4 * count, offset=offset).reshape(count, 4)
        out.append((lod, bgra[:, [2, 1, 0, 3]]))
    return out


def _baked_rows(a: Any, prop: int) -> list[tuple[int, np.ndarray]]:
    first, rows = a.propBaked[prop].tolist()
    out = []
    for lod, start, count in a.bakedMeshes[first : first + rows].tolist():
        out.append((lod, a.bakedColors[start : start + count]))
    return out


def test_itemtest_bakes_138_props_and_not_the_two_with_0x40() -> None:
    require_real_maps()
    path = SHARED_MAPS / "itemtest.bsp"
    result = build_in_memory(path)
    a, manifest = result.arrays, json.loads(result.files.manifest_bytes)
    baked = manifest["staticProps"]["baked"]
    assert manifest["lighting"]["flavour"] == "hdr" and baked["flavour"] == "hdr"
    no_vertex = (a.propInfo[:, 2] & 0x40) != 0
    assert int(no_vertex.sum()) == 2 and baked["props"] == 138 and baked["refused"] == []
    assert ((a.propBaked[:, 1] > 0) == ~no_vertex).all()
    assert manifest["counts"]["bakedMeshes"] == len(a.bakedMeshes) and manifest["counts"]["bakedVertices"] == len(
        a.bakedColors
    )
    for prop in (0, 57, 139):
        if no_vertex[prop]:
            continue
        want = frombuffer_vhv(path, f"sp_hdr_{prop}.vhv")
        got = _baked_rows(a, prop)
        assert [lod for lod, _ in got] == [lod for lod, _ in want]
        for (_, g), (_, w) in zip(got, want, strict=True):
            assert g.tobytes() == w.tobytes()
    # The LDR sidecar takes the sp_N.vhv files.
    ldr = build_in_memory(path, flavour="ldr")
    assert json.loads(ldr.files.manifest_bytes)["staticProps"]["baked"]["flavour"] == "ldr"
    first = next(i for i in range(140) if not no_vertex[i])
    assert _baked_rows(ldr.arrays, first)[0][1].tobytes() == frombuffer_vhv(path, f"sp_{first}.vhv")[0][1].tobytes()


def test_elc_servers_refuses_the_24_cabinet_files_of_another_model_build() -> None:
    require_real_maps()
    path = PROPS / "maps" / "elc_servers.bsp"
    if not path.is_file():
        pytest.fail(f"{path} missing") if IN_CI else pytest.skip(f"{path} missing")
    result = build_in_memory(path, game_dir=PROPS)
    assert build_in_memory(path, game_dir=PROPS).files.files == result.files.files  # deterministic
    a, manifest = result.arrays, json.loads(result.files.manifest_bytes)
    sp = manifest["staticProps"]
    cabinet = np.array(["computer_cabinet" in sp["models"][m] for m in a.propInfo[:, 0]])
    assert int(cabinet.sum()) == 24 and sp["baked"]["props"] == 3
    refused = {r["prop"]: r for r in sp["baked"]["refused"]}
    assert sorted(refused) == np.flatnonzero(cabinet).tolist()
    assert all("checksum" in r["reason"] and r["file"] == f"sp_hdr_{p}.vhv" for p, r in refused.items())
    assert (a.propBaked[cabinet] == 0).all() and (a.propBaked[~cabinet, 1] > 0).all()
    for prop in np.flatnonzero(~cabinet).tolist():
        got, want = _baked_rows(a, prop), frombuffer_vhv(path, f"sp_hdr_{prop}.vhv")
        assert [(lod, c.tobytes()) for lod, c in got] == [(lod, c.tobytes()) for lod, c in want]


def test_the_sidecar_does_not_depend_on_where_the_game_folder_is(tmp_path: Path) -> None:
    require_real_maps()
    path = PROPS / "maps" / "elc_servers.bsp"
    if not path.is_file():
        pytest.fail(f"{path} missing") if IN_CI else pytest.skip(f"{path} missing")
    import shutil

    for name in ("a", "deeper/b"):
        shutil.copytree(PROPS / "models" / "props", tmp_path / name / "models" / "props")
        shutil.copytree(PROPS / "models" / "prop_cables", tmp_path / name / "models" / "prop_cables")
    # one model damaged in both copies: its refusal message is quoted in the manifest
    for name in ("a", "deeper/b"):
        (tmp_path / name / "models" / "prop_cables" / "cable_floor_06.mdl").write_bytes(b"IDST" + bytes(500))
    one = build_in_memory(path, game_dir=tmp_path / "a")
    two = build_in_memory(path, game_dir=tmp_path / "deeper" / "b")
    assert one.files.files == two.files.files
    problem = json.loads(one.files.manifest_bytes)["staticProps"]["modelFiles"][4]["problem"]
    assert problem.startswith("refused: --game-dir: models/prop_cables/cable_floor_06.mdl: expected MDL version")


def test_leafcube_build_game_dir(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from leafcube.cli import main

    game = tmp_path / "game" / "models" / "designed"
    game.mkdir(parents=True)
    (game / "box.mdl").write_bytes(mdl_bytes(illum=BOX_ILLUM))
    path = designed_props_map(tmp_path, [{"origin": (1, 1, 1)}], models=[BOX])
    assert main(["build", str(path), "-o", str(tmp_path / "out"), "--game-dir", str(tmp_path / "game"), "-q"]) == 0
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_bytes())
    assert manifest["staticProps"]["modelFiles"][0]["foundIn"] == "gameDir"
    assert read_sidecar(tmp_path / "out").arrays.propLightingOrigins.tolist() == [[11, 21, 31]]
    check = ["build", str(path), "-o", str(tmp_path / "out"), "--check", "-q"]
    assert main([*check, "--game-dir", str(tmp_path / "game")]) == 0
    assert main(check) == 1  # without the game folder the props are lit elsewhere: stale
    capsys.readouterr()
    assert main(["build", str(path), "-o", str(tmp_path / "x"), "--game-dir", str(tmp_path / "nope")]) == 2
    assert "--game-dir" in capsys.readouterr().err and not (tmp_path / "x").exists()


@pytest.mark.invalid_manifest
@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("staticProps", {"models": 3}, "manifest staticProps.lumpVersion"),
        ("staticProps", "x", "manifest staticProps must be an object"),
        ("lightingOrigins", [{"infoLighting": 5}], "manifest lightingOrigins[0] must be"),
        ("lightingOrigins", {}, "manifest lightingOrigins must be a list"),
    ],
)
def test_the_js_client_refuses_malformed_prop_keys(tmp_path: Path, key: str, value: Any, words: str) -> None:
    path = designed_props_map(tmp_path, [{"origin": (0, 0, 0)}], models=[BOX])
    build(path, tmp_path / "sidecar")
    manifest = json.loads((tmp_path / "sidecar" / "manifest.json").read_bytes())
    manifest[key] = value
    script = f"""
import {{ parseLayout }} from './src/manifest.js';
try {{ parseLayout({json.dumps(manifest)}); console.log('accepted'); }}
catch (e) {{ console.log(e.code + ': ' + e.message); }}
"""
    out = subprocess.run(
        ["node", "--input-type=module", "-e", script], cwd=ROOT / "client", capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("manifest: ") and words in out.stdout, out.stdout
