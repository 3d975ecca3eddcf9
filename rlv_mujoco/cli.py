"""The ``rlv`` command: a thin typer layer. Parse, call the library, print.

Every user error (an RlvError) ends the command with one line on stderr and exit status 2.
Every output path a command takes is checked before its work (:func:`command`'s ``outputs``),
so that a long run never ends on "cannot write". Text is printed as written: the consoles
interpret no rich markup, so a key or a path like ``time [s]`` or ``[/x]`` comes out whole.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import json
import math
import os
import signal
import sys
import threading
from pathlib import Path
from typing import Annotated, Callable, Optional

import typer
from rich.console import Console
from rich.table import Table
from rich.text import Text

from . import __version__
from .errors import RlvError, output_file, shown, whole_number, writable_dir, write_text_whole

app = typer.Typer(
    help="Landing-leg design for reusable launch vehicles: MuJoCo landings, DOE, surrogates, "
    "collaborative optimisation.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode=None,  # help texts name TOML tables like [design_space]: print them as written
)
out = Console(markup=False)
err = Console(stderr=True, markup=False)


def _version(value: bool) -> None:
    if value:
        print(f"rlv-mujoco {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: Annotated[bool, typer.Option("--version", help="Print the version and exit",
                                                 callback=_version, is_eager=True)] = False) -> None:
    """Landing-leg design for reusable launch vehicles: MuJoCo landings, DOE, surrogates,
    collaborative optimisation."""

ConfigArg = Annotated[Path, typer.Argument(help="TOML config (e.g. configs/reference.toml)", show_default=False)]
SetOpt = Annotated[
    Optional[list[str]],
    typer.Option("--set", help="Override a config value: --set damper.p0=3.2e6 (repeatable)", show_default=False),
]
JsonOpt = Annotated[
    Optional[str], typer.Option("--json", help="Also write the result as one JSON object to FILE ('-': stdout)")
]


def _fail(message: str) -> None:
    line = " ".join(str(message).split()) or "failed"  # one line, whatever the exception said
    err.print(Text.assemble(("error:", "bold red"), " ", line), highlight=False, soft_wrap=True)
    raise typer.Exit(2)


def _stdout_descriptor() -> int | None:
    try:
        return sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # None (closed at start), or not a real file
        return None


def _check_stdout() -> None:
    """Refuse to start with standard output closed (``rlv config CONFIG >&-``): what a command
    prints would be lost, and a file the command opens could take descriptor 1 and receive it."""
    if sys.stdout is None or sys.stdout.closed:
        raise RlvError("standard output is closed: the command would print into nothing "
                       "(redirect it to a file, or to /dev/null)")


def _flush_stdout() -> None:
    if sys.stdout is not None and not sys.stdout.closed:
        sys.stdout.flush()


def _os_error(exc: OSError) -> str:
    """An OSError as one line. One without a file name, while writing, was writing standard
    output: say so, and point standard output at /dev/null so that Python's own flush at exit
    does not fail again with a traceback."""
    from .errors import os_error_message

    if exc.filename is None and exc.errno in (errno.ENOSPC, errno.EPIPE, errno.EIO, errno.EBADF, errno.EFBIG,
                                               errno.EDQUOT):
        fd = _stdout_descriptor()
        if fd is not None:
            try:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, fd)
                os.close(devnull)
            except OSError:
                pass
        return f"cannot write to standard output ({exc.strerror or exc})"
    return os_error_message(exc)


def _check_outputs(kw: dict, files: tuple[str, ...], dirs: tuple[str, ...]) -> None:
    """Every output path given to a command, checked before its work (``--json -`` is stdout).
    The missing directories of an output file are made now, a DIR when it is written."""
    for name in ("json_", *files):
        target = kw.get(name)
        if target is not None and str(target) != "-":
            output_file(target)
    for name in dirs:
        if kw.get(name) is not None:
            writable_dir(kw[name])


def command(name: str | None = None, *, outputs: tuple[str, ...] = (), output_dirs: tuple[str, ...] = (),
            **kwargs) -> Callable:
    """Register a command whose RlvErrors become one line and exit status 2. ``outputs`` and
    ``output_dirs`` name its parameters that are files or directories it writes (``json_`` is
    always one): they are checked before the command runs."""

    def decorate(func):
        @functools.wraps(func)
        def wrapper(*args, **kw):
            try:
                _check_stdout()
                _check_outputs(kw, outputs, output_dirs)
                value = func(*args, **kw)
                _flush_stdout()  # a full disk or a closed pipe is found now, not at exit
                return value
            except RlvError as exc:
                _fail(str(exc))
            except OSError as exc:  # what no check foresaw: a disk full while writing, a pipe closed
                _fail(_os_error(exc))
            except KeyboardInterrupt:
                if threading.current_thread() is threading.main_thread():
                    signal.signal(signal.SIGINT, signal.SIG_IGN)  # more Ctrl-C would cut the exit short
                err.print("interrupted")
                raise typer.Exit(130)

        return app.command(name, **kwargs)(wrapper)

    return decorate


def _load(config: Path, overrides: list[str] | None):
    from .config import load_config, parse_overrides

    return load_config(config, parse_overrides(overrides))


def _write_json(target: str | None, payload: dict) -> None:
    from .numeric import jsonable

    if target is None:
        return
    text = json.dumps(jsonable(payload), indent=2)
    if target == "-":
        sys.stdout.write(text + "\n")
        return
    path = Path(target)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_whole(path, text + "\n")
    except OSError as exc:
        raise RlvError(f"--json {shown(target)}: cannot write ({exc.strerror or exc})") from None


def _console(json_target: str | None) -> Console:
    """Tables go to stdout, or to stderr when stdout carries the JSON."""
    return err if json_target == "-" else out


def _table(title: str, rows: list[tuple[str, str, str]]) -> Table:
    table = Table(title=title, title_justify="left", show_header=True, header_style="bold")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("unit")
    for row in rows:
        table.add_row(*row)
    return table


# --- config --------------------------------------------------------------------------------------


@command("config")
def config_(config: ConfigArg, set_: SetOpt = None, json_: JsonOpt = None) -> None:
    """Print the config a run uses, overrides applied, as TOML (defaults shown as comments); it
    loads back to the same config. Every key is described in docs/config.md."""
    from .configdoc import config_defaults, config_toml

    cfg = _load(config, set_)
    typer.echo(config_toml(cfg), nl=False, err=json_ == "-")
    _write_json(json_, {"source": cfg.source, "digest": cfg.digest(), "config": cfg.raw,
                        "defaults": config_defaults(cfg)})


# --- geometry / model -----------------------------------------------------------------------------


@command(outputs=("rrd",))
def geometry(
    config: ConfigArg,
    set_: SetOpt = None,
    json_: JsonOpt = None,
    rrd: Annotated[Optional[Path], typer.Option(help="Also animate the deploy sequence into FILE.rrd")] = None,
) -> None:
    """Kinematics discipline: the stowed, dead-point and deployed states, alpha, lengths, margin."""
    from .geometry import geometry as compute

    cfg = _load(config, set_)
    g = compute(cfg)
    req = cfg.requirements
    met = g.meets(cfg)
    console = _console(json_)
    console.print(
        _table(
            f"Leg geometry ({config})",
            [
                ("dead-point angle alpha", f"{g.alpha_deg:.3f}", f"deg (<= {req.alpha_max_deg:g}: {'ok' if met['alpha'] else 'FAILS'})"),
                ("pillar length deployed L_max", f"{g.l_max:.4f}", "m"),
                ("pillar length at dead point L_min", f"{g.l_min:.4f}", "m"),
                ("pillar length stowed L_stow", f"{g.l_stow:.4f}", "m"),
                ("sleeve length L_sl", f"{g.sleeve_length:.4f}", "m"),
                ("retracted length L_ret", f"{g.retracted_length:.4f}", "m"),
                ("length margin e", f"{g.margin:.4f}", f"m (>= {req.margin_min:g}: {'ok' if met['margin'] else 'FAILS'})"),
                ("shell length |BC|", f"{g.shell_length:.4f}", "m"),
                ("topology", "valid" if g.valid else "INVALID", g.reason),
            ],
        )
    )
    payload = g.to_dict()
    _write_json(json_, payload)
    if rrd is not None and g.valid:
        from .record import record_deploy, recording_enabled

        if recording_enabled():
            record_deploy(cfg, rrd)
            console.print(f"deploy sequence recorded to {rrd} (open it with: rlv view {rrd})")
        else:
            console.print(f"RERUN=off: recording disabled, {rrd} not written")
    if not g.valid:
        raise RlvError(f"invalid leg topology: {g.reason}")


@command(outputs=("output",))
def model(
    config: ConfigArg,
    output: Annotated[Path, typer.Option("-o", "--output", help="Where to write the MJCF (.xml)")],
    condition: Annotated[Optional[str], typer.Option("-c", "--condition", help="Ground and keyframe of this condition (default: level ground, keyframes of the level-ground conditions)")] = None,
    set_: SetOpt = None,
) -> None:
    """Write the MuJoCo model (MJCF, native physics) that lands in stock MuJoCo and its viewer."""
    from .native_model import model_xml

    cfg = _load(config, set_)
    text = model_xml(cfg, condition)
    try:
        output.parent.mkdir(parents=True, exist_ok=True)
        write_text_whole(output, text)
    except OSError as exc:
        raise RlvError(f"{shown(output)}: cannot write ({exc.strerror or exc})") from None
    out.print(f"model written to {output}")
    out.print(f"open it in MuJoCo's viewer: python -m mujoco.viewer --mjcf {output}", soft_wrap=True)


# --- one landing --------------------------------------------------------------------------------


def landing_rows(result, cfg) -> list[tuple[str, str, str]]:
    """One row per response of the registry (with its time and requirement), then the legs."""
    from .responses import LANDING_RESPONSES

    rows = []
    for entry in LANDING_RESPONSES:
        value, limit = entry.value(result), entry.limit(cfg.requirements)
        unit = entry.display_unit + (f" at {getattr(result, entry.time):.3f} s" if entry.time else "")
        if entry.sense in ("max", "min"):
            unit += f" ({entry.display_limit(limit)})"
        if entry.sense is not None and not entry.meets(value, limit):
            unit += " FAILS"
        rows.append((f"{entry.label} {entry.name}", entry.display(value), unit.strip()))
    per_leg = [entry for entry in LANDING_RESPONSES if entry.per_leg]
    for i, leg in enumerate(result.legs):
        rows.append((f"leg {i}: " + " / ".join(e.name for e in per_leg),
                     " / ".join(e.display(leg[e.name]) for e in per_leg),
                     " / ".join(e.display_unit for e in per_leg)))
    duration = cfg.condition(result.condition).duration
    extended = f", extended from {duration:g} s" if result.sim_time > duration + 1e-9 else ""
    rows.append(("wall time (simulated time)", f"{result.wall_time:.3f}", f"s ({result.sim_time:g} s{extended})"))
    return rows


ConditionOpt = Annotated[str, typer.Option("-c", "--condition", help="A condition name under [conditions]")]
TimestepOpt = Annotated[Optional[float], typer.Option(help="Integration timestep, s (default: the model's)")]


def _timestep(timestep: float | None) -> float:
    from .vehicle import TIMESTEP

    dt = TIMESTEP if timestep is None else timestep
    if not (dt > 0 and math.isfinite(dt)):
        raise RlvError(f"--timestep: must be > 0, got {dt:g}")
    return dt


@command(outputs=("rrd", "plot"))
def simulate(
    config: ConfigArg,
    condition: ConditionOpt,
    set_: SetOpt = None,
    json_: JsonOpt = None,
    rrd: Annotated[Optional[Path], typer.Option(help="Also record the landing for the rerun viewer")] = None,
    plot: Annotated[Optional[Path], typer.Option(help="Also plot the landing to FILE.png")] = None,
    timestep: TimestepOpt = None,
) -> None:
    """Simulate one landing and report its responses."""
    from .landing import simulate as run

    cfg = _load(config, set_)
    dt = _timestep(timestep)
    result = run(cfg, condition, timestep=dt, record=rrd is not None or plot is not None)
    console = _console(json_)
    console.print(_table(f"Landing {condition} ({config}, {cfg.physics.model} physics)", landing_rows(result, cfg)))
    for note in result.notes:
        console.print(f"note: {note}")
    _write_json(json_, result.to_dict())
    if rrd is not None:
        from .record import record_landing, recording_enabled

        if recording_enabled():
            record_landing(cfg, result, rrd)
            console.print(f"recording written to {rrd} (open it with: rlv view {rrd})")
        else:
            console.print(f"RERUN=off: recording disabled, {rrd} not written")
    if plot is not None:
        from .report import plot_landing

        plot_landing(result, plot)
        console.print(f"plot written to {plot}")


@command(outputs=("plot",))
def compare(
    config: ConfigArg,
    condition: ConditionOpt,
    set_: SetOpt = None,
    json_: JsonOpt = None,
    plot: Annotated[Optional[Path], typer.Option(help="Both landings on one figure, FILE.png")] = None,
    timestep: TimestepOpt = None,
) -> None:
    """Land one condition with both physics paths (the callbacks and stock MuJoCo's native model)."""
    from .landing import compare_paths

    cfg = _load(config, set_)
    dt = _timestep(timestep)
    result = compare_paths(cfg, condition, timestep=dt, record=plot is not None)
    console = _console(json_)
    table = Table(title=f"Landing {condition}, callbacks vs native ({config})", title_justify="left")
    for column in ("response", "callbacks", "native", "difference", "unit"):
        table.add_column(column, justify="right" if column != "response" else "left")
    units = {"a_max": (1.0, "m/s^2"), "f_max": (1e-3, "kN"), "s_max": (1e3, "mm"), "c_min": (1e3, "mm"),
             "tilt_max_deg": (1.0, "deg")}
    for key, difference in result.differences().items():
        scale, unit = units[key]
        table.add_row(key, f"{getattr(result.callbacks, key) * scale:.4g}", f"{getattr(result.native, key) * scale:.4g}",
                      "-" if difference is None else f"{100 * difference:+.2f} %", unit)
    for key, unit in (("energy_error", "%"), ("wall_time", "s")):
        scale = 100.0 if unit == "%" else 1.0
        table.add_row(key, f"{getattr(result.callbacks, key) * scale:.3g}", f"{getattr(result.native, key) * scale:.3g}",
                      "", unit)
    console.print(table)
    for note in result.native.notes:
        console.print(f"note: {note}")
    _write_json(json_, result.to_dict())
    if plot is not None:
        from .report import plot_comparison

        plot_comparison(result.callbacks, result.native, plot)
        console.print(f"figure written to {plot}")


@command()
def view(recording: Annotated[Path, typer.Argument(help="A .rrd recording")]) -> None:
    """Open a recording in the rerun viewer."""
    from .record import open_viewer

    if not recording.is_file():
        raise RlvError(f"{recording}: no such recording")
    open_viewer(recording)


# --- landing conditions and the drop test -----------------------------------------------------


def _progress_bar(description: str, console: Console):
    from .doe.runners import rich_progress

    return rich_progress(description, console=console)


WorkersOpt = Annotated[Optional[int], typer.Option("--workers", "-j", help="Worker processes (default: one per CPU)")]


def _workers(workers: int | None) -> int:
    from .parallel import check_workers, default_workers

    return default_workers() if workers is None else check_workers(workers, "--workers")


def _seed(seed: int | None) -> int | None:
    return None if seed is None else whole_number("--seed", seed, 0)


@command(outputs=("out_toml", "plot"))
def conditions(
    config: ConfigArg,
    samples: Annotated[int, typer.Option(help="Latin-hypercube samples of [condition_space] (the corners come on top)")] = 200,
    seed: Annotated[int, typer.Option(help="Seed of the sample")] = 0,
    workers: WorkersOpt = None,
    out_toml: Annotated[Optional[Path], typer.Option("--out", help="Write the critical conditions as [conditions.*] TOML")] = None,
    plot: Annotated[Optional[Path], typer.Option(help="Figure of the sweep (and the tipping boundary beside it)")] = None,
    tipping: Annotated[bool, typer.Option(help="Also map the tipping boundary (slope against horizontal speed)")] = True,
    set_: SetOpt = None,
    json_: JsonOpt = None,
) -> None:
    """Sweep the landing conditions of the config's condition space, rank them, report the critical ones."""
    from . import conditions as cond_mod
    from .responses import response

    cfg = _load(config, set_)
    if samples < 1:
        raise RlvError(f"--samples: must be >= 1, got {samples}")
    _seed(seed)
    n_workers = _workers(workers)
    if plot is not None and tipping:
        output_file(plot.with_name(plot.stem + "_tipping" + plot.suffix))
    console = _console(json_)
    with _progress_bar("landings", console) as update:
        result = cond_mod.sweep(cfg, samples, seed=seed, workers=n_workers, progress=update)
    boundary = None
    if tipping:
        with _progress_bar("tipping grid", console) as update:
            boundary = cond_mod.tipping_boundary(cfg, workers=n_workers, progress=update)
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
            f"reference {ref.get('name')}: a_max {ref['a_max']:.2f} m/s^2, f_max {ref['f_max'] / 1e3:.1f} kN, "
            f"s_max {ref['s_max'] * 1e3:.1f} mm, c_min {ref['c_min'] * 1e3:.1f} mm" if ref.get("error") is None
            else f"reference {ref.get('name')}: failed ({ref['error']})"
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
        from .report import plot_sweep, plot_tipping_boundary

        plot_sweep(result, plot)
        if boundary is not None:
            tip_path = plot.with_name(plot.stem + "_tipping" + plot.suffix)
            plot_tipping_boundary([boundary], tip_path, cfg.requirements.tipping_limit_deg)
            console.print(f"figures written to {plot} and {tip_path}")
        else:
            console.print(f"figure written to {plot}")
    _write_json(json_, summary)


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
    from .droptest import droptest as run
    from .report import plot_droptest

    cfg = _load(config, set_)
    if test is not None and not test.is_file():
        raise RlvError(f"--test {test}: no such file")
    res = run(cfg, condition, measured=test, align=align)
    console = _console(json_)
    table = Table(title=f"Drop test {condition} (tilt at release {res.initial_tilt_deg:.3f} deg)", title_justify="left")
    for column in ("channel", "sim peak", "at (s)", "test peak", "at (s)", "peak error", "time error (s)"):
        table.add_column(column, justify="right")
    for row in res.channels:
        measured = row.get("measured_peak") is not None
        table.add_row(
            row['channel'], f"{row['simulated_peak']:.4g} {row['unit']}", f"{row['simulated_peak_time']:.3f}",
            f"{row['measured_peak']:.4g}" if measured else "-", f"{row['measured_peak_time']:.3f}" if measured else "-",
            f"{100 * row['peak_error']:+.1f} %" if row.get("peak_error") is not None else "-", f"{row['time_error']:+.3f}" if measured else "-",
        )
    console.print(table)
    if test is not None:
        console.print(f"measured curves shifted by {res.time_shift:+.4f} s ({res.align} on {res.align_channel})")
    if plot is not None:
        plot_droptest(res, plot)
        console.print(f"figure written to {plot}")
    _write_json(json_, res.to_dict())


# --- design of experiments ----------------------------------------------------------------------


@command(outputs=("csv",), output_dirs=("out_dir",))
def doe(
    config: ConfigArg,
    samples: Annotated[int, typer.Option(help="Number of designs (maximin Latin hypercube over [design_space])")],
    out_dir: Annotated[Path, typer.Option("--out", help="Directory of the DOE (doe.sqlite); rerunning resumes")],
    workers: WorkersOpt = None,
    seed: Annotated[int, typer.Option(help="Seed of the plan")] = 0,
    conditions_: Annotated[Optional[str], typer.Option("--conditions", help="Comma-separated conditions (default: cond1,cond2)")] = None,
    scheduler: Annotated[Optional[str], typer.Option(help="Dask scheduler address, or 'local' for a LocalCluster")] = None,
    csv: Annotated[Optional[Path], typer.Option(help="Also export the results to FILE.csv")] = None,
    set_: SetOpt = None,
    json_: JsonOpt = None,
) -> None:
    """Sample the design space, simulate every design in each condition, store the results."""
    from .doe import default_conditions, run_doe
    from .doe.store import DoeStore

    cfg = _load(config, set_)
    if samples < 1:
        raise RlvError(f"--samples: must be >= 1, got {samples}")
    if not cfg.design_space:
        raise RlvError("design_space: the config has no design variables to sample")
    names = [c.strip() for c in conditions_.split(",") if c.strip()] if conditions_ else default_conditions(cfg)
    for name in names:
        if cfg.condition(name).is_drop:
            raise RlvError(f"--conditions: {name} is a drop test, not a landing condition")
    _seed(seed)
    n_workers = None if scheduler is not None and workers is None else _workers(workers)
    console = _console(json_)
    with _progress_bar("DOE samples", console) as update:
        summary = run_doe(cfg, out_dir, samples, names, workers=n_workers, seed=seed, scheduler=scheduler,
                          progress=update)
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
    _write_json(json_, summary)


@command(outputs=("plot",))
def sensitivity(
    doe_dir: Annotated[Path, typer.Argument(help="A DOE directory (rlv doe --out)")],
    levels: Annotated[int, typer.Option(help="Levels per factor")] = 5,
    plot: Annotated[Optional[Path], typer.Option(help="Main-effects figure (default: DIR/sensitivity.png)")] = None,
    json_: JsonOpt = None,
) -> None:
    """Main effect of each design variable on each response, by levels (the paper's Fig. 8)."""
    from .doe.sensitivity import sensitivity as run
    from .report import plot_main_effects

    if levels < 2:
        raise RlvError(f"--levels: must be >= 2, got {levels}")
    figure = plot if plot is not None else doe_dir / "sensitivity.png"
    result = run(doe_dir, levels=levels)
    result["figure"] = str(plot_main_effects(result["table"], figure))
    console = _console(json_)
    table = Table(title=f"Factors ranked by main effect ({doe_dir})", title_justify="left")
    table.add_column("response")
    table.add_column("factors, strongest first")
    for response, factors in result["ranking"].items():
        table.add_row(response, ", ".join(factors))
    console.print(table)
    console.print(f"figure written to {figure}")
    _write_json(json_, result)


# --- surrogates -----------------------------------------------------------------------------------


@command()
def fit(
    doe_dir: Annotated[Path, typer.Argument(help="A DOE directory (rlv doe --out)")],
    validate: Annotated[int, typer.Option(help="Fresh designs simulated to test the surrogates (0: none)")] = 50,
    workers: WorkersOpt = None,
    seed: Annotated[Optional[int], typer.Option(help="Seed of the validation designs (default: the DOE's + 1)")] = None,
    config: Annotated[Optional[Path], typer.Option(help="The DOE's config, when not at its stored path")] = None,
    set_: SetOpt = None,
    json_: JsonOpt = None,
) -> None:
    """Fit RBF surrogates of every response from DIR/doe.sqlite and test them on fresh designs."""
    from .config import parse_overrides
    from .fitting import fit_doe
    from .study import StudyDir

    _seed(seed)
    cfg = None
    if config is not None or set_:  # the DOE's own config otherwise (StudyDir.config)
        cfg = StudyDir(doe_dir).config(config, parse_overrides(set_) if set_ else None)
    console = _console(json_)
    with _progress_bar("validation designs", console) as update:
        report = fit_doe(doe_dir, validate=validate, seed=seed, workers=_workers(workers), progress=update, cfg=cfg)
    table = Table(title=f"Surrogates of {doe_dir} (fit {report.fit_time:.1f} s; test: {validate} fresh designs)",
                  title_justify="left")
    table.add_column("response", no_wrap=True)
    for column in ("kernel", "n used", "excluded", "CV R^2", "test RMSE", "test R^2"):
        table.add_column(column, justify="right")
    for name, row in report.responses.items():
        rmse = "-" if row["test_rmse"] is None else f"{row['test_rmse']:.4g} {row['unit']}"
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
    _write_json(json_, report.to_dict())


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
        checks.add_row(name, f"{check.value:.4g}" if not isinstance(check.value, bool) else str(check.value),
                       str(check.limit), "yes" if check.ok else Text("no", style="red"))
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
    robust: Annotated[bool, typer.Option("--robust", help="Then designs meeting failure_probability_max across "
                                         "[dispersion], accepted by a real-landing Monte Carlo")] = False,
    json_: JsonOpt = None,
) -> None:
    """Collaborative optimisation on DIR's surrogates, verified by real landings, vs the baseline."""
    from dataclasses import replace

    from .reproduce import optimize_study
    from .study import StudyDir, optimum_file

    _seed(seed)
    if robust:  # the robust stage lands across [dispersion]: checked before the CO, not after it
        from .reproduce import check_robust_stage

        check_robust_stage(StudyDir(doe_dir).config(), True)
    settings = StudyDir(doe_dir).settings()  # the sizes `rlv reproduce` used in DIR, else the full ones
    if evals is not None and evals < 2 * settings.pop_size:
        raise RlvError(f"--evals: must be >= {2 * settings.pop_size}, got {evals}")
    settings = settings if evals is None else replace(settings, co_evals=evals)
    console = _console(json_)
    with console.status(f"CO with {algorithm.upper()} and real landings of the optimum"):
        study = optimize_study(doe_dir, algorithm, seed=seed, settings=settings, workers=_workers(workers))
    optimum = study.optimum
    console.print(f"CO {algorithm.upper()}: {len(optimum.F)} Pareto points from "
                  f"{optimum.n_system_evals} system evaluations in {optimum.wall_time:.1f} s; "
                  f"saved to {doe_dir / optimum_file(algorithm)} (+ .npz)")
    for note in optimum.notes:
        console.print(f"note: {note}")
    _optimum_tables(console, study)
    console.print("figures: " + ", ".join(study.figures.values()))
    payload = study.to_dict()
    if robust:
        from .robust_design import ROBUST_FULL, ROBUST_QUICK, robust_design

        stage = replace(ROBUST_QUICK if settings.quick else ROBUST_FULL, algorithm=algorithm)
        result = robust_design(doe_dir, settings=settings, robust=stage, workers=_workers(workers),
                               log=lambda message: console.print(message, highlight=False),
                               start=study)
        _robust_table(console, result)
        payload["robust"] = result.to_dict()
    _write_json(json_, payload)


def _robust_table(console: Console, result) -> None:
    """The robust stage's three designs side by side, and its verdict."""
    from .robust_design import comparison_rows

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
    samples: Annotated[Optional[int], typer.Option(help="DOE samples (default 2000, quick 80)", hidden=True)] = None,
    validate: Annotated[Optional[int], typer.Option(help="Validation designs (default 50, quick 10)", hidden=True)] = None,
    evals: Annotated[Optional[int], typer.Option(help="CO system evaluations per algorithm", hidden=True)] = None,
    robust: Annotated[bool, typer.Option("--robust/--no-robust", help="Also the robust stage across [dispersion] "
                                         "(SORA rounds, real-landing Monte Carlos)")] = True,
    set_: SetOpt = None,
    json_: JsonOpt = None,
) -> None:
    """The paper end to end: baseline, DOE, surrogates, CO (AMGA, NSGA-II), checks, robust design, DIR/report.md."""
    from dataclasses import replace

    from .reproduce import FULL, QUICK, check_robust_stage
    from .reproduce import reproduce as run
    from .robust_design import ROBUST_FULL, ROBUST_QUICK

    cfg = _load(config, set_)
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
    console = _console(json_)
    # one bar (rich allows one live display): the DOE's samples, then the validation designs
    with _progress_bar("samples", console) as update:
        summary = run(cfg, out_dir, settings=settings, workers=_workers(workers),
                      log=lambda message: console.print(message), doe_progress=update,
                      fit_progress=update,
                      robust=stage)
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
    _write_json(json_, summary.to_dict())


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
    from .robust.verdict import FAILURE_MODES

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
    console.print(_table(f"Monte Carlo over the touchdown dispersion, seed {result.seed}", rows))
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
        worst.add_row(name, f"{run['value']:.4g}", f"{run['limit']:g}", f"{run['margin']:+.3g}", str(run["sample"]),
                      _where(run["condition"]))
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
    scheduler: Annotated[Optional[str], typer.Option(help="Dask scheduler address, or 'local' for a LocalCluster")] = None,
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
    from .robust import design_config, planned_looks, run_montecarlo, write_worst_conditions
    from .robust.montecarlo import WORST_NAME

    from .robust.montecarlo import check_samples

    check_samples(samples, "--samples")
    if isinstance(subset, bool) or subset < 0 or (subset and (subset < 100 or subset % 10 or subset > 100_000)):
        raise RlvError(f"--subset: must be 0 or a multiple of 10 in [100, 100000], got {subset}")
    cfg = design_config(_load(config, set_), design)
    _seed(seed)
    console = _console(json_)
    looks = planned_looks(samples) if sequential else None
    with _progress_bar("landings", console) as update:
        result = run_montecarlo(cfg, samples, out_dir=out_dir, seed=seed, workers=_workers(workers),
                                scheduler=scheduler, looks=looks, progress=update)
    _montecarlo_tables(console, result)
    worst_path = worst_toml if worst_toml is not None else (out_dir / WORST_NAME if out_dir is not None else None)
    if worst_path is not None:
        write_worst_conditions(result, worst_path)
        console.print(f"worst landings written to {worst_path} as conditions tables", highlight=False)
    if plot is not None:
        from .report import plot_montecarlo

        plot_montecarlo(result, cfg.requirements, plot)
        console.print(f"figure written to {plot}")
    console.print(f"{result.evaluated} landings run now in {result.wall_time:.1f} s"
                  + (f"; stored in {out_dir}" if out_dir is not None else ""))
    payload = result.to_dict()
    if subset:
        payload.update(_subset_estimate(console, cfg, subset, seed, workers, out_dir))
    _write_json(json_, payload)


def _subset_estimate(console: Console, cfg, samples: int, seed: int, workers, out_dir: Optional[Path]) -> dict:
    """P(fail) by subset simulation (docs/robust.md), printed beside the Monte Carlo's."""
    from .landing import load_native_laws
    from .parallel import process_pool
    from .robust import land_conditions
    from .robust.rare import design_failure_probability

    n = _workers(workers)
    memo = None if out_dir is None else out_dir / "subset.sqlite"
    with contextlib.ExitStack() as stack:
        pool = stack.enter_context(process_pool(n, load_native_laws)) if n > 1 else None
        result, made = design_failure_probability(
            cfg, lambda c, conditions: land_conditions(c, conditions, workers=n, pool=pool), samples=samples,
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
    out_toml: Annotated[Optional[Path], typer.Option("--out", help="Write the worst cases as [conditions.*] TOML")] = None,
    set_: SetOpt = None,
    json_: JsonOpt = None,
) -> None:
    """The worst touchdown inside [condition_space] for each requirement, searched on real landings."""
    from .robust import design_config
    from .robust.worstcase import worst_case

    from .robust.verdict import REQUIREMENTS

    names = [n.strip() for n in requirements.split(",") if n.strip()]
    if not names:
        raise RlvError(f"--requirements: name at least one of {', '.join(REQUIREMENTS)} (comma-separated), "
                       f"got {requirements!r}")
    cfg = design_config(_load(config, set_), design)
    _seed(seed)
    console = _console(json_)
    with _progress_bar("landings", console) as update:
        result = worst_case(cfg, requirements=names, store_dir=from_dir, popsize=popsize, maxiter=maxiter,
                            seed=seed, workers=_workers(workers), progress=update)
    table = Table(title=f"Worst cases over the condition space ({result.landings} real landings)", title_justify="left")
    for column in ("requirement", "value", "limit", "margin", "found by"):
        table.add_column(column, justify="right")
    table.add_column("condition")
    for name, case in result.cases.items():
        table.add_row(name, f"{case.value:.4g}", f"{case.limit:g}",
                      f"{case.margin:+.3g}" + (" FAILS" if case.fails else ""), case.found_by, _where(case.condition))
    console.print(table)
    for note in result.notes:
        console.print(f"note: {note}")
    for item in result.untrusted[:5]:
        console.print(f"untrusted landing at {_where(item['condition'])}: {item['error']}")
    if out_toml is not None:
        write_text_whole(out_toml, result.to_toml())
        console.print(f"worst cases written to {out_toml} as conditions tables")
    console.print(f"{result.wall_time:.1f} s")
    _write_json(json_, result.to_dict())


def main() -> None:  # pragma: no cover - console entry point
    app()
