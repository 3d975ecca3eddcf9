"""The vehicle against the ground, for both physics paths: the ground's frame as the contact law sees
it (:class:`GroundFrame`), the state at touchdown or release (:func:`initial_state`, docs/model.md
"Landing conditions") and the hull's clearance above a plane (:func:`rim_clearance`).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from . import forces, terrain
from .config import Condition, Config
from .errors import ConfigError, SimulationError
from .geometry import geometry, pillar_length
from .vehicle import VehicleModel, quat_between

BODY_POINTS = 2  # ground contacts of the hull: the lowest points of its bottom and top rims
RIM_BLEND = 0.01  # native/laws.c: sin(tilt) below which a rim's contact point moves to its centre


# --- the ground as the contact law sees it --------------------------------------------------------


class GroundFrame:
    """The ground's frame (its z is up: the plane's normal, or the height map's vertical) and, on
    a height field, its triangulated surface; :meth:`distance` is native/laws.c's ground_distance.
    """

    def __init__(self, vm: VehicleModel):
        model = vm.model
        if vm.ground_kind == "hfield":
            placed = terrain.placed_height_map(model, vm.ground)
            origin, rotation, self.grid = placed.origin, placed.rotation, terrain.TerrainGrid(placed.hmap)
        else:
            origin = np.asarray(model.geom_pos[vm.ground], float)
            rotation = Rotation.from_quat(model.geom_quat[vm.ground], scalar_first=True).as_matrix()
            self.grid = None
        self.origin = tuple(float(x) for x in origin)
        self.rotation = np.ascontiguousarray(rotation, dtype=float)
        self.rot = [float(x) for x in self.rotation.ravel()]  # row-major, for scalar arithmetic
        self.up = (self.rot[2], self.rot[5], self.rot[8])

    def distance(self, p, radius: float) -> tuple[float, tuple[float, float, float]]:
        """Distance of a sphere of ``radius`` at world point ``p`` from the ground (negative:
        penetrating; exact near the ground) and the ground's outward unit normal there (world)."""
        o, R = self.origin, self.rot
        d0, d1, d2 = p[0] - o[0], p[1] - o[1], p[2] - o[2]
        if self.grid is None:
            n0, n1, n2 = R[2], R[5], R[8]
            return d0 * n0 + d1 * n1 + d2 * n2 - radius, (n0, n1, n2)
        local = [R[j] * d0 + R[3 + j] * d1 + R[6 + j] * d2 for j in range(3)]
        dist, (l0, l1, l2) = self.grid.distance(local[0], local[1], local[2], radius)
        normal = tuple(R[3 * i] * l0 + R[3 * i + 1] * l1 + R[3 * i + 2] * l2 for i in range(3))
        return dist - radius, normal

    def rim_point(self, end, axis, radius: float) -> tuple[float, float, float]:
        """Lowest point (along the ground's up) of the hull's rim of ``radius`` at end centre
        ``end``, as laws.c finds it; near upright it moves toward the centre, where every rim
        point is as low (by at most radius * RIM_BLEND / 4 less deep than the true lowest)."""
        up = self.up
        along = up[0] * axis[0] + up[1] * axis[1] + up[2] * axis[2]
        w = (up[0] - along * axis[0], up[1] - along * axis[1], up[2] - along * axis[2])
        size = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
        scale = radius / (size if size > RIM_BLEND else RIM_BLEND)
        return (end[0] - scale * w[0], end[1] - scale * w[1], end[2] - scale * w[2])


# --- initial state -----------------------------------------------------------------------------


def lock_hinge_angle(cfg: Config, stroke: float | None = None) -> float:
    """Hinge angle (rad, from the deployed geometry) where the strut sits at lock equilibrium
    (or at ``stroke``, for a strut whose equilibrium differs: the native model's)."""
    geo = geometry(cfg)
    target = geo.l_max - (forces.lock_equilibrium_stroke(cfg.damper) if stroke is None else stroke)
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


def _pad_distances(vm: VehicleModel, ground: GroundFrame, data: mujoco.MjData) -> np.ndarray:
    """Signed distance of each footpad from the ground, as the contact law measures it (exact at
    any height above a plane; far above a height field, the pad's height above it)."""
    radius = float(vm.model.geom_size[vm.pads[0], 0])
    return np.array([ground.distance(data.site_xpos[c], radius)[0] for c in vm.sites_c])


def _hull_distances(vm: VehicleModel, cfg: Config, ground: GroundFrame, data: mujoco.MjData) -> np.ndarray:
    """Distance from the ground of the lowest points of the hull's bottom and top rims."""
    centre, frame = data.xipos[vm.body], data.xmat[vm.body].reshape(3, 3)
    axis = frame[:, 2]
    ends = (centre - cfg.vehicle.cg_height * axis, centre + cfg.vehicle.cg_height * axis)
    return np.array([ground.distance(ground.rim_point(end, axis, cfg.vehicle.radius), 0.0)[0] for end in ends])


def initial_state(vm: VehicleModel, cfg: Config, cond: Condition, ground: GroundFrame | None = None,
                  name: str = "droptest", lock_stroke: float | None = None) -> mujoco.MjData:
    """Data at touchdown (or release, for a drop) as docs/model.md ("Landing conditions") sets it.

    At touchdown the lowest footpad just touches the ground, or the hull if it would be lower
    (the vehicle then lands on its body). A drop whose pad heights would put the hull inside the
    ground is refused. ``name`` (the condition's) is for that message; ``lock_stroke`` is the
    struts' lock equilibrium when it is not the callback laws' one (the native model's).
    """
    model = vm.model
    ground = ground if ground is not None else GroundFrame(vm)
    data = mujoco.MjData(model)
    hinge = lock_hinge_angle(cfg, lock_stroke)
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
            shift = float(np.mean(heights - _pad_distances(vm, ground, data)))
            data.qpos[2] += shift / vm.ground_normal[2]
            mujoco.mj_kinematics(model, data)
        data.qvel[:] = 0.0
        inside = float(np.min(_hull_distances(vm, cfg, ground, data)))
        if inside < 0.0:
            raise SimulationError(
                f"conditions.{name}.pad_heights: released at these heights the hull would start "
                f"{-inside:.3g} m inside the ground"
            )
    else:
        data.qpos[3:7] = _tilt_quat(cond.pitch_deg, cond.pitch_heading_deg)
        mujoco.mj_kinematics(model, data)
        for _ in range(4):  # lowest pad (or the hull, if lower) just touching; iterated for non-planar grounds
            lowest = min(np.min(_pad_distances(vm, ground, data)), np.min(_hull_distances(vm, cfg, ground, data)))
            data.qpos[2] -= float(lowest) / vm.ground_normal[2]
            mujoco.mj_kinematics(model, data)
        h = math.radians(cond.heading_deg)
        data.qvel[0:3] = [
            cond.v_horizontal * math.cos(h),
            cond.v_horizontal * math.sin(h),
            -cond.v_vertical,
        ]
    mujoco.mj_forward(model, data)
    return data



def rim_clearance(cfg: Config, cg: np.ndarray, axis: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Distance along the ground normal from a plane ground to the lowest point of the hull (the
    lower of its bottom and top rims), for CG positions ``cg`` and body axes ``axis`` (n, 3)."""
    along = axis @ normal
    rim = cfg.vehicle.radius * np.sqrt(np.clip(1.0 - along**2, 0.0, 1.0))
    bottom = (cg - (cfg.vehicle.cg_height + cfg.vehicle.bottom_offset) * axis) @ normal - rim  # the carrier's lowest
    top = (cg + cfg.vehicle.cg_height * axis) @ normal - rim
    return np.minimum(bottom, top)
