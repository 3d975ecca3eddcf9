"""Local worker processes: the one place the package starts them (the execution layer,
:mod:`rlv_mujoco.execution`, runs batches of work on them or on Dask).

They are spawned rather than forked: the caller may have threads running (a rich progress bar,
Dask) and forking a threaded process can deadlock. A spawned worker imports everything afresh (about a second for MuJoCo and scipy), so
:func:`process_pool` starts the workers at once, each running ``prepare()`` (the imports a task
needs) while the caller goes on. Each worker runs its BLAS and OpenMP single-threaded, as Dask's
nanny does for its workers: one worker per core, and helper threads would only contend.

Workers never outlive the driver. On Linux each asks the kernel to kill it when the driver dies
(prctl PR_SET_PDEATHSIG, for a pool started from the main thread: the signal follows the thread
that started the process); everywhere a watchdog thread in each worker polls its parent and
ends the worker once the driver is gone (killed by SIGKILL, say). A driver leaving a pool on an
exception (Ctrl-C, a failed task) terminates its workers at once instead of waiting for the
tasks in flight, whose results nobody would read. A worker that dies (killed, out of memory)
breaks its pool; :mod:`rlv_mujoco.execution` starts a fresh one and runs the lost batches again,
and says :class:`WorkerDied` in one line when that does not help.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import pickle
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import process as cf_process
from contextlib import contextmanager
from multiprocessing import resource_tracker
from typing import Any, Callable, Iterator

from .errors import ConfigError, RlvError

# Thread pools of numerical libraries, sized by these variables when a worker loads them.
SINGLE_THREADED = {name: "1" for name in (
    "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")}
_SPAWN_LOCK = threading.Lock()
# More worker processes than this many per CPU only contend (and hundreds hang the machine).
WORKERS_PER_CPU = 4
_PR_SET_PDEATHSIG = 1  # linux/prctl.h
WATCHDOG_PERIOD = 0.5  # s between a worker's looks at its parent


class WorkerDied(RlvError):
    """A worker process ended abruptly (killed, out of memory) while a batch was running.
    ``reason`` says which process (a worker, or the helper that tracks their semaphores)."""

    reason = "a worker process ended abruptly (killed, or out of memory)"

    def __init__(self, message: str | None = None, reason: str | None = None):
        super().__init__(message or reason or type(self).reason)
        if reason is not None:
            self.reason = reason


#: The reason of a WorkerDied when multiprocessing's resource tracker (the helper process that
#: unlinks the workers' semaphores should the driver die) is the one that ended.
TRACKER_DIED = ("a helper process of the workers (multiprocessing's resource tracker) ended abruptly "
                "(killed, or out of memory)")


def tracker_alive() -> bool:
    """Whether multiprocessing's resource tracker, if this process started one, still runs.

    It is a child of the driver like the workers, and a kill aimed at the workers may reach it.
    Without it the run would go on, but the tracker multiprocessing then starts again would be
    told to forget semaphores it never saw: five KeyError tracebacks, after a run that seemed
    fine. (Its pipe is probed as multiprocessing itself does, Python 3.8 to 3.13.)"""
    tracker = getattr(resource_tracker, "_resource_tracker", None)
    probe = getattr(tracker, "_check_alive", None)
    if probe is None or getattr(tracker, "_fd", None) is None:
        return True
    return bool(probe())


def forget_tracker() -> None:
    """The tracker is gone: from now on this process tells no tracker about its semaphores
    (their finalizers still unlink them), rather than start a new one that would print a
    KeyError traceback for each semaphore made before."""
    def untracked(name, rtype):
        return None

    resource_tracker.register = resource_tracker.unregister = untracked


def default_workers() -> int:
    """One worker per CPU this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0)) or 1
    return os.cpu_count() or 1


def max_workers() -> int:
    return WORKERS_PER_CPU * default_workers()


def check_workers(workers: Any, where: str = "workers") -> int:
    """``workers`` if it is a whole number from 1 to :func:`max_workers`; else a one-line
    ConfigError naming ``where``."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"{where}: must be a whole number >= 1, got {workers!r}")
    if workers > max_workers():
        raise ConfigError(
            f"{where}: at most {max_workers()} on this machine ({WORKERS_PER_CPU} per CPU, "
            f"{default_workers()} CPUs), got {workers}"
        )
    return workers


def _die_with_parent(parent: int, from_main_thread: bool) -> None:
    """End this worker when the driver process ``parent`` is gone."""
    if from_main_thread and sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass  # the watchdog below still does it, within a period
    if os.getppid() != parent:  # the driver died before the request above was made
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(WATCHDOG_PERIOD)
        os._exit(1)

    threading.Thread(target=watch, name="rlv-parent-watchdog", daemon=True).start()


def _pickled(prepare: Callable[[], None] | None) -> bytes | None:
    """``prepare`` as pickle bytes, to unpickle in the worker once it has set up: unpickling the
    function itself as the initializer's argument would import its module (MuJoCo, scipy: seconds)
    before the worker could arrange to die with the driver. (Transport only, as multiprocessing
    itself pickles; nothing is saved.)"""
    if prepare is None:
        return None
    try:
        return pickle.dumps(prepare)
    except (pickle.PicklingError, AttributeError, TypeError):
        raise TypeError(f"prepare: must be picklable (a top-level function or a partial of one), got {prepare!r}") from None


def _start_worker(prepare: bytes | None, parent: int, from_main_thread: bool) -> None:
    # Ctrl-C reaches the whole process group: the driver handles it (and ends the workers);
    # a worker would only print a traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent, from_main_thread)  # first: prepare() may import for seconds
    if prepare is not None:
        pickle.loads(prepare)()


def _ready() -> int:
    return os.getpid()


def start_pool(workers: int, prepare: Callable[[], None] | None = None) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes, started now; each runs ``prepare()`` (a picklable
    top-level function, or None) before its first task. Their BLAS/OpenMP libraries run
    single-threaded (variables the user set are kept). The caller shuts it down."""
    check_workers(workers)
    context = multiprocessing.get_context("spawn")
    # Workers are started by this thread (in submit below): the death signal follows it.
    from_main_thread = threading.current_thread() is threading.main_thread()
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_start_worker,
                               initargs=(_pickled(prepare), os.getpid(), from_main_thread))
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
        terminate_pool(pool)
        raise
    return pool


def terminate_pool(pool: ProcessPoolExecutor, timeout: float = 5.0) -> None:
    """Shut ``pool`` down now: pending tasks cancelled, the workers terminated (not waited
    for: what they compute is dropped), and reaped."""
    # ProcessPoolExecutor has no public handle on its processes before Python 3.14
    # (terminate_workers); its _processes dict is the same in 3.9 to 3.13.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + timeout
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join(1.0)
    _forget_wakeup(pool)


def _forget_wakeup(pool: ProcessPoolExecutor) -> None:
    """A pool shut down without waiting leaves its manager thread's wake-up pipe in the module's
    exit hook, which writes to it as the interpreter exits: once the pipe is closed, that is an
    "Exception ignored ... Bad file descriptor" traceback after the run's last line. The pool is
    gone: its entry goes (CPython 3.9 to 3.13 keep it in concurrent.futures.process._threads_wakeups)."""
    wakeups = getattr(cf_process, "_threads_wakeups", None)
    mine = getattr(pool, "_executor_manager_thread_wakeup", None)
    if wakeups is None or mine is None:
        return
    for thread, wakeup in list(wakeups.items()):
        if wakeup is mine:
            wakeups.pop(thread, None)


@contextmanager
def process_pool(workers: int, prepare: Callable[[], None] | None = None) -> Iterator[ProcessPoolExecutor]:
    """:func:`start_pool` as a context: on leaving, the pool is shut down once its tasks end, or
    at once (:func:`terminate_pool`) when an exception (Ctrl-C included) leaves it."""
    pool = start_pool(workers, prepare)
    try:
        yield pool
    except BaseException as exc:
        with deaf_to_ctrl_c(isinstance(exc, KeyboardInterrupt)):  # a second Ctrl-C waits for this
            terminate_pool(pool)
        raise
    pool.shutdown(wait=True, cancel_futures=True)


@contextmanager
def deaf_to_ctrl_c(active: bool) -> Iterator[None]:
    if not active or threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
