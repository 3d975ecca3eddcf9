"""Where DOE samples are evaluated: a local process pool or a Dask cluster.

Both runners take the pending work as batches of ``(sample, design, conditions)`` tasks and
yield ``(sample, design, rows)`` as each batch finishes, in completion order. They never touch
the store: the driver (:func:`rlv_mujoco.doe.run_doe`) writes what they yield, in the main
process only.

The evaluator must be a picklable top-level function (see :mod:`rlv_mujoco.doe.evaluate`).
Worker processes are started with "spawn" rather than "fork": the driver may have threads
running (a rich progress bar, Dask) and forking a threaded process can deadlock. A spawned
worker imports everything afresh (about a second for MuJoCo and scipy), so :func:`local_pool`
starts the workers at once and the driver prepares the plan while they import; each worker runs
its BLAS and OpenMP single-threaded (one worker per core; helper threads would only contend), as
Dask's nanny does for its workers.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Sequence

from ..errors import RlvError

Task = tuple[int, dict, list]  # (sample index, design {name: value}, conditions to run)
Evaluator = Callable[[dict, dict, list], list]
Progress = Callable[[int, int], None]


def evaluate_batch(evaluator: Evaluator, raw_config: dict, batch: Sequence[Task]) -> list:
    """Run in a worker: evaluate each task of ``batch``; returns [(sample, design, rows)]."""
    out = []
    for sample, design, conditions in batch:
        rows = list(evaluator(raw_config, design, list(conditions)))
        got = [row.get("condition") if isinstance(row, dict) else None for row in rows]
        if got != list(conditions):
            raise RlvError(
                f"evaluator: sample {sample} returned rows for {got}, expected {list(conditions)}"
            )
        out.append((sample, design, rows))
    return out


def default_workers() -> int:
    return os.cpu_count() or 1


def make_batches(tasks: Sequence[Task], workers: int, batch_size: int | None = None) -> list:
    """Split tasks into batches: several samples per task keeps the per-task overhead small,
    but no more than needed for every worker to get several batches (load balance: the last
    batches finish within a fraction of a second of each other; and an interrupted run loses
    little)."""
    if batch_size is None:
        batch_size = max(1, min(4, len(tasks) // (4 * max(workers, 1))))
    if batch_size < 1:
        raise RlvError(f"batch_size: must be >= 1, got {batch_size}")
    return [list(tasks[i : i + batch_size]) for i in range(0, len(tasks), batch_size)]


# Thread pools of numerical libraries, sized by these variables when a worker loads them.
_SINGLE_THREADED = {name: "1" for name in (
    "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")}
_SPAWN_LOCK = threading.Lock()


def _start_worker(evaluator: Evaluator) -> None:
    """Pool initializer: the evaluator's own preparation (imports), before the first task."""
    prepare = getattr(evaluator, "prepare", None)
    if callable(prepare):
        prepare()


def _ready() -> int:
    return os.getpid()


@contextmanager
def local_pool(evaluator: Evaluator, workers: int):
    """A pool of ``workers`` spawned processes for :func:`run_local`, started now: each imports
    the evaluator's module and runs its ``prepare()`` (if it has one) while the caller goes on.
    The workers' BLAS/OpenMP libraries run single-threaded (variables the user set are kept)."""
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise RlvError(f"workers: must be a whole number >= 1, got {workers!r}")
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_start_worker,
                               initargs=(evaluator,))
    try:
        # Each submit spawns one more worker while none is idle: all of them start here, with
        # the environment set for them (a spawned process copies it when it starts).
        with _SPAWN_LOCK:
            saved = {name: os.environ.get(name) for name in _SINGLE_THREADED}
            os.environ.update({k: v for k, v in _SINGLE_THREADED.items() if saved[k] is None})
            try:
                for _ in range(workers):
                    pool.submit(_ready)
            finally:
                for name, value in saved.items():
                    if value is None:
                        os.environ.pop(name, None)
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def run_local(
    evaluator: Evaluator,
    raw_config: dict,
    batches: Sequence[Sequence[Task]],
    workers: int | None = None,
    pool: ProcessPoolExecutor | None = None,
) -> Iterator[tuple[int, dict, list]]:
    """Evaluate the batches on a local pool of ``workers`` processes (default: one per CPU;
    with 1, in this process; ``pool``: the processes of a :func:`local_pool` already started),
    yielding each sample's result as its batch completes."""
    workers = default_workers() if workers is None else workers
    if not isinstance(workers, int) or workers < 1:
        raise RlvError(f"workers: must be a whole number >= 1, got {workers!r}")
    if not batches:
        return
    if workers == 1 and pool is None:
        # One worker: evaluate in this process. Same results, no process start-up (about a
        # second of imports), and tracebacks stay readable.
        for batch in batches:
            yield from evaluate_batch(evaluator, raw_config, batch)
        return
    if pool is None:
        with local_pool(evaluator, min(workers, len(batches))) as own:
            yield from _run_on(own, evaluator, raw_config, batches, workers)
    else:
        yield from _run_on(pool, evaluator, raw_config, batches, workers)


def _run_on(pool: ProcessPoolExecutor, evaluator, raw_config, batches, workers: int):
    # Keep a couple of batches queued per worker rather than submitting everything: an early
    # stop cancels little, and memory stays flat for huge plans.
    window = 2 * workers
    todo = iter(batches)
    running = set()
    try:
        for batch in todo:
            running.add(pool.submit(evaluate_batch, evaluator, raw_config, batch))
            if len(running) >= window:
                break
        while running:
            finished, running = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                yield from future.result()
                batch = next(todo, None)
                if batch is not None:
                    running.add(pool.submit(evaluate_batch, evaluator, raw_config, batch))
    finally:
        for future in running:
            future.cancel()


def _import_dask():
    try:
        import distributed  # noqa: F401  (dask.distributed is a thin alias)
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise RlvError(
            "scheduler: Dask is not installed; pip install 'rlv-mujoco[dask]' or run without --scheduler"
        ) from None
    return Client, LocalCluster, as_completed


@contextmanager
def dask_client(scheduler: Any, workers: int | None = None):
    """A Dask client: ``"local"`` starts a LocalCluster of ``workers`` single-threaded worker
    processes (processes, because MuJoCo's physics callbacks are process-global); an address
    (``tcp://host:8786``) connects to a running scheduler; a ``Client`` is used as it is."""
    Client, LocalCluster, _ = _import_dask()
    if isinstance(scheduler, Client):
        yield scheduler
        return
    if not isinstance(scheduler, str) or not scheduler:
        raise RlvError(f"scheduler: expected 'local' or an address like tcp://host:8786, got {scheduler!r}")
    if scheduler == "local":
        import logging

        cluster = LocalCluster(
            n_workers=workers or default_workers(),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,  # the library does not print; nor should Dask for it
        )
        try:
            with Client(cluster) as client:
                yield client
        finally:
            cluster.close()
        return
    try:
        client = Client(scheduler, timeout=10)
    except (OSError, TimeoutError, ValueError) as exc:
        raise RlvError(f"scheduler: cannot connect to {scheduler} ({exc})") from None
    try:
        yield client
    finally:
        client.close()


def run_dask(
    evaluator: Evaluator,
    raw_config: dict,
    batches: Sequence[Sequence[Task]],
    client: Any,
) -> Iterator[tuple[int, dict, list]]:
    """Evaluate the batches on a Dask cluster through ``client``, yielding each sample's result
    as its batch completes."""
    _, _, as_completed = _import_dask()
    if not batches:
        return
    # pure=False: equal inputs must still run (and a resumed run resubmits nothing done).
    futures = [
        client.submit(evaluate_batch, evaluator, raw_config, batch, pure=False) for batch in batches
    ]
    try:
        for future in as_completed(futures):
            yield from future.result()
    finally:
        client.cancel(futures)


# -- progress ---------------------------------------------------------------------------------


@contextmanager
def rich_progress(description: str = "DOE samples", console: Any = None) -> Iterator[Progress]:
    """For the CLI: a rich progress bar with count, rate and ETA, as a ``progress(done, total)``
    callback for :func:`rlv_mujoco.doe.run_doe`. (The library itself never prints.)"""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress as RichProgress,
        ProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class RateColumn(ProgressColumn):
        def render(self, task) -> Text:
            speed = task.finished_speed or task.speed
            return Text("" if speed is None else f"{speed:.2f} samples/s")

    bar = RichProgress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), RateColumn(),
        TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=console,
    )
    state: dict[str, Any] = {}

    def update(done: int, total: int) -> None:
        if "task" not in state:  # start at the resumed count, so the rate counts new work only
            state["task"] = bar.add_task(description, total=total, completed=done)
        else:
            bar.update(state["task"], completed=done, total=total)

    with bar:
        yield update
