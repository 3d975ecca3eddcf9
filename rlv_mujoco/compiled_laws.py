"""The callback path's force laws compiled: native/laws.c (built into rlv_mujoco._laws by pip
install, or ``python setup.py build_ext --inplace``) driven through ctypes, with the interface of
rlv_mujoco.callback_laws._Stepper. "Compiled", not "native": native is the config's word for the
stock-MuJoCo path (rlv_mujoco.native_model).
"""

from __future__ import annotations

import ctypes
import functools

import mujoco
import numpy as np

from . import _laws, forces
from .callback_laws import contact_parameters
from .config import Condition, Config
from .touchdown import BODY_POINTS, GroundFrame
from .vehicle import VehicleModel

MAX_LEGS = 8  # native/laws.c's arrays; the config allows vehicle.legs in [3, 8]

_COMPILED_CONTACT = ("stiffness", "exponent", "damping", "depth", "mu_static", "mu_dynamic", "v_static",
                   "v_dynamic", "stick_stiffness", "stick_damping", "pad_radius", "hull_radius", "hull_half_length",
                   "hull_stiffness", "hull_exponent", "hull_damping", "hull_depth")


class _CompiledState(ctypes.Structure):
    """Mirror of rlv_state in native/laws.c (same fields, same order; checked by its size)."""

    _fields_ = (
        [(name, ctypes.c_double) for name in (
            "air_area", "p0", "v0", "gamma", "p_atm", "min_volume", "oil_comp", "oil_ext", "seal0",
            "seal_v", "stroke_limit", "stop_stiffness", "preload", "lock_length") + _COMPILED_CONTACT + ("dt",)]
        + [("ground_origin", ctypes.c_double * 3), ("ground_rot", ctypes.c_double * 9)]
        + [(name, ctypes.c_double) for name in ("half_x", "half_y", "cell_x", "cell_y", "h_max")]
        + [("heights", ctypes.c_void_p)]
        + [(name, ctypes.c_int) for name in ("nrow", "ncol", "nq", "nv", "legs", "steps", "k", "root", "body")]
        + [("shells", ctypes.c_int * MAX_LEGS), ("sites_c", ctypes.c_int * MAX_LEGS),
           ("act_leg", ctypes.c_int * 64), ("hard_sites", ctypes.c_int * (3 * MAX_LEGS))]
        + [(name, ctypes.c_void_p) for name in (
            "qpos", "qvel", "ten_length", "ten_velocity", "site_xpos", "cvel", "subtree_com", "xfrc", "xipos",
            "xmat", "rec_qpos", "rec_qvel", "rec_length", "rec_rate", "rec_strut", "rec_distance", "rec_contact",
            "rec_sites")]
        + [("current", ctypes.c_double * MAX_LEGS), ("bristle", ctypes.c_double * (3 * (MAX_LEGS + BODY_POINTS))),
           ("engaged", ctypes.c_int * (MAX_LEGS + BODY_POINTS)), ("contact_dissipated", ctypes.c_double)]
        + [("pending", ctypes.c_int * BODY_POINTS)]
        + [(name, ctypes.c_double * BODY_POINTS) for name in ("pending_excess", "pending_rate", "pending_power")]
        + [(name, ctypes.c_double * (3 * BODY_POINTS)) for name in ("pending_normal", "pending_force")]
        + [("rec_support", ctypes.c_void_p), ("support_every", ctypes.c_int)]
    )


class _CompiledPin(ctypes.Structure):
    """Mirror of rlv_pin in native/laws.c: a metering pin's points (the arrays stay with the stepper)."""

    _fields_ = [("points", ctypes.c_int), ("stroke", ctypes.c_void_p), ("area", ctypes.c_void_p),
                ("numerator", ctypes.c_double), ("cd", ctypes.c_double), ("square", ctypes.c_double)]


@functools.cache
def _compiled_library():
    """The compiled laws (built by pip install from native/laws.c)."""
    lib = ctypes.CDLL(_laws.__file__)
    lib.rlv_state_size.restype = ctypes.c_size_t
    if lib.rlv_state_size() != ctypes.sizeof(_CompiledState):  # a stale build or a bug, not user input
        raise AssertionError("native/laws.c and compiled_laws._CompiledState disagree: rebuild the compiled laws "
                             "(python setup.py build_ext --inplace)")
    lib.rlv_bind.argtypes = [ctypes.POINTER(_CompiledState)]
    lib.rlv_bind.restype = None
    lib.rlv_control.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    lib.rlv_control.restype = None
    lib.rlv_act_bias.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
    lib.rlv_act_bias.restype = ctypes.c_double
    lib.rlv_stick_energy.argtypes = [ctypes.POINTER(_CompiledState)]
    lib.rlv_stick_energy.restype = ctypes.c_double
    lib.rlv_bind_pin.argtypes = [ctypes.POINTER(_CompiledPin)]
    lib.rlv_bind_pin.restype = None
    return lib


def load_compiled_laws() -> None:
    """Load the compiled laws now (a worker process does, as it starts, before its first landing)."""
    _compiled_library()


class _CompiledStepper:
    """_Stepper's laws and records, run by native/laws.c: same interface for simulate()."""

    def __init__(self, vm: VehicleModel, cfg: Config, cond: Condition, steps: int, lock_length: float,
                 ground: GroundFrame, hard_points: bool = False, support_every: int | None = None):
        lib = _compiled_library()
        legs = self.legs = cfg.vehicle.legs
        self.lib = lib
        d = cfg.damper
        s = self.state = _CompiledState()
        for name in ("air_area", "p0", "v0", "gamma", "p_atm", "stroke_limit", "stop_stiffness", "seal_v"):
            setattr(s, name, getattr(d, name))
        for name, value in forces.damper_coefficients(d).items():
            setattr(s, name, value)
        for name, value in contact_parameters(cfg, cond, vm.model.opt.timestep).items():
            setattr(s, name, value)
        s.lock_length = self.lock_length = lock_length
        s.dt = vm.model.opt.timestep
        self._bind_ground(ground)
        s.nq, s.nv, s.legs, s.steps, s.k = vm.model.nq, vm.model.nv, legs, steps, 0
        s.root, s.body = int(vm.model.body_rootid[vm.shells[0]]), vm.body
        if legs > MAX_LEGS or vm.model.nu > 64:
            raise AssertionError(f"the compiled laws take at most {MAX_LEGS} legs and 64 actuators")  # a bug
        s.shells[:legs], s.sites_c[:legs] = vm.shells, vm.sites_c
        s.act_leg[:] = [-1] * 64
        for leg, actuator in enumerate(vm.actuators):
            s.act_leg[actuator] = leg
        s.hard_sites[: 3 * legs] = vm.sites_a + vm.sites_b + vm.sites_c
        points = legs + BODY_POINTS
        # Row shapes of the records. They grow as the run does (reserve): a run may go on to
        # EXTENSION_LIMIT, and zeroing that many rows up front cost more than a 1 s landing's stepping.
        self.shapes = {"qpos": (s.nq,), "qvel": (s.nv,), "length": (legs,), "rate": (legs,), "strut": (legs,),
                       "distance": (points,), "contact_force": (points, 3)}
        if hard_points:
            self.shapes["hard_points"] = (3, legs, 3)
        # The verdict's support points (Judge.support_rows): every support_every-th row only.
        self.support_every = support_every
        s.support_every = support_every or 1
        self.records: dict[str, np.ndarray] = {}
        self.capacity = 0
        self.reserve(1)
        self.pin = None
        if d.orifice_profile is not None:
            self.pin_points = np.ascontiguousarray(np.array(d.orifice_profile, float).T)  # kept alive here
            self.pin = _CompiledPin(len(d.orifice_profile), self.pin_points[0].ctypes.data,
                                  self.pin_points[1].ctypes.data, d.rho * d.oil_area**3, d.cd, 2.0)

    def _bind_ground(self, ground: GroundFrame) -> None:
        s = self.state
        s.ground_origin[:] = ground.origin
        s.ground_rot[:] = ground.rot
        if ground.grid is None:
            s.heights = None
            return
        grid = ground.grid
        self.heights = np.ascontiguousarray(grid.heights, dtype=float)  # kept alive with the stepper
        s.heights = self.heights.ctypes.data
        s.nrow, s.ncol = grid.nrow, grid.ncol
        s.half_x, s.half_y, s.cell_x, s.cell_y, s.h_max = grid.half_x, grid.half_y, grid.dx, grid.dy, grid.h_max

    @property
    def steps(self) -> int:
        return int(self.state.steps)

    @steps.setter
    def steps(self, value: int) -> None:
        self.state.steps = int(value)

    @property
    def k(self) -> int:
        return int(self.state.k)

    def bind(self, data: mujoco.MjData) -> None:
        s = self.state
        self.views = {name: getattr(data, name) for name in (
            "qpos", "qvel", "ten_length", "ten_velocity", "site_xpos", "cvel", "subtree_com", "xfrc_applied",
            "xipos", "xmat")}
        for name, view in self.views.items():
            if not view.flags["C_CONTIGUOUS"] or view.dtype != np.float64:  # a bug, not input
                raise AssertionError(f"MjData.{name} is not a contiguous float64 array")
            setattr(s, "xfrc" if name == "xfrc_applied" else name, view.ctypes.data)
        self.lib.rlv_bind(ctypes.byref(s))
        self.lib.rlv_bind_pin(None if self.pin is None else ctypes.byref(self.pin))
        self.control, self.act_bias = self.lib.rlv_control, self.lib.rlv_act_bias

    @property
    def contact_dissipated(self) -> float:
        return float(self.state.contact_dissipated)

    def stick_energy(self) -> float:
        return float(self.lib.rlv_stick_energy(ctypes.byref(self.state)))

    def reserve(self, rows: int) -> None:
        """Room for ``rows`` records (at most the run's longest, ``steps`` + 1), the rows so far kept:
        the C side writes through the pointers in the state, which move with the buffers."""
        if rows <= self.capacity:
            return
        rows = min(max(rows, int(1.5 * self.capacity)), self.state.steps + 1)
        s, kept = self.state, self.state.k
        for name, shape in self.shapes.items():
            buffer = np.zeros((rows, *shape))
            if kept:
                buffer[:kept] = self.records[name][:kept]
            self.records[name] = buffer
            setattr(s, "rec_" + {"contact_force": "contact", "hard_points": "sites"}.get(name, name), buffer.ctypes.data)
        if self.support_every:
            every, kept_rows = self.support_every, (kept + self.support_every - 1) // self.support_every
            buffer = np.zeros(((rows - 1) // every + 1, self.legs + 1, 3))
            if kept_rows:
                buffer[:kept_rows] = self.support[:kept_rows]
            self.support = buffer
            s.rec_support = buffer.ctypes.data
        self.capacity = rows

    def arrays(self) -> dict[str, np.ndarray]:
        """The records so far, one row per step; with ``support_every``, also "support": each pad's C
        and the centre of mass (rows, legs + 1, 3) at every support_every-th step from the first."""
        k = self.state.k
        out = {name: buffer[:k] for name, buffer in self.records.items()}
        if self.support_every:
            out["support"] = self.support[: (k + self.support_every - 1) // self.support_every]
        return out




# The names before the physics split (native meant these compiled laws; it now means stock MuJoCo only)
_NativeState, _NativePin, _NativeStepper, _native_library = _CompiledState, _CompiledPin, _CompiledStepper, _compiled_library
