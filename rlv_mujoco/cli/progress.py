"""Progress on the terminal (rlv_mujoco.progress): one line per phase of the work, each a bar
with what it is doing, its count, the rate of the work done now (in its own unit: landings/s,
system evaluations/s) and the time left, on a terminal; plain phase lines when the output is
piped or redirected (a start line, and an end line with the count, the time and the rate)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import (
    BarColumn, MofNCompleteColumn, Progress as RichProgress, ProgressColumn, TextColumn, TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Column
from rich.text import Text

from ..progress import Phases, Progress

__all__ = ["phase_progress", "single_progress"]


class _RateColumn(ProgressColumn):
    """Units done in this run per second (a resumed count is not work done now)."""

    def __init__(self):
        super().__init__(table_column=Column(no_wrap=True))

    def render(self, task) -> Text:
        elapsed = task.elapsed or 0.0
        done = task.completed - task.fields.get("resumed", 0)
        if elapsed <= 0.0 or done <= 0:
            return Text("")
        return Text(f"{done / elapsed:.3g} {task.fields.get('unit', '')}/s")


class _Phase:
    """One phase's state: its task on the bar, or its start for the plain end line."""

    def __init__(self, description: str, unit: str):
        self.description, self.unit = description, unit
        self.task = None
        self.started = self.resumed = None
        self.done = self.total = 0


class _Display:
    def __init__(self, console: Console):
        self.console = console
        self.terminal = console.is_terminal
        self.bar = RichProgress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                _RateColumn(), TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                                console=console, transient=False) if self.terminal else None
        self.current: _Phase | None = None

    def phase(self, description: str, unit: str) -> Progress:
        self.finish()
        phase = self.current = _Phase(description, unit)

        def update(done: int, total: int) -> None:
            self.update(phase, done, total)

        return update

    def update(self, phase: _Phase, done: int, total: int) -> None:
        if phase is not self.current:  # a late count of a finished phase
            return
        phase.done, phase.total = int(done), int(total)
        if phase.started is None:  # the first count: the phase starts here, at the resumed count
            phase.started, phase.resumed = time.perf_counter(), int(done)
            if self.terminal:
                self.bar.start()
                phase.task = self.bar.add_task(phase.description, total=total, completed=done,
                                               unit=phase.unit, resumed=int(done))
            else:
                resumed = f", {done} done before" if done else ""
                self.console.print(f"{phase.description}: {total} {phase.unit}{resumed}", highlight=False)
        elif self.terminal:
            self.bar.update(phase.task, completed=done, total=total)

    def finish(self) -> None:
        phase, self.current = self.current, None
        if phase is None or phase.started is None:
            return
        if self.terminal:  # a phase that stops early (a verification's first good candidate) is done
            self.bar.update(phase.task, completed=phase.done, total=phase.done or phase.total)
            self.bar.stop_task(phase.task)
            return
        elapsed = time.perf_counter() - phase.started
        new = phase.done - phase.resumed
        rate = f", {new / elapsed:.3g} {phase.unit}/s" if elapsed > 0 and new > 0 else ""
        self.console.print(f"{phase.description}: {phase.done} of {phase.total} {phase.unit} in {elapsed:.3g} s{rate}",
                           highlight=False)

    def close(self) -> None:
        self.finish()
        if self.bar is not None and self.bar.live.is_started:
            self.bar.stop()


@contextmanager
def phase_progress(console: Console) -> Iterator[Phases]:
    """Phases (rlv_mujoco.progress) drawn on ``console`` for the length of the block."""
    display = _Display(console)
    try:
        yield display.phase
    finally:
        display.close()


@contextmanager
def single_progress(description: str, console: Console, unit: str = "landings") -> Iterator[Progress]:
    """One phase: a ``progress(done, total)`` for a command that does one piece of work."""
    with phase_progress(console) as phases:
        yield phases(description, unit)
