"""Binomial statistics of a Monte Carlo: Clopper-Pearson bounds and the sequential stopping rule.

k failures in n independent landings estimate P(fail) = k / n. The Clopper-Pearson ("exact")
bounds invert the binomial distribution itself, so they hold at their level for every n and p,
including k = 0 and k = n, where the normal approximation fails:

- two-sided 95 % interval: scipy's ``binomtest(k, n).proportion_ci(method="exact")``;
- one-sided upper bound at level c: the c quantile of Beta(k + 1, n - k) (1 when k = n);
- one-sided lower bound at level c: the 1 - c quantile of Beta(k, n - k + 1) (0 when k = 0).

A design meets a target P(fail) <= p when its one-sided upper bound is at or below p
(docs/robust.md). With no failure that takes n >= ln(1 - c) / ln(1 - p) landings.

Sequential stopping (:func:`decide`, :func:`planned_looks`) looks at the running Monte Carlo at
K sample counts planned in advance, n_1 < ... < n_K = N, and stops at the first look where

- the one-sided upper bound at level 1 - alpha / K is at or below the target (it meets it), or
- the one-sided lower bound at level 1 - alpha / K is above the target (it does not),

with alpha = 1 - c. Each of the two wrong verdicts has probability at most alpha / K per look,
so at most alpha over all K looks whatever the true P(fail) (Bonferroni): the repeated looks do not
inflate the error. With one look (K = 1) the rule is the plain one of docs/robust.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from scipy.stats import beta, binomtest

from ..errors import ConfigError

CONFIDENCE = 0.95
VERDICTS = ("meets", "fails", "undecided")


def _check_counts(failures: int, samples: int) -> None:
    for name, value in (("failures", failures), ("samples", samples)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"{name}: must be a whole number >= 0, got {value!r}")
    if failures > samples:
        raise ValueError(f"failures: {failures} is more than samples {samples}")


def _check_level(confidence: float) -> None:
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: must be in (0, 1), got {confidence!r}")


def clopper_pearson(failures: int, samples: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Two-sided Clopper-Pearson interval of P(fail) at ``confidence`` ((0, 1) with no sample)."""
    _check_counts(failures, samples)
    _check_level(confidence)
    if samples == 0:
        return 0.0, 1.0
    ci = binomtest(failures, samples).proportion_ci(confidence_level=confidence, method="exact")
    return float(ci.low), float(ci.high)


def upper_bound(failures: int, samples: int, confidence: float = CONFIDENCE) -> float:
    """One-sided Clopper-Pearson upper bound of P(fail) at ``confidence``."""
    _check_counts(failures, samples)
    _check_level(confidence)
    if failures == samples:
        return 1.0
    return float(beta.ppf(confidence, failures + 1, samples - failures))


def lower_bound(failures: int, samples: int, confidence: float = CONFIDENCE) -> float:
    """One-sided Clopper-Pearson lower bound of P(fail) at ``confidence``."""
    _check_counts(failures, samples)
    _check_level(confidence)
    if failures == 0:
        return 0.0
    return float(beta.ppf(1.0 - confidence, failures, samples - failures + 1))


def samples_for_no_failure(target: float, confidence: float = CONFIDENCE) -> int:
    """The fewest landings that show P(fail) <= ``target`` at ``confidence`` when none fails:
    the smallest n with (1 - target)^n <= 1 - confidence, i.e. ceil(ln(1 - c) / ln(1 - p))."""
    _check_level(confidence)
    if not 0.0 < target < 1.0:
        raise ValueError(f"target: must be in (0, 1), got {target!r}")
    n = math.ceil(math.log(1.0 - confidence) / math.log1p(-target))
    # ceil of a rounded quotient may land one off the exact boundary: settle it on the bound itself
    while n > 1 and upper_bound(0, n - 1, confidence) <= target:
        n -= 1
    while upper_bound(0, n, confidence) > target:
        n += 1
    return n


def acceptance_count(target: float, samples: int, confidence: float = CONFIDENCE) -> int:
    """The most failures among ``samples`` landings that still show P(fail) <= ``target``: the
    largest k with upper_bound(k, samples) <= target, or -1 when even none would not (fewer
    landings than :func:`samples_for_no_failure`). The upper bound grows with k."""
    _check_counts(0, samples)
    if not 0.0 < target < 1.0:
        raise ValueError(f"target: must be in (0, 1), got {target!r}")
    k = -1
    while k + 1 <= samples and upper_bound(k + 1, samples, confidence) <= target:
        k += 1
    return k


def design_probability(target: float, samples: int, power: float = 0.8,
                       confidence: float = CONFIDENCE) -> float:
    """The P(fail) to design for so that an acceptance Monte Carlo of ``samples`` fresh landings
    shows P(fail) <= ``target`` with probability ``power``: the p with P(Binom(samples, p) <= k) =
    power, k = :func:`acceptance_count`. A design whose true P(fail) equals the target itself
    passes such a test only about 5 % of the time: the test is built not to pass it.

    P(Binom(n, p) <= k) = 1 - I_p(k + 1, n - k) (the regularised incomplete beta function), so p
    is the (1 - power) quantile of Beta(k + 1, n - k)."""
    if not 0.0 < power < 1.0:
        raise ValueError(f"power: must be in (0, 1), got {power!r}")
    k = acceptance_count(target, samples, confidence)
    if k < 0:
        raise ValueError(f"samples: {samples} landings cannot show P(fail) <= {target:g} at {confidence:g} "
                         f"even with no failure (it takes {samples_for_no_failure(target, confidence)})")
    return float(beta.ppf(1.0 - power, k + 1, samples - k))


def planned_looks(samples: int, first: int = 100) -> list[int]:
    """Sample counts for sequential looks: ``samples``, halved while the count stays >= ``first``
    (2000 -> 125, 250, 500, 1000, 2000), in increasing order."""
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ValueError(f"samples: must be a whole number >= 1, got {samples!r}")
    looks = [samples]
    while math.ceil(looks[-1] / 2) >= first:
        looks.append(math.ceil(looks[-1] / 2))
    return sorted(looks)


@dataclass(frozen=True)
class Look:
    """The state of the Monte Carlo at one planned look and what the rule decided there."""

    samples: int
    failures: int
    upper: float    # one-sided upper bound at the look's level 1 - alpha / K
    lower: float    # one-sided lower bound at that level
    verdict: str    # "meets", "fails" or "undecided"

    def to_dict(self) -> dict:
        return {"samples": self.samples, "failures": self.failures, "upper": self.upper,
                "lower": self.lower, "verdict": self.verdict}


def decide(failures: int, samples: int, target: float, looks: int = 1,
           confidence: float = CONFIDENCE) -> Look:
    """The verdict at one of ``looks`` planned looks (module docstring): "meets" when the upper
    bound at level 1 - alpha / looks is at or below ``target``, "fails" when the lower bound at
    that level is above it, else "undecided"."""
    if isinstance(looks, bool) or not isinstance(looks, int) or looks < 1:
        raise ValueError(f"looks: must be a whole number >= 1, got {looks!r}")
    if not 0.0 <= target <= 1.0:
        raise ValueError(f"target: must be in [0, 1], got {target!r}")
    level = 1.0 - (1.0 - confidence) / looks
    upper = upper_bound(failures, samples, level)
    lower = lower_bound(failures, samples, level)
    verdict = "meets" if upper <= target else "fails" if lower > target else "undecided"
    return Look(samples, failures, upper, lower, verdict)


def check_looks(looks: Sequence[int], samples: int) -> list[int]:
    """``looks`` as a sorted list of distinct counts in [1, samples] that ends at ``samples``."""
    try:
        out = sorted(set(int(n) for n in looks))
    except (TypeError, ValueError):
        out = []
    if not out or out[0] < 1 or out[-1] != samples:
        raise ConfigError(f"looks: must be counts in [1, {samples}] ending at {samples}, got {looks!r}")
    return out
