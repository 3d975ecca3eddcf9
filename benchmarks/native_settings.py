"""The native model's cheapest accurate setting: timestep, solver and tolerance against the
setting it had until 2026-12-21 (dt = 2e-4 s, CG, tolerance 1e-8), on the reference design.

Run: python benchmarks/native_settings.py [--repeats 15] [--dispersed 8] [--designs 12]
Writes benchmarks/results/native_settings.md (then python benchmarks/assemble.py).

Accuracy: every response of the registry (a_max, f_max, s_max, c_min, eta; tilt_max in degrees)
of cond1, cond2, the drop test and ``--dispersed`` conditions drawn from [dispersion] (seed 0),
and of ``--designs`` random designs of [design_space] (seed 0) in cond1 and cond2, each setting
against the old one. Cost: CPU time (time.process_time, BLAS on one thread) of the
whole simulate() call of cond1, the settings in turn within each repeat (order rotating), medians;
beside it a callback landing of cond1 in the same repeats, the path the native one is compared to.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from rlv_mujoco import native_model  # noqa: E402
from rlv_mujoco.config import apply_design, load_config, with_overrides  # noqa: E402
from rlv_mujoco.errors import RlvError  # noqa: E402
from rlv_mujoco.landing import simulate  # noqa: E402
from rlv_mujoco.robust.dispersion import sample_conditions  # noqa: E402
from machine import cpu_name  # noqa: E402  (benchmarks/machine.py, beside this script)

ROOT = Path(__file__).resolve().parents[1]
PEAKS = ("a_max", "f_max", "s_max", "c_min", "eta")
CG, NEWTON = mujoco.mjtSolver.mjSOL_CG, mujoco.mjtSolver.mjSOL_NEWTON
# (label, timestep, solver, tolerance); the first is the old default, the reference
SETTINGS = [
    ("dt 2e-4, CG, tol 1e-8 (old default)", 2e-4, CG, 1e-8),
    ("dt 3e-4, CG, tol 1e-8", 3e-4, CG, 1e-8),
    ("dt 4e-4, CG, tol 1e-8", 4e-4, CG, 1e-8),
    ("dt 5e-4, CG, tol 1e-8", 5e-4, CG, 1e-8),
    ("dt 6e-4, CG, tol 1e-8", 6e-4, CG, 1e-8),
    ("dt 8e-4, CG, tol 1e-8", 8e-4, CG, 1e-8),
    ("dt 4e-4, Newton, tol 1e-8", 4e-4, NEWTON, 1e-8),
    ("dt 4e-4, CG, tol 1e-6", 4e-4, CG, 1e-6),
    ("dt 5e-4, CG, tol 1e-6", 5e-4, CG, 1e-6),
]


@contextlib.contextmanager
def solver(kind, tolerance: float):
    """build_native_spec with this solver and tolerance (the study's knob; the module's own
    choice otherwise)."""
    original = native_model.build_native_spec

    def patched(*args, **kwargs):
        spec, mapping = original(*args, **kwargs)
        spec.option.solver, spec.option.tolerance = kind, tolerance
        return spec, mapping

    native_model.build_native_spec = patched
    try:
        yield
    finally:
        native_model.build_native_spec = original


def land(cfg, condition: str, setting) -> tuple[object, float]:
    _, dt, kind, tolerance = setting
    with solver(kind, tolerance):
        start = time.process_time()
        result = simulate(cfg, condition, timestep=dt, record=False)
        return result, time.process_time() - start


def stepping_costs(cfg, repeats: int) -> list[str]:
    """The stepping alone (run_rollout of cond1's 1 s) with and without MuJoCo's sensors, at the old
    and the new step, and the solver's iterations a step: what the sensors and the solver cost."""
    cond = cfg.condition("cond1")
    cases = {}
    for dt in (2e-4, native_model.NATIVE_TIMESTEP):
        for sensors in (True, False):
            nvh = native_model.build_native(cfg, cond, dt)
            if not sensors:
                nvh.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
            start = native_model._state_vector(nvh.model, native_model.touchdown(nvh, cfg, cond, "cond1"))
            cases[dt, sensors] = (nvh.model, start[None, :], int(round(cond.duration / dt)))
    spent: dict = {key: [] for key in list(cases) + [(dt, "whole") for dt, _ in cases]}
    for _ in range(repeats):
        for key, (model, start, steps) in cases.items():
            begin = time.process_time()
            native_model.run_rollout([model], start, steps)
            spent[key].append(time.process_time() - begin)
            if key[1]:  # the whole landing beside it, extended as it is (cond1 settles in its 1 s)
                begin = time.process_time()
                simulate(cfg, "cond1", timestep=key[0], record=False)
                spent[key[0], "whole"].append(time.process_time() - begin)
    lines = ["", "The stepping alone (mujoco.rollout of cond1's 1 s, one thread; CPU, median of "
             f"{repeats}, alternated), with MuJoCo's sensors (the records: strut lengths and rates, limit forces, "
             "pad distances and contacts, A, B, C) and without (mjDSBL_SENSOR: nothing to read the landing from); "
             "the CG solver's iterations a step:", "",
             "| step | with sensors (ms) | without (ms) | sensors' share | whole simulate() (ms) | stepping's share "
             "of it | solver iterations a step (mean / max) |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for dt in (2e-4, native_model.NATIVE_TIMESTEP):
        model, start, steps = cases[dt, True]
        data = mujoco.MjData(model)
        mujoco.mj_setState(model, data, start[0], native_model._STATE)
        iterations = []
        for _ in range(steps):
            mujoco.mj_step(model, data)
            iterations.append(int(data.solver_niter[0]))
        on, off, whole = (statistics.median(spent[dt, flag]) for flag in (True, False, "whole"))
        lines.append(f"| {dt:g} s | {1e3 * on:.1f} | {1e3 * off:.1f} | {1 - off / on:.1%} | {1e3 * whole:.1f} | "
                     f"{on / whole:.0%} | {np.mean(iterations):.2f} / {max(iterations)} |")
    return lines


def rest_loads(cfg) -> list[str]:
    """The written MJCF (rlv model) stepped 1.5 s from cond1's keyframe at each step: how evenly its
    four pads carry the weight at rest (tests/test_native.py asks 0.1 % at the file's step)."""
    lines = ["", "The written MJCF (`rlv model`, cond1's keyframe) after 1.5 s at rest, stepped at each step: "
             "each pad's normal force against the mean of the four, largest |difference|:", ""]
    xml = native_model.model_xml(cfg)
    for dt in (2e-4, native_model.NATIVE_TIMESTEP):
        model = mujoco.MjModel.from_xml_string(xml)
        model.opt.timestep = dt
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "cond1"))
        pads = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"pad{i}") for i in range(cfg.vehicle.legs)]
        for _ in range(int(1.5 / dt)):
            mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        normal = np.zeros(len(pads))
        for k in range(data.ncon):
            force = np.zeros(6)
            mujoco.mj_contactForce(model, data, k, force)
            normal[pads.index((set(data.contact[k].geom) & set(pads)).pop())] += force[0]
        lines.append(f"- {dt:g} s: {np.max(np.abs(normal / normal.mean() - 1)):.3%} (largest speed left "
                     f"{np.max(np.abs(data.qvel)):.4f})")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--dispersed", type=int, default=8)
    parser.add_argument("--designs", type=int, default=12)
    args = parser.parse_args()
    base = load_config(ROOT / "configs" / "reference.toml")
    drawn = sample_conditions(base.dispersion, args.dispersed, seed=0)
    extra = {f"conditions.{c['name']}": {k: v for k, v in c.items() if k not in ("name", "source")} for c in drawn}
    cfg = with_overrides(base, {"physics.model": "native", **extra})
    callbacks = with_overrides(base, {"physics.model": "callbacks"})
    cases = [(name, cfg, name) for name in ["cond1", "cond2", "droptest"] + [c["name"] for c in drawn]]
    rng = np.random.default_rng(0)
    for i in range(args.designs):
        design = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in base.design_space.items()}
        cases += [(f"design {i} {c}", apply_design(cfg, design), c) for c in ("cond1", "cond2")]
    load_before = os.getloadavg()

    results: dict[str, dict] = {s[0]: {} for s in SETTINGS}
    failures: dict[str, list[str]] = {s[0]: [] for s in SETTINGS}
    for label, case, condition in cases:
        for setting in SETTINGS:
            try:
                results[setting[0]][label] = land(case, condition, setting)[0]
            except RlvError as exc:  # its energy budget off by more than 1 %, say: a failed landing
                failures[setting[0]].append(f"{label}: {exc}")
    # the errors over the landings every setting made
    conditions = [c for c in results[SETTINGS[0][0]] if all(c in results[s[0]] for s in SETTINGS)]
    reference = results[SETTINGS[0][0]]
    for setting in SETTINGS:  # warm up
        land(cfg, "cond1", setting)
    cost: dict[str, list[float]] = {s[0]: [] for s in SETTINGS + [("callbacks",)]}
    for r in range(args.repeats):
        order = SETTINGS[r % len(SETTINGS):] + SETTINGS[: r % len(SETTINGS)]
        for setting in order:
            cost[setting[0]].append(land(cfg, "cond1", setting)[1])
        start = time.process_time()
        simulate(callbacks, "cond1", record=False)
        cost["callbacks"].append(time.process_time() - start)
    load_after = os.getloadavg()

    med = statistics.median
    old = med(cost[SETTINGS[0][0]])
    lines = [
        "## The native model's timestep and solver (benchmarks/native_settings.py)",
        "",
        f"Machine: {platform.machine()}, {cpu_name()}, {os.cpu_count()} cores, shared (load average "
        f"{load_before[0]:.1f} before, {load_after[0]:.1f} after); mujoco {mujoco.__version__}; "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. {len(conditions)} landings: the reference design in "
        f"cond1, cond2, droptest and {args.dispersed} conditions drawn from [dispersion] (seed 0), and "
        f"{args.designs} random designs of [design_space] (seed 0) in cond1 and cond2. Errors: over the landings "
        "that every setting made, the largest "
        "|setting / old default - 1| over the conditions, percent (tilt_max: the largest difference in degrees). "
        f"Cost: CPU time of the whole simulate() call of cond1 (process_time, BLAS on one thread), median of "
        f"{args.repeats} repeats, the settings in turn (order rotating) with a callback landing in each repeat.",
        "",
        "| setting | " + " | ".join(PEAKS) + " | tilt_max (deg) | energy error (max) | outcome as old | "
        "failed | cond1 CPU (ms) | vs old | vs callbacks |",
        "| --- | " + " | ".join("---:" for _ in PEAKS) + " | ---: | ---: | --- | ---: | ---: | ---: | ---: |",
    ]
    callback_cost = med(cost["callbacks"])
    worst_by: dict[str, dict[str, tuple[float, str]]] = {}
    for setting in SETTINGS:
        label = setting[0]
        errors, worst = [], {}
        for key in PEAKS:
            values = [(abs(getattr(results[label][c], key) / getattr(reference[c], key) - 1.0), c)
                      for c in conditions if getattr(reference[c], key)]
            worst[key] = max(values)
            errors.append(f"{100 * worst[key][0]:.2f}")
        worst_by[label] = worst
        tilt = max(abs(results[label][c].tilt_max_deg - reference[c].tilt_max_deg) for c in conditions)
        energy = max(results[label][c].energy_error for c in conditions)
        same = all(results[label][c].outcome == reference[c].outcome for c in conditions)
        c = med(cost[label])
        lines.append(f"| {label} | " + " | ".join(errors) + f" | {tilt:.2f} | {100 * energy:.2f} % | "
                     f"{'yes' if same else 'no'} | {len(failures[label])} of {len(cases)} | {1e3 * c:.1f} | {c / old:.2f}x | {c / callback_cost:.2f}x |")
    lines += ["", f"A callback landing of cond1 (compiled laws) in the same repeats: {1e3 * callback_cost:.1f} ms CPU.",
              "", "Where each setting's largest error is (condition):", ""]
    for setting in SETTINGS[1:]:
        worst = worst_by[setting[0]]
        lines.append(f"- {setting[0]}: " + ", ".join(f"{k} {100 * worst[k][0]:.2f} % ({worst[k][1]})" for k in PEAKS))
    lines += stepping_costs(cfg, args.repeats)
    lines += rest_loads(base)
    lines += ["", "Failed landings (the errors above leave them out):", ""]
    lines += [f"- {label}: {message}" for label, messages in failures.items() for message in messages] or ["- none"]
    lines.append("")
    text = "\n".join(lines)
    print(text)
    (ROOT / "benchmarks" / "results" / "native_settings.md").write_text(text)


if __name__ == "__main__":
    main()
