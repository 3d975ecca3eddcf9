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
import errno
import json
import numbers
import os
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


#: What Linux takes: a file name (one path component) of at most NAME_MAX bytes, a whole path of
#: fewer than PATH_MAX bytes. Longer ones fail with ENAMETOOLONG in every call that takes them.
NAME_MAX = 255
PATH_MAX = 4096


def shown(path) -> str:
    """A path as a message names it: whole, unless it is too long to read (then its start and
    its end, with the length)."""
    text = str(path)
    if len(text) <= 160:
        return text
    return f"{text[:60]}...{text[-40:]} ({len(os.fsencode(text))} bytes)"


def path_problem(path) -> str | None:
    """Why the system would refuse ``path`` whatever the disk holds (a name over NAME_MAX bytes,
    a path over PATH_MAX), or None."""
    encoded = os.fsencode(os.fspath(path))
    if len(encoded) >= PATH_MAX:
        return f"the path is {len(encoded)} bytes long (at most {PATH_MAX - 1})"
    longest = max(encoded.split(b"/"), key=len)
    if len(longest) > NAME_MAX:
        return f"a name in the path is {len(longest)} bytes long (at most {NAME_MAX})"
    return None


def checked_path(path, what: str = "cannot write") -> Path:
    """``path`` as a Path if its length is one the system takes; else an RlvError
    "{what} PATH: a name in the path is 300 bytes long (at most 255)"."""
    problem = path_problem(path)
    if problem:
        raise RlvError(f"{what} {shown(path)}: {problem}")
    return Path(path)


def os_error_message(exc: OSError) -> str:
    """An OSError as one line: the file it names (shortened if long) and the system's reason."""
    reason = exc.strerror or errno.errorcode.get(exc.errno or 0, "") or str(exc) or type(exc).__name__
    if exc.filename is None:
        return reason
    return f"{shown(os.fsdecode(exc.filename))}: {reason}"


def writable_file(path) -> Path:
    """``path`` as a Path, once it is known that a file can be written there now: its directory
    exists and takes new files, and the path is not a directory; else an RlvError saying why."""
    path = checked_path(path)
    try:
        return _writable_file(path)
    except OSError as exc:  # what a check itself meets (a name too long for this file system)
        raise RlvError(f"cannot write {shown(path)}: {exc.strerror or exc}") from None


def _writable_file(path: Path) -> Path:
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
    path = checked_path(path)
    parent = path.parent
    try:
        missing = not parent.exists()
    except OSError as exc:
        raise RlvError(f"cannot write {shown(path)}: {exc.strerror or exc}") from None
    if missing:
        try:
            parent.mkdir(parents=True)
        except OSError as exc:
            raise RlvError(f"cannot write {path}: cannot create directory {parent} ({exc.strerror or exc})") from None
    return writable_file(path)


def writable_dir(path) -> Path:
    """``path`` as a Path, once it is known that it is a directory that takes new files, or
    that it can be created; else an RlvError saying why. Creates nothing."""
    path = checked_path(path, "cannot write into")
    try:
        return _writable_dir(path)
    except OSError as exc:
        raise RlvError(f"cannot write into {shown(path)}: {exc.strerror or exc}") from None


def _writable_dir(path: Path) -> Path:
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


def write_text_whole(path, text: str) -> Path:
    """Write ``text`` to ``path`` whole or not at all: into a file beside it, renamed over it
    once written, so that a full disk leaves no empty or cut file under the real name (the file
    beside it is removed). An OSError (ENOSPC...) is raised as it came."""
    path = Path(path)
    tmp = path.with_name(path.name[: NAME_MAX - 8] + ".partial")
    try:
        with open(tmp, "w") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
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
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigError(f"{where}: expected a whole number, got {value!r}")
    value = int(value)
    if low is not None and value < low:
        raise ConfigError(f"{where}: must be >= {low}, got {value}")
    if high is not None and value > high:
        raise ConfigError(f"{where}: must be <= {high}, got {value}")
    return value
