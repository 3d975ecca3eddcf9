"""Where DOE samples are evaluated: a local process pool or a Dask cluster.

Both runners take the pending work as batches of ``(sample, design, conditions)`` tasks and
yield ``(sample, design, rows)`` as each batch finishes, in completion order. They never touch
the store: the driver (:func:`rlv_mujoco.doe.run_doe`) writes what they yield, in the main
process only.

The evaluator must be a picklable top-level function (see :mod:`rlv_mujoco.doe.evaluate`).
They run on an :class:`~rlv_mujoco.execution.Executor`: local worker processes (spawned, started
at once and prepared while the driver makes the plan, BLAS single-threaded) or Dask.
"""

from __future__ import annotations

import itertools
from contextlib import contextmanager
from typing import Any, Callable, Iterable, Iterator, Sequence

from rich.progress import (
    BarColumn, MofNCompleteColumn, Progress as RichProgress, ProgressColumn, TextColumn, TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

from ..errors import RlvError
from ..execution import Executor, dask_client, executing  # noqa: F401  (dask_client: for callers)
from ..parallel import default_workers  # noqa: F401  (re-exported by rlv_mujoco.doe)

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


def make_batches(tasks: Iterable[Task], workers: int, batch_size: int | None = None,
                 count: int | None = None) -> Iterable[list]:
    """Split tasks into batches: several samples per task keeps the per-task overhead small,
    but no more than needed for every worker to get several batches (load balance: the last
    batches finish within a fraction of a second of each other; and an interrupted run loses
    little). A list of tasks gives a list; a generator (``count``: how many it yields) gives a
    generator, so that a Monte Carlo of any size holds only the batches in flight."""
    if count is None:
        count = len(tasks)
    if batch_size is None:
        batch_size = max(1, min(4, count // (4 * max(workers, 1))))
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise RlvError(f"batch_size: must be a whole number >= 1, got {batch_size!r}")
    if isinstance(tasks, (list, tuple)):
        return [list(tasks[i : i + batch_size]) for i in range(0, len(tasks), batch_size)]
    return _batched(iter(tasks), batch_size)


def _batched(tasks: Iterator[Task], size: int) -> Iterator[list]:
    while batch := list(itertools.islice(tasks, size)):
        yield batch


def evaluator_executor(evaluator: Evaluator, workers: int | None = None, scheduler: Any = None) -> Executor:
    """An :class:`~rlv_mujoco.execution.Executor` for ``evaluator``: its local workers run the
    evaluator's ``prepare()`` (if it has one) as they start."""
    return Executor(workers, scheduler, getattr(evaluator, "prepare", None))


def local_pool(evaluator: Evaluator, workers: int) -> Executor:
    """Local worker processes for ``evaluator``, started now (they import while the caller goes
    on); a context manager."""
    return evaluator_executor(evaluator, workers).start()


def run_batches(
    evaluator: Evaluator,
    raw_config: dict,
    batches: Iterable[Sequence[Task]],
    executor: Executor,
) -> Iterator[tuple[int, dict, list]]:
    """Evaluate the batches on ``executor`` (local processes or Dask), yielding each sample's
    result as its batch completes."""
    for _, results in executor.map(evaluate_batch, batches, args=(evaluator, raw_config)):
        yield from results


def run_local(evaluator: Evaluator, raw_config: dict, batches: Sequence[Sequence[Task]],
              workers: int | None = None, executor: Executor | None = None) -> Iterator[tuple[int, dict, list]]:
    """:func:`run_batches` on ``workers`` local processes (default: one per CPU; with 1, in this
    process), or on ``executor``."""
    with executing(executor, workers, None, getattr(evaluator, "prepare", None)) as run:
        yield from run_batches(evaluator, raw_config, batches, run)


def run_dask(evaluator: Evaluator, raw_config: dict, batches: Sequence[Sequence[Task]],
             client: Any) -> Iterator[tuple[int, dict, list]]:
    """:func:`run_batches` on a Dask cluster through ``client`` (an address, "local" or a Client)."""
    with Executor(scheduler=client) as run:
        yield from run_batches(evaluator, raw_config, batches, run)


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
