"""Native landings of a batch of conditions: mujoco.rollout on 1 and 2 threads against a loop of
single landings, landings per second and per CPU second.

Run: python benchmarks/native_batch.py [--conditions 64] [--repeats 3]
Writes benchmarks/results/native_batch.md (then python benchmarks/assemble.py).

The reference design in ``--conditions`` conditions drawn from [dispersion] (seed 0), at the native
model's default step, three ways, alternated (order rotating): a loop of simulate() (one
rollout call of one landing each, on this thread), and rollout_landings (batches of ROLLOUT_CHUNK
landings, one model each, stepped by mujoco.rollout on 1 or 2 C threads of this process; model
building, verdicts and responses in Python as in the loop). Whole runs timed: wall time and the
CPU time of the process (all its threads). The responses of the three are compared too.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402

from rlv_mujoco.config import load_config, with_overrides  # noqa: E402
from rlv_mujoco.landing import simulate  # noqa: E402
from rlv_mujoco.native_model import NATIVE_TIMESTEP, ROLLOUT_CHUNK, rollout_landings  # noqa: E402
from rlv_mujoco.robust.dispersion import sample_conditions  # noqa: E402
from machine import cpu_name  # noqa: E402  (benchmarks/machine.py, beside this script)

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("a_max", "f_max", "s_max", "c_min", "tilt_max_deg")


def cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    return own.ru_utime + own.ru_stime


def loop(cfg, names) -> list[dict]:
    return [simulate(cfg, name, record=False).to_dict() for name in names]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--conditions", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    base = load_config(ROOT / "configs" / "reference.toml")
    drawn = sample_conditions(base.dispersion, args.conditions, seed=0)
    extra = {f"conditions.{c['name']}": {k: v for k, v in c.items() if k not in ("name", "source")} for c in drawn}
    cfg = with_overrides(base, {"physics.model": "native", **extra})
    names = [c["name"] for c in drawn]
    ways = {
        "loop of simulate() (one landing per rollout call)": lambda: loop(cfg, names),
        "rollout_landings, 1 thread": lambda: rollout_landings(cfg, [{}], names, threads=1),
        "rollout_landings, 2 threads": lambda: rollout_landings(cfg, [{}], names, threads=2),
    }
    load_before = os.getloadavg()
    loop(cfg, names[:2])  # warm up
    wall: dict[str, list[float]] = {k: [] for k in ways}
    spent: dict[str, list[float]] = {k: [] for k in ways}
    rows: dict[str, list[dict]] = {}
    labels = list(ways)
    for r in range(args.repeats):
        for label in labels[r % 3:] + labels[: r % 3]:
            c, w = cpu(), time.perf_counter()
            rows[label] = ways[label]()
            wall[label].append(time.perf_counter() - w)
            spent[label].append(cpu() - c)
            print(f"run {r + 1}: {label}: {wall[label][-1]:.2f} s wall, {spent[label][-1]:.2f} s CPU", flush=True)
    load_after = os.getloadavg()

    med = statistics.median
    n = len(names)
    reference = rows[labels[0]]
    agree = {label: max(abs(row[k] / ref[k] - 1.0) for row, ref in zip(rows[label], reference) for k in KEYS
                        if ref[k]) for label in labels[1:]}
    sim_time = sum(row["sim_time"] for row in reference)
    lines = [
        "## A batch of native landings: mujoco.rollout against a loop (benchmarks/native_batch.py)",
        "",
        f"Machine: {platform.machine()}, {cpu_name()}, {os.cpu_count()} cores, shared (load average "
        f"{load_before[0]:.1f} before, {load_after[0]:.1f} after); mujoco {mujoco.__version__}; "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. The reference design in {n} conditions drawn "
        f"from [dispersion] (seed 0), native model at its default step ({NATIVE_TIMESTEP:g} s), "
        f"{sim_time:.1f} s simulated in all (the verdict's extension included); {args.repeats} runs of each way, "
        f"alternated; rollout batches of {ROLLOUT_CHUNK} landings (one model each). CPU: the process's, all threads.",
        "",
        "| way | median wall (s) | runs (s) | landings/s | CPU s per landing | vs loop (landings/s) |",
        "| --- | ---: | --- | ---: | ---: | ---: |",
    ]
    loop_rate = n / med(wall[labels[0]])
    for label in labels:
        rate = n / med(wall[label])
        lines.append(f"| {label} | {med(wall[label]):.2f} | {', '.join(f'{t:.2f}' for t in wall[label])} | "
                     f"{rate:.1f} | {med(spent[label]) / n:.4f} | {rate / loop_rate:.2f}x |")
    lines += ["", "Largest |rollout / loop - 1| of " + ", ".join(KEYS) + " over the batch: "
              + "; ".join(f"{label}: {value:.1e}" for label, value in agree.items()) + ".", ""]
    text = "\n".join(lines)
    print(text)
    (ROOT / "benchmarks" / "results" / "native_batch.md").write_text(text)


if __name__ == "__main__":
    main()
