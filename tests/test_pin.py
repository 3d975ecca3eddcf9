"""The metering pin (damper.orifice_profile) and the shock absorber efficiency: the config and its
one-line errors, the profiled law against hand-worked values, the landing with a pin (a constant
pin is orifice_comp bit for bit, native and Python alike; the energy budget closes), the pin's
areas as design variables, and eta on force-stroke curves whose value is known."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from rlv_mujoco import forces
from rlv_mujoco.cli import app
from rlv_mujoco.config import (
    apply_design, check_design_space_used, config_from_dict, design_vector, load_config, parse_overrides,
    with_overrides,
)
from rlv_mujoco.doe.evaluate import evaluate_sample
from rlv_mujoco.errors import ConfigError
from rlv_mujoco.landing import simulate

runner = CliRunner()
PIN = [[0.02, 2.0e-4], [0.10, 6.0e-5], [0.14, 4.0e-5]]  # m, m^2: wide open early, closing


@pytest.fixture(scope="module")
def pinned(reference_cfg):
    return with_overrides(reference_cfg, {"damper.orifice_profile": PIN})


# --- config ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("profile, field, reason", [
    ("[[0.1,1e-4],[0.05,9e-5]]", "damper.orifice_profile[1][0]", "strictly increasing"),
    ("[[0.0,1e-4],[0.1,1e-4],[0.1,9e-5]]", "damper.orifice_profile[2][0]", "strictly increasing"),
    ("[[0.0,1e-4],[0.1,0.0]]", "damper.orifice_profile[1][1]", "must be in (0, 1] m^2, got 0"),
    ("[[0.0,-2e-5],[0.1,1e-4]]", "damper.orifice_profile[0][1]", "must be in (0, 1] m^2"),
    ("[[0.0,1e-4],[0.26,9e-5]]", "damper.orifice_profile[1][0]", "past damper.stroke_limit (0.25 m)"),
    ("[[-0.01,1e-4],[0.1,9e-5]]", "damper.orifice_profile[0][0]", "must be >= 0"),
    ("[[0.0,1e-4]]", "damper.orifice_profile", "at least two"),
    ("[0.0,1e-4]", "damper.orifice_profile[0]", "expected [stroke, area], got 0.0"),
    ("[[0.0,1e-4,2],[0.1,9e-5]]", "damper.orifice_profile[0]", "expected [stroke, area]"),
    ("[[0.0,1e-4],[0.1,\"big\"]]", "damper.orifice_profile[1][1]", "expected a number"),
    ("3e-5", "damper.orifice_profile", "at least two"),
])
def test_bad_profile_exits_2_naming_the_field(reference_path, profile, field, reason):
    result = runner.invoke(app, ["simulate", str(reference_path), "-c", "cond1",
                                 "--set", f"damper.orifice_profile={profile}"])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.output
    assert lines[0].startswith(f"error: {field}:") and reason in lines[0], lines[0]


def test_profile_areas_are_design_variables(pinned):
    raw = json.loads(json.dumps(dict(pinned.raw)))
    raw["design_space"] = {"p0": [2.5e6, 5e6], "orifice_area_0": [1e-4, 3e-4], "orifice_area_2": [2e-5, 8e-5],
                           "orifice_ext": [1e-5, 5e-5]}
    cfg = config_from_dict(raw)
    assert design_vector(cfg) == {"p0": 3.5e6, "orifice_area_0": 2e-4, "orifice_area_2": 4e-5, "orifice_ext": 3e-5}
    changed = apply_design(cfg, {"orifice_area_2": 5e-5, "orifice_area_0": 1.5e-4, "orifice_ext": 2e-5})
    assert changed.damper.orifice_profile == ((0.02, 1.5e-4), (0.10, 6e-5), (0.14, 5e-5))  # strokes stay
    assert changed.damper.orifice_ext == 2e-5
    assert pinned.damper.orifice_profile == tuple(map(tuple, PIN))  # the original is untouched
    check_design_space_used(cfg)  # every variable acts on the landing


@pytest.mark.parametrize("variable, bounds, message", [
    ("orifice_area_3", [1e-5, 1e-4], r"^design_space\.orifice_area_3: damper\.orifice_profile has 3 points"),
    ("orifice_area_1", [0.0, 1e-4], r"^design_space\.orifice_area_1: the low bound is out of range \(an orifice area must be in \(0, 1\]"),
    ("orifice_area_01", [1e-5, 1e-4], r"^design_space\.orifice_area_01: not a design variable"),
])
def test_bad_profile_variables_name_themselves(pinned, variable, bounds, message):
    raw = json.loads(json.dumps(dict(pinned.raw)))
    raw["design_space"] = {variable: bounds}
    with pytest.raises(ConfigError, match=message):
        config_from_dict(raw)


def test_profile_variables_need_a_profile_and_replace_orifice_comp(reference_cfg, reference_path, pinned):
    with pytest.raises(ConfigError, match=r"^design_space\.orifice_area_0: needs damper\.orifice_profile"):
        load_config(reference_path, parse_overrides(["design_space.orifice_area_0=[1e-5,1e-4]"]))
    with pytest.raises(ConfigError, match=r"^design_space\.orifice_area_0: needs damper\.orifice_profile"):
        apply_design(reference_cfg, {"orifice_area_0": 1e-4})
    # the reference design space varies orifice_comp, which a pin leaves unused: a DOE refuses it
    with pytest.raises(ConfigError, match=r"^design_space\.orifice_comp: unused with damper\.orifice_profile"):
        check_design_space_used(pinned)
    check_design_space_used(reference_cfg)


def test_rlv_config_round_trips_a_pin(reference_path, tmp_path):
    overrides = [f"damper.orifice_profile={json.dumps(PIN)}", "design_space={orifice_area_1=[3e-5,1e-4]}"]
    result = runner.invoke(app, ["config", str(reference_path)] + [a for o in overrides for a in ("--set", o)])
    assert result.exit_code == 0, result.output
    assert "orifice_area_1 = [3e-5, 0.0001]" in result.stdout and "# m^2" in result.stdout
    (tmp_path / "printed.toml").write_text(result.stdout)
    expected = load_config(reference_path, parse_overrides(overrides))
    assert load_config(tmp_path / "printed.toml").digest() == expected.digest()


# --- the law ---------------------------------------------------------------------------------------


def test_orifice_area_hand_values(reference_cfg, pinned):
    d = pinned.damper
    strokes = [-0.001, 0.0, 0.02, 0.06, 0.10, 0.13, 0.14, 0.2]
    # constant before the first point and past the last; linear between: at 0.06, halfway from
    # 2e-4 to 6e-5 = 1.3e-4; at 0.13, three quarters from 6e-5 to 4e-5 = 4.5e-5
    expected = [2e-4, 2e-4, 2e-4, 1.3e-4, 6e-5, 4.5e-5, 4e-5, 4e-5]
    np.testing.assert_allclose(forces.orifice_area(strokes, d), expected, rtol=1e-12)
    assert list(forces.orifice_area(strokes, reference_cfg.damper)) == [7.2e-5] * len(strokes)  # no pin


def test_profiled_oil_force_hand_values(pinned):
    d = pinned.damper
    # F_oil = rho oil_area^3 / (2 (cd A)^2) S'|S'|, with rho oil_area^3 / 2 = 850 (7.854e-3)^3 / 2 = 2.0590e-4
    half = 850 * 7.854e-3**3 / 2
    # S = 0.06 (A = 1.3e-4), S' = 2 m/s: 2.0590e-4 / (0.7 * 1.3e-4)^2 * 4 = 99 457 N
    assert forces.oil_force(0.06, 2.0, d) == pytest.approx(half / (0.7 * 1.3e-4) ** 2 * 4, rel=1e-12)
    assert forces.oil_force(0.06, 2.0, d) == pytest.approx(99457, rel=1e-4)
    # S = 0.01 (A = 2e-4, before the first point), S' = 3 m/s: 2.0590e-4 / (1.4e-4)^2 * 9 = 94 546 N
    assert forces.oil_force(0.01, 3.0, d) == pytest.approx(94546, rel=1e-4)
    # S = 0.13 (A = 4.5e-5), S' = 0.5 m/s: 2.0590e-4 / (3.15e-5)^2 / 4 = 51 877 N
    assert forces.oil_force(0.13, 0.5, d) == pytest.approx(51877, rel=1e-4)
    # extension does not go through the pin: orifice_ext = 3e-5 at any stroke (466 890 N at 1 m/s)
    assert forces.oil_force(0.06, -1.0, d) == pytest.approx(-466890, rel=1e-4)
    assert forces.oil_force(0.01, -1.0, d) == forces.oil_force(0.13, -1.0, d)
    # the total adds the air spring, the seal and no stop at S = 0.06
    total = forces.air_force(0.06, d) + half / (0.7 * 1.3e-4) ** 2 * 4 + forces.seal_breakout_force(d) * math.tanh(200)
    assert forces.damper_force(0.06, 2.0, d) == pytest.approx(total, rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(stroke=st.floats(-0.01, 0.3), rate=st.floats(-5.0, 5.0))
def test_scalar_pin_law_matches_vectorised(pinned, stroke, rate):
    law = forces.scalar_damper_law(pinned.damper)
    assert law(stroke, rate) == pytest.approx(float(forces.damper_force(stroke, rate, pinned.damper)),
                                              rel=1e-12, abs=1e-6)


# --- landings --------------------------------------------------------------------------------------

# (0.7 * A)^2 differs in its last bit between libm's pow and a product for this area: a native law
# that squared by multiplication would not give orifice_comp's bits for a constant pin of it.
ODD_AREA = 7.2192e-5


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_constant_pin_is_the_fixed_orifice_bit_for_bit(reference_cfg, compiled):
    assert (0.7 * ODD_AREA) ** 2 != (0.7 * ODD_AREA) * (0.7 * ODD_AREA)
    fixed_cfg = with_overrides(reference_cfg, {"damper.orifice_comp": ODD_AREA})
    pinned_cfg = with_overrides(fixed_cfg, {"damper.orifice_profile": [[0.0, ODD_AREA], [0.07, ODD_AREA],
                                                                        [0.2, ODD_AREA]]})
    fixed = simulate(fixed_cfg, "cond2", duration=0.4, compiled=compiled)
    pinned = simulate(pinned_cfg, "cond2", duration=0.4, compiled=compiled)
    a, b = fixed.trajectory.as_arrays(), pinned.trajectory.as_arrays()
    for name in a:
        assert np.array_equal(a[name], b[name]), name
    fixed_dict, pinned_dict = fixed.to_dict(), pinned.to_dict()
    for key in ("wall_time",):
        fixed_dict.pop(key), pinned_dict.pop(key)
    assert fixed_dict == pinned_dict and fixed.energy == pinned.energy


def test_pin_landing_native_matches_python(pinned):
    python = simulate(pinned, "cond2", duration=0.3, compiled=False)
    native = simulate(pinned, "cond2", duration=0.3, compiled=True)
    a, b = python.trajectory.as_arrays(), native.trajectory.as_arrays()
    for name in a:
        np.testing.assert_allclose(b[name], a[name], rtol=1e-9, atol=1e-9, err_msg=name)


def test_pin_landing_applies_the_profiled_law_and_its_energy_budget_closes(reference_cfg, pinned):
    fixed = simulate(reference_cfg, "cond1")
    landing = simulate(pinned, "cond1")
    traj = landing.trajectory
    # every step's strut force is the profiled law at that step's stroke and rate
    np.testing.assert_allclose(traj.strut_force, forces.damper_force(traj.stroke, traj.stroke_rate, pinned.damper),
                               rtol=1e-12, atol=1e-6)
    # the wide early orifice takes the fixed orifice's early force peak (136 kN at 21 ms) away; the
    # pin closing toward the end of the stroke puts the peak there, and the stroke grows
    early = traj.time < 0.04
    assert traj.strut_force[early].max() < 0.5 * fixed.f_max and landing.t_f_max > 0.08 > fixed.t_f_max
    assert landing.s_max > fixed.s_max
    e = landing.energy
    lost = e["initial"] - e["final"]
    assert abs(lost - e["dissipated_damper"] - e["dissipated_contact"]) < 0.01 * lost
    assert landing.energy_error < 0.01


def test_native_model_refuses_a_pin(pinned, reference_path):
    """MuJoCo's own tendon damper has one coefficient: the native physics path cannot land a pin,
    and says so rather than land the fixed orifice."""
    result = runner.invoke(app, ["simulate", str(reference_path), "-c", "cond1", "--set", "physics.model=native",
                                 "--set", f"damper.orifice_profile={json.dumps(PIN)}"])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: damper.orifice_profile:") and "callbacks" in lines[0]


def test_orifice_ext_is_a_design_variable_that_acts_after_the_peak(reference_cfg):
    """The rebound orifice changes nothing in compression (same peak stroke) and slows the rebound."""
    tight = simulate(apply_design(reference_cfg, {"orifice_ext": 1.5e-5}), "cond1")
    loose = simulate(apply_design(reference_cfg, {"orifice_ext": 6e-5}), "cond1")
    assert tight.s_max == pytest.approx(loose.s_max, rel=1e-3)
    k = int(np.argmax(tight.trajectory.stroke[:, 0]))
    after = slice(k + 1, k + 500)
    assert np.min(tight.trajectory.stroke_rate[after, 0]) > np.min(loose.trajectory.stroke_rate[after, 0])


# --- the shock absorber efficiency -----------------------------------------------------------------


def test_efficiency_of_known_curves():
    t = np.linspace(0.0, math.pi, 20001)  # out to S_max at t = pi/2 and back
    s_max, f0 = 0.15, 1e5
    stroke = s_max * np.sin(t)
    # a force that rises linearly to f0 over the first half of the stroke and stays there:
    # work = f0 s_max / 4 + f0 s_max / 2, eta = 0.75; on the way back it is larger still, and
    # must not count
    force = np.where(t <= math.pi / 2, f0 * np.minimum(2 * stroke / s_max, 1.0), 2 * f0)
    assert forces.shock_absorber_efficiency(stroke, force) == pytest.approx(0.75, rel=1e-6)
    # a rectangle is 1, a spring (triangle) 1/2, and F = f0 sin(pi S / (2 s_max)) is 2/pi
    assert forces.shock_absorber_efficiency(stroke, np.full_like(t, f0)) == pytest.approx(1.0, rel=1e-12)
    assert forces.shock_absorber_efficiency(stroke, f0 * stroke / s_max) == pytest.approx(0.5, rel=1e-6)
    curve = f0 * np.sin(math.pi * stroke / (2 * s_max))
    assert forces.shock_absorber_efficiency(stroke, curve) == pytest.approx(2 / math.pi, rel=1e-6)
    # a start on the lock (stroke below 0) adds nothing to the work nor to the stroke
    on_lock = np.concatenate([[-3e-4, -1e-4], stroke[: len(t) // 2 + 1]])
    held = np.concatenate([[0.0, 2e4], np.full(len(t) // 2 + 1, f0)])
    assert forces.shock_absorber_efficiency(on_lock, held) == pytest.approx(1.0, rel=1e-9)
    assert forces.shock_absorber_efficiency(np.full(5, -1e-4), np.zeros(5)) is None
    with pytest.raises(ValueError):
        forces.shock_absorber_efficiency(stroke, force[:-1])


def test_efficiency_is_reported_per_leg_in_json_and_doe_rows(reference_cfg, reference_path):
    landing = simulate(reference_cfg, "cond2", duration=0.6)
    traj = landing.trajectory
    for i, leg in enumerate(landing.legs):
        assert leg["eta"] == pytest.approx(
            forces.shock_absorber_efficiency(traj.stroke[:, i], traj.strut_force[:, i]), rel=1e-12)
        assert 0.5 < leg["eta"] < 1.0
    strongest = int(np.argmax([leg["f_max"] for leg in landing.legs]))
    assert strongest == 2 and landing.eta == landing.legs[2]["eta"]  # the uphill leg takes f_max
    result = runner.invoke(app, ["simulate", str(reference_path), "-c", "cond1", "--json", "-"])
    data = json.loads(result.stdout)
    assert 0.6 < data["eta"] < 0.7  # the legs agree to rounding
    assert [leg["eta"] for leg in data["legs"]] == pytest.approx([data["eta"]] * 4, rel=1e-12)
    rows = evaluate_sample(dict(reference_cfg.raw), {"p0": 3.0e6}, ["cond1"])
    assert rows[0]["status"] == "ok" and 0.6 < rows[0]["eta"] < 0.8
    assert [rows[0][f"eta_{i}"] for i in range(4)] == pytest.approx([rows[0]["eta"]] * 4, rel=1e-9)  # legs agree to rounding


def test_doe_refuses_orifice_comp_beside_a_pin(pinned, tmp_path):
    from rlv_mujoco.doe import run_doe

    with pytest.raises(ConfigError, match=r"^design_space\.orifice_comp: unused"):
        run_doe(pinned, tmp_path / "doe", samples=4, workers=1)
    assert not (tmp_path / "doe" / "doe.sqlite").exists()


def test_force_stroke_figure(tmp_path):
    from matplotlib.image import imread

    from rlv_mujoco.figures import plot_force_stroke

    t = np.linspace(0.0, math.pi, 400)
    stroke = 0.12 * np.sin(t)
    curves = {"rectangle": (stroke, np.full_like(t, 8e4), 1.0), "spring": (stroke, 1e6 * stroke, None)}
    path = plot_force_stroke(curves, tmp_path / "fs.png")
    assert Path(path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert np.ptp(imread(path)[..., :3]) > 0.5  # something is drawn


def test_table12_carries_the_efficiency_when_the_landings_have_it():
    from rlv_mujoco.optim.landing_problem import Candidate
    from rlv_mujoco.study.steps import comparison
    from rlv_mujoco.study.results import Baseline

    def landings(a_max, eta):
        cond1 = {"a_max": a_max, "f_max": 1e5} | ({} if eta is None else {"eta": eta})
        return {"cond1": cond1, "cond2": {"c_min": 0.8, "s_max": 0.15}}

    geometry = {"alpha_deg": 10.0, "l_max": 4.0, "margin": 0.2}

    def table12(eta_before, eta_after):
        baseline = Baseline(design={}, geometry=geometry, landings=landings(40.0, eta_before))
        chosen = Candidate(index=0, design={}, target={}, repaired=False, checks={}, ok=True, failed=[],
                           geometry=geometry, landings=landings(26.0, eta_after), predicted={})
        return {r["key"]: r for r in comparison(baseline, chosen).table12}

    rows = table12(0.65, 0.78)
    assert rows["eta"]["change_percent"] == pytest.approx(20.0) and rows["eta"]["paper_percent"] is None
    assert rows["eta"]["label"] == "eta cond1"
    assert "eta" not in table12(None, None)  # a study stored before eta was reported: no row


def test_pin_areas_reach_the_dynamics_subjects_of_the_co(pinned):
    """The CO's kinematics subject takes the hard points only; the pin's areas go to both dynamics
    subjects, like orifice_comp did."""
    from rlv_mujoco.optim.landing_problem import build_landing_problem

    raw = json.loads(json.dumps(dict(pinned.raw)))
    raw["design_space"] = {"a_x": [1.05, 1.22], "c_y": [-1.4, -0.9], "orifice_area_0": [5e-5, 2.5e-4],
                           "orifice_area_2": [2e-5, 1e-4]}
    cfg = config_from_dict(raw)

    class Flat:  # stand-in surrogates: every requirement met everywhere
        response_names = ["cond1.a_max", "cond1.s_max", "cond2.a_max", "cond2.s_max", "cond2.c_min"]
        input_names = list(cfg.design_space)

        def predict(self, X):
            n = np.atleast_2d(X).shape[0]
            return {"cond1.a_max": np.full(n, 20.0), "cond1.s_max": np.full(n, 0.1), "cond2.a_max": np.full(n, 20.0),
                    "cond2.s_max": np.full(n, 0.1), "cond2.c_min": np.full(n, 1.0)}

    problem = build_landing_problem(cfg, Flat(), stable={"cond1": True, "cond2": True})
    subjects = {s.name: [problem.names[i] for i in s.variables] for s in problem.co.subjects}
    assert subjects["kinematics"] == ["a_x", "c_y"]
    assert subjects["dynamics_cond1"] == subjects["dynamics_cond2"] == list(cfg.design_space)


def test_pin4_config_is_the_reference_vehicle_with_the_pin(reference_path):
    """configs/pin4.toml (docs/damper.md, "Under the robust requirement") differs from the reference
    only by its pin, its design space and the paper's trade-off held by the robust stage ([robust]):
    the same vehicle, conditions, requirements, dispersion."""
    pin4 = load_config(reference_path.parent / "pin4.toml")
    reference = load_config(reference_path)
    raw, ref_raw = dict(pin4.raw), dict(reference.raw)
    assert raw.pop("robust") == {"hold_baseline_strokes": True, "clearance_drop_max": 0.1241}
    assert set(raw) == set(ref_raw)
    for section in ref_raw:
        if section not in ("damper", "design_space"):
            assert raw[section] == ref_raw[section], section
    damper = dict(raw["damper"])
    profile = damper.pop("orifice_profile")
    assert damper == ref_raw["damper"]
    assert [s for s, _ in profile] == pytest.approx([0.0, 0.16 / 3, 0.32 / 3, 0.16], abs=1e-15)
    assert all(area == reference.damper.orifice_comp for _, area in profile)  # its own design is the baseline
    assert pin4.dispersion is not None and pin4.requirements.failure_probability_max == 0.0027
    names = [f"orifice_area_{j}" for j in range(4)]
    assert list(pin4.design_space) == ["a_x", "a_y", "b_y", "c_x", "c_y", "p0", *names, "orifice_ext"]
    start, ref_start = design_vector(pin4), design_vector(reference)
    assert start == {**{k: ref_start[k] for k in ("a_x", "a_y", "b_y", "c_x", "c_y", "p0")},
                     **{n: 7.2e-5 for n in names}, "orifice_ext": 3.0e-5}


def test_a_boolean_key_stays_a_boolean_through_a_design(reference_path):
    # raw values are made plain numbers; a boolean is a Real too, and once came back 1.0 (refused)
    pin4 = load_config(reference_path.parent / "pin4.toml")
    moved = apply_design(pin4, {**design_vector(pin4), "p0": 4.0e6})
    assert moved.robust.hold_baseline_strokes is True and moved.raw["robust"]["hold_baseline_strokes"] is True
