"""Progress, as the library reports it: a ``progress(done, total)`` callback per piece of work,
and a *phases* factory, ``phases(description, unit) -> progress``, for work made of several
pieces (a study: the DOE, the fit's validation, each CO, each verification, each robust round's
Monte Carlo and search, the acceptance). The library only calls them; the CLI draws them
(rlv_mujoco.cli.progress: a bar with count, rate and ETA on a terminal, plain lines when piped).
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["Progress", "Phases", "no_progress", "no_phases"]

#: ``progress(done, total)``: ``done`` of ``total`` units of one piece of work are done.
Progress = Callable[[int, int], None]
#: ``phases(description, unit)``: the progress of the next piece of work, described in words
#: ("CO with AMGA", "system evaluations").
Phases = Callable[[str, str], Progress]


def no_progress(done: int, total: int) -> None:
    """A progress that shows nothing."""


def no_phases(description: str, unit: str) -> Progress:
    """Phases that show nothing."""
    return no_progress
