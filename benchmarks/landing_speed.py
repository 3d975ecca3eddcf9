"""CPU time of a 1 s cond1 landing against MuJoCo's bare stepping of the same compiled model, and
the same against an earlier revision, side by side.

Run: python benchmarks/landing_speed.py [--repeats 15] [--against REV] [--rounds 5]
Writes benchmarks/results/landing.md (then python benchmarks/assemble.py).

Each repeat, in one process: bare stepping (the landing's model and initial state, mj_step for the
same 5000 steps, no callbacks, no records), then the landing (simulate(cfg, "cond1"), compiled
laws, the default), record=False (what a DOE pays) and record=True (the CLI's default), timed
three ways:

- the stepping: callback_model._advance, mj_step with the laws and their per-step records;
- the loop: callback_model._run, the stepping and the verdict (settled or tipped), what the
  landing's wall_time measures;
- the whole simulate() call: model build, initial state, loop, trajectory, energy budget and
  responses: what a user pays for a landing.

Every ratio is the landing over the bare stepping of the same repeat (same process, same moment),
median over repeats. CPU time is time.process_time with BLAS on one thread (a DOE worker's
setting), so no idle BLAS thread is counted. With ``--against REV`` the revision is exported
and built (its own native/laws.c) in a temporary directory and the two trees run alternately
in worker processes, ``--rounds`` rounds of ``--repeats`` repeats each.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("bare", "stepping", "loop", "whole", "stepping_rec", "loop_rec", "whole_rec")


def measure(repeats: int, condition: str = "cond1") -> dict[str, list[float]]:
    """``repeats`` alternated repeats of bare stepping and the landing in this process (whatever
    rlv_mujoco this interpreter imports)."""
    import mujoco

    from rlv_mujoco import callback_model
    from rlv_mujoco.config import load_config
    from rlv_mujoco.landing import initial_state, simulate
    from rlv_mujoco.vehicle import TIMESTEP, build

    cfg = load_config(ROOT / "configs" / "reference.toml")
    cond = cfg.condition(condition)
    steps = int(round(cond.duration / TIMESTEP))
    spent = {"stepping": 0.0, "loop": 0.0}
    advance, run = callback_model._advance, callback_model._run

    def timed(key, function):
        def wrapper(*args, **kwargs):
            start = time.process_time()
            try:
                return function(*args, **kwargs)
            finally:
                spent[key] += time.process_time() - start
        return wrapper

    callback_model._advance, callback_model._run = timed("stepping", advance), timed("loop", run)

    def bare() -> float:
        vm = build(cfg, cond)
        data = initial_state(vm, cfg, cond)
        start = time.process_time()
        mujoco.mj_step(vm.model, data, nstep=steps)
        return time.process_time() - start

    def landing(record: bool) -> tuple[float, float, float]:
        spent.update(stepping=0.0, loop=0.0)
        start = time.process_time()
        result = simulate(cfg, condition, record=record)
        whole = time.process_time() - start
        if result.sim_time != cond.duration:  # the comparison needs the same 5000 steps
            raise SystemExit(f"{condition} was extended to {result.sim_time} s")
        return spent["stepping"], spent["loop"], whole

    bare(), landing(False)  # warm up
    out: dict[str, list[float]] = {k: [] for k in KEYS}
    for _ in range(repeats):
        out["bare"].append(bare())
        for suffix, record in (("", False), ("_rec", True)):
            for key, value in zip(("stepping", "loop", "whole"), landing(record)):
                out[key + suffix].append(value)
    out["mujoco"] = [mujoco.__version__]
    return out


def _build_revision(rev: str, into: Path) -> Path:
    """``rev`` exported into ``into`` with its compiled laws built there."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    subprocess.run([sys.executable, "setup.py", "build_ext", "--inplace"], cwd=into, check=True,
                   capture_output=True)
    return into


def _worker(tree: Path, repeats: int, condition: str) -> dict[str, list[float]]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run([sys.executable, __file__, "--worker", "--repeats", str(repeats), "--condition", condition],
                          env=env, check=True, capture_output=True, text=True)
    return json.loads(done.stdout)


def _ratios(runs: dict[str, list[float]], key: str) -> list[float]:
    return [v / b for v, b in zip(runs[key], runs["bare"])]


def _table(columns: dict[str, dict[str, list[float]]]) -> list[str]:
    med = statistics.median
    names = list(columns)
    lines = ["| what | " + " | ".join(f"{n}: median CPU | {n}: / bare stepping" for n in names) + " |",
             "| --- | " + " | ".join("---: | ---:" for _ in names) + " |"]
    rows = [("bare stepping, same model, no callbacks (5000 steps)", "bare"),
            ("stepping: mj_step with the compiled laws and their records", "stepping"),
            ("loop: the stepping and the verdict (the landing's wall_time)", "loop"),
            ("**whole simulate() call**, record=False (a DOE's landing)", "whole"),
            ("stepping, record=True (also A, B, C of every leg each step)", "stepping_rec"),
            ("loop, record=True", "loop_rec"),
            ("whole simulate() call, record=True (the CLI's default)", "whole_rec")]
    for label, key in rows:
        cells = []
        for n in names:
            runs = columns[n]
            ratio = "1" if key == "bare" else (
                f"{med(_ratios(runs, key)):.3f}x ({min(_ratios(runs, key)):.2f}-{max(_ratios(runs, key)):.2f})")
            cells.append(f"{1e3 * med(runs[key]):.2f} ms | {ratio}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--against", default=None, help="an earlier revision to measure side by side")
    parser.add_argument("--condition", default="cond1")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(measure(args.repeats, args.condition)))
        return
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from machine import cpu_name  # benchmarks/machine.py, beside this script

    load_before = os.getloadavg()
    start = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "rlv_mujoco"], capture_output=True,
                           text=True).stdout.strip()
    this = f"this tree ({head}{' + changes' if dirty else ''})"
    if args.against is None:
        columns = {this: measure(args.repeats, args.condition)}
        rounds = 1
    else:
        with tempfile.TemporaryDirectory() as tmp:
            old = _build_revision(args.against, Path(tmp))
            label = f"{args.against}"
            columns = {label: {}, this: {}}
            for r in range(args.rounds):
                for name, tree in ((label, old), (this, ROOT)) if r % 2 == 0 else ((this, ROOT), (label, old)):
                    got = _worker(tree, args.repeats, args.condition)
                    for key, values in got.items():
                        columns[name].setdefault(key, []).extend(values)
                    print(f"round {r + 1}: {name} whole/bare {statistics.median(_ratios(got, 'whole')):.3f}x",
                          flush=True)
        rounds = args.rounds
    load_after = os.getloadavg()
    mujoco_version = next(iter(columns.values()))["mujoco"][0]
    repeats = len(next(iter(columns.values()))["bare"])
    lines = [
        "## Landing speed (benchmarks/landing_speed.py; issues 2 and 24)",
        "",
        f"Machine: {platform.machine()}, {cpu_name()}, {os.cpu_count()} cores, shared (load average "
        f"{load_before[0]:.1f} before, {load_after[0]:.1f} after); mujoco {mujoco_version}; {start}. Reference "
        f"{args.condition}, 1 s at dt = 2e-4 s (5000 steps, not extended); {repeats} repeats"
        + (f" ({rounds} alternated rounds of {args.repeats} in worker processes, one per tree)" if rounds > 1 else "")
        + ". CPU time (time.process_time, BLAS on one thread); each ratio is the landing over the bare "
        "stepping of the same repeat, median (range).",
        "",
        *_table({k: {kk: vv for kk, vv in v.items() if kk != "mujoco"} for k, v in columns.items()}),
        "",
    ]
    text = "\n".join(lines)
    print(text)
    (ROOT / "benchmarks" / "results" / "landing.md").write_text(text)


if __name__ == "__main__":
    main()
