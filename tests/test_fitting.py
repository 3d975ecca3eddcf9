"""fit_doe end to end: saved surrogates, fresh validation designs reused on rerun, exclusions,
too few samples. A fake evaluator (analytic responses) keeps most tests fast and lets the test
scores be checked against the truth; one test runs real short landings."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rlv_mujoco.config import load_config
from rlv_mujoco.doe import DoeStore, run_doe
from rlv_mujoco.errors import RlvError
from rlv_mujoco.study.fit import RESPONSES, fit_doe, load_surrogates, training_data
from rlv_mujoco.study.report import draw_fit_figure
from rlv_mujoco.surrogate import RBFSurrogate

from conftest import REFERENCE

CALLS: list[tuple[float, ...]] = []  # designs the fake evaluators were asked for (workers=1: in process)


def _unit(design: dict, raw: dict) -> np.ndarray:
    space = raw["design_space"]
    return np.array([(design[k] - space[k][0]) / (space[k][1] - space[k][0]) for k in space])


def truth(u: np.ndarray, condition: str) -> dict[str, float]:
    """Analytic smooth responses of the unit-scaled design (u in [0, 1]^7)."""
    shift = 0.0 if condition == "cond1" else 0.3
    return {
        "a_max": 20.0 + 8.0 * u[0] + 4.0 * u[5] ** 2 + 2.0 * math.sin(2.0 * u[1]) + shift,
        "f_max": 1.0e5 * (1.0 + 0.4 * u[2] + 0.2 * u[3] * u[4]) + 1e4 * shift,
        "s_max": 0.30 + 0.1 * u[6] - 0.05 * u[0] * u[1],
        "c_min": 0.9 - 0.2 * u[3] + 0.05 * math.cos(3.0 * u[4]),
    }


def smooth_evaluator(raw: dict, design: dict, conditions: list[str]) -> list[dict]:
    CALLS.append(tuple(design.values()))
    u = _unit(design, raw)
    return [{"condition": c, "status": "ok", "error": None, "wall_time": 0.0, "stable": True,
             **truth(u, c)} for c in conditions]


def flaky_evaluator(raw: dict, design: dict, conditions: list[str]) -> list[dict]:
    """Fails when u0 > 0.75 (both conditions); cond2 tips over when u1 > 0.8."""
    CALLS.append(tuple(design.values()))
    u = _unit(design, raw)
    rows = []
    for c in conditions:
        if u[0] > 0.75:
            rows.append({"condition": c, "status": "failed", "error": "test failure", "wall_time": 0.0})
            continue
        stable = not (c == "cond2" and u[1] > 0.8)
        # a tipped landing gets absurd peaks: included, they would ruin the fit
        values = truth(u, c) if stable else {k: 1e9 for k in RESPONSES}
        rows.append({"condition": c, "status": "ok", "error": None, "wall_time": 0.0, "stable": stable, **values})
    return rows


def mostly_failing_evaluator(raw: dict, design: dict, conditions: list[str]) -> list[dict]:
    u = _unit(design, raw)
    ok = u[0] < 0.2
    return [{"condition": c, "status": "ok" if ok else "failed", "error": None if ok else "no",
             "wall_time": 0.0, "stable": True, **(truth(u, c) if ok else {})} for c in conditions]


# a small candidate grid keeps the fits quick; the tests are about the plumbing
FAST = RBFSurrogate(kernel_candidates=("thin_plate_spline", "cubic"), smoothing_candidates=(0.0, 1e-4),
                    output_transforms=("standardize",))


@pytest.fixture(scope="module")
def cfg():
    return load_config(REFERENCE)


@pytest.fixture(scope="module")
def smooth_doe(tmp_path_factory, cfg):
    out = tmp_path_factory.mktemp("smooth")
    run_doe(cfg, out, 60, conditions=["cond1", "cond2"], workers=1, seed=3, evaluator=smooth_evaluator)
    return out


def test_saved_surrogates_load_back_to_identical_predictions(smooth_doe, cfg):
    report = fit_doe(smooth_doe, validate=0, workers=1, cfg=cfg, estimator=FAST)
    names = [f"{c}.{r}" for c in ("cond1", "cond2") for r in RESPONSES]
    assert sorted(report.responses) == sorted(names)
    loaded = load_surrogates(smooth_doe)
    assert loaded.input_names == list(cfg.design_space)
    assert loaded.metadata["conditions"] == ["cond1", "cond2"]
    np.testing.assert_array_equal(loaded.bounds_, np.array([cfg.design_space[k] for k in cfg.design_space]))
    rng = np.random.default_rng(7)
    lower, upper = loaded.bounds_[:, 0], loaded.bounds_[:, 1]
    X = lower + rng.random((25, lower.size)) * (upper - lower)
    again, before = loaded.predict(X), report.surrogates.predict(X)
    assert sorted(again) == sorted(names)
    for name in names:
        assert np.array_equal(again[name], before[name])
    written = json.loads((smooth_doe / "fit.json").read_text())
    row = written["responses"]["cond1.a_max"]
    assert row["n_used"] == 60 and row["n_excluded"] == 0
    assert row["test_r2"] is None  # no validation asked for
    assert row["kernel"] in ("thin_plate_spline", "cubic")


def test_validation_designs_are_fresh_scored_against_truth_and_reused(smooth_doe, cfg):
    CALLS.clear()
    report = fit_doe(smooth_doe, validate=12, seed=11, workers=1, cfg=cfg, estimator=FAST,
                     evaluator=smooth_evaluator)
    assert len(CALLS) == 12
    plan = training_data(smooth_doe).X
    with DoeStore(smooth_doe / "validation" / "n12-seed11") as store:
        _, fresh = store.plan()
    assert fresh.shape == (12, 7)
    # none coincides with a plan point (distance in the unit cube)
    span = np.array([cfg.design_space[k][1] - cfg.design_space[k][0] for k in cfg.design_space])
    gaps = np.sqrt((((fresh[:, None, :] - plan[None, :, :]) / span) ** 2).sum(-1))
    assert gaps.min() > 1e-3
    # test scores against the analytic truth at those designs, computed here
    predicted = report.surrogates.predict(fresh)
    for condition in ("cond1", "cond2"):
        for resp in RESPONSES:
            name = f"{condition}.{resp}"
            true = np.array([truth(_unit(dict(zip(cfg.design_space, x)), cfg.raw), condition)[resp]
                             for x in fresh])
            error = predicted[name] - true
            row = report.responses[name]
            assert row["test_n"] == 12
            assert row["test_rmse"] == pytest.approx(math.sqrt(np.mean(error ** 2)), rel=1e-9)
            assert row["test_max_abs_error"] == pytest.approx(np.abs(error).max(), rel=1e-9)
            r2 = 1 - np.sum(error ** 2) / np.sum((true - true.mean()) ** 2)
            assert row["test_r2"] == pytest.approx(r2, rel=1e-9)
            assert row["test_r2"] > 0.9  # a smooth function is recovered from 60 samples
    # the step draws nothing; its figure is drawn from the report, where fit.json says
    assert not (smooth_doe / "fit_predicted_vs_actual.png").exists()
    assert draw_fit_figure(report) == report.paths["figure"] == str(smooth_doe / "fit_predicted_vs_actual.png")
    assert (smooth_doe / "fit_predicted_vs_actual.png").stat().st_size > 10_000
    # rerun: refits, reuses every stored validation simulation
    CALLS.clear()
    again = fit_doe(smooth_doe, validate=12, seed=11, workers=1, cfg=cfg, estimator=FAST,
                    evaluator=smooth_evaluator)
    assert CALLS == []
    assert again.validation["evaluated"] == 0
    assert again.responses["cond2.f_max"]["test_rmse"] == report.responses["cond2.f_max"]["test_rmse"]


def test_failed_and_unstable_samples_are_excluded_and_counted(tmp_path, cfg):
    run_doe(cfg, tmp_path, 80, conditions=["cond1", "cond2"], workers=1, seed=5, evaluator=flaky_evaluator)
    report = fit_doe(tmp_path, validate=0, workers=1, cfg=cfg, estimator=FAST)
    with DoeStore(tmp_path) as store:
        _, plan = store.plan()
    space = np.array([cfg.design_space[k] for k in cfg.design_space])
    u = (plan - space[:, 0]) / (space[:, 1] - space[:, 0])
    failed = int(np.sum(u[:, 0] > 0.75))
    tipped = int(np.sum((u[:, 0] <= 0.75) & (u[:, 1] > 0.8)))
    assert failed > 0 and tipped > 0
    for resp in RESPONSES:
        row1, row2 = report.responses[f"cond1.{resp}"], report.responses[f"cond2.{resp}"]
        assert (row1["n_failed"], row1["n_unstable"], row1["n_excluded"]) == (failed, 0, failed)
        assert (row2["n_failed"], row2["n_unstable"], row2["n_excluded"]) == (failed, tipped, failed + tipped)
        assert row2["n_used"] == 80 - failed - tipped
    # the 1e9 peaks of the tipped landings were left out: the fit stays near the truth
    assert report.responses["cond2.a_max"]["cv_rmse"] < 1.0


def test_too_few_successful_samples_is_a_clear_error(tmp_path, cfg):
    run_doe(cfg, tmp_path, 40, conditions=["cond1"], workers=1, seed=2, evaluator=mostly_failing_evaluator)
    with pytest.raises(RlvError, match=r"cond1\.a_max: only 8 successful samples of 40 \(32 failed\)"):
        fit_doe(tmp_path, validate=0, workers=1, cfg=cfg, estimator=FAST)


def test_bad_arguments_are_rejected(smooth_doe, tmp_path, cfg):
    with pytest.raises(RlvError, match="validate"):
        fit_doe(smooth_doe, validate=1, cfg=cfg)
    with pytest.raises(RlvError, match="DOE's own seed"):
        fit_doe(smooth_doe, validate=5, seed=3, cfg=cfg, estimator=FAST)
    with pytest.raises(RlvError, match="no doe.sqlite"):
        fit_doe(tmp_path / "nothing", validate=0)
    with pytest.raises(RlvError, match="no surrogates.json"):
        load_surrogates(tmp_path)
    other = load_config(REFERENCE, {"conditions.cond1.duration": 0.5})
    with pytest.raises(RlvError, match="digest"):
        fit_doe(smooth_doe, validate=5, seed=9, cfg=other, estimator=FAST)


def test_real_short_landings_validation_matches_direct_simulation(tmp_path):
    """A real DOE (short landings), its validation sims and one of them re-simulated directly."""
    from rlv_mujoco.config import apply_design
    from rlv_mujoco.landing import simulate

    short = load_config(REFERENCE, {"conditions.cond1.duration": 0.3})
    run_doe(short, tmp_path, 30, conditions=["cond1"], workers=1, seed=0)
    report = fit_doe(tmp_path, validate=4, seed=1, workers=1, cfg=short, estimator=FAST)
    assert report.validation["evaluated"] == 4
    with DoeStore(tmp_path / "validation" / "n4-seed1") as store:
        names, fresh = store.plan()
        rows = store.results(condition="cond1")
    stored = rows[0]
    usable = sum(1 for r in rows if r["status"] == "ok" and r["stable"])
    direct = simulate(apply_design(short, dict(zip(names, fresh[0]))), "cond1", record=False)
    assert stored["a_max"] == pytest.approx(direct.a_max, rel=1e-12)
    assert stored["f_max"] == pytest.approx(direct.f_max, rel=1e-12)
    for resp in RESPONSES:
        row = report.responses[f"cond1.{resp}"]
        assert row["n_used"] + row["n_excluded"] == 30
        assert row["test_n"] == usable
