"""User-facing errors, and the checks of files a command reads or writes.

Everything a user can get wrong (a config field, a geometry, a file) raises a subclass of
:class:`RlvError` with a one-line message naming what is wrong; the CLI prints that line and
exits with status 2. Anything else is a bug and keeps its traceback. Arguments of the Python
API that no input file can produce (a timestep of 0, a negative duration) are programming
errors: ValueError or TypeError, as numpy and scipy raise them.

Output paths are checked before the work that produces them (:func:`output_file`,
:func:`writable_file`, :func:`writable_dir`), so that a long run never ends on "cannot write". Files written by an
earlier step and read back (a DOE store, surrogates, a study's JSON) may have been damaged or
edited: :func:`read_json` and :func:`damaged_file` turn what breaks while reading them into one
line naming the file.
"""

from __future__ import annotations

import contextlib
import json
import tempfile
from pathlib import Path
from typing import Any, Iterator


class RlvError(Exception):
    """An error caused by the user's input, with a one-line message."""


class ConfigError(RlvError):
    """A config file, key or value is wrong."""


class GeometryError(RlvError):
    """The hard points do not make a valid deploy/retract topology."""


class SimulationError(RlvError):
    """A simulation could not be run or went unstable."""


def writable_file(path) -> Path:
    """``path`` as a Path, once it is known that a file can be written there now: its directory
    exists and takes new files, and the path is not a directory; else an RlvError saying why."""
    path = Path(path)
    if path.is_dir():
        raise RlvError(f"cannot write {path}: it is a directory")
    parent = path.parent
    if not parent.exists():
        raise RlvError(f"cannot write {path}: directory {parent} does not exist")
    if not parent.is_dir():
        raise RlvError(f"cannot write {path}: {parent} is not a directory")
    existed = path.exists()
    try:  # the only sure test (permission bits say nothing to root, nor about /proc)
        with open(path, "a"):
            pass
    except OSError as exc:
        raise RlvError(f"cannot write {path}: {exc.strerror or exc}") from None
    if not existed:
        path.unlink(missing_ok=True)
    return path


def output_file(path) -> Path:
    """``path`` ready to be written: the directories above it created if missing (as ``mkdir
    -p``), then checked as :func:`writable_file`; else an RlvError saying why."""
    path = Path(path)
    parent = path.parent
    if not parent.exists():
        try:
            parent.mkdir(parents=True)
        except OSError as exc:
            raise RlvError(f"cannot write {path}: cannot create directory {parent} ({exc.strerror or exc})") from None
    return writable_file(path)


def writable_dir(path) -> Path:
    """``path`` as a Path, once it is known that it is a directory that takes new files, or
    that it can be created; else an RlvError saying why. Creates nothing."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise RlvError(f"cannot write into {path}: it is a file, not a directory")
    existing = path
    while not existing.exists():  # the nearest existing ancestor is where a new file would go
        existing = existing.parent
    if not existing.is_dir():
        raise RlvError(f"cannot create {path}: {existing} is not a directory")
    try:
        tempfile.TemporaryFile(dir=existing).close()
    except OSError as exc:
        raise RlvError(f"cannot write into {existing}: {exc.strerror or exc}") from None
    return path


@contextlib.contextmanager
def damaged_file(path, what: str) -> Iterator[None]:
    """Inside, a missing key, a wrong type or an unreadable value (KeyError, IndexError,
    TypeError, ValueError) of data read from ``path`` becomes one RlvError naming the file:
    "{path}: damaged {what} (...)"."""
    try:
        yield
    except KeyError as exc:
        raise RlvError(f"{path}: damaged {what} (no {exc.args[0]!r})") from None
    except (IndexError, TypeError, ValueError) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise RlvError(f"{path}: damaged {what} ({reason})") from None


def read_json(path, what: str, keys: tuple[str, ...] = ()) -> Any:
    """The JSON document in ``path`` (a ``what``, e.g. "surrogate file"), an object holding
    ``keys`` if any are given; else an RlvError naming the file and what is wrong."""
    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except FileNotFoundError:
        raise RlvError(f"{path}: no such {what}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else " ".join(str(exc).split())
        raise RlvError(f"{path}: not a readable {what} ({reason})") from None
    if keys and not isinstance(document, dict):
        raise RlvError(f"{path}: damaged {what} (expected a JSON object)")
    missing = [key for key in keys if key not in document]
    if missing:
        raise RlvError(f"{path}: damaged {what} (no {missing[0]!r})")
    return document


def whole_number(where: str, value: Any, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int if it is a whole number within [low, high] (either may be None);
    else a one-line ConfigError naming ``where`` (``seed``, ``--samples``...)."""
    import numbers

    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigError(f"{where}: expected a whole number, got {value!r}")
    value = int(value)
    if low is not None and value < low:
        raise ConfigError(f"{where}: must be >= {low}, got {value}")
    if high is not None and value > high:
        raise ConfigError(f"{where}: must be <= {high}, got {value}")
    return value
