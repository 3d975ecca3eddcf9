"""The metering-pin study of docs/damper.md: with a k-point pin in place of the fixed orifice, the
best design that dominates everything the paper reports, verified by real landings.

    python scripts/pin_study.py --out runs/pin_study --reference runs/reference --samples 300 [--seed 2]

For each k (0: the fixed orifice, orifice_comp, as a control) the script runs a DOE of the
design space below, fits the surrogates (validated on fresh designs), and finds on them the
design of lowest cond1 a_max that meets the paper's whole reported trade-off against the baseline
(:func:`paper_limits`). Surrogate constraints are backed off by their test RMSE; the design is
landed for real, and a constraint the real landing breaks is backed off by what it missed (a few
rounds at most). With ``--reference`` the fixed-orifice optimum of that study (its
verification_amga.json) is drawn beside the baseline and the pin optimum, and the same search runs
on that study's own surrogates (the paper's design box), as the issue's check did.

Design space: the paper's variables a_x, b_y, c_y, p0 over the paper's bounds; a_y and c_x over
the part of the paper's bounds where the kinematics can reach the reported L_max and e at all
(a_y <= 1.70, c_x <= 4.15: 97.6 % of the paper's box cannot, measured on 2 million random
designs with the exact geometry); the pin's k areas at strokes evenly spaced over 0..0.16 m in
place of orifice_comp (AREA_BOUNDS; orifice_comp over FIXED_BOUNDS for k = 0); and the rebound
orifice orifice_ext.

Everything goes under OUT (one DOE directory per k, copies of the reference study's files, a
summary JSON, the figure); rerunning resumes the DOEs and reuses the fits. Nothing is written
into the reference study.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import NonlinearConstraint, differential_evolution, minimize

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rlv_mujoco.config import apply_design, config_from_dict, load_config  # noqa: E402
from rlv_mujoco.configdoc import config_toml  # noqa: E402
from rlv_mujoco.doe import run_doe  # noqa: E402
from rlv_mujoco.study.fit import fit_doe, load_surrogates# noqa: E402
from rlv_mujoco.geometry import geometry_batch  # noqa: E402
from rlv_mujoco.landing import simulate  # noqa: E402
from rlv_mujoco.optim.landing_problem import evaluate_design, requirement_checks  # noqa: E402
from rlv_mujoco.study.report import markdown_table# noqa: E402
from rlv_mujoco.figures import plot_force_stroke
from rlv_mujoco.study.results import PAPER_CHANGES# noqa: E402
from rlv_mujoco.study.results import FIT# noqa: E402
from rlv_mujoco.study.directory import StudyDir

#: The paper's optimum lets the clearance of its clearance-critical condition fall from 697.01 to
#: 610.52 mm (-12.41 %) and keeps the stroke; with the four improvements of PAPER_CHANGES that is
#: everything it reports.
PAPER_CLEARANCE_CHANGE = -12.41
PIN_STROKE = 0.16  # m: the pin's points span 0 .. this (the baseline's largest stroke is 160.7 mm)
BOUNDS = {"a_x": [1.05, 1.22], "a_y": [1.40, 1.70], "b_y": [0.10, 0.50], "c_x": [3.70, 4.15],
          "c_y": [-1.40, -0.90], "p0": [2.5e6, 5.0e6]}
# m^2. Below 4e-5 the oil force is so stiff (a_max 56-126 m/s^2 over a 2000-design DOE) that such
# designs only blur the surrogates; the fixed orifice's useful range is narrower still.
AREA_BOUNDS = [4.0e-5, 2.5e-4]  # each point of the pin
FIXED_BOUNDS = [5.0e-5, 1.5e-4]  # orifice_comp, the control (k = 0)
EXT_BOUNDS = [1.5e-5, 6.0e-5]  # m^2, orifice_ext
SURROGATE_RESPONSES = ("cond1.a_max", "cond1.f_max", "cond1.s_max", "cond2.s_max", "cond2.c_min", "cond2.a_max")
ROUNDS = 6  # searches on the surrogates at most, each verified by real landings


# --- the study's configs and requirements --------------------------------------------------------


def pin_config(reference, points: int):
    """The reference vehicle with a ``points``-point pin (0: the fixed orifice) and the design space
    of the module docstring. The pin's areas start at orifice_comp: the config's own design is the
    baseline, landing for landing."""
    raw = json.loads(json.dumps(dict(reference.raw)))
    raw["design_space"] = {name: list(bounds) for name, bounds in BOUNDS.items()}
    if points == 0:
        raw["design_space"]["orifice_comp"] = list(FIXED_BOUNDS)
    else:
        strokes = np.linspace(0.0, PIN_STROKE, points)
        raw["damper"]["orifice_profile"] = [[float(s), reference.damper.orifice_comp] for s in strokes]
        raw["design_space"].update({f"orifice_area_{j}": list(AREA_BOUNDS) for j in range(points)})
    raw["design_space"]["orifice_ext"] = list(EXT_BOUNDS)
    return config_from_dict(raw)


def real_record(cfg, design=None) -> dict:
    """Geometry and real landings (cond1, cond2) of a design, and its requirement checks (a design
    with an invalid topology is not landed: its checks say so)."""
    record = evaluate_design(cfg, design or {})
    valid = record["geometry"]["valid"]
    checks = requirement_checks(cfg, record["geometry"], record["landings"]) if valid else {}
    record["checks"] = {name: dataclasses.asdict(c) for name, c in checks.items()} if valid else {
        "valid": {"value": False, "limit": True, "ok": False}}
    return record


def paper_limits(baseline: dict) -> dict[str, tuple[float, str]]:
    """name -> (limit, "max" or "min"): everything the paper reports, against ``baseline`` (a real
    record): its four improvements, c_min down at most 12.41 %, both strokes not above the
    baseline's, alpha within the requirement (the paper's optimum raised it "slightly")."""
    land, geo = baseline["landings"], baseline["geometry"]
    change = {key: 1.0 + value / 100.0 for key, value in PAPER_CHANGES.items()}
    return {
        "cond1.a_max": (land["cond1"]["a_max"] * change["a_max"], "max"),
        "cond1.f_max": (land["cond1"]["f_max"] * change["f_max"], "max"),
        "l_max": (geo["l_max"] * change["L_max"], "max"),
        "margin": (geo["margin"] * change["e"], "min"),
        "cond2.c_min": (land["cond2"]["c_min"] * (1.0 + PAPER_CLEARANCE_CHANGE / 100.0), "min"),
        "cond1.s_max": (land["cond1"]["s_max"], "max"),
        "cond2.s_max": (land["cond2"]["s_max"], "max"),
        "alpha_deg": (18.0, "max"),
    }


def record_values(record: dict) -> dict[str, float]:
    """The limited quantities of a real record, by the names of :func:`paper_limits`."""
    values = {key: record["geometry"][key] for key in ("l_max", "margin", "alpha_deg")}
    for condition, landing in record["landings"].items():
        for key in ("a_max", "f_max", "s_max", "c_min", "eta"):
            values[f"{condition}.{key}"] = landing[key]
    return values


def shortfalls(values: dict, limits: dict) -> dict[str, float]:
    """How far each broken limit is missed (in its own units, > 0); {} when all hold."""
    out = {}
    for name, (limit, sense) in limits.items():
        miss = values[name] - limit if sense == "max" else limit - values[name]
        if miss > 1e-9 * abs(limit):  # not a rounding of a limit the search met exactly
            out[name] = float(miss)
    return out


# --- the search on the surrogates ------------------------------------------------------------------


class DominanceSearch:
    """Lowest cond1 a_max on the surrogates subject to the paper's limits (geometry exact), each
    surrogate limit backed off by a margin; vectorised over columns (scipy's (n, S) convention)."""

    def __init__(self, cfg, surrogates, limits: dict, margins: dict):
        self.cfg, self.limits, self.margins = cfg, limits, margins
        self.names = list(surrogates.input_names)
        self.bounds = np.asarray(surrogates.bounds_, float)
        self.models = surrogates.surrogates_
        self.requirements = cfg.requirements

    def predict(self, X: np.ndarray) -> dict[str, np.ndarray]:
        out = {name: np.asarray(self.models[name].predict(X), float) for name in SURROGATE_RESPONSES}
        geo = geometry_batch(self.cfg, self.names, X)
        out.update({key: geo[key] for key in ("l_max", "margin", "alpha_deg", "topology")})
        return out

    def objective(self, columns: np.ndarray) -> np.ndarray:
        return self.models["cond1.a_max"].predict(np.atleast_2d(columns.T))

    def constraints(self, columns: np.ndarray) -> np.ndarray:
        """(m, S): <= 0 where every limit holds with its margin (normalised by the limit)."""
        values = self.predict(np.atleast_2d(columns.T))
        rows = [values["topology"] * 10.0, values["cond2.a_max"] / self.requirements.accel_max - 1.0]
        for name, (limit, sense) in self.limits.items():
            if name == "cond1.a_max":
                continue  # the objective
            value = np.nan_to_num(values[name], nan=1e3 if sense == "max" else -1e3)
            margin = self.margins.get(name, 0.0)
            rows.append((value + margin) / limit - 1.0 if sense == "max" else 1.0 - (value - margin) / limit)
        return np.vstack(rows)

    def solve(self, seed: int) -> np.ndarray:
        """Differential evolution on the whole box, then SLSQP from its best point."""
        constraint = NonlinearConstraint(self.constraints, -np.inf, 0.0)
        result = differential_evolution(self.objective, self.bounds, constraints=constraint, seed=seed,
                                        popsize=40, maxiter=400, tol=1e-7, vectorized=True,
                                        updating="deferred", polish=False, init="sobol")
        lower, span = self.bounds[:, 0], self.bounds[:, 1] - self.bounds[:, 0]
        start = (result.x - lower) / span
        polished = minimize(lambda u: float(self.objective((lower + u * span)[:, None])[0]), start,
                            method="SLSQP", bounds=[(0.0, 1.0)] * len(start),
                            constraints=[{"type": "ineq", "fun": lambda u: -self.constraints((lower + u * span)[:, None])[:, 0]}],
                            options={"maxiter": 300, "ftol": 1e-12})
        best = result.x
        if polished.success and np.all(self.constraints((lower + polished.x * span)[:, None]) <= 1e-9):
            if self.objective((lower + polished.x * span)[:, None])[0] <= self.objective(result.x[:, None])[0]:
                best = lower + np.clip(polished.x, 0.0, 1.0) * span
        return best, bool(np.all(self.constraints(best[:, None]) <= 1e-9))


def verified_optimum(cfg, surrogates, fit: dict, limits: dict, seed: int = 1) -> dict:
    """Search, land for real, back off what the real landings missed, repeat (ROUNDS at most).
    ``fit``: fit.json's rows (the surrogates' test RMSE)."""
    rmse = {name: fit[name]["test_rmse"] for name in SURROGATE_RESPONSES if name in limits}
    margins = dict(rmse)
    rounds, record = [], None
    for attempt in range(ROUNDS):
        search = DominanceSearch(cfg, surrogates, limits, margins)
        x, feasible = search.solve(seed + attempt)
        design = dict(zip(search.names, map(float, x)))
        predicted = {k: float(v[0]) for k, v in search.predict(x[None, :]).items()}
        step = {"design": design, "margins": dict(margins), "predicted": predicted, "feasible": feasible}
        rounds.append(step)
        record = real_record(cfg, design)
        step["requirements_failed"] = [k for k, c in record["checks"].items() if not c["ok"]]
        if "valid" in step["requirements_failed"]:  # not landed (the topology constraint failed)
            break
        step["real"] = record_values(record)
        step["missed"] = shortfalls(step["real"], {k: v for k, v in limits.items() if k != "cond1.a_max"})
        # infeasible: the surrogates, with these margins, hold no design meeting the limits; their
        # best effort is landed all the same, so that the polish on real landings has a start
        if not feasible or (not step["missed"] and not step["requirements_failed"]):
            break
        for name, miss in step["missed"].items():  # back off what the landing missed, and a bit more
            if name in rmse:  # the geometry is exact: nothing to back off
                margins[name] += 1.2 * miss + 0.25 * rmse[name]
    ok = bool(step.get("real")) and not step["missed"] and not step["requirements_failed"]
    landed = record if any(r.get("real") for r in rounds) else None  # the last design landed
    return {"rounds": rounds, "record": landed, "ok": ok,
            "dominates": ok and step["real"]["cond1.a_max"] <= limits["cond1.a_max"][0]}


# --- a polish on real landings --------------------------------------------------------------------


def polish_on_landings(cfg, start: dict, limits: dict, evaluations: int = 120) -> dict:
    """COBYQA on real landings from a verified design: lowest cond1 a_max under the same limits and
    every requirement, the landing itself as the model. Returns the best design that met them all
    (the start, if none did better) with its record and the number of designs landed."""
    names = list(start)
    bounds = np.array([cfg.design_space[n] for n in names], float)
    lower, span = bounds[:, 0], bounds[:, 1] - bounds[:, 0]
    landed: dict[tuple, tuple[float, np.ndarray, dict]] = {}

    def land(u):
        key = tuple(np.round(np.clip(u, 0.0, 1.0), 12))
        if key not in landed:
            record = real_record(cfg, dict(zip(names, map(float, lower + np.array(key) * span))))
            landed[key] = _scored(record, limits)
        return landed[key]

    u0 = (np.array([start[n] for n in names]) - lower) / span
    land(u0)
    minimize(lambda u: land(u)[0], u0, method="COBYQA", bounds=[(0.0, 1.0)] * len(names),
             constraints=NonlinearConstraint(lambda u: land(u)[1], 0.0, np.inf),
             options={"maxfev": int(evaluations), "initial_tr_radius": 0.05})
    feasible = [(score, record) for score, slack, record in landed.values() if np.all(slack >= 0.0)]
    if not feasible:
        return {"record": None, "landed": len(landed), "a_max": None}
    score, record = min(feasible, key=lambda item: item[0])
    return {"record": record, "landed": len(landed), "a_max": record["landings"]["cond1"]["a_max"]}


def _scored(record: dict, limits: dict) -> tuple[float, np.ndarray, dict]:
    """(a_max / its limit, slacks >= 0 where each limit and requirement holds, the record)."""
    if not record["geometry"]["valid"]:
        return 10.0, -np.ones(len(limits) + 1), record
    values = record_values(record)
    slack = [(limit - values[name]) / limit if sense == "max" else (values[name] - limit) / limit
             for name, (limit, sense) in limits.items() if name != "cond1.a_max"]
    slack.append(1.0 if all(c["ok"] for c in record["checks"].values()) else -1.0)
    a_limit = limits["cond1.a_max"][0]
    return values["cond1.a_max"] / a_limit, np.array(slack), record


# --- the study ---------------------------------------------------------------------------------------


def study_point(reference, out: Path, points: int, samples: int, workers: int, limits: dict, seed: int = 1) -> dict:
    cfg = pin_config(reference, points)
    directory = out / (f"pin{points}" if points else "fixed")
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "config.toml").write_text(config_toml(cfg))
    start = time.perf_counter()
    doe = run_doe(cfg, directory, samples, workers=workers, seed=0)
    study = StudyDir(directory)
    if doe["evaluated"] or not study.file(FIT).is_file():
        fit_doe(directory, validate=50, workers=workers, cfg=cfg)
    fit = study.fit_summary()["responses"]
    result = polished(cfg, verified_optimum(cfg, study.surrogates(), fit, limits, seed), limits)
    result.update(points=points, directory=str(directory), dimensions=len(cfg.design_space),
                  doe_counts=doe["counts"], wall_time=time.perf_counter() - start,
                  test_r2={name: fit[name]["test_r2"] for name in SURROGATE_RESPONSES})
    return result


def polished(cfg, result: dict, limits: dict) -> dict:
    """The verified surrogate optimum polished on real landings: ``final`` is the better of the two
    (both meet every limit but a_max's), ``final_dominates`` whether it also meets a_max's. When no
    round's design met the limits, the polish starts from the landed one that missed them least
    (and ``final`` is what it finds, if anything)."""
    result["final"] = result["record"] if result["ok"] else None
    landed = [r for r in result["rounds"] if r.get("real")]
    if landed:
        start = result["record"]["design"] if result["ok"] else min(
            landed, key=lambda r: sum(miss / limits[name][0] for name, miss in r["missed"].items()))["design"]
        result["polish"] = polish_on_landings(cfg, start, limits)
        if result["polish"]["record"] is not None:
            result["final"] = result["polish"]["record"]
    final = result["final"]
    result["final_dominates"] = final is not None and (
        record_values(final)["cond1.a_max"] <= limits["cond1.a_max"][0])
    return result


def reference_control(reference_dir: Path, out: Path, limits: dict, seed: int = 1) -> tuple[dict, dict]:
    """The reference study's own surrogates (the paper's box, fixed orifice) under the same search,
    and its AMGA optimum; from copies of its files."""
    copy = out / "reference_copy"
    copy.mkdir(parents=True, exist_ok=True)
    for name in ("doe.sqlite", "surrogates.json", "surrogates.npz", FIT, "verification_amga.json"):
        shutil.copy2(reference_dir / name, copy / name)
    study = StudyDir(copy)
    cfg, fit = study.config(), study.fit_summary()["responses"]
    verification = json.loads((copy / "verification_amga.json").read_text())
    chosen = next(t for t in verification["tried"] if t["index"] == verification["chosen"])
    # as they are: fitted by an older rlv fit, which did not record the DOE they were fitted on
    result = polished(cfg, verified_optimum(cfg, load_surrogates(copy), fit, limits, seed), limits)
    result.update(points=0, directory=str(copy), dimensions=len(cfg.design_space),
                  test_r2={name: fit[name]["test_r2"] for name in SURROGATE_RESPONSES})
    return result, chosen["design"]


def changes(record: dict, baseline: dict) -> dict[str, float]:
    """Per cent change of each reported quantity against the baseline."""
    new, old = record_values(record), record_values(baseline)
    return {name: 100.0 * (new[name] - old[name]) / abs(old[name]) for name in
            ("cond1.a_max", "cond1.f_max", "l_max", "margin", "cond2.c_min", "cond1.s_max", "cond2.s_max",
             "alpha_deg", "cond1.eta")}


def choose(results: list[dict], tolerance: float = 0.02) -> dict | None:
    """The fewest pin points whose final (real) a_max is within ``tolerance`` of the best one,
    among the pins whose final design dominates the paper's trade-off."""
    pins = [r for r in results if r["points"] > 0 and r["final_dominates"]]
    if not pins:
        return None
    best = min(_a_max(r["final"]) for r in pins)
    return min((r for r in pins if _a_max(r["final"]) <= best * (1 + tolerance)), key=lambda r: r["points"])


def _a_max(record: dict) -> float:
    return record["landings"]["cond1"]["a_max"]


def points_table(rows: dict) -> str:
    """Markdown, one row per design space: surrogate accuracy, the verified surrogate optimum, the
    polish on real landings."""
    header = ["design space", "variables", "test R² a_max / s_max cond1", "surrogate optimum: rounds, real a_max",
              "polished: designs landed, a_max", "eta cond1", "dominates"]
    lines = []
    for label, r in rows.items():
        r2 = f"{r['test_r2']['cond1.a_max']:.4f} / {r['test_r2']['cond1.s_max']:.4f}"
        found = f"{len(r['rounds'])}, " + (f"{_a_max(r['record']):.2f} m/s²" if r["ok"] else "none verified")
        polish = r.get("polish") or {}
        shine = f"{polish['landed']}, {polish['a_max']:.2f} m/s²" if polish.get("record") else "-"
        eta = f"{r['final']['landings']['cond1']['eta']:.3f}" if r["final"] else "-"
        lines.append([label, str(r["dimensions"]), r2, found, shine, eta, "yes" if r["final_dominates"] else "no"])
    return markdown_table(header, lines)


def force_stroke_figure(curves: dict, path: Path) -> Path:
    """cond1, leg 0: strut force against stroke of each (label -> (config, design))."""
    drawn = {}
    for label, (cfg, design) in curves.items():
        landing = simulate(apply_design(cfg, design), "cond1")
        traj = landing.trajectory
        drawn[label] = (traj.stroke[:, 0], traj.strut_force[:, 0], landing.legs[0]["eta"])
    return plot_force_stroke(drawn, path, title="cond1 (3.5 m/s vertical), one strut: force against stroke")


def summary_table(rows: dict, baseline: dict, limits: dict) -> str:
    """Markdown: each design's real values and changes against the baseline, and the paper's limits."""
    header = ["design", "a_max cond1", "f_max cond1", "L_max", "e", "c_min cond2", "s_max cond1",
              "s_max cond2", "alpha", "eta cond1", "dominates"]
    lines = [["baseline"] + _cells(baseline, None) + ["-"]]
    for label, result in rows.items():
        if result["final"] is None:
            lines.append([label, "no design verified"] + [""] * 8 + ["no"])
            continue
        lines.append([label] + _cells(result["final"], baseline) + ["yes" if result["final_dominates"] else "no"])
    limit_cells = []
    for name in ("cond1.a_max", "cond1.f_max", "l_max", "margin", "cond2.c_min", "cond1.s_max", "cond2.s_max",
                 "alpha_deg"):
        limit, sense = limits[name]
        limit_cells.append(f"{'<=' if sense == 'max' else '>='} {_value(name, limit)}")
    lines.append(["paper's trade-off"] + limit_cells + ["-", "-"])
    return markdown_table(header, lines)


_UNITS = {"cond1.a_max": (1.0, "m/s²", 2), "cond1.f_max": (1e-3, "kN", 1), "l_max": (1.0, "m", 4),
          "margin": (1.0, "m", 4), "cond2.c_min": (1.0, "m", 4), "cond1.s_max": (1e3, "mm", 1),
          "cond2.s_max": (1e3, "mm", 1), "alpha_deg": (1.0, "deg", 2), "cond1.eta": (1.0, "", 3)}


def _value(name: str, value: float) -> str:
    scale, unit, digits = _UNITS[name]
    return f"{value * scale:.{digits}f} {unit}".strip()


def _cells(record: dict, baseline: dict | None) -> list[str]:
    values = record_values(record)
    change = changes(record, baseline) if baseline is not None else {}
    return [_value(name, values[name]) + (f" ({change[name]:+.2f} %)" if name in change else "")
            for name in _UNITS]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "pin_study")
    parser.add_argument("--reference", type=Path, default=None,
                        help="a finished `rlv reproduce` study (read only: its files are copied)")
    parser.add_argument("--points", type=int, nargs="+", default=[0, 2, 3, 4, 5])
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--figure", type=Path, default=None, help="also write the figure here")
    parser.add_argument("--seed", type=int, default=1, help="of the searches on the surrogates (the DOEs keep "
                        "theirs): another seed on the same DOEs measures how much the result owes to the search")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    suffix = "" if args.seed == 1 else f"_seed{args.seed}"  # the outputs of another seed beside the first's
    reference = load_config(ROOT / "configs" / "reference.toml")
    baseline = real_record(reference)
    limits = paper_limits(baseline)
    results = []
    for points in args.points:
        print(f"k = {points}: DOE of {args.samples}, fit, search", flush=True)
        results.append(study_point(reference, args.out, points, args.samples, args.workers, limits, args.seed))
        print(_one_line(results[-1]), flush=True)
    rows = {("fixed orifice" if r["points"] == 0 else f"pin, k = {r['points']}"): r for r in results}
    curves = {"baseline": (reference, {})}
    if args.reference is not None:
        control, amga = reference_control(args.reference, args.out, limits, args.seed)
        rows["fixed orifice, the reference study's surrogates"] = control
        print(_one_line(control), flush=True)
        curves["fixed-orifice optimum (reference study, AMGA)"] = (reference, amga)
    chosen = choose(results)
    if chosen is not None:
        chosen_cfg = pin_config(reference, chosen["points"])
        curves[f"pin optimum, k = {chosen['points']}"] = (chosen_cfg, chosen["final"]["design"])
        (args.out / f"pin_chosen{suffix}.toml").write_text(config_toml(chosen_cfg))
    figure = force_stroke_figure(curves, args.out / f"force_stroke{suffix}.png")
    if args.figure is not None:
        shutil.copy2(figure, args.figure)
    tables = {"points": points_table(rows), "designs": summary_table(rows, baseline, limits)}
    summary = {"seed": args.seed, "samples": args.samples, "limits": limits, "baseline": baseline, "results": rows,
               "chosen_points": None if chosen is None else chosen["points"], "tables": tables}
    (args.out / f"pin_study{suffix}.json").write_text(json.dumps(summary, indent=1, default=_jsonable))
    print(tables["points"] + "\n\n" + tables["designs"])
    return 0


def _one_line(result: dict) -> str:
    if result["final"] is None:
        return f"  no design verified ({len(result['rounds'])} rounds on the surrogates)"
    polish = result.get("polish") or {}
    return (f"  surrogate optimum a_max {_a_max(result['record']):.2f} m/s² ({len(result['rounds'])} rounds); "
            f"polished {polish.get('landed', 0)} landed: a_max {_a_max(result['final']):.2f} m/s², "
            f"eta {result['final']['landings']['cond1']['eta']:.3f}, dominates {result['final_dominates']}")


def _jsonable(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON: {type(value).__name__}")


if __name__ == "__main__":
    raise SystemExit(main())
