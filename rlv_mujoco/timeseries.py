"""A landing's time series as a table: every channel of its trajectory, SI units in the header.

Columns (``name [unit]``, one row per integration step; vectors in the world frame, MuJoCo's,
z up against gravity):

    time [s]
    cg_x, cg_y, cg_z [m]                 the centre of mass
    cg_vx, cg_vy, cg_vz [m/s]            its velocity
    cg_ax, cg_ay, cg_az [m/s^2]          its acceleration (dv/dt over the step), and
    cg_accel [m/s^2]                     its magnitude (a_max is the largest)
    tilt [deg]                           the axis' angle from the vertical (tilt_max_deg)
    clearance [m]                        the hull's smallest distance to the ground (c_min)
    per leg i = 0 .. legs-1:
    stroke_i [m], stroke_rate_i [m/s]    the damper's stroke (s_max) and its rate
    strut_force_i [N]                    the damper force, compression positive (f_max)
    pad_force_i_x, _y, _z [N]            the ground's force on the footpad
    pad_i_x, _y, _z [m]                  the footpad's centre (hard point C)

Reads only the public attributes of a landing result and its trajectory (``result.trajectory``,
a :class:`rlv_mujoco.landing.Trajectory`); writes nothing but the file it is given.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .errors import RlvError, write_text_whole

__all__ = ["channels", "csv_text", "write_csv"]

_AXES = ("x", "y", "z")


def channels(result: Any) -> dict[str, np.ndarray]:
    """``{"name [unit]": column}`` of a landing with its trajectory, in the order of the CSV."""
    traj = getattr(result, "trajectory", None)
    if traj is None:
        raise RlvError("the landing has no trajectory to export (simulate it with record=True)")
    out: dict[str, np.ndarray] = {"time [s]": np.asarray(traj.time, float)}
    qpos, qvel, accel = np.asarray(traj.qpos, float), np.asarray(traj.qvel, float), np.asarray(traj.accel, float)
    for i, axis in enumerate(_AXES):
        out[f"cg_{axis} [m]"] = qpos[:, i]  # the free joint's position is the centre of mass
    for i, axis in enumerate(_AXES):
        out[f"cg_v{axis} [m/s]"] = qvel[:, i]
    for i, axis in enumerate(_AXES):
        out[f"cg_a{axis} [m/s^2]"] = accel[:, i]
    out["cg_accel [m/s^2]"] = np.linalg.norm(accel, axis=1)
    out["tilt [deg]"] = np.asarray(traj.tilt_deg, float)
    out["clearance [m]"] = np.asarray(traj.clearance, float)
    stroke, rate, strut = (np.asarray(a, float) for a in (traj.stroke, traj.stroke_rate, traj.strut_force))
    pad_force = np.asarray(traj.contact_force, float)
    pads = np.asarray(traj.hard_points, float)[:, 2]  # (n, legs, 3): C, the footpad's centre
    for leg in range(stroke.shape[1]):
        out[f"stroke_{leg} [m]"] = stroke[:, leg]
        out[f"stroke_rate_{leg} [m/s]"] = rate[:, leg]
        out[f"strut_force_{leg} [N]"] = strut[:, leg]
        for i, axis in enumerate(_AXES):
            out[f"pad_force_{leg}_{axis} [N]"] = pad_force[:, leg, i]
        for i, axis in enumerate(_AXES):
            out[f"pad_{leg}_{axis} [m]"] = pads[:, leg, i]
    return out


def csv_text(result: Any, digits: int = 7) -> str:
    """The CSV: one header row of ``name [unit]``, then one row per step (``digits``
    significant digits)."""
    columns = channels(result)
    table = np.column_stack(list(columns.values()))
    lines = [",".join(columns)]
    fmt = f"%.{digits}g"
    lines += [",".join(fmt % value for value in row) for row in table]
    return "\n".join(lines) + "\n"


def write_csv(result: Any, path: Path | str, digits: int = 7) -> Path:
    """Write :func:`csv_text` to ``path`` (whole or not at all)."""
    return write_text_whole(Path(path), csv_text(result, digits))
