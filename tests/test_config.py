"""Config loading, overrides and the one-line errors that name the field."""

import pytest

from rlv_mujoco.config import apply_design, design_vector, load_config, parse_overrides
from rlv_mujoco.errors import ConfigError


def test_reference_loads(reference_cfg, reference_path):
    assert reference_cfg.damper.p0 == 3.5e6
    assert reference_cfg.leg.c == (4.05, -1.10, 0.0)
    assert set(reference_cfg.conditions) == {"cond1", "cond2", "droptest"}
    assert reference_cfg.conditions["droptest"].is_drop
    assert load_config(reference_path).digest() == reference_cfg.digest()


def test_overrides_parse_toml_values(reference_path):
    cfg = load_config(
        reference_path,
        parse_overrides(["damper.p0=3.2e6", "leg.c=[4.1,-1.2,0]", "conditions.cond1.v_vertical=3.0"]),
    )
    assert cfg.damper.p0 == 3.2e6
    assert cfg.leg.c == (4.1, -1.2, 0.0)
    assert cfg.conditions["cond1"].v_vertical == 3.0


@pytest.mark.parametrize(
    "override, field",
    [
        ("damper.p0=9e4", "damper.p0"),
        ("damper.foo=1", "damper.foo"),
        ("vehicle.mass=0", "vehicle.mass"),
        ("vehicle.radius=-1", "vehicle.radius"),
        ("damper.air_area=0", "damper.air_area"),
        ("damper.v0=1e-3", "damper.v0"),
        ("contact.stiffness=0", "contact.stiffness"),
        ("contact.v_static=0.2", "contact.v_static"),
        ("contact.mu_dynamic=0.7", "contact.mu_dynamic"),
        ("leg.c=[4.1,-1.2]", "leg.c"),
        ("leg.pad_radius=0", "leg.pad_radius"),
        ("vehicle.legs=2", "vehicle.legs"),
        ("conditions.cond1.v_vertical=\"fast\"", "conditions.cond1.v_vertical"),
        ("conditions.cond1.duration=0", "conditions.cond1.duration"),
        ("conditions.cond2.slope_deg=60", "conditions.cond2.slope_deg"),
        ("design_space.a_x=[1.3,1.2]", "design_space.a_x"),
        ("design_space.zz=[0,1]", "design_space.zz"),
        ("bogus.key=1", "bogus"),
    ],
)
def test_bad_values_name_the_field(reference_path, override, field):
    with pytest.raises(ConfigError) as err:
        load_config(reference_path, parse_overrides([override]))
    message = str(err.value)
    assert message.startswith(field) and "\n" not in message


def test_missing_key_and_file(tmp_path, reference_path):
    text = reference_path.read_text().replace("mass = 6000.0", "")
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"^vehicle\.mass: missing"):
        load_config(path)
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "nope.toml")
    path.write_text("[vehicle\nradius = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(path)


def test_design_variables_round_trip(reference_cfg):
    values = design_vector(reference_cfg)
    assert values == {"a_x": 1.12, "a_y": 1.75, "b_y": 0.3, "c_x": 4.05, "c_y": -1.1, "p0": 3.5e6, "orifice_comp": 7.2e-5}
    cfg = apply_design(reference_cfg, {"a_x": 1.1, "c_y": -1.2, "p0": 3.0e6})
    assert cfg.leg.a == (1.1, 1.75, 0.0) and cfg.leg.c == (4.05, -1.2, 0.0) and cfg.damper.p0 == 3.0e6
    with pytest.raises(ConfigError, match="damper.p0"):
        apply_design(reference_cfg, {"p0": 5e4})
