"""The kinematics discipline: deploy/retract topology of one leg (docs/model.md, "Deploy and retract").

Pure geometry in the paper's frame of leg 0 (x radial outward, y along the axis, z tangential).
The shell BC turns about B in the leg plane; the pillar runs from A (on the body) to the shell
end. Three states: stowed E (shell along the body), dead point D (A, B, D in line, the pillar
shortest), deployed C.

One kinematics: :func:`kinematics` computes every quantity for n legs at once;
:func:`geometry` (one config) is its single row and :func:`geometry_batch` (the optimiser's
designs) its rows, the hard points set from design variables by :func:`hard_points`.

The formulas are written once but rounded two ways, :data:`ROUNDINGS`. ``"landing"`` takes each
length as a BLAS dot product and each angle from libm's atan2: the arithmetic every landing,
DOE sample and verification has been computed with (the lock length of a landing is this
L_max). ``"co"`` takes numpy's array norm and its SIMD arctan2: the arithmetic the optimiser's
fronts have been computed with. They differ in the last bit only (one ulp of L_max or alpha, on
a tenth of the designs; 1e-15 m of the margin), but on a constraint boundary the last bit steers the subject solves,
and the reference study's AMGA run then takes another path (measured on the full study: 3036
system evaluations and 36 Pareto points instead of 3040 and 40). The optimiser keeps ``"co"`` so
that the reference fronts stay what they are; moving it to ``"landing"`` is one argument, and a
new reference study.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from .config import Config, as_config, design_variable_path, footpad_reach_message


@dataclass(frozen=True)
class GeometryResult:
    alpha_deg: float          # dead-point angle between BE and BD
    l_max: float              # pillar length deployed, |AC|
    l_min: float              # pillar length at the dead point, |AD|
    l_stow: float             # pillar length stowed, |AE|
    sleeve_length: float      # L_sl of each of the three sleeves
    retracted_length: float   # L_ret = L_sl + L_cap
    margin: float             # e = L_min - L_ret
    valid: bool
    reason: str               # why the topology is invalid ("" when valid)
    shell_length: float       # l = |BC|
    deploy_angle_deg: float   # angle of the shell from BE to BC, turning outward
    points: dict = field(default_factory=dict)  # A..E in the paper frame of leg 0

    def to_dict(self) -> dict:
        return asdict(self)

    def meets(self, cfg: Config) -> dict[str, bool]:
        """Which kinematics requirements the design meets."""
        req = cfg.requirements
        return {
            "alpha": self.alpha_deg <= req.alpha_max_deg,
            "margin": self.margin >= req.margin_min,
            "valid": self.valid,
        }


def shell_end(cfg: Config, angle: float) -> np.ndarray:
    """Shell end (3D, paper frame) with the shell turned ``angle`` rad outward from stowed BE."""
    b = np.asarray(cfg.leg.b, float)
    length = float(np.hypot(cfg.leg.c[0] - b[0], cfg.leg.c[1] - b[1]))
    return b + length * np.array([math.sin(angle), math.cos(angle), 0.0])


def pillar_length(cfg: Config, angle) -> np.ndarray:
    """Pillar length |A - shell_end| at shell angle(s) ``angle`` (rad from BE), vectorised."""
    angle = np.asarray(angle, float)
    a = np.asarray(cfg.leg.a, float)
    b = np.asarray(cfg.leg.b, float)
    length = float(np.hypot(cfg.leg.c[0] - b[0], cfg.leg.c[1] - b[1]))
    dx = b[0] + length * np.sin(angle) - a[0]
    dy = b[1] + length * np.cos(angle) - a[1]
    return np.sqrt(dx * dx + dy * dy + a[2] * a[2])


# libm's atan2, elementwise: numpy's SIMD arctan2 differs from it in the last bit on about 7 %
# of inputs, and the landing's lock angle (deploy_angle_deg) has always been libm's.
_atan2 = np.frompyfunc(math.atan2, 2, 1)

#: The two roundings of :func:`kinematics` (module docstring).
ROUNDINGS = ("landing", "co")

#: Why a topology is invalid, in the order of the columns of ``kinematics()["violations"]``.
_REASONS = (
    lambda k, i: "leg.a and leg.b coincide in the leg plane: the pillar has no lever",
    lambda k, i: (f"shell |BC| = {k['shell_length'][i]:.4f} m must be longer than |A'B| = "
                  f"{k['hinge_gap'][i]:.4f} m, or the shell cannot pass the dead point"),
    lambda k, i: "the deployed shell BC must turn outward from the stowed direction BE",
    lambda k, i: ("turning from stowed E to deployed C the shell must pass the dead point D "
                  f"(BA' at {k['alpha_deg'][i]:.2f} deg must lie between BE at 0 and BC at "
                  f"{k['deploy_angle_deg'][i]:.2f} deg)"),
    lambda k, i: ("turning from stowed E to deployed C the shell must pass the dead point D "
                  f"(BA' at {k['alpha_deg'][i]:.2f} deg must lie between BE at 0 and BC at "
                  f"{k['deploy_angle_deg'][i]:.2f} deg)"),
    lambda k, i: footpad_reach_message(float(k["footpad_lowest"][i])),
)


def is_hard_point(name: str) -> bool:
    """Whether a design variable is a hard-point coordinate (``a_x`` .. ``c_z``)."""
    section, _key, axis = design_variable_path(name)
    return section == "leg" and axis is not None


def hard_points(cfg: Config, names: Sequence[str] = (), X=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, B, C (each (n, 3), the paper frame of leg 0): the config's hard points with the
    design variables ``names`` that are hard-point coordinates (``a_x``..``c_z``) set to the
    columns of ``X`` (n, len(names)); other design variables are ignored."""
    X = np.zeros((1, 0)) if X is None else np.atleast_2d(np.asarray(X, dtype=float))
    if X.shape[1] != len(names):
        raise ValueError(f"X: expected {len(names)} columns ({', '.join(names)}), got {X.shape[1]}")
    points = {p: np.tile(np.asarray(getattr(cfg.leg, p), float), (X.shape[0], 1)) for p in "abc"}
    for column, name in enumerate(names):
        section, key, axis = design_variable_path(name)
        if section == "leg" and axis is not None:
            points[key][:, axis] = X[:, column]
    return points["a"], points["b"], points["c"]


def kinematics(a3: np.ndarray, b3: np.ndarray, c3: np.ndarray, sleeve,
               rounding: str = "landing", pad_radius: float | None = None) -> dict[str, np.ndarray]:
    """The deploy/retract kinematics of n legs at once (docs/model.md, "Deploy and retract"): hard points
    A, B, C (n, 3) and the sleeve (cap and lock lengths). Every entry is an (n,) array, D and E
    (n, 3): the lengths, angles and margin, ``violations`` (n, 5), each column <= 0 when its
    topology condition holds (the hinge gap is not zero, the shell outreaches it, the shell
    turns outward, the dead point lies between stowed and deployed), ``topology`` their
    maximum (a continuous distance from validity, so that a search can move back toward it)
    and ``valid`` (topology < 0). With ``pad_radius`` a sixth column: the deployed footpad's
    lowest point c_y - pad_radius must lie below the vehicle bottom (``footpad_lowest``), or the
    body lands before its legs. ``rounding``: one of :data:`ROUNDINGS` (module docstring)."""
    if rounding not in ROUNDINGS:
        raise ValueError(f"rounding: expected one of {ROUNDINGS}, got {rounding!r}")
    landing = rounding == "landing"
    atan2 = (lambda y, x: _atan2(y, x).astype(float)) if landing else np.arctan2
    n = a3.shape[0]
    shell = c3[:, :2] - b3[:, :2]
    to_a = a3[:, :2] - b3[:, :2]
    shell_length = np.hypot(shell[:, 0], shell[:, 1])
    hinge_gap = np.hypot(to_a[:, 0], to_a[:, 1])  # |A' - B|
    angle_c = atan2(shell[:, 0], shell[:, 1])  # from the +y axis, turning toward +x (outward)
    angle_d = np.where(hinge_gap > 0, atan2(to_a[:, 0], to_a[:, 1]), 0.0)
    columns = [1e-9 - hinge_gap, hinge_gap - shell_length, -angle_c, -angle_d, angle_d - angle_c]
    footpad_lowest = c3[:, 1] - (0.0 if pad_radius is None else pad_radius)
    violations = np.column_stack(columns + ([footpad_lowest] if pad_radius is not None else []))
    topology = np.max(violations, axis=1)
    gap = np.where(hinge_gap > 0, hinge_gap, 1.0)[:, None]  # no lever (invalid): D on B
    reach = shell_length[:, None] * to_a / gap if landing else (shell_length[:, None] / gap) * to_a
    d3 = np.column_stack([b3[:, :2] + np.where(hinge_gap[:, None] > 0, reach, 0.0), np.zeros(n)])
    e3 = np.column_stack([b3[:, 0] + shell_length * 0.0, b3[:, 1] + shell_length * 1.0, np.zeros(n)])
    if landing:
        l_max, l_min, l_stow = (np.sqrt(np.vecdot(a3 - p, a3 - p)) for p in (c3, d3, e3))
    else:
        l_max, l_min, l_stow = (np.linalg.norm(a3 - p, axis=1) for p in (c3, d3, e3))
    sleeve_length = (l_max - sleeve.cap_length + 2 * sleeve.lock_length) / 3
    retracted_length = sleeve_length + sleeve.cap_length
    return {
        "alpha_deg": np.degrees(angle_d), "l_max": l_max, "l_min": l_min, "l_stow": l_stow,
        "sleeve_length": sleeve_length, "retracted_length": retracted_length,
        "margin": l_min - retracted_length, "valid": topology < 0, "topology": topology,
        "violations": violations, "shell_length": shell_length, "hinge_gap": hinge_gap,
        "deploy_angle_deg": np.degrees(angle_c), "D": d3, "E": e3, "footpad_lowest": footpad_lowest,
    }


def geometry_batch(cfg: Config, names: Sequence[str], X, rounding: str = "landing") -> dict[str, np.ndarray]:
    """alpha_deg, l_max, margin, valid and topology (:func:`kinematics`) for each row of X
    (n, len(names)) of design variables in physical units; hard points not among ``names`` keep
    the config's values. alpha and margin of invalid rows are NaN."""
    k = kinematics(*hard_points(cfg, names, X), cfg.sleeve, rounding, cfg.leg.pad_radius)
    return {"alpha_deg": np.where(k["valid"], k["alpha_deg"], np.nan), "l_max": k["l_max"],
            "margin": np.where(k["valid"], k["margin"], np.nan), "valid": k["valid"],
            "topology": k["topology"]}


def geometry(cfg: Config) -> GeometryResult:
    """The three states, alpha, lengths and sleeve margin of the config's leg: one row of
    :func:`kinematics`, with the reason when the topology is invalid. ``cfg``: a Config, or the
    path of a TOML config (loaded)."""
    cfg = as_config(cfg)
    return _geometry(cfg.leg, cfg.sleeve)


@functools.lru_cache(maxsize=16)
def _geometry(leg, sleeve) -> GeometryResult:
    # cached on what it reads (the leg and the sleeve, frozen): a landing asks twice, a DOE's
    # conditions of one design many times
    a3, b3, c3 = (np.asarray(getattr(leg, p), float)[None, :] for p in "abc")
    k = kinematics(a3, b3, c3, sleeve, pad_radius=leg.pad_radius)
    broken = np.flatnonzero(k["violations"][0] >= 0)
    reason = _REASONS[int(broken[0])](k, 0) if broken.size else ""
    points = {"A": a3[0].tolist(), "B": b3[0].tolist(), "C": c3[0].tolist(), "D": k["D"][0].tolist(),
              "E": k["E"][0].tolist()}
    return GeometryResult(
        alpha_deg=float(k["alpha_deg"][0]), l_max=float(k["l_max"][0]), l_min=float(k["l_min"][0]),
        l_stow=float(k["l_stow"][0]), sleeve_length=float(k["sleeve_length"][0]),
        retracted_length=float(k["retracted_length"][0]), margin=float(k["margin"][0]),
        valid=not reason, reason=reason, shell_length=float(k["shell_length"][0]),
        deploy_angle_deg=float(k["deploy_angle_deg"][0]), points=points,
    )
