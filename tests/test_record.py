"""Recordings (rerun) and figures (matplotlib): written, read back, compared with their sources.

The recordings are read back with rerun's own reader (rerun.chunk.RrdReader, rerun-sdk 0.41) and
checked with `rerun rrd verify`; no test opens a viewer or needs a display.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rlv_mujoco import record
from rlv_mujoco.config import load_config, with_overrides
from rlv_mujoco.errors import RlvError
from rlv_mujoco.landing import simulate
from rlv_mujoco.figures import plot_landing

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "reference.toml"
RERUN_CLI = Path(sys.executable).with_name("rerun")


@pytest.fixture(autouse=True)
def _recording_on(monkeypatch):
    monkeypatch.delenv("RERUN", raising=False)


@pytest.fixture(scope="module")
def cfg():
    return load_config(CONFIG)


@pytest.fixture(scope="module")
def landing(cfg):
    return simulate(cfg, "cond1", duration=0.1, extend=False)


@pytest.fixture(scope="module")
def sloped_landing(cfg):
    return simulate(cfg, "cond2", duration=0.1, extend=False)


def read_entities(path) -> dict[str, list]:
    """Record batches of the recording store, by entity path (rerun's own reader)."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def temporal(batches, column: str) -> tuple[np.ndarray, list]:
    """(time in ns, per-row values) of one component over the temporal chunks of an entity."""
    times, values = [], []
    for batch in batches:
        if "time" in batch.schema.names and column in batch.schema.names:
            times.append(batch.column("time").cast("int64").to_numpy())
            values.extend(batch.column(column).to_pylist())
    order = np.argsort(np.concatenate(times), kind="stable")
    return np.concatenate(times)[order], [values[k] for k in order]


def static_value(batches, column: str):
    for batch in batches:
        if "time" not in batch.schema.names and column in batch.schema.names:
            return batch.column(column).to_pylist()[0]
    raise AssertionError(f"no static {column}")


def verify(path) -> None:
    done = subprocess.run([str(RERUN_CLI), "rrd", "verify", str(path)], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]


# --- landing recording -------------------------------------------------------------------------


def test_landing_recording_has_the_scene_and_plots(cfg, landing, tmp_path):
    path = record.record_landing(cfg, landing, tmp_path / "cond1.rrd")
    assert Path(path) == tmp_path / "cond1.rrd"
    verify(path)
    entities = read_entities(path)
    expected = {"/world/vehicle", "/world/vehicle/hull", "/world/vehicle/cg", "/world/ground",
                "/world/legs/pillars", "/world/legs/shells", "/world/legs/pads", "/plots/acceleration",
                "/plots/strut_force", "/plots/stroke", "/plots/clearance", "/plots/tilt"}
    assert expected <= set(entities)
    # One series per leg, named.
    assert static_value(entities["/plots/strut_force"], "SeriesLines:names") == [f"leg {i}" for i in range(4)]

    # The hull is a cylinder of the body radius, 2 x the CG height long (bottom plane to top).
    assert static_value(entities["/world/vehicle/hull"], "Cylinders3D:radii") == pytest.approx([1.225])
    assert static_value(entities["/world/vehicle/hull"], "Cylinders3D:lengths") == pytest.approx([9.0])


def test_logged_series_equal_the_trajectory(cfg, landing, tmp_path):
    path = record.record_landing(cfg, landing, tmp_path / "cond1.rrd")
    entities = read_entities(path)
    traj = landing.trajectory
    n = len(traj.time)
    assert n == 501  # 0.1 s at 2e-4 s, both ends

    times, force = temporal(entities["/plots/strut_force"], "Scalars:scalars")
    np.testing.assert_array_equal(times, np.round(traj.time * 1e9).astype(np.int64))
    np.testing.assert_array_equal(np.array(force), traj.strut_force)  # (steps, legs), float64, exact

    _, stroke = temporal(entities["/plots/stroke"], "Scalars:scalars")
    np.testing.assert_array_equal(np.array(stroke), traj.stroke)

    # |a| recomputed here from the components, then the components themselves.
    _, accel = temporal(entities["/plots/acceleration"], "Scalars:scalars")
    ax, ay, az = traj.accel.T
    np.testing.assert_allclose(np.array(accel)[:, 0], np.sqrt(ax**2 + ay**2 + az**2), rtol=1e-12)
    np.testing.assert_array_equal(np.array(accel)[:, 1:], traj.accel)
    # The strut force peak in the file is the response reported for the landing (f_max).
    assert np.max(force) == pytest.approx(landing.f_max, rel=1e-12)


def test_3d_frames_follow_the_stride_and_the_body_pose(cfg, landing, tmp_path):
    path = record.record_landing(cfg, landing, tmp_path / "cond1.rrd", stride=7)
    entities = read_entities(path)
    traj = landing.trajectory
    # Rows 0, 7, ..., 497 and the last one, 500: 72 + 1 frames.
    frames = list(range(0, 501, 7)) + [500]
    times, translation = temporal(entities["/world/vehicle"], "Transform3D:translation")
    np.testing.assert_array_equal(times, np.round(traj.time[frames] * 1e9).astype(np.int64))
    np.testing.assert_allclose(np.array(translation)[:, 0], traj.qpos[frames, 0:3], atol=1e-5)  # float32
    _, quaternion = temporal(entities["/world/vehicle"], "Transform3D:quaternion")
    wxyz = traj.qpos[frames, 3:7]
    np.testing.assert_allclose(np.array(quaternion)[:, 0], wxyz[:, [1, 2, 3, 0]], atol=1e-6)  # x,y,z,w


def _hard_points_by_hand(cfg, qpos: np.ndarray) -> np.ndarray:
    """World A, B and C of each leg from docs/model.md's frames, without MuJoCo: (rows, 3, legs, 3).

    Body frame origin at the CG; a paper point (x, y, z) of leg i is x r_i + (y - h) k + z t_i;
    the shell turns about B by the hinge angle about t_i (angle 0 = deployed C).
    """
    h = cfg.vehicle.cg_height
    body = Rotation.from_quat(qpos[:, 3:7], scalar_first=True)
    out = np.empty((len(qpos), 3, 4, 3))
    for i in range(4):
        phi = i * math.pi / 2
        r, k = np.array([math.cos(phi), math.sin(phi), 0.0]), np.array([0.0, 0.0, 1.0])
        t = np.cross(k, r)

        def to_body(p):
            return p[0] * r + (p[1] - h) * k + p[2] * t

        a, b, c = to_body(cfg.leg.a), to_body(cfg.leg.b), to_body(cfg.leg.c)
        hinge = Rotation.from_rotvec(np.outer(qpos[:, 7 + i], t))
        for j, point in enumerate((a, b, b + hinge.apply(c - b))):
            out[:, j, i] = qpos[:, 0:3] + body.apply(point)
    return out


@pytest.fixture(scope="module")
def tilted_landing(cfg):
    """A landing begun 25 deg nose-down toward between legs 0 and 1: one pad touches first, the
    body turns and the hinges move, so a quaternion-order or hinge-axis slip would show."""
    tilted = with_overrides(cfg, {"conditions.cond2.pitch_deg": 25.0, "conditions.cond2.pitch_heading_deg": 40.0})
    return tilted, simulate(tilted, "cond2", duration=0.15, extend=False)


@pytest.mark.parametrize("compiled", [True, False])
def test_recorded_hard_points_match_kinematics_worked_by_hand(tilted_landing, compiled):
    cfg, _ = tilted_landing
    traj = simulate(cfg, "cond2", duration=0.15, compiled=compiled, extend=False).trajectory
    hinges = traj.qpos[:, 7:11]
    assert np.ptp(hinges, axis=0).max() > 0.01  # the hinges do move (rad)
    tilt = Rotation.from_quat(traj.qpos[:, 3:7], scalar_first=True).magnitude()
    assert np.degrees(tilt).min() > 20.0
    np.testing.assert_allclose(traj.hard_points, _hard_points_by_hand(cfg, traj.qpos), atol=1e-9)


def test_leg_positions_in_the_file_are_the_recorded_ones(tilted_landing, tmp_path):
    cfg, tilted = tilted_landing
    path = record.record_landing(cfg, tilted, tmp_path / "tilted.rrd", stride=25)
    entities = read_entities(path)
    frames = list(range(0, 751, 25))
    a, b, c = (tilted.trajectory.hard_points[frames, j] for j in range(3))
    _, pads = temporal(entities["/world/legs/pads"], "Points3D:positions")
    np.testing.assert_allclose(np.array(pads), c, atol=2e-5)  # (frames, legs, 3), float32
    _, pillars = temporal(entities["/world/legs/pillars"], "LineStrips3D:strips")
    strips = np.array(pillars)  # (frames, legs, 2 points, 3)
    np.testing.assert_allclose(strips[:, :, 0], a, atol=2e-5)
    np.testing.assert_allclose(strips[:, :, 1], c, atol=2e-5)
    _, shells = temporal(entities["/world/legs/shells"], "LineStrips3D:strips")
    np.testing.assert_allclose(np.array(shells)[:, :, 0], b, atol=2e-5)
    np.testing.assert_allclose(np.array(shells)[:, :, 1], c, atol=2e-5)


def test_sloped_ground_patch_lies_in_the_inclined_plane(cfg, sloped_landing, tmp_path):
    path = record.record_landing(cfg, sloped_landing, tmp_path / "cond2.rrd")
    entities = read_entities(path)
    corners = np.array(static_value(entities["/world/ground"], "Mesh3D:vertex_positions"))
    # cond2: 2 deg slope, downhill toward leg 0 (+x): normal (sin 2deg, 0, cos 2deg).
    normal = np.array([math.sin(math.radians(2.0)), 0.0, math.cos(math.radians(2.0))])
    np.testing.assert_allclose(corners @ normal, 0.0, atol=1e-5)
    # Tilted about the y axis only: the corners' heights span 2 x half-size x sin(2 deg).
    assert np.ptp(corners[:, 2]) == pytest.approx(2 * 8.0 * math.sin(math.radians(2.0)), rel=1e-5)


def test_height_field_ground_is_drawn_as_its_surface(cfg, tmp_path):
    from rlv_mujoco import terrain

    rough = with_overrides(cfg, {"ground": {"kind": "hfield", "size": [6.0, 6.0], "resolution": 0.25,
                                            "amplitude": 0.05, "wavelength": 1.5, "seed": 3}})
    landing = simulate(rough, "cond2", duration=0.05, extend=False)
    entities = read_entities(record.record_landing(rough, landing, tmp_path / "rough.rrd"))
    vertices = np.array(static_value(entities["/world/ground"], "Mesh3D:vertex_positions"))
    hmap = terrain.height_map(rough.ground)
    assert len(vertices) == hmap.heights.size
    # cond2's 2 deg slope tilts the map about y: undo it by hand, then the heights are the map's.
    s, c = math.sin(math.radians(2.0)), math.cos(math.radians(2.0))
    untilt = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    local = vertices @ untilt.T
    np.testing.assert_allclose(local[:, 2], hmap.heights.ravel(), atol=1e-5)  # float32
    np.testing.assert_allclose(local[:, 0], np.tile(hmap.x, hmap.shape[0]), atol=1e-5)


def test_landing_recording_carries_a_blueprint_with_3d_beside_plots(cfg, landing, tmp_path):
    from rerun.chunk import RrdReader

    path = record.record_landing(cfg, landing, tmp_path / "cond1.rrd")
    reader = RrdReader(path)
    (blueprint,) = reader.blueprints()
    kinds = []
    for chunk in reader.stream(store=blueprint).to_chunks():
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            kinds += [k[0] for k in batch.column("ViewBlueprint:class_identifier").to_pylist()]
    assert kinds.count("3D") == 1
    assert kinds.count("TimeSeries") == 5


def test_rerun_off_writes_nothing(cfg, landing, tmp_path, monkeypatch):
    monkeypatch.setenv("RERUN", "off")
    target = tmp_path / "off.rrd"
    assert record.record_landing(cfg, landing, target) == target
    assert not target.exists()
    assert record.record_deploy(cfg, tmp_path / "off_deploy.rrd") == tmp_path / "off_deploy.rrd"
    assert not (tmp_path / "off_deploy.rrd").exists()


def test_landing_recording_bad_input(cfg, landing, tmp_path):
    bare = dataclasses.replace(landing, trajectory=None)
    with pytest.raises(RlvError, match="trajectory"):
        record.record_landing(cfg, bare, tmp_path / "x.rrd")
    with pytest.raises(RlvError, match="stride"):
        record.record_landing(cfg, landing, tmp_path / "x.rrd", stride=0)
    with pytest.raises(RlvError, match="does not exist"):
        record.record_landing(cfg, landing, tmp_path / "missing" / "x.rrd")


# --- deploy sequence --------------------------------------------------------------------------


def test_deploy_recording_verifies_and_plots_the_pillar_length(cfg, tmp_path):
    path = record.record_deploy(cfg, tmp_path / "deploy.rrd")
    verify(path)
    entities = read_entities(path)
    _, angle = temporal(entities["/plots/shell_angle"], "Scalars:scalars")
    _, length = temporal(entities["/plots/pillar_length/length"], "Scalars:scalars")
    angle, length = np.array(angle)[:, 0], np.array(length)[:, 0]
    # Pillar length |A - shell end| by hand: B = (0.9, 0.3), l = |BC|, A = (1.12, 1.75, 0).
    shell = math.hypot(4.05 - 0.90, -1.10 - 0.30)
    theta = np.radians(angle)
    by_hand = np.hypot(0.90 + shell * np.sin(theta) - 1.12, 0.30 + shell * np.cos(theta) - 1.75)
    np.testing.assert_allclose(length, by_hand, rtol=1e-12)
    # From stowed (0 deg) to deployed; the shortest pillar is at the dead point (docs/model.md values).
    assert angle[0] == 0.0
    assert length[-1] == pytest.approx(4.0875, abs=1e-4)
    assert length.min() == pytest.approx(1.9805, abs=1e-4)
    assert angle[np.argmin(length)] == pytest.approx(8.627, abs=1e-3)
    # States E, D, C marked with their pillar lengths.
    _, marks = temporal(entities["/plots/pillar_length/states"], "Scalars:scalars")
    l_stow = math.hypot(0.90 - 1.12, 0.30 + shell - 1.75)
    np.testing.assert_allclose(np.array(marks)[:, 0], [l_stow, 1.9805, 4.0875], atol=1e-4)


def test_deploy_shell_angle_timeline_counts_tenths_of_a_degree(cfg, tmp_path):
    from rerun.chunk import RrdReader

    path = record.record_deploy(cfg, tmp_path / "deploy.rrd")
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path == "/plots/pillar_length/states":
            batch = chunk.to_record_batch()
            ticks = batch.column("shell_angle").to_pylist()
            assert ticks == [0, 86, round(10 * math.degrees(math.atan2(3.15, -1.40)))]
            return
    raise AssertionError("no state markers")


# --- viewer ------------------------------------------------------------------------------------


def test_open_viewer_without_display_says_what_to_do(tmp_path, monkeypatch):
    target = tmp_path / "x.rrd"
    target.write_bytes(b"")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")

    def no_spawn(*args, **kwargs):
        raise AssertionError("a viewer was started")

    monkeypatch.setattr(record.subprocess, "Popen", no_spawn)
    with pytest.raises(RlvError, match="no display") as caught:
        record.open_viewer(target)
    message = str(caught.value)
    assert "\n" not in message and "rerun x.rrd" in message and "--web-viewer" in message


def test_open_viewer_reports_a_viewer_that_fails_to_start(tmp_path, monkeypatch):
    # A stand-in for the rerun executable that fails the way a viewer without a GPU driver does.
    target = tmp_path / "x.rrd"
    target.write_bytes(b"")
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # the viewer log goes here
    failing = "import sys; sys.stderr.write('\\x1b[31mERROR\\x1b[0m Error: no usable GPU adapter\\n'); sys.exit(1)"
    monkeypatch.setattr(record, "_rerun_executable", lambda: [sys.executable, "-c", failing])
    with pytest.raises(RlvError, match="failed to start .*Error: no usable GPU adapter") as caught:
        record.open_viewer(target, startup_wait=20.0)
    assert "\x1b" not in str(caught.value) and "\n" not in str(caught.value)
    assert str(tmp_path) in str(caught.value)  # it says where the full log is


def test_open_viewer_returns_the_running_viewer(tmp_path, monkeypatch):
    target = tmp_path / "x.rrd"
    target.write_bytes(b"")
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.setattr(record, "_rerun_executable", lambda: [sys.executable, "-c", "import time; time.sleep(30)"])
    viewer = record.open_viewer(target, startup_wait=0.2)
    try:
        assert viewer.poll() is None  # still running after the startup wait
        assert viewer.args[-1] == str(target)
    finally:
        viewer.kill()
        viewer.wait()


def test_open_viewer_missing_file(tmp_path):
    with pytest.raises(RlvError, match="no recording"):
        record.open_viewer(tmp_path / "absent.rrd")


# --- figures ----------------------------------------------------------------------------------


def test_plot_landing_writes_a_png(landing, tmp_path):
    from matplotlib.image import imread

    path = plot_landing(landing, tmp_path / "cond1.png")
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    image = imread(path)
    assert image.shape[0] > 500 and image.shape[1] > 500
    assert np.ptp(image[..., :3]) > 0.5  # something is drawn, not a blank page


def test_plot_landing_bad_input(landing, tmp_path):
    with pytest.raises(RlvError, match="trajectory"):
        plot_landing(dataclasses.replace(landing, trajectory=None), tmp_path / "x.png")
    with pytest.raises(RlvError, match="does not exist"):
        plot_landing(landing, tmp_path / "missing" / "x.png")
