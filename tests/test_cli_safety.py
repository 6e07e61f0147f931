"""Nothing a user owns is lost, and the command line behaves like a well-made tool (issue 12).

- ``build -o DIR`` replaces DIR only when it is absent, empty or a leafcube sidecar; anything else
  (a user's file in it, a file, a symlink, the current folder or a parent of it, a path under a
  file) is one line on stderr, exit 2, and nothing changed; no build leaves a stray folder;
- ``--out-root`` refuses two maps of one name before building anything;
- the temporary-folder sweep removes only what leafcube made;
- a closed pipe ends every subcommand quietly (exit 141, nothing on stderr);
- ``lookup -o OUT`` writes exactly OUT; a points file that is not what lookup reads, or a BSP where a
  sidecar is expected, is one line saying what is expected;
- ``--check`` compares with a build made with the options the sidecar records;
- ``inspect``'s bytes read and its list of lumps read agree.
"""

from __future__ import annotations

import errno
import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zstandard

import leafcube.sidecar.write as sidecar_write
from conftest import real_map_params, require_real_maps
from designed_maps import build_rooms, write_map
from leafcube.build import build, build_in_memory, check
from leafcube.cli import EXIT_BROKEN_PIPE, main
from leafcube.errors import SidecarError
from leafcube.sidecar import BUFFER_NAME, BUFFER_NAME_ZSTD, MANIFEST_NAME
from leafcube.sidecar.read import read_sidecar
from leafcube.sidecar.write import check_output_folder, is_sidecar_folder, sweep_stale_folders, write_sidecar
from leafcube.testing.sample import sample_map_bytes

LEAFCUBE = [sys.executable, "-m", "leafcube"]
DEAD_PID = 2**22 + 12345  # above the default pid_max of 4194304: never a live process


def _one_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def _tree(folder: Path) -> dict[str, bytes | None]:
    """Every path under ``folder`` (hidden ones too) with its bytes (None for a folder or a link)."""
    out: dict[str, bytes | None] = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = Path(root) / name
            rel = str(path.relative_to(folder))
            out[rel] = None if path.is_symlink() or path.is_dir() else path.read_bytes()
    return out


@pytest.fixture
def bsp(tmp_path: Path) -> Path:
    maps = tmp_path / "maps"
    maps.mkdir()
    return write_map(maps, build_rooms("indexed"))


# --------------------------------------------------------------------------------------------
# -o replaces only what leafcube may


def test_a_users_file_survives(bsp: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "site"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    before = _tree(tmp_path)
    assert main(["build", str(bsp), "-o", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert str(out) in line and "notes.txt" in line and "not only a leafcube sidecar" in line
    assert _tree(tmp_path) == before


@pytest.mark.parametrize(
    "content",
    [
        {"notes.txt": b"x", MANIFEST_NAME: None, BUFFER_NAME: None},  # a sidecar plus the user's file
        {MANIFEST_NAME: b'{"format": "something.else"}', BUFFER_NAME: b"data"},  # another tool's manifest
        {MANIFEST_NAME: b"not json"},
        {BUFFER_NAME: b"data"},  # no manifest at all
        {"sub/": None},  # a folder
    ],
    ids=["sidecar-plus-file", "other-manifest", "bad-manifest", "no-manifest", "subfolder"],
)
def test_a_folder_that_is_not_only_a_sidecar_is_refused(
    content: dict[str, bytes | None], bsp: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "site"
    if MANIFEST_NAME in content and content[MANIFEST_NAME] is None:
        build(bsp, out)  # a real sidecar first
    out.mkdir(exist_ok=True)
    for name, data in content.items():
        if name.endswith("/"):
            (out / name).mkdir()
        elif data is not None:
            (out / name).write_bytes(data)
    before = _tree(tmp_path)
    assert not is_sidecar_folder(out)
    assert main(["build", str(bsp), "-o", str(out), "-q"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith(f"leafcube: {out}: holds ") and "leafcube replaces only" in line
    assert _tree(tmp_path) == before
    with pytest.raises(SidecarError, match="replaces only"):  # the rule is the library's
        build(bsp, out)
    with pytest.raises(SidecarError, match="replaces only"):
        write_sidecar(build_in_memory(bsp).files, out)
    assert _tree(tmp_path) == before


def test_an_empty_folder_or_a_sidecar_is_replaced(bsp: Path, tmp_path: Path) -> None:
    out = tmp_path / "site"
    out.mkdir()
    build(bsp, out)  # empty: built into
    assert sorted(p.name for p in out.iterdir()) == [BUFFER_NAME, MANIFEST_NAME]
    build(bsp, out, compression="zstd")  # a sidecar: replaced as a whole
    assert sorted(p.name for p in out.iterdir()) == [BUFFER_NAME_ZSTD, MANIFEST_NAME]
    (out / BUFFER_NAME_ZSTD).unlink()  # a manifest alone (a sidecar missing its buffer) is still one
    assert is_sidecar_folder(out)
    build(bsp, out)
    assert sorted(p.name for p in out.iterdir()) == [BUFFER_NAME, MANIFEST_NAME]
    read_sidecar(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["maps", "site"]  # no stray folder


@pytest.mark.parametrize("form", [".", "abs-cwd", "..", "sub/..", "abs-parent", "abs-root"])
def test_the_current_folder_or_a_parent_is_refused(
    form: str, bsp: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    cwd = tmp_path / "work" / "here"
    (cwd / "sub").mkdir(parents=True)
    monkeypatch.chdir(cwd)
    target = {
        ".": ".",
        "abs-cwd": str(cwd),
        "..": "..",
        "sub/..": "sub/..",
        "abs-parent": str(cwd.parent),
        "abs-root": "/",
    }[form]
    before = _tree(tmp_path)
    assert main(["build", str(bsp), "-o", target]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "current folder or a parent" in line and "Device or resource busy" not in line
    assert _tree(tmp_path) == before  # no ..old-<pid>-* or .here.tmp-* folder anywhere


def test_an_output_that_is_a_file_symlink_or_under_a_file(
    bsp: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sidecar = tmp_path / "real-sidecar"
    build(bsp, sidecar)
    (tmp_path / "afile").write_text("keep")
    (tmp_path / "link").symlink_to(sidecar)
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    before = _tree(tmp_path)
    cases = {
        "afile": "expected a sidecar folder, found a file",
        "link": "is a symbolic link",
        "dangling": "is a symbolic link",
        "afile/out": "Not a directory",
        "afile/deeper/out": "Not a directory",
    }
    for name, words in cases.items():
        out = tmp_path / name
        assert main(["build", str(bsp), "-o", str(out)]) == 2, name
        line = _one_line(capsys.readouterr().err)
        assert str(out) in line and words in line, line
        with pytest.raises(SidecarError):
            build(bsp, out)
    # --out-root under a file, or a file itself.
    assert main(["build", str(bsp), "--out-root", str(tmp_path / "afile")]) == 2
    assert "is not a folder" in _one_line(capsys.readouterr().err)
    assert _tree(tmp_path) == before
    assert (tmp_path / "link").resolve() == sidecar


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores folder permissions; the parent-is-a-file case covers it")
def test_an_output_in_a_read_only_folder(bsp: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        for out in (locked / "out", locked / "deeper" / "out"):
            assert main(["build", str(bsp), "-o", str(out)]) == 2
            line = _one_line(capsys.readouterr().err)
            assert "not writable" in line and str(locked) in line
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o755)


def test_an_output_in_a_folder_this_process_may_not_write(
    bsp: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The same refusal as root can see it: os.access says the folder is not writable (root's own
    writes would succeed, so this is the permission check itself, simulated)."""
    locked = tmp_path / "locked"
    locked.mkdir()
    monkeypatch.setattr(sidecar_write.os, "access", lambda path, mode, **kw: Path(path) != locked)
    for out in (locked / "out", locked / "deeper" / "out"):
        assert main(["build", str(bsp), "-o", str(out)]) == 2
        line = _one_line(capsys.readouterr().err)
        assert line == f"leafcube: {out}: cannot create it: {locked} is not writable"
    assert list(locked.iterdir()) == []


def test_check_output_folder_is_read_only(bsp: Path, tmp_path: Path) -> None:
    """The up-front rule creates nothing, not even the parents of a new output."""
    out = tmp_path / "a" / "b" / "c"
    assert check_output_folder(out) == out
    assert not (tmp_path / "a").exists()


# --------------------------------------------------------------------------------------------
# No stray folder on any failure path of write_sidecar


@pytest.mark.parametrize("existing", [False, True], ids=["fresh", "rebuild"])
@pytest.mark.parametrize("step", ["mkdtemp-tmp", "fsync", "mkdtemp-old", "rename-aside", "rename-in"])
def test_no_build_leaves_a_stray_folder(
    step: str, existing: bool, bsp: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    root = tmp_path / "out"
    target = root / "nested" / "rooms"
    if existing:
        build(bsp, target)
    before = _tree(tmp_path)
    if step in ("mkdtemp-old", "rename-aside") and not existing:
        pytest.skip("only a rebuild moves an earlier sidecar aside")
    real_mkdtemp, real_rename = sidecar_write.tempfile.mkdtemp, os.rename

    def mkdtemp(*args: Any, **kwargs: Any) -> str:
        kind = ".tmp-" if ".tmp-" in kwargs["prefix"] else ".old-"
        if (step, kind) in (("mkdtemp-tmp", ".tmp-"), ("mkdtemp-old", ".old-")):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_mkdtemp(*args, **kwargs)

    def rename(src: Any, dst: Any) -> None:
        aside = Path(src) == target and ".old-" in Path(dst).parent.name
        moving_in = Path(dst) == target and ".tmp-" in Path(src).name
        if (step == "rename-aside" and aside) or (step == "rename-in" and moving_in):
            raise OSError(errno.EBUSY, "Device or resource busy")
        real_rename(src, dst)

    def fsync(fd: int) -> None:
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(sidecar_write.tempfile, "mkdtemp", mkdtemp)
    monkeypatch.setattr(sidecar_write.os, "rename", rename)
    if step == "fsync":
        monkeypatch.setattr(sidecar_write.os, "fsync", fsync)
    with pytest.raises(SidecarError):
        build(bsp, target)
    assert _tree(tmp_path) == before  # the earlier sidecar as it was; no folder of ours, no parents made


def test_an_interrupt_between_the_renames_puts_the_earlier_sidecar_back(
    bsp: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "out" / "rooms"
    build(bsp, target)
    before = _tree(tmp_path)
    real_rename = os.rename

    def rename(src: Any, dst: Any) -> None:
        if Path(dst) == target and ".tmp-" in Path(src).name:
            raise KeyboardInterrupt
        real_rename(src, dst)

    monkeypatch.setattr(sidecar_write.os, "rename", rename)
    with pytest.raises(KeyboardInterrupt):
        build(bsp, target, compression="zstd")
    assert _tree(tmp_path) == before


# --------------------------------------------------------------------------------------------
# The sweep removes only what leafcube made


def test_sweep_never_removes_a_users_folder(tmp_path: Path) -> None:
    target = tmp_path / "map"
    ours_tmp = tmp_path / f".map.tmp-{DEAD_PID}-abcd1234"
    ours_old = tmp_path / f".map.old-{DEAD_PID}-efgh5678"
    ours_tmp.mkdir()
    (ours_tmp / MANIFEST_NAME).write_text("{}")  # a killed build's first file
    (ours_old / "map").mkdir(parents=True)
    (ours_old / "map" / BUFFER_NAME).write_bytes(b"\0")
    users = {
        "notes": tmp_path / f".map.tmp-{DEAD_PID}-abcdefgh",  # our name, the user's file in it
        "nested": tmp_path / f".map.old-{DEAD_PID}-abcdefgh",  # our name, the user's files deeper
        "two": tmp_path / f".map.old-{DEAD_PID}-zzzzzzzz",  # more than the earlier sidecar
        "dotted": tmp_path / f".map.tmp-{DEAD_PID}-backup.2024",  # not tempfile's alphabet
        "prefix": tmp_path / f"x.map.tmp-{DEAD_PID}-abcdefgh",
    }
    (users["notes"]).mkdir()
    (users["notes"] / "notes.txt").write_text("mine")
    (users["nested"] / "map").mkdir(parents=True)
    (users["nested"] / "map" / "photo.jpg").write_bytes(b"\xff")
    (users["two"] / "map").mkdir(parents=True)
    (users["two"] / "other").mkdir()
    users["dotted"].mkdir()
    users["prefix"].mkdir()
    link = tmp_path / f".map.tmp-{DEAD_PID}-linklink"
    link.symlink_to(users["notes"])
    plain_file = tmp_path / f".map.tmp-{DEAD_PID}-filefile"
    plain_file.write_text("a file")
    removed = sweep_stale_folders(target)
    assert sorted(removed) == sorted([ours_tmp, ours_old])
    for folder in users.values():
        assert folder.is_dir(), folder
    assert (users["notes"] / "notes.txt").read_text() == "mine"
    assert link.is_symlink() and plain_file.read_text() == "a file"


# --------------------------------------------------------------------------------------------
# --out-root: two maps of one name


def test_out_root_refuses_two_maps_of_one_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first = write_map(tmp_path / "a", build_rooms("indexed"), "x.bsp")
    second = write_map(tmp_path / "b", build_rooms("per_leaf"), "x.bsp")
    other = write_map(tmp_path, build_rooms("inline"), "y.bsp")
    root = tmp_path / "site"
    for args in ([first, other, second], [other, other]):
        assert main(["build", *map(str, args), "--out-root", str(root)]) == 2
        line = _one_line(capsys.readouterr().err)
        assert str(args[-1]) in line and "nothing was built" in line
        assert not root.exists()  # refused before building anything
    assert str(first) in line or str(other) in line


# --------------------------------------------------------------------------------------------
# --help


def test_help_says_what_o_replaces() -> None:
    done = subprocess.run([*LEAFCUBE, "build", "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0
    text = " ".join(done.stdout.split())
    assert "replaced only when absent, empty or a leafcube sidecar" in text
    assert "a folder holding anything else" in text and "refused (exit 2)" in text


# --------------------------------------------------------------------------------------------
# Broken pipes


def _sample(tmp_path: Path) -> tuple[Path, Path, Path]:
    bsp = tmp_path / "sample.bsp"
    bsp.write_bytes(sample_map_bytes())
    sidecar = tmp_path / "sidecar"
    build(bsp, sidecar)
    points = tmp_path / "points.npy"
    np.save(points, np.zeros((4, 3)))
    return bsp, sidecar, points


def _closed_pipe(args: list[str], which: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """Run leafcube with ``which`` (stdout or stderr) a pipe whose reader is gone before it writes."""
    pipes = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE}
    proc = subprocess.Popen([*LEAFCUBE, *args], text=True, cwd=cwd, **pipes)  # type: ignore[call-overload]
    getattr(proc, which).close()  # the reader goes away first: the first write gets EPIPE
    other = proc.stderr if which == "stdout" else proc.stdout
    rest = other.read()
    proc.wait(timeout=120)
    return subprocess.CompletedProcess(args, proc.returncode, rest if which == "stderr" else "", rest)


@pytest.mark.parametrize(
    ("command", "which"),
    [
        ("inspect-bsp", "stdout"),
        ("inspect-json", "stdout"),
        ("inspect-sidecar", "stdout"),
        ("build", "stderr"),
        ("build-batch", "stderr"),
        ("lookup", "stderr"),
        ("sample", "stderr"),
        ("replay-error", "stderr"),
        ("help", "stdout"),
        ("version", "stdout"),
    ],
)
def test_a_closed_pipe_ends_quietly(command: str, which: str, tmp_path: Path) -> None:
    bsp, sidecar, points = _sample(tmp_path)
    args = {
        "inspect-bsp": ["inspect", str(bsp)],
        "inspect-json": ["inspect", str(bsp), "--json"],
        "inspect-sidecar": ["inspect", str(sidecar)],
        "build": ["build", str(bsp), "-o", str(tmp_path / "again")],
        "build-batch": ["build", str(bsp), "--out-root", str(tmp_path / "batch")],
        "lookup": ["lookup", str(sidecar), str(points), "-o", str(tmp_path / "r.npz")],
        "sample": ["sample", "-o", str(tmp_path / "s.bsp")],
        "replay-error": ["replay", str(bsp), str(points)],
        "help": ["--help"],
        "version": ["--version"],
    }[command]
    done = _closed_pipe(args, which, tmp_path)
    # argparse itself swallows a failed write of --help or --version (and exits 0).
    expected = (0, EXIT_BROKEN_PIPE) if command in ("help", "version") else (EXIT_BROKEN_PIPE,)
    assert done.returncode in expected, (done.returncode, done.stderr)
    assert done.stderr == ""  # no traceback, no "Exception ignored", no message


def test_head_of_inspect_is_quiet(tmp_path: Path) -> None:
    """The real thing: ``leafcube inspect MAP | head -1`` in a shell, with pipefail."""
    if shutil.which("bash") is None or shutil.which("head") is None:
        pytest.skip("bash and head are needed")
    bsp, _, _ = _sample(tmp_path)
    command = " ".join([*LEAFCUBE, "inspect", str(bsp), "--json"])
    done = subprocess.run(
        ["bash", "-c", f'set -o pipefail; {command} | head -1; echo "status ${{PIPESTATUS[0]}}" >&2'],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.stdout == "{\n"
    status = done.stderr.strip().splitlines()
    assert status[-1] in ("status 0", f"status {EXIT_BROKEN_PIPE}")  # 0 when it wrote all before head left
    assert len(status) == 1, done.stderr


# --------------------------------------------------------------------------------------------
# lookup -o writes exactly OUT


@pytest.mark.parametrize("name", ["result", "result.bin", "result.npz", "deep/er/result"])
def test_lookup_writes_exactly_out(name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _, sidecar, points = _sample(tmp_path)
    out = tmp_path / "res" / name
    assert main(["lookup", str(sidecar), str(points), "-o", str(out)]) == 0
    assert str(out) in _one_line(capsys.readouterr().err)
    assert out.is_file()
    assert sorted(p.name for p in out.parent.iterdir()) == [out.name]  # no temp file, no OUT.npz
    with np.load(out) as got:  # np.load knows a zip by its bytes, whatever the name
        assert got["leaf"].shape == (4,)
    # Again over the existing file: replaced, still alone.
    mode = out.stat().st_mode
    assert main(["lookup", str(sidecar), str(points), "-o", str(out)]) == 0
    assert sorted(p.name for p in out.parent.iterdir()) == [out.name] and out.stat().st_mode == mode


def test_lookup_out_is_a_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _, sidecar, points = _sample(tmp_path)
    (tmp_path / "taken").mkdir()
    (tmp_path / "afile").write_text("x")
    assert main(["lookup", str(sidecar), str(points), "-o", str(tmp_path / "taken")]) == 2
    assert "is a folder" in _one_line(capsys.readouterr().err)
    assert main(["lookup", str(sidecar), str(points), "-o", str(tmp_path / "afile" / "r.npz")]) == 2
    assert "cannot write" in _one_line(capsys.readouterr().err)
    assert list((tmp_path / "taken").iterdir()) == [] and (tmp_path / "afile").read_text() == "x"


# --------------------------------------------------------------------------------------------
# lookup: points files and sidecars that are not what it reads


def _bad_points(kind: str, path: Path) -> None:
    if kind == "text":
        path.write_text("1 2 3\n4 5 6\n")
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "pickle":
        path.write_bytes(pickle.dumps([[1.0, 2.0, 3.0]]))
    elif kind == "object-npy":
        with open(path, "wb") as stream:
            np.save(stream, np.array([[1, 2, 3], [4, "x", None]], dtype=object), allow_pickle=True)
    elif kind == "npz":
        with open(path, "wb") as stream:
            np.savez(stream, points=np.zeros((2, 3)))
    elif kind == "shape":
        np.save(path, np.zeros((5, 2)))
    elif kind == "flat":
        np.save(path, np.zeros(9))
    elif kind == "complex":
        np.save(path, np.zeros((2, 3), dtype=np.complex128))
    elif kind == "bool":
        np.save(path, np.zeros((2, 3), dtype=bool))
    elif kind == "strings":
        np.save(path, np.array([["a", "b", "c"]]))
    elif kind == "structured":
        np.save(path, np.zeros(2, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")]))
    elif kind == "truncated":
        np.save(path, np.zeros((100, 3)))
        path.write_bytes(path.read_bytes()[:300])
    elif kind == "bsp":
        path.write_bytes(sample_map_bytes())
    elif kind == "folder":
        path.mkdir()


BAD_POINTS = {
    "text": "a text file, not a .npy array",
    "empty": "an empty file",
    "pickle": "a Python pickle",
    "object-npy": "holds Python objects",
    "npz": "an .npz archive",
    "shape": "of shape (5, 2)",
    "flat": "of shape (9,)",
    "complex": "complex128",
    "bool": "bool",
    "strings": "<U1",
    "structured": "of shape (2,)",
    "truncated": "truncated",
    "bsp": "a BSP map",
    "folder": "is a folder",
}


@pytest.mark.parametrize("kind", sorted(BAD_POINTS))
def test_lookup_says_what_points_it_reads(kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _, sidecar, _ = _sample(tmp_path)
    points = tmp_path / "points-bad.npy"
    _bad_points(kind, points)
    out = tmp_path / "r.npz"
    assert main(["lookup", str(sidecar), str(points), "-o", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith(f"leafcube: {points}: ") and BAD_POINTS[kind] in line, line
    if kind != "folder":
        assert "(N, 3) array of integers or floats" in line and "np.save" in line
    for advice in ("allow_pickle", "pickle.load", "If you trust"):
        assert advice not in line
    assert not out.exists()


def test_lookup_given_a_bsp_says_to_build_its_sidecar(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bsp, _, points = _sample(tmp_path)
    assert main(["lookup", str(bsp), str(points), "-o", str(tmp_path / "r.npz")]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "is a BSP map" in line and "build its sidecar first" in line
    assert f"leafcube build {bsp} -o {tmp_path / 'sample'}" in line
    assert not (tmp_path / "r.npz").exists()


# --------------------------------------------------------------------------------------------
# --check with the options the sidecar records


def test_check_uses_the_recorded_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    maps = tmp_path / "maps"
    maps.mkdir()
    bsp = write_map(maps, build_rooms("indexed"))  # auto: HDR
    out = tmp_path / "sc"

    def checked(*extra: str) -> int:
        code = main(["build", str(bsp), "-o", str(out), "--check", *extra])
        capsys.readouterr()
        return code

    # A zstd LDR sidecar, checked with no options: up to date (today: "stale").
    assert main(["build", str(bsp), "-o", str(out), "--flavour", "ldr", "--compress", "zstd", "-q"]) == 0
    assert main(["build", str(bsp), "-o", str(out), "--check"]) == 0
    err = _one_line(capsys.readouterr().err)
    assert "up to date" in err and "--flavour ldr --compress zstd" in err and "as the sidecar records" in err
    assert check(bsp, out)[1] == []
    # Options given on the command line are compared as given.
    assert checked("--compress", "none") == 1
    assert checked("--flavour", "hdr") == 1
    assert checked("--flavour", "auto") == 1  # auto is HDR on this map
    assert checked("--flavour", "ldr", "--compress", "zstd", "--zstd-level", "19") == 0
    # Another zstd level: the level is not recorded, so the content is compared unless a level is given.
    assert main(["build", str(bsp), "-o", str(out), "--flavour", "ldr", "--compress", "zstd", "--zstd-level", "1",
                 "-q"]) == 0  # fmt: skip
    level1 = (out / BUFFER_NAME_ZSTD).read_bytes()
    assert level1 != build_in_memory(bsp, flavour="ldr", compression="zstd").files.files[BUFFER_NAME_ZSTD]
    assert checked() == 0
    assert checked("--zstd-level", "1") == 0
    assert checked("--zstd-level", "19") == 1  # bytes compared at the level given
    # The same content stored without a checksum, or a manifest that lies about the stored file: stale.
    decoded = zstandard.ZstdDecompressor().decompress(level1)
    (out / BUFFER_NAME_ZSTD).write_bytes(zstandard.ZstdCompressor(level=1, write_checksum=False).compress(decoded))
    assert checked() == 1
    (out / BUFFER_NAME_ZSTD).write_bytes(level1)
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    manifest["generator"] = "someone else"
    (out / MANIFEST_NAME).write_text(json.dumps(manifest, indent=2) + "\n")
    assert checked() == 1
    # The content differs: stale.
    assert main(["build", str(bsp), "-o", str(out), "--flavour", "ldr", "--compress", "zstd", "-q"]) == 0
    assert checked() == 0
    other = write_map(maps, build_rooms("per_leaf"), "rooms.bsp")  # the map changed under the sidecar
    assert main(["build", str(other), "-o", str(out), "--check", "-q"]) == 1
    assert "differs" in capsys.readouterr().err
    # The recorded HDR side is gone from the map: stale (exit 1), not an error.
    assert main(["build", str(bsp), "-o", str(out), "--flavour", "hdr", "-q"]) == 0
    write_map(maps, build_rooms("indexed", hdr="none"), "rooms.bsp")
    assert main(["build", str(bsp), "-o", str(out), "--check"]) == 1
    err = capsys.readouterr().err
    assert "HDR side, which the BSP no longer has" in err and "Traceback" not in err


def test_check_of_a_broken_sidecar_is_stale(bsp: Path, tmp_path: Path) -> None:
    out = tmp_path / "sc"
    build(bsp, out)
    (out / MANIFEST_NAME).write_text("not json")
    _, problems = check(bsp, out)
    assert problems and "differs" in " ".join(problems)


# --------------------------------------------------------------------------------------------
# inspect: bytes read and the lumps read agree


@pytest.mark.parametrize("path", real_map_params())
def test_inspect_bytes_read_is_the_lumps_listed(path: Path | None, capsys: pytest.CaptureFixture[str]) -> None:
    require_real_maps()
    assert path is not None
    assert main(["inspect", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["bytesRead"] == 1036 + sum(lump["storedBytes"] for lump in info["lumpsUsed"].values())
    assert {lump["index"] for lump in info["lumpsSized"].values()} <= {8, 53}
    assert main(["inspect", str(path)]) == 0
    text = capsys.readouterr().out
    assert f"lumps read ({info['bytesRead']:,} of" in text
    if path.name == "cs_crackhouse.bsp":  # the case: 399 kB read, lump 8 (1.2 MB) only sized
        assert info["bytesRead"] == 399_005 and "lighting" not in info["lumpsUsed"]
        assert info["lumpsSized"]["lighting"]["storedBytes"] == 1_223_128


def test_a_zstd_level_out_of_range_is_one_line(bsp: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for level in ("23", "-200000"):
        assert main(["build", str(bsp), "-o", str(tmp_path / "out"), "--compress", "zstd", "--zstd-level", level]) == 2
        assert "zstd level: expected -131072..22" in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------------------------------
# Commands that write one file (-o): an earlier run's output is replaced, a user's file never is.

ONE_FILE_COMMANDS = {
    "lookup": lambda d, out: ["lookup", str(d / "sidecar"), "--point", "0,0,0", "-o", str(out)],
    "props": lambda d, out: ["props", str(d / "sidecar"), "-o", str(out)],
    "index": lambda d, out: ["index", str(d / "root"), "-o", str(out)],
    "preview": lambda d, out: ["preview", str(d / "map.bsp"), "-o", str(out)],
}


@pytest.fixture(scope="module")
def one_file_inputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("one_file")
    (d / "map.bsp").write_bytes(sample_map_bytes())
    assert main(["build", str(d / "map.bsp"), "-o", str(d / "sidecar"), "-q"]) == 0
    assert main(["build", str(d / "map.bsp"), "--out-root", str(d / "root"), "-q"]) == 0
    return d


@pytest.mark.parametrize("command", sorted(ONE_FILE_COMMANDS))
@pytest.mark.parametrize("existing", ["a user's file", "a folder", "an earlier output"])
def test_a_one_file_command_replaces_only_its_own_output(
    command: str, existing: str, one_file_inputs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out.file"
    args = ONE_FILE_COMMANDS[command](one_file_inputs, out)
    if existing == "a user's file":
        out.write_bytes(b"PK\x03\x04 my notes, not a leafcube output\n")  # even a zip-looking one survives
        assert main(args) == 2
        assert out.read_bytes() == b"PK\x03\x04 my notes, not a leafcube output\n"
        assert "left as it is" in _one_line(capsys.readouterr().err)
    elif existing == "a folder":
        out.mkdir()
        (out / "keep.txt").write_text("mine")
        assert main(args) == 2
        assert (out / "keep.txt").read_text() == "mine"
        assert "is a folder" in _one_line(capsys.readouterr().err)
    else:
        assert main(args) == 0
        first = out.read_bytes()
        assert main(args) == 0, capsys.readouterr().err
        assert out.read_bytes() == first
