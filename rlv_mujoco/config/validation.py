"""Validation: every value converted and checked against its declaration, the cross-checks
between tables; errors name the field and the reason in one line."""

from __future__ import annotations

import dataclasses
import math
from numbers import Integral, Real
from pathlib import Path
from typing import Any, Mapping

from ..errors import ConfigError
from ..tomlwriter import format_number
from .design import PROFILE_AREA_PREFIX, _profile_point, _section_field, design_variable_path
from .schema import (
    CONDITION_DIMENSIONS, DISTRIBUTIONS, SECTIONS, Condition, ConditionSpace, Config, Contact, Damper, Dispersion,
    Ground, Leg, Marginal, Physics, Range, Robust, Vehicle,
)
from .tables import _PAIRS, TABLES, _condition_keys_in_use, _field, _ground_keys_in_use

# --- validation ------------------------------------------------------------------------------


def _sequence(value: Any) -> list | None:
    """``value`` as a list if it is a sequence of items (a list, tuple, numpy array), else None."""
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or not hasattr(value, "__iter__"):
        return None
    return list(value)


def _plain(value: Any) -> Any:
    """Numbers as Python's int and float (numpy scalars unwrapped), sequences as lists, so that
    ``raw`` is plain JSON whatever the caller passed (and hashes as the TOML would)."""
    if isinstance(value, bool):  # a Real too: kept a boolean
        return value
    if isinstance(value, Integral):
        return int(value)
    if isinstance(value, Real):
        return float(value)
    items = _sequence(value)
    return [_plain(v) for v in items] if items is not None else value


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):  # numpy's bool is no Real
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{where}: must be finite, got {value}")
    return value


def _check(where: str, value: float, f: dataclasses.Field) -> None:
    """The field's declared range (the one docs/config.md shows)."""
    allowed: Range = f.metadata["range"]
    if value not in allowed:
        unit = f" {f.metadata['unit']}" if f.metadata["unit"] else ""
        raise ConfigError(f"{where}: {allowed.describe()}{unit}, got {format_number(value)}")


def _convert(where: str, value: Any, f: dataclasses.Field) -> Any:
    annotation = str(f.type)
    if annotation in ("str", "str | None"):
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        choices = f.metadata["choices"]
        if choices and value not in choices:
            raise ConfigError(f"{where}: expected one of {', '.join(choices)}, got {value!r}")
        return value
    if annotation == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if annotation == "int":
        if isinstance(value, bool) or not isinstance(value, Integral):
            raise ConfigError(f"{where}: expected a whole number, got {value!r}")
        _check(where, int(value), f)
        return int(value)
    if annotation in ("float", "float | None"):  # TOML has no null: a given value is a number
        number = _number(where, value)
        _check(where, number, f)
        return number
    if annotation.startswith(_PAIRS):
        return _points(where, value, f)
    if annotation.startswith("tuple"):
        items = _sequence(value)  # a list in TOML; a tuple or an array from Python
        if items is None:
            raise ConfigError(f"{where}: expected a list of numbers, got {value!r}")
        value = items
        length = annotation.count("float") if "..." not in annotation else None
        if length is not None and len(value) != length:
            raise ConfigError(f"{where}: expected {length} numbers, got {len(value)}")
        numbers = tuple(_number(f"{where}[{i}]", v) for i, v in enumerate(value))
        for i, number in enumerate(numbers):
            _check(f"{where}[{i}]", number, f)
        return numbers
    raise TypeError(f"unhandled field type {annotation}")  # a bug in the declarations, not user input


def _points(where: str, value: Any, f: dataclasses.Field) -> tuple[tuple[float, float], ...]:
    """A list of at least two [x, y] points, x (from 0) strictly increasing, y in the field's range
    (the metering pin's [stroke, area] points; the stroke's upper limit is a cross-check)."""
    items = _sequence(value)  # a list in TOML; a tuple or an array from Python
    if items is None or len(items) < 2:
        raise ConfigError(f"{where}: expected a list of at least two [stroke, area] points, got {value!r}")
    points = []
    for i, item in enumerate(items):
        point = _sequence(item)
        if point is None or len(point) != 2:
            raise ConfigError(f"{where}[{i}]: expected [stroke, area], got {item!r}")
        x, y = (_number(f"{where}[{i}][{j}]", v) for j, v in enumerate(point))
        if x < 0.0:
            raise ConfigError(f"{where}[{i}][0]: a stroke must be >= 0 m, got {format_number(x)}")
        if points and not x > points[-1][0]:
            raise ConfigError(f"{where}[{i}][0]: strokes must be strictly increasing, got "
                              f"{format_number(x)} after {format_number(points[-1][0])}")
        if y not in f.metadata["range"]:  # the range is the area's ("m, m^2" is the pair's unit)
            raise ConfigError(f"{where}[{i}][1]: {f.metadata['range'].describe()} m^2, got {format_number(y)}")
        points.append((x, y))
    return tuple(points)


def _section(name: str, cls: type, table: Any, *, partial_ok: bool = False) -> Any:
    if not isinstance(table, dict):
        raise ConfigError(f"{name}: expected a table, got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in table:
        if key not in fields:
            raise ConfigError(f"{name}.{key}: unknown key (known: {', '.join(fields)})")
    values = {}
    for key, f in fields.items():
        if key not in table:
            if f.default is dataclasses.MISSING:
                raise ConfigError(f"{name}.{key}: missing")
            continue
        values[key] = _convert(f"{name}.{key}", table[key], f)
        table[key] = _plain(table[key])
    return cls(**values)


def check_touchdown(where: str, table: Any) -> Condition:
    """A touchdown condition's table checked as a config's ``[conditions.*]`` table is (the same
    errors, named ``where``), without building the config around it: what a batch of landings of
    an already valid config needs to check of each of its conditions."""
    cond = _section(where, Condition, dict(table) if isinstance(table, dict) else table)
    if cond.pad_heights is not None or "v_vertical" not in table:
        raise ConfigError(f"{where}: a touchdown needs v_vertical and no pad_heights")
    return cond


def _build(tree: dict) -> Config:
    if not isinstance(tree, dict):
        raise ConfigError("config: expected a TOML table")
    known = {table.top for table in TABLES}
    for key in tree:
        if key not in known:
            raise ConfigError(f"{key}: unknown table (known: {', '.join(sorted(known))})")
    sections = {}
    for name, cls in SECTIONS.items():
        if name not in tree:
            raise ConfigError(f"{name}: missing table")
        sections[name] = _section(name, cls, tree[name])

    conditions_table = tree.get("conditions", {})
    if not isinstance(conditions_table, dict):
        raise ConfigError("conditions: expected a table of named conditions")
    conditions = {}
    for cname, ctable in conditions_table.items():
        where = f"conditions.{cname}"
        cond = _section(where, Condition, ctable)
        if cond.pad_heights is None and "v_vertical" not in ctable:
            raise ConfigError(f"{where}: needs v_vertical (a touchdown) or pad_heights (a drop)")
        if cond.pad_heights is not None:
            extra = [k for k in ctable if k not in _condition_keys_in_use(ctable)]
            if extra:
                raise ConfigError(f"{where}.{extra[0]}: a drop condition takes only pad_heights")
            if len(cond.pad_heights) != sections["vehicle"].legs:
                raise ConfigError(
                    f"{where}.pad_heights: expected {sections['vehicle'].legs} heights, "
                    f"got {len(cond.pad_heights)}"
                )
        conditions[cname] = cond

    _cross_checks(sections)
    design_space = _design_space(tree)
    condition_space = _condition_space(tree["condition_space"]) if "condition_space" in tree else None
    ground = _ground(tree["ground"]) if "ground" in tree else Ground()
    dispersion = _dispersion(tree["dispersion"]) if "dispersion" in tree else None
    if dispersion is not None and condition_space is not None:
        _check_dispersion_in_space(dispersion, condition_space)
    physics = _section("physics", Physics, tree["physics"]) if "physics" in tree else Physics()
    robust = _section("robust", Robust, tree["robust"]) if "robust" in tree else Robust()
    raw = {k: v for k, v in tree.items()}
    return Config(
        conditions=conditions,
        design_space=design_space,
        raw=raw,
        condition_space=condition_space,
        ground=ground,
        dispersion=dispersion,
        physics=physics,
        robust=robust,
        **sections,
    )


#: Condition dimensions that are angles: any value is one of the box's by the legs' symmetry
#: (a dispersion's heading over [0, 360) against a box of [0, 45]).
ANGLE_DIMENSIONS = ("heading_deg", "slope_heading_deg", "pitch_heading_deg")


def _check_dispersion_in_space(dispersion: Dispersion, space: ConditionSpace) -> None:
    """A [dispersion] whose support lies wholly outside [condition_space] in a dimension draws
    only touchdowns the envelope (the DOE's conditions, the worst-case search) never holds: a
    unit slip (a speed in km/h, a friction in percent) rather than a design choice."""
    for name in CONDITION_DIMENSIONS:
        if name in ANGLE_DIMENSIONS:
            continue
        low, high = dispersion.marginals[name].support
        box_low, box_high = space.bounds[name]
        if high < box_low or low > box_high:
            raise ConfigError(
                f"dispersion.{name}: its support [{low:g}, {high:g}] lies wholly outside condition_space.{name} "
                f"[{box_low:g}, {box_high:g}]: no dispersed touchdown would be one of the envelope's")


def check_design_space_used(cfg: Config) -> None:
    """Refuse a design variable the landing does not use (a DOE would waste a dimension on it):
    orifice_comp with a metering pin (damper.orifice_profile) in its place."""
    if cfg.damper.orifice_profile is None:
        return
    for name in cfg.design_space:
        if design_variable_path(name)[:2] == ("damper", "orifice_comp"):
            raise ConfigError(f"design_space.{name}: unused with damper.orifice_profile (vary the "
                              f"profile's areas, {PROFILE_AREA_PREFIX}0 ...)")


def check_within_condition(where: str, name: str, low: float, high: float) -> None:
    """Bounds [low, high] of a condition dimension (a sweep's, a dispersion's support) must lie in
    the range a condition accepts for it."""
    for i, bound in enumerate((low, high)):
        _check(f"{where}[{i}]", bound, _field(Condition, name))


def _marginal(name: str, spec: Any) -> Marginal:
    where = f"dispersion.{name}"
    if not isinstance(spec, dict):
        raise ConfigError(f"{where}: expected an inline table like {{ dist = \"uniform\", low = 0, high = 1 }}")
    dist = spec.get("dist")
    if dist not in DISTRIBUTIONS:
        raise ConfigError(f"{where}.dist: expected one of {', '.join(DISTRIBUTIONS)}, got {dist!r}")
    wanted = DISTRIBUTIONS[dist]
    for key in spec:
        if key != "dist" and key not in wanted:
            raise ConfigError(f"{where}.{key}: not a parameter of {dist} (it takes {', '.join(wanted)})")
    for key in wanted:
        if key not in spec:
            raise ConfigError(f"{where}.{key}: missing ({dist} takes {', '.join(wanted)})")
    params = {key: _number(f"{where}.{key}", spec[key]) for key in wanted}
    for key in ("sd", "scale"):
        if key in params and not params[key] > 0:
            raise ConfigError(f"{where}.{key}: must be > 0, got {format_number(params[key])}")
    if "low" in params and not params["low"] < params["high"]:
        raise ConfigError(f"{where}: low must be < high, got [{params['low']:g}, {params['high']:g}]")
    if dist == "rayleigh" and not params["high"] > 0:
        raise ConfigError(f"{where}.high: must be > 0, got {format_number(params['high'])}")
    marginal = Marginal(dist=dist, params=params)
    check_within_condition(f"{where} support", name, *marginal.support)
    return marginal


def _dispersion(table: Any) -> Dispersion:
    if not isinstance(table, dict):
        raise ConfigError(f"dispersion: expected a table of distributions, got {table!r}")
    for key in table:
        if key not in CONDITION_DIMENSIONS:
            raise ConfigError(
                f"dispersion.{key}: not a condition dimension (known: {', '.join(CONDITION_DIMENSIONS)})")
    return Dispersion(marginals={
        name: _marginal(name, table[name]) if name in table
        else Marginal("fixed", {"value": float(_field(Condition, name).default)})
        for name in CONDITION_DIMENSIONS
    })


def _design_space(tree: dict) -> dict[str, tuple[float, float]]:
    """The [design_space] bounds: each a design variable (:func:`design_variable_path`), named
    once, with bounds that its field accepts (a p0 below zero would fail every sample). The
    checks across fields come when a DOE starts (:func:`check_design_bounds`): a config may
    change the vehicle for one landing without fitting its design space to it."""
    table = tree.get("design_space", {})
    if not isinstance(table, dict):
        raise ConfigError("design_space: expected a table of [low, high] bounds")
    design_space, seen = {}, {}
    for vname, bounds in table.items():
        where = f"design_space.{vname}"
        if isinstance(bounds, dict):  # design_space.damper.p0 = [...] read as a table
            raise ConfigError(f'{where}: expected [low, high], got a table (write a dotted name in '
                              f'quotes: "{vname}.{next(iter(bounds), "FIELD")}" = [low, high])')
        path = design_variable_path(vname)
        if path in seen:
            raise ConfigError(f"{where}: the same variable as design_space.{seen[path]}")
        seen[path] = vname
        pair = _sequence(bounds)
        if pair is None or len(pair) != 2:
            raise ConfigError(f"{where}: expected [low, high], got {bounds!r}")
        lo, hi = (_number(f"{where}[{i}]", b) for i, b in enumerate(pair))
        if not lo < hi:
            raise ConfigError(f"{where}: low must be < high, got [{lo:g}, {hi:g}]")
        section, key, index = path
        if index is None:
            for which, value in (("low", lo), ("high", hi)):
                try:
                    _convert(f"{section}.{key}", value, _section_field(section, key))
                except ConfigError as exc:
                    raise ConfigError(f"{where}: the {which} bound is out of range ({exc})") from None
        elif isinstance(index, tuple):  # a pin's area: a point the profile has, each bound an area
            _profile_point(tree, vname, index[0])
            areas = _section_field(section, key).metadata["range"]
            for which, value in (("low", lo), ("high", hi)):
                if value not in areas:
                    raise ConfigError(f"{where}: the {which} bound is out of range (an orifice area "
                                      f"{areas.describe()} m^2, got {value:g})")
        design_space[vname] = (lo, hi)
        table[vname] = _plain(pair)
    return design_space


def _condition_space(table: Any) -> ConditionSpace:
    if not isinstance(table, dict):
        raise ConfigError(f"condition_space: expected a table of [low, high] bounds, got {table!r}")
    known = CONDITION_DIMENSIONS + ("duration",)
    for key in table:
        if key not in known:
            raise ConfigError(f"condition_space.{key}: unknown key (known: {', '.join(known)})")
    if "v_vertical" not in table:
        raise ConfigError("condition_space.v_vertical: missing")
    defaults = {name: _field(Condition, name).default for name in CONDITION_DIMENSIONS}
    bounds = {}
    for name in CONDITION_DIMENSIONS:
        where = f"condition_space.{name}"
        if name not in table:
            bounds[name] = (defaults[name], defaults[name])
            continue
        value = table[name]
        if not isinstance(value, list) or len(value) != 2:
            raise ConfigError(f"{where}: expected [low, high], got {value!r}")
        lo, hi = (_number(f"{where}[{i}]", v) for i, v in enumerate(value))
        if not lo <= hi:
            raise ConfigError(f"{where}: low must be <= high, got [{lo:g}, {hi:g}]")
        check_within_condition(where, name, lo, hi)
        bounds[name] = (lo, hi)
    duration = _field(ConditionSpace, "duration").default
    if "duration" in table:
        duration = _convert("condition_space.duration", table["duration"], _field(Condition, "duration"))
    return ConditionSpace(bounds=bounds, duration=duration)


def _ground(table: Any) -> Ground:
    ground = _section("ground", Ground, table)  # types, ranges, choices, unknown keys
    unused = [k for k in table if k not in _ground_keys_in_use(table)]
    if unused and ground.kind == "plane":
        raise ConfigError(f"ground.{unused[0]}: only a height field (kind = \"hfield\") takes it")
    if unused:
        raise ConfigError(f"ground.{unused[0]}: not used with ground.file (a height map is given)")
    if ground.kind == "plane":
        return ground
    if ground.file is not None and not (ground.file and Path(ground.file).is_file()):
        raise ConfigError(f"ground.file: no such file {ground.file!r}")
    if ground.file is None:
        cells = [2.0 * half / ground.resolution for half in ground.size]
        if min(cells) < 2:
            raise ConfigError(f"ground.resolution: must be at most half of ground.size, got {ground.resolution:g}")
        if cells[0] * cells[1] > 4e6:
            raise ConfigError(
                f"ground.resolution: {ground.resolution:g} m makes over 4 million cells on "
                f"{2 * ground.size[0]:g} x {2 * ground.size[1]:g} m; use a coarser grid"
            )
    return ground


def _cross_checks(s: dict) -> None:
    v: Vehicle = s["vehicle"]
    d: Damper = s["damper"]
    c: Contact = s["contact"]
    leg: Leg = s["leg"]
    if d.p0 <= d.p_atm:
        raise ConfigError(f"damper.p0: must exceed damper.p_atm ({d.p_atm:g} Pa), got {d.p0:g}")
    # The reference damper has v0 == air_area * stroke_limit exactly: the air volume reaches zero
    # just as the piston bottoms. That is the limit of what is physical, so equality (to rounding)
    # is accepted and anything smaller is not.
    if d.v0 < d.air_area * d.stroke_limit * (1 - 1e-9):
        raise ConfigError(
            f"damper.v0: must be at least air_area * stroke_limit ({d.air_area * d.stroke_limit:g} m^3)"
            f" or the air volume vanishes before the piston bottoms, got {d.v0:g}"
        )
    if c.v_static >= c.v_dynamic:
        raise ConfigError(
            f"contact.v_static: must be < contact.v_dynamic ({c.v_dynamic:g}), got {c.v_static:g}"
        )
    if c.mu_dynamic > c.mu_static:
        raise ConfigError(
            f"contact.mu_dynamic: must not exceed contact.mu_static ({c.mu_static:g}), got {c.mu_dynamic:g}"
        )
    if leg.b[2] != 0 or leg.c[2] != 0:
        raise ConfigError("leg.b, leg.c: must lie in the leg plane (z = 0)")
    if leg.b[0] > v.radius + 1e-9 or leg.a[0] > v.radius + 1e-9:
        raise ConfigError(
            f"leg.a, leg.b: hinges on the body must lie within the body radius {v.radius:g} m"
        )
    if v.legs * leg.lower_mass >= v.mass:
        raise ConfigError(
            f"leg.lower_mass: the {v.legs} lower legs together ({v.legs} x {leg.lower_mass:g} kg) must weigh less "
            f"than the body they carry (vehicle.mass {v.mass:g} kg), got {leg.lower_mass:g}")
    if leg.c[0] <= v.radius:
        raise ConfigError(f"leg.c[0]: the footpad must lie outside the body radius {v.radius:g} m")
    if d.orifice_profile is not None and d.orifice_profile[-1][0] > d.stroke_limit:
        last = len(d.orifice_profile) - 1
        raise ConfigError(f"damper.orifice_profile[{last}][0]: a stroke past damper.stroke_limit "
                          f"({d.stroke_limit:g} m), got {format_number(d.orifice_profile[-1][0])}")


def footpad_reach_message(lowest: float) -> str:
    """The one-line reason for a deployed footpad whose lowest point (c_y - pad_radius, paper
    frame) is not below the vehicle bottom y = 0: the body would land before its legs."""
    return (
        f"leg.c[1]: the deployed footpad must reach below the vehicle bottom (y = 0): its lowest "
        f"point c_y - pad_radius = {lowest:.4g} m"
    )


def footpad_reach_problem(leg: Leg) -> str:
    """Why the deployed footpads do not reach below the vehicle bottom ("" when they do)."""
    lowest = leg.c[1] - leg.pad_radius
    return "" if lowest < 0.0 else footpad_reach_message(lowest)
