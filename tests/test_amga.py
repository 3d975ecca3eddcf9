"""AMGA (rlv_mujoco.optim.amga): convergence, constraints, reproducibility, archive rules.

Reference fronts are written out analytically here, not taken from pymoo or from AMGA itself.
"""

import numpy as np
import pytest
from pymoo.core.callback import Callback
from pymoo.core.problem import Problem
from pymoo.indicators.igd import IGD
from pymoo.optimize import minimize
from pymoo.problems import get_problem

from rlv_mujoco.optim.amga import (
    AMGA,
    diversity,
    feasibility_first_ranks,
    nearest_neighbour_truncation,
)


def zdt1_front(n_points=1000):
    """ZDT1's Pareto front: f2 = 1 - sqrt(f1), f1 in [0, 1]."""
    f1 = np.linspace(0.0, 1.0, n_points)
    return np.column_stack([f1, 1.0 - np.sqrt(f1)])


def bnh_front(n_points=2000):
    """BNH's Pareto set (Binh & Korn): x1 = x2 in [0, 3], then x2 = 3 with x1 in [3, 5]."""
    x1 = np.linspace(0.0, 5.0, n_points)
    x2 = np.minimum(x1, 3.0)
    f1 = 4 * x1**2 + 4 * x2**2
    f2 = (x1 - 5) ** 2 + (x2 - 5) ** 2
    return np.column_stack([f1, f2])


def dominates(a, b):
    return np.all(a <= b) and np.any(a < b)


class SmallDisc(Problem):
    """Minimise (x1, x2) on [0, 1]^2 inside a disc of radius 0.1 centred at (0.7, 0.7).

    The disc covers about 3 % of the box, so a random start is mostly infeasible. The Pareto
    front is the lower-left quarter of the circle: |x - c| = 0.1 with x1, x2 <= 0.7.
    """

    centre = np.array([0.7, 0.7])
    radius = 0.1

    def __init__(self):
        super().__init__(n_var=2, n_obj=2, n_ieq_constr=1, xl=0.0, xu=1.0)

    def _evaluate(self, x, out, *args, **kwargs):
        out["F"] = x.copy()
        out["G"] = (((x - self.centre) ** 2).sum(axis=1) - self.radius**2)[:, None]


# ---------------------------------------------------------------------------------------------
# helper functions, against values worked out by hand
# ---------------------------------------------------------------------------------------------


def test_feasibility_first_ranks_by_hand():
    F = np.array(
        [
            [1.0, 1.0],  # feasible, dominated by 1 -> rank 1
            [0.0, 0.5],  # feasible, non-dominated -> rank 0
            [0.5, 0.0],  # feasible, non-dominated -> rank 0
            [-5.0, -5.0],  # would dominate everything, but infeasible (CV 2) -> rank 3
            [9.0, 9.0],  # infeasible with the smaller violation (CV 1) -> rank 2
        ]
    )
    CV = np.array([0.0, 0.0, 0.0, 2.0, 1.0])
    np.testing.assert_array_equal(feasibility_first_ranks(F, CV), [1, 0, 0, 3, 2])


def test_diversity_by_hand():
    F = np.array([[0.0, 1.0], [0.25, 0.75], [0.5, 0.5], [1.0, 0.0]])
    # objective 1: gaps 0.25, 0.25, 0.5 (range 1); objective 2 the same in reverse order.
    # point 1: 0.25 * 0.25 twice = 0.125; point 2: 0.25 * 0.5 twice = 0.25; ends: infinite.
    np.testing.assert_allclose(diversity(F), [np.inf, 0.125, 0.25, np.inf])


def test_nearest_neighbour_truncation_removes_the_crowded_one_and_keeps_extremes():
    f1 = np.array([0.0, 0.1, 0.12, 0.5, 1.0])
    F = np.column_stack([f1, 1.0 - f1])
    # closest pair: 0.1 and 0.12; the other neighbour of 0.1 is 0.0 at 0.1, of 0.12 is 0.0 at
    # 0.12, so 0.1 sits in the more crowded place and goes.
    np.testing.assert_array_equal(nearest_neighbour_truncation(F, 4), [0, 2, 3, 4])
    # down to two: only the two ends (the extremes of both objectives) survive.
    np.testing.assert_array_equal(nearest_neighbour_truncation(F, 2), [0, 4])


# ---------------------------------------------------------------------------------------------
# the algorithm
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_zdt1_small_igd_at_5000_evaluations(seed):
    # NSGA-II (pop 100) sits near IGD 0.1 at this budget (BENCHMARKS.md); AMGA reaches ~0.01.
    res = minimize(get_problem("zdt1"), AMGA(), ("n_eval", 5000), seed=seed)
    assert IGD(zdt1_front())(res.F) < 0.03
    assert res.algorithm.evaluator.n_eval == 5000


def test_zdt1_with_sbx_variation_converges():
    res = minimize(get_problem("zdt1"), AMGA(variation="sbx"), ("n_eval", 5000), seed=4)
    assert IGD(zdt1_front())(res.F) < 0.03


def test_dtlz2_three_objectives_reaches_the_unit_sphere():
    res = minimize(get_problem("dtlz2", n_obj=3), AMGA(), ("n_eval", 4000), seed=1)
    assert res.algorithm.micro_pop == 12  # 4 x n_obj (minimize runs a copy of the algorithm)
    # DTLZ2's front is the positive octant of the unit sphere.
    radius = np.linalg.norm(res.F, axis=1)
    assert np.median(np.abs(radius - 1.0)) < 0.02
    assert np.all(res.F >= -1e-12)
    # spread: every objective runs over most of [0, 1]
    assert np.all(res.F.max(axis=0) > 0.9) and np.all(res.F.min(axis=0) < 0.1)


def test_constraints_mostly_infeasible_start_returns_feasible_front():
    problem = SmallDisc()
    res = minimize(problem, AMGA(), ("n_eval", 3000), seed=2)
    X = res.X
    distance_to_centre = np.linalg.norm(X - SmallDisc.centre, axis=1)
    # all feasible, recomputed here rather than read from res.CV
    assert np.all(distance_to_centre <= SmallDisc.radius + 1e-12)
    # on the front: the boundary circle, lower-left quarter (seeds 1-5: median depth inside
    # the disc 4e-4 to 1e-3, deepest 2e-3 to 7e-3)
    depth = SmallDisc.radius - distance_to_centre
    assert np.median(depth) < 3e-3 and np.max(depth) < 0.015
    assert np.all(X <= SmallDisc.centre + 0.015)
    # spread along the quarter circle, f1 from about 0.6 to 0.7
    assert X[:, 0].min() < 0.61 and X[:, 0].max() > 0.69


@pytest.mark.parametrize("seed", [1, 2])
def test_bnh_constrained_front(seed):
    problem = get_problem("bnh")
    res = minimize(problem, AMGA(), ("n_eval", 3000), seed=seed)
    x1, x2 = res.X[:, 0], res.X[:, 1]
    # constraints of BNH written out here: C1 (x1-5)^2 + x2^2 <= 25, C2 (x1-8)^2 + (x2+3)^2 >= 7.7
    assert np.all((x1 - 5) ** 2 + x2**2 <= 25 + 1e-9)
    assert np.all((x1 - 8) ** 2 + (x2 + 3) ** 2 >= 7.7 - 1e-9)
    front = bnh_front()
    # relative to the front's extent (f1 up to 136, f2 up to 50)
    scale = front.max(axis=0) - front.min(axis=0)
    assert IGD(front / scale)(res.F / scale) < 0.01


def test_result_is_non_dominated_and_feasible():
    res = minimize(get_problem("zdt2"), AMGA(archive_size=30), ("n_eval", 1500), seed=5)
    F = res.F
    assert len(F) <= 30
    assert not any(dominates(F[i], F[j]) for i in range(len(F)) for j in range(len(F)))
    assert np.all(res.CV <= 0.0)


def test_same_seed_same_result_other_seed_other_result():
    problem = get_problem("zdt3")
    first = minimize(problem, AMGA(), ("n_eval", 1500), seed=7).F
    again = minimize(problem, AMGA(), ("n_eval", 1500), seed=7).F
    other = minimize(problem, AMGA(), ("n_eval", 1500), seed=8).F
    np.testing.assert_array_equal(first, again)
    assert first.shape != other.shape or not np.array_equal(first, other)


class RecordArchive(Callback):
    """Archive size after every generation, and the best value of each objective ever evaluated."""

    def __init__(self):
        super().__init__()
        self.archive_sizes = []
        self.best_seen = None
        self.archive_best = []

    def notify(self, algorithm):
        F_new = algorithm.off.get("F")
        best_new = F_new.min(axis=0)
        self.best_seen = best_new if self.best_seen is None else np.minimum(self.best_seen, best_new)
        archive_F = algorithm.solution_archive.get("F")
        self.archive_sizes.append(len(archive_F))
        self.archive_best.append((archive_F.min(axis=0), self.best_seen.copy()))


def test_archive_never_exceeds_its_size_and_keeps_the_extremes():
    recorder = RecordArchive()
    algorithm = AMGA(archive_size=12, initial_pop_size=40)
    minimize(get_problem("zdt1"), algorithm, ("n_eval", 1200), seed=3, callback=recorder)
    assert max(recorder.archive_sizes) == 12
    # ZDT1 is unconstrained: the best f1 and the best f2 ever evaluated are non-dominated
    # extremes, so the truncation must have kept them.
    for archive_best, best_seen in recorder.archive_best:
        np.testing.assert_array_equal(archive_best, best_seen)


def test_budget_is_met_exactly_when_not_a_multiple_of_the_micro_population():
    res = minimize(get_problem("zdt1"), AMGA(), ("n_eval", 1003), seed=1)
    assert res.algorithm.evaluator.n_eval == 1003


@pytest.mark.parametrize(
    "kwargs",
    [
        {"archive_size": 1},
        {"micro_pop": 1},
        {"initial_pop_size": 0},
        {"variation": "pso"},
        {"de_cr": 1.5},
        {"de_f": 0.0},
    ],
)
def test_bad_parameters_raise_value_error(kwargs):
    # a programming error, as pymoo raises it (not an RlvError, the CLI's user mistakes)
    with pytest.raises(ValueError, match="AMGA"):
        AMGA(**kwargs)
