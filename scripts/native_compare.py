"""Both physics paths on the reference design and on random designs: the table of docs/native.md.

Run: python scripts/native_compare.py [--designs 20] [--seed 0] [--out docs/native_comparison.md]

Each design (the reference, then uniform random draws from [design_space]) lands in cond1 and
cond2 with the callback path (the paper's laws) and with the native model (stock MuJoCo); the
table gives the native value's difference from the callback one for a_max, f_max, s_max, c_min
and the tilt, and the notes the native model raised (a landing beyond its fitted ranges).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import mujoco
import numpy as np

from rlv_mujoco.config import apply_design, load_config
from rlv_mujoco.errors import RlvError
from rlv_mujoco.landing import COMPARED, compare_paths

ROOT = Path(__file__).resolve().parents[1]
CONDITIONS = ("cond1", "cond2")


def random_designs(cfg, count: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    names = list(cfg.design_space)
    low = np.array([cfg.design_space[n][0] for n in names])
    high = np.array([cfg.design_space[n][1] for n in names])
    return [dict(zip(names, map(float, low + rng.random(len(names)) * (high - low)))) for _ in range(count)]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", default=str(ROOT / "configs" / "reference.toml"))
    parser.add_argument("--designs", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=str(ROOT / "docs" / "native_comparison.md"))
    args = parser.parse_args()
    cfg = load_config(args.config)
    cases = [("reference", {})] + [(f"random {i + 1}", d) for i, d in enumerate(random_designs(cfg, args.designs, args.seed))]
    rows, spread, skipped = [], {c: {k: [] for k in COMPARED} for c in CONDITIONS}, []
    start = time.perf_counter()
    for label, design in cases:
        try:
            case = apply_design(cfg, design)
            results = {c: compare_paths(case, c, record=False) for c in CONDITIONS}
        except RlvError as exc:
            skipped.append(f"{label}: {exc}")
            continue
        for condition, result in results.items():
            diff = result.differences()
            for key in COMPARED:
                if diff[key] is not None:
                    spread[condition][key].append(diff[key])
            cells = [f"{100 * diff[k]:+.2f}" if diff[k] is not None else "-" for k in COMPARED]
            notes = "; ".join(n.removeprefix("native model: ").split(":")[0] for n in result.native.notes)
            rows.append(f"| {label} | {condition} | {result.callbacks.a_max:.2f} | {result.callbacks.s_max * 1e3:.1f} | "
                        + " | ".join(cells) + f" | {notes} |")
    elapsed = time.perf_counter() - start

    lines = [
        "# Native model against the callback path: the table",
        "",
        f"Made by `python scripts/native_compare.py --designs {args.designs} --seed {args.seed}` "
        f"(mujoco {mujoco.__version__}, {time.strftime('%Y-%m-%d', time.gmtime())}, {elapsed:.0f} s). "
        "Difference = native / callbacks - 1, in percent; a_max and s_max of the callback path for scale. "
        "Designs: the reference, then uniform random draws from [design_space] of configs/reference.toml.",
        "",
        "| design | condition | a_max (m/s^2) | s_max (mm) | a_max % | f_max % | s_max % | c_min % | tilt % | native notes |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
        *rows,
        "",
        "Over all designs (median and largest |difference|, percent):",
        "",
        "| condition | " + " | ".join(COMPARED) + " |",
        "| --- | " + " | ".join("---:" for _ in COMPARED) + " |",
    ]
    for condition in CONDITIONS:
        cells = []
        for key in COMPARED:
            values = [abs(v) for v in spread[condition][key]]
            cells.append(f"{100 * statistics.median(values):.2f} / {100 * max(values):.2f}" if values else "-")
        lines.append(f"| {condition} | " + " | ".join(cells) + " |")
    if skipped:
        lines += ["", "Not landed (both paths refuse them alike):", ""] + [f"- {s}" for s in skipped]
    text = "\n".join(lines) + "\n"
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
