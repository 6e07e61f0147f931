"""Coverage-guided fuzzing of the static-prop file readers with atheris (libFuzzer for Python).

    python fuzz/fuzz_props_files.py --make-corpus DIR      write the seed corpus
    python fuzz/fuzz_props_files.py DIR [libFuzzer flags]  fuzz, e.g. -max_total_time=60 -timeout=10

A case's first byte picks the reader (0 the pakfile zip of lump 40, 1 a baked-lighting ``.vhv``,
2 a ``.vtx``, 3 collect_baked over a one-file pakfile of the rest as ``sp_hdr_0.vhv``); the rest is
the file. The property is that of tests/hostile/test_fuzz_props_files.py: the reader returns or
raises a BspFormatError whose message names the file on one line, and collect_baked never raises.
Anything else is a crash (``crash-*``); past ``-timeout`` a hang, past ``-rss_limit_mb`` an
over-allocation. Half the mutations write interesting ints into the first 256 bytes (the headers),
half are libFuzzer's own.
"""

from __future__ import annotations

import io
import random
import struct
import sys
import zipfile
from pathlib import Path

import atheris
import numpy as np

with atheris.instrument_imports():
    from leafcube.bsp.mapflags import MapFlags
    from leafcube.bsp.pakfile import Pakfile
    from leafcube.errors import BspFormatError
    from leafcube.model.baked import collect_baked
    from leafcube.model.vhv import parse_vhv
    from leafcube.model.vtx import parse_vtx

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared"
INTERESTING = (0, 1, -1, 2, 4, 7, 9, 25, 28, 33, 40, 512, 0x7FFF, 0xFFFF, 0x10000, 2**31 - 1, -(2**31))
WHERE = ("fuzz: lump 40 (pakfile)", "fuzz.vhv", "fuzz.dx80.vtx")


def _designed_vhv() -> bytes:
    out = bytearray(512)
    struct.pack_into("<iIIIIi", out, 0, 2, 0x1234, 4, 4, 8, 2)
    struct.pack_into("<iii", out, 40, 0, 5, 512)
    struct.pack_into("<iii", out, 68, 1, 3, 532)
    return bytes(out + b"\x80" * 32 + b"\0" * 480)


def make_corpus(folder: Path) -> None:
    """Designed and real seeds of every kind, each prefixed with its kind byte."""
    folder.mkdir(parents=True, exist_ok=True)
    seeds: dict[str, tuple[int, bytes]] = {"vhv-designed": (1, _designed_vhv())}
    for name, method in (("stored", zipfile.ZIP_STORED), ("deflate", zipfile.ZIP_DEFLATED), ("lzma", zipfile.ZIP_LZMA)):
        out = io.BytesIO()
        with zipfile.ZipFile(out, "w", compression=method) as archive:
            archive.writestr("sp_hdr_0.vhv", _designed_vhv())
        seeds[f"zip-{name}"] = (0, out.getvalue())
    seeds["baked-designed"] = (3, _designed_vhv())
    for path in sorted((SHARED / "props" / "models").rglob("*.vtx")) if (SHARED / "props").is_dir() else []:
        seeds[f"vtx-{path.name}"] = (2, path.read_bytes())
    for kind, data in seeds.values():
        assert 0 <= kind <= 3 and data
    for name, (kind, data) in seeds.items():
        (folder / name).write_bytes(bytes([kind]) + data)
    print(f"seed corpus: {len(seeds)} files in {folder}")


def _one_line(exc: BspFormatError, where: str) -> None:
    message = str(exc)
    if not message.startswith(where) or "\n" in message:
        raise AssertionError(f"message does not name the file on one line: {message!r}") from None


def test_one_input(case: bytes) -> None:
    if not case:
        return
    kind, data = case[0] % 4, case[1:]
    if kind == 3:
        out = io.BytesIO()
        with zipfile.ZipFile(out, "w") as archive:
            archive.writestr("sp_hdr_0.vhv", data)
        result = collect_baked(
            flags=np.zeros(1, np.uint32),
            prop_models=np.zeros(1, np.int64),
            models=["models/m.mdl"],
            pakfile=Pakfile.from_bytes(out.getvalue(), where=WHERE[0]),
            map_flags=MapFlags(2, True),
            flavour="hdr",
            read_model_file=lambda path: None,
        )
        if result.props_baked + len(result.refused) != 1:
            raise AssertionError("a present file was neither baked nor refused")
        return
    try:
        if kind == 0:
            pak = Pakfile.from_bytes(data, where=WHERE[0])
            for name in pak.names:
                try:
                    pak.read(name, limit=1 << 20)
                except BspFormatError as exc:
                    _one_line(exc, WHERE[0])
        elif kind == 1:
            parse_vhv(data, where=WHERE[1])
        else:
            parse_vtx(data, where=WHERE[2])
    except BspFormatError as exc:
        _one_line(exc, WHERE[kind])


def custom_mutator(data: bytes, max_size: int, seed: int) -> bytes:
    rng = random.Random(seed)
    if rng.random() < 0.5 or len(data) < 8:
        return atheris.Mutate(data, max_size)
    out = bytearray(data)
    for _ in range(rng.randint(1, 3)):
        at = 1 + rng.randrange(min(len(out), 257) - 4)
        struct.pack_into("<i", out, at, rng.choice((*INTERESTING, rng.randrange(-(2**31), 2**31))))
    return bytes(out[:max_size])


def main() -> None:
    if len(sys.argv) == 3 and sys.argv[1] == "--make-corpus":
        make_corpus(Path(sys.argv[2]))
        return
    atheris.Setup(sys.argv, test_one_input, custom_mutator=custom_mutator)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
