"""Benchmark: the fitting part of fit_doe (all 8 responses, with the cross-validation) on the
2000-sample reference DOE, and the two-stage search against the full one-stage search.

Requirement (issue 6): "Fitting 2000 samples with the cross-validation takes under 30 s", read
as the whole fit of every response. Measured side by side in one run:

- two-stage search (fit_doe's default), 2 worker processes: median of ``--repeats``;
- two-stage search, 1 process (same answer, for the parallel speed-up), once;
- full one-stage search (every candidate x 5 folds on all samples), 2 processes, once: its
  choices and CV scores are the yardstick of the pruned search's accuracy.

If DIR/validation/n50-seed1 exists (``fit_doe(DIR, validate=50)``), both sets are also scored
on those 50 fresh simulated designs. Validation simulations are never timed here.

    python benchmarks/fit_speed.py [runs/reference] [--repeats 3]

Writes a markdown section to benchmarks/results/fit.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np

from rlv_mujoco.study.fit import surrogate_estimator, training_data, fit_surrogates
from rlv_mujoco.study.results import DOE, VALIDATION
from rlv_mujoco.surrogate import accuracy


def shell(*command: str) -> str:
    return subprocess.run(command, capture_output=True, text=True).stdout.strip()


def timed_fit(data, workers, estimator):
    start = time.perf_counter()
    surrogates = fit_surrogates(data, workers=workers, estimator=estimator)
    return time.perf_counter() - start, surrogates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("doe_dir", nargs="?", default="runs/reference")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "fit.md"))
    args = parser.parse_args()

    doe_dir = Path(args.doe_dir)
    data = training_data(doe_dir)
    load_start = os.getloadavg()
    pruned_times = []
    for _ in range(args.repeats):
        seconds, pruned = timed_fit(data, 2, surrogate_estimator())
        pruned_times.append(seconds)
    serial_time, serial = timed_fit(data, 1, surrogate_estimator())
    full_time, full = timed_fit(data, 2, surrogate_estimator(screen_samples=None))
    load_end = os.getloadavg()

    fresh = None
    valid_dir = doe_dir / VALIDATION / "n50-seed1"
    if (valid_dir / DOE).is_file():
        fresh = training_data(valid_dir)

    median = statistics.median(pruned_times)
    lines = [
        "## Surrogate fitting of a DOE (benchmarks/fit_speed.py, issue 6)",
        "",
        f"Machine: `uname -m` {shell('uname', '-m')}, `nproc` {shell('nproc')}, python "
        f"{platform.python_version()}. Date: {shell('date')}. Load average at start "
        f"{' '.join(f'{v:.2f}' for v in load_start)}, at end {' '.join(f'{v:.2f}' for v in load_end)} "
        "(the machine is shared: other jobs inflate the times).",
        "",
        f"Data: {doe_dir}, {data.X.shape[0]} samples x {data.X.shape[1]} design variables, "
        f"{len(data.responses)} responses ({', '.join(data.conditions)} x a_max, f_max, s_max, c_min). "
        "Timed: `fit_surrogates` (what fit_doe does before validating): CV search and final fit of "
        "every response. Not timed: validation simulations.",
        "",
        "| search | processes | wall time (s) |",
        "|---|---|---|",
        f"| two-stage (all 30 candidates on 500 samples, best 3 + 2 log on all) | 2 | **{median:.1f}** median of "
        f"{len(pruned_times)} ({', '.join(f'{t:.1f}' for t in pruned_times)}) |",
        f"| two-stage | 1 | {serial_time:.1f} |",
        f"| full one-stage (every candidate, 5 folds, all samples) | 2 | {full_time:.1f} |",
        "",
        f"Ratios: full / two-stage (2 processes) **{full_time / median:.1f}x**; 1 / 2 processes "
        f"{serial_time / median:.2f}x. Requirement: under 30 s -> "
        f"{'met' if median < 30 else 'NOT met'} ({median:.1f} s).",
        "",
        "Choices and scores, two-stage against full search (CV = pooled 5-fold out-of-fold; "
        "rank = place of the two-stage choice among the full search's candidates by CV RMSE)"
        + (", test = the 50 fresh simulated designs" if fresh is not None else "") + ":",
        "",
        "| response | full: kernel, eps, smoothing, transform | full CV RMSE | two-stage: kernel, eps, smoothing, transform"
        " | two-stage CV RMSE | ratio | rank | full CV R^2 | two-stage CV R^2"
        + (" | full test R^2 | two-stage test R^2 |" if fresh is not None else " |"),
        "|---" * (9 + (2 if fresh is not None else 0)) + "|",
    ]
    if fresh is not None:
        predicted_full, predicted_pruned = full.predict(fresh.X), pruned.predict(fresh.X)

    def describe(model):
        eps = "-" if model.epsilon_ is None else f"{model.epsilon_:.3g}"
        return f"{model.kernel_}, {eps}, {model.smoothing_:g}, {model.output_transform_}"

    for name in data.responses:
        f, p = full.surrogates_[name], pruned.surrogates_[name]
        assert np.array_equal(serial.predict(data.X[:5])[name], pruned.predict(data.X[:5])[name])
        ranked = sorted((r for r in f.cv_results_ if np.isfinite(r["cv_rmse"])), key=lambda r: r["cv_rmse"])
        rank = next((i + 1 for i, r in enumerate(ranked)
                     if (r["kernel"], r["smoothing"], r["output_transform"]) == (p.kernel_, p.smoothing_, p.output_transform_)
                     and (r["epsilon"] is None) == (p.epsilon_ is None)
                     and (p.epsilon_ is None or np.isclose(r["epsilon"], p.epsilon_))), "-")
        row = (f"| {name} | {describe(f)} | {f.cv_rmse_:.4g} | {describe(p)} | {p.cv_rmse_:.4g} | "
               f"{p.cv_rmse_ / f.cv_rmse_:.3f} | {rank} | {f.cv_r2_:.5f} | {p.cv_r2_:.5f}")
        if fresh is not None:
            keep = np.isfinite(fresh.responses[name])
            truth = fresh.responses[name][keep]
            row += (f" | {accuracy(truth, predicted_full[name][keep])['r2']:.5f}"
                    f" | {accuracy(truth, predicted_pruned[name][keep])['r2']:.5f}")
        lines.append(row + " |")
    lines.append("")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
