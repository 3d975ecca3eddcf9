"""Force laws against values worked out by hand from docs/model.md's formulas (reference damper)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlv_mujoco import forces


def test_air_spring_hand_values(reference_cfg):
    d = reference_cfg.damper
    # Stroke 0: gauge pressure on the air area, 7.854e-3 * (3.5e6 - 101325).
    assert forces.air_force(0.0, d) == pytest.approx(26693.19, rel=1e-6)
    # v0 = air_area * 0.25, so at S = 0.1 the volume ratio is 0.25 / 0.15 = 5/3.
    assert forces.air_force(0.1, d) == pytest.approx(7.854e-3 * (3.5e6 * (5 / 3) ** 1.1 - 101325), rel=1e-9)
    assert forces.air_force(0.1, d) == pytest.approx(47421.3, rel=1e-4)
    # Below stroke 0 the air force stays at its preload.
    assert forces.air_force(-0.01, d) == pytest.approx(26693.19, rel=1e-6)


def test_oil_damping_switches_orifice(reference_cfg):
    d = reference_cfg.damper
    # 850 * (7.854e-3)^3 / (2 (0.7 * 7.2e-5)^2) = 81 057 N at 1 m/s in compression
    assert forces.oil_force(0.05, 1.0, d) == pytest.approx(81057, rel=1e-4)
    # extension through the smaller orifice 3e-5: 850 * (7.854e-3)^3 / (2 (0.7 * 3e-5)^2)
    assert forces.oil_force(0.05, -1.0, d) == pytest.approx(-466890, rel=1e-4)
    assert forces.oil_force(0.05, 0.5, d) == pytest.approx(81057 / 4, rel=1e-4)  # quadratic


def test_seal_and_stops(reference_cfg):
    d = reference_cfg.damper
    # 0.1 * pi * 0.1 * 5.5e6 * 0.8e-3 / (2 (1 - 0.49^2)) = 90.95 N ("about 90 N", docs/model.md)
    assert forces.seal_breakout_force(d) == pytest.approx(90.95, rel=1e-3)
    assert forces.seal_force(1.0, d) == pytest.approx(90.95, rel=1e-3)  # tanh(100) = 1
    assert forces.seal_force(0.01, d) == pytest.approx(90.95 * math.tanh(1.0), rel=1e-3)
    assert forces.stop_force(0.26, d) == pytest.approx(1e6)  # 1e8 N/m * 0.01 m past the limit
    assert forces.stop_force(-0.001, d) == pytest.approx(-1e5)  # the lock
    assert forces.stop_force(0.1, d) == 0.0


def test_lock_equilibrium_has_zero_force(reference_cfg):
    d = reference_cfg.damper
    s_eq = forces.lock_equilibrium_stroke(d)
    assert s_eq == pytest.approx(-26693.19 / 1e8, rel=1e-6)
    assert abs(forces.damper_force(s_eq, 0.0, d)) < 1e-6


def test_step_function():
    assert forces.step(0.5, 0.0, 0.0, 1.0, 1.0) == pytest.approx(0.5)
    assert forces.step(0.25, 0.0, 0.0, 1.0, 1.0) == pytest.approx(0.25**2 * 2.5)
    assert forces.step(-1.0, 0.0, 2.0, 1.0, 5.0) == 2.0
    assert forces.step(3.0, 0.0, 2.0, 1.0, 5.0) == 5.0


def test_impact_normal_force(reference_cfg):
    c = reference_cfg.contact
    # 2e7 * (1e-3)^1.5 = 632.46 N; damping fully on at depth 1 mm
    assert forces.impact_normal_force(1e-3, 0.0, c) == pytest.approx(632.456, rel=1e-5)
    # half depth: STEP = 0.5 of 1e4, times 0.1 m/s, plus 2e7 * (5e-4)^1.5
    assert forces.impact_normal_force(5e-4, 0.1, c) == pytest.approx(223.607 + 500.0, rel=1e-5)
    assert forces.impact_normal_force(-1e-3, -1.0, c) == 0.0  # apart
    assert forces.impact_normal_force(1e-4, -100.0, c) == 0.0  # never pulls


def test_friction_bands(reference_cfg):
    c = reference_cfg.contact
    mu = lambda s: float(forces.friction_coefficient(s, c))  # noqa: E731
    assert mu(0.0) == pytest.approx(0.0, abs=1e-12)
    assert mu(0.05) == pytest.approx(0.6)
    assert mu(0.025) == pytest.approx(0.4125)  # -STEP(0.025, -0.05, 0.6, 0.05, -0.6), u = 0.75
    assert mu(0.075) == pytest.approx(0.55)  # halfway between 0.6 and 0.5
    assert mu(0.2) == pytest.approx(0.5)
    f = forces.friction_force(np.array([[0.3, -0.4, 0.0]]), np.array([1000.0]), c)
    assert f[0] == pytest.approx([-300.0, 400.0, 0.0])  # 0.5 * 1000 N against v_t
    assert np.all(forces.friction_force(np.zeros((1, 3)), np.array([1000.0]), c) == 0.0)


def test_air_energy_is_the_integral_of_the_air_force(reference_cfg):
    d = reference_cfg.damper
    s = np.linspace(-0.002, 0.2, 20001)
    work = np.concatenate([[0.0], np.cumsum(0.5 * (forces.air_force(s[1:], d) + forces.air_force(s[:-1], d)) * np.diff(s))])
    zero = np.argmin(np.abs(s))
    assert forces.air_energy(s[-1], d) == pytest.approx(work[-1] - work[zero], rel=1e-5)


@settings(max_examples=200, deadline=None)
@given(stroke=st.floats(-0.01, 0.3), rate=st.floats(-5.0, 5.0))
def test_scalar_damper_matches_vectorised(reference_cfg, stroke, rate):
    law = forces.scalar_damper_law(reference_cfg.damper)
    parts = forces.damper_forces(stroke, rate, reference_cfg.damper)
    assert law(stroke, rate) == pytest.approx(float(parts.total), rel=1e-12, abs=1e-6)


@settings(max_examples=200, deadline=None)
@given(q=st.floats(1e-7, 5e-3), rate=st.floats(-2.0, 2.0), slip=st.floats(0.0, 1.0))
def test_scalar_contact_matches_vectorised(reference_cfg, q, rate, slip):
    c = reference_cfg.contact
    normal, mu = forces.scalar_contact_law(c, 0.8)(q, rate, slip)
    assert normal == pytest.approx(float(forces.impact_normal_force(q, rate, c)), rel=1e-12, abs=1e-9)
    assert mu == pytest.approx(float(forces.slip_friction_coefficient(slip, c, 0.8)), rel=1e-12, abs=1e-12)


def test_slip_friction_coefficient(reference_cfg):
    c = reference_cfg.contact
    mu = lambda s: float(forces.slip_friction_coefficient(s, c))  # noqa: E731
    assert mu(0.0) == mu(0.03) == mu(0.05) == pytest.approx(0.6)  # static level while slipping slowly
    assert mu(0.075) == pytest.approx(0.55)  # the paper's STEP from v_static on
    assert mu(0.2) == pytest.approx(0.5)
    assert float(forces.slip_friction_coefficient(0.0, c, 3.0)) == pytest.approx(1.8)


def test_stick_slip_hand_values():
    k, c_t, mu_s = 1e8, 7e4, 0.6
    # Stuck: 1 mm deflection and 0.01 m/s: -1e5 - 700 N along x, within 0.6 * 2e5 N; bristle kept.
    force, bristle = forces.stick_slip_friction([[1e-3, 0.0, 0.0]], [[0.01, 0.0, 0.0]], [2e5], mu_s, [0.55], k, c_t)
    np.testing.assert_allclose(force, [[-100700.0, 0.0, 0.0]])
    np.testing.assert_allclose(bristle, [[1e-3, 0.0, 0.0]])
    # The same with 1e5 N of normal force: 100.7 kN > 60 kN, it slips at 0.55 * 1e5 along the trial
    # force, and the bristle resets to the deflection that carries it: 55 kN / 1e8 N/m.
    force, bristle = forces.stick_slip_friction([[1e-3, 0.0, 0.0]], [[0.01, 0.0, 0.0]], [1e5], mu_s, [0.55], k, c_t)
    np.testing.assert_allclose(force, [[-55000.0, 0.0, 0.0]])
    np.testing.assert_allclose(bristle, [[5.5e-4, 0.0, 0.0]])
    # In 2D: trial (-3, -4) kN against a cap of 0.6 * 5 kN = 3 kN: 0.5 * 5 kN along (-0.6, -0.8).
    force, _ = forces.stick_slip_friction([[3e-5, 4e-5, 0.0]], [[0.0, 0.0, 0.0]], [5e3], mu_s, [0.5], k, c_t)
    np.testing.assert_allclose(force, [[-1500.0, -2000.0, 0.0]])
    # Nothing pressing: no friction, whatever the deflection.
    force, bristle = forces.stick_slip_friction([[1e-3, 0.0, 0.0]], [[1.0, 0.0, 0.0]], [0.0], mu_s, [0.5], k, c_t)
    assert np.all(force == 0.0) and np.all(bristle == 0.0)


@settings(max_examples=200, deadline=None)
@given(dx=st.floats(-1e-3, 1e-3), dy=st.floats(-1e-3, 1e-3), vx=st.floats(-1.0, 1.0), vy=st.floats(-1.0, 1.0),
       normal=st.floats(0.0, 1e5), mu=st.floats(0.3, 0.6))
def test_scalar_stick_slip_matches_vectorised(dx, dy, vx, vy, normal, mu):
    bristle = [dx, dy, 0.0]
    force = forces.scalar_stick_slip(bristle, (vx, vy, 0.0), normal, 0.6, mu, 1e8, 7e4)
    expected, expected_bristle = forces.stick_slip_friction([[dx, dy, 0.0]], [[vx, vy, 0.0]], [normal], 0.6, [mu], 1e8, 7e4)
    np.testing.assert_allclose(force, expected[0], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(bristle, expected_bristle[0], rtol=1e-12, atol=1e-15)
    assert math.hypot(*force) <= 0.6 * normal * (1 + 1e-12) + 1e-9  # never beyond the static cap


def test_stick_constants_by_hand():
    # 50 kg at dt = 2e-4 s: omega = 1 / 2e-4 = 5000 rad/s; k = 50 * 5000^2, c = 0.25 * 2 * 50 * 5000.
    stiffness, damping = forces.stick_constants(50.0, 2e-4)
    assert stiffness == pytest.approx(1.25e9) and damping == pytest.approx(1.25e5)
    assert damping == pytest.approx(0.25 * 2.0 * math.sqrt(stiffness * 50.0))  # a quarter of critical
    # semi-implicit Euler's stability bound for it, (omega dt)^2 + 4 zeta omega dt < 4: 2, half of it
    omega_dt = math.sqrt(stiffness / 50.0) * 2e-4
    assert omega_dt**2 + 4 * 0.25 * omega_dt == pytest.approx(2.0)
