"""A study's report and figures: DIR/report.md from the typed results (every table of the paper's
reproduction and of the robust stage) and the figures of a study's steps, drawn by the
pipeline and the CLI after the steps return (the steps draw nothing).

    write_report              DIR/report.md from a ReproduceSummary
    draw_fit_figure           Fig. 9 of a fit (fit_predicted_vs_actual.png)
    draw_optimize_figures     Figs. 15, 14 and 17 of one algorithm's CO and verification
    draw_robust_figures       the price of robustness and each design's Monte Carlo
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..figures import (
    plot_changes, plot_montecarlo, plot_pareto_fronts, plot_predicted_vs_actual, plot_price_of_robustness,
    plot_subject_histories,
)
from ..responses import response
from ..robust.stats import clopper_pearson, upper_bound
from .directory import StudyDir
from .fit import FitReport
from .results import (
    ALGORITHMS, ALL_AT_ONCE, ALPHA_MARGIN_DEG, Comparison, FIT_FIGURE, FRONTS_FIGURE, HISTORIES_FIGURE, MARGIN_RMSE,
    PAPER_CHANGES, REPORT, STOPS, AllAtOnce, Optimum, OptimizeStudy, ReproduceSummary, RobustSettings, RobustStudy,
    Verification, changes_figure, optimum_file, verification_file,
)
from .robust import comparison_rows, stage_montecarlos

__all__ = ["write_report", "markdown_table", "table12_markdown", "robust_lines", "price_points", "draw_fit_figure",
           "draw_optimize_figures", "draw_robust_figures", "ROBUST_FIGURES"]


# --- figures of the steps ----------------------------------------------------------------------------


def draw_fit_figure(report: FitReport) -> str | None:
    """The surrogates against the fresh designs' real landings (Fig. 9) at the path fit.json
    names; None when the fit had no validation."""
    target = report.paths.get("figure")
    if target is None or not report.actual:
        return None
    validation = report.validation
    units = {name: response(name).unit for name in report.actual}
    title = f"Surrogates of {Path(report.doe_dir).name}: {validation['n']} fresh designs (seed {validation['seed']})"
    return str(plot_predicted_vs_actual(report.actual, report.predicted, target, units=units, title=title))


def draw_optimize_figures(study: StudyDir, result: OptimizeStudy) -> OptimizeStudy:
    """Figs. 15, 14 and 17 of ``result`` into the study directory (the other algorithm's front
    is drawn too if DIR holds it); ``result.figures`` and ``result.baseline_objectives`` set."""
    others = {name: (study.read(optimum_name, Optimum), study.read(verification_name, Verification))
              for name, optimum_name, verification_name in _stored_steps(result.algorithm)}
    result.figures = study_figures(study, result, others, study.read(ALL_AT_ONCE, AllAtOnce))
    result.baseline_objectives = result.baseline.objectives()
    return result


def _stored_steps(algorithm: str) -> list[tuple[str, str, str]]:
    return [(name, optimum_file(name), verification_file(name)) for name in ALGORITHMS if name != algorithm]


def study_figures(study: StudyDir, result: OptimizeStudy,
                  others: Mapping[str, tuple[Optimum | None, Verification | None]],
                  all_at_once: AllAtOnce | None) -> dict[str, str]:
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


def draw_robust_figures(doe_dir: str | Path, robust: RobustSettings, result: RobustStudy) -> dict[str, str]:
    """The robust stage's figures in DIR: the price of robustness and the Monte Carlo figure of
    the baseline, the two-condition optimum and the final design (their stores read back)."""
    requirements = StudyDir(doe_dir).config().requirements
    montecarlos = {name: (mc, requirements, f"{label}: {mc.failures} of {mc.samples} landings fail "
                          f"(one-sided 95 % bound {100 * mc.p_fail_upper:.2f} %, target {100 * mc.target:g} %)")
                   for name, (mc, label) in stage_montecarlos(doe_dir, robust, result).items()}
    return robust_figures(doe_dir, result, montecarlos)


# --- the markdown report -----------------------------------------------------------------------------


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


def write_report(out_dir, summary: ReproduceSummary) -> Path:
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


def _summary_lines(summary: ReproduceSummary) -> list[str]:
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


def _surrogate_lines(summary: ReproduceSummary) -> list[str]:
    responses = summary.fit.responses or {}
    if not responses:
        return []
    rows = [[name, row.get("kernel", "-"), _fmt(row.get("cv_r2")), _fmt(row.get("cv_rmse")),
             _fmt(row.get("test_r2")), _fmt(row.get("test_rmse"))] for name, row in responses.items()]
    return ["## Surrogates (Table 9)", "",
            markdown_table(["response", "kernel", "CV R²", "CV RMSE", "test R²", "test RMSE"], rows),
            "", f"![predicted vs actual]({FIT_FIGURE})", ""]


def _co_lines(summary: ReproduceSummary) -> list[str]:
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


def _verification_lines(study: OptimizeStudy) -> list[str]:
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
        table12_markdown(table), "",
        f"![changes]({changes_figure(study.algorithm)})", ""]


def table12_markdown(table: Comparison) -> str:
    """Table 12 of a comparison: every compared response, baseline against optimum, beside the
    paper's change where it gives one."""
    return markdown_table(["response", "baseline", "optimum", "change (%)", "paper (%)", "vs paper"],
                          [[r["label"], _fmt(r["baseline"]), _fmt(r["optimum"]), f"{r['change_percent']:+.2f}",
                            "-" if r["paper_percent"] is None else f"{r['paper_percent']:+.2f}",
                            _versus_paper(r)] for r in table.table12])


def _time_lines(summary: ReproduceSummary) -> list[str]:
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


def _search_rows(result: RobustStudy) -> list[list[str]]:
    rows = []
    for search in result.searches:
        for rnd in search.result.rounds:
            best = rnd.best
            rows.append([search.start, f"{100 * search.p_design:.3g} %", str(rnd.round),
                         f"{rnd.start_quantile:+.4f}", str(rnd.evaluations),
                         "-" if best is None else _fmt(best.a_max),
                         "-" if best is None else _fmt(best.l_max),
                         "-" if rnd.full_quantile is None else f"{rnd.full_quantile:+.4f}",
                         "-" if rnd.full_failures is None else str(rnd.full_failures)])
    return rows


_TAIL_NAMES = {"gpd": "generalised Pareto", "exponential": "exponential"}


def robust_lines(result: RobustStudy) -> list[str]:
    """The report's robust-design section (docs/robust.md): the three designs side by side, the
    price of robustness against the paper's four improvements, the searches and the acceptance."""
    rows = comparison_rows(result)
    acc = result.final.montecarlo
    search = result.settings["search"]
    lines = ["## Robust design across the touchdown dispersion", "",
             f"Target: P(fail) <= {100 * result.target:g} % ([requirements] failure_probability_max), met "
             "when the one-sided 95 % Clopper-Pearson bound of real landings drawn from [dispersion] is at "
             f"or below it. The search holds the {100 * result.design_probability:.3g} % quantile of the landing "
             f"margin >= 0 (a {_TAIL_NAMES.get(search.get('tail_fit'), 'fitted')} tail fitted to each design's "
             f"{search['tail']} worst of {search['landings']} common touchdowns, seed {search['seed']}), so that {acc['samples']} fresh "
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
    tie = min((math.inf if s.result.tie_gap is None else s.result.tie_gap for s in result.searches), default=math.inf)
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


def price_points(result: RobustStudy) -> list[dict]:
    """The points of the price-of-robustness figure (:func:`plot_price_of_robustness`)."""
    base_a = result.baseline.landings["cond1"]["a_max"]
    points = [_mc_point(result.baseline.montecarlo, base_a, "baseline", "baseline", "baseline"),
              _subset_point(result.baseline.estimate, base_a, "baseline", "baseline, subset simulation")]
    if result.start.montecarlo:
        points.append(_mc_point(result.start.montecarlo, result.start.landings["cond1"]["a_max"], "two-condition",
                                "two-condition optimum", "two-condition"))
    total = int(result.settings["search"]["landings"])
    for i, search in enumerate(result.searches):
        prefix = f"s{i + 1}" if len(result.searches) > 1 else ""  # which search, when the stage ran several
        for rnd in search.result.rounds:
            if rnd.best is None or rnd.full_failures is None:
                continue
            k = int(rnd.full_failures)
            low, high = clopper_pearson(k, total)
            points.append({"kind": "mc", "a_max": rnd.best.a_max, "p": k / total if k else None, "low": low,
                           "high": high if k else upper_bound(0, total), "group": "search",
                           "legend": "search rounds (on its common touchdowns)",
                           "text": f"{prefix}r{rnd.round}"})
    for attempt in result.attempts:
        accepted = attempt.acceptance["meets_target"]
        points.append(_mc_point(attempt.acceptance, attempt.evaluation.a_max, "accepted" if accepted else "refused",
                                "acceptance (fresh landings)" if accepted else "refused (fresh landings)"))
    points.append(_subset_point(result.final.estimate, result.final.landings["cond1"]["a_max"],
                                "accepted" if result.accepted else "refused", "final design, subset simulation"))
    return [p for p in points if p is not None]


def robust_figures(directory, result: RobustStudy, montecarlos: Mapping[str, Any]) -> dict[str, str]:
    """The robust stage's figures in ``directory``: the price of robustness, and the Monte Carlo
    figure of each design in ``montecarlos`` (label -> MonteCarloResult with its landings)."""
    directory = Path(directory)
    out = {"price": str(plot_price_of_robustness(
        price_points(result), directory / ROBUST_FIGURES["price"], target=result.target,
        design_probability=result.design_probability, baseline=result.baseline.landings["cond1"]["a_max"]))}
    for name, (mc, requirements, title) in montecarlos.items():
        out[name] = str(plot_montecarlo(mc, requirements, directory / ROBUST_FIGURES[name], title=title))
    return out
