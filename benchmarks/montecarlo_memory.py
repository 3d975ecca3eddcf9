"""A Monte Carlo driver's peak memory against its size, up to 10^6 landings, in minutes.

    python benchmarks/montecarlo_memory.py [--sizes 10000 100000 1000000]

The driver of `rlv montecarlo` (planning, queueing, storing, summarising) with landings that cost
nothing: each replays one real landing's stored row for its own condition (benchmarks/replay.py),
in the driver's process (one worker), so that sizes a real run would take hours for are reached
in minutes. Each size runs in a fresh process; its peak resident memory (ru_maxrss) and its CPU
per landing are recorded, with the store's size on disk. Writes benchmarks/results/montecarlo_memory.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import cpu_name  # benchmarks/machine.py, beside this script

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "montecarlo_memory.md"

CHILD = r"""
import json, resource, sys, time
sys.path.insert(0, sys.argv[3])
from replay import ROW_FILE, replay_landing
from rlv_mujoco.config import load_config
from rlv_mujoco.robust import montecarlo as mc
cfg = load_config(sys.argv[2])
if not ROW_FILE.exists():
    from rlv_mujoco.robust.dispersion import sample_conditions
    point = dict(sample_conditions(cfg.dispersion, 1, seed=11)[0], duration=1.0)
    ROW_FILE.write_text(json.dumps(mc.evaluate_landing(dict(cfg.raw), point, ["dispersed"])[0]))
n, out = int(sys.argv[1]), sys.argv[4]
start = time.process_time()
result = mc.run_montecarlo(cfg, n, out_dir=out, evaluator=replay_landing)
print(json.dumps({"cpu": time.process_time() - start, "peak_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "samples": result.samples, "failures": result.failures, "records": len(result.records)}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    args = parser.parse_args()
    stamp, load = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), os.getloadavg()[0]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    rows = []
    with tempfile.TemporaryDirectory(prefix="rlv-mcmem-") as tmp:
        for n in args.sizes:
            out = Path(tmp) / f"n{n}"
            got = subprocess.run([sys.executable, "-c", CHILD, str(n), str(ROOT / "configs" / "reference.toml"),
                                  str(Path(__file__).parent), str(out)], capture_output=True, text=True, check=True,
                                 env={**os.environ, "RERUN": "off"})
            data = json.loads(got.stdout.strip().splitlines()[-1])
            data["db"] = sum(p.stat().st_size for p in out.glob("montecarlo.sqlite*"))
            data["csv"] = (out / "montecarlo.csv").stat().st_size if (out / "montecarlo.csv").exists() else 0
            rows.append(data)
            print(n, data, flush=True)
    lines = ["## A Monte Carlo driver's memory up to 10^6 landings (benchmarks/montecarlo_memory.py, issue 24)", "",
             f"Machine: {platform.machine()}, {cpu_name()}, {os.cpu_count()} cores; {stamp}; load average {load:.2f}; "
             f"code {commit}. The driver of `rlv montecarlo` with landings replayed (one real landing's row for each "
             "condition, in the driver's process), each size in a fresh process.", "",
             "| landings | peak memory of the driver | its CPU per landing | store on disk per landing | CSV per landing | rows kept in the result |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        n = r["samples"]
        lines.append(f"| {n:,} | {r['peak_kb'] / 1024:.0f} MB | {1e3 * r['cpu'] / n:.3f} ms | {r['db'] / n / 1024:.2f} kB | "
                     f"{r['csv'] / n / 1024:.2f} kB | {r['records']:,} |")
    a, b = rows[0], rows[-1]
    lines += ["", f"From {a['samples']:,} to {b['samples']:,} landings the peak memory went from {a['peak_kb'] / 1024:.0f} to "
              f"{b['peak_kb'] / 1024:.0f} MB: the plan is drawn 10^4 landings at a time and the statistics read in one pass; "
              "what grows is bounded (the result's rows up to 10^4 landings, the influence ranking's "
              "12 numbers a landing up to 10^5)."]
    RESULTS.write_text("\n".join(lines) + "\n")
    print(RESULTS.read_text())


if __name__ == "__main__":
    main()
