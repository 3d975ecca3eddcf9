"""Benchmark: ASA (rlv_mujoco.optim.asa) against scipy.optimize.dual_annealing at equal evaluations.

Rastrigin, Ackley and Rosenbrock in 5 and 10 dimensions, 10 seeds each. For every run
dual_annealing gets ``maxfun = budget`` (a soft limit: its local searches may overrun it) and
ASA gets exactly the evaluations dual_annealing actually used, so ASA never gets more. The
final error is ``f(x) - f*`` (f* = 0 for all three). ASA is run with its default polish
(L-BFGS-B, counted) and without it, to show what the annealing alone does.

    python benchmarks/asa_bench.py [--seeds 10] [--budgets-per-dim 200 2000]

Writes a markdown section to benchmarks/results/asa.md; ``run()`` returns the same markdown
(benchmarks/optimizers.py calls it).
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.optimize import dual_annealing  # noqa: E402

from rlv_mujoco.optim.asa import asa_minimize  # noqa: E402


def rastrigin(x):
    return 10.0 * x.size + float(np.sum(x**2 - 10.0 * np.cos(2.0 * np.pi * x)))


def ackley(x):
    d = x.size
    return float(-20.0 * np.exp(-0.2 * np.sqrt(np.sum(x**2) / d))
                 - np.exp(np.sum(np.cos(2.0 * np.pi * x)) / d) + 20.0 + np.e)


def rosenbrock(x):
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


# name -> (function, per-dimension bounds); f* = 0 for all
PROBLEMS = {
    "Rastrigin": (rastrigin, (-5.12, 5.12)),
    "Ackley": (ackley, (-32.768, 32.768)),
    "Rosenbrock": (rosenbrock, (-5.0, 10.0)),
}


def _counted(function):
    calls = [0]

    def wrapped(x):
        calls[0] += 1
        return function(np.asarray(x, dtype=float))

    return wrapped, calls


def _shell(*command):
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    return subprocess.run(command, capture_output=True, text=True, env=env).stdout.strip()


def run(n_seeds: int = 10, budgets_per_dim=(200, 2000), dimensions=(5, 10)) -> str:
    """Run the comparison and return it as a markdown section."""
    rows = []
    wins = {"asa": 0, "dual_annealing": 0, "tie": 0}
    cells = [(name, n_dim, budget_per_dim) for budget_per_dim in budgets_per_dim
             for name in PROBLEMS for n_dim in dimensions]
    for name, n_dim, budget_per_dim in cells:
        function, (low, high) = PROBLEMS[name]
        bounds = [(low, high)] * n_dim
        budget = budget_per_dim * n_dim
        errors = {"dual_annealing": [], "asa": [], "asa_no_polish": []}
        evals = {"dual_annealing": [], "asa": [], "asa_no_polish": []}
        times = {"dual_annealing": [], "asa": [], "asa_no_polish": []}
        for seed in range(n_seeds):
            wrapped, calls = _counted(function)
            start = time.perf_counter()
            result = dual_annealing(wrapped, bounds, maxfun=budget, seed=seed)
            times["dual_annealing"].append(time.perf_counter() - start)
            used = calls[0]
            errors["dual_annealing"].append(function(result.x))
            evals["dual_annealing"].append(used)
            for label, polish in (("asa", True), ("asa_no_polish", False)):
                wrapped, calls = _counted(function)
                start = time.perf_counter()
                result = asa_minimize(wrapped, bounds, max_evals=used, seed=seed, polish=polish,
                                      maximum_cost_repeat=0)
                times[label].append(time.perf_counter() - start)
                errors[label].append(function(result.x))
                evals[label].append(calls[0])
        median = {k: float(np.median(v)) for k, v in errors.items()}
        for a, b in zip(errors["asa"], errors["dual_annealing"]):
            close = abs(a - b) <= 1e-8 * max(1.0, abs(b))
            wins["tie" if close else ("asa" if a < b else "dual_annealing")] += 1
        rows.append((name, n_dim, budget_per_dim, int(np.median(evals["dual_annealing"])),
                     int(np.median(evals["asa"])), median["dual_annealing"], median["asa"],
                     median["asa_no_polish"],
                     float(np.median(times["dual_annealing"])), float(np.median(times["asa"]))))

    lines = [
        "## ASA vs scipy dual_annealing (benchmarks/asa_bench.py)",
        "",
        f"Machine: `{_shell('uname', '-m')}`, `nproc` = {_shell('nproc')}, "
        f"Python {platform.python_version()}; date: {_shell('date')}.",
        f"{n_seeds} seeds per cell; dual_annealing with `maxfun = budget x D` (soft), ASA "
        "with `max_evals` = the evaluations dual_annealing actually used; both with their default "
        "local polish (counted), ASA also without. Median final error f(x) - f* (f* = 0), median "
        "evaluations, median wall time per run (s).",
        "",
        "| problem | D | budget / D | evals DA | evals ASA | error DA | error ASA "
        "| error ASA (no polish) | time DA | time ASA |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, n_dim, per_dim, e_da, e_asa, m_da, m_asa, m_np, t_da, t_asa in rows:
        lines.append(f"| {name} | {n_dim} | {per_dim} | {e_da} | {e_asa} | {m_da:.3g} | {m_asa:.3g} "
                     f"| {m_np:.3g} | {t_da:.3f} | {t_asa:.3f} |")
    lines += [
        "",
        f"Per-run comparison (ASA with polish vs dual_annealing, same seed and budget): ASA better "
        f"in {wins['asa']}, dual_annealing better in {wins['dual_annealing']}, tie (within 1e-8) "
        f"in {wins['tie']} of {sum(wins.values())} runs.",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--budgets-per-dim", type=int, nargs="+", default=[200, 2000])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "asa.md")
    options = parser.parse_args()
    markdown = run(n_seeds=options.seeds, budgets_per_dim=options.budgets_per_dim)
    options.out.parent.mkdir(parents=True, exist_ok=True)
    options.out.write_text(markdown + "\n")
    print(markdown)


if __name__ == "__main__":
    main()
