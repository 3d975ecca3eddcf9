"""Surrogates of a DOE, end to end (docs/method.md section 4; the paper's Table 9 and Fig. 9).

:func:`fit_doe` reads ``DIR/doe.sqlite`` (written by :func:`rlv_mujoco.doe.run_doe`), fits one
RBF surrogate per landing response per condition, named ``"<condition>.<response>"`` for the
responses of :data:`RESPONSES` (the geometry responses are exact and need none), saves them to
``DIR/surrogates.json`` + ``DIR/surrogates.npz``, then checks them on fresh designs simulated
for real and writes ``DIR/fit.json`` and ``DIR/fit_predicted_vs_actual.png``.

The optimiser reads the fitted set back with :func:`load_surrogates`::

    from rlv_mujoco.fitting import load_surrogates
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
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .errors import RlvError
from .surrogate import RBFSurrogate, SurrogateSet, accuracy, plot_predicted_vs_actual

__all__ = [
    "RESPONSES", "UNITS", "FitReport", "fit_doe", "load_surrogates", "training_data",
    "fit_surrogates", "surrogate_estimator", "SURROGATES_NAME", "FIT_JSON_NAME", "FIGURE_NAME",
    "VALIDATION_DIR",
]

#: Landing responses that get a surrogate, per condition.
RESPONSES = ("a_max", "f_max", "s_max", "c_min")
UNITS = {"a_max": "m/s^2", "f_max": "N", "s_max": "m", "c_min": "m"}
SURROGATES_NAME = "surrogates"  # DIR/surrogates.json + DIR/surrogates.npz
FIT_JSON_NAME = "fit.json"
FIGURE_NAME = "fit_predicted_vs_actual.png"
VALIDATION_DIR = "validation"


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
    values = {resp: np.full(n_samples, np.nan) for resp in RESPONSES}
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
        for resp in RESPONSES:
            value = row.get(resp)
            if value is not None:
                values[resp][sample] = float(value)
    failed += int(n_samples - seen.sum())  # not simulated yet (an interrupted DOE): unusable
    return values, failed, unstable


def _read_store(directory: Path, exclude_unstable: bool = True) -> TrainingData:
    from .doe import DATABASE_NAME, DoeStore

    if not (directory / DATABASE_NAME).is_file():
        raise RlvError(f"{directory}: no {DATABASE_NAME} (run `rlv doe` into it first)")
    with DoeStore(directory) as store:
        meta = store.meta()
        if not meta:
            raise RlvError(f"{directory / DATABASE_NAME}: holds no DOE")
        names, X = store.plan()
        conditions = list(meta.get("conditions", []))
        responses, n_failed, n_unstable = {}, {}, {}
        for condition in conditions:
            values, failed, unstable = _row_values(store.results(condition=condition), X.shape[0],
                                                   exclude_unstable)
            for resp in RESPONSES:
                key = f"{condition}.{resp}"
                responses[key] = values[resp]
                n_failed[key], n_unstable[key] = failed, unstable
    bounds = np.asarray(meta["bounds"], dtype=float)
    return TrainingData(list(names), bounds, conditions, X, responses, n_failed, n_unstable, meta)


def training_data(doe_dir: str | Path, exclude_unstable: bool = True) -> TrainingData:
    """The inputs and responses of ``DIR/doe.sqlite`` as arrays (see :class:`TrainingData`)."""
    return _read_store(Path(doe_dir), exclude_unstable)


def fit_surrogates(data: TrainingData, workers: int | None = None,
                   estimator: RBFSurrogate | None = None) -> SurrogateSet:
    """Fit one surrogate per response of ``data`` on ``workers`` processes (default: one per
    CPU). The inputs are scaled by the DOE's design bounds."""
    from .parallel import default_workers

    template = estimator if estimator is not None else surrogate_estimator()
    template = RBFSurrogate(**{**template.get_params(), "bounds": data.bounds})
    metadata = {
        "conditions": data.conditions,
        "responses": list(RESPONSES),
        "units": dict(UNITS),
        "doe_seed": data.meta.get("seed"),
        "doe_samples": int(data.X.shape[0]),
        "config_digest": data.meta.get("config_digest"),
        "config_source": data.meta.get("config_source"),
    }
    n_jobs = default_workers() if workers is None else workers
    surrogates = SurrogateSet(template, input_names=data.input_names, n_jobs=n_jobs, metadata=metadata)
    try:
        return surrogates.fit(data.X, data.responses)
    except RlvError as exc:
        raise RlvError(f"fit: {exc}") from None


def load_surrogates(doe_dir: str | Path) -> SurrogateSet:
    """The surrogates :func:`fit_doe` saved in DIR (see the module docstring for the use)."""
    path = Path(doe_dir) / SURROGATES_NAME
    if not path.with_suffix(".json").is_file():
        raise RlvError(f"{doe_dir}: no {SURROGATES_NAME}.json (run `rlv fit {doe_dir}` first)")
    surrogates = SurrogateSet.load(path)
    if surrogates.input_names is None or not isinstance(surrogates.metadata, dict):
        raise RlvError(f"{path}.json: not written by fit_doe (no input names or metadata)")
    return surrogates


@dataclass
class FitReport:
    """What :func:`fit_doe` did. ``responses`` maps each "<condition>.<response>" to the row
    written to fit.json (hyperparameters, counts, CV and test scores)."""

    doe_dir: Path
    surrogates: SurrogateSet
    responses: dict[str, dict[str, Any]]
    validation: dict[str, Any]
    fit_time: float
    paths: dict[str, str]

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
        }


def _config_for(meta: Mapping[str, Any], directory: Path):
    from .config import load_config

    source = meta.get("config_source")
    candidates = [Path(source)] if source and source != "<dict>" else []
    if candidates and not candidates[0].is_absolute():
        candidates.append(directory / source)
    for path in candidates:
        if path.is_file():
            cfg = load_config(path)
            if cfg.digest() == meta.get("config_digest"):
                return cfg
            raise RlvError(f"{directory}: made with another config than {path} (overrides?); "
                           "pass the same config and overrides (rlv fit --config/--set)")
    raise RlvError(f"{directory}: its config {source!r} is not found; pass it (rlv fit --config)")


def _evaluator_for(meta: Mapping[str, Any]) -> Callable:
    name = meta.get("evaluator") or "rlv_mujoco.doe.evaluate.evaluate_sample"
    module, _, qualname = name.rpartition(".")
    try:
        return getattr(importlib.import_module(module), qualname)
    except (ImportError, AttributeError):
        raise RlvError(f"evaluator {name!r} of the DOE cannot be imported") from None


def _check_fresh(plan_X: np.ndarray, fresh_X: np.ndarray, bounds: np.ndarray) -> float:
    """Smallest distance (unit cube) from a fresh design to a plan point; RlvError if 0."""
    from scipy.spatial import cKDTree

    span = bounds[:, 1] - bounds[:, 0]
    distances, _ = cKDTree((plan_X - bounds[:, 0]) / span).query((fresh_X - bounds[:, 0]) / span)
    nearest = float(distances.min())
    if nearest <= 1e-9:
        raise RlvError("validation designs: one coincides with a DOE plan point; use another --seed")
    return nearest


def _number(value: Any) -> float | None:
    return None if value is None or not math.isfinite(float(value)) else float(value)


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
) -> FitReport:
    """Fit, save and validate the surrogates of the DOE in ``doe_dir`` (module docstring).

    validate : fresh designs simulated for the test scores (0: none, CV scores only).
    seed : seed of the validation designs (default: the DOE's seed + 1; the DOE's own is refused).
    workers : processes for the fits and the validation simulations (default: one per CPU).
    progress : ``progress(done, total)`` over the validation samples.
    cfg : the DOE's config (default: reloaded from the path stored in the DOE and checked
        against its digest; pass it when the DOE was run with overrides).
    evaluator : the validation evaluator (default: the DOE's own, by its stored name).
    estimator : the RBF template (default :func:`surrogate_estimator`).
    """
    from .doe import run_doe

    directory = Path(doe_dir)
    if isinstance(validate, bool) or not isinstance(validate, int) or validate < 0 or validate == 1:
        raise RlvError(f"validate: must be 0 or a whole number >= 2, got {validate!r}")
    data = _read_store(directory, exclude_unstable)
    doe_seed = int(data.meta.get("seed", 0))
    if seed is None:
        seed = doe_seed + 1
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise RlvError(f"seed: must be a whole number, got {seed!r}")
    if validate and seed == doe_seed:
        raise RlvError(f"seed: {seed} is the DOE's own seed; validation designs need another")

    start = time.perf_counter()
    surrogates = fit_surrogates(data, workers=workers, estimator=estimator)
    fit_time = time.perf_counter() - start
    json_path, npz_path = surrogates.save(directory / SURROGATES_NAME)

    validation: dict[str, Any] = {"n": validate, "seed": seed if validate else None}
    actual: dict[str, np.ndarray] = {}
    predicted: dict[str, np.ndarray] = {}
    if validate:
        from .doe import make_plan

        if cfg is None:
            cfg = _config_for(data.meta, directory)
        elif cfg.digest() != data.meta.get("config_digest"):
            raise RlvError(f"cfg: not the config {directory} was made with (digest differs)")
        if list(cfg.design_space) != data.input_names:
            raise RlvError(f"cfg: design variables {list(cfg.design_space)} differ from the DOE's")
        fresh_plan = make_plan(cfg.design_space, validate, seed)
        nearest = _check_fresh(data.X, fresh_plan.points, data.bounds)
        valid_dir = directory / VALIDATION_DIR / f"n{validate}-seed{seed}"
        summary = run_doe(cfg, valid_dir, validate, conditions=data.conditions, workers=workers,
                          seed=seed, evaluator=evaluator or _evaluator_for(data.meta), progress=progress)
        test = _read_store(valid_dir, exclude_unstable)
        if not np.array_equal(test.X, fresh_plan.points):
            raise RlvError(f"{valid_dir}: holds other designs than the seed-{seed} plan; remove it")
        predictions = surrogates.predict(test.X)
        for name in surrogates.response_names:
            keep = np.isfinite(test.responses[name])
            actual[name], predicted[name] = test.responses[name][keep], predictions[name][keep]
        validation.update(dir=str(valid_dir), evaluated=int(summary["evaluated"]),
                          reused=int(summary["resumed"]), nearest_plan_distance=nearest,
                          counts=summary["counts"])

    rows: dict[str, dict[str, Any]] = {}
    for name, info in surrogates.summary().items():
        row = {
            "kernel": info["kernel"], "epsilon": info["epsilon"], "smoothing": info["smoothing"],
            "transform": info["output_transform"], "degree": info["degree"],
            "n_used": info["n_used"], "n_excluded": info["n_excluded"],
            "n_failed": data.n_failed[name], "n_unstable": data.n_unstable[name],
            "cv_rmse": _number(info["cv_rmse"]), "cv_r2": _number(info["cv_r2"]),
            "test_n": 0, "test_rmse": None, "test_r2": None, "test_max_abs_error": None,
            "unit": UNITS[name.rsplit(".", 1)[1]],
        }
        if name in actual and actual[name].size >= 2:
            scores = accuracy(actual[name], predicted[name])
            row.update(test_n=scores["n"], test_rmse=_number(scores["rmse"]), test_r2=_number(scores["r2"]),
                       test_max_abs_error=_number(scores["max_abs_error"]))
        rows[name] = row

    paths = {"surrogates_json": str(json_path), "surrogates_npz": str(npz_path),
             "fit_json": str(directory / FIT_JSON_NAME)}
    if actual and any(v.size for v in actual.values()):
        units = {name: UNITS[name.rsplit(".", 1)[1]] for name in actual}
        figure = plot_predicted_vs_actual(
            {k: v for k, v in actual.items() if v.size}, predicted, directory / FIGURE_NAME, units=units,
            title=f"Surrogates of {directory.name}: {validate} fresh designs (seed {seed})")
        paths["figure"] = str(figure)
    report = FitReport(directory, surrogates, rows, validation, fit_time, paths)
    text = json.dumps(report.to_dict(), indent=1, allow_nan=False, default=_number)
    (directory / FIT_JSON_NAME).write_text(text + "\n")
    return report
