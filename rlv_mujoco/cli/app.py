"""The ``rlv`` application and what every command shares: the typer app, the consoles, the
:func:`command` decorator, the common options and the helpers of the command modules.

Every user error (an RlvError) ends the command with one line on stderr and exit status 2.
Every output path a command takes is checked before its work (:func:`command`'s ``outputs``),
so that a long run never ends on "cannot write". Text is printed as written: the consoles
interpret no rich markup, so a key or a path like ``time [s]`` or ``[/x]`` comes out whole.
"""

from __future__ import annotations

import errno
import functools
import json
import os
import signal
import sys
import threading
from pathlib import Path
from typing import Annotated, Callable, Optional

import typer
from rich.console import Console
from rich.table import Table
from rich.text import Text

from .._version import __version__
from ..config import load_config, parse_overrides
from ..errors import ConfigError, RlvError, os_error_message, output_file, shown, whole_number, writable_dir, write_text_whole
from ..numeric import jsonable
from ..compiled_laws import load_compiled_laws
from ..execution import Executor, import_dask
from ..parallel import check_workers, default_workers
from ..resources import INIT_HINT
from .progress import phase_progress, single_progress

app = typer.Typer(
    help="Landing-leg design for reusable launch vehicles: MuJoCo landings, DOE, surrogates, "
    "collaborative optimisation.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode=None,  # help texts name TOML tables like [design_space]: print them as written
)
out = Console(markup=False)
err = Console(stderr=True, markup=False)


def _version(value: bool) -> None:
    if value:
        print(f"rlv-mujoco {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: Annotated[bool, typer.Option("--version", help="Print the version and exit",
                                                 callback=_version, is_eager=True)] = False) -> None:
    """Landing-leg design for reusable launch vehicles: MuJoCo landings, DOE, surrogates,
    collaborative optimisation."""

ConfigArg = Annotated[Path, typer.Argument(help="TOML config (e.g. reference.toml, written by rlv init)", show_default=False)]
SetOpt = Annotated[
    Optional[list[str]],
    typer.Option("--set", help="Override a config value: --set damper.p0=3.2e6 (repeatable)", show_default=False),
]
JsonOpt = Annotated[
    Optional[str], typer.Option("--json", help="Also write the result as one JSON object to FILE ('-': stdout)")
]


def _fail(message: str) -> None:
    line = " ".join(str(message).split()) or "failed"  # one line, whatever the exception said
    err.print(Text.assemble(("error:", "bold red"), " ", line), highlight=False, soft_wrap=True)
    raise typer.Exit(2)


def _stdout_descriptor() -> int | None:
    try:
        return sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # None (closed at start), or not a real file
        return None


def _check_stdout() -> None:
    """Refuse to start with standard output closed (``rlv config CONFIG >&-``): what a command
    prints would be lost, and a file the command opens could take descriptor 1 and receive it."""
    if sys.stdout is None or sys.stdout.closed:
        raise RlvError("standard output is closed: the command would print into nothing "
                       "(redirect it to a file, or to /dev/null)")


def _flush_stdout() -> None:
    if sys.stdout is not None and not sys.stdout.closed:
        sys.stdout.flush()


def _os_error(exc: OSError) -> str:
    """An OSError as one line. One without a file name, while writing, was writing standard
    output: say so, and point standard output at /dev/null so that Python's own flush at exit
    does not fail again with a traceback."""
    if exc.filename is None and exc.errno in (errno.ENOSPC, errno.EPIPE, errno.EIO, errno.EBADF, errno.EFBIG,
                                               errno.EDQUOT):
        fd = _stdout_descriptor()
        if fd is not None:
            try:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, fd)
                os.close(devnull)
            except OSError:
                pass
        return f"cannot write to standard output ({exc.strerror or exc})"
    return os_error_message(exc)


def _check_outputs(kw: dict, files: tuple[str, ...], dirs: tuple[str, ...]) -> None:
    """Every output path given to a command, checked before its work (``--json -`` is stdout).
    The missing directories of an output file are made now, a DIR when it is written."""
    for name in ("json_", *files):
        target = kw.get(name)
        if target is not None and str(target) != "-":
            output_file(target)
    for name in dirs:
        if kw.get(name) is not None:
            writable_dir(kw[name])


def command(name: str | None = None, *, outputs: tuple[str, ...] = (), output_dirs: tuple[str, ...] = (),
            **kwargs) -> Callable:
    """Register a command whose RlvErrors become one line and exit status 2. ``outputs`` and
    ``output_dirs`` name its parameters that are files or directories it writes (``json_`` is
    always one): they are checked before the command runs."""

    def decorate(func):
        @functools.wraps(func)
        def wrapper(*args, **kw):
            try:
                _check_stdout()
                _check_outputs(kw, outputs, output_dirs)
                value = func(*args, **kw)
                _flush_stdout()  # a full disk or a closed pipe is found now, not at exit
                return value
            except RlvError as exc:
                _fail(str(exc))
            except OSError as exc:  # what no check foresaw: a disk full while writing, a pipe closed
                _fail(_os_error(exc))
            except KeyboardInterrupt:
                if threading.current_thread() is threading.main_thread():
                    signal.signal(signal.SIGINT, signal.SIG_IGN)  # more Ctrl-C would cut the exit short
                err.print("interrupted")
                raise typer.Exit(130)

        return app.command(name, **kwargs)(wrapper)

    return decorate


def load_cfg(config: Path, overrides: list[str] | None):
    try:
        return load_config(config, parse_overrides(overrides))
    except ConfigError as exc:
        if not os.path.exists(config):  # a newcomer without a config: say how to get one
            raise ConfigError(f"{exc} ({INIT_HINT})") from None
        raise


def write_json_output(target: str | None, payload: dict) -> None:
    if target is None:
        return
    text = json.dumps(jsonable(payload), indent=2)
    if target == "-":
        sys.stdout.write(text + "\n")
        return
    path = Path(target)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_whole(path, text + "\n")
    except OSError as exc:
        raise RlvError(f"--json {shown(target)}: cannot write ({exc.strerror or exc})") from None


def console_for(json_target: str | None) -> Console:
    """Tables go to stdout, or to stderr when stdout carries the JSON."""
    return err if json_target == "-" else out


def quantity_table(title: str, rows: list[tuple[str, str, str]]) -> Table:
    table = Table(title=title, title_justify="left", show_header=True, header_style="bold")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("unit")
    for row in rows:
        table.add_row(*row)
    return table


# --- shared by the commands that land many designs ---------------------------------------------


def progress_bar(description: str, console: Console, unit: str = "landings"):
    """One piece of work's progress (cli.progress): a bar on a terminal, plain lines when piped."""
    return single_progress(description, console, unit)


def phases_bar(console: Console):
    """The phases of a long job (a study), each its own bar or pair of plain lines."""
    return phase_progress(console)


WorkersOpt = Annotated[Optional[int], typer.Option("--workers", "-j", help="Worker processes (default: one per CPU)")]


SchedulerOpt = Annotated[Optional[str], typer.Option(
    "--scheduler", help="Run the landings on Dask: a scheduler address (tcp://host:8786), or 'local' for a "
                        "LocalCluster of --workers processes (needs the dask extra)")]


def workers_of(workers: int | None) -> int:
    return default_workers() if workers is None else check_workers(workers, "--workers")


def executor_of(workers: int | None, scheduler: str | None) -> Executor:
    """Where a command's landings run: ``--workers`` local processes, or Dask (``--scheduler``).
    Checked now, before any work: a bad count, a missing Dask extra, an address that does not
    answer or has no worker are one line (a LocalCluster starts when first needed)."""
    if scheduler is not None:
        if not scheduler.strip():
            raise RlvError(f"--scheduler: expected 'local' or an address like tcp://host:8786, got {scheduler!r}")
        import_dask()
    executor = Executor(workers_of(workers), scheduler, load_compiled_laws)
    if scheduler is not None and scheduler.strip() != "local":
        try:
            executor.client()
        except RlvError as exc:
            raise RlvError(f"--{exc}") from None
    return executor


def check_seed(seed: int | None) -> int | None:
    return None if seed is None else whole_number("--seed", seed, 0)

def main() -> None:  # pragma: no cover - console entry point
    app()
