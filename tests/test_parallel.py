"""rlv_mujoco.parallel: every batch once, in worker processes that ran prepare(), have
single-threaded BLAS and leave Ctrl-C to the driver, the caller's environment untouched; one
worker runs in this process."""

from __future__ import annotations

import os
import signal

import pytest

from rlv_mujoco.errors import RlvError
from rlv_mujoco.execution import Executor, map_batches
from rlv_mujoco.parallel import (
    SINGLE_THREADED, WORKERS_PER_CPU, check_workers, default_workers, max_workers, process_pool,
)

PREPARED = {"count": 0}


def prepare() -> None:
    PREPARED["count"] += 1


def describe(offset: int, batch: list[int]) -> dict:
    return {
        "sums": [offset + x for x in batch],
        "pid": os.getpid(),
        "prepared": PREPARED["count"],
        "env": {name: os.environ.get(name) for name in SINGLE_THREADED},
        "sigint_ignored": signal.getsignal(signal.SIGINT) == signal.SIG_IGN,
    }


def test_batches_run_once_each_in_prepared_single_threaded_workers(monkeypatch):
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")  # the user's choice is kept
    before = dict(os.environ)
    batches = [[i, i + 1] for i in range(0, 20, 2)]
    results = dict(map_batches(describe, batches, args=(100,), workers=2, prepare=prepare))
    assert sorted(results) == list(range(len(batches)))
    for index, out in results.items():
        assert out["sums"] == [100 + x for x in batches[index]]
        assert out["pid"] != os.getpid()
        assert out["prepared"] == 1  # once per worker, before its first task
        assert out["env"]["OPENBLAS_NUM_THREADS"] == "1"
        assert out["env"]["OMP_NUM_THREADS"] == "3"
        assert out["sigint_ignored"]  # Ctrl-C is the driver's to handle
    assert dict(os.environ) == before and PREPARED["count"] == 0


def test_a_started_pool_is_reused_and_one_worker_runs_here():
    with Executor(2, prepare=prepare).start() as executor:
        first = dict(map_batches(describe, [[1], [2], [3]], args=(0,), executor=executor))
        second = dict(map_batches(describe, [[4]], args=(0,), executor=executor))
    pids = {out["pid"] for out in first.values()} | {out["pid"] for out in second.values()}
    assert len(pids) <= 2 and os.getpid() not in pids
    here = dict(map_batches(describe, [[5], [6]], args=(0,), workers=1))
    assert {out["pid"] for out in here.values()} == {os.getpid()}
    assert [here[i]["sums"] for i in (0, 1)] == [[5], [6]]
    # A single batch needs no pool either, whatever the worker count.
    (single,) = dict(map_batches(describe, [[7]], args=(0,), workers=2)).values()
    assert single["pid"] == os.getpid() and single["sums"] == [7]


@pytest.mark.parametrize("workers", [0, -1, 1.5, True, "2", 1000])
def test_bad_worker_counts_are_named(workers):
    with pytest.raises(RlvError, match="workers"):
        list(map_batches(describe, [[1]], args=(0,), workers=workers))


def test_worker_count_is_capped_per_cpu():
    assert max_workers() == WORKERS_PER_CPU * default_workers()
    assert check_workers(max_workers()) == max_workers()
    with pytest.raises(RlvError, match=rf"--workers: at most {max_workers()} on this machine"):
        check_workers(max_workers() + 1, "--workers")


def test_a_prepare_function_must_be_picklable():
    with pytest.raises(TypeError, match="prepare: must be picklable"):
        with process_pool(2, lambda: None):
            pass
