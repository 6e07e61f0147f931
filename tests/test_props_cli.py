"""``leafcube props``: every prop and its lighting at its lighting origin, exactly as ``leafcube lookup`` gives
it at the same points (same bits, same --time/--style/--on/--off), as an .npz and as --json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from leafcube.cli import main
from props_maps import MODELS, designed_map, props_sidecar

LOOKUP_KEYS = ("leaf", "lit", "solid", "cube", "lights", "scores", "litCube")


@pytest.fixture
def sidecar(tmp_path: Path) -> Path:
    props_sidecar(designed_map(tmp_path), None, tmp_path / "sc")
    return tmp_path / "sc"


@pytest.mark.parametrize(
    "settings",
    [[], ["--time", "0.35"], ["--style", "32=0.25"], ["--off", "32", "--time", "2"],
     ["--style", "32=abz", "--time", "0.2"]],
)  # fmt: skip
def test_props_equal_lookup_at_the_lighting_origins(
    sidecar: Path, tmp_path: Path, settings: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["props", str(sidecar), "-o", str(tmp_path / "props.npz"), *settings]) == 0
    props = np.load(tmp_path / "props.npz")
    origins = props["lightingOrigin"]
    assert origins.dtype == np.float64 and origins.shape == (6, 3)
    np.save(tmp_path / "points.npy", origins)
    lookup_npz = tmp_path / "lookup.npz"
    assert main(["lookup", str(sidecar), str(tmp_path / "points.npy"), "-o", str(lookup_npz), *settings]) == 0
    looked = np.load(lookup_npz)
    for key in LOOKUP_KEYS:
        assert props[key].dtype == looked[key].dtype, key
        np.testing.assert_array_equal(props[key], looked[key], err_msg=key)
    assert "6 props (2 stored, 2 illumposition, 2 fallback lighting origins; 2 baked)" in capsys.readouterr().err


def test_the_npz_holds_every_prop_field(sidecar: Path, tmp_path: Path) -> None:
    assert main(["props", str(sidecar), "-o", str(tmp_path / "p.npz")]) == 0
    p = np.load(tmp_path / "p.npz")
    expected = {
        "origin": ("float32", (6, 3)), "angles": ("float32", (6, 3)), "scale": ("float32", (6,)),
        "fades": ("float32", (6, 2)), "model": ("int32", (6,)), "skin": ("int32", (6,)), "flags": ("uint32", (6,)),
        "lightingOrigin": ("float64", (6, 3)), "lightingOriginSource": ("int8", (6,)), "baked": ("bool", (6,)),
        "leaf": ("int32", (6,)), "lit": ("bool", (6,)), "solid": ("bool", (6,)), "cube": ("float32", (6, 6, 3)),
        "lights": ("int32", (6, 4)), "scores": ("float64", (6, 4)), "litCube": ("float32", (6, 6, 3)),
    }  # fmt: skip
    for key, (dtype, shape) in expected.items():
        assert (p[key].dtype.name, p[key].shape) == (dtype, shape), key
    assert p["models"].tolist() == list(MODELS)
    assert p["lightingOriginSource"].tolist() == [0, 1, 2, 1, 0, 2]
    assert p["baked"].tolist() == [False, True, False, False, True, False]
    assert p["flags"].tolist() == [0x2, 0x40, 0x40, 0x40, 0x2, 0x40]
    np.testing.assert_array_equal(p["origin"][0], np.float32([10, 20, -8]))
    assert p["lit"].all() and not p["solid"].any()  # lit where they are lit, not in the floor under them


def test_json_is_the_npz_prop_for_prop(sidecar: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["props", str(sidecar), "-o", str(tmp_path / "p.npz"), "--json", "--time", "0.5"]) == 0
    out = capsys.readouterr().out
    doc = json.loads(out)
    assert len(out.splitlines()) == 1 + 6 + 1  # the head, one prop a line, the end
    p = np.load(tmp_path / "p.npz")
    assert doc["count"] == 6 and doc["lighting"] is True and doc["time"] == 0.5 and doc["models"] == list(MODELS)
    assert len(doc["styleValues"]) == 64
    assert [row["prop"] for row in doc["props"]] == list(range(6))
    for key in ("origin", "angles", "scale", "fades", "model", "skin", "flags", "lightingOrigin",
                "lightingOriginSource", "baked", *LOOKUP_KEYS):  # fmt: skip
        got = np.array([row[key] for row in doc["props"]], dtype=p[key].dtype)
        np.testing.assert_array_equal(got, p[key], err_msg=key)  # float32 values survive JSON exactly


def test_a_map_without_props(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bsp = designed_map(tmp_path)
    assert main(["build", str(bsp), "-o", str(tmp_path / "plain"), "-q"]) == 0
    assert main(["props", str(tmp_path / "plain"), "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["props"] == [] and captured.err.startswith("0 props")


def test_refusals(sidecar: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bsp = tmp_path / "props.bsp"
    cases = [
        (["props", str(sidecar)], "nothing to write"),
        (["props", str(bsp), "--json"], "is a BSP map"),
        (["props", str(sidecar), "--json", "--time", "-1"], "negative time"),
        (["props", str(sidecar), "--json", "--off", "lamp_nowhere"], "no light style has the targetname"),
        (["props", str(sidecar), "--json", "--style", "32=Q"], "expected a pattern"),
        (["props", str(tmp_path / "absent"), "--json"], "absent"),
    ]
    for argv, message in cases:
        assert main(argv) == 2, argv
        captured = capsys.readouterr()
        assert captured.out == "" and message in captured.err and len(captured.err.splitlines()) == 1, argv


def test_output_is_written_atomically_over_an_existing_file(sidecar: Path, tmp_path: Path) -> None:
    out = tmp_path / "p.npz"
    with open(out, "wb") as stream:  # an older props result (another file there is refused: test_cli_safety.py)
        np.savez(stream, lightingOrigin=np.zeros((1, 3)), lightingOriginSource=np.zeros(1, np.int8))
    assert main(["props", str(sidecar), "-o", str(out)]) == 0  # replaced
    assert np.load(out)["origin"].shape == (6, 3)
    assert sorted(x.name for x in tmp_path.iterdir() if x.name.startswith(".")) == []  # no temporary left
    first = out.read_bytes()
    assert main(["props", str(sidecar), "-o", str(out)]) == 0
    assert out.read_bytes() == first  # deterministic


def test_help_names_the_lighting_origin_codes(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["props", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for words in ("0 the stored lightingOrigin", "1 the MDL's illumposition", "2 the fallback", "litCube"):
        assert words in text


def test_a_sidecar_before_1_2_is_refused(sidecar: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from leafcube.sidecar.format import FORMAT

    # The same sidecar read as the 1.1 it contains: the 1.2 arrays and keys dropped from its manifest.
    path = sidecar / "manifest.json"
    manifest = json.loads(path.read_text())
    newer = {a.name for a in FORMAT.arrays if a.since == "1.2"} | {c.key for c in FORMAT.counts if c.since == "1.2"}
    manifest.update(
        formatVersion="1.1",
        arrays={k: v for k, v in manifest["arrays"].items() if k not in newer},
        counts={k: v for k, v in manifest["counts"].items() if k not in newer},
    )
    for key in ("staticProps", "lightingOrigins"):
        manifest.pop(key)
    path.write_text(json.dumps(manifest))
    assert main(["props", str(sidecar), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "sidecar format 1.1 has no static props" in captured.err


def test_a_model_index_outside_the_dictionary_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from leafcube.build import build_in_memory
    from props_maps import standard_props

    bsp = designed_map(tmp_path)
    props = standard_props(build_in_memory(bsp).arrays)
    info = props.propInfo.copy()
    info[4, 0] = 2  # the dictionary has models 0 and 1
    props_sidecar(bsp, props.replace(propInfo=info), tmp_path / "bad")
    assert main(["props", str(tmp_path / "bad"), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.splitlines()) == 1
    assert "propInfo[4, 0]" in captured.err and "found 2" in captured.err  # by the reader or by props itself
