"""Commands that set a user up: init (the shipped configs and a how-to), configdoc (the config reference)."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Annotated

import typer

from ..configdoc import reference_markdown
from ..errors import write_text_whole
from ..resources import HOWTO_NAME, init_dir
from .app import command, out


@command("init")
def init(
    directory: Annotated[Path, typer.Argument(help="Where to write them (made if missing)")] = Path("."),
    force: Annotated[bool, typer.Option("--force", help="Overwrite files that exist")] = False,
) -> None:
    """Write the shipped configs (reference.toml, pin4.toml) and a short how-to into DIR."""
    written = init_dir(directory, force=force)
    out.print("wrote " + ", ".join(str(path) for path in written), soft_wrap=True)
    cd = "" if directory.resolve() == Path.cwd().resolve() else f"cd {shlex.quote(str(directory))} && "
    out.print(f"next ({HOWTO_NAME} says more): {cd}rlv simulate reference.toml -c cond1", soft_wrap=True)


@command("configdoc", outputs=("output",))
def configdoc(output: Annotated[str, typer.Argument(help="Where to write the config reference (Markdown); '-': stdout",
                                                    show_default=False)]) -> None:
    """Write the config reference (every table and key, unit, default, range) to FILE."""
    text = reference_markdown()
    if output == "-":
        sys.stdout.write(text)
        return
    write_text_whole(Path(output), text)
    out.print(f"wrote {output}")
