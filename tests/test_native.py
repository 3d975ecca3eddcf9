"""The native physics path: a model that lands in stock MuJoCo, its mapping, and both paths compared.

The mapping is checked against values worked out here from the config (the polytropic law, the
orifice coefficient, IMPACT's penetration, Coulomb friction) on small MuJoCo models built in the
test, and the whole vehicle against the callback path and against statics (the pads carry the
weight).
"""

import dataclasses
import json
import math

import mujoco
import numpy as np
import pytest
from scipy.optimize import brentq
from typer.testing import CliRunner

from rlv_mujoco import native_model as nm
from rlv_mujoco.cli import app
from rlv_mujoco.config import apply_design, with_overrides
from rlv_mujoco.errors import ConfigError
from rlv_mujoco.landing import compare_paths, simulate

runner = CliRunner()


@pytest.fixture(scope="module")
def native_cfg(reference_cfg):
    return with_overrides(reference_cfg, {"physics.model": "native"})


@pytest.fixture(scope="module")
def mapping(reference_cfg):
    return nm.native_mapping(reference_cfg, reference_cfg.condition("cond1"))


def landed_mass(cfg):
    return cfg.vehicle.mass + cfg.vehicle.legs * cfg.leg.lower_mass


# --- the MJCF lands in MuJoCo alone ------------------------------------------------------------


def test_written_mjcf_lands_on_its_pads_in_plain_mujoco(reference_path, reference_cfg, tmp_path):
    target = tmp_path / "vehicle.xml"
    result = runner.invoke(app, ["model", str(reference_path), "-o", str(target)])
    assert result.exit_code == 0, result.output
    assert mujoco.get_mjcb_control() is None and mujoco.get_mjcb_act_bias() is None
    assert mujoco.get_mjcb_passive() is None

    model = mujoco.MjModel.from_xml_path(str(target))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "cond1"))
    assert data.qvel[2] == pytest.approx(-reference_cfg.conditions["cond1"].v_vertical)
    pads = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"pad{i}") for i in range(4)]
    radius = reference_cfg.leg.pad_radius
    lowest_cg = data.qpos[2]
    for _ in range(int(1.5 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        lowest_cg = min(lowest_cg, data.qpos[2])
    mujoco.mj_forward(model, data)

    # at rest, on its four pads: the ground's normal forces carry the whole landed weight
    assert np.max(np.abs(data.qvel)) < 0.02
    normal = np.zeros(4)
    for k in range(data.ncon):
        force = np.zeros(6)
        mujoco.mj_contactForce(model, data, k, force)
        geoms = set(data.contact[k].geom)
        assert len(geoms & set(pads)) == 1, "only the pads touch the ground"
        normal[pads.index((geoms & set(pads)).pop())] += force[0]
    weight = landed_mass(reference_cfg) * reference_cfg.vehicle.gravity
    assert normal.sum() == pytest.approx(weight, rel=1e-3)
    assert normal == pytest.approx(np.full(4, weight / 4), rel=1e-3)
    # each pad sunk by IMPACT's penetration under a quarter of the weight: (F / k)^(1 / e)
    contact = reference_cfg.contact
    sunk = (weight / 4 / contact.stiffness) ** (1 / contact.exponent)
    heights = np.array([data.geom_xpos[p][2] for p in pads])
    assert radius - heights == pytest.approx(np.full(4, sunk), rel=0.03)
    # and it never went through: the body's bottom stayed above the ground
    assert lowest_cg - reference_cfg.vehicle.cg_height > 0.5


def test_written_mjcf_lands_like_simulate(reference_cfg, native_cfg, tmp_path):
    """The file (6 significant digits) and the in-process model give the same landing."""
    target = tmp_path / "vehicle.xml"
    target.write_text(nm.model_xml(reference_cfg))
    model = mujoco.MjModel.from_xml_path(str(target))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    peak = 0.0
    for _ in range(int(0.1 / model.opt.timestep)):
        before = data.qvel[2]
        mujoco.mj_step(model, data)
        peak = max(peak, abs(data.qvel[2] - before) / model.opt.timestep)
    # at the file's timestep (2e-4 s; the tool's own native landings step at nm.NATIVE_TIMESTEP)
    result = simulate(native_cfg, "cond1", duration=0.1, record=False, timestep=model.opt.timestep)
    assert peak == pytest.approx(result.a_max, rel=2e-3)


def test_written_mjcf_is_dressed_for_a_person_and_its_sensors_say_what_they_read(reference_cfg, tmp_path):
    """A sky, a textured ground, a camera that follows the vehicle; the CG's acceleration and each
    pad's clearance as named sensors, which read what the tool computes (checked here against
    MuJoCo's own state after a step)."""
    target = tmp_path / "vehicle.xml"
    target.write_text(nm.model_xml(reference_cfg))
    model = mujoco.MjModel.from_xml_path(str(target))
    names = {kind: [mujoco.mj_id2name(model, obj, k) for k in range(count)] for kind, obj, count in (
        ("texture", mujoco.mjtObj.mjOBJ_TEXTURE, model.ntex), ("material", mujoco.mjtObj.mjOBJ_MATERIAL, model.nmat),
        ("camera", mujoco.mjtObj.mjOBJ_CAMERA, model.ncam), ("sensor", mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor))}
    assert {"sky", "grid"} <= set(names["texture"]) and "ground" in names["material"]
    assert model.tex_type[names["texture"].index("sky")] == mujoco.mjtTexture.mjTEXTURE_SKYBOX
    ground = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    assert model.geom_matid[ground] == names["material"].index("ground")
    camera = names["camera"].index("track")
    assert model.cam_mode[camera] == mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    assert {"cg_accel", "cg_velocity", "clearance_pad0", "clearance_pad3"} <= set(names["sensor"])
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    read = {name: data.sensor(name).data.copy() for name in ("cg_velocity", "clearance_pad0")}
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "vehicle")
    rotation = data.xmat[body].reshape(3, 3)
    np.testing.assert_allclose(read["cg_velocity"], rotation.T @ data.qvel[0:3], rtol=1e-9, atol=1e-12)
    pad = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "pad0")
    height = data.geom_xpos[pad][2] - model.geom_size[pad][0]  # level ground: the pad sphere's lowest point
    assert read["clearance_pad0"][0] == pytest.approx(height, abs=1e-9)


# --- the mapping, on small models ----------------------------------------------------------------


def air_law(stroke, d):
    """docs/model.md's polytropic air spring, written out here."""
    return d.air_area * (d.p0 * (d.v0 / (d.v0 - d.air_area * stroke)) ** d.gamma - d.p_atm)


def strut_rig(mapping):
    """Site A fixed, C on a 1-D slider along the pillar (positive qpos shortens it): the native
    strut of leg 0 between them, as build_native_spec makes it."""
    spec = mujoco.MjSpec()
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.timestep = 2e-4
    spec.worldbody.add_site(name="A0", pos=[0.0, 0.0, mapping.lock_length])
    body = spec.worldbody.add_body(name="slider", pos=[0.0, 0.0, 0.0])
    body.add_joint(name="slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0.0, 0.0, 1.0])
    body.mass, body.inertia, body.explicitinertial = 50.0, [1.0, 1.0, 1.0], True
    body.add_site(name="C0")
    tendon = spec.add_tendon(name="pillar0")
    tendon.wrap_site("A0")
    tendon.wrap_site("C0")
    spec.add_actuator(name="damper0", target="pillar0", trntype=mujoco.mjtTrn.mjTRN_TENDON)
    nm._strut(spec, 0, mapping)
    nm._set_strut_impedances(spec, spec.compile(), 0, mapping)
    return spec.compile()


def settle(model, data, force, seconds=3.0):
    data.qfrc_applied[0] = force  # pushes the slider toward A: compression
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
        data.qvel[0] *= 0.99  # bleed the oscillation away; the statics is what is checked
    return data.qpos[0]  # the stroke


def test_native_strut_holds_the_polytropic_law(reference_cfg, mapping):
    d = reference_cfg.damper
    model = strut_rig(mapping)
    strokes = []
    for load in (35e3, 60e3, 85e3, 160e3, 250e3):  # the last two on the second cubic
        data = mujoco.MjData(model)
        strokes.append(settle(model, data, load))
        assert 0.0 < strokes[-1] < mapping.air_end_stroke
        assert air_law(strokes[-1], d) == pytest.approx(load, rel=0.02), load
    assert strokes[-1] > strokes[-2] > mapping.air_fit_stroke
    # below the preload the strut rests on its lock: stroke -(preload - load) / stop stiffness
    preload = d.air_area * (d.p0 - d.p_atm)
    data = mujoco.MjData(model)
    stroke = settle(model, data, 10e3)
    assert stroke == pytest.approx(-(preload - 10e3) / d.stop_stiffness, rel=0.01)


def test_native_orifice_is_the_compression_orifice(reference_cfg, mapping):
    d = reference_cfg.damper
    model = strut_rig(mapping)
    data = mujoco.MjData(model)
    data.qpos[0] = 0.05
    forces = []
    for rate in (0.0, 2.0, -2.0):  # stroke rate: compression positive
        data.qvel[0] = rate
        mujoco.mj_forward(model, data)
        forces.append(-data.qfrc_passive[0])  # the spring and damper push the slider back
    coefficient = d.rho * d.oil_area**3 / (2 * (d.cd * d.orifice_comp) ** 2)
    assert forces[1] - forces[0] == pytest.approx(coefficient * 4.0, rel=1e-9)
    assert forces[2] - forces[0] == pytest.approx(-coefficient * 4.0, rel=1e-9)  # symmetric: not orifice_ext


def pad_rig(mapping, cfg):
    """One footpad (the lower mass, no rotation) above the ground, with leg 0's two contacts."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 2e-4
    spec.option.gravity = [0.0, 0.0, -cfg.vehicle.gravity]
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = nm._stick_impratio()
    spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 1], contype=0, conaffinity=0)
    foot = spec.worldbody.add_body(name="foot0", pos=[0.0, 0.0, cfg.leg.pad_radius])
    for axis in ([1, 0, 0], [0, 1, 0], [0, 0, 1]):
        foot.add_joint(type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis)
    foot.mass, foot.inertia, foot.explicitinertial = cfg.leg.lower_mass, [1.0, 1.0, 1.0], True
    foot.add_geom(name="pad0", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[cfg.leg.pad_radius, 0, 0],
                  contype=0, conaffinity=0)
    nm._ground_pairs(spec, 0, mapping, cfg.leg.pad_radius)
    nm._set_contact_impedances(spec, spec.compile(), 0, mapping)
    return spec.compile()


def contact_forces(model, data):
    total = np.zeros(3)
    for k in range(data.ncon):
        force = np.zeros(6)
        mujoco.mj_contactForce(model, data, k, force)
        total += force[:3]
    return total  # normal, tangential (contact frame), summed over the pad's contacts


@pytest.mark.parametrize("load", [15e3, 60e3, 150e3])
def test_native_contact_follows_impact(reference_cfg, mapping, load):
    c = reference_cfg.contact
    model = pad_rig(mapping, reference_cfg)
    data = mujoco.MjData(model)
    data.xfrc_applied[1] = [0, 0, -load, 0, 0, 0]
    for _ in range(10000):
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    weight = reference_cfg.leg.lower_mass * reference_cfg.vehicle.gravity
    penetration = -data.qpos[2]  # the slider starts with the pad touching
    # IMPACT's spring at rest: k q^e = load + weight
    assert c.stiffness * penetration**c.exponent == pytest.approx(load + weight, rel=0.02)
    assert contact_forces(model, data)[0] == pytest.approx(load + weight, rel=1e-3)
    # pressing in at 0.5 m/s adds IMPACT's full damping (past its depth): c * 0.5
    data.qvel[2] = -0.5
    mujoco.mj_forward(model, data)
    assert contact_forces(model, data)[0] - (load + weight) == pytest.approx(c.damping * 0.5, rel=0.02)


def test_native_friction_is_coulomb_at_mu_dynamic(reference_cfg, mapping):
    model = pad_rig(mapping, reference_cfg)
    data = mujoco.MjData(model)
    data.xfrc_applied[1] = [0.8 * 60e3, 0, -60e3, 0, 0, 0]  # pushed sideways beyond mu * load
    for _ in range(5000):
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    assert data.qvel[0] > 1.0  # sliding
    normal, *tangential = contact_forces(model, data)
    assert math.hypot(*tangential) / normal == pytest.approx(reference_cfg.contact.mu_dynamic, rel=2e-3)


# --- bad input ------------------------------------------------------------------------------------


def test_an_exponent_the_impedance_cannot_follow_is_refused(native_cfg):
    # the config's own range stops exponents below 1; a config built in code can still hold one
    soft = dataclasses.replace(native_cfg, contact=dataclasses.replace(native_cfg.contact, exponent=0.7))
    with pytest.raises(ConfigError) as error:
        simulate(soft, "cond1", duration=0.01)
    message = str(error.value)
    assert message.startswith("contact.exponent") and "k q^0.7" in message and "\n" not in message


@pytest.mark.parametrize("overrides, needle", [
    ({"physics.air_fit_stroke": 0.3}, "physics.air_fit_stroke"),
    ({"physics.air_fit_stroke": 0.24}, "physics.air_fit_stroke"),  # the cubic cannot follow it there
    ({"ground.kind": "hfield", "ground.amplitude": 0.05}, "ground.kind"),
])
def test_what_cannot_be_mapped_is_a_one_line_error(reference_cfg, overrides, needle):
    cfg = with_overrides(reference_cfg, {"physics.model": "native", **overrides})
    with pytest.raises(ConfigError) as error:
        simulate(cfg, "cond1", duration=0.01)
    message = str(error.value)
    assert message.startswith(needle) and "\n" not in message


def test_bad_physics_model_on_the_command_line(reference_path):
    result = runner.invoke(app, ["simulate", str(reference_path), "-c", "cond1", "--set", "physics.model=fast"])
    assert result.exit_code == 2 and "physics.model" in result.stderr and "Traceback" not in result.output


# --- the two paths ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def compared(reference_cfg):
    return {name: compare_paths(reference_cfg, name, record=False) for name in ("cond1", "cond2")}


def test_native_cond1_within_one_percent_of_the_callbacks(compared):
    differences = compared["cond1"].differences()
    for key in ("a_max", "f_max", "s_max", "c_min"):
        assert abs(differences[key]) < 0.01, key
    native = compared["cond1"].native
    assert native.stable and native.energy_error < 0.01 and not native.notes


def test_native_cond2_peaks_within_two_percent(compared):
    differences = compared["cond2"].differences()
    for key in ("a_max", "f_max", "s_max", "c_min"):
        assert abs(differences[key]) < 0.02, key
    e = compared["cond2"].native.energy
    assert e["dissipated_damper"] > 0 and e["dissipated_contact"] > 0


def test_native_simulation_installs_no_callbacks(native_cfg, monkeypatch):
    installed = []
    monkeypatch.setattr(mujoco, "set_mjcb_control", lambda f: installed.append(f))
    monkeypatch.setattr(mujoco, "set_mjcb_act_bias", lambda f: installed.append(f))
    result = simulate(native_cfg, "cond1", duration=0.05, extend=False)
    assert installed == [] and result.trajectory.time.shape == (round(0.05 / nm.NATIVE_TIMESTEP) + 1,)
    # not settled after 50 ms: extended like the callback path, by EXTENSION_CHUNK steps at a time
    extended = simulate(native_cfg, "cond1", duration=0.05, record=False)
    assert extended.sim_time > 0.05 and extended.outcome in ("settled", "unsettled")


def test_rollout_batch_matches_single_landings(native_cfg):
    designs = [{"p0": 3.0e6}, {"p0": 4.5e6, "c_x": 4.2}, {"a_y": -5.0}]  # the last: no valid topology
    short = with_overrides(native_cfg, {"conditions.cond1.duration": 0.12})
    rows = nm.rollout_landings(short, designs, ["cond1"], threads=2)
    assert [row["status"] for row in rows] == ["ok", "ok", "failed"]
    assert "topology" in rows[2]["error"] or "design" in rows[2]["error"]
    for design, row in zip(designs[:2], rows):
        single = simulate(apply_design(short, design), "cond1", record=False)
        for key in ("a_max", "f_max", "s_max", "c_min"):
            assert row[key] == pytest.approx(getattr(single, key), rel=1e-12), key


def test_compare_command_writes_json_and_figure(reference_path, tmp_path):
    data, figure = tmp_path / "c.json", tmp_path / "c.png"
    result = runner.invoke(app, ["compare", str(reference_path), "-c", "cond1", "--set",
                                 "conditions.cond1.duration=0.08", "--json", str(data), "--plot", str(figure)])
    assert result.exit_code == 0, result.output
    summary = json.loads(data.read_text())
    assert set(summary) >= {"condition", "callbacks", "native", "difference", "mapping"}
    assert summary["native"]["a_max"] / summary["callbacks"]["a_max"] - 1 == pytest.approx(
        summary["difference"]["a_max"])
    assert figure.stat().st_size > 10_000


def test_stroke_beyond_the_air_fit_is_noted(native_cfg):
    soft = {"damper.p0": 2.2e6, "damper.orifice_comp": 2e-4, "conditions.cond1.v_vertical": 5.0}
    result = simulate(with_overrides(native_cfg, soft), "cond1", record=False)
    end = nm.native_mapping(with_overrides(native_cfg, soft)).air_end_stroke
    assert result.s_max > end and any("air spring" in note for note in result.notes)


def test_lock_equilibrium_has_zero_native_strut_force(mapping):
    force = nm.strut_force(mapping, mapping.lock_stroke, 0.0, -mapping.stop_stiffness * mapping.lock_stroke)
    assert abs(float(force)) < 1e-6 * mapping.air[0]
    # brentq on the hand-written balance gives the same rest stroke
    rest = brentq(lambda s: mapping.air[0] + mapping.air[1] * s + mapping.stop_stiffness * s, -1e-2, 0.0)
    assert mapping.lock_stroke == pytest.approx(rest, rel=1e-4)
