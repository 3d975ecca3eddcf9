"""Figures (matplotlib) for reports; later also the optimisation report.

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas, never through
``pyplot``: no global figure state, no backend switch, and nothing needs a display.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .errors import RlvError, writable_file
from .landing import LandingResult

LEG_COLORS = ("#e41a1c", "#377eb8", "#4daf4a", "#984ea3", "#ff7f00", "#a65628")


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    try:
        fig.savefig(path, dpi=fig.dpi)
    except ValueError as exc:  # e.g. an unknown file extension
        raise RlvError(f"cannot write figure {path}: {exc}") from exc
    return path


# --- landing -------------------------------------------------------------------------------------


def plot_landing(result: LandingResult, path) -> Path:
    """Acceleration, strut forces, strokes and clearance against time, saved to ``path`` (PNG, PDF, SVG).

    Peaks (a_max, f_max, s_max, c_min) are marked on their curves and quoted in the title.
    """
    traj = result.trajectory
    if traj is None:
        raise RlvError("the landing result has no trajectory: simulate it with record=True")
    path = writable_file(path)
    t = traj.time
    legs = traj.stroke.shape[1]
    accel = np.linalg.norm(traj.accel, axis=1)

    fig = Figure(figsize=(8.0, 9.0), dpi=120, layout="constrained")
    ax_a, ax_f, ax_s, ax_c = fig.subplots(4, 1, sharex=True)

    ax_a.plot(t, accel, color="black", lw=1.2, label="|a|")
    for k, (name, color) in enumerate(zip("xyz", ("#e41a1c", "#4daf4a", "#377eb8"))):
        ax_a.plot(t, traj.accel[:, k], color=color, lw=0.8, alpha=0.8, label=f"a_{name}")
    ax_a.plot(result.t_a_max, result.a_max, "o", color="black", ms=4)
    ax_a.set_ylabel("CG acceleration (m/s²)")

    for i in range(legs):
        color = LEG_COLORS[i % len(LEG_COLORS)]
        ax_f.plot(t, traj.strut_force[:, i] / 1e3, color=color, lw=1.0, label=f"leg {i}")
        ax_s.plot(t, traj.stroke[:, i] * 1e3, color=color, lw=1.0, label=f"leg {i}")
    ax_f.plot(result.t_f_max, result.f_max / 1e3, "o", color="black", ms=4)
    ax_s.plot(result.t_s_max, result.s_max * 1e3, "o", color="black", ms=4)
    ax_f.set_ylabel("strut force (kN)")
    ax_s.set_ylabel("stroke (mm)")

    ax_c.plot(t, traj.clearance, color="black", lw=1.2, label="rim clearance")
    ax_c.plot(result.t_c_min, result.c_min, "o", color="black", ms=4)
    ax_c.set_ylabel("clearance (m)")
    ax_c.set_xlabel("time (s)")
    ax_c.set_xlim(t[0], t[-1])

    for ax in (ax_a, ax_f, ax_s, ax_c):
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.legend(loc="upper right", fontsize="small", ncol=4 if ax is ax_a else 2)
    fig.suptitle(
        f"landing {result.condition}: a_max = {result.a_max:.2f} m/s², f_max = {result.f_max / 1e3:.1f} kN,\n"
        f"s_max = {result.s_max * 1e3:.1f} mm, c_min = {result.c_min:.3f} m, "
        f"tilt_max = {result.tilt_max_deg:.2f} deg{'' if result.stable else ' (UNSTABLE)'}"
    )
    return _save(fig, path)


# --- optimisation (docs/method.md section 8: Figs. 14, 15, 17) ---------------------------------------


def plot_pareto_fronts(fronts: dict, path, *, labels=("a_max cond1 (m/s²)", "L_max (m)"),
                       chosen=None, baseline=None, chosen_label: str = "chosen (surrogate)") -> Path:
    """Pareto fronts in the first two objectives (the paper's Fig. 15: AMGA vs NSGA-II).

    ``fronts``: name -> F array (n, >= 2); ``baseline``: optional (f1, f2); ``chosen``: optional
    (f1, f2), or a dict label -> (f1, f2).
    """
    path = writable_file(path)
    fig = Figure(figsize=(6.4, 4.8), dpi=120, layout="constrained")
    ax = fig.subplots()
    markers = ("o", "s", "^", "D", "v")
    for k, (name, F) in enumerate(fronts.items()):
        F = np.atleast_2d(np.asarray(F, float))
        if F.size == 0:
            continue
        order = np.argsort(F[:, 0])
        ax.plot(F[order, 0], F[order, 1], marker=markers[k % len(markers)], ms=4, lw=0.8,
                alpha=0.8, label=f"{name} ({len(F)} points)")
    if baseline is not None:
        ax.plot(*baseline[:2], "k*", ms=12, label="baseline (real landing)")
    if chosen is not None:
        # one point, or {label: point} for several (e.g. one per algorithm)
        points = chosen if isinstance(chosen, dict) else {chosen_label: chosen}
        for k, (label, point) in enumerate(points.items()):
            ax.plot(*np.asarray(point, float)[:2], "*", color=("red", "magenta", "brown")[k % 3],
                    ms=14, mec="black", mew=0.5, label=label)
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.legend(fontsize="small")
    ax.set_title("Pareto fronts on the surrogates")
    return _save(fig, path)


def plot_subject_histories(histories: dict, path, epsilon: float | None = None,
                           n_bins: int = 40) -> Path:
    """Subject convergence (the paper's Fig. 14), per subject, in windows of system evaluations
    (so AMGA's small generations and NSGA-II's large ones read alike): above, the share of the
    window's system targets the subject accepts (J_i* <= epsilon), which climbs as the system GA
    converges; below, the median and the largest J_i* of the window against epsilon. Targets on
    the converged front straddle the constraint boundary, so the largest J* stays above epsilon.

    ``histories``: run name -> CoResult.to_dict()["history"] (subject_names, n_eval, j_median,
    j_max, and consistent: a history written before it was recorded has no upper row).
    """
    path = writable_file(path)
    first = next(iter(histories.values()))
    names = first["subject_names"]
    with_share = all("consistent" in h for h in histories.values())
    fig = Figure(figsize=(4.0 * len(names), 5.6 if with_share else 3.6), dpi=120, layout="constrained")
    grid = np.asarray(fig.subplots(2 if with_share else 1, len(names), sharex=True, sharey="row",
                                   squeeze=False))
    share_axes, j_axes = (grid[0], grid[1]) if with_share else (None, grid[0])
    floor = 1e-12  # J = 0 (a consistent target) drawn at the floor of the log axis
    for run, (label, history) in enumerate(histories.items()):
        n_eval = np.asarray(history["n_eval"], float)
        if n_eval.size == 0:
            continue
        batch = np.diff(np.concatenate([[0.0], n_eval]))  # targets per generation
        series = {key: np.asarray(history[key], float).reshape(len(n_eval), -1)
                  for key in ("j_median", "j_max", "consistent") if key in history}
        edges = np.linspace(0.0, n_eval.max(), max(2, min(n_bins, n_eval.size)) + 1)
        which = np.clip(np.searchsorted(edges, n_eval, side="left") - 1, 0, len(edges) - 2)
        centres, share, middle, high = [], [], [], []
        for b in range(len(edges) - 1):
            rows = which == b
            if rows.any():
                centres.append(edges[b + 1])
                middle.append(np.median(series["j_median"][rows], axis=0))
                high.append(series["j_max"][rows].max(axis=0))
                if with_share:
                    weights = batch[rows] / batch[rows].sum()
                    share.append(weights @ series["consistent"][rows])
        middle, high = (np.maximum(np.array(v), floor) for v in (middle, high))
        color = LEG_COLORS[run % len(LEG_COLORS)]
        for i, ax in enumerate(j_axes):
            ax.semilogy(centres, middle[:, i], color=color, lw=1.4, label=f"{label}: median J*")
            ax.semilogy(centres, high[:, i], color=color, lw=0.8, ls=":", label=f"{label}: largest J*")
        if with_share:
            share = 100.0 * np.array(share)
            for i, ax in enumerate(share_axes):
                ax.plot(centres, share[:, i], color=color, lw=1.4, marker=".", ms=3, label=label)
    for i, ax in enumerate(j_axes):
        if epsilon is not None:
            ax.axhline(epsilon, color="black", lw=0.8, ls="--", label="epsilon")
        ax.set_xlabel("system evaluations")
        ax.grid(True, lw=0.4, alpha=0.6)
    j_axes[0].set_ylabel("J* of the targets (1e-12 = 0)")
    j_axes[-1].legend(fontsize="x-small")
    top = share_axes if with_share else j_axes
    for i, ax in enumerate(top):
        ax.set_title(names[i])
    if with_share:
        for ax in share_axes:
            ax.set_ylim(0, 100)
            ax.grid(True, lw=0.4, alpha=0.6)
        share_axes[0].set_ylabel("targets accepted, J* <= epsilon (%)")
        share_axes[-1].legend(fontsize="x-small")
    return _save(fig, path)


def plot_changes(changes: dict, path, paper: dict | None = None) -> Path:
    """Percentage changes, optimum vs baseline (the paper's Fig. 17): ``changes`` name -> %,
    ``paper`` name -> the paper's % where it reports one."""
    path = writable_file(path)
    names = list(changes)
    fig = Figure(figsize=(7.2, 4.0), dpi=120, layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(names))
    width = 0.4 if paper else 0.6
    ax.bar(x - (width / 2 if paper else 0), [changes[n] for n in names], width, label="this run",
           color="#377eb8")
    if paper:
        ax.bar(x + width / 2, [paper.get(n, np.nan) for n in names], width, label="paper",
               color="#ff7f00")
    ax.axhline(0.0, color="black", lw=0.6)
    ax.set_xticks(x, names)
    ax.set_ylabel("change from baseline (%)")
    ax.grid(True, axis="y", lw=0.4, alpha=0.6)
    ax.legend(fontsize="small")
    ax.set_title("optimum vs baseline")
    return _save(fig, path)


def markdown_table(header, rows) -> str:
    """A GitHub markdown table (cells already formatted as strings)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)
