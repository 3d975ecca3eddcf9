"""A rank-based CMA-ES for the robust search (docs/robust.md, "Why a 1e-9 change cannot move it").

The textbook (mu/mu_w, lambda)-CMA-ES of Hansen's tutorial (arXiv:1604.00772, Table 1 and
eq. 30-47: weighted recombination, cumulative step-size adaptation, rank-one and rank-mu
covariance updates), written out here rather than taken from the ``cma`` package for one
property the search needs and can then state: **the strategy sees the fitness values only
through their ranking.** Its candidates are drawn from its own ``numpy`` generator (seeded), and
mean, step size and covariance are updated from the candidates in the order of their ranks; no
fitness value enters any arithmetic (no flat-fitness step-size kick, no value-based stopping test,
both of which the ``cma`` package has). So two runs whose fitness values differ by less than half
the smallest gap between two ranked values make the same choices at every generation, and their
candidates differ only by what their starts differ by: a 1e-9 change of the inputs cannot send
the search elsewhere unless it reorders two values closer than that. :func:`minimize` returns
the smallest such gap it met (``tie_gap``), so every run carries its own certificate.

Candidates are drawn as m + sigma A z with A the Cholesky factor of the covariance C, not as
Hansen's B D z from C's eigenvectors: the two have the same distribution, but eigenvectors jump
where eigenvalues come close (a covariance near the first generation's identity), so a 1e-9
change of C could turn B, and every later candidate, by a finite angle (measured: 0.06 in the
scaled space after 22 generations from a start moved by 1e-9); the Cholesky factor and C^-1/2
are continuous in C.

Bounds: the box [0, 1]^n. A candidate drawn outside is projected into the box and the strategy
learns from the projected candidate (repair by projection): the new mean is a weighted average
of candidates in the box, so it stays there, and no penalty value is added to the fitness (which
would make the ranking depend on the values, not only on their order).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass
class CMAResult:
    """The best candidate (projected into the box) and its fitness, the generations run, the
    evaluations asked for, and the smallest gap between two fitness values the ranking compared
    (``tie_gap``: half of it is how far every value may move without changing any choice)."""

    x: np.ndarray
    fitness: float
    generations: int
    evaluations: int
    tie_gap: float


def default_popsize(n: int) -> int:
    """lambda = 4 + floor(3 ln n) (Hansen's default)."""
    return 4 + int(3 * math.log(n))


def minimize(fitness: Callable[[np.ndarray], Sequence[float]], x0: Sequence[float], sigma: float, *,
             max_evals: int, seed: int = 1, popsize: int | None = None,
             callback: Callable[[int, float, float], None] | None = None) -> CMAResult:
    """Minimise ``fitness`` over [0, 1]^n from ``x0`` with step size ``sigma``, within
    ``max_evals`` evaluations (whole generations). ``fitness`` takes a (lambda, n) array of points
    in the box (one generation: a batch) and returns lambda values; only their order is used.
    ``callback(generation, best fitness, step size)`` is called after each generation."""
    x0 = np.clip(np.asarray(x0, float), 0.0, 1.0)
    n = x0.size
    lam = popsize or default_popsize(n)
    mu = lam // 2
    weights = math.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
    weights /= weights.sum()
    mueff = 1.0 / float(np.sum(weights ** 2))
    cc = (4 + mueff / n) / (n + 4 + 2 * mueff / n)
    cs = (mueff + 2) / (n + mueff + 5)
    c1 = 2 / ((n + 1.3) ** 2 + mueff)
    cmu = min(1 - c1, 2 * (mueff - 2 + 1 / mueff) / ((n + 2) ** 2 + mueff))
    damps = 1 + 2 * max(0.0, math.sqrt((mueff - 1) / (n + 1)) - 1) + cs
    chi_n = math.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n * n))
    rng = np.random.default_rng(seed)
    mean, step = x0.copy(), float(sigma)
    pc, ps = np.zeros(n), np.zeros(n)
    C, A, inv_sqrt = np.eye(n), np.eye(n), np.eye(n)
    best_x, best_f, tie_gap, evals, generation = x0.copy(), math.inf, math.inf, 0, 0
    while evals + lam <= max_evals:
        generation += 1
        z = rng.standard_normal((lam, n))
        y = z @ A.T  # A z with C = A A^T (Cholesky: continuous in C, unlike eigenvectors)
        inside = np.clip(mean + step * y, 0.0, 1.0)  # repaired into the box, and learnt from as repaired
        y = (inside - mean) / step
        values = np.asarray(fitness(inside), float)
        evals += lam
        order = np.argsort(values, kind="stable")
        ranked = values[order]
        if lam > 1:
            tie_gap = min(tie_gap, float(np.min(np.diff(ranked))))
        if ranked[0] < best_f:
            if math.isfinite(best_f):
                tie_gap = min(tie_gap, best_f - float(ranked[0]))
            best_f, best_x = float(ranked[0]), inside[order[0]].copy()
        elif math.isfinite(best_f):
            tie_gap = min(tie_gap, float(ranked[0]) - best_f)
        # recombination, step size and covariance from the ranks (Hansen's tutorial, Table 1)
        y_sel = y[order[:mu]]
        y_w = weights @ y_sel
        mean = mean + step * y_w
        ps = (1 - cs) * ps + math.sqrt(cs * (2 - cs) * mueff) * (inv_sqrt @ y_w)
        norm_ps = float(np.linalg.norm(ps))
        hsig = norm_ps / math.sqrt(1 - (1 - cs) ** (2 * generation)) / chi_n < 1.4 + 2 / (n + 1)
        pc = (1 - cc) * pc + (math.sqrt(cc * (2 - cc) * mueff) * y_w if hsig else 0.0)
        rank_mu = (y_sel.T * weights) @ y_sel
        C = (1 - c1 - cmu) * C + c1 * (np.outer(pc, pc) + (0.0 if hsig else cc * (2 - cc)) * C) + cmu * rank_mu
        step *= math.exp((cs / damps) * (norm_ps / chi_n - 1))
        C = np.triu(C) + np.triu(C, 1).T
        eigenvalues, B = np.linalg.eigh(C)
        eigenvalues = np.maximum(eigenvalues, 1e-20)
        inv_sqrt = (B / np.sqrt(eigenvalues)) @ B.T  # C^-1/2, a matrix function: continuous in C
        A = np.linalg.cholesky((B * eigenvalues) @ B.T + 1e-20 * np.eye(n))
        if callback is not None:
            callback(generation, best_f, step)
    return CMAResult(best_x, best_f, generation, evals, tie_gap)
