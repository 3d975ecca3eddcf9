"""The worst-case search: the touchdown inside ``[condition_space]`` that breaks each requirement
most (least margin), on real landings of one design.

The search (docs/robust.md) runs, per requirement (stroke, clearance, acceleration, tilt):

1. candidates: every corner of the box (a heading that spans a full turn takes two opposite
   directions as its "corners") and, given a Monte Carlo store, its worst landings for that
   requirement, folded into the box by the vehicle's symmetry (four legs 90 deg apart; and the
   mirror through the middle of two legs when the legs lie in their planes);
2. scipy's ``differential_evolution`` over the box's varied dimensions, its first population
   the best candidates, each generation landed as one batch on the worker processes
   (``vectorized``), no gradient polish (a landing's responses are not smooth enough for
   finite differences to pay);
3. the answer is the least margin over every landing made, whichever step found it.

Landings are cached by condition, so a corner shared by the four searches is landed once.
A landing that cannot be trusted (it raised) is never the answer's value, but its condition is
reported: it is a failure the search found.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np
from scipy.optimize import differential_evolution
from scipy.stats import qmc

from ..conditions import conditions_to_toml, run_conditions
from ..config import CONDITION_DIMENSIONS, Config, ConditionSpace, design_vector
from ..errors import ConfigError, GeometryError, RlvError
from ..geometry import geometry
from ..landing import load_compiled_laws
from ..execution import Executor, executing
from ..parallel import check_workers
from .dispersion import as_conditions
from .montecarlo import DATABASE_NAME, MonteCarloStore
from .verdict import REQUIREMENTS, failure_modes

Progress = Callable[[int, int], None]
Lander = Callable[[list[dict]], list[dict]]  # condition dicts -> run records, in order
_AZIMUTHS = ("heading_deg", "slope_heading_deg", "pitch_heading_deg")


@dataclass
class WorstCase:
    """The worst landing found for one requirement."""

    requirement: str
    response: str
    value: float
    limit: float
    margin: float
    condition: dict[str, float]
    found_by: str  # "corner", "montecarlo" or "search"
    evaluations: int  # landings this requirement's search asked for (cached ones included)

    @property
    def fails(self) -> bool:
        return self.margin < 0

    def to_dict(self) -> dict:
        return {"requirement": self.requirement, "response": self.response, "value": self.value,
                "limit": self.limit, "margin": self.margin, "fails": self.fails,
                "condition": self.condition, "found_by": self.found_by, "evaluations": self.evaluations}


@dataclass
class WorstCaseResult:
    cases: dict[str, WorstCase]
    landings: int                 # distinct landings made
    untrusted: list[dict]         # conditions whose landing raised, with the reason
    seeds: dict[str, int]         # candidates by origin
    design: dict[str, float]
    wall_time: float = 0.0
    notes: list[str] = field(default_factory=list)

    def conditions(self, prefix: str = "worstcase_") -> dict[str, dict]:
        return {f"{prefix}{name}": {
            "description": f"worst case ({case.found_by}): {case.response} = {case.value:.6g} "
                           f"{REQUIREMENTS[name].unit} (limit {case.limit:g}, margin {case.margin:+.4g})",
            **case.condition} for name, case in self.cases.items()}

    def to_toml(self) -> str:
        return conditions_to_toml(self.conditions(), header=(
            f"Worst cases over [condition_space] from {self.landings} real landings, one per requirement."))

    def to_dict(self) -> dict:
        return {"cases": {k: v.to_dict() for k, v in self.cases.items()}, "worst": self.conditions(),
                "landings": self.landings, "untrusted": self.untrusted, "seeds": self.seeds,
                "design": self.design, "wall_time": self.wall_time, "notes": self.notes}


# --- the box and its candidates --------------------------------------------------------------


def _periodic(space: ConditionSpace, name: str) -> bool:
    lo, hi = space.bounds[name]
    return name in _AZIMUTHS and hi - lo >= 360.0 - 1e-9


def box_corners(space: ConditionSpace) -> np.ndarray:
    """Every corner of the box over its varied dimensions, as (2^d, 8) points; a full-turn heading
    takes its low end and the opposite direction."""
    levels = []
    for name in CONDITION_DIMENSIONS:
        lo, hi = space.bounds[name]
        if lo == hi:
            levels.append((lo,))
        elif _periodic(space, name):
            levels.append((lo, lo + 180.0))
        else:
            levels.append((lo, hi))
    return np.array(list(itertools.product(*levels)), float)


def symmetry(cfg: Config) -> tuple[bool, bool]:
    """(turns, mirror): whether a quarter turn of every azimuth, and the mirror through the middle
    of two legs, leave a landing unchanged (plane ground, equal lateral inertias; legs in their
    planes for the mirror)."""
    turns = cfg.ground.kind == "plane" and cfg.vehicle.inertia[0] == cfg.vehicle.inertia[2]
    return turns, turns and cfg.leg.a[2] == 0.0


def fold_into_space(point: np.ndarray, space: ConditionSpace, turns: bool, mirror: bool) -> np.ndarray:
    """A condition (8,) moved into the box: azimuths turned by quarter turns (heading into
    [0, 90)) and mirrored (heading into [0, 45]) when those are symmetries, then every dimension
    clipped to its bounds."""
    x = np.array(point, float)
    idx = [CONDITION_DIMENSIONS.index(n) for n in _AZIMUTHS]
    if turns:
        x[idx] -= 90.0 * math.floor(x[idx[0]] / 90.0)
        if mirror and x[idx[0]] > 45.0:
            x[idx] = 90.0 - x[idx]
    x[idx[1:]] = (x[idx[1:]] + 180.0) % 360.0 - 180.0
    lower = np.array([space.bounds[n][0] for n in CONDITION_DIMENSIONS])
    upper = np.array([space.bounds[n][1] for n in CONDITION_DIMENSIONS])
    return np.clip(x, lower, upper)


def montecarlo_seeds(store_dir: str | Path, cfg: Config, per_requirement: int) -> tuple[np.ndarray, list[str]]:
    """The worst trusted landings of a Monte Carlo store for each requirement, (n, 8), and notes."""
    store_dir = Path(store_dir)
    if not (store_dir / DATABASE_NAME).is_file():
        raise ConfigError(f"{store_dir}: no {DATABASE_NAME} (run `rlv montecarlo --out {store_dir}` first)")
    notes, worst = [], {name: [] for name in REQUIREMENTS}  # per requirement: a heap of (-margin, sample, point)
    with MonteCarloStore(store_dir) as store:
        meta = store.meta()
        if not meta:
            raise ConfigError(f"{store_dir}: its {DATABASE_NAME} holds no Monte Carlo (no settings stored)")
        for r in store.iter_results():  # one pass, in flat memory: a Monte Carlo of any size
            if "untrusted" in failure_modes(r, cfg.requirements):
                continue
            point = tuple(float(r[n]) for n in CONDITION_DIMENSIONS)
            for name, requirement in REQUIREMENTS.items():
                entry = (-requirement.margin(float(r[requirement.response]), cfg.requirements), -r["sample"], point)
                (heapq.heappush if len(worst[name]) < per_requirement else heapq.heappushpop)(worst[name], entry)
    if meta.get("design") != design_vector(cfg):
        notes.append(f"{store_dir} holds a Monte Carlo of another design: its worst landings are starting points only")
    picked: dict[int, tuple] = {}
    for name in REQUIREMENTS:  # least margin first; ties by sample number
        for _, sample, point in sorted(worst[name], reverse=True):
            picked.setdefault(-sample, point)
    points = np.array(list(picked.values()), dtype=float)
    return points.reshape(-1, len(CONDITION_DIMENSIONS)), notes


# --- landings, cached ------------------------------------------------------------------------


class _Landings:
    """Real landings of one config, cached by condition; each call lands what is new as one batch."""

    def __init__(self, lander: Lander, duration: float, progress: Progress | None, budget: int):
        self.lander, self.duration, self.progress, self.budget = lander, duration, progress, budget
        self.records: dict[tuple, dict] = {}
        self.origin: dict[tuple, str] = {}

    @staticmethod
    def key(point: np.ndarray) -> tuple:
        return tuple(round(float(v), 9) for v in point)

    def land(self, points: np.ndarray, origin: str) -> list[dict]:
        keys = [self.key(p) for p in points]
        new = list(dict.fromkeys(k for k in keys if k not in self.records))
        if new:
            records = self.lander(as_conditions(np.array(new), self.duration, source=origin))
            for k, record in zip(new, records):
                self.records[k], self.origin[k] = record, origin
            if self.progress is not None:
                self.progress(len(self.records), max(self.budget, len(self.records)))
        return [self.records[k] for k in keys]


def _margin(record: Mapping[str, Any], requirement, requirements) -> float:
    """The requirement's margin of a landing record; +inf for a run that raised or gave no
    finite value (never the worst)."""
    value = record.get(requirement.response)
    if record.get("error") is not None or value is None or not math.isfinite(float(value)):
        return math.inf
    return requirement.margin(float(value), requirements)


def _search(landings: _Landings, cfg: Config, requirement, candidates: np.ndarray, *,
            popsize: int, maxiter: int, rng: np.random.Generator) -> int:
    """Differential evolution on one requirement's margin from the best candidates; returns the
    landings it asked for."""
    space = cfg.condition_space
    varied = [i for i, n in enumerate(CONDITION_DIMENSIONS) if n in space.varied]
    base = np.array([space.bounds[n][0] for n in CONDITION_DIMENSIONS])
    margins = np.array([_margin(r, requirement, cfg.requirements) for r in landings.land(candidates, "search")])
    order = np.argsort(margins, kind="stable")
    # Half the first population is the best candidates, half a Latin hypercube over the box: the
    # corners alone share their coordinates, and the differences that make DE's trial points
    # would then only move between corners.
    seeded = candidates[order[: popsize - popsize // 2]][:, varied]
    bounds = np.array([space.bounds[CONDITION_DIMENSIONS[i]] for i in varied])
    spread = qmc.scale(qmc.LatinHypercube(d=len(varied), rng=rng).random(popsize - len(seeded)),
                       bounds[:, 0], bounds[:, 1])
    init = np.vstack([seeded, spread])
    asked = len(candidates)

    def objective(x: np.ndarray) -> np.ndarray:  # x: (n_varied, S), as `vectorized` passes it
        nonlocal asked
        points = np.tile(base, (x.shape[1], 1))
        points[:, varied] = x.T
        asked += x.shape[1]
        return np.array([_margin(r, requirement, cfg.requirements) for r in landings.land(points, "search")])

    differential_evolution(objective, [space.bounds[CONDITION_DIMENSIONS[i]] for i in varied], init=init,
                           maxiter=maxiter, tol=0.0, polish=False, vectorized=True, updating="deferred", rng=rng)
    return asked


#: Bounds of the search's sizes, so that a typing slip (--popsize 100000: 800,000 landings) is
#: refused at once rather than left to run for weeks. A landing of 1 s takes about a third of a
#: second on a core: MAX_SEARCH_LANDINGS is some hours on two cores.
MAX_POPSIZE = 1000
MAX_MAXITER = 1000
MAX_SEARCH_LANDINGS = 100_000


def worst_case(
    cfg: Config,
    *,
    requirements: Sequence[str] = tuple(REQUIREMENTS),
    store_dir: str | Path | None = None,
    seeds_per_requirement: int = 4,
    popsize: int = 16,
    maxiter: int = 8,
    workers: int = 1,
    seed: int = 0,
    lander: Lander | None = None,
    progress: Progress | None = None,
    scheduler: Any = None,
    executor: Executor | None = None,
) -> WorstCaseResult:
    """The worst landing of ``cfg`` (its own design) inside ``cfg.condition_space`` for each of
    ``requirements`` (module docstring). ``store_dir``: a Monte Carlo of :func:`run_montecarlo`
    whose worst landings seed the search. ``lander(conditions) -> records``: the landings
    (default: real ones on ``executor``, else on ``workers`` processes or Dask with ``scheduler``;
    a test can inject a cheap one)."""
    start = time.perf_counter()
    space = cfg.condition_space
    if space is None:
        raise ConfigError("condition_space: missing table (the box of the worst-case search); see reference.toml, which `rlv init` writes")
    if not space.varied:
        raise ConfigError("condition_space: no dimension varies (every low equals its high)")
    if isinstance(requirements, str):
        raise TypeError(f"requirements: expected a sequence of requirement names, got the text {requirements!r}")
    requirements = list(requirements)
    if not requirements:
        raise ConfigError(f"requirements: name at least one of {', '.join(REQUIREMENTS)}")
    for name in requirements:
        if name not in REQUIREMENTS:
            raise ConfigError(f"requirements: {name!r} is not one of {', '.join(REQUIREMENTS)}")
    if len(set(requirements)) != len(requirements):
        raise ConfigError(f"requirements: each may be named once, got {', '.join(requirements)}")
    for name, value, low, high in (("popsize", popsize, 5, MAX_POPSIZE), ("maxiter", maxiter, 0, MAX_MAXITER),
                                   ("seeds_per_requirement", seeds_per_requirement, 0, MAX_POPSIZE)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigError(f"{name}: must be a whole number >= {low}, got {value!r}")
        if value > high:
            raise ConfigError(f"{name}: at most {high}, got {value}")
    searched = len(requirements) * popsize * max(maxiter, 1)
    if searched > MAX_SEARCH_LANDINGS:
        raise ConfigError(
            f"popsize {popsize} x maxiter {maxiter} x {len(requirements)} requirements: the search would land "
            f"about {searched} times, at most {MAX_SEARCH_LANDINGS} (some hours on two cores)")
    check_workers(workers)
    turns, mirror = symmetry(cfg)
    corners = box_corners(space)
    seeds, notes = (np.empty((0, len(CONDITION_DIMENSIONS))), [])
    if store_dir is not None:
        seeds, notes = montecarlo_seeds(store_dir, cfg, seeds_per_requirement)
        seeds = np.array([fold_into_space(p, space, turns, mirror) for p in seeds]).reshape(-1, len(CONDITION_DIMENSIONS))
    budget = len(corners) + len(seeds) + len(requirements) * popsize * maxiter
    rng = np.random.default_rng(seed)
    with _lander(cfg, lander, workers, scheduler, executor) as land:
        landings = _Landings(land, space.duration, progress, budget)
        landings.land(corners, "corner")
        landings.land(seeds, "montecarlo")
        candidates = np.vstack([corners, seeds])
        cases = {}
        for name in requirements:
            requirement = REQUIREMENTS[name]
            asked = _search(landings, cfg, requirement, candidates, popsize=popsize, maxiter=maxiter, rng=rng)
            cases[name] = _worst_of(landings, cfg, requirement, asked)
    untrusted = [{"condition": dict(zip(CONDITION_DIMENSIONS, k)), "error": r["error"]}
                 for k, r in landings.records.items() if r.get("error") is not None]
    return WorstCaseResult(cases=cases, landings=len(landings.records), untrusted=untrusted,
                           seeds={"corner": len(corners), "montecarlo": len(seeds)},
                           design=design_vector(cfg), wall_time=time.perf_counter() - start, notes=notes)


def _worst_of(landings: _Landings, cfg: Config, requirement, asked: int) -> WorstCase:
    trusted = [(k, r) for k, r in landings.records.items() if math.isfinite(_margin(r, requirement, cfg.requirements))]
    if not trusted:
        raise RlvError(f"worst case {requirement.name}: no landing could be trusted")
    key, record = min(trusted, key=lambda item: _margin(item[1], requirement, cfg.requirements))
    value = float(record[requirement.response])
    condition = dict(zip(CONDITION_DIMENSIONS, key)) | {"duration": float(cfg.condition_space.duration)}
    return WorstCase(requirement.name, requirement.response, value, requirement.limit_value(cfg.requirements),
                     requirement.margin(value, cfg.requirements), condition, landings.origin[key], asked)


@contextmanager
def _lander(cfg: Config, lander: Lander | None, workers: int, scheduler: Any = None,
            executor: Executor | None = None) -> Iterator[Lander]:
    """The landings: the injected ``lander``, or run_conditions on one executor kept for the
    whole search (local processes, or Dask)."""
    if lander is not None:
        yield lander
        return
    geo = geometry(cfg)
    if not geo.valid:  # every landing would fail for the same reason: say it once
        raise GeometryError(f"invalid leg topology: {geo.reason}")
    with executing(executor, workers, scheduler, load_compiled_laws) as run:
        yield lambda conditions: run_conditions(cfg, conditions, executor=run)
