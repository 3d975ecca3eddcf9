"""The study directory: the one object that owns it (:class:`StudyDir`), the digests of what is in
it, and the cache of the steps computed from it.

:class:`StudyDir` is the only code that spells the file names (study.results lists them), reads
and writes the step files and knows which config made the directory (:meth:`StudyDir.config`).

A cached step is three things: the digests of what it is computed from (its *inputs*: the
config, the DOE's contents, the surrogate files, the step's settings), a ``compute`` function,
and a typed result (a :class:`~rlv_mujoco.study.results.StepResult`). :meth:`StudyDir.cached`
reuses the stored result only if it was computed from the same inputs by the same version of its
code (:data:`STEP_VERSIONS`) and its own content is untouched (each file records a digest of it:
an edited file is recomputed, not trusted); otherwise it computes and stores it. Adding a stage
(say a Monte Carlo acceptance) is: a file name and a ``StepResult`` subclass in study.results,
and one ``study.cached(FILE, Result, inputs, compute)`` call (docs/architecture.md).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from .._version import __version__
from ..config import Config, config_from_dict, load_config
from ..doe.store import DIGEST_COLUMN, DoeStore
from ..errors import RlvError
from ..numeric import digest, file_digest, jsonable
from ..surrogate import SurrogateSet
from .results import (
    DOE, FIT, FULL, REPRODUCE, SURROGATES, Settings, Stability, StepResult, content_digest,
)

__all__ = ["STEP_VERSIONS", "step_kind", "step_version", "StudyDir", "read_json_or_none", "write_json",
           "digest", "file_digest"]

R = TypeVar("R", bound=StepResult)

#: The version of the code each cached step runs, by kind of step (:func:`step_kind`): part of
#: every step's key, beside its inputs (:meth:`StudyDir.cached`), so that a result stored by
#: other code is computed again rather than trusted. Raise a step's number with any change that
#: moves what it computes (a fix of the landing moves "baseline", "verification", "robust"...);
#: a new package version moves them all. A kind not listed is at 1.
STEP_VERSIONS: dict[str, int] = {
    # 2: the landing verdicts of 2026-12-21 (stable only if settled, tilt from the vertical, the
    # hull's stiff contact) and the robust stage's search replacing SORA
    "baseline": 2, "fit": 1, "optimize": 1, "all_at_once": 1, "verification": 2, "robust": 2,
}


def step_kind(name: str) -> str:
    """The kind of a step from its file name: ``optimize_amga.json`` -> "optimize",
    ``robust/search_x.json`` -> "robust" (a step in a directory is of that directory's kind)."""
    parts = Path(name).parts
    stem = parts[0] if len(parts) > 1 else Path(name).stem
    return next((kind for kind in sorted(STEP_VERSIONS, key=len, reverse=True) if stem.startswith(kind)), stem)


def step_version(name: str) -> str:
    """The code version of step ``name``: the package's version and the step's own number,
    "0.1.0+1"."""
    return f"{__version__}+{STEP_VERSIONS.get(step_kind(name), 1)}"




# Result columns that change from one run of the same sample to the next.
_TIMING_COLUMNS = ("wall_time", "cpu_time", DIGEST_COLUMN)  # (and each row's digest, checked as it is read)


class StudyDir:
    """A study directory (module docstring): its files, its DOE, the config that made it, the
    surrogates checked against that DOE, and the cache of the steps computed from them."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def file(self, name: str) -> Path:
        return self.path / name

    # -- the DOE ----------------------------------------------------------------------------------

    def _store(self) -> DoeStore:
        if not self.file(DOE).is_file():
            raise RlvError(f"{self.path}: no {DOE} (run `rlv doe CONFIG --out {self.path}` first)")
        return DoeStore(self.path)

    def doe_meta(self) -> dict[str, Any]:
        with self._store() as store:
            meta = store.meta()
        if not meta:
            raise RlvError(f"{self.file(DOE)}: holds no DOE")
        return meta

    def config(self, path: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> Config:
        """The config this DOE was made with: the one rule.

        Given a config file and/or overrides (``rlv fit --config --set``), that config (the file
        defaults to the one the DOE recorded), refused unless it is the DOE's (same digest).
        Otherwise the config the DOE stored whole, or for an older DOE the file it recorded
        (absolute, or relative to DIR), checked against the DOE's digest.
        """
        meta = self.doe_meta()
        expected, source = meta.get("config_digest"), meta.get("config_source")
        if path is None and overrides is None and isinstance(meta.get("config"), Mapping):
            cfg = config_from_dict(meta["config"])
            if cfg.digest() != expected:
                raise RlvError(f"{self.file(DOE)}: the config it stores does not match its digest "
                               f"(edited?); make the DOE again")
            return dataclasses.replace(cfg, source=source or cfg.source)
        if path is not None and not Path(path).is_file():
            raise RlvError(f"{path}: no such config file")
        candidates = [Path(path)] if path is not None else (
            [Path(source), self.path / source] if source and source != "<dict>" else [])
        found = next((p for p in candidates if p.is_file()), None)
        if found is None:
            raise RlvError(f"{self.path}: its config {source!r} is not found; pass it (rlv fit --config)")
        cfg = load_config(found, overrides)
        if cfg.digest() != expected:
            raise RlvError(f"{self.path}: made with another config than {found}"
                           f"{' with these overrides' if overrides else ''} (digest {expected}, "
                           f"this one {cfg.digest()}); pass the same config and overrides")
        return cfg

    def doe_digest(self) -> str:
        """A digest of the DOE's contents: its settings, its plan and every stored result but
        the timings. A deleted or edited row changes it."""
        with self._store() as store:
            meta = store.meta()
            names, points = store.plan()
            columns = [c for c in store.columns() if c not in _TIMING_COLUMNS]
            rows = store.results()
        settings = {k: meta.get(k) for k in ("config_digest", "seed", "n_samples", "names", "bounds",
                                             "conditions", "evaluator")}
        h = hashlib.sha256(json.dumps([settings, names, columns], sort_keys=True).encode())
        h.update(np.ascontiguousarray(points).tobytes())
        for row in rows:  # repr keeps every digit of a float
            h.update(repr(tuple(row[c] for c in columns)).encode())
        return h.hexdigest()[:16]

    def doe_stability(self) -> dict[str, Stability]:
        """Per condition: the successful DOE landings and how many were unstable."""
        with self._store() as store:
            out = {}
            for condition in store.meta().get("conditions", []):
                rows = store.results(condition, "ok")
                unstable = sum(1 for r in rows if not r.get("stable"))
                out[condition] = Stability(len(rows), unstable, bool(rows) and unstable == 0)
        return out

    # -- the surrogates ---------------------------------------------------------------------------

    def surrogate_paths(self) -> tuple[Path, Path]:
        return self.file(SURROGATES + ".json"), self.file(SURROGATES + ".npz")

    def surrogates_digest(self) -> str:
        json_path, npz_path = self.surrogate_paths()
        for p in (json_path, npz_path):
            if not p.is_file():
                raise RlvError(f"{p}: not found (run `rlv fit {self.path}` first)")
        return file_digest(json_path, npz_path)

    def check_surrogates(self) -> None:
        """Refuse (one line) surrogates that were not fitted on this DIR's DOE as it is now, with
        its design variables in its order and its bounds. Reads surrogates.json only."""
        json_path = self.surrogate_paths()[0]
        self.surrogates_digest()  # both files present
        document = read_json_or_none(json_path)
        if not isinstance(document, dict):
            raise RlvError(f"{json_path}: not valid JSON; refit the surrogates (rlv fit {self.path})")
        meta = document.get("metadata") if isinstance(document.get("metadata"), dict) else {}
        doe = self.doe_meta()
        refit = f"refit them (rlv fit {self.path})"
        if meta.get("config_digest") != doe.get("config_digest"):
            raise RlvError(f"{json_path}: fitted on another config's DOE (config digest "
                           f"{meta.get('config_digest')}, this DOE {doe.get('config_digest')}); {refit}")
        if document.get("input_names") != doe.get("names"):
            raise RlvError(f"{json_path}: inputs {document.get('input_names')} are not this DOE's design "
                           f"variables {doe.get('names')} in its order; {refit}")
        if document.get("bounds") != doe.get("bounds"):
            raise RlvError(f"{json_path}: fitted with other design bounds than this DOE's; {refit}")
        if "doe_digest" not in meta:
            raise RlvError(f"{json_path}: written by an older rlv fit, which did not record the DOE "
                           f"it was fitted on; {refit}")
        if meta["doe_digest"] != self.doe_digest():
            raise RlvError(f"{json_path}: fitted on other DOE contents than {self.file(DOE)} holds now "
                           f"(a result added, changed or deleted since, or fitted by another version); {refit}")

    def surrogates(self):
        """The surrogates of DIR (a SurrogateSet), checked by :meth:`check_surrogates`."""
        self.check_surrogates()
        return SurrogateSet.load(self.file(SURROGATES))

    def fit_summary(self) -> dict[str, Any]:
        """fit.json (the surrogates' accuracy), or {} when there is none."""
        return read_json_or_none(self.file(FIT)) or {}

    # -- settings of an earlier `rlv reproduce` ------------------------------------------------

    def settings(self) -> Settings:
        """The settings `rlv reproduce` last used in DIR, else :data:`FULL`."""
        stored = read_json_or_none(self.file(REPRODUCE))
        if not isinstance(stored, dict) or not isinstance(stored.get("settings"), dict):
            return FULL
        try:
            return Settings(**{k: stored["settings"][k] for k in Settings.__dataclass_fields__})
        except (KeyError, TypeError):
            return FULL
        except RlvError as exc:
            raise RlvError(f"{self.file(REPRODUCE)}: {exc}") from None

    # -- the step cache -------------------------------------------------------------------------

    def read(self, name: str, result: type[R]) -> R | None:
        """The stored result of a step, whatever its inputs; None if absent, unreadable or
        edited since it was written (its content digest differs)."""
        data = read_json_or_none(self.file(name))
        if not isinstance(data, dict) or data.get("result_digest") != content_digest(data):
            return None
        try:
            return result.from_dict(data)
        except (KeyError, TypeError, ValueError):
            return None

    def write(self, name: str, value: StepResult) -> None:
        payload = value.to_dict()
        payload["result_digest"] = content_digest(payload)
        write_json(self.file(name), payload)

    def cached(self, name: str, result: type[R], inputs: Mapping[str, Any],
               compute: Callable[[], R], *, reused: list[str] | None = None, force: bool = False) -> R:
        """The stored result of step ``name`` if it was computed from ``inputs`` by this version
        of its code (:func:`step_version`) and is intact; otherwise ``compute()``, stored with its
        inputs, code version and wall time. Returns the result as stored (read back, so that what
        is used is what the file holds)."""
        inputs = jsonable(dict(inputs))
        version = step_version(name)
        if not force:
            stored = self.read(name, result)
            if stored is not None and stored.inputs == inputs and stored.code_version == version:
                if reused is not None:
                    reused.append(name)
                return stored
        start = time.perf_counter()
        value = compute()
        value.inputs, value.step_wall_time = inputs, time.perf_counter() - start
        value.code_version = version
        self.write(name, value)
        stored = self.read(name, result)
        if stored is None:  # a bug: what was written does not read back
            raise AssertionError(f"{self.file(name)}: the stored step does not read back")
        return stored


def read_json_or_none(path: Path) -> Any:
    """The JSON in a file, or None if it is missing or not JSON."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None


def write_json(path: Path, payload: Any, indent: int = 1) -> None:
    """Write JSON beside the target and rename: a reader never sees a half-written file."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(jsonable(payload), indent=indent, allow_nan=False))
    tmp.replace(path)
