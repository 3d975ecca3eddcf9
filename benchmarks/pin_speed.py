"""What a metering pin costs a landing: the reference cond1 landing with the fixed orifice against
the same landing with a pin of 3, 5 and 16 points, native laws (the default) and Python laws.

Run: python benchmarks/pin_speed.py [--repeats 21]. Writes benchmarks/results/pin.md.
The variants are timed in turn within each repeat (the order rotating from one repeat to the
next), in one process, so machine load affects them alike; medians of each and of the per-repeat
ratios. Both the stepping loop's wall time (LandingResult.wall_time) and the CPU time of the whole
simulate() call are given: on a shared machine the CPU time is the steadier of the two.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import mujoco
import numpy as np

from rlv_mujoco.config import load_config, with_overrides
from rlv_mujoco.landing import simulate
from machine import cpu_name  # benchmarks/machine.py, beside this script

ROOT = Path(__file__).resolve().parents[1]


def pin(cfg, points: int):
    """A pin closing from 2e-4 to 4e-5 m^2 over 0..0.16 m (the landing strokes through all of it)."""
    strokes = np.linspace(0.0, 0.16, points)
    areas = np.linspace(2e-4, 4e-5, points)
    return with_overrides(cfg, {"damper.orifice_profile": [[float(s), float(a)] for s, a in zip(strokes, areas)]})


def timed(cfg, native: bool) -> tuple[float, float]:
    cpu = time.process_time()
    result = simulate(cfg, "cond1", record=False, compiled=native, extend=False)  # the same 5000 steps each
    return result.wall_time, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=21)
    args = parser.parse_args()
    reference = load_config(ROOT / "configs" / "reference.toml")
    variants = {"fixed orifice": reference, "pin, 3 points": pin(reference, 3), "pin, 5 points": pin(reference, 5),
                "pin, 16 points": pin(reference, 16)}
    for cfg in variants.values():
        simulate(cfg, "cond1", record=False, extend=False)  # warm up imports and caches
    load_start = os.getloadavg()
    rows = {(name, native): [] for name in variants for native in (True, False)}
    names = list(variants)
    for repeat in range(args.repeats):
        order = names[repeat % len(names):] + names[: repeat % len(names)]
        for native in (True, False):
            for name in order:
                rows[name, native].append(timed(variants[name], native))
    load_end = os.getloadavg()
    text = "\n".join(report(rows, args.repeats, load_start, load_end))
    print(text)
    out = ROOT / "benchmarks" / "results" / "pin.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n")


def report(rows: dict, repeats: int, load_start, load_end) -> list[str]:
    med = statistics.median
    cpu = cpu_name()
    lines = [
        "## A metering pin's cost (benchmarks/pin_speed.py, issue 15)",
        "",
        f"Machine: {platform.machine()}, {cpu or 'unknown CPU'}, {os.cpu_count()} cores, shared with other "
        f"jobs (load average {load_start[0]:.0f} at the start, {load_end[0]:.0f} at the end); mujoco "
        f"{mujoco.__version__}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. Reference cond1, exactly 1 s "
        f"at the default timestep (no extension: every variant takes the same 5000 steps); {repeats} repeats, "
        "the variants in turn within each (order rotating), one process. Ratio: the median over repeats of each repeat's pin / fixed-orifice time.",
        "",
        "| laws | orifice | stepping loop, median wall (ms) | ratio | simulate() CPU, median (ms) | ratio |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for native in (True, False):
        fixed = rows["fixed orifice", native]
        for (name, laws), times in rows.items():
            if laws != native:
                continue
            wall_ratio = med([t[0] / f[0] for t, f in zip(times, fixed)])
            cpu_ratio = med([t[1] / f[1] for t, f in zip(times, fixed)])
            lines.append(f"| {'native' if native else 'Python'} | {name} | {med(t[0] for t in times) * 1e3:.1f} | "
                         f"{wall_ratio:.3f} | {med(t[1] for t in times) * 1e3:.1f} | {cpu_ratio:.3f} |")
    return lines + [""]


if __name__ == "__main__":
    main()
