"""One landing: the reference values of docs/model.md, symmetry, and an independent integration."""

import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rlv_mujoco.config import with_overrides
from rlv_mujoco.errors import GeometryError, SimulationError
from rlv_mujoco.landing import simulate

REFERENCE_COND1 = {"a_max": 34.46, "f_max": 136.6e3, "s_max": 0.1266, "c_min": 0.906}  # docs/model.md


@pytest.fixture(scope="module")
def cond1(reference_cfg):
    return simulate(reference_cfg, "cond1")


@pytest.fixture(scope="module")
def cond2(reference_cfg):
    return simulate(reference_cfg, "cond2")


def test_reference_cond1_within_two_percent(cond1):
    for key, value in REFERENCE_COND1.items():
        assert getattr(cond1, key) == pytest.approx(value, rel=0.02), key
    assert cond1.stable and cond1.energy_error < 0.01


def test_cond1_legs_agree(cond1):
    forces_ = [leg["f_max"] for leg in cond1.legs]
    strokes = [leg["s_max"] for leg in cond1.legs]
    assert max(forces_) / min(forces_) - 1 < 1e-3
    assert max(strokes) / min(strokes) - 1 < 1e-3
    assert cond1.tilt_max_deg < 0.01


def test_cond2_uphill_leg_first_downhill_leg_strokes_most(cond2):
    traj = cond2.trajectory
    # The ground falls toward leg 0 (slope_heading 0), so leg 2 is uphill and touches first.
    first_contact = [int(np.argmax(traj.pad_distance[:, i] <= 0.0)) for i in range(4)]
    assert first_contact[2] == 0 and min(first_contact[0], first_contact[1], first_contact[3]) > 0
    # Drifting downhill, friction at the pads pitches the vehicle toward leg 0: it strokes most.
    strokes = [leg["s_max"] for leg in cond2.legs]
    assert int(np.argmax(strokes)) == 0 and strokes[0] > 1.2 * strokes[2]
    # legs 1 and 3 mirror each other about the plane of motion
    assert strokes[1] == pytest.approx(strokes[3], rel=1e-6)
    assert 0.0 < cond2.tilt_max_deg < 10.0 and cond2.energy_error < 0.01


def test_energy_budget_closes(cond1):
    e = cond1.energy
    assert e["dissipated_damper"] > 0 and e["dissipated_contact"] > 0
    assert abs(e["initial"] - e["final"] - e["dissipated_damper"] - e["dissipated_contact"]) < 0.01 * (
        e["initial"] - e["final"]
    )


def test_invalid_topology_is_not_simulated(reference_cfg):
    cfg = with_overrides(reference_cfg, {"leg.a": [1.2, -0.5, 0.0]})
    with pytest.raises(GeometryError, match="invalid leg topology"):
        simulate(cfg, "cond1")


def test_divergence_is_reported_and_callbacks_removed(reference_cfg):
    # A 1 kg lower mass on the 1e8 N/m lock: omega * dt = 2, past semi-implicit Euler's limit.
    cfg = with_overrides(reference_cfg, {"leg.lower_mass": 1.0})
    with pytest.raises(SimulationError, match=r"unstable at t = 0\.00\d\d s"):
        simulate(cfg, "cond1", duration=0.05)
    assert mujoco.get_mjcb_control() is None and mujoco.get_mjcb_act_bias() is None


def test_too_coarse_timestep_is_caught_by_the_energy_budget(reference_cfg):
    # A ground 5e4 times stiffer stays finite but the budget no longer closes: not trusted.
    cfg = with_overrides(reference_cfg, {"contact.stiffness": 1e12})
    with pytest.raises(SimulationError, match="energy budget"):
        simulate(cfg, "cond1", duration=0.2)


# --- an independent two-coordinate model ----------------------------------------------------------

SECOND_VEHICLE = {
    "vehicle.mass": 4200.0,
    "vehicle.radius": 1.0,
    "vehicle.cg_height": 3.6,
    "leg.a": [0.95, 1.45, 0.0],
    "leg.b": [0.80, 0.20, 0.0],
    "leg.c": [3.40, -0.95, 0.0],
    "leg.lower_mass": 35.0,
    "leg.lower_inertia": 0.08,
    "leg.pad_radius": 0.12,
    "damper.p0": 2.2e6,
    "damper.orifice_comp": 5.5e-5,
    "conditions.cond1.v_vertical": 3.0,
}


def two_coordinate_landing(cfg, v_down, t_end):
    """Symmetric vertical landing as body height z and shell angle phi, by Lagrange's equations.

    Written from docs/model.md alone (nothing from rlv_mujoco but the config values): four identical
    legs, the lower mass m (inertia I) at the shell end C, the pillar A->C carrying the damper,
    the pad a sphere at C on level ground at height 0. phi is the shell angle from straight up.
    """
    veh, leg, d, c = cfg.vehicle, cfg.leg, cfg.damper, cfg.contact
    big_m, m, inertia, g, r = veh.mass, leg.lower_mass, leg.lower_inertia, veh.gravity, leg.pad_radius
    xa, ya, za = leg.a
    xb, yb = leg.b[0], leg.b[1]
    l = math.hypot(leg.c[0] - xb, leg.c[1] - yb)
    lock = math.sqrt((leg.c[0] - xa) ** 2 + (leg.c[1] - ya) ** 2 + za**2)
    seal0 = d.seal_mu * math.pi * d.seal_diameter * d.seal_modulus * d.seal_squeeze / (2 * (1 - d.seal_poisson**2))

    def pillar(phi):
        dx, dy = xb + l * math.sin(phi) - xa, yb + l * math.cos(phi) - ya
        length = math.sqrt(dx * dx + dy * dy + za * za)
        return length, (dx * l * math.cos(phi) - dy * l * math.sin(phi)) / length

    def damper(s, sd):
        air = d.air_area * d.p0 if s <= 0 else d.air_area * d.p0 * (d.v0 / (d.v0 - d.air_area * s)) ** d.gamma
        air -= d.air_area * d.p_atm
        orifice = d.orifice_comp if sd >= 0 else d.orifice_ext
        oil = d.rho * d.oil_area**3 * sd * abs(sd) / (2 * (d.cd * orifice) ** 2)
        stop = d.stop_stiffness * (s - d.stroke_limit) if s > d.stroke_limit else (d.stop_stiffness * s if s < 0 else 0.0)
        return air + oil + seal0 * math.tanh(sd / d.seal_v) + stop

    def cubic(x, x0, h0, x1, h1):
        u = min(max((x - x0) / (x1 - x0), 0.0), 1.0)
        return h0 + (h1 - h0) * u * u * (3 - 2 * u)

    def rhs(t, y, with_force=False):
        z, phi, zd, phid = y
        length, dl = pillar(phi)
        strut = damper(lock - length, -dl * phid)
        cy = z - veh.cg_height + yb + l * math.cos(phi)
        q, qd = r - cy, -(zd - l * math.sin(phi) * phid)
        slip = l * math.cos(phi) * phid  # the pad slides radially as the leg folds
        fn = max(0.0, c.stiffness * q**c.exponent + cubic(q, 0, 0, c.depth, c.damping) * qd) if q > 0 else 0.0
        s = abs(slip)
        if s <= c.v_static:
            mu = -cubic(s, -c.v_static, c.mu_static, c.v_static, -c.mu_static)
        elif s < c.v_dynamic:
            mu = cubic(s, c.v_static, c.mu_static, c.v_dynamic, c.mu_dynamic)
        else:
            mu = c.mu_dynamic
        ft = -mu * fn * math.copysign(1.0, slip) if s > 0 else 0.0
        q_z = -(big_m + 4 * m) * g + 4 * fn + 4 * m * l * math.cos(phi) * phid**2
        q_phi = 4 * (strut * dl - fn * l * math.sin(phi) + ft * l * math.cos(phi) + m * g * l * math.sin(phi))
        mass = np.array([[big_m + 4 * m, -4 * m * l * math.sin(phi)], [-4 * m * l * math.sin(phi), 4 * (m * l * l + inertia)]])
        zdd, phidd = np.linalg.solve(mass, [q_z, q_phi])
        if with_force:
            return zdd, strut, lock - length, z - veh.cg_height
        return [zd, phid, zdd, phidd]

    # Start: strut at lock equilibrium (strut force zero), pad just touching, falling at v_down.
    s_eq = -d.air_area * (d.p0 - d.p_atm) / d.stop_stiffness
    deployed = math.atan2(leg.c[0] - xb, leg.c[1] - yb)
    lo, hi = deployed - 1e-6, deployed + 0.05
    for _ in range(200):  # bisection on the pillar length
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if pillar(mid)[0] < lock - s_eq else (lo, mid)
    phi0 = 0.5 * (lo + hi)
    z0 = r + veh.cg_height - yb - l * math.cos(phi0)
    sol = solve_ivp(rhs, (0, t_end), [z0, phi0, -v_down, 0.0], method="LSODA", rtol=1e-9, atol=1e-11,
                    max_step=2e-5, dense_output=True)
    assert sol.success
    t = np.arange(0, t_end, 1e-5)
    samples = np.array([rhs(ti, sol.sol(ti), with_force=True) for ti in t])
    return {
        "a_max": np.abs(samples[:, 0]).max(),
        "f_max": samples[:, 1].max(),
        "s_max": samples[:, 2].max(),
        "c_min": samples[:, 3].min(),
    }


def test_second_vehicle_matches_independent_two_coordinate_model(reference_cfg):
    cfg = with_overrides(reference_cfg, SECOND_VEHICLE)
    t_end = 0.4
    expected = two_coordinate_landing(cfg, 3.0, t_end)
    got = simulate(cfg, "cond1", timestep=1e-4, duration=t_end)
    assert got.s_max > 0.05  # a real stroke, not a bounce off the lock
    # Semi-implicit Euler at 1e-4 s is first-order: about 0.1 % low on the peaks (measured 2026-12-14).
    assert got.a_max == pytest.approx(expected["a_max"], rel=0.005)
    assert got.f_max == pytest.approx(expected["f_max"], rel=0.005)
    assert got.s_max == pytest.approx(expected["s_max"], rel=0.001)
    assert got.c_min == pytest.approx(expected["c_min"], rel=0.0005)


@pytest.mark.parametrize("condition", ["cond2", "droptest"])
def test_native_laws_match_the_python_laws(reference_cfg, condition):
    """native/laws.c runs the same laws as the Python callbacks: the same trajectory, bit for bit
    on this machine (allowing for last-bit libm differences elsewhere)."""
    python = simulate(reference_cfg, condition, duration=0.3, native=False)
    native = simulate(reference_cfg, condition, duration=0.3, native=True)
    a, b = python.trajectory.as_arrays(), native.trajectory.as_arrays()
    for name in a:
        np.testing.assert_allclose(b[name], a[name], rtol=1e-9, atol=1e-9, err_msg=name)
    assert native.energy["dissipated_contact"] == pytest.approx(python.energy["dissipated_contact"], rel=1e-9)
    assert mujoco.get_mjcb_control() is None and mujoco.get_mjcb_act_bias() is None
