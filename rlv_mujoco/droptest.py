"""The whole-vehicle drop test (docs/conditions.md, "Drop test"; the paper's Tables 10, 11 and Figs. 11-13).

The drop condition (``pad_heights`` under ``[conditions.*]``) releases the vehicle at rest with
each footpad at its measured height (the pose follows by least squares, touchdown.initial_state).
Given measured curves, the comparison reports, per channel, the peak values, their times and the
errors of the simulation against the test; :func:`rlv_mujoco.report.plot_droptest` draws the
overlay figure.

Measured CSV: a header row, then one row per sample, SI units unless a column declares its
unit in brackets (``time [ms]``, ``stroke_0 [mm]``, ``force_0 [kN]``, ``acceleration [g]``;
:data:`COLUMN_UNITS` lists them):

- ``time`` (s), strictly increasing; required. Its origin is free (see alignment below). A
  record must look like seconds of a drop test: spanning at most ``MAX_RECORD_SPAN`` (60 s)
  and sampled every ``MAX_SAMPLE_STEP`` (0.05 s) or finer; else it is refused (milliseconds
  read as seconds would shift the curves by minutes), with a hint to declare ``time [ms]``.
- ``acceleration`` (m/s^2): the body's vertical acceleration, positive upward, without gravity:
  an accelerometer on the body reads its specific force a - g, and this is that reading less its
  1 g at rest, i.e. the kinematic acceleration d(v_z)/dt (-9.81 in free fall, 0 at rest). Its
  peak is the largest upward value (the deceleration at impact), as the paper reports it
  (test 13.48 m/s^2 at 0.225 s, simulation 9.63 m/s^2 at 0.195 s).
- ``stroke_0`` .. ``stroke_3`` (m, compression positive) and ``force_0`` .. ``force_3`` (N, strut
  force, compression positive) for legs 0..3; any subset. A channel that never changes (all
  zero: a dead sensor) is refused: there is nothing to compare or align.

Alignment: the test's clock does not start at release. ``align="xcorr"`` (default) estimates the
shift that best lines up one channel (the first force channel, else acceleration, else stroke)
by cross-correlation of the two curves resampled on a common uniform grid, refined to a fraction
of a sample by a parabola through the peak; ``"contact"`` matches the first time that channel
rises past 10 % of its peak; ``"none"`` takes the two clocks as the same (the paper's tables).
``time_shift`` is measured time minus simulated time for the same event; peak times of the test
are reported on the simulation's clock (measured time - time_shift).

Errors: ``peak_error = (simulated - measured) / |measured|`` and ``time_error = simulated -
measured`` (s), the simulation's error against the test.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np
from scipy.signal import correlate, correlation_lags
from scipy.spatial.transform import Rotation

from .config import Config
from .errors import RlvError
from .landing import LandingResult, simulate
from .vehicle import TIMESTEP

ALIGN_METHODS = ("xcorr", "contact", "none")
_UNITS = {"acceleration": "m/s^2", "stroke": "m", "force": "N"}
# Units a CSV column may declare ("force_0 [kN]"), as factors to SI; the first is the default.
COLUMN_UNITS = {
    "time": {"s": 1.0, "ms": 1e-3},
    "acceleration": {"m/s^2": 1.0, "m/s2": 1.0, "g": 9.80665},
    "stroke": {"m": 1.0, "mm": 1e-3},
    "force": {"N": 1.0, "kN": 1e3},
}
MAX_RECORD_SPAN = 60.0  # s: a drop test record is seconds long, not minutes
MAX_SAMPLE_STEP = 0.05  # s: an impact of about 0.1 s needs samples at least this close
_HEADER_CELL = re.compile(r"^\s*([^\[\]]*?)\s*(?:\[([^\[\]]*)\])?\s*$")


def channel_names(legs: int = 4) -> tuple[str, ...]:
    """The channels a measured CSV may hold, besides ``time``."""
    return ("acceleration",) + tuple(f"stroke_{i}" for i in range(legs)) + tuple(f"force_{i}" for i in range(legs))


# --- reading ---------------------------------------------------------------------------------


def read_measured_csv(path: str | Path, legs: int = 4) -> dict[str, np.ndarray]:
    """``{"time": (n,), channel: (n,), ...}`` from a measured CSV; RlvError naming the line or
    column for a malformed file."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise RlvError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise RlvError(f"{path}: not a text file") from None
    rows = [(n, row) for n, row in enumerate(csv.reader(text.splitlines()), start=1) if any(c.strip() for c in row)]
    if not rows:
        raise RlvError(f"{path}: empty file (expected a header with time and channels)")
    header_line, header = rows[0]
    names, scales = _header(path, header, legs)
    if "time" not in names:
        raise RlvError(f"{path}: no time column (columns: {', '.join(names)})")
    if len(names) < 2:
        raise RlvError(f"{path}: no measured channel besides time")
    data = rows[1:]
    if len(data) < 2:
        raise RlvError(f"{path}: needs at least 2 data rows, got {len(data)}")
    values = np.empty((len(data), len(names)))
    for k, (line, row) in enumerate(data):
        if len(row) != len(names):
            raise RlvError(f"{path}: line {line}: expected {len(names)} cells, got {len(row)}")
        for j, cell in enumerate(row):
            try:
                number = float(cell)
            except ValueError:
                raise RlvError(f"{path}: line {line}, column {names[j]}: not a number ({cell.strip()!r})") from None
            if not math.isfinite(number):
                raise RlvError(f"{path}: line {line}, column {names[j]}: {cell.strip()} is not a finite number")
            values[k, j] = number
    time = values[:, names.index("time")]
    steps = np.diff(time)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0)) + 1
        raise RlvError(
            f"{path}: line {data[k][0]}: time {time[k]:g} does not increase (previous {time[k - 1]:g})"
        )
    values *= scales
    _check_record(path, names, values)
    return {name: values[:, j].copy() for j, name in enumerate(names)}


def _header(path: Path, header: list[str], legs: int) -> tuple[list[str], np.ndarray]:
    """The column names of a measured CSV, and each column's factor to SI units."""
    names, scales = [], []
    known = channel_names(legs)
    for cell in header:
        match = _HEADER_CELL.match(cell)
        name, unit = (match.group(1), match.group(2)) if match else (cell.strip(), None)
        if name in names:
            raise RlvError(f"{path}: column {name!r} appears twice")
        if name != "time" and name not in known:
            raise RlvError(
                f"{path}: unknown column {cell.strip()!r} (expected time, acceleration, "
                f"stroke_0..{legs - 1}, force_0..{legs - 1}, each with an optional [unit])"
            )
        units = COLUMN_UNITS[name.split("_")[0]]
        unit = next(iter(units)) if unit is None else unit.strip()
        if unit not in units:
            raise RlvError(f"{path}: column {cell.strip()!r}: unknown unit {unit!r} (known: {', '.join(units)})")
        names.append(name)
        scales.append(units[unit])
    return names, np.array(scales)


def _check_record(path: Path, names: list[str], values: np.ndarray) -> None:
    """Refuse a record whose clock is not plausibly seconds, or a channel that never changes."""
    time = values[:, names.index("time")]
    span, step = float(time[-1] - time[0]), float(np.median(np.diff(time)))
    if span > MAX_RECORD_SPAN or step > MAX_SAMPLE_STEP:
        raise RlvError(
            f"{path}: time spans {span:g} s sampled every {step:g} s: not a drop test in seconds "
            f"(at most {MAX_RECORD_SPAN:g} s, every {MAX_SAMPLE_STEP:g} s or finer); "
            "if the times are milliseconds, name the column 'time [ms]'"
        )
    for j, name in enumerate(names):
        if name != "time" and np.ptp(values[:, j]) == 0:
            raise RlvError(f"{path}: column {name} never changes (every value is {values[0, j]:g}): no signal")


# --- simulated channels ----------------------------------------------------------------------


def simulated_channels(result: LandingResult) -> dict[str, np.ndarray]:
    """The channels of a simulated drop, on the simulation's clock (release at 0)."""
    traj = result.trajectory
    if traj is None:
        raise RlvError("drop test: the landing was simulated without record=True")
    out = {"time": traj.time, "acceleration": traj.accel[:, 2]}
    for i in range(traj.stroke.shape[1]):
        out[f"stroke_{i}"] = traj.stroke[:, i]
        out[f"force_{i}"] = traj.strut_force[:, i]
    return out


# --- alignment -------------------------------------------------------------------------------


def _default_align_channel(measured: Mapping[str, np.ndarray]) -> str:
    for prefix in ("force_", "acceleration", "stroke_"):
        for name in measured:
            if name.startswith(prefix):
                return name
    raise RlvError("measured: no channel to align on")


def _uniform(t: np.ndarray, y: np.ndarray, dt: float) -> tuple[float, np.ndarray]:
    grid = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    return float(t[0]), np.interp(grid, t, y)


def estimate_time_shift(
    measured_time: np.ndarray,
    measured: np.ndarray,
    simulated_time: np.ndarray,
    simulated: np.ndarray,
    method: str = "xcorr",
    max_shift: float | None = None,
) -> float:
    """Measured time minus simulated time for the same event, from one channel."""
    if method not in ALIGN_METHODS:
        raise RlvError(f"align: expected one of {', '.join(ALIGN_METHODS)}, got {method!r}")
    if method == "none":
        return 0.0
    if method == "contact":
        def onset(t, y):
            base = y[0]
            rise = y - base
            peak = rise.max()
            if not peak > 0:
                raise RlvError("align: the channel never rises, no contact to align on")
            return float(t[np.argmax(rise >= 0.1 * peak)])

        return onset(measured_time, measured) - onset(simulated_time, simulated)
    dt = max(float(np.median(np.diff(measured_time))), float(np.median(np.diff(simulated_time))))
    t0_m, m = _uniform(measured_time, measured, dt)
    t0_s, s = _uniform(simulated_time, simulated, dt)
    corr = correlate(m - m.mean(), s - s.mean(), mode="full")
    lags = correlation_lags(len(m), len(s), mode="full")
    shifts = t0_m - t0_s + lags * dt
    if max_shift is not None:
        corr = np.where(np.abs(shifts) <= max_shift, corr, -np.inf)
    k = int(np.argmax(corr))
    offset = 0.0
    if 0 < k < len(corr) - 1 and np.all(np.isfinite(corr[k - 1 : k + 2])):
        left, mid, right = corr[k - 1], corr[k], corr[k + 1]
        denom = left - 2 * mid + right
        if denom < 0:
            offset = 0.5 * (left - right) / denom
    return float(shifts[k] + offset * dt)


# --- the comparison --------------------------------------------------------------------------


@dataclass
class DropTestResult:
    condition: str
    pad_heights: list[float]
    initial_tilt_deg: float
    simulation: LandingResult
    simulated: dict[str, np.ndarray] = field(repr=False)
    measured: dict[str, np.ndarray] | None = field(default=None, repr=False)
    time_shift: float = 0.0
    align: str = "none"
    align_channel: str | None = None
    channels: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        """JSON-ready: ``condition, pad_heights, initial_tilt_deg, time_shift, align,
        align_channel, channels`` (one object per channel: ``channel, unit, simulated_peak,
        simulated_peak_time, measured_peak, measured_peak_time, measured_peak_time_raw,
        peak_error, time_error``; the measured ones None without a test) and ``simulation``
        (the landing's responses)."""
        return {
            "condition": self.condition,
            "pad_heights": self.pad_heights,
            "initial_tilt_deg": self.initial_tilt_deg,
            "time_shift": self.time_shift,
            "align": self.align,
            "align_channel": self.align_channel,
            "channels": self.channels,
            "simulation": self.simulation.to_dict(),
        }


def _peak(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    k = int(np.argmax(y))
    return float(y[k]), float(t[k])


def compare(
    simulated: Mapping[str, np.ndarray],
    measured: Mapping[str, np.ndarray] | None,
    *,
    align: str = "xcorr",
    align_channel: str | None = None,
) -> tuple[float, str | None, list[dict]]:
    """(time_shift, align_channel, per-channel peaks and errors) of simulated against measured."""
    names = [n for n in simulated if n != "time"]
    shift, used = 0.0, None
    if measured is not None:
        unknown = [n for n in measured if n != "time" and n not in simulated]
        if unknown:
            raise RlvError(f"measured: column {unknown[0]!r} has no simulated channel")
        if align != "none":
            used = align_channel or _default_align_channel(measured)
            if used not in measured:
                raise RlvError(f"align_channel: {used!r} is not a measured column")
            duration = float(simulated["time"][-1] - simulated["time"][0])
            shift = estimate_time_shift(
                measured["time"], measured[used], simulated["time"], simulated[used], align, max_shift=None
            )
            if not abs(shift) <= duration + float(measured["time"][-1] - measured["time"][0]):
                raise RlvError(f"align: the estimated time shift {shift:g} s is beyond both records")
        names = [n for n in names if n in measured]
    rows = []
    for name in names:
        sim_peak, sim_time = _peak(simulated["time"], simulated[name])
        row = {
            "channel": name,
            "unit": _UNITS[name.split("_")[0]],
            "simulated_peak": sim_peak,
            "simulated_peak_time": sim_time,
            "measured_peak": None,
            "measured_peak_time": None,
            "measured_peak_time_raw": None,
            "peak_error": None,
            "time_error": None,
        }
        if measured is not None:
            peak, raw_time = _peak(measured["time"], measured[name])
            row.update(
                measured_peak=peak,
                measured_peak_time=raw_time - shift,
                measured_peak_time_raw=raw_time,
                peak_error=(sim_peak - peak) / abs(peak) if peak != 0 else None,
                time_error=sim_time - (raw_time - shift),
            )
        rows.append(row)
    return shift, used, rows


def droptest(
    cfg: Config,
    condition: str = "droptest",
    measured: str | Path | Mapping[str, np.ndarray] | None = None,
    *,
    align: str = "xcorr",
    align_channel: str | None = None,
    timestep: float = TIMESTEP,
    duration: float | None = None,
) -> DropTestResult:
    """Simulate the drop condition and, with measured curves (a CSV path or a dict of arrays as
    :func:`read_measured_csv` returns), compare them peak by peak."""
    cond = cfg.condition(condition)
    if not cond.is_drop:
        raise RlvError(f"conditions.{condition}: not a drop test (it has no pad_heights)")
    if align not in ALIGN_METHODS:
        raise RlvError(f"align: expected one of {', '.join(ALIGN_METHODS)}, got {align!r}")
    if measured is not None and not isinstance(measured, Mapping):
        measured = read_measured_csv(measured, cfg.vehicle.legs)
    result = simulate(cfg, condition, timestep=timestep, duration=duration, record=True)
    channels = simulated_channels(result)
    shift, used, rows = compare(channels, measured, align=align, align_channel=align_channel)
    axis = Rotation.from_quat(result.trajectory.qpos[0, 3:7], scalar_first=True).apply([0.0, 0.0, 1.0])
    tilt = math.degrees(math.acos(min(1.0, max(-1.0, float(axis[2])))))
    return DropTestResult(
        condition=condition,
        pad_heights=list(cond.pad_heights),
        initial_tilt_deg=tilt,
        simulation=result,
        simulated=channels,
        measured=dict(measured) if measured is not None else None,
        time_shift=shift,
        align=align if measured is not None else "none",
        align_channel=used,
        channels=rows,
    )
