"""Design variables: where each name of [design_space] lives in the config (``a_x``, ``p0``,
``orifice_area_2``)."""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

from ..errors import ConfigError
from .schema import SECTIONS

# --- design variables ------------------------------------------------------------------------

_HARD_POINT_AXES = {"x": 0, "y": 1, "z": 2}


# Hard-point coordinates that cannot vary: b and c lie in the leg plane (z = 0).
_FIXED_COORDINATES = ("b_z", "c_z")
PROFILE_AREA_PREFIX = "orifice_area_"  # orifice_area_k: the area of damper.orifice_profile's point k


def _section_field(section: str, key: str) -> dataclasses.Field | None:
    cls = SECTIONS.get(section)
    return next((f for f in dataclasses.fields(cls) if f.name == key), None) if cls else None


def design_variable_path(name: str) -> tuple[str, str, int | tuple[int, int] | None]:
    """Where a design variable lives: ``a_x`` -> (leg, a, 0); ``p0`` -> (damper, p0, None);
    ``orifice_area_2`` -> (damper, orifice_profile, (2, 1)): point 2's area.

    Hard-point coordinates are ``{a,b,c}_{x,y,z}`` (except b_z and c_z, fixed in the leg plane);
    a profile area is ``orifice_area_k``; any other name is a numeric scalar field of one of the
    sections (``p0``, ``orifice_comp``, ``lower_mass``...) or a dotted ``section.field``.
    Anything else is a ConfigError.
    """
    where = f"design_space.{name}"
    if name in _FIXED_COORDINATES:
        raise ConfigError(f"{where}: b and c lie in the leg plane (z = 0), so {name} cannot vary")
    if len(name) == 3 and name[0] in "abc" and name[1] == "_" and name[2] in _HARD_POINT_AXES:
        return "leg", name[0], _HARD_POINT_AXES[name[2]]
    point = name[len(PROFILE_AREA_PREFIX):]
    if name.startswith(PROFILE_AREA_PREFIX) and point.isdigit() and str(int(point)) == point:
        return "damper", "orifice_profile", (int(point), 1)
    if "." in name:
        section, key = name.split(".", 1)
        if section not in SECTIONS:
            raise ConfigError(f"{where}: no section {section!r} (design variables are in: {', '.join(SECTIONS)})")
    else:
        section = next((sec for sec, cls in SECTIONS.items()
                        if name in {f.name for f in dataclasses.fields(cls)}), None)
        if section is None:
            raise ConfigError(f"{where}: not a design variable (use a_x..c_y, orifice_area_k or a field name like p0)")
        key = name
    f = _section_field(section, key)
    if f is None:
        known = ", ".join(g.name for g in dataclasses.fields(SECTIONS[section]) if str(g.type) == "float")
        raise ConfigError(f"{where}: {section} has no field {key!r} (its numbers: {known})")
    if str(f.type) != "float":
        what = "a whole number" if str(f.type) == "int" else "not one number"
        hint = f" (vary one coordinate: {key}_x, {key}_y...)" if section == "leg" and key in "abc" else ""
        raise ConfigError(f"{where}: {section}.{key} is {what}, not a design variable{hint}")
    return section, key, None


def _profile_point(tree: Mapping[str, Any], name: str, point: int) -> list:
    """The [stroke, area] list of the profile point a design variable names; ConfigError if the
    config has no such point."""
    profile = tree.get("damper", {}).get("orifice_profile")
    if not isinstance(profile, list):
        raise ConfigError(f"design_space.{name}: needs damper.orifice_profile (the metering pin it varies)")
    if point >= len(profile) or not isinstance(profile[point], list):
        raise ConfigError(f"design_space.{name}: damper.orifice_profile has {len(profile)} points "
                          f"({PROFILE_AREA_PREFIX}0 .. {PROFILE_AREA_PREFIX}{len(profile) - 1})")
    return profile[point]

