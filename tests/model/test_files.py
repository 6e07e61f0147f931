"""leafcube.model.files: a game-relative file from the pakfile first, then the game folder,
case-insensitively and bounded in size."""

from __future__ import annotations

import io
import os
import zipfile
from pathlib import Path

import pytest

from leafcube.bsp.pakfile import Pakfile
from leafcube.errors import BspFormatError
from leafcube.model.files import ModelFiles, normalize


def _pak(entries: dict[str, bytes]) -> Pakfile:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as z:
        for name, data in entries.items():
            z.writestr(name, data)
    return Pakfile.from_bytes(buffer.getvalue(), where="map.bsp: lump 40 (pakfile)")


def _game(tmp_path: Path, files: dict[str, bytes]) -> Path:
    root = tmp_path / "game"
    for name, data in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_bytes(data)
    return root


@pytest.mark.parametrize(
    ("path", "parts"),
    [
        ("models/Props/Crate.MDL", ("models", "props", "crate.mdl")),
        ("models\\backslash\\name.mdl", ("models", "backslash", "name.mdl")),
        ("models//x.mdl", None),
        ("/models/x.mdl", None),
        ("models/../../etc/passwd", None),
        ("./models/x.mdl", None),
        ("c:/models/x.mdl", None),
        ("", None),
    ],
)
def test_normalize(path: str, parts: tuple[str, ...] | None) -> None:
    assert normalize(path) == parts


def test_pakfile_first_then_game_dir(tmp_path: Path) -> None:
    game = _game(tmp_path, {"Models/a.mdl": b"disk a", "Models/Props/B.mdl": b"disk b"})
    files = ModelFiles(_pak({"MODELS/A.MDL": b"pak a"}), game)
    found = files.find("models\\a.mdl")
    assert found is not None and found.found_in == "pakfile" and found.name == "MODELS/A.MDL"
    assert files.read("models/a.mdl") == b"pak a"
    found = files.find("models/props/b.mdl")
    assert found is not None and found.found_in == "gameDir" and found.name == str(game / "Models/Props/B.mdl")
    assert files.read("MODELS/PROPS/b.MDL") == b"disk b"
    assert files.read("models/props/c.mdl") is None and files.read("models/../a.mdl") is None
    assert files.find("models/props") is None  # a folder is not a file
    assert files.warnings == ()


def test_neither_source(tmp_path: Path) -> None:
    assert ModelFiles().read("models/a.mdl") is None
    assert ModelFiles(None, tmp_path / "absent").read("models/a.mdl") is None


def test_several_spellings_warn_and_pick_the_first_sorted(tmp_path: Path) -> None:
    game = _game(tmp_path, {"models/x.mdl": b"lower", "Models/x.mdl": b"upper"})
    if len(os.listdir(game)) < 2:
        pytest.skip("the file system folds case")
    files = ModelFiles(None, game)
    assert files.read("models/x.mdl") == b"upper"  # "Models" sorts before "models"
    assert len(files.warnings) == 1 and "2 entries ['Models', 'models'] match 'models'" in files.warnings[0]


def test_size_limit(tmp_path: Path) -> None:
    game = _game(tmp_path, {"models/big.mdl": b"x" * 101, "models/ok.mdl": b"x" * 100})
    files = ModelFiles(_pak({"models/bigpak.mdl": b"y" * 101}), game, limit=100)
    assert files.read("models/ok.mdl") == b"x" * 100
    with pytest.raises(BspFormatError, match=r"^--game-dir: models/big\.mdl: 101 bytes, over the 100-byte limit"):
        files.read("models/big.mdl")
    with pytest.raises(BspFormatError, match=r"lump 40 \(pakfile\): entry 'models/bigpak.mdl': declares 101 bytes"):
        files.read("models/bigpak.mdl")


def test_a_link_out_of_the_game_folder_is_refused(tmp_path: Path) -> None:
    secret = tmp_path / "secret.mdl"
    secret.write_bytes(b"outside")
    game = _game(tmp_path, {"models/inside.mdl": b"in"})
    (game / "models" / "link.mdl").symlink_to(secret)
    files = ModelFiles(None, game)
    with pytest.raises(BspFormatError, match="outside the game folder"):
        files.read("models/link.mdl")
    assert files.read("models/inside.mdl") == b"in"
