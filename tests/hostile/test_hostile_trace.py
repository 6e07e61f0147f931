"""Hostile lookup traces (leafcube.verify.trace): mutated msgpack, wrong field types and sizes, deep
nesting, odd files. Each ends in a TraceError (through ``leafcube replay``: exit 2, one line), never
another exception, a hang or a huge allocation.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from designed_maps import build_rooms, write_map
from leafcube.cli import main
from leafcube.errors import TraceError
from leafcube.testing.trace import encode_trace
from leafcube.verify.trace import TraceIdentity, parse_trace, read_trace

N = 4
ARGS = ("ab" * 32, np.zeros((N, 3)), np.zeros(N, np.int32), np.ones(N, bool), np.zeros((N, 6, 3), np.float32))
IDENTITY = TraceIdentity("cd" * 32, "ef" * 32, "map.bsp", "hdr")
GOOD = encode_trace(*ARGS, identity=IDENTITY)  # trace 1.2
LEGACY = encode_trace(*ARGS)  # trace 1.0
FIELDS: dict[str, Any] = msgpack.unpackb(GOOD)
ODD_VALUES = [
    None,
    True,
    1.5,
    -1,
    2**64 - 1,
    "",
    "x" * 1000,
    b"",
    b"\0" * 7,
    [1, 2],
    {"a": 1},
    msgpack.ExtType(5, b"z"),
]


def test_the_good_trace_parses() -> None:
    assert parse_trace(GOOD, "t").count == N
    assert parse_trace(GOOD, "t").identity == IDENTITY
    assert parse_trace(LEGACY, "t").identity is None


@pytest.mark.parametrize("key", sorted(FIELDS))
@pytest.mark.parametrize("value", ODD_VALUES, ids=lambda v: type(v).__name__)
def test_every_field_with_every_odd_value(key: str, value: Any) -> None:
    obj = dict(FIELDS)
    obj[key] = value
    data = msgpack.packb(obj, use_bin_type=True)
    try:
        parse_trace(data, "t.msgpack")
    except TraceError as exc:
        message = str(exc)
        assert message.startswith("t.msgpack: ") and len(message) < 300 and "\n" not in message


@pytest.mark.parametrize(
    ("data", "words"),
    [
        (b"", "not a msgpack trace"),
        (b"\x91" * 100_000, "not a msgpack trace"),  # 100,000 nested arrays
        (b"\xdd\xff\xff\xff\xff", "not a msgpack trace"),  # an array claiming 4 billion items
        (b"\xc6\xff\xff\xff\xff", "not a msgpack trace"),  # a 4 GiB bin in 5 bytes
        (b"\x81\x92\x01\x02\x03", "not a msgpack trace"),  # a map keyed by an array
        (b"\xd6\xff\x00\x00\x00\x01" * 2, "not a msgpack trace"),  # trailing data
        (GOOD + b"\x00", "not a msgpack trace"),
        (msgpack.packb([1, 2]), "expected a msgpack map"),
        (msgpack.packb({**FIELDS, "formatVersion": "1"}), "formatVersion"),
        (msgpack.packb({**FIELDS, "formatVersion": "2.0"}), "this reader reads 1.x"),
        (msgpack.packb({**FIELDS, "manifestSha256": "AB" * 32}), "manifestSha256"),
        (msgpack.packb({**FIELDS, "count": 2**64 - 1}), "positions: expected"),
        (msgpack.packb({**FIELDS, "count": N + 1}), f"for {N + 1} lookups"),
        (msgpack.packb({**FIELDS, "bufferSha256": "AB" * 32}), "bufferSha256: expected a string matching"),
        (msgpack.packb({**FIELDS, "sourceSha256": b"\0" * 32}), "sourceSha256: expected a string, found b"),
        (msgpack.packb({**FIELDS, "sourceFileName": ""}), "sourceFileName: expected 1 to 1024 characters, found 0"),
        (msgpack.packb({**FIELDS, "sourceFileName": "x" * 5000}), "sourceFileName: expected 1 to 1024 characters"),
        (msgpack.packb({**FIELDS, "flavour": "HDR"}), "flavour: expected 'hdr', 'ldr' or nil"),
        (msgpack.packb({**FIELDS, "flavour": True}), "flavour: expected 'hdr', 'ldr' or nil"),
        (msgpack.packb({**FIELDS, "flavour": [1]}), "flavour: expected 'hdr', 'ldr' or nil"),
        (msgpack.packb({k: v for k, v in FIELDS.items() if k != "flavour"}), "come together: missing flavour"),
        (
            msgpack.packb({k: v for k, v in FIELDS.items() if k not in ("bufferSha256", "sourceSha256")}),
            "missing bufferSha256, sourceSha256",
        ),
        (msgpack.packb(msgpack.unpackb(LEGACY) | {"formatVersion": "1.2"}), "formatVersion 1.2 needs the sidecar's"),
        (msgpack.packb(msgpack.unpackb(LEGACY) | {"formatVersion": "1.17"}), "missing bufferSha256, sourceSha256"),
    ],
)
def test_malformed_traces(data: bytes, words: str) -> None:
    with pytest.raises(TraceError, match=words):
        parse_trace(data, "t")


@settings(
    max_examples=1500,
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    edits=st.lists(st.tuples(st.integers(0, len(GOOD) - 1), st.integers(0, 255)), min_size=1, max_size=6),
    cut=st.none() | st.integers(0, len(GOOD)),
)
def test_mutated_traces_parse_or_raise_trace_error(edits: list[tuple[int, int]], cut: int | None) -> None:
    data = bytearray(GOOD)
    for at, value in edits:
        data[at] = value
    try:
        trace = parse_trace(bytes(data[:cut]), "t")
    except TraceError:
        return
    assert trace.positions.shape == (trace.count, 3) and trace.cube.shape == (trace.count, 6, 3)


def test_replay_cli_on_hostile_trace_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bsp = write_map(tmp_path, build_rooms("indexed"))
    cases = {
        "garbage.msgpack": b"\x91" * 100_000,
        "wrong.msgpack": msgpack.packb({**FIELDS, "cube": b"\0" * 3}),
    }
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
    (tmp_path / "folder.msgpack").mkdir()
    os.mkfifo(tmp_path / "fifo.msgpack")  # opening it would block: refused before that
    for name in [*cases, "folder.msgpack", "fifo.msgpack", "missing.msgpack"]:
        code = main(["replay", str(bsp), str(tmp_path / name)])
        err = capsys.readouterr().err
        assert code == 2, (name, err)
        assert len(err.splitlines()) == 1 and name in err and "Traceback" not in err, err
    with pytest.raises(TraceError, match="regular file"):
        read_trace(tmp_path / "fifo.msgpack")
