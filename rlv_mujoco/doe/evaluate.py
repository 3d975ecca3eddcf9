"""One DOE sample: the kinematics responses (analytic) and one landing per condition.

An evaluator is any picklable top-level function

    evaluator(raw_config: dict, design: dict[str, float], conditions: list[str]) -> list[dict]

returning one flat row per condition, in order, each with ``condition``, ``status`` ("ok" or
"failed"), ``error`` (the reason, or None), ``wall_time`` (seconds) and the responses. The
runners call it in worker processes; :func:`evaluate_sample` is the real one. An evaluator may
carry a ``prepare()`` attribute, called once in each local worker process as it starts (to
import what the evaluation needs before the first sample arrives).
"""

from __future__ import annotations

import time
from typing import Any, Mapping

from ..config import apply_design, config_from_dict
from ..errors import RlvError
from ..geometry import geometry
from ..landing import load_compiled_laws, simulate
from ..responses import per_leg_keys, response_keys

# Column order of the stored results (docs/method.md section 2; the JSON keys of `rlv geometry`). Keys an
# evaluator returns beyond these are stored too, after them.
GEOMETRY_COLUMNS = (
    "alpha_deg", "l_max", "l_min", "l_stow", "sleeve_length", "retracted_length", "margin",
    "geometry_valid", "geometry_reason",
)


def landing_columns() -> tuple[str, ...]:
    """The responses of the registry as it is now (rlv_mujoco.responses), their per-leg values,
    the run's times: the landing's columns of a new store."""
    return response_keys() + per_leg_keys() + ("sim_time", "cpu_time")


def response_columns() -> tuple[str, ...]:
    """Every result column of a new store, geometry then landing."""
    return GEOMETRY_COLUMNS + landing_columns()


# the registry's columns as imported (a new store reads the functions above)
LANDING_COLUMNS = landing_columns()
RESPONSE_COLUMNS = response_columns()
ROW_COLUMNS = ("condition", "status", "error", "wall_time")


def flatten_response(result: Mapping[str, Any], skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """A result dict as flat scalar columns: a list of dicts (``legs``) becomes ``f_max_0..``,
    ``s_max_0..``; a list of numbers ``key_0..``; nested dicts (``points``) are dropped."""
    out: dict[str, Any] = {}
    for key, value in result.items():
        if key in skip or isinstance(value, Mapping):
            continue
        if isinstance(value, (list, tuple)):
            for i, item in enumerate(value):
                if isinstance(item, Mapping):
                    for sub, subvalue in item.items():
                        if not isinstance(subvalue, (Mapping, list, tuple)):
                            out[f"{sub}_{i}"] = subvalue
                elif not isinstance(item, (list, tuple)):
                    out[f"{key}_{i}"] = item
            continue
        out[key] = value
    return out


def _geometry_columns(geo: Mapping[str, Any]) -> dict[str, Any]:
    flat = flatten_response(geo, skip=("points",))
    flat["geometry_valid"] = bool(flat.pop("valid", False))
    flat["geometry_reason"] = flat.pop("reason", "") or None
    return flat


def evaluate_sample(raw_config: dict, design: dict, conditions: list[str]) -> list[dict]:
    """Geometry and one landing per condition for ``design`` applied to the config ``raw_config``.

    A user error (a design out of physical range, an invalid topology, a diverged simulation:
    any :class:`RlvError`) becomes a failed row with its message; anything else is a bug and
    propagates.
    """
    start = time.perf_counter()
    try:
        cfg = apply_design(config_from_dict(raw_config), design)
        geo = geometry(cfg).to_dict()
    except RlvError as exc:
        return [_failed(name, f"design: {exc}", time.perf_counter() - start) for name in conditions]
    geo_columns = _geometry_columns(geo)
    if not geo["valid"]:
        message = f"invalid geometry: {geo.get('reason') or 'no reason given'}"
        return [
            {**_failed(name, message, time.perf_counter() - start), **geo_columns}
            for name in conditions
        ]
    rows = []
    for name in conditions:
        run_start = time.perf_counter()
        cpu_start = time.process_time()
        try:
            landing = simulate(cfg, name, record=False).to_dict()
        except RlvError as exc:
            rows.append({**_failed(name, str(exc), time.perf_counter() - run_start), **geo_columns})
            continue
        flat = flatten_response(landing)
        row = {"condition": name, "status": "ok", "error": None, **geo_columns, **flat}
        row["wall_time"] = float(landing.get("wall_time", time.perf_counter() - run_start))
        # CPU seconds of this process for the landing: with wall_time, shows CPU contention
        row["cpu_time"] = time.process_time() - cpu_start
        rows.append(row)
    return rows


def _prepare_simulation() -> None:
    """Load the compiled laws in a fresh worker, before its first landing."""
    load_compiled_laws()


evaluate_sample.prepare = _prepare_simulation


def _failed(condition: str, message: str, wall_time: float) -> dict:
    # one line, whatever the exception said
    message = " ".join(str(message).split()) or "failed"
    return {"condition": condition, "status": "failed", "error": message, "wall_time": wall_time}
