"""On paper, from measured costs: the robust stage and a 10^6-landing Monte Carlo on 100 Dask workers.

    python benchmarks/cluster_paper.py [--landings 300] [--driver-landings 4000]

Measured here, on this machine:
- a worker's CPU per landing: dispersed 1 s landings of the reference, in this process;
- the driver's CPU per landing, and the scheduler's per task, when a Monte Carlo runs through a
  real `dask scheduler` and two `dask worker` processes on 127.0.0.1 with landings that cost
  nothing (each replays one real landing's row): what is left is the driver's own work (planning,
  queueing, receiving, storing, summarising) and the scheduler's;
- the robust stage's landings: every search, Monte Carlo and subset simulation of the committed
  studies (docs/reproduction/robust.json, docs/reproduction/pin4/robust.json), and its batches
  that must finish before the next starts (a CMA-ES generation's two phases, each round's full
  set, each Monte Carlo, each subset level).
Then, for W workers: throughput = min(W / worker CPU, 1 / driver CPU, landings per task /
scheduler CPU per task); a part's time = its landings / throughput + its serial batches x one
landing's time (the batch's last landing is waited for). Writes benchmarks/results/cluster_paper.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import cpu_name  # noqa: E402  (benchmarks/machine.py)
from montecarlo_scale import _cluster  # noqa: E402
from replay import ROW_FILE, replay_landing  # noqa: E402

from rlv_mujoco.config import load_config  # noqa: E402
from rlv_mujoco.execution import Executor  # noqa: E402
from rlv_mujoco.robust import cmaes, montecarlo as mc  # noqa: E402
from rlv_mujoco.robust.dispersion import sample_conditions  # noqa: E402
from rlv_mujoco.conditions import run_one  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "cluster_paper.md"
CONFIG = ROOT / "configs" / "reference.toml"
WORKERS = 100


def worker_cpu(cfg, n: int) -> float:
    conditions = sample_conditions(cfg.dispersion, n, seed=11)
    start = time.process_time()
    for c in conditions:
        run_one(dict(cfg.raw), {**c, "name": "mc", "source": "dispersion"})
    return (time.process_time() - start) / n


def _cpu_of(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def driver_cpu(cfg, n: int) -> tuple[float, float, float]:
    """(driver CPU per landing, scheduler CPU per task, landings per task) through a real cluster."""
    row = mc.evaluate_landing(dict(cfg.raw), dict(sample_conditions(cfg.dispersion, 1, seed=11)[0],
                                                   duration=1.0), ["dispersed"])[0]
    ROW_FILE.write_text(json.dumps(row))
    address, procs = _cluster()
    try:
        scheduler = procs[0].pid
        with tempfile.TemporaryDirectory() as out, Executor(scheduler=address) as executor:
            executor.client().upload_file(str(Path(__file__).with_name("replay.py")))  # replay_landing, for the workers
            sched0, start = _cpu_of(scheduler), time.process_time()
            mc.run_montecarlo(cfg, n, out_dir=out, executor=executor, evaluator=replay_landing)
            driver = (time.process_time() - start) / n
            sched = _cpu_of(scheduler) - sched0
        per_task = max(1, min(4, n // (4 * 2)))  # evaluate_into's batch size on 2 workers
        return driver, sched / (n / per_task), per_task
    finally:
        for proc in reversed(procs):
            proc.kill()
            proc.wait()


def stage_parts(path: Path) -> dict:
    """The robust stage of a committed study: its landings and its serial batches, by part."""
    r = json.loads(path.read_text())
    settings = r["settings"]
    search = settings["search"]
    parts = {"search": [0, 0], "Monte Carlos": [0, 0], "subset simulation": [0, 0]}
    popsize = search.get("popsize") or cmaes.default_popsize(len(r["baseline"]["design"]))
    for s in r["searches"]:
        parts["search"][0] += s["landings"]
        for rnd in s["rounds"]:
            generations = max(1, -(-rnd["evaluations"] // popsize))
            parts["search"][1] += 2 * generations + 2  # each generation's two phases; the round's full sets
    mcs = [r["baseline"]["montecarlo"], r["start"]["montecarlo"]] + [a["acceptance"] for a in r["attempts"]]
    parts["Monte Carlos"] = [sum(m["samples"] for m in mcs if m), len([m for m in mcs if m])]
    for est in (r["baseline"].get("estimate"), r["final"].get("estimate")):
        if est:
            parts["subset simulation"][0] += est["landings"]
            parts["subset simulation"][1] += len(est.get("probabilities", [])) + 1
    return parts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--landings", type=int, default=300)
    parser.add_argument("--driver-landings", type=int, default=4000)
    args = parser.parse_args()
    cfg = load_config(CONFIG)
    stamp, load = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), os.getloadavg()[0]
    cpu = statistics.median(worker_cpu(cfg, args.landings // 3) for _ in range(3))
    driver, sched, per_task = driver_cpu(cfg, args.driver_landings)
    ceilings = {"workers": WORKERS / cpu, "driver": 1.0 / driver, "scheduler": per_task / sched}
    rate = min(ceilings.values())
    bound = min(ceilings, key=ceilings.get)
    lines = ["## On paper: the robust stage and 10^6 landings on 100 Dask workers (benchmarks/cluster_paper.py, issue 24)", "",
             f"Machine: {platform.machine()}, {cpu_name()}, {os.cpu_count()} cores; {stamp}; load average {load:.2f}.", "",
             "| measured | value |", "| --- | --- |",
             f"| a worker's CPU per 1 s reference landing (median of 3 x {args.landings // 3} dispersed landings) | {1e3 * cpu:.1f} ms |",
             f"| the driver's CPU per landing, Monte Carlo of {args.driver_landings} through a real scheduler and 2 workers (landings replayed: the driver's own work) | {1e3 * driver:.3f} ms |",
             f"| the scheduler's CPU per task ({per_task} landings a task) | {1e3 * sched:.2f} ms |", "",
             f"With {WORKERS} workers: the workers could land {ceilings['workers']:.0f} landings/s, one driver store "
             f"{ceilings['driver']:.0f}/s, the scheduler hand out {ceilings['scheduler']:.0f}/s: the {bound} bounds it at "
             f"{rate:.0f} landings/s ({rate * cpu / WORKERS:.0%} of the workers busy).", "",
             f"- A Monte Carlo of 10^6 landings: {1e6 / rate / 60:.1f} min on {WORKERS} workers "
             f"(against {1e6 * cpu / 2 / 3600:.1f} h on this machine's 2 cores, from the same CPU per landing).", ""]
    lines += ["| study | part | landings | serial batches | on 100 workers | on 2 cores |", "| --- | --- | --- | --- | --- | --- |"]
    for label, path in (("fixed orifice", ROOT / "docs/reproduction/robust.json"),
                        ("4-point pin", ROOT / "docs/reproduction/pin4/robust.json")):
        total_cluster = total_local = 0.0
        for part, (landings, serial) in stage_parts(path).items():
            cluster = landings / rate + serial * cpu
            local = landings * cpu / 2
            total_cluster, total_local = total_cluster + cluster, total_local + local
            lines.append(f"| {label} | {part} | {landings:,} | {serial} | {cluster:.0f} s | {local / 60:.1f} min |")
        lines.append(f"| {label} | the robust stage | | | {total_cluster / 60:.1f} min | {total_local / 60:.1f} min |")
    lines += ["", "The landings are the committed studies' own (every search, Monte Carlo and subset simulation "
              "of their robust.json, tightenings included); a serial batch costs one landing's time more "
              "(its last landing is waited for). The CO and the fits are not landings: they run on the "
              "driver's machine as they do today (docs/reproduction/report.md, its Time section)."]
    RESULTS.write_text("\n".join(lines) + "\n")
    print(RESULTS.read_text())


if __name__ == "__main__":
    main()
