"""Configuration: load a TOML file, apply ``--set`` overrides, validate, freeze.

The config is a tree of frozen dataclasses, one per TOML table. Every field is declared once,
with its type, unit, allowed range and meaning (docs/config.md is generated from these
declarations, and the checks read the same ranges); errors name the field (``damper.p0``) and
the reason in one line. ``Config.raw`` keeps the validated plain-dict form, so a config can be sent
to a worker process, hashed, or rebuilt with changes (:func:`with_overrides`, :func:`apply_design`).

The package's modules, in the order they build on each other: ``schema`` (the declarations),
``tables`` (the tables as docs/config.md lists them), ``design`` (where a design variable lives),
``validation`` (convert, check, cross-check), ``loading`` (TOML, overrides, designs). Every name is
importable from ``rlv_mujoco.config`` as it was when this was one module.
"""

from .schema import (
    CONDITION_DIMENSIONS, DISTRIBUTIONS, GROUND_KINDS, PHYSICS_MODELS, SECTIONS, Condition,
    ConditionSpace, Config, Contact, Damper, Dispersion, Ground, Leg, Marginal, Physics, Range,
    Requirements, Robust, Sleeve, Vehicle,
)
from .tables import (
    DROP_KEYS, TABLES, KeyDoc, TableDecl, key_doc,
)
from .design import (
    PROFILE_AREA_PREFIX, design_variable_path,
)
from .validation import (
    ANGLE_DIMENSIONS, check_design_space_used, check_touchdown, check_within_condition, footpad_reach_message,
    footpad_reach_problem,
)
from .loading import (
    apply_design, as_config, check_design_bounds, config_from_dict, design_vector, load_config,
    parse_overrides, with_overrides,
)

__all__ = [
    "Range", "Vehicle", "Leg", "Sleeve", "Damper", "Contact", "Requirements", "Condition",
    "CONDITION_DIMENSIONS", "ConditionSpace", "DISTRIBUTIONS", "Marginal", "Dispersion",
    "GROUND_KINDS", "Ground", "PHYSICS_MODELS", "Physics", "Robust", "Config", "SECTIONS", "KeyDoc",
    "key_doc", "DROP_KEYS", "TableDecl", "TABLES", "PROFILE_AREA_PREFIX", "design_variable_path",
    "ANGLE_DIMENSIONS", "check_design_space_used", "check_touchdown", "check_within_condition",
    "footpad_reach_message", "footpad_reach_problem", "parse_overrides", "load_config", "as_config",
    "config_from_dict", "with_overrides", "apply_design", "design_vector", "check_design_bounds",
]
