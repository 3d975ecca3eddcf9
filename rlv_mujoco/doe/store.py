"""The sample store: one SQLite file per run directory (``DIR/doe.sqlite`` for a DOE), safe to
interrupt.

:class:`SampleStore` holds a numbered list of input points and the results of evaluating each;
:class:`DoeStore` is it for a DOE (the points are designs). The Monte Carlo of
:mod:`rlv_mujoco.robust` uses the same store with touchdown conditions as its points, in its own
file and with its own resume keys.

Tables:

- ``meta`` (key, value as JSON): for a DOE, config digest, plan seed, number of samples, design
  variable names and bounds, conditions, evaluator, and the plan's spacing. A DIR is only resumed
  with the same settings.
- ``samples`` (sample, one column per input variable): the plan, written once (a run that can
  grow, like a Monte Carlo, appends rows with :meth:`SampleStore.add_samples`).
- ``results``: one row per (sample, condition), UNIQUE, with the design values, status
  (``ok``/``failed``), error message, wall time and every response (a column per key; columns
  for new keys are added as they first appear).

The database is in WAL mode and each sample's rows are committed in one transaction as they
arrive, so a killed run loses at most the samples in flight and never leaves half a sample.
Only the driver process writes.

A store damaged or edited by hand (a table dropped, a meta value that is not JSON or lacks a
key, text where a number belongs, plan rows deleted) is refused with one line naming the file
and the damage, when it is read.

Each result row carries ``row_digest``, a digest of its values written with it (:func:`row_digest`).
A row edited by hand afterwards (an a_max set to 1e6) no longer matches it. A run that resumes
(:meth:`SampleStore.forget_untrusted`) deletes such rows, and rows without a digest (a store
written before digests were kept, a row added by hand), and computes them again; a reader
(:meth:`SampleStore.results`) refuses them in one line naming the sample, so that no number
from an edited row reaches a fit, a sensitivity or a verdict.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import math
import sqlite3
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Sequence

import numpy as np

from ..errors import RlvError
from .. import responses
from .evaluate import GEOMETRY_COLUMNS, landing_columns, response_columns as doe_response_columns

DATABASE_NAME = "doe.sqlite"
CSV_NAME = "doe.csv"
STATUSES = ("ok", "failed")
# Settings that must match for a DIR to be resumed (meta keys), with how a mismatch is named.
RESUME_KEYS = {
    "config_digest": "config",
    "seed": "plan seed",
    "n_samples": "number of samples",
    "names": "design variables",
    "bounds": "design bounds",
    "conditions": "conditions",
    "evaluator": "evaluator",
}
DIGEST_COLUMN = "row_digest"
_FIXED_COLUMNS = ("sample", "condition", "status", "error", "wall_time", DIGEST_COLUMN)


def _numeric_columns() -> frozenset[str]:
    """Result columns that hold numbers (or NULL), besides the design variables; responses of the
    registry that are words (outcome) do not."""
    words = {r.name for r in responses.LANDING_RESPONSES if r.text}
    return frozenset(("sample", "wall_time") + tuple(c for c in landing_columns() if c not in words)
                     + tuple(c for c in GEOMETRY_COLUMNS if c != "geometry_reason"))


# Meta values the store itself reads, and their JSON types.
_META_TYPES = {"names": list, "conditions": list, "n_samples": int, "seed": int, "bounds": list}


def _quote(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


def _scalar(value: Any) -> Any:
    """A value SQLite stores as is: numbers, text, NULL (numpy scalars unwrapped)."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or isinstance(value, (bool, int, str)):
        return int(value) if isinstance(value, bool) else value
    if isinstance(value, float):
        return value if math.isfinite(value) else None  # SQLite has no inf/nan: NULL
    return json.dumps(value, default=str)


class SampleStore:
    """Numbered input points and their results in ``DIR/<database_name>``. Use as a context
    manager or call close(). Subclasses name the file, what it holds and the meta keys that must
    match for a DIR to be resumed."""

    database_name = DATABASE_NAME
    csv_name = CSV_NAME
    kind = "DOE"  # what a DIR holds, in messages
    resume_keys: Mapping[str, str] = RESUME_KEYS

    def __init__(self, out_dir: str | Path):
        self.out_dir = Path(out_dir)
        if self.out_dir.exists() and not self.out_dir.is_dir():
            raise RlvError(f"{self.out_dir}: exists and is not a directory")
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.out_dir / self.database_name
        try:
            self.connection = sqlite3.connect(self.path, timeout=30.0)
            self.connection.execute("PRAGMA journal_mode=WAL")
        except sqlite3.DatabaseError as exc:
            raise RlvError(f"{self.path}: not a usable {self.kind} database ({exc})") from None
        # WAL + NORMAL: a commit survives the process being killed (not a power cut), and
        # commits stay cheap.
        self.connection.execute("PRAGMA synchronous=NORMAL")
        with self._reading():
            with self.connection:
                self.connection.execute(
                    "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)"
                )
        self._columns: list[str] | None = None

    def _damaged(self, what: str) -> RlvError:
        return RlvError(f"{self.path}: damaged {self.kind} store ({what})")

    @contextlib.contextmanager
    def _reading(self):
        """SQLite errors of a query as one line: a dropped table or column, a corrupt page is
        damage; a locked or full disk is said as SQLite says it."""
        try:
            yield
        except sqlite3.DatabaseError as exc:
            message = " ".join(str(exc).split())
            if isinstance(exc, sqlite3.OperationalError) and not message.startswith("no such"):
                raise RlvError(f"{self.path}: {message}") from None
            raise self._damaged(message) from None

    def _query(self, sql: str, params: Sequence[Any] = ()) -> list[tuple]:
        with self._reading():
            return self.connection.execute(sql, params).fetchall()

    # -- context manager --------------------------------------------------------------------

    def close(self) -> None:
        self.connection.close()

    def __enter__(self) -> "SampleStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- meta and plan ----------------------------------------------------------------------

    def meta(self) -> dict[str, Any]:
        """The stored settings ({} for a new DIR); an RlvError if they are damaged."""
        out = {}
        for key, value in self._query("SELECT key, value FROM meta"):
            try:
                out[key] = json.loads(value)
            except (TypeError, json.JSONDecodeError):
                raise self._damaged(f"meta {key!r} is not JSON") from None
        for key, kind in _META_TYPES.items():
            if key in out and (not isinstance(out[key], kind) or isinstance(out[key], bool)):
                raise self._damaged(f"meta {key!r} is not a {kind.__name__}: {_short(out[key])}")
        for key in ("names", "conditions"):  # what every reader of a store needs
            if out and key not in out:
                raise self._damaged(f"meta has no {key!r}")
            if out and not all(isinstance(v, str) for v in out[key]):
                raise self._damaged(f"meta {key!r} must list names")
        return out

    def initialise(
        self,
        meta: Mapping[str, Any],
        names: Sequence[str],
        points: np.ndarray,
        response_columns: Sequence[str] | None = None,
    ) -> None:
        """Write the settings and the plan of a new run, all in one transaction (``response_columns``:
        by default every column of the response registry as it is now)."""
        names = list(names)
        response_columns = doe_response_columns() if response_columns is None else response_columns
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[1] != len(names):
            raise RlvError(f"plan: expected (n, {len(names)}) points, got shape {points.shape}")
        reserved = set(_FIXED_COLUMNS) | set(response_columns)
        for name in names:
            if name in reserved:
                raise RlvError(f"design_space.{name}: clashes with a result column of that name")
        columns = list(_FIXED_COLUMNS) + names + [c for c in response_columns if c not in names]
        var_defs = ", ".join(f"{_quote(n)} REAL NOT NULL" for n in names)
        result_defs = ", ".join(
            ["sample INTEGER NOT NULL", "condition TEXT NOT NULL", "status TEXT NOT NULL",
             "error TEXT", "wall_time REAL", f"{DIGEST_COLUMN} TEXT"]
            + [f"{_quote(n)} REAL" for n in names]
            + [_quote(c) for c in response_columns if c not in names]
        )
        with self.connection:
            if self.meta():
                raise RlvError(f"{self.path}: already holds a {self.kind}")
            tables = {row[0] for row in self._query("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if tables & {"samples", "results"}:  # its settings were removed: what it holds is unknown
                raise self._damaged("it holds results but no settings (its meta table is empty)")
            self.connection.execute(
                f"CREATE TABLE samples (sample INTEGER PRIMARY KEY, {var_defs})"
            )
            self.connection.execute(
                f"CREATE TABLE results ({result_defs}, UNIQUE(sample, condition))"
            )
            placeholders = ", ".join("?" * (len(names) + 1))
            self.connection.executemany(
                f"INSERT INTO samples VALUES ({placeholders})",
                [(i, *map(float, row)) for i, row in enumerate(points)],
            )
            # meta last: a DIR with meta always has its plan. Keys keep their order (the config's
            # [design_space] order is the DOE's order of design variables).
            self.connection.executemany(
                "INSERT INTO meta VALUES (?, ?)",
                [(k, json.dumps(v)) for k, v in meta.items()],
            )
        self._columns = columns

    def check_resume(self, expected: Mapping[str, Any]) -> None:
        """Raise RlvError (one line) if the stored settings differ from ``expected``."""
        stored = self.meta()
        for key, what in self.resume_keys.items():
            if key not in expected:
                continue
            if key not in stored:
                raise self._damaged(f"meta has no {key!r}")
            # compare as JSON, the way they are stored (tuples become lists)
            new = json.loads(json.dumps(expected[key]))
            if stored.get(key) != new:
                raise RlvError(
                    f"{self.out_dir}: holds a {self.kind} made with a different {what} "
                    f"({_difference(stored.get(key), new)}); "
                    "use another output directory or the same settings"
                )

    def plan(self) -> tuple[list[str], np.ndarray]:
        """The design variable names and the (n, d) plan, in sample order."""
        meta = self.meta()
        names = meta.get("names")
        if names is None:
            raise RlvError(f"{self.path}: holds no {self.kind} plan")
        cols = ", ".join(_quote(n) for n in names)
        rows = self._query(f"SELECT sample, {cols} FROM samples ORDER BY sample")
        numbers = [row[0] for row in rows]
        # a DOE records its size; a plan that grows (a Monte Carlo) is numbered 0, 1, ... without gaps
        expected = meta.get("n_samples", max(numbers, default=-1) + 1)
        if numbers != list(range(expected)):
            missing = sorted(set(range(expected)) - set(numbers))
            lacks = (f": sample{'s' if len(missing) > 1 else ''} {', '.join(map(str, missing[:5]))}"
                     f"{' ...' if len(missing) > 5 else ''} missing" if missing else "")
            raise self._damaged(f"the plan has {len(rows)} of its {expected} samples{lacks}")
        return list(names), self._points(rows, len(names))

    def _points(self, rows: list[tuple], width: int) -> np.ndarray:
        """Plan rows (sample, values...) as an (n, width) array of finite numbers, else damage."""
        try:
            points = np.array([row[1:] for row in rows], dtype=float).reshape(len(rows), width)
        except ValueError:
            raise self._damaged("the plan holds values that are not numbers") from None
        if not np.all(np.isfinite(points)):
            raise self._damaged("the plan holds values that are not finite numbers")
        return points

    def sample_count(self) -> int:
        """How many points the plan holds (0 before :meth:`initialise`)."""
        if not self.meta():
            return 0
        return int(self.connection.execute("SELECT COUNT(*) FROM samples").fetchone()[0])

    def add_samples(self, points: np.ndarray) -> None:
        """Append points to the plan, numbered on from the last (one transaction)."""
        names = self.meta().get("names")
        if names is None:
            raise RlvError(f"{self.path}: holds no {self.kind} plan")
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[1] != len(names):
            raise RlvError(f"plan: expected (n, {len(names)}) points, got shape {points.shape}")
        start = self.sample_count()
        placeholders = ", ".join("?" * (len(names) + 1))
        with self.connection:
            self.connection.executemany(
                f"INSERT INTO samples VALUES ({placeholders})",
                [(start + i, *map(float, row)) for i, row in enumerate(points)],
            )

    # -- results ----------------------------------------------------------------------------

    def columns(self) -> list[str]:
        """The columns of the results table, in order."""
        if self._columns is None:
            info = self._query("PRAGMA table_info(results)")
            self._columns = [row[1] for row in info]
        return list(self._columns)

    def done(self) -> set[tuple[int, str]]:
        """The (sample, condition) pairs already stored (ok or failed)."""
        if not self.columns():
            if self.meta():
                raise self._damaged("no results table")
            return set()
        return set(self._query("SELECT sample, condition FROM results"))

    def add_sample_results(
        self, sample: int, design: Mapping[str, float], rows: Iterable[Mapping[str, Any]]
    ) -> int:
        """Store the rows of one sample in one transaction; pairs already stored are kept as
        they are (never duplicated). Returns the number of rows inserted."""
        return self.add_results([(sample, design, rows)])

    def add_results(self, samples: Iterable[tuple[int, Mapping[str, float], Iterable[Mapping[str, Any]]]]) -> int:
        """Store the rows of several ``(sample, design, rows)`` in one transaction (a batch that came
        back from a worker: one commit, not one per sample); pairs already stored are kept as they
        are (never duplicated). Returns the number of rows inserted."""
        known = set(self.columns())
        inserted = 0
        with self._reading(), self.connection:
            for sample, design, rows in samples:
                for row in rows:
                    for key in row:
                        if key not in known:
                            self.connection.execute(f"ALTER TABLE results ADD COLUMN {_quote(key)}")
                            known.add(key)
                            self._columns.append(key)
                    inserted += self._insert(sample, design, row)
        return inserted

    def _insert(self, sample: int, design: Mapping[str, float], row: Mapping[str, Any]) -> int:
        status = row.get("status", "ok")
        if status not in STATUSES:
            raise RlvError(f"evaluator: status must be 'ok' or 'failed', got {status!r}")
        values = {**row, **design, "sample": int(sample), "status": status}
        values.pop(DIGEST_COLUMN, None)
        values = {k: _scalar(v) for k, v in values.items()}
        values[DIGEST_COLUMN] = row_digest(values)
        keys = list(values)
        sql = f"INSERT OR IGNORE INTO results ({', '.join(map(_quote, keys))}) VALUES ({', '.join('?' * len(keys))})"
        return self.connection.execute(sql, [values[k] for k in keys]).rowcount

    def results(
        self, condition: str | None = None, status: str | None = None
    ) -> list[dict[str, Any]]:
        """Stored rows as dicts, ordered by (sample, condition); optionally filtered."""
        return list(self.iter_results(condition, status))

    def iter_results(self, condition: str | None = None, status: str | None = None, *,
                     below: int | None = None, chunk: int = 5000) -> Iterator[dict[str, Any]]:
        """:meth:`results` one at a time, read ``chunk`` rows at a time (memory flat for a store
        of any size); ``below``: only samples numbered below it. Every row is checked against its
        digest as it is read."""
        clauses, params = [], []
        for column, value in (("condition", condition), ("status", status)):
            if value is not None:
                clauses.append(f"{column} = ?")
                params.append(value)
        if below is not None:
            clauses.append("sample < ?")
            params.append(int(below))
        where = f" WHERE {' AND '.join(clauses)}" if clauses else ""
        numeric_names = _numeric_columns().union(self.meta().get("names", ()))
        with self._reading():
            cursor = self.connection.execute(f"SELECT * FROM results{where} ORDER BY sample, condition", params)
            names = [d[0] for d in cursor.description]
            numeric = numeric_names.intersection(names)
            while values := cursor.fetchmany(chunk):
                for row in (dict(zip(names, v)) for v in values):
                    yield self._checked(row, numeric)

    def _checked(self, row: dict[str, Any], numeric: Iterable[str]) -> dict[str, Any]:
        for column in numeric:
            if isinstance(row[column], (str, bytes)):
                raise self._damaged(
                    f"sample {row.get('sample')!r}, {row.get('condition')}: {column} is "
                    f"{_short(str(row[column]))!r}, not a number"
                )
        stored = row.pop(DIGEST_COLUMN, None)
        if stored != row_digest(row):
            what = ("has no digest (written by an older rlv, or added by hand)" if stored is None
                    else "was changed after it was stored (its digest differs)")
            raise RlvError(
                f"{self.path}: the result of sample {row.get('sample')!r}, {row.get('condition')} {what}; "
                f"run the command that made the {self.kind} again, which computes such rows afresh")
        return row

    def done_samples(self, start: int, stop: int) -> set[int]:
        """The samples numbered ``start`` to ``stop - 1`` that have a stored row."""
        if not self.columns():
            return set()
        return {row[0] for row in self._query("SELECT DISTINCT sample FROM results WHERE sample >= ? AND sample < ?",
                                              (int(start), int(stop)))}

    def count_done(self, below: int) -> int:
        """How many samples numbered below ``below`` have a stored row."""
        if not self.columns():
            return 0
        return int(self._query("SELECT COUNT(DISTINCT sample) FROM results WHERE sample < ?", (int(below),))[0][0])

    def plan_rows(self, start: int, stop: int) -> np.ndarray:
        """The plan's points numbered ``start`` to ``stop - 1`` that it holds, in order (fewer
        rows when the plan ends before ``stop``)."""
        names = self.meta().get("names")
        if names is None:
            raise RlvError(f"{self.path}: holds no {self.kind} plan")
        rows = self._query(f"SELECT sample, {', '.join(_quote(n) for n in names)} FROM samples "
                           "WHERE sample >= ? AND sample < ? ORDER BY sample", (int(start), int(stop)))
        numbers = [row[0] for row in rows]
        if numbers != list(range(start, start + len(rows))):
            missing = sorted(set(range(start, numbers[-1])) - set(numbers))
            raise self._damaged(f"the plan has {len(rows)} of its samples {start} to {numbers[-1]}: sample"
                                f"{'s' if len(missing) > 1 else ''} {', '.join(map(str, missing[:5]))}"
                                f"{' ...' if len(missing) > 5 else ''} missing")
        return self._points(rows, len(names))

    def untrusted(self) -> list[tuple[int, str]]:
        """The (sample, condition) pairs whose stored row does not match its digest, or has none."""
        if DIGEST_COLUMN not in self.columns():
            return [tuple(pair) for pair in self._query("SELECT sample, condition FROM results")]
        with self._reading():
            cursor = self.connection.execute("SELECT * FROM results")
            names = [d[0] for d in cursor.description]
            out = []
            for values in cursor:
                row = dict(zip(names, values))
                if row.pop(DIGEST_COLUMN) != row_digest(row):
                    out.append((row["sample"], row["condition"]))
        return out

    def forget_untrusted(self) -> int:
        """Delete the rows :meth:`untrusted` names (a run then computes them again), adding the
        digest column to a store written before there was one. Returns how many were deleted."""
        pairs = self.untrusted()
        with self._reading(), self.connection:
            if DIGEST_COLUMN not in self.columns():
                self.connection.execute(f"ALTER TABLE results ADD COLUMN {DIGEST_COLUMN} TEXT")
                self._columns = None
            self.connection.executemany("DELETE FROM results WHERE sample = ? AND condition = ?", pairs)
        return len(pairs)

    def counts(self) -> dict[str, dict[str, int]]:
        """{condition: {"ok": n, "failed": m}}."""
        out: dict[str, dict[str, int]] = {}
        for condition in self.meta().get("conditions", []):
            out[condition] = {s: 0 for s in STATUSES}
        for condition, status, count in self._query(
            "SELECT condition, status, COUNT(*) FROM results GROUP BY condition, status"
        ):
            out.setdefault(condition, {s: 0 for s in STATUSES})[status] = count
        return out

    def to_csv(self, path: str | Path | None = None, below: int | None = None) -> Path:
        """Write every result row (``below``: of the samples numbered below it) to a CSV file
        (default ``DIR/doe.csv`` for a DOE) and return its path."""
        path = Path(path) if path is not None else self.out_dir / self.csv_name
        columns = [c for c in self.columns() if c != DIGEST_COLUMN]
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "w", newline="") as handle, self._reading():
            writer = csv.writer(handle)
            writer.writerow(columns)
            where, params = ("", ()) if below is None else (" WHERE sample < ?", (int(below),))
            cursor = self.connection.execute(
                f"SELECT {', '.join(map(_quote, columns))} FROM results{where} ORDER BY sample, condition", params)
            while rows := cursor.fetchmany(5000):  # a store of any size, in flat memory
                for row in rows:
                    writer.writerow(["" if v is None else repr(v) if isinstance(v, float) else v
                                     for v in row])
        tmp.replace(path)  # never a half-written CSV under the real name
        return path


class DoeStore(SampleStore):
    """The results of one DOE in ``DIR/doe.sqlite`` (the points are designs)."""


def _short(value: Any, width: int = 60) -> str:
    text = json.dumps(value) if not isinstance(value, str) else value
    return text if len(text) <= width else text[: width - 3] + "..."


def _canonical(value: Any) -> Any:
    """A stored value as the digest reads it: numbers as floats (a REAL column gives back 3.0
    for the 3 it was given), text as text."""
    if isinstance(value, (bool, int, float)):
        return float(value)
    return value


#: Columns a row's digest leaves out: the digest itself, and the timings (what the machine took,
#: not what the landing gave: a study's digest of the DOE leaves them out too).
_UNDIGESTED = frozenset((DIGEST_COLUMN, "wall_time", "cpu_time"))


def row_digest(row: Mapping[str, Any]) -> str:
    """A digest of a result row as stored: every column that holds a value (NULLs, the timings
    and the digest itself left out), by name, so that columns added for later rows do not
    change it."""
    items = sorted((k, _canonical(v)) for k, v in row.items() if v is not None and k not in _UNDIGESTED)
    return hashlib.sha256(json.dumps(items).encode()).hexdigest()[:16]


def _difference(stored: Any, new: Any) -> str:
    """What differs between a stored setting and the new one, short: the keys (or positions)
    whose values differ, each as "stored, now new", so that two designs that share their first
    40 characters are still told apart."""
    if isinstance(stored, dict) and isinstance(new, dict):
        keys = [k for k in dict.fromkeys([*stored, *new]) if stored.get(k, _MISSING) != new.get(k, _MISSING)]
        parts = [f"{k} {_short(stored.get(k, 'absent'), 40)}, now {_short(new.get(k, 'absent'), 40)}" for k in keys[:3]]
        return "; ".join(parts) + (f"; and {len(keys) - 3} more" if len(keys) > 3 else "")
    if isinstance(stored, list) and isinstance(new, list) and len(stored) == len(new):
        at = [i for i, (a, b) in enumerate(zip(stored, new)) if a != b]
        parts = [f"[{i}] {_short(stored[i], 40)}, now {_short(new[i], 40)}" for i in at[:3]]
        return "; ".join(parts) + (f"; and {len(at) - 3} more" if len(at) > 3 else "")
    return f"{_short(stored)}, now {_short(new)}"


_MISSING = object()
