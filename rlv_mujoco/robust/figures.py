"""The Monte Carlo figure: where the failures happen, and each response against its limit.

Top row: the rank correlation of every condition dimension with every requirement's margin
(the measure that picks the dimensions shown); the landings over the two and the next two most
influential dimensions for the requirement that fails most, failures marked by mode; the failure
rate along the most influential dimension with its Clopper-Pearson intervals. Bottom row: the
distribution of s_max, c_min, a_max and the peak tilt, with the requirement's limit.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..config import CONDITION_DIMENSIONS, Requirements
from .montecarlo import HEADING_DIMENSIONS, MonteCarloResult, feature
from .stats import clopper_pearson
from .verdict import REQUIREMENTS, failure_modes

_MODE_STYLE = {"stroke": ("tab:red", "o"), "clearance": ("tab:purple", "s"),
               "acceleration": ("tab:orange", "^"), "tipover": ("black", "x"), "untrusted": ("tab:brown", "D")}
_MODE_OF_REQUIREMENT = {"stroke": "stroke", "clearance": "clearance", "acceleration": "acceleration",
                        "tilt": "tipover"}
_SCALE = {"s_max": (1e3, "s_max, mm"), "c_min": (1e3, "c_min, mm"), "a_max": (1.0, "a_max, m/s^2"),
          "tilt_max_deg": (1.0, "peak tilt, deg")}


def driving_requirement(result: MonteCarloResult, requirements: Requirements) -> str:
    """The requirement whose failures are most frequent; with none failing, the one with the
    least margin relative to its limit."""
    counts = {name: result.modes[_MODE_OF_REQUIREMENT[name]] for name in REQUIREMENTS}
    if max(counts.values()) > 0:
        return max(counts, key=counts.get)
    relative = {name: run["margin"] / abs(run["limit"]) if run["limit"] else run["margin"]
                for name, run in result.worst_runs.items()}
    return min(relative, key=relative.get) if relative else "stroke"


def ranked_dimensions(result: MonteCarloResult, requirement: str) -> list[str]:
    """Condition dimensions by |rank correlation| with the requirement's margin, largest first."""
    rho = result.influence.get(requirement, {})
    varied = [d for d in CONDITION_DIMENSIONS if rho.get(d) is not None]
    return sorted(varied, key=lambda d: -abs(rho[d]))


def _label(dim: str) -> str:
    return f"{dim} from nearest leg" if dim in HEADING_DIMENSIONS else dim


def _scatter(ax, records, modes: Sequence[tuple[str, ...]], x_dim: str, y_dim: str) -> None:
    ok = [r for r, m in zip(records, modes) if not m]
    ax.scatter(feature(ok, x_dim), feature(ok, y_dim), s=5, color="0.7", label=f"meets ({len(ok)})")
    for mode, (color, marker) in _MODE_STYLE.items():
        hit = [r for r, m in zip(records, modes) if mode in m]
        if hit:
            ax.scatter(feature(hit, x_dim), feature(hit, y_dim), s=18, color=color, marker=marker,
                       label=f"{mode} ({len(hit)})")
    ax.set_xlabel(_label(x_dim))
    ax.set_ylabel(_label(y_dim))
    ax.legend(fontsize=7, loc="best")


def _failure_rate(ax, records, modes, dim: str, bins: int = 8) -> None:
    x = feature(records, dim)
    failed = np.array([bool(m) for m in modes])
    edges = np.linspace(x.min(), x.max(), bins + 1)
    index = np.clip(np.digitize(x, edges) - 1, 0, bins - 1)
    centres, rate, low, high = [], [], [], []
    for b in range(bins):
        n, k = int(np.sum(index == b)), int(np.sum(failed[index == b]))
        if n:
            lo, hi = clopper_pearson(k, n)
            centres.append(0.5 * (edges[b] + edges[b + 1]))
            rate.append(k / n)
            low.append(k / n - lo)
            high.append(hi - k / n)
    ax.errorbar(centres, 100 * np.array(rate), yerr=100 * np.array([low, high]), fmt="o-", capsize=3)
    ax.set_xlabel(_label(dim))
    ax.set_ylabel("landings failing, % (95 % CI)")
    ax.set_ylim(bottom=0)


def plot_montecarlo(result: MonteCarloResult, requirements: Requirements, path: str | Path,
                    title: str | None = None) -> Path:
    """Write the Monte Carlo figure (module docstring) of ``result`` (with its records)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = result.records
    if not records:
        raise ValueError("plot_montecarlo: the result holds no landings")
    modes = [failure_modes(r, requirements) for r in records]
    driver = driving_requirement(result, requirements)
    ranked = ranked_dimensions(result, driver) or list(CONDITION_DIMENSIONS[:4])
    ranked += [d for d in CONDITION_DIMENSIONS if d not in ranked]
    fig, axes = plt.subplots(2, 4, figsize=(18, 8.5), layout="constrained")

    ax = axes[0, 0]
    width = 0.8 / len(REQUIREMENTS)
    y = np.arange(len(CONDITION_DIMENSIONS))
    for i, name in enumerate(REQUIREMENTS):
        rho = [result.influence[name].get(d) or 0.0 for d in CONDITION_DIMENSIONS]
        ax.barh(y + (i - 1.5) * width, rho, height=width, label=f"{name} margin")
    ax.set_yticks(y, [_label(d) for d in CONDITION_DIMENSIONS], fontsize=7)
    ax.invert_yaxis()
    ax.axvline(0.0, color="black", lw=0.8)
    ax.set_xlabel("Spearman rank correlation with the margin")
    ax.legend(fontsize=7)
    _scatter(axes[0, 1], records, modes, ranked[0], ranked[1])
    _scatter(axes[0, 2], records, modes, ranked[2], ranked[3])
    _failure_rate(axes[0, 3], records, modes, ranked[0])
    axes[0, 1].set_title(f"most influential on the {driver} margin", fontsize=9)

    trusted = [r for r, m in zip(records, modes) if "untrusted" not in m]
    for ax, requirement in zip(axes[1], REQUIREMENTS.values()):
        scale, label = _SCALE[requirement.response]
        values = scale * np.array([float(r[requirement.response]) for r in trusted])
        limit = scale * requirement.limit_value(requirements)
        broken = int(np.sum(values > limit if requirement.larger_is_worse else values < limit))
        ax.hist(values, bins=40, color="tab:blue", alpha=0.8)
        ax.axvline(limit, color="tab:red", ls="--", label=f"limit {limit:g}")
        ax.set_xlabel(label)
        ax.set_ylabel("landings")
        ax.set_title(f"{broken} of {len(values)} beyond the limit", fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle(title or (
        f"Monte Carlo: {result.failures} of {result.samples} landings fail, P(fail) = "
        f"{100 * result.p_fail:.2f} % (95 % CI {100 * result.p_fail_low:.2f}-{100 * result.p_fail_high:.2f} %), "
        f"target {100 * result.target:g} %"))
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
