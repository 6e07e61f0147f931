"""``leafcube inspect SIDECAR_DIR`` shows the static props (leafcube.inspect): count, the sprp lump, the
models with their prop counts and where their MDL was found, the lighting-origin sources, the baked
lighting and why there are no props. (Here beside the other props tests; the rest of inspect is in
tests/test_cli.py.)"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from conftest import IN_CI, SHARED_MAPS, require_real_maps
from designed_maps import build_rooms, write_map
from leafcube.build import build
from leafcube.cli import main
from leafcube.inspect import MODELS_LISTED
from props_maps import designed_map, props_sidecar

PROPS = SHARED_MAPS.parent / "props"


def _inspect(path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[str, dict]:
    assert main(["inspect", str(path)]) == 0
    text = capsys.readouterr().out
    assert main(["inspect", str(path), "--json"]) == 0
    return text, json.loads(capsys.readouterr().out)["staticProps"]


def test_designed_props(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """props_maps.standard_props: six props over two models, each source twice, props 1 and 4 baked."""
    props_sidecar(designed_map(tmp_path), None, tmp_path / "sidecar")
    text, sp = _inspect(tmp_path / "sidecar", capsys)
    assert sp["count"] == 6 and sp["reason"] is None and (sp["lumpVersion"], sp["recordSize"]) == (10, 72)
    assert sp["lightingOriginSources"] == {"stored": 2, "illumposition": 2, "fallback": 2}
    assert [(m["path"], m["props"], m["foundIn"]) for m in sp["models"]] == [
        ("models/props/crate01.mdl", 3, "gameDir"),
        ("models/props_c17/lamp.mdl", 3, None),
    ]
    assert {k: sp["baked"][k] for k in ("props", "meshes", "vertices")} == {"props": 2, "meshes": 4, "vertices": 11}
    for line in (
        "  static props: 6 (sprp v10, 72-byte records), 2 models",
        "    lighting origins: 2 stored, 2 illumposition, 2 fallback",
        "    2 baked (hdr: 4 meshes, 11 vertices)",
        "        3 x models/props/crate01.mdl (gameDir)",
        "        3 x models/props_c17/lamp.mdl (MDL not found)",
    ):
        assert line in text.splitlines(), (line, text)


def test_no_props_says_why(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    build(write_map(tmp_path, build_rooms("indexed")), tmp_path / "sidecar")
    text, sp = _inspect(tmp_path / "sidecar", capsys)
    assert sp["count"] == 0 and sp["models"] == [] and sp["reason"] == "the map has no sprp game lump"
    assert "  static props: none: the map has no sprp game lump" in text.splitlines()


@pytest.mark.parametrize(
    ("path", "game_dir", "lines"),
    [
        (
            "maps/itemtest.bsp",
            False,
            ["  static props: 140 (sprp v6, 64-byte records), 53 models",
             "    lighting origins: 0 stored, 0 illumposition, 140 fallback",
             "    138 baked (hdr: 194 meshes, 115,772 vertices)",
             f"    ... and {53 - MODELS_LISTED} more models (--json lists them)"],
        ),
        (
            "props/maps/elc_servers.bsp",
            True,
            ["  static props: 27 (sprp v6, 64-byte records), 6 models",
             "    lighting origins: 0 stored, 27 illumposition, 0 fallback",
             "    3 baked (hdr: 3 meshes, 1,002 vertices, 24 refused)",
             "        8 x models/props/computer_cabinet01/computer_cabinet01a.mdl (gameDir)"],
        ),
    ],
    ids=["itemtest", "elc_servers"],
)  # fmt: skip
def test_real_maps(
    path: str, game_dir: bool, lines: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    require_real_maps()
    bsp = SHARED_MAPS.parent / path
    if not bsp.is_file():
        pytest.fail(f"{bsp} missing") if IN_CI else pytest.skip(f"{bsp} missing")
    args = ["--game-dir", str(PROPS)] if game_dir else []
    assert main(["build", str(bsp), "-o", str(tmp_path / "sidecar"), "-q", *args]) == 0
    text, sp = _inspect(tmp_path / "sidecar", capsys)
    for line in lines:
        assert line in text.splitlines(), (line, text)
    assert sum(m["props"] for m in sp["models"]) == sp["count"]
