"""Small numeric helpers every layer shares: a bounds check, R², finite-or-None, JSON-ready values.

Pure numpy, no other import from the package, so that any layer may use them. A bad argument
here is a programming error (ValueError/TypeError, as numpy and scipy raise); a caller that
takes the value from the user turns it into an RlvError naming the field.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["check_bounds", "r2_score", "finite_or_none", "jsonable", "digest", "file_digest"]


def check_bounds(bounds: Any, n_variables: int | None = None, name: str = "bounds") -> np.ndarray:
    """``bounds`` as a float array of shape (n, 2), one finite (low, high) pair per variable
    with low < high; scipy.optimize.Bounds is accepted too. TypeError when it is not numbers,
    ValueError (naming ``name[i]``) when a pair is wrong."""
    if hasattr(bounds, "lb") and hasattr(bounds, "ub"):  # scipy.optimize.Bounds
        lower = np.asarray(bounds.lb, dtype=float).reshape(-1)
        upper = np.asarray(bounds.ub, dtype=float).reshape(-1)
        if lower.shape != upper.shape:
            raise ValueError(f"{name}: lower and upper must have the same length")
        pairs = np.column_stack([lower, upper])
    else:
        try:
            pairs = np.array(bounds, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{name}: expected a sequence of (low, high) pairs ({exc})") from None
    expected = "(n, 2)" if n_variables is None else f"({n_variables}, 2)"
    if pairs.ndim != 2 or pairs.shape[1] != 2 or pairs.shape[0] == 0 or (
            n_variables is not None and pairs.shape[0] != n_variables):
        raise ValueError(f"{name}: expected shape {expected}, one (low, high) pair per variable, "
                         f"got {pairs.shape}")
    if not np.all(np.isfinite(pairs)):
        raise ValueError(f"{name}: every bound must be finite")
    bad = np.flatnonzero(~(pairs[:, 1] > pairs[:, 0]))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"{name}[{i}]: low {pairs[i, 0]:g} must be below high {pairs[i, 1]:g}")
    return pairs


def r2_score(sse: float, sst: float) -> float:
    """Coefficient of determination 1 - SSE / SST (negative: worse than the mean). NaN when the
    truth is constant (SST = 0): R² is undefined there, whatever the predictions."""
    return 1.0 - sse / sst if sst > 0 else math.nan


def finite_or_none(value: Any) -> float | None:
    """A float, or None where it is missing, NaN or infinite (JSON has no NaN)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def jsonable(value: Any) -> Any:
    """``value`` with numpy arrays and scalars as Python lists and numbers, tuples as lists,
    keys as strings and non-finite floats as None: ready for ``json.dumps(allow_nan=False)``."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return finite_or_none(value)
    return value


def digest(value: Any) -> str:
    """A short stable hash of JSON-able content (key order does not matter)."""
    text = json.dumps(jsonable(value), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def file_digest(*paths: Path) -> str:
    """A short hash of the bytes of the files, in order."""
    h = hashlib.sha256()
    for path in paths:
        h.update(Path(path).read_bytes())
    return h.hexdigest()[:16]
