"""``make sidecars`` is a set of pattern rules: parallel, incremental, one sidecar per map."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ROOT
from leafcube.testing.sample import sample_map_bytes

LEAFCUBE = Path(sys.executable).with_name("leafcube")


def _make(*args: str) -> subprocess.CompletedProcess[str]:
    # -o: treat the venv stamp as up to date; the running interpreter's leafcube does the builds.
    return subprocess.run(
        ["make", "--no-print-directory", "-C", str(ROOT), "-o", ".venv/.installed", f"LEAFCUBE={LEAFCUBE}", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_make_sidecars_builds_in_parallel_and_only_what_changed(tmp_path: Path) -> None:
    maps, out = tmp_path / "maps", tmp_path / "out"
    maps.mkdir()
    data = sample_map_bytes()
    for name in ("alpha", "beta", "gamma"):
        (maps / f"{name}.bsp").write_bytes(data)
    first = _make("-j2", "sidecars", f"MAPS={maps}", f"OUT={out}")
    assert first.returncode == 0, first.stderr
    assert sorted(p.name for p in out.iterdir()) == ["alpha", "beta", "gamma"]
    assert all((out / n / "manifest.json").is_file() for n in ("alpha", "beta", "gamma"))
    stamps = {n: (out / n / "manifest.json").stat().st_mtime_ns for n in ("alpha", "beta", "gamma")}

    again = _make("-j2", "sidecars", f"MAPS={maps}", f"OUT={out}")
    assert again.returncode == 0 and " build " not in again.stdout, again.stdout

    time.sleep(0.01)
    later = time.time() + 2
    os.utime(maps / "beta.bsp", (later, later))
    third = _make("-j2", "sidecars", f"MAPS={maps}", f"OUT={out}")
    assert third.returncode == 0, third.stderr
    assert (out / "alpha" / "manifest.json").stat().st_mtime_ns == stamps["alpha"]
    assert (out / "gamma" / "manifest.json").stat().st_mtime_ns == stamps["gamma"]
    assert (out / "beta" / "manifest.json").stat().st_mtime_ns != stamps["beta"]
    assert "beta.bsp" in third.stdout and "alpha.bsp" not in third.stdout


def test_make_sidecars_without_maps_prints_usage() -> None:
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    result = _make("sidecars")
    assert result.returncode != 0 and "usage: make sidecars" in result.stderr
