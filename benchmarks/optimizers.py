"""Benchmark: AMGA (rlv_mujoco.optim.amga) against pymoo's NSGA-II at equal evaluations.

ZDT1, ZDT2, ZDT3 (30 variables), DTLZ2 (3 objectives, 12 variables), the constrained BNH, and
WFG6 and WFG9 (24 variables, 4 position-related; both non-separable, WFG9 also deceptive and
multimodal: the ZDT and DTLZ problems are separable, which favours DE with a low crossover
rate), each at 5000 and 10000 evaluations, 10 seeds. NSGA-II runs with pymoo's defaults (population
100, SBX eta 15 prob 0.9, PM eta 20); AMGA with its defaults (archive 100, micro population
4 x n_obj, initial sample 100, DE/rand/1/bin CR 0.1 F 0.5, PM eta 15), and once more with SBX
variation. Both return (at most) 100 solutions, both stop at exactly the same evaluation count.

Indicators (pymoo.indicators) on the returned feasible non-dominated set:
- IGD against a dense analytic front (smaller is better);
- hypervolume of the objectives normalised by the true front's ideal and nadir points, with
  reference point 1.1 in every objective (larger is better; the true front's own value is
  given for scale).
AMGA and NSGA-II are compared per problem and budget with a two-sided Mann-Whitney U test over
the seeds (scipy.stats.mannwhitneyu); a difference is called only when p < 0.05.

If benchmarks/asa_bench.py exists, its ``run()`` (ASA against dual_annealing) is called and its
markdown appended.

    python benchmarks/optimizers.py [--seeds 10] [--budgets 5000 10000]
        [--workers 2] [--skip-asa]

Writes benchmarks/results/amga.md.
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from pymoo.algorithms.moo.nsga2 import NSGA2  # noqa: E402
from pymoo.indicators.hv import HV  # noqa: E402
from pymoo.indicators.igd import IGD  # noqa: E402
from pymoo.optimize import minimize  # noqa: E402
from pymoo.problems import get_problem  # noqa: E402
from pymoo.util.ref_dirs import get_reference_directions  # noqa: E402
from scipy.stats import mannwhitneyu  # noqa: E402

from rlv_mujoco.optim.amga import AMGA  # noqa: E402

BENCHMARKS = Path(__file__).resolve().parent
RESULTS_FILE = BENCHMARKS / "results" / "amga.md"

PROBLEMS = ("zdt1", "zdt2", "zdt3", "dtlz2", "bnh", "wfg6", "wfg9")
ALGORITHMS = ("AMGA (DE)", "AMGA (SBX)", "NSGA-II")
HV_REFERENCE = 1.1


def make_problem(name):
    if name == "dtlz2":
        return get_problem("dtlz2", n_var=12, n_obj=3)
    if name.startswith("wfg"):
        return get_problem(name, n_var=24, n_obj=2, k=4)
    return get_problem(name)


def reference_front(name):
    """A dense sampling of the true Pareto front."""
    if name == "dtlz2":
        # the positive octant of the unit sphere
        directions = get_reference_directions("das-dennis", 3, n_partitions=40)
        return directions / np.linalg.norm(directions, axis=1, keepdims=True)
    if name == "zdt3":
        return make_problem(name).pareto_front(n_points=2000)
    if name.startswith("wfg"):
        # WFG4-9 share a concave front: (f1 / 2)^2 + (f2 / 4)^2 = 1
        angle = np.linspace(0.0, np.pi / 2, 2000)
        return np.column_stack([2 * np.sin(angle), 4 * np.cos(angle)])
    if name == "bnh":
        x1 = np.linspace(0.0, 5.0, 2000)
        x2 = np.minimum(x1, 3.0)
        return np.column_stack([4 * x1**2 + 4 * x2**2, (x1 - 5) ** 2 + (x2 - 5) ** 2])
    return make_problem(name).pareto_front(n_pareto_points=2000)


def make_algorithm(label):
    if label == "AMGA (DE)":
        return AMGA()
    if label == "AMGA (SBX)":
        return AMGA(variation="sbx")
    if label == "NSGA-II":
        return NSGA2(pop_size=100)
    raise ValueError(label)


def run_one(task):
    """One run: (problem, algorithm label, budget, seed) -> indicators and wall time."""
    name, label, budget, seed = task
    problem = make_problem(name)
    front = reference_front(name)
    started = time.perf_counter()
    res = minimize(problem, make_algorithm(label), ("n_eval", budget), seed=seed)
    seconds = time.perf_counter() - started
    ideal, nadir = front.min(axis=0), front.max(axis=0)
    hv = HV(ref_point=np.full(front.shape[1], HV_REFERENCE))
    if res.F is None:
        igd, volume, n_solutions = np.inf, 0.0, 0
    else:
        F = np.atleast_2d(res.F)
        igd = float(IGD(front)(F))
        volume = float(hv((F - ideal) / (nadir - ideal)))
        n_solutions = len(F)
    return {
        "problem": name,
        "algorithm": label,
        "budget": budget,
        "seed": seed,
        "igd": igd,
        "hv": volume,
        "n_solutions": n_solutions,
        "n_eval": int(res.algorithm.evaluator.n_eval),
        "seconds": seconds,
    }


def true_front_hv(name):
    front = reference_front(name)
    ideal, nadir = front.min(axis=0), front.max(axis=0)
    return float(HV(ref_point=np.full(front.shape[1], HV_REFERENCE))((front - ideal) / (nadir - ideal)))


def _shell(*command):
    # nproc honours OMP_NUM_THREADS, which this script sets to 1 for its workers
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS",)}
    return subprocess.run(command, capture_output=True, text=True, check=False, env=env).stdout.strip()


def _compare(amga, nsga):
    """'better', 'worse' or 'same' for AMGA against NSGA-II on one indicator, and the p-value."""
    if np.allclose(amga, nsga):
        return "same", 1.0
    p_value = float(mannwhitneyu(amga, nsga, alternative="two-sided").pvalue)
    if p_value >= 0.05:
        return "same", p_value
    return ("better" if np.median(amga) > np.median(nsga) else "worse"), p_value


def run_comparison(n_seeds=10, budgets=(5000, 10000), workers=2):
    """All runs, in at most ``workers`` processes; returns the list of per-run records."""
    tasks = [
        (name, label, budget, seed)
        for name in PROBLEMS
        for budget in budgets
        for seed in range(1, n_seeds + 1)
        for label in ALGORITHMS
    ]
    if workers <= 1:
        return [run_one(task) for task in tasks]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(run_one, tasks, chunksize=4))


def comparison_markdown(records, n_seeds, budgets, elapsed):
    def values(name, label, budget, key):
        return np.array(
            [
                r[key]
                for r in records
                if r["problem"] == name and r["algorithm"] == label and r["budget"] == budget
            ]
        )

    lines = [
        "## AMGA vs NSGA-II (benchmarks/optimizers.py)",
        "",
        f"Machine: `{_shell('uname', '-m')}`, {_shell('nproc')} cores"
        f" (Python {platform.python_version()}); date: {_shell('date')}; total wall time"
        f" {elapsed:.0f} s; load average at the end {os.getloadavg()[0]:.1f} (the machine is"
        " shared, so the times per run are noisy).",
        "",
        f"{n_seeds} seeds per cell, equal evaluation budgets (every run stopped at exactly the"
        " budget). AMGA: archive 100, micro population 4 x n_obj, 100 initial samples,"
        " DE/rand/1/bin (CR 0.1, F 0.5) or SBX (eta 15, p 0.9), rank-based PM (eta 15);"
        " NSGA-II: pymoo defaults, population 100. Medians over seeds. IGD against a dense"
        " analytic front (lower is better); HV of objectives normalised by the true front's"
        f" ideal and nadir, reference point {HV_REFERENCE} (higher is better). \"vs NSGA-II\" is"
        " AMGA (DE) against NSGA-II, two-sided Mann-Whitney U, called only when p < 0.05.",
        "",
        "| problem | evals | IGD AMGA (DE) | IGD AMGA (SBX) | IGD NSGA-II | IGD ratio NSGA-II/AMGA"
        " | HV AMGA (DE) | HV AMGA (SBX) | HV NSGA-II | HV true front | vs NSGA-II (IGD, HV)"
        " | s/run AMGA (DE) | s/run NSGA-II |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    verdicts = []
    spreads = {}
    for name in PROBLEMS:
        hv_true = true_front_hv(name)
        for budget in budgets:
            igd = {label: values(name, label, budget, "igd") for label in ALGORITHMS}
            hv = {label: values(name, label, budget, "hv") for label in ALGORITHMS}
            seconds = {label: values(name, label, budget, "seconds") for label in ALGORITHMS}
            # lower IGD is better: compare the negatives so "better" means better
            igd_verdict, igd_p = _compare(-igd["AMGA (DE)"], -igd["NSGA-II"])
            hv_verdict, hv_p = _compare(hv["AMGA (DE)"], hv["NSGA-II"])
            ratio = np.median(igd["NSGA-II"]) / np.median(igd["AMGA (DE)"])
            lines.append(
                f"| {name.upper()} | {budget} "
                + "".join(f"| {np.median(igd[label]):.4f} " for label in ALGORITHMS)
                + f"| {ratio:.2f} "
                + "".join(f"| {np.median(hv[label]):.4f} " for label in ALGORITHMS)
                + f"| {hv_true:.4f} "
                + f"| {igd_verdict} (p={igd_p:.2g}), {hv_verdict} (p={hv_p:.2g}) "
                + f"| {np.median(seconds['AMGA (DE)']):.2f} | {np.median(seconds['NSGA-II']):.2f} |"
            )
            verdicts.append(
                (name, budget, igd_verdict, hv_verdict,
                 np.median(igd["AMGA (DE)"]), np.median(igd["NSGA-II"]))
            )
            spreads[(name, budget)] = (
                f"IGD over seeds AMGA {igd['AMGA (DE)'].min():.4f}-{igd['AMGA (DE)'].max():.4f},"
                f" NSGA-II {igd['NSGA-II'].min():.4f}-{igd['NSGA-II'].max():.4f}"
            )
    better = [f"{n.upper()} at {b}" for n, b, i, h, _, _ in verdicts if i == h == "better"]
    worse = [f"{n.upper()} at {b}" for n, b, i, h, _, _ in verdicts if "worse" in (i, h)]
    mixed = [
        f"{n.upper()} at {b} (IGD {i}, HV {h}; {spreads[(n, b)]})"
        for n, b, i, h, _, _ in verdicts
        if not (i == h == "better") and "worse" not in (i, h)
    ]
    nsga_median = [
        f"{n.upper()} at {b} ({a:.4f} vs {g:.4f})" for n, b, _, _, a, g in verdicts if g < a
    ]
    lines += [
        "",
        "Verdict (computed from the table above, AMGA (DE) against NSGA-II):",
        "",
        f"- AMGA better on both indicators: {', '.join(better) or 'none'}.",
        f"- AMGA worse on at least one indicator: {', '.join(worse) or 'none'}.",
        f"- No significant difference on at least one indicator: {', '.join(mixed) or 'none'}.",
        "- NSGA-II has the lower median IGD (AMGA (DE) vs NSGA-II), significant or not:"
        f" {', '.join(nsga_median) or 'none'}.",
        "",
        "ZDT1-3, DTLZ2 and BNH are separable, which suits DE/rand/1/bin with CR 0.1 (it"
        " changes few variables at a time); WFG6 and WFG9 are the non-separable check.",
        "",
        "Time per run is wall time with two runs going side by side on the two cores; AMGA's"
        " per-generation bookkeeping (sorting and truncating the archive every 4 x n_obj"
        " evaluations) makes it slower than NSGA-II per evaluation on these instant test"
        " functions, which is irrelevant once an evaluation is a surrogate call or a"
        " simulation.",
        "",
    ]
    return "\n".join(lines)


def asa_markdown():
    """The ASA benchmark's markdown, if benchmarks/asa_bench.py exists (another engineer's)."""
    path = BENCHMARKS / "asa_bench.py"
    if not path.exists():
        return None
    spec = importlib.util.spec_from_file_location("asa_bench", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.run()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--budgets", type=int, nargs="+", default=[5000, 10000])
    parser.add_argument("--workers", type=int, default=2, help="processes (at most 2 here)")
    parser.add_argument("--skip-asa", action="store_true", help="do not run asa_bench.run()")
    parser.add_argument("--out", type=Path, default=RESULTS_FILE)
    parser.add_argument("--records", type=Path, default=None,
                        help="also write every run's indicators to this JSON file")
    args = parser.parse_args()

    started = time.perf_counter()
    records = run_comparison(args.seeds, tuple(args.budgets), min(args.workers, 2))
    if args.records is not None:
        args.records.write_text(json.dumps(records, indent=1))
    text = comparison_markdown(records, args.seeds, tuple(args.budgets), time.perf_counter() - started)
    if not args.skip_asa:
        asa = asa_markdown()
        if asa is not None:
            text += "\n" + asa.strip() + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
