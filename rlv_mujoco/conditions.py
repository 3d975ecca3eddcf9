"""Critical landing conditions: sweep a condition space, rank the runs, find the tipping boundary.

The paper (docs/method.md section 1) simulates many combined landing conditions and keeps the
critical ones: Condition 1 where the body acceleration peaks, Condition 2 where the clearance is
smallest and the stroke largest. Here:

- :func:`sample_conditions` draws a Latin hypercube over ``[condition_space]`` (scipy.stats.qmc)
  plus corners of the space. With all eight dimensions the corners are 256, more than the
  hypercube itself, so by default only the corners of the four magnitudes that load the legs
  (v_vertical, v_horizontal, slope_deg, pitch_deg: 16 corners) are added, with the other
  dimensions at the middle of their range; ``corners="all"`` takes every varied dimension,
  ``corners="none"`` none, or name the dimensions.
- :func:`run_conditions` lands the vehicle in each condition, in worker processes (each rebuilds
  the config from ``cfg.raw`` and injects the condition as ``[conditions.NAME]``).
- :func:`rank_runs` orders the runs by each response: largest a_max, f_max, s_max, tilt;
  smallest c_min; and lists the tip-overs (stable false).
- :func:`sweep` does all three and also runs the config's own touchdown conditions (cond1, cond2)
  for comparison; :func:`critical_conditions` and :func:`conditions_to_toml` write the critical
  ones as ``[conditions.*]`` blocks that can be pasted into a config.
- :func:`tipping_boundary` runs a small grid of slope against horizontal speed (drifting downhill)
  and reports, per slope, the smallest speed that tips the vehicle.

The library prints and draws nothing: pass ``progress(done, total)`` to follow a long run;
:func:`rlv_mujoco.report.plot_sweep` and :func:`rlv_mujoco.report.plot_tipping_boundary` draw
the figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from scipy.stats import qmc

from .config import CONDITION_DIMENSIONS, Config, ConditionSpace, check_touchdown, config_from_dict
from .errors import ConfigError, RlvError, whole_number
from .landing import load_compiled_laws, simulate
from .execution import Executor, executing
from .parallel import check_workers
from .responses import ranked, response, response_keys
from .tomlwriter import toml_key, toml_value

Progress = Callable[[int, int], None]

MAIN_CORNER_DIMENSIONS = ("v_vertical", "v_horizontal", "slope_deg", "pitch_deg")
# How each response ranks: True = larger is more critical (the response registry).
RANKINGS: dict[str, bool] = ranked()
RUN_KEYS = response_keys()
# kept in a run's record when the landing result has them; sim_time shows a landing the settle
# check extended past its duration (the Monte Carlo store has a column for it)
OPTIONAL_RUN_KEYS = ("outcome", "sim_time")
_RUN_CONDITION = "sweep_run"  # the name a run's condition is injected under in its worker


# --- sampling --------------------------------------------------------------------------------


def _corner_dimensions(space: ConditionSpace, corners: str | Sequence[str]) -> tuple[str, ...]:
    if isinstance(corners, str):
        if corners == "none":
            return ()
        if corners == "all":
            return space.varied
        if corners == "main":
            return tuple(n for n in MAIN_CORNER_DIMENSIONS if n in space.varied)
        corners = [corners]
    for name in corners:
        if name not in CONDITION_DIMENSIONS:
            raise RlvError(
                f"corners: {name!r} is not a condition dimension (known: {', '.join(CONDITION_DIMENSIONS)})"
            )
    return tuple(n for n in CONDITION_DIMENSIONS if n in corners and n in space.varied)


def sample_conditions(
    space: ConditionSpace,
    samples: int,
    *,
    seed: int = 0,
    corners: str | Sequence[str] = "main",
) -> list[dict]:
    """Conditions to run: ``samples`` Latin-hypercube points, then the corners.

    Each is a dict of the eight CONDITION_DIMENSIONS plus ``duration``, ``name`` ("lhs_0007",
    "corner_03") and ``source`` ("lhs" or "corner"). Fixed dimensions (low == high) keep their
    value; a corner's dimensions outside the corner set sit at the middle of their range.
    """
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise RlvError(f"samples: must be a whole number >= 0, got {samples!r}")
    seed = whole_number("seed", seed, 0)
    lower = np.array([space.bounds[n][0] for n in CONDITION_DIMENSIONS])
    upper = np.array([space.bounds[n][1] for n in CONDITION_DIMENSIONS])
    varied = [i for i, n in enumerate(CONDITION_DIMENSIONS) if n in space.varied]
    points = np.tile(lower, (samples, 1))
    if samples and varied:
        unit = qmc.LatinHypercube(d=len(varied), seed=seed).random(samples)
        points[:, varied] = qmc.scale(unit, lower[varied], upper[varied])
    out = [_as_condition(p, space.duration, f"lhs_{k:04d}", "lhs") for k, p in enumerate(points)]

    names = _corner_dimensions(space, corners)
    if names:
        index = [CONDITION_DIMENSIONS.index(n) for n in names]
        middle = 0.5 * (lower + upper)
        for k in range(2 ** len(index)):
            point = middle.copy()
            for bit, i in enumerate(index):
                point[i] = upper[i] if (k >> bit) & 1 else lower[i]
            out.append(_as_condition(point, space.duration, f"corner_{k:02d}", "corner"))
    return out


def _as_condition(point: np.ndarray, duration: float, name: str, source: str) -> dict:
    cond = {n: float(v) for n, v in zip(CONDITION_DIMENSIONS, point)}
    cond.update(duration=float(duration), name=name, source=source)
    return cond


def named_condition(cfg: Config, name: str) -> dict:
    """A touchdown condition of the config as a sweep condition dict (source "config")."""
    cond = cfg.condition(name)
    if cond.is_drop:
        raise RlvError(f"conditions.{name}: a drop test is not a touchdown condition")
    out = {n: float(getattr(cond, n)) for n in CONDITION_DIMENSIONS}
    out.update(duration=float(cond.duration), name=name, source="config")
    return out


# --- running ---------------------------------------------------------------------------------


def _condition_table(cond: Mapping[str, Any]) -> dict:
    return {n: float(cond[n]) for n in CONDITION_DIMENSIONS} | {"duration": float(cond["duration"])}


def run_one(raw: Mapping[str, Any], cond: Mapping[str, Any], timestep: float | None = None) -> dict:
    """Land the config ``raw`` in one condition dict; the run's record (see :func:`run_conditions`).

    A simulation that fails (diverged, energy budget off) is kept with its reason in ``error``.
    """
    record = dict(cond)
    cfg = config_from_dict(raw, {f"conditions.{_RUN_CONDITION}": _condition_table(cond)})
    try:
        result = simulate(cfg, _RUN_CONDITION, timestep=timestep, record=False)
    except RlvError as exc:
        record.update({k: None for k in RUN_KEYS}, legs=None, error=str(exc))
        return record
    values = result.to_dict()
    record.update({k: values[k] for k in RUN_KEYS}, legs=values["legs"], error=None)
    record.update({k: values[k] for k in OPTIONAL_RUN_KEYS if k in values})
    return record


def _run_batch(raw: dict, timestep: float, batch: list[dict]) -> list[dict]:
    return [run_one(raw, cond, timestep) for cond in batch]


def _run_pairs(timestep: float, batch: list[tuple[dict, dict]]) -> list[dict]:
    return [run_one(raw, cond, timestep) for raw, cond in batch]


def run_designs(
    requests: Sequence[tuple[Config, Sequence[Mapping[str, Any]]]],
    *,
    executor: Executor | None = None,
    workers: int = 1,
    timestep: float | None = None,
) -> list[list[dict]]:
    """Several designs' landings as one batch of work: ``requests`` is ``[(cfg, conditions), ...]``;
    returns each request's :func:`run_conditions` records, in order. One batch keeps every worker
    of a cluster busy where a design's own few landings would not (the robust search lands a whole
    generation of designs at once)."""
    pairs, checked = [], set()
    for cfg, conditions in requests:
        raw = dict(cfg.raw)
        for c in conditions:  # checked here, with the field named, rather than in every worker
            table = _condition_table(dict(c))
            key = tuple(table.items())
            if key not in checked:  # once a batch: the designs share their touchdowns, and each
                # request's config is already valid (apply_design builds it), so only the
                # condition's own table is checked
                check_touchdown(f"conditions.{_RUN_CONDITION}", table)
                checked.add(key)
            pairs.append((raw, dict(c)))
    records: list[dict | None] = [None] * len(pairs)
    with executing(executor, workers, None, load_compiled_laws) as run:
        size = max(1, min(8, len(pairs) // (4 * run.slots)))
        batches = [list(range(i, min(i + size, len(pairs)))) for i in range(0, len(pairs), size)]
        for index, batch_records in run.map(_run_pairs, [[pairs[i] for i in b] for b in batches], args=(timestep,)):
            for i, record in zip(batches[index], batch_records):
                records[i] = record
    out, start = [], 0
    for _, conditions in requests:
        out.append(records[start:start + len(conditions)])
        start += len(conditions)
    return out  # type: ignore[return-value]


def run_conditions(
    cfg: Config,
    conditions: Sequence[Mapping[str, Any]],
    *,
    workers: int = 1,
    timestep: float | None = None,
    progress: Progress | None = None,
    executor: Executor | None = None,
) -> list[dict]:
    """Land ``cfg`` in every condition dict, on ``workers`` local processes or on ``executor``
    (:class:`rlv_mujoco.execution.Executor`: local processes already started, or Dask); records
    in input order.

    A record is the condition dict plus the responses (a_max, t_a_max, f_max, t_f_max, s_max,
    t_s_max, c_min, t_c_min, tilt_max_deg, stable, energy_error), ``legs``, ``sim_time`` (the
    simulated seconds, absent if it raised) and ``error`` (None, or why the run failed; its
    responses are then None).
    """
    check_workers(workers)
    conditions = [dict(c) for c in conditions]
    for c in conditions:  # fail here, with the field named, rather than in every worker; cfg is
        # already a valid config, so only the condition's own table is checked (building the whole
        # config for each was most of a search's driver CPU: BENCHMARKS.md, robust stage)
        check_touchdown(f"conditions.{_RUN_CONDITION}", _condition_table(c))
    total = len(conditions)
    records: list[dict | None] = [None] * total
    done = 0
    if progress is not None:
        progress(0, total)
    with executing(executor, workers, None, load_compiled_laws) as run:
        # A few runs per task keeps the per-task overhead small; several tasks per worker balances.
        size = max(1, min(8, total // (4 * run.slots)))
        batches = [list(range(i, min(i + size, total))) for i in range(0, total, size)]
        work = [[conditions[i] for i in batch] for batch in batches]
        for index, batch_records in run.map(_run_batch, work, args=(dict(cfg.raw), timestep)):
            for i, record in zip(batches[index], batch_records):
                records[i] = record
            done += len(batch_records)
            if progress is not None:
                progress(done, total)
    return records  # type: ignore[return-value]


# --- ranking ---------------------------------------------------------------------------------


def rank_runs(runs: Sequence[Mapping[str, Any]], top: int = 3) -> dict:
    """The ``top`` most critical runs for each response, and the tip-overs.

    Returns ``{"a_max": [run, ...], "f_max": ..., "s_max": ..., "c_min": ..., "tilt_max_deg": ...,
    "tipped": [runs with stable false, most tilted first], "failed": [runs with an error]}``.
    Failed runs are not ranked.
    """
    ok = [r for r in runs if r.get("error") is None]
    out: dict[str, list] = {}
    for key, larger in RANKINGS.items():
        out[key] = sorted(ok, key=lambda r: r[key], reverse=larger)[:top]
    out["tipped"] = sorted((r for r in ok if not r["stable"]), key=lambda r: -r["tilt_max_deg"])
    out["failed"] = [r for r in runs if r.get("error") is not None]
    return out


@dataclass
class SweepResult:
    """Runs of a condition sweep, their ranking and the config's own conditions run alongside."""

    runs: list[dict]
    ranking: dict
    reference: list[dict] = field(default_factory=list)  # cond1, cond2... as run in the sweep
    seed: int = 0

    def critical(self) -> dict[str, dict]:
        """The most critical run for each response: ``{"a_max": run, ...}``."""
        return {key: runs[0] for key, runs in self.ranking.items() if key in RANKINGS and runs}

    def to_dict(self) -> dict:
        """JSON-ready: ``samples, seed, failed, tipped, critical {response: run},
        top {response: [runs]}, reference [runs], runs [runs]``."""
        return {
            "samples": len(self.runs),
            "seed": self.seed,
            "failed": len(self.ranking["failed"]),
            "tipped": len(self.ranking["tipped"]),
            "critical": self.critical(),
            "top": {key: self.ranking[key] for key in RANKINGS},
            "tipped_runs": self.ranking["tipped"],
            "failed_runs": self.ranking["failed"],
            "reference": self.reference,
            "runs": self.runs,
        }


def sweep(
    cfg: Config,
    samples: int = 200,
    *,
    seed: int = 0,
    corners: str | Sequence[str] = "main",
    workers: int = 1,
    top: int = 3,
    reference: Sequence[str] | None = None,
    timestep: float | None = None,
    progress: Progress | None = None,
    executor: Executor | None = None,
) -> SweepResult:
    """Sweep ``cfg.condition_space``: sample, run (with the config's touchdown conditions, or the
    names in ``reference``), rank, on ``workers`` processes or ``executor``. Raises ConfigError
    when the config has no [condition_space]."""
    if cfg.condition_space is None:
        raise ConfigError("condition_space: missing table (bounds of the sweep); see reference.toml, which `rlv init` writes")
    conditions = sample_conditions(cfg.condition_space, samples, seed=seed, corners=corners)
    if reference is None:
        reference = [n for n, c in cfg.conditions.items() if not c.is_drop]
    named = [named_condition(cfg, n) for n in reference]
    records = run_conditions(cfg, conditions + named, workers=workers, timestep=timestep, progress=progress,
                             executor=executor)
    runs, ref = records[: len(conditions)], records[len(conditions):]
    return SweepResult(runs=runs, ranking=rank_runs(runs, top), reference=ref, seed=seed)


# --- writing the critical conditions as TOML -------------------------------------------------


def critical_conditions(result: SweepResult, prefix: str = "critical_") -> dict[str, dict]:
    """``{"critical_a_max": {description, v_vertical, ..., duration}, ...}``: the sweep's most
    critical condition per response, as [conditions.*] tables. A run critical for several
    responses appears once per response."""
    out = {}
    for key, run in result.critical().items():
        words = f"{'largest' if RANKINGS[key] else 'smallest'} {key}"
        table = {"description": f"sweep ({run['name']}): {words} = {run[key]:.6g} {response(key).unit}"}
        table.update(_condition_table(run))
        out[f"{prefix}{key}"] = table
    return out


def _rounded(value: Any) -> Any:
    """Floats to 6 significant digits, for conditions a person reads and pastes."""
    if isinstance(value, float) and math.isfinite(value):
        return float(f"{value:.6g}")
    if isinstance(value, (list, tuple)):
        return [_rounded(v) for v in value]
    return value


def conditions_to_toml(conditions: Mapping[str, Mapping[str, Any]], header: str = "") -> str:
    """``[conditions.NAME]`` blocks for a config (numbers, booleans, strings and lists of them)."""
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    for name, table in conditions.items():
        if lines:
            lines.append("")
        lines.append(f"[conditions.{toml_key(name)}]")
        for key, value in table.items():
            lines.append(f"{toml_key(key)} = {toml_value(f'conditions.{name}.{key}', _rounded(value))}")
    return "\n".join(lines) + "\n"


def write_critical_conditions(result: SweepResult, path: str | Path, prefix: str = "critical_") -> Path:
    """Write :func:`critical_conditions` of a sweep to a TOML file; returns the path."""
    path = Path(path)
    text = conditions_to_toml(
        critical_conditions(result, prefix),
        header=f"Critical landing conditions from a sweep of {len(result.runs)} runs (seed {result.seed}).",
    )
    path.write_text(text)
    return path


# --- tipping boundary ------------------------------------------------------------------------


@dataclass
class TippingBoundary:
    """A grid of landings, slope against horizontal speed, drifting downhill along heading_deg."""

    slopes: np.ndarray          # (n_slope,) deg
    speeds: np.ndarray          # (n_speed,) m/s, horizontal
    stable: np.ndarray          # (n_slope, n_speed) bool (False also for a failed run)
    tilt_max_deg: np.ndarray    # (n_slope, n_speed), NaN for a failed run
    heading_deg: float
    v_vertical: float
    duration: float
    errors: list[str] = field(default_factory=list)

    @property
    def critical_speed(self) -> np.ndarray:
        """Per slope, the smallest horizontal speed on the grid that tips (NaN: none tips)."""
        out = np.full(len(self.slopes), np.nan)
        for i, row in enumerate(self.stable):
            tipped = np.flatnonzero(~row)
            if tipped.size:
                out[i] = self.speeds[tipped[0]]
        return out

    @property
    def monotone(self) -> bool:
        """Whether every slope's row is stable up to its critical speed and tipped beyond it."""
        for row in self.stable:
            tipped = np.flatnonzero(~row)
            if tipped.size and row[tipped[0]:].any():
                return False
        return True

    def to_dict(self) -> dict:
        speed = self.critical_speed
        return {
            "heading_deg": self.heading_deg,
            "v_vertical": self.v_vertical,
            "duration": self.duration,
            "slopes": self.slopes.tolist(),
            "speeds": self.speeds.tolist(),
            "stable": self.stable.tolist(),
            "tilt_max_deg": [[None if math.isnan(v) else v for v in row] for row in self.tilt_max_deg.tolist()],
            "critical_speed": [None if math.isnan(v) else float(v) for v in speed],
            "monotone": self.monotone,
            "errors": self.errors,
        }


def tipping_boundary(
    cfg: Config,
    slopes: Sequence[float] = (0.0, 2.0, 4.0, 6.0, 8.0, 10.0),
    speeds: Sequence[float] = tuple(np.arange(0.0, 8.01, 0.5)),
    *,
    heading_deg: float = 45.0,
    v_vertical: float = 3.0,
    duration: float = 2.0,
    friction_scale: float = 1.0,
    workers: int = 1,
    timestep: float | None = None,
    progress: Progress | None = None,
    executor: Executor | None = None,
) -> TippingBoundary:
    """Where tipping starts: land on each slope at each horizontal speed, drifting downhill
    (slope_heading_deg = heading_deg; 45 deg is the "2-2" mode, between two legs, the easiest to
    tip), upright, and record which runs stay up (tilt below requirements.tipping_limit_deg)."""
    slopes = np.asarray(slopes, float)
    speeds = np.asarray(speeds, float)
    if slopes.ndim != 1 or speeds.ndim != 1 or not slopes.size or not speeds.size:
        raise RlvError("tipping_boundary: slopes and speeds must be non-empty lists of numbers")
    grid = [
        {
            "v_vertical": v_vertical, "v_horizontal": float(speed), "heading_deg": heading_deg,
            "slope_deg": float(slope), "slope_heading_deg": heading_deg, "pitch_deg": 0.0,
            "pitch_heading_deg": 0.0, "friction_scale": friction_scale, "duration": duration,
            "name": f"tip_{i:02d}_{j:02d}", "source": "tipping",
        }
        for i, slope in enumerate(slopes)
        for j, speed in enumerate(speeds)
    ]
    records = run_conditions(cfg, grid, workers=workers, timestep=timestep, progress=progress, executor=executor)
    shape = (len(slopes), len(speeds))
    stable = np.array([bool(r["stable"]) if r["error"] is None else False for r in records]).reshape(shape)
    tilt = np.array([r["tilt_max_deg"] if r["error"] is None else np.nan for r in records], float).reshape(shape)
    errors = [f"{r['name']}: {r['error']}" for r in records if r["error"] is not None]
    return TippingBoundary(slopes, speeds, stable, tilt, heading_deg, v_vertical, duration, errors)
