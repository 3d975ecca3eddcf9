"""Where the tool's landings run: local worker processes or a Dask cluster, behind one interface.

    from rlv_mujoco.execution import Executor
    with Executor(workers=2) as executor:                    # local processes (1: this process)
    with Executor(scheduler="tcp://10.0.0.5:8786") as executor:  # a Dask cluster ("local": a LocalCluster)
        for index, result in executor.map(function, batches, args=(raw_config,)):
            ...

Every command that lands more than a handful (the DOE and the fit's validation, condition sweeps,
the worst-case search, the verification, the robust stage, Monte Carlos) hands its landings to an
Executor as batches of tasks. :meth:`Executor.map` yields ``(index of the batch, function(*args,
batch))`` in completion order, whatever the backend; the callers put the results back in order,
so a study's numbers do not depend on where its landings ran. At most two batches per worker are
in flight: ``batches`` may be a generator of any length and memory stays flat.

A worker that dies (killed, out of memory) has the batches it held run again: on local workers
the pool is started afresh and the batches in flight are resubmitted; on Dask the scheduler
reschedules them on the workers left. A batch is tried at most :data:`MAX_ATTEMPTS` times (Dask's
default ``allowed-failures`` is 3 retries), then the run ends with one line
(:class:`~rlv_mujoco.parallel.WorkerDied`); what finished before has been yielded.

Dask is an optional extra (``pip install 'rlv-mujoco[dask]'``); without it ``scheduler`` gives a
one-line error naming the extra. Its workers run one thread each (MuJoCo's physics callbacks are
process-global), and the nanny of ``dask worker`` runs BLAS single-threaded, as the local workers
do. ``prepare`` (a warm-up: imports, the compiled laws) runs in each local worker as it starts;
a Dask worker warms up on its first task.
"""

from __future__ import annotations

import logging
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any, Callable, Iterable, Iterator

from .errors import RlvError
from .parallel import (TRACKER_DIED, WATCHDOG_PERIOD, WorkerDied, check_workers, deaf_to_ctrl_c, default_workers,
                       forget_tracker, start_pool, terminate_pool, tracker_alive)

#: How many times a batch is started before the run ends: a batch that killed its worker this
#: often is taken to be what kills it (it exhausts memory, say), not bad luck.
MAX_ATTEMPTS = 4
#: How long a connection to a Dask scheduler waits for its first worker, s.
WORKERS_WAIT = 60.0
DASK_EXTRA = "pip install 'rlv-mujoco[dask]'"


def import_dask():
    """Dask's Client, LocalCluster and as_completed, or a one-line RlvError naming the extra."""
    try:
        import distributed  # noqa: F401  (dask.distributed is a thin alias)
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise RlvError(f"scheduler: Dask is not installed; {DASK_EXTRA} or run without --scheduler") from None
    return Client, LocalCluster, as_completed


def check_scheduler(scheduler: Any) -> Any:
    """``scheduler`` if it names a backend (None, "local", an address, a Client); else one line."""
    if scheduler is None or (isinstance(scheduler, str) and scheduler.strip()):
        return scheduler.strip() if isinstance(scheduler, str) else None
    if type(scheduler).__name__ == "Client":
        return scheduler
    raise RlvError(f"scheduler: expected 'local' or an address like tcp://host:8786, got {scheduler!r}")


@contextmanager
def dask_client(scheduler: Any, workers: int | None = None):
    """A Dask client: ``"local"`` starts a LocalCluster of ``workers`` single-threaded worker
    processes (processes, because MuJoCo's physics callbacks are process-global); an address
    (``tcp://host:8786``) connects to a running scheduler; a ``Client`` is used as it is."""
    Client, LocalCluster, _ = import_dask()
    if isinstance(scheduler, Client):
        yield scheduler
        return
    scheduler = check_scheduler(scheduler)
    if scheduler is None:
        raise RlvError("scheduler: expected 'local' or an address like tcp://host:8786, got None")
    if scheduler == "local":
        # Its worker processes start with Ctrl-C ignored (a disposition a new process keeps): the
        # driver, in the same process group, handles it and closes the cluster; the workers
        # would print a traceback each. The dashboard on a free port (":0"), so that two runs
        # at once do not warn about port 8787; the library does not print, nor should Dask.
        with deaf_to_ctrl_c(True):
            cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=":0", silence_logs=logging.CRITICAL)
        try:
            with Client(cluster) as client:
                yield client
        finally:
            cluster.close()
        return
    try:
        client = Client(scheduler, timeout=10)
    except (OSError, TimeoutError, ValueError) as exc:
        raise RlvError(f"scheduler: cannot connect to {scheduler} ({' '.join(str(exc).split())})") from None
    try:
        try:
            client.wait_for_workers(1, timeout=WORKERS_WAIT)
        except (TimeoutError, OSError):
            raise RlvError(f"scheduler: {scheduler} has no worker (none joined within {WORKERS_WAIT:g} s); "
                           "start some with `dask worker ADDRESS --nthreads 1`") from None
        yield client
    finally:
        client.close()


class Executor:
    """Local worker processes (``scheduler`` None) or a Dask cluster, started when first needed
    and closed with the executor (use it as a context manager, or call :meth:`close`).

    ``workers``: local processes (default one per CPU; 1 runs in this process), or for
    ``scheduler="local"`` the LocalCluster's size; with an address the cluster's own workers
    are used and ``workers`` is ignored. ``prepare``: a picklable top-level function each local
    worker runs as it starts."""

    def __init__(self, workers: int | None = None, scheduler: Any = None,
                 prepare: Callable[[], None] | None = None):
        self.scheduler = check_scheduler(scheduler)
        self.workers = check_workers(default_workers() if workers is None else workers)
        self.prepare = prepare
        self._pool: ProcessPoolExecutor | None = None
        self._client = None
        self._client_context = None

    # -- what it is ----------------------------------------------------------------------------

    @property
    def backend(self) -> str:
        """"local" or "dask" (for summaries)."""
        return "local" if self.scheduler is None else "dask"

    def describe(self) -> str | None:
        """The scheduler as a summary says it: None for local workers, else its address."""
        if self.scheduler is None:
            return None
        return self.scheduler if isinstance(self.scheduler, str) else str(getattr(self.scheduler, "scheduler", "client"))

    @property
    def slots(self) -> int:
        """How many batches run at once: the local workers, or the Dask cluster's threads."""
        if self.scheduler is None:
            return self.workers
        threads = sum(self.client().nthreads().values())
        return max(1, threads)

    def client(self):
        """The Dask client, connected on first use."""
        if self._client is None:
            self._client_context = dask_client(self.scheduler, self.workers)
            self._client = self._client_context.__enter__()
        return self._client

    def start(self) -> "Executor":
        """Start the workers now (local ones import while the caller goes on); returns self."""
        if self.scheduler is not None:
            self.client()
        elif self.workers > 1 and self._pool is None:
            self._pool = start_pool(self.workers, self.prepare)
        return self

    # -- running -------------------------------------------------------------------------------

    def map(self, function: Callable, batches: Iterable, args: tuple = ()) -> Iterator[tuple[int, Any]]:
        """``function(*args, batch)`` for each batch, yielding ``(index, result)`` as each finishes.
        One local worker, or a single batch with no pool started yet, runs in this process (same
        results, readable tracebacks)."""
        if self.scheduler is not None:
            yield from self._map_dask(function, batches, args)
            return
        if self.workers == 1 or (self._pool is None and isinstance(batches, (list, tuple)) and len(batches) <= 1):
            for index, batch in enumerate(batches):
                yield index, function(*args, batch)
            return
        self.start()
        yield from self._map_local(function, batches, args)

    def _map_local(self, function, batches, args):
        todo = iter(enumerate(batches))
        running: dict = {}  # future -> (index, batch)
        attempts: dict[int, int] = {}

        def submit(item) -> None:
            attempts[item[0]] = attempts.get(item[0], 0) + 1
            running[self._pool.submit(function, *args, item[1])] = item

        def fill() -> None:
            while len(running) < 2 * self.workers:
                item = next(todo, None)
                if item is None:
                    return
                submit(item)

        try:
            while True:
                try:
                    fill()
                    if not running:
                        return
                    finished, _ = wait(running, timeout=WATCHDOG_PERIOD, return_when=FIRST_COMPLETED)
                    if not tracker_alive():
                        forget_tracker()
                        raise WorkerDied(reason=TRACKER_DIED)
                    for future in finished:
                        result = future.result()  # before the pop: a broken pool's batch stays in running
                        index, _batch = running.pop(future)
                        yield index, result
                except BrokenProcessPool:  # a worker died: a fresh pool, the batches in flight again
                    self._restart(running, attempts, submit)
        finally:
            for future in running:
                future.cancel()

    def _restart(self, running: dict, attempts: dict, submit) -> None:
        lost = sorted(running.values(), key=lambda item: item[0])
        running.clear()
        worst = max((attempts[index] for index, _ in lost), default=0)
        terminate_pool(self._pool)
        self._pool = None
        if worst >= MAX_ATTEMPTS:
            raise WorkerDied(f"{WorkerDied.reason}, {worst} times while running the same batch") from None
        self._pool = start_pool(self.workers, self.prepare)
        for item in lost:
            submit(item)

    def _map_dask(self, function, batches, args):
        _, _, as_completed = import_dask()
        client = self.client()
        window = 2 * self.slots
        todo = iter(enumerate(batches))
        running: dict = {}  # future -> index
        completed = as_completed()

        def fill() -> None:
            while len(running) < window:
                item = next(todo, None)
                if item is None:
                    return
                # pure=False: equal inputs must still run (and a resumed run resubmits nothing done)
                future = client.submit(function, *args, item[1], pure=False)
                running[future] = item[0]
                completed.add(future)

        try:
            fill()
            for future in completed:
                index = running.pop(future)
                yield index, _dask_result(future)
                future.release()
                fill()
        finally:
            if running:
                client.cancel(list(running))

    # -- closing -------------------------------------------------------------------------------

    def close(self, failed: bool = False) -> None:
        """Shut the workers down: once their tasks end, or at once when ``failed``."""
        pool, self._pool = self._pool, None
        if pool is not None:
            if failed:
                terminate_pool(pool)
            else:
                pool.shutdown(wait=True, cancel_futures=True)
        context, self._client_context, self._client = self._client_context, None, None
        if context is not None:
            context.__exit__(None, None, None)

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, kind, exc, traceback) -> None:
        if kind is None:
            self.close()
            return
        with deaf_to_ctrl_c(issubclass(kind, KeyboardInterrupt)):  # a second Ctrl-C waits for this
            self.close(failed=True)


def _dask_result(future) -> Any:
    """A Dask future's result; a task whose workers kept dying is one line, as a local one is."""
    try:
        return future.result()
    except Exception as exc:
        if type(exc).__name__ == "KilledWorker":
            raise WorkerDied(f"{WorkerDied.reason}: Dask gave up on a task whose workers kept dying ({exc})") from None
        raise


@contextmanager
def executing(executor: Executor | None, workers: int | None = None, scheduler: Any = None,
              prepare: Callable[[], None] | None = None) -> Iterator[Executor]:
    """``executor`` as it is (its owner closes it), or one made for this call and closed after it."""
    if executor is not None:
        yield executor
        return
    with Executor(workers, scheduler, prepare) as own:
        yield own


def map_batches(function: Callable, batches: Iterable, *, args: tuple = (), workers: int = 1,
                prepare: Callable[[], None] | None = None, executor: Executor | None = None,
                ) -> Iterator[tuple[int, Any]]:
    """``function(*args, batch)`` for each batch, yielding ``(index of the batch, result)`` as
    each finishes: on ``executor`` if given (its owner closes it), else on ``workers`` local
    processes started for the call (with ``prepare``), or in this process when one would do."""
    with executing(executor, workers, None, prepare) as run:
        yield from run.map(function, batches, args)
