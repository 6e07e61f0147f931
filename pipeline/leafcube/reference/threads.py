"""Independent blocks of numpy work on a few threads: numpy releases the GIL inside its loops, so blocks that
each write their own rows of an output run side by side on the machine's cores.

Results never depend on the thread count: every block does the same operations on the same inputs whichever
thread runs it, and blocks share no sums. :data:`THREADS` (tests set it to 1) caps the pool.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Final, TypeVar

T = TypeVar("T")
S = TypeVar("S")

THREADS: int = min(4, os.cpu_count() or 1)
_MIN_TASKS: Final = 2


def run_blocks(tasks: Sequence[T], work: Callable[[], S], block: Callable[[T, S], None]) -> None:
    """Call ``block(task, scratch)`` for every task, on up to :data:`THREADS` threads; ``scratch`` is one
    ``work()`` per thread (its private buffers). An exception in a block is raised here."""
    threads = min(THREADS, len(tasks))
    if threads < _MIN_TASKS:
        scratch = work()
        for task in tasks:
            block(task, scratch)
        return
    local = threading.local()

    def run(task: T) -> None:
        scratch = getattr(local, "scratch", None)
        if scratch is None:
            scratch = local.scratch = work()
        block(task, scratch)

    with ThreadPoolExecutor(max_workers=threads) as pool:
        for _ in pool.map(run, tasks):
            pass
