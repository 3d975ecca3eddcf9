"""The README a newcomer reads: short, every path it names exists, every command in it parses, and
every number it measured comes from docs/results.md (generated from the studies' JSON) or
BENCHMARKS.md (the speeds)."""

import re
import shlex
from pathlib import Path

from typer.testing import CliRunner

from rlv_mujoco.cli import app

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_the_readme_is_short():
    assert len(README) <= 10_000, f"README.md is {len(README)} characters (at most 10,000)"


def test_every_path_it_names_exists():
    linked = re.findall(r"\]\(([^)#]+)\)", README)
    named = re.findall(r"(?<![\w/.-])((?:docs|configs|designs)/[\w/.-]*\w|LICENSE|CITATION\.cff|BENCHMARKS\.md)",
                       README)
    missing = [p for p in {*linked, *named} if not (ROOT / p).exists()]
    assert not missing, f"README.md names paths that are not in the repository: {missing}"


def _commands() -> list[list[str]]:
    """Every `rlv ...` in the README's indented code blocks, split from shell chains and comments."""
    out = []
    for line in README.splitlines():
        if not line.startswith("    "):
            continue
        for part in line.split("#")[0].split("&&"):
            words = shlex.split(part)
            if words and words[0] == "rlv":
                out.append(words[1:])
    return out


def test_every_command_in_it_parses():
    commands = _commands()
    assert len(commands) >= 4  # reproduce, geometry, simulate, view
    runner = CliRunner()
    for args in commands:
        # --help after the arguments: click checks every option name before it answers
        done = runner.invoke(app, [*args, "--help"])
        assert done.exit_code == 0, f"rlv {' '.join(args)}: {done.output}"


# A measured number: a number in the prose (outside code blocks, `code` and link targets) written
# with a decimal point, or followed by a percent sign or a unit: "-46.86 %", "0.27 %", "3.5 m/s",
# "126.2". Plain integers ("4000 fresh landings", "2000 designs", "35(3), 2022") are counts,
# sizes and references, not measurements. It is found when docs/results.md or BENCHMARKS.md
# writes the same number (its digits as written, the sign aside: "-25.95 %" in a table is
# "25.95 % lower" in a sentence) with the same unit.
UNITS = r"%|mm|m/s²|m/s\^2|m/s|m|kN|N|ms|s|min|h|deg|kg|MB|GB"
NUMBER = re.compile(rf"(?<![\w.])[-+−]?(\d[\d,]*(?:\.\d+)?)(?:\s?({UNITS})(?![\w/]))?")


def _prose(text: str) -> str:
    lines = [line for line in text.splitlines() if not line.startswith("    ")]
    prose = "\n".join(lines)
    prose = re.sub(r"`[^`]*`", " ", prose)
    prose = re.sub(r"\]\([^)]*\)", "]", prose)
    return re.sub(r"\b\d{4}-\d{2}-\d{2}\b", " ", prose)  # dates


def measured_numbers(text: str) -> set[tuple[str, str]]:
    """(number as written without its sign, unit) of every measured number in ``text``."""
    found = set()
    for match in NUMBER.finditer(_prose(text)):
        number, unit = match.group(1), match.group(2) or ""
        if "." in number or unit:
            found.add((number, unit))
    return found


def test_measured_numbers_are_recognised():
    assert measured_numbers("a_max -46.86 % at 3.5 m/s, 4000 landings in 2022, `--set p0=3.2e6`") == {
        ("46.86", "%"), ("3.5", "m/s")}
    assert measured_numbers("    rlv simulate x --set damper.p0=3.2e6\non 2026-12-21: 126.2 mm") == {("126.2", "mm")}


def test_every_measured_number_comes_from_results_or_benchmarks():
    sources = (ROOT / "docs" / "results.md").read_text() + "\n" + (ROOT / "BENCHMARKS.md").read_text()
    known = measured_numbers(sources)
    measured = measured_numbers(README)
    assert measured, "the README quotes no result at all: the headline table is missing"
    missing = sorted(measured - known)
    assert not missing, f"README.md quotes numbers found neither in docs/results.md nor BENCHMARKS.md: {missing}"
