"""One landing: initial state, stepping with the force laws, trajectory, responses, energy budget.

MuJoCo integrates the rigid-body dynamics (semi-implicit Euler). The damper is each pillar
tendon's user actuator, its force supplied by MuJoCo's act_bias callback; the footpad-ground law
is applied in the control callback, which runs once per step after MuJoCo has computed positions
and velocities and before it computes accelerations. Both callbacks are process-global, so they
are installed for one run under a lock and removed after it (:func:`_installed_callbacks`).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import glob
import math
import numbers
import os
from array import array
import threading
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from . import forces, terrain
from .config import Condition, Config
from .errors import ConfigError, GeometryError, SimulationError
from .geometry import geometry, pillar_length
from .responses import response_keys
from .vehicle import TIMESTEP, VehicleModel, build, quat_between

RESPONSE_KEYS = response_keys()  # the registry's order (rlv_mujoco.responses)
_CALLBACK_LOCK = threading.Lock()
_CHUNK = 250  # steps between checks for divergence
ENERGY_ERROR_LIMIT = 0.05  # a run whose energy budget is off by more is reported, not trusted
MAX_STEPS = 5_000_000  # steps of one landing (1000 s at the default timestep): its arrays fit in memory
_DIST_MAX = 0.5  # m; pads farther from the ground than this are not resolved exactly
# Against a height field MuJoCo keeps only the first few dozen prisms within distmax of the pad
# (its contact-pair limit), so a large distmax there gives wrong, even positive, distances for a
# penetrating pad (tests/test_terrain.py). Only penetration matters to the force law.
_DIST_MAX_HFIELD = 1e-3  # m


@dataclass
class Trajectory:
    """Per-step state and forces; index k is the state at time[k] and the forces acting then."""

    time: np.ndarray          # (n,)
    qpos: np.ndarray          # (n, nq)
    qvel: np.ndarray          # (n, nv)
    accel: np.ndarray         # (n, 3) CG acceleration, world frame (dv/dt over the step)
    stroke: np.ndarray        # (n, legs)
    stroke_rate: np.ndarray   # (n, legs)
    strut_force: np.ndarray   # (n, legs) damper force, compression positive
    contact_force: np.ndarray  # (n, legs, 3) ground force on each pad, world frame
    pad_distance: np.ndarray  # (n, legs) signed pad-ground distance (capped at 0.5 m)
    clearance: np.ndarray     # (n,) rim-to-ground distance along the normal
    tilt_deg: np.ndarray      # (n,) axis angle from its initial direction
    ground_normal: np.ndarray  # (3,)
    hard_points: np.ndarray   # (n, 3, legs, 3) world A, B, C of each leg (MuJoCo's site positions)

    def as_arrays(self) -> dict[str, np.ndarray]:
        return {k: v for k, v in self.__dict__.items() if isinstance(v, np.ndarray)}


@dataclass
class LandingResult:
    condition: str
    a_max: float
    t_a_max: float
    f_max: float
    t_f_max: float
    s_max: float
    t_s_max: float
    c_min: float
    t_c_min: float
    tilt_max_deg: float
    stable: bool
    energy_error: float
    legs: list[dict]
    wall_time: float
    sim_time: float
    energy: dict = field(default_factory=dict)
    trajectory: Trajectory | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        out = {k: getattr(self, k) for k in ("condition",) + RESPONSE_KEYS}
        out["legs"] = self.legs
        out["wall_time"] = self.wall_time
        out["sim_time"] = self.sim_time
        return out


# --- initial state -----------------------------------------------------------------------------


def lock_hinge_angle(cfg: Config) -> float:
    """Hinge angle (rad, from the deployed geometry) where the strut sits at lock equilibrium."""
    geo = geometry(cfg)
    target = geo.l_max - forces.lock_equilibrium_stroke(cfg.damper)
    deployed = math.radians(geo.deploy_angle_deg)

    def residual(delta):
        return float(pillar_length(cfg, deployed + delta)) - target

    # Past the dead point the pillar lengthens as the shell turns outward.
    low, high = -1e-6, 0.05
    if residual(low) * residual(high) > 0:  # the lock stop would have to give more than it can
        raise ConfigError(
            f"damper.p0: the air preload {cfg.damper.air_area * (cfg.damper.p0 - cfg.damper.p_atm):.4g} N "
            f"would compress the lock stop (damper.stop_stiffness {cfg.damper.stop_stiffness:g} N/m) by "
            f"{-forces.lock_equilibrium_stroke(cfg.damper):.4g} m, more than the deployed leg can sit at; "
            "lower p0 or stiffen the stop"
        )
    return brentq(residual, low, high, xtol=1e-14)


def _tilt_quat(pitch_deg: float, heading_deg: float) -> np.ndarray:
    """Body orientation with the axis leaning ``pitch_deg`` toward ``heading_deg``."""
    h = math.radians(heading_deg)
    axis = np.array([-math.sin(h), math.cos(h), 0.0])
    return Rotation.from_rotvec(axis * math.radians(pitch_deg)).as_quat(scalar_first=True)


def _pad_distances(vm: VehicleModel, data: mujoco.MjData) -> np.ndarray:
    if vm.ground_kind == "hfield":
        # Far from contact mj_geomDistance is unreliable on a height field (see _DIST_MAX_HFIELD):
        # take the height of C above the map less the pad radius, exact near contact.
        placed = terrain.placed_height_map(vm.model, vm.ground)
        radius = vm.model.geom_size[list(vm.pads), 0]
        out = placed.height_above(data.site_xpos[list(vm.sites_c)]) - radius
        for i, pad in enumerate(vm.pads):
            near = mujoco.mj_geomDistance(vm.model, data, pad, vm.ground, 0.01, None)
            if near < 0.01:
                out[i] = near
        return out
    return np.array(
        [mujoco.mj_geomDistance(vm.model, data, p, vm.ground, 10.0, None) for p in vm.pads]
    )


def initial_state(vm: VehicleModel, cfg: Config, cond: Condition) -> mujoco.MjData:
    """Data at touchdown (or release, for a drop) as docs/model.md ("Landing conditions") sets it."""
    model = vm.model
    data = mujoco.MjData(model)
    hinge = lock_hinge_angle(cfg)
    for adr in vm.hinges:
        data.qpos[adr] = hinge
    data.qpos[0:3] = [0.0, 0.0, cfg.vehicle.cg_height + 2.0]

    if cond.is_drop:
        # Pads in the body frame (shell at lock equilibrium), then the tilt whose pad plane has
        # the least-squares gradient of the measured heights.
        data.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
        mujoco.mj_kinematics(model, data)
        pads = data.site_xpos[list(vm.sites_c)] - data.qpos[0:3]
        heights = np.asarray(cond.pad_heights, float)
        design = np.column_stack([np.ones(len(pads)), pads[:, 0], pads[:, 1]])
        _, gx, gy = np.linalg.lstsq(design, heights, rcond=None)[0]
        data.qpos[3:7] = quat_between([0, 0, 1], [-gx, -gy, 1.0])
        mujoco.mj_kinematics(model, data)
        for _ in range(4):  # least-squares height; iterated for non-planar grounds
            shift = float(np.mean(heights - _pad_distances(vm, data)))
            data.qpos[2] += shift / vm.ground_normal[2]
            mujoco.mj_kinematics(model, data)
        data.qvel[:] = 0.0
    else:
        data.qpos[3:7] = _tilt_quat(cond.pitch_deg, cond.pitch_heading_deg)
        mujoco.mj_kinematics(model, data)
        for _ in range(4):  # lowest pad just touching; iterated for non-planar grounds
            data.qpos[2] -= float(np.min(_pad_distances(vm, data))) / vm.ground_normal[2]
            mujoco.mj_kinematics(model, data)
        h = math.radians(cond.heading_deg)
        data.qvel[0:3] = [
            cond.v_horizontal * math.cos(h),
            cond.v_horizontal * math.sin(h),
            -cond.v_vertical,
        ]
    mujoco.mj_forward(model, data)
    return data


# --- callbacks -----------------------------------------------------------------------------------


@contextlib.contextmanager
def _installed_callbacks(control, act_bias, warnings: list[str]):
    """Install MuJoCo's process-global callbacks for one run; always remove them after.

    MuJoCo's warnings are collected into ``warnings`` for the error message (instead of being
    printed and appended to MUJOCO_LOG.TXT in the working directory).
    """
    if not _CALLBACK_LOCK.acquire(timeout=600):
        raise SimulationError("another simulation in this process holds MuJoCo's callbacks")
    previous_warning = mujoco.get_mju_user_warning()
    try:
        if mujoco.get_mjcb_control() is not None or mujoco.get_mjcb_act_bias() is not None:
            raise SimulationError("MuJoCo callbacks are already installed by other code")
        mujoco.set_mju_user_warning(lambda text: warnings.append(str(text).strip()))
        mujoco.set_mjcb_control(control)
        mujoco.set_mjcb_act_bias(act_bias)
        yield
    finally:
        mujoco.set_mjcb_control(None)
        mujoco.set_mjcb_act_bias(None)
        mujoco.set_mju_user_warning(previous_warning)
        _CALLBACK_LOCK.release()


# --- the run -----------------------------------------------------------------------------------


class _Stepper:
    """The per-step force laws and per-step recording, as MuJoCo callbacks.

    With ``hard_points`` the world positions of every leg's A, B and C are recorded too (for
    the 3D scene of a recording).
    """

    def __init__(self, vm: VehicleModel, cfg: Config, cond: Condition, steps: int, lock_length: float,
                 hard_points: bool = False):
        legs = cfg.vehicle.legs
        self.lock_length = lock_length
        self.damper = forces.scalar_damper_law(cfg.damper)
        self.contact = forces.scalar_contact_law(cfg.contact, cond.friction_scale)
        self.spring_k, self.spring_e = cfg.contact.stiffness, cfg.contact.exponent
        self.legs = legs
        self.steps = steps
        self.k = 0
        self.act_leg = {actuator: leg for leg, actuator in enumerate(vm.actuators)}
        self.nq, self.nv = vm.model.nq, vm.model.nv
        # Per-step records in flat typed buffers (cheaper than numpy row writes per step, and read
        # back as numpy arrays without a copy).
        self.qpos = array("d")
        self.qvel = array("d")
        self.length = array("d")
        self.rate = array("d")
        self.strut = array("d")
        self.contact_force = array("d")
        self.distance = array("d")
        self.hard_sites = list(vm.sites_a + vm.sites_b + vm.sites_c) if hard_points else None
        self.hard_points = array("d")
        self.current = [0.0] * legs
        self.contact_dissipated = 0.0
        self.fromto = [np.zeros(6) for _ in range(legs)]
        self.root = int(vm.model.body_rootid[vm.shells[0]])
        self.touching = False
        self.no_contact = [0.0] * (3 * legs)
        self.pads, self.ground = tuple(vm.pads), vm.ground
        self.shells, self.sites_c = tuple(vm.shells), tuple(vm.sites_c)
        if legs != 4 or list(self.shells) != list(range(self.shells[0], self.shells[0] + legs)):
            raise AssertionError("expected four consecutive shell bodies")  # a bug in vehicle.py
        self.shell_rows = slice(self.shells[0], self.shells[0] + legs)
        self.dt = vm.model.opt.timestep
        self.dist_max = _DIST_MAX_HFIELD if vm.ground_kind == "hfield" else _DIST_MAX

    def bind(self, data: mujoco.MjData) -> None:
        """Keep views of the arrays read and written every step (a property access costs more)."""
        self.views = (data.qpos, data.qvel, data.ten_length, data.ten_velocity, data.site_xpos, data.cvel)
        self.com = data.subtree_com[self.root]
        self.pad_force = data.xfrc_applied[self.shell_rows, 0:3]  # one block: consecutive shells

    def control(self, model, data):
        if self.k > self.steps:
            return
        self.k += 1
        qpos, qvel, ten_length, ten_velocity, site_xpos, cvel_view = self.views
        self.qpos.extend(qpos.tolist())
        self.qvel.extend(qvel.tolist())
        if self.hard_sites is not None:
            self.hard_points.extend(site_xpos[self.hard_sites].ravel().tolist())
        lengths = ten_length.tolist()
        rates = ten_velocity.tolist()
        self.length.extend(lengths)
        self.rate.extend(rates)
        damper, lock_length = self.damper, self.lock_length
        strut = [damper(lock_length - length, -rate) for length, rate in zip(lengths, rates)]
        self.current = strut  # act_bias hands these to MuJoCo in this step
        self.strut.extend(strut)
        # Ground law on each pad that MuJoCo finds touching the ground.
        ground, dist_max, distance = self.ground, self.dist_max, mujoco.mj_geomDistance
        distances = [distance(model, data, pad, ground, dist_max, ft) for pad, ft in zip(self.pads, self.fromto)]
        self.distance.extend(distances)
        if min(distances) >= 0.0:
            if self.touching:
                self.pad_force[:] = 0.0
                self.touching = False
            self.contact_force.extend(self.no_contact)
            return
        # Some pad penetrates: read positions and com-based velocities once for this step.
        sites = site_xpos.tolist()
        cvel = cvel_view.tolist()
        ox, oy, oz = self.com.tolist()
        contact = [0.0] * (3 * self.legs)
        law = self.contact
        for i, dist in enumerate(distances):
            if dist >= 0.0:
                continue
            cx, cy, cz = sites[self.sites_c[i]]
            _, _, _, gx, gy, gz = self.fromto[i].tolist()  # nearest points: pad, then ground
            nx, ny, nz = cx - gx, cy - gy, cz - gz
            norm = math.sqrt(nx * nx + ny * ny + nz * nz)
            nx, ny, nz = nx / norm, ny / norm, nz / norm
            # Velocity of C from the shell's com-based velocity (as mj_objectVelocity does).
            wx, wy, wz, ux, uy, uz = cvel[self.shells[i]]
            rx, ry, rz = cx - ox, cy - oy, cz - oz
            vx, vy, vz = ux + wy * rz - wz * ry, uy + wz * rx - wx * rz, uz + wx * ry - wy * rx
            vn = vx * nx + vy * ny + vz * nz
            tx, ty, tz = vx - vn * nx, vy - vn * ny, vz - vn * nz
            slip = math.sqrt(tx * tx + ty * ty + tz * tz)
            q, q_rate = -dist, -vn
            f_normal, mu = law(q, q_rate, slip)
            friction = mu * f_normal / slip if slip > 0.0 else 0.0
            contact[3 * i : 3 * i + 3] = (f_normal * nx - friction * tx, f_normal * ny - friction * ty,
                                          f_normal * nz - friction * tz)
            # Power lost in the contact: normal force beyond the spring part, and friction.
            spring = self.spring_k * q**self.spring_e
            self.contact_dissipated += ((f_normal - spring) * q_rate + mu * f_normal * slip) * self.dt
        self.pad_force[:] = [contact[0:3], contact[3:6], contact[6:9], contact[9:12]]
        self.touching = True
        self.contact_force.extend(contact)

    def act_bias(self, model, data, actuator):
        return self.current[self.act_leg[actuator]]

    def arrays(self) -> dict[str, np.ndarray]:
        widths = {"qpos": (self.nq,), "qvel": (self.nv,), "length": (self.legs,), "rate": (self.legs,),
                  "strut": (self.legs,), "distance": (self.legs,), "contact_force": (self.legs, 3)}
        if self.hard_sites is not None:
            widths["hard_points"] = (3, self.legs, 3)
        return {name: np.frombuffer(getattr(self, name), float).reshape(-1, *shape) for name, shape in widths.items()}



# --- the same stepping in native code ----------------------------------------------------------


class _NativeState(ctypes.Structure):
    """Mirror of rlv_state in native/laws.c (same fields, same order)."""

    _fields_ = (
        [(name, ctypes.c_double) for name in (
            "air_area", "p0", "v0", "gamma", "p_atm", "min_volume", "oil_comp", "oil_ext", "seal0",
            "seal_v", "stroke_limit", "stop_stiffness", "preload", "lock_length",
            "stiffness", "exponent", "damping", "depth", "mu_static", "mu_dynamic", "v_static",
            "v_dynamic", "dt", "dist_max")]
        + [(name, ctypes.c_int) for name in ("nq", "nv", "steps", "k", "root", "ground", "touching")]
        + [(name, ctypes.c_int * 4) for name in ("pads", "shells", "sites_c")]
        + [("act_leg", ctypes.c_int * 64), ("hard_sites", ctypes.c_int * 12), ("geom_distance", ctypes.c_void_p)]
        + [(name, ctypes.c_void_p) for name in (
            "qpos", "qvel", "ten_length", "ten_velocity", "site_xpos", "cvel", "subtree_com", "xfrc",
            "rec_qpos", "rec_qvel", "rec_length", "rec_rate", "rec_strut", "rec_distance", "rec_contact",
            "rec_sites")]
        + [("current", ctypes.c_double * 4), ("contact_dissipated", ctypes.c_double)]
    )


@functools.cache
def _native_library():
    """The compiled laws (built by pip install from native/laws.c) and mj_geomDistance's address."""
    from . import _laws

    lib = ctypes.CDLL(_laws.__file__)
    lib.rlv_bind.argtypes = [ctypes.POINTER(_NativeState)]
    lib.rlv_bind.restype = None
    lib.rlv_control.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    lib.rlv_control.restype = None
    lib.rlv_act_bias.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
    lib.rlv_act_bias.restype = ctypes.c_double
    (path,) = glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*"))[:1] or (None,)
    if path is None:  # pragma: no cover - every mujoco 4 wheel ships it
        raise SimulationError("cannot find MuJoCo's shared library next to the mujoco package")
    geom_distance = ctypes.cast(ctypes.CDLL(path).mj_geomDistance, ctypes.c_void_p).value
    return lib, geom_distance


def load_native_laws() -> None:
    """Load the compiled laws now (a worker process does, as it starts, before its first landing)."""
    _native_library()


class _NativeStepper:
    """_Stepper's laws and records, run by native/laws.c: same interface for simulate()."""

    def __init__(self, vm: VehicleModel, cfg: Config, cond: Condition, steps: int, lock_length: float,
                 hard_points: bool = False):
        lib, geom_distance = _native_library()
        self.lib, self.legs, self.steps = lib, cfg.vehicle.legs, steps
        d, c = cfg.damper, cfg.contact
        s = self.state = _NativeState()
        for name in ("air_area", "p0", "v0", "gamma", "p_atm", "stroke_limit", "stop_stiffness", "seal_v"):
            setattr(s, name, getattr(d, name))
        for name, value in forces.damper_coefficients(d).items():
            setattr(s, name, value)
        s.lock_length = self.lock_length = lock_length
        for name in ("stiffness", "exponent", "damping", "depth", "v_static", "v_dynamic"):
            setattr(s, name, getattr(c, name))
        s.mu_static, s.mu_dynamic = c.mu_static * cond.friction_scale, c.mu_dynamic * cond.friction_scale
        s.dt = vm.model.opt.timestep
        s.dist_max = _DIST_MAX_HFIELD if vm.ground_kind == "hfield" else _DIST_MAX
        s.nq, s.nv, s.steps, s.k = vm.model.nq, vm.model.nv, steps, 0
        s.root, s.ground = int(vm.model.body_rootid[vm.shells[0]]), vm.ground
        s.pads[:], s.shells[:], s.sites_c[:] = vm.pads, vm.shells, vm.sites_c
        if self.legs != 4 or vm.model.nu > 64:
            raise AssertionError("native laws expect four legs and at most 64 actuators")  # a bug
        s.act_leg[:] = [-1] * 64
        for leg, actuator in enumerate(vm.actuators):
            s.act_leg[actuator] = leg
        s.geom_distance = geom_distance
        n = steps + 1
        self.records = {
            "qpos": np.zeros((n, s.nq)), "qvel": np.zeros((n, s.nv)), "length": np.zeros((n, 4)),
            "rate": np.zeros((n, 4)), "strut": np.zeros((n, 4)), "distance": np.zeros((n, 4)),
            "contact_force": np.zeros((n, 4, 3)),
        }
        s.hard_sites[:] = vm.sites_a + vm.sites_b + vm.sites_c
        if hard_points:
            self.records["hard_points"] = np.zeros((n, 3, 4, 3))
        for name, buffer in self.records.items():
            field = {"contact_force": "contact", "hard_points": "sites"}.get(name, name)
            setattr(s, "rec_" + field, buffer.ctypes.data)

    def bind(self, data: mujoco.MjData) -> None:
        s = self.state
        self.views = {name: getattr(data, name) for name in (
            "qpos", "qvel", "ten_length", "ten_velocity", "site_xpos", "cvel", "subtree_com", "xfrc_applied")}
        for name, view in self.views.items():
            if not view.flags["C_CONTIGUOUS"] or view.dtype != np.float64:  # a bug, not input
                raise AssertionError(f"MjData.{name} is not a contiguous float64 array")
            setattr(s, "xfrc" if name == "xfrc_applied" else name, view.ctypes.data)
        self.lib.rlv_bind(ctypes.byref(s))
        self.control, self.act_bias = self.lib.rlv_control, self.lib.rlv_act_bias

    @property
    def contact_dissipated(self) -> float:
        return float(self.state.contact_dissipated)

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: buffer[: self.state.k] for name, buffer in self.records.items()}


def _mechanical_energy(model, data) -> tuple[float, float]:
    mujoco.mj_energyPos(model, data)
    mujoco.mj_energyVel(model, data)
    return float(data.energy[1]), float(data.energy[0])  # kinetic, gravitational


def _stored_energy(cfg: Config, stroke: np.ndarray, distance: np.ndarray) -> float:
    return float(
        np.sum(forces.air_energy(stroke, cfg.damper))
        + np.sum(forces.stop_energy(stroke, cfg.damper))
        + np.sum(forces.contact_spring_energy(-distance, cfg.contact))
    )


def rim_clearance(cfg: Config, cg: np.ndarray, axis: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Distance along the ground normal from a plane ground to the lowest point of the rim,
    for CG positions ``cg`` and body axes ``axis`` (n, 3)."""
    bottom = cg - cfg.vehicle.cg_height * axis
    along = axis @ normal
    return bottom @ normal - cfg.vehicle.radius * np.sqrt(np.clip(1.0 - along**2, 0.0, 1.0))


def _check_seconds(name: str, value) -> None:
    """An argument in seconds of the API: a programming error unless finite and > 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name}: expected a number of seconds, got {value!r}")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be a finite number of seconds > 0, got {value!r}")


def _run_length(cfg: Config, condition: str, timestep, duration) -> tuple[Condition, float, int]:
    """The condition, the simulated seconds and the steps of a landing, its arguments checked."""
    _check_seconds("timestep", timestep)
    if duration is not None:
        _check_seconds("duration", duration)
    if not isinstance(condition, str):
        raise TypeError(f"condition: expected a condition name, got {condition!r}")
    cond = cfg.condition(condition)
    sim_time = float(duration if duration is not None else cond.duration)
    steps = int(round(sim_time / timestep))
    if not 1 <= steps <= MAX_STEPS:
        what = "duration" if duration is not None else f"conditions.{condition}.duration"
        reason = (f"{sim_time:g} s is shorter than one timestep ({timestep:g} s)" if steps < 1 else
                  f"{sim_time:g} s takes {steps:.3g} steps of {timestep:g} s, more than {MAX_STEPS:.0e}")
        raise (ValueError if duration is not None else ConfigError)(f"{what}: {reason}")
    return cond, sim_time, steps


def simulate(
    cfg: Config,
    condition: str,
    *,
    timestep: float = TIMESTEP,
    duration: float | None = None,
    record: bool = True,
    native: bool = True,
) -> LandingResult:
    """Simulate one landing of ``cfg`` in the named condition and report its responses.

    ``timestep`` and ``duration`` (default: the condition's) are seconds, finite and > 0, the
    duration at least one step and at most :data:`MAX_STEPS`: else a ValueError (a TypeError for
    a non-number), or a ConfigError naming the condition's duration when that is the cause.
    ``native=False`` runs the force laws as Python callbacks (the reference the native ones are
    tested against) instead of the compiled ones.
    """
    cond, sim_time, steps = _run_length(cfg, condition, timestep, duration)
    geo = geometry(cfg)
    if not geo.valid:
        raise GeometryError(f"invalid leg topology: {geo.reason}")
    vm = build(cfg, cond, timestep)
    model = vm.model
    data = initial_state(vm, cfg, cond)
    # the strut's lock length is the deployed pillar length, from the geometry checked above
    stepper = (_NativeStepper if native else _Stepper)(vm, cfg, cond, steps, geo.l_max, hard_points=record)
    stepper.bind(data)

    kinetic0, potential0 = _mechanical_energy(model, data)
    wall_start = time.perf_counter()
    warnings: list[str] = []
    with _installed_callbacks(stepper.control, stepper.act_bias, warnings):
        done = 0
        while done < steps:
            chunk = min(_CHUNK, steps - done)
            mujoco.mj_step(model, data, nstep=chunk)
            done += chunk
            bad = data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
            if bad or not np.all(np.isfinite(data.qpos)):
                finite = np.all(np.isfinite(stepper.arrays()["qvel"]), axis=1)
                when = (int(np.argmin(finite)) if not finite.all() else len(finite)) * timestep
                raise SimulationError(
                    f"the simulation went unstable at t = {when:.4f} s (condition {condition}, "
                    f"timestep {timestep:g} s): {warnings[0].rstrip('.') if warnings else 'non-finite state'}; "
                    "check the stiffnesses and masses or try a smaller timestep"
                )
        # Record the final state (the control callback runs in mj_forward).
        mujoco.mj_forward(model, data)
    wall_time = time.perf_counter() - wall_start

    rec = stepper.arrays()
    n = steps + 1
    if rec["qpos"].shape[0] != n:  # a bug, not user input
        raise AssertionError(f"recorded {rec['qpos'].shape[0]} states for {n} steps")
    t = np.arange(n) * timestep
    stroke = stepper.lock_length - rec["length"]
    stroke_rate = -rec["rate"]
    qvel = rec["qvel"]
    accel = np.zeros((n, 3))
    accel[:-1] = np.diff(qvel[:, 0:3], axis=0) / timestep
    accel[-1] = accel[-2]
    accel_mag = np.linalg.norm(accel[:-1], axis=1)

    # Energy budget: initial = final + dissipated (oil and seal in the dampers, contact damping
    # and friction at the pads). The damper's dissipative force acts over each step's stroke.
    fd = forces.damper_forces(stroke[:-1], stroke_rate[:-1], cfg.damper)
    damper_dissipated = float(np.sum((fd.oil + fd.seal) * np.diff(stroke, axis=0)))
    dissipated = damper_dissipated + stepper.contact_dissipated
    kinetic1, potential1 = _mechanical_energy(model, data)
    stored0 = _stored_energy(cfg, stroke[0], rec["distance"][0])
    stored1 = _stored_energy(cfg, stroke[-1], rec["distance"][-1])
    initial = kinetic0 + potential0 + stored0
    final = kinetic1 + potential1 + stored1
    scale = kinetic0 + abs(potential0 - potential1)
    energy_error = abs(initial - final - dissipated) / scale if scale > 0 else 0.0
    if energy_error > ENERGY_ERROR_LIMIT:
        raise SimulationError(
            f"the energy budget of condition {condition} is off by {100 * energy_error:.1f} % "
            f"(limit {100 * ENERGY_ERROR_LIMIT:.0f} %): timestep {timestep:g} s is too coarse for "
            "these stiffnesses and masses; try a smaller timestep"
        )

    axis = Rotation.from_quat(rec["qpos"][:, 3:7], scalar_first=True).apply([0.0, 0.0, 1.0])
    if vm.ground_kind == "hfield":  # height of the rim above the terrain (docs/model.md, c_min)
        placed = terrain.placed_height_map(model, vm.ground)
        clearance = terrain.rim_clearance_on_terrain(cfg, rec["qpos"], placed)
    else:
        clearance = rim_clearance(cfg, rec["qpos"][:, 0:3], axis, vm.ground_normal)
    tilt = np.degrees(np.arccos(np.clip(axis @ axis[0], -1.0, 1.0)))

    strut = rec["strut"]
    leg_f, leg_s = strut.max(axis=0), stroke.max(axis=0)
    k_a = int(np.argmax(accel_mag))
    k_f = np.unravel_index(int(np.argmax(strut)), strut.shape)[0]
    k_s = np.unravel_index(int(np.argmax(stroke)), stroke.shape)[0]
    k_c = int(np.argmin(clearance))
    tilt_max = float(tilt.max())
    stable = bool(tilt_max < cfg.requirements.tipping_limit_deg and clearance.min() > 0.0)

    trajectory = None
    if record:
        trajectory = Trajectory(
            time=t,
            qpos=rec["qpos"],
            qvel=qvel,
            accel=accel,
            stroke=stroke,
            stroke_rate=stroke_rate,
            strut_force=strut,
            contact_force=rec["contact_force"],
            pad_distance=rec["distance"],
            clearance=clearance,
            tilt_deg=tilt,
            ground_normal=vm.ground_normal,
            hard_points=rec["hard_points"],
        )
    return LandingResult(
        condition=condition,
        a_max=float(accel_mag[k_a]),
        t_a_max=float(t[k_a]),
        f_max=float(strut[k_f].max()),
        t_f_max=float(t[k_f]),
        s_max=float(stroke[k_s].max()),
        t_s_max=float(t[k_s]),
        c_min=float(clearance[k_c]),
        t_c_min=float(t[k_c]),
        tilt_max_deg=tilt_max,
        stable=stable,
        energy_error=float(energy_error),
        legs=[{"f_max": float(f), "s_max": float(s)} for f, s in zip(leg_f, leg_s)],
        wall_time=wall_time,
        sim_time=sim_time,
        energy={
            "initial": initial,
            "final": final,
            "dissipated_damper": damper_dissipated,
            "dissipated_contact": stepper.contact_dissipated,
        },
        trajectory=trajectory,
    )
