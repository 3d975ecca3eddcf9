"""Monte Carlo throughput: `rlv montecarlo configs/reference.toml --samples 2000` on 2 workers.

    python benchmarks/montecarlo.py              # 3 runs of 2000 landings (target: under 60 s each)
    python benchmarks/montecarlo.py --runs 5 --samples 1000

Each run is the command as a user types it, in a fresh output directory, timed end to end
(start-up, worker spawn, every landing stored, the statistics); then the same command again on
the finished directory (a resume with nothing left to do). Runs one after another in one
process, with the load average before each: the machine is shared, so the median is quoted.
Writes benchmarks/results/montecarlo.md (then run benchmarks/assemble.py).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from machine import cpu_name  # benchmarks/machine.py, beside this script

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "montecarlo.md"


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _landing_seconds(out: Path) -> tuple[float, float]:
    """Sums over the stored landings of their wall and CPU seconds (in the workers)."""
    with sqlite3.connect(out / "montecarlo.sqlite") as conn:
        wall, cpu = conn.execute("SELECT SUM(wall_time), SUM(cpu_time) FROM results").fetchone()
    return float(wall), float(cpu)


def _run(out: Path, samples: int, workers: int) -> tuple[float, dict]:
    command = [sys.executable, "-c", "from rlv_mujoco.cli import main; main()", "montecarlo", str(ROOT / "configs" / "reference.toml"),
               "--samples", str(samples), "--workers", str(workers), "--out", str(out),
               "--json", str(out.with_suffix(".json"))]
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env={**os.environ, "RERUN": "off", "MPLBACKEND": "Agg"})
    elapsed = time.perf_counter() - start
    return elapsed, json.loads(out.with_suffix(".json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()

    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    rows, walls, resumes, cpus, failures = [], [], [], [], []
    with tempfile.TemporaryDirectory(prefix="rlv-mc-bench-") as tmp:
        for i in range(args.runs):
            out = Path(tmp) / f"run{i}"
            load = _load()
            wall, result = _run(out, args.samples, args.workers)
            landing_wall, landing_cpu = _landing_seconds(out)
            resume, _ = _run(out, args.samples, args.workers)
            walls.append(wall)
            resumes.append(resume)
            cpus.append(landing_cpu)
            failures.append(result["failures"])
            rows.append(f"| {i + 1} | {load} | {wall:.1f} | {args.samples / wall:.1f} | "
                        f"{1e3 * landing_wall / args.samples:.1f} | {1e3 * landing_cpu / args.samples:.1f} | "
                        f"{resume:.1f} | {result['failures']} | {100 * result['p_fail']:.2f} % |")
            print(rows[-1], flush=True)
    load_after = _load()
    median = statistics.median(walls)
    # the sampler is prefix-stable and the landings deterministic: every run must find the same
    same = (f"Every run drew the same landings (seed 0) and found the same failures ({failures[0]}), as the "
            "prefix-stable sampler and deterministic landings require." if len(set(failures)) == 1 else
            f"The runs found DIFFERENT failure counts ({failures}) for the same landings: a bug.")
    # what idle cores would take: the landings' CPU shared by the workers, plus the fixed cost
    # (interpreter, spawn, statistics) that a rerun on a finished DIR shows
    idle = statistics.median(cpus) / args.workers + statistics.median(resumes)
    lines = [
        "## Monte Carlo throughput (benchmarks/montecarlo.py)", "",
        f"Machine: {platform.machine()}, {cpu_name()}, {os.cpu_count()} CPUs; Python {platform.python_version()}; "
        f"{started}. The machine is shared with other engineers' jobs: the load average before each run "
        "is in the table (above 2 means the 2 cores were also busy with other work).", "",
        f"`rlv montecarlo configs/reference.toml --samples {args.samples} --workers {args.workers} --out DIR` "
        "end to end (interpreter start, worker spawn, every landing a real 1 s landing stored in "
        "DIR/montecarlo.sqlite, the statistics and the worst landings), each in a fresh DIR; then the same "
        "command again on the finished DIR (resume: nothing left to land).", "",
        "| run | load average before (1, 5, 15 min) | wall time (s) | landings/s | wall per landing in a worker (ms) | CPU per landing (ms) | rerun on the finished DIR (s) | failures | P(fail) |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows, "",
        f"**Median {median:.1f} s for {args.samples} landings on {args.workers} workers "
        f"(target: under 60 s): {'met' if median < 60 else 'NOT met'}.** "
        f"The landings' own CPU time (median {statistics.median(cpus):.1f} s in all, "
        f"{statistics.median(cpus) / args.workers:.1f} s per worker) is what {args.workers} idle cores would "
        "spend on them; a wall time per landing well above its CPU time is the other jobs' share of the cores. "
        f"Median rerun on a finished DIR: {statistics.median(resumes):.1f} s. So on {args.workers} idle cores "
        f"the run would take about {idle:.0f} s (an estimate from CPU time, not a measured wall time: "
        f"{'under' if idle < 60 else 'over'} the 60 s target). Load average after the last run: "
        f"{load_after}. {same}", "",
    ]
    RESULTS.write_text("\n".join(lines))
    print(f"written {RESULTS}")


if __name__ == "__main__":
    main()
