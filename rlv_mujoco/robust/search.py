"""Robust design by a direct search on real landings over common random numbers (docs/robust.md).

The requirement is P(fail) <= target over ``[dispersion]``. A Monte Carlo estimate of P(fail)
is a step function of the design (a landing fails or not), useless to an optimiser; the landing's
*margin* (:func:`landing_margin`: the smallest relative distance to any requirement's limit,
negative when broken) is smooth in the design for a fixed touchdown. So the search:

1. draws one fixed set of ``landings`` touchdowns from ``seed`` (common random numbers: every
   design is judged on the same touchdowns, so differences between designs are not noise);
2. lands the current design on all of them and keeps the ``tail_set`` touchdowns with the
   smallest margins (the round's tail set: more than the ``tail`` a fit needs, so that a design
   the search moves to finds its own worst among them; ``schedule`` gives the first rounds
   smaller sizes: coarse rounds that move far for few landings, then the fine ones);
3. estimates the design probability's quantile of the margin from a design's ``tail`` worst
   landings in the set (:func:`tail_quantile`:
   a generalised Pareto tail fitted by probability-weighted moments over the tail set's largest
   margin, so the estimate is continuous and reaches below the sample's resolution) and minimises the paper's objectives, a_max in cond1
   and L_max, as ``a_max / a_max_baseline + length_weight * L_max / L_max_baseline``, subject to
   that quantile >= 0, every two-condition requirement, L_max not above the baseline's and, when
   asked, the paper's trade-off (strokes not above the baseline's, c_min down at most a share):
   a rank-based CMA-ES (:mod:`.cmaes`; a design short only of the quantile ranked beside the
   feasible ones by an exact L1 penalty, ``penalty``; a design that cannot be selected is not
   landed on the tail set, ``screen``, :meth:`RobustProblem.evaluate_many`), or COBYLA for
   comparison, in the design space scaled to [0, 1], on real landings of cond1, cond2 and the
   tail set;
4. lands the round's best design on the whole set again, and the next round (a fresh CMA-ES,
   half the step) starts from it with its own tail set; the rounds stop early only when that
   design has settled (its own quantile on the whole set, fitted to ``tail`` landings in every
   round, within ``settle_tolerance`` above 0) and the round improved the objective by less than
   ``restart_gain``. The answer is the best design of the rounds whose own quantile on the whole
   set meets the requirement.

Every landing of the search is memoised in a SQLite file on the design's and the touchdowns'
digest, so an interrupted search replays what it had (COBYLA is deterministic) and loses nothing.
The library prints nothing: pass ``log``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import Bounds, minimize

from ..conditions import named_condition
from ..config import Config, apply_design
from ..errors import RlvError
from ..geometry import geometry
from . import cmaes
from .dispersion import DEFAULT_DURATION, as_conditions, sample_points
from .memo import Lander, LandingMemo
from .tail import TAILS, tail_quantile
from .verdict import REQUIREMENTS, failure_modes

#: The search's version, in every cache key of its results: raise it with any change that moves them.
SEARCH_VERSION = 5
#: The margin given to a landing that tipped, or whose run cannot be trusted: a full failure.
FAILED_MARGIN = -1.0


def landing_margin(record: Mapping[str, Any], requirements) -> float:
    """The landing's smallest relative margin over the requirements (docs/robust.md): for each of
    stroke, clearance, acceleration and tilt, (limit - value) / limit on the safe side, the
    smallest of them; :data:`FAILED_MARGIN` for a tip-over or an untrusted run. Negative exactly
    when the landing fails by a limit."""
    modes = failure_modes(record, requirements)
    if "untrusted" in modes or "tipover" in modes:
        return FAILED_MARGIN
    out = math.inf
    for rule in REQUIREMENTS.values():
        limit = rule.limit_value(requirements)
        out = min(out, rule.margin(float(record[rule.response]), requirements) / max(abs(limit), 1e-12))
    return max(out, FAILED_MARGIN)


#: The searches a round can run: a rank-based CMA-ES (:mod:`.cmaes`, the default) or COBYLA.
METHODS = ("cma", "cobyla")
#: The tier of the fitness CMA-ES ranks a design by (:func:`_fitness`): a design breaking only the
#: tail quantile ranks at this plus its violation when ``search.penalty`` is 0, the rest at twice it.
INFEASIBLE = 10.0

@dataclass(frozen=True)
class SearchSettings:
    """Sizes of the search (module docstring). ``landings``: the common touchdowns; ``tail_set``:
    how many of them each design is judged on (the round's start design's worst); ``tail``: how
    many of a design's worst in that set its tail is fitted to; ``seed``: their seed; ``max_evals``: COBYLA's landing
    batches per round (its restarts included); ``restart_gain``: COBYLA is restarted from its best
    while a restart improves the objective by this much (relative), and the rounds go on while a
    round does (or its design has not settled); ``rounds``: rounds at most; ``rhobeg``/``rhoend``: COBYLA's first and last
    trust radius in the scaled design space; ``length_weight``: the weight of L_max beside a_max;
    ``tail_fit``: the tail of :func:`tail_quantile`; ``settle_tolerance``: the rounds stop when the
    best design's quantile on all the touchdowns is in [0, this] (a relative margin: 1 % is 1.65 mm
    of stroke); ``penalty``: 0 ranks a design that breaks only the quantile
    after every feasible one (tiers, :func:`_fitness`), w > 0 ranks it beside them by its
    objective + w x the quantile's violation (an exact L1 penalty when w is above the
    constraint's Lagrange multiplier: the same optimum, approached from both sides);
    ``schedule``: [tail_set, tail, max_evals] of the first rounds (CMA-ES), the later rounds
    taking ``tail_set``, ``tail`` and ``max_evals``; ``screen``: leave a design that cannot be
    among a generation's selected nor the best feasible unlanded on its tail set (only with
    ``penalty`` > 0: it changes no choice, docs/robust.md)."""

    landings: int = 1000
    tail: int = 40
    tail_set: int = 80
    seed: int = 1
    max_evals: int = 150
    restart_gain: float = 1e-3
    rounds: int = 4
    rhobeg: float = 0.1
    rhoend: float = 2e-3
    length_weight: float = 0.05
    tail_fit: str = "gpd"
    settle_tolerance: float = 0.01
    method: str = "cma"
    sigma: float = 0.25
    popsize: int = 0
    cma_seed: int = 1
    penalty: float = 3.0
    schedule: tuple = ()
    screen: bool = True

    def __post_init__(self):
        try:
            schedule = tuple(tuple(int(v) if not isinstance(v, bool) and float(v) == int(v) else None for v in row)
                             for row in self.schedule)
        except (TypeError, ValueError):
            schedule = None
        if schedule is None or any(len(row) != 3 or None in row for row in schedule):
            raise RlvError(f"robust.schedule: expected rounds of [tail_set, tail, max_evals] whole numbers, "
                           f"got {self.schedule!r}")
        object.__setattr__(self, "schedule", schedule)
        for r, (tail_set, tail, evals) in enumerate(schedule, 1):
            if not (3 <= tail <= tail_set <= self.landings and evals >= 1):
                raise RlvError(f"robust.schedule: round {r} needs 3 <= tail <= tail_set <= landings = "
                               f"{self.landings} and max_evals >= 1, got {[tail_set, tail, evals]}")
        for name in ("landings", "tail", "max_evals", "rounds"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise RlvError(f"robust.{name}: must be a whole number >= 1, got {value!r}")
        if not 3 <= self.tail <= self.landings:
            raise RlvError(f"robust.tail: must be in [3, landings = {self.landings}], got {self.tail}")
        if not self.tail <= self.tail_set <= self.landings:
            raise RlvError(f"robust.tail_set: must be in [tail = {self.tail}, landings = {self.landings}], "
                           f"got {self.tail_set}")
        if not 0.0 < self.rhoend < self.rhobeg <= 0.5:
            raise RlvError(f"robust.rhobeg, rhoend: need 0 < rhoend < rhobeg <= 0.5, got {self.rhobeg}, {self.rhoend}")
        if self.tail_fit not in TAILS:
            raise RlvError(f"robust.tail_fit: expected one of {', '.join(TAILS)}, got {self.tail_fit!r}")
        if not 0.0 <= self.restart_gain < 1.0:
            raise RlvError(f"robust.restart_gain: must be in [0, 1), got {self.restart_gain!r}")
        if not 0.0 < self.settle_tolerance < 1.0:
            raise RlvError(f"robust.settle_tolerance: must be in (0, 1), got {self.settle_tolerance!r}")
        if self.method not in METHODS:
            raise RlvError(f"robust.method: expected one of {', '.join(METHODS)}, got {self.method!r}")
        if not 0.0 < self.sigma <= 1.0:
            raise RlvError(f"robust.sigma: must be in (0, 1], got {self.sigma!r}")
        if isinstance(self.popsize, bool) or not isinstance(self.popsize, int) or self.popsize < 0 \
                or self.popsize == 1:
            raise RlvError(f"robust.popsize: must be 0 (the default 4 + 3 ln n) or a whole number >= 2, "
                           f"got {self.popsize!r}")
        if isinstance(self.penalty, bool) or not isinstance(self.penalty, (int, float)) \
                or not 0.0 <= self.penalty <= 5.0:
            raise RlvError(f"robust.penalty: must be a number in [0, 5], got {self.penalty!r}")
        if not isinstance(self.screen, bool):
            raise RlvError(f"robust.screen: must be true or false, got {self.screen!r}")
        if not 0.0 <= self.length_weight <= 10.0:
            raise RlvError(f"robust.length_weight: must be in [0, 10], got {self.length_weight!r}")

    def sizes(self, round_: int) -> tuple[int, int, int]:
        """(tail_set, tail, max_evals) of round ``round_`` (from 1): the schedule's, else the last sizes."""
        if round_ <= len(self.schedule):
            return self.schedule[round_ - 1]
        return self.tail_set, self.tail, self.max_evals

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["schedule"] = [list(row) for row in self.schedule]
        return out


@dataclass(frozen=True)
class TradeOff:
    """The paper's trade-off held beside the requirements (docs/damper.md): the strokes in cond1
    and cond2 not above the baseline's, and c_min in cond2 down at most ``clearance_drop`` of the
    baseline's (the paper's optimum: 12.41 %)."""

    strokes: bool = False
    clearance_drop: float | None = None


@dataclass
class Evaluation:
    """One design judged by the search: its scaled point, values, objective, constraints (>= 0
    met) and the responses they came from."""

    z: list[float]
    design: dict[str, float]
    objective: float
    constraints: dict[str, float]
    a_max: float
    l_max: float
    quantile: float
    landings: dict[str, dict] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return all(v >= 0.0 for v in self.constraints.values())

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping) -> "Evaluation":
        return cls(**{f.name: data[f.name] for f in dataclasses.fields(cls) if f.name in data})


def _a_max(record: Mapping[str, Any]) -> float:
    return float(record["a_max"]) if record.get("a_max") is not None else math.inf


class RobustProblem:
    """The search's problem on one tail set (module docstring, step 3)."""

    def __init__(self, cfg: Config, lander: Lander, tail_conditions: list[dict], total: int, p: float,
                 baseline: Mapping[str, float], length_weight: float, tradeoff: TradeOff | None = None,
                 tail_fit: str = "gpd", tail: int | None = None, lazy: bool = False):
        self.cfg, self.lander, self.tail_conditions, self.total, self.p = cfg, lander, tail_conditions, total, p
        self.lazy = lazy  # a design breaking a two-condition requirement: its tail set is not landed
        self.tail_fit, self.tail = tail_fit, tail or len(tail_conditions)
        self.names = list(cfg.design_space)
        self.lower = np.array([cfg.design_space[n][0] for n in self.names])
        self.upper = np.array([cfg.design_space[n][1] for n in self.names])
        self.baseline, self.length_weight, self.tradeoff = dict(baseline), length_weight, tradeoff
        self.named = [named_condition(cfg, "cond1"), named_condition(cfg, "cond2")]
        self.history: list[Evaluation] = []
        self._cache: dict[bytes, Evaluation] = {}
        self.screen_gap = math.inf  # the smallest gap of a screening comparison (evaluate_many)

    def design(self, z: np.ndarray) -> dict[str, float]:
        x = self.lower + np.clip(np.asarray(z, float), 0.0, 1.0) * (self.upper - self.lower)
        return {n: float(v) for n, v in zip(self.names, x)}

    def scaled(self, design: Mapping[str, float]) -> np.ndarray:
        x = np.array([float(design[n]) for n in self.names])
        return (x - self.lower) / (self.upper - self.lower)

    def evaluate(self, z: np.ndarray) -> Evaluation:
        return self.evaluate_many([z])[0]

    def evaluate_many(self, points: Sequence[np.ndarray], screen: tuple[int, float] | None = None
                      ) -> list[Evaluation]:
        """Each design's Evaluation (cached by point), as if evaluated one after another, but with
        the landings of every design of ``points`` made together: first the two conditions of those
        whose kinematics hold, then the tail set of those that also hold every two-condition
        requirement (lazy), so that a generation keeps many workers busy.

        ``screen`` = (mu, penalty > 0): a CMA-ES generation ranked by :func:`_fitness`, of which only
        the mu best and the best feasible design matter. A design waiting for its tail set has a
        fitness of at least its objective (the penalty only adds), so the waiting designs' tail
        sets are landed in the order of their objectives, and only while a design's objective is
        below the mu-th best fitness known in the generation or below the best feasible objective
        so far: the others cannot be among the mu best nor the best feasible, and are left
        *screened* (objective known, quantile NaN, ranked at their objective, not cached). The mu
        best, their order and the best feasible design are exactly what landing every tail set
        gives (tests/test_robust_search.py); the comparisons made are in :attr:`screen_gap`."""
        zs = [np.clip(np.asarray(z, float), 0.0, 1.0) for z in points]
        new = list(dict.fromkeys(z.tobytes() for z in zs if z.tobytes() not in self._cache))
        states = {key: self._start(np.frombuffer(key)) for key in new}
        if self.lazy:
            waiting = [k for k in new if states[k]["result"] is None]
            for key, (cond1, cond2) in zip(waiting, self.lander.many([(states[k]["design"], self.named) for k in waiting])):
                self._after_conditions(states[key], cond1, cond2)
            waiting = [k for k in waiting if states[k]["result"] is None]
            if screen is not None:
                self._screened_tails(zs, states, waiting, *screen)
            else:
                self._tails(states, waiting)
        else:
            waiting = [k for k in new if states[k]["result"] is None]
            requests = [(states[k]["design"], self.named + self.tail_conditions) for k in waiting]
            for key, records in zip(waiting, self.lander.many(requests)):
                self._finish(states[key], records[0], records[1], records[2:])
        for key in new:  # in the order asked, as the one-by-one evaluation had them
            result = states[key]["result"]
            if not states[key].get("screened"):
                self._cache[key] = result
            self.history.append(result)
        return [self._cache.get(z.tobytes()) or states[z.tobytes()]["result"] for z in zs]

    def _tails(self, states: dict, keys: list) -> None:
        for key, tail in zip(keys, self.lander.many([(states[k]["design"], self.tail_conditions) for k in keys])):
            self._finish(states[key], states[key]["cond1"], states[key]["cond2"], tail)

    def _screened_tails(self, zs: list, states: dict, waiting: list, mu: int, penalty: float) -> None:
        """The tail sets of ``waiting`` landed as :meth:`evaluate_many` says for ``screen``."""
        def known() -> list[float]:  # the generation's fitness values known exactly, one per point asked
            out = []
            for z in zs:
                key = z.tobytes()
                e = self._cache.get(key) or states[key]["result"]
                if e is not None and not states.get(key, {}).get("screened"):
                    out.append(_fitness(e, penalty))
            return sorted(out)

        def best_feasible() -> float:
            finished = [states[k]["result"] for k in states if states[k]["result"] is not None]
            return min([e.objective for e in self.history + finished if e.feasible], default=math.inf)

        def compared(*gaps: float) -> None:  # a choice of the screening: how far it was from going the other way
            self.screen_gap = min([self.screen_gap] + [abs(g) for g in gaps if math.isfinite(g)])

        pending = sorted(waiting, key=lambda k: (states[k]["objective"], waiting.index(k)))
        while pending:
            values, floor = known(), best_feasible()
            bound = values[mu - 1] if len(values) >= mu else math.inf
            need = [k for k in pending if states[k]["objective"] < bound or states[k]["objective"] < floor]
            for k in pending:
                compared(states[k]["objective"] - bound, states[k]["objective"] - floor)
            if not math.isfinite(bound):  # fewer than mu known: the least objectives first
                need = [k for k in pending if states[k]["objective"] < floor]
                first = max(mu - len(values), 1)
                if first < len(pending):
                    compared(states[pending[first]]["objective"] - states[pending[first - 1]]["objective"])
                need = list(dict.fromkeys(pending[:first] + need))
            if not need:
                break
            self._tails(states, need)
            pending = [k for k in pending if k not in need]
        for key in pending:
            state = states[key]
            constraints = {"valid": 1.0, **state["kinematics"], "tail_quantile": math.nan,
                           **self._condition_constraints(state["cond1"], state["cond2"])}
            state["screened"] = True
            state["result"] = Evaluation(state["z"].tolist(), state["design"], state["objective"], constraints,
                                         _a_max(state["cond1"]), float(state["geo"].l_max), math.nan,
                                         {"cond1": state["cond1"], "cond2": state["cond2"]})

    def _start(self, z: np.ndarray) -> dict:
        """A design's kinematics; its Evaluation already when they rule it out."""
        design, req, base = self.design(z), self.cfg.requirements, self.baseline
        geo = geometry(apply_design(self.cfg, design))
        kinematics = {"alpha": (req.alpha_max_deg - geo.alpha_deg) / req.alpha_max_deg,
                      "e": (geo.margin - req.margin_min) / max(abs(req.margin_min), 1e-3),
                      "L_max": (base["l_max"] - geo.l_max) / base["l_max"]}
        state = {"z": z, "design": design, "geo": geo, "kinematics": kinematics, "result": None}
        if not geo.valid or not all(math.isfinite(v) for v in kinematics.values()):
            constraints = {"valid": -1.0, **{k: (v if math.isfinite(v) else -1.0) for k, v in kinematics.items()}}
            state["result"] = Evaluation(z.tolist(), design, 10.0, constraints, math.inf, geo.l_max, FAILED_MARGIN)
        elif self.lazy and min(kinematics.values()) < 0.0:  # no landing: ranked by the kinematics alone
            state["result"] = Evaluation(z.tolist(), design, 10.0, {"valid": 1.0, **kinematics, "tail_quantile": math.nan},
                                         math.inf, float(geo.l_max), math.nan)
        return state

    def _objective(self, state: dict, a_max: float) -> float:
        base = self.baseline
        return float((a_max / base["a_max"] if math.isfinite(a_max) else 10.0)
                     + self.length_weight * state["geo"].l_max / base["l_max"])

    def _after_conditions(self, state: dict, cond1: Mapping, cond2: Mapping) -> None:
        """The two conditions landed: the Evaluation when they break a requirement (ranked by these
        violations alone, _fitness), else the state waits for its tail set."""
        state["cond1"], state["cond2"] = cond1, cond2
        state["objective"] = self._objective(state, _a_max(cond1))
        conditions = self._condition_constraints(cond1, cond2)
        if min(conditions.values()) < 0.0:
            a_max = _a_max(cond1)
            constraints = {"valid": 1.0, **state["kinematics"], "tail_quantile": math.nan, **conditions}
            state["result"] = Evaluation(state["z"].tolist(), state["design"], self._objective(state, a_max), constraints,
                                         a_max, float(state["geo"].l_max), math.nan, {"cond1": cond1, "cond2": cond2})

    def _finish(self, state: dict, cond1: Mapping, cond2: Mapping, tail: Sequence[Mapping]) -> None:
        margins = np.sort([landing_margin(r, self.cfg.requirements) for r in tail])[:self.tail]  # its own worst
        quantile = tail_quantile(margins, self.total, self.p, self.tail_fit)
        constraints = {"valid": 1.0, **state["kinematics"], "tail_quantile": quantile,
                       **self._condition_constraints(cond1, cond2)}
        a_max = _a_max(cond1)
        state["result"] = Evaluation(state["z"].tolist(), state["design"], self._objective(state, a_max), constraints,
                                     a_max, float(state["geo"].l_max), quantile, {"cond1": cond1, "cond2": cond2})

    def _condition_constraints(self, cond1: Mapping, cond2: Mapping) -> dict[str, float]:
        """Every two-condition requirement (cond1: a_max, s_max, stable; cond2: c_min, s_max, a_max,
        stable) as relative margins, and the trade-off's when held."""
        req, base, out = self.cfg.requirements, self.baseline, {}
        for name, record, keys in (("cond1", cond1, ("acceleration", "stroke")),
                                   ("cond2", cond2, ("clearance", "stroke", "acceleration"))):
            broken = failure_modes(record, req)
            trusted_run = not ({"untrusted", "tipover"} & set(broken))
            for key in keys:
                rule = REQUIREMENTS[key]
                value = rule.margin(float(record[rule.response]), req) / abs(rule.limit_value(req)) \
                    if trusted_run else FAILED_MARGIN
                out[f"{name}.{rule.response}"] = value
            out[f"{name}.stable"] = 1.0 if trusted_run else FAILED_MARGIN
        if self.tradeoff is not None and all(out[f"{c}.stable"] > 0 for c in ("cond1", "cond2")):
            if self.tradeoff.strokes:
                out["cond1.s_max_baseline"] = (base["s_max_cond1"] - float(cond1["s_max"])) / base["s_max_cond1"]
                out["cond2.s_max_baseline"] = (base["s_max_cond2"] - float(cond2["s_max"])) / base["s_max_cond2"]
            if self.tradeoff.clearance_drop is not None:
                floor = (1.0 - self.tradeoff.clearance_drop) * base["c_min_cond2"]
                out["cond2.c_min_baseline"] = (float(cond2["c_min"]) - floor) / base["c_min_cond2"]
        elif self.tradeoff is not None:
            for key in ("cond1.s_max_baseline", "cond2.s_max_baseline", "cond2.c_min_baseline"):
                out[key] = FAILED_MARGIN
        return out

    def best(self) -> Evaluation | None:
        """The feasible evaluation of least objective (ties: the earliest), None without one."""
        feasible = [e for e in self.history if e.feasible]
        return min(feasible, key=lambda e: e.objective) if feasible else None


@dataclass
class SearchRound:
    """One round: the design it started from and that design's margins on the whole set, the
    tail set (indices into the set), the search's best design, its evaluation, its own quantile
    on the whole set, and the landing batches the round's COBYLA asked for."""

    round: int
    start: dict[str, float]
    start_quantile: float
    tail: list[int]
    best: Evaluation | None
    full_quantile: float | None
    full_failures: int | None
    evaluations: int
    message: str
    history: list[list[float]] = field(default_factory=list)  # [objective, a_max, quantile, feasible]
    tie_gap: float = math.inf  # the smallest gap between two values any choice of the round compared

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping) -> "SearchRound":
        values = {f.name: data[f.name] for f in dataclasses.fields(cls) if f.name in data}
        values["best"] = None if data.get("best") is None else Evaluation.from_dict(data["best"])
        return cls(**values)


@dataclass
class SearchResult:
    """The search's rounds, its design (the last round's best meeting the requirement on the
    whole set; None when no round found one), the landings it made and why it stopped."""

    rounds: list[SearchRound]
    design: dict[str, float] | None
    evaluation: Evaluation | None
    landings: int
    stop: str
    tie_gap: float = math.inf  # the smallest over the rounds and the final choice (docs/robust.md)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping) -> "SearchResult":
        values = {f.name: data[f.name] for f in dataclasses.fields(cls) if f.name in data}
        values["rounds"] = [SearchRound.from_dict(r) for r in data["rounds"]]
        values["evaluation"] = None if data.get("evaluation") is None else Evaluation.from_dict(data["evaluation"])
        return cls(**values)


def _gap(values: Sequence[float]) -> float:
    """The smallest gap between two of ``values`` (inf for fewer than two)."""
    v = np.sort(np.asarray([x for x in values if math.isfinite(x)], float))
    return float(np.min(np.diff(v))) if v.size > 1 else math.inf


def _membership_gap(margins: np.ndarray, k: int) -> float:
    """How far the k-th and (k+1)-th smallest margins are apart: the distance within which a
    change could swap a touchdown into or out of the k worst (inf when both are the exact
    :data:`FAILED_MARGIN`, which no small change moves)."""
    if k >= margins.size:
        return math.inf
    m = np.sort(margins)
    if m[k - 1] == m[k] == FAILED_MARGIN:
        return math.inf
    return float(m[k] - m[k - 1])


def search_conditions(cfg: Config, settings: SearchSettings) -> list[dict]:
    """The common touchdowns of the search (module docstring, step 1)."""
    if cfg.dispersion is None:
        raise RlvError("the robust search needs a [dispersion] in the config")
    duration = cfg.condition_space.duration if cfg.condition_space is not None else DEFAULT_DURATION
    points = sample_points(cfg.dispersion, settings.landings, settings.seed)
    return as_conditions(points, duration, [f"search_{i:05d}" for i in range(len(points))])


def robust_search(cfg: Config, start: Mapping[str, float], baseline: Mapping[str, float], p: float, *,
                  land: Callable[[Config, list[dict]], list[dict]], settings: SearchSettings = SearchSettings(),
                  tradeoff: TradeOff | None = None, memo: str | Path | None = None,
                  log: Callable[[str], None] | None = None,
                  progress: Callable[[int, int], None] | None = None,
                  land_many: Callable[[list[tuple[Config, list[dict]]]], list[list[dict]]] | None = None) -> SearchResult:
    """The search (module docstring) from ``start``: ``baseline`` holds the baseline's a_max
    (cond1), l_max, and for ``tradeoff`` s_max_cond1, s_max_cond2 and c_min_cond2; ``p`` is the
    design probability; ``land(cfg, conditions)`` lands one design's batch (e.g.
    :func:`~.montecarlo.land_conditions` on an executor); ``land_many`` several designs' batches as one
    (:func:`~.montecarlo.land_designs`: a CMA-ES generation at once). ``progress(done, total)`` counts the landings
    made, of at most the rounds' budget (each round: the start and its best on every touchdown,
    ``max_evals`` designs on the tail set and the two conditions)."""
    say = log or (lambda message: None)
    conditions = search_conditions(cfg, settings)
    store = LandingMemo(memo)
    planned = (settings.rounds + 1) * settings.landings + sum(
        evals * (tail_set + 2) for tail_set, _, evals in map(settings.sizes, range(1, settings.rounds + 1)))
    lander = Lander(cfg, land, store, progress, planned, land_many)
    rounds: list[SearchRound] = []
    design, result_eval, stop = dict(start), None, "rounds used up"
    previous = None  # the last round's best objective
    try:
        for r in range(1, settings.rounds + 1):
            tail_set, tail_size, evals = settings.sizes(r)
            margins = _margins(lander, cfg, design, conditions)
            order = np.argsort(margins, kind="stable")
            tail = sorted(int(i) for i in order[:tail_set])
            start_q = tail_quantile(margins[order[:settings.tail]], len(conditions), p, settings.tail_fit)
            name = "CMA-ES" if settings.method == "cma" else "COBYLA"
            say(f"  search round {r}: start design's margin quantile {start_q:+.4f} on {len(conditions)} "
                f"touchdowns ({int(np.sum(margins < 0))} fail); {name} on its {tail_set} worst, "
                f"the tail fitted to {tail_size}")
            problem = RobustProblem(cfg, lander, [conditions[i] for i in tail], len(conditions), p, baseline,
                                    settings.length_weight, tradeoff, settings.tail_fit, tail_size,
                                    lazy=settings.method == "cma")
            gap = _membership_gap(margins, tail_set)
            if settings.method == "cma":
                message, cma_gap = _cma(problem, problem.scaled(design), settings, settings.sigma / 2 ** (r - 1), r,
                                        say, evals)
                gap = min(gap, cma_gap)
            else:
                message = _cobyla(problem, problem.scaled(design), settings)
            best = problem.best()
            history = [[e.objective, e.a_max, e.quantile, float(e.feasible)] for e in problem.history]
            if best is None:
                rounds.append(SearchRound(r, dict(design), start_q, tail, None, None, None, len(problem.history),
                                          message, history, gap))
                stop = "no feasible design"
                break
            # the choice of the round's best among its feasible designs
            feasible = sorted(e.objective for e in problem.history if e.feasible)
            if len(feasible) > 1:
                gap = min(gap, feasible[1] - feasible[0])
            full = _margins(lander, cfg, best.design, conditions)
            full_q = tail_quantile(np.sort(full)[:settings.tail], len(conditions), p, settings.tail_fit)
            gap = min(gap, abs(full_q), abs(settings.settle_tolerance - full_q))  # the settling test
            # whether the round still paid (the rounds go on while it does): a comparison too
            gained = previous is None or previous - best.objective >= settings.restart_gain * abs(best.objective)
            if previous is not None:
                gap = min(gap, abs(previous - best.objective - settings.restart_gain * abs(best.objective)))
            rounds.append(SearchRound(r, dict(design), start_q, tail, best, full_q, int(np.sum(full < 0)),
                                      len(problem.history), message, history, gap))
            say(f"  search round {r}: best a_max {best.a_max:.3f} m/s^2, L_max {best.l_max:.4f} m; its quantile "
                f"{best.quantile:+.4f} on the tail set, {full_q:+.4f} on all ({int(np.sum(full < 0))} fail)")
            design = dict(best.design)
            # settled (its own tail agrees with the set's) and the restart no longer pays
            if 0.0 <= full_q <= settings.settle_tolerance and not gained:
                stop = "converged"
                break
            previous = best.objective
    finally:
        store.close()
    # the best design of any round whose own quantile on all the touchdowns met the requirement
    met = [x for x in rounds if x.best is not None and x.full_quantile is not None and x.full_quantile >= 0]
    if met:
        result_eval = min(met, key=lambda x: (x.best.objective, x.round)).best
    tie_gap = min([x.tie_gap for x in rounds] + [_gap([x.best.objective for x in met])])
    return SearchResult(rounds=rounds, design=None if result_eval is None else dict(result_eval.design),
                        evaluation=result_eval, landings=lander.count, stop=stop, tie_gap=tie_gap)


def _margins(lander: Lander, cfg: Config, design: Mapping[str, float], conditions: list[dict]) -> np.ndarray:
    records = lander(design, conditions)
    return np.array([landing_margin(r, cfg.requirements) for r in records])


def _fitness(evaluation: Evaluation, penalty: float = 0.0) -> float:
    """What CMA-ES ranks (:data:`INFEASIBLE`): the objective of a feasible design; for a design
    that meets every constraint but the tail quantile, its objective + ``penalty`` x the
    quantile's violation (beside the feasible ones: an exact L1 penalty), or with ``penalty`` 0
    INFEASIBLE plus the violation (after every feasible one); 2 INFEASIBLE plus the sum of the
    other violations for the rest (whose tail set is not landed: the two-condition requirements,
    the trade-off and the kinematics come first)."""
    if evaluation.feasible:
        return float(evaluation.objective)
    others = sum(max(0.0, -v) for k, v in evaluation.constraints.items() if k != "tail_quantile")
    if others > 0.0:
        return 2 * INFEASIBLE + float(others)
    violation = max(0.0, -float(evaluation.constraints["tail_quantile"]))
    if penalty > 0.0:  # objective (about 1) + penalty (<= 5) x violation: below 2 INFEASIBLE (violation < 3)
        return float(evaluation.objective) + penalty * violation
    return INFEASIBLE + violation


def _tier_distance(evaluation: Evaluation) -> float:
    """How far the design's constraint values are from moving it to another tier of
    :func:`_fitness`: for a feasible design its least constraint; for one failing only the
    quantile, the least of the others and the quantile's violation; for the rest, the largest
    violation among the others (all of them must vanish to leave the tier)."""
    values = {k: v for k, v in evaluation.constraints.items() if math.isfinite(v)}
    others = [v for k, v in values.items() if k != "tail_quantile"]
    if any(v < 0.0 for v in others):
        return max(-v for v in others if v < 0.0)
    tail = values.get("tail_quantile")
    return min(others + ([abs(tail)] if tail is not None else []), default=math.inf)


def _cma(problem: RobustProblem, z0: np.ndarray, settings: SearchSettings, sigma: float, round_: int,
         say: Callable[[str], None], max_evals: int) -> tuple[str, float]:
    """The rank-based CMA-ES (:mod:`.cmaes`) from ``z0`` with step ``sigma`` in the scaled design
    space, within ``max_evals`` designs (whole generations), its generator seeded by ``cma_seed``
    and the round. Returns its message and the smallest gap between two fitness values it ranked."""
    first = problem.evaluate(z0)  # the start, judged like every other design (it may be the best)
    # how far a design's constraints are from changing its tier (_fitness): a value moved by less
    # cannot change its rank through its tier; the start counts only when it can be chosen
    tiers = [_tier_distance(first)] if first.feasible else []

    popsize = settings.popsize or cmaes.default_popsize(len(z0))
    screen = (popsize // 2, settings.penalty) if settings.screen and settings.penalty > 0 and problem.lazy else None

    def fitness(points: np.ndarray) -> list[float]:
        evaluations = problem.evaluate_many(list(points), screen)  # a generation's landings as one batch
        tiers.extend(_tier_distance(e) for e in evaluations)
        return [_fitness(e, settings.penalty) for e in evaluations]

    def progress(generation: int, best: float, step: float) -> None:
        if generation % 5 == 0:
            found = problem.best()
            say(f"    generation {generation}: step {step:.3g}; best feasible a_max "
                + (f"{found.a_max:.3f} m/s^2, L_max {found.l_max:.4f} m" if found else "none yet"))

    result = cmaes.minimize(fitness, z0, sigma, max_evals=max(max_evals - 1, 0),
                            seed=settings.cma_seed * 1000 + round_, popsize=popsize, callback=progress)
    return (f"CMA-ES: {result.generations} generations of {popsize}, sigma {sigma:g}",
            min([result.tie_gap, problem.screen_gap] + [2.0 * d for d in tiers]))


def _cobyla(problem: RobustProblem, z0: np.ndarray, settings: SearchSettings) -> str:
    """COBYLA from ``z0``, restarted from the best feasible design with half the first trust
    radius while a restart still improves the objective by ``restart_gain`` (relative), within
    ``max_evals`` landing batches in all. A single COBYLA run on this kinked constraint (a sort of
    the margins) stops wherever its trust region shrinks first, and where that is moves with a
    1e-9 change of the inputs; restarting until it stops improving carries runs that start a hair
    apart to the same optimum."""
    names = list(problem.evaluate(z0).constraints)

    def constraint(z):
        values = problem.evaluate(z).constraints
        return np.array([values.get(n, FAILED_MARGIN) for n in names])

    start, rhobeg, messages, previous = np.clip(z0, 0.0, 1.0), settings.rhobeg, [], math.inf
    while True:
        budget = settings.max_evals - len(problem.history)
        if budget < 2 * len(start) + 2:
            messages.append("landing batches used up")
            break
        result = minimize(lambda z: problem.evaluate(z).objective, start, method="COBYLA",
                          bounds=Bounds(np.zeros(len(start)), np.ones(len(start))),
                          constraints=[{"type": "ineq", "fun": constraint}],
                          options={"rhobeg": rhobeg, "tol": settings.rhoend, "maxiter": budget})
        messages.append(str(result.message))
        best = problem.best()
        if best is None or previous - best.objective < settings.restart_gain * abs(best.objective):
            break
        previous, start, rhobeg = best.objective, np.asarray(best.z), max(rhobeg / 2, 2 * settings.rhoend)
    return f"{len(messages)} COBYLA run(s): " + "; ".join(dict.fromkeys(messages))
