"""The ``leafcube`` command line end to end (leafcube.cli.main, with capsys)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from designed_maps import build_rooms, expected_lookup, rooms_points, world_nodes, write_map
from leafcube import __version__
from leafcube.cli import main
from leafcube.errors import LeafcubeError
from leafcube.sidecar import BUFFER_NAME, MANIFEST_NAME
from leafcube.sidecar.format import FORMAT
from leafcube.sidecar.read import read_sidecar
from leafcube.testing.sample import sample_map, sample_map_bytes
from leafcube.testing.testmap import BuiltMap

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def rooms(tmp_path: Path) -> tuple[BuiltMap, Path]:
    built = build_rooms("indexed")
    return built, write_map(tmp_path, built)


def _one_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


# --------------------------------------------------------------------------------------------
# build


def test_build_one_map(rooms: tuple[BuiltMap, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    built, bsp = rooms
    out = tmp_path / "sidecar"
    assert main(["build", str(bsp), "-o", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out == ""
    line = _one_line(captured.err)
    assert line.startswith("[1/1] rooms.bsp -> ") and str(out) in line
    assert "hdr" in line and f"{len(built.leaves)} leafs" in line
    assert sorted(p.name for p in out.iterdir()) == [BUFFER_NAME, MANIFEST_NAME]
    assert read_sidecar(out).manifest.source.file_name == "rooms.bsp"
    # -q: nothing on stderr.
    assert main(["build", str(bsp), "-o", str(out), "-q"]) == 0
    assert capsys.readouterr().err == ""


def test_build_batch_with_a_broken_map(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = write_map(tmp_path, build_rooms("indexed"), "alpha.bsp")
    b = write_map(tmp_path, b"VBSP" + (20).to_bytes(4, "little") + bytes(300), "bravo.bsp")
    c = write_map(tmp_path, build_rooms("per_leaf", hdr="none"), "charlie.bsp")
    root = tmp_path / "site"
    assert main(["build", str(a), str(b), str(c), "--out-root", str(root)]) == 1
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert "Traceback" not in err
    assert lines[0].startswith("[1/3] alpha.bsp -> ")
    assert lines[1].startswith("[2/3] FAILED bravo.bsp: truncated")
    assert lines[2].startswith("[3/3] charlie.bsp -> ")
    assert lines[3].startswith("built 2 of 3 maps") and "1 failed" in lines[3]
    assert lines[4].strip().startswith(f"{b}: bravo.bsp: truncated")
    assert len(lines) == 5
    # The maps around the broken one are built in full, exactly as a build of each alone.
    assert sorted(p.name for p in root.iterdir()) == ["alpha", "charlie"]
    for bsp, name in ((a, "alpha"), (c, "charlie")):
        alone = tmp_path / f"alone-{name}"
        assert main(["build", str(bsp), "-o", str(alone), "-q"]) == 0
        for file in (MANIFEST_NAME, BUFFER_NAME):
            assert (root / name / file).read_bytes() == (alone / file).read_bytes()
        read_sidecar(root / name)
    assert read_sidecar(root / "charlie").manifest.lighting.flavour == "ldr"


def test_build_batch_all_good(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = write_map(tmp_path, build_rooms("indexed"), "a.bsp")
    b = write_map(tmp_path, build_rooms("inline"), "b.bsp")
    assert main(["build", str(a), str(b), "--out-root", str(tmp_path / "out"), "--compress", "zstd"]) == 0
    err = capsys.readouterr().err
    assert "built 2 of 2 maps" in err and "failed" not in err
    assert read_sidecar(tmp_path / "out" / "b").manifest.buffer.compression == "zstd"


def test_build_o_with_several_maps(
    rooms: tuple[BuiltMap, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, bsp = rooms
    out = tmp_path / "out"
    assert main(["build", str(bsp), str(bsp), "-o", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "-o" in line and "--out-root" in line
    assert not out.exists()


def test_build_needs_an_output(rooms: tuple[BuiltMap, Path], capsys: pytest.CaptureFixture[str]) -> None:
    _, bsp = rooms
    with pytest.raises(SystemExit) as info:
        main(["build", str(bsp)])
    assert info.value.code == 2
    assert "usage" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# lookup


def test_lookup_writes_npz(rooms: tuple[BuiltMap, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    built, bsp = rooms
    out = tmp_path / "sidecar"
    assert main(["build", str(bsp), "-o", str(out), "--flavour", "ldr", "-q"]) == 0
    points = rooms_points(built)
    np.save(tmp_path / "points.npy", points)
    result = tmp_path / "deep" / "result.npz"
    assert main(["lookup", str(out), str(tmp_path / "points.npy"), "-o", str(result)]) == 0
    line = _one_line(capsys.readouterr().err)
    assert f"{len(points):,} lookups" in line
    got = np.load(result)
    assert sorted(got.files) == ["cube", "leaf", "lights", "lit", "litCube", "scores", "solid"]  # 1.1+: lights
    n = len(points)
    assert np.all(got["lights"] == -1) and np.array_equal(got["litCube"], got["cube"])  # rooms has no lights
    assert got["leaf"].dtype == np.int32 and got["leaf"].shape == (n,)
    assert got["lit"].dtype == np.bool_ and got["lit"].shape == (n,)
    assert got["solid"].dtype == np.bool_ and got["solid"].shape == (n,)
    assert got["cube"].dtype == np.float32 and got["cube"].shape == (n, 6, 3)
    leaf, lit, cube = expected_lookup(built, points, "ldr")
    np.testing.assert_array_equal(got["leaf"], leaf)
    np.testing.assert_array_equal(got["lit"], lit)
    np.testing.assert_array_equal(got["cube"], cube)
    # float32 and integer points are accepted too.
    np.save(tmp_path / "ints.npy", np.array([[10, 10, 10], [-100, 50, 50]], dtype=np.int16))
    assert main(["lookup", str(out), str(tmp_path / "ints.npy"), "-o", str(result)]) == 0
    assert np.load(result)["leaf"].tolist() == [built.names["lower"], built.names["west"]]


@pytest.mark.parametrize(
    "array",
    [np.zeros((4, 2)), np.zeros(3), np.zeros((2, 3, 1)), np.array([["a", "b", "c"]])],
    ids=["N-by-2", "flat", "3d", "strings"],
)
def test_lookup_rejects_bad_points(
    array: np.ndarray, rooms: tuple[BuiltMap, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, bsp = rooms
    out = tmp_path / "sidecar"
    assert main(["build", str(bsp), "-o", str(out), "-q"]) == 0
    np.save(tmp_path / "bad.npy", array)
    result = tmp_path / "result.npz"
    assert main(["lookup", str(out), str(tmp_path / "bad.npy"), "-o", str(result)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "bad.npy" in line and "(N, 3)" in line
    assert not result.exists()


def test_lookup_bad_inputs(rooms: tuple[BuiltMap, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _, bsp = rooms
    out = tmp_path / "sidecar"
    assert main(["build", str(bsp), "-o", str(out), "-q"]) == 0
    (tmp_path / "text.npy").write_text("not numpy")
    assert main(["lookup", str(out), str(tmp_path / "text.npy"), "-o", str(tmp_path / "r.npz")]) == 2
    assert "text.npy" in _one_line(capsys.readouterr().err)
    np.save(tmp_path / "ok.npy", np.zeros((1, 3)))
    assert main(["lookup", str(tmp_path / "nosidecar"), str(tmp_path / "ok.npy"), "-o", str(tmp_path / "r.npz")]) == 2
    assert "manifest.json" in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "r.npz").exists()


def test_lookup_json_with_and_without_an_npz(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--json prints one document (one point a line) whose values are the npz's; -o is still exactly OUT;
    --point adds points after the file's (a value starting with '-' is a value, not an option)."""
    bsp = tmp_path / "sample.bsp"
    bsp.write_bytes(sample_map_bytes())
    assert main(["build", str(bsp), "-o", str(tmp_path / "sc"), "-q"]) == 0
    points = np.array([[128.0, 256.0, 100.0], [np.nan, 0.0, 0.0], [1e6, 0.0, 0.0]])
    (tmp_path / "p.f64").write_bytes(points.astype("<f8").tobytes())
    out = tmp_path / "result"
    capsys.readouterr()
    args = ["lookup", str(tmp_path / "sc"), str(tmp_path / "p.f64"), "--point", "-5,0,0", "--point=1,2,3"]
    assert main([*args, "-o", str(out), "--json", "--off", "desk_lamp", "--time", "0.25"]) == 0
    captured = capsys.readouterr()
    line = _one_line(captured.err)
    assert "5 lookups" in line and f"-> {out} and stdout (JSON)" in line
    text = captured.out
    assert text.count("\n") == 7 and text.startswith('{"count": 5, "lighting": true, "time": 0.25, "styleValues": [')
    document = json.loads(text)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.f64", "result", "sample.bsp", "sc"]
    got = np.load(out)
    assert document["count"] == 5 and len(document["points"]) == 5
    assert document["styleValues"][32] == 0.0
    rows = document["points"]
    assert [r["position"] for r in rows] == [[128.0, 256.0, 100.0], [None, 0.0, 0.0], [1e6, 0.0, 0.0],
                                             [-5.0, 0.0, 0.0], [1.0, 2.0, 3.0]]  # fmt: skip
    assert [r["leaf"] for r in rows] == got["leaf"].tolist()
    assert [r["lit"] for r in rows] == got["lit"].tolist()
    assert [r["solid"] for r in rows] == got["solid"].tolist() and rows[2]["solid"]
    assert np.array_equal(np.array([r["cube"] for r in rows], dtype=np.float32), got["cube"])
    assert np.array_equal(np.array([r["litCube"] for r in rows], dtype=np.float32), got["litCube"])
    assert [r["lights"] for r in rows] == got["lights"].tolist()
    assert np.array_equal(np.array([r["scores"] for r in rows]), got["scores"])
    # --json alone writes no file; --point alone needs no points file.
    assert main(["lookup", str(tmp_path / "sc"), "--point", "128,256,100", "--json"]) == 0
    alone = json.loads(capsys.readouterr().out)
    first = {k: v for k, v in alone["points"][0].items() if k in ("position", "leaf", "lit", "solid", "cube")}
    assert first == {k: v for k, v in rows[0].items() if k in first} and alone["count"] == 1
    assert alone["styleValues"][32] == 1.0  # the lamp on: its default


def test_lookup_help_says_how_points_are_told_apart() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "leafcube", "lookup", "--help"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0
    text = " ".join(done.stdout.split())
    assert "starting with the .npy magic (\\x93NUMPY) is a .npy" in text
    assert "any other file is raw little-endian float64 x, y, z triples (N * 24 bytes" in text
    for option in ("--point X,Y,Z", "--json", "--on STYLE", "--off STYLE", "--style STYLE=PATTERN|VALUE", "--time"):
        assert option in text, option
    assert "light targetname" in text and "command-line order at time 0" in text


def test_style_values_after_is_what_light_styles_does() -> None:
    from leafcube.reference.lighting import StyleSetting, parse_style_setting, style_values, style_values_after
    from leafcube.sidecar.manifest import LightStyle

    styles = (
        LightStyle(10, "mmamammmmammamamaaamammma", True, ()),
        LightStyle(32, "mz", False, ("lamp", "hall")),
        LightStyle(33, "z", True, ("hall",)),
    )
    for seconds in (0.0, 0.05, 0.1, 1.25, 7.3, 1e6):
        assert np.array_equal(style_values_after(styles, (), seconds), style_values(styles, seconds))
    on = style_values_after(styles, [StyleSetting("on", "lamp")], 0.1)
    assert on[32] == (ord("z") - 97) * 22 / 264  # a style that starts off plays its pattern from time 0
    off = style_values_after(styles, [StyleSetting("off", "hall")], 0.0)
    assert off[32] == off[33] == 0.0  # a targetname names every style of its lights
    held = style_values_after(styles, [parse_style_setting("hall=0.5"), StyleSetting("on", "33")], 0.3)
    assert held[32] == 0.5 and held[33] == (ord("z") - 97) * 22 / 264  # in order: the last setting wins
    played = style_values_after(styles, [parse_style_setting("10=ab")], 0.15)
    assert played[10] == 22 / 264  # 'b': frame 1 of a pattern set at time 0
    assert style_values_after(styles, [StyleSetting("on", "63")], 0.0)[63] == 0.0  # the testing style: 'a'
    assert style_values_after(styles, [StyleSetting("on", "40")], 0.0)[40] == 1.0  # any other: 'm'
    bad = {"lamp": "expected STYLE=PATTERN", "=a": "expected STYLE=PATTERN", "1=-1": "finite number >= 0"}
    bad |= {"1=1e999": "finite number", "1=Inf": "finite number", "1=0x1": "finite number", "1=": "expected STYLE="}
    for text, words in bad.items():
        with pytest.raises(LeafcubeError, match=words):
            parse_style_setting(text)
    assert parse_style_setting("1=inf") == StyleSetting("pattern", "1", pattern="inf")  # letters: a pattern
    known = r'no light style has the targetname "desk" \(this sidecar\'s targetnames: "hall", "lamp";'
    with pytest.raises(LeafcubeError, match=known):
        style_values_after(styles, [StyleSetting("off", "desk")])
    with pytest.raises(LeafcubeError, match=r"style 64 is not in 0\.\.63"):
        style_values_after(styles, [StyleSetting("off", "64")])


# --------------------------------------------------------------------------------------------
# inspect


def test_inspect_bsp(rooms: tuple[BuiltMap, Path], capsys: pytest.CaptureFixture[str]) -> None:
    built, bsp = rooms
    assert main(["inspect", str(bsp)]) == 0
    text = capsys.readouterr().out
    assert "rooms.bsp: VBSP v20" in text and "auto flavour: hdr" in text
    assert main(["inspect", str(bsp), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["kind"] == "bsp" and info["file"] == "rooms.bsp"
    assert info["byteLength"] == len(built.data) and info["bspVersion"] == 20
    assert info["lumpOrder"] == "standard" and info["byteOrder"] == "little"
    assert info["leafLumpVersion"] == 1 and info["autoFlavour"] == "hdr"
    assert info["counts"] == {
        "planes": len(built.planes),
        "nodes": len(built.nodes),
        "leafs": len(built.leaves),
        "worldNodes": len(world_nodes(built)),  # the door's node is not the world's
        "worldPlanes": len({int(built.nodes[n]["planenum"]) for n in world_nodes(built)}),
    }
    assert info["counts"]["worldNodes"] < info["counts"]["nodes"]
    ldr_samples = sum(leaf.ldr.count for leaf in built.leaves if leaf.ldr is not None)
    hdr_samples = sum(leaf.hdr.count for leaf in built.leaves if leaf.hdr is not None)
    assert info["flavours"] == {
        "hdr": {"layout": "indexed", "samples": hdr_samples, "placeholder": False, "allZero": False, "lightmaps": True},
        "ldr": {"layout": "indexed", "samples": ldr_samples, "placeholder": False, "allZero": False, "lightmaps": True},
    }
    assert set(info["lumpsUsed"]) >= {"planes", "nodes", "leafs", "models"}
    assert info["lumpsUsed"]["nodes"] == {
        "index": 5,
        "storedBytes": 32 * len(built.nodes),
        "compressed": False,
        "version": 0,
    }
    assert 1036 < info["bytesRead"] <= info["byteLength"]
    # "read N of M bytes" is the header and exactly the lumps listed as read; lumps 8 and 53 are sized only.
    assert info["bytesRead"] == 1036 + sum(lump["storedBytes"] for lump in info["lumpsUsed"].values())
    assert not {"lighting", "lighting_hdr"} & set(info["lumpsUsed"])
    assert {name: lump["index"] for name, lump in info["lumpsSized"].items()} == {"lighting": 8, "lighting_hdr": 53}
    assert info["warnings"] == []


def test_inspect_unlit_lzma_bsp(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bsp = write_map(
        tmp_path, build_rooms("indexed", ldr="none", hdr="none", compress=True, version=21, l4d2_order=True)
    )
    assert main(["inspect", str(bsp)]) == 0
    text = capsys.readouterr().out
    assert "l4d2 lump order" in text and "none (unlit)" in text and "LZMA" in text
    assert main(["inspect", str(bsp), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["autoFlavour"] is None and info["flavours"] == {} and info["lumpOrder"] == "l4d2"
    assert info["lumpsUsed"]["nodes"]["compressed"] is True


def test_inspect_sidecar(rooms: tuple[BuiltMap, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    built, bsp = rooms
    out = tmp_path / "sidecar"
    assert main(["build", str(bsp), "-o", str(out), "--compress", "zstd", "-q"]) == 0
    assert main(["inspect", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"leafcube sidecar {FORMAT.version}" in text and "from rooms.bsp" in text and "zstd" in text
    for path in (out, out / MANIFEST_NAME):
        assert main(["inspect", str(path), "--json"]) == 0
        info = json.loads(capsys.readouterr().out)
        assert info["kind"] == "sidecar" and info["formatVersion"] == FORMAT.version
        assert info["source"]["fileName"] == "rooms.bsp" and info["source"]["byteLength"] == len(built.data)
        assert info["lighting"]["flavour"] == "hdr" and info["compression"] == "zstd"
        assert info["counts"]["leafs"] == len(built.leaves)
        assert info["storedBytes"] == (out / "arrays.bin.zst").stat().st_size
        assert set(info["arrays"]) == {a.name for a in FORMAT.arrays}
        assert set(info) >= {"bufferBytes", "compressionRatio", "fractionOfBsp", "manifestSha256", "generator"}


# --------------------------------------------------------------------------------------------
# sample, help, version


def test_sample_map_deterministic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sub" / "sample.bsp"
    assert main(["sample", "-o", str(out)]) == 0
    assert "sample map" in _one_line(capsys.readouterr().err)
    first = out.read_bytes()
    mtime = out.stat().st_mtime_ns
    assert main(["sample", "-o", str(out)]) == 0
    assert out.read_bytes() == first and out.stat().st_mtime_ns == mtime  # unchanged, not rewritten
    other = tmp_path / "other.bsp"
    assert main(["sample", "-o", str(other)]) == 0
    assert other.read_bytes() == first == sample_map_bytes()
    out.write_bytes(b"stale")
    assert main(["sample", "-o", str(out)]) == 0
    assert out.read_bytes() == first
    # And it builds, and looks up as its ground truth says.
    capsys.readouterr()
    assert main(["build", str(out), "-o", str(tmp_path / "sc"), "-q"]) == 0
    m = sample_map()
    points = np.array([[128.0, 256.0, 100.0], [1280.0, 256.0, 100.0], [700.0, 250.0, 60.0]])
    np.save(tmp_path / "p.npy", points)
    assert main(["lookup", str(tmp_path / "sc"), str(tmp_path / "p.npy"), "-o", str(tmp_path / "r.npz")]) == 0
    got = np.load(tmp_path / "r.npz")
    for i, p in enumerate(points):
        expected = m.ambient_at(p, "hdr")
        assert expected is not None
        np.testing.assert_array_equal(got["cube"][i], np.asarray(expected).astype(np.float32))


def test_sample_default_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["sample"]) == 0
    assert (tmp_path / "leafcube_sample.bsp").read_bytes() == sample_map_bytes()


def test_python_m_leafcube_help() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "leafcube", "--help"], capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: leafcube")
    for command in ("build", "lookup", "inspect", "replay", "sample"):
        assert command in done.stdout
    done = subprocess.run(
        [sys.executable, "-m", "leafcube", "build", "--help"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0 and "--out-root" in done.stdout and "--check" in done.stdout


def test_python_m_leafcube_error_exit_code(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "leafcube", "inspect", str(tmp_path / "missing.bsp")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2 and done.stdout == ""
    assert _one_line(done.stderr).startswith("leafcube: missing.bsp: cannot open")


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"leafcube {__version__}"


def test_version_console_script() -> None:
    script = Path(sys.executable).with_name("leafcube")
    if not script.exists():
        pytest.skip(f"console script not installed next to {sys.executable}")
    done = subprocess.run([str(script), "--version"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == f"leafcube {__version__}"


def test_no_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main([])
    assert info.value.code == 2
    assert "usage" in capsys.readouterr().err
