"""The study's typed results: what every step computes, the settings it ran with, the names of
the files it lands in, and the paper's reference changes. Imports no step (study/__init__.py
maps the package).

A study directory holds a DOE (``rlv doe --out DIR``) and what is computed from it:

    baseline.json                   the config's own design: geometry, cond1 and cond2 landings
    doe.sqlite, doe.csv             the DOE (resumes by itself)
    surrogates.json/.npz, fit.json  the surrogates and their accuracy (study.fit)
    validation/                     the fresh designs the surrogates are tested on
    optimize_<algorithm>.json/.npz  a CO Pareto set, its subject histories and counts
    all_at_once.json                NSGA-II directly on objectives and all constraints
    verification_<algorithm>.json   candidates simulated for real, the chosen one
    robust.json, robust/, robust_design.json  the robust stage (study.robust)
    reproduce.json, report.md, *.png  the summary, the tables and the figures

Each step's result is a dataclass (:class:`Baseline`, :class:`Optimum`, :class:`AllAtOnce`,
:class:`Verification`, :class:`OptimizeStudy`, :class:`RobustStudy`, :class:`ReproduceSummary`...)
that loads from and dumps to the JSON the step writes; the keys are those ``--json`` prints.
:class:`rlv_mujoco.study.directory.StudyDir` reads and writes them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from ..doe.store import CSV_NAME, DATABASE_NAME
from ..errors import RlvError
from ..numeric import digest, jsonable
from ..optim.co import CoHistory
from ..optim.landing_problem import Candidate, Check
from ..robust.search import Evaluation, SearchResult, SearchSettings

__all__ = [
    "BASELINE", "DOE", "DOE_CSV", "SURROGATES", "FIT", "FIT_FIGURE", "VALIDATION", "ALL_AT_ONCE",
    "REPRODUCE", "STATE", "REPORT", "FRONTS_FIGURE", "HISTORIES_FIGURE", "ALGORITHMS",
    "MARGIN_RMSE", "ALPHA_MARGIN_DEG", "PAPER_CHANGES",
    "optimum_file", "front_file", "verification_file", "changes_figure",
    "Settings", "FULL", "QUICK", "StepResult", "Baseline", "Stability", "Optimum", "AllAtOnce", "Check",
    "Candidate", "Verification", "Comparison", "OptimizeStudy", "DoeSummary", "FitSummary", "ReproduceSummary",
    "RobustSettings", "ROBUST_FULL", "ROBUST_QUICK", "STARTS", "DesignSummary", "SearchStep", "SubsetStep",
    "Attempt", "StartSearch", "RobustStudy", "STOPS", "ROBUST_DIR", "ROBUST_SUMMARY", "DESIGN_FILE", "content_digest",
]


BASELINE = "baseline.json"
DOE = DATABASE_NAME  # doe.sqlite
DOE_CSV = CSV_NAME  # doe.csv
SURROGATES = "surrogates"  # surrogates.json + surrogates.npz
FIT = "fit.json"
FIT_FIGURE = "fit_predicted_vs_actual.png"
VALIDATION = "validation"
ALL_AT_ONCE = "all_at_once.json"
REPRODUCE = "reproduce.json"
STATE = "reproduce_state.json"  # wall times of the DOE and the fit across runs
REPORT = "report.md"
FRONTS_FIGURE = "fig15_pareto_fronts.png"
HISTORIES_FIGURE = "fig14_subject_histories.png"
ALGORITHMS = ("amga", "nsga2")

#: Verification: surrogate constraints are backed off by this many test RMSEs when a CO target
#: is turned into the design to simulate; alpha (exact geometry) by a hundredth of a degree.
MARGIN_RMSE = 2.0
ALPHA_MARGIN_DEG = 0.01


def optimum_file(algorithm: str) -> str:
    return f"optimize_{algorithm}.json"


def front_file(algorithm: str) -> str:
    return f"optimize_{algorithm}.npz"


def verification_file(algorithm: str) -> str:
    return f"verification_{algorithm}.json"


def changes_figure(algorithm: str) -> str:
    return f"fig17_changes_{algorithm}.png"


# --- settings --------------------------------------------------------------------------------------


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

    def __post_init__(self):
        minimum = {"samples": 2, "validate": 0, "co_evals": 2, "pop_size": 2, "asa_evals": 10,
                   "asa_polish": 0, "aao_evals": 2, "aao_pop": 2, "max_candidates": 1}
        for name, low in minimum.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise RlvError(f"settings.{name}: must be a whole number >= {low}, got {value!r}")
        if self.validate == 1:
            raise RlvError("settings.validate: must be 0 or >= 2, got 1")
        if self.co_evals < 2 * self.pop_size:
            raise RlvError(f"settings.co_evals: must be >= {2 * self.pop_size} (twice the population), "
                           f"got {self.co_evals}")

    def co_inputs(self) -> dict:
        return {k: getattr(self, k) for k in ("co_evals", "pop_size", "asa_evals", "asa_polish")}

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


FULL = Settings()
QUICK = Settings(samples=80, validate=10, co_evals=300, pop_size=20, asa_evals=120, asa_polish=30,
                 aao_evals=2000, aao_pop=40, max_candidates=4, quick=True)


# --- digests ---------------------------------------------------------------------------------------

#: The paper's improvements of the optimum over the baseline (Table 12), in %.
PAPER_CHANGES = {"a_max": -30.70, "f_max": -14.51, "L_max": -8.54, "e": 69.11}

# --- typed results -----------------------------------------------------------------------------------

R = TypeVar("R", bound="StepResult")
_STEP_KEYS = ("inputs", "step_wall_time", "result_digest", "code_version")



def _array(values: Any, columns: int) -> np.ndarray:
    """A stored list of rows as an (n, columns) float array (NaN where JSON has null)."""
    rows = [[math.nan if v is None else v for v in row] for row in (values or [])]
    return np.asarray(rows, dtype=float).reshape(-1, columns)


@dataclass
class StepResult:
    """What a cached step computed, with (filled in by :meth:`StudyDir.cached`) the inputs it was
    computed from and its wall time. A subclass lists its keys as dataclass fields, in file
    order; :meth:`content` and :meth:`from_dict` are overridden where a field needs converting."""

    inputs: dict = field(default_factory=dict, kw_only=True)
    step_wall_time: float | None = field(default=None, kw_only=True)
    code_version: str | None = field(default=None, kw_only=True)  # step_version of the code that made it

    def content(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in _STEP_KEYS}

    def to_dict(self) -> dict:
        return jsonable({"inputs": self.inputs, "code_version": self.code_version, **self.content(),
                         "step_wall_time": self.step_wall_time})

    def content_digest(self) -> str:
        """A digest of what the step computed (not of its inputs or its wall time)."""
        return content_digest(self.to_dict())

    @classmethod
    def _fields(cls, data: Mapping) -> dict:
        return {f.name: data[f.name] for f in dataclasses.fields(cls) if f.name not in _STEP_KEYS}

    @classmethod
    def from_dict(cls: type[R], data: Mapping) -> R:
        out = cls(**cls._fields(data))
        out.inputs, out.step_wall_time = dict(data.get("inputs") or {}), data.get("step_wall_time")
        out.code_version = data.get("code_version")
        return out


@dataclass
class Baseline(StepResult):
    """The config's own design evaluated for real (DIR/baseline.json): its values, the exact
    geometry and a landing per condition (each ``LandingResult.to_dict()`` without the
    trajectory)."""

    design: dict[str, float]
    geometry: dict[str, Any]
    landings: dict[str, dict[str, Any]]

    def objectives(self) -> tuple[float, float]:
        """The system objectives of the real baseline: (a_max in cond1, L_max)."""
        return self.landings["cond1"]["a_max"], self.geometry["l_max"]


@dataclass
class Stability:
    """One condition of the DOE: its successful landings, how many were unstable."""

    ok: int
    unstable: int
    all_stable: bool


@dataclass
class Optimum(StepResult):
    """A CO Pareto set (DIR/optimize_<algorithm>.json): the feasible targets Z, objectives F and
    J_i* (and the final points whatever their J, for when none is feasible), the subject
    histories and counts."""

    algorithm: str
    names: list[str]
    objective_names: list[str]
    notes: list[str]
    stability: dict[str, Stability]
    epsilon: float
    Z: np.ndarray
    F: np.ndarray
    J: np.ndarray
    n_infeasible_dropped: int
    final_Z: np.ndarray
    final_F: np.ndarray
    final_J: np.ndarray
    history: CoHistory
    counts: dict[str, dict[str, int]]
    n_system_evals: int
    wall_time: float

    def content(self) -> dict:
        out = super().content()
        out["stability"] = {k: dataclasses.asdict(v) for k, v in self.stability.items()}
        out["history"] = self.history.to_dict()
        return out

    @classmethod
    def _fields(cls, data: Mapping) -> dict:
        out = super()._fields(data)
        n_var, n_obj = len(data["names"]), len(data["objective_names"])
        n_subjects = len(data["history"]["subject_names"])
        for prefix in ("", "final_"):
            out[prefix + "Z"] = _array(data[prefix + "Z"], n_var)
            out[prefix + "F"] = _array(data[prefix + "F"], n_obj)
            out[prefix + "J"] = _array(data[prefix + "J"], n_subjects)
        out["stability"] = {k: Stability(**v) for k, v in data["stability"].items()}
        out["history"] = CoHistory.from_dict(data["history"])
        return out

    @property
    def candidates(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """(Z, F, relaxed) to verify: the feasible set, or the final points if it is empty."""
        if len(self.Z):
            return self.Z, self.F, False
        return self.final_Z, self.final_F, True

    def asa_runs(self) -> int:
        return sum(c["asa_runs"] for c in self.counts.values())

    def short_circuits(self) -> int:
        return sum(c["short_circuits"] for c in self.counts.values())


@dataclass
class AllAtOnce(StepResult):
    """NSGA-II on the objectives and every constraint directly (DIR/all_at_once.json)."""

    names: list[str]
    objective_names: list[str]
    Z: np.ndarray
    F: np.ndarray
    wall_time: float

    @classmethod
    def _fields(cls, data: Mapping) -> dict:
        out = super()._fields(data)
        out["Z"] = _array(data["Z"], len(data["names"]))
        out["F"] = _array(data["F"], len(data["objective_names"]))
        return out


@dataclass
class Verification(StepResult):
    """Real landings of the Pareto set, nearest the ideal point first, until one met every
    requirement (DIR/verification_<algorithm>.json). ``chosen``: the index of that candidate
    into the set (None: none did)."""

    algorithm: str
    from_infeasible_targets: bool
    margins: dict[str, float]
    chosen: int | None
    tried: list[Candidate]

    def content(self) -> dict:
        out = super().content()
        out["tried"] = [c.to_dict() for c in self.tried]
        return out

    @classmethod
    def _fields(cls, data: Mapping) -> dict:
        out = super()._fields(data)
        out["tried"] = [Candidate.from_dict(c) for c in data["tried"]]
        return out

    @property
    def chosen_candidate(self) -> Candidate | None:
        return next((c for c in self.tried if c.index == self.chosen), None)


@dataclass
class Comparison:
    """The paper's tables for a chosen design: Table 12 (baseline vs optimum, real landings,
    with the paper's percentages), the design parameters, Table 13 (surrogate vs real). Rows
    are dicts with the keys ``--json`` prints."""

    table12: list[dict[str, Any]]
    parameters: list[dict[str, Any]]
    table13: list[dict[str, Any]]

    def to_dict(self) -> dict:
        return jsonable(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: Mapping) -> "Comparison":
        return cls(**{k: [dict(r) for r in data[k]] for k in ("table12", "parameters", "table13")})

    def change(self, key: str) -> dict[str, Any]:
        return next(r for r in self.table12 if r["key"] == key)


@dataclass
class OptimizeStudy:
    """`rlv optimize DIR` for one algorithm: the CO optimum, its verification, the baseline, the
    chosen candidate (None: no candidate met every requirement), the comparison tables and the
    figures drawn (name -> path)."""

    algorithm: str
    optimum: Optimum
    verification: Verification
    baseline: Baseline
    chosen: Candidate | None
    comparison: Comparison | None
    figures: dict[str, str] = field(default_factory=dict)
    baseline_objectives: tuple[float, float] | None = None

    def to_dict(self) -> dict:
        out = {"algorithm": self.algorithm, "optimum": self.optimum.to_dict(),
               "verification": self.verification.to_dict(), "baseline": self.baseline.to_dict(),
               "chosen": None if self.chosen is None else self.chosen.to_dict(),
               "comparison": None if self.comparison is None else self.comparison.to_dict(),
               "figures": dict(self.figures)}
        if self.baseline_objectives is not None:
            out["baseline_objectives"] = list(self.baseline_objectives)
        return jsonable(out)

    @classmethod
    def from_dict(cls, data: Mapping) -> "OptimizeStudy":
        objectives = data.get("baseline_objectives")
        return cls(
            algorithm=data["algorithm"], optimum=Optimum.from_dict(data["optimum"]),
            verification=Verification.from_dict(data["verification"]),
            baseline=Baseline.from_dict(data["baseline"]),
            chosen=None if data.get("chosen") is None else Candidate.from_dict(data["chosen"]),
            comparison=None if data.get("comparison") is None else Comparison.from_dict(data["comparison"]),
            figures=dict(data.get("figures") or {}),
            baseline_objectives=None if objectives is None else tuple(objectives))


@dataclass
class DoeSummary:
    """The DOE as a study sees it: its size, what this run evaluated, what was done before."""

    samples: int
    evaluated: int
    resumed: int
    counts: dict[str, dict[str, int]]
    wall_time: float


@dataclass
class FitSummary:
    """The surrogates' accuracy rows (fit.json ``responses``) and the validation they used."""

    responses: dict[str, dict[str, Any]]
    validation: dict[str, Any]


@dataclass
class ReproduceSummary:
    """`rlv reproduce`: every step's result and the bookkeeping of the run (DIR/reproduce.json)."""

    out_dir: str
    quick: bool
    settings: Settings
    config_source: str
    config_digest: str
    baseline: Baseline
    doe: DoeSummary
    fit: FitSummary
    all_at_once: dict[str, Any]  # n, wall_time
    igd: dict[str, float]
    studies: dict[str, OptimizeStudy]
    reused: list[str]
    timings: dict[str, float]
    computed_times: dict[str, float | None]
    machine: dict[str, str]
    date: str
    report: str = ""
    robust: RobustStudy | None = None  # the robust stage, if it ran

    def to_dict(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out.update(settings=self.settings.to_dict(), baseline=self.baseline.to_dict(),
                   doe=dataclasses.asdict(self.doe), fit=dataclasses.asdict(self.fit),
                   studies={k: v.to_dict() for k, v in self.studies.items()},
                   robust=None if self.robust is None else self.robust.to_dict())
        return jsonable(out)

    @classmethod
    def from_dict(cls, data: Mapping) -> "ReproduceSummary":
        values = {f.name: data[f.name] for f in dataclasses.fields(cls) if f.name in data}
        values.update(settings=Settings(**data["settings"]), baseline=Baseline.from_dict(data["baseline"]),
                      doe=DoeSummary(**data["doe"]), fit=FitSummary(**data["fit"]),
                      studies={k: OptimizeStudy.from_dict(v) for k, v in data["studies"].items()},
                      robust=None if data.get("robust") is None else RobustStudy.from_dict(data["robust"]))
        return cls(**values)


# --- the directory -------------------------------------------------------------------------------

# --- the robust stage's settings and results ---------------------------------------------------

ROBUST_DIR = "robust"
ROBUST_SUMMARY = "robust.json"
#: The stage's version in its cache keys (2: the search on common random numbers replaced SORA).
STAGE_VERSION = 2
STARTS = ("baseline", "two-condition")


@dataclass(frozen=True)
class RobustSettings:
    """Sizes of the robust stage (module docstring). ``search``: the search's sizes; ``starts``:
    where it starts from; ``power``: the acceptance's power at the design probability;
    ``tighten``/``tightenings``: how a refused design is searched again; ``subset_samples``: the
    subset simulation's landings per level (0: no estimate); ``algorithm``: the two-condition
    optimum's. The paper's trade-off is held when the config's [robust] asks for it."""

    search: SearchSettings = SearchSettings()
    starts: tuple[str, ...] = ("baseline",)
    power: float = 0.8
    acceptance_samples: int = 4000
    acceptance_seed: int = 3
    compare_samples: int = 2000
    compare_seed: int = 1
    tighten: float = 3.0
    tightenings: int = 2
    subset_samples: int = 1000
    subset_seed: int = 11
    algorithm: str = "amga"

    def __post_init__(self):
        for name in ("acceptance_samples", "compare_samples"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise RlvError(f"robust.{name}: must be a whole number >= 1, got {value!r}")
        for name in ("acceptance_seed", "compare_seed", "subset_seed", "tightenings", "subset_samples"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise RlvError(f"robust.{name}: must be a whole number >= 0, got {value!r}")
        if 0 < self.subset_samples < 10 or self.subset_samples % 10:
            raise RlvError(f"robust.subset_samples: must be 0 or a multiple of 10, got {self.subset_samples}")
        seeds = {self.acceptance_seed + k for k in range(self.tightenings + 1)}
        if self.search.seed in seeds or self.compare_seed in seeds:
            raise RlvError(f"robust.acceptance_seed: {sorted(seeds)} must differ from the search's seed "
                           f"({self.search.seed}) and compare_seed ({self.compare_seed}): the acceptance must land "
                           "what the search never saw")
        if not 0.0 < self.power < 1.0:
            raise RlvError(f"robust.power: must be in (0, 1), got {self.power!r}")
        if not self.tighten > 1.0:
            raise RlvError(f"robust.tighten: must be > 1, got {self.tighten!r}")
        if not self.starts or any(s not in STARTS for s in self.starts) or len(set(self.starts)) < len(self.starts):
            raise RlvError(f"robust.starts: one or more of {', '.join(STARTS)}, got {self.starts!r}")
        if self.algorithm not in ("amga", "nsga2"):
            raise RlvError(f"robust.algorithm: expected amga or nsga2, got {self.algorithm!r}")

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["starts"] = list(self.starts)
        return out


ROBUST_FULL = RobustSettings()
ROBUST_QUICK = RobustSettings(starts=("baseline",), search=SearchSettings(landings=120, tail=8, tail_set=12, max_evals=12, rounds=1,
                                                                         rhobeg=0.1, rhoend=0.02, schedule=()),
                              acceptance_samples=200, compare_samples=200, tightenings=0, subset_samples=50)


# --- typed results ---------------------------------------------------------------------------------


@dataclass
class DesignSummary:
    """One design across the dispersion: its values, the Monte Carlo's statistics (the
    :class:`~rlv_mujoco.robust.MonteCarloResult` JSON, without the landings), when known its real
    landings in the named conditions and geometry, and its subset-simulation estimate."""

    label: str
    design: dict[str, float]
    montecarlo: dict[str, Any]
    geometry: dict[str, Any] = field(default_factory=dict)
    landings: dict[str, dict] = field(default_factory=dict)
    estimate: dict | None = None

    def to_dict(self) -> dict:
        return jsonable(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: Mapping) -> "DesignSummary":
        return cls(**{f.name: data[f.name] for f in dataclasses.fields(cls) if f.name in data})


@dataclass
class SearchStep(StepResult):
    """One start's search (DIR/robust/search_<start>.json): the start's label, the design
    probability it held and its :class:`~rlv_mujoco.robust.search.SearchResult`."""

    start: str
    p_design: float
    result: SearchResult

    def content(self) -> dict:
        out = super().content()
        out["result"] = self.result.to_dict()
        return out

    @classmethod
    def _fields(cls, data: Mapping) -> dict:
        out = super()._fields(data)
        out["result"] = SearchResult.from_dict(data["result"])
        return out


@dataclass
class StartSearch:
    """A search of the stage as robust.json lists it: its start, the design probability held and
    the search's result (its keys flattened beside them in the JSON)."""

    start: str
    p_design: float
    result: SearchResult

    def to_dict(self) -> dict:
        return jsonable({"start": self.start, "p_design": self.p_design, **self.result.to_dict()})

    @classmethod
    def from_dict(cls, data: Mapping) -> "StartSearch":
        return cls(start=data["start"], p_design=data["p_design"],
                   result=SearchResult.from_dict({k: v for k, v in data.items() if k not in ("start", "p_design")}))


@dataclass
class SubsetStep(StepResult):
    """A subset-simulation estimate of one design (DIR/robust/subset_<label>.json)."""

    design: dict[str, float]
    estimate: dict


@dataclass
class Attempt:
    """One searched design and its acceptance: which start won, the design probability held,
    the design's evaluation by the search, and its acceptance Monte Carlo."""

    p_design: float
    start: str
    evaluation: Evaluation | None
    acceptance: dict | None  # the acceptance Monte Carlo's summary (MonteCarloResult.to_dict, no landings)

    def to_dict(self) -> dict:
        return jsonable(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: Mapping) -> "Attempt":
        evaluation = data.get("evaluation")
        return cls(p_design=data["p_design"], start=data["start"],
                   evaluation=None if evaluation is None else Evaluation.from_dict(evaluation),
                   acceptance=data.get("acceptance"))


@dataclass
class RobustStudy(StepResult):
    """The robust stage (DIR/robust.json): its settings, the target and design probability, the
    baseline and the two-condition optimum across the dispersion, every start's search, every
    attempt (a searched design and its acceptance), why it stopped, and the final design with its
    acceptance Monte Carlo and P(fail) estimate. ``robust``: the final design when accepted."""

    settings: dict[str, Any]
    target: float
    design_probability: float
    baseline: DesignSummary
    start: DesignSummary
    searches: list[StartSearch]
    attempts: list[Attempt]
    stop: str
    final: DesignSummary
    landings: dict[str, int]
    wall_time: float

    @property
    def accepted(self) -> bool:
        return bool(self.final.montecarlo["meets_target"])

    @property
    def robust(self) -> DesignSummary | None:
        return self.final if self.accepted else None

    def content(self) -> dict:
        out = super().content()
        for name in ("baseline", "start", "final"):
            out[name] = getattr(self, name).to_dict()
        out["attempts"] = [a.to_dict() for a in self.attempts]
        out["searches"] = [s.to_dict() for s in self.searches]
        return out

    @classmethod
    def _fields(cls, data: Mapping) -> dict:
        out = super()._fields(data)
        for name in ("baseline", "start", "final"):
            out[name] = DesignSummary.from_dict(data[name])
        out["attempts"] = [Attempt.from_dict(a) for a in data["attempts"]]
        out["searches"] = [StartSearch.from_dict(s) for s in data["searches"]]
        return out


#: Why the stage stopped (RobustStudy.stop), in the report's words.
STOPS = {
    "accepted": "accepted: the searched design's own Monte Carlo on fresh landings meets the target",
    "refused": "refused: the searched design failed its acceptance after every tightening",
    "no design": "stopped: no start's search found a design meeting every requirement on its touchdowns; the "
                 "final design is the baseline",
}


#: The final design as a file `rlv montecarlo --design` reads (DIR/robust_design.json).
DESIGN_FILE = "robust_design.json"


def content_digest(data: Mapping) -> str:
    """A digest of what a stored step computed (its file's keys but its inputs, wall time and
    code version)."""
    return digest({k: v for k, v in data.items() if k not in _STEP_KEYS})
