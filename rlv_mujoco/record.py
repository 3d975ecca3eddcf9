"""Rerun recordings of a landing and of the deploy sequence; the one module that imports rerun.

A landing recording holds the 3D scene (body cylinder moving with the body pose, each leg's
pillar A->C and shell B->C, the footpads, the ground: a plane patch or the height field, the CG)
and the time series (CG acceleration, strut force and stroke per leg, rim clearance, tilt) on a
``time`` timeline in seconds. The world positions of A, B and C are MuJoCo's own site positions, recorded at every
step of the landing (``Trajectory.hard_points``), so what the viewer shows is what was simulated.
Whole trajectories go in as columns (``send_columns``), one call per entity.

rerun is imported inside the functions: the rest of the package (and a DOE worker) never pays
for it. ``RERUN=off`` in the environment disables recording: the functions then write nothing.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from . import terrain
from .config import Config
from .errors import GeometryError, RlvError, writable_file
from .geometry import geometry, pillar_length, shell_end
from .landing import LandingResult
from . import responses as registry
from .vehicle import condition_ground_normal, quat_between

APPLICATION_ID = "rlv_mujoco"
# Simulation steps per 3D frame: 2 ms at the default timestep, so the ~20 ms impact peak spans
# ten frames when scrubbing (the plots keep every step). The fixed costs of a recording (blueprint,
# file) dominate: strides 10 and 20 cost the same within noise (benchmarks/recording.py).
DEFAULT_STRIDE = 10
GROUND_HALF_SIZE = 8.0  # m, half side of the ground patch drawn around the touchdown point
LEG_COLORS = np.array(
    [[228, 26, 28], [55, 126, 184], [77, 175, 74], [152, 78, 163], [255, 127, 0], [166, 86, 40]],
    dtype=np.uint8,
)
_LINE_RADIUS = 0.05  # m, drawn radius of pillars and shells
_YELLOW = [255, 215, 0]


def _rerun():
    try:
        import rerun
        import rerun.blueprint
    except ImportError as exc:  # pragma: no cover - rerun-sdk is a dependency
        raise RlvError("recording needs the rerun-sdk package: pip install rerun-sdk==0.41.0") from exc
    return rerun


def recording_enabled() -> bool:
    """False when the environment says ``RERUN=off`` (or 0, false, no), as rerun itself reads it.

    Checked before any stream is made: a disabled rerun stream warns on stderr at every call.
    """
    return os.environ.get("RERUN", "").strip().lower() not in ("0", "false", "off", "no")


def _leg_color(i: int) -> np.ndarray:
    return LEG_COLORS[i % len(LEG_COLORS)]


def _time_index(rr, seconds: np.ndarray):
    return [rr.TimeColumn("time", duration=np.asarray(seconds, float))]


def _plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane with this normal (the first in the x-z plane)."""
    u = np.cross([0.0, 1.0, 0.0], normal)
    u /= np.linalg.norm(u)
    return u, np.cross(normal, u)


# --- landing -------------------------------------------------------------------------------------


def frame_indices(n: int, stride: int) -> np.ndarray:
    """Trajectory rows drawn in 3D: every ``stride``-th step, and always the last one."""
    frames = np.arange(0, n, stride)
    if frames[-1] != n - 1:
        frames = np.append(frames, n - 1)
    return frames


def _landing_blueprint(rrb, cfg: Config):
    legend = rrb.PlotLegend(corner=rrb.Corner2D.RightTop)

    def plot(origin: str, name: str):
        return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=legend)

    plots = rrb.Vertical(
        plot("/plots/acceleration", "CG acceleration (m/s²)"),
        plot("/plots/strut_force", "strut force (N)"),
        plot("/plots/stroke", "stroke (m)"),
        rrb.Horizontal(plot("/plots/clearance", "clearance (m)"), plot("/plots/tilt", "tilt (deg)")),
    )
    # Looking at the vehicle from between legs 3 and 0, a little above the CG.
    reach = 1.5 * (cfg.leg.c[0] + cfg.vehicle.cg_height)
    eye = rrb.EyeControls3D(
        position=[0.8 * reach, -0.8 * reach, 0.6 * reach],
        look_target=[0.0, 0.0, 0.5 * cfg.vehicle.cg_height],
        eye_up=[0.0, 0.0, 1.0],
    )
    scene = rrb.Vertical(
        rrb.Spatial3DView(origin="/world", name="landing", eye_controls=eye),
        rrb.TextDocumentView(origin="/summary", name="responses"),
        row_shares=[5, 1],
    )
    return rrb.Blueprint(
        rrb.Horizontal(scene, plots, column_shares=[3, 2]),
        rrb.TimePanel(timeline="time", state="collapsed"),
        collapse_panels=True,
    )


def _summary_markdown(result: LandingResult) -> str:
    lines = [f"**{result.condition}**", ""]
    for entry in registry.LANDING_RESPONSES:  # every response of the registry, as the tables show it
        at = f" at t = {getattr(result, entry.time):.3f} s" if entry.time else ""
        unit = f" {entry.display_unit}" if entry.display_unit else ""
        lines.append(f"- {entry.name} = {entry.display(entry.value(result))}{unit}{at}")
    return "\n".join(lines)


def _log_ground(rr, rec, cfg: Config, normal: np.ndarray) -> None:
    """The ground: for a plane, a square patch through the origin (inclined with the slope) with a
    1 m grid; for a height field, its surface as MuJoCo triangulates it, shaded by height."""
    if cfg.ground.kind == "hfield":
        hmap = terrain.height_map(cfg.ground)
        turn = Rotation.from_quat(quat_between([0, 0, 1], normal), scalar_first=True).as_matrix()
        vertices, normals, triangles = terrain.surface_mesh(hmap, turn)
        heights = hmap.heights.ravel()
        span = max(float(np.ptp(heights)), 1e-9)
        shade = ((heights - heights.min()) / span)[:, None]  # low: dark green, high: light sand
        colors = ((1 - shade) * [96, 120, 80] + shade * [200, 190, 150]).astype(np.uint8)
        rec.log("world/ground", rr.Mesh3D(vertex_positions=vertices, vertex_normals=normals,
                                          vertex_colors=colors, triangle_indices=triangles), static=True)
        return
    u, v = _plane_basis(normal)
    h = GROUND_HALF_SIZE
    corners = np.array([-h * u - h * v, h * u - h * v, h * u + h * v, -h * u + h * v])
    rec.log(
        "world/ground",
        rr.Mesh3D(
            vertex_positions=corners,
            triangle_indices=[[0, 1, 2], [0, 2, 3]],
            vertex_normals=np.tile(normal, (4, 1)),
            albedo_factor=[140, 153, 128, 255],
        ),
        static=True,
    )
    ticks = np.arange(-h, h + 0.5, 1.0)
    lift = 2e-3 * normal  # just above the patch, so the grid is not hidden in it
    ends = np.array([-h, h])[:, None]
    along_v = ticks[:, None, None] * u + ends[None] * v  # (lines, 2, 3)
    along_u = ends[None] * u + ticks[:, None, None] * v
    strips = np.concatenate([along_v, along_u]) + lift
    rec.log(
        "world/ground/grid",
        rr.LineStrips3D(strips, radii=rr.Radius.ui_points(0.5), colors=[90, 100, 80]),
        static=True,
    )


def record_landing(cfg: Config, result: LandingResult, path, stride: int = DEFAULT_STRIDE) -> Path:
    """Write a rerun recording (.rrd) of a simulated landing and return its path.

    ``result`` must carry its trajectory (``simulate(..., record=True)``, the default). The time
    series are logged at every simulation step; the 3D scene every ``stride`` steps. With
    ``RERUN=off`` in the environment nothing is written.
    """
    traj = result.trajectory
    if traj is None:
        raise RlvError("the landing result has no trajectory: simulate it with record=True")
    if not isinstance(stride, (int, np.integer)) or stride < 1:
        raise RlvError(f"stride must be a positive whole number of steps, got {stride!r}")
    legs = cfg.vehicle.legs
    if traj.hard_points.shape[1:] != (3, legs, 3):
        raise RlvError(
            f"the trajectory carries {traj.hard_points.shape[2]} legs but the config has {legs}: "
            "record the landing with the config it was simulated with"
        )
    path = writable_file(path)
    if not recording_enabled():
        return path
    rr = _rerun()
    with _stream(rr, path, _landing_blueprint(rr.blueprint, cfg)) as rec:
        _send_scene(rr, rec, cfg, result.condition)
        _send_trajectory(rr, rec, result, stride, legs)
    return path


@contextlib.contextmanager
def _stream(rr, path: Path, blueprint):
    """A recording stream writing to ``path`` with ``blueprint`` as its default layout; closed
    (flushed, the file complete) on leaving."""
    rec = rr.RecordingStream(APPLICATION_ID, send_properties=False)
    try:
        rec.save(path, default_blueprint=blueprint)
    except RuntimeError as exc:  # rerun's own "Failed to create file" (checked before, rarely seen)
        raise RlvError(f"cannot write {path}: {' '.join(str(exc).split())}") from None
    try:
        yield rec
    finally:
        rec.disconnect()


def _strips(rr, starts: np.ndarray, ends: np.ndarray):
    """Two-point line strips start -> end as one Arrow array (rerun's numpy path loops in Python)."""
    import pyarrow as pa

    kind = rr.components.LineStrip3DBatch._ARROW_DATATYPE
    points = np.stack([starts, ends], axis=-2).astype(np.float32).ravel()
    flat = pa.FixedSizeListArray.from_arrays(pa.array(points), type=kind.value_type)
    return pa.ListArray.from_arrays(pa.array(np.arange(0, len(points) // 3 + 1, 2, dtype=np.int32)), flat, type=kind)


def _send_scene(rr, rec, cfg: Config, condition: str) -> None:
    """What the config and the condition fix: axes, ground, hull, CG, and the plots' and legs' styles."""
    legs = cfg.vehicle.legs
    rec.send_recording_name(f"landing {condition}")
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _log_ground(rr, rec, cfg, condition_ground_normal(cfg.condition(condition)))
    leg_names = [f"leg {i}" for i in range(legs)]
    leg_colors = [_leg_color(i) for i in range(legs)]
    # One entity per plot, one series per leg or component.
    for entity, names, colors in (
        ("plots/acceleration", ["|a|", "a_x", "a_y", "a_z"], [_YELLOW, [228, 26, 28], [77, 175, 74], [55, 126, 184]]),
        ("plots/strut_force", leg_names, leg_colors),
        ("plots/stroke", leg_names, leg_colors),
        ("plots/clearance", ["clearance"], [_YELLOW]),
        ("plots/tilt", ["tilt"], [_YELLOW]),
    ):
        rec.log(entity, rr.SeriesLines(names=names, colors=colors), static=True)
    veh = cfg.vehicle
    # Body frame origin at the CG: the cylinder runs from the bottom plane to twice the CG height.
    rec.log(
        "world/vehicle/hull",
        rr.Cylinders3D(lengths=[2 * veh.cg_height], radii=[veh.radius], centers=[[0, 0, 0]],
                       colors=[[200, 200, 215, 90]],
                       fill_mode=rr.components.FillMode.TransparentFillMajorWireframe),
        static=True,
    )
    rec.log("world/vehicle/cg", rr.Points3D([[0, 0, 0]], radii=0.12, colors=_YELLOW, labels="CG"), static=True)
    # Legs: one entity per part, instance i = leg i in every frame.
    rec.log("world/legs/pillars", rr.LineStrips3D.from_fields(radii=[_LINE_RADIUS] * legs, colors=leg_colors),
            static=True)
    rec.log("world/legs/shells", rr.LineStrips3D.from_fields(radii=[0.8 * _LINE_RADIUS] * legs,
                                                            colors=[[70, 80, 100]] * legs), static=True)
    rec.log("world/legs/pads", rr.Points3D.from_fields(radii=[cfg.leg.pad_radius] * legs,
                                                       colors=[[205, 128, 50]] * legs,
                                                       labels=leg_names, show_labels=False), static=True)


def _send_trajectory(rr, rec, result: LandingResult, stride: int, legs: int) -> None:
    """The landing's responses, its time series at every step and its 3D frames every ``stride``."""
    traj = result.trajectory
    rec.log("summary", rr.TextDocument(_summary_markdown(result), media_type="text/markdown"), static=True)
    times = _time_index(rr, traj.time)
    accel = traj.accel
    for entity, values in (
        ("plots/acceleration", np.column_stack([np.linalg.norm(accel, axis=1), accel])),
        ("plots/strut_force", traj.strut_force),
        ("plots/stroke", traj.stroke),
        ("plots/clearance", traj.clearance),
        ("plots/tilt", traj.tilt_deg),
    ):
        rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=values))

    frames = frame_indices(len(traj.time), stride)
    frame_times = _time_index(rr, traj.time[frames])
    qpos = traj.qpos[frames]
    rec.send_columns(
        "world/vehicle",
        indexes=frame_times,
        columns=rr.Transform3D.columns(translation=qpos[:, 0:3], quaternion=qpos[:, [4, 5, 6, 3]]),
    )
    rec.log("world/cg_path", rr.LineStrips3D([qpos[:, 0:3]], radii=rr.Radius.ui_points(1.0), colors=_YELLOW),
            static=True)
    a, b, c = (traj.hard_points[frames, j] for j in range(3))  # (frames, legs, 3) each
    per_frame = np.full(len(frames), legs)
    for part, start in (("pillars", a), ("shells", b)):
        column = rr.LineStrips3D.columns(strips=_strips(rr, start, c)).partition(per_frame)
        rec.send_columns(f"world/legs/{part}", indexes=frame_times, columns=column)
    rec.send_columns("world/legs/pads", indexes=frame_times,
                     columns=rr.Points3D.columns(positions=c.reshape(-1, 3)).partition(per_frame))


# --- deploy sequence -------------------------------------------------------------------------


def deploy_angles(cfg: Config, step_deg: float = 0.1) -> np.ndarray:
    """Shell angles (deg from stowed BE) of the deploy animation: a grid plus D and C exactly."""
    geo = geometry(cfg)
    grid = np.arange(0.0, geo.deploy_angle_deg, step_deg)
    return np.unique(np.concatenate([grid, [geo.alpha_deg, geo.deploy_angle_deg]]))


def record_deploy(cfg: Config, path, duration: float = 4.0) -> Path:
    """Write a rerun recording of the deploy sequence (stowed E, dead point D, deployed C).

    Leg 0 in the paper frame (x radial, y up the axis). The shell turns about B at a uniform
    rate over ``duration`` seconds of the ``time`` timeline; the same rows carry a
    ``shell_angle`` sequence timeline counting tenths of a degree (rerun sequences are whole
    numbers), and the plots show the pillar length (with the retracted length L_ret, whose gap
    to the length at D is the margin e) against it.
    """
    geo = geometry(cfg)
    if geo.deploy_angle_deg <= 0:
        raise GeometryError(f"cannot animate the deploy sequence: {geo.reason}")
    path = writable_file(path)
    if not recording_enabled():
        return path
    rr = _rerun()
    with _stream(rr, path, _deploy_blueprint(rr.blueprint, geo)) as rec:
        _send_deploy(rr, rec, cfg, geo, duration)
    return path


def _deploy_blueprint(rrb, geo):
    # Looking at the leg plane square on, from the tangential (+z) side.
    pts = np.array(list(geo.points.values()))
    middle = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    eye = rrb.EyeControls3D(
        position=middle + [0.0, 0.0, 1.6 * float(np.ptp(pts[:, :2], axis=0).max())],
        look_target=middle,
        eye_up=[0.0, 1.0, 0.0],
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="/leg", name="leg 0, paper frame", eye_controls=eye),
                rrb.TextDocumentView(origin="/summary", name="kinematics"),
                row_shares=[4, 1],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/plots/pillar_length", name="pillar length (m)",
                                   plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.LeftTop)),
                rrb.TimeSeriesView(origin="/plots/shell_angle", name="shell angle (deg)"),
                row_shares=[3, 1],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="shell_angle", state="collapsed", fps=100.0),
        collapse_panels=True,
    )


def _send_deploy(rr, rec, cfg: Config, geo, duration: float) -> None:
    rec.send_recording_name("deploy sequence")
    angles = deploy_angles(cfg)
    rad = np.radians(angles)
    lengths = np.asarray(pillar_length(cfg, rad), float)
    ends = np.array([shell_end(cfg, a) for a in rad])
    indexes = [
        rr.TimeColumn("time", duration=duration * angles / geo.deploy_angle_deg),
        rr.TimeColumn("shell_angle", sequence=np.round(angles * 10).astype(np.int64)),
    ]
    pts = {k: np.asarray(v, float) for k, v in geo.points.items()}
    rec.log("leg", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
    # The body wall (radius R) up to the pillar hinge, seen in section, and its bottom.
    radius = cfg.vehicle.radius
    top = max(pts["A"][1], pts["E"][1]) + 0.5
    rec.log("leg/body", rr.LineStrips3D([[[0, top, 0], [radius, top, 0], [radius, 0, 0], [0, 0, 0]]],
                                        radii=rr.Radius.ui_points(1.5), colors=[150, 150, 165]), static=True)
    labels = {"A": "A", "B": "B", "E": "E stowed", "D": "D dead point", "C": "C deployed"}
    events = [
        f"E stowed: shell angle 0, pillar L_stow = {geo.l_stow:.4f} m",
        f"D dead point: shell angle alpha = {geo.alpha_deg:.3f} deg, pillar L_min = {geo.l_min:.4f} m",
        f"C deployed: shell angle {geo.deploy_angle_deg:.3f} deg, pillar L_max = {geo.l_max:.4f} m",
    ]
    rec.log("leg/states", rr.Points3D([pts[k] for k in labels], labels=list(labels.values()), radii=0.05,
                                      colors=[[200, 200, 200], [200, 200, 200], [55, 126, 184], [228, 26, 28],
                                              [77, 175, 74]]), static=True)
    # The arc swept by the shell end, E -> D -> C.
    rec.log("leg/arc", rr.LineStrips3D([ends], radii=rr.Radius.ui_points(1.0), colors=[120, 120, 120]),
            static=True)
    shell = np.stack([np.tile(pts["B"], (len(ends), 1)), ends], axis=1)
    pillar = np.stack([np.tile(pts["A"], (len(ends), 1)), ends], axis=1)
    rec.log("leg/shell", rr.LineStrips3D.from_fields(radii=0.04, colors=[70, 80, 100]), static=True)
    rec.send_columns("leg/shell", indexes=indexes, columns=rr.LineStrips3D.columns(strips=shell))
    rec.log("leg/pillar", rr.LineStrips3D.from_fields(radii=0.05, colors=[228, 26, 28]), static=True)
    rec.send_columns("leg/pillar", indexes=indexes, columns=rr.LineStrips3D.columns(strips=pillar))
    rec.log("leg/pad", rr.Points3D.from_fields(radii=cfg.leg.pad_radius, colors=[205, 128, 50]), static=True)
    rec.send_columns("leg/pad", indexes=indexes, columns=rr.Points3D.columns(positions=ends))

    rec.log("plots/pillar_length/length", rr.SeriesLines(names="pillar length |A - shell end|",
                                                         colors=[228, 26, 28]), static=True)
    rec.send_columns("plots/pillar_length/length", indexes=indexes, columns=rr.Scalars.columns(scalars=lengths))
    rec.log("plots/pillar_length/retracted", rr.SeriesLines(names="retracted length L_ret",
                                                            colors=[120, 120, 120]), static=True)
    rec.send_columns("plots/pillar_length/retracted", indexes=indexes,
                     columns=rr.Scalars.columns(scalars=np.full(len(angles), geo.retracted_length)))
    rec.log("plots/shell_angle", rr.SeriesLines(names="shell angle from BE", colors=[255, 215, 0]), static=True)
    rec.send_columns("plots/shell_angle", indexes=indexes, columns=rr.Scalars.columns(scalars=angles))

    # The three states as markers on the length plot, at their own rows.
    marks = np.array([0.0, geo.alpha_deg, geo.deploy_angle_deg])
    rec.log("plots/pillar_length/states", rr.SeriesPoints(names="states E, D, C", colors=[255, 255, 255],
                                                          marker_sizes=6), static=True)
    mark_index = [
        rr.TimeColumn("time", duration=duration * marks / geo.deploy_angle_deg),
        rr.TimeColumn("shell_angle", sequence=np.round(marks * 10).astype(np.int64)),
    ]
    rec.send_columns("plots/pillar_length/states", indexes=mark_index,
                     columns=rr.Scalars.columns(scalars=[geo.l_stow, geo.l_min, geo.l_max]))
    rec.send_columns("events", indexes=mark_index, columns=rr.TextLog.columns(text=events))
    status = "valid" if geo.valid else f"INVALID: {geo.reason}"
    rec.log("summary", rr.TextDocument(
        "\n".join([
            f"- topology: {status}",
            f"- alpha = {geo.alpha_deg:.3f} deg (dead point angle, BE to BD)",
            f"- L_stow = {geo.l_stow:.4f} m, L_min = {geo.l_min:.4f} m, L_max = {geo.l_max:.4f} m",
            f"- L_ret = {geo.retracted_length:.4f} m, margin e = L_min - L_ret = {geo.margin:.4f} m",
            "- timeline shell_angle counts tenths of a degree from stowed BE",
        ]), media_type="text/markdown"), static=True)


# --- viewer ------------------------------------------------------------------------------------


def _rerun_executable() -> list[str]:
    beside = Path(sys.executable).with_name("rerun")
    if beside.exists():
        return [str(beside)]
    found = shutil.which("rerun")
    if found:
        return [found]
    return [sys.executable, "-m", "rerun"]


def has_display() -> bool:
    """Whether a native viewer window can open here (always assumed on macOS and Windows)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_viewer(path, startup_wait: float = 2.0) -> subprocess.Popen:
    """Open a recording in the rerun viewer (a separate, detached process); return that process.

    The viewer's output goes to a log file in the temporary directory; if the viewer quits with
    an error within ``startup_wait`` seconds (no GPU driver, say), its last error line is raised.
    """
    path = Path(path)
    if not path.is_file():
        raise RlvError(f"no recording at {path}")
    if not has_display():
        raise RlvError(
            f"no display here ($DISPLAY and $WAYLAND_DISPLAY are unset): copy {path} to a machine "
            f"with a display and run `rerun {path.name}`, or run `rerun --web-viewer {path}` here "
            "and open http://localhost:9090 in a browser (over ssh, forward ports 9090 and 9876)"
        )
    handle, name = tempfile.mkstemp(prefix="rlv-rerun-viewer-", suffix=".log")
    log_path = Path(name)
    with os.fdopen(handle, "wb") as log:
        viewer = subprocess.Popen(
            [*_rerun_executable(), str(path)],
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=log,
            start_new_session=True,
        )
    try:
        code = viewer.wait(timeout=startup_wait)
    except subprocess.TimeoutExpired:
        return viewer  # still running: the window is up
    if code != 0:
        lines = re.sub(r"\x1b\[[0-9;]*m", "", log_path.read_text(errors="replace")).splitlines()
        errors = [line.strip() for line in lines if "error" in line.lower()] or [line.strip() for line in lines if line.strip()]
        reason = errors[-1] if errors else f"exit status {code}"
        raise RlvError(f"the rerun viewer failed to start ({reason[:300]}); full log in {log_path}")
    return viewer


__all__ = [
    "record_landing", "record_deploy", "open_viewer", "frame_indices",
    "deploy_angles", "has_display", "recording_enabled",
]
