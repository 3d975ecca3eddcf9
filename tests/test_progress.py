"""Progress on the terminal (rlv_mujoco.cli.progress): a bar per phase with its count and the rate
of the work done now on a terminal; a start and an end line per phase when piped."""

from __future__ import annotations

import io
import re
import time

import pytest
from rich.console import Console

from rlv_mujoco.cli.progress import phase_progress, single_progress


def _console(terminal: bool) -> tuple[Console, io.StringIO]:
    buffer = io.StringIO()
    return Console(file=buffer, force_terminal=terminal, width=140, color_system=None), buffer


def test_piped_output_gets_a_start_and_an_end_line_per_phase_with_the_rate_of_new_work():
    console, buffer = _console(False)
    with phase_progress(console) as phases:
        doe = phases("DOE: designs landed", "designs")
        doe(4, 10)  # resumed: 4 done before this run
        for done in range(5, 11):
            time.sleep(0.01)
            doe(done, 10)
        co = phases("CO with AMGA", "system evaluations")
        co(0, 300)
        co(300, 300)
        phases("never counted", "landings")  # a phase that did no work prints nothing
    lines = buffer.getvalue().splitlines()
    assert lines[0] == "DOE: designs landed: 10 designs, 4 done before"
    match = re.fullmatch(r"DOE: designs landed: 10 of 10 designs in ([\d.]+) s, ([\d.e+]+) designs/s", lines[1])
    assert match, lines[1]
    elapsed, rate = float(match[1]), float(match[2])
    assert elapsed >= 0.05 and rate == pytest.approx(6 / elapsed, rel=0.01)  # the 6 new designs only
    assert lines[2] == "CO with AMGA: 300 system evaluations"
    assert lines[3].startswith("CO with AMGA: 300 of 300 system evaluations in ")
    assert len(lines) == 4


def test_a_terminal_gets_a_bar_per_phase_with_count_and_unit_rate():
    console, buffer = _console(True)
    with single_progress("Monte Carlo", console, "landings") as update:
        update(0, 20)
        for done in range(1, 21):
            time.sleep(0.005)
            update(done, 20)
    text = buffer.getvalue()
    assert "Monte Carlo" in text and "20/20" in text and "landings/s" in text


def test_a_late_count_of_a_finished_phase_is_ignored():
    console, buffer = _console(False)
    with phase_progress(console) as phases:
        first = phases("first", "landings")
        first(0, 2)
        second = phases("second", "landings")
        first(2, 2)  # arrives after the next phase began
        second(0, 1)
        second(1, 1)
    lines = buffer.getvalue().splitlines()
    assert lines[0] == "first: 2 landings" and lines[1].startswith("first: 0 of 2 landings in ")
    assert lines[2] == "second: 1 landings" and lines[3].startswith("second: 1 of 1 landings in ")
