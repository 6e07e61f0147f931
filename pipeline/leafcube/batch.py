"""Many maps at once: parallel builds (``--jobs``), CI shards (``--shard K/N``) and the index of a site's sidecars.

A batch builds each map exactly as ``build`` does alone (the same bytes), each in a worker process of
its own when ``jobs > 1``; the outcomes come back in the order the maps were given, whatever order
the workers finish in, so progress and summaries are deterministic. A map that fails (a broken BSP,
a refused output folder, even a worker that dies) is one failed outcome; every other map still builds.

Shards are chosen by map name alone (the sha256 of the name, modulo N), so N CI runners given the
same list each build a disjoint part and every map is in exactly one shard; a map keeps its shard
when others are added or removed. :func:`write_index` is the merge step: one JSON index of every
sidecar under some folders (name, source sha256, sizes), for a web client to find them.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import re
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from leafcube.bsp.world import FlavourChoice
from leafcube.errors import LeafcubeError, SidecarError
from leafcube.sidecar.manifest import parse_manifest_bytes
from leafcube.sidecar.write import DEFAULT_ZSTD_LEVEL, check_output_file, is_sidecar_folder, write_file_atomic

INDEX_FORMAT: Final = "leafcube.index"
INDEX_VERSION: Final = "1.0"
_SHARD: Final = re.compile(r"([1-9][0-9]*)/([1-9][0-9]*)")


@dataclass(frozen=True)
class BuildTask:
    """One map of a batch: build (or with ``check``, compare) ``bsp`` into ``out``."""

    bsp: Path
    out: Path
    flavour: FlavourChoice | None = None  # None: auto (with check: what the sidecar records)
    compression: str | None = None  # None: none (with check: what the sidecar records)
    zstd_level: int | None = None  # None: the default (with check: any level)
    check: bool = False
    game_dir: Path | None = None  # static props: the game folder their model files are looked up in


@dataclass(frozen=True)
class MapOutcome:
    """What happened to one map: ``error`` (the map failed), else ``status`` (one line) and any
    staleness ``problems`` (only with check); ``warnings`` of the build; wall seconds it took."""

    bsp: Path
    out: Path
    status: str = ""
    warnings: tuple[str, ...] = ()
    problems: tuple[str, ...] = ()
    error: str | None = None
    seconds: float = 0.0


def run_task(task: BuildTask) -> MapOutcome:
    """Build or check one map; a LeafcubeError becomes the outcome's ``error`` (anything else, a bug, raises)."""
    from leafcube.build import build, check_with_options

    t0 = time.perf_counter()
    try:
        if task.check:
            result, problems, used = check_with_options(
                task.bsp,
                task.out,
                flavour=task.flavour,
                compression=task.compression,
                zstd_level=task.zstd_level,
                game_dir=task.game_dir,
            )
            level = f" level {used.zstd_level}" if used.compression == "zstd" and used.zstd_level is not None else ""
            told = f"compared with a build --flavour {used.flavour} --compress {used.compression}{level}"
            told += f", {' and '.join(used.recorded)} as the sidecar records" if used.recorded else ""
            status = f"up to date, {told}" if not problems else told
        else:
            result = build(
                task.bsp,
                task.out,
                flavour=task.flavour or "auto",
                compression=task.compression or "none",
                zstd_level=task.zstd_level if task.zstd_level is not None else DEFAULT_ZSTD_LEVEL,
                game_dir=task.game_dir,
            )
            problems = []
            m = result.files.manifest
            status = (
                f"{m.lighting.flavour or 'unlit'}, {m.counts['nodes']} nodes, {m.counts['leafs']} leafs, "
                f"{m.counts['samples']} samples, {m.buffer.stored_byte_length:,} bytes"
            )
    except LeafcubeError as exc:
        return MapOutcome(task.bsp, task.out, error=str(exc), seconds=time.perf_counter() - t0)
    return MapOutcome(task.bsp, task.out, status, result.warnings, tuple(problems), seconds=time.perf_counter() - t0)


def default_jobs() -> int:
    """The CPUs this process may run on (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def _pool(workers: int) -> ProcessPoolExecutor:
    # fork where there is one: a worker starts with leafcube and numpy already imported (~0.2 s each otherwise).
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else None)
    return ProcessPoolExecutor(max_workers=workers, mp_context=context)


def run_batch(
    tasks: Sequence[BuildTask],
    jobs: int,
    on_outcome: Callable[[int, MapOutcome], None] | None = None,
    work: Callable[[BuildTask], MapOutcome] = run_task,
) -> list[MapOutcome]:
    """Run ``work`` on every task with up to ``jobs`` worker processes (1, or one task: in this process).

    ``on_outcome(i, outcome)`` is called for task ``i`` in task order, as soon as it and every task
    before it are done. A worker that dies (killed, out of memory) breaks its pool: the tasks it left
    unfinished are run again one at a time, each in a fresh worker, so only a map that kills its own
    worker fails ("the worker process building it ended abruptly"). ``work`` must be picklable.
    """
    if jobs < 1:
        raise ValueError(f"jobs: expected at least 1, found {jobs}")
    outcomes: list[MapOutcome | None] = [None] * len(tasks)
    shown = 0

    def settle(i: int, outcome: MapOutcome) -> None:
        nonlocal shown
        outcomes[i] = outcome
        while shown < len(tasks) and outcomes[shown] is not None:
            if on_outcome is not None:
                on_outcome(shown, outcomes[shown])  # type: ignore[arg-type]
            shown += 1

    if jobs == 1 or len(tasks) <= 1:
        for i, task in enumerate(tasks):
            settle(i, work(task))
        return [o for o in outcomes if o is not None]
    broken: list[int] = []
    with _pool(min(jobs, len(tasks))) as pool:
        futures: list[Future[MapOutcome]] = [pool.submit(work, task) for task in tasks]
        for i, future in enumerate(futures):
            try:
                outcome = future.result()
            except BrokenProcessPool:  # settle() holds every later outcome until this one is retried
                broken.append(i)
                continue
            settle(i, outcome)
    for i in broken:
        task = tasks[i]
        t0 = time.perf_counter()
        try:
            with _pool(1) as alone:
                outcome = alone.submit(work, task).result()
        except BrokenProcessPool:
            outcome = MapOutcome(
                task.bsp,
                task.out,
                error=f"{task.bsp.name}: the worker process building it ended abruptly (killed or out of memory)",
                seconds=time.perf_counter() - t0,
            )
        settle(i, outcome)
    return [o for o in outcomes if o is not None]


# --- shards ---------------------------------------------------------------------------------------


def parse_shard(text: str) -> tuple[int, int]:
    """``K/N`` (1 <= K <= N) as (K, N)."""
    m = _SHARD.fullmatch(text.strip())
    if m is None or int(m.group(1)) > int(m.group(2)):
        raise LeafcubeError(f"--shard {text}: expected K/N with 1 <= K <= N (e.g. 2/4: the second of four shards)")
    return int(m.group(1)), int(m.group(2))


def shard_of(name: str, count: int) -> int:
    """The shard (1..count) of the map named ``name`` (its file name without .bsp): the sha256 of its
    UTF-8 bytes, as a big-endian integer, modulo ``count``, plus one. The same on every machine."""
    digest = hashlib.sha256(name.encode("utf-8", "surrogateescape")).digest()
    return int.from_bytes(digest[:8], "big") % count + 1


def select_shard(maps: Iterable[Path], shard: int, count: int) -> list[Path]:
    """The maps of shard ``shard`` of ``count``, in the given order (by :func:`shard_of` of each stem)."""
    return [p for p in maps if shard_of(p.stem, count) == shard]


# --- the index ------------------------------------------------------------------------------------


def index_entries(roots: Sequence[str | os.PathLike[str]], index_path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """One entry per sidecar folder directly under each of ``roots``, sorted by name: ``name`` (the
    folder's name), ``path`` (the folder relative to the index file's folder, with /), the source BSP's
    ``sourceFileName``, ``sourceSha256`` and ``sourceByteLength``, and the sidecar's ``formatVersion``,
    ``flavour`` (null: unlit), ``manifestByteLength``, ``bufferUri``, ``compression``, ``byteLength``
    (uncompressed buffer) and ``storedByteLength`` (bytes): what a client needs to pick and fetch one.

    Entries that are not sidecar folders (files, other folders) are left out; a sidecar whose
    manifest does not parse, or two sidecars of one name, raise SidecarError naming them.
    """
    base = Path(os.path.abspath(Path(index_path).parent))
    seen: dict[str, Path] = {}
    entries: list[dict[str, Any]] = []
    for root in map(Path, roots):
        if not root.is_dir():
            raise SidecarError(f"index: {root} is not a folder (expected an --out-root of leafcube build)")
        for folder in sorted(root.iterdir()):
            if folder.is_symlink() or not folder.is_dir() or not is_sidecar_folder(folder):
                continue
            name = folder.name
            if name in seen:
                raise SidecarError(
                    f"index: {seen[name]} and {folder} are both sidecars named {name!r}; "
                    "a client could not tell them apart (rename one map)"
                )
            seen[name] = folder
            manifest_path = folder / "manifest.json"
            data = manifest_path.read_bytes()
            m = parse_manifest_bytes(data, str(manifest_path))
            stored = folder / m.buffer.uri
            if not stored.is_file() or stored.stat().st_size != m.buffer.stored_byte_length:
                found = f"{stored.stat().st_size} bytes" if stored.is_file() else "no such file"
                raise SidecarError(
                    f"index: {stored}: expected the buffer of {m.buffer.stored_byte_length} bytes the manifest "
                    f"declares, found {found}"
                )
            entries.append(
                {
                    "name": name,
                    "path": Path(os.path.relpath(os.path.abspath(folder), base)).as_posix(),
                    "sourceFileName": m.source.file_name,
                    "sourceSha256": m.source.sha256,
                    "sourceByteLength": m.source.byte_length,
                    "formatVersion": m.format_version,
                    "flavour": m.lighting.flavour,
                    "manifestByteLength": len(data),
                    "bufferUri": m.buffer.uri,
                    "compression": m.buffer.compression,
                    "byteLength": m.buffer.byte_length,
                    "storedByteLength": m.buffer.stored_byte_length,
                }
            )
    entries.sort(key=lambda e: e["name"])
    return entries


def encode_index(entries: list[dict[str, Any]]) -> bytes:
    """The index file's bytes: deterministic (sorted entries, fixed key order, no time stamps)."""
    doc = {"format": INDEX_FORMAT, "indexVersion": INDEX_VERSION, "count": len(entries), "sidecars": entries}
    return (json.dumps(doc, indent=1, ensure_ascii=False) + "\n").encode("utf-8")


def _is_index(path: Path) -> bool:
    """Whether ``path`` is a file :func:`write_index` wrote, which may be replaced: it begins as
    :func:`encode_index` begins every index (its ``format`` key first)."""
    head = encode_index([])[: len('{\n "format": ""') + len(INDEX_FORMAT)]
    with open(path, "rb") as stream:
        return stream.read(len(head)) == head


def write_index(roots: Sequence[str | os.PathLike[str]], index_path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """:func:`index_entries` of ``roots`` written to ``index_path`` atomically; the entries."""
    check_output_file(index_path, command="index", kind="a leafcube index", ours=_is_index)
    entries = index_entries(roots, index_path)
    data = encode_index(entries)
    write_file_atomic(index_path, lambda stream: stream.write(data))
    return entries
