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