"""rlv_mujoco.execution: one interface for local workers and Dask. Batches stream from a
generator with a bounded number in flight; a killed worker's batches run again; a batch that
keeps killing its worker ends the run in one line; Dask gives what local workers give."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from rlv_mujoco.errors import RlvError
from rlv_mujoco.execution import MAX_ATTEMPTS, Executor, check_scheduler
from rlv_mujoco.parallel import WorkerDied


def square(offset: int, batch: list[int]) -> list[int]:
    return [offset + x * x for x in batch]


def die_once(marks: str, batch: list[int]) -> list[int]:
    """Kill this worker the first time it meets a batch holding 3 (a mark file says it did)."""
    mark = Path(marks) / "died"
    if 3 in batch and not mark.exists():
        mark.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return [x * x for x in batch]


def die_always(count_dir: str, batch: list[int]) -> list[int]:
    """Kill this worker every time a batch holding 0 starts, counting the starts in files."""
    if 0 in batch:
        Path(count_dir, f"start{len(list(Path(count_dir).iterdir()))}").write_text("")
        os.kill(os.getpid(), signal.SIGKILL)
    return batch


def test_a_generator_of_batches_is_pulled_as_workers_have_room():
    pulled = []

    def batches():
        for i in range(40):
            pulled.append(i)
            yield [i]

    with Executor(2) as executor:
        seen = {}
        for index, result in executor.map(square, batches(), args=(1,)):
            seen[index] = result
            # never more than two batches per worker ahead of what came back
            assert len(pulled) - len(seen) <= 2 * 2
    assert seen == {i: [1 + i * i] for i in range(40)}


def test_a_killed_worker_has_its_batches_run_again(tmp_path):
    with Executor(2) as executor:
        results = list(executor.map(die_once, [[i] for i in range(8)], args=(str(tmp_path),)))
    assert (tmp_path / "died").exists()  # the worker did die, once
    assert sorted(index for index, _ in results) == list(range(8))  # every batch once, none twice
    assert dict(results) == {i: [i * i] for i in range(8)}


def test_a_batch_that_keeps_killing_its_worker_ends_the_run_in_one_line(tmp_path):
    with pytest.raises(WorkerDied) as caught:
        with Executor(2) as executor:
            list(executor.map(die_always, [[0], [1]], args=(str(tmp_path),)))
    message = str(caught.value)
    assert "\n" not in message and "a worker process ended abruptly" in message
    assert f"{MAX_ATTEMPTS} times" in message
    assert len(list(tmp_path.iterdir())) == MAX_ATTEMPTS  # started exactly that often


def test_one_worker_runs_in_this_process():
    with Executor(1) as executor:
        assert executor.slots == 1 and executor.backend == "local"
        assert dict(executor.map(square, iter([[2], [3]]), args=(0,))) == {0: [4], 1: [9]}
        assert executor._pool is None


@pytest.mark.parametrize("scheduler", ["", "   ", 3, object()])
def test_bad_schedulers_are_named(scheduler):
    with pytest.raises(RlvError, match="scheduler: expected 'local' or an address"):
        check_scheduler(scheduler)


def test_an_address_nobody_listens_on_is_one_line():
    with Executor(scheduler="tcp://127.0.0.1:9") as executor:
        with pytest.raises(RlvError, match=r"scheduler: cannot connect to tcp://127.0.0.1:9"):
            list(executor.map(square, [[1]]))


def test_dask_gives_what_local_workers_give():
    pytest.importorskip("distributed")
    batches = [[i, i + 1] for i in range(0, 30, 2)]
    with Executor(2) as local:
        expected = dict(local.map(square, batches, args=(5,)))
    with Executor(2, scheduler="local") as dask:
        assert dask.backend == "dask" and dask.slots == 2
        got = dict(dask.map(square, iter(batches), args=(5,)))
    assert got == expected
