"""The most probable failure point of one design, per requirement (SORA's reliability analysis).

In the standard normal space of the dispersion (:func:`~.dispersion.to_physical`: independent
standard normals u, one per varied condition dimension, x_j = F_j^-1(Phi(u_j))), the performance
measure approach (PMA) asks, for a target reliability index beta, for the point of the ball
||u|| <= beta where the requirement is worst:

    u* = argmax over ||u|| <= beta of  violation(x(u)),   violation = -margin (> 0: broken)

A design whose worst point on the beta-ball still meets the requirement has, to first order
(FORM), P(failure of that requirement) <= Phi(-beta): beta = 2.78 for 0.27 %. Its condition
x(u*) is what SORA adds to the deterministic optimisation as one more landing condition.

The search is SLSQP on real landings with forward-difference gradients (a batch of 1 + n
landings per gradient, run on the worker pool), from several starts (the previous MPP, the worst
landings of a Monte Carlo mapped to u), keeping the worst point found. The landing response is
smooth in the speeds, slope, pitch and friction and periodic in the headings; SLSQP finds a local
maximum from each start, which is why several starts are used and why the point is only ever
trusted through the real-landing Monte Carlo that follows (docs/robust.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from scipy.optimize import minimize

from ..config import CONDITION_DIMENSIONS, Config
from .dispersion import DEFAULT_DURATION, to_physical, to_standard
from .verdict import REQUIREMENTS

__all__ = ["MostProbablePoint", "most_probable_point", "reliability_index", "start_points"]

# Forward-difference step in u (standard deviations): small against the response's curvature,
# large against the landing's rounding (responses are smooth to ~1e-9 relative).
FD_STEP = 1e-3
# A landing that cannot be judged (diverged, unsettled) is taken as badly broken, so the search
# moves toward it rather than away (a failure is a failure whatever its mode).
UNTRUSTED_VIOLATION = 1.0


def reliability_index(target: float) -> float:
    """beta = Phi^-1(1 - target): 2.78 for 0.27 %."""
    from scipy.stats import norm

    if not 0.0 < target < 1.0:
        raise ValueError(f"target: must be in (0, 1), got {target!r}")
    return float(norm.isf(target))


@dataclass
class MostProbablePoint:
    """The worst point of one requirement on the beta-ball, for one design."""

    requirement: str
    beta: float
    u: np.ndarray             # (n_varied,) standard normals, ||u|| <= beta
    condition: dict           # the eight condition dimensions and duration (physical)
    value: float              # the response there (s_max, c_min, a_max or tilt_max_deg)
    limit: float
    margin: float             # limit margin there, in the response's unit (negative: broken)
    landings: int             # real landings the search ran
    starts: int
    history: list[float] = field(default_factory=list)  # best violation after each start

    @property
    def broken(self) -> bool:
        return self.margin < 0.0

    def to_dict(self) -> dict:
        return {"requirement": self.requirement, "beta": self.beta, "u": [float(v) for v in self.u],
                "condition": dict(self.condition), "value": self.value, "limit": self.limit,
                "margin": self.margin, "broken": self.broken, "landings": self.landings,
                "starts": self.starts, "history": list(self.history)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "MostProbablePoint":
        return cls(requirement=data["requirement"], beta=float(data["beta"]), u=np.asarray(data["u"], float),
                   condition=dict(data["condition"]), value=float(data["value"]), limit=float(data["limit"]),
                   margin=float(data["margin"]), landings=int(data["landings"]), starts=int(data["starts"]),
                   history=[float(v) for v in data.get("history", [])])


def start_points(cfg: Config, beta: float, records: Sequence[Mapping[str, Any]] = (), *,
                 requirement: str = "stroke", count: int = 2,
                 previous: Sequence[np.ndarray] = ()) -> list[np.ndarray]:
    """Starts for the search: ``previous`` MPPs, then the ``count`` landings of ``records`` (a
    Monte Carlo's) worst for the requirement, each mapped to u and scaled onto the beta-sphere."""
    rule = REQUIREMENTS[requirement]
    judged = [r for r in records if r.get(rule.response) is not None]
    worst = sorted(judged, key=lambda r: rule.margin(float(r[rule.response]), cfg.requirements))[:count]
    starts = [np.asarray(u, float) for u in previous]
    for record in worst:
        x = np.array([[float(record[n]) for n in CONDITION_DIMENSIONS]])
        u = to_standard(cfg.dispersion, x)[0]
        starts.append(np.clip(u, -8.0, 8.0))  # the ends of a bounded support map to +-inf
    out = []
    for u in starts:
        norm = float(np.linalg.norm(u))
        u = u * (beta / norm) if norm > 0 else u
        if not any(np.allclose(u, v, atol=1e-6) for v in out):
            out.append(u)
    if not out:  # no Monte Carlo: the mean point pushed along every dimension alike
        out.append(np.full(len(cfg.dispersion.varied), beta / np.sqrt(len(cfg.dispersion.varied))))
    return out


class _Searcher:
    """Landings at u points, cached, as violations of one requirement."""

    def __init__(self, cfg: Config, requirement: str, land: Callable[[np.ndarray], list[dict]]):
        self.cfg, self.rule, self.land = cfg, REQUIREMENTS[requirement], land
        self.cache: dict[tuple, float] = {}
        self.records: dict[tuple, dict] = {}
        self.landings = 0

    def violations(self, U: np.ndarray) -> np.ndarray:
        keys = [tuple(np.round(u, 12)) for u in U]
        todo = [i for i, k in enumerate(keys) if k not in self.cache]
        if todo:
            X = to_physical(self.cfg.dispersion, U[todo])
            for i, record in zip(todo, self.land(X)):
                value = record.get(self.rule.response)
                trusted = record.get("error") is None and value is not None and np.isfinite(value)
                violation = -self.rule.margin(float(value), self.cfg.requirements) if trusted else np.nan
                if trusted and "untrusted" in record.get("modes", ()):
                    violation = max(violation, UNTRUSTED_VIOLATION)
                self.cache[keys[i]] = violation
                self.records[keys[i]] = record
            self.landings += len(todo)
        return np.array([self.cache[k] for k in keys])

    def value_and_gradient(self, u: np.ndarray) -> tuple[float, np.ndarray]:
        points = np.vstack([u] + [u + FD_STEP * e for e in np.eye(len(u))])
        v = self.violations(points)
        if not np.isfinite(v[0]):
            return UNTRUSTED_VIOLATION, np.zeros(len(u))
        grad = np.where(np.isfinite(v[1:]), (v[1:] - v[0]) / FD_STEP, 0.0)
        return float(v[0]), grad


def _worst_inside(searcher: _Searcher, beta: float) -> tuple[np.ndarray, float]:
    """The worst landing made so far inside the ball (the starts, every SLSQP iterate and its
    difference points): the search's answer is the worst point it landed, not only where SLSQP
    ended."""
    best_u, best = None, -np.inf
    for key, violation in searcher.cache.items():
        u = np.array(key)
        if float(u @ u) > beta * beta * (1 + 1e-9):
            continue
        violation = UNTRUSTED_VIOLATION if not np.isfinite(violation) else violation
        if violation > best:
            best_u, best = u, float(violation)
    return best_u, best


def most_probable_point(cfg: Config, requirement: str, beta: float, starts: Sequence[np.ndarray], *,
                        land: Callable[[np.ndarray], list[dict]], maxiter: int = 15, explore: int = 0,
                        local_starts: int = 2, seed: int = 0) -> MostProbablePoint:
    """The worst point of ``requirement`` (a key of :data:`~.verdict.REQUIREMENTS`) on the ball
    ||u|| <= beta for the design of ``cfg``, by SLSQP from the best ``local_starts`` of
    ``starts`` and ``explore`` random points of the beta-sphere (seeded), landed first in one
    batch: the response is multimodal in the headings, and one SLSQP run finds the nearest peak.

    ``land(X) -> records``: real landings of the design at the physical condition rows X (n, 8)
    (e.g. :func:`~.montecarlo.land_conditions` on a worker pool)."""
    if cfg.dispersion is None:
        raise ValueError("most_probable_point: the config has no [dispersion]")
    if requirement not in REQUIREMENTS:
        raise ValueError(f"requirement: expected one of {', '.join(REQUIREMENTS)}, got {requirement!r}")
    if not beta > 0:
        raise ValueError(f"beta: must be > 0, got {beta!r}")
    if not starts:
        raise ValueError("starts: give at least one start point")
    searcher = _Searcher(cfg, requirement, land)
    candidates = [np.asarray(u, float) for u in starts]
    if explore:
        directions = np.random.default_rng(seed).standard_normal((int(explore), len(candidates[0])))
        candidates += list(beta * directions / np.linalg.norm(directions, axis=1, keepdims=True))
    screened = searcher.violations(np.vstack(candidates))
    order = np.argsort(-np.nan_to_num(screened, nan=UNTRUSTED_VIOLATION), kind="stable")
    starts = [candidates[i] for i in order[:max(1, int(local_starts))]]
    scale = max(abs(REQUIREMENTS[requirement].limit_value(cfg.requirements)), 1e-12)
    sphere = {"type": "ineq", "fun": lambda u: beta * beta - float(u @ u), "jac": lambda u: -2.0 * u}
    history = []
    for u0 in starts:
        # relative to the limit, so that ftol means the same for a stroke and an acceleration
        result = minimize(lambda u: -searcher.value_and_gradient(u)[0] / scale, np.asarray(u0, float),
                          jac=lambda u: -searcher.value_and_gradient(u)[1] / scale, method="SLSQP",
                          constraints=[sphere], options={"maxiter": int(maxiter), "ftol": 1e-7})
        # SLSQP stopped by maxiter may end just outside the ball: land its radial projection
        x, radius = result.x, float(np.linalg.norm(result.x))
        searcher.violations((x * min(1.0, beta / radius) if radius > 0 else x)[None, :])
        history.append(_worst_inside(searcher, beta)[1])
    best_u, best = _worst_inside(searcher, beta)
    record = searcher.records[tuple(np.round(best_u, 12))]
    rule = REQUIREMENTS[requirement]
    duration = cfg.condition_space.duration if cfg.condition_space is not None else DEFAULT_DURATION
    condition = {n: float(v) for n, v in zip(CONDITION_DIMENSIONS, to_physical(cfg.dispersion, best_u))}
    condition["duration"] = float(duration)
    value = record.get(rule.response)
    return MostProbablePoint(
        requirement=requirement, beta=float(beta), u=best_u, condition=condition,
        value=float(value) if value is not None else float("nan"), limit=rule.limit_value(cfg.requirements),
        margin=-float(best), landings=searcher.landings, starts=len(starts), history=history)

