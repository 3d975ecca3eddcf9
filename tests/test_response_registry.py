"""Adding a response is one registry entry: a fixture registers one (the deepest footpad
penetration, with its time and a value per leg) and it shows in the registry, in a landing's JSON
(``rlv simulate --json``) on both physics paths, in a DOE store's columns and in the study
report's Table 12, with the value worked out here from the trajectory's own arrays."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from rlv_mujoco import responses
from rlv_mujoco.cli import app, landing_rows
from rlv_mujoco.config import apply_design, load_config
from rlv_mujoco.doe import DoeStore, run_doe
from rlv_mujoco.landing import simulate
from rlv_mujoco.optim.landing_problem import Candidate
from rlv_mujoco.responses import Response
from rlv_mujoco.study.report import table12_markdown
from rlv_mujoco.study.results import Baseline
from rlv_mujoco.study.steps import comparison

from conftest import REFERENCE

SHORT = {"conditions.cond1.duration": 0.05}


def _deepest(run):
    """From the recorded arrays: the largest pad penetration (m) and when."""
    penetration = -run.trajectory.pad_distance
    k = np.unravel_index(int(np.argmax(penetration)), penetration.shape)[0]
    return float(penetration[k].max()), float(run.trajectory.time[k])


@pytest.fixture
def penetration_response(monkeypatch):
    entry = Response("penetration_max", "m", "deepest pad penetration", time="t_penetration_max",
                     per_leg=True, scale=1e3, display_unit="mm", digits=2, compute=_deepest,
                     compute_legs=lambda run: [float(-run.trajectory.pad_distance[:, i].min())
                                               for i in range(run.trajectory.pad_distance.shape[1])],
                     compared="cond1")
    monkeypatch.setattr(responses, "LANDING_RESPONSES", responses.LANDING_RESPONSES + (entry,))
    return entry


def _by_hand(trajectory) -> tuple[float, float, list[float]]:
    """Independently of the entry: the deepest point below the ground over the whole run."""
    depth = -trajectory.pad_distance  # (n, legs), positive inside the ground
    row, _ = np.unravel_index(np.argmax(depth), depth.shape)
    return depth.max(), trajectory.time[row], [depth[:, leg].max() for leg in range(depth.shape[1])]


def test_the_entry_is_in_the_registry(penetration_response):
    assert responses.response("cond1.penetration_max") is penetration_response
    keys = responses.response_keys()
    assert keys[-2:] == ("penetration_max", "t_penetration_max")
    assert responses.per_leg_keys(4)[-4:] == tuple(f"penetration_max_{i}" for i in range(4))


@pytest.mark.parametrize("model", ["callbacks", "native"])
def test_a_landing_computes_it_once_and_its_json_carries_it(penetration_response, model, tmp_path):
    cfg = load_config(REFERENCE, {**SHORT, "physics.model": model})
    result = simulate(cfg, "cond1")  # each path's own step, as `rlv simulate` takes without --timestep
    value, time, legs = _by_hand(result.trajectory)
    assert 0.0 < value < 0.05  # the pads do go in, by millimetres
    assert result.penetration_max == value and result.t_penetration_max == time
    assert result.extra == {"penetration_max": value, "t_penetration_max": time}
    assert [leg["penetration_max"] for leg in result.legs] == legs
    as_dict = result.to_dict()
    assert as_dict["penetration_max"] == value and list(as_dict)[-5:-3] == ["penetration_max", "t_penetration_max"]

    out = tmp_path / "landing.json"
    done = CliRunner().invoke(app, ["simulate", str(REFERENCE), "-c", "cond1", "--set", "conditions.cond1.duration=0.05",
                                    "--set", f'physics.model="{model}"', "--json", str(out)])
    assert done.exit_code == 0, done.output
    written = json.loads(out.read_text())
    assert (written["penetration_max"], written["t_penetration_max"]) == (value, time)
    assert [leg["penetration_max"] for leg in written["legs"]] == legs
    rows = {label: (shown, unit) for label, shown, unit in landing_rows(result, cfg)}  # the CLI's table
    assert rows["deepest pad penetration penetration_max"] == (f"{1e3 * value:.2f}", f"mm at {time:.3f} s")


def test_a_doe_stores_it_in_its_own_columns(penetration_response, tmp_path):
    cfg = load_config(REFERENCE, SHORT)
    run_doe(cfg, tmp_path, samples=2, conditions=["cond1"], workers=1, seed=3, plan_options={"iterations": 5})
    with DoeStore(tmp_path) as store:
        columns = store.columns()
        rows = store.results()
        names, _ = store.plan()
    assert {"penetration_max", "t_penetration_max", "penetration_max_0", "penetration_max_3"} <= set(columns)
    assert all(row["status"] == "ok" for row in rows)
    row = rows[0]
    landing = simulate(apply_design(cfg, {name: row[name] for name in names}), "cond1")  # the DOE's landing again
    value, time, legs = _by_hand(landing.trajectory)
    assert row["penetration_max"] == value and row["t_penetration_max"] == time
    assert [row[f"penetration_max_{i}"] for i in range(4)] == legs


def test_the_report_table_compares_it(penetration_response):
    """Table 12 of a study (the comparison and its markdown) gains the response's row, with its
    change worked out here."""
    geometry = {"alpha_deg": 10.0, "l_max": 4.0, "margin": 0.2}

    def landings(depth):
        return {"cond1": {"a_max": 30.0, "f_max": 1e5, "eta": 0.7, "penetration_max": depth},
                "cond2": {"c_min": 0.8, "s_max": 0.15}}

    baseline = Baseline(design={}, geometry=geometry, landings=landings(0.004))
    chosen = Candidate(index=0, design={}, target={}, repaired=False, checks={}, ok=True, failed=[],
                       geometry=geometry, landings=landings(0.003), predicted={})
    table = comparison(baseline, chosen)
    row = {r["key"]: r for r in table.table12}["penetration_max"]
    assert row["label"] == "penetration_max cond1 (mm)"
    assert (row["baseline"], row["optimum"]) == pytest.approx((4.0, 3.0))  # in the table's unit, mm
    assert row["change_percent"] == pytest.approx(-25.0) and row["paper_percent"] is None
    assert "| penetration_max cond1 (mm) | 4 | 3 | -25.00 | - |" in table12_markdown(table)
