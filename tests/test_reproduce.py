"""`rlv reproduce --quick` end to end at tiny sizes, and its resumption; `rlv optimize` on the
same directory; the Table 12 arithmetic."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rlv_mujoco.cli import app
from rlv_mujoco.landing import simulate
from rlv_mujoco.optim.landing_problem import Candidate
from rlv_mujoco.study.results import PAPER_CHANGES
from rlv_mujoco.study.steps import comparison, optimize_dir
from rlv_mujoco.study.results import Baseline
from rlv_mujoco.study.directory import StudyDir

runner = CliRunner()
TINY = ["--quick", "--samples", "26", "--validate", "0", "--evals", "60", "-j", "1", "--no-robust"]


@pytest.fixture(scope="module")
def study(tmp_path_factory, reference_path):
    out = tmp_path_factory.mktemp("reproduce")
    first = runner.invoke(app, ["reproduce", str(reference_path), "--out", str(out), *TINY,
                                "--json", str(out / "first.json")])
    assert first.exit_code == 0, first.output
    return out, json.loads((out / "first.json").read_text())


def test_reproduce_quick_writes_the_report(study, reference_cfg):
    out, summary = study
    assert summary["quick"] and summary["doe"]["evaluated"] == 26
    report = (out / "report.md").read_text()
    assert "QUICK RUN" in report and "not* the study's" in report
    for heading in ("Table 9", "Table 12", "Table 13", "Fig. 14", "Fig. 15"):
        assert heading in report
    for figure in ("fig15_pareto_fronts.png", "fig14_subject_histories.png"):
        assert f"]({figure})" in report and (out / figure).stat().st_size > 1000
    # the baseline row of Table 12 is the config's own design, simulated independently here
    a_max = simulate(reference_cfg, "cond1", record=False).a_max
    for algorithm in ("amga", "nsga2"):
        study_ = summary["studies"][algorithm]
        # at these sizes both algorithms do find a design meeting every requirement (the
        # regression test below pins which one)
        assert study_["chosen"] is not None, algorithm
        rows = {r["key"]: r for r in study_["comparison"]["table12"]}
        assert rows["a_max"]["baseline"] == pytest.approx(a_max, rel=1e-9)
        assert f"fig17_changes_{algorithm}.png" in report


def test_second_run_resumes_without_recomputing(study, reference_path):
    out, _ = study
    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("*.json")
              if p.name not in ("first.json", "reproduce.json")}
    stamps["surrogates.npz"] = (out / "surrogates.npz").stat().st_mtime_ns
    second = runner.invoke(app, ["reproduce", str(reference_path), "--out", str(out), *TINY,
                                 "--json", str(out / "second.json")])
    assert second.exit_code == 0, second.output
    summary = json.loads((out / "second.json").read_text())
    assert summary["doe"]["evaluated"] == 0 and summary["doe"]["resumed"] == 26
    assert {"baseline.json", "doe.sqlite", "surrogates.json", "optimize_amga.json",
            "optimize_nsga2.json", "all_at_once.json", "verification_amga.json",
            "verification_nsga2.json"} <= set(summary["reused"])
    for name, stamp in stamps.items():
        assert (out / name).stat().st_mtime_ns == stamp, f"{name} was rewritten"


def test_optimize_command_on_the_same_directory(study):
    out, _ = study
    result = runner.invoke(app, ["optimize", str(out), "--algorithm", "nsga2", "--seed", "1",
                                 "--evals", "60", "--json", str(out / "opt.json")])
    assert result.exit_code == 0, result.output
    data = json.loads((out / "opt.json").read_text())
    assert data["algorithm"] == "nsga2" and "verification" in data
    # the sizes of the study in DIR: the same CO as reproduce ran, so its result is reused
    assert data["optimum"]["inputs"]["co_evals"] == 60 and data["optimum"]["inputs"]["pop_size"] == 20
    assert data["optimum"]["n_system_evals"] == json.loads((out / "optimize_nsga2.json").read_text())["n_system_evals"]
    bad = runner.invoke(app, ["optimize", str(out), "--algorithm", "simplex"])
    assert bad.exit_code == 2 and "algorithm" in bad.output


def test_table12_percentages_by_hand():
    baseline = Baseline(design={"p0": 3.5e6},
                        geometry={"alpha_deg": 10.0, "l_max": 4.0, "margin": 0.2},
                        landings={"cond1": {"a_max": 40.0, "f_max": 2e5}, "cond2": {"c_min": 0.8, "s_max": 0.15}})
    optimum = Candidate(index=0, design={"p0": 2.8e6}, target={"p0": 2.8e6}, repaired=True, checks={},
                        ok=True, failed=[], geometry={"alpha_deg": 12.0, "l_max": 3.6, "margin": 0.3},
                        landings={"cond1": {"a_max": 26.0, "f_max": 1.7e5},
                                  "cond2": {"c_min": 0.9, "s_max": 0.12}},
                        predicted={"cond1.a_max": 27.3})
    tables = comparison(baseline, optimum)
    rows = {r["key"]: r for r in tables.table12}
    assert rows["a_max"]["change_percent"] == pytest.approx(-35.0)
    assert rows["f_max"]["change_percent"] == pytest.approx(-15.0)
    assert rows["L_max"]["change_percent"] == pytest.approx(-10.0)
    assert rows["e"]["change_percent"] == pytest.approx(50.0)
    assert rows["s_max"]["optimum"] == pytest.approx(120.0)  # mm
    assert rows["a_max"]["paper_percent"] == PAPER_CHANGES["a_max"] == -30.70
    assert tables.parameters[0]["change_percent"] == pytest.approx(-20.0)
    assert tables.table13 == [{"name": "cond1.a_max", "unit": "m/s²", "surrogate": 27.3, "real": 26.0,
                                  "error_percent": pytest.approx(5.0)}]


def test_optimize_needs_a_fitted_doe(tmp_path):
    missing = runner.invoke(app, ["optimize", str(tmp_path)])
    assert missing.exit_code == 2 and "doe.sqlite" in missing.output


# Recorded with `rlv reproduce configs/reference.toml --quick --samples 26 --validate 0 --evals 60
# -j 1`: first from commit df4d222's code, so that the study layer, the response registry and the
# ASA split had to give the same fronts, choices and tables (they did: that file is in the history,
# tests/data/tiny_study_df4d222.json); re-recorded on 2026-12-15 when the landing verdicts changed
# the landings themselves (the stick state of docs/friction.md moves every DOE landing slightly,
# and the search follows). A change of the numbers here must be one that changes the physics.
# Recorded on an Intel Xeon; on an AMD EPYC the chosen design differs by 7.6e-8 relative (libm and
# BLAS kernels round differently, and the searches amplify it), so a recorded value is compared at
# CROSS_MACHINE; that the same machine gives the same bits twice is test_same_machine_same_bits.
CROSS_MACHINE = 1e-6
RECORDED = json.loads((Path(__file__).parent / "data" / "tiny_study.json").read_text())


@pytest.mark.parametrize("algorithm", ["amga", "nsga2"])
def test_same_fronts_choices_and_tables_as_recorded(study, algorithm):
    out, summary = study
    expected = RECORDED["studies"][algorithm]
    with np.load(out / f"optimize_{algorithm}.npz") as front:
        for key in ("Z", "F", "J"):
            np.testing.assert_allclose(front[key], np.array(expected[key]).reshape(front[key].shape),
                                       rtol=CROSS_MACHINE, atol=1e-300, err_msg=key)
            assert front[key].shape[0] == len(expected[key])
    verification = summary["studies"][algorithm]["verification"]
    assert verification["chosen"] == expected["chosen"]
    assert [t["index"] for t in verification["tried"]] == expected["tried"]
    chosen = summary["studies"][algorithm]["chosen"]
    assert chosen["design"] == pytest.approx(expected["chosen_design"], rel=CROSS_MACHINE)
    comparison = summary["studies"][algorithm]["comparison"]
    table12 = {r["key"]: [r["baseline"], r["optimum"]] for r in comparison["table12"]}
    table13 = {r["name"]: [r["surrogate"], r["real"]] for r in comparison["table13"]}
    assert table12.pop("eta") and "eta" not in expected["table12"]  # a row added since (the efficiency)
    for table, recorded in ((table12, expected["table12"]), (table13, expected["table13"])):
        assert list(table) == list(recorded)
        for key, values in recorded.items():
            assert table[key] == pytest.approx(values, rel=CROSS_MACHINE), key
    all_at_once = json.loads((out / "all_at_once.json").read_text())["F"]
    np.testing.assert_allclose(all_at_once, RECORDED["all_at_once_F"], rtol=CROSS_MACHINE)
    assert summary["igd"] == pytest.approx(RECORDED["igd"], rel=CROSS_MACHINE)


def _untimed(value):
    """``value`` without its clock readings (and the digests of files that hold them), the one
    part that may differ."""
    if isinstance(value, dict):
        return {k: _untimed(v) for k, v in value.items()
                if k not in ("wall_time", "cpu_time", "step_wall_time", "inputs")}
    if isinstance(value, list):
        return [_untimed(v) for v in value]
    return value


def test_same_machine_same_bits(study, reference_path, tmp_path):
    """Determinism, apart from the cross-machine tolerance above: the same study from scratch in
    another directory on this machine gives the same fronts, choices and tables bit for bit."""
    out, first = study
    again = runner.invoke(app, ["reproduce", str(reference_path), "--out", str(tmp_path), *TINY,
                                "--json", str(tmp_path / "again.json")])
    assert again.exit_code == 0, again.output
    second = json.loads((tmp_path / "again.json").read_text())
    for algorithm in ("amga", "nsga2"):
        with np.load(out / f"optimize_{algorithm}.npz") as a, np.load(tmp_path / f"optimize_{algorithm}.npz") as b:
            for key in ("Z", "F", "J"):
                np.testing.assert_array_equal(a[key], b[key], err_msg=f"{algorithm} {key}")
        for key in ("chosen", "comparison", "verification"):
            assert _untimed(second["studies"][algorithm][key]) == _untimed(first["studies"][algorithm][key]), \
                (algorithm, key)
    assert second["igd"] == first["igd"]


def test_an_edited_optimum_is_recomputed_not_reused(study, tmp_path):
    out, _ = study
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    with np.load(copy / "optimize_amga.npz") as front:
        original = front["Z"].copy()
    path = copy / "optimize_amga.json"
    data = json.loads(path.read_text())
    data["Z"][0][0] += 0.01  # a hand edit: the inputs are unchanged, the content is not
    path.write_text(json.dumps(data))
    settings = StudyDir(copy).settings()  # the sizes the study ran with
    reused: list[str] = []
    optimum = optimize_dir(copy, "amga", seed=1, settings=settings, reused=reused, workers=1)
    assert "optimize_amga.json" not in reused
    np.testing.assert_array_equal(optimum.Z, original)  # computed again: the same front
    again: list[str] = []
    optimize_dir(copy, "amga", seed=1, settings=settings, reused=again, workers=1)
    assert again == ["optimize_amga.json"]
