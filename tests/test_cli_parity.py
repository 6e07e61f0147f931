"""``leafcube lookup`` and ``client/bin/trace.mjs`` accept the same things and answer alike (issue 12).

Both command lines run as a user runs them (the ``leafcube`` console script, ``node client/bin/trace.mjs``) on
the built-in sample map (``leafcube sample``, ``leafcube build``):

- the same points as a .npy (several dtypes and orders), as raw little-endian float64 and as ``--point X,Y,Z``
  give the same ``--json`` document in both: leaf, lit and solid exactly, the cubes bit-identical as float32
  values, the same local lights in the same order, scores to 1e-9 and the folded cube as float32 values;
- light styles by number and by targetname (``--off desk_lamp``, ``--style desk_lamp=a``, ``--on``, values,
  patterns) in command-line order, then ``--time``: the same 64 style values and the same lighting;
- the refusals (a negative or non-finite time, an unknown targetname, points files neither reads, bad
  ``--point`` values) are exit 2 and one line on stderr in both, with nothing on stdout.
"""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import ROOT, require_node
from leafcube.reference.lighting import pattern_value, style_values
from leafcube.sidecar.format import BUILTIN_PATTERNS
from leafcube.sidecar.read import read_sidecar
from leafcube.verify.replay import replay
from leafcube.verify.trace import read_trace

TRACE_JS = ROOT / "client" / "bin" / "trace.mjs"
LEAFCUBE = Path(sys.executable).with_name("leafcube")


def _leafcube() -> list[str]:
    return [str(LEAFCUBE)] if LEAFCUBE.exists() else [sys.executable, "-m", "leafcube"]


class Sample:
    """The sample map, its sidecar and a point set, made once."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.bsp = root / "sample.bsp"
        self.sidecar = root / "sample"
        for args in (["sample", "-o", str(self.bsp)], ["build", str(self.bsp), "-o", str(self.sidecar), "-q"]):
            done = subprocess.run([*_leafcube(), *args], capture_output=True, text=True, timeout=120)
            assert done.returncode == 0, done.stderr
        sidecar = read_sidecar(self.sidecar)
        self.manifest = sidecar.manifest
        arrays = sidecar.arrays
        bounds = arrays.leafBounds.astype(np.float64)
        lo, hi = bounds[:, :3].min(axis=0), bounds[:, 3:].max(axis=0)
        rng = np.random.default_rng(12)
        lights = arrays.lightParams[:, :3].astype(np.float64)
        planes = arrays.planes.astype(np.float64)
        on_planes = rng.uniform(lo, hi, size=(len(planes), 3))
        for i, (nx, ny, nz, dist) in enumerate(planes):  # exactly on the axial planes (ties go front)
            axis = int(np.argmax(np.abs([nx, ny, nz])))
            if abs([nx, ny, nz][axis]) == 1.0:
                on_planes[i, axis] = dist * [nx, ny, nz][axis]
        self.finite = np.concatenate(
            [
                rng.uniform(lo, hi, size=(160, 3)),
                lights + rng.uniform(-24, 24, size=lights.shape),  # near every light: local lights and folding
                on_planes,
                [[128.0, 256.0, 100.0], [1280.0, 256.0, 100.0], [700.0, 250.0, 60.0]],
                [[1e6, 0.0, 0.0], [-1e6, -1e6, -1e6], [0.0, 0.0, 1e5]],  # far outside: solid
            ]
        )
        self.points = np.concatenate([self.finite, [[np.nan, 0.0, 0.0], [np.inf, 1.0, 2.0], [0.0, -np.inf, 0.0]]])
        self.raw = root / "points.f64"
        self.points.astype("<f8").tofile(self.raw)
        self.npy = root / "points.npy"
        np.save(self.npy, self.points)

    def lookup_command(self, *args: str) -> list[str]:
        return [*_leafcube(), "lookup", str(self.sidecar), *args]

    def trace_command(self, *args: str) -> list[str]:
        return [require_node(), str(TRACE_JS), str(self.sidecar), *args]

    def lookup(self, *args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(self.lookup_command(*args), capture_output=True, text=True, timeout=300)

    def trace(self, *args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(self.trace_command(*args), capture_output=True, text=True, timeout=300)

    def both(self, *args: str) -> tuple[subprocess.CompletedProcess[str], subprocess.CompletedProcess[str]]:
        """``leafcube lookup`` and ``trace.mjs`` with the same arguments, run side by side."""
        commands = (self.lookup_command(*args), self.trace_command(*args))
        procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in commands]
        done = []
        for command, proc in zip(commands, procs, strict=True):
            out, err = proc.communicate(timeout=300)
            done.append(subprocess.CompletedProcess(command, proc.returncode, out, err))
        return done[0], done[1]


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> Sample:
    require_node()
    return Sample(tmp_path_factory.mktemp("cli-parity"))


def _point_options(points: np.ndarray) -> list[str]:
    """--point options giving exactly these float64 values (repr is the shortest exact decimal)."""
    return [f"--point={','.join(repr(float(v)) for v in p)}" for p in points]


def _json(done: subprocess.CompletedProcess[str]) -> dict[str, Any]:
    assert done.returncode == 0, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    document: dict[str, Any] = json.loads(done.stdout)
    return document


def _f32(values: Any) -> np.ndarray:
    """JSON numbers (null: NaN) as float32, for a bit comparison."""
    return np.array([np.nan if v is None else v for v in np.ravel(np.array(values, dtype=object))], dtype=np.float32)


def _assert_same(py: dict[str, Any], js: dict[str, Any], points: np.ndarray) -> None:
    """The two --json documents agree field for field (and describe ``points``)."""
    assert list(py) == list(js)
    assert py["count"] == js["count"] == len(points)
    assert py["lighting"] is js["lighting"] is True  # the sample sidecar has world lights
    assert py["time"] == js["time"]
    assert np.array_equal(np.array(py["styleValues"]), np.array(js["styleValues"]))
    for i, (p, j) in enumerate(zip(py["points"], js["points"], strict=True)):
        where = f"point {i} {points[i].tolist()}"
        assert list(p) == list(j), where
        assert set(p) >= {"position", "leaf", "lit", "cube", "lights", "scores", "litCube"}, where
        want = [None if not np.isfinite(v) else float(v) for v in points[i]]
        assert p["position"] == j["position"] == want, where
        assert p["leaf"] == j["leaf"] and p["lit"] is j["lit"], where
        if "solid" in p:
            assert p["solid"] is j["solid"], where
        for key in ("cube", "litCube"):
            assert len(p[key]) == len(j[key]) == 6 and all(len(face) == 3 for face in p[key]), where
            a, b = _f32(p[key]), _f32(j[key])
            assert np.array_equal(a.view(np.uint32), b.view(np.uint32)), (where, key, a, b)
            assert np.array_equal(a, np.array(p[key], dtype=np.float64).ravel()), where  # float32 values exactly
        assert p["lights"] == j["lights"], where
        np.testing.assert_allclose(p["scores"], j["scores"], rtol=1e-9, atol=0, err_msg=where)


# --------------------------------------------------------------------------------------------
# The same points in three forms


def test_points_as_npy_raw_and_point_options_agree(sample: Sample) -> None:
    py, js = (_json(done) for done in sample.both(str(sample.npy), "--json"))
    _assert_same(py, js, sample.points)
    # The document says what the sidecar holds: the default style values, somewhere solid, lights chosen.
    assert py["styleValues"] == style_values(sample.manifest.light_styles).tolist()
    assert any(p["solid"] for p in py["points"]) and not all(p["solid"] for p in py["points"])
    assert any(p["lights"][0] >= 0 for p in py["points"]) and any(p["lit"] for p in py["points"])
    assert any(p["litCube"] != p["cube"] for p in py["points"])  # some light is folded in
    # Raw float64: the same document in both.
    for done in sample.both(str(sample.raw), "--json"):
        assert _json(done) == py
    # --point: the finite points, the same answers.
    finite = {"count": len(sample.finite), "points": py["points"][: len(sample.finite)]}
    options = _point_options(sample.finite)
    for done in sample.both(*options, "--json"):
        got = _json(done)
        assert {"count": got["count"], "points": got["points"]} == finite
    # A file then --point values (one starting with '-', given as a separate argument).
    extra = ["--point", "-100,-200,-300", "--point", " 128 , 256 , 100 "]
    py, js = (_json(done) for done in sample.both(str(sample.raw), *extra, "--json"))
    _assert_same(py, js, np.concatenate([sample.points, [[-100.0, -200.0, -300.0], [128.0, 256.0, 100.0]]]))


@pytest.mark.parametrize(
    ("dtype", "order", "version"),
    [("<f8", "F", (1, 0)), (">f8", "C", (2, 0)), ("<f4", "C", (3, 0)), ("<i4", "C", (1, 0)), (">i2", "F", (1, 0)),
     ("<u2", "C", (1, 0)), ("<f2", "C", (1, 0)), ("<i8", "C", (1, 0)), ("|u1", "C", (1, 0)), ("|i1", "C", (1, 0))],
)  # fmt: skip
def test_npy_dtypes_orders_and_versions_agree(
    dtype: str, order: str, version: tuple[int, int], sample: Sample, tmp_path: Path
) -> None:
    points = np.clip(np.round(sample.finite[:40] / 16), -100, 100)  # integers every dtype holds (u: >= 0)
    if dtype[1] == "u":
        points = np.abs(points)
    array = np.asarray(points.astype(dtype), order=order)
    path = tmp_path / "points.npy"
    with open(path, "wb") as stream:
        np.lib.format.write_array(stream, array, version=version)
    assert path.read_bytes()[6:8] == bytes(version)
    py, js = (_json(done) for done in sample.both(str(path), "--json"))
    _assert_same(py, js, points)
    assert py == _json(sample.lookup(*_point_options(points), "--json"))


# --------------------------------------------------------------------------------------------
# Light styles by number and targetname, then --time


STYLE_CASES = [
    [],
    ["--off", "desk_lamp"],
    ["--style", "desk_lamp=a"],
    ["--off", "desk_lamp", "--on", "desk_lamp"],
    ["--style", "desk_lamp=0.5"],
    ["--style=desk_lamp=2.75", "--off", "10"],
    ["--on", "10", "--style", "10=az", "--time", "0.35"],
    ["--time", "1.25"],
    ["--time=0"],
    ["--time", "7.05", "--style", "32=abcdefghij"],
    ["--off", "32", "--on", "32", "--style", "10=m"],
    ["--on", "63", "--on", "2", "--time", "3.3"],  # 63: the testing style, whose default is 'a'
    ["--style", "5=z", "--style", "5=a", "--on", "40", "--time", "12345.678"],
]


@pytest.mark.parametrize("options", STYLE_CASES, ids=[" ".join(c) or "defaults" for c in STYLE_CASES])
def test_light_styles_agree(options: list[str], sample: Sample) -> None:
    py, js = (_json(done) for done in sample.both(str(sample.raw), *options, "--json"))
    _assert_same(py, js, sample.points)
    values = py["styleValues"]
    frame = int(np.floor(3.3 * 10))  # the one case below that animates
    expected = {  # a few values, as LightStyles gives them
        "--off desk_lamp": {32: 0.0},
        "--style desk_lamp=a": {32: 0.0},
        "--off desk_lamp --on desk_lamp": {32: 1.0},
        "--style desk_lamp=0.5": {32: 0.5},
        "--style=desk_lamp=2.75 --off 10": {32: 2.75, 10: 0.0},
        "--on 63 --on 2 --time 3.3": {63: 0.0, 2: pattern_value(BUILTIN_PATTERNS[2][frame % len(BUILTIN_PATTERNS[2])])},
    }.get(" ".join(options), {})
    for style, value in expected.items():
        assert values[style] == value, (style, values[style], value)


def test_desk_lamp_off_changes_the_lighting(sample: Sample) -> None:
    """The targetname really switches the light: the lamp's style is 0 and the lighting near it changes."""
    on = _json(sample.lookup(str(sample.raw), "--json"))
    off = _json(sample.lookup(str(sample.raw), "--off", "desk_lamp", "--json"))
    by_name = _json(sample.lookup(str(sample.raw), "--style", "desk_lamp=a", "--json"))
    by_number = _json(sample.lookup(str(sample.raw), "--off", "32", "--json"))
    assert off == by_name == by_number != on
    assert on["styleValues"][32] == 1.0 and off["styleValues"][32] == 0.0


def test_a_trace_with_targetname_styles_replays(sample: Sample, tmp_path: Path) -> None:
    """trace.mjs with the same options writes a trace that replays against the BSP (and --json beside it)."""
    out = tmp_path / "trace.msgpack"
    done = sample.trace(str(sample.npy), "-o", str(out), "--off", "desk_lamp", "--time", "0.5", "--json")
    document = _json(done)
    trace = read_trace(out)
    assert trace.count == len(sample.points) and trace.lighting is not None
    assert trace.lighting.style_values[0].tolist() == document["styleValues"]
    report = replay(sample.bsp, trace)
    assert report.ok, report


# --------------------------------------------------------------------------------------------
# Refusals: exit 2, one line, nothing on stdout, in both


def _bad_points(root: Path) -> dict[str, Path]:
    files: dict[str, Path] = {}

    def add(name: str, data: bytes) -> None:
        files[name] = root / name
        files[name].write_bytes(data)

    add("text.npy", b"1 2 3\n4 5 6\n")
    add("text.txt", b"1.0 2.0 3.0\n4.0 5.0 6.0\n7.0 8.0 9.0\n")  # 36 bytes: text, not raw float64
    add("raw-named.npy", np.zeros((2, 3)).tobytes())  # raw float64 named .npy: refused
    add("odd.f64", bytes(25))
    add("pickle.bin", pickle.dumps([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]))
    with open(root / "npz.bin", "wb") as stream:
        np.savez(stream, points=np.zeros((2, 3)))
    files["npz.bin"] = root / "npz.bin"
    for name, array in (
        ("shape.npy", np.zeros((4, 2))),
        ("complex.npy", np.zeros((2, 3), dtype=np.complex128)),
        ("bool.npy", np.zeros((2, 3), dtype=bool)),
        ("longdouble.npy", np.zeros((2, 3), dtype=np.longdouble)),
        ("structured.npy", np.zeros(2, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])),
    ):
        np.save(root / name, array)
        files[name] = root / name
    with open(root / "object.npy", "wb") as stream:
        np.save(stream, np.array([[1, 2, None]], dtype=object), allow_pickle=True)
    files["object.npy"] = root / "object.npy"
    np.save(root / "truncated.npy", np.zeros((10, 3)))
    (root / "truncated.npy").write_bytes((root / "truncated.npy").read_bytes()[:-8])
    files["truncated.npy"] = root / "truncated.npy"
    np.save(root / "extra.npy", np.zeros((10, 3)))
    (root / "extra.npy").write_bytes((root / "extra.npy").read_bytes() + b"\0")
    files["extra.npy"] = root / "extra.npy"
    header = b"{'descr': '<f8', 'fortran_order': False, 'shape': (1, 3), 'evil': __import__('os')}"
    add("header.npy", b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header + bytes(24))
    add("version.npy", b"\x93NUMPY\x04\x00" + bytes(40))
    files["folder"] = root / "folder"
    files["folder"].mkdir()
    files["missing"] = root / "missing.f64"
    return files


REFUSALS: dict[str, tuple[list[str], str]] = {
    "negative time": (["--time", "-1"], "a negative time is refused"),
    "negative fraction": (["--time=-0.001"], "a negative time is refused"),
    "negative exponent": (["--time", "-1e3"], "a negative time is refused"),
    "infinite time": (["--time", "1e400"], "not a finite number of seconds"),
    "inf": (["--time", "inf"], "not a finite number of seconds"),
    "nan": (["--time", "nan"], "not a finite number of seconds"),
    "overflowing frame": (["--time", "1.7e308"], "not a finite number of seconds"),
    "hex time": (["--time", "0x10"], "not a finite number of seconds"),
    "unknown targetname": (["--off", "desk_lampp"], 'no light style has the targetname "desk_lampp"'),
    "unknown in --style": (["--style", "nobody=a"], 'no light style has the targetname "nobody"'),
    "unknown in --on": (["--on", "Desk_Lamp"], 'no light style has the targetname "Desk_Lamp"'),
    "style 64": (["--on", "64"], "style 64 is not in 0..63"),
    "no value": (["--style", "32="], "expected STYLE=PATTERN or STYLE=VALUE"),
    "negative value": (["--style", "desk_lamp=-1"], "expected a pattern of 'a'..'z' or a finite number >= 0"),
    "upper case pattern": (["--style", "32=mM"], "expected a pattern"),
    "underscore value": (["--style", "32=1_0"], "expected a pattern"),
    "bad point": (["--point", "1,2"], "expected X,Y,Z, three finite numbers"),
    "nan point": (["--point", "nan,0,0"], "expected X,Y,Z"),
    "huge point": (["--point", "1e999,0,0"], "expected X,Y,Z"),
}


@pytest.mark.parametrize("case", sorted(REFUSALS))
def test_option_refusals_agree(case: str, sample: Sample) -> None:
    options, words = REFUSALS[case]
    for done, prefix in zip(sample.both(str(sample.raw), *options, "--json"), ("leafcube: ", "trace: "), strict=True):
        assert done.returncode == 2, (done.args, done.stderr)
        assert done.stdout == ""
        lines = done.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith(prefix) and "Traceback" not in done.stderr, done.stderr
        assert words in lines[0], lines[0]


POINTS_REFUSALS = {
    "text.npy": "a text file, not a .npy array",
    "text.txt": "a text file, neither a .npy array nor raw float64 points",
    "raw-named.npy": "a binary file, not a .npy array",
    "odd.f64": "25 bytes is not a multiple of 24",
    "pickle.bin": "a Python pickle",
    "npz.bin": "an .npz archive",
    "shape.npy": "of shape (4, 2)",
    "complex.npy": "array of shape (2, 3)",
    "bool.npy": "array of shape (2, 3)",
    "longdouble.npy": "array of shape (2, 3)",
    "structured.npy": "array of shape (2,)",
    "object.npy": "holds Python objects",
    "truncated.npy": "the .npy file is truncated",
    "extra.npy": "has 1 bytes after its array",
    "header.npy": "a damaged .npy header",
    "version.npy": ".npy format version 4.0 is not read",
    "folder": "",
    "missing": "",
}


def test_points_file_refusals_agree(sample: Sample, tmp_path: Path) -> None:
    files = _bad_points(tmp_path)
    assert set(files) == set(POINTS_REFUSALS)
    for name, path in files.items():
        for done, prefix in zip(sample.both(str(path), "--json"), ("leafcube: ", "trace: "), strict=True):
            assert done.returncode == 2, (name, done.args, done.stderr)
            assert done.stdout == "", name
            lines = done.stderr.splitlines()
            assert len(lines) == 1 and lines[0].startswith(prefix) and "Traceback" not in done.stderr, done.stderr
            assert str(path) in lines[0] and POINTS_REFUSALS[name] in lines[0], lines[0]
            if name not in ("folder", "missing", "version.npy"):
                assert "(N, 3) array of integers or floats" in lines[0] and "raw little-endian float64" in lines[0]


def test_usage_refusals_agree(sample: Sample) -> None:
    """No points, and nothing to write: one line and exit 2 in both."""
    for args, words in (([], "no points"), ([str(sample.raw)], "nothing to write")):
        for done in sample.both(*args):
            assert done.returncode == 2, done.stderr
            assert len(done.stderr.splitlines()) == 1 and words in done.stderr, done.stderr


def test_a_closed_stdout_ends_both_quietly(sample: Sample, tmp_path: Path) -> None:
    """``... --json | head -1``: exit 141 and nothing on stderr, in both (the reader gone before the first write)."""
    many = tmp_path / "many.f64"
    np.tile(sample.finite, (100, 1)).astype("<f8").tofile(many)
    for command in (sample.lookup_command(str(many), "--json"), sample.trace_command(str(many), "--json")):
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert proc.stdout is not None and proc.stderr is not None
        proc.stdout.close()
        err = proc.stderr.read()
        assert proc.wait(timeout=300) == 141, (command, err)
        assert err == "", err
