"""The native physics path: the landing carried by stock MuJoCo alone, no callbacks.

The callback path (landing.py) applies the paper's laws from this process at every step, so its
MJCF cannot land anywhere else. Here the same vehicle (vehicle.build_spec) carries MuJoCo's own
mechanisms instead, derived from the config (docs/native.md has the mapping and its limits):

- air spring: the pillar tendon's polynomial spring (a cubic fit of the polytropic law), a second
  tendon's spring slack until the first fit's end (the rise toward the stroke limit), and the
  preload as a constant-force actuator (affine bias) on the pillar;
- orifice: the pillar's polynomial damping, the v|v| term of the compression orifice;
- seal: the pillar's friction loss; lock and bottoming: the pillar's length limits;
- footpad: a body on a ball joint at C, its rolling friction holding it flat on the ground;
- ground: two contact pairs per pad (elliptic cones, Coulomb mu_dynamic), one whose impedance
  curve is fitted to IMPACT's k q^e, one with IMPACT's damping ramped over its depth.

Contacts, limits and the seal are soft constraints at a small impedance d. Their force is then
(aref - a1) / R, with R = (1 - d) / d * diagApprox and a1 the constraint's acceleration: given
direct (negative) solref values it is a spring-damper in newtons, whatever d, plus an added mass
d / (1 - d) / diagApprox (a fraction of a kilogram here). diagApprox is MuJoCo's compile-time
inverse weight of the body or tendon, read from the compiled model.

"Native" means MuJoCo's own mechanisms; the callback path's laws compiled in C (native/laws.c)
are another thing. Landings run through ``mujoco.rollout`` (C threads, no Python per step), one
or many at a time.
"""

from __future__ import annotations
import time
from dataclasses import dataclass, field, replace
from typing import Sequence

import mujoco
import numpy as np
from mujoco import rollout

from .config import Condition, Config, apply_design
from .errors import ConfigError, GeometryError, RlvError, SimulationError
from .geometry import geometry
from .landing_result import (
    EXTENSION_CHUNK, Judge, LandingResult, Trajectory, body_axis, build_result, cg_acceleration, run_length,
    run_limit, tilt_deg,
)
from .native_mapping import (  # the mapping's public names, importable from here as before
    AIR_END_FRACTION, AIR_FIT_ERROR_LIMIT, AIR_FIT_POINTS, CONTACT_FIT_ERROR_LIMIT, CONTACT_FIT_POINTS,
    CONTACT_LOAD_FACTOR, PENALTY_IMPEDANCE, NativeMapping, contact_spring_energy, contact_spring_force,
    design_contact_load, impedance_ratio, native_mapping, penalty_solref, strut_force,
)
from .touchdown import GroundFrame, initial_state as landing_initial_state
from .vehicle import TIMESTEP, VehicleModel, build_spec, vehicle_model

__all__ = [
    "NativeVehicle", "build_native_spec", "build_native", "touchdown", "run_rollout", "landing_result",
    "simulate_native", "model_xml", "rollout_landings", "hull_distances", "ROLLOUT_CHUNK", "NATIVE_TIMESTEP",
    # the mapping (rlv_mujoco.native_mapping), importable from here as before
    "AIR_END_FRACTION", "AIR_FIT_ERROR_LIMIT", "AIR_FIT_POINTS", "CONTACT_FIT_ERROR_LIMIT", "CONTACT_FIT_POINTS",
    "CONTACT_LOAD_FACTOR", "PENALTY_IMPEDANCE", "NativeMapping", "contact_spring_energy", "contact_spring_force",
    "design_contact_load", "impedance_ratio", "native_mapping", "penalty_solref", "strut_force",
]

# s, the native model's default step: its peaks within 1 % of those at 2e-4 s (its default until
# 2026-12-21) on every landing of benchmarks/native_settings.py, at 0.6 of the cost (docs/native.md)
NATIVE_TIMESTEP = 4e-4
STICK_IMPEDANCE = 0.9  # d of the pad friction rows: sticking is near-hard, as in MuJoCo's default
ROLL_MARGIN = 30.0  # rolling friction of the footpads, in units of the moment sliding friction puts on them
SHELL_MASS_FRACTION = 1e-3  # of the lower mass, left on the shell when the footpad takes the rest
PAIRS_PER_PAD = 2  # the contact spring and the contact damper
# Sensors per leg: the pillar's length and rate and its limits' force, the pad's ground distance,
# its contacts (these fields of each) and the world positions of A, B, C; read back by name.
CONTACT_FIELDS = (  # MuJoCo writes them in its enum order: keep this one
    ("found", mujoco.mjtConDataField.mjCONDATA_FOUND, 1),
    ("force", mujoco.mjtConDataField.mjCONDATA_FORCE, 3),
    ("dist", mujoco.mjtConDataField.mjCONDATA_DIST, 1),
    ("normal", mujoco.mjtConDataField.mjCONDATA_NORMAL, 3),
    ("tangent", mujoco.mjtConDataField.mjCONDATA_TANGENT, 3),
    ("linvel", mujoco.mjtConDataField.mjCONDATA_LINVEL, 3),
)
_DISTANCE_CUTOFF = 0.5  # m, as the callback path caps its pad distances


# --- the MuJoCo model -----------------------------------------------------------------------------


@dataclass(frozen=True)
class NativeVehicle:
    """A compiled native model, its mapping and where its sensors write."""

    vm: VehicleModel
    mapping: NativeMapping
    sensors: dict  # sensor name -> slice of sensordata

    @property
    def model(self) -> mujoco.MjModel:
        return self.vm.model

    def xml(self) -> str:
        return self.vm.spec.to_xml()


def _stick_impratio() -> float:
    # R_friction = R_normal / impratio: this makes the friction rows' impedance STICK_IMPEDANCE
    # where the normal rows' is PENALTY_IMPEDANCE.
    return (1.0 - PENALTY_IMPEDANCE) / PENALTY_IMPEDANCE * STICK_IMPEDANCE / (1.0 - STICK_IMPEDANCE)


def _flat(impedance: float) -> list[float]:
    return [impedance, impedance, 0.001, 0.5, 2.0]


def _add_sensors(spec: mujoco.MjSpec, legs: int) -> None:
    obj, sensor = mujoco.mjtObj, mujoco.mjtSensor
    contact_bits = sum(1 << int(field) for _, field, _ in CONTACT_FIELDS)
    for i in range(legs):
        for name, kind in (("length", sensor.mjSENS_TENDONPOS), ("rate", sensor.mjSENS_TENDONVEL),
                           ("limit", sensor.mjSENS_TENDONLIMITFRC)):
            spec.add_sensor(name=f"{name}{i}", type=kind, objtype=obj.mjOBJ_TENDON, objname=f"pillar{i}")
        spec.add_sensor(name=f"distance{i}", type=sensor.mjSENS_GEOMDIST, objtype=obj.mjOBJ_GEOM,
                        objname=f"pad{i}", reftype=obj.mjOBJ_GEOM, refname="ground", cutoff=_DISTANCE_CUTOFF)
        # both contacts (the spring's and the damper's: num 2, by distance: reduce 1) of pad i
        spec.add_sensor(name=f"contact{i}", type=sensor.mjSENS_CONTACT, objtype=obj.mjOBJ_GEOM,
                        objname=f"pad{i}", reftype=obj.mjOBJ_GEOM, refname="ground",
                        intprm=[contact_bits, 1, PAIRS_PER_PAD])
        for point in "ABC":
            spec.add_sensor(name=f"{point}{i}pos", type=sensor.mjSENS_FRAMEPOS, objtype=obj.mjOBJ_SITE,
                            objname=f"{point}{i}")


def _strut(spec: mujoco.MjSpec, i: int, mapping: NativeMapping) -> None:
    """Leg i's pillar as a MuJoCo tendon: spring, damper, seal, limits; the preload actuator."""
    tendon = spec.tendon(f"pillar{i}")
    _, c1, c2, c3 = mapping.air
    # MuJoCo's tendon spring pushes -x (k + p0 x + p1 x^2) with x = length - springlength = -S
    tendon.stiffness = [c1, -c2, c3]
    tendon.springlength = [mapping.lock_length, mapping.lock_length]
    # and its damper -v (b + p0 |v| + p1 v^2) with v = -S': the orifice's S'|S'|
    tendon.damping = [0.0, mapping.oil, 0.0]
    tendon.frictionloss = mapping.seal_force
    tendon.solimp_friction = _flat(PENALTY_IMPEDANCE)
    tendon.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    tendon.range = [mapping.lock_length - mapping.stroke_limit, mapping.lock_length]
    tendon.solimp_limit = _flat(PENALTY_IMPEDANCE)
    # the second cubic: a tendon along the pillar whose spring is slack until air_fit_stroke
    # (MuJoCo's spring deadband [lower, upper]; the upper end is never reached)
    end = spec.add_tendon(name=f"gas{i}", width=0.01, rgba=[0.9, 0.2, 0.2, 0.0])
    end.wrap_site(f"A{i}")
    end.wrap_site(f"C{i}")
    _, e1, e2, e3 = mapping.air_end
    end.stiffness = [e1, -e2, e3]
    end.springlength = [mapping.lock_length - mapping.air_fit_stroke, mapping.lock_length + 1.0]
    actuator = spec.actuator(f"damper{i}")
    actuator.name = f"preload{i}"
    actuator.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    actuator.biasprm = [mapping.air[0]] + [0.0] * 9


def _footpad(spec: mujoco.MjSpec, i: int, cfg: Config) -> None:
    """Move leg i's pad sphere and lower mass from the shell onto a footpad body on a ball joint
    at C, as docs/model.md's footpad sits: its rolling friction keeps it from rolling, so the ground
    acts on the leg at C and the slip is C's (the callback law's assumptions)."""
    shell = spec.body(f"shell{i}")
    pad = spec.geom(f"pad{i}")
    centre, size, rgba = list(pad.pos), list(pad.size), list(pad.rgba)
    spec.delete(pad)
    # the shell keeps a token mass: MuJoCo wants mass on every moving body
    shell.mass = SHELL_MASS_FRACTION * cfg.leg.lower_mass
    shell.inertia = [SHELL_MASS_FRACTION * cfg.leg.lower_inertia] * 3
    foot = shell.add_body(name=f"foot{i}", pos=centre)
    foot.add_joint(name=f"ankle{i}", type=mujoco.mjtJoint.mjJNT_BALL, pos=[0.0, 0.0, 0.0])
    foot.mass = (1.0 - SHELL_MASS_FRACTION) * cfg.leg.lower_mass
    foot.ipos = [0.0, 0.0, 0.0]
    foot.inertia = [(1.0 - SHELL_MASS_FRACTION) * cfg.leg.lower_inertia] * 3
    foot.explicitinertial = True
    foot.add_geom(name=f"pad{i}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=size, rgba=rgba,
                  contype=0, conaffinity=0)


def _ground_pairs(spec: mujoco.MjSpec, i: int, mapping: NativeMapping, pad_radius: float) -> None:
    """Two contacts of pad i with the ground: the spring (its impedance shaped to IMPACT's
    k q^e) and the damper (its impedance ramping over IMPACT's depth), MuJoCo's soft-contact
    force growing as d for damping but d^2 for stiffness. Each carries its own friction cone."""
    mu = mapping.friction
    # rolling friction beyond what holding the pad needs (mu * radius); in the elliptic cone it
    # takes 1 / (2 ROLL_MARGIN^2) of the sliding friction (0.06 %)
    roll = ROLL_MARGIN * mu * pad_radius
    spec.add_pair(name=f"spring{i}", geomname1=f"pad{i}", geomname2="ground", condim=6 if mu > 0 else 1,
                  friction=[mu, mu, roll, roll, roll], solimp=list(mapping.contact_solimp))
    spec.add_pair(name=f"damper{i}", geomname1=f"pad{i}", geomname2="ground", condim=3 if mu > 0 else 1,
                  friction=[mu, mu, 0.0, 0.0, 0.0], solimp=list(mapping.damping_solimp))


def _set_strut_impedances(spec: mujoco.MjSpec, model: mujoco.MjModel, i: int, mapping: NativeMapping) -> None:
    """Leg i's lock, stop and seal as penalty laws on the pillar's compile-time inverse weight."""
    tendon = spec.tendon(f"pillar{i}")
    weight = float(model.tendon_invweight0[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, tendon.name)])
    tendon.solref_limit = penalty_solref(mapping.stop_stiffness, 0.0, weight)
    tendon.solref_friction = penalty_solref(0.0, mapping.seal_damping, weight)


def _set_contact_impedances(spec: mujoco.MjSpec, model: mujoco.MjModel, i: int, mapping: NativeMapping) -> None:
    """Pad i's two contacts as penalty laws on the footpad's compile-time inverse weight."""
    foot = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"foot{i}")
    weight = float(model.body_invweight0[foot, 0])
    # friction rows: K = 0, B = -solreffriction[1] / dmax; sticking behaves as a damper of
    # friction_damping (N s/m) until the cone is reached (docs/native.md)
    rate = mapping.friction_damping * weight * (1.0 - STICK_IMPEDANCE) / STICK_IMPEDANCE
    for name, stiffness, damping in (("spring", mapping.contact_stiffness, 0.0),
                                     ("damper", 0.0, mapping.contact_damping)):
        pair = spec.pair(f"{name}{i}")
        pair.solref = penalty_solref(stiffness, damping, weight)
        pair.solreffriction = [0.0, -rate * PENALTY_IMPEDANCE]


def build_native_spec(cfg: Config, cond: Condition | None = None, timestep: float = NATIVE_TIMESTEP
                      ) -> tuple[mujoco.MjSpec, NativeMapping]:
    """The vehicle of vehicle.build_spec with MuJoCo's own strut and ground mechanisms."""
    mapping = native_mapping(cfg, cond)
    spec = build_spec(cfg, cond, timestep)
    spec.modelname = "rlv_landing_native"
    spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = _stick_impratio()
    # conjugate gradient: within 0.2 % of Newton's responses here (docs/native.md), at 2.5x the speed
    spec.option.solver = mujoco.mjtSolver.mjSOL_CG
    # every contact and limit acts through the vehicle body: one island, and looking for more
    # costs a fifth of the step (the landing comes out the same to the last digit)
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ISLAND)
    legs = cfg.vehicle.legs
    for i in range(legs):
        _strut(spec, i, mapping)
        _footpad(spec, i, cfg)
        _ground_pairs(spec, i, mapping, cfg.leg.pad_radius)
    _add_sensors(spec, legs)
    model = spec.compile()  # MuJoCo's inverse weights, for the penalty laws
    for i in range(legs):
        _set_strut_impedances(spec, model, i, mapping)
        _set_contact_impedances(spec, model, i, mapping)
    return spec, mapping


def build_native(cfg: Config, cond: Condition | None = None, timestep: float = NATIVE_TIMESTEP) -> NativeVehicle:
    spec, mapping = build_native_spec(cfg, cond, timestep)
    vm = vehicle_model(spec, cfg, cond)
    model = vm.model
    vm = replace(vm, actuators=tuple(
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"preload{i}") for i in range(cfg.vehicle.legs)))
    sensors = {}
    for k in range(model.nsensor):
        adr, dim = int(model.sensor_adr[k]), int(model.sensor_dim[k])
        sensors[mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, k)] = slice(adr, adr + dim)
    return NativeVehicle(vm=vm, mapping=mapping, sensors=sensors)


# --- landings --------------------------------------------------------------------------------------

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def touchdown(nvh: NativeVehicle, cfg: Config, cond: Condition, name: str = "droptest") -> mujoco.MjData:
    """The condition's initial state (touchdown.initial_state) with the struts on the native lock."""
    return landing_initial_state(nvh.vm, cfg, cond, GroundFrame(nvh.vm), name, lock_stroke=nvh.mapping.lock_stroke)


def _state_vector(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    state = np.empty(mujoco.mj_stateSize(model, _STATE))
    mujoco.mj_getState(model, data, state, _STATE)
    return state


def run_rollout(models: Sequence[mujoco.MjModel], starts: np.ndarray, steps: int, threads: int = 1
                ) -> tuple[np.ndarray, np.ndarray]:
    """``steps`` steps of each model from its start state in ``mujoco.rollout`` (``threads`` C
    threads): states (batch, steps + 1, nstate) from the start, and the sensors of each of those
    states (MuJoCo computes a step's sensors before integrating it, so one step more is run)."""
    datas = [mujoco.MjData(models[0]) for _ in range(threads)]
    after, sensors = rollout.rollout(list(models), datas, starts, nstep=steps + 1)
    states = np.concatenate([starts[:, None, :], after[:, :-1, :]], axis=1)
    return states, sensors


@dataclass
class _Records:
    """One landing's per-step arrays, read from rollout states and sensors."""

    qpos: np.ndarray
    qvel: np.ndarray
    length: np.ndarray         # (n, legs)
    rate: np.ndarray
    limit: np.ndarray          # (n, legs) limit force, the sensor's sign (pushing into range)
    distance: np.ndarray
    contact: np.ndarray        # (n, legs, PAIRS_PER_PAD, 14): CONTACT_FIELDS of each contact
    hard_points: np.ndarray    # (n, 3, legs, 3)

    @classmethod
    def read(cls, nvh: NativeVehicle, states: np.ndarray, sensors: np.ndarray, legs: int) -> "_Records":
        nq, nv = nvh.model.nq, nvh.model.nv
        columns = {name: np.stack([sensors[:, nvh.sensors[f"{name}{i}"]] for i in range(legs)], axis=1)
                   for name in ("length", "rate", "limit", "distance", "contact")}
        points = np.stack([np.stack([sensors[:, nvh.sensors[f"{p}{i}pos"]] for i in range(legs)], axis=1)
                           for p in "ABC"], axis=1)
        contact = columns["contact"].reshape(*columns["contact"].shape[:2], PAIRS_PER_PAD, -1)
        return cls(qpos=states[:, 1:1 + nq], qvel=states[:, 1 + nq:1 + nq + nv],
                   length=columns["length"][..., 0], rate=columns["rate"][..., 0],
                   limit=columns["limit"][..., 0], distance=columns["distance"][..., 0],
                   contact=contact, hard_points=points)

    def contact_part(self, name: str) -> np.ndarray:
        start = 0
        for field, _, width in CONTACT_FIELDS:
            if field == name:
                return self.contact[..., start:start + width]
            start += width
        raise KeyError(name)  # a bug

    def contact_force_world(self) -> np.ndarray:
        """Force of the ground on each pad, world frame (n, legs, 3). The sensor gives the force
        on its second geom (the ground) in the contact frame [normal, tangent, normal x tangent]."""
        force, normal, tangent = (self.contact_part(k) for k in ("force", "normal", "tangent"))
        binormal = np.cross(normal, tangent)
        on_ground = force[..., 0:1] * normal + force[..., 1:2] * tangent + force[..., 2:3] * binormal
        return -np.sum(on_ground * self.active()[..., None], axis=2)

    def active(self) -> np.ndarray:
        """(n, legs, PAIRS_PER_PAD): 1 for the slots holding a contact ("found" counts them)."""
        found = self.contact_part("found")[..., 0, 0]
        return (np.arange(PAIRS_PER_PAD) < found[..., None]).astype(float)

    def contact_power(self) -> np.ndarray:
        """Power of the ground's forces on the pads (n,): each contact's force times its velocity
        (the sensor's force on the ground and velocity of the ground relative to the pad)."""
        power = np.sum(self.contact_part("force") * self.contact_part("linvel"), axis=-1)
        return np.sum(power * self.active(), axis=(1, 2))


def _stop_energy(mapping: NativeMapping, stroke) -> np.ndarray:
    over = np.maximum(stroke - mapping.stroke_limit, 0.0) + np.maximum(-stroke, 0.0)
    return 0.5 * mapping.stop_stiffness * over * over


def _mechanical_energy(model: mujoco.MjModel, state: np.ndarray) -> tuple[float, float]:
    """Kinetic and gravitational energy of a state (MuJoCo's potential would add its springs)."""
    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, state, _STATE)
    mujoco.mj_forward(model, data)
    mujoco.mj_energyVel(model, data)
    gravity = -float(np.sum(model.body_mass * (data.xipos @ model.opt.gravity)))
    return float(data.energy[1]), gravity


def _energy_budget(nvh: NativeVehicle, rec: _Records, stroke: np.ndarray, rate: np.ndarray,
                   states: np.ndarray, dt: float) -> tuple[dict, float]:
    """The budget of docs/model.md with the native terms; the contact's work is MuJoCo's own (its
    force times the contact velocity, from the contact sensors)."""
    mapping = nvh.mapping
    kinetic0, gravity0 = _mechanical_energy(nvh.model, states[0])
    kinetic1, gravity1 = _mechanical_energy(nvh.model, states[-1])

    def stored(k: int) -> float:
        return float(np.sum(mapping.air_energy(stroke[k]) + _stop_energy(mapping, stroke[k])
                            + contact_spring_energy(mapping, -rec.distance[k])))

    seal = np.clip(mapping.seal_damping * rate, -mapping.seal_force, mapping.seal_force)
    damper = float(np.sum(((mapping.oil * rate * np.abs(rate)) + seal)[:-1] * np.diff(stroke, axis=0)))
    power = rec.contact_power()
    stored0, stored1 = stored(0), stored(-1)
    contact_spring0 = float(np.sum(contact_spring_energy(mapping, -rec.distance[0])))
    contact_spring1 = float(np.sum(contact_spring_energy(mapping, -rec.distance[-1])))
    contact = -float(np.sum(power[:-1]) * dt) - (contact_spring1 - contact_spring0)
    initial, final = kinetic0 + gravity0 + stored0, kinetic1 + gravity1 + stored1
    scale = kinetic0 + abs(gravity0 - gravity1)
    error = abs(initial - final - damper - contact) / scale if scale > 0 else 0.0
    return {"initial": initial, "final": final, "dissipated_damper": damper, "dissipated_contact": contact}, error


def hull_distances(cfg: Config, qpos: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(n, 2) distance from a plane ground through the origin of the lowest points of the hull's
    bottom and top rims (the body points of the callback path's verdict)."""
    axis = body_axis(qpos)
    rim = cfg.vehicle.radius * np.sqrt(np.clip(1.0 - (axis @ normal) ** 2, 0.0, 1.0))
    ends = [qpos[:, 0:3] + sign * cfg.vehicle.cg_height * axis for sign in (-1.0, 1.0)]
    return np.column_stack([end @ normal - rim for end in ends])


def _check_finite(states: np.ndarray, sensors: np.ndarray, condition: str, timestep: float) -> None:
    if not (np.all(np.isfinite(states)) and np.all(np.isfinite(sensors))):
        finite = np.all(np.isfinite(states), axis=1) & np.all(np.isfinite(sensors), axis=1)
        raise SimulationError(
            f"the native simulation went unstable at t = {int(np.argmin(finite)) * timestep:.4f} s "
            f"(condition {condition}, timestep {timestep:g} s): non-finite state; check the stiffnesses "
            "and masses or try a smaller timestep"
        )


def landing_result(nvh: NativeVehicle, cfg: Config, condition: str, states: np.ndarray, sensors: np.ndarray,
                   timestep: float, record: bool = True, wall_time: float = 0.0,
                   verdict: str | None = None) -> LandingResult:
    """The responses, verdict, energy budget and (``record``) trajectory of one native landing,
    from its rollout states and sensors (:func:`run_rollout`), as landing.simulate reports them.
    ``verdict``: the judge's ("settled", "tipped" or None, undecided)."""
    _check_finite(states, sensors, condition, timestep)
    rec = _Records.read(nvh, states, sensors, cfg.vehicle.legs)
    if not np.any(rec.distance < 0.0):
        raise SimulationError(
            f"no footpad touched the ground in condition {condition} within {(len(states) - 1) * timestep:g} s: "
            "the vehicle is still falling; give the condition a longer duration"
        )
    n = states.shape[0]
    stroke, rate = nvh.mapping.lock_length - rec.length, -rec.rate
    strut = strut_force(nvh.mapping, stroke, rate, rec.limit)
    energy, energy_error = _energy_budget(nvh, rec, stroke, rate, states, timestep)
    body = hull_distances(cfg, rec.qpos, nvh.vm.ground_normal)
    lowest = body[:, 0] - cfg.vehicle.bottom_offset * (body_axis(rec.qpos) @ nvh.vm.ground_normal)  # the carrier's
    trajectory = Trajectory(
        time=np.arange(n) * timestep, qpos=rec.qpos, qvel=rec.qvel, accel=cg_acceleration(rec.qvel, timestep), stroke=stroke, stroke_rate=rate,
        strut_force=strut, contact_force=rec.contact_force_world() if record else None, pad_distance=rec.distance,
        # the native hull has no ground contact (docs/native.md): the ground pushes on it nowhere
        body_distance=body, body_contact_force=np.zeros((n, 2, 3)),
        clearance=np.minimum(lowest, body[:, 1]), tilt_deg=tilt_deg(rec.qpos), ground_normal=nvh.vm.ground_normal,
        hard_points=rec.hard_points,
    )
    return build_result(condition, trajectory, verdict, float(energy_error), energy, timestep=timestep,
                        wall_time=wall_time, record=record, notes=_validity_notes(nvh.mapping, stroke, rec),
                        model=" (native model)")


@dataclass
class _Flight:
    """One native landing being stepped: its model, records so far and the verdict's judge."""

    nvh: NativeVehicle
    cfg: Config
    condition: str
    judge: Judge
    states: list = field(default_factory=list)
    sensors: list = field(default_factory=list)
    verdict: str | None = None

    def look(self) -> None:
        states, sensors = np.concatenate(self.states), np.concatenate(self.sensors)
        nq, nv, legs = self.nvh.model.nq, self.nvh.model.nv, self.cfg.vehicle.legs
        qpos, qvel = states[:, 1:1 + nq], states[:, 1 + nq:1 + nq + nv]
        pads = np.column_stack([sensors[:, self.nvh.sensors[f"distance{i}"]][:, 0] for i in range(legs)])
        distance = np.column_stack([pads, hull_distances(self.cfg, qpos, self.nvh.vm.ground_normal)])
        if np.all(np.isfinite(distance)):
            self.verdict = self.judge({"qpos": qpos, "qvel": qvel, "distance": distance})


def _fly(flights: list[_Flight], starts: np.ndarray, steps: int, limit: int, timestep: float, threads: int) -> None:
    """``steps`` steps of every flight, then EXTENSION_CHUNK more at a time for those the judge
    has not decided, up to ``limit`` steps (landing.simulate's extension, in rollout batches)."""
    states, sensors = run_rollout([f.nvh.model for f in flights], starts, steps, threads=min(threads, len(flights)))
    for k, flight in enumerate(flights):
        flight.states, flight.sensors = [states[k]], [sensors[k]]
        flight.look()
    done, chunk = steps, max(1, int(round(EXTENSION_CHUNK / timestep)))
    while done < limit:
        open_ = [f for f in flights if f.verdict is None]
        if not open_:
            return
        more = min(chunk, limit - done)
        states, sensors = run_rollout([f.nvh.model for f in open_], np.stack([f.states[-1][-1] for f in open_]),
                                      more, threads=min(threads, len(open_)))
        for k, flight in enumerate(open_):  # the start row is the last one already recorded
            flight.states.append(states[k, 1:])
            flight.sensors.append(sensors[k, 1:])
            flight.look()
        done += more


def _validity_notes(mapping: NativeMapping, stroke: np.ndarray, rec: _Records) -> list[str]:
    """Where this landing left the ranges the native model was fitted over."""
    notes = []
    if stroke.max() > mapping.air_end_stroke:
        notes.append(f"native model: stroke {1e3 * stroke.max():.1f} mm is beyond the air spring's fit "
                     f"({1e3 * mapping.air_end_stroke:.0f} mm): the native air spring is softer there")
    penetration = float(-rec.distance.min())
    if penetration > mapping.contact_penetration:
        notes.append(f"native model: a pad penetration of {1e3 * penetration:.1f} mm is beyond the contact "
                     f"spring's fit ({1e3 * mapping.contact_penetration:.1f} mm, a pad load of "
                     f"{mapping.contact_load / 1e3:.0f} kN; set physics.contact_load)")
    return notes


def _checked(cfg: Config, condition: str) -> Condition:
    cond = cfg.condition(condition)
    geo = geometry(cfg)
    if not geo.valid:
        raise GeometryError(f"invalid leg topology: {geo.reason}")
    return cond


def simulate_native(cfg: Config, condition: str, *, timestep: float = NATIVE_TIMESTEP, duration: float | None = None,
                    record: bool = True, extend: bool = True) -> LandingResult:
    """One landing of ``cfg`` in the named condition, in stock MuJoCo (no callbacks): the same
    LandingResult as landing.simulate (its arguments, its verdict and extension), from the native
    model (docs/native.md)."""
    cond, _, steps = run_length(cfg, condition, timestep, duration)
    _checked(cfg, condition)
    nvh = build_native(cfg, cond, timestep)
    start = _state_vector(nvh.model, touchdown(nvh, cfg, cond, condition))
    flight = _Flight(nvh, cfg, condition, Judge(nvh.vm, cfg, GroundFrame(nvh.vm), timestep))
    limit = run_limit(steps, timestep, extend)
    wall_start = time.perf_counter()
    _fly([flight], start[None, :], steps, limit, timestep, threads=1)
    wall_time = time.perf_counter() - wall_start
    return landing_result(nvh, cfg, condition, np.concatenate(flight.states), np.concatenate(flight.sensors),
                          timestep, record, wall_time, flight.verdict)


# --- the MJCF for MuJoCo alone ---------------------------------------------------------------------


def _keyframe_conditions(cfg: Config, condition: str | None) -> list[str]:
    """The conditions a model's keyframes can start: the one asked for, else those whose ground
    and friction are the model's own (level plane, friction_scale 1): touchdowns and drops."""
    if condition is not None:
        cfg.condition(condition)
        return [condition]
    return [name for name, cond in cfg.conditions.items()
            if (cond.is_drop or cond.slope_deg == 0.0) and cond.friction_scale == 1.0]


def model_xml(cfg: Config, condition: str | None = None) -> str:
    """The native MJCF (``rlv model``): it lands in stock MuJoCo and its viewer. Each keyframe,
    named after a condition, is that condition's touchdown (or release); the model's own initial
    pose is the first one's, at rest. The ground is ``condition``'s (default: level)."""
    cond = cfg.condition(condition) if condition is not None else None
    geo = geometry(cfg)
    if not geo.valid:
        raise GeometryError(f"invalid leg topology: {geo.reason}")
    # the file keeps 2e-4 s, not NATIVE_TIMESTEP: who opens it steps it himself, and at rest its
    # pads share the weight to 0.01 % there against 0.3 % at 4e-4 s (docs/native.md)
    spec, mapping = build_native_spec(cfg, cond, TIMESTEP)
    vm = vehicle_model(spec, cfg, cond)
    keys = [(name, landing_initial_state(vm, cfg, cfg.condition(name), lock_stroke=mapping.lock_stroke))
            for name in _keyframe_conditions(cfg, condition)]
    if keys:
        body = spec.body("vehicle")
        body.pos, body.quat = keys[0][1].qpos[0:3].tolist(), keys[0][1].qpos[3:7].tolist()
    for name, data in keys:
        spec.add_key(name=name, time=0.0, qpos=data.qpos.tolist(), qvel=data.qvel.tolist())
    _dress_for_viewer(spec, cfg)
    spec.compile()
    return spec.to_xml()


def _dress_for_viewer(spec: mujoco.MjSpec, cfg: Config) -> None:
    """What a person opening the file wants and the landings do not need: a sky, a textured
    ground, a camera that follows the vehicle, and sensors named for what the tool reports (the
    body's acceleration at the CG, each pad's clearance). None of it changes the physics."""
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.55, 0.7, 0.9], rgb2=[0.05, 0.08, 0.15], width=512, height=3072)
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.42, 0.45, 0.38], rgb2=[0.5, 0.53, 0.45], width=512, height=512,
                     mark=mujoco.mjtMark.mjMARK_EDGE, markrgb=[0.6, 0.63, 0.55])
    spec.add_material(name="ground", textures=["", "grid"], texrepeat=[1.0, 1.0], texuniform=True, reflectance=0.1)
    for geom in spec.worldbody.geoms:
        if geom.name == "ground" and geom.type == mujoco.mjtGeom.mjGEOM_PLANE:
            geom.material, geom.rgba = "ground", [1.0, 1.0, 1.0, 1.0]
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 960  # offscreen renders up to this
    radius = max(2.0, geometry(cfg).shell_length + 1.0)  # about the pads' circle, m
    spec.body("vehicle").add_camera(name="track", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
                                    pos=[3.2 * radius, -3.2 * radius, 1.6 * radius],
                                    xyaxes=[1.0, 1.0, 0.0, -0.3, 0.3, 0.9])
    sensor, obj = mujoco.mjtSensor, mujoco.mjtObj
    spec.add_sensor(name="cg_accel", type=sensor.mjSENS_ACCELEROMETER, objtype=obj.mjOBJ_SITE, objname="cg")
    spec.add_sensor(name="cg_velocity", type=sensor.mjSENS_VELOCIMETER, objtype=obj.mjOBJ_SITE, objname="cg")
    for i in range(cfg.vehicle.legs):
        spec.add_sensor(name=f"clearance_pad{i}", type=sensor.mjSENS_GEOMDIST, objtype=obj.mjOBJ_GEOM,
                        objname=f"pad{i}", reftype=obj.mjOBJ_GEOM, refname="ground", cutoff=_DISTANCE_CUTOFF)


# --- many landings at once ---------------------------------------------------------------------------

ROLLOUT_CHUNK = 8  # landings per mujoco.rollout call: memory for their per-step states and sensors


def _prepared(cfg: Config, design: dict, condition: str, timestep: float) -> tuple[_Flight, np.ndarray, int]:
    """The flight of ``design`` in ``condition``, its start state and its steps; or an RlvError
    saying why it cannot land."""
    case = apply_design(cfg, design) if design else cfg
    cond, _, steps = run_length(case, condition, timestep, None)
    _checked(case, condition)
    nvh = build_native(case, cond, timestep)
    flight = _Flight(nvh, case, condition, Judge(nvh.vm, case, GroundFrame(nvh.vm), timestep))
    return flight, _state_vector(nvh.model, touchdown(nvh, case, cond, condition)), steps


def rollout_landings(cfg: Config, designs: Sequence[dict], conditions: Sequence[str], *, threads: int = 2,
                     timestep: float = NATIVE_TIMESTEP, progress=None) -> list[dict]:
    """Native landings of every design (``{name: value}`` of [design_space], applied to ``cfg``)
    in every condition, stepped by ``mujoco.rollout`` on ``threads`` C threads of this process,
    with landing.simulate's verdict and extension.

    Returns one row per (design, condition), design-major: ``design`` (its index), ``condition``,
    ``status`` ("ok" or "failed"), ``error`` and, when ok, the responses of LandingResult.to_dict
    and its ``notes``. ``progress(done, total)`` is called after each batch."""
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ConfigError(f"threads: must be a whole number >= 1, got {threads!r}")
    cases = [(i, design, name) for i, design in enumerate(designs) for name in conditions]
    rows: list[dict] = []
    for start in range(0, len(cases), ROLLOUT_CHUNK):
        by_steps: dict[int, list] = {}  # a rollout batch shares its number of steps
        for index, design, name in cases[start:start + ROLLOUT_CHUNK]:
            try:
                flight, state, steps = _prepared(cfg, design, name, timestep)
            except RlvError as exc:
                rows.append({"design": index, "condition": name, "status": "failed", "error": str(exc)})
                continue
            by_steps.setdefault(steps, []).append((index, flight, state))
        for steps, items in by_steps.items():
            rows.extend(_roll_batch(items, steps, timestep, threads))
        if progress is not None:
            progress(min(start + ROLLOUT_CHUNK, len(cases)), len(cases))
    rows.sort(key=lambda row: (row["design"], list(conditions).index(row["condition"])))
    return rows


def _roll_batch(items: list, steps: int, timestep: float, threads: int) -> list[dict]:
    flights = [flight for _, flight, _ in items]
    wall_start = time.perf_counter()
    _fly(flights, np.stack([state for _, _, state in items]), steps, run_limit(steps, timestep, True),
         timestep, threads)
    wall = (time.perf_counter() - wall_start) / len(items)
    rows = []
    for (index, _, _), flight in zip(items, flights):
        try:
            result = landing_result(flight.nvh, flight.cfg, flight.condition, np.concatenate(flight.states),
                                    np.concatenate(flight.sensors), timestep, False, wall, flight.verdict)
        except RlvError as exc:
            rows.append({"design": index, "condition": flight.condition, "status": "failed", "error": str(exc)})
            continue
        rows.append({"design": index, "status": "ok", "error": None, "notes": list(result.notes),
                     **result.to_dict()})
    return rows
