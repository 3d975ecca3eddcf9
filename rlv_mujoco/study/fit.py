"""Surrogates of a DOE, end to end (docs/method.md section 4; the paper's Table 9 and Fig. 9).

:func:`fit_doe` reads ``DIR/doe.sqlite`` (written by :func:`rlv_mujoco.doe.run_doe`), fits one
RBF surrogate per landing response per condition, named ``"<condition>.<response>"`` for the
responses of :data:`RESPONSES` (the geometry responses are exact and need none), saves them to
``DIR/surrogates.json`` + ``DIR/surrogates.npz``, then checks them on fresh designs simulated
for real and writes ``DIR/fit.json`` and ``DIR/fit_predicted_vs_actual.png``.

The optimiser reads the fitted set back with :func:`load_surrogates`::

    from rlv_mujoco.study.fit import load_surrogates
    surrogates = load_surrogates("runs/reference")
    surrogates.input_names            # design variables, in cfg.design_space order
    surrogates.bounds_                # (d, 2) their bounds, physical units
    surrogates.metadata["conditions"]  # e.g. ["cond1", "cond2"]
    y = surrogates.predict(X)         # X: (n, d) physical units, columns in input_names order
    y["cond1.a_max"]                  # (n,) predicted peak acceleration, m/s^2

Which samples are used: a (sample, condition) row is excluded from that condition's
surrogates when its status is not "ok" (an invalid geometry, a diverged simulation) or when the
landing was not stable (tipped beyond the limit, or the body touched the ground): such a
landing is a different regime (body impacts) whose peaks say nothing about the legs, and it is
infeasible for the optimiser anyway. Both are counted per response (``n_failed``,
``n_unstable``, ``n_excluded``). Too few left raises :class:`RlvError`.

Validation designs are a maximin Latin hypercube (the DOE's own plan maker) with a seed
different from the DOE's, checked to share no point with the plan, simulated with the DOE's
evaluator in the same conditions and stored in ``DIR/validation/n<N>-seed<S>/doe.sqlite``: a
rerun refits (a few seconds) and reuses those simulations.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..doe import DoeStore, make_plan, run_doe
from ..errors import RlvError
from ..numeric import finite_or_none
from ..execution import Executor, executing
from ..parallel import default_workers
from ..responses import response, surrogate_names
from ..surrogate import RBFSurrogate, SurrogateSet, accuracy
from .directory import StudyDir, step_version, write_json
from .results import FIT, FIT_FIGURE, SURROGATES, VALIDATION

__all__ = [
    "RESPONSES", "UNITS", "FitReport", "fit_doe", "fit_inputs", "load_surrogates", "training_data",
    "fit_surrogates", "surrogate_estimator",
]

#: Landing responses that get a surrogate, per condition, and their units: the response registry's
#: as the package defines it (each fit reads the registry as it is then: :func:`surrogate_names`).
RESPONSES = surrogate_names()
UNITS = {name: response(name).unit for name in RESPONSES}


def surrogate_estimator(screen_samples: int | None = 500, seed: int = 0) -> RBFSurrogate:
    """The RBF template of :func:`fit_doe`: the default candidate grid of
    :class:`RBFSurrogate`, searched in two stages: every candidate screened by 5-fold CV on
    ``screen_samples`` random samples, then the best 3 by 5-fold CV on all samples, and the log
    transform on the best 2 of those (5 full-data candidates instead of 33; docs/surrogates.md
    compares it with the full search on the reference DOE). ``screen_samples=None`` is the
    full one-stage search."""
    return RBFSurrogate(screen_samples=screen_samples, n_finalists=3, finalist_per_kernel=False,
                        n_log_candidates=2, seed=seed)


@dataclass
class TrainingData:
    """What a DOE gives the surrogates: the plan X (n, d), physical units, and per response a
    length-n array with NaN where the sample is excluded."""

    input_names: list[str]
    bounds: np.ndarray
    conditions: list[str]
    X: np.ndarray
    responses: dict[str, np.ndarray]
    n_failed: dict[str, int]
    n_unstable: dict[str, int]
    meta: dict[str, Any] = field(repr=False)


def _row_values(rows: Sequence[Mapping[str, Any]], n_samples: int, exclude_unstable: bool
                ) -> tuple[dict[str, np.ndarray], int, int]:
    values = {resp: np.full(n_samples, np.nan) for resp in surrogate_names()}
    failed = unstable = 0
    seen = np.zeros(n_samples, dtype=bool)
    for row in rows:
        sample = int(row["sample"])
        seen[sample] = True
        if row.get("status") != "ok":
            failed += 1
            continue
        if exclude_unstable and row.get("stable") is not None and not bool(row["stable"]):
            unstable += 1
            continue
        for resp in surrogate_names():
            value = row.get(resp)
            if value is not None:
                values[resp][sample] = float(value)
    failed += int(n_samples - seen.sum())  # not simulated yet (an interrupted DOE): unusable
    return values, failed, unstable


def _read_store(directory: Path, exclude_unstable: bool = True) -> TrainingData:
    meta = StudyDir(directory).doe_meta()  # a one-line error when there is no DOE
    with DoeStore(directory) as store:
        names, X = store.plan()
        conditions = list(meta.get("conditions", []))
        responses, n_failed, n_unstable = {}, {}, {}
        for condition in conditions:
            values, failed, unstable = _row_values(store.results(condition=condition), X.shape[0],
                                                   exclude_unstable)
            for resp in surrogate_names():
                key = f"{condition}.{resp}"
                responses[key] = values[resp]
                n_failed[key], n_unstable[key] = failed, unstable
    bounds = np.asarray(meta["bounds"], dtype=float)
    return TrainingData(list(names), bounds, conditions, X, responses, n_failed, n_unstable, meta)


def training_data(doe_dir: str | Path, exclude_unstable: bool = True) -> TrainingData:
    """The inputs and responses of ``DIR/doe.sqlite`` as arrays (see :class:`TrainingData`)."""
    return _read_store(Path(doe_dir), exclude_unstable)


def fit_surrogates(data: TrainingData, workers: int | None = None,
                   estimator: RBFSurrogate | None = None, doe_digest: str | None = None) -> SurrogateSet:
    """Fit one surrogate per response of ``data`` on ``workers`` processes (default: one per
    CPU). The inputs are scaled by the DOE's design bounds. ``doe_digest`` (the DOE's contents,
    :meth:`rlv_mujoco.study.directory.StudyDir.doe_digest`) is kept in the metadata, so that the surrogates
    can be checked to belong to a DOE as it is."""
    template = estimator if estimator is not None else surrogate_estimator()
    template = RBFSurrogate(**{**template.get_params(), "bounds": data.bounds})
    metadata = {
        "conditions": data.conditions,
        "responses": list(surrogate_names()),
        "units": {name: response(name).unit for name in surrogate_names()},
        "doe_seed": data.meta.get("seed"),
        "doe_samples": int(data.X.shape[0]),
        "config_digest": data.meta.get("config_digest"),
        "config_source": data.meta.get("config_source"),
        "doe_digest": doe_digest,
    }
    n_jobs = default_workers() if workers is None else workers
    surrogates = SurrogateSet(template, input_names=data.input_names, n_jobs=n_jobs, metadata=metadata)
    try:
        return surrogates.fit(data.X, data.responses)
    except RlvError as exc:
        raise RlvError(f"fit: {exc}") from None


def load_surrogates(doe_dir: str | Path) -> SurrogateSet:
    """The surrogates :func:`fit_doe` saved in DIR (see the module docstring for the use), as
    they are; :meth:`rlv_mujoco.study.directory.StudyDir.surrogates` also checks them against the DOE."""
    path = Path(doe_dir) / SURROGATES
    if not path.with_suffix(".json").is_file():
        raise RlvError(f"{doe_dir}: no {SURROGATES}.json (run `rlv fit {doe_dir}` first)")
    surrogates = SurrogateSet.load(path)
    if surrogates.input_names is None or not isinstance(surrogates.metadata, dict):
        raise RlvError(f"{path}.json: not written by fit_doe (no input names or metadata)")
    return surrogates



@dataclass
class FitReport:
    """What :func:`fit_doe` did. ``responses`` maps each "<condition>.<response>" to the row
    written to fit.json (hyperparameters, counts, CV and test scores); ``inputs`` are the
    digests it was computed from (:func:`fit_inputs`), ``surrogates`` the digest of the files
    it wrote."""

    doe_dir: Path
    surrogates: SurrogateSet
    responses: dict[str, dict[str, Any]]
    validation: dict[str, Any]
    fit_time: float
    paths: dict[str, str]
    inputs: dict[str, Any] = field(default_factory=dict)
    surrogates_digest: str | None = None
    #: the fresh designs' real and predicted values per response (what the figure draws; not in fit.json)
    actual: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    predicted: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {
            "doe_dir": str(self.doe_dir),
            "input_names": list(self.surrogates.input_names),
            "bounds": self.surrogates.bounds_.tolist(),
            "conditions": self.surrogates.metadata["conditions"],
            "fit_time_s": self.fit_time,
            "responses": self.responses,
            "validation": self.validation,
            "paths": self.paths,
            "inputs": self.inputs,
            "surrogates": self.surrogates_digest,
        }


def fit_inputs(study: StudyDir, validate: int, seed: int | None = None) -> dict[str, Any]:
    """What a fit of DIR is computed from: the DOE's contents, the number of validation designs
    and their seed (default: the DOE's seed + 1), and the version of the fitting code
    (:func:`rlv_mujoco.study.directory.step_version`). fit.json records it; a study reuses a fit whose
    record matches."""
    if seed is None:
        seed = int(study.doe_meta().get("seed", 0)) + 1
    return {"doe": study.doe_digest(), "validate": validate, "validation_seed": seed if validate else None,
            "code_version": step_version("fit")}


def _evaluator_for(meta: Mapping[str, Any]) -> Callable:
    name = meta.get("evaluator") or "rlv_mujoco.doe.evaluate.evaluate_sample"
    module, _, qualname = name.rpartition(".")
    try:
        return getattr(importlib.import_module(module), qualname)
    except (ImportError, AttributeError):
        raise RlvError(f"evaluator {name!r} of the DOE cannot be imported") from None


def _check_fresh(plan_X: np.ndarray, fresh_X: np.ndarray, bounds: np.ndarray) -> float:
    """Smallest distance (unit cube) from a fresh design to a plan point; RlvError if 0."""
    span = bounds[:, 1] - bounds[:, 0]
    distances, _ = cKDTree((plan_X - bounds[:, 0]) / span).query((fresh_X - bounds[:, 0]) / span)
    nearest = float(distances.min())
    if nearest <= 1e-9:
        raise RlvError("validation designs: one coincides with a DOE plan point; use another --seed")
    return nearest


def _validation(study: StudyDir, data: TrainingData, cfg, validate: int, seed: int, workers: int | None,
                progress: Callable | None, evaluator: Callable | None, exclude_unstable: bool,
                executor: Executor | None = None) -> tuple[TrainingData, dict[str, Any]]:
    """The fresh designs simulated for real (DIR/validation/n<N>-seed<S>, reused on rerun)."""
    if cfg is None:
        cfg = study.config()
    elif cfg.digest() != data.meta.get("config_digest"):
        raise RlvError(f"cfg: not the config {study.path} was made with (digest differs)")
    if list(cfg.design_space) != data.input_names:
        raise RlvError(f"cfg: design variables {list(cfg.design_space)} differ from the DOE's")
    fresh_plan = make_plan(cfg.design_space, validate, seed)
    nearest = _check_fresh(data.X, fresh_plan.points, data.bounds)
    valid_dir = study.file(VALIDATION) / f"n{validate}-seed{seed}"
    summary = run_doe(cfg, valid_dir, validate, conditions=data.conditions, workers=workers, executor=executor,
                      seed=seed, evaluator=evaluator or _evaluator_for(data.meta), progress=progress)
    test = _read_store(valid_dir, exclude_unstable)
    if not np.array_equal(test.X, fresh_plan.points):
        raise RlvError(f"{valid_dir}: holds other designs than the seed-{seed} plan; remove it")
    return test, {"dir": str(valid_dir), "evaluated": int(summary["evaluated"]),
                  "reused": int(summary["resumed"]), "nearest_plan_distance": nearest,
                  "counts": summary["counts"]}


def _rows(surrogates: SurrogateSet, data: TrainingData, actual: Mapping[str, np.ndarray],
          predicted: Mapping[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """fit.json's row per response: hyperparameters, counts, CV and test scores (Table 9)."""
    rows: dict[str, dict[str, Any]] = {}
    for name, info in surrogates.summary().items():
        row = {
            "kernel": info["kernel"], "epsilon": info["epsilon"], "smoothing": info["smoothing"],
            "transform": info["output_transform"], "degree": info["degree"],
            "n_used": info["n_used"], "n_excluded": info["n_excluded"],
            "n_failed": data.n_failed[name], "n_unstable": data.n_unstable[name],
            "cv_rmse": finite_or_none(info["cv_rmse"]), "cv_r2": finite_or_none(info["cv_r2"]),
            "test_n": 0, "test_rmse": None, "test_r2": None, "test_max_abs_error": None,
            "unit": response(name).unit,
        }
        if name in actual and actual[name].size >= 2:
            scores = accuracy(actual[name], predicted[name])
            row.update(test_n=scores["n"], test_rmse=finite_or_none(scores["rmse"]),
                       test_r2=finite_or_none(scores["r2"]),
                       test_max_abs_error=finite_or_none(scores["max_abs_error"]))
        rows[name] = row
    return rows


def fit_doe(
    doe_dir: str | Path,
    *,
    validate: int = 50,
    seed: int | None = None,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    cfg=None,
    evaluator: Callable | None = None,
    exclude_unstable: bool = True,
    estimator: RBFSurrogate | None = None,
    scheduler: Any = None,
    executor: Executor | None = None,
) -> FitReport:
    """Fit, save and validate the surrogates of the DOE in ``doe_dir`` (module docstring).

    validate : fresh designs simulated for the test scores (0: none, CV scores only).
    seed : seed of the validation designs (default: the DOE's seed + 1; the DOE's own is refused).
    workers : processes for the fits and the validation simulations (default: one per CPU).
    scheduler, executor : where the validation landings run instead: Dask (``scheduler``,
        "local" or an address), or an :class:`~rlv_mujoco.execution.Executor` (a study's).
    progress : ``progress(done, total)`` over the validation samples.
    cfg : the DOE's config (default: :meth:`rlv_mujoco.study.directory.StudyDir.config`, the one the DOE
        recorded; a config given is checked against the DOE's digest).
    evaluator : the validation evaluator (default: the DOE's own, by its stored name).
    estimator : the RBF template (default :func:`surrogate_estimator`).
    """
    study = StudyDir(doe_dir)
    if isinstance(validate, bool) or not isinstance(validate, int) or validate < 0 or validate == 1:
        raise RlvError(f"validate: must be 0 or a whole number >= 2, got {validate!r}")
    data = _read_store(study.path, exclude_unstable)
    doe_seed = int(data.meta.get("seed", 0))
    if seed is None:
        seed = doe_seed + 1
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise RlvError(f"seed: must be a whole number, got {seed!r}")
    if validate and seed == doe_seed:
        raise RlvError(f"seed: {seed} is the DOE's own seed; validation designs need another")

    inputs = fit_inputs(study, validate, seed)
    start = time.perf_counter()
    surrogates = fit_surrogates(data, workers=workers, estimator=estimator, doe_digest=inputs["doe"])
    fit_time = time.perf_counter() - start
    json_path, npz_path = surrogates.save(study.file(SURROGATES))

    validation: dict[str, Any] = {"n": validate, "seed": seed if validate else None}
    actual: dict[str, np.ndarray] = {}
    predicted: dict[str, np.ndarray] = {}
    if validate:
        with executing(executor, workers, scheduler) as run:
            test, record = _validation(study, data, cfg, validate, seed, workers, progress, evaluator,
                                       exclude_unstable, run)
        predictions = surrogates.predict(test.X)
        for name in surrogates.response_names:
            keep = np.isfinite(test.responses[name])
            actual[name], predicted[name] = test.responses[name][keep], predictions[name][keep]
        validation.update(record)

    paths = {"surrogates_json": str(json_path), "surrogates_npz": str(npz_path),
             "fit_json": str(study.file(FIT))}
    if actual and any(v.size for v in actual.values()):
        paths["figure"] = str(study.file(FIT_FIGURE))  # drawn by the caller (study.report.draw_fit_figure)
    report = FitReport(study.path, surrogates, _rows(surrogates, data, actual, predicted), validation,
                       fit_time, paths, inputs, study.surrogates_digest(),
                       {k: v for k, v in actual.items() if v.size}, predicted)
    write_json(study.file(FIT), report.to_dict())
    return report
