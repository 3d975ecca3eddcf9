"""The touchdown dispersion: truncated marginals, a prefix-stable sampler, the u <-> x maps.

Each dimension of ``[dispersion]`` (:class:`rlv_mujoco.config.Dispersion`) is drawn by the
inverse CDF of its truncated distribution, x = F^-1(U):

- ``uniform(low, high)``: x = low + U (high - low);
- ``normal(mean, sd, low, high)``: scipy's ``truncnorm`` on [low, high];
- ``rayleigh(scale, high)``: scipy's ``rayleigh`` on [0, high], x = G^-1(U G(high)) with G the
  untruncated CDF;
- ``fixed(value)``: always the value.

The uniform points U are plain pseudo-random numbers (numpy's PCG64 from the seed), not Sobol or
Latin-hypercube points: the landings are then independent, so the count of failures is exactly
binomial and the Clopper-Pearson bounds hold at their level. (Low-discrepancy points lower the
variance of a mean but make the landings dependent, and no exact interval follows from them.)

The sampler is prefix-stable: landing i of seed S is the same whatever the number drawn (the
points fill an (N, 8) array row by row from one stream, one column per condition dimension in
CONDITION_DIMENSIONS order, fixed or not). A rerun with a larger N extends the same Monte Carlo,
and sequential stopping takes prefixes of it.

For reliability methods (SORA's most probable failure point) :func:`to_physical` maps
independent standard normals u, one per varied dimension, to conditions x_j = F_j^-1(Phi(u_j)),
and :func:`to_standard` is its inverse.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.stats import norm, rayleigh, truncnorm

from ..config import CONDITION_DIMENSIONS, Dispersion, Marginal

DEFAULT_DURATION = 1.0  # s, a dispersed landing's simulated time without [condition_space]


@dataclass(frozen=True)
class TruncatedMarginal:
    """The inverse CDF and CDF of one marginal, on its truncated support."""

    marginal: Marginal

    def quantile(self, q: np.ndarray) -> np.ndarray:
        """F^-1(q) for q in [0, 1]."""
        q = np.asarray(q, float)
        m = self.marginal
        p = m.params
        if m.dist == "fixed":
            return np.full_like(q, p["value"])
        if m.dist == "uniform":
            return p["low"] + q * (p["high"] - p["low"])
        if m.dist == "normal":
            return self._normal().ppf(q)
        top = rayleigh.cdf(p["high"], scale=p["scale"])
        return np.minimum(rayleigh.ppf(q * top, scale=p["scale"]), p["high"])

    def cdf(self, x: np.ndarray) -> np.ndarray:
        """F(x) on the truncated support (0 below it, 1 above)."""
        x = np.asarray(x, float)
        m = self.marginal
        p = m.params
        if m.dist == "fixed":
            return (x >= p["value"]).astype(float)
        if m.dist == "uniform":
            return np.clip((x - p["low"]) / (p["high"] - p["low"]), 0.0, 1.0)
        if m.dist == "normal":
            return self._normal().cdf(x)
        top = rayleigh.cdf(p["high"], scale=p["scale"])
        return np.clip(rayleigh.cdf(x, scale=p["scale"]) / top, 0.0, 1.0)

    def _normal(self):
        p = self.marginal.params
        a, b = (p["low"] - p["mean"]) / p["sd"], (p["high"] - p["mean"]) / p["sd"]
        return truncnorm(a, b, loc=p["mean"], scale=p["sd"])


def marginals(dispersion: Dispersion) -> dict[str, TruncatedMarginal]:
    return {n: TruncatedMarginal(dispersion.marginals[n]) for n in CONDITION_DIMENSIONS}


def uniform_points(samples: int, seed: int, start: int = 0) -> np.ndarray:
    """Rows ``start .. samples - 1`` of the seed's (N, 8) uniform points (prefix-stable)."""
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise ValueError(f"samples: must be a whole number >= 0, got {samples!r}")
    rng = np.random.Generator(np.random.PCG64(seed))
    width = len(CONDITION_DIMENSIONS)
    rng.bit_generator.advance(start * width)  # one double per draw: skip the rows before start
    return rng.random((max(samples - start, 0), width))


def sample_points(dispersion: Dispersion, samples: int, seed: int = 0, start: int = 0) -> np.ndarray:
    """Landings ``start .. samples - 1`` of the seed, as an (n, 8) array in CONDITION_DIMENSIONS
    order."""
    unit = uniform_points(samples, seed, start)
    out = np.empty_like(unit)
    for j, (name, marginal) in enumerate(marginals(dispersion).items()):
        out[:, j] = marginal.quantile(unit[:, j])
    return out


def sample_conditions(dispersion: Dispersion, samples: int, seed: int = 0, *,
                      duration: float = DEFAULT_DURATION, start: int = 0) -> list[dict]:
    """Landings ``start .. samples - 1`` as condition dicts (the eight dimensions, ``duration``,
    ``name`` "mc_000042" and ``source`` "dispersion"), ready for
    :func:`rlv_mujoco.conditions.run_conditions`."""
    points = sample_points(dispersion, samples, seed, start)
    names = [f"mc_{start + i:06d}" for i in range(len(points))]
    return as_conditions(points, duration, names)


def to_physical(dispersion: Dispersion, u: np.ndarray) -> np.ndarray:
    """Standard normals u (..., n_varied), one per ``dispersion.varied`` dimension in that order,
    to conditions x (..., 8) in CONDITION_DIMENSIONS order: x_j = F_j^-1(Phi(u_j)); the fixed
    dimensions take their value."""
    u = np.asarray(u, float)
    varied = dispersion.varied
    if u.shape[-1:] != (len(varied),):
        raise ValueError(f"u: expected a last axis of {len(varied)} ({', '.join(varied)}), got shape {u.shape}")
    out = np.empty(u.shape[:-1] + (len(CONDITION_DIMENSIONS),))
    for j, (name, marginal) in enumerate(marginals(dispersion).items()):
        if name in varied:
            out[..., j] = marginal.quantile(norm.cdf(u[..., varied.index(name)]))
        else:
            out[..., j] = marginal.marginal.params["value"]
    return out


def to_standard(dispersion: Dispersion, x: np.ndarray) -> np.ndarray:
    """The inverse of :func:`to_physical`: conditions x (..., 8) to standard normals u
    (..., n_varied), u_j = Phi^-1(F_j(x_j)) (infinite at the ends of a bounded support)."""
    x = np.asarray(x, float)
    if x.shape[-1:] != (len(CONDITION_DIMENSIONS),):
        raise ValueError(f"x: expected a last axis of {len(CONDITION_DIMENSIONS)}, got shape {x.shape}")
    table = marginals(dispersion)
    columns = [norm.ppf(table[n].cdf(x[..., CONDITION_DIMENSIONS.index(n)])) for n in dispersion.varied]
    return np.stack(columns, axis=-1) if columns else np.empty(x.shape[:-1] + (0,))


def as_conditions(points: np.ndarray, duration: float = DEFAULT_DURATION,
                  names: Sequence[str] | None = None, source: str = "dispersion") -> list[dict]:
    """(n, 8) condition points as condition dicts for :func:`rlv_mujoco.conditions.run_conditions`."""
    points = np.atleast_2d(np.asarray(points, float))
    names = names if names is not None else [f"point_{i:04d}" for i in range(len(points))]
    return [{**dict(zip(CONDITION_DIMENSIONS, map(float, row))), "duration": float(duration),
             "name": name, "source": source} for row, name in zip(points, names)]
