"""The landing-leg collaborative optimisation (docs/method.md, sections 5 and 8).

Z is every design variable of ``[design_space]`` scaled to [0, 1] (the CO works on physical
bounds, and measures discrepancies in units of each range, which is the same thing). Three
subjects:

1. kinematics: a local copy of the hard-point variables (``a_*``, ``b_*``, ``c_*``), with
   alpha <= alpha_max_deg, e >= margin_min and a valid deploy topology, on the exact geometry
   (:func:`rlv_mujoco.geometry.geometry_batch`: the kinematics whose single row is
   :func:`rlv_mujoco.geometry.geometry`, rounded as the reference fronts were, CO_ROUNDING);
2. dynamics in cond1: a local copy of all variables, a_max <= accel_max and s_max <= stroke_max
   on the surrogates;
3. dynamics in cond2: c_min >= clearance_min, s_max <= stroke_max, a_max <= accel_max on the
   surrogates.

"stable" (no tip-over): when every DOE landing was stable in a condition it cannot be learnt
(a constant) and is dropped from that subject with a note; otherwise the subject also asks for
tilt_max_deg <= tipping_limit_deg on a surrogate of tilt_max_deg.

Objectives: a_max in cond1 (surrogate at Z) and L_max (exact geometry at Z), optionally -c_min in
cond2. Constraints are normalised by their requirement (a_max / accel_max - 1, ...) so that the
feasibility-first rules of ASA and of the GA weigh them alike.

:func:`verify_candidates` is section 6: the Pareto points in order of distance to the ideal
point (normalised objectives), each simulated for real until one meets every requirement.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any
from dataclasses import dataclass, field

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.problem import Problem
from pymoo.indicators.igd import IGD
from pymoo.optimize import minimize as pymoo_minimize
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
from scipy.optimize import minimize

from ..config import Config, apply_design
from ..errors import RlvError
from ..geometry import geometry, geometry_batch, is_hard_point
from ..landing import simulate
from ..progress import Progress, no_progress
from ..responses import KINEMATIC_RESPONSES, check, response
from .amga import AMGA
from .co import CollaborativeOptimization, CoResult, Subject

__all__ = [
    "LandingProblem",
    "build_landing_problem",
    "make_algorithm",
    "solve_all_at_once",
    "front_igd",
    "ideal_point_order",
    "requirement_checks",
    "Check",
    "Candidate",
    "CandidateSearch",
    "verify_candidates",
    "nearest_consistent",
]

#: The rounding of the exact geometry in the optimiser (rlv_mujoco.geometry, ROUNDINGS): the
#: one the reference fronts were computed with.
CO_ROUNDING = "co"
#: The requirements of each critical condition (docs/method.md section 5), in the order of its
#: subject's constraints; limits and senses come from the response registry.
CONDITION_REQUIREMENTS = {"cond1": ("a_max", "s_max", "stable"),
                          "cond2": ("c_min", "s_max", "a_max", "stable")}
#: The requirements of a further landing condition (a robust design's most probable failure
#: conditions): every landing requirement, as cond2 has them.
ALL_LANDING_REQUIREMENTS = ("c_min", "s_max", "a_max", "stable")


def required_responses(conditions: Mapping[str, Sequence[str]] = CONDITION_REQUIREMENTS) -> tuple[str, ...]:
    """The surrogates a landing problem over ``conditions`` needs (besides optional tilt models)."""
    return tuple(f"{condition}.{name}" for condition, names in conditions.items()
                 for name in names if response(name).surrogate)


#: Responses the paper's landing problem needs from the surrogates.
REQUIRED_RESPONSES = required_responses()


# --- the problem ------------------------------------------------------------------------------------


class _Kinematics:
    """Subject 1 constraints on the hard points (vectorised): alpha, margin, topology."""

    def __init__(self, cfg: Config, names: Sequence[str]):
        self.cfg, self.names = cfg, list(names)

    def __call__(self, X):
        geo = geometry_batch(self.cfg, self.names, X, CO_ROUNDING)
        req = self.cfg.requirements
        # Invalid rows: alpha and margin undefined; count them violated by the topology gap.
        bad = 1.0 + np.maximum(geo["topology"], 0.0) * 10.0
        alpha = np.where(geo["valid"], geo["alpha_deg"] / req.alpha_max_deg - 1.0, bad)
        margin = np.where(geo["valid"], 1.0 - geo["margin"] / req.margin_min, bad)
        return np.column_stack([alpha, margin, geo["topology"]])

    def labels(self) -> list[tuple[str, float | None]]:
        req = self.cfg.requirements
        return [("alpha_deg", req.alpha_max_deg), ("margin", req.margin_min), ("topology", None)]


class _SurrogateConstraints:
    """Subject constraints on surrogates (vectorised): ``(name, limit, sense)`` rows, normalised
    as value / limit - 1 for an upper limit and 1 - value / limit for a lower one."""

    def __init__(self, predict: Callable, rows: Sequence[tuple[str, float, str]]):
        self.predict, self.rows = predict, list(rows)

    def __call__(self, X):
        X = np.atleast_2d(X)
        columns = []
        for name, limit, sense in self.rows:
            value = self.predict(name, X)
            columns.append(value / limit - 1.0 if sense == "max" else 1.0 - value / limit)
        return np.column_stack(columns)

    def labels(self) -> list[tuple[str, float | None]]:
        return [(name, limit) for name, limit, _sense in self.rows]


class _Predictor:
    """``predict(name, X) -> (n,)`` from a SurrogateSet, one response at a time (cheaper than the
    whole set); an object rather than a closure, so that subjects pickle for worker processes."""

    def __init__(self, surrogates):
        self.models = getattr(surrogates, "surrogates_", None)
        self.surrogates = surrogates if self.models is None else None

    def __call__(self, name: str, X) -> np.ndarray:
        X = np.atleast_2d(X)
        if self.models is not None:
            return np.asarray(self.models[name].predict(X), float)
        return np.asarray(self.surrogates.predict(X)[name], float)


def _predictor(surrogates) -> Callable:
    return _Predictor(surrogates)


@dataclass
class LandingProblem:
    """The landing CO and what it was built from.

    ``co``: the :class:`CollaborativeOptimization`; ``names``: design variables (Z order);
    ``objective_names``; ``notes``: modelling decisions worth reporting (e.g. "stable" dropped).
    """

    cfg: Config
    names: list[str]
    bounds: np.ndarray
    co: CollaborativeOptimization
    objective_names: list[str]
    predict: Callable
    notes: list[str] = field(default_factory=list)
    conditions: dict[str, tuple[str, ...]] = field(default_factory=lambda: dict(CONDITION_REQUIREMENTS))

    def objectives(self, Z) -> np.ndarray:
        """The system objectives at each row of Z (physical), vectorised: (n, n_obj)."""
        Z = np.atleast_2d(np.asarray(Z, float))
        out = []
        for name in self.objective_names:
            if name == "a_max":
                out.append(self.predict("cond1.a_max", Z))
            elif name == "l_max":
                out.append(geometry_batch(self.cfg, self.names, Z, CO_ROUNDING)["l_max"])
            else:  # "-c_min"
                out.append(-self.predict("cond2.c_min", Z))
        return np.column_stack(out)

    def constraint_labels(self) -> list[tuple[str, float | None]]:
        """(response, limit) of each column of :meth:`all_constraints` (limit None: topology)."""
        labels = []
        for subject in self.co.subjects:
            for g in subject.constraints:
                labels += g.labels() if hasattr(g, "labels") else [(subject.name, None)]
        return labels

    def all_constraints(self, Z) -> np.ndarray:
        """Every subject's constraints on Z directly (physical, (n, n_z)): the all-at-once form."""
        Z = np.atleast_2d(np.asarray(Z, float))
        return np.hstack([g(Z[:, list(s.variables)]) for s in self.co.subjects for g in s.constraints])


class _Objective:
    """The k-th system objective at one target z (CO calls objectives one point at a time)."""

    def __init__(self, problem: LandingProblem, k: int):
        self.problem, self.k = problem, k

    def __call__(self, z):
        return float(self.problem.objectives(np.asarray(z, float)[None, :])[0, self.k])


def _checked_inputs(cfg: Config, surrogates, conditions: Mapping[str, Sequence[str]] | None
                    ) -> tuple[list[str], set[str], dict[str, tuple[str, ...]]]:
    """The design variables in the surrogates' input order, the responses they model and the
    subjects' conditions; an RlvError if the surrogates do not fit the config."""
    # Z's columns in the surrogates' input order (a config rebuilt from stored JSON may list
    # [design_space] in another order than the DOE did)
    names = list(getattr(surrogates, "input_names", None) or cfg.design_space)
    if not names:
        raise RlvError("design_space: no design variables to optimise")
    if set(names) != set(cfg.design_space):
        raise RlvError(f"surrogates: inputs {names} are not the design variables "
                       f"{list(cfg.design_space)} of the config")
    available = set(getattr(surrogates, "response_names", None) or surrogates.predict(
        np.array([[np.mean(cfg.design_space[n]) for n in names]])).keys())
    conditions = {c: tuple(required) for c, required in (conditions or CONDITION_REQUIREMENTS).items()}
    missing = [r for r in required_responses(conditions) if r not in available]
    if missing:
        raise RlvError(f"surrogates: missing response(s) {', '.join(missing)}")
    return names, available, conditions


def build_landing_problem(cfg: Config, surrogates, *, stable: Mapping[str, bool] | None = None,
                          third_objective: bool = False, epsilon: float = 1e-4,
                          max_evals: int = 250, polish_evals: int = 60,
                          cache_resolution: float = 1e-9, seed: int = 0, workers: int = 1,
                          conditions: Mapping[str, Sequence[str]] | None = None) -> LandingProblem:
    """The landing CO of docs/method.md section 5 on ``surrogates`` (a SurrogateSet with
    ``cond1.a_max``, ``cond1.s_max``, ``cond2.a_max``, ``cond2.s_max``, ``cond2.c_min``).

    ``conditions``: the dynamics subjects, condition -> the requirements checked in it (default
    :data:`CONDITION_REQUIREMENTS`, the paper's cond1 and cond2); a robust design adds its most
    probable failure conditions here, each one more subject (docs/robust.md).

    ``stable``: per condition, whether every DOE landing was stable; a condition that was not
    always stable needs a ``<cond>.tilt_max_deg`` surrogate, constrained to the tipping limit.
    ``max_evals``/``polish_evals``: ASA budget of each subject solve. ``workers``: processes
    sharing out each batch's subject solves (the result does not depend on it: every solve is
    seeded from its target); close the pool with ``problem.co.close()`` (or ``with problem.co:``).
    """
    names, available, conditions = _checked_inputs(cfg, surrogates, conditions)
    bounds = np.array([cfg.design_space[n] for n in names], float)
    predict = _predictor(surrogates)
    req = cfg.requirements
    notes = []
    stable = dict(stable or {})

    def stability_rows(condition: str) -> list[tuple[str, float, str]]:
        if stable.get(condition, False):
            notes.append(f"every DOE landing in {condition} was stable: 'stable' is dropped from "
                         f"the {condition} subject (a constant cannot be learnt)")
            return []
        tilt = response("tilt_max_deg")
        name = f"{condition}.{tilt.name}"
        if name not in available:
            notes.append(f"{condition}: some DOE landings were unstable; they were left out of the "
                         "surrogates (another regime) and stability is checked by the real "
                         "landings of the verification only")
            return []
        notes.append(f"{condition}: stability as {name} <= {tilt.requirement} on a surrogate")
        return [(name, tilt.limit(req), tilt.sense)]

    def requirement_rows(condition: str) -> list[tuple[str, float, str]]:
        rows = []
        for name in conditions[condition]:
            entry = response(name)
            if entry.sense == "true":  # a flag: learnt through the tilt, if at all
                rows += stability_rows(condition)
            else:
                rows.append((f"{condition}.{name}", entry.limit(req), entry.sense))
        return rows

    hard = [i for i, n in enumerate(names) if is_hard_point(n)]
    subjects = []
    common = dict(vectorized=True, max_evals=max_evals, polish_evals=polish_evals)
    if hard:
        subjects.append(Subject("kinematics", hard, [_Kinematics(cfg, [names[i] for i in hard])],
                                **common))
    everything = list(range(len(names)))
    for condition in conditions:
        subjects.append(Subject(f"dynamics_{condition}", everything,
                                [_SurrogateConstraints(predict, requirement_rows(condition))], **common))

    objective_names = ["a_max", "l_max"] + (["-c_min"] if third_objective else [])
    problem = LandingProblem(cfg=cfg, names=names, bounds=bounds, co=None,  # type: ignore[arg-type]
                             objective_names=objective_names, predict=predict, notes=notes,
                             conditions=conditions)
    objectives = [_Objective(problem, k) for k in range(len(objective_names))]
    problem.co = CollaborativeOptimization(subjects, objectives, bounds, epsilon=epsilon,
                                           cache_resolution=cache_resolution, seed=seed,
                                           n_workers=workers, executor="process")
    return problem


def make_algorithm(name: str, pop_size: int = 40):
    """AMGA (the paper's choice) or pymoo's NSGA-II, sized for the landing problem."""
    if name == "amga":
        return AMGA(archive_size=pop_size, initial_pop_size=pop_size)
    if name == "nsga2":
        return NSGA2(pop_size=pop_size)
    raise ValueError(f"algorithm: expected 'amga' or 'nsga2', got {name!r}")


def solve_co(problem: LandingProblem, algorithm: str = "amga", n_eval: int = 1200,
             pop_size: int = 40, seed: int = 1, progress: Progress | None = None) -> CoResult:
    """The CO front: the system GA alone (no SLSQP polish: it is single-objective only).
    ``progress(done, total)`` follows the system evaluations."""
    return problem.co.solve(make_algorithm(algorithm, pop_size), ("n_eval", int(n_eval)), seed=seed,
                            polish=False, progress=progress)


class _AllAtOnce(Problem):
    """pymoo Problem: objectives and every constraint directly on scaled Z, vectorised."""

    def __init__(self, problem: LandingProblem):
        self.problem = problem
        self.lower, self.span = problem.bounds[:, 0], problem.bounds[:, 1] - problem.bounds[:, 0]
        n_constr = problem.all_constraints(self.lower + 0.5 * self.span).shape[1]
        super().__init__(n_var=len(problem.names), n_obj=len(problem.objective_names),
                         n_ieq_constr=n_constr, xl=0.0, xu=1.0)

    def _evaluate(self, x, out, *args, **kwargs):
        Z = self.lower + x * self.span
        out["F"] = self.problem.objectives(Z)
        out["G"] = self.problem.all_constraints(Z)


def solve_all_at_once(problem: LandingProblem, n_eval: int = 6000, pop_size: int = 60,
                      seed: int = 1) -> dict[str, np.ndarray]:
    """NSGA-II directly on the objectives and all constraints (the check of section 4).

    Returns ``Z`` (physical) and ``F`` of the feasible non-dominated set, and ``wall_time``.
    """
    start = time.perf_counter()
    result = pymoo_minimize(_AllAtOnce(problem), NSGA2(pop_size=pop_size), ("n_eval", int(n_eval)),
                      seed=seed)
    if result.X is None:
        Z, F = np.zeros((0, len(problem.names))), np.zeros((0, len(problem.objective_names)))
    else:
        U = np.atleast_2d(result.X)
        Z = problem.bounds[:, 0] + U * (problem.bounds[:, 1] - problem.bounds[:, 0])
        F = np.atleast_2d(result.F)
    return {"Z": Z, "F": F, "wall_time": time.perf_counter() - start}


def nondominated(F) -> np.ndarray:
    """Indices of the non-dominated rows of F (minimisation)."""
    F = np.atleast_2d(np.asarray(F, float))
    if F.shape[0] == 0:
        return np.zeros(0, int)
    return np.asarray(NonDominatedSorting().do(F, only_non_dominated_front=True), int)


def front_igd(front, reference) -> float:
    """IGD of ``front`` against ``reference``, both normalised by the reference's range
    (pymoo.indicators.igd.IGD); NaN if either is empty."""
    front, reference = np.asarray(front, float), np.asarray(reference, float)
    if front.size == 0 or reference.size == 0:
        return math.nan
    front, reference = np.atleast_2d(front), np.atleast_2d(reference)
    lo, hi = reference.min(axis=0), reference.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    return float(IGD((reference - lo) / span)((front - lo) / span))


# --- verification (docs/method.md section 8) -----------------------------------------------------------


def ideal_point_order(F) -> np.ndarray:
    """Row indices of F by Euclidean distance to the ideal point, objectives normalised to
    [0, 1] over F (the default choice of docs/method.md section 8 first)."""
    F = np.atleast_2d(np.asarray(F, float))
    lo, hi = F.min(axis=0), F.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    distance = np.linalg.norm((F - lo) / span, axis=1)
    return np.argsort(distance, kind="stable")


@dataclass
class Check:
    """One requirement on a real result: the value, its limit, whether it is met."""

    value: object
    limit: object
    ok: bool


def requirement_checks(cfg: Config, geometry: Mapping, landings: Mapping[str, Mapping],
                       conditions: Mapping[str, Sequence[str]] | None = None) -> dict[str, Check]:
    """Every requirement of docs/method.md section 5 on real results: name -> :class:`Check`.

    ``geometry``: the kinematics result (dict with alpha_deg, margin, valid); ``landings``:
    ``{"cond1": {...}, "cond2": {...}}`` landing results (a_max, s_max, c_min, stable);
    ``conditions``: condition -> its requirements (default :data:`CONDITION_REQUIREMENTS`).
    """
    req = cfg.requirements
    checks = {r.name: Check(**check(r.name, geometry[r.name], req)) for r in KINEMATIC_RESPONSES}
    for condition, names in (conditions or CONDITION_REQUIREMENTS).items():
        for name in names:
            checks[f"{condition}.{name}"] = Check(**check(name, _value(landings[condition], name), req))
    return checks


def _value(landing: Mapping, name: str) -> Any:
    """A landing's value of one requirement. "stable" is met only by a landing that settled on
    its pads: a landing still moving when its extension ran out ("unsettled") has not shown that
    it stays up, so it does not pass (docs/landing_verdict.md)."""
    if name == "stable" and landing.get("outcome", "settled") != "settled":
        return False
    return landing[name]


@dataclass
class Candidate:
    """One Pareto point simulated for real: its index in the set, the design simulated (the CO
    ``target`` itself, or the consistent design ``repair`` made of it, then ``repaired`` says
    whether that succeeded), the exact geometry, the landings (``to_dict`` without the
    trajectory), the requirement checks, ``ok`` and the names of the ``failed`` checks. The
    study adds the surrogates' predictions at the design, the objectives at the target
    (``F_target``) and at the design (``F``), and how far the design ``moved`` (scaled)."""

    index: int
    design: dict[str, float]
    geometry: dict
    landings: dict[str, dict]
    target: dict[str, float]
    repaired: bool | None
    checks: dict[str, Check]
    ok: bool
    failed: list[str]
    predicted: dict[str, float] = field(default_factory=dict)
    F_target: list[float] | None = None
    F: list[float] | None = None
    moved: float | None = None

    def to_dict(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["checks"] = {k: dataclasses.asdict(c) for k, c in self.checks.items()}
        return out

    @classmethod
    def from_dict(cls, data: Mapping) -> "Candidate":
        values = {f.name: data[f.name] for f in dataclasses.fields(cls) if f.name in data}
        values["checks"] = {k: Check(**c) for k, c in data["checks"].items()}
        return cls(**values)


@dataclass
class CandidateSearch:
    """The outcome of :func:`verify_candidates`: ``chosen``, the index into the Pareto set of
    the first candidate meeting every requirement for real (None if none did), and every
    candidate ``tried``, in order."""

    chosen: int | None
    tried: list[Candidate]


def _default_simulator(cfg: Config, condition: str) -> dict:
    result = simulate(cfg, condition, record=False).to_dict()
    result.pop("trajectory", None)
    return result


def evaluate_design(cfg: Config, design: Mapping[str, float], simulator: Callable | None = None,
                    conditions: Sequence[str] = ("cond1", "cond2")) -> dict:
    """Exact geometry and a real landing per condition for one design: {design, geometry,
    landings}; ``simulator(cfg, condition) -> dict`` (default :func:`rlv_mujoco.simulate`)."""
    if isinstance(conditions, str):  # a name is a sequence of letters: say so, do not land "c", "o"...
        raise TypeError(f"conditions: expected a sequence of condition names, got the string {conditions!r}")
    simulator = simulator or _default_simulator
    designed = apply_design(cfg, {k: float(v) for k, v in design.items()})
    geo = geometry(designed).to_dict()
    geo.pop("points", None)
    landings = {}
    if geo["valid"]:
        for condition in conditions:
            landings[condition] = dict(simulator(designed, condition))
    return {"design": {k: float(v) for k, v in design.items()}, "geometry": geo, "landings": landings}


def verify_candidates(cfg: Config, names: Sequence[str], Z, F, *, simulator: Callable | None = None,
                      max_candidates: int = 8, repair: Callable | None = None,
                      conditions: Mapping[str, Sequence[str]] | None = None,
                      progress: Progress | None = None) -> CandidateSearch:
    """Simulate Pareto points for real, nearest the ideal point first, until one meets every
    requirement (docs/method.md section 8). ``simulator(cfg, condition) -> dict`` with a_max,
    f_max, s_max, c_min, stable (default: the MuJoCo landing). ``repair(z) -> (design, ok)``
    (e.g. :func:`nearest_consistent`) turns a CO target into the design that is simulated;
    the record keeps both (``target``, ``design``). ``conditions``: condition -> requirements
    landed and checked (default :data:`CONDITION_REQUIREMENTS`). ``progress(done, total)`` counts
    the candidates landed, of at most ``max_candidates``."""
    conditions = dict(conditions or CONDITION_REQUIREMENTS)
    Z = np.atleast_2d(np.asarray(Z, float))
    if Z.shape[0] == 0:
        raise RlvError("verification: the Pareto set is empty (no feasible design found)")
    tried = []
    order = ideal_point_order(F)[:max_candidates]
    progress = progress or no_progress
    progress(0, len(order))
    for index in order:
        design, repaired = Z[index], None
        if repair is not None:
            design, repaired = repair(Z[index])
        record = evaluate_design(cfg, dict(zip(names, design)), simulator, tuple(conditions))
        if record["geometry"]["valid"]:
            checks = requirement_checks(cfg, record["geometry"], record["landings"], conditions)
        else:
            checks = {"valid": Check(value=False, limit=True, ok=False)}
        failed = [k for k, c in checks.items() if not c.ok]
        tried.append(Candidate(index=int(index), **record,
                               target={n: float(v) for n, v in zip(names, Z[index])},
                               repaired=repaired, checks=checks, ok=not failed, failed=failed))
        progress(len(tried), len(order))
        if not failed:
            return CandidateSearch(chosen=int(index), tried=tried)
    return CandidateSearch(chosen=None, tried=tried)


def nearest_consistent(problem: LandingProblem, z, margins: Mapping[str, float] | None = None,
                       maxiter: int = 200) -> tuple[np.ndarray, bool]:
    """The design nearest the system target z (scaled distance) that meets every subject's
    constraints at once, each backed off by ``margins`` (response -> absolute margin, e.g.
    twice a surrogate's test RMSE, or 0.01 for alpha_deg in degrees); SLSQP from z.

    A relaxed CO target is only within sqrt(epsilon) of consistency, and its front lies on the
    constraint boundaries, so the raw target breaks them by a hair (alpha 18.13 deg against 18);
    this is the consistent design a CO result stands for. Returns (design, success).
    """
    lower, span = problem.bounds[:, 0], problem.bounds[:, 1] - problem.bounds[:, 0]
    u0 = np.clip((np.asarray(z, float) - lower) / span, 0.0, 1.0)
    margins = dict(margins or {})
    back_off = np.array([margins.get(name, 0.0) / limit if limit else 0.0
                         for name, limit in problem.constraint_labels()])

    def slack(u):  # >= 0 where every constraint holds with its margin
        values = problem.all_constraints((lower + np.clip(u, 0.0, 1.0) * span)[None, :])[0]
        return -(np.nan_to_num(values, nan=1e3) + back_off)

    if np.all(slack(u0) >= 0.0):
        return lower + u0 * span, True
    result = minimize(lambda u: float(np.sum((u - u0) ** 2)), u0, jac=lambda u: 2.0 * (u - u0),
                      method="SLSQP", bounds=[(0.0, 1.0)] * u0.size,
                      constraints=[{"type": "ineq", "fun": slack}],
                      options={"maxiter": int(maxiter), "ftol": 1e-14})
    u = np.clip(result.x, 0.0, 1.0)
    return lower + u * span, bool(np.all(slack(u) >= -1e-9))

