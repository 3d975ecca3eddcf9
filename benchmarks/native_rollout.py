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
import statistics
import subprocess
import time
from pathlib import Path

import mujoco
import numpy as np

from rlv_mujoco.config import load_config, with_overrides
from rlv_mujoco.doe import evaluate_sample, make_batches, make_plan, run_local
from rlv_mujoco.native_model import rollout_landings

ROOT = Path(__file__).resolve().parents[1]
CONDITIONS = ["cond1", "cond2"]
KEYS = ("a_max", "f_max", "s_max", "c_min")


def callbacks_run(cfg, designs: list[dict], workers: int) -> tuple[float, list[dict]]:
    tasks = [(i, design, CONDITIONS) for i, design in enumerate(designs)]
    start = time.perf_counter()
    results = list(run_local(evaluate_sample, dict(cfg.raw), make_batches(tasks, workers), workers=workers))
    elapsed = time.perf_counter() - start
    rows = [{"design": sample, **row} for sample, _, rows_ in results for row in rows_]
    return elapsed, rows


def native_run(cfg, designs: list[dict], threads: int) -> tuple[float, list[dict]]:
    start = time.perf_counter()
    rows = rollout_landings(cfg, designs, CONDITIONS, threads=threads)
    return time.perf_counter() - start, rows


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
    rows: dict[str, list[dict]] = {}
    for r in range(args.repeats):
        for path in ("callbacks", "native") if r % 2 == 0 else ("native", "callbacks"):
            elapsed, rows[path] = (callbacks_run(cfg, designs, 2) if path == "callbacks"
                                   else native_run(native_cfg, designs, 2))
            times[path].append(elapsed)
            print(f"run {r + 1}: {path} {elapsed:.1f} s", flush=True)
    scaling = {1: [], 2: []}
    subset = designs[: args.scaling_designs]
    for r in range(2):
        for threads in (1, 2) if r % 2 == 0 else (2, 1):
            scaling[threads].append(native_run(native_cfg, subset, threads)[0])
    load_after = os.getloadavg()

    med = statistics.median
    failed = {p: sum(row["status"] != "ok" for row in rows[p]) for p in rows}
    rate = {p: landings / med(times[p]) for p in times}
    agree, worst = agreement(rows["callbacks"], rows["native"])
    cpu = subprocess.run(["sh", "-c", "lscpu | grep 'Model name' | sed 's/.*: *//'"], capture_output=True,
                         text=True).stdout.strip()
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
        "| path | median wall time (s) | runs (s) | landings/s | failed |",
        "| --- | ---: | --- | ---: | ---: |",
        f"| callbacks: 2 worker processes (doe.runners.run_local) | {med(times['callbacks']):.1f} | "
        f"{', '.join(f'{t:.1f}' for t in times['callbacks'])} | {rate['callbacks']:.1f} | {failed['callbacks']} |",
        f"| native: mujoco.rollout, 2 threads, one process | {med(times['native']):.1f} | "
        f"{', '.join(f'{t:.1f}' for t in times['native'])} | {rate['native']:.1f} | {failed['native']} |",
        "",
        f"Ratio native / callbacks in landings per second: **{rate['native'] / rate['callbacks']:.2f}x**.",
        "",
        f"mujoco.rollout on {len(subset)} designs x 2 conditions: 1 thread {med(scaling[1]):.1f} s, "
        f"2 threads {med(scaling[2]):.1f} s (speed-up {med(scaling[1]) / med(scaling[2]):.2f}x; medians of 2, alternated).",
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
