"""The wheel holds the package and nothing else (no tests, client, bench, fuzz, scripts or schemas),
and its metadata carries the MIT license text.

Built from a copy of what the build reads (pyproject.toml, README.md, LICENSE, pipeline/), so that the
build's own scratch folders (build/, *.egg-info) never land in the working tree.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from conftest import ROOT

SOURCES = ("pyproject.toml", "README.md", "LICENSE")


def _package_files() -> set[str]:
    base = ROOT / "pipeline"
    return {
        str(p.relative_to(base))
        for p in (base / "leafcube").rglob("*")
        if p.is_file() and "__pycache__" not in p.parts and (p.suffix == ".py" or p.name == "py.typed")
    }


def test_the_wheel_holds_only_the_package(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    for name in SOURCES:
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "pipeline", src / "pipeline", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    done = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--disable-pip-version-check", "-q", "-w",
         str(tmp_path / "wheel"), str(src)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    if done.returncode != 0 and "No matching distribution found for setuptools" in done.stderr:
        pytest.skip("pip cannot fetch setuptools for an isolated build (no package index reachable)")
    assert done.returncode == 0, done.stderr
    (wheel,) = (tmp_path / "wheel").glob("leafcube-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    dist_info = {n for n in names if n.split("/")[0].endswith(".dist-info")}
    assert names - dist_info == _package_files()
    assert all(n.startswith("leafcube/") for n in names - dist_info)
    assert not any(part in n for n in names for part in ("tests/", "client/", "bench/", "fuzz/", "scripts/"))
    licenses = [n for n in dist_info if n.rsplit("/", 1)[-1] == "LICENSE"]
    assert len(licenses) == 1
    text = zipfile.ZipFile(wheel).read(licenses[0]).decode()
    assert text.startswith("MIT License") and "the leafcube authors" in text
    metadata = zipfile.ZipFile(wheel).read(next(n for n in dist_info if n.endswith("/METADATA"))).decode()
    assert "License: MIT" in metadata
