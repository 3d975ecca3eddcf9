"""The config reference: docs/config.md is generated from the field declarations, the checks use
the same ranges, and `rlv config` prints TOML that loads back to the same config."""

import dataclasses
import json
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from rlv_mujoco.cli import app
from rlv_mujoco.config import SECTIONS, TABLES, Condition, Ground, Range, config_from_dict, load_config, parse_overrides
from rlv_mujoco.configdoc import REGENERATE, reference_markdown
from rlv_mujoco.errors import ConfigError
from rlv_mujoco.tomlwriter import toml_inline, toml_value

runner = CliRunner()
REFERENCE_PAGE = Path(__file__).resolve().parents[1] / "docs" / "config.md"


def test_reference_page_is_current():
    committed = REFERENCE_PAGE.read_text() if REFERENCE_PAGE.is_file() else ""
    assert committed == reference_markdown(), f"docs/config.md is stale: run `{REGENERATE}` and commit it"


def test_configdoc_writes_where_it_is_told(tmp_path):
    target = tmp_path / "sub" / "config.md"
    done = runner.invoke(app, ["configdoc", str(target)])
    assert done.exit_code == 0, done.output
    assert target.read_text() == reference_markdown()
    printed = runner.invoke(app, ["configdoc", "-"])
    assert printed.exit_code == 0 and printed.stdout == reference_markdown()
    missing = runner.invoke(app, ["configdoc"])  # no default target: never into the installed package
    assert missing.exit_code == 2


def test_every_table_and_key_is_declared_and_documented():
    tops = [table.top for table in TABLES]
    assert set(SECTIONS) <= set(tops) and {"conditions", "condition_space", "design_space", "ground"} <= set(tops)
    page = reference_markdown()
    for table in TABLES:
        assert f"## [{table.name}]" in page and table.doc
        for key in table.key_docs():
            assert key.doc and key.value, f"{table.name}.{key.name}: undocumented"
            assert f"| `{key.name}` |" in page
    for cls in list(SECTIONS.values()) + [Condition, Ground]:
        for f in dataclasses.fields(cls):
            assert f.metadata["doc"], f"{cls.__name__}.{f.name}: no doc"


def test_range_text():
    assert str(Range.parse("(0, 1]")) == "(0, 1]" and Range.parse("(0, 1]").describe() == "must be in (0, 1]"
    assert str(Range.parse("(0, inf)")) == "> 0" and str(Range.parse("[-inf, 2]")) == "<= 2"
    assert 0.5 not in Range.parse("[0, 0.5)") and 0.0 in Range.parse("[0, 0.5)") and -1e-300 not in Range.parse("[0, 0.5)")
    for bad in ("0, 1", "(1, 0]", "[a, b]", "(0; 1)"):
        with pytest.raises(ValueError):
            Range.parse(bad)


def _numeric_fields():
    """(override key, field, example list) of every number field of the dataclass tables."""
    out = []
    for section, cls in SECTIONS.items():
        out += [(f"{section}.{f.name}", f) for f in dataclasses.fields(cls)]
    out += [(f"conditions.cond1.{f.name}", f) for f in dataclasses.fields(Condition) if f.name != "pad_heights"]
    out.append(("conditions.droptest.pad_heights", next(f for f in dataclasses.fields(Condition) if f.name == "pad_heights")))
    out += [(f"ground.{f.name}", f) for f in dataclasses.fields(Ground) if f.name not in ("kind", "file")]
    # a list of [stroke, area] points (damper.orifice_profile) has its own test below
    return [(key, f) for key, f in out if str(f.type) not in ("str", "str | None") and "tuple[tuple" not in str(f.type)]


def _outside(f):
    """Values just outside each finite end of the field's range (the end itself if it is open)."""
    allowed = f.metadata["range"]
    values = []
    if math.isfinite(allowed.low):
        values.append(allowed.low if not allowed.low_closed else math.nextafter(allowed.low, -math.inf))
    if math.isfinite(allowed.high):
        values.append(allowed.high if not allowed.high_closed else math.nextafter(allowed.high, math.inf))
    if str(f.type) == "int":
        values = [math.floor(v) if v < allowed.low else math.ceil(v) for v in values]
        values = [v - 1 if v == allowed.low and not allowed.low_closed else v for v in values]
    return values


@pytest.mark.parametrize("key, f", _numeric_fields(), ids=lambda v: v if isinstance(v, str) else "")
def test_every_declared_range_is_enforced(reference_cfg, key, f):
    """Docs and checks cannot disagree: a value just past an end of the range the page shows is
    refused with one line naming the field and that range."""
    assert _outside(f), f"{key}: no finite bound (be generous, but refuse the absurd)"
    for value in _outside(f):
        raw = json.loads(json.dumps(dict(reference_cfg.raw)))
        if key.startswith("ground."):
            raw["ground"] = {"kind": "hfield", "size": [6.0, 6.0]}
        section, *path = key.split(".")
        node = raw[section]
        for part in path[:-1]:
            node = node[part]
        name = path[-1]
        if "numbers" in str(f.type) or str(f.type).startswith("tuple"):
            current = list(node.get(name) or dataclasses.asdict(Ground())["size"])
            current[0] = value
            value, where = current, f"{key}[0]"
        else:
            where = key
        node[name] = value
        with pytest.raises(ConfigError) as err:
            config_from_dict(raw)
        message = str(err.value)
        assert message.startswith(where + ":") and "\n" not in message, message
        if key != "vehicle.legs":  # four legs only, for now: its own message
            assert str(f.metadata["range"]) in message


def test_reference_values_sit_inside_their_ranges(reference_cfg):
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            values = getattr(getattr(reference_cfg, section), f.name)
            if values is None:  # an optional field the reference leaves out
                continue
            for value in values if isinstance(values, tuple) else (values,):
                assert value in f.metadata["range"], f"{section}.{f.name}"


def test_orifice_profile_area_range_is_enforced(reference_cfg):
    """The range the page shows for the pin's areas is the one checked, at both ends."""
    f = next(f for f in dataclasses.fields(SECTIONS["damper"]) if f.name == "orifice_profile")
    assert "areas each (0, 1]" in reference_markdown()
    for value in _outside(f):
        raw = json.loads(json.dumps(dict(reference_cfg.raw)))
        raw["damper"]["orifice_profile"] = [[0.0, 1e-4], [0.1, value]]
        with pytest.raises(ConfigError, match=r"^damper\.orifice_profile\[1\]\[1\]: must be in \(0, 1\] m\^2"):
            config_from_dict(raw)


@pytest.mark.parametrize("override, field, shown", [
    ("contact.stiffness=1e-3", "contact.stiffness", "[1000, 1e13]"),
    ("conditions.cond1.v_horizontal=1e6", "conditions.cond1.v_horizontal", "[0, 50]"),
    ("damper.gamma=1.0", "damper.gamma", "(1, 2]"),
    ("leg.c=[4.05,1e6,0]", "leg.c[1]", "[-100, 100]"),
    ("condition_space={v_vertical=[2.0,80.0]}", "condition_space.v_vertical[1]", "[0, 50]"),
    ("ground={kind=\"hfield\",amplitude=50.0}", "ground.amplitude", "[0, 10]"),
])
def test_absurd_values_are_refused_on_the_command_line(reference_path, override, field, shown):
    with pytest.raises(ConfigError, match="^" + field.replace(".", r"\.").replace("[", r"\[").replace("]", r"\]")):
        load_config(reference_path, parse_overrides([override]))
    result = runner.invoke(app, ["simulate", str(reference_path), "-c", "cond1", "--set", override])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and shown in lines[0] and "Traceback" not in result.output


# --- rlv config ------------------------------------------------------------------------------


@pytest.mark.parametrize("overrides", [
    [],
    ["damper.p0=3.2e6", "leg.c=[4.1,-1.2,0]", "conditions.cond1.v_vertical=3.0"],
    ["conditions.gusty.v_vertical=2.5", "conditions.gusty.v_horizontal=0.7", "conditions.gusty.duration=0.5",
     "conditions.gusty.description=\"a new one\"", "contact.mu_static=0.6000000000000001",
     "design_space.orifice_ext=[1e-5,5e-5]"],
    ["ground={kind=\"hfield\",size=[6.0,6.0],amplitude=0.05,wavelength=1.5,seed=3}",
     "condition_space={v_vertical=[2.0,3.5],friction_scale=[0.5,1.5]}"],
])
def test_rlv_config_round_trips(reference_path, tmp_path, overrides):
    args = ["config", str(reference_path)] + [a for o in overrides for a in ("--set", o)]
    result = runner.invoke(app, args + ["--json", str(tmp_path / "c.json")])
    assert result.exit_code == 0, result.output
    (tmp_path / "printed.toml").write_text(result.stdout)
    expected = load_config(reference_path, parse_overrides(overrides))
    printed = load_config(tmp_path / "printed.toml")
    assert printed.digest() == expected.digest()
    assert printed.damper == expected.damper and printed.conditions == expected.conditions
    assert printed.ground == expected.ground and printed.condition_space == expected.condition_space
    document = json.loads((tmp_path / "c.json").read_text())
    assert document["digest"] == expected.digest() == config_from_dict(document["config"]).digest()
    for dotted, value in document["defaults"].items():  # the defaults it shows are the ones the run used
        assert _resolved(printed, dotted) == value, dotted


def _resolved(cfg, dotted):
    """The value a loaded config holds for a dotted key (lists for tuples)."""
    section, *rest = dotted.split(".")
    if section == "conditions":
        value = getattr(cfg.conditions[rest[0]], rest[1])
    elif section == "condition_space" and rest[0] != "duration":
        value = cfg.condition_space.bounds[rest[0]]
    else:
        value = getattr(getattr(cfg, section), rest[0])
    return list(value) if isinstance(value, tuple) else value


def test_rlv_config_shows_defaults_and_units(reference_path):
    result = runner.invoke(app, ["config", str(reference_path), "--set", "conditions.cond1.friction_scale=0.5"])
    text = result.stdout
    assert "p0 = 3.5e6" in text and "# Pa" in text
    assert "# friction_scale = 1.0  (default)" in text  # cond2 leaves it out
    assert "friction_scale = 0.5" in text
    assert '# kind = "plane"  (default)' in text
    drop = text.split("[conditions.droptest]")[1].split("\n\n")[0]
    assert "v_vertical" not in drop  # a drop condition takes no touchdown keys
    to_stdout = runner.invoke(app, ["config", str(reference_path), "--json", "-"])
    assert json.loads(to_stdout.stdout)["config"]["damper"]["p0"] == 3.5e6 and "[damper]" in to_stdout.stderr
    bad = runner.invoke(app, ["config", str(reference_path), "--set", "contact.stiffness=1e-3"])
    assert bad.exit_code == 2 and "contact.stiffness" in bad.output


# --- the TOML writer -------------------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(value=st.floats(allow_nan=False, allow_infinity=False))
def test_floats_read_back_exactly(value):
    text = toml_value("x", value)
    parsed = tomllib.loads(f"x = {text}")["x"]
    assert isinstance(parsed, float) and parsed == value and math.copysign(1, parsed) == math.copysign(1, value)


def test_inline_tables_and_lists():
    text = toml_inline("d", {"v": {"dist": "normal", "mean": 2.75, "n": 3, "ok": True, "xs": [1.0, 2]}})
    assert tomllib.loads(f"d = {text}")["d"] == {"v": {"dist": "normal", "mean": 2.75, "n": 3, "ok": True, "xs": [1.0, 2]}}
    assert toml_value("x", 3.0) == "3.0" and toml_value("x", 2e8) == "2e8" and toml_value("x", 7.2e-5) == "7.2e-5"


# --- the documents point inside the repository -----------------------------------------------


def test_every_markdown_reference_resolves_inside_the_repository():
    """README, docs, code, scripts and tests name only documents that are in the repository:
    no path out of it, every docs/NAME.md exists, and no bare name of a design document that
    is not beside the file naming it."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    files = [root / "README.md", root / "BENCHMARKS.md", *root.glob("docs/**/*.md"), *root.glob("configs/*.toml")]
    for folder in ("rlv_mujoco", "scripts", "benchmarks", "tests", "examples"):
        files += [p for p in (root / folder).rglob("*") if p.suffix in (".py", ".c") and p != Path(__file__).resolve()]
    wrong = []
    for path in files:
        text = path.read_text(errors="replace")
        where = path.relative_to(root)
        wrong += [f"{where}: {m}" for m in re.findall(r"\.\./shared\S*|shared/spec\S*", text)]
        wrong += [f"{where}: {m}" for m in re.findall(r"\bdocs/[\w/.-]*\w\.md", text) if not (root / m).is_file()]
        bare = re.findall(r"(?<![\w/.-])((?:model|method|config|pipeline|robust|interface|style|notes)\.md)\b", text)
        wrong += [f"{where}: {m}" for m in bare if not (path.parent / m).is_file()]
    assert not wrong, "documents that are not in the repository: " + "; ".join(wrong)
