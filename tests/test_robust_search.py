"""The robust search's pieces (rlv_mujoco.robust.search) against values worked out by hand, and
the whole search on a vehicle whose landings are closed-form, where the best safe design is known."""

import math

import numpy as np
import pytest
from scipy.stats import genpareto

from rlv_mujoco.config import CONDITION_DIMENSIONS, apply_design, design_vector, with_overrides
from rlv_mujoco.errors import RlvError
from rlv_mujoco.robust.dispersion import sample_points
from rlv_mujoco.robust.search import FAILED_MARGIN, SearchSettings, landing_margin, robust_search
from rlv_mujoco.robust.tail import tail_quantile, tail_shape


def _record(**values):
    out = {"a_max": 30.0, "f_max": 1e5, "s_max": 0.150, "c_min": 0.9, "tilt_max_deg": 3.0, "stable": True,
           "outcome": "settled", "error": None, "energy_error": 0.0}
    out.update(values)
    return out


def test_landing_margin_is_the_smallest_relative_margin(reference_cfg):
    req = reference_cfg.requirements  # stroke 0.165 m, clearance 0.5 m, a 50 m/s^2, tilt 30 deg
    # stroke (0.165 - 0.150) / 0.165 = 0.0909; clearance 0.8, acceleration 0.4, tilt 0.9
    assert landing_margin(_record(), req) == pytest.approx(0.015 / 0.165)
    assert landing_margin(_record(c_min=0.52), req) == pytest.approx(0.04)
    assert landing_margin(_record(s_max=0.170), req) == pytest.approx(-0.005 / 0.165)  # broken: negative
    assert landing_margin(_record(stable=False, outcome="tipped"), req) == FAILED_MARGIN
    assert landing_margin(_record(error="diverged", a_max=None), req) == FAILED_MARGIN
    assert landing_margin(_record(outcome="unsettled"), req) == FAILED_MARGIN  # untrusted counts as failed


def test_tail_quantile_by_hand_and_on_known_tails():
    # k = 3 excesses over 0.5: 0.4, 0.3, 0.2, scale 0.3; P(m < 0.5 - y) = 0.03 exp(-y / 0.3) = 0.001
    assert tail_quantile([0.3, 0.1, 0.5, 0.2], 100, 0.001, "exponential") == pytest.approx(0.5 - 0.3 * math.log(30.0))
    # the same excesses by probability-weighted moments: sorted 0.2, 0.3, 0.4, p_i = 0.65/3, 1.65/3,
    # 2.65/3; a0 = 0.3, a1 = (0.2 * 2.35 + 0.3 * 1.35 + 0.4 * 0.35) / 9 = 0.1128; k = a0 / (a0 - 2 a1) - 2
    a0, a1 = 0.3, (0.2 * 2.35 + 0.3 * 1.35 + 0.4 * 0.35) / 9
    k, scale = a0 / (a0 - 2 * a1) - 2, 2 * a0 * a1 / (a0 - 2 * a1)
    assert tail_shape([0.4, 0.3, 0.2]) == pytest.approx((min(k, 0.5), a0 * 1.5 if k > 0.5 else scale))
    # at or above k / total the empirical quantile of what is known
    assert tail_quantile([0.1, 0.2, 0.3, 0.4], 100, 0.03) == pytest.approx(0.4)
    # margins 1 - X, X exponential of mean 0.1: the p-quantile is 1 + 0.1 ln p
    rng = np.random.default_rng(5)
    m = 1.0 - rng.exponential(0.1, 200_000)
    worst = np.sort(m)[:1000]
    assert tail_quantile(worst, m.size, 1e-4, "exponential") == pytest.approx(1.0 + 0.1 * math.log(1e-4), abs=0.01)
    assert tail_quantile(worst, m.size, 1e-4) == pytest.approx(1.0 + 0.1 * math.log(1e-4), abs=0.02)
    # a bounded tail: margins 1 - X, X uniform on [0, 1] (a generalised Pareto of k = 1 near its end;
    # held at k 0.5, the estimate errs on the safe side, below the true quantile 1 - (1 - p))
    u = 1.0 - rng.uniform(0.0, 1.0, 200_000)
    q = tail_quantile(np.sort(u)[:1000], u.size, 1e-4)
    assert 1e-4 - 0.002 < q < 1e-4 + 0.0001
    # a generalised Pareto of k = 0.3 (scipy's c = -0.3), scale 0.1: P(X > x) = (1 - 0.3 x / 0.1)^(1 / 0.3)
    x = genpareto.rvs(-0.3, scale=0.1, size=200_000, random_state=7)
    g = 1.0 - x
    exact = 1.0 - 0.1 / 0.3 * (1.0 - 1e-4 ** 0.3)
    assert tail_quantile(np.sort(g)[:1000], g.size, 1e-4) == pytest.approx(exact, abs=0.01)
    for bad in (([0.1, 0.2], 100, 0.01), ([0.1, 0.2, 0.3], 2, 0.01), ([0.1, 0.2, 0.3], 100, 0.0)):
        with pytest.raises(ValueError):
            tail_quantile(*bad)


def test_search_settings_are_checked():
    for bad in ({"tail": 2}, {"landings": 10, "tail": 20}, {"rhoend": 0.2, "rhobeg": 0.1}, {"rounds": 0},
                {"length_weight": -1.0}, {"tail_fit": "normal"}, {"settle_tolerance": 0.0}, {"tail": 40, "tail_set": 30}):
        with pytest.raises(RlvError, match="robust."):
            SearchSettings(**bad)


P0_REF = 3.5e6


def _closed_form_land(cfg, conditions):
    """A vehicle whose landings are closed-form: a_max 30 (p0 / 3.5 MPa) m/s^2, the stroke
    0.1 (3.5 MPa / p0) w, w = 1 + pitch / 12 deg + drift / 4 m/s + slope / 8 deg, everything else
    safe (cond1 and cond2 have no pitch: their strokes do not bind). The counts go to `calls`."""
    p0 = cfg.damper.p0
    _closed_form_land.calls += len(conditions)
    return [_record(a_max=30.0 * p0 / P0_REF, s_max=0.1 * (P0_REF / p0) * _load(c),
                    c_min=0.9, tilt_max_deg=1.0) for c in conditions]


_closed_form_land.calls = 0


def _problem_config(reference_cfg):
    # only p0 varies (the hard points fixed at the baseline's): a one-variable search
    return with_overrides(reference_cfg, {"design_space": {"p0": [2.5e6, 5.0e6]}})


def _load(c):
    return 1.0 + c["pitch_deg"] / 12.0 + c["v_horizontal"] / 4.0 + c["slope_deg"] / 8.0


def _exact_p0(cfg, p):
    """The least p0 whose true p-quantile stroke is 0.165 m: the (1 - p)-quantile of the load
    factor w from two million touchdowns of the dispersion (a seed the search does not use)."""
    x = sample_points(cfg.dispersion, 2_000_000, seed=99)
    names = ("pitch_deg", "v_horizontal", "slope_deg")
    w = _load({n: x[:, CONDITION_DIMENSIONS.index(n)] for n in names})
    return 0.1 * P0_REF * float(np.quantile(w, 1.0 - p)) / 0.165


def test_the_search_finds_the_least_p0_whose_stroke_quantile_holds(reference_cfg, tmp_path):
    cfg = _problem_config(reference_cfg)
    p = 0.001
    baseline = {"a_max": 30.0, "l_max": 4.0875, "s_max_cond1": 0.126, "s_max_cond2": 0.160, "c_min_cond2": 0.89}
    settings = SearchSettings(landings=2000, tail=60, tail_set=120, max_evals=60, rounds=3, rhobeg=0.1, rhoend=1e-4)
    counted = []
    result = robust_search(cfg, design_vector(cfg), baseline, p, land=_closed_form_land, settings=settings,
                           memo=tmp_path / "memo.sqlite", progress=lambda done, total: counted.append((done, total)))
    assert result.stop == "converged" and result.design is not None
    # progress: the landings made, rising to the search's own count, of the rounds' budget
    planned = (settings.rounds + 1) * settings.landings + settings.rounds * settings.max_evals * (settings.tail_set + 2)
    assert counted[0] == (0, planned)  # counted from the start: the first batch is not "done before"
    assert counted[-1] == (result.landings, planned) and all(b[0] > a[0] for a, b in zip(counted, counted[1:]))
    exact = _exact_p0(cfg, p)
    # the fitted tail of 60 of 2000 landings: within 3 % of the exact quantile's p0
    assert result.design["p0"] == pytest.approx(exact, rel=0.03)
    evaluation = result.evaluation
    assert evaluation.a_max == pytest.approx(30.0 * result.design["p0"] / P0_REF)
    assert evaluation.constraints["tail_quantile"] >= 0.0
    assert evaluation.constraints["tail_quantile"] < 0.01  # the constraint is active at the optimum

    # a rerun replays every landing from the memo: none is made again, the same design
    calls = _closed_form_land.calls
    again = robust_search(cfg, design_vector(cfg), baseline, p, land=_closed_form_land, settings=settings,
                          memo=tmp_path / "memo.sqlite")
    assert _closed_form_land.calls == calls and again.landings == 0 and again.design == result.design

    # inputs perturbed by 1e-9 relative (the vehicle's mass and the start): the same design within 1 %
    nudged = with_overrides(cfg, {"vehicle.mass": cfg.vehicle.mass * (1 + 1e-9)})
    start = {k: v * (1 + 1e-9) for k, v in design_vector(cfg).items()}
    moved = robust_search(nudged, start, baseline, p, land=_closed_form_land, settings=settings)
    assert moved.evaluation.a_max == pytest.approx(evaluation.a_max, rel=0.01)


def test_an_edited_memo_row_is_landed_again(tmp_path):
    import sqlite3

    from rlv_mujoco.robust.search import LandingMemo

    memo = LandingMemo(tmp_path / "memo.sqlite")
    memo.put("k", [_record(a_max=31.0)])
    assert memo.get("k")[0]["a_max"] == 31.0
    memo.close()
    db = sqlite3.connect(tmp_path / "memo.sqlite")  # a hand edit of the stored landing
    db.execute("UPDATE landings SET value = replace(value, '31.0', '1000000.0')")
    db.commit()
    db.close()
    again = LandingMemo(tmp_path / "memo.sqlite")
    assert again.get("k") is None  # not trusted: the search lands it again


M_REF = 6000.0
A_REF = 7.2e-5


def _two_variable_land(cfg, conditions):
    """Closed-form landings of two design variables that pull against each other, and of the
    vehicle's mass (so a perturbed mass moves every landing): a_max 30 (p0 / 3.5 MPa)^0.6
    (A_ref / orifice_comp)^0.4 m/s^2, the stroke 0.1 (3.5 MPa / p0)^0.7 (orifice_comp /
    A_ref)^0.3 (mass / 6000 kg) w m (w the load factor of :func:`_load`)."""
    p0, area, mass = cfg.damper.p0, cfg.damper.orifice_comp, cfg.vehicle.mass
    a = 30.0 * (p0 / P0_REF) ** 0.6 * (A_REF / area) ** 0.4
    s = 0.1 * (P0_REF / p0) ** 0.7 * (area / A_REF) ** 0.3 * mass / M_REF
    return [_record(a_max=a, s_max=s * _load(c), c_min=0.9, tilt_max_deg=1.0) for c in conditions]


def test_a_1e9_perturbation_leaves_the_search_path_unchanged(reference_cfg):
    """Stability (docs/robust.md): CMA-ES ranks, so a perturbation smaller than half the run's
    tie_gap makes every choice the same; a 1e-9 relative change of the mass and of the start
    gives the same design within 1e-6 (far inside the 1 % of a_max asked), with the same
    evaluations, and the run's tie_gap is far above the change it caused in any value."""
    cfg = with_overrides(reference_cfg, {"design_space": {"p0": [2.5e6, 5.0e6], "orifice_comp": [5.0e-5, 1.2e-4]}})
    baseline = {"a_max": 30.0, "l_max": 4.0875, "s_max_cond1": 0.126, "s_max_cond2": 0.160, "c_min_cond2": 0.89}
    settings = SearchSettings(landings=1000, tail=40, tail_set=80, max_evals=60, rounds=2, sigma=0.25)
    p = 0.001
    first = robust_search(cfg, design_vector(cfg), baseline, p, land=_two_variable_land, settings=settings)
    nudged = with_overrides(cfg, {"vehicle.mass": cfg.vehicle.mass * (1 + 1e-9)})
    start = {k: v * (1 + 1e-9) for k, v in design_vector(cfg).items()}
    second = robust_search(nudged, start, baseline, p, land=_two_variable_land, settings=settings)
    assert first.design is not None and second.design is not None
    assert second.evaluation.a_max == pytest.approx(first.evaluation.a_max, rel=1e-6)
    for name, value in first.design.items():
        assert second.design[name] == pytest.approx(value, rel=1e-6)
    assert [r.evaluations for r in second.rounds] == [r.evaluations for r in first.rounds]
    # the certificate: every value moved by far less than half the smallest gap a choice compared
    moved = max(abs(a[0] - b[0]) for r1, r2 in zip(first.rounds, second.rounds)
                for a, b in zip(r1.history, r2.history))
    assert moved < 1e-6 < first.tie_gap / 2
    # and the design is the one the constraint asks for: the quantile active, every landing safe
    assert 0.0 <= first.evaluation.constraints["tail_quantile"] < 0.01
    # COBYLA uses the values themselves, so it carries no such certificate (kept for comparison)
    assert SearchSettings(method="cobyla").method == "cobyla"
    with pytest.raises(RlvError, match="robust.method"):
        SearchSettings(method="nelder-mead")


def test_the_penalty_ranks_a_design_breaking_only_the_quantile_beside_the_feasible_ones():
    """search.penalty (docs/robust.md): w = 3 ranks a design whose quantile is 0.01 short by its
    objective + 0.03, before a feasible design of a worse objective; w = 0 (the tiers) after every
    feasible one; a design breaking any other constraint after both, whatever w."""
    from rlv_mujoco.robust.search import INFEASIBLE, Evaluation, _fitness

    def design(objective, quantile, other=0.1):
        return Evaluation([0.5], {"p0": 1.0}, objective, {"tail_quantile": quantile, "cond1.s_max": other},
                          30.0, 4.0, quantile)

    short, feasible, broken = design(0.60, -0.01), design(0.64, 0.002), design(0.30, 0.05, other=-0.2)
    assert _fitness(short, 3.0) == pytest.approx(0.63) and _fitness(feasible, 3.0) == pytest.approx(0.64)
    assert _fitness(short, 0.0) == pytest.approx(INFEASIBLE + 0.01) and _fitness(feasible, 0.0) < INFEASIBLE
    assert _fitness(broken, 3.0) == _fitness(broken, 0.0) == pytest.approx(2 * INFEASIBLE + 0.2)
    with pytest.raises(RlvError, match="robust.penalty"):
        SearchSettings(penalty=-1.0)
    with pytest.raises(RlvError, match="robust.penalty"):
        SearchSettings(penalty=True)


def test_with_or_without_the_penalty_the_search_ends_on_the_constraint(reference_cfg):
    """On the closed-form problem of two variables pulling against each other the optimum lies on
    the quantile's constraint: the tiers (w = 0) and the penalty (w = 3, above the constraint's
    multiplier) both end on it; the penalty's design is no worse, and the rounds go on while a
    restart still improves the objective."""
    cfg = with_overrides(reference_cfg, {"design_space": {"p0": [2.5e6, 5.0e6], "orifice_comp": [5.0e-5, 1.2e-4]}})
    baseline = {"a_max": 30.0, "l_max": 4.0875, "s_max_cond1": 0.126, "s_max_cond2": 0.160, "c_min_cond2": 0.89}
    runs = {w: robust_search(cfg, design_vector(cfg), baseline, 0.001, land=_two_variable_land,
                             settings=SearchSettings(landings=1000, tail=40, tail_set=80, max_evals=40, rounds=4,
                                                     sigma=0.25, penalty=w)) for w in (0.0, 3.0)}
    for run in runs.values():
        assert 0.0 <= run.evaluation.constraints["tail_quantile"] < 0.01
        objectives = [r.best.objective for r in run.rounds]
        # a round is followed by another only while it improved on the one before (or was round 1)
        for k in range(1, len(objectives) - 1):
            assert objectives[k - 1] - objectives[k] >= 1e-3 * abs(objectives[k]) \
                or not 0.0 <= run.rounds[k].full_quantile <= 0.01
    assert runs[3.0].evaluation.objective <= runs[0.0].evaluation.objective * (1 + 1e-3)


def test_screening_lands_fewer_tail_sets_and_changes_no_choice(reference_cfg):
    """search.screen (docs/robust.md): a design whose objective is already above its generation's
    mu-th best fitness (or above the best feasible objective) cannot be selected, so its tail set is
    not landed. The search then makes exactly the same choices as one landing every tail set: the
    same rounds, the same best designs bit for bit, the same objective for every design both
    landed; and fewer landings."""
    cfg = with_overrides(reference_cfg, {"design_space": {"p0": [2.5e6, 5.0e6], "orifice_comp": [5.0e-5, 1.2e-4]}})
    baseline = {"a_max": 30.0, "l_max": 4.0875, "s_max_cond1": 0.126, "s_max_cond2": 0.160, "c_min_cond2": 0.89}
    runs = {flag: robust_search(cfg, design_vector(cfg), baseline, 0.001, land=_two_variable_land,
                                settings=SearchSettings(landings=1000, tail=40, tail_set=80, max_evals=40, rounds=3,
                                                        sigma=0.25, screen=flag, schedule=())) for flag in (False, True)}
    full, screened = runs[False], runs[True]
    assert [r.best.design for r in screened.rounds] == [r.best.design for r in full.rounds]
    assert screened.design == full.design and [r.evaluations for r in screened.rounds] == [
        r.evaluations for r in full.rounds]
    skipped = 0
    for r1, r2 in zip(full.rounds, screened.rounds):
        for a, b in zip(r1.history, r2.history):
            assert b[:2] == a[:2]  # the objective and a_max: known before the tail set
            if math.isnan(b[2]) and not math.isnan(a[2]):  # screened: its tail set not landed
                skipped += 1
                assert a[3] == 0.0 or a[0] >= r2.best.objective  # never the round's best
            elif math.isnan(a[2]):  # no tail set in either: a two-condition requirement broken
                assert math.isnan(b[2]) and b[3] == a[3]
            else:
                assert b[2:] == a[2:]
    assert skipped > 0 and screened.landings < full.landings
    assert screened.landings == full.landings - 80 * skipped
    with pytest.raises(RlvError, match="robust.screen"):
        SearchSettings(screen=1)


def test_the_schedule_sizes_each_round_and_the_whole_set_judges_every_round_alike(reference_cfg):
    """search.schedule: round 1 judges its designs on its 20 worst touchdowns with the tail fitted
    to 12, round 2 on the settings' 80 with 40; each round's best is judged on all the touchdowns
    with the tail fitted to 40 whatever its round's sizes (one estimate for every round)."""
    from rlv_mujoco.robust.search import search_conditions
    cfg = with_overrides(reference_cfg, {"design_space": {"p0": [2.5e6, 5.0e6], "orifice_comp": [5.0e-5, 1.2e-4]}})
    baseline = {"a_max": 30.0, "l_max": 4.0875, "s_max_cond1": 0.126, "s_max_cond2": 0.160, "c_min_cond2": 0.89}
    settings = SearchSettings(landings=1000, tail=40, tail_set=80, max_evals=30, rounds=2, sigma=0.25,
                              schedule=[[20, 12, 40]], restart_gain=0.0)
    assert settings.sizes(1) == (20, 12, 40) and settings.sizes(2) == (80, 40, 30)
    run = robust_search(cfg, design_vector(cfg), baseline, 0.001, land=_two_variable_land, settings=settings)
    assert [len(r.tail) for r in run.rounds] == [20, 80]
    assert run.rounds[0].evaluations > run.rounds[1].evaluations  # 40 designs against 30 (whole generations)
    conditions = search_conditions(cfg, settings)
    for r in run.rounds:
        margins = np.sort([landing_margin(x, cfg.requirements)
                           for x in _two_variable_land(apply_design(cfg, r.best.design), conditions)])
        assert r.full_quantile == pytest.approx(tail_quantile(margins[:40], 1000, 0.001), abs=1e-12)
    for bad in ([[10, 12, 40]], [[20, 12]], [[20, 2, 40]], [[2000, 12, 40]], "x"):
        with pytest.raises(RlvError, match="robust.schedule"):
            SearchSettings(schedule=bad)
