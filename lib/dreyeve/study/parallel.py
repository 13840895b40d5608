"""The one place work is spread over processes: a map of a function over jobs (runs, usually).

Workers are spawned, not forked: forking a process whose torch / OpenMP thread pools are running
can leave a lock held in the child, which then waits forever; spawned workers start clean (a
second of imports). Each job must be idempotent and write its results atomically
(:mod:`dreyeve.study.atomic`), so an interrupted map is resumed by running it again.

Workers die with their parent: each asks the kernel for SIGKILL when its parent goes
(``PR_SET_PDEATHSIG`` on Linux) and also watches its parent's pid, so a parent killed with
SIGKILL leaves no worker writing into the outputs behind it.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

from .progress import progress_bar

T = TypeVar("T")


#: How often (s) a worker checks that its parent is still alive.
PARENT_POLL_S = 0.5


def _die_with_parent(parent_pid: int) -> None:
    """Worker initializer: exit as soon as the process that started the pool is gone."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except OSError:
            pass

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(PARENT_POLL_S)

    if os.getppid() != parent_pid:
        os._exit(1)
    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def default_workers(n_jobs: int, workers: int | None = None) -> int:
    """``workers`` (None or 0: one per CPU core), never more than there are jobs, at least 1."""
    return max(1, min(workers or os.cpu_count() or 1, n_jobs))


def map_jobs(fn: Callable[..., T], jobs: Iterable[tuple[Any, ...]], *, workers: int | None = None,
             desc: str = "", progress: bool = True) -> Iterator[T]:
    """Yield ``fn(*job)`` for every job as it completes (in completion order), in up to
    ``workers`` spawned processes (one process: in this one); a progress bar counts the jobs.

    ``fn`` must be importable (a module-level function) and its arguments picklable.
    """
    jobs = list(jobs)
    if not jobs:
        return
    n_workers = default_workers(len(jobs), workers)
    bar = progress_bar(total=len(jobs), desc=desc, enabled=progress)
    try:
        if n_workers == 1:
            for job in jobs:
                yield fn(*job)
                bar.update()
            return
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=n_workers, mp_context=context,
                                 initializer=_die_with_parent,
                                 initargs=(os.getpid(),)) as pool:
            futures = [pool.submit(fn, *job) for job in jobs]
            for future in as_completed(futures):
                yield future.result()
                bar.update()
    finally:
        bar.close()
