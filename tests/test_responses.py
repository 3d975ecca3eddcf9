"""The response registry (rlv_mujoco.responses): the limits and senses of the requirements by
hand, and every list of responses in the code read from it (so that a new response is one entry)."""

import pytest

from rlv_mujoco.config import load_config
from rlv_mujoco.responses import (
    KINEMATIC_RESPONSES, LANDING_RESPONSES, Response, check, per_leg_keys, ranked, response,
    response_keys, surrogate_names,
)

from conftest import REFERENCE


def test_requirement_checks_by_hand(reference_cfg):
    req = reference_cfg.requirements  # accel 50 m/s^2, stroke 0.165 m, clearance 0.5 m
    assert check("a_max", 50.0, req) == {"value": 50.0, "limit": 50.0, "ok": True}  # equality meets
    assert check("cond1.a_max", 50.5, req)["ok"] is False
    assert check("c_min", 0.49, req) == {"value": 0.49, "limit": 0.5, "ok": False}
    assert check("s_max", 0.165, req)["ok"] is True
    assert check("stable", False, req) == {"value": False, "limit": True, "ok": False}
    assert check("alpha_deg", 18.01, req) == {"value": 18.01, "limit": 18.0, "ok": False}
    assert check("margin", 0.06, req)["ok"] is True  # >= 0.05 m


def test_display_in_table_units():
    assert response("f_max").display(136180.4) == "136.18"  # kN
    assert response("s_max").display(0.1266) == "126.6"  # mm
    assert response("energy_error").display(0.00081) == "0.081"  # %
    assert response("stable").display(True) == "yes"
    assert response("s_max").display_limit(0.165) == "<= 165"
    assert response("c_min").table_name == "c_min (m)"
    with pytest.raises(KeyError, match="not a registered response"):
        response("nothing")


def test_an_entry_must_be_consistent():
    with pytest.raises(ValueError, match="needs a requirement"):
        Response("x", "m", "x", sense="max")
    with pytest.raises(ValueError, match="sense"):
        Response("x", "m", "x", requirement="accel_max", sense="below")


def test_every_list_of_responses_is_the_registry_s():
    from rlv_mujoco import conditions
    from rlv_mujoco.study import fit as fitting
    from rlv_mujoco.doe.evaluate import LANDING_COLUMNS
    from rlv_mujoco.landing import RESPONSE_KEYS
    from rlv_mujoco.optim.landing_problem import CONDITION_REQUIREMENTS, REQUIRED_RESPONSES

    keys = response_keys()
    assert keys[:3] == ("a_max", "t_a_max", "f_max") and "stable" in keys
    assert RESPONSE_KEYS == keys == conditions.RUN_KEYS
    assert LANDING_COLUMNS[:len(keys)] == keys
    assert LANDING_COLUMNS[len(keys):len(keys) + 12] == per_leg_keys(4) == (
        "f_max_0", "f_max_1", "f_max_2", "f_max_3", "s_max_0", "s_max_1", "s_max_2", "s_max_3",
        "eta_0", "eta_1", "eta_2", "eta_3")
    assert fitting.RESPONSES == surrogate_names() == ("a_max", "f_max", "s_max", "c_min")
    assert fitting.UNITS == {"a_max": "m/s^2", "f_max": "N", "s_max": "m", "c_min": "m"}
    assert conditions.RANKINGS == ranked() == {"a_max": True, "f_max": True, "s_max": True,
                                               "c_min": False, "tilt_max_deg": True}
    for names in CONDITION_REQUIREMENTS.values():
        assert all(response(n).sense is not None for n in names)  # each is a requirement
    assert set(REQUIRED_RESPONSES) == {"cond1.a_max", "cond1.s_max", "cond2.c_min", "cond2.s_max",
                                       "cond2.a_max"}


def test_the_cli_table_and_the_recording_summary_show_every_response(reference_cfg):
    from rlv_mujoco.cli import landing_rows
    from rlv_mujoco.landing import simulate
    from rlv_mujoco.record import _summary_markdown

    cfg = load_config(REFERENCE, {"conditions.cond1.duration": 0.05})
    result = simulate(cfg, "cond1", record=False)
    rows = landing_rows(result, cfg)
    labels = [row[0] for row in rows]
    summary = _summary_markdown(result)
    for entry in LANDING_RESPONSES:
        assert f"{entry.label} {entry.name}" in labels
        assert f"- {entry.name} = " in summary
    assert rows[0][1] == f"{result.a_max:.2f}" and "(<= 50)" in rows[0][2]
    assert len([r for r in rows if r[0].startswith("leg ")]) == 4
    assert {r.name for r in KINEMATIC_RESPONSES} == {"valid", "alpha_deg", "margin"}


def test_an_unsettled_landing_does_not_pass_stable(reference_cfg):
    from rlv_mujoco.optim.landing_problem import requirement_checks

    geometry = {"alpha_deg": 15.0, "margin": 0.1, "valid": True}
    landing = {"a_max": 30.0, "s_max": 0.12, "c_min": 0.8, "stable": True}
    by_outcome = {}
    for outcome in ("settled", "unsettled", "tipped"):
        landings = {c: {**landing, "outcome": outcome, "stable": outcome != "tipped"} for c in ("cond1", "cond2")}
        checks = requirement_checks(reference_cfg, geometry, landings)
        by_outcome[outcome] = (checks["cond1.stable"].ok, checks["cond2.stable"].ok, checks["cond1.a_max"].ok)
    # stable, yet still moving when its extension ran out: not shown to stay up
    assert by_outcome == {"settled": (True, True, True), "unsettled": (False, False, True),
                          "tipped": (False, False, True)}
