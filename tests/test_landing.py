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
    Friction is ideal Coulomb friction with sticking, the law the stepping's stick state stands for
    (docs/friction.md): while the pad slides radially it feels mu(s) F_n against its slip (mu_static
    up to v_static, the STEP to mu_dynamic beyond); when it stops, it stays stuck (phi frozen) as
    long as the friction that holds it stays within mu_static F_n. Each phase is integrated
    separately and ends at an event: the pad stops, or sticking needs more than mu_static F_n.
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

    def dynamics(y, phase):
        """(zdd, phidd, strut, stroke, fn, ft): ``phase`` is "stick" or the slip's sign (+1, -1)."""
        z, phi, zd, phid = y
        length, dl = pillar(phi)
        strut = damper(lock - length, -dl * phid)
        cy = z - veh.cg_height + yb + l * math.cos(phi)
        q, qd = r - cy, -(zd - l * math.sin(phi) * phid)
        fn = max(0.0, c.stiffness * q**c.exponent + cubic(q, 0, 0, c.depth, c.damping) * qd) if q > 0 else 0.0
        q_z = -(big_m + 4 * m) * g + 4 * fn + 4 * m * l * math.cos(phi) * phid**2
        q_phi = 4 * (strut * dl - fn * l * math.sin(phi) + m * g * l * math.sin(phi))  # less friction
        mass = np.array([[big_m + 4 * m, -4 * m * l * math.sin(phi)], [-4 * m * l * math.sin(phi), 4 * (m * l * l + inertia)]])
        if phase == "stick":  # phi held: z alone moves, and friction is what holds phi
            zdd = q_z / mass[0, 0]
            ft = (mass[1, 0] * zdd - q_phi) / (4 * l * math.cos(phi))
            return zdd, 0.0, strut, lock - length, fn, ft
        s = abs(l * math.cos(phi) * phid)
        mu = c.mu_static if s <= c.v_static else (cubic(s, c.v_static, c.mu_static, c.v_dynamic, c.mu_dynamic) if s < c.v_dynamic else c.mu_dynamic)
        ft = -mu * fn * phase
        zdd, phidd = np.linalg.solve(mass, [q_z, q_phi + 4 * ft * l * math.cos(phi)])
        return zdd, phidd, strut, lock - length, fn, ft

    def after_stop(y):
        """The phase that follows the pad at rest: stuck if friction can hold it, else sliding the
        way the unbalanced load pushes it (against the friction that would hold it)."""
        _, _, _, _, fn, ft = dynamics(y, "stick")
        return "stick" if fn > 0 and abs(ft) <= c.mu_static * fn else (-1.0 if ft > 0 else 1.0)

    def lets_go(t, y):
        _, _, _, _, fn, ft = dynamics(y, "stick")
        return c.mu_static * fn - abs(ft)

    def stops(t, y):  # the pad's radial slip speed
        return l * math.cos(y[1]) * y[3]

    lets_go.terminal = stops.terminal = True
    lets_go.direction = -1.0  # the holding friction grows past mu_static F_n

    # Start: strut at lock equilibrium (strut force zero), pad just touching, falling at v_down.
    s_eq = -d.air_area * (d.p0 - d.p_atm) / d.stop_stiffness
    deployed = math.atan2(leg.c[0] - xb, leg.c[1] - yb)
    lo, hi = deployed - 1e-6, deployed + 0.05
    for _ in range(200):  # bisection on the pillar length
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if pillar(mid)[0] < lock - s_eq else (lo, mid)
    phi0 = 0.5 * (lo + hi)
    y, t0, segments = np.array([r + veh.cg_height - yb - l * math.cos(phi0), phi0, -v_down, 0.0]), 0.0, []
    phase = 1.0  # at touchdown the leg folds and its pad starts sliding outward
    while t0 < t_end - 1e-12:
        def rhs(t, y):
            zdd, phidd = dynamics(y, phase)[:2]
            return [y[2], 0.0 if phase == "stick" else y[3], zdd, phidd]

        stops.direction = 0.0 if phase == "stick" else -phase  # the slip comes back through 0
        sol = solve_ivp(rhs, (t0, t_end), y, method="LSODA", rtol=1e-9, atol=1e-11, max_step=2e-5,
                        dense_output=True, events=lets_go if phase == "stick" else stops)
        assert sol.success
        segments.append((t0, sol.t[-1], sol.sol, phase))
        t0, y = sol.t[-1], sol.y[:, -1].copy()
        if phase == "stick":
            _, _, _, _, _, ft = dynamics(y, "stick")
            phase = -1.0 if ft > 0 else 1.0
        else:
            y[3] = 0.0
            phase = after_stop(y)
        assert len(segments) < 1000, "the phases chatter"
    t = np.arange(0, t_end, 1e-5)
    samples = []
    for t_start, t_stop, solution, phase in segments:
        for ti in t[(t >= t_start) & (t < t_stop)]:
            y = solution(ti)
            zdd, _, strut, stroke, _, _ = dynamics(y, phase)
            samples.append((zdd, strut, stroke, y[0] - veh.cg_height))
    samples = np.array(samples)
    return {
        "a_max": np.abs(samples[:, 0]).max(),
        "f_max": samples[:, 1].max(),
        "s_max": samples[:, 2].max(),
        "c_min": samples[:, 3].min(),
        "phases": [p for _, _, _, p in segments],
    }


def test_second_vehicle_matches_independent_two_coordinate_model(reference_cfg):
    cfg = with_overrides(reference_cfg, SECOND_VEHICLE)
    t_end = 0.4
    expected = two_coordinate_landing(cfg, 3.0, t_end)
    got = simulate(cfg, "cond1", timestep=1e-4, duration=t_end, extend=False)
    assert got.s_max > 0.05  # a real stroke, not a bounce off the lock
    assert "stick" in expected["phases"]  # the pads do stick: the stick state is exercised
    # Semi-implicit Euler at 1e-4 s is first-order: about 0.1 % low on the peaks (measured 2026-12-15,
    # with the stick state against ideal Coulomb sticking: a_max -0.12 %, f_max -0.08 %, s_max -0.003 %).
    assert got.a_max == pytest.approx(expected["a_max"], rel=0.005)
    assert got.f_max == pytest.approx(expected["f_max"], rel=0.005)
    assert got.s_max == pytest.approx(expected["s_max"], rel=0.001)
    assert got.c_min == pytest.approx(expected["c_min"], rel=0.0005)


NATIVE_CASES = {  # case: (overrides, condition, duration)
    "cond2": ({}, "cond2", 0.3),
    "droptest": ({}, "droptest", 0.3),
    # a height field: the triangle search under the pads
    "rough": ({"ground": {"kind": "hfield", "size": [6.0, 6.0], "resolution": 0.1, "amplitude": 0.05,
                          "wavelength": 0.5, "seed": 1}}, "cond2", 0.3),
    # leaning 44 deg between legs 0 and 1 it tips and its hull hits the ground at about 2 s
    "hull": ({"conditions.cond1.pitch_deg": 44.0, "conditions.cond1.pitch_heading_deg": 45.0,
              "conditions.cond1.v_vertical": 1.0}, "cond1", 2.2),
    "three legs": ({"vehicle.legs": 3, "conditions.droptest.pad_heights": [0.1, 0.12, 0.08]}, "droptest", 0.3),
}


@pytest.mark.parametrize("case", list(NATIVE_CASES))
def test_compiled_laws_match_the_python_laws(reference_cfg, case):
    """native/laws.c runs the same laws as the Python callbacks (pads and hull on a plane or a
    height field, the stick state, any leg count): the same trajectory, bit for bit on this
    machine (allowing for last-bit libm differences elsewhere)."""
    overrides, condition, duration = NATIVE_CASES[case]
    cfg = with_overrides(reference_cfg, overrides) if overrides else reference_cfg
    python = simulate(cfg, condition, duration=duration, compiled=False, extend=False)
    native = simulate(cfg, condition, duration=duration, compiled=True, extend=False)
    if case == "hull":
        assert np.any(native.trajectory.body_distance < 0.0)
    a, b = python.trajectory.as_arrays(), native.trajectory.as_arrays()
    for name in a:
        np.testing.assert_allclose(b[name], a[name], rtol=1e-9, atol=1e-9, err_msg=name)
    for term in ("dissipated_contact", "stored_friction"):
        assert native.energy[term] == pytest.approx(python.energy[term], rel=1e-9, abs=1e-9)
    assert mujoco.get_mjcb_control() is None and mujoco.get_mjcb_act_bias() is None
