"""The MJCF generator: a vehicle of 3 to 8 legs built with MuJoCo's model-editing API (MjSpec).

Bodies and joints as docs/model.md describes: one free body (the upper mass, its frame origin at the
CG, axes of the paper's leg 0: x toward leg 0, z up the axis); one shell per leg (leg i at
i * 360 / legs deg) hinged at B about the leg's tangential axis, each carrying the lumped lower
mass at C; a spatial tendon A->C per leg driven by a user actuator (the damper); a pad sphere at
C with MuJoCo's own contact switched off (contype = conaffinity = 0), and the ground. Hinge angle
0 is the deployed, locked leg.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from . import terrain
from .config import Condition, Config

TIMESTEP = 2e-4  # s; see docs/timestep.md for the study that chose it


def leg_frame(index: int, legs: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Radial r_i, axial k and tangential t_i = k x r_i unit vectors of leg ``index`` (body frame)."""
    return tuple(v.copy() for v in _leg_frame(index, legs))


@functools.lru_cache(maxsize=64)
def _leg_frame(index: int, legs: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # cached: a model build asks for each leg's frame a dozen times, and np.cross costs ~40 us
    azimuth = 2.0 * math.pi * index / legs
    r = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
    k = np.array([0.0, 0.0, 1.0])
    return r, k, np.cross(k, r)


def paper_to_body(point, index: int, cfg: Config) -> np.ndarray:
    """A paper-frame point (x, y, z) of leg ``index`` in the body frame (origin at the CG)."""
    r, k, t = _leg_frame(index, cfg.vehicle.legs)
    x, y, z = point
    return x * r + (y - cfg.vehicle.cg_height) * k + z * t


def ground_normal(slope_deg: float, slope_heading_deg: float) -> np.ndarray:
    """Unit normal of a plane sloping down toward ``slope_heading_deg`` (world frame)."""
    s, h = math.radians(slope_deg), math.radians(slope_heading_deg)
    return np.array([math.sin(s) * math.cos(h), math.sin(s) * math.sin(h), math.cos(s)])


def quat_between(a, b) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) of the shortest rotation taking unit vector a to b."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    axis = np.cross(a, b)
    sin, cos = np.linalg.norm(axis), float(np.dot(a, b))
    if sin < 1e-12:
        if cos > 0:
            return np.array([1.0, 0.0, 0.0, 0.0])
        # opposite: half turn about any perpendicular axis
        perp = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0.0, 1.0, 0.0])
        return np.concatenate([[0.0], perp / np.linalg.norm(perp)])
    rot = Rotation.from_rotvec(axis / sin * math.atan2(sin, cos))
    return rot.as_quat(scalar_first=True)


@dataclass(frozen=True)
class VehicleModel:
    """A compiled model and the ids the simulation needs."""

    model: mujoco.MjModel
    spec: mujoco.MjSpec
    body: int                 # free body id
    shells: tuple[int, ...]   # shell body ids
    hinges: tuple[int, ...]   # hinge qpos addresses
    hinge_dofs: tuple[int, ...]
    tendons: tuple[int, ...]
    actuators: tuple[int, ...]
    pads: tuple[int, ...]     # pad geom ids
    sites_a: tuple[int, ...]
    sites_b: tuple[int, ...]
    sites_c: tuple[int, ...]
    ground: int               # ground geom id
    ground_normal: np.ndarray  # unit normal of a plane ground (world); for a height field, +z
    ground_kind: str          # "plane" or "hfield"

    def xml(self) -> str:
        return self.spec.to_xml()


def condition_ground_normal(cond: Condition | None) -> np.ndarray:
    """World unit normal of the ground plane in a condition (a drop test lands on level ground)."""
    if cond is None or cond.is_drop:
        return ground_normal(0.0, 0.0)
    return ground_normal(cond.slope_deg, cond.slope_heading_deg)


def build_spec(cfg: Config, cond: Condition | None = None, timestep: float = TIMESTEP) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.modelname = "rlv_landing"
    spec.compiler.degree = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.gravity = [0.0, 0.0, -cfg.vehicle.gravity]
    # No MuJoCo contacts or constraints: the ground law is applied by the callback path.
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    # A diverging run must stop with an error, not be reset silently to the initial pose.
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    _add_ground(spec, cfg, cond)
    spec.worldbody.add_light(pos=[0, 0, 20], dir=[0, 0, -1])
    body = _add_vehicle_body(spec, cfg)
    for i in range(cfg.vehicle.legs):
        _add_leg(spec, body, cfg, i)
    return spec


def _add_ground(spec: mujoco.MjSpec, cfg: Config, cond: Condition | None) -> None:
    normal = condition_ground_normal(cond)
    if cfg.ground.kind == "hfield":
        # Rough ground (terrain.py): the height map, tilted with the slope like the plane.
        terrain.add_hfield_ground(spec, terrain.height_map(cfg.ground), quat_between([0, 0, 1], normal))
    else:
        spec.worldbody.add_geom(
            name="ground",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[40.0, 40.0, 1.0],
            pos=[0.0, 0.0, 0.0],
            quat=quat_between([0, 0, 1], normal),
            rgba=[0.55, 0.6, 0.5, 1.0],
            contype=0,
            conaffinity=0,
        )


def _add_vehicle_body(spec: mujoco.MjSpec, cfg: Config) -> mujoco.MjsBody:
    veh = cfg.vehicle
    body = spec.worldbody.add_body(name="vehicle", pos=[0.0, 0.0, veh.cg_height + 2.0])
    body.add_freejoint(name="free")
    body.mass = veh.mass
    body.ipos = [0.0, 0.0, 0.0]
    # [vehicle] inertia is in the paper frame (x lateral, y axial, z lateral); the body frame
    # has its z along the axis, so the axial moment goes to z.
    body.inertia = [veh.inertia[0], veh.inertia[2], veh.inertia[1]]
    body.explicitinertial = True
    # The body cylinder from the bottom plane up to twice the CG height; MuJoCo does not collide
    # it: the callback path applies the ground law at its rims (docs/ground_contact.md).
    body.add_geom(
        name="hull",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[veh.radius, veh.cg_height, 0.0],
        pos=[0.0, 0.0, 0.0],
        rgba=[0.85, 0.85, 0.9, 0.6],
        contype=0,
        conaffinity=0,
    )
    body.add_site(name="cg", pos=[0.0, 0.0, 0.0], size=[0.05, 0.05, 0.05])
    return body


def _add_leg(spec: mujoco.MjSpec, body: mujoco.MjsBody, cfg: Config, i: int) -> None:
    """Leg i: its sites A and B on the body, the shell hinged at B carrying C, the pad and the
    lower mass, the pillar tendon A -> C and its damper actuator."""
    leg = cfg.leg
    a = paper_to_body(leg.a, i, cfg)
    b = paper_to_body(leg.b, i, cfg)
    c = paper_to_body(leg.c, i, cfg)
    _, _, tangential = _leg_frame(i, cfg.vehicle.legs)
    body.add_site(name=f"A{i}", pos=a.tolist(), size=[0.04, 0.04, 0.04])
    body.add_site(name=f"B{i}", pos=b.tolist(), size=[0.04, 0.04, 0.04])
    shell = body.add_body(name=f"shell{i}", pos=b.tolist())
    shell.add_joint(
        name=f"hinge{i}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=tangential.tolist(), pos=[0, 0, 0]
    )
    offset = c - b
    shell.mass = leg.lower_mass
    shell.ipos = offset.tolist()
    shell.inertia = [leg.lower_inertia] * 3
    shell.explicitinertial = True
    shell.add_site(name=f"C{i}", pos=offset.tolist(), size=[0.04, 0.04, 0.04])
    shell.add_geom(
        name=f"shellgeom{i}",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[0.0, 0.0, 0.0, *offset.tolist()],
        size=[0.06, 0.0, 0.0],
        rgba=[0.3, 0.35, 0.45, 1.0],
        contype=0,
        conaffinity=0,
    )
    shell.add_geom(
        name=f"pad{i}",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[leg.pad_radius, 0.0, 0.0],
        pos=offset.tolist(),
        rgba=[0.8, 0.5, 0.2, 1.0],
        contype=0,
        conaffinity=0,
    )
    tendon = spec.add_tendon(name=f"pillar{i}", width=0.05, rgba=[0.9, 0.2, 0.2, 1.0])
    tendon.wrap_site(f"A{i}")
    tendon.wrap_site(f"C{i}")
    act = spec.add_actuator(name=f"damper{i}", target=f"pillar{i}", trntype=mujoco.mjtTrn.mjTRN_TENDON)
    # force = gain * ctrl + bias: the gain is fixed at zero and the bias is the damper law,
    # supplied by the act_bias callback that the callback path installs for the run.
    act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    act.gainprm = [0.0] + [0.0] * 9
    act.biastype = mujoco.mjtBias.mjBIAS_USER
    act.ctrllimited = 0


def build(cfg: Config, cond: Condition | None = None, timestep: float = TIMESTEP) -> VehicleModel:
    return vehicle_model(build_spec(cfg, cond, timestep), cfg, cond)


def vehicle_model(spec: mujoco.MjSpec, cfg: Config, cond: Condition | None = None) -> VehicleModel:
    """Compile ``spec`` (:func:`build_spec`'s vehicle, or one derived from it) with its ids."""
    model = spec.compile()
    legs = range(cfg.vehicle.legs)

    def ids(kind, fmt):
        return tuple(mujoco.mj_name2id(model, kind, fmt.format(i)) for i in legs)

    hinge_joints = ids(mujoco.mjtObj.mjOBJ_JOINT, "hinge{}")
    return VehicleModel(
        model=model,
        spec=spec,
        body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "vehicle"),
        shells=ids(mujoco.mjtObj.mjOBJ_BODY, "shell{}"),
        hinges=tuple(int(model.jnt_qposadr[j]) for j in hinge_joints),
        hinge_dofs=tuple(int(model.jnt_dofadr[j]) for j in hinge_joints),
        tendons=ids(mujoco.mjtObj.mjOBJ_TENDON, "pillar{}"),
        actuators=ids(mujoco.mjtObj.mjOBJ_ACTUATOR, "damper{}"),
        pads=ids(mujoco.mjtObj.mjOBJ_GEOM, "pad{}"),
        sites_a=ids(mujoco.mjtObj.mjOBJ_SITE, "A{}"),
        sites_b=ids(mujoco.mjtObj.mjOBJ_SITE, "B{}"),
        sites_c=ids(mujoco.mjtObj.mjOBJ_SITE, "C{}"),
        ground=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ground"),
        ground_normal=condition_ground_normal(cond),
        ground_kind=cfg.ground.kind,
    )
