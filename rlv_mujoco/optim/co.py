"""Collaborative optimisation (Braun's CO, relaxed), generic (docs/method.md, section 5).

The system level chooses targets ``Z`` for all shared quantities; each subject (discipline)
keeps a local copy ``x_i`` of the targets it uses and finds the copy closest to them that meets
its own constraints:

    J_i*(Z) = min over x_i of  mean(((x_i - Z_i) / range)^2  [, ((y_i(x_i) - Z_yi) / range)^2])
              subject to g_ij(x_i) <= 0,

where ``y_i`` are optional subject outputs (coupling variables, as in the Sellar problem) that
must match other entries of ``Z``. Discrepancies are measured in units of each entry's range, so
with Z scaled to [0, 1] (the landing problem) J_i is exactly mean((x_i - Z_i)^2). Subjects are
solved with ASA (:func:`rlv_mujoco.optim.asa.asa_minimize`, polished by SLSQP), seeded from the
rounded target, so a result depends only on the target: the same with 1 or 8 workers, and safe
to cache. A target that already meets a subject's constraints (and has no outputs) gives
J_i = 0 at once, without running ASA.

The system problem minimises the user's objectives over Z subject to ``J_i*(Z) <= epsilon``
(the relaxation; with epsilon = 0 the constraints are degenerate: zero gradient at every
consistent point). It is a pymoo Problem, solved with any pymoo algorithm (NSGA-II by default;
:class:`rlv_mujoco.optim.amga.AMGA` works the same way). For a single objective the best point
can be polished by SLSQP using the post-optimality sensitivity dJ_i*/dZ = -2 (x_i* - Z_i)/n_i
(Braun 1996), exact at a subject optimum, on the equivalent constraint
sqrt(J_i*) <= sqrt(epsilon), whose gradient does not vanish at consistency.

:meth:`CollaborativeOptimization.all_at_once_problem` poses the same objectives and all
constraints directly over Z (the check of docs/method.md, section 9).
"""

from __future__ import annotations

import functools
import inspect
import math
import uuid
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.callback import Callback
from pymoo.core.problem import Problem
from pymoo.optimize import minimize as pymoo_minimize
from scipy.optimize import Bounds, minimize

from rlv_mujoco.numeric import check_bounds
from rlv_mujoco.optim.asa import asa_minimize
from rlv_mujoco.parallel import start_pool
from rlv_mujoco.progress import Progress

__all__ = [
    "Subject",
    "SubjectSolution",
    "CoHistory",
    "CoResult",
    "CollaborativeOptimization",
]


@dataclass(frozen=True)
class Subject:
    """One discipline of the collaborative optimisation.

    Parameters
    ----------
    name : str
        Used in histories, counts and error messages.
    variables : sequence of int
        Indices into Z of the targets this subject keeps a local copy of, in the order the
        subject's callables receive them.
    constraints : sequence of callables
        ``g(x) -> float or array``, feasible when every value is <= 0, on the subject's own
        variables in physical units (shape ``(n_local,)``, or ``(n, n_local)`` if vectorized).
    outputs : callable, optional
        ``y(x) -> array (n_out,)`` (``(n, n_out)`` if vectorized): quantities the subject computes
        that must match the targets ``output_targets`` (coupling variables).
    output_targets : sequence of int
        Indices into Z matched by ``outputs``.
    vectorized : bool
        The callables take a 2-D array of points and return one row per point; the feasibility
        of a whole population of targets is then checked in one call.
    max_evals : int
        ASA budget per subject solve (annealing).
    polish_evals : int
        Further calls for the SLSQP polish of each subject solve (the precision of J* and of
        its post-optimality gradient depends on it); 0 turns the polish off.
    asa_options : mapping
        Further keyword arguments for :func:`asa_minimize` (e.g. ``{"polish": False}``).
    """

    name: str
    variables: Sequence[int]
    constraints: Sequence[Callable] = ()
    outputs: Callable | None = None
    output_targets: Sequence[int] = ()
    vectorized: bool = False
    max_evals: int = 1500
    polish_evals: int = 400
    asa_options: Mapping = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "variables", tuple(int(i) for i in self.variables))
        object.__setattr__(self, "output_targets", tuple(int(i) for i in self.output_targets))
        constraints = (self.constraints,) if callable(self.constraints) else tuple(self.constraints)
        object.__setattr__(self, "constraints", constraints)
        object.__setattr__(self, "asa_options", dict(self.asa_options))
        if not self.variables:
            raise ValueError(f"subject {self.name!r}: needs at least one variable")
        if len(set(self.variables)) != len(self.variables):
            raise ValueError(f"subject {self.name!r}: variables repeat an index")
        if (self.outputs is None) != (len(self.output_targets) == 0):
            raise ValueError(f"subject {self.name!r}: outputs and output_targets go together")
        if any(not callable(g) for g in constraints):
            raise TypeError(f"subject {self.name!r}: every constraint must be callable")
        if self.max_evals < 10:
            raise ValueError(f"subject {self.name!r}: max_evals must be >= 10")
        if self.polish_evals < 0:
            raise ValueError(f"subject {self.name!r}: polish_evals must be >= 0")

    @property
    def target_indices(self) -> tuple[int, ...]:
        """Indices into Z of everything J compares against: variables, then output targets."""
        return self.variables + self.output_targets


@dataclass(frozen=True)
class SubjectSolution:
    """The answer of one subject to one target."""

    x: np.ndarray  # the subject's optimal local copy, physical units
    j: float  # J_i* at x
    feasible: bool  # x meets the subject's constraints
    gradient: np.ndarray  # dJ_i*/dZ_scaled over target_indices (post-optimality sensitivity)
    short_circuit: bool  # the target was feasible: J = 0 without ASA
    nfev: int  # ASA calls of J
    constraint_evals: int  # points at which the subject's constraints were evaluated


@dataclass
class CoHistory:
    """Subject convergence histories, one row per system evaluation batch (a generation).

    ``j_min``, ``j_median``, ``j_max`` have shape (n_batches, n_subjects): J_i* over the batch's
    targets; ``consistent`` (same shape) the share of them with J_i* <= epsilon, the targets the
    subject accepts; ``n_eval`` is the cumulative number of system evaluations after the batch
    and ``phase`` says whether the batch came from the system algorithm ("system") or the polish.
    """

    subject_names: list[str]
    n_eval: list[int] = field(default_factory=list)
    j_min: list[list[float]] = field(default_factory=list)
    j_median: list[list[float]] = field(default_factory=list)
    j_max: list[list[float]] = field(default_factory=list)
    phase: list[str] = field(default_factory=list)
    consistent: list[list[float]] = field(default_factory=list)

    def record(self, n_eval: int, j_values: np.ndarray, phase: str, epsilon: float = 0.0) -> None:
        self.n_eval.append(int(n_eval))
        self.j_min.append(np.min(j_values, axis=0).tolist())
        self.j_median.append(np.median(j_values, axis=0).tolist())
        self.j_max.append(np.max(j_values, axis=0).tolist())
        self.consistent.append(np.mean(j_values <= epsilon, axis=0).tolist())
        self.phase.append(phase)

    def as_arrays(self) -> dict[str, np.ndarray]:
        return {"n_eval": np.asarray(self.n_eval), "j_min": np.asarray(self.j_min),
                "j_median": np.asarray(self.j_median), "j_max": np.asarray(self.j_max),
                "consistent": np.asarray(self.consistent)}

    _KEYS = ("subject_names", "n_eval", "j_min", "j_median", "j_max", "consistent", "phase")

    def to_dict(self) -> dict:
        """JSON-ready (the order of the saved files)."""
        return {k: getattr(self, k) for k in self._KEYS}

    @classmethod
    def from_dict(cls, data: Mapping) -> "CoHistory":
        """From :meth:`to_dict` (``consistent`` may be missing from an older file)."""
        return cls(**{k: list(data[k]) for k in cls._KEYS if k in data})


@dataclass
class CoResult:
    """Result of :meth:`CollaborativeOptimization.solve`.

    ``Z`` (alias ``X``): the Pareto set of system targets, physical units, shape (n, n_z);
    ``F``: objectives (n, n_obj); ``J``: J_i* at each point (n, n_subjects); ``subject_x``: per
    subject, the optimal local copies (n, n_local_i); ``feasible``: every J_i* <= epsilon;
    ``counts``: per subject name, the numbers of solve requests, cache hits, short circuits,
    ASA runs, ASA evaluations and constraint evaluations; ``n_system_evals``: system
    evaluations; ``polished``: the SLSQP polish improved the single-objective optimum;
    ``raw``: pymoo's result.
    """

    Z: np.ndarray
    F: np.ndarray
    J: np.ndarray
    subject_x: list[np.ndarray]
    feasible: np.ndarray
    history: CoHistory
    counts: dict[str, dict[str, int]]
    n_system_evals: int
    polished: bool = False
    raw: object = None

    @property
    def X(self) -> np.ndarray:  # noqa: N802 - pymoo's name for the design set
        return self.Z

    def to_dict(self) -> dict:
        """A JSON-serialisable summary (no pymoo objects)."""
        return {
            "Z": self.Z.tolist(), "F": self.F.tolist(), "J": self.J.tolist(),
            "subject_x": [x.tolist() for x in self.subject_x],
            "feasible": self.feasible.tolist(),
            "history": self.history.to_dict(),
            "counts": self.counts, "n_system_evals": self.n_system_evals, "polished": self.polished,
        }


def _call_rows(function: Callable, points: np.ndarray, vectorized: bool) -> np.ndarray:
    """Evaluate a subject callable at points (n, d); returns (n, m)."""
    if vectorized:
        values = np.asarray(function(points), dtype=float)
        return values.reshape(points.shape[0], -1)
    return np.stack([np.asarray(function(p), dtype=float).reshape(-1) for p in points])


def _solve_subject(subject: Subject, bounds: np.ndarray, target: np.ndarray, entropy: list[int],
                   precheck: bool) -> SubjectSolution:
    """Minimise J for one subject and one (scaled, rounded) target. Module-level: picklable.

    ``bounds`` (n_targets, 2) are the physical bounds of ``subject.target_indices``; ``target``
    is scaled to [0, 1] over the same entries. ``precheck``: test the target's feasibility
    first (False when the caller already found it infeasible).
    """
    n_local = len(subject.variables)
    lower, span = bounds[:, 0], bounds[:, 1] - bounds[:, 0]
    n_terms = target.size
    target_local = target[:n_local]
    constraint_evals = 0

    def physical(u: np.ndarray) -> np.ndarray:
        return lower[:n_local] + u * span[:n_local]

    def call(function: Callable, x: np.ndarray) -> np.ndarray:
        if subject.vectorized:
            return np.asarray(function(x[None, :]), dtype=float).reshape(-1)
        return np.asarray(function(x), dtype=float).reshape(-1)

    def scaled_outputs(u: np.ndarray) -> np.ndarray:
        y = call(subject.outputs, physical(u))
        return (y - lower[n_local:]) / span[n_local:]

    def discrepancy(u: np.ndarray) -> np.ndarray:
        if subject.outputs is None:
            return u - target_local
        return np.concatenate([u - target_local, scaled_outputs(u) - target[n_local:]])

    def objective(u: np.ndarray) -> float:
        d = discrepancy(u)
        return float(np.dot(d, d) / n_terms)

    def solution(u: np.ndarray, short_circuit: bool, nfev: int, feasible: bool) -> SubjectSolution:
        d = discrepancy(u) if not short_circuit else np.zeros(n_terms)
        return SubjectSolution(x=physical(u), j=float(np.dot(d, d) / n_terms), feasible=feasible,
                               gradient=-2.0 * d / n_terms, short_circuit=short_circuit, nfev=nfev,
                               constraint_evals=constraint_evals)

    if precheck:
        constraint_evals += 1
        feasible = all(np.all(call(g, physical(target_local)) <= 0.0) for g in subject.constraints)
        if feasible and subject.outputs is None:
            return solution(target_local.copy(), True, 0, True)

    if subject.vectorized:
        wrapped = [(lambda u, g=g: call(g, physical(u))) for g in subject.constraints]
    else:
        wrapped = [(lambda u, g=g: g(physical(u))) for g in subject.constraints]
    options = {"polish": subject.polish_evals > 0, "polish_evals": subject.polish_evals,
               **subject.asa_options}
    result = asa_minimize(objective, [(0.0, 1.0)] * n_local, x0=target_local,
                          max_evals=subject.max_evals + subject.polish_evals,
                          seed=np.random.SeedSequence(entropy),
                          constraints=wrapped or None, **options)
    constraint_evals += int(result.ncev)
    return solution(np.asarray(result.x, float), False, int(result.nfev), bool(result.success))


# Subjects installed in a worker process by its pool's initializer, by CO instance.
_INSTALLED_SUBJECTS: dict[str, list[Subject]] = {}


def _install_subjects(token: str, subjects: Sequence[Subject]) -> None:
    _INSTALLED_SUBJECTS[token] = list(subjects)


def _solve_installed(token: str, index: int, *task) -> SubjectSolution:
    """:func:`_solve_subject` for the index-th subject installed in this worker."""
    return _solve_subject(_INSTALLED_SUBJECTS[token][index], *task)


def _wants_subject_x(function: Callable) -> bool:
    """True if an objective takes (z, subject_x) rather than (z)."""
    try:
        parameters = inspect.signature(function).parameters.values()
    except (TypeError, ValueError):
        return False
    positional = [p for p in parameters
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL)]
    return len(positional) >= 2 or any(p.kind == p.VAR_POSITIONAL for p in positional)


class _EvaluationCount(Callback):
    """pymoo's per-generation callback, as a ``progress(system evaluations, total)``."""

    def __init__(self, progress: Progress | None, termination):
        super().__init__()
        self.progress = progress
        self.total = int(termination[1]) if isinstance(termination, tuple) and termination[0] == "n_eval" else None

    def notify(self, algorithm) -> None:
        if self.progress is not None:
            done = int(algorithm.evaluator.n_eval)
            self.progress(done, max(done, self.total or done))


class CollaborativeOptimization:
    """Braun's relaxed collaborative optimisation over targets Z.

    Parameters
    ----------
    subjects : sequence of Subject
    objectives : sequence of callables
        System objectives to minimise, each ``f(z)`` or ``f(z, subject_x)`` with ``z`` the
        targets (physical, shape (n_z,)) and ``subject_x`` a tuple of the subjects' optimal
        local copies.
    bounds : sequence of (low, high) pairs
        Bounds of Z (physical units); discrepancies are measured in units of these ranges.
    epsilon : float
        Relaxation: the system constraint is J_i*(Z) <= epsilon (docs/method.md: 1e-4).
    cache_resolution : float
        Targets are rounded to this step (in scaled units) before a subject sees them; the
        rounded target is the cache key and seeds the subject's ASA.
    n_workers : int
        Parallel subject solves per system batch (1: serial).
    executor : "thread" or "process"
        Pool type when n_workers > 1 (a process pool needs picklable subject callables).
    seed : int
        Mixed into every subject's ASA seed.
    """

    def __init__(self, subjects: Sequence[Subject], objectives: Sequence[Callable], bounds,
                 *, epsilon: float = 1e-4, cache_resolution: float = 1e-12, n_workers: int = 1,
                 executor: str = "thread", seed: int = 0):
        self.subjects = list(subjects)
        if not self.subjects or not all(isinstance(s, Subject) for s in self.subjects):
            raise TypeError("subjects: expected a non-empty sequence of Subject")
        self.objectives = [objectives] if callable(objectives) else list(objectives)
        if not self.objectives or not all(callable(f) for f in self.objectives):
            raise TypeError("objectives: expected a non-empty sequence of callables")
        self.bounds = check_bounds(bounds)
        self.n_var = self.bounds.shape[0]
        for subject in self.subjects:
            if any(not 0 <= i < self.n_var for i in subject.target_indices):
                raise ValueError(f"subject {subject.name!r}: an index is outside 0..{self.n_var - 1}")
        if len({s.name for s in self.subjects}) != len(self.subjects):
            raise ValueError("subjects: names must be unique")
        if not epsilon >= 0.0:
            raise ValueError(f"epsilon: must be >= 0, got {epsilon}")
        if not cache_resolution > 0.0:
            raise ValueError("cache_resolution: must be > 0")
        if executor not in ("thread", "process"):
            raise ValueError(f"executor: expected 'thread' or 'process', got {executor!r}")
        if int(n_workers) < 1:
            raise ValueError("n_workers: must be >= 1")
        self.epsilon = float(epsilon)
        self.cache_resolution = float(cache_resolution)
        self.n_workers = int(n_workers)
        self.executor_kind = executor
        self.seed = int(seed)
        self._wants_x = [_wants_subject_x(f) for f in self.objectives]
        self._cache: list[dict[tuple[int, ...], SubjectSolution]] = [{} for _ in self.subjects]
        self._executor: Executor | None = None
        self._token: str | None = None  # names this instance's subjects in its worker processes
        self.counts = {s.name: {"requests": 0, "cache_hits": 0, "short_circuits": 0, "asa_runs": 0,
                                "asa_nfev": 0, "constraint_evals": 0} for s in self.subjects}
        self.history = CoHistory([s.name for s in self.subjects])
        self.n_system_evals = 0

    # -- scaling ---------------------------------------------------------------------------
    @property
    def span(self) -> np.ndarray:
        return self.bounds[:, 1] - self.bounds[:, 0]

    def scale(self, z) -> np.ndarray:
        return (np.asarray(z, dtype=float) - self.bounds[:, 0]) / self.span

    def unscale(self, u) -> np.ndarray:
        return self.bounds[:, 0] + np.asarray(u, dtype=float) * self.span

    # -- subjects --------------------------------------------------------------------------
    def _key(self, index: int, z_scaled: np.ndarray) -> tuple[int, ...]:
        indices = list(self.subjects[index].target_indices)
        clipped = np.clip(z_scaled[indices], 0.0, 1.0)
        return tuple(int(k) for k in np.rint(clipped / self.cache_resolution))

    def _task(self, index: int, key: tuple[int, ...], precheck: bool):
        subject = self.subjects[index]
        target = np.asarray(key, dtype=float) * self.cache_resolution
        # Seed from the target alone, so results do not depend on order or workers.
        entropy = [self.seed, index] + [k + (1 << 62) for k in key]
        return subject, self.bounds[list(subject.target_indices)], target, entropy, precheck

    def _pool(self) -> Executor | None:
        if self.n_workers == 1:
            return None
        if self._executor is None:
            if self.executor_kind == "process":
                # Spawned, BLAS single-threaded (rlv_mujoco.parallel); the subjects (with any
                # surrogates in them) are sent to each worker once, as it starts.
                self._token = uuid.uuid4().hex
                self._executor = start_pool(self.n_workers,
                                            functools.partial(_install_subjects, self._token, self.subjects))
            else:
                self._executor = ThreadPoolExecutor(max_workers=self.n_workers)
        return self._executor

    def _run_solves(self, pending: list[tuple[int, tuple[int, ...], bool]]) -> list[SubjectSolution]:
        tasks = [self._task(index, key, pre) for index, key, pre in pending]
        pool = self._pool()
        if pool is None or not tasks:
            return [_solve_subject(*task) for task in tasks]
        if self.executor_kind == "process":
            return list(pool.map(_solve_installed, [self._token] * len(tasks), [i for i, _, _ in pending],
                                 *list(zip(*tasks))[1:]))
        return list(pool.map(_solve_subject, *zip(*tasks)))

    def close(self) -> None:
        """Shut down the worker pool, if any."""
        if self._executor is not None:
            self._executor.shutdown()
            self._executor = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def solve_subjects(self, Z, which: Sequence[int] | None = None  # noqa: N803
                       ) -> list[list[SubjectSolution]]:
        """Subject solutions for each row of Z (physical, (n, n_z)): ``[row][k]`` for the k-th
        subject of ``which`` (default: all subjects, in order)."""
        Z = np.atleast_2d(np.asarray(Z, dtype=float))
        if Z.shape[1] != self.n_var:
            raise ValueError(f"Z: expected {self.n_var} columns, got {Z.shape[1]}")
        which = list(range(len(self.subjects))) if which is None else [int(i) for i in which]
        if any(not 0 <= i < len(self.subjects) for i in which):
            raise ValueError(f"subject index: expected 0..{len(self.subjects) - 1}")
        scaled = (Z - self.bounds[:, 0]) / self.span
        keys = [{i: self._key(i, row) for i in which} for row in scaled]
        pending = []  # (subject index, key, precheck) still to solve
        for index in which:
            subject = self.subjects[index]
            counts = self.counts[subject.name]
            cache = self._cache[index]
            missing = list(dict.fromkeys(k[index] for k in keys if k[index] not in cache))
            counts["requests"] += len(keys)
            counts["cache_hits"] += len(keys) - len(missing)
            precheck = [True] * len(missing)
            if subject.vectorized and missing and subject.outputs is None:
                # One call per constraint for the whole batch of targets.
                local = list(subject.variables)
                targets = np.asarray(missing, dtype=float) * self.cache_resolution
                points = self.bounds[local, 0] + targets * self.span[local]
                feasible = np.ones(len(missing), dtype=bool)
                for g in subject.constraints:
                    feasible &= np.all(_call_rows(g, points, True) <= 0.0, axis=1)
                counts["constraint_evals"] += len(missing)
                still = []
                for key, ok, point in zip(missing, feasible, points):
                    if ok:
                        cache[key] = SubjectSolution(x=point, j=0.0, feasible=True,
                                                     gradient=np.zeros(len(key)), short_circuit=True,
                                                     nfev=0, constraint_evals=1)
                        counts["short_circuits"] += 1
                    else:
                        still.append(key)
                missing, precheck = still, [False] * len(still)
            pending += [(index, key, pre) for key, pre in zip(missing, precheck)]
        # Every subject's solves of this batch at once, so that the workers share them out.
        for (index, key, _), solution in zip(pending, self._run_solves(pending)):
            self._cache[index][key] = solution
            counts = self.counts[self.subjects[index].name]
            counts["short_circuits"] += int(solution.short_circuit)
            counts["asa_runs"] += int(not solution.short_circuit)
            counts["asa_nfev"] += solution.nfev
            counts["constraint_evals"] += solution.constraint_evals
        return [[self._cache[i][k[i]] for i in which] for k in keys]

    def solve_subject(self, index: int, z) -> SubjectSolution:
        """One subject's solution for one target vector z (physical, (n_z,))."""
        return self.solve_subjects(np.asarray(z, dtype=float)[None, :], which=[index])[0][0]

    # -- system level ----------------------------------------------------------------------
    def evaluate(self, Z, phase: str = "system") -> dict[str, np.ndarray]:  # noqa: N803
        """F, G = J - epsilon and J for each row of Z (physical); records the history."""
        Z = np.atleast_2d(np.asarray(Z, dtype=float))
        solutions = self.solve_subjects(Z)
        J = np.array([[s.j for s in row] for row in solutions])
        F = np.empty((Z.shape[0], len(self.objectives)))
        for r, (z, row) in enumerate(zip(Z, solutions)):
            subject_x = tuple(s.x for s in row)
            for c, (f, wants) in enumerate(zip(self.objectives, self._wants_x)):
                F[r, c] = float(f(z, subject_x) if wants else f(z))
        self.n_system_evals += Z.shape[0]
        self.history.record(self.n_system_evals, J, phase, self.epsilon)
        return {"F": F, "G": J - self.epsilon, "J": J, "solutions": solutions}

    def problem(self) -> Problem:
        """The system problem as a pymoo Problem over Z scaled to [0, 1]."""
        return _SystemProblem(self)

    def all_at_once_problem(self, output_tolerance: float | None = None) -> Problem:
        """The same objectives and every subject's constraints directly over Z (scaled [0, 1]).

        Subject outputs become consistency constraints |y_i(Z_i) - Z_yi| / range <= tol
        (``output_tolerance``, default sqrt(epsilon)); objectives that take ``subject_x`` get
        the subjects' slices of Z.
        """
        tol = math.sqrt(self.epsilon) if output_tolerance is None else float(output_tolerance)
        return _AllAtOnceProblem(self, tol)

    def solve(self, algorithm=None, termination=None, *, seed: int = 1, polish: bool | None = None,
              polish_epsilon: float | None = None, polish_maxiter: int = 100,
              verbose: bool = False, progress: Progress | None = None) -> CoResult:
        """Run the system-level algorithm (default NSGA-II, pop 40) and collect the result.

        ``termination`` is any pymoo termination (default ``("n_gen", 50)``). ``polish``
        (default: on for one objective) refines the best point with SLSQP on Z using the
        post-optimality gradients of J_i*; it is kept only if it is feasible and better.
        ``polish_epsilon`` (default ``epsilon``) lets the polish tighten the relaxation: a
        loose epsilon helps the system algorithm find the right region, a tight one makes the
        polished targets consistent. ``progress(done, total)`` follows the system evaluations
        after each generation (total: an ``("n_eval", N)`` termination's N, else the count so far).
        """
        if algorithm is None:
            algorithm = NSGA2(pop_size=40)
        termination = ("n_gen", 50) if termination is None else termination
        if polish is None:
            polish = len(self.objectives) == 1
        if polish and len(self.objectives) != 1:
            raise ValueError("polish: only for a single objective")
        try:
            raw = pymoo_minimize(self.problem(), algorithm, termination, seed=seed, verbose=verbose,
                                 callback=_EvaluationCount(progress, termination))
            if raw.opt is not None and len(raw.opt) > 0:
                U = np.atleast_2d(raw.opt.get("X"))
            else:
                pop = raw.pop
                U = np.atleast_2d(pop.get("X")[[int(np.argmin(pop.get("CV").reshape(-1)))]])
            Z = self.unscale(U)
            polished = False
            if polish:
                tight = self.epsilon if polish_epsilon is None else float(polish_epsilon)
                if not 0.0 < tight <= self.epsilon:
                    raise ValueError(f"polish_epsilon: must be in (0, epsilon], got {polish_epsilon}")
                z_polished = self._polish(Z[0], tight, polish_maxiter)
                if z_polished is not None:
                    Z, polished = z_polished[None, :], True
            out = self.evaluate(Z, phase="final")
        finally:
            self.close()
        solutions = out["solutions"]
        return CoResult(
            Z=Z, F=out["F"], J=out["J"],
            subject_x=[np.array([row[i].x for row in solutions]) for i in range(len(self.subjects))],
            feasible=np.all(out["J"] <= self.epsilon, axis=1), history=self.history,
            counts={k: dict(v) for k, v in self.counts.items()}, n_system_evals=self.n_system_evals,
            polished=polished, raw=raw)

    def _polish(self, z_start: np.ndarray, epsilon: float, maxiter: int) -> np.ndarray | None:
        """SLSQP on the scaled targets from z_start; None unless it ends feasible and better.

        The relaxation is tightened in stages (epsilon of the CO, then / 1000 per stage, down to
        ``epsilon``): with a thin feasible tube SLSQP crawls, from a nearby start it does not.
        """
        objective = self.objectives[0]
        wants = self._wants_x[0]
        n_sub = len(self.subjects)
        box = Bounds(np.zeros(self.n_var), np.ones(self.n_var))

        def f(u):
            z = self.unscale(np.clip(u, 0.0, 1.0))
            if not wants:
                return float(objective(z))
            row = self.solve_subjects(z[None, :])[0]
            return float(objective(z, tuple(s.x for s in row)))

        memo: dict[bytes, list[SubjectSolution]] = {}

        def subject_rows(u):
            u = np.clip(u, 0.0, 1.0)
            key = u.tobytes()
            if key not in memo:  # SLSQP asks for the constraint and its Jacobian at one point
                memo[key] = self.evaluate(self.unscale(u)[None, :], phase="polish")["solutions"][0]
            return memo[key]

        def constraint_jacobian(u):
            jac = np.zeros((n_sub, self.n_var))
            for i, s in enumerate(subject_rows(u)):
                if s.j > 0.0:
                    np.subtract.at(jac[i], list(self.subjects[i].target_indices),
                                   s.gradient / (2.0 * math.sqrt(s.j)))
            return jac

        stages = [self.epsilon]
        while stages[-1] / 1000.0 > epsilon:
            stages.append(stages[-1] / 1000.0)
        if stages[-1] != epsilon:
            stages.append(epsilon)

        u_start = np.clip(self.scale(z_start), 0.0, 1.0)
        start_j = np.array([s.j for s in subject_rows(u_start)])
        u = u_start
        for stage_epsilon in stages:
            # sqrt(eps) - sqrt(J_i*) >= 0: the same set as J_i* <= eps, but sqrt(J*) is a distance
            # to the subject's feasible set, whose gradient does not vanish near consistency
            # (the degeneracy of J* itself, docs/method.md section 5).
            root_epsilon = math.sqrt(stage_epsilon)

            def constraint(v, root_epsilon=root_epsilon):
                return np.array([root_epsilon - math.sqrt(s.j) for s in subject_rows(v)])

            for _attempt in range(3):  # a restart resets SLSQP's quasi-Newton matrix
                res = minimize(f, u, method="SLSQP", bounds=box,
                               constraints=[{"type": "ineq", "fun": constraint, "jac": constraint_jacobian}],
                               options={"maxiter": int(maxiter), "ftol": 1e-12})
                u = np.clip(res.x, 0.0, 1.0)
                if res.success and np.all(constraint(u) >= -1e-9 * root_epsilon):
                    break
        self.last_polish_message = str(res.message)
        end_j = np.array([s.j for s in subject_rows(u)])
        if not np.all(end_j <= epsilon * (1.0 + 1e-6) + 1e-15):
            return None
        if np.all(start_j <= epsilon) and f(u) >= f(u_start):
            return None
        return self.unscale(u)


class _SystemProblem(Problem):
    """min F(Z) s.t. J_i*(Z) - epsilon <= 0, over Z scaled to [0, 1]."""

    def __init__(self, co: CollaborativeOptimization):
        super().__init__(n_var=co.n_var, n_obj=len(co.objectives), n_ieq_constr=len(co.subjects),
                         xl=0.0, xu=1.0)
        self.co = co

    def _evaluate(self, x, out, *args, **kwargs):
        result = self.co.evaluate(self.co.unscale(x))
        out["F"] = result["F"]
        out["G"] = result["G"]


class _AllAtOnceProblem(Problem):
    """Objectives and all subject constraints directly on Z (scaled to [0, 1])."""

    def __init__(self, co: CollaborativeOptimization, output_tolerance: float):
        self.co = co
        self.output_tolerance = output_tolerance
        probe = co.unscale(np.full(co.n_var, 0.5))
        self._n_constraints = [self._subject_constraints(s, probe[None, :]).shape[1] for s in co.subjects]
        super().__init__(n_var=co.n_var, n_obj=len(co.objectives), n_ieq_constr=sum(self._n_constraints),
                         xl=0.0, xu=1.0)

    def _subject_constraints(self, subject: Subject, Z: np.ndarray) -> np.ndarray:
        points = Z[:, list(subject.variables)]
        columns = [_call_rows(g, points, subject.vectorized) for g in subject.constraints]
        if subject.outputs is not None:
            idx = list(subject.output_targets)
            y = _call_rows(subject.outputs, points, subject.vectorized)
            gap = np.abs(y - Z[:, idx]) / self.co.span[idx]
            columns.append(gap - self.output_tolerance)
        if not columns:
            return np.zeros((Z.shape[0], 0))
        return np.hstack(columns)

    def _evaluate(self, x, out, *args, **kwargs):
        Z = self.co.unscale(x)
        G = np.hstack([self._subject_constraints(s, Z) for s in self.co.subjects])
        F = np.empty((Z.shape[0], len(self.co.objectives)))
        for r, z in enumerate(Z):
            subject_x = tuple(z[list(s.variables)] for s in self.co.subjects)
            for c, (f, wants) in enumerate(zip(self.co.objectives, self.co._wants_x)):
                F[r, c] = float(f(z, subject_x) if wants else f(z))
        out["F"] = F
        out["G"] = G
