"""The kinematics discipline against docs/model.md's reference values and a case worked by hand."""

import math

import pytest

from rlv_mujoco.config import with_overrides
from rlv_mujoco.geometry import geometry, pillar_length


def test_reference_values(reference_cfg):
    g = geometry(reference_cfg)
    assert g.valid and g.reason == ""
    assert g.alpha_deg == pytest.approx(8.627, abs=5e-4)
    assert g.l_max == pytest.approx(4.0875, abs=5e-5)
    assert g.l_min == pytest.approx(1.9805, abs=5e-5)
    assert g.sleeve_length == pytest.approx(1.4292, abs=5e-5)
    assert g.retracted_length == pytest.approx(1.7292, abs=5e-5)
    assert g.margin == pytest.approx(0.2513, abs=5e-5)


def test_hand_worked_leg(reference_cfg):
    # B = (1, 0), A = (1.5, 1): BA' = (0.5, 1), so alpha = atan(0.5); C = (4, -3): l = sqrt(18).
    cfg = with_overrides(reference_cfg, {"leg.a": [1.2, 1.0, 0.3], "leg.b": [0.7, 0.0, 0.0], "leg.c": [3.7, -3.0, 0.0]})
    g = geometry(cfg)
    assert g.valid
    assert g.alpha_deg == pytest.approx(math.degrees(math.atan(0.5)))
    assert g.shell_length == pytest.approx(math.sqrt(18))
    assert g.l_max == pytest.approx(math.sqrt(2.5**2 + 4.0**2 + 0.3**2))
    # D = B + l * (0.5, 1)/|.|, in the leg plane; the pillar from A (z = 0.3) to D
    l, gap = math.sqrt(18), math.sqrt(1.25)
    assert g.l_min == pytest.approx(math.sqrt((l - gap) ** 2 + 0.3**2))
    assert g.points["E"] == pytest.approx([0.7, l, 0.0])
    # E is straight up from B: |AE| = |(0.5, l - 1, 0.3)|
    assert g.l_stow == pytest.approx(math.sqrt(0.25 + (l - 1) ** 2 + 0.09))
    sleeve = (g.l_max - 0.30 + 2 * 0.25) / 3
    assert g.sleeve_length == pytest.approx(sleeve)
    assert g.margin == pytest.approx(g.l_min - sleeve - 0.30)
    # the pillar length along the deploy path ends at L_max and is shortest at the dead point
    assert float(pillar_length(cfg, math.radians(g.deploy_angle_deg))) == pytest.approx(g.l_max)
    assert float(pillar_length(cfg, math.radians(g.alpha_deg))) == pytest.approx(g.l_min)


def test_shell_too_short_is_invalid(reference_cfg):
    cfg = with_overrides(reference_cfg, {"leg.a": [1.2, 4.5, 0.0], "leg.c": [1.8, -0.5, 0.0]})
    g = geometry(cfg)
    assert not g.valid and "longer than" in g.reason


def test_shell_not_passing_dead_point_is_invalid(reference_cfg):
    # BA' at atan2(0.3, -0.8) = 159 deg lies beyond BC at 114 deg: turning from E to C the
    # shell never lines up with A and B, so there is no dead point to lock past.
    cfg = with_overrides(reference_cfg, {"leg.a": [1.2, -0.5, 0.0]})
    g = geometry(cfg)
    assert not g.valid and "dead point" in g.reason


def test_the_batch_form_rows_by_hand(reference_cfg):
    """kinematics() of three legs at once: the hand-worked one, a shell too short, a hinge gap
    of zero; each row's values and its violated condition, and geometry() agrees row by row."""
    import numpy as np

    from rlv_mujoco.geometry import kinematics

    a = np.array([[1.2, 1.0, 0.3], [1.2, 4.5, 0.0], [0.9, 0.5, 0.0]])
    b = np.array([[0.7, 0.0, 0.0], [0.9, 0.5, 0.0], [0.9, 0.5, 0.0]])
    c = np.array([[3.7, -3.0, 0.0], [1.8, -0.5, 0.0], [4.05, -1.1, 0.0]])
    k = kinematics(a, b, c, reference_cfg.sleeve)
    assert list(k["valid"]) == [True, False, False]
    assert k["alpha_deg"][0] == pytest.approx(math.degrees(math.atan(0.5)))
    assert k["shell_length"][0] == pytest.approx(math.sqrt(18))
    # row 1: |BC| = hypot(0.9, 1.0) = 1.345 < |A'B| = hypot(0.3, 4.0) = 4.011: the second condition
    assert k["violations"][1, 1] == pytest.approx(math.hypot(0.3, 4.0) - math.hypot(0.9, 1.0))
    assert k["topology"][1] > 0
    assert k["violations"][2, 0] == pytest.approx(1e-9)  # row 2: A' on B, no lever
    for row, needle in ((1, "longer than"), (2, "coincide")):
        cfg = with_overrides(reference_cfg, {"leg.a": a[row].tolist(), "leg.b": b[row].tolist(),
                                             "leg.c": c[row].tolist()})
        single = geometry(cfg)
        assert not single.valid and needle in single.reason
