"""Loading: a TOML file or a plain dict, ``--set`` overrides, a design applied; each rebuilt
through the validation (rlv_mujoco.config.validation)."""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from pathlib import Path
from typing import Any, Mapping

from ..errors import ConfigError, path_problem, shown
from .design import _profile_point, design_variable_path
from .schema import Config
from .validation import _build, check_design_space_used, footpad_reach_problem

# --- loading ---------------------------------------------------------------------------------


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word: a string


def _set_path(tree: dict, dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    node = tree
    for i, part in enumerate(parts[:-1]):
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ConfigError(f"--set {dotted}: {'.'.join(parts[: i + 1])} is not a table")
        node = child
    node[parts[-1]] = value


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``["damper.p0=3.2e6", "leg.c=[4.1,-1.2,0]"]`` -> ``{"damper.p0": 3.2e6, ...}``."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"--set {item}: expected KEY=VALUE")
        key, value = item.split("=", 1)
        key = key.strip()
        if not key:
            raise ConfigError(f"--set {item}: empty key")
        out[key] = _parse_value(value.strip())
    return out


def load_config(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Config:
    """Read a TOML config, apply dotted overrides, validate. Raises ConfigError (a file that
    cannot be read, a field); a TypeError for a ``path`` that is no path or ``overrides`` that
    are no mapping (a programming error)."""
    if isinstance(path, bool) or not isinstance(path, (str, Path)) and not hasattr(path, "__fspath__"):
        raise TypeError(f"path: expected the path of a TOML config (str or Path), got {type(path).__name__}")
    overrides = _check_overrides(overrides)
    path = Path(path)
    problem = path_problem(path)
    if problem:
        raise ConfigError(f"{shown(path)}: cannot read the config file: {problem}")
    try:
        if not path.is_file():
            raise ConfigError(f"{shown(path)}: no such config file")
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file") from None
    except OSError as exc:
        raise ConfigError(f"{shown(path)}: cannot read the config file ({exc.strerror or exc})") from None
    # A height-map file is named relative to the config file; keep it absolute in raw so that
    # a worker rebuilding the config from raw finds it too.
    ground = raw.get("ground")
    if isinstance(ground, dict) and isinstance(ground.get("file"), str):
        if not Path(ground["file"]).is_absolute():
            ground["file"] = str((path.parent / ground["file"]).resolve())
    cfg = config_from_dict(raw, overrides)
    return dataclasses.replace(cfg, source=str(path))


def as_config(cfg: Any, where: str = "cfg") -> "Config":
    """``cfg`` if it is a Config; the config file it names if it is a path (str or Path), loaded;
    else a TypeError naming ``where``: what the API's functions take as their config."""
    if isinstance(cfg, Config):
        return cfg
    if isinstance(cfg, (str, Path)):
        return load_config(cfg)
    raise TypeError(f"{where}: expected a Config (load_config(path)) or the path of a TOML config, "
                    f"got {type(cfg).__name__}")


def _check_overrides(overrides: Any) -> Mapping[str, Any]:
    if overrides is None:
        return {}
    if not isinstance(overrides, Mapping):
        hint = (f" (for the text {overrides!r}: parse_overrides([{overrides!r}]), or "
                "{'damper.p0': 1.0})") if isinstance(overrides, str) else ""
        raise TypeError(f"overrides: expected a mapping of dotted keys to values, got "
                        f"{type(overrides).__name__}{hint}")
    for key in overrides:
        if not isinstance(key, str):
            raise TypeError(f"overrides: keys must be dotted names like 'damper.p0', got {key!r}")
    return overrides


def config_from_dict(raw: Mapping[str, Any], overrides: Mapping[str, Any] | None = None) -> Config:
    """Validate a config given as a tree of tables (what the TOML reads to), with dotted
    overrides applied. A TypeError if ``raw`` is no mapping or ``overrides`` none."""
    if not isinstance(raw, Mapping):
        raise TypeError(f"raw: expected a mapping of config tables, got {type(raw).__name__}")
    overrides = _check_overrides(overrides)
    tree = copy.deepcopy(dict(raw))
    for key, value in (overrides or {}).items():
        _set_path(tree, key, value)
    cfg = _build(tree)
    # The config's own design must land on its legs; a design applied on top of it
    # (apply_design: a DOE sample) is judged by its geometry instead and counted invalid there.
    problem = footpad_reach_problem(cfg.leg)
    if problem:
        raise ConfigError(problem)
    return cfg


def with_overrides(cfg: Config, overrides: Mapping[str, Any]) -> Config:
    """A new config: ``cfg`` with dotted overrides applied and validated again."""
    out = config_from_dict(cfg.raw, overrides)
    return dataclasses.replace(out, source=cfg.source)


def apply_design(cfg: Config, design: Mapping[str, float]) -> Config:
    """A new config with design variables (``a_x``, ``p0``, ...) set to the given values."""
    tree = copy.deepcopy(dict(cfg.raw))
    for name, value in design.items():
        section, key, index = design_variable_path(name)
        if index is None:
            tree.setdefault(section, {})[key] = float(value)
        elif isinstance(index, tuple):  # a profile point's area (the deep copy owns the lists)
            _profile_point(tree, name, index[0])[index[1]] = float(value)
        else:
            vec = list(tree[section][key])
            vec[index] = float(value)
            tree[section][key] = vec
    out = _build(tree)
    return dataclasses.replace(out, source=cfg.source)


def design_vector(cfg: Config, names: list[str] | None = None) -> dict[str, float]:
    """The current values of the design variables (default: those of ``[design_space]``)."""
    out = {}
    for name in names if names is not None else list(cfg.design_space):
        section, key, index = design_variable_path(name)
        if isinstance(index, tuple):
            out[name] = float(_profile_point(cfg.raw, name, index[0])[index[1]])
            continue
        value = cfg.raw[section][key]
        out[name] = float(value if index is None else value[index])
    return out


def check_design_bounds(cfg: Config) -> None:
    """A ConfigError if a bound of [design_space], set alone in ``cfg``, makes a config that
    fails a check across fields (a p0 below p_atm, a footpad inside the body): then a share of
    a DOE's samples would fail for a reason found only in its store; or if a variable does
    nothing to the landing (:func:`check_design_space_used`). Called before a DOE."""
    check_design_space_used(cfg)
    for name, bounds in cfg.design_space.items():
        for which, value in zip(("low", "high"), bounds):
            try:
                apply_design(cfg, {name: value})
            except ConfigError as exc:
                raise ConfigError(f"design_space.{name}: the {which} bound {value:g} makes an invalid "
                                  f"config ({exc})") from None
