"""How a table shows a value: the display unit of the response registry, the same in every command.

JSON and CSV outputs are SI; the tables of the commands show each registered response
(:mod:`rlv_mujoco.responses`) as ``value * scale`` in its ``display_unit`` (a_max in m/s², f_max
in kN, s_max in mm, c_min in m, tilt in deg). A name the registry does not know is shown in SI.
"""

from __future__ import annotations

from typing import Any

from .responses import response

__all__ = ["unit", "number", "quantity"]

# the droptest's channels (acceleration, stroke_i, force_i) are the landing's responses over time
_CHANNELS = {"acceleration": "a_max", "stroke": "s_max", "force": "f_max"}


def _entry(name: str):
    key = name.rsplit(".", 1)[-1]  # cond1.s_max: s_max
    head = key.split("_")[0]
    if head in _CHANNELS:  # stroke_0: s_max
        key = _CHANNELS[head]
    try:
        return response(key)
    except KeyError:
        return None


def unit(name: str, si_unit: str = "") -> str:
    """The display unit of ``name`` (``cond1.s_max``: mm), else ``si_unit``."""
    entry = _entry(name)
    return si_unit if entry is None else entry.display_unit


def number(name: str, value: Any, digits: int = 4) -> str:
    """``value`` (SI) in the display unit of ``name``, ``digits`` significant digits, no unit."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    entry = _entry(name)
    scale = 1.0 if entry is None else entry.scale
    return f"{float(value) * scale:.{digits}g}"


def quantity(name: str, value: Any, si_unit: str = "", digits: int = 4) -> str:
    """``number`` followed by the display unit: ``160 mm``."""
    text = number(name, value, digits)
    shown_unit = unit(name, si_unit)
    return f"{text} {shown_unit}" if shown_unit and text not in ("-", "yes", "no") else text
