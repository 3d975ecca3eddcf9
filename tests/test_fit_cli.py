"""`rlv fit DIR`: the Table 9 table, fit.json / --json, reuse of the validation designs, errors."""

from __future__ import annotations

import json
import math

import numpy as np
from typer.testing import CliRunner

from rlv_mujoco.cli import app
from rlv_mujoco.config import load_config
from rlv_mujoco.doe import run_doe
from rlv_mujoco.study.fit import load_surrogates

from conftest import REFERENCE

runner = CliRunner()
CALLS: list[int] = []


def linear_evaluator(raw: dict, design: dict, conditions: list[str]) -> list[dict]:
    """Responses linear in the unit-scaled design: every RBF kernel (with its polynomial tail)
    reproduces them, so the surrogates must be exact to round-off."""
    CALLS.append(1)
    space = raw["design_space"]
    u = [(design[k] - space[k][0]) / (space[k][1] - space[k][0]) for k in space]
    values = {"a_max": 20 + 5 * u[0] + 2 * u[1], "f_max": 1e5 * (1 + u[2]), "s_max": 0.3 + 0.1 * u[3],
              "c_min": 0.8 - 0.1 * u[4] + 0.05 * u[6]}
    return [{"condition": c, "status": "ok", "error": None, "wall_time": 0.0, "stable": True, **values}
            for c in conditions]


def test_fit_command_prints_table_writes_json_and_reuses_validation(tmp_path):
    cfg = load_config(REFERENCE)
    run_doe(cfg, tmp_path, 40, conditions=["cond1"], workers=1, seed=0, evaluator=linear_evaluator)
    target = tmp_path / "out.json"
    CALLS.clear()
    result = runner.invoke(app, ["fit", str(tmp_path), "--validate", "6", "--workers", "1", "--json", str(target)])
    assert result.exit_code == 0, result.output
    assert len(CALLS) == 6
    for text in ("cond1.a_max", "cond1.f_max", "cond1.s_max", "cond1.c_min", "CV R^2", "test R^2"):
        assert text in result.stdout
    data = json.loads(target.read_text())
    assert data == json.loads((tmp_path / "fit.json").read_text())
    assert data["validation"]["seed"] == 1  # the DOE's seed + 1
    for name, row in data["responses"].items():
        assert row["test_n"] == 6
        assert row["test_r2"] > 1 - 1e-8, name  # linear responses: exact
    assert math.isclose(data["responses"]["cond1.f_max"]["test_max_abs_error"], 0.0, abs_tol=1e-3)
    surrogates = load_surrogates(tmp_path)
    X = np.array([[np.mean(cfg.design_space[k]) for k in cfg.design_space]])
    assert np.isclose(surrogates.predict(X)["cond1.a_max"][0], 20 + 2.5 + 1.0, rtol=1e-9)
    # rerun: nothing simulated again
    CALLS.clear()
    again = runner.invoke(app, ["fit", str(tmp_path), "--validate", "6", "--workers", "1"])
    assert again.exit_code == 0, again.output
    assert CALLS == []
    assert "0 designs simulated now, 6 reused" in again.stdout


def test_fit_command_errors_are_one_line(tmp_path):
    result = runner.invoke(app, ["fit", str(tmp_path / "missing")])
    assert result.exit_code == 2
    assert "no doe.sqlite" in result.output
    assert len(result.output.strip().splitlines()) == 1
