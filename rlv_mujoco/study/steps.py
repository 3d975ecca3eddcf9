"""The paper's steps on a study directory (docs/method.md sections 2-9): the baseline, the CO
with AMGA or NSGA-II, the all-at-once check, verification by real landings, the comparison
tables, and `rlv optimize DIR` (:func:`optimize_study`) which strings the last four together.

Each step is a cached step of the study directory (study.directory): its JSON records the
digests of what it was computed from, and a rerun reuses it only when they, the code's version
and the stored result itself are unchanged. Steps return results and draw nothing: the
pipeline (study.pipeline) and the CLI draw the figures (study.report).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from ..config import Config, design_vector
from ..errors import RlvError
from ..landing import simulate
from ..optim.landing_problem import (
    build_landing_problem, evaluate_design, nearest_consistent, nondominated, solve_all_at_once, solve_co,
    verify_candidates,
)
from ..parallel import check_workers, default_workers
from ..progress import Phases, Progress, no_phases
from ..responses import compared as compared_responses
from ..responses import response, surrogate_names
from .directory import StudyDir, digest
from .results import (
    ALGORITHMS, ALL_AT_ONCE, ALPHA_MARGIN_DEG, BASELINE, FULL, MARGIN_RMSE, PAPER_CHANGES, AllAtOnce, Baseline,
    Comparison, Optimum, OptimizeStudy, Settings, Verification, front_file, optimum_file, verification_file,
)

__all__ = [
    "study_settings", "constraint_margins", "fit_margins", "run_baseline", "optimize_dir", "all_at_once_dir",
    "verify_dir", "comparison", "optimize_study", "MARGIN_RULE",
]

MARGIN_RULE = f"nearest consistent design, {MARGIN_RMSE} x test RMSE, alpha {ALPHA_MARGIN_DEG} deg"


def study_settings(out_dir: str | Path) -> Settings:
    """The settings `reproduce` last used in DIR (DIR/reproduce.json), else :data:`FULL`."""
    return StudyDir(out_dir).settings()


# --- helpers -------------------------------------------------------------------------------------


def _simulate(cfg: Config, condition: str) -> dict:
    out = simulate(cfg, condition, record=False).to_dict()
    out.pop("trajectory", None)
    return out


def _simulator_name(simulator: Callable | None) -> str:
    return "mujoco" if simulator is None else getattr(simulator, "__name__", "custom")


def constraint_margins(study: StudyDir) -> dict[str, float]:
    """Back-off of each constraint for the design to simulate: MARGIN_RMSE x the surrogate's
    RMSE on the fresh validation designs (its CV RMSE without them); alpha ALPHA_MARGIN_DEG."""
    return fit_margins(study.fit_summary().get("responses") or {})


def fit_margins(rows: Mapping[str, Mapping]) -> dict[str, float]:
    """:func:`constraint_margins` from fit.json rows (response -> scores)."""
    margins = {"alpha_deg": ALPHA_MARGIN_DEG, "margin": 1e-4}
    for name, row in rows.items():
        rmse = row.get("test_rmse") if row.get("test_rmse") is not None else row.get("cv_rmse")
        if rmse is not None and math.isfinite(rmse):
            margins[name] = MARGIN_RMSE * float(rmse)
    return margins


def _surrogate_inputs(study: StudyDir) -> dict:
    """The digests every step on the surrogates is computed from: the DOE's config and contents
    and the surrogate files (checked to belong to that DOE first)."""
    study.check_surrogates()
    return {"config": study.doe_meta()["config_digest"], "doe": study.doe_digest(),
            "surrogates": study.surrogates_digest()}


def _problem(study: StudyDir, settings: Settings, seed: int, workers: int = 1):
    """The landing CO on DIR's (checked) surrogates; with them and the DOE's stability."""
    stability = study.doe_stability()
    surrogates = study.surrogates()
    problem = build_landing_problem(
        study.config(), surrogates, stable={c: s.all_stable for c, s in stability.items()},
        max_evals=settings.asa_evals, polish_evals=settings.asa_polish, seed=seed, workers=workers)
    return problem, stability, surrogates


# --- steps ---------------------------------------------------------------------------------------


def run_baseline(cfg: Config, out_dir: str | Path, simulator: Callable | None = None,
                 reused: list | None = None) -> Baseline:
    """Geometry and both critical landings of the config's own design (DIR/baseline.json)."""
    study = StudyDir(out_dir)
    study.path.mkdir(parents=True, exist_ok=True)
    inputs = {"config_digest": cfg.digest()}
    if simulator is not None:
        inputs["simulator"] = _simulator_name(simulator)
    return study.cached(BASELINE, Baseline, inputs, lambda: Baseline(
        **evaluate_design(cfg, design_vector(cfg), simulator or _simulate)), reused=reused)


def optimize_dir(doe_dir: str | Path, algorithm: str = "amga", *, seed: int = 1,
                 settings: Settings = FULL, reused: list | None = None, force: bool = False,
                 workers: int | None = None, progress: Progress | None = None) -> Optimum:
    """The landing CO on DIR's surrogates with AMGA or NSGA-II: DIR/optimize_<algorithm>.json
    (Pareto set Z, objectives F, J, histories, counts) and .npz (Z, F, J). ``workers``
    processes share out the subject solves (default: one per CPU; the result is the same)."""
    workers = check_workers(default_workers() if workers is None else workers)
    if algorithm not in ALGORITHMS:
        raise RlvError(f"algorithm: expected one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    study = StudyDir(doe_dir)
    inputs = {**_surrogate_inputs(study), "algorithm": algorithm, "seed": seed, **settings.co_inputs()}

    def compute() -> Optimum:
        problem, stability, _surrogates = _problem(study, settings, seed, workers)
        start = time.perf_counter()
        with problem.co:  # its worker processes, if any, end with the run
            result = solve_co(problem, algorithm, n_eval=settings.co_evals, pop_size=settings.pop_size,
                              seed=seed, progress=progress)
        wall = time.perf_counter() - start
        keep = np.flatnonzero(result.feasible)
        return Optimum(
            algorithm=algorithm, names=problem.names, objective_names=problem.objective_names,
            notes=problem.notes, stability=stability, epsilon=problem.co.epsilon,
            Z=result.Z[keep], F=result.F[keep], J=result.J[keep],
            n_infeasible_dropped=int(len(result.F) - len(keep)),
            # the final points whatever their J, for when none is feasible
            final_Z=result.Z, final_F=result.F, final_J=result.J, history=result.history,
            counts=result.counts, n_system_evals=result.n_system_evals, wall_time=wall)

    optimum = study.cached(optimum_file(algorithm), Optimum, inputs, compute, reused=reused, force=force)
    _write_front(study.file(front_file(algorithm)), optimum)
    return optimum


def _write_front(path: Path, optimum: Optimum) -> None:
    """DIR/optimize_<algorithm>.npz: Z, F, J of the stored optimum (rewritten if it differs)."""
    arrays = {"Z": optimum.Z, "F": optimum.F, "J": optimum.J}
    try:
        with np.load(path, allow_pickle=False) as stored:
            if all(np.array_equal(stored[k], v) for k, v in arrays.items()):
                return
    except (OSError, KeyError, ValueError):
        pass
    np.savez(path, **arrays)


def all_at_once_dir(doe_dir: str | Path, *, seed: int = 1, settings: Settings = FULL,
                    reused: list | None = None) -> AllAtOnce:
    """NSGA-II on the objectives and every constraint directly (DIR/all_at_once.json)."""
    study = StudyDir(doe_dir)
    inputs = {**_surrogate_inputs(study), "seed": seed, "aao_evals": settings.aao_evals,
              "aao_pop": settings.aao_pop}

    def compute() -> AllAtOnce:
        problem, _stability, _surrogates = _problem(study, settings, seed)
        out = solve_all_at_once(problem, n_eval=settings.aao_evals, pop_size=settings.aao_pop, seed=seed)
        keep = nondominated(out["F"])
        return AllAtOnce(names=problem.names, objective_names=problem.objective_names,
                         Z=out["Z"][keep], F=out["F"][keep], wall_time=out["wall_time"])

    return study.cached(ALL_AT_ONCE, AllAtOnce, inputs, compute, reused=reused)


def verify_dir(doe_dir: str | Path, optimum: Optimum, *, settings: Settings = FULL,
               simulator: Callable | None = None, reused: list | None = None,
               progress: Progress | None = None) -> Verification:
    """Real landings of the Pareto set, nearest the ideal point first, until one meets every
    requirement (DIR/verification_<algorithm>.json), with the surrogates' predictions of it."""
    study = StudyDir(doe_dir)
    inputs = {**_surrogate_inputs(study), "optimum": optimum.content_digest(),
              "fit": digest(study.fit_summary().get("responses")),
              "max_candidates": settings.max_candidates, "margins": MARGIN_RULE,
              "simulator": _simulator_name(simulator)}
    return study.cached(verification_file(optimum.algorithm), Verification, inputs,
                        lambda: _verify(study, optimum, settings, simulator, progress), reused=reused)


def _verify(study: StudyDir, optimum: Optimum, settings: Settings, simulator: Callable | None,
            progress: Progress | None = None) -> Verification:
    Z, F, relaxed = optimum.candidates
    problem, _stability, surrogates = _problem(study, settings, 1)
    margins = constraint_margins(study)
    search = verify_candidates(
        study.config(), optimum.names, Z, F, simulator=simulator or _simulate,
        max_candidates=settings.max_candidates, repair=lambda z: nearest_consistent(problem, z, margins),
        progress=progress)
    span = problem.bounds[:, 1] - problem.bounds[:, 0]
    for candidate in search.tried:
        X = np.array([[candidate.design[n] for n in optimum.names]])
        candidate.predicted = {k: float(v[0]) for k, v in surrogates.predict(X).items()}
        candidate.F_target = F[candidate.index].tolist()
        candidate.F = problem.objectives(X)[0].tolist()  # at the design simulated
        target = np.array([candidate.target[n] for n in optimum.names])
        candidate.moved = float(np.linalg.norm((X[0] - target) / span))
    return Verification(algorithm=optimum.algorithm, from_infeasible_targets=relaxed, margins=margins,
                        chosen=search.chosen, tried=search.tried)


# --- comparison tables -----------------------------------------------------------------------------


def _percent(new: float, old: float) -> float:
    return 100.0 * (new - old) / abs(old) if old else math.nan


def _landing_row(name: str, condition: str):
    entry = response(name)
    unit = f" ({entry.display_unit})" if entry.display_unit else ""

    def value(r):  # None: a response the landing did not report (eta, in a study made before it)
        got = r.landings[condition].get(name)
        return None if got is None else got * entry.scale

    return name, f"{name} {condition}{unit}", value


def _geometry_row(key: str, label: str, name: str):
    return key, label, lambda r: r.geometry[name]


#: The geometry's rows of the paper's Table 12: (key, label, value of an evaluated design).
GEOMETRY_ROWS = (_geometry_row("alpha", "alpha (deg)", "alpha_deg"), _geometry_row("L_max", "L_max (m)", "l_max"),
                 _geometry_row("e", "e (m)", "margin"))


#: The paper's order of Table 12's rows; a compared response it does not name comes after them.
TABLE12_ORDER = ("a_max", "f_max", "c_min", "alpha", "L_max", "e", "s_max", "eta")


def table12_rows() -> list[tuple]:
    """The rows of the paper's Table 12, read from the response registry when asked: every landing
    response it compares (``Response.compared``) and the geometry's, in the paper's order."""
    rows = [_landing_row(entry.name, entry.compared) for entry in compared_responses()] + list(GEOMETRY_ROWS)
    return sorted(rows, key=lambda row: TABLE12_ORDER.index(row[0]) if row[0] in TABLE12_ORDER else len(TABLE12_ORDER))


def comparison(baseline, chosen) -> Comparison:
    """Table 12 (baseline vs optimum, % change) and Table 13 (surrogate vs real) of a chosen
    candidate against the baseline (each with ``design``, ``geometry``, ``landings``; the
    candidate with the surrogates' ``predicted`` values too)."""
    table12 = []
    for key, label, get in table12_rows():
        if get(baseline) is None or get(chosen) is None:
            continue
        old, new = float(get(baseline)), float(get(chosen))
        table12.append({"key": key, "label": label, "baseline": old, "optimum": new,
                        "change_percent": _percent(new, old), "paper_percent": PAPER_CHANGES.get(key)})
    parameters = [{"name": n, "baseline": float(baseline.design[n]), "optimum": float(v),
                   "change_percent": _percent(float(v), float(baseline.design[n]))}
                  for n, v in chosen.design.items()]
    table13 = []
    for condition in chosen.landings:
        for key in surrogate_names():
            name, entry = f"{condition}.{key}", response(key)
            if name not in chosen.predicted:
                continue
            predicted = chosen.predicted[name] * entry.scale
            real = chosen.landings[condition][key] * entry.scale
            table13.append({"name": name, "unit": entry.display_unit, "surrogate": predicted, "real": real,
                            "error_percent": _percent(predicted, real)})
    return Comparison(table12=table12, parameters=parameters, table13=table13)


# --- the studies -------------------------------------------------------------------------------------




def co_phase(algorithm: str) -> str:
    """The progress line of a CO."""
    return f"CO {algorithm.upper()}"


def verification_phase(algorithm: str) -> str:
    """The progress line of a verification."""
    return f"verification {algorithm.upper()}"


def optimize_study(doe_dir: str | Path, algorithm: str = "amga", *, seed: int = 1,
                   settings: Settings = FULL, simulator: Callable | None = None,
                   reused: list | None = None, optimum: Optimum | None = None,
                   baseline: Baseline | None = None, workers: int | None = None,
                   progress: Phases | None = None) -> OptimizeStudy:
    """`rlv optimize DIR`: CO, verification and the baseline comparison for one algorithm
    (its figures: study.report.draw_optimize_figures). ``progress``: the phases of the work
    (the CO's system evaluations, the candidates verified)."""
    phases = progress or no_phases
    cfg = StudyDir(doe_dir).config()
    if optimum is None:
        optimum = optimize_dir(doe_dir, algorithm, seed=seed, settings=settings, reused=reused,
                               workers=workers, progress=phases(co_phase(algorithm), "evaluations"))
    verification = verify_dir(doe_dir, optimum, settings=settings, simulator=simulator, reused=reused,
                              progress=phases(verification_phase(algorithm), "candidates"))
    if baseline is None:
        baseline = run_baseline(cfg, doe_dir, simulator=simulator, reused=reused)
    chosen = verification.chosen_candidate
    return OptimizeStudy(algorithm=algorithm, optimum=optimum, verification=verification,
                         baseline=baseline, chosen=chosen,
                         comparison=comparison(baseline, chosen) if chosen else None)
