"""The paper end to end (docs/method.md sections 2-10): baseline, DOE, surrogates, CO with AMGA and
NSGA-II, the all-at-once check, verification by real landings, and a markdown report.

Everything lands in one directory, with the layout of ``rlv doe --out DIR`` (``DIR/doe.sqlite``)
so that ``rlv fit DIR`` and ``rlv optimize DIR`` work on it too:

    baseline.json                   the config's own design: geometry, cond1 and cond2 landings
    doe.sqlite, doe.csv             the DOE (resumes by itself)
    surrogates.json/.npz, fit.json  the surrogates and their accuracy (rlv_mujoco.fitting)
    optimize_<algorithm>.json/.npz  a CO Pareto set, its subject histories and counts
    all_at_once.json                NSGA-II directly on objectives and all constraints
    verification_<algorithm>.json   candidates simulated for real, the chosen one
    report.md, *.png                the tables and figures

Resumable: each step's JSON records the inputs it was computed from (digests of the files it
read and the settings); a rerun reuses a step whose inputs are unchanged.
"""

from __future__ import annotations

import hashlib
import json
import math
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from .config import Config, config_from_dict, design_vector
from .errors import RlvError

__all__ = [
    "Settings", "QUICK", "FULL", "study_settings", "PAPER_CHANGES", "doe_config", "doe_stability", "run_baseline",
    "optimize_dir", "all_at_once_dir", "verify_dir", "comparison", "optimize_study", "reproduce",
    "write_report",
]

#: The paper's improvements of the optimum over the baseline (Table 12), in %.
PAPER_CHANGES = {"a_max": -30.70, "f_max": -14.51, "L_max": -8.54, "e": 69.11}
ALGORITHMS = ("amga", "nsga2")


@dataclass(frozen=True)
class Settings:
    """Sizes of a study. ``co_evals``: system evaluations per CO run (population ``pop_size``);
    ``asa_evals`` / ``asa_polish``: each subject solve's ASA budget; ``aao_*``: the all-at-once
    NSGA-II; ``max_candidates``: designs simulated for real before giving up."""

    samples: int = 2000
    validate: int = 50
    co_evals: int = 3000
    pop_size: int = 40
    asa_evals: int = 250
    asa_polish: int = 60
    aao_evals: int = 12000
    aao_pop: int = 100
    max_candidates: int = 8
    quick: bool = False

    def co_inputs(self) -> dict:
        return {k: getattr(self, k) for k in ("co_evals", "pop_size", "asa_evals", "asa_polish")}


FULL = Settings()
QUICK = Settings(samples=80, validate=10, co_evals=300, pop_size=20, asa_evals=120, asa_polish=30,
                 aao_evals=2000, aao_pop=40, max_candidates=4, quick=True)


def study_settings(out_dir: str | Path) -> Settings:
    """The settings `reproduce` last used in DIR (DIR/reproduce.json), else :data:`FULL`."""
    path = Path(out_dir) / "reproduce.json"
    try:
        stored = json.loads(path.read_text())["settings"]
        return Settings(**{k: stored[k] for k in Settings.__dataclass_fields__})
    except (OSError, KeyError, TypeError, json.JSONDecodeError, UnicodeDecodeError):
        return FULL


# --- helpers -------------------------------------------------------------------------------------


def _file_digest(path: Path) -> str:
    if not path.is_file():
        hint = f" (run `rlv fit {path.parent}` first)" if path.name == "surrogates.json" else ""
        raise RlvError(f"{path}: not found{hint}")
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


def _write(path: Path, payload: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(_jsonable(payload), indent=1, allow_nan=False))
    tmp.replace(path)


def _cached(path: Path, inputs: dict, compute: Callable[[], dict], reused: list | None = None,
            force: bool = False) -> dict:
    """The stored result at ``path`` if it was computed from ``inputs``; else compute and store."""
    inputs = _jsonable(inputs)
    if path.is_file() and not force:
        try:
            stored = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            stored = None
        if isinstance(stored, dict) and stored.get("inputs") == inputs:
            if reused is not None:
                reused.append(path.name)
            return stored
    start = time.perf_counter()
    result = compute()
    result = {"inputs": inputs, **result, "step_wall_time": time.perf_counter() - start}
    _write(path, result)
    return json.loads(path.read_text())


def doe_config(doe_dir: str | Path) -> Config:
    """The config a DOE directory was made with (stored in its meta)."""
    from .doe import DoeStore

    directory = Path(doe_dir)
    if not (directory / "doe.sqlite").is_file():
        raise RlvError(f"{directory}: no doe.sqlite (run `rlv doe CONFIG --out {directory}` first)")
    with DoeStore(directory) as store:
        meta = store.meta()
    if "config" in meta:
        return config_from_dict(meta["config"])
    from .config import load_config

    source = meta.get("config_source")
    if not source or not Path(source).is_file():
        raise RlvError(f"{directory}: the DOE does not record its config")
    cfg = load_config(source)
    if cfg.digest() != meta.get("config_digest"):
        raise RlvError(f"{directory}: {source} has changed since the DOE was made")
    return cfg


def doe_stability(doe_dir: str | Path) -> dict[str, dict]:
    """Per condition: the number of successful DOE landings, how many were unstable, and
    ``all_stable``."""
    from .doe import DoeStore

    with DoeStore(Path(doe_dir)) as store:
        conditions = store.meta().get("conditions", [])
        out = {}
        for condition in conditions:
            rows = store.results(condition, "ok")
            unstable = sum(1 for r in rows if not r.get("stable"))
            out[condition] = {"ok": len(rows), "unstable": unstable,
                              "all_stable": bool(rows) and unstable == 0}
    return out


def _doe_inputs(doe_dir: Path) -> dict:
    from .doe import DoeStore

    with DoeStore(doe_dir) as store:
        meta = store.meta()
        return {"config_digest": meta.get("config_digest"), "seed": meta.get("seed"),
                "n_samples": meta.get("n_samples"), "counts": store.counts()}


def _landing_dict(result) -> dict:
    out = result.to_dict() if hasattr(result, "to_dict") else dict(result)
    out.pop("trajectory", None)
    return out


def _simulate(cfg: Config, condition: str) -> dict:
    from .landing import simulate

    return _landing_dict(simulate(cfg, condition, record=False))


#: Surrogate constraints are backed off by this many test RMSEs when a CO target is turned into
#: the design to simulate; alpha (exact geometry) by a hundredth of a degree.
MARGIN_RMSE = 2.0
ALPHA_MARGIN_DEG = 0.01


def constraint_margins(doe_dir: Path) -> dict[str, float]:
    """Back-off of each constraint for the design to simulate: MARGIN_RMSE x the surrogate's
    RMSE on the fresh validation designs (its CV RMSE without them); alpha ALPHA_MARGIN_DEG."""
    margins = {"alpha_deg": ALPHA_MARGIN_DEG, "margin": 1e-4}
    path = Path(doe_dir) / "fit.json"
    if path.is_file():
        for name, row in (json.loads(path.read_text()).get("responses") or {}).items():
            rmse = row.get("test_rmse") if row.get("test_rmse") is not None else row.get("cv_rmse")
            if rmse is not None and math.isfinite(rmse):
                margins[name] = MARGIN_RMSE * float(rmse)
    return margins


def _fit_matches(doe_dir: Path, fit_inputs: dict) -> bool:
    """Surrogates fitted in DIR by `rlv fit` (not by this driver) on the same DOE, with the same
    number of validation designs: reuse them."""
    try:
        meta = json.loads((doe_dir / "surrogates.json").read_text()).get("metadata") or {}
        fit = json.loads((doe_dir / "fit.json").read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return False
    ok_rows = min(c.get("ok", 0) for c in fit_inputs["counts"].values()) if fit_inputs["counts"] else -1
    done = all(sum(c.values()) == fit_inputs["n_samples"] for c in fit_inputs["counts"].values())
    return (done and meta.get("config_digest") == fit_inputs["config_digest"]
            and meta.get("doe_seed") == fit_inputs["seed"] and meta.get("doe_samples", -1) <= ok_rows
            and (fit.get("validation") or {}).get("n") == fit_inputs["validate"])


# --- steps ---------------------------------------------------------------------------------------


def run_baseline(cfg: Config, out_dir: str | Path, simulator: Callable | None = None,
                 reused: list | None = None) -> dict:
    """Geometry and both critical landings of the config's own design (DIR/baseline.json)."""
    from .optim.landing_problem import evaluate_design

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    inputs = {"config_digest": cfg.digest()}
    return _cached(out_dir / "baseline.json", inputs,
                   lambda: evaluate_design(cfg, design_vector(cfg), simulator or _simulate), reused)


def _load_surrogates(doe_dir: Path):
    from .fitting import load_surrogates

    return load_surrogates(doe_dir)


def _problem(doe_dir: Path, settings: Settings, seed: int, workers: int = 1):
    from .optim.landing_problem import build_landing_problem

    cfg = doe_config(doe_dir)
    stability = doe_stability(doe_dir)
    problem = build_landing_problem(
        cfg, _load_surrogates(doe_dir), stable={c: s["all_stable"] for c, s in stability.items()},
        max_evals=settings.asa_evals, polish_evals=settings.asa_polish, seed=seed, workers=workers)
    return cfg, problem, stability


def optimize_dir(doe_dir: str | Path, algorithm: str = "amga", *, seed: int = 1,
                 settings: Settings = FULL, reused: list | None = None, force: bool = False,
                 workers: int | None = None) -> dict:
    """The landing CO on DIR's surrogates with AMGA or NSGA-II: DIR/optimize_<algorithm>.json
    (Pareto set Z, objectives F, J, histories, counts) and .npz (Z, F, J). ``workers``
    processes share out the subject solves (default: one per CPU; the result is the same)."""
    from .optim.landing_problem import solve_co
    from .parallel import check_workers, default_workers

    workers = check_workers(default_workers() if workers is None else workers)
    if algorithm not in ALGORITHMS:
        raise RlvError(f"algorithm: expected one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    doe_dir = Path(doe_dir)
    inputs = {"surrogates": _file_digest(doe_dir / "surrogates.json"), "algorithm": algorithm,
              "seed": seed, **settings.co_inputs()}

    def compute() -> dict:
        cfg, problem, stability = _problem(doe_dir, settings, seed, workers)
        start = time.perf_counter()
        with problem.co:  # its worker processes, if any, end with the run
            result = solve_co(problem, algorithm, n_eval=settings.co_evals, pop_size=settings.pop_size,
                              seed=seed)
        wall = time.perf_counter() - start
        keep = np.flatnonzero(result.feasible)
        Z, F, J = result.Z[keep], result.F[keep], result.J[keep]
        np.savez(doe_dir / f"optimize_{algorithm}.npz", Z=Z, F=F, J=J)
        summary = result.to_dict()
        return {"algorithm": algorithm, "names": problem.names,
                "objective_names": problem.objective_names, "notes": problem.notes,
                "stability": stability, "epsilon": problem.co.epsilon,
                "Z": Z, "F": F, "J": J, "n_infeasible_dropped": int(len(result.F) - len(keep)),
                # the final points whatever their J, for when none is feasible
                "final_Z": result.Z, "final_F": result.F, "final_J": result.J,
                "history": summary["history"], "counts": summary["counts"],
                "n_system_evals": summary["n_system_evals"], "wall_time": wall}

    return _cached(doe_dir / f"optimize_{algorithm}.json", inputs, compute, reused, force)


def all_at_once_dir(doe_dir: str | Path, *, seed: int = 1, settings: Settings = FULL,
                    reused: list | None = None) -> dict:
    """NSGA-II on the objectives and every constraint directly (DIR/all_at_once.json)."""
    from .optim.landing_problem import nondominated, solve_all_at_once

    doe_dir = Path(doe_dir)
    inputs = {"surrogates": _file_digest(doe_dir / "surrogates.json"), "seed": seed,
              "aao_evals": settings.aao_evals, "aao_pop": settings.aao_pop}

    def compute() -> dict:
        _cfg, problem, _stability = _problem(doe_dir, settings, seed)
        out = solve_all_at_once(problem, n_eval=settings.aao_evals, pop_size=settings.aao_pop,
                                seed=seed)
        keep = nondominated(out["F"])
        return {"names": problem.names, "objective_names": problem.objective_names,
                "Z": out["Z"][keep], "F": out["F"][keep], "wall_time": out["wall_time"]}

    return _cached(doe_dir / "all_at_once.json", inputs, compute, reused)


def verify_dir(doe_dir: str | Path, optimum: dict, *, settings: Settings = FULL,
               simulator: Callable | None = None, reused: list | None = None) -> dict:
    """Real landings of the Pareto set, nearest the ideal point first, until one meets every
    requirement (DIR/verification_<algorithm>.json), with the surrogates' predictions of it."""
    from .optim.landing_problem import nearest_consistent, verify_candidates

    doe_dir = Path(doe_dir)
    algorithm = optimum["algorithm"]
    inputs = {"optimum": _file_digest(doe_dir / f"optimize_{algorithm}.json"),
              "max_candidates": settings.max_candidates, "margins": "nearest consistent design, "
              f"{MARGIN_RMSE} x test RMSE, alpha {ALPHA_MARGIN_DEG} deg",
              "simulator": "mujoco" if simulator is None else getattr(simulator, "__name__", "custom")}

    def compute() -> dict:
        cfg = doe_config(doe_dir)
        relaxed = not optimum["Z"]
        key = "final_" if relaxed else ""
        Z = np.asarray(optimum[key + "Z"], float).reshape(-1, len(optimum["names"]))
        F = np.asarray(optimum[key + "F"], float).reshape(len(Z), -1)
        _cfg, problem, _stability = _problem(doe_dir, settings, 1)
        margins = constraint_margins(doe_dir)
        verification = verify_candidates(
            cfg, optimum["names"], Z, F, simulator=simulator or _simulate,
            max_candidates=settings.max_candidates,
            repair=lambda z: nearest_consistent(problem, z, margins))
        surrogates = _load_surrogates(doe_dir)
        for record in verification.tried:
            X = np.array([[record["design"][n] for n in optimum["names"]]])
            record["predicted"] = {k: float(v[0]) for k, v in surrogates.predict(X).items()}
            record["F_target"] = F[record["index"]]
            record["F"] = problem.objectives(X)[0]  # at the design simulated
            span = problem.bounds[:, 1] - problem.bounds[:, 0]
            target = np.array([record["target"][n] for n in optimum["names"]])
            record["moved"] = float(np.linalg.norm((X[0] - target) / span))
        return {"algorithm": algorithm, "from_infeasible_targets": relaxed, "margins": margins,
                **verification.to_dict()}

    return _cached(doe_dir / f"verification_{algorithm}.json", inputs, compute, reused)


# --- comparison tables -----------------------------------------------------------------------------


def _percent(new: float, old: float) -> float:
    return 100.0 * (new - old) / abs(old) if old else math.nan


def comparison(baseline: Mapping, chosen: Mapping) -> dict:
    """Table 12 (baseline vs optimum, % change) and Table 13 (surrogate vs real) as rows."""
    quantities = [
        ("a_max", "a_max cond1 (m/s²)", lambda r: r["landings"]["cond1"]["a_max"]),
        ("f_max", "f_max cond1 (kN)", lambda r: r["landings"]["cond1"]["f_max"] / 1e3),
        ("c_min", "c_min cond2 (m)", lambda r: r["landings"]["cond2"]["c_min"]),
        ("alpha", "alpha (deg)", lambda r: r["geometry"]["alpha_deg"]),
        ("L_max", "L_max (m)", lambda r: r["geometry"]["l_max"]),
        ("e", "e (m)", lambda r: r["geometry"]["margin"]),
        ("s_max", "s_max cond2 (mm)", lambda r: r["landings"]["cond2"]["s_max"] * 1e3),
    ]
    table12 = []
    for key, label, get in quantities:
        old, new = float(get(baseline)), float(get(chosen))
        table12.append({"key": key, "label": label, "baseline": old, "optimum": new,
                        "change_percent": _percent(new, old), "paper_percent": PAPER_CHANGES.get(key)})
    parameters = [{"name": n, "baseline": float(baseline["design"][n]), "optimum": float(v),
                   "change_percent": _percent(float(v), float(baseline["design"][n]))}
                  for n, v in chosen["design"].items()]
    table13 = []
    scale = {"a_max": 1.0, "f_max": 1e-3, "s_max": 1e3, "c_min": 1.0}
    units = {"a_max": "m/s²", "f_max": "kN", "s_max": "mm", "c_min": "m"}
    for condition in ("cond1", "cond2"):
        for key in ("a_max", "f_max", "s_max", "c_min"):
            name = f"{condition}.{key}"
            if name not in chosen.get("predicted", {}):
                continue
            predicted = chosen["predicted"][name] * scale[key]
            real = chosen["landings"][condition][key] * scale[key]
            table13.append({"name": name, "unit": units[key], "surrogate": predicted, "real": real,
                            "error_percent": _percent(predicted, real)})
    return {"table12": table12, "parameters": parameters, "table13": table13}


# --- the studies -------------------------------------------------------------------------------------


def optimize_study(doe_dir: str | Path, algorithm: str = "amga", *, seed: int = 1,
                   settings: Settings = FULL, simulator: Callable | None = None,
                   reused: list | None = None, figures: bool = True,
                   optimum: dict | None = None, baseline: dict | None = None,
                   workers: int | None = None) -> dict:
    """`rlv optimize DIR`: CO, verification, baseline comparison and figures for one algorithm
    (the other algorithm's front is drawn too if DIR holds it)."""
    from .report import plot_changes, plot_pareto_fronts, plot_subject_histories

    doe_dir = Path(doe_dir)
    cfg = doe_config(doe_dir)
    if optimum is None:
        optimum = optimize_dir(doe_dir, algorithm, seed=seed, settings=settings, reused=reused,
                               workers=workers)
    verification = verify_dir(doe_dir, optimum, settings=settings, simulator=simulator,
                              reused=reused)
    if baseline is None:
        baseline = run_baseline(cfg, doe_dir, simulator=simulator, reused=reused)
    chosen = next((t for t in verification["tried"] if t["index"] == verification["chosen"]), None)
    out = {"algorithm": algorithm, "optimum": optimum, "verification": verification,
           "baseline": baseline, "chosen": chosen,
           "comparison": comparison(baseline, chosen) if chosen else None, "figures": {}}
    if figures:
        fronts = {}
        for name in ALGORITHMS:
            path = doe_dir / f"optimize_{name}.json"
            if name == algorithm:
                fronts[f"CO {name.upper()}"] = optimum["F"]
            elif path.is_file():
                fronts[f"CO {name.upper()}"] = json.loads(path.read_text())["F"]
        if (doe_dir / "all_at_once.json").is_file():
            fronts["all-at-once NSGA-II"] = json.loads((doe_dir / "all_at_once.json").read_text())["F"]
        base_f = (baseline["landings"]["cond1"]["a_max"], baseline["geometry"]["l_max"])
        chosen_points = {}
        for name in ALGORITHMS:
            path = doe_dir / f"verification_{name}.json"
            record = chosen if name == algorithm else None
            if record is None and name != algorithm and path.is_file():
                other = json.loads(path.read_text())
                record = next((t for t in other["tried"] if t["index"] == other["chosen"]), None)
            if record is not None:
                chosen_points[f"chosen by {name.upper()} (surrogates at the simulated design)"] = record["F"]
        out["figures"]["fronts"] = str(plot_pareto_fronts(
            fronts, doe_dir / "fig15_pareto_fronts.png", chosen=chosen_points or None,
            baseline=base_f))
        histories = {name.upper(): json.loads((doe_dir / f"optimize_{name}.json").read_text())["history"]
                     for name in ALGORITHMS if (doe_dir / f"optimize_{name}.json").is_file()}
        out["figures"]["histories"] = str(plot_subject_histories(
            histories, doe_dir / "fig14_subject_histories.png", epsilon=optimum["epsilon"]))
        if chosen:
            changes = {row["key"]: row["change_percent"] for row in out["comparison"]["table12"]}
            out["figures"]["changes"] = str(plot_changes(
                changes, doe_dir / f"fig17_changes_{algorithm}.png", paper=PAPER_CHANGES))
        out["baseline_objectives"] = base_f
    return out


def reproduce(cfg: Config, out_dir: str | Path, *, settings: Settings = FULL,
              workers: int | None = None, seed: int = 0, co_seed: int = 1,
              simulator: Callable | None = None, log: Callable[[str], None] | None = None,
              doe_progress: Callable[[int, int], None] | None = None,
              fit_progress: Callable[[int, int], None] | None = None) -> dict:
    """The whole study into ``out_dir`` (module docstring); returns the summary also written to
    DIR/reproduce.json, and writes DIR/report.md."""
    from .doe import run_doe
    from .fitting import fit_doe

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    say = log or (lambda message: None)
    reused: list[str] = []
    timings: dict[str, float] = {}
    started = time.perf_counter()

    def timed(name: str, function: Callable):
        start = time.perf_counter()
        value = function()
        timings[name] = time.perf_counter() - start
        return value

    say("baseline: geometry and both critical landings")
    baseline = timed("baseline", lambda: run_baseline(cfg, out_dir, simulator, reused))

    say(f"DOE: {settings.samples} samples")
    doe = timed("doe", lambda: run_doe(cfg, out_dir, settings.samples, workers=workers, seed=seed,
                                       progress=doe_progress))
    state_path = out_dir / "reproduce_state.json"
    state = json.loads(state_path.read_text()) if state_path.is_file() else {}
    if doe["evaluated"] == 0:
        reused.append("doe.sqlite")
    else:  # the DOE's time summed over the runs that evaluated samples (it may be resumed)
        state["doe_wall_time"] = state.get("doe_wall_time", 0.0) + timings["doe"]
        state["doe_evaluated"] = state.get("doe_evaluated", 0) + doe["evaluated"]
        _write(state_path, state)
    fit_inputs = _jsonable({**_doe_inputs(out_dir), "validate": settings.validate})
    if ((state.get("fit") == fit_inputs or _fit_matches(out_dir, fit_inputs))
            and (out_dir / "surrogates.json").is_file() and (out_dir / "fit.json").is_file()):
        reused.append("surrogates.json")
        timings["fit"] = 0.0
    else:
        say(f"surrogates: fit and validate on {settings.validate} fresh designs")
        timed("fit", lambda: fit_doe(out_dir, validate=settings.validate, workers=workers,
                                     progress=fit_progress, cfg=cfg))
        state["fit"] = fit_inputs
        state["fit_wall_time"] = timings["fit"]
        _write(state_path, state)
    fit = json.loads((out_dir / "fit.json").read_text())

    studies, optima = {}, {}
    for algorithm in ALGORITHMS:
        say(f"CO with {algorithm.upper()} ({settings.co_evals} system evaluations)")
        optima[algorithm] = timed(f"co_{algorithm}", lambda: optimize_dir(
            out_dir, algorithm, seed=co_seed, settings=settings, reused=reused, workers=workers))
    say("all-at-once check (NSGA-II on objectives and all constraints)")
    aao = timed("all_at_once", lambda: all_at_once_dir(out_dir, seed=co_seed, settings=settings,
                                                       reused=reused))
    for algorithm in ALGORITHMS:
        say(f"verification of the {algorithm.upper()} optimum by real landings")
        studies[algorithm] = timed(f"verify_{algorithm}", lambda: optimize_study(
            out_dir, algorithm, seed=co_seed, settings=settings, simulator=simulator, reused=reused,
            optimum=optima[algorithm], baseline=baseline))

    from .optim.landing_problem import front_igd

    igd = {algorithm: front_igd(studies[algorithm]["optimum"]["F"], aao["F"]) for algorithm in ALGORITHMS}
    igd["amga_vs_nsga2"] = front_igd(studies["amga"]["optimum"]["F"], studies["nsga2"]["optimum"]["F"])
    timings["total"] = time.perf_counter() - started
    # when each step was computed (this run or an earlier one): its own wall time
    computed = {"baseline": baseline.get("step_wall_time"), "doe": state.get("doe_wall_time"),
                "fit": state.get("fit_wall_time")}
    for algorithm in ALGORITHMS:
        computed[f"co_{algorithm}"] = optima[algorithm].get("step_wall_time")
        computed[f"verify_{algorithm}"] = studies[algorithm]["verification"].get("step_wall_time")
    computed["all_at_once"] = aao.get("step_wall_time")
    summary = {"out_dir": str(out_dir), "quick": settings.quick, "settings": settings.__dict__,
               "config_source": cfg.source, "config_digest": cfg.digest(),
               "baseline": baseline, "doe": {k: doe[k] for k in ("samples", "evaluated", "resumed",
                                                                 "counts", "wall_time")},
               "fit": {"responses": fit.get("responses"), "validation": fit.get("validation")},
               "all_at_once": {"n": len(aao["F"]), "wall_time": aao.get("wall_time")},
               "igd": igd, "studies": studies, "reused": sorted(set(reused)), "timings": timings,
               "computed_times": computed,
               "machine": {"machine": platform.machine(), "python": platform.python_version()},
               "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}
    summary["report"] = str(write_report(out_dir, summary))
    _write(out_dir / "reproduce.json", summary)
    return summary


# --- report ---------------------------------------------------------------------------------------------


def _fmt(value, digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    value = float(value)
    if not math.isfinite(value):
        return "-"
    return f"{value:.{digits}g}"


def write_report(out_dir: str | Path, summary: Mapping) -> Path:
    """DIR/report.md: every table and figure of the study (relative image links)."""
    from .report import markdown_table

    out_dir = Path(out_dir)
    lines: list[str] = ["# Reproduction: landing-leg optimisation (Lei et al. 2022)", ""]
    if summary["quick"]:
        lines += ["> **QUICK RUN** (`--quick`): small DOE, short validation, small GA budgets, for "
                  "the smoke test. Its numbers are *not* the study's; run without `--quick` for them.",
                  ""]
    s = summary["settings"]
    lines += [f"Config `{summary['config_source']}` (digest {summary['config_digest']}), "
              f"{summary['date']}, machine {summary['machine']['machine']}.",
              f"DOE {s['samples']} samples (cond1, cond2); surrogates validated on {s['validate']} "
              f"fresh designs; CO {s['co_evals']} system evaluations per algorithm (population "
              f"{s['pop_size']}), ASA {s['asa_evals']} + {s['asa_polish']} evaluations per subject "
              f"solve; all-at-once NSGA-II {s['aao_evals']} evaluations.", ""]
    if summary.get("reused"):
        lines += [f"Reused from an earlier run: {', '.join(summary['reused'])}.", ""]

    lines += _summary_lines(summary)

    # surrogate accuracy
    responses = summary["fit"].get("responses") or {}
    if responses:
        rows = []
        for name, row in responses.items():
            rows.append([name, row.get("kernel", "-"), _fmt(row.get("cv_r2")), _fmt(row.get("cv_rmse")),
                         _fmt(row.get("test_r2")), _fmt(row.get("test_rmse"))])
        lines += ["## Surrogates (Table 9)", "",
                  markdown_table(["response", "kernel", "CV R²", "CV RMSE", "test R²", "test RMSE"], rows),
                  "", "![predicted vs actual](fit_predicted_vs_actual.png)", ""]

    notes = next(iter(summary["studies"].values()))["optimum"].get("notes", [])
    stability = next(iter(summary["studies"].values()))["optimum"].get("stability", {})
    lines += ["## Collaborative optimisation", ""]
    for condition, row in stability.items():
        lines.append(f"- DOE {condition}: {row['ok']} successful landings, {row['unstable']} unstable.")
    lines += [f"- {note}" for note in notes] + [""]
    rows = []
    for algorithm, study in summary["studies"].items():
        optimum = study["optimum"]
        F = np.asarray(optimum["F"], float).reshape(-1, len(optimum["objective_names"]))
        counts = optimum["counts"]
        asa_runs = sum(c["asa_runs"] for c in counts.values())
        shorts = sum(c["short_circuits"] for c in counts.values())
        rows.append([f"CO {algorithm.upper()}", str(len(F)),
                     f"{F[:, 0].min():.3f} - {F[:, 0].max():.3f}" if len(F) else "-",
                     f"{F[:, 1].min():.4f} - {F[:, 1].max():.4f}" if len(F) else "-",
                     _fmt(summary["igd"][algorithm]), f"{optimum['wall_time']:.1f}",
                     f"{shorts} / {asa_runs}"])
    rows.append(["all-at-once NSGA-II", str(summary["all_at_once"]["n"]), "", "", "-",
                 _fmt(summary["all_at_once"]["wall_time"], 3), "-"])
    lines += ["AMGA vs NSGA-II at the system level (the paper's Fig. 15), against the all-at-once "
              "front (IGD on objectives normalised by the all-at-once front's range; 0 = the same "
              f"front). IGD of the AMGA front against the NSGA-II front: "
              f"{_fmt(summary['igd']['amga_vs_nsga2'])}.", "",
              markdown_table(["front", "points", "a_max cond1 (m/s²)", "L_max (m)",
                              "IGD vs all-at-once", "wall time (s)", "short circuits / ASA runs"], rows),
              "", "![Pareto fronts](fig15_pareto_fronts.png)", "",
              "Subject convergence (Fig. 14), per window of system evaluations: above, the share "
              "of the system targets each subject accepts as they are (J* <= epsilon); below, their "
              "median and largest J* (0 drawn at 1e-12). The GA's offspring keep straddling the "
              "constraint boundaries where the front lies, so the largest J* stays above epsilon "
              "and the share of the subjects bounding the front stays below 100 %.", "",
              "![subject histories](fig14_subject_histories.png)", ""]

    for algorithm, study in summary["studies"].items():
        lines += [f"## Verification of the {algorithm.upper()} optimum", ""]
        verification = study["verification"]
        lines += ["Candidates in order of distance to the ideal point (normalised objectives). Each "
                  "CO target is first turned into the nearest design meeting every subject's "
                  f"constraints at once, surrogate constraints backed off by {MARGIN_RMSE:g} x their "
                  f"test RMSE and alpha by {ALPHA_MARGIN_DEG} deg (a relaxed CO target is only within "
                  "sqrt(epsilon) of consistency, on the constraint boundary); that design is "
                  "simulated.", ""]
        if verification.get("from_infeasible_targets"):
            lines += ["No CO point met J* <= epsilon for every subject: the candidates below are the "
                      "final system points whatever their J*.", ""]
        for record in verification["tried"]:
            moved = record.get("moved")
            moved = "" if moved is None else f" (design {moved:.4f} from the CO target, scaled)"
            verdict = "meets every requirement" if record["ok"] else "fails " + ", ".join(
                f"{k} ({_fmt(record['checks'][k]['value'])} vs limit {_fmt(record['checks'][k]['limit'])})"
                for k in record["failed"])
            lines.append(f"- candidate {record['index']}{moved}: real landings: {verdict}")
        lines.append("")
        chosen = study["chosen"]
        if chosen is None:
            lines += ["**No candidate met every requirement in the real runs.**", ""]
            continue
        checks = chosen["checks"]
        lines += [markdown_table(["requirement", "real value", "limit", "met"],
                                 [[k, _fmt(c["value"]), _fmt(c["limit"]), "yes" if c["ok"] else "**no**"]
                                  for k, c in checks.items()]), ""]
        table = study["comparison"]
        lines += ["Surrogate vs real for the chosen design (Table 13):", "",
                  markdown_table(["response", "unit", "surrogate", "real", "error (%)"],
                                 [[r["name"], r["unit"], _fmt(r["surrogate"]), _fmt(r["real"]),
                                   f"{r['error_percent']:+.2f}"] for r in table["table13"]]), "",
                  "Design parameters, baseline vs optimum:", "",
                  markdown_table(["parameter", "baseline", "optimum", "change (%)"],
                                 [[r["name"], _fmt(r["baseline"], 5), _fmt(r["optimum"], 5),
                                   f"{r['change_percent']:+.2f}"] for r in table["parameters"]]), "",
                  "Responses, baseline vs optimum (Table 12; real landings for both):", "",
                  markdown_table(["response", "baseline", "optimum", "change (%)", "paper (%)", "vs paper"],
                                 [[r["label"], _fmt(r["baseline"]), _fmt(r["optimum"]),
                                   f"{r['change_percent']:+.2f}",
                                   "-" if r["paper_percent"] is None else f"{r['paper_percent']:+.2f}",
                                   _versus_paper(r)] for r in table["table12"]]), "",
                  f"![changes](fig17_changes_{algorithm}.png)", ""]

    t, computed = summary["timings"], summary.get("computed_times", {})
    lines += ["## Time", "", "Wall time of each step in this run (a reused step costs only its "
              "reading) and when it was computed (this run or an earlier one; the DOE summed over "
              "the runs that evaluated samples, unknown when another command ran it).", "",
              markdown_table(["step", "this run (s)", "when computed (s)"],
                             [[k, f"{v:.1f}", _fmt(computed.get(k), 4)] for k, v in t.items()]), ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path


def _summary_lines(summary: Mapping) -> list[str]:
    """The verdict first: requirements met for real, improvements beside the paper's, IGD."""
    lines = ["## Summary", ""]
    for algorithm, study in summary["studies"].items():
        chosen = study["chosen"]
        if chosen is None:
            lines.append(f"- **{algorithm.upper()}**: no Pareto candidate met every requirement in "
                         f"the real landings ({len(study['verification']['tried'])} tried).")
            continue
        rejected = len(study["verification"]["tried"]) - 1
        rows = {r["key"]: r for r in study["comparison"]["table12"]}
        changes = ", ".join(
            f"{key} {rows[key]['change_percent']:+.2f} % (paper {paper:+.2f} %: "
            f"{'matches or beats' if _versus_paper(rows[key]) == 'matches or beats' else 'SHORT'})"
            for key, paper in PAPER_CHANGES.items())
        lines.append(f"- **{algorithm.upper()}**: the chosen design meets every requirement in the "
                     f"real landings of cond1 and cond2 ({rejected} nearer candidate(s) rejected by "
                     f"their real landings first). Against the baseline: {changes}.")
    igd = summary["igd"]
    lines.append(f"- IGD against the all-at-once front: AMGA {_fmt(igd.get('amga'))}, NSGA-II "
                 f"{_fmt(igd.get('nsga2'))} (AMGA against NSGA-II {_fmt(igd.get('amga_vs_nsga2'))}).")
    return lines + [""]


def _versus_paper(row: Mapping) -> str:
    paper = row.get("paper_percent")
    if paper is None or row.get("change_percent") is None:
        return ""
    better = row["change_percent"] >= paper if paper > 0 else row["change_percent"] <= paper
    return "matches or beats" if better else "**short of it**"
