"""Wall time of `rlv reproduce`, step by step (issue 8: under 15 minutes on the 2-core machine).

    python benchmarks/reproduce_time.py --out DIR [--quick] [--no-robust] [--workers K] [--results FILE]

Runs :func:`rlv_mujoco.study.pipeline.reproduce` into DIR (resuming whatever DIR already holds: steps
reused from an earlier run are listed as such and their time is that run's, read from their
JSON) and appends a markdown section to FILE (default benchmarks/results/reproduce.md) with the
machine, date, load average and the time of each step.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import time
from pathlib import Path

from rlv_mujoco import study
from rlv_mujoco.config import load_config
from rlv_mujoco.study.results import FULL, QUICK
from rlv_mujoco.study.pipeline import reproduce
from rlv_mujoco.study.results import ROBUST_FULL, ROBUST_QUICK

ROOT = Path(__file__).resolve().parents[1]


def _step_time(out_dir: Path, name: str):
    path = out_dir / name
    if not path.is_file():
        return None
    return json.loads(path.read_text()).get("step_wall_time")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default=str(ROOT / "configs" / "reference.toml"))
    parser.add_argument("--out", required=True)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--results", default=str(ROOT / "benchmarks" / "results" / "reproduce.md"))
    parser.add_argument("--label", default="")
    parser.add_argument("--no-robust", action="store_true", help="without the robust stage")
    args = parser.parse_args()

    cfg = load_config(args.config)
    settings = QUICK if args.quick else FULL
    out_dir = Path(args.out)
    load_start = os.getloadavg()
    date = time.strftime("%a %b %d %H:%M:%S %Z %Y")
    start = time.perf_counter()
    robust = None if args.no_robust else (ROBUST_QUICK if args.quick else ROBUST_FULL)
    summary = reproduce(cfg, out_dir, settings=settings, workers=args.workers, robust=robust,
                        log=lambda message: print(message, flush=True))
    total = time.perf_counter() - start
    load_end = os.getloadavg()

    reused = set(summary.reused)
    rows = []
    files = {"baseline": study.BASELINE, "all_at_once": study.ALL_AT_ONCE}
    for algorithm in study.ALGORITHMS:
        files[f"co_{algorithm}"] = study.optimum_file(algorithm)
        files[f"verify_{algorithm}"] = study.verification_file(algorithm)
    for step, seconds in summary.timings.items():
        if step == "total":
            continue
        note = "computed now"
        if step == "doe" and study.DOE in reused:
            note = "reused (DOE already complete)"
        elif step == "fit" and study.SURROGATES + ".json" in reused:
            note = "reused (surrogates already fitted)"
        elif step in files and files[step] in reused:
            earlier = _step_time(out_dir, files[step])
            note = f"reused; the earlier run took {earlier:.1f} s" if earlier else "reused"
        rows.append(f"| {step} | {seconds:.1f} | {note} |")

    machine = subprocess.run(["uname", "-m"], capture_output=True, text=True).stdout.strip()
    # nproc honours OMP_NUM_THREADS (often set to 1 for BLAS): ask without it
    clean = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "OMP_THREAD_LIMIT")}
    nproc = subprocess.run(["nproc"], capture_output=True, text=True, env=clean).stdout.strip()
    s = summary.settings.to_dict()
    text = [
        f"## `rlv reproduce` wall time{(' - ' + args.label) if args.label else ''}",
        "",
        f"Machine `{machine}`, nproc {nproc}, Python {platform.python_version()}; {date}. "
        f"Load average at start {load_start[0]:.2f} {load_start[1]:.2f} {load_start[2]:.2f}, "
        f"at the end {load_end[0]:.2f} {load_end[1]:.2f} {load_end[2]:.2f} (shared machine).",
        f"Settings: {'quick' if s['quick'] else 'full'}: {s['samples']} DOE samples, validate "
        f"{s['validate']}, CO {s['co_evals']} system evaluations x 2 algorithms (population "
        f"{s['pop_size']}, ASA {s['asa_evals']} + {s['asa_polish']}), all-at-once {s['aao_evals']}; "
        f"robust stage: {'none' if robust is None else robust.to_dict()}; "
        f"{args.workers} workers; directory `{out_dir}`.",
        "",
        "| step | wall time (s) | note |",
        "|---|---|---|",
        *rows,
        f"| **total of this run** | **{total:.1f}** | |",
        "",
    ]
    results = Path(args.results)
    results.parent.mkdir(parents=True, exist_ok=True)
    with open(results, "a") as handle:
        handle.write("\n".join(text) + "\n")
    print("\n".join(text))


if __name__ == "__main__":
    main()
