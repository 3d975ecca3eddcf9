"""Robust design: legs that meet every requirement across the touchdown dispersion (docs/robust.md).

The paper's CO checks a design at two fixed conditions found for its baseline; which landing is
critical depends on the design. This stage finds designs minimising the paper's objectives
[a_max in cond1, L_max] whose probability of failure under ``[dispersion]`` is at most
``requirements.failure_probability_max``, by sequential optimisation and reliability assessment
(SORA, Du and Chen 2004) on top of the study's CO, with the reliability index calibrated by
real-landing Monte Carlos:

1. Start from the two-condition optimum (the study's verified AMGA design) and its Monte Carlo.
2. Round r, reliability index beta_r (the first: beta = Phi^-1(1 - target), 2.78 for 0.27 %):
   for each requirement that the previous design comes near in its Monte Carlo, the most
   probable failure point on the beta-ball (:mod:`rlv_mujoco.robust.mpp`); points closer than
   ``merge_distance`` in u share one condition. Each condition gets the study's DOE plan landed
   in it and its own surrogates, and becomes one more dynamics subject of the CO (every landing
   requirement at that condition, as cond2's subject has them). The CO front is verified by real
   landings in every condition, as the study's is, and the chosen design gets a calibration
   Monte Carlo (sequential looks, seed ``calibration_seed``).
3. FORM's beta is only a first-order index: the failure region of a landing is curved (a stroke
   breaks where pitch, drift and slope line up with one leg), so a design on the beta-ball's
   limit may be far safer or less safe than Phi(-beta). The next round's beta moves by the Monte
   Carlo's verdict: down by ``beta_step`` after a design that meets the target, to halfway
   between the last met and missed index otherwise (a bisection on the index, the Monte Carlo as
   its oracle).
4. The design chosen (the lowest a_max among the rounds whose calibration Monte Carlo met the
   target) is accepted only by a fresh Monte Carlo of real landings on independent points (seed
   ``acceptance_seed``, one look of ``acceptance_samples``: the plain rule of docs/robust.md),
   so that choosing among rounds on the calibration sample does not bias the verdict. If it
   fails, the next candidate is tried.

Files, under DIR/robust/ (each step cached on the digests of its inputs, every Monte Carlo and
DOE in a resumable store): ``montecarlo_baseline/``, ``montecarlo_start/``, ``round<r>/``
(``mpp.json``, one DOE directory per condition, ``optimize.json``, ``verification.json``,
``montecarlo/``), ``round<r>.json``, ``acceptance_<k>/`` and DIR/robust.json (the summary).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .config import Config, apply_design, design_vector, with_overrides
from .errors import RlvError
from .numeric import jsonable
from .study import (Candidate, OptimizeStudy, Settings, StepResult, StudyDir, Verification, Optimum,
                    digest)

__all__ = ["RobustSettings", "ROBUST_FULL", "ROBUST_QUICK", "RobustRound", "RobustStudy", "DesignSummary",
           "robust_design", "ROBUST_DIR", "ROBUST_SUMMARY"]

ROBUST_DIR = "robust"
ROBUST_SUMMARY = "robust.json"
#: The requirements of a most probable failure condition's subject: every landing requirement.
MPP_REQUIREMENTS = ("c_min", "s_max", "a_max", "stable")


@dataclass(frozen=True)
class RobustSettings:
    """Sizes of the robust stage (module docstring). ``search_margin``: a requirement gets a
    most-probable-point search when the previous design's worst Monte Carlo landing comes within
    this fraction of its limit (or breaks it); ``active_margin``: a point found becomes a
    condition (a subject) when it comes within this fraction of the limit (the worst one always
    does); ``merge_distance``: points nearer than this in u share one condition."""

    rounds: int = 3
    beta: float | None = None
    beta_step: float = 0.6
    calibration_samples: int = 2000
    calibration_seed: int = 1
    acceptance_samples: int = 2000
    acceptance_seed: int = 2
    mpp_explore: int = 64
    mpp_maxiter: int = 12
    search_margin: float = 0.5
    active_margin: float = 0.1
    merge_distance: float = 0.5
    algorithm: str = "amga"

    def __post_init__(self):
        for name in ("rounds", "calibration_samples", "acceptance_samples", "mpp_maxiter"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise RlvError(f"robust.{name}: must be a whole number >= 1, got {value!r}")
        if self.beta is not None and not 0.0 < self.beta < 8.0:
            raise RlvError(f"robust.beta: must be in (0, 8), got {self.beta!r}")
        if self.algorithm not in ("amga", "nsga2"):
            raise RlvError(f"robust.algorithm: expected amga or nsga2, got {self.algorithm!r}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


ROBUST_FULL = RobustSettings()
ROBUST_QUICK = RobustSettings(rounds=1, calibration_samples=200, acceptance_samples=200, mpp_explore=8,
                              mpp_maxiter=4)


# --- typed results ---------------------------------------------------------------------------------


@dataclass
class DesignSummary:
    """One design across the dispersion: its values, the Monte Carlo's statistics (the
    :class:`~rlv_mujoco.robust.MonteCarloResult` JSON, without the landings) and, when known, its
    real landings in the named conditions."""

    label: str
    design: dict[str, float]
    montecarlo: dict[str, Any]
    geometry: dict[str, Any] = field(default_factory=dict)
    landings: dict[str, dict] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return jsonable(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: Mapping) -> "DesignSummary":
        return cls(**{f.name: data[f.name] for f in dataclasses.fields(cls) if f.name in data})


@dataclass
class RobustRound(StepResult):
    """One SORA round (DIR/robust/round<r>.json): the index used, the most probable failure points
    of the previous design, the conditions they became, the CO front with them, the design chosen
    by real landings (None: no candidate met every requirement) and its calibration Monte Carlo."""

    round: int
    beta: float
    start_design: dict[str, float]
    mpps: list[dict]
    conditions: dict[str, dict]
    fit: dict[str, dict]
    front: list[list[float]]
    co_wall_time: float
    candidate: dict | None
    montecarlo: dict | None
    meets_target: bool

    @property
    def design(self) -> dict[str, float] | None:
        return None if self.candidate is None else dict(self.candidate["design"])

    @property
    def a_max(self) -> float:
        return float(self.candidate["landings"]["cond1"]["a_max"]) if self.candidate else float("inf")


@dataclass
class RobustStudy(StepResult):
    """The robust stage (DIR/robust.json): its settings, the target and first index, the baseline
    and the two-condition optimum across the dispersion, every round, the chosen round and the
    acceptance Monte Carlo of its design (``accepted``: it met the target on fresh landings)."""

    settings: dict[str, Any]
    target: float
    beta0: float
    baseline: DesignSummary
    start: DesignSummary
    rounds: list[RobustRound]
    chosen_round: int | None
    acceptance: list[DesignSummary]
    accepted: bool
    robust: DesignSummary | None
    wall_time: float

    def content(self) -> dict:
        out = super().content()
        out["baseline"], out["start"] = self.baseline.to_dict(), self.start.to_dict()
        out["rounds"] = [r.to_dict() for r in self.rounds]
        out["acceptance"] = [a.to_dict() for a in self.acceptance]
        out["robust"] = None if self.robust is None else self.robust.to_dict()
        return out

    @classmethod
    def _fields(cls, data: Mapping) -> dict:
        out = super()._fields(data)
        out["baseline"], out["start"] = DesignSummary.from_dict(data["baseline"]), DesignSummary.from_dict(data["start"])
        out["rounds"] = [RobustRound.from_dict(r) for r in data["rounds"]]
        out["acceptance"] = [DesignSummary.from_dict(a) for a in data["acceptance"]]
        out["robust"] = None if data.get("robust") is None else DesignSummary.from_dict(data["robust"])
        return out


# --- the pieces ------------------------------------------------------------------------------------


class _Context:
    """What every piece of the stage needs: the study, its config and settings, the workers (one
    process pool for the whole stage), and the log."""

    def __init__(self, study: StudyDir, settings: Settings, robust: RobustSettings, workers: int,
                 log: Callable[[str], None]):
        self.study, self.settings, self.robust, self.workers, self.say = study, settings, robust, workers, log
        self.pool = None  # a process pool while a most-probable-point search runs
        self.cfg = study.config()
        if self.cfg.dispersion is None:
            raise RlvError(f"{study.path}: its config has no [dispersion]; the robust stage needs one")
        self.target = float(self.cfg.requirements.failure_probability_max)
        self.root = study.file(ROBUST_DIR)
        self.root.mkdir(parents=True, exist_ok=True)

    @staticmethod
    def store_name(prefix: str, design: Mapping[str, float]) -> str:
        """A Monte Carlo's directory: one per design (a store holds the landings of one design)."""
        return f"{prefix}_{digest(dict(design))[:8]}"

    def montecarlo(self, prefix: str, design: Mapping[str, float], samples: int, seed: int,
                   sequential: bool):
        from .robust import planned_looks, run_montecarlo

        looks = planned_looks(samples) if sequential else None
        return run_montecarlo(apply_design(self.cfg, design), samples, out_dir=self.root / self.store_name(prefix, design),
                              seed=seed, workers=self.workers, looks=looks, target=self.target)

    def land(self, design: Mapping[str, float]) -> Callable[[np.ndarray], list[dict]]:
        from .robust import land_conditions

        cfg = apply_design(self.cfg, design)
        return lambda X: land_conditions(cfg, X, workers=self.workers, pool=self.pool)


def _summary(label: str, design: Mapping[str, float], mc, candidate: Mapping | None = None) -> DesignSummary:
    out = DesignSummary(label=label, design={k: float(v) for k, v in design.items()}, montecarlo=mc.to_dict())
    if candidate is not None:
        out.geometry, out.landings = dict(candidate["geometry"]), dict(candidate["landings"])
    return out


def _searched_requirements(ctx: _Context, records: Sequence[Mapping]) -> list[str]:
    """The requirements the previous design's Monte Carlo comes near (module docstring):
    every requirement whose worst trusted landing is within search_margin of its limit."""
    from .robust import REQUIREMENTS, trusted

    req = ctx.cfg.requirements
    judged = [r for r in records if trusted(r)]
    out = []
    for name, rule in REQUIREMENTS.items():
        if not judged:
            break
        worst = min(rule.margin(float(r[rule.response]), req) for r in judged)
        if worst < ctx.robust.search_margin * abs(rule.limit_value(req)):
            out.append(name)
    return out or ["stroke"]


def _mpps(ctx: _Context, r: int, beta: float, design: Mapping[str, float], records: Sequence[Mapping],
          previous: Sequence[Mapping]) -> list[dict]:
    """The most probable failure points of the design at beta (DIR/robust/round<r>/mpp.json)."""
    from .robust.mpp import MostProbablePoint

    names = _searched_requirements(ctx, records)
    round_dir = StudyDir(ctx.root / f"round{r}")
    round_dir.path.mkdir(parents=True, exist_ok=True)
    inputs = {"config": ctx.cfg.digest(), "design": dict(design), "beta": beta, "requirements": names,
              "records": digest([[x.get(k) for k in ("sample", "s_max", "c_min", "a_max")] for x in records]),
              "previous": [p["u"] for p in previous], "explore": ctx.robust.mpp_explore,
              "maxiter": ctx.robust.mpp_maxiter}

    def compute() -> _MppStep:
        from .landing import load_native_laws
        from .parallel import process_pool

        points = []
        with contextlib.ExitStack() as stack:
            if ctx.workers > 1:  # one pool for every gradient batch of the searches
                ctx.pool = stack.enter_context(process_pool(ctx.workers, load_native_laws))
            for name in names:
                points.append(_search(ctx, r, name, beta, design, records, previous))
        ctx.pool = None
        return _MppStep(points=points)

    step = round_dir.cached("mpp.json", _MppStep, inputs, compute)
    return [MostProbablePoint.from_dict(p).to_dict() for p in step.points]


def _search(ctx: _Context, r: int, name: str, beta: float, design: Mapping[str, float],
            records: Sequence[Mapping], previous: Sequence[Mapping]) -> dict:
    from .robust.mpp import most_probable_point, start_points

    ctx.say(f"  round {r}: most probable {name} failure at beta {beta:.2f}")
    earlier = [np.asarray(p["u"]) for p in previous if p["requirement"] == name]
    starts = start_points(ctx.cfg, beta, records, requirement=name, previous=earlier)
    mpp = most_probable_point(ctx.cfg, name, beta, starts, land=ctx.land(design), maxiter=ctx.robust.mpp_maxiter,
                              explore=ctx.robust.mpp_explore, seed=r)
    return mpp.to_dict()


@dataclass
class _MppStep(StepResult):
    points: list[dict]


def _conditions(r: int, mpps: Sequence[Mapping], active_margin: float, merge_distance: float) -> dict[str, dict]:
    """Condition tables of the round: the points within active_margin of their limit (relative;
    the most violated one whatever its margin), one per group of points nearer than
    merge_distance in u (the most violated point of a group stands for it)."""
    relative = {id(p): p["margin"] / max(abs(p["limit"]), 1e-12) for p in mpps}
    order = sorted(mpps, key=lambda p: relative[id(p)])
    kept: list[Mapping] = []
    for p in order:
        if kept and relative[id(p)] >= active_margin:
            break
        if all(np.linalg.norm(np.subtract(p["u"], q["u"])) >= merge_distance for q in kept):
            kept.append(p)
    out = {}
    for p in kept:
        name = f"r{r}_{p['requirement']}"
        out[name] = {"description": f"robust round {r}: most probable {p['requirement']} failure at beta "
                                    f"{p['beta']:.3f} (docs/robust.md)", **p["condition"]}
    return out


def _condition_surrogates(ctx: _Context, r: int, name: str, table: Mapping) -> tuple[Any, dict, dict]:
    """The study's DOE plan landed in one more condition, and its surrogates (DIR/robust/round<r>/
    <name>/): the surrogate set, its fit rows and the DOE's stability."""
    from .doe import run_doe
    from .fitting import fit_doe, fit_inputs

    cfg = with_overrides(ctx.cfg, {f"conditions.{name}": dict(table)})
    meta = ctx.study.doe_meta()
    directory = StudyDir(ctx.root / f"round{r}" / name)
    ctx.say(f"  round {r}: the DOE's {meta['n_samples']} designs landed in {name}")
    run_doe(cfg, directory.path, int(meta["n_samples"]), [name], workers=ctx.workers, seed=int(meta["seed"]))
    fit = directory.fit_summary()
    try:
        current = fit.get("inputs") == fit_inputs(directory, 0)
        if current:
            directory.check_surrogates()
    except RlvError:
        current = False
    if not current:
        ctx.say(f"  round {r}: surrogates in {name}")
        fit_doe(directory.path, validate=0, workers=ctx.workers, cfg=cfg)
        fit = directory.fit_summary()
    stability = {c: s.all_stable for c, s in directory.doe_stability().items()}
    return directory.surrogates(), fit.get("responses") or {}, stability


class _MergedSurrogates:
    """Several surrogate sets on the same inputs as one (the study's and the rounds')."""

    def __init__(self, sets: Sequence[Any]):
        first = sets[0]
        for other in sets[1:]:
            if list(other.input_names) != list(first.input_names):
                raise RlvError("robust: a round's surrogates have other inputs than the study's")
        self.input_names = list(first.input_names)
        self.surrogates_ = {name: model for s in sets for name, model in s.surrogates_.items()}

    @property
    def response_names(self) -> list[str]:
        return list(self.surrogates_)

    def predict(self, X) -> dict[str, np.ndarray]:
        return {name: model.predict(X) for name, model in self.surrogates_.items()}


# --- one round -------------------------------------------------------------------------------------


def _round_problem(ctx: _Context, cfg: Config, sets: Sequence[Any], stability: Mapping[str, bool],
                   requirements: Mapping[str, Sequence[str]], seed: int, workers: int = 1):
    from .optim.landing_problem import build_landing_problem

    return build_landing_problem(cfg, _MergedSurrogates(sets), stable=dict(stability),
                                 max_evals=ctx.settings.asa_evals, polish_evals=ctx.settings.asa_polish,
                                 seed=seed, workers=workers, conditions=requirements)


def _round_optimum(ctx: _Context, r: int, cfg: Config, sets, stability, requirements, inputs: dict) -> Optimum:
    """The CO with the round's conditions as further subjects (DIR/robust/round<r>/optimize.json)."""
    from .optim.landing_problem import solve_co

    settings, algorithm, seed = ctx.settings, ctx.robust.algorithm, 1

    def compute() -> Optimum:
        ctx.say(f"  round {r}: CO with {algorithm.upper()} over {', '.join(requirements)}")
        problem = _round_problem(ctx, cfg, sets, stability, requirements, seed, ctx.workers)
        start = time.perf_counter()
        with problem.co:
            result = solve_co(problem, algorithm, n_eval=settings.co_evals, pop_size=settings.pop_size, seed=seed)
        keep = np.flatnonzero(result.feasible)
        return Optimum(
            algorithm=algorithm, names=problem.names, objective_names=problem.objective_names, notes=problem.notes,
            stability={}, epsilon=problem.co.epsilon, Z=result.Z[keep], F=result.F[keep], J=result.J[keep],
            n_infeasible_dropped=int(len(result.F) - len(keep)), final_Z=result.Z, final_F=result.F,
            final_J=result.J, history=result.history, counts=result.counts,
            n_system_evals=result.n_system_evals, wall_time=time.perf_counter() - start)

    return StudyDir(ctx.root / f"round{r}").cached(
        "optimize.json", Optimum, {**inputs, "algorithm": algorithm, "seed": seed, **settings.co_inputs()}, compute)


def _round_verification(ctx: _Context, r: int, cfg: Config, sets, stability, requirements, fit_rows,
                        optimum: Optimum) -> Verification:
    """Real landings of the round's front in every condition, nearest the ideal point first, each
    CO target turned into its nearest consistent design (DIR/robust/round<r>/verification.json)."""
    from .optim.landing_problem import nearest_consistent, verify_candidates
    from .reproduce import MARGIN_RULE, _simulate, fit_margins

    margins = fit_margins(fit_rows)

    def compute() -> Verification:
        ctx.say(f"  round {r}: real landings of the front in {len(requirements)} conditions")
        Z, F, relaxed = optimum.candidates
        problem = _round_problem(ctx, cfg, sets, stability, requirements, 1)
        search = verify_candidates(cfg, optimum.names, Z, F, simulator=_simulate,
                                   max_candidates=ctx.settings.max_candidates, conditions=requirements,
                                   repair=lambda z: nearest_consistent(problem, z, margins))
        return Verification(algorithm=optimum.algorithm, from_infeasible_targets=relaxed, margins=margins,
                            chosen=search.chosen, tried=search.tried)

    inputs = {"optimum": optimum.content_digest(), "margins": MARGIN_RULE, "fit": digest(fit_rows),
              "max_candidates": ctx.settings.max_candidates, "conditions": digest(dict(cfg.raw["conditions"]))}
    return StudyDir(ctx.root / f"round{r}").cached("verification.json", Verification, inputs, compute)


def _run_round(ctx: _Context, r: int, beta: float, start: Mapping[str, float], records: Sequence[Mapping],
               previous: Sequence[Mapping], inputs: dict) -> RobustRound:
    from .optim.landing_problem import CONDITION_REQUIREMENTS

    mpps = _mpps(ctx, r, beta, start, records, previous)
    conditions = _conditions(r, mpps, ctx.robust.active_margin, ctx.robust.merge_distance)
    sets = [ctx.study.surrogates()]
    fit_rows = dict(ctx.study.fit_summary().get("responses") or {})
    stability = {c: s.all_stable for c, s in ctx.study.doe_stability().items()}
    for name, table in conditions.items():
        surrogates, rows, stable = _condition_surrogates(ctx, r, name, table)
        sets.append(surrogates)
        fit_rows.update(rows)
        stability.update(stable)
    cfg = with_overrides(ctx.cfg, {f"conditions.{n}": t for n, t in conditions.items()})
    requirements = {**CONDITION_REQUIREMENTS, **{n: MPP_REQUIREMENTS for n in conditions}}
    round_inputs = {**inputs, "conditions": digest(conditions), "fit": digest(fit_rows)}
    optimum = _round_optimum(ctx, r, cfg, sets, stability, requirements, round_inputs)
    verification = _round_verification(ctx, r, cfg, sets, stability, requirements, fit_rows, optimum)
    candidate = verification.chosen_candidate
    mc = None
    if candidate is not None:
        ctx.say(f"  round {r}: calibration Monte Carlo of the chosen design")
        mc = ctx.montecarlo(f"round{r}/montecarlo", candidate.design, ctx.robust.calibration_samples,
                            ctx.robust.calibration_seed, sequential=True)
    return RobustRound(
        round=r, beta=beta, start_design=dict(start), mpps=list(mpps), conditions=conditions, fit=fit_rows,
        front=optimum.F.tolist(), co_wall_time=optimum.wall_time,
        candidate=None if candidate is None else candidate.to_dict(),
        montecarlo=None if mc is None else mc.to_dict(), meets_target=bool(mc is not None and mc.meets_target))


def _next_beta(beta: float, step: float, met: float | None, missed: float | None) -> float:
    """The next round's index: a bisection between the smallest index met and the largest missed;
    a step down (up) while only met (missed) indices are known."""
    if met is None:
        return beta + step
    if missed is None:
        return max(met - step, 0.1)
    return 0.5 * (met + missed)


# --- the stage -------------------------------------------------------------------------------------


def _rounds(ctx: _Context, beta0: float, start_design: Mapping[str, float], start_records: Sequence[Mapping],
            inputs: dict) -> list[RobustRound]:
    rounds: list[RobustRound] = []
    beta, met, missed = beta0, None, None
    design, records, previous = dict(start_design), list(start_records), []
    for r in range(1, ctx.robust.rounds + 1):
        ctx.say(f"robust round {r} of {ctx.robust.rounds} (beta {beta:.3f})")
        round_inputs = {**inputs, "round": r, "beta": beta, "start": design, "previous": [p["u"] for p in previous]}
        step = ctx.root / f"round{r}.json"
        stored = ctx.study.read(f"{ROBUST_DIR}/round{r}.json", RobustRound) if step.is_file() else None
        if stored is not None and stored.inputs == jsonable(round_inputs):
            result = stored
        else:
            result = _run_round(ctx, r, beta, design, records, previous, round_inputs)
            result.inputs = jsonable(round_inputs)
            ctx.study.write(f"{ROBUST_DIR}/round{r}.json", result)
        rounds.append(result)
        if result.meets_target:
            met = beta if met is None else min(met, beta)
        else:
            missed = beta if missed is None else max(missed, beta)
        if result.design is not None:
            design = result.design
            records = _records(ctx, ctx.store_name(f"round{r}/montecarlo", design)) or records
        previous = result.mpps
        beta = _next_beta(beta, ctx.robust.beta_step, met, missed)
    return rounds


def _records(ctx: _Context, name: str) -> list[dict]:
    """The landings stored in one of the stage's Monte Carlo directories."""
    from .robust import MonteCarloStore

    path = ctx.root / name
    if not (path / "montecarlo.sqlite").is_file():
        return []
    with MonteCarloStore(path) as store:
        return store.results()


def _accept(ctx: _Context, rounds: Sequence[RobustRound]) -> tuple[int | None, list[DesignSummary], bool]:
    """Fresh Monte Carlos of the met rounds' designs, lowest a_max first, until one meets the target."""
    attempts = []
    for rnd in sorted((r for r in rounds if r.meets_target), key=lambda r: r.a_max):
        ctx.say(f"acceptance Monte Carlo of round {rnd.round}'s design (seed {ctx.robust.acceptance_seed}, "
                f"{ctx.robust.acceptance_samples} landings)")
        mc = ctx.montecarlo(f"acceptance_round{rnd.round}", rnd.design, ctx.robust.acceptance_samples,
                            ctx.robust.acceptance_seed, sequential=False)
        attempts.append(_summary(f"round {rnd.round}", rnd.design, mc, rnd.candidate))
        if mc.meets_target:
            return rnd.round, attempts, True
    return None, attempts, False


def robust_design(doe_dir: str | Path, *, settings: Settings, robust: RobustSettings = ROBUST_FULL,
                  workers: int | None = None, log: Callable[[str], None] | None = None,
                  start: OptimizeStudy | None = None, reused: list | None = None) -> RobustStudy:
    """The robust stage on the study in ``doe_dir`` (module docstring): DIR/robust.json.

    ``start``: the two-condition optimum to start from (default: `rlv optimize DIR`'s, with
    ``robust.algorithm``, computed or reused)."""
    from .parallel import check_workers, default_workers
    from .reproduce import _surrogate_inputs, optimize_study
    from .robust.mpp import reliability_index

    workers = check_workers(default_workers() if workers is None else workers)
    say = log or (lambda message: None)
    study = StudyDir(doe_dir)
    ctx = _Context(study, settings, robust, workers, say)
    if start is None:
        start = optimize_study(doe_dir, robust.algorithm, settings=settings, workers=workers, figures=False,
                               reused=reused)
    if start.chosen is None:
        raise RlvError(f"{study.path}: the two-condition {robust.algorithm.upper()} optimum met no requirement "
                       "set in real landings; the robust stage needs a verified design to start from")
    beta0 = robust.beta if robust.beta is not None else reliability_index(ctx.target)
    inputs = {**_surrogate_inputs(study), "start": start.chosen.design, "robust": robust.to_dict(),
              "co": settings.co_inputs(), "max_candidates": settings.max_candidates, "target": ctx.target}
    result = study.cached(ROBUST_SUMMARY, RobustStudy, inputs, lambda: _stage(ctx, beta0, start, inputs),
                          reused=reused)
    _figures(ctx, result, start)
    return result


def _figures(ctx: _Context, result: RobustStudy, start: OptimizeStudy) -> dict[str, str]:
    """The stage's figures in DIR (report.robust_figures), the Monte Carlos read back from their
    stores (complete: no landing is run)."""
    from .report import robust_figures

    robust = ctx.robust
    montecarlos = {
        "baseline": (ctx.montecarlo("montecarlo_baseline", design_vector(ctx.cfg), robust.calibration_samples,
                                    robust.calibration_seed, sequential=True), "baseline"),
        "start": (ctx.montecarlo("montecarlo_start", start.chosen.design, robust.calibration_samples,
                                 robust.calibration_seed, sequential=True), result.start.label)}
    if result.robust is not None:
        montecarlos["robust"] = (ctx.montecarlo(f"acceptance_round{result.chosen_round}", result.robust.design,
                                                robust.acceptance_samples, robust.acceptance_seed,
                                                sequential=False), f"robust optimum (round {result.chosen_round})")
    requirements = ctx.cfg.requirements
    return robust_figures(ctx.study.path, result, {
        name: (mc, requirements, f"{label}: {mc.failures} of {mc.samples} landings fail "
               f"(one-sided 95 % bound {100 * mc.p_fail_upper:.2f} %, target {100 * mc.target:g} %)")
        for name, (mc, label) in montecarlos.items()})


def _stage(ctx: _Context, beta0: float, start: OptimizeStudy, inputs: dict) -> RobustStudy:
    began = time.perf_counter()
    robust = ctx.robust
    ctx.say("Monte Carlo of the baseline and of the two-condition optimum")
    base_mc = ctx.montecarlo("montecarlo_baseline", design_vector(ctx.cfg), robust.calibration_samples,
                             robust.calibration_seed, sequential=True)
    start_mc = ctx.montecarlo("montecarlo_start", start.chosen.design, robust.calibration_samples,
                              robust.calibration_seed, sequential=True)
    rounds = _rounds(ctx, beta0, start.chosen.design, start_mc.records, inputs)
    chosen, attempts, accepted = _accept(ctx, rounds)
    robust_summary = attempts[-1] if accepted else None
    base = start.baseline
    return RobustStudy(
        settings=robust.to_dict(), target=ctx.target, beta0=beta0,
        baseline=DesignSummary("baseline", dict(base.design), base_mc.to_dict(), dict(base.geometry),
                               dict(base.landings)),
        start=_summary(f"two-condition {robust.algorithm.upper()} optimum", start.chosen.design, start_mc,
                       start.chosen.to_dict()),
        rounds=rounds, chosen_round=chosen, acceptance=attempts, accepted=accepted, robust=robust_summary,
        wall_time=time.perf_counter() - began)


# --- the comparison of the report ------------------------------------------------------------------

#: Changes against the baseline reported beside the paper's (docs/robust.md): key, what it is.
CHANGES = (("a_max", "cond1", "a_max"), ("f_max", "cond1", "f_max"), ("L_max", None, "l_max"),
           ("e", None, "margin"))


def _value(summary: DesignSummary, condition: str | None, name: str) -> float | None:
    if condition is None:
        value = summary.geometry.get(name)
    else:
        value = (summary.landings.get(condition) or {}).get(name)
    return None if value is None else float(value)


def comparison_rows(result: RobustStudy) -> list[dict[str, Any]]:
    """Baseline, two-condition optimum and robust optimum side by side: the Monte Carlo's P(fail)
    with its interval, bound and modes, the paper's four quantities with their change against
    the baseline, both strokes and the cond2 clearance (real landings)."""
    designs = [result.baseline, result.start] + ([result.robust] if result.robust is not None else [])
    rows = []
    for summary in designs:
        mc = summary.montecarlo
        row = {"label": summary.label, "samples": mc["samples"], "failures": mc["failures"],
               "p_fail": mc["p_fail"], "p_fail_low": mc["p_fail_low"], "p_fail_high": mc["p_fail_high"],
               "p_fail_upper": mc["p_fail_upper"], "meets_target": mc["meets_target"],
               "modes": {k: v for k, v in mc["modes"].items() if v}, "seed": mc["seed"],
               "s_max_cond1": _value(summary, "cond1", "s_max"), "s_max_cond2": _value(summary, "cond2", "s_max"),
               "c_min_cond2": _value(summary, "cond2", "c_min"), "alpha_deg": _value(summary, None, "alpha_deg"),
               "worst_stroke": (mc.get("worst_runs") or {}).get("stroke", {}).get("value")}
        for key, condition, name in CHANGES:
            value, base = _value(summary, condition, name), _value(result.baseline, condition, name)
            row[key] = value
            row[f"{key}_change"] = None if value is None or not base else 100.0 * (value - base) / abs(base)
        rows.append(row)
    return rows
