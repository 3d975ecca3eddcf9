"""Hostile input, continued (issue 21): sizes that would run for weeks, paths the system cannot
take, a standard output that is full or closed, a killed helper process, stored results edited
by hand, cached steps of another code version, configs that cannot be what they say, and the
Python API's arguments.

The CLI cases are one line each in CASES, as in tests/test_hostile.py: the command (``{name}``
fields are paths made by the ``paths`` fixture), the exit status and a fragment of the one-line
message; the case must end with exactly one line on stderr starting with "error:", no
traceback, and nothing on stdout (refused before any work).
"""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rlv_mujoco.cli import app

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "configs" / "reference.toml"
LONG_NAME = "x" * 300 + ".json"  # a file name of 305 bytes: over NAME_MAX (255)
CLI = [sys.executable, "-c", "from rlv_mujoco.cli import app; app()"]
SHORT = ["--set", "conditions.cond1.duration=0.05", "--set", "conditions.cond2.duration=0.05"]

CASES = [
    # sizes bounded before any landing (a typing slip must not run for weeks)
    ("worstcase {ref} --popsize 100000", 2, "popsize: at most 1000, got 100000"),
    ("worstcase {ref} --maxiter 100000", 2, "maxiter: at most 1000, got 100000"),
    ("worstcase {ref} --popsize 1000 --maxiter 1000", 2, "the search would land about 4000000 times, at most 100000"),
    ("montecarlo {ref} --samples 1000000000000", 2, "--samples: a Monte Carlo takes at most 100000000 landings"),
    ("worstcase {ref} --requirements ''", 2, "--requirements: name at least one of stroke, clearance"),
    ("worstcase {ref} --requirements ,", 2, "--requirements: name at least one of"),
    # paths the system cannot take: a name over 255 bytes, a path over 4095
    ("config {ref} --json {tmp}/" + LONG_NAME, 2, "a name in the path is 305 bytes long (at most 255)"),
    ("simulate {ref} -c cond1 --json {tmp}/" + LONG_NAME, 2, "a name in the path is 305 bytes long (at most 255)"),
    ("model {ref} -o {tmp}/" + LONG_NAME, 2, "a name in the path is 305 bytes long (at most 255)"),
    ("RERUN=on geometry {ref} --rrd {tmp}/" + LONG_NAME, 2, "a name in the path is 305 bytes long (at most 255)"),
    ("config {tmp}/" + LONG_NAME, 2, "cannot read the config file: a name in the path is 305 bytes long"),
    ("config {deep}/a.toml", 2, "cannot read the config file: the path is"),
    ("simulate {ref} -c cond1 --json {deep}/a.json", 2, "(at most 4095)"),
    ("doe {ref} --samples 3 --out {tmp}/" + LONG_NAME, 2, "cannot write into"),
]


@pytest.fixture(scope="module")
def paths(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("hostile_more")
    return {"ref": REFERENCE, "tmp": tmp, "deep": tmp / "/".join(["y" * 200] * 25)}


def _one_line(result, status: int, fragment: str) -> None:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.exit_code == status, (result.exception, result.stderr)
    assert not isinstance(result.exception, Exception) or isinstance(result.exception, SystemExit), result.exception
    assert "Traceback" not in result.output
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert fragment in lines[0], lines[0]


@pytest.mark.parametrize("command, status, fragment", CASES, ids=[c[0][:60] for c in CASES])
def test_hostile_command_ends_in_one_line(paths, command, status, fragment):
    words = shlex.split(command.format(**paths))
    env = {}
    while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):  # leading VAR=value words
        name, value = words.pop(0).split("=", 1)
        env[name] = value
    result = CliRunner().invoke(app, words, env=env)
    _one_line(result, status, fragment.format(**paths))
    assert result.stdout.strip() == ""  # refused before any work was done or shown


# --- standard output full or closed --------------------------------------------------------------


def _run(args: list[str], **kwargs) -> subprocess.CompletedProcess:
    env = {**os.environ, "RERUN": "off", "MPLBACKEND": "Agg"}
    return subprocess.run(CLI + args, stderr=subprocess.PIPE, text=True, timeout=120, env=env, **kwargs)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.parametrize("args", [
    ["config", str(REFERENCE)],
    ["simulate", str(REFERENCE), "-c", "cond1", *SHORT],
    ["geometry", str(REFERENCE)],
], ids=["config", "simulate", "geometry"])
def test_standard_output_on_a_full_disk_is_one_line(args):
    with open("/dev/full", "w") as full:
        done = _run(args, stdout=full)
    lines = done.stderr.splitlines()
    assert done.returncode == 2, done.stderr
    assert lines == ["error: cannot write to standard output (No space left on device)"], done.stderr


def test_a_closed_standard_output_is_refused(tmp_path):
    done = _run(["config", str(REFERENCE), "--json", str(tmp_path / "c.json")], stdout=None,
                preexec_fn=lambda: os.close(1))
    assert done.returncode == 2, done.stderr
    assert done.stderr.splitlines() == [
        "error: standard output is closed: the command would print into nothing "
        "(redirect it to a file, or to /dev/null)"]
    assert not (tmp_path / "c.json").exists()  # refused before the work


def test_a_full_disk_leaves_no_empty_json(tmp_path, monkeypatch):
    """A --json file is written whole or not at all (beside it, then renamed)."""
    import rlv_mujoco.errors as errors

    target = tmp_path / "g.json"
    real_open = open

    def full_disk(path, *args, **kwargs):
        handle = real_open(path, *args, **kwargs)
        if str(path).endswith(".partial"):
            def write(text):
                raise OSError(28, "No space left on device")
            handle.write = write
        return handle

    monkeypatch.setattr(errors, "open", full_disk, raising=False)
    result = CliRunner().invoke(app, ["geometry", str(REFERENCE), "--json", str(target)])
    _one_line(result, 2, f"--json {target}: cannot write (No space left on device)")
    assert not target.exists() and list(tmp_path.iterdir()) == []


# --- a killed helper process of the workers ------------------------------------------------------


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_resource_tracker_ends_the_doe_in_one_line(tmp_path):
    """The resource tracker is a child of the driver beside the workers: killing it used to let
    the run go on to exit 0 with five KeyError tracebacks of the tracker started again."""
    from test_hostile import _children, _cli_doe, _end, _gone_within

    out = tmp_path / "doe"
    proc, workers = _cli_doe(out)
    try:
        tracker = [pid for pid in _children(proc.pid)
                   if "resource_tracker" in Path(f"/proc/{pid}/cmdline").read_text()]
        assert len(tracker) == 1
        os.kill(tracker[0], signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
        text = err.decode()
        lines = [line for line in text.splitlines() if line.strip()]
        assert "Traceback" not in text and "KeyError" not in text, text
        assert proc.returncode == 2, text
        assert len(lines) == 1 and "resource tracker) ended abruptly" in lines[0], lines
        assert "run the same command again to resume" in lines[0]
        assert _gone_within(workers, 5.0)
    finally:
        _end(proc, workers)


# --- the Python API --------------------------------------------------------------------------------


def test_load_config_refuses_overrides_that_are_text():
    from rlv_mujoco.config import load_config

    with pytest.raises(TypeError, match=r"overrides: expected a mapping of dotted keys to values, got str "
                                        r"\(for the text 'damper.p0=1': parse_overrides"):
        load_config(REFERENCE, overrides="damper.p0=1")
    with pytest.raises(TypeError, match="path: expected the path of a TOML config"):
        load_config(None)


def test_simulate_and_geometry_take_a_path_and_refuse_what_is_no_config(reference_cfg):
    from rlv_mujoco import geometry, simulate

    by_path = simulate(str(REFERENCE), "cond1", duration=0.05, record=False)
    by_config = simulate(reference_cfg, "cond1", duration=0.05, record=False)
    assert by_path.a_max == by_config.a_max and by_path.c_min == by_config.c_min
    assert geometry(REFERENCE) == geometry(reference_cfg) and geometry(str(REFERENCE)).valid
    for call in (lambda: simulate(None, "cond1"), lambda: geometry(None), lambda: geometry(3.0)):
        with pytest.raises(TypeError, match="cfg: expected a Config"):
            call()


IMPORT_ORDERS = [
    "from rlv_mujoco import simulate, geometry",
    "from rlv_mujoco import geometry, simulate",  # the README's order
    "import rlv_mujoco.landing; from rlv_mujoco import geometry, simulate",
    "from rlv_mujoco import geometry; import rlv_mujoco.doe, rlv_mujoco.landing; geometry = rlv_mujoco.geometry; "
    "from rlv_mujoco import simulate",
]


def test_geometry_is_the_function_in_every_import_order():
    """Importing rlv_mujoco.landing imports rlv_mujoco.geometry, which Python binds to the
    package's attribute: ``from rlv_mujoco import simulate, geometry`` gave the module. Each
    order in a fresh interpreter."""
    got = {}
    for statement in IMPORT_ORDERS:
        code = textwrap.dedent(f"""
            {statement}
            import inspect, json
            from rlv_mujoco.config import load_config
            from rlv_mujoco.geometry import geometry as function
            print(json.dumps([inspect.isfunction(geometry), geometry is function, callable(simulate),
                              geometry(load_config("{REFERENCE}")).valid]))
        """)
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        got[statement] = done.stdout.strip() or done.stderr.strip().splitlines()[-1]
    assert got == {statement: "[true, true, true, true]" for statement in IMPORT_ORDERS}


# --- stored results edited by hand ---------------------------------------------------------------


def _edit(database: Path, statement: str) -> None:
    with sqlite3.connect(database) as connection:
        assert connection.execute(statement).rowcount == 1


def test_an_edited_monte_carlo_landing_is_landed_again(reference_cfg, tmp_path):
    """One landing's a_max set to 1e6 in the store: the rerun used to count it a failure
    (p_fail up, exit 0). Its row no longer matches its digest: it is landed again."""
    from test_robust import toy_landing
    from rlv_mujoco.robust import run_montecarlo

    first = run_montecarlo(reference_cfg, 40, out_dir=tmp_path, seed=3, evaluator=toy_landing)
    _edit(tmp_path / "montecarlo.sqlite", "UPDATE results SET a_max = 1e6 WHERE sample = 7")
    again = run_montecarlo(reference_cfg, 40, out_dir=tmp_path, seed=3, evaluator=toy_landing)
    assert again.evaluated == 1  # that landing only
    assert (again.failures, again.p_fail, again.modes) == (first.failures, first.p_fail, first.modes)
    assert again.modes["acceleration"] == 0


def test_an_edited_doe_row_is_refused_when_read_and_computed_again_by_a_rerun(tmp_path):
    from test_doe import FAST_PLAN, fake_evaluator, reference_config
    from rlv_mujoco.doe import run_doe
    from rlv_mujoco.doe.store import DoeStore
    from rlv_mujoco.errors import RlvError

    cfg = reference_config()
    run = dict(samples=4, conditions=["cond1"], workers=1, seed=2, evaluator=fake_evaluator, plan_options=FAST_PLAN)
    run_doe(cfg, tmp_path, **run)
    with DoeStore(tmp_path) as store:
        original = store.results()
    _edit(tmp_path / "doe.sqlite", "UPDATE results SET alpha_deg = 1e6 WHERE sample = 2")
    with DoeStore(tmp_path) as store, pytest.raises(RlvError) as caught:
        store.results()
    assert str(caught.value) == (
        f"{tmp_path / 'doe.sqlite'}: the result of sample 2, cond1 was changed after it was stored (its digest "
        "differs); run the command that made the DOE again, which computes such rows afresh")
    summary = run_doe(cfg, tmp_path, **run)
    assert summary["recomputed"] == 1 and summary["evaluated"] == 1
    with DoeStore(tmp_path) as store:
        again = store.results()
    timing = ("wall_time", "cpu_time")
    assert [{k: v for k, v in r.items() if k not in timing} for r in again] == \
        [{k: v for k, v in r.items() if k not in timing} for r in original]


def test_a_row_without_digest_is_computed_again(tmp_path):
    """A store written before rows had digests (the column absent), or a row added by hand."""
    from test_doe import FAST_PLAN, fake_evaluator, reference_config
    from rlv_mujoco.doe import run_doe
    from rlv_mujoco.doe.store import DoeStore
    from rlv_mujoco.errors import RlvError

    cfg = reference_config()
    run = dict(samples=3, conditions=["cond1"], workers=1, seed=2, evaluator=fake_evaluator, plan_options=FAST_PLAN)
    run_doe(cfg, tmp_path, **run)
    _edit(tmp_path / "doe.sqlite", "UPDATE results SET row_digest = NULL WHERE sample = 1")
    with DoeStore(tmp_path) as store, pytest.raises(RlvError, match="sample 1, cond1 has no digest"):
        store.results()
    with sqlite3.connect(tmp_path / "doe.sqlite") as connection:  # as an older rlv wrote it
        connection.execute("ALTER TABLE results DROP COLUMN row_digest")
    summary = run_doe(cfg, tmp_path, **run)
    assert summary["recomputed"] == 3 and summary["evaluated"] == 3
    with DoeStore(tmp_path) as store:
        assert len(store.results()) == 3


def test_a_deleted_monte_carlo_plan_row_is_counted_right(reference_cfg, tmp_path):
    """A Monte Carlo's plan has no recorded size: a deleted row was reported as "39 of its 39"."""
    from test_robust import toy_landing
    from rlv_mujoco.robust import run_montecarlo
    from rlv_mujoco.errors import RlvError

    run_montecarlo(reference_cfg, 40, out_dir=tmp_path, seed=3, evaluator=toy_landing)
    _edit(tmp_path / "montecarlo.sqlite", "DELETE FROM samples WHERE sample = 17")
    with pytest.raises(RlvError, match=r"damaged Monte Carlo store \(the plan has 39 of its samples 0 to 39: sample 17 missing\)"):
        run_montecarlo(reference_cfg, 40, out_dir=tmp_path, seed=3, evaluator=toy_landing)


def test_a_refusal_tells_two_designs_apart(reference_cfg, tmp_path):
    """Two designs that differ in one variable past the first 40 characters of their JSON were
    shown cut to the same prefix."""
    from test_robust import toy_landing
    from rlv_mujoco.config import apply_design, design_vector
    from rlv_mujoco.robust import run_montecarlo
    from rlv_mujoco.errors import RlvError

    run_montecarlo(reference_cfg, 5, out_dir=tmp_path, seed=3, evaluator=toy_landing)
    p0 = design_vector(reference_cfg)["p0"]
    other = apply_design(reference_cfg, {"p0": p0 * 1.01})
    with pytest.raises(RlvError) as caught:
        run_montecarlo(other, 5, out_dir=tmp_path, seed=3, evaluator=toy_landing)
    assert f"design (p0 {p0!r}, now {p0 * 1.01!r})" in str(caught.value), str(caught.value)


# --- cached steps keyed on the version of their code ----------------------------------------------


def test_a_stored_step_of_another_code_version_is_computed_again(tmp_path, monkeypatch):
    from test_study import _front
    from rlv_mujoco.study.results import ALL_AT_ONCE, AllAtOnce
    from rlv_mujoco.study.directory import StudyDir

    study = StudyDir(tmp_path)
    calls: list[int] = []

    def compute() -> AllAtOnce:
        calls.append(1)
        return _front()

    study.cached(ALL_AT_ONCE, AllAtOnce, {"seed": 1}, compute)
    study.cached(ALL_AT_ONCE, AllAtOnce, {"seed": 1}, compute)
    assert len(calls) == 1  # the same inputs and code: reused
    path = study.file(ALL_AT_ONCE)
    data = json.loads(path.read_text())
    data["code_version"] = "0.0.9+1"  # stored by another version of the code
    path.write_text(json.dumps(data))
    again = study.cached(ALL_AT_ONCE, AllAtOnce, {"seed": 1}, compute)
    assert len(calls) == 2 and json.loads(path.read_text())["code_version"] == again.code_version != "0.0.9+1"

    import rlv_mujoco.study.directory as study_module

    monkeypatch.setitem(study_module.STEP_VERSIONS, "all_at_once", 2)  # a fix of the step bumps it
    study.cached(ALL_AT_ONCE, AllAtOnce, {"seed": 1}, compute)
    assert len(calls) == 3
    assert study_module.step_kind("optimize_amga.json") == "optimize"
    assert study_module.step_kind("robust/search_final.json") == "robust"


# --- configs that cannot be what they say ---------------------------------------------------------


CONFIG_CASES = [
    # 1000 t footpads under a 6 t body
    ("geometry {ref} --set leg.lower_mass=1e6", 2,
     "leg.lower_mass: the 4 lower legs together (4 x 1e+06 kg) must weigh less than the body they carry "
     "(vehicle.mass 6000 kg), got 1e+06"),
    ("geometry {ref} --set leg.lower_mass=1500", 2, "leg.lower_mass: the 4 lower legs together"),
    # a dispersion that draws no touchdown of the envelope (a speed in km/h)
    ("geometry {ref} --set dispersion.v_vertical.mean=10 --set dispersion.v_vertical.low=8 "
     "--set dispersion.v_vertical.high=12", 2,
     "dispersion.v_vertical: its support [8, 12] lies wholly outside condition_space.v_vertical [2, 3.5]"),
    ("montecarlo {ref} --samples 4 --set dispersion.friction_scale.low=3 --set dispersion.friction_scale.high=5", 2,
     "dispersion.friction_scale: its support [3, 5] lies wholly outside"),
    # the robust stage needs a [dispersion]: refused before the DOE, not after it
    ("reproduce {no_dispersion} --out {tmp}/r --quick", 2, "dispersion: missing table, which the robust stage"),
    # a metering pin cannot run on stock MuJoCo: refused before the plan, not 80 failed samples
    ("doe {pin} --samples 3 --out {tmp}/pin --set physics.model=native", 2,
     "damper.orifice_profile: the native model's orifice is one coefficient"),
]


@pytest.fixture(scope="module")
def config_paths(paths) -> dict[str, Path]:
    text = REFERENCE.read_text()
    start = text.index("\n[dispersion]")
    end = text.find("\n[", start + 1)
    end = len(text) if end < 0 else end
    no_dispersion = paths["tmp"] / "no_dispersion.toml"
    no_dispersion.write_text(text[:start] + text[end:])
    return {**paths, "no_dispersion": no_dispersion, "pin": ROOT / "configs" / "pin4.toml"}


@pytest.mark.parametrize("command, status, fragment", CONFIG_CASES, ids=[c[0][:60] for c in CONFIG_CASES])
def test_a_config_that_cannot_be_is_refused_at_the_start(config_paths, command, status, fragment):
    result = CliRunner().invoke(app, shlex.split(command.format(**config_paths)))
    _one_line(result, status, fragment)
    assert result.stdout.strip() == ""
    assert not (config_paths["tmp"] / "r").exists() and not (config_paths["tmp"] / "pin").exists()



def test_landing_simulate_takes_a_path_and_refuses_none(reference_path):
    from rlv_mujoco.landing import simulate as landing_simulate

    result = landing_simulate(str(reference_path), "cond1", record=False, duration=0.05, extend=False)
    assert result.condition == "cond1"
    with pytest.raises(TypeError, match="cfg"):
        landing_simulate(None, "cond1")
