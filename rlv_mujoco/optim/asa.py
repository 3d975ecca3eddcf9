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
single visiting temperature): ASA has per-parameter temperatures and re-annealing.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import Bounds, OptimizeResult, minimize

from rlv_mujoco.errors import RlvError

__all__ = ["asa_minimize"]

# Floor on temperatures so that 1/T stays finite in the generating distribution.
_TEMPERATURE_FLOOR = 1e-300
# SLSQP may end a hair outside an active constraint; the polish asks for g(x) <= -margin.
_POLISH_MARGIN = 1e-10


class _BudgetExhausted(Exception):
    """Raised inside the polish when the evaluation budget runs out."""


def _as_bounds(bounds) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(bounds, Bounds):
        lower, upper = np.asarray(bounds.lb, float), np.asarray(bounds.ub, float)
    else:
        try:
            pairs = np.asarray(bounds, dtype=float)
        except (TypeError, ValueError) as exc:
            raise RlvError(f"bounds: expected a sequence of (low, high) pairs ({exc})") from None
        if pairs.ndim != 2 or pairs.shape[1] != 2 or pairs.shape[0] == 0:
            raise RlvError(f"bounds: expected a sequence of (low, high) pairs, got shape {pairs.shape}")
        lower, upper = pairs[:, 0].copy(), pairs[:, 1].copy()
    if lower.ndim != 1 or lower.shape != upper.shape or lower.size == 0:
        raise RlvError("bounds: lower and upper must be 1-D arrays of the same non-zero length")
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
        raise RlvError("bounds: every bound must be finite")
    bad = np.flatnonzero(~(upper > lower))
    if bad.size:
        i = int(bad[0])
        raise RlvError(f"bounds[{i}]: low {lower[i]} must be below high {upper[i]}")
    return lower, upper


def _as_constraints(constraints) -> list[Callable]:
    if constraints is None:
        return []
    if callable(constraints):
        return [constraints]
    constraints = list(constraints)
    for j, g in enumerate(constraints):
        if not callable(g):
            raise RlvError(f"constraints[{j}]: expected a callable g(x) (g(x) <= 0 feasible)")
    return constraints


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
    """
    lower, upper = _as_bounds(bounds)
    span = upper - lower
    n_dim = lower.size
    constraint_funs = _as_constraints(constraints)
    if int(max_evals) != max_evals or max_evals < 2:
        raise RlvError(f"max_evals: must be an integer >= 2, got {max_evals}")
    max_evals = int(max_evals)
    if not 0.0 < temperature_ratio_scale < 1.0:
        raise RlvError(f"temperature_ratio_scale: must be in (0, 1), got {temperature_ratio_scale}")
    if not temperature_anneal_scale > 1.0:
        raise RlvError(f"temperature_anneal_scale: must be > 1, got {temperature_anneal_scale}")
    if not initial_parameter_temperature > 0.0:
        raise RlvError("initial_parameter_temperature: must be > 0")
    if not cost_parameter_scale_ratio > 0.0:
        raise RlvError("cost_parameter_scale_ratio: must be > 0")
    if acceptance_frequency_modulus < 1 or generated_frequency_modulus < 1:
        raise RlvError("acceptance_frequency_modulus and generated_frequency_modulus: must be >= 1")
    if not 0.0 < delta_x < 0.5:
        raise RlvError(f"delta_x: must be in (0, 0.5), got {delta_x}")
    rng = np.random.default_rng(seed)

    if x0 is None:
        x_start = lower + rng.random(n_dim) * span
    else:
        x_start = np.asarray(x0, dtype=float).reshape(-1)
        if x_start.size != n_dim:
            raise RlvError(f"x0: expected {n_dim} values, got {x_start.size}")
        if np.any(x_start < lower) or np.any(x_start > upper) or not np.all(np.isfinite(x_start)):
            raise RlvError("x0: must lie inside the bounds")

    if polish:
        reserve = min(max_evals // 5, 50 * (n_dim + 1)) if polish_evals is None else int(polish_evals)
        reserve = max(0, min(reserve, max_evals - 2))
    else:
        reserve = 0
    # One call is kept back to evaluate fun at the end if no feasible point was found.
    anneal_budget = max_evals - reserve - (1 if constraint_funs else 0)

    counts = {"nfev": 0, "ncev": 0}

    def calls() -> int:
        return counts["nfev"] + counts["ncev_only"]

    counts["ncev_only"] = 0  # constraint calls at points where fun was not called

    def violation_at(x: np.ndarray) -> float:
        counts["ncev"] += 1
        total = 0.0
        for g in constraint_funs:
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

    def cost_at(x: np.ndarray) -> float:
        counts["nfev"] += 1
        value = float(fun(x, *args))
        return value if math.isfinite(value) else math.inf

    def evaluate(x: np.ndarray) -> tuple[float, float]:
        """(violation, cost) of a state; cost is nan where infeasible (fun not called)."""
        violation = violation_at(x) if constraint_funs else 0.0
        if violation > 0.0:
            counts["ncev_only"] += 1
            return violation, math.nan
        return 0.0, cost_at(x)

    def is_better(a: tuple[float, float], b: tuple[float, float]) -> bool:
        if a[0] != b[0]:
            return a[0] < b[0]
        return a[0] == 0.0 and a[1] < b[1]

    # Schedules (docs/method.md section 7).
    m = -math.log(temperature_ratio_scale)
    n = math.log(temperature_anneal_scale)
    c_param = m * math.exp(-n / n_dim)
    c_cost = c_param * cost_parameter_scale_ratio
    param_exponent = quench_parameter_scale / n_dim
    cost_exponent = quench_cost_scale / n_dim
    initial_temperature = np.full(n_dim, float(initial_parameter_temperature))
    k_param = np.zeros(n_dim)  # Ingber's index_parameter_generations
    k_cost = 0.0  # Ingber's index_cost_acceptances

    def parameter_temperatures() -> np.ndarray:
        t = initial_temperature * np.exp(-c_param * k_param**param_exponent)
        return np.maximum(t, _TEMPERATURE_FLOOR)

    def generate(x: np.ndarray, temperature: np.ndarray) -> np.ndarray:
        log_base = np.log1p(1.0 / temperature)
        u = rng.random(n_dim)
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

    current_x = x_start.copy()
    current = evaluate(current_x)
    best_x, best = current_x.copy(), current
    status, message = 0, "maximum number of evaluations reached"
    stop = False

    def reached_target() -> bool:
        return f_target is not None and best[0] == 0.0 and best[1] <= f_target

    # Initial cost temperature from sampled states (Ingber's Number_Cost_Samples).
    sample_costs = [current[1]] if current[0] == 0.0 else []
    for _ in range(abs(int(number_cost_samples))):
        if calls() >= anneal_budget or reached_target():
            break
        x_sample = generate(current_x, parameter_temperatures())
        sample = evaluate(x_sample)
        if sample[0] == 0.0:
            sample_costs.append(sample[1])
        if is_better(sample, best):
            best_x, best = x_sample, sample
    finite_costs = np.asarray([v for v in sample_costs if math.isfinite(v)])
    initial_cost_temperature = None

    def set_initial_cost_temperature(costs: np.ndarray) -> float | None:
        if costs.size == 0:
            return None
        if number_cost_samples < -1 and costs.size > 1:
            value = float(np.std(costs))
        else:
            value = float(np.mean(np.abs(costs)))
        return value if value > 0.0 else 1.0

    initial_cost_temperature = set_initial_cost_temperature(finite_costs)

    n_generated = n_accepted = n_reanneal = cost_repeat = 0
    tangents_at = None  # best point at which sensitivities were last computed
    sensitivities = None

    def sensitivities_at(x: np.ndarray, cost: float) -> np.ndarray | None:
        """Range-scaled forward-difference sensitivities |df/dx_i| (B_i - A_i) at x."""
        nonlocal best_x, best
        result = np.zeros(n_dim)
        for i in range(n_dim):
            h = delta_x * span[i]
            for direction in (1.0, -1.0):
                if calls() >= anneal_budget:
                    return None
                x_step = x.copy()
                x_step[i] = x[i] + direction * h
                if not lower[i] <= x_step[i] <= upper[i]:
                    continue
                probe = evaluate(x_step)
                if is_better(probe, best):
                    best_x, best = x_step, probe
                if probe[0] == 0.0 and math.isfinite(probe[1]) and math.isfinite(cost):
                    result[i] = abs(probe[1] - cost) / h * span[i]
                    break
        return result

    while not stop and calls() < anneal_budget and not reached_target():
        temperature = parameter_temperatures()
        candidate_x = generate(current_x, temperature)
        k_param += 1.0
        n_generated += 1
        candidate = evaluate(candidate_x)
        u = rng.random()
        if candidate[0] == 0.0 and current[0] == 0.0:
            if initial_cost_temperature is None:
                initial_cost_temperature = set_initial_cost_temperature(np.asarray([candidate[1]]))
            cost_temperature = initial_cost_temperature * math.exp(-c_cost * k_cost**cost_exponent)
            delta = candidate[1] - current[1]
            if delta <= 0.0:
                accepted = True
            elif math.isinf(delta) or cost_temperature <= 0.0:
                accepted = False
            else:
                accepted = math.exp(-delta / cost_temperature) > u
        elif current[0] > 0.0:
            accepted = candidate[0] <= current[0]
        else:
            accepted = False
        if accepted:
            current_x, current = candidate_x, candidate
            n_accepted += 1
            k_cost += 1.0
        if is_better(candidate, best):
            best_x, best = candidate_x, candidate
        if reached_target():
            status, message = 0, "f_target reached"
            break

        tick = (accepted and n_accepted % acceptance_frequency_modulus == 0) or (
            n_generated % generated_frequency_modulus == 0
        )
        if not tick or best[0] > 0.0 or current[0] > 0.0:
            continue
        if initial_cost_temperature is None:
            initial_cost_temperature = set_initial_cost_temperature(np.asarray([current[1]]))
        if maximum_cost_repeat > 0:
            if abs(current[1] - best[1]) < cost_precision:
                cost_repeat += 1
                if cost_repeat >= maximum_cost_repeat:
                    status, message = 0, "cost repeated maximum_cost_repeat times"
                    stop = True
                    break
            else:
                cost_repeat = 0
        n_reanneal += 1
        if reanneal_parameters:
            if tangents_at is None or not np.array_equal(tangents_at, best_x):
                point, point_cost = best_x.copy(), best[1]
                sensitivities = sensitivities_at(point, point_cost)
                tangents_at = point if sensitivities is not None else None
            if sensitivities is not None:
                s_max = float(np.max(sensitivities))
                usable = sensitivities > 1e-300 * max(s_max, 1e-300)
                if s_max > 0.0 and np.any(usable):
                    current_temperature = parameter_temperatures()
                    new_temperature = current_temperature[usable] * s_max / sensitivities[usable]
                    ratio = initial_temperature[usable] / new_temperature
                    k_new = np.where(
                        ratio > 1.0,
                        (np.log(np.maximum(ratio, 1.0)) / c_param) ** (1.0 / param_exponent),
                        1.0,
                    )
                    k_param[usable] = k_new
        if reanneal_cost and initial_cost_temperature is not None:
            level = max(abs(current[1]), abs(best[1]), abs(current[1] - best[1]))
            if math.isfinite(level) and level > 0.0:
                level = min(level, initial_cost_temperature)
                k_cost = (math.log(initial_cost_temperature / level) / c_cost) ** (1.0 / cost_exponent)

    polished = False
    if polish and reserve > 0:
        polished_x, polished_state = _polish(
            fun, args, constraint_funs, best_x, lower, upper, counts,
            max_evals - (1 if constraint_funs else 0),
            evaluate,
        )
        if polished_state is not None and is_better(polished_state, best):
            best_x, best = polished_x, polished_state
            polished = True

    best_cost = best[1]
    if best[0] > 0.0:
        # fun was never called at an infeasible point; report its value at the least-violating one.
        best_cost = cost_at(best_x)
        status, message = 2, "no feasible point found"

    return OptimizeResult(
        x=best_x,
        fun=best_cost,
        nfev=counts["nfev"],
        ncev=counts["ncev"],
        nit=n_generated,
        naccepted=n_accepted,
        nreanneal=n_reanneal,
        maxcv=best[0],
        polished=polished,
        success=best[0] == 0.0,
        status=status,
        message=message,
    )


def _polish(fun, args, constraint_funs, x_start, lower, upper, counts, budget, evaluate):
    """Local search from x_start within the remaining budget; returns (x, (violation, cost))."""

    def budget_left() -> int:
        return budget - (counts["nfev"] + counts["ncev_only"])

    if budget_left() < 2:
        return None, None
    seen = {}

    def objective(x):
        if budget_left() <= 1:
            raise _BudgetExhausted
        x = np.clip(x, lower, upper)
        counts["nfev"] += 1
        value = float(fun(x, *args))
        value = value if math.isfinite(value) else 1e300
        if not constraint_funs:
            key = x.tobytes()
            if key not in seen or value < seen[key][1]:
                seen[key] = (x.copy(), value)
        return value

    def negated_constraints(x):
        if budget_left() <= 1:
            raise _BudgetExhausted
        x = np.clip(x, lower, upper)
        counts["ncev"] += 1
        counts["ncev_only"] += 1
        values = np.concatenate([np.asarray(g(x), dtype=float).reshape(-1) for g in constraint_funs])
        # The margin keeps SLSQP's answer strictly feasible despite its round-off.
        return -np.nan_to_num(values, nan=1e300, posinf=1e300, neginf=-1e300) - _POLISH_MARGIN

    box = Bounds(lower, upper)
    result_x = None
    try:
        if constraint_funs:
            res = minimize(objective, x_start, method="SLSQP", bounds=box,
                           constraints=[{"type": "ineq", "fun": negated_constraints}],
                           options={"maxiter": 200, "ftol": 1e-14})
        else:
            res = minimize(objective, x_start, method="L-BFGS-B", bounds=box,
                           options={"maxfun": max(budget_left() - 1, 1)})
        result_x = np.clip(res.x, lower, upper)
    except _BudgetExhausted:
        pass
    if not constraint_funs:
        if not seen:
            return None, None
        x_best, value = min(seen.values(), key=lambda item: item[1])
        return x_best, (0.0, value if value < 1e300 else math.inf)
    if result_x is None or budget_left() < 2:
        return None, None
    return result_x, evaluate(result_x)
