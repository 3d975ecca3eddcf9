"""Main-effect sensitivity by levels (the paper's Fig. 8; docs/method.md section 3).

Each factor's range is split into L equal levels (default 5); the main effect of the factor on
a response is the range (max - min) of the mean response over the samples in each level. With
a Latin hypercube every level of every factor holds the same number of samples, so the means
are balanced over the other factors.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import RlvError, damaged_file, whole_number
from ..numeric import finite_or_none
from .store import DATABASE_NAME, DoeStore

DEFAULT_GEOMETRY_RESPONSES = ("alpha_deg", "l_max", "margin")
DEFAULT_LANDING_RESPONSES = ("a_max", "f_max", "s_max", "c_min")


def level_means(
    x: np.ndarray, y: np.ndarray, bounds: Sequence[tuple[float, float]], levels: int = 5
) -> np.ndarray:
    """Mean of ``y`` (n,) per level of each column of ``x`` (n, d): an array (d, levels).

    Level k of factor j holds the samples with x[:, j] in the k-th of ``levels`` equal parts of
    ``bounds[j]``. Samples whose y is NaN (failed runs) are left out; an empty level is NaN.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.ndim != 2 or y.shape != (x.shape[0],):
        raise RlvError(f"main effects: x must be (n, d) and y (n,), got {x.shape} and {y.shape}")
    whole_number("levels", levels, 2)
    bounds = np.asarray(bounds, dtype=float).reshape(-1, 2)
    if len(bounds) != x.shape[1]:
        raise RlvError(f"main effects: {x.shape[1]} factors but {len(bounds)} bounds")
    keep = np.isfinite(y)
    x, y = x[keep], y[keep]
    unit = (x - bounds[:, 0]) / (bounds[:, 1] - bounds[:, 0])
    index = np.clip(np.floor(unit * levels).astype(int), 0, levels - 1)  # high bound in the top level
    means = np.full((x.shape[1], levels), np.nan)
    for j in range(x.shape[1]):
        sums = np.bincount(index[:, j], weights=y, minlength=levels)
        counts = np.bincount(index[:, j], minlength=levels)
        with np.errstate(invalid="ignore", divide="ignore"):
            means[j] = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    return means


def main_effects(
    x: np.ndarray,
    responses: Mapping[str, np.ndarray],
    factors: Sequence[str],
    bounds: Sequence[tuple[float, float]],
    levels: int = 5,
) -> list[dict[str, Any]]:
    """The main-effect table: one dict per (response, factor) with ``effect`` (range of the level
    means), ``share`` (effect / sum of the effects on that response), ``rank`` (1 = strongest on
    that response), ``level_means`` and ``level_centres`` (physical units). ``x`` is (n, d) in
    the order of ``factors``; each response an (n,) array, NaN for a failed sample. Undefined
    numbers (an empty level) are None, so that the table stays JSON."""
    factors = list(factors)
    bounds_arr = np.asarray(bounds, dtype=float).reshape(-1, 2)
    edges = np.linspace(0.0, 1.0, levels + 1)
    centres_unit = (edges[:-1] + edges[1:]) / 2
    table = []
    for response, y in responses.items():
        means = level_means(x, y, bounds_arr, levels)
        effects = np.array([
            np.nanmax(m) - np.nanmin(m) if np.isfinite(m).any() else np.nan for m in means
        ])
        total = np.nansum(effects)
        order = np.argsort(-np.nan_to_num(effects, nan=-np.inf), kind="stable")
        ranks = np.empty(len(factors), dtype=int)
        ranks[order] = np.arange(1, len(factors) + 1)
        for j, factor in enumerate(factors):
            lo, hi = bounds_arr[j]
            table.append({
                "response": response,
                "factor": factor,
                "effect": finite_or_none(effects[j]),
                "share": finite_or_none(effects[j] / total) if total > 0 else None,
                "rank": int(ranks[j]),
                "level_means": [finite_or_none(v) for v in means[j]],
                "level_centres": [float(lo + c * (hi - lo)) for c in centres_unit],
            })
    return table


def sensitivity_ranking(table: Sequence[Mapping[str, Any]]) -> dict[str, list[str]]:
    """{response: [factors from the strongest main effect to the weakest]}."""
    out: dict[str, list[tuple[int, str]]] = {}
    for row in table:
        out.setdefault(row["response"], []).append((row["rank"], row["factor"]))
    return {response: [f for _, f in sorted(items)] for response, items in out.items()}


def sensitivity(
    out_dir: str | Path,
    responses: Sequence[str] | None = None,
    levels: int = 5,
) -> dict[str, Any]:
    """Main effects of the design variables on the responses of the DOE in ``out_dir``.

    ``responses`` are result columns: a geometry response (``alpha_deg``, ``l_max``...) or a
    landing response of one condition as ``COND.NAME`` (``cond1.a_max``); default: alpha_deg,
    l_max, margin, and a_max, f_max, s_max, c_min in each condition. Geometry responses use
    the samples with a valid topology, landing responses the successful runs. ``levels`` is at
    most half the DOE's number of samples (a level's mean needs two samples at least). Returns
    {"levels", "table", "ranking", "figure", "samples"}; ``figure`` is None here, the caller draws
    it (:func:`rlv_mujoco.report.plot_main_effects`) and records where.
    """
    if not (Path(out_dir) / DATABASE_NAME).is_file():
        raise RlvError(f"{out_dir}: no DOE here (no {DATABASE_NAME})")
    with DoeStore(out_dir) as store, damaged_file(store.path, "DOE store"):
        meta = store.meta()
        if not meta:
            raise RlvError(f"{out_dir}: the DOE has no plan yet")
        factors, bounds = meta["names"], meta["bounds"]
        conditions = meta["conditions"]
        n_samples = len(store.plan()[1])
        most = max(2, n_samples // 2)
        if whole_number("levels", levels, 2) > most:
            raise RlvError(f"levels: at most {most} for a DOE of {n_samples} samples (two samples "
                           f"a level at least), got {levels}")
        columns = set(store.columns())
        rows_by_condition = {c: store.results(condition=c) for c in conditions}
    if responses is None:
        responses = list(DEFAULT_GEOMETRY_RESPONSES) + [
            f"{c}.{r}" for c in conditions for r in DEFAULT_LANDING_RESPONSES
        ]

    def column(rows, name):
        return np.array([np.nan if r.get(name) is None else float(r[name]) for r in rows], dtype=float)

    x_by_response, y_by_response = {}, {}
    for response in responses:
        condition, _, name = response.rpartition(".")
        if condition and condition not in rows_by_condition:
            raise RlvError(f"sensitivity: {response}: no condition {condition!r} in this DOE "
                           f"(it has {', '.join(conditions)})")
        if name not in columns:
            raise RlvError(f"sensitivity: {response}: no such result column")
        if condition:
            rows = [r for r in rows_by_condition[condition] if r["status"] == "ok"]
        else:  # one row per sample: take the first condition's rows
            rows = [r for r in rows_by_condition[conditions[0]] if r.get("geometry_valid")]
        if not rows:
            raise RlvError(f"sensitivity: {response}: no successful samples to analyse")
        with damaged_file(Path(out_dir) / DATABASE_NAME, "DOE store"):
            x_by_response[response] = np.array([[r[f] for f in factors] for r in rows], dtype=float)
        y_by_response[response] = column(rows, name)

    table = []
    for response in responses:
        table += main_effects(x_by_response[response], {response: y_by_response[response]},
                              factors, bounds, levels)
    out = {
        "levels": levels,
        "factors": factors,
        "table": table,
        "ranking": sensitivity_ranking(table),
        "samples": {r: int(np.isfinite(y_by_response[r]).sum()) for r in responses},
        "figure": None,
    }
    return out
