"""The configs that ship inside the package, and ``rlv init``, which writes them into a directory.

The configs live once, in ``rlv_mujoco/configs/`` (package data: they are in the wheel and the
sdist); the checkout's top-level ``configs`` is a symbolic link to that directory, so
``rlv reproduce configs/reference.toml`` and the installed package read the same files.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .errors import RlvError, shown, write_text_whole

__all__ = ["INIT_CONFIGS", "HOWTO_NAME", "INIT_HINT", "shipped_configs", "shipped_config_text", "init_dir"]

#: The configs ``rlv init`` writes: the reference vehicle and the 4-point metering pin.
INIT_CONFIGS = ("reference.toml", "pin4.toml")
HOWTO_NAME = "HOWTO.md"
#: What an error says to a user without a config.
INIT_HINT = "`rlv init` writes the reference config, reference.toml, into the current directory"

HOWTO = """\
# rlv-mujoco: the next three commands

`reference.toml` is the reference vehicle of the reproduction (Lei, Zhang, Lin & Nie, Chinese
Journal of Aeronautics 35(3), 2022): its hard points, dampers, requirements and landing
conditions, SI units throughout. `pin4.toml` is the same vehicle with a 4-point metering pin.

    rlv geometry reference.toml                          # the three states, alpha, lengths, margin
    rlv simulate reference.toml -c cond1 --csv cond1.csv  # one landing: peaks, verdict; its time series
    rlv reproduce reference.toml --out runs/reference    # the whole paper, then the robust design

`rlv reproduce` writes `runs/reference/report.md`; add `--quick` for a smoke test of a few
minutes. `rlv config reference.toml` prints every key with its default, `--set damper.p0=3.2e6`
overrides any value, and `rlv COMMAND --help` lists the options of each command.
"""


def _directory():
    return resources.files("rlv_mujoco") / "configs"


def shipped_configs() -> tuple[str, ...]:
    """The names of the configs in the package (``reference.toml``, ...)."""
    return tuple(sorted(entry.name for entry in _directory().iterdir() if entry.name.endswith(".toml")))


def shipped_config_text(name: str) -> str:
    """The text of one shipped config."""
    entry = _directory() / name
    if not entry.is_file():
        raise RlvError(f"{name}: not a shipped config (shipped: {', '.join(shipped_configs())})")
    return entry.read_text(encoding="utf-8")


def init_dir(directory: Path, *, force: bool = False) -> list[Path]:
    """Write :data:`INIT_CONFIGS` and a short how-to into ``directory`` (made if missing).

    Refuses, before writing anything, when a file to write exists (``force`` overwrites) or
    ``directory`` is not a directory. Returns the paths written.
    """
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise RlvError(f"{shown(directory)}: not a directory")
    files = {name: shipped_config_text(name) for name in INIT_CONFIGS}
    files[HOWTO_NAME] = HOWTO
    targets = [directory / name for name in files]
    taken = [path for path in targets if path.exists() or path.is_symlink()]
    if taken and not force:
        raise RlvError(f"{', '.join(shown(p) for p in taken)}: already exist{'s' if len(taken) == 1 else ''}; "
                       "nothing written (--force overwrites)")
    try:
        directory.mkdir(parents=True, exist_ok=True)
        for path, text in zip(targets, files.values()):
            write_text_whole(path, text)
    except OSError as exc:
        raise RlvError(f"{shown(directory)}: cannot write ({exc.strerror or exc})") from None
    return targets
