"""Landing verdicts at the edges: settle or tip, the hull on the ground, the contact normal, fine
height fields, the stick state, drops from any height, footpads that do not reach, any leg count.

Each test states the failure it guards against (found on 2026-12-15) and checks against values
worked out by hand or against the same landing at a finer timestep, never against earlier output.
"""

import math

import numpy as np
import pytest

from rlv_mujoco import landing, landing_result
from rlv_mujoco.config import apply_design, with_overrides
from rlv_mujoco.doe.evaluate import evaluate_sample
from rlv_mujoco.errors import ConfigError, SimulationError
from rlv_mujoco.geometry import geometry
from rlv_mujoco.landing import simulate
from rlv_mujoco.touchdown import _tilt_quat

# Drifting at 4 m/s between legs 0 and 1 down an 8 deg slope: 20 deg of tilt at 1 s, and still
# turning over the two downhill pads.
TIPPING = {"v_vertical": 2.0, "v_horizontal": 4.0, "heading_deg": 45.0, "slope_deg": 8.0,
           "slope_heading_deg": 45.0}
# Issue 21's case near the tipping boundary: 2.4 m/s between legs 0 and 1 down a 10 deg slope. It
# coasts up onto its two downhill pads and its centre of mass creeps over their edge at 3.96 s
# (29.7 deg from the vertical, the CG moving at 0.07 m/s); its hull hits the ground at 9.6 s.
SLOW_TIP = {"v_vertical": 2.0, "v_horizontal": 2.4, "heading_deg": 45.0, "slope_deg": 10.0,
            "slope_heading_deg": 45.0}


def _with_condition(cfg, name, duration=1.0, **values):
    return with_overrides(cfg, {f"conditions.{name}": {**values, "duration": duration}})


# --- 1. settle or tip ---------------------------------------------------------------------------


@pytest.mark.parametrize("duration", [1.0, 4.0])
def test_tipping_verdict_does_not_depend_on_the_duration(reference_cfg, duration):
    # Before 2026-12-15: stable at 1 s (20 deg), tipped at 2 s (30.6 deg) and 4 s (67.5 deg).
    cfg = _with_condition(reference_cfg, "tip", duration, **TIPPING)
    result = simulate(cfg, "tip", record=False)
    assert result.outcome == "tipped" and not result.stable
    if duration == 1.0:  # extended, and stopped soon after it began to go over
        assert 1.0 < result.sim_time <= 1.0 + 2 * landing.EXTENSION_CHUNK + 1.0
    assert result.to_dict()["outcome"] == "tipped"


@pytest.mark.parametrize("duration", [1.0, 4.0, 12.0])
def test_slow_tip_has_one_verdict_at_any_duration(reference_cfg, duration):
    # Before 2026-12-21: unsettled and "stable" at 1 s (29.7 deg at the 4 s cap), tipped at 4 s (the
    # 30 deg limit passed at 4.5 s), tipped at 12 s lying at 112 deg. Now the centre of mass
    # passing outside the pads' polygon while moving out decides it, whenever the run looks.
    cfg = _with_condition(reference_cfg, "tip", duration, **SLOW_TIP)
    result = simulate(cfg, "tip", record=False)
    assert (result.outcome, result.stable) == ("tipped", False)
    # decided as it goes over (before its hull reaches the ground), not at a cap on the run
    assert result.sim_time == pytest.approx(max(duration, 4.0))


def test_extended_native_records_keep_every_row(reference_cfg):
    # The native stepping's records grow as a run is extended (they used to be allocated for the
    # longest run up front): the slow tip, extended from 1 s to 4 s, records the same trajectory as
    # the Python callbacks, row for row.
    import mujoco

    cfg = _with_condition(reference_cfg, "tip", 1.0, **SLOW_TIP)
    native = simulate(cfg, "tip", compiled=True)
    python = simulate(cfg, "tip", compiled=False)
    assert native.sim_time == python.sim_time == pytest.approx(4.0)
    a, b = python.trajectory.as_arrays(), native.trajectory.as_arrays()
    assert len(b["qpos"]) == round(4.0 / 2e-4) + 1
    for name in a:
        np.testing.assert_allclose(b[name], a[name], rtol=1e-9, atol=1e-9, err_msg=name)
    assert mujoco.get_mjcb_control() is None


def test_a_landing_that_neither_settles_nor_tips_is_unsettled_and_not_stable(reference_cfg):
    # 0.1 s after touchdown the struts are still compressing; without extension it cannot be judged.
    # Before 2026-12-21 such a landing was called stable.
    result = simulate(reference_cfg, "cond1", duration=0.1, extend=False, record=False)
    assert result.outcome == "unsettled" and not result.stable
    assert result.sim_time == pytest.approx(0.1)


def test_a_landing_still_undecided_at_the_cap_is_unsettled(reference_cfg, monkeypatch):
    # The slow tip goes over at 3.96 s: capped at 2 s it is neither settled nor tipped.
    monkeypatch.setattr(landing_result, "EXTENSION_LIMIT", 2.0)  # run_limit reads it there
    cfg = _with_condition(reference_cfg, "tip", 1.0, **SLOW_TIP)
    result = simulate(cfg, "tip", record=False)
    assert (result.outcome, result.stable) == ("unsettled", False)
    assert result.sim_time == pytest.approx(2.0)


def test_reference_landings_settle_in_their_duration(reference_cfg):
    for condition in ("cond1", "cond2", "droptest"):
        result = simulate(reference_cfg, condition, record=False)
        assert result.outcome == "settled" and result.stable, condition
        assert result.sim_time == pytest.approx(1.0)  # no extension: their cost is unchanged


def test_settled_past_the_tipping_limit_is_tipped(reference_cfg):
    # cond2 comes to rest on its 2 deg slope with its axis 3.9 deg from the vertical (measured):
    # with a tipping limit of 3 deg that is a landing the requirements call tipped.
    strict = with_overrides(reference_cfg, {"requirements.tipping_limit_deg": 3.0})
    result = simulate(strict, "cond2")
    assert 3.0 < result.trajectory.tilt_deg[-1] < 5.0
    assert (result.outcome, result.stable) == ("tipped", False)


def test_support_overhang_by_hand():
    from rlv_mujoco.stability import support_overhang

    # A square of pads at (+-1, +-1): the plumb line's foot inside is minus its distance to the
    # nearest edge; outside, its distance beyond the edge line it is furthest past.
    square = [[1, 1, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0]]
    assert support_overhang(square, [0, 0, 5]) == pytest.approx(-1.0)
    assert support_overhang(square, [0.25, -0.5, 5]) == pytest.approx(-0.5)
    assert support_overhang(square, [1.5, 0.2, 5]) == pytest.approx(0.5)
    # Any order of the points (clockwise, crossed) is the same polygon.
    assert support_overhang(square[::-1], [1.5, 0.2, 5]) == pytest.approx(0.5)
    assert support_overhang([square[0], square[2], square[1], square[3]], [1.5, 0.2, 5]) == pytest.approx(0.5)
    # A diamond (pads on the axes at 1 m, the reference's shape): beyond the edge x + y = 1 by
    # (x + y - 1) / sqrt(2).
    diamond = [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]]
    assert support_overhang(diamond, [0.8, 0.8, 3]) == pytest.approx(0.6 / math.sqrt(2))
    # Two pads span no polygon.
    assert support_overhang(square[:2], [0, 0, 0]) == math.inf


def test_energy_stability_margin_by_hand():
    from rlv_mujoco.stability import energy_stability_margin

    # A square of pads at (+-1, +-1, 0), the centre of mass 2 m above its middle: tipping over an
    # edge lifts it from 2 m to sqrt(1 + 4) m.
    square = [[1, 1, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0]]
    assert energy_stability_margin(square, [0, 0, 2], 1000.0) == pytest.approx(1000.0 * (math.sqrt(5) - 2))
    # Off centre by 0.5 m toward +x: the nearest edge (x = 1) is 0.5 m away.
    assert energy_stability_margin(square, [0.5, 0, 2], 1000.0) == pytest.approx(1000.0 * (math.sqrt(4.25) - 2))
    # Outside the polygon, or no polygon (two pads): nothing holds it.
    assert energy_stability_margin(square, [1.5, 0, 2], 1000.0) == 0.0
    assert energy_stability_margin(square[:2], [0, 0, 2], 1000.0) == 0.0


def test_tilt_is_measured_from_the_vertical_by_hand():
    # A body leaning 30 deg toward heading 0 has its axis at (sin 30, 0, cos 30); turned back to
    # 1 deg it is 1 deg from the vertical, though 29 deg from where it started (before 2026-12-21
    # tilt was measured from the first state's axis and said 29); on its side, 90.
    qpos = np.zeros((3, 7))
    for row, pitch in zip(qpos, (30.0, 1.0, 90.0)):
        row[3:7] = _tilt_quat(pitch, 0.0)
    np.testing.assert_allclose(landing.body_axis(qpos)[0], [0.5, 0.0, math.sqrt(3) / 2], atol=1e-12)
    np.testing.assert_allclose(landing.tilt_deg(qpos), [30.0, 1.0, 90.0], rtol=1e-9)
    np.testing.assert_allclose(landing.tilt_deg(qpos, landing.body_axis(qpos[:1])[0]), [0.0, 29.0, 60.0],
                               rtol=1e-9, atol=1e-6)


def test_pitched_touchdown_that_rights_itself_is_settled(reference_cfg):
    # Touching down pitched 30 deg toward leg 0, it lands on leg 0's pad, leans on to 32.5 deg,
    # then rights itself onto all four pads and comes to rest 1.1 deg from the vertical (measured).
    # Before 2026-12-21: "tipped", its tilt (37.2 deg from the initial axis) past the 30 deg limit.
    cfg = _with_condition(reference_cfg, "righting", v_vertical=1.0, pitch_deg=30.0, pitch_heading_deg=0.0)
    result = simulate(cfg, "righting")
    tilt = result.trajectory.tilt_deg
    assert tilt[0] == pytest.approx(30.0, rel=1e-9)  # from the vertical: the condition's pitch
    assert tilt[-1] < 2.0
    assert (result.outcome, result.stable) == ("settled", True)
    assert result.tilt_max_deg == pytest.approx(tilt.max()) and result.tilt_max_deg > 30.0


# --- 2. the hull on the ground ------------------------------------------------------------------


LEAN = {"v_vertical": 1.0, "pitch_deg": 44.0, "pitch_heading_deg": 45.0}  # between legs 0 and 1


@pytest.fixture(scope="module")
def lean(reference_cfg):
    # Leaning 44 deg between legs 0 and 1 at touchdown, it turns over its two pads and its top rim
    # hits the ground at about 1.94 s, 7 m/s down at the CG, then comes to rest on the two pads and
    # the top of its hull.
    cfg = _with_condition(reference_cfg, "lean", **LEAN)
    return cfg, simulate(cfg, "lean", duration=12.0, extend=False)


def test_tipped_vehicle_rests_on_its_hull(lean):
    # Before 2026-12-15 the hull had no contact and fell through the ground.
    cfg, result = lean
    traj = result.trajectory
    assert result.outcome == "tipped" and result.c_min < 0.0  # the hull touched the ground
    assert np.linalg.norm(traj.qvel[-1, 0:3]) < 1e-3  # at rest
    top = traj.body_distance[-1, 1]  # the top rim's lowest point
    assert -1e-3 < top < 0.0  # resting on it, a static penetration deep, not below the ground
    assert traj.qpos[-1, 2] > 1.0  # the centre of mass stays well above the ground
    # At rest the hull's force is its spring's, k q, with k worked out by hand from the vehicle:
    # the lightest mass a rim point presents, 1 / (1/6000 + (4.5^2 + 1.225^2)/75000) = 2189.74 kg,
    # ringing at 800 rad/s (docs/ground_contact.md): k = 2189.74 * 800^2 = 1.4014e9 N/m.
    k = 800.0**2 / (1 / 6000.0 + (4.5**2 + 1.225**2) / 75000.0)
    normal = traj.body_contact_force[-1, 1] @ traj.ground_normal
    assert normal == pytest.approx(k * -top, rel=1e-6)
    veh = cfg.vehicle
    weight = (veh.mass + veh.legs * cfg.leg.lower_mass) * veh.gravity
    last = slice(-round(1.0 / 2e-4), None)  # averaged over the last second
    supported = traj.contact_force[last, :, 2].sum(axis=1) + traj.body_contact_force[last, :, 2].sum(axis=1)
    assert supported.mean() == pytest.approx(weight, rel=1e-3)


def test_hull_hits_the_ground_stiffly_and_does_not_bounce(lean):
    # Before 2026-12-21 the hull had the footpads' soft, lightly damped law: the top rim went 235 mm
    # into the ground at 2.55 MN and threw the CG from 2.64 m back up to 5.1 m. Now it stops within
    # millimetres (measured 5.7 mm) and stays down.
    cfg, result = lean
    traj = result.trajectory
    assert -traj.body_distance.min() < 0.010
    first = int(np.argmax(traj.body_distance.min(axis=1) < 0.0))  # the hull's first touch
    assert 1.9 < traj.time[first] < 2.0
    # From then on the hull stays on the ground (measured: its nearer rim at most 11.5 mm up, as
    # the vehicle rocks on it) and the CG rises no more than the pads' own rebound lifts it
    # (measured 0.17 m, from 1.99 m: the soft law's bounce was 2.5 m).
    assert traj.body_distance[first:].min(axis=1).max() < 0.02
    assert traj.qpos[first:, 2].max() < traj.qpos[first, 2] + 0.25
    # The hull's normal force on its rim never pulls, and the energy budget closes to 1 %.
    assert traj.body_contact_force[:, :, 2].min() >= 0.0
    assert result.energy_error < 0.01


def test_clearance_watches_the_whole_hull(reference_cfg):
    # Lying on its side the bottom rim is far from the ground but the hull is not: c_min is the
    # smaller of the two rims' distances, by hand for a plane.
    axis = np.array([[1.0, 0.0, 0.0]])  # the axis along the ground
    cg = np.array([[0.0, 0.0, 1.0]])  # 1 m above it
    clearance = landing.rim_clearance(reference_cfg, cg, axis, np.array([0.0, 0.0, 1.0]))
    assert clearance[0] == pytest.approx(1.0 - reference_cfg.vehicle.radius)
    upright = landing.rim_clearance(reference_cfg, np.array([[0.0, 0.0, 5.0]]), np.array([[0.0, 0.0, 1.0]]),
                                    np.array([0.0, 0.0, 1.0]))
    assert upright[0] == pytest.approx(5.0 - reference_cfg.vehicle.cg_height)


# --- 3. the contact normal -----------------------------------------------------------------------


@pytest.mark.parametrize("ground", [None, {"kind": "hfield", "size": [6.0, 6.0], "resolution": 0.1}])
def test_soft_ground_pushes_even_with_the_pad_centre_below_it(reference_cfg, ground):
    # contact.stiffness 5e5: the pad sinks 0.17 m, its centre 0.15 m down goes below the surface.
    # Before, the normal (C minus the nearest ground point) flipped, the force pulled, it diverged.
    overrides = {"contact.stiffness": 5e5} | ({"ground": ground} if ground else {})
    result = simulate(with_overrides(reference_cfg, overrides), "cond1", duration=2.0, extend=False)
    traj = result.trajectory
    assert traj.pad_distance.min() < -reference_cfg.leg.pad_radius  # the centre went below the surface
    assert traj.contact_force[:, :, 2].min() >= 0.0  # never pulls
    # In its last half second it stands on the soft ground (bobbing a little): on average the
    # pads sink as deep as 4 k q^1.5 = weight says, by hand.
    c, veh = reference_cfg.contact, reference_cfg.vehicle
    weight = (veh.mass + veh.legs * reference_cfg.leg.lower_mass) * veh.gravity
    q = (weight / 4 / 5e5) ** (1 / c.exponent)
    last = slice(-round(0.5 / 2e-4), None)
    assert -traj.pad_distance[last].mean(axis=0) == pytest.approx(np.full(4, q), rel=0.01)


# --- 4. height fields of any cell size ----------------------------------------------------------


@pytest.mark.parametrize("resolution", [0.1, 0.02, 0.01])
def test_flat_height_field_of_any_cell_size_is_the_plane(reference_cfg, resolution):
    # Before: at 0.02 m cells 3.1 mm off in pad distance and 3.3 % in a_max; at 0.01 m the pads
    # fell through.
    plane = simulate(reference_cfg, "cond1", duration=0.3, extend=False)
    # 4.5 m: the pads (4.05 m out) land on the map
    flat = with_overrides(reference_cfg, {"ground": {"kind": "hfield", "size": [4.5, 4.5], "resolution": resolution}})
    field = simulate(flat, "cond1", duration=0.3, extend=False)
    for key in ("a_max", "f_max", "s_max", "c_min"):
        assert getattr(field, key) == pytest.approx(getattr(plane, key), rel=1e-9), key
    np.testing.assert_allclose(field.trajectory.pad_distance, plane.trajectory.pad_distance, rtol=0, atol=1e-9)


def test_height_field_distance_by_hand():
    from rlv_mujoco.terrain import HeightMap, TerrainGrid

    # A ridge: heights 0 except a middle column at 1 m (cells 1 m). Over x in [-1, 1] the surface
    # is a tent z = 1 - |x| (along y constant, except at the map's edges in y).
    heights = np.zeros((5, 3))
    heights[:, 1] = 1.0
    grid = TerrainGrid(HeightMap(heights, 1.0, 2.0))
    # Above the crest: straight down, normal up.
    dist, normal = grid.distance(0.0, 0.0, 3.0, 5.0)
    assert dist == pytest.approx(2.0) and normal == pytest.approx((0.0, 0.0, 1.0))
    # Beside the tent at (0.5, 0, 1.5): the face x + z = 1 is (0.5 + 1.5 - 1)/sqrt(2) away, its
    # foot (0, 0, 1) on the crest, along (1, 0, 1)/sqrt(2).
    dist, normal = grid.distance(0.5, 0.0, 1.5, 5.0)
    assert dist == pytest.approx(1.0 / math.sqrt(2)) and normal == pytest.approx((1 / math.sqrt(2), 0.0, 1 / math.sqrt(2)))
    # Under the surface at (0.5, 0, 0.3): 0.2 m below the face, negative, the normal still outward.
    dist, normal = grid.distance(0.5, 0.0, 0.3, 5.0)
    assert dist == pytest.approx(-0.2 / math.sqrt(2)) and normal == pytest.approx((1 / math.sqrt(2), 0.0, 1 / math.sqrt(2)))


# --- 5. friction: stable, and standing still -------------------------------------------------------

KEYS = ("a_max", "f_max", "s_max", "c_min")
ROUGH = {"kind": "hfield", "size": [6.0, 6.0], "resolution": 0.1, "amplitude": 0.05, "wavelength": 0.5, "seed": 0}


@pytest.mark.parametrize("case", ["friction_scale 3", "rough 0.05 m / 0.5 m"])
@pytest.mark.parametrize("condition", ["cond1", "cond2"])
def test_hard_cases_converge_in_the_timestep(reference_cfg, case, condition):
    # Before: at friction_scale 3 the low-slip friction damper was too stiff for dt = 2e-4 s
    # (cond2 f_max 4 % off its dt/4 value, a_max +12 % in another measure) and the 5 % budget passed.
    overrides = {f"conditions.{condition}.friction_scale": 3.0} if case.startswith("friction") else {"ground": ROUGH}
    cfg = with_overrides(reference_cfg, overrides)
    coarse = simulate(cfg, condition, duration=0.6, extend=False, record=False)
    fine = simulate(cfg, condition, timestep=5e-5, duration=0.6, extend=False, record=False)
    for key in KEYS:
        assert getattr(coarse, key) == pytest.approx(getattr(fine, key), rel=0.01), key


def test_vehicle_stands_still_below_the_friction_angle(reference_cfg):
    # Set down at rest on a 2 deg slope (friction angle atan(0.6) = 31 deg). Before, the pads crept
    # downhill at about 2 mm/s for as long as the run lasted.
    cfg = _with_condition(reference_cfg, "stand", 5.0, v_vertical=0.0, slope_deg=2.0)
    traj = simulate(cfg, "stand", extend=False).trajectory
    second = round(1.0 / 2e-4)
    # where the pads are, along the ground, on average over each second (the vehicle sways a little)
    pads = [traj.hard_points[k * second:(k + 1) * second, 2, :, 0:2].mean(axis=0) for k in (2, 3, 4)]
    assert np.abs(pads[1] - pads[0]).max() < 1e-5 and np.abs(pads[2] - pads[1]).max() < 1e-5


def test_stick_energy_is_in_the_budget(reference_cfg):
    cfg = _with_condition(reference_cfg, "stand", 2.0, v_vertical=0.0, slope_deg=2.0)
    result = simulate(cfg, "stand", record=False)
    e = result.energy
    assert e["stored_friction"] > 0.0  # the stuck pads hold the slope's pull in their stick springs
    assert abs(e["initial"] - e["final"] - e["dissipated_damper"] - e["dissipated_contact"]) < 0.01 * (
        e["initial"] - e["final"]
    )


def test_energy_check_refuses_a_run_one_percent_off(reference_cfg):
    # dt = 3e-3 s: a_max 5 % high, the budget 1.2 % off. The 5 % check of before let it through.
    with pytest.raises(SimulationError, match=r"energy budget .* off by 1\.\d % \(limit 1 %\)"):
        simulate(reference_cfg, "cond1", timestep=3e-3, duration=0.5, extend=False)


# --- 6. drops from any height ----------------------------------------------------------------------


def test_drop_from_twelve_metres_starts_at_twelve_metres(reference_cfg):
    # Before: mj_geomDistance is capped at 10 m, so a 12 m drop started 18 m up.
    cfg = with_overrides(reference_cfg, {"conditions.droptest.pad_heights": [12.0] * 4})
    result = simulate(cfg, "droptest")
    traj = result.trajectory
    np.testing.assert_allclose(traj.pad_distance[0], 12.0, atol=1e-9)
    touch = int(np.argmax(traj.pad_distance.min(axis=1) < 0.0)) * 2e-4
    assert touch == pytest.approx(math.sqrt(2 * 12.0 / reference_cfg.vehicle.gravity), abs=1e-3)  # free fall
    assert result.sim_time > 1.0 and result.outcome == "settled"  # it fell past its 1 s and landed


def test_landing_that_never_touches_says_so(reference_cfg):
    # Before 2026-12-15: a 100 m drop in 1 s touched nothing and came back "stable". Run for its
    # 1 s alone it still touches nothing and says so; extended, it falls for sqrt(2 * 100 / 9.81)
    # = 4.5 s, lands (bottoming its struts) and settles.
    cfg = with_overrides(reference_cfg, {"conditions.droptest.pad_heights": [100.0] * 4})
    with pytest.raises(SimulationError, match="no footpad touched the ground"):
        simulate(cfg, "droptest", record=False, extend=False)
    result = simulate(cfg, "droptest", record=False)
    assert result.outcome == "settled" and result.sim_time > math.sqrt(2 * 100.0 / reference_cfg.vehicle.gravity)


# --- 7. footpads that do not reach below the body ----------------------------------------------


def test_footpad_above_the_bottom_is_refused(reference_cfg):
    # Before: leg.c = [4.05, 3.0, 0] was "valid" and landed with c_min -3055 mm.
    with pytest.raises(ConfigError, match=r"^leg\.c\[1\]: the deployed footpad must reach below"):
        with_overrides(reference_cfg, {"leg.c": [4.05, 3.0, 0.0]})
    design = apply_design(reference_cfg, {"c_y": 3.0})  # a DOE sample: an invalid design
    geo = geometry(design)
    assert not geo.valid and geo.reason.startswith("leg.c[1]")
    rows = evaluate_sample(dict(reference_cfg.raw), {"c_y": 3.0}, ["cond1"])
    assert rows[0]["status"] == "failed" and rows[0]["geometry_valid"] is False
    assert "footpad must reach below" in rows[0]["error"]
    # The pad sphere's lowest point just below the bottom is accepted.
    assert geometry(apply_design(reference_cfg, {"c_y": 0.1})).valid


# --- 8. any leg count ----------------------------------------------------------------------------


@pytest.mark.parametrize("legs", [3, 6])
def test_vehicle_with_other_leg_counts_lands_and_balances(reference_cfg, legs):
    cfg = with_overrides(reference_cfg, {"vehicle.legs": legs, "conditions.droptest.pad_heights": [0.1] * legs})
    result = simulate(cfg, "cond1", duration=4.0, extend=False)
    traj = result.trajectory
    assert result.outcome == "settled" and len(result.legs) == legs
    assert max(leg["f_max"] for leg in result.legs) / min(leg["f_max"] for leg in result.legs) - 1 < 1e-6
    # Legs evenly spaced: leg i's pad at azimuth i * 360 / legs.
    pads = traj.hard_points[0, 2]
    azimuth = np.degrees(np.arctan2(pads[:, 1], pads[:, 0])) % 360
    np.testing.assert_allclose(azimuth, np.arange(legs) * 360 / legs, atol=1e-9)
    # At rest (averaged over the last second's small sway) the ground carries the weight, and each
    # shell is in moment balance about its hinge B: strut force along A->C, ground force and the
    # lower mass's weight at C (by hand, from the hard points).
    veh, leg = cfg.vehicle, cfg.leg
    last = slice(-round(1.0 / 2e-4), None)
    weight = (veh.mass + legs * leg.lower_mass) * veh.gravity
    assert traj.contact_force[last, :, 2].sum(axis=1).mean() == pytest.approx(weight, rel=1e-3)
    a, b, c = (traj.hard_points[-1, j] for j in range(3))
    ground = traj.contact_force[-1] + np.array([0.0, 0.0, -leg.lower_mass * veh.gravity])
    along = (c - a) / np.linalg.norm(c - a, axis=1, keepdims=True)
    radial = (b - traj.qpos[-1, 0:3])[:, :2]  # the body stays upright: its axis is vertical
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    hinge = np.column_stack([-radial[:, 1], radial[:, 0], np.zeros(legs)])  # the leg's t = k x r
    arm = c - b
    strut = -np.einsum("ij,ij->i", np.cross(arm, ground), hinge) / np.einsum("ij,ij->i", np.cross(arm, along), hinge)
    np.testing.assert_allclose(traj.strut_force[-1], strut, rtol=2e-3)


def test_leg_counts_outside_three_to_eight_are_refused(reference_cfg):
    for legs in (2, 9):
        with pytest.raises(ConfigError, match=r"vehicle\.legs: must be in \[3, 8\]"):
            with_overrides(reference_cfg, {"vehicle.legs": legs, "conditions.droptest.pad_heights": [0.1] * legs})
