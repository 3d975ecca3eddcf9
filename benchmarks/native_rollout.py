"""Landings per second on 2 cores: the native model through mujoco.rollout against the callback
path's process pool, on the same designs.

Run: python benchmarks/native_rollout.py [--designs 500] [--repeats 3]
Writes benchmarks/results/native_rollout.md (then python benchmarks/assemble.py).

The same maximin plan of designs lands in cond1 and cond2 both ways, alternated, each run timed
whole: the callback path as the DOE runs it (rlv_mujoco.doe.runners.run_local: 2 spawned worker
processes, geometry and one landing per condition, started inside the timing), and the native
model through rlv_mujoco.native_model.rollout_landings (2 C threads of mujoco.rollout in this
process, model building and responses in Python included). A shorter run on 1 and 2 threads
shows how rollout scales. The responses of both paths are compared on the whole plan too.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import time
from pathlib import Path

import mujoco
import numpy as np

from rlv_mujoco.config import load_config, with_overrides
from rlv_mujoco.doe import evaluate_sample, make_batches, make_plan, run_local
from rlv_mujoco.native_model import rollout_landings
from machine import cpu_name  # benchmarks/machine.py, beside this script

ROOT = Path(__file__).resolve().parents[1]
CONDITIONS = ["cond1", "cond2"]
KEYS = ("a_max", "f_max", "s_max", "c_min")


def cpu_seconds() -> float:
    """CPU time of this process (all its threads) and of its finished worker processes."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def callbacks_run(cfg, designs: list[dict], workers: int) -> tuple[float, float, list[dict]]:
    tasks = [(i, design, CONDITIONS) for i, design in enumerate(designs)]
    cpu, start = cpu_seconds(), time.perf_counter()
    # the pool's workers are joined when the run ends, so their CPU time is counted
    results = list(run_local(evaluate_sample, dict(cfg.raw), make_batches(tasks, workers), workers=workers))
    elapsed, cpu = time.perf_counter() - start, cpu_seconds() - cpu
    rows = [{"design": sample, **row} for sample, _, rows_ in results for row in rows_]
    return elapsed, cpu, rows


def native_run(cfg, designs: list[dict], threads: int) -> tuple[float, float, list[dict]]:
    cpu, start = cpu_seconds(), time.perf_counter()
    rows = rollout_landings(cfg, designs, CONDITIONS, threads=threads)
    return time.perf_counter() - start, cpu_seconds() - cpu, rows


def agreement(callback_rows: list[dict], native_rows: list[dict]) -> tuple[dict, dict]:
    """|native / callbacks - 1| of each response over the landings both made, and for each
    condition and response the worst landing: (difference, design, callbacks s_max, native notes)."""
    reference = {(r["design"], r["condition"]): r for r in callback_rows if r["status"] == "ok"}
    out = {c: {k: [] for k in KEYS} for c in CONDITIONS}
    worst: dict = {}
    for row in native_rows:
        ref = reference.get((row["design"], row["condition"]))
        if row["status"] != "ok" or ref is None:
            continue
        for key in KEYS:
            difference = row[key] / ref[key] - 1.0
            out[row["condition"]][key].append(abs(difference))
            if abs(difference) > abs(worst.get((row["condition"], key), (0.0,))[0]):
                worst[row["condition"], key] = (difference, row["design"], ref["s_max"], row.get("notes") or [])
    return out, worst


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--designs", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scaling-designs", type=int, default=50)
    args = parser.parse_args()
    cfg = load_config(ROOT / "configs" / "reference.toml")
    native_cfg = with_overrides(cfg, {"physics.model": "native"})
    plan = make_plan(cfg.design_space, args.designs, seed=0, iterations=10)
    designs = [plan.design(i) for i in range(plan.n_samples)]
    landings = len(designs) * len(CONDITIONS)
    load_before = os.getloadavg()
    rollout_landings(native_cfg, designs[:2], CONDITIONS)  # warm up the contact fit and imports

    times: dict[str, list[float]] = {"callbacks": [], "native": []}
    cpus: dict[str, list[float]] = {"callbacks": [], "native": []}
    rows: dict[str, list[dict]] = {}
    for r in range(args.repeats):
        for path in ("callbacks", "native") if r % 2 == 0 else ("native", "callbacks"):
            elapsed, cpu, rows[path] = (callbacks_run(cfg, designs, 2) if path == "callbacks"
                                        else native_run(native_cfg, designs, 2))
            times[path].append(elapsed)
            cpus[path].append(cpu)
            print(f"run {r + 1}: {path} {elapsed:.1f} s wall, {cpu:.1f} s CPU", flush=True)
    scaling = {1: [], 2: []}
    subset = designs[: args.scaling_designs]
    for r in range(2):
        for threads in (1, 2) if r % 2 == 0 else (2, 1):
            elapsed, cpu, _ = native_run(native_cfg, subset, threads)
            scaling[threads].append((elapsed, cpu))
    load_after = os.getloadavg()

    med = statistics.median
    failed = {p: sum(row["status"] != "ok" for row in rows[p]) for p in rows}
    rate = {p: landings / med(times[p]) for p in times}
    agree, worst = agreement(rows["callbacks"], rows["native"])
    cpu = cpu_name()
    lines = [
        "## Native model through mujoco.rollout vs the callback path's process pool (benchmarks/native_rollout.py)",
        "",
        f"Machine: {platform.machine()}, {cpu or 'unknown CPU'}, {os.cpu_count()} cores, **shared with other "
        f"engineers' jobs** (load average {load_before[0]:.1f} before, {load_after[0]:.1f} after); mujoco "
        f"{mujoco.__version__}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. The same {len(designs)} "
        f"designs (maximin plan, seed 0) x cond1, cond2 = {landings} landings of 1 s at dt = 2e-4 s, "
        f"{args.repeats} runs of each path, alternated; whole runs timed (pool start-up, model building, "
        "responses included).",
        "",
        "| path | median wall time (s) | runs (s) | landings/s | CPU s per landing | failed |",
        "| --- | ---: | --- | ---: | ---: | ---: |",
    ]
    for path, label in (("callbacks", "callbacks: 2 worker processes (doe.runners.run_local)"),
                        ("native", "native: mujoco.rollout, 2 threads, one process")):
        lines.append(f"| {label} | {med(times[path]):.1f} | {', '.join(f'{t:.1f}' for t in times[path])} | "
                     f"{rate[path]:.1f} | {med(cpus[path]) / landings:.3f} | {failed[path]} |")
    per_landing = {p: med(cpus[p]) / landings for p in cpus}
    one, two = (med([w for w, _ in scaling[k]]) for k in (1, 2))
    share = med([c / w for k in (1, 2) for w, c in scaling[k]])
    lines += [
        "",
        f"Ratio native / callbacks: **{rate['native'] / rate['callbacks']:.2f}x** in landings per second, "
        f"**{per_landing['callbacks'] / per_landing['native']:.2f}x** in landings per CPU second (CPU time of "
        "the process and its workers: what the landings cost, whatever share of the machine they got).",
        "",
        f"mujoco.rollout on {len(subset)} designs x 2 conditions: 1 thread {one:.1f} s, 2 threads {two:.1f} s "
        f"(speed-up {one / two:.2f}x; medians of 2, alternated). This machine schedules by session "
        f"(autogroup): this run's session got {share:.2f} of a core on median whatever its number of "
        "threads, so a thread speed-up cannot show here; the worker processes of the callback path share "
        "the same session and the same limit.",
        "",
        "The two paths' responses on the same landings (median / largest |native / callbacks - 1|, percent):",
        "",
        "| condition | " + " | ".join(KEYS) + " |",
        "| --- | " + " | ".join("---:" for _ in KEYS) + " |",
    ]
    for condition in CONDITIONS:
        lines.append(f"| {condition} | " + " | ".join(
            f"{100 * med(agree[condition][k]):.2f} / {100 * max(agree[condition][k]):.1f}" for k in KEYS) + " |")
    lines += ["", "The largest of each:", ""]
    for (condition, key), (difference, design, stroke, notes) in sorted(worst.items()):
        lines.append(f"- {condition} {key}: {100 * difference:+.1f} % (design {design}, callback s_max "
                     f"{1e3 * stroke:.0f} mm{'; ' + notes[0] if notes else ''})")
    lines.append("")
    text = "\n".join(lines)
    print(text)
    out = ROOT / "benchmarks" / "results" / "native_rollout.md"
    out.write_text(text)


if __name__ == "__main__":
    main()
