"""One unit convention: tables show the response registry's display unit in every command."""

from pathlib import Path

from typer.testing import CliRunner

from rlv_mujoco import display
from rlv_mujoco.cli import app
from rlv_mujoco.responses import LANDING_RESPONSES

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = str(ROOT / "configs" / "reference.toml")


def test_values_are_shown_in_the_registry_display_unit():
    assert display.quantity("cond2.s_max", 0.16) == "160 mm"
    assert display.quantity("stroke_0", 0.0869) == "86.9 mm"  # a droptest channel: a stroke
    assert display.quantity("f_max", 136173.5) == "136.2 kN"
    assert display.quantity("force_2", 49950.0) == "49.95 kN"
    assert display.quantity("c_min", 0.90632) == "0.9063 m"
    assert display.quantity("energy_error", 0.0008, digits=3) == "0.08 %"
    assert display.quantity("L_max", 4.0875, "m") == "4.088 m"  # not a landing response: SI as given
    assert display.quantity("cond1.stable", True) == "yes" and display.number("a_max", None) == "-"


def _rows(output: str) -> dict[str, str]:
    """The first cell of each table row -> the whole row."""
    rows = {}
    for line in output.splitlines():
        cells = [c.strip() for c in line.strip("│┃ ").split("│")]
        if len(cells) > 1 and cells[0]:
            rows[cells[0]] = line
    return rows


def test_simulate_and_compare_show_the_same_units():
    from rlv_mujoco.cli import landing_rows
    from rlv_mujoco.config import load_config
    from rlv_mujoco.landing import simulate

    cfg = load_config(REFERENCE)
    simulate_units = {label.rsplit(" ", 1)[-1]: unit for label, _, unit in landing_rows(simulate(cfg, "cond1"), cfg)}
    both = CliRunner().invoke(app, ["compare", REFERENCE, "-c", "cond1"])
    assert both.exit_code == 0, both.output
    compare_rows = _rows(both.output)
    compared = [entry for entry in LANDING_RESPONSES if entry.name in compare_rows]
    assert {"a_max", "f_max", "s_max", "c_min"} <= {entry.name for entry in compared}
    for entry in compared:
        assert simulate_units[entry.name].split(" ")[0] == entry.display_unit, simulate_units[entry.name]
        assert compare_rows[entry.name].rstrip(" │").endswith(" " + entry.display_unit), compare_rows[entry.name]
