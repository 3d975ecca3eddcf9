"""Design of experiments (docs/method.md section 2): a maximin Latin hypercube over the design
space, every sample evaluated (kinematics and one landing per condition) on local processes
or a Dask cluster, results in a resumable SQLite store, and main-effect sensitivity.

    from rlv_mujoco.doe import run_doe
    summary = run_doe(cfg, "runs/doe", samples=2000, conditions=["cond1", "cond2"], workers=2)
"""

from __future__ import annotations

import time
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

from ..config import Config, apply_design, check_design_bounds
from ..errors import ConfigError, RlvError, whole_number
from ..native_mapping import native_mapping
from .evaluate import RESPONSE_COLUMNS, evaluate_sample, flatten_response
from .plan import (
    MAX_SAMPLES, DesignPlan, LhsResult, check_plan_size, make_plan, maximin_lhs, min_distance, phi_p,
    scale_to_bounds,
)
from ..parallel import WorkerDied
from ..execution import Executor, executing
from .runners import (
    dask_client,
    default_workers,
    evaluate_batch,
    evaluator_executor,
    local_pool,
    make_batches,
    rich_progress,
    run_batches,
    run_dask,
    run_local,
)
from .sensitivity import main_effects, sensitivity, sensitivity_ranking
from .store import CSV_NAME, DATABASE_NAME, DoeStore

__all__ = [
    "run_doe", "default_conditions", "evaluate_sample", "flatten_response", "RESPONSE_COLUMNS",
    "DesignPlan", "LhsResult", "MAX_SAMPLES", "make_plan", "maximin_lhs", "min_distance", "phi_p",
    "scale_to_bounds", "DoeStore", "DATABASE_NAME", "CSV_NAME", "run_local", "run_dask",
    "dask_client", "local_pool", "evaluator_executor", "run_batches", "make_batches", "evaluate_batch", "default_workers", "rich_progress",
    "main_effects", "sensitivity", "sensitivity_ranking", "evaluate_into", "evaluator_name",
]


def default_conditions(cfg: Config) -> list[str]:
    """The conditions a DOE simulates by default: cond1 and cond2 when both exist (the paper's
    critical conditions), otherwise every touchdown (non drop-test) condition."""
    if "cond1" in cfg.conditions and "cond2" in cfg.conditions:
        return ["cond1", "cond2"]
    return [name for name, cond in cfg.conditions.items() if not cond.is_drop]


def _evaluator_name(evaluator) -> str:
    module = getattr(evaluator, "__module__", None)
    qualname = getattr(evaluator, "__qualname__", None)
    if module is None or qualname is None or "<" in qualname:
        raise RlvError(f"evaluator: must be a top-level function (picklable), got {evaluator!r}")
    return f"{module}.{qualname}"


evaluator_name = _evaluator_name  # public: the Monte Carlo's store names its evaluator the same way


def run_doe(
    cfg: Config,
    out_dir: str | Path,
    samples: int,
    conditions: Sequence[str] | None = None,
    workers: int | None = None,
    seed: int = 0,
    scheduler: Any = None,
    evaluator=evaluate_sample,
    progress=None,
    *,
    batch_size: int | None = None,
    plan_options: dict | None = None,
    executor: Executor | None = None,
) -> dict:
    """Run (or resume) a DOE of ``samples`` designs over ``cfg.design_space`` into ``out_dir``.

    Each design is evaluated by ``evaluator(cfg.raw, design, conditions)`` (default: geometry
    and one landing per condition) on ``workers`` local processes (default: one per CPU; 1
    evaluates in this process), or on
    Dask when ``scheduler`` is ``"local"`` (a LocalCluster of ``workers`` processes), a
    scheduler address, or a ``dask.distributed.Client``. Rerunning with the same arguments
    resumes: (sample, condition) pairs already stored are skipped; a DIR made with another
    config, seed, size, conditions or evaluator is refused (RlvError). ``conditions`` is a list
    of condition names, or one name. ``progress(done, total)`` is called with the number of
    finished samples. ``plan_options`` go to :func:`maximin_lhs`. ``executor``: an
    :class:`~rlv_mujoco.execution.Executor` to run on instead (a study's, shared by its steps;
    ``workers`` and ``scheduler`` are then its own).

    Returns a JSON-ready summary: paths, counts per condition, plan spacing, timing.
    """
    start = time.perf_counter()
    samples, seed = check_plan_size(samples), whole_number("seed", seed, 0)
    conditions = _check_request(cfg, samples, conditions)
    expected = _expected_meta(cfg, samples, seed, conditions, evaluator)
    with ExitStack() as stack:
        store = stack.enter_context(DoeStore(out_dir))
        run = stack.enter_context(executing(executor, workers, scheduler, getattr(evaluator, "prepare", None)))
        stored = store.meta()
        recomputed = 0
        if stored:
            store.check_resume(expected)
            plan_info = stored.get("plan", {})
            store.plan()  # whole, before any row is trusted or dropped
            recomputed = store.forget_untrusted()  # rows edited since stored: computed again
        else:
            if run.scheduler is None:
                run.start()  # local workers import while the plan is made (about a second each)
            plan_info = _new_plan(cfg, store, expected, samples, seed, plan_options)
        tasks = _pending(store, conditions)
        finished = samples - len(tasks)
        if progress is not None:
            progress(finished, samples)
        with _saying_what_is_stored(store, conditions, samples):
            evaluated = evaluate_into(store, evaluator, dict(cfg.raw), tasks, executor=run, batch_size=batch_size,
                                      progress=progress, done=finished, total=samples)
        csv_path = store.to_csv()
        return _summary(store, csv_path, expected, samples, conditions, seed, evaluated=evaluated,
                        resumed=samples - len(tasks), recomputed=recomputed, plan=plan_info, workers=run.workers,
                        scheduler=run.describe(), wall_time=time.perf_counter() - start)


def _summary(store: DoeStore, csv_path: Path, expected: dict, samples: int, conditions: list[str], seed: int,
             **run: Any) -> dict:
    """run_doe's JSON-ready summary, its keys in this order."""
    return {
        "out_dir": str(store.out_dir), "database": str(store.path), "csv": str(csv_path), "samples": samples,
        "conditions": conditions, "design_variables": expected["names"], "seed": int(seed),
        "evaluated": run["evaluated"], "resumed": run["resumed"], "recomputed": run["recomputed"],
        "counts": store.counts(), "plan": run["plan"], "workers": run["workers"], "scheduler": run["scheduler"],
        "wall_time": run["wall_time"],
    }


@contextmanager
def _saying_what_is_stored(store: DoeStore, conditions: list[str], samples: int) -> Iterator[None]:
    """A dead worker's one line, with how many samples the store holds and how to go on."""
    try:
        yield
    except WorkerDied as exc:
        done = store.done()
        stored = sum(all((i, c) in done for c in conditions) for i in range(samples))
        raise WorkerDied(f"{exc.reason}; {stored} of {samples} samples are stored in "
                         f"{store.out_dir}: run the same command again to resume") from None


def check_physics(cfg: Config) -> None:
    """With ``[physics] model = "native"``, the config and each design bound alone must map to
    stock MuJoCo (:func:`rlv_mujoco.native_model.native_mapping`): else every sample would fail
    for the same reason (a metering pin, a height-field ground), found only in the store. A
    ConfigError naming the field, before the plan."""
    if cfg.physics.model != "native":
        return
    native_mapping(cfg)
    for name, bounds in cfg.design_space.items():
        for which, value in zip(("low", "high"), bounds):
            try:
                native_mapping(apply_design(cfg, {name: value}))
            except ConfigError as exc:
                raise ConfigError(f"design_space.{name}: the {which} bound {value:g} cannot run on the native "
                                  f"model ({exc})") from None


def _check_request(cfg: Config, samples: int, conditions: Sequence[str] | str | None) -> list[str]:
    """The conditions to simulate, after checking the request (ConfigError naming the field);
    ``samples`` has passed check_plan_size."""
    if not cfg.design_space:
        raise ConfigError("design_space: no design variables to sample")
    check_design_bounds(cfg)
    check_physics(cfg)
    if isinstance(conditions, str):  # one name, not its letters
        conditions = [conditions]
    conditions = list(default_conditions(cfg) if conditions is None else conditions)
    if not conditions:
        raise ConfigError("conditions: no landing condition to simulate")
    for name in conditions:
        cfg.condition(name)  # raises ConfigError naming the unknown one
    if len(set(conditions)) != len(conditions):
        raise ConfigError(f"conditions: listed twice in {conditions}")
    return conditions


def _expected_meta(cfg: Config, samples: int, seed: int, conditions: list[str], evaluator) -> dict:
    """The settings a DIR must have been made with to be resumed (store.RESUME_KEYS)."""
    names = list(cfg.design_space)
    return {
        "config_digest": cfg.digest(),
        "seed": int(seed),
        "n_samples": samples,
        "names": names,
        "bounds": [list(cfg.design_space[n]) for n in names],
        "conditions": conditions,
        "evaluator": _evaluator_name(evaluator),
    }


def _new_plan(cfg: Config, store: DoeStore, expected: dict, samples: int, seed: int,
              plan_options: dict | None) -> dict:
    """Make the plan of a new DOE and store it with the settings; returns its spacing."""
    plan = make_plan(cfg.design_space, samples, seed, **(plan_options or {}))
    plan_info = {
        "min_distance": plan.lhs.min_distance,
        "phi_p": plan.lhs.phi_p,
        "p": plan.lhs.p,
        "initial_min_distance": plan.lhs.initial_min_distance,
        "iterations": plan.lhs.iterations,
    }
    store.initialise(
        {**expected, "plan": plan_info, "config_source": cfg.source, "config": dict(cfg.raw),
         "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")},
        plan.names, plan.points,
    )
    return plan_info


def _pending(store: DoeStore, conditions: list[str]) -> list[tuple[int, dict, list[str]]]:
    """(sample, design, conditions still to run) of every sample not finished."""
    names, points = store.plan()
    done = store.done()
    tasks = []
    for sample, row in enumerate(points):
        missing = [c for c in conditions if (sample, c) not in done]
        if missing:
            tasks.append((sample, dict(zip(names, map(float, row))), missing))
    return tasks


def evaluate_into(
    store: DoeStore,
    evaluator,
    raw_config: dict,
    tasks: Iterable,
    *,
    executor: Executor,
    pending: int | None = None,
    batch_size: int | None = None,
    progress=None,
    done: int = 0,
    total: int = 0,
) -> int:
    """Evaluate ``(sample, point, conditions)`` tasks on ``executor`` and store each sample's rows
    as it arrives. ``tasks`` may be a generator (``pending``: how many it yields, to size the
    batches; default its length). ``progress(done, total)`` counts on from ``done``. Returns the
    samples stored."""
    count = len(tasks) if pending is None else pending
    batches = make_batches(tasks, executor.slots, batch_size, count=count)
    evaluated = 0
    for _, results in executor.map(evaluate_batch, batches, args=(evaluator, raw_config)):
        store.add_results(results)  # a batch in one transaction: the driver's cost per landing
        evaluated += len(results)
        if progress is not None:
            progress(done + evaluated, total)
    return evaluated
