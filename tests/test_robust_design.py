"""The robust stage end to end at tiny sizes (`rlv optimize DIR --robust` on a quick study): its
files, its rounds' conditions as CO subjects, the real landings in them, the Monte Carlos, the
report section; and its resumption without recomputing."""

import json

import pytest
from typer.testing import CliRunner

from rlv_mujoco.cli import app
from rlv_mujoco.robust_design import ROBUST_SUMMARY, RobustStudy, comparison_rows
from rlv_mujoco.study import StudyDir

runner = CliRunner()
TINY = ["--quick", "--samples", "26", "--validate", "0", "--evals", "60", "-j", "1", "--no-robust"]


@pytest.fixture(scope="module")
def robust_study(tmp_path_factory, reference_path):
    out = tmp_path_factory.mktemp("robust")
    made = runner.invoke(app, ["reproduce", str(reference_path), "--out", str(out), *TINY])
    assert made.exit_code == 0, made.output
    done = runner.invoke(app, ["optimize", str(out), "--robust", "-j", "1", "--json", str(out / "robust_run.json")])
    assert done.exit_code == 0, done.output
    return out, done.output, json.loads((out / "robust_run.json").read_text())


def test_the_round_adds_its_conditions_as_subjects_and_lands_in_them(robust_study, reference_cfg):
    out, _output, payload = robust_study
    result = StudyDir(out).read(ROBUST_SUMMARY, RobustStudy)
    assert result is not None and payload["robust"]["beta0"] == pytest.approx(2.782, abs=1e-3)
    (rnd,) = result.rounds
    assert rnd.conditions and all(name.startswith("r1_") for name in rnd.conditions)
    assert rnd.all_conditions == list(rnd.conditions)  # the first round: nothing earlier
    assert all(next(p for p in rnd.mpps if f"r1_{p['requirement']}" == name)["margin"] < 0 for name in rnd.conditions)
    optimum = json.loads((out / "robust" / "round1" / "optimize.json").read_text())
    subjects = optimum["history"]["subject_names"]
    assert [f"dynamics_{name}" for name in rnd.conditions] == subjects[-len(rnd.conditions):]
    for name, table in rnd.conditions.items():
        # each condition is a most probable failure point of the start design, on the beta-ball
        point = next(p for p in rnd.mpps if f"r1_{p['requirement']}" == name)
        assert sum(u * u for u in point["u"]) <= rnd.beta ** 2 * (1 + 1e-6)
        assert table["v_vertical"] == pytest.approx(point["condition"]["v_vertical"])
        # its own DOE of the study's plan, and the candidate's real landing in it
        assert (out / "robust" / "round1" / name / "doe.sqlite").is_file()
        if rnd.candidate is not None:
            assert name in rnd.candidate["landings"] and f"{name}.s_max" in rnd.candidate["checks"]


def test_the_monte_carlos_judge_every_design(robust_study):
    out, _output, _payload = robust_study
    result = StudyDir(out).read(ROBUST_SUMMARY, RobustStudy)
    rows = comparison_rows(result)
    assert [r["label"] for r in rows[:2]] == ["baseline", "two-condition AMGA optimum"]
    for row in rows:
        assert 0 <= row["failures"] <= row["samples"] and row["p_fail_low"] <= row["p_fail"] <= row["p_fail_high"]
    # the baseline row's own numbers: its changes are zero and its landings are the study's baseline
    assert rows[0]["a_max_change"] == pytest.approx(0.0)
    # 200 landings cannot show 0.27 % (1,109 at least): no round meets the target, nothing is accepted
    assert not result.accepted and result.robust is None and result.chosen_round is None
    (rnd,) = result.rounds
    assert rnd.acceptance is None and (rnd.montecarlo is None or rnd.montecarlo["samples"] <= 200)
    for figure in ("robust_rounds.png", "robust_mc_baseline.png", "robust_mc_two_condition.png"):
        assert (out / figure).stat().st_size > 1000


def test_a_rerun_reuses_the_stage(robust_study):
    out, _output, _payload = robust_study
    before = (out / ROBUST_SUMMARY).stat().st_mtime_ns
    again = runner.invoke(app, ["optimize", str(out), "--robust", "-j", "1"])
    assert again.exit_code == 0, again.output
    assert (out / ROBUST_SUMMARY).stat().st_mtime_ns == before
    assert "robust round" not in again.output  # nothing recomputed


def test_the_command_prints_the_comparison(robust_study):
    _out, output, _payload = robust_study
    assert "Across the touchdown dispersion" in output and "baseline" in output
    assert "no round's design met the target" in output
