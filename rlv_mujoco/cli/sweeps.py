"""`rlv conditions`, `droptest`, `doe`, `sensitivity`, `fit`: sweeps over conditions and designs."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from .. import conditions as cond_mod
from .. import display
from ..config import parse_overrides
from ..doe import DoeStore, default_conditions, run_doe
from ..doe.sensitivity import sensitivity as main_effects
from ..droptest import droptest as drop
from ..errors import RlvError, output_file
from ..figures import plot_droptest, plot_main_effects, plot_sweep, plot_tipping_boundary
from ..responses import response
from ..study.directory import StudyDir
from ..study.fit import fit_doe
from ..study.report import draw_fit_figure
from .app import (
    ConfigArg, JsonOpt, SchedulerOpt, SetOpt, WorkersOpt, check_seed, command, console_for, executor_of, load_cfg,
    progress_bar, workers_of, write_json_output,
)


@command(outputs=("out_toml", "plot"))
def conditions(
    config: ConfigArg,
    samples: Annotated[int, typer.Option(help="Latin-hypercube samples of [condition_space] (the corners come on top)")] = 200,
    seed: Annotated[int, typer.Option(help="Seed of the sample")] = 0,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    out_toml: Annotated[Optional[Path], typer.Option("--out", help="Write the critical conditions as [conditions.*] TOML")] = None,
    plot: Annotated[Optional[Path], typer.Option(help="Figure of the sweep (and the tipping boundary beside it)")] = None,
    tipping: Annotated[bool, typer.Option(help="Also map the tipping boundary (slope against horizontal speed)")] = True,
    set_: SetOpt = None,
    json_: JsonOpt = None,
) -> None:
    """Sweep the landing conditions of the config's condition space, rank them, report the critical ones."""
    cfg = load_cfg(config, set_)
    if samples < 1:
        raise RlvError(f"--samples: must be >= 1, got {samples}")
    check_seed(seed)
    if plot is not None and tipping:
        output_file(plot.with_name(plot.stem + "_tipping" + plot.suffix))
    console = console_for(json_)
    boundary = None
    with executor_of(workers, scheduler) as executor:
        with progress_bar("condition sweep", console) as update:
            result = cond_mod.sweep(cfg, samples, seed=seed, executor=executor, progress=update)
        if tipping:
            with progress_bar("tipping grid", console) as update:
                boundary = cond_mod.tipping_boundary(cfg, executor=executor, progress=update)
    table = Table(title=f"Critical landing conditions ({len(result.runs)} runs, {config})", title_justify="left")
    for column in ("worst", "value", "v_v m/s", "v_h m/s", "hdg", "slope", "sl hdg", "pitch", "mu x"):
        table.add_column(column, justify="right")
    for key, run in result.critical().items():
        entry = response(key)
        c = run["condition"] if "condition" in run and isinstance(run["condition"], dict) else run
        table.add_row(
            key, f"{entry.display(run[key])} {entry.display_unit}",
            *(f"{float(c.get(k, 0.0)):.2f}" for k in ("v_vertical", "v_horizontal", "heading_deg", "slope_deg",
                                                      "slope_heading_deg", "pitch_deg", "friction_scale")),
        )
    console.print(table)
    for ref in result.reference:
        console.print(
            f"reference {ref.get('name')}: " + ", ".join(f"{key} {display.quantity(key, ref[key])}"
                                                         for key in ("a_max", "f_max", "s_max", "c_min"))
            if ref.get("error") is None else f"reference {ref.get('name')}: failed ({ref['error']})"
        )
    summary = result.to_dict()
    console.print(f"tip-overs: {summary['tipped']}, failed runs: {summary['failed']}")
    if boundary is not None:
        speeds = ", ".join(
            f"{slope:g} deg: {'none' if math.isnan(v) else f'{v:g} m/s'}"
            for slope, v in zip(boundary.slopes, boundary.critical_speed)
        )
        console.print(f"tipping boundary (heading {boundary.heading_deg:g} deg, smallest tipping speed): {speeds}")
        summary["tipping_boundary"] = boundary.to_dict()
    if out_toml is not None:
        cond_mod.write_critical_conditions(result, out_toml)
        console.print(f"critical conditions written to {out_toml}")
    if plot is not None:
        plot_sweep(result, plot)
        if boundary is not None:
            tip_path = plot.with_name(plot.stem + "_tipping" + plot.suffix)
            plot_tipping_boundary([boundary], tip_path, cfg.requirements.tipping_limit_deg)
            console.print(f"figures written to {plot} and {tip_path}")
        else:
            console.print(f"figure written to {plot}")
    write_json_output(json_, summary)


@command(outputs=("plot",))
def droptest(
    config: ConfigArg,
    condition: Annotated[str, typer.Option("-c", "--condition", help="The drop condition (pad_heights)")] = "droptest",
    test: Annotated[Optional[Path], typer.Option(help="Measured curves (CSV: time plus acceleration, stroke_0..3, force_0..3)")] = None,
    align: Annotated[str, typer.Option(help="Time alignment: xcorr, contact or none")] = "xcorr",
    plot: Annotated[Optional[Path], typer.Option(help="Overlay figure of simulated and measured curves")] = None,
    set_: SetOpt = None,
    json_: JsonOpt = None,
) -> None:
    """Simulate the whole-vehicle drop test and compare it with measured curves."""
    cfg = load_cfg(config, set_)
    if test is not None and not test.is_file():
        raise RlvError(f"--test {test}: no such file")
    res = drop(cfg, condition, measured=test, align=align)
    console = console_for(json_)
    table = Table(title=f"Drop test {condition} (tilt at release {res.initial_tilt_deg:.3f} deg)", title_justify="left")
    for column in ("channel", "sim peak", "at (s)", "test peak", "at (s)", "peak error", "time error (s)"):
        table.add_column(column, justify="right")
    for row in res.channels:
        measured = row.get("measured_peak") is not None
        table.add_row(
            row['channel'], display.quantity(row['channel'], row['simulated_peak'], row['unit']),
            f"{row['simulated_peak_time']:.3f}",
            display.number(row['channel'], row['measured_peak']) if measured else "-", f"{row['measured_peak_time']:.3f}" if measured else "-",
            f"{100 * row['peak_error']:+.1f} %" if row.get("peak_error") is not None else "-", f"{row['time_error']:+.3f}" if measured else "-",
        )
    console.print(table)
    if test is not None:
        console.print(f"measured curves shifted by {res.time_shift:+.4f} s ({res.align} on {res.align_channel})")
    if plot is not None:
        plot_droptest(res, plot)
        console.print(f"figure written to {plot}")
    write_json_output(json_, res.to_dict())


# --- design of experiments ----------------------------------------------------------------------


@command(outputs=("csv",), output_dirs=("out_dir",))
def doe(
    config: ConfigArg,
    samples: Annotated[int, typer.Option(help="Number of designs (maximin Latin hypercube over [design_space])")],
    out_dir: Annotated[Path, typer.Option("--out", help="Directory of the DOE (doe.sqlite); rerunning resumes")],
    workers: WorkersOpt = None,
    seed: Annotated[int, typer.Option(help="Seed of the plan")] = 0,
    conditions_: Annotated[Optional[str], typer.Option("--conditions", help="Comma-separated conditions (default: cond1,cond2)")] = None,
    scheduler: SchedulerOpt = None,
    csv: Annotated[Optional[Path], typer.Option(help="Also export the results to FILE.csv")] = None,
    set_: SetOpt = None,
    json_: JsonOpt = None,
) -> None:
    """Sample the design space, simulate every design in each condition, store the results."""
    cfg = load_cfg(config, set_)
    if samples < 1:
        raise RlvError(f"--samples: must be >= 1, got {samples}")
    if not cfg.design_space:
        raise RlvError("design_space: the config has no design variables to sample")
    names = [c.strip() for c in conditions_.split(",") if c.strip()] if conditions_ else default_conditions(cfg)
    for name in names:
        if cfg.condition(name).is_drop:
            raise RlvError(f"--conditions: {name} is a drop test, not a landing condition")
    check_seed(seed)
    console = console_for(json_)
    with executor_of(workers, scheduler) as executor, progress_bar("DOE", console, "designs") as update:
        summary = run_doe(cfg, out_dir, samples, names, executor=executor, seed=seed, progress=update)
    table = Table(title=f"DOE {out_dir}: {samples} designs, plan min distance {summary['plan'].get('min_distance', float('nan')):.3f}", title_justify="left")
    for column in ("condition", "ok", "failed"):
        table.add_column(column, justify="right")
    for cond, counts in summary["counts"].items():
        table.add_row(cond, str(counts.get("ok", 0)), str(counts.get("failed", 0)))
    console.print(table)
    console.print(f"evaluated {summary['evaluated']} designs now, {summary['resumed']} were already done; "
                  f"{summary['wall_time']:.1f} s; results in {summary['database']}")
    if csv is not None:
        with DoeStore(out_dir) as store:
            store.to_csv(csv)
        console.print(f"results exported to {csv}")
    write_json_output(json_, summary)


@command(outputs=("plot",))
def sensitivity(
    doe_dir: Annotated[Path, typer.Argument(help="A DOE directory (rlv doe --out)")],
    levels: Annotated[int, typer.Option(help="Levels per factor")] = 5,
    plot: Annotated[Optional[Path], typer.Option(help="Main-effects figure (default: DIR/sensitivity.png)")] = None,
    json_: JsonOpt = None,
) -> None:
    """Main effect of each design variable on each response, by levels (the paper's Fig. 8)."""
    if levels < 2:
        raise RlvError(f"--levels: must be >= 2, got {levels}")
    figure = plot if plot is not None else doe_dir / "sensitivity.png"
    result = main_effects(doe_dir, levels=levels)
    result["figure"] = str(plot_main_effects(result["table"], figure))
    console = console_for(json_)
    table = Table(title=f"Factors ranked by main effect ({doe_dir})", title_justify="left")
    table.add_column("response")
    table.add_column("factors, strongest first")
    for name, factors in result["ranking"].items():
        table.add_row(name, ", ".join(factors))
    console.print(table)
    console.print(f"figure written to {figure}")
    write_json_output(json_, result)


# --- surrogates -----------------------------------------------------------------------------------


@command()
def fit(
    doe_dir: Annotated[Path, typer.Argument(help="A DOE directory (rlv doe --out)")],
    validate: Annotated[int, typer.Option(help="Fresh designs simulated to test the surrogates (0: none)")] = 50,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    seed: Annotated[Optional[int], typer.Option(help="Seed of the validation designs (default: the DOE's + 1)")] = None,
    config: Annotated[Optional[Path], typer.Option(help="The DOE's config, when not at its stored path")] = None,
    set_: SetOpt = None,
    json_: JsonOpt = None,
) -> None:
    """Fit RBF surrogates of every response from DIR/doe.sqlite and test them on fresh designs."""
    check_seed(seed)
    cfg = None
    if config is not None or set_:  # the DOE's own config otherwise (StudyDir.config)
        cfg = StudyDir(doe_dir).config(config, parse_overrides(set_) if set_ else None)
    console = console_for(json_)
    with executor_of(workers, scheduler) as executor, progress_bar("fit: validation designs", console, "designs") as update:
        report = fit_doe(doe_dir, validate=validate, seed=seed, workers=workers_of(workers), executor=executor,
                         progress=update, cfg=cfg)
    draw_fit_figure(report)
    table = Table(title=f"Surrogates of {doe_dir} (fit {report.fit_time:.1f} s; test: {validate} fresh designs)",
                  title_justify="left")
    table.add_column("response", no_wrap=True)
    for column in ("kernel", "n used", "excluded", "CV R^2", "test RMSE", "test R^2"):
        table.add_column(column, justify="right")
    for name, row in report.responses.items():
        rmse = "-" if row["test_rmse"] is None else display.quantity(name, row["test_rmse"], row["unit"])
        table.add_row(name, row["kernel"], str(row["n_used"]), str(row["n_excluded"]),
                      "-" if row["cv_r2"] is None else f"{row['cv_r2']:.4f}", rmse,
                      "-" if row["test_r2"] is None else f"{row['test_r2']:.4f}")
    console.print(table)
    if validate:
        console.print(f"validation: {report.validation['evaluated']} designs simulated now, "
                      f"{report.validation['reused']} reused, in {report.validation['dir']}")
    console.print(f"surrogates written to {report.paths['surrogates_json']} (+ .npz), "
                  f"scores to {report.paths['fit_json']}"
                  + (f", figure to {report.paths['figure']}" if "figure" in report.paths else ""))
    write_json_output(json_, report.to_dict())


