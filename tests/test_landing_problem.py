"""The landing CO (rlv_mujoco.optim.landing_problem): constraints on hand-known designs, J = 0 at
feasible targets, the closest feasible copy of a linear constraint, verification skipping a
candidate that fails for real, the ideal-point order and the IGD."""

import math
import multiprocessing
from pathlib import Path

import numpy as np
import pytest

from rlv_mujoco.config import apply_design, design_vector, load_config
from rlv_mujoco.errors import RlvError
from rlv_mujoco.geometry import geometry, geometry_batch
from rlv_mujoco.optim.landing_problem import (
    build_landing_problem,
    front_igd,
    ideal_point_order,
    solve_all_at_once,
    verify_candidates,
)

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "reference.toml"


@pytest.fixture(scope="module")
def cfg():
    return load_config(CONFIG)


class LinearSurrogates:
    """Stand-in surrogates, linear in the scaled design (so constraint boundaries are planes):
    cond1.a_max = 10 + 80 u(a_x), i.e. a_max <= 50 iff u(a_x) <= 0.5; everything else safe."""

    response_names = ["cond1.a_max", "cond1.s_max", "cond2.a_max", "cond2.s_max", "cond2.c_min"]

    def __init__(self, cfg):
        self.names = list(cfg.design_space)
        self.bounds = np.array([cfg.design_space[n] for n in self.names])

    def predict(self, X):
        U = (np.atleast_2d(X) - self.bounds[:, 0]) / (self.bounds[:, 1] - self.bounds[:, 0])
        n = U.shape[0]
        return {"cond1.a_max": 10.0 + 80.0 * U[:, 0], "cond1.s_max": np.full(n, 0.1),
                "cond2.a_max": np.full(n, 20.0), "cond2.s_max": np.full(n, 0.1),
                "cond2.c_min": np.full(n, 1.0)}


def hand_alpha_deg(a, b):
    # the dead point lies on the ray B -> A: alpha is the angle of BA from the body axis (+y)
    return math.degrees(math.atan2(a[0] - b[0], a[1] - b[1]))


def test_reference_geometry_meets_kinematics(cfg):
    names = list(cfg.design_space)
    base = np.array([list(design_vector(cfg).values())])
    geo = geometry_batch(cfg, names, base)
    a, b = cfg.leg.a, cfg.leg.b
    assert geo["alpha_deg"][0] == pytest.approx(hand_alpha_deg(a, b), abs=1e-9)
    assert geo["alpha_deg"][0] == pytest.approx(8.6274, abs=1e-3)
    assert geo["l_max"][0] == pytest.approx(math.hypot(4.05 - 1.12, -1.10 - 1.75), abs=1e-12)
    # every kinematics constraint of subject 1 holds at the reference design
    problem = build_landing_problem(cfg, LinearSurrogates(cfg), stable={"cond1": True, "cond2": True})
    kinematics = problem.co.subjects[0]
    assert kinematics.name == "kinematics"
    values = kinematics.constraints[0](base[:, list(kinematics.variables)])
    assert np.all(values <= 0)


def test_batch_geometry_equals_scalar_geometry(cfg):
    names = list(cfg.design_space)
    rng = np.random.default_rng(3)
    bounds = np.array([cfg.design_space[n] for n in names])
    X = bounds[:, 0] + rng.random((12, len(names))) * (bounds[:, 1] - bounds[:, 0])
    batch = geometry_batch(cfg, names, X)
    co = geometry_batch(cfg, names, X, "co")  # the optimiser's rounding of the same formulas
    for row, x in enumerate(X):
        # one kinematics: the scalar result is a row of the batch, to the last bit
        single = geometry(apply_design(cfg, dict(zip(names, x))))
        assert batch["valid"][row] == single.valid == co["valid"][row]
        assert batch["alpha_deg"][row] == single.alpha_deg
        assert batch["margin"][row] == single.margin
        assert batch["l_max"][row] == single.l_max
        assert co["alpha_deg"][row] == pytest.approx(single.alpha_deg, rel=1e-15)
        assert co["l_max"][row] == pytest.approx(single.l_max, rel=1e-15)
        assert co["margin"][row] == pytest.approx(single.margin, abs=1e-14)


def test_alpha_violation_is_infeasible_and_subject_finds_a_feasible_copy(cfg):
    problem = build_landing_problem(cfg, LinearSurrogates(cfg), stable={"cond1": True, "cond2": True},
                                    max_evals=400, polish_evals=100)
    names = problem.names
    z = np.array([list(design_vector(cfg).values())])[0]
    z[names.index("a_x")], z[names.index("a_y")], z[names.index("b_y")] = 1.22, 1.40, 0.50
    alpha = hand_alpha_deg((1.22, 1.40), (0.90, 0.50))
    assert alpha == pytest.approx(19.57, abs=0.01) and alpha > cfg.requirements.alpha_max_deg
    kinematics = problem.co.subjects[0]
    local = z[list(kinematics.variables)][None, :]
    assert kinematics.constraints[0](local)[0, 0] > 0  # alpha / alpha_max - 1
    solution = problem.co.solve_subject(0, z)
    assert not solution.short_circuit and solution.j > 0 and solution.feasible
    x = dict(zip([names[i] for i in kinematics.variables], solution.x))
    assert hand_alpha_deg((x["a_x"], x["a_y"]), (cfg.leg.b[0], x["b_y"])) <= 18.0 + 1e-6
    # the reference design is feasible for every subject: J = 0 at once, without ASA
    base = np.array(list(design_vector(cfg).values()))
    for index in range(3):
        s = problem.co.solve_subject(index, base)
        assert s.j == 0.0 and s.short_circuit


def test_dynamics_subject_projects_onto_a_linear_constraint(cfg):
    problem = build_landing_problem(cfg, LinearSurrogates(cfg), stable={"cond1": True, "cond2": True},
                                    max_evals=600, polish_evals=200)
    bounds = problem.bounds
    u = np.full(len(problem.names), 0.5)
    u[0] = 0.8  # a_max = 10 + 80 * 0.8 = 74 > 50: infeasible for subject 2 (cond1)
    z = bounds[:, 0] + u * (bounds[:, 1] - bounds[:, 0])
    solution = problem.co.solve_subject(1, z)
    # closest point of the half-space u0 <= 0.5: move u0 alone by 0.3; J = 0.3^2 / 7
    assert solution.j == pytest.approx(0.3**2 / len(u), rel=0.02)
    u_star = (solution.x - bounds[:, 0]) / (bounds[:, 1] - bounds[:, 0])
    assert u_star[0] == pytest.approx(0.5, abs=0.01)
    np.testing.assert_allclose(u_star[1:], 0.5, atol=0.02)
    # subject 3 (cond2) has nothing against this target
    assert problem.co.solve_subject(2, z).j == 0.0


def test_stability_is_dropped_with_a_note_only_when_always_stable(cfg):
    always = build_landing_problem(cfg, LinearSurrogates(cfg), stable={"cond1": True, "cond2": True})
    assert sum("stable" in note for note in always.notes) == 2
    sometimes = build_landing_problem(cfg, LinearSurrogates(cfg), stable={"cond1": False, "cond2": True})
    assert any("cond1" in note and "verification" in note for note in sometimes.notes)


def test_missing_surrogate_is_a_clear_error(cfg):
    class Partial(LinearSurrogates):
        response_names = ["cond1.a_max"]

    with pytest.raises(RlvError, match="cond1.s_max"):
        build_landing_problem(cfg, Partial(cfg))


def test_all_at_once_front_respects_the_linear_constraint(cfg):
    problem = build_landing_problem(cfg, LinearSurrogates(cfg), stable={"cond1": True, "cond2": True})
    out = solve_all_at_once(problem, n_eval=1500, pop_size=40, seed=2)
    assert len(out["F"]) > 0
    u0 = (out["Z"][:, 0] - problem.bounds[0, 0]) / (problem.bounds[0, 1] - problem.bounds[0, 0])
    assert np.all(u0 <= 0.5 + 1e-9)
    # objective 1 is a_max = 10 + 80 u0, computed independently here
    np.testing.assert_allclose(out["F"][:, 0], 10.0 + 80.0 * u0, rtol=1e-12)


def test_ideal_point_order_and_igd():
    F = np.array([[0.0, 10.0], [1.0, 0.0], [0.4, 4.0]])
    # normalised: (0,1), (1,0), (0.4,0.4): the last is nearest the ideal point (0,0)
    assert list(ideal_point_order(F)) == [2, 0, 1]
    reference = np.array([[0.0, 1.0], [1.0, 0.0]])
    assert front_igd(reference, reference) == pytest.approx(0.0, abs=1e-12)
    assert front_igd(np.array([[0.5, 0.5]]), reference) == pytest.approx(math.sqrt(0.5), rel=1e-12)
    assert math.isnan(front_igd(np.zeros((0, 2)), reference))


def test_verification_skips_a_candidate_that_fails_for_real(cfg):
    names = list(cfg.design_space)
    base = np.array(list(design_vector(cfg).values()))
    Z = np.vstack([base, base])
    Z[0, names.index("p0")] = 4.9e6  # the candidate nearest the ideal point: it will fail
    Z[1, names.index("p0")] = 3.0e6
    F = np.array([[20.0, 3.6], [25.0, 3.9]])  # normalised: (0,0) first, (1,1) second
    calls = []

    def fake_simulator(designed, condition):
        calls.append((designed.damper.p0, condition))
        hard = designed.damper.p0 > 4e6
        return {"a_max": 60.0 if hard else 30.0, "f_max": 1e5, "s_max": 0.12, "c_min": 0.9,
                "stable": True}

    counted = []
    result = verify_candidates(cfg, names, Z, F, simulator=fake_simulator,
                               progress=lambda done, total: counted.append((done, total)))
    assert counted == [(0, 2), (1, 2), (2, 2)]  # each candidate landed, of the two it may try
    assert result.chosen == 1
    first, second = result.tried
    assert first.index == 0 and not first.ok
    assert first.failed == ["cond1.a_max", "cond2.a_max"]
    assert second.ok and second.checks["cond2.c_min"].value == 0.9
    assert second.checks["cond2.c_min"].limit == cfg.requirements.clearance_min
    assert calls == [(4.9e6, "cond1"), (4.9e6, "cond2"), (3.0e6, "cond1"), (3.0e6, "cond2")]


def test_verification_reports_when_no_candidate_passes(cfg):
    names = list(cfg.design_space)
    Z = np.array([list(design_vector(cfg).values())])

    def clearance_too_small(designed, condition):
        return {"a_max": 30.0, "f_max": 1e5, "s_max": 0.12, "c_min": 0.3, "stable": True}

    result = verify_candidates(cfg, names, Z, np.array([[1.0, 1.0]]), simulator=clearance_too_small)
    assert result.chosen is None and result.tried[0].failed == ["cond2.c_min"]


def test_z_follows_the_surrogates_input_order(cfg):
    """A config rebuilt from stored JSON may list [design_space] in another order than the DOE
    (and so the surrogates' columns): Z must follow the surrogates."""

    class Reordered(LinearSurrogates):
        def __init__(self, cfg):
            super().__init__(cfg)
            self.input_names = self.names[::-1]
            self.bounds = self.bounds[::-1]

    surrogates = Reordered(cfg)
    problem = build_landing_problem(cfg, surrogates, stable={"cond1": True, "cond2": True})
    assert problem.names == list(cfg.design_space)[::-1]
    # a_max depends on the first surrogate column (here the last design variable) only
    z = np.array([cfg.design_space[n][0] for n in problem.names])
    z_high = z.copy()
    z_high[0] = cfg.design_space[problem.names[0]][1]
    assert problem.objectives(z)[0, 0] == pytest.approx(10.0)
    assert problem.objectives(z_high)[0, 0] == pytest.approx(90.0)
    assert problem.co.subjects[0].name == "kinematics"
    hard = [problem.names[i] for i in problem.co.subjects[0].variables]
    assert set(hard) == {"a_x", "a_y", "b_y", "c_x", "c_y"}


def test_nearest_consistent_design_backs_off_by_the_margin(cfg):
    from rlv_mujoco.optim.landing_problem import nearest_consistent

    problem = build_landing_problem(cfg, LinearSurrogates(cfg), stable={"cond1": True, "cond2": True})
    bounds = problem.bounds
    u = np.full(len(problem.names), 0.5)
    u[0] = 0.8  # a_max = 74 m/s^2
    z = bounds[:, 0] + u * (bounds[:, 1] - bounds[:, 0])
    # a 4 m/s^2 margin: a_max <= 46, i.e. 10 + 80 u0 <= 46, u0 <= 0.45; nothing else moves
    design, ok = nearest_consistent(problem, z, {"cond1.a_max": 4.0})
    u_star = (design - bounds[:, 0]) / (bounds[:, 1] - bounds[:, 0])
    assert ok
    assert u_star[0] == pytest.approx(0.45, abs=1e-6)
    np.testing.assert_allclose(u_star[1:], 0.5, atol=1e-6)
    # a target that already meets everything is returned as it is
    base = np.array([design_vector(cfg)[n] for n in problem.names])
    same, ok = nearest_consistent(problem, base, {"cond1.a_max": 4.0})
    assert ok and np.array_equal(same, base)


def test_co_on_two_worker_processes_gives_the_serial_result(cfg):
    """Subject solves shared out to spawned workers (the subjects, surrogates included, are
    sent to each worker once) give exactly the serial front: each solve is seeded by its target."""
    from rlv_mujoco.optim.landing_problem import solve_co

    results = {}
    before = set(multiprocessing.active_children())
    for workers in (1, 2):
        problem = build_landing_problem(cfg, LinearSurrogates(cfg), stable={"cond1": True, "cond2": True},
                                        max_evals=60, polish_evals=10, workers=workers)
        with problem.co:
            results[workers] = solve_co(problem, "nsga2", n_eval=160, pop_size=16, seed=3)
        # the worker processes ended with the context: none is left behind
        assert set(multiprocessing.active_children()) - before == set()
    serial, parallel = results[1], results[2]
    assert sum(c["asa_runs"] for c in serial.counts.values()) > 0  # some solves did go to the pool
    np.testing.assert_array_equal(parallel.Z, serial.Z)
    np.testing.assert_array_equal(parallel.F, serial.F)
    np.testing.assert_array_equal(parallel.J, serial.J)
    assert parallel.counts == serial.counts
