"""A Monte Carlo's memory and disk as it grows, and what Dask costs beside local workers.

    python benchmarks/montecarlo_scale.py                      # 10^4 and 10^5 landings, local vs Dask
    python benchmarks/montecarlo_scale.py --sizes 2000 20000 --compare 1000

Each size is `rlv montecarlo configs/reference.toml --samples N -j 2 --out DIR` as a user types
it; the peak memory of the driver (VmHWM) and of the whole process tree (the sum of the resident
sets of the driver and its workers, sampled every 0.2 s) are recorded with the store's size on
disk per landing, and the driver's own CPU seconds per landing (its serial work: planning,
receiving and storing each landing, the statistics), which bounds how many workers one driver
can feed. Then `--compare` landings on 2 local workers and on Dask (a `dask scheduler` and two
`dask worker --nthreads 1` on 127.0.0.1), alternated, `--repeats` times each: landings per second
of each, their ratio is the scheduler's cost. Writes benchmarks/results/montecarlo_scale.md
(then run benchmarks/assemble.py).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from machine import cpu_name  # benchmarks/machine.py, beside this script

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "montecarlo_scale.md"
CONFIG = ROOT / "configs" / "reference.toml"
ENV = {**os.environ, "RERUN": "off", "MPLBACKEND": "Agg"}


def _tree(pid: int) -> list[int]:
    """``pid`` and every process below it (Linux /proc)."""
    parents: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                ppid = int(Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(parents.get(p, []))
    return out


def _status_kb(pid: int, field: str) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


class Watch(threading.Thread):
    """Samples a process tree's resident memory; keeps the driver's own peak (VmHWM) and CPU."""

    def __init__(self, pid: int):
        super().__init__(daemon=True)
        self.pid, self.tree_peak, self.driver_peak, self.driver_cpu = pid, 0, 0, 0.0
        self.stopped = threading.Event()

    def run(self) -> None:
        tick = os.sysconf("SC_CLK_TCK")
        while not self.stopped.is_set():
            self.tree_peak = max(self.tree_peak, sum(_status_kb(p, "VmRSS") for p in _tree(self.pid)))
            self.driver_peak = max(self.driver_peak, _status_kb(self.pid, "VmHWM"))
            try:
                fields = Path(f"/proc/{self.pid}/stat").read_text().rsplit(")", 1)[1].split()
                self.driver_cpu = (int(fields[11]) + int(fields[12])) / tick  # utime + stime
            except (OSError, IndexError):
                pass
            self.stopped.wait(0.2)


def _montecarlo(out: Path, samples: int, *extra: str) -> dict:
    argv = [sys.executable, "-c", "from rlv_mujoco.cli import main; main()", "montecarlo", str(CONFIG),
            "--samples", str(samples), "--out", str(out), "--json", str(out.with_suffix(".json")), *extra]
    start = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=ENV)
    watch = Watch(proc.pid)
    watch.start()
    _, err = proc.communicate()
    watch.stopped.set()
    watch.join()
    if proc.returncode:
        raise SystemExit(f"montecarlo failed: {err.decode()[-2000:]}")
    wall = time.perf_counter() - start
    result = json.loads(out.with_suffix(".json").read_text())
    with sqlite3.connect(out / "montecarlo.sqlite") as db:
        stored = db.execute("SELECT COUNT(*) FROM results").fetchone()[0]
    files = {p.name: p.stat().st_size for p in out.iterdir() if p.is_file()}
    database = sum(v for k, v in files.items() if k.startswith("montecarlo.sqlite"))
    return {"samples": samples, "stored": stored, "wall": wall, "tree_peak_mb": watch.tree_peak / 1024,
            "driver_peak_mb": watch.driver_peak / 1024, "driver_cpu": watch.driver_cpu,
            "db_bytes": database, "csv_bytes": files.get("montecarlo.csv", 0), "failures": result["failures"]}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cluster() -> tuple[str, list[subprocess.Popen]]:
    dask = str(Path(sys.executable).with_name("dask"))
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], **quiet)]
    for i in range(2):
        procs.append(subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--nworkers", "1",
                                       "--no-dashboard", "--name", f"w{i}"], **quiet))
    from distributed import Client
    with Client(address, timeout=60) as client:
        client.wait_for_workers(2, timeout=120)
    return address, procs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000])
    parser.add_argument("--compare", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=None,
                        help="landing duration of the size runs (s; default the config's 1 s): memory and disk "
                             "per landing do not depend on it, the time to measure them does")
    args = parser.parse_args()
    sized = () if args.duration is None else ("--set", f"condition_space.duration={args.duration}")
    load_before = os.getloadavg()
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    rows, compare = [], {"local": [], "dask": []}
    with tempfile.TemporaryDirectory(prefix="rlv-mcscale-") as tmp:
        for n in args.sizes:
            rows.append(_montecarlo(Path(tmp) / f"n{n}", n, "-j", "2", *sized))
            print(rows[-1], flush=True)
        if args.compare:
            address, procs = _cluster()
            try:
                for r in range(args.repeats):
                    for backend, extra in (("local", ("-j", "2")), ("dask", ("--scheduler", address))):
                        got = _montecarlo(Path(tmp) / f"{backend}{r}", args.compare, *extra)
                        compare[backend].append(got)
                        print(backend, got, flush=True)
            finally:
                for proc in reversed(procs):
                    proc.kill()
                    proc.wait()
    load_after = os.getloadavg()
    length = "1 s landings" if args.duration is None else \
        f"landings of {args.duration:g} s, `--set condition_space.duration={args.duration:g}`: a row is the same size"
    lines = ["## A Monte Carlo at scale: memory, disk, and Dask beside local workers (benchmarks/montecarlo_scale.py, issue 24)", "",
             f"Machine: {platform.machine()}, {cpu_name()}, {os.cpu_count()} cores; {stamp}; load average "
             f"{load_before[0]:.2f} before, {load_after[0]:.2f} after. `rlv montecarlo configs/reference.toml -j 2` "
             f"({length}), each size in a fresh directory.", "",
             "| landings | wall | peak memory, driver | peak memory, driver + workers | driver CPU per landing | store on disk per landing | CSV per landing |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['samples']:,} | {r['wall']:.0f} s | {r['driver_peak_mb']:.0f} MB | {r['tree_peak_mb']:.0f} MB | "
                     f"{1e3 * r['driver_cpu'] / r['samples']:.2f} ms | {r['db_bytes'] / r['samples'] / 1024:.2f} kB | "
                     f"{r['csv_bytes'] / r['samples'] / 1024:.2f} kB |")
    if len(rows) >= 2:
        a, b = rows[0], rows[-1]
        lines += ["", f"From {a['samples']:,} to {b['samples']:,} landings ({b['samples'] / a['samples']:.0f}x) the driver's "
                  f"peak memory went from {a['driver_peak_mb']:.0f} to {b['driver_peak_mb']:.0f} MB "
                  f"({b['driver_peak_mb'] / a['driver_peak_mb']:.2f}x)."]
    if args.compare:
        rate = {k: [v["samples"] / v["wall"] for v in runs] for k, runs in compare.items()}
        med = {k: statistics.median(v) for k, v in rate.items()}
        cpu = {k: statistics.median([1e3 * v["driver_cpu"] / v["samples"] for v in runs]) for k, runs in compare.items()}
        lines += ["", f"{args.compare} landings of 1 s, alternated, {args.repeats} runs each, the same 2 cores "
                  "(wall time of the whole command, start-up included):", "",
                  "| backend | landings/s (median) | runs | driver CPU per landing |", "| --- | --- | --- | --- |",
                  f"| 2 local worker processes | {med['local']:.1f} | {', '.join(f'{x:.1f}' for x in rate['local'])} | {cpu['local']:.2f} ms |",
                  f"| Dask: scheduler + 2 workers on 127.0.0.1 | {med['dask']:.1f} | {', '.join(f'{x:.1f}' for x in rate['dask'])} | {cpu['dask']:.2f} ms |",
                  "", f"Dask / local: {med['dask'] / med['local']:.3f}x the landings per second."]
    RESULTS.write_text("\n".join(lines) + "\n")
    print(RESULTS.read_text())


if __name__ == "__main__":
    main()
