"""The native model's mapping (pure: numbers from the config): the paper's strut and ground laws as
MuJoCo's own mechanisms can carry them (docs/native.md), fitted where they must be, and the forces
and stored energies of those mechanisms, as rlv_mujoco.native_model builds and reads them.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass

import mujoco
import numpy as np
from numpy.polynomial.polynomial import polyint, polyval
from scipy.optimize import brentq, least_squares

from . import forces
from .config import Condition, Config
from .errors import ConfigError
from .geometry import geometry

PENALTY_IMPEDANCE = 1e-3  # d of contacts, limits, seal at full depth: added mass d/(1-d) of theirs
CONTACT_FIT_ERROR_LIMIT = 0.02  # largest error of the contact spring's fit, of its force at the fit load
CONTACT_FIT_POINTS = 400
AIR_FIT_ERROR_LIMIT = 0.05  # largest relative error of the air spring's cubic over its range
AIR_FIT_POINTS = 400
AIR_END_FRACTION = 2.0 / 3.0  # the second cubic covers this much of the stroke left past the first
CONTACT_LOAD_FACTOR = 2.0  # the contact fit covers pad loads up to this times design_contact_load


@dataclass(frozen=True)
class NativeMapping:
    """The native strut and ground, in SI units, as derived from a config and condition."""

    lock_length: float           # m, pillar length at stroke 0 (deployed, locked)
    air: tuple[float, float, float, float]  # F(S) = air[0] + air[1] S + air[2] S^2 + air[3] S^3, N
    air_fit_stroke: float        # m, the first cubic covers strokes [0, this]
    air_end: tuple[float, float, float, float]  # added beyond air_fit_stroke: air_end(S - air_fit_stroke)
    air_end_stroke: float        # m, the second cubic covers [air_fit_stroke, this]
    air_fit_error: float         # largest |fit / law - 1| over [0, air_end_stroke]
    oil: float                   # N s^2/m^2, F_oil = oil S'|S'| both ways (the compression orifice)
    oil_extension_ratio: float   # the callback law's extension / compression coefficient
    seal_force: float            # N, friction loss (the seal's breakout force)
    seal_damping: float          # N s/m, slope of the seal's stick regime: F_s0 / seal_v
    stop_stiffness: float        # N/m, both tendon limits
    stroke_limit: float          # m
    lock_stroke: float           # m, stroke where the native strut rests on its lock (force zero)
    contact_solimp: tuple[float, float, float, float, float]  # MuJoCo's [dmin, dmax, width (m), midpoint, power]
    contact_stiffness: float     # N/m: spring K (d/dmax)^2 q, d the impedance of solimp at q
    contact_damping: float       # N s/m: damper C (d/dmax) q', d the impedance of damping_solimp
    damping_solimp: tuple[float, float, float, float, float]  # ramps d/dmax from 0.1 to 1 over IMPACT's depth
    contact_load: float          # N, the spring follows IMPACT's up to this pad load
    contact_penetration: float   # m, IMPACT's penetration at contact_load: the fit's range
    contact_fit_error: float     # largest |fit - k q^e| over the range, of k q^e at its top
    friction: float              # MuJoCo's Coulomb coefficient: mu_dynamic * friction_scale
    friction_damping: float      # N s/m, slope of the stick regime: friction * design load / v_static

    def air_force(self, stroke):
        """The native air spring: the first cubic, plus the second past air_fit_stroke."""
        stroke = np.asarray(stroke, float)
        beyond = np.maximum(stroke - self.air_fit_stroke, 0.0)
        return polyval(stroke, self.air) + polyval(beyond, self.air_end)

    def air_energy(self, stroke):
        """Work stored in the native air spring from stroke 0."""
        stroke = np.asarray(stroke, float)
        beyond = np.maximum(stroke - self.air_fit_stroke, 0.0)
        return polyval(stroke, polyint(self.air)) + polyval(beyond, polyint(self.air_end))

    def to_dict(self) -> dict:
        return asdict(self)


def design_contact_load(cfg: Config) -> float:
    """Pad load (N) with the landed mass decelerating at the acceleration requirement."""
    mass = cfg.vehicle.mass + cfg.vehicle.legs * cfg.leg.lower_mass
    return mass * (cfg.vehicle.gravity + cfg.requirements.accel_max) / cfg.vehicle.legs


def impedance_ratio(penetration, solimp) -> np.ndarray:
    """d(q) / dmax of MuJoCo's impedance curve (solimp) at ``penetration``."""
    dmin, dmax, width, midpoint, power = solimp
    x = np.clip(np.asarray(penetration, float) / width, 0.0, 1.0)
    below = x**power / midpoint ** (power - 1.0)
    above = 1.0 - (1.0 - x) ** power / (1.0 - midpoint) ** (power - 1.0)
    return (dmin + np.where(x <= midpoint, below, above) * (dmax - dmin)) / dmax


@functools.lru_cache(maxsize=16)
def _unit_hertz_fit(exponent: float) -> tuple[tuple[float, ...], float]:
    """MuJoCo's soft-contact spring K (d/dmax)^2 q fitted to q^exponent on q in [0, 1] (units of
    the fit range): (K, dmin/dmax, width, midpoint, power) and the largest error. The impedance
    is the only place MuJoCo lets the force grow faster than linearly with the penetration."""
    q = np.linspace(0.0, 1.0, CONTACT_FIT_POINTS)
    target = q**exponent
    # relative error where the force is large, absolute near zero: the pads rest at a tenth of
    # the fit load and land at a third of it
    weight = 1.0 / (target + 0.2)

    def residual(v):
        stiffness, floor, width, midpoint, power = v
        return (stiffness * impedance_ratio(q, (floor, 1.0, width, midpoint, power)) ** 2 * q - target) * weight

    lower = [1e-3, mujoco.mjMINIMP / PENALTY_IMPEDANCE, 0.05, mujoco.mjMINIMP, 1.0]
    upper = [1e3, 1.0, 10.0, 1.0 - mujoco.mjMINIMP, 30.0]
    fits = [least_squares(residual, [1.5, 0.5, 2.0, midpoint, power], bounds=(lower, upper))
            for midpoint, power in ((1e-3, 8.0), (0.3, 3.0), (0.7, 1.5))]
    best = min(fits, key=lambda fit: fit.cost)
    return tuple(map(float, best.x)), float(np.max(np.abs(best.fun / weight)))


def _fit_cubic(stroke: np.ndarray, force: np.ndarray, constant: float) -> tuple[float, ...]:
    """Least-squares cubic in ``stroke`` through ``constant`` at stroke 0."""
    basis = np.column_stack([stroke, stroke**2, stroke**3])
    rest, *_ = np.linalg.lstsq(basis, force - constant, rcond=None)
    return (constant, *map(float, rest))


def _fit_air_spring(cfg: Config, top: float, end: float) -> tuple[tuple[float, ...], tuple[float, ...], float]:
    """Two cubics for the air spring (MuJoCo's tendon springs are cubics): through the preload
    over [0, top], then one more from zero at ``top`` for the rise toward the stroke limit over
    [top, end] (a second tendon, slack below ``top``). And the largest relative error."""
    d = cfg.damper
    stroke = np.linspace(0.0, top, AIR_FIT_POINTS)
    law = forces.air_force(stroke, d)
    first = _fit_cubic(stroke, law, float(law[0]))
    end_stroke = np.linspace(top, end, AIR_FIT_POINTS)
    end_law = forces.air_force(end_stroke, d)
    second = _fit_cubic(end_stroke - top, end_law - polyval(end_stroke, first), 0.0)
    both = np.concatenate([stroke, end_stroke[1:]])
    fit = polyval(both, first) + polyval(np.maximum(both - top, 0.0), second)
    if np.any(np.diff(fit) <= 0.0):
        raise ConfigError(
            f"physics.air_fit_stroke: the cubic fit of the air spring over [0, {top:g}] m is not "
            "rising throughout; use a shorter range or physics.model = \"callbacks\""
        )
    return first, second, float(np.max(np.abs(fit / np.concatenate([law, end_law[1:]]) - 1.0)))


def native_mapping(cfg: Config, cond: Condition | None = None) -> NativeMapping:
    """The native model's strut and ground for ``cfg`` (in ``cond``'s friction); a ConfigError
    names what cannot be represented (docs/native.md)."""
    d, c = cfg.damper, cfg.contact
    if cfg.ground.kind != "plane":
        raise ConfigError(
            "ground.kind: the native model needs a plane ground (MuJoCo makes several contacts per "
            "pad on a height field, each with the whole pad stiffness); use physics.model = \"callbacks\""
        )
    if d.orifice_profile is not None:  # a tendon's damping cannot change with its length
        raise ConfigError(
            "damper.orifice_profile: the native model's orifice is one coefficient for the whole stroke, "
            "a metering pin is not; use physics.model = \"callbacks\""
        )
    top = cfg.physics.air_fit_stroke or cfg.requirements.stroke_max
    if top >= d.stroke_limit:
        field = "physics.air_fit_stroke" if cfg.physics.air_fit_stroke else "requirements.stroke_max (the air fit's default)"
        raise ConfigError(f"{field}: must be below damper.stroke_limit ({d.stroke_limit:g} m) for the native model, got {top:g}")
    end = top + AIR_END_FRACTION * (d.stroke_limit - top)
    air, air_end, error = _fit_air_spring(cfg, top, end)
    if error > AIR_FIT_ERROR_LIMIT:
        raise ConfigError(
            f"physics.air_fit_stroke: the cubic fits of the air spring over [0, {top:g}, {end:.3g}] m are off "
            f"by {100 * error:.1f} % (limit {100 * AIR_FIT_ERROR_LIMIT:g} %); use a shorter range or "
            "physics.model = \"callbacks\""
        )
    coefficients = forces.damper_coefficients(d)
    load = cfg.physics.contact_load or CONTACT_LOAD_FACTOR * design_contact_load(cfg)
    penetration = (load / c.stiffness) ** (1.0 / c.exponent)
    (unit_stiffness, floor, width, midpoint, power), contact_error = _unit_hertz_fit(float(c.exponent))
    if contact_error > CONTACT_FIT_ERROR_LIMIT:
        raise ConfigError(
            f"contact.exponent: MuJoCo's soft contact cannot follow IMPACT's k q^{c.exponent:g} (its best "
            f"fit is off by {100 * contact_error:.1f} % of the force, limit {100 * CONTACT_FIT_ERROR_LIMIT:g} %); "
            "use physics.model = \"callbacks\""
        )
    solimp = (floor * PENALTY_IMPEDANCE, PENALTY_IMPEDANCE, width * penetration, midpoint, power)
    scale = 1.0 if cond is None else cond.friction_scale
    # The strut's rest: fitted air spring against the lock's stiffness (stroke < 0).
    lock_stroke = brentq(lambda s: float(polyval(s, air)) + d.stop_stiffness * s,
                         -2.0 * air[0] / d.stop_stiffness, 0.0, xtol=1e-15)
    return NativeMapping(
        lock_length=geometry(cfg).l_max,
        air=air,
        air_fit_stroke=top,
        air_end=air_end,
        air_end_stroke=end,
        air_fit_error=error,
        oil=coefficients["oil_comp"],
        oil_extension_ratio=coefficients["oil_ext"] / coefficients["oil_comp"],
        seal_force=coefficients["seal0"],
        seal_damping=coefficients["seal0"] / d.seal_v,
        stop_stiffness=d.stop_stiffness,
        stroke_limit=d.stroke_limit,
        lock_stroke=lock_stroke,
        contact_solimp=solimp,
        contact_stiffness=unit_stiffness * c.stiffness * penetration ** (c.exponent - 1.0),
        contact_damping=c.damping,
        damping_solimp=(mujoco.mjMINIMP, PENALTY_IMPEDANCE, c.depth, 0.5, 2.0),
        contact_load=load,
        contact_penetration=penetration,
        contact_fit_error=contact_error,
        friction=c.mu_dynamic * scale,
        friction_damping=c.mu_dynamic * scale * design_contact_load(cfg) / c.v_static,
    )


def penalty_solref(stiffness: float, damping: float, inverse_weight: float,
                   impedance: float = PENALTY_IMPEDANCE) -> list[float]:
    """Direct solref (-K, -B) whose soft constraint at ``impedance`` pushes with ``stiffness``
    (N/m) and ``damping`` (N s/m) on a body or tendon of compile-time ``inverse_weight``."""
    scale = (1.0 - impedance) * inverse_weight
    return [-stiffness * scale, -damping * scale]



# --- the native mechanisms' forces and energies ------------------------------------------------


def strut_force(mapping: NativeMapping, stroke, rate, limit) -> np.ndarray:
    """The native strut's axial force (compression positive) from its stroke, stroke rate and
    MuJoCo's limit force: the fitted air spring, the orifice, the seal's friction loss (its
    penalty law: linear up to the breakout force) and the lock or the bottoming stop."""
    stroke, rate, limit = (np.asarray(v, float) for v in (stroke, rate, limit))
    seal = np.clip(mapping.seal_damping * rate, -mapping.seal_force, mapping.seal_force)
    # the limit force pushes back into the range: shortening at the lock, lengthening at the bottom
    stop = np.where(stroke < 0.5 * mapping.stroke_limit, -limit, limit)
    return mapping.air_force(stroke) + mapping.oil * rate * np.abs(rate) + seal + stop


def contact_spring_force(mapping: NativeMapping, penetration) -> np.ndarray:
    """Normal spring force (N) of the native contact at ``penetration`` (m): MuJoCo's
    K q (d/dmax)^2 (1 - dmax)/(1 - d), d the impedance of solimp at q."""
    q = np.maximum(np.asarray(penetration, float), 0.0)
    ratio = impedance_ratio(q, mapping.contact_solimp)
    dmax = mapping.contact_solimp[1]
    return mapping.contact_stiffness * q * ratio**2 * (1.0 - dmax) / (1.0 - ratio * dmax)


def contact_spring_energy(mapping: NativeMapping, penetration) -> np.ndarray:
    """Work stored in the native contact spring at ``penetration`` (the integral of its force)."""
    q = np.maximum(np.asarray(penetration, float), 0.0)
    grid = np.linspace(0.0, max(float(np.max(q, initial=0.0)), 1e-9), 4001)
    force = contact_spring_force(mapping, grid)
    work = np.concatenate([[0.0], np.cumsum(np.diff(grid) * 0.5 * (force[1:] + force[:-1]))])
    return np.interp(q, grid, work)
