"""``leafcube preview``: writes the GLB atomically, refuses (exit 2) what it must not overwrite, warns
for a map without lightmaps."""

from __future__ import annotations

from pathlib import Path

import pytest

from designed_maps import build_rooms
from leafcube.cli import main
from leafcube.testing.faces import DesignedFace, encode_linear, with_faces


def _map(tmp_path: Path, **kw: object) -> Path:
    import numpy as np

    lux = encode_linear(np.full((3, 3, 3), 0.25))
    face = DesignedFace(vertices=((0, 0, 0), (0, 32, 0), (32, 32, 0), (32, 0, 0)), normal=(0, 0, 1), luxels=lux)
    path = tmp_path / "room.bsp"
    path.write_bytes(with_faces(build_rooms("indexed", **kw), [face]))  # type: ignore[arg-type]
    return path


def test_writes_the_glb_and_says_what(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bsp = _map(tmp_path)
    out = tmp_path / "out" / "room.glb"
    assert main(["preview", str(bsp), "-o", str(out)]) == 0
    assert out.read_bytes()[:4] == b"glTF"
    err = capsys.readouterr().err
    assert "room.bsp -> " in err and "1 faces" in err and "2 triangles" in err
    assert [p.name for p in out.parent.iterdir()] == ["room.glb"]  # no temporary file left
    first = out.read_bytes()
    assert main(["preview", str(bsp), "-o", str(out), "-q"]) == 0  # a GLB is replaced
    assert out.read_bytes() == first
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(
    ("target", "message"),
    [
        ("notes.txt", "exists and is not a GLB"),
        ("folder", "is a folder"),
        ("room.bsp", "is the map itself"),
    ],
)
def test_refusals_exit_2_and_leave_things_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], target: str, message: str
) -> None:
    bsp = _map(tmp_path)
    (tmp_path / "notes.txt").write_text("keep me")
    (tmp_path / "folder").mkdir()
    before = {p.name: (p.read_bytes() if p.is_file() else None) for p in tmp_path.iterdir()}
    assert main(["preview", str(bsp), "-o", str(tmp_path / target)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert {p.name: (p.read_bytes() if p.is_file() else None) for p in tmp_path.iterdir()} == before


def test_missing_flavour_and_bad_file_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bsp = _map(tmp_path, hdr="none")
    assert main(["preview", str(bsp), "-o", str(tmp_path / "a.glb"), "--flavour", "hdr"]) == 2
    assert "no HDR ambient lighting" in capsys.readouterr().err
    junk = tmp_path / "junk.bsp"
    junk.write_bytes(b"not a map at all" * 100)
    assert main(["preview", str(junk), "-o", str(tmp_path / "b.glb")]) == 2
    assert not (tmp_path / "a.glb").exists() and not (tmp_path / "b.glb").exists()
    kept = tmp_path / "kept.glb"
    assert main(["preview", str(bsp), "-o", str(kept), "-q"]) == 0
    before = kept.read_bytes()
    assert main(["preview", str(tmp_path / "missing.bsp"), "-o", str(kept)]) == 2  # over an existing GLB
    assert "missing.bsp" in capsys.readouterr().err and kept.read_bytes() == before


def test_unlit_map_warns_grey(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bsp = _map(tmp_path, ldr="none", hdr="none")
    assert main(["preview", str(bsp), "-o", str(tmp_path / "grey.glb")]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "no lightmaps" in err and "grey" in err
