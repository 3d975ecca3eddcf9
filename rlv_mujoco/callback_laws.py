"""The force laws of the callback path as Python callbacks, step by step: the damper on each pillar
tendon (MuJoCo's act_bias) and the ground law on the footpads and the hull's rims (the control
callback), with the per-step records. The reference that native/laws.c (rlv_mujoco.compiled_laws,
the same laws compiled) is tested against.
"""

from __future__ import annotations

import math
from array import array

import mujoco
import numpy as np

from . import forces
from .config import Condition, Config
from .touchdown import BODY_POINTS, GroundFrame
from .vehicle import VehicleModel


def contact_parameters(cfg: Config, cond: Condition, timestep: float) -> dict[str, float]:
    """The ground law's constants, shared by the Python and the compiled stepping."""
    c, veh = cfg.contact, cfg.vehicle
    hull = forces.hull_contact(c, veh)
    stick_stiffness, stick_damping = forces.stick_constants(cfg.leg.lower_mass, timestep)
    return {
        "stiffness": c.stiffness, "exponent": c.exponent, "damping": c.damping, "depth": c.depth,
        "mu_static": c.mu_static * cond.friction_scale, "mu_dynamic": c.mu_dynamic * cond.friction_scale,
        "v_static": c.v_static, "v_dynamic": c.v_dynamic,
        "stick_stiffness": stick_stiffness, "stick_damping": stick_damping,
        "pad_radius": cfg.leg.pad_radius, "hull_radius": veh.radius, "hull_half_length": veh.cg_height,
        "hull_stiffness": hull.stiffness, "hull_exponent": hull.exponent, "hull_damping": hull.damping,
        "hull_depth": hull.depth,
    }


class _Stepper:
    """The per-step force laws and per-step recording, as MuJoCo callbacks (the reference that
    native/laws.c (compiled_laws) is tested against).

    Contact points: the footpads (spheres at C, on the shells), then the lowest points of the
    hull's bottom and top rims (on the body). With ``hard_points`` the world positions of every
    leg's A, B and C are recorded too (for the 3D scene of a recording). Rows are recorded until
    ``steps`` (which simulate() moves as the landing is extended).
    """

    def __init__(self, vm: VehicleModel, cfg: Config, cond: Condition, steps: int, lock_length: float,
                 ground: GroundFrame, hard_points: bool = False):
        legs = self.legs = cfg.vehicle.legs
        self.points = legs + BODY_POINTS
        self.lock_length = lock_length
        self.damper = forces.scalar_damper_law(cfg.damper)
        self.contact = forces.scalar_contact_law(cfg.contact, cond.friction_scale)
        self.hull_contact = forces.scalar_contact_law(forces.hull_contact(cfg.contact, cfg.vehicle), cond.friction_scale)
        self.param = contact_parameters(cfg, cond, vm.model.opt.timestep)
        self.ground = ground
        self.steps, self.k = steps, 0
        self.act_leg = {actuator: leg for leg, actuator in enumerate(vm.actuators)}
        self.nq, self.nv = vm.model.nq, vm.model.nv
        # Per-step records in flat typed buffers (cheaper than numpy row writes per step, and read
        # back as numpy arrays without a copy).
        for name in ("qpos", "qvel", "length", "rate", "strut", "contact_force", "distance", "hard_points"):
            setattr(self, name, array("d"))
        self.hard_sites = list(vm.sites_a + vm.sites_b + vm.sites_c) if hard_points else None
        self.current = [0.0] * legs
        self.bristle = [[0.0, 0.0, 0.0] for _ in range(self.points)]
        self.engaged = [False] * self.points
        self.contact_dissipated = 0.0
        # A hull point's contact work, settled a step late: (normal force less spring, normal, friction)
        self.pending: list[tuple | None] = [None] * BODY_POINTS
        self.root, self.body = int(vm.model.body_rootid[vm.shells[0]]), vm.body
        self.touching = False
        self.no_contact = [0.0] * (3 * self.points)
        self.shells, self.sites_c = tuple(vm.shells), tuple(vm.sites_c)
        if list(self.shells) != list(range(self.shells[0], self.shells[0] + legs)):
            raise AssertionError("expected consecutive shell bodies")  # a bug in vehicle.py
        self.shell_rows = slice(self.shells[0], self.shells[0] + legs)
        self.dt = vm.model.opt.timestep

    def bind(self, data: mujoco.MjData) -> None:
        """Keep views of the arrays read and written every step (a property access costs more)."""
        self.views = (data.qpos, data.qvel, data.ten_length, data.ten_velocity, data.site_xpos, data.cvel)
        self.com = data.subtree_com[self.root]
        self.body_pose = (data.xipos[self.body], data.xmat[self.body])
        self.pad_force = data.xfrc_applied[self.shell_rows, 0:3]  # one block: consecutive shells
        self.body_wrench = data.xfrc_applied[self.body]

    def control(self, model, data):
        if self.k > self.steps:
            return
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
        points, measured = self._measure(site_xpos)
        distances = [dist for dist, _ in measured]
        self.distance.extend(distances)
        touching = min(distances) < 0.0
        if not touching and not self.touching:  # nothing touches now or did a step ago: all zero
            self.contact_force.extend(self.no_contact)
            self.k += 1
            return
        cvel, com = cvel_view.tolist(), self.com.tolist()
        forces_ = []
        for i, (dist, normal) in enumerate(measured):
            velocity = None
            hull = i - self.legs  # >= 0 for the hull's points
            if dist < 0.0 or (hull >= 0 and self.pending[hull] is not None):
                # velocity of the point from its body's com-based velocity
                wx, wy, wz, ux, uy, uz = cvel[self.shells[i] if i < self.legs else self.body]
                rx, ry, rz = points[i][0] - com[0], points[i][1] - com[1], points[i][2] - com[2]
                velocity = (ux + wy * rz - wz * ry, uy + wz * rx - wx * rz, uz + wx * ry - wy * rx)
                if hull >= 0 and self.pending[hull] is not None:
                    self._settle(hull, velocity)
            forces_.append(self._point_contact(i, dist, normal, velocity))
        self.pad_force[:] = forces_[: self.legs]
        self.body_wrench[:] = self._body_wrench(points[self.legs:], forces_[self.legs:])
        self.touching = touching
        self.contact_force.extend([x for f in forces_ for x in f])
        self.k += 1

    def _measure(self, site_xpos):
        """The contact points (pads, then the rims' lowest points) and their (distance, normal)."""
        p, ground = self.param, self.ground
        sites = site_xpos.tolist()
        points = [sites[c] for c in self.sites_c]
        x, R = self.body_pose[0].tolist(), self.body_pose[1].tolist()
        axis = (R[2], R[5], R[8])
        for side in (-p["hull_half_length"], p["hull_half_length"]):
            end = (x[0] + side * axis[0], x[1] + side * axis[1], x[2] + side * axis[2])
            points.append(ground.rim_point(end, axis, p["hull_radius"]))
        measured = [ground.distance(c, p["pad_radius"]) for c in points[: self.legs]]
        measured += [ground.distance(c, 0.0) for c in points[self.legs:]]
        return points, measured

    def _body_wrench(self, points, forces_) -> list[float]:
        """Force and torque about the body's centre of mass of the hull's ground forces."""
        x = self.body_pose[0].tolist()
        wrench = [0.0] * 6
        for point, f in zip(points, forces_):
            r = (point[0] - x[0], point[1] - x[1], point[2] - x[2])
            wrench[0] += f[0]
            wrench[1] += f[1]
            wrench[2] += f[2]
            wrench[3] += r[1] * f[2] - r[2] * f[1]
            wrench[4] += r[2] * f[0] - r[0] * f[2]
            wrench[5] += r[0] * f[1] - r[1] * f[0]
        return wrench

    def _point_contact(self, i: int, dist: float, n, v) -> tuple[float, float, float]:
        """IMPACT along the normal (the pads' law, or the hull's for its rims) and the stick state
        tangentially, on contact point ``i``."""
        d = self.bristle[i]
        if dist >= 0.0:
            d[0] = d[1] = d[2] = 0.0
            self.engaged[i] = False
            return (0.0, 0.0, 0.0)
        p, dt = self.param, self.dt
        nx, ny, nz = n
        vn = v[0] * nx + v[1] * ny + v[2] * nz
        t = (v[0] - vn * nx, v[1] - vn * ny, v[2] - vn * nz)
        slip = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
        q, q_rate = -dist, -vn
        pad = i < self.legs
        normal, mu = (self.contact if pad else self.hull_contact)(q, q_rate, slip)
        if self.engaged[i]:  # the deflection follows the point over the last step, in the tangent plane
            dn = d[0] * nx + d[1] * ny + d[2] * nz
            d[0], d[1], d[2] = d[0] + (t[0] * dt - dn * nx), d[1] + (t[1] * dt - dn * ny), d[2] + (t[2] * dt - dn * nz)
        else:
            d[0] = d[1] = d[2] = 0.0
            self.engaged[i] = True
        fx, fy, fz = forces.scalar_stick_slip(d, t, normal, p["mu_static"], mu, p["stick_stiffness"], p["stick_damping"])
        if self.k <= self.steps - 1:  # not the final record: its force never acts
            if pad:
                spring = p["stiffness"] * q ** p["exponent"]
                power = fx * t[0] + fy * t[1] + fz * t[2]
                self.contact_dissipated += ((normal - spring) * q_rate - power) * dt
            else:  # settled with the velocity the step moves the point at (_settle)
                power = fx * t[0] + fy * t[1] + fz * t[2]
                self.pending[i - self.legs] = (normal - p["hull_stiffness"] * q ** p["hull_exponent"], q_rate, power,
                                               n, (fx, fy, fz))
        return (normal * nx + fx, normal * ny + fy, normal * nz + fz)

    def _settle(self, hull: int, v) -> None:
        """Add the contact work that hull point ``hull``'s force of the last step dissipated, now
        that ``v``, the point's velocity at that step's end, is known: its damping and friction
        parts at the mean of the velocities at the step's two ends, which is how semi-implicit
        Euler changes the kinetic energy by a force held over the step. The pads' soft contact
        takes many steps and is accounted with the velocity at the start, as before; the hull's
        stiff, heavily damped one stops a point in two or three steps, where either end alone is
        off by several per cent of the landing's energy (the 44 deg lean: -12 % with the end's,
        +8 % with the start's; 0.37 % with the mean)."""
        excess, q_rate, power, n, f = self.pending[hull]
        self.pending[hull] = None
        q_rate_end = -(v[0] * n[0] + v[1] * n[1] + v[2] * n[2])
        power_end = f[0] * v[0] + f[1] * v[1] + f[2] * v[2]
        self.contact_dissipated += (excess * (q_rate + q_rate_end) - (power + power_end)) * (0.5 * self.dt)

    def act_bias(self, model, data, actuator):
        return self.current[self.act_leg[actuator]]

    def stick_energy(self) -> float:
        k_t = self.param["stick_stiffness"]
        return sum(0.5 * k_t * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) for d in self.bristle)

    def arrays(self) -> dict[str, np.ndarray]:
        widths = {"qpos": (self.nq,), "qvel": (self.nv,), "length": (self.legs,), "rate": (self.legs,),
                  "strut": (self.legs,), "distance": (self.points,), "contact_force": (self.points, 3)}
        if self.hard_sites is not None:
            widths["hard_points"] = (3, self.legs, 3)
        return {name: np.frombuffer(getattr(self, name), float).reshape(-1, *shape) for name, shape in widths.items()}
