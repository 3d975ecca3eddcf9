"""The paper end to end (docs/method.md sections 2-10), `rlv reproduce`: baseline, DOE, surrogates,
CO with AMGA and NSGA-II, the all-at-once check, verification by real landings, the robust stage
when asked, the figures and a markdown report.

Everything lands in one study directory (study.results lists its files), with the layout of
``rlv doe --out DIR`` so that ``rlv fit DIR`` and ``rlv optimize DIR`` work on it too. Each step
is a cached step (study.directory): a rerun reuses a step only when what it was computed from,
the code's version and the stored result itself are unchanged. The steps return results; this
module draws their figures (study.report) and writes DIR/reproduce.json and DIR/report.md.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..compiled_laws import load_compiled_laws
from ..config import Config
from ..doe import default_conditions, run_doe
from ..errors import ConfigError, RlvError
from ..execution import Executor, executing
from ..optim.landing_problem import front_igd
from ..progress import Phases, no_phases
from ..resources import INIT_HINT
from .directory import StudyDir, read_json_or_none, write_json
from .fit import fit_doe, fit_inputs
from .report import draw_fit_figure, draw_optimize_figures, draw_robust_figures, write_report
from .results import (
    ALGORITHMS, DOE, FULL, REPRODUCE, STATE, SURROGATES, AllAtOnce, Baseline, DoeSummary, FitSummary,
    ReproduceSummary, RobustSettings, RobustStudy, Settings,
)
from .robust import robust_design
from .steps import all_at_once_dir, co_phase, optimize_dir, optimize_study, run_baseline

__all__ = ["reproduce", "check_robust_stage"]


def check_robust_stage(cfg: Config, robust: RobustSettings | None) -> None:
    """The robust stage lands the design across the config's [dispersion]: without one it can
    only fail, after the DOE and the CO (minutes to hours). Refused at the start, one line."""
    if robust is not None and cfg.dispersion is None:
        raise ConfigError("dispersion: missing table, which the robust stage lands the designs across "
                          f"(reference.toml has one: {INIT_HINT}); add one, or run without the robust stage (--no-robust)")


class _Run:
    """One `rlv reproduce`: the study, its settings, what it reused, each step's wall time."""

    def __init__(self, cfg: Config, out_dir: str | Path, settings: Settings, workers: int | None,
                 log: Callable[[str], None] | None, executor: Executor):
        self.cfg, self.settings, self.workers, self.executor = cfg, settings, workers, executor
        self.study = StudyDir(out_dir)
        self.study.path.mkdir(parents=True, exist_ok=True)
        self.say = log or (lambda message: None)
        self.reused: list[str] = []
        self.timings: dict[str, float] = {}
        state = read_json_or_none(self.study.file(STATE))
        self.state = state if isinstance(state, dict) else {}

    def timed(self, name: str, function: Callable):
        start = time.perf_counter()
        value = function()
        self.timings[name] = time.perf_counter() - start
        return value

    def doe(self, seed: int, progress: Callable | None) -> dict:
        self.say(f"DOE: {self.settings.samples} samples")
        doe = self.timed("doe", lambda: run_doe(self.cfg, self.study.path, self.settings.samples,
                                                executor=self.executor, seed=seed, progress=progress))
        if doe["evaluated"] == 0:
            self.reused.append(DOE)
        else:  # the DOE's time summed over the runs that evaluated samples (it may be resumed)
            self.state["doe_wall_time"] = self.state.get("doe_wall_time", 0.0) + self.timings["doe"]
            self.state["doe_evaluated"] = self.state.get("doe_evaluated", 0) + doe["evaluated"]
            write_json(self.study.file(STATE), self.state)
        return doe

    def fit(self, progress: Callable | None) -> FitSummary:
        """The surrogates of the DOE: reused when DIR holds a fit of this DOE's contents with the
        same validation (whichever command made it), else fitted and its figure drawn."""
        study, settings = self.study, self.settings
        fit = study.fit_summary()
        try:
            current = fit.get("inputs") == fit_inputs(study, settings.validate) and \
                fit.get("surrogates") == study.surrogates_digest()
            if current:
                study.check_surrogates()
        except RlvError:  # absent, or fitted on something else
            current = False
        if current:
            self.reused.append(SURROGATES + ".json")
            return FitSummary(responses=fit.get("responses"), validation=fit.get("validation"))
        self.say(f"surrogates: fit and validate on {settings.validate} fresh designs")
        start = time.perf_counter()
        report = fit_doe(study.path, validate=settings.validate, workers=self.workers, progress=progress,
                         cfg=self.cfg, executor=self.executor)
        self.state["fit_wall_time"] = time.perf_counter() - start
        write_json(study.file(STATE), self.state)
        draw_fit_figure(report)
        return FitSummary(responses=report.responses, validation=report.validation)

    def computed_times(self, baseline: Baseline, optima: dict, studies: dict, aao: AllAtOnce,
                       robust: RobustStudy | None) -> dict:
        """When each step was computed (this run or an earlier one): its own wall time."""
        computed = {"baseline": baseline.step_wall_time, "doe": self.state.get("doe_wall_time"),
                    "fit": self.state.get("fit_wall_time")}
        for algorithm in ALGORITHMS:
            computed[f"co_{algorithm}"] = optima[algorithm].step_wall_time
            computed[f"verify_{algorithm}"] = studies[algorithm].verification.step_wall_time
        computed["all_at_once"] = aao.step_wall_time
        if robust is not None:
            computed["robust"] = robust.step_wall_time
        return computed


def reproduce(cfg: Config, out_dir: str | Path, *, settings: Settings = FULL,
              workers: int | None = None, seed: int = 0, co_seed: int = 1,
              simulator: Callable | None = None, log: Callable[[str], None] | None = None,
              progress: Phases | None = None,
              robust: RobustSettings | None = None, scheduler: Any = None,
              executor: Executor | None = None) -> ReproduceSummary:
    """The whole study into ``out_dir`` (module docstring); returns the summary also written to
    DIR/reproduce.json, and writes DIR/report.md. ``progress``: the phases of the work
    (rlv_mujoco.progress); ``robust``: the robust stage's settings (None: no robust stage).
    The landings of the DOE, the fit's validation and the robust stage run on ``executor``
    (:class:`rlv_mujoco.execution.Executor`), else on ``workers`` local processes or on Dask
    (``scheduler``: "local" or an address); the fits and the CO's subject solves on ``workers``
    local processes, the verification's few landings here."""
    check_robust_stage(cfg, robust)
    with executing(executor, workers, scheduler, load_compiled_laws) as where:
        return _reproduce(_Run(cfg, out_dir, settings, workers, log, where), seed, co_seed, simulator, progress,
                          robust)


def _reproduce(run: _Run, seed: int, co_seed: int, simulator: Callable | None, progress: Phases | None,
               robust: RobustSettings | None) -> ReproduceSummary:
    cfg, settings, workers = run.cfg, run.settings, run.workers
    study, say, reused, timed = run.study, run.say, run.reused, run.timed
    started = time.perf_counter()
    say("baseline: geometry and both critical landings")
    baseline = timed("baseline", lambda: run_baseline(cfg, study.path, simulator, reused))
    phases = progress or no_phases
    doe = run.doe(seed, phases(f"DOE ({', '.join(default_conditions(cfg))})", "designs"))
    fit = timed("fit", lambda: run.fit(phases("fit: validation designs", "designs")))
    optima = {}
    for algorithm in ALGORITHMS:
        say(f"CO with {algorithm.upper()} ({settings.co_evals} system evaluations)")
        optima[algorithm] = timed(f"co_{algorithm}", lambda: optimize_dir(
            study.path, algorithm, seed=co_seed, settings=settings, reused=reused, workers=workers,
            progress=phases(co_phase(algorithm), "evaluations")))
    say("all-at-once check (NSGA-II on objectives and all constraints)")
    aao = timed("all_at_once", lambda: all_at_once_dir(study.path, seed=co_seed, settings=settings, reused=reused))
    studies = {}
    for algorithm in ALGORITHMS:
        say(f"verification of the {algorithm.upper()} optimum by real landings")
        studies[algorithm] = timed(f"verify_{algorithm}", lambda: draw_optimize_figures(study, optimize_study(
            study.path, algorithm, seed=co_seed, settings=settings, simulator=simulator, reused=reused,
            optimum=optima[algorithm], baseline=baseline, progress=phases)))
    robust_result = None
    if robust is not None:
        say("robust design across the touchdown dispersion (a search on real landings over common touchdowns, "
            "acceptance by a fresh Monte Carlo)")
        robust_result = timed("robust", lambda: robust_design(
            study.path, settings=settings, robust=robust, workers=workers, executor=run.executor, log=say,
            start=studies[robust.algorithm], reused=reused, progress=phases))
        draw_robust_figures(study.path, robust, robust_result)
    igd = {algorithm: front_igd(studies[algorithm].optimum.F, aao.F) for algorithm in ALGORITHMS}
    igd["amga_vs_nsga2"] = front_igd(studies["amga"].optimum.F, studies["nsga2"].optimum.F)
    run.timings["total"] = time.perf_counter() - started
    summary = ReproduceSummary(
        out_dir=str(study.path), quick=settings.quick, settings=settings, config_source=cfg.source,
        config_digest=cfg.digest(), baseline=baseline,
        doe=DoeSummary(**{k: doe[k] for k in ("samples", "evaluated", "resumed", "counts", "wall_time")}),
        fit=fit, all_at_once={"n": len(aao.F), "wall_time": aao.wall_time}, igd=igd, studies=studies,
        reused=sorted(set(reused)), timings=run.timings,
        computed_times=run.computed_times(baseline, optima, studies, aao, robust_result),
        machine={"machine": platform.machine(), "python": platform.python_version()},
        date=time.strftime("%Y-%m-%d %H:%M:%S %Z"), robust=robust_result)
    summary.report = str(write_report(study.path, summary))
    write_json(study.file(REPRODUCE), summary.to_dict())
    return summary
