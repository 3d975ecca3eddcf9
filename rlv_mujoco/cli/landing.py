"""`rlv config`, `geometry`, `model`, `simulate`, `compare`, `view`: one design, one landing."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from .. import display
from .. import responses as registry
from ..configdoc import config_defaults, config_toml
from ..errors import RlvError, shown, write_text_whole
from ..figures import plot_comparison, plot_landing
from ..geometry import geometry as leg_geometry
from ..landing import compare_paths
from ..landing import simulate as land
from ..native_model import model_xml
from ..record import open_viewer, record_deploy, record_landing, recording_enabled
from ..timeseries import write_csv
from ..vehicle import TIMESTEP
from .app import (
    ConfigArg, JsonOpt, SetOpt, command, console_for, load_cfg, out, quantity_table,
    write_json_output,
)


# --- config --------------------------------------------------------------------------------------


@command("config")
def config_(config: ConfigArg, set_: SetOpt = None, json_: JsonOpt = None) -> None:
    """Print the config a run uses, overrides applied, as TOML (defaults shown as comments); it
    loads back to the same config. Every key is described in docs/config.md."""
    cfg = load_cfg(config, set_)
    typer.echo(config_toml(cfg), nl=False, err=json_ == "-")
    write_json_output(json_, {"source": cfg.source, "digest": cfg.digest(), "config": cfg.raw,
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
    cfg = load_cfg(config, set_)
    g = leg_geometry(cfg)
    req = cfg.requirements
    met = g.meets(cfg)
    console = console_for(json_)
    console.print(
        quantity_table(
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
    write_json_output(json_, payload)
    if rrd is not None and g.valid:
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
    cfg = load_cfg(config, set_)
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
    rows = []
    for entry in registry.LANDING_RESPONSES:
        value, limit = entry.value(result), entry.limit(cfg.requirements)
        unit = entry.display_unit + (f" at {getattr(result, entry.time):.3f} s" if entry.time else "")
        if entry.sense in ("max", "min"):
            unit += f" ({entry.display_limit(limit)})"
        if entry.sense is not None and not entry.meets(value, limit):
            unit += " FAILS"
        rows.append((f"{entry.label} {entry.name}", entry.display(value), unit.strip()))
    per_leg = [entry for entry in registry.LANDING_RESPONSES if entry.per_leg]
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


def _timestep(timestep: float | None, default: float | None = None) -> float | None:
    """``--timestep`` checked; without it ``default`` (None: each physics path's own step)."""
    if timestep is None:
        return default
    if not (timestep > 0 and math.isfinite(timestep)):
        raise RlvError(f"--timestep: must be > 0, got {timestep:g}")
    return timestep


@command(outputs=("rrd", "plot", "csv"))
def simulate(
    config: ConfigArg,
    condition: ConditionOpt,
    set_: SetOpt = None,
    json_: JsonOpt = None,
    rrd: Annotated[Optional[Path], typer.Option(help="Also record the landing for the rerun viewer")] = None,
    plot: Annotated[Optional[Path], typer.Option(help="Also plot the landing to FILE.png")] = None,
    csv: Annotated[Optional[Path], typer.Option(help="Also write its time series to FILE.csv (every channel, "
                                                     "SI units in the header)")] = None,
    timestep: TimestepOpt = None,
) -> None:
    """Simulate one landing and report its responses."""
    cfg = load_cfg(config, set_)
    dt = _timestep(timestep)
    result = land(cfg, condition, timestep=dt, record=rrd is not None or plot is not None or csv is not None)
    console = console_for(json_)
    console.print(quantity_table(f"Landing {condition} ({config}, {cfg.physics.model} physics)", landing_rows(result, cfg)))
    for note in result.notes:
        console.print(f"note: {note}")
    write_json_output(json_, result.to_dict())
    if rrd is not None:
        if recording_enabled():
            record_landing(cfg, result, rrd)
            console.print(f"recording written to {rrd} (open it with: rlv view {rrd})")
        else:
            console.print(f"RERUN=off: recording disabled, {rrd} not written")
    if plot is not None:
        plot_landing(result, plot)
        console.print(f"plot written to {plot}")
    if csv is not None:
        write_csv(result, csv)
        console.print(f"time series written to {csv} ({len(result.trajectory.time)} rows)")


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
    cfg = load_cfg(config, set_)
    dt = _timestep(timestep, TIMESTEP)  # both paths at one step: the differences are the models'
    result = compare_paths(cfg, condition, timestep=dt, record=plot is not None)
    console = console_for(json_)
    table = Table(title=f"Landing {condition}, callbacks vs native ({config})", title_justify="left")
    for column in ("response", "callbacks", "native", "difference", "unit"):
        table.add_column(column, justify="right" if column != "response" else "left")
    for key, difference in result.differences().items():  # the registry's display units, as in simulate
        table.add_row(key, display.number(key, getattr(result.callbacks, key)),
                      display.number(key, getattr(result.native, key)),
                      "-" if difference is None else f"{100 * difference:+.2f} %", display.unit(key))
    for key in ("energy_error", "wall_time"):
        table.add_row(key, display.number(key, getattr(result.callbacks, key), 3),
                      display.number(key, getattr(result.native, key), 3), "", display.unit(key, "s"))
    console.print(table)
    for note in result.native.notes:
        console.print(f"note: {note}")
    write_json_output(json_, result.to_dict())
    if plot is not None:
        plot_comparison(result.callbacks, result.native, plot)
        console.print(f"figure written to {plot}")


@command()
def view(recording: Annotated[Path, typer.Argument(help="A .rrd recording")]) -> None:
    """Open a recording in the rerun viewer."""
    if not recording.is_file():
        raise RlvError(f"{recording}: no such recording")
    open_viewer(recording)


