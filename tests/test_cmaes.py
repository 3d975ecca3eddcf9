"""The robust search's CMA-ES (rlv_mujoco.robust.cmaes): it converges on known minima, and it
sees the fitness only through its ranking, which is what makes the search insensitive to a
small change of its inputs (docs/robust.md)."""

import numpy as np
import pytest

from rlv_mujoco.robust.cmaes import default_popsize, minimize


def _ellipsoid(points):
    points = np.atleast_2d(points)
    return np.sum((points - 0.3) ** 2 * np.arange(1, points.shape[1] + 1), axis=1)


def test_it_finds_the_minimum_of_an_ellipsoid_and_of_a_corner():
    result = minimize(_ellipsoid, np.full(7, 0.8), 0.2, max_evals=900, seed=1)
    assert np.allclose(result.x, 0.3, atol=2e-3)
    assert result.evaluations <= 900 and result.evaluations % default_popsize(7) == 0
    # a minimum outside the box: the projection onto it (the box's corner at 1)
    corner = minimize(lambda p: np.sum((np.atleast_2d(p) - 1.4) ** 2, axis=1), np.full(3, 0.5), 0.2, max_evals=600)
    assert np.allclose(corner.x, 1.0, atol=1e-3)


def test_only_the_ranking_of_the_fitness_counts():
    # a strictly increasing transform of the fitness leaves every choice, so every point, the same
    plain = minimize(_ellipsoid, np.full(5, 0.7), 0.2, max_evals=300, seed=4)
    steep = minimize(lambda p: np.exp(30.0 * _ellipsoid(p)) - 7.0, np.full(5, 0.7), 0.2, max_evals=300, seed=4)
    assert np.array_equal(plain.x, steep.x) and plain.generations == steep.generations
    # values moved by less than half the run's smallest gap: the same path, the same answer
    assert plain.tie_gap > 0
    rng = np.random.default_rng(0)
    nudged = minimize(lambda p: _ellipsoid(p) + rng.uniform(-0.49, 0.49, len(p)) * plain.tie_gap,
                      np.full(5, 0.7), 0.2, max_evals=300, seed=4)
    assert np.array_equal(plain.x, nudged.x)
    # and a start moved by 1e-9 moves the answer by about 1e-9, not more
    moved = minimize(_ellipsoid, np.full(5, 0.7) * (1 + 1e-9), 0.2, max_evals=300, seed=4)
    assert np.max(np.abs(moved.x - plain.x)) < 1e-7
    # another seed is another path (the seed is part of the method, fixed by the settings)
    other = minimize(_ellipsoid, np.full(5, 0.7), 0.2, max_evals=300, seed=5)
    assert not np.array_equal(other.x, plain.x)
    assert other.x == pytest.approx(plain.x, abs=0.05)


def test_a_start_moved_by_1e9_stays_1e9_apart_on_a_constrained_problem():
    # a jump in the fitness (a constraint) and an isotropic first covariance: with candidates drawn
    # from C's eigenvectors, a 1e-9 change turned them by a finite angle after the first update
    # (0.06 apart in the end); from its Cholesky factor they stay 1e-9 apart
    target = np.array([0.2, 0.9, 0.4, 0.6, 0.1, 0.5, 0.8])

    def fitness(points):
        points = np.atleast_2d(points)
        return np.sum((points - target) ** 2, axis=1) + 3.0 * (points[:, 0] > 0.5)

    start = np.array([0.41, 0.58, 0.5, 0.5, 0.6, 0.4, 0.31])
    first = minimize(fitness, start, 0.25, max_evals=199, seed=1001)
    moved = minimize(fitness, start * (1 + 1e-9), 0.25, max_evals=199, seed=1001)
    assert np.max(np.abs(first.x - moved.x)) < 1e-8 and first.tie_gap > 1e-6
