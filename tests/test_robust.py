"""Robust design (docs/robust.md): the dispersion and its sampler, the binomial statistics and
the stopping rule, landing verdicts, the Monte Carlo store (resume, extend, refuse, SIGKILL),
the worst-case search, and the command line's errors.

Expected values are worked out here independently of the code under test: closed forms of the
truncated distributions and of the binomial bounds at k = 0 and k = n, numerical integration,
the binomial distribution itself, and a toy limit state whose failure probability is known.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate
from scipy.stats import binom
from typer.testing import CliRunner

from rlv_mujoco.cli import app
from rlv_mujoco.config import CONDITION_DIMENSIONS, load_config, with_overrides
from rlv_mujoco.errors import ConfigError, RlvError
from rlv_mujoco.robust import (
    MonteCarloStore, clopper_pearson, decide, design_config, evaluate_landing, failure_modes,
    load_design, lower_bound, planned_looks, run_montecarlo, sample_conditions, sample_points,
    samples_for_no_failure, to_physical, to_standard, upper_bound,
)
from rlv_mujoco.robust.stats import acceptance_count, design_probability
from rlv_mujoco.robust.worstcase import box_corners, fold_into_space, symmetry, worst_case

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "configs" / "reference.toml"
runner = CliRunner()


def _phi(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


def _pdf(z: float) -> float:
    return math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)


# --- statistics --------------------------------------------------------------------------------


@pytest.mark.parametrize("k, n", [(0, 10), (1, 10), (5, 10), (10, 10), (0, 1109), (3, 500), (13, 500), (186, 500)])
def test_clopper_pearson_solves_the_binomial_tail_equations(k, n):
    """Each bound is where the binomial tail beyond k carries exactly alpha (two-sided: alpha/2),
    checked with the binomial distribution itself, not the beta quantiles the code uses."""
    low, high = clopper_pearson(k, n)
    upper = upper_bound(k, n)
    lower = lower_bound(k, n)
    if k == 0:
        assert low == 0.0 and lower == 0.0
        assert high == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-9)   # (1 - p)^n = 0.025
        assert upper == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-9)
    else:
        assert binom.sf(k - 1, n, low) == pytest.approx(0.025, rel=1e-6)   # P(X >= k | low)
        assert binom.sf(k - 1, n, lower) == pytest.approx(0.05, rel=1e-6)
    if k == n:
        assert high == 1.0 and upper == 1.0
        assert low == pytest.approx(0.025 ** (1 / n), rel=1e-9)          # p^n = 0.025
        assert lower == pytest.approx(0.05 ** (1 / n), rel=1e-9)
    else:
        assert binom.cdf(k, n, high) == pytest.approx(0.025, rel=1e-6)     # P(X <= k | high)
        assert binom.cdf(k, n, upper) == pytest.approx(0.05, rel=1e-6)
    assert low <= lower <= k / n <= upper <= high


def test_known_textbook_intervals():
    # 5 of 10: the exact interval (0.187, 0.813); 13 of 500 (docs/robust.md's baseline): 1.4-4.4 %
    assert clopper_pearson(5, 10) == pytest.approx((0.18709, 0.81291), abs=1e-5)
    low, high = clopper_pearson(13, 500)
    assert (round(100 * low, 1), round(100 * high, 1)) == (1.4, 4.4)
    low, high = clopper_pearson(186, 500)
    assert (round(100 * low), round(100 * high)) == (33, 42)


def test_samples_for_no_failure_is_the_first_n_whose_bound_meets_the_target():
    p = 0.0027
    assert math.log(0.05) / math.log(1 - p) == pytest.approx(1108.03, abs=0.01)
    n = samples_for_no_failure(p)
    # (1 - p)^1108 = 0.050001 > 0.05: 1108 landings leave the bound at 0.270008 %, just above
    assert n == 1109
    assert (1 - p) ** 1108 > 0.05 >= (1 - p) ** 1109
    assert upper_bound(0, 1108) > p >= upper_bound(0, 1109)
    assert samples_for_no_failure(0.01) == math.ceil(math.log(0.05) / math.log(0.99)) == 299


def test_design_probability_gives_the_acceptance_test_its_power():
    p = 0.0027
    # the acceptance count is the last k whose bound meets the target: checked on the bound itself
    for n in (1109, 2000, 4000):
        k = acceptance_count(p, n)
        assert upper_bound(k, n) <= p < upper_bound(k + 1, n)
    assert acceptance_count(p, 1108) == -1 and acceptance_count(p, 1109) == 0
    # by hand for n = 2000: bound(1) = 0.237 % <= 0.27 % < bound(2) = 0.315 %
    assert acceptance_count(p, 2000) == 1
    for n, power in ((2000, 0.8), (4000, 0.8), (2000, 0.5)):
        k = acceptance_count(p, n)
        q = design_probability(p, n, power)
        assert binom.cdf(k, n, q) == pytest.approx(power, rel=1e-9)
        assert q < p
    # n = 2000, power 0.8: (1 + 2000 q) exp(-2000 q) = 0.8 (Poisson), q ~ 0.041 %
    assert design_probability(p, 2000) == pytest.approx(0.000412, rel=0.01)
    with pytest.raises(ValueError, match="1109"):
        design_probability(p, 1000)


def test_planned_looks_halve_down_to_the_first():
    assert planned_looks(2000) == [125, 250, 500, 1000, 2000]
    assert planned_looks(1109) == [139, 278, 555, 1109]
    assert planned_looks(80) == [80]


def test_decide_splits_the_error_across_the_looks():
    # with 5 looks each decision is at 99 %: no failure meets 0.27 % from n = ln(0.01)/ln(1 - p)
    n99 = math.ceil(math.log(0.01) / math.log(1 - 0.0027))
    assert decide(0, n99, 0.0027, looks=5).verdict == "meets"
    assert decide(0, n99 - 1, 0.0027, looks=5).verdict == "undecided"
    assert decide(0, 1109, 0.0027, looks=1).verdict == "meets"
    assert decide(13, 500, 0.0027, looks=1).verdict == "fails"
    assert decide(1, 2000, 0.0027, looks=1).verdict == "meets"       # 0.237 % upper bound
    assert decide(1, 2000, 0.0027, looks=5).verdict == "undecided"   # 0.33 % at 99 %


def _sequential_error(p: float, looks: list[int], target: float, wrong: str) -> float:
    """The exact probability that the rule stops with the ``wrong`` verdict at some look, when
    each landing fails with probability p (paths that have not stopped, carried look to look)."""
    k_max = looks[-1]
    alive = np.zeros(k_max + 1)
    alive[0] = 1.0
    previous, total = 0, 0.0
    for n in looks:
        step = binom.pmf(np.arange(n - previous + 1), n - previous, p)
        alive = np.convolve(alive, step)[: k_max + 1]
        previous = n
        for k in np.flatnonzero(alive > 1e-300):
            verdict = decide(int(k), n, target, len(looks)).verdict
            if verdict != "undecided":
                total += alive[k] if verdict == wrong else 0.0
                alive[k] = 0.0
    return total


@pytest.mark.parametrize("p, wrong", [(0.0105, "meets"), (0.012, "meets"), (0.01, "fails"), (0.006, "fails")])
def test_sequential_rule_keeps_each_error_below_five_percent(p, wrong):
    """Declaring "meets" when P(fail) > target, or "fails" when it is <= target, happens with
    probability at most 5 % over all the looks together (computed exactly, not sampled)."""
    looks = planned_looks(800)
    assert _sequential_error(p, looks, 0.01, wrong) <= 0.05


def test_plain_bounds_at_every_look_would_not_keep_the_error():
    """The reason for the split: looking at the plain 95 % upper bound at each of 8 looks
    declares a design with P(fail) just above the target good more than 5 % of the time."""
    looks, target, p = [300 * (i + 1) for i in range(8)], 0.01, 0.0101

    def naive_meets_probability() -> float:
        alive, previous, total = np.array([1.0]), 0, 0.0
        for n in looks:
            alive = np.convolve(alive, binom.pmf(np.arange(n - previous + 1), n - previous, p))
            previous = n
            for k in range(len(alive)):
                if alive[k] and upper_bound(k, n) <= target:
                    total += alive[k]
                    alive[k] = 0.0
        return total

    assert naive_meets_probability() > 0.05
    assert _sequential_error(p, looks, target, "meets") <= 0.05


# --- the dispersion and its sampler ----------------------------------------------------------


def test_reference_dispersion_loads_with_every_dimension(reference_cfg):
    d = reference_cfg.dispersion
    assert set(d.marginals) == set(CONDITION_DIMENSIONS)
    assert d.marginals["v_vertical"].dist == "normal" and d.marginals["pitch_deg"].dist == "rayleigh"
    assert reference_cfg.requirements.failure_probability_max == 0.0027


def test_missing_dimension_is_fixed_at_the_condition_default(reference_cfg):
    table = {"v_vertical": {"dist": "uniform", "low": 2.0, "high": 3.0}}
    cfg = with_overrides(reference_cfg, {"dispersion": table})
    points = sample_points(cfg.dispersion, 50, seed=1)
    column = dict(zip(CONDITION_DIMENSIONS, points.T))
    assert cfg.dispersion.varied == ("v_vertical",)
    assert np.all(column["friction_scale"] == 1.0) and np.all(column["pitch_deg"] == 0.0)
    assert np.all((column["v_vertical"] >= 2.0) & (column["v_vertical"] <= 3.0))


@pytest.mark.parametrize("table, needle", [
    ({"v_vertical": {"dist": "gamma", "low": 2.0, "high": 3.0}}, "dispersion.v_vertical.dist"),
    ({"v_vertical": {"dist": "normal", "mean": 2.7, "sd": 0.0, "low": 2.0, "high": 3.5}}, "dispersion.v_vertical.sd"),
    ({"v_vertical": {"dist": "uniform", "low": 3.0, "high": 3.0}}, "dispersion.v_vertical: low must be < high"),
    ({"pitch_deg": {"dist": "rayleigh", "scale": -1.0, "high": 3.0}}, "dispersion.pitch_deg.scale"),
    ({"pitch_deg": {"dist": "rayleigh", "scale": 1.0}}, "dispersion.pitch_deg.high: missing"),
    ({"pitch_deg": {"dist": "rayleigh", "scale": 1.0, "high": 3.0, "mean": 1.0}}, "dispersion.pitch_deg.mean: not a parameter"),
    ({"gust": {"dist": "fixed", "value": 1.0}}, "dispersion.gust: not a condition dimension"),
    ({"slope_deg": {"dist": "uniform", "low": 0.0, "high": 50.0}}, "dispersion.slope_deg"),
    ({"v_horizontal": {"dist": "normal", "mean": 0.0, "sd": 1.0, "low": -1.0, "high": 1.0}}, "dispersion.v_horizontal"),
    ({"friction_scale": {"dist": "fixed", "value": "high"}}, "dispersion.friction_scale.value: expected a number"),
    ({"v_vertical": 2.5}, "dispersion.v_vertical: expected an inline table"),
])
def test_bad_dispersion_is_named(reference_cfg, table, needle):
    with pytest.raises(ConfigError) as info:
        with_overrides(reference_cfg, {"dispersion": table})
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_truncated_marginals_match_their_moments(reference_cfg):
    """Means and variances of 200000 draws against the truncated distributions' moments, worked
    out here (truncated-normal formulas; the Rayleigh's by integrating its density)."""
    n = 200_000
    points = dict(zip(CONDITION_DIMENSIONS, sample_points(reference_cfg.dispersion, n, seed=11).T))

    mean, sd, low, high = 2.75, 0.25, 2.0, 3.5
    a, b = (low - mean) / sd, (high - mean) / sd
    z = _phi(b) - _phi(a)
    t_mean = mean + sd * (_pdf(a) - _pdf(b)) / z
    t_var = sd**2 * (1 + (a * _pdf(a) - b * _pdf(b)) / z - ((_pdf(a) - _pdf(b)) / z) ** 2)
    expected = {"v_vertical": (t_mean, t_var), "heading_deg": (180.0, 360.0**2 / 12),
                "friction_scale": (1.0, 1.0 / 12)}
    for name, scale, top in (("v_horizontal", 0.3333, 1.0), ("slope_deg", 0.6667, 2.0), ("pitch_deg", 1.0, 3.0)):
        density = lambda x, s=scale: x / s**2 * math.exp(-x * x / (2 * s * s))  # noqa: E731
        mass = integrate.quad(density, 0, top)[0]
        m1 = integrate.quad(lambda x: x * density(x), 0, top)[0] / mass
        m2 = integrate.quad(lambda x: x * x * density(x), 0, top)[0] / mass
        expected[name] = (m1, m2 - m1 * m1)
    for name, (m, v) in expected.items():
        x = points[name]
        assert abs(x.mean() - m) < 4 * math.sqrt(v / n), name
        assert x.var() == pytest.approx(v, rel=0.02), name
    assert points["v_vertical"].min() >= 2.0 and points["v_vertical"].max() <= 3.5
    assert points["pitch_deg"].min() >= 0.0 and points["pitch_deg"].max() <= 3.0


def test_the_same_seed_gives_the_same_landings_whatever_n(reference_cfg):
    d = reference_cfg.dispersion
    long, short = sample_conditions(d, 120, seed=3), sample_conditions(d, 50, seed=3)
    assert long[:50] == short
    assert sample_conditions(d, 120, seed=3, start=70) == long[70:]
    assert sample_conditions(d, 50, seed=4) != short
    assert [c["name"] for c in long[:2]] == ["mc_000000", "mc_000001"]


def test_u_to_x_map_and_back(reference_cfg):
    d = reference_cfg.dispersion
    u = np.random.default_rng(5).standard_normal((40, len(d.varied)))
    x = to_physical(d, u)
    assert np.allclose(to_standard(d, x), u, atol=1e-8)
    column = {n: x[:, i] for i, n in enumerate(CONDITION_DIMENSIONS)}
    ui = {n: u[:, d.varied.index(n)] for n in d.varied}
    # uniform: x = low + Phi(u) (high - low); rayleigh on [0, h]: invert 1 - exp(-x^2 / 2 s^2)
    assert np.allclose(column["friction_scale"], [0.5 + _phi(v) for v in ui["friction_scale"]])
    top = 1 - math.exp(-(3.0**2) / 2)
    assert np.allclose(column["pitch_deg"], [math.sqrt(-2 * math.log(1 - _phi(v) * top)) for v in ui["pitch_deg"]])
    # normal: the median of the truncated normal symmetric about its mean is the mean
    assert to_physical(d, np.zeros(len(d.varied)))[0] == pytest.approx(2.75)


# --- verdicts --------------------------------------------------------------------------------


def _landing(**changes) -> dict:
    record = {"error": None, "s_max": 0.12, "c_min": 0.8, "a_max": 20.0, "tilt_max_deg": 2.0, "stable": True}
    return record | changes


@pytest.mark.parametrize("changes, modes", [
    ({}, ()),
    ({"s_max": 0.166}, ("stroke",)),
    ({"s_max": 0.165}, ()),                                   # at the limit meets it
    ({"c_min": 0.49}, ("clearance",)),
    ({"a_max": 50.5}, ("acceleration",)),
    ({"stable": False, "tilt_max_deg": 80.0}, ("tipover",)),
    ({"s_max": 0.2, "a_max": 60.0, "stable": 0}, ("stroke", "acceleration", "tipover")),
    ({"error": "the simulation went unstable", "s_max": None}, ("untrusted",)),
    ({"s_max": float("nan")}, ("untrusted",)),
    ({"outcome": "unsettled"}, ("untrusted",)),
    ({"outcome": "tipped"}, ("tipover",)),
    ({"outcome": "settled"}, ()),
])
def test_failure_modes(reference_cfg, changes, modes):
    assert failure_modes(_landing(**changes), reference_cfg.requirements) == modes


# --- the Monte Carlo on a toy limit state ----------------------------------------------------


def toy_landing(raw_config: dict, point: dict, conditions: list) -> list:
    """Breaks the stroke when v_vertical > 3.0 and tips over when friction_scale < 0.6."""
    return [{"condition": conditions[0], "status": "ok", "error": None, "wall_time": 0.0,
             "s_max": 0.2 if point["v_vertical"] > 3.0 else 0.1, "c_min": 0.8, "a_max": 10.0,
             "tilt_max_deg": 1.0, "stable": point["friction_scale"] >= 0.6}]


def never_fails(raw_config: dict, point: dict, conditions: list) -> list:
    return [{"condition": conditions[0], "status": "ok", "error": None, "wall_time": 0.0,
             "s_max": 0.1, "c_min": 0.8, "a_max": 10.0, "tilt_max_deg": 1.0, "stable": True}]


def test_toy_limit_state_recovers_its_failure_probability(reference_cfg, tmp_path):
    # v_vertical ~ N(2.75, 0.25) truncated to [2, 3.5] = mean -+ 3 sd; friction ~ U(0.5, 1.5)
    p_stroke = (_phi(3.0) - _phi(1.0)) / (_phi(3.0) - _phi(-3.0))
    p_tip = 0.1
    p_fail = 1 - (1 - p_stroke) * (1 - p_tip)
    result = run_montecarlo(reference_cfg, 800, out_dir=tmp_path, seed=2, evaluator=toy_landing)
    assert result.samples == 800 and result.evaluated == 800
    assert result.p_fail_low <= p_fail <= result.p_fail_high
    assert result.p_fail_low <= p_fail <= result.p_fail_upper
    # the bookkeeping, exactly: count the same landings from the sampler here
    points = dict(zip(CONDITION_DIMENSIONS, sample_points(reference_cfg.dispersion, 800, seed=2).T))
    stroke, tip = points["v_vertical"] > 3.0, points["friction_scale"] < 0.6
    assert result.modes["stroke"] == stroke.sum() and result.modes["tipover"] == tip.sum()
    assert result.failures == (stroke | tip).sum()
    assert result.modes["clearance"] == result.modes["acceleration"] == result.modes["untrusted"] == 0
    assert result.verdict == "fails" and not result.meets_target
    data = result.to_dict()
    assert {"samples", "failures", "p_fail", "p_fail_low", "p_fail_high", "p_fail_upper", "target",
            "meets_target", "modes", "worst", "seed"} <= set(data)
    worst = result.worst_runs["stroke"]
    assert worst["value"] == 0.2 and worst["condition"]["v_vertical"] > 3.0
    assert set(result.worst) == {"worst_stroke", "worst_clearance", "worst_acceleration", "worst_tilt"}


def test_sequential_stopping_takes_prefixes(reference_cfg, tmp_path):
    # a design failing 24 % of landings is rejected at the first look
    bad = run_montecarlo(reference_cfg, 1000, out_dir=tmp_path / "bad", evaluator=toy_landing,
                         looks=planned_looks(1000))
    assert (bad.samples, bad.evaluated, bad.verdict) == (125, 125, "fails")
    assert bad.to_dict()["stopped_early"]
    # one that never fails: at 400 the plain bound (0.75 %) would pass 1 %, the split one (1.09 %)
    # does not; it is accepted at the last look
    good = run_montecarlo(reference_cfg, 800, out_dir=tmp_path / "good", evaluator=never_fails,
                          target=0.01, looks=planned_looks(800))
    assert [look.verdict for look in good.looks] == ["undecided"] * 3 + ["meets"]
    assert good.samples == 800 and good.meets_target and good.p_fail_upper < 0.01
    assert upper_bound(0, 400) < 0.01 < good.looks[2].upper


def test_store_resumes_extends_and_refuses(reference_cfg, tmp_path):
    first = run_montecarlo(reference_cfg, 30, out_dir=tmp_path, seed=7, evaluator=toy_landing)
    again = run_montecarlo(reference_cfg, 30, out_dir=tmp_path, seed=7, evaluator=toy_landing)
    assert (first.evaluated, again.evaluated) == (30, 0)
    assert again.records == first.records
    longer = run_montecarlo(reference_cfg, 50, out_dir=tmp_path, seed=7, evaluator=toy_landing)
    assert longer.evaluated == 20 and longer.records[:30] == first.records
    shorter = run_montecarlo(reference_cfg, 20, out_dir=tmp_path, seed=7, evaluator=toy_landing)
    assert shorter.evaluated == 0 and shorter.records == first.records[:20]
    with MonteCarloStore(tmp_path) as store:
        assert store.sample_count() == 50 and len(store.results()) == 50
    for changes, needle in (({"seed": 8}, "different seed"),
                            ({"cfg": with_overrides(reference_cfg, {"damper.p0": 3.6e6})}, "different design"),
                            ({"cfg": with_overrides(reference_cfg, {"dispersion.friction_scale.high": 1.4})},
                             "different dispersion"),
                            ({"cfg": with_overrides(reference_cfg, {"contact.mu_static": 0.7})}, "different config")):
        kwargs = {"cfg": reference_cfg, "seed": 7} | changes
        with pytest.raises(RlvError, match=needle):
            run_montecarlo(kwargs["cfg"], 30, out_dir=tmp_path, seed=kwargs["seed"], evaluator=toy_landing)


def test_dask_gives_the_same_landings_as_the_local_runner(reference_cfg, tmp_path):
    pytest.importorskip("distributed")
    local = run_montecarlo(reference_cfg, 12, out_dir=tmp_path / "local", seed=4, evaluator=toy_landing)
    dask = run_montecarlo(reference_cfg, 12, out_dir=tmp_path / "dask", seed=4, evaluator=toy_landing,
                          scheduler="local", workers=2)
    assert dask.evaluated == 12
    strip = lambda records: [{k: v for k, v in r.items() if k != "wall_time"} for r in records]  # noqa: E731
    assert strip(dask.records) == strip(local.records)


def test_real_landings_are_the_same_for_the_same_seed(reference_cfg, tmp_path):
    cfg = with_overrides(reference_cfg, {"condition_space.duration": 0.3})
    a = run_montecarlo(cfg, 3, out_dir=tmp_path / "a", seed=1)
    b = run_montecarlo(cfg, 3, out_dir=tmp_path / "b", seed=1)
    keys = ("sample",) + CONDITION_DIMENSIONS + ("s_max", "c_min", "a_max", "tilt_max_deg", "stable")
    assert [[r[k] for k in keys] for r in a.records] == [[r[k] for k in keys] for r in b.records]
    assert all(r["status"] == "ok" and 0.01 < r["s_max"] < 0.25 for r in a.records)
    # the store keeps what was simulated: the duration, or more when the settle check extended it
    assert all(r["sim_time"] >= 0.3 - 1e-9 for r in a.records)


# --- kill -9 during `rlv montecarlo` -----------------------------------------------------------


def _rows(database: Path) -> int:
    try:
        with sqlite3.connect(f"file:{database}?mode=ro", uri=True, timeout=5) as conn:
            return conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]
    except sqlite3.OperationalError:
        return 0


def test_killed_montecarlo_resumes_to_exactly_n_landings(tmp_path):
    n, out = 40, tmp_path / "mc"
    command = [sys.executable, "-c", "from rlv_mujoco.cli import main; main()", "montecarlo", str(REFERENCE),
               "--samples", str(n), "--workers", "2", "--out", str(out), "--set", "condition_space.duration=0.3"]
    proc = subprocess.Popen(command, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while _rows(out / "montecarlo.sqlite") < 4 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and its workers, mid-run
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]
    before = _rows(out / "montecarlo.sqlite")
    assert 4 <= before < n

    done = subprocess.run(command + ["--json", str(tmp_path / "mc.json")], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads((tmp_path / "mc.json").read_text())
    assert result["samples"] == n and result["evaluated"] == n - before
    with MonteCarloStore(out) as store:
        rows = store.results()
    assert sorted(r["sample"] for r in rows) == list(range(n))  # exactly N, none twice
    # the stored landings are the seed's: land two of them again here
    cfg = load_config(REFERENCE, {"condition_space.duration": 0.3})
    for row in (rows[0], rows[-1]):
        point = {k: row[k] for k in CONDITION_DIMENSIONS + ("duration",)}
        fresh = evaluate_landing(dict(cfg.raw), point, ["dispersed"])[0]
        assert fresh["s_max"] == row["s_max"] and fresh["c_min"] == row["c_min"]


# --- design files ----------------------------------------------------------------------------


def test_design_files_in_three_shapes(reference_cfg, tmp_path):
    design = {"a_x": 1.2, "a_y": 1.5, "b_y": 0.4, "c_x": 3.9, "c_y": -1.0, "p0": 4.0e6, "orifice_comp": 8e-5}
    flat, record, verification = (tmp_path / f"{name}.json" for name in ("flat", "record", "verification"))
    flat.write_text(json.dumps(design))
    record.write_text(json.dumps({"index": 3, "design": design, "ok": True}))
    verification.write_text(json.dumps({"chosen": 3, "tried": [{"index": 2, "design": {}}, {"index": 3, "design": design}]}))
    for path in (flat, record, verification):
        assert load_design(path, reference_cfg) == design
    cfg = design_config(reference_cfg, flat)
    assert cfg.damper.p0 == 4.0e6 and cfg.leg.c[0] == 3.9


# --- the worst-case search -------------------------------------------------------------------


def test_box_corners_and_folding(reference_cfg):
    space = reference_cfg.condition_space
    corners = box_corners(space)
    assert corners.shape == (256, 8)
    i = CONDITION_DIMENSIONS.index("pitch_heading_deg")
    assert set(corners[:, i]) == {-180.0, 0.0}  # a full turn: its low end and the opposite way
    assert symmetry(reference_cfg) == (True, True)
    x = np.array([2.5, 0.5, 300.0, 1.0, 250.0, 2.0, -100.0, 0.8])
    folded = fold_into_space(x, space, True, True)
    # a quarter-turn multiple (270) brings the heading to 30; the other azimuths turn with it
    assert folded[[2, 4, 6]] == pytest.approx([30.0, -20.0, -10.0])
    x[2] = 60.0
    folded = fold_into_space(x, space, True, True)
    # turned by 0, then mirrored through 45 deg: 60 -> 30, 250 -> -160, -100 -> 190 -> -170
    assert folded[[2, 4, 6]] == pytest.approx([30.0, -160.0, -170.0])


def test_folding_is_a_symmetry_of_the_landing(reference_cfg):
    """A landing and its folded twin (turned by 270 deg and mirrored) give the same responses."""
    from rlv_mujoco.robust import land_conditions

    cfg = with_overrides(reference_cfg, {"condition_space.duration": 0.3})
    x = np.array([3.2, 0.8, 300.0 + 20.0, 1.5, 100.0, 2.5, 200.0, 0.7])
    twin = fold_into_space(x, cfg.condition_space, True, True)
    assert twin[2] == pytest.approx(40.0)
    a, b = land_conditions(cfg, np.vstack([x, twin]))
    assert a["duration"] == 0.3 and a["modes"] == b["modes"]
    for key in ("s_max", "c_min", "a_max", "f_max", "tilt_max_deg"):
        assert b[key] == pytest.approx(a[key], rel=1e-5), key
    assert sorted(leg["s_max"] for leg in b["legs"]) == pytest.approx(sorted(leg["s_max"] for leg in a["legs"]), rel=1e-5)


def toy_records(conditions: list) -> list:
    """An analytic stroke with a ridge inside the box: largest at friction 0.8, pitch 3, v 3.5."""
    out = []
    for c in conditions:
        s = 0.1 + 0.02 * c["v_vertical"] + 0.01 * c["pitch_deg"] + 0.03 * math.exp(-((c["friction_scale"] - 0.8) / 0.1) ** 2)
        out.append({**c, "s_max": s, "c_min": 1.0 - 0.1 * c["slope_deg"], "a_max": 10 * c["v_vertical"],
                    "tilt_max_deg": c["pitch_deg"], "stable": True, "error": None})
    return out


def test_worst_case_finds_an_interior_worst_the_corners_miss(reference_cfg):
    result = worst_case(reference_cfg, requirements=["stroke", "clearance"], lander=toy_records,
                        popsize=16, maxiter=25, seed=3)
    best = 0.1 + 0.02 * 3.5 + 0.01 * 3.0 + 0.03
    corner_best = 0.1 + 0.07 + 0.03 + 0.03 * math.exp(-9)  # friction 0.5 at a corner
    stroke = result.cases["stroke"]
    assert stroke.found_by == "search" and stroke.value > corner_best + 0.02
    assert stroke.value == pytest.approx(best, abs=2e-3) and stroke.fails
    assert stroke.condition["friction_scale"] == pytest.approx(0.8, abs=0.05)
    assert result.cases["clearance"].value == pytest.approx(0.8) and result.cases["clearance"].found_by == "corner"
    assert set(result.conditions()) == {"worstcase_stroke", "worstcase_clearance"}


# --- the command line ------------------------------------------------------------------------


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.mark.parametrize("override, needle", [
    ('dispersion.v_vertical={ dist = "gamma", low = 2.0, high = 3.5 }', "dispersion.v_vertical.dist"),
    ("dispersion.v_vertical.sd=0", "dispersion.v_vertical.sd"),
    ("dispersion.friction_scale.low=1.5", "dispersion.friction_scale: low must be < high"),
    ('dispersion.gust={ dist = "fixed", value = 1.0 }', "dispersion.gust: not a condition dimension"),
])
def test_montecarlo_bad_input_is_one_line_exit_2(reference_path, override, needle):
    result = run("montecarlo", reference_path, "--samples", "2", "--set", override)
    assert result.exit_code == 2, result.output
    assert needle in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.output


def test_commands_need_their_tables(reference_path, tmp_path):
    text = reference_path.read_text()
    no_dispersion, no_space = tmp_path / "no_dispersion.toml", tmp_path / "no_space.toml"
    no_dispersion.write_text(text[: text.index("[dispersion]")])
    no_space.write_text(text[: text.index("[condition_space]")] + text[text.index("[dispersion]"):])
    for args, needle in ((("montecarlo", no_dispersion), "dispersion: missing table"),
                         (("worstcase", no_space), "condition_space: missing table")):
        result = run(*args)
        assert result.exit_code == 2 and needle in result.stderr, result.output


def test_montecarlo_design_file_errors(reference_path, tmp_path):
    design = {"a_x": 1.2, "a_y": 1.5, "b_y": 0.4, "c_x": 3.9, "c_y": -1.0, "p0": 4.0e6}
    missing, extra = tmp_path / "missing.json", tmp_path / "extra.json"
    missing.write_text(json.dumps(design))
    extra.write_text(json.dumps(design | {"orifice_comp": 8e-5, "wheel": 1.0}))
    for path, needle in ((missing, "orifice_comp missing"), (extra, "wheel is not a variable of [design_space]"),
                         (tmp_path / "none.json", "no such design file")):
        for command in ("montecarlo", "worstcase"):
            result = run(command, reference_path, "--design", path, "--samples" if command == "montecarlo" else "--maxiter", "2")
            assert result.exit_code == 2, result.output
            assert needle in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_montecarlo_cli_json_plot_and_worst_toml(reference_path, tmp_path):
    out, data, figure = tmp_path / "mc", tmp_path / "mc.json", tmp_path / "mc.png"
    result = run("montecarlo", reference_path, "--samples", "6", "--workers", "1", "--out", out, "--json", data,
                 "--plot", figure, "--set", "condition_space.duration=0.3")
    assert result.exit_code == 0, result.output
    summary = json.loads(data.read_text())
    assert summary["samples"] == 6 and summary["seed"] == 0 and summary["target"] == 0.0027
    assert sum(summary["modes"].values()) >= summary["failures"]
    assert figure.stat().st_size > 10_000
    assert len((out / "montecarlo.csv").read_text().splitlines()) == 1 + 6  # header and every landing
    import tomllib

    blocks = tomllib.loads((out / "worst_conditions.toml").read_text())["conditions"]
    assert set(blocks) == {"worst_stroke", "worst_clearance", "worst_acceleration", "worst_tilt"}
    stroke = summary["worst_runs"]["stroke"]
    assert blocks["worst_stroke"]["pitch_deg"] == pytest.approx(stroke["condition"]["pitch_deg"], rel=1e-5)
    # the blocks load as conditions of a config
    cfg = load_config(reference_path)
    with_overrides(cfg, {f"conditions.{k}": v for k, v in blocks.items()})


def test_worstcase_cli_on_a_small_box(reference_path, tmp_path):
    target, data = tmp_path / "worst.toml", tmp_path / "worst.json"
    box = ["condition_space.duration=0.3", "condition_space.heading_deg=[0.0, 0.0]",
           "condition_space.slope_deg=[0.0, 0.0]", "condition_space.slope_heading_deg=[0.0, 0.0]",
           "condition_space.pitch_heading_deg=[0.0, 0.0]", "condition_space.friction_scale=[1.0, 1.0]",
           "condition_space.v_horizontal=[0.0, 0.0]"]
    args = [a for item in box for a in ("--set", item)]
    result = run("worstcase", reference_path, "--requirements", "acceleration", "--popsize", "5", "--maxiter", "1",
                 "--workers", "1", "--out", target, "--json", data, *args)
    assert result.exit_code == 0, result.output
    summary = json.loads(data.read_text())
    case = summary["cases"]["acceleration"]
    # vertical speed and pitch vary: the hardest vertical landing is at the top speed
    assert case["condition"]["v_vertical"] == pytest.approx(3.5)
    assert summary["landings"] <= 4 + 5 + 5  # corners, the first population, one generation
    import tomllib

    assert set(tomllib.loads(target.read_text())["conditions"]) == {"worstcase_acceleration"}


def test_the_worst_case_search_seeds_from_a_stores_worst_landings(reference_cfg, tmp_path):
    """montecarlo_seeds reads the store in one pass: its picks are, per requirement, the landings
    of least margin (ties by sample number), worked out here from every row at once."""
    from rlv_mujoco.robust.montecarlo import MonteCarloStore
    from rlv_mujoco.robust.verdict import REQUIREMENTS, failure_modes
    from rlv_mujoco.robust.worstcase import montecarlo_seeds

    run_montecarlo(reference_cfg, 60, out_dir=tmp_path, seed=5, evaluator=toy_landing)
    seeds, notes = montecarlo_seeds(tmp_path, reference_cfg, 3)
    with MonteCarloStore(tmp_path) as store:
        rows = [r for r in store.results() if "untrusted" not in failure_modes(r, reference_cfg.requirements)]
    expected: list[int] = []
    for requirement in REQUIREMENTS.values():
        order = sorted(rows, key=lambda r: (requirement.margin(float(r[requirement.response]),
                                                               reference_cfg.requirements), r["sample"]))
        expected += [r["sample"] for r in order[:3] if r["sample"] not in expected]
    by_sample = {r["sample"]: r for r in rows}
    assert seeds.tolist() == [[float(by_sample[s][n]) for n in CONDITION_DIMENSIONS] for s in expected]
    assert notes == []


def test_a_monte_carlo_drawn_in_chunks_is_the_one_drawn_at_once(reference_cfg, tmp_path, monkeypatch):
    """Landings are planned and queued CHUNK at a time: chunk boundaries change nothing, a run
    cut at any landing resumes across them, and the plan in the store is the seed's."""
    from rlv_mujoco.robust import montecarlo as mc
    from rlv_mujoco.robust.montecarlo import MonteCarloStore

    whole = run_montecarlo(reference_cfg, 45, out_dir=tmp_path / "whole", seed=4, evaluator=toy_landing)
    monkeypatch.setattr(mc, "CHUNK", 7)
    first = run_montecarlo(reference_cfg, 20, out_dir=tmp_path / "chunked", seed=4, evaluator=toy_landing)
    assert first.evaluated == 20
    with MonteCarloStore(tmp_path / "chunked") as store:  # as if killed mid-chunk: landings 9 and 12 lost
        with store.connection:
            store.connection.execute("DELETE FROM results WHERE sample IN (9, 12)")
    chunked = run_montecarlo(reference_cfg, 45, out_dir=tmp_path / "chunked", seed=4, evaluator=toy_landing)
    assert chunked.evaluated == 27  # the two lost, and 20..44
    strip = lambda records: [{k: v for k, v in r.items() if k not in ("wall_time", "cpu_time")} for r in records]
    assert strip(chunked.records) == strip(whole.records)
    assert (chunked.failures, chunked.modes, chunked.worst) == (whole.failures, whole.modes, whole.worst)
    with MonteCarloStore(tmp_path / "chunked") as a, MonteCarloStore(tmp_path / "whole") as b:
        assert np.array_equal(a.plan()[1], b.plan()[1])
        points = np.column_stack([sample_points(reference_cfg.dispersion, 45, seed=4), np.ones(45)])
        assert np.array_equal(a.plan()[1][:, :8], points[:, :8])


def test_a_large_monte_carlo_keeps_its_statistics_not_its_rows(reference_cfg, tmp_path, monkeypatch):
    from rlv_mujoco.robust import montecarlo as mc

    small = run_montecarlo(reference_cfg, 50, out_dir=tmp_path / "a", seed=6, evaluator=toy_landing)
    monkeypatch.setattr(mc, "RECORDS_KEPT", 10)
    large = run_montecarlo(reference_cfg, 50, out_dir=tmp_path / "b", seed=6, evaluator=toy_landing)
    assert len(small.records) == 50 and large.records == []
    assert (large.samples, large.failures, large.p_fail_upper, large.worst, large.influence) == \
        (small.samples, small.failures, small.p_fail_upper, small.worst, small.influence)


def test_the_influence_is_the_rank_correlation_worked_out_here(reference_cfg, tmp_path):
    """Each dimension's Spearman correlation with each requirement's margin over the trusted
    landings, headings folded to their angle from the nearest leg: ranks and a correlation
    coefficient worked out here from the stored rows."""
    from scipy.stats import rankdata
    from rlv_mujoco.robust.verdict import REQUIREMENTS, failure_modes

    result = run_montecarlo(reference_cfg, 300, out_dir=tmp_path, seed=8, evaluator=toy_landing)
    ok = [r for r in result.records if "untrusted" not in failure_modes(r, reference_cfg.requirements)]
    for name, requirement in REQUIREMENTS.items():
        margin = np.array([requirement.margin(float(r[requirement.response]), reference_cfg.requirements) for r in ok])
        for dim in CONDITION_DIMENSIONS:
            x = np.array([float(r[dim]) for r in ok])
            if dim.endswith("heading_deg"):
                x = np.minimum(x % 90.0, 90.0 - x % 90.0)
            got = result.influence[name][dim]
            if np.ptp(x) == 0 or np.ptp(margin) == 0:
                assert got is None
            else:
                expected = np.corrcoef(rankdata(x), rankdata(margin))[0, 1]
                assert got == pytest.approx(expected, abs=1e-12), (name, dim)
