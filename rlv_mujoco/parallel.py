"""Batches of independent work (DOE samples, condition sweeps) on local worker processes.

The one place the package starts worker processes. They are spawned rather than forked: the
caller may have threads running (a rich progress bar, Dask) and forking a threaded process can
deadlock. A spawned worker imports everything afresh (about a second for MuJoCo and scipy), so
:func:`process_pool` starts the workers at once, each running ``prepare()`` (the imports a task
needs) while the caller goes on. Each worker runs its BLAS and OpenMP single-threaded, as Dask's
nanny does for its workers: one worker per core, and helper threads would only contend.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Sequence

from .errors import ConfigError

# Thread pools of numerical libraries, sized by these variables when a worker loads them.
SINGLE_THREADED = {name: "1" for name in (
    "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")}
_SPAWN_LOCK = threading.Lock()


def default_workers() -> int:
    return os.cpu_count() or 1


def check_workers(workers: Any) -> int:
    """``workers`` if it is a whole number >= 1; else a one-line ConfigError naming it."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"workers: must be a whole number >= 1, got {workers!r}")
    return workers


def _start_worker(prepare: Callable[[], None] | None) -> None:
    # Ctrl-C reaches the whole process group: the driver handles it (and shuts the pool down
    # once the tasks in flight end); a worker would only print a traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if prepare is not None:
        prepare()


def _ready() -> int:
    return os.getpid()


def start_pool(workers: int, prepare: Callable[[], None] | None = None) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes, started now; each runs ``prepare()`` (a picklable
    top-level function, or None) before its first task. Their BLAS/OpenMP libraries run
    single-threaded (variables the user set are kept). The caller shuts it down."""
    check_workers(workers)
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_start_worker,
                               initargs=(prepare,))
    try:
        # Each submit spawns one more worker while none is idle: all of them start here, with
        # the environment set for them (a spawned process copies it when it starts).
        with _SPAWN_LOCK:
            saved = {name: os.environ.get(name) for name in SINGLE_THREADED}
            os.environ.update({k: v for k, v in SINGLE_THREADED.items() if saved[k] is None})
            try:
                for _ in range(workers):
                    pool.submit(_ready)
            finally:
                for name, value in saved.items():
                    if value is None:
                        os.environ.pop(name, None)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    return pool


@contextmanager
def process_pool(workers: int, prepare: Callable[[], None] | None = None) -> Iterator[ProcessPoolExecutor]:
    """:func:`start_pool` as a context: the pool is shut down on leaving."""
    pool = start_pool(workers, prepare)
    try:
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def map_batches(
    function: Callable,
    batches: Sequence,
    *,
    args: tuple = (),
    workers: int = 1,
    pool: ProcessPoolExecutor | None = None,
    prepare: Callable[[], None] | None = None,
) -> Iterator[tuple[int, Any]]:
    """``function(*args, batch)`` for each batch, yielding ``(index of the batch, result)`` as
    each finishes (completion order). On ``pool`` if given; else on a :func:`process_pool` of
    ``workers`` processes started for the call (with ``prepare``), or in this process when one
    worker would do (one worker, or a single batch: same results, no start-up, readable
    tracebacks). A couple of batches per worker are
    queued at a time: an early stop cancels little, and memory stays flat for huge inputs."""
    check_workers(workers)
    if not batches:
        return
    if pool is None and min(workers, len(batches)) == 1:
        for index, batch in enumerate(batches):
            yield index, function(*args, batch)
        return
    if pool is None:
        with process_pool(min(workers, len(batches)), prepare) as own:
            yield from _map_on(own, function, batches, args, workers)
    else:
        yield from _map_on(pool, function, batches, args, workers)


def _map_on(pool: ProcessPoolExecutor, function, batches, args, workers: int):
    todo = iter(enumerate(batches))
    running: dict = {}

    def submit() -> bool:
        item = next(todo, None)
        if item is not None:
            running[pool.submit(function, *args, item[1])] = item[0]
        return item is not None

    try:
        while len(running) < 2 * workers and submit():
            pass
        while running:
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                index = running.pop(future)
                yield index, future.result()
                submit()
    finally:
        for future in running:
            future.cancel()
