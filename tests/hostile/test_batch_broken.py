"""A batch with many kinds of broken maps: every good map is built in full (byte-identical to a build
of it alone), each failure is listed once with its reason, an earlier sidecar of a map that is now
broken is left as it was, and nothing prints a traceback.
"""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from designed_maps import build_rooms, write_map
from leafcube.bsp import structs as s
from leafcube.cli import main
from leafcube.sidecar.read import read_sidecar
from leafcube.testing.builder import Lump, pack, write_bsp


def _cycle() -> bytes:
    built = build_rooms("indexed")
    nodes = built.nodes.copy()
    nodes[3]["children"][0] = 1
    lumps = dict(built.lumps)
    lumps[s.LUMP_NODES] = Lump(pack(nodes))
    return write_bsp(lumps, version=built.version)


def _bad_lzma() -> bytes:
    built = build_rooms("indexed", compress={s.LUMP_LEAFS})
    data = bytearray(built.data)
    ofs = struct.unpack_from("<i", data, 8 + 16 * s.LUMP_LEAFS)[0]
    data[ofs + 20 : ofs + 40] = b"\xee" * 20
    return bytes(data)


def _lying_lump() -> bytes:
    data = bytearray(build_rooms("indexed").data)
    struct.pack_into("<i", data, 8 + 16 * s.LUMP_PLANES + 4, 2**31 - 1)
    return bytes(data)


BROKEN: dict[str, tuple[bytes | None, str]] = {
    # name: (file bytes, or None for "no such file"; words of the reason)
    "b_truncated": (build_rooms("indexed").data[:700], "truncated"),
    "c_v22": (build_rooms("indexed", version=22).data, "unsupported BSP version 22"),
    "d_not_a_bsp": (b"PK\x03\x04" + bytes(2000), "not a Source BSP"),
    "e_cycle": (_cycle(), "reached twice"),
    "f_bad_lzma": (_bad_lzma(), "lump 10 (leafs)"),
    "g_lying_lump": (_lying_lump(), "file ends"),
    "h_missing": (None, "cannot open"),
    "i_empty": (b"", "0 bytes"),
}
GOOD = {
    "a_rooms": build_rooms("indexed").data,
    "j_inline": build_rooms("inline").data,
    "k_lzma": build_rooms("indexed", compress=True, version=21, l4d2_order=True).data,
}


@pytest.fixture
def batch(tmp_path: Path) -> tuple[list[Path], Path]:
    maps = tmp_path / "maps"
    maps.mkdir()
    paths = []
    for name in sorted({**BROKEN, **GOOD}):
        path = maps / f"{name}.bsp"
        data = GOOD[name] if name in GOOD else BROKEN[name][0]
        if data is not None:
            path.write_bytes(data)
        paths.append(path)
    (maps / "l_folder.bsp").mkdir()  # a directory named like a map
    paths.append(maps / "l_folder.bsp")
    return paths, tmp_path / "site"


def test_batch_with_broken_maps(
    batch: tuple[list[Path], Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    paths, root = batch
    # An earlier good sidecar for a map that is now broken must survive the failed rebuild.
    write_map(tmp_path, build_rooms("per_leaf"), "e_cycle.bsp")
    assert main(["build", str(tmp_path / "e_cycle.bsp"), "--out-root", str(root), "-q"]) == 0
    earlier = {p.name: p.read_bytes() for p in (root / "e_cycle").iterdir()}
    capsys.readouterr()

    assert main(["build", *map(str, paths), "--out-root", str(root)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.splitlines()
    total = len(paths)
    broken = [p for p in paths if p.stem not in GOOD]
    assert len(broken) == len(BROKEN) + 1
    # One progress line per map, in order.
    for n, path in enumerate(paths, 1):
        line = lines[n - 1]
        if path.stem in GOOD:
            assert line.startswith(f"[{n}/{total}] {path.name} -> {root / path.stem} ("), line
        else:
            assert line.startswith(f"[{n}/{total}] FAILED {path.name}: "), line
    # The summary: the count, then each failure with its reason.
    summary = lines[total]
    assert summary.startswith(f"built {len(GOOD)} of {total} maps") and f"{len(broken)} failed:" in summary
    listed = lines[total + 1 :]
    assert len(listed) == len(broken)
    for path, line in zip(broken, listed, strict=True):
        assert line.startswith(f"  {path}: {path.name}: "), line
        words = BROKEN[path.stem][1] if path.stem in BROKEN else "cannot open"
        assert words in line, line
    # Every good map in full, exactly as built alone.
    for name in GOOD:
        alone = tmp_path / "alone" / name
        assert main(["build", str(root.parent / "maps" / f"{name}.bsp"), "-o", str(alone), "-q"]) == 0
        got = {p.name: p.read_bytes() for p in (root / name).iterdir()}
        assert got == {p.name: p.read_bytes() for p in alone.iterdir()}
        read_sidecar(root / name)
    # Nothing for the broken ones, except the earlier sidecar that was there, untouched.
    assert sorted(p.name for p in root.iterdir()) == sorted([*GOOD, "e_cycle"])
    assert {p.name: p.read_bytes() for p in (root / "e_cycle").iterdir()} == earlier


def test_check_batch_with_broken_maps(batch: tuple[list[Path], Path], capsys: pytest.CaptureFixture[str]) -> None:
    paths, root = batch
    assert main(["build", *map(str, paths), "--out-root", str(root), "-q"]) == 1
    capsys.readouterr()
    assert main(["build", *map(str, paths), "--out-root", str(root), "--check"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert f"checked {len(GOOD)} of {len(paths)} maps" in err
    for path in paths:
        if path.stem not in GOOD:
            assert f"  {path}: {path.name}: " in err
