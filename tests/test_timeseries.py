"""`rlv simulate --csv FILE`: every channel of the landing's trajectory, SI units in the header,
its peaks the JSON's; and docs/data/cond2.csv.gz is what the command writes for cond2."""

import csv
import gzip
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rlv_mujoco.cli import app

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "docs" / "data" / "cond2.csv.gz"
SI = {"s", "m", "m/s", "m/s^2", "N", "deg"}
REGENERATE = "rlv simulate configs/reference.toml -c cond2 --csv cond2.csv && gzip -9 -n cond2.csv (into docs/data/)"


def _read(text: str) -> tuple[list[str], np.ndarray]:
    rows = list(csv.reader(io.StringIO(text)))
    return rows[0], np.array(rows[1:], dtype=float)


def _column(header, table, name) -> np.ndarray:
    (index,) = [i for i, cell in enumerate(header) if cell.split(" [")[0] == name]
    return table[:, index]


def _columns(header, table, pattern) -> np.ndarray:
    picked = [i for i, cell in enumerate(header) if re.fullmatch(pattern, cell.split(" [")[0])]
    return table[:, picked]


@pytest.fixture(scope="module")
def cond2(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cond2")
    done = CliRunner().invoke(app, ["simulate", str(ROOT / "configs" / "reference.toml"), "-c", "cond2",
                                    "--csv", str(tmp / "cond2.csv"), "--json", str(tmp / "cond2.json")])
    assert done.exit_code == 0, done.output
    header, table = _read((tmp / "cond2.csv").read_text())
    return header, table, json.loads((tmp / "cond2.json").read_text())


def _check_peaks(header, table, landing, rel):
    strut = _columns(header, table, r"strut_force_\d")
    stroke = _columns(header, table, r"stroke_\d")
    assert strut.shape[1] == stroke.shape[1] == len(landing["legs"]) == 4
    assert strut.max() == pytest.approx(landing["f_max"], rel=rel)
    assert stroke.max() == pytest.approx(landing["s_max"], rel=rel)
    assert _column(header, table, "clearance").min() == pytest.approx(landing["c_min"], rel=rel)
    assert _column(header, table, "cg_accel").max() == pytest.approx(landing["a_max"], rel=rel)
    assert _column(header, table, "tilt").max() == pytest.approx(landing["tilt_max_deg"], rel=rel)
    for leg, peaks in enumerate(landing["legs"]):
        assert strut[:, leg].max() == pytest.approx(peaks["f_max"], rel=rel)
        assert stroke[:, leg].max() == pytest.approx(peaks["s_max"], rel=rel)
    time = _column(header, table, "time")
    at = int(np.argmin(np.abs(time - landing["t_c_min"])))  # the row of t_c_min holds c_min
    assert time[at] == pytest.approx(landing["t_c_min"], abs=1e-9)
    assert _column(header, table, "clearance")[at] == pytest.approx(landing["c_min"], rel=rel)
    assert time[-1] == pytest.approx(landing["sim_time"], abs=1e-9)


def test_every_channel_has_an_si_unit(cond2):
    header, table, _ = cond2
    assert table.shape[0] >= 5000 and table.shape[1] == len(header)
    units = [re.fullmatch(r"[\w]+ \[([^\]]+)\]", cell) for cell in header]
    assert all(units), f"columns without a [unit]: {[c for c, u in zip(header, units) if not u]}"
    assert {u.group(1) for u in units} <= SI
    names = {cell.split(" [")[0] for cell in header}
    for leg in range(4):
        assert {f"stroke_{leg}", f"strut_force_{leg}", *(f"pad_force_{leg}_{a}" for a in "xyz"),
                *(f"pad_{leg}_{a}" for a in "xyz")} <= names
    assert {"time", "cg_x", "cg_vz", "cg_az", "clearance", "tilt"} <= names
    assert np.all(np.diff(_column(header, table, "time")) > 0)


def test_its_peaks_are_the_json_peaks(cond2):
    header, table, landing = cond2
    _check_peaks(header, table, landing, rel=1e-6)  # 7 significant digits in the file
    # the velocity is the integral of the acceleration over the steps (both in SI)
    time, vz, az = (_column(header, table, n) for n in ("time", "cg_vz", "cg_az"))
    assert np.allclose(vz[1:] - vz[:-1], az[:-1] * np.diff(time), rtol=1e-4, atol=1e-6)


def test_the_committed_cond2_csv_is_current(cond2):
    header, table, landing = cond2
    committed_header, committed = _read(gzip.decompress(COMMITTED.read_bytes()).decode())
    assert committed_header == header, f"{COMMITTED.name}: columns differ from rlv simulate's; regenerate: {REGENERATE}"
    assert committed.shape == table.shape
    # a tolerance, not equality: a change of the model's last digits need not rewrite the file
    _check_peaks(committed_header, committed, landing, rel=1e-3)


def test_csv_into_a_directory_is_one_line_and_status_2(tmp_path):
    done = CliRunner().invoke(app, ["simulate", str(ROOT / "configs" / "reference.toml"), "-c", "cond1",
                                    "--csv", str(tmp_path)])
    assert done.exit_code == 2 and "it is a directory" in done.output
    assert len(done.output.strip().splitlines()) == 1
