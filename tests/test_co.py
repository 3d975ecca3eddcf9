"""Tests of the generic collaborative optimisation (rlv_mujoco.optim.co), docs/method.md section 5."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.optimize import minimize as pymoo_minimize

from rlv_mujoco.optim.co import CollaborativeOptimization, Subject

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load_sellar_example():
    spec = importlib.util.spec_from_file_location("sellar_co", EXAMPLES / "sellar_co.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def sellar_mda(z1, z2, x1, iterations=200):
    """Independent multidisciplinary analysis: fixed-point iteration of the two couplings."""
    y1, y2 = 1.0, 1.0
    for _ in range(iterations):
        y1 = z1**2 + z2 + x1 - 0.2 * y2
        y2 = math.sqrt(max(y1, 0.0)) + z1 + z2
    return y1, y2


def test_sellar_reaches_known_optimum():
    sellar = load_sellar_example()
    result = sellar.solve_sellar()
    z1, z2, x1, y1, y2 = result.Z[0]
    assert abs(result.F[0, 0] - 3.18339) < 1e-3
    np.testing.assert_allclose([z1, z2, x1], [1.9776, 0.0, 0.0], atol=2e-3)
    # The targets are consistent: an independent MDA at (z1, z2, x1) gives the same couplings,
    # and the true Sellar objective there is f* too.
    mda_y1, mda_y2 = sellar_mda(z1, z2, x1)
    np.testing.assert_allclose([y1, y2], [mda_y1, mda_y2], atol=2e-3)
    f_true = x1**2 + z2 + mda_y1 + math.exp(-mda_y2)
    assert abs(f_true - 3.18339) < 1e-3
    assert mda_y1 >= 3.16 - 1e-3 and mda_y2 <= 24.0  # Sellar's g1, g2
    assert result.polished and result.feasible[0]
    assert np.all(result.J[0] <= 1e-3)


class CountingConstraint:
    """x0 + x1 - 1 <= 0, counting its calls (module level, so it can go to a process pool)."""

    def __init__(self):
        self.calls = 0

    def __call__(self, x):
        self.calls += 1
        return x[0] + x[1] - 1.0


def half_plane(x):
    return x[0] + x[1] - 1.0


def half_plane_rows(X):
    X = np.atleast_2d(X)
    return X[:, 0] + X[:, 1] - 1.0


def make_co(constraint=half_plane, vectorized=False, **kwargs):
    subject = Subject("plane", variables=[0, 1], constraints=[constraint], vectorized=vectorized,
                      max_evals=200, polish_evals=200)
    return CollaborativeOptimization([subject], [lambda z: -z[0], lambda z: -z[1]],
                                     [(0.0, 1.0), (0.0, 1.0)], **kwargs)


def test_feasible_target_gives_zero_at_once_and_is_cached():
    constraint = CountingConstraint()
    co = make_co(constraint)
    solution = co.solve_subject(0, [0.2, 0.3])
    assert solution.j == 0.0 and solution.short_circuit and solution.feasible
    np.testing.assert_allclose(solution.x, [0.2, 0.3], atol=1e-12)  # the target, rounded to 1e-12
    assert constraint.calls == 1  # the feasibility check only: no ASA
    assert co.counts["plane"]["asa_runs"] == 0 and co.counts["plane"]["short_circuits"] == 1
    again = co.solve_subject(0, [0.2, 0.3])
    assert again is solution and constraint.calls == 1
    assert co.counts["plane"]["cache_hits"] == 1


def test_infeasible_target_projects_onto_constraint():
    co = make_co()
    # Target (0.8, 0.8): the closest point with x0 + x1 <= 1 is (0.5, 0.5),
    # J = ((0.3)^2 + (0.3)^2) / 2 = 0.09, dJ/dZ = -2 (x - Z) / 2 = (0.3, 0.3).
    solution = co.solve_subject(0, [0.8, 0.8])
    assert not solution.short_circuit and solution.feasible
    np.testing.assert_allclose(solution.x, [0.5, 0.5], atol=1e-6)
    assert solution.j == pytest.approx(0.09, abs=1e-6)
    np.testing.assert_allclose(solution.gradient, [0.3, 0.3], atol=1e-5)


def test_vectorized_subject_checks_a_population_in_one_call():
    calls = []

    def rows(X):
        calls.append(X.shape)
        return half_plane_rows(X)

    co = make_co(rows, vectorized=True)
    Z = np.array([[0.1, 0.1], [0.2, 0.5], [0.4, 0.4], [0.9, 0.05]])
    out = co.evaluate(Z)
    np.testing.assert_array_equal(out["J"], 0.0)
    assert calls == [(4, 2)]
    np.testing.assert_allclose(out["F"], -Z)


def test_results_do_not_depend_on_workers_or_order():
    Z = np.random.default_rng(3).random((6, 2)) * 0.5 + 0.5  # mostly infeasible targets
    serial = make_co().evaluate(Z)
    with make_co(n_workers=2, executor="thread") as co:
        threaded = co.evaluate(Z)
    reversed_order = make_co().evaluate(Z[::-1])
    np.testing.assert_array_equal(serial["J"], threaded["J"])
    np.testing.assert_array_equal(serial["J"], reversed_order["J"][::-1])
    for a, b in zip(serial["solutions"], threaded["solutions"]):
        np.testing.assert_array_equal(a[0].x, b[0].x)


def test_process_pool_gives_the_same_answers():
    Z = np.array([[0.9, 0.9], [0.7, 0.6], [0.1, 0.2]])
    serial = make_co().evaluate(Z)
    with make_co(n_workers=2, executor="process") as co:
        pooled = co.evaluate(Z)
    np.testing.assert_array_equal(serial["J"], pooled["J"])


def test_two_objective_co_front_matches_all_at_once():
    # max z0 and z1 subject to z0 + z1 <= 1: the front is the segment z0 + z1 = 1. With the
    # relaxation J <= eps the CO front may sit outside it by at most sqrt(2 eps) * sqrt(2).
    co = make_co(epsilon=1e-4)
    result = co.solve(NSGA2(pop_size=20), ("n_gen", 40), seed=4)
    sums = result.Z.sum(axis=1)
    assert len(result.Z) >= 5
    assert np.all(result.feasible)
    assert np.all(np.abs(sums - 1.0) <= 2.0 * math.sqrt(1e-4) + 0.05)
    assert np.all(sums <= 1.0 + 2.0 * math.sqrt(1e-4) + 1e-9)
    assert np.ptp(result.Z[:, 0]) > 0.5  # the front is spread, not one point
    # Histories: one row per system batch, J per subject.
    arrays = result.history.as_arrays()
    assert arrays["j_min"].shape == (len(result.history.n_eval), 1)
    assert result.history.n_eval[-1] == result.n_system_evals
    assert result.counts["plane"]["short_circuits"] > 0 and result.counts["plane"]["asa_runs"] > 0
    # All-at-once: the same objectives and constraints directly.
    aao = pymoo_minimize(co.all_at_once_problem(), NSGA2(pop_size=20), ("n_gen", 40), seed=4)
    aao_sums = co.unscale(aao.X).sum(axis=1)
    assert np.all(aao_sums <= 1.0 + 1e-12)
    assert abs(np.median(sums) - np.median(aao_sums)) < 0.06


def test_bad_input_is_a_programming_error():
    # ValueError/TypeError as in scipy and pymoo: the CLI must not print these as a user's mistake
    with pytest.raises(ValueError, match="subject 'a'"):
        Subject("a", variables=[])
    with pytest.raises(TypeError, match="subject 'a': every constraint must be callable"):
        Subject("a", variables=[0], constraints=[1.0])
    with pytest.raises(ValueError, match="outside"):
        CollaborativeOptimization([Subject("a", variables=[3])], [lambda z: z[0]], [(0, 1)])
    with pytest.raises(ValueError, match=r"bounds\[0\]: low 1 must be below high 0"):
        CollaborativeOptimization([Subject("a", variables=[0])], [lambda z: z[0]], [(1, 0)])
    with pytest.raises(ValueError, match="polish"):
        make_co().solve(NSGA2(pop_size=4), ("n_gen", 1), polish=True)


def test_history_counts_the_targets_each_subject_accepts():
    from rlv_mujoco.optim.co import CoHistory

    history = CoHistory(["a", "b"])
    # Three targets, two subjects: J* <= epsilon (1e-4) is accepted, equality included.
    history.record(3, np.array([[0.0, 2e-4], [1e-4, 0.0], [5e-5, 3e-3]]), "system", epsilon=1e-4)
    assert history.consistent == [[1.0, 1.0 / 3.0]]
    assert history.j_max == [[1e-4, 3e-3]] and history.j_min == [[0.0, 0.0]]


def test_progress_follows_the_system_evaluations_and_changes_nothing():
    """``progress(done, total)`` after each generation: the GA's own evaluation count, up to an
    n_eval termination's total; the front is the one found without it."""
    seen = []
    result = make_co(epsilon=1e-4).solve(NSGA2(pop_size=10), ("n_eval", 60), seed=4,
                                         progress=lambda done, total: seen.append((done, total)))
    plain = make_co(epsilon=1e-4).solve(NSGA2(pop_size=10), ("n_eval", 60), seed=4)
    assert [done for done, _ in seen] == list(range(10, 10 * len(seen) + 1, 10))  # one generation each
    assert all(total == 60 for _, total in seen) and seen[-1] == (60, 60)
    assert result.n_system_evals == 60 + len(result.Z)  # and the final front evaluated once more
    np.testing.assert_array_equal(result.Z, plain.Z)
