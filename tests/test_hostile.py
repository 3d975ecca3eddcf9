"""Hostile input: what a new user may type, or what a run may meet, ends in one clear line.

The CLI cases are one line each in CASES: the command (``{name}`` fields are paths made by the
``world`` fixture; leading ``VAR=value`` words set the environment), the exit status, and a
fragment of the one-line message. Every case must end with that status, exactly one line on
stderr starting with "error:" and containing the fragment literally (brackets included), no
traceback, and nothing on stdout (the error comes before any work is done or shown).

Then the Python API's arguments, damaged surrogate files, and the process tests: a killed
driver takes its workers with it, a killed worker ends the DOE with one line and loses nothing,
and three Ctrl-C leave no process behind. They use tiny DOEs of short landings.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rlv_mujoco.cli import app
from rlv_mujoco.config import config_from_dict, load_config
from rlv_mujoco.doe import maximin_lhs, run_doe
from rlv_mujoco.errors import ConfigError, RlvError
from rlv_mujoco.landing import simulate
from test_doe import FAST_PLAN, _count_rows, fake_evaluator

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "configs" / "reference.toml"
SHORT = ["--set", "conditions.cond1.duration=0.05", "--set", "conditions.cond2.duration=0.05"]

CASES = [
    # output paths are checked before the work (a missing directory is made)
    ("simulate {ref} -c cond1 --plot {tmp}", 2, "cannot write {tmp}: it is a directory"),
    ("simulate {ref} -c cond1 --plot /proc/x.png", 2, "cannot write /proc/x.png"),
    ("simulate {ref} -c cond1 --json {file}/x.json", 2, "cannot write {file}/x.json: {file} is not a directory"),
    ("geometry {ref} --json {tmp}", 2, "it is a directory"),
    ("model {ref} -o {tmp}", 2, "it is a directory"),
    ("doe {ref} --samples 3 --out {tmp}/d1 --csv {tmp}", 2, "it is a directory"),
    ("doe {ref} --samples 3 --out {tmp}/d2 --csv /proc/x.csv", 2, "cannot write /proc/x.csv"),
    ("doe {ref} --samples 3 --out /proc/d", 2, "cannot write into /proc"),
    ("doe {ref} --samples 3 --out {file}", 2, "it is a file, not a directory"),
    ("conditions {ref} --out {tmp}", 2, "it is a directory"),
    ("conditions {ref} --plot /proc/x.png", 2, "cannot write /proc/x.png"),
    ("droptest {ref} --plot {tmp}", 2, "it is a directory"),
    ("sensitivity {doe} --plot {tmp}", 2, "it is a directory"),
    ("sensitivity {doe} --levels 2 --plot /proc/x.png", 2, "cannot write /proc/x.png"),
    ("reproduce {ref} --out {file} --quick", 2, "it is a file, not a directory"),
    ("montecarlo {ref} --samples 4 --out {file}", 2, "it is a file, not a directory"),
    ("montecarlo {ref} --samples 4 --plot {tmp}", 2, "it is a directory"),
    ("montecarlo {ref} --samples 4 --worst /proc/w.toml", 2, "cannot write /proc/w.toml"),
    ("worstcase {ref} --out {tmp}", 2, "it is a directory"),
    ("RERUN=on geometry {ref} --rrd /proc/x.rrd", 2, "cannot write /proc/x.rrd"),
    ("RERUN=on simulate {ref} -c cond1 --rrd /proc/x.rrd", 2, "cannot write /proc/x.rrd"),
    # text is printed as written: no rich markup eats brackets
    ("simulate {ref} -c cond[/x]", 2, "conditions.cond[/x]: no such condition"),
    ("geometry {tmp}/a[/x]/c.toml", 2, "a[/x]/c.toml: no such config file"),
    ("geometry {ref} --set damper.x[/x]=1", 2, "damper.x[/x]: unknown key"),
    ("geometry {ref} --set design_space.p0=[1,2,3]", 2, "expected [low, high], got [1, 2, 3]"),
    ("droptest {ref} --test {csv_lbf}", 2, "column 'force_0 [lbf]': unknown unit 'lbf'"),
    # values no run can take
    ("simulate {ref} -c cond1 --set conditions.cond1.duration=1e-5", 2, "shorter than one timestep"),
    ("simulate {ref} -c cond1 --set damper.p0=1e12", 2, "damper.p0: must be in"),
    ("simulate {ref} -c cond1 --set damper.stop_stiffness=1e3", 2, "damper.p0: the air preload 2.669e+04 N"),
    ("doe {ref} --samples 3 --out {tmp}/d3 --seed -1", 2, "--seed: must be >= 0, got -1"),
    ("conditions {ref} --seed -1", 2, "--seed: must be >= 0, got -1"),
    ("doe {ref} --samples 100000 --out {tmp}/d4", 2, "samples: a maximin plan holds at most 10000"),
    ("doe {ref} --samples 3 --out {tmp}/d5 -j 1000", 2, "--workers: at most"),
    ("conditions {ref} -j 1000", 2, "--workers: at most"),
    ("sensitivity {doe} --levels 10000", 2, "levels: at most 2 for a DOE of 4 samples"),
    ("fit {doe} --seed -1", 2, "--seed: must be >= 0, got -1"),
    ("fit {doe} -j 1000", 2, "--workers: at most"),
    ("optimize {doe} --seed -1", 2, "--seed: must be >= 0, got -1"),
    ("montecarlo {ref} --samples 4 --seed -1", 2, "--seed: must be >= 0, got -1"),
    ("montecarlo {ref} --samples 4 -j 1000", 2, "--workers: at most"),
    ("worstcase {ref} --seed -1", 2, "--seed: must be >= 0, got -1"),
    # [design_space] names design variables, within their fields' ranges
    ("geometry {nonexistent_variable}", 2, "design_space.damper.nonexistent: damper has no field"),
    ("geometry {ref} --set design_space.b_z=[0,0.1]", 2, "b_z cannot vary"),
    ("geometry {ref} --set design_space.legs=[3,5]", 2, "vehicle.legs is a whole number"),
    ("geometry {ref} --set design_space.p0=[-1e6,4e6]", 2, "design_space.p0: the low bound is out of range"),
    ("doe {ref} --samples 3 --out {tmp}/d6 --set design_space.p0=[5e4,4e6]", 2, "must exceed damper.p_atm"),
    # measured curves of a drop test
    ("droptest {ref} --test {csv_zero}", 2, "column force_0 never changes"),
    ("droptest {ref} --test {csv_late}", 2, "time spans 1e+07 s"),
    ("droptest {ref} --test {csv_ms}", 2, "if the times are milliseconds, name the column 'time [ms]'"),
    # damaged DOE stores
    ("sensitivity {doe_no_samples}", 2, "damaged DOE store (no such table: samples)"),
    ("fit {doe_no_results} --validate 0", 2, "damaged DOE store (no such table: results)"),
    ("doe {ref} --samples 4 --out {doe_bad_meta} -j 1", 2, "damaged DOE store (meta 'names' is not JSON)"),
    ("sensitivity {doe_text_result} --levels 2", 2, "cond1: a_max is 'abc', not a number"),
    ("fit {doe_no_conditions} --validate 0", 2, "damaged DOE store (meta has no 'conditions')"),
    ("sensitivity {doe_short_plan} --levels 2", 2, "the plan has 3 of its 4 samples"),
]


def _damage(source: Path, target: Path, *statements: str) -> Path:
    shutil.copytree(source, target)
    with sqlite3.connect(target / "doe.sqlite") as connection:
        for statement in statements:
            connection.execute(statement)
    return target


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("hostile")
    doe = tmp / "doe"
    made = CliRunner().invoke(app, ["doe", str(REFERENCE), "--samples", "4", "--out", str(doe), "-j", "1", *SHORT])
    assert made.exit_code == 0, made.output
    (tmp / "file").write_text("a file, not a directory\n")
    paths = {"ref": REFERENCE, "tmp": tmp, "file": tmp / "file", "doe": doe}
    paths["doe_no_samples"] = _damage(doe, tmp / "no_samples", "DROP TABLE samples")
    paths["doe_no_results"] = _damage(doe, tmp / "no_results", "DROP TABLE results")
    paths["doe_bad_meta"] = _damage(doe, tmp / "bad_meta", "UPDATE meta SET value = '{not json' WHERE key = 'names'")
    paths["doe_text_result"] = _damage(doe, tmp / "text", "UPDATE results SET a_max = 'abc' WHERE sample = 1")
    paths["doe_no_conditions"] = _damage(doe, tmp / "no_cond", "DELETE FROM meta WHERE key = 'conditions'")
    paths["doe_short_plan"] = _damage(doe, tmp / "short", "DELETE FROM samples WHERE sample = 2")
    text = REFERENCE.read_text()
    assert "\norifice_comp = [" in text
    paths["nonexistent_variable"] = tmp / "nonexistent.toml"
    paths["nonexistent_variable"].write_text(text.replace("\norifice_comp = [", '\n"damper.nonexistent" = ['))
    t = np.arange(0.0, 1.0, 1e-3)
    pulse = 5e4 * np.exp(-(((t - 0.3) / 0.02) ** 2))
    csvs = {
        "csv_zero": ("time,force_0,stroke_0", [t, 0 * t, 0 * t]),
        "csv_late": ("time,force_0", [np.append(t, 1e7), np.append(pulse, 0.0)]),  # one stray timestamp
        "csv_ms": ("time,force_0", [1e3 * t + 200.0, pulse]),  # milliseconds in a column of seconds
        "csv_lbf": ("time [s],force_0 [lbf]", [t, pulse]),
    }
    for name, (header, columns) in csvs.items():
        paths[name] = tmp / f"{name}.csv"
        rows = "\n".join(",".join(f"{v:.9g}" for v in row) for row in np.column_stack(columns))
        paths[name].write_text(header + "\n" + rows + "\n")
    return paths


@pytest.mark.parametrize("command, status, fragment", CASES, ids=[c[0][:60] for c in CASES])
def test_hostile_command_ends_in_one_line(world, command, status, fragment):
    words = shlex.split(command.format(**world))
    env = {}
    while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):  # leading VAR=value words
        name, value = words.pop(0).split("=", 1)
        env[name] = value
    result = CliRunner().invoke(app, words, env=env)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.exit_code == status, (result.exception, result.stderr)
    assert not isinstance(result.exception, Exception) or isinstance(result.exception, SystemExit), result.exception
    assert "Traceback" not in result.output
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert fragment.format(**world) in lines[0]
    assert result.stdout.strip() == ""  # refused before any work was done or shown


def test_a_missing_output_directory_is_made_before_the_work(tmp_path):
    target = tmp_path / "new" / "deeper" / "geometry.json"
    result = CliRunner().invoke(app, ["geometry", str(REFERENCE), "--json", str(target)])
    assert result.exit_code == 0, result.output
    assert json.loads(target.read_text())["valid"] is True


# --- the Python API -----------------------------------------------------------------------------


NAN = float("nan")


@pytest.mark.parametrize("arguments, error, fragment", [
    ({"timestep": 0.0}, ValueError, "timestep: must be a finite number of seconds > 0, got 0.0"),
    ({"timestep": -1e-4}, ValueError, "timestep: must be a finite number of seconds > 0"),
    ({"timestep": NAN}, ValueError, "timestep: must be a finite number of seconds > 0, got nan"),
    ({"duration": 0.0}, ValueError, "duration: must be a finite number of seconds > 0"),
    ({"duration": -1.0}, ValueError, "duration: must be a finite number of seconds > 0"),
    ({"duration": NAN}, ValueError, "duration: must be a finite number of seconds > 0"),
    ({"duration": float("inf")}, ValueError, "duration: must be a finite number of seconds > 0"),
    ({"duration": 1e-6}, ValueError, "duration: 1e-06 s is shorter than one timestep (0.0002 s)"),
    ({"timestep": 2.0}, ConfigError, "conditions.cond1.duration: 1 s is shorter than one timestep (2 s)"),
    ({"timestep": "0.0002"}, TypeError, "timestep: expected a number of seconds"),
])
def test_simulate_refuses_impossible_seconds(reference_cfg, arguments, error, fragment):
    """Arguments of the API no config can give: a programming error (ValueError, TypeError);
    a condition's own duration that no step fits: the config's (ConfigError, an RlvError)."""
    with pytest.raises(error) as caught:
        simulate(reference_cfg, "cond1", **arguments)
    assert type(caught.value) is error and str(caught.value) == str(caught.value).strip()
    assert fragment in str(caught.value)


def test_simulate_takes_a_condition_name(reference_cfg):
    with pytest.raises(TypeError, match="condition: expected a condition name"):
        simulate(reference_cfg, ["cond1"])


def test_hard_points_may_be_tuples_or_arrays(reference_cfg):
    raw = json.loads(json.dumps(reference_cfg.raw))
    raw["leg"]["a"] = tuple(raw["leg"]["a"])
    raw["leg"]["c"] = np.array(raw["leg"]["c"])
    raw["vehicle"]["legs"] = np.int64(4)
    raw["damper"]["p0"] = np.float32(raw["damper"]["p0"])
    cfg = config_from_dict(raw)
    assert cfg.leg.a == reference_cfg.leg.a and cfg.leg.c == reference_cfg.leg.c
    assert cfg.digest() == reference_cfg.digest()  # the same config, whatever the container
    json.dumps(cfg.raw)  # raw stays plain JSON (it is stored in a DOE's meta)
    with pytest.raises(ConfigError, match=r"leg.a: expected a list of numbers, got 'abc'"):
        config_from_dict({**raw, "leg": {**raw["leg"], "a": "abc"}})


def test_one_condition_name_is_not_read_letter_by_letter(tmp_path):
    summary = run_doe(load_config(REFERENCE), tmp_path, samples=2, conditions="cond1", workers=1,
                      evaluator=fake_evaluator, plan_options=FAST_PLAN)
    assert summary["conditions"] == ["cond1"] and summary["counts"]["cond1"]["ok"] == 2


def test_evaluate_design_refuses_a_condition_string(reference_cfg):
    from rlv_mujoco.config import design_vector
    from rlv_mujoco.optim.landing_problem import evaluate_design

    landed = []
    with pytest.raises(TypeError, match="conditions: expected a sequence of condition names"):
        evaluate_design(reference_cfg, design_vector(reference_cfg), simulator=lambda c, n: landed.append(n),
                        conditions="cond1")
    assert landed == []  # refused before any landing


def test_the_plan_refuses_a_negative_seed_and_an_oversized_plan():
    with pytest.raises(ConfigError, match="seed: must be >= 0"):
        maximin_lhs(10, 2, seed=-1)
    with pytest.raises(ConfigError, match="at most 10000 points"):
        maximin_lhs(100_000, 8)  # refused at once: its distances would take 80 GB


@pytest.fixture(scope="module")
def surrogate_files(tmp_path_factory) -> Path:
    from rlv_mujoco.surrogate import RBFSurrogate, SurrogateSet

    rng = np.random.default_rng(0)
    X = rng.uniform(0.0, 1.0, (30, 2))
    responses = {"y": X[:, 0] + X[:, 1] ** 2}
    estimator = RBFSurrogate(kernel_candidates=["thin_plate_spline"], n_folds=3)
    base = tmp_path_factory.mktemp("surrogates") / "set"
    SurrogateSet(estimator, input_names=["u", "v"]).fit(X, responses).save(base)
    SurrogateSet.load(base)  # intact, it loads
    return base


def _drop(key):
    return lambda doc: doc.pop(key)


@pytest.mark.parametrize("damage, fragment", [
    (_drop("min_samples"), "damaged surrogate file (no 'min_samples')"),
    (lambda doc: doc["responses"][0].pop("kernel"), "damaged surrogate file (no 'kernel')"),
    (lambda doc: doc.update(bounds="abc"), "damaged surrogate file (could not convert string to float"),
    (lambda doc: doc.update(responses=5), "damaged surrogate file"),
    (None, "not a readable surrogate file"),
    ("npz", "not a surrogate array file (.npz)"),
])
def test_a_damaged_surrogate_file_is_one_line(surrogate_files, tmp_path, damage, fragment):
    from rlv_mujoco.surrogate import SurrogateSet

    for suffix in (".json", ".npz"):
        shutil.copy(surrogate_files.with_suffix(suffix), tmp_path / f"set{suffix}")
    document = json.loads((tmp_path / "set.json").read_text())
    if damage is None:
        (tmp_path / "set.json").write_text(json.dumps(document)[:-20])  # cut short
    elif damage == "npz":
        (tmp_path / "set.npz").write_bytes(b"not an npz archive")
    else:
        damage(document)
        (tmp_path / "set.json").write_text(json.dumps(document))
    with pytest.raises(RlvError) as caught:
        SurrogateSet.load(tmp_path / "set")
    assert fragment in str(caught.value) and "\n" not in str(caught.value)


# --- processes: killed drivers and workers, Ctrl-C ---------------------------------------------


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (Linux /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if stat.rsplit(")", 1)[1].split()[1] == str(pid):
                out.append(int(entry))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _cli_doe(out: Path, samples: int = 40) -> tuple[subprocess.Popen, list[int]]:
    """``rlv doe`` of short landings on 2 workers in its own session, returned with its worker
    processes once it has stored a few rows (the workers are up and busy)."""
    argv = [sys.executable, "-c", "from rlv_mujoco.cli import app; app()", "doe", str(REFERENCE),
            "--samples", str(samples), "--out", str(out), "-j", "2", *SHORT]
    proc = subprocess.Popen(argv, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        while _count_rows(out / "doe.sqlite") < 4 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        workers = [pid for pid in _children(proc.pid) if "spawn_main" in Path(f"/proc/{pid}/cmdline").read_text()]
        assert proc.poll() is None and len(workers) == 2, "the DOE ended (or never started) before the test acted"
    except BaseException:
        _end(proc, [])
        raise
    return proc, workers


def _gone_within(pids: list[int], seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while any(_alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return not any(_alive(pid) for pid in pids)


def _end(proc: subprocess.Popen, pids: list[int]) -> None:
    """Whatever a failed test left running: the process group this test started."""
    if proc.poll() is None or any(_alive(pid) for pid in pids):
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.communicate()


linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


@linux_only
@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM])
def test_workers_die_with_a_killed_driver(tmp_path, signum):
    proc, workers = _cli_doe(tmp_path / "doe")
    try:
        os.kill(proc.pid, signum)  # the driver alone, not its group
        proc.wait(timeout=30)
        assert _gone_within(workers, 5.0), [pid for pid in workers if _alive(pid)]
    finally:
        _end(proc, workers)


@linux_only
def test_a_killed_worker_has_its_samples_run_again_and_the_doe_completes(tmp_path):
    out = tmp_path / "doe"
    proc, workers = _cli_doe(out)
    try:
        os.kill(workers[0], signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err.decode()
        assert _gone_within(workers, 5.0)  # the pool was started afresh: the old workers are gone
    finally:
        _end(proc, workers)
    with sqlite3.connect(out / "doe.sqlite") as db:
        rows = db.execute("SELECT sample, condition, status FROM results ORDER BY sample, condition").fetchall()
    assert [(s, c) for s, c, _ in rows] == [(i, c) for i in range(40) for c in ("cond1", "cond2")]  # each once
    assert {status for _, _, status in rows} == {"ok"}
    again = CliRunner().invoke(app, ["doe", str(REFERENCE), "--samples", "40", "--out", str(out), "-j", "1",
                                     *SHORT, "--json", str(tmp_path / "again.json")])
    assert again.exit_code == 0, again.output
    summary = json.loads((tmp_path / "again.json").read_text())
    assert summary["resumed"] == 40 and summary["evaluated"] == 0


@linux_only
def test_three_ctrl_c_leave_no_process_behind(tmp_path):
    proc, workers = _cli_doe(tmp_path / "doe")
    try:
        for _ in range(3):  # what a terminal sends to its foreground process group
            os.killpg(proc.pid, signal.SIGINT)
            time.sleep(0.1)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 130 and err.decode().strip() == "interrupted", err.decode()
        assert _gone_within(workers, 5.0)
    finally:
        _end(proc, workers)


def test_rerun_failing_to_create_a_recording_is_one_line(reference_cfg, monkeypatch):
    from rlv_mujoco import record

    monkeypatch.setenv("RERUN", "on")
    monkeypatch.setattr(record, "writable_file", Path)  # past the check made before the work
    with pytest.raises(RlvError, match=r"^cannot write /proc/x.rrd: .*Failed to create file"):
        record.record_deploy(reference_cfg, "/proc/x.rrd")
