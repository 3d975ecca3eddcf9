"""Maximin Latin hypercube plans (docs/method.md section 2).

A seeded Latin hypercube from :class:`scipy.stats.qmc.LatinHypercube`, improved by an
enhanced-stochastic-evolutionary (ESE) search (Jin, Chen & Sudjianto 2005, "An efficient
algorithm for constructing optimal design of computer experiments", J. Stat. Plan. Inference
134) on the Morris-Mitchell criterion

    phi_p = (sum_{i<j} d_ij^-p)^(1/p),

which tends to the reciprocal of the minimum pairwise distance as p grows (p = 50 here). The
moves are element exchanges within one column, so every candidate is still a Latin hypercube.

Why it is fast enough for the paper's 2000 points: a swap of two entries of one column changes
only the distances of the two rows involved, so a trial is O(N) (two rows of the squared
distance matrix, updated in place), and the J trials of one ESE step are evaluated together as
(J, N) numpy arrays. The first row of each trial is drawn with probability proportional to its
share of phi_p^p (the rows in the closest pairs), which is where a swap can help; the second
uniformly.

scipy's own ``optimization="random-cd"`` minimises a discrepancy, not the spacing, and makes the
minimum distance worse (docs/method.md, section 2), so it is not used.

Size: the search keeps the n x n squared distances (8 n^2 bytes) and sums them in blocks of
rows, so that nothing else of that size is held: 0.3 GB and about 15 s at 2000 points, 1 GB and
about a minute at the cap of :data:`MAX_SAMPLES` = 10000 points (measured on 2 shared cores).
Larger plans are refused with one line rather than left to exhaust the machine's memory (100000
points would need 80 GB).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
from scipy.spatial.distance import cdist, pdist
from scipy.stats import qmc

from ..errors import ConfigError, whole_number

MAX_SAMPLES = 10_000  # points of one maximin plan: its n x n distances take 8 n^2 bytes
_BLOCK_ROWS = 256  # rows of the distance matrix summed at a time (8 * 256 * n bytes each)


@dataclass(frozen=True)
class LhsResult:
    """A Latin hypercube in the unit cube, with its spacing."""

    unit: np.ndarray  # (n, d) points in [0, 1]
    min_distance: float  # smallest pairwise Euclidean distance (unit cube)
    phi_p: float  # Morris-Mitchell criterion with exponent p (lower is better)
    p: int
    seed: int
    iterations: int  # ESE outer iterations run
    trials: int  # candidate swaps evaluated
    initial_min_distance: float  # of the starting (plain) Latin hypercube


@dataclass(frozen=True)
class DesignPlan:
    """An optimised Latin hypercube scaled to the bounds of named design variables."""

    names: tuple[str, ...]
    bounds: tuple[tuple[float, float], ...]
    points: np.ndarray  # (n, d) in physical units, columns in the order of ``names``
    lhs: LhsResult

    @property
    def n_samples(self) -> int:
        return int(self.points.shape[0])

    def design(self, index: int) -> dict[str, float]:
        """Sample ``index`` as ``{name: value}`` (for :func:`rlv_mujoco.config.apply_design`)."""
        return {name: float(v) for name, v in zip(self.names, self.points[index])}


def min_distance(unit: np.ndarray) -> float:
    """Smallest pairwise Euclidean distance between the rows of ``unit``."""
    unit = np.asarray(unit, dtype=float)
    if len(unit) < 2:
        return float("inf")
    return float(pdist(unit).min())


def phi_p(unit: np.ndarray, p: int = 50) -> float:
    """Morris-Mitchell criterion ``(sum_{i<j} d_ij^-p)^(1/p)``, computed without overflow."""
    dist = pdist(np.asarray(unit, dtype=float))
    if len(dist) == 0:
        return 0.0
    dmin = dist.min()
    if dmin == 0:
        return float("inf")
    np.divide(dmin, dist, out=dist)  # in place: no second array of n^2 / 2 distances
    np.power(dist, p, out=dist)
    return float(np.sum(dist) ** (1.0 / p) / dmin)


def _int_power(x: np.ndarray, n: int) -> np.ndarray:
    """x**n for a positive integer n by repeated squaring (several times faster than np.power
    with a float exponent on large arrays)."""
    result = None
    base = x
    while n:
        if n & 1:
            result = base.copy() if result is None else result * base
        n >>= 1
        if n:
            base = base * base
    return result


def check_plan_size(n) -> int:
    """``n`` if a maximin plan can have that many points (2 to :data:`MAX_SAMPLES`); else a
    one-line ConfigError saying why."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ConfigError(f"samples: need a whole number of at least 2 points for a plan, got {n!r}")
    if n > MAX_SAMPLES:
        raise ConfigError(
            f"samples: a maximin plan holds at most {MAX_SAMPLES} points (its pairwise distances take "
            f"8 n^2 bytes: {8 * float(n) ** 2 / 1e9:.3g} GB for {n}), got {n}"
        )
    return int(n)


def maximin_lhs(
    n: int,
    d: int,
    seed: int = 0,
    *,
    p: int = 50,
    iterations: int | None = None,
    trials_per_step: int | None = None,
    steps_per_iteration: int | None = None,
) -> LhsResult:
    """A maximin Latin hypercube of ``n`` points in ``[0, 1]^d``, deterministic for ``seed``.

    ``iterations`` ESE outer iterations (default: about 2e8 / n trial swaps in all, a few
    seconds at any size; 2000 x 8 goes from a minimum distance of 0.13 to about 0.39), each of
    ``steps_per_iteration`` steps trying ``trials_per_step`` exchanges in one column (Jin et
    al.'s defaults: J = min(n/5, 50), M = min(2 n d / J, 100)). ``p`` must be an even integer
    (the squared distances are raised to p/2). Memory: the n x n squared distances, so n is at
    most :data:`MAX_SAMPLES`. ``seed`` is a whole number >= 0.
    """
    check_plan_size(n)
    if not isinstance(d, (int, np.integer)) or d < 1:
        raise ConfigError(f"design_space: need at least one design variable, got {d!r}")
    if p < 2 or p % 2:
        raise ConfigError(f"p: the phi_p exponent must be an even integer >= 2, got {p!r}")
    seed = whole_number("seed", seed, 0)
    n, d = int(n), int(d)
    rng = np.random.default_rng(seed)
    x = qmc.LatinHypercube(d, seed=rng).random(n)
    initial_min = min_distance(x)
    half_p = p // 2

    trials_per_step = trials_per_step or max(2, min(n // 5, 50))
    steps_per_iteration = steps_per_iteration or max(1, min(2 * n * d // trials_per_step, 100))
    if iterations is None:
        # A trial costs O(n): budget about 2e8 / n trials (a few seconds at any n), 10 to 200
        # outer iterations.
        iterations = int(np.clip(2.2e8 / (n * trials_per_step * steps_per_iteration), 10, 200))

    d2 = np.empty((n, n))  # n^2 floats: 32 MB at n = 2000; filled by blocks of rows
    for start in range(0, n, _BLOCK_ROWS):
        d2[start : start + _BLOCK_ROWS] = cdist(x[start : start + _BLOCK_ROWS], x, "sqeuclidean")
    np.fill_diagonal(d2, np.inf)  # self-pairs contribute 0

    def exact_terms() -> tuple[float, np.ndarray, float]:
        # Terms are (scale2 / d2)^(p/2) with scale2 the closest pair's d2, so the largest is 1:
        # no overflow, and the incremental sums keep their precision relative to the current
        # total. Redone whenever the total has shrunk a lot (the plan has spread out).
        scale = float(d2.min())
        terms = np.empty(n)  # each row's share of phi_p^p, summed a block of rows at a time
        for start in range(0, n, _BLOCK_ROWS):
            block = d2[start : start + _BLOCK_ROWS]
            terms[start : start + _BLOCK_ROWS] = _int_power(scale / block, half_p).sum(axis=1)
        return scale, terms, terms.sum() / 2.0

    scale2, row_terms, total = exact_terms()
    total_at_refresh = total

    def phi_of(total_value: float) -> float:
        return total_value ** (1.0 / p) / np.sqrt(scale2)

    phi_current = phi_of(total)
    best_x, best_phi = x.copy(), phi_current
    threshold = 0.005 * phi_current
    trials = 0

    # masked entries (self-pairs, the swapped pair) may divide by zero before they are zeroed
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for iteration in range(iterations):
            phi_at_start = best_phi
            accepted = improved = 0
            for step in range(steps_per_iteration):
                column = (iteration * steps_per_iteration + step) % d
                # first rows: biased to the rows in close pairs; second rows: uniform, distinct
                weights = np.maximum(row_terms, 0.0)
                weights /= weights.sum()
                first = rng.choice(n, size=trials_per_step, p=weights)
                second = rng.integers(0, n - 1, size=trials_per_step)
                second += second >= first
                trials += trials_per_step

                col = x[:, column]
                a, b = col[first], col[second]  # (J,)
                # d2 of row `first` after taking b: replace (a - x_j)^2 by (b - x_j)^2
                shift = (b - a)[:, None] * ((a + b)[:, None] - 2.0 * col[None, :])  # (J, N)
                new_first = d2[first] + shift
                new_second = d2[second] - shift
                new_first_terms = _int_power(scale2 / new_first, half_p)
                new_second_terms = _int_power(scale2 / new_second, half_p)
                # the pair (first, second) keeps its distance, and self-pairs are inf: exclude both
                jj = np.arange(trials_per_step)
                for arr in (new_first_terms, new_second_terms):
                    arr[jj, first] = 0.0
                    arr[jj, second] = 0.0
                pair = (scale2 / d2[first, second]) ** half_p
                # old row sums without the pair are known already: no need to recompute them
                delta = (
                    new_first_terms.sum(1) + new_second_terms.sum(1)
                    - (row_terms[first] - pair) - (row_terms[second] - pair)
                )
                pick = int(np.argmin(delta))
                phi_try = phi_of(max(total + delta[pick], 1e-300))
                if phi_try - phi_current > threshold * rng.random():
                    continue
                # accept: apply the swap and update d2, row_terms incrementally (O(N))
                i, j = int(first[pick]), int(second[pick])
                accepted += 1
                old_i_terms = _int_power(scale2 / d2[i], half_p)
                old_j_terms = _int_power(scale2 / d2[j], half_p)
                old_i_terms[[i, j]] = 0.0
                old_j_terms[[i, j]] = 0.0
                row_terms += (
                    new_first_terms[pick] - old_i_terms + new_second_terms[pick] - old_j_terms
                )
                row_terms[i] = new_first_terms[pick].sum() + pair[pick]
                row_terms[j] = new_second_terms[pick].sum() + pair[pick]
                keep_ij = d2[i, j]
                d2[i, :] = new_first[pick]
                d2[:, i] = new_first[pick]
                d2[j, :] = new_second[pick]
                d2[:, j] = new_second[pick]
                d2[i, j] = d2[j, i] = keep_ij
                d2[i, i] = d2[j, j] = np.inf
                x[i, column], x[j, column] = b[pick], a[pick]
                total = row_terms.sum() / 2.0
                if total < 1e-4 * total_at_refresh:
                    scale2, row_terms, total = exact_terms()
                    total_at_refresh = total
                phi_current = phi_of(total)
                if phi_current < best_phi:
                    improved += 1
                    best_phi = phi_current
                    best_x = x.copy()
            # Jin et al.'s threshold control: exploit while improving, explore when stuck.
            ratio = accepted / steps_per_iteration
            if best_phi < phi_at_start - 1e-12 * phi_at_start:
                if ratio > 0.1 and improved < accepted:
                    threshold *= 0.8
                elif ratio <= 0.1:
                    threshold /= 0.8
            else:
                if ratio < 0.1:
                    threshold /= 0.7
                elif ratio > 0.8:
                    threshold *= 0.9
            # Rounding in the incremental sums drifts slowly: refresh them exactly now and then.
            if iteration % 20 == 19:
                scale2, row_terms, total = exact_terms()
                total_at_refresh = total
                phi_current = phi_of(total)

    del d2  # before the final spacing is computed
    return LhsResult(
        unit=best_x,
        min_distance=min_distance(best_x),
        phi_p=phi_p(best_x, p),
        p=p,
        seed=seed,
        iterations=iterations,
        trials=trials,
        initial_min_distance=initial_min,
    )


def scale_to_bounds(unit: np.ndarray, bounds) -> np.ndarray:
    """Map points from ``[0, 1]^d`` to the box ``bounds`` = ``[(low, high), ...]``."""
    bounds = np.asarray(bounds, dtype=float)
    return qmc.scale(np.asarray(unit, dtype=float), bounds[:, 0], bounds[:, 1])


def make_plan(
    design_space: Mapping[str, tuple[float, float]],
    n: int,
    seed: int = 0,
    **options,
) -> DesignPlan:
    """A maximin Latin hypercube of ``n`` designs over ``design_space`` (``cfg.design_space``).

    ``options`` are passed to :func:`maximin_lhs` (``p``, ``iterations``...).
    """
    names = tuple(design_space)
    if not names:
        raise ConfigError("design_space: no design variables to sample")
    bounds = tuple((float(lo), float(hi)) for lo, hi in design_space.values())
    lhs = maximin_lhs(n, len(names), seed, **options)
    return DesignPlan(names=names, bounds=bounds, points=scale_to_bounds(lhs.unit, bounds), lhs=lhs)
