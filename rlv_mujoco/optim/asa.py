"""Adaptive simulated annealing (Ingber's ASA), bounded, as a scipy-style solver.

Implements docs/method.md section 7 (the subject-level optimiser of the paper's collaborative
optimisation). The names of the options follow Ingber's ASA options where one exists
(``Temperature_Ratio_Scale`` -> ``temperature_ratio_scale`` and so on).

The algorithm, for ``D`` parameters on the box ``[A_i, B_i]``:

- Each parameter has its own temperature ``T_i(k_i) = T_0i exp(-c_i k_i^(Q/D))`` with
  ``c_i = m exp(-n/D)``, ``m = -ln(temperature_ratio_scale)``, ``n = ln(temperature_anneal_scale)``
  and ``Q = quench_parameter_scale`` (1: no quenching). ``k_i`` counts generated states.
- A new state perturbs every parameter with Ingber's heavy-tailed generating distribution
  ``y_i = sgn(u - 1/2) T_i ((1 + 1/T_i)^|2u - 1| - 1)``, ``x_i' = x_i + y_i (B_i - A_i)``; a
  component that falls outside its bounds is redrawn (so the objective is never called outside
  the box).
- Acceptance is Metropolis, ``exp(-(f' - f) / T_cost) > u``, on a separate cost temperature
  ``T_cost(k_c) = T_0cost exp(-c_cost k_c^(Q_cost/D))``, ``c_cost = c * cost_parameter_scale_ratio``,
  where ``k_c`` counts accepted states. ``T_0cost`` is the mean absolute cost of
  ``number_cost_samples`` generated states (Ingber's ``Number_Cost_Samples``; a value below -1
  uses the standard deviation of that many costs instead).
- Re-annealing every ``acceptance_frequency_modulus`` accepted or
  ``generated_frequency_modulus`` generated states: forward finite differences at the best
  point (step ``delta_x`` times the range) give the sensitivities
  ``s_i = |df/dx_i| (B_i - A_i)``; each temperature becomes ``T_i s_max / s_i`` (capped at
  ``T_0i``) and ``k_i`` is reset to match, so insensitive parameters are searched more widely.
  The cost temperature is reset to ``max(|f_current|, |f_best|, |f_current - f_best|)``
  (capped at ``T_0cost``) and ``k_c`` to match (Ingber's ``Reanneal_Cost = 1``).
  The sensitivities are range-scaled (Ingber uses the raw tangents) so that the rule does not
  depend on the units of the parameters; curvatures are not computed.

Constraints use the feasibility-first rule (Deb 2000) rather than a penalty: a feasible state
beats an infeasible one, two infeasible states compare by total violation
``sum(max(g_j(x), 0))``, two feasible states by ``f``. While the current state is infeasible a
candidate is accepted when its violation is no larger; a feasible current state never moves to
an infeasible one (Ingber's "invalid state": generated, counted, discarded); Metropolis applies
between feasible states. During the annealing ``fun`` is only called at feasible points, so
it may be undefined elsewhere; the SLSQP polish may call it a little outside the constraints
(never outside the bounds): pass ``polish=False`` if that matters. A non-finite ``fun`` counts
as ``+inf``, a non-finite constraint as violated.

This is not :func:`scipy.optimize.dual_annealing` (generalised simulated annealing with a
single visiting temperature): ASA has per-parameter temperatures and re-annealing. It is laid
out the way dual_annealing is, one job per class: :class:`ObjectiveFunWrapper` (fun and the
constraints, counted against the budget), :class:`VisitingDistribution` (the per-parameter
temperatures and the generating distribution), :class:`CostTemperature` (the acceptance
temperature), :class:`EnergyState` (the current and best states), :class:`StrategyChain` (the
annealing loop with its re-annealing) and :class:`LocalSearchWrapper` (the polish);
:func:`asa_minimize` checks the options, assembles them and returns the OptimizeResult.

Programming errors (a bad bound, option or callable) raise ValueError or TypeError, as scipy's
solvers do.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import Bounds, OptimizeResult, minimize

from rlv_mujoco.numeric import check_bounds

__all__ = ["asa_minimize", "ObjectiveFunWrapper", "VisitingDistribution", "CostTemperature",
           "EnergyState", "StrategyChain", "LocalSearchWrapper"]

# Floor on temperatures so that 1/T stays finite in the generating distribution.
_TEMPERATURE_FLOOR = 1e-300
# SLSQP may end a hair outside an active constraint; the polish asks for g(x) <= -margin.
_POLISH_MARGIN = 1e-10

#: A state: (total constraint violation, cost); the cost is NaN where fun was not called.
State = tuple[float, float]


class _BudgetExhausted(Exception):
    """Raised inside the polish when the evaluation budget runs out."""


def is_better(a: State, b: State) -> bool:
    """Feasibility first (Deb 2000): less violation wins; between feasible states, lower cost."""
    if a[0] != b[0]:
        return a[0] < b[0]
    return a[0] == 0.0 and a[1] < b[1]


# --- the objective and the constraints ----------------------------------------------------------


class ObjectiveFunWrapper:
    """``fun`` and the constraints, with their call counts (scipy's ObjectiveFunWrapper).

    ``nfev`` counts calls of fun, ``ncev`` calls of the constraints and ``ncev_only`` the
    constraint calls at points where fun was not called: a state costs one call either way, so
    ``calls = nfev + ncev_only`` is what the budget counts.
    """

    def __init__(self, fun: Callable, args: tuple, constraints: list[Callable]):
        self.fun, self.args, self.constraints = fun, args, constraints
        self.nfev = self.ncev = self.ncev_only = 0

    @property
    def calls(self) -> int:
        return self.nfev + self.ncev_only

    def violation(self, x: np.ndarray) -> float:
        """Total violation sum(max(g_j(x), 0)); inf if a constraint is not finite."""
        self.ncev += 1
        total = 0.0
        for g in self.constraints:
            values = g(x)
            if isinstance(values, (float, int)):  # the common scalar case, without numpy
                value = float(values)
                if not math.isfinite(value):
                    return math.inf
                total += value if value > 0.0 else 0.0
                continue
            values = np.asarray(values, dtype=float).reshape(-1)
            if not np.all(np.isfinite(values)):
                return math.inf
            total += float(np.sum(np.maximum(values, 0.0)))
        return total

    def cost(self, x: np.ndarray) -> float:
        self.nfev += 1
        value = float(self.fun(x, *self.args))
        return value if math.isfinite(value) else math.inf

    def evaluate(self, x: np.ndarray) -> State:
        """(violation, cost) of a state; cost is NaN where infeasible (fun not called)."""
        violation = self.violation(x) if self.constraints else 0.0
        if violation > 0.0:
            self.ncev_only += 1
            return violation, math.nan
        return 0.0, self.cost(x)


# --- temperatures -------------------------------------------------------------------------------


class VisitingDistribution:
    """Per-parameter temperatures ``T_i = T_0i exp(-c k_i^(Q/D))`` and Ingber's generating
    distribution (docs/method.md section 7); ``k_i`` counts the states generated, re-annealing
    resets it from the sensitivities."""

    def __init__(self, lower: np.ndarray, upper: np.ndarray, rng: np.random.Generator,
                 coefficient: float, exponent: float, initial_temperature: float):
        self.lower, self.upper, self.span = lower, upper, upper - lower
        self.rng = rng
        self.coefficient, self.exponent = coefficient, exponent
        self.initial_temperature = np.full(lower.size, float(initial_temperature))
        self.k = np.zeros(lower.size)  # Ingber's index_parameter_generations

    def temperatures(self) -> np.ndarray:
        t = self.initial_temperature * np.exp(-self.coefficient * self.k**self.exponent)
        return np.maximum(t, _TEMPERATURE_FLOOR)

    def visit(self, x: np.ndarray, temperature: np.ndarray) -> np.ndarray:
        """A new state from x: every component perturbed, redrawn until inside the box."""
        lower, upper, span, rng = self.lower, self.upper, self.span, self.rng
        log_base = np.log1p(1.0 / temperature)
        u = rng.random(x.size)
        step = np.sign(u - 0.5) * temperature * np.expm1(np.abs(2.0 * u - 1.0) * log_base)
        candidate = x + step * span
        outside = np.flatnonzero((candidate < lower) | (candidate > upper))
        while outside.size:  # redraw only the components that left the box
            u = rng.random(outside.size)
            step = (np.sign(u - 0.5) * temperature[outside]
                    * np.expm1(np.abs(2.0 * u - 1.0) * log_base[outside]))
            trial = x[outside] + step * span[outside]
            inside = (trial >= lower[outside]) & (trial <= upper[outside])
            candidate[outside[inside]] = trial[inside]
            outside = outside[~inside]
        return candidate

    def reanneal(self, sensitivities: np.ndarray) -> None:
        """``T_i <- T_i s_max / s_i`` (capped at T_0i), by resetting k_i to match."""
        s_max = float(np.max(sensitivities))
        usable = sensitivities > 1e-300 * max(s_max, 1e-300)
        if not (s_max > 0.0 and np.any(usable)):
            return
        new_temperature = self.temperatures()[usable] * s_max / sensitivities[usable]
        ratio = self.initial_temperature[usable] / new_temperature
        self.k[usable] = np.where(
            ratio > 1.0,
            (np.log(np.maximum(ratio, 1.0)) / self.coefficient) ** (1.0 / self.exponent),
            1.0,
        )


class CostTemperature:
    """The acceptance temperature ``T_0cost exp(-c_cost k_c^(Q_cost/D))``; ``k_c`` counts the
    accepted states. ``T_0cost`` comes from sampled costs (Ingber's Number_Cost_Samples: the
    mean absolute cost, or their standard deviation when ``number_cost_samples < -1``), or from
    the first feasible cost when no sample was feasible."""

    def __init__(self, coefficient: float, exponent: float, number_cost_samples: int):
        self.coefficient, self.exponent = coefficient, exponent
        self.number_cost_samples = number_cost_samples
        self.initial: float | None = None
        self.k = 0.0  # Ingber's index_cost_acceptances

    def initialise(self, costs: np.ndarray) -> None:
        if costs.size == 0:
            self.initial = None
            return
        if self.number_cost_samples < -1 and costs.size > 1:
            value = float(np.std(costs))
        else:
            value = float(np.mean(np.abs(costs)))
        self.initial = value if value > 0.0 else 1.0

    def accepts(self, delta: float, u: float) -> bool:
        """Metropolis: always downhill, uphill with probability exp(-delta / T_cost)."""
        temperature = self.initial * math.exp(-self.coefficient * self.k**self.exponent)
        if delta <= 0.0:
            return True
        if math.isinf(delta) or temperature <= 0.0:
            return False
        return math.exp(-delta / temperature) > u

    def reanneal(self, level: float) -> None:
        """Reset k_c so that T_cost = level (capped at T_0cost), Ingber's Reanneal_Cost = 1."""
        if math.isfinite(level) and level > 0.0:
            level = min(level, self.initial)
            self.k = (math.log(self.initial / level) / self.coefficient) ** (1.0 / self.exponent)


class EnergyState:
    """The current state of the chain and the best state seen (points and (violation, cost))."""

    def __init__(self, x: np.ndarray, state: State):
        self.current_x, self.current = x, state
        self.best_x, self.best = x.copy(), state

    def offer(self, x: np.ndarray, state: State) -> None:
        """Keep (x, state) as the best if it beats it."""
        if is_better(state, self.best):
            self.best_x, self.best = x, state

    def move_to(self, x: np.ndarray, state: State) -> None:
        self.current_x, self.current = x, state

    @property
    def feasible(self) -> bool:
        """Both the current and the best states are feasible."""
        return self.best[0] == 0.0 and self.current[0] == 0.0


# --- the annealing loop -------------------------------------------------------------------------


class StrategyChain:
    """Ingber's annealing loop on a budget of ``budget`` calls: generate a state, accept it
    (feasibility first, Metropolis between feasible states), and every
    ``acceptance_frequency_modulus`` accepted or ``generated_frequency_modulus`` generated states
    re-anneal from finite-difference sensitivities at the best point, or stop when the cost has
    repeated ``maximum_cost_repeat`` times (scipy's StrategyChain)."""

    def __init__(self, objective: ObjectiveFunWrapper, visiting: VisitingDistribution,
                 cost_temperature: CostTemperature, rng: np.random.Generator, budget: int, *,
                 f_target: float | None, reanneal_parameters: bool, reanneal_cost: bool,
                 acceptance_frequency_modulus: int, generated_frequency_modulus: int,
                 delta_x: float, maximum_cost_repeat: int, cost_precision: float):
        self.objective, self.visiting, self.cost_temperature = objective, visiting, cost_temperature
        self.rng, self.budget, self.f_target = rng, budget, f_target
        self.reanneal_parameters, self.reanneal_cost = reanneal_parameters, reanneal_cost
        self.acceptance_frequency_modulus = acceptance_frequency_modulus
        self.generated_frequency_modulus = generated_frequency_modulus
        self.delta_x, self.maximum_cost_repeat = delta_x, maximum_cost_repeat
        self.cost_precision = cost_precision
        self.n_generated = self.n_accepted = self.n_reanneal = 0
        self.status, self.message = 0, "maximum number of evaluations reached"
        self._cost_repeat = 0
        self._tangents_at: np.ndarray | None = None  # best point of the last sensitivities
        self._sensitivities: np.ndarray | None = None

    def _room(self) -> bool:
        return self.objective.calls < self.budget

    def reached_target(self, energy: EnergyState) -> bool:
        return self.f_target is not None and energy.best[0] == 0.0 and energy.best[1] <= self.f_target

    def start(self, x_start: np.ndarray, number_cost_samples: int) -> EnergyState:
        """The first state and the initial cost temperature from sampled states."""
        energy = EnergyState(x_start.copy(), self.objective.evaluate(x_start))
        costs = [energy.current[1]] if energy.current[0] == 0.0 else []
        for _ in range(abs(int(number_cost_samples))):
            if not self._room() or self.reached_target(energy):
                break
            x_sample = self.visiting.visit(energy.current_x, self.visiting.temperatures())
            sample = self.objective.evaluate(x_sample)
            if sample[0] == 0.0:
                costs.append(sample[1])
            energy.offer(x_sample, sample)
        self.cost_temperature.initialise(np.asarray([v for v in costs if math.isfinite(v)]))
        return energy

    def _accepts(self, energy: EnergyState, candidate: State, u: float) -> bool:
        current = energy.current
        if candidate[0] == 0.0 and current[0] == 0.0:
            if self.cost_temperature.initial is None:
                self.cost_temperature.initialise(np.asarray([candidate[1]]))
            return self.cost_temperature.accepts(candidate[1] - current[1], u)
        if current[0] > 0.0:
            return candidate[0] <= current[0]
        return False  # a feasible state never moves to an infeasible one

    def run(self, energy: EnergyState) -> None:
        """Anneal until the budget is spent, f_target is reached or the cost repeats."""
        visiting = self.visiting
        while self._room() and not self.reached_target(energy):
            candidate_x = visiting.visit(energy.current_x, visiting.temperatures())
            visiting.k += 1.0
            self.n_generated += 1
            candidate = self.objective.evaluate(candidate_x)
            accepted = self._accepts(energy, candidate, self.rng.random())
            if accepted:
                energy.move_to(candidate_x, candidate)
                self.n_accepted += 1
                self.cost_temperature.k += 1.0
            energy.offer(candidate_x, candidate)
            if self.reached_target(energy):
                self.status, self.message = 0, "f_target reached"
                return
            tick = (accepted and self.n_accepted % self.acceptance_frequency_modulus == 0) or (
                self.n_generated % self.generated_frequency_modulus == 0)
            if tick and energy.feasible and self._reanneal(energy):
                return

    def _reanneal(self, energy: EnergyState) -> bool:
        """One re-annealing check; True when the cost has repeated enough to stop."""
        if self.cost_temperature.initial is None:
            self.cost_temperature.initialise(np.asarray([energy.current[1]]))
        if self.maximum_cost_repeat > 0:
            if abs(energy.current[1] - energy.best[1]) < self.cost_precision:
                self._cost_repeat += 1
                if self._cost_repeat >= self.maximum_cost_repeat:
                    self.status, self.message = 0, "cost repeated maximum_cost_repeat times"
                    return True
            else:
                self._cost_repeat = 0
        self.n_reanneal += 1
        if self.reanneal_parameters:
            if self._tangents_at is None or not np.array_equal(self._tangents_at, energy.best_x):
                point = energy.best_x.copy()
                self._sensitivities = self._sensitivities_at(energy, point, energy.best[1])
                self._tangents_at = point if self._sensitivities is not None else None
            if self._sensitivities is not None:
                self.visiting.reanneal(self._sensitivities)
        if self.reanneal_cost and self.cost_temperature.initial is not None:
            current, best = energy.current[1], energy.best[1]
            self.cost_temperature.reanneal(max(abs(current), abs(best), abs(current - best)))
        return False

    def _sensitivities_at(self, energy: EnergyState, x: np.ndarray, cost: float) -> np.ndarray | None:
        """Range-scaled forward-difference sensitivities |df/dx_i| (B_i - A_i) at x (a backward
        step where the forward one leaves the box); None when the budget runs out."""
        visiting = self.visiting
        result = np.zeros(x.size)
        for i in range(x.size):
            h = self.delta_x * visiting.span[i]
            for direction in (1.0, -1.0):
                if not self._room():
                    return None
                x_step = x.copy()
                x_step[i] = x[i] + direction * h
                if not visiting.lower[i] <= x_step[i] <= visiting.upper[i]:
                    continue
                probe = self.objective.evaluate(x_step)
                energy.offer(x_step, probe)
                if probe[0] == 0.0 and math.isfinite(probe[1]) and math.isfinite(cost):
                    result[i] = abs(probe[1] - cost) / h * visiting.span[i]
                    break
        return result


# --- the polish -----------------------------------------------------------------------------------


class LocalSearchWrapper:
    """The local search from the best point within what is left of the budget (scipy's
    LocalSearchWrapper): L-BFGS-B without constraints, SLSQP with them."""

    def __init__(self, objective: ObjectiveFunWrapper, lower: np.ndarray, upper: np.ndarray,
                 budget: int):
        self.objective, self.lower, self.upper, self.budget = objective, lower, upper, budget

    def _left(self) -> int:
        return self.budget - self.objective.calls

    def local_search(self, x_start: np.ndarray) -> tuple[np.ndarray | None, State | None]:
        """(x, (violation, cost)) of the polished point, or (None, None) if there was no room."""
        wrapper, lower, upper = self.objective, self.lower, self.upper
        if self._left() < 2:
            return None, None
        seen: dict[bytes, tuple[np.ndarray, float]] = {}

        def objective(x):
            if self._left() <= 1:
                raise _BudgetExhausted
            x = np.clip(x, lower, upper)
            wrapper.nfev += 1
            value = float(wrapper.fun(x, *wrapper.args))
            value = value if math.isfinite(value) else 1e300
            if not wrapper.constraints:
                key = x.tobytes()
                if key not in seen or value < seen[key][1]:
                    seen[key] = (x.copy(), value)
            return value

        def negated_constraints(x):
            if self._left() <= 1:
                raise _BudgetExhausted
            x = np.clip(x, lower, upper)
            wrapper.ncev += 1
            wrapper.ncev_only += 1
            values = np.concatenate([np.asarray(g(x), dtype=float).reshape(-1) for g in wrapper.constraints])
            # The margin keeps SLSQP's answer strictly feasible despite its round-off.
            return -np.nan_to_num(values, nan=1e300, posinf=1e300, neginf=-1e300) - _POLISH_MARGIN

        box = Bounds(lower, upper)
        result_x = None
        try:
            if wrapper.constraints:
                res = minimize(objective, x_start, method="SLSQP", bounds=box,
                               constraints=[{"type": "ineq", "fun": negated_constraints}],
                               options={"maxiter": 200, "ftol": 1e-14})
            else:
                res = minimize(objective, x_start, method="L-BFGS-B", bounds=box,
                               options={"maxfun": max(self._left() - 1, 1)})
            result_x = np.clip(res.x, lower, upper)
        except _BudgetExhausted:
            pass
        if not wrapper.constraints:
            if not seen:
                return None, None
            x_best, value = min(seen.values(), key=lambda item: item[1])
            return x_best, (0.0, value if value < 1e300 else math.inf)
        if result_x is None or self._left() < 2:
            return None, None
        return result_x, wrapper.evaluate(result_x)


# --- the solver -----------------------------------------------------------------------------------


def _as_constraints(constraints) -> list[Callable]:
    if constraints is None:
        return []
    if callable(constraints):
        return [constraints]
    constraints = list(constraints)
    for j, g in enumerate(constraints):
        if not callable(g):
            raise TypeError(f"constraints[{j}]: expected a callable g(x) (g(x) <= 0 feasible)")
    return constraints


def _check_options(max_evals, temperature_ratio_scale, temperature_anneal_scale,
                   initial_parameter_temperature, cost_parameter_scale_ratio,
                   acceptance_frequency_modulus, generated_frequency_modulus, delta_x) -> None:
    if int(max_evals) != max_evals or max_evals < 2:
        raise ValueError(f"max_evals: must be an integer >= 2, got {max_evals}")
    if not 0.0 < temperature_ratio_scale < 1.0:
        raise ValueError(f"temperature_ratio_scale: must be in (0, 1), got {temperature_ratio_scale}")
    if not temperature_anneal_scale > 1.0:
        raise ValueError(f"temperature_anneal_scale: must be > 1, got {temperature_anneal_scale}")
    if not initial_parameter_temperature > 0.0:
        raise ValueError("initial_parameter_temperature: must be > 0")
    if not cost_parameter_scale_ratio > 0.0:
        raise ValueError("cost_parameter_scale_ratio: must be > 0")
    if acceptance_frequency_modulus < 1 or generated_frequency_modulus < 1:
        raise ValueError("acceptance_frequency_modulus and generated_frequency_modulus: must be >= 1")
    if not 0.0 < delta_x < 0.5:
        raise ValueError(f"delta_x: must be in (0, 0.5), got {delta_x}")


def _start_point(x0, lower: np.ndarray, upper: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    if x0 is None:
        return lower + rng.random(lower.size) * (upper - lower)
    x_start = np.asarray(x0, dtype=float).reshape(-1)
    if x_start.size != lower.size:
        raise ValueError(f"x0: expected {lower.size} values, got {x_start.size}")
    if np.any(x_start < lower) or np.any(x_start > upper) or not np.all(np.isfinite(x_start)):
        raise ValueError("x0: must lie inside the bounds")
    return x_start


def asa_minimize(
    fun: Callable[..., float],
    bounds,
    x0: Sequence[float] | None = None,
    *,
    max_evals: int = 10000,
    seed=None,
    constraints: Callable | Sequence[Callable] | None = None,
    args: tuple = (),
    temperature_ratio_scale: float = 1e-5,
    temperature_anneal_scale: float = 100.0,
    cost_parameter_scale_ratio: float = 1.0,
    initial_parameter_temperature: float = 1.0,
    number_cost_samples: int = 5,
    quench_parameter_scale: float = 1.0,
    quench_cost_scale: float = 1.0,
    reanneal_parameters: bool = True,
    reanneal_cost: bool = True,
    acceptance_frequency_modulus: int = 100,
    generated_frequency_modulus: int = 10000,
    delta_x: float = 1e-3,
    maximum_cost_repeat: int = 5,
    cost_precision: float = 1e-18,
    f_target: float | None = None,
    polish: bool = True,
    polish_evals: int | None = None,
) -> OptimizeResult:
    """Minimise ``fun`` over a box with Ingber's adaptive simulated annealing.

    Parameters
    ----------
    fun : callable
        ``fun(x, *args) -> float``, with ``x`` a 1-D array of shape ``(D,)``.
    bounds : sequence of (low, high) pairs or scipy.optimize.Bounds
        Finite bounds, low < high, for each parameter. ``fun`` is never called outside them.
    x0 : array_like, optional
        Starting point (inside the bounds); drawn uniformly from the box when omitted.
    max_evals : int
        Budget of calls: each state tried counts once (its constraints and, when feasible,
        ``fun``), so do the cost samples, the finite differences of re-annealing and, in the
        polish, every call of ``fun`` or of the constraints.
    seed : int, numpy.random.Generator or SeedSequence, optional
        Same seed, same result.
    constraints : callable or sequence of callables, optional
        ``g(x) -> float or 1-D array``, feasible when every value is <= 0. Handled by the
        feasibility-first rule (see the module docstring), not by a penalty.
    temperature_ratio_scale, temperature_anneal_scale, cost_parameter_scale_ratio,
    initial_parameter_temperature, number_cost_samples, quench_parameter_scale,
    quench_cost_scale, acceptance_frequency_modulus, generated_frequency_modulus, delta_x,
    maximum_cost_repeat, cost_precision
        Ingber's ASA options of the same names (defaults as in ASA). ``delta_x`` is a
        fraction of each parameter's range. ``maximum_cost_repeat = 0`` disables the
        cost-repeat stop (stop when the current and best costs agree within
        ``cost_precision`` at that many successive re-annealing checks).
    reanneal_parameters, reanneal_cost : bool
        Ingber's ``Reanneal_Parameters`` and ``Reanneal_Cost`` (1).
    f_target : float, optional
        Stop as soon as a feasible point with ``fun <= f_target`` is found.
    polish : bool
        Finish with a local search from the best point: L-BFGS-B without constraints,
        SLSQP with them, kept only if it improves on the annealing result by the
        feasibility-first rule. Its calls count in ``max_evals``/``nfev``. ``False`` turns it off.
    polish_evals : int, optional
        Calls reserved for the polish; default ``min(max_evals // 5, 50 (D + 1))``.

    Returns
    -------
    scipy.optimize.OptimizeResult
        ``x``, ``fun``, ``nfev`` (calls of ``fun``), ``ncev`` (calls of the constraints),
        ``nit`` (generated states), ``naccepted``, ``nreanneal``, ``maxcv`` (total constraint
        violation at ``x``), ``polished``, ``success``, ``status`` and ``message``.

    Raises
    ------
    ValueError, TypeError
        A bad bound, starting point, option or constraint (a programming error).
    """
    pairs = check_bounds(bounds)
    lower, upper = pairs[:, 0].copy(), pairs[:, 1].copy()
    n_dim = lower.size
    constraint_funs = _as_constraints(constraints)
    _check_options(max_evals, temperature_ratio_scale, temperature_anneal_scale,
                   initial_parameter_temperature, cost_parameter_scale_ratio,
                   acceptance_frequency_modulus, generated_frequency_modulus, delta_x)
    max_evals = int(max_evals)
    rng = np.random.default_rng(seed)
    x_start = _start_point(x0, lower, upper, rng)

    if polish:
        reserve = min(max_evals // 5, 50 * (n_dim + 1)) if polish_evals is None else int(polish_evals)
        reserve = max(0, min(reserve, max_evals - 2))
    else:
        reserve = 0
    # One call is kept back to evaluate fun at the end if no feasible point was found.
    kept_back = 1 if constraint_funs else 0

    # Schedules (docs/method.md section 7): c = m exp(-n / D), m = -ln(ratio), n = ln(anneal).
    coefficient = -math.log(temperature_ratio_scale) * math.exp(-math.log(temperature_anneal_scale) / n_dim)
    objective = ObjectiveFunWrapper(fun, args, constraint_funs)
    visiting = VisitingDistribution(lower, upper, rng, coefficient, quench_parameter_scale / n_dim,
                                    initial_parameter_temperature)
    cost_temperature = CostTemperature(coefficient * cost_parameter_scale_ratio,
                                       quench_cost_scale / n_dim, number_cost_samples)
    chain = StrategyChain(
        objective, visiting, cost_temperature, rng, max_evals - reserve - kept_back,
        f_target=f_target, reanneal_parameters=reanneal_parameters, reanneal_cost=reanneal_cost,
        acceptance_frequency_modulus=acceptance_frequency_modulus,
        generated_frequency_modulus=generated_frequency_modulus, delta_x=delta_x,
        maximum_cost_repeat=maximum_cost_repeat, cost_precision=cost_precision)
    energy = chain.start(x_start, number_cost_samples)
    chain.run(energy)

    polished = False
    if polish and reserve > 0:
        search = LocalSearchWrapper(objective, lower, upper, max_evals - kept_back)
        polished_x, polished_state = search.local_search(energy.best_x)
        if polished_state is not None and is_better(polished_state, energy.best):
            energy.best_x, energy.best = polished_x, polished_state
            polished = True

    best_x, best = energy.best_x, energy.best
    best_cost, status, message = best[1], chain.status, chain.message
    if best[0] > 0.0:
        # fun was never called at an infeasible point; report its value at the least-violating one.
        best_cost = objective.cost(best_x)
        status, message = 2, "no feasible point found"
    return OptimizeResult(
        x=best_x, fun=best_cost, nfev=objective.nfev, ncev=objective.ncev, nit=chain.n_generated,
        naccepted=chain.n_accepted, nreanneal=chain.n_reanneal, maxcv=best[0], polished=polished,
        success=best[0] == 0.0, status=status, message=message,
    )
