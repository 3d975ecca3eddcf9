"""The robust stage end to end at tiny sizes (`rlv optimize DIR --robust` on a quick study): its
files, its rounds' conditions as CO subjects, the real landings in them, the Monte Carlos, the
report section; and its resumption without recomputing."""

import json

import pytest
from typer.testing import CliRunner

from rlv_mujoco.cli import app
from rlv_mujoco.errors import RlvError
from rlv_mujoco.robust_design import (ROBUST_QUICK, ROBUST_SUMMARY, RobustSettings, RobustStudy, _conditions,
                                      calibrated_beta, comparison_rows, design_index)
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
    # 200 acceptance landings cannot show 0.27 %: the quick stage designs for the target itself
    assert result is not None and payload["robust"]["beta"] == pytest.approx(2.782, abs=1e-3)
    rnd = result.rounds[0]
    if len(result.rounds) == 2:  # one CO at most, then the analysis of its design alone
        assert rnd.candidate is not None and result.rounds[1].all_conditions == []
        assert result.rounds[1].start_design == rnd.design and result.rounds[1].candidate is None
    assert len(result.rounds) <= 2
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
        (store,) = (out / "robust" / "round1").glob(f"{name}_*/doe.sqlite")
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
    assert len(rows) == 3 and rows[2]["label"] == result.final.label
    # 200 landings cannot show 0.27 % (1,109 at least): the final design is judged and refused
    assert not result.accepted and result.robust is None
    assert result.final.montecarlo["samples"] == 200 and result.final.montecarlo["seed"] == 3
    if result.final_round:
        assert result.final.design == result.rounds[result.final_round - 1].design
    rnd = result.rounds[0]
    assert rnd.montecarlo is None or (rnd.montecarlo["samples"] <= 100 and rnd.montecarlo["seed"] == 1)
    for figure in ("robust_rounds.png", "robust_mc_baseline.png", "robust_mc_two_condition.png",
                   "robust_mc_robust.png"):
        assert (out / figure).stat().st_size > 1000


def test_the_report_section_says_what_the_stage_stored(robust_study):
    from rlv_mujoco.report import robust_lines
    from rlv_mujoco.robust_design import STOPS

    out, _output, _payload = robust_study
    result = StudyDir(out).read(ROBUST_SUMMARY, RobustStudy)
    text = "\n".join(robust_lines(result))
    assert STOPS[result.stop] in text and result.final.label in text and "**NOT accepted" in text
    for row in comparison_rows(result):  # each design's count, seed and bound, as stored
        assert f"| {row['label']} | {row['failures']} / {row['samples']} (seed {row['seed']}) |" in text
        assert f"{100 * row['p_fail_upper']:.3f} %" in text
    for rnd in result.rounds:  # one row per round, its conditions in full (they can be landed again)
        assert f"| {rnd.round} | {rnd.beta:.3f} |" in text
        for table in rnd.conditions.values():
            assert f"pitch {table['pitch_deg']:.2f} deg toward {table['pitch_heading_deg']:.1f} deg" in text


def test_a_new_acceptance_seed_lands_only_the_acceptance(robust_study, tmp_path):
    import shutil
    from dataclasses import replace

    from rlv_mujoco.robust_design import ROBUST_QUICK, robust_design

    out, _output, _payload = robust_study
    copy = tmp_path / "study"
    shutil.copytree(out, copy)
    before = {p.name: p.stat().st_mtime_ns for p in (copy / "robust").glob("round*.json")}
    said = []
    result = robust_design(copy, settings=StudyDir(copy).settings(), robust=replace(ROBUST_QUICK, acceptance_seed=7),
                           workers=1, log=said.append)
    assert result.final.montecarlo["seed"] == 7 and result.final.montecarlo["samples"] == 200
    # the rounds, their searches and COs are reused: none of them ran again
    assert {p.name: p.stat().st_mtime_ns for p in (copy / "robust").glob("round*.json")} == before
    assert not [line for line in said if "failure at beta" in line or "CO with" in line]
    assert len(list((copy / "robust").glob("acceptance_*_seed7"))) == 1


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
    assert "NOT accepted" in output


def test_design_index_gives_the_acceptance_its_power():
    from scipy.stats import binom, norm

    beta, p = design_index(0.0027, RobustSettings())
    # 4000 fresh landings accept with at most 5 failures; designed so that happens 80 % of the time
    assert binom.cdf(5, 4000, p) == pytest.approx(0.8, rel=1e-9) and beta == pytest.approx(norm.isf(p))
    assert beta == pytest.approx(3.097, abs=1e-3)
    beta, p = design_index(0.0027, RobustSettings(acceptance_samples=2000))  # at most 1 failure
    assert binom.cdf(1, 2000, p) == pytest.approx(0.8, rel=1e-9) and beta == pytest.approx(3.344, abs=1e-3)
    assert design_index(0.0027, RobustSettings(beta=3.0)) == (3.0, pytest.approx(norm.sf(3.0)))
    assert design_index(0.0027, ROBUST_QUICK)[0] == pytest.approx(norm.isf(0.0027))


def _point(requirement, margin, limit, u):
    return {"requirement": requirement, "margin": margin, "limit": limit, "u": u, "beta": 3.0,
            "condition": {"v_vertical": 2.0 + margin}}


def test_conditions_keep_the_broken_points_beyond_the_tolerance_one_per_neighbourhood():
    points = [_point("stroke", -0.0005, 0.165, [3.0, 0.0]),     # -0.3 % of its limit: on it
              _point("clearance", -0.05, 0.5, [0.0, 3.0]),      # -10 %: broken
              _point("acceleration", +1.0, 60.0, [0.0, -3.0]),  # holds
              _point("stroke", -0.01, 0.165, [0.1, 2.9])]       # -6 %, 0.14 from the clearance point
    assert _conditions(2, points, merge_distance=0.5, converged_margin=0.005) == {
        "r2_clearance": {"description": "robust round 2: most probable clearance failure at beta 3.000 "
                                        "(docs/robust.md)", "v_vertical": 1.95}}
    kept = _conditions(2, points, merge_distance=0.1, converged_margin=0.005)
    assert list(kept) == ["r2_clearance", "r2_stroke"] and kept["r2_stroke"]["v_vertical"] == pytest.approx(1.99)
    assert _conditions(2, points, merge_distance=0.1, converged_margin=0.2) == {}
    bad = (("power", 1.0), ("converged_margin", 0.0), ("rounds", 0), ("check_seed", -1), ("merge_distance", 0.0),
           ("acceptance_seed", 1))  # the check's seed: the acceptance would land what the rounds saw
    for name, value in bad:
        with pytest.raises(RlvError, match=f"robust.{name}"):
            RobustSettings(**{name: value})


def test_a_converged_design_that_its_monte_carlo_fails_raises_beta_by_the_measured_factor():
    from scipy.stats import norm

    beta, p = design_index(0.0027, RobustSettings(acceptance_samples=2000))  # 3.344, 0.041 %
    # 1 failure in 2000 passes the acceptance rule itself: no raise
    assert calibrated_beta(beta, p, {"failures": 1, "samples": 2000, "verdict": "undecided"}, 0.0027) is None
    # 3 in 2000: FORM's 0.041 % was off by c = 0.15 % / 0.041 % = 3.64; Phi(-beta') = p / c
    raised = calibrated_beta(beta, p, {"failures": 3, "samples": 2000, "verdict": "undecided"}, 0.0027)
    assert norm.sf(raised) == pytest.approx(p * p / 0.0015, rel=1e-9) and raised == pytest.approx(3.69, abs=0.01)
    # stopped early by the sequential rule: a failing verdict raises whatever the count says
    early = calibrated_beta(beta, p, {"failures": 9, "samples": 250, "verdict": "fails"}, 0.0027)
    assert norm.sf(early) == pytest.approx(p * p / (9 / 250), rel=1e-9)
    # a factor near 1 still moves beta by at least 0.1
    assert calibrated_beta(3.0, 0.0012, {"failures": 3, "samples": 2000, "verdict": "undecided"}, 0.0027) == \
        pytest.approx(3.1)
