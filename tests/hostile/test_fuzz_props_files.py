"""Property-based fuzzing of the static-prop file readers (hypothesis, deterministic, fixed budget):
the pakfile zip (lump 40), baked-lighting .vhv files, .vtx strip groups, and collect_baked over a
pakfile of mutated .vhv files.

Seeds are designed files (every zip method, both strip-group header sizes) and, when present, real
ones (itemtest's and elc_servers' .vhv files, the shared models' .vtx files). Each case overwrites
ints at chosen offsets with interesting values, flips bytes, or truncates. For every case the reader
either returns or raises a BspFormatError, nothing else, allocating at most 64 MiB; collect_baked
never raises (a bad file is a refusal). ``derandomize=True``: every run the same cases. Longer,
coverage-guided runs: ``fuzz/fuzz_props_files.py`` (atheris).
"""

from __future__ import annotations

import io
import struct
import tracemalloc
import zipfile
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import SHARED_MAPS
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.mapflags import MapFlags
from leafcube.bsp.pakfile import Pakfile, open_pakfile
from leafcube.errors import BspFormatError
from leafcube.model.baked import collect_baked
from leafcube.model.vhv import parse_vhv
from leafcube.model.vtx import parse_vtx
from leafcube.testing.models import vhv_bytes, vtx_bytes

INTERESTING = (0, 1, -1, 2, 4, 7, 9, 25, 28, 33, 40, 512, 0x7FFF, 0xFFFF, 0x10000, 2**31 - 1, -(2**31))
PEAK = 64 << 20
SETTINGS: dict[str, Any] = {
    "derandomize": True,
    "database": None,
    "deadline": None,
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
}


def _zip(method: int) -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=method) as archive:
        archive.writestr("sp_hdr_0.vhv", vhv_bytes([(0, np.full((30, 4), 7, np.uint8))]))
        archive.writestr("materials/x.vmt", b"LightmappedGeneric {}" * 20)
    return out.getvalue()


def _real_vhv() -> list[bytes]:
    out = []
    for path, names in ((SHARED_MAPS / "itemtest.bsp", ("sp_2.vhv", "sp_hdr_5.vhv")),
                        (SHARED_MAPS.parent / "props" / "maps" / "elc_servers.bsp", ("sp_hdr_0.vhv",))):  # fmt: skip
        if path.is_file():
            with BspFile(path) as bsp:
                pak = open_pakfile(bsp)
                out += [pak.read(n, limit=1 << 24) for n in names]
    return out


def _real_vtx() -> list[bytes]:
    models = SHARED_MAPS.parent / "props" / "models"
    names = ("props/computer_cabinet01/computer_cabinet01b.dx80.vtx", "platform.dx90.vtx")
    return [(models / n).read_bytes() for n in names if (models / n).is_file()]


SEEDS: dict[str, list[bytes]] = {
    "zip": [_zip(zipfile.ZIP_STORED), _zip(zipfile.ZIP_DEFLATED), _zip(zipfile.ZIP_LZMA), _zip(zipfile.ZIP_BZIP2)],
    "vhv": [vhv_bytes([(0, np.zeros((5, 4), np.uint8)), (1, np.zeros((3, 4), np.uint8))]), *_real_vhv()],
    "vtx": [vtx_bytes([[[[[3, 4]], [[2]]]]]), vtx_bytes([[[[[5, 6]]]]], sg_size=33), *_real_vtx()],
}
RAN: dict[str, int] = {"zip": 0, "vhv": 0, "vtx": 0, "baked": 0, "refused": 0}


@st.composite
def mutated(draw: st.DrawFn, kind: str) -> bytes:
    """A seed of ``kind`` with 1..6 edits: an interesting int32 or uint16 at an offset (near the start
    half of the time, where the headers are), a random byte, or a truncation."""
    data = bytearray(draw(st.sampled_from(SEEDS[kind])))
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(("int32", "uint16", "byte", "truncate")))
        near = draw(st.booleans())
        limit = min(len(data), 256) if near else len(data)
        if limit < 4:
            break
        at = draw(st.integers(0, limit - 4))
        if op == "int32":
            struct.pack_into("<i", data, at, draw(st.sampled_from(INTERESTING)))
        elif op == "uint16":
            struct.pack_into("<H", data, at, draw(st.sampled_from(INTERESTING)) & 0xFFFF)
        elif op == "byte":
            data[at] = draw(st.integers(0, 255))
        else:
            del data[at:]
    return bytes(data)


def _bounded(run: Callable[[], object]) -> None:
    """``run`` returns or raises BspFormatError, allocating at most :data:`PEAK` bytes."""
    tracemalloc.start()
    try:
        try:
            run()
        except BspFormatError:
            RAN["refused"] += 1
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < PEAK, f"{peak} bytes allocated"


def _read_all(data: bytes) -> None:
    pak = Pakfile.from_bytes(data, where="fuzz: lump 40 (pakfile)")
    for name in pak.names:
        try:
            pak.read(name, limit=1 << 20)
        except BspFormatError:
            RAN["refused"] += 1


@settings(max_examples=300, **SETTINGS)
@given(data=mutated("zip"))
def test_fuzz_pakfile(data: bytes) -> None:
    RAN["zip"] += 1
    _bounded(lambda: _read_all(data))


@settings(max_examples=300, **SETTINGS)
@given(data=mutated("vhv"))
def test_fuzz_vhv(data: bytes) -> None:
    RAN["vhv"] += 1
    _bounded(lambda: parse_vhv(data, where="fuzz.vhv"))


@settings(max_examples=300, **SETTINGS)
@given(data=mutated("vtx"))
def test_fuzz_vtx(data: bytes) -> None:
    RAN["vtx"] += 1
    _bounded(lambda: parse_vtx(data, where="fuzz.dx80.vtx"))


@settings(max_examples=100, **SETTINGS)
@given(files=st.lists(mutated("vhv"), min_size=1, max_size=3), vtx=mutated("vtx"))
def test_fuzz_collect_baked(files: list[bytes], vtx: bytes) -> None:
    """collect_baked over mutated .vhv files and a mutated .vtx never raises: every bad file is a
    refusal or a warning, and the rows stay consistent."""
    RAN["baked"] += 1
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as archive:
        for i, data in enumerate(files):
            archive.writestr(f"sp_hdr_{i}.vhv", data)
    model_files = {"models/m.dx80.vtx": vtx}
    result = collect_baked(
        flags=np.zeros(len(files), np.uint32),
        prop_models=np.zeros(len(files), np.int64),
        models=["models/m.mdl"],
        pakfile=Pakfile.from_bytes(out.getvalue(), where="fuzz: lump 40 (pakfile)"),
        map_flags=MapFlags(2, True),
        flavour="hdr",
        read_model_file=model_files.get,
    )
    assert result.props_baked + len(result.refused) == len(files)
    assert int(result.meshes[:, 2].sum()) == len(result.colors)


def test_fuzz_case_count(capsys: pytest.CaptureFixture[str]) -> None:
    """Runs last in this module: how many cases ran."""
    if RAN["zip"] == 0:
        pytest.skip("run with the fuzz tests")
    with capsys.disabled():
        print(
            f"\nprops-files fuzz: {RAN['zip']} pakfiles, {RAN['vhv']} .vhv, {RAN['vtx']} .vtx, "
            f"{RAN['baked']} collect_baked cases; {RAN['refused']} BspFormatErrors, 0 other outcomes"
        )
