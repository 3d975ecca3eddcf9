"""The callback path (``[physics] model = "callbacks"``): one landing with the paper's force laws
applied from this process at every step.

MuJoCo integrates the rigid-body dynamics (semi-implicit Euler). The damper is each pillar
tendon's user actuator, its force supplied by MuJoCo's act_bias callback; the ground law (the
footpads and the hull's two rims against the ground, :class:`~rlv_mujoco.touchdown.GroundFrame`) is
applied in the control callback, which runs once per step after MuJoCo has computed positions and
velocities and before it computes accelerations. The laws run compiled (rlv_mujoco.compiled_laws,
native/laws.c) or as Python callbacks (rlv_mujoco.callback_laws, their reference). Both callbacks
are process-global, so they are installed for one run under a lock and removed after it
(:func:`_installed_callbacks`).

A landing runs its condition's duration, then goes on in chunks until it has settled or tipped
(:class:`~rlv_mujoco.landing_result.Judge`), at most to EXTENSION_LIMIT seconds; the recorded
arrays, the verdict and the energy budget go to :func:`~rlv_mujoco.landing_result.build_result`.
"""

from __future__ import annotations

import contextlib
import threading
import time

import mujoco
import numpy as np

from . import forces, terrain
from .callback_laws import _Stepper
from .compiled_laws import MAX_LEGS, _CompiledStepper
from .config import Config
from .errors import GeometryError, SimulationError
from .geometry import geometry
from .landing_result import (
    EXTENSION_CHUNK, Judge, LandingResult, Trajectory, body_axis, build_result, cg_acceleration, run_length,
    run_limit, tilt_deg,
)
from .touchdown import GroundFrame, initial_state, rim_clearance
from .vehicle import TIMESTEP, VehicleModel, build

_CALLBACK_LOCK = threading.Lock()
_CHUNK = 250  # steps between checks for divergence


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


def _advance(model, data, stepper, rows: int, condition: str, timestep: float, warnings: list[str]) -> None:
    """Step until ``rows`` states are recorded, checking for divergence every _CHUNK steps."""
    if hasattr(stepper, "reserve"):  # the compiled records: room for these rows and the final state
        stepper.reserve(rows + 1)
    while stepper.k < rows:
        mujoco.mj_step(model, data, nstep=min(_CHUNK, rows - stepper.k))
        bad = data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
        if bad or not np.all(np.isfinite(data.qpos)):
            finite = np.all(np.isfinite(stepper.arrays()["qvel"]), axis=1)
            when = (int(np.argmin(finite)) if not finite.all() else len(finite)) * timestep
            raise SimulationError(
                f"the simulation went unstable at t = {when:.4f} s (condition {condition}, "
                f"timestep {timestep:g} s): {warnings[0].rstrip('.') if warnings else 'non-finite state'}; "
                "check the stiffnesses and masses or try a smaller timestep"
            )


def _run(model, data, stepper, judge: Judge, steps: int, limit: int, condition: str, timestep: float,
         warnings: list[str]) -> str | None:
    """The condition's ``steps``, then chunks of EXTENSION_CHUNK until the judge decides or
    ``limit`` steps are done; the judge's last word (None: undecided)."""
    chunk = max(1, int(round(EXTENSION_CHUNK / timestep)))
    _advance(model, data, stepper, steps, condition, timestep, warnings)
    while True:
        verdict = judge(stepper.arrays())
        if verdict is not None or stepper.k >= limit:
            return verdict
        _advance(model, data, stepper, min(stepper.k + chunk, limit), condition, timestep, warnings)


def _mechanical_energy(model, data) -> tuple[float, float]:
    mujoco.mj_energyPos(model, data)
    mujoco.mj_energyVel(model, data)
    return float(data.energy[1]), float(data.energy[0])  # kinetic, gravitational


def _stored_energy(cfg: Config, stroke: np.ndarray, distance: np.ndarray) -> float:
    """Air springs, stops and contact springs (pads, then the hull points with the hull's law) in
    one recorded state."""
    legs = cfg.vehicle.legs
    springs = np.concatenate([forces.contact_spring_energy(-distance[:legs], cfg.contact),
                              forces.contact_spring_energy(-distance[legs:], forces.hull_contact(cfg.contact, cfg.vehicle))])
    return float(
        np.sum(forces.air_energy(stroke, cfg.damper))
        + np.sum(forces.stop_energy(stroke, cfg.damper))
        + np.sum(springs)
    )


def _energy_budget(cfg: Config, model, data, stepper, rec, stroke, stroke_rate, start: tuple[float, float]):
    """Relative error of initial = final + dissipated (oil and seal in the dampers, contact damping
    and friction), and its terms. The damper's dissipative force acts over each step's stroke; the
    stick springs' energy at the end is stored, not dissipated."""
    kinetic0, potential0 = start
    oil = forces.oil_force(stroke[:-1], stroke_rate[:-1], cfg.damper)  # the dissipative parts only
    seal = forces.seal_force(stroke_rate[:-1], cfg.damper)
    damper_dissipated = float(np.sum((oil + seal) * np.diff(stroke, axis=0)))
    stick = stepper.stick_energy()
    contact_dissipated = stepper.contact_dissipated - stick
    kinetic1, potential1 = _mechanical_energy(model, data)
    initial = kinetic0 + potential0 + _stored_energy(cfg, stroke[0], rec["distance"][0])
    final = kinetic1 + potential1 + _stored_energy(cfg, stroke[-1], rec["distance"][-1]) + stick
    scale = kinetic0 + abs(potential0 - potential1)
    error = abs(initial - final - damper_dissipated - contact_dissipated) / scale if scale > 0 else 0.0
    terms = {"initial": initial, "final": final, "dissipated_damper": damper_dissipated,
             "dissipated_contact": contact_dissipated, "stored_friction": stick}
    return float(error), terms


def _check_legs(cfg: Config) -> None:
    if not 3 <= cfg.vehicle.legs <= MAX_LEGS:  # the config refuses these: reaching here is a bug
        raise ValueError(f"the landing takes 3 to {MAX_LEGS} legs, got {cfg.vehicle.legs}")



def simulate_callbacks(
    cfg: Config,
    condition: str,
    *,
    timestep: float = TIMESTEP,
    duration: float | None = None,
    record: bool = True,
    compiled: bool = True,
    extend: bool = True,
) -> LandingResult:
    """One landing of ``cfg`` in the named condition on the callback path, whatever its [physics]
    model says (rlv_mujoco.landing.simulate picks the path; its arguments are these).
    ``compiled=False`` runs the force laws as Python callbacks (the reference the compiled ones
    are tested against) instead of native/laws.c."""
    cond, nominal, steps = run_length(cfg, condition, timestep, duration)
    _check_legs(cfg)
    geo = geometry(cfg)
    if not geo.valid:
        raise GeometryError(f"invalid leg topology: {geo.reason}")
    vm = build(cfg, cond, timestep)
    model = vm.model
    ground = GroundFrame(vm)
    data = initial_state(vm, cfg, cond, ground, condition)
    limit = run_limit(steps, timestep, extend)
    # the strut's lock length is the deployed pillar length, from the geometry checked above
    judge = Judge(vm, cfg, ground, timestep)
    if compiled:  # the compiled laws also record the verdict's support points at its samples
        stepper = _CompiledStepper(vm, cfg, cond, limit, geo.l_max, ground, hard_points=record,
                                   support_every=judge.sample)
    else:
        stepper = _Stepper(vm, cfg, cond, limit, geo.l_max, ground, hard_points=record)
    stepper.bind(data)

    start = _mechanical_energy(model, data)
    wall_start = time.perf_counter()
    warnings: list[str] = []
    with _installed_callbacks(stepper.control, stepper.act_bias, warnings):
        verdict = _run(model, data, stepper, judge, steps, limit, condition, timestep, warnings)
        stepper.steps = stepper.k  # the final state is the last record; its force never acts
        mujoco.mj_forward(model, data)  # the control callback records it
    wall_time = time.perf_counter() - wall_start
    rec = stepper.arrays()
    if rec["qpos"].shape[0] != stepper.steps + 1:  # a bug, not user input
        raise AssertionError(f"recorded {rec['qpos'].shape[0]} states for {stepper.steps} steps")
    if not np.any(rec["distance"][:, : cfg.vehicle.legs] < 0.0):
        raise SimulationError(
            f"no footpad touched the ground in condition {condition} within {stepper.steps * timestep:g} s "
            f"(its duration {nominal:g} s{', extended' if extend else ''}): the vehicle is still falling; "
            "give the condition a longer duration"
        )
    trajectory = _trajectory(cfg, vm, rec, stepper.lock_length, timestep)
    energy_error, energy = _energy_budget(cfg, model, data, stepper, rec, trajectory.stroke,
                                          trajectory.stroke_rate, start)
    return build_result(condition, trajectory, verdict, energy_error, energy, timestep=timestep,
                        wall_time=wall_time, record=record)


def _clearance(cfg: Config, vm: VehicleModel, qpos: np.ndarray) -> np.ndarray:
    """Smallest distance of the hull to the ground, per state (docs/model.md, c_min)."""
    if vm.ground_kind == "hfield":  # height of the rims above the terrain
        return terrain.rim_clearance_on_terrain(cfg, qpos, terrain.placed_height_map(vm.model, vm.ground))
    return rim_clearance(cfg, qpos[:, 0:3], body_axis(qpos), vm.ground_normal)


def _trajectory(cfg: Config, vm: VehicleModel, rec: dict[str, np.ndarray], lock_length: float,
                timestep: float) -> Trajectory:
    """The run's records as a Trajectory (``hard_points`` None unless recorded)."""
    n, legs = rec["qpos"].shape[0], cfg.vehicle.legs
    return Trajectory(
        time=np.arange(n) * timestep, qpos=rec["qpos"], qvel=rec["qvel"], accel=cg_acceleration(rec["qvel"], timestep),
        stroke=lock_length - rec["length"], stroke_rate=-rec["rate"], strut_force=rec["strut"],
        contact_force=rec["contact_force"][:, :legs], pad_distance=rec["distance"][:, :legs],
        body_distance=rec["distance"][:, legs:], body_contact_force=rec["contact_force"][:, legs:],
        clearance=_clearance(cfg, vm, rec["qpos"]), tilt_deg=tilt_deg(rec["qpos"]), ground_normal=vm.ground_normal,
        hard_points=rec.get("hard_points"),
    )
