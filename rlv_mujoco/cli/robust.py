"""`rlv montecarlo` and `rlv worstcase`: one design across the touchdown dispersion."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.table import Table

from .. import display
from ..errors import RlvError, write_text_whole
from ..figures import plot_montecarlo
from ..robust import design_config, land_conditions, planned_looks, run_montecarlo, write_worst_conditions
from ..robust.montecarlo import WORST_NAME, check_samples
from ..robust.rare import design_failure_probability
from ..robust.verdict import FAILURE_MODES, REQUIREMENTS
from ..robust.worstcase import worst_case
from .app import (
    ConfigArg, JsonOpt, SchedulerOpt, SetOpt, WorkersOpt, check_seed, command, console_for, executor_of, load_cfg,
    progress_bar, quantity_table, workers_of, write_json_output,
)


# --- robustness: the touchdown dispersion -------------------------------------------------------

DesignOpt = Annotated[Optional[Path], typer.Option(
    "--design", help="JSON of design variables (or a verification record/file of rlv optimize) to apply to the config")]


def _where(c: dict) -> str:
    """A touchdown condition in one line."""
    return (f"v {c['v_vertical']:.2f} m/s, drift {c['v_horizontal']:.2f} m/s to {c['heading_deg']:.0f} deg, "
            f"slope {c['slope_deg']:.2f} deg to {c['slope_heading_deg']:.0f}, pitch {c['pitch_deg']:.2f} deg "
            f"to {c['pitch_heading_deg']:.0f}, friction x{c['friction_scale']:.2f}")


def _percent(p: float) -> str:
    return f"{100 * p:.3g} %"


def _montecarlo_tables(console: Console, result) -> None:
    looks = ", ".join(f"{look.samples}: {look.verdict}" for look in result.looks)
    rows = [
        ("landings", f"{result.samples}", f"of {result.planned} planned" + (" (stopped early)" if result.samples < result.planned else "")),
        ("failures", f"{result.failures}", ""),
        ("P(fail)", _percent(result.p_fail), f"95 % interval {_percent(result.p_fail_low)} - {_percent(result.p_fail_high)}"),
        ("one-sided 95 % upper bound", _percent(result.p_fail_upper), f"target {_percent(result.target)}"),
        ("verdict", "meets the target" if result.meets_target else "does NOT meet the target",
         f"{result.verdict} (looks {looks})"),
        ("landings needed if none fails", f"{result.samples_for_no_failure}", "at one look"),
    ]
    console.print(quantity_table(f"Monte Carlo over the touchdown dispersion, seed {result.seed}", rows))
    modes = Table(title="Failures per mode (a landing may fail several)", title_justify="left")
    for column in FAILURE_MODES:
        modes.add_column(column, justify="right")
    modes.add_row(*(str(result.modes[m]) for m in FAILURE_MODES))
    console.print(modes)
    worst = Table(title="Worst landing per requirement", title_justify="left")
    for column in ("requirement", "value", "limit", "margin", "landing"):
        worst.add_column(column, justify="right")
    worst.add_column("condition")
    for name, run in result.worst_runs.items():
        key = run["response"]
        worst.add_row(name, display.quantity(key, run["value"]), display.quantity(key, run["limit"]),
                      ("+" if run["margin"] >= 0 else "") + display.quantity(key, run["margin"], digits=3),
                      str(run["sample"]), _where(run["condition"]))
    console.print(worst)
    for item in result.untrusted[:5]:
        console.print(f"untrusted landing {item['sample']}: {item['error']}")


@command(outputs=("plot", "worst_toml"), output_dirs=("out_dir",))
def montecarlo(
    config: ConfigArg,
    design: DesignOpt = None,
    samples: Annotated[int, typer.Option(help="Landings drawn from [dispersion]")] = 2000,
    seed: Annotated[int, typer.Option(help="Seed of the landings (landing i is the same whatever N)")] = 0,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    out_dir: Annotated[Optional[Path], typer.Option("--out", help="Directory of the run (montecarlo.sqlite); rerunning resumes or extends")] = None,
    sequential: Annotated[bool, typer.Option("--sequential", help="Stop early once the verdict is certain (looks at N/16, N/8 ... N, error split across them)")] = False,
    worst_toml: Annotated[Optional[Path], typer.Option("--worst", help="Write the worst landings as [conditions.*] TOML (default with --out: DIR/worst_conditions.toml)")] = None,
    plot: Annotated[Optional[Path], typer.Option(help="Figure: where failures happen, each response against its limit")] = None,
    subset: Annotated[int, typer.Option(help="Also estimate P(fail) by subset simulation, this many landings a level "
                                             "(a multiple of 10, >= 100; 0: none): p_fail_estimate and p_fail_cov")] = 0,
    set_: SetOpt = None,
    json_: JsonOpt = None,
) -> None:
    """Real landings of one design drawn from [dispersion]: P(fail) with its interval, failure modes, worst landings."""
    check_samples(samples, "--samples")
    if isinstance(subset, bool) or subset < 0 or (subset and (subset < 100 or subset % 10 or subset > 100_000)):
        raise RlvError(f"--subset: must be 0 or a multiple of 10 in [100, 100000], got {subset}")
    cfg = design_config(load_cfg(config, set_), design)
    check_seed(seed)
    console = console_for(json_)
    looks = planned_looks(samples) if sequential else None
    with executor_of(workers, scheduler) as executor:
        with progress_bar("Monte Carlo", console) as update:
            result = run_montecarlo(cfg, samples, out_dir=out_dir, seed=seed, executor=executor, looks=looks,
                                    progress=update)
        estimate = _subset_estimate(console, cfg, subset, seed, executor, out_dir) if subset else {}
    _montecarlo_tables(console, result)
    worst_path = worst_toml if worst_toml is not None else (out_dir / WORST_NAME if out_dir is not None else None)
    if worst_path is not None:
        write_worst_conditions(result, worst_path)
        console.print(f"worst landings written to {worst_path} as conditions tables", highlight=False)
    if plot is not None:
        plot_montecarlo(result, cfg.requirements, plot)
        console.print(f"figure written to {plot}")
    console.print(f"{result.evaluated} landings run now in {result.wall_time:.1f} s"
                  + (f"; stored in {out_dir}" if out_dir is not None else ""))
    write_json_output(json_, {**result.to_dict(), **estimate})


def _subset_estimate(console: Console, cfg, samples: int, seed: int, executor, out_dir: Optional[Path]) -> dict:
    """P(fail) by subset simulation (docs/robust.md), printed beside the Monte Carlo's."""
    memo = None if out_dir is None else out_dir / "subset.sqlite"
    result, made = design_failure_probability(
        cfg, lambda c, conditions: land_conditions(c, conditions, executor=executor), samples=samples,
        seed=seed, memo=memo)
    console.print(f"subset simulation: P(fail) {_percent(result.p_fail)}, coefficient of variation {result.cov:.2f}, "
                  f"{result.landings} landings ({made} run now), levels {len(result.probabilities)}")
    return {"p_fail_estimate": result.p_fail, "p_fail_cov": result.cov, "p_fail_estimate_landings": result.landings,
            "subset": result.to_dict()}


@command(outputs=("out_toml",))
def worstcase(
    config: ConfigArg,
    design: DesignOpt = None,
    from_dir: Annotated[Optional[Path], typer.Option("--from", help="A Monte Carlo directory (rlv montecarlo --out) whose worst landings seed the search")] = None,
    requirements: Annotated[str, typer.Option(help="Comma-separated: stroke, clearance, acceleration, tilt")] = "stroke,clearance,acceleration,tilt",
    popsize: Annotated[int, typer.Option(help="Population of each requirement's differential evolution")] = 16,
    maxiter: Annotated[int, typer.Option(help="Generations of each requirement's differential evolution")] = 8,
    seed: Annotated[int, typer.Option(help="Seed of the search")] = 0,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    out_toml: Annotated[Optional[Path], typer.Option("--out", help="Write the worst cases as [conditions.*] TOML")] = None,
    set_: SetOpt = None,
    json_: JsonOpt = None,
) -> None:
    """The worst touchdown inside [condition_space] for each requirement, searched on real landings."""
    names = [n.strip() for n in requirements.split(",") if n.strip()]
    if not names:
        raise RlvError(f"--requirements: name at least one of {', '.join(REQUIREMENTS)} (comma-separated), "
                       f"got {requirements!r}")
    cfg = design_config(load_cfg(config, set_), design)
    check_seed(seed)
    console = console_for(json_)
    with executor_of(workers, scheduler) as executor, progress_bar("worst-case search", console) as update:
        result = worst_case(cfg, requirements=names, store_dir=from_dir, popsize=popsize, maxiter=maxiter,
                            seed=seed, workers=workers_of(workers), executor=executor, progress=update)
    table = Table(title=f"Worst cases over the condition space ({result.landings} real landings)", title_justify="left")
    for column in ("requirement", "value", "limit", "margin", "found by"):
        table.add_column(column, justify="right")
    table.add_column("condition")
    for name, case in result.cases.items():
        key = case.response
        table.add_row(name, display.quantity(key, case.value), display.quantity(key, case.limit),
                      ("+" if case.margin >= 0 else "") + display.quantity(key, case.margin, digits=3)
                      + (" FAILS" if case.fails else ""), case.found_by, _where(case.condition))
    console.print(table)
    for note in result.notes:
        console.print(f"note: {note}")
    for item in result.untrusted[:5]:
        console.print(f"untrusted landing at {_where(item['condition'])}: {item['error']}")
    if out_toml is not None:
        write_text_whole(out_toml, result.to_toml())
        console.print(f"worst cases written to {out_toml} as conditions tables")
    console.print(f"{result.wall_time:.1f} s")
    write_json_output(json_, result.to_dict())

