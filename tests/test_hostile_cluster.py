"""Hostile input to the execution layer and the streaming Monte Carlo (rlv_mujoco/execution.py,
rlv_mujoco/robust/montecarlo.py, docs/cluster.md): bad --scheduler values, worker counts and
sample counts, no Dask installed, Monte Carlo stores extended, shrunk and edited by hand, a
store of another seed or design, Ctrl-C and a killed worker in the middle of a run.

Every refusal must be one line on stderr starting with "error: ", exit status 2, no traceback;
every store edited by hand must be refused in one line or have the edited landings landed
again, so that the numbers are those of an untouched store.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rlv_mujoco.cli import app

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "configs" / "reference.toml"
CLI = [sys.executable, "-c", "from rlv_mujoco.cli import app; app()"]
SHORT = ["--set", "conditions.cond1.duration=0.05", "--set", "conditions.cond2.duration=0.05"]
MC_SHORT = ["--set", "condition_space.duration=0.05"]
MONTECARLO = ["montecarlo", str(REFERENCE), *MC_SHORT]
KEYS = ("samples", "failures", "p_fail", "p_fail_upper", "modes", "worst", "worst_runs", "influence", "verdict")


def _one_line(result, fragment: str, status: int = 2) -> str:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.exit_code == status, (result.exception, result.stderr, result.stdout[-2000:])
    assert not isinstance(result.exception, Exception) or isinstance(result.exception, SystemExit), result.exception
    assert "Traceback" not in result.output
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert fragment in lines[0], lines[0]
    return lines[0]


def _invoke(args: list) -> object:
    return CliRunner().invoke(app, [str(a) for a in args])


def _montecarlo(out: Path, samples: int, *extra) -> dict:
    """A Monte Carlo in this process (-j 1); its JSON summary."""
    summary = out.parent / f"{out.name}-{samples}-{time.monotonic_ns()}.json"
    result = _invoke([*MONTECARLO, "-j", "1", "--out", out, "--samples", samples, "--json", summary, *extra])
    assert result.exit_code == 0, (result.exception, result.stderr)
    assert "Traceback" not in result.output and result.stderr.strip() == "", result.stderr
    return json.loads(summary.read_text())


def _same(a: dict, b: dict) -> None:
    assert {k: a[k] for k in KEYS} == {k: b[k] for k in KEYS}


def _rows(out: Path) -> tuple[int, int, int]:
    with sqlite3.connect(out / "montecarlo.sqlite") as db:
        return db.execute("SELECT count(*), count(DISTINCT sample), coalesce(max(sample), -1) FROM results").fetchone()


def _edit(src: Path, dst: Path, sql: str) -> Path:
    shutil.copytree(src, dst)
    db = sqlite3.connect(dst / "montecarlo.sqlite")
    with db:
        db.executescript(sql)
    db.close()
    return dst


# --- refused before any work ---------------------------------------------------------------------

REFUSED = [
    (["--scheduler", ""], "--scheduler: expected 'local' or an address like tcp://host:8786"),
    (["--scheduler", "   "], "--scheduler: expected 'local' or an address like tcp://host:8786"),
    (["--scheduler", "local", "-j", "0"], "--workers: must be a whole number >= 1, got 0"),
    (["--scheduler", "local", "-j", "-1"], "--workers: must be a whole number >= 1, got -1"),
    (["--scheduler", "local", "-j", "1000"], "--workers: at most"),
    (["--scheduler", "tcp://127.0.0.1:9", "-j", "0"], "--workers: must be a whole number >= 1, got 0"),
    (["--samples", "100000001"], "--samples: a Monte Carlo takes at most 100000000 landings, got 100000001"),
    (["--samples", "0"], "--samples: must be a whole number >= 1, got 0"),
    (["--samples", "-5"], "--samples: must be a whole number >= 1, got -5"),
    (["--samples", "3", "--seed", "-1"], "--seed: must be >= 0, got -1"),
]


@pytest.mark.parametrize("extra, fragment", REFUSED, ids=[" ".join(c[0]) or "empty" for c in REFUSED])
def test_montecarlo_refuses_in_one_line(tmp_path, extra, fragment):
    args = [*MONTECARLO, *(["--samples", "3"] if "--samples" not in extra else []), *extra]
    result = _invoke([*args, "--out", tmp_path / "mc"])
    _one_line(result, fragment)
    assert result.stdout.strip() == ""
    assert not (tmp_path / "mc").exists()  # nothing made


@pytest.fixture(scope="module")
def small_doe(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cluster_doe") / "doe"
    result = _invoke(["doe", REFERENCE, "--samples", "4", "--out", out, "-j", "1", *SHORT])
    assert result.exit_code == 0, result.stderr
    return out


def _commands(tmp: Path, doe: Path) -> dict[str, list]:
    return {
        "montecarlo": [*MONTECARLO, "--samples", "3"],
        "doe": ["doe", REFERENCE, "--samples", "3", "--out", tmp / "doe", *SHORT],
        "conditions": ["conditions", REFERENCE, "--samples", "2", "--no-tipping", *MC_SHORT],
        "worstcase": ["worstcase", REFERENCE, "--popsize", "5", "--maxiter", "1", "--requirements", "stroke", *MC_SHORT],
        "fit": ["fit", doe, "--validate", "2"],
        "reproduce": ["reproduce", REFERENCE, "--quick", "--out", tmp / "study", *SHORT],
    }


COMMANDS = ["montecarlo", "doe", "conditions", "worstcase", "fit", "reproduce"]


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("scheduler", ["", "   "], ids=["empty", "blank"])
def test_a_blank_scheduler_is_one_line_on_every_command(tmp_path, small_doe, command, scheduler):
    result = _invoke([*_commands(tmp_path, small_doe)[command], "--scheduler", scheduler])
    _one_line(result, "scheduler: expected 'local' or an address like tcp://host:8786")
    assert result.stdout.strip() == ""
    assert not (tmp_path / "doe").exists() and not (tmp_path / "study").exists()


@pytest.mark.parametrize("command", COMMANDS)
def test_without_dask_the_scheduler_names_the_extra(tmp_path, small_doe, monkeypatch, command):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` raises ImportError
    result = _invoke([*_commands(tmp_path, small_doe)[command], "--scheduler", "local"])
    _one_line(result, "scheduler: Dask is not installed; pip install 'rlv-mujoco[dask]' or run without --scheduler")
    assert result.stdout.strip() == ""
    assert not (tmp_path / "doe").exists() and not (tmp_path / "study").exists()


def test_without_dask_local_workers_still_run(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    summary = _montecarlo(tmp_path / "mc", 3)
    assert summary["samples"] == 3


@pytest.mark.parametrize("address, fragment", [
    ("notaurl", "scheduler: cannot connect to notaurl (missing port number in address 'notaurl')"),
    ("LOCAL", "scheduler: cannot connect to LOCAL"),
    ("tcp://", "scheduler: cannot connect to tcp://"),
    ("http://127.0.0.1:9", "scheduler: cannot connect to http://127.0.0.1:9 (unknown address scheme 'http'"),
])
def test_an_address_dask_cannot_parse_is_one_line(tmp_path, address, fragment):
    _one_line(_invoke([*MONTECARLO, "--samples", "3", "--scheduler", address]), fragment)


# --- a Monte Carlo extended, shrunk, edited by hand ----------------------------------------------


@pytest.fixture(scope="module")
def stores(tmp_path_factory) -> dict:
    """A Monte Carlo of 30 landings extended to 50 (``ext``), and fresh ones of 20 and 50."""
    tmp = tmp_path_factory.mktemp("cluster_mc")
    first = _montecarlo(tmp / "ext", 30)
    extended = _montecarlo(tmp / "ext", 50)
    fresh50 = _montecarlo(tmp / "fresh50", 50)
    fresh20 = _montecarlo(tmp / "fresh20", 20)
    return {"tmp": tmp, "ext": tmp / "ext", "first": first, "extended": extended,
            "fresh50": fresh50, "fresh20": fresh20}


def test_an_extended_monte_carlo_is_the_one_drawn_at_once(stores):
    assert stores["first"]["evaluated"] == 30 and stores["extended"]["evaluated"] == 20
    _same(stores["extended"], stores["fresh50"])
    assert _rows(stores["ext"]) == (50, 50, 49)


def test_a_smaller_rerun_uses_its_first_landings_without_landing(stores, tmp_path):
    shutil.copytree(stores["ext"], tmp_path / "ext")
    again = _montecarlo(tmp_path / "ext", 20)
    assert again["evaluated"] == 0 and again["samples"] == 20 and again["planned"] == 20
    _same(again, stores["fresh20"])
    assert _rows(tmp_path / "ext") == (50, 50, 49)  # the other 30 kept


@pytest.mark.parametrize("name, sql, samples", [
    ("a deleted results row", "DELETE FROM results WHERE sample = 12", 50),
    ("a results row edited by hand", "UPDATE results SET a_max = 1e6 WHERE sample = 13", 50),
    ("a stroke edited by hand", "UPDATE results SET s_max = 0.001 WHERE sample = 9", 50),
    ("a landing's condition edited", "UPDATE results SET v_vertical = 9.0 WHERE sample = 4", 50),
    ("a row whose digest is gone", "UPDATE results SET row_digest = NULL WHERE sample = 3", 50),
    ("a row renumbered", "UPDATE results SET sample = 70 WHERE sample = 8", 50),
    ("a row relabelled", "UPDATE results SET condition = 'x' WHERE sample = 8", 50),
    ("a status edited", "UPDATE results SET status = 'failed' WHERE sample = 2", 50),
    ("an edited row the smaller run uses", "UPDATE results SET a_max = 1e6 WHERE sample = 5", 20),
], ids=lambda v: v if isinstance(v, str) and not v.startswith(("DELETE", "UPDATE")) else None)
def test_an_edited_result_is_landed_again(stores, tmp_path, name, sql, samples):
    out = _edit(stores["ext"], tmp_path / "mc", sql)
    again = _montecarlo(out, samples)
    assert again["evaluated"] == 1, name
    _same(again, stores["fresh50" if samples == 50 else "fresh20"])
    assert _rows(out) == (50, 50, 49)


def test_a_deleted_last_plan_row_is_drawn_again(stores, tmp_path):
    out = _edit(stores["ext"], tmp_path / "mc", "DELETE FROM samples WHERE sample = 49")
    again = _montecarlo(out, 50)
    assert again["evaluated"] == 0
    _same(again, stores["fresh50"])


@pytest.mark.parametrize("sql, samples, fragment", [
    ("DELETE FROM samples WHERE sample = 10", 50, "damaged Monte Carlo store (the plan has 49 of its samples 0 to 49: "
                                                  "sample 10 missing)"),
    ("DELETE FROM samples WHERE sample = 10", 20, "sample 10 missing"),
    ("UPDATE samples SET v_vertical = v_vertical + 1e-9 WHERE sample = 7", 50,
     "its landings are not those of seed 0 (the store was changed); use another output directory"),
    ("UPDATE samples SET v_vertical = 3.0 WHERE sample = 7", 20, "its landings are not those of seed 0"),
    ("UPDATE meta SET value = '1' WHERE key = 'seed'", 50, "different seed (1, now 0)"),
    ("DELETE FROM meta WHERE key = 'seed'", 50, "damaged Monte Carlo store (meta has no 'seed')"),
    ("DELETE FROM meta WHERE key = 'names'", 50, "damaged Monte Carlo store (meta has no 'names')"),
    ("UPDATE meta SET value = '{' WHERE key = 'design'", 50, "damaged Monte Carlo store (meta 'design' is not JSON)"),
    ("UPDATE meta SET value = 'null' WHERE key = 'dispersion'", 50, "different dispersion"),
    ("DROP TABLE results", 50, "damaged Monte Carlo store (no such table: results)"),
    ("DROP TABLE samples", 50, "damaged Monte Carlo store (no such table: samples)"),
])
def test_a_damaged_store_is_refused_in_one_line(stores, tmp_path, sql, samples, fragment):
    out = _edit(stores["ext"], tmp_path / "mc", sql)
    result = _invoke([*MONTECARLO, "-j", "1", "--out", out, "--samples", samples])
    _one_line(result, fragment)


@pytest.mark.parametrize("extra, fragment", [
    (["--seed", "1"], "holds a Monte Carlo made with a different seed (0, now 1); use another output directory"),
    (["--set", "condition_space.duration=0.06"], "different landing duration (0.05, now 0.06)"),
    (["--set", "damper.p0=3.3e6"], "different design (p0 3500000.0, now 3300000.0)"),
    (["--design", str(ROOT / "designs" / "reference_robust.json")], "different design (a_x 1.12"),
])
def test_a_store_of_another_monte_carlo_is_refused(stores, tmp_path, extra, fragment):
    shutil.copytree(stores["ext"], tmp_path / "mc")
    result = _invoke([*MONTECARLO, "-j", "1", "--out", tmp_path / "mc", "--samples", "20", *extra])
    _one_line(result, fragment)
    assert _rows(tmp_path / "mc") == (50, 50, 49)


def test_a_file_that_is_no_database_is_refused(tmp_path):
    (tmp_path / "mc").mkdir()
    (tmp_path / "mc" / "montecarlo.sqlite").write_text("hello\n")
    result = _invoke([*MONTECARLO, "-j", "1", "--out", tmp_path / "mc", "--samples", "3"])
    _one_line(result, "montecarlo.sqlite: not a usable Monte Carlo database (file is not a database)")


def test_worstcase_from_a_missing_or_edited_store_is_one_line(stores, tmp_path):
    base = ["worstcase", REFERENCE, "--popsize", "5", "--maxiter", "1", "--requirements", "stroke", *MC_SHORT, "-j", "1"]
    _one_line(_invoke([*base, "--from", tmp_path / "none"]), "no montecarlo.sqlite (run `rlv montecarlo --out")
    out = _edit(stores["ext"], tmp_path / "edited", "UPDATE results SET s_max = 10 WHERE sample = 5")
    _one_line(_invoke([*base, "--from", out]),
              "the result of sample 5, dispersed was changed after it was stored (its digest differs)")


def test_worstcase_seeds_from_a_monte_carlo_of_another_design_are_starting_points(stores):
    from rlv_mujoco.config import load_config
    from rlv_mujoco.robust import design_config
    from rlv_mujoco.robust.worstcase import montecarlo_seeds

    cfg = load_config(REFERENCE, overrides={"condition_space.duration": 0.05})
    own_seeds, own_notes = montecarlo_seeds(stores["ext"], cfg, 3)
    other = design_config(cfg, ROOT / "designs" / "reference_robust.json")
    seeds, notes = montecarlo_seeds(stores["ext"], other, 3)
    assert own_notes == []
    assert notes == [f"{stores['ext']} holds a Monte Carlo of another design: its worst landings are starting points only"]
    assert len(seeds) == len(own_seeds) > 0


# --- Dask's LocalCluster gives what local workers give --------------------------------------------


def test_a_local_cluster_gives_the_local_numbers(stores, tmp_path):
    summary = tmp_path / "local.json"
    result = _invoke([*MONTECARLO, "--samples", "20", "--scheduler", "local", "-j", "2", "--out", tmp_path / "mc",
                      "--json", summary])
    assert result.exit_code == 0, (result.exception, result.stderr)
    _same(json.loads(summary.read_text()), stores["fresh20"])


# --- Ctrl-C and a killed worker: nothing lost, nothing twice -------------------------------------


def _env() -> dict:
    return {**os.environ, "RERUN": "off", "MPLBACKEND": "Agg"}


def _count(out: Path) -> int:
    try:
        with sqlite3.connect(out / "montecarlo.sqlite") as db:
            return db.execute("SELECT count(*) FROM results").fetchone()[0]
    except sqlite3.Error:
        return 0


def _start(out: Path, samples: int, extra=()) -> subprocess.Popen:
    args = ["montecarlo", str(REFERENCE), "--set", "condition_space.duration=0.3", "-j", "2", "--out", str(out),
            "--samples", str(samples), *extra]
    # Ctrl-C heard whatever this process's disposition: an in-process CLI test interrupted earlier
    # leaves it ignored here (the CLI ignores more Ctrl-C on its way out), and a child keeps it
    return subprocess.Popen(CLI + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env(), start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _wait_rows(proc: subprocess.Popen, out: Path, rows: int, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while _count(out) < rows and proc.poll() is None and time.monotonic() < end:
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()


def _finish(out: Path, samples: int) -> dict:
    summary = out.parent / "resumed.json"
    result = _invoke(["montecarlo", REFERENCE, "--set", "condition_space.duration=0.3", "-j", "1", "--out", out,
                      "--samples", samples, "--json", summary])
    assert result.exit_code == 0 and result.stderr.strip() == "", result.stderr
    return json.loads(summary.read_text())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process groups, pgrep")
@pytest.mark.parametrize("extra", [(), ("--scheduler", "local")], ids=["local workers", "a local Dask cluster"])
def test_ctrl_c_then_a_rerun_gives_exactly_n_rows(tmp_path, extra):
    out, samples = tmp_path / "mc", 40
    proc = _start(out, samples, extra)
    try:
        _wait_rows(proc, out, 4)
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the whole process group
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    # one line: no traceback of a Dask worker that got the Ctrl-C too, nor of the pool's wake-up
    # pipe written to at exit after the pool was terminated
    assert err.strip() == "interrupted", err
    before = _count(out)
    assert 4 <= before < samples
    summary = _finish(out, samples)
    assert summary["evaluated"] == samples - before and summary["samples"] == samples
    assert _rows(out) == (samples, samples, samples - 1)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_local_worker_loses_nothing_and_lands_nothing_twice(tmp_path):
    out, samples = tmp_path / "mc", 20
    summary = tmp_path / "killed.json"
    proc = _start(out, samples, ["--json", str(summary)])
    try:
        _wait_rows(proc, out, 4)
        children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
        workers = [pid for pid in children if "spawn_main" in Path(f"/proc/{pid}/cmdline").read_text()]
        assert workers, children
        os.kill(int(workers[0]), signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0 and "Traceback" not in err and err.strip() == "", err
    assert _rows(out) == (samples, samples, samples - 1)
    killed = json.loads(summary.read_text())
    assert killed["evaluated"] == samples
    # the same Monte Carlo in this process, afresh
    shutil.rmtree(out)
    _same(killed, _finish(out, samples))


# --- a landing that kills its worker every time ---------------------------------------------------

KILL_ENV = "RLV_TEST_HOSTILE_CLUSTER_KILL"


def _landing_or_death(raw: dict, point: dict, conditions: list[str]) -> list[dict]:
    """A real landing, except the one whose v_vertical is $RLV_TEST_HOSTILE_CLUSTER_KILL: it ends
    its worker process (as a landing that exhausts memory would)."""
    from rlv_mujoco.robust.montecarlo import evaluate_landing

    if repr(float(point["v_vertical"])) == os.environ.get(KILL_ENV):
        os._exit(9)
    return evaluate_landing(raw, point, conditions)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process pools as on Linux")
def test_a_landing_that_keeps_killing_its_worker_ends_the_monte_carlo_in_one_line(tmp_path, monkeypatch):
    from rlv_mujoco.config import load_config
    from rlv_mujoco import execution
    from rlv_mujoco.parallel import WorkerDied
    from rlv_mujoco.robust import run_montecarlo
    from rlv_mujoco.robust.dispersion import sample_points

    cfg = load_config(REFERENCE, overrides={"condition_space.duration": 0.05})
    deadly = 5
    monkeypatch.setattr(execution, "MAX_ATTEMPTS", 2)  # 2 pool starts, not 4: the test stays cheap
    monkeypatch.setenv(KILL_ENV, repr(float(sample_points(cfg.dispersion, deadly + 1, 0)[deadly][0])))
    with pytest.raises(WorkerDied) as caught:
        run_montecarlo(cfg, 12, out_dir=tmp_path / "mc", workers=2, batch_size=1, evaluator=_landing_or_death)
    message = str(caught.value)
    assert "\n" not in message and "2 times while running the same batch" in message, message
    with sqlite3.connect(tmp_path / "mc" / "montecarlo.sqlite") as db:
        stored = {row[0] for row in db.execute("SELECT sample FROM results")}
    assert deadly not in stored and len(stored) < 12  # what finished before is kept, the deadly one never


# --- found by this sweep, fixed ------------------------------------------------------------------


def test_optimize_takes_a_scheduler_only_with_the_robust_stage_and_checks_it_first(small_doe, tmp_path):
    study = tmp_path / "study"
    shutil.copytree(small_doe, study)  # no surrogates: the refusal comes before anything reads them
    _one_line(_invoke(["optimize", study, "--evals", "80", "-j", "1", "--scheduler", "local"]),
              "--scheduler: only the robust stage's landings run on a cluster (add --robust)")
    _one_line(_invoke(["optimize", study, "--evals", "80", "-j", "1", "--robust", "--scheduler", "   "]),
              "--scheduler: expected 'local' or an address like tcp://host:8786, got '")
    assert not list(study.glob("optimize_*.json"))  # refused before the CO, not after it


@pytest.mark.parametrize("sql", ["DELETE FROM meta", "DROP TABLE meta"])
def test_a_store_whose_settings_were_removed_is_one_line(stores, tmp_path, sql):
    store = _edit(stores["tmp"] / "fresh50", tmp_path / "edited", sql)
    _one_line(_invoke([*MONTECARLO, "-j", "1", "--out", store, "--samples", "50"]),
              "damaged Monte Carlo store (it holds results but no settings (its meta table is empty))")
    _one_line(_invoke(["worstcase", REFERENCE, "--from", store, "--popsize", "5", "--maxiter", "1",
                       "--requirements", "stroke", *MC_SHORT]), "holds no Monte Carlo (no settings stored)")


def test_the_csv_holds_the_landings_the_result_describes(stores, tmp_path):
    store = tmp_path / "fifty"
    shutil.copytree(stores["tmp"] / "fresh50", store)
    summary = _montecarlo(store, 20)
    with open(store / "montecarlo.csv") as handle:
        assert sum(1 for _ in handle) - 1 == summary["samples"] == 20


def test_two_local_clusters_at_once_say_nothing():
    import warnings
    from rlv_mujoco.execution import dask_client

    pytest.importorskip("distributed")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with dask_client("local", 1), dask_client("local", 1):
            pass
    assert not [w for w in caught if "already in use" in str(w.message)], [str(w.message) for w in caught]


@pytest.mark.parametrize("seed", [-1, 1.5, "2"])
def test_the_api_names_a_bad_seed(reference_cfg, seed):
    from rlv_mujoco.errors import ConfigError
    from rlv_mujoco.robust import run_montecarlo

    with pytest.raises(ConfigError, match="seed"):
        run_montecarlo(reference_cfg, 5, seed=seed)
