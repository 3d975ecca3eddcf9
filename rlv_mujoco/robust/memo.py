"""The robust search's landings, memoised on disk (docs/robust.md): a design's landings in a batch
of touchdowns keyed by the design's, the config's and the touchdowns' digest, so an interrupted
search or estimate replays what it had and loses nothing."""

from __future__ import annotations

import hashlib
import json
import sqlite3
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ..config import Config, apply_design

__all__ = ["MEMO_VERSION", "KEPT", "LandingMemo", "Lander"]

#: The landing memo's version, in every memo key: raise it with any change of what a landing records.
MEMO_VERSION = 3


def _digest(value: Any) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True, default=float).encode()).hexdigest()[:16]


class LandingMemo:
    """Landings already made, on disk (SQLite): key -> the records' responses (JSON) with a digest
    of that JSON, checked on every read, so a row edited by hand (or a store of another layout) is
    landed again rather than trusted. A search replays from it after an interruption; ``path``
    None keeps it in memory."""

    def __init__(self, path: str | Path | None):
        self.db = sqlite3.connect(":memory:" if path is None else str(path))
        columns = [row[1] for row in self.db.execute("PRAGMA table_info(landings)")]
        if columns and "digest" not in columns:  # an older memo: nothing in it can be checked
            self.db.execute("DROP TABLE landings")
        self.db.execute("CREATE TABLE IF NOT EXISTS landings (key TEXT PRIMARY KEY, value TEXT NOT NULL, "
                        "digest TEXT NOT NULL)")
        self.db.commit()

    @staticmethod
    def _digest(text: str) -> str:
        return hashlib.sha256(text.encode()).hexdigest()

    def get(self, key: str) -> list[dict] | None:
        row = self.db.execute("SELECT value, digest FROM landings WHERE key = ?", (key,)).fetchone()
        if row is None or self._digest(row[0]) != row[1]:
            return None
        return json.loads(row[0])

    def put(self, key: str, records: list[dict]) -> None:
        text = json.dumps(records)
        self.db.execute("INSERT OR REPLACE INTO landings VALUES (?, ?, ?)", (key, text, self._digest(text)))
        self.db.commit()

    def close(self) -> None:
        self.db.close()


#: The responses kept of each landing in the memo and the evaluations.
KEPT = ("a_max", "f_max", "s_max", "c_min", "tilt_max_deg", "stable", "outcome", "error", "energy_error")


def _kept(record: Mapping[str, Any]) -> dict:
    return {k: record.get(k) for k in KEPT}


class Lander:
    """Lands designs in condition dicts, memoised: through ``land_many([(cfg, conditions), ...])``
    (several designs as one batch of work) when given, else ``land(cfg, conditions)`` per design."""

    def __init__(self, cfg: Config, land: Callable[[Config, list[dict]], list[dict]], memo: LandingMemo,
                 progress: Callable[[int, int], None] | None = None, planned: int = 0,
                 land_many: Callable[[list[tuple[Config, list[dict]]]], list[list[dict]]] | None = None):
        self.cfg, self.land, self.memo, self.land_many = cfg, land, memo, land_many
        self.count = 0  # landings actually made (not replayed)
        self.progress, self.planned = progress, planned  # progress(landings made, at most planned)
        if progress is not None:  # the phase starts now, before the first batch (not "done before")
            progress(0, planned)

    def _key(self, design: Mapping[str, float], conditions: list[dict]) -> str:
        return _digest({"version": MEMO_VERSION, "config": self.cfg.digest(), "design": dict(design),
                        "conditions": [{k: v for k, v in c.items() if k not in ("name", "source")} for c in conditions]})

    def __call__(self, design: Mapping[str, float], conditions: list[dict]) -> list[dict]:
        return self.many([(design, conditions)])[0]

    def many(self, requests: list[tuple[Mapping[str, float], list[dict]]]) -> list[list[dict]]:
        """Each ``(design, conditions)``'s records: replayed from the memo, the rest landed at once."""
        keys = [self._key(design, conditions) for design, conditions in requests]
        out = [self.memo.get(key) for key in keys]
        todo = list(dict.fromkeys(i for i, got in enumerate(out) if got is None))
        todo = [i for i in todo if keys.index(keys[i]) == i]  # a request asked twice is landed once
        if todo:
            asked = [(apply_design(self.cfg, requests[i][0]), requests[i][1]) for i in todo]
            landed = self.land_many(asked) if self.land_many is not None else [self.land(c, k) for c, k in asked]
            for i, records in zip(todo, landed):
                out[i] = [_kept(r) for r in records]
                self.count += len(out[i])
                self.memo.put(keys[i], out[i])
            if self.progress is not None:
                self.progress(self.count, max(self.count, self.planned))
        return [out[keys.index(key)] for key in keys]
