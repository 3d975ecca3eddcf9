"""The landing responses, in one registry: adding a response is adding one :class:`Response`.

Each entry says what the response is called (the key of ``LandingResult.to_dict()``, of
``rlv simulate --json``, of a DOE result column and, prefixed by a condition, of a surrogate:
``cond1.a_max``), its SI unit, how it is read from a landing, the requirement that bounds it (a
field of ``[requirements]``) and in which sense, whether it also has one value per leg, whether
the surrogates model it, which way is worse (to rank a condition sweep) and how a table shows
it. Everything that lists responses reads them from here: the landing's ``to_dict``, the
condition sweep's records and ranking, the DOE columns, the surrogates, the requirement checks
of the optimisation, the tables of the CLI and the report, and a recording's summary.

A new response is one entry in :data:`LANDING_RESPONSES` with its ``compute`` function: it gets
the run's recorded arrays (a :class:`rlv_mujoco.landing_result.RecordedLanding`: ``trajectory``,
``outcome``, ``energy_error``) and returns the value (``(value, time)`` when the entry names a
``time``; per leg, ``compute_legs`` returns the list). Both physics paths hand their arrays to
:func:`rlv_mujoco.landing_result.build_result`, which calls each entry's function once; the
LandingResult (``extra`` for a response without a field), its ``to_dict`` (the JSON) and the DOE
columns follow from the registry as it is when they are made. :data:`KINEMATIC_RESPONSES` are the
geometry's checked quantities (the kinematics discipline), in the same form.

Pure: numpy and the force laws; nothing of MuJoCo or above the landing's result.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .forces import shock_absorber_efficiency

__all__ = [
    "Response", "LANDING_RESPONSES", "KINEMATIC_RESPONSES", "response", "response_keys",
    "per_leg_keys", "surrogate_names", "compared", "ranked", "check",
]

SENSES = ("max", "min", "true")


@dataclass(frozen=True)
class Response:
    """One response of a landing (or of the kinematics).

    name : key in results, JSON, DOE columns (``a_max``).
    unit : SI unit of the value ("" for a number without one or a flag).
    label : words for a table ("peak body acceleration").
    time : key of the time at which the response is reached, if it has one (``t_a_max``).
    requirement : field of ``[requirements]`` bounding it, if any (``accel_max``).
    sense : how the requirement reads: ``"max"`` value <= limit, ``"min"`` value >= limit,
        ``"true"`` the flag must hold (then ``requirement`` is None).
    per_leg : the landing also gives one value per leg (``legs[i][name]``; DOE columns
        ``name_0 .. name_3``).
    surrogate : the surrogates model it, per condition (a continuous response).
    worse : which way is more critical when ranking landings: ``"higher"``, ``"lower"`` or None
        (not ranked).
    scale, display_unit, digits : a table shows ``value * scale`` in ``display_unit`` with
        ``digits`` decimals.
    read : how the value is read from a landing result (default: the attribute or key ``name``).
    text : the value is a word, not a number (``outcome``).
    compute : a landing response's value from its recorded arrays (a RecordedLanding), ``(value,
        time)`` with a ``time``; None for the kinematics' (the geometry computes those).
    compute_legs : with ``per_leg``, the list of the per-leg values from the same arrays.
    compared : the condition in which a study's Table 12 compares the baseline's landing with the
        optimum's ("cond1"; None: not in the table).
    """

    name: str
    unit: str
    label: str
    time: str | None = None
    requirement: str | None = None
    sense: str | None = None
    per_leg: bool = False
    surrogate: bool = False
    worse: str | None = None
    scale: float = 1.0
    display_unit: str = ""
    digits: int = 3
    read: Callable[[Any], Any] | None = None
    text: bool = False
    compute: Callable[[Any], Any] | None = None
    compute_legs: Callable[[Any], list] | None = None
    compared: str | None = None

    def __post_init__(self):
        if self.sense is not None and self.sense not in SENSES:
            raise ValueError(f"response {self.name}: sense must be one of {SENSES}, got {self.sense!r}")
        if (self.sense in ("max", "min")) != (self.requirement is not None):
            raise ValueError(f"response {self.name}: a 'max'/'min' sense needs a requirement, and only it")
        if self.worse not in (None, "higher", "lower"):
            raise ValueError(f"response {self.name}: worse must be 'higher', 'lower' or None")
        if self.per_leg and self.compute is not None and self.compute_legs is None:
            raise ValueError(f"response {self.name}: a per-leg response needs compute_legs")

    def value(self, landing: Any) -> Any:
        """The response of a landing (a LandingResult or its dict)."""
        if self.read is not None:
            return self.read(landing)
        return landing[self.name] if isinstance(landing, Mapping) else getattr(landing, self.name)

    def limit(self, requirements: Any) -> Any:
        """The requirement's limit (True for a flag that must hold; None without one)."""
        if self.sense == "true":
            return True
        return None if self.requirement is None else float(getattr(requirements, self.requirement))

    def meets(self, value: Any, limit: Any) -> bool:
        if self.sense == "max":
            return bool(value <= limit)
        if self.sense == "min":
            return bool(value >= limit)
        if self.sense == "true":
            return bool(value)
        return True

    def display(self, value: Any) -> str:
        """The value as a table shows it, without the unit (a word as it is)."""
        if isinstance(value, bool) or self.sense == "true":
            return "yes" if value else "no"
        if isinstance(value, str) or value is None:
            return "-" if value is None else value
        return f"{float(value) * self.scale:.{self.digits}f}"

    def display_limit(self, limit: float) -> str:
        """The requirement as a table shows it: ``<= 50``, ``>= 0.5`` (display units)."""
        return f"{'<=' if self.sense == 'max' else '>='} {limit * self.scale:g}"

    @property
    def table_name(self) -> str:
        """``name (display unit)``, the row label of the paper's tables."""
        return f"{self.name} ({self.display_unit})" if self.display_unit else self.name


# --- how each landing response is computed from the recorded arrays (landing_result.build_result) ---
# ``run`` is a RecordedLanding: run.trajectory (time, accel, stroke, strut_force, clearance, tilt_deg...),
# run.outcome, run.energy_error. The peak acceleration leaves out the last row (its accel repeats the
# one before: no step follows the final state).


def _peak_acceleration(run) -> tuple[float, float]:
    magnitude = np.linalg.norm(run.trajectory.accel[:-1], axis=1)
    k = int(np.argmax(magnitude))
    return float(magnitude[k]), float(run.trajectory.time[k])


def _peak_over_legs(values: np.ndarray, time: np.ndarray) -> tuple[float, float]:
    """The largest of (n, legs) values and the time of the first row that holds it."""
    k = np.unravel_index(int(np.argmax(values)), values.shape)[0]
    return float(values[k].max()), float(time[k])


def _per_leg_peak(values: np.ndarray) -> list[float]:
    return [float(values[:, i].max()) for i in range(values.shape[1])]


def _efficiency(run, leg: int) -> float | None:
    tr = run.trajectory
    return shock_absorber_efficiency(tr.stroke[:, leg], tr.strut_force[:, leg])


def _least_clearance(run) -> tuple[float, float]:
    k = int(np.argmin(run.trajectory.clearance))
    return float(run.trajectory.clearance[k]), float(run.trajectory.time[k])


def _strut_leg(run) -> int:
    """The leg that carries f_max."""
    return int(np.argmax(run.trajectory.strut_force.max(axis=0)))


#: Every response of a landing, in the order of ``rlv simulate --json`` and of the DOE columns.
LANDING_RESPONSES: tuple[Response, ...] = (
    Response("a_max", "m/s^2", "peak body acceleration", time="t_a_max", requirement="accel_max",
             sense="max", surrogate=True, worse="higher", display_unit="m/s²", digits=2,
             compute=_peak_acceleration, compared="cond1"),
    Response("f_max", "N", "peak strut force", time="t_f_max", per_leg=True, surrogate=True,
             worse="higher", scale=1e-3, display_unit="kN", digits=2,
             compute=lambda run: _peak_over_legs(run.trajectory.strut_force, run.trajectory.time),
             compute_legs=lambda run: _per_leg_peak(run.trajectory.strut_force), compared="cond1"),
    Response("s_max", "m", "peak stroke", time="t_s_max", requirement="stroke_max", sense="max",
             per_leg=True, surrogate=True, worse="higher", scale=1e3, display_unit="mm", digits=1,
             compute=lambda run: _peak_over_legs(run.trajectory.stroke, run.trajectory.time),
             compute_legs=lambda run: _per_leg_peak(run.trajectory.stroke), compared="cond2"),
    Response("c_min", "m", "minimum clearance", time="t_c_min", requirement="clearance_min",
             sense="min", surrogate=True, worse="lower", display_unit="m", digits=4,
             compute=_least_clearance, compared="cond2"),
    Response("tilt_max_deg", "deg", "peak tilt", requirement="tipping_limit_deg", sense="max",
             worse="higher", display_unit="deg", digits=3,
             compute=lambda run: float(run.trajectory.tilt_deg.max())),
    Response("stable", "", "stable (no tip-over)", sense="true",
             compute=lambda run: run.outcome == "settled"),
    Response("outcome", "", "verdict", text=True,  # settled, tipped or unsettled
             compute=lambda run: run.outcome),
    Response("energy_error", "", "energy budget error", scale=100.0, display_unit="%", digits=3,
             compute=lambda run: run.energy_error),  # each path's own budget
    # the integral of F dS to the peak stroke over F_max S_max (forces.shock_absorber_efficiency);
    # the top value is the leg's that carries f_max, None for a strut that never strokes
    Response("eta", "", "shock absorber efficiency", per_leg=True, digits=3,
             compute=lambda run: _efficiency(run, _strut_leg(run)),
             compute_legs=lambda run: [_efficiency(run, i) for i in range(run.trajectory.stroke.shape[1])],
             compared="cond1"),
)

#: The checked quantities of the kinematics discipline (rlv_mujoco.geometry).
KINEMATIC_RESPONSES: tuple[Response, ...] = (
    Response("valid", "", "valid deploy topology", sense="true"),
    Response("alpha_deg", "deg", "dead-point angle alpha", requirement="alpha_max_deg", sense="max",
             display_unit="deg"),
    Response("margin", "m", "length margin e", requirement="margin_min", sense="min", display_unit="m",
             digits=4),
)

def response(name: str) -> Response:
    """The registry entry of ``name`` (``a_max``, or ``cond1.a_max``: the condition is dropped)."""
    key = name.rsplit(".", 1)[-1]
    by_name = {r.name: r for r in LANDING_RESPONSES + KINEMATIC_RESPONSES}  # the registry as it is now
    if key not in by_name:
        raise KeyError(f"{name!r} is not a registered response (known: {', '.join(by_name)})")
    return by_name[key]


def response_keys() -> tuple[str, ...]:
    """The keys of a landing's responses, each followed by the time it is reached at:
    ``a_max, t_a_max, f_max, t_f_max, ..., stable, energy_error``."""
    keys: list[str] = []
    for r in LANDING_RESPONSES:
        keys += [r.name] + ([r.time] if r.time else [])
    return tuple(keys)


def per_leg_keys(legs: int = 4) -> tuple[str, ...]:
    """Flat columns of the per-leg responses: ``f_max_0 .. f_max_3, s_max_0 .. s_max_3``."""
    return tuple(f"{r.name}_{i}" for r in LANDING_RESPONSES if r.per_leg for i in range(legs))


def surrogate_names() -> tuple[str, ...]:
    """The responses the surrogates model, per condition: ``a_max, f_max, s_max, c_min``."""
    return tuple(r.name for r in LANDING_RESPONSES if r.surrogate)


def compared() -> tuple[Response, ...]:
    """The landing responses a study's Table 12 compares (``Response.compared``), in registry order."""
    return tuple(r for r in LANDING_RESPONSES if r.compared)


def ranked() -> dict[str, bool]:
    """Responses a condition sweep ranks: name -> True when higher is more critical."""
    return {r.name: r.worse == "higher" for r in LANDING_RESPONSES if r.worse is not None}


def check(name: str, value: Any, requirements: Any) -> dict[str, Any]:
    """``{"value", "limit", "ok"}`` of one requirement on one real value."""
    entry = response(name)
    limit = entry.limit(requirements)
    value = bool(value) if entry.sense == "true" else float(value)
    return {"value": value, "limit": limit, "ok": entry.meets(value, limit)}
