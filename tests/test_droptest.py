"""The drop test: pose from the pad heights, recovery of a known shift and known peak errors from a
synthetic measurement, and the errors for malformed CSVs."""

import math

import numpy as np
import pytest

from rlv_mujoco.config import with_overrides
from rlv_mujoco.droptest import compare, droptest, read_measured_csv
from rlv_mujoco.figures import plot_droptest
from rlv_mujoco.errors import RlvError

DURATION = 0.4  # s: the impact peaks are over by 0.2 s after a 0.1 m drop


def _drop_cfg(cfg, heights):
    return with_overrides(cfg, {"conditions.droptest.pad_heights": list(heights)})


def test_equal_pad_heights_level_and_equal_legs(reference_cfg):
    result = droptest(_drop_cfg(reference_cfg, [0.1] * 4), duration=DURATION)
    assert result.initial_tilt_deg == pytest.approx(0.0, abs=1e-9)
    legs = result.simulation.legs
    for key in ("f_max", "s_max"):
        values = [leg[key] for leg in legs]
        assert max(values) - min(values) <= 1e-9 * max(values), key
    # Released at rest 0.1 m up: every pad starts 0.1 m above the ground.
    np.testing.assert_allclose(result.simulation.trajectory.pad_distance[0], 0.1, atol=1e-9)
    # Free fall until contact: sqrt(2 h / g) after release, within one step.
    force = result.simulated["force_0"]
    first = result.simulated["time"][np.argmax(force > 100.0)]
    assert first == pytest.approx(math.sqrt(2 * 0.1 / reference_cfg.vehicle.gravity), abs=2e-3)


def test_pad_heights_set_the_least_squares_tilt(reference_cfg):
    # Pads on +x, +y, -x, -y at radius r: the pad plane's gradient is ((h0-h2)/2r, (h1-h3)/2r).
    heights = [0.14, 0.10, 0.06, 0.10]
    result = droptest(_drop_cfg(reference_cfg, heights), duration=0.2)  # long enough to touch down
    traj = result.simulation.trajectory
    mean_pad = np.mean(traj.pad_distance[0])
    assert mean_pad == pytest.approx(np.mean(heights), abs=1e-6)
    r = reference_cfg.leg.c[0]  # radial position of C; the lock-equilibrium turn moves it < 1 mm
    expected = math.degrees(math.atan((heights[0] - heights[2]) / (2 * r)))
    assert result.initial_tilt_deg == pytest.approx(expected, rel=0.01)
    np.testing.assert_allclose(traj.pad_distance[0], heights, atol=2e-3)


@pytest.fixture(scope="module")
def simulated(reference_cfg):
    return droptest(reference_cfg, duration=DURATION)


def _synthetic_measurement(simulated, shift, scales, noise=0.002, every=5, seed=0):
    """Simulated curves, resampled every ``every`` steps, scaled, shifted in time, with noise
    of ``noise`` times each channel's peak."""
    sim = simulated.simulated
    rng = np.random.default_rng(seed)
    t = sim["time"][::every]
    measured = {"time": t + shift}
    for name, scale in scales.items():
        curve = scale * sim[name][::every]
        measured[name] = curve + rng.normal(0.0, noise * np.abs(curve).max(), t.size)
    return measured


def _write_csv(path, measured):
    names = list(measured)
    rows = np.column_stack([measured[n] for n in names])
    np.savetxt(path, rows, delimiter=",", header=",".join(names), comments="")
    return path


def test_known_shift_and_peak_errors_recovered(tmp_path, reference_cfg, simulated):
    shift = 0.0374
    scales = {"acceleration": 1.25, "force_0": 1.10, "force_2": 0.80, "stroke_1": 1.05}
    measured = _synthetic_measurement(simulated, shift, scales)
    path = _write_csv(tmp_path / "drop.csv", measured)
    result = droptest(reference_cfg, measured=path, duration=DURATION)
    assert result.align == "xcorr" and result.align_channel == "force_0"
    assert result.time_shift == pytest.approx(shift, abs=1e-3)
    rows = {row["channel"]: row for row in result.channels}
    assert set(rows) == set(scales)
    for name, scale in scales.items():
        row = rows[name]
        # simulated / measured - 1 for a test that reads `scale` times the simulation.
        assert row["peak_error"] == pytest.approx(1 / scale - 1, abs=0.01), name
        assert row["simulated_peak"] == pytest.approx(simulated.simulated[name].max(), rel=1e-12)
        assert row["measured_peak_time_raw"] - row["measured_peak_time"] == pytest.approx(result.time_shift)
    # The force peak is sharp: its time is recovered to a few ms (the noise can move a flat
    # peak further, so the stroke's time is not checked).
    assert abs(rows["force_0"]["time_error"]) < 5e-3
    assert abs(rows["acceleration"]["time_error"]) < 5e-3
    figure = plot_droptest(result, tmp_path / "drop.png")
    assert figure.stat().st_size > 10_000


def test_contact_alignment_and_no_alignment(simulated):
    measured = _synthetic_measurement(simulated, 0.05, {"force_1": 1.0})
    shift, channel, _ = compare(simulated.simulated, measured, align="contact")
    assert channel == "force_1"
    assert shift == pytest.approx(0.05, abs=2e-3)  # within the 1 ms sampling and the noise
    shift, channel, rows = compare(simulated.simulated, measured, align="none")
    assert shift == 0.0 and channel is None
    assert rows[0]["time_error"] == pytest.approx(-0.05, abs=2e-3)


def test_without_measurement_simulated_peaks_only(simulated):
    rows = {row["channel"]: row for row in simulated.channels}
    assert len(rows) == 9
    acceleration = rows["acceleration"]
    # The deceleration peak is upward (positive) and after the free fall (-g until contact).
    assert acceleration["simulated_peak"] > 0
    assert simulated.simulated["acceleration"][5] == pytest.approx(-9.81, rel=1e-6)
    assert acceleration["measured_peak"] is None
    assert simulated.to_dict()["simulation"]["condition"] == "droptest"


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty file"),
        ("acceleration,force_0\n1,2\n3,4\n", "no time column"),
        ("time,force_0\n0.0,1\n0.1,2\n0.1,3\n", "line 4: time 0.1 does not increase"),
        ("time,force_0\n0.0,1\n0.1,nan\n", "line 3, column force_0: nan is not a finite number"),
        ("time,force_0,wind\n0.0,1,2\n0.1,2,3\n", "unknown column 'wind'"),
        ("time,force_0\n0.0,1\n0.1,abc\n", "line 3, column force_0: not a number"),
        ("time,force_0\n0.0,1\n0.1\n", "line 3: expected 2 cells, got 1"),
        ("time,force_0\n0.0,1\n", "at least 2 data rows"),
        ("time\n0.0\n0.1\n", "no measured channel"),
        ("time,force_0,force_0\n0,1,1\n1,2,2\n", "appears twice"),
        ("time,force_7\n0,1\n1,2\n", "unknown column 'force_7'"),
    ],
)
def test_malformed_csv_named(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(RlvError, match=message):
        read_measured_csv(path)


def test_missing_csv_and_wrong_condition(tmp_path, reference_cfg):
    with pytest.raises(RlvError, match="no such file"):
        read_measured_csv(tmp_path / "nothing.csv")
    with pytest.raises(RlvError, match="not a drop test"):
        droptest(reference_cfg, "cond1")
    with pytest.raises(RlvError, match="align"):
        droptest(reference_cfg, align="sideways")
