"""The kinematics discipline: deploy/retract topology of one leg (docs/model.md, "Deploy and retract").

Pure geometry in the paper's frame of leg 0 (x radial outward, y along the axis, z tangential).
The shell BC turns about B in the leg plane; the pillar runs from A (on the body) to the shell
end. Three states: stowed E (shell along the body), dead point D (A, B, D in line, the pillar
shortest), deployed C.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .config import Config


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


def _angle_from_axis(v: np.ndarray) -> float:
    """Angle (rad) of a leg-plane vector from the +y axis, positive turning toward +x (outward)."""
    return math.atan2(v[0], v[1])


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


def geometry(cfg: Config) -> GeometryResult:
    """The three states, alpha, lengths and sleeve margin of the config's leg."""
    a3 = np.asarray(cfg.leg.a, float)
    b3 = np.asarray(cfg.leg.b, float)
    c3 = np.asarray(cfg.leg.c, float)
    a2, b2, c2 = a3[:2], b3[:2], c3[:2]

    shell = c2 - b2
    shell_length = float(np.hypot(*shell))
    to_a = a2 - b2
    hinge_gap = float(np.hypot(*to_a))  # |A' - B|

    e2 = b2 + shell_length * np.array([0.0, 1.0])
    d2 = b2 + shell_length * to_a / hinge_gap if hinge_gap > 0 else b2.copy()

    angle_c = _angle_from_axis(shell)
    angle_d = _angle_from_axis(to_a) if hinge_gap > 0 else 0.0
    reason = ""
    if hinge_gap == 0:
        reason = "leg.a and leg.b coincide in the leg plane: the pillar has no lever"
    elif shell_length <= hinge_gap:
        reason = (
            f"shell |BC| = {shell_length:.4f} m must be longer than |A'B| = {hinge_gap:.4f} m, "
            "or the shell cannot pass the dead point"
        )
    elif not 0 < angle_c:
        reason = "the deployed shell BC must turn outward from the stowed direction BE"
    elif not 0 < angle_d < angle_c:
        reason = (
            "turning from stowed E to deployed C the shell must pass the dead point D "
            f"(BA' at {math.degrees(angle_d):.2f} deg must lie between BE at 0 and BC at "
            f"{math.degrees(angle_c):.2f} deg)"
        )

    def in3d(p2: np.ndarray) -> np.ndarray:
        return np.array([p2[0], p2[1], 0.0])

    l_max = float(np.linalg.norm(a3 - c3))
    l_min = float(np.linalg.norm(a3 - in3d(d2)))
    l_stow = float(np.linalg.norm(a3 - in3d(e2)))
    sl = cfg.sleeve
    sleeve_length = (l_max - sl.cap_length + 2 * sl.lock_length) / 3
    retracted_length = sleeve_length + sl.cap_length
    points = {
        "A": a3.tolist(),
        "B": b3.tolist(),
        "C": c3.tolist(),
        "D": in3d(d2).tolist(),
        "E": in3d(e2).tolist(),
    }
    return GeometryResult(
        alpha_deg=math.degrees(angle_d),
        l_max=l_max,
        l_min=l_min,
        l_stow=l_stow,
        sleeve_length=sleeve_length,
        retracted_length=retracted_length,
        margin=l_min - retracted_length,
        valid=not reason,
        reason=reason,
        shell_length=shell_length,
        deploy_angle_deg=math.degrees(angle_c),
        points=points,
    )
