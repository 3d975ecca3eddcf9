"""The study layer (rlv_mujoco.study): a cached step is keyed on what it was computed from and on
its own content, typed results round-trip through their JSON, one rule says which config made a
DOE directory, and stale inputs are refused with one line (issue 13): surrogates copied from
another config's DOE, swapped input names, a deleted DOE row."""

from __future__ import annotations

import json
import shutil
import sqlite3

import numpy as np
import pytest
from typer.testing import CliRunner

from rlv_mujoco.cli import app
from rlv_mujoco.config import load_config
from rlv_mujoco.doe import run_doe
from rlv_mujoco.errors import RlvError
from rlv_mujoco.study.fit import fit_doe
from rlv_mujoco.optim.co import CoHistory
from rlv_mujoco.optim.landing_problem import Candidate, Check
from rlv_mujoco.study.results import (
    ALL_AT_ONCE, DOE, FULL, SURROGATES, AllAtOnce, Optimum, Stability, Verification,
)
from rlv_mujoco.study.directory import StudyDir
from rlv_mujoco.surrogate import RBFSurrogate

from conftest import REFERENCE

runner = CliRunner()
FAST = RBFSurrogate(kernel_candidates=("thin_plate_spline",), smoothing_candidates=(0.0,),
                    output_transforms=("standardize",))
HEAVIER = {"vehicle.mass": 6600.0}  # another vehicle, the same design space


def linear_evaluator(raw: dict, design: dict, conditions: list[str]) -> list[dict]:
    """Responses linear in the unit-scaled design, and in the vehicle's mass (so that two
    configs give two different DOEs)."""
    space, mass = raw["design_space"], raw["vehicle"]["mass"]
    u = [(design[k] - space[k][0]) / (space[k][1] - space[k][0]) for k in space]
    values = {"a_max": 20 + 5 * u[0] + mass / 1000, "f_max": 1e5 * (1 + u[2]), "s_max": 0.1 + 0.05 * u[3],
              "c_min": 0.8 - 0.1 * u[4]}
    return [{"condition": c, "status": "ok", "error": None, "wall_time": 0.0, "stable": True, **values}
            for c in conditions]


def _fitted_doe(directory, overrides=None):
    cfg = load_config(REFERENCE, overrides)
    run_doe(cfg, directory, 30, workers=1, seed=0, evaluator=linear_evaluator,
            plan_options={"iterations": 5})
    fit_doe(directory, validate=0, workers=1, estimator=FAST)
    return directory


@pytest.fixture(scope="module")
def doe_a(tmp_path_factory):
    return _fitted_doe(tmp_path_factory.mktemp("doe_a"))


@pytest.fixture(scope="module")
def doe_b(tmp_path_factory):
    return _fitted_doe(tmp_path_factory.mktemp("doe_b"), HEAVIER)


@pytest.fixture
def copy_a(doe_a, tmp_path):
    target = tmp_path / "a"
    shutil.copytree(doe_a, target)
    return target


def test_fitted_surrogates_pass_the_check(doe_a):
    StudyDir(doe_a).check_surrogates()
    assert StudyDir(doe_a).surrogates().input_names == StudyDir(doe_a).doe_meta()["names"]


def test_surrogates_copied_from_another_configs_doe_are_refused(copy_a, doe_b):
    for suffix in (".json", ".npz"):
        shutil.copy(doe_b / (SURROGATES + suffix), copy_a / (SURROGATES + suffix))
    with pytest.raises(RlvError, match="fitted on another config's DOE"):
        StudyDir(copy_a).check_surrogates()
    result = runner.invoke(app, ["optimize", str(copy_a), "--evals", "80", "-j", "1"])
    assert result.exit_code == 2
    assert "another config's DOE" in result.output and len(result.output.strip().splitlines()) == 1


def test_swapped_input_names_are_refused(copy_a):
    path = copy_a / (SURROGATES + ".json")
    document = json.loads(path.read_text())
    names = document["input_names"]
    names[0], names[1] = names[1], names[0]
    path.write_text(json.dumps(document))
    with pytest.raises(RlvError, match="not this DOE's design variables .* in its order"):
        StudyDir(copy_a).check_surrogates()


def test_a_deleted_doe_row_is_noticed(copy_a):
    before = StudyDir(copy_a).doe_digest()
    with sqlite3.connect(copy_a / DOE) as connection:
        connection.execute("DELETE FROM results WHERE sample = 7")
    assert StudyDir(copy_a).doe_digest() != before
    with pytest.raises(RlvError, match="other DOE contents"):
        StudyDir(copy_a).check_surrogates()


def test_a_deleted_plan_row_is_a_damaged_store(copy_a):
    with sqlite3.connect(copy_a / DOE) as connection:
        connection.execute("DELETE FROM samples WHERE sample = 7")
    for step in (StudyDir(copy_a).doe_digest, StudyDir(copy_a).check_surrogates):
        with pytest.raises(RlvError, match=r"damaged DOE store \(the plan has 29 of its 30 samples: sample 7 missing\)"):
            step()


def test_timings_do_not_change_the_doe_digest(copy_a):
    before = StudyDir(copy_a).doe_digest()
    with sqlite3.connect(copy_a / DOE) as connection:
        connection.execute("UPDATE results SET wall_time = wall_time + 1.0")
    assert StudyDir(copy_a).doe_digest() == before


def test_the_one_config_rule(tmp_path, doe_b):
    study = StudyDir(doe_b)
    heavier = load_config(REFERENCE, HEAVIER)
    # the config the DOE stored whole, with its own digest
    assert study.config().digest() == heavier.digest()
    # a config given is checked against the DOE's: the same file and overrides pass, not others
    assert study.config(REFERENCE, HEAVIER).digest() == heavier.digest()
    with pytest.raises(RlvError, match="made with another config"):
        study.config(REFERENCE)
    # an older DOE without the stored config: the file it recorded, checked the same way
    old = tmp_path / "old"
    shutil.copytree(doe_b, old)
    with sqlite3.connect(old / DOE) as connection:
        connection.execute("DELETE FROM meta WHERE key = 'config'")
    with pytest.raises(RlvError, match="pass the same config and overrides"):
        StudyDir(old).config()
    assert StudyDir(old).config(overrides=HEAVIER).digest() == heavier.digest()
    # a stored config edited by hand no longer matches the DOE's digest
    edited = tmp_path / "edited"
    shutil.copytree(doe_b, edited)
    with sqlite3.connect(edited / DOE) as connection:
        (text,) = connection.execute("SELECT value FROM meta WHERE key = 'config'").fetchone()
        raw = json.loads(text)
        raw["vehicle"]["mass"] = 5000.0
        connection.execute("UPDATE meta SET value = ? WHERE key = 'config'", (json.dumps(raw),))
    with pytest.raises(RlvError, match="does not match its digest"):
        StudyDir(edited).config()
    # `rlv fit --set` goes through the same rule
    result = runner.invoke(app, ["fit", str(old), "--validate", "2", "-j", "1", "--set", "vehicle.mass=7000"])
    assert result.exit_code == 2 and "made with another config" in result.output


def _front() -> AllAtOnce:
    return AllAtOnce(names=["x"], objective_names=["f", "g"], Z=np.array([[0.5]]),
                     F=np.array([[1.0, 2.0]]), wall_time=0.1)


def test_a_cached_step_is_keyed_on_its_inputs_and_its_own_content(tmp_path):
    study = StudyDir(tmp_path)
    calls: list[int] = []

    def compute() -> AllAtOnce:
        calls.append(1)
        return _front()

    first = study.cached(ALL_AT_ONCE, AllAtOnce, {"seed": 1}, compute)
    reused: list[str] = []
    again = study.cached(ALL_AT_ONCE, AllAtOnce, {"seed": 1}, compute, reused=reused)
    assert len(calls) == 1 and reused == [ALL_AT_ONCE]
    np.testing.assert_array_equal(again.F, first.F)
    assert again.inputs == {"seed": 1} and again.step_wall_time is not None
    study.cached(ALL_AT_ONCE, AllAtOnce, {"seed": 2}, compute)  # other inputs: computed again
    assert len(calls) == 2
    # an edited result (same inputs) is not trusted: computed again, the edit replaced
    path = study.file(ALL_AT_ONCE)
    data = json.loads(path.read_text())
    data["F"][0][0] = 0.5
    path.write_text(json.dumps(data))
    assert study.read(ALL_AT_ONCE, AllAtOnce) is None
    restored = study.cached(ALL_AT_ONCE, AllAtOnce, {"seed": 2}, compute)
    assert len(calls) == 3 and restored.F[0, 0] == 1.0


def test_typed_results_round_trip_through_their_json():
    history = CoHistory(["kinematics"])
    history.record(4, np.array([[0.0], [2e-4]]), "system", epsilon=1e-4)
    optimum = Optimum(
        algorithm="amga", names=["a_x", "p0"], objective_names=["a_max", "l_max"], notes=["n"],
        stability={"cond1": Stability(ok=3, unstable=0, all_stable=True)}, epsilon=1e-4,
        Z=np.zeros((0, 2)), F=np.zeros((0, 2)), J=np.zeros((0, 1)), n_infeasible_dropped=2,
        final_Z=np.array([[1.1, 3e6], [1.2, 3.1e6]]), final_F=np.array([[30.0, 4.0], [31.0, np.nan]]),
        final_J=np.array([[2e-4], [3e-4]]), history=history,
        counts={"kinematics": {"asa_runs": 1, "short_circuits": 1}}, n_system_evals=4, wall_time=0.5)
    data = json.loads(json.dumps(optimum.to_dict(), allow_nan=False))
    back = Optimum.from_dict(data)
    assert back.to_dict() == data
    assert back.Z.shape == (0, 2) and np.isnan(back.final_F[1, 1])
    Z, F, relaxed = back.candidates  # nothing feasible: the final points are the candidates
    assert relaxed and np.array_equal(Z, optimum.final_Z)
    assert back.asa_runs() == 1 and back.stability["cond1"].all_stable

    candidate = Candidate(index=3, design={"p0": 3e6}, geometry={"valid": True}, landings={},
                          target={"p0": 3.1e6}, repaired=True,
                          checks={"cond1.a_max": Check(value=40.0, limit=50.0, ok=True)}, ok=True, failed=[])
    verification = Verification(algorithm="amga", from_infeasible_targets=True, margins={"alpha_deg": 0.01},
                                chosen=3, tried=[candidate])
    data = json.loads(json.dumps(verification.to_dict()))
    back = Verification.from_dict(data)
    assert back.chosen_candidate.checks["cond1.a_max"].limit == 50.0
    assert back.to_dict() == data


def test_tampered_settings_of_an_earlier_reproduce_are_one_line(copy_a):
    (copy_a / "reproduce.json").write_text(json.dumps({"settings": {**FULL.to_dict(), "co_evals": -5}}))
    with pytest.raises(RlvError, match="settings.co_evals: must be a whole number >= 2"):
        StudyDir(copy_a).settings()
    result = runner.invoke(app, ["optimize", str(copy_a), "-j", "1"])
    assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1
    assert "co_evals" in result.output
