"""Robust design: the best legs that meet every requirement across the touchdown dispersion
(docs/robust.md).

The paper's CO checks a design at two fixed conditions found for its baseline; which landing is
critical depends on the design. This stage finds the design minimising the paper's objectives
[a_max in cond1, L_max] with every two-condition requirement whose probability of failure under
``[dispersion]`` is at most ``requirements.failure_probability_max``, the design accepted only by
real landings:

1. The design probability. A design is accepted by a Monte Carlo of ``acceptance_samples`` fresh
   landings whose one-sided 95 % bound meets the target; a design whose true P(fail) is the target
   itself passes that only 5 % of the time. So the search designs for the smaller P(fail) p_d that
   passes it with probability ``power`` (:func:`rlv_mujoco.robust.stats.design_probability`: 0.098 %
   for 4000 landings, power 0.8 and a 0.27 % target).
2. The search (:mod:`rlv_mujoco.robust.search`) on real landings over one fixed set of dispersed
   touchdowns (common random numbers, ``search.seed``), the constraint the p_d-quantile of the
   landing margin from a fitted generalised Pareto tail, a rank-based CMA-ES in rounds that
   refresh the tail set, from each start (``starts``: the config's own design, the baseline, by
   default; "two-condition" adds the two-condition optimum); the best design found over the starts.
3. ONE Monte Carlo of ``acceptance_samples`` landings of a seed the search never used
   (``acceptance_seed``) accepts or refuses it. A refused design is searched again from itself
   with p_d divided by ``tighten`` (at most ``tightenings`` times): one round at the full fidelity
   with the step of the search's last round (:func:`continuation`), each new design judged by its
   own fresh acceptance seed (``acceptance_seed + k``).
4. P(fail) estimated, not only bounded: subset simulation (:mod:`rlv_mujoco.robust.rare`) of the
   final design and of the baseline, with its coefficient of variation, beside the plain Monte
   Carlos of the baseline and the two-condition optimum (``compare_samples``, ``compare_seed``).

Why the answer does not hinge on one run's rounding (docs/robust.md): every choice of the search
is a comparison (CMA-ES sees only the ranking of its fitness values), so a change of the inputs
smaller than half the smallest gap any choice compared (``tie_gap`` in each search's result)
makes every choice, and so the design, the same; the start is the config's own design
(bit-identical on every machine, unlike a CO's optimum); the final choice compares objectives.

Files, under DIR/robust/: ``search_<start>.json`` (each start's rounds) with its landing memo
``search_<start>.sqlite``, ``acceptance_*/``, ``montecarlo_baseline_*/``, ``montecarlo_start_*/``,
``subset_<label>.json`` with its memo, and DIR/robust.json (the summary), each step cached on
the digests of its inputs and the code versions that made it. The stage's settings and result
types live in study.results; its figures are drawn by study.report.draw_robust_figures.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from scipy.stats import norm

from ..config import apply_design, design_vector
from ..errors import RlvError
from ..geometry import geometry
from ..compiled_laws import load_compiled_laws
from ..numeric import jsonable
from ..execution import Executor, executing
from ..parallel import check_workers, default_workers
from ..progress import Phases, no_phases
from ..robust import MonteCarloResult, land_conditions, land_designs, run_montecarlo
from ..robust.rare import RARE_VERSION, design_failure_probability
from ..robust.search import SEARCH_VERSION, Evaluation, SearchSettings, TradeOff, robust_search
from ..robust.stats import acceptance_count, design_probability
from .directory import StudyDir, digest
from .results import (
    DESIGN_FILE, ROBUST_DIR, ROBUST_FULL, ROBUST_SUMMARY, STAGE_VERSION, STOPS, Attempt, DesignSummary,
    OptimizeStudy, RobustSettings, RobustStudy, SearchStep, Settings, StartSearch, SubsetStep,
)
from .steps import optimize_study

__all__ = ["RobustStage", "robust_design", "held_tradeoff", "continuation", "design_index", "write_design_file",
           "stage_montecarlos", "comparison_rows"]


def design_index(target: float, robust: RobustSettings) -> tuple[float, float]:
    """(beta, design P(fail)) of the search (module docstring, step 1): from the acceptance
    test's power, or, when ``acceptance_samples`` are too few to show the target at all (a quick
    smoke run), the target itself. beta = Phi^-1(1 - p_d) is reported for comparison with FORM."""
    if acceptance_count(target, robust.acceptance_samples) < 0:
        return float(norm.isf(target)), float(target)
    p_design = design_probability(target, robust.acceptance_samples, robust.power)
    return float(norm.isf(p_design)), float(p_design)


def held_tradeoff(cfg) -> TradeOff | None:
    """The paper's trade-off the search holds, from the config's ``[robust]`` (None: none asked)."""
    held = cfg.robust
    if held.hold_baseline_strokes or held.clearance_drop_max is not None:
        return TradeOff(held.hold_baseline_strokes, held.clearance_drop_max)
    return None


# --- the stage -------------------------------------------------------------------------------------


#: What each of the stage's Monte Carlos is, in its progress line.
_MONTECARLOS = {"montecarlo_baseline": "MC baseline", "montecarlo_start": "MC two-condition optimum",
                "acceptance": "acceptance MC"}


class RobustStage:
    """The stage on one study (module docstring): its config, settings, executor (local processes
    or Dask, one for every landing of the stage), log, and the landings it made per part."""

    def __init__(self, study: StudyDir, settings: Settings | None, robust: RobustSettings, executor: Executor,
                 log: Callable[[str], None], progress: Phases | None = None):
        self.study, self.settings, self.robust, self.executor, self.say = study, settings, robust, executor, log
        self.phases = progress or no_phases
        self.cfg = study.config()
        if self.cfg.dispersion is None:
            raise RlvError(f"{study.path}: its config has no [dispersion]; the robust stage needs one")
        self.target = float(self.cfg.requirements.failure_probability_max)
        self.root = study.file(ROBUST_DIR)
        self.root.mkdir(parents=True, exist_ok=True)
        self.landings: dict[str, int] = {}

    # -- landings ---------------------------------------------------------------------------------

    def land(self, cfg, conditions: list[dict]) -> list[dict]:
        return land_conditions(cfg, conditions, executor=self.executor)

    def land_many(self, requests: list[tuple]) -> list[list[dict]]:
        return land_designs(requests, executor=self.executor)

    def count(self, part: str, n: int) -> None:
        self.landings[part] = self.landings.get(part, 0) + int(n)

    def montecarlo(self, prefix: str, design: Mapping[str, float], samples: int, seed: int):
        """A Monte Carlo of ``design`` in its own store (one per design and seed)."""
        out_dir = self.root / f"{prefix}_{digest(dict(design))[:8]}_seed{seed}"
        result = run_montecarlo(apply_design(self.cfg, design), samples, out_dir=out_dir, seed=seed,
                                executor=self.executor, target=self.target,
                                progress=self.phases(f"{_MONTECARLOS.get(prefix, prefix)} (seed {seed})",
                                                     "landings"))
        self.count(prefix, result.evaluated)
        return result

    # -- the inputs -------------------------------------------------------------------------------

    def baseline_values(self, base) -> dict[str, float]:
        """What the search's objective and trade-off are relative to (the study's baseline)."""
        c1, c2 = base.landings["cond1"], base.landings["cond2"]
        return {"a_max": float(c1["a_max"]), "l_max": float(base.geometry["l_max"]),
                "s_max_cond1": float(c1["s_max"]), "s_max_cond2": float(c2["s_max"]),
                "c_min_cond2": float(c2["c_min"])}

    def starts(self, start: OptimizeStudy) -> dict[str, dict[str, float]]:
        out = {}
        for name in self.robust.starts:
            if name == "baseline":
                out[name] = design_vector(self.cfg)
            elif start.chosen is not None:
                out[name] = dict(start.chosen.design)
        return out

    # -- the steps --------------------------------------------------------------------------------

    def search(self, name: str, design: Mapping[str, float], baseline: Mapping[str, float], p: float,
               settings=None) -> SearchStep:
        tradeoff = held_tradeoff(self.cfg)
        settings = settings or self.robust.search
        label = name if p == self._p_design else f"{name}_p{p:.3g}"
        inputs = {"config": self.cfg.digest(), "start": dict(design), "baseline": dict(baseline), "p": p,
                  "settings": settings.to_dict(), "version": SEARCH_VERSION}

        def compute() -> SearchStep:
            self.say(f"robust search from the {name} design, holding P(fail) {100 * p:.3g} %")
            result = robust_search(self.cfg, design, baseline, p, land=self.land, land_many=self.land_many,
                                   settings=settings,
                                   tradeoff=tradeoff, memo=self.root / f"search_{label}.sqlite", log=self.say,
                                   progress=self.phases(f"search from {name} (P(fail) {100 * p:.3g} %)", "landings"))
            self.count("search", result.landings)
            return SearchStep(start=name, p_design=p, result=result)

        return self.study.cached(f"{ROBUST_DIR}/search_{label}.json", SearchStep, inputs, compute)

    def estimate(self, label: str, design: Mapping[str, float]) -> dict | None:
        """P(fail) of ``design`` by subset simulation (None when ``subset_samples`` is 0)."""
        if not self.robust.subset_samples:
            return None
        inputs = {"config": self.cfg.digest(), "design": dict(design), "samples": self.robust.subset_samples,
                  "seed": self.robust.subset_seed, "version": RARE_VERSION}

        def compute() -> SubsetStep:
            self.say(f"subset simulation of the {label} design ({self.robust.subset_samples} landings a level)")
            result, made = design_failure_probability(
                self.cfg, self.land, samples=self.robust.subset_samples, seed=self.robust.subset_seed,
                memo=self.root / f"subset_{label}.sqlite", design=design)
            self.count("subset simulation", made)
            return SubsetStep(design=dict(design), estimate=result.to_dict())

        return self.study.cached(f"{ROBUST_DIR}/subset_{label}.json", SubsetStep, inputs, compute).estimate

    def run(self, start: OptimizeStudy) -> RobustStudy:
        began = time.perf_counter()
        beta, self._p_design = design_index(self.target, self.robust)
        base = start.baseline
        baseline = self.baseline_values(base)
        self.say("Monte Carlo of the baseline and of the two-condition optimum")
        base_mc = self.montecarlo("montecarlo_baseline", design_vector(self.cfg), self.robust.compare_samples,
                                  self.robust.compare_seed)
        start_mc = None if start.chosen is None else self.montecarlo(
            "montecarlo_start", start.chosen.design, self.robust.compare_samples, self.robust.compare_seed)
        attempts, searches, stop, final = self.attempts(start, baseline)
        if attempts:
            final_design, accepted = dict(final.design), attempts[-1].acceptance
        else:  # no design: the baseline is the final one, judged by the same rule
            final_design = design_vector(self.cfg)
            accepted = self.montecarlo("acceptance", final_design, self.robust.acceptance_samples,
                                       self.robust.acceptance_seed).to_dict()
        final_estimate = self.estimate("final", final_design)
        base_estimate = self.estimate("baseline", design_vector(self.cfg))
        self.say(STOPS[stop])
        label = self.robust.algorithm.upper()
        geo = geometry(apply_design(self.cfg, final_design)).to_dict()
        final_label = "robust optimum" if accepted["meets_target"] else "final design, refused"
        return RobustStudy(
            settings=self.robust.to_dict(), target=self.target, design_probability=self._p_design,
            baseline=DesignSummary("baseline", dict(base.design), base_mc.to_dict(), dict(base.geometry),
                                   dict(base.landings), base_estimate),
            start=_summary(f"two-condition {label} optimum", start, start_mc),
            searches=searches, attempts=attempts, stop=stop,
            final=DesignSummary(final_label, final_design, accepted, geo,
                                dict((final.landings if final is not None else None) or base.landings),
                                final_estimate),
            landings=dict(self.landings), wall_time=time.perf_counter() - began)

    def attempts(self, start: OptimizeStudy, baseline: Mapping[str, float]
                 ) -> tuple[list[Attempt], list[StartSearch], str, Evaluation | None]:
        """Search, accept or tighten (module docstring, steps 2-3): the attempts, every search,
        why it stopped and the final design's evaluation (None: no design)."""
        p, designs = self._p_design, self.starts(start)
        attempts, searches, best = [], [], None
        settings = self.robust.search
        for k in range(self.robust.tightenings + 1):
            found = []
            for name, design in designs.items():
                step = self.search(name, design, baseline, p, settings)
                searches.append(StartSearch(start=name, p_design=p, result=step.result))
                if step.result.evaluation is not None:
                    found.append((step.result.evaluation.objective, name, step.result.evaluation))
            if not found:
                return attempts, searches, "no design", best
            _, name, best = min(found, key=lambda t: (t[0], t[1]))
            seed = self.robust.acceptance_seed + k
            self.say(f"acceptance Monte Carlo of the searched design on {self.robust.acceptance_samples} fresh "
                     f"landings (seed {seed})")
            mc = self.montecarlo("acceptance", best.design, self.robust.acceptance_samples, seed)
            attempts.append(Attempt(p_design=p, start=name, evaluation=best, acceptance=mc.to_dict()))
            if mc.meets_target:
                return attempts, searches, "accepted", best
            p, designs = p / self.robust.tighten, {f"refused{k + 1}": dict(best.design)}
            settings = continuation(self.robust.search)
            if k < self.robust.tightenings:
                self.say(f"  refused ({mc.failures} of {mc.samples} fail): searching again for P(fail) {100 * p:.3g} %")
        return attempts, searches, "refused", best


def continuation(settings: SearchSettings) -> SearchSettings:
    """The search of a refused design (module docstring, step 3): it starts beside the answer, so one
    round at the full fidelity (the last sizes) and the step the search's last round had, not a
    search from scratch."""
    return dataclasses.replace(settings, rounds=1, schedule=(),
                               sigma=settings.sigma / 2 ** (settings.rounds - 1))


def _summary(label: str, start: OptimizeStudy, mc) -> DesignSummary:
    if start.chosen is None or mc is None:
        return DesignSummary(label, {}, {})
    chosen = start.chosen
    return DesignSummary(label, {k: float(v) for k, v in chosen.design.items()}, mc.to_dict(),
                         dict(chosen.geometry), dict(chosen.landings))


def robust_design(doe_dir: str | Path, *, settings: Settings, robust: RobustSettings = ROBUST_FULL,
                  workers: int | None = None, log: Callable[[str], None] | None = None,
                  start: OptimizeStudy | None = None, reused: list | None = None,
                  progress: Phases | None = None, scheduler: Any = None,
                  executor: Executor | None = None) -> RobustStudy:
    """The robust stage on the study in ``doe_dir`` (module docstring): DIR/robust.json.

    ``start``: the study's two-condition optimum, reported beside it and, with "two-condition" in
    ``robust.starts``, a start of the search (default: `rlv optimize DIR`'s, computed or reused).
    Its landings run on ``executor`` (a study's), else on ``workers`` local processes or Dask
    (``scheduler``); the CO of the start on ``workers`` local processes."""
    workers = check_workers(default_workers() if workers is None else workers)
    study = StudyDir(doe_dir)
    if start is None:
        start = optimize_study(doe_dir, robust.algorithm, settings=settings, workers=workers, reused=reused)
    with executing(executor, workers, scheduler, load_compiled_laws) as run:
        stage = RobustStage(study, settings, robust, run, log or (lambda message: None), progress)
        inputs = {"config": stage.cfg.digest(), "baseline": start.baseline.design,
                  "start": None if start.chosen is None else start.chosen.design, "robust": robust.to_dict(),
                  "target": stage.target, "version": [STAGE_VERSION, SEARCH_VERSION, RARE_VERSION]}
        result = study.cached(ROBUST_SUMMARY, RobustStudy, inputs, lambda: stage.run(start), reused=reused)
    write_design_file(result, study.file(DESIGN_FILE), stage.cfg.digest())
    return result




def write_design_file(result: RobustStudy, path: str | Path, config_digest: str) -> Path:
    """The stage's final design (every design variable, exact values) with what judged it: its
    acceptance, its P(fail) estimate and its real landings' peaks in cond1 and cond2."""
    mc, est = result.final.montecarlo, result.final.estimate or {}
    landings = {c: {k: result.final.landings.get(c, {}).get(k) for k in ("a_max", "f_max", "s_max", "c_min")}
                for c in ("cond1", "cond2")}
    data = {"design": result.final.design, "label": result.final.label, "accepted": result.accepted,
            "config_digest": config_digest,
            "acceptance": {k: mc[k] for k in ("samples", "failures", "seed", "p_fail_upper", "target")},
            "p_fail_estimate": est.get("p_fail"), "p_fail_cov": est.get("cov"),
            "estimate_landings": est.get("landings"), "geometry": {k: result.final.geometry.get(k) for k in
                                                                   ("alpha_deg", "l_max", "margin")},
            "landings": landings}
    path = Path(path)
    path.write_text(json.dumps(jsonable(data), indent=2) + "\n")
    return path


def stage_montecarlos(doe_dir: str | Path, robust: RobustSettings, result: RobustStudy
                      ) -> dict[str, tuple[MonteCarloResult, str]]:
    """The Monte Carlos the stage ran with ``robust`` (name -> (result with its landings, the
    design's label)), read back from their stores: complete, so no landing is run."""
    stage = RobustStage(StudyDir(doe_dir), None, robust, Executor(1), lambda message: None)
    out = {"baseline": (stage.montecarlo("montecarlo_baseline", result.baseline.design, robust.compare_samples,
                                         robust.compare_seed), "baseline"),
           "robust": (stage.montecarlo("acceptance", result.final.design, robust.acceptance_samples,
                                       int(result.final.montecarlo["seed"])), result.final.label)}
    if result.start.design:
        out["start"] = (stage.montecarlo("montecarlo_start", result.start.design, robust.compare_samples,
                                         robust.compare_seed), result.start.label)
    return out


# --- the comparison of the report ------------------------------------------------------------------

#: Changes against the baseline reported beside the paper's (docs/robust.md): key, what it is.
CHANGES = (("a_max", "cond1", "a_max"), ("f_max", "cond1", "f_max"), ("L_max", None, "l_max"),
           ("e", None, "margin"))


def _value(summary: DesignSummary, condition: str | None, name: str) -> float | None:
    if condition is None:
        value = summary.geometry.get(name)
    else:
        value = (summary.landings.get(condition) or {}).get(name)
    return None if value is None else float(value)


def comparison_rows(result: RobustStudy) -> list[dict[str, Any]]:
    """Baseline, two-condition optimum and robust optimum side by side: the Monte Carlo's P(fail)
    with its interval, bound and modes, the subset simulation's estimate and its coefficient of
    variation, the paper's four quantities with their change against the baseline, both strokes,
    the cond2 clearance and alpha (real landings)."""
    designs = [d for d in (result.baseline, result.start, result.final) if d.montecarlo]
    rows = []
    for summary in designs:
        mc, est = summary.montecarlo, summary.estimate or {}
        row = {"label": summary.label, "samples": mc["samples"], "failures": mc["failures"],
               "p_fail": mc["p_fail"], "p_fail_low": mc["p_fail_low"], "p_fail_high": mc["p_fail_high"],
               "p_fail_upper": mc["p_fail_upper"], "meets_target": mc["meets_target"],
               "modes": {k: v for k, v in mc["modes"].items() if v}, "seed": mc["seed"],
               "p_fail_estimate": est.get("p_fail"), "p_fail_cov": est.get("cov"),
               "estimate_landings": est.get("landings"),
               "s_max_cond1": _value(summary, "cond1", "s_max"), "s_max_cond2": _value(summary, "cond2", "s_max"),
               "c_min_cond2": _value(summary, "cond2", "c_min"), "alpha_deg": _value(summary, None, "alpha_deg"),
               "worst_stroke": (mc.get("worst_runs") or {}).get("stroke", {}).get("value")}
        for key, condition, name in CHANGES:
            value, base = _value(summary, condition, name), _value(result.baseline, condition, name)
            row[key] = value
            row[f"{key}_change"] = None if value is None or not base else 100.0 * (value - base) / abs(base)
        rows.append(row)
    return rows
