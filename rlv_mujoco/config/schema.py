"""The config's declarations: one frozen dataclass per TOML table, every key declared once with
its type, unit, allowed range, default and meaning (the checks and docs/config.md read them)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from ..errors import ConfigError
from ..tomlwriter import format_number

# --- field declarations ---------------------------------------------------------------------
# Every key of every table is declared once, here: its type (the annotation), unit, allowed range,
# default and meaning. The validation below reads the same metadata, and docs/config.md is
# generated from it (rlv_mujoco/configdoc.py), so the reference page and the checks cannot
# disagree. Ranges are generous enough for other vehicles (a small test lander to a heavy
# booster) and refuse what no landing gear has: a contact stiffness of 1e-3 N/m, a touchdown at
# 1e6 m/s.


@dataclass(frozen=True)
class Range:
    """An allowed interval, written as in mathematics: ``"(0, 1]"``, ``"[0, 0.5)"``, ``"[-45, 45]"``.

    A round bracket excludes its end; ``inf`` leaves a side open (``"(0, inf)"``: positive).
    """

    low: float = -math.inf
    high: float = math.inf
    low_closed: bool = True
    high_closed: bool = True

    @classmethod
    def parse(cls, text: str) -> Range:
        text = text.strip()
        if text == "any":
            return cls()
        if len(text) < 5 or text[0] not in "([" or text[-1] not in ")]" or text.count(",") != 1:
            raise ValueError(f"not an interval: {text!r} (write e.g. '(0, 1]')")
        low, high = (float(part) for part in text[1:-1].split(","))
        if not low < high:
            raise ValueError(f"empty interval: {text!r}")
        return cls(low, high, text[0] == "[", text[-1] == "]")

    def __contains__(self, value: float) -> bool:
        above = value >= self.low if self.low_closed else value > self.low
        below = value <= self.high if self.high_closed else value < self.high
        return above and below

    def __str__(self) -> str:
        if self.low == -math.inf and self.high == math.inf:
            return "any"
        if self.high == math.inf:
            return f"{'>=' if self.low_closed else '>'} {format_number(self.low)}"
        if self.low == -math.inf:
            return f"{'<=' if self.high_closed else '<'} {format_number(self.high)}"
        low, high = format_number(self.low), format_number(self.high)
        return f"{'[' if self.low_closed else '('}{low}, {high}{']' if self.high_closed else ')'}"

    def describe(self) -> str:
        """For an error message: ``must be > 0``, ``must be in [1000, 1e+13]``."""
        text = str(self)
        return f"must be {text}" if text[0] in "<>" else f"must be in {text}"


def _f(unit: str = "", allowed: str = "any", doc: str = "", *, default: Any = dataclasses.MISSING,
       choices: tuple[str, ...] | None = None) -> Any:
    """A config field: its unit, allowed range (:class:`Range` text) or choices, and meaning."""
    metadata = {"unit": unit, "range": Range.parse(allowed), "choices": choices, "doc": doc}
    return field(default=default, metadata=metadata)


@dataclass(frozen=True)
class Vehicle:
    radius: float = _f("m", "[0.05, 20]", "Body radius R; the bottom rim is the circle of this radius.")
    mass: float = _f("kg", "[1, 1e7]", "Upper mass: body, upper parts of the pillars, half of each shell.")
    cg_height: float = _f("m", "(0, 200]", "Centre of mass above the origin O (centre of the bottom), along the axis.")
    inertia: tuple[float, float, float] = _f(
        "kg m^2", "(0, 1e11]", "Principal moments about the CG in the paper frame: x (lateral), y (axial), z (lateral).")
    legs: int = _f("", "[3, 8]", "Number of legs, evenly spaced (leg i at i * 360/legs deg, leg 0 on +x).")
    gravity: float = _f("m/s^2", "(0, 30]", "Gravitational acceleration (9.81 on Earth, 3.71 on Mars, 1.62 on the Moon).")
    bottom_offset: float = _f(
        "m", "[0, 10]", "Lowest point of the carrier (a skirt or engine nozzle) below the origin O, along the axis: "
        "c_min is measured from the rim circle this far below the bottom plane (docs/model.md, \"The paper's "
        "clearance\"). The hull's ground contact stays at the rim at O.", default=0.0)


@dataclass(frozen=True)
class Leg:
    a: tuple[float, float, float] = _f(
        "m", "[-100, 100]", "Hard point A, the pillar's upper hinge on the body (x, y, z); x within vehicle.radius.")
    b: tuple[float, float, float] = _f(
        "m", "[-100, 100]", "Hard point B, the shell's hinge on the body (x, y, 0), hinge axis along z; "
        "x within vehicle.radius.")
    c: tuple[float, float, float] = _f(
        "m", "[-100, 100]", "Hard point C, the footpad joint with the leg deployed and locked, stroke 0 (x, y, 0); "
        "x beyond vehicle.radius.")
    lower_mass: float = _f("kg", "(0, 1e6]", "Lower mass (piston, half shell, footpad), lumped at C.")
    lower_inertia: float = _f("kg m^2", "(0, 1e8]", "Moment of inertia of the lower mass about C, on each axis.")
    pad_radius: float = _f("m", "(0, 10]", "Radius of the footpad's contact sphere, centred at C.")


@dataclass(frozen=True)
class Sleeve:
    lock_length: float = _f("m", "(0, 10]", "Overlap L_lock kept by each lock between two of the three sleeves.")
    cap_length: float = _f("m", "[0, 10]", "Cap L_cap on the first-stage sleeve.")


@dataclass(frozen=True)
class Damper:
    air_area: float = _f("m^2", "(0, 2]", "Piston area that compresses the air.")
    p0: float = _f("Pa", "(0, 2e8]", "Initial air pressure (absolute) at stroke 0; must exceed p_atm.")
    v0: float = _f("m^3", "(0, 10]", "Initial air volume at stroke 0; at least air_area * stroke_limit.")
    gamma: float = _f("", "(1, 2]", "Polytropic exponent of the air (1.4 adiabatic; 1 itself is refused: "
                      "the stored-energy formula divides by gamma - 1).")
    p_atm: float = _f("Pa", "[0, 2e5]", "Ambient pressure on the other side of the piston (0 in vacuum).")
    oil_area: float = _f("m^2", "(0, 2]", "Area that pushes oil through the orifice.")
    orifice_comp: float = _f("m^2", "(0, 1]", "Orifice area in compression (stroke rate >= 0); unused with "
                                "orifice_profile (a metering pin).")
    orifice_ext: float = _f("m^2", "(0, 1]", "Orifice area in extension (stroke rate < 0).")
    cd: float = _f("", "(0, 1]", "Discharge (contraction) coefficient of the orifice.")
    rho: float = _f("kg/m^3", "[100, 2e4]", "Oil density.")
    seal_mu: float = _f("", "[0, 2]", "Friction coefficient of the seal ring on the envelope.")
    seal_diameter: float = _f("m", "(0, 5]", "Outer diameter of the seal ring.")
    seal_modulus: float = _f("Pa", "(0, 1e12]", "Elastic modulus of the seal ring.")
    seal_poisson: float = _f("", "[0, 0.5)", "Poisson ratio of the seal ring.")
    seal_squeeze: float = _f("m", "[0, 0.1]", "Precompression (squeeze) of the seal ring.")
    seal_v: float = _f("m/s", "(0, 10]", "Velocity scale of the seal's smoothed friction sign, tanh(S'/seal_v).")
    stroke_limit: float = _f("m", "(0, 20]", "Stroke at which the piston bottoms on the envelope.")
    stop_stiffness: float = _f("N/m", "[1e3, 1e13]", "Stiffness of the piston/envelope stops at both ends of the "
                               "stroke (the lock below stroke 0, bottoming past stroke_limit).")
    orifice_profile: tuple[tuple[float, float], ...] | None = _f(
        "m, m^2", "(0, 1]", "A metering pin: the compression orifice area as a function of stroke, "
        "[[S_0, A_0], [S_1, A_1], ...], at least two points, strokes in m from 0 to stroke_limit and strictly "
        "increasing, areas in m^2; piecewise linear through the points, constant past the ends. It replaces "
        "orifice_comp (which is then unused). The area A_k of point k (from 0) is the design variable "
        "orifice_area_k.", default=None)


@dataclass(frozen=True)
class Contact:
    stiffness: float = _f("N/m^exponent", "[1e3, 1e13]", "IMPACT stiffness k of the footpad-ground contact.")
    exponent: float = _f("", "[1, 3]", "IMPACT force exponent e (1.5: Hertz contact of a sphere).")
    damping: float = _f("N s/m", "[0, 1e9]", "IMPACT damping c_max, reached at the penetration depth.")
    depth: float = _f("m", "(0, 0.1]", "Penetration at which the full damping applies (STEP from 0).")
    mu_static: float = _f("", "[0, 3]", "Static friction coefficient (reached at slip speed v_static).")
    mu_dynamic: float = _f("", "[0, 3]", "Dynamic friction coefficient (from slip speed v_dynamic on); "
                           "at most mu_static.")
    v_static: float = _f("m/s", "(0, 10]", "Slip speed of the static friction peak; below v_dynamic.")
    v_dynamic: float = _f("m/s", "(0, 10]", "Slip speed from which the dynamic coefficient applies.")


@dataclass(frozen=True)
class Requirements:
    alpha_max_deg: float = _f("deg", "(0, 90]", "Largest dead-point angle alpha.")
    accel_max: float = _f("m/s^2", "(0, 1000]", "Largest peak body acceleration a_max.")
    stroke_max: float = _f("m", "(0, 20]", "Largest peak stroke s_max of any leg.")
    clearance_min: float = _f("m", "[0, 100]", "Smallest clearance c_min between the vehicle bottom and the ground.")
    margin_min: float = _f("m", "[-10, 10]", "Smallest sleeve length margin e = L_min - L_ret.")
    tipping_limit_deg: float = _f("deg", "(0, 90]", "Tilt of the axis beyond which a landing counts as a tip-over.")
    failure_probability_max: float = _f(
        "", "(0, 1)", "Largest share of the touchdowns drawn from [dispersion] allowed to break a requirement "
        "(rlv montecarlo; docs/robust.md). 0.0027 is the 3-sigma 99.73 % success.", default=0.0027)


@dataclass(frozen=True)
class Condition:
    """A landing condition: a touchdown (velocities, slope, tilt) or a drop test (pad heights)."""

    duration: float = _f("s", "(0, 60]", "Simulated time from touchdown (or release).")
    description: str = _f("", "any", "Free text.", default="")
    v_vertical: float = _f("m/s", "[0, 50]", "Vertical speed at touchdown, downward. Required in a touchdown.",
                           default=0.0)
    v_horizontal: float = _f("m/s", "[0, 50]", "Horizontal speed at touchdown, along heading_deg.", default=0.0)
    heading_deg: float = _f("deg", "[-360, 360]", "Direction of the horizontal velocity: 0 toward leg 0, "
                            "45 between legs 0 and 1.", default=0.0)
    slope_deg: float = _f("deg", "(-45, 45)", "Ground slope.", default=0.0)
    slope_heading_deg: float = _f("deg", "[-360, 360]", "Downhill direction of the slope: 0 toward leg 0.",
                                  default=0.0)
    pitch_deg: float = _f("deg", "(-45, 45)", "Tilt of the vehicle axis from the vertical at touchdown.", default=0.0)
    pitch_heading_deg: float = _f("deg", "[-360, 360]", "Direction the axis leans toward: 0 toward leg 0.",
                                  default=0.0)
    friction_scale: float = _f("", "[0, 10]", "Factor on contact.mu_static and mu_dynamic in this condition.",
                               default=1.0)
    pad_heights: tuple[float, ...] | None = _f(
        "m", "[0, 100]", "A drop test instead of a touchdown: each footpad's height above the ground at release, "
        "legs 0, 1, ... (one per leg); the vehicle starts at rest. A drop condition takes only pad_heights, "
        "duration and description. A release that touches nothing within the (extended) duration is an "
        "error.", default=None)

    @property
    def is_drop(self) -> bool:
        return self.pad_heights is not None


# The dimensions of a landing condition that a sweep varies (``[condition_space]``).
CONDITION_DIMENSIONS = (
    "v_vertical", "v_horizontal", "heading_deg", "slope_deg", "slope_heading_deg",
    "pitch_deg", "pitch_heading_deg", "friction_scale",
)


@dataclass(frozen=True)
class ConditionSpace:
    """Bounds of the sweep over landing conditions; a dimension with low == high is fixed.

    Dimensions missing from the table are fixed at the Condition defaults (0, friction_scale 1);
    v_vertical is required. Its keys are documented by :func:`_condition_space_keys`.
    """

    bounds: Mapping[str, tuple[float, float]]  # every name of CONDITION_DIMENSIONS
    duration: float = 1.0

    @property
    def names(self) -> tuple[str, ...]:
        return CONDITION_DIMENSIONS

    @property
    def varied(self) -> tuple[str, ...]:
        """The dimensions that the sweep actually varies (low < high)."""
        return tuple(n for n in CONDITION_DIMENSIONS if self.bounds[n][0] < self.bounds[n][1])


# Distributions of a [dispersion] dimension and the parameters each takes (docs/robust.md).
DISTRIBUTIONS: dict[str, tuple[str, ...]] = {
    "fixed": ("value",),
    "uniform": ("low", "high"),
    "normal": ("mean", "sd", "low", "high"),
    "rayleigh": ("scale", "high"),
}


@dataclass(frozen=True)
class Marginal:
    """One dimension's touchdown distribution: ``dist`` with its parameters (docs/robust.md).

    ``normal`` is truncated to [low, high]; ``rayleigh`` (the magnitude of a 2-D normal of sd
    ``scale`` per axis) to [0, high]."""

    dist: str
    params: Mapping[str, float]

    @property
    def support(self) -> tuple[float, float]:
        p = self.params
        if self.dist == "fixed":
            return (p["value"], p["value"])
        if self.dist == "rayleigh":
            return (0.0, p["high"])
        return (p["low"], p["high"])


@dataclass(frozen=True)
class Dispersion:
    """``[dispersion]``: a marginal for every name of CONDITION_DIMENSIONS (a dimension missing
    from the table is fixed at the Condition default: 0, friction_scale 1)."""

    marginals: Mapping[str, Marginal]

    @property
    def varied(self) -> tuple[str, ...]:
        return tuple(n for n in CONDITION_DIMENSIONS if self.marginals[n].dist != "fixed")


GROUND_KINDS = ("plane", "hfield")


@dataclass(frozen=True)
class Ground:
    """The ground: MuJoCo plane (default), or a height field from an NPY file or generated."""

    kind: str = _f("", "any", "A level or sloped plane, or a height field (hfield).", default="plane",
                   choices=GROUND_KINDS)
    file: str | None = _f("", "any", "Height field: NPY of heights in metres (rows along y, columns along x), "
                          "relative to the config file. Without it the heights are generated.", default=None)
    size: tuple[float, float] = _f("m", "(0, 1000]", "Height field: half extents along x and y.",
                                   default=(10.0, 10.0))
    amplitude: float = _f("m", "[0, 10]", "Generated roughness: largest |height| from the mean.", default=0.0)
    wavelength: float = _f("m", "(0, 1000]", "Generated roughness: central wavelength.", default=2.0)
    seed: int = _f("", "[0, 4294967295]", "Generated roughness: seed of the random phases and directions.",
                   default=0)
    resolution: float = _f("m", "(0, 100]", "Generated roughness: grid spacing; at most half of size, and at "
                           "most 4 million cells.", default=0.1)


PHYSICS_MODELS = ("callbacks", "native")


@dataclass(frozen=True)
class Physics:
    """Which physics lands the vehicle (docs/native.md)."""

    model: str = _f("", "any", "\"callbacks\": the paper's laws applied from this process at every step (the "
                    "reference); \"native\": the struts as MuJoCo tendon springs, dampers and limits and the ground as "
                    "MuJoCo's soft contact, so the model lands in stock MuJoCo (docs/native.md).",
                    default="callbacks", choices=PHYSICS_MODELS)
    air_fit_stroke: float | None = _f(
        "m", "(0, 20]", "Native model: its air spring is a cubic fitted over strokes [0, this], and a second one "
        "from there on toward damper.stroke_limit (default: requirements.stroke_max).", default=None)
    contact_load: float | None = _f(
        "N", "(0, 1e10]", "Native model: its contact spring follows IMPACT's k q^e up to this pad load (default: "
        "twice the landed weight's share of a pad at requirements.accel_max).", default=None)


@dataclass(frozen=True)
class Robust:
    """What the robust stage holds beside [requirements] (docs/robust.md)."""

    hold_baseline_strokes: bool = _f("", "any", "Robust stage: the strokes in cond1 and cond2 not above the "
                                     "baseline's (the paper's trade-off, docs/damper.md).", default=False)
    clearance_drop_max: float | None = _f(
        "", "[0, 1)", "Robust stage: c_min in cond2 down at most this share of the baseline's (the paper's optimum: "
        "0.1241).", default=None)


@dataclass(frozen=True)
class Config:
    vehicle: Vehicle
    leg: Leg
    sleeve: Sleeve
    damper: Damper
    contact: Contact
    requirements: Requirements
    conditions: Mapping[str, Condition]
    design_space: Mapping[str, tuple[float, float]]
    raw: Mapping[str, Any] = field(repr=False, compare=False)
    source: str = field(default="<dict>", compare=False)
    condition_space: ConditionSpace | None = None
    ground: Ground = field(default_factory=Ground)
    dispersion: Dispersion | None = None
    physics: Physics = field(default_factory=Physics)
    robust: Robust = field(default_factory=Robust)

    def condition(self, name: str) -> Condition:
        if name not in self.conditions:
            known = ", ".join(sorted(self.conditions)) or "none"
            raise ConfigError(f"conditions.{name}: no such condition (known: {known})")
        return self.conditions[name]

    def digest(self) -> str:
        """A stable hash of the validated content (not of the file's formatting)."""
        text = json.dumps(self.raw, sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


SECTIONS: dict[str, type] = {
    "vehicle": Vehicle,
    "leg": Leg,
    "sleeve": Sleeve,
    "damper": Damper,
    "contact": Contact,
    "requirements": Requirements,
}

