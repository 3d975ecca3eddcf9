"""A landing's verdict against the requirements: which failure modes it breaks, and by how much.

A landing fails (docs/robust.md) when s_max > stroke_max (``stroke``), c_min < clearance_min
(``clearance``), a_max > accel_max (``acceleration``), it is not stable (``tipover``), or its run
cannot be trusted (``untrusted``: the simulation raised, e.g. diverged or an energy budget off;
a response is missing or not finite; or the landing's ``outcome`` is "unsettled"). A run that
cannot be trusted is a failure, never a success. One landing may break several modes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from ..config import Requirements

FAILURE_MODES = ("stroke", "clearance", "acceleration", "tipover", "untrusted")


@dataclass(frozen=True)
class Requirement:
    """A requirement on one landing response: ``response`` against ``requirements.<limit>``."""

    name: str
    response: str
    limit: str
    larger_is_worse: bool
    unit: str

    def limit_value(self, requirements: Requirements) -> float:
        return float(getattr(requirements, self.limit))

    def margin(self, value: float, requirements: Requirements) -> float:
        """How far ``value`` is on the safe side of the limit (negative: broken), in ``unit``."""
        limit = self.limit_value(requirements)
        return limit - value if self.larger_is_worse else value - limit


# The worst-case search and the worst landings are per requirement; "tilt" is the tip-over one.
REQUIREMENTS: dict[str, Requirement] = {r.name: r for r in (
    Requirement("stroke", "s_max", "stroke_max", True, "m"),
    Requirement("clearance", "c_min", "clearance_min", False, "m"),
    Requirement("acceleration", "a_max", "accel_max", True, "m/s^2"),
    Requirement("tilt", "tilt_max_deg", "tipping_limit_deg", True, "deg"),
)}
_MODE_OF = {"stroke": "stroke", "clearance": "clearance", "acceleration": "acceleration"}


def _finite(value: Any) -> bool:
    if value is None or isinstance(value, (bool, str)):
        return False
    return math.isfinite(float(value))


def trusted(record: Mapping[str, Any]) -> bool:
    """Whether a landing record (a run of :func:`rlv_mujoco.conditions.run_one` or a stored row)
    can be trusted: no error, every response finite, and not "unsettled"."""
    if record.get("error") is not None or record.get("status", "ok") != "ok":
        return False
    if record.get("outcome") == "unsettled":
        return False
    return all(_finite(record.get(r.response)) for r in REQUIREMENTS.values()) \
        and record.get("stable") is not None


def failure_modes(record: Mapping[str, Any], requirements: Requirements) -> tuple[str, ...]:
    """The failure modes (FAILURE_MODES order) a landing record breaks; () when it meets all."""
    if record.get("error") is not None or not all(_finite(record.get(r.response)) for r in REQUIREMENTS.values()):
        return ("untrusted",)  # no responses to judge
    broken = {mode for name, mode in _MODE_OF.items()
              if REQUIREMENTS[name].margin(float(record[REQUIREMENTS[name].response]), requirements) < 0}
    if not bool(record.get("stable")) or record.get("outcome") == "tipped":
        broken.add("tipover")
    if not trusted(record):
        broken.add("untrusted")
    return tuple(m for m in FAILURE_MODES if m in broken)
