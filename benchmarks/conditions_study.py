"""The condition study of docs/conditions.md: sweep the reference condition space, compare its
critical conditions with cond1 and cond2, and map the tip-over boundary.

    python benchmarks/conditions_study.py [--samples 300] [--workers 2]

Writes docs/img/conditions_sweep.png, docs/img/conditions_tipping.png and
docs/conditions_critical.toml; with --json FILE also every run and the tipping grids.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

from rlv_mujoco.conditions import sweep, tipping_boundary, write_critical_conditions
from rlv_mujoco.config import load_config
from rlv_mujoco.figures import plot_sweep, plot_tipping_boundary

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", type=Path, default=None, help="write every run here")
    args = parser.parse_args()
    cfg = load_config(ROOT / "configs" / "reference.toml")

    start = time.perf_counter()
    result = sweep(cfg, args.samples, seed=args.seed, workers=args.workers, top=5)
    sweep_time = time.perf_counter() - start
    plot_sweep(result, ROOT / "docs" / "img" / "conditions_sweep.png")
    write_critical_conditions(result, ROOT / "docs" / "conditions_critical.toml")

    start = time.perf_counter()
    boundaries = [tipping_boundary(cfg, heading_deg=h, workers=args.workers) for h in (0.0, 45.0)]
    tipping_time = time.perf_counter() - start
    plot_tipping_boundary(boundaries, ROOT / "docs" / "img" / "conditions_tipping.png",
                          cfg.requirements.tipping_limit_deg)

    out = {
        "machine": f"{platform.machine()}, {args.workers} workers",
        "sweep_seconds": sweep_time,
        "tipping_seconds": tipping_time,
        "sweep": result.to_dict(),
        "tipping": [b.to_dict() for b in boundaries],
    }
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
