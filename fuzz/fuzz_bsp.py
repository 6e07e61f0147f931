"""Coverage-guided fuzzing of the BSP reader with atheris (libFuzzer for Python): ``make fuzz``.

    python fuzz/fuzz_bsp.py --make-corpus DIR      write the seed corpus (designed maps + small real maps)
    python fuzz/fuzz_bsp.py DIR [libFuzzer flags]  fuzz, e.g. -max_total_time=60 -timeout=10 -rss_limit_mb=2048

The property is that of tests/hostile/test_fuzz_bsp.py: ``build_in_memory`` either succeeds (and the
sidecar decodes, validates and answers lookups at random, NaN and infinite points) or raises a
LeafcubeError. Anything else is a crash that libFuzzer saves as ``crash-*`` (reproduce with
``python fuzz/fuzz_bsp.py crash-FILE``); a case past ``-timeout`` is a hang, a case past
``-rss_limit_mb`` an over-allocation. Half the mutations are structure-aware (lump directory entries,
record fields of the lumps leafcube reads, LZMA headers), half are libFuzzer's own byte mutations.
At the end libFuzzer prints ``Done N runs in S second(s)``: N cases ran clean.
"""

from __future__ import annotations

import os
import random
import struct
import sys
import tempfile
from pathlib import Path

import atheris
import numpy as np

with atheris.instrument_imports():
    from leafcube.bsp import structs as s
    from leafcube.build import build_in_memory
    from leafcube.errors import LeafcubeError
    from leafcube.reference.lighting import compute_lighting
    from leafcube.reference.lookup import lookup
    from leafcube.sidecar.read import check_layout, decode_arrays, validate_indices
    from leafcube.testing.sample import sample_map_bytes

ROOT = Path(__file__).resolve().parent.parent
SHARED_MAPS = Path(os.environ.get("LEAFCUBE_SHARED_MAPS", ROOT.parent / "shared" / "maps"))
REAL_SEEDS = ("mp_lobby_tf2.bsp", "l4d2_tooltextures.bsp", "test2_tf2.bsp", "edge/shack.360.bsp")
USED_LUMPS = (1, 4, 5, 8, 10, 14, 15, 51, 52, 53, 54, 55, 56)
RECORD = {1: 20, 4: 4, 5: 32, 10: 32, 14: 48, 15: 88, 51: 4, 52: 4, 54: 88, 55: 28, 56: 28}
INTERESTING = (0, 1, -1, 4, 16, 17, 28, 32, 1035, 1036, 0x7FFF, 0x8000, 0xFFFF, 0x10000, 2**31 - 1, -(2**31))
POINTS = np.concatenate(
    [np.random.default_rng(0).uniform(-20000, 20000, size=(64, 3)), [[np.nan, 0, 0], [np.inf, 0, 0], [0, -np.inf, 1]]]
)
SCRATCH = Path(tempfile.mkdtemp(prefix="leafcube-fuzz-")) / "case.bsp"


def make_corpus(folder: Path) -> None:
    """Designed maps in every layout, order and byte order, and the small real seed maps."""
    sys.path.insert(0, str(ROOT / "tests"))
    from designed_maps import build_rooms

    folder.mkdir(parents=True, exist_ok=True)
    designed = {
        "indexed": build_rooms("indexed"),
        "indexed-lzma": build_rooms("indexed", compress=True),
        "per-leaf": build_rooms("per_leaf"),
        "inline": build_rooms("inline"),
        "l4d2": build_rooms("indexed", version=21, l4d2_order=True, compress=(5, 10, 52, 55)),
        "big-endian": build_rooms("indexed", big_endian=True, compress=(1, 56)),
    }
    for name, built in designed.items():
        (folder / f"designed-{name}.bsp").write_bytes(built.data)
    (folder / "designed-sample-with-lights.bsp").write_bytes(sample_map_bytes())
    for name in REAL_SEEDS:
        path = SHARED_MAPS / name
        if path.is_file():
            (folder / f"real-{path.name}").write_bytes(path.read_bytes())
    print(f"seed corpus: {len(list(folder.glob('*.bsp')))} maps in {folder}")


def test_one_input(data: bytes) -> None:
    SCRATCH.write_bytes(data)
    try:
        result = build_in_memory(SCRATCH)
    except LeafcubeError as exc:
        message = str(exc)
        if not message.startswith(f"{SCRATCH.name}: ") or "\n" in message:
            raise AssertionError(f"message does not name the file on one line: {message!r}") from None
        return
    files = result.files
    arrays = decode_arrays(check_layout(files.manifest, "fuzz"), files.files[files.manifest.buffer.uri], "fuzz")
    validate_indices(arrays, "fuzz")
    got = lookup(arrays, POINTS)
    if got.leaf.min() < 0 or got.leaf.max() >= len(arrays.leafBounds) or got.lit[-3:].any():
        raise AssertionError("a lookup left the leaf range, or a NaN/infinite point was lit")
    lit = compute_lighting(arrays, POINTS)
    count = 0 if arrays.lightParams is None else len(arrays.lightParams)
    if lit.lights.min() < -1 or lit.lights.max() >= count or (lit.lights[-3:] != -1).any():
        raise AssertionError("a local light index left the light range, or a NaN/infinite point was lit")


def _structured(data: bytearray, rng: random.Random) -> None:
    """One mutation that knows the BSP layout (little-endian standard order is assumed; others still shuffle)."""
    if len(data) < s.HEADER_SIZE:
        return
    order = ">" if data[:4] == b"PSBV" else "<"
    index = rng.choice(USED_LUMPS) if rng.random() < 0.8 else rng.randrange(s.HEADER_LUMPS)
    entry = 8 + 16 * index
    ofs, length = struct.unpack_from(order + "ii", data, entry)
    roll = rng.random()
    if roll < 0.4:  # a directory field
        field = rng.randrange(4)
        value = rng.choice((*INTERESTING, len(data), len(data) - 4, ofs + length, rng.randrange(-(2**31), 2**31)))
        struct.pack_into(order + "i", data, entry + 4 * field, max(-(2**31), min(2**31 - 1, value)))
    elif roll < 0.85 and index in RECORD and length >= RECORD[index] and 0 < ofs <= len(data) - length:
        if data[ofs : ofs + 4] == b"LZMA":  # an LZMA header field
            where = ofs + rng.choice((4, 8, 13))
            struct.pack_into("<I", data, where, rng.choice((0, 1, 2**31, 2**32 - 1, length, rng.randrange(2**32))))
            return
        size = RECORD[index]
        at = ofs + rng.randrange(length // size) * size + rng.randrange(0, size - 3, 2)
        if index == 1 and rng.random() < 0.5:
            struct.pack_into(order + "f", data, at, rng.choice((float("nan"), float("inf"), -1e38, 0.0)))
        elif index in (51, 52):
            struct.pack_into(order + "H", data, at, rng.choice((0, 1, 16, 17, 0xFFFF, rng.randrange(0x10000))))
        else:
            struct.pack_into(order + "i", data, at, rng.choice((*INTERESTING, rng.randrange(-(2**31), 2**31))))
    else:  # a cut at a lump boundary
        cut = max(0, min(len(data), rng.choice((ofs, ofs + length, ofs + length // 2, s.HEADER_SIZE))))
        del data[cut:]


def custom_mutator(data: bytes, max_size: int, seed: int) -> bytes:
    rng = random.Random(seed)
    if rng.random() < 0.5:
        return atheris.Mutate(data, max_size)
    out = bytearray(data)
    for _ in range(rng.randint(1, 3)):
        _structured(out, rng)
    return bytes(out[:max_size])


def main() -> None:
    if len(sys.argv) == 3 and sys.argv[1] == "--make-corpus":
        make_corpus(Path(sys.argv[2]))
        return
    atheris.Setup(sys.argv, test_one_input, custom_mutator=custom_mutator)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
