"""``make sidecars`` is a set of pattern rules: parallel, incremental, one sidecar per map."""

from __future__ import annotations

import json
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
    assert sorted(p.name for p in out.iterdir()) == [".leafcube-options", "alpha", "beta", "gamma"]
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


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_make_sidecars_rebuilds_when_flavour_or_compress_change(tmp_path: Path) -> None:
    maps, out = tmp_path / "maps", tmp_path / "out"
    maps.mkdir()
    for name in ("alpha", "beta"):
        (maps / f"{name}.bsp").write_bytes(sample_map_bytes())

    def run(*options: str) -> subprocess.CompletedProcess[str]:
        done = _make("-j2", "sidecars", f"MAPS={maps}", f"OUT={out}", *options)
        assert done.returncode == 0, done.stderr
        return done

    def built(flavour: str, compression: str) -> None:
        for name in ("alpha", "beta"):
            manifest = json.loads((out / name / "manifest.json").read_text())
            assert (manifest["lighting"]["flavour"], manifest["buffer"]["compression"]) == (flavour, compression)

    run()
    built("hdr", "none")
    assert " build " not in run().stdout  # unchanged options: nothing to do
    changed = run("COMPRESS=zstd")  # today: "Nothing to be done"
    assert changed.stdout.count(" build ") == 2 and "--compress zstd" in changed.stdout
    assert "options changed" in changed.stdout
    built("hdr", "zstd")
    assert " build " not in run("COMPRESS=zstd").stdout
    # make -n says what a change would do and writes nothing.
    plan = _make("-n", "sidecars", f"MAPS={maps}", f"OUT={out}", "FLAVOUR=ldr", "COMPRESS=zstd")
    assert plan.returncode == 0 and plan.stdout.count(" build ") == 2
    assert (out / ".leafcube-options").read_text().split() == ["--flavour", "auto", "--compress", "zstd"]
    built("hdr", "zstd")
    run("FLAVOUR=ldr", "COMPRESS=zstd")
    built("ldr", "zstd")
    # Back to the first options: rebuilt again (the stamp's content, not which stamp exists, decides).
    back = run()
    assert back.stdout.count(" build ") == 2
    built("hdr", "none")
    # A map that failed after a change is rebuilt by the next run, the others are not.
    (maps / "beta.bsp").write_bytes(b"VBSP" + bytes(100))
    failed = _make("-k", "sidecars", f"MAPS={maps}", f"OUT={out}", "COMPRESS=zstd")
    assert failed.returncode != 0 and "alpha.bsp" in failed.stdout and "beta.bsp" in failed.stdout
    assert json.loads((out / "alpha" / "manifest.json").read_text())["buffer"]["compression"] == "zstd"
    assert json.loads((out / "beta" / "manifest.json").read_text())["buffer"]["compression"] == "none"
    (maps / "beta.bsp").write_bytes(sample_map_bytes())
    later = time.time() + 2
    os.utime(maps / "beta.bsp", (later - 10, later - 10))  # older than the stamp: only the stamp says rebuild
    again = run("-k", "COMPRESS=zstd")
    assert "beta.bsp" in again.stdout and "alpha.bsp" not in again.stdout, again.stdout
    built("hdr", "zstd")


def test_make_sidecars_first_run_takes_the_sidecars_there(tmp_path: Path) -> None:
    """Without OUT/.leafcube-options (sidecars built by hand, or by an older Makefile), nothing is rebuilt
    for it: the stamp is made with an old mtime, order-only, so the next option change is seen."""
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    maps, out = tmp_path / "maps", tmp_path / "out"
    maps.mkdir()
    (maps / "alpha.bsp").write_bytes(sample_map_bytes())
    done = subprocess.run([str(LEAFCUBE), "build", str(maps / "alpha.bsp"), "-o", str(out / "alpha"), "-q"],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    plan = _make("-n", "sidecars", f"MAPS={maps}", f"OUT={out}")
    assert plan.returncode == 0 and " build " not in plan.stdout and not (out / ".leafcube-options").exists()
    first = _make("sidecars", f"MAPS={maps}", f"OUT={out}")
    assert first.returncode == 0 and " build " not in first.stdout, first.stdout
    assert (out / ".leafcube-options").stat().st_mtime < (out / "alpha" / "manifest.json").stat().st_mtime
    assert _make("sidecars", f"MAPS={maps}", f"OUT={out}", "COMPRESS=zstd").stdout.count(" build ") == 1


def test_make_sidecars_without_maps_prints_usage() -> None:
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    result = _make("sidecars")
    assert result.returncode != 0 and "usage: make sidecars" in result.stderr


FAKE_APT = """#!/bin/sh
echo "$*" >> "$FAKE_LOG"
case "$*" in
  *update*)
    if [ ! -e "$FAKE_LOG.locked-once" ]; then
      touch "$FAKE_LOG.locked-once"
      echo "E: Could not get lock /var/lib/apt/lists/lock. It is held by process 4242 (apt-get)" >&2
      exit 100
    fi;;
esac
exit 0
"""


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_make_test_browser_installs_only_chromium_and_waits_for_apt(tmp_path: Path) -> None:
    """With chromium missing, test-browser installs chromium alone (no recommends, no upgrade command),
    waits for dpkg's lock (DPkg::Lock::Timeout) and retries while another apt holds the package lists,
    and says what it installs. apt-get, node and sleep are stand-ins on PATH: nothing is installed."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name, text in (("apt-get", FAKE_APT), ("node", "#!/bin/sh\nexit 0\n"), ("sleep", "#!/bin/sh\nexit 0\n")):
        (bin_dir / name).write_text(text)
        (bin_dir / name).chmod(0o755)
    log = tmp_path / "apt.log"
    env = {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}", "FAKE_LOG": str(log)}
    done = subprocess.run(
        ["make", "--no-print-directory", "-C", str(ROOT), "-o", ".venv/.installed", "-o",
         "client/node_modules/.package-lock.json", "test-browser", f"DEBIAN_CHROMIUM={tmp_path / 'no-chromium'}"],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "installing Debian's chromium and the packages it depends on, nothing else" in done.stdout
    assert "another apt holds the package lists; waiting (1/60)" in done.stdout
    calls = log.read_text().splitlines()
    lock = "-o DPkg::Lock::Timeout=600"
    assert calls == [f"{lock} update", f"{lock} update", f"{lock} install -y --no-install-recommends chromium"]
    # A custom CHROMIUM that does not exist is an error, not an install of Debian's.
    log.unlink()
    custom = subprocess.run(
        ["make", "--no-print-directory", "-C", str(ROOT), "-o", ".venv/.installed", "-o",
         "client/node_modules/.package-lock.json", "test-browser", f"CHROMIUM={tmp_path / 'mine'}"],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert custom.returncode != 0 and "is not an executable" in custom.stderr and not log.exists()
