"""P(fail) estimated, not only bounded: subset simulation on real landings (Au and Beck 2001).

A design accepted by 0 failures in 4000 landings has P(fail) somewhere below 0.075 %; plain
sampling to tell 1e-5 from 1e-3 takes millions of landings. Subset simulation writes the small
P(fail) = P(g < 0) of the landing margin g (:func:`~.search.landing_margin`) as a product of
larger conditional probabilities P(g < b_1) P(g < b_2 | g < b_1) ... over levels b_j chosen as the
``p0``-quantiles of each level's samples, each sampled by Markov chains that stay in the previous
level's region. It works in the standard normal space of the dispersion (``u``, mapped to
touchdowns by :func:`~.dispersion.to_physical`), where the chains move by the conditional-normal
proposal v = rho u + sqrt(1 - rho^2) xi (Papaioannou et al. 2015): it leaves the standard normal
invariant exactly, so a proposal is accepted when it stays in the level's region, and every chain
of a level steps at once (one batch of landings per step, for the worker pool).

The coefficient of variation follows Au and Beck (2001), eq. 26-29: per level
delta_j^2 = (1 - p_j) / (p_j N) (1 + gamma_j), gamma_j from the chains' indicator correlations,
and delta^2 = sum_j delta_j^2 (the levels taken as uncorrelated, as usual).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..config import design_vector
from .dispersion import DEFAULT_DURATION, as_conditions, to_physical
from .memo import Lander, LandingMemo
from .search import landing_margin

#: The estimator's version, in every cache key of its results.
RARE_VERSION = 1


@dataclass
class SubsetResult:
    """``p_fail`` and its coefficient of variation ``cov``; the levels' thresholds and
    conditional probabilities; the landings it took; the chains' acceptance rates."""

    p_fail: float
    cov: float
    thresholds: list[float]
    probabilities: list[float]
    landings: int
    acceptance: list[float] = field(default_factory=list)
    samples_per_level: int = 0
    p0: float = 0.1
    seed: int = 0
    converged: bool = True

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _gamma(indicators: np.ndarray, p: float) -> float:
    """Au and Beck's gamma_j from the chains' indicators (chains x steps) at level probability p."""
    chains, steps = indicators.shape
    if steps < 2 or p <= 0.0 or p >= 1.0:
        return 0.0
    n = chains * steps
    r0 = p * (1.0 - p)
    gamma = 0.0
    for k in range(1, steps):
        r_k = float(np.sum(indicators[:, :-k] * indicators[:, k:])) / (n - k * chains) - p * p
        gamma += 2.0 * (1.0 - k / steps) * r_k / r0
    return max(gamma, 0.0)


def subset_simulation(margin: Callable[[np.ndarray], np.ndarray], dimension: int, *, samples: int = 1000,
                      p0: float = 0.1, rho: float = 0.8, seed: int = 0, max_levels: int = 8) -> SubsetResult:
    """P(margin(u) < 0) for u standard normal in ``dimension`` (module docstring).

    ``margin(U)`` takes an (n, dimension) batch and returns n margins. ``samples`` per level,
    ``p0`` the levels' conditional probability (samples * p0 seeds, each a chain of 1 / p0 states).
    After ``max_levels`` without reaching 0 the estimate so far is an upper value
    (``converged`` False)."""
    if not (isinstance(samples, int) and samples >= 10):
        raise ValueError(f"samples: must be a whole number >= 10, got {samples!r}")
    if not 0.0 < p0 < 0.5 or abs(samples * p0 - round(samples * p0)) > 1e-9 or abs(1 / p0 - round(1 / p0)) > 1e-9:
        raise ValueError(f"p0: must be 1/m in (0, 0.5) with samples * p0 whole, got {p0!r} for {samples}")
    if not 0.0 <= rho < 1.0:
        raise ValueError(f"rho: must be in [0, 1), got {rho!r}")
    rng = np.random.Generator(np.random.PCG64(seed))
    seeds_n, steps = int(round(samples * p0)), int(round(1 / p0))
    U = rng.standard_normal((samples, dimension))
    G = np.asarray(margin(U), float)
    landings = samples
    thresholds, probabilities, acceptance, deltas2 = [], [], [], []
    chain_steps = None  # the previous level's chain length (None: level 0, independent samples)
    for level in range(max_levels):
        order = np.argsort(G, kind="stable")
        threshold = float(G[order[seeds_n - 1]])
        if threshold <= 0.0:  # this level reaches the failure region: P(g < 0 | previous)
            p_last = float(np.mean(G < 0.0))
            probabilities.append(p_last)
            thresholds.append(0.0)
            deltas2.append(_level_delta2(p_last, samples, G < 0.0, chain_steps))
            break
        thresholds.append(threshold)
        probabilities.append(p0)
        deltas2.append(_level_delta2(p0, samples, G <= threshold, chain_steps))
        # chains from the seeds: each seed's chain has `steps` states, the seed first
        chain_u = U[order[:seeds_n]].copy()
        chain_g = G[order[:seeds_n]].copy()
        states_u, states_g = [chain_u.copy()], [chain_g.copy()]
        accepted = 0
        for _ in range(steps - 1):
            proposal = rho * chain_u + math.sqrt(1.0 - rho * rho) * rng.standard_normal(chain_u.shape)
            g_new = np.asarray(margin(proposal), float)
            landings += len(proposal)
            inside = g_new <= threshold
            accepted += int(np.sum(inside))
            chain_u = np.where(inside[:, None], proposal, chain_u)
            chain_g = np.where(inside, g_new, chain_g)
            states_u.append(chain_u.copy())
            states_g.append(chain_g.copy())
        acceptance.append(accepted / (seeds_n * (steps - 1)))
        U = np.stack(states_u, axis=1).reshape(-1, dimension)  # chain-major: chains x steps
        G = np.stack(states_g, axis=1).reshape(-1)
        chain_steps = steps
    else:
        p_fail = float(np.prod(probabilities))
        return SubsetResult(p_fail, math.sqrt(sum(deltas2)), thresholds, probabilities, landings, acceptance,
                            samples, p0, seed, converged=False)
    p_fail = float(np.prod(probabilities))
    cov = math.sqrt(sum(deltas2)) if p_fail > 0 else math.inf
    return SubsetResult(p_fail, cov, thresholds, probabilities, landings, acceptance, samples, p0, seed)


def _level_delta2(p: float, samples: int, inside: np.ndarray, steps: int | None) -> float:
    """delta_j^2 of one level: independent samples at level 0 (``steps`` None), chains of
    ``steps`` states after."""
    if p <= 0.0:
        return math.inf
    if steps is None:
        return (1.0 - p) / (p * samples)
    indicator = inside.reshape(-1, steps).astype(float)  # the samples are chain-major (chains x steps)
    return (1.0 - p) / (p * samples) * (1.0 + _gamma(indicator, p))


def design_failure_probability(cfg, land: Callable, *, samples: int = 1000, seed: int = 0, memo=None,
                               design=None) -> tuple[SubsetResult, int]:
    """P(fail) of ``cfg``'s design (``design`` applied if given) under its ``[dispersion]`` by
    subset simulation on real landings: the margin is :func:`~.search.landing_margin`, the
    touchdowns :func:`~.dispersion.to_physical` of the chains' u. ``land(cfg, conditions)`` lands
    a batch (e.g. :func:`~.montecarlo.land_conditions` on a pool); ``memo`` a
    :class:`~.memo.LandingMemo` path, so an interrupted estimate replays its landings. Returns the
    result and the landings actually made."""
    if cfg.dispersion is None:
        raise ValueError("design_failure_probability: the config has no [dispersion]")
    design = dict(design_vector(cfg) if design is None else design)
    duration = cfg.condition_space.duration if cfg.condition_space is not None else DEFAULT_DURATION
    store = LandingMemo(memo)
    lander = Lander(cfg, land, store)

    def margins(U: np.ndarray) -> np.ndarray:
        conditions = as_conditions(to_physical(cfg.dispersion, U), duration)
        return np.array([landing_margin(r, cfg.requirements) for r in lander(design, conditions)])

    try:
        result = subset_simulation(margins, len(cfg.dispersion.varied), samples=samples, seed=seed)
    finally:
        store.close()
    return result, lander.count
