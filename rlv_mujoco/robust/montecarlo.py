"""The real-landing Monte Carlo of one design over the touchdown dispersion (docs/robust.md).

    from rlv_mujoco.robust import run_montecarlo, planned_looks
    result = run_montecarlo(cfg, 2000, out_dir="runs/mc", workers=2)            # every landing
    result = run_montecarlo(cfg, 2000, out_dir="runs/mc", looks=planned_looks(2000))  # stops early
    result.p_fail, result.p_fail_upper, result.meets_target, result.modes, result.worst

Landings are drawn by :mod:`rlv_mujoco.robust.dispersion` (prefix-stable: landing i of a seed
is the same whatever N), each landed for real (:func:`rlv_mujoco.conditions.run_one`) and
judged by :mod:`rlv_mujoco.robust.verdict`. They are stored as they finish in
``DIR/montecarlo.sqlite``, the DOE's store (:class:`rlv_mujoco.doe.store.SampleStore`) with the
landing conditions as its points: an interrupted run (Ctrl-C, SIGKILL) loses at most the landings
in flight, a rerun resumes, a rerun with a larger N extends the same Monte Carlo, and a DIR made
with another config, design, dispersion or seed is refused. The work runs on the DOE's runners:
local worker processes or Dask.
"""

from __future__ import annotations

import array
import json
import tempfile
import time
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
from scipy.stats import spearmanr

from ..conditions import OPTIONAL_RUN_KEYS, RUN_KEYS, conditions_to_toml, run_conditions, run_designs, run_one
from ..config import CONDITION_DIMENSIONS, Config, apply_design, design_vector
from ..doe import evaluate_into, evaluator_name
from ..doe.evaluate import evaluate_sample, flatten_response
from ..execution import Executor, executing
from ..doe.store import SampleStore
from ..errors import ConfigError, GeometryError, RlvError, whole_number
from ..geometry import geometry
from ..parallel import check_workers
from .dispersion import DEFAULT_DURATION, as_conditions, sample_points
from .stats import (CONFIDENCE, Look, check_looks, clopper_pearson, decide, samples_for_no_failure,
                    upper_bound)
from .verdict import FAILURE_MODES, REQUIREMENTS, failure_modes

DATABASE_NAME = "montecarlo.sqlite"
WORST_NAME = "worst_conditions.toml"
LABEL = "dispersed"  # the condition column of every stored landing
POINT_NAMES = CONDITION_DIMENSIONS + ("duration",)
SAMPLER = "pcg64 rows of 8 uniforms, inverse CDF of each truncated marginal"
Progress = Callable[[int, int], None]

#: Landings drawn, planned and queued at a time: all a Monte Carlo holds of its plan, whatever
#: its size (the executor holds two batches per worker of them in flight).
CHUNK = 10_000
#: The most landings one Monte Carlo takes: the store holds each on disk (docs/robust.md says
#: how much), nothing of them stays in memory.
MAX_SAMPLES = 100_000_000
#: A result carries its landing rows (``records``) up to this many landings; beyond, the store has them.
RECORDS_KEPT = 10_000
#: DIR/montecarlo.csv is written for at most this many landings (about 1 kB of text each).
CSV_LANDINGS = 1_000_000
#: The influence of the condition dimensions is ranked on the first this many trusted landings.
INFLUENCE_LANDINGS = 100_000
RESPONSES_RANKED = tuple(dict.fromkeys(r.response for r in REQUIREMENTS.values()))


class MonteCarloStore(SampleStore):
    """A Monte Carlo in ``DIR/montecarlo.sqlite``: the landing conditions and their results."""

    database_name = DATABASE_NAME
    csv_name = "montecarlo.csv"
    kind = "Monte Carlo"
    resume_keys = {"design": "design", "dispersion": "dispersion", "seed": "seed",
                   "duration": "landing duration", "sampler": "sampler", "evaluator": "evaluator",
                   "config_digest": "config"}


# --- one landing ----------------------------------------------------------------------------


def evaluate_landing(raw_config: dict, point: dict, conditions: list[str]) -> list[dict]:
    """Land ``raw_config`` in the condition ``point`` (the eight dimensions and duration): one
    store row, labelled ``conditions[0]``; a run that raised is a failed row with its reason."""
    start, cpu_start = time.perf_counter(), time.process_time()
    record = run_one(raw_config, {**point, "name": "mc", "source": "dispersion"})
    responses = {k: record[k] for k in RUN_KEYS + OPTIONAL_RUN_KEYS if k in record}
    responses["legs"] = record.get("legs") or []
    error = record.get("error")
    return [{"condition": conditions[0], "status": "ok" if error is None else "failed",
             "error": None if error is None else " ".join(str(error).split()),
             "wall_time": time.perf_counter() - start,
             # CPU seconds of the worker for the landing: beside wall_time, shows CPU contention
             "cpu_time": time.process_time() - cpu_start, **flatten_response(responses)}]


evaluate_landing.prepare = evaluate_sample.prepare  # the same imports and native laws


# --- the design under test -------------------------------------------------------------------


def load_design(path: str | Path, cfg: Config) -> dict[str, float]:
    """Design variables from a JSON file: an object of them, an object with a "design" key holding
    them (a verification record of `rlv optimize`), or a verification file (its "chosen" record
    among "tried"). Every variable of ``cfg``'s [design_space] must be given, and no other."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such design file")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not a JSON design file ({exc})") from None
    if isinstance(data, dict) and "tried" in data and "chosen" in data:
        chosen = next((t for t in data["tried"] if isinstance(t, dict) and t.get("index") == data["chosen"]), None)
        if chosen is None:
            raise ConfigError(f"{path}: a verification file with no chosen design (chosen = {data['chosen']!r})")
        data = chosen
    if isinstance(data, dict) and isinstance(data.get("design"), dict):
        data = data["design"]
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a JSON object of design variables")
    names = list(cfg.design_space)
    for name in names:
        if name not in data:
            raise ConfigError(f"{path}: design variable {name} missing ([design_space]: {', '.join(names)})")
    for name in data:
        if name not in cfg.design_space:
            raise ConfigError(f"{path}: {name} is not a variable of [design_space] ({', '.join(names)})")
    design = {}
    for name in names:
        value = data[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: design variable {name} must be a number, got {value!r}")
        design[name] = float(value)
    return design


def design_config(cfg: Config, design_file: str | Path | None) -> Config:
    """``cfg`` with the design of ``design_file`` applied (``cfg`` itself without one)."""
    return cfg if design_file is None else apply_design(cfg, load_design(design_file, cfg))


def land_conditions(cfg: Config, conditions: Sequence[Mapping[str, Any]] | np.ndarray, *,
                    design: Mapping[str, float] | None = None, workers: int = 1,
                    executor: Executor | None = None, progress: Progress | None = None) -> list[dict]:
    """Real landings of one design (``cfg``, with ``design`` applied if given) in a batch of
    conditions: condition dicts, or an (n, 8) array in CONDITION_DIMENSIONS order (e.g. from
    :func:`~.dispersion.to_physical`; duration from [condition_space], else 1 s). Returns
    :func:`rlv_mujoco.conditions.run_conditions` records, each with its failure ``modes``."""
    if design is not None:
        cfg = apply_design(cfg, design)
    if isinstance(conditions, np.ndarray):
        duration = cfg.condition_space.duration if cfg.condition_space is not None else DEFAULT_DURATION
        conditions = as_conditions(conditions, duration)
    records = run_conditions(cfg, conditions, workers=workers, executor=executor, progress=progress)
    return [{**r, "modes": list(failure_modes(r, cfg.requirements))} for r in records]


def land_designs(requests: Sequence[tuple[Config, Sequence[Mapping[str, Any]]]], *,
                 executor: Executor | None = None, workers: int = 1) -> list[list[dict]]:
    """:func:`land_conditions` of several designs as one batch of work: ``requests`` is
    ``[(cfg, conditions), ...]`` (each cfg with its design applied); each one's records in order."""
    out = run_designs([(cfg, list(conditions)) for cfg, conditions in requests], executor=executor, workers=workers)
    return [[{**r, "modes": list(failure_modes(r, cfg.requirements))} for r in records]
            for (cfg, _), records in zip(requests, out)]


# --- the result ------------------------------------------------------------------------------


@dataclass
class MonteCarloResult:
    """A Monte Carlo's statistics, verdict, failure modes and worst landings.

    ``p_fail_low``/``p_fail_high``: the two-sided Clopper-Pearson 95 % interval; ``p_fail_upper``:
    the one-sided 95 % upper bound, all on the ``samples`` landings used. ``verdict`` is the
    stopping rule's at its last look ("meets", "fails", "undecided"); ``meets_target`` is
    verdict == "meets" (with one look: p_fail_upper <= target, docs/robust.md). ``worst``:
    ``{"worst_stroke": condition table, ...}`` (the [conditions.*] blocks of :meth:`worst_toml`);
    ``worst_runs``: the same landings with their values and margins."""

    samples: int
    planned: int
    failures: int
    p_fail: float
    p_fail_low: float
    p_fail_high: float
    p_fail_upper: float
    target: float
    meets_target: bool
    verdict: str
    modes: dict[str, int]
    worst: dict[str, dict]
    worst_runs: dict[str, dict]
    seed: int
    looks: list[Look]
    design: dict[str, float]
    influence: dict[str, dict[str, float | None]]
    untrusted: list[dict]
    samples_for_no_failure: int
    confidence: float = CONFIDENCE
    out_dir: str | None = None
    evaluated: int = 0
    wall_time: float = 0.0
    records: list[dict] = field(default_factory=list, repr=False)

    def to_dict(self, records: bool = False) -> dict:
        out = {k: getattr(self, k) for k in (
            "samples", "failures", "p_fail", "p_fail_low", "p_fail_high", "p_fail_upper", "target",
            "meets_target", "modes", "worst", "seed", "verdict", "planned", "worst_runs", "design",
            "influence", "untrusted", "samples_for_no_failure", "confidence", "out_dir", "evaluated",
            "wall_time")}
        out["looks"] = [look.to_dict() for look in self.looks]
        out["stopped_early"] = self.samples < self.planned
        if records:
            out["records"] = self.records
        return out

    def worst_toml(self) -> str:
        return conditions_to_toml(self.worst, header=(
            f"The worst landings of a Monte Carlo of {self.samples} landings (seed {self.seed}),\n"
            "one per requirement: the landing with the least margin (docs/robust.md)."))


def summarise(cfg: Config, records: Iterable[Mapping[str, Any]], *, target: float, seed: int,
              looks: Sequence[Look], planned: int, confidence: float = CONFIDENCE,
              keep: int | None = None) -> MonteCarloResult:
    """The statistics of stored landing rows (one per sample, in sample order), read once, in
    flat memory: the result keeps the rows themselves only for at most ``keep`` landings (default
    :data:`RECORDS_KEPT`), and ranks the dimensions' influence on the first
    :data:`INFLUENCE_LANDINGS` trusted ones."""
    keep = RECORDS_KEPT if keep is None else keep
    req = cfg.requirements
    n = k = 0
    modes = {m: 0 for m in FAILURE_MODES}
    worst: dict[str, tuple[float, dict]] = {}
    untrusted, kept = [], []
    ranked = array.array("d")  # RANKED_COLUMNS of the first INFLUENCE_LANDINGS trusted landings, flat: 8 bytes a value
    for r in records:
        verdict = failure_modes(r, req)
        n += 1
        k += bool(verdict)
        for m in verdict:
            modes[m] += 1
        if "untrusted" in verdict:
            if len(untrusted) < 20:
                untrusted.append({"sample": r["sample"], "error": r.get("error") or f"outcome {r.get('outcome')}"})
        else:
            for name, requirement in REQUIREMENTS.items():
                margin = requirement.margin(float(r[requirement.response]), req)
                if name not in worst or margin < worst[name][0]:
                    worst[name] = (margin, dict(r))
            if len(ranked) < INFLUENCE_LANDINGS * len(RANKED_COLUMNS):
                ranked.extend(float(r[key]) for key in RANKED_COLUMNS)
        if kept is not None:
            kept.append(dict(r))
            if len(kept) > keep:
                kept = None
    low, high = clopper_pearson(k, n, confidence)
    last = looks[-1] if looks else decide(k, n, target, 1, confidence)
    tables, runs = worst_landings(cfg, [record for _, record in worst.values()], seed)
    return MonteCarloResult(
        samples=n, planned=planned, failures=k, p_fail=k / n if n else float("nan"),
        p_fail_low=low, p_fail_high=high, p_fail_upper=upper_bound(k, n, confidence), target=target,
        meets_target=last.verdict == "meets", verdict=last.verdict, modes=modes,
        worst=tables, worst_runs=runs, seed=seed,
        looks=list(looks), design=design_vector(cfg), influence=_influence(cfg, dict(zip(RANKED_COLUMNS, _columns(ranked)))),
        untrusted=untrusted, samples_for_no_failure=samples_for_no_failure(target, confidence),
        confidence=confidence, records=kept or [],
    )


def worst_landings(cfg: Config, records: Sequence[Mapping[str, Any]], seed: int) -> tuple[dict, dict]:
    """Per requirement, the trusted landing with the least margin: (condition tables, details)."""
    req = cfg.requirements
    ok = [r for r in records if "untrusted" not in failure_modes(r, req)]
    tables, runs = {}, {}
    for name, requirement in REQUIREMENTS.items():
        if not ok:
            break
        worst = min(ok, key=lambda r: requirement.margin(float(r[requirement.response]), req))
        value = float(worst[requirement.response])
        limit = requirement.limit_value(req)
        margin = requirement.margin(value, req)
        condition = {n: float(worst[n]) for n in POINT_NAMES}
        tables[f"worst_{name}"] = {
            "description": f"Monte Carlo landing {worst['sample']} (seed {seed}): {requirement.response} = "
                           f"{value:.6g} {requirement.unit} (limit {limit:g}, {'breaks it' if margin < 0 else 'met'})",
            **condition}
        runs[name] = {"sample": int(worst["sample"]), "response": requirement.response, "value": value,
                      "limit": limit, "margin": margin, "condition": condition}
    return tables, runs


HEADING_DIMENSIONS = ("heading_deg", "slope_heading_deg", "pitch_heading_deg")


def feature(records: Sequence[Mapping[str, Any]], dim: str) -> np.ndarray:
    """A condition dimension as a ranking feature: the value, or for a heading its angle from the
    nearest leg (0 = toward a leg, 45 deg = between two), which is what four legs 90 deg apart
    feel (a raw azimuth has no order)."""
    x = np.array([float(r[dim]) for r in records])
    if dim in HEADING_DIMENSIONS:
        return np.abs((x + 45.0) % 90.0 - 45.0)
    return x


def influence(cfg: Config, records: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float | None]]:
    """Spearman rank correlation of each condition dimension (:func:`feature`) with each
    requirement's margin over the trusted landings: ``{"stroke": {"pitch_deg": -0.61, ...}, ...}``
    (None for a dimension that does not vary, or fewer than 3 landings)."""
    ok = [r for r in records if "untrusted" not in failure_modes(r, cfg.requirements)]
    return _influence(cfg, {key: np.array([float(r[key]) for r in ok]) for key in RANKED_COLUMNS})


#: What the influence ranking keeps of each trusted landing: its conditions and the responses judged.
RANKED_COLUMNS = (*CONDITION_DIMENSIONS, *RESPONSES_RANKED)


def _columns(values: array.array) -> np.ndarray:
    """Flat ranked values as one row per RANKED_COLUMNS entry."""
    return np.array(values, dtype=float).reshape(-1, len(RANKED_COLUMNS)).T


def _influence(cfg: Config, columns: Mapping[str, np.ndarray]) -> dict[str, dict[str, float | None]]:
    """:func:`influence` from columns of trusted landings (``RANKED_COLUMNS`` -> values)."""
    req = cfg.requirements
    n = len(columns[CONDITION_DIMENSIONS[0]])
    out: dict[str, dict[str, float | None]] = {}
    for name, requirement in REQUIREMENTS.items():
        margin = np.array([requirement.margin(float(v), req) for v in columns[requirement.response]])
        row: dict[str, float | None] = {}
        for dim in CONDITION_DIMENSIONS:
            x = columns[dim]
            x = np.abs((x + 45.0) % 90.0 - 45.0) if dim in HEADING_DIMENSIONS else x  # as feature() ranks it
            row[dim] = (float(spearmanr(x, margin).statistic)
                        if n >= 3 and np.ptp(x) > 0 and np.ptp(margin) > 0 else None)
        out[name] = row
    return out


# --- running ---------------------------------------------------------------------------------


def _plan_chunk(store: MonteCarloStore, cfg: Config, seed: int, duration: float, start: int, stop: int) -> np.ndarray:
    """Landings ``start`` to ``stop - 1`` of the seed, checked against the plan the store holds
    and appended to it where it ends (the plan grows chunk by chunk as the landings are queued)."""
    points = np.column_stack([sample_points(cfg.dispersion, stop, seed, start), np.full(stop - start, duration)])
    stored = store.plan_rows(start, stop)
    if not np.array_equal(stored, points[: len(stored)]):
        raise RlvError(f"{store.out_dir}: its landings are not those of seed {seed} "
                       "(the store was changed); use another output directory")
    if len(stored) < len(points):
        if store.sample_count() != start + len(stored):
            raise RlvError(f"{store.out_dir}: damaged Monte Carlo store (its plan has a gap before sample {start})")
        store.add_samples(points[len(stored):])
    return points


def _tasks(store: MonteCarloStore, cfg: Config, seed: int, duration: float, start: int, stop: int):
    """The landings ``start`` to ``stop - 1`` not yet stored, as tasks, drawn :data:`CHUNK` at a
    time (a generator: the executor pulls them as it has room)."""
    for low in range(start, stop, CHUNK):
        high = min(stop, low + CHUNK)
        points = _plan_chunk(store, cfg, seed, duration, low, high)
        done = store.done_samples(low, high)
        for i in range(low, high):
            if i not in done:
                yield i, dict(zip(POINT_NAMES, map(float, points[i - low]))), [LABEL]


def check_samples(samples: Any, where: str = "samples") -> int:
    """``samples`` if a Monte Carlo can take that many landings (1 to :data:`MAX_SAMPLES`); else
    a one-line ConfigError naming ``where``."""
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ConfigError(f"{where}: must be a whole number >= 1, got {samples!r}")
    if samples > MAX_SAMPLES:
        raise ConfigError(f"{where}: a Monte Carlo takes at most {MAX_SAMPLES} landings, got {samples}")
    return int(samples)


def _check_arguments(cfg: Config, samples, seed, target, looks, workers, evaluator) -> tuple[float, list[int]]:
    """The target and the looks of a Monte Carlo, or a one-line error naming what is wrong."""
    if cfg.dispersion is None:
        raise ConfigError("dispersion: missing table (the touchdown distributions); see reference.toml, which `rlv init` writes")
    check_samples(samples)
    whole_number("seed", seed, 0)
    target = cfg.requirements.failure_probability_max if target is None else float(target)
    if not 0.0 < target < 1.0:
        raise ConfigError(f"requirements.failure_probability_max (the target): must be in (0, 1), got {target:g}")
    check_workers(workers)
    if evaluator is evaluate_landing:
        geo = geometry(cfg)
        if not geo.valid:  # every landing would fail for the same reason: say it once
            raise GeometryError(f"invalid leg topology: {geo.reason}")
    return target, check_looks(looks if looks is not None else [samples], samples)


def run_montecarlo(
    cfg: Config,
    samples: int,
    *,
    out_dir: str | Path | None = None,
    seed: int = 0,
    workers: int = 1,
    scheduler: Any = None,
    target: float | None = None,
    looks: Sequence[int] | None = None,
    confidence: float = CONFIDENCE,
    evaluator: Callable = evaluate_landing,
    batch_size: int | None = None,
    progress: Progress | None = None,
    executor: Executor | None = None,
) -> MonteCarloResult:
    """Land ``cfg`` (its own design) ``samples`` times, drawn from ``cfg.dispersion`` with
    ``seed``, stored in ``out_dir`` (resumed if it holds this Monte Carlo; a temporary directory
    if None), on ``workers`` local processes or Dask (``scheduler``: "local" or an address), or
    on ``executor`` (:class:`rlv_mujoco.execution.Executor`, its owner's).

    The landings are drawn :data:`CHUNK` at a time from the seed and stored as they finish, so a
    Monte Carlo of any size (up to :data:`MAX_SAMPLES`) runs in flat memory; DIR/montecarlo.csv
    is written for at most :data:`CSV_LANDINGS` landings (beyond, the SQLite store holds them).

    ``target``: the failure probability to meet (default requirements.failure_probability_max).
    ``looks``: the planned sample counts of sequential stopping (:func:`~.stats.planned_looks`;
    default: one look, at ``samples``); the run stops at the first look that decides.
    ``evaluator(raw, point, [label]) -> [row]``: the landing (default: a real one; a test can
    inject a cheap one). ``progress(done, total)`` follows the landings.
    """
    start = time.perf_counter()
    target, looks = _check_arguments(cfg, samples, seed, target, looks, workers, evaluator)
    duration = cfg.condition_space.duration if cfg.condition_space is not None else DEFAULT_DURATION
    expected = {"kind": "montecarlo", "design": design_vector(cfg), "dispersion": cfg.raw["dispersion"],
                "seed": int(seed), "duration": duration, "sampler": SAMPLER,
                "evaluator": evaluator_name(evaluator), "config_digest": cfg.digest(),
                "names": list(POINT_NAMES), "conditions": [LABEL], "config": dict(cfg.raw)}
    raw = dict(cfg.raw)
    with ExitStack() as stack:
        if out_dir is None:
            out_dir = stack.enter_context(tempfile.TemporaryDirectory(prefix="rlv-montecarlo-"))
            kept = None
        else:
            kept = str(out_dir)
        store = stack.enter_context(MonteCarloStore(out_dir))
        if not store.meta():
            store.initialise({**expected, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}, POINT_NAMES,
                             np.empty((0, len(POINT_NAMES))))
        else:
            store.check_resume(expected)
            store.forget_untrusted()  # landings edited since stored (an a_max set by hand): landed again
        run = stack.enter_context(executing(executor, workers, scheduler, getattr(evaluator, "prepare", None)))
        if progress is not None:
            progress(store.count_done(samples), samples)
        evaluated, decisions, previous = 0, [], 0
        for n in looks:
            done = store.count_done(samples)
            evaluated += evaluate_into(store, evaluator, raw, _tasks(store, cfg, seed, duration, previous, n),
                                       executor=run, pending=n - store.count_done(n), batch_size=batch_size,
                                       progress=progress, done=done, total=samples)
            previous = n
            # the statistics of the first n landings, read once: the look's verdict comes from them
            result = summarise(cfg, store.iter_results(below=n), target=target, seed=seed, looks=decisions,
                               planned=samples, confidence=confidence)
            decisions.append(decide(result.failures, n, target, len(looks), confidence))
            result.looks, result.verdict = list(decisions), decisions[-1].verdict
            result.meets_target = result.verdict == "meets"
            if result.verdict != "undecided":
                break
        if kept is not None and n <= CSV_LANDINGS:
            store.to_csv(below=n)  # DIR/montecarlo.csv: the landings of the result, for a spreadsheet
    result.out_dir, result.evaluated = kept, evaluated
    result.wall_time = time.perf_counter() - start
    return result


def write_worst_conditions(result: MonteCarloResult, path: str | Path) -> Path:
    """Write the worst landings as [conditions.*] blocks; returns the path."""
    path = Path(path)
    path.write_text(result.worst_toml())
    return path
