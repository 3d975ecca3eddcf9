"""Robust design: legs that meet every requirement across the touchdown dispersion (docs/robust.md).

The paper's CO checks a design at two fixed conditions found for its baseline; which landing is
critical depends on the design. This stage finds designs minimising the paper's objectives
[a_max in cond1, L_max] whose probability of failure under ``[dispersion]`` is at most
``requirements.failure_probability_max``, by sequential optimisation and reliability assessment
(SORA, Du and Chen 2004) on top of the study's CO, the design accepted only by real landings:

1. The design index. A design is accepted by a Monte Carlo of ``acceptance_samples`` fresh
   landings whose one-sided 95 % bound meets the target; a design whose true P(fail) is the target
   itself passes that only 5 % of the time. So the rounds design for the smaller P(fail) that passes
   it with probability ``power`` (:func:`rlv_mujoco.robust.stats.design_probability`: 0.098 % for
   4000 landings, power 0.8 and a 0.27 % target), i.e. the reliability index beta = Phi^-1(1 - p_d)
   (3.10), unless ``beta`` is given.
2. Start from the two-condition optimum (the study's verified AMGA design) and its Monte Carlo.
3. Round r: the reliability analysis of the current design: for each requirement its Monte Carlo
   comes near, the most probable failure point on the ball ||u|| <= beta of the dispersion's
   standard normal space (:mod:`rlv_mujoco.robust.mpp`). Each point that breaks its requirement by
   more than ``converged_margin`` of its limit becomes a landing condition (points closer than
   ``merge_distance`` in u share one) with the study's DOE plan landed in it and its own
   surrogates, and one more dynamics subject of the CO (every landing requirement at that
   condition, as cond2's subject has them). The conditions add up over the rounds. When no point
   breaks, the design has converged (step 5).
4. The CO with every condition so far; its front verified by real landings in all of them, as the
   study's is; the chosen design gets a check Monte Carlo (``check_samples``, sequential looks,
   ``check_seed``), whose worst landings the next round's searches start from.
5. A converged design whose check Monte Carlo would itself fail the acceptance rule shows that
   FORM's Phi(-beta) is optimistic for this vehicle (several failure regions, e.g. the four legs'
   symmetric copies of one): beta is raised by the measured factor (:func:`calibrated_beta`) and
   the rounds go on from the same design. Otherwise the rounds stop.
6. After at most ``rounds`` COs (and the analysis of the last design), the last design is accepted
   or refused by ONE Monte Carlo of independent landings (``acceptance_seed``, one look of
   ``acceptance_samples``: the plain rule of docs/robust.md), so no look of the rounds biases the
   verdict.

Files, under DIR/robust/ (each step cached on the digests of its inputs, every Monte Carlo and
DOE in a resumable store): ``montecarlo_baseline_*/``, ``montecarlo_start_*/``, ``round<r>/``
(``mpp.json``, one DOE directory per new condition, ``optimize.json``, ``verification.json``,
``check_*/``), ``round<r>.json``, ``acceptance_*/`` and DIR/robust.json (the summary).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import itertools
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
#: The search's version in its cache key: 2 answers with the worst landing made inside the ball (1
#: kept only where SLSQP ended, and lost a search that stopped just outside it).
MPP_SEARCH = 2
#: The requirements of a most probable failure condition's subject: every landing requirement.
MPP_REQUIREMENTS = ("c_min", "s_max", "a_max", "stable")


@dataclass(frozen=True)
class RobustSettings:
    """Sizes of the robust stage (module docstring). ``rounds``: CO rounds at most; ``beta``: the
    reliability index of the searches (default from ``power`` and the acceptance test, step 1);
    ``converged_margin``: a most probable point breaking its limit by less than this fraction of
    it counts as on the limit (the surrogates' and the verification's resolution);
    ``search_margin``: a requirement is searched when the design's worst Monte Carlo landing comes
    within this fraction of its limit (or breaks it); ``merge_distance``: points nearer than this
    in u share one condition."""

    rounds: int = 4
    beta: float | None = None
    power: float = 0.8
    converged_margin: float = 0.005
    check_samples: int = 4000
    check_seed: int = 1
    compare_samples: int = 2000
    acceptance_samples: int = 4000
    acceptance_seed: int = 3
    mpp_explore: int = 64
    mpp_maxiter: int = 12
    search_margin: float = 0.5
    merge_distance: float = 0.5
    algorithm: str = "amga"

    def __post_init__(self):
        for name in ("rounds", "check_samples", "compare_samples", "acceptance_samples", "mpp_maxiter"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise RlvError(f"robust.{name}: must be a whole number >= 1, got {value!r}")
        if self.beta is not None and not 0.0 < self.beta < 8.0:
            raise RlvError(f"robust.beta: must be in (0, 8), got {self.beta!r}")
        for name in ("power", "converged_margin"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise RlvError(f"robust.{name}: must be in (0, 1), got {getattr(self, name)!r}")
        for name in ("check_seed", "acceptance_seed", "mpp_explore"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise RlvError(f"robust.{name}: must be a whole number >= 0, got {value!r}")
        if self.acceptance_seed == self.check_seed:
            raise RlvError(f"robust.acceptance_seed: must differ from check_seed ({self.check_seed}): the "
                           "acceptance must land what the rounds never saw")
        for name in ("search_margin", "merge_distance"):
            if not getattr(self, name) > 0.0:
                raise RlvError(f"robust.{name}: must be > 0, got {getattr(self, name)!r}")
        if self.algorithm not in ("amga", "nsga2"):
            raise RlvError(f"robust.algorithm: expected amga or nsga2, got {self.algorithm!r}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def round_inputs(self) -> dict:
        """The settings a round's analysis and check depend on (not ``rounds``: raising it goes
        on from the rounds already made; not the acceptance's, which enter through beta)."""
        names = ("converged_margin", "check_samples", "check_seed", "mpp_explore", "mpp_maxiter", "search_margin",
                 "merge_distance", "algorithm")
        return {name: getattr(self, name) for name in names}


ROBUST_FULL = RobustSettings()
ROBUST_QUICK = RobustSettings(rounds=1, check_samples=100, compare_samples=200, acceptance_samples=200, mpp_explore=8,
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
    """One SORA round (DIR/robust/round<r>.json): the index of its searches, the design it started
    from and that design's most probable failure points, the new conditions those that break
    became (none: the design has converged, and the round ends there), every condition of its CO,
    the CO front, the design chosen by real landings (None: no CO, or no candidate met every
    requirement) and its check Monte Carlo."""

    round: int
    beta: float
    start_design: dict[str, float]
    mpps: list[dict]
    conditions: dict[str, dict]
    all_conditions: list[str]
    fit: dict[str, dict]
    front: list[list[float]]
    co_wall_time: float
    candidate: dict | None
    montecarlo: dict | None

    @property
    def converged(self) -> bool:
        return not self.conditions

    @property
    def design(self) -> dict[str, float] | None:
        return None if self.candidate is None else dict(self.candidate["design"])

    @property
    def a_max(self) -> float:
        return float(self.candidate["landings"]["cond1"]["a_max"]) if self.candidate else float("inf")


@dataclass
class RobustStudy(StepResult):
    """The robust stage (DIR/robust.json): its settings, the target, the design probability and
    index of the rounds, the baseline and the two-condition optimum across the dispersion, every
    round, and the final design (that of round ``final_round``; 0: the two-condition optimum) with
    its acceptance Monte Carlo on fresh landings. ``robust``: the final design when that Monte
    Carlo accepted it, else None."""

    settings: dict[str, Any]
    target: float
    design_probability: float
    beta: float
    baseline: DesignSummary
    start: DesignSummary
    rounds: list[RobustRound]
    stop: str
    final_round: int
    final: DesignSummary
    wall_time: float

    @property
    def accepted(self) -> bool:
        return bool(self.final.montecarlo["meets_target"])

    @property
    def robust(self) -> DesignSummary | None:
        return self.final if self.accepted else None

    @property
    def converged(self) -> bool:
        return self.stop == "converged"

    def content(self) -> dict:
        out = super().content()
        out["converged"] = self.converged  # said in the JSON too, for a reader without STOPS
        for name in ("baseline", "start", "final"):
            out[name] = getattr(self, name).to_dict()
        out["rounds"] = [r.to_dict() for r in self.rounds]
        return out

    @classmethod
    def _fields(cls, data: Mapping) -> dict:
        out = super()._fields(data)
        for name in ("baseline", "start", "final"):
            out[name] = DesignSummary.from_dict(data[name])
        out["rounds"] = [RobustRound.from_dict(r) for r in data["rounds"]]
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
    def store_name(prefix: str, design: Mapping[str, float], seed: int) -> str:
        """A Monte Carlo's directory: one per design and seed (a store holds one design's landings
        of one seed; a larger N extends it, a smaller one reads its prefix)."""
        return f"{prefix}_{digest(dict(design))[:8]}_seed{seed}"

    def montecarlo(self, prefix: str, design: Mapping[str, float], samples: int, seed: int,
                   sequential: bool):
        from .robust import planned_looks, run_montecarlo

        looks = planned_looks(samples) if sequential else None
        out_dir = self.root / self.store_name(prefix, design, seed)
        return run_montecarlo(apply_design(self.cfg, design), samples, out_dir=out_dir, seed=seed,
                              workers=self.workers, looks=looks, target=self.target)

    @functools.cached_property
    def study_inputs(self) -> dict:
        """What the study's steps were computed from: a CO of the stage is keyed on these and its
        conditions, a round on these and its own settings, the summary on everything."""
        from .reproduce import _surrogate_inputs

        settings = self.settings
        return {**_surrogate_inputs(self.study), "co": settings.co_inputs(), "max_candidates": settings.max_candidates}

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
              "previous": [p["u"] for p in previous], "explore": ctx.robust.mpp_explore, "search": MPP_SEARCH,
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


def _relative_margin(point: Mapping) -> float:
    return point["margin"] / max(abs(point["limit"]), 1e-12)


def _conditions(r: int, mpps: Sequence[Mapping], merge_distance: float, converged_margin: float) -> dict[str, dict]:
    """Condition tables of the round: one per point that breaks its requirement by more than
    converged_margin of its limit, the points nearer than merge_distance in u grouped (the most
    broken one, relative to its limit, stands for them)."""
    broken = sorted((p for p in mpps if _relative_margin(p) < -converged_margin), key=_relative_margin)
    kept: list[Mapping] = []
    for p in broken:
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
    # named by the condition's digest too: a rerun at another beta finds its points elsewhere
    directory = StudyDir(ctx.root / f"round{r}" / f"{name}_{digest(dict(table))[:8]}")
    ctx.say(f"  round {r}: the DOE of the study's {meta['n_samples']} designs in {name}")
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


def _co_round(ctx: _Context, r: int, conditions: Mapping[str, Mapping], inputs: dict):
    """The CO with cond1, cond2 and ``conditions`` (each with its DOE and surrogates), its front
    verified by real landings in all of them: (fit rows, optimum, verification)."""
    from .optim.landing_problem import CONDITION_REQUIREMENTS

    sets = [ctx.study.surrogates()]
    fit_rows = dict(ctx.study.fit_summary().get("responses") or {})
    stability = {c: s.all_stable for c, s in ctx.study.doe_stability().items()}
    for name, table in conditions.items():
        surrogates, rows, stable = _condition_surrogates(ctx, int(name[1:name.index("_")]), name, table)
        sets.append(surrogates)
        fit_rows.update(rows)
        stability.update(stable)
    cfg = with_overrides(ctx.cfg, {f"conditions.{n}": dict(t) for n, t in conditions.items()})
    requirements = {**CONDITION_REQUIREMENTS, **{n: MPP_REQUIREMENTS for n in conditions}}
    round_inputs = {**inputs, "conditions": digest(dict(conditions)), "fit": digest(fit_rows)}
    optimum = _round_optimum(ctx, r, cfg, sets, stability, requirements, round_inputs)
    verification = _round_verification(ctx, r, cfg, sets, stability, requirements, fit_rows, optimum)
    return fit_rows, optimum, verification


def _run_round(ctx: _Context, r: int, beta: float, design: Mapping[str, float], records: Sequence[Mapping],
               previous: Sequence[Mapping], earlier: Mapping[str, Mapping] | None, inputs: dict) -> RobustRound:
    """Round r (module docstring, steps 3-4) from ``design``, with the conditions of the earlier
    rounds (None: the analysis alone, no CO); it ends after the analysis when the design has
    converged."""
    mpps = _mpps(ctx, r, beta, design, records, previous)
    new = _conditions(r, mpps, ctx.robust.merge_distance, ctx.robust.converged_margin)
    out = RobustRound(round=r, beta=beta, start_design=dict(design), mpps=list(mpps), conditions=new,
                      all_conditions=[], fit={}, front=[], co_wall_time=0.0, candidate=None, montecarlo=None)
    if not new:
        ctx.say(f"  round {r}: no most probable point breaks a requirement: converged")
    if not new or earlier is None:
        return out
    conditions = {**earlier, **new}
    fit_rows, optimum, verification = _co_round(ctx, r, conditions, ctx.study_inputs)
    candidate = verification.chosen_candidate
    out.all_conditions, out.fit, out.front = list(conditions), fit_rows, optimum.F.tolist()
    out.co_wall_time = optimum.wall_time
    if candidate is None:
        ctx.say(f"  round {r}: no candidate of the front met every requirement in real landings")
        return out
    out.candidate = candidate.to_dict()
    ctx.say(f"  round {r}: check Monte Carlo of the chosen design (a_max {out.a_max:.2f} m/s^2)")
    check = ctx.montecarlo(f"round{r}/check", candidate.design, ctx.robust.check_samples,
                           ctx.robust.check_seed, sequential=True)
    out.montecarlo = check.to_dict()
    return out


# --- the stage -------------------------------------------------------------------------------------


def _rounds(ctx: _Context, beta: float, p_design: float, start_design: Mapping[str, float],
            start_mc: Mapping, start_records: Sequence[Mapping]) -> tuple[list[RobustRound], str]:
    """SORA rounds (module docstring, steps 3-5) until a design converges and its check Monte
    Carlo agrees, or ``rounds`` COs and the analysis of the last design; a round whose CO finds no
    verified design ends them too. Returns the rounds and why they stopped (:data:`STOPS`)."""
    rounds: list[RobustRound] = []
    design, check, records, previous, conditions = dict(start_design), dict(start_mc), list(start_records), [], {}
    for r in itertools.count(1):
        last = sum(1 for x in rounds if x.all_conditions) >= ctx.robust.rounds
        ctx.say(f"robust round {r}" + (" (the analysis of the last design)" if last else f" (beta {beta:.3f})"))
        round_inputs = {**ctx.study_inputs, "settings": ctx.robust.round_inputs(), "round": r, "beta": beta,
                        "start": design, "conditions": conditions,
                        "previous": [p["u"] for p in previous], "analysis_only": last, "search": MPP_SEARCH}
        name = f"{ROBUST_DIR}/round{r}.json"
        stored = ctx.study.read(name, RobustRound)
        if stored is not None and stored.inputs == jsonable(round_inputs):
            result = stored
        else:
            result = _run_round(ctx, r, beta, design, records, previous, None if last else conditions,
                                round_inputs)
            result.inputs = jsonable(round_inputs)
            ctx.study.write(name, result)
        rounds.append(result)
        if result.converged:
            raised = calibrated_beta(beta, p_design, check, ctx.target)
            if raised is None:
                return rounds, "converged"
            if last or raised > BETA_MAX:
                return rounds, "check fails"
            ctx.say(f"  round {r}: converged, but its Monte Carlo fails {check['failures']} of "
                    f"{check['samples']} landings: FORM's index is optimistic here; beta {beta:.3f} -> {raised:.3f}")
            beta = raised
            continue
        if last:
            return rounds, "rounds used up"
        if result.design is None:
            return rounds, "no verified design"
        design, check, previous = result.design, result.montecarlo, result.mpps
        conditions = {**conditions, **result.conditions}
        records = _records(ctx, ctx.store_name(f"round{r}/check", design, ctx.robust.check_seed)) or records
    raise AssertionError("unreachable: the rounds end at the analysis after the last CO")


#: Why the rounds stopped (RobustStudy.stop), in the report's words.
STOPS = {
    "converged": "converged: no most probable point on the beta-ball breaks a requirement, and the design's "
                 "own Monte Carlo agrees",
    "check fails": "stopped: the searches find no broken point, yet the design's own Monte Carlo fails it "
                   "(beta at its limit, or no round left): the searches miss failures the Monte Carlo shows",
    "rounds used up": "stopped: every round used, and the last design still breaks a requirement on the "
                      "beta-ball",
    "no verified design": "stopped: the last round's CO found no design that met every requirement in real "
                          "landings; the final design is the previous round's",
}


#: The reliability index does not grow past this (P(fail) 1e-9 by FORM): a design that still
#: fails there has a failure the searches do not find, and the rounds stop.
BETA_MAX = 6.0


def calibrated_beta(beta: float, p_design: float, check: Mapping, target: float) -> float | None:
    """The index a converged design's rounds go on with when its own Monte Carlo (``check``: the
    rounds' seed) says FORM was optimistic (module docstring, step 5), else None.

    The check fails the design when it would fail the acceptance rule itself: its sequential rule
    said "fails", or it has more failures than :func:`~rlv_mujoco.robust.stats.acceptance_count`
    allows in as many landings. FORM's P(fail) Phi(-beta) is then off by the measured factor
    c = p_hat / Phi(-beta) (several failure regions: the four legs' symmetric copies of one, a
    curved limit state); taking c as a property of the vehicle, the index that gives P(fail)
    p_design is Phi^-1(1 - p_design / c), at least 0.1 more."""
    from scipy.stats import norm

    from .robust.stats import acceptance_count

    failures, samples = int(check["failures"]), int(check["samples"])
    allowed = acceptance_count(target, samples) if samples >= 1 else -1
    if check.get("verdict") != "fails" and failures <= max(allowed, 0):
        return None
    p_hat = max(failures, 1) / samples
    return float(max(beta + 0.1, norm.isf(p_design * norm.sf(beta) / p_hat)))


def _final(rounds: Sequence[RobustRound]) -> int:
    """The round whose design is the stage's last (0: the two-condition optimum)."""
    return max((r.round for r in rounds if r.candidate is not None), default=0)


def _records(ctx: _Context, name: str) -> list[dict]:
    """The landings stored in one of the stage's Monte Carlo directories."""
    from .robust import MonteCarloStore

    path = ctx.root / name
    if not (path / "montecarlo.sqlite").is_file():
        return []
    with MonteCarloStore(path) as store:
        return store.results()


def robust_design(doe_dir: str | Path, *, settings: Settings, robust: RobustSettings = ROBUST_FULL,
                  workers: int | None = None, log: Callable[[str], None] | None = None,
                  start: OptimizeStudy | None = None, reused: list | None = None) -> RobustStudy:
    """The robust stage on the study in ``doe_dir`` (module docstring): DIR/robust.json.

    ``start``: the two-condition optimum to start from (default: `rlv optimize DIR`'s, with
    ``robust.algorithm``, computed or reused)."""
    from .parallel import check_workers, default_workers
    from .reproduce import optimize_study

    workers = check_workers(default_workers() if workers is None else workers)
    study = StudyDir(doe_dir)
    ctx = _Context(study, settings, robust, workers, log or (lambda message: None))
    if start is None:
        start = optimize_study(doe_dir, robust.algorithm, settings=settings, workers=workers, figures=False,
                               reused=reused)
    if start.chosen is None:
        raise RlvError(f"{study.path}: the two-condition {robust.algorithm.upper()} optimum met no requirement "
                       "set in real landings; the robust stage needs a verified design to start from")
    beta, p_design = design_index(ctx.target, robust)
    inputs = {**ctx.study_inputs, "start": start.chosen.design, "robust": robust.to_dict(), "target": ctx.target,
              "search": MPP_SEARCH}
    result = study.cached(ROBUST_SUMMARY, RobustStudy, inputs, lambda: _stage(ctx, beta, p_design, start),
                          reused=reused)
    _figures(ctx, result, start)
    return result


def design_index(target: float, robust: RobustSettings) -> tuple[float, float]:
    """(beta, design P(fail)) of the rounds (module docstring, step 1): ``robust.beta`` when given;
    else from the acceptance test's power, or, when ``acceptance_samples`` are too few to show the
    target at all (a quick smoke run), the target itself."""
    from scipy.stats import norm

    from .robust.stats import acceptance_count, design_probability

    if robust.beta is not None:
        return float(robust.beta), float(norm.sf(robust.beta))
    if acceptance_count(target, robust.acceptance_samples) < 0:
        return float(norm.isf(target)), float(target)
    p_design = design_probability(target, robust.acceptance_samples, robust.power)
    return float(norm.isf(p_design)), float(p_design)


def _side_by_side(ctx: _Context, prefix: str, design: Mapping[str, float]):
    """The Monte Carlo of the baseline or the two-condition optimum: ``compare_samples`` on the
    rounds' seed (the final design's acceptance landings stay unseen by the rounds)."""
    return ctx.montecarlo(prefix, design, ctx.robust.compare_samples, ctx.robust.check_seed, sequential=False)


def _acceptance(ctx: _Context, design: Mapping[str, float]):
    return ctx.montecarlo("acceptance", design, ctx.robust.acceptance_samples, ctx.robust.acceptance_seed,
                          sequential=False)


def _figures(ctx: _Context, result: RobustStudy, start: OptimizeStudy) -> dict[str, str]:
    """The stage's figures in DIR (report.robust_figures), the Monte Carlos read back from their
    stores (complete: no landing is run)."""
    from .report import robust_figures

    montecarlos = {
        "baseline": (_side_by_side(ctx, "montecarlo_baseline", design_vector(ctx.cfg)), "baseline"),
        "start": (_side_by_side(ctx, "montecarlo_start", start.chosen.design), result.start.label),
        "robust": (_acceptance(ctx, result.final.design), result.final.label)}
    requirements = ctx.cfg.requirements
    return robust_figures(ctx.study.path, result, {
        name: (mc, requirements, f"{label}: {mc.failures} of {mc.samples} landings fail "
               f"(one-sided 95 % bound {100 * mc.p_fail_upper:.2f} %, target {100 * mc.target:g} %)")
        for name, (mc, label) in montecarlos.items()})


def _stage(ctx: _Context, beta: float, p_design: float, start: OptimizeStudy) -> RobustStudy:
    began = time.perf_counter()
    ctx.say("Monte Carlo of the baseline and of the two-condition optimum")
    base_mc = _side_by_side(ctx, "montecarlo_baseline", design_vector(ctx.cfg))
    start_mc = _side_by_side(ctx, "montecarlo_start", start.chosen.design)
    ctx.say(f"robust rounds design for P(fail) {100 * p_design:.3f} % (beta {beta:.3f}), so that "
            f"{ctx.robust.acceptance_samples} fresh landings accept it with probability {ctx.robust.power:g}")
    rounds, stop = _rounds(ctx, beta, p_design, start.chosen.design, start_mc.to_dict(), start_mc.records)
    ctx.say(STOPS[stop])
    final_round = _final(rounds)
    label = f"{ctx.robust.algorithm.upper()}"
    candidate = rounds[final_round - 1].candidate if final_round else start.chosen.to_dict()
    ctx.say(f"acceptance Monte Carlo of the final design on {ctx.robust.acceptance_samples} fresh landings")
    accepted = _acceptance(ctx, candidate["design"])
    where = f"round {final_round}" if final_round else f"the two-condition {label} optimum, unchanged by the rounds"
    final_label = f"robust optimum ({where})" if accepted.meets_target else f"final design ({where}), refused"
    base = start.baseline
    return RobustStudy(
        settings=ctx.robust.to_dict(), target=ctx.target, design_probability=p_design, beta=beta,
        baseline=DesignSummary("baseline", dict(base.design), base_mc.to_dict(), dict(base.geometry),
                               dict(base.landings)),
        start=_summary(f"two-condition {label} optimum", start.chosen.design, start_mc, start.chosen.to_dict()),
        rounds=rounds, stop=stop, final_round=final_round,
        final=_summary(final_label, candidate["design"], accepted, candidate),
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
    designs = [result.baseline, result.start, result.final]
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
