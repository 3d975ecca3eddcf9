"""Where DOE samples are evaluated: a local process pool or a Dask cluster.

Both runners take the pending work as batches of ``(sample, design, conditions)`` tasks and
yield ``(sample, design, rows)`` as each batch finishes, in completion order. They never touch
the store: the driver (:func:`rlv_mujoco.doe.run_doe`) writes what they yield, in the main
process only.

The evaluator must be a picklable top-level function (see :mod:`rlv_mujoco.doe.evaluate`).
Local workers are those of :mod:`rlv_mujoco.parallel` (spawned, started at once and prepared
while the driver makes the plan, BLAS single-threaded).
"""

from __future__ import annotations

import logging
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Sequence

from rich.progress import (
    BarColumn, MofNCompleteColumn, Progress as RichProgress, ProgressColumn, TextColumn, TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

from ..errors import RlvError
from ..parallel import check_workers, default_workers, map_batches, process_pool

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


def local_pool(evaluator: Evaluator, workers: int):
    """Local worker processes for :func:`run_local`, started now, each running the evaluator's
    ``prepare()`` (if it has one) while the caller goes on (:func:`rlv_mujoco.parallel.process_pool`)."""
    return process_pool(workers, getattr(evaluator, "prepare", None))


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
    workers = check_workers(default_workers() if workers is None else workers)
    for _, results in map_batches(evaluate_batch, batches, args=(evaluator, raw_config), workers=workers,
                                  pool=pool, prepare=getattr(evaluator, "prepare", None)):
        yield from results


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


class RateColumn(ProgressColumn):
    """Finished samples per second, for :func:`rich_progress`."""

    def render(self, task) -> Text:
        speed = task.finished_speed or task.speed
        return Text("" if speed is None else f"{speed:.2f} samples/s")


@contextmanager
def rich_progress(description: str = "DOE samples", console: Any = None) -> Iterator[Progress]:
    """For the CLI: a rich progress bar with count, rate and ETA, as a ``progress(done, total)``
    callback for :func:`rlv_mujoco.doe.run_doe`. (The library itself never prints.)"""
    bar = RichProgress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), RateColumn(),
        TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=console,
    )
    state: dict[str, Any] = {}

    def update(done: int, total: int) -> None:
        if "task" not in state:  # start at the resumed count, so the rate counts new work only
            bar.start()  # on the first count: a run refused before its work shows no bar
            state["task"] = bar.add_task(description, total=total, completed=done)
        else:
            bar.update(state["task"], completed=done, total=total)

    try:
        yield update
    finally:
        if "task" in state:
            bar.stop()
