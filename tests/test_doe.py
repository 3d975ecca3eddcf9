"""DOE machinery: plans, store, runners (local pool, Dask), resume after SIGKILL, sensitivity.

Most tests use a cheap analytic evaluator with the same output keys as the real one, so the
expected numbers are known exactly here; one test runs the real landing evaluator.
"""

from __future__ import annotations

import csv
import math
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import qmc

from rlv_mujoco.config import load_config, with_overrides
from rlv_mujoco.doe import (
    DoeStore,
    evaluate_sample,
    main_effects,
    make_plan,
    maximin_lhs,
    min_distance,
    phi_p,
    run_doe,
    scale_to_bounds,
    sensitivity,
    sensitivity_ranking,
)
from rlv_mujoco.errors import ConfigError, RlvError
from rlv_mujoco.figures import plot_main_effects

ROOT = Path(__file__).resolve().parents[1]
TESTS_DIR = Path(__file__).resolve().parent
REFERENCE = ROOT / "configs" / "reference.toml"
CONDITIONS = ["cond1", "cond2"]
FAST_PLAN = {"iterations": 10}  # the plan's quality is tested on its own; keep DOE tests quick


def reference_config():
    return load_config(REFERENCE)


# -- fake evaluators (top level: they are pickled to worker processes) -------------------------


def fake_responses(design: dict, condition: str) -> dict:
    """Analytic stand-ins for the landing responses: known functions of the design."""
    bump = 1.0 if condition == "cond2" else 0.0
    p0 = design["p0"] / 1e6
    orifice = design["orifice_comp"] * 1e4
    return {
        "a_max": 20.0 + 6.0 * p0 - 10.0 * orifice + bump,
        "f_max": 1e5 * (1.0 + 0.1 * p0) + 1e3 * bump,
        "s_max": 0.10 + 0.02 * design["c_x"] - 0.01 * p0,
        "c_min": 0.6 + 0.1 * design["c_y"] - 0.05 * bump,
    }


def fake_evaluator(raw_config: dict, design: dict, conditions: list) -> list:
    l_max = math.hypot(design["c_x"] - design["a_x"], design["c_y"] - design["a_y"])
    geometry_columns = {
        "alpha_deg": 10.0 + 20.0 * (design["a_y"] - 1.4),
        "l_max": l_max,
        "margin": 0.1 + design["b_y"],
        "geometry_valid": True,
        "geometry_reason": None,
    }
    rows = []
    for condition in conditions:
        if design["c_y"] < -1.3:  # a made-up failure region, about 20 % of the range
            rows.append({"condition": condition, "status": "failed",
                         "error": f"fake: c_y {design['c_y']:.3f} too low", "wall_time": 0.0,
                         **geometry_columns})
            continue
        responses = fake_responses(design, condition)
        rows.append({
            "condition": condition, "status": "ok", "error": None, "wall_time": 0.001,
            **geometry_columns, **responses,
            "stable": True,
            "f_max_0": responses["f_max"], "f_max_1": 0.5 * responses["f_max"],
            "f_max_2": 0.0, "f_max_3": 0.5 * responses["f_max"],
            "s_max_0": responses["s_max"], "s_max_1": 0.0, "s_max_2": 0.0, "s_max_3": 0.0,
        })
    return rows


def slow_fake_evaluator(raw_config: dict, design: dict, conditions: list) -> list:
    time.sleep(0.15)
    return fake_evaluator(raw_config, design, conditions)


def comparable(rows):
    """Stored rows without the wall clock, keyed by (sample, condition)."""
    return {(r["sample"], r["condition"]): {k: v for k, v in r.items() if k != "wall_time"}
            for r in rows}


# -- plan -----------------------------------------------------------------------------------


def test_min_distance_and_phi_p_match_brute_force():
    rng = np.random.default_rng(5)
    points = rng.random((9, 3))
    pairs = [np.linalg.norm(points[i] - points[j]) for i, j in combinations(range(9), 2)]
    assert min_distance(points) == pytest.approx(min(pairs), rel=1e-12)
    assert phi_p(points, p=10) == pytest.approx(sum(d ** -10 for d in pairs) ** 0.1, rel=1e-10)


def test_maximin_plan_beats_plain_lhs_and_stays_latin():
    n, d = 60, 7
    result = maximin_lhs(n, d, seed=11, iterations=60)
    plain = qmc.LatinHypercube(d, seed=np.random.default_rng(11)).random(n)
    pairs = [np.linalg.norm(result.unit[i] - result.unit[j]) for i, j in combinations(range(n), 2)]
    assert result.min_distance == pytest.approx(min(pairs), rel=1e-12)
    assert result.min_distance > 1.5 * min_distance(plain)
    assert result.initial_min_distance == pytest.approx(min_distance(plain), rel=1e-12)
    # still a Latin hypercube: one point in each of the n strata of every column
    for column in result.unit.T:
        assert sorted(np.floor(column * n).astype(int)) == list(range(n))


def test_plan_at_the_paper_size_reaches_the_documented_spacing():
    # docs/method.md: an ESE search reaches 0.32-0.40 for 2000 points in 8 dimensions (plain LHS: 0.13)
    result = maximin_lhs(2000, 8, seed=0, iterations=5)
    assert result.initial_min_distance < 0.16
    assert result.min_distance > 0.3


def test_plan_is_deterministic_for_a_seed():
    a = maximin_lhs(30, 4, seed=3, iterations=15)
    b = maximin_lhs(30, 4, seed=3, iterations=15)
    c = maximin_lhs(30, 4, seed=4, iterations=15)
    assert np.array_equal(a.unit, b.unit)
    assert not np.array_equal(a.unit, c.unit)


def test_plan_scales_to_the_design_bounds():
    unit = np.array([[0.0, 1.0], [0.5, 0.25]])
    scaled = scale_to_bounds(unit, [(1.0, 3.0), (-2.0, 2.0)])
    assert np.allclose(scaled, [[1.0, 2.0], [2.0, -1.0]])
    plan = make_plan({"a_x": (1.05, 1.22), "p0": (2.5e6, 5e6)}, 10, seed=1, iterations=5)
    assert plan.points.shape == (10, 2)
    assert np.all(plan.points[:, 0] >= 1.05) and np.all(plan.points[:, 0] <= 1.22)
    assert np.all(plan.points[:, 1] >= 2.5e6) and np.all(plan.points[:, 1] <= 5e6)
    assert plan.design(0) == {"a_x": plan.points[0, 0], "p0": plan.points[0, 1]}


def test_plan_rejects_bad_sizes():
    with pytest.raises(RlvError, match="samples"):
        maximin_lhs(1, 3)
    with pytest.raises(RlvError, match="even"):
        maximin_lhs(10, 3, p=7)


# -- run, store, resume ---------------------------------------------------------------------


def test_doe_stores_what_the_evaluator_returns_and_same_seed_gives_same_results(tmp_path):
    cfg = reference_config()
    kwargs = dict(samples=12, conditions=CONDITIONS, workers=2, seed=7,
                  evaluator=fake_evaluator, plan_options=FAST_PLAN)
    calls = []
    first = run_doe(cfg, tmp_path / "a", progress=lambda done, total: calls.append((done, total)),
                    **kwargs)
    second = run_doe(cfg, tmp_path / "b", **{**kwargs, "workers": 1})  # in-process this time
    assert calls[0] == (0, 12) and calls[-1] == (12, 12) and len(calls) == 13
    assert first["evaluated"] == second["evaluated"] == 12 and first["resumed"] == 0
    with DoeStore(tmp_path / "a") as a, DoeStore(tmp_path / "b") as b:
        rows_a, rows_b = a.results(), b.results()
        names, points = a.plan()
    assert comparable(rows_a) == comparable(rows_b)
    assert len(rows_a) == 24
    # each row holds the design of its sample and the evaluator's numbers for it
    for row in rows_a:
        design = dict(zip(names, points[row["sample"]]))
        assert {n: row[n] for n in names} == design
        expected = fake_evaluator(cfg.raw, design, [row["condition"]])[0]
        assert row["status"] == expected["status"]
        if row["status"] == "ok":
            for key in ("a_max", "f_max", "s_max", "c_min", "l_max", "f_max_1"):
                assert row[key] == expected[key]
            assert row["stable"] == 1
    # the plan covers the bounds of the config
    for j, name in enumerate(names):
        lo, hi = cfg.design_space[name]
        assert lo <= points[:, j].min() and points[:, j].max() <= hi
    # a rerun of a finished DOE evaluates nothing and changes nothing
    again = run_doe(cfg, tmp_path / "a", **kwargs)
    assert again["evaluated"] == 0 and again["resumed"] == 12
    with DoeStore(tmp_path / "a") as a:
        assert comparable(a.results()) == comparable(rows_a)


def test_store_never_duplicates_a_sample_condition_pair(tmp_path):
    with DoeStore(tmp_path) as store:
        store.initialise({"names": ["u"], "conditions": ["c"]}, ["u"], np.array([[0.5], [0.7]]))
        row = {"condition": "c", "status": "ok", "error": None, "wall_time": 0.1, "a_max": 1.0}
        assert store.add_sample_results(0, {"u": 0.5}, [row]) == 1
        assert store.add_sample_results(0, {"u": 0.5}, [{**row, "a_max": 2.0}]) == 0
        assert store.add_sample_results(1, {"u": 0.7}, [{**row, "new_key": 4}]) == 1
        rows = store.results()
    assert [(r["sample"], r["a_max"]) for r in rows] == [(0, 1.0), (1, 1.0)]
    assert rows[0]["new_key"] is None and rows[1]["new_key"] == 4
    with DoeStore(tmp_path) as store:  # reopened: the column added on the fly is there
        assert "new_key" in store.columns() and store.done() == {(0, "c"), (1, "c")}


def test_rich_progress_helper_draws_the_count(tmp_path):
    import io

    from rich.console import Console

    from rlv_mujoco.doe import rich_progress

    buffer = io.StringIO()
    with rich_progress("DOE", console=Console(file=buffer, width=100)) as progress:
        run_doe(reference_config(), tmp_path, samples=3, conditions=CONDITIONS, workers=1,
                evaluator=fake_evaluator, plan_options={"iterations": 2}, progress=progress)
    assert "3/3" in buffer.getvalue()


def test_failed_samples_are_kept_with_their_reason(tmp_path):
    cfg = reference_config()
    summary = run_doe(cfg, tmp_path, samples=20, conditions=CONDITIONS, workers=1, seed=2,
                      evaluator=fake_evaluator, plan_options=FAST_PLAN)
    with DoeStore(tmp_path) as store:
        rows = store.results()
    failed = [r for r in rows if r["status"] == "failed"]
    expected_failed = [r for r in rows if r["c_y"] < -1.3]
    assert failed and failed == expected_failed  # the LHS puts 4 of 20 below -1.3
    for row in failed:
        assert row["error"] == f"fake: c_y {row['c_y']:.3f} too low"
        assert row["a_max"] is None
        assert row["l_max"] is not None  # the geometry responses are kept
    n_failed = len(failed) // 2
    assert summary["counts"] == {c: {"ok": 20 - n_failed, "failed": n_failed} for c in CONDITIONS}


def test_resume_refuses_a_directory_made_with_other_settings(tmp_path):
    cfg = reference_config()
    kwargs = dict(samples=4, conditions=CONDITIONS, workers=1, seed=1,
                  evaluator=fake_evaluator, plan_options={"iterations": 2})
    run_doe(cfg, tmp_path, **kwargs)
    other = with_overrides(cfg, {"vehicle.mass": 6100.0})
    with pytest.raises(RlvError, match="different config") as info:
        run_doe(other, tmp_path, **kwargs)
    assert "\n" not in str(info.value)
    with pytest.raises(RlvError, match="different plan seed"):
        run_doe(cfg, tmp_path, **{**kwargs, "seed": 2})
    with pytest.raises(RlvError, match="different number of samples"):
        run_doe(cfg, tmp_path, **{**kwargs, "samples": 5})
    with pytest.raises(RlvError, match="different conditions"):
        run_doe(cfg, tmp_path, **{**kwargs, "conditions": ["cond1"]})
    with pytest.raises(RlvError, match="different evaluator"):
        run_doe(cfg, tmp_path, **{**kwargs, "evaluator": slow_fake_evaluator})


def test_bad_arguments_raise_one_line_errors(tmp_path):
    cfg = reference_config()
    with pytest.raises(ConfigError, match="conditions.nope"):
        run_doe(cfg, tmp_path, samples=4, conditions=["nope"], evaluator=fake_evaluator)
    with pytest.raises(ConfigError, match="samples"):
        run_doe(cfg, tmp_path, samples=0, conditions=CONDITIONS, evaluator=fake_evaluator)
    with pytest.raises(ConfigError, match="workers"):
        run_doe(cfg, tmp_path, samples=4, conditions=CONDITIONS, workers=0, evaluator=fake_evaluator)


def _count_rows(database: Path) -> int:
    try:
        with sqlite3.connect(f"file:{database}?mode=ro", uri=True, timeout=5) as conn:
            return conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]
    except sqlite3.OperationalError:  # not created yet
        return 0


def _doe_in_a_subprocess(tmp_path, out: Path, n: int, rows: int = 8) -> subprocess.Popen:
    """A DOE of ``n`` slow fake samples on 2 workers in its own process group (its KeyboardInterrupt
    ends it with 'interrupted', exit 130, as the CLI does), returned once ``rows`` rows are stored."""
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(TESTS_DIR)!r})
        from test_doe import reference_config, slow_fake_evaluator
        from rlv_mujoco.doe import run_doe
        if __name__ == "__main__":
            try:
                run_doe(reference_config(), {str(out)!r}, samples={n}, conditions={CONDITIONS!r},
                        workers=2, seed=5, evaluator=slow_fake_evaluator, batch_size=1,
                        plan_options={FAST_PLAN!r})
            except KeyboardInterrupt:
                print("interrupted", file=sys.stderr)
                sys.exit(130)
    """))
    proc = subprocess.Popen([sys.executable, str(script)], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while _count_rows(out / "doe.sqlite") < rows and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    return proc


def test_doe_killed_with_sigkill_resumes_to_the_same_rows(tmp_path):
    n = 24
    out = tmp_path / "killed"
    database = out / "doe.sqlite"
    proc = _doe_in_a_subprocess(tmp_path, out, n)
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and its pool workers, mid-run
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]
    before = _count_rows(database)
    assert 8 <= before < 2 * n

    summary = run_doe(reference_config(), out, samples=n, conditions=CONDITIONS, workers=2,
                      seed=5, evaluator=slow_fake_evaluator, plan_options=FAST_PLAN)
    assert summary["resumed"] == before // 2 and summary["evaluated"] == n - before // 2
    reference = run_doe(reference_config(), tmp_path / "whole", samples=n, conditions=CONDITIONS,
                        workers=1, seed=5, evaluator=fake_evaluator, plan_options=FAST_PLAN)
    assert reference["evaluated"] == n
    with DoeStore(out) as resumed, DoeStore(tmp_path / "whole") as whole:
        rows = resumed.results()
        for condition in CONDITIONS:
            assert len(resumed.results(condition=condition)) == n
        assert len({(r["sample"], r["condition"]) for r in rows}) == len(rows) == 2 * n
        assert comparable(rows) == comparable(whole.results())


def test_ctrl_c_stops_a_doe_cleanly_and_it_resumes(tmp_path):
    """SIGINT to the process group (Ctrl-C in a terminal): the driver stops, the workers ignore
    it (no tracebacks from them), what was stored stays whole, and a rerun completes the plan."""
    n = 24
    out = tmp_path / "interrupted"
    database = out / "doe.sqlite"
    proc = _doe_in_a_subprocess(tmp_path, out, n)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    err = err.decode()
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err and err.strip() == "interrupted"
    before = _count_rows(database)
    assert 8 <= before < 2 * n and before % 2 == 0  # whole samples only
    summary = run_doe(reference_config(), out, samples=n, conditions=CONDITIONS, workers=2,
                      seed=5, evaluator=slow_fake_evaluator, plan_options=FAST_PLAN)
    assert summary["evaluated"] == n - before // 2
    with DoeStore(out) as store:
        for condition in CONDITIONS:
            assert len(store.results(condition=condition)) == n


def test_dask_local_cluster_gives_the_same_rows_as_the_local_runner(tmp_path):
    pytest.importorskip("distributed")
    cfg = reference_config()
    kwargs = dict(samples=8, conditions=CONDITIONS, seed=9,
                  evaluator=fake_evaluator, plan_options=FAST_PLAN)
    pool = run_doe(cfg, tmp_path / "pool", workers=1, **kwargs)
    dask = run_doe(cfg, tmp_path / "dask", scheduler="local", workers=2, **kwargs)
    assert pool["evaluated"] == dask["evaluated"] == 8
    with DoeStore(tmp_path / "pool") as a, DoeStore(tmp_path / "dask") as b:
        assert comparable(a.results()) == comparable(b.results())


def test_missing_dask_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # makes `import distributed` fail
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(RlvError, match="Dask is not installed"):
        run_doe(reference_config(), tmp_path, samples=4, conditions=CONDITIONS, workers=1,
                scheduler="local", evaluator=fake_evaluator, plan_options={"iterations": 2})


def test_csv_export_has_every_row(tmp_path):
    summary = run_doe(reference_config(), tmp_path, samples=6, conditions=CONDITIONS, workers=1,
                      seed=4, evaluator=fake_evaluator, plan_options=FAST_PLAN)
    with open(summary["csv"]) as handle:
        table = list(csv.DictReader(handle))
    with DoeStore(tmp_path) as store:
        rows = store.results()
    assert len(table) == len(rows) == 12
    for line, row in zip(table, rows):
        assert int(line["sample"]) == row["sample"] and line["condition"] == row["condition"]
        assert float(line["p0"]) == row["p0"]  # repr keeps every digit
        if row["status"] == "ok":
            assert float(line["a_max"]) == row["a_max"]


def test_config_rebuilt_from_the_store_keeps_the_design_variable_order(tmp_path):
    """reference.toml lists p0 before orifice_comp (not alphabetical): the config a DOE stores
    must come back with the DOE's order, which the fits and the optimiser follow."""
    from rlv_mujoco.study.directory import StudyDir

    cfg = reference_config()
    run_doe(cfg, tmp_path, samples=4, conditions=CONDITIONS, workers=1, evaluator=fake_evaluator,
            plan_options=FAST_PLAN)
    names = list(cfg.design_space)
    assert names != sorted(names)
    with DoeStore(tmp_path) as store:
        assert store.plan()[0] == names
    assert list(StudyDir(tmp_path).config().design_space) == names


# -- the real evaluator -----------------------------------------------------------------------


def test_real_evaluator_turns_a_bad_design_into_failed_rows():
    cfg = reference_config()
    rows = evaluate_sample(dict(cfg.raw), {"p0": 5e4}, CONDITIONS)  # below atmospheric
    assert [r["condition"] for r in rows] == CONDITIONS
    for row in rows:
        assert row["status"] == "failed"
        assert "damper.p0" in row["error"] and "\n" not in row["error"]


def test_real_evaluator_runs_the_baseline_design():
    pytest.importorskip("rlv_mujoco.landing")
    cfg = reference_config()
    rows = evaluate_sample(dict(cfg.raw), {"p0": 3.5e6}, ["cond1"])
    assert len(rows) == 1
    row = rows[0]
    assert row["status"] == "ok", row["error"]
    for key in ("a_max", "f_max", "s_max", "c_min", "alpha_deg", "l_max", "margin",
                "f_max_0", "f_max_3", "s_max_0", "s_max_3"):
        assert np.isfinite(row[key]), key
    # a symmetric vertical touchdown loads the four legs alike, and f_max is the largest leg's
    legs = [row[f"f_max_{i}"] for i in range(4)]
    assert max(legs) == pytest.approx(row["f_max"], rel=1e-9)
    assert min(legs) == pytest.approx(max(legs), rel=0.05)


# -- sensitivity ------------------------------------------------------------------------------


def test_main_effects_of_an_additive_response_on_a_full_grid():
    # 5 x 5 full factorial at the level centres: y = f(x0) + g(x1) exactly, so the level means
    # of x0 are f(level) + mean(g) and the effect of x0 is the range of f.
    centres = (np.arange(5) + 0.5) / 5
    x0, x1 = np.meshgrid(centres * 2.0, 10.0 + centres, indexing="ij")  # bounds (0,2), (10,11)
    x = np.column_stack([x0.ravel(), x1.ravel()])
    y = 3.0 * x[:, 0] + (x[:, 1] - 10.5) ** 2
    table = main_effects(x, {"y": y}, ["x0", "x1"], [(0.0, 2.0), (10.0, 11.0)], levels=5)
    by_factor = {row["factor"]: row for row in table}
    assert by_factor["x0"]["effect"] == pytest.approx(3.0 * (centres[-1] - centres[0]) * 2.0)
    assert by_factor["x1"]["effect"] == pytest.approx((centres[-1] - 0.5) ** 2)  # 0.16
    mean_g = np.mean((centres - 0.5) ** 2)
    assert by_factor["x0"]["level_means"] == pytest.approx(list(3.0 * centres * 2.0 + mean_g))
    assert by_factor["x0"]["level_centres"] == pytest.approx(list(centres * 2.0))
    assert sensitivity_ranking(table) == {"y": ["x0", "x1"]}
    assert by_factor["x0"]["share"] + by_factor["x1"]["share"] == pytest.approx(1.0)


def test_sensitivity_of_a_doe_ranks_the_factors_the_fake_depends_on(tmp_path):
    run_doe(reference_config(), tmp_path, samples=40, conditions=CONDITIONS, workers=1, seed=3,
            evaluator=fake_evaluator, plan_options=FAST_PLAN)
    figure = tmp_path / "effects.png"
    result = sensitivity(tmp_path, responses=["cond1.a_max", "cond2.c_min", "margin"], levels=4)
    plot_main_effects(result["table"], figure)
    ranking = result["ranking"]
    # a_max = 20 + 6 p0[MPa] - 10 orifice[cm^2]: p0 dominates (its 2.5 MPa span is worth 15
    # m/s^2, the orifice's 0.7 cm^2 7); with 32 successful samples the other factors' level
    # means only show sampling noise
    assert ranking["cond1.a_max"][0] == "p0"
    assert ranking["cond2.c_min"][0] == "c_y"
    assert ranking["margin"][0] == "b_y"
    effects = {(r["response"], r["factor"]): r["effect"] for r in result["table"]}
    # level means of a linear response: slope x (distance between the outer level means)
    assert effects[("cond1.a_max", "p0")] == pytest.approx(6.0 * 2.5 * 0.75, rel=0.1)
    assert effects[("margin", "b_y")] == pytest.approx(0.4 * 0.75, rel=0.1)
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert result["samples"]["margin"] == 40
    with pytest.raises(RlvError, match="no such result column"):
        sensitivity(tmp_path, responses=["cond1.nothing"])
    with pytest.raises(RlvError, match="no condition"):
        sensitivity(tmp_path, responses=["cond9.a_max"])


def test_an_empty_level_is_none_not_nan():
    x = np.array([[0.1], [0.15], [0.9]])  # nothing in the middle level of (0, 1)
    table = main_effects(x, {"y": np.array([1.0, 3.0, 5.0])}, ["x0"], [(0.0, 1.0)], levels=3)
    assert table[0]["level_means"] == [2.0, None, 5.0]
    assert table[0]["effect"] == 3.0


def test_plot_main_effects_needs_something_to_plot(tmp_path):
    with pytest.raises(RlvError, match="nothing to plot"):
        plot_main_effects([], tmp_path / "x.png")
