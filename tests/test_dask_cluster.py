"""The whole study on a real Dask cluster: a `dask scheduler` and two `dask worker` processes on
127.0.0.1, and `rlv reproduce --quick --scheduler ADDRESS` (the robust stage included) giving the
numbers the same command gives on local workers, with one worker killed in the middle."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from test_hostile import _children  # noqa: E402  (the processes below a pid, from /proc)

distributed = pytest.importorskip("distributed")

DASK = Path(sys.executable).with_name("dask")
# The quick study at the sizes the other study tests use, with its robust stage and a validation.
SIZES = ["--quick", "--samples", "26", "--validate", "4", "--evals", "60", "-j", "2"]
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster():
    """A scheduler and two single-threaded workers (each under its nanny, as `dask worker` runs)."""
    if not DASK.exists():
        pytest.skip("the dask command line is not installed")
    address = f"tcp://127.0.0.1:{_free_port()}"
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    procs = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1],
                               "--no-dashboard"], **quiet)]
    try:
        for i in range(2):
            procs.append(subprocess.Popen([str(DASK), "worker", address, "--nthreads", "1", "--nworkers", "1",
                                           "--no-dashboard", "--name", f"w{i}"], **quiet))
        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        yield address, procs[1:]
    finally:
        for proc in reversed(procs):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait()


def _reproduce(config: Path, out: Path, *extra: str) -> subprocess.Popen:
    argv = [sys.executable, "-c", "from rlv_mujoco.cli import app; app()", "reproduce", str(config), "--out", str(out),
            *SIZES, *extra, "--json", str(out.with_suffix(".json"))]
    return subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env={**os.environ, "RERUN": "off"})


def _numbers(report: str) -> list[str]:
    """The report without what may differ between two runs of one study: the columns and lines of
    wall time, the section of times, dates and the machine."""
    lines, skip_columns = [], []
    for line in report.split("## Time")[0].splitlines():
        if line.startswith("|"):
            cells = line.strip("|").split("|")
            if any("time" in c.lower() for c in cells):  # a table's header: its time columns
                skip_columns = [i for i, c in enumerate(cells) if "time" in c.lower()]
            line = "|".join(c for i, c in enumerate(cells) if i not in skip_columns)
        else:
            skip_columns = []
            if re.search(r"\d+(\.\d+)? ?s\b|UTC|\d{4}-\d\d-\d\d", line):
                continue
        lines.append(line)
    return lines


def _robust_landings(out: Path) -> int:
    total = 0
    for store in (out / "robust").glob("*/montecarlo.sqlite"):
        try:
            with sqlite3.connect(store, timeout=1) as db:
                total += db.execute("SELECT COUNT(*) FROM results").fetchone()[0]
        except sqlite3.Error:  # not made yet, or being written
            pass
    return total


@linux_only
def test_reproduce_on_a_dask_cluster_gives_the_local_numbers_with_a_worker_killed(cluster, reference_path, tmp_path):
    address, worker_procs = cluster
    local = _reproduce(reference_path, tmp_path / "local")
    _, err = local.communicate(timeout=1800)
    assert local.returncode == 0, err.decode()[-3000:]

    remote = _reproduce(reference_path, tmp_path / "dask", "--scheduler", address)
    try:
        deadline = time.monotonic() + 1200
        # kill one worker process (its nanny starts another) once the robust stage's Monte Carlos run
        while _robust_landings(tmp_path / "dask") < 20 and remote.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert remote.poll() is None, "the study ended before the test could kill a worker"
        victims = [pid for pid in _children(worker_procs[0].pid)
                   if "spawn_main" in Path(f"/proc/{pid}/cmdline").read_text()]  # the worker under its nanny
        assert victims, "no worker process under the first nanny"
        for pid in victims:
            os.kill(pid, signal.SIGKILL)
        _, err = remote.communicate(timeout=1800)
    finally:
        if remote.poll() is None:
            remote.kill()
    assert remote.returncode == 0, err.decode()[-3000:]

    a = json.loads((tmp_path / "local.json").read_text())
    b = json.loads((tmp_path / "dask.json").read_text())
    # the robust stage's landings: every one stored once, the same count and the same result
    assert b["robust"]["landings"] == a["robust"]["landings"]
    assert b["robust"]["final"]["design"] == a["robust"]["final"]["design"]
    assert b["robust"]["final"]["montecarlo"]["failures"] == a["robust"]["final"]["montecarlo"]["failures"]
    for algorithm in ("amga", "nsga2"):
        assert b["studies"][algorithm]["comparison"] == a["studies"][algorithm]["comparison"]
    assert b["doe"]["counts"] == a["doe"]["counts"] and b["fit"]["responses"] == a["fit"]["responses"]
    assert {k: v for k, v in b["fit"]["validation"].items() if k != "dir"} == \
        {k: v for k, v in a["fit"]["validation"].items() if k != "dir"}
    local_report = (tmp_path / "local" / "report.md").read_text()
    dask_report = (tmp_path / "dask" / "report.md").read_text().replace(str(tmp_path / "dask"), str(tmp_path / "local"))
    assert _numbers(dask_report) == _numbers(local_report)
