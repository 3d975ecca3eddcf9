"""The ``rlv`` command: a thin typer layer. Parse, call the library, print.

Every user error (an RlvError) ends the command with one line on stderr and exit status 2.
Every output path a command takes is checked before its work (:func:`~rlv_mujoco.cli.app.command`'s
``outputs``), so that a long run never ends on "cannot write". Text is printed as written: the
consoles interpret no rich markup, so a key or a path like ``time [s]`` or ``[/x]`` comes out whole.

    app        the typer app, the consoles, the command decorator, the shared options
    project    init, configdoc
    landing    config, geometry, model, simulate, compare, view
    sweeps     conditions, droptest, doe, sensitivity, fit
    study      optimize, reproduce
    robust     montecarlo, worstcase

The command modules register their commands on ``app`` as they are imported, in this order
(the order of ``rlv --help``).
"""

from . import project, landing, sweeps, study, robust  # noqa: F401  (each registers its commands)
from .app import app, main
from .landing import landing_rows

__all__ = ["app", "main", "landing_rows"]
