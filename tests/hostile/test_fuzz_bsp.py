"""Property-based fuzzing of the BSP reader and the CLI (hypothesis, deterministic, fixed budget).

Headers, the lump directory, LZMA headers and lump bytes of the builder's maps and of real shared
maps are mutated; for every mutated file:

* ``build_in_memory`` either succeeds or raises a LeafcubeError, nothing else, within a time limit;
* when it succeeds the sidecar reads back (``decode_arrays`` + ``validate_indices``) and lookups at
  random, NaN and infinite points terminate;
* ``leafcube build`` on the same file returns 0 (built) or 2 (refused, one line on stderr) and prints no
  traceback (every fifth case ``leafcube inspect`` too); a sample of the files also goes through a real
  ``python -m leafcube build`` batch in a subprocess.

``derandomize=True`` makes every run the same cases; the last test checks (and prints) how many ran.
Longer, coverage-guided runs: ``make fuzz`` (fuzz/fuzz_bsp.py, atheris).
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import struct
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import ROOT, SHARED_MAPS, require_real_maps
from designed_maps import build_rooms
from leafcube.bsp import structs as s
from leafcube.build import build_in_memory
from leafcube.cli import main
from leafcube.errors import LeafcubeError
from leafcube.reference.lighting import compute_lighting
from leafcube.reference.lookup import lookup
from leafcube.sidecar.read import check_layout, decode_arrays, validate_indices
from leafcube.testing.sample import sample_map_bytes

# Examples per test, about 25 s together; LEAFCUBE_FUZZ_SCALE=10 runs ten times as many (still deterministic).
SCALE = float(os.environ.get("LEAFCUBE_FUZZ_SCALE", "1"))
BUDGET = {"designed": int(2500 * SCALE), "real": int(1500 * SCALE)}
TIME_LIMIT = 10  # seconds for one case (a build of the largest seed takes about 10 ms)
SAVE_EVERY = 25  # every so many cases, the file is kept for the subprocess batch at the end
REAL_SEEDS = ("mp_lobby_tf2.bsp", "l4d2_tooltextures.bsp", "test2_tf2.bsp", "edge/shack.360.bsp")
USED_LUMPS = (0, 1, 4, 5, 8, 10, 14, 15, 51, 52, 53, 54, 55, 56)

RAN: dict[str, int] = {"designed": 0, "real": 0, "built": 0, "refused": 0}


class Hang(BaseException):
    """A case ran past TIME_LIMIT (BaseException, so that no ``except Exception`` swallows it)."""


@contextlib.contextmanager
def time_limit(seconds: int) -> Iterator[None]:
    def on_alarm(signum: int, frame: FrameType | None) -> None:
        raise Hang(f"a case ran for more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


# --------------------------------------------------------------------------------------------
# Seeds and mutations


def _designed_seeds() -> dict[str, bytes]:
    return {
        "indexed": build_rooms("indexed").data,
        "indexed-lzma": build_rooms("indexed", compress=True).data,
        "per-leaf": build_rooms("per_leaf").data,
        "inline": build_rooms("inline").data,
        "l4d2": build_rooms("indexed", version=21, l4d2_order=True, compress=(5, 10, 52, 55)).data,
        "big-endian": build_rooms("indexed", big_endian=True, compress=(1, 56)).data,
        "sample-with-lights": sample_map_bytes(),  # world lights (v0), styles and a visibility lump
    }


def _lump_table(data: bytes) -> tuple[str, bool, list[tuple[int, int, int, int]]]:
    """(int byte order, L4D2 order, [(fileofs, filelen, version, fourCC)] * 64) of a seed."""
    order = ">" if data[:4] == b"PSBV" else "<"
    version, first = struct.unpack_from(order + "ii", data, 4)
    l4d2 = version == 21 and first == 0
    rows = []
    for i in range(s.HEADER_LUMPS):
        a, b, c, d = struct.unpack_from(order + "4i", data, 8 + 16 * i)
        rows.append((b, c, a, d) if l4d2 else (a, b, c, d))
    return order, l4d2, rows


# Record fields worth hitting, per lump: (record size, [(offset, struct format)]).
FIELDS: dict[int, tuple[int, list[tuple[int, str]]]] = {
    s.LUMP_PLANES: (20, [(0, "f"), (4, "f"), (8, "f"), (12, "f")]),
    s.LUMP_NODES: (32, [(0, "i"), (4, "i"), (8, "i")]),
    s.LUMP_LEAFS: (32, [(0, "i"), (4, "h"), (8, "h"), (14, "h")]),
    s.LUMP_MODELS: (48, [(36, "i"), (0, "f")]),
    51: (4, [(0, "H"), (2, "H")]),
    52: (4, [(0, "H"), (2, "H")]),
    55: (28, [(24, "B"), (3, "b")]),
    56: (28, [(24, "B"), (3, "b")]),
    s.LUMP_VISIBILITY: (4, [(0, "i")]),  # numclusters, then the row offsets, then the rows
}
# dworldlight_t version 0 (88 bytes; the version-1 seed is LZMA-compressed, so never field-mutated).
_WORLDLIGHT_FIELDS = [(0, "f"), (12, "f"), (24, "f"), (36, "i"), (40, "i"), (44, "i"), (48, "f"), (52, "f"),
                      (56, "f"), (60, "f"), (64, "f"), (72, "f"), (76, "i")]  # fmt: skip
FIELDS[s.LUMP_WORLDLIGHTS] = (88, _WORLDLIGHT_FIELDS)
FIELDS[s.LUMP_WORLDLIGHTS_HDR] = (88, _WORLDLIGHT_FIELDS)


def _real_seeds() -> dict[str, bytes]:
    found = {name: SHARED_MAPS / name for name in REAL_SEEDS}
    return {name: path.read_bytes() for name, path in found.items() if path.is_file()}


REAL = _real_seeds()
DESIGNED = _designed_seeds()
SEEDS = {"designed": DESIGNED, "real": REAL or DESIGNED}

INTERESTING = (0, 1, -1, 2, 3, 4, 16, 17, 20, 28, 32, 255, 256, 1035, 1036, 1037, 0x7FFF, 0x8000, 0xFFFF,
               0x10000, 2**31 - 1, -(2**31), 2**30)  # fmt: skip
FLOATS = (float("nan"), float("inf"), float("-inf"), 0.0, -0.0, 1e38, -1e38, 1e-45)


@st.composite
def mutated(draw: st.DrawFn, kind: str) -> tuple[str, bytes]:
    """A seed of SEEDS[kind] with 1 to 4 mutations, and a label saying which."""
    seeds = SEEDS[kind]
    name = draw(st.sampled_from(sorted(seeds)))
    data = bytearray(seeds[name])
    order, l4d2, rows = _lump_table(bytes(data))
    field_at = (1, 2, 0, 3) if l4d2 else (0, 1, 2, 3)  # on-disk slot of fileofs, filelen, version, fourCC
    used = [i for i in USED_LUMPS if rows[i][1] > 0]
    steps = []
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(
            st.sampled_from(
                ["entry"] * 6
                + ["field"] * 6
                + ["lump-int"] * 2
                + ["lump-float", "lump-bytes", "lzma", "lzma", "truncate", "append", "ident"]
            )
        )
        if kind == "entry":
            index = draw(st.sampled_from(USED_LUMPS) | st.integers(0, s.HEADER_LUMPS - 1))
            field = draw(st.integers(0, 3))
            other = rows[draw(st.sampled_from(used))]
            value = draw(
                st.sampled_from(
                    (*INTERESTING, len(data), len(data) - 4, len(data) + 4, *other[:2], other[0] + other[1])
                )
                | st.integers(-(2**31), 2**31 - 1)
                | st.integers(-64, 64).map(lambda d, v=rows[index][field]: v + d)
            )
            value = max(-(2**31), min(2**31 - 1, value))
            struct.pack_into(order + "i", data, 8 + 16 * index + 4 * field_at[field], value)
            steps.append(f"lump {index} field {field} = {value}")
        elif kind == "ident":
            offset = draw(st.integers(0, 7))
            data[offset] = draw(st.integers(0, 255))
            steps.append(f"byte {offset}")
        elif kind == "field":
            index = draw(st.sampled_from([i for i in FIELDS if i in used] or [s.LUMP_PLANES]))
            ofs, length = rows[index][:2]
            size, fields = FIELDS[index]
            if ofs < s.HEADER_SIZE or ofs + length > len(data) or data[ofs : ofs + 4] == b"LZMA" or length < size:
                continue
            record = draw(st.integers(0, length // size - 1))
            offset, fmt = draw(st.sampled_from(fields))
            at = ofs + record * size + offset
            if fmt == "f":
                value: Any = draw(st.sampled_from(FLOATS) | st.floats(width=32))
            else:
                bits = 8 * struct.calcsize(fmt)
                low, high = (0, 2**bits - 1) if fmt.isupper() else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)
                value = draw(st.sampled_from([v for v in INTERESTING if low <= v <= high]) | st.integers(low, high))
            struct.pack_into(order + fmt, data, at, value)
            steps.append(f"lump {index} record {record} +{offset} = {value}")
        elif kind in ("lump-int", "lump-float", "lump-bytes", "lzma") and used:
            index = draw(st.sampled_from(used))
            ofs, length = rows[index][:2]
            if ofs < s.HEADER_SIZE or ofs + length > len(data):
                continue
            if kind == "lzma":
                if data[ofs : ofs + 4] != b"LZMA" or length < 17:
                    continue
                where = ofs + draw(st.sampled_from((4, 8, 12, 13)))
                if where == ofs + 12:
                    data[where] = draw(st.integers(0, 255))
                else:
                    value = draw(
                        st.sampled_from((0, 1, 2**31, 2**32 - 1, length, length * 64)) | st.integers(0, 2**32 - 1)
                    )
                    struct.pack_into("<I", data, where, value)
                steps.append(f"lzma header of lump {index} at +{where - ofs}")
                continue
            at = ofs + draw(st.integers(0, max(0, length - 4))) // 4 * 4
            if at + 4 > len(data):
                continue
            if kind == "lump-int":
                width = draw(st.sampled_from((2, 4)))
                value = draw(st.sampled_from(INTERESTING) | st.integers(-(2**31), 2**31 - 1))
                fmt = order + ("h" if width == 2 else "i")
                bound = 2 ** (8 * width - 1)
                struct.pack_into(fmt, data, at, max(-bound, min(bound - 1, value)))
            elif kind == "lump-float":
                struct.pack_into(order + "f", data, at, draw(st.sampled_from(FLOATS)))
            else:
                chunk = draw(st.binary(min_size=1, max_size=16))
                data[at : at + len(chunk)] = chunk
            steps.append(f"{kind} in lump {index} at {at}")
        elif kind == "truncate":
            cuts = sorted({0, 4, 8, 1036, len(data) - 1} | {r[0] for r in rows} | {r[0] + r[1] for r in rows})
            cut = draw(st.sampled_from([c for c in cuts if 0 <= c < len(data)]) | st.integers(0, len(data)))
            del data[cut:]
            steps.append(f"cut at {cut}")
            break  # offsets into a shorter file stop meaning anything
        elif kind == "append":
            data += draw(st.binary(max_size=64))
            steps.append("appended")
    return f"{name}: {'; '.join(steps)}", bytes(data)


# --------------------------------------------------------------------------------------------
# The property


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz-saved")


POINTS = np.concatenate(
    [
        np.random.default_rng(0).uniform(-20000, 20000, size=(300, 3)),
        [[np.nan, 0, 0], [0, np.nan, 0], [0, 0, np.nan], [np.inf, 0, 0], [-np.inf, np.inf, np.nan], [1e308, -1e308, 0]],
    ]
)


def check_one(label: str, data: bytes, scratch: Path, saved: Path, kind: str) -> None:
    RAN[kind] += 1
    number = RAN["designed"] + RAN["real"]
    path = scratch / f"{kind}.bsp"
    path.write_bytes(data)
    if number % SAVE_EVERY == 0:
        (saved / f"case{number:05d}.bsp").write_bytes(data)
    with time_limit(TIME_LIMIT):
        try:
            result = build_in_memory(path)
        except LeafcubeError as exc:
            message = str(exc)
            assert message.startswith(f"{path.name}: ") and "\n" not in message, (label, message)
            RAN["refused"] += 1
            built = False
        else:
            built = True
            RAN["built"] += 1
            files = result.files
            buffer = files.files[files.manifest.buffer.uri]
            arrays = decode_arrays(check_layout(files.manifest, label), buffer, label)
            validate_indices(arrays, label)
            got = lookup(arrays, POINTS)
            assert got.leaf.min() >= 0 and got.leaf.max() < len(arrays.leafBounds)
            assert not got.lit[-6:-1].any()  # NaN and infinite positions are unlit
            lit = compute_lighting(arrays, POINTS)
            assert arrays.lightParams is not None
            assert lit.lights.min() >= -1 and lit.lights.max() < len(arrays.lightParams)
            assert np.all(lit.lights[-6:-1] == -1)  # no lights at NaN or infinite positions
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(["build", str(path), "-o", str(scratch / f"{kind}-out"), "-q"])
        if number % 5 == 0:  # inspect reads the same lumps: the same outcome
            with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
                assert main(["inspect", str(path), "--json"]) == code, label
    assert code == (0 if built else 2), (label, code, err.getvalue())
    lines = err.getvalue().splitlines()
    assert "Traceback" not in err.getvalue()
    if not built:
        assert len(lines) == 1 and lines[0].startswith("leafcube: "), (label, lines)


FUZZ_SETTINGS: dict[str, Any] = {
    "derandomize": True,
    "database": None,
    "deadline": None,
    "print_blob": True,
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
}


@settings(max_examples=BUDGET["designed"], **FUZZ_SETTINGS)
@given(case=mutated("designed"))
def test_fuzz_designed_maps(case: tuple[str, bytes], scratch: Path, saved: Path) -> None:
    check_one(*case, scratch, saved, "designed")


@pytest.mark.skipif(not REAL, reason=f"no real seed maps in {SHARED_MAPS}")
@settings(max_examples=BUDGET["real"], **FUZZ_SETTINGS)
@given(case=mutated("real"))
def test_fuzz_real_maps(case: tuple[str, bytes], scratch: Path, saved: Path) -> None:
    check_one(*case, scratch, saved, "real")


def test_saved_cases_through_a_real_cli_batch(saved: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    """A sample of the fuzzed files, built by ``python -m leafcube build`` in a subprocess: a batch that
    goes on past every bad map, lists each failure, and never prints a traceback."""
    files = sorted(saved.glob("*.bsp"))
    if not files:
        pytest.skip("the fuzz tests did not run")
    out = tmp_path_factory.mktemp("fuzz-batch")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    batch = subprocess.run(
        [sys.executable, "-m", "leafcube", "build", *map(str, files), "--out-root", str(out), "-q"],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert batch.returncode in (0, 1), batch.stderr[-2000:]
    assert "Traceback" not in batch.stderr
    summary = [line for line in batch.stderr.splitlines() if line.startswith("built ")]
    assert len(summary) == 1, batch.stderr[-2000:]
    built = {p.name for p in out.iterdir()}
    failed = [f for f in files if f.stem not in built]
    assert f"built {len(files) - len(failed)} of {len(files)} maps" in summary[0]
    for f in failed:
        assert f"  {f}: {f.name}: " in batch.stderr, f
    # One refused file alone: exit 2 and one line.
    if failed:
        one = subprocess.run(
            [sys.executable, "-m", "leafcube", "build", str(failed[0]), "-o", str(out / "single")],
            capture_output=True, text=True, timeout=60, env=env,
        )  # fmt: skip
        assert one.returncode == 2 and len(one.stderr.splitlines()) == 1 and "Traceback" not in one.stderr


def test_fuzz_case_count(capsys: pytest.CaptureFixture[str]) -> None:
    """Runs last in this module: how many cases ran, and that the budget was spent."""
    if RAN["designed"] == 0:
        pytest.skip("run with the fuzz tests")
    with capsys.disabled():
        print(
            f"\nfuzz: {RAN['designed'] + RAN['real']} cases ({RAN['designed']} designed-map, {RAN['real']} real-map): "
            f"{RAN['built']} built, {RAN['refused']} refused with a LeafcubeError, 0 other outcomes"
        )
    assert RAN["designed"] >= BUDGET["designed"] * 0.9
    if REAL:
        require_real_maps()
        assert RAN["real"] >= BUDGET["real"] * 0.9
    assert RAN["built"] > 50 and RAN["refused"] > 500
