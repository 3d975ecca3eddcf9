"""What the speed work of 2026-12-21 changed, held against references worked out here: the support
points the compiled laws record for the verdict, the vectorised inside test and the settle margin's
shortcut, the caches of the model build, and the native model's default timestep.

Each reference is computed in the test (MuJoCo's kinematics of the recorded states, the exact
overhang, qhull's polygon, a landing at the old, finer timestep), never read from earlier output.
"""

import math

import mujoco
import numpy as np
import pytest

from rlv_mujoco import landing_result, stability
from rlv_mujoco.callback_model import _installed_callbacks
from rlv_mujoco.compiled_laws import _CompiledStepper
from rlv_mujoco.config import apply_design, with_overrides
from rlv_mujoco.geometry import geometry, hard_points, kinematics
from rlv_mujoco.landing import simulate
from rlv_mujoco.native_model import NATIVE_TIMESTEP
from rlv_mujoco.touchdown import GroundFrame, initial_state
from rlv_mujoco.vehicle import TIMESTEP, build, leg_frame

# Drifting at 4 m/s down an 8 deg slope: it tips over its two downhill pads (tests/test_verdicts.py).
TIPPING = {"v_vertical": 2.0, "v_horizontal": 4.0, "heading_deg": 45.0, "slope_deg": 8.0,
           "slope_heading_deg": 45.0, "duration": 1.0}


@pytest.fixture(scope="module")
def tipping_cfg(reference_cfg):
    return with_overrides(reference_cfg, {"conditions.tip": TIPPING})


def _recorded(cfg, condition, every, steps=3000):
    """The compiled laws' records of ``steps`` steps, with the support kept every ``every`` rows."""
    cond = cfg.condition(condition)
    vm = build(cfg, cond)
    ground = GroundFrame(vm)
    data = initial_state(vm, cfg, cond, ground, condition)
    stepper = _CompiledStepper(vm, cfg, cond, steps, geometry(cfg).l_max, ground, support_every=every)
    stepper.bind(data)
    stepper.reserve(steps + 1)
    with _installed_callbacks(stepper.control, stepper.act_bias, []):
        mujoco.mj_step(vm.model, data, nstep=steps)
    return vm, stepper.arrays()


@pytest.mark.parametrize("every", [1, 7, 50])
def test_recorded_support_is_mujocos_kinematics_of_the_recorded_states(tipping_cfg, every):
    vm, rec = _recorded(tipping_cfg, "tip", every)
    rows = np.arange(0, len(rec["qpos"]), every)
    assert rec["support"].shape == (len(rows), tipping_cfg.vehicle.legs + 1, 3)
    scratch = mujoco.MjData(vm.model)
    root = int(vm.model.body_rootid[vm.body])
    for j, row in enumerate(rows):
        scratch.qpos[:] = rec["qpos"][row]
        mujoco.mj_kinematics(vm.model, scratch)
        mujoco.mj_comPos(vm.model, scratch)
        np.testing.assert_array_equal(rec["support"][j, :-1], scratch.site_xpos[list(vm.sites_c)])
        np.testing.assert_array_equal(rec["support"][j, -1], scratch.subtree_com[root])


def test_support_buffer_keeps_its_rows_when_it_grows(reference_cfg):
    """The records grow past their first reserve on an extended run; the support rows kept."""
    vm, rec = _recorded(reference_cfg, "cond2", 50, steps=1200)
    _, longer = _recorded(reference_cfg, "cond2", 50, steps=2400)
    np.testing.assert_array_equal(longer["support"][: len(rec["support"])], rec["support"])


def test_judge_from_the_records_decides_as_from_the_kinematics(tipping_cfg):
    """The verdict from the recorded support is the verdict from MuJoCo's kinematics of each
    sample (the judge's own path, which the native model takes), look by look."""
    every = round(landing_result.TOPPLE_SAMPLE / TIMESTEP)
    vm, rec = _recorded(tipping_cfg, "tip", every, steps=11000)  # it goes over at about 2 s
    judges = [landing_result.Judge(vm, tipping_cfg, GroundFrame(vm), TIMESTEP) for _ in range(2)]
    assert judges[0].sample == every
    seen = []
    for n in range(1000, len(rec["qpos"]) + 1, 1000):  # looked at in chunks, as a run does
        so_far = {k: v[:n] for k, v in rec.items() if k != "support"}
        with_support = judges[0]({**so_far, "support": rec["support"][: -(-n // every)]})
        seen.append(with_support)
        assert with_support == judges[1](so_far)
        for name in ("tipped", "next_sample", "overhang", "hull_min"):
            assert getattr(judges[0], name) == getattr(judges[1], name), name
    assert "tipped" in seen  # the case does reach the interesting branch


def test_inside_support_never_claims_what_the_overhang_denies():
    rng = np.random.default_rng(3)
    rings, cgs = [], []
    for _ in range(400):  # four pads about a circle, jittered, some out of order; the CG anywhere
        angles = np.sort(rng.uniform(0, 2 * math.pi, 4)) if rng.random() < 0.8 else rng.uniform(0, 2 * math.pi, 4)
        radius = rng.uniform(0.5, 3.0, 4)
        rings.append(np.column_stack([radius * np.cos(angles), radius * np.sin(angles), rng.normal(0, 0.1, 4)]))
        cgs.append(np.concatenate([rng.normal(0, 0.8, 2), [5.0]]))
    rings[0] = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)  # the cg on an edge
    cgs[0] = np.array([0.5, 0.5, 5.0])
    inside = stability.inside_support(np.array(rings), np.array(cgs))
    overhangs = np.array([stability.support_overhang(r, c) for r, c in zip(rings, cgs)])
    assert np.all(overhangs[inside] <= 0.0)
    # and it is no mere "False": every CG strictly inside a convex ring in order is recognised
    convex = np.array([stability._convex_ring([(p[0], p[1]) for p in r]) for r in rings])
    assert np.all(inside[convex & (overhangs < 0.0)])
    assert inside.sum() > 50 and (~inside).sum() > 50


def test_settle_margin_over_the_leg_ring_is_qhulls():
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(200):
        angles = np.sort(rng.uniform(0, 2 * math.pi, 4)) + rng.uniform(0, 2 * math.pi)
        pads = np.column_stack([2 * np.cos(angles), 2 * np.sin(angles), rng.normal(0, 0.05, 4)])
        cg = np.array([*rng.normal(0, 0.5, 2), 4.0])
        got = stability.energy_stability_margin(pads, cg, 1e4)
        # the same formula over qhull's polygon, worked out here
        ring = pads[stability.support_polygon(pads)]
        edges, offset = np.roll(ring, -1, axis=0) - ring, cg - ring
        if np.any(edges[:, 0] * offset[:, 1] - edges[:, 1] * offset[:, 0] <= 0.0):
            assert got == 0.0
            continue
        e = edges / np.linalg.norm(edges, axis=1, keepdims=True)
        r_perp = offset - np.sum(offset * e, axis=1, keepdims=True) * e
        rise = np.linalg.norm(r_perp, axis=1) * np.sqrt(np.clip(1.0 - e[:, 2] ** 2, 0.0, 1.0)) - r_perp[:, 2]
        assert got == float(1e4 * max(rise.min(), 0.0))
        checked += 1
    assert checked > 20


def test_cached_geometry_follows_the_design(reference_cfg):
    moved = apply_design(reference_cfg, {"c_x": reference_cfg.leg.c[0] + 0.3})
    for cfg in (reference_cfg, moved, reference_cfg):
        k = kinematics(*hard_points(cfg), cfg.sleeve, pad_radius=cfg.leg.pad_radius)
        geo = geometry(cfg)
        assert geo.l_max == float(k["l_max"][0]) and geo.alpha_deg == float(k["alpha_deg"][0])
        assert geo.margin == float(k["margin"][0])
    assert geometry(moved).l_max != geometry(reference_cfg).l_max


def test_leg_frame_hands_out_copies():
    r, k, t = leg_frame(1, 4)
    np.testing.assert_allclose(t, np.cross(k, r))
    r[:] = 0.0
    assert np.linalg.norm(leg_frame(1, 4)[0]) == pytest.approx(1.0)


# --- the native model's default step ---------------------------------------------------------------


@pytest.mark.parametrize("condition", ["cond1", "cond2"])
def test_native_default_timestep_within_one_percent_of_a_finer_one(reference_cfg, condition):
    """docs/native.md: the native model's default step keeps its peaks within 1 % of those at
    2e-4 s, its default before."""
    cfg = with_overrides(reference_cfg, {"physics.model": "native"})
    default = simulate(cfg, condition, record=False)
    fine = simulate(cfg, condition, record=False, timestep=2e-4)
    assert NATIVE_TIMESTEP > 2e-4 and default.sim_time >= cfg.condition(condition).duration
    assert default.outcome == fine.outcome and default.energy_error < 0.01
    for key in ("a_max", "f_max", "s_max", "c_min", "eta"):
        assert getattr(default, key) == pytest.approx(getattr(fine, key), rel=0.01), key
    assert len(simulate(cfg, condition, duration=0.02, extend=False).trajectory.time) == round(0.02 / NATIVE_TIMESTEP) + 1
