"""Benchmark: what recording a landing for rerun adds to the landing's wall time (target < 20 %).

In one process, side by side and interleaved: a full landing (``simulate(cfg, COND)``, reference
config) and ``record_landing`` of that landing to an .rrd file (default stride, 3D every 10
steps; plots every step; also at strides 50 and 1), repeated ``--runs`` times. Reported as
medians; the ratio is recording / landing, against both the landing's own ``wall_time`` (the stepping, as the CLI
reports it) and the whole ``simulate`` call (model build and initial state included). Two floors
are timed beside them: a recording stream to a file with nothing in it, and the same with only
the landing blueprint, which is rerun's fixed cost per recording before any data.
The one-off cost of importing rerun in a fresh process is measured separately (subprocesses),
since it is paid once per process, not per landing.

    python benchmarks/recording.py [--runs 9] [--condition cond1]

Writes a markdown section to benchmarks/results/recording.md.
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from rlv_mujoco import record  # noqa: E402
from rlv_mujoco.config import load_config  # noqa: E402
from rlv_mujoco.landing import simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _import_time(statement: str, runs: int) -> float:
    """Median wall time of a fresh interpreter running ``statement``."""
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", statement], check=True)
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def run(runs: int = 9, condition: str = "cond1") -> str:
    os.environ.pop("RERUN", None)
    cfg = load_config(ROOT / "configs" / "reference.toml")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "landing.rrd"
        # Warm-up: first rerun import and first recording stream are one-off costs.
        result = simulate(cfg, condition)
        record.record_landing(cfg, result, path)
        rr = record._rerun()

        def empty(blueprint):
            layout = record._landing_blueprint(rr.blueprint, cfg) if blueprint else None
            with record._stream(rr, Path(tmp) / "empty.rrd", layout):
                pass

        stepping, whole, recording, floor, floor_blueprint, stride50, stride1 = [], [], [], [], [], [], []
        for _ in range(runs):
            start = time.perf_counter()
            result = simulate(cfg, condition)
            whole.append(time.perf_counter() - start)
            stepping.append(result.wall_time)
            start = time.perf_counter()
            record.record_landing(cfg, result, path)
            recording.append(time.perf_counter() - start)
            start = time.perf_counter()
            empty(blueprint=False)
            floor.append(time.perf_counter() - start)
            start = time.perf_counter()
            empty(blueprint=True)
            floor_blueprint.append(time.perf_counter() - start)
            start = time.perf_counter()
            record.record_landing(cfg, result, Path(tmp) / "stride50.rrd", stride=50)
            stride50.append(time.perf_counter() - start)
            start = time.perf_counter()
            record.record_landing(cfg, result, Path(tmp) / "stride1.rrd", stride=1)
            stride1.append(time.perf_counter() - start)
        size = path.stat().st_size
        size50 = (Path(tmp) / "stride50.rrd").stat().st_size
        size1 = (Path(tmp) / "stride1.rrd").stat().st_size
        steps = len(result.trajectory.time)

    base = _import_time("import rlv_mujoco.landing", 5)
    with_rerun = _import_time("import rlv_mujoco.landing, rerun, rerun.blueprint", 5)

    med = {k: float(np.median(v)) for k, v in (("stepping", stepping), ("whole", whole),
                                                 ("recording", recording), ("floor", floor),
                                                 ("floor_blueprint", floor_blueprint),
                                                 ("stride50", stride50), ("stride1", stride1))}
    machine = f"{platform.machine()}, {os.cpu_count()} cores"
    date = subprocess.run(["date"], capture_output=True, text=True).stdout.strip()
    lines = [
        "## Recording a landing for rerun (benchmarks/recording.py)",
        "",
        f"Machine: {machine} (`uname -m`: {platform.machine()}, `nproc`: {os.cpu_count()}); {date}.",
        f"Reference config, {condition}, 1 s landing at dt = 2e-4 s ({steps} states); {runs} interleaved runs,",
        "medians. Recording = `record_landing(cfg, result, path)`: 14 time series at every step,",
        f"3D scene every {record.DEFAULT_STRIDE} steps ({len(record.frame_indices(steps, record.DEFAULT_STRIDE))} frames), "
        "written to a local .rrd. The leg positions come from the landing itself (MuJoCo's site",
        "positions, recorded by the stepping), so a recording does no kinematics of its own.",
        "",
        "| quantity | median | ratio to landing stepping | ratio to whole simulate() |",
        "|---|---:|---:|---:|",
        f"| landing, stepping (`result.wall_time`) | {med['stepping'] * 1e3:.1f} ms | 1 | |",
        f"| landing, whole `simulate()` call | {med['whole'] * 1e3:.1f} ms | | 1 |",
        f"| **record_landing (stride {record.DEFAULT_STRIDE})** | **{med['recording'] * 1e3:.1f} ms** | "
        f"**{med['recording'] / med['stepping']:.1%}** | **{med['recording'] / med['whole']:.1%}** |",
        f"| floor: an empty recording (stream, file, close) | {med['floor'] * 1e3:.1f} ms | "
        f"{med['floor'] / med['stepping']:.1%} | {med['floor'] / med['whole']:.1%} |",
        f"| floor: an empty recording with the landing blueprint | {med['floor_blueprint'] * 1e3:.1f} ms | "
        f"{med['floor_blueprint'] / med['stepping']:.1%} | {med['floor_blueprint'] / med['whole']:.1%} |",
        f"| record_landing, stride 50 | {med['stride50'] * 1e3:.1f} ms | "
        f"{med['stride50'] / med['stepping']:.1%} | {med['stride50'] / med['whole']:.1%} |",
        f"| record_landing, stride 1 (every step in 3D) | {med['stride1'] * 1e3:.1f} ms | "
        f"{med['stride1'] / med['stepping']:.1%} | {med['stride1'] / med['whole']:.1%} |",
        "",
        f"File size: {size / 1e6:.2f} MB at stride {record.DEFAULT_STRIDE}, {size50 / 1e6:.2f} MB at stride 50, "
        f"{size1 / 1e6:.2f} MB at stride 1.",
        "",
        f"One-off, per process: a fresh interpreter importing `rlv_mujoco.landing` takes {base * 1e3:.0f} ms,",
        f"and {with_rerun * 1e3:.0f} ms with `rerun` too: importing rerun costs {(with_rerun - base) * 1e3:.0f} ms once,",
        "which is why only rlv_mujoco.record imports it, inside its functions (a DOE worker never pays it).",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=9)
    parser.add_argument("--condition", default="cond1")
    args = parser.parse_args()
    text = run(args.runs, args.condition)
    out = ROOT / "benchmarks" / "results" / "recording.md"
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
