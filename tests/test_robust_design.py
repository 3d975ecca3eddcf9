"""The robust stage end to end at tiny sizes (`rlv optimize DIR --robust` on a quick study): its
files, its search on common touchdowns, the acceptance and the estimates, the report section, the
figure, and its resumption without recomputing."""

import json
import shutil
from dataclasses import replace

import pytest
from typer.testing import CliRunner

from rlv_mujoco.cli import app
from rlv_mujoco.errors import RlvError
from rlv_mujoco.robust.search import SearchSettings
from rlv_mujoco.study.results import ROBUST_QUICK, ROBUST_SUMMARY, STOPS, RobustSettings, RobustStudy
from rlv_mujoco.study.robust import comparison_rows, design_index, robust_design
from rlv_mujoco.study.directory import StudyDir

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


def test_the_search_judges_designs_on_its_common_touchdowns(robust_study, reference_cfg):
    out, _output, payload = robust_study
    result = StudyDir(out).read(ROBUST_SUMMARY, RobustStudy)
    # 200 acceptance landings cannot show 0.27 %: the quick stage holds the target itself
    assert result.design_probability == pytest.approx(0.0027)
    (search,) = result.searches  # typed, as the stage passed them: StartSearch, SearchResult, SearchRound
    assert search.start == "baseline" and search.result.rounds
    first = search.result.rounds[0]
    assert first.start == payload["robust"]["baseline"]["design"]
    assert len(first.tail) == ROBUST_QUICK.search.tail_set and max(first.tail) < ROBUST_QUICK.search.landings
    evaluation = search.result.evaluation
    if evaluation is not None:  # its design holds every requirement on the touchdowns it saw
        assert all(v >= 0 for v in evaluation.constraints.values())
        assert result.final.design == evaluation.design
    # robust.json lists each search flat, as --json prints it, and reads back to the same objects
    assert payload["robust"]["searches"][0]["rounds"][0]["tail"] == first.tail
    assert RobustStudy.from_dict(result.to_dict()).searches == result.searches
    assert (out / "robust" / "search_baseline.json").is_file() and (out / "robust" / "search_baseline.sqlite").is_file()


def test_the_monte_carlos_and_estimates_judge_every_design(robust_study):
    out, _output, _payload = robust_study
    result = StudyDir(out).read(ROBUST_SUMMARY, RobustStudy)
    rows = comparison_rows(result)
    assert [r["label"] for r in rows[:2]] == ["baseline", "two-condition AMGA optimum"]
    for row in rows:
        assert 0 <= row["failures"] <= row["samples"] and row["p_fail_low"] <= row["p_fail"] <= row["p_fail_high"]
    assert rows[0]["a_max_change"] == pytest.approx(0.0)
    # 200 landings cannot show 0.27 % (1,109 at least): the final design is judged and refused
    assert not result.accepted and result.robust is None
    assert result.final.montecarlo["samples"] == 200 and result.final.montecarlo["seed"] == 3
    # P(fail) estimated for the final design and the baseline, with the landings they took
    for row in (rows[0], rows[-1]):
        assert row["p_fail_estimate"] is not None and row["p_fail_cov"] > 0 and row["estimate_landings"] >= 50
    assert result.landings["search"] > 0 and result.landings["subset simulation"] > 0
    for figure in ("robust_price.png", "robust_mc_baseline.png", "robust_mc_two_condition.png",
                   "robust_mc_robust.png"):
        assert (out / figure).stat().st_size > 1000


def test_the_report_section_says_what_the_stage_stored(robust_study):
    from rlv_mujoco.study.report import robust_lines

    out, _output, _payload = robust_study
    result = StudyDir(out).read(ROBUST_SUMMARY, RobustStudy)
    text = "\n".join(robust_lines(result))
    assert STOPS[result.stop] in text and result.final.label in text and "**NOT accepted" in text
    for row in comparison_rows(result):  # each design's count, seed and bound, as stored
        assert f"| {row['label']} | {row['failures']} / {row['samples']} (seed {row['seed']}) |" in text
        assert f"{100 * row['p_fail_upper']:.3f} %" in text
    assert "robust_price.png" in text and f"c.o.v. {comparison_rows(result)[0]['p_fail_cov']:.2f}" in text


def test_the_final_design_is_a_file_montecarlo_reads(robust_study, reference_cfg):
    from rlv_mujoco.robust import load_design

    out, _output, _payload = robust_study
    result = StudyDir(out).read(ROBUST_SUMMARY, RobustStudy)
    data = json.loads((out / "robust_design.json").read_text())
    assert load_design(out / "robust_design.json", reference_cfg) == result.final.design
    assert data["accepted"] is False and data["acceptance"]["samples"] == 200
    assert data["p_fail_estimate"] == result.final.estimate["p_fail"]


def test_a_new_acceptance_seed_lands_only_the_acceptance(robust_study, tmp_path):
    out, _output, _payload = robust_study
    copy = tmp_path / "study"
    shutil.copytree(out, copy)
    before = (copy / "robust" / "search_baseline.json").stat().st_mtime_ns
    said = []
    result = robust_design(copy, settings=StudyDir(copy).settings(), robust=replace(ROBUST_QUICK, acceptance_seed=7),
                           workers=1, log=said.append)
    assert result.final.montecarlo["seed"] == 7 and result.final.montecarlo["samples"] == 200
    # the search is reused: it did not run again
    assert (copy / "robust" / "search_baseline.json").stat().st_mtime_ns == before
    assert not [line for line in said if "robust search" in line]
    assert len(list((copy / "robust").glob("acceptance_*_seed7"))) == 1


def test_a_rerun_reuses_the_stage(robust_study):
    out, _output, _payload = robust_study
    before = (out / ROBUST_SUMMARY).stat().st_mtime_ns
    again = runner.invoke(app, ["optimize", str(out), "--robust", "-j", "1"])
    assert again.exit_code == 0, again.output
    assert (out / ROBUST_SUMMARY).stat().st_mtime_ns == before
    assert "robust search" not in again.output  # nothing recomputed


def test_the_command_prints_the_comparison(robust_study):
    _out, output, _payload = robust_study
    assert "Across the touchdown dispersion" in output and "baseline" in output
    assert "NOT accepted" in output


def test_design_probability_gives_the_acceptance_its_power():
    from scipy.stats import binom, norm

    beta, p = design_index(0.0027, RobustSettings())
    # 4000 fresh landings accept with at most 5 failures; designed so that happens 80 % of the time
    assert binom.cdf(5, 4000, p) == pytest.approx(0.8, rel=1e-9) and beta == pytest.approx(norm.isf(p))
    assert p == pytest.approx(0.000976, rel=1e-3)
    beta, p = design_index(0.0027, RobustSettings(acceptance_samples=2000))  # at most 1 failure
    assert binom.cdf(1, 2000, p) == pytest.approx(0.8, rel=1e-9)
    assert design_index(0.0027, ROBUST_QUICK)[1] == pytest.approx(0.0027)


def test_robust_settings_are_checked():
    bad = (("power", 1.0), ("acceptance_samples", 0), ("acceptance_seed", 1),  # the search's seed
           ("compare_seed", 3), ("tighten", 1.0), ("subset_samples", 15), ("starts", ()),
           ("starts", ("baseline", "baseline")), ("starts", ("elsewhere",)), ("algorithm", "ga"))
    for name, value in bad:
        with pytest.raises(RlvError, match="robust."):
            RobustSettings(**{name: value})
    with pytest.raises(RlvError, match="robust.acceptance_seed"):  # a tightening's seed is the search's
        RobustSettings(search=SearchSettings(seed=4), acceptance_seed=3, tightenings=1)


def test_a_refused_design_is_searched_again_by_one_round_at_the_last_step():
    """continuation (docs/robust.md, Acceptance): one round, the last round's sizes, the step the
    search's last round had (four rounds from 0.25: 0.25 / 2^3), everything else as searched."""
    from rlv_mujoco.study.robust import continuation
    searched = SearchSettings(rounds=4, sigma=0.25, schedule=[[20, 12, 200]], tail_set=60, tail=40, max_evals=150)
    again = continuation(searched)
    assert (again.rounds, again.sigma, again.schedule) == (1, 0.03125, ())
    assert again.sizes(1) == (60, 40, 150) and again.seed == searched.seed and again.landings == searched.landings
