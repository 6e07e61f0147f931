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

import contextlib
import gc
import hashlib
import json
import os
import re
import signal
import struct
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from leafcube.bsp.world import FlavourChoice
from leafcube.errors import LeafcubeError, SidecarError
from leafcube.sidecar.manifest import parse_manifest_bytes
from leafcube.sidecar.write import DEFAULT_ZSTD_LEVEL, check_output_file, is_sidecar_folder, write_file_atomic

if TYPE_CHECKING:  # imported only where there is no os.fork (~15 ms of start-up otherwise)
    from concurrent.futures import Future, ProcessPoolExecutor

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
    """A process pool for a platform without os.fork (:func:`_run_pool`); the default start method."""
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=workers)


def run_batch(
    tasks: Sequence[BuildTask],
    jobs: int,
    on_outcome: Callable[[int, MapOutcome], None] | None = None,
    work: Callable[[BuildTask], MapOutcome] = run_task,
) -> list[MapOutcome]:
    """Run ``work`` on every task with up to ``jobs`` worker processes (1, or one task: in this process).

    ``on_outcome(i, outcome)`` is called for task ``i`` in task order, as soon as it and every task
    before it are done. A worker that dies (killed, out of memory) fails no map by itself: the map it
    was building is run again alone, in a fresh worker, once the others are done, so only a map that
    kills its own worker fails ("the worker process building it ended abruptly"). Workers are forked
    where os.fork exists (``work`` and the tasks are inherited, the outcomes sent back pickled);
    elsewhere they are a ProcessPoolExecutor's, and ``work`` must be picklable. An exception ``work``
    raises (a bug: run_task turns every LeafcubeError into an outcome) is raised here.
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
    if not _can_fork():
        _run_pool(tasks, min(jobs, len(tasks)), work, settle)
        return [o for o in outcomes if o is not None]
    # The build's modules are imported once, here, not by every worker at its first map; then frozen while
    # workers are forked: the objects the parent holds are never visited by a worker's garbage collector, so
    # their memory pages stay shared instead of being copied into every worker.
    import leafcube.build  # noqa: F401

    gc.freeze()
    try:
        died = _run_forked(tasks, range(len(tasks)), min(jobs, len(tasks)), work, settle)
        for i in died:  # alone now, each in a fresh worker: a map that kills its worker again fails
            t0 = time.perf_counter()
            if _run_forked(tasks, [i], 1, work, settle):
                settle(i, _ended_abruptly(tasks[i], time.perf_counter() - t0))
    finally:
        gc.unfreeze()
    return [o for o in outcomes if o is not None]


def _can_fork() -> bool:
    return hasattr(os, "fork")


def _ended_abruptly(task: BuildTask, seconds: float) -> MapOutcome:
    return MapOutcome(
        task.bsp,
        task.out,
        error=f"{task.bsp.name}: the worker process building it ended abruptly (killed or out of memory)",
        seconds=seconds,
    )


KILL_AFTER: Final = 2.0  # seconds a worker has to end its map after the batch is interrupted
_LENGTH: Final = struct.Struct("<Q")  # a result message's length, before its pickle
_INDEX: Final = struct.Struct("<q")  # a task index sent to a worker


@dataclass
class _Worker:
    """A forked worker: its pid, the pipe ends this process keeps, the task it builds, what it sent so far."""

    pid: int
    tasks_fd: int  # task indices to it
    results_fd: int  # pickled (index, raised, outcome or exception) from it
    current: int | None = None
    received: bytearray = field(default_factory=bytearray)


def _run_forked(
    tasks: Sequence[BuildTask],
    indices: Iterable[int],
    workers: int,
    work: Callable[[BuildTask], MapOutcome],
    settle: Callable[[int, MapOutcome], None],
) -> list[int]:
    """``work`` on ``tasks[i]`` for each of ``indices`` in ``workers`` forked processes, one map at a time
    each (the next index sent as one finishes), each outcome to ``settle`` as it arrives. Returns the
    indices whose worker died while building them (a dead worker is replaced while maps remain).

    A few system calls a map where a ProcessPoolExecutor takes threads, queues and ~50 ms of imports and
    shutdown per batch (most of a small batch's parallel gain): the workers inherit ``work`` and the tasks,
    and only the outcomes cross a pipe.
    """
    import pickle
    import select

    pending = list(indices)[::-1]  # popped from the end: in the given order
    died: list[int] = []
    live: dict[int, _Worker] = {}  # by results_fd

    def feed(worker: _Worker) -> None:
        worker.current = None
        if pending:
            try:
                os.write(worker.tasks_fd, _INDEX.pack(pending[-1]))
                worker.current = pending.pop()
                return
            except BrokenPipeError:  # it was killed between two maps: the map stays pending
                pass
        os.close(worker.tasks_fd)  # no more maps for it (the end of its input): it exits
        worker.tasks_fd = -1

    def start() -> None:
        worker = _fork_worker(tasks, work, [fd for w in live.values() for fd in (w.tasks_fd, w.results_fd) if fd >= 0])
        live[worker.results_fd] = worker
        feed(worker)

    try:
        for _ in range(min(workers, len(pending))):
            start()
        while live:
            ready, _, _ = select.select(list(live), [], [])
            for fd in ready:
                worker = live[fd]
                chunk = os.read(fd, 1 << 16)
                if not chunk:  # it exited: after its last map, or while building one (killed, out of memory)
                    del live[fd]
                    _reap(worker)
                    if worker.current is not None:
                        died.append(worker.current)
                    if pending:  # maps are left only when it died: a fresh worker takes its place
                        start()
                    continue
                worker.received += chunk
                while len(worker.received) >= _LENGTH.size:
                    (size,) = _LENGTH.unpack_from(worker.received)
                    if len(worker.received) < _LENGTH.size + size:
                        break
                    message = bytes(worker.received[_LENGTH.size : _LENGTH.size + size])
                    del worker.received[: _LENGTH.size + size]
                    i, raised, payload = pickle.loads(message)
                    if raised:
                        raise payload
                    feed(worker)
                    settle(i, payload)
    finally:
        for worker in live.values():  # only after an exception here: none is left otherwise
            _reap(worker, kill=True)
    return died


def _reap(worker: _Worker, *, kill: bool = False) -> None:
    """Close this process's ends of the worker's pipes (the end of its input: it exits after its map) and
    wait for it. With ``kill`` (this process was interrupted or failed), for at most KILL_AFTER seconds,
    then it is killed. Not interrupted: a Ctrl-C at a terminal has interrupted it already (its map then
    removes its temporary folder), and a second interrupt could cut that short."""
    for fd in (worker.tasks_fd, worker.results_fd):
        if fd >= 0:
            os.close(fd)
    worker.tasks_fd = worker.results_fd = -1
    if kill:
        deadline = time.monotonic() + KILL_AFTER
        with contextlib.suppress(ChildProcessError):
            while os.waitpid(worker.pid, os.WNOHANG) == (0, 0):
                if time.monotonic() > deadline:
                    os.kill(worker.pid, signal.SIGKILL)
                    break
                time.sleep(0.005)
            else:
                return
    with contextlib.suppress(ChildProcessError):
        os.waitpid(worker.pid, 0)


def _fork_worker(tasks: Sequence[BuildTask], work: Callable[[BuildTask], MapOutcome], others: list[int]) -> _Worker:
    """Fork a worker; ``others`` are the pipe ends of the live workers, which the new one closes (a worker
    holding another's task pipe open would keep that one from ever seeing the end of its input)."""
    task_read, task_write = os.pipe()
    result_read, result_write = os.pipe()
    for stream in (sys.stdout, sys.stderr):  # nothing buffered before the fork is written twice
        with contextlib.suppress(Exception):
            stream.flush()
    pid = os.fork()
    if pid == 0:  # the worker: never returns
        code = 1
        try:
            for fd in (*others, task_write, result_read):
                os.close(fd)
            _serve(tasks, work, task_read, result_write)
            code = 0
        finally:
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(Exception):
                    stream.flush()
            os._exit(code)
    os.close(task_read)
    os.close(result_write)
    return _Worker(pid, task_write, result_read)


def _serve(tasks: Sequence[BuildTask], work: Callable[[BuildTask], MapOutcome], task_fd: int, result_fd: int) -> None:
    """A worker's loop: read a task index, build it, send (index, raised, outcome or exception) back; until
    the end of its input."""
    import pickle
    import traceback

    while True:
        data = os.read(task_fd, _INDEX.size)
        if len(data) < _INDEX.size:
            return
        (i,) = _INDEX.unpack(data)
        try:
            message = pickle.dumps((i, False, work(tasks[i])))
        except BaseException as exc:  # a bug in work: the parent raises it (with this traceback)
            exc.add_note(f"in the worker process building {tasks[i].bsp}:\n{traceback.format_exc()}")
            try:
                message = pickle.dumps((i, True, exc))
            except Exception:  # an exception that cannot be pickled: its text
                message = pickle.dumps((i, True, RuntimeError(traceback.format_exc())))
        message = _LENGTH.pack(len(message)) + message
        view = memoryview(message)
        while view:
            view = view[os.write(result_fd, view) :]


def _run_pool(
    tasks: Sequence[BuildTask],
    workers: int,
    work: Callable[[BuildTask], MapOutcome],
    settle: Callable[[int, MapOutcome], None],
) -> None:
    """:func:`run_batch` without os.fork: a ProcessPoolExecutor; a worker that dies breaks the pool, and
    every map it left unfinished is run again alone in a fresh pool."""
    from concurrent.futures.process import BrokenProcessPool

    broken: list[int] = []
    with _pool(workers) as pool:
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
            outcome = _ended_abruptly(task, time.perf_counter() - t0)
        settle(i, outcome)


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
