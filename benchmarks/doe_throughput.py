"""DOE throughput: the plan, the machinery's own overhead, and the real landing evaluator.

    python benchmarks/doe_throughput.py            # full: includes 2000 samples x 2 conditions
    python benchmarks/doe_throughput.py --quick    # skips the 2000-sample run

Measured side by side in one run, written as markdown to benchmarks/results/doe.md:

1. plan: plain LHS vs the maximin ESE search (minimum distance, time), 2000 x 7 and 2000 x 8;
2. machinery overhead: a no-op evaluator through the pool and the store (samples/s);
3. speed-up of 2 workers over 1 on the real evaluator (target >= 1.8x), runs alternated;
4. the paper's DOE size: 2000 samples x 2 conditions on 2 workers (target < 5 minutes), then
   the same DOE on 1 worker: the speed-up on the whole run, plan and start-up included.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.stats import qmc

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "doe.md"
CONDITIONS = ["cond1", "cond2"]


def noop_evaluator(raw_config: dict, design: dict, conditions: list) -> list:
    return [{"condition": c, "status": "ok", "error": None, "wall_time": 0.0, "a_max": 1.0}
            for c in conditions]


def _load_average() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def bench_plan(lines: list[str]) -> None:
    from rlv_mujoco.doe import maximin_lhs, min_distance

    lines += ["### Plan: maximin Latin hypercube (ESE) vs plain LHS", "",
              "| points x dims | plain LHS min distance | ESE min distance | ESE time (s) | ESE iterations |",
              "|---|---|---|---|---|"]
    for n, d in ((2000, 7), (2000, 8)):
        plain = min_distance(qmc.LatinHypercube(d, seed=np.random.default_rng(0)).random(n))
        start = time.perf_counter()
        result = maximin_lhs(n, d, seed=0)
        elapsed = time.perf_counter() - start
        lines.append(f"| {n} x {d} | {plain:.3f} | {result.min_distance:.3f} | {elapsed:.1f} | "
                     f"{result.iterations} |")
    lines.append("")


def bench_overhead(lines: list[str], cfg) -> None:
    from rlv_mujoco.doe import run_doe

    lines += ["### Machinery overhead (no-op evaluator, 2 workers, a 1-iteration plan)", ""]
    with tempfile.TemporaryDirectory() as tmp:
        for n in (2000,):
            start = time.perf_counter()
            summary = run_doe(cfg, Path(tmp) / f"noop{n}", samples=n, conditions=CONDITIONS,
                              workers=2, evaluator=noop_evaluator, plan_options={"iterations": 1})
            elapsed = time.perf_counter() - start
            lines.append(f"- {n} samples x 2 conditions: {elapsed:.1f} s end to end "
                         f"({n / elapsed:.0f} samples/s, {2 * n / elapsed:.0f} rows/s committed "
                         f"one sample per transaction), {summary['evaluated']} evaluated")
    lines.append("")


_LOOP = """
import os, sys, time
os.environ["OPENBLAS_NUM_THREADS"] = "1"
from rlv_mujoco.config import load_config
from rlv_mujoco.landing import simulate
cfg = load_config(sys.argv[1])
simulate(cfg, "cond1", record=False)
start = time.perf_counter()
for i in range(int(sys.argv[2])):
    simulate(cfg, ("cond1", "cond2")[i % 2], record=False)
print(time.perf_counter() - start)
"""


def bench_ceiling(lines: list[str], landings: int = 200, repeats: int = 3) -> None:
    """What the host allows now: the same landing loop in one process, then in two at once."""
    config = str(ROOT / "configs" / "reference.toml")
    command = [sys.executable, "-c", _LOOP, config, str(landings)]
    one, two = [], []
    for _ in range(repeats):
        one.append(float(subprocess.run(command, capture_output=True, text=True, check=True).stdout))
        both = [subprocess.Popen(command, stdout=subprocess.PIPE, text=True) for _ in range(2)]
        two.append(max(float(p.communicate()[0]) for p in both))
    m1, m2 = statistics.median(one), statistics.median(two)
    lines += ["### The host's ceiling: two independent processes", "",
              f"The same loop of {landings} landings (cond1/cond2, no DOE machinery) in one process, "
              f"then in two at once ({repeats} times each, medians): {m1:.2f} s and {m2:.2f} s, "
              f"so two cores do **{2 * m1 / m2:.2f}x** the work of one on this machine now "
              "(the ceiling for the pool below).", ""]


def bench_speedup(lines: list[str], cfg, samples: int, repeats: int) -> None:
    from rlv_mujoco.doe import DoeStore, run_doe

    times = {1: [], 2: []}
    sims = {1: [], 2: []}  # wall clock of each landing: shows contention for the CPUs
    cpus = {1: [], 2: []}  # CPU seconds of each landing
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats):
            for workers in (1, 2) if r % 2 == 0 else (2, 1):  # alternate the order
                out = Path(tmp) / f"w{workers}_{r}"
                start = time.perf_counter()
                summary = run_doe(cfg, out, samples=samples, conditions=CONDITIONS, workers=workers,
                                  seed=r, plan_options={"iterations": 10})
                times[workers].append(time.perf_counter() - start)
                with DoeStore(out) as store:
                    for row in store.results(status="ok"):
                        sims[workers].append(row["wall_time"])
                        cpus[workers].append(row["cpu_time"])
                assert summary["evaluated"] == samples
    m1, m2 = statistics.median(times[1]), statistics.median(times[2])
    lines += [f"### Real evaluator: 2 workers vs 1 ({samples} samples x 2 conditions, "
              f"{repeats} runs each, alternated)", "",
              "| workers | median wall time (s) | runs (s) | samples/s | median landing wall (s) "
              "| median landing CPU (s) |",
              "|---|---|---|---|---|---|",
              f"| 1 (in-process) | {m1:.1f} | {', '.join(f'{t:.1f}' for t in times[1])} | "
              f"{samples / m1:.2f} | {statistics.median(sims[1]):.3f} | {statistics.median(cpus[1]):.3f} |",
              f"| 2 (process pool) | {m2:.1f} | {', '.join(f'{t:.1f}' for t in times[2])} | "
              f"{samples / m2:.2f} | {statistics.median(sims[2]):.3f} | {statistics.median(cpus[2]):.3f} |",
              "", f"Speed-up 2 vs 1 worker: **{m1 / m2:.2f}x** (target >= 1.8x).", ""]


def bench_full(lines: list[str], cfg, samples: int, single: bool) -> None:
    """The paper's size on 2 workers, and (``single``) the same DOE on 1 worker right after."""
    from rlv_mujoco.doe import DoeStore, run_doe

    elapsed, stats = {}, {}
    for workers in (2, 1) if single else (2,):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            summary = run_doe(cfg, Path(tmp) / "full", samples=samples, conditions=CONDITIONS,
                              workers=workers)
            elapsed[workers] = time.perf_counter() - start
            with DoeStore(Path(tmp) / "full") as store:
                rows = store.results(status="ok")
            stats[workers] = (summary, [r["wall_time"] for r in rows], [r["cpu_time"] for r in rows])
    summary, sim_times, cpu_times = stats[2]
    counts = summary["counts"]
    lines += [f"### The paper's DOE size: {samples} samples x 2 conditions, 2 workers"
              + (", then the same on 1" if single else ""), "",
              f"- 2 workers: wall time {elapsed[2]:.0f} s ({elapsed[2] / 60:.1f} min; target < 5 min), "
              f"{samples / elapsed[2]:.2f} samples/s, plan min distance "
              f"{summary['plan']['min_distance']:.3f} (the plan is part of the run, as in `rlv doe`)",
              f"- one landing: median {statistics.median(sim_times):.3f} s of wall clock, "
              f"{statistics.median(cpu_times):.3f} s of CPU; "
              f"landings in flight on average (sum of their wall times / elapsed): "
              f"{sum(sim_times) / elapsed[2]:.2f}",
              "- rows: " + ", ".join(f"{c}: {v['ok']} ok, {v['failed']} failed"
                                      for c, v in counts.items())]
    if single:
        _, sim1, cpu1 = stats[1]
        lines += [f"- 1 worker (in-process): wall time {elapsed[1]:.0f} s, {samples / elapsed[1]:.2f} samples/s, "
                  f"one landing: median {statistics.median(sim1):.3f} s wall, {statistics.median(cpu1):.3f} s CPU",
                  f"- speed-up 2 vs 1 worker on the whole DOE: **{elapsed[1] / elapsed[2]:.2f}x** (target >= 1.8x)"]
    lines.append("")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip the 2000-sample real run")
    parser.add_argument("--speedup-samples", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--skip-speedup", action="store_true", help="skip the 1 vs 2 workers runs")
    parser.add_argument("--no-single", action="store_true", help="full run on 2 workers only (not also on 1)")
    parser.add_argument("--out", type=Path, default=RESULTS, help="markdown file to write")
    args = parser.parse_args()

    from rlv_mujoco.config import load_config

    cfg = load_config(ROOT / "configs" / "reference.toml")
    try:
        import rlv_mujoco.landing  # noqa: F401
        have_landing = True
    except ImportError:
        have_landing = False

    lines = ["## DOE throughput (benchmarks/doe_throughput.py)", "",
             f"Machine: `{platform.machine()}`, {os.cpu_count()} CPUs (nproc "
             f"{subprocess.run(['nproc'], capture_output=True, text=True).stdout.strip()}), "
             f"date {subprocess.run(['date'], capture_output=True, text=True).stdout.strip()}, "
             f"Python {platform.python_version()}. Load average at start: {_load_average()} "
             "(the machine is shared: other jobs inflate the times).", ""]
    bench_plan(lines)
    bench_overhead(lines, cfg)
    if have_landing:
        if not args.skip_speedup:
            bench_ceiling(lines)
            bench_speedup(lines, cfg, args.speedup_samples, args.repeats)
        if not args.quick:
            bench_full(lines, cfg, args.samples, single=not args.no_single)
    else:
        lines += ["rlv_mujoco.landing is not importable: the real-evaluator runs were skipped.", ""]
    lines += [f"Load average at the end: {_load_average()}.", ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
