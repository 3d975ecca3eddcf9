"""Benchmark: RBFSurrogate.fit on 2000 samples x 7 inputs with the full CV grid, on one core.

The requirement (issue 6): under 30 s on one core. BLAS threads are pinned to 1 before numpy is
imported. The response is synthetic but shaped like a landing response (peak body acceleration
against the 7 reference design variables: strong damper effect, geometry interactions, a smooth
bump and 0.3 % simulation-like noise). Inputs are an LHS over the reference design-space bounds.

    python benchmarks/surrogate_fit.py [--repeats 3] [--samples 2000]

Writes a markdown section to benchmarks/results/surrogate.md.
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy  # noqa: E402
from scipy.interpolate import RBFInterpolator  # noqa: E402
from scipy.stats import qmc  # noqa: E402

from rlv_mujoco.surrogate import RBFSurrogate, accuracy  # noqa: E402

# the reference [design_space]: a_x, a_y, b_y, c_x, c_y, p0, orifice_comp
BOUNDS = np.array([[1.05, 1.22], [1.40, 2.00], [0.10, 0.50], [3.70, 4.40], [-1.40, -0.90],
                   [2.5e6, 5.0e6], [5.0e-5, 1.2e-4]])


def landing_like_response(X: np.ndarray, rng: np.random.Generator, noise: float = 0.003) -> np.ndarray:
    """A smooth, positive, peak-acceleration-like function of the design (m/s^2)."""
    u = (X - BOUNDS[:, 0]) / (BOUNDS[:, 1] - BOUNDS[:, 0])
    clean = (30.0 * (1 + 0.6 * u[:, 6] ** 1.5) * (1 - 0.25 * u[:, 5] + 0.15 * u[:, 5] ** 2)
             + 4.0 * np.sin(2.5 * u[:, 0] + 1.2 * u[:, 3]) + 3.0 * u[:, 1] * u[:, 4]
             + 2.0 * np.exp(-(((u[:, 2] - 0.5) / 0.3) ** 2)))
    return clean * (1 + noise * rng.standard_normal(len(X)))


def shell(*command: str) -> str:
    # nproc honours OMP_NUM_THREADS, which is pinned to 1 here: ask with a clean environment
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    return subprocess.run(command, capture_output=True, text=True, env=env).stdout.strip()


def design(n: int, seed: int) -> np.ndarray:
    unit = qmc.LatinHypercube(d=len(BOUNDS), seed=seed).random(n)
    return qmc.scale(unit, BOUNDS[:, 0], BOUNDS[:, 1])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "surrogate.md"))
    args = parser.parse_args()

    rng = np.random.default_rng(1)
    X, X_fresh = design(args.samples, 1), design(500, 2)
    y, y_fresh = landing_like_response(X, rng), landing_like_response(X_fresh, rng, noise=0.0)

    fit_times, single_times = [], []
    for _ in range(args.repeats):
        start = time.perf_counter()
        model = RBFSurrogate(bounds=BOUNDS).fit(X, y)
        fit_times.append(time.perf_counter() - start)
        # side by side: one plain RBFInterpolator fit (thin-plate spline) on all samples
        start = time.perf_counter()
        RBFInterpolator(model.X_scaled_, y, kernel="thin_plate_spline")
        single_times.append(time.perf_counter() - start)

    n_candidates = len(model.cv_results_)
    n_failed = sum(r["error"] is not None for r in model.cv_results_)
    fresh = accuracy(y_fresh, model.predict(X_fresh))
    fit_median, single_median = statistics.median(fit_times), statistics.median(single_times)
    ranked = sorted(model.cv_results_, key=lambda r: r["cv_rmse"])

    def fmt_eps(e):
        return "-" if e is None else f"{e:.3g}"

    lines = [
        "## Surrogate fit (RBFSurrogate, issue 6)",
        "",
        f"Machine: `uname -m` {shell('uname', '-m')}, `nproc` {shell('nproc', '--all')} (python"
        f" {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}),"
        f" BLAS threads pinned to 1 (one core). Date: {shell('date')}.",
        "",
        f"Data: {args.samples} LHS samples x 7 inputs (reference design-space bounds), synthetic"
        " peak-acceleration-like response with 0.3 % noise (`benchmarks/surrogate_fit.py`).",
        f"Grid: {n_candidates} candidates ({n_failed} failed) x {model.n_folds} folds, default"
        " `RBFSurrogate()` (thin_plate_spline / cubic / quintic x 3 smoothings, multiquadric /"
        " gaussian x 3 auto epsilons (0.1, 0.25, 0.5 / mean spacing) x 3 smoothings, then log transform on the best 3).",
        "",
        "| measure | value |",
        "|---|---|",
        f"| full CV fit, median of {args.repeats} (s) | {fit_median:.2f} (runs: {', '.join(f'{t:.2f}' for t in fit_times)}) |",
        f"| one plain RBFInterpolator fit (thin_plate_spline) on all {args.samples} points, median (s) | {single_median:.3f} |",
        f"| ratio full CV fit / one fit | {fit_median / single_median:.0f} |",
        f"| chosen | {model.kernel_}, epsilon {fmt_eps(model.epsilon_)}, smoothing {model.smoothing_:g},"
        f" {model.output_transform_} |",
        f"| CV RMSE / R^2 (m/s^2) | {model.cv_rmse_:.4f} / {model.cv_r2_:.5f} |",
        f"| fresh 500 points vs noise-free truth: RMSE / R^2 / max abs | {fresh['rmse']:.4f} /"
        f" {fresh['r2']:.5f} / {fresh['max_abs_error']:.4f} |",
        f"| noise level (0.3 % of mean y) | {0.003 * float(np.mean(y)):.4f} |",
        "",
        "Best and worst candidates by CV RMSE:",
        "",
        "| kernel | epsilon | smoothing | transform | CV RMSE | CV R^2 |",
        "|---|---|---|---|---|---|",
    ]
    for r in ranked[:5] + ranked[-3:]:
        rmse = "failed" if r["error"] else f"{r['cv_rmse']:.4f}"
        r2 = "-" if r["error"] else f"{r['cv_r2']:.4f}"
        lines.append(f"| {r['kernel']} | {fmt_eps(r['epsilon'])} | {r['smoothing']:g} |"
                     f" {r['output_transform']} | {rmse} | {r2} |")
    text = "\n".join(lines) + "\n"
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
