"""The most probable failure point search (rlv_mujoco.robust.mpp) on limit states whose worst
point on the beta-ball is known in closed form, and the robust stage's bookkeeping rules."""

import numpy as np
import pytest
from scipy.stats import norm

from rlv_mujoco.robust.dispersion import to_physical, to_standard
from rlv_mujoco.robust.mpp import most_probable_point, reliability_index, start_points
from rlv_mujoco.robust_design import RobustSettings, _conditions
from rlv_mujoco.errors import RlvError

BETA = 2.78


def _lander(cfg, stroke_of_u):
    """A fake landing: s_max as a function of the condition's standard normals (the other
    responses safe); counts the landings asked for."""
    calls = []

    def land(X):
        U = to_standard(cfg.dispersion, np.asarray(X))
        calls.append(len(U))
        return [{"s_max": float(stroke_of_u(u)), "c_min": 0.9, "a_max": 20.0, "tilt_max_deg": 1.0,
                 "stable": True, "error": None, "modes": []} for u in U]

    return land, calls


def test_reliability_index_is_the_normal_quantile():
    assert reliability_index(0.0027) == pytest.approx(2.78215, abs=1e-5)
    assert norm.sf(reliability_index(0.01)) == pytest.approx(0.01, rel=1e-12)
    with pytest.raises(ValueError):
        reliability_index(0.0)


def test_linear_limit_state_worst_point_is_beta_along_the_gradient(reference_cfg):
    # s_max = 0.12 + 0.01 a.u with a unit: the worst point of the ball is beta * a, s_max there
    # 0.12 + 0.01 beta (FORM is exact for a linear limit state).
    n = len(reference_cfg.dispersion.varied)
    a = np.zeros(n)
    a[0], a[5] = 0.6, 0.8  # v_vertical and pitch_deg
    land, calls = _lander(reference_cfg, lambda u: 0.12 + 0.01 * a @ u)
    start = np.full(n, BETA / np.sqrt(n))
    mpp = most_probable_point(reference_cfg, "stroke", BETA, [start], land=land, maxiter=30)
    assert np.linalg.norm(mpp.u - BETA * a) < 2e-3
    assert mpp.value == pytest.approx(0.12 + 0.01 * BETA, abs=1e-6)
    assert mpp.margin == pytest.approx(0.165 - (0.12 + 0.01 * BETA), abs=1e-6)
    assert mpp.broken is False and mpp.landings == sum(calls)
    # the condition reported is the physical point of u*
    x = to_physical(reference_cfg.dispersion, mpp.u)
    assert mpp.condition["v_vertical"] == pytest.approx(x[0]) and mpp.condition["duration"] == 1.0


def test_a_peak_outside_the_ball_is_approached_along_its_direction(reference_cfg):
    # s_max = 0.2 - 0.01 |u - c|^2 with |c| > beta: the nearest point of the ball to c,
    # beta c / |c|, is the worst one.
    n = len(reference_cfg.dispersion.varied)
    c = np.array([2.0, -1.0, 0.5, 1.5, 0.0, 2.5, -0.5, -1.0])[:n]
    land, _ = _lander(reference_cfg, lambda u: 0.2 - 1e-2 * np.sum((u - c) ** 2))
    mpp = most_probable_point(reference_cfg, "stroke", BETA, [np.zeros(n) + 0.1], land=land, maxiter=40)
    assert np.linalg.norm(mpp.u - BETA * c / np.linalg.norm(c)) < 5e-3
    assert mpp.value == pytest.approx(0.2 - 0.01 * (np.linalg.norm(c) - BETA) ** 2, abs=1e-6)  # 0.188
    assert mpp.broken


def test_exploration_finds_the_higher_of_two_peaks(reference_cfg):
    # two bumps on the sphere; the start sits on the lower one, random sphere points find the other
    n = len(reference_cfg.dispersion.varied)
    low, high = np.zeros(n), np.zeros(n)
    low[0], high[1] = BETA, -BETA

    def stroke(u):
        return 0.10 + 0.03 * np.exp(-np.sum((u - low) ** 2)) + 0.06 * np.exp(-np.sum((u - high) ** 2) / 4)

    land, _ = _lander(reference_cfg, stroke)
    alone = most_probable_point(reference_cfg, "stroke", BETA, [low], land=land, maxiter=20)
    explored = most_probable_point(reference_cfg, "stroke", BETA, [low], land=land, maxiter=20,
                                   explore=256, local_starts=2, seed=3)
    assert alone.value < 0.14 and np.linalg.norm(alone.u - low) < 0.1
    assert explored.value > 0.155 and np.linalg.norm(explored.u - high) < 0.1


def test_a_search_cut_short_answers_with_the_worst_point_it_landed_inside_the_ball(reference_cfg):
    # the linear limit state again, SLSQP stopped after 2 iterations: wherever it ends (inside,
    # or just outside the ball), the answer is the worst landing made inside the ball
    n = len(reference_cfg.dispersion.varied)
    a = np.zeros(n)
    a[0], a[5] = 0.6, 0.8
    asked = []
    land, _ = _lander(reference_cfg, lambda u: 0.12 + 0.01 * a @ u)

    def recording(X):
        asked.extend(to_standard(reference_cfg.dispersion, np.asarray(X)))
        return land(X)

    start = np.full(n, BETA / np.sqrt(n))
    mpp = most_probable_point(reference_cfg, "stroke", BETA, [start], land=recording, maxiter=2)
    inside = [u for u in asked if u @ u <= BETA * BETA * (1 + 1e-6)]
    assert np.linalg.norm(mpp.u) <= BETA * (1 + 1e-6)
    assert mpp.value == pytest.approx(max(0.12 + 0.01 * a @ u for u in inside), abs=1e-9)
    assert mpp.value > 0.12 + 0.01 * a @ start + 1e-3  # it moved on from its start


def test_an_untrusted_landing_counts_as_broken(reference_cfg):
    n = len(reference_cfg.dispersion.varied)

    def land(X):
        return [{"s_max": None, "c_min": None, "a_max": None, "tilt_max_deg": None, "stable": None,
                 "error": "diverged", "modes": ["untrusted"]} for _ in X]

    mpp = most_probable_point(reference_cfg, "stroke", BETA, [np.ones(n)], land=land, maxiter=3)
    assert mpp.broken and mpp.margin == -1.0


def test_start_points_lie_on_the_sphere_and_follow_the_worst_landings(reference_cfg):
    records = [{"v_vertical": 2.75, "v_horizontal": 0.2, "heading_deg": 10.0, "slope_deg": 0.5,
                "slope_heading_deg": 5.0, "pitch_deg": 1.0, "pitch_heading_deg": 20.0, "friction_scale": 1.0,
                "s_max": s} for s in (0.150, 0.190, 0.170)]
    records[1]["v_vertical"] = 3.3
    starts = start_points(reference_cfg, BETA, records, requirement="stroke", count=2)
    assert len(starts) == 2
    assert all(np.linalg.norm(u) == pytest.approx(BETA) for u in starts)
    worst = to_standard(reference_cfg.dispersion, np.array([[records[1][k] for k in (
        "v_vertical", "v_horizontal", "heading_deg", "slope_deg", "slope_heading_deg", "pitch_deg",
        "pitch_heading_deg", "friction_scale")]]))[0]
    assert np.allclose(starts[0], BETA * worst / np.linalg.norm(worst))  # the largest stroke first


def _point(requirement, u, margin, limit):
    return {"requirement": requirement, "u": list(u), "margin": margin, "limit": limit, "beta": BETA,
            "condition": {"v_vertical": 3.0, "duration": 1.0}}


def test_conditions_are_the_broken_points_the_close_ones_merged():
    stroke = _point("stroke", [2.0, 1.0, 0.0], -0.02, 0.165)             # broken by 12 % of its limit
    clearance = _point("clearance", [2.1, 1.1, 0.1], -0.01, 0.5)         # broken by 2 %, close to stroke
    tilt = _point("tilt", [-2.0, 0.0, 1.0], 20.0, 30.0)                  # met
    acceleration = _point("acceleration", [0.0, -2.0, 1.0], -2.0, 50.0)  # broken by 4 %, elsewhere
    tables = _conditions(1, [tilt, clearance, stroke, acceleration], merge_distance=0.5, converged_margin=0.005)
    assert list(tables) == ["r1_stroke", "r1_acceleration"]  # most broken first; clearance merged
    assert tables["r1_stroke"]["v_vertical"] == 3.0 and "round 1" in tables["r1_stroke"]["description"]
    assert _conditions(2, [tilt], merge_distance=0.5, converged_margin=0.005) == {}  # nothing broken: no condition


def test_robust_settings_are_checked():
    with pytest.raises(RlvError, match="robust.rounds"):
        RobustSettings(rounds=0)
    with pytest.raises(RlvError, match="robust.algorithm"):
        RobustSettings(algorithm="ga")
