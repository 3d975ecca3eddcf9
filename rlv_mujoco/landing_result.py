"""One landing's result, below both physics paths: its recorded arrays (:class:`Trajectory`), the
verdict (settled, tipped or unsettled: :class:`Judge`, docs/landing_verdict.md), the run's length and
the responses computed from the arrays (:func:`build_result`, one registry entry each in
rlv_mujoco.responses).

The callback path (rlv_mujoco.callback_model) and the stock-MuJoCo path (rlv_mujoco.native_model)
each step their model, record its arrays, judge the run with :class:`Judge` and hand the arrays, the
verdict and their own energy budget to :func:`build_result`. Neither computes a response itself.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields

import mujoco
import numpy as np

from . import responses, stability
from .config import Condition, Config
from .errors import ConfigError, SimulationError
from .touchdown import GroundFrame
from .vehicle import VehicleModel

# "settled": it cannot tip any more; "tipped": turning over an edge of its pads, on its body, or at
# rest past the tipping limit; "unsettled": neither by EXTENSION_LIMIT (not stable: a Monte Carlo
# counts it as a failure it could not judge).
OUTCOMES = ("settled", "tipped", "unsettled")
# A run whose energy budget is off by more is reported, not trusted (docs/timestep.md: the
# reference and the design-space corners close to 0.13 % at the default timestep).
ENERGY_ERROR_LIMIT = 0.01
MAX_STEPS = 5_000_000  # steps of one landing (1000 s at the default timestep): its arrays fit in memory
# A landing undecided by then (s simulated, or its duration if longer) is "unsettled". Generous: the
# verdict is physical, the bound only caps the cost (near the tipping boundary landings settle
# after up to 8.5 s and tip by 4 s; docs/landing_verdict.md).
EXTENSION_LIMIT = 30.0
EXTENSION_CHUNK = 0.25  # s, simulated between two looks at whether the landing has settled
TOPPLE_SAMPLE = 0.01  # s, between two looks at the centre of mass against the pads' polygon
SETTLE_WINDOW = 0.2  # s, the stretch over which a settled landing has its pads down and low energy
SETTLE_ENERGY_FRACTION = 0.01  # kinetic energy left, as a fraction of the energy that tips it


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
    pad_distance: np.ndarray  # (n, legs) signed pad-ground distance (exact near the ground;
    #                           far above a height field, the height above it)
    body_distance: np.ndarray  # (n, 2) the same for the lowest points of the hull's bottom and top rims
    body_contact_force: np.ndarray  # (n, 2, 3) ground force at those points, world frame
    clearance: np.ndarray     # (n,) smallest distance of the hull (either rim) to the ground
    tilt_deg: np.ndarray      # (n,) axis angle from the vertical
    ground_normal: np.ndarray  # (3,)
    hard_points: np.ndarray   # (n, 3, legs, 3) world A, B, C of each leg (MuJoCo's site positions)

    def as_arrays(self) -> dict[str, np.ndarray]:
        return {k: v for k, v in self.__dict__.items() if isinstance(v, np.ndarray)}


@dataclass
class LandingResult:
    """The responses of one landing (the registry's, rlv_mujoco.responses), the verdict, the energy
    budget's terms and, when recorded, the trajectory. A response registered without a field here
    is in ``extra`` and read as an attribute all the same."""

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
    stable: bool              # settled (outcome == "settled"): neither tipped nor left unjudged
    outcome: str              # one of OUTCOMES
    energy_error: float
    eta: float | None  # shock absorber efficiency of the leg that carries f_max (None: no stroke)
    legs: list[dict]
    wall_time: float
    sim_time: float           # simulated, s: the duration, or longer when the landing was extended
    energy: dict = field(default_factory=dict)
    trajectory: Trajectory | None = field(default=None, repr=False)
    notes: list[str] = field(default_factory=list)  # where a model was used beyond its validity
    extra: dict = field(default_factory=dict)  # responses of the registry that have no field above

    def __getattr__(self, name: str):
        extra = self.__dict__.get("extra")
        if extra is not None and name in extra:
            return extra[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def to_dict(self) -> dict:
        """``rlv simulate --json``: the condition, every response of the registry (in its order, each
        followed by its time), the legs, the wall and simulated times."""
        out = {k: getattr(self, k) for k in ("condition",) + responses.response_keys()}
        out["legs"] = self.legs
        out["wall_time"] = self.wall_time
        out["sim_time"] = self.sim_time
        return out


def cg_acceleration(qvel: np.ndarray, timestep: float) -> np.ndarray:
    """(n, 3) acceleration of the free joint (the CG, world frame) over each recorded step: dv/dt to
    the next state; the last row repeats the one before (no step follows the final state)."""
    accel = np.zeros((len(qvel), 3))
    accel[:-1] = np.diff(qvel[:, 0:3], axis=0) / timestep
    accel[-1] = accel[-2]
    return accel


# --- the verdict: settled, tipped or neither -------------------------------------------------------


def body_axis(qpos: np.ndarray) -> np.ndarray:
    """The body's z axis (the vehicle axis) in the world, for each row of qpos: the third column
    of the rotation matrix of the free joint's unit quaternion (w, x, y, z)."""
    w, x, y, z = qpos[:, 3], qpos[:, 4], qpos[:, 5], qpos[:, 6]
    return np.column_stack([2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)])


def tilt_deg(qpos: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """Angle (deg) of the body axis from the vertical (world up: gravity acts along -z), or from
    ``reference``, for each row of qpos."""
    axis = body_axis(qpos)
    if reference is None:  # the axis's z component is its cosine to the vertical, exactly
        return np.degrees(np.arccos(np.clip(axis[:, 2], -1.0, 1.0)))
    return np.degrees(np.arccos(np.clip(axis @ np.asarray(reference, float), -1.0, 1.0)))


def run_limit(steps: int, timestep: float, extend: bool) -> int:
    """The most steps a landing of ``steps`` (its duration) may run: with ``extend``, until
    EXTENSION_LIMIT seconds (or its duration, if longer), at most MAX_STEPS."""
    if not extend:
        return steps
    return min(max(steps, int(round(EXTENSION_LIMIT / timestep))), MAX_STEPS)


def landing_outcome(verdict: str | None, clearance_min: float) -> str:
    """The outcome of a run from its judge's ``verdict`` (None: undecided) and the hull's least
    clearance: "tipped" if the hull reached the ground."""
    if clearance_min <= 0.0:
        return "tipped"
    return verdict if verdict in ("settled", "tipped") else "unsettled"


class Judge:
    """Has the landing tipped or settled? (docs/landing_verdict.md)

    Tipped: the hull touched the ground; or the plumb line through the centre of mass passed
    outside the polygon of the pads and was moving further out (it is turning over an edge), looked
    at every TOPPLE_SAMPLE; or it settled (below) with its axis further than the tipping limit from
    the vertical. Settled: at least three pads on the ground within the last SETTLE_WINDOW, the
    centre of mass above the polygon of the pads, and kinetic energy below SETTLE_ENERGY_FRACTION of
    the energy stability margin over that window.

    Every row is looked at once, at fixed rows (every TOPPLE_SAMPLE from the start), however the
    run is cut into chunks: the verdict of a trajectory does not depend on where it is looked at
    from, so not on the condition's duration either.
    """

    def __init__(self, vm: VehicleModel, cfg: Config, ground: GroundFrame, timestep: float):
        veh = cfg.vehicle
        self.vm, self.legs = vm, veh.legs
        self.window = max(1, int(round(SETTLE_WINDOW / timestep)))
        self.sample = max(1, int(round(TOPPLE_SAMPLE / timestep)))
        self.tipping_limit = cfg.requirements.tipping_limit_deg
        self.mass = veh.mass + veh.legs * cfg.leg.lower_mass
        self.inertia = (veh.inertia[0], veh.inertia[2], veh.inertia[1])  # body frame: z is the axis
        self.weight = self.mass * veh.gravity
        self.pad_offset = cfg.leg.pad_radius * np.asarray(ground.up)  # pad centre to its ground point
        self.scratch = mujoco.MjData(vm.model)
        self.root = int(vm.model.body_rootid[vm.body])
        self.sites_c = list(vm.sites_c)
        self.seen, self.hull_min = 0, math.inf
        self.next_sample, self.overhang = 0, math.inf  # the next row to look at for toppling, the last's
        self.tipped = False

    def _support(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pads' lowest points and the whole vehicle's centre of mass (world) in state ``qpos``.
        Tipping is turning over an edge of the polygon of all the pads: a pad lifted off while the
        vehicle rocks catches it before it could turn over the diagonal it rocks about."""
        scratch, model = self.scratch, self.vm.model
        scratch.qpos[:] = qpos
        mujoco.mj_kinematics(model, scratch)
        mujoco.mj_comPos(model, scratch)
        return scratch.site_xpos[self.sites_c] - self.pad_offset, scratch.subtree_com[self.root]

    def __call__(self, rec: dict[str, np.ndarray]) -> str | None:
        qpos, distance = rec["qpos"], rec["distance"]
        n = len(qpos)
        if n == 0:  # nothing simulated yet
            return None
        if self.seen < n:  # only the rows since the last look
            self.hull_min = min(self.hull_min, float(distance[self.seen:n, self.legs:].min()))
            self.seen = n
        support = rec.get("support")  # the compiled laws record the support points at the samples
        if support is not None and not self.tipped and self.next_sample < n:
            self._topple_recorded(support, n)
        while not self.tipped and self.next_sample < n:
            overhang = stability.support_overhang(*self._support(qpos[self.next_sample]))
            # outside the polygon and further out than a sample ago: going over an edge
            self.tipped = 0.0 < overhang and self.overhang < overhang
            self.overhang, self.next_sample = overhang, self.next_sample + self.sample
        if self.tipped or self.hull_min < 0.0:
            self.tipped = True
            return "tipped"
        if not self.settled(qpos, rec["qvel"], distance[:, : self.legs]):
            return None
        # at rest on its pads, but leaning past the limit the requirements allow
        return "tipped" if tilt_deg(qpos[-1:])[0] >= self.tipping_limit else "settled"

    def _topple_recorded(self, support: np.ndarray, n: int) -> None:
        """The toppling look at the samples up to row ``n`` from ``support`` (rows, legs + 1, 3): each
        sample's pads' C and centre of mass, as MuJoCo computed them while stepping (the same numbers
        as _support's kinematics of that state). Where the plumb line is inside the pads' ring
        (stability.inside_support) the overhang is <= 0: no tipping there, and the next sample tips
        on any positive overhang, as it would after the exact value; the others, and the last, are
        worked out exactly."""
        first, last = self.next_sample // self.sample, (n - 1) // self.sample
        block = support[first:last + 1]
        pads, cgs = block[:, : self.legs] - self.pad_offset, block[:, self.legs]
        inside = stability.inside_support(pads, cgs)
        for j in range(len(block)):
            exact = not inside[j] or j == len(block) - 1
            overhang = stability.support_overhang(pads[j], cgs[j]) if exact else 0.0
            self.tipped = 0.0 < overhang and self.overhang < overhang
            self.overhang, self.next_sample = overhang, self.next_sample + self.sample
            if self.tipped:
                return

    def settled(self, qpos: np.ndarray, qvel: np.ndarray, pad_distance: np.ndarray) -> bool:
        if len(qpos) < self.window:
            return False
        recent = slice(len(qpos) - self.window, None)
        if np.any(pad_distance[recent] < 0.0, axis=0).sum() < 3:  # standing: three pads down lately
            return False
        pads, cg = self._support(qpos[-1])
        margin = stability.energy_stability_margin(pads, cg, self.weight)
        energy = stability.rigid_kinetic_energy(qvel[recent], self.mass, self.inertia).max()
        return margin > 0.0 and energy < SETTLE_ENERGY_FRACTION * margin



_Judge = Judge  # the name before the physics split


# --- the run's length -------------------------------------------------------------------------


def _check_seconds(name: str, value) -> None:
    """An argument in seconds of the API: a programming error unless finite and > 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name}: expected a number of seconds, got {value!r}")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be a finite number of seconds > 0, got {value!r}")


def run_length(cfg: Config, condition: str, timestep, duration) -> tuple[Condition, float, int]:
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


_run_length = run_length  # the name before the physics split


# --- the responses, from the recorded arrays ----------------------------------------------------------


@dataclass(frozen=True)
class RecordedLanding:
    """What a response of the registry is computed from (``Response.compute``): the run's arrays,
    its outcome (settled, tipped or unsettled) and its path's energy budget error."""

    trajectory: Trajectory
    outcome: str
    energy_error: float


_FIELDS = frozenset(f.name for f in fields(LandingResult))


def check_energy_budget(energy_error: float, condition: str, timestep: float, model: str = "") -> None:
    """A SimulationError when the budget is off by more than ENERGY_ERROR_LIMIT (``model``: the
    path's words in the message, " (native model)")."""
    if energy_error > ENERGY_ERROR_LIMIT:
        raise SimulationError(
            f"the energy budget of condition {condition}{model} is off by {100 * energy_error:.1f} % "
            f"(limit {100 * ENERGY_ERROR_LIMIT:.0f} %): timestep {timestep:g} s is too coarse for "
            "these stiffnesses and masses; try a smaller timestep"
        )


def build_result(condition: str, trajectory: Trajectory, verdict: str | None, energy_error: float,
                 energy: dict, *, timestep: float, wall_time: float, record: bool = True,
                 notes: list[str] | None = None, model: str = "") -> LandingResult:
    """The LandingResult of a finished run of either path: its energy budget checked
    (:func:`check_energy_budget`), the outcome from the judge's ``verdict`` (None: undecided) and
    the clearance, then every response of the registry (rlv_mujoco.responses.LANDING_RESPONSES,
    read when called) computed once from ``trajectory``; the trajectory is attached with
    ``record``."""
    check_energy_budget(energy_error, condition, timestep, model)
    run = RecordedLanding(trajectory, landing_outcome(verdict, float(trajectory.clearance.min())), float(energy_error))
    values: dict = {}
    legs: list[dict] = [{} for _ in range(trajectory.strut_force.shape[1])]
    for entry in responses.LANDING_RESPONSES:
        got = entry.compute(run)
        if entry.time:
            values[entry.name], values[entry.time] = got
        else:
            values[entry.name] = got
        if entry.per_leg:
            for leg, value in zip(legs, entry.compute_legs(run)):
                leg[entry.name] = value
    n = len(trajectory.time)
    return LandingResult(
        condition=condition, **{k: v for k, v in values.items() if k in _FIELDS}, legs=legs, wall_time=wall_time,
        sim_time=round((n - 1) * timestep, 12), energy=energy, trajectory=trajectory if record else None,
        notes=list(notes or []), extra={k: v for k, v in values.items() if k not in _FIELDS},
    )
