"""Batches: --jobs gives what one job gives (byte for byte, in the same order), a broken map or a dying
worker fails alone, --shard K/N partitions any list exactly, and `leafcube index` lists every sidecar.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

import pytest

from conftest import real_map_paths, require_real_maps
from designed_maps import build_rooms
from leafcube import batch
from leafcube.batch import (
    INDEX_FORMAT,
    BuildTask,
    MapOutcome,
    encode_index,
    index_entries,
    parse_shard,
    run_batch,
    run_task,
    select_shard,
    shard_of,
)
from leafcube.cli import main
from leafcube.errors import LeafcubeError, SidecarError

TIMING = re.compile(r" [0-9.]+s\b")  # per-map and total seconds: the only part of the output that may vary


def _folder(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


def _tree(root: Path) -> dict[str, dict[str, bytes]]:
    return {d.name: _folder(d) for d in sorted(root.iterdir()) if d.is_dir()}


@pytest.fixture
def maps(tmp_path: Path) -> list[Path]:
    """Five good maps of three layouts and two broken ones, in a deliberately unsorted order."""
    folder = tmp_path / "maps"
    folder.mkdir()
    layouts = {"m_rooms": "indexed", "c_inline": "inline", "x_per_leaf": "per_leaf", "a_rooms2": "indexed"}
    paths = []
    for name, layout in layouts.items():
        path = folder / f"{name}.bsp"
        path.write_bytes(build_rooms(layout).data)
        paths.append(path)
    (folder / "b_truncated.bsp").write_bytes(build_rooms("indexed").data[:700])
    paths.insert(1, folder / "b_truncated.bsp")
    paths.append(folder / "z_missing.bsp")  # never written
    lzma = folder / "k_lzma.bsp"
    lzma.write_bytes(build_rooms("indexed", compress=True, version=21, l4d2_order=True).data)
    paths.append(lzma)
    return paths


@pytest.mark.parametrize("jobs", [2, 3, 8])
def test_jobs_give_what_one_job_gives(
    maps: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], jobs: int
) -> None:
    one, many = tmp_path / "one", tmp_path / "many"
    assert main(["build", *map(str, maps), "--out-root", str(one), "--jobs", "1"]) == 1
    err_one = capsys.readouterr().err
    assert main(["build", *map(str, maps), "--out-root", str(many), "--jobs", str(jobs)]) == 1
    err_many = capsys.readouterr().err
    assert _tree(one) == _tree(many)
    assert sorted(_tree(many)) == sorted(p.stem for p in maps if p.stem[0] not in "bz")
    # The same lines in the same (given) order; only the seconds and the jobs note differ.
    note = f" ({min(jobs, len(maps))} jobs)"
    strip = [TIMING.sub("", line).replace(note, "").replace(str(many), "ROOT") for line in err_many.splitlines()]
    assert strip == [TIMING.sub("", line).replace(str(one), "ROOT") for line in err_one.splitlines()]
    assert f"built 5 of {len(maps)} maps" in err_many and "2 failed:" in err_many
    for n in range(1, len(maps) + 1):
        assert err_many.splitlines()[n - 1].startswith(f"[{n}/{len(maps)}] "), err_many


def test_check_with_jobs(maps: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "site"
    assert main(["build", *map(str, maps), "--out-root", str(root), "-q"]) == 1
    (root / "c_inline" / "arrays.bin").write_bytes(b"stale")
    capsys.readouterr()
    assert main(["build", *map(str, maps), "--out-root", str(root), "--check", "--jobs", "2"]) == 1
    err = capsys.readouterr().err
    assert "c_inline.bsp: stale sidecar" in err
    assert f"checked 4 of {len(maps)} maps" in err  # 5 good maps, one of them stale


def _exit_on_lzma(task: BuildTask) -> MapOutcome:
    """A worker that dies (as if killed) on one map and builds the others."""
    if task.bsp.stem == "k_lzma":
        os._exit(9)
    return run_task(task)


def test_a_dying_worker_fails_its_map_alone(maps: list[Path], tmp_path: Path) -> None:
    tasks = [BuildTask(p, tmp_path / "site" / p.stem) for p in maps]
    seen: list[int] = []
    outcomes = run_batch(tasks, 2, lambda i, o: seen.append(i), work=_exit_on_lzma)
    assert seen == list(range(len(tasks)))  # every outcome, in order, once
    by_name = {o.bsp.stem: o for o in outcomes}
    assert by_name["k_lzma"].error is not None and "ended abruptly" in by_name["k_lzma"].error
    assert by_name["b_truncated"].error is not None and by_name["z_missing"].error is not None
    good = [p.stem for p in maps if p.stem[0] not in "bzk"]
    assert all(by_name[name].error is None for name in good)
    assert sorted(d.name for d in (tmp_path / "site").iterdir()) == sorted(good)


def test_run_batch_refuses_no_jobs() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        run_batch([], 0)


@pytest.mark.parametrize("text", ["0", "-1", "two", "1.5", ""])
def test_bad_jobs_refused(text: str, maps: list[Path], tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["build", str(maps[0]), "--out-root", str(tmp_path / "s"), "--jobs", text])
    assert exc.value.code == 2
    assert not (tmp_path / "s").exists()


# --- shards ---------------------------------------------------------------------------------------

NAMES = [f"map_{i:04d}" for i in range(300)] + ["de_dust2", "cs_office", "ÜBERMAP", "a b", "x" * 200]


@pytest.mark.parametrize("count", [1, 2, 3, 4, 7, 16])
def test_shards_partition_exactly(count: int) -> None:
    paths = [Path(f"/maps/{n}.bsp") for n in NAMES]
    parts = [select_shard(paths, k, count) for k in range(1, count + 1)]
    assert sorted(p for part in parts for p in part) == sorted(paths)  # every map once across shards
    assert sum(len(part) for part in parts) == len(paths)
    for part in parts:
        assert part == [p for p in paths if p in part]  # each keeps the given order
    if count > 1:
        assert all(part for part in parts)  # 305 names over <= 16 shards: none empty


def test_shard_is_by_name_alone() -> None:
    # Independent of the list and of the folder: the sha256 of the name (first 8 bytes, big-endian) mod N.
    for name in NAMES[:50] + NAMES[-5:]:
        expected = int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "big") % 5 + 1
        assert shard_of(name, 5) == expected
        assert select_shard([Path("a") / f"{name}.bsp", Path("b/other.bsp")], expected, 5)[0].stem == name


@pytest.mark.parametrize(
    ("text", "expected"), [("1/1", (1, 1)), ("2/4", (2, 4)), (" 4/4 ", (4, 4)), ("10/12", (10, 12))]
)
def test_parse_shard(text: str, expected: tuple[int, int]) -> None:
    assert parse_shard(text) == expected


@pytest.mark.parametrize("text", ["0/4", "5/4", "1/0", "1", "a/b", "1/2/3", "-1/2", "01/2"])
def test_parse_shard_refuses(text: str) -> None:
    with pytest.raises(LeafcubeError, match="expected K/N"):
        parse_shard(text)


def test_cli_shards_build_every_map_once(maps: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = [p for p in maps if p.stem[0] not in "bz"]
    whole = tmp_path / "whole"
    assert main(["build", *map(str, good), "--out-root", str(whole), "-q"]) == 0
    capsys.readouterr()
    site = tmp_path / "site"
    built: list[str] = []
    for k in (1, 2, 3):
        before = set(os.listdir(site)) if site.exists() else set()
        assert main(["build", *map(str, good), "--out-root", str(site), "--shard", f"{k}/3"]) == 0
        err = capsys.readouterr().err
        mine = [p.stem for p in select_shard(good, k, 3)]
        assert err.splitlines()[0] == f"shard {k}/3: {len(mine)} of {len(good)} maps"
        assert f"built {len(mine)} of {len(mine)} maps" in err
        after = set(os.listdir(site)) if site.exists() else set()  # an empty shard makes no folder
        assert after - before == set(mine)
        built += mine
    assert sorted(built) == sorted(p.stem for p in good)
    assert _tree(site) == _tree(whole)


def test_cli_shard_refusals(maps: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["build", str(maps[0]), "-o", str(tmp_path / "one"), "--shard", "1/2"]) == 2
    assert "--shard takes --out-root" in capsys.readouterr().err
    assert main(["build", str(maps[0]), "--out-root", str(tmp_path / "s"), "--shard", "3/2"]) == 2
    assert "expected K/N" in capsys.readouterr().err
    assert not (tmp_path / "one").exists() and not (tmp_path / "s").exists()


# --- the index ------------------------------------------------------------------------------------


def test_index_lists_every_sidecar(maps: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = [p for p in maps if p.stem[0] not in "bz"]
    a, b = tmp_path / "site", tmp_path / "other"
    assert main(["build", *map(str, good[:2]), "--out-root", str(a), "-q"]) == 0
    assert main(["build", *map(str, good[2:]), "--out-root", str(b), "-q", "--compress", "zstd"]) == 0
    (a / "notes").mkdir()  # not a sidecar: left out
    (a / "README.txt").write_text("hello")
    index = a / "index.json"
    assert main(["index", str(a), str(b), "-o", str(index)]) == 0
    assert f"indexed {len(good)} sidecars -> {index}" in capsys.readouterr().err
    doc = json.loads(index.read_bytes())
    assert doc["format"] == INDEX_FORMAT and doc["count"] == len(good)
    entries = doc["sidecars"]
    assert [e["name"] for e in entries] == sorted(p.stem for p in good)
    for e in entries:
        folder = (index.parent / e["path"]).resolve()
        manifest = json.loads((folder / "manifest.json").read_bytes())
        source = next(p for p in good if p.stem == e["name"])
        assert e["sourceSha256"] == hashlib.sha256(source.read_bytes()).hexdigest() == manifest["source"]["sha256"]
        assert e["sourceByteLength"] == source.stat().st_size
        assert e["sourceFileName"] == source.name
        assert e["manifestByteLength"] == (folder / "manifest.json").stat().st_size
        assert e["storedByteLength"] == (folder / e["bufferUri"]).stat().st_size
        assert e["byteLength"] == manifest["buffer"]["byteLength"]
        assert e["compression"] == ("zstd" if folder.parent == b else "none")
        assert e["formatVersion"] == manifest["formatVersion"]
    first = index.read_bytes()
    assert main(["index", str(a), str(b), "-o", str(index)]) == 0  # the index itself is not a sidecar
    assert index.read_bytes() == first  # deterministic
    assert encode_index(index_entries([a, b], index)) == first


def test_index_refuses_two_sidecars_of_one_name(maps: list[Path], tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["build", str(maps[0]), "--out-root", str(a), "-q"]) == 0
    assert main(["build", str(maps[0]), "--out-root", str(b), "-q"]) == 0
    with pytest.raises(SidecarError, match="both sidecars named 'm_rooms'"):
        index_entries([a, b], tmp_path / "index.json")
    assert main(["index", str(a), str(b), "-o", str(tmp_path / "index.json")]) == 2
    assert not (tmp_path / "index.json").exists()


def test_index_refuses_a_broken_sidecar(maps: list[Path], tmp_path: Path) -> None:
    a = tmp_path / "a"
    assert main(["build", str(maps[0]), "--out-root", str(a), "-q"]) == 0
    (a / "m_rooms" / "arrays.bin").write_bytes(b"short")
    with pytest.raises(SidecarError, match=r"arrays\.bin: expected the buffer of"):
        index_entries([a], tmp_path / "index.json")
    with pytest.raises(SidecarError, match="is not a folder"):
        index_entries([tmp_path / "absent"], tmp_path / "index.json")


# --- the shared maps ------------------------------------------------------------------------------


def test_shared_maps_with_two_jobs_are_byte_identical(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    require_real_maps()
    paths = real_map_paths()
    one, two = tmp_path / "one", tmp_path / "two"
    assert main(["build", *map(str, paths), "--out-root", str(one), "--jobs", "1", "-q"]) == 0
    assert main(["build", *map(str, paths), "--out-root", str(two), "--jobs", "2", "-q"]) == 0
    assert _tree(one) == _tree(two)
    assert len(_tree(two)) == len(paths)
    capsys.readouterr()


def _raise_on_lzma(task: BuildTask) -> MapOutcome:
    """A bug in a worker (not a LeafcubeError): the batch raises it."""
    if task.bsp.stem == "k_lzma":
        raise ZeroDivisionError("a bug")
    return run_task(task)


def test_a_bug_in_a_worker_is_raised(maps: list[Path], tmp_path: Path) -> None:
    tasks = [BuildTask(p, tmp_path / "site" / p.stem) for p in maps]
    with pytest.raises(ZeroDivisionError, match="a bug") as raised:
        run_batch(tasks, 2, work=_raise_on_lzma)
    assert any("k_lzma.bsp" in note for note in getattr(raised.value, "__notes__", []))  # where, with its traceback


@pytest.mark.parametrize("fork", [True, False], ids=["forked", "process-pool"])
def test_both_pools_give_every_outcome_and_survive_a_dying_worker(
    maps: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fork: bool
) -> None:
    """Forked workers where os.fork exists; a ProcessPoolExecutor elsewhere (taken here without os.fork)."""
    if not fork:
        monkeypatch.setattr(batch, "_can_fork", lambda: False)
    good = [p for p in maps if p.stem != "k_lzma"]
    alone = run_batch([BuildTask(p, tmp_path / "alone" / p.stem) for p in good], 1)
    many = run_batch([BuildTask(p, tmp_path / "site" / p.stem) for p in maps], 3, work=_exit_on_lzma)
    assert [o.bsp for o in many] == maps
    by_name = {o.bsp.stem: o for o in many}
    assert "ended abruptly" in str(by_name.pop("k_lzma").error)
    here = str(tmp_path / "alone"), str(tmp_path / "site")
    assert [(o.status, o.warnings, o.error) for o in by_name.values()] == [
        (o.status, o.warnings, None if o.error is None else o.error.replace(*here)) for o in alone
    ]
    assert _tree(tmp_path / "site") == _tree(tmp_path / "alone")


def test_an_interrupted_batch_leaves_no_worker(maps: list[Path], tmp_path: Path) -> None:
    """Ctrl-C in the parent (here raised by the progress callback): the workers finish their map and end,
    none is left running or unreaped, and no temporary folder is left beside the sidecars."""

    def interrupt(i: int, outcome: MapOutcome) -> None:
        raise KeyboardInterrupt

    tasks = [BuildTask(p, tmp_path / "site" / p.stem) for p in maps]
    with pytest.raises(KeyboardInterrupt):
        run_batch(tasks, 3, interrupt)
    with pytest.raises(ChildProcessError):  # no child process at all: every worker was waited for
        os.waitpid(-1, os.WNOHANG)
    assert not [p.name for p in (tmp_path / "site").iterdir() if p.name.startswith(".")]
