"""Condition sweeps: symmetry of the legs under a 90 deg turn, sampling, ranking, the sweep on a
tiny space, the TOML writer and the tipping boundary."""

import tomllib

import numpy as np
import pytest

from rlv_mujoco.conditions import (
    conditions_to_toml, critical_conditions, rank_runs, run_conditions, sample_conditions, sweep,
    tipping_boundary,
)
from rlv_mujoco.config import CONDITION_DIMENSIONS, config_from_dict, with_overrides
from rlv_mujoco.errors import RlvError
from rlv_mujoco.landing import simulate


def _landing(cfg, **cond):
    table = {"v_vertical": 3.0, "duration": 0.3} | cond
    return simulate(with_overrides(cfg, {"conditions.probe": table}), "probe", record=False)


@pytest.mark.parametrize(
    "first, turned",
    [
        # Level ground, no horizontal speed, the axis tilted 2 deg: heading and tilt turned by 90.
        ({"heading_deg": 0.0, "pitch_deg": 2.0, "pitch_heading_deg": 20.0},
         {"heading_deg": 90.0, "pitch_deg": 2.0, "pitch_heading_deg": 110.0}),
        # Level ground, drifting at 0.8 m/s toward 10 deg, then toward 100 deg.
        ({"v_horizontal": 0.8, "heading_deg": 10.0}, {"v_horizontal": 0.8, "heading_deg": 100.0}),
    ],
)
def test_turn_by_90_deg_permutes_legs(reference_cfg, first, turned):
    a = _landing(reference_cfg, **first)
    b = _landing(reference_cfg, **turned)
    legs = len(a.legs)
    # Leg i+1 sits 90 deg further round: in the turned landing it does what leg i did.
    for i in range(legs):
        for key in ("f_max", "s_max"):
            assert b.legs[(i + 1) % legs][key] == pytest.approx(a.legs[i][key], rel=1e-6), (i, key)
    for key in ("a_max", "f_max", "s_max", "c_min", "tilt_max_deg"):
        assert getattr(b, key) == pytest.approx(getattr(a, key), rel=1e-6), key
    # And the legs really differ, so the permutation is seen.
    forces = [leg["f_max"] for leg in a.legs]
    assert max(forces) / min(forces) > 1.01


@pytest.fixture(scope="module")
def space(reference_cfg):
    cfg = with_overrides(reference_cfg, {"condition_space": {
        "v_vertical": [2.0, 3.5], "v_horizontal": [0.0, 1.0], "heading_deg": [0.0, 45.0],
        "slope_deg": [0.0, 2.0], "pitch_deg": [0.0, 3.0], "friction_scale": [0.8, 0.8], "duration": 0.5,
    }})
    return cfg.condition_space


def test_latin_hypercube_within_bounds_and_stratified(space):
    samples = 20
    conds = sample_conditions(space, samples, seed=3, corners="none")
    assert len(conds) == samples
    for name in CONDITION_DIMENSIONS:
        lo, hi = space.bounds[name]
        values = np.array([c[name] for c in conds])
        assert np.all((values >= lo) & (values <= hi)), name
        if lo < hi:  # one point in each of the 20 equal strata
            strata = np.floor((values - lo) / (hi - lo) * samples).astype(int)
            assert sorted(strata) == list(range(samples)), name
    assert all(c["friction_scale"] == 0.8 and c["duration"] == 0.5 for c in conds)
    assert sample_conditions(space, samples, seed=3, corners="none") == conds  # seeded


def test_corners(space):
    main = [c for c in sample_conditions(space, 0, corners="main")]
    assert len(main) == 2**4  # v_vertical, v_horizontal, slope_deg, pitch_deg
    got = {(c["v_vertical"], c["v_horizontal"], c["slope_deg"], c["pitch_deg"]) for c in main}
    assert got == {(a, b, s, p) for a in (2.0, 3.5) for b in (0.0, 1.0) for s in (0.0, 2.0) for p in (0.0, 3.0)}
    assert all(c["heading_deg"] == 22.5 for c in main)  # others at the middle of their range
    assert len(sample_conditions(space, 0, corners="all")) == 2**5  # friction_scale is fixed
    assert len(sample_conditions(space, 0, corners=["heading_deg"])) == 2
    with pytest.raises(RlvError, match="corners"):
        sample_conditions(space, 0, corners=["gust"])


def _run(name, **values):
    base = {"a_max": 30.0, "f_max": 1e5, "s_max": 0.1, "c_min": 0.9, "tilt_max_deg": 1.0, "stable": True, "error": None}
    return {"name": name} | base | values


def test_rank_runs_by_hand():
    runs = [
        _run("a", a_max=40.0, c_min=0.80),
        _run("b", a_max=35.0, f_max=2e5, c_min=0.95),
        _run("c", s_max=0.2, c_min=0.70, tilt_max_deg=45.0, stable=False),
        _run("d", error="diverged", a_max=None, f_max=None, s_max=None, c_min=None, tilt_max_deg=None, stable=None),
        _run("e", a_max=20.0, tilt_max_deg=5.0),
    ]
    ranked = rank_runs(runs, top=2)
    assert [r["name"] for r in ranked["a_max"]] == ["a", "b"]
    assert [r["name"] for r in ranked["f_max"]][0] == "b"
    assert [r["name"] for r in ranked["s_max"]][0] == "c"
    assert [r["name"] for r in ranked["c_min"]] == ["c", "a"]
    assert [r["name"] for r in ranked["tilt_max_deg"]] == ["c", "e"]
    assert [r["name"] for r in ranked["tipped"]] == ["c"]
    assert [r["name"] for r in ranked["failed"]] == ["d"]


def test_sweep_on_a_tiny_space_finds_cond1(reference_cfg):
    """Only v_vertical varies, in [2, 3.5]: the corner at 3.5 m/s is cond1 exactly, and the
    hardest landing for acceleration, force, stroke and clearance."""
    cfg = with_overrides(reference_cfg, {"condition_space": {"v_vertical": [2.0, 3.5], "duration": 0.3}})
    result = sweep(cfg, 2, seed=0, corners="all", reference=["cond1"])
    assert len(result.runs) == 4 and all(r["error"] is None for r in result.runs)
    cond1 = simulate(reference_cfg, "cond1", duration=0.3, record=False)
    critical = result.critical()
    for key in ("a_max", "f_max", "s_max"):
        assert critical[key]["v_vertical"] == 3.5, key
        assert critical[key][key] == pytest.approx(getattr(cond1, key), rel=1e-9), key
    assert critical["c_min"]["v_vertical"] == 3.5
    assert result.reference[0]["a_max"] == pytest.approx(cond1.a_max, rel=1e-9)
    slowest = min(result.runs, key=lambda r: r["v_vertical"])
    assert slowest["a_max"] < critical["a_max"]["a_max"]

    # The critical conditions as TOML: valid, and a config takes them as they are.
    text = conditions_to_toml(critical_conditions(result), header="from a test")
    parsed = tomllib.loads(text)["conditions"]
    assert parsed["critical_a_max"]["v_vertical"] == 3.5
    assert parsed["critical_a_max"]["duration"] == 0.3
    again = config_from_dict(dict(reference_cfg.raw) | {"conditions": parsed})
    rerun = simulate(again, "critical_a_max", record=False)
    assert rerun.a_max == pytest.approx(cond1.a_max, rel=1e-6)


def test_run_conditions_in_two_processes(reference_cfg):
    conds = [
        {n: 0.0 for n in CONDITION_DIMENSIONS} | {"friction_scale": 1.0, "v_vertical": v, "duration": 0.2, "name": f"v{v}"}
        for v in (2.5, 3.5)
    ]
    progress = []
    records = run_conditions(reference_cfg, conds, workers=2, progress=lambda d, n: progress.append((d, n)))
    assert [r["name"] for r in records] == ["v2.5", "v3.5"]  # input order
    assert progress[0] == (0, 2) and progress[-1] == (2, 2)
    direct = simulate(with_overrides(reference_cfg, {"conditions.cond1.duration": 0.2}), "cond1", record=False)
    assert records[1]["a_max"] == pytest.approx(direct.a_max, rel=1e-9)
    assert records[0]["a_max"] < records[1]["a_max"]


def test_run_designs_lands_each_design_as_run_conditions_does_and_names_a_bad_condition(reference_cfg):
    """run_designs checks each distinct condition once a batch (the designs share their
    touchdowns); every design's records are still its own, in order, and a bad condition is
    refused before any landing, naming the field."""
    from rlv_mujoco.conditions import run_designs
    from rlv_mujoco.config import apply_design
    conds = [{n: 0.0 for n in CONDITION_DIMENSIONS} | {"friction_scale": 1.0, "v_vertical": v, "duration": 0.2,
                                                       "name": f"v{v}"} for v in (2.5, 3.5)]
    soft = apply_design(reference_cfg, {"p0": 3.0e6})
    out = run_designs([(reference_cfg, conds), (soft, conds)])
    assert [[r["name"] for r in records] for records in out] == [["v2.5", "v3.5"], ["v2.5", "v3.5"]]
    for cfg, records in zip((reference_cfg, soft), out):
        direct = run_conditions(cfg, conds)
        assert [r["a_max"] for r in records] == [r["a_max"] for r in direct]
    assert out[1][1]["a_max"] != out[0][1]["a_max"]  # each design landed as itself
    with pytest.raises(RlvError, match="v_vertical"):
        run_designs([(reference_cfg, conds), (soft, [conds[0] | {"v_vertical": -1.0}])])


def test_failed_run_is_kept_with_its_reason(reference_cfg):
    # A timestep far too coarse for the contact stiffness: the run fails, the sweep goes on.
    cond = {n: 0.0 for n in CONDITION_DIMENSIONS} | {"friction_scale": 1.0, "v_vertical": 3.0, "duration": 0.2, "name": "x"}
    record = run_conditions(reference_cfg, [cond], timestep=5e-3)[0]
    assert record["error"] and record["a_max"] is None
    assert rank_runs([record])["failed"] == [record]


def test_toml_writer_quotes_and_rejects():
    text = conditions_to_toml({"odd name": {"description": 'say "hi"\\', "v_vertical": 3.0, "n": 2, "flag": True}})
    parsed = tomllib.loads(text)["conditions"]["odd name"]
    assert parsed == {"description": 'say "hi"\\', "v_vertical": 3.0, "n": 2, "flag": True}
    with pytest.raises(RlvError, match="non-finite"):
        conditions_to_toml({"x": {"v_vertical": float("nan")}})
    with pytest.raises(RlvError, match="numbers and strings"):
        conditions_to_toml({"x": {"v_vertical": {"a": 1}}})


def test_tipping_boundary_small_grid(reference_cfg):
    # Between two legs ("2-2" mode) on level ground: upright at rest, over at 8 m/s (2 s runs).
    boundary = tipping_boundary(reference_cfg, slopes=[0.0], speeds=[0.0, 8.0], heading_deg=45.0, duration=2.0)
    assert boundary.stable.tolist() == [[True, False]]
    assert boundary.critical_speed.tolist() == [8.0]
    assert boundary.monotone
    assert boundary.tilt_max_deg[0, 1] > reference_cfg.requirements.tipping_limit_deg


def test_check_touchdown_refuses_what_the_config_refuses_with_the_same_words(reference_cfg):
    """config.check_touchdown (what a batch of landings checks of each condition) against the
    whole config's check of the same table under [conditions.x]: the same verdict and message."""
    from rlv_mujoco.config import check_touchdown
    good = {n: 0.0 for n in CONDITION_DIMENSIONS} | {"friction_scale": 1.0, "v_vertical": 3.0, "duration": 1.0}
    bad = [good | {"v_vertical": -1.0}, good | {"duration": 0.0}, good | {"v_vertical": float("nan")},
           good | {"slope_deg": 91.0}, good | {"friction_scale": -2.0}, good | {"wind": 1.0}]
    assert check_touchdown("conditions.x", good).v_vertical == 3.0
    for table in bad:
        with pytest.raises(RlvError) as whole:
            config_from_dict(reference_cfg.raw, {"conditions.x": table})
        with pytest.raises(RlvError) as alone:
            check_touchdown("conditions.x", table)
        assert str(alone.value) == str(whole.value)
