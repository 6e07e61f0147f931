"""A build killed (SIGKILL) while writing never leaves a partial sidecar where a reader would take it
for a whole one: the target is absent, the earlier complete sidecar, or the new complete one, and any
leftover folder is a dot-folder that neither ``leafcube build --out-root`` nor ``make sidecars`` mistakes
for a sidecar.

The build runs in a subprocess whose ``os.fsync`` / ``os.rename`` are wrapped to announce the moment
and sleep there (pipeline/leafcube/sidecar/write.py fsyncs each file, then renames), and is killed at that point.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from conftest import ROOT
from designed_maps import build_rooms, write_map
from leafcube.cli import main
from leafcube.errors import SidecarError
from leafcube.sidecar import BUFFER_NAME, MANIFEST_NAME
from leafcube.sidecar.read import read_sidecar

HOOKED_BUILD = textwrap.dedent(
    """
    import os, sys, time
    point = sys.argv[1]
    real_fsync, real_rename = os.fsync, os.rename
    calls = {"fsync": 0, "rename": 0}

    def stop_here():
        print("STOPPED", flush=True)
        time.sleep(120)

    def fsync(fd):
        real_fsync(fd)
        calls["fsync"] += 1
        if (point, calls["fsync"]) in (("first-file", 1), ("before-swap", 2)):
            stop_here()

    def rename(src, dst):
        real_rename(src, dst)
        calls["rename"] += 1
        if point == "mid-swap" and calls["rename"] == 1:
            stop_here()

    os.fsync, os.rename = fsync, rename
    from leafcube.cli import main
    sys.exit(main(sys.argv[2:]))
    """
)
POINTS = ("first-file", "before-swap", "mid-swap")


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _kill_build_at(point: str, bsp: Path, out_root: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    args = [sys.executable, "-c", HOOKED_BUILD, point, "build", str(bsp), "--out-root", str(out_root), "-q"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()  # blocks until the hook fires (or the build ends)
        assert line.strip() == "STOPPED", f"the build never reached {point}: {line!r} {proc.stderr.read()}"
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _make_dry_run(maps: Path, out_root: Path) -> str:
    leafcube = Path(sys.executable).with_name("leafcube")
    result = subprocess.run(
        ["make", "--no-print-directory", "-C", str(ROOT), "-n", "-o", ".venv/.installed", f"LEAFCUBE={leafcube}",
         "sidecars", f"MAPS={maps}", f"OUT={out_root}"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return result.stdout


@pytest.mark.parametrize("existing", [False, True], ids=["fresh", "rebuild"])
@pytest.mark.parametrize("point", POINTS)
def test_sigkill_mid_write(point: str, existing: bool, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    maps = tmp_path / "maps"
    maps.mkdir()
    out_root = tmp_path / "site"
    target = out_root / "rooms"
    if existing:  # an earlier, different, complete sidecar under the same name
        earlier_map = write_map(tmp_path, build_rooms("per_leaf", hdr="none"), "rooms.bsp")
        assert main(["build", str(earlier_map), "--out-root", str(out_root), "-q"]) == 0
        earlier = _snapshot(target)
    bsp = write_map(maps, build_rooms("indexed"), "rooms.bsp")
    fresh = tmp_path / "fresh"
    assert main(["build", str(bsp), "-o", str(fresh), "-q"]) == 0
    new = _snapshot(fresh)

    _kill_build_at(point, bsp, out_root)

    # The target: absent, the earlier complete sidecar, or the new complete one; never a mix.
    if target.exists():
        got = _snapshot(target)
        assert got in ([earlier, new] if existing else [new]), sorted(got)
        read_sidecar(target)
    expected_target = {
        ("first-file", False): None,
        ("before-swap", False): None,  # written and fsynced, not yet renamed into place
        ("mid-swap", False): "new",
        ("first-file", True): "earlier",
        ("before-swap", True): "earlier",
        ("mid-swap", True): None,  # between the two renames: the earlier one waits in .rooms.old-*
    }[(point, existing)]
    if expected_target is None:
        assert not target.exists()
    else:
        assert _snapshot(target) == (earlier if expected_target == "earlier" else new)

    # Leftovers are dot-folders, and hold nothing that passes for the target.
    leftovers = sorted(p.name for p in out_root.iterdir() if p.name != "rooms")
    assert all(name.startswith(".rooms.") for name in leftovers), leftovers
    if (point, existing) == ("mid-swap", False):
        assert leftovers == []  # the one rename was the whole swap
    elif (point, existing) == ("mid-swap", True):
        old, tmp = leftovers  # the earlier sidecar moved aside, the new one not yet in place
        assert old.startswith(".rooms.old-") and _snapshot(out_root / old / "rooms") == earlier
        assert tmp.startswith(".rooms.tmp-") and _snapshot(out_root / tmp) == new
    else:
        assert len(leftovers) == 1 and leftovers[0].startswith(".rooms.tmp-"), leftovers
    if point == "first-file":
        (tmp,) = leftovers
        assert sorted(p.name for p in (out_root / tmp).iterdir()) == [MANIFEST_NAME]
        with pytest.raises(SidecarError, match=BUFFER_NAME):
            read_sidecar(out_root / tmp)

    # make sidecars sees only maps/<name>.bsp -> site/<name>/: it rebuilds what is missing, never a leftover.
    if shutil.which("make"):
        plan = _make_dry_run(maps, out_root)
        assert ".rooms." not in plan
        if expected_target == "new":
            assert "rooms.bsp" not in plan, plan
        else:
            assert f"build {bsp}" in plan and f"-o {target}" in plan, plan

    # And a plain rebuild puts the whole new sidecar in place and sweeps the killed build's leftovers
    # (their names carry the dead process's id).
    capsys.readouterr()
    assert main(["build", str(bsp), "--out-root", str(out_root), "-q"]) == 0
    assert _snapshot(target) == new
    assert sorted(p.name for p in out_root.iterdir()) == ["rooms"]
