"""The fitted tail of the robust search (docs/robust.md, step 4): the p-quantile of a landing
margin from a design's worst landings, peaks over a threshold with a generalised Pareto fitted
by probability-weighted moments (closed form, so continuous in the landings)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["TAILS", "SHAPE_RANGE", "tail_shape", "tail_quantile"]

#: The tail shapes :func:`tail_quantile` fits: a generalised Pareto by probability-weighted
#: moments (the default), or an exponential (its shape 0: heavier than a bounded tail).
TAILS = ("gpd", "exponential")
#: The generalised Pareto's shape k (Hosking's sign: k > 0 a bounded tail) is held to this range,
#: where the probability-weighted moments are well behaved (Hosking and Wallis 1987).
SHAPE_RANGE = (-0.5, 0.5)


def tail_shape(excesses: Sequence[float]) -> tuple[float, float]:
    """(k, scale) of a generalised Pareto fitted to ``excesses`` >= 0 by probability-weighted
    moments (Hosking and Wallis 1987): with the excesses sorted, a0 = mean(y), a1 = mean((1 - p_i)
    y_(i)), p_i = (i - 0.35) / n, k = a0 / (a0 - 2 a1) - 2 and scale = 2 a0 a1 / (a0 - 2 a1); P(Y > y)
    = (1 - k y / scale)^(1 / k). Continuous in the excesses (no optimiser inside), so a search
    can use it. k is held to :data:`SHAPE_RANGE` (the scale refitted for the held k from a0)."""
    y = np.sort(np.asarray(excesses, float))
    a0 = float(np.mean(y))
    if a0 <= 0.0:
        return 0.0, 0.0
    p = (np.arange(1, y.size + 1) - 0.35) / y.size
    a1 = float(np.mean((1.0 - p) * y))
    denominator = a0 - 2.0 * a1
    k = a0 / denominator - 2.0 if denominator > 0 else SHAPE_RANGE[1]
    held = min(max(k, SHAPE_RANGE[0]), SHAPE_RANGE[1])
    # the mean of a generalised Pareto is scale / (1 + k): at a held k keep the mean
    scale = 2.0 * a0 * a1 / denominator if held == k else a0 * (1.0 + held)
    return float(held), float(scale)


def tail_quantile(margins: Sequence[float], total: int, p: float, tail: str = "gpd") -> float:
    """The ``p``-quantile of a margin from its ``len(margins)`` smallest values among ``total``
    landings: peaks over a threshold at the largest of them, the k = len(margins) - 1 excesses
    below it fitted by a generalised Pareto (:func:`tail_shape`; ``tail`` "exponential": shape 0,
    the maximum-likelihood scale their mean), so P(m < u - y) = (k / total) P(Y > y). Where p is
    not below k / total, the empirical quantile of the same convention (P(m < m_(j+1)) = j /
    total, interpolated; continuous with the tail at k / total)."""
    m = np.sort(np.asarray(margins, float))
    if m.size < 3 or total < m.size:
        raise ValueError(f"tail_quantile: need 3 <= len(margins) <= total, got {m.size} of {total}")
    if not 0.0 < p < 1.0:
        raise ValueError(f"tail_quantile: p must be in (0, 1), got {p!r}")
    if tail not in TAILS:
        raise ValueError(f"tail_quantile: tail must be one of {', '.join(TAILS)}, got {tail!r}")
    k = m.size - 1
    threshold = m[-1]
    if p * total >= k:
        return float(np.interp(p * total, np.arange(m.size), m))
    excesses = threshold - m[:-1]
    ratio = total * p / k  # P(Y > y) at the quantile
    if tail == "exponential":
        return float(threshold - np.mean(excesses) * math.log(1.0 / ratio))
    shape, scale = tail_shape(excesses)
    if abs(shape) < 1e-9:
        return float(threshold - scale * math.log(1.0 / ratio))
    return float(threshold - scale / shape * (1.0 - ratio ** shape))
