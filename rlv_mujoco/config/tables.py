"""The tables of a config as docs/config.md lists them (rlv_mujoco.configdoc writes the page),
from the declarations in rlv_mujoco.config.schema."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping

from .schema import (
    CONDITION_DIMENSIONS, DISTRIBUTIONS, Condition, ConditionSpace, Contact, Damper, Ground, Leg, Physics,
    Requirements, Robust, Sleeve, Vehicle,
)

# --- the tables, as docs/config.md lists them ------------------------------------------------


@dataclass(frozen=True)
class KeyDoc:
    """One key of a table as the config reference lists it."""

    name: str
    value: str     # what a value looks like: "number", "3 numbers", "[low, high]", "string"
    unit: str
    default: Any   # dataclasses.MISSING when the key is required
    allowed: str
    doc: str


_PAIRS = "tuple[tuple[float, float]"  # the annotation of a list of [x, y] points (orifice_profile)


def _value_kind(f: dataclasses.Field) -> str:
    annotation = str(f.type)
    kinds = {"float": "number", "float | None": "number", "int": "whole number", "str": "string",
             "str | None": "string", "bool": "true or false"}
    if annotation in kinds:
        return kinds[annotation]
    if annotation.startswith(_PAIRS):
        return "list of [stroke, area] pairs"
    if annotation.startswith("tuple") and "..." in annotation:
        return "list of numbers"
    if annotation.startswith("tuple"):
        return f"{annotation.count('float')} numbers"
    raise TypeError(f"unhandled field type {annotation}")


def _allowed(f: dataclasses.Field) -> str:
    if f.metadata["choices"]:
        return "one of " + ", ".join(f'"{choice}"' for choice in f.metadata["choices"])
    text = str(f.metadata["range"])
    if "pairs" in _value_kind(f):
        return f"strokes [0, stroke_limit], increasing; areas each {text}"
    if _value_kind(f) in ("string", "true or false"):
        return "any" if text == "any" else text
    return f"each {text}" if "numbers" in _value_kind(f) and text != "any" else text


def key_doc(f: dataclasses.Field, **changes: Any) -> KeyDoc:
    """A field's entry in the reference (``changes`` override parts of it)."""
    values = {"name": f.name, "value": _value_kind(f), "unit": f.metadata["unit"], "default": f.default,
              "allowed": _allowed(f), "doc": f.metadata["doc"]}
    values.update(changes)
    return KeyDoc(**values)


def _field(cls: type, name: str) -> dataclasses.Field:
    return {f.name: f for f in dataclasses.fields(cls)}[name]


def _condition_space_keys() -> list[KeyDoc]:
    defaults = {name: _field(Condition, name).default for name in CONDITION_DIMENSIONS}
    keys = [
        key_doc(_field(Condition, name), value="[low, high]",
                default=dataclasses.MISSING if name == "v_vertical" else [defaults[name]] * 2,
                allowed=f"both {_allowed(_field(Condition, name))}, low <= high",
                doc=f"Bounds of the condition's {name} (low == high fixes it).")
        for name in CONDITION_DIMENSIONS
    ]
    keys.append(key_doc(_field(Condition, "duration"), default=_field(ConditionSpace, "duration").default,
                        doc="Simulated time of each landing of the sweep."))
    return keys


DROP_KEYS = ("pad_heights", "duration", "description")  # all that a drop condition takes


def _condition_keys_in_use(values: Mapping[str, Any]) -> set[str]:
    names = {f.name for f in dataclasses.fields(Condition)}
    return set(DROP_KEYS) if "pad_heights" in values else names - {"pad_heights"}


def _ground_keys_in_use(values: Mapping[str, Any]) -> set[str]:
    if values.get("kind", _field(Ground, "kind").default) == "plane":
        return {"kind"}
    generated = {"amplitude", "wavelength", "seed", "resolution"}
    names = {f.name for f in dataclasses.fields(Ground)}
    return names - generated if "file" in values else names - {"file"}


def _dispersion_keys() -> list[KeyDoc]:
    forms = "; ".join(f'{{ dist = "{name}", {", ".join(f"{p} = ..." for p in params)} }}'
                      for name, params in DISTRIBUTIONS.items())
    return [
        key_doc(_field(Condition, name), value="inline table", default=None,
                allowed=f"support {_allowed(_field(Condition, name))}",
                doc=f"Distribution of the touchdown's {name}: {forms}. Normal truncated to [low, high], "
                    "Rayleigh (the magnitude of a 2-D normal of sd scale per axis) to [0, high]; sd, scale > 0, "
                    "low < high. Left out: fixed at the condition default (0; friction_scale 1).")
        for name in CONDITION_DIMENSIONS
    ]


def _design_space_keys() -> list[KeyDoc]:
    return [KeyDoc(
        name="NAME", value="[low, high]", unit="of the variable", default=None,
        allowed="low < high, both in the field's range",
        doc="Bounds of one design variable. NAME is a hard-point coordinate a_x, a_y, a_z, b_x, b_y, c_x, c_y "
            "(leg.a[0] ...), a number field of a section by its name (p0, orifice_comp, lower_mass, ...) or "
            "written section.field (\"damper.p0\", in quotes), or orifice_area_k: the area A_k of "
            "damper.orifice_profile's point k, counted from 0 (its stroke S_k stays fixed); each named once. A DOE "
            "also checks that each bound, set alone, passes the checks across fields (a p0 below p_atm would fail "
            "samples).",
    )]


@dataclass(frozen=True)
class TableDecl:
    """A table of the config: the dataclass whose fields are its keys, or a function listing the keys
    of a table parsed by hand. ``_build`` accepts exactly the tables declared in :data:`TABLES`."""

    name: str             # the TOML header: "damper", "conditions.NAME"
    doc: str
    required: bool = False
    fields: type | None = None
    keys: Any = None      # () -> list[KeyDoc], for a table parsed by hand
    in_use: Any = None    # (values) -> the keys that apply to a table with these values (default: all)
    absent_is_default: bool = False  # a config without the table runs with its defaults (the ground)

    def key_docs(self) -> list[KeyDoc]:
        if self.fields is not None:
            return [key_doc(f) for f in dataclasses.fields(self.fields)]
        return self.keys()

    def keys_in_use(self, values: Mapping[str, Any]) -> set[str]:
        names = {key.name for key in self.key_docs()}
        return names if self.in_use is None else set(self.in_use(values)) & names

    @property
    def top(self) -> str:
        return self.name.split(".")[0]

    @property
    def named(self) -> bool:
        """A table of named tables, ``[conditions.NAME]``: the keys are those of each one."""
        return self.name.endswith(".NAME")


TABLES: tuple[TableDecl, ...] = (
    TableDecl("vehicle", "The upper mass: one rigid body, free in 6 degrees of freedom.", True, Vehicle),
    TableDecl("leg", "Hard points of leg 0 in the paper frame (x radial out, y up the axis, z tangential, origin "
              "at the centre of the vehicle bottom) and the lower mass. The other legs are leg 0 turned about "
              "the axis.", True, Leg),
    TableDecl("sleeve", "The three telescopic sleeves of the pillar (their lengths follow from L_max).", True, Sleeve),
    TableDecl("damper", "The oleo-pneumatic damper in each pillar: air spring, orifice, seal, stops.", True, Damper),
    TableDecl("contact", "The footpad-ground contact: IMPACT normal force and three-band friction.", True, Contact),
    TableDecl("requirements", "What a design must meet (kinematics and every landing).", True, Requirements),
    TableDecl("conditions.NAME", "Named landing conditions (`rlv simulate -c NAME`): a touchdown needs v_vertical; "
              "a drop test gives pad_heights instead.", False, Condition, in_use=_condition_keys_in_use),
    TableDecl("condition_space", "The touchdown envelope that `rlv conditions` sweeps: [low, high] bounds of each "
              "condition dimension.", False, keys=_condition_space_keys),
    TableDecl("dispersion", "How often each touchdown happens (`rlv montecarlo`, docs/robust.md): one "
              "distribution per condition dimension, drawn by its inverse CDF.", False, keys=_dispersion_keys),
    TableDecl("design_space", "Bounds of the design variables of the DOE and the optimisation.", False,
              keys=_design_space_keys),
    TableDecl("ground", "The ground: a plane (default; sloped by each condition) or a height field. A plane takes "
              "no other key.", False, Ground, in_use=_ground_keys_in_use, absent_is_default=True),
    TableDecl("physics", "Which physics lands the vehicle: the paper's laws as callbacks (default) or MuJoCo's own "
              "mechanisms (the native model, docs/native.md).", False, Physics, absent_is_default=True),
    TableDecl("robust", "What the robust stage holds beside [requirements]: the paper's trade-off (docs/robust.md).",
              False, Robust, absent_is_default=True),
)
