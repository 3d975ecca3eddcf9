"""`rlv optimize` and `rlv reproduce`: the paper's study on a directory, and the robust stage."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.table import Table
from rich.text import Text

from .. import display
from ..errors import RlvError
from ..study.directory import StudyDir
from ..study.pipeline import check_robust_stage
from ..study.pipeline import reproduce as run_study
from ..study.report import draw_optimize_figures, draw_robust_figures
from ..study.results import FULL, QUICK, ROBUST_FULL, ROBUST_QUICK, optimum_file
from ..study.robust import comparison_rows, robust_design
from ..study.steps import optimize_study
from .app import (
    ConfigArg, JsonOpt, SchedulerOpt, SetOpt, WorkersOpt, check_seed, command, console_for, executor_of, load_cfg,
    phases_bar, workers_of, write_json_output,
)


# --- optimisation and the whole paper ---------------------------------------------------------------


def _optimum_tables(console: Console, study) -> None:
    """The chosen design's requirement checks, Table 13 and Table 12 of one optimisation
    (an rlv_mujoco.study.OptimizeStudy)."""
    for candidate in study.verification.tried:
        verdict = "meets every requirement" if candidate.ok else "fails " + ", ".join(candidate.failed)
        console.print(f"candidate {candidate.index}: real landings {verdict}")
    chosen = study.chosen
    if chosen is None:
        console.print(Text("no candidate met every requirement in the real landings", style="bold red"))
        return
    checks = Table(title="Requirements, real landings of the chosen design", title_justify="left")
    for column in ("requirement", "value", "limit", "met"):
        checks.add_column(column, justify="right")
    for name, check in chosen.checks.items():
        checks.add_row(name, display.quantity(name, check.value), display.quantity(name, check.limit),
                       "yes" if check.ok else Text("no", style="red"))
    console.print(checks)
    table13 = Table(title="Surrogate vs real (Table 13)", title_justify="left")
    for column in ("response", "unit", "surrogate", "real", "error %"):
        table13.add_column(column, justify="right")
    for row in study.comparison.table13:
        table13.add_row(row["name"], row["unit"], f"{row['surrogate']:.4g}", f"{row['real']:.4g}",
                        f"{row['error_percent']:+.2f}")
    console.print(table13)
    table12 = Table(title="Baseline vs optimum (Table 12, real landings)", title_justify="left")
    for column in ("quantity", "baseline", "optimum", "change %", "paper %"):
        table12.add_column(column, justify="right")
    for row in study.comparison.parameters:
        table12.add_row(row["name"], f"{row['baseline']:.5g}", f"{row['optimum']:.5g}",
                        f"{row['change_percent']:+.2f}", "")
    for row in study.comparison.table12:
        paper = "" if row["paper_percent"] is None else f"{row['paper_percent']:+.2f}"
        table12.add_row(row["label"], f"{row['baseline']:.4g}", f"{row['optimum']:.4g}",
                        f"{row['change_percent']:+.2f}", paper)
    console.print(table12)


@command()
def optimize(
    doe_dir: Annotated[Path, typer.Argument(help="A DOE directory with surrogates (rlv doe, rlv fit)")],
    algorithm: Annotated[str, typer.Option(help="System-level GA: amga (the paper's) or nsga2")] = "amga",
    seed: Annotated[int, typer.Option(help="Seed of the system-level GA and the subjects' ASA")] = 1,
    evals: Annotated[Optional[int], typer.Option(help="System evaluations (default 3000)", hidden=True)] = None,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    robust: Annotated[bool, typer.Option("--robust", help="Then designs meeting failure_probability_max across "
                                         "[dispersion], accepted by a real-landing Monte Carlo")] = False,
    json_: JsonOpt = None,
) -> None:
    """Collaborative optimisation on DIR's surrogates, verified by real landings, vs the baseline."""

    check_seed(seed)
    if robust:  # the robust stage lands across [dispersion]: checked before the CO, not after it
        check_robust_stage(StudyDir(doe_dir).config(), True)
    settings = StudyDir(doe_dir).settings()  # the sizes `rlv reproduce` used in DIR, else the full ones
    if evals is not None and evals < 2 * settings.pop_size:
        raise RlvError(f"--evals: must be >= {2 * settings.pop_size}, got {evals}")
    settings = settings if evals is None else replace(settings, co_evals=evals)
    if scheduler is not None and not robust:
        raise RlvError("--scheduler: only the robust stage's landings run on a cluster (add --robust); the CO "
                       "and its verification run here")
    executor = executor_of(workers, scheduler)  # checked before the CO, not after it
    console = console_for(json_)
    with executor, phases_bar(console) as phases:
        study = optimize_study(doe_dir, algorithm, seed=seed, settings=settings, workers=workers_of(workers),
                               progress=phases)
        draw_optimize_figures(StudyDir(doe_dir), study)
        _optimized(console, doe_dir, algorithm, study)
        payload = study.to_dict()
        if robust:
            stage = replace(ROBUST_QUICK if settings.quick else ROBUST_FULL, algorithm=algorithm)
            result = robust_design(doe_dir, settings=settings, robust=stage, workers=workers_of(workers),
                                   executor=executor, log=lambda message: console.print(message, highlight=False),
                                   start=study, progress=phases)
    if robust:
        draw_robust_figures(doe_dir, stage, result)
        _robust_table(console, result)
        payload["robust"] = result.to_dict()
    write_json_output(json_, payload)


def _optimized(console: Console, doe_dir: Path, algorithm: str, study) -> None:
    """What the CO found, printed as the command goes on."""
    optimum = study.optimum
    console.print(f"CO {algorithm.upper()}: {len(optimum.F)} Pareto points from "
                  f"{optimum.n_system_evals} system evaluations in {optimum.wall_time:.1f} s; "
                  f"saved to {doe_dir / optimum_file(algorithm)} (+ .npz)")
    for note in optimum.notes:
        console.print(f"note: {note}")
    _optimum_tables(console, study)
    console.print("figures: " + ", ".join(study.figures.values()))


def _robust_table(console: Console, result) -> None:
    """The robust stage's three designs side by side, and its verdict."""
    table = Table(title=f"Across the touchdown dispersion (target P(fail) <= {100 * result.target:g} %)",
                  title_justify="left")
    for column in ("design", "failures / landings", "P(fail) 95 % CI", "one-sided bound", "a_max cond1",
                   "L_max", "e", "s_max cond2"):
        table.add_column(column, justify="right")
    for row in comparison_rows(result):
        def change(key, scale=1.0, digits=4):
            text = f"{scale * row[key]:.{digits}g}" if row[key] is not None else "-"
            return text if row["label"] == "baseline" or row[f"{key}_change"] is None else \
                f"{text} ({row[f'{key}_change']:+.1f} %)"
        table.add_row(row["label"], f"{row['failures']} / {row['samples']} (seed {row['seed']})",
                      f"{100 * row['p_fail_low']:.2f}-{100 * row['p_fail_high']:.2f} %",
                      f"{100 * row['p_fail_upper']:.3f} %", change("a_max"), change("L_max"), change("e"),
                      "-" if row["s_max_cond2"] is None else f"{1e3 * row['s_max_cond2']:.1f} mm")
    console.print(table)
    acc = result.final.montecarlo
    line = (f"{result.final.label}: {acc['failures']} of {acc['samples']} fresh landings fail, one-sided 95 % "
            f"bound {100 * acc['p_fail_upper']:.3f} %")
    if result.accepted:
        console.print(f"{line}: accepted as the robust optimum")
    else:
        console.print(Text(f"{line}: NOT accepted (no robust optimum)", style="bold red"))


@command(output_dirs=("out_dir",))
def reproduce(
    config: ConfigArg,
    out_dir: Annotated[Path, typer.Option("--out", help="Study directory (rerunning resumes)")],
    quick: Annotated[bool, typer.Option("--quick", help="Small sizes, a few minutes: a smoke test, not the study")] = False,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    samples: Annotated[Optional[int], typer.Option(help="DOE samples (default 2000, quick 80)", hidden=True)] = None,
    validate: Annotated[Optional[int], typer.Option(help="Validation designs (default 50, quick 10)", hidden=True)] = None,
    evals: Annotated[Optional[int], typer.Option(help="CO system evaluations per algorithm", hidden=True)] = None,
    robust: Annotated[bool, typer.Option("--robust/--no-robust", help="Also the robust stage across [dispersion] "
                                         "(a search on real landings, an acceptance Monte Carlo)")] = True,
    set_: SetOpt = None,
    json_: JsonOpt = None,
) -> None:
    """The paper end to end: baseline, DOE, surrogates, CO (AMGA, NSGA-II), checks, robust design, DIR/report.md."""

    cfg = load_cfg(config, set_)
    settings = QUICK if quick else FULL
    changes = {k: v for k, v in (("samples", samples), ("validate", validate), ("co_evals", evals))
               if v is not None}
    if changes.get("samples", 2) < 2:
        raise RlvError(f"--samples: must be >= 2, got {samples}")
    if "validate" in changes and (changes["validate"] < 0 or changes["validate"] == 1):
        raise RlvError(f"--validate: must be 0 or >= 2, got {validate}")
    if changes.get("co_evals", 2 * settings.pop_size) < 2 * settings.pop_size:
        raise RlvError(f"--evals: must be >= {2 * settings.pop_size}, got {evals}")
    settings = replace(settings, **changes)
    stage = (ROBUST_QUICK if quick else ROBUST_FULL) if robust else None
    check_robust_stage(cfg, stage)  # before the DOE, not after it
    console = console_for(json_)
    # a bar per phase: the DOE, the fit, each CO, the robust stage's parts
    with phases_bar(console) as phases, executor_of(workers, scheduler) as executor:
        summary = run_study(cfg, out_dir, settings=settings, workers=workers_of(workers), executor=executor,
                            log=lambda message: console.print(message), progress=phases, robust=stage)
    for algorithm, study in summary.studies.items():
        console.rule(f"CO {algorithm.upper()}")
        _optimum_tables(console, study)
    if summary.robust is not None:
        console.rule("robust design")
        _robust_table(console, summary.robust)
    console.print("IGD vs the all-at-once front: " + ", ".join(
        f"{k} {v:.4g}" if v is not None and v == v else f"{k} -" for k, v in summary.igd.items()))
    if summary.reused:
        console.print("reused: " + ", ".join(summary.reused))
    console.print(Text.assemble(f"report: {summary.report} ({summary.timings['total']:.1f} s)",
                                (" QUICK RUN: not the study's numbers", "bold") if settings.quick else ""))
    write_json_output(json_, summary.to_dict())


