"""Every figure of the project and the study's markdown report.

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas, never through
``pyplot``: no global figure state, no backend switch, and nothing needs a display. The modules
that compute (landing, conditions, droptest, doe, fitting, reproduce) draw nothing themselves:
they hand their results here.

    plot_landing                 one landing against time
    plot_sweep, plot_tipping_boundary   a condition sweep, the tip-over boundary
    plot_droptest                the drop test against measured curves (Figs. 11-13)
    plot_main_effects            DOE sensitivity by levels (Fig. 8)
    plot_predicted_vs_actual     surrogates on fresh designs (Fig. 9)
    plot_pareto_fronts, plot_subject_histories, plot_changes   CO (Figs. 15, 14, 17)
    plot_montecarlo              one design's Monte Carlo over the touchdown dispersion
    study_figures, write_report  the figures and DIR/report.md of a study
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from .errors import RlvError, writable_file
from .responses import response
from .study import (
    ALGORITHMS, ALPHA_MARGIN_DEG, FIT_FIGURE, FRONTS_FIGURE, HISTORIES_FIGURE, MARGIN_RMSE, REPORT,
    changes_figure,
)

if TYPE_CHECKING:  # types only: drawing a figure needs neither MuJoCo nor the optimisers
    from .conditions import SweepResult, TippingBoundary
    from .droptest import DropTestResult
    from .landing import LandingResult
    from .robust.montecarlo import MonteCarloResult
    from .study import AllAtOnce, Optimum, OptimizeStudy, ReproduceSummary, StudyDir, Verification

LEG_COLORS = ("#e41a1c", "#377eb8", "#4daf4a", "#984ea3", "#ff7f00", "#a65628")


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    try:
        fig.savefig(path, dpi=fig.dpi)
    except ValueError as exc:  # e.g. an unknown file extension
        raise RlvError(f"cannot write figure {path}: {exc}") from exc
    return path


# --- landing -------------------------------------------------------------------------------------


def plot_landing(result: "LandingResult", path) -> Path:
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



def plot_comparison(callbacks: LandingResult, native: LandingResult, path) -> Path:
    """One landing by both physics paths on one figure (``rlv compare``): acceleration, strut
    forces, strokes, pad normal forces and clearance, the callback path solid and the native
    model dashed, leg by leg."""
    for result in (callbacks, native):
        if result.trajectory is None:
            raise RlvError("a landing result has no trajectory: simulate it with record=True")
    path = writable_file(path)
    fig = Figure(figsize=(8.0, 11.0), dpi=120, layout="constrained")
    ax_a, ax_f, ax_s, ax_n, ax_c = fig.subplots(5, 1, sharex=True)
    for result, style, label in ((callbacks, "-", "callbacks"), (native, "--", "native")):
        traj = result.trajectory
        ax_a.plot(traj.time, np.linalg.norm(traj.accel, axis=1), style, color="black", lw=1.1, label=label)
        normal = traj.contact_force @ traj.ground_normal
        for i in range(traj.stroke.shape[1]):
            color = LEG_COLORS[i % len(LEG_COLORS)]
            leg = f"{label}, leg {i}"
            ax_f.plot(traj.time, traj.strut_force[:, i] / 1e3, style, color=color, lw=1.0, label=leg)
            ax_s.plot(traj.time, traj.stroke[:, i] * 1e3, style, color=color, lw=1.0, label=leg)
            ax_n.plot(traj.time, normal[:, i] / 1e3, style, color=color, lw=1.0, label=leg)
        ax_c.plot(traj.time, traj.clearance, style, color="black", lw=1.1, label=label)
    ax_a.set_ylabel("CG acceleration (m/s²)")
    ax_f.set_ylabel("strut force (kN)")
    ax_s.set_ylabel("stroke (mm)")
    ax_n.set_ylabel("pad normal force (kN)")
    ax_c.set_ylabel("rim clearance (m)")
    ax_c.set_xlabel("time (s)")
    ax_c.set_xlim(callbacks.trajectory.time[0], callbacks.trajectory.time[-1])
    for ax in (ax_a, ax_f, ax_s, ax_n, ax_c):
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.legend(loc="upper right", fontsize="x-small", ncol=2)

    def change(key: str, scale: float, unit: str, digits: int) -> str:
        a, b = getattr(callbacks, key) * scale, getattr(native, key) * scale
        relative = f" ({100 * (b / a - 1):+.1f} %)" if a else ""
        return f"{key} {a:.{digits}f} -> {b:.{digits}f} {unit}{relative}"

    fig.suptitle(
        f"landing {callbacks.condition}, callbacks (solid) -> native (dashed):\n"
        + ", ".join((change("a_max", 1.0, "m/s²", 2), change("f_max", 1e-3, "kN", 1))) + ",\n"
        + ", ".join((change("s_max", 1e3, "mm", 1), change("c_min", 1.0, "m", 3))),
        fontsize="medium",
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


def study_figures(study: "StudyDir", result: "OptimizeStudy",
                  others: Mapping[str, tuple["Optimum | None", "Verification | None"]],
                  all_at_once: "AllAtOnce | None") -> dict[str, str]:
    """Figs. 15, 14 and 17 of one optimisation into the study directory: the fronts of every
    algorithm DIR holds (``others``: the other algorithms' stored optimum and verification) and
    the all-at-once front, their chosen designs, the subject histories and the changes of the
    chosen design. Returns figure name -> path."""
    fronts, chosen_points, histories = {}, {}, {}
    for name in ALGORITHMS:
        if name == result.algorithm:
            optimum, chosen = result.optimum, result.chosen
        else:
            optimum, verification = others.get(name, (None, None))
            chosen = None if verification is None else verification.chosen_candidate
        if optimum is not None:
            fronts[f"CO {name.upper()}"] = optimum.F
            histories[name.upper()] = optimum.history.to_dict()
        if chosen is not None:
            chosen_points[f"chosen by {name.upper()} (surrogates at the simulated design)"] = chosen.F
    if all_at_once is not None:
        fronts["all-at-once NSGA-II"] = all_at_once.F
    figures = {
        "fronts": str(plot_pareto_fronts(fronts, study.file(FRONTS_FIGURE), chosen=chosen_points or None,
                                         baseline=result.baseline.objectives())),
        "histories": str(plot_subject_histories(histories, study.file(HISTORIES_FIGURE),
                                                epsilon=result.optimum.epsilon)),
    }
    if result.chosen is not None:
        rows = result.comparison.table12
        figures["changes"] = str(plot_changes(
            {r["key"]: r["change_percent"] for r in rows}, study.file(changes_figure(result.algorithm)),
            paper={r["key"]: r["paper_percent"] for r in rows if r["paper_percent"] is not None}))
    return figures


# --- surrogates (the paper's Fig. 9) ------------------------------------------------------------


def plot_predicted_vs_actual(actual: Mapping[str, Any], predicted: Mapping[str, Any], path,
                             units: Mapping[str, str] | None = None, title: str | None = None) -> Path:
    """One panel per response: predicted against actual, the y = x line, RMSE and R^2 in the
    panel title (the paper's Fig. 9)."""
    from .surrogate import accuracy

    names = [n for n in actual if n in predicted]
    if not names:
        raise RlvError("plot_predicted_vs_actual: no response appears in both actual and predicted")
    path = writable_file(path)
    units = units or {}
    n_cols = min(3, len(names))
    n_rows = math.ceil(len(names) / n_cols)
    fig = Figure(figsize=(4.2 * n_cols, 4.0 * n_rows), dpi=120, layout="constrained")
    for index, name in enumerate(names):
        ax = fig.add_subplot(n_rows, n_cols, index + 1)
        truth = np.asarray(actual[name], dtype=float).ravel()
        guess = np.asarray(predicted[name], dtype=float).ravel()
        scores = accuracy(truth, guess)
        keep = np.isfinite(truth) & np.isfinite(guess)
        ax.scatter(truth[keep], guess[keep], s=12, alpha=0.7)
        low = float(min(truth[keep].min(), guess[keep].min()))
        high = float(max(truth[keep].max(), guess[keep].max()))
        pad = 0.03 * (high - low or 1.0)
        ax.plot([low - pad, high + pad], [low - pad, high + pad], "k--", lw=1, label="y = x")
        ax.set_xlim(low - pad, high + pad)
        ax.set_ylim(low - pad, high + pad)
        ax.set_aspect("equal", adjustable="box")
        unit = f" [{units[name]}]" if name in units else ""
        ax.set_xlabel(f"actual {name}{unit}")
        ax.set_ylabel(f"predicted {name}{unit}")
        ax.set_title(f"{name}: RMSE {scores['rmse']:.4g}, R$^2$ {scores['r2']:.4f} (n={scores['n']})", fontsize=9)
        ax.legend(loc="upper left", fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


# --- landing conditions and the drop test -------------------------------------------------------


def plot_sweep(result: "SweepResult", path) -> Path:
    """Each peak response against v_vertical for every run of a condition sweep, coloured by
    v_horizontal; the config's own conditions (cond1, cond2) as labelled stars, the tip-overs
    as red rings."""
    path = writable_file(path)
    ok = [r for r in result.runs if r["error"] is None]
    fig = Figure(figsize=(10, 7.5), dpi=120, layout="constrained")
    axes = fig.subplots(2, 2)
    vv = np.array([r["v_vertical"] for r in ok])
    vh = np.array([r["v_horizontal"] for r in ok])
    points = None
    for ax, key in zip(axes.ravel(), ("a_max", "f_max", "s_max", "c_min")):
        entry = response(key)
        y = np.array([r[key] for r in ok]) * entry.scale
        points = ax.scatter(vv, y, c=vh, s=12, cmap="plasma")
        tipped = [r for r in ok if not r["stable"]]
        if tipped:
            ax.scatter([r["v_vertical"] for r in tipped], [r[key] * entry.scale for r in tipped],
                       s=60, facecolors="none", edgecolors="red", label="tipped over")
            ax.legend(fontsize=8)
        for ref in result.reference:
            if ref["error"] is None:
                ax.scatter([ref["v_vertical"]], [ref[key] * entry.scale], marker="*", s=180, color="black")
                ax.annotate(ref["name"], (ref["v_vertical"], ref[key] * entry.scale),
                            textcoords="offset points", xytext=(6, 4))
        ax.set_xlabel("v_vertical, m/s")
        ax.set_ylabel(f"{key}, {entry.display_unit}")
    if points is not None:
        fig.colorbar(points, ax=axes, label="v_horizontal, m/s")
    fig.suptitle(f"Condition sweep: {len(result.runs)} runs")
    return _save(fig, path)


def plot_tipping_boundary(boundaries: Sequence["TippingBoundary"], path,
                          tipping_limit_deg: float | None = None) -> Path:
    """One panel per boundary: max tilt over the slope-speed grid, tipped runs marked, and the
    critical speed per slope as a line."""
    path = writable_file(path)
    fig = Figure(figsize=(5.2 * len(boundaries), 4.2), dpi=120, layout="constrained")
    axes = fig.subplots(1, len(boundaries), squeeze=False)
    for ax, b in zip(axes[0], boundaries):
        mesh = ax.pcolormesh(b.speeds, b.slopes, np.minimum(b.tilt_max_deg, 90.0), shading="nearest",
                             cmap="viridis", vmin=0, vmax=90)
        tipped = np.argwhere(~b.stable)
        ax.scatter(b.speeds[tipped[:, 1]], b.slopes[tipped[:, 0]], marker="x", color="white", s=18,
                   label="tipped over")
        speed = b.critical_speed
        has = ~np.isnan(speed)
        ax.plot(speed[has], b.slopes[has], "r-o", ms=4, label="smallest tipping speed")
        ax.set_xlabel("horizontal speed, m/s (downhill)")
        ax.set_ylabel("slope, deg")
        ax.set_title(f"heading {b.heading_deg:g} deg, v_vertical {b.v_vertical:g} m/s")
        ax.legend(loc="lower left", fontsize=8)
        fig.colorbar(mesh, ax=ax, label="max tilt, deg")
    if tipping_limit_deg is not None:
        fig.suptitle(f"Tip-over boundary (tilt limit {tipping_limit_deg:g} deg)")
    return _save(fig, path)


def plot_droptest(result: "DropTestResult", path) -> Path:
    """Overlay of simulated and measured (aligned) curves: acceleration, strokes, strut forces
    (the paper's Figs. 11-13), one panel each."""
    path = writable_file(path)
    groups = [("acceleration", "acceleration, m/s^2", 1.0), ("stroke", "stroke, mm", 1e3),
              ("force", "strut force, kN", 1e-3)]
    shown = {row["channel"] for row in result.channels}
    panels = [g for g in groups if any(n.startswith(g[0]) for n in shown)]
    fig = Figure(figsize=(8, 2.8 * len(panels)), dpi=120, layout="tight")
    axes = fig.subplots(len(panels), 1, squeeze=False, sharex=True)
    sim, meas = result.simulated, result.measured
    for ax, (prefix, label, scale) in zip(axes[:, 0], panels):
        for k, name in enumerate(n for n in sorted(shown) if n.startswith(prefix)):
            colour = f"C{k}"
            ax.plot(sim["time"], sim[name] * scale, color=colour, label=f"{name} simulated")
            if meas is not None and name in meas:
                ax.plot(meas["time"] - result.time_shift, meas[name] * scale, color=colour, ls="--",
                        alpha=0.8, label=f"{name} test")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    axes[-1, 0].set_xlabel("time from release, s (simulation clock)")
    title = f"Drop test {result.condition}"
    if meas is not None:
        title += f": test shifted by {-result.time_shift * 1e3:+.1f} ms ({result.align})"
    fig.suptitle(title)
    return _save(fig, path)


# --- DOE sensitivity (the paper's Fig. 8) ---------------------------------------------------------


def plot_main_effects(table: Sequence[Mapping[str, Any]], path, levels_axis: str = "level") -> Path:
    """One panel per response of a main-effect table (rlv_mujoco.doe.sensitivity): the mean
    response per level for every factor."""
    responses = list(dict.fromkeys(row["response"] for row in table))
    if not responses:
        raise RlvError("sensitivity: nothing to plot (no responses with results)")
    path = writable_file(path)
    n = len(responses)
    cols = min(n, 3)
    rows_n = (n + cols - 1) // cols
    fig = Figure(figsize=(4.2 * cols, 3.3 * rows_n), dpi=120, layout="constrained")
    axes = fig.subplots(rows_n, cols, squeeze=False).ravel()
    for ax, name in zip(axes, responses):
        means = []
        for row in (r for r in table if r["response"] == name):
            means = [np.nan if v is None else v for v in row["level_means"]]
            ax.plot(range(1, len(means) + 1), means, marker="o", label=row["factor"])
        ax.set_title(name)
        ax.set_xlabel(levels_axis)
        ax.set_ylabel("mean response")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # not one tick per level of hundreds
        ax.grid(alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    axes[0].legend(fontsize="small")
    return _save(fig, path)


# --- the Monte Carlo of one design (docs/robust.md) --------------------------------------------------
# Top row: the rank correlation of every condition dimension with every requirement's margin (the
# measure that picks the dimensions shown); the landings over the two and the next two most
# influential dimensions for the requirement that fails most, failures marked by mode; the failure
# rate along the most influential dimension with its Clopper-Pearson intervals. Bottom row: the
# distribution of s_max, c_min, a_max and the peak tilt, with the requirement's limit.

_MODE_STYLE = {"stroke": ("tab:red", "o"), "clearance": ("tab:purple", "s"),
               "acceleration": ("tab:orange", "^"), "tipover": ("black", "x"), "untrusted": ("tab:brown", "D")}
_MODE_OF_REQUIREMENT = {"stroke": "stroke", "clearance": "clearance", "acceleration": "acceleration",
                        "tilt": "tipover"}
_SCALE = {"s_max": (1e3, "s_max, mm"), "c_min": (1e3, "c_min, mm"), "a_max": (1.0, "a_max, m/s^2"),
          "tilt_max_deg": (1.0, "peak tilt, deg")}


def driving_requirement(result: "MonteCarloResult", requirements) -> str:
    """The requirement whose failures are most frequent; with none failing, the one with the
    least margin relative to its limit."""
    from .robust.verdict import REQUIREMENTS

    counts = {name: result.modes[_MODE_OF_REQUIREMENT[name]] for name in REQUIREMENTS}
    if max(counts.values()) > 0:
        return max(counts, key=counts.get)
    relative = {name: run["margin"] / abs(run["limit"]) if run["limit"] else run["margin"]
                for name, run in result.worst_runs.items()}
    return min(relative, key=relative.get) if relative else "stroke"


def ranked_dimensions(result: "MonteCarloResult", requirement: str) -> list[str]:
    """Condition dimensions by |rank correlation| with the requirement's margin, largest first."""
    from .config import CONDITION_DIMENSIONS

    rho = result.influence.get(requirement, {})
    varied = [d for d in CONDITION_DIMENSIONS if rho.get(d) is not None]
    return sorted(varied, key=lambda d: -abs(rho[d]))


def _label(dim: str) -> str:
    from .robust.montecarlo import HEADING_DIMENSIONS

    return f"{dim} from nearest leg" if dim in HEADING_DIMENSIONS else dim


def _scatter(ax, records, modes: Sequence[tuple[str, ...]], x_dim: str, y_dim: str) -> None:
    from .robust.montecarlo import feature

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
    from .robust.montecarlo import feature
    from .robust.stats import clopper_pearson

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


def plot_montecarlo(result: "MonteCarloResult", requirements, path: str | Path,
                    title: str | None = None) -> Path:
    """Write the Monte Carlo figure (module docstring) of ``result`` (with its records)."""
    from .config import CONDITION_DIMENSIONS
    from .robust.verdict import REQUIREMENTS, failure_modes

    records = result.records
    if not records:
        raise ValueError("plot_montecarlo: the result holds no landings")
    modes = [failure_modes(r, requirements) for r in records]
    driver = driving_requirement(result, requirements)
    ranked = ranked_dimensions(result, driver) or list(CONDITION_DIMENSIONS[:4])
    ranked += [d for d in CONDITION_DIMENSIONS if d not in ranked]
    fig = Figure(figsize=(18, 8.5), layout="constrained")
    axes = fig.subplots(2, 4)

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
    fig.set_dpi(110)
    return _save(fig, Path(path))


def plot_price_of_robustness(points: Sequence[Mapping[str, Any]], path, *, target: float,
                             design_probability: float, baseline: float, title: str = "") -> Path:
    """The price of robustness: each design's a_max in cond1 (real landing) against its P(fail)
    across the dispersion. ``points``: dicts with label, a_max, kind ("mc": a Monte Carlo's
    estimate k/n with its 95 % Clopper-Pearson interval; "subset": a subset-simulation estimate
    with +-1 coefficient of variation), p, low, high, and an optional group for the colour. A Monte
    Carlo with no failure is drawn as its one-sided bound with an arrow toward zero."""
    fig = Figure(figsize=(7.2, 5.0), layout="constrained")
    ax = fig.subplots()
    floor = 0.05 * min(target, design_probability)
    colours = {"baseline": "0.3", "two-condition": "tab:orange", "search": "tab:blue", "accepted": "tab:green",
               "refused": "tab:red"}
    seen = set()
    for point in points:
        colour = colours.get(point.get("group", ""), "tab:purple")
        label = point.get("legend") if point.get("legend") not in seen else None
        seen.add(point.get("legend"))
        y, p = point["a_max"], point.get("p")
        if point["kind"] == "subset":
            ax.errorbar([p], [y], xerr=[[p - point["low"]], [point["high"] - p]], fmt="D", color=colour,
                        ms=6, capsize=3, label=label)
        elif p:
            ax.errorbar([p], [y], xerr=[[p - max(point["low"], floor)], [point["high"] - p]], fmt="o", color=colour,
                        ms=5, capsize=3, label=label)
        else:  # no failure: the bound, and an arrow toward zero
            ax.plot([point["high"]], [y], marker="<", color=colour, ms=7, label=label, ls="none")
            ax.plot([floor, point["high"]], [y, y], color=colour, lw=0.8, ls=":")
        if point.get("text"):
            ax.annotate(point["text"], (p if p else point["high"], y), textcoords="offset points", xytext=(6, 4),
                        fontsize=7)
    ax.axvline(target, color="tab:red", ls="--", lw=1, label=f"target {100 * target:g} %")
    ax.axvline(design_probability, color="tab:green", ls=":", lw=1,
               label=f"searched for {100 * design_probability:.3g} %")
    ax.axhline(baseline, color="0.5", ls="--", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlim(left=floor)
    ax.set_xlabel("P(fail) across the dispersion (o: Monte Carlo, 95 % CI; D: subset simulation, +-1 c.o.v.)")
    ax.set_ylabel("a_max in cond1 (m/s²)")
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title or "The price of robustness", fontsize=10)
    return _save(fig, Path(path))


# --- a damper's force against its stroke ----------------------------------------------------


def plot_force_stroke(curves: dict, path, title: str = "strut force against stroke") -> Path:
    """Strut force against stroke, one curve per design (the area under a curve, up to its peak
    stroke, is the work its strut absorbs; eta compares it with the rectangle F_max * S_max).

    ``curves``: label -> (stroke (n,), force (n,), eta or None), in time order; each curve is drawn
    in full (compression and rebound) and its rectangle F_max x S_max dotted.
    """
    path = writable_file(path)
    fig = Figure(figsize=(7.2, 4.8), dpi=120, layout="constrained")
    ax = fig.subplots()
    for k, (label, (stroke, force, eta)) in enumerate(curves.items()):
        stroke, force = np.asarray(stroke, float) * 1e3, np.asarray(force, float) / 1e3
        color = LEG_COLORS[k % len(LEG_COLORS)]
        peak = int(np.argmax(stroke))
        text = label if eta is None else f"{label} (eta = {eta:.3f})"
        ax.plot(stroke[: peak + 1], force[: peak + 1], color=color, lw=1.6, label=text)
        ax.plot(stroke[peak:], force[peak:], color=color, lw=0.7, alpha=0.5)
        f_max = force[: peak + 1].max()
        ax.plot([0.0, 0.0, stroke[peak], stroke[peak]], [0.0, f_max, f_max, 0.0], color=color, lw=0.8, ls=":")
    ax.set_xlabel("stroke (mm)")
    ax.set_ylabel("strut force (kN)")
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.legend(fontsize="small", loc="lower right")
    ax.set_title(title)
    return _save(fig, path)


# --- the study's markdown report -------------------------------------------------------------



def markdown_table(header, rows) -> str:
    """A GitHub markdown table (cells already formatted as strings)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _fmt(value, digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    value = float(value)
    if not math.isfinite(value):
        return "-"
    return f"{value:.{digits}g}"


def write_report(out_dir, summary: "ReproduceSummary") -> Path:
    """DIR/report.md: every table and figure of the study (relative image links)."""
    lines: list[str] = ["# Reproduction: landing-leg optimisation (Lei et al. 2022)", ""]
    if summary.quick:
        lines += ["> **QUICK RUN** (`--quick`): small DOE, short validation, small GA budgets, for "
                  "the smoke test. Its numbers are *not* the study's; run without `--quick` for them.",
                  ""]
    s = summary.settings
    lines += [f"Config `{summary.config_source}` (digest {summary.config_digest}), "
              f"{summary.date}, machine {summary.machine['machine']}.",
              f"DOE {s.samples} samples (cond1, cond2); surrogates validated on {s.validate} "
              f"fresh designs; CO {s.co_evals} system evaluations per algorithm (population "
              f"{s.pop_size}), ASA {s.asa_evals} + {s.asa_polish} evaluations per subject "
              f"solve; all-at-once NSGA-II {s.aao_evals} evaluations.", ""]
    if summary.reused:
        lines += [f"Reused from an earlier run: {', '.join(summary.reused)}.", ""]
    lines += _summary_lines(summary) + _surrogate_lines(summary) + _co_lines(summary)
    for study in summary.studies.values():
        lines += _verification_lines(study)
    if summary.robust is not None:
        lines += robust_lines(summary.robust)
    lines += _time_lines(summary)
    path = Path(out_dir) / REPORT
    path.write_text("\n".join(lines))
    return path


def _summary_lines(summary: "ReproduceSummary") -> list[str]:
    """The verdict first: requirements met for real, improvements beside the paper's, IGD."""
    lines = ["## Summary", ""]
    for algorithm, study in summary.studies.items():
        tried = study.verification.tried
        if study.chosen is None:
            lines.append(f"- **{algorithm.upper()}**: no Pareto candidate met every requirement in "
                         f"the real landings ({len(tried)} tried).")
            continue
        changes = ", ".join(
            f"{row['key']} {row['change_percent']:+.2f} % (paper {row['paper_percent']:+.2f} %: "
            f"{'matches or beats' if _versus_paper(row) == 'matches or beats' else 'SHORT'})"
            for row in study.comparison.table12 if row["paper_percent"] is not None)
        lines.append(f"- **{algorithm.upper()}**: the chosen design meets every requirement in the "
                     f"real landings of cond1 and cond2 ({len(tried) - 1} nearer candidate(s) rejected by "
                     f"their real landings first). Against the baseline: {changes}.")
    igd = summary.igd
    lines.append(f"- IGD against the all-at-once front: AMGA {_fmt(igd.get('amga'))}, NSGA-II "
                 f"{_fmt(igd.get('nsga2'))} (AMGA against NSGA-II {_fmt(igd.get('amga_vs_nsga2'))}).")
    return lines + [""]


def _surrogate_lines(summary: "ReproduceSummary") -> list[str]:
    responses = summary.fit.responses or {}
    if not responses:
        return []
    rows = [[name, row.get("kernel", "-"), _fmt(row.get("cv_r2")), _fmt(row.get("cv_rmse")),
             _fmt(row.get("test_r2")), _fmt(row.get("test_rmse"))] for name, row in responses.items()]
    return ["## Surrogates (Table 9)", "",
            markdown_table(["response", "kernel", "CV R²", "CV RMSE", "test R²", "test RMSE"], rows),
            "", f"![predicted vs actual]({FIT_FIGURE})", ""]


def _co_lines(summary: "ReproduceSummary") -> list[str]:
    first = next(iter(summary.studies.values())).optimum
    lines = ["## Collaborative optimisation", ""]
    for condition, row in first.stability.items():
        lines.append(f"- DOE {condition}: {row.ok} successful landings, {row.unstable} unstable.")
    lines += [f"- {note}" for note in first.notes] + [""]
    rows = []
    for algorithm, study in summary.studies.items():
        F = study.optimum.F
        rows.append([f"CO {algorithm.upper()}", str(len(F)),
                     f"{F[:, 0].min():.3f} - {F[:, 0].max():.3f}" if len(F) else "-",
                     f"{F[:, 1].min():.4f} - {F[:, 1].max():.4f}" if len(F) else "-",
                     _fmt(summary.igd[algorithm]), f"{study.optimum.wall_time:.1f}",
                     f"{study.optimum.short_circuits()} / {study.optimum.asa_runs()}"])
    rows.append(["all-at-once NSGA-II", str(summary.all_at_once["n"]), "", "", "-",
                 _fmt(summary.all_at_once["wall_time"], 3), "-"])
    return lines + [
        "AMGA vs NSGA-II at the system level (the paper's Fig. 15), against the all-at-once "
        "front (IGD on objectives normalised by the all-at-once front's range; 0 = the same "
        f"front). IGD of the AMGA front against the NSGA-II front: {_fmt(summary.igd['amga_vs_nsga2'])}.", "",
        markdown_table(["front", "points", "a_max cond1 (m/s²)", "L_max (m)", "IGD vs all-at-once",
                        "wall time (s)", "short circuits / ASA runs"], rows),
        "", f"![Pareto fronts]({FRONTS_FIGURE})", "",
        "Subject convergence (Fig. 14), per window of system evaluations: above, the share "
        "of the system targets each subject accepts as they are (J* <= epsilon); below, their "
        "median and largest J* (0 drawn at 1e-12). The GA's offspring keep straddling the "
        "constraint boundaries where the front lies, so the largest J* stays above epsilon "
        "and the share of the subjects bounding the front stays below 100 %.", "",
        f"![subject histories]({HISTORIES_FIGURE})", ""]


def _verification_lines(study: "OptimizeStudy") -> list[str]:
    lines = [f"## Verification of the {study.algorithm.upper()} optimum", "",
             "Candidates in order of distance to the ideal point (normalised objectives). Each "
             "CO target is first turned into the nearest design meeting every subject's "
             f"constraints at once, surrogate constraints backed off by {MARGIN_RMSE:g} x their "
             f"test RMSE and alpha by {ALPHA_MARGIN_DEG} deg (a relaxed CO target is only within "
             "sqrt(epsilon) of consistency, on the constraint boundary); that design is "
             "simulated.", ""]
    if study.verification.from_infeasible_targets:
        lines += ["No CO point met J* <= epsilon for every subject: the candidates below are the "
                  "final system points whatever their J*.", ""]
    for candidate in study.verification.tried:
        moved = "" if candidate.moved is None else f" (design {candidate.moved:.4f} from the CO target, scaled)"
        verdict = "meets every requirement" if candidate.ok else "fails " + ", ".join(
            f"{k} ({_fmt(candidate.checks[k].value)} vs limit {_fmt(candidate.checks[k].limit)})"
            for k in candidate.failed)
        lines.append(f"- candidate {candidate.index}{moved}: real landings: {verdict}")
    lines.append("")
    if study.chosen is None:
        return lines + ["**No candidate met every requirement in the real runs.**", ""]
    table = study.comparison
    return lines + [
        markdown_table(["requirement", "real value", "limit", "met"],
                       [[k, _fmt(c.value), _fmt(c.limit), "yes" if c.ok else "**no**"]
                        for k, c in study.chosen.checks.items()]), "",
        "Surrogate vs real for the chosen design (Table 13):", "",
        markdown_table(["response", "unit", "surrogate", "real", "error (%)"],
                       [[r["name"], r["unit"], _fmt(r["surrogate"]), _fmt(r["real"]),
                         f"{r['error_percent']:+.2f}"] for r in table.table13]), "",
        "Design parameters, baseline vs optimum:", "",
        markdown_table(["parameter", "baseline", "optimum", "change (%)"],
                       [[r["name"], _fmt(r["baseline"], 5), _fmt(r["optimum"], 5),
                         f"{r['change_percent']:+.2f}"] for r in table.parameters]), "",
        "Responses, baseline vs optimum (Table 12; real landings for both):", "",
        markdown_table(["response", "baseline", "optimum", "change (%)", "paper (%)", "vs paper"],
                       [[r["label"], _fmt(r["baseline"]), _fmt(r["optimum"]), f"{r['change_percent']:+.2f}",
                         "-" if r["paper_percent"] is None else f"{r['paper_percent']:+.2f}",
                         _versus_paper(r)] for r in table.table12]), "",
        f"![changes]({changes_figure(study.algorithm)})", ""]


def _time_lines(summary: "ReproduceSummary") -> list[str]:
    t, computed = summary.timings, summary.computed_times
    return ["## Time", "", "Wall time of each step in this run (a reused step costs only its "
            "reading) and when it was computed (this run or an earlier one; the DOE summed over "
            "the runs that evaluated samples, unknown when another command ran it).", "",
            markdown_table(["step", "this run (s)", "when computed (s)"],
                           [[k, f"{v:.1f}", _fmt(computed.get(k), 4)] for k, v in t.items()]), ""]


def _versus_paper(row: Mapping) -> str:
    paper = row.get("paper_percent")
    if paper is None or row.get("change_percent") is None:
        return ""
    better = row["change_percent"] >= paper if paper > 0 else row["change_percent"] <= paper
    return "matches or beats" if better else "**short of it**"

# --- the robust stage's section --------------------------------------------------------------------

ROBUST_FIGURES = {"price": "robust_price.png", "baseline": "robust_mc_baseline.png",
                  "start": "robust_mc_two_condition.png", "robust": "robust_mc_robust.png"}


def _percent_text(row: Mapping, key: str) -> str:
    value, change = row.get(key), row.get(f"{key}_change")
    if value is None:
        return "-"
    return f"{_fmt(value)} ({change:+.2f} %)" if change is not None and row["label"] != "baseline" else _fmt(value)


def _estimate_text(row: Mapping) -> str:
    if row.get("p_fail_estimate") is None:
        return "-"
    return f"{100 * row['p_fail_estimate']:.3g} % (c.o.v. {row['p_fail_cov']:.2f}, {row['estimate_landings']} landings)"


def _robust_table(rows: Sequence[Mapping]) -> str:
    body = []
    for row in rows:
        modes = ", ".join(f"{k} {v}" for k, v in row["modes"].items()) or "none"
        body.append([
            row["label"], f"{row['failures']} / {row['samples']} (seed {row['seed']})",
            f"{100 * row['p_fail']:.2f} % ({100 * row['p_fail_low']:.2f}-{100 * row['p_fail_high']:.2f} %)",
            f"{100 * row['p_fail_upper']:.3f} %", "yes" if row["meets_target"] else "**no**", _estimate_text(row),
            modes, _percent_text(row, "a_max"),
            _percent_text({**row, "f_max": None if row["f_max"] is None else row["f_max"] / 1e3}, "f_max"),
            _percent_text(row, "L_max"), _percent_text(row, "e"),
            f"{_fmt(1e3 * row['s_max_cond1'])} / {_fmt(1e3 * row['s_max_cond2'])}" if row["s_max_cond1"] else "-",
            _fmt(row["c_min_cond2"]), _fmt(row["alpha_deg"]),
            _fmt(None if row["worst_stroke"] is None else 1e3 * row["worst_stroke"])])
    return markdown_table(["design", "failures / landings", "P(fail) (95 % CI)", "one-sided 95 % bound",
                           "meets", "P(fail) by subset simulation", "modes", "a_max cond1 (m/s²)",
                           "f_max cond1 (kN)", "L_max (m)", "e (m)", "s_max cond1 / cond2 (mm)", "c_min cond2 (m)",
                           "alpha (deg)", "worst stroke in the MC (mm)"], body)


def _search_rows(result) -> list[list[str]]:
    rows = []
    for search in result.searches:
        for rnd in search["rounds"]:
            best = rnd["best"]
            rows.append([search["start"], f"{100 * search['p_design']:.3g} %", str(rnd["round"]),
                         f"{rnd['start_quantile']:+.4f}", str(rnd["evaluations"]),
                         "-" if best is None else _fmt(best["a_max"]),
                         "-" if best is None else _fmt(best["l_max"]),
                         "-" if rnd["full_quantile"] is None else f"{rnd['full_quantile']:+.4f}",
                         "-" if rnd["full_failures"] is None else str(rnd["full_failures"])])
    return rows


def robust_lines(result) -> list[str]:
    """The report's robust-design section (docs/robust.md): the three designs side by side, the
    price of robustness against the paper's four improvements, the searches and the acceptance."""
    from .robust_design import STOPS, comparison_rows
    from .reproduce import PAPER_CHANGES

    rows = comparison_rows(result)
    acc = result.final.montecarlo
    search = result.settings["search"]
    lines = ["## Robust design across the touchdown dispersion", "",
             f"Target: P(fail) <= {100 * result.target:g} % ([requirements] failure_probability_max), met "
             "when the one-sided 95 % Clopper-Pearson bound of real landings drawn from [dispersion] is at "
             f"or below it. The search holds the {100 * result.design_probability:.3g} % quantile of the landing "
             f"margin >= 0 (a generalised Pareto tail fitted to each design's {search['tail']} worst of "
             f"{search['landings']} common touchdowns, seed {search['seed']}), so that {acc['samples']} fresh "
             f"landings accept its design with probability {result.settings['power']:g} (docs/robust.md): "
             f"{STOPS[result.stop]}.", "", _robust_table(rows), ""]
    final, base = rows[-1], rows[0]
    costs = ", ".join(f"{key} {final[f'{key}_change']:+.2f} % (paper {paper:+.2f} %)"
                      for key, paper in PAPER_CHANGES.items() if final.get(f"{key}_change") is not None)
    verdict = "**accepted**" if result.accepted else "**NOT accepted: no robust optimum**"
    lines += [f"The final design ({result.final.label}) on {acc['samples']} fresh landings (seed {acc['seed']}): "
              f"{acc['failures']} fail, one-sided 95 % bound {100 * acc['p_fail_upper']:.3f} %: {verdict}. "
              f"Against the baseline: {costs}. Landings spent: "
              + ", ".join(f"{k} {v}" for k, v in result.landings.items()) + f"; {result.wall_time:.0f} s.", ""]
    if base.get("p_fail_estimate") is not None:
        lines += [f"The baseline's P(fail): {100 * base['p_fail']:.2f} % by plain Monte Carlo (95 % CI "
                  f"{100 * base['p_fail_low']:.2f}-{100 * base['p_fail_high']:.2f} %), "
                  f"{_estimate_text(base)} by subset simulation.", ""]
    method = "COBYLA" if search.get("method") == "cobyla" else "CMA-ES"
    tie = min((math.inf if s.get("tie_gap") is None else s["tie_gap"] for s in result.searches), default=math.inf)
    lines += [f"The search's rounds (each: {method} on the start design's tail set; its best design's quantile on "
              "the tail set and on all the common touchdowns"
              + (f"; the smallest gap between two values any choice compared: {tie:.3g}" if math.isfinite(tie) else "")
              + "):", "",
              markdown_table(["start", "P(fail) held", "round", "start's quantile", "designs judged",
                              "best a_max (m/s²)", "best L_max (m)", "quantile on all", "failures on all"],
                             _search_rows(result)), "",
              f"![price of robustness]({ROBUST_FIGURES['price']})", ""]
    lines += ["", "Where each design fails across the dispersion (rank correlations, failures over the most "
              "influential dimensions, each response against its limit):", ""]
    lines += [f"![{name}]({ROBUST_FIGURES[name]})" for name in ("baseline", "start", "robust")]
    return lines + [""]


def _condition_text(name: str, table: Mapping) -> str:
    """One landing condition in full (every dimension: it can be landed again from the report)."""
    return (f"{name}: v {table['v_vertical']:.3f} m/s, drift {table['v_horizontal']:.3f} m/s toward "
            f"{table['heading_deg']:.1f} deg, slope {table['slope_deg']:.2f} deg toward {table['slope_heading_deg']:.1f} "
            f"deg, pitch {table['pitch_deg']:.2f} deg toward {table['pitch_heading_deg']:.1f} deg, friction "
            f"x{table['friction_scale']:.3f}")


def _mc_point(mc: Mapping, a_max: float, group: str, legend: str, text: str = "") -> dict:
    return {"kind": "mc", "a_max": a_max, "p": mc["p_fail"] if mc["failures"] else None, "low": mc["p_fail_low"],
            "high": mc["p_fail_high"] if mc["failures"] else mc["p_fail_upper"], "group": group, "legend": legend,
            "text": text}


def _subset_point(est: Mapping, a_max: float, group: str, legend: str) -> dict | None:
    if not est or not est.get("p_fail"):
        return None
    p, cov = est["p_fail"], est["cov"]
    return {"kind": "subset", "a_max": a_max, "p": p, "low": p / (1 + cov), "high": p * (1 + cov), "group": group,
            "legend": legend}


def price_points(result) -> list[dict]:
    """The points of the price-of-robustness figure (:func:`plot_price_of_robustness`)."""
    from .robust.stats import clopper_pearson, upper_bound

    base_a = result.baseline.landings["cond1"]["a_max"]
    points = [_mc_point(result.baseline.montecarlo, base_a, "baseline", "baseline", "baseline"),
              _subset_point(result.baseline.estimate, base_a, "baseline", "baseline, subset simulation")]
    if result.start.montecarlo:
        points.append(_mc_point(result.start.montecarlo, result.start.landings["cond1"]["a_max"], "two-condition",
                                "two-condition optimum", "two-condition"))
    total = int(result.settings["search"]["landings"])
    for search in result.searches:
        for rnd in search["rounds"]:
            if rnd["best"] is None or rnd["full_failures"] is None:
                continue
            k = int(rnd["full_failures"])
            low, high = clopper_pearson(k, total)
            points.append({"kind": "mc", "a_max": rnd["best"]["a_max"], "p": k / total if k else None, "low": low,
                           "high": high if k else upper_bound(0, total), "group": "search",
                           "legend": "search rounds (on its common touchdowns)", "text": f"r{rnd['round']}"})
    for attempt in result.attempts:
        accepted = attempt.acceptance["meets_target"]
        points.append(_mc_point(attempt.acceptance, attempt.evaluation["a_max"], "accepted" if accepted else "refused",
                                "acceptance (fresh landings)" if accepted else "refused (fresh landings)"))
    points.append(_subset_point(result.final.estimate, result.final.landings["cond1"]["a_max"],
                                "accepted" if result.accepted else "refused", "final design, subset simulation"))
    return [p for p in points if p is not None]


def robust_figures(directory, result, montecarlos: Mapping[str, Any]) -> dict[str, str]:
    """The robust stage's figures in ``directory``: the price of robustness, and the Monte Carlo
    figure of each design in ``montecarlos`` (label -> MonteCarloResult with its landings)."""
    directory = Path(directory)
    out = {"price": str(plot_price_of_robustness(
        price_points(result), directory / ROBUST_FIGURES["price"], target=result.target,
        design_probability=result.design_probability, baseline=result.baseline.landings["cond1"]["a_max"]))}
    for name, (mc, requirements, title) in montecarlos.items():
        out[name] = str(plot_montecarlo(mc, requirements, directory / ROBUST_FIGURES[name], title=title))
    return out
