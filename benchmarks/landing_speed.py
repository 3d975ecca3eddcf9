"""Wall time of a 1 s cond1 landing against MuJoCo stepping the same model with no Python laws.

Run: python benchmarks/landing_speed.py [--repeats 15]. Writes benchmarks/results/landing.md.
The two are timed alternately in one process, so machine load affects both alike; medians.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import time
from pathlib import Path

import mujoco

from rlv_mujoco.config import load_config
from rlv_mujoco.landing import initial_state, simulate
from rlv_mujoco.vehicle import TIMESTEP, build
from machine import cpu_name  # benchmarks/machine.py, beside this script

ROOT = Path(__file__).resolve().parents[1]


def bare_stepping(cfg, condition: str) -> float:
    """The same model and initial state, stepped for the same time with no callbacks."""
    cond = cfg.condition(condition)
    vm = build(cfg, cond)
    data = initial_state(vm, cfg, cond)
    steps = int(round(cond.duration / TIMESTEP))
    start = time.perf_counter()
    mujoco.mj_step(vm.model, data, nstep=steps)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    cfg = load_config(ROOT / "configs" / "reference.toml")
    simulate(cfg, "cond1", record=False)  # warm up imports and caches
    full, full_recorded, bare, total, python = [], [], [], [], []
    for _ in range(args.repeats):
        start = time.perf_counter()
        result = simulate(cfg, "cond1", record=False)
        total.append(time.perf_counter() - start)
        full.append(result.wall_time)
        full_recorded.append(simulate(cfg, "cond1", record=True).wall_time)
        python.append(simulate(cfg, "cond1", record=False, compiled=False).wall_time)
        bare.append(bare_stepping(cfg, "cond1"))
    med = statistics.median
    ratios = [f / b for f, b in zip(full, bare)]
    cpu = cpu_name()
    lines = [
        "## Landing speed (issue 2)",
        "",
        f"Machine: {platform.machine()}, {cpu or 'unknown CPU'}, {subprocess.run(['nproc'], capture_output=True, text=True).stdout.strip()} cores; "
        f"mujoco {mujoco.__version__}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. "
        f"Reference cond1, 1 s simulated at dt = {TIMESTEP:g} s ({int(1 / TIMESTEP)} steps), {args.repeats} runs each, alternated.",
        "",
        "| what | median wall time | per step |",
        "| --- | --- | --- |",
        f"| landing, native force laws (the stepping loop, default) | {med(full) * 1e3:.1f} ms | {med(full) / 5000 * 1e6:.1f} us |",
        f"| the same, trajectory kept (record=True) | {med(full_recorded) * 1e3:.1f} ms | {med(full_recorded) / 5000 * 1e6:.1f} us |",
        f"| whole simulate() call (build, initial state, responses) | {med(total) * 1e3:.1f} ms | |",
        f"| landing, the same laws as Python callbacks (compiled=False) | {med(python) * 1e3:.1f} ms | {med(python) / 5000 * 1e6:.1f} us |",
        f"| bare MuJoCo stepping, same model, no callbacks | {med(bare) * 1e3:.1f} ms | {med(bare) / 5000 * 1e6:.1f} us |",
        "",
        f"Ratio landing / bare stepping: median {med(ratios):.2f}x (min {min(ratios):.2f}x, max {max(ratios):.2f}x); "
        f"Python callbacks / native: {med([p / f for p, f in zip(python, full)]):.1f}x.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    out = ROOT / "benchmarks" / "results" / "landing.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)


if __name__ == "__main__":
    main()
